//! The charts of `docs/RESULTS.md`, drawn with plotters from plain data:
//! Fig. 5 for several seeds, absolute-fitness curves for several recipes,
//! and Fig. 8 (champions against the knowledge-based controller) as bars
//! with 95 % intervals. Every function returns the SVG or the error that
//! stopped it.

use crate::charts::{self, AbsolutePoint, GenerationPoint};
pub use charts::ChartError;
use plotters::prelude::*;

fn drawing<E: std::fmt::Display>(e: E) -> ChartError {
    ChartError::Drawing(e.to_string())
}

const RED: RGBColor = RGBColor(192, 57, 43);
const BLUE: RGBColor = RGBColor(41, 128, 185);
const GREY: RGBColor = RGBColor(127, 140, 141);
const GREEN: RGBColor = RGBColor(39, 174, 96);
const PURPLE: RGBColor = RGBColor(142, 68, 173);
const ORANGE: RGBColor = RGBColor(211, 84, 0);
const PALETTE: [RGBColor; 6] = [PURPLE, ORANGE, BLUE, GREEN, RED, GREY];

/// One seed's generations.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedSeries {
    pub seed: u64,
    pub points: Vec<GenerationPoint>,
}

/// The paper's Fig. 5 for every seed: a row per seed, fitness (best, mean,
/// poorest) on the left, games won and individuals of positive fitness with
/// the dashed `P/2` line on the right; every row on the same axes.
pub fn fig5_seeds_svg(seeds: &[SeedSeries], population: usize) -> Result<String, ChartError> {
    if seeds.is_empty() || seeds.iter().any(|s| s.points.is_empty()) {
        return Err(ChartError::Empty("a seed without generations"));
    }
    let all = || seeds.iter().flat_map(|s| &s.points);
    let y = charts::fitness_range(all());
    let top = charts::wins_top(all(), population);
    let end = all().map(|p| p.generation + 1).max().unwrap_or(1);
    let mut svg = String::new();
    {
        let size = (1280u32, 300 * seeds.len() as u32);
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let cells = root.split_evenly((seeds.len(), 2));
        for (s, row) in seeds.iter().zip(cells.chunks(2)) {
            charts::draw_fitness(
                &row[0],
                &format!("seed {}: fitness per generation", s.seed),
                &s.points,
                0..end,
                y.clone(),
            )
            .map_err(ChartError::Drawing)?;
            charts::draw_wins(
                &row[1],
                &format!("seed {}: wins per generation", s.seed),
                &s.points,
                population,
                0..end,
                top,
            )
            .map_err(ChartError::Drawing)?;
        }
        root.present().map_err(drawing)?;
    }
    Ok(svg)
}

/// One arm of an experiment: its label and every seed's generations.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSeries {
    pub label: String,
    pub seeds: Vec<Vec<GenerationPoint>>,
}

/// A statistic of a generation that an arm's chart follows.
pub type Statistic = fn(&GenerationPoint) -> f64;

/// One statistic of Fig. 5 (`best` or `mean` fitness) for several arms:
/// for each, at every generation, the mean over its seeds (a line) inside
/// the band of its seeds' spread (lowest to highest); with `seeds`, every
/// seed as a thin line too.
pub fn arms_svg(
    arms: &[ArmSeries],
    caption: &str,
    statistic: Statistic,
    seeds: bool,
) -> Result<String, ChartError> {
    arms_chart(arms, caption, "fitness", statistic, seeds)
}

/// Fig. 5's other panel for several arms: games won against the
/// generation's opponents, per generation, as [`arms_svg`] draws fitness.
pub fn arms_wins_svg(arms: &[ArmSeries], seeds: bool) -> Result<String, ChartError> {
    arms_chart(
        arms,
        "Games won per generation",
        "games won",
        |p| f64::from(p.wins),
        seeds,
    )
}

/// `(x, mean, lowest, highest)` of the values at each `x`, in order of `x`.
fn spread_of(values: impl Iterator<Item = (u32, f64)>) -> Vec<(u32, f64, f64, f64)> {
    let mut by_x: std::collections::BTreeMap<u32, Vec<f64>> = Default::default();
    for (x, v) in values {
        by_x.entry(x).or_default().push(v);
    }
    by_x.iter()
        .map(|(&x, v)| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let low = v.iter().copied().fold(f64::INFINITY, f64::min);
            let high = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (x, mean, low, high)
        })
        .collect()
}

