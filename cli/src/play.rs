//! `evoctf play` and `evoctf evaluate`: games on this machine, no coordinator.

use anyhow::{Context, Result, bail};
use arena::evaluation::{Tally, play_evaluation_game};
use arena::{Controller, Game, GameConfig, PlacementRule, Team, World, WorldSpec};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use neural::Network;
use rayon::prelude::*;
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// A controller named on the command line: a genome file or `kb`.
pub enum Player {
    Kb,
    Net {
        path: PathBuf,
        network: Box<Network>,
        /// The engine its metadata says it was evolved on.
        engine: Option<arena::Engine>,
    },
}

impl Player {
    pub fn load(arg: &str) -> Result<Player> {
        if arg == "kb" {
            return Ok(Player::Kb);
        }
        let path = PathBuf::from(arg);
        let doc = crate::step::read_document(&path)?;
        Ok(Player::Net {
            network: Box::new(Network::new(&doc.genome)),
            // A genome with metadata that names no engine was evolved on
            // engine 1 (its JSON leaves engine 1 unsaid).
            engine: doc.meta.map(|m| m.engine.unwrap_or(arena::Engine::V1)),
            path,
        })
    }

    /// Warns (on stderr) when the genome was evolved on another engine than
    /// the one it is about to play on: it may then act otherwise.
    pub fn warn_if_evolved_on_another_engine(&self, engine: arena::Engine) {
        if let Player::Net {
            path,
            engine: Some(evolved),
            ..
        } = self
            && *evolved != engine
        {
            eprintln!(
                "evoctf: warning: {} was evolved on engine {evolved}, and plays on engine {engine} here (--engine {evolved} plays it as it was evolved)",
                path.display()
            );
        }
    }

    pub fn controller(&self) -> Controller<'_> {
        match self {
            Player::Kb => Controller::KnowledgeBased,
            Player::Net { network, .. } => Controller::Network(network),
        }
    }

    pub fn name(&self) -> String {
        match self {
            Player::Kb => "kb".into(),
            Player::Net { path, .. } => path.display().to_string(),
        }
    }
}

/// Game options shared by `play` and `evaluate`.
#[derive(Debug, clap::Args)]
pub struct GameArgs {
    /// World: `fig6`, `open`, `random:SEED` or `{"random": SEED}`.
    #[arg(long, default_value = "fig6")]
    pub world: String,
    /// Robots per team.
    #[arg(long, default_value_t = GameConfig::default().robots_per_team)]
    pub robots_per_team: usize,
    /// Sensor sectors (the network must have 5 × this many inputs).
    #[arg(long, default_value_t = GameConfig::default().sensor_sectors)]
    pub sensor_sectors: usize,
    /// Ticks before a game is a draw.
    #[arg(long, default_value_t = GameConfig::default().max_ticks)]
    pub max_ticks: u32,
    /// Where robots start: `anywhere` (in all free space, at least 1 m
    /// from both goals: the yardstick game of every figure in
    /// docs/RESULTS.md) or `home` (by their own goal, as in the paper's
    /// Fig. 4a).
    #[arg(long, value_name = "RULE", default_value_t = PlacementRule::Anywhere)]
    pub placement: PlacementRule,
    /// With `--placement home`: the least distance of a robot from its own
    /// goal's centre (m).
    #[arg(long, value_name = "M", default_value_t = GameConfig::default().home_min)]
    pub home_min: f32,
    /// With `--placement home`: the greatest distance of a robot from its
    /// own goal's centre (m).
    #[arg(long, value_name = "M", default_value_t = GameConfig::default().home_radius)]
    pub home_radius: f32,
    /// The engine that computes the games (docs/MODEL.md §7): 1, the
    /// yardstick of every figure in docs/RESULTS.md, 2 or 3 (`f32`, the
    /// same bits on every CPU). Default: the engine a genome's metadata
    /// names (a run's champion names its run's engine; engine 1 goes
    /// unsaid), else 1; two genomes that name different engines need it.
    #[arg(long, value_name = "N")]
    pub engine: Option<arena::Engine>,
}

/// The engine the games are played on: `--engine`, else the one the
/// genomes' metadata names, else engine 1 (the yardstick's: KB, and the
/// committed genomes, name none).
fn engine_for(chosen: Option<arena::Engine>, players: [&Player; 2]) -> Result<arena::Engine> {
    if let Some(engine) = chosen {
        return Ok(engine);
    }
    let named: Vec<(String, arena::Engine)> = players
        .iter()
        .filter_map(|p| match p {
            Player::Net {
                path,
                engine: Some(e),
                ..
            } => Some((path.display().to_string(), *e)),
            _ => None,
        })
        .collect();
    match named.as_slice() {
        [(a, ea), (b, eb)] if ea != eb => bail!(
            "{a} was evolved on engine {ea} and {b} on engine {eb}: say which engine plays them (--engine N)"
        ),
        [(_, e), ..] => Ok(*e),
        [] => Ok(arena::Engine::V1),
    }
}

impl GameArgs {
    /// The world and the game, on the engine [`engine_for`] chooses for
    /// these players.
    pub fn resolve(&self, players: [&Player; 2]) -> Result<(World, GameConfig)> {
        let engine = engine_for(self.engine, players)?;
        let spec: WorldSpec = self.world.parse()?;
        let world = World::from_spec(&spec)?;
        let config = GameConfig {
            robots_per_team: self.robots_per_team,
            sensor_sectors: self.sensor_sectors,
            max_ticks: self.max_ticks,
            placement: self.placement,
            home_min: self.home_min,
            home_radius: self.home_radius,
            engine,
            ..GameConfig::default()
        };
        config.validate()?;
        Ok((world, config))
    }
}

