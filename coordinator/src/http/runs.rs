//! Runs: list, create, read, pause, resume and delete; their statistics
//! and absolute fitness.

use super::openapi::{ChangeErrors, CreateErrors, ListErrors, PageParams, ReadErrors, RunIdParam};
use super::schemas::RunConfigSchema;
use super::{ApiError, ApiPath, ApiQuery, AppState, Authorized, Page, RunPath, parse_id, typed};
use crate::game::{GenomeId, RunId};
use crate::service::read::{AbsoluteRow, GenerationRow, RollbackRow, RunRow, RunStatus};
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;
use axum::http::StatusCode;
use axum::response::Response;
use evolution::RunConfig;
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

/// A run as the API shows it.
#[derive(Serialize, ToSchema)]
#[schema(as = Run)]
pub(super) struct RunView {
    id: i64,
    name: String,
    status: StatusView,
    generations_done: u32,
    generations: u32,
    population: usize,
    error: Option<String>,
    created_at: String,
    updated_at: String,
    #[schema(value_type = RunConfigSchema)]
    config: RunConfig,
}

/// The stored status, or `waiting_for_storage` for a running run while the
/// database's disk is full.
#[derive(Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
enum StatusView {
    Running,
    Paused,
    Finished,
    Failed,
    WaitingForStorage,
}

fn view(r: RunRow, storage_full: bool) -> RunView {
    let status = match r.status {
        RunStatus::Running if storage_full => StatusView::WaitingForStorage,
        RunStatus::Running => StatusView::Running,
        RunStatus::Paused => StatusView::Paused,
        RunStatus::Finished => StatusView::Finished,
        RunStatus::Failed => StatusView::Failed,
    };
    RunView {
        id: r.id.get(),
        name: r.name,
        status,
        generations_done: r.generations_done,
        generations: r.config.generations,
        population: r.config.population,
        error: r.error,
        created_at: r.created_at,
        updated_at: r.updated_at,
        config: r.config,
    }
}

/// List runs
#[utoipa::path(
    get,
    operation_id = "runs_list",
    path = "/api/runs",
    tag = "runs",
    params(PageParams),
    responses(
        (status = 200, description = "runs, oldest first", body = Vec<RunView>),
        ListErrors,
    )
)]
pub(super) async fn list(
    State(s): State<AppState>,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Vec<RunView>>, ApiError> {
    let runs = s.coordinator.runs().await?;
    let full = s.coordinator.storage_full();
    Ok(Json(page.apply(
        runs.into_iter().map(|r| view(r, full)).collect(),
    )?))
}

/// Create a run
///
/// Its generation 0 is queued at once.
#[utoipa::path(
    post,
    operation_id = "runs_create",
    path = "/api/runs",
    tag = "runs",
    security(("token" = [])),
    request_body(content = RunConfigSchema, content_type = "application/json"),
    responses(
        (status = 201, description = "created", body = RunView),
        CreateErrors,
    )
)]
pub(super) async fn create(
    State(s): State<AppState>,
    _: Authorized,
    body: Result<Json<Value>, JsonRejection>,
) -> Result<(StatusCode, Json<RunView>), ApiError> {
    let Json(value) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let id = s.coordinator.create_run(run_config(value)?).await?;
    let run = s
        .coordinator
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    Ok((
        StatusCode::CREATED,
        Json(view(run, s.coordinator.storage_full())),
    ))
}

/// Reads a run configuration, naming the offending field.
fn run_config(value: Value) -> Result<RunConfig, ApiError> {
    if !value.is_object() {
        return Err(ApiError::Invalid(
            "run configuration: expected a JSON object".into(),
        ));
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if path == "." {
            ApiError::Invalid(format!("run configuration: {inner}"))
        } else {
            ApiError::Invalid(format!("{path}: {inner}"))
        }
    })
}

/// A run
#[utoipa::path(
    get,
    operation_id = "runs_get",
    path = "/api/runs/{id}",
    tag = "runs",
    params(RunIdParam),
    responses(
        (status = 200, description = "the run", body = RunView),
        ReadErrors,
    )
)]
pub(super) async fn get(State(s): State<AppState>, RunPath(run): RunPath) -> Json<RunView> {
    Json(view(run, s.coordinator.storage_full()))
}

