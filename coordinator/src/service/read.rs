//! The read model: what REST, gRPC and `main` read of runs, generations,
//! games, workers and genomes, through the engine. The store is the
//! engine's alone; these are its records (plain data: no SQL, no API
//! schema — the HTTP views are made from them, each in one place), and
//! its failures come back as the engine's one error, naming what was read.

use super::error::Doing;
use super::*;
pub use crate::store::{
    AbsoluteRow, DeletedRun, EvaluationRow, ExperimentRow, GameDetail, GameRow, GenerationRow,
    Paged, Points, RollbackRow, RunFilter, RunProgress, RunRow, RunStatus, Window, WorkerRow,
};

impl Coordinator {
    /// Every run, oldest first.
    pub async fn runs(&self) -> Result<Vec<RunRow>> {
        self.store.runs().await.doing(|| "reading the runs".into())
    }

    /// A page of the runs `filter` selects.
    pub async fn runs_page(&self, filter: &RunFilter, window: Window) -> Result<Paged<RunRow>> {
        self.store
            .runs_page(filter, window)
            .await
            .doing(|| "reading the runs".into())
    }

    /// Where each running run stands (generations done, the latest
    /// fitness and absolute fitness).
    pub async fn progress_of_running(&self) -> Result<Vec<RunProgress>> {
        self.store
            .progress_of_running()
            .await
            .doing(|| "reading the progress of the running runs".into())
    }

    /// Run `id`, if there is one.
    pub async fn run(&self, id: RunId) -> Result<Option<RunRow>> {
        self.store
            .run(id)
            .await
            .doing(|| format!("reading run {id}"))
    }

    /// The finished generations of run `id`, in order.
    pub async fn generations(&self, id: RunId) -> Result<Vec<GenerationRow>> {
        self.store
            .generations(id)
            .await
            .doing(|| format!("reading the generations of run {id}"))
    }

    /// The statistics of run `id`'s generations `from..=to` for a chart,
    /// thinned to at most `most` points (0: all).
    pub async fn generation_points(
        &self,
        id: RunId,
        from: u32,
        to: u32,
        most: u32,
    ) -> Result<Points> {
        self.store
            .generation_points(id, from, to, most)
            .await
            .doing(|| format!("reading the statistics of run {id} for a chart"))
    }

    /// Generation `generation` of run `id`, if it has finished.
    pub async fn generation(&self, id: RunId, generation: u32) -> Result<Option<GenerationRow>> {
        self.store
            .generation(id, generation)
            .await
            .doing(|| format!("reading generation {generation} of run {id}"))
    }

    /// The latest finished generation of run `id`, if one has.
    pub async fn latest_generation(&self, id: RunId) -> Result<Option<GenerationRow>> {
        self.store
            .latest_generation(id)
            .await
            .doing(|| format!("reading the latest generation of run {id}"))
    }

    /// A page of the finished generations of run `id`, in order.
    pub async fn generations_page(
        &self,
        id: RunId,
        window: Window,
    ) -> Result<Paged<GenerationRow>> {
        self.store
            .generations_page(id, window)
            .await
            .doing(|| format!("reading the generations of run {id}"))
    }

    /// A page of the tournament games of one generation, in (slot, leg)
    /// order.
    pub async fn games_page(
        &self,
        id: RunId,
        generation: u32,
        window: Window,
    ) -> Result<Paged<GameRow>> {
        self.store
            .games_page(id, generation, window)
            .await
            .doing(|| format!("reading the games of generation {generation} of run {id}"))
    }

    /// The tournament games of one generation, in (slot, leg) order.
    pub async fn games(&self, id: RunId, generation: u32) -> Result<Vec<GameRow>> {
        self.store
            .games(id, generation)
            .await
            .doing(|| format!("reading the games of generation {generation} of run {id}"))
    }

