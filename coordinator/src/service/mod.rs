//! The coordinator's engine: around the sans-I/O [`crate::scheduler`] (which
//! games wait, who holds which lease), the results and their storage, and
//! the driver that closes each generation and breeds the next.
//!
//! The database is the truth; this in-memory state is rebuilt from it at
//! start-up (every game of a current generation without a result is
//! pending), so a restart at any moment loses nothing and repeats nothing
//! that was stored.
//!
//! Here: the engine's state and the calls of the API and the workers
//! (runs, leases, genomes), in domain types (`grpc` speaks the wire).
//! Beside it, `results` (the one accept path of every result, its buffer
//! and storage, and the referee's judgement carried out), `generations`
//! (the driver: a generation read, queued, closed and the next one bred;
//! exhibitions planned and queued), `read` (what the API reads, through
//! the engine) and `error` (the engine's one error).

use crate::game::{ExperimentId, GameId, GameKind, GenomeId, Player, RunId, WorkerId};
use crate::scheduler::{Holding, Rank, Scheduler};
use crate::store::{
    AcceptedResult, GameRow, GenerationClose, NewGenome, NewPopulation, PlannedExhibition,
    Recorded, RunRow, RunStatus, Store, StoredResults,
};
use arena::{GameConfig, Outcome, World, WorldSpec};
use evolution::exhibition::{self, Side};
use evolution::{Origin, PlannedGame, RunConfig, Seat, cycle};
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

pub mod clock;
mod closer;
pub mod credentials;
mod error;
mod experiments;
mod generations;
mod memory;
pub mod read;
mod results;
mod sessions;

pub use clock::{Clock, ManualClock, SystemClock};
use dispatch::referee::Referee;
pub use dispatch::referee::{Tally, Verification};
pub use error::EngineError;
use error::{Doing, Present};
pub use experiments::DeletedExperiment;
pub use memory::OpenStream;
use memory::held_bytes;
pub use sessions::StreamWake;

/// What the engine's calls return.
pub type Result<T, E = EngineError> = std::result::Result<T, E>;

/// The largest tick limit any configuration allows (`game.max_ticks`).
const MAX_TICKS_LIMIT: u32 = *arena::config::limits::MAX_TICKS.end();

/// The upper bounds (seconds) of the generation-duration histogram: the
/// paper's run takes a tenth of a second a generation on two cores, a
/// strong recipe's a few seconds, a large population's minutes.
pub const GENERATION_SECONDS_BUCKETS: [f64; 13] = [
    0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 25.0, 60.0, 150.0, 300.0, 900.0,
];

/// The generation-duration histogram.
#[derive(Debug)]
pub struct GenerationSeconds(pub shell::Histogram);

impl Default for GenerationSeconds {
    fn default() -> GenerationSeconds {
        GenerationSeconds(shell::Histogram::new(&GENERATION_SECONDS_BUCKETS))
    }
}

/// The upper bounds (seconds) of the report histogram: a batch of
/// results waits for the next flush (`RESULT_FLUSH`, 25 ms) and its
/// commit; the goal is its acknowledgement within 100 ms.
pub const REPORT_SECONDS_BUCKETS: [f64; 11] = [
    0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];

/// The report histogram.
#[derive(Debug)]
pub struct ReportSeconds(pub shell::Histogram);

impl Default for ReportSeconds {
    fn default() -> ReportSeconds {
        ReportSeconds(shell::Histogram::new(&REPORT_SECONDS_BUCKETS))
    }
}

/// Counters for logs and metrics.
#[derive(Debug, Default)]
pub struct Counters {
    pub games_accepted: AtomicU64,
    pub duplicates: AtomicU64,
    pub violations: AtomicU64,
    pub rejected: AtomicU64,
    pub leases_expired: AtomicU64,
    pub generations: AtomicU64,
    pub rollbacks: AtomicU64,
    /// Tries to write again while the disk was full that failed.
    pub storage_retries_failed: AtomicU64,
    /// Writes that failed and are not tried again now (each one logged):
    /// what they would have stored is stored at a later write or start.
    pub store_errors: AtomicU64,
    /// How long generations took, from their first lease to their close.
    pub generation_seconds: GenerationSeconds,
    /// How long reports took, from their arrival to their answer (a batch
    /// of results judged and what it committed stored): the coordinator's
    /// share of the wait for an acknowledgement.
    pub report_seconds: ReportSeconds,
    /// Time spent closing generations (fitness, breeding, hashing and
    /// storing the next), in microseconds.
    pub close_us: AtomicU64,
    /// The CPU time the writer connection's thread spent storing closes
    /// (and the results in hand they store with them), in nanoseconds:
    /// with the close's own thread's, the CPU a close costs.
    pub close_store_cpu_ns: AtomicU64,
}

/// A game as a worker is given it, in the engine's terms: everything it
/// needs to play the game exactly (`grpc` describes it for the wire, a
/// `v1::GameSpec`, in one place).
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    pub id: GameId,
    /// The world, as the run's configuration names it.
    pub world: Arc<WorldSpec>,
    /// The game as it is played (a tournament game may be shorter than
    /// the games that measure against KB).
    pub game: Arc<GameConfig>,
    pub red: Player,
    pub green: Player,
    pub seed: u64,
    /// Record a replay with this robot's sensor readings.
    pub replay_of: Option<u32>,
}

/// A game as the scheduler holds it for the engine.
#[derive(Debug, Clone)]
struct Game {
    assignment: Assignment,
    /// The generation it belongs to (an exhibition game: whose champion
    /// it plays).
    generation: u32,
    kind: GameKind,
    /// Where a tournament game stands in its run's `current.games`.
    index: Option<usize>,
}

/// One genome of a current population (shared: survivors, the hall of
/// fame and leases hold it without copying).
#[derive(Debug, Clone)]
struct Member {
    hash: GenomeId,
    genome: Arc<neural::Genome>,
}

impl std::borrow::Borrow<neural::Genome> for Member {
    fn borrow(&self) -> &neural::Genome {
        &self.genome
    }
}

impl From<neural::Genome> for Member {
    fn from(genome: neural::Genome) -> Member {
        Member::bred(genome)
    }
}

impl Member {
    /// A genome new to the store (its id is the hash of its JSON).
    fn bred(genome: neural::Genome) -> Member {
        Member::new(evolution::genome_hash(&genome), genome)
    }

    /// This member as the store takes a genome that may be new to it.
    fn to_store(&self, parent: Option<&Member>) -> NewGenome {
        NewGenome::new(
            &self.hash,
            Arc::clone(&self.genome),
            parent.map(|p| (&p.hash, Arc::clone(&p.genome))),
        )
    }

