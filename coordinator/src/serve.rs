//! The service as one call: [`serve`] opens the store, loads the runs,
//! starts what the configuration asks for, serves the worker protocol and
//! the REST API on the listeners it is given, drives the generations and
//! runs the local workers, until `shutdown` resolves; then it stops the
//! local workers, the servers, and stores what is in hand.
//!
//! The `coordinator` binary parses its arguments into a [`Config`]
//! ([`crate::cli`]), binds the addresses and calls it; a test calls it on
//! ports of its own.

use crate::grpc::{Auth, SchedulerService, auth};
use crate::http::access::Reads;
use crate::http::{AppState, router};
use crate::service::{Coordinator, SystemClock, Verification};
use crate::store::{Store, Synchronous};
use anyhow::{Context, Result};
use evolution::RunConfig;
use evolution::experiment::ExperimentSpec;
use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;

/// Everything the service runs with.
#[derive(Debug)]
pub struct Config {
    /// The SQLite database file (created if missing).
    pub db: PathBuf,
    pub synchronous: Synchronous,
    /// How long a lease lasts without a heartbeat.
    pub lease: Duration,
    pub verification: Verification,
    /// The operator's token (none: loopback only).
    pub token: Option<String>,
    /// Who may read: decided by the HTTP address, or said.
    pub reads: ReadAccess,
    /// A token that reads `/metrics` only (a Prometheus's).
    pub scrape_token: Option<String>,
    /// TLS for the worker protocol.
    pub tls: Option<Tls>,
    /// The memory limit (none: no limit).
    pub memory_limit: Option<crate::memory::Limit>,
    /// Workers started in this process, through the same gRPC path.
    pub local_workers: usize,
    /// What to start.
    pub start: Start,
}

/// Who may read the REST API and the dashboard (docs/RELIABILITY.md, "Who
/// may read").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReadAccess {
    /// Private when HTTP is served beyond loopback, public on it.
    #[default]
    ByAddress,
    /// Public wherever it is served (`--public-reads`).
    Public,
    /// Private wherever it is served (`--private-reads`).
    Private,
}

impl ReadAccess {
    /// What it comes to for HTTP served on `http`.
    pub fn on(self, http: SocketAddr) -> Reads {
        match self {
            ReadAccess::ByAddress if http.ip().is_loopback() => Reads::Public,
            ReadAccess::Public => Reads::Public,
            ReadAccess::ByAddress | ReadAccess::Private => Reads::Private,
        }
    }
}

/// What the service starts when it comes up.
#[derive(Debug, Default)]
pub struct Start {
    /// A run from a file, unless the database holds a run of its name (then
    /// its configuration must be the stored one).
    pub run: Option<RunFile>,
    /// Experiments from files (one the database holds goes on).
    pub experiments: Vec<(PathBuf, ExperimentSpec)>,
    /// The paper's run when the database holds none and nothing else is
    /// asked for.
    pub default_run: bool,
}

/// A run configuration read from a file.
#[derive(Debug, Clone)]
pub struct RunFile {
    pub path: PathBuf,
    pub config: RunConfig,
    /// Whether the file names the run's engine (one that does not continues
    /// a stored run on its engine).
    pub names_engine: bool,
}

/// The worker protocol's TLS: the configuration, and the files it was
/// read from (for the message if it is not usable).
#[derive(Debug, Clone)]
pub struct Tls {
    pub config: tonic::transport::ServerTlsConfig,
    pub files: String,
}

/// The sockets the service listens on, bound by the caller.
#[derive(Debug)]
pub struct Listeners {
    pub http: TcpListener,
    pub grpc: TcpListener,
}

impl Listeners {
    /// Binds `http` and `grpc` (the gRPC socket with a backlog for a
    /// thousand workers that connect at once).
    pub async fn bind(http: SocketAddr, grpc: SocketAddr) -> Result<Listeners> {
        let grpc = listen(grpc).with_context(|| format!("cannot listen on {grpc} (gRPC)"))?;
        let http = TcpListener::bind(http)
            .await
            .with_context(|| format!("cannot listen on {http} (HTTP)"))?;
        Ok(Listeners { http, grpc })
    }
}

