//! Results: the one accept path of every reported result, the buffer of
//! accepted results and their storage (acknowledged once stored), and what
//! stored results make ready to watch.

use super::error::Doing;
use super::*;
use dispatch::referee::{Counted, Effect, Judgement};

impl Coordinator {
    /// Validates and stores reported results. A result acknowledged as
    /// accepted is committed.
    pub async fn report(
        self: &Arc<Self>,
        worker: &WorkerId,
        all: &[Reported],
    ) -> Result<Vec<Verdict>> {
        let arrived = self.clock.now();
        let verdicts = self.report_all(worker, all).await;
        if let Err(e) = &verdicts {
            self.note_full(e);
        }
        self.counters
            .report_seconds
            .0
            .observe(self.clock.now().saturating_duration_since(arrived));
        verdicts
    }

    pub(super) async fn report_all(
        self: &Arc<Self>,
        worker: &WorkerId,
        all: &[Reported],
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
    pub(super) async fn accept_results(
        self: &Arc<Self>,
        worker: &WorkerId,
        results: &[Reported],
    ) -> Result<Vec<Verdict>> {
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
        let Judged {
            mut verdicts,
            mut conflicts,
            to_check,
            finished_runs,
            accepted,
            buffered,
            moved,
            quarantined,
            marked,
            trusted,
            audited,
            seq,
        } = self.judge_batch(&mut self.lock(), worker, results, &replays);
        if quarantined {
            self.wake.notify_one();
        }
        if !trusted.is_empty() {
            self.keep_trust(&trusted).await?;
        }
        if accepted > 0 {
            self.counters
                .games_accepted
                .fetch_add(accepted, Ordering::Relaxed);
        }
        if !finished_runs.is_empty() || audited {
            self.wake.notify_one();
        }
        if moved || quarantined {
            // Queues changed: any worker waiting may lease again.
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
                game = game.get(),
                worker = %worker,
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
        if buffered > 0 || marked {
            // Acknowledged means stored (and what it verified marked).
            self.stored_by(seq).await?;
        }
        Ok(verdicts)
    }

    /// Judges a batch of `worker`'s results under the state (the part of
    /// [`Coordinator::accept_results`] that needs it, in one hold).
    fn judge_batch(
        &self,
        s: &mut State,
        worker: &WorkerId,
        results: &[Reported],
        replays: &[Option<Option<Outcome>>],
    ) -> Judged {
        let mut verdicts = vec![Verdict::Duplicate; results.len()];
        // Results for games not held any more: compared with the accepted
        // one in memory, or else in the store.
        let mut conflicts: Vec<Conflict> = Vec::new();
        let mut to_check: Vec<(usize, GameId, Outcome)> = Vec::new();
        let mut finished_runs = Vec::new();
        // Tournament results accepted (the games a second in `/metrics`),
        // and results of any kind.
        let mut accepted = 0;
        let mut buffered = 0;
        // Whether a judgement other than a result that counts moved the
        // scheduler's queues.
        let mut moved = false;
        // Other workers whose copies of the games settled here were taken
        // back.
        let mut woken: Vec<WorkerId> = Vec::new();
        let quarantines = s.quarantine_due.len();
        let queued = s.sched.queued_total();
        let now = self.clock.now();
        s.sched.seen(worker, now);
        let seq = s.accepted_seq + 1;
        for (i, r) in results.iter().enumerate() {
            let id = r.game;
            let (max_ticks, held) = match s.sched.holding(worker, id) {
                Holding::NotHeld => {
                    verdicts[i] =
                        Verdict::Rejected("this game is not leased to this worker".into());
                    continue;
                }
                Holding::Held(g) => (g.assignment.game.max_ticks, Some(g.kind)),
                Holding::Unknown => (MAX_TICKS_LIMIT, None),
            };
            let checked = r.outcome.as_ref().map_err(String::clone).and_then(|o| {
                proto::within_ticks(o, max_ticks)
                    .map(|()| *o)
                    .map_err(|e| e.to_string())
            });
            let outcome = match checked {
                Ok(o) => o,
                Err(reason) => {
                    verdicts[i] = Verdict::Rejected(reason);
                    continue;
                }
            };
            let Some(kind) = held else {
                match s.unstored.get(&id) {
                    Some((_, a)) if a.outcome == outcome => {
                        self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
                    }
                    Some((_, a)) => conflicts.push((i, id, outcome, a.outcome, false)),
                    None => to_check.push((i, id, outcome)),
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
                    verdicts[i] =
                        Verdict::Rejected("the replay does not match the reported outcome".into());
                    continue;
                }
                (GameKind::Replay, None) => {
                    verdicts[i] = Verdict::Rejected("this game asked for a replay".into());
                    continue;
                }
                (GameKind::Absolute | GameKind::Evaluation, None) => None,
            };
            let judgement = {
                let State { sched, referee, .. } = &mut *s;
                referee.judge(sched, worker, id, kind, outcome, now)
            };
            let Counted {
                outcome,
                by,
                verified,
                settled,
            } = match judgement {
                Judgement::Counts(counted) => counted,
                // Each of these may have handed a game to another
                // worker (a held vote, a check that disagrees) or
                // settled one (a check): waiting workers look again.
                Judgement::Held => {
                    verdicts[i] = Verdict::Held;
                    moved = true;
                    continue;
                }
                Judgement::Duplicate => {
                    verdicts[i] = Verdict::Duplicate;
                    moved = true;
                    continue;
                }
                Judgement::Rejected(reason) => {
                    verdicts[i] = Verdict::Rejected(reason);
                    moved = true;
                    continue;
                }
            };
            verdicts[i] = Verdict::Committed;
            buffered += 1;
            if kind.is_tournament() {
                accepted += 1;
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
            // Their copies are settled: their shares are free again.
            woken.extend(settled.others);
            s.unstored.insert(
                id,
                (
                    seq,
                    AcceptedResult {
                        game: id,
                        worker: by,
                        outcome,
                        verified,
                        kind,
                        replay,
                    },
                ),
            );
        }
        let (verified_later, trusted, audited) = apply_effects(s);
        let marked = !verified_later.is_empty();
        s.marks.extend(verified_later);
        if buffered > 0 || marked {
            s.accepted_seq = seq;
        }
        let quarantined = s.quarantine_due.len() > quarantines;
        // Games this batch put in a queue: checks of the results it
        // brought, a vote's game back in its queue.
        let queued_here = s.sched.queued_total() - queued;
        if !moved && !quarantined && (buffered > 0 || queued_here > 0) {
            // This worker's share and the shares of those whose copies
            // were settled changed: their long polls and streams may find
            // games now. Each game queued here is one game for one other
            // worker: a few more of the waiting are woken than there are
            // such games (one woken may not play it: it played it, or
            // another is of a better rank), not every worker waiting. (A
            // report with a spot-checked result, most reports of 64, woke
            // all 1,024 sessions, each of which then tried a lease under
            // the lock.) A stream looks again at its tick in any case.
            Coordinator::wake_waiting(s, std::iter::once(worker).chain(&woken));
            wake_in_turn(s, worker, (2 * queued_here + 1) as usize, seq);
        }
        Judged {
            verdicts,
            conflicts,
            to_check,
            finished_runs,
            accepted,
            buffered,
            moved,
            quarantined,
            marked,
            trusted,
            audited,
            seq,
        }
    }

    /// Waits until results up to sequence number `seq` are stored, seeing
    /// that a flush is due.
    pub(super) async fn stored_by(self: &Arc<Self>, seq: u64) -> Result<()> {
        let mut stored = self.stored.subscribe();
        if *stored.borrow() >= seq {
            return Ok(());
        }
        if !self.flush_due.swap(true, Ordering::SeqCst) {
            // A task of its own: a flush must not die with a cancelled call.
            let c = self.clone();
            let due = self.clock.sleep(RESULT_FLUSH);
            tokio::spawn(async move {
                due.await;
                c.flush_due.store(false, Ordering::SeqCst);
                if let Err(e) = c.flush().await
                    && !c.note_full(&e)
                {
                    tracing::error!(error = format!("{e:#}"), "cannot store results; will retry");
                }
            });
        }
        stored
            .wait_for(|s| *s >= seq)
            .await
            .map_err(|_| EngineError::Unavailable("the coordinator is shutting down".into()))?;
        Ok(())
    }

    /// Stores the close of generation `g` (and the next generation, if
    /// any) with every result accepted and not stored yet. Only under
    /// `writing`.
    pub(super) async fn store_close(
        &self,
        id: RunId,
        g: u32,
        close: &GenerationClose<'_>,
        next: Option<(&NewPopulation<'_>, &[GameRow])>,
    ) -> Result<()> {
        let (results, marks, seq) = self.unstored();
        let marks = KeptMarks::new(self, marks);
        // Under `writing`, no flush runs meanwhile: what the writer's
        // thread's CPU time grows by is this close's writes (and any
        // worker's row written at join meanwhile).
        let writer_before = crate::threads::named(crate::threads::WRITER);
        let stored = self
            .store
            .finish_generation(id, g, close, next, &results, marks.games())
            .await
            .doing(|| format!("storing the close of generation {g} of run {id}"))?;
        if let (Some(before), Some(after)) =
            (writer_before, crate::threads::named(crate::threads::WRITER))
        {
            self.counters.close_store_cpu_ns.fetch_add(
                after.saturating_sub(before).as_nanos() as u64,
                Ordering::Relaxed,
            );
        }
        marks.written();
        let verified = self.mark_stored(&results, seq);
        self.announce(&stored);
        self.mark_verified_late(&verified).await;
        Ok(())
    }

    /// Stores every accepted result not stored yet (also at shutdown).
    pub async fn flush(&self) -> Result<()> {
        let _writing = self.writing.lock().await;
        self.store_in_hand().await
    }

    /// Stores the results accepted and not stored yet, acknowledges the
    /// reports they came with and announces what they made ready. Only
    /// under `writing`.
    pub(super) async fn store_in_hand(&self) -> Result<()> {
        let (results, marks, seq) = self.unstored();
        let marks = KeptMarks::new(self, marks);
        let stored = self
            .store
            .store_results(&results, marks.games())
            .await
            .doing(|| format!("storing {} results", results.len()))?;
        marks.written();
        let verified = self.mark_stored(&results, seq);
        self.announce(&stored);
        self.mark_verified_late(&verified).await;
        Ok(())
    }

    /// The results accepted and not stored, the stored results to mark
    /// verified (taken: [`KeptMarks`] puts them back unless they were
    /// written), and the last sequence number among them. Only under
    /// `writing`.
    pub(super) fn unstored(&self) -> (Vec<AcceptedResult>, Vec<GameId>, u64) {
        let mut s = self.lock();
        let results = s.unstored.values().map(|(_, r)| r.clone()).collect();
        (results, std::mem::take(&mut s.marks), s.accepted_seq)
    }

    /// After `results` were committed: forgets them and acknowledges every
    /// report up to `seq`. Returns the games among them that a check
    /// verified while they were being written (the copy written was not
    /// marked yet; the one in memory was).
    pub(super) fn mark_stored(&self, results: &[AcceptedResult], seq: u64) -> Vec<GameId> {
        let mut s = self.lock();
        let mut verified = Vec::new();
        for r in results {
            if let Some((_, kept)) = s.unstored.remove(&r.game)
                && kept.verified
                && !r.verified
            {
                verified.push(r.game);
            }
        }
        drop(s);
        self.stored.send_if_modified(|stored| {
            let newer = seq > *stored;
            if newer {
                *stored = seq;
            }
            newer
        });
        verified
    }

    /// Marks verified in the store results a check verified while they were
    /// being written. Their results stand either way, so a failure is only
    /// logged: an unmarked result counts as unverified, which a quarantine
    /// of its worker would play again (more work, the same result).
    async fn mark_verified_late(&self, games: &[GameId]) {
        if games.is_empty() {
            return;
        }
        if let Err(e) = self.store.mark_verified(games).await {
            self.counters.store_errors.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(
                error = %e,
                games = games.len(),
                "cannot mark results verified that a check verified while they were stored"
            );
        }
    }

    /// Tells watchers what stored results made ready to see: a replay, an
    /// absolute-fitness measurement.
    pub(super) fn announce(&self, stored: &StoredResults) {
        for &(run, generation) in &stored.replays {
            let _ = self.events.send(Event::Replay { run, generation });
        }
        for &run in &stored.evaluated {
            tracing::info!(run = %run, "the run's champion is evaluated against the KB controller");
            let _ = self.events.send(Event::Evaluated { run });
        }
        for (run, a) in &stored.absolutes {
            tracing::info!(
                run = %run,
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
}

/// A result for a game not held any more that disagrees with the one
/// accepted: (index, game, reported, accepted, already recorded by the
/// store).
type Conflict = (usize, GameId, Outcome, Outcome, bool);

/// What judging a batch under the state decided, for the rest of
/// [`Coordinator::accept_results`] to carry out.
struct Judged {
    verdicts: Vec<Verdict>,
    conflicts: Vec<Conflict>,
    /// Results for games the scheduler no longer holds, to compare with
    /// the store's.
    to_check: Vec<(usize, GameId, Outcome)>,
    finished_runs: Vec<RunId>,
    accepted: u64,
    buffered: u64,
    /// A judgement other than a result that counts (held, duplicate,
    /// rejected) may have handed a game to any worker: every worker
    /// waiting looks again (games this batch queued wake only a few).
    moved: bool,
    quarantined: bool,
    /// Stored results this batch's checks verified, to be marked by the
    /// next flush.
    marked: bool,
    trusted: Vec<String>,
    audited: bool,
    seq: u64,
}

/// Verified marks taken for a write: put back for the next flush unless
/// the write committed them, whether it failed or was dropped half-way (a
/// request whose client went away drops its flush).
struct KeptMarks<'a> {
    coordinator: &'a Coordinator,
    marks: Vec<GameId>,
    written: bool,
}

impl<'a> KeptMarks<'a> {
    fn new(coordinator: &'a Coordinator, marks: Vec<GameId>) -> KeptMarks<'a> {
        KeptMarks {
            coordinator,
            marks,
            written: false,
        }
    }

    fn games(&self) -> &[GameId] {
        &self.marks
    }

    fn written(mut self) {
        self.written = true;
    }
}

impl Drop for KeptMarks<'_> {
    fn drop(&mut self) {
        if !self.written && !self.marks.is_empty() {
            let marks = std::mem::take(&mut self.marks);
            self.coordinator.lock().marks.extend(marks);
        }
    }
}

/// Carries out what the referee decided (under the state's lock): a
/// quarantine is queued for the driver, which discards what the worker
/// said; a check that agreed marks its result verified, in memory if it is
/// not stored yet. Returns the stored results to mark verified, and the
/// identities (of workers with a credential) that earned trust, to keep,
/// and whether a run's audit was decided.
fn apply_effects(s: &mut State) -> (Vec<GameId>, Vec<String>, bool) {
    let mut verified_later = Vec::new();
    let mut trusted = Vec::new();
    let mut audited = false;
    for effect in s.referee.take_effects() {
        match effect {
            Effect::Verified { game } => match s.unstored.get_mut(&game) {
                Some((_, a)) => a.verified = true,
                None => verified_later.push(game),
            },
            Effect::Quarantined { worker, reason } => {
                tracing::error!(worker = %worker, reason = %reason, "worker quarantined");
                s.quarantine_due.push((worker, reason));
            }
            Effect::Trusted { worker, agreed } => {
                tracing::info!(worker = %worker, agreed, "worker trusted");
                trusted.extend(s.identities.get(&worker).map(|j| j.name.clone()));
            }
            Effect::Disagreement { game, votes } => tracing::warn!(
                game = game.get(),
                votes,
                "workers disagree on a result; another worker plays the game"
            ),
            Effect::CheckDisagrees { game } => tracing::warn!(
                game = game.get(),
                "a check disagrees with an accepted result; another worker plays the game"
            ),
            Effect::Audited { run } => {
                tracing::info!(run = %run, "run's audit decided: its last generation closes");
                if let Some(r) = s.runs.get_mut(&run)
                    && r.audit == AuditStage::Waiting
                {
                    r.audit = AuditStage::Done;
                    audited = true;
                }
            }
            Effect::Alone { game, worker } => tracing::warn!(
                game = game.get(),
                worker = %worker,
                "an untrusted worker's result waits for another worker to check it, and no other live worker has the game's engine: start one of this release (or a local worker), or trust workers at join with --trust-after 0"
            ),
        }
    }
    (verified_later, trusted, audited)
}

/// Wakes up to `n` workers waiting (long polls and streams) other than
/// `not`, taken in turn from a place that moves with `turn`, so that the
/// same few are not always the ones woken.
fn wake_in_turn(s: &State, not: &WorkerId, n: usize, turn: u64) {
    let len = s.waiting.len();
    if len == 0 || n == 0 {
        return;
    }
    let start = (turn % len as u64) as usize;
    s.waiting
        .iter()
        .chain(s.waiting.iter())
        .skip(start)
        .take(len)
        .filter(|(w, _)| *w != not)
        .take(n)
        .for_each(|(_, notify)| notify.notify_waiters());
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena::{TeamStats, Winner};

    /// An unverified tournament result of a 50-tick game won by `winner`.
    fn tournament_result(game: GameId, worker: &WorkerId, winner: Winner) -> AcceptedResult {
        let team = TeamStats {
            best_distance: 0.5,
            stuck: false,
            saturated: false,
        };
        AcceptedResult {
            game,
            worker: worker.clone(),
            outcome: Outcome {
                winner,
                ticks: 50,
                red: team,
                green: team,
            },
            verified: false,
            kind: GameKind::Tournament,
            replay: None,
        }
    }

    /// A check can agree with a result while that result is being written:
    /// the copy written is unmarked, the one in memory marked. The store
    /// ends with the mark all the same. (The interleaving is made here by
    /// hand: the snapshot the write takes, then the check, then the commit;
    /// the mark is read back as the store acts on it, through a quarantine.)
    #[tokio::test]
    async fn a_result_verified_while_it_is_written_is_stored_verified() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("v.db");
        let store = Store::open(&db).await.unwrap();
        let c = Coordinator::load(store.clone(), Duration::from_secs(30))
            .await
            .unwrap();
        let config: RunConfig = serde_json::from_str(
            r#"{"name": "v", "population": 4, "generations": 2, "game": {"max_ticks": 50}}"#,
        )
        .unwrap();
        c.create_run(config).await.unwrap();
        let worker = c
            .join("w", 1, Rank::Local, neural::EngineSet::ALL, false)
            .await
            .unwrap();
        let game = c.lease(&worker, 1).unwrap().games[0].id;
        let result = tournament_result(game, &worker, Winner::Red);
        {
            let mut s = c.lock();
            s.accepted_seq += 1;
            let seq = s.accepted_seq;
            s.unstored.insert(game, (seq, result));
        }
        let _writing = c.writing.lock().await;
        // The write takes its copy ...
        let (results, _, seq) = c.unstored();
        assert!(!results[0].verified);
        // ... a check agrees before it commits ...
        c.lock().unstored.get_mut(&game).unwrap().1.verified = true;
        c.store.store_results(&results, &[]).await.unwrap();
        // ... and the commit's bookkeeping finds the mark the copy lacked.
        let late = c.mark_stored(&results, seq);
        assert_eq!(late, vec![game]);
        c.mark_verified_late(&late).await;
        // Stored verified, it survives its worker's quarantine: nothing of
        // the worker's is discarded, and the game keeps its result.
        let discarded = store.discard_worker(&worker, "a test").await.unwrap();
        assert!(discarded.is_empty(), "{discarded:?}");
        let stored = store.game(game).await.unwrap().unwrap();
        assert!(stored.game.result.is_some(), "the check's mark is stored");
    }

    /// Verified marks taken for a write that did not commit them (it
    /// failed, or a request whose client went away dropped it) wait for
    /// the next flush; those written are gone.
    #[tokio::test]
    async fn verified_marks_a_write_did_not_commit_wait_for_the_next() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("m.db")).await.unwrap();
        let c = Coordinator::load(store, Duration::from_secs(30))
            .await
            .unwrap();
        c.lock().marks.push(GameId::new(7));
        let (_, marks, _) = c.unstored();
        assert!(c.lock().marks.is_empty(), "taken by the write");
        drop(KeptMarks::new(&c, marks));
        assert_eq!(c.lock().marks, [GameId::new(7)], "back for the next");
        let (_, marks, _) = c.unstored();
        KeptMarks::new(&c, marks).written();
        assert!(c.lock().marks.is_empty(), "written: gone");
    }

    /// A flush holds as many results as a quarter of a second brings:
    /// thousands at once, more than one statement may bind (a flush of
    /// 2,731 tournament results or more failed and was retried forever).
    /// Each is written once, and each worker is credited with exactly the
    /// results that were written.
    #[tokio::test]
    async fn thousands_of_results_are_stored_at_once_and_credited_once() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("many.db")).await.unwrap();
        let c = Coordinator::load(store.clone(), Duration::from_secs(30))
            .await
            .unwrap();
        let config: RunConfig = serde_json::from_str(
            r#"{"name": "many", "population": 1000, "generations": 2,
                "game": {"max_ticks": 50}, "training": {"opponents": 2}}"#,
        )
        .unwrap();
        c.create_run(config).await.unwrap();
        let a = c
            .join("a", 1, Rank::Local, neural::EngineSet::ALL, false)
            .await
            .unwrap();
        let mut games = Vec::new();
        while let Some(lease) = c.lease(&a, 10_000).filter(|l| !l.games.is_empty()) {
            games.extend(lease.games.iter().map(|g| g.id));
        }
        let b = c
            .join("b", 1, Rank::Local, neural::EngineSet::ALL, false)
            .await
            .unwrap();
        assert_eq!(games.len(), 4000, "P = 1000, four games each");
        // Three in four from a, the rest from b.
        let results: Vec<AcceptedResult> = games
            .iter()
            .enumerate()
            .map(|(i, &game)| {
                tournament_result(game, if i % 4 == 3 { &b } else { &a }, Winner::Green)
            })
            .collect();
        let stored = store.store_results(&results, &[]).await.unwrap();
        assert_eq!(stored.count, 4000);
        // Written again (a retry after a commit whose answer was lost):
        // nothing is written or credited twice.
        assert_eq!(store.store_results(&results, &[]).await.unwrap().count, 0);
        let credited: std::collections::HashMap<WorkerId, i64> = store
            .workers()
            .await
            .unwrap()
            .into_iter()
            .map(|w| (w.id, w.games))
            .collect();
        assert_eq!((credited[&a], credited[&b]), (3000, 1000));
    }

