//! The scheduler: which games wait, which worker holds which, and when a
//! lease runs out.
//!
//! Sans-I/O, in the manner of quinn-proto: no tokio, no store, no wire
//! types, and the time is an argument (`now`). It decides; the engine
//! (the coordinator's `service`) keeps it behind a mutex, stores what it accepts and
//! wakes whoever waits. What a game *is* (for the engine, its wire
//! description) is the type parameter `G`, which the scheduler only hands
//! back. Its tests run on virtual time: no sleeps, no real lease lengths.
//!
//! Games are numbered by the engine ([`GameId`]s, unique while queued).
//! Tournament games of a run's current generation are served first, one run
//! after another; exhibition games fill what the tournaments leave.

use arena::Engine;
use ids::{GameId, RunId, WorkerId};
use neural::EngineSet;
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet, VecDeque};
use std::time::{Duration, Instant};

/// How far the coordinator trusts a worker's word. A result that must be
/// checked is held until another worker, of the best rank available, agrees
/// with it; verification games are ordinary games to the workers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Rank {
    /// Every result is checked; it gets no exhibition games.
    Untrusted,
    /// Its results count at once, but for a few spot checks.
    Trusted,
    /// The coordinator's own (in-process) workers: never checked, and
    /// preferred as checkers.
    Local,
}

/// Which queue a game waits in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Queue {
    /// A game of a run's current generation, which closes when its last
    /// tournament game is in. Served first, round-robin over the runs; at
    /// the end of a generation an idle worker may be lent a copy.
    Tournament,
    /// A game played for watchers (a replay, an absolute-fitness game):
    /// served when no tournament game waits, never holding evolution up,
    /// and only to workers whose word counts.
    Exhibition,
    /// A tournament game played again to check a trusted worker's result
    /// that already counts: served after the tournament games, to a worker
    /// that has not played it.
    Check,
}

/// Lease lengths without a word after which a worker counts as departed
/// and is forgotten ([`Scheduler::forget_departed`]): a live worker is
/// heard from every third of a lease (heartbeats), and its leases ran out
/// one lease length after it was last heard from.
pub const DEPARTED_AFTER: u32 = 2;

#[derive(Debug)]
struct Entry<G> {
    run: RunId,
    queue: Queue,
    game: G,
    /// The engine that computes it (its run's, when it was queued): only
    /// workers that have it are leased it. `None`: its run's engine was
    /// never set, so only a worker with every engine is.
    engine: Option<Engine>,
    /// Its current holder and when that lease runs out.
    lease: Option<(WorkerId, Instant)>,
    /// Every worker this game was ever leased to: they may report it.
    holders: HashSet<WorkerId>,
    /// The idle worker lent a copy at the end of its generation, if one
    /// was (one copy at most).
    backup: Option<WorkerId>,
    /// Workers whose result for it is held, waiting for another worker's:
    /// it is not leased to them again.
    voted: HashSet<WorkerId>,
}

#[derive(Debug, Default)]
struct RunQueue {
    /// Its tournament games waiting for a worker, in the order planned.
    pending: VecDeque<GameId>,
    /// Its tournament games without an accepted result.
    outstanding: usize,
    paused: bool,
}

#[derive(Debug)]
struct Worker {
    seen: Instant,
    /// Games it plays at once: its weight in the split of a generation.
    threads: u32,
    rank: Rank,
    /// The engines it has: it is leased only games of those.
    engines: EngineSet,
    /// Games it holds that another worker's result settled: it is told
    /// with its next lease.
    cancelled: Vec<GameId>,
    /// An untrusted worker's probation ([`Scheduler::set_probation`]):
    /// how many more of its results must be agreed with before it is
    /// trusted. `None`: no bound.
    probation: Option<u32>,
}

/// What a run's queue has for a worker (`Scheduler::next_for`).
enum Next {
    Game(GameId),
    /// A game, which the lease's bound has no room for: it stays queued.
    Full,
    None,
}

/// Games leased to a worker, and the games of its earlier leases it need
/// not play any more.
#[derive(Debug)]
pub struct Lease<G> {
    pub games: Vec<(GameId, G)>,
    pub cancelled: Vec<GameId>,
}

/// Whether a worker may report a game.
#[derive(Debug, PartialEq)]
pub enum Holding<'a, G> {
    /// It holds (or held) the game, which is still waiting for its result.
    Held(&'a G),
    /// The game waits for its result, but was never leased to this worker.
    NotHeld,
    /// The scheduler has no such game (settled already, or never queued).
    Unknown,
}

/// A game settled by an accepted result.
#[derive(Debug, PartialEq)]
pub struct Settled<G> {
    pub run: RunId,
    pub queue: Queue,
    pub game: G,
    /// Whether it was its run's last outstanding tournament game: the
    /// generation can close.
    pub generation_in: bool,
    /// The other workers that held a copy (told to drop it).
    pub others: Vec<WorkerId>,
}

/// The live workers of each rank (`Rank as usize`), for each engine a game
/// may ask for (`None`: any).
type RankCounts = HashMap<Option<Engine>, [usize; 3]>;

#[derive(Debug)]
pub struct Scheduler<G> {
    lease: Duration,
    runs: BTreeMap<RunId, RunQueue>,
    games: HashMap<GameId, Entry<G>>,
    exhibitions: VecDeque<GameId>,
    checks: VecDeque<GameId>,
    workers: HashMap<WorkerId, Worker>,
    /// The run served last, so concurrent runs share the workers (`None`:
    /// none yet).
    cursor: Option<RunId>,
    /// No lease runs out before this (`None`: none is out). A lower bound:
    /// heartbeats only push deadlines later. [`Scheduler::expire`] scans
    /// the games only once it has passed, not at every lease.
    earliest: Option<Instant>,
    /// Copies lent to idle workers at the end of a generation, ever.
    backups: u64,
    /// Leases handed back at once because their worker left, was revoked,
    /// quarantined or forgotten, ever ([`Scheduler::leases_returned`]).
    returned: u64,
    /// Games put in a queue since the start ([`Scheduler::queued_total`]).
    queued: u64,
    /// The leases out, in all and by worker: kept as leases are given and
    /// taken back, so that a lease's allowance does not count every game.
    tally: Tally,
    /// The threads of the live workers, counted at the time given: counted
    /// again once the time has moved on by [`LIVE_RECOUNT`], or at once
    /// when a worker joins, leaves or is heard from after a silence (a
    /// lease's allowance read it by counting every worker).
    live_threads: Option<(Instant, u64)>,
    /// The live workers by rank, for each engine a game may ask for
    /// (`Rank as usize`), counted with the live threads: whether a held
    /// game may go to a worker is then a look at its voters, not a walk
    /// over every worker (which made a lease of a thousand workers' held
    /// games cost a thousand looks a game).
    live_ranks: Option<(Instant, RankCounts)>,
    /// Each run's engine ([`Scheduler::set_engine`]), given to its games as
    /// they are queued.
    engines: HashMap<RunId, Engine>,
}

impl<G: Clone> Scheduler<G> {
    /// A scheduler whose leases last `lease` without a heartbeat.
    pub fn new(lease: Duration) -> Scheduler<G> {
        Scheduler {
            lease,
            runs: BTreeMap::new(),
            games: HashMap::new(),
            exhibitions: VecDeque::new(),
            checks: VecDeque::new(),
            workers: HashMap::new(),
            cursor: None,
            earliest: None,
            backups: 0,
            returned: 0,
            queued: 0,
            tally: Tally::default(),
            live_threads: None,
            live_ranks: None,
            engines: HashMap::new(),
        }
    }

    /// Run `run`'s games are computed by `engine`: set before its games are
    /// queued (a game queued before is leased only to workers with every
    /// engine).
    pub fn set_engine(&mut self, run: RunId, engine: Engine) {
        self.live_ranks = None;
        self.engines.insert(run, engine);
    }

    /// `worker` has only `engines` (a worker joins with every engine of
    /// this build): it is leased games of those alone.
    pub fn set_engines(&mut self, worker: &WorkerId, engines: EngineSet) {
        self.live_ranks = None;
        if let Some(w) = self.workers.get_mut(worker) {
            w.engines = engines;
        }
    }

    fn entry(&self, run: RunId, queue: Queue, game: G) -> Entry<G> {
        Entry::new(run, queue, game, self.engines.get(&run).copied())
    }

    /// Whether `worker` has the engine of `e`.
    fn can_play(&self, worker: &WorkerId, e: &Entry<G>) -> bool {
        let has = self
            .workers
            .get(worker)
            .map_or(EngineSet::ALL, |w| w.engines);
        has_engine(has, e.engine)
    }

    /// A worker joins, playing `threads` games at once.
    pub fn join(&mut self, worker: &WorkerId, threads: u32, rank: Rank, now: Instant) {
        self.live_threads = None;
        self.live_ranks = None;
        self.workers.insert(
            worker.clone(),
            Worker {
                seen: now,
                threads: threads.max(1),
                rank,
                engines: EngineSet::ALL,
                cancelled: Vec::new(),
                probation: None,
            },
        );
    }

    /// `worker` is on probation (`Some(n)`: n more of its results must be
    /// agreed with before its word counts alone) or not (`None`). A worker
    /// on probation is leased no game nobody has played yet beyond n less
    /// the games it holds and those where its result waits for another
    /// worker's: its first results wait for second opinions, so a worker
    /// handed a full batch before it earns trust makes as many games to
    /// play again (64 workers taking 64 games each made a fifth of a run's
    /// games second plays: docs/RELIABILITY.md §3a). Games that wait for a
    /// second opinion it may still play, as any worker may.
    pub fn set_probation(&mut self, worker: &WorkerId, probation: Option<u32>) {
        if let Some(w) = self.workers.get_mut(worker) {
            w.probation = probation;
        }
    }

    /// How many games nobody has played yet `worker` may still be leased
    /// (`None`: no bound).
    fn fresh_allowed(&self, worker: &WorkerId) -> Option<usize> {
        let w = self.workers.get(worker)?;
        if w.rank != Rank::Untrusted {
            return None;
        }
        let voting = self.tally.voting_of(worker);
        debug_assert_eq!(
            voting,
            self.games
                .values()
                .filter(|e| e.voted.contains(worker))
                .count(),
            "the tally of {worker}'s results waiting is what counting them would give"
        );
        // Results it gave in a paused run wait for nobody can play them
        // while it is paused: they do not hold the worker back (else a
        // fleet on probation would stand still beside a paused run).
        let paused = if voting > 0 && self.runs.values().any(|r| r.paused) {
            self.games
                .values()
                .filter(|e| {
                    e.voted.contains(worker) && self.runs.get(&e.run).is_some_and(|r| r.paused)
                })
                .count()
        } else {
            0
        };
        let waiting = voting - paused + self.tally.held_by(worker);
        w.probation.map(|p| (p as usize).saturating_sub(waiting))
    }

