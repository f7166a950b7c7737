//! `evoctf report`: the charts and the options table of `docs/RESULTS.md`,
//! drawn from `evoctf experiment` output directories; or, with
//! `--experiment`, the same figures for every arm of an experiment the
//! service ran (its `GET /api/experiments/{id}/export.json`).

use anyhow::{Context, Result, bail};
use dashboard::charts::{AbsolutePoint, GenerationPoint};
use dashboard::results::{AbsoluteSeries, Fig8Group, SeedSeries};
use evolution::RunConfig;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Directory to write the charts and tables into.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// `evoctf experiment` output of the paper's recipe.
    #[arg(long, value_name = "DIR", required_unless_present = "experiment")]
    paper: Option<PathBuf>,
    /// `evoctf experiment` output of the strong recipe.
    #[arg(long, value_name = "DIR", required_unless_present = "experiment")]
    strong: Option<PathBuf>,
    /// An experiment's export (`GET /api/experiments/{id}/export.json`):
    /// its arms' Fig. 5 (mean of the seeds in the band of their spread),
    /// absolute fitness, Fig. 8 of their §V-C evaluations and a table of
    /// the arms, in place of the recipes' report.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["paper", "strong", "paper_home", "strong_home", "options"])]
    experiment: Option<PathBuf>,
    /// `evoctf experiment` output of the paper's recipe in the `home` game
    /// (robots start by their own goals): Fig. 5 for it, and its bars in
    /// Fig. 8 beside the `anywhere` game's.
    #[arg(long, value_name = "DIR")]
    paper_home: Option<PathBuf>,
    /// `evoctf experiment` output of the strong recipe of the `home` game.
    #[arg(long, value_name = "DIR")]
    strong_home: Option<PathBuf>,
    /// Further recipes for the options table, as LABEL=DIR (repeatable).
    #[arg(long = "option", value_name = "LABEL=DIR")]
    options: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct Tally {
    wins: u32,
    losses: u32,
    draws: u32,
    win_rate: f64,
    ci95: [f64; 2],
}

#[derive(Debug, Deserialize)]
struct SeedResult {
    trained: Tally,
}

#[derive(Debug, Deserialize)]
struct Summary {
    config: RunConfig,
    seeds: Vec<u64>,
    per_seed: Vec<SeedResult>,
    trained_pooled: Tally,
    unseen_pooled: Tally,
}

#[derive(Debug, Deserialize)]
struct Absolute {
    wins: u32,
    losses: u32,
    draws: u32,
}

/// A line of `generations.json`: Fig. 5's statistics and, where measured,
/// the champion against KB.
#[derive(Debug, Deserialize)]
struct Generation {
    #[serde(flatten)]
    point: GenerationPoint,
    absolute: Option<Absolute>,
}

impl Absolute {
    /// The measurement at `generation` as the charts take it: the win rate
    /// and its 95 % Wilson interval.
    fn point(&self, generation: u32) -> AbsolutePoint {
        let t = arena::evaluation::Tally {
            wins: self.wins,
            losses: self.losses,
            draws: self.draws,
        };
        let (low, high) = t.ci95();
        AbsolutePoint {
            generation,
            win_rate: t.win_rate(),
            low,
            high,
        }
    }
}

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("unexpected contents in {}", path.display()))
}

struct Experiment {
    label: String,
    summary: Summary,
    /// Per seed, its generations.
    generations: Vec<(u64, Vec<Generation>)>,
}

impl Experiment {
    fn load(label: &str, dir: &Path) -> Result<Experiment> {
        let summary: Summary = read(&dir.join("summary.json"))?;
        let mut generations = Vec::new();
        for &seed in &summary.seeds {
            let path = dir.join(format!("seed-{seed}")).join("generations.json");
            generations.push((seed, read(&path)?));
        }
        Ok(Experiment {
            label: label.to_string(),
            summary,
            generations,
        })
    }

    fn absolute(&self) -> AbsoluteSeries {
        AbsoluteSeries {
            label: self.label.clone(),
            seeds: self
                .generations
                .iter()
                .map(|(_, gens)| {
                    gens.iter()
                        .filter_map(|g| Some(g.absolute.as_ref()?.point(g.point.generation)))
                        .collect()
                })
                .collect(),
        }
    }

