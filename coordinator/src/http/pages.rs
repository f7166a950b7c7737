//! The dashboard's HTML pages and their script (rendered by `dashboard`).

use super::charts::{absolute_points, points};
use super::{ApiError, ApiPath, ApiQuery, AppState, RunPath, champions, typed};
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
        forked_from: r.forked_from.map(|(run, g)| (run.get(), g)),
        error: r.error.clone(),
    }
}

/// `/experiments/{id}?seeds=1`: the experiment page, every seed drawn
/// with `seeds`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ExperimentQuery {
    seeds: Option<u8>,
}

pub(super) async fn experiment(
    State(s): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<ExperimentQuery>,
) -> Result<Html<String>, ApiError> {
    use arena::evaluation::Tally;
    use dashboard::pages::{ArmLine, ArmRun, Pooled};
    use dashboard::results::{AbsoluteSeries, ArmSeries, Fig8Group};
    let e = super::experiments::find(&s, &id).await?;
    let c = super::experiments::curves(&s, &e).await?;
    let seeds_shown = q.seeds.unwrap_or(0) > 0;
    let pooled = |t: Tally| -> Option<Pooled> {
        (t.games() > 0).then(|| {
            let (lo, hi) = t.ci95();
            Pooled {
                wins: t.wins,
                losses: t.losses,
                draws: t.draws,
                win_rate: t.win_rate(),
                ci95: [lo, hi],
            }
        })
    };
    let add = |t: &mut Tally, wins: u32, losses: u32, draws: u32| {
        t.wins += wins;
        t.losses += losses;
        t.draws += draws;
    };
    let mut lines = Vec::new();
    let mut series = Vec::new();
    let mut absolute = Vec::new();
    let mut fig8 = vec![dashboard::results::paper_fig8()];
    for (label, runs) in &c.arms {
        let name = if label.is_empty() {
            e.name.clone()
        } else {
            label.clone()
        };
        let latest = |f: fn(&crate::service::read::GenerationRow) -> f64| {
            let at: Vec<f64> = runs
                .iter()
                .filter_map(|(_, g, _, _)| g.last().map(f))
                .collect();
            (!at.is_empty()).then(|| at.iter().sum::<f64>() / at.len() as f64)
        };
        // Each seed's latest absolute-fitness measurement, pooled; and the
        // §V-C evaluations that are in, pooled (own world; unseen worlds).
        let (mut latest_absolute, mut own, mut unseen) =
            (Tally::default(), Tally::default(), Tally::default());
        let mut evaluated = 0;
        for (_, _, a, v) in runs {
            if let Some(a) = a.last() {
                add(&mut latest_absolute, a.wins, a.losses, a.draws);
            }
            evaluated += usize::from(!v.is_empty());
            for w in v {
                let into = if w.world == 0 { &mut own } else { &mut unseen };
                add(into, w.wins, w.losses, w.draws);
            }
        }
        let group = |label: String, t: Tally| Fig8Group {
            label,
            wins: t.wins,
            losses: t.losses,
            draws: t.draws,
        };
        if own.games() > 0 {
            fig8.push(group(format!("{name}, own world"), own));
            if unseen.games() > 0 {
                fig8.push(group(format!("{name}, unseen"), unseen));
            }
        } else if latest_absolute.games() > 0 {
            fig8.push(group(format!("{name} (latest absolute)"), latest_absolute));
        }
        lines.push(ArmLine {
            label: label.clone(),
            runs: runs
                .iter()
                .map(|(r, _, _, _)| ArmRun {
                    id: r.id.get(),
                    seed: r.config.seed,
                    status: r.status.as_str().into(),
                    generations_done: r.generations_done,
                    generations: r.config.generations,
                })
                .collect(),
            best: latest(|g| g.best),
            mean: latest(|g| g.mean),
            absolute: pooled(latest_absolute),
            evaluated,
            own: pooled(own),
            unseen: pooled(unseen),
        });
        series.push(ArmSeries {
            label: label.clone(),
            seeds: runs
                .iter()
                .map(|(_, g, _, _)| g.iter().map(super::charts::point).collect())
                .collect(),
        });
        absolute.push(AbsoluteSeries {
            label: name,
            seeds: runs
                .iter()
                .map(|(_, _, a, _)| a.iter().map(super::charts::absolute_point).collect())
                .collect(),
        });
    }
    // A chart with nothing to draw yet says so instead.
    let best = dashboard::results::arms_svg(
        &series,
        "Best fitness per generation",
        |p| p.best,
        seeds_shown,
    )
    .ok();
    let mean = dashboard::results::arms_svg(
        &series,
        "Mean fitness per generation",
        |p| p.mean,
        seeds_shown,
    )
    .ok();
    let wins = dashboard::results::arms_wins_svg(&series, seeds_shown).ok();
    let absolute = dashboard::results::absolute_recipes_svg(&absolute, seeds_shown).ok();
    let fig8 = (fig8.len() > 1)
        .then(|| dashboard::results::fig8_svg(&fig8).ok())
        .flatten();
    let line = experiment_line(&e);
    let spec = serde_json::to_string_pretty(&e.spec).unwrap_or_default();
    Ok(Html(dashboard::pages::experiment_html(
        &line,
        &spec,
        &lines,
        &dashboard::pages::ExperimentCharts {
            best: best.as_deref(),
            mean: mean.as_deref(),
            wins: wins.as_deref(),
            absolute: absolute.as_deref(),
            fig8: fig8.as_deref(),
        },
        seeds_shown,
    )))
}