    /// How far `worker`'s word counts (`None`: it never joined, or is
    /// quarantined). The one place a worker's rank is kept.
    pub fn rank(&self, worker: &WorkerId) -> Option<Rank> {
        self.workers.get(worker).map(|w| w.rank)
    }

    /// When the next lease runs out, if one is out: the engine sleeps until
    /// then (or until something happens) and calls [`Scheduler::expire`],
    /// instead of polling. A lower bound (a heartbeat may have pushed that
    /// lease later): at worst one wake-up finds nothing to expire.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.earliest
    }

    /// A worker earned (or lost) trust.
    pub fn set_rank(&mut self, worker: &WorkerId, rank: Rank) {
        self.live_ranks = None;
        if let Some(w) = self.workers.get_mut(worker) {
            w.rank = rank;
        }
    }

    /// A quarantined worker: forgotten, its leases handed back to the
    /// front of their queues, its held results void (the engine drops
    /// them). It cannot lease or report again.
    pub fn quarantine(&mut self, worker: &WorkerId) {
        self.drop_workers(&HashSet::from([worker.clone()]), true);
    }

    /// The games `worker` holds that another worker's result settled since
    /// it was last told (a lease tells them too): a stream pushes them as
    /// they come, not with its next lease.
    pub fn take_cancelled(&mut self, worker: &WorkerId) -> Vec<GameId> {
        self.workers
            .get_mut(worker)
            .map(|w| std::mem::take(&mut w.cancelled))
            .unwrap_or_default()
    }

    /// A worker that left (its stream ended): forgotten at once, its leases
    /// back at the front of their queues; a result it gave that waits for
    /// another worker's word stays, and counts if another agrees.
    pub fn leave(&mut self, worker: &WorkerId) {
        self.drop_workers(&HashSet::from([worker.clone()]), false);
    }

    /// A worker cut off (its credential revoked): forgotten like a
    /// quarantined one, its leases back at the front of their queues, but
    /// nothing it reported is judged a lie.
    pub fn revoke(&mut self, worker: &WorkerId) {
        self.drop_workers(&HashSet::from([worker.clone()]), true);
    }

    /// Forgets the workers not heard from for [`DEPARTED_AFTER`] lease
    /// lengths (they left without a word: their leases ran out long ago),
    /// so that workers that come and go leave nothing behind. A held
    /// result of one still waits for a second opinion (the referee keeps
    /// it); a departed worker that calls again is unknown and must join
    /// again. Returns those forgotten, in order.
    pub fn forget_departed(&mut self, now: Instant) -> Vec<WorkerId> {
        let Some(cutoff) = now.checked_sub(self.lease * DEPARTED_AFTER) else {
            return Vec::new();
        };
        let gone: HashSet<WorkerId> = self
            .workers
            .iter()
            .filter(|(_, w)| w.seen <= cutoff)
            .map(|(id, _)| id.clone())
            .collect();
        if gone.is_empty() {
            return Vec::new();
        }
        self.drop_workers(&gone, false);
        let mut gone: Vec<WorkerId> = gone.into_iter().collect();
        gone.sort();
        gone
    }

    /// When the worker heard from longest ago will count as departed
    /// (`None`: no worker).
    pub fn next_departure(&self) -> Option<Instant> {
        let oldest = self.workers.values().map(|w| w.seen).min()?;
        Some(oldest + self.lease * DEPARTED_AFTER)
    }

    /// Forgets `gone`: their leases go back to the front of their queues,
    /// they hold no game and no copy, and (`votes`) their held results no
    /// longer keep a game from them.
    fn drop_workers(&mut self, gone: &HashSet<WorkerId>, votes: bool) {
        self.live_threads = None;
        self.live_ranks = None;
        for w in gone {
            self.workers.remove(w);
        }
        let mut back: Vec<(RunId, GameId, Queue)> = Vec::new();
        let Scheduler { games, tally, .. } = self;
        for (id, e) in games.iter_mut() {
            if e.lease.as_ref().is_some_and(|(w, _)| gone.contains(w)) {
                tally.take(*id, e);
                back.push((e.run, *id, e.queue));
            }
            e.holders.retain(|w| !gone.contains(w));
            if votes {
                e.voted.retain(|w| !gone.contains(w));
            }
            if e.backup.as_ref().is_some_and(|w| gone.contains(w)) {
                tally.unlend(*id, e);
            }
        }
        if votes {
            for w in gone {
                tally.voting.remove(w);
            }
        }
        self.returned += self.requeue_front(back) as u64;
    }

    /// `worker`'s result for `game` is held until another worker's agrees:
    /// its lease ends, and the game waits at the front of its queue for a
    /// worker that has not played it. `false` if `worker` does not hold it.
    pub fn claim(&mut self, worker: &WorkerId, game: GameId) -> bool {
        let Some(e) = self.games.get_mut(&game) else {
            return false;
        };
        if !e.holders.contains(worker) {
            return false;
        }
        if e.voted.insert(worker.clone()) {
            self.tally.vote(worker);
        }
        if e.lease.as_ref().is_some_and(|(w, _)| w == worker) {
            self.tally.take(game, e);
        }
        let (run, queue, leased) = (e.run, e.queue, e.lease.is_some());
        let waiting = match queue {
            Queue::Tournament => self
                .runs
                .get(&run)
                .is_some_and(|r| r.pending.contains(&game)),
            Queue::Exhibition => self.exhibitions.contains(&game),
            Queue::Check => self.checks.contains(&game),
        };
        if !waiting && !leased {
            self.requeue_front(vec![(run, game, queue)]);
        }
        true
    }

    /// Forgets the queued games `drop` names (a rolled-back run's
    /// exhibitions of generations that are played again).
    pub fn forget(&mut self, mut drop: impl FnMut(GameId, RunId, &G) -> bool) {
        let Scheduler { games, tally, .. } = self;
        games.retain(|id, e| {
            let keep = !drop(*id, e.run, &e.game);
            if !keep {
                tally.removed(*id, e);
            }
            keep
        });
    }

    /// Forgets one queued game.
    pub fn forget_game(&mut self, id: GameId) {
        if let Some(e) = self.games.remove(&id) {
            self.tally.removed(id, &e);
        }
    }

    pub fn knows(&self, worker: &WorkerId) -> bool {
        self.workers.contains_key(worker)
    }

    /// `worker` was heard from (its leases are not extended: that is
    /// [`Scheduler::heartbeat`]). `false` if it is unknown.
    pub fn seen(&mut self, worker: &WorkerId, now: Instant) -> bool {
        let lease = self.lease;
        match self.workers.get_mut(worker) {
            Some(w) => {
                if !live_at(w, lease, now) {
                    // Back after a silence: it counts among the live again.
                    self.live_threads = None;
                    self.live_ranks = None;
                }
                w.seen = now;
                true
            }
            None => false,
        }
    }

    /// The games of `run` waiting to be leased for the first time.
    pub fn waiting(&self, run: RunId) -> usize {
        self.runs.get(&run).map_or(0, |r| r.pending.len())
    }

    /// The run of game `id`, if the scheduler holds it.
    pub fn run_of(&self, id: GameId) -> Option<RunId> {
        self.games.get(&id).map(|e| e.run)
    }

    /// Whether game `id` is queued (or leased) and not settled.
    pub fn queued(&self, id: GameId) -> bool {
        self.games.contains_key(&id)
    }

    /// A sign of life: every lease `worker` holds runs for another full
    /// lease length. `false` if the worker is unknown.
    pub fn heartbeat(&mut self, worker: &WorkerId, now: Instant) -> bool {
        if !self.seen(worker, now) {
            return false;
        }
        let deadline = now + self.lease;
        let Scheduler { games, tally, .. } = self;
        for id in tally.games_of(worker) {
            if let Some(e) = games.get_mut(&id)
                && let Some((w, d)) = &mut e.lease
                && w == worker
            {
                *d = deadline;
            }
        }
        true
    }

    /// Queues a run's (next) generation: `games`, its tournament games
    /// without a result, in the order planned. Whatever the run had
    /// waiting before is replaced. `paused: None` keeps the run's pause
    /// state (a new run starts running).
    pub fn start_generation(
        &mut self,
        run: RunId,
        paused: Option<bool>,
        games: impl IntoIterator<Item = (GameId, G)>,
    ) {
        let paused = paused.unwrap_or_else(|| self.runs.get(&run).is_some_and(|r| r.paused));
        let mut pending = VecDeque::new();
        for (id, game) in games {
            pending.push_back(id);
            let entry = self.entry(run, Queue::Tournament, game);
            if let Some(old) = self.games.insert(id, entry) {
                self.tally.removed(id, &old);
            }
        }
        self.queued += pending.len() as u64;
        self.runs.insert(
            run,
            RunQueue {
                outstanding: pending.len(),
                pending,
                paused,
            },
        );
    }

    /// Queues an exhibition game of `run` behind the others. A game queued
    /// already is left as it is (`false`).
    pub fn queue_exhibition(&mut self, run: RunId, id: GameId, game: G) -> bool {
        if self.games.contains_key(&id) {
            return false;
        }
        let entry = self.entry(run, Queue::Exhibition, game);
        self.games.insert(id, entry);
        self.exhibitions.push_back(id);
        self.queued += 1;
        true
    }

    /// Stops (or resumes) leasing a run's tournament games.
    pub fn set_paused(&mut self, run: RunId, paused: bool) {
        if let Some(r) = self.runs.get_mut(&run) {
            r.paused = paused;
        }
    }

    /// Whether a run's tournament games are held back (`false` for a run
    /// it does not know).
    pub fn is_paused(&self, run: RunId) -> bool {
        self.runs.get(&run).is_some_and(|r| r.paused)
    }

    /// Queues a check of `game`, whose result from `voter` already counts:
    /// another worker plays it again. Workers that still hold a copy
    /// (`holders`) may report it: their result is the check. `false` if the
    /// game is queued still.
    pub fn queue_check(
        &mut self,
        run: RunId,
        id: GameId,
        game: G,
        voter: &WorkerId,
        holders: &[WorkerId],
    ) -> bool {
        if self.games.contains_key(&id) {
            return false;
        }
        let mut e = self.entry(run, Queue::Check, game);
        e.voted.insert(voter.clone());
        self.tally.vote(voter);
        e.holders.extend(holders.iter().cloned());
        self.games.insert(id, e);
        self.checks.push_back(id);
        self.queued += 1;
        true
    }

    /// Checks queued or in play.
    pub fn checks_pending(&self) -> usize {
        self.games
            .values()
            .filter(|e| e.queue == Queue::Check)
            .count()
    }

    /// The checks of `run`'s results queued or in play.
    pub fn checks_of(&self, run: RunId) -> Vec<GameId> {
        self.games
            .iter()
            .filter(|(_, e)| e.queue == Queue::Check && e.run == run)
            .map(|(id, _)| *id)
            .collect()
    }

    /// Forgets a run that finished, failed or is rolled back; its tournament
    /// games are void (its exhibition games and checks stand).
    pub fn remove_run(&mut self, run: RunId) {
        self.runs.remove(&run);
        let Scheduler { games, tally, .. } = self;
        games.retain(|id, e| {
            let keep = e.run != run || e.queue != Queue::Tournament;
            if !keep {
                tally.removed(*id, e);
            }
            keep
        });
    }

    /// The runs whose current generation has every result in (and that are
    /// not paused): the engine closes them.
    pub fn generations_in(&self) -> Vec<RunId> {
        self.runs
            .keys()
            .copied()
            .filter(|id| self.generation_in(*id))
            .collect()
    }

    /// Whether run `run`'s generation is in (see [`Scheduler::generations_in`]).
    pub fn generation_in(&self, run: RunId) -> bool {
        self.runs
            .get(&run)
            .is_some_and(|r| r.outstanding == 0 && !r.paused)
    }

    /// Leases up to `max` games to `worker`, taking them from the running
    /// runs in turn, then from the exhibitions. `None` if the worker is
    /// unknown (it must join again). A run's waiting games come before any
    /// copy lent at another run's barrier ([`Scheduler::lend_backup`]: only
    /// a worker given nothing is lent one), so that concurrent runs fill
    /// each other's barriers.
    pub fn lease(&mut self, worker: &WorkerId, max: usize, now: Instant) -> Option<Lease<G>> {
        self.lease_within(worker, max, now, &mut |_| true)
    }

    /// [`Scheduler::lease`], taking a game only while `fits` says it does
    /// (it is asked once a game, in the order they are taken, and may
    /// count what it was shown): the caller's bound on what one lease may
    /// carry, such as its genomes' bytes. The first game is always taken,
    /// whatever `fits` says, so a game too big for the bound is still
    /// played. A game that does not fit stays queued, in its place.
    pub fn lease_within(
        &mut self,
        worker: &WorkerId,
        max: usize,
        now: Instant,
        fits: &mut dyn FnMut(&G) -> bool,
    ) -> Option<Lease<G>> {
        self.lease_bounded(worker, max, now, fits, true)
    }

    /// [`Scheduler::lease_within`], where the first game too is taken only
    /// if it fits: for a caller whose worker still holds games, whose
    /// bound (such as the genomes the worker keeps) frees as they finish.
    /// No game fitting, nothing is leased (nor a backup copy lent).
    pub fn lease_fitting(
        &mut self,
        worker: &WorkerId,
        max: usize,
        now: Instant,
        fits: &mut dyn FnMut(&G) -> bool,
    ) -> Option<Lease<G>> {
        self.lease_bounded(worker, max, now, fits, false)
    }

    fn lease_bounded(
        &mut self,
        worker: &WorkerId,
        max: usize,
        now: Instant,
        fits: &mut dyn FnMut(&G) -> bool,
        first_always: bool,
    ) -> Option<Lease<G>> {
        if !self.seen(worker, now) {
            return None;
        }
        self.expire(now);
        self.count_live_ranks(now);
        let (allowed, held) = self.allowance(worker, now);
        let max = max.min(allowed);
        let mut fresh = self.fresh_allowed(worker);
        let mut taken = Vec::new();
        // `fits` said no: nothing more is taken.
        let mut full = false;
        let ids: Vec<RunId> = self
            .runs
            .iter()
            .filter(|(_, r)| !r.paused && !r.pending.is_empty())
            .map(|(id, _)| *id)
            .collect();
        let rank = self.workers.get(worker).map_or(Rank::Untrusted, |w| w.rank);
        if !ids.is_empty() {
            // Start after the run served last; one game a run a round
            // until the batch is full.
            let start = ids
                .iter()
                .position(|id| Some(*id) > self.cursor)
                .unwrap_or(0);
            let mut order: Vec<RunId> = ids[start..].iter().chain(&ids[..start]).copied().collect();
            while taken.len() < max && !order.is_empty() && !full {
                let mut next = Vec::with_capacity(order.len());
                for id in order {
                    if taken.len() >= max || full {
                        next.push(id);
                        continue;
                    }
                    let first = first_always && taken.is_empty();
                    let mut fits_first = |g: &G| {
                        let ok = fits(g);
                        first || ok
                    };
                    match self.next_for(id, worker, rank, now, &mut fresh, &mut fits_first) {
                        Next::Game(game) => {
                            taken.push((id, game));
                            next.push(id);
                        }
                        Next::Full => {
                            full = true;
                            next.push(id);
                        }
                        Next::None => {}
                    }
                }
                order = next;
            }
            if let Some((last, _)) = taken.last() {
                self.cursor = Some(*last);
            }
        }
        let mut games: Vec<GameId> = taken.into_iter().map(|(_, game)| game).collect();
        // Checks next, to workers that have not played them; then
        // exhibition games fill what the tournaments leave, for workers
        // whose word counts.
        if !full {
            full = self.take_queued(
                Queue::Check,
                worker,
                rank,
                now,
                max,
                &mut games,
                fits,
                first_always,
            );
        }
        if !full && rank >= Rank::Trusted {
            self.take_queued(
                Queue::Exhibition,
                worker,
                rank,
                now,
                max,
                &mut games,
                fits,
                first_always,
            );
        }
        let deadline = now + self.lease;
        let mut leased: Vec<(GameId, G)> = games
            .iter()
            .filter_map(|id| {
                let e = self.games.get_mut(id)?;
                self.tally.give(*id, e, worker, deadline);
                self.earliest = Some(self.earliest.map_or(deadline, |t| t.min(deadline)));
                e.holders.insert(worker.clone());
                Some((*id, e.game.clone()))
            })
            .collect();
        if leased.is_empty() && max > 0 && held == 0 && fresh != Some(0) && (first_always || !full)
        {
            leased.extend(self.lend_backup(worker));
        }
        let cancelled = self
            .workers
            .get_mut(worker)
            .map(|w| std::mem::take(&mut w.cancelled))
            .unwrap_or_default();
        Some(Lease {
            games: leased,
            cancelled,
        })
    }

    /// Takes games from the checks' or the exhibitions' queue onto
    /// `games`, in order, while there are fewer than `max` and `fits` says
    /// the next one fits (the first game of a lease does if
    /// `first_always`). What `worker` may not play, or has no room for,
    /// stays queued in its place; ids settled while they waited are
    /// dropped. Returns whether `fits` said no.
    #[allow(clippy::too_many_arguments)]
    fn take_queued(
        &mut self,
        from: Queue,
        worker: &WorkerId,
        rank: Rank,
        now: Instant,
        max: usize,
        games: &mut Vec<GameId>,
        fits: &mut dyn FnMut(&G) -> bool,
        first_always: bool,
    ) -> bool {
        let checks = from == Queue::Check;
        let mut queue = std::mem::take(if checks {
            &mut self.checks
        } else {
            &mut self.exhibitions
        });
        let mut passed = Vec::new();
        let mut full = false;
        while games.len() < max && !full {
            let Some(game) = queue.pop_front() else {
                break;
            };
            match self.games.get(&game) {
                Some(e)
                    if self.can_play(worker, e)
                        && (!checks || self.may_check(e, worker, rank, now)) =>
                {
                    // Asked of every game taken: it may count them.
                    if fits(&e.game) || (first_always && games.is_empty()) {
                        games.push(game);
                    } else {
                        full = true;
                        passed.push(game);
                    }
                }
                Some(_) => passed.push(game),
                None => {}
            }
        }
        for game in passed.into_iter().rev() {
            queue.push_front(game);
        }
        *(if checks {
            &mut self.checks
        } else {
            &mut self.exhibitions
        }) = queue;
        full
    }

    /// The first game of run `run`'s queue `worker` may play: not one whose
    /// result it gave already, and a game held for a check goes to a worker
    /// of the best rank among the live workers that have not played it.
    fn next_for(
        &mut self,
        run: RunId,
        worker: &WorkerId,
        rank: Rank,
        now: Instant,
        fresh: &mut Option<usize>,
        fits: &mut dyn FnMut(&G) -> bool,
    ) -> Next {
        loop {
            let Some(r) = self.runs.get(&run) else {
                return Next::None;
            };
            let Some(index) = r.pending.iter().position(|id| {
                // A game settled meanwhile is dropped below.
                self.games.get(id).is_none_or(|e| {
                    self.can_play(worker, e)
                        && self.may_check(e, worker, rank, now)
                        && (*fresh != Some(0) || !e.voted.is_empty())
                })
            }) else {
                return Next::None;
            };
            let id = r.pending[index];
            if let Some(e) = self.games.get(&id)
                && !fits(&e.game)
            {
                return Next::Full;
            }
            let Some(game) = self
                .runs
                .get_mut(&run)
                .and_then(|r| r.pending.remove(index))
            else {
                return Next::None;
            };
            if let Some(e) = self.games.get(&game) {
                if e.voted.is_empty()
                    && let Some(n) = fresh
                {
                    *n = n.saturating_sub(1);
                }
                return Next::Game(game);
            }
        }
    }

    /// The best rank among the live workers `voted` leaves out that could
    /// play `game` (that have its engine; any worker, if the scheduler no
    /// longer holds the game).
    pub fn best_live_rank(&self, game: GameId, voted: &[&WorkerId], now: Instant) -> Option<Rank> {
        let engine = self.games.get(&game).map(|e| e.engine);
        self.workers
            .iter()
            .filter(|(w, k)| {
                !voted.contains(w)
                    && self.live(k, now)
                    && engine.is_none_or(|en| has_engine(k.engines, en))
            })
            .map(|(_, k)| k.rank)
            .max()
    }

    /// Whether `worker` (of `rank`) may play `e`: any game nobody gave a
    /// result for yet; a game others gave results for only if it did not,
    /// and it is of the best rank among the live workers that did not.
    fn may_check(&self, e: &Entry<G>, worker: &WorkerId, rank: Rank, now: Instant) -> bool {
        if e.voted.is_empty() {
            return true;
        }
        if e.voted.contains(worker) {
            return false;
        }
        // With the live workers counted by rank: a worker of a better rank
        // that did not play the game is one of those counted beyond the
        // voters.
        if let Some(counts) = self
            .live_ranks
            .as_ref()
            .and_then(|(_, by)| by.get(&e.engine))
        {
            let better: usize = counts[rank as usize + 1..].iter().sum();
            if better == 0 {
                return true;
            }
            let better_voters = e
                .voted
                .iter()
                .filter(|v| {
                    self.workers.get(*v).is_some_and(|k| {
                        k.rank > rank && self.live(k, now) && has_engine(k.engines, e.engine)
                    })
                })
                .count();
            return better_voters >= better;
        }
        // Of the workers that could play it (a better-ranked worker
        // without its engine must not hold it back).
        let best = self
            .workers
            .iter()
            .filter(|(w, k)| {
                !e.voted.contains(*w) && self.live(k, now) && has_engine(k.engines, e.engine)
            })
            .map(|(_, k)| k.rank)
            .max()
            .unwrap_or(rank);
        rank >= best
    }

    /// Puts games back at the front of their queues, in the order planned.
    /// Returns how many went back (a tournament game of a run removed
    /// meanwhile does not).
    fn requeue_front(&mut self, mut back: Vec<(RunId, GameId, Queue)>) -> usize {
        back.sort_by_key(|(run, id, _)| (*run, *id));
        let mut requeued = 0;
        for (run, game, queue) in back.into_iter().rev() {
            match queue {
                Queue::Exhibition => self.exhibitions.push_front(game),
                Queue::Check => self.checks.push_front(game),
                Queue::Tournament => match self.runs.get_mut(&run) {
                    Some(r) => r.pending.push_front(game),
                    None => continue,
                },
            }
            requeued += 1;
        }
        self.queued += requeued as u64;
        requeued
    }

    /// Games put in a queue since the start (a generation's, an exhibition,
    /// a check, a game back from a lease, a vote or a worker gone): while it
    /// stays the same, no worker can lease more than before except by
    /// giving results of its own.
    pub fn queued_total(&self) -> u64 {
        self.queued
    }

    /// Whether `worker` may report `game`.
    pub fn holding(&self, worker: &WorkerId, game: GameId) -> Holding<'_, G> {
        match self.games.get(&game) {
            Some(e) if e.holders.contains(worker) => Holding::Held(&e.game),
            Some(_) => Holding::NotHeld,
            None => Holding::Unknown,
        }
    }

    /// Accepts `worker`'s result for `game`, which it holds: the game is
    /// settled, and whoever else holds a copy is told to drop it. `None` if
    /// the worker does not hold it (see [`Scheduler::holding`]).
    pub fn accept(&mut self, worker: &WorkerId, game: GameId, now: Instant) -> Option<Settled<G>> {
        self.seen(worker, now);
        if !self
            .games
            .get(&game)
            .is_some_and(|e| e.holders.contains(worker))
        {
            return None;
        }
        let e = self.games.remove(&game)?;
        self.tally.removed(game, &e);
        for other in e.holders.iter().filter(|h| *h != worker) {
            if let Some(w) = self.workers.get_mut(other) {
                w.cancelled.push(game);
            }
        }
        let mut generation_in = false;
        if e.queue == Queue::Tournament
            && let Some(r) = self.runs.get_mut(&e.run)
        {
            // A leased game is never also queued (a lease that ends puts
            // it back): only a game not leased can wait in the queue, and
            // the queue is searched only then (a search a result was a
            // scan of every game waiting).
            debug_assert!(e.lease.is_none() || !r.pending.contains(&game));
            if e.lease.is_none() {
                r.pending.retain(|g| *g != game);
            }
            r.outstanding = r.outstanding.saturating_sub(1);
            generation_in = r.outstanding == 0;
        }
        let others = e.holders.iter().filter(|h| *h != worker).cloned().collect();
        Some(Settled {
            run: e.run,
            queue: e.queue,
            game: e.game,
            generation_in,
            others,
        })
    }

    /// Hands the leases that ran out by `now` back to the front of their
    /// queues (in the order planned). Their holders may still report them.
    /// Returns how many ran out.
    pub fn expire(&mut self, now: Instant) -> usize {
        if self.earliest.is_none_or(|t| now < t) {
            return 0;
        }
        let mut back: Vec<(RunId, GameId, Queue)> = Vec::new();
        let mut earliest: Option<Instant> = None;
        let Scheduler { games, tally, .. } = self;
        for (id, e) in games.iter_mut() {
            match &e.lease {
                Some((_, deadline)) if *deadline <= now => {
                    if let Some((worker, _)) = tally.take(*id, e) {
                        tracing::info!(game = id.get(), %worker, "lease expired; the game goes back to the queue");
                    }
                    back.push((e.run, *id, e.queue));
                }
                Some((_, deadline)) => {
                    earliest = Some(earliest.map_or(*deadline, |t| t.min(*deadline)));
                }
                None => {}
            }
        }
        self.earliest = earliest;
        self.requeue_front(back)
    }

    /// Workers seen within a lease length of `now`.
    pub fn workers_seen(&self, now: Instant) -> usize {
        self.workers.values().filter(|w| self.live(w, now)).count()
    }

    /// Copies of games lent to idle workers at the end of a generation
    /// (backup copies), since it started.
    pub fn backups_lent(&self) -> u64 {
        self.backups
    }

    /// Leases handed back to their queues at once, since the start,
    /// because their worker left (a stream that closed), was revoked or
    /// quarantined, or was forgotten: each such game is leased again (a
    /// lease that ran out is counted by [`Scheduler::expire`] instead).
    pub fn leases_returned(&self) -> u64 {
        self.returned
    }

    /// Workers joined and not forgotten (quarantined or departed), live
    /// or not.
    pub fn workers_known(&self) -> usize {
        self.workers.len()
    }

    /// Games leased and not reported.
    pub fn leases_outstanding(&self) -> usize {
        self.tally.leased
    }

    fn live(&self, w: &Worker, now: Instant) -> bool {
        live_at(w, self.lease, now)
    }

    /// The threads of the workers live at `now` (at least 1), recounted at
    /// most every [`LIVE_RECOUNT`] unless a worker came or went.
    fn live_threads(&mut self, now: Instant) -> u64 {
        if let Some((at, threads)) = self.live_threads
            && now >= at
            && now.saturating_duration_since(at) < LIVE_RECOUNT
        {
            return threads;
        }
        let cutoff = now.checked_sub(self.lease);
        let threads = self
            .workers
            .values()
            .filter(|w| cutoff.is_none_or(|c| w.seen > c))
            .map(|w| u64::from(w.threads))
            .sum::<u64>()
            .max(1);
        self.live_threads = Some((now, threads));
        threads
    }

    /// Counts the live workers by rank for each engine a queued game asks
    /// for (at most every [`LIVE_RECOUNT`], or at once when a worker came,
    /// went or changed rank).
    fn count_live_ranks(&mut self, now: Instant) {
        if let Some((at, _)) = &self.live_ranks
            && now >= *at
            && now.saturating_duration_since(*at) < LIVE_RECOUNT
        {
            return;
        }
        let asked: HashSet<Option<Engine>> = self.engines.values().map(|e| Some(*e)).collect();
        let mut by: HashMap<Option<Engine>, [usize; 3]> = HashMap::new();
        for key in asked.into_iter().chain([None]) {
            let mut counts = [0; 3];
            for w in self.workers.values() {
                if self.live(w, now) && has_engine(w.engines, key) {
                    counts[w.rank as usize] += 1;
                }
            }
            by.insert(key, counts);
        }
        self.live_ranks = Some((now, by));
    }

    /// How many games `worker` may lease now, and how many it holds.
    ///
    /// A generation ends when its last game does, and games differ in
    /// length by a factor of a hundred, so the batches shrink as the
    /// generation runs out (guided self-scheduling: a batch is at most the
    /// waiting games over twice the threads of the live workers, the last
    /// ones one at a time), and no worker holds more than its share, by
    /// threads, of the games left, leased or not (a batch it has not started
    /// is a batch another worker cannot play).
    fn allowance(&mut self, worker: &WorkerId, now: Instant) -> (usize, usize) {
        let total_threads = self.live_threads(now);
        let mine = self.workers.get(worker).map_or(1, |w| u64::from(w.threads));
        let (leased, held) = (self.tally.leased as u64, self.tally.held_by(worker) as u64);
        #[cfg(debug_assertions)]
        {
            // The tally is what counting every game would give.
            let counted = self.games.values().filter(|e| e.lease.is_some()).count();
            let mine = self
                .games
                .values()
                .filter(|e| e.lease.as_ref().is_some_and(|(w, _)| w == worker))
                .count();
            debug_assert_eq!((leased, held), (counted as u64, mine as u64));
        }
        let waiting: usize = self
            .runs
            .values()
            .filter(|r| !r.paused)
            .map(|r| r.pending.len())
            .sum::<usize>()
            + self.exhibitions.len()
            + self.checks.len();
        let left = waiting as u64 + leased;
        // This worker's own threads count even if its last visit is old.
        let total_threads = total_threads.max(mine);
        let guided = (waiting as u64 * mine).div_ceil(2 * total_threads).max(1);
        let share = (left * mine).div_ceil(total_threads).saturating_sub(held);
        (guided.min(share) as usize, held as usize)
    }

    /// At the end of a generation, when `worker` holds nothing and no game
    /// waits: a copy of a tournament game another worker holds and has not
    /// reported, the one queued last (the likeliest not to be started
    /// yet), once per game and one at a time per worker. Whichever result
    /// comes first is accepted; the other holder is told to drop its copy.
    /// A generation then ends when its last game could end on any worker,
    /// not when one worker's queue does.
    ///
    /// The candidates are the tally's index of leased tournament games
    /// without a copy, newest first, and the workers lent one are the
    /// tally's too: an idle worker's ask takes the first candidate it may
    /// play, not a walk over every game (which, asked by thousands of idle
    /// workers at a generation's end, was a quarter of the coordinator's
    /// CPU at 4,096 connections).
    fn lend_backup(&mut self, worker: &WorkerId) -> Option<(GameId, G)> {
        debug_assert_eq!(
            self.tally.lent.contains(worker),
            self.games
                .values()
                .any(|e| e.backup.as_ref() == Some(worker)),
            "the workers lent a copy are those the games name"
        );
        if self.tally.lent.contains(worker) {
            return None;
        }
        let runs = &self.runs;
        let engines = self
            .workers
            .get(worker)
            .map_or(EngineSet::ALL, |w| w.engines);
        let may_lend = |e: &Entry<G>| {
            has_engine(engines, e.engine)
                && !e.voted.contains(worker)
                && !runs.get(&e.run).is_some_and(|r| r.paused)
                && !e.holders.contains(worker)
                && e.lease.as_ref().is_some_and(|(w, _)| w != worker)
        };
        #[cfg(debug_assertions)]
        {
            // The index holds exactly the leased tournament games without
            // a copy.
            let mut walked: Vec<GameId> = self
                .games
                .iter()
                .filter(|(_, e)| {
                    e.queue == Queue::Tournament && e.backup.is_none() && e.lease.is_some()
                })
                .map(|(id, _)| *id)
                .collect();
            walked.sort();
            let indexed: Vec<GameId> = self.tally.lendable.iter().copied().collect();
            debug_assert_eq!(walked, indexed, "the index of games a copy may be lent of");
        }
        let id = self
            .tally
            .lendable
            .iter()
            .rev()
            .copied()
            .find(|id| self.games.get(id).is_some_and(&may_lend))?;
        let e = self.games.get_mut(&id)?;
        self.tally.lend(id, e, worker);
        e.holders.insert(worker.clone());
        self.backups += 1;
        Some((id, e.game.clone()))
    }
}

