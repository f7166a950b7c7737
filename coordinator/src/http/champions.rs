//! A run's champion: as `evoctf-genome/1`, in its compact form, as
//! Graphviz and as the paper's Fig. 2.

use super::openapi::{GenerationParam, ReadErrors, RunIdParam};
use super::schemas::{Binary, GenomeSchema};
use super::{ApiError, ApiQuery, AppState, RunPath, typed};
use crate::service::read::{GenerationRow, RunRow};
use axum::extract::State;
use axum::response::Response;
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ChampionQuery {
    generation: Option<u32>,
}

/// The champion of `generation` (default: the latest finished), with the
/// row that names it.
async fn champion_of(
    s: &AppState,
    run: &RunRow,
    generation: Option<u32>,
) -> Result<(GenerationRow, neural::Genome), ApiError> {
    // One row, not the run's history: the run page asks at every view.
    let row = match generation {
        Some(g) => s.coordinator.generation(run.id, g).await?.ok_or_else(|| {
            ApiError::NotFound(format!("run {} has no finished generation {g}", run.id))
        })?,
        None => s
            .coordinator
            .latest_generation(run.id)
            .await?
            .ok_or_else(|| {
                ApiError::NotFound(format!("run {} has not finished a generation yet", run.id))
            })?,
    };
    let genome = s.coordinator.genome(&row.champion).await?.ok_or_else(|| {
        ApiError::Internal(anyhow::anyhow!("champion genome {} missing", row.champion))
    })?;
    Ok((row, genome))
}

/// The latest champion, if a generation has finished (for the pages).
pub(super) async fn latest(s: &AppState, run: &RunRow) -> Result<Option<neural::Genome>, ApiError> {
    match champion_of(s, run, None).await {
        Ok((_, genome)) => Ok(Some(genome)),
        Err(ApiError::NotFound(_)) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The champion genome
#[utoipa::path(
    get,
    operation_id = "champions_json",
    path = "/api/runs/{id}/champion",
    tag = "champions",
    params(RunIdParam, GenerationParam),
    responses(
        (status = 200, description = "evoctf-genome/1, with its meta", body = GenomeSchema),
        ReadErrors,
    )
)]
pub(super) async fn json(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(q): ApiQuery<ChampionQuery>,
) -> Result<Response, ApiError> {
    let (row, genome) = champion_of(&s, &run, q.generation).await?;
    let doc = neural::GenomeDocument {
        genome,
        meta: Some(neural::Meta {
            id: Some(row.champion.to_string()),
            run: Some(run.id.to_string()),
            generation: Some(u64::from(row.generation)),
            fitness: Some(row.best),
            // Engine 1 goes unsaid, as before engines existed.
            engine: Some(run.config.game.engine).filter(|&e| e != arena::Engine::V1),
        }),
    };
    Ok(typed("application/json", doc.to_json()))
}

/// The champion genome in its compact form, for libevoctf on a robot
///
/// Protobuf `evoctf.v1.Genome` (`proto::champion_to_compact`), what
/// `libevoctf` loads on a robot (docs/ROBOT.md), with the engine of the
/// run (absent for engine 1).
#[utoipa::path(
    get,
    operation_id = "champions_compact",
    path = "/api/runs/{id}/champion.bin",
    tag = "champions",
    params(RunIdParam, GenerationParam),
    responses(
        (status = 200, description = "the compact genome", content_type = "application/x-evoctf-genome", body = Binary),
        ReadErrors,
    )
)]
pub(super) async fn compact(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(q): ApiQuery<ChampionQuery>,
) -> Result<Response, ApiError> {
    let (_, genome) = champion_of(&s, &run, q.generation).await?;
    Ok(typed(
        proto::COMPACT_GENOME_MEDIA_TYPE,
        proto::champion_to_compact(&genome, run.config.game.engine),
    ))
}

/// The champion drawn like the paper's Fig. 2
///
/// Of `generation` (default: the latest finished), as the JSON and compact
/// forms are.
#[utoipa::path(
    get,
    operation_id = "champions_svg",
    path = "/api/runs/{id}/champion.svg",
    tag = "champions",
    params(RunIdParam, GenerationParam),
    responses(
        (status = 200, description = "the network", content_type = "image/svg+xml", body = String),
        ReadErrors,
    )
)]
pub(super) async fn svg(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(q): ApiQuery<ChampionQuery>,
) -> Result<Response, ApiError> {
    let (_, genome) = champion_of(&s, &run, q.generation).await?;
    Ok(typed(
        "image/svg+xml",
        dashboard::draw::network_svg(&genome),
    ))
}

/// The champion as Graphviz
///
/// Of `generation` (default: the latest finished), as the JSON and compact
/// forms are.
#[utoipa::path(
    get,
    operation_id = "champions_dot",
    path = "/api/runs/{id}/champion.dot",
    tag = "champions",
    params(RunIdParam, GenerationParam),
    responses(
        (status = 200, description = "the network", content_type = "text/vnd.graphviz", body = String),
        ReadErrors,
    )
)]
pub(super) async fn dot(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(q): ApiQuery<ChampionQuery>,
) -> Result<Response, ApiError> {
    let (_, genome) = champion_of(&s, &run, q.generation).await?;
    Ok(typed(
        "text/vnd.graphviz",
        dashboard::draw::network_dot(&genome),
    ))
}
