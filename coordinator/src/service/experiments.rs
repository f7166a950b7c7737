//! Experiments: created with their runs, completed after a crash, paused,
//! resumed and deleted as one.

use super::error::Doing;
use super::error::Present;
use super::*;
use crate::store::{DeletedRun, ExperimentRow, Paged, PlannedExhibition, Window};
use evolution::experiment::ExperimentSpec;

/// What deleting an experiment gave back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeletedExperiment {
    pub runs: u64,
    pub games: u64,
    pub genomes: u64,
    pub bytes_freed: u64,
}

/// The key of a run's engine in an experiment's configuration.
const ENGINE: &str = "game.engine";

impl Coordinator {
    /// Creates an experiment and every run it plans (all of them checked
    /// first: a problem with any stores nothing); its id and its runs.
    /// Refused if an experiment of that name exists.
    pub async fn create_experiment(
        &self,
        mut spec: ExperimentSpec,
    ) -> Result<(ExperimentId, Vec<RunId>)> {
        // Stored with its engine written in, as a run's configuration is:
        // the engine for new runs may change, the experiment's may not.
        if evolution::experiment::leaf(&spec.config, ENGINE).is_none() {
            evolution::experiment::set_dotted(
                &mut spec.config,
                ENGINE,
                serde_json::json!(arena::Engine::FOR_NEW_RUNS.number()),
            );
        }
        let planned = self.check_experiment(&spec).await?;
        if let Some(existing) = self.store.experiment_named(&spec.name).await? {
            return Err(EngineError::Conflict(format!(
                "an experiment named {:?} exists (GET /api/experiments/{}); give this one another name",
                spec.name, existing.id
            )));
        }
        let id = self
            .store
            .create_experiment(&spec)
            .await
            .doing(|| format!("storing experiment {:?}", spec.name))?;
        tracing::info!(experiment = %id, name = %spec.name, runs = planned.len(), "experiment created");
        let runs = self.complete_experiment(id, &spec, false).await?;
        Ok((id, runs))
    }

    /// An experiment from a file (`coordinator --experiment`): created the
    /// first time; afterwards, the same experiment (its runs completed if
    /// some were never created), or refused if the stored one of that name
    /// is another. Its id, its runs, and whether it was created now.
    pub async fn experiment_from_file(
        &self,
        spec: ExperimentSpec,
    ) -> Result<(ExperimentId, Vec<RunId>, bool)> {
        let stored = self.store.experiment_named(&spec.name).await?;
        // A file that leaves the engine unsaid continues a stored
        // experiment on the engine its runs were created with.
        let mut spec = spec;
        if let Some(stored) = &stored {
            use evolution::experiment::{leaf, set_dotted};
            // (Every stored experiment names its engine: created so, or
            // by the migration that made engine 2 the engine for new runs.)
            if let (None, Some(engine)) = (
                leaf(&spec.config, ENGINE),
                leaf(&stored.spec.config, ENGINE),
            ) {
                set_dotted(&mut spec.config, ENGINE, engine.clone());
            }
        }
        match stored {
            None => {
                let (id, runs) = self.create_experiment(spec).await?;
                Ok((id, runs, true))
            }
            Some(stored) if stored.spec == spec => {
                let runs = self
                    .complete_experiment(stored.id, &spec, stored.complete)
                    .await?;
                Ok((stored.id, runs, false))
            }
            Some(stored) => {
                let mut differ = Vec::new();
                differing_keys(
                    &serde_json::to_value(&stored.spec).unwrap_or_default(),
                    &serde_json::to_value(&spec).unwrap_or_default(),
                    "",
                    &mut differ,
                );
                Err(EngineError::Conflict(format!(
                    "experiment {} is named {:?} too but was asked for otherwise ({} differ); name the file's experiment differently to start a new one, or use the stored one (GET /api/experiments/{})",
                    stored.id,
                    spec.name,
                    differ.join(", "),
                    stored.id
                )))
            }
        }
    }