/// Whether a worker with `engines` may play a game of `engine` (`None`: its
/// run's engine was never set, so only a worker with every engine may).
fn has_engine(engines: EngineSet, engine: Option<Engine>) -> bool {
    match engine {
        Some(engine) => engines.contains(engine),
        None => engines == EngineSet::ALL,
    }
}

/// Leases out, in all and by worker ([`Scheduler`]'s `tally`).
#[derive(Debug, Default)]
struct Tally {
    leased: usize,
    /// The games each worker holds a lease of (so that a heartbeat touches
    /// its own, not every game).
    held: HashMap<WorkerId, HashSet<GameId>>,
    /// How many games each worker gave a result for that are still here
    /// (waiting for another worker's, or checked).
    voting: HashMap<WorkerId, usize>,
    /// The leased tournament games no idle worker was lent a copy of:
    /// those [`Scheduler::lend_backup`] may lend, newest last.
    lendable: BTreeSet<GameId>,
    /// The workers lent a copy of a game still here (one at a time each).
    lent: HashSet<WorkerId>,
}

impl Tally {
    /// `e` is leased to `worker` until `deadline` (a lease it had ends).
    fn give<G>(&mut self, id: GameId, e: &mut Entry<G>, worker: &WorkerId, deadline: Instant) {
        self.take(id, e);
        e.lease = Some((worker.clone(), deadline));
        self.leased += 1;
        self.held.entry(worker.clone()).or_default().insert(id);
        if e.queue == Queue::Tournament && e.backup.is_none() {
            self.lendable.insert(id);
        }
    }

