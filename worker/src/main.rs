//! `worker`: evoctf's simulation worker and its local tools.
//!
//! A thin shell: argument parsing, files and standard streams here; every
//! computation lives in the pure libraries (`neural`, later `arena`).

mod step;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "worker",
    version,
    about = "evoctf simulation worker and local tools"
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
    /// one JSON array of the output values after that network update (SPEC
    /// §2). The network state carries over from line to line, starting from
    /// the all-zero initial state. A bad genome or a bad line exits non-zero
    /// with a message naming the problem.
    Step {
        /// Genome file in the `evoctf-genome/1` JSON format.
        #[arg(long, value_name = "FILE")]
        genome: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Step { genome } => {
            step::run(&genome, std::io::stdin().lock(), std::io::stdout().lock())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("worker: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
