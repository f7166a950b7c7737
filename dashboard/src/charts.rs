//! The paper's Fig. 5 as SVG charts, drawn with plotters: fitness per
//! generation (best, mean, poorest), and wins per generation with the
//! individuals of positive fitness and the dashed P/2 threshold.

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

/// One generation's statistics, as the coordinator stores them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerationPoint {
    pub generation: u32,
    pub best: f64,
    pub mean: f64,
    pub poorest: f64,
    pub wins: u32,
    pub positive: u32,
}

/// Which statistic a line shows.
type Value = fn(&GenerationPoint) -> f64;

const WIDTH: u32 = 640;
const HEIGHT: u32 = 300;

fn last_generation(points: &[GenerationPoint]) -> Option<u32> {
    points.iter().map(|p| p.generation).max()
}

/// The generation axis of a run whose last generation is `last`.
fn axis_to(last: u32) -> std::ops::Range<u32> {
    0..last.max(1)
}

/// A chart could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChartError {
    #[error("nothing to draw: {0}")]
    Empty(&'static str),
    #[error("drawing failed: {0}")]
    Drawing(String),
}

/// Draws into a fresh SVG string; plotters' errors become
/// [`ChartError::Drawing`].
fn render(draw: impl FnOnce(&mut String) -> Result<(), String>) -> Result<String, ChartError> {
    let mut svg = String::new();
    draw(&mut svg).map_err(ChartError::Drawing)?;
    Ok(svg)
}

/// A chart of two numeric axes, as plotters draws into it.
pub(crate) type Chart<'a, DB, X, Y> = ChartContext<'a, DB, Cartesian2d<X, Y>>;

/// A chart in our house style on `area`: its caption, the axes' label
/// areas, and a light grid with `generation` below and `y_desc` beside.
pub(crate) fn framed<'a, DB, X, Y>(
    area: &'a DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    x: X,
    y: Y,
    y_desc: &str,
) -> Result<Chart<'a, DB, X::CoordDescType, Y::CoordDescType>, String>
where
    DB: DrawingBackend,
    X: AsRangedCoord,
    Y: AsRangedCoord,
    X::CoordDescType: ValueFormatter<<X::CoordDescType as Ranged>::ValueType>,
    Y::CoordDescType: ValueFormatter<<Y::CoordDescType as Ranged>::ValueType>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(x, y)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("generation")
        .y_desc(y_desc)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// The legend of `chart`'s labelled series, in our house style, at `at`.
pub(crate) fn legend<'a, DB, X, Y>(
    chart: &mut Chart<'a, DB, X, Y>,
    at: SeriesLabelPosition,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged,
    Y: Ranged,
{
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// The fitness axis for `points`: from the poorest (at most 0) to the best
/// (at least 1), in whole units.
pub(crate) fn fitness_range<'a>(
    points: impl Iterator<Item = &'a GenerationPoint> + Clone,
) -> std::ops::Range<f64> {
    let lo = points
        .clone()
        .map(|p| p.poorest)
        .fold(0.0f64, f64::min)
        .floor();
    let hi = points.map(|p| p.best).fold(1.0f64, f64::max).ceil();
    lo..hi
}

/// The count axis of the wins chart: up to the most wins or positive
/// individuals, and above `P`.
pub(crate) fn wins_top<'a>(
    points: impl Iterator<Item = &'a GenerationPoint>,
    population: usize,
) -> u32 {
    points
        .map(|p| p.wins.max(p.positive))
        .max()
        .unwrap_or(0)
        .max(population as u32)
        + 1
}

/// Fig. 5, top, into `area`: best, mean and poorest fitness per generation
/// over `generations` and the fitness axis `y`.
pub(crate) fn draw_fitness<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    points: &[GenerationPoint],
    generations: std::ops::Range<u32>,
    y: std::ops::Range<f64>,
) -> Result<(), String> {
    let mut chart = framed(area, caption, generations, y, "fitness")?;
    let series: [(&str, RGBColor, Value); 3] = [
        ("best", RGBColor(192, 57, 43), |p| p.best),
        ("mean", RGBColor(41, 128, 185), |p| p.mean),
        ("poorest", RGBColor(127, 140, 141), |p| p.poorest),
    ];
    for (name, colour, value) in series {
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|p| (p.generation, value(p))),
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}

