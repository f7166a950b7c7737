//! Experiments: what was asked for (its spec, as written), and which runs
//! are its, each with its arm.

use super::*;
use evolution::experiment::ExperimentSpec;

#[derive(Debug, Clone)]
pub struct ExperimentRow {
    pub id: ExperimentId,
    pub name: String,
    pub spec: ExperimentSpec,
    pub created_at: String,
    /// Its runs (stored so far: an experiment's runs are created one by
    /// one after it).
    pub runs: u64,
    /// Whether every run it plans was created (then a run deleted since is
    /// not created again).
    pub complete: bool,
    /// Its runs that finished.
    pub finished: u64,
}

#[derive(sqlx::FromRow)]
struct ExperimentRecord {
    id: ExperimentId,
    name: String,
    spec: String,
    created_at: String,
    runs: i64,
    complete: bool,
    finished: i64,
}

impl TryFrom<ExperimentRecord> for ExperimentRow {
    type Error = StoreError;

    fn try_from(r: ExperimentRecord) -> Result<ExperimentRow> {
        Ok(ExperimentRow {
            id: r.id,
            name: r.name,
            spec: decode("experiment spec", &r.spec)?,
            created_at: r.created_at,
            runs: r.runs.max(0) as u64,
            complete: r.complete,
            finished: r.finished.max(0) as u64,
        })
    }
}

macro_rules! experiment_select {
    () => {
        "SELECT e.id, e.name, e.spec, e.created_at, e.complete,
                (SELECT COUNT(*) FROM runs r WHERE r.experiment_id = e.id) AS runs,
                (SELECT COUNT(*) FROM runs r WHERE r.experiment_id = e.id AND r.status = 'finished') AS finished
         FROM experiments e"
    };
}

impl Store {
    /// Stores an experiment (its runs are created after it, each with
    /// [`Store::create_run`] naming it).
    pub async fn create_experiment(&self, spec: &ExperimentSpec) -> Result<ExperimentId> {
        Ok(sqlx::query_scalar(concat!(
            "INSERT INTO experiments (name, spec, created_at) VALUES (?, ?, ",
            crate::wall::stamp!(),
            ") RETURNING id"
        ))
        .bind(&spec.name)
        .bind(encode("experiment spec", spec)?)
        .bind(self.now_ms())
        .fetch_one(&self.writer)
        .instrument(crate::transaction_span("store create_experiment"))
        .await?)
    }

    /// Marks an experiment complete: every run it plans was created.
    pub async fn mark_experiment_complete(&self, id: ExperimentId) -> Result<()> {
        sqlx::query("UPDATE experiments SET complete = 1 WHERE id = ?")
            .bind(id)
            .execute(&self.writer)
            .instrument(crate::transaction_span("store mark_experiment_complete"))
            .await?;
        Ok(())
    }

    pub async fn experiment(&self, id: ExperimentId) -> Result<Option<ExperimentRow>> {
        let row: Option<ExperimentRecord> =
            sqlx::query_as(concat!(experiment_select!(), " WHERE e.id = ?"))
                .bind(id)
                .fetch_optional(&self.pool)
                .await?;
        row.map(ExperimentRow::try_from).transpose()
    }

    pub async fn experiment_named(&self, name: &str) -> Result<Option<ExperimentRow>> {
        let row: Option<ExperimentRecord> =
            sqlx::query_as(concat!(experiment_select!(), " WHERE e.name = ?"))
                .bind(name)
                .fetch_optional(&self.pool)
                .await?;
        row.map(ExperimentRow::try_from).transpose()
    }

    /// Every experiment, oldest first.
    pub async fn experiments(&self) -> Result<Vec<ExperimentRow>> {
        let rows: Vec<ExperimentRecord> =
            sqlx::query_as(concat!(experiment_select!(), " ORDER BY e.id"))
                .fetch_all(&self.pool)
                .await?;
        rows.into_iter().map(ExperimentRow::try_from).collect()
    }

    /// A page of the experiments, newest first.
    pub async fn experiments_page(&self, window: Window) -> Result<Paged<ExperimentRow>> {
        let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM experiments")
            .fetch_one(&self.pool)
            .await?;
        let (limit, offset) = window.sql();
        let rows: Vec<ExperimentRecord> = sqlx::query_as(concat!(
            experiment_select!(),
            " ORDER BY e.id DESC LIMIT ? OFFSET ?"
        ))
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.pool)
        .await?;
        let items = rows
            .into_iter()
            .map(ExperimentRow::try_from)
            .collect::<Result<_>>()?;
        Ok(Paged::new(items, total))
    }

    /// An experiment's runs, in the order they were created.
    pub async fn experiment_runs(&self, id: ExperimentId) -> Result<Vec<RunRow>> {
        let rows: Vec<RunRecord> = sqlx::query_as(concat!(
            "SELECT ",
            run_columns!(),
            " FROM runs WHERE experiment_id = ? ORDER BY id"
        ))
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(RunRow::try_from).collect()
    }

    /// Deletes an experiment that has no run left (the caller deletes them
    /// first, each with [`Store::delete_run`]). `false` if there was none,
    /// or it still has runs.
    pub async fn delete_experiment(&self, id: ExperimentId) -> Result<bool> {
        Ok(sqlx::query(
            "DELETE FROM experiments WHERE id = ?
               AND NOT EXISTS (SELECT 1 FROM runs WHERE experiment_id = ?)",
        )
        .bind(id)
        .bind(id)
        .execute(&self.writer)
        .instrument(crate::transaction_span("store delete_experiment"))
        .await?
        .rows_affected()
            > 0)
    }
}
