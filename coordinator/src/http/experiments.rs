//! Experiments: create (with their runs), list, read, pause, resume and
//! delete them as one; their arms' curves exported as JSON and CSV.

use super::openapi::{ChangeErrors, CreateErrors, ListErrors, PageParams, ReadErrors};
use super::{ApiError, ApiPath, ApiQuery, AppState, Authorized, Listed, Page, parse_id, typed};
use crate::game::{ExperimentId, RunId};
use crate::service::read::{AbsoluteRow, EvaluationRow, ExperimentRow, GenerationRow, RunRow};
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use evolution::config::Format;
use evolution::experiment::ExperimentSpec;
use serde::Serialize;
use serde_json::{Value, json};
use utoipa::openapi::path::{Parameter, ParameterIn};
use utoipa::{IntoParams, ToSchema};

/// `{id}` of an experiment's path.
pub(super) struct ExperimentIdParam;

impl IntoParams for ExperimentIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        super::openapi::id_param("Experiment id")
    }
}

/// An experiment as the API shows it.
#[derive(Serialize, ToSchema)]
#[schema(as = Experiment)]
pub(super) struct ExperimentView {
    id: i64,
    name: String,
    created_at: String,
    /// Runs it plans (arms × seeds), and those created so far.
    planned: u64,
    runs: u64,
    /// As it was asked for (`POST /api/experiments`).
    #[schema(value_type = Object)]
    spec: ExperimentSpec,
}

fn view(e: &ExperimentRow) -> ExperimentView {
    ExperimentView {
        id: e.id.get(),
        name: e.name.clone(),
        created_at: e.created_at.clone(),
        planned: (e.spec.arms().len() * e.spec.seeds.len()) as u64,
        runs: e.runs,
        spec: e.spec.clone(),
    }
}

/// A run of an arm.
#[derive(Serialize, ToSchema)]
#[schema(as = ExperimentRun)]
pub(super) struct ArmRunView {
    id: i64,
    name: String,
    seed: u64,
    status: String,
    generations_done: u32,
    generations: u32,
}

/// One arm: a setting of the swept keys, and its runs (a seed each).
#[derive(Serialize, ToSchema)]
#[schema(as = Arm)]
pub(super) struct ArmView {
    /// `key=value,…` (empty without a sweep).
    arm: String,
    runs: Vec<ArmRunView>,
}

/// An experiment with its arms and their runs.
#[derive(Serialize, ToSchema)]
#[schema(as = ExperimentDetail)]
pub(super) struct ExperimentDetail {
    experiment: ExperimentView,
    arms: Vec<ArmView>,
}

/// The runs of an experiment by arm, in the order of its plan.
pub(super) fn by_arm<'a>(e: &ExperimentRow, runs: &'a [RunRow]) -> Vec<(String, Vec<&'a RunRow>)> {
    e.spec
        .arms()
        .into_iter()
        .map(|(label, _)| {
            let of_arm: Vec<&RunRow> = runs
                .iter()
                .filter(|r| r.experiment.as_ref().is_some_and(|(_, arm)| *arm == label))
                .collect();
            (label, of_arm)
        })
        .collect()
}

async fn detail(s: &AppState, e: &ExperimentRow) -> Result<ExperimentDetail, ApiError> {
    let runs = s.coordinator.experiment_runs(e.id).await?;
    let arms = by_arm(e, &runs)
        .into_iter()
        .map(|(arm, runs)| ArmView {
            arm,
            runs: runs
                .into_iter()
                .map(|r| ArmRunView {
                    id: r.id.get(),
                    name: r.name.clone(),
                    seed: r.config.seed,
                    status: r.status.as_str().into(),
                    generations_done: r.generations_done,
                    generations: r.config.generations,
                })
                .collect(),
        })
        .collect();
    Ok(ExperimentDetail {
        experiment: view(e),
        arms,
    })
}

