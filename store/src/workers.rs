//! Workers: who joined, who was quarantined, and the rollback of what a
//! quarantined worker reported.

use super::*;
use crate::wall::stamp;
use dispatch::referee::Rollback;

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

/// What discarding a quarantined worker's results changed in one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Discarded {
    pub run: RunId,
    /// Tournament results discarded (to be played again).
    pub results: u64,
    /// When closed generations held some of them, where the run went back
    /// to (`dispatch::referee::rollback` decides).
    pub rollback: Option<Rollback>,
    /// Forks (and their forks) that inherited a generation the rollback
    /// plays again: their history rested on the worker's word, and they
    /// are failed (a fork has no games of its inherited generations to
    /// play again).
    pub failed_forks: Vec<RunId>,
}

impl Store {
    /// Stores a worker that joined (or, known, that it was seen again);
    /// `audited`: whether a run's audit checks its results (not a local
    /// worker's, nor one of the operator's own: docs/RELIABILITY.md §3a).
    pub async fn upsert_worker(
        &self,
        id: &WorkerId,
        name: &str,
        threads: u32,
        audited: bool,
    ) -> Result<()> {
        sqlx::query(concat!(
            "INSERT INTO workers (id, name, threads, joined_at, last_seen, audited) VALUES (?1, ?2, ?3, ",
            stamp!(4),
            ", ",
            stamp!(4),
            ", ?5) ON CONFLICT (id) DO UPDATE SET last_seen = excluded.last_seen"
        ))
        .bind(id)
        .bind(name)
        .bind(threads)
        .bind(self.now_ms())
        .bind(audited)
        .execute(&self.writer)
            .instrument(crate::transaction_span("store upsert_worker"))
        .await?;
        Ok(())
    }

    /// Every worker that ever joined, most recent first.
    pub async fn workers(&self) -> Result<Vec<WorkerRow>> {
        self.select_workers(Window::ALL).await
    }

    /// A page of the workers that ever joined, most recent first.
    pub async fn workers_page(&self, window: Window) -> Result<Paged<WorkerRow>> {
        let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM workers")
            .fetch_one(&self.pool)
            .await?;
        let items = self.select_workers(window).await?;
        Ok(Paged::new(items, total))
    }

