//! The dashboard's HTML pages and their script (rendered by `dashboard`).

use super::charts::{absolute_points, points};
use super::{ApiError, ApiQuery, AppState, RunPath, champions, typed};
use crate::service::read::{RunFilter, RunRow, Window};
use axum::extract::State;
use axum::response::{Html, Response};
use dashboard::pages::RunCard;

fn card(r: &RunRow) -> RunCard {
    RunCard {
        id: r.id.get(),
        name: r.name.clone(),
        status: r.status.as_str().into(),
        generations_done: r.generations_done,
        generations: r.config.generations,
        population: r.config.population,
        world: evolution::config::world_name(&r.config.world),
        game: r.config.game.summary(),
        training: r.config.training_summary(),
        tags: r.tags.clone(),
        note: r.note.clone(),
    }
}

/// `/?tag=T`: the runs page, of the runs carrying tag `T` if it is given.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct IndexQuery {
    tag: Option<String>,
}

pub(super) async fn index(
    State(s): State<AppState>,
    ApiQuery(q): ApiQuery<IndexQuery>,
) -> Result<Html<String>, ApiError> {
    let filter = RunFilter {
        tag: q.tag.clone(),
        ..RunFilter::default()
    };
    let window = Window {
        limit: super::DEFAULT_PAGE as u32,
        offset: 0,
    };
    let runs = s.coordinator.runs_page(&filter, window).await?;
    let cards: Vec<RunCard> = runs.items.iter().map(card).collect();
    Ok(Html(dashboard::pages::index_html(&cards, q.tag.as_deref())))
}

pub(super) async fn run(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Html<String>, ApiError> {
    let points = points(&s, run.id).await?;
    let champion = champions::latest(&s, &run)
        .await?
        .map(|g| dashboard::draw::network_svg(&g));
    let absolute = absolute_points(&s, run.id).await?;
    let rollbacks: Vec<dashboard::pages::RollbackLine> = s
        .coordinator
        .rollbacks(run.id)
        .await?
        .into_iter()
        .map(|r| dashboard::pages::RollbackLine {
            from: r.from_generation,
            to: r.to_generation,
            worker: r.worker.to_string(),
            reason: r.reason,
            at: r.at,
        })
        .collect();
    Ok(Html(dashboard::pages::run_html(
        &card(&run),
        &dashboard::charts::fitness_svg(&points)?,
        &dashboard::charts::wins_svg(&points, run.config.population)?,
        &dashboard::charts::absolute_svg(&absolute, run.config.generations)?,
        champion.as_deref(),
        &rollbacks,
    )))
}

pub(super) async fn script() -> Response {
    typed("text/javascript", dashboard::pages::SCRIPT)
}
