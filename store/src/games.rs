//! Games and their results: a generation's tournament, results stored in
//! batches, duplicates and determinism violations.

use super::*;

/// A result the coordinator accepted, to be stored.
#[derive(Debug, Clone)]
pub struct AcceptedResult {
    pub game: GameId,
    /// The worker whose word it is (with `verified`, the last of the
    /// workers that agreed).
    pub worker: WorkerId,
    pub outcome: Outcome,
    /// Two workers agreed on it.
    pub verified: bool,
    /// What its game is played for.
    pub kind: GameKind,
    /// An exhibition game's replay, as the worker sent it (JSON): stored
    /// compressed.
    pub replay: Option<std::sync::Arc<[u8]>>,
}

/// What storing accepted results stored.
#[derive(Debug, Clone, Default)]
pub struct StoredResults {
    /// Results written (a game that had one already keeps it).
    pub count: u64,
    /// (run, generation) of each replay stored: it can be watched.
    pub replays: Vec<(RunId, u32)>,
    /// Each absolute-fitness measurement whose last game came in, with its
    /// run: stored in the same transaction, so a kill never leaves every
    /// game in and the measurement missing.
    pub absolutes: Vec<(RunId, AbsoluteRow)>,
    /// The runs whose §V-C evaluation was completed (and stored with it).
    pub evaluated: Vec<RunId>,
}

#[derive(Debug, Clone)]
pub struct GameRow {
    pub id: GameId,
    pub slot: usize,
    pub leg: u32,
    /// Index into the run's training worlds.
    pub world: usize,
    pub red: GenomeId,
    pub green: GenomeId,
    pub seed: u64,
    pub result: Option<Outcome>,
}

/// A tournament result that counts on one worker's word alone
/// ([`Store::unverified_results`]).
#[derive(Debug, Clone)]
pub struct Unverified {
    pub generation: u32,
    /// Who gave it.
    pub worker: WorkerId,
    /// The game, with its result.
    pub game: GameRow,
}

/// A tournament game as `GET /api/games/{id}` shows it: the game, where it
/// belongs, and who played it when.
#[derive(Debug, Clone)]
pub struct GameDetail {
    pub run: RunId,
    pub generation: u32,
    pub game: GameRow,
    /// The worker whose result counts, once there is one.
    pub worker: Option<String>,
    /// When that result was stored (RFC 3339, UTC).
    pub finished_at: Option<String>,
}

/// What the store says of a result for a game the coordinator no longer
/// holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Recorded {
    /// The game already had this very result.
    Duplicate,
    /// The game already had a different result (kept); the new one is
    /// logged as a determinism violation.
    Conflict(Outcome),
    /// No such game, or it has no result yet.
    Unknown,
}

pub(crate) fn winner_to_db(w: Winner) -> i64 {
    match w {
        Winner::Red => 0,
        Winner::Green => 1,
        Winner::Draw => 2,
    }
}

pub(crate) fn push_outcome<Sep: std::fmt::Display>(
    b: &mut sqlx::query_builder::Separated<'_, sqlx::Sqlite, Sep>,
    o: &Outcome,
) {
    b.push_bind(winner_to_db(o.winner))
        .push_bind(o.ticks)
        .push_bind(f64::from(o.red.best_distance))
        .push_bind(o.red.stuck)
        .push_bind(o.red.saturated)
        .push_bind(f64::from(o.green.best_distance))
        .push_bind(o.green.stuck)
        .push_bind(o.green.saturated);
}

/// An outcome as its columns hold it.
#[derive(Debug, Default, sqlx::FromRow)]
pub(crate) struct OutcomeRecord {
    winner: Option<i64>,
    ticks: Option<i64>,
    red_distance: Option<f64>,
    red_stuck: Option<bool>,
    red_saturated: Option<bool>,
    green_distance: Option<f64>,
    green_stuck: Option<bool>,
    green_saturated: Option<bool>,
}

impl OutcomeRecord {
    /// The outcome (`None`: no result yet); `what` names the row.
    pub(crate) fn outcome(self, what: &str) -> Result<Option<Outcome>> {
        let Some(winner) = self.winner else {
            return Ok(None);
        };
        let winner = match winner {
            0 => Winner::Red,
            1 => Winner::Green,
            2 => Winner::Draw,
            w => return Err(StoreError::corrupt(what, format!("winner {w} is not one"))),
        };
        let team = |distance: Option<f64>, stuck: Option<bool>, saturated: Option<bool>| match (
            distance, stuck, saturated,
        ) {
            (Some(d), Some(stuck), Some(saturated)) => Ok(TeamStats {
                best_distance: d as f32,
                stuck,
                saturated,
            }),
            _ => Err(StoreError::corrupt(
                what,
                "a result column is NULL beside a winner",
            )),
        };
        Ok(Some(Outcome {
            winner,
            ticks: int(what, self.ticks.unwrap_or(-1))?,
            red: team(self.red_distance, self.red_stuck, self.red_saturated)?,
            green: team(self.green_distance, self.green_stuck, self.green_saturated)?,
        }))
    }
}