    async fn select_workers(&self, window: Window) -> Result<Vec<WorkerRow>> {
        let (limit, offset) = window.sql();
        Ok(sqlx::query_as(
            "SELECT id, name, threads, joined_at, last_seen, games, quarantined_at, quarantine_reason
             FROM workers ORDER BY joined_at DESC, id LIMIT ? OFFSET ?",
        )
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Marks a worker quarantined (kept across restarts).
    pub async fn quarantine_worker(&self, id: &WorkerId, reason: &str) -> Result<()> {
        let (mut tx, _span) = self.write("store quarantine_worker").await?;
        self.quarantine_in(&mut tx, id, reason).await?;
        tx.commit().await?;
        Ok(())
    }

    async fn quarantine_in(
        &self,
        tx: &mut sqlx::SqliteConnection,
        id: &WorkerId,
        reason: &str,
    ) -> Result<()> {
        // Trust its identity earned goes with it: cleared, it starts
        // untrusted.
        sqlx::query(
            "DELETE FROM trusted_identities WHERE name = (SELECT name FROM workers WHERE id = ?)",
        )
        .bind(id)
        .execute(&mut *tx)
        .await?;
        sqlx::query(concat!(
            "UPDATE workers SET quarantined_at = ",
            stamp!(),
            ", quarantine_reason = ? WHERE id = ? AND quarantined_at IS NULL"
        ))
        .bind(self.now_ms())
        .bind(reason)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        Ok(())
    }

    /// Quarantines `worker` and discards what rests on its word alone
    /// ([`Store::discard_worker`]), in one transaction that is on the disk
    /// before this returns: a power cut after it cannot undo the decision
    /// (and let the liar's results back in), whatever `synchronous` the
    /// store's other writes run with (docs/RELIABILITY.md §2a).
    pub async fn quarantine_and_discard(
        &self,
        worker: &WorkerId,
        reason: &str,
    ) -> Result<Vec<Discarded>> {
        self.durably("store quarantine_and_discard", async |tx| {
            self.quarantine_in(tx, worker, reason).await?;
            self.discard_in(tx, worker, reason).await
        })
        .await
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
        let (mut tx, _span) = self.write("store discard_worker").await?;
        let out = self.discard_in(&mut tx, worker, reason).await?;
        tx.commit().await?;
        Ok(out)
    }

    async fn discard_in(
        &self,
        tx: &mut sqlx::SqliteConnection,
        worker: &WorkerId,
        reason: &str,
    ) -> Result<Vec<Discarded>> {
        #[derive(sqlx::FromRow)]
        struct Reported {
            run_id: RunId,
            /// The first generation the worker's unverified results are in.
            first: u32,
            generations_done: u32,
        }
        let runs: Vec<Reported> = sqlx::query_as(concat!(
            "SELECT g.run_id, MIN(g.generation) AS first, r.generations_done
             FROM games g JOIN runs r ON r.id = g.run_id
             WHERE g.worker = ? AND g.verified = 0 AND g.winner IS NOT NULL
               AND g.purpose = ",
            purpose!(tournament),
            " GROUP BY g.run_id ORDER BY g.run_id"
        ))
        .bind(worker)
        .fetch_all(&mut *tx)
        .await?;
        let mut out = Vec::new();
        for Reported {
            run_id: run,
            first,
            generations_done: done,
        } in runs
        {
            let rollback = dispatch::referee::rollback(first, done);
            let mut failed_forks = Vec::new();
            if let Some(Rollback { from, to }) = rollback {
                for sql in [
                    // The tournaments after generation `first`, and every
                    // exhibition from it on (planned at its close).
                    "DELETE FROM absolute_fitness WHERE run_id = ?1 AND generation >= ?2",
                    // A finished run's evaluation (its games are exhibitions
                    // of its last generation, deleted below): of a champion
                    // that may change.
                    "DELETE FROM evaluations WHERE run_id = ?1",
                    concat!(
                        "DELETE FROM violations WHERE game_id IN
                         (SELECT id FROM games WHERE run_id = ?1 AND (generation > ?2
                             OR (generation = ?2 AND purpose <> ",
                        purpose!(tournament),
                        ")))"
                    ),
                    concat!(
                        "DELETE FROM games WHERE run_id = ?1 AND (generation > ?2
                         OR (generation = ?2 AND purpose <> ",
                        purpose!(tournament),
                        "))"
                    ),
                    "DELETE FROM population WHERE run_id = ?1 AND generation > ?2",
                    "UPDATE population SET fitness = NULL WHERE run_id = ?1 AND generation = ?2",
                    "DELETE FROM generations WHERE run_id = ?1 AND generation >= ?2",
                ] {
                    sqlx::query(sql)
                        .bind(run)
                        .bind(to)
                        .execute(&mut *tx)
                        .await?;
                }
                let now = self.now_ms();
                sqlx::query(concat!(
                    "UPDATE runs SET generations_done = ?2,
                         status = CASE status WHEN 'finished' THEN 'running' ELSE status END,
                         updated_at = ",
                    stamp!(3),
                    " WHERE id = ?1"
                ))
                .bind(run)
                .bind(to)
                .bind(now)
                .execute(&mut *tx)
                .await?;
                failed_forks = sqlx::query_scalar(concat!(
                    "WITH RECURSIVE f (id) AS (
                         SELECT id FROM runs WHERE forked_from = ?1 AND forked_at > ?2
                         UNION SELECT r.id FROM runs r JOIN f ON r.forked_from = f.id)
                     UPDATE runs SET status = 'failed',
                         error = 'its inherited history rested on the results of a quarantined worker (run '
                             || ?1 || ' went back to generation ' || ?2 || '); fork it again',
                         updated_at = ",
                    stamp!(3),
                    " WHERE id IN (SELECT id FROM f) AND status <> 'failed'
                     RETURNING id"
                ))
                .bind(run)
                .bind(to)
                .bind(now)
                .fetch_all(&mut *tx)
                .await?;
                sqlx::query(concat!(
                    "INSERT INTO rollbacks (run_id, from_generation, to_generation, worker, reason, at)
                     VALUES (?, ?, ?, ?, ?, ",
                    stamp!(),
                    ")"
                ))
                .bind(run)
                .bind(from)
                .bind(to)
                .bind(worker)
                .bind(reason)
                .bind(now)
                .execute(&mut *tx)
                .await?;
            }
            let results = sqlx::query(concat!(
                "UPDATE games SET ",
                outcome_columns!(cleared),
                ", worker = NULL, finished_ms = NULL
                 WHERE run_id = ? AND worker = ? AND verified = 0 AND winner IS NOT NULL
                   AND purpose = ",
                purpose!(tournament)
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
                failed_forks,
            });
        }
        sqlx::query(concat!(
            "DELETE FROM absolute_fitness WHERE EXISTS (
                 SELECT 1 FROM games e WHERE e.worker = ? AND e.purpose = ",
            purpose!(absolute),
            " AND e.run_id = absolute_fitness.run_id AND e.generation = absolute_fitness.generation)"
        ))
        .bind(worker)
        .execute(&mut *tx)
        .await?;
        // An evaluation the worker played a game of is tallied again once
        // its games are played again.
        sqlx::query(concat!(
            "DELETE FROM evaluations WHERE run_id IN (
                 SELECT e.run_id FROM games e WHERE e.worker = ? AND e.purpose = ",
            purpose!(evaluation),
            ")"
        ))
        .bind(worker)
        .execute(&mut *tx)
        .await?;
        sqlx::query(concat!(
            "UPDATE games SET ",
            outcome_columns!(cleared),
            ", replay = NULL, worker = NULL, finished_ms = NULL
             WHERE worker = ? AND purpose <> ",
            purpose!(tournament)
        ))
        .bind(worker)
        .execute(&mut *tx)
        .await?;
        Ok(out)
    }
}