    /// Every run `spec` plans, each checked as a run's configuration is
    /// (its seed genomes included).
    async fn check_experiment(
        &self,
        spec: &ExperimentSpec,
    ) -> Result<Vec<evolution::experiment::PlannedRun>> {
        let planned = spec
            .runs()
            .map_err(|e| EngineError::invalid(e.field, e.reason))?;
        for run in &planned {
            self.seed_genomes(&run.config).await?;
        }
        Ok(planned)
    }

    /// Creates the runs of experiment `id` that are not stored yet (all of
    /// them just after it is created; those a crash left out, at start-up),
    /// unless it is `complete` already (a run deleted since is not made
    /// again); every run of it there is, in its plan's order.
    pub(super) async fn complete_experiment(
        &self,
        id: ExperimentId,
        spec: &ExperimentSpec,
        complete: bool,
    ) -> Result<Vec<RunId>> {
        let stored: HashMap<String, RunId> = self
            .store
            .experiment_runs(id)
            .await
            .doing(|| format!("reading the runs of experiment {id}"))?
            .into_iter()
            .map(|r| (r.name, r.id))
            .collect();
        let planned = spec.runs().map_err(|e| {
            EngineError::Broken(format!("experiment {id} no longer plans its runs: {e}"))
        })?;
        let mut runs = Vec::with_capacity(planned.len());
        for run in planned {
            match stored.get(&run.config.name) {
                Some(run_id) => runs.push(*run_id),
                None if complete => {}
                None => runs.push(self.create_run_in(run.config, Some((id, &run.arm))).await?),
            }
        }
        if !complete {
            self.store
                .mark_experiment_complete(id)
                .await
                .doing(|| format!("marking experiment {id} complete"))?;
        }
        Ok(runs)
    }

    /// Plans and queues the §V-C evaluation of every finished run of an
    /// experiment that has none yet: its final champion against the
    /// knowledge-based controller, `games` games in its own world and in
    /// each of the experiment's unseen worlds, the games and colours of
    /// `evoctf experiment --eval-seed` (`arena::evaluation`). They are
    /// exhibition games: played and trusted as the absolute-fitness games
    /// are.
    pub(super) async fn plan_evaluations(&self) -> Result<()> {
        for (run_id, last) in self.store.runs_awaiting_evaluation().await? {
            let Some(run) = self.store.run(run_id).await? else {
                continue;
            };
            let Some((experiment, _)) = &run.experiment else {
                continue;
            };
            let e = self
                .store
                .experiment(*experiment)
                .await?
                .or_broken(|| format!("run {run_id}'s experiment {experiment} is missing"))?;
            let unseen = e
                .spec
                .unseen_worlds()
                .map_err(|err| EngineError::Broken(format!("experiment {experiment}: {err}")))?;
            let champion = self
                .store
                .generation(run_id, last)
                .await?
                .or_broken(|| format!("run {run_id}: generation {last} is missing"))?
                .champion;
            let games = e.spec.games;
            let mut planned = Vec::with_capacity((unseen.len() + 1) * games as usize);
            {
                let mut s = self.lock();
                for world in 0..=unseen.len() {
                    for i in 0..games {
                        let (seed, side) =
                            arena::evaluation::evaluation_game(e.spec.eval_seed, u64::from(i));
                        let me = Player::Genome(champion);
                        let (red, green) = match side {
                            arena::Team::Red => (me, Player::Kb),
                            arena::Team::Green => (Player::Kb, me),
                        };
                        planned.push(PlannedExhibition {
                            id: GameId::new(s.next_game),
                            kind: GameKind::Evaluation,
                            idx: world as u32 * games + i,
                            red,
                            green,
                            seed,
                            world,
                            side,
                            sensor_robot: 0,
                        });
                        s.next_game += 1;
                    }
                }
            }
            self.store
                .plan_evaluation(run_id, last, &planned)
                .await
                .doing(|| format!("planning the evaluation of run {run_id}"))?;
            self.queue_exhibitions(run_id, last, &run.config, &planned, &unseen);
            tracing::info!(run = %run_id, games = planned.len(), worlds = unseen.len() + 1, "the run's champion is to be evaluated against the KB controller");
        }
        Ok(())
    }