    /// Tournament games one run of this recipe plays.
    fn games_per_run(&self) -> u64 {
        let c = &self.summary.config;
        (0..c.generations)
            .map(|g| c.population as u64 * evolution::cycle::games_per_individual(c, g) as u64)
            .sum()
    }
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn percent(t: &Tally) -> String {
    format!(
        "{:.1} % [{:.1}, {:.1}]",
        100.0 * t.win_rate,
        100.0 * t.ci95[0],
        100.0 * t.ci95[1]
    )
}

pub fn run(args: &ReportArgs) -> Result<()> {
    if let Some(export) = &args.experiment {
        return experiment_report(export, &args.out);
    }
    let (Some(paper), Some(strong)) = (&args.paper, &args.strong) else {
        bail!("give --paper and --strong, or --experiment");
    };
    let paper = Experiment::load("paper recipe", paper)?;
    let strong = Experiment::load("strong recipe", strong)?;
    let paper_home = args
        .paper_home
        .as_deref()
        .map(|d| Experiment::load("paper recipe, home", d))
        .transpose()?;
    let strong_home = args
        .strong_home
        .as_deref()
        .map(|d| Experiment::load("strong recipe, home", d))
        .transpose()?;
    let mut options = Vec::new();
    for o in &args.options {
        // At the last '=': a label may hold one (`opponents = 4`), a path rarely.
        let Some((label, dir)) = o.rsplit_once('=') else {
            bail!("--option {o:?}: expected LABEL=DIR");
        };
        options.push(Experiment::load(label, Path::new(dir))?);
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let fig5 = |e: &Experiment, file: &str| -> Result<()> {
        let seeds: Vec<SeedSeries> = e
            .generations
            .iter()
            .map(|(seed, gens)| SeedSeries {
                seed: *seed,
                points: gens.iter().map(|g| g.point.clone()).collect(),
            })
            .collect();
        write(
            &args.out.join(file),
            &dashboard::results::fig5_seeds_svg(&seeds, e.summary.config.population)?,
        )
    };
    fig5(&paper, "fig5-paper.svg")?;
    fig5(&strong, "fig5-strong.svg")?;
    if let Some(e) = &paper_home {
        fig5(e, "fig5-paper-home.svg")?;
    }
    if let Some(e) = &strong_home {
        fig5(e, "fig5-strong-home.svg")?;
    }
    let home: Vec<&Experiment> = paper_home.iter().chain(&strong_home).collect();
    let series: Vec<AbsoluteSeries> = [&paper, &strong]
        .into_iter()
        .chain(home.iter().copied())
        .map(Experiment::absolute)
        .collect();
    write(
        &args.out.join("absolute.svg"),
        &dashboard::results::absolute_recipes_svg(&series, true)?,
    )?;
    let group = |label: &str, t: &Tally| Fig8Group {
        label: label.to_string(),
        wins: t.wins,
        losses: t.losses,
        draws: t.draws,
    };
    let mut groups = vec![
        dashboard::results::paper_fig8(),
        group("paper recipe, fig6", &paper.summary.trained_pooled),
        group("strong recipe, fig6", &strong.summary.trained_pooled),
        group("strong recipe, unseen", &strong.summary.unseen_pooled),
    ];
    if let Some(e) = &paper_home {
        groups.push(group("paper recipe, home, fig6", &e.summary.trained_pooled));
    }
    if let Some(e) = &strong_home {
        groups.push(group("strong, home, fig6", &e.summary.trained_pooled));
        groups.push(group("strong, home, unseen", &e.summary.unseen_pooled));
    }
    write(
        &args.out.join("fig8.svg"),
        &dashboard::results::fig8_svg(&groups)?,
    )?;

    let mut md = String::from(
        "| recipe | game | tournament games per run | champion vs KB in fig6 (W / L / D, win rate [95 % CI]) | mean of seeds | per seed (%) | unseen worlds, pooled |\n|---|---|---|---|---|---|---|\n",
    );
    for e in std::iter::once(&paper)
        .chain(&options)
        .chain([&strong])
        .chain(home.iter().copied())
    {
        let s = &e.summary;
        let per_seed: Vec<String> = s
            .per_seed
            .iter()
            .map(|r| format!("{:.0}", 100.0 * r.trained.win_rate))
            .collect();
        let mean =
            s.per_seed.iter().map(|r| r.trained.win_rate).sum::<f64>() / s.per_seed.len() as f64;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} / {} / {}: {} | {:.1} % | {} | {} |",
            e.label,
            e.summary.config.game.placement,
            e.games_per_run(),
            s.trained_pooled.wins,
            s.trained_pooled.losses,
            s.trained_pooled.draws,
            percent(&s.trained_pooled),
            100.0 * mean,
            per_seed.join(", "),
            percent(&s.unseen_pooled)
        );
    }
    write(&args.out.join("options.md"), &md)?;
    print!("{md}");
    Ok(())
}

/// An experiment's export (`evoctf-experiment/1`), as far as the report
/// reads it.
#[derive(Debug, Deserialize)]
struct Export {
    format: String,
    experiment: ExportHead,
    arms: Vec<ExportArm>,
}

#[derive(Debug, Deserialize)]
struct ExportHead {
    name: String,
}

#[derive(Debug, Deserialize)]
struct ExportArm {
    arm: String,
    runs: Vec<ExportRun>,
}

#[derive(Debug, Deserialize)]
struct ExportRun {
    statistics: Vec<GenerationPoint>,
    absolute: Vec<AbsoluteAt>,
    evaluation: Vec<ExportEvaluation>,
}

#[derive(Debug, Deserialize)]
struct ExportEvaluation {
    trained: bool,
    wins: u32,
    losses: u32,
    draws: u32,
}