/// `/compare?runs=1,2,3`: two to six runs.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CompareQuery {
    runs: String,
}

/// Most runs a comparison shows.
const MAX_COMPARED: usize = 6;

pub(super) async fn compare(
    State(s): State<AppState>,
    ApiQuery(q): ApiQuery<CompareQuery>,
) -> Result<Html<String>, ApiError> {
    use dashboard::results::{AbsoluteSeries, ArmSeries};
    let mut ids = Vec::new();
    for part in q.runs.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let id = super::parse_id(part, "run")
            .map_err(|_| ApiError::invalid("runs", &format!("{part:?} is not a run id")))?;
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    if ids.len() < 2 || ids.len() > MAX_COMPARED {
        return Err(ApiError::invalid(
            "runs",
            &format!("compare 2 to {MAX_COMPARED} runs, found {}", ids.len()),
        ));
    }
    let mut runs = Vec::with_capacity(ids.len());
    for id in ids {
        let id = crate::game::RunId::new(id);
        let run = s
            .coordinator
            .run(id)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))?;
        runs.push(run);
    }
    // Where each run differs from the first (RunConfig::differences, as
    // `--run-config` is compared), key by key, with every run's value.
    let against: Vec<std::collections::BTreeMap<String, (String, String)>> = runs[1..]
        .iter()
        .map(|r| {
            runs[0]
                .config
                .differences(&r.config)
                .into_iter()
                .filter(|(key, _, _)| key != "name")
                .map(|(key, first, this)| (key, (first, this)))
                .collect()
        })
        .collect();
    let keys: std::collections::BTreeSet<&String> = against.iter().flat_map(|d| d.keys()).collect();
    let diff: Vec<(String, Vec<String>)> = keys
        .into_iter()
        .map(|k| {
            let first = against
                .iter()
                .find_map(|d| d.get(k).map(|(first, _)| first.clone()))
                .unwrap_or_default();
            let mut values = vec![first.clone()];
            values.extend(against.iter().map(|d| {
                d.get(k)
                    .map_or_else(|| first.clone(), |(_, this)| this.clone())
            }));
            (k.clone(), values)
        })
        .collect();
    let mut series = Vec::new();
    let mut absolute = Vec::new();
    for r in &runs {
        let label = format!("run {}: {}", r.id, r.name);
        series.push(ArmSeries {
            label: label.clone(),
            seeds: vec![points(&s, r.id).await?],
        });
        absolute.push(AbsoluteSeries {
            label,
            seeds: vec![absolute_points(&s, r.id).await?],
        });
    }
    let best =
        dashboard::results::arms_svg(&series, "Best fitness per generation", |p| p.best, false)
            .ok();
    let mean =
        dashboard::results::arms_svg(&series, "Mean fitness per generation", |p| p.mean, false)
            .ok();
    // One seed a run: each run's own line, no band.
    let absolute = dashboard::results::absolute_recipes_svg(&absolute, false).ok();
    let names: Vec<(i64, String)> = runs.iter().map(|r| (r.id.get(), r.name.clone())).collect();
    Ok(Html(dashboard::pages::compare_html(
        &names,
        &diff,
        best.as_deref(),
        mean.as_deref(),
        absolute.as_deref(),
    )))
}

/// An experiment as the pages list it.
fn experiment_line(e: &crate::service::read::ExperimentRow) -> dashboard::pages::ExperimentLine {
    dashboard::pages::ExperimentLine {
        id: e.id.get(),
        name: e.name.clone(),
        runs: e.runs,
        finished: e.finished,
        created_at: e.created_at.clone(),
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
    let experiments: Vec<_> = s
        .coordinator
        .experiments_page(window)
        .await?
        .items
        .iter()
        .map(experiment_line)
        .collect();
    Ok(Html(dashboard::pages::index_html(
        &cards,
        q.tag.as_deref(),
        &experiments,
    )))
}

pub(super) async fn run(
    State(s): State<AppState>,
    RunPath(run): RunPath,
) -> Result<Html<String>, ApiError> {
    let (points, last) = super::charts::drawn(&s, run.id, 0, u32::MAX).await?;
    let last = last.unwrap_or(0);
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
        &dashboard::charts::fitness_svg_to(&points, last)?,
        &dashboard::charts::wins_svg_to(&points, run.config.population, last)?,
        &dashboard::charts::absolute_svg(&absolute, run.config.generations)?,
        champion.as_deref(),
        &rollbacks,
    )))
}

pub(super) async fn script() -> Response {
    typed("text/javascript", dashboard::pages::SCRIPT)
}