/// Fig. 5, bottom, into `area`: games won per generation, individuals with
/// positive fitness, and the dashed `P/2` threshold, up to `top`.
pub(crate) fn draw_wins<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    points: &[GenerationPoint],
    population: usize,
    generations: std::ops::Range<u32>,
    top: u32,
) -> Result<(), String> {
    let end = generations.end;
    let mut chart = framed(area, caption, generations, 0u32..top, "count")?;
    let wins = RGBColor(192, 57, 43);
    chart
        .draw_series(LineSeries::new(
            points.iter().map(|p| (p.generation, p.wins)),
            wins.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("games won")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], wins.stroke_width(2)));
    let positive = RGBColor(39, 174, 96);
    chart
        .draw_series(LineSeries::new(
            points.iter().map(|p| (p.generation, p.positive)),
            positive.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("positive fitness")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], positive.stroke_width(2))
        });
    // The threshold P/2, dashed.
    let half = (population / 2) as u32;
    let step = (end / 40).max(2);
    let dashes = (0..end).step_by(step as usize).map(move |g| {
        PathElement::new(
            vec![(g, half), ((g + step / 2).min(end), half)],
            BLACK.stroke_width(1),
        )
    });
    chart
        .draw_series(dashes)
        .map_err(|e| e.to_string())?
        .label(format!("P/2 = {half}"))
        .legend(|(x, y)| {
            PathElement::new(vec![(x, y), (x + 6, y), (x + 12, y)], BLACK.stroke_width(1))
        });
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

/// How a run's charts are looked at: a moving average over `smooth`
/// generations (1: none), with the raw values faint behind it, and the
/// generations `from..=to` only (each end open when `None`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct View {
    pub smooth: u32,
    pub from: Option<u32>,
    pub to: Option<u32>,
    /// The last generation in view when the points given are thinned
    /// already (their last stands at its bucket's first); `None`: the last
    /// point's.
    pub last: Option<u32>,
}

impl Default for View {
    fn default() -> View {
        View {
            smooth: 1,
            from: None,
            to: None,
            last: None,
        }
    }
}

impl View {
    /// The generations in view, and their moving averages (each point the
    /// mean of itself and the `smooth - 1` before it, as far as there are
    /// any in view).
    fn apply(&self, points: &[GenerationPoint]) -> (Vec<GenerationPoint>, Vec<SmoothPoint>) {
        let shown: Vec<GenerationPoint> = points
            .iter()
            .filter(|p| {
                self.from.is_none_or(|f| p.generation >= f)
                    && self.to.is_none_or(|t| p.generation <= t)
            })
            .cloned()
            .collect();
        let k = self.smooth.max(1) as usize;
        let smooth = (0..shown.len())
            .map(|i| {
                let window = &shown[i.saturating_sub(k - 1)..=i];
                let n = window.len() as f64;
                let mean = |f: fn(&GenerationPoint) -> f64| window.iter().map(f).sum::<f64>() / n;
                SmoothPoint {
                    generation: shown[i].generation,
                    best: mean(|p| p.best),
                    mean: mean(|p| p.mean),
                    poorest: mean(|p| p.poorest),
                    wins: mean(|p| f64::from(p.wins)),
                    positive: mean(|p| f64::from(p.positive)),
                }
            })
            .collect();
        (shown, smooth)
    }