/// The absolute-fitness measurements of the export with their generation.
#[derive(Debug, Deserialize)]
struct AbsoluteAt {
    generation: u32,
    #[serde(flatten)]
    tally: Absolute,
}

/// `evoctf report --experiment FILE`: the figures of every arm.
fn experiment_report(path: &Path, out: &Path) -> Result<()> {
    use dashboard::results::{
        ArmSeries, absolute_recipes_svg, arms_svg, arms_wins_svg, fig8_svg, paper_fig8,
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let export: Export = serde_json::from_str(&text)
        .with_context(|| format!("{} is not an experiment's export", path.display()))?;
    if export.format != "evoctf-experiment/1" {
        bail!(
            "{}: format {:?}, expected \"evoctf-experiment/1\" (GET /api/experiments/{{id}}/export.json)",
            path.display(),
            export.format
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let name = &export.experiment.name;
    let label = |arm: &str| {
        if arm.is_empty() {
            name.clone()
        } else {
            arm.to_string()
        }
    };
    let mut series = Vec::new();
    let mut absolute = Vec::new();
    let mut fig8 = vec![paper_fig8()];
    let mut md = format!(
        "# {name}: the arms\n\nW / L / D from the champions' side against the knowledge-based controller (§V-C), the arm's runs pooled; 95 % Wilson intervals.\n\n| arm | seeds | best fitness, last generation (mean) | own world: W / L / D | win rate | unseen worlds: W / L / D | win rate |\n|---|---|---|---|---|---|---|\n"
    );
    for arm in &export.arms {
        series.push(ArmSeries {
            label: arm.arm.clone(),
            seeds: arm.runs.iter().map(|r| r.statistics.clone()).collect(),
        });
        let mut seeds_absolute = Vec::new();
        for run in &arm.runs {
            seeds_absolute.push(
                run.absolute
                    .iter()
                    .map(|m| m.tally.point(m.generation))
                    .collect(),
            );
        }
        absolute.push(AbsoluteSeries {
            label: label(&arm.arm),
            seeds: seeds_absolute,
        });
        let (mut own, mut unseen) = (
            arena::evaluation::Tally::default(),
            arena::evaluation::Tally::default(),
        );
        for run in &arm.runs {
            for e in &run.evaluation {
                let t = if e.trained { &mut own } else { &mut unseen };
                t.wins += e.wins;
                t.losses += e.losses;
                t.draws += e.draws;
            }
        }
        let cell = |t: &arena::evaluation::Tally| -> (String, String) {
            if t.games() == 0 {
                return ("–".into(), "–".into());
            }
            let (lo, hi) = t.ci95();
            (
                format!("{} / {} / {}", t.wins, t.losses, t.draws),
                format!(
                    "{:.1} % [{:.1}, {:.1}]",
                    100.0 * t.win_rate(),
                    100.0 * lo,
                    100.0 * hi
                ),
            )
        };
        for (what, t) in [("own world", &own), ("unseen", &unseen)] {
            if t.games() > 0 {
                fig8.push(Fig8Group {
                    label: format!("{}, {what}", label(&arm.arm)),
                    wins: t.wins,
                    losses: t.losses,
                    draws: t.draws,
                });
            }
        }
        let best: Vec<f64> = arm
            .runs
            .iter()
            .filter_map(|r| r.statistics.last().map(|g| g.best))
            .collect();
        let best = if best.is_empty() {
            "–".to_string()
        } else {
            format!("{:.2}", best.iter().sum::<f64>() / best.len() as f64)
        };
        let ((own_wld, own_rate), (unseen_wld, unseen_rate)) = (cell(&own), cell(&unseen));
        let _ = writeln!(
            md,
            "| {} | {} | {best} | {own_wld} | {own_rate} | {unseen_wld} | {unseen_rate} |",
            label(&arm.arm),
            arm.runs.len()
        );
    }
    let mut written = Vec::new();
    for (file, svg) in [
        (
            "arms-best.svg",
            arms_svg(&series, "Best fitness per generation", |p| p.best, false),
        ),
        (
            "arms-mean.svg",
            arms_svg(&series, "Mean fitness per generation", |p| p.mean, false),
        ),
        ("arms-wins.svg", arms_wins_svg(&series, false)),
        ("absolute.svg", absolute_recipes_svg(&absolute, true)),
        (
            "fig8.svg",
            if fig8.len() > 1 {
                fig8_svg(&fig8)
            } else {
                Err(dashboard::results::ChartError::Empty("no evaluation is in"))
            },
        ),
    ] {
        match svg {
            Ok(svg) => {
                write(&out.join(file), &svg)?;
                written.push(file);
            }
            Err(e) => eprintln!("{file}: not drawn ({e})"),
        }
    }
    write(&out.join("arms.md"), &md)?;
    print!("{md}");
    eprintln!(
        "wrote {} and arms.md into {}",
        written.join(", "),
        out.display()
    );
    Ok(())
}