    fn new(hash: GenomeId, genome: neural::Genome) -> Member {
        Member {
            hash,
            genome: Arc::new(genome),
        }
    }
}

/// What a current generation is made of, read from the store at start-up
/// or carried over from the close of the previous generation (then nothing
/// is read back: the database is written, not consulted, on the hot path).
#[derive(Debug)]
struct Generation {
    population: Vec<Member>,
    /// The champions it plays beside its own members (the hall of fame),
    /// with the generation each was champion of.
    hall: Vec<(u32, Member)>,
    /// Its tournament as planned, in (slot, leg) order.
    planned: Vec<PlannedGame>,
    /// Its games, one per planned game and in the same order; results fill
    /// in as they are accepted.
    games: Vec<GameRow>,
    /// The champion of the previous generation (ancestor elitism at the
    /// close of this one); `None` in generation 0.
    ancestor: Option<Member>,
}

impl Generation {
    fn empty() -> Generation {
        Generation {
            population: Vec::new(),
            hall: Vec::new(),
            planned: Vec::new(),
            games: Vec::new(),
            ancestor: None,
        }
    }

    /// The genome id in `seat`.
    fn hash(&self, seat: Seat) -> &GenomeId {
        match seat {
            Seat::Member(s) => &self.population[s].hash,
            Seat::Hall(h) => &self.hall[h].1.hash,
        }
    }
}

#[derive(Debug)]
struct RunState {
    config: RunConfig,
    /// Its training worlds, `world` first.
    worlds: Vec<World>,
    generation: u32,
    /// Its generation is being closed (its games are all in).
    finalizing: bool,
    started: Instant,
    current: Generation,
    /// The bytes its genomes hold (`held_bytes` of `current`).
    held: u64,
    /// Where the audit that comes before its last close stands.
    audit: AuditStage,
    /// Its generation in the traces.
    trace: GenerationTrace,
}

/// A run's generation in the traces (`shell::SPANS`; disabled spans when
/// traces are off): its span, from its games queued to its close stored
/// (a trace's root: the pushes of its games, and the workers' play of
/// them, are its children); its close's, from the moment none of its games
/// waits to be leased to the close stored; and, in the close, the wait for
/// the last games (up to the last result).
#[derive(Debug)]
struct GenerationTrace {
    generation: tracing::Span,
    close: Option<tracing::Span>,
    last_games: Option<tracing::Span>,
}

impl Default for GenerationTrace {
    fn default() -> GenerationTrace {
        GenerationTrace {
            generation: tracing::Span::none(),
            close: None,
            last_games: None,
        }
    }
}

impl GenerationTrace {
    fn new(run: RunId, generation: u32) -> GenerationTrace {
        GenerationTrace {
            generation: tracing::info_span!(
                target: shell::SPANS,
                parent: None,
                "generation",
                evoctf.run = run.get(),
                evoctf.generation = generation,
                evoctf.interrupted = tracing::field::Empty,
            ),
            close: None,
            last_games: None,
        }
    }

    /// The close's span, begun now if it was not.
    fn close(&mut self, run: RunId, generation: u32) -> &tracing::Span {
        self.close.get_or_insert_with(|| {
            tracing::info_span!(
                target: shell::SPANS,
                parent: &self.generation,
                "generation close",
                evoctf.run = run.get(),
                evoctf.generation = generation,
            )
        })
    }
}

/// Begins the close's span, and its wait for the last games, of each run
/// traced none of whose games waits to be leased any more.
fn trace_last_games(runs: &mut BTreeMap<RunId, RunState>, sched: &Scheduler<Game>) {
    if !shell::traces_on() {
        return;
    }
    for (id, r) in runs.iter_mut() {
        if r.trace.close.is_some() || r.trace.generation.is_disabled() || sched.waiting(*id) > 0 {
            continue;
        }
        let close = r.trace.close(*id, r.generation);
        r.trace.last_games = Some(tracing::info_span!(
            target: shell::SPANS,
            parent: close,
            "last games"
        ));
    }
}

/// Where a run's audit stands (docs/RELIABILITY.md §3a, "The audit"): its
/// last generation closes once every worker whose results it rests on has
/// been checked as the audit's rule says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AuditStage {
    /// Not begun (the run is not in its last generation, or its games are
    /// not all in yet).
    NotBegun,
    /// Being begun: its results are read and its checks queued.
    Beginning,
    /// Checks queued; the referee says when they are decided.
    Waiting,
    /// Decided: the last generation may close.
    Done,
}

/// Most genome ids remembered as sent to one worker (a worker's cache is
/// about this size); past it the set starts again, which costs a resend.
const SENT_LIMIT: usize = 4096;

#[derive(Debug)]
struct State {
    /// Which games wait and who holds which.
    sched: Scheduler<Game>,
    runs: BTreeMap<RunId, RunState>,
    /// The id of the next game planned (the coordinator numbers games).
    next_game: i64,
    /// Results accepted and not yet stored, by game, with the sequence
    /// number of their report (a report is acknowledged once every result
    /// it brought is stored).
    unstored: HashMap<GameId, (u64, AcceptedResult)>,
    /// Stored results a check agreed with since, to be marked verified by
    /// the next flush (their reports acknowledged once it is stored, as
    /// results are). One `UPDATE` a report, on the store's one writer,
    /// queued behind every flush and close: at 1,024 workers whose results
    /// were nearly all checked, reports waited up to 27 s for the writer.
    marks: Vec<GameId>,
    accepted_seq: u64,
    /// Genomes already sent to each worker (with a lease): not sent again.
    sent: HashMap<WorkerId, HashSet<GenomeId>>,
    /// Workers waiting in a long poll, each woken by what can give it
    /// games when the queues did not change: its own results (which free
    /// its share) and a copy it held settled by another worker. (Waking
    /// every waiter on every report made a thousand workers lease again
    /// for each report that changed nothing for them.)
    waiting: HashMap<WorkerId, Arc<Notify>>,
    /// The genomes of every current population, by id, ready to send.
    genomes: HashMap<GenomeId, Arc<neural::Genome>>,
    /// Their bytes on the wire (`proto::genome_wire_bytes`), by which a
    /// lease is bounded.
    genome_bytes: HashMap<GenomeId, usize>,
    /// Those of them a stream carried, encoded once for every stream
    /// (`proto::session::encode_genome`).
    encoded: HashMap<GenomeId, Arc<[u8]>>,
    /// Whose word counts: votes, checks, quarantines (ranks are the
    /// scheduler's).
    referee: Referee,
    /// Quarantines whose results the driver has still to discard.
    quarantine_due: Vec<(WorkerId, String)>,
    /// The credential each worker joined with, and the identity it joined
    /// as (a credential's name, or a pool member's); workers that joined
    /// with the operator's token (or none) have none.
    identities: HashMap<WorkerId, credentials::Joined>,
    /// Runs whose generation's close could not be stored (the disk was
    /// full): read again from the store once there is space.
    reload_due: BTreeSet<RunId>,
}

