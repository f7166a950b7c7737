//! `evoctf`: the local tools in one binary — `play`, `evaluate`, `step` and
//! `experiment`. None of them needs a coordinator.
//!
//! A thin shell: argument parsing, files and standard streams here; every
//! computation lives in the pure libraries (`neural`, `arena`, `evolution`).

mod experiment;
mod play;
mod report;
mod step;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "evoctf",
    version,
    about = "evoctf's local tools: play, evaluate, step, experiment",
    long_about = "evoctf's local tools: games, measurements and whole runs on this \
        machine, no coordinator needed. The service itself is `coordinator` and \
        `worker`."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a controller network step by step on inputs from stdin.
    ///
    /// Reads one JSON array of input values per line on stdin (as many as
    /// the genome has inputs; blank lines are skipped) and prints, per line,
    /// one JSON array of the output values after that network update
    /// (docs/MODEL.md §2). The network state carries over from line to line,
    /// starting from the all-zero initial state. A bad genome or a bad line
    /// exits non-zero with a message naming the problem.
    Step {
        /// Genome file in the `evoctf-genome/1` JSON format.
        #[arg(long, value_name = "FILE")]
        genome: PathBuf,
        /// The engine that computes each step (docs/MODEL.md §7): 1 (`f64`),
        /// 2 or 3 (`f32`; inputs are rounded to `f32` first).
        #[arg(long, value_name = "N", default_value_t = arena::Engine::V1)]
        engine: arena::Engine,
    },
    /// Play one game and print its outcome as JSON.
    ///
    /// G is a genome file (`evoctf-genome/1`) or `kb` for the
    /// knowledge-based controller. The seed places robots and goals; the
    /// same arguments always give the same game.
    Play {
        /// The red team's controller: a genome file or `kb`.
        #[arg(long, value_name = "G")]
        red: String,
        /// The green team's controller: a genome file or `kb`.
        #[arg(long, value_name = "G")]
        green: String,
        #[arg(long, value_name = "S")]
        seed: u64,
        /// Also write the game's replay: FILE.json (data) or FILE.svg (the
        /// maze with every robot's path, as in the paper's Fig. 6).
        #[arg(long, value_name = "FILE")]
        replay: Option<PathBuf>,
        /// Record this robot's sensor readings in the JSON replay (0-based,
        /// red robots first).
        #[arg(long, value_name = "I")]
        sensor_robot: Option<usize>,
        #[command(flatten)]
        game: play::GameArgs,
    },
    /// Measure a controller against an opponent (the paper's §V-C).
    ///
    /// Plays N games, each from new random places (seeds derived from S),
    /// the genome red in even games and green in odd ones, on all cores.
    /// Prints wins, losses, draws and the win rate with its 95% Wilson
    /// interval, from the genome's side.
    Evaluate {
        /// The controller measured: a genome file or `kb`.
        #[arg(long, value_name = "G")]
        genome: String,
        /// Its opponent: a genome file or `kb`.
        #[arg(long, value_name = "G")]
        opponent: String,
        #[arg(long, value_name = "N")]
        games: u32,
        #[arg(long, value_name = "S")]
        seed: u64,
        /// Print one JSON object: {"games", "wins", "losses", "draws",
        /// "win_rate", "ci95": [low, high], ...}.
        #[arg(long)]
        json: bool,
        /// Game threads (default: one per CPU).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        #[command(flatten)]
        game: play::GameArgs,
    },
    /// Evolve whole runs in this process, one per seed, and measure each
    /// champion against the knowledge-based controller.
    ///
    /// Reads a run configuration (TOML, or JSON if the name ends in .json;
    /// the same files `coordinator --run-config` takes), runs it to the end
    /// for every seed with the arena on this machine's cores — exactly the
    /// run the service would make — and writes into DIR, per seed:
    /// generations.json and generations.csv (Fig. 5 and absolute fitness),
    /// champion.json (the exported champion, evoctf-genome/1) and
    /// evaluation.json (the champion against KB by the §V-C protocol:
    /// GAMES games from new random places, half with each colour, Wilson
    /// 95% interval, in the run's world and in every --unseen world);
    /// then summary.json and summary.md over the seeds. The same inputs
    /// always write the same files.
    Experiment(experiment::ExperimentArgs),
    /// Draw the charts and the options table of docs/RESULTS.md from
    /// `evoctf experiment` output directories: fig5-paper.svg and
    /// fig5-strong.svg (Fig. 5 for every seed of each recipe; with
    /// --paper-home and --strong-home also those of the `home` game),
    /// absolute.svg (the recipes' win rate against KB during evolution),
    /// fig8.svg (Fig. 8 with the paper's numbers beside ours) and
    /// options.md.
    Report(report::ReportArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Step { genome, engine } => step::run(
            &genome,
            engine,
            std::io::stdin().lock(),
            std::io::stdout().lock(),
        ),
        Command::Play {
            red,
            green,
            seed,
            replay,
            sensor_robot,
            game,
        } => play::play(&red, &green, seed, &game, replay.as_deref(), sensor_robot),
        Command::Evaluate {
            genome,
            opponent,
            games,
            seed,
            json,
            threads,
            game,
        } => play::evaluate(&genome, &opponent, games, seed, &game, json, threads),
        Command::Experiment(args) => experiment::run(&args),
        Command::Report(args) => report::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("evoctf: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
