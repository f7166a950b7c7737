//! Runs: list, create, read, pause, resume and delete; their statistics
//! and absolute fitness.

use super::openapi::{
    ChangeErrors, ListErrors, PageParams, ReadErrors, RunCreateErrors, RunIdParam, RunListParams,
};
use super::schemas::RunConfigSchema;
use super::{
    ApiError, ApiPath, ApiQuery, AppState, Authorized, Listed, Page, RunPath, parse_id, typed,
};
use crate::game::{GenomeId, RunId};
use crate::service::read::{
    AbsoluteRow, GenerationRow, RollbackRow, RunFilter, RunRow, RunStatus, Window,
};
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use evolution::RunConfig;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;

/// The longest tag, in characters.
pub(super) const MAX_TAG: usize = 64;
/// Tags a run may carry.
pub(super) const MAX_TAGS: usize = 32;
/// The longest note, in bytes.
pub(super) const MAX_NOTE: usize = 64 * 1024;
/// The longest part of a name the runs list searches for (`q`).
pub(super) const MAX_QUERY: usize = 200;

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
    tags: Vec<String>,
    /// Markdown (the run page renders it, raw HTML shown as text).
    note: String,
    /// The `generations` the run was created with, when an extension
    /// raised it (`generations` is the length it now runs to).
    extended_from: Option<u32>,
    /// The run and generation it was forked from: its generations before
    /// that one are that run's, inherited.
    forked_from: Option<ForkedFrom>,
    created_at: String,
    updated_at: String,
    /// The configuration as the run was created.
    #[schema(value_type = RunConfigSchema)]
    config: RunConfig,
}

/// Where a fork came from.
#[derive(Serialize, ToSchema)]
pub(super) struct ForkedFrom {
    run: i64,
    generation: u32,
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
    let config = r.created_config();
    RunView {
        id: r.id.get(),
        name: r.name,
        status,
        generations_done: r.generations_done,
        generations: r.config.generations,
        population: r.config.population,
        error: r.error,
        tags: r.tags,
        note: r.note,
        extended_from: r.extended_from,
        forked_from: r.forked_from.map(|(run, generation)| ForkedFrom {
            run: run.get(),
            generation,
        }),
        created_at: r.created_at,
        updated_at: r.updated_at,
        config,
    }
}

/// List runs
///
/// Newest first unless `sort=oldest`; filtered by `status`, `tag`, a part
/// of the name (`q`) and configuration values (`config.KEY=VALUE`, a dotted
/// key of the configuration as created: `config.population=60`,
/// `config.game.placement=home`). Any other parameter is refused.
#[utoipa::path(
    get,
    operation_id = "runs_list",
    path = "/api/runs",
    tag = "runs",
    params(RunListParams, PageParams),
    responses(
        (status = 200, description = "a page of runs", body = Listed<RunView>),
        ListErrors,
    )
)]
pub(super) async fn list(
    State(s): State<AppState>,
    OriginalUri(uri): OriginalUri,
    ApiQuery(pairs): ApiQuery<Vec<(String, String)>>,
) -> Result<Json<Listed<RunView>>, ApiError> {
    let (filter, window) = runs_query(pairs)?;
    let runs = s.coordinator.runs_page(&filter, window).await?;
    let full = s.coordinator.storage_full();
    Ok(Json(Listed::new(runs, window, &uri, |r| view(r, full))))
}

