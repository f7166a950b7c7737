//! `coordinator`: with no arguments, the embedded default — `./evoctf.db`,
//! HTTP on 127.0.0.1:8080, gRPC on 127.0.0.1:50051, one local worker per
//! CPU through the same gRPC path, and the paper's experiment if the
//! database holds no run. The arguments are `coordinator::cli`'s; the
//! service is `coordinator::serve`.

use anyhow::{Context, Result};
use clap::Parser;
use coordinator::cli::{Cli, Command, readers_command, workers_command};
use coordinator::serve::{Listeners, serve};

/// At most two malloc arenas, unless the environment says
/// (`MALLOC_ARENA_MAX`). glibc gives threads that allocate at once arenas
/// of their own, up to eight a core, and keeps in each what was freed
/// there: over a long run, as the genomes grew, the coordinator's RSS grew
/// to several times its live heap (docs/RELIABILITY.md, "The long soak":
/// at 8,000 generations 13 MB of heap at most by heaptrack, 26 MB of
/// anonymous memory with glibc's arenas, 17 MB with two; mimalloc held
/// 75 MB). The coordinator's threads (one async, the store's, the ones
/// that breed) rarely allocate at once.
#[allow(unsafe_code)]
fn fewer_malloc_arenas() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("MALLOC_ARENA_MAX").is_none() {
        // SAFETY: mallopt only sets a limit malloc reads when it next
        // picks an arena; it is called before any thread of ours starts
        // and takes no pointer.
        unsafe {
            libc::mallopt(libc::M_ARENA_MAX, 2);
        }
    }
}

fn main() -> Result<()> {
    fewer_malloc_arenas();
    let cli = Cli::parse();
    shell::stop_on_panic("the coordinator");
    // One async thread is plenty for the protocol, the store and HTTP, and
    // a single-threaded runtime wakes no other thread to run a task; the
    // cores are for the games (local workers play on their game threads).
    let runtime = match cli.async_threads {
        1 => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?,
        n => tokio::runtime::Builder::new_multi_thread()
            .worker_threads(usize::from(n))
            .enable_all()
            .build()?,
    };
    // In the runtime: the trace exporter's requests run on it.
    let telemetry = {
        let _in = runtime.enter();
        shell::init("info,sqlx=warn", "evoctf-coordinator")?
    };
    let done = run(&runtime, cli);
    runtime.block_on(telemetry.shutdown());
    done
}

fn run(runtime: &tokio::runtime::Runtime, mut cli: Cli) -> Result<()> {
    match cli.command.take() {
        Some(Command::Workers(command)) => runtime.block_on(workers_command(&cli.db, command)),
        Some(Command::Readers(command)) => runtime.block_on(readers_command(&cli.db, command)),
        Some(Command::Backup { file }) => {
            let made = runtime
                .block_on(coordinator::store::backup(&cli.db, &file))
                .with_context(|| format!("backing up {}", cli.db.display()))?;
            eprintln!(
                "backed up {} to {}: {} runs, {} bytes, integrity check passed",
                cli.db.display(),
                file.display(),
                made.runs,
                made.bytes
            );
            Ok(())
        }
        None => runtime.block_on(async {
            let config = cli.config()?;
            let listeners = Listeners::bind(cli.http, cli.grpc).await?;
            serve(config, listeners, shell::shutdown_signal()).await
        }),
    }
}