impl State {
    fn new(lease: Duration, verification: Verification, seed: u64) -> State {
        State {
            sched: Scheduler::new(lease),
            referee: Referee::new(verification, seed),
            runs: BTreeMap::new(),
            next_game: 0,
            unstored: HashMap::new(),
            marks: Vec::new(),
            accepted_seq: 0,
            sent: HashMap::new(),
            waiting: HashMap::new(),
            genomes: HashMap::new(),
            genome_bytes: HashMap::new(),
            encoded: HashMap::new(),
            quarantine_due: Vec::new(),
            identities: HashMap::new(),
            reload_due: BTreeSet::new(),
        }
    }
}

/// What the coordinator tells watchers (the dashboard, `/api/events`).
#[derive(Debug, Clone, serde::Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// A generation closed: its statistics are stored.
    Generation {
        run: RunId,
        generation: u32,
        best: f64,
        mean: f64,
        poorest: f64,
        wins: u32,
        positive: u32,
    },
    /// A run was created, paused, resumed, finished or failed.
    Run { run: RunId, status: RunStatus },
    /// A run was deleted.
    Deleted { run: RunId },
    /// A quarantined worker's results had fed closed generations of a run:
    /// it went back from `from` generations done to generation `to`.
    Rollback {
        run: RunId,
        from: u32,
        to: u32,
        worker: WorkerId,
    },
    /// A replay of one of the champion's games of `generation` is stored
    /// (`GET /api/runs/{run}/replay` has it).
    Replay { run: RunId, generation: u32 },
    /// The §V-C evaluation of a run of an experiment is in
    /// (`GET /api/experiments/{id}` has its tallies).
    Evaluated { run: RunId },
    /// An absolute-fitness measurement against the KB controller finished.
    Absolute {
        run: RunId,
        generation: u32,
        win_rate: f64,
        ci95: [f64; 2],
    },
}

/// Games leased to a worker, and the genomes it was not sent before.
#[derive(Debug, Default)]
pub struct Lease {
    pub games: Vec<Assignment>,
    pub genomes: Vec<(GenomeId, Arc<neural::Genome>)>,
    /// Games of this worker's earlier leases it need not play any more.
    pub cancelled: Vec<GameId>,
}

/// What this process knows of a worker beside its stored row
/// ([`Coordinator::standing_of`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Standing {
    /// The credential it joined with (`None`: the shared token, or none).
    pub credential: Option<String>,
    /// How many of its results another worker agreed with (`None`: a
    /// worker of an earlier process, or one forgotten).
    pub agreed: Option<u32>,
    /// Checks its results passed since it was trusted (`None`: not trusted
    /// in this process).
    pub checks_passed: Option<u32>,
}

/// A result as a worker reported it, in the engine's terms (`grpc`
/// converts the wire's `GameResult` into it, once).
#[derive(Debug, Clone, PartialEq)]
pub struct Reported {
    pub game: GameId,
    /// The outcome it claims, checked in itself (a winner, both teams'
    /// values), or why it is none; the engine checks its ticks against
    /// the game's limit.
    pub outcome: std::result::Result<Outcome, String>,
    /// The replay it brought (empty: none).
    pub replay: Vec<u8>,
}

/// One reported result's fate, for the worker: what an acknowledgement
/// means, said exactly.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// It counts, and is committed to the store.
    Committed,
    /// It waits for another worker's word (nothing is stored yet; the
    /// worker need not send it again).
    Held,
    /// Nothing new to store: the result that counts is stored already (or
    /// this was a check of it).
    Duplicate,
    /// Refused, with the reason.
    Rejected(String),
}

#[derive(Debug)]
pub struct Coordinator {
    store: Store,
    state: Mutex<State>,
    wake: Notify,
    /// Woken when games become available to lease (long-polling workers).
    available: Notify,
    pub lease: Duration,
    pub counters: Counters,
    next_worker: AtomicU64,
    pub events: tokio::sync::broadcast::Sender<Event>,
    /// Held by whoever writes results or a generation's close: a close
    /// holds it from queuing the next generation until that is stored, so
    /// no result is written for a game the store does not have yet.
    writing: tokio::sync::Mutex<()>,
    /// The last result sequence number stored (results wait for it).
    stored: tokio::sync::watch::Sender<u64>,
    /// Whether a flush of accepted results is due (one at a time).
    flush_due: std::sync::atomic::AtomicBool,
    /// The database's disk is full: nothing is leased, runs wait for
    /// storage, reads go on; the driver tries again until writes succeed.
    storage_full: std::sync::atomic::AtomicBool,
    /// Presented by the coordinator's own local workers at join (they are
    /// [`Rank::Local`]); random, never leaves the process.
    local_key: String,
    /// The second part of this process's worker ids.
    worker_nonce: u32,
    /// Every instant the engine reads, and every wait it makes.
    clock: Arc<dyn Clock>,
    /// The workers' credentials, as the gRPC door checks them.
    credentials: Arc<credentials::Credentials>,
    /// What the genomes of the runs may hold (none set: no limit).
    memory: std::sync::OnceLock<crate::memory::Budget>,
    /// Workers' streams (protocol 4) open now: each is counted in the
    /// memory budget ([`crate::memory::SESSION_BYTES`]).
    streams: AtomicUsize,
    /// The thread generations are closed on.
    closer: closer::Closer,
}

/// How long accepted results wait to be stored together with others (a
/// generation's close stores those in hand at once). A worker does not wait
/// for its reports' replies, so this costs it nothing; a coordinator killed
/// loses at most this much of unacknowledged work, which is played again.
/// A flush is one transaction of a few statements (of lengths prepared
/// once), so 40 a second cost little; a report is answered within about
/// this long (it was 250 ms, which alone kept a report's answer from
/// ever coming within 100 ms).
pub const RESULT_FLUSH: Duration = Duration::from_millis(25);