    /// `e`'s lease (of game `id`), if it has one, ends.
    fn take<G>(&mut self, id: GameId, e: &mut Entry<G>) -> Option<(WorkerId, Instant)> {
        let lease = e.lease.take()?;
        self.forget(id, &lease.0);
        self.lendable.remove(&id);
        Some(lease)
    }

    /// `worker`'s lease of game `id` ended (its entry is gone or lost the
    /// lease).
    fn forget(&mut self, id: GameId, worker: &WorkerId) {
        self.leased = self.leased.saturating_sub(1);
        if let Some(games) = self.held.get_mut(worker) {
            games.remove(&id);
            if games.is_empty() {
                self.held.remove(worker);
            }
        }
    }

    /// `e` (game `id`) leaves the scheduler: its lease, if any, with it.
    fn removed<G>(&mut self, id: GameId, e: &Entry<G>) {
        if let Some((w, _)) = &e.lease {
            self.forget(id, w);
            self.lendable.remove(&id);
        }
        if let Some(w) = &e.backup {
            self.lent.remove(w);
        }
        for w in &e.voted {
            if let Some(n) = self.voting.get_mut(w) {
                *n = n.saturating_sub(1);
                if *n == 0 {
                    self.voting.remove(w);
                }
            }
        }
    }

    /// `worker` is lent a copy of `e` (game `id`), which another holds.
    fn lend<G>(&mut self, id: GameId, e: &mut Entry<G>, worker: &WorkerId) {
        e.backup = Some(worker.clone());
        self.lendable.remove(&id);
        self.lent.insert(worker.clone());
    }