/// Serves until `shutdown` resolves (see the module's documentation).
pub async fn serve(
    config: Config,
    listeners: Listeners,
    shutdown: impl Future<Output = ()>,
) -> Result<()> {
    let http_addr = listeners.http.local_addr()?;
    let grpc_addr = listeners.grpc.local_addr()?;
    refuse_open_doors(&config, http_addr, grpc_addr)?;
    for warning in plain_text_tokens(
        &http_addr,
        &grpc_addr,
        config.token.is_some(),
        config.tls.is_some(),
    ) {
        tracing::warn!("{warning}");
    }
    let store = Store::open_with(&config.db, config.synchronous).await?;
    let coordinator = Coordinator::load_with(
        store,
        config.lease,
        config.verification,
        Arc::new(SystemClock),
    )
    .await?;
    let locals = config.local_workers;
    if let Some(limit) = config.memory_limit.clone() {
        let budget = crate::memory::Budget::new(limit, locals, worker::client::CACHE_BYTES as u64);
        if let Some((0, limit, source)) = budget.for_genomes() {
            anyhow::bail!(
                "the memory limit of {} ({source}) leaves nothing for genomes: the coordinator keeps {} for itself and its {locals} local workers' caches of networks (64 MiB each); give it more memory, or fewer local workers (--local-workers)",
                crate::memory::mb(limit),
                crate::memory::mb(budget.reserve)
            );
        }
        coordinator.set_memory(budget).await?;
    }
    start_runs(&coordinator, &config.start).await?;

    let (stop, stopped) = watch::channel(false);
    // The gRPC server stops after the local workers, so that they can
    // report the batch in hand.
    let (grpc_stop_tx, grpc_stop) = watch::channel(false);
    let service = tonic::service::interceptor::InterceptedService::new(
        proto::SchedulerServer::new(SchedulerService {
            coordinator: coordinator.clone(),
            stopping: stopped.clone(),
        })
        .max_decoding_message_size(proto::MAX_MESSAGE_BYTES)
        .max_encoding_message_size(proto::MAX_MESSAGE_BYTES),
        auth(config.token.clone(), coordinator.credentials()),
    );
    let tls = config.tls.is_some();
    let mut builder = server();
    if let Some(tls) = config.tls {
        builder = builder
            .tls_config(tls.config)
            .with_context(|| format!("{}: not a usable certificate and key", tls.files))?;
    }
    let grpc = tokio::spawn(serve_grpc(
        builder,
        service.clone(),
        listeners.grpc,
        grpc_stop.clone(),
    ));
    // With TLS, the local workers (in this process) reach the same service
    // on a loopback port of their own, in plain text: it never leaves the
    // machine, and the token, if any, is still checked.
    let local_addr = if tls {
        let listener = TcpListener::bind((std::net::Ipv4Addr::LOCALHOST, 0))
            .await
            .context("cannot listen on a loopback port for the local workers")?;
        let addr = listener.local_addr()?;
        tokio::spawn(serve_grpc(server(), service, listener, grpc_stop));
        addr
    } else {
        grpc_addr
    };

    let reads = config.reads.on(http_addr);
    let app = router(AppState {
        reads,
        scrape_token: config.scrape_token.clone(),
        ..AppState::new(coordinator.clone(), config.token.clone())
    });
    let mut http_stop = stopped.clone();
    let http = tokio::spawn(async move {
        axum::serve(listeners.http, app)
            .with_graceful_shutdown(async move {
                let _ = http_stop.changed().await;
            })
            .await
    });
    let private_reads = reads == Reads::Private;
    tracing::info!(http = %http_addr, grpc = %grpc_addr, tls, private_reads, db = %config.db.display(), "coordinator ready");

    tokio::spawn(coordinator.clone().drive());
    // A credential added, rotated or revoked on the database file by
    // `coordinator workers ...` is noticed within a second.
    tokio::spawn({
        let c = coordinator.clone();
        async move {
            let mut every = tokio::time::interval(Duration::from_secs(1));
            loop {
                every.tick().await;
                if let Err(e) = c.refresh_credentials().await {
                    tracing::warn!(error = %e, "cannot read the worker credentials; will retry");
                }
            }
        }
    });

    let workers: Vec<_> = (0..locals)
        .map(|i| {
            let options = worker::client::WorkerOptions {
                coordinator: format!("http://{local_addr}"),
                threads: 1,
                token: config.token.clone(),
                name: format!("local-{i}"),
                tls_ca: None,
                tls_domain: None,
                local_key: Some(coordinator.local_key().to_string()),
                metrics: Arc::new(worker::metrics::Metrics::new(1)),
                protocol: proto::PROTOCOL,
            };
            tokio::spawn(worker::client::run(options, stopped.clone()))
        })
        .collect();

    shutdown.await;
    tracing::info!("shutting down");
    // Every receiver listens until it is told; none has gone before.
    stop.send_replace(true);
    for w in workers {
        if tokio::time::timeout(Duration::from_secs(10), w)
            .await
            .is_err()
        {
            tracing::warn!("a local worker did not stop within 10 s");
        }
    }
    grpc_stop_tx.send_replace(true);
    if tokio::time::timeout(Duration::from_secs(5), http)
        .await
        .is_err()
    {
        tracing::warn!("the REST API did not stop within 5 s");
    }
    if tokio::time::timeout(Duration::from_secs(5), grpc)
        .await
        .is_err()
    {
        tracing::warn!("the worker protocol did not stop within 5 s");
    }
    // Results accepted and not stored yet: stored, so nothing is played
    // again after a restart.
    if let Err(e) = coordinator.flush().await {
        tracing::error!(error = format!("{e:#}"), "cannot store the last results");
    }
    coordinator.close_store().await;
    // The generations in play end here, so that they are exported before
    // the exporter stops (their children already were).
    coordinator.end_traces();
    Ok(())
}

