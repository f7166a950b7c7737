//! `evoctf experiment`: whole runs in this process, one per seed, each
//! champion measured against the knowledge-based controller (§V-C), and a
//! summary over the seeds. Everything written is a function of the inputs
//! (timings go to stderr only).

use anyhow::{Context, Result, bail};
use arena::evaluation::{Tally, play_evaluation_game};
use arena::{Arena, Controller, World, WorldSpec};
use evolution::config::{Format, world_name};
use evolution::run::par_map;
use evolution::{GenerationRecord, Landmarks, Run, RunConfig};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use neural::{Meta, Network};
use serde::Serialize;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The worlds a champion is measured in beside its run's own by default:
/// the open arena and five seeded mazes (none of them a training world of
/// the committed recipes).
pub const DEFAULT_UNSEEN: &str = "open,random:9001,random:9002,random:9003,random:9004,random:9005";

#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// Run configuration file (TOML, or JSON if it ends in .json). Default:
    /// the paper's experiment.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Run seeds: a list and ranges, e.g. `1-5` or `1,3,8-9`.
    #[arg(long, value_name = "LIST", default_value = "1")]
    seeds: String,
    /// Directory to write into (created; files in it are replaced).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Game threads (default: one per CPU).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Evaluation games against KB per world (§V-C: 240).
    #[arg(long, value_name = "N", default_value_t = 240)]
    games: u32,
    /// Seed of the evaluation's placements (the same for every champion,
    /// so champions face the same games).
    #[arg(long, value_name = "S", default_value_t = 1)]
    eval_seed: u64,
    /// Worlds never used in training to measure the champion in too,
    /// comma-separated (`open`, `fig6`, `random:SEED`); `none` for none. A
    /// training world of the run is refused.
    #[arg(long, value_name = "LIST", default_value = DEFAULT_UNSEEN)]
    unseen: String,
    /// The engine that computes the runs and their evaluation (docs/MODEL.md
    /// §7), in place of the configuration's `game.engine`.
    #[arg(long, value_name = "N")]
    engine: Option<arena::Engine>,
    /// Override a value of the configuration: a dotted key and a value
    /// (JSON, or text), e.g. `--set mutation.weight_rate=0.05`. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

/// The champion against KB in one world.
#[derive(Debug, Clone, Serialize)]
struct WorldResult {
    world: String,
    /// Whether the run trained in this world.
    trained: bool,
    #[serde(flatten)]
    tally: Tally,
    win_rate: f64,
    ci95: [f64; 2],
}

impl WorldResult {
    fn new(world: String, trained: bool, tally: Tally) -> WorldResult {
        let (lo, hi) = tally.ci95();
        WorldResult {
            world,
            trained,
            tally,
            win_rate: tally.win_rate(),
            ci95: [lo, hi],
        }
    }
}

#[derive(Debug, Clone, Serialize)]
struct SeedResult {
    seed: u64,
    champion: String,
    /// The generation whose population the champion was chosen from.
    generation: u32,
    eval_seed: u64,
    /// The run's own world (training world 0).
    trained: WorldResult,
    /// Every unseen world.
    unseen: Vec<WorldResult>,
    /// The unseen worlds pooled.
    unseen_pooled: WorldResult,
    /// When the run passed the landmarks of the paper's Fig. 5.
    landmarks: Landmarks,
}

#[derive(Debug, Serialize)]
struct Summary<'a> {
    name: &'a str,
    seeds: Vec<u64>,
    games_per_world: u32,
    eval_seed: u64,
    config: &'a RunConfig,
    per_seed: &'a [SeedResult],
    /// Every seed's champion in the run's world, pooled.
    trained_pooled: WorldResult,
    /// Every seed's champion in every unseen world, pooled.
    unseen_pooled: WorldResult,
}