/// Pause a run (409 if the run is finished or failed)
#[utoipa::path(
    post,
    operation_id = "runs_pause",
    path = "/api/runs/{id}/pause",
    tag = "runs",
    security(("token" = [])),
    params(RunIdParam),
    responses(
        (status = 200, description = "the run", body = RunView),
        ChangeErrors,
    )
)]
pub(super) async fn pause(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    set_paused(s, &id, true).await
}

/// Resume a run (409 if the run is finished or failed)
#[utoipa::path(
    post,
    operation_id = "runs_resume",
    path = "/api/runs/{id}/resume",
    tag = "runs",
    security(("token" = [])),
    params(RunIdParam),
    responses(
        (status = 200, description = "the run", body = RunView),
        ChangeErrors,
    )
)]
pub(super) async fn resume(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    set_paused(s, &id, false).await
}

/// What deleting a run gave back.
#[derive(Serialize, ToSchema)]
pub(super) struct Deleted {
    /// The run's id.
    deleted: i64,
    /// Its tournament games.
    games: u64,
    /// Genomes nothing else needed.
    genomes: u64,
    bytes_freed: u64,
}

/// Delete a run
///
/// A paused, finished or failed run and everything stored of it (409 while
/// it runs: pause it first); genomes another run uses or a user imported
/// are kept, and the space goes back to the filesystem.
#[utoipa::path(
    delete,
    operation_id = "runs_delete",
    path = "/api/runs/{id}",
    tag = "runs",
    security(("token" = [])),
    params(RunIdParam),
    responses(
        (status = 200, description = "what was deleted", body = Deleted),
        ChangeErrors,
    )
)]
pub(super) async fn delete(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Deleted>, ApiError> {
    let id = parse_id(&id, "run").map(RunId::new)?;
    let deleted = s
        .coordinator
        .delete_run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    Ok(Json(Deleted {
        deleted: id.get(),
        games: deleted.games,
        genomes: deleted.genomes,
        bytes_freed: deleted.bytes_freed,
    }))
}

async fn set_paused(s: AppState, id: &str, paused: bool) -> Result<Json<RunView>, ApiError> {
    let id = parse_id(id, "run").map(RunId::new)?;
    match s.coordinator.set_paused(id, paused).await? {
        None => Err(ApiError::NotFound(format!("no run {id}"))),
        Some(status) if !matches!(status, RunStatus::Running | RunStatus::Paused) => {
            Err(ApiError::Conflict(format!(
                "run {id} is {}; only running or paused runs can be paused or resumed",
                status.as_str()
            )))
        }
        Some(_) => {
            let run = s.coordinator.run(id).await?;
            let full = s.coordinator.storage_full();
            run.map(|r| Json(view(r, full)))
                .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))
        }
    }
}

/// A generation's statistics (Fig. 5) as the API shows them.
#[derive(Serialize, ToSchema)]
#[schema(as = Generation)]
pub(super) struct GenerationView {
    generation: u32,
    /// The best fitness of the generation (Fig. 5), then the mean and the
    /// poorest.
    best: f64,
    mean: f64,
    poorest: f64,
    /// Members that won at least one of their games, and members whose
    /// fitness is positive.
    wins: u32,
    positive: u32,
    /// The champion's genome id.
    #[schema(value_type = String)]
    champion: GenomeId,
    duration_ms: i64,
    finished_at: String,
    /// P / 2, the wins above which a generation counts as competent.
    threshold: usize,
}

impl GenerationView {
    fn new(row: GenerationRow, threshold: usize) -> GenerationView {
        GenerationView {
            generation: row.generation,
            best: row.best,
            mean: row.mean,
            poorest: row.poorest,
            wins: row.wins,
            positive: row.positive,
            champion: row.champion,
            duration_ms: row.duration_ms,
            finished_at: row.finished_at,
            threshold,
        }
    }
}

/// A run sent back to an earlier generation because a quarantined worker's
/// results had fed it.
#[derive(Serialize, ToSchema)]
#[schema(as = Rollback)]
pub(super) struct RollbackView {
    #[schema(value_type = i64)]
    run: RunId,
    /// Generations done before the rollback.
    from_generation: u32,
    /// The generation the run went back to (it plays it again).
    to_generation: u32,
    /// The quarantined worker, and why it was.
    worker: String,
    reason: String,
    at: String,
}

