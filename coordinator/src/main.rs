//! `coordinator`: with no arguments, the embedded default — `./evoctf.db`,
//! HTTP on 127.0.0.1:8080, gRPC on 127.0.0.1:50051, one local worker per
//! CPU through the same gRPC path, and the paper's experiment if the
//! database holds no run.

use anyhow::{Context, Result};
use clap::Parser;
use coordinator::grpc::{SchedulerService, auth};
use coordinator::http::{AppState, router};
use coordinator::service::{Coordinator, SystemClock};
use coordinator::store::Store;
use evolution::RunConfig;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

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

#[derive(Debug, Parser)]
#[command(
    name = "coordinator",
    version,
    about = "evoctf coordinator: evolution, store, scheduler, REST API"
)]
struct Cli {
    /// SQLite database file (created if missing).
    #[arg(
        long,
        global = true,
        env = "EVOCTF_DB",
        default_value = "evoctf.db",
        value_name = "FILE"
    )]
    db: PathBuf,
    #[command(subcommand)]
    command: Option<Command>,
    /// HTTP address (REST API).
    #[arg(
        long,
        env = "EVOCTF_HTTP",
        default_value = "127.0.0.1:8080",
        value_name = "ADDR"
    )]
    http: SocketAddr,
    /// gRPC address workers connect to.
    #[arg(
        long,
        env = "EVOCTF_GRPC",
        default_value = "127.0.0.1:50051",
        value_name = "ADDR"
    )]
    grpc: SocketAddr,
    /// Local workers started in this process, through the same gRPC path
    /// (default: one per CPU; 0 for none).
    #[arg(long, env = "EVOCTF_LOCAL_WORKERS", value_name = "N")]
    local_workers: Option<usize>,
    /// Threads that serve the workers, the API and the store (default 1:
    /// the cores are for the games of the local workers). A coordinator
    /// with many remote workers and no local ones can use more
    /// (docs/BENCHMARKS.md, "Coordinator capacity").
    #[arg(long, env = "EVOCTF_ASYNC_THREADS", value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u16).range(1..=1024))]
    async_threads: u16,
    /// Do not start the default experiment when the database has no run
    /// (in the environment: 1, true, yes or on; 0, false, no or off).
    #[arg(
        long,
        env = "EVOCTF_NO_DEFAULT_RUN",
        value_parser = clap::builder::BoolishValueParser::new()
    )]
    no_default_run: bool,
    /// Start a run from this configuration file (TOML, or JSON if it ends in
    /// .json) — unless the database already holds a run of that name, so a
    /// restarted container does not start it twice.
    #[arg(long, env = "EVOCTF_RUN_CONFIG", value_name = "FILE")]
    run_config: Option<PathBuf>,
    /// Start an experiment from this file (TOML, or JSON if it ends in
    /// .json: `name`, `seeds`, `config`, `sweep`, `unseen`, `games`) —
    /// unless the database holds it already (then its runs go on, and any
    /// a crash left uncreated are created); one of that name asked for
    /// otherwise is refused. Repeatable.
    #[arg(long, value_name = "FILE")]
    experiment: Vec<PathBuf>,
    /// Override a value of the `--run-config` or `--experiment` file: a
    /// dotted key of it and a value (JSON, or text), e.g. `--set
    /// population=60` or `--set config.game.placement=home`. Repeatable;
    /// the run or experiment is stored with the values set.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    #[command(flatten)]
    token: worker::shell::TokenArg,
    /// TLS for gRPC: the certificate chain (PEM) shown to workers, leaf
    /// first. Workers then connect to https://… and check it against their
    /// --tls-ca.
    #[arg(
        long,
        env = "EVOCTF_TLS_CERT",
        value_name = "FILE",
        requires = "tls_key"
    )]
    tls_cert: Option<PathBuf>,
    /// The private key (PEM) of --tls-cert.
    #[arg(
        long,
        env = "EVOCTF_TLS_KEY",
        value_name = "FILE",
        requires = "tls_cert"
    )]
    tls_key: Option<PathBuf>,
    /// Results of an external worker that another worker must agree with
    /// before its word counts alone (0: trust workers when they join).
    #[arg(
        long,
        env = "EVOCTF_TRUST_AFTER",
        default_value_t = coordinator::service::Verification::default().trust_after,
        value_name = "N"
    )]
    trust_after: u32,
    /// The share of a trusted external worker's results checked all the
    /// same by another worker (0 to 1).
    #[arg(
        long,
        env = "EVOCTF_SPOT_CHECK",
        default_value_t = coordinator::service::Verification::default().spot_check,
        value_name = "RATE"
    )]
    spot_check: f64,
    /// The audit (docs/RELIABILITY.md §3a): a worker that flips this share
    /// of its results in a run after earning trust is caught before the
    /// run ends but for a probability of --audit-miss (0: no audit, the
    /// flat --spot-check alone). The operator's own workers (the token's,
    /// and every worker with --trust-after 0) are spot-checked at the flat
    /// rate only.
    #[arg(
        long,
        env = "EVOCTF_AUDIT_SHARE",
        default_value_t = coordinator::service::Verification::default().audit.share,
        value_name = "SHARE"
    )]
    audit_share: f64,
    /// The most probability with which the audit misses a worker that flips
    /// --audit-share of its results (above 0, below 1).
    #[arg(
        long,
        env = "EVOCTF_AUDIT_MISS",
        default_value_t = coordinator::service::Verification::default().audit.miss,
        value_name = "PROBABILITY"
    )]
    audit_miss: f64,
    /// When a commit reaches the disk: `normal` (at the next checkpoint; a
    /// power cut may take the commits since the last one, which are played
    /// and computed again identically) or `full` (at every commit).
    /// Quarantines and credential changes are synced either way
    /// (docs/RELIABILITY.md §2a).
    #[arg(long, env = "EVOCTF_SYNCHRONOUS", value_enum, default_value_t = SyncMode::Normal)]
    synchronous: SyncMode,
    /// The memory the coordinator may use: `auto` (its memory cgroup's
    /// limit, read at every look, if it has one), `none`, or a size
    /// (`256M`, `2G`). Genomes may hold it less 64 MiB, and less 64 MiB
    /// for each local worker's cache; a run whose next generation's close
    /// would not fit is refused, or paused when it grows past it, naming
    /// the limit (docs/RELIABILITY.md, "Resource limits").
    #[arg(
        long,
        env = "EVOCTF_MEMORY_LIMIT",
        default_value = "auto",
        value_name = "SIZE",
        value_parser = memory_limit
    )]
    memory_limit: MemoryLimit,
    /// Seconds a lease lasts without a heartbeat.
    #[arg(
        long,
        env = "EVOCTF_LEASE_SECONDS",
        default_value_t = 30,
        value_name = "S"
    )]
    lease_seconds: u64,
}

