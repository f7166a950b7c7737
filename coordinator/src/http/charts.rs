//! The run's charts as SVG: Fig. 5 (fitness, wins) and absolute fitness.

use super::openapi::{ReadErrors, RunIdParam};
use super::{ApiError, ApiQuery, AppState, RunPath, typed};
use crate::game::RunId;
use crate::service::read::{AbsoluteRow, GenerationRow};
use crate::store::PointRow;
use axum::extract::State;
use axum::response::Response;
use dashboard::charts::{AbsolutePoint, GenerationPoint};

/// A generation's statistics as the charts take them.
pub(super) fn point(g: &GenerationRow) -> GenerationPoint {
    GenerationPoint {
        generation: g.generation,
        best: g.best,
        mean: g.mean,
        poorest: g.poorest,
        wins: g.wins,
        positive: g.positive,
    }
}

/// An absolute-fitness measurement as the charts take it.
pub(super) fn absolute_point(a: &AbsoluteRow) -> AbsolutePoint {
    AbsolutePoint {
        generation: a.generation,
        win_rate: a.win_rate,
        low: a.ci95[0],
        high: a.ci95[1],
    }
}

fn point_of(g: &PointRow) -> GenerationPoint {
    GenerationPoint {
        generation: g.generation,
        best: g.best,
        mean: g.mean,
        poorest: g.poorest,
        wins: g.wins,
        positive: g.positive,
    }
}

/// Every finished generation's statistics.
pub(super) async fn points(s: &AppState, run: RunId) -> Result<Vec<GenerationPoint>, ApiError> {
    Ok(s.coordinator
        .generation_points(run, 0, u32::MAX, 0)
        .await?
        .points
        .iter()
        .map(point_of)
        .collect())
}

/// The statistics of generations `from..=to` as a chart draws them:
/// thinned by the store to at most [`dashboard::charts::MAX_DRAWN`], with
/// the last generation they cover. A long run's chart reads a few hundred
/// rows, not one a generation.
pub(super) async fn drawn(
    s: &AppState,
    run: RunId,
    from: u32,
    to: u32,
) -> Result<(Vec<GenerationPoint>, Option<u32>), ApiError> {
    let most = dashboard::charts::MAX_DRAWN as u32;
    let p = s.coordinator.generation_points(run, from, to, most).await?;
    Ok((p.points.iter().map(point_of).collect(), p.last))
}

/// What a view of a run's chart draws: the points thinned in the store,
/// or, for a moving average (over every generation in view), all of them.
async fn viewed(
    s: &AppState,
    run: RunId,
    view: &mut dashboard::charts::View,
) -> Result<Vec<GenerationPoint>, ApiError> {
    let (from, to) = (view.from.unwrap_or(0), view.to.unwrap_or(u32::MAX));
    if view.smooth > 1 {
        let p = s.coordinator.generation_points(run, from, to, 0).await?;
        return Ok(p.points.iter().map(point_of).collect());
    }
    let (points, last) = drawn(s, run, from, to).await?;
    view.last = last;
    Ok(points)
}

pub(super) async fn absolute_points(
    s: &AppState,
    run: RunId,
) -> Result<Vec<AbsolutePoint>, ApiError> {
    Ok(s.coordinator
        .absolute(run)
        .await?
        .iter()
        .map(absolute_point)
        .collect())
}

/// Fig. 5 top: fitness per generation
#[utoipa::path(
    get,
    operation_id = "charts_fitness",
    path = "/api/runs/{id}/charts/fitness.svg",
    tag = "charts",
    params(RunIdParam, ViewQuery),
    responses(
        (status = 200, description = "the chart", content_type = "image/svg+xml", body = String),
        ReadErrors,
    )
)]
pub(super) async fn fitness(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(view): ApiQuery<ViewQuery>,
) -> Result<Response, ApiError> {
    let mut view = view.view()?;
    let points = viewed(&s, run.id, &mut view).await?;
    let svg = dashboard::charts::fitness_svg_in(&points, view)?;
    Ok(typed("image/svg+xml", svg))
}

/// How a Fig. 5 chart is looked at: `smooth` (a moving average over that
/// many generations, the raw values faint behind; 1 to 1000, default 1)
/// and the generations `from`..=`to` (each end open when not given).
#[derive(serde::Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub(super) struct ViewQuery {
    /// Generations a moving average spans (1: none).
    #[param(minimum = 1, maximum = 1000)]
    smooth: Option<u32>,
    /// The first generation shown.
    #[param(minimum = 0, maximum = 1_000_000)]
    from: Option<u32>,
    /// The last generation shown (before `from`: none is).
    #[param(minimum = 0, maximum = 1_000_000)]
    to: Option<u32>,
}

impl ViewQuery {
    fn view(&self) -> Result<dashboard::charts::View, ApiError> {
        let smooth = self.smooth.unwrap_or(1);
        if !(1..=1000).contains(&smooth) {
            return Err(ApiError::invalid(
                "smooth",
                &format!("must be within 1..=1000, found {smooth}"),
            ));
        }
        for (name, end) in [("from", self.from), ("to", self.to)] {
            if let Some(g) = end.filter(|g| *g > 1_000_000) {
                return Err(ApiError::invalid(
                    name,
                    &format!("must be within 0..=1000000 (a run's generations), found {g}"),
                ));
            }
        }
        Ok(dashboard::charts::View {
            smooth,
            from: self.from,
            to: self.to,
            last: None,
        })
    }
}

/// Fig. 5 bottom: wins per generation with the P/2 threshold
#[utoipa::path(
    get,
    operation_id = "charts_wins",
    path = "/api/runs/{id}/charts/wins.svg",
    tag = "charts",
    params(RunIdParam, ViewQuery),
    responses(
        (status = 200, description = "the chart", content_type = "image/svg+xml", body = String),
        ReadErrors,
    )
)]
pub(super) async fn wins(
    State(s): State<AppState>,
    RunPath(run): RunPath,
    ApiQuery(view): ApiQuery<ViewQuery>,
) -> Result<Response, ApiError> {
    let mut view = view.view()?;
    let points = viewed(&s, run.id, &mut view).await?;
    let svg = dashboard::charts::wins_svg_in(&points, run.config.population, view)?;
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
