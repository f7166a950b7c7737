//! The coordinator's command line: its arguments (each with its
//! environment variable), the [`Config`] they make for [`crate::serve`],
//! and the commands that work on the database file without a server
//! (`coordinator workers …`, `coordinator backup FILE`).

use crate::serve::{Config, ReadAccess, RunFile, Start, Tls};
use crate::service::Verification;
use crate::store::Store;
use anyhow::{Context, Result};
use clap::Parser;
use evolution::RunConfig;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Debug, Parser)]
#[command(
    name = "coordinator",
    version,
    about = "evoctf coordinator: evolution, store, scheduler, REST API"
)]
pub struct Cli {
    /// SQLite database file (created if missing).
    #[arg(
        long,
        global = true,
        env = "EVOCTF_DB",
        default_value = "evoctf.db",
        value_name = "FILE"
    )]
    pub db: PathBuf,
    #[command(subcommand)]
    pub command: Option<Command>,
    /// HTTP address (REST API).
    #[arg(
        long,
        env = "EVOCTF_HTTP",
        default_value = "127.0.0.1:8080",
        value_name = "ADDR"
    )]
    pub http: SocketAddr,
    /// gRPC address workers connect to.
    #[arg(
        long,
        env = "EVOCTF_GRPC",
        default_value = "127.0.0.1:50051",
        value_name = "ADDR"
    )]
    pub grpc: SocketAddr,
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
    pub async_threads: u16,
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
    /// otherwise is refused. Repeatable (in the environment, several
    /// files are separated by `;`).
    #[arg(
        long,
        env = "EVOCTF_EXPERIMENT",
        value_name = "FILE",
        value_delimiter = ';'
    )]
    experiment: Vec<PathBuf>,
    /// Override a value of the `--run-config` or `--experiment` file: a
    /// dotted key of it and a value (JSON, or text), e.g. `--set
    /// population=60` or `--set config.game.placement=home`. Repeatable;
    /// the run or experiment is stored with the values set (in the
    /// environment, several are separated by `;`, as one `--set` may be).
    #[arg(
        long = "set",
        env = "EVOCTF_SET",
        value_name = "KEY=VALUE",
        value_delimiter = ';'
    )]
    sets: Vec<String>,
    #[command(flatten)]
    token: shell::TokenArg,
    /// Let anyone who reaches the HTTP port read (runs, champions, workers,
    /// /metrics, the dashboard) although it is served beyond loopback,
    /// where reads otherwise need the operator's token, a reader's
    /// (`coordinator readers add`), or a session of the login page (in the
    /// environment: 1, true, yes or on; 0, false, no or off).
    #[arg(
        long,
        env = "EVOCTF_PUBLIC_READS",
        value_parser = clap::builder::BoolishValueParser::new(),
        conflicts_with = "private_reads"
    )]
    public_reads: bool,
    /// Reads need a token also on loopback (needs --token).
    #[arg(
        long,
        env = "EVOCTF_PRIVATE_READS",
        value_parser = clap::builder::BoolishValueParser::new()
    )]
    private_reads: bool,
    /// A token that reads GET /metrics only (give it to Prometheus, as
    /// `authorization.credentials_file`), when reads are private.
    #[arg(
        long,
        env = "EVOCTF_SCRAPE_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    scrape_token: Option<String>,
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
        default_value_t = crate::service::Verification::default().trust_after,
        value_name = "N"
    )]
    trust_after: u32,
    /// The share of a trusted external worker's results checked all the
    /// same by another worker (0 to 1).
    #[arg(
        long,
        env = "EVOCTF_SPOT_CHECK",
        default_value_t = crate::service::Verification::default().spot_check,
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
        default_value_t = crate::service::Verification::default().audit.share,
        value_name = "SHARE"
    )]
    audit_share: f64,
    /// The most probability with which the audit misses a worker that flips
    /// --audit-share of its results (above 0, below 1).
    #[arg(
        long,
        env = "EVOCTF_AUDIT_MISS",
        default_value_t = crate::service::Verification::default().audit.miss,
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
struct MemoryLimit(Option<crate::memory::Limit>);