/// `--memory-limit`: none, or where the limit comes from.
#[derive(Debug, Clone)]
struct MemoryLimit(Option<coordinator::memory::Limit>);

fn memory_limit(text: &str) -> std::result::Result<MemoryLimit, String> {
    use coordinator::memory::{Limit, parse_size};
    Ok(MemoryLimit(match text.trim() {
        "auto" => Some(Limit::Cgroup),
        "none" => None,
        size => Some(Limit::Bytes(parse_size(size)?)),
    }))
}

/// `--synchronous`, as the command line spells it.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SyncMode {
    Normal,
    Full,
}

impl From<SyncMode> for coordinator::store::Synchronous {
    fn from(m: SyncMode) -> Self {
        match m {
            SyncMode::Normal => coordinator::store::Synchronous::Normal,
            SyncMode::Full => coordinator::store::Synchronous::Full,
        }
    }
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Worker credentials in the database file (`--db`); a coordinator
    /// running on that file notices a change within a second.
    #[command(subcommand)]
    Workers(WorkersCommand),
    /// Copy the database file (`--db`) to FILE, a new file, while a
    /// coordinator may go on running on it: one consistent snapshot,
    /// checked and synced before it gets its name. To restore, start a
    /// coordinator with `--db FILE` (docs/RELIABILITY.md, "Backup and
    /// restore").
    Backup { file: PathBuf },
}

#[derive(Debug, clap::Subcommand)]
enum WorkersCommand {
    /// Issue a credential; prints its token, once (only its hash is
    /// stored). A worker given it (`--token`) joins as NAME.
    Add {
        name: String,
        /// Shared by many workers, which join as NAME/1, NAME/2, ...
        #[arg(long)]
        pool: bool,
    },
    /// Revoke a credential: its token is refused, its workers cut off.
    Revoke { name: String },
    /// Give a credential a new token (printed once); the old one is
    /// refused from now on.
    Rotate { name: String },
    /// List the credentials (never a token).
    List,
    /// Clear the quarantine of the workers named NAME: they may join
    /// again, untrusted (what they reported stays discarded).
    Clear { name: String },
}