/// The filter, order and page of a runs list's query.
fn runs_query(pairs: Vec<(String, String)>) -> Result<(RunFilter, Window), ApiError> {
    let mut filter = RunFilter::default();
    let mut page = Page::default();
    let mut seen = std::collections::BTreeSet::new();
    for (key, value) in pairs {
        if !seen.insert(key.clone()) {
            return Err(ApiError::invalid(&key, "is given twice"));
        }
        let number = |v: &str| {
            v.parse::<u64>().map_err(|_| {
                ApiError::invalid(&key, &format!("expected a whole number, found {v:?}"))
            })
        };
        match key.as_str() {
            "limit" => page.limit = Some(number(&value)?.min(usize::MAX as u64) as usize),
            "offset" => page.offset = Some(number(&value)?),
            "status" => {
                filter.status = Some(match value.as_str() {
                    "running" => RunStatus::Running,
                    "paused" => RunStatus::Paused,
                    "finished" => RunStatus::Finished,
                    "failed" => RunStatus::Failed,
                    other => {
                        return Err(ApiError::invalid(
                            "status",
                            &format!(
                                "expected running, paused, finished or failed, found {other:?}"
                            ),
                        ));
                    }
                })
            }
            "tag" | "q" => {
                let most = if key == "tag" { MAX_TAG } else { MAX_QUERY };
                let chars = value.chars().count();
                if chars > most {
                    return Err(ApiError::invalid(
                        &key,
                        &format!("at most {most} characters, found {chars}"),
                    ));
                }
                if key == "tag" {
                    filter.tag = Some(value);
                } else {
                    filter.name = Some(value);
                }
            }
            "sort" => {
                filter.oldest_first = match value.as_str() {
                    "newest" => false,
                    "oldest" => true,
                    other => {
                        return Err(ApiError::invalid(
                            "sort",
                            &format!("expected newest or oldest, found {other:?}"),
                        ));
                    }
                }
            }
            _ => match key.strip_prefix("config.") {
                Some(path) => filter.config.push(config_filter(path, &value)?),
                None => {
                    return Err(ApiError::Invalid(format!(
                        "unknown query parameter {key:?}: expected limit, offset, status, tag, q, sort or config.KEY"
                    )));
                }
            },
        }
    }
    Ok((filter, page.window()?))
}

/// A `config.KEY=VALUE` filter as the store takes it: the JSON path of a
/// key the configuration has, and the value read as that key's type.
fn config_filter(path: &str, raw: &str) -> Result<(String, Value), ApiError> {
    let field = format!("config.{path}");
    // Every key a configuration has is in the default one, filled in.
    let defaults = serde_json::to_value(RunConfig::default()).unwrap_or(Value::Null);
    let at = evolution::experiment::leaf(&defaults, path)
        .ok_or_else(|| ApiError::invalid(&field, "the run configuration has no such key"))?;
    let value = match at {
        Value::Object(_) | Value::Array(_) => {
            return Err(ApiError::invalid(
                &field,
                "is a table or a list, not one value; filter on a key inside it",
            ));
        }
        Value::String(_) => Value::String(raw.to_string()),
        Value::Number(_) => raw
            .parse::<serde_json::Number>()
            .map(Value::Number)
            .map_err(|_| ApiError::invalid(&field, &format!("expected a number, found {raw:?}")))?,
        Value::Bool(_) => match raw {
            "true" => Value::Bool(true),
            "false" => Value::Bool(false),
            _ => {
                return Err(ApiError::invalid(
                    &field,
                    &format!("expected true or false, found {raw:?}"),
                ));
            }
        },
        Value::Null => serde_json::from_str::<Value>(raw)
            .ok()
            .filter(|v| !v.is_object() && !v.is_array())
            .unwrap_or_else(|| Value::String(raw.to_string())),
    };
    Ok((format!("$.{path}"), value))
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
        RunCreateErrors,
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

/// What `PATCH /api/runs/{id}` changes: each field when given.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RunChange {
    /// The run's tags (replacing its tags): each 1–64 characters, no
    /// control characters, at most 32; a tag given twice is kept once.
    tags: Option<Vec<String>>,
    /// A markdown note (replacing the note), at most 64 KiB.
    note: Option<String>,
    /// A longer planned length: the run goes on as if it had been planned
    /// that long (a finished run runs again); 409 if it is not longer than
    /// the planned one, for a failed run, or while or after a last
    /// generation against `training.final_opponents`.
    #[schema(minimum = 1, maximum = 1_000_000)]
    generations: Option<u32>,
}

/// Tag, note or extend a run
#[utoipa::path(
    patch,
    operation_id = "runs_patch",
    path = "/api/runs/{id}",
    tag = "runs",
    security(("token" = [])),
    params(RunIdParam),
    request_body(content = RunChange, content_type = "application/json"),
    responses(
        (status = 200, description = "the run", body = RunView),
        ChangeErrors,
    )
)]
pub(super) async fn patch(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
    body: Result<Json<RunChange>, JsonRejection>,
) -> Result<Json<RunView>, ApiError> {
    let id = parse_id(&id, "run").map(RunId::new)?;
    let Json(change) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let tags = change.tags.map(checked_tags).transpose()?;
    if let Some(note) = &change.note
        && note.len() > MAX_NOTE
    {
        return Err(ApiError::invalid(
            "note",
            &format!("is {} bytes; at most {MAX_NOTE}", note.len()),
        ));
    }
    let missing = || ApiError::NotFound(format!("no run {id}"));
    // The extension first: the change it may refuse leaves nothing changed.
    if let Some(generations) = change.generations {
        s.coordinator
            .extend_run(id, generations)
            .await?
            .ok_or_else(missing)?;
    }
    if tags.is_some() || change.note.is_some() {
        s.coordinator
            .annotate_run(id, tags.as_deref(), change.note.as_deref())
            .await?
            .ok_or_else(missing)?;
    }
    let run = s.coordinator.run(id).await?.ok_or_else(missing)?;
    Ok(Json(view(run, s.coordinator.storage_full())))
}

