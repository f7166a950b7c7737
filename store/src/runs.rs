//! Runs: their configuration, status and deletion.

use super::*;
use crate::wall::stamp;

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
    /// The configuration the run runs: as it was created, with its
    /// `generations` raised by an extension, if it had one.
    pub config: RunConfig,
    /// The `generations` it was created with, when an extension raised it.
    pub extended_from: Option<u32>,
    pub status: RunStatus,
    pub generations_done: u32,
    pub error: Option<String>,
    pub tags: Vec<String>,
    /// Markdown, as the user wrote it.
    pub note: String,
    /// The experiment it is a run of, with its arm (`key=value,…`; empty
    /// without a sweep).
    pub experiment: Option<(ExperimentId, String)>,
    /// The run and generation it was forked from (its history before that
    /// generation is that run's, inherited).
    pub forked_from: Option<(RunId, u32)>,
    pub created_at: String,
    pub updated_at: String,
}

impl RunRow {
    /// The configuration as the run was created (before any extension).
    pub fn created_config(&self) -> RunConfig {
        let mut config = self.config.clone();
        if let Some(planned) = self.extended_from {
            config.generations = planned;
        }
        config
    }
}

/// Which runs a list holds, and in which order.
#[derive(Debug, Clone, Default)]
pub struct RunFilter {
    pub status: Option<RunStatus>,
    /// Runs carrying this tag.
    pub tag: Option<String>,
    /// Runs whose name contains this (ASCII case ignored).
    pub name: Option<String>,
    /// Runs whose configuration (as created) holds these values: an SQLite
    /// JSON path (`$.game.engine`) and the JSON scalar there.
    pub config: Vec<(String, serde_json::Value)>,
    /// Oldest first (the default is newest first).
    pub oldest_first: bool,
}

/// Where a running run stands, for its gauges: generations done, the
/// latest generation's best and mean fitness, and the latest absolute
/// fitness (each `None` until there is one).
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct RunProgress {
    pub id: RunId,
    #[sqlx(try_from = "i64")]
    pub generations_done: u32,
    pub best: Option<f64>,
    pub mean: Option<f64>,
    pub win_rate: Option<f64>,
}

/// What extending a run changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Extended {
    /// A finished run's last generation, opened again to be closed as a
    /// generation that has successors.
    pub reopened: Option<u32>,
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
    tags: String,
    note: String,
    extended_to: Option<i64>,
    experiment_id: Option<ExperimentId>,
    arm: Option<String>,
    forked_from: Option<RunId>,
    forked_at: Option<i64>,
    created_at: String,
    updated_at: String,
}

impl TryFrom<RunRecord> for RunRow {
    type Error = StoreError;

    fn try_from(r: RunRecord) -> Result<RunRow> {
        let mut config: RunConfig = decode("run configuration", &r.config)?;
        let extended_from = match r.extended_to {
            Some(to) => Some(std::mem::replace(
                &mut config.generations,
                int("runs.extended_to", to)?,
            )),
            None => None,
        };
        Ok(RunRow {
            id: r.id,
            name: r.name,
            config,
            extended_from,
            status: RunStatus::parse(&r.status)?,
            generations_done: int("runs.generations_done", r.generations_done)?,
            error: r.error,
            tags: decode("run tags", &r.tags)?,
            note: r.note,
            experiment: r.experiment_id.map(|e| (e, r.arm.unwrap_or_default())),
            forked_from: match (r.forked_from, r.forked_at) {
                (Some(run), Some(g)) => Some((run, int("runs.forked_at", g)?)),
                _ => None,
            },
            created_at: r.created_at,
            updated_at: r.updated_at,
        })
    }
}