    /// What is drawn of [`View::apply`]'s points, at most [`MAX_DRAWN`]:
    /// the raw values' envelope ([`thin`]) and the moving averages' means,
    /// or without a moving average, the envelope alone (as the plain chart
    /// draws it: a view of every generation is that chart).
    fn thinned(
        &self,
        shown: Vec<GenerationPoint>,
        smooth: Vec<SmoothPoint>,
    ) -> (Vec<GenerationPoint>, Vec<SmoothPoint>) {
        let shown = thin(&shown).into_owned();
        if self.smooth > 1 {
            return (shown, thin_smooth(smooth));
        }
        let same = shown
            .iter()
            .map(|p| SmoothPoint {
                generation: p.generation,
                best: p.best,
                mean: p.mean,
                poorest: p.poorest,
                wins: f64::from(p.wins),
                positive: f64::from(p.positive),
            })
            .collect();
        (shown, same)
    }

    /// The last generation of `points` in view.
    fn last_of(&self, points: &[GenerationPoint]) -> u32 {
        self.last.or_else(|| last_generation(points)).unwrap_or(0)
    }

    /// The generation axis of what is in view.
    fn axis(&self, shown: &[GenerationPoint]) -> std::ops::Range<u32> {
        let first = self.from.unwrap_or(0);
        let last = self
            .last
            .or_else(|| last_generation(shown))
            .unwrap_or(first);
        first..last.max(first + 1)
    }
}

/// Most points a line is drawn through: about one a pixel of the plot. A
/// longer run is drawn thinned ([`thin`]): a chart of 20,000 generations
/// drawn point by point was a 2 MB SVG that took a debug build seconds.
pub const MAX_DRAWN: usize = 600;

/// Consecutive generations drawn as one point when there are more than
/// [`MAX_DRAWN`].
fn bucket(len: usize) -> usize {
    len.div_ceil(MAX_DRAWN).max(1)
}

/// `points` thinned to at most [`MAX_DRAWN`]: each bucket of consecutive
/// generations becomes one point at its first generation, with its
/// highest best, lowest poorest, most wins and most positive (the envelope
/// a line through every point shows at this width) and the mean of its
/// means.
fn thin(points: &[GenerationPoint]) -> std::borrow::Cow<'_, [GenerationPoint]> {
    if points.len() <= MAX_DRAWN {
        return std::borrow::Cow::Borrowed(points);
    }
    let k = bucket(points.len());
    std::borrow::Cow::Owned(
        points
            .chunks(k)
            .map(|b| GenerationPoint {
                generation: b[0].generation,
                best: b.iter().map(|p| p.best).fold(f64::NEG_INFINITY, f64::max),
                mean: b.iter().map(|p| p.mean).sum::<f64>() / b.len() as f64,
                poorest: b.iter().map(|p| p.poorest).fold(f64::INFINITY, f64::min),
                wins: b.iter().map(|p| p.wins).max().unwrap_or(0),
                positive: b.iter().map(|p| p.positive).max().unwrap_or(0),
            })
            .collect(),
    )
}

/// Moving averages thinned as [`thin`] does, each bucket its mean (they are
/// smooth already).
fn thin_smooth(points: Vec<SmoothPoint>) -> Vec<SmoothPoint> {
    if points.len() <= MAX_DRAWN {
        return points;
    }
    let k = bucket(points.len());
    points
        .chunks(k)
        .map(|b| {
            let n = b.len() as f64;
            let mean = |f: Averaged| b.iter().map(f).sum::<f64>() / n;
            SmoothPoint {
                generation: b[0].generation,
                best: mean(|p| p.best),
                mean: mean(|p| p.mean),
                poorest: mean(|p| p.poorest),
                wins: mean(|p| p.wins),
                positive: mean(|p| p.positive),
            }
        })
        .collect()
}

/// Which averaged statistic a line shows.
type Averaged = fn(&SmoothPoint) -> f64;

/// A generation's statistics averaged over a window.
#[derive(Debug, Clone, Copy)]
struct SmoothPoint {
    generation: u32,
    best: f64,
    mean: f64,
    poorest: f64,
    wins: f64,
    positive: f64,
}