/// A long poll's place in `State::waiting`, given up when the poll ends in
/// any way (a worker that hangs up drops its call mid-wait): the entry goes
/// with the last poll of its worker.
struct Waiting<'a> {
    coordinator: &'a Coordinator,
    worker: WorkerId,
    notify: Option<Arc<Notify>>,
}

impl<'a> Waiting<'a> {
    fn new(coordinator: &'a Coordinator, worker: &WorkerId) -> Waiting<'a> {
        let notify = coordinator
            .lock()
            .waiting
            .entry(worker.clone())
            .or_default()
            .clone();
        Waiting {
            coordinator,
            worker: worker.clone(),
            notify: Some(notify),
        }
    }

    /// Woken when this worker's share frees (see `State::waiting`); made
    /// at once, so that a wake-up after this call is not missed.
    fn notified(&self) -> Option<tokio::sync::futures::Notified<'_>> {
        self.notify.as_deref().map(Notify::notified)
    }
}

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        let mut s = self.coordinator.lock();
        // Let go of this poll's share under the lock, so that of two polls
        // ending at once the second sees the first gone.
        if let Some(notify) = self.notify.take() {
            // The map's and this poll's: no other poll of this worker waits.
            if Arc::strong_count(&notify) == 2 {
                s.waiting.remove(&self.worker);
            }
            drop(notify);
        }
    }
}

impl Coordinator {
    /// Loads every unfinished run from the store (verification as by
    /// default).
    pub async fn load(store: Store, lease: Duration) -> Result<Arc<Coordinator>> {
        Coordinator::load_with(store, lease, Verification::default(), Arc::new(SystemClock)).await
    }

    /// Loads every unfinished run from the store, to run on `clock`.
    pub async fn load_with(
        store: Store,
        lease: Duration,
        verification: Verification,
        clock: Arc<dyn Clock>,
    ) -> Result<Arc<Coordinator>> {
        let verification_seed = store.verification_seed().await?;
        // From the operating system's randomness, like a credential's token.
        let local_key = credentials::new_token()?;
        // Worker ids are `w<n>-<this process's nonce>`: unique across
        // restarts (a process id is not: it is 1 in every container), so a
        // stored worker's row, results and quarantine are never another's.
        let nonce = getrandom::u32()
            .map_err(|e| EngineError::Unavailable(format!("no randomness for worker ids: {e}")))?;
        let c = Arc::new(Coordinator {
            store,
            state: Mutex::new(State::new(lease, verification, verification_seed)),
            wake: Notify::new(),
            available: Notify::new(),
            lease,
            counters: Counters::default(),
            next_worker: AtomicU64::new(1),
            events: tokio::sync::broadcast::channel(256).0,
            writing: tokio::sync::Mutex::new(()),
            stored: tokio::sync::watch::channel(0).0,
            flush_due: std::sync::atomic::AtomicBool::new(false),
            storage_full: std::sync::atomic::AtomicBool::new(false),
            local_key,
            worker_nonce: nonce,
            clock,
            credentials: Arc::default(),
            memory: std::sync::OnceLock::new(),
            streams: AtomicUsize::new(0),
            closer: closer::Closer::start()?,
        });
        c.refresh_credentials().await?;
        c.lock().next_game = c.store.next_game_id().await?;
        // A run extended as it finished, whose last generation a crash
        // kept from being opened again: opened now.
        for run in c.store.runs().await? {
            if run.status == RunStatus::Finished && run.generations_done < run.config.generations {
                c.store.extend_run(run.id, run.config.generations).await?;
                tracing::info!(run = %run.id, generations = run.config.generations, "a run extended as it finished goes on");
            }
        }
        for run in c.store.runs().await? {
            if matches!(run.status, RunStatus::Running | RunStatus::Paused) {
                let current = c.read_generation(&run).await?;
                let paused = run.status == RunStatus::Paused;
                c.activate(
                    run.id,
                    &run.config,
                    run.generations_done,
                    Some(paused),
                    current,
                )?;
            }
        }
        let closed = c.store.close_absolutes().await?;
        if closed > 0 {
            tracing::info!(
                closed,
                "absolute-fitness measurements whose games were all in, stored"
            );
        }
        c.queue_stored_exhibitions().await?;
        // An evaluation that cannot be planned keeps no run from going on.
        if let Err(e) = c.plan_evaluations().await {
            tracing::error!(
                error = format!("{e:#}"),
                "cannot plan the evaluations of finished runs now; they are planned at the next run's finish or start-up"
            );
        }
        c.complete_experiments().await?;
        Ok(c)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panic while it is held is a bug, and stops the process
        // (`shell::stop_on_panic`): the state is never taken back from one.
        self.state
            .lock()
            .expect("the state is never held across a panic: a panic stops the process")
    }

    /// Creates a run from a (validated here) configuration and queues its
    /// first generation.
    pub async fn create_run(&self, config: RunConfig) -> Result<RunId> {
        self.create_run_in(config, None).await
    }

    /// The seed genomes a configuration names, each checked to exist and
    /// to fit the run's controllers; a genome named in several places is
    /// read once and held once. Reading stops at the first that would take
    /// the run past the memory limit.
    async fn seed_genomes(&self, config: &RunConfig) -> Result<Vec<Member>> {
        let mut seeds: Vec<Member> = Vec::with_capacity(config.seed_genomes.len());
        let mut read: HashMap<GenomeId, Member> = HashMap::new();
        let mut bytes = 0;
        for (i, hash) in config.seed_genomes.iter().enumerate() {
            let field = format!("seed_genomes[{i}]");
            let missing = || EngineError::invalid(&field, format!("no genome {hash}"));
            let id = GenomeId::parse(&hash.to_ascii_lowercase()).ok_or_else(missing)?;
            if let Some(member) = read.get(&id) {
                seeds.push(member.clone());
                continue;
            }
            let genome = self.store.genome(&id).await?.ok_or_else(missing)?;
            if genome.inputs() != config.game.inputs() || genome.outputs().len() != 2 {
                return Err(EngineError::invalid(
                    &field,
                    format!(
                        "genome {hash} has {} inputs and {} outputs; this run's controllers need {} and 2",
                        genome.inputs(),
                        genome.outputs().len(),
                        config.game.inputs()
                    ),
                ));
            }
            let member = Member::new(id, genome);
            bytes += memory::member_bytes(&member);
            self.check_seeds(bytes, config.generations > 1)?;
            read.insert(id, member.clone());
            seeds.push(member);
        }
        Ok(seeds)
    }

