//! The coordinator's core: which games are waiting, who holds which lease,
//! and the driver that closes each generation and breeds the next.
//!
//! The database is the truth; this in-memory state is rebuilt from it at
//! start-up (every game of a current generation without a result is
//! pending), so a restart at any moment loses nothing and repeats nothing
//! that was stored.

use crate::evolution::{self, RunConfig, genome_hash};
use crate::store::{Recorded, RunRow, RunStatus, Store};
use anyhow::{Context, Result};
use arena::{Outcome, World};
use proto::v1;
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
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
    /// Sum of generation durations, for the average in `/metrics`.
    pub generation_ms: AtomicU64,
}

#[derive(Debug)]
struct GameEntry {
    run: i64,
    spec: v1::GameSpec,
    lease: Option<(String, Instant)>,
    /// Every worker this game was ever leased to: they may report it.
    holders: HashSet<String>,
    /// For an exhibition game (protocol id < 0): its kind and generation.
    exhibition: Option<(String, u32)>,
}

#[derive(Debug)]
struct RunState {
    config: RunConfig,
    world: World,
    generation: u32,
    pending: VecDeque<i64>,
    outstanding: usize,
    paused: bool,
    finalizing: bool,
    started: Instant,
    /// This generation's population (hash, genome) when it was bred in this
    /// process, so closing the generation need not read and parse it again.
    population: Option<Vec<(String, neural::Genome)>>,
}

#[derive(Debug, Default)]
struct State {
    runs: BTreeMap<i64, RunState>,
    games: HashMap<i64, GameEntry>,
    /// Round-robin cursor over runs, so concurrent runs share the workers.
    cursor: i64,
    workers: HashMap<String, Instant>,
    /// Exhibition games waiting (protocol ids, negative), served after the
    /// tournament games so they never hold evolution up.
    exhibitions: VecDeque<i64>,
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
    /// An absolute-fitness measurement against the KB controller finished.
    Absolute {
        run: i64,
        generation: u32,
        win_rate: f64,
        ci95: [f64; 2],
    },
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
}

impl Coordinator {
    /// Loads every unfinished run from the store.
    pub async fn load(store: Store, lease: Duration) -> Result<Arc<Coordinator>> {
        let c = Arc::new(Coordinator {
            store,
            state: Mutex::new(State::default()),
            wake: Notify::new(),
            available: Notify::new(),
            lease,
            counters: Counters::default(),
            next_worker: AtomicU64::new(1),
            events: tokio::sync::broadcast::channel(256).0,
            recent: Mutex::new(VecDeque::new()),
        });
        for run in c.store.runs().await? {
            if matches!(run.status, RunStatus::Running | RunStatus::Paused) {
                c.activate(&run, None).await?;
            }
        }
        c.queue_exhibitions(None).await?;
        Ok(c)
    }

    /// Puts exhibition games without a result into the queue: all of them
    /// (start-up) or those of one run's generation (just planned).
    async fn queue_exhibitions(&self, only: Option<(i64, u32)>) -> Result<()> {
        let rows = self.store.pending_exhibitions(only).await?;
        let mut s = self.lock();
        for e in rows {
            let game_id = -e.id;
            if s.games.contains_key(&game_id) {
                continue;
            }
            let replay_of = (e.kind == "replay").then_some(e.sensor_robot);
            let spec = v1::GameSpec::describe(
                game_id,
                &e.config.world,
                &e.config.game,
                &e.red,
                &e.green,
                e.seed,
                replay_of,
            );
            s.games.insert(
                game_id,
                GameEntry {
                    run: e.run,
                    spec,
                    lease: None,
                    holders: HashSet::new(),
                    exhibition: Some((e.kind, e.generation)),
                },
            );
            s.exhibitions.push_back(game_id);
        }
        drop(s);
        self.available.notify_waiters();
        Ok(())
    }