/// `coordinator workers ...`: on the database file, no server.
async fn workers_command(db: &Path, command: WorkersCommand) -> Result<()> {
    use coordinator::service::credentials;
    let store = Store::open(db).await?;
    let done: Result<()> = async {
        match command {
            WorkersCommand::Add { name, pool } => {
                println!("{}", credentials::issue(&store, &name, pool).await?);
            }
            WorkersCommand::Rotate { name } => {
                println!("{}", credentials::rotate(&store, &name).await?);
            }
            WorkersCommand::Revoke { name } => {
                credentials::revoke(&store, &name).await?;
                eprintln!("revoked {name:?}");
            }
            WorkersCommand::Clear { name } => {
                let cleared = store.clear_quarantine(&name).await?;
                anyhow::ensure!(cleared > 0, "no quarantined worker named {name:?}");
                eprintln!("cleared the quarantine of {name:?} ({cleared} workers' rows)");
            }
            WorkersCommand::List => {
                for c in store.credentials().await? {
                    let rotated = c.rotated_at.map(|r| format!(", rotated {r}"));
                    println!(
                        "{}\t{}\tcreated {}{}",
                        c.name,
                        if c.pool { "pool" } else { "worker" },
                        c.created_at,
                        rotated.unwrap_or_default()
                    );
                }
            }
        }
        Ok(())
    }
    .await;
    store.close().await;
    done
}

fn main() -> Result<()> {
    fewer_malloc_arenas();
    let mut cli = Cli::parse();
    worker::shell::init_logging("info,sqlx=warn");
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
    match cli.command.take() {
        Some(Command::Workers(command)) => {
            return runtime.block_on(workers_command(&cli.db, command));
        }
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
            return Ok(());
        }
        None => {}
    }
    runtime.block_on(run(cli))
}

/// A file's document with the `--set` overrides applied, and the format
/// it is now in.
fn read_with_overrides(
    path: &PathBuf,
    sets: &[String],
) -> Result<(String, evolution::config::Format)> {
    use evolution::config::{Format, with_overrides};
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let format = Format::of_file_name(&path.to_string_lossy());
    if sets.is_empty() {
        return Ok((text, format));
    }
    let json = with_overrides(&text, format, sets)
        .with_context(|| format!("--set on {}", path.display()))?;
    Ok((json, Format::Json))
}

fn read_experiment(
    path: &PathBuf,
    sets: &[String],
) -> Result<evolution::experiment::ExperimentSpec> {
    let (text, format) = read_with_overrides(path, sets)?;
    evolution::experiment::ExperimentSpec::parse(&text, format)
        .with_context(|| format!("invalid experiment in {}", path.display()))
}

