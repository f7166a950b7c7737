//! The coordinator's engine: around the sans-I/O [`crate::scheduler`] (which
//! games wait, who holds which lease), the results and their storage, and
//! the driver that closes each generation and breeds the next.
//!
//! The database is the truth; this in-memory state is rebuilt from it at
//! start-up (every game of a current generation without a result is
//! pending), so a restart at any moment loses nothing and repeats nothing
//! that was stored.

use crate::game::GameKind;
use crate::scheduler::{Holding, Rank, Scheduler};
use crate::store::{
    AcceptedResult, GameRow, GenerationClose, NewGenome, NewPopulation, PlannedExhibition,
    Recorded, RunRow, RunStatus, Store, StoredResults,
};
use anyhow::{Context, Result};
use arena::{Outcome, World};
use evolution::exhibition::{self, Side};
use evolution::{Origin, PlannedGame, Player, RunConfig, cycle};
use proto::v1;
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// The largest tick limit any configuration allows (`game.max_ticks`).
const MAX_TICKS_LIMIT: u32 = 100_000;

/// Counters for logs and metrics.
#[derive(Debug, Default)]
pub struct Counters {
    pub games_accepted: AtomicU64,
    pub duplicates: AtomicU64,
    pub violations: AtomicU64,
    pub rejected: AtomicU64,
    pub leases_expired: AtomicU64,
    pub generations: AtomicU64,
    /// Results two workers agreed on before they counted.
    pub verified: AtomicU64,
    /// Games played again to check a result (the cost of verification).
    pub check_plays: AtomicU64,
    pub quarantined: AtomicU64,
    pub rollbacks: AtomicU64,
    /// Sum of generation durations, for the average in `/metrics`.
    pub generation_ms: AtomicU64,
}

/// A game as the scheduler holds it for the engine.
#[derive(Debug, Clone)]
struct Game {
    spec: v1::GameSpec,
    /// The generation it belongs to (an exhibition game: whose champion
    /// it plays).
    generation: u32,
    kind: GameKind,
    /// Where a tournament game stands in its run's `current.games`.
    index: Option<usize>,
}

/// One genome of a current population, in the forms the coordinator uses.
#[derive(Debug, Clone)]
struct Member {
    hash: String,
    genome: neural::Genome,
    /// As it travels to workers: encoded once per generation, not per lease.
    wire: Arc<v1::GenomeBody>,
}

