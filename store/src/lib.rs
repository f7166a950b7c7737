//! The SQLite store: the only crate that speaks SQL.
//!
//! WAL mode, foreign keys on, the coordinator the only writer. Every change
//! that must happen together (a run and its first generation; a generation's
//! fitness, statistics and the next generation with its games) is one
//! transaction, so a crash at any moment leaves either the state before or
//! the state after it. Queries are checked at run time (no database is needed
//! to build).

mod codec;

type Result<T, E = StoreError> = std::result::Result<T, E>;

/// The columns that hold an outcome, in the order [`push_outcome`] binds
/// them (all NULL: no result yet). Their names are
/// unique among the tables, so they need no table prefix in a join.
macro_rules! outcome_columns {
    () => {
        "winner, ticks, red_distance, red_stuck, red_saturated, green_distance, green_stuck, green_saturated"
    };
    (cleared) => {
        "winner = NULL, ticks = NULL, red_distance = NULL, red_stuck = NULL, red_saturated = NULL,
         green_distance = NULL, green_stuck = NULL, green_saturated = NULL"
    };
    (from $r:literal) => {
        concat!(
            "winner = ", $r, ".winner, ticks = ", $r, ".ticks, red_distance = ", $r, ".red_distance, ",
            "red_stuck = ", $r, ".red_stuck, red_saturated = ", $r, ".red_saturated, ",
            "green_distance = ", $r, ".green_distance, green_stuck = ", $r, ".green_stuck, ",
            "green_saturated = ", $r, ".green_saturated"
        )
    };
}

use arena::{Outcome, TeamStats, Winner};
use dispatch::GameKind;
use evolution::{GenerationStats, RunConfig, genome_hash};
use ids::{GameId, GenomeId, Player, RunId, WorkerId};
use neural::Genome;
use sqlx::SqlitePool;
use sqlx::sqlite::{
    SqliteAutoVacuum, SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous,
};
use std::path::Path;
use std::time::Duration;

/// What the store reports: the database failed, or what it holds does not
/// read back (a row a release of evoctf could not have written).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error(transparent)]
    Database(#[from] sqlx::Error),
    #[error("cannot migrate the database {path}: {source}")]
    Migrate {
        path: String,
        source: sqlx::migrate::MigrateError,
    },
    /// The database file cannot be used as it is (see `Store::open`).
    #[error("{0}")]
    Damaged(String),
    /// A stored value does not read back; names what and why.
    #[error("stored {what} does not read back: {why}")]
    Corrupt { what: String, why: String },
    #[error("cannot compress a replay: {0}")]
    Compress(std::io::Error),
    #[error("cannot encode {what}: {source}")]
    Encode {
        what: &'static str,
        source: serde_json::Error,
    },
}

impl StoreError {
    /// Whether the database's filesystem is full (SQLite's `SQLITE_FULL`,
    /// or `ENOSPC`): the same write succeeds once there is space again.
    pub fn is_full(&self) -> bool {
        match self {
            StoreError::Database(sqlx::Error::Database(db)) => db
                .code()
                .and_then(|c| c.parse::<i32>().ok())
                .is_some_and(|code| code & 0xff == 13),
            StoreError::Database(sqlx::Error::Io(io)) => io.raw_os_error() == Some(28),
            _ => false,
        }
    }

    pub(crate) fn corrupt(what: impl Into<String>, why: impl std::fmt::Display) -> StoreError {
        StoreError::Corrupt {
            what: what.into(),
            why: why.to_string(),
        }
    }
}

#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    Running,
    Paused,
    Finished,
    Failed,
}

impl RunStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Running => "running",
            RunStatus::Paused => "paused",
            RunStatus::Finished => "finished",
            RunStatus::Failed => "failed",
        }
    }

    fn parse(s: &str) -> Result<RunStatus> {
        Ok(match s {
            "running" => RunStatus::Running,
            "paused" => RunStatus::Paused,
            "finished" => RunStatus::Finished,
            "failed" => RunStatus::Failed,
            other => {
                return Err(StoreError::corrupt(
                    "run status",
                    format!("{other:?} is not one"),
                ));
            }
        })
    }
}

#[derive(Debug, Clone)]
pub struct RunRow {
    pub id: RunId,
    pub name: String,
    pub config: RunConfig,
    pub status: RunStatus,
    pub generations_done: u32,
    pub error: Option<String>,
    pub created_at: String,
    pub updated_at: String,
}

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
}

/// A generation's population as stored: the genome id of each slot, and
/// the genomes that may be new to the store (stored once; a genome already
/// there is left as it is).
#[derive(Debug, Clone, Copy)]
pub struct NewPopulation<'a> {
    pub hashes: &'a [GenomeId],
    pub genomes: &'a [NewGenome],
}

/// A genome that may be new to the store, in its compact form, with the
/// parent it was bred from (its body is then compressed against the
/// parent's).
#[derive(Debug, Clone)]
pub struct NewGenome {
    hash: GenomeId,
    compact: Vec<u8>,
    parent: Option<(GenomeId, Vec<u8>)>,
}

impl NewGenome {
    pub fn new(
        hash: &GenomeId,
        genome: &Genome,
        parent: Option<(&GenomeId, &Genome)>,
    ) -> NewGenome {
        NewGenome {
            hash: hash.clone(),
            compact: proto::genome_to_compact(genome),
            parent: parent.map(|(h, g)| (h.clone(), proto::genome_to_compact(g))),
        }
    }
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

#[derive(Debug, Clone, serde::Serialize, sqlx::FromRow)]
pub struct GenerationRow {
    #[sqlx(try_from = "i64")]
    pub generation: u32,
    pub best: f64,
    pub mean: f64,
    pub poorest: f64,
    #[sqlx(try_from = "i64")]
    pub wins: u32,
    #[sqlx(try_from = "i64")]
    pub positive: u32,
    #[sqlx(try_from = "String")]
    pub champion: GenomeId,
    pub duration_ms: i64,
    pub finished_at: String,
}

#[derive(Debug, Clone, serde::Serialize, sqlx::FromRow)]
pub struct WorkerRow {
    pub id: WorkerId,
    pub name: String,
    #[sqlx(try_from = "i64")]
    pub threads: u32,
    pub joined_at: String,
    pub last_seen: String,
    /// Results accepted from this worker.
    pub games: i64,
    /// When it was quarantined, and why (`None`: it is not).
    pub quarantined_at: Option<String>,
    pub quarantine_reason: Option<String>,
}

/// A run sent back to an earlier generation because a quarantined worker's
/// results had fed it.
#[derive(Debug, Clone, serde::Serialize, sqlx::FromRow)]
pub struct RollbackRow {
    pub run: RunId,
    /// Generations done before the rollback.
    #[sqlx(try_from = "i64")]
    pub from_generation: u32,
    /// The generation the run went back to (it plays it again).
    #[sqlx(try_from = "i64")]
    pub to_generation: u32,
    pub worker: WorkerId,
    pub reason: String,
    pub at: String,
}

/// What discarding a quarantined worker's results changed in one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Discarded {
    pub run: RunId,
    /// Tournament results discarded (to be played again).
    pub results: u64,
    /// `Some((from, to))` when closed generations held some of them: the
    /// run went back from `from` generations done to generation `to`.
    pub rollback: Option<(u32, u32)>,
}

/// What deleting a run gave back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct DeletedRun {
    /// Its tournament games.
    pub games: u64,
    /// Genomes no other run (nor a user's import) needed.
    pub genomes: u64,
    /// Bytes the database file shrank by.
    pub bytes_freed: u64,
}

