//! The SQLite store: the only crate that speaks SQL.
//!
//! WAL mode, foreign keys on, the coordinator the only writer. Every change
//! that must happen together (a run and its first generation; a generation's
//! fitness, statistics and the next generation with its games) is one
//! transaction, so a crash at any moment leaves either the state before or
//! the state after it. Queries are checked at run time (no database is needed
//! to build).
//!
//! One file per table group: `runs.rs`, `games.rs` (and their results),
//! `genomes.rs` (and populations), `generations.rs` (a generation's close,
//! the rollbacks recorded), `exhibitions.rs` (replays, absolute fitness)
//! and `workers.rs` (and discarding a quarantined worker's results); this
//! one opens the database.

mod backup;
mod codec;
pub mod purpose;
mod wall;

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

/// The columns of a `runs` row as `runs::RunRecord` reads them.
macro_rules! run_columns {
    () => {
        "id, name, config, status, generations_done, error, tags, note, extended_to, experiment_id, arm, forked_from, forked_at, created_at, updated_at"
    };
}

// After the macros: the table groups use them.
mod credentials;
mod exhibitions;
mod experiments;
mod games;
mod generations;
mod genomes;
mod readers;
mod runs;
mod workers;

pub use backup::{Backup, backup};
pub use credentials::*;
pub use exhibitions::*;
pub use experiments::*;
pub use games::*;
pub use generations::*;
pub use genomes::*;
pub use readers::*;
pub use runs::*;
pub use workers::*;

use arena::{Outcome, TeamStats, Winner};
use dispatch::GameKind;
use evolution::{GenerationStats, RunConfig, genome_hash};
use ids::{ExperimentId, GameId, GenomeId, Player, RunId, WorkerId};
use neural::Genome;
use sqlx::SqlitePool;
use sqlx::sqlite::{
    SqliteAutoVacuum, SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous,
};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tracing::Instrument;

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
    /// A backup could not be made (see [`backup`]); names the file and why.
    #[error("{0}")]
    Backup(String),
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

/// A page of a list: at most `limit` items after the first `offset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub limit: u32,
    pub offset: u64,
}

impl Window {
    /// Every item.
    pub const ALL: Window = Window {
        limit: u32::MAX,
        offset: 0,
    };

    /// `LIMIT ? OFFSET ?` as SQLite binds them.
    fn sql(self) -> (i64, i64) {
        (
            i64::from(self.limit),
            i64::try_from(self.offset).unwrap_or(i64::MAX),
        )
    }
}

/// One page of a list, and how many items the whole list holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Paged<T> {
    pub items: Vec<T>,
    pub total: u64,
}

impl<T> Paged<T> {
    fn new(items: Vec<T>, total: i64) -> Paged<T> {
        Paged {
            items,
            total: total.max(0) as u64,
        }
    }
}

/// The target of the spans the binaries export as traces (`shell::SPANS`,
/// which a test holds equal).
pub const SPANS: &str = "evoctf::span";

/// The span of one write transaction (`db.*`), named for what it stores.
pub(crate) fn transaction_span(name: &'static str) -> tracing::Span {
    tracing::info_span!(
        target: SPANS,
        "store",
        otel.name = name,
        otel.kind = "client",
        db.system.name = "sqlite",
        db.operation.name = "transaction",
    )
}

/// A connection set to sync its commits (`Store::durable`). Given back
/// with [`Durable::done`]; dropped without (an error on the way), the
/// connection is closed rather than returned to the pool still syncing.
pub(crate) struct Durable {
    _span: tracing::Span,
    conn: Option<sqlx::pool::PoolConnection<sqlx::Sqlite>>,
    back: &'static str,
}

impl Durable {
    pub(crate) async fn begin(&mut self) -> Result<sqlx::Transaction<'_, sqlx::Sqlite>> {
        use sqlx::Connection;
        let conn = self.conn.as_mut().ok_or_else(|| {
            StoreError::corrupt("a durable connection", "used after it was given back")
        })?;
        Ok(conn.begin_with("BEGIN IMMEDIATE").await?)
    }

    /// Back to the pool with the store's own `synchronous`.
    pub(crate) async fn done(mut self) {
        if let Some(mut conn) = self.conn.take()
            && sqlx::query(self.back).execute(&mut *conn).await.is_err()
        {
            drop(conn.detach());
        }
    }
}