/// The polygon around a spread: its highest values forwards, its lowest
/// back.
fn band_of(spread: &[(u32, f64, f64, f64)]) -> Vec<(u32, f64)> {
    spread
        .iter()
        .map(|&(g, _, _, high)| (g, high))
        .chain(spread.iter().rev().map(|&(g, _, low, _)| (g, low)))
        .collect()
}

fn arms_chart(
    arms: &[ArmSeries],
    caption: &str,
    axis: &str,
    statistic: Statistic,
    seeds: bool,
) -> Result<String, ChartError> {
    if arms.is_empty() || arms.iter().all(|a| a.seeds.iter().all(Vec::is_empty)) {
        return Err(ChartError::Empty("no generation finished"));
    }
    let all = || arms.iter().flat_map(|a| a.seeds.iter().flatten());
    let end = all().map(|p| p.generation + 1).max().unwrap_or(1);
    let lo = all().map(statistic).fold(0.0f64, f64::min).floor();
    let hi = all().map(statistic).fold(1.0f64, f64::max).ceil();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let mut chart =
            charts::framed(&root, caption, 0u32..end, lo..hi, axis).map_err(ChartError::Drawing)?;
        for (arm, colour) in arms.iter().zip(PALETTE.iter().cycle()) {
            let colour = *colour;
            // Generation by generation: (g, mean, lowest, highest) over the
            // seeds that finished it.
            let spread = spread_of(
                arm.seeds
                    .iter()
                    .flatten()
                    .map(|p| (p.generation, statistic(p))),
            );
            chart
                .draw_series(std::iter::once(Polygon::new(
                    band_of(&spread),
                    colour.mix(0.18).filled(),
                )))
                .map_err(drawing)?;
            if seeds {
                for seed in &arm.seeds {
                    chart
                        .draw_series(LineSeries::new(
                            seed.iter().map(|p| (p.generation, statistic(p))),
                            colour.mix(0.4).stroke_width(1),
                        ))
                        .map_err(drawing)?;
                }
            }
            chart
                .draw_series(LineSeries::new(
                    spread.iter().map(|&(g, mean, _, _)| (g, mean)),
                    colour.stroke_width(2),
                ))
                .map_err(drawing)?
                .label({
                    let label = if arm.label.is_empty() {
                        "all runs"
                    } else {
                        &arm.label
                    };
                    match arm.seeds.len() {
                        1 => label.to_string(),
                        n => format!("{label} (mean of {n} seeds; band: their spread)"),
                    }
                })
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        charts::legend(&mut chart, SeriesLabelPosition::LowerRight).map_err(ChartError::Drawing)?;
        root.present().map_err(drawing)?;
    }
    Ok(svg)
}

/// One recipe's absolute fitness: a series of measurements per seed.
#[derive(Debug, Clone, PartialEq)]
pub struct AbsoluteSeries {
    pub label: String,
    pub seeds: Vec<Vec<AbsolutePoint>>,
}

/// Win rate against KB per measured generation: for each recipe the mean
/// over its seeds (bold) inside the band of their spread (lowest to
/// highest); with `seeds`, every seed as a thin line too.
pub fn absolute_recipes_svg(recipes: &[AbsoluteSeries], seeds: bool) -> Result<String, ChartError> {
    if recipes.is_empty() || recipes.iter().all(|r| r.seeds.iter().all(Vec::is_empty)) {
        return Err(ChartError::Empty("no absolute-fitness measurement"));
    }
    let end = recipes
        .iter()
        .flat_map(|r| r.seeds.iter().flatten())
        .map(|p| p.generation + 1)
        .max()
        .unwrap_or(1);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let mut chart = charts::framed(
            &root,
            "Champion vs knowledge-based controller during evolution",
            0u32..end,
            0.0f64..1.0,
            "win rate",
        )
        .map_err(ChartError::Drawing)?;
        for (r, colour) in recipes.iter().zip(PALETTE.iter().cycle()) {
            let colour = *colour;
            // The seeds measured at each generation: their mean and spread.
            let spread = spread_of(r.seeds.iter().flatten().map(|p| (p.generation, p.win_rate)));
            if r.seeds.len() > 1 {
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        band_of(&spread),
                        colour.mix(0.18).filled(),
                    )))
                    .map_err(drawing)?;
            }
            if seeds {
                for seed in &r.seeds {
                    chart
                        .draw_series(LineSeries::new(
                            seed.iter().map(|p| (p.generation, p.win_rate)),
                            colour.mix(0.25).stroke_width(1),
                        ))
                        .map_err(drawing)?;
                }
            }
            chart
                .draw_series(LineSeries::new(
                    spread.iter().map(|&(g, mean, _, _)| (g, mean)),
                    colour.stroke_width(3),
                ))
                .map_err(drawing)?
                .label(match r.seeds.len() {
                    1 => r.label.clone(),
                    n => format!("{} (mean of {n} seeds; band: their spread)", r.label),
                })
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                });
        }
        chart
            .draw_series(LineSeries::new(
                [(0, 0.5), (end, 0.5)],
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(drawing)?;
        charts::legend(&mut chart, SeriesLabelPosition::UpperLeft).map_err(ChartError::Drawing)?;
        root.present().map_err(drawing)?;
    }
    Ok(svg)
}