    /// A long poll that ends any way, also cut off mid-wait (a worker that
    /// hangs up), takes its place among the waiting with it: workers that
    /// come and go leave nothing behind.
    #[tokio::test]
    async fn a_long_poll_given_up_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("poll.db")).await.unwrap();
        let c = Arc::new(
            Coordinator::load(store, Duration::from_secs(30))
                .await
                .unwrap(),
        );
        let config: RunConfig = serde_json::from_str(
            r#"{"name": "poll", "population": 4, "generations": 2, "game": {"max_ticks": 50}}"#,
        )
        .unwrap();
        let run = c.create_run(config).await.unwrap();
        // Nothing to lease: the poll waits.
        c.set_paused(run, true).await.unwrap();
        let w = c
            .join("w", 1, Rank::Local, neural::EngineSet::ALL, false)
            .await
            .unwrap();
        let polls: Vec<_> = (0..3)
            .map(|_| {
                let (c, w) = (c.clone(), w.clone());
                tokio::spawn(async move { c.lease_or_wait(&w, 4, Duration::from_secs(600)).await })
            })
            .collect();
        // (The engine's code reads no timer but its clock's: a bound on
        // the yields instead of a timeout.)
        let mut yields = 0;
        while c.lock().waiting.get(&w).map_or(0, Arc::strong_count) < 4 {
            yields += 1;
            assert!(yields < 1_000_000, "the three polls wait");
            tokio::task::yield_now().await;
        }
        for poll in polls {
            poll.abort();
            assert!(poll.await.unwrap_err().is_cancelled());
        }
        assert!(c.lock().waiting.is_empty(), "{:?}", c.lock().waiting);
    }
}