/// A second result for a game that already has one (`existing`: the
/// stored result column, `None` if no such game): the same is a harmless
/// duplicate, a different one a conflict.
pub(crate) fn compare(existing: Option<OutcomeRecord>, outcome: &Outcome) -> Result<Recorded> {
    let stored = match existing {
        Some(record) => record.outcome("result")?,
        None => None,
    };
    Ok(match stored {
        None => Recorded::Unknown,
        Some(stored) => {
            if stored == *outcome {
                Recorded::Duplicate
            } else {
                Recorded::Conflict(stored)
            }
        }
    })
}

/// A row of `games` as SQLite holds it.
#[derive(sqlx::FromRow)]
pub(crate) struct GameRecord {
    id: i64,
    slot: i64,
    leg: i64,
    world: i64,
    red: GenomeId,
    green: GenomeId,
    seed: i64,
    #[sqlx(flatten)]
    result: OutcomeRecord,
}

impl TryFrom<GameRecord> for GameRow {
    type Error = StoreError;

    fn try_from(r: GameRecord) -> Result<GameRow> {
        Ok(GameRow {
            id: GameId::new(r.id),
            slot: int("games.slot", r.slot)?,
            leg: int("games.leg", r.leg)?,
            world: int("games.world", r.world)?,
            red: r.red,
            green: r.green,
            seed: seed_from_db(r.seed),
            result: r.result.outcome(&format!("result of game {}", r.id))?,
        })
    }
}

/// Each result's replay compressed with zstd's strongest level (a tenth
/// of a second for the longest replays, off the async threads; a quarter
/// smaller than deflate), in the order of `results`.
pub(crate) async fn compress_replays(results: &[AcceptedResult]) -> Result<Vec<Option<Vec<u8>>>> {
    let mut out = Vec::with_capacity(results.len());
    for r in results {
        out.push(match &r.replay {
            Some(json) => {
                let json = json.clone();
                Some(
                    tokio::task::spawn_blocking(move || zstd::bulk::compress(&json, 19))
                        .await
                        .map_err(|e| StoreError::Compress(std::io::Error::other(e)))?
                        .map_err(StoreError::Compress)?,
                )
            }
            None => None,
        });
    }
    Ok(out)
}

/// The statement that writes results into the games that have none yet:
/// with `returning`, it names each game written (run, generation, purpose).
pub(crate) fn update_results<'a>(
    rows: impl Iterator<Item = (&'a AcceptedResult, Option<&'a [u8]>)>,
    returning: bool,
    now: i64,
) -> sqlx::QueryBuilder<sqlx::Sqlite> {
    let mut q = sqlx::QueryBuilder::new(concat!(
        "WITH r (id, ",
        outcome_columns!(),
        ", worker, verified, replay) AS ("
    ));
    q.push_values(rows, |mut b, (r, replay)| {
        b.push_bind(r.game);
        push_outcome(&mut b, &r.outcome);
        b.push_bind(&r.worker)
            .push_bind(i64::from(r.verified))
            .push_bind(replay);
    });
    q.push(concat!(
        ") UPDATE games SET ",
        outcome_columns!(from "r"),
        ", worker = r.worker, verified = r.verified, replay = r.replay,
         finished_ms = "
    ));
    q.push_bind(now)
        .push(" FROM r WHERE games.id = r.id AND games.winner IS NULL");
    if returning {
        q.push(" RETURNING games.run_id, games.generation, games.purpose");
    }
    q
}

/// Marks `games`' results as agreed on by two workers.
async fn mark_verified_in(tx: &mut sqlx::SqliteConnection, games: &[GameId]) -> Result<()> {
    for chunk in crate::batches(games, 4096) {
        let mut q = sqlx::QueryBuilder::new("UPDATE games SET verified = 1 WHERE id IN (");
        let mut list = q.separated(", ");
        for g in chunk {
            list.push_bind(*g);
        }
        q.push(")");
        q.build().execute(&mut *tx).await?;
    }
    Ok(())
}

