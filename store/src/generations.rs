//! Generations: a generation's close (fitness, statistics, the next
//! population and its games, in one transaction) and what was recorded of it.

use super::*;
use crate::wall::stamp;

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
    pub champion: GenomeId,
    pub duration_ms: i64,
    pub finished_at: String,
}

/// A generation's statistics as a chart draws them (no champion, no times:
/// the columns of the primary key's range alone).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, sqlx::FromRow)]
pub struct PointRow {
    #[sqlx(try_from = "i64")]
    pub generation: u32,
    pub best: f64,
    pub mean: f64,
    pub poorest: f64,
    #[sqlx(try_from = "i64")]
    pub wins: u32,
    #[sqlx(try_from = "i64")]
    pub positive: u32,
}

/// A run's statistics for a chart ([`Store::generation_points`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    /// At most the number asked for: where the generations in range were
    /// more, each bucket of `bucket` consecutive ones is one point at its
    /// first generation, with its highest best, its mean of means, its
    /// lowest poorest and its most wins and positive.
    pub points: Vec<PointRow>,
    /// Generations each point stands for (1: none thinned).
    pub bucket: u32,
    /// The last generation in range, if any (a thinned series' last point
    /// stands at its bucket's first).
    pub last: Option<u32>,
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

impl Store {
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
        verified: &[GameId],
    ) -> Result<StoredResults> {
        let replays = compress_replays(results).await?;
        let GenerationClose {
            fitness,
            stats,
            champion,
            duration_ms,
            exhibitions,
        } = *close;
        let mut durable = self.durable("store generation").await?;
        let mut tx = durable.begin().await?;
        insert_exhibitions(&mut tx, run, generation, exhibitions).await?;
        let mut q = sqlx::QueryBuilder::new("WITH f (slot, fitness) AS (");
        q.push_values(fitness.iter().enumerate(), |mut b, (slot, f)| {
            b.push_bind(slot as i64).push_bind(*f);
        });
        // A join (each slot's row found by its key), not a subquery per
        // row (which scans the list for every member: quadratic in P).
        q.push(") UPDATE population SET fitness = f.fitness FROM f WHERE population.run_id = ")
            .push_bind(run)
            .push(" AND population.generation = ")
            .push_bind(generation)
            .push(" AND population.slot = f.slot");
        q.build().execute(&mut *tx).await?;
        let now = self.now_ms();
        sqlx::query(concat!(
            "INSERT INTO generations (run_id, generation, best, mean, poorest, wins, positive, champion, duration_ms, finished_at)
             VALUES (?, ?, ?, ?, ?, ?, ?, (SELECT id FROM genomes WHERE hash = ?), ?, ",
            stamp!(),
            ")"
        ))
        .bind(run)
        .bind(generation)
        .bind(stats.best)
        .bind(stats.mean)
        .bind(stats.poorest)
        .bind(stats.wins)
        .bind(stats.positive)
        .bind(champion)
        .bind(duration_ms)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        match next {
            Some((population, games)) => {
                insert_population(&mut tx, run, generation + 1, population).await?;
                insert_games(&mut tx, run, generation + 1, games).await?;
                sqlx::query(concat!(
                    "UPDATE runs SET generations_done = ?, updated_at = ",
                    stamp!(),
                    " WHERE id = ?"
                ))
                .bind(generation + 1)
                .bind(now)
                .bind(run)
                .execute(&mut *tx)
                .await?;
            }
            None => {
                sqlx::query(concat!(
                    "UPDATE runs SET generations_done = ?, status = 'finished', updated_at = ",
                    stamp!(),
                    " WHERE id = ?"
                ))
                .bind(generation + 1)
                .bind(now)
                .bind(run)
                .execute(&mut *tx)
                .await?;
            }
        }
        // Last: some may be for the next generation's games, or this
        // generation's exhibitions, stored above.
        let stored = store_results(&mut tx, results, verified, &replays, now).await?;
        if stored.count != results.len() as u64 {
            tracing::error!(
                results = results.len(),
                stored = stored.count,
                "some accepted results found their game already decided"
            );
        }
        tx.commit().await?;
        durable.done().await;
        Ok(stored)
    }

    pub async fn generations(&self, run: RunId) -> Result<Vec<GenerationRow>> {
        Ok(sqlx::query_as(
            "SELECT s.generation, s.best, s.mean, s.poorest, s.wins, s.positive,
                    c.hash AS champion, s.duration_ms, s.finished_at
             FROM generations s JOIN genomes c ON c.id = s.champion
             WHERE s.run_id = ? ORDER BY s.generation",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?)
    }

    /// The statistics of run `run`'s generations `from..=to` for a chart,
    /// thinned in SQL to at most `most` points (0: all), so a chart of a
    /// long run reads a few hundred rows, not every one.
    pub async fn generation_points(
        &self,
        run: RunId,
        from: u32,
        to: u32,
        most: u32,
    ) -> Result<Points> {
        // One read transaction: its count and its rows are of one snapshot,
        // though a generation may close between them.
        let mut tx = self.pool.begin().await?;
        let (count, first, last): (i64, Option<i64>, Option<i64>) = sqlx::query_as(
            "SELECT COUNT(*), MIN(generation), MAX(generation) FROM generations
             WHERE run_id = ? AND generation BETWEEN ? AND ?",
        )
        .bind(run)
        .bind(from)
        .bind(to)
        .fetch_one(&mut *tx)
        .await?;
        let generation = |g: i64| {
            u32::try_from(g).map_err(|_| {
                StoreError::corrupt("a generation number", format!("{g} is out of range"))
            })
        };
        let last = last.map(generation).transpose()?;
        let first = first.map(generation).transpose()?.unwrap_or(from);
        let count = u32::try_from(count).unwrap_or(u32::MAX);
        let bucket = if most == 0 {
            1
        } else {
            count.div_ceil(most).max(1)
        };
        let points = if bucket == 1 {
            sqlx::query_as(
                "SELECT generation, best, mean, poorest, wins, positive FROM generations
                 WHERE run_id = ? AND generation BETWEEN ? AND ? ORDER BY generation",
            )
            .bind(run)
            .bind(from)
            .bind(to)
            .fetch_all(&mut *tx)
            .await?
        } else {
            // Buckets of consecutive generations from the first in range: a
            // run's generations have no gaps (a rollback deletes every
            // later one), so these are the charts' buckets by position.
            // (A window function numbering the rows took three times as
            // long on 20,000 of them.)
            sqlx::query_as(
                "SELECT MIN(generation) AS generation, MAX(best) AS best, AVG(mean) AS mean,
                        MIN(poorest) AS poorest, MAX(wins) AS wins, MAX(positive) AS positive
                 FROM generations
                 WHERE run_id = ? AND generation BETWEEN ? AND ?
                 GROUP BY (generation - ?) / ? ORDER BY 1",
            )
            .bind(run)
            .bind(first)
            .bind(to)
            .bind(first)
            .bind(bucket)
            .fetch_all(&mut *tx)
            .await?
        };
        tx.commit().await?;
        Ok(Points {
            points,
            bucket,
            last,
        })
    }

    /// The latest finished generation of a run, if one has finished.
    pub async fn latest_generation(&self, run: RunId) -> Result<Option<GenerationRow>> {
        Ok(sqlx::query_as(
            "SELECT s.generation, s.best, s.mean, s.poorest, s.wins, s.positive,
                    c.hash AS champion, s.duration_ms, s.finished_at
             FROM generations s JOIN genomes c ON c.id = s.champion
             WHERE s.run_id = ? ORDER BY s.generation DESC LIMIT 1",
        )
        .bind(run)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// A page of a run's generations, oldest first.
    pub async fn generations_page(
        &self,
        run: RunId,
        window: Window,
    ) -> Result<Paged<GenerationRow>> {
        let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM generations WHERE run_id = ?")
            .bind(run)
            .fetch_one(&self.pool)
            .await?;
        let (limit, offset) = window.sql();
        let items = sqlx::query_as(
            "SELECT s.generation, s.best, s.mean, s.poorest, s.wins, s.positive,
                    c.hash AS champion, s.duration_ms, s.finished_at
             FROM generations s JOIN genomes c ON c.id = s.champion
             WHERE s.run_id = ? ORDER BY s.generation LIMIT ? OFFSET ?",
        )
        .bind(run)
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.pool)
        .await?;
        Ok(Paged::new(items, total))
    }

    /// One generation's statistics (one row, not the whole history: the
    /// driver asks for the ancestor at every close).
    pub async fn generation(&self, run: RunId, generation: u32) -> Result<Option<GenerationRow>> {
        Ok(sqlx::query_as(
            "SELECT s.generation, s.best, s.mean, s.poorest, s.wins, s.positive,
                    c.hash AS champion, s.duration_ms, s.finished_at
             FROM generations s JOIN genomes c ON c.id = s.champion
             WHERE s.run_id = ? AND s.generation = ?",
        )
        .bind(run)
        .bind(generation)
        .fetch_optional(&self.pool)
        .await?)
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
}
