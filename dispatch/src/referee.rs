//! The referee: whose word counts. It judges every reported result —
//! a vote of an untrusted worker held until another worker agrees, a
//! trusted worker's result spot-checked, a disagreement decided — and
//! credits or quarantines the workers who gave them
//! (docs/RELIABILITY.md, "Result verification").
//!
//! Sans-I/O like the [`Scheduler`] beside it, whose leases and ranks it
//! moves: no tokio, no store, no wire types, the time an argument. It
//! returns a [`Judgement`] for each result and queues [`Effect`]s (a worker
//! trusted or quarantined, a disagreement to log) that the engine carries
//! out: it stores what counts, and only then tells the worker its result
//! is committed. A worker's rank is kept once, by the scheduler.

use crate::GameKind;
use crate::audit::{Audit, RunRecord};
use crate::scheduler::{Rank, Scheduler, Settled};
use arena::Outcome;
use ids::{GameId, RunId, WorkerId};
use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};

/// How results are checked (docs/RELIABILITY.md, "Result verification").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verification {
    /// Results of an external worker that another worker must agree with
    /// before its word counts alone (0: trusted when it joins).
    pub trust_after: u32,
    /// The share of a trusted external worker's results that are checked
    /// all the same, chosen by the coordinator (0..=1): the least rate, and
    /// the only one for the operator's own workers.
    pub spot_check: f64,
    /// How many more of a trusted worker's results are checked so that a
    /// worker that turns bad is caught before a run ends ([`crate::audit`]).
    pub audit: Audit,
}

impl Default for Verification {
    fn default() -> Verification {
        Verification {
            trust_after: 10,
            spot_check: 0.03,
            audit: Audit::default(),
        }
    }
}

/// What the referee made of one reported result.
#[derive(Debug, PartialEq)]
pub enum Judgement<G> {
    /// It counts: the engine stores it, and acknowledges it once committed.
    Counts(Counted<G>),
    /// It waits for another worker's word (an untrusted worker's vote, or
    /// a check that disagrees with the result that counts): nothing is
    /// stored yet, and the worker need not send it again.
    Held,
    /// Nothing new to store: said before, or a check of a result that
    /// counts already (if it agreed, [`Effect::Verified`] says so).
    Duplicate,
    /// Refused, with the reason (the worker was quarantined by it).
    Rejected(String),
}

/// A result that counts.
#[derive(Debug, PartialEq)]
pub struct Counted<G> {
    /// The result that stands (after a vote, perhaps not the one reported).
    pub outcome: Outcome,
    /// On whose word it stands.
    pub by: WorkerId,
    /// Whether two workers agreed on it before it counted.
    pub verified: bool,
    /// The game it settled, as the scheduler held it.
    pub settled: Settled<G>,
}

/// What the engine is to do beside storing what counts: act on a
/// quarantine, and say what happened.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// A check agreed with `game`'s result, which counted already: it is
    /// verified (the engine marks it so, in memory or in the store).
    Verified { game: GameId },
    /// `worker`'s word counts alone from now on.
    Trusted { worker: WorkerId, agreed: u32 },
    /// `worker` lied: its calls are refused from now on, its leases and
    /// held results are void; the engine discards what it said.
    Quarantined { worker: WorkerId, reason: String },
    /// Workers disagree on `game`'s result; another worker plays it.
    Disagreement { game: GameId, votes: usize },
    /// A check of `game` disagrees with the accepted result; another
    /// worker plays it.
    CheckDisagrees { game: GameId },
    /// An untrusted worker's result for `game` waits for another worker to
    /// check it and no other live worker has the game's engine (said at
    /// most once a minute).
    Alone { game: GameId, worker: WorkerId },
    /// The audit of `run` ([`Referee::start_audit`]) has every check it
    /// waited for decided: its last generation may close.
    Audited { run: RunId },
}

/// What the referee counted since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    /// Results two workers agreed on before they counted (votes), and
    /// checks that agreed with a result that counted.
    pub verified: u64,
    /// Games played again to check a result: the cost of verification.
    pub check_plays: u64,
    pub quarantined: u64,
    /// Runs' audits decided (every check they waited for decided).
    pub audits: u64,
    /// Checks an audit queued beyond those queued as results counted.
    pub audit_checks: u64,
}

/// The referee's state. See the module's documentation.
#[derive(Debug)]
pub struct Referee {
    verification: Verification,
    /// The database's verification seed: which results are spot-checked.
    seed: u64,
    /// Results each worker gave that another worker agreed with.
    agreed: HashMap<WorkerId, u32>,
    /// Results held until another worker agrees, by game: (worker, result).
    votes: HashMap<GameId, Vec<(WorkerId, Outcome)>>,
    /// Checks of results that count already, by game: the results given,
    /// the accepted one first.
    checks: HashMap<GameId, Vec<(WorkerId, Outcome)>>,
    /// Quarantined workers, with the reason.
    quarantined: HashMap<WorkerId, String>,
    /// Workers whose results are checked at the flat spot-check rate alone
    /// and never audited: the operator's own ([`Referee::check_at_flat_rate`]).
    flat: HashSet<WorkerId>,
    /// Checks each trusted worker's results passed since it was trusted.
    passed: HashMap<WorkerId, u32>,
    /// Each run's results counted, to project each worker's count.
    runs: HashMap<RunId, RunRecord>,
    /// The checks each run's audit waits for.
    audits: HashMap<RunId, HashSet<GameId>>,
    /// When [`Effect::Alone`] was last said.
    alone_warned: Option<Instant>,
    effects: Vec<Effect>,
    tally: Tally,
}

