//! The run's charts as SVG: Fig. 5 (fitness, wins) and absolute fitness.

use super::openapi::{ReadErrors, RunIdParam};
use super::{ApiError, AppState, RunPath, typed};
use crate::game::RunId;
use axum::extract::State;
use axum::response::Response;
use dashboard::charts::{AbsolutePoint, GenerationPoint};

pub(super) async fn points(s: &AppState, run: RunId) -> Result<Vec<GenerationPoint>, ApiError> {
    Ok(s.coordinator
        .generations(run)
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

pub(super) async fn absolute_points(
    s: &AppState,
    run: RunId,
) -> Result<Vec<AbsolutePoint>, ApiError> {
    Ok(s.coordinator
        .absolute(run)
        .await?
        .iter()
        .map(|a| AbsolutePoint {
            generation: a.generation,
            win_rate: a.win_rate,
            low: a.ci95[0],
            high: a.ci95[1],
        })
        .collect())
}

/// Fig. 5 top: fitness per generation
#[utoipa::path(
    get,
    operation_id = "charts_fitness",
    path = "/api/runs/{id}/charts/fitness.svg",
    tag = "charts",
    params(RunIdParam),
    responses(
        (status = 200, description = "the chart", content_type = "image/svg+xml", body = String),
        ReadErrors,
    )
)]
pub(super) async fn fitness(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Response, ApiError> {
    let svg = dashboard::charts::fitness_svg(&points(&s, run.id).await?)?;
    Ok(typed("image/svg+xml", svg))
}

/// Fig. 5 bottom: wins per generation with the P/2 threshold
#[utoipa::path(
    get,
    operation_id = "charts_wins",
    path = "/api/runs/{id}/charts/wins.svg",
    tag = "charts",
    params(RunIdParam),
    responses(
        (status = 200, description = "the chart", content_type = "image/svg+xml", body = String),
        ReadErrors,
    )
)]
pub(super) async fn wins(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Response, ApiError> {
    let svg = dashboard::charts::wins_svg(&points(&s, run.id).await?, run.config.population)?;
    Ok(typed("image/svg+xml", svg))
}

/// Absolute fitness: the champion's win rate against the KB controller
#[utoipa::path(
    get,
    operation_id = "charts_absolute",
    path = "/api/runs/{id}/charts/absolute.svg",
    tag = "charts",
    params(RunIdParam),
    responses(
        (status = 200, description = "the chart", content_type = "image/svg+xml", body = String),
        ReadErrors,
    )
)]
pub(super) async fn absolute(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Response, ApiError> {
    let points = absolute_points(&s, run.id).await?;
    let svg = dashboard::charts::absolute_svg(&points, run.config.generations)?;
    Ok(typed("image/svg+xml", svg))
}
