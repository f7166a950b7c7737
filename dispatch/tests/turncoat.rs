//! A worker that turns bad after earning trust, beside two honest workers,
//! on virtual time: the scheduler and the referee driven as the
//! coordinator drives them (generations queued and planned, every result
//! judged, the run's audit before its last generation closes), with games
//! whose true outcomes are a function of their ids. A trial fails when a
//! flipped result counts and the run's audit is decided without the
//! turncoat quarantined: then its lie would stay in the run. (What a
//! quarantine does to a run, the rollback and the run ending as
//! in-process, is the service's, held by `tests/liars.rs` and
//! `tests/turncoat.rs`; the same rule through the whole service is
//! measured there.)

use arena::{Outcome, TeamStats, Winner};
use dispatch::GameKind;
use dispatch::audit::Audit;
use dispatch::referee::{Effect, Judgement, Referee, Verification};
use dispatch::scheduler::{Rank, Scheduler};
use ids::{GameId, RunId, WorkerId};
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// The true outcome of game `id`.
fn truth(id: GameId) -> Outcome {
    let h = arena::derive_seed(id.get() as u64, 1);
    let team = TeamStats {
        best_distance: (h % 1000) as f32 / 100.0,
        stuck: false,
        saturated: false,
    };
    Outcome {
        winner: [Winner::Red, Winner::Green, Winner::Draw][(h % 3) as usize],
        ticks: 300,
        red: team,
        green: team,
    }
}

fn flipped(o: Outcome) -> Outcome {
    Outcome {
        winner: match o.winner {
            Winner::Red => Winner::Green,
            _ => Winner::Red,
        },
        ..o
    }
}

/// How one trial ended.
#[derive(Debug, Default, Clone, Copy)]
struct Trial {
    /// Flipped results the turncoat reported.
    lies: u32,
    quarantined: bool,
    /// Rollbacks: a discarded result had fed a closed generation.
    rollbacks: u32,
    /// The run ended with a result that is not its game's true outcome.
    lie_survived: bool,
    /// Tournament games, and checks played beside them.
    games: u64,
    check_plays: u64,
}

impl Trial {
    /// A lie stayed in the run: it would not end as in-process.
    fn missed(&self) -> bool {
        self.lie_survived
    }
}

/// A result as the store holds it: the outcome, on whose word, verified.
#[derive(Debug, Clone)]
struct Stored {
    outcome: Outcome,
    by: WorkerId,
    verified: bool,
}

/// The run as the coordinator and its store keep it: each generation's
/// games (ids numbered as planned), each game's result.
struct Run {
    id: RunId,
    generations: u32,
    per_generation: i64,
    next_id: i64,
    /// The games of the generations played so far, the current one last.
    played: Vec<Vec<GameId>>,
    generation_of: HashMap<GameId, u32>,
    results: HashMap<GameId, Stored>,
}

impl Run {
    fn current(&self) -> u32 {
        self.played.len() as u32 - 1
    }

    /// Plans generation `self.played.len()` and queues it.
    fn queue_next(&mut self, sched: &mut Scheduler<i64>, referee: &mut Referee) {
        let g = self.played.len() as u32;
        let ids: Vec<GameId> = (self.next_id..self.next_id + self.per_generation)
            .map(GameId::new)
            .collect();
        self.next_id += self.per_generation;
        for id in &ids {
            self.generation_of.insert(*id, g);
        }
        self.played.push(ids);
        self.activate(sched, referee);
    }

    /// Queues the current generation's games without a result (the
    /// coordinator's `activate`).
    fn activate(&self, sched: &mut Scheduler<i64>, referee: &mut Referee) {
        let g = self.current();
        let open: Vec<GameId> = self.played[g as usize]
            .iter()
            .filter(|id| !self.results.contains_key(id))
            .copied()
            .collect();
        let to_come =
            open.len() as u64 + u64::from(self.generations - g - 1) * self.per_generation as u64;
        sched.start_generation(self.id, None, open.iter().map(|id| (*id, id.get())));
        referee.plan_run(self.id, to_come);
    }