pub fn run(args: &ExperimentArgs) -> Result<()> {
    let mut base = match &args.config {
        Some(path) => read_config(path, &args.sets)?,
        // The paper's experiment as the code has it (engine 1, its
        // figures' engine), written out, with the overrides on it.
        None => RunConfig::parse(
            &evolution::config::with_overrides(
                &serde_json::to_string(&RunConfig::default())?,
                Format::Json,
                &args.sets,
            )?,
            Format::Json,
        )
        .context("--set")?,
    };
    if let Some(engine) = args.engine {
        base.game.engine = engine;
    }
    let seeds = parse_seeds(&args.seeds)?;
    if args.games == 0 {
        bail!("--games must be at least 1");
    }
    let unseen = parse_worlds(&args.unseen)?;
    let trained_specs: Vec<&WorldSpec> = std::iter::once(&base.world)
        .chain(&base.training.worlds)
        .collect();
    for (spec, _) in &unseen {
        if trained_specs.contains(&spec) {
            bail!(
                "--unseen: {} is a training world of this configuration",
                world_name(spec)
            );
        }
    }
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let progress = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(
            Some(seeds.len() as u64 * u64::from(base.generations)),
            ProgressDrawTarget::stderr(),
        )
    } else {
        ProgressBar::hidden()
    };
    progress.set_style(
        ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} generations, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut results = Vec::with_capacity(seeds.len());
    for &seed in &seeds {
        progress.set_message(format!("seed {seed}"));
        let config = RunConfig {
            seed,
            ..base.clone()
        };
        let started = Instant::now();
        let mut run = Run::new(config, &[]).with_context(|| format!("seed {seed}"))?;
        while run
            .step(threads)
            .with_context(|| format!("seed {seed}"))?
            .is_some()
        {
            progress.inc(1);
        }
        let evolved = started.elapsed();
        let dir = args.out.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let result = evaluate_champion(&run, args, &unseen, threads)?;
        write_seed(&dir, &run, &result)?;
        progress.suspend(|| {
            eprintln!(
                "seed {seed}: {} generations in {:.1} s; champion vs KB in {}: {}-{}-{} ({:.3}), unseen worlds: {}-{}-{} ({:.3}); {:.1} s in all",
                run.generations_done(),
                evolved.as_secs_f64(),
                result.trained.world,
                result.trained.tally.wins,
                result.trained.tally.losses,
                result.trained.tally.draws,
                result.trained.win_rate,
                result.unseen_pooled.tally.wins,
                result.unseen_pooled.tally.losses,
                result.unseen_pooled.tally.draws,
                result.unseen_pooled.win_rate,
                started.elapsed().as_secs_f64()
            )
        });
        results.push(result);
    }
    progress.finish_and_clear();
    write_summary(args, &base, &seeds, &results)
}

fn read_config(path: &Path, sets: &[String]) -> Result<RunConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut format = Format::of_file_name(&path.to_string_lossy());
    let text = if sets.is_empty() {
        text
    } else {
        let json = evolution::config::with_overrides(&text, format, sets)
            .with_context(|| format!("--set on {}", path.display()))?;
        format = Format::Json;
        json
    };
    RunConfig::parse(&text, format)
        .with_context(|| format!("invalid run configuration in {}", path.display()))
}

/// `1-5`, `1,3,8-9`: the seeds in the order given, each once.
fn parse_seeds(list: &str) -> Result<Vec<u64>> {
    let mut seeds = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let bad = || format!("--seeds: {part:?} is not a seed or a range like 1-5");
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (
                a.trim().parse::<u64>().with_context(bad)?,
                b.trim().parse::<u64>().with_context(bad)?,
            ),
            None => {
                let s = part.parse::<u64>().with_context(bad)?;
                (s, s)
            }
        };
        if lo > hi || hi - lo >= 10_000 {
            bail!("--seeds: {part:?} must be an increasing range of at most 10000 seeds");
        }
        for s in lo..=hi {
            if !seeds.contains(&s) {
                seeds.push(s);
            }
        }
    }
    if seeds.is_empty() {
        bail!("--seeds: no seed given");
    }
    Ok(seeds)
}

fn parse_worlds(list: &str) -> Result<Vec<(WorldSpec, Arena)>> {
    if list.trim() == "none" {
        return Ok(Vec::new());
    }
    let mut worlds = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let spec: WorldSpec = part.parse().with_context(|| format!("--unseen: {part}"))?;
        let world = World::from_spec(&spec).with_context(|| format!("--unseen: {part}"))?;
        worlds.push((spec, Arena::new(world)));
    }
    Ok(worlds)
}

/// The run's champion against KB: `--games` games in the run's world and
/// in each unseen world, by the §V-C protocol.
fn evaluate_champion(
    run: &Run,
    args: &ExperimentArgs,
    unseen: &[(WorldSpec, Arena)],
    threads: usize,
) -> Result<SeedResult> {
    let config = run.config();
    let champion = run.champion().context("the run played no generation")?;
    let network = Network::new(&champion.genome);
    let own = Arena::new(World::from_spec(&config.world)?);
    let measure = |arena: &Arena| -> Result<Tally> {
        let indices: Vec<u64> = (0..u64::from(args.games)).collect();
        let mut tally = Tally::default();
        for r in par_map(&indices, threads, |&i| {
            play_evaluation_game(
                arena,
                &config.game,
                Controller::Network(&network),
                Controller::KnowledgeBased,
                args.eval_seed,
                i,
            )
        }) {
            let (side, outcome) = r?;
            tally.add(&outcome, side);
        }
        Ok(tally)
    };
    let trained = WorldResult::new(world_name(&config.world), true, measure(&own)?);
    let mut pooled = Tally::default();
    let mut per_world = Vec::with_capacity(unseen.len());
    for (spec, world) in unseen {
        let t = measure(world)?;
        pooled = add(pooled, t);
        per_world.push(WorldResult::new(world_name(spec), false, t));
    }
    let stats: Vec<evolution::GenerationStats> =
        run.history().iter().map(|r| r.stats.clone()).collect();
    Ok(SeedResult {
        landmarks: Landmarks::of(&stats, config.population),
        seed: config.seed,
        champion: champion.hash.to_string(),
        generation: run.generations_done().saturating_sub(1),
        eval_seed: args.eval_seed,
        trained,
        unseen: per_world,
        unseen_pooled: WorldResult::new("unseen (pooled)".into(), false, pooled),
    })
}

