//! Runs: their configuration, status and deletion.

use super::*;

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

/// A row of `runs` as SQLite holds it.
#[derive(sqlx::FromRow)]
pub(crate) struct RunRecord {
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

impl Store {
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

    /// Deletes a run and everything stored of it, in one transaction, then
    /// the genomes nothing needs any more: those in no population, game,
    /// generation or exhibition of another run, not imported by a user,
    /// and no base another kept genome's body is compressed against. The
    /// space goes back to the filesystem (`PRAGMA incremental_vacuum`).
    /// `None` if there is no such run.
    pub async fn delete_run(&self, id: RunId) -> Result<Option<DeletedRun>> {
        let before = self.file_bytes().await?;
        let mut tx = self.write().await?;
        let games: i64 = sqlx::query_scalar(concat!(
            "SELECT COUNT(*) FROM games WHERE run_id = ? AND purpose = ",
            purpose!(tournament)
        ))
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
}