    /// Records exhibition results (negative protocol ids); closes an
    /// absolute-fitness measurement when its last game is in.
    async fn report_exhibitions(
        &self,
        worker: &str,
        results: &[&v1::GameResult],
    ) -> Result<Vec<Verdict>> {
        let mut verdicts = Vec::with_capacity(results.len());
        for r in results {
            let entry = {
                let s = self.lock();
                s.games.get(&r.game_id).map(|e| {
                    (
                        e.holders.contains(worker),
                        e.spec.max_ticks,
                        e.run,
                        e.exhibition.clone(),
                    )
                })
            };
            let (max_ticks, info) = match entry {
                Some((false, ..)) => {
                    verdicts.push(Verdict::Rejected(
                        "this game is not leased to this worker".into(),
                    ));
                    continue;
                }
                Some((true, max_ticks, run, info)) => (max_ticks, info.map(|(k, g)| (run, k, g))),
                None => (MAX_TICKS_LIMIT, None),
            };
            let outcome = match r.outcome(max_ticks) {
                Ok(o) => o,
                Err(e) => {
                    verdicts.push(Verdict::Rejected(e.to_string()));
                    continue;
                }
            };
            // A replay must be a replay of this very game.
            let replay = if r.replay.is_empty() {
                None
            } else {
                match serde_json::from_slice::<arena::Replay>(&r.replay) {
                    Ok(replay) if replay.outcome == outcome => Some(&r.replay[..]),
                    _ => {
                        verdicts.push(Verdict::Rejected(
                            "the replay does not match the reported outcome".into(),
                        ));
                        continue;
                    }
                }
            };
            let wanted = info.as_ref().is_some_and(|(_, kind, _)| kind == "replay");
            if wanted && replay.is_none() {
                verdicts.push(Verdict::Rejected("this game asked for a replay".into()));
                continue;
            }
            match self
                .store
                .record_exhibition(-r.game_id, &outcome, replay)
                .await?
            {
                Recorded::Accepted => {
                    self.lock().games.remove(&r.game_id);
                    verdicts.push(Verdict::Accepted);
                    if let Some((run, kind, generation)) = info {
                        if kind == "absolute" {
                            if let Some(a) = self.store.close_absolute(run, generation).await? {
                                tracing::info!(
                                    run,
                                    generation,
                                    win_rate = a.win_rate,
                                    games = a.games,
                                    "absolute fitness against the KB controller"
                                );
                                let _ = self.events.send(Event::Absolute {
                                    run,
                                    generation,
                                    win_rate: a.win_rate,
                                    ci95: a.ci95,
                                });
                            }
                        }
                    }
                }
                Recorded::Duplicate => verdicts.push(Verdict::Accepted),
                Recorded::Conflict(stored) => {
                    self.counters.violations.fetch_add(1, Ordering::Relaxed);
                    tracing::error!(
                        game = r.game_id,
                        worker,
                        ?stored,
                        "determinism violation in an exhibition game"
                    );
                    verdicts.push(Verdict::Rejected(
                        "disagrees with the result already accepted for this game".into(),
                    ));
                }
                Recorded::Unknown => verdicts.push(Verdict::Rejected("unknown game".into())),
            }
        }
        Ok(verdicts)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panic while holding the lock is a bug; the state is still usable.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Puts a run's current generation into the queue.
    async fn activate(
        &self,
        run: &RunRow,
        population: Option<Vec<(String, neural::Genome)>>,
    ) -> Result<()> {
        let world = run
            .config
            .validate()
            .map_err(|e| anyhow::anyhow!("run {}: stored configuration is invalid: {e}", run.id))?;
        let g = run.generations_done;
        let games = self.store.games(run.id, g).await?;
        let mut pending = VecDeque::new();
        let mut entries = Vec::new();
        for game in &games {
            if game.result.is_none() {
                pending.push_back(game.id);
                let spec = v1::GameSpec::describe(
                    game.id,
                    &run.config.world,
                    &run.config.game,
                    &game.red,
                    &game.green,
                    game.seed,
                    None,
                );
                entries.push((
                    game.id,
                    GameEntry {
                        run: run.id,
                        spec,
                        lease: None,
                        holders: HashSet::new(),
                        exhibition: None,
                    },
                ));
            }
        }
        let mut s = self.lock();
        s.runs.insert(
            run.id,
            RunState {
                config: run.config.clone(),
                world,
                generation: g,
                outstanding: pending.len(),
                pending,
                paused: run.status == RunStatus::Paused,
                finalizing: false,
                started: Instant::now(),
                population,
            },
        );
        s.games.extend(entries);
        drop(s);
        self.wake.notify_one();
        self.available.notify_waiters();
        Ok(())
    }

    /// Creates a run from a (validated here) configuration and queues its
    /// first generation.
    pub async fn create_run(&self, config: RunConfig) -> Result<i64, crate::api::ApiError> {
        config
            .validate()
            .map_err(|e| crate::api::ApiError::invalid(&e.field, &e.reason))?;
        let mut seeds = Vec::with_capacity(config.seed_genomes.len());
        for (i, hash) in config.seed_genomes.iter().enumerate() {
            let field = format!("seed_genomes[{i}]");
            let body = self.store.genome(hash).await?.ok_or_else(|| {
                crate::api::ApiError::invalid(&field, &format!("no genome {hash}"))
            })?;
            let genome = neural::Genome::from_json(&body)
                .map_err(|e| crate::api::ApiError::Internal(e.into()))?;
            if genome.inputs() != config.game.inputs() || genome.outputs().len() != 2 {
                return Err(crate::api::ApiError::invalid(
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
        let population = evolution::initial_population(&config, &seeds)
            .map_err(|e| crate::api::ApiError::invalid("init", &e.to_string()))?;
        let games = evolution::tournament(config.seed, 0, config.population);
        let id = self.store.create_run(&config, &population, &games).await?;
        let run = self
            .store
            .run(id)
            .await?
            .context("the run just created is missing")?;
        let population = population
            .into_iter()
            .map(|g| (genome_hash(&g), g))
            .collect();
        self.activate(&run, Some(population)).await?;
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
        if let Some(r) = self.lock().runs.get_mut(&id) {
            r.paused = paused;
        }
        self.wake.notify_one();
        self.available.notify_waiters();
        let _ = self.events.send(Event::Run { run: id, status });
        Ok(Some(status))
    }

    pub fn register_worker(&self) -> String {
        let n = self.next_worker.fetch_add(1, Ordering::Relaxed);
        let id = format!("w{n}-{:x}", std::process::id());
        self.lock().workers.insert(id.clone(), Instant::now());
        id
    }

    /// Whether `worker` is known; refreshes its heartbeat and its leases.
    pub fn heartbeat(&self, worker: &str) -> bool {
        let mut s = self.lock();
        let now = Instant::now();
        match s.workers.get_mut(worker) {
            Some(seen) => *seen = now,
            None => return false,
        }
        let deadline = now + self.lease;
        for g in s.games.values_mut() {
            if let Some((w, d)) = &mut g.lease {
                if w == worker {
                    *d = deadline;
                }
            }
        }
        true
    }

    /// Results accepted per second over the last minute.
    pub fn games_per_second(&self) -> f64 {
        let mut recent = self.recent.lock().unwrap_or_else(|e| e.into_inner());
        let cutoff = Instant::now() - Duration::from_secs(60);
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
        let cutoff = Instant::now() - self.lease;
        self.lock()
            .workers
            .values()
            .filter(|t| **t > cutoff)
            .count()
    }

    pub fn leases_outstanding(&self) -> usize {
        self.lock()
            .games
            .values()
            .filter(|g| g.lease.is_some())
            .count()
    }

    /// Like [`Coordinator::lease`], but when nothing is waiting, waits up to
    /// `wait` for games to appear (a long poll: no worker sleeps while work
    /// is ready).
    pub async fn lease_or_wait(
        &self,
        worker: &str,
        max: usize,
        wait: Duration,
    ) -> Option<Vec<v1::GameSpec>> {
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            let ready = self.available.notified();
            let games = self.lease(worker, max).await?;
            if !games.is_empty() || tokio::time::Instant::now() >= deadline {
                return Some(games);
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
    /// runs in turn. `None` if the worker is unknown (it must join again).
    pub async fn lease(&self, worker: &str, max: usize) -> Option<Vec<v1::GameSpec>> {
        let specs = {
            let mut s = self.lock();
            let now = Instant::now();
            if !s.workers.contains_key(worker) {
                return None;
            }
            s.workers.insert(worker.to_string(), now);
            expire(&mut s, now, &self.counters);
            // Near the end of a generation, split what is left evenly among
            // the connected workers, so none idles while another plays a
            // long batch: the generation ends when its last game does.
            let cutoff = now - self.lease;
            let workers = s.workers.values().filter(|t| **t > cutoff).count().max(1);
            let waiting: usize = s
                .runs
                .values()
                .filter(|r| !r.paused)
                .map(|r| r.pending.len())
                .sum::<usize>()
                + s.exhibitions.len();
            let max = max.min(waiting.div_ceil(workers).max(1));
            let ids: Vec<i64> = s
                .runs
                .iter()
                .filter(|(_, r)| !r.paused && !r.pending.is_empty())
                .map(|(id, _)| *id)
                .collect();
            let mut taken = Vec::new();
            if !ids.is_empty() {
                // Start after the last run served; take one game per run per
                // round until the batch is full.
                let start = ids.iter().position(|id| *id > s.cursor).unwrap_or(0);
                let mut order: Vec<i64> =
                    ids[start..].iter().chain(&ids[..start]).copied().collect();
                while taken.len() < max && !order.is_empty() {
                    order.retain(|id| {
                        if taken.len() >= max {
                            return true;
                        }
                        let run = s.runs.get_mut(id).map(|r| r.pending.pop_front());
                        match run {
                            Some(Some(game)) => {
                                taken.push((*id, game));
                                true
                            }
                            _ => false,
                        }
                    });
                }
                if let Some((last, _)) = taken.last() {
                    s.cursor = *last;
                }
            }
            // Exhibition games fill what the tournament leaves.
            while taken.len() < max {
                let Some(game) = s.exhibitions.pop_front() else {
                    break;
                };
                let run = s.games.get(&game).map_or(0, |e| e.run);
                taken.push((run, game));
            }
            let deadline = now + self.lease;
            taken
                .iter()
                .filter_map(|(_, game)| {
                    let e = s.games.get_mut(game)?;
                    e.lease = Some((worker.to_string(), deadline));
                    e.holders.insert(worker.to_string());
                    Some(e.spec.clone())
                })
                .collect::<Vec<_>>()
        };
        Some(specs)
    }

    /// Validates and stores reported results. A result acknowledged as
    /// accepted is committed.
    pub async fn report(&self, worker: &str, all: &[v1::GameResult]) -> Result<Vec<Verdict>> {
        // Exhibition games (negative ids) take their own path.
        let exhibitions: Vec<&v1::GameResult> = all.iter().filter(|r| r.game_id < 0).collect();
        let tournament: Vec<v1::GameResult> =
            all.iter().filter(|r| r.game_id >= 0).cloned().collect();
        let mut side = self
            .report_exhibitions(worker, &exhibitions)
            .await?
            .into_iter();
        let mut main = self
            .report_tournament(worker, &tournament)
            .await?
            .into_iter();
        Ok(all
            .iter()
            .map(|r| {
                let v = if r.game_id < 0 {
                    side.next()
                } else {
                    main.next()
                };
                v.unwrap_or(Verdict::Rejected("internal: lost verdict".into()))
            })
            .collect())
    }

    async fn report_tournament(
        &self,
        worker: &str,
        results: &[v1::GameResult],
    ) -> Result<Vec<Verdict>> {
        let mut verdicts = vec![Verdict::Accepted; results.len()];
        let mut valid: Vec<(usize, i64, Outcome)> = Vec::new();
        {
            let mut s = self.lock();
            if let Some(seen) = s.workers.get_mut(worker) {
                *seen = Instant::now();
            }
            for (i, r) in results.iter().enumerate() {
                let verdict = match s.games.get(&r.game_id) {
                    Some(e) if !e.holders.contains(worker) => {
                        Err("this game is not leased to this worker".to_string())
                    }
                    Some(e) => r.outcome(e.spec.max_ticks).map_err(|e| e.to_string()),
                    // Not current: an old game (a late duplicate) or none at
                    // all; the store tells which.
                    None => r.outcome(MAX_TICKS_LIMIT).map_err(|e| e.to_string()),
                };
                match verdict {
                    Ok(outcome) => valid.push((i, r.game_id, outcome)),
                    Err(reason) => verdicts[i] = Verdict::Rejected(reason),
                }
            }
        }
        let current: HashSet<i64> = {
            let s = self.lock();
            valid
                .iter()
                .filter(|(_, id, _)| s.games.contains_key(id))
                .map(|(_, id, _)| *id)
                .collect()
        };
        let batch: Vec<(i64, &str, Outcome)> =
            valid.iter().map(|(_, id, o)| (*id, worker, *o)).collect();
        let recorded = self.store.record_results(&batch).await?;
        let mut finished_runs = Vec::new();
        {
            let mut s = self.lock();
            for ((i, id, _), rec) in valid.iter().zip(recorded) {
                match rec {
                    Recorded::Accepted => {
                        self.counters.games_accepted.fetch_add(1, Ordering::Relaxed);
                        if let Some(e) = s.games.remove(id) {
                            if let Some(run) = s.runs.get_mut(&e.run) {
                                run.pending.retain(|g| g != id);
                                run.outstanding = run.outstanding.saturating_sub(1);
                                if run.outstanding == 0 {
                                    finished_runs.push(e.run);
                                }
                            }
                        }
                    }
                    Recorded::Duplicate => {
                        self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
                    }
                    Recorded::Conflict(stored) => {
                        self.counters.violations.fetch_add(1, Ordering::Relaxed);
                        tracing::error!(
                            game = id,
                            worker,
                            ?stored,
                            "determinism violation: a duplicate result disagrees with the accepted one"
                        );
                        verdicts[*i] = Verdict::Rejected(
                            "disagrees with the result already accepted for this game".into(),
                        );
                    }
                    Recorded::Unknown => {
                        verdicts[*i] = Verdict::Rejected(if current.contains(id) {
                            "unknown game".into()
                        } else {
                            "unknown game or not leased to this worker".into()
                        });
                    }
                }
            }
        }
        let accepted = verdicts.iter().filter(|v| **v == Verdict::Accepted).count();
        if accepted > 0 {
            let mut recent = self.recent.lock().unwrap_or_else(|e| e.into_inner());
            recent.push_back((Instant::now(), accepted));
            if recent.len() > 100_000 {
                recent.pop_front();
            }
        }
        for v in &verdicts {
            if matches!(v, Verdict::Rejected(_)) {
                self.counters.rejected.fetch_add(1, Ordering::Relaxed);
            }
        }
        if !finished_runs.is_empty() {
            self.wake.notify_one();
        }
        Ok(verdicts)
    }

    /// The driver: closes every generation whose games are all in, and hands
    /// expired leases back to the queue. Runs until the process ends.
    pub async fn drive(self: Arc<Self>) {
        loop {
            let ready: Vec<i64> = {
                let mut s = self.lock();
                expire(&mut s, Instant::now(), &self.counters);
                let ready: Vec<i64> = s
                    .runs
                    .iter()
                    .filter(|(_, r)| r.outstanding == 0 && !r.finalizing && !r.paused)
                    .map(|(id, _)| *id)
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
                    tracing::error!(run = id, error = format!("{e:#}"), "run failed");
                    let _ = self
                        .store
                        .set_status(id, RunStatus::Failed, Some(&format!("{e:#}")))
                        .await;
                    self.lock().runs.remove(&id);
                }
            }
            let _ = tokio::time::timeout(Duration::from_millis(500), self.wake.notified()).await;
        }
    }

    async fn close_generation(&self, id: i64) -> Result<()> {
        let closing = Instant::now();
        let (config, big_d, g, started, cached) = {
            let mut s = self.lock();
            let r = s.runs.get_mut(&id).context("run vanished")?;
            (
                r.config.clone(),
                f64::from(r.world.minimal_competence_distance()),
                r.generation,
                r.started,
                r.population.take(),
            )
        };
        let population = match cached {
            Some(p) => p,
            None => self.store.population(id, g).await?,
        };
        let games = self.store.games(id, g).await?;
        let p = population.len();
        let mut legs: Vec<[Option<Outcome>; 2]> = vec![[None, None]; p];
        for game in &games {
            let outcome = game
                .result
                .with_context(|| format!("game {} has no result", game.id))?;
            legs[game.slot][usize::from(game.leg)] = Some(outcome);
        }
        let mut fitness = Vec::with_capacity(p);
        for (slot, pair) in legs.iter().enumerate() {
            let (Some(red), Some(green)) = (pair[0], pair[1]) else {
                anyhow::bail!("slot {slot} of generation {g} lacks a game");
            };
            fitness.push(evolution::fitness(&config.fitness, big_d, &red, &green));
        }
        let outcomes: Vec<Outcome> = games.iter().filter_map(|g| g.result).collect();
        let stats = evolution::statistics(&fitness, &outcomes);
        let champion = population[stats.champion].0.clone();
        let genomes: Vec<neural::Genome> = population.into_iter().map(|(_, g)| g).collect();
        let last = g + 1 >= config.generations;
        let next = if last {
            None
        } else {
            // Ancestor elitism: the fittest of generation (g + 1) − 2.
            let ancestor = if g >= 1 {
                let row = self
                    .store
                    .generation(id, g - 1)
                    .await?
                    .context("previous generation missing")?;
                let body = self
                    .store
                    .genome(&row.champion)
                    .await?
                    .context("champion genome missing")?;
                Some(neural::Genome::from_json(&body)?)
            } else {
                None
            };
            let next = evolution::next_generation(
                config.seed,
                g,
                &genomes,
                &fitness,
                &config.mutation,
                ancestor.as_ref(),
            );
            let games = evolution::tournament(config.seed, g + 1, config.population);
            Some((next, games))
        };
        let elapsed = started.elapsed();
        let next_hashes = self
            .store
            .finish_generation(
                id,
                g,
                &fitness,
                &stats,
                &champion,
                elapsed.as_millis() as i64,
                next.as_ref().map(|(p, games)| (&p[..], &games[..])),
                &exhibitions(&config, g, stats.champion, &champion, &games),
            )
            .await?;
        self.queue_exhibitions(Some((id, g))).await?;
        tracing::info!(
            run = id,
            generation = g,
            best = stats.best,
            mean = format!("{:.3}", stats.mean),
            wins = stats.wins,
            positive = stats.positive,
            games_per_s = format!(
                "{:.1}",
                games.len() as f64 / elapsed.as_secs_f64().max(1e-9)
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
        // Load the next generation (or drop the finished run).
        self.lock().runs.remove(&id);
        if let Some((next, _)) = next {
            let run = self.store.run(id).await?.context("run vanished")?;
            let population = next_hashes.into_iter().zip(next).collect();
            self.activate(&run, Some(population)).await?;
            tracing::debug!(
                run = id,
                generation = g,
                close_ms = closing.elapsed().as_secs_f64() * 1000.0,
                "next generation queued"
            );
        } else {
            tracing::info!(run = id, generations = config.generations, "run finished");
            let _ = self.events.send(Event::Run {
                run: id,
                status: RunStatus::Finished,
            });
        }
        Ok(())
    }
}

/// The games generation `g` adds beside the tournament: the champion's two
/// games again, recorded as replays (the same seeds and opponents, so the
/// same games), and every `absolute_fitness.every` generations the champion
/// against the knowledge-based controller by the §V-C protocol.
fn exhibitions(
    config: &RunConfig,
    g: u32,
    champion_slot: usize,
    champion: &str,
    games: &[crate::store::GameRow],
) -> Vec<crate::store::PlannedExhibition> {
    use crate::store::PlannedExhibition;
    let mut out: Vec<PlannedExhibition> = games
        .iter()
        .filter(|game| config.replays && game.slot == champion_slot)
        .map(|game| PlannedExhibition {
            kind: "replay",
            idx: u32::from(game.leg),
            red: game.red.clone(),
            green: game.green.clone(),
            seed: game.seed,
            side: if game.leg == 0 {
                arena::Team::Red
            } else {
                arena::Team::Green
            },
            // The champion's first robot: red robots come first.
            sensor_robot: if game.leg == 0 {
                0
            } else {
                config.game.robots_per_team as u32
            },
        })
        .collect();
    let every = config.absolute_fitness.every;
    if every > 0 && (g + 1) % every == 0 {
        let seed = arena::derive_seed(config.seed ^ 0x000A_B501_u64, u64::from(g));
        for i in 0..config.absolute_fitness.games {
            let (game_seed, side) = arena::evaluation::evaluation_game(seed, u64::from(i));
            let (red, green) = match side {
                arena::Team::Red => (champion.to_string(), proto::KB.to_string()),
                arena::Team::Green => (proto::KB.to_string(), champion.to_string()),
            };
            out.push(PlannedExhibition {
                kind: "absolute",
                idx: i,
                red,
                green,
                seed: game_seed,
                side,
                sensor_robot: 0,
            });
        }
    }
    out
}

/// Hands expired leases back to the front of their run's queue.
fn expire(s: &mut State, now: Instant, counters: &Counters) {
    let mut back: Vec<(i64, i64)> = Vec::new();
    for (id, g) in s.games.iter_mut() {
        if let Some((_, deadline)) = &g.lease {
            if *deadline <= now {
                if let Some((worker, _)) = g.lease.take() {
                    tracing::info!(game = id, %worker, "lease expired; the game goes back to the queue");
                }
                back.push((g.run, *id));
            }
        }
    }
    back.sort();
    for (run, game) in back.into_iter().rev() {
        if game < 0 {
            counters.leases_expired.fetch_add(1, Ordering::Relaxed);
            s.exhibitions.push_front(game);
            continue;
        }
        if let Some(r) = s.runs.get_mut(&run) {
            counters.leases_expired.fetch_add(1, Ordering::Relaxed);
            r.pending.push_front(game);
        }
    }
}