impl Drop for Durable {
    fn drop(&mut self) {
        if let Some(conn) = self.conn.take() {
            drop(conn.detach());
        }
    }
}

impl std::fmt::Debug for Durable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Durable")
    }
}

/// When a commit reaches the disk (SQLite's `synchronous`, in WAL mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Synchronous {
    /// At the next checkpoint: a power cut may take the commits since the
    /// last one (a process kill takes none). The default.
    #[default]
    Normal,
    /// At every commit: the WAL is synced before a commit returns.
    Full,
}

/// The name of the thread of the store's writer connection (SQLite runs
/// each connection's statements on a thread of its own): its CPU time is
/// the database's writes' (`coordinator`'s thread metrics).
pub const WRITER_THREAD: &str = "evoctf-writer";

/// The names of the read connections' threads, numbered.
pub const READER_THREAD: &str = "evoctf-read";

#[derive(Debug, Clone)]
pub struct Store {
    /// Connections that read.
    pool: SqlitePool,
    /// The one connection that writes. Every write goes through it, so
    /// writers wait their turn here, in order, and never in SQLite's busy
    /// handler, which sleeps up to 100 ms between tries while the lock is
    /// free: with four connections writing, 1,024 workers joining at once
    /// (a row each) and their first reports waited out the pool's 30 s
    /// acquire timeout (docs/BENCHMARKS.md, "Workers that earn trust").
    /// Readers of the WAL never wait for it.
    writer: SqlitePool,
    /// The wall-clock times written never go back (`wall.rs`).
    wall: std::sync::Arc<wall::Wall>,
    synchronous: Synchronous,
}

/// `rows` in pieces whose lengths are powers of two, at most `max` (a
/// power of two), longest first. A statement with a list of values is
/// parsed anew for every length it is built with; with lengths drawn from
/// a dozen, each is parsed once and then found in the connection's cache
/// of prepared statements (parsing was a twentieth of the coordinator's
/// time under load: docs/BENCHMARKS.md).
fn batches<T>(rows: &[T], max: usize) -> impl Iterator<Item = &[T]> {
    debug_assert!(max.is_power_of_two());
    let mut rest = rows;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let n = max.min(1 << rest.len().ilog2());
        let (piece, after) = rest.split_at(n);
        rest = after;
        Some(piece)
    })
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

