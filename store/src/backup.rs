//! An online copy of the database (`coordinator backup FILE`): a consistent
//! snapshot taken while a coordinator goes on writing, checked, and made
//! durable before it is given its name.

use super::{Result, StoreError, check_header, damaged};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode};
use sqlx::{ConnectOptions, Connection};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What a backup wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Backup {
    /// The copy's size in bytes.
    pub bytes: u64,
    /// The runs in the copy.
    pub runs: u64,
}

/// The error of a backup that could not be made; the source is never
/// changed, and no file is left at `to`.
fn refused(to: &Path, why: impl std::fmt::Display) -> StoreError {
    StoreError::Backup(format!("cannot back up to {}: {why}", to.display()))
}

/// Copies the database at `from` to the new file `to`, while a coordinator
/// may be writing to it.
///
/// SQLite's `VACUUM INTO` reads one snapshot (a read transaction: in WAL
/// mode it holds no writer up) and writes it into a file of its own. The
/// copy is written beside `to` under a temporary name, checked with
/// `PRAGMA integrity_check`, synced, and only then renamed to `to` (and the
/// directory synced): a crash or a power cut during a backup leaves either
/// no file at `to` or a whole, checked one. `to` must not exist.
pub async fn backup(from: &Path, to: &Path) -> Result<Backup> {
    match std::fs::metadata(from) {
        Ok(m) if m.len() > 0 => check_header(from)?,
        Ok(_) => return Err(damaged(from, "it is empty")),
        Err(e) => {
            return Err(StoreError::Backup(format!(
                "cannot back up {}: {e}",
                from.display()
            )));
        }
    }
    if to.exists() {
        return Err(refused(to, "it exists (a backup never overwrites a file)"));
    }
    let dir = match to.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(refused(to, format!("{} is not a directory", dir.display())));
    }
    let name = to
        .file_name()
        .ok_or_else(|| refused(to, "it names no file"))?
        .to_string_lossy()
        .into_owned();
    let partial = dir.join(format!(".{name}.partial"));
    let _ = std::fs::remove_file(&partial);
    let made = copy(from, &partial).await;
    let made = match made {
        Ok(()) => check_and_sync(&partial, &dir, to).await,
        Err(e) => Err(e),
    };
    if made.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    made
}

/// `VACUUM INTO` from a connection of its own on `from` (WAL mode, as the
/// coordinator keeps it; no migration, no write to `from`).
async fn copy(from: &Path, partial: &Path) -> Result<()> {
    let mut source = SqliteConnectOptions::new()
        .filename(from)
        .create_if_missing(false)
        .journal_mode(SqliteJournalMode::Wal)
        .busy_timeout(Duration::from_secs(10))
        .connect()
        .await
        .map_err(|e| damaged(from, &e.to_string()))?;
    let into = partial
        .to_str()
        .ok_or_else(|| refused(partial, "the path is not UTF-8"))?;
    let done = sqlx::query("VACUUM INTO ?")
        .bind(into)
        .execute(&mut source)
        .await;
    source.close().await.ok();
    done.map_err(|e| refused(partial, e))?;
    Ok(())
}

/// Checks the copy whole, syncs it and gives it its name.
async fn check_and_sync(partial: &Path, dir: &Path, to: &Path) -> Result<Backup> {
    let mut copy = SqliteConnectOptions::new()
        .filename(partial)
        .read_only(true)
        .connect()
        .await
        .map_err(|e| refused(to, format!("the copy does not open: {e}")))?;
    let problems: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_all(&mut copy)
        .await
        .map_err(|e| refused(to, format!("the copy does not read back: {e}")))?;
    let runs: i64 = if problems == ["ok"] {
        sqlx::query_scalar("SELECT COUNT(*) FROM runs")
            .fetch_one(&mut copy)
            .await
            .map_err(|e| refused(to, format!("the copy has no runs table: {e}")))?
    } else {
        0
    };
    copy.close().await.ok();
    if problems != ["ok"] {
        return Err(refused(
            to,
            format!(
                "the copy failed its integrity check: {}",
                problems.join("; ")
            ),
        ));
    }
    let io = |what: &str, e: std::io::Error| refused(to, format!("{what}: {e}"));
    let file = std::fs::File::open(partial).map_err(|e| io("reopening the copy", e))?;
    file.sync_all().map_err(|e| io("syncing the copy", e))?;
    let bytes = file
        .metadata()
        .map_err(|e| io("reading the copy", e))?
        .len();
    drop(file);
    // A file that appeared at `to` meanwhile is not replaced: hard-link
    // the copy to its name (fails if it exists), then drop the temporary.
    std::fs::hard_link(partial, to).map_err(|e| io("naming the copy", e))?;
    std::fs::remove_file(partial).map_err(|e| io("removing the temporary copy", e))?;
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| io("syncing the directory", e))?;
    Ok(Backup {
        bytes,
        runs: runs.max(0) as u64,
    })
}
