//! The driver: a run's current generation, read from the store or carried
//! over, queued, and closed when its last tournament game is in (fitness,
//! breeding, the next generation stored in one transaction and queued from
//! memory); its exhibition games planned and queued; quarantines settled
//! between closes.

use super::*;
use dispatch::referee::Rollback;
use tracing::Instrument;

impl Coordinator {
    /// Puts the exhibition games the store holds without a result into the
    /// queue (at start-up, and after a quarantine cleared some).
    pub(super) async fn queue_stored_exhibitions(&self) -> Result<()> {
        for e in self.store.pending_exhibitions(None).await? {
            self.queue_exhibitions(
                e.run,
                e.generation,
                &e.config,
                std::slice::from_ref(&e.game),
                &e.unseen,
            );
        }
        Ok(())
    }

    /// Puts exhibition games of a run's generation into the queue (those
    /// queued already stay as they are). An evaluation game's world is the
    /// run's own (0) or one of `unseen`, its experiment's.
    pub(super) fn queue_exhibitions(
        &self,
        run: RunId,
        generation: u32,
        config: &RunConfig,
        games: &[PlannedExhibition],
        unseen: &[WorldSpec],
    ) {
        let mut s = self.lock();
        for e in games {
            if s.sched.queued(e.id) {
                continue;
            }
            let world = match (e.kind, e.world) {
                (GameKind::Evaluation, 0) => Some(&config.world),
                (GameKind::Evaluation, k) => unseen.get(k - 1),
                (_, k) => config.world_spec(k),
            };
            let Some(world) = world else {
                tracing::error!(
                    run = %run,
                    game = e.id.get(),
                    world = e.world,
                    "exhibition game in a world the run does not have; left out"
                );
                continue;
            };
            // A replay plays a tournament game again; KB is met in the
            // run's own game.
            let game = match e.kind {
                GameKind::Replay => config.tournament_game(),
                _ => config.game.clone(),
            };
            let assignment = Assignment {
                id: e.id,
                world: Arc::new(world.clone()),
                game: Arc::new(game),
                red: e.red,
                green: e.green,
                seed: e.seed,
                replay_of: (e.kind == GameKind::Replay).then_some(e.sensor_robot),
            };
            s.sched.set_engine(run, config.game.engine);
            s.sched.queue_exhibition(
                run,
                e.id,
                Game {
                    assignment,
                    generation,
                    kind: e.kind,
                    index: None,
                },
            );
        }
        drop(s);
        self.available.notify_waiters();
    }