impl Referee {
    /// A referee checking as `verification` says, its spot checks keyed by
    /// the database's `seed`.
    pub fn new(verification: Verification, seed: u64) -> Referee {
        Referee {
            verification,
            seed,
            agreed: HashMap::new(),
            votes: HashMap::new(),
            checks: HashMap::new(),
            quarantined: HashMap::new(),
            flat: HashSet::new(),
            passed: HashMap::new(),
            runs: HashMap::new(),
            audits: HashMap::new(),
            alone_warned: None,
            effects: Vec::new(),
            tally: Tally::default(),
        }
    }

    pub fn verification(&self) -> Verification {
        self.verification
    }

    /// A worker joins the scheduler, its word counting as `rank` says.
    pub fn join<G: Clone>(
        &mut self,
        sched: &mut Scheduler<G>,
        worker: &WorkerId,
        threads: u32,
        rank: Rank,
        now: Instant,
    ) {
        sched.join(worker, threads, rank, now);
        self.agreed.insert(worker.clone(), 0);
        if rank == Rank::Trusted {
            self.passed.insert(worker.clone(), 0);
        }
        if rank == Rank::Untrusted {
            sched.set_probation(worker, Some(self.verification.trust_after));
        }
    }

    /// Forgets the workers that departed without a word
    /// ([`Scheduler::forget_departed`]), and what it counted of them; the
    /// results they gave that wait for a second opinion stay, and count if
    /// another worker agrees. Returns those forgotten.
    pub fn forget_departed<G: Clone>(
        &mut self,
        sched: &mut Scheduler<G>,
        now: Instant,
    ) -> Vec<WorkerId> {
        let gone = sched.forget_departed(now);
        for w in &gone {
            self.agreed.remove(w);
            self.passed.remove(w);
            self.flat.remove(w);
        }
        gone
    }

    /// A worker that left (its stream ended): forgotten at once, as one
    /// that departed without a word is two lease lengths on
    /// ([`Referee::forget_departed`]): its leases go back to their queues
    /// now, and a result of it that waits for another worker's word stays.
    pub fn leave<G: Clone>(&mut self, sched: &mut Scheduler<G>, worker: &WorkerId) {
        sched.leave(worker);
        self.agreed.remove(worker);
        self.passed.remove(worker);
        self.flat.remove(worker);
    }

    /// A worker whose credential was revoked: cut off in the scheduler,
    /// its results that wait for a second opinion dropped (those that
    /// count stay: revoking is not quarantine, which rolls back).
    pub fn revoke<G: Clone>(&mut self, sched: &mut Scheduler<G>, worker: &WorkerId) {
        sched.revoke(worker);
        self.agreed.remove(worker);
        self.passed.remove(worker);
        self.votes.retain(|_, votes| {
            votes.retain(|(w, _)| w != worker);
            !votes.is_empty()
        });
        // A check it gave no longer counts (a check of its own result,
        // which still counts, goes on).
        for check in self.checks.values_mut() {
            let mut first = true;
            check.retain(|(w, _)| std::mem::take(&mut first) || w != worker);
        }
    }

    /// How many of `worker`'s results another worker agreed with (`None`:
    /// a worker it does not know).
    pub fn agreed(&self, worker: &WorkerId) -> Option<u32> {
        self.agreed.get(worker).copied()
    }

    /// Checks of `worker`'s results passed since it was trusted (`None`: it
    /// is not trusted, or not known).
    pub fn checks_passed(&self, worker: &WorkerId) -> Option<u32> {
        self.passed.get(worker).copied()
    }

    /// `worker` is the operator's own (it joined with the operator's
    /// token, or the operator trusts every worker at join): its results are
    /// spot-checked at the flat rate, never audited, as in the releases
    /// before the audit.
    pub fn check_at_flat_rate(&mut self, worker: &WorkerId) {
        self.flat.insert(worker.clone());
    }

    /// Whether `worker`'s results are audited once its word counts (not the
    /// operator's own; a local worker's are never checked at all).
    pub fn audited(&self, worker: &WorkerId) -> bool {
        !self.verification.audit.is_off() && !self.flat.contains(worker)
    }

    /// Plans `run`'s rest: `to_come` tournament results still to be counted
    /// (its current generation's outstanding games and every later
    /// generation's). What was counted of it stays.
    pub fn plan_run(&mut self, run: RunId, to_come: u64) {
        self.runs
            .entry(run)
            .or_insert_with(|| RunRecord::planned(to_come))
            .plan(to_come);
    }

    /// Forgets what it counted of `run` and what its audit waited for (it
    /// finished, failed, was deleted, or is read again after a rollback).
    pub fn forget_run(&mut self, run: RunId) {
        self.runs.remove(&run);
        self.audits.remove(&run);
    }

    /// The rate at which `worker`'s result in `run` is checked as it
    /// counts: the spot-check rate, or the audit's rate for the count the
    /// worker is projected to reach in the run if that is higher.
    pub fn check_rate(&self, worker: &WorkerId, run: RunId) -> f64 {
        let flat = self.verification.spot_check;
        if !self.audited(worker) {
            return flat;
        }
        let m = self
            .runs
            .get(&run)
            .map_or(1, |r| r.projected(worker).max(1));
        flat.max(self.verification.audit.rate(m))
    }

