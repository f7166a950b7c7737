//! The REST API (axum). `router()` builds the whole service as a value, so
//! tests call it with `tower::ServiceExt::oneshot` and no socket.

use crate::service::Coordinator;
use crate::store::{RunRow, RunStatus};
use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use evolution::RunConfig;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::sync::Arc;

/// Largest request body accepted.
pub const MAX_BODY_BYTES: usize = 4 * 1024 * 1024;

pub use crate::error::ApiError;

/// A path parameter whose rejection (say, percent-encoded bytes that are not
/// UTF-8) is the API's JSON error like every other, not axum's plain text.
#[derive(Debug)]
pub struct ApiPath<T>(pub T);

impl<T, S> axum::extract::FromRequestParts<S> for ApiPath<T>
where
    T: serde::de::DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, Self::Rejection> {
        Path::<T>::from_request_parts(parts, state)
            .await
            .map(|Path(t)| ApiPath(t))
            .map_err(|e| ApiError::Invalid(format!("path: {}", e.body_text())))
    }
}

#[derive(Clone, Debug)]
pub struct AppState {
    pub coordinator: Arc<Coordinator>,
    pub token: Option<String>,
}

pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/healthz", get(|| async { Json(json!({"status": "ok"})) }))
        .route("/api/runs", get(list_runs).post(create_run))
        .route("/api/runs/{id}", get(get_run))
        .route("/api/runs/{id}/pause", post(pause_run))
        .route("/api/runs/{id}/resume", post(resume_run))
        .route("/api/runs/{id}/generations", get(generations))
        .route("/api/runs/{id}/champion", get(champion))
        .route("/api/runs/{id}/games", get(games))
        .route("/api/genomes", post(import_genome))
        .route("/api/genomes/{hash}", get(genome))
        .route("/api/workers", get(workers))
        .route("/api/runs/{id}/champion.bin", get(champion_bin))
        .route("/api/runs/{id}/champion.dot", get(champion_dot))
        .route("/api/runs/{id}/champion.svg", get(champion_svg))
        .route("/api/runs/{id}/generations.csv", get(generations_csv))
        .route("/api/runs/{id}/charts/fitness.svg", get(fitness_chart))
        .route("/api/runs/{id}/charts/wins.svg", get(wins_chart))
        .route("/api/events", get(events))
        .route("/api/openapi.json", get(openapi))
        .route("/api/runs/{id}/replay", get(replay))
        .route("/api/runs/{id}/absolute", get(absolute))
        .route("/api/runs/{id}/charts/absolute.svg", get(absolute_chart))
        .route("/api/games/{id}", get(game))
        .route("/metrics", get(metrics))
        .route("/", get(index_page))
        .route("/runs/{id}", get(run_page))
        .route("/static/dashboard.js", get(script))
        .fallback(|| async { ApiError::NotFound("no such endpoint".into()) })
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .with_state(state)
}

fn authorize(state: &AppState, headers: &axum::http::HeaderMap) -> Result<(), ApiError> {
    let Some(token) = &state.token else {
        return Ok(());
    };
    let given = headers
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    if crate::token::bearer_carries(given, token) {
        Ok(())
    } else {
        Err(ApiError::Unauthorized)
    }
}

fn parse_id(raw: &str) -> Result<i64, ApiError> {
    raw.parse::<i64>()
        .ok()
        .filter(|id| *id > 0)
        .ok_or_else(|| ApiError::NotFound(format!("no run {raw:?}")))
}

#[derive(Serialize)]
struct RunView {
    id: i64,
    name: String,
    status: RunStatus,
    generations_done: u32,
    generations: u32,
    population: usize,
    error: Option<String>,
    created_at: String,
    updated_at: String,
    config: RunConfig,
}

fn view(r: RunRow) -> RunView {
    RunView {
        id: r.id,
        name: r.name,
        status: r.status,
        generations_done: r.generations_done,
        generations: r.config.generations,
        population: r.config.population,
        error: r.error,
        created_at: r.created_at,
        updated_at: r.updated_at,
        config: r.config,
    }
}

/// Lists are paginated: `?limit=N&offset=M` (default limit 1000, at most
/// 10000), oldest first.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Page {
    limit: Option<usize>,
    offset: Option<usize>,
}

pub const DEFAULT_PAGE: usize = 1000;
pub const MAX_PAGE: usize = 10_000;

