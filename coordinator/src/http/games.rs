//! Games: a generation's tournament games, one game, and the champion's
//! recorded replays.

use super::openapi::{
    GameId, GenerationParam, PageParams, ReadErrors, ReplayIndex, RequiredGeneration, RunIdParam,
};
use super::{ApiError, ApiPath, ApiQuery, AppState, Listed, Page, RunPath, parse_id, typed};
use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::response::Response;
use serde::Deserialize;
use serde_json::{Value, json};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GamesQuery {
    generation: u32,
    limit: Option<usize>,
    offset: Option<u64>,
}

/// The tournament games of a generation with their results
#[utoipa::path(
    get,
    operation_id = "games_of_generation",
    path = "/api/runs/{id}/games",
    tag = "games",
    params(RunIdParam, RequiredGeneration, PageParams),
    responses(
        (status = 200, description = "a page of games, in (slot, leg) order: {items, total, next}", body = Listed<Value>),
        ReadErrors,
    )
)]
pub(super) async fn of_generation(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    OriginalUri(uri): OriginalUri,
    ApiQuery(q): ApiQuery<GamesQuery>,
) -> Result<Json<Listed<Value>>, ApiError> {
    if q.generation > run.generations_done {
        return Err(ApiError::NotFound(format!(
            "run {} has no generation {} yet (it is at {})",
            run.id, q.generation, run.generations_done
        )));
    }
    let page = Page {
        limit: q.limit,
        offset: q.offset,
    };
    let window = page.window()?;
    let games = s
        .coordinator
        .games_page(run.id, q.generation, window)
        .await?;
    let game = run.config.tournament_game();
    Ok(Json(Listed::new(games, window, &uri, |g| {
        json!({
            "id": g.id, "generation": q.generation, "slot": g.slot, "leg": g.leg,
            "red": g.red, "green": g.green, "seed": g.seed.to_string(),
            "world": run.config.world_spec(g.world), "game": game, "result": g.result,
        })
    })))
}

/// A tournament game with its result
///
/// With the world it was played in, as the run's configuration names it.
#[utoipa::path(
    get,
    operation_id = "games_one",
    path = "/api/games/{id}",
    tag = "games",
    params(GameId),
    responses(
        (status = 200, description = "the game, and the world it was played in as its run names it"),
        ReadErrors,
    )
)]
pub(super) async fn one(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let id = parse_id(&id, "game")?;
    let detail = s
        .coordinator
        .game(crate::game::GameId::new(id))
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no game {id}")))?;
    let g = &detail.game;
    // Through its JSON text, as an earlier release served it: an f32
    // printed as the shortest text that reads back to it.
    let result = g
        .result
        .map(|o| serde_json::to_string(&o).and_then(|text| serde_json::from_str::<Value>(&text)))
        .transpose()
        .map_err(|e| ApiError::Internal(anyhow::Error::new(e).context("the game's result")))?;
    let mut game = json!({
        "id": g.id, "run": detail.run, "generation": detail.generation,
        "slot": g.slot, "leg": g.leg, "red": g.red, "green": g.green,
        "seed": g.seed.to_string(), "result": result, "worker": detail.worker,
        "finished_at": detail.finished_at, "world_index": g.world,
    });
    if let Some(run) = s.coordinator.run(detail.run).await? {
        game["world"] = json!(run.config.world_spec(g.world));
    }
    Ok(Json(game))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ReplayQuery {
    generation: Option<u32>,
    index: Option<u32>,
}

/// The header that names the generation of a replay answered.
const GENERATION_HEADER: &str = "x-evoctf-generation";

/// A recorded replay of one of the champion's two games
///
/// `index` 0: the champion red; 1: green; of `generation` (default: the
/// latest recorded, named in the `x-evoctf-generation` header).
#[utoipa::path(
    get,
    operation_id = "games_replay",
    path = "/api/runs/{id}/replay",
    tag = "games",
    params(RunIdParam, GenerationParam, ReplayIndex),
    responses(
        (status = 200, description = "the replay (Fig. 6): every robot's track and, for one robot, its sensor readings", content_type = "application/json",
            headers(("x-evoctf-generation" = u32, description = "the generation whose champion played it"))),
        ReadErrors,
    )
)]
pub(super) async fn replay(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(q): ApiQuery<ReplayQuery>,
) -> Result<Response, ApiError> {
    let (generation, json) = recorded(&s, &run, &q).await?;
    Ok(of_generation_header(
        typed("application/json", json),
        generation,
    ))
}

/// A recorded replay drawn: the paper's Fig. 6, as the dashboard shows it
///
/// The one drawing of a replay (`dashboard::draw::replay_svg`): the run
/// page plays it by moving its marks to each tick's pose. `index` and
/// `generation` as for the replay itself.
#[utoipa::path(
    get,
    operation_id = "games_replay_svg",
    path = "/api/runs/{id}/replay.svg",
    tag = "games",
    params(RunIdParam, GenerationParam, ReplayIndex),
    responses(
        (status = 200, description = "the drawing", content_type = "image/svg+xml", body = String,
            headers(("x-evoctf-generation" = u32, description = "the generation whose champion played it"))),
        ReadErrors,
    )
)]
pub(super) async fn replay_svg(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(q): ApiQuery<ReplayQuery>,
) -> Result<Response, ApiError> {
    let (generation, json) = recorded(&s, &run, &q).await?;
    let replay: arena::Replay = serde_json::from_slice(&json).map_err(|e| {
        ApiError::Internal(anyhow::anyhow!(
            "run {}: the replay of generation {generation} does not read: {e}",
            run.id
        ))
    })?;
    Ok(of_generation_header(
        typed("image/svg+xml", dashboard::draw::replay_svg(&replay)),
        generation,
    ))
}

/// The replay `q` names, with its generation.
async fn recorded(
    s: &AppState,
    run: &crate::service::read::RunRow,
    q: &ReplayQuery,
) -> Result<(u32, Vec<u8>), ApiError> {
    let index = q.index.unwrap_or(0);
    if index > 1 {
        return Err(ApiError::invalid(
            "index",
            "must be 0 or 1 (the champion's two games)",
        ));
    }
    s.coordinator
        .replay(run.id, q.generation, index)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("run {} has no recorded replay yet", run.id)))
}

fn of_generation_header(mut response: Response, generation: u32) -> Response {
    response
        .headers_mut()
        .insert(GENERATION_HEADER, axum::http::HeaderValue::from(generation));
    response
}