    /// The results of `results` (a run's results that count on one worker's
    /// word alone, with that worker) that the run's audit must have checked
    /// and that no check in play covers: each whose draw falls below the
    /// audit's rate for its worker's count of them in the run. By index.
    /// The operator's own workers' results are not audited.
    pub fn audit_picks(&self, results: &[(GameId, WorkerId)]) -> Vec<usize> {
        let audit = self.verification.audit;
        let mut counts: HashMap<&WorkerId, u64> = HashMap::new();
        for (_, w) in results {
            if self.audited(w) {
                *counts.entry(w).or_default() += 1;
            }
        }
        let rates: HashMap<&WorkerId, f64> = counts
            .into_iter()
            .map(|(w, m)| (w, audit.rate(m)))
            .collect();
        results
            .iter()
            .enumerate()
            .filter(|(_, (game, w))| {
                !self.checks.contains_key(game)
                    && rates
                        .get(w)
                        .is_some_and(|rate| check_draw(self.seed, *game, w) < *rate)
            })
            .map(|(i, _)| i)
            .collect()
    }

    /// Starts `run`'s audit: queues `checks` (each a game whose result from
    /// a worker counts, with that result and the game to play again: the
    /// [`Referee::audit_picks`] of its results) and waits for them and for
    /// every check in play of an audited worker's result in the run. `true` if there is nothing
    /// to wait for (the audit is decided now, and no [`Effect::Audited`]
    /// follows); else [`Effect::Audited`] says when it is.
    pub fn start_audit<G: Clone>(
        &mut self,
        sched: &mut Scheduler<G>,
        run: RunId,
        checks: Vec<(GameId, WorkerId, Outcome, G)>,
    ) -> bool {
        // The checks in play of results of audited workers (the operator's
        // own workers' spot checks never held a run back, and do not now).
        let mut waiting: HashSet<GameId> = sched
            .checks_of(run)
            .into_iter()
            .filter(|g| {
                self.checks
                    .get(g)
                    .and_then(|c| c.first())
                    .is_some_and(|(w, _)| self.audited(w))
            })
            .collect();
        for (game, worker, outcome, play) in checks {
            if self.checks.contains_key(&game) || !sched.queue_check(run, game, play, &worker, &[])
            {
                continue;
            }
            self.checks.insert(game, vec![(worker, outcome)]);
            self.tally.audit_checks += 1;
            waiting.insert(game);
        }
        if waiting.is_empty() {
            // (With no audit there was nothing to decide.)
            if !self.verification.audit.is_off() {
                self.tally.audits += 1;
            }
            self.audits.remove(&run);
            return true;
        }
        self.audits.insert(run, waiting);
        false
    }

    /// Whether `run`'s audit waits for checks.
    pub fn auditing(&self, run: RunId) -> bool {
        self.audits.contains_key(&run)
    }

    /// A check of `game` is decided, or gone: an audit that waited for it
    /// alone is decided.
    fn check_decided(&mut self, game: GameId) {
        let mut done = None;
        for (run, waiting) in &mut self.audits {
            if waiting.remove(&game) && waiting.is_empty() {
                done = Some(*run);
                break;
            }
        }
        if let Some(run) = done {
            self.audits.remove(&run);
            self.tally.audits += 1;
            self.effects.push(Effect::Audited { run });
        }
    }

    /// Workers it keeps a count of (joined and not forgotten).
    pub fn workers_counted(&self) -> usize {
        self.agreed.len()
    }

    /// Why `worker` is quarantined, if it is.
    pub fn quarantined(&self, worker: &WorkerId) -> Option<&str> {
        self.quarantined.get(worker).map(String::as_str)
    }

    /// Checks of accepted results not settled yet.
    pub fn checks_pending(&self) -> usize {
        self.checks.len()
    }

    pub fn tally(&self) -> Tally {
        self.tally
    }

    /// The effects of the judgements since the last call, in order.
    pub fn take_effects(&mut self) -> Vec<Effect> {
        std::mem::take(&mut self.effects)
    }

    /// Forgets what it held of `game` (its run was deleted, or rolled back
    /// past it).
    pub fn forget(&mut self, game: GameId) {
        self.checks.remove(&game);
        self.votes.remove(&game);
        self.check_decided(game);
    }