/// The experiment of `{id}`, or a 404.
pub(super) async fn find(s: &AppState, raw: &str) -> Result<ExperimentRow, ApiError> {
    let id = parse_id(raw, "experiment").map(ExperimentId::new)?;
    s.coordinator
        .experiment(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no experiment {id}")))
}

/// List experiments, newest first
#[utoipa::path(
    get,
    operation_id = "experiments_list",
    path = "/api/experiments",
    tag = "experiments",
    params(PageParams),
    responses(
        (status = 200, description = "a page of experiments", body = Listed<ExperimentView>),
        ListErrors,
    )
)]
pub(super) async fn list(
    State(s): State<AppState>,
    OriginalUri(uri): OriginalUri,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Listed<ExperimentView>>, ApiError> {
    let window = page.window()?;
    let rows = s.coordinator.experiments_page(window).await?;
    Ok(Json(Listed::new(rows, window, &uri, |e| view(&e))))
}

/// What creating an experiment made.
#[derive(Serialize, ToSchema)]
pub(super) struct Created {
    id: i64,
    /// Its runs, arm by arm and seed by seed.
    runs: Vec<i64>,
}

/// The body of `POST /api/experiments` (every field but `name` and
/// `seeds` optional).
#[derive(ToSchema)]
#[allow(dead_code)]
pub(super) struct ExperimentBody {
    /// 1–120 characters, no `/`; unique among the experiments.
    name: String,
    /// A run configuration (every field optional), without `name` and
    /// `seed`.
    #[schema(value_type = Object)]
    config: Option<Value>,
    /// Run seeds, each once; every arm is run with each.
    seeds: Vec<u64>,
    /// Dotted keys of the configuration (`mutation.weight_rate`), each
    /// with its values: the arms are their product.
    #[schema(value_type = Object)]
    sweep: Option<Value>,
    /// Worlds the champions are measured in besides their own (`open`,
    /// `random:SEED`).
    unseen: Option<Vec<String>>,
    /// Evaluation games per world (§V-C: 240).
    games: Option<u32>,
    /// The seed of the evaluation's placements (1).
    eval_seed: Option<u64>,
}

/// Create an experiment
///
/// Its runs (arms × seeds, each `NAME/ARM/seed-N`) are created at once and
/// share the workers with every other run.
#[utoipa::path(
    post,
    operation_id = "experiments_create",
    path = "/api/experiments",
    tag = "experiments",
    security(("token" = [])),
    request_body(content = ExperimentBody, content_type = "application/json"),
    responses(
        (status = 201, description = "created, with its runs", body = Created),
        (status = 409, description = "an experiment of that name exists, or its runs would not fit the memory limit beside the runs held now"),
        CreateErrors,
    )
)]
pub(super) async fn create(
    State(s): State<AppState>,
    _: Authorized,
    body: Result<Json<Value>, JsonRejection>,
) -> Result<(StatusCode, Json<Created>), ApiError> {
    let Json(value) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    if !value.is_object() {
        return Err(ApiError::Invalid(
            "experiment: expected a JSON object".into(),
        ));
    }
    let spec = ExperimentSpec::parse(&value.to_string(), Format::Json)
        .map_err(|e| ApiError::Invalid(format!("{}: {}", e.field, e.reason)))?;
    let (id, runs) = s.coordinator.create_experiment(spec).await?;
    Ok((
        StatusCode::CREATED,
        Json(Created {
            id: id.get(),
            runs: runs.into_iter().map(RunId::get).collect(),
        }),
    ))
}