    /// Creates a run (of an experiment, with its arm, if one is named) and
    /// queues its first generation.
    pub(super) async fn create_run_in(
        &self,
        config: RunConfig,
        experiment: Option<(ExperimentId, &str)>,
    ) -> Result<RunId> {
        config
            .validate()
            .map_err(|e| EngineError::invalid(e.field, e.reason))?;
        let seeds = self.seed_genomes(&config).await?;
        let members: Vec<Member> = cycle::initial_population(&config, &seeds)
            .map_err(|e| EngineError::invalid("init", e.to_string()))?;
        let mut distinct = HashSet::new();
        let genomes: Vec<NewGenome> = members
            .iter()
            .filter(|m| distinct.insert(m.hash))
            .map(|m| m.to_store(None))
            .collect();
        let mut current = Generation {
            population: members,
            planned: cycle::tournament(&config, 0, 0),
            ..Generation::empty()
        };
        self.check_new_run(&config, &current)?;
        current.games = self.number_games(&current);
        let hashes: Vec<GenomeId> = current.population.iter().map(|m| m.hash).collect();
        let stored = NewPopulation {
            hashes: &hashes,
            genomes: &genomes,
        };
        let id = self
            .store
            .create_run(&config, &stored, &current.games, experiment)
            .await?;
        self.activate(id, &config, 0, Some(false), current)?;
        tracing::info!(run = %id, name = %config.name, population = config.population, generations = config.generations, "run created");
        let _ = self.events.send(Event::Run {
            run: id,
            status: RunStatus::Running,
        });
        Ok(id)
    }

    /// Pauses or resumes a run. Finished and failed runs stay as they are.
    pub async fn set_paused(&self, id: RunId, paused: bool) -> Result<Option<RunStatus>> {
        let Some(run) = self.store.run(id).await? else {
            return Ok(None);
        };
        if !matches!(run.status, RunStatus::Running | RunStatus::Paused) {
            return Ok(Some(run.status));
        }
        let status = if paused {
            RunStatus::Paused
        } else {
            self.check_resume(id)?;
            RunStatus::Running
        };
        self.store.set_status(id, status, None).await?;
        self.lock().sched.set_paused(id, paused);
        self.wake.notify_one();
        self.available.notify_waiters();
        let _ = self.events.send(Event::Run { run: id, status });
        Ok(Some(status))
    }

    /// Forks run `source` at `generation` into a new run of `config` (the
    /// source's configuration with the caller's changes): it starts from
    /// that generation's population, its hall of fame and its ancestor,
    /// with the source's history before it as its own, and goes on under
    /// its configuration. What would make the population meaningless is
    /// refused with the reason: another population size, sensor sectors
    /// or team size, or a generation the source has no population of.
    /// `None` if there is no such run.
    pub async fn fork_run(
        &self,
        source: RunId,
        generation: u32,
        config: RunConfig,
    ) -> Result<Option<RunId>> {
        // No rollback or deletion of the source while it is copied.
        let _writing = self.writing.lock().await;
        let Some(run) = self.store.run(source).await? else {
            return Ok(None);
        };
        config
            .validate()
            .map_err(|e| EngineError::invalid(e.field, e.reason))?;
        let was = &run.config;
        for (field, from, to) in [
            ("population", was.population, config.population),
            (
                "game.sensor_sectors",
                was.game.sensor_sectors,
                config.game.sensor_sectors,
            ),
            (
                "game.robots_per_team",
                was.game.robots_per_team,
                config.game.robots_per_team,
            ),
        ] {
            if from != to {
                return Err(EngineError::invalid(
                    field,
                    format!(
                        "a fork keeps it ({from} in run {source}): its population is made for it"
                    ),
                ));
            }
        }
        if generation >= config.generations {
            return Err(EngineError::invalid(
                "generations",
                format!(
                    "a fork at generation {generation} must plan more than {generation} generations"
                ),
            ));
        }
        let population: Vec<Member> = self
            .store
            .population(source, generation)
            .await?
            .into_iter()
            .map(|(hash, genome)| Member { hash, genome })
            .collect();
        if population.is_empty() {
            return Err(EngineError::Conflict(format!(
                "run {source} has no population of generation {generation} (it has {} generations done)",
                run.generations_done
            )));
        }
        let mut hall = Vec::new();
        for h in cycle::hall_generations(&config, generation) {
            hall.push((
                h,
                generations::shared(&population, self.champion_of(source, h).await?),
            ));
        }
        let ancestor = match generation.checked_sub(1) {
            Some(previous) => Some(generations::shared(
                &population,
                self.champion_of(source, previous).await?,
            )),
            None => None,
        };
        let mut current = Generation {
            planned: cycle::tournament(&config, generation, hall.len()),
            population,
            hall,
            games: Vec::new(),
            ancestor,
        };
        self.check_new_run(&config, &current)?;
        current.games = self.number_games(&current);
        let id = self
            .store
            .fork_run(source, generation, &config, &current.games)
            .await
            .doing(|| format!("forking run {source} at generation {generation}"))?;
        self.activate(id, &config, generation, Some(false), current)?;
        tracing::info!(run = %id, from = %source, generation, name = %config.name, "run forked");
        let _ = self.events.send(Event::Run {
            run: id,
            status: RunStatus::Running,
        });
        Ok(Some(id))
    }

    /// Sets a run's tags and note (each when given). `None` if there is no
    /// such run.
    pub async fn annotate_run(
        &self,
        id: RunId,
        tags: Option<&[String]>,
        note: Option<&str>,
    ) -> Result<Option<()>> {
        let found = self
            .store
            .annotate_run(id, tags, note)
            .await
            .doing(|| format!("storing the tags and note of run {id}"))?;
        Ok(found.then_some(()))
    }

