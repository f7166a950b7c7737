//! `worker`: evoctf's simulation worker and its local tools.
//!
//! A thin shell: argument parsing, files and standard streams here; every
//! computation lives in the pure libraries (`neural`, `arena`) and the
//! protocol loop in this crate's library (`worker::client`).

mod play;
mod step;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "worker",
    version,
    about = "evoctf simulation worker and local tools",
    long_about = "evoctf simulation worker and local tools.\n\n\
        With --coordinator, runs as a stateless worker: leases games from the \
        coordinator over gRPC, plays them on all threads and reports the results; \
        reconnects when the coordinator is away; SIGTERM or Ctrl-C finishes and \
        reports the batch in hand, then exits. The subcommands are local tools.",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    /// The coordinator's gRPC address, e.g. http://127.0.0.1:50051.
    #[arg(long, env = "EVOCTF_COORDINATOR", value_name = "URL")]
    coordinator: Option<String>,
    /// Games played at once (default: one per CPU).
    #[arg(long, env = "EVOCTF_THREADS", value_name = "N")]
    threads: Option<usize>,
    /// Shared token the coordinator requires, if any.
    #[arg(
        long,
        env = "EVOCTF_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    token: Option<String>,
    /// Name shown in the coordinator's logs (default: the host name).
    #[arg(long, value_name = "NAME")]
    name: Option<String>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a controller network step by step on inputs from stdin.
    ///
    /// Reads one JSON array of input values per line on stdin (as many as
    /// the genome has inputs; blank lines are skipped) and prints, per line,
    /// one JSON array of the output values after that network update (SPEC
    /// §2). The network state carries over from line to line, starting from
    /// the all-zero initial state. A bad genome or a bad line exits non-zero
    /// with a message naming the problem.
    Step {
        /// Genome file in the `evoctf-genome/1` JSON format.
        #[arg(long, value_name = "FILE")]
        genome: PathBuf,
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => match cli.coordinator {
            Some(address) => serve(address, cli.threads, cli.token, cli.name),
            None => Err(anyhow::anyhow!(
                "nothing to do: give --coordinator URL to run as a worker, or a subcommand (see --help)"
            )),
        },
        Some(Command::Step { genome }) => {
            step::run(&genome, std::io::stdin().lock(), std::io::stdout().lock())
        }
        Some(Command::Play {
            red,
            green,
            seed,
            replay,
            sensor_robot,
            game,
        }) => play::play(&red, &green, seed, &game, replay.as_deref(), sensor_robot),
        Some(Command::Evaluate {
            genome,
            opponent,
            games,
            seed,
            json,
            threads,
            game,
        }) => play::evaluate(&genome, &opponent, games, seed, &game, json, threads),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("worker: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The worker service: the gRPC loop of `worker::client` on a tokio runtime.
fn serve(
    address: String,
    threads: Option<usize>,
    token: Option<String>,
    name: Option<String>,
) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        // Colours for a terminal; plain text for files and log collectors.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let name = name
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| format!("worker-{}", std::process::id()));
    // The protocol needs little: one thread (games run on their own).
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let (stop, stopped) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            shutdown_signal().await;
            tracing::info!("shutting down after the batch in hand");
            let _ = stop.send(true);
        });
        worker::client::run(
            worker::client::WorkerOptions {
                coordinator: address,
                threads,
                token,
                name,
            },
            stopped,
        )
        .await
    })
}

async fn shutdown_signal() {
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => {
                    let _ = tokio::signal::ctrl_c().await;
                    return;
                }
            };
        tokio::select! {
            _ = term.recv() => {}
            _ = tokio::signal::ctrl_c() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