impl Page {
    fn apply<T>(&self, items: Vec<T>) -> Result<Vec<T>, ApiError> {
        let limit = self.limit.unwrap_or(DEFAULT_PAGE);
        if limit == 0 || limit > MAX_PAGE {
            return Err(ApiError::invalid(
                "limit",
                &format!("must be within 1..={MAX_PAGE}, found {limit}"),
            ));
        }
        Ok(items
            .into_iter()
            .skip(self.offset.unwrap_or(0))
            .take(limit)
            .collect())
    }
}

fn page(
    query: Result<Query<Page>, axum::extract::rejection::QueryRejection>,
) -> Result<Page, ApiError> {
    query
        .map(|Query(p)| p)
        .map_err(|e| ApiError::Invalid(e.body_text()))
}

async fn list_runs(
    State(s): State<AppState>,
    query: Result<Query<Page>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<RunView>>, ApiError> {
    let page = page(query)?;
    Ok(Json(
        page.apply(
            s.coordinator
                .store
                .runs()
                .await?
                .into_iter()
                .map(view)
                .collect(),
        )?,
    ))
}

async fn create_run(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
    body: Result<Json<Value>, JsonRejection>,
) -> Result<(StatusCode, Json<RunView>), ApiError> {
    authorize(&s, &headers)?;
    let Json(value) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let config: RunConfig = serde_path_to_error_like(value)?;
    let id = s.coordinator.create_run(config).await?;
    let run = s
        .coordinator
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    Ok((StatusCode::CREATED, Json(view(run))))
}

/// Deserialises a run configuration, naming the offending field.
fn serde_path_to_error_like(value: Value) -> Result<RunConfig, ApiError> {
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

async fn get_run(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    let id = parse_id(&id)?;
    let run = s
        .coordinator
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    Ok(Json(view(run)))
}

async fn set_paused(
    s: AppState,
    headers: axum::http::HeaderMap,
    id: String,
    paused: bool,
) -> Result<Json<RunView>, ApiError> {
    authorize(&s, &headers)?;
    let id = parse_id(&id)?;
    match s.coordinator.set_paused(id, paused).await? {
        None => Err(ApiError::NotFound(format!("no run {id}"))),
        Some(status) if !matches!(status, RunStatus::Running | RunStatus::Paused) => {
            Err(ApiError::Conflict(format!(
                "run {id} is {}; only running or paused runs can be paused or resumed",
                status.as_str()
            )))
        }
        Some(_) => get_run(State(s), ApiPath(id.to_string())).await,
    }
}

async fn pause_run(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    set_paused(s, headers, id, true).await
}

async fn resume_run(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<RunView>, ApiError> {
    set_paused(s, headers, id, false).await
}

async fn generations(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
    query: Result<Query<Page>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let page = page(query)?;
    let id = parse_id(&id)?;
    let run = s
        .coordinator
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    let rows = s.coordinator.store.generations(id).await?;
    let threshold = run.config.population / 2;
    let list: Vec<Value> = rows
        .into_iter()
        .map(|g| {
            let mut v = serde_json::to_value(&g).unwrap_or(Value::Null);
            v["threshold"] = json!(threshold);
            v
        })
        .collect();
    Ok(Json(Value::Array(page.apply(list)?)))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ChampionQuery {
    generation: Option<u32>,
}

/// The champion of a run's generation `generation` (default: the latest
/// finished), with the row that names it.
async fn champion_of(
    s: &AppState,
    id: &str,
    generation: Option<u32>,
) -> Result<(i64, crate::store::GenerationRow, neural::Genome), ApiError> {
    let id = parse_id(id)?;
    s.coordinator
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    let rows = s.coordinator.store.generations(id).await?;
    let row = match generation {
        Some(g) => rows
            .into_iter()
            .find(|r| r.generation == g)
            .ok_or_else(|| {
                ApiError::NotFound(format!("run {id} has no finished generation {g}"))
            })?,
        None => rows.into_iter().last().ok_or_else(|| {
            ApiError::NotFound(format!("run {id} has not finished a generation yet"))
        })?,
    };
    let body = s
        .coordinator
        .store
        .genome(&row.champion)
        .await?
        .ok_or_else(|| {
            ApiError::Internal(anyhow::anyhow!("champion genome {} missing", row.champion))
        })?;
    let genome = neural::Genome::from_json(&body).map_err(|e| ApiError::Internal(e.into()))?;
    Ok((id, row, genome))
}

async fn champion(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
    query: Result<Query<ChampionQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let (id, row, genome) = champion_of(&s, &id, q.generation).await?;
    let doc = neural::GenomeDocument {
        genome,
        meta: Some(neural::Meta {
            id: Some(row.champion.clone()),
            run: Some(id.to_string()),
            generation: Some(u64::from(row.generation)),
            fitness: Some(row.best),
        }),
    };
    Ok((
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        doc.to_json(),
    )
        .into_response())
}

/// The champion in its compact form (`proto::genome_to_compact`), what
/// `libevoctf` loads on a robot (docs/ROBOT.md).
async fn champion_bin(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
    query: Result<Query<ChampionQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let (_, _, genome) = champion_of(&s, &id, q.generation).await?;
    Ok((
        [(
            axum::http::header::CONTENT_TYPE,
            proto::COMPACT_GENOME_MEDIA_TYPE,
        )],
        proto::genome_to_compact(&genome),
    )
        .into_response())
}

async fn genome(
    State(s): State<AppState>,
    ApiPath(hash): ApiPath<String>,
) -> Result<Response, ApiError> {
    if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(ApiError::NotFound(format!(
            "no genome {hash:?} (ids are 64 hex digits)"
        )));
    }
    let body = s
        .coordinator
        .store
        .genome(&hash)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no genome {hash}")))?;
    Ok((
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        body,
    )
        .into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GamesQuery {
    generation: u32,
    limit: Option<usize>,
    offset: Option<usize>,
}

/// The tournament games of one generation, with their results once in.
async fn games(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
    query: Result<Query<GamesQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let id = parse_id(&id)?;
    let run = s
        .coordinator
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
    if q.generation > run.generations_done {
        return Err(ApiError::NotFound(format!(
            "run {id} has no generation {} yet (it is at {})",
            q.generation, run.generations_done
        )));
    }
    let games = Page {
        limit: q.limit,
        offset: q.offset,
    }
    .apply(s.coordinator.store.games(id, q.generation).await?)?;
    Ok(Json(Value::Array(
        games
            .into_iter()
            .map(|g| {
                json!({
                    "id": g.id, "generation": q.generation, "slot": g.slot, "leg": g.leg,
                    "red": g.red, "green": g.green, "seed": g.seed.to_string(),
                    "world": run.config.world_spec(g.world), "game": run.config.game, "result": g.result,
                })
            })
            .collect(),
    )))
}

/// Every worker that ever joined, with the results accepted from it.
async fn workers(
    State(s): State<AppState>,
    query: Result<Query<Page>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let page = page(query)?;
    let connected = s.coordinator.workers_connected();
    let list = page.apply(s.coordinator.store.workers().await?)?;
    Ok(Json(json!({"connected": connected, "workers": list})))
}

// --- dashboard, charts, exports, events, metrics ---------------------------

use axum::response::Html;
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use dashboard::charts::GenerationPoint;
use dashboard::pages::RunCard;

fn card(r: &RunRow) -> RunCard {
    RunCard {
        id: r.id,
        name: r.name.clone(),
        status: r.status.as_str().into(),
        generations_done: r.generations_done,
        generations: r.config.generations,
        population: r.config.population,
        world: evolution::config::world_name(&r.config.world),
        training: r.config.training_summary(),
    }
}

async fn run_or_404(s: &AppState, id: &str) -> Result<RunRow, ApiError> {
    let id = parse_id(id)?;
    s.coordinator
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))
}

async fn points(s: &AppState, id: i64) -> Result<Vec<GenerationPoint>, ApiError> {
    Ok(s.coordinator
        .store
        .generations(id)
        .await?
        .into_iter()
        .map(|g| GenerationPoint {
            generation: g.generation,
            best: g.best,
            mean: g.mean,
            poorest: g.poorest,
            wins: g.wins,
            positive: g.positive,
        })
        .collect())
}

/// The latest champion genome of a run, if a generation has finished.
async fn latest_champion(s: &AppState, id: i64) -> Result<Option<neural::Genome>, ApiError> {
    let Some(last) = s
        .coordinator
        .store
        .generations(id)
        .await?
        .into_iter()
        .last()
    else {
        return Ok(None);
    };
    let body = s
        .coordinator
        .store
        .genome(&last.champion)
        .await?
        .ok_or_else(|| {
            ApiError::Internal(anyhow::anyhow!("champion genome {} missing", last.champion))
        })?;
    Ok(Some(
        neural::Genome::from_json(&body).map_err(|e| ApiError::Internal(e.into()))?,
    ))
}

fn svg(body: String) -> Response {
    ([(axum::http::header::CONTENT_TYPE, "image/svg+xml")], body).into_response()
}

async fn fitness_chart(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let run = run_or_404(&s, &id).await?;
    Ok(svg(dashboard::charts::fitness_svg(
        &points(&s, run.id).await?,
    )?))
}

async fn wins_chart(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let run = run_or_404(&s, &id).await?;
    Ok(svg(dashboard::charts::wins_svg(
        &points(&s, run.id).await?,
        run.config.population,
    )?))
}

async fn champion_svg(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let run = run_or_404(&s, &id).await?;
    let genome = latest_champion(&s, run.id).await?.ok_or_else(|| {
        ApiError::NotFound(format!("run {} has not finished a generation yet", run.id))
    })?;
    Ok(svg(dashboard::draw::network_svg(&genome)))
}

async fn champion_dot(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let run = run_or_404(&s, &id).await?;
    let genome = latest_champion(&s, run.id).await?.ok_or_else(|| {
        ApiError::NotFound(format!("run {} has not finished a generation yet", run.id))
    })?;
    Ok((
        [(axum::http::header::CONTENT_TYPE, "text/vnd.graphviz")],
        dashboard::draw::network_dot(&genome),
    )
        .into_response())
}

async fn generations_csv(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let run = run_or_404(&s, &id).await?;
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
    Ok(([(axum::http::header::CONTENT_TYPE, "text/csv")], csv).into_response())
}

async fn index_page(State(s): State<AppState>) -> Result<Html<String>, ApiError> {
    let runs: Vec<RunCard> = s.coordinator.store.runs().await?.iter().map(card).collect();
    Ok(Html(dashboard::pages::index_html(&runs)))
}

async fn run_page(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Html<String>, ApiError> {
    let run = run_or_404(&s, &id).await?;
    let points = points(&s, run.id).await?;
    let champion = latest_champion(&s, run.id)
        .await?
        .map(|g| dashboard::draw::network_svg(&g));
    let absolute = absolute_points(&s, run.id).await?;
    Ok(Html(dashboard::pages::run_html(
        &card(&run),
        &dashboard::charts::fitness_svg(&points)?,
        &dashboard::charts::wins_svg(&points, run.config.population)?,
        &dashboard::charts::absolute_svg(&absolute, run.config.generations)?,
        champion.as_deref(),
    )))
}

async fn script() -> Response {
    (
        [(axum::http::header::CONTENT_TYPE, "text/javascript")],
        dashboard::pages::SCRIPT,
    )
        .into_response()
}

/// Server-sent events: `generation` (a generation closed) and `run` (a run
/// changed state), one JSON object per event.
async fn events(
    State(s): State<AppState>,
) -> Sse<impl tokio_stream::Stream<Item = Result<SseEvent, std::convert::Infallible>>> {
    use tokio_stream::StreamExt;
    let stream = tokio_stream::wrappers::BroadcastStream::new(s.coordinator.events.subscribe())
        .filter_map(|e| {
            // A lagging watcher skips what it missed; the page refetches anyway.
            let e = e.ok()?;
            Some(Ok(
                SseEvent::default().data(serde_json::to_string(&e).unwrap_or_default())
            ))
        });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

/// Prometheus metrics in the text exposition format.
async fn metrics(State(s): State<AppState>) -> Result<Response, ApiError> {
    use std::sync::atomic::Ordering::Relaxed;
    let c = &s.coordinator.counters;
    let generations = c.generations.load(Relaxed);
    let mean = if generations > 0 {
        c.generation_ms.load(Relaxed) as f64 / generations as f64 / 1000.0
    } else {
        0.0
    };
    let metrics: [(&str, &str, &str, String); 10] = [
        (
            "evoctf_games_total",
            "counter",
            "Game results accepted.",
            c.games_accepted.load(Relaxed).to_string(),
        ),
        (
            "evoctf_duplicate_results_total",
            "counter",
            "Duplicate results that agreed.",
            c.duplicates.load(Relaxed).to_string(),
        ),
        (
            "evoctf_determinism_violations_total",
            "counter",
            "Duplicate results that disagreed.",
            c.violations.load(Relaxed).to_string(),
        ),
        (
            "evoctf_rejected_results_total",
            "counter",
            "Results rejected.",
            c.rejected.load(Relaxed).to_string(),
        ),
        (
            "evoctf_leases_expired_total",
            "counter",
            "Leases that expired.",
            c.leases_expired.load(Relaxed).to_string(),
        ),
        (
            "evoctf_leases_outstanding",
            "gauge",
            "Games leased and not yet reported.",
            s.coordinator.leases_outstanding().to_string(),
        ),
        (
            "evoctf_workers_connected",
            "gauge",
            "Workers seen within a lease period.",
            s.coordinator.workers_connected().to_string(),
        ),
        (
            "evoctf_generations_total",
            "counter",
            "Generations closed by this process.",
            generations.to_string(),
        ),
        (
            "evoctf_generation_duration_seconds_mean",
            "gauge",
            "Mean generation duration in this process.",
            mean.to_string(),
        ),
        (
            "evoctf_games_per_second",
            "gauge",
            "Results accepted per second over the last minute.",
            s.coordinator.games_per_second().to_string(),
        ),
    ];
    let mut out = String::new();
    for (name, kind, help, value) in metrics {
        out.push_str(&format!(
            "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n"
        ));
    }
    Ok((
        [(
            axum::http::header::CONTENT_TYPE,
            "text/plain; version=0.0.4",
        )],
        out,
    )
        .into_response())
}

/// Imports a genome (`evoctf-genome/1`, validated); answers its id, which a
/// run configuration's `seed_genomes` can name.
async fn import_genome(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
    body: Result<axum::body::Bytes, axum::extract::rejection::BytesRejection>,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    authorize(&s, &headers)?;
    let body = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let body = std::str::from_utf8(&body)
        .map_err(|_| ApiError::Invalid("genome: the body is not UTF-8 text".into()))?;
    let doc = neural::GenomeDocument::from_json(body)
        .map_err(|e| ApiError::Invalid(format!("genome: {e}")))?;
    let id = s.coordinator.store.put_genome(&doc.genome).await?;
    Ok((
        StatusCode::CREATED,
        Json(
            json!({"id": id, "inputs": doc.genome.inputs(), "neurons": doc.genome.neuron_count(), "connections": doc.genome.connection_count()}),
        ),
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ReplayQuery {
    generation: Option<u32>,
    index: Option<u32>,
}

/// A recorded replay of one of the champion's two games (`index` 0: the
/// champion red; 1: green) of `generation` (default: the latest recorded).
async fn replay(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
    query: Result<Query<ReplayQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let run = run_or_404(&s, &id).await?;
    let index = q.index.unwrap_or(0);
    if index > 1 {
        return Err(ApiError::invalid(
            "index",
            "must be 0 or 1 (the champion's two games)",
        ));
    }
    let (_, json) = s
        .coordinator
        .store
        .replay(run.id, q.generation, index)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("run {} has no recorded replay yet", run.id)))?;
    Ok((
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        json,
    )
        .into_response())
}

async fn absolute(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let run = run_or_404(&s, &id).await?;
    Ok(Json(
        serde_json::to_value(s.coordinator.store.absolute(run.id).await?).unwrap_or(Value::Null),
    ))
}

async fn absolute_chart(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let run = run_or_404(&s, &id).await?;
    let points = absolute_points(&s, run.id).await?;
    Ok(svg(dashboard::charts::absolute_svg(
        &points,
        run.config.generations,
    )?))
}

async fn game(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let id: i64 = id
        .parse()
        .ok()
        .filter(|i| *i > 0)
        .ok_or_else(|| ApiError::NotFound(format!("no game {id:?}")))?;
    let mut game = s
        .coordinator
        .store
        .game(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no game {id}")))?;
    // The world the game was played in, as the run's configuration names it.
    let run = game["run"].as_i64().unwrap_or_default();
    let index = game["world_index"].as_u64().unwrap_or_default() as usize;
    if let Some(run) = s.coordinator.store.run(run).await? {
        game["world"] = json!(run.config.world_spec(index));
    }
    Ok(Json(game))
}

/// The OpenAPI document of this API (kept true by a test that calls every
/// path it lists).
pub const OPENAPI: &str = include_str!("openapi.json");

async fn openapi() -> Response {
    (
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        OPENAPI,
    )
        .into_response()
}

async fn absolute_points(
    s: &AppState,
    run: i64,
) -> Result<Vec<dashboard::charts::AbsolutePoint>, ApiError> {
    Ok(s.coordinator
        .store
        .absolute(run)
        .await?
        .iter()
        .map(|a| dashboard::charts::AbsolutePoint {
            generation: a.generation,
            win_rate: a.win_rate,
            low: a.ci95[0],
            high: a.ci95[1],
        })
        .collect())
}