/// One tournament against KB, from the evolved controller's side.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig8Group {
    pub label: String,
    pub wins: u32,
    pub losses: u32,
    pub draws: u32,
}

/// The paper's Fig. 8: its best evolved controller against its
/// knowledge-based controller, 240 games (wins, losses, draws).
pub const PAPER_FIG8: (u32, u32, u32) = (108, 103, 29);

/// The paper's Fig. 8 as a group of the chart.
pub fn paper_fig8() -> Fig8Group {
    let (wins, losses, draws) = PAPER_FIG8;
    Fig8Group {
        label: "Nelson et al. 2003".into(),
        wins,
        losses,
        draws,
    }
}

/// Fig. 8: for each group, the evolved controller's wins, KB's wins and the
/// draws as shares of the games, with 95 % Wilson intervals.
pub fn fig8_svg(groups: &[Fig8Group]) -> Result<String, ChartError> {
    if groups.is_empty() || groups.iter().any(|g| g.wins + g.losses + g.draws == 0) {
        return Err(ChartError::Empty("a group without games"));
    }
    let mut svg = String::new();
    {
        let width = 220 * groups.len() as u32 + 120;
        let root = SVGBackend::with_string(&mut svg, (width, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let slots = 4.0 * groups.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Evolved champion vs knowledge-based controller (Fig. 8)",
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(44)
            .build_cartesian_2d(0.0f64..slots, 0.0f64..1.0)
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc("share of games")
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(drawing)?;
        let kinds = [("evolved wins", RED), ("KB wins", GREEN), ("draws", GREY)];
        for (k, (name, colour)) in kinds.iter().enumerate() {
            let colour = *colour;
            let bars: Vec<(f64, f64, f64, f64)> = groups
                .iter()
                .enumerate()
                .map(|(i, g)| {
                    let n = g.wins + g.losses + g.draws;
                    let count = [g.wins, g.losses, g.draws][k];
                    let (lo, hi) = arena::evaluation::wilson(count, n, 1.959_963_985);
                    (
                        4.0 * i as f64 + 0.5 + k as f64,
                        f64::from(count) / f64::from(n),
                        lo,
                        hi,
                    )
                })
                .collect();
            chart
                .draw_series(bars.iter().map(|&(x, share, _, _)| {
                    Rectangle::new(
                        [(x + 0.1, 0.0), (x + 0.9, share)],
                        colour.mix(0.85).filled(),
                    )
                }))
                .map_err(drawing)?
                .label(*name)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled())
                });
            // The 95 % interval of each share, a whisker through the bar.
            chart
                .draw_series(bars.iter().map(|&(x, _, lo, hi)| {
                    PathElement::new(vec![(x + 0.5, lo), (x + 0.5, hi)], BLACK.stroke_width(2))
                }))
                .map_err(drawing)?;
        }
        // Each group's name under its three bars.
        let style = ("sans-serif", 13).into_font().color(&BLACK);
        for (i, g) in groups.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(4.0 * i as f64 + 2.0, 0.0));
            let text = Text::new(
                g.label.clone(),
                (px, py + 8),
                style.clone().pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Top,
                )),
            );
            root.draw(&text).map_err(drawing)?;
        }
        charts::legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(ChartError::Drawing)?;
        root.present().map_err(drawing)?;
    }
    Ok(svg)
}