impl Store {
    /// Creates a run with its generation 0 and that generation's games; a
    /// run of an experiment with its arm.
    pub async fn create_run(
        &self,
        config: &RunConfig,
        population: &NewPopulation<'_>,
        games: &[GameRow],
        experiment: Option<(ExperimentId, &str)>,
    ) -> Result<RunId> {
        let mut durable = self.durable("store create_run").await?;
        let mut tx = durable.begin().await?;
        let id: RunId = sqlx::query_scalar(concat!(
            "INSERT INTO runs (name, config, status, experiment_id, arm, created_at, updated_at)
                 VALUES (?1, ?2, 'running', ?3, ?4, ",
            stamp!(5),
            ", ",
            stamp!(5),
            ") RETURNING id"
        ))
        .bind(&config.name)
        .bind(encode("run configuration", config)?)
        .bind(experiment.map(|(e, _)| e))
        .bind(experiment.map(|(_, arm)| arm))
        .bind(self.now_ms())
        .fetch_one(&mut *tx)
        .await?;
        insert_population(&mut tx, id, 0, population).await?;
        insert_games(&mut tx, id, 0, games).await?;
        tx.commit().await?;
        durable.done().await;
        Ok(id)
    }

    /// Every run, oldest first.
    pub async fn runs(&self) -> Result<Vec<RunRow>> {
        let rows: Vec<RunRecord> =
            sqlx::query_as(concat!("SELECT ", run_columns!(), " FROM runs ORDER BY id"))
                .fetch_all(&self.pool)
                .await?;
        rows.into_iter().map(RunRow::try_from).collect()
    }

    /// A page of the runs `filter` selects, in its order.
    pub async fn runs_page(&self, filter: &RunFilter, window: Window) -> Result<Paged<RunRow>> {
        fn conditions(q: &mut sqlx::QueryBuilder<sqlx::Sqlite>, f: &RunFilter) {
            q.push(" WHERE 1 = 1");
            if let Some(status) = f.status {
                q.push(" AND status = ").push_bind(status.as_str());
            }
            if let Some(tag) = &f.tag {
                q.push(" AND EXISTS (SELECT 1 FROM json_each(runs.tags) t WHERE t.value = ")
                    .push_bind(tag)
                    .push(")");
            }
            if let Some(name) = &f.name {
                q.push(" AND instr(lower(name), lower(")
                    .push_bind(name)
                    .push(")) > 0");
            }
            for (path, value) in &f.config {
                // A JSON scalar read back by SQLite is the SQL value it
                // stores for the same field: 60 is 60, "fig6" 'fig6',
                // true 1.
                q.push(" AND json_extract(config, ")
                    .push_bind(path)
                    .push(") IS json_extract(")
                    .push_bind(value.to_string())
                    .push(", '$')");
            }
        }
        let mut count = sqlx::QueryBuilder::new("SELECT COUNT(*) FROM runs");
        conditions(&mut count, filter);
        let total: i64 = count.build_query_scalar().fetch_one(&self.pool).await?;
        let mut q = sqlx::QueryBuilder::new(concat!("SELECT ", run_columns!(), " FROM runs"));
        conditions(&mut q, filter);
        let (limit, offset) = window.sql();
        q.push(if filter.oldest_first {
            " ORDER BY id"
        } else {
            " ORDER BY id DESC"
        })
        .push(" LIMIT ")
        .push_bind(limit)
        .push(" OFFSET ")
        .push_bind(offset);
        let rows: Vec<RunRecord> = q.build_query_as().fetch_all(&self.pool).await?;
        let items = rows
            .into_iter()
            .map(RunRow::try_from)
            .collect::<Result<_>>()?;
        Ok(Paged::new(items, total))
    }

    /// Where each running run stands (one query, one row a running run:
    /// `/metrics` reads it at every scrape).
    pub async fn progress_of_running(&self) -> Result<Vec<RunProgress>> {
        Ok(sqlx::query_as(
            "SELECT r.id, r.generations_done, g.best, g.mean,
                    (SELECT a.win_rate FROM absolute_fitness a WHERE a.run_id = r.id
                     ORDER BY a.generation DESC LIMIT 1) AS win_rate
             FROM runs r
             LEFT JOIN generations g ON g.run_id = r.id AND g.generation = r.generations_done - 1
             WHERE r.status = 'running' ORDER BY r.id",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// Creates a fork of run `source` at `generation`: a run of `config`
    /// whose generations before `generation` (statistics, champions,
    /// absolute fitness) are copied from the source, and whose generation
    /// `generation` is the source's population of it with `games` to play.
    /// One transaction.
    pub async fn fork_run(
        &self,
        source: RunId,
        generation: u32,
        config: &RunConfig,
        games: &[GameRow],
    ) -> Result<RunId> {
        let mut durable = self.durable("store fork_run").await?;
        let mut tx = durable.begin().await?;
        let id: RunId = sqlx::query_scalar(concat!(
            "INSERT INTO runs (name, config, status, generations_done, forked_from, forked_at, created_at, updated_at)
             VALUES (?1, ?2, 'running', ?3, ?4, ?3, ",
            stamp!(5),
            ", ",
            stamp!(5),
            ") RETURNING id"
        ))
        .bind(&config.name)
        .bind(encode("run configuration", config)?)
        .bind(generation)
        .bind(source)
        .bind(self.now_ms())
        .fetch_one(&mut *tx)
        .await?;
        for sql in [
            "INSERT INTO generations (run_id, generation, best, mean, poorest, wins, positive, champion, duration_ms, finished_at)
             SELECT ?1, generation, best, mean, poorest, wins, positive, champion, duration_ms, finished_at
             FROM generations WHERE run_id = ?2 AND generation < ?3",
            "INSERT INTO absolute_fitness (run_id, generation, games, wins, losses, draws, win_rate, ci_low, ci_high)
             SELECT ?1, generation, games, wins, losses, draws, win_rate, ci_low, ci_high
             FROM absolute_fitness WHERE run_id = ?2 AND generation < ?3",
            "INSERT INTO population (run_id, generation, slot, genome, fitness)
             SELECT ?1, generation, slot, genome, NULL FROM population WHERE run_id = ?2 AND generation = ?3",
        ] {
            sqlx::query(sql)
                .bind(id)
                .bind(source)
                .bind(generation)
                .execute(&mut *tx)
                .await?;
        }
        insert_games(&mut tx, id, generation, games).await?;
        tx.commit().await?;
        durable.done().await;
        Ok(id)
    }

    /// Sets a run's tags and note (each when given). `false` if there is
    /// no such run.
    pub async fn annotate_run(
        &self,
        id: RunId,
        tags: Option<&[String]>,
        note: Option<&str>,
    ) -> Result<bool> {
        let tags = tags.map(|t| encode("run tags", t)).transpose()?;
        self.durably("store annotate_run", async |tx| {
            // Read once the write lock is held: no later time is then in.
            let now = self.now_ms();
            Ok(sqlx::query(concat!(
                "UPDATE runs SET tags = COALESCE(?, tags), note = COALESCE(?, note), updated_at = ",
                stamp!(),
                " WHERE id = ?"
            ))
            .bind(tags)
            .bind(note)
            .bind(now)
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected()
                > 0)
        })
        .await
    }

    /// Raises run `id`'s planned length to `generations` (the caller checks
    /// that it is longer, and that the run is not failed). A finished run's
    /// last generation is opened again as a rollback to it would: its
    /// statistics, fitness, exhibitions and absolute fitness go, its
    /// tournament games and their results stay, and the run is running
    /// again, at that generation, to close it as one with successors. One
    /// transaction.
    pub async fn extend_run(&self, id: RunId, generations: u32) -> Result<Extended> {
        let mut durable = self.durable("store extend_run").await?;
        let mut tx = durable.begin().await?;
        let (status, done): (String, i64) =
            sqlx::query_as("SELECT status, generations_done FROM runs WHERE id = ?")
                .bind(id)
                .fetch_one(&mut *tx)
                .await?;
        let reopened = match RunStatus::parse(&status)? {
            RunStatus::Finished => {
                let last: u32 = int("runs.generations_done", done - 1)?;
                for sql in [
                    "DELETE FROM absolute_fitness WHERE run_id = ?1 AND generation >= ?2",
                    // Its evaluation goes with its finish (the games, below,
                    // are at the last generation).
                    "DELETE FROM evaluations WHERE run_id = ?1",
                    concat!(
                        "DELETE FROM violations WHERE game_id IN
                         (SELECT id FROM games WHERE run_id = ?1 AND generation = ?2 AND purpose <> ",
                        purpose!(tournament),
                        ")"
                    ),
                    concat!(
                        "DELETE FROM games WHERE run_id = ?1 AND generation = ?2 AND purpose <> ",
                        purpose!(tournament)
                    ),
                    "UPDATE population SET fitness = NULL WHERE run_id = ?1 AND generation = ?2",
                    "DELETE FROM generations WHERE run_id = ?1 AND generation >= ?2",
                    "UPDATE runs SET generations_done = ?2, status = 'running' WHERE id = ?1",
                ] {
                    sqlx::query(sql)
                        .bind(id)
                        .bind(last)
                        .execute(&mut *tx)
                        .await?;
                }
                Some(last)
            }
            _ => None,
        };
        sqlx::query(concat!(
            "UPDATE runs SET extended_to = ?, updated_at = ",
            stamp!(),
            " WHERE id = ?"
        ))
        .bind(generations)
        .bind(self.now_ms())
        .bind(id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        durable.done().await;
        Ok(Extended { reopened })
    }

    pub async fn run(&self, id: RunId) -> Result<Option<RunRow>> {
        let row: Option<RunRecord> = sqlx::query_as(concat!(
            "SELECT ",
            run_columns!(),
            " FROM runs WHERE id = ?"
        ))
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
        self.durably("store set_status", async |tx| {
            let now = self.now_ms();
            sqlx::query(concat!(
                "UPDATE runs SET status = ?, error = ?, updated_at = ",
                stamp!(),
                " WHERE id = ?"
            ))
            .bind(status.as_str())
            .bind(error)
            .bind(now)
            .bind(id)
            .execute(&mut *tx)
            .await?;
            Ok(())
        })
        .await
    }

    /// Deletes a run and everything stored of it, in one transaction, then
    /// the genomes nothing needs any more: those in no population, game,
    /// generation or exhibition of another run, not imported by a user,
    /// and no base another kept genome's body is compressed against. The
    /// space goes back to the filesystem (`PRAGMA incremental_vacuum`).
    /// `None` if there is no such run.
    pub async fn delete_run(&self, id: RunId) -> Result<Option<DeletedRun>> {
        let before = self.file_bytes().await?;
        let mut durable = self.durable("store delete_run").await?;
        let mut tx = durable.begin().await?;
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
            "DELETE FROM evaluations WHERE run_id = ?1",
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
            durable.done().await;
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
        durable.done().await;
        sqlx::query("PRAGMA incremental_vacuum")
            .execute(&self.writer)
            .instrument(crate::transaction_span("store delete_run"))
            .await?;
        // The freed pages leave the file at a checkpoint; a passive one
        // now (it waits for no reader).
        sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
            .execute(&self.writer)
            .instrument(crate::transaction_span("store delete_run"))
            .await?;
        let after = self.file_bytes().await?;
        Ok(Some(DeletedRun {
            games: games as u64,
            genomes,
            bytes_freed: (before - after).max(0) as u64,
        }))
    }
}