impl From<RollbackRow> for RollbackView {
    fn from(r: RollbackRow) -> RollbackView {
        RollbackView {
            run: r.run,
            from_generation: r.from_generation,
            to_generation: r.to_generation,
            worker: r.worker.to_string(),
            reason: r.reason,
            at: r.at,
        }
    }
}

/// One absolute-fitness measurement: the champion of `generation` against
/// the knowledge-based controller (docs/MODEL.md §4.6).
#[derive(Serialize, ToSchema)]
#[schema(as = Absolute)]
pub(super) struct AbsoluteView {
    generation: u32,
    games: u32,
    wins: u32,
    losses: u32,
    draws: u32,
    win_rate: f64,
    /// The 95 % Wilson interval of the win rate.
    ci95: [f64; 2],
}

impl From<AbsoluteRow> for AbsoluteView {
    fn from(a: AbsoluteRow) -> AbsoluteView {
        AbsoluteView {
            generation: a.generation,
            games: a.games,
            wins: a.wins,
            losses: a.losses,
            draws: a.draws,
            win_rate: a.win_rate,
            ci95: a.ci95,
        }
    }
}

/// Per-generation statistics, oldest first
#[utoipa::path(
    get,
    operation_id = "runs_generations",
    path = "/api/runs/{id}/generations",
    tag = "runs",
    params(RunIdParam, PageParams),
    responses(
        (status = 200, description = "statistics", body = Vec<GenerationView>),
        ReadErrors,
    )
)]
pub(super) async fn generations(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Vec<GenerationView>>, ApiError> {
    let threshold = run.config.population / 2;
    let list = s
        .coordinator
        .generations(run.id)
        .await?
        .into_iter()
        .map(|row| GenerationView::new(row, threshold))
        .collect();
    Ok(Json(page.apply(list)?))
}

/// Per-generation statistics as CSV
#[utoipa::path(
    get,
    operation_id = "runs_generations_csv",
    path = "/api/runs/{id}/generations.csv",
    tag = "runs",
    params(RunIdParam),
    responses(
        (status = 200, description = "one line a generation, after a header", content_type = "text/csv", body = String),
        ReadErrors,
    )
)]
pub(super) async fn generations_csv(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Response, ApiError> {
    let mut csv =
        String::from("generation,best,mean,poorest,wins,positive,threshold,champion,duration_ms\n");
    for g in s.coordinator.generations(run.id).await? {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            g.generation,
            g.best,
            g.mean,
            g.poorest,
            g.wins,
            g.positive,
            run.config.population / 2,
            g.champion,
            g.duration_ms
        ));
    }
    Ok(typed("text/csv", csv))
}

/// Rollbacks
///
/// The times a quarantined worker's results had fed the run's closed
/// generations and it went back to the first of them.
#[utoipa::path(
    get,
    operation_id = "runs_rollbacks",
    path = "/api/runs/{id}/rollbacks",
    tag = "runs",
    params(RunIdParam),
    responses(
        (status = 200, description = "rollbacks, oldest first", body = Vec<RollbackView>),
        ReadErrors,
    )
)]
pub(super) async fn rollbacks(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Json<Vec<RollbackView>>, ApiError> {
    let rows = s.coordinator.rollbacks(run.id).await?;
    Ok(Json(rows.into_iter().map(RollbackView::from).collect()))
}

/// Absolute-fitness measurements: the champion against the KB controller
#[utoipa::path(
    get,
    operation_id = "runs_absolute",
    path = "/api/runs/{id}/absolute",
    tag = "runs",
    params(RunIdParam),
    responses(
        (status = 200, description = "measurements, oldest first", body = Vec<AbsoluteView>),
        ReadErrors,
    )
)]
pub(super) async fn absolute(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Json<Vec<AbsoluteView>>, ApiError> {
    let rows = s.coordinator.absolute(run.id).await?;
    Ok(Json(rows.into_iter().map(AbsoluteView::from).collect()))
}