/// The file's run configuration, and whether it names the run's engine
/// (one that does not continues a stored run on its engine).
fn read_run_config(path: &PathBuf, sets: &[String]) -> Result<(RunConfig, bool)> {
    let (text, format) = read_with_overrides(path, sets)?;
    let config = RunConfig::parse(&text, format)
        .with_context(|| format!("invalid run configuration in {}", path.display()))?;
    Ok((
        config,
        evolution::config::names(&text, format, "game.engine"),
    ))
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

async fn run(cli: Cli) -> Result<()> {
    if cli.lease_seconds == 0 || cli.lease_seconds > 3600 {
        anyhow::bail!("--lease-seconds must be within 1..=3600");
    }
    if !(0.0..=1.0).contains(&cli.spot_check) {
        anyhow::bail!(
            "--spot-check must be within 0..=1 (a share of results), found {}",
            cli.spot_check
        );
    }
    let audit = dispatch::audit::Audit {
        share: cli.audit_share,
        miss: cli.audit_miss,
    };
    if let Some(problem) = audit.problem() {
        anyhow::bail!("--audit-share and --audit-miss: {problem}");
    }
    if cli.token.token.is_none() && !cli.http.ip().is_loopback() {
        anyhow::bail!(
            "refusing to serve HTTP on the non-loopback address {} without a token: set --token (or EVOCTF_TOKEN)",
            cli.http
        );
    }
    if cli.token.token.is_none() && !cli.grpc.ip().is_loopback() {
        anyhow::bail!(
            "refusing to serve gRPC on the non-loopback address {} without a token (anyone on the network could join as a worker): set --token (or EVOCTF_TOKEN)",
            cli.grpc
        );
    }
    let tls = match (&cli.tls_cert, &cli.tls_key) {
        (Some(cert), Some(key)) => Some(read_tls(cert, key)?),
        _ => None,
    };
    for warning in plain_text_tokens(
        &cli.http,
        &cli.grpc,
        cli.token.token.is_some(),
        tls.is_some(),
    ) {
        tracing::warn!("{warning}");
    }
    if !cli.sets.is_empty() && cli.run_config.is_some() != cli.experiment.is_empty() {
        anyhow::bail!(
            "--set overrides a value of one kind of file: give it with --run-config or with --experiment, not both or neither"
        );
    }
    let file_config = cli
        .run_config
        .as_ref()
        .map(|p| read_run_config(p, &cli.sets))
        .transpose()?;
    let experiments = cli
        .experiment
        .iter()
        .map(|p| read_experiment(p, &cli.sets).map(|e| (p, e)))
        .collect::<Result<Vec<_>>>()?;
    // A run or an experiment asked for: no default run.
    let asked = file_config.is_some() || !experiments.is_empty();
    let store = Store::open_with(&cli.db, cli.synchronous.into()).await?;
    let verification = coordinator::service::Verification {
        trust_after: cli.trust_after,
        spot_check: cli.spot_check,
        audit,
    };
    let coordinator = Coordinator::load_with(
        store,
        Duration::from_secs(cli.lease_seconds),
        verification,
        std::sync::Arc::new(SystemClock),
    )
    .await?;
    let locals = cli
        .local_workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if let Some(limit) = cli.memory_limit.0.clone() {
        let budget =
            coordinator::memory::Budget::new(limit, locals, worker::client::CACHE_BYTES as u64);
        if let Some((0, limit, source)) = budget.for_genomes() {
            anyhow::bail!(
                "the memory limit of {} ({source}) leaves nothing for genomes: the coordinator keeps {} for itself and its {locals} local workers' caches of networks (64 MiB each); give it more memory, or fewer local workers (--local-workers)",
                coordinator::memory::mb(limit),
                coordinator::memory::mb(budget.reserve)
            );
        }
        coordinator.set_memory(budget).await?;
    }
    let existing = coordinator.runs().await?;
    // A run of the file's name continues; its stored configuration (filled
    // in: every earlier release's run reads as the game it was) must be
    // the file's, or the file does not describe the run it would continue.
    let known = file_config.as_ref().and_then(|(c, named)| {
        existing
            .iter()
            .find(|r| r.name == c.name)
            .map(|r| (c, *named, r))
    });
    let continues = known.is_some();
    if let Some((config, engine_named, r)) = known {
        // As created: an extension is not part of the configuration. A
        // file that leaves the engine unsaid continues the run on its own
        // (a run of an earlier release is engine 1, whatever engine a new
        // run gets now).
        let stored = r.created_config();
        let mut config = config.clone();
        if !engine_named {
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
                cli.run_config
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
                r.id,
                r.name,
                list.join("; "),
                r.id
            );
        }
        tracing::info!(run = %r.id, name = %r.name, "a run of this name and configuration exists; --run-config starts none");
    }
    if let Some((config, _)) = file_config.filter(|_| !continues) {
        let id = coordinator
            .create_run(config)
            .await
            .map_err(|e| anyhow::anyhow!("cannot start the run: {e}"))?;
        tracing::info!(
            run = %id,
            "started the run from {}",
            cli.run_config
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        );
    }
    for (path, spec) in experiments.iter().cloned() {
        let name = spec.name.clone();
        let (id, runs, created) = coordinator
            .experiment_from_file(spec)
            .await
            .map_err(|e| anyhow::anyhow!("--experiment {}: {e}", path.display()))?;
        let doing = if created { "started" } else { "continues" };
        tracing::info!(experiment = %id, name = %name, runs = runs.len(), "{doing}: the experiment of {}", path.display());
    }
    if !asked && !cli.no_default_run && existing.is_empty() {
        let id = coordinator
            .create_run(RunConfig::default())
            .await
            .map_err(|e| anyhow::anyhow!("cannot start the run: {e}"))?;
        tracing::info!(
            run = %id,
            "started the default experiment (the paper's: P = 20, 500 generations)"
        );
    }

    let (stop, stopped) = tokio::sync::watch::channel(false);

    // gRPC for workers.
    let grpc_listener =
        listen(cli.grpc).with_context(|| format!("cannot listen on {} (gRPC)", cli.grpc))?;
    let grpc_addr = grpc_listener.local_addr()?;
    let server = proto::SchedulerServer::new(SchedulerService {
        coordinator: coordinator.clone(),
    })
    .max_decoding_message_size(proto::MAX_MESSAGE_BYTES)
    .max_encoding_message_size(proto::MAX_MESSAGE_BYTES);
    let service = tonic::service::interceptor::InterceptedService::new(
        server,
        auth(cli.token.token.clone(), coordinator.credentials()),
    );
    // The gRPC server stops after the local workers, so that they can
    // report the batch in hand.
    let (grpc_stop_tx, grpc_stop) = tokio::sync::watch::channel(false);
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = tls {
        builder = builder.tls_config(tls).with_context(|| {
            format!(
                "--tls-cert {} / --tls-key {}: not a usable certificate and key",
                cli.tls_cert
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
                cli.tls_key
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
            )
        })?;
    }
    let grpc = tokio::spawn(serve_grpc(
        builder,
        service.clone(),
        grpc_listener,
        grpc_stop.clone(),
    ));
    // With TLS, the local workers (in this process) reach the same service
    // on a loopback port of their own, in plain text: it never leaves the
    // machine, and the token, if any, is still checked.
    let local_addr = if cli.tls_cert.is_some() {
        let listener = tokio::net::TcpListener::bind((std::net::Ipv4Addr::LOCALHOST, 0))
            .await
            .context("cannot listen on a loopback port for the local workers")?;
        let addr = listener.local_addr()?;
        tokio::spawn(serve_grpc(
            tonic::transport::Server::builder(),
            service,
            listener,
            grpc_stop,
        ));
        addr
    } else {
        grpc_addr
    };

    // HTTP.
    let http_listener = tokio::net::TcpListener::bind(cli.http)
        .await
        .with_context(|| format!("cannot listen on {} (HTTP)", cli.http))?;
    let app = router(AppState {
        coordinator: coordinator.clone(),
        token: cli.token.token.clone(),
    });
    let mut http_stop = stopped.clone();
    let http = tokio::spawn(async move {
        axum::serve(http_listener, app)
            .with_graceful_shutdown(async move {
                let _ = http_stop.changed().await;
            })
            .await
    });
    tracing::info!(http = %cli.http, grpc = %grpc_addr, tls = cli.tls_cert.is_some(), db = %cli.db.display(), "coordinator ready");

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

    let mut workers = Vec::new();
    for i in 0..locals {
        let options = worker::client::WorkerOptions {
            coordinator: format!("http://{local_addr}"),
            threads: 1,
            token: cli.token.token.clone(),
            name: format!("local-{i}"),
            tls_ca: None,
            tls_domain: None,
            local_key: Some(coordinator.local_key().to_string()),
            metrics: std::sync::Arc::new(worker::metrics::Metrics::new(1)),
        };
        workers.push(tokio::spawn(worker::client::run(options, stopped.clone())));
    }

    worker::shell::shutdown_signal().await;
    tracing::info!("shutting down");
    let _ = stop.send(true);
    for w in workers {
        let _ = tokio::time::timeout(Duration::from_secs(10), w).await;
    }
    let _ = grpc_stop_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(5), http).await;
    let _ = tokio::time::timeout(Duration::from_secs(5), grpc).await;
    // Results accepted and not stored yet: stored, so nothing is played
    // again after a restart.
    if let Err(e) = coordinator.flush().await {
        tracing::error!(error = format!("{e:#}"), "cannot store the last results");
    }
    coordinator.close_store().await;
    Ok(())
}