#[derive(Serialize)]
struct PlayReport<'a> {
    #[serde(flatten)]
    outcome: arena::Outcome,
    seed: u64,
    world: &'a str,
    placement: PlacementRule,
    engine: arena::Engine,
    controllers: Controllers,
}

#[derive(Serialize)]
struct Controllers {
    red: String,
    green: String,
}

pub fn play(
    red: &str,
    green: &str,
    seed: u64,
    game: &GameArgs,
    replay: Option<&Path>,
    sensor_robot: Option<usize>,
) -> Result<()> {
    let (red, green) = (Player::load(red)?, Player::load(green)?);
    let (world, config) = game.resolve([&red, &green])?;
    for p in [&red, &green] {
        p.warn_if_evolved_on_another_engine(config.engine);
    }
    // Check the replay destination before spending time on the game.
    let format = match replay {
        None => None,
        Some(path) => match path.extension().and_then(|e| e.to_str()) {
            Some("json") => Some("json"),
            Some("svg") => Some("svg"),
            _ => bail!(
                "--replay {}: the file name must end in .json or .svg",
                path.display()
            ),
        },
    };
    let g = Game::new(&world, &config, red.controller(), green.controller(), seed)?;
    let outcome = match (replay, format) {
        (Some(path), Some(format)) => {
            let (outcome, replay) = g.run_with_replay(sensor_robot);
            let text = if format == "svg" {
                dashboard::draw::replay_svg(&replay)
            } else {
                serde_json::to_string(&replay)?
            };
            std::fs::write(path, text)
                .with_context(|| format!("cannot write the replay to {}", path.display()))?;
            outcome
        }
        _ => g.run(),
    };
    let report = PlayReport {
        outcome,
        seed,
        world: &world.name,
        placement: config.placement,
        engine: config.engine,
        controllers: Controllers {
            red: red.name(),
            green: green.name(),
        },
    };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

#[derive(Serialize)]
struct EvaluationReport {
    games: u32,
    wins: u32,
    losses: u32,
    draws: u32,
    win_rate: f64,
    ci95: [f64; 2],
    as_red: Tally,
    as_green: Tally,
    genome: String,
    opponent: String,
    world: String,
    placement: PlacementRule,
    engine: arena::Engine,
    seed: u64,
}

pub fn evaluate(
    genome: &str,
    opponent: &str,
    games: u32,
    seed: u64,
    game: &GameArgs,
    json: bool,
    threads: Option<usize>,
) -> Result<()> {
    if games == 0 {
        bail!("--games must be at least 1");
    }
    let (me, them) = (Player::load(genome)?, Player::load(opponent)?);
    let (world, config) = game.resolve([&me, &them])?;
    for p in [&me, &them] {
        p.warn_if_evolved_on_another_engine(config.engine);
    }
    // Fail on a mismatched controller now, not in a worker thread.
    Game::new(&world, &config, me.controller(), them.controller(), seed)?;
    let arena = arena::Arena::new(world);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .context("cannot start the game threads")?;
    let progress = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(u64::from(games)), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} games, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results: Vec<Result<(Team, arena::Outcome)>> = pool.install(|| {
        (0..games)
            .into_par_iter()
            .map(|i| {
                let (side, outcome) = play_evaluation_game(
                    &arena,
                    &config,
                    me.controller(),
                    them.controller(),
                    seed,
                    u64::from(i),
                )
                .with_context(|| format!("game {i}"))?;
                progress.inc(1);
                Ok((side, outcome))
            })
            .collect()
    });
    progress.finish_and_clear();
    let (mut all, mut as_red, mut as_green) =
        (Tally::default(), Tally::default(), Tally::default());
    for r in results {
        let (side, outcome) = r?;
        all.add(&outcome, side);
        match side {
            Team::Red => as_red.add(&outcome, side),
            Team::Green => as_green.add(&outcome, side),
        }
    }
    let (lo, hi) = all.ci95();
    let report = EvaluationReport {
        games: all.games(),
        wins: all.wins,
        losses: all.losses,
        draws: all.draws,
        win_rate: all.win_rate(),
        ci95: [lo, hi],
        as_red,
        as_green,
        genome: me.name(),
        opponent: them.name(),
        world: arena.world().name.clone(),
        placement: config.placement,
        engine: config.engine,
        seed,
    };
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        // Engine 1 (the yardstick's) goes unsaid, as before engines existed.
        let engine = match report.engine {
            arena::Engine::V1 => String::new(),
            other => format!(", engine {other}"),
        };
        println!(
            "{} vs {} on {} (placement {}{engine}): {} games, {} wins, {} losses, {} draws",
            report.genome,
            report.opponent,
            report.world,
            report.placement,
            report.games,
            report.wins,
            report.losses,
            report.draws
        );
        println!(
            "win rate {:.3}, 95% CI [{:.3}, {:.3}] (Wilson); as red {}-{}-{}, as green {}-{}-{}",
            report.win_rate,
            lo,
            hi,
            as_red.wins,
            as_red.losses,
            as_red.draws,
            as_green.wins,
            as_green.losses,
            as_green.draws
        );
    }
    Ok(())
}