/// An experiment, with its arms and their runs
#[utoipa::path(
    get,
    operation_id = "experiments_get",
    path = "/api/experiments/{id}",
    tag = "experiments",
    params(ExperimentIdParam),
    responses(
        (status = 200, description = "the experiment", body = ExperimentDetail),
        ReadErrors,
    )
)]
pub(super) async fn get(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ExperimentDetail>, ApiError> {
    let e = find(&s, &id).await?;
    Ok(Json(detail(&s, &e).await?))
}

/// What deleting an experiment gave back.
#[derive(Serialize, ToSchema)]
pub(super) struct DeletedView {
    deleted: i64,
    runs: u64,
    games: u64,
    genomes: u64,
    bytes_freed: u64,
}

/// Delete an experiment and all its runs
///
/// Its running runs are paused first; everything stored of its runs goes
/// (genomes another run uses or a user imported are kept). The dashboard
/// asks for confirmation.
#[utoipa::path(
    delete,
    operation_id = "experiments_delete",
    path = "/api/experiments/{id}",
    tag = "experiments",
    security(("token" = [])),
    params(ExperimentIdParam),
    responses(
        (status = 200, description = "what was deleted", body = DeletedView),
        ChangeErrors,
    )
)]
pub(super) async fn delete(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<DeletedView>, ApiError> {
    let e = find(&s, &id).await?;
    let d = s
        .coordinator
        .delete_experiment(e.id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no experiment {}", e.id)))?;
    Ok(Json(DeletedView {
        deleted: e.id.get(),
        runs: d.runs,
        games: d.games,
        genomes: d.genomes,
        bytes_freed: d.bytes_freed,
    }))
}

/// Pause every running run of an experiment
#[utoipa::path(
    post,
    operation_id = "experiments_pause",
    path = "/api/experiments/{id}/pause",
    tag = "experiments",
    security(("token" = [])),
    params(ExperimentIdParam),
    responses(
        (status = 200, description = "the experiment", body = ExperimentDetail),
        ChangeErrors,
    )
)]
pub(super) async fn pause(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ExperimentDetail>, ApiError> {
    set_paused(s, &id, true).await
}

/// Resume every paused run of an experiment
#[utoipa::path(
    post,
    operation_id = "experiments_resume",
    path = "/api/experiments/{id}/resume",
    tag = "experiments",
    security(("token" = [])),
    params(ExperimentIdParam),
    responses(
        (status = 200, description = "the experiment", body = ExperimentDetail),
        ChangeErrors,
    )
)]
pub(super) async fn resume(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ExperimentDetail>, ApiError> {
    set_paused(s, &id, false).await
}

async fn set_paused(
    s: AppState,
    id: &str,
    paused: bool,
) -> Result<Json<ExperimentDetail>, ApiError> {
    let e = find(&s, id).await?;
    s.coordinator
        .set_experiment_paused(e.id, paused)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no experiment {}", e.id)))?;
    Ok(Json(detail(&s, &e).await?))
}

/// Everything of an experiment's runs that its figures are drawn from:
/// each run with its generations and absolute fitness, arm by arm.
pub(super) struct Curves {
    pub arms: Vec<(String, Vec<RunCurves>)>,
}

/// A run with its generations, absolute-fitness measurements and §V-C
/// evaluation (by world; empty until it is in).
pub(super) type RunCurves = (
    RunRow,
    Vec<GenerationRow>,
    Vec<AbsoluteRow>,
    Vec<EvaluationRow>,
);

/// The name of an evaluation's world `k`: the run's own (0), then the
/// experiment's unseen worlds.
pub(super) fn evaluation_world(e: &ExperimentRow, run: &RunRow, k: u32) -> String {
    match k {
        0 => evolution::config::world_name(&run.config.world),
        k => e
            .spec
            .unseen
            .get(k as usize - 1)
            .cloned()
            .unwrap_or_else(|| format!("world {k}")),
    }
}

pub(super) async fn curves(s: &AppState, e: &ExperimentRow) -> Result<Curves, ApiError> {
    let runs = s.coordinator.experiment_runs(e.id).await?;
    let mut arms = Vec::new();
    for (label, of_arm) in by_arm(e, &runs) {
        let mut with = Vec::with_capacity(of_arm.len());
        for run in of_arm {
            let generations = s.coordinator.generations(run.id).await?;
            let absolute = s.coordinator.absolute(run.id).await?;
            let evaluations = s.coordinator.evaluations(run.id).await?;
            with.push((run.clone(), generations, absolute, evaluations));
        }
        arms.push((label, with));
    }
    Ok(Curves { arms })
}

/// An experiment's runs with their generations and absolute fitness
///
/// For `evoctf report --experiment FILE` and other tools: the experiment,
/// then arm by arm each run (its seed and status) with its per-generation
/// statistics and absolute-fitness measurements.
#[utoipa::path(
    get,
    operation_id = "experiments_export_json",
    path = "/api/experiments/{id}/export.json",
    tag = "experiments",
    params(ExperimentIdParam),
    responses(
        (status = 200, description = "the experiment's data", body = Object),
        ReadErrors,
    )
)]
pub(super) async fn export_json(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let e = find(&s, &id).await?;
    let c = curves(&s, &e).await?;
    let arms: Vec<Value> = c
        .arms
        .iter()
        .map(|(label, runs)| {
            let runs: Vec<Value> = runs
                .iter()
                .map(|(run, generations, absolute, evaluations)| {
                    json!({
                        "id": run.id.get(), "name": run.name, "seed": run.config.seed,
                        "status": run.status.as_str(), "population": run.config.population,
                        "generations_done": run.generations_done, "generations": run.config.generations,
                        "statistics": generations.iter().map(|g| json!({
                            "generation": g.generation, "best": g.best, "mean": g.mean,
                            "poorest": g.poorest, "wins": g.wins, "positive": g.positive,
                            "champion": g.champion.to_string(),
                        })).collect::<Vec<_>>(),
                        "absolute": absolute.iter().map(|a| json!({
                            "generation": a.generation, "games": a.games, "wins": a.wins,
                            "losses": a.losses, "draws": a.draws,
                        })).collect::<Vec<_>>(),
                        "evaluation": evaluations.iter().map(|v| json!({
                            "world": evaluation_world(&e, run, v.world), "trained": v.world == 0,
                            "games": v.games, "wins": v.wins, "losses": v.losses, "draws": v.draws,
                        })).collect::<Vec<_>>(),
                    })
                })
                .collect();
            json!({"arm": label, "runs": runs})
        })
        .collect();
    Ok(Json(json!({
        "format": "evoctf-experiment/1",
        "experiment": view(&e),
        "arms": arms,
    })))
}

/// An experiment's per-generation statistics as CSV
#[utoipa::path(
    get,
    operation_id = "experiments_export_csv",
    path = "/api/experiments/{id}/export.csv",
    tag = "experiments",
    params(ExperimentIdParam),
    responses(
        (status = 200, description = "one line a run and generation, after a header", content_type = "text/csv", body = String),
        ReadErrors,
    )
)]
pub(super) async fn export_csv(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let e = find(&s, &id).await?;
    let c = curves(&s, &e).await?;
    let mut csv = String::from("arm,seed,run,generation,best,mean,poorest,wins,positive\n");
    for (label, runs) in &c.arms {
        // An arm's settings hold commas: quoted, as RFC 4180 has it.
        let arm = format!("\"{}\"", label.replace('"', "\"\""));
        for (run, generations, _, _) in runs {
            for g in generations {
                csv.push_str(&format!(
                    "{arm},{},{},{},{},{},{},{},{}\n",
                    run.config.seed,
                    run.id,
                    g.generation,
                    g.best,
                    g.mean,
                    g.poorest,
                    g.wins,
                    g.positive
                ));
            }
        }
    }
    Ok(typed("text/csv", csv))
}