/// A service beyond loopback without a token would let anyone join as a
/// worker or change the runs: refused.
fn refuse_open_doors(config: &Config, http: SocketAddr, grpc: SocketAddr) -> Result<()> {
    if config.token.is_none() && !http.ip().is_loopback() {
        anyhow::bail!(
            "refusing to serve HTTP on the non-loopback address {http} without a token: set --token (or EVOCTF_TOKEN)"
        );
    }
    if config.token.is_none() && config.reads == ReadAccess::Private {
        anyhow::bail!(
            "--private-reads needs the operator's token (--token or EVOCTF_TOKEN): the readers are issued with it"
        );
    }
    if config.token.is_none() && !grpc.ip().is_loopback() {
        anyhow::bail!(
            "refusing to serve gRPC on the non-loopback address {grpc} without a token (anyone on the network could join as a worker): set --token (or EVOCTF_TOKEN)"
        );
    }
    Ok(())
}

/// Starts what `start` asks for: the run of a file (unless it continues a
/// stored one, whose configuration must be the file's), the experiments of
/// files, and the default run if the database holds no run and nothing
/// else was asked for.
async fn start_runs(coordinator: &Coordinator, start: &Start) -> Result<()> {
    let existing = coordinator.runs().await?;
    let asked = start.run.is_some() || !start.experiments.is_empty();
    // A run of the file's name continues; its stored configuration (filled
    // in: every earlier release's run reads as the game it was) must be
    // the file's, or the file does not describe the run it would continue.
    let known = start.run.as_ref().and_then(|f| {
        existing
            .iter()
            .find(|r| r.name == f.config.name)
            .map(|r| (f, r))
    });
    if let Some((file, r)) = known {
        // As created: an extension is not part of the configuration. A
        // file that leaves the engine unsaid continues the run on its own
        // (a run of an earlier release is engine 1, whatever engine a new
        // run gets now).
        let stored = r.created_config();
        let mut config = file.config.clone();
        if !file.names_engine {
            config.game.engine = stored.game.engine;
        }
        let differences = stored.differences(&config);
        if !differences.is_empty() {
            let list: Vec<String> = differences
                .iter()
                .map(|(field, stored, file)| {
                    format!("{field}: {stored} stored, {file} in the file")
                })
                .collect();
            anyhow::bail!(
                "--run-config {}: run {} is named {:?} too but has another configuration ({}); name the file's run differently to start a new one, or use the stored configuration (GET /api/runs/{})",
                file.path.display(),
                r.id,
                r.name,
                list.join("; "),
                r.id
            );
        }
        tracing::info!(run = %r.id, name = %r.name, "a run of this name and configuration exists; --run-config starts none");
    } else if let Some(file) = &start.run {
        let id = coordinator
            .create_run(file.config.clone())
            .await
            .map_err(|e| anyhow::anyhow!("cannot start the run: {e}"))?;
        tracing::info!(run = %id, "started the run from {}", file.path.display());
    }
    for (path, spec) in start.experiments.iter().cloned() {
        let name = spec.name.clone();
        let (id, runs, created) = coordinator
            .experiment_from_file(spec)
            .await
            .map_err(|e| anyhow::anyhow!("--experiment {}: {e}", path.display()))?;
        let doing = if created { "started" } else { "continues" };
        tracing::info!(experiment = %id, name = %name, runs = runs.len(), "{doing}: the experiment of {}", path.display());
    }
    if !asked && start.default_run && existing.is_empty() {
        let id = coordinator
            .create_run(RunConfig::default())
            .await
            .map_err(|e| anyhow::anyhow!("cannot start the run: {e}"))?;
        tracing::info!(
            run = %id,
            "started the default experiment (the paper's: P = 20, 500 generations)"
        );
    }
    Ok(())
}

