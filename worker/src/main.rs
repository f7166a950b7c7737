//! `worker`: evoctf's stateless simulation worker.
//!
//! A thin shell: argument parsing here; the protocol loop lives in this
//! crate's library (`worker::client`) and every computation in the pure
//! libraries (`neural`, `arena`). The local tools (`play`, `evaluate`,
//! `step`, `experiment`) are the `evoctf` binary's.

use clap::Parser;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "worker",
    version,
    about = "evoctf simulation worker",
    long_about = "evoctf simulation worker: leases games from the coordinator over \
        gRPC, plays them on all threads and reports the results; reconnects when \
        the coordinator is away; SIGTERM or Ctrl-C finishes and reports the batch \
        in hand, then exits. The local tools (play, evaluate, step, experiment) \
        are the `evoctf` binary's."
)]
struct Cli {
    /// The coordinator's gRPC address, e.g. http://127.0.0.1:50051.
    #[arg(long, env = "EVOCTF_COORDINATOR", value_name = "URL")]
    coordinator: String,
    /// Games played at once (default: one per CPU).
    #[arg(long, env = "EVOCTF_THREADS", value_name = "N")]
    threads: Option<usize>,
    #[command(flatten)]
    token: shell::TokenArg,
    /// Name shown in the coordinator's logs and on its workers page
    /// (default: the host name, from /proc/sys/kernel/hostname).
    #[arg(long, env = "EVOCTF_WORKER_NAME", value_name = "NAME")]
    name: Option<String>,
    /// For an https:// coordinator: the CA certificate(s), PEM, that its
    /// certificate must chain to (default: the public roots).
    #[arg(long, env = "EVOCTF_TLS_CA", value_name = "FILE")]
    tls_ca: Option<std::path::PathBuf>,
    /// For an https:// coordinator: the name its certificate must carry,
    /// when it is not the address's host (e.g. connecting by IP address).
    #[arg(long, env = "EVOCTF_TLS_DOMAIN", value_name = "NAME")]
    tls_domain: Option<String>,
    /// Serve Prometheus metrics at http://ADDR/metrics (games by winner,
    /// game seconds, leases, reconnects, build info); off by default.
    #[arg(long, env = "EVOCTF_WORKER_METRICS", value_name = "ADDR")]
    metrics: Option<std::net::SocketAddr>,
    /// The protocol to speak: 4, one stream (the default), or 3, the unary
    /// calls of the release before (e.g. through a proxy that breaks
    /// long-lived streams). A worker speaking 4 falls back to 3 by itself
    /// when the coordinator is of the release before.
    #[arg(long, env = "EVOCTF_PROTOCOL", value_name = "N", default_value_t = proto::PROTOCOL,
          value_parser = clap::value_parser!(u32).range(3..=4))]
    protocol: u32,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = serve(cli);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("worker: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The worker service: the gRPC loop of `worker::client` on a tokio runtime.
fn serve(cli: Cli) -> anyhow::Result<()> {
    use anyhow::Context;
    shell::stop_on_panic("the worker");
    let tls_ca = cli
        .tls_ca
        .as_ref()
        .map(|path| {
            std::fs::read(path)
                .with_context(|| format!("cannot read the TLS CA file {}", path.display()))
        })
        .transpose()?;
    let threads = cli
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    if let Some(problem) = cli.name.as_deref().and_then(proto::worker_name_problem) {
        anyhow::bail!("--{problem}");
    }
    let name = cli
        .name
        .unwrap_or_else(|| worker::default_name(std::path::Path::new("/proc/sys/kernel/hostname")));
    // The protocol needs little: one thread (games run on their own).
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    // In the runtime: the trace exporter's requests run on it.
    let telemetry = {
        let _in = runtime.enter();
        shell::init("info", "evoctf-worker")?
    };
    let metrics = std::sync::Arc::new(worker::metrics::Metrics::new(threads));
    runtime.block_on(async move {
        let (stop, stopped) = tokio::sync::watch::channel(false);
        if let Some(addr) = cli.metrics {
            let listener = tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("cannot listen for --metrics on {addr}"))?;
            tracing::info!(
                "metrics at http://{}/metrics",
                listener.local_addr().unwrap_or(addr)
            );
            let (metrics, stopped) = (metrics.clone(), stopped.clone());
            tokio::spawn(async move {
                if let Err(e) = worker::metrics::serve(listener, metrics, stopped).await {
                    tracing::error!(error = %e, "the metrics server stopped");
                }
            });
        }
        tokio::spawn(async move {
            shell::shutdown_signal().await;
            tracing::info!("shutting down after the batch in hand");
            let _ = stop.send(true);
        });
        let done = worker::client::run(
            worker::client::WorkerOptions {
                coordinator: cli.coordinator,
                threads,
                token: cli.token.token,
                name,
                tls_ca,
                tls_domain: cli.tls_domain,
                local_key: None,
                metrics,
                protocol: cli.protocol,
            },
            stopped,
        )
        .await;
        telemetry.shutdown().await;
        done
    })
}