fn add(a: Tally, b: Tally) -> Tally {
    Tally {
        wins: a.wins + b.wins,
        losses: a.losses + b.losses,
        draws: a.draws + b.draws,
    }
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn write_seed(dir: &Path, run: &Run, result: &SeedResult) -> Result<()> {
    let history = run.history();
    write(
        &dir.join("generations.json"),
        &serde_json::to_string_pretty(history)?,
    )?;
    write(&dir.join("generations.csv"), &generations_csv(history))?;
    let champion = run.champion().context("the run played no generation")?;
    let meta = Meta {
        id: Some(champion.hash.to_string()),
        run: Some(run.config().name.clone()),
        generation: Some(u64::from(result.generation)),
        fitness: None,
        engine: Some(run.config().game.engine).filter(|&e| e != arena::Engine::V1),
    };
    write(
        &dir.join("champion.json"),
        &neural::json::to_json(&champion.genome, Some(&meta)),
    )?;
    write(
        &dir.join("evaluation.json"),
        &serde_json::to_string_pretty(result)?,
    )
}

/// Fig. 5's statistics and the absolute fitness, one line a generation.
fn generations_csv(history: &[GenerationRecord]) -> String {
    let mut csv = String::from(
        "generation,best,mean,poorest,wins,positive,champion_slot,champion,kb_games,kb_wins,kb_win_rate,kb_ci_low,kb_ci_high\n",
    );
    for r in history {
        let s = &r.stats;
        let _ = write!(
            csv,
            "{},{},{},{},{},{},{},{}",
            r.generation, s.best, s.mean, s.poorest, s.wins, s.positive, s.champion, r.champion_id
        );
        match r.absolute {
            Some(t) => {
                let (lo, hi) = t.ci95();
                let _ = writeln!(
                    csv,
                    ",{},{},{},{},{}",
                    t.games(),
                    t.wins,
                    t.win_rate(),
                    lo,
                    hi
                );
            }
            None => csv.push_str(",,,,,\n"),
        }
    }
    csv
}

fn write_summary(
    args: &ExperimentArgs,
    config: &RunConfig,
    seeds: &[u64],
    results: &[SeedResult],
) -> Result<()> {
    let trained = results
        .iter()
        .fold(Tally::default(), |t, r| add(t, r.trained.tally));
    let unseen = results
        .iter()
        .fold(Tally::default(), |t, r| add(t, r.unseen_pooled.tally));
    let summary = Summary {
        name: &config.name,
        seeds: seeds.to_vec(),
        games_per_world: args.games,
        eval_seed: args.eval_seed,
        config,
        per_seed: results,
        trained_pooled: WorldResult::new(world_name(&config.world), true, trained),
        unseen_pooled: WorldResult::new("unseen (pooled)".into(), false, unseen),
    };
    write(
        &args.out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    let mut md = format!(
        "# {} — champions against the knowledge-based controller\n\n{} games per world (§V-C: new random places, half with each colour; evaluation seed {}). W / L / D from the champion's side; 95 % Wilson intervals.\n\n| seed | champion | {} | unseen worlds (pooled) | first win, first fitness 3, mode 2 from (generation) |\n|---|---|---|---|---|\n",
        config.name,
        args.games,
        args.eval_seed,
        world_name(&config.world)
    );
    let cell = |w: &WorldResult| {
        format!(
            "{} / {} / {} ({:.1} %, [{:.3}, {:.3}])",
            w.tally.wins,
            w.tally.losses,
            w.tally.draws,
            100.0 * w.win_rate,
            w.ci95[0],
            w.ci95[1]
        )
    };
    let landmark = |g: Option<u32>| g.map_or("never".to_string(), |g| g.to_string());
    for r in results {
        let _ = writeln!(
            md,
            "| {} | `{}` | {} | {} | {}, {}, {} |",
            r.seed,
            &r.champion[..12],
            cell(&r.trained),
            cell(&r.unseen_pooled),
            landmark(r.landmarks.first_win),
            landmark(r.landmarks.first_fitness_3),
            landmark(r.landmarks.mode2_from)
        );
    }
    let _ = writeln!(
        md,
        "| all | | {} | {} | |",
        cell(&summary.trained_pooled),
        cell(&summary.unseen_pooled)
    );
    if let Some(first) = results.first() {
        let _ = write!(md, "\nUnseen worlds: ");
        let names: Vec<&str> = first.unseen.iter().map(|w| w.world.as_str()).collect();
        let _ = writeln!(md, "{}.", names.join(", "));
    }
    write(&args.out.join("summary.md"), &md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists() {
        assert_eq!(parse_seeds("1-5").unwrap(), vec![1, 2, 3, 4, 5]);
        assert_eq!(parse_seeds("3, 1,8-9,1").unwrap(), vec![3, 1, 8, 9]);
        for bad in ["", "x", "5-1", "1-", "0-100000"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }
}