type GrpcService =
    tonic::service::interceptor::InterceptedService<proto::SchedulerServer<SchedulerService>, Auth>;

/// Connections a listener holds before they are accepted. A thousand
/// workers that start at once connect at once: with tokio's 1,024 the
/// queue overflowed while the one async thread was busy, and the kernel
/// reset the connections it had dropped (the capacity bench's joins at
/// 1,024 connections). The kernel caps it at `net.core.somaxconn`.
const LISTEN_BACKLOG: u32 = 8192;

/// A listening socket on `addr` with [`LISTEN_BACKLOG`].
fn listen(addr: SocketAddr) -> std::io::Result<TcpListener> {
    let socket = match addr {
        SocketAddr::V4(_) => tokio::net::TcpSocket::new_v4()?,
        SocketAddr::V6(_) => tokio::net::TcpSocket::new_v6()?,
    };
    // As std's and tokio's bind do: a restarted coordinator need not wait
    // out its old connections' TIME_WAIT.
    socket.set_reuseaddr(true)?;
    socket.bind(addr)?;
    socket.listen(LISTEN_BACKLOG)
}

/// How often the worker protocol's server pings a connection that is
/// quiet, and how long it waits for the answer before it closes it: a
/// worker stopped (SIGSTOP) or cut off is a stream that ends within about
/// this long, its games back in their queues (protocol 4's streams have no
/// heartbeat of their own).
pub const KEEPALIVE: (Duration, Duration) = (Duration::from_secs(10), Duration::from_secs(20));

/// A gRPC server with [`KEEPALIVE`], and a span for each unary call
/// ([`grpc_span`]).
fn server() -> tonic::transport::Server {
    tonic::transport::Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE.0))
        .http2_keepalive_timeout(Some(KEEPALIVE.1))
        .trace_fn(grpc_span)
}