fn memory_limit(text: &str) -> std::result::Result<MemoryLimit, String> {
    use crate::memory::{Limit, parse_size};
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

impl From<SyncMode> for crate::store::Synchronous {
    fn from(m: SyncMode) -> Self {
        match m {
            SyncMode::Normal => crate::store::Synchronous::Normal,
            SyncMode::Full => crate::store::Synchronous::Full,
        }
    }
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Worker credentials in the database file (`--db`); a coordinator
    /// running on that file notices a change within a second.
    #[command(subcommand)]
    Workers(WorkersCommand),
    /// Read-only tokens in the database file (`--db`), for a coordinator
    /// whose reads are private; a coordinator running on that file notices
    /// a change within a second.
    #[command(subcommand)]
    Readers(ReadersCommand),
    /// Copy the database file (`--db`) to FILE, a new file, while a
    /// coordinator may go on running on it: one consistent snapshot,
    /// checked and synced before it gets its name. To restore, start a
    /// coordinator with `--db FILE` (docs/RELIABILITY.md, "Backup and
    /// restore").
    Backup { file: PathBuf },
}

#[derive(Debug, clap::Subcommand)]
pub enum WorkersCommand {
    /// Issue a credential; prints its token, once (only its hash is
    /// stored). A worker given it (`--token`) joins as NAME.
    Add {
        name: String,
        /// Shared by many workers, which join as NAME/1, NAME/2, ...
        #[arg(long)]
        pool: bool,
        /// Create the database file if it does not exist (a credential
        /// issued before the coordinator's first start). Without it, a
        /// missing file is refused: a token in a database no coordinator
        /// serves would be refused by the real one.
        #[arg(long)]
        create: bool,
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

#[derive(Debug, clap::Subcommand)]
pub enum ReadersCommand {
    /// Issue a read-only token; prints it, once (only its hash is stored).
    /// It reads every route and page, and changes nothing.
    Add { name: String },
    /// Revoke a reader: its token and its dashboard sessions read nothing
    /// from now on.
    Revoke { name: String },
    /// List the readers (never a token).
    List,
}

impl Cli {
    /// What the arguments ask the service for, each value checked (with a
    /// message that names the flag), files read.
    pub fn config(&self) -> Result<Config> {
        if self.lease_seconds == 0 || self.lease_seconds > 3600 {
            anyhow::bail!("--lease-seconds must be within 1..=3600");
        }
        for (flag, token) in [
            ("--token (EVOCTF_TOKEN)", &self.token.token),
            ("--scrape-token (EVOCTF_SCRAPE_TOKEN)", &self.scrape_token),
        ] {
            if token.as_deref().is_some_and(|t| t.trim().is_empty()) {
                anyhow::bail!("{flag} is empty: give a long random string, or leave it unset");
            }
        }
        if !(0.0..=1.0).contains(&self.spot_check) {
            anyhow::bail!(
                "--spot-check must be within 0..=1 (a share of results), found {}",
                self.spot_check
            );
        }
        let audit = dispatch::audit::Audit {
            share: self.audit_share,
            miss: self.audit_miss,
        };
        if let Some(problem) = audit.problem() {
            anyhow::bail!("--audit-share and --audit-miss: {problem}");
        }
        let tls = match (&self.tls_cert, &self.tls_key) {
            (Some(cert), Some(key)) => Some(Tls {
                config: read_tls(cert, key)?,
                files: format!(
                    "--tls-cert {} / --tls-key {}",
                    cert.display(),
                    key.display()
                ),
            }),
            _ => None,
        };
        if !self.sets.is_empty() && self.run_config.is_some() != self.experiment.is_empty() {
            anyhow::bail!(
                "--set overrides a value of one kind of file: give it with --run-config or with --experiment, not both or neither"
            );
        }
        let run = self
            .run_config
            .as_ref()
            .map(|path| {
                read_run_config(path, &self.sets).map(|(config, names_engine)| RunFile {
                    path: path.clone(),
                    config,
                    names_engine,
                })
            })
            .transpose()?;
        let experiments = self
            .experiment
            .iter()
            .map(|p| read_experiment(p, &self.sets).map(|e| (p.clone(), e)))
            .collect::<Result<Vec<_>>>()?;
        Ok(Config {
            db: self.db.clone(),
            synchronous: self.synchronous.into(),
            lease: Duration::from_secs(self.lease_seconds),
            verification: Verification {
                trust_after: self.trust_after,
                spot_check: self.spot_check,
                audit,
            },
            token: self.token.token.clone(),
            reads: match (self.public_reads, self.private_reads) {
                (true, _) => ReadAccess::Public,
                (_, true) => ReadAccess::Private,
                _ => ReadAccess::ByAddress,
            },
            scrape_token: self.scrape_token.clone(),
            tls,
            memory_limit: self.memory_limit.0.clone(),
            local_workers: self
                .local_workers
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            start: Start {
                run,
                experiments,
                default_run: !self.no_default_run,
            },
        })
    }
}

/// `coordinator readers ...`: on the database file, no server.
pub async fn readers_command(db: &Path, command: ReadersCommand) -> Result<()> {
    use crate::service::credentials;
    if !db.exists() {
        anyhow::bail!(
            "the database {} does not exist: give the --db of the coordinator the readers read (in a container: `docker compose exec coordinator coordinator readers ...`, `kubectl exec`)",
            db.display()
        );
    }
    let store = Store::open(db).await?;
    let done: Result<()> = async {
        match command {
            ReadersCommand::Add { name } => {
                println!("{}", credentials::issue_reader(&store, &name).await?);
            }
            ReadersCommand::Revoke { name } => {
                credentials::revoke_reader(&store, &name).await?;
                eprintln!("revoked {name:?}");
            }
            ReadersCommand::List => {
                for r in store.readers().await? {
                    println!("{}\tcreated {}", r.name, r.created_at);
                }
            }
        }
        Ok(())
    }
    .await;
    store.close().await;
    done
}

/// `coordinator workers ...`: on the database file, no server.
pub async fn workers_command(db: &Path, command: WorkersCommand) -> Result<()> {
    use crate::service::credentials;
    let create = matches!(command, WorkersCommand::Add { create: true, .. });
    if !create && !db.exists() {
        anyhow::bail!(
            "the database {} does not exist: give the --db of the coordinator the workers join (in a container: `docker compose exec coordinator coordinator workers ...`, `kubectl exec`), or `workers add --create` to make a new one",
            db.display()
        );
    }
    let store = Store::open(db).await?;
    let done: Result<()> = async {
        match command {
            WorkersCommand::Add { name, pool, .. } => {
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

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::{CommandFactory, Parser};

    /// Compose and Kubernetes set flags from the environment: the
    /// repeatable ones take several values separated by `;` there, as
    /// deploy/README.md says.
    #[test]
    fn the_repeatable_flags_have_environment_variables_split_at_semicolons() {
        let command = Cli::command();
        for (id, env) in [("experiment", "EVOCTF_EXPERIMENT"), ("sets", "EVOCTF_SET")] {
            let arg = command
                .get_arguments()
                .find(|a| a.get_id() == id)
                .unwrap_or_else(|| panic!("--{id}"));
            assert_eq!(arg.get_env(), Some(std::ffi::OsStr::new(env)), "--{id}");
            assert_eq!(arg.get_value_delimiter(), Some(';'), "--{id}");
        }
        let cli = Cli::try_parse_from([
            "coordinator",
            "--set",
            "population=60;config.game.placement=home",
            "--set",
            "seed=3",
        ])
        .unwrap();
        assert_eq!(
            cli.sets,
            ["population=60", "config.game.placement=home", "seed=3"]
        );
    }
}
