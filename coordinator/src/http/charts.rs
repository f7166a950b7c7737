//! The run's charts as SVG: Fig. 5 (fitness, wins) and absolute fitness.

use super::openapi::{ReadErrors, RunIdParam};
use super::{ApiError, ApiQuery, AppState, RunPath, typed};
use crate::game::RunId;
use crate::service::read::{AbsoluteRow, GenerationRow};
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

pub(super) async fn points(s: &AppState, run: RunId) -> Result<Vec<GenerationPoint>, ApiError> {
    Ok(s.coordinator
        .generations(run)
        .await?
        .iter()
        .map(point)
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
    let svg = dashboard::charts::fitness_svg_in(&points(&s, run.id).await?, view.view()?)?;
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
    let svg = dashboard::charts::wins_svg_in(
        &points(&s, run.id).await?,
        run.config.population,
        view.view()?,
    )?;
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