/// What closing a generation stores about it (beside the next generation
/// and the results not stored yet).
#[derive(Debug, Clone, Copy)]
pub struct GenerationClose<'a> {
    pub fitness: &'a [f64],
    pub stats: &'a GenerationStats,
    pub champion: &'a GenomeId,
    pub duration_ms: i64,
    pub exhibitions: &'a [PlannedExhibition],
}

/// A game beside the tournament, inserted when a generation closes.
#[derive(Debug, Clone)]
pub struct PlannedExhibition {
    /// Numbered by the coordinator, like a tournament game.
    pub id: GameId,
    /// [`GameKind::Replay`] or [`GameKind::Absolute`].
    pub kind: GameKind,
    /// Its number among its generation's games of its kind.
    pub idx: u32,
    pub red: Player,
    pub green: Player,
    pub seed: u64,
    /// Index into the run's training worlds.
    pub world: usize,
    /// The champion's side.
    pub side: arena::Team,
    pub sensor_robot: u32,
}

/// An exhibition game waiting for its result, with its run's configuration.
#[derive(Debug, Clone)]
pub struct ExhibitionRow {
    pub run: RunId,
    pub generation: u32,
    pub config: RunConfig,
    pub game: PlannedExhibition,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct AbsoluteRow {
    pub generation: u32,
    pub games: u32,
    pub wins: u32,
    pub losses: u32,
    pub draws: u32,
    pub win_rate: f64,
    pub ci95: [f64; 2],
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

/// If every absolute-fitness game of (run, generation) is in, stores the
/// measurement (once) and returns it.
async fn close_absolute(
    tx: &mut sqlx::SqliteConnection,
    run: RunId,
    generation: u32,
) -> Result<Option<AbsoluteRow>> {
    #[derive(sqlx::FromRow)]
    struct Game {
        side: String,
        #[sqlx(flatten)]
        result: OutcomeRecord,
    }
    let rows: Vec<Game> = sqlx::query_as(concat!(
        "SELECT side, ",
        outcome_columns!(),
        " FROM games WHERE run_id = ? AND generation = ? AND purpose = 2"
    ))
    .bind(run)
    .bind(generation)
    .fetch_all(&mut *tx)
    .await?;
    let empty = rows.is_empty();
    let mut tally = arena::evaluation::Tally::default();
    for Game { side, result } in rows {
        let Some(outcome) = result.outcome("absolute-fitness result")? else {
            return Ok(None);
        };
        tally.add(
            &outcome,
            if side == "red" {
                arena::Team::Red
            } else {
                arena::Team::Green
            },
        );
    }
    if empty {
        return Ok(None);
    }
    let (lo, hi) = tally.ci95();
    sqlx::query(
        "INSERT OR IGNORE INTO absolute_fitness (run_id, generation, games, wins, losses, draws, win_rate, ci_low, ci_high)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(run)
    .bind(generation)
    .bind(tally.games())
    .bind(tally.wins)
    .bind(tally.losses)
    .bind(tally.draws)
    .bind(tally.win_rate())
    .bind(lo)
    .bind(hi)
    .execute(&mut *tx)
    .await?;
    Ok(Some(AbsoluteRow {
        generation,
        games: tally.games(),
        wins: tally.wins,
        losses: tally.losses,
        draws: tally.draws,
        win_rate: tally.win_rate(),
        ci95: [lo, hi],
    }))
}

fn winner_to_db(w: Winner) -> i64 {
    match w {
        Winner::Red => 0,
        Winner::Green => 1,
        Winner::Draw => 2,
    }
}

fn push_outcome<Sep: std::fmt::Display>(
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
struct OutcomeRecord {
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
    fn outcome(self, what: &str) -> Result<Option<Outcome>> {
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

fn seed_to_db(seed: u64) -> i64 {
    i64::from_ne_bytes(seed.to_ne_bytes())
}

fn seed_from_db(seed: i64) -> u64 {
    u64::from_ne_bytes(seed.to_ne_bytes())
}

/// A value of ours as the JSON the store keeps.
fn encode<T: serde::Serialize + ?Sized>(what: &'static str, value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|source| StoreError::Encode { what, source })
}

/// JSON the store keeps, read back as `T`.
fn decode<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> Result<T> {
    serde_json::from_str(text).map_err(|e| StoreError::corrupt(what, e))
}

/// The error for a database file that cannot be used as it is.
fn damaged(path: &Path, what: &str) -> StoreError {
    StoreError::Damaged(format!(
        "the database {} is damaged or is not an evoctf database ({what}). \
         The coordinator has not changed it and will not start on it. \
         Restore it from a backup; or try `sqlite3 {} .recover > recovered.sql` \
         and load that into a new file; or start with a new file (--db NEW.db). \
         Do not delete it before you have what you need from it.",
        path.display(),
        path.display()
    ))
}

/// An existing database must start with SQLite's header.
fn check_header(path: &Path) -> Result<()> {
    use std::io::Read;
    let mut head = [0u8; 16];
    let read = std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .map_err(|e| format!("cannot read it: {e}"));
    match read {
        Ok(()) if &head == b"SQLite format 3\0" => Ok(()),
        Ok(()) => Err(damaged(path, "its first bytes are not an SQLite header")),
        Err(e) => Err(damaged(path, &e)),
    }
}

impl Store {
    /// Opens (or creates) the database at `path` and brings it to this
    /// release's schema.
    ///
    /// An existing file is checked before anything is written to it: it
    /// must be an SQLite database, and `PRAGMA quick_check` (every page
    /// read: 0.06 s for an 81 MB database in the page cache, 0.44 s from
    /// disk; docs/RELIABILITY.md §4) must find it whole. A damaged file is reported with its name and what to do,
    /// and left exactly as it was: never repaired, replaced or reset.
    pub async fn open(path: &Path) -> Result<Store> {
        let existing = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) > 0;
        if existing {
            check_header(path)?;
        }
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            // NORMAL in WAL mode: a committed transaction survives the
            // process being killed (not a power cut), at far fewer fsyncs.
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            // Space freed by deleting a run goes back to the filesystem
            // (`PRAGMA incremental_vacuum`); takes effect on a new file,
            // and on an earlier release's file at its one VACUUM below.
            .auto_vacuum(SqliteAutoVacuum::Incremental)
            .busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(options)
            .await
            .map_err(|e| damaged(path, &e.to_string()))?;
        if existing {
            let started = std::time::Instant::now();
            let problems: Vec<String> = sqlx::query_scalar("PRAGMA quick_check")
                .fetch_all(&pool)
                .await
                .map_err(|e| damaged(path, &e.to_string()))?;
            if problems != ["ok"] {
                pool.close().await;
                let shown: Vec<&str> = problems.iter().take(5).map(String::as_str).collect();
                return Err(damaged(
                    path,
                    &format!(
                        "the integrity check found {} problem(s): {}",
                        problems.len(),
                        shown.join("; ")
                    ),
                ));
            }
            tracing::info!(
                db = %path.display(),
                seconds = started.elapsed().as_secs_f64(),
                "database integrity check passed"
            );
        }
        sqlx::migrate!("../migrations")
            .run(&pool)
            .await
            .map_err(|source| StoreError::Migrate {
                path: path.display().to_string(),
                source,
            })?;
        let store = Store { pool };
        let compacted = store.compact_genomes().await?;
        let vacuum: i64 = sqlx::query_scalar("PRAGMA auto_vacuum")
            .fetch_one(&store.pool)
            .await?;
        if compacted > 0 || vacuum != 2 {
            // Once: gives back the space the compaction freed, and turns
            // on incremental vacuum in a file of an earlier release.
            let started = std::time::Instant::now();
            sqlx::query("PRAGMA auto_vacuum = INCREMENTAL")
                .execute(&store.pool)
                .await?;
            sqlx::query("VACUUM").execute(&store.pool).await?;
            tracing::info!(
                db = %path.display(),
                genomes = compacted,
                seconds = started.elapsed().as_secs_f64(),
                "database compacted (genomes in the compact form, incremental vacuum on)"
            );
        }
        Ok(store)
    }

    /// A transaction that writes. `BEGIN IMMEDIATE` takes the write lock at
    /// once (waiting up to the busy timeout for another writer): a deferred
    /// transaction that reads first fails outright, `database is locked`,
    /// when another connection commits before its first write (WAL's
    /// `SQLITE_BUSY_SNAPSHOT`, which no busy timeout waits out). A generation
    /// close that began by reading genome ids met that against the result
    /// flusher, and its run failed.
    async fn write(&self) -> Result<sqlx::Transaction<'static, sqlx::Sqlite>> {
        Ok(self.pool.begin_with("BEGIN IMMEDIATE").await?)
    }

    /// Creates a run with its generation 0 and that generation's games.
    pub async fn create_run(
        &self,
        config: &RunConfig,
        population: &NewPopulation<'_>,
        games: &[GameRow],
    ) -> Result<RunId> {
        let mut tx = self.write().await?;
        let id: RunId = sqlx::query_scalar(
            "INSERT INTO runs (name, config, status) VALUES (?, ?, 'running') RETURNING id",
        )
        .bind(&config.name)
        .bind(encode("run configuration", config)?)
        .fetch_one(&mut *tx)
        .await?;
        insert_population(&mut tx, id, 0, population).await?;
        insert_games(&mut tx, id, 0, games).await?;
        tx.commit().await?;
        Ok(id)
    }

    pub async fn runs(&self) -> Result<Vec<RunRow>> {
        let rows: Vec<RunRecord> = sqlx::query_as(
            "SELECT id, name, config, status, generations_done, error, created_at, updated_at
             FROM runs ORDER BY id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(RunRow::try_from).collect()
    }

    pub async fn run(&self, id: RunId) -> Result<Option<RunRow>> {
        let row: Option<RunRecord> = sqlx::query_as(
            "SELECT id, name, config, status, generations_done, error, created_at, updated_at
             FROM runs WHERE id = ?",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
        row.map(RunRow::try_from).transpose()
    }

    pub async fn set_status(
        &self,
        id: RunId,
        status: RunStatus,
        error: Option<&str>,
    ) -> Result<()> {
        sqlx::query(
            "UPDATE runs SET status = ?, error = ?, updated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
             WHERE id = ?",
        )
        .bind(status.as_str())
        .bind(error)
        .bind(id)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// The games of one generation, in (slot, leg) order.
    pub async fn games(&self, run: RunId, generation: u32) -> Result<Vec<GameRow>> {
        let rows: Vec<GameRecord> = sqlx::query_as(concat!(
            "SELECT g.id, g.slot, g.leg, g.world, lower(hex(r.hash)) AS red, lower(hex(n.hash)) AS green, g.seed, ",
            outcome_columns!(),
            " FROM games g JOIN genomes r ON r.id = g.red JOIN genomes n ON n.id = g.green
             WHERE g.run_id = ? AND g.generation = ? AND g.purpose = 0
             ORDER BY g.slot, g.leg"
        ))
            .bind(run)
            .bind(generation)
            .fetch_all(&self.pool)
            .await?;
        rows.into_iter().map(GameRow::try_from).collect()
    }

    /// Stores accepted results, of any kind of game, in one transaction
    /// (a trigger credits each worker): only games without a result are
    /// written. A replay is compressed first, off the async threads.
    pub async fn store_results(&self, results: &[AcceptedResult]) -> Result<StoredResults> {
        if results.is_empty() {
            return Ok(StoredResults::default());
        }
        let replays = compress_replays(results).await?;
        if results.iter().all(|r| r.kind.is_tournament()) {
            // One statement, which SQLite commits on its own (the bulk of
            // results: no transaction to open and close).
            let mut c = self.pool.acquire().await?;
            return store_results(&mut c, results, &replays).await;
        }
        let mut tx = self.write().await?;
        let stored = store_results(&mut tx, results, &replays).await?;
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
    pub async fn record_violation(
        &self,
        game: GameId,
        worker: &WorkerId,
        reported: &Outcome,
        accepted: &Outcome,
    ) -> Result<()> {
        sqlx::query("INSERT INTO violations (game_id, worker, detail) VALUES (?, ?, ?)")
            .bind(game)
            .bind(worker)
            .bind(format!(
                "reported {}, accepted {}",
                encode("result", reported)?,
                encode("result", accepted)?
            ))
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// The genomes named (by id, their hash), those that exist.
    pub async fn genomes(&self, ids: &[GenomeId]) -> Result<Vec<(GenomeId, Genome)>> {
        let hashes: Vec<&str> = ids.iter().map(GenomeId::as_str).collect();
        let mut found = load_genomes(&self.pool, &hashes).await?;
        Ok(ids
            .iter()
            .filter_map(|h| found.remove(h.as_str()).map(|g| (h.clone(), g)))
            .collect())
    }

    /// The population of a generation, in slot order.
    pub async fn population(&self, run: RunId, generation: u32) -> Result<Vec<(GenomeId, Genome)>> {
        let hashes: Vec<String> = sqlx::query_scalar(
            "SELECT lower(hex(g.hash)) FROM population p JOIN genomes g ON g.id = p.genome
             WHERE p.run_id = ? AND p.generation = ? ORDER BY p.slot",
        )
        .bind(run)
        .bind(generation)
        .fetch_all(&self.pool)
        .await?;
        let wanted: Vec<&str> = hashes.iter().map(String::as_str).collect();
        let found = load_genomes(&self.pool, &wanted).await?;
        hashes
            .iter()
            .map(|h| {
                let genome = found
                    .get(h)
                    .cloned()
                    .ok_or_else(|| StoreError::corrupt(format!("genome {h}"), "it is missing"))?;
                Ok((stored_id(h)?, genome))
            })
            .collect()
    }

    /// Stores a genome a user imported (idempotent: the id is its content
    /// hash); deleting runs never deletes it.
    pub async fn put_genome(&self, genome: &Genome) -> Result<GenomeId> {
        let hash = evolution::genome_id(genome);
        let body = codec::encode(&proto::genome_to_compact(genome), None)
            .map_err(|e| StoreError::corrupt(format!("genome {hash}"), e))?;
        sqlx::query(
            "INSERT INTO genomes (hash, body, imported) VALUES (unhex(?), ?, 1)
             ON CONFLICT (hash) DO UPDATE SET imported = 1",
        )
        .bind(hash.as_str())
        .bind(body)
        .execute(&self.pool)
        .await?;
        Ok(hash)
    }

    /// One genome, by its id.
    pub async fn genome(&self, id: &GenomeId) -> Result<Option<Genome>> {
        Ok(load_genomes(&self.pool, &[id.as_str()])
            .await?
            .remove(id.as_str()))
    }

    /// Rewrites the genomes an earlier release stored as `evoctf-genome/1`
    /// JSON in the compact form, in batches, each checked before it
    /// replaces its JSON: the JSON must hash to the genome's id, and the
    /// compact form must read back to exactly that JSON. A genome that
    /// fails either check keeps its JSON (and is reported). Returns how many
    /// were rewritten.
    pub async fn compact_genomes(&self) -> Result<u64> {
        let mut done = 0;
        // The last id read: a genome kept as JSON is not read again.
        let mut after = 0_i64;
        loop {
            let rows: Vec<(i64, String, String)> = sqlx::query_as(
                "SELECT id, lower(hex(hash)), body FROM genomes
                 WHERE typeof(body) = 'text' AND id > ? ORDER BY id LIMIT 256",
            )
            .bind(after)
            .fetch_all(&self.pool)
            .await?;
            let Some(&(last, _, _)) = rows.last() else {
                break;
            };
            let mut bodies = Vec::with_capacity(rows.len());
            for (id, hash, json) in rows {
                match compact_checked(&hash, &json) {
                    Ok(body) => bodies.push((id, body)),
                    Err(why) => {
                        tracing::warn!(genome = %hash, %why, "genome kept as JSON: its compact form would not be the same genome");
                    }
                }
            }
            let mut tx = self.write().await?;
            for (id, body) in &bodies {
                sqlx::query("UPDATE genomes SET body = ? WHERE id = ?")
                    .bind(body)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
            done += bodies.len() as u64;
            after = last;
        }
        Ok(done)
    }

    /// Closes generation `g`: stores the results accepted and not yet
    /// stored, its fitness and statistics, and either the next generation
    /// with its games or the run's end — in one transaction.
    pub async fn finish_generation(
        &self,
        run: RunId,
        generation: u32,
        close: &GenerationClose<'_>,
        next: Option<(&NewPopulation<'_>, &[GameRow])>,
        results: &[AcceptedResult],
    ) -> Result<StoredResults> {
        let replays = compress_replays(results).await?;
        let GenerationClose {
            fitness,
            stats,
            champion,
            duration_ms,
            exhibitions,
        } = *close;
        let mut tx = self.write().await?;
        if !exhibitions.is_empty() {
            let players: Vec<&str> = exhibitions
                .iter()
                .flat_map(|e| [e.red.genome(), e.green.genome()])
                .flatten()
                .map(GenomeId::as_str)
                .collect();
            let ids = genome_ids(&mut tx, players).await?;
            // The knowledge-based controller is NULL.
            let mut rows = Vec::with_capacity(exhibitions.len());
            for e in exhibitions {
                let id = |p: &Player| p.genome().map(|h| genome_id(&ids, h.as_str())).transpose();
                rows.push((e, id(&e.red)?, id(&e.green)?));
            }
            let mut q = sqlx::QueryBuilder::new(
                "INSERT INTO games (id, run_id, generation, purpose, idx, red, green, seed, side, sensor_robot, world) ",
            );
            q.push_values(rows, |mut b, (e, red, green)| {
                b.push_bind(e.id)
                    .push_bind(run)
                    .push_bind(generation)
                    .push_bind(e.kind.code())
                    .push_bind(e.idx)
                    .push_bind(red)
                    .push_bind(green)
                    .push_bind(seed_to_db(e.seed))
                    .push_bind(if e.side == arena::Team::Red {
                        "red"
                    } else {
                        "green"
                    })
                    .push_bind(e.sensor_robot)
                    .push_bind(e.world as i64);
            });
            q.build().execute(&mut *tx).await?;
        }
        let mut q = sqlx::QueryBuilder::new("WITH f (slot, fitness) AS (");
        q.push_values(fitness.iter().enumerate(), |mut b, (slot, f)| {
            b.push_bind(slot as i64).push_bind(*f);
        });
        q.push(") UPDATE population SET fitness = (SELECT f.fitness FROM f WHERE f.slot = population.slot) WHERE run_id = ")
            .push_bind(run)
            .push(" AND generation = ")
            .push_bind(generation);
        q.build().execute(&mut *tx).await?;
        sqlx::query(
            "INSERT INTO generations (run_id, generation, best, mean, poorest, wins, positive, champion, duration_ms)
             VALUES (?, ?, ?, ?, ?, ?, ?, (SELECT id FROM genomes WHERE hash = unhex(?)), ?)",
        )
        .bind(run)
        .bind(generation)
        .bind(stats.best)
        .bind(stats.mean)
        .bind(stats.poorest)
        .bind(stats.wins)
        .bind(stats.positive)
        .bind(champion.as_str())
        .bind(duration_ms)
        .execute(&mut *tx)
        .await?;
        match next {
            Some((population, games)) => {
                insert_population(&mut tx, run, generation + 1, population).await?;
                insert_games(&mut tx, run, generation + 1, games).await?;
                sqlx::query(
                    "UPDATE runs SET generations_done = ?, updated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?",
                )
                .bind(generation + 1)
                .bind(run)
                .execute(&mut *tx)
                .await?;
            }
            None => {
                sqlx::query(
                    "UPDATE runs SET generations_done = ?, status = 'finished',
                     updated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?",
                )
                .bind(generation + 1)
                .bind(run)
                .execute(&mut *tx)
                .await?;
            }
        }
        // Last: some may be for the next generation's games, or this
        // generation's exhibitions, stored above.
        let stored = store_results(&mut tx, results, &replays).await?;
        if stored.count != results.len() as u64 {
            tracing::error!(
                results = results.len(),
                stored = stored.count,
                "some accepted results found their game already decided"
            );
        }
        tx.commit().await?;
        Ok(stored)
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

    pub async fn generations(&self, run: RunId) -> Result<Vec<GenerationRow>> {
        Ok(sqlx::query_as(
            "SELECT s.generation, s.best, s.mean, s.poorest, s.wins, s.positive,
                    lower(hex(c.hash)) AS champion, s.duration_ms, s.finished_at
             FROM generations s JOIN genomes c ON c.id = s.champion
             WHERE s.run_id = ? ORDER BY s.generation",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?)
    }

    /// One generation's statistics (one row, not the whole history: the
    /// driver asks for the ancestor at every close).
    pub async fn generation(&self, run: RunId, generation: u32) -> Result<Option<GenerationRow>> {
        Ok(sqlx::query_as(
            "SELECT s.generation, s.best, s.mean, s.poorest, s.wins, s.positive,
                    lower(hex(c.hash)) AS champion, s.duration_ms, s.finished_at
             FROM generations s JOIN genomes c ON c.id = s.champion
             WHERE s.run_id = ? AND s.generation = ?",
        )
        .bind(run)
        .bind(generation)
        .fetch_optional(&self.pool)
        .await?)
    }

    pub async fn upsert_worker(&self, id: &WorkerId, name: &str, threads: u32) -> Result<()> {
        sqlx::query(
            "INSERT INTO workers (id, name, threads) VALUES (?, ?, ?)
             ON CONFLICT (id) DO UPDATE SET last_seen = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')",
        )
        .bind(id)
        .bind(name)
        .bind(threads)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Exhibition games without a result (of one run's generation, or all).
    pub async fn pending_exhibitions(
        &self,
        only: Option<(i64, u32)>,
    ) -> Result<Vec<ExhibitionRow>> {
        let rows: Vec<ExhibitionRecord> = sqlx::query_as(
            "SELECT e.id, e.run_id AS run, e.generation, e.purpose, e.idx,
                    iif(e.red IS NULL, NULL, lower(hex(gr.hash))) AS red,
                    iif(e.green IS NULL, NULL, lower(hex(gg.hash))) AS green,
                    e.seed, e.side, e.sensor_robot, r.config, e.world
             FROM games e JOIN runs r ON r.id = e.run_id
             LEFT JOIN genomes gr ON gr.id = e.red LEFT JOIN genomes gg ON gg.id = e.green
             WHERE e.winner IS NULL AND e.purpose <> 0
               AND (? IS NULL OR (e.run_id = ? AND e.generation = ?))
             ORDER BY e.id",
        )
        .bind(only.map(|o| o.0))
        .bind(only.map(|o| o.0))
        .bind(only.map(|o| o.1))
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(ExhibitionRow::try_from).collect()
    }

    /// Stores every absolute-fitness measurement whose games are all in but
    /// which was never stored (a release before 0.2 recorded the last game
    /// and the measurement in two steps, and a kill between them left it
    /// out). Returns how many were stored.
    pub async fn close_absolutes(&self) -> Result<usize> {
        let open: Vec<(RunId, u32)> = sqlx::query_as(
            "SELECT e.run_id, e.generation FROM games e
             WHERE e.purpose = 2 AND NOT EXISTS (
                 SELECT 1 FROM absolute_fitness a
                 WHERE a.run_id = e.run_id AND a.generation = e.generation)
             GROUP BY e.run_id, e.generation
             HAVING COUNT(e.winner) = COUNT(*)",
        )
        .fetch_all(&self.pool)
        .await?;
        let mut tx = self.write().await?;
        let mut closed = 0;
        for (run, generation) in open {
            if close_absolute(&mut tx, run, generation).await?.is_some() {
                closed += 1;
            }
        }
        tx.commit().await?;
        Ok(closed)
    }

    pub async fn absolute(&self, run: RunId) -> Result<Vec<AbsoluteRow>> {
        let rows: Vec<AbsoluteRecord> = sqlx::query_as(
            "SELECT generation, games, wins, losses, draws, win_rate, ci_low, ci_high
             FROM absolute_fitness WHERE run_id = ? ORDER BY generation",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| AbsoluteRow {
                generation: r.generation,
                games: r.games,
                wins: r.wins,
                losses: r.losses,
                draws: r.draws,
                win_rate: r.win_rate,
                ci95: [r.ci_low, r.ci_high],
            })
            .collect())
    }

    /// A recorded replay's JSON: of `generation` (default: the latest with
    /// one) and game `index` (0 or 1, the champion's two games).
    pub async fn replay(
        &self,
        run: RunId,
        generation: Option<u32>,
        index: u32,
    ) -> Result<Option<(u32, Vec<u8>)>> {
        use std::io::Read;
        let row: Option<(i64, Vec<u8>)> = sqlx::query_as(
            "SELECT generation, replay FROM games
             WHERE run_id = ? AND purpose = 1 AND idx = ? AND replay IS NOT NULL AND (? IS NULL OR generation = ?)
             ORDER BY generation DESC LIMIT 1",
        )
        .bind(run)
        .bind(index)
        .bind(generation)
        .bind(generation)
        .fetch_optional(&self.pool)
        .await?;
        let Some((g, compressed)) = row else {
            return Ok(None);
        };
        let mut json = Vec::new();
        // zstd since release 0.3 (its frame's magic number); raw deflate
        // before, which never starts so (a deflate stream's first byte
        // 0x28 would be a stored block with padding bits set).
        if compressed.starts_with(&[0x28, 0xb5, 0x2f, 0xfd]) {
            zstd::stream::read::Decoder::new(&compressed[..])
                .and_then(|mut z| z.read_to_end(&mut json))
                .map_err(|e| StoreError::corrupt("replay", e))?;
        } else {
            flate2::read::DeflateDecoder::new(&compressed[..])
                .read_to_end(&mut json)
                .map_err(|e| StoreError::corrupt("replay", e))?;
        }
        Ok(Some((int("games.generation", g)?, json)))
    }

    /// One tournament game with its result.
    pub async fn game(&self, id: i64) -> Result<Option<serde_json::Value>> {
        #[derive(sqlx::FromRow)]
        struct Game {
            id: i64,
            run: RunId,
            generation: i64,
            slot: i64,
            leg: i64,
            red: String,
            green: String,
            seed: i64,
            #[sqlx(flatten)]
            result: OutcomeRecord,
            worker: Option<String>,
            finished_at: Option<String>,
            world: i64,
        }
        let row: Option<Game> = sqlx::query_as(concat!(
            "SELECT g.id, g.run_id AS run, g.generation, g.slot, g.leg,
                    lower(hex(r.hash)) AS red, lower(hex(n.hash)) AS green, g.seed, ",
            outcome_columns!(),
            ", g.worker,
                    strftime('%Y-%m-%dT%H:%M:%fZ', g.finished_ms / 1000.0, 'unixepoch') AS finished_at,
                    g.world
             FROM games g JOIN genomes r ON r.id = g.red JOIN genomes n ON n.id = g.green
             WHERE g.id = ? AND g.purpose = 0"
        ))
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        let Some(g) = row else { return Ok(None) };
        Ok(Some(serde_json::json!({
            "id": g.id,
            "run": g.run,
            "generation": g.generation,
            "slot": g.slot,
            "leg": g.leg,
            "red": g.red,
            "green": g.green,
            "seed": seed_from_db(g.seed).to_string(),
            // Through its JSON text, as an earlier release served it: an
            // f32 printed as the shortest text that reads back to it.
            "result": g.result.outcome(&format!("result of game {}", g.id))?
                .map(|o| encode("result", &o).and_then(|text| decode::<serde_json::Value>("result", &text)))
                .transpose()?,
            "worker": g.worker,
            "finished_at": g.finished_at,
            "world_index": g.world,
        })))
    }

    /// Every worker that ever joined, most recent first.
    pub async fn workers(&self) -> Result<Vec<WorkerRow>> {
        Ok(sqlx::query_as(
            "SELECT id, name, threads, joined_at, last_seen, games, quarantined_at, quarantine_reason
             FROM workers ORDER BY joined_at DESC, id",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// The seed of the coordinator's verification choices (which results of
    /// trusted workers are checked): drawn once, when the database is new,
    /// and kept, so the choices are reproducible for this database and
    /// unknown to workers.
    pub async fn verification_seed(&self) -> Result<u64> {
        use std::hash::{BuildHasher, Hasher};
        let fresh = std::collections::hash_map::RandomState::new()
            .build_hasher()
            .finish();
        sqlx::query("INSERT OR IGNORE INTO settings (key, value) VALUES ('verification_seed', ?)")
            .bind(fresh.to_string())
            .execute(&self.pool)
            .await?;
        let value: String =
            sqlx::query_scalar("SELECT value FROM settings WHERE key = 'verification_seed'")
                .fetch_one(&self.pool)
                .await?;
        value
            .parse()
            .map_err(|e| StoreError::corrupt("settings.verification_seed", e))
    }

    /// A small write, to see whether the database can be written again.
    pub async fn probe_write(&self) -> Result<()> {
        sqlx::query(
            "INSERT INTO settings (key, value) VALUES ('probe', strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
             ON CONFLICT (key) DO UPDATE SET value = excluded.value",
        )
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Marks results as agreed on by two workers.
    pub async fn mark_verified(&self, games: &[GameId]) -> Result<()> {
        let mut q = sqlx::QueryBuilder::new("UPDATE games SET verified = 1 WHERE id IN (");
        let mut list = q.separated(", ");
        for g in games {
            list.push_bind(g);
        }
        q.push(")");
        q.build().execute(&self.pool).await?;
        Ok(())
    }

    /// Marks a worker quarantined (kept across restarts).
    pub async fn quarantine_worker(&self, id: &WorkerId, reason: &str) -> Result<()> {
        sqlx::query(
            "UPDATE workers SET quarantined_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now'),
             quarantine_reason = ? WHERE id = ? AND quarantined_at IS NULL",
        )
        .bind(reason)
        .bind(id)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Why a worker of this name was quarantined, if one was.
    pub async fn quarantined_name(&self, name: &str) -> Result<Option<String>> {
        Ok(sqlx::query_scalar(
            "SELECT quarantine_reason FROM workers WHERE name = ? AND quarantined_at IS NOT NULL
             ORDER BY quarantined_at LIMIT 1",
        )
        .bind(name)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// Discards every result that rests on `worker`'s word alone (results
    /// two workers agreed on stand), in one transaction. Where closed
    /// generations held some, the run goes back to the first of them: that
    /// generation and every later one are deleted (statistics, fitness,
    /// populations, games, exhibitions, absolute fitness) and it is played
    /// again; the rollback is recorded. Exhibition results the worker
    /// reported are cleared (and the absolute-fitness measurements made of
    /// them) to be played again.
    pub async fn discard_worker(&self, worker: &WorkerId, reason: &str) -> Result<Vec<Discarded>> {
        let mut tx = self.write().await?;
        let runs: Vec<(RunId, u32, u32)> = sqlx::query_as(
            "SELECT g.run_id, MIN(g.generation), r.generations_done
             FROM games g JOIN runs r ON r.id = g.run_id
             WHERE g.worker = ? AND g.verified = 0 AND g.winner IS NOT NULL
               AND g.purpose = 0
             GROUP BY g.run_id ORDER BY g.run_id",
        )
        .bind(worker)
        .fetch_all(&mut *tx)
        .await?;
        let mut out = Vec::new();
        for (run, first, done) in runs {
            let rollback = (first < done).then_some((done, first));
            if rollback.is_some() {
                for sql in [
                    // The tournaments after generation `first`, and every
                    // exhibition from it on (planned at its close).
                    "DELETE FROM absolute_fitness WHERE run_id = ?1 AND generation >= ?2",
                    "DELETE FROM violations WHERE game_id IN
                         (SELECT id FROM games WHERE run_id = ?1 AND (generation > ?2
                             OR (generation = ?2 AND purpose <> 0)))",
                    "DELETE FROM games WHERE run_id = ?1 AND (generation > ?2
                         OR (generation = ?2 AND purpose <> 0))",
                    "DELETE FROM population WHERE run_id = ?1 AND generation > ?2",
                    "UPDATE population SET fitness = NULL WHERE run_id = ?1 AND generation = ?2",
                    "DELETE FROM generations WHERE run_id = ?1 AND generation >= ?2",
                    "UPDATE runs SET generations_done = ?2,
                         status = CASE status WHEN 'finished' THEN 'running' ELSE status END,
                         updated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
                     WHERE id = ?1",
                ] {
                    sqlx::query(sql)
                        .bind(run)
                        .bind(first)
                        .execute(&mut *tx)
                        .await?;
                }
                sqlx::query(
                    "INSERT INTO rollbacks (run_id, from_generation, to_generation, worker, reason)
                     VALUES (?, ?, ?, ?, ?)",
                )
                .bind(run)
                .bind(done)
                .bind(first)
                .bind(worker)
                .bind(reason)
                .execute(&mut *tx)
                .await?;
            }
            let results = sqlx::query(concat!(
                "UPDATE games SET ",
                outcome_columns!(cleared),
                ", worker = NULL, finished_ms = NULL
                 WHERE run_id = ? AND worker = ? AND verified = 0 AND winner IS NOT NULL
                   AND purpose = 0"
            ))
            .bind(run)
            .bind(worker)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            out.push(Discarded {
                run,
                results,
                rollback,
            });
        }
        sqlx::query(
            "DELETE FROM absolute_fitness WHERE EXISTS (
                 SELECT 1 FROM games e WHERE e.worker = ? AND e.purpose = 2
                 AND e.run_id = absolute_fitness.run_id AND e.generation = absolute_fitness.generation)",
        )
        .bind(worker)
        .execute(&mut *tx)
        .await?;
        sqlx::query(concat!(
            "UPDATE games SET ",
            outcome_columns!(cleared),
            ", replay = NULL, worker = NULL, finished_ms = NULL
             WHERE worker = ? AND purpose <> 0"
        ))
        .bind(worker)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(out)
    }

    /// The size of the database's pages in use and free (the file, once
    /// checkpointed).
    pub async fn file_bytes(&self) -> Result<i64> {
        let pages: i64 = sqlx::query_scalar("PRAGMA page_count")
            .fetch_one(&self.pool)
            .await?;
        let size: i64 = sqlx::query_scalar("PRAGMA page_size")
            .fetch_one(&self.pool)
            .await?;
        Ok(pages * size)
    }

    /// Deletes a run and everything stored of it, in one transaction, then
    /// the genomes nothing needs any more: those in no population, game,
    /// generation or exhibition of another run, not imported by a user,
    /// and no base another kept genome's body is compressed against. The
    /// space goes back to the filesystem (`PRAGMA incremental_vacuum`).
    /// `None` if there is no such run.
    pub async fn delete_run(&self, id: RunId) -> Result<Option<DeletedRun>> {
        let before = self.file_bytes().await?;
        let mut tx = self.write().await?;
        let games: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM games WHERE run_id = ? AND purpose = 0")
                .bind(id)
                .fetch_one(&mut *tx)
                .await?;
        for sql in [
            "DELETE FROM violations WHERE game_id IN (SELECT id FROM games WHERE run_id = ?1)",
            "DELETE FROM games WHERE run_id = ?1",
            "DELETE FROM absolute_fitness WHERE run_id = ?1",
            "DELETE FROM generations WHERE run_id = ?1",
            "DELETE FROM population WHERE run_id = ?1",
            "DELETE FROM rollbacks WHERE run_id = ?1",
        ] {
            sqlx::query(sql).bind(id).execute(&mut *tx).await?;
        }
        if sqlx::query("DELETE FROM runs WHERE id = ?")
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected()
            == 0
        {
            tx.rollback().await?;
            return Ok(None);
        }
        let genomes = sqlx::query(
            "WITH RECURSIVE keep (id) AS (
                 SELECT genome FROM population
                 UNION SELECT red FROM games WHERE red IS NOT NULL
                 UNION SELECT green FROM games WHERE green IS NOT NULL
                 UNION SELECT champion FROM generations
                 UNION SELECT id FROM genomes WHERE imported = 1
                 UNION SELECT g.base FROM genomes g JOIN keep k ON g.id = k.id WHERE g.base IS NOT NULL)
             DELETE FROM genomes WHERE id NOT IN (SELECT id FROM keep)",
        )
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        sqlx::query("PRAGMA incremental_vacuum")
            .execute(&self.pool)
            .await?;
        // The freed pages leave the file at a checkpoint; a passive one
        // now (it waits for no reader).
        sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
            .execute(&self.pool)
            .await?;
        let after = self.file_bytes().await?;
        Ok(Some(DeletedRun {
            games: games as u64,
            genomes,
            bytes_freed: (before - after).max(0) as u64,
        }))
    }

    /// A run's rollbacks, oldest first.
    pub async fn rollbacks(&self, run: RunId) -> Result<Vec<RollbackRow>> {
        Ok(sqlx::query_as(
            "SELECT run_id AS run, from_generation, to_generation, worker, reason, at
             FROM rollbacks WHERE run_id = ? ORDER BY id",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?)
    }

    pub async fn violations(&self) -> Result<i64> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM violations")
            .fetch_one(&self.pool)
            .await?)
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// A second result for a game that already has one (`existing`: the
/// stored result column, `None` if no such game): the same is a harmless
/// duplicate, a different one a conflict.
fn compare(existing: Option<OutcomeRecord>, outcome: &Outcome) -> Result<Recorded> {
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

/// A genome id as the store reads it (`lower(hex(hash))`).
fn stored_id(hash: &str) -> Result<GenomeId> {
    GenomeId::parse(hash)
        .ok_or_else(|| StoreError::corrupt(format!("genome id {hash:?}"), "not 64 hex digits"))
}

/// A count or index as SQLite holds it (i64), in the type we use.
fn int<T: TryFrom<i64>>(what: &str, v: i64) -> Result<T> {
    T::try_from(v).map_err(|_| StoreError::corrupt(what, format!("{v} is out of range")))
}

/// A row of `games` as SQLite holds it.
#[derive(sqlx::FromRow)]
struct GameRecord {
    id: i64,
    slot: i64,
    leg: i64,
    world: i64,
    red: String,
    green: String,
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
            red: stored_id(&r.red)?,
            green: stored_id(&r.green)?,
            seed: seed_from_db(r.seed),
            result: r.result.outcome(&format!("result of game {}", r.id))?,
        })
    }
}

/// A waiting exhibition game with its run's configuration, as SQLite
/// holds it.
#[derive(sqlx::FromRow)]
struct ExhibitionRecord {
    id: i64,
    run: RunId,
    generation: i64,
    purpose: i64,
    idx: Option<i64>,
    /// `None`: the knowledge-based controller.
    red: Option<String>,
    green: Option<String>,
    seed: i64,
    side: Option<String>,
    sensor_robot: Option<i64>,
    config: String,
    world: i64,
}

impl TryFrom<ExhibitionRecord> for ExhibitionRow {
    type Error = StoreError;

    fn try_from(r: ExhibitionRecord) -> Result<ExhibitionRow> {
        let what = format!("exhibition game {}", r.id);
        let kind = GameKind::from_code(r.purpose)
            .filter(|k| !k.is_tournament())
            .ok_or_else(|| StoreError::corrupt(&what, format!("purpose {}", r.purpose)))?;
        let side = match r.side.as_deref() {
            Some("red") => arena::Team::Red,
            Some("green") => arena::Team::Green,
            other => return Err(StoreError::corrupt(&what, format!("side {other:?}"))),
        };
        let player = |h: Option<String>| match h {
            Some(h) => stored_id(&h).map(Player::Genome),
            None => Ok(Player::Kb),
        };
        Ok(ExhibitionRow {
            run: r.run,
            generation: int("games.generation", r.generation)?,
            config: decode("run configuration", &r.config)?,
            game: PlannedExhibition {
                id: GameId::new(r.id),
                kind,
                idx: int("games.idx", r.idx.unwrap_or(-1))?,
                red: player(r.red)?,
                green: player(r.green)?,
                seed: seed_from_db(r.seed),
                world: int("games.world", r.world)?,
                side,
                sensor_robot: int("games.sensor_robot", r.sensor_robot.unwrap_or(-1))?,
            },
        })
    }
}

/// A row of `absolute_fitness`.
#[derive(sqlx::FromRow)]
struct AbsoluteRecord {
    #[sqlx(try_from = "i64")]
    generation: u32,
    #[sqlx(try_from = "i64")]
    games: u32,
    #[sqlx(try_from = "i64")]
    wins: u32,
    #[sqlx(try_from = "i64")]
    losses: u32,
    #[sqlx(try_from = "i64")]
    draws: u32,
    win_rate: f64,
    ci_low: f64,
    ci_high: f64,
}

/// A row of `runs` as SQLite holds it.
#[derive(sqlx::FromRow)]
struct RunRecord {
    id: RunId,
    name: String,
    config: String,
    status: String,
    generations_done: i64,
    error: Option<String>,
    created_at: String,
    updated_at: String,
}

impl TryFrom<RunRecord> for RunRow {
    type Error = StoreError;

    fn try_from(r: RunRecord) -> Result<RunRow> {
        Ok(RunRow {
            id: r.id,
            name: r.name,
            config: decode("run configuration", &r.config)?,
            status: RunStatus::parse(&r.status)?,
            generations_done: int("runs.generations_done", r.generations_done)?,
            error: r.error,
            created_at: r.created_at,
            updated_at: r.updated_at,
        })
    }
}

/// Each result's replay compressed with zstd's strongest level (a tenth
/// of a second for the longest replays, off the async threads; a quarter
/// smaller than deflate), in the order of `results`.
async fn compress_replays(results: &[AcceptedResult]) -> Result<Vec<Option<Vec<u8>>>> {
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
fn update_results<'a>(
    rows: impl Iterator<Item = (&'a AcceptedResult, Option<&'a [u8]>)>,
    returning: bool,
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
         finished_ms = CAST(unixepoch('subsec') * 1000 AS INTEGER) FROM r
         WHERE games.id = r.id AND games.winner IS NULL"
    ));
    if returning {
        q.push(" RETURNING games.run_id, games.generation, games.purpose");
    }
    q
}

/// Writes results (with `replays`, compressed, in the same order) into
/// the games that have none yet: the tournament games' in one statement
/// (the bulk: nothing is read back), the exhibition games' in another,
/// which names the games written; then, for each absolute-fitness
/// measurement whose last game this was, the measurement.
async fn store_results(
    tx: &mut sqlx::SqliteConnection,
    results: &[AcceptedResult],
    replays: &[Option<Vec<u8>>],
) -> Result<StoredResults> {
    let mut stored = StoredResults::default();
    let (tournament, exhibition): (Vec<_>, Vec<_>) = results
        .iter()
        .zip(replays.iter().map(Option::as_deref))
        .partition(|(r, _)| r.kind.is_tournament());
    if !tournament.is_empty() {
        stored.count += update_results(tournament.into_iter(), false)
            .build()
            .execute(&mut *tx)
            .await?
            .rows_affected();
    }
    if exhibition.is_empty() {
        return Ok(stored);
    }
    let written: Vec<(RunId, i64, i64)> = update_results(exhibition.into_iter(), true)
        .build_query_as()
        .fetch_all(&mut *tx)
        .await?;
    stored.count += written.len() as u64;
    let mut measured = std::collections::BTreeSet::new();
    for (run, generation, purpose) in written {
        let generation: u32 = int("games.generation", generation)?;
        match GameKind::from_code(purpose) {
            Some(GameKind::Replay) => stored.replays.push((run, generation)),
            Some(GameKind::Absolute) => {
                measured.insert((run, generation));
            }
            _ => {}
        }
    }
    for (run, generation) in measured {
        if let Some(a) = close_absolute(tx, run, generation).await? {
            stored.absolutes.push((run, a));
        }
    }
    Ok(stored)
}

/// A genome's body as an earlier release stored it (its canonical JSON),
/// in the compact form, if that is exactly the same genome.
fn compact_checked(hash: &str, json: &str) -> std::result::Result<Vec<u8>, String> {
    if evolution::json_hash(json) != hash {
        return Err("its JSON does not hash to its id".into());
    }
    let genome = Genome::from_json(json).map_err(|e| e.to_string())?;
    let body =
        codec::encode(&proto::genome_to_compact(&genome), None).map_err(|e| e.to_string())?;
    let back = codec::decode(&body, None).map_err(|e| e.to_string())?;
    let back = proto::genome_from_compact(&back).map_err(|e| e.to_string())?;
    if back.to_json() != json {
        return Err("its compact form reads back to another JSON".into());
    }
    Ok(body)
}

/// A genome's row, as [`load_genomes`] reads it.
#[derive(sqlx::FromRow)]
struct GenomeRecord {
    id: i64,
    hash: String,
    base: Option<i64>,
    /// JSON of an earlier release (not compacted yet).
    legacy: bool,
    body: Vec<u8>,
}

/// The genomes named, read with the bases they are compressed against (in
/// one query), each checked against its id: the hash of its JSON.
async fn load_genomes<'e, E>(
    executor: E,
    hashes: &[&str],
) -> Result<std::collections::HashMap<String, Genome>>
where
    E: sqlx::Executor<'e, Database = sqlx::Sqlite>,
{
    use std::collections::HashMap;
    if hashes.is_empty() {
        return Ok(HashMap::new());
    }
    let mut q = sqlx::QueryBuilder::new(
        "WITH RECURSIVE wanted (id) AS (SELECT id FROM genomes WHERE hash IN (",
    );
    let mut list = q.separated(", ");
    for h in hashes {
        list.push("unhex(")
            .push_bind_unseparated(h)
            .push_unseparated(")");
    }
    q.push(
        ") UNION SELECT g.base FROM genomes g JOIN wanted w ON g.id = w.id WHERE g.base IS NOT NULL)
         SELECT g.id, lower(hex(g.hash)) AS hash, g.base, typeof(g.body) = 'text' AS legacy,
                CAST(g.body AS BLOB) AS body
         FROM genomes g JOIN wanted w ON w.id = g.id",
    );
    let rows: Vec<GenomeRecord> = q.build_query_as().fetch_all(executor).await?;
    let by_id: HashMap<i64, &GenomeRecord> = rows.iter().map(|r| (r.id, r)).collect();
    let mut compact: HashMap<i64, Vec<u8>> = HashMap::new();
    let mut out = HashMap::new();
    let named: std::collections::HashSet<&str> = hashes.iter().copied().collect();
    for wanted in rows.iter().filter(|r| named.contains(r.hash.as_str())) {
        // The chain down to a body that stands alone (or one decoded already).
        let mut chain = vec![wanted];
        while let Some(base) = chain.last().and_then(|r| r.base) {
            if compact.contains_key(&base) || chain.len() > codec::MAX_DEPTH as usize + 1 {
                break;
            }
            let row = by_id.get(&base).ok_or_else(|| {
                StoreError::corrupt(format!("genome {}", wanted.hash), "its base is missing")
            })?;
            chain.push(row);
        }
        for row in chain.into_iter().rev() {
            if compact.contains_key(&row.id) {
                continue;
            }
            let what = || format!("genome {}", row.hash);
            let bytes = if row.legacy {
                let json =
                    std::str::from_utf8(&row.body).map_err(|e| StoreError::corrupt(what(), e))?;
                let genome = Genome::from_json(json).map_err(|e| StoreError::corrupt(what(), e))?;
                proto::genome_to_compact(&genome)
            } else {
                let base = row.base.and_then(|b| compact.get(&b)).map(Vec::as_slice);
                codec::decode(&row.body, base).map_err(|e| StoreError::corrupt(what(), e))?
            };
            compact.insert(row.id, bytes);
        }
        let genome = proto::genome_from_compact(&compact[&wanted.id])
            .map_err(|e| StoreError::corrupt(format!("genome {}", wanted.hash), e))?;
        if genome_hash(&genome) != wanted.hash {
            return Err(StoreError::corrupt(
                format!("genome {}", wanted.hash),
                "it reads back as another genome",
            ));
        }
        out.insert(wanted.hash.clone(), genome);
    }
    Ok(out)
}

async fn insert_population(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    run: RunId,
    generation: u32,
    population: &NewPopulation<'_>,
) -> Result<()> {
    // Multi-row statements: each statement is a round trip to SQLite's
    // connection thread, so one per table, not one per row.
    if !population.genomes.is_empty() {
        let parents: Vec<&str> = population
            .genomes
            .iter()
            .filter_map(|g| g.parent.as_ref().map(|(hash, _)| hash.as_str()))
            .collect();
        let mut bases = std::collections::HashMap::new();
        if !parents.is_empty() {
            let mut q = sqlx::QueryBuilder::new(
                "SELECT lower(hex(hash)), id, depth FROM genomes WHERE hash IN (",
            );
            let mut list = q.separated(", ");
            for h in &parents {
                list.push("unhex(")
                    .push_bind_unseparated(*h)
                    .push_unseparated(")");
            }
            q.push(")");
            let rows: Vec<(String, i64, i64)> = q.build_query_as().fetch_all(&mut **tx).await?;
            bases.extend(rows.into_iter().map(|(h, id, depth)| (h, (id, depth))));
        }
        let mut rows = Vec::with_capacity(population.genomes.len());
        let mut encoder =
            codec::Encoder::new().map_err(|e| StoreError::corrupt("a genome encoder", e))?;
        for g in population.genomes {
            let base = g.parent.as_ref().and_then(|(hash, parent)| {
                let &(id, depth) = bases.get(hash.as_str())?;
                (depth < i64::from(codec::MAX_DEPTH)).then_some((id, depth + 1, parent))
            });
            let fail = |e| StoreError::corrupt(format!("genome {}", g.hash), e);
            let (body, base, depth) = match base {
                Some((id, depth, parent)) => (
                    encoder.encode(&g.compact, Some(parent)).map_err(fail)?,
                    Some(id),
                    depth,
                ),
                None => (encoder.encode(&g.compact, None).map_err(fail)?, None, 0),
            };
            rows.push((g.hash.as_str(), body, base, depth));
        }
        let mut genomes =
            sqlx::QueryBuilder::new("INSERT OR IGNORE INTO genomes (hash, body, base, depth) ");
        genomes.push_values(rows, |mut b, (hash, body, base, depth)| {
            b.push("unhex(")
                .push_bind_unseparated(hash)
                .push_unseparated(")")
                .push_bind(body)
                .push_bind(base)
                .push_bind(depth);
        });
        genomes.build().execute(&mut **tx).await?;
    }
    let hashes: Vec<&str> = population.hashes.iter().map(GenomeId::as_str).collect();
    let ids = genome_ids(tx, hashes).await?;
    let mut slots =
        sqlx::QueryBuilder::new("INSERT INTO population (run_id, generation, slot, genome) ");
    let mut rows = Vec::with_capacity(population.hashes.len());
    for (slot, hash) in population.hashes.iter().enumerate() {
        rows.push((slot as i64, genome_id(&ids, hash.as_str())?));
    }
    slots.push_values(rows, |mut b, (slot, genome)| {
        b.push_bind(run)
            .push_bind(generation)
            .push_bind(slot)
            .push_bind(genome);
    });
    slots.build().execute(&mut **tx).await?;
    Ok(())
}

/// The integer ids of stored genomes, by hash, in one query. (One
/// statement with a sub-select a row opens a cursor per sub-select, and
/// SQLite's cost of opening one grows with those already open: thousands
/// of them made a generation's close quadratic.)
async fn genome_ids(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    mut wanted: Vec<&str>,
) -> Result<std::collections::HashMap<String, i64>> {
    wanted.sort_unstable();
    wanted.dedup();
    let mut ids = std::collections::HashMap::with_capacity(wanted.len());
    // Within SQLite's limit of bound parameters.
    for chunk in wanted.chunks(10_000) {
        let mut q =
            sqlx::QueryBuilder::new("SELECT lower(hex(hash)), id FROM genomes WHERE hash IN (");
        let mut list = q.separated(", ");
        for h in chunk {
            list.push("unhex(")
                .push_bind_unseparated(*h)
                .push_unseparated(")");
        }
        q.push(")");
        let rows: Vec<(String, i64)> = q.build_query_as().fetch_all(&mut **tx).await?;
        ids.extend(rows);
    }
    Ok(ids)
}

fn genome_id(ids: &std::collections::HashMap<String, i64>, hash: &str) -> Result<i64> {
    ids.get(hash)
        .copied()
        .ok_or_else(|| StoreError::corrupt(format!("genome {hash}"), "it is not stored"))
}

async fn insert_games(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    run: RunId,
    generation: u32,
    games: &[GameRow],
) -> Result<()> {
    let players: Vec<&str> = games
        .iter()
        .flat_map(|g| [g.red.as_str(), g.green.as_str()])
        .collect();
    let ids = genome_ids(tx, players).await?;
    let mut rows = Vec::with_capacity(games.len());
    for g in games {
        rows.push((
            g,
            genome_id(&ids, g.red.as_str())?,
            genome_id(&ids, g.green.as_str())?,
        ));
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
                .push_bind(GameKind::Tournament.code())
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