    /// Reads a run's current generation from the store (at start-up): its
    /// population, its hall of fame (the champions of the generations the
    /// configuration names), its games — checked against the tournament
    /// planned again from the configuration — and its ancestor.
    pub(super) async fn read_generation(&self, run: &RunRow) -> Result<Generation> {
        let g = run.generations_done;
        let population: Vec<Member> = self
            .store
            .population(run.id, g)
            .await?
            .into_iter()
            .map(|(hash, genome)| Member { hash, genome })
            .collect();
        let mut hall = Vec::new();
        for h in cycle::hall_generations(&run.config, g) {
            hall.push((h, shared(&population, self.champion_of(run.id, h).await?)));
        }
        let games = self.store.games(run.id, g).await?;
        let ancestor = match g.checked_sub(1) {
            Some(previous) => Some(shared(
                &population,
                self.champion_of(run.id, previous).await?,
            )),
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
                        && game.red == *current.hash(plan.red)
                        && game.green == *current.hash(plan.green)
                });
        if !matches {
            return Err(EngineError::Broken(format!(
                "run {}: the stored games of generation {g} are not the tournament its configuration plans",
                run.id
            )));
        }
        Ok(current)
    }

    /// The champion of generation `g` of a run, from the store.
    pub(super) async fn champion_of(&self, run: RunId, g: u32) -> Result<Member> {
        let row = self
            .store
            .generation(run, g)
            .await?
            .or_broken(|| format!("run {run}: generation {g} is missing"))?;
        let genome = self
            .store
            .genome(&row.champion)
            .await?
            .or_broken(|| format!("champion genome {} is missing", row.champion))?;
        Ok(Member::new(row.champion, genome))
    }

    /// Puts a run's current generation into the queue: its games without a
    /// result become pending. `paused: None` keeps the run's pause state.
    pub(super) fn activate(
        &self,
        id: RunId,
        config: &RunConfig,
        generation: u32,
        paused: Option<bool>,
        mut current: Generation,
    ) -> Result<()> {
        let worlds = config.validate().map_err(|e| {
            EngineError::Broken(format!("run {id}: stored configuration is invalid: {e}"))
        })?;
        let mut s = self.lock();
        // A generation read from the store (a restart, a rollback, an
        // extension) lacks the results accepted since the read and not
        // stored yet: they count, and their games are not played again
        // (their checks in play check them). Any other check of a game
        // that is to be played again is of a result that is gone.
        for game in &mut current.games {
            if game.result.is_none()
                && let Some((_, accepted)) = s.unstored.get(&game.id)
                && accepted.kind.is_tournament()
            {
                game.result = Some(accepted.outcome);
            }
            if game.result.is_none() && s.sched.queued(game.id) {
                s.sched.forget_game(game.id);
                s.referee.forget(game.id);
            }
        }
        let mut entries = Vec::new();
        // Shared by every game of the generation.
        let tournament_game = Arc::new(config.tournament_game());
        let mut specs = HashMap::new();
        for (index, game) in current.games.iter().enumerate() {
            if game.result.is_some() {
                continue;
            }
            let world = match specs.entry(game.world) {
                std::collections::hash_map::Entry::Occupied(w) => Arc::clone(w.get()),
                std::collections::hash_map::Entry::Vacant(v) => {
                    let spec = config.world_spec(game.world).or_broken(|| {
                        format!("game {}: no training world {}", game.id, game.world)
                    })?;
                    Arc::clone(v.insert(Arc::new(spec.clone())))
                }
            };
            let assignment = Assignment {
                id: game.id,
                world,
                game: Arc::clone(&tournament_game),
                red: Player::Genome(game.red),
                green: Player::Genome(game.green),
                seed: game.seed,
                replay_of: None,
            };
            entries.push((
                game.id,
                Game {
                    assignment,
                    generation,
                    kind: GameKind::Tournament,
                    index: Some(index),
                },
            ));
        }
        let held = held_bytes(&current);
        // The results still to come in the run, as planned now: the audit
        // projects each worker's count from its share of them.
        let to_come = entries.len() as u64
            + u64::from(config.generations.saturating_sub(generation + 1))
                * current.planned.len() as u64;
        s.sched.set_engine(id, config.game.engine);
        s.sched.start_generation(id, paused, entries);
        s.referee.plan_run(id, to_come);
        s.runs.insert(
            id,
            RunState {
                config: config.clone(),
                worlds,
                generation,
                finalizing: false,
                started: self.clock.now(),
                current,
                held,
                audit: AuditStage::NotBegun,
                trace: GenerationTrace::new(id, generation),
            },
        );
        refresh_genomes(&mut s);
        drop(s);
        self.wake.notify_one();
        self.available.notify_waiters();
        Ok(())
    }

    /// Numbers a generation's planned games.
    pub(super) fn number_games(&self, generation: &Generation) -> Vec<GameRow> {
        let mut s = self.lock();
        generation
            .planned
            .iter()
            .map(|g: &PlannedGame| {
                let id = GameId::new(s.next_game);
                s.next_game += 1;
                GameRow {
                    id,
                    slot: g.slot,
                    leg: g.leg,
                    world: g.world,
                    red: *generation.hash(g.red),
                    green: *generation.hash(g.green),
                    seed: g.seed,
                    result: None,
                }
            })
            .collect()
    }

    /// How soon the driver tries again what failed (a write while the disk
    /// is full, a quarantine it could not settle).
    const RETRY: Duration = Duration::from_millis(500);

    /// The driver: closes every generation whose games are all in, and hands
    /// expired leases back to the queue. Runs until the process ends. It
    /// does not poll: it sleeps until it is woken (results in, a
    /// quarantine, a pause, the disk full) or the next lease runs out; only
    /// a failure is tried again on a timer.
    pub async fn drive(self: Arc<Self>) {
        loop {
            let mut retry = false;
            if self.storage_full() {
                if let Err(e) = self.retry_storage().await {
                    self.counters
                        .storage_retries_failed
                        .fetch_add(1, Ordering::Relaxed);
                    if !self.note_full(&e) {
                        tracing::error!(error = format!("{e:#}"), "storage still failing");
                    }
                }
                self.clock.sleep(Self::RETRY).await;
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
                retry = true;
            }
            let mut audit = Vec::new();
            let ready: Vec<RunId> = {
                let mut guard = self.lock();
                let s = &mut *guard;
                let now = self.clock.now();
                let expired = s.sched.expire(now);
                self.counters
                    .leases_expired
                    .fetch_add(expired as u64, Ordering::Relaxed);
                if expired > 0 {
                    self.available.notify_waiters();
                }
                // Workers that left without a word leave nothing behind.
                let gone = s.referee.forget_departed(&mut s.sched, now);
                for w in &gone {
                    s.sent.remove(w);
                    s.identities.remove(w);
                }
                if !gone.is_empty() {
                    tracing::info!(
                        workers = gone.len(),
                        "workers not heard from for two lease lengths forgotten (they must join again)"
                    );
                    self.available.notify_waiters();
                }
                let mut ready = Vec::new();
                for id in s.sched.generations_in() {
                    match start_closing(&mut *s, id) {
                        Step::Close => ready.push(id),
                        Step::Audit => audit.push(id),
                        Step::Wait => {}
                    }
                }
                ready
            };
            for id in audit {
                if let Err(e) = self.audit_run(id).await {
                    if !self.note_full(&e) {
                        tracing::error!(run = %id, error = format!("{e:#}"), "cannot begin the run's audit; will retry");
                    }
                    if let Some(r) = self.lock().runs.get_mut(&id) {
                        r.audit = AuditStage::NotBegun;
                    }
                    retry = true;
                }
            }
            for id in ready {
                if let Err(e) = self.close_generation(id).await {
                    if self.note_full(&e) {
                        // The close is in no part stored: read the run
                        // again once there is space, and close it then.
                        self.lock().reload_due.insert(id);
                        continue;
                    }
                    tracing::error!(run = %id, error = format!("{e:#}"), "run failed");
                    if let Err(stored) = self
                        .store
                        .set_status(id, RunStatus::Failed, Some(&format!("{e:#}")))
                        .await
                    {
                        // It stays running in the store: the next start
                        // reads it again and meets the same failure.
                        self.counters.store_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::error!(run = %id, error = %stored, "cannot store that the run failed; it is failed until the coordinator starts again");
                    }
                    // Its tournament games are void (exhibitions stand).
                    forget_run(&mut self.lock(), id);
                    let _ = self.events.send(Event::Run {
                        run: id,
                        status: RunStatus::Failed,
                    });
                }
            }
            let woken = self.wake.notified();
            // The next lease to run out, or the next worker to count as
            // departed, whichever comes first.
            let deadline = {
                let s = self.lock();
                match (s.sched.poll_timeout(), s.sched.next_departure()) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                }
            };
            let deadline = match (retry, deadline) {
                (true, _) => Some(self.clock.now() + Self::RETRY),
                (false, d) => d,
            };
            match deadline {
                Some(t) => {
                    clock::timeout_at(&*self.clock, t, woken).await;
                }
                None => woken.await,
            }
        }
    }

    /// For each worker quarantined since the last look: stores the
    /// quarantine, discards every result that rests on its word alone (a
    /// run whose closed generations held some goes back to the first of
    /// them, recorded as a rollback) and queues what is to be played again.
    /// Runs on the driver, so no generation closes meanwhile.
    pub(super) async fn settle_quarantines(&self) -> Result<()> {
        loop {
            let Some((worker, reason)) = self.lock().quarantine_due.first().cloned() else {
                return Ok(());
            };
            let writing = self.writing.lock().await;
            // Every accepted result is in the store first: the store is
            // where they are discarded.
            self.store_in_hand().await?;
            // One transaction, synced before anything acts on it.
            let discarded = self.store.quarantine_and_discard(&worker, &reason).await?;
            for d in &discarded {
                if let Some(Rollback { to, .. }) = d.rollback {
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
                        s.referee.forget(id);
                    }
                }
                self.reload(d.run).await?;
                for &fork in &d.failed_forks {
                    // Failed in the store: gone from the queues.
                    self.reload(fork).await?;
                    tracing::warn!(run = %fork, source = %d.run, worker = %worker, "fork failed: its inherited history rested on a quarantined worker's results");
                    let _ = self.events.send(Event::Run {
                        run: fork,
                        status: RunStatus::Failed,
                    });
                }
                match d.rollback {
                    Some(Rollback { from, to }) => {
                        self.counters.rollbacks.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(
                            run = %d.run,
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
                        run = %d.run,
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

    /// Begins run `id`'s audit, now that its last generation's games are
    /// all in: every result that counts on an audited worker's word alone
    /// whose draw falls below the audit's rate for that worker's count is
    /// checked (those not checked already are queued), and the last close
    /// waits until every check of the run is decided (docs/RELIABILITY.md
    /// §3a, "The audit"). A check that disagrees quarantines the liar and
    /// rolls the run back, as any check does.
    pub(super) async fn audit_run(&self, id: RunId) -> Result<()> {
        let writing = self.writing.lock().await;
        // Every result accepted is in the store, where the audit reads them.
        self.store_in_hand().await?;
        let results = self
            .store
            .unverified_results(id)
            .await
            .doing(|| format!("reading the results run {id}'s audit checks"))?;
        drop(writing);
        let pairs: Vec<(GameId, WorkerId)> = results
            .iter()
            .map(|r| (r.game.id, r.worker.clone()))
            .collect();
        let mut s = self.lock();
        let Some(run) = s.runs.get(&id) else {
            return Ok(()); // deleted meanwhile
        };
        let config = run.config.clone();
        let tournament_game = Arc::new(config.tournament_game());
        let picks = s.referee.audit_picks(&pairs);
        let mut checks = Vec::with_capacity(picks.len());
        for i in picks {
            let r = &results[i];
            let (Some(outcome), Some(world)) = (r.game.result, config.world_spec(r.game.world))
            else {
                continue;
            };
            let game = Game {
                assignment: Assignment {
                    id: r.game.id,
                    world: Arc::new(world.clone()),
                    game: Arc::clone(&tournament_game),
                    red: Player::Genome(r.game.red),
                    green: Player::Genome(r.game.green),
                    seed: r.game.seed,
                    replay_of: None,
                },
                generation: r.generation,
                kind: GameKind::Tournament,
                index: None,
            };
            checks.push((r.game.id, r.worker.clone(), outcome, game));
        }
        let queued = checks.len();
        let State {
            sched,
            referee,
            runs,
            ..
        } = &mut *s;
        let decided = referee.start_audit(sched, id, checks);
        if let Some(r) = runs.get_mut(&id) {
            r.audit = if decided {
                AuditStage::Done
            } else {
                AuditStage::Waiting
            };
        }
        drop(s);
        tracing::info!(run = %id, results = results.len(), queued, decided, "run's audit begun: its last generation closes once every check of it is decided");
        if decided {
            self.wake.notify_one();
        }
        self.available.notify_waiters();
        Ok(())
    }

    /// Closes a generation whose games are all in: fitness, statistics,
    /// the next generation bred and stored in one transaction, then queued
    /// straight from memory.
    /// Closes run `id`'s generation, whose results are all in, on the
    /// close's own thread (`closer`).
    pub(super) async fn close_generation(self: &Arc<Self>, id: RunId) -> Result<()> {
        let c = Arc::clone(self);
        self.closer.run(async move { c.close_here(id).await }).await
    }

    /// [`Coordinator::close_generation`], on the close's thread.
    async fn close_here(&self, id: RunId) -> Result<()> {
        let closing = self.clock.now();
        let (config, big_d, g, started, current, trace) = {
            let mut s = self.lock();
            let Some(r) = s.runs.get_mut(&id) else {
                // Deleted while its last results came in.
                return Ok(());
            };
            let current = std::mem::replace(&mut r.current, Generation::empty());
            // Its last result is in: the wait for it ends.
            let mut trace = std::mem::take(&mut r.trace);
            trace.close(id, r.generation);
            trace.last_games = None;
            let big_d: Vec<f64> = r
                .worlds
                .iter()
                .map(|w| f64::from(w.minimal_competence_distance()))
                .collect();
            (
                r.config.clone(),
                big_d,
                r.generation,
                r.started,
                current,
                trace,
            )
        };
        let span = trace.close.clone().unwrap_or_else(tracing::Span::none);
        let outcomes = current
            .games
            .iter()
            .map(|game| {
                game.result
                    .or_broken(|| format!("game {} has no result", game.id))
            })
            .collect::<Result<Vec<Outcome>>>()?;
        if outcomes.len() != current.planned.len() {
            return Err(EngineError::Broken(format!(
                "generation {g} has {} games, its tournament {}",
                outcomes.len(),
                current.planned.len()
            )));
        }
        let planned = &current.planned;
        let fitness = cycle::population_fitness(&config, &big_d, planned, &outcomes);
        let stats = cycle::statistics(&fitness, planned, &outcomes);
        let population = &current.population;
        let champion = population
            .get(stats.champion)
            .or_broken(|| "the champion is not in the population".into())?
            .clone();
        // Breeding (mutation, then each offspring hashed) is the close's
        // computation, here on its own thread: the workers are served
        // meanwhile. (Each offspring's compact form is made as it is
        // stored, one at a time, so that a close of a thousand grown
        // genomes holds no second copy of them.)
        let next = (g + 1 < config.generations).then(|| {
            let _breeding =
                tracing::info_span!(target: shell::SPANS, parent: &span, "breed").entered();
            breed(&config, g, population, &fitness, current.ancestor.as_ref())
        });
        let elapsed = self.clock.now().saturating_duration_since(started);
        let bred = self.clock.now().saturating_duration_since(closing);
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
            Some((members, offspring)) => {
                // No extension lands between here and the store: it takes
                // the same lock. One that landed while this close bred is
                // in memory: the next generation is planned with it.
                let writing = self.writing.lock().await;
                let config = {
                    let mut config = config.clone();
                    if let Some(r) = self.lock().runs.get(&id) {
                        config.generations = config.generations.max(r.config.generations);
                    }
                    config
                };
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
                            .or_broken(|| format!("the champion of generation {h} is not at hand"))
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
                let hashes: Vec<GenomeId> =
                    next_generation.population.iter().map(|m| m.hash).collect();
                // The workers are waiting: queue the next generation at once,
                // and store it while they play (no result is stored before).
                if self.deleted_while_closing(id) {
                    return Ok(());
                }
                self.activate(id, &config, g + 1, None, next_generation)?;
                let queued = self.clock.now().saturating_duration_since(closing);
                let stored = NewPopulation {
                    hashes: &hashes,
                    genomes: &offspring,
                };
                self.store_close(id, g, &close, Some((&stored, &next_games)))
                    .instrument(
                        tracing::info_span!(target: shell::SPANS, parent: &span, "store close"),
                    )
                    .await?;
                drop(writing);
                // Its next close may not fit now that it has grown. The
                // close is stored whatever comes of this: one not paused
                // now is looked at again after its next close.
                if let Err(e) = self.pause_over_memory().await {
                    self.counters.store_errors.fetch_add(1, Ordering::Relaxed);
                    tracing::error!(run = %id, error = format!("{e:#}"), "cannot pause the runs whose next close would not fit the memory limit now");
                }
                tracing::debug!(
                    run = %id,
                    generation = g,
                    bred_ms = bred.as_secs_f64() * 1000.0,
                    queued_ms = queued.as_secs_f64() * 1000.0,
                    stored_ms = self.clock.now().saturating_duration_since(closing).as_secs_f64() * 1000.0,
                    "next generation queued and stored"
                );
            }
            None => {
                let _writing = self.writing.lock().await;
                if self.deleted_while_closing(id) {
                    return Ok(());
                }
                self.store_close(id, g, &close, None)
                    .instrument(
                        tracing::info_span!(target: shell::SPANS, parent: &span, "store close"),
                    )
                    .await?;
                forget_run(&mut self.lock(), id);
                // Extended while this close was under way (it decided on
                // the length before): the last generation is opened again.
                // The run is finished and stored whatever comes of it: one
                // that cannot be opened now is opened at the next start.
                let reopen = async {
                    let planned = self.store.run(id).await?.map(|r| r.config.generations);
                    if let Some(longer) = planned.filter(|n| *n > g + 1) {
                        let extended = self.store.extend_run(id, longer).await?;
                        self.apply_extension(id, longer, extended.reopened).await?;
                        return Ok::<bool, EngineError>(true);
                    }
                    Ok(false)
                };
                match reopen.await {
                    Ok(true) => return Ok(()),
                    Ok(false) => {}
                    Err(e) => {
                        self.counters.store_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::error!(run = %id, error = format!("{e:#}"), "the run was extended as it finished; it goes on at the next start");
                        return Ok(());
                    }
                }
                // A run of an experiment: its champion's §V-C evaluation.
                // The run is finished whatever becomes of it: a plan that
                // cannot be stored now is made at the next finish or start.
                if let Err(e) = self.plan_evaluations().await {
                    self.counters.store_errors.fetch_add(1, Ordering::Relaxed);
                    tracing::error!(run = %id, error = format!("{e:#}"), "cannot plan the evaluation of the run's champion now; it is planned at the next run's finish or start-up");
                }
            }
        }
        // Stored with the close: queued from memory, like the next generation.
        self.queue_exhibitions(id, g, &config, &exhibitions, &[]);
        tracing::info!(
            run = %id,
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
        self.counters.generation_seconds.0.observe(elapsed);
        self.counters.close_us.fetch_add(
            self.clock
                .now()
                .saturating_duration_since(closing)
                .as_micros() as u64,
            Ordering::Relaxed,
        );
        if g + 1 >= config.generations {
            tracing::info!(run = %id, generations = config.generations, "run finished");
            let _ = self.events.send(Event::Run {
                run: id,
                status: RunStatus::Finished,
            });
        }
        Ok(())
    }
}

/// `member`, or the member of `population` that holds the same genome (the
/// hall of fame and the ancestor are often in the population too: held
/// once, as a close holds them).
pub(super) fn shared(population: &[Member], member: Member) -> Member {
    population
        .iter()
        .find(|m| m.hash == member.hash)
        .cloned()
        .unwrap_or(member)
}

/// Generation `g + 1` bred from generation `g` (`population` with its
/// `fitness`; ancestor elitism keeps the fittest of generation `g − 1`),
/// and its offspring as the store takes them: only offspring are new
/// (survivors and the ancestor are stored already).
fn breed(
    config: &RunConfig,
    g: u32,
    population: &[Member],
    fitness: &[f64],
    ancestor: Option<&Member>,
) -> (Vec<Member>, Vec<NewGenome>) {
    let next = cycle::next_generation(
        config.seed,
        g,
        population,
        fitness,
        &config.mutation,
        ancestor,
    );
    // Only offspring are new to the store; survivors and the ancestor are
    // the members they were (shared, not copied).
    let offspring = next
        .iter()
        .filter_map(|(origin, member)| match origin {
            Origin::Offspring(i) => Some(member.to_store(Some(&population[*i]))),
            _ => None,
        })
        .collect();
    (next.into_iter().map(|(_, m)| m).collect(), offspring)
}

/// The exhibition games of generation `g` (`evolution::exhibition`) with
/// their players named as the store names them, numbered from `next_id`.
pub(super) fn plan_exhibitions(
    config: &RunConfig,
    g: u32,
    champion: usize,
    generation: &Generation,
    next_id: &mut i64,
) -> Vec<PlannedExhibition> {
    let name = |side: Side| match side {
        Side::Seat(p) => crate::game::Player::Genome(*generation.hash(p)),
        Side::Kb => crate::game::Player::Kb,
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
                let id = GameId::new(*next_id);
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

/// Marks run `id`'s generation as being closed if its games are all in
/// and no close of it is under way; says whether it did (then the caller
/// closes it).
pub(super) fn start_closing(s: &mut State, id: RunId) -> Step {
    let State {
        sched,
        runs,
        referee,
        ..
    } = s;
    match runs.get_mut(&id) {
        Some(r) if !r.finalizing && sched.generation_in(id) => {
            let last = r.generation + 1 >= r.config.generations;
            if last && r.audit == AuditStage::Waiting && !referee.auditing(id) {
                r.audit = AuditStage::Done;
            }
            match (last, r.audit) {
                (true, AuditStage::NotBegun) => {
                    r.audit = AuditStage::Beginning;
                    Step::Audit
                }
                (true, AuditStage::Beginning | AuditStage::Waiting) => Step::Wait,
                _ => {
                    r.finalizing = true;
                    Step::Close
                }
            }
        }
        _ => Step::Wait,
    }
}

/// What the driver does with a run whose generation's games are all in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Step {
    /// Close the generation.
    Close,
    /// Its last generation: audit it first.
    Audit,
    /// Nothing yet (its audit waits for checks, or it is closing).
    Wait,
}