/// A unary call's span (`rpc.*`). A session's stream is no span of its
/// own (it lasts as long as its worker): its batches are
/// (`session::Session`).
fn grpc_span(request: &axum::http::Request<()>) -> tracing::Span {
    let path = request.uri().path();
    let Some((service, method)) = path.trim_start_matches('/').split_once('/') else {
        return tracing::Span::none();
    };
    if method == "Session" {
        return tracing::Span::none();
    }
    tracing::info_span!(
        target: shell::SPANS,
        parent: None,
        "grpc",
        otel.name = path.trim_start_matches('/'),
        otel.kind = "server",
        rpc.system = "grpc",
        rpc.service = service,
        rpc.method = method,
    )
}

/// Serves the worker protocol on `listener` until `stop` changes.
async fn serve_grpc(
    mut builder: tonic::transport::Server,
    service: GrpcService,
    listener: TcpListener,
    mut stop: watch::Receiver<bool>,
) -> std::result::Result<(), tonic::transport::Error> {
    builder
        .add_service(service)
        .serve_with_incoming_shutdown(
            // Small request/response messages: without TCP_NODELAY, Nagle
            // and delayed ACKs add ~40 ms to every round trip.
            tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
            async move {
                let _ = stop.changed().await;
            },
        )
        .await
}

/// What to warn of at start: a token that crosses a non-loopback address
/// in plain text, where anyone on the path can read it (and then join as
/// a worker, or call the API's mutating operations).
fn plain_text_tokens(http: &SocketAddr, grpc: &SocketAddr, token: bool, tls: bool) -> Vec<String> {
    let mut warnings = Vec::new();
    if !token {
        return warnings;
    }
    if !grpc.ip().is_loopback() && !tls {
        warnings.push(format!(
            "workers send the token to {grpc} in plain text: anyone on the network path can read it; give the coordinator --tls-cert and --tls-key (deploy/README.md, \"TLS for gRPC\")"
        ));
    }
    if !http.ip().is_loopback() {
        warnings.push(format!(
            "the REST API on {http} is plain HTTP: a token sent to it crosses the network in plain text; put it behind a TLS-terminating proxy, or keep it on loopback"
        ));
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_store_traces_under_the_target_the_binaries_export() {
        assert_eq!(store::SPANS, shell::SPANS);
    }

    #[test]
    fn reads_are_private_beyond_loopback_unless_said_otherwise() {
        let local: SocketAddr = "127.0.0.1:8080".parse().unwrap();
        let local6: SocketAddr = "[::1]:8080".parse().unwrap();
        let open: SocketAddr = "0.0.0.0:8080".parse().unwrap();
        let lan: SocketAddr = "192.168.1.5:8080".parse().unwrap();
        assert_eq!(ReadAccess::ByAddress.on(local), Reads::Public);
        assert_eq!(ReadAccess::ByAddress.on(local6), Reads::Public);
        assert_eq!(ReadAccess::ByAddress.on(open), Reads::Private);
        assert_eq!(ReadAccess::ByAddress.on(lan), Reads::Private);
        assert_eq!(ReadAccess::Public.on(open), Reads::Public);
        assert_eq!(ReadAccess::Private.on(local), Reads::Private);
    }

    #[test]
    fn a_token_crossing_the_network_in_plain_text_is_warned_of() {
        let local: SocketAddr = "127.0.0.1:8080".parse().unwrap();
        let open: SocketAddr = "0.0.0.0:50051".parse().unwrap();
        // No token, or loopback only: nothing to warn of.
        assert!(plain_text_tokens(&open, &open, false, false).is_empty());
        assert!(plain_text_tokens(&local, &local, true, false).is_empty());
        // gRPC beyond loopback without TLS.
        let w = plain_text_tokens(&local, &open, true, false);
        assert_eq!(w.len(), 1);
        assert!(w[0].contains("0.0.0.0:50051 in plain text"), "{w:?}");
        assert!(plain_text_tokens(&local, &open, true, true).is_empty());
        // HTTP beyond loopback is plain HTTP, TLS for gRPC or not.
        let w = plain_text_tokens(&open, &local, true, true);
        assert_eq!(w.len(), 1);
        assert!(w[0].contains("plain HTTP"), "{w:?}");
    }
}