    /// Judges `worker`'s result `outcome` for `game` (a game of `kind`
    /// that the scheduler says `worker` holds), moving the scheduler's
    /// state: a result that counts settles its game there, a held one
    /// hands the game to another worker.
    #[allow(clippy::too_many_arguments)]
    pub fn judge<G: Clone>(
        &mut self,
        sched: &mut Scheduler<G>,
        worker: &WorkerId,
        game: GameId,
        kind: GameKind,
        outcome: Outcome,
        now: Instant,
    ) -> Judgement<G> {
        // A check of a result that counts already: it settles who told the
        // truth, and adds no result.
        if let Some(check) = self.checks.get_mut(&game) {
            if check.iter().any(|(w, _)| w == worker) {
                return Judgement::Duplicate; // said again
            }
            check.push((worker.clone(), outcome));
            self.tally.check_plays += 1;
            let check = check.clone();
            let Some(agreed) = self.decide(sched, game, &check, now) else {
                self.effects.push(Effect::CheckDisagrees { game });
                sched.claim(worker, game);
                return Judgement::Held;
            };
            self.checks.remove(&game);
            sched.accept(worker, game, now);
            let verified = check.first().is_some_and(|(_, o)| *o == agreed);
            self.settle(sched, &check, agreed, game);
            if verified {
                self.tally.verified += 1;
                self.effects.push(Effect::Verified { game });
                if let Some((checked, _)) = check.first()
                    && let Some(passed) = self.passed.get_mut(checked)
                {
                    *passed += 1;
                }
            }
            self.check_decided(game);
            return match self.quarantined.get(worker) {
                Some(reason) => Judgement::Rejected(reason.clone()),
                None => Judgement::Duplicate,
            };
        }
        let rank = sched.rank(worker).unwrap_or(Rank::Untrusted);
        let mut verified = false;
        // The result that counts, and on whose word.
        let mut outcome = outcome;
        let mut by = worker.clone();
        // An untrusted worker's result waits for another worker's.
        if kind.is_tournament() && (rank == Rank::Untrusted || self.votes.contains_key(&game)) {
            let votes = self.votes.entry(game).or_default();
            if votes.iter().any(|(w, _)| w == worker) {
                return Judgement::Held; // said again: the same vote
            }
            votes.push((worker.clone(), outcome));
            if votes.len() > 1 {
                self.tally.check_plays += 1;
            }
            let votes = votes.clone();
            let Some(agreed) = self.decide(sched, game, &votes, now) else {
                if votes.iter().any(|(_, o)| *o != outcome) {
                    self.effects.push(Effect::Disagreement {
                        game,
                        votes: votes.len(),
                    });
                }
                sched.claim(worker, game);
                let voters: Vec<&WorkerId> = votes.iter().map(|(w, _)| w).collect();
                let alone = sched.best_live_rank(game, &voters, now).is_none();
                let quiet = self
                    .alone_warned
                    .is_some_and(|t| now.duration_since(t) < Duration::from_secs(60));
                if alone && !quiet {
                    self.alone_warned = Some(now);
                    self.effects.push(Effect::Alone {
                        game,
                        worker: worker.clone(),
                    });
                }
                return Judgement::Held;
            };
            let votes = self.votes.remove(&game).unwrap_or_default();
            self.settle(sched, &votes, agreed, game);
            // Decided, perhaps against this very report.
            outcome = agreed;
            if let Some((w, _)) = votes.iter().find(|(_, o)| *o == agreed) {
                by = w.clone();
            }
            verified = true;
            self.tally.verified += 1;
        }
        // Whoever else holds a copy is told it need not finish it. A
        // worker quarantined by its own vote holds the game no more: the
        // result that was agreed on settles it on the word of whoever gave
        // it (else it would be lost, and the game go back to a queue that
        // the agreeing voters may no longer lease it from).
        let holder = if self.quarantined.contains_key(worker) {
            &by
        } else {
            worker
        };
        let Some(settled) = sched.accept(holder, game, now) else {
            return Judgement::Duplicate;
        };
        // A trusted worker's result counts at once; some are checked by
        // another worker all the same, at a rate that falls as its record
        // in the run grows (the audit), never below the spot-check rate.
        let alone = rank == Rank::Trusted && kind.is_tournament() && !verified;
        if kind.is_tournament() {
            let audited = alone && self.audited(worker);
            if let Some(record) = self.runs.get_mut(&settled.run) {
                record.count(audited.then_some(worker));
            } else {
                let mut record = RunRecord::default();
                record.count(audited.then_some(worker));
                self.runs.insert(settled.run, record);
            }
        }
        let check = alone
            && spot_checked(
                self.seed,
                game,
                worker,
                self.check_rate(worker, settled.run),
            );
        if check {
            sched.queue_check(
                settled.run,
                game,
                settled.game.clone(),
                worker,
                &settled.others,
            );
            self.checks.insert(game, vec![(worker.clone(), outcome)]);
        }
        Judgement::Counts(Counted {
            outcome,
            by,
            verified,
            settled,
        })
    }

    /// The result that stands among `votes`, if one does yet: a local
    /// worker's (the coordinator's own word); else the one two workers
    /// agree on, provided the group includes a worker of the best rank
    /// among the voters (untrusted workers do not outvote a trusted one)
    /// and, if all are untrusted, no better-ranked worker is live to play
    /// the game (two of them could be in league, and could both have held
    /// the game before the first result came in, as a copy or after an
    /// expired lease). When no other worker is live to play it, plain
    /// majority decides.
    pub fn decide<G: Clone>(
        &self,
        sched: &Scheduler<G>,
        game: GameId,
        votes: &[(WorkerId, Outcome)],
        now: Instant,
    ) -> Option<Outcome> {
        let rank = |w: &WorkerId| sched.rank(w).unwrap_or(Rank::Untrusted);
        if let Some((_, o)) = votes.iter().find(|(w, _)| rank(w) == Rank::Local) {
            // Alone it proves nothing new: it is a check only beside another.
            return (votes.len() > 1).then_some(*o);
        }
        let voters: Vec<&WorkerId> = votes.iter().map(|(w, _)| w).collect();
        let best_voter = votes.iter().map(|(w, _)| rank(w)).max()?;
        let strict = match sched.best_live_rank(game, &voters, now) {
            None => false,
            Some(other) if best_voter == Rank::Untrusted && other > Rank::Untrusted => {
                return None;
            }
            Some(_) => true,
        };
        votes
            .iter()
            .find(|(_, o)| {
                let mut group = votes.iter().filter(|(_, p)| p == o);
                let count = group.clone().count();
                count >= 2 && (!strict || group.any(|(w, _)| rank(w) == best_voter))
            })
            .map(|(_, o)| *o)
    }

    /// Two of `votes` agree on `agreed`: whoever said so is credited,
    /// whoever said otherwise is quarantined.
    fn settle<G: Clone>(
        &mut self,
        sched: &mut Scheduler<G>,
        votes: &[(WorkerId, Outcome)],
        agreed: Outcome,
        game: GameId,
    ) {
        for (w, said) in votes {
            if *said == agreed {
                self.credit(sched, w);
            } else {
                let reason =
                    format!("its result for game {game} disagreed with two other workers'");
                self.quarantine(sched, w, reason);
            }
        }
    }