/// Tags as a run keeps them: each checked, each once, in the order given.
fn checked_tags(tags: Vec<String>) -> Result<Vec<String>, ApiError> {
    let mut kept: Vec<String> = Vec::new();
    for (i, tag) in tags.into_iter().enumerate() {
        let field = format!("tags[{i}]");
        let chars = tag.chars().count();
        if chars == 0 || chars > MAX_TAG {
            return Err(ApiError::invalid(
                &field,
                &format!("must be 1 to {MAX_TAG} characters, found {chars}"),
            ));
        }
        if tag.chars().any(char::is_control) || tag.trim() != tag {
            return Err(ApiError::invalid(
                &field,
                "must hold no control characters nor leading or trailing spaces",
            ));
        }
        if !kept.contains(&tag) {
            kept.push(tag);
        }
    }
    if kept.len() > MAX_TAGS {
        return Err(ApiError::invalid(
            "tags",
            &format!("{} tags; at most {MAX_TAGS}", kept.len()),
        ));
    }
    Ok(kept)
}

/// What `POST /api/runs/{id}/fork` asks for.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct ForkRequest {
    /// The generation whose population the fork starts from.
    #[schema(minimum = 0, maximum = 1_000_000)]
    generation: u32,
    /// Changes to the run's configuration (merged into it, table by
    /// table): training, mutation, fitness, worlds, placement, engine,
    /// `max_ticks`, the length...; not the population size, sensor sectors
    /// or team size.
    #[schema(value_type = Option<Object>)]
    config: Option<Value>,
    /// Its name (default: the run's, marked as a fork).
    name: Option<String>,
}

/// Fork a run
///
/// A new run from one generation of this one: that generation's
/// population, its hall of fame and its ancestor, with this run's history
/// before it inherited, going on under the configuration with the changes
/// given.
#[utoipa::path(
    post,
    operation_id = "runs_fork",
    path = "/api/runs/{id}/fork",
    tag = "runs",
    security(("token" = [])),
    params(RunIdParam),
    request_body(content = ForkRequest, content_type = "application/json"),
    responses(
        (status = 201, description = "the fork", body = RunView),
        ChangeErrors,
    )
)]
pub(super) async fn fork(
    State(s): State<AppState>,
    _: Authorized,
    RunPath(run): RunPath,
    body: Result<Json<ForkRequest>, JsonRejection>,
) -> Result<(StatusCode, Json<RunView>), ApiError> {
    let Json(request) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    fn merge(into: &mut Value, changes: Value) {
        match (into, changes) {
            (Value::Object(a), Value::Object(b)) => {
                for (k, v) in b {
                    merge(a.entry(k).or_insert(Value::Null), v);
                }
            }
            (slot, v) => *slot = v,
        }
    }
    let mut doc = serde_json::to_value(&run.config).unwrap_or(Value::Null);
    if let Some(changes) = request.config {
        if !changes.is_object() {
            return Err(ApiError::invalid(
                "config",
                "expected a JSON object of changes",
            ));
        }
        merge(&mut doc, changes);
    }
    let name = request.name.unwrap_or_else(|| {
        format!(
            "{} (fork of run {} at generation {})",
            run.name, run.id, request.generation
        )
    });
    doc["name"] = Value::String(name);
    let config = run_config(doc)?;
    let id = s
        .coordinator
        .fork_run(run.id, request.generation, config)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {}", run.id)))?;
    let fork = s
        .coordinator
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    Ok((
        StatusCode::CREATED,
        Json(view(fork, s.coordinator.storage_full())),
    ))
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
        (status = 200, description = "a page of statistics", body = Listed<GenerationView>),
        ReadErrors,
    )
)]
pub(super) async fn generations(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    OriginalUri(uri): OriginalUri,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Listed<GenerationView>>, ApiError> {
    let threshold = run.config.population / 2;
    let window = page.window()?;
    let rows = s.coordinator.generations_page(run.id, window).await?;
    Ok(Json(Listed::new(rows, window, &uri, |row| {
        GenerationView::new(row, threshold)
    })))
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