/// A count or index as SQLite holds it (i64), in the type we use.
fn int<T: TryFrom<i64>>(what: &str, v: i64) -> Result<T> {
    T::try_from(v).map_err(|_| StoreError::corrupt(what, format!("{v} is out of range")))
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
        Store::open_with(path, Synchronous::Normal).await
    }

    /// [`Store::open`] with the durability of its commits chosen
    /// (`coordinator --synchronous`).
    pub async fn open_with(path: &Path, synchronous: Synchronous) -> Result<Store> {
        let existing = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) > 0;
        if existing {
            check_header(path)?;
        }
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            // NORMAL in WAL mode: a committed transaction survives the
            // process being killed; a power cut may take the commits since
            // the last checkpoint (docs/RELIABILITY.md §2a). Decisions acted
            // on outside the database are synced regardless
            // (`Store::durably`).
            .synchronous(match synchronous {
                Synchronous::Normal => SqliteSynchronous::Normal,
                Synchronous::Full => SqliteSynchronous::Full,
            })
            .foreign_keys(true)
            // Space freed by deleting a run goes back to the filesystem
            // (`PRAGMA incremental_vacuum`); takes effect on a new file,
            // and on an earlier release's file at its one VACUUM below.
            .auto_vacuum(SqliteAutoVacuum::Incremental)
            .busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(
                options
                    .clone()
                    .thread_name(|id| format!("{READER_THREAD}-{id}")),
            )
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
        let latest: Option<i64> = sqlx::query_scalar(wall::LATEST_SQL)
            .fetch_one(&pool)
            .await?;
        let writer = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(options.thread_name(|_| WRITER_THREAD.to_string()))
            .await
            .map_err(|e| damaged(path, &e.to_string()))?;
        let store = Store {
            pool,
            writer,
            wall: std::sync::Arc::new(wall::Wall::starting_at(latest.unwrap_or(0))),
            synchronous,
        };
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
    /// With it, the transaction's span (`name`), to hold until the commit.
    pub(crate) async fn write(
        &self,
        name: &'static str,
    ) -> Result<(sqlx::Transaction<'static, sqlx::Sqlite>, tracing::Span)> {
        let span = transaction_span(name);
        let tx = self.writer.begin_with("BEGIN IMMEDIATE").await?;
        Ok((tx, span))
    }

    /// A connection for a transaction whose commit is synced to the disk
    /// before it returns (`synchronous = FULL` on it, for that transaction
    /// alone): for what a power cut must not undo once it is acted on or
    /// answered (a generation's close, a run's creation or change, a
    /// quarantine, a credential's change). The results' flushes, the bulk
    /// of the writes, run with the store's `synchronous` (NORMAL by
    /// default), which a power cut may roll back to the last synced commit
    /// (docs/RELIABILITY.md §2a). Begin the transaction with
    /// [`Durable::begin`], and give the connection back with
    /// [`Durable::done`] after the commit.
    /// The transaction's span (`name`) lasts as long as the connection.
    pub(crate) async fn durable(&self, name: &'static str) -> Result<Durable> {
        // The guard first: a caller dropped during the PRAGMA (a request
        // whose client went away) must not return a syncing connection.
        let span = transaction_span(name);
        let mut durable = Durable {
            _span: span,
            conn: Some(self.writer.acquire().await?),
            back: match self.synchronous {
                Synchronous::Normal => "PRAGMA synchronous = NORMAL",
                Synchronous::Full => "PRAGMA synchronous = FULL",
            },
        };
        if let Some(conn) = durable.conn.as_mut() {
            sqlx::query("PRAGMA synchronous = FULL")
                .execute(&mut **conn)
                .await?;
        }
        Ok(durable)
    }

    /// Runs `work` in a [`Store::durable`] transaction (`name`).
    pub(crate) async fn durably<T>(
        &self,
        name: &'static str,
        work: impl AsyncFnOnce(&mut sqlx::SqliteConnection) -> Result<T>,
    ) -> Result<T> {
        let mut d = self.durable(name).await?;
        let mut tx = d.begin().await?;
        let out = work(&mut tx).await?;
        tx.commit().await?;
        d.done().await;
        Ok(out)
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
            .execute(&self.writer)
            .instrument(crate::transaction_span("store verification_seed"))
            .await?;
        let value: String =
            sqlx::query_scalar("SELECT value FROM settings WHERE key = 'verification_seed'")
                .fetch_one(&self.pool)
                .await?;
        value
            .parse()
            .map_err(|e| StoreError::corrupt("settings.verification_seed", e))
    }

    /// The time to write as now, in milliseconds since the Unix epoch:
    /// the wall clock's, or the latest written if that is later.
    pub(crate) fn now_ms(&self) -> i64 {
        self.wall.now_ms()
    }

    /// A small write, to see whether the database can be written again.
    pub async fn probe_write(&self) -> Result<()> {
        sqlx::query(
            "INSERT INTO settings (key, value) VALUES ('probe', strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
             ON CONFLICT (key) DO UPDATE SET value = excluded.value",
        )
        .execute(&self.writer)
            .instrument(crate::transaction_span("store probe_write"))
        .await?;
        Ok(())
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

    pub async fn close(&self) {
        self.writer.close().await;
        self.pool.close().await;
    }
}

#[cfg(test)]
mod tests {
    use super::batches;

    #[test]
    fn batches_are_powers_of_two_longest_first_and_cover_every_row() {
        for len in 0..600 {
            let rows: Vec<usize> = (0..len).collect();
            let pieces: Vec<&[usize]> = batches(&rows, 128).collect();
            assert_eq!(pieces.concat(), rows, "{len}");
            assert!(
                pieces
                    .iter()
                    .all(|p| p.len().is_power_of_two() && p.len() <= 128)
            );
            assert!(pieces.windows(2).all(|w| w[0].len() >= w[1].len()));
        }
        // 1,000 rows: 512 + 256 + 128 + 64 + 32 + 8 with no cap; capped,
        // seven of 128 and then 64 + 32 + 8.
        let rows = vec![0u8; 1000];
        let lengths = |max| batches(&rows, max).map(<[u8]>::len).collect::<Vec<_>>();
        assert_eq!(lengths(1024), [512, 256, 128, 64, 32, 8]);
        assert_eq!(lengths(128), [128, 128, 128, 128, 128, 128, 128, 64, 32, 8]);
    }
}