impl std::borrow::Borrow<neural::Genome> for Member {
    fn borrow(&self) -> &neural::Genome {
        &self.genome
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
            &self.genome,
            parent.map(|p| (p.hash.as_str(), &p.genome)),
        )
    }

    fn new(hash: String, genome: neural::Genome) -> Member {
        let wire = Arc::new(v1::GenomeBody {
            hash: hash.clone(),
            genome: Some(v1::Genome::from(&genome)),
        });
        Member { hash, genome, wire }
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

    /// The genome id playing `player`.
    fn hash(&self, player: Player) -> &str {
        match player {
            Player::Member(s) => &self.population[s].hash,
            Player::Hall(h) => &self.hall[h].1.hash,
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
}

/// Most genome ids remembered as sent to one worker (a worker's cache is
/// about this size); past it the set starts again, which costs a resend.
const SENT_LIMIT: usize = 4096;

#[derive(Debug)]
struct State {
    /// Which games wait and who holds which.
    sched: Scheduler<Game>,
    runs: BTreeMap<i64, RunState>,
    /// The id of the next game planned (the coordinator numbers games).
    next_game: i64,
    /// Results accepted and not yet stored, by game, with the sequence
    /// number of their report (a report is acknowledged once every result
    /// it brought is stored).
    unstored: HashMap<i64, (u64, AcceptedResult)>,
    accepted_seq: u64,
    /// Genomes already sent to each worker (with a lease): not sent again.
    sent: HashMap<String, HashSet<String>>,
    /// The genomes of every current population, by id, ready to send.
    genomes: HashMap<String, Arc<v1::GenomeBody>>,
    /// How far each worker's word counts.
    trust: HashMap<String, Trust>,
    /// Results held until another worker agrees, by game: (worker, result).
    votes: HashMap<i64, Vec<(String, Outcome)>>,
    /// Checks of results that count already, by game: the results given,
    /// the accepted one first.
    checks: HashMap<i64, Vec<(String, Outcome)>>,
    /// Quarantined workers, with the reason.
    quarantined: HashMap<String, String>,
    /// Quarantines whose results the driver has still to discard.
    quarantine_due: Vec<(String, String)>,
    /// Runs whose generation's close could not be stored (the disk was
    /// full): read again from the store once there is space.
    reload_due: BTreeSet<i64>,
    /// When the log last said that a held result has nobody to check it.
    alone_warned: Option<Instant>,
}

impl State {
    fn new(lease: Duration) -> State {
        State {
            sched: Scheduler::new(lease),
            runs: BTreeMap::new(),
            next_game: 0,
            unstored: HashMap::new(),
            accepted_seq: 0,
            sent: HashMap::new(),
            genomes: HashMap::new(),
            trust: HashMap::new(),
            votes: HashMap::new(),
            checks: HashMap::new(),
            quarantined: HashMap::new(),
            quarantine_due: Vec::new(),
            reload_due: BTreeSet::new(),
            alone_warned: None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Trust {
    rank: Rank,
    /// Results it gave that another worker agreed with.
    agreed: u32,
}

/// How results are checked (docs/RELIABILITY.md, "Result verification").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verification {
    /// Results of an external worker that another worker must agree with
    /// before its word counts alone (0: trusted when it joins).
    pub trust_after: u32,
    /// The share of a trusted external worker's results that are checked
    /// all the same, chosen by the coordinator (0..=1).
    pub spot_check: f64,
}

impl Default for Verification {
    fn default() -> Verification {
        Verification {
            trust_after: 10,
            spot_check: 0.03,
        }
    }
}

/// Whether the result of `game` from `worker` is spot-checked: a keyed
/// hash (SplitMix64 of the database's verification seed, the game and the
/// worker), below `rate`. Reproducible for a database, unknown to workers,
/// independent of arrival order.
fn spot_checked(seed: u64, game: i64, worker: &str, rate: f64) -> bool {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    let mut h = mix(seed ^ mix(game as u64));
    for b in worker.bytes() {
        h = mix(h ^ u64::from(b));
    }
    ((h >> 11) as f64 / (1u64 << 53) as f64) < rate
}

/// The result that stands among `votes`, if one does yet: a local
/// worker's (the coordinator's own word); else the one two workers agree
/// on, provided the group includes a worker of the best rank among the
/// voters (untrusted workers do not outvote a trusted one) and, if all are
/// untrusted, no better-ranked worker is live to play the game (two of them
/// could be in league, and could both have held the game before the first
/// result came in, as a copy or after an expired lease). When no other
/// worker is live to play it, plain majority decides.
fn decide(s: &State, votes: &[(String, Outcome)], now: Instant) -> Option<Outcome> {
    let rank = |w: &str| s.trust.get(w).map_or(Rank::Untrusted, |t| t.rank);
    if let Some((_, o)) = votes.iter().find(|(w, _)| rank(w) == Rank::Local) {
        // Alone it proves nothing new: it is a check only beside another.
        return (votes.len() > 1).then_some(*o);
    }
    let voters: Vec<&str> = votes.iter().map(|(w, _)| w.as_str()).collect();
    let best_voter = votes.iter().map(|(w, _)| rank(w)).max()?;
    let strict = match s.sched.best_live_rank(&voters, now) {
        None => false,
        Some(other) if best_voter == Rank::Untrusted && other > Rank::Untrusted => return None,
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

/// What the coordinator tells watchers (the dashboard, `/api/events`).
#[derive(Debug, Clone, serde::Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// A generation closed: its statistics are stored.
    Generation {
        run: i64,
        generation: u32,
        best: f64,
        mean: f64,
        poorest: f64,
        wins: u32,
        positive: u32,
    },
    /// A run was created, paused, resumed, finished or failed.
    Run { run: i64, status: RunStatus },
    /// A run was deleted.
    Deleted { run: i64 },
    /// A quarantined worker's results had fed closed generations of a run:
    /// it went back from `from` generations done to generation `to`.
    Rollback {
        run: i64,
        from: u32,
        to: u32,
        worker: String,
    },
    /// A replay of one of the champion's games of `generation` is stored
    /// (`GET /api/runs/{run}/replay` has it).
    Replay { run: i64, generation: u32 },
    /// An absolute-fitness measurement against the KB controller finished.
    Absolute {
        run: i64,
        generation: u32,
        win_rate: f64,
        ci95: [f64; 2],
    },
}

/// Games leased to a worker, and the genomes it was not sent before.
#[derive(Debug, Default)]
pub struct Lease {
    pub games: Vec<v1::GameSpec>,
    pub genomes: Vec<v1::GenomeBody>,
    /// Games of this worker's earlier leases it need not play any more.
    pub cancelled: Vec<i64>,
}

/// One reported result's fate, for the worker.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Accepted,
    Rejected(String),
}

#[derive(Debug)]
pub struct Coordinator {
    pub store: Store,
    state: Mutex<State>,
    wake: Notify,
    /// Woken when games become available to lease (long-polling workers).
    available: Notify,
    pub lease: Duration,
    pub counters: Counters,
    next_worker: AtomicU64,
    pub events: tokio::sync::broadcast::Sender<Event>,
    /// (when, how many) results were accepted, for the games/s gauge.
    recent: Mutex<VecDeque<(Instant, usize)>>,
    /// Held by whoever writes results or a generation's close: a close
    /// holds it from queuing the next generation until that is stored, so
    /// no result is written for a game the store does not have yet.
    writing: tokio::sync::Mutex<()>,
    /// The last result sequence number stored (results wait for it).
    stored: tokio::sync::watch::Sender<u64>,
    /// Whether a flush of accepted results is due (one at a time).
    flush_due: std::sync::atomic::AtomicBool,
    pub verification: Verification,
    /// The database's disk is full: nothing is leased, runs wait for
    /// storage, reads go on; the driver tries again until writes succeed.
    storage_full: std::sync::atomic::AtomicBool,
    /// The seed of the spot checks (kept in the database).
    verification_seed: u64,
    /// Presented by the coordinator's own local workers at join (they are
    /// [`Rank::Local`]); random, never leaves the process.
    local_key: String,
}

/// How long accepted results wait to be stored together with others (a
/// generation's close stores those in hand at once). A worker does not wait
/// for its reports' replies, so this costs it nothing; a coordinator killed
/// loses at most this much of unacknowledged work, which is played again.
const RESULT_FLUSH: Duration = Duration::from_millis(250);

impl Coordinator {
    /// Loads every unfinished run from the store (verification as by
    /// default).
    pub async fn load(store: Store, lease: Duration) -> Result<Arc<Coordinator>> {
        Coordinator::load_with(store, lease, Verification::default()).await
    }

    /// Loads every unfinished run from the store.
    pub async fn load_with(
        store: Store,
        lease: Duration,
        verification: Verification,
    ) -> Result<Arc<Coordinator>> {
        let verification_seed = store.verification_seed().await?;
        let local_key = {
            use std::hash::{BuildHasher, Hasher};
            let random = || {
                std::collections::hash_map::RandomState::new()
                    .build_hasher()
                    .finish()
            };
            format!("{:016x}{:016x}", random(), random())
        };
        let c = Arc::new(Coordinator {
            store,
            state: Mutex::new(State::new(lease)),
            wake: Notify::new(),
            available: Notify::new(),
            lease,
            counters: Counters::default(),
            next_worker: AtomicU64::new(1),
            events: tokio::sync::broadcast::channel(256).0,
            recent: Mutex::new(VecDeque::new()),
            writing: tokio::sync::Mutex::new(()),
            stored: tokio::sync::watch::channel(0).0,
            flush_due: std::sync::atomic::AtomicBool::new(false),
            verification,
            storage_full: std::sync::atomic::AtomicBool::new(false),
            verification_seed,
            local_key,
        });
        c.lock().next_game = c.store.next_game_id().await?;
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
        Ok(c)
    }

    /// Puts the exhibition games the store holds without a result into the
    /// queue (at start-up, and after a quarantine cleared some).
    async fn queue_stored_exhibitions(&self) -> Result<()> {
        for e in self.store.pending_exhibitions(None).await? {
            self.queue_exhibitions(
                e.run,
                e.generation,
                &e.config,
                std::slice::from_ref(&e.game),
            );
        }
        Ok(())
    }

    /// Puts exhibition games of a run's generation into the queue (those
    /// queued already stay as they are).
    fn queue_exhibitions(
        &self,
        run: i64,
        generation: u32,
        config: &RunConfig,
        games: &[PlannedExhibition],
    ) {
        let mut s = self.lock();
        for e in games {
            if s.sched.queued(e.id) {
                continue;
            }
            let Some(world) = config.world_spec(e.world) else {
                tracing::error!(
                    run,
                    game = e.id,
                    world = e.world,
                    "exhibition game in a world the run does not have; left out"
                );
                continue;
            };
            let spec = v1::GameSpec::describe(&proto::PlannedGame {
                game_id: e.id,
                world,
                config: &config.game,
                // The wire names the knowledge-based controller `kb`.
                red: e.red.as_deref().unwrap_or(proto::KB),
                green: e.green.as_deref().unwrap_or(proto::KB),
                seed: e.seed,
                replay_of: (e.kind == GameKind::Replay).then_some(e.sensor_robot),
            });
            s.sched.queue_exhibition(
                run,
                e.id,
                Game {
                    spec,
                    generation,
                    kind: e.kind,
                    index: None,
                },
            );
        }
        drop(s);
        self.available.notify_waiters();
    }

    /// Tells watchers what stored results made ready to see: a replay, an
    /// absolute-fitness measurement.
    fn announce(&self, stored: &StoredResults) {
        for &(run, generation) in &stored.replays {
            let _ = self.events.send(Event::Replay { run, generation });
        }
        for (run, a) in &stored.absolutes {
            tracing::info!(
                run,
                generation = a.generation,
                win_rate = a.win_rate,
                games = a.games,
                "absolute fitness against the KB controller"
            );
            let _ = self.events.send(Event::Absolute {
                run: *run,
                generation: a.generation,
                win_rate: a.win_rate,
                ci95: a.ci95,
            });
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panic while holding the lock is a bug; the state is still usable.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Reads a run's current generation from the store (at start-up): its
    /// population, its hall of fame (the champions of the generations the
    /// configuration names), its games — checked against the tournament
    /// planned again from the configuration — and its ancestor.
    async fn read_generation(&self, run: &RunRow) -> Result<Generation> {
        let g = run.generations_done;
        let population = self
            .store
            .population(run.id, g)
            .await?
            .into_iter()
            .map(|(hash, genome)| Member::new(hash, genome))
            .collect();
        let mut hall = Vec::new();
        for h in cycle::hall_generations(&run.config, g) {
            hall.push((h, self.champion_of(run.id, h).await?));
        }
        let games = self.store.games(run.id, g).await?;
        let ancestor = match g.checked_sub(1) {
            Some(previous) => Some(self.champion_of(run.id, previous).await?),
            None => None,
        };
        let planned = cycle::tournament(&run.config, g, hall.len());
        let current = Generation {
            population,
            hall,
            planned,
            games,
            ancestor,
        };
        let matches = current.games.len() == current.planned.len()
            && current
                .games
                .iter()
                .zip(&current.planned)
                .all(|(game, plan)| {
                    (game.slot, game.leg, game.world, game.seed)
                        == (plan.slot, plan.leg, plan.world, plan.seed)
                        && game.red == current.hash(plan.red)
                        && game.green == current.hash(plan.green)
                });
        if !matches {
            anyhow::bail!(
                "run {}: the stored games of generation {g} are not the tournament its configuration plans",
                run.id
            );
        }
        Ok(current)
    }

    /// The champion of generation `g` of a run, from the store.
    async fn champion_of(&self, run: i64, g: u32) -> Result<Member> {
        let row = self
            .store
            .generation(run, g)
            .await?
            .with_context(|| format!("run {run}: generation {g} is missing"))?;
        let genome = self
            .store
            .genome(&row.champion)
            .await?
            .with_context(|| format!("champion genome {} is missing", row.champion))?;
        Ok(Member::new(row.champion, genome))
    }

    /// Puts a run's current generation into the queue: its games without a
    /// result become pending. `paused: None` keeps the run's pause state.
    fn activate(
        &self,
        id: i64,
        config: &RunConfig,
        generation: u32,
        paused: Option<bool>,
        current: Generation,
    ) -> Result<()> {
        let worlds = config
            .validate()
            .map_err(|e| anyhow::anyhow!("run {id}: stored configuration is invalid: {e}"))?;
        let mut entries = Vec::new();
        for (index, game) in current.games.iter().enumerate() {
            if game.result.is_some() {
                continue;
            }
            let world = config
                .world_spec(game.world)
                .with_context(|| format!("game {}: no training world {}", game.id, game.world))?;
            let spec = v1::GameSpec::describe(&proto::PlannedGame {
                game_id: game.id,
                world,
                config: &config.game,
                red: &game.red,
                green: &game.green,
                seed: game.seed,
                replay_of: None,
            });
            entries.push((
                game.id,
                Game {
                    spec,
                    generation,
                    kind: GameKind::Tournament,
                    index: Some(index),
                },
            ));
        }
        let mut s = self.lock();
        s.sched.start_generation(id, paused, entries);
        s.runs.insert(
            id,
            RunState {
                config: config.clone(),
                worlds,
                generation,
                finalizing: false,
                started: Instant::now(),
                current,
            },
        );
        refresh_genomes(&mut s);
        drop(s);
        self.wake.notify_one();
        self.available.notify_waiters();
        Ok(())
    }

    /// Creates a run from a (validated here) configuration and queues its
    /// first generation.
    pub async fn create_run(&self, config: RunConfig) -> Result<i64, crate::error::ApiError> {
        config
            .validate()
            .map_err(|e| crate::error::ApiError::invalid(&e.field, &e.reason))?;
        let mut seeds = Vec::with_capacity(config.seed_genomes.len());
        for (i, hash) in config.seed_genomes.iter().enumerate() {
            let field = format!("seed_genomes[{i}]");
            let genome = self.store.genome(hash).await?.ok_or_else(|| {
                crate::error::ApiError::invalid(&field, &format!("no genome {hash}"))
            })?;
            if genome.inputs() != config.game.inputs() || genome.outputs().len() != 2 {
                return Err(crate::error::ApiError::invalid(
                    &field,
                    &format!(
                        "genome {hash} has {} inputs and {} outputs; this run's controllers need {} and 2",
                        genome.inputs(),
                        genome.outputs().len(),
                        config.game.inputs()
                    ),
                ));
            }
            seeds.push(genome);
        }
        let population = cycle::initial_population(&config, &seeds)
            .map_err(|e| crate::error::ApiError::invalid("init", &e.to_string()))?;
        let members: Vec<Member> = population.into_iter().map(Member::bred).collect();
        let genomes: Vec<NewGenome> = members.iter().map(|m| m.to_store(None)).collect();
        let mut current = Generation {
            population: members,
            planned: cycle::tournament(&config, 0, 0),
            ..Generation::empty()
        };
        current.games = self.number_games(&current);
        let hashes: Vec<String> = current.population.iter().map(|m| m.hash.clone()).collect();
        let stored = NewPopulation {
            hashes: &hashes,
            genomes: &genomes,
        };
        let id = self
            .store
            .create_run(&config, &stored, &current.games)
            .await?;
        self.activate(id, &config, 0, Some(false), current)?;
        tracing::info!(run = id, name = %config.name, population = config.population, generations = config.generations, "run created");
        let _ = self.events.send(Event::Run {
            run: id,
            status: RunStatus::Running,
        });
        Ok(id)
    }

    /// Pauses or resumes a run. Finished and failed runs stay as they are.
    pub async fn set_paused(&self, id: i64, paused: bool) -> Result<Option<RunStatus>> {
        let Some(run) = self.store.run(id).await? else {
            return Ok(None);
        };
        if !matches!(run.status, RunStatus::Running | RunStatus::Paused) {
            return Ok(Some(run.status));
        }
        let status = if paused {
            RunStatus::Paused
        } else {
            RunStatus::Running
        };
        self.store.set_status(id, status, None).await?;
        self.lock().sched.set_paused(id, paused);
        self.wake.notify_one();
        self.available.notify_waiters();
        let _ = self.events.send(Event::Run { run: id, status });
        Ok(Some(status))
    }

    /// Deletes a run that is paused, finished or failed, with everything
    /// stored of it (`Store::delete_run`); a running run must be paused
    /// first, so no generation closes while it goes. Workers still holding
    /// its games are told to drop them at their next lease; a late result
    /// for one is answered as a result for no game. `None` if there is no
    /// such run.
    pub async fn delete_run(
        &self,
        id: i64,
    ) -> Result<Option<crate::store::DeletedRun>, crate::error::ApiError> {
        // No generation close stores anything while the run goes.
        let _writing = self.writing.lock().await;
        let Some(run) = self.store.run(id).await? else {
            return Ok(None);
        };
        if run.status == RunStatus::Running {
            return Err(crate::error::ApiError::Conflict(format!(
                "run {id} is running; pause it first (POST /api/runs/{id}/pause), then delete it"
            )));
        }
        {
            let mut s = self.lock();
            if let Some(r) = s.runs.remove(&id) {
                for game in &r.current.games {
                    s.unstored.remove(&game.id);
                    s.checks.remove(&game.id);
                }
            }
            s.sched.remove_run(id);
            s.sched.forget(|_, run, _| run == id);
            refresh_genomes(&mut s);
        }
        let deleted = self.store.delete_run(id).await?;
        if let Some(d) = &deleted {
            tracing::info!(
                run = id,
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
    fn deleted_while_closing(&self, id: i64) -> bool {
        !self.lock().runs.contains_key(&id)
    }

    /// Numbers a generation's planned games.
    fn number_games(&self, generation: &Generation) -> Vec<GameRow> {
        let mut s = self.lock();
        generation
            .planned
            .iter()
            .map(|g: &PlannedGame| {
                let id = s.next_game;
                s.next_game += 1;
                GameRow {
                    id,
                    slot: g.slot,
                    leg: g.leg,
                    world: g.world,
                    red: generation.hash(g.red).to_string(),
                    green: generation.hash(g.green).to_string(),
                    seed: g.seed,
                    result: None,
                }
            })
            .collect()
    }

    /// A new worker id, for a worker playing `threads` games at once whose
    /// word counts as `rank` says.
    pub fn register_worker(&self, threads: u32, rank: Rank) -> String {
        let n = self.next_worker.fetch_add(1, Ordering::Relaxed);
        let id = format!("w{n}-{:x}", std::process::id());
        let mut s = self.lock();
        s.sched.join(&id, threads, rank, Instant::now());
        s.trust.insert(id.clone(), Trust { rank, agreed: 0 });
        id
    }

    /// The rank of a joining worker: local if it presents this process's
    /// local key, else trusted only if verification trusts at join.
    pub fn rank_at_join(&self, local_key: Option<&str>) -> Rank {
        if local_key.is_some_and(|k| crate::token::same(k, &self.local_key)) {
            Rank::Local
        } else if self.verification.trust_after == 0 {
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
    fn note_full(&self, e: &anyhow::Error) -> bool {
        if !crate::store::disk_full(e) {
            return false;
        }
        if !self.storage_full.swap(true, Ordering::SeqCst) {
            tracing::error!(
                error = format!("{e:#}"),
                "the database's disk is full: no game is leased and every run waits for storage; reads go on, nothing acknowledged is lost, and the coordinator continues on its own when there is space"
            );
            self.available.notify_waiters();
        }
        true
    }

    /// While the disk is full: tries a small write and the results in
    /// hand; when both succeed, reads again the runs whose close failed and
    /// leases again.
    async fn retry_storage(&self) -> Result<()> {
        self.store.probe_write().await?;
        self.flush().await?;
        let due: Vec<i64> = std::mem::take(&mut self.lock().reload_due)
            .into_iter()
            .collect();
        for id in due {
            if let Err(e) = self.reload(id).await {
                self.lock().reload_due.insert(id);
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
    async fn reload(&self, id: i64) -> Result<()> {
        let run = self
            .store
            .run(id)
            .await?
            .with_context(|| format!("run {id} vanished"))?;
        {
            let mut s = self.lock();
            s.runs.remove(&id);
            s.sched.remove_run(id);
            refresh_genomes(&mut s);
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
        }
        Ok(())
    }

    /// Checks of accepted results not settled yet.
    pub fn checks_pending(&self) -> usize {
        self.lock().checks.len()
    }

    /// Why `worker` is quarantined, if it is.
    pub fn quarantined(&self, worker: &str) -> Option<String> {
        self.lock().quarantined.get(worker).cloned()
    }

    /// How far `worker`'s word counts now: `local`, `trusted`,
    /// `untrusted` or `quarantined` (`None`: not seen since this
    /// coordinator started).
    pub fn trust_of(&self, worker: &str) -> Option<&'static str> {
        let s = self.lock();
        if s.quarantined.contains_key(worker) {
            return Some("quarantined");
        }
        s.trust.get(worker).map(|t| match t.rank {
            Rank::Local => "local",
            Rank::Trusted => "trusted",
            Rank::Untrusted => "untrusted",
        })
    }

    /// Whether `worker` has joined (since this coordinator started).
    pub fn knows(&self, worker: &str) -> bool {
        self.lock().sched.knows(worker)
    }

    /// Whether `worker` is known; refreshes its heartbeat and its leases.
    pub fn heartbeat(&self, worker: &str) -> bool {
        self.lock().sched.heartbeat(worker, Instant::now())
    }

    /// Results accepted per second over the last minute.
    pub fn games_per_second(&self) -> f64 {
        let mut recent = self.recent.lock().unwrap_or_else(|e| e.into_inner());
        let cutoff = ago(Duration::from_secs(60));
        while recent.front().is_some_and(|(t, _)| *t < cutoff) {
            recent.pop_front();
        }
        let games: usize = recent.iter().map(|(_, n)| n).sum();
        match recent.front() {
            Some((first, _)) => games as f64 / first.elapsed().as_secs_f64().max(1.0),
            None => 0.0,
        }
    }

    pub fn workers_connected(&self) -> usize {
        self.lock().sched.workers_seen(Instant::now())
    }

    pub fn leases_outstanding(&self) -> usize {
        self.lock().sched.leases_outstanding()
    }

    /// Like [`Coordinator::lease`], but when nothing is waiting, waits up to
    /// `wait` for games to appear (a long poll: no worker sleeps while work
    /// is ready).
    pub async fn lease_or_wait(&self, worker: &str, max: usize, wait: Duration) -> Option<Lease> {
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            let ready = self.available.notified();
            let lease = self.lease(worker, max)?;
            if !lease.games.is_empty()
                || !lease.cancelled.is_empty()
                || tokio::time::Instant::now() >= deadline
            {
                return Some(lease);
            }
            // Expired leases are only noticed by polling; look again soon.
            let _ = tokio::time::timeout_at(
                deadline.min(tokio::time::Instant::now() + Duration::from_millis(250)),
                ready,
            )
            .await;
        }
    }

    /// Leases up to `max` games to `worker`, taking them from the running
    /// runs in turn, with the genomes they need that this worker was not
    /// sent before. `None` if the worker is unknown (it must join again).
    pub fn lease(&self, worker: &str, max: usize) -> Option<Lease> {
        let mut s = self.lock();
        let now = Instant::now();
        if self.storage_full() {
            // Nothing could be stored: nothing is played.
            return s.sched.seen(worker, now).then(Lease::default);
        }
        let expired = s.sched.expire(now);
        self.counters
            .leases_expired
            .fetch_add(expired as u64, Ordering::Relaxed);
        let lease = s.sched.lease(worker, max, now)?;
        let games: Vec<v1::GameSpec> = lease.games.into_iter().map(|(_, g)| g.spec).collect();
        let genomes = genomes_to_send(&mut s, worker, &games);
        Some(Lease {
            games,
            genomes,
            cancelled: lease.cancelled,
        })
    }

    /// The genomes named, from the current populations or else the store.
    /// Names that match no genome are left out.
    pub async fn genomes(&self, hashes: &[String]) -> Result<Vec<v1::GenomeBody>> {
        let mut found = Vec::with_capacity(hashes.len());
        let mut rest = Vec::new();
        {
            let s = self.lock();
            for h in hashes {
                match s.genomes.get(h) {
                    Some(body) => found.push(v1::GenomeBody::clone(body)),
                    None => rest.push(h.clone()),
                }
            }
        }
        for (hash, genome) in self.store.genomes(&rest).await? {
            found.push(v1::GenomeBody {
                hash,
                genome: Some(v1::Genome::from(&genome)),
            });
        }
        Ok(found)
    }

    /// Validates and stores reported results. A result acknowledged as
    /// accepted is committed.
    pub async fn report(
        self: &Arc<Self>,
        worker: &str,
        all: &[v1::GameResult],
    ) -> Result<Vec<Verdict>> {
        let verdicts = self.report_all(worker, all).await;
        if let Err(e) = &verdicts {
            self.note_full(e);
        }
        verdicts
    }

    async fn report_all(
        self: &Arc<Self>,
        worker: &str,
        all: &[v1::GameResult],
    ) -> Result<Vec<Verdict>> {
        let verdicts = self.accept_results(worker, all).await?;
        let rejected = verdicts
            .iter()
            .filter(|v| matches!(v, Verdict::Rejected(_)))
            .count();
        self.counters
            .rejected
            .fetch_add(rejected as u64, Ordering::Relaxed);
        Ok(verdicts)
    }

    /// The one path of every result, whatever its game is played for: a
    /// tournament result may wait for a second opinion or be spot-checked;
    /// an exhibition game's (played only by workers whose word counts)
    /// must bring the replay its game asked for. Accepted results are
    /// buffered and acknowledged once stored.
    async fn accept_results(
        self: &Arc<Self>,
        worker: &str,
        results: &[v1::GameResult],
    ) -> Result<Vec<Verdict>> {
        let mut verdicts = vec![Verdict::Accepted; results.len()];
        // A replay is large: read before the state is locked.
        let replays: Vec<Option<Option<Outcome>>> = results
            .iter()
            .map(|r| {
                (!r.replay.is_empty()).then(|| {
                    serde_json::from_slice::<arena::Replay>(&r.replay)
                        .ok()
                        .map(|replay| replay.outcome)
                })
            })
            .collect();
        // Results for games not held any more: compared with the accepted
        // one in memory, or else in the store.
        // (index, game, reported, accepted, already recorded by the store)
        let mut conflicts: Vec<(usize, i64, Outcome, Outcome, bool)> = Vec::new();
        let mut to_check: Vec<(usize, i64, Outcome)> = Vec::new();
        let mut finished_runs = Vec::new();
        // Tournament results accepted (the games a second in `/metrics`),
        // and results of any kind.
        let mut accepted = 0;
        let mut buffered = 0;
        let quarantined;
        let mut verified_later = Vec::new();
        let seq = {
            let mut guard = self.lock();
            let s = &mut *guard;
            let quarantines = s.quarantine_due.len();
            let now = Instant::now();
            s.sched.seen(worker, now);
            let seq = s.accepted_seq + 1;
            for (i, r) in results.iter().enumerate() {
                let (max_ticks, held) = match s.sched.holding(worker, r.game_id) {
                    Holding::NotHeld => {
                        verdicts[i] =
                            Verdict::Rejected("this game is not leased to this worker".into());
                        continue;
                    }
                    Holding::Held(g) => (g.spec.max_ticks, Some(g.kind)),
                    Holding::Unknown => (MAX_TICKS_LIMIT, None),
                };
                let outcome = match r.outcome(max_ticks) {
                    Ok(o) => o,
                    Err(e) => {
                        verdicts[i] = Verdict::Rejected(e.to_string());
                        continue;
                    }
                };
                let Some(kind) = held else {
                    match s.unstored.get(&r.game_id) {
                        Some((_, a)) if a.outcome == outcome => {
                            self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
                        }
                        Some((_, a)) => conflicts.push((i, r.game_id, outcome, a.outcome, false)),
                        None => to_check.push((i, r.game_id, outcome)),
                    }
                    continue;
                };
                // An exhibition game's replay must be of this very game; a
                // tournament game asks for none (one sent is not kept).
                let replay = match (kind, &replays[i]) {
                    (GameKind::Tournament, _) => None,
                    (_, Some(Some(shown))) if *shown == outcome => {
                        Some(std::sync::Arc::<[u8]>::from(&r.replay[..]))
                    }
                    (_, Some(_)) => {
                        verdicts[i] = Verdict::Rejected(
                            "the replay does not match the reported outcome".into(),
                        );
                        continue;
                    }
                    (GameKind::Replay, None) => {
                        verdicts[i] = Verdict::Rejected("this game asked for a replay".into());
                        continue;
                    }
                    (GameKind::Absolute, None) => None,
                };
                // A check of a result that counts already: it settles who
                // told the truth, and adds no result.
                if let Some(check) = s.checks.get_mut(&r.game_id) {
                    if check.iter().any(|(w, _)| w == worker) {
                        continue; // said again
                    }
                    check.push((worker.to_string(), outcome));
                    self.counters.check_plays.fetch_add(1, Ordering::Relaxed);
                    let check = check.clone();
                    let Some(agreed) = decide(s, &check, now) else {
                        tracing::warn!(
                            game = r.game_id,
                            "a check disagrees with an accepted result; another worker plays the game"
                        );
                        s.sched.claim(worker, r.game_id);
                        continue;
                    };
                    let check = s.checks.remove(&r.game_id).unwrap_or_default();
                    s.sched.accept(worker, r.game_id, now);
                    if check.first().is_some_and(|(_, o)| *o == agreed) {
                        self.counters.verified.fetch_add(1, Ordering::Relaxed);
                        match s.unstored.get_mut(&r.game_id) {
                            Some((_, a)) => a.verified = true,
                            None => verified_later.push(r.game_id),
                        }
                    }
                    settle_votes(s, &check, agreed, r.game_id, self);
                    continue;
                }
                // An untrusted worker's result waits for another worker's.
                let rank = s.trust.get(worker).map_or(Rank::Untrusted, |t| t.rank);
                let mut verified = false;
                // The result that counts, and on whose word.
                let mut outcome = outcome;
                let mut by = worker.to_string();
                if kind.is_tournament()
                    && (rank == Rank::Untrusted || s.votes.contains_key(&r.game_id))
                {
                    let votes = s.votes.entry(r.game_id).or_default();
                    if votes.iter().any(|(w, _)| w == worker) {
                        continue; // said again: the same vote
                    }
                    votes.push((worker.to_string(), outcome));
                    if votes.len() > 1 {
                        self.counters.check_plays.fetch_add(1, Ordering::Relaxed);
                    }
                    let votes = votes.clone();
                    let Some(agreed) = decide(s, &votes, now) else {
                        if votes.iter().any(|(_, o)| *o != outcome) {
                            tracing::warn!(
                                game = r.game_id,
                                votes = votes.len(),
                                "workers disagree on a result; another worker plays the game"
                            );
                        }
                        s.sched.claim(worker, r.game_id);
                        let voters: Vec<&str> = votes.iter().map(|(w, _)| w.as_str()).collect();
                        let alone = s.sched.best_live_rank(&voters, now).is_none();
                        let quiet = s
                            .alone_warned
                            .is_some_and(|t| now.duration_since(t) < Duration::from_secs(60));
                        if alone && !quiet {
                            s.alone_warned = Some(now);
                            tracing::warn!(
                                game = r.game_id,
                                worker,
                                "an untrusted worker's result waits for another worker to check it, and no other worker is live: start one (or a local worker), or trust workers at join with --trust-after 0"
                            );
                        }
                        continue;
                    };
                    let votes = s.votes.remove(&r.game_id).unwrap_or_default();
                    settle_votes(s, &votes, agreed, r.game_id, self);
                    // Decided, perhaps against this very report.
                    outcome = agreed;
                    if let Some((w, _)) = votes.iter().find(|(_, o)| *o == agreed) {
                        by = w.clone();
                    }
                    verified = true;
                    self.counters.verified.fetch_add(1, Ordering::Relaxed);
                }
                // A trusted worker's result counts at once; a few are
                // checked by another worker all the same.
                let check = rank == Rank::Trusted
                    && kind.is_tournament()
                    && !verified
                    && spot_checked(
                        self.verification_seed,
                        r.game_id,
                        worker,
                        self.verification.spot_check,
                    );
                // Whoever else holds a copy is told it need not finish it.
                let Some(settled) = s.sched.accept(worker, r.game_id, now) else {
                    continue;
                };
                buffered += 1;
                if kind.is_tournament() {
                    accepted += 1;
                }
                if check {
                    s.sched.queue_check(
                        settled.run,
                        r.game_id,
                        settled.game.clone(),
                        worker,
                        &settled.others,
                    );
                    s.checks
                        .insert(r.game_id, vec![(worker.to_string(), outcome)]);
                }
                if let Some(run) = s.runs.get_mut(&settled.run) {
                    let index = settled.game.index;
                    if let Some(game) = index.and_then(|i| run.current.games.get_mut(i)) {
                        game.result = Some(outcome);
                    }
                }
                if settled.generation_in {
                    finished_runs.push(settled.run);
                }
                s.unstored.insert(
                    r.game_id,
                    (
                        seq,
                        AcceptedResult {
                            game: r.game_id,
                            worker: by,
                            outcome,
                            verified,
                            replay,
                        },
                    ),
                );
            }
            if buffered > 0 {
                s.accepted_seq = seq;
            }
            quarantined = s.quarantine_due.len() > quarantines;
            seq
        };
        if quarantined {
            self.wake.notify_one();
        }
        if !verified_later.is_empty() {
            self.store.mark_verified(&verified_later).await?;
        }
        if accepted > 0 {
            self.counters
                .games_accepted
                .fetch_add(accepted, Ordering::Relaxed);
            let mut recent = self.recent.lock().unwrap_or_else(|e| e.into_inner());
            recent.push_back((Instant::now(), accepted as usize));
            if recent.len() > 100_000 {
                recent.pop_front();
            }
        }
        if !finished_runs.is_empty() {
            self.wake.notify_one();
        }
        if buffered > 0 {
            // Shares changed: a worker waiting on its share may lease again.
            self.available.notify_waiters();
        }
        for (i, game, outcome) in to_check {
            match self.store.check_result(game, worker, &outcome).await? {
                Recorded::Duplicate => {
                    self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
                }
                Recorded::Conflict(stored) => conflicts.push((i, game, outcome, stored, true)),
                Recorded::Unknown => {
                    verdicts[i] =
                        Verdict::Rejected("unknown game or not leased to this worker".into());
                }
            }
        }
        for (i, game, reported, stored, recorded) in conflicts {
            self.counters.violations.fetch_add(1, Ordering::Relaxed);
            tracing::error!(
                game,
                worker,
                ?stored,
                ?reported,
                "determinism violation: a duplicate result disagrees with the accepted one"
            );
            if !recorded {
                self.store
                    .record_violation(game, worker, &reported, &stored)
                    .await?;
            }
            verdicts[i] = Verdict::Rejected(
                "disagrees with the result already accepted for this game".into(),
            );
        }
        if buffered > 0 {
            // Acknowledged means stored.
            self.stored_by(seq).await?;
        }
        Ok(verdicts)
    }

    /// Waits until results up to sequence number `seq` are stored, seeing
    /// that a flush is due.
    async fn stored_by(self: &Arc<Self>, seq: u64) -> Result<()> {
        let mut stored = self.stored.subscribe();
        if *stored.borrow() >= seq {
            return Ok(());
        }
        if !self.flush_due.swap(true, Ordering::SeqCst) {
            // A task of its own: a flush must not die with a cancelled call.
            let c = self.clone();
            tokio::spawn(async move {
                tokio::time::sleep(RESULT_FLUSH).await;
                c.flush_due.store(false, Ordering::SeqCst);
                if let Err(e) = c.flush().await {
                    if !c.note_full(&e) {
                        tracing::error!(
                            error = format!("{e:#}"),
                            "cannot store results; will retry"
                        );
                    }
                }
            });
        }
        stored
            .wait_for(|s| *s >= seq)
            .await
            .context("the coordinator is shutting down")?;
        Ok(())
    }

    /// Stores the close of generation `g` (and the next generation, if
    /// any) with every result accepted and not stored yet. Only under
    /// `writing`.
    async fn store_close(
        &self,
        id: i64,
        g: u32,
        close: &GenerationClose<'_>,
        next: Option<(&NewPopulation<'_>, &[GameRow])>,
    ) -> Result<()> {
        let (results, seq) = self.unstored();
        let stored = self
            .store
            .finish_generation(id, g, close, next, &results)
            .await?;
        self.mark_stored(&results, seq);
        self.announce(&stored);
        Ok(())
    }

    /// Stores every accepted result not stored yet (also at shutdown).
    pub async fn flush(&self) -> Result<()> {
        let _writing = self.writing.lock().await;
        let (results, seq) = self.unstored();
        let stored = self.store.store_results(&results).await?;
        self.mark_stored(&results, seq);
        self.announce(&stored);
        Ok(())
    }

    /// The results accepted and not stored, and the last sequence number
    /// among them. Only under `writing`.
    fn unstored(&self) -> (Vec<AcceptedResult>, u64) {
        let s = self.lock();
        let results = s.unstored.values().map(|(_, r)| r.clone()).collect();
        (results, s.accepted_seq)
    }

    /// After `results` were committed: forgets them and acknowledges every
    /// report up to `seq`.
    fn mark_stored(&self, results: &[AcceptedResult], seq: u64) {
        let mut s = self.lock();
        for r in results {
            s.unstored.remove(&r.game);
        }
        drop(s);
        self.stored.send_if_modified(|stored| {
            let newer = seq > *stored;
            if newer {
                *stored = seq;
            }
            newer
        });
    }

    /// The driver: closes every generation whose games are all in, and hands
    /// expired leases back to the queue. Runs until the process ends.
    pub async fn drive(self: Arc<Self>) {
        loop {
            if self.storage_full() {
                if let Err(e) = self.retry_storage().await {
                    if !self.note_full(&e) {
                        tracing::error!(error = format!("{e:#}"), "storage still failing");
                    }
                }
                tokio::time::sleep(Duration::from_millis(500)).await;
                continue;
            }
            if let Err(e) = self.settle_quarantines().await {
                if self.note_full(&e) {
                    continue;
                }
                tracing::error!(
                    error = format!("{e:#}"),
                    "cannot discard a quarantined worker's results; will retry"
                );
            }
            let ready: Vec<i64> = {
                let mut s = self.lock();
                let expired = s.sched.expire(Instant::now());
                self.counters
                    .leases_expired
                    .fetch_add(expired as u64, Ordering::Relaxed);
                let ready: Vec<i64> = s
                    .sched
                    .generations_in()
                    .into_iter()
                    .filter(|id| s.runs.get(id).is_some_and(|r| !r.finalizing))
                    .collect();
                for id in &ready {
                    if let Some(r) = s.runs.get_mut(id) {
                        r.finalizing = true;
                    }
                }
                ready
            };
            for id in ready {
                if let Err(e) = self.close_generation(id).await {
                    if self.note_full(&e) {
                        // The close is in no part stored: read the run
                        // again once there is space, and close it then.
                        self.lock().reload_due.insert(id);
                        continue;
                    }
                    tracing::error!(run = id, error = format!("{e:#}"), "run failed");
                    let _ = self
                        .store
                        .set_status(id, RunStatus::Failed, Some(&format!("{e:#}")))
                        .await;
                    let mut s = self.lock();
                    s.runs.remove(&id);
                    // Its tournament games are void (exhibitions stand).
                    s.sched.remove_run(id);
                    refresh_genomes(&mut s);
                }
            }
            let _ = tokio::time::timeout(Duration::from_millis(500), self.wake.notified()).await;
        }
    }

    /// For each worker quarantined since the last look: stores the
    /// quarantine, discards every result that rests on its word alone (a
    /// run whose closed generations held some goes back to the first of
    /// them, recorded as a rollback) and queues what is to be played again.
    /// Runs on the driver, so no generation closes meanwhile.
    async fn settle_quarantines(&self) -> Result<()> {
        loop {
            let Some((worker, reason)) = self.lock().quarantine_due.first().cloned() else {
                return Ok(());
            };
            let writing = self.writing.lock().await;
            // Every accepted result is in the store first: the store is
            // where they are discarded.
            let (results, seq) = self.unstored();
            let stored = self.store.store_results(&results).await?;
            self.mark_stored(&results, seq);
            self.announce(&stored);
            self.store.quarantine_worker(&worker, &reason).await?;
            let discarded = self.store.discard_worker(&worker, &reason).await?;
            for d in &discarded {
                if let Some((_, to)) = d.rollback {
                    // Exhibitions of the generations played again, and
                    // checks of games that are gone.
                    let mut s = self.lock();
                    let mut gone = Vec::new();
                    s.sched.forget(|id, r, g| {
                        let drop = r == d.run
                            && (g.generation > to
                                || (g.generation == to && !g.kind.is_tournament()));
                        if drop {
                            gone.push(id);
                        }
                        drop
                    });
                    for id in gone {
                        s.checks.remove(&id);
                    }
                }
                self.reload(d.run).await?;
                match d.rollback {
                    Some((from, to)) => {
                        self.counters.rollbacks.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(
                            run = d.run,
                            from,
                            to,
                            worker = %worker,
                            discarded = d.results,
                            "run rolled back: a quarantined worker's results had fed its generations"
                        );
                        let _ = self.events.send(Event::Rollback {
                            run: d.run,
                            from,
                            to,
                            worker: worker.clone(),
                        });
                    }
                    None => tracing::warn!(
                        run = d.run,
                        worker = %worker,
                        discarded = d.results,
                        "a quarantined worker's results discarded; they are played again"
                    ),
                }
            }
            drop(writing);
            self.queue_stored_exhibitions().await?;
            self.lock().quarantine_due.remove(0);
            self.available.notify_waiters();
        }
    }

    /// Closes a generation whose games are all in: fitness, statistics,
    /// the next generation bred and stored in one transaction, then queued
    /// straight from memory.
    async fn close_generation(&self, id: i64) -> Result<()> {
        let closing = Instant::now();
        let (config, big_d, g, started, current) = {
            let mut s = self.lock();
            let Some(r) = s.runs.get_mut(&id) else {
                // Deleted while its last results came in.
                return Ok(());
            };
            let current = std::mem::replace(&mut r.current, Generation::empty());
            let big_d: Vec<f64> = r
                .worlds
                .iter()
                .map(|w| f64::from(w.minimal_competence_distance()))
                .collect();
            (r.config.clone(), big_d, r.generation, r.started, current)
        };
        let outcomes = current
            .games
            .iter()
            .map(|game| {
                game.result
                    .with_context(|| format!("game {} has no result", game.id))
            })
            .collect::<Result<Vec<Outcome>>>()?;
        if outcomes.len() != current.planned.len() {
            anyhow::bail!(
                "generation {g} has {} games, its tournament {}",
                outcomes.len(),
                current.planned.len()
            );
        }
        let planned = &current.planned;
        let fitness = cycle::population_fitness(&config, &big_d, planned, &outcomes);
        let stats = cycle::statistics(&fitness, planned, &outcomes);
        let population = &current.population;
        let champion = population
            .get(stats.champion)
            .context("the champion is not in the population")?
            .clone();
        let next = (g + 1 < config.generations).then(|| {
            // Ancestor elitism: the fittest of generation (g + 1) − 2.
            cycle::next_generation(
                config.seed,
                g,
                population,
                &fitness,
                &config.mutation,
                current.ancestor.as_ref().map(|m| &m.genome),
            )
        });
        let elapsed = started.elapsed();
        let bred = closing.elapsed();
        let exhibitions = {
            let mut s = self.lock();
            plan_exhibitions(&config, g, stats.champion, &current, &mut s.next_game)
        };
        let close = GenerationClose {
            fitness: &fitness,
            stats: &stats,
            champion: &champion.hash,
            duration_ms: elapsed.as_millis() as i64,
            exhibitions: &exhibitions,
        };
        match next {
            Some(next) => {
                // Only offspring are new: survivors and the ancestor are
                // stored already.
                let mut offspring = Vec::new();
                let mut members = Vec::with_capacity(next.len());
                for (origin, genome) in next {
                    members.push(match (origin, &current.ancestor) {
                        (Origin::Survivor(i), _) => population[i].clone(),
                        (Origin::Ancestor, Some(a)) => a.clone(),
                        (origin, _) => {
                            let parent = match origin {
                                Origin::Offspring(i) => Some(i),
                                _ => None,
                            };
                            let member = Member::bred(genome);
                            offspring.push(member.to_store(parent.map(|i| &population[i])));
                            member
                        }
                    });
                }
                // The hall of fame of g + 1: what it keeps of this one's,
                // and this generation's champion if it joins.
                let hall: Vec<(u32, Member)> = cycle::hall_generations(&config, g + 1)
                    .into_iter()
                    .map(|h| {
                        current
                            .hall
                            .iter()
                            .find(|(k, _)| *k == h)
                            .map(|(_, m)| m.clone())
                            .or_else(|| (h == g).then(|| champion.clone()))
                            .map(|m| (h, m))
                            .with_context(|| {
                                format!("the champion of generation {h} is not at hand")
                            })
                    })
                    .collect::<Result<_>>()?;
                let mut next_generation = Generation {
                    planned: cycle::tournament(&config, g + 1, hall.len()),
                    population: members,
                    hall,
                    games: Vec::new(),
                    ancestor: Some(champion.clone()),
                };
                next_generation.games = self.number_games(&next_generation);
                let next_games = next_generation.games.clone();
                let hashes: Vec<String> = next_generation
                    .population
                    .iter()
                    .map(|m| m.hash.clone())
                    .collect();
                // The workers are waiting: queue the next generation at once,
                // and store it while they play (no result is stored before).
                let writing = self.writing.lock().await;
                if self.deleted_while_closing(id) {
                    return Ok(());
                }
                self.activate(id, &config, g + 1, None, next_generation)?;
                let queued = closing.elapsed();
                let stored = NewPopulation {
                    hashes: &hashes,
                    genomes: &offspring,
                };
                self.store_close(id, g, &close, Some((&stored, &next_games)))
                    .await?;
                drop(writing);
                tracing::debug!(
                    run = id,
                    generation = g,
                    bred_ms = bred.as_secs_f64() * 1000.0,
                    queued_ms = queued.as_secs_f64() * 1000.0,
                    stored_ms = closing.elapsed().as_secs_f64() * 1000.0,
                    "next generation queued and stored"
                );
            }
            None => {
                let _writing = self.writing.lock().await;
                if self.deleted_while_closing(id) {
                    return Ok(());
                }
                self.store_close(id, g, &close, None).await?;
                let mut s = self.lock();
                s.runs.remove(&id);
                s.sched.remove_run(id);
                refresh_genomes(&mut s);
            }
        }
        // Stored with the close: queued from memory, like the next generation.
        self.queue_exhibitions(id, g, &config, &exhibitions);
        tracing::info!(
            run = id,
            generation = g,
            best = stats.best,
            mean = format!("{:.3}", stats.mean),
            wins = stats.wins,
            positive = stats.positive,
            games_per_s = format!(
                "{:.1}",
                outcomes.len() as f64 / elapsed.as_secs_f64().max(1e-9)
            ),
            "generation finished"
        );
        let _ = self.events.send(Event::Generation {
            run: id,
            generation: g,
            best: stats.best,
            mean: stats.mean,
            poorest: stats.poorest,
            wins: stats.wins,
            positive: stats.positive,
        });
        self.counters.generations.fetch_add(1, Ordering::Relaxed);
        self.counters
            .generation_ms
            .fetch_add(elapsed.as_millis() as u64, Ordering::Relaxed);
        if g + 1 >= config.generations {
            tracing::info!(run = id, generations = config.generations, "run finished");
            let _ = self.events.send(Event::Run {
                run: id,
                status: RunStatus::Finished,
            });
        }
        Ok(())
    }
}

/// Two of `votes` agree on `agreed`: whoever said so is credited, whoever
/// said otherwise is quarantined.
fn settle_votes(
    s: &mut State,
    votes: &[(String, Outcome)],
    agreed: Outcome,
    game: i64,
    c: &Coordinator,
) {
    for (w, said) in votes {
        if *said == agreed {
            credit(s, w, c.verification.trust_after);
        } else {
            let reason = format!("its result for game {game} disagreed with two other workers'");
            quarantine(s, w, reason, &c.counters);
        }
    }
}

/// `worker` gave a result another worker agreed with: after `trust_after`
/// of them, an untrusted worker's word counts alone.
fn credit(s: &mut State, worker: &str, trust_after: u32) {
    let Some(t) = s.trust.get_mut(worker) else {
        return;
    };
    t.agreed += 1;
    if t.rank == Rank::Untrusted && t.agreed >= trust_after {
        t.rank = Rank::Trusted;
        s.sched.set_rank(worker, Rank::Trusted);
        tracing::info!(worker, agreed = t.agreed, "worker trusted");
    }
}

/// Quarantines `worker`: its calls are refused from now on, its leases
/// and held results are void, and the driver discards what it said.
fn quarantine(s: &mut State, worker: &str, reason: String, counters: &Counters) {
    if s.quarantined.contains_key(worker) {
        return;
    }
    tracing::error!(worker, reason = %reason, "worker quarantined");
    counters.quarantined.fetch_add(1, Ordering::Relaxed);
    s.trust.remove(worker);
    s.sched.quarantine(worker);
    for votes in s.votes.values_mut() {
        votes.retain(|(w, _)| w != worker);
    }
    s.votes.retain(|_, v| !v.is_empty());
    // A check of its own result is moot (the result is discarded); a check
    // it gave no longer counts.
    let moot: Vec<i64> = s
        .checks
        .iter()
        .filter(|(_, c)| c.first().is_some_and(|(w, _)| w == worker))
        .map(|(id, _)| *id)
        .collect();
    for id in moot {
        s.checks.remove(&id);
        s.sched.forget_game(id);
    }
    for check in s.checks.values_mut() {
        check.retain(|(w, _)| w != worker);
    }
    s.quarantined.insert(worker.to_string(), reason.clone());
    s.quarantine_due.push((worker.to_string(), reason));
}

/// The exhibition games of generation `g` (`evolution::exhibition`) with
/// their players named as the store names them, numbered from `next_id`.
fn plan_exhibitions(
    config: &RunConfig,
    g: u32,
    champion: usize,
    generation: &Generation,
    next_id: &mut i64,
) -> Vec<PlannedExhibition> {
    let name = |side: Side| match side {
        Side::Player(p) => Some(generation.hash(p).to_string()),
        Side::Kb => None,
    };
    let champion_hash = &generation.population[champion].hash;
    let changed = generation
        .ancestor
        .as_ref()
        .is_none_or(|previous| previous.hash != *champion_hash);
    exhibition::exhibitions(config, g, champion, changed, &generation.planned)
        .into_iter()
        .map(|e| PlannedExhibition {
            id: {
                let id = *next_id;
                *next_id += 1;
                id
            },
            kind: e.kind.into(),
            idx: e.idx,
            red: name(e.red),
            green: name(e.green),
            seed: e.seed,
            world: e.world,
            side: e.side,
            sensor_robot: e.sensor_robot,
        })
        .collect()
}

/// The instant `d` ago (now, if the monotonic clock is younger than `d`).
fn ago(d: Duration) -> Instant {
    let now = Instant::now();
    now.checked_sub(d).unwrap_or(now)
}

/// Rebuilds the table of genomes ready to send from the current
/// populations (a population changes once a generation).
fn refresh_genomes(s: &mut State) {
    let genomes: HashMap<String, Arc<v1::GenomeBody>> = s
        .runs
        .values()
        .flat_map(|r| {
            let hall = r.current.hall.iter().map(|(_, m)| m);
            r.current.population.iter().chain(hall)
        })
        .map(|m| (m.hash.clone(), m.wire.clone()))
        .collect();
    s.genomes = genomes;
}

/// The genomes of `specs` that `worker` was not sent before and that are at
/// hand (any other it lacks, it fetches), marked as sent.
fn genomes_to_send(s: &mut State, worker: &str, specs: &[v1::GameSpec]) -> Vec<v1::GenomeBody> {
    let State { sent, genomes, .. } = s;
    let sent = sent.entry(worker.to_string()).or_default();
    if sent.len() > SENT_LIMIT {
        sent.clear();
    }
    let mut out = Vec::new();
    for hash in specs.iter().flat_map(|g| [&g.red, &g.green]) {
        if let Some(body) = genomes.get(hash.as_str()) {
            if sent.insert(hash.clone()) {
                out.push(v1::GenomeBody::clone(body));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(winner: arena::Winner) -> Outcome {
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

    /// Workers of the given ranks, all live at `now`.
    fn state(workers: &[(&str, Rank)], now: Instant) -> State {
        let mut s = State::new(Duration::from_secs(30));
        for (w, rank) in workers {
            s.sched.join(w, 1, *rank, now);
            s.trust.insert(
                w.to_string(),
                Trust {
                    rank: *rank,
                    agreed: 0,
                },
            );
        }
        s
    }

    fn votes(v: &[(&str, Outcome)]) -> Vec<(String, Outcome)> {
        v.iter().map(|(w, o)| (w.to_string(), *o)).collect()
    }

    #[test]
    fn who_decides_a_disagreement() {
        use Rank::*;
        let now = Instant::now();
        let (truth, lie) = (outcome(arena::Winner::Red), outcome(arena::Winner::Green));
        let s = state(
            &[
                ("u1", Untrusted),
                ("u2", Untrusted),
                ("t", Trusted),
                ("l", Local),
            ],
            now,
        );
        // A local worker's word decides, but not alone.
        assert_eq!(decide(&s, &votes(&[("l", truth)]), now), None);
        assert_eq!(
            decide(&s, &votes(&[("u1", lie), ("u2", lie), ("l", truth)]), now),
            Some(truth)
        );
        // Two untrusted workers do not decide while a better one is live.
        assert_eq!(decide(&s, &votes(&[("u1", lie), ("u2", lie)]), now), None);
        // Untrusted workers do not outvote a trusted one while another
        // worker is live to play the game.
        assert_eq!(
            decide(&s, &votes(&[("t", truth), ("u1", lie), ("u2", lie)]), now),
            None
        );
        assert_eq!(
            decide(&s, &votes(&[("t", truth), ("u1", truth)]), now),
            Some(truth)
        );
        // Untrusted workers alone, nobody better: two that agree decide.
        let alone = state(
            &[("u1", Untrusted), ("u2", Untrusted), ("u3", Untrusted)],
            now,
        );
        assert_eq!(
            decide(&alone, &votes(&[("u1", lie), ("u2", truth)]), now),
            None,
            "no majority yet"
        );
        assert_eq!(
            decide(
                &alone,
                &votes(&[("u1", lie), ("u2", truth), ("u3", truth)]),
                now
            ),
            Some(truth)
        );
        // Once nobody else is live to play it, plain majority decides.
        let last = state(&[("t", Trusted), ("u1", Untrusted), ("u2", Untrusted)], now);
        assert_eq!(
            decide(
                &last,
                &votes(&[("t", lie), ("u1", truth), ("u2", truth)]),
                now
            ),
            Some(truth)
        );
    }

    #[test]
    fn spot_checks_come_at_the_rate_and_depend_on_the_seed() {
        let share = |seed| {
            (0..20_000)
                .filter(|g| spot_checked(seed, *g, "w1-abc", 0.03))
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
                .filter(|g| spot_checked(seed, *g, "w1-abc", 0.03))
                .collect()
        };
        assert_eq!(picks(1), picks(1), "reproducible");
        assert_ne!(picks(1), picks(2), "another database, other games");
        assert!(!spot_checked(1, 5, "w", 0.0) && spot_checked(1, 5, "w", 1.0));
    }
}