/// The server TLS configuration from PEM files, each read with a clear error.
fn read_tls(cert: &Path, key: &Path) -> Result<tonic::transport::ServerTlsConfig> {
    let read = |what: &str, path: &Path| {
        std::fs::read(path)
            .with_context(|| format!("cannot read the TLS {what} {}", path.display()))
    };
    let identity =
        tonic::transport::Identity::from_pem(read("certificate", cert)?, read("key", key)?);
    Ok(tonic::transport::ServerTlsConfig::new().identity(identity))
}

type GrpcService = tonic::service::interceptor::InterceptedService<
    proto::SchedulerServer<SchedulerService>,
    coordinator::grpc::Auth,
>;

/// Connections a listener holds before they are accepted. A thousand
/// workers that start at once connect at once: with tokio's 1,024 the
/// queue overflowed while the one async thread was busy, and the kernel
/// reset the connections it had dropped (the capacity bench's joins at
/// 1,024 connections). The kernel caps it at `net.core.somaxconn`.
const LISTEN_BACKLOG: u32 = 8192;

/// A listening socket on `addr` with [`LISTEN_BACKLOG`].
fn listen(addr: SocketAddr) -> std::io::Result<tokio::net::TcpListener> {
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

/// Serves the worker protocol on `listener` until `stop` changes.
async fn serve_grpc(
    mut builder: tonic::transport::Server,
    service: GrpcService,
    listener: tokio::net::TcpListener,
    mut stop: tokio::sync::watch::Receiver<bool>,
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

#[cfg(test)]
mod tests {
    use super::*;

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