    /// One tournament game, if there is one.
    pub async fn game(&self, id: GameId) -> Result<Option<GameDetail>> {
        self.store
            .game(id)
            .await
            .doing(|| format!("reading game {id}"))
    }

    /// A recorded replay's JSON with its generation: of `generation`
    /// (default: the latest with one) and the champion's game `index`.
    pub async fn replay(
        &self,
        id: RunId,
        generation: Option<u32>,
        index: u32,
    ) -> Result<Option<(u32, Vec<u8>)>> {
        self.store
            .replay(id, generation, index)
            .await
            .doing(|| format!("reading a replay of run {id}"))
    }

    /// The rollbacks of run `id`, in order.
    pub async fn rollbacks(&self, id: RunId) -> Result<Vec<RollbackRow>> {
        self.store
            .rollbacks(id)
            .await
            .doing(|| format!("reading the rollbacks of run {id}"))
    }

    /// The absolute-fitness measurements of run `id`, in order.
    pub async fn absolute(&self, id: RunId) -> Result<Vec<AbsoluteRow>> {
        self.store
            .absolute(id)
            .await
            .doing(|| format!("reading the absolute fitness of run {id}"))
    }

    /// The §V-C evaluation of run `id` (of an experiment), by world: none
    /// until every game of it is in.
    pub async fn evaluations(&self, id: RunId) -> Result<Vec<EvaluationRow>> {
        self.store
            .evaluations(id)
            .await
            .doing(|| format!("reading the evaluation of run {id}"))
    }

    /// Every worker that ever joined, most recent first.
    pub async fn workers(&self) -> Result<Vec<WorkerRow>> {
        self.store
            .workers()
            .await
            .doing(|| "reading the workers".into())
    }

    /// A page of the workers that ever joined, most recent first.
    pub async fn workers_page(&self, window: Window) -> Result<Paged<WorkerRow>> {
        self.store
            .workers_page(window)
            .await
            .doing(|| "reading the workers".into())
    }

    /// A stored genome, if there is one of that id.
    pub async fn genome(&self, id: &GenomeId) -> Result<Option<neural::Genome>> {
        self.store
            .genome(id)
            .await
            .doing(|| format!("reading genome {id}"))
    }

    /// Stores a genome given through the API (a run may then name it as a
    /// seed genome); its id.
    pub async fn import_genome(&self, genome: &neural::Genome) -> Result<GenomeId> {
        self.store
            .put_genome(genome)
            .await
            .doing(|| "storing the genome".into())
    }

    /// Why workers of this name are refused, if they are (a worker of that
    /// name was quarantined).
    pub async fn quarantined_name(&self, name: &str) -> Result<Option<String>> {
        self.store
            .quarantined_name(name)
            .await
            .doing(|| format!("reading whether workers named {name:?} are quarantined"))
    }

    /// A worker joins: it gets an id and `rank`, and is stored under `name`.
    /// `operator`: it is the operator's own machine (it holds the
    /// operator's token, or the operator trusts every worker at join),
    /// whose results are spot-checked at the flat rate and never audited
    /// (docs/RELIABILITY.md §3a).
    pub async fn join(
        &self,
        name: &str,
        threads: u32,
        rank: Rank,
        engines: neural::EngineSet,
        operator: bool,
    ) -> Result<WorkerId> {
        let id = self.register_worker_with(threads, rank, engines);
        if operator {
            self.lock().referee.check_at_flat_rate(&id);
        }
        let audited = rank != Rank::Local && !operator;
        self.store
            .upsert_worker(&id, name, threads, audited)
            .await
            .doing(|| format!("storing worker {id} ({name:?})"))?;
        // Heard from when its join is answered, however long the store took.
        let now = self.clock.now();
        self.lock().sched.seen(&id, now);
        Ok(id)
    }

    /// Closes the store (at shutdown, after [`Coordinator::flush`]).
    pub async fn close_store(&self) {
        self.store.close().await;
    }
}