    /// At start-up: every experiment's runs that a crash left uncreated.
    pub(super) async fn complete_experiments(&self) -> Result<()> {
        for e in self.store.experiments().await? {
            if !e.complete {
                let runs = self.complete_experiment(e.id, &e.spec, false).await?;
                tracing::info!(experiment = %e.id, runs = runs.len(), "experiment's runs completed");
            }
        }
        Ok(())
    }

    /// Pauses or resumes every running or paused run of experiment `id`.
    /// `None` if there is no such experiment.
    pub async fn set_experiment_paused(
        &self,
        id: ExperimentId,
        paused: bool,
    ) -> Result<Option<()>> {
        if self.store.experiment(id).await?.is_none() {
            return Ok(None);
        }
        for run in self.store.experiment_runs(id).await? {
            if matches!(run.status, RunStatus::Running | RunStatus::Paused) {
                self.set_paused(run.id, paused).await?;
            }
        }
        Ok(Some(()))
    }

    /// Deletes experiment `id` and every run of it (a running run is
    /// paused first). `None` if there is no such experiment.
    pub async fn delete_experiment(&self, id: ExperimentId) -> Result<Option<DeletedExperiment>> {
        if self.store.experiment(id).await?.is_none() {
            return Ok(None);
        }
        let mut deleted = DeletedExperiment::default();
        for run in self.store.experiment_runs(id).await? {
            if run.status == RunStatus::Running {
                self.set_paused(run.id, true).await?;
            }
            if let Some(DeletedRun {
                games,
                genomes,
                bytes_freed,
            }) = self.delete_run(run.id).await?
            {
                deleted.runs += 1;
                deleted.games += games;
                deleted.genomes += genomes;
                deleted.bytes_freed += bytes_freed;
            }
        }
        let gone = self
            .store
            .delete_experiment(id)
            .await
            .doing(|| format!("deleting experiment {id}"))?;
        if !gone {
            return Err(EngineError::Conflict(format!(
                "experiment {id} gained a run while it was deleted; delete it again"
            )));
        }
        tracing::info!(experiment = %id, runs = deleted.runs, "experiment deleted");
        Ok(Some(deleted))
    }

    /// Experiment `id`, if there is one.
    pub async fn experiment(&self, id: ExperimentId) -> Result<Option<ExperimentRow>> {
        self.store
            .experiment(id)
            .await
            .doing(|| format!("reading experiment {id}"))
    }

    /// A page of the experiments, newest first.
    pub async fn experiments_page(&self, window: Window) -> Result<Paged<ExperimentRow>> {
        self.store
            .experiments_page(window)
            .await
            .doing(|| "reading the experiments".into())
    }

    /// The runs of experiment `id`, in the order they were created.
    pub async fn experiment_runs(&self, id: ExperimentId) -> Result<Vec<RunRow>> {
        self.store
            .experiment_runs(id)
            .await
            .doing(|| format!("reading the runs of experiment {id}"))
    }
}

/// The dotted keys at which two documents differ (a key in one only
/// counts; values that are not both tables are compared whole).
fn differing_keys(
    a: &serde_json::Value,
    b: &serde_json::Value,
    prefix: &str,
    out: &mut Vec<String>,
) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for key in keys {
                let path = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                match (a.get(key), b.get(key)) {
                    (Some(x), Some(y)) => differing_keys(x, y, &path, out),
                    _ => out.push(path),
                }
            }
        }
        _ if a != b => out.push(prefix.to_string()),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::differing_keys;
    use serde_json::json;

    #[test]
    fn documents_differ_at_dotted_keys() {
        let a = json!({"name": "x", "config": {"population": 4, "game": {"placement": "home"}}, "seeds": [1, 2]});
        let b = json!({"name": "x", "config": {"population": 6, "game": {}}, "seeds": [1, 3]});
        let mut out = Vec::new();
        differing_keys(&a, &b, "", &mut out);
        assert_eq!(out, ["config.game.placement", "config.population", "seeds"]);
        let mut none = Vec::new();
        differing_keys(&a, &a, "", &mut none);
        assert!(none.is_empty());
    }
}