    /// Raises run `id`'s planned length to `generations`: it goes on as if
    /// it had been planned that long (a finished run's last generation is
    /// closed again, as one with successors). `None` if there is no such
    /// run. Refused for a failed run, for a length not above the planned
    /// one, and while or after a last generation played against
    /// `training.final_opponents` (its tournament would have been another).
    pub async fn extend_run(&self, id: RunId, generations: u32) -> Result<Option<()>> {
        let writing = self.writing.lock().await;
        let Some(run) = self.store.run(id).await? else {
            return Ok(None);
        };
        let planned = run.config.generations;
        if run.status == RunStatus::Failed {
            return Err(EngineError::Conflict(format!(
                "run {id} failed; a failed run is not extended"
            )));
        }
        let mut config = run.config.clone();
        config.generations = generations;
        config
            .validate()
            .map_err(|e| EngineError::invalid(e.field, e.reason))?;
        if generations <= planned {
            return Err(EngineError::Conflict(format!(
                "generations: run {id} is planned {planned} generations long; it can be extended (more than {planned}), not shortened"
            )));
        }
        let finals = run.config.training.final_opponents;
        if finals > 0 && run.generations_done + 1 >= planned {
            return Err(EngineError::Conflict(format!(
                "run {id}'s last generation is played against training.final_opponents = {finals} opponents; \
                 a run planned {generations} generations long would have played it against training.opponents"
            )));
        }
        // What workers reported is stored first: the store is where a
        // reopened generation's exhibitions go.
        self.store_in_hand().await?;
        let extended = self
            .store
            .extend_run(id, generations)
            .await
            .doing(|| format!("extending run {id}"))?;
        self.apply_extension(id, generations, extended.reopened)
            .await?;
        drop(writing);
        tracing::info!(run = %id, from = planned, to = generations, reopened = ?extended.reopened, "run extended");
        if extended.reopened.is_some() {
            let _ = self.events.send(Event::Run {
                run: id,
                status: RunStatus::Running,
            });
        }
        Ok(Some(()))
    }

    /// Brings an extension of run `id` into memory: a reopened last
    /// generation's exhibitions are forgotten and the run is read again;
    /// an active run's configuration gets its new length.
    async fn apply_extension(
        &self,
        id: RunId,
        generations: u32,
        reopened: Option<u32>,
    ) -> Result<()> {
        match reopened {
            Some(last) => {
                {
                    let mut s = self.lock();
                    let mut gone = Vec::new();
                    s.sched.forget(|game, r, g| {
                        let drop = r == id && g.generation >= last && !g.kind.is_tournament();
                        if drop {
                            gone.push(game);
                        }
                        drop
                    });
                    for game in gone {
                        s.referee.forget(game);
                    }
                }
                self.reload(id).await?;
                self.queue_stored_exhibitions().await?;
                self.wake.notify_one();
                self.available.notify_waiters();
            }
            None => {
                if let Some(r) = self.lock().runs.get_mut(&id) {
                    r.config.generations = generations;
                }
            }
        }
        Ok(())
    }

    /// Deletes a run that is paused, finished or failed, with everything
    /// stored of it (`Store::delete_run`); a running run must be paused
    /// first, so no generation closes while it goes. Workers still holding
    /// its games are told to drop them at their next lease; a late result
    /// for one is answered as a result for no game. `None` if there is no
    /// such run.
    pub async fn delete_run(&self, id: RunId) -> Result<Option<crate::store::DeletedRun>> {
        // No generation close stores anything while the run goes.
        let _writing = self.writing.lock().await;
        let Some(run) = self.store.run(id).await? else {
            return Ok(None);
        };
        if run.status == RunStatus::Running {
            return Err(EngineError::Conflict(format!(
                "run {id} is running; pause it first (POST /api/runs/{id}/pause), then delete it"
            )));
        }
        {
            let mut s = self.lock();
            if let Some(r) = forget_run(&mut s, id) {
                for game in &r.current.games {
                    s.unstored.remove(&game.id);
                    s.referee.forget(game.id);
                }
            }
            s.sched.forget(|_, run, _| run == id);
        }
        let deleted = self.store.delete_run(id).await?;
        if let Some(d) = &deleted {
            tracing::info!(
                run = %id,
                name = %run.name,
                games = d.games,
                genomes = d.genomes,
                bytes_freed = d.bytes_freed,
                "run deleted"
            );
            let _ = self.events.send(Event::Deleted { run: id });
        }
        Ok(deleted)
    }

    /// Whether run `id` was deleted after its close began (then the close
    /// stores nothing).
    fn deleted_while_closing(&self, id: RunId) -> bool {
        !self.lock().runs.contains_key(&id)
    }

    /// A new worker id, for a worker playing `threads` games at once whose
    /// word counts as `rank` says.
    pub fn register_worker(&self, threads: u32, rank: Rank) -> WorkerId {
        self.register_worker_with(threads, rank, neural::EngineSet::ALL)
    }

    /// [`Coordinator::register_worker`] for a worker that has only
    /// `engines` (it is leased games of those alone, from its first lease).
    pub fn register_worker_with(
        &self,
        threads: u32,
        rank: Rank,
        engines: neural::EngineSet,
    ) -> WorkerId {
        let n = self.next_worker.fetch_add(1, Ordering::Relaxed);
        let id = WorkerId::new(format!("w{n}-{:08x}", self.worker_nonce));
        let mut s = self.lock();
        let State { sched, referee, .. } = &mut *s;
        referee.join(sched, &id, threads, rank, self.clock.now());
        sched.set_engines(&id, engines);
        id
    }

    /// The rank of a joining worker: local if it presents this process's
    /// local key, else trusted only if verification trusts at join.
    pub fn rank_at_join(&self, local_key: Option<&str>) -> Rank {
        if local_key.is_some_and(|k| crate::token::same(k, &self.local_key)) {
            Rank::Local
        } else if self.lock().referee.verification().trust_after == 0 {
            Rank::Trusted
        } else {
            Rank::Untrusted
        }
    }

    /// The key local workers present at join.
    pub fn local_key(&self) -> &str {
        &self.local_key
    }

    /// Whether the database's disk is full (runs wait for storage).
    pub fn storage_full(&self) -> bool {
        self.storage_full.load(Ordering::SeqCst)
    }

    /// If `e` is the disk being full: notes it (leasing stops, runs wait
    /// for storage) and says so once. Returns whether it was.
    fn note_full(&self, e: &EngineError) -> bool {
        if !e.is_full() {
            return false;
        }
        if !self.storage_full.swap(true, Ordering::SeqCst) {
            tracing::error!(
                error = format!("{e:#}"),
                "the database's disk is full: no game is leased and every run waits for storage; reads go on, nothing acknowledged is lost, and the coordinator continues on its own when there is space"
            );
            self.available.notify_waiters();
            // The driver tries to write again until it can.
            self.wake.notify_one();
        }
        true
    }

    /// The CPU time closes took since the start: the close's thread's,
    /// and the writer's while it stored them (`None`: not on Linux).
    pub fn close_cpu(&self) -> Option<Duration> {
        let stores = Duration::from_nanos(self.counters.close_store_cpu_ns.load(Ordering::Relaxed));
        Some(self.closer.cpu()? + stores)
    }

