//! Runs: list, create, read, pause, resume and delete; their statistics
//! and absolute fitness.

use super::{ApiError, ApiPath, ApiQuery, AppState, Authorized, Page, RunPath, parse_id, typed};
use crate::store::{RunRow, RunStatus};
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;
use axum::http::StatusCode;
use axum::response::Response;
use evolution::RunConfig;
use serde::Serialize;
use serde_json::{Value, json};

#[derive(Serialize)]
pub(super) struct RunView {
    id: i64,
    name: String,
    /// The stored status, or `waiting_for_storage` for a running run while
    /// the database's disk is full.
    status: Value,
    generations_done: u32,
    generations: u32,
    population: usize,
    error: Option<String>,
    created_at: String,
    updated_at: String,
    config: RunConfig,
}

fn view(r: RunRow, storage_full: bool) -> RunView {
    let status = if storage_full && r.status == RunStatus::Running {
        json!("waiting_for_storage")
    } else {
        json!(r.status)
    };
    RunView {
        id: r.id,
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

pub(super) async fn list(
    State(s): State<AppState>,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Vec<RunView>>, ApiError> {
    let runs = s.coordinator.store.runs().await?;
    let full = s.coordinator.storage_full();
    Ok(Json(page.apply(
        runs.into_iter().map(|r| view(r, full)).collect(),
    )?))
}

pub(super) async fn create(
    State(s): State<AppState>,
    _: Authorized,
    body: Result<Json<Value>, JsonRejection>,
) -> Result<(StatusCode, Json<RunView>), ApiError> {
    let Json(value) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let id = s.coordinator.create_run(run_config(value)?).await?;
    let run = s
        .coordinator
        .store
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

pub(super) async fn get(State(s): State<AppState>, RunPath(run): RunPath) -> Json<RunView> {
    Json(view(run, s.coordinator.storage_full()))
}

pub(super) async fn pause(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    set_paused(s, &id, true).await
}

pub(super) async fn resume(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    set_paused(s, &id, false).await
}

/// Deletes a paused, finished or failed run and what is stored of it; a
/// running run must be paused first (409).
pub(super) async fn delete(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let id = parse_id(&id, "run")?;
    let deleted = s
        .coordinator
        .delete_run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    Ok(Json(json!({
        "deleted": id,
        "games": deleted.games,
        "genomes": deleted.genomes,
        "bytes_freed": deleted.bytes_freed,
    })))
}

async fn set_paused(s: AppState, id: &str, paused: bool) -> Result<Json<RunView>, ApiError> {
    let id = parse_id(id, "run")?;
    match s.coordinator.set_paused(id, paused).await? {
        None => Err(ApiError::NotFound(format!("no run {id}"))),
        Some(status) if !matches!(status, RunStatus::Running | RunStatus::Paused) => {
            Err(ApiError::Conflict(format!(
                "run {id} is {}; only running or paused runs can be paused or resumed",
                status.as_str()
            )))
        }
        Some(_) => {
            let run = s.coordinator.store.run(id).await?;
            let full = s.coordinator.storage_full();
            run.map(|r| Json(view(r, full)))
                .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))
        }
    }
}

pub(super) async fn generations(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Value>, ApiError> {
    let threshold = run.config.population / 2;
    let list: Vec<Value> = s
        .coordinator
        .store
        .generations(run.id)
        .await?
        .into_iter()
        .map(|g| {
            let mut v = serde_json::to_value(&g).unwrap_or(Value::Null);
            v["threshold"] = json!(threshold);
            v
        })
        .collect();
    Ok(Json(Value::Array(page.apply(list)?)))
}

pub(super) async fn generations_csv(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Response, ApiError> {
    let mut csv =
        String::from("generation,best,mean,poorest,wins,positive,threshold,champion,duration_ms\n");
    for g in s.coordinator.store.generations(run.id).await? {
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

/// Absolute-fitness measurements (the champion against KB).
/// The run's rollbacks, oldest first.
pub(super) async fn rollbacks(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Json<Value>, ApiError> {
    let rows = s.coordinator.store.rollbacks(run.id).await?;
    Ok(Json(serde_json::to_value(rows).unwrap_or(Value::Null)))
}

pub(super) async fn absolute(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Json<Value>, ApiError> {
    let rows = s.coordinator.store.absolute(run.id).await?;
    Ok(Json(serde_json::to_value(rows).unwrap_or(Value::Null)))
}