/// Writes results (with `replays`, compressed, in the same order) into
/// the games that have none yet: the tournament games' in one statement
/// (the bulk: nothing is read back), the exhibition games' in another,
/// which names the games written; then, for each absolute-fitness
/// measurement whose last game this was, the measurement. `verified`:
/// games stored before whose results a check has since agreed with, marked
/// in the same transaction.
pub(crate) async fn store_results(
    tx: &mut sqlx::SqliteConnection,
    results: &[AcceptedResult],
    verified: &[GameId],
    replays: &[Option<Vec<u8>>],
    now: i64,
) -> Result<StoredResults> {
    let mut stored = StoredResults::default();
    // The latest time written, for the next start (`wall.rs`).
    sqlx::query(crate::wall::RECORD_SQL)
        .bind(now)
        .execute(&mut *tx)
        .await?;
    let (tournament, exhibition): (Vec<_>, Vec<_>) = results
        .iter()
        .zip(replays.iter().map(Option::as_deref))
        .partition(|(r, _)| r.kind.is_tournament());
    // In statements within SQLite's limit of bound parameters (12 a row),
    // of lengths that are prepared once.
    for chunk in crate::batches(&tournament, RESULTS_PER_STATEMENT) {
        credit_workers(tx, chunk, now).await?;
        stored.count += update_results(chunk.iter().copied(), false, now)
            .build()
            .execute(&mut *tx)
            .await?
            .rows_affected();
    }
    mark_verified_in(tx, verified).await?;
    if exhibition.is_empty() {
        return Ok(stored);
    }
    #[derive(sqlx::FromRow)]
    struct Written {
        run_id: RunId,
        generation: i64,
        purpose: i64,
    }
    let mut written: Vec<Written> = Vec::with_capacity(exhibition.len());
    for chunk in crate::batches(&exhibition, RESULTS_PER_STATEMENT) {
        written.extend(
            update_results(chunk.iter().copied(), true, now)
                .build_query_as::<Written>()
                .fetch_all(&mut *tx)
                .await?,
        );
    }
    stored.count += written.len() as u64;
    let mut measured = std::collections::BTreeSet::new();
    let mut evaluated = std::collections::BTreeSet::new();
    for Written {
        run_id: run,
        generation,
        purpose,
    } in written
    {
        let generation: u32 = int("games.generation", generation)?;
        match crate::purpose::kind(purpose) {
            Some(GameKind::Replay) => stored.replays.push((run, generation)),
            Some(GameKind::Absolute) => {
                measured.insert((run, generation));
            }
            Some(GameKind::Evaluation) => {
                evaluated.insert(run);
            }
            _ => {}
        }
    }
    for run in evaluated {
        if close_evaluation(tx, run).await? {
            stored.evaluated.push(run);
        }
    }
    for (run, generation) in measured {
        if let Some(a) = close_absolute(tx, run, generation).await? {
            stored.absolutes.push((run, a));
        }
    }
    Ok(stored)
}

/// Results written by one statement: 12 bound parameters a row, within
/// SQLite's limit of 32,766 a statement (its default, which the bundled
/// build keeps). A flush of more than 2,730 results in one statement failed.
const RESULTS_PER_STATEMENT: usize = 2048;