    /// `worker` gave a result another worker agreed with: after
    /// `trust_after` of them, an untrusted worker's word counts alone.
    fn credit<G: Clone>(&mut self, sched: &mut Scheduler<G>, worker: &WorkerId) {
        let Some(agreed) = self.agreed.get_mut(worker) else {
            return;
        };
        *agreed += 1;
        let agreed = *agreed;
        if sched.rank(worker) != Some(Rank::Untrusted) {
            return;
        }
        if agreed >= self.verification.trust_after {
            sched.set_rank(worker, Rank::Trusted);
            sched.set_probation(worker, None);
            self.passed.insert(worker.clone(), 0);
            self.effects.push(Effect::Trusted {
                worker: worker.clone(),
                agreed,
            });
        } else {
            let left = self.verification.trust_after - agreed;
            sched.set_probation(worker, Some(left));
        }
    }

    /// Quarantines `worker`: its calls are refused from now on, its leases
    /// and held results are void, and the engine discards what it said
    /// ([`Effect::Quarantined`]).
    fn quarantine<G: Clone>(
        &mut self,
        sched: &mut Scheduler<G>,
        worker: &WorkerId,
        reason: String,
    ) {
        if self.quarantined.contains_key(worker) {
            return;
        }
        self.tally.quarantined += 1;
        self.agreed.remove(worker);
        self.passed.remove(worker);
        sched.quarantine(worker);
        for votes in self.votes.values_mut() {
            votes.retain(|(w, _)| w != worker);
        }
        self.votes.retain(|_, v| !v.is_empty());
        // A check of its own result is moot (the result is discarded); a
        // check it gave no longer counts.
        let moot: Vec<GameId> = self
            .checks
            .iter()
            .filter(|(_, c)| c.first().is_some_and(|(w, _)| w == worker))
            .map(|(id, _)| *id)
            .collect();
        for id in moot {
            self.checks.remove(&id);
            sched.forget_game(id);
            self.check_decided(id);
        }
        for check in self.checks.values_mut() {
            check.retain(|(w, _)| w != worker);
        }
        self.quarantined.insert(worker.clone(), reason.clone());
        self.effects.push(Effect::Quarantined {
            worker: worker.clone(),
            reason,
        });
    }
}

/// Whether the result of `game` from `worker` is spot-checked: a keyed
/// hash (SplitMix64 of the database's verification seed, the game and the
/// worker), below `rate`. Reproducible for a database, unknown to workers,
/// independent of arrival order.
pub fn spot_checked(seed: u64, game: GameId, worker: &WorkerId, rate: f64) -> bool {
    check_draw(seed, game, worker) < rate
}

/// The uniform draw in [0, 1) that decides whether `worker`'s result for
/// `game` is checked: checked at any rate above it. One draw a result, so a
/// result checked as it counted is among those an audit's higher rate
/// checks, and the draws of a worker's results are independent of each
/// other and of anything the worker sees.
pub fn check_draw(seed: u64, game: GameId, worker: &WorkerId) -> f64 {
    // One SplitMix64 step: `derive_seed(z, 0)` is the finaliser of z + γ.
    let mix = |z: u64| arena::derive_seed(z, 0);
    let mut h = mix(seed ^ mix(game.get() as u64));
    for b in worker.as_str().bytes() {
        h = mix(h ^ u64::from(b));
    }
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// A run sent back to an earlier generation: it had closed `from`
/// generations, and plays again from generation `to` on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rollback {
    pub from: u32,
    pub to: u32,
}