    /// While the disk is full: tries a small write and the results in
    /// hand; when both succeed, reads again each run whose close failed and
    /// closes its generation again. Only when the write that failed has
    /// succeeded is the disk said to be writable and leasing goes on (a
    /// small probe may fit in free pages where a close does not).
    async fn retry_storage(self: &Arc<Self>) -> Result<()> {
        self.store.probe_write().await?;
        self.flush().await?;
        let due: Vec<RunId> = std::mem::take(&mut self.lock().reload_due)
            .into_iter()
            .collect();
        for (i, &id) in due.iter().enumerate() {
            let again = async {
                self.reload(id).await?;
                let step = generations::start_closing(&mut self.lock(), id);
                match step {
                    generations::Step::Close => self.close_generation(id).await?,
                    generations::Step::Audit => self.audit_run(id).await?,
                    generations::Step::Wait => {}
                }
                Ok::<(), EngineError>(())
            };
            if let Err(e) = again.await {
                self.lock().reload_due.extend(&due[i..]);
                return Err(e);
            }
        }
        self.storage_full.store(false, Ordering::SeqCst);
        tracing::info!("the database can be written again: leasing goes on");
        self.available.notify_waiters();
        self.wake.notify_one();
        Ok(())
    }

    /// Reads run `id` again from the store (its memory is dropped).
    async fn reload(&self, id: RunId) -> Result<()> {
        let run = self
            .store
            .run(id)
            .await?
            .or_broken(|| format!("run {id} vanished"))?;
        {
            forget_run(&mut self.lock(), id);
        }
        if matches!(run.status, RunStatus::Running | RunStatus::Paused) {
            let current = self.read_generation(&run).await?;
            self.activate(
                run.id,
                &run.config,
                run.generations_done,
                Some(run.status == RunStatus::Paused),
                current,
            )?;
            // Rolled back or reopened, it may hold more than before.
            self.pause_over_memory().await?;
        }
        Ok(())
    }

    /// Checks of accepted results not settled yet.
    pub fn checks_pending(&self) -> usize {
        self.lock().referee.checks_pending()
    }

    /// What the referee counted: results verified, games played again to
    /// check one, workers quarantined.
    pub fn tally(&self) -> Tally {
        self.lock().referee.tally()
    }

    /// Why `worker` is quarantined, if it is.
    pub fn quarantined(&self, worker: &WorkerId) -> Option<String> {
        self.lock().referee.quarantined(worker).map(str::to_string)
    }

    /// What this process knows of `worker` beside its stored row.
    pub fn standing_of(&self, worker: &WorkerId) -> Standing {
        let s = self.lock();
        Standing {
            credential: s.identities.get(worker).map(|j| j.credential.clone()),
            agreed: s.referee.agreed(worker),
            checks_passed: s.referee.checks_passed(worker),
        }
    }