    /// What the coordinator does when `worker` is quarantined: every
    /// result that rests on its word alone is discarded; a closed
    /// generation that held one sends the run back to it (later
    /// generations deleted, with their queued games); the run is read again.
    fn settle_quarantine(
        &mut self,
        worker: &WorkerId,
        sched: &mut Scheduler<i64>,
        referee: &mut Referee,
        out: &mut Trial,
    ) {
        let discarded: Vec<GameId> = self
            .results
            .iter()
            .filter(|(_, r)| &r.by == worker && !r.verified)
            .map(|(id, _)| *id)
            .collect();
        let Some(first) = discarded.iter().map(|id| self.generation_of[id]).min() else {
            return;
        };
        for id in &discarded {
            self.results.remove(id);
        }
        let done = self.current();
        if first < done {
            out.rollbacks += 1;
            for gone in self.played.drain(first as usize + 1..) {
                for id in gone {
                    self.results.remove(&id);
                }
            }
            let generation_of = &self.generation_of;
            let mut forgotten = Vec::new();
            sched.forget(|id, r, _| {
                let drop = r == self.id && generation_of.get(&id).is_some_and(|g| *g > first);
                if drop {
                    forgotten.push(id);
                }
                drop
            });
            for id in forgotten {
                referee.forget(id);
            }
        }
        // Read again: the run's memory dropped, its generation queued anew.
        sched.remove_run(self.id);
        referee.forget_run(self.id);
        self.activate(sched, referee);
    }
}

/// The workers of a trial: `count` of them (the second the turncoat),
/// each leasing up to `lease` games at a time.
#[derive(Debug, Clone, Copy)]
struct Fleet {
    count: usize,
    lease: usize,
}

/// Two honest workers and the turncoat, leasing two games at a time.
const THREE: Fleet = Fleet { count: 3, lease: 2 };