/// Where a run goes when a quarantined worker's unconfirmed results are
/// discarded: `first` is the first generation that held one of them, and
/// `done` the generations the run had closed. A closed generation that
/// held one was computed from a result that no longer counts, so the run
/// goes back to that generation (its tournament kept but for the results
/// discarded, every later generation played again); if none was closed,
/// the results are played again where they are and nothing goes back.
pub fn rollback(first: u32, done: u32) -> Option<Rollback> {
    (first < done).then_some(Rollback {
        from: done,
        to: first,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_goes_back_to_the_first_closed_generation_a_discarded_result_fed() {
        // Results in generation 3 of a run that closed 5: back to 3.
        assert_eq!(rollback(3, 5), Some(Rollback { from: 5, to: 3 }));
        assert_eq!(rollback(0, 1), Some(Rollback { from: 1, to: 0 }));
        // Results only in the generation being played: nothing goes back.
        assert_eq!(rollback(5, 5), None);
        assert_eq!(rollback(0, 0), None);
    }

    fn w(name: &str) -> WorkerId {
        WorkerId::new(name)
    }
    use arena::Winner;
    use ids::RunId;

    const LEASE: Duration = Duration::from_secs(30);

    fn outcome(winner: Winner) -> Outcome {
        let team = arena::TeamStats {
            best_distance: 1.0,
            stuck: false,
            saturated: false,
        };
        Outcome {
            winner,
            ticks: 10,
            red: team,
            green: team,
        }
    }

    fn truth() -> Outcome {
        outcome(Winner::Red)
    }

    fn lie() -> Outcome {
        outcome(Winner::Green)
    }

    /// Workers of the given ranks, all joined at `now`, and one run of
    /// `games` tournament games.
    fn setup(
        workers: &[(&str, Rank)],
        games: i64,
        verification: Verification,
        now: Instant,
    ) -> (Referee, Scheduler<i64>) {
        let mut sched = Scheduler::new(LEASE);
        let mut referee = Referee::new(verification, 7);
        for (name, rank) in workers {
            referee.join(&mut sched, &w(name), 1, *rank, now);
        }
        sched.start_generation(
            RunId::new(1),
            None,
            (0..games).map(|id| (GameId::new(id), id)),
        );
        (referee, sched)
    }

    fn votes(v: &[(&str, Outcome)]) -> Vec<(WorkerId, Outcome)> {
        v.iter().map(|(name, o)| (w(name), *o)).collect()
    }

    /// Leases `worker` exactly the game it is given next, and returns it.
    fn lease_one(sched: &mut Scheduler<i64>, worker: &str, now: Instant) -> GameId {
        let lease = sched.lease(&w(worker), 1, now).expect("a known worker");
        assert_eq!(lease.games.len(), 1, "{worker} was leased a game");
        lease.games[0].0
    }

    /// A trusted worker without a game's engine does not hold two agreeing
    /// untrusted workers back (it could never check the game), and the
    /// referee does not wait for it; one with the engine does.
    #[test]
    fn a_better_worker_without_the_engine_decides_nothing() {
        use Rank::*;
        let now = Instant::now();
        let mut sched: Scheduler<i64> = Scheduler::new(LEASE);
        let mut r = Referee::new(Verification::default(), 7);
        for (name, rank) in [("u1", Untrusted), ("u2", Untrusted), ("old", Trusted)] {
            r.join(&mut sched, &w(name), 1, rank, now);
        }
        sched.set_engines(&w("old"), neural::EngineSet::only(arena::Engine::V1));
        sched.set_engine(RunId::new(1), arena::Engine::V2);
        sched.start_generation(RunId::new(1), None, [(GameId::new(0), 0)]);
        let agreed = votes(&[("u1", truth()), ("u2", truth())]);
        assert_eq!(
            r.decide(&sched, GameId::new(0), &agreed, now),
            Some(truth())
        );
        // The same trusted worker with engine 2 is waited for.
        sched.set_engines(&w("old"), neural::EngineSet::ALL);
        assert_eq!(r.decide(&sched, GameId::new(0), &agreed, now), None);
    }

    #[test]
    fn who_decides_a_disagreement() {
        use Rank::*;
        let now = Instant::now();
        let (truth, lie) = (truth(), lie());
        let workers = [
            ("u1", Untrusted),
            ("u2", Untrusted),
            ("t", Trusted),
            ("l", Local),
        ];
        let (r, s) = setup(&workers, 0, Verification::default(), now);
        // A local worker's word decides, but not alone.
        assert_eq!(
            r.decide(&s, GameId::new(0), &votes(&[("l", truth)]), now),
            None
        );
        assert_eq!(
            r.decide(
                &s,
                GameId::new(0),
                &votes(&[("u1", lie), ("u2", lie), ("l", truth)]),
                now
            ),
            Some(truth)
        );
        // Two untrusted workers do not decide while a better one is live.
        assert_eq!(
            r.decide(&s, GameId::new(0), &votes(&[("u1", lie), ("u2", lie)]), now),
            None
        );
        // Untrusted workers do not outvote a trusted one while another
        // worker is live to play the game.
        assert_eq!(
            r.decide(
                &s,
                GameId::new(0),
                &votes(&[("t", truth), ("u1", lie), ("u2", lie)]),
                now
            ),
            None
        );
        assert_eq!(
            r.decide(
                &s,
                GameId::new(0),
                &votes(&[("t", truth), ("u1", truth)]),
                now
            ),
            Some(truth)
        );
        // Untrusted workers alone, nobody better: two that agree decide.
        let alone = [("u1", Untrusted), ("u2", Untrusted), ("u3", Untrusted)];
        let (r, s) = setup(&alone, 0, Verification::default(), now);
        assert_eq!(
            r.decide(
                &s,
                GameId::new(0),
                &votes(&[("u1", lie), ("u2", truth)]),
                now
            ),
            None,
            "no majority yet"
        );
        assert_eq!(
            r.decide(
                &s,
                GameId::new(0),
                &votes(&[("u1", lie), ("u2", truth), ("u3", truth)]),
                now
            ),
            Some(truth)
        );
        // Once nobody else is live to play it, plain majority decides.
        let last = [("t", Trusted), ("u1", Untrusted), ("u2", Untrusted)];
        let (r, s) = setup(&last, 0, Verification::default(), now);
        assert_eq!(
            r.decide(
                &s,
                GameId::new(0),
                &votes(&[("t", lie), ("u1", truth), ("u2", truth)]),
                now
            ),
            Some(truth)
        );
    }

    #[test]
    fn an_untrusted_result_is_held_until_another_worker_agrees_then_counts_and_earns_trust() {
        let t0 = Instant::now();
        let verification = Verification {
            trust_after: 2,
            spot_check: 0.0,
            audit: Audit::OFF,
        };
        let workers = [("u1", Rank::Untrusted), ("u2", Rank::Untrusted)];
        let (mut r, mut s) = setup(&workers, 2, verification, t0);
        for round in 1..=2 {
            let game = lease_one(&mut s, "u1", t0);
            let first = r.judge(&mut s, &w("u1"), game, GameKind::Tournament, truth(), t0);
            assert_eq!(first, Judgement::Held, "round {round}");
            // Said again, it is the same vote.
            let again = r.judge(&mut s, &w("u1"), game, GameKind::Tournament, truth(), t0);
            assert_eq!(again, Judgement::Held);
            // The game goes to the other worker, whose agreeing word makes
            // it count, on the first voter's word.
            assert_eq!(lease_one(&mut s, "u2", t0), game);
            let Judgement::Counts(c) =
                r.judge(&mut s, &w("u2"), game, GameKind::Tournament, truth(), t0)
            else {
                panic!("two untrusted workers alone agree: it counts");
            };
            assert_eq!(
                (c.outcome, c.by.as_str(), c.verified),
                (truth(), "u1", true)
            );
            assert_eq!(c.settled.generation_in, round == 2);
        }
        assert_eq!(r.tally().verified, 2);
        assert_eq!(r.tally().check_plays, 2);
        let trusted: Vec<Effect> = r.take_effects();
        assert_eq!(
            trusted,
            [
                Effect::Trusted {
                    worker: "u1".into(),
                    agreed: 2
                },
                Effect::Trusted {
                    worker: "u2".into(),
                    agreed: 2
                },
            ]
        );
        assert_eq!(
            s.rank(&w("u1")),
            Some(Rank::Trusted),
            "the rank is the scheduler's"
        );
        assert!(r.take_effects().is_empty(), "effects are taken once");
    }

    /// A worker that leaves without a word is forgotten two lease lengths
    /// on; a result of its that waited for a second opinion still counts
    /// when another worker agrees, credited to it.
    #[test]
    fn a_departed_workers_held_result_counts_when_another_agrees() {
        let t0 = Instant::now();
        let verification = Verification {
            trust_after: 10,
            spot_check: 0.0,
            audit: Audit::OFF,
        };
        let workers = [("gone", Rank::Untrusted), ("u2", Rank::Untrusted)];
        let (mut r, mut s) = setup(&workers, 2, verification, t0);
        let game = lease_one(&mut s, "gone", t0);
        let held = r.judge(&mut s, &w("gone"), game, GameKind::Tournament, truth(), t0);
        assert_eq!(held, Judgement::Held);
        assert_eq!(r.workers_counted(), 2);
        let later = t0 + LEASE * 2;
        assert!(s.heartbeat(&w("u2"), later - Duration::from_secs(1)));
        assert_eq!(r.forget_departed(&mut s, later), [w("gone")]);
        assert_eq!(r.workers_counted(), 1);
        assert!(!s.knows(&w("gone")));
        assert_eq!(lease_one(&mut s, "u2", later), game);
        let Judgement::Counts(c) =
            r.judge(&mut s, &w("u2"), game, GameKind::Tournament, truth(), later)
        else {
            panic!("the departed worker's vote and u2's agree: it counts");
        };
        assert_eq!((c.by.as_str(), c.verified), ("gone", true));
    }

    /// A worker whose credential is revoked is cut off: a result of its
    /// that waited for a second opinion no longer counts toward one (the
    /// next worker's result is the first vote again), and it is not judged
    /// a liar.
    #[test]
    fn a_revoked_workers_held_result_is_dropped_not_judged() {
        let t0 = Instant::now();
        let verification = Verification {
            trust_after: 10,
            spot_check: 0.0,
            audit: Audit::OFF,
        };
        let workers = [
            ("revoked", Rank::Untrusted),
            ("u2", Rank::Untrusted),
            ("u3", Rank::Untrusted),
        ];
        let (mut r, mut s) = setup(&workers, 2, verification, t0);
        let game = lease_one(&mut s, "revoked", t0);
        let held = r.judge(
            &mut s,
            &w("revoked"),
            game,
            GameKind::Tournament,
            truth(),
            t0,
        );
        assert_eq!(held, Judgement::Held);
        r.revoke(&mut s, &w("revoked"));
        assert!(!s.knows(&w("revoked")));
        assert_eq!(r.quarantined(&w("revoked")), None);
        // u2's word alone is the first vote now, held; u3's agreeing makes
        // it count, on u2's word.
        assert_eq!(lease_one(&mut s, "u2", t0), game);
        let first = r.judge(&mut s, &w("u2"), game, GameKind::Tournament, truth(), t0);
        assert_eq!(first, Judgement::Held);
        assert_eq!(lease_one(&mut s, "u3", t0), game);
        let Judgement::Counts(c) =
            r.judge(&mut s, &w("u3"), game, GameKind::Tournament, truth(), t0)
        else {
            panic!("u2 and u3 agree: it counts");
        };
        assert_eq!(c.by.as_str(), "u2");
    }

    #[test]
    fn a_spot_check_that_catches_a_liar_quarantines_it_and_one_that_agrees_verifies() {
        let t0 = Instant::now();
        let every = Verification {
            trust_after: 0,
            spot_check: 1.0,
            audit: Audit::OFF,
        };
        let workers = [
            ("liar", Rank::Trusted),
            ("honest", Rank::Trusted),
            ("third", Rank::Trusted),
        ];
        let (mut r, mut s) = setup(&workers, 1, every, t0);
        // The liar's result counts at once, and is checked.
        let game = lease_one(&mut s, "liar", t0);
        let Judgement::Counts(c) =
            r.judge(&mut s, &w("liar"), game, GameKind::Tournament, lie(), t0)
        else {
            panic!("a trusted worker's result counts at once");
        };
        assert!(!c.verified);
        assert_eq!(r.checks_pending(), 1);
        // Another worker plays the check and disagrees: nobody decides
        // yet, and the game goes to a third worker.
        assert_eq!(lease_one(&mut s, "honest", t0), game);
        let held = r.judge(
            &mut s,
            &w("honest"),
            game,
            GameKind::Tournament,
            truth(),
            t0,
        );
        assert_eq!(held, Judgement::Held);
        assert_eq!(r.take_effects(), [Effect::CheckDisagrees { game }]);
        // The third agrees with the second: the liar is quarantined.
        assert_eq!(lease_one(&mut s, "third", t0), game);
        let decided = r.judge(&mut s, &w("third"), game, GameKind::Tournament, truth(), t0);
        assert_eq!(decided, Judgement::Duplicate, "the check adds no result");
        let reason = format!("its result for game {game} disagreed with two other workers'");
        assert_eq!(
            r.take_effects(),
            [Effect::Quarantined {
                worker: "liar".into(),
                reason: reason.clone()
            }]
        );
        assert_eq!(r.quarantined(&w("liar")), Some(reason.as_str()));
        assert_eq!(s.rank(&w("liar")), None, "the scheduler forgot it");
        assert!(s.lease(&w("liar"), 1, t0).is_none(), "it cannot lease");
        assert_eq!(r.tally().quarantined, 1);
        assert_eq!(r.checks_pending(), 0);
        // An honest result's check agrees: it is verified.
        let other = GameId::new(1);
        s.start_generation(RunId::new(1), None, [(other, 1)]);
        assert_eq!(lease_one(&mut s, "honest", t0), other);
        let Judgement::Counts(_) = r.judge(
            &mut s,
            &w("honest"),
            other,
            GameKind::Tournament,
            truth(),
            t0,
        ) else {
            panic!("counts");
        };
        assert_eq!(lease_one(&mut s, "third", t0), other);
        let agreed = r.judge(
            &mut s,
            &w("third"),
            other,
            GameKind::Tournament,
            truth(),
            t0,
        );
        assert_eq!(agreed, Judgement::Duplicate);
        assert_eq!(r.take_effects(), [Effect::Verified { game: other }]);
        assert_eq!(r.tally().verified, 1);
        assert_eq!(r.tally().check_plays, 3);
    }

    #[test]
    fn a_vote_that_quarantines_its_own_reporter_still_settles_the_game() {
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        let workers = [
            ("liar", Rank::Trusted),
            ("u1", Rank::Untrusted),
            ("u2", Rank::Untrusted),
        ];
        let none = Verification {
            trust_after: 10,
            spot_check: 0.0,
            audit: Audit::OFF,
        };
        let (mut r, mut s) = setup(&workers, 1, none, t0);
        let game = lease_one(&mut s, "liar", t0);
        // The liar's lease runs out (it may still report the game); u1
        // plays it while the liar is live, so its vote is held.
        s.seen(&w("liar"), at(31));
        s.expire(at(31));
        s.seen(&w("u1"), at(31));
        assert_eq!(lease_one(&mut s, "u1", at(31)), game);
        let held = r.judge(
            &mut s,
            &w("u1"),
            game,
            GameKind::Tournament,
            truth(),
            at(31),
        );
        assert_eq!(held, Judgement::Held);
        // Once the liar has gone quiet, u2 plays it; the liar is heard
        // from again before u2 reports, so u2's agreeing vote is held too.
        s.seen(&w("u1"), at(62));
        s.seen(&w("u2"), at(62));
        assert_eq!(lease_one(&mut s, "u2", at(62)), game);
        s.seen(&w("liar"), at(63));
        let held = r.judge(
            &mut s,
            &w("u2"),
            game,
            GameKind::Tournament,
            truth(),
            at(63),
        );
        assert_eq!(held, Judgement::Held);
        // The liar's own report is outvoted: it is quarantined, and the
        // game is settled on u1's word, not lost.
        let Judgement::Counts(c) = r.judge(
            &mut s,
            &w("liar"),
            game,
            GameKind::Tournament,
            lie(),
            at(63),
        ) else {
            panic!("the agreed result counts");
        };
        assert_eq!(
            (c.outcome, c.by.as_str(), c.verified),
            (truth(), "u1", true)
        );
        assert!(c.settled.generation_in, "its generation can close");
        assert!(r.quarantined(&w("liar")).is_some());
        assert!(!s.queued(game), "the game is settled");
    }

    #[test]
    fn exhibition_results_of_workers_whose_word_counts_are_never_held_or_checked() {
        let t0 = Instant::now();
        let every = Verification {
            trust_after: 0,
            spot_check: 1.0,
            audit: Audit::OFF,
        };
        let (mut r, mut s) = setup(&[("t", Rank::Trusted)], 0, every, t0);
        let game = GameId::new(100);
        s.queue_exhibition(RunId::new(1), game, 100);
        assert_eq!(lease_one(&mut s, "t", t0), game);
        let Judgement::Counts(c) = r.judge(&mut s, &w("t"), game, GameKind::Absolute, truth(), t0)
        else {
            panic!("counts");
        };
        assert!(!c.verified);
        assert_eq!(r.checks_pending(), 0, "no check of an exhibition game");
    }

    /// The first games of 0..2000 that seed 1 checks for worker `w1-abc`
    /// at 3 %, as release 0.3 computed them.
    const PICKED_BY_SEED_1: &[i64] = &[22, 24, 25, 37, 40];

    #[test]
    fn spot_checks_come_at_the_rate_and_depend_on_the_seed() {
        let share = |seed| {
            (0..20_000)
                .filter(|g| spot_checked(seed, GameId::new(*g), &w("w1-abc"), 0.03))
                .count() as f64
                / 20_000.0
        };
        let (a, b) = (share(1), share(2));
        assert!(
            (0.025..0.035).contains(&a) && (0.025..0.035).contains(&b),
            "{a} {b}"
        );
        let picks = |seed| -> Vec<i64> {
            (0..2000)
                .filter(|g| spot_checked(seed, GameId::new(*g), &w("w1-abc"), 0.03))
                .collect()
        };
        assert_eq!(picks(1), picks(1), "reproducible");
        // What earlier releases picked (the hash must not change: it is
        // the database's, and which results were checked is history).
        assert_eq!(&picks(1)[..5], PICKED_BY_SEED_1);
        assert_ne!(picks(1), picks(2), "another database, other games");
        let five = GameId::new(5);
        assert!(!spot_checked(1, five, &w("w"), 0.0) && spot_checked(1, five, &w("w"), 1.0));
    }
}