    /// `e`'s copy (of game `id`) is no longer lent: its worker is gone, and
    /// a copy may be lent again while the game is leased.
    fn unlend<G>(&mut self, id: GameId, e: &mut Entry<G>) {
        if let Some(w) = e.backup.take() {
            self.lent.remove(&w);
        }
        if e.queue == Queue::Tournament && e.lease.is_some() {
            self.lendable.insert(id);
        }
    }

    /// `worker` gave a result for a game still here.
    fn vote(&mut self, worker: &WorkerId) {
        *self.voting.entry(worker.clone()).or_default() += 1;
    }

    fn voting_of(&self, worker: &WorkerId) -> usize {
        self.voting.get(worker).copied().unwrap_or(0)
    }

    fn held_by(&self, worker: &WorkerId) -> usize {
        self.held.get(worker).map_or(0, HashSet::len)
    }

    /// The games `worker` holds a lease of.
    fn games_of(&self, worker: &WorkerId) -> impl Iterator<Item = GameId> + '_ {
        self.held.get(worker).into_iter().flatten().copied()
    }
}

/// Whether `w` was heard from within a lease length of `now`.
fn live_at(w: &Worker, lease: Duration, now: Instant) -> bool {
    now.checked_sub(lease).is_none_or(|cutoff| w.seen > cutoff)
}

/// How stale the count of live workers' threads may be (it sizes batches:
/// a worker gone silent a moment ago still counts until the next recount).
const LIVE_RECOUNT: Duration = Duration::from_millis(10);

