//! What evoctf's binaries (the coordinator and the worker) share around
//! their cores, written once: the log and trace set-up, the shutdown signal, the
//! shared-token argument and the Prometheus histogram both expose.
//!
//! Nothing here knows of games, runs or the protocol.

mod histogram;
mod telemetry;

pub use histogram::Histogram;
pub use telemetry::{
    SPANS, Telemetry, TelemetryError, init, set_remote_parent, traceparent, traces_on,
};

/// Makes any panic stop the process, after saying so: a panic is a bug,
/// and a process that went on with one of its tasks dead, or with its state
/// half changed under a lock, would go on answering from it. (So no lock is
/// ever taken back from a panic: none survives one.) The coordinator
/// started again resumes exactly where its database stands; a worker joins
/// again and its unreported games are played again.
pub fn stop_on_panic(program: &'static str) {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        // The message, where, and the backtrace if RUST_BACKTRACE asks.
        default(info);
        tracing::error!(
            panic = %info,
            "{program} stops: a panic is a bug; started again it resumes where its database stands"
        );
        std::process::abort();
    }));
}

/// Resolves on SIGTERM or Ctrl-C (Ctrl-C only where there is no SIGTERM).
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        if let Ok(mut term) =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            tokio::select! {
                _ = term.recv() => {}
                _ = tokio::signal::ctrl_c() => {}
            }
            return;
        }
    }
    // No signal can be waited for: this process then stops only when it is
    // killed.
    if tokio::signal::ctrl_c().await.is_err() {
        std::future::pending::<()>().await;
    }
}

/// The shared token of a deployment, as both binaries take it.
#[derive(Debug, Clone, clap::Args)]
pub struct TokenArg {
    /// Shared token: workers present it to the coordinator, which also
    /// requires it of mutating REST calls (`Authorization: Bearer TOKEN`).
    #[arg(
        long,
        env = "EVOCTF_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
}