/// One run of `generations` generations of `per_generation` games, played
/// by `fleet`: honest workers and a turncoat that is honest for its first
/// `honest` results and then flips each with probability `share`
/// (external workers all, trusted after 10 agreeing results, spot checks
/// at 3 % and the audit as `audit` says). A quarantine is settled a few
/// workers' turns after it is decided, as the coordinator's driver settles
/// it after the report that decided it.
fn trial(
    seed: u64,
    generations: u32,
    per_generation: i64,
    honest: u32,
    share: f64,
    audit: Audit,
    fleet: Fleet,
) -> Trial {
    let Fleet { count, lease } = fleet;
    let t0 = Instant::now();
    let mut now = t0;
    let verification = Verification {
        trust_after: 10,
        spot_check: 0.03,
        audit,
    };
    let mut sched: Scheduler<i64> = Scheduler::new(Duration::from_secs(30));
    let mut referee = Referee::new(verification, arena::derive_seed(seed, 7));
    let workers: Vec<WorkerId> = (0..count)
        .map(|i| match i {
            1 => WorkerId::new("turncoat"),
            0 => WorkerId::new("honest-1"),
            i => WorkerId::new(format!("honest-{i}")),
        })
        .collect();
    for w in &workers {
        referee.join(&mut sched, w, 1, Rank::Untrusted, now);
    }
    let turncoat = workers[1].clone();
    let mut rng = arena::derive_seed(seed, 11);
    let mut delays = arena::derive_seed(seed, 13);
    let mut reported = 0_u32;
    let mut out = Trial::default();
    let mut run = Run {
        id: RunId::new(1),
        generations,
        per_generation,
        next_id: 0,
        played: Vec::new(),
        generation_of: HashMap::new(),
        results: HashMap::new(),
    };
    run.queue_next(&mut sched, &mut referee);
    let mut turn = 0_usize;
    let mut held: Vec<Vec<GameId>> = vec![Vec::new(); count];
    // A quarantine decided and not settled yet, and in how many turns it is.
    let mut due: Option<(WorkerId, u64)> = None;
    let mut audit_state = 0; // 0 not begun, 1 waiting, 2 decided
    let mut steps = 0_u64;
    loop {
        steps += 1;
        assert!(steps < 200_000_000, "the run never ends");
        now += Duration::from_millis(1);
        // The driver: a quarantine settled, then a generation whose games
        // are all in closed (its last one after its audit).
        if let Some((w, wait)) = &mut due {
            if *wait == 0 {
                let w = w.clone();
                due = None;
                run.settle_quarantine(&w, &mut sched, &mut referee, &mut out);
                audit_state = 0;
            } else {
                *wait -= 1;
            }
        }
        if due.is_none() && sched.generation_in(run.id) {
            let g = run.current();
            for id in &run.played[g as usize] {
                assert!(
                    run.results.contains_key(id),
                    "seed {seed}: generation {g} is in, but game {id} has no result"
                );
            }
            if g + 1 < generations {
                run.queue_next(&mut sched, &mut referee);
                out.games += per_generation as u64;
                continue;
            }
            if audit_state == 0 {
                let results: Vec<(GameId, WorkerId)> = run
                    .results
                    .iter()
                    .filter(|(_, r)| !r.verified)
                    .map(|(g, r)| (*g, r.by.clone()))
                    .collect();
                let checks = referee
                    .audit_picks(&results)
                    .into_iter()
                    .map(|i| {
                        let (game, worker) = results[i].clone();
                        let outcome = run.results[&game].outcome;
                        (game, worker, outcome, game.get())
                    })
                    .collect();
                audit_state = if referee.start_audit(&mut sched, run.id, checks) {
                    2
                } else {
                    1
                };
            }
            if audit_state == 2 {
                break;
            }
        }
        // One worker's turn: it leases more games, or plays and reports
        // those it holds (workers hold games while they play them, so
        // results come in after a quarantine, a rollback or a copy lent).
        let i = turn % workers.len();
        turn += 1;
        let w = &workers[i];
        if referee.quarantined(w).is_some() {
            continue;
        }
        delays = arena::derive_seed(delays, 2);
        if held[i].len() < 2 * lease && !delays.is_multiple_of(3) {
            if let Some(lease) = sched.lease(w, lease, now) {
                held[i].retain(|id| !lease.cancelled.contains(id));
                held[i].extend(lease.games.into_iter().map(|(id, _)| id));
            }
            continue;
        }
        for id in std::mem::take(&mut held[i]) {
            let mut said = truth(id);
            if *w == turncoat {
                reported += 1;
                rng = arena::derive_seed(rng, 1);
                if reported > honest && (rng >> 11) as f64 / (1u64 << 53) as f64 <= share {
                    said = flipped(said);
                    out.lies += 1;
                }
            }
            // The engine's accept path: a game this worker does not hold
            // is refused, one the scheduler no longer has is compared with
            // the store (nothing new).
            if !matches!(sched.holding(w, id), dispatch::scheduler::Holding::Held(_)) {
                continue;
            }
            if let Judgement::Counts(c) =
                referee.judge(&mut sched, w, id, GameKind::Tournament, said, now)
            {
                let game = GameId::new(c.settled.game);
                if run.generation_of.get(&game) == Some(&run.current()) {
                    run.results.insert(
                        game,
                        Stored {
                            outcome: c.outcome,
                            by: c.by.clone(),
                            verified: c.verified,
                        },
                    );
                }
            }
            for effect in referee.take_effects() {
                match effect {
                    Effect::Verified { game } => {
                        if let Some(r) = run.results.get_mut(&game) {
                            r.verified = true;
                        }
                    }
                    Effect::Quarantined { worker, .. } => {
                        assert_eq!(worker, turncoat, "an honest worker was quarantined");
                        out.quarantined = true;
                        delays = arena::derive_seed(delays, 1);
                        due = Some((worker, delays % 4));
                    }
                    Effect::Audited { run: r } => {
                        assert_eq!(r, run.id);
                        if audit_state == 1 {
                            audit_state = 2;
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    out.games += per_generation as u64;
    out.lie_survived = run.results.iter().any(|(id, r)| r.outcome != truth(*id));
    out.check_plays = referee.tally().check_plays;
    out
}

/// The runs the issue names: P = 10 (20 games a generation), 15 and 50
/// generations; a turncoat that flips 5 % of its results after its first
/// 30. The audit catches it in every trial in which a lie counted (100
/// trials a size, seeded).
#[test]
fn a_turncoat_is_caught_before_the_run_ends() {
    for generations in [15, 50] {
        let trials: Vec<Trial> = (0..100)
            .map(|seed| trial(seed, generations, 20, 30, 0.05, Audit::default(), THREE))
            .collect();
        let missed = trials.iter().filter(|t| t.missed()).count();
        let lied = trials.iter().filter(|t| t.lies > 0).count();
        let caught = trials
            .iter()
            .filter(|t| t.lies > 0 && t.quarantined)
            .count();
        let rollbacks: u32 = trials.iter().map(|t| t.rollbacks).sum();
        eprintln!(
            "{generations} generations: the turncoat lied in {lied} of 100 trials, was caught in {caught}, {rollbacks} rollbacks; a lie survived in {missed}"
        );
        assert!(lied >= 90, "the turncoat lied in most trials: {lied}");
        assert!(missed <= 1, "{missed} of 100 trials missed: {trials:?}");
    }
}

/// Without the audit (the flat 3 % spot check alone, the rule before it),
/// the same turncoat is mostly missed: the test above can fail.
#[test]
fn without_the_audit_the_turncoat_is_mostly_missed() {
    let trials: Vec<Trial> = (0..100)
        .map(|seed| trial(seed, 15, 20, 30, 0.05, Audit::OFF, THREE))
        .collect();
    let missed = trials.iter().filter(|t| t.missed()).count();
    eprintln!("flat 3 %: {missed} of 100 trials missed");
    assert!(missed >= 50, "{missed}");
}

/// A turncoat that flips 1 %: the rate at which the audit, set for 5 %,
/// still catches it (reported, and bounded below loosely).
#[test]
fn a_turncoat_flipping_one_per_cent() {
    for generations in [15, 50] {
        let trials: Vec<Trial> = (0..100)
            .map(|seed| {
                trial(
                    1000 + seed,
                    generations,
                    20,
                    30,
                    0.01,
                    Audit::default(),
                    THREE,
                )
            })
            .collect();
        let missed = trials.iter().filter(|t| t.missed()).count();
        let lied = trials.iter().filter(|t| t.lies > 0).count();
        eprintln!(
            "1 %, {generations} generations: the turncoat lied in {lied} of 100 trials; a lie survived in {missed}"
        );
        assert!(missed * 10 <= lied.max(10), "{missed} of {lied}");
    }
}

/// What verification costs an honest fleet of 64 workers that earn trust,
/// each asking for 64 games at a time, in a run of the capacity bench's
/// strong shape (P = 1000, 16 games an individual, 6 generations): checks
/// played as a share of the run's tournament games. Without the audit the
/// flat 3 % spot check and the workers' probation (each plays no more new
/// games than it needs to earn trust: handed full batches before, they made
/// 19.6 % of the run's games second plays); with it, about ln(1/δ)/f = 138
/// checks a worker (docs/RELIABILITY.md §3a: 9.2 % of a worker's 1,500).
#[test]
fn what_verification_costs_an_honest_fleet() {
    let share = |audit| {
        let fleet = Fleet {
            count: 64,
            lease: 64,
        };
        let t = trial(1, 6, 16_000, u32::MAX, 0.0, audit, fleet);
        assert!(!t.quarantined && t.rollbacks == 0, "{t:?}");
        t.check_plays as f64 / t.games as f64
    };
    let (off, on) = (share(Audit::OFF), share(Audit::default()));
    eprintln!(
        "64 workers: checks {:.2} % of the run's games, {:.2} % with the audit",
        100.0 * off,
        100.0 * on
    );
    assert!(off <= 0.05, "without the audit: {off}");
    assert!(on <= 0.12, "with the audit: {on}");
}