    /// How far `worker`'s word counts now: `local`, `trusted`,
    /// `untrusted` or `quarantined` (`None`: not seen since this
    /// coordinator started).
    pub fn trust_of(&self, worker: &WorkerId) -> Option<&'static str> {
        let s = self.lock();
        if s.referee.quarantined(worker).is_some() {
            return Some("quarantined");
        }
        s.sched.rank(worker).map(|rank| match rank {
            Rank::Local => "local",
            Rank::Trusted => "trusted",
            Rank::Untrusted => "untrusted",
        })
    }

    /// Whether `worker` has joined (since this coordinator started).
    pub fn knows(&self, worker: &WorkerId) -> bool {
        self.lock().sched.knows(worker)
    }

    /// Whether `worker` is known; refreshes its heartbeat and its leases.
    pub fn heartbeat(&self, worker: &WorkerId) -> bool {
        self.lock().sched.heartbeat(worker, self.clock.now())
    }

    /// Copies of games lent to idle workers at a generation's end.
    pub fn backups_lent(&self) -> u64 {
        self.lock().sched.backups_lent()
    }

    /// Leases handed back at once because their worker left (its stream
    /// closed), was revoked or quarantined: each such game is played again.
    pub fn leases_returned(&self) -> u64 {
        self.lock().sched.leases_returned()
    }

    /// Workers joined and not forgotten: those that left without a word
    /// are forgotten two lease lengths on.
    pub fn workers_known(&self) -> usize {
        self.lock().sched.workers_known()
    }

    pub fn workers_connected(&self) -> usize {
        self.lock().sched.workers_seen(self.clock.now())
    }

    pub fn leases_outstanding(&self) -> usize {
        self.lock().sched.leases_outstanding()
    }

    /// Results accepted and not stored yet (their reports wait for the
    /// flush or the close that stores them).
    pub fn results_unstored(&self) -> usize {
        self.lock().unstored.len()
    }

    /// Like [`Coordinator::lease`], but when nothing is waiting, waits up to
    /// `wait` for games to appear (a long poll: no worker sleeps while work
    /// is ready).
    pub async fn lease_or_wait(
        &self,
        worker: &WorkerId,
        max: usize,
        wait: Duration,
    ) -> Option<Lease> {
        let deadline = self.clock.now() + wait;
        let waiting = Waiting::new(self, worker);
        let lease = loop {
            let ready = self.available.notified();
            let own = waiting.notified();
            let Some(lease) = self.lease(worker, max) else {
                break None;
            };
            if !lease.games.is_empty()
                || !lease.cancelled.is_empty()
                || self.clock.now() >= deadline
            {
                break Some(lease);
            }
            // Woken when games are queued or leases expire; else at the
            // next lease's deadline (it may expire into this lease).
            // (While the disk is full nothing expires: no deadline then.)
            let expiry = match self.storage_full() {
                true => None,
                false => self.lock().sched.poll_timeout(),
            };
            let until = expiry.map_or(deadline, |t| deadline.min(t));
            let woken = async {
                tokio::select! {
                    () = ready => {}
                    () = async {
                        match own {
                            Some(own) => own.await,
                            None => std::future::pending().await,
                        }
                    } => {}
                }
            };
            clock::timeout_at(&*self.clock, until, woken).await;
        };
        drop(waiting);
        lease
    }

    /// Wakes the long polls of `workers` (see `State::waiting`).
    fn wake_waiting<'a>(s: &State, workers: impl IntoIterator<Item = &'a WorkerId>) {
        for w in workers {
            if let Some(n) = s.waiting.get(w) {
                n.notify_waiters();
            }
        }
    }

    /// Ends the spans of the generations in play, each marked interrupted
    /// (the coordinator stops): they are exported before the exporter
    /// stops. A generation that goes on after a restart is a trace of its
    /// own.
    pub fn end_traces(&self) {
        let mut s = self.lock();
        for r in s.runs.values_mut() {
            let trace = std::mem::take(&mut r.trace);
            trace.generation.record("evoctf.interrupted", true);
        }
    }

    /// Leases up to `max` games to `worker`, taking them from the running
    /// runs in turn, with the genomes they need that this worker was not
    /// sent before. `None` if the worker is unknown (it must join again).
    pub fn lease(&self, worker: &WorkerId, max: usize) -> Option<Lease> {
        self.lease_in(&mut self.lock(), worker, max)
    }

    fn lease_in(&self, s: &mut State, worker: &WorkerId, max: usize) -> Option<Lease> {
        // The genomes a lease's games name fit one message, with room for
        // the games (a game whose own genomes do not is leased alone; its
        // genomes then travel one fetch each).
        let State {
            sched,
            genome_bytes,
            ..
        } = &mut *s;
        let mut named: HashSet<GenomeId> = HashSet::new();
        let mut bytes = 0;
        let (games, cancelled) = self.lease_games(
            sched,
            worker,
            max,
            &mut |a: &Assignment| {
                for id in [&a.red, &a.green].into_iter().filter_map(Player::genome) {
                    if named.insert(*id) {
                        bytes += genome_bytes.get(id).copied().unwrap_or(0);
                    }
                }
                bytes <= proto::MAX_GENOME_BYTES_PER_MESSAGE
            },
            true,
        )?;
        trace_last_games(&mut s.runs, &s.sched);
        let genomes = genomes_to_send(s, worker, &games);
        Some(Lease {
            games,
            genomes,
            cancelled,
        })
    }

    /// Leases up to `max` games to `worker`, taking each only while `fits`
    /// says it does (asked a game at a time, in order; the first game is
    /// taken whatever it says), and the games of its earlier leases it need
    /// not play any more: the one path of both protocols. While the disk is
    /// full nothing is leased; leases run out first; the driver is woken
    /// for the first lease out. `None` if the worker is unknown.
    fn lease_games(
        &self,
        sched: &mut Scheduler<Game>,
        worker: &WorkerId,
        max: usize,
        fits: &mut dyn FnMut(&Assignment) -> bool,
        first_always: bool,
    ) -> Option<(Vec<Assignment>, Vec<GameId>)> {
        let now = self.clock.now();
        if self.storage_full() {
            // Nothing could be stored: nothing is played.
            return sched.seen(worker, now).then(Default::default);
        }
        let expired = sched.expire(now);
        self.counters
            .leases_expired
            .fetch_add(expired as u64, Ordering::Relaxed);
        let idle = sched.poll_timeout().is_none();
        let mut fits = |g: &Game| fits(&g.assignment);
        let lease = if first_always {
            sched.lease_within(worker, max, now, &mut fits)?
        } else {
            sched.lease_fitting(worker, max, now, &mut fits)?
        };
        if idle && sched.poll_timeout().is_some() {
            // The driver sleeps without a deadline while no lease is out:
            // it is to expire this one if it runs out.
            self.wake.notify_one();
        }
        let games = lease.games.into_iter().map(|(_, g)| g.assignment).collect();
        Some((games, lease.cancelled))
    }

    /// The genomes named, from the current populations or else the store.
    /// Ids that name no genome are left out.
    pub async fn genomes(&self, ids: &[GenomeId]) -> Result<Vec<(GenomeId, Arc<neural::Genome>)>> {
        let mut found = Vec::with_capacity(ids.len());
        let mut rest = Vec::new();
        {
            let s = self.lock();
            for id in ids {
                match s.genomes.get(id) {
                    Some(genome) => found.push((*id, genome.clone())),
                    None => rest.push(*id),
                }
            }
        }
        let stored = self
            .store
            .genomes(&rest)
            .await
            .doing(|| format!("reading {} genomes", rest.len()))?;
        found.extend(stored.into_iter().map(|(id, g)| (id, Arc::new(g))));
        Ok(found)
    }
}

/// Forgets run `id`'s memory: its state, its tournament games in the
/// scheduler (its exhibitions stand), and its genomes ready to send.
fn forget_run(s: &mut State, id: RunId) -> Option<RunState> {
    let run = s.runs.remove(&id);
    s.sched.remove_run(id);
    s.referee.forget_run(id);
    refresh_genomes(s);
    run
}

/// Rebuilds the table of genomes ready to send from the current
/// populations (a population changes once a generation).
fn refresh_genomes(s: &mut State) {
    let genomes: HashMap<GenomeId, Arc<neural::Genome>> = s
        .runs
        .values()
        .flat_map(|r| {
            let hall = r.current.hall.iter().map(|(_, m)| m);
            r.current.population.iter().chain(hall)
        })
        .map(|m| (m.hash, m.genome.clone()))
        .collect();
    // A size is computed once a genome: most of a population lives on.
    let mut bytes = std::mem::take(&mut s.genome_bytes);
    bytes.retain(|id, _| genomes.contains_key(id));
    for (id, genome) in &genomes {
        bytes
            .entry(*id)
            .or_insert_with(|| proto::genome_wire_bytes(genome));
    }
    s.genome_bytes = bytes;
    s.encoded.retain(|id, _| genomes.contains_key(id));
    s.genomes = genomes;
}

/// The genomes of `games` that `worker` was not sent before and that are
/// at hand (any other it lacks, it fetches), marked as sent.
fn genomes_to_send(
    s: &mut State,
    worker: &WorkerId,
    games: &[Assignment],
) -> Vec<(GenomeId, Arc<neural::Genome>)> {
    let State {
        sent,
        genomes,
        genome_bytes,
        ..
    } = s;
    let sent = sent.entry(worker.clone()).or_default();
    if sent.len() > SENT_LIMIT {
        sent.clear();
    }
    let mut out = Vec::new();
    let mut bytes = 0;
    for id in games
        .iter()
        .flat_map(|g| [&g.red, &g.green])
        .filter_map(Player::genome)
    {
        if let Some(genome) = genomes.get(id) {
            let size = genome_bytes.get(id).copied().unwrap_or(0);
            if sent.contains(id)
                || (!out.is_empty() && bytes + size > proto::MAX_GENOME_BYTES_PER_MESSAGE)
            {
                // Sent before; or no room in this message: not marked
                // sent, so it is fetched (or comes with a later lease).
                continue;
            }
            sent.insert(*id);
            bytes += size;
            out.push((*id, genome.clone()));
        }
    }
    out
}