impl<G> Entry<G> {
    fn new(run: RunId, queue: Queue, game: G, engine: Option<Engine>) -> Entry<G> {
        Entry {
            run,
            queue,
            game,
            engine,
            lease: None,
            holders: HashSet::new(),
            backup: None,
            voted: HashSet::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(name: &str) -> WorkerId {
        WorkerId::new(name)
    }

    fn g(id: i64) -> GameId {
        GameId::new(id)
    }

    const LEASE: Duration = Duration::from_secs(30);

    fn at(t0: Instant, seconds: u64) -> Instant {
        t0 + Duration::from_secs(seconds)
    }

    /// One run of `n` games (named by their ids) and the given workers
    /// (threads each), at time `t0`.
    fn scheduler(n: i64, workers: &[(&str, u32)], t0: Instant) -> Scheduler<i64> {
        let mut s = Scheduler::new(LEASE);
        for (name, threads) in workers {
            s.join(&w(name), *threads, Rank::Local, t0);
        }
        s.start_generation(RunId::new(1), None, (0..n).map(|id| (g(id), id)));
        s
    }

    fn ids(lease: &Lease<i64>) -> Vec<i64> {
        lease.games.iter().map(|(id, _)| id.get()).collect()
    }

    #[test]
    fn a_bounded_lease_stops_at_its_bound_and_leaves_the_rest_queued_in_order() {
        let t0 = Instant::now();
        let mut s = scheduler(20, &[("a", 1)], t0);
        // A bound of 10 "bytes", each game weighing its id + 1.
        let bounded = |s: &mut Scheduler<i64>, worker: &str, bound: i64| {
            let mut used = 0;
            let lease = s.lease_within(&w(worker), 8, t0, &mut |game: &i64| {
                used += game + 1;
                used <= bound
            });
            ids(&lease.unwrap())
        };
        // 1 + 2 + 3 + 4 = 10 fit; the fifth would not.
        assert_eq!(bounded(&mut s, "a", 10), [0, 1, 2, 3]);
        // The first game is taken whatever the bound says.
        assert_eq!(bounded(&mut s, "a", 0), [4]);
        // What did not fit is next, in its place.
        assert_eq!(ids(&s.lease(&w("a"), 2, t0).unwrap()), [5, 6]);
        // Within its share (7 of the 13 left), a roomy bound holds back none.
        assert_eq!(bounded(&mut s, "a", 100), [7, 8, 9, 10, 11, 12, 13]);
    }

    #[test]
    fn a_lease_that_must_fit_takes_no_first_game_that_does_not() {
        let t0 = Instant::now();
        let mut s = scheduler(4, &[("a", 1), ("b", 1)], t0);
        let mut asked = 0;
        let lease = s
            .lease_fitting(&w("a"), 8, t0, &mut |_: &i64| {
                asked += 1;
                false
            })
            .unwrap();
        assert!(ids(&lease).is_empty(), "nothing fits: nothing is leased");
        assert_eq!(asked, 1, "it stops at the first that does not fit");
        // The game stays first in its place, for a or another worker.
        assert_eq!(ids(&s.lease(&w("b"), 1, t0).unwrap()), [0]);
        let lease = s
            .lease_fitting(&w("a"), 2, t0, &mut |game: &i64| *game < 2)
            .unwrap();
        assert_eq!(ids(&lease), [1]);
    }

    #[test]
    fn an_expired_lease_goes_to_another_worker_and_both_may_report() {
        let t0 = Instant::now();
        let mut s = scheduler(1, &[("a", 1), ("b", 1)], t0);
        assert_eq!(ids(&s.lease(&w("a"), 8, t0).unwrap()), [0]);
        // Before the lease runs out, nothing is left for b but a copy.
        let b = s.lease(&w("b"), 8, at(t0, 29)).unwrap();
        assert_eq!(ids(&b), [0], "b is lent a copy");
        let mut s = scheduler(1, &[("a", 1), ("b", 1)], t0);
        s.lease(&w("a"), 8, t0).unwrap();
        s.heartbeat(&w("b"), at(t0, 29));
        assert_eq!(s.expire(at(t0, 29)), 0);
        assert_eq!(
            s.expire(at(t0, 30)),
            1,
            "it runs out after one lease length"
        );
        assert_eq!(ids(&s.lease(&w("b"), 8, at(t0, 31)).unwrap()), [0]);
        assert_eq!(
            s.holding(&w("a"), g(0)),
            Holding::Held(&0),
            "a may still report"
        );
        let settled = s.accept(&w("a"), g(0), at(t0, 32)).unwrap();
        assert!(settled.generation_in);
        assert_eq!(s.generations_in(), [RunId::new(1)]);
        assert_eq!(s.holding(&w("b"), g(0)), Holding::Unknown);
        assert!(s.accept(&w("b"), g(0), at(t0, 33)).is_none());
        assert_eq!(s.lease(&w("b"), 8, at(t0, 34)).unwrap().cancelled, [g(0)]);
    }

    #[test]
    fn a_worker_that_leaves_gives_its_games_back_at_once_not_at_expiry() {
        let t0 = Instant::now();
        let mut s = scheduler(2, &[("a", 1), ("b", 1)], t0);
        assert_eq!(ids(&s.lease(&w("a"), 1, t0).unwrap()), [0]);
        // Its stream ended a second later: long before its lease ran out,
        // the game is b's (a whole game, not a copy), and nothing expires.
        s.leave(&w("a"));
        assert_eq!(s.leases_returned(), 1, "its one game, handed back");
        let first = ids(&s.lease(&w("b"), 8, at(t0, 1)).unwrap());
        assert_eq!(first[0], 0, "a's game first: {first:?}");
        let mut all = first;
        all.extend(ids(&s.lease(&w("b"), 8, at(t0, 1)).unwrap()));
        assert_eq!(all, [0, 1], "then the rest");
        // a's lease would have run out at 30 s (b's, a second later).
        assert_eq!(s.expire(at(t0, 30)), 0, "nothing of a's is left to expire");
        assert_eq!(s.holding(&w("a"), g(0)), Holding::NotHeld);
        assert!(
            s.lease(&w("a"), 8, at(t0, 2)).is_none(),
            "a must join again"
        );
    }

    #[test]
    fn a_worker_on_probation_is_leased_only_what_it_needs_to_earn_trust_and_plays_others_games() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        for name in ["u", "v"] {
            s.join(&w(name), 1, Rank::Untrusted, t0);
            s.set_probation(&w(name), Some(3));
        }
        s.start_generation(RunId::new(1), None, (0..100).map(|id| (g(id), id)));
        // Three results to earn trust: three games, whatever it asks for.
        let first = ids(&s.lease(&w("u"), 64, t0).unwrap());
        assert_eq!(first, [0, 1, 2]);
        assert!(ids(&s.lease(&w("u"), 64, t0).unwrap()).is_empty());
        // Its results wait for another worker's: still nothing new.
        for id in &first {
            assert!(s.claim(&w("u"), g(*id)));
        }
        assert!(ids(&s.lease(&w("u"), 64, at(t0, 1)).unwrap()).is_empty());
        // v plays u's games first (they wait at the front), then three of
        // its own.
        let mut v = ids(&s.lease(&w("v"), 64, at(t0, 1)).unwrap());
        v[..3].sort();
        assert_eq!(v, [0, 1, 2, 3, 4, 5], "{v:?}");
        for id in &v[3..] {
            assert!(s.claim(&w("v"), g(*id)));
        }
        // u plays v's: games with a result waiting are not bounded.
        let mut replicas = ids(&s.lease(&w("u"), 64, at(t0, 2)).unwrap());
        replicas.sort();
        assert_eq!(replicas, [3, 4, 5]);
        // u's first three settled, one agreed with so far (two to go):
        // two new games.
        for id in &first {
            assert!(s.accept(&w("v"), g(*id), at(t0, 2)).is_some());
        }
        s.set_probation(&w("u"), Some(2));
        for id in [3, 4, 5] {
            assert!(s.accept(&w("u"), g(id), at(t0, 2)).is_some());
        }
        assert_eq!(ids(&s.lease(&w("u"), 64, at(t0, 3)).unwrap()), [6, 7]);
        // Its results in a paused run do not hold it back: a second run's
        // games go to it while the first is paused.
        for id in [6, 7] {
            assert!(s.claim(&w("u"), g(id)));
        }
        s.set_probation(&w("u"), Some(2));
        assert!(ids(&s.lease(&w("u"), 64, at(t0, 3)).unwrap()).is_empty());
        s.set_paused(RunId::new(1), true);
        s.start_generation(RunId::new(2), None, (200..210).map(|id| (g(id), id)));
        assert_eq!(ids(&s.lease(&w("u"), 64, at(t0, 3)).unwrap()), [200, 201]);
        s.set_paused(RunId::new(1), false);
        // Trusted: a worker's share, as any.
        s.set_rank(&w("u"), Rank::Trusted);
        s.set_probation(&w("u"), None);
        assert!(s.lease(&w("u"), 64, at(t0, 3)).unwrap().games.len() > 10);
    }

    #[test]
    fn a_worker_is_leased_only_games_of_the_engines_it_has() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("old"), 4, Rank::Trusted, t0);
        s.set_engines(&w("old"), EngineSet::only(Engine::V1));
        s.join(&w("new"), 1, Rank::Trusted, t0);
        s.set_engine(RunId::new(1), Engine::V1);
        s.set_engine(RunId::new(2), Engine::V2);
        s.start_generation(RunId::new(1), None, (0..2).map(|id| (g(id), id)));
        s.start_generation(RunId::new(2), None, (10..13).map(|id| (g(id), id)));
        s.queue_exhibition(RunId::new(2), g(20), 20);
        // A run whose engine was never set: only a worker with every engine.
        s.start_generation(RunId::new(3), None, [(g(30), 30)]);
        let old = ids(&s.lease(&w("old"), 8, t0).unwrap());
        assert_eq!(old, [0, 1], "the old worker gets engine 1's games alone");
        // Idle with games of engine 2 out to nobody: it is lent no copy of
        // them, nor of the exhibition.
        let again = s.lease(&w("old"), 8, at(t0, 1)).unwrap();
        assert!(ids(&again).is_empty(), "{:?}", ids(&again));
        // (One thread: a game at a time while others wait.)
        let mut new = Vec::new();
        for _ in 0..6 {
            for id in ids(&s.lease(&w("new"), 8, at(t0, 2)).unwrap()) {
                s.accept(&w("new"), g(id), at(t0, 2));
                new.push(id);
            }
        }
        new.sort();
        // (And a copy of a game the old worker holds, which it may play.)
        assert_eq!(new, [1, 10, 11, 12, 20, 30]);
        // A check of an engine-2 game waits for a worker that has it.
        assert!(s.queue_check(RunId::new(2), g(10), 10, &w("new"), &[]));
        assert!(ids(&s.lease(&w("old"), 8, at(t0, 4)).unwrap()).is_empty());
        // Even once its first lease runs out: nothing of engine 2.
        let late = s.lease(&w("old"), 8, at(t0, 40)).unwrap();
        assert!(ids(&late).iter().all(|id| *id < 10), "{:?}", ids(&late));
    }

    /// A worker of the release before engine 3 (engines 1 and 2) is
    /// leased no engine-3 game; one with every engine is.
    #[test]
    fn a_worker_without_engine_3_is_leased_no_engine_3_game() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("before"), 4, Rank::Trusted, t0);
        s.set_engines(
            &w("before"),
            EngineSet::of_numbers([Engine::V1.number(), Engine::V2.number()]),
        );
        s.join(&w("now"), 4, Rank::Trusted, t0);
        s.set_engine(RunId::new(1), Engine::V3);
        s.start_generation(RunId::new(1), None, (0..3).map(|id| (g(id), id)));
        assert!(ids(&s.lease(&w("before"), 8, t0).unwrap()).is_empty());
        let now = ids(&s.lease(&w("now"), 8, t0).unwrap());
        assert!(!now.is_empty() && now.iter().all(|id| *id < 3), "{now:?}");
    }

    /// A held engine-2 result goes to another worker that has engine 2,
    /// even when a better-ranked worker is live that lacks it (it would
    /// otherwise wait for that worker forever); and an idle worker without
    /// a game's engine is lent no copy of it.
    #[test]
    fn a_worker_without_the_engine_holds_nothing_back() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("u1"), 1, Rank::Untrusted, t0);
        s.join(&w("u2"), 1, Rank::Untrusted, t0);
        s.join(&w("old"), 1, Rank::Trusted, t0);
        s.set_engines(&w("old"), EngineSet::only(Engine::V1));
        s.set_engine(RunId::new(1), Engine::V2);
        s.start_generation(RunId::new(1), None, [(g(0), 0)]);
        assert_eq!(ids(&s.lease(&w("u1"), 8, t0).unwrap()), [0]);
        // The old worker is idle while u1 plays: no copy for it.
        assert!(ids(&s.lease(&w("old"), 8, at(t0, 1)).unwrap()).is_empty());
        // u1's result is held: the game waits for a second opinion.
        assert!(s.claim(&w("u1"), g(0)));
        assert_eq!(
            s.best_live_rank(g(0), &[&w("u1")], at(t0, 2)),
            Some(Rank::Untrusted)
        );
        assert_eq!(ids(&s.lease(&w("u2"), 8, at(t0, 2)).unwrap()), [0]);
    }

    #[test]
    fn a_heartbeat_keeps_a_lease() {
        let t0 = Instant::now();
        let mut s = scheduler(1, &[("a", 1)], t0);
        s.lease(&w("a"), 8, t0).unwrap();
        for t in (20..200).step_by(20) {
            assert!(s.heartbeat(&w("a"), at(t0, t)));
            assert_eq!(s.expire(at(t0, t + 1)), 0);
        }
        assert!(!s.heartbeat(&w("nobody"), t0));
        assert!(s.lease(&w("nobody"), 8, t0).is_none());
    }

    /// `expire` scans only once the earliest deadline may have passed;
    /// heartbeats push deadlines past that bound, and the scan finds them.
    #[test]
    fn expiry_is_exact_with_heartbeats_between_scans() {
        let t0 = Instant::now();
        let mut s = scheduler(2, &[("a", 1), ("b", 1)], t0);
        s.lease(&w("a"), 1, t0).unwrap();
        s.lease(&w("b"), 1, at(t0, 10)).unwrap();
        assert!(s.heartbeat(&w("a"), at(t0, 20)));
        assert_eq!(s.expire(at(t0, 30)), 0, "a's lease runs to 50 now");
        assert_eq!(s.expire(at(t0, 40)), 1, "b's, from 10, ran out at 40");
        assert_eq!(s.expire(at(t0, 49)), 0);
        assert_eq!(s.expire(at(t0, 50)), 1);
        assert_eq!(s.expire(at(t0, 500)), 0, "nothing is leased");
    }

    #[test]
    fn a_game_is_reported_only_by_a_worker_that_held_it() {
        let t0 = Instant::now();
        let mut s = scheduler(2, &[("a", 1), ("b", 1)], t0);
        let a = ids(&s.lease(&w("a"), 1, t0).unwrap());
        assert_eq!(s.holding(&w("b"), g(a[0])), Holding::NotHeld);
        assert!(s.accept(&w("b"), g(a[0]), t0).is_none());
        assert_eq!(s.holding(&w("a"), g(99)), Holding::Unknown);
        assert!(s.accept(&w("a"), g(a[0]), t0).is_some());
    }

    #[test]
    fn batches_shrink_and_no_worker_holds_more_than_its_share() {
        let t0 = Instant::now();
        let mut s = scheduler(100, &[("a", 1), ("b", 3)], t0);
        // a's share: a quarter of what is left; the batch: the waiting games
        // over twice the threads.
        let a = s.lease(&w("a"), 1000, t0).unwrap();
        assert_eq!(a.games.len(), 13, "100 waiting × 1 / (2 × 4), rounded up");
        let b = s.lease(&w("b"), 1000, t0).unwrap();
        assert_eq!(b.games.len(), 33, "87 × 3 / 8");
        // a holds 13 of 100 left: its share is 25, so at most 12 more.
        let again = s.lease(&w("a"), 1000, t0).unwrap();
        assert_eq!(again.games.len(), 7, "54 × 1 / 8");
        // The last games go one at a time.
        let mut s = scheduler(3, &[("a", 1), ("b", 1)], t0);
        assert_eq!(s.lease(&w("a"), 8, t0).unwrap().games.len(), 1);
        assert_eq!(s.lease(&w("b"), 8, t0).unwrap().games.len(), 1);
    }

    #[test]
    fn a_worker_not_seen_for_a_lease_length_does_not_count_in_the_split() {
        let t0 = Instant::now();
        let mut s = scheduler(40, &[("a", 1), ("gone", 7)], t0);
        // At t0 + 31 s "gone" is not live: a's share is all of it.
        assert_eq!(s.workers_seen(at(t0, 31)), 0);
        assert_eq!(s.lease(&w("a"), 1000, at(t0, 31)).unwrap().games.len(), 20);
        assert_eq!(s.workers_seen(at(t0, 31)), 1);
    }

    #[test]
    fn concurrent_runs_take_turns_and_exhibitions_come_last() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("a"), 1, Rank::Local, t0);
        s.start_generation(RunId::new(1), None, (0..4).map(|id| (g(id), id)));
        s.start_generation(RunId::new(2), None, (10..14).map(|id| (g(id), id)));
        assert!(s.queue_exhibition(RunId::new(1), g(99), 99));
        assert!(!s.queue_exhibition(RunId::new(1), g(99), 99), "queued once");
        let mut order = Vec::new();
        for t in 0..9 {
            let lease = s.lease(&w("a"), 1, at(t0, t)).unwrap();
            for (id, _) in lease.games {
                order.push(id.get());
                s.accept(&w("a"), id, at(t0, t));
            }
        }
        assert_eq!(order, [0, 10, 1, 11, 2, 12, 3, 13, 99]);
        assert_eq!(s.generations_in(), [RunId::new(1), RunId::new(2)]);
    }

    #[test]
    fn a_run_at_its_barrier_is_lent_no_copy_while_another_has_games_waiting() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("a"), 1, Rank::Local, t0);
        s.join(&w("b"), 1, Rank::Local, t0);
        // Run 1 is at its barrier: its one game is in play.
        s.start_generation(RunId::new(1), None, [(g(0), 0)]);
        assert_eq!(ids(&s.lease(&w("a"), 1, t0).unwrap()), [0]);
        s.start_generation(RunId::new(2), None, (10..12).map(|id| (g(id), id)));
        // The idle worker plays run 2's games, not a copy of run 1's.
        assert_eq!(ids(&s.lease(&w("b"), 1, t0).unwrap()), [10]);
        s.accept(&w("b"), g(10), t0);
        assert_eq!(ids(&s.lease(&w("b"), 1, t0).unwrap()), [11]);
        s.accept(&w("b"), g(11), t0);
        assert_eq!(s.backups_lent(), 0);
        // With nothing waiting anywhere, it is lent the copy.
        assert_eq!(ids(&s.lease(&w("b"), 1, t0).unwrap()), [0]);
        assert_eq!(s.backups_lent(), 1);
    }

    #[test]
    fn a_paused_run_is_not_leased_nor_lent_and_its_games_stay_queued() {
        let t0 = Instant::now();
        let mut s = scheduler(2, &[("a", 1), ("b", 1)], t0);
        assert_eq!(s.lease(&w("a"), 1, t0).unwrap().games.len(), 1);
        assert!(!s.is_paused(RunId::new(1)));
        s.set_paused(RunId::new(1), true);
        assert!(s.is_paused(RunId::new(1)) && !s.is_paused(RunId::new(9)));
        assert!(
            s.lease(&w("b"), 8, t0).unwrap().games.is_empty(),
            "no copy either"
        );
        s.accept(&w("a"), g(0), t0).unwrap();
        assert!(s.generations_in().is_empty());
        s.set_paused(RunId::new(1), false);
        assert_eq!(ids(&s.lease(&w("b"), 8, t0).unwrap()), [1]);
        // A new generation keeps the pause state.
        s.set_paused(RunId::new(1), true);
        s.start_generation(RunId::new(1), None, [(g(5), 5)]);
        assert!(s.is_paused(RunId::new(1)));
        assert!(s.lease(&w("b"), 8, t0).unwrap().games.is_empty());
    }

    #[test]
    fn an_idle_worker_is_lent_one_copy_of_the_game_queued_last() {
        let t0 = Instant::now();
        let mut s = scheduler(3, &[("a", 3)], t0);
        assert_eq!(ids(&s.lease(&w("a"), 3, t0).unwrap()), [0, 1]);
        assert_eq!(ids(&s.lease(&w("a"), 3, t0).unwrap()), [2]);
        s.join(&w("b"), 1, Rank::Local, t0);
        s.join(&w("c"), 1, Rank::Local, t0);
        assert_eq!(s.backups_lent(), 0);
        assert_eq!(
            ids(&s.lease(&w("b"), 1, t0).unwrap()),
            [2],
            "a copy of the last"
        );
        assert_eq!(s.backups_lent(), 1);
        assert!(
            s.lease(&w("b"), 1, t0).unwrap().games.is_empty(),
            "one at a time"
        );
        assert_eq!(
            ids(&s.lease(&w("c"), 1, t0).unwrap()),
            [1],
            "one copy a game"
        );
        // b's copy comes in first: a is told to drop its own.
        assert!(s.accept(&w("b"), g(2), t0).is_some());
        assert_eq!(s.lease(&w("a"), 3, t0).unwrap().cancelled, [g(2)]);
    }

    #[test]
    fn a_removed_run_voids_its_tournament_games_not_its_exhibitions() {
        let t0 = Instant::now();
        let mut s = scheduler(2, &[("a", 1)], t0);
        s.queue_exhibition(RunId::new(1), g(97), 97);
        s.remove_run(RunId::new(1));
        assert_eq!(s.holding(&w("a"), g(0)), Holding::Unknown);
        assert_eq!(ids(&s.lease(&w("a"), 8, t0).unwrap()), [97]);
        assert!(s.generations_in().is_empty());
    }

    #[test]
    fn a_held_result_waits_for_a_worker_that_has_not_played_the_game() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("u"), 1, Rank::Untrusted, t0);
        s.join(&w("v"), 1, Rank::Untrusted, t0);
        s.start_generation(RunId::new(1), None, [(g(0), 0)]);
        assert_eq!(ids(&s.lease(&w("u"), 1, t0).unwrap()), [0]);
        assert!(s.claim(&w("u"), g(0)), "u's result is held");
        assert!(!s.claim(&w("v"), g(0)), "v does not hold it");
        assert!(
            s.lease(&w("u"), 1, t0).unwrap().games.is_empty(),
            "not to u again"
        );
        assert_eq!(ids(&s.lease(&w("v"), 1, t0).unwrap()), [0]);
        let settled = s.accept(&w("v"), g(0), t0).unwrap();
        assert!(settled.generation_in);
    }

    #[test]
    fn a_check_goes_to_the_best_rank_live_and_exhibitions_to_trusted_workers() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("u"), 1, Rank::Untrusted, t0);
        s.join(&w("v"), 1, Rank::Untrusted, t0);
        s.join(&w("local"), 1, Rank::Local, t0);
        s.start_generation(RunId::new(1), None, [(g(0), 0)]);
        s.lease(&w("u"), 1, t0).unwrap();
        s.claim(&w("u"), g(0));
        // v is untrusted and a local worker is live: the check is not v's.
        assert!(s.lease(&w("v"), 1, t0).unwrap().games.is_empty());
        assert_eq!(s.best_live_rank(g(0), &[&w("u")], t0), Some(Rank::Local));
        assert_eq!(ids(&s.lease(&w("local"), 1, t0).unwrap()), [0]);
        // Once the local worker is gone (not seen for a lease length), v may.
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("local"), 1, Rank::Local, t0);
        s.join(&w("u"), 1, Rank::Untrusted, at(t0, 40));
        s.join(&w("v"), 1, Rank::Untrusted, at(t0, 40));
        s.start_generation(RunId::new(1), None, [(g(0), 0)]);
        s.lease(&w("u"), 1, at(t0, 40)).unwrap();
        s.claim(&w("u"), g(0));
        assert_eq!(ids(&s.lease(&w("v"), 1, at(t0, 41)).unwrap()), [0]);
        // Exhibitions: not for untrusted workers.
        assert!(s.queue_exhibition(RunId::new(1), g(99), 99));
        assert!(s.lease(&w("u"), 8, at(t0, 42)).unwrap().games.is_empty());
        s.set_rank(&w("u"), Rank::Trusted);
        assert_eq!(ids(&s.lease(&w("u"), 8, at(t0, 42)).unwrap()), [99]);
    }

    #[test]
    fn a_check_of_an_accepted_result_is_played_by_another_worker() {
        let t0 = Instant::now();
        let mut s: Scheduler<i64> = Scheduler::new(LEASE);
        s.join(&w("t"), 1, Rank::Trusted, t0);
        s.join(&w("w"), 1, Rank::Trusted, t0);
        s.start_generation(RunId::new(1), None, [(g(0), 0), (g(1), 1)]);
        assert_eq!(ids(&s.lease(&w("t"), 1, t0).unwrap()), [0]);
        assert!(s.accept(&w("t"), g(0), t0).is_some());
        assert!(s.queue_check(RunId::new(1), g(0), 0, &w("t"), &[]));
        assert!(!s.queue_check(RunId::new(1), g(0), 0, &w("t"), &[]), "once");
        assert_eq!(s.checks_pending(), 1);
        // Tournament games first; the check is not t's to play.
        assert_eq!(ids(&s.lease(&w("t"), 2, t0).unwrap()), [1]);
        assert_eq!(ids(&s.lease(&w("w"), 2, t0).unwrap()), [0]);
        assert!(s.accept(&w("w"), g(0), t0).is_some());
        assert_eq!(s.checks_pending(), 0);
        // A finished run's checks stand.
        s.queue_check(RunId::new(1), g(0), 0, &w("w"), &[w("late")]);
        assert_eq!(
            s.holding(&w("late"), g(0)),
            Holding::Held(&0),
            "a copy's holder may report"
        );
        s.remove_run(RunId::new(1));
        assert_eq!(s.checks_pending(), 1);
    }

    /// One worker that plays and reports a hundred times as fast as two
    /// others (a game every 10 ms against one a second) takes most of the
    /// games, but never the others' turn: whenever a slow worker asks while
    /// games wait it is leased one. (That no worker holds more than its
    /// share: `batches_shrink_and_no_worker_holds_more_than_its_share`.)
    #[test]
    fn a_worker_a_hundred_times_faster_does_not_starve_the_others() {
        let t0 = Instant::now();
        let mut s = scheduler(4000, &[("fast", 1), ("slow1", 1), ("slow2", 1)], t0);
        let slow = [w("slow1"), w("slow2")];
        let mut held: [Vec<GameId>; 2] = [Vec::new(), Vec::new()];
        let (mut by_fast, mut by_slow) = (0, [0; 2]);
        let waiting = |s: &Scheduler<i64>| s.runs.values().map(|r| r.pending.len()).sum::<usize>();
        for second in 0..100 {
            let now = at(t0, second);
            // A slow worker reports its game each second, and asks again.
            for (k, worker) in slow.iter().enumerate() {
                for game in held[k].drain(..) {
                    if s.accept(worker, game, now).is_some() {
                        by_slow[k] += 1;
                    }
                }
                let before = waiting(&s);
                let lease = s.lease(worker, 1, now).unwrap();
                assert!(
                    before == 0 || lease.games.len() == 1,
                    "{worker} asked at {second} s with {before} games waiting and got none"
                );
                held[k].extend(lease.games.iter().map(|(id, _)| *id));
            }
            // The fast one: a hundred games a second, one at a time.
            for _ in 0..100 {
                let lease = s.lease(&w("fast"), 1, now).unwrap();
                for (game, _) in lease.games {
                    if s.accept(&w("fast"), game, now).is_some() {
                        by_fast += 1;
                    }
                }
            }
            if s.generation_in(RunId::new(1)) {
                break;
            }
        }
        assert!(s.generation_in(RunId::new(1)));
        assert_eq!(by_fast + by_slow[0] + by_slow[1], 4000);
        assert!(by_fast > by_slow[0] + by_slow[1], "{by_fast} {by_slow:?}");
        assert!(by_slow.iter().all(|&n| n > 0), "{by_slow:?}");
    }

    #[test]
    fn a_worker_silent_for_two_lease_lengths_is_forgotten_and_its_games_go_to_others() {
        let t0 = Instant::now();
        let mut s = scheduler(4, &[("gone", 1), ("b", 1)], t0);
        let held = ids(&s.lease(&w("gone"), 1, t0).unwrap());
        assert_eq!(held, [0]);
        assert_eq!(s.next_departure(), Some(at(t0, 60)));
        // b keeps in touch; "gone" says nothing more.
        for t in [20, 40, 59] {
            assert!(s.heartbeat(&w("b"), at(t0, t)));
            assert!(s.forget_departed(at(t0, t)).is_empty());
        }
        assert_eq!(s.forget_departed(at(t0, 60)), [w("gone")]);
        assert!(!s.knows(&w("gone")));
        assert_eq!(s.holding(&w("gone"), g(0)), Holding::NotHeld);
        assert_eq!(s.next_departure(), Some(at(t0, 59 + 60)));
        // Its game is waiting at the front, for b.
        assert_eq!(s.leases_outstanding(), 0);
        assert_eq!(ids(&s.lease(&w("b"), 1, at(t0, 60)).unwrap()), [0]);
        // A thousand workers that come and go leave none behind.
        for i in 0..1000 {
            s.join(&w(&format!("c{i}")), 1, Rank::Trusted, at(t0, 100));
        }
        assert!(s.heartbeat(&w("b"), at(t0, 150)));
        assert_eq!(s.forget_departed(at(t0, 160)).len(), 1000);
        assert_eq!(s.workers_seen(at(t0, 160)), 1);
        assert!(s.knows(&w("b")));
    }

    #[test]
    fn a_quarantined_worker_loses_its_leases_and_cannot_lease() {
        let t0 = Instant::now();
        let mut s = scheduler(2, &[("liar", 1), ("b", 1)], t0);
        assert_eq!(ids(&s.lease(&w("liar"), 1, t0).unwrap()), [0]);
        s.quarantine(&w("liar"));
        assert!(!s.knows(&w("liar")));
        assert!(s.lease(&w("liar"), 1, t0).is_none());
        assert_eq!(s.holding(&w("liar"), g(0)), Holding::NotHeld);
        assert_eq!(s.leases_outstanding(), 0);
        assert_eq!(
            ids(&s.lease(&w("b"), 2, t0).unwrap()),
            [0],
            "its game comes back first"
        );
    }

    #[derive(Debug, Clone)]
    enum Op {
        Lease(usize, usize),
        Report(usize, usize),
        Claim(usize, usize),
        Wait(u64),
        Heartbeat(usize),
        Revoke(usize),
        Join(usize),
        Forget(i64),
        NextGeneration,
    }

    fn op() -> impl proptest::strategy::Strategy<Value = Op> {
        use proptest::prelude::*;
        prop_oneof![
            4 => (0..4usize, 1..6usize).prop_map(|(w, n)| Op::Lease(w, n)),
            4 => (0..4usize, 0..8usize).prop_map(|(w, i)| Op::Report(w, i)),
            1 => (0..4usize, 0..8usize).prop_map(|(w, i)| Op::Claim(w, i)),
            2 => (1..40u64).prop_map(Op::Wait),
            1 => (0..4usize).prop_map(Op::Heartbeat),
            1 => (0..4usize).prop_map(Op::Revoke),
            1 => (0..4usize).prop_map(Op::Join),
            1 => (0..12i64).prop_map(Op::Forget),
            1 => Just(Op::NextGeneration),
        ]
    }

    proptest::proptest! {
        /// Whatever happens to leases (given, reported, claimed, expired,
        /// lent as copies, their workers revoked or departed, their games
        /// forgotten or replaced by a new generation), the tally the
        /// allowance reads is what counting every game gives, and so are
        /// the index of games a copy may be lent of and the workers lent
        /// one.
        #[test]
        fn the_lease_tally_is_what_counting_the_games_gives(ops in proptest::collection::vec(op(), 1..120)) {
            let t0 = Instant::now();
            let names = ["a", "b", "c", "d"];
            let mut s = scheduler(12, &[("a", 1), ("b", 2), ("c", 1), ("d", 3)], t0);
            let mut now = t0;
            let mut next_id = 12;
            for op in ops {
                match op {
                    Op::Lease(i, n) => {
                        s.lease(&w(names[i]), n, now);
                    }
                    Op::Report(i, k) => {
                        let held: Vec<GameId> = s
                            .games
                            .iter()
                            .filter(|(_, e)| e.holders.contains(&w(names[i])))
                            .map(|(id, _)| *id)
                            .collect();
                        if let Some(game) = held.get(k % held.len().max(1)) {
                            s.accept(&w(names[i]), *game, now);
                        }
                    }
                    Op::Claim(i, k) => {
                        let ids: Vec<GameId> = s.games.keys().copied().collect();
                        if let Some(game) = ids.get(k % ids.len().max(1)) {
                            s.claim(&w(names[i]), *game);
                        }
                    }
                    Op::Wait(secs) => {
                        now += Duration::from_secs(secs);
                        s.expire(now);
                        s.forget_departed(now);
                    }
                    Op::Heartbeat(i) => {
                        s.heartbeat(&w(names[i]), now);
                    }
                    Op::Revoke(i) => s.revoke(&w(names[i])),
                    Op::Join(i) => s.join(&w(names[i]), 1, Rank::Trusted, now),
                    Op::Forget(id) => s.forget_game(g(id)),
                    Op::NextGeneration => {
                        s.start_generation(RunId::new(1), None, (next_id..next_id + 6).map(|id| (g(id), id)));
                        next_id += 6;
                    }
                }
                let counted = s.games.values().filter(|e| e.lease.is_some()).count();
                proptest::prop_assert_eq!(s.tally.leased, counted);
                for name in names {
                    let mine = s
                        .games
                        .values()
                        .filter(|e| e.lease.as_ref().is_some_and(|(x, _)| *x == w(name)))
                        .count();
                    proptest::prop_assert_eq!(s.tally.held_by(&w(name)), mine);
                    let lent = s.games.values().any(|e| e.backup == Some(w(name)));
                    proptest::prop_assert_eq!(s.tally.lent.contains(&w(name)), lent);
                }
                let lendable: BTreeSet<GameId> = s
                    .games
                    .iter()
                    .filter(|(_, e)| e.queue == Queue::Tournament && e.backup.is_none() && e.lease.is_some())
                    .map(|(id, _)| *id)
                    .collect();
                proptest::prop_assert_eq!(&s.tally.lendable, &lendable);
            }
        }
    }

    proptest::proptest! {
        /// Whether a held game may go to a worker is the same, counted by
        /// rank or found by walking every worker: some workers live and
        /// some silent, of every rank, with one engine or both, some of
        /// them voters.
        #[test]
        fn the_count_by_rank_decides_as_the_walk_over_workers_does(
            workers in proptest::collection::vec((0_usize..3, proptest::bool::ANY, 0_usize..3, proptest::bool::ANY), 1..12),
            engine_v2 in proptest::bool::ANY,
        ) {
            let t0 = Instant::now();
            let now = t0 + Duration::from_secs(120);
            let mut s: Scheduler<i64> = Scheduler::new(LEASE);
            let ranks = [Rank::Untrusted, Rank::Trusted, Rank::Local];
            let engines = [
                EngineSet::ALL,
                EngineSet::only(Engine::V1),
                EngineSet::only(Engine::V2),
            ];
            let mut voted = HashSet::new();
            for (i, (rank, live, engine, voter)) in workers.iter().enumerate() {
                let name = w(&format!("w{i}"));
                s.join(&name, 1, ranks[*rank], if *live { now } else { t0 });
                s.set_engines(&name, engines[*engine]);
                if *voter {
                    voted.insert(name);
                }
            }
            let run = RunId::new(1);
            s.set_engine(run, if engine_v2 { Engine::V2 } else { Engine::V1 });
            let mut e = s.entry(run, Queue::Tournament, 0);
            e.voted = voted;
            for (i, (rank, _, _, _)) in workers.iter().enumerate() {
                let name = w(&format!("w{i}"));
                s.live_ranks = None;
                let walked = s.may_check(&e, &name, ranks[*rank], now);
                s.count_live_ranks(now);
                let counted = s.may_check(&e, &name, ranks[*rank], now);
                proptest::prop_assert_eq!(walked, counted, "worker {}", i);
            }
        }
    }
}