/// Fig. 5 top as [`fitness_svg`], seen through `view`.
pub fn fitness_svg_in(points: &[GenerationPoint], view: View) -> Result<String, ChartError> {
    if view.smooth <= 1 && view.from.is_none() && view.to.is_none() {
        return fitness_svg_to(points, view.last_of(points));
    }
    let (shown, smooth) = view.apply(points);
    let axis = view.axis(&shown);
    let (shown, smooth) = view.thinned(shown, smooth);
    render(|svg| {
        let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let caption = smoothed_caption("Fitness per generation", view.smooth);
        let mut chart = framed(
            &root,
            &caption,
            axis.clone(),
            fitness_range(shown.iter()),
            "fitness",
        )?;
        let series: [(&str, RGBColor, Value, Averaged); 3] = [
            ("best", RGBColor(192, 57, 43), |p| p.best, |p| p.best),
            ("mean", RGBColor(41, 128, 185), |p| p.mean, |p| p.mean),
            (
                "poorest",
                RGBColor(127, 140, 141),
                |p| p.poorest,
                |p| p.poorest,
            ),
        ];
        draw_smoothed(&mut chart, &series, &shown, &smooth, view.smooth)?;
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        root.present().map_err(|e| e.to_string())
    })
}

/// Fig. 5 bottom as [`wins_svg`], seen through `view`.
pub fn wins_svg_in(
    points: &[GenerationPoint],
    population: usize,
    view: View,
) -> Result<String, ChartError> {
    if view.smooth <= 1 && view.from.is_none() && view.to.is_none() {
        return wins_svg_to(points, population, view.last_of(points));
    }
    let (shown, smooth) = view.apply(points);
    let top = f64::from(wins_top(shown.iter(), population));
    let half = (population / 2) as f64;
    let axis = view.axis(&shown);
    let (shown, smooth) = view.thinned(shown, smooth);
    render(|svg| {
        let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let caption = smoothed_caption("Wins per generation", view.smooth);
        let axis = axis.clone();
        let (start, end) = (axis.start, axis.end);
        let mut chart = framed(&root, &caption, axis, 0.0..top, "count")?;
        let series: [(&str, RGBColor, Value, Averaged); 2] = [
            (
                "games won",
                RGBColor(192, 57, 43),
                |p| f64::from(p.wins),
                |p| p.wins,
            ),
            (
                "positive fitness",
                RGBColor(39, 174, 96),
                |p| f64::from(p.positive),
                |p| p.positive,
            ),
        ];
        draw_smoothed(&mut chart, &series, &shown, &smooth, view.smooth)?;
        chart
            .draw_series(LineSeries::new(
                [(start, half), (end, half)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("P/2 = {half}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], BLACK.stroke_width(1)));
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        root.present().map_err(|e| e.to_string())
    })
}

/// Lines of `series` through the points in view: each its moving average,
/// and with smoothing its raw values faint behind.
fn draw_smoothed<DB: DrawingBackend>(
    chart: &mut Chart<
        '_,
        DB,
        plotters::coord::types::RangedCoordu32,
        plotters::coord::types::RangedCoordf64,
    >,
    series: &[(&str, RGBColor, Value, Averaged)],
    shown: &[GenerationPoint],
    smooth: &[SmoothPoint],
    window: u32,
) -> Result<(), String> {
    for &(name, colour, raw, averaged) in series {
        if window > 1 {
            chart
                .draw_series(LineSeries::new(
                    shown.iter().map(|p| (p.generation, raw(p))),
                    colour.mix(0.2).stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
        }
        chart
            .draw_series(LineSeries::new(
                smooth.iter().map(|p| (p.generation, averaged(p))),
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    Ok(())
}

fn smoothed_caption(caption: &str, smooth: u32) -> String {
    if smooth > 1 {
        format!("{caption} (moving average of {smooth})")
    } else {
        caption.to_string()
    }
}

/// Best, mean and poorest fitness per generation (Fig. 5, top).
pub fn fitness_svg(points: &[GenerationPoint]) -> Result<String, ChartError> {
    fitness_svg_to(points, last_generation(points).unwrap_or(0))
}

/// [`fitness_svg`] of points that may be thinned already (as the store
/// thins them, to at most [`MAX_DRAWN`]) of generations that run to
/// `last`: a thinned series' last point stands at its bucket's first
/// generation, the axis still ends at the run's last.
pub fn fitness_svg_to(points: &[GenerationPoint], last: u32) -> Result<String, ChartError> {
    let generations = axis_to(last);
    let points = thin(points);
    render(|svg| {
        let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw_fitness(
            &root,
            "Fitness per generation",
            &points,
            generations.clone(),
            fitness_range(points.iter()),
        )?;
        root.present().map_err(|e| e.to_string())
    })
}

/// Games won per generation, individuals with positive fitness, and the
/// dashed `P/2` threshold at which selection becomes purely win/lose based
/// (Fig. 5, bottom).
pub fn wins_svg(points: &[GenerationPoint], population: usize) -> Result<String, ChartError> {
    wins_svg_to(points, population, last_generation(points).unwrap_or(0))
}

/// [`wins_svg`] of points that may be thinned already, as
/// [`fitness_svg_to`].
pub fn wins_svg_to(
    points: &[GenerationPoint],
    population: usize,
    last: u32,
) -> Result<String, ChartError> {
    let generations = axis_to(last);
    let points = thin(points);
    render(|svg| {
        let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw_wins(
            &root,
            "Wins per generation",
            &points,
            population,
            generations.clone(),
            wins_top(points.iter(), population),
        )?;
        root.present().map_err(|e| e.to_string())
    })
}

/// One absolute-fitness measurement: the champion's win rate against the
/// knowledge-based controller, with its 95 % interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AbsolutePoint {
    pub generation: u32,
    pub win_rate: f64,
    pub low: f64,
    pub high: f64,
}

/// The absolute-fitness curve: win rate against the KB controller per
/// measured generation, with 95 % confidence bars (what the paper could
/// only measure after evolution, §V-C).
pub fn absolute_svg(points: &[AbsolutePoint], generations: u32) -> Result<String, ChartError> {
    render(|svg| {
        let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let end = points
            .iter()
            .map(|p| p.generation + 1)
            .max()
            .unwrap_or(0)
            .max(generations.min(10))
            .max(1);
        let mut chart = framed(
            &root,
            "Champion vs knowledge-based controller",
            0u32..end,
            0.0f64..1.0,
            "win rate",
        )?;
        let colour = RGBColor(142, 68, 173);
        chart
            .draw_series(points.iter().map(|p| {
                PathElement::new(
                    vec![(p.generation, p.low), (p.generation, p.high)],
                    colour.stroke_width(1),
                )
            }))
            .map_err(|e| e.to_string())?
            .label("95 % interval")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x + 9, y - 6), (x + 9, y + 6)], colour.stroke_width(1))
            });
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|p| (p.generation, p.win_rate)),
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label("win rate")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(
                points
                    .iter()
                    .map(|p| Circle::new((p.generation, p.win_rate), 3, colour.filled())),
            )
            .map_err(|e| e.to_string())?;
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        root.present().map_err(|e| e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(generation: u32, best: f64, wins: u32) -> GenerationPoint {
        GenerationPoint {
            generation,
            best,
            mean: best / 2.0,
            poorest: -best,
            wins,
            positive: wins,
        }
    }

    #[test]
    fn a_long_run_is_drawn_thinned_to_its_envelope() {
        // 20,000 generations; one spike in best and one dip in poorest.
        let mut points: Vec<GenerationPoint> = (0..20_000)
            .map(|g| point(g, f64::from(g % 7), g % 5))
            .collect();
        points[12_345].best = 99.0;
        points[777].poorest = -50.0;
        let thinned = thin(&points);
        assert!(thinned.len() <= MAX_DRAWN, "{}", thinned.len());
        assert!(
            thinned
                .windows(2)
                .all(|w| w[0].generation < w[1].generation)
        );
        let best = thinned.iter().map(|p| p.best).fold(f64::MIN, f64::max);
        let poorest = thinned.iter().map(|p| p.poorest).fold(f64::MAX, f64::min);
        assert_eq!((best, poorest), (99.0, -50.0), "the extremes stay");
        assert_eq!(thinned.iter().map(|p| p.wins).max(), Some(4));
        // A short run is drawn point by point.
        assert!(matches!(
            thin(&points[..MAX_DRAWN]),
            std::borrow::Cow::Borrowed(_)
        ));
        // The SVG is no bigger than a run of MAX_DRAWN generations'.
        let long = fitness_svg(&points).unwrap().len();
        let short = fitness_svg(&points[..MAX_DRAWN]).unwrap().len();
        assert!(long < short * 2, "{long} bytes against {short}");
        // Points thinned elsewhere (the store thins in SQL), with the
        // run's last generation: the same chart, byte for byte.
        let last = Some(19_999);
        assert!(fitness_svg_to(&thinned, 19_999).unwrap() == fitness_svg(&points).unwrap());
        assert!(wins_svg_to(&thinned, 20, 19_999).unwrap() == wins_svg(&points, 20).unwrap());
        let zoom = View {
            from: Some(1_000),
            to: Some(19_000),
            ..View::default()
        };
        let zoomed: Vec<GenerationPoint> = points[1_000..=19_000].to_vec();
        assert!(
            fitness_svg_in(
                &thin(&zoomed),
                View {
                    last: Some(19_000),
                    ..zoom
                }
            )
            .unwrap()
                == fitness_svg_in(&points, zoom).unwrap(),
            "a zoom of points thinned elsewhere draws as a zoom of all of them"
        );
        // A view of every generation is the plain chart.
        let whole = View {
            from: Some(0),
            ..View::default()
        };
        assert!(
            fitness_svg_in(&points, whole).unwrap() == fitness_svg(&points).unwrap(),
            "a view of everything draws as the plain chart"
        );
        assert!(
            fitness_svg_in(
                &thinned,
                View {
                    last,
                    ..View::default()
                }
            )
            .unwrap()
                == fitness_svg(&points).unwrap(),
            "points thinned elsewhere draw as all of them"
        );
        let view = View {
            smooth: 50,
            from: Some(100),
            ..View::default()
        };
        let long = wins_svg_in(&points, 20, view).unwrap().len();
        assert!(long < short * 3, "{long} bytes");
    }

    #[test]
    fn a_view_averages_over_its_window_within_its_generations() {
        let points: Vec<GenerationPoint> = (0..10).map(|g| point(g, f64::from(g), g)).collect();
        let view = View {
            smooth: 3,
            from: Some(2),
            to: Some(6),
            ..View::default()
        };
        let (shown, smooth) = view.apply(&points);
        assert_eq!(
            shown.iter().map(|p| p.generation).collect::<Vec<_>>(),
            [2, 3, 4, 5, 6]
        );
        // Trailing means over what is in view: (2), (2+3)/2, (2+3+4)/3, ...
        let best: Vec<f64> = smooth.iter().map(|p| p.best).collect();
        assert_eq!(best, [2.0, 2.5, 3.0, 4.0, 5.0]);
        assert_eq!(smooth[4].wins, 5.0);
        assert_eq!(view.axis(&shown), 2..6);
        // No smoothing, no range: the plain chart, byte for byte.
        assert_eq!(
            fitness_svg_in(&points, View::default()).unwrap(),
            fitness_svg(&points).unwrap()
        );
        let smoothed = fitness_svg_in(&points, view).unwrap();
        assert!(smoothed.contains("moving average of 3"), "{smoothed}");
        let wins = wins_svg_in(&points, 10, view).unwrap();
        assert!(
            wins.contains("moving average of 3") && wins.contains("P/2 = 5"),
            "{wins}"
        );
    }
}