/// Credits each worker with the tournament results of `results` that are
/// about to be written (their games have none yet), and marks it seen:
/// one statement for the batch, before the results are written and in the
/// same transaction (a trigger did this a row at a time, at about three
/// times the cost of the row's own update).
async fn credit_workers(
    tx: &mut sqlx::SqliteConnection,
    results: &[(&AcceptedResult, Option<&[u8]>)],
    now: i64,
) -> Result<()> {
    let mut q = sqlx::QueryBuilder::new("WITH r (id, worker) AS (");
    q.push_values(results, |mut b, (r, _)| {
        b.push_bind(r.game).push_bind(&r.worker);
    });
    q.push(
        ") UPDATE workers SET games = games + c.n,
             last_seen = strftime('%Y-%m-%dT%H:%M:%fZ', ",
    );
    q.push_bind(now).push(
        " / 1000.0, 'unixepoch')
         FROM (SELECT r.worker, count(*) AS n FROM r JOIN games g ON g.id = r.id
               WHERE g.winner IS NULL AND g.purpose = ",
    );
    q.push(purpose!(tournament))
        .push(" GROUP BY r.worker) AS c WHERE workers.id = c.worker");
    q.build().execute(&mut *tx).await?;
    Ok(())
}

pub(crate) async fn insert_games(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    run: RunId,
    generation: u32,
    games: &[GameRow],
) -> Result<()> {
    let players: Vec<GenomeId> = games.iter().flat_map(|g| [g.red, g.green]).collect();
    let ids = genome_ids(tx, players).await?;
    let mut rows = Vec::with_capacity(games.len());
    for g in games {
        rows.push((g, genome_id(&ids, &g.red)?, genome_id(&ids, &g.green)?));
    }
    // In statements within SQLite's limit of bound parameters.
    for chunk in rows.chunks(3000) {
        let mut q = sqlx::QueryBuilder::new(
            "INSERT INTO games (id, run_id, generation, purpose, slot, leg, world, red, green, seed) ",
        );
        q.push_values(chunk, |mut b, (g, red, green)| {
            b.push_bind(g.id)
                .push_bind(run)
                .push_bind(generation)
                .push_bind(crate::purpose::code(GameKind::Tournament))
                .push_bind(g.slot as i64)
                .push_bind(i64::from(g.leg))
                .push_bind(g.world as i64)
                .push_bind(*red)
                .push_bind(*green)
                .push_bind(seed_to_db(g.seed));
        });
        q.build().execute(&mut **tx).await?;
    }
    Ok(())
}

impl Store {
    /// The games of one generation, in (slot, leg) order.
    pub async fn games(&self, run: RunId, generation: u32) -> Result<Vec<GameRow>> {
        self.select_games(run, generation, Window::ALL).await
    }

    /// A page of the games of one generation, in (slot, leg) order.
    pub async fn games_page(
        &self,
        run: RunId,
        generation: u32,
        window: Window,
    ) -> Result<Paged<GameRow>> {
        let total: i64 = sqlx::query_scalar(concat!(
            "SELECT COUNT(*) FROM games WHERE run_id = ? AND generation = ? AND purpose = ",
            purpose!(tournament)
        ))
        .bind(run)
        .bind(generation)
        .fetch_one(&self.pool)
        .await?;
        let items = self.select_games(run, generation, window).await?;
        Ok(Paged::new(items, total))
    }

    /// The games of one generation in `window`, one statement (the driver
    /// reads a generation's games while a close may hold the write lock).
    async fn select_games(
        &self,
        run: RunId,
        generation: u32,
        window: Window,
    ) -> Result<Vec<GameRow>> {
        let (limit, offset) = window.sql();
        let rows: Vec<GameRecord> = sqlx::query_as(concat!(
            "SELECT g.id, g.slot, g.leg, g.world, r.hash AS red, n.hash AS green, g.seed, ",
            outcome_columns!(),
            " FROM games g JOIN genomes r ON r.id = g.red JOIN genomes n ON n.id = g.green
             WHERE g.run_id = ? AND g.generation = ? AND g.purpose = ",
            purpose!(tournament),
            " ORDER BY g.slot, g.leg LIMIT ? OFFSET ?"
        ))
        .bind(run)
        .bind(generation)
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(GameRow::try_from).collect()
    }

    /// Stores accepted results, of any kind of game, in one transaction
    /// (each worker credited with its tournament results): only games
    /// without a result are written. A replay is compressed first, off the
    /// async threads.
    /// Stores accepted results, and marks `verified` the stored results a
    /// check has agreed with since they were written, in one transaction.
    pub async fn store_results(
        &self,
        results: &[AcceptedResult],
        verified: &[GameId],
    ) -> Result<StoredResults> {
        if results.is_empty() && verified.is_empty() {
            return Ok(StoredResults::default());
        }
        let replays = compress_replays(results).await?;
        let (mut tx, _span) = self.write("store results").await?;
        let stored = store_results(&mut tx, results, verified, &replays, self.now_ms()).await?;
        tx.commit().await?;
        Ok(stored)
    }

    /// What the store says of a result for a game the coordinator no longer
    /// holds (a late duplicate, or no game at all). A disagreeing duplicate
    /// is recorded as a determinism violation.
    pub async fn check_result(
        &self,
        game: GameId,
        worker: &WorkerId,
        outcome: &Outcome,
    ) -> Result<Recorded> {
        let existing: Option<OutcomeRecord> = sqlx::query_as(concat!(
            "SELECT ",
            outcome_columns!(),
            " FROM games WHERE id = ?"
        ))
        .bind(game)
        .fetch_optional(&self.pool)
        .await?;
        let verdict = compare(existing, outcome)?;
        if let Recorded::Conflict(accepted) = &verdict {
            self.record_violation(game, worker, outcome, accepted)
                .await?;
        }
        Ok(verdict)
    }

    /// Records a result that disagreed with the one accepted for its game.
    /// A game that is gone meanwhile (its generation rolled back, its run
    /// deleted) records nothing: `false`.
    pub async fn record_violation(
        &self,
        game: GameId,
        worker: &WorkerId,
        reported: &Outcome,
        accepted: &Outcome,
    ) -> Result<bool> {
        let done = sqlx::query(concat!(
            "INSERT INTO violations (game_id, worker, detail, at) SELECT ?1, ?2, ?3, ",
            crate::wall::stamp!(4),
            " WHERE EXISTS (SELECT 1 FROM games WHERE id = ?1)"
        ))
        .bind(game)
        .bind(worker)
        .bind(format!(
            "reported {}, accepted {}",
            encode("result", reported)?,
            encode("result", accepted)?
        ))
        .bind(self.now_ms())
        .execute(&self.writer)
        .instrument(crate::transaction_span("store record_violation"))
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// The id the next game stored gets (the coordinator, the only writer,
    /// numbers games itself, so that it can hand them out before they are
    /// committed).
    pub async fn next_game_id(&self) -> Result<i64> {
        Ok(
            // Never an id handed out before, even of a deleted run's game.
            sqlx::query_scalar(
                "SELECT max(COALESCE((SELECT MAX(id) FROM games), 0),
                            COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'games'), 0)) + 1",
            )
                .fetch_one(&self.pool)
                .await?,
        )
    }

    /// One tournament game, with its result if it has one.
    pub async fn game(&self, id: GameId) -> Result<Option<GameDetail>> {
        #[derive(sqlx::FromRow)]
        struct Record {
            run: RunId,
            generation: i64,
            #[sqlx(flatten)]
            game: GameRecord,
            worker: Option<String>,
            finished_at: Option<String>,
        }
        let row: Option<Record> = sqlx::query_as(concat!(
            "SELECT g.id, g.run_id AS run, g.generation, g.slot, g.leg, g.world,
                    r.hash AS red, n.hash AS green, g.seed, ",
            outcome_columns!(),
            ", g.worker,
                    strftime('%Y-%m-%dT%H:%M:%fZ', g.finished_ms / 1000.0, 'unixepoch') AS finished_at
             FROM games g JOIN genomes r ON r.id = g.red JOIN genomes n ON n.id = g.green
             WHERE g.id = ? AND g.purpose = ",
            purpose!(tournament)
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
        let Some(r) = row else { return Ok(None) };
        Ok(Some(GameDetail {
            run: r.run,
            generation: int("games.generation", r.generation)?,
            game: GameRow::try_from(r.game)?,
            worker: r.worker,
            finished_at: r.finished_at,
        }))
    }

    /// The results of run `run`'s tournament games that count on one
    /// worker's word alone (`verified = 0`), of the workers a run's audit
    /// checks (all but the local workers and the operator's own, as they
    /// joined; a worker of an earlier release counts as audited), in the
    /// order of their ids.
    pub async fn unverified_results(&self, run: RunId) -> Result<Vec<Unverified>> {
        #[derive(sqlx::FromRow)]
        struct Record {
            generation: i64,
            worker: WorkerId,
            #[sqlx(flatten)]
            game: GameRecord,
        }
        let rows: Vec<Record> = sqlx::query_as(concat!(
            "SELECT g.generation, g.worker, g.id, g.slot, g.leg, g.world,
                    r.hash AS red, n.hash AS green, g.seed, ",
            outcome_columns!(),
            " FROM games g JOIN genomes r ON r.id = g.red JOIN genomes n ON n.id = g.green
             LEFT JOIN workers w ON w.id = g.worker
             WHERE g.run_id = ? AND g.purpose = ",
            purpose!(tournament),
            " AND g.verified = 0 AND g.winner IS NOT NULL AND g.worker IS NOT NULL
               AND (w.audited IS NULL OR w.audited = 1)
             ORDER BY g.id"
        ))
        .bind(run)
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(Unverified {
                    generation: int("games.generation", r.generation)?,
                    worker: r.worker,
                    game: GameRow::try_from(r.game)?,
                })
            })
            .collect()
    }

    /// Marks results as agreed on by two workers.
    pub async fn mark_verified(&self, games: &[GameId]) -> Result<()> {
        let (mut tx, _span) = self.write("store mark_verified").await?;
        mark_verified_in(&mut tx, games).await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn violations(&self) -> Result<i64> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM violations")
            .fetch_one(&self.pool)
            .await?)
    }
}
