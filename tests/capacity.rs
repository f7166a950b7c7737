//! `cargo bench -p e2e --bench capacity`
//!
//! The coordinator's capacity: how many results a second it takes over
//! real gRPC from many workers. The workers are simulated: each is its own
//! gRPC connection that joins, leases, and reports results recorded from
//! genuine games of the very same run played before (so every result is
//! correct, and the spot checks of verification pass). It plays nothing,
//! so what limits the rate is the coordinator alone: leases, result checks,
//! the result buffer, SQLite, generation closes.
//!
//! The run: P = `EVOCTF_CAPACITY_POPULATION` (default 1000, so 2000 games a
//! generation), `EVOCTF_CAPACITY_GENERATIONS` generations (default 20),
//! tournament games only, 20-tick games (the recording is quick; the
//! coordinator's work for a result does not depend on a game's length).
//! Workers trusted at join (`--trust-after 0`: the operator's own, whose
//! results are spot-checked at the flat 3 %); `EVOCTF_CAPACITY_UNTRUSTED=1`
//! adds a line with workers that earn trust (after 10 agreeing results),
//! whose results are then audited (docs/RELIABILITY.md §3a), and
//! `EVOCTF_CAPACITY_OPERATOR=1` has the workers join with the operator's
//! token. The `checks` column: games played again as a share of the run's
//! tournament games. Release binaries; the load generator runs on the same
//! machine as the coordinator and competes with it for the cores.
//!
//! `EVOCTF_CAPACITY_RUNS=N` plays N runs of the configuration at once (an
//! experiment's runs), and `EVOCTF_CAPACITY_PLAY_MS=T` has each simulated
//! worker on protocol 4 take T ms to play a game, one at a time: the
//! `idle` column is then the share of the workers' time, from the first
//! game pushed to the last run's end, that they had nothing to play (the
//! barriers: a generation's last games, then its close).
//!
//! `EVOCTF_CAPACITY_TRACES=1` gives every line a twin (`+traces`) whose
//! coordinator exports its spans, every trace sampled, over OTLP/gRPC to a
//! receiver in this process that counts them (the cost of traces: an A/B
//! in one run).
//!
//! For 1, 8, 64 and 256 workers (`EVOCTF_CAPACITY_WORKERS`, comma-separated,
//! overrides), each leasing up to `EVOCTF_CAPACITY_BATCH` games (default
//! 64) at a time and keeping up to 8 reports in flight (a real worker
//! leases and plays on while its reports wait to be stored): results a second from the end of generation 0 to the end
//! of the last (the coordinator's timestamps), leases a second, the time a
//! report takes to be answered (median and 99th percentile; and the 99th
//! percentile of those sent after generation 0 closed, the rate's window),
//! the share of reports the coordinator itself took more than 100 ms to
//! answer from their arrival (its `evoctf_report_duration_seconds`), and the
//! coordinator's CPU time per result: in all, outside the closes, and the
//! closes' (the CPU time of the close's own thread and of the database
//! writer storing the closes, `evoctf_close_cpu_seconds_total`), beside the
//! closes' wall time.

use e2e::*;
use proto::v1;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Opponents each individual meets a generation, two games each
/// (`EVOCTF_CAPACITY_OPPONENTS`: 1, the paper's tournament; 8 is the strong
/// recipe's shape, 16 games an individual).
fn opponents() -> u32 {
    env_or("EVOCTF_CAPACITY_OPPONENTS", 1_u32)
}

/// Whether the simulated workers join with the operator's token
/// (`EVOCTF_CAPACITY_OPERATOR`): then they are the operator's own, whose
/// results are spot-checked at the flat rate and not audited.
fn operator() -> bool {
    std::env::var_os("EVOCTF_CAPACITY_OPERATOR").is_some()
}

const OPERATOR_TOKEN: &str = "capacity-bench-operator-token";

/// Pins `pid` (every thread of it, and those it starts later) to `cpus`
/// (`taskset`'s list), when pinning is on (`EVOCTF_CAPACITY_PIN`, on by
/// default on a machine of two CPUs or more): the coordinator gets CPU 0,
/// the load generator the others, so that the load it makes does not set
/// the coordinator's figure.
fn pin(pid: u32, cpus: &str) {
    if !pinning() {
        return;
    }
    let status = std::process::Command::new("taskset")
        .args(["-a", "-c", "-p", cpus, &pid.to_string()])
        .stdout(std::process::Stdio::null())
        .status();
    assert!(
        status.is_ok_and(|s| s.success()),
        "taskset -a -c -p {cpus} {pid} failed (util-linux's taskset; EVOCTF_CAPACITY_PIN=0 runs unpinned)"
    );
}

fn pinning() -> bool {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    match std::env::var("EVOCTF_CAPACITY_PIN").as_deref() {
        Ok("0") => false,
        Ok(_) => true,
        Err(_) => cpus >= 2,
    }
}

/// The load generator's CPUs when pinned: all but CPU 0.
fn load_cpus() -> String {
    let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
    if cpus <= 2 {
        "1".into()
    } else {
        format!("1-{}", cpus - 1)
    }
}

fn population() -> usize {
    env_or("EVOCTF_CAPACITY_POPULATION", 1000_usize)
}

fn run_config() -> String {
    format!(
        "name = \"capacity\"\nseed = 21\npopulation = {}\ngenerations = {}\nreplays = false\n\
         [game]\nmax_ticks = 20\n[training]\nopponents = {}\n[absolute_fitness]\nevery = 0\n",
        population(),
        env_or("EVOCTF_CAPACITY_GENERATIONS", 20_u32),
        opponents(),
    )
}

/// A game's identity in any run of this configuration.
type Key = (String, String, u64);

/// Plays the run once with the coordinator's own workers and records every
/// game's result from the REST API.
fn record(dir: &std::path::Path) -> HashMap<Key, serde_json::Value> {
    let config = dir.join("record.toml");
    std::fs::write(&config, run_config()).expect("write config");
    let ports = Ports::new();
    let log = dir.join("record.log");
    let _c = start_coordinator(
        &dir.join("record.db"),
        &ports,
        &[
            "--no-default-run",
            "--run-config",
            config.to_str().unwrap_or_default(),
        ],
        &log,
    );
    wait_for(Duration::from_secs(1800), || run_finished(ports.http, 1));
    let generations = env_or("EVOCTF_CAPACITY_GENERATIONS", 20_u32);
    let mut recorded = HashMap::new();
    let per_generation = 2 * opponents() as usize * population();
    for g in 0..generations {
        // In pages (the API's limit is 10,000 a page).
        let games = items(
            ports.http,
            &format!("/api/runs/1/games?generation={g}&limit=10000"),
        );
        assert_eq!(games.len(), per_generation, "generation {g} recorded");
        for game in games {
            let key = (
                game["red"].as_str().unwrap_or_default().to_string(),
                game["green"].as_str().unwrap_or_default().to_string(),
                game["seed"]
                    .as_str()
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(0),
            );
            recorded.insert(key, game["result"].clone());
        }
    }
    recorded
}

/// A player as the load generator keys it: a genome's digest, or `None`
/// for the knowledge-based controller.
type Player = Option<[u8; 32]>;

/// The recording, decoded once: each game's result as a worker reports it
/// (its game id set per lease), keyed by digests (what protocol 4 sends;
/// protocol 3's hex ids are parsed into them without allocating).
type Prepared = HashMap<(Player, Player, u64), v1::GameResult>;

fn prepare(recorded: &HashMap<Key, serde_json::Value>) -> Prepared {
    let player = |id: &str| ids::GenomeId::parse(id).map(|g| *g.as_bytes());
    recorded
        .iter()
        .map(|((red, green, seed), result)| {
            let outcome: arena::Outcome =
                serde_json::from_value(result.clone()).expect("a recorded outcome");
            (
                (player(red), player(green), *seed),
                v1::GameResult::from_outcome(0, &outcome, Vec::new()),
            )
        })
        .collect()
}

/// The recorded result of a game, as a worker reports it.
fn answer(
    prepared: &Prepared,
    counters: &Counters,
    game_id: i64,
    red: Player,
    green: Player,
    seed: u64,
) -> Option<v1::GameResult> {
    let Some(found) = prepared.get(&(red, green, seed)) else {
        counters.unknown.fetch_add(1, Ordering::Relaxed);
        return None;
    };
    let mut result = found.clone();
    result.game_id = game_id;
    Some(result)
}

struct Counters {
    results: AtomicU64,
    leases: AtomicU64,
    unknown: AtomicU64,
    /// Microseconds the simulated workers spent playing
    /// (`EVOCTF_CAPACITY_PLAY_MS`).
    busy_us: AtomicU64,
    /// When the first game was pushed to any of them, in microseconds
    /// since `began` (`u64::MAX`: not yet).
    first_push_us: AtomicU64,
    /// When the load began.
    began: Instant,
}

impl Default for Counters {
    fn default() -> Counters {
        Counters {
            results: AtomicU64::new(0),
            leases: AtomicU64::new(0),
            unknown: AtomicU64::new(0),
            busy_us: AtomicU64::new(0),
            first_push_us: AtomicU64::new(u64::MAX),
            began: Instant::now(),
        }
    }
}

/// How long a simulated worker on protocol 4 takes to play one game, one
/// game at a time (`EVOCTF_CAPACITY_PLAY_MS`; 0, the default: it answers
/// at once, so that the coordinator alone sets the pace). With workers
/// that play, the time they sit idle is what the generations' barriers
/// cost them (§3 of "One stream per worker": the last games, then the
/// close, while the workers wait).
fn play() -> Duration {
    Duration::from_secs_f64(env_or("EVOCTF_CAPACITY_PLAY_MS", 0.0_f64) / 1000.0)
}

/// Runs of the configuration played at once (`EVOCTF_CAPACITY_RUNS`,
/// default 1): the first from `--run-config`, the others created over REST
/// before any worker joins (the same configuration, so the same games:
/// the recording answers them all), as an experiment's runs are.
fn runs() -> u32 {
    env_or("EVOCTF_CAPACITY_RUNS", 1_u32).max(1)
}

/// Reports a worker keeps in flight, as a real worker does: the
/// coordinator answers a report once its results are stored, at most
/// `RESULT_FLUSH` (25 ms) later, and the worker leases and plays on.
const IN_FLIGHT: usize = 8;

/// The operator's token on every call, if the workers join with it.
#[derive(Clone)]
struct Auth(Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>);

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(b) = &self.0 {
            req.metadata_mut().insert("authorization", b.clone());
        }
        Ok(req)
    }
}

type Client = proto::SchedulerClient<
    tonic::service::interceptor::InterceptedService<tonic::transport::Channel, Auth>,
>;

/// A simulated worker's client (with the operator's token, if asked).
async fn connect(n: usize, grpc: &str) -> Client {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    let bearer: Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>> =
        operator().then(|| {
            format!("Bearer {OPERATOR_TOKEN}")
                .parse()
                .expect("a header")
        });
    loop {
        let endpoint = tonic::transport::Endpoint::from_shared(grpc.to_string()).expect("a URL");
        match endpoint.connect().await {
            Ok(channel) => {
                return proto::SchedulerClient::with_interceptor(channel, Auth(bearer))
                    .max_decoding_message_size(64 * 1024 * 1024);
            }
            Err(e) if tokio::time::Instant::now() >= deadline => {
                panic!("simulated worker {n} cannot reach {grpc} in 60 s: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
        }
    }
}

/// One simulated worker on protocol 3 (the unary calls): leases until
/// `done`, answering every game from the recording, with up to
/// [`IN_FLIGHT`] reports travelling; returns when each report was sent and
/// how long it took to be answered.
async fn simulated_worker(
    n: usize,
    grpc: String,
    batch: u32,
    recorded: Arc<Prepared>,
    counters: Arc<Counters>,
    done: Arc<AtomicBool>,
) -> Vec<(Instant, Duration)> {
    let mut client = connect(n, &grpc).await;
    let joined = client
        .join(v1::JoinRequest {
            name: format!("simulated-{n}"),
            threads: 1,
            version: proto::RELEASE.into(),
            protocol: 3,
            engines: vec![1, 2],
        })
        .await
        .expect("join")
        .into_inner();
    let id = joined.worker_id;
    let mut latencies = Vec::new();
    let mut reporting: std::collections::VecDeque<tokio::task::JoinHandle<(Instant, Duration)>> =
        std::collections::VecDeque::new();
    while !done.load(Ordering::Relaxed) {
        let lease = match client
            .lease(v1::LeaseRequest {
                worker_id: id.clone(),
                max_games: batch,
            })
            .await
        {
            Ok(r) => r.into_inner(),
            Err(e) => panic!("lease: {e}"),
        };
        counters.leases.fetch_add(1, Ordering::Relaxed);
        if lease.games.is_empty() {
            tokio::time::sleep(Duration::from_millis(u64::from(
                lease.retry_after_ms.clamp(1, 100),
            )))
            .await;
            continue;
        }
        let player = |id: &str| ids::GenomeId::parse(id).map(|g| *g.as_bytes());
        let results: Vec<v1::GameResult> = lease
            .games
            .iter()
            .filter_map(|g| {
                answer(
                    &recorded,
                    &counters,
                    g.game_id,
                    player(&g.red),
                    player(&g.green),
                    g.seed,
                )
            })
            .collect();
        let mut c = client.clone();
        let request = v1::ReportRequest {
            worker_id: id.clone(),
            results,
        };
        let counters = counters.clone();
        reporting.push_back(tokio::spawn(async move {
            let started = Instant::now();
            let reply = c.report(request).await.expect("report").into_inner();
            counters
                .results
                .fetch_add(u64::from(reply.accepted), Ordering::Relaxed);
            (started, started.elapsed())
        }));
        while reporting.len() >= IN_FLIGHT {
            if let Some(oldest) = reporting.pop_front() {
                latencies.push(oldest.await.expect("report task"));
            }
        }
    }
    for r in reporting {
        latencies.push(r.await.expect("report task"));
    }
    latencies
}

/// One simulated worker on protocol 4 (one stream), as this release's
/// worker speaks it (worker/src/stream.rs): it joins granting `batch`
/// credit, answers each pushed batch of games from the recording at once
/// (or, with `EVOCTF_CAPACITY_PLAY_MS`, once it has played them, reading
/// its stream meanwhile) as one batch of results that grants the credit
/// back, keeps at most [`IN_FLIGHT`] batches unacknowledged (past that it holds the credit
/// back until acknowledgements come), until `done`; returns when each
/// batch was sent and how long it waited for its acknowledgement.
async fn stream_worker(
    n: usize,
    grpc: String,
    batch: u32,
    recorded: Arc<Prepared>,
    counters: Arc<Counters>,
    done: Arc<AtomicBool>,
) -> Vec<(Instant, Duration)> {
    use proto::session::Digest;
    use v1::coordinator_message::Body as From;
    use v1::worker_message::Body as To;
    let mut client = connect(n, &grpc).await;
    let (tx, rx) = tokio::sync::mpsc::channel::<v1::WorkerMessage>(IN_FLIGHT + 2);
    let send = |body| v1::WorkerMessage { body: Some(body) };
    tx.send(send(To::Join(v1::SessionJoin {
        name: format!("simulated-{n}"),
        threads: 1,
        version: proto::RELEASE.into(),
        protocol: 4,
        engines: vec![1, 2],
        // A recording's genomes are not played: the cache is never full.
        cache_genomes: 4096,
        cache_bytes: 1 << 30,
        credit: batch,
    })))
    .await
    .expect("the join goes out");
    let mut inbound = client
        .session(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .expect("session")
        .into_inner();
    let mut latencies = Vec::new();
    let mut unacked: std::collections::VecDeque<Instant> = std::collections::VecDeque::new();
    let mut number = 0;
    let mut owed = 0;
    let player = |d: &[u8]| -> Player { <Digest>::try_from(d).ok() };
    let play = play();
    // The batches pushed and not answered yet, and when the one being
    // played is done: a worker that plays reads its acknowledgements (and
    // its next pushes) while it plays, as this release's worker does, so
    // that a batch's wait for its acknowledgement is timed when it comes.
    let mut pushed: std::collections::VecDeque<v1::GameBatch> = std::collections::VecDeque::new();
    let mut playing: Option<std::pin::Pin<Box<tokio::time::Sleep>>> = None;
    while !done.load(Ordering::Relaxed) {
        if playing.is_none()
            && let Some(head) = pushed.front()
        {
            let time = play * head.games.len() as u32;
            counters
                .busy_us
                .fetch_add(time.as_micros() as u64, Ordering::Relaxed);
            playing = Some(Box::pin(tokio::time::sleep(time)));
        }
        let received = {
            let played = async {
                match playing.as_mut() {
                    Some(sleep) => sleep.await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                () = played => None,
                m = tokio::time::timeout(Duration::from_millis(100), inbound.message()) => Some(m),
            }
        };
        let message = match received {
            None => None,
            Some(Err(_)) => continue,
            Some(Ok(Ok(Some(m)))) => Some(m.body.expect("a message with a body")),
            Some(Ok(Ok(None))) => break,
            Some(Ok(Err(status))) => panic!("simulated worker {n}'s stream: {status}"),
        };
        let Some(message) = message else {
            // The batch at the head is played: answer it.
            playing = None;
            let games = pushed.pop_front().expect("a batch was being played");
            let results: Vec<v1::GameResult> = games
                .games
                .iter()
                .filter_map(|g| {
                    answer(
                        &recorded,
                        &counters,
                        g.id,
                        player(&g.red),
                        player(&g.green),
                        g.seed,
                    )
                })
                .collect();
            owed += games.games.len() as u32;
            number += 1;
            let credit = if unacked.len() < IN_FLIGHT {
                std::mem::take(&mut owed)
            } else {
                0
            };
            unacked.push_back(Instant::now());
            let sent = tx
                .send(send(To::Results(v1::ResultBatch {
                    batch: number,
                    results,
                    credit,
                })))
                .await;
            if sent.is_err() {
                break;
            }
            continue;
        };
        match message {
            From::Games(games) => {
                counters.leases.fetch_add(1, Ordering::Relaxed);
                counters.first_push_us.fetch_min(
                    counters.began.elapsed().as_micros() as u64,
                    Ordering::Relaxed,
                );
                pushed.push_back(games);
            }
            From::Ack(ack) => {
                if let Some(at) = unacked.pop_front() {
                    latencies.push((at, at.elapsed()));
                }
                counters
                    .results
                    .fetch_add(u64::from(ack.committed + ack.held), Ordering::Relaxed);
                if owed > 0 && unacked.len() < IN_FLIGHT {
                    let credit = std::mem::take(&mut owed);
                    if tx.send(send(To::Credit(credit))).await.is_err() {
                        break;
                    }
                }
            }
            // The games need no setup, genome or cancellation to be
            // answered from the recording.
            From::Joined(_) | From::Setup(_) | From::Genome(_) | From::Cancel(_) => {}
        }
    }
    latencies
}

struct Measured {
    workers: usize,
    results_per_second: f64,
    leases_per_second: f64,
    report_p50_ms: f64,
    report_p99_ms: f64,
    /// The 99th percentile of the reports sent after the first run's
    /// generation 0 closed.
    steady_p99_ms: f64,
    /// The share of reports the coordinator took more than 100 ms to
    /// answer, from their arrival (`evoctf_report_duration_seconds`).
    coordinator_slow: Option<f64>,
    cpu_ms_per_result: f64,
    /// The part of it spent closing generations: the CPU time of the
    /// close's thread and of the writer storing the closes
    /// (`evoctf_close_cpu_seconds_total`), `None` from a coordinator that
    /// does not count it.
    close_cpu_ms_per_result: Option<f64>,
    /// The wall time of the closes a result (which holds whatever else the
    /// coordinator did meanwhile).
    close_ms_per_result: f64,
    /// The load generator's CPU time a result (this process's).
    load_ms_per_result: f64,
    /// The coordinator's resident memory at the end.
    rss_mb: f64,
    /// The share of the workers' time they sat idle (with workers that
    /// play, `EVOCTF_CAPACITY_PLAY_MS`, on protocol 4).
    idle: Option<f64>,
    /// Games played again to check a result, as a share of tournament
    /// results accepted.
    checks: f64,
    unknown: u64,
}

/// A coordinator to measure and the protocol its simulated workers speak:
/// this tree's binary on protocol 4 or 3 (`EVOCTF_CAPACITY_PROTOCOLS`,
/// default `4,3`: both lines in one run, of one recording), or another
/// tree's binary (`EVOCTF_CAPACITY_BASELINE=PATH`, on protocol 3, or
/// `PATH:4` on protocol 4: an A/B in one run).
#[derive(Debug, Clone)]
struct Variant {
    name: String,
    binary: String,
    protocol: u32,
    /// Added to the coordinator's environment: with
    /// `EVOCTF_CAPACITY_TRACES=1` each line has a twin (`+traces`) whose
    /// coordinator exports its spans (sampling all) to a receiver in this
    /// process, over OTLP/gRPC.
    env: Vec<(String, String)>,
}

/// The receiver of the coordinators' spans, with `EVOCTF_CAPACITY_TRACES`
/// (in this process, counting what it is sent).
fn trace_sink() -> Option<&'static e2e::otlp::Receiver> {
    static SINK: std::sync::OnceLock<e2e::otlp::Receiver> = std::sync::OnceLock::new();
    std::env::var_os("EVOCTF_CAPACITY_TRACES")
        .is_some()
        .then(|| SINK.get_or_init(|| e2e::otlp::Receiver::start(true)))
}

fn variants() -> Vec<Variant> {
    let mut out: Vec<Variant> = std::env::var("EVOCTF_CAPACITY_PROTOCOLS")
        .unwrap_or_else(|_| "4,3".into())
        .split(',')
        .map(|p| {
            let protocol = p.trim().parse().expect("EVOCTF_CAPACITY_PROTOCOLS: 3 or 4");
            assert!(
                matches!(protocol, 3 | 4),
                "EVOCTF_CAPACITY_PROTOCOLS: 3 or 4"
            );
            Variant {
                name: format!("proto-{protocol}"),
                binary: "coordinator".into(),
                protocol,
                env: Vec::new(),
            }
        })
        .collect();
    if let Some(sink) = trace_sink() {
        let traced: Vec<Variant> = out
            .iter()
            .map(|v| Variant {
                name: format!("{}+traces", v.name),
                env: vec![
                    ("OTEL_EXPORTER_OTLP_ENDPOINT".into(), sink.grpc_endpoint()),
                    ("OTEL_EXPORTER_OTLP_PROTOCOL".into(), "grpc".into()),
                    ("OTEL_TRACES_SAMPLER".into(), "always_on".into()),
                ],
                ..v.clone()
            })
            .collect();
        out.extend(traced);
    }
    // EVOCTF_CAPACITY_BASELINE=PATH, or PATH:4 for a baseline of protocol 4.
    if let Ok(spec) = std::env::var("EVOCTF_CAPACITY_BASELINE") {
        let (path, protocol) = match spec.rsplit_once(':') {
            Some((path, p)) if matches!(p, "3" | "4") => (path.to_string(), p.parse().unwrap_or(3)),
            _ => (spec, 3),
        };
        out.insert(
            0,
            Variant {
                name: format!("base-{protocol}"),
                binary: path,
                protocol,
                env: Vec::new(),
            },
        );
    }
    out
}

fn load(
    dir: &std::path::Path,
    workers: usize,
    batch: u32,
    recorded: &Arc<Prepared>,
    trusted: bool,
    variant: &Variant,
) -> Measured {
    let name = format!(
        "load-{workers}-{}-{}",
        if trusted { "trusted" } else { "untrusted" },
        variant.name
    );
    let config = dir.join(format!("{name}.toml"));
    std::fs::write(&config, run_config()).expect("write config");
    let ports = Ports::new();
    let log = dir.join(format!("{name}.log"));
    let mut args = vec![
        "--no-default-run",
        "--run-config",
        config.to_str().unwrap_or_default(),
        "--local-workers",
        "0",
    ];
    if trusted {
        args.extend(["--trust-after", "0"]);
    }
    if operator() {
        args.extend(["--token", OPERATOR_TOKEN]);
    }
    // EVOCTF_CAPACITY_AUDIT_SHARE: the coordinator's --audit-share (0: no
    // audit, the flat spot check alone).
    let audit_share = std::env::var("EVOCTF_CAPACITY_AUDIT_SHARE").ok();
    if let Some(share) = &audit_share {
        args.extend(["--audit-share", share]);
    }
    // EVOCTF_CAPACITY_ASYNC_THREADS: the coordinator's --async-threads.
    let threads = std::env::var("EVOCTF_CAPACITY_ASYNC_THREADS").unwrap_or_else(|_| "1".into());
    args.extend(["--async-threads", &threads]);
    // EVOCTF_CAPACITY_SYNCHRONOUS: the coordinator's --synchronous.
    let synchronous =
        std::env::var("EVOCTF_CAPACITY_SYNCHRONOUS").unwrap_or_else(|_| "normal".into());
    args.extend(["--synchronous", &synchronous]);
    let coordinator = start_variant(
        variant,
        &dir.join(format!("{name}.db")),
        &ports,
        &args,
        &log,
    );
    let runs = runs();
    for k in 2..=runs {
        // The same configuration as JSON, renamed (as `--set` reads it).
        let body = evolution::config::with_overrides(
            &run_config(),
            evolution::config::Format::Toml,
            &[format!("name=capacity-{k}")],
        )
        .expect("the run configuration as JSON");
        let (status, text) =
            http(ports.http, "POST", "/api/runs", Some(&body)).expect("POST /api/runs");
        assert_eq!(status, 201, "creating run {k}: {text}");
    }
    let counters = Arc::new(Counters::default());
    let done = Arc::new(AtomicBool::new(false));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let started = Instant::now();
    // `started` as a time of day (UTC), to place each report beside the
    // coordinator's timestamps.
    let started_of_day = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() % 86_400.0);
    let load_cpu_before = cpu_seconds(std::process::id());
    let (latencies, finished): (Vec<(Instant, Duration)>, Instant) = rt.block_on(async {
        let tasks: Vec<_> = (0..workers)
            .map(|n| {
                let (grpc, recorded, counters, done) = (
                    ports.grpc_url(),
                    recorded.clone(),
                    counters.clone(),
                    done.clone(),
                );
                if variant.protocol == 4 {
                    tokio::spawn(stream_worker(n, grpc, batch, recorded, counters, done))
                } else {
                    tokio::spawn(simulated_worker(n, grpc, batch, recorded, counters, done))
                }
            })
            .collect();
        let http = ports.http;
        let watch = done.clone();
        let finished = tokio::task::spawn_blocking(move || {
            for id in 1..=runs {
                wait_for(Duration::from_secs(1800), || run_finished(http, id));
            }
            let at = Instant::now();
            watch.store(true, Ordering::Relaxed);
            at
        })
        .await
        .expect("watcher");
        let mut all = Vec::new();
        for t in tasks {
            all.extend(t.await.expect("simulated worker"));
        }
        (all, finished)
    });
    let wall = started.elapsed().as_secs_f64();
    // Every run's games after its first generation, from the first run's
    // end of generation 0 to the last run's end.
    let (mut first, mut last, mut games_after_first) = (f64::MAX, f64::MIN, 0.0);
    for id in 1..=runs {
        let stamps = items(ports.http, &format!("/api/runs/{id}/generations"));
        let generations = stamps.len();
        first = first.min(seconds_of_day(&stamps[0]["finished_at"]));
        last = last.max(seconds_of_day(&stamps[generations - 1]["finished_at"]));
        games_after_first +=
            (generations - 1) as f64 * 2.0 * f64::from(opponents()) * population() as f64;
    }
    let span = last - first;
    // The share of the workers' time from the first push to the last
    // run's end that they did not play (with workers that play).
    let first_push = counters.first_push_us.load(Ordering::Relaxed);
    let idle = (!play().is_zero() && variant.protocol == 4 && first_push != u64::MAX).then(|| {
        let playing = finished
            .saturating_duration_since(counters.began + Duration::from_micros(first_push))
            .as_secs_f64()
            * workers as f64;
        1.0 - counters.busy_us.load(Ordering::Relaxed) as f64 / 1e6 / playing.max(1e-9)
    });
    let cpu = cpu_seconds(coordinator.child.id());
    let load_cpu = cpu_seconds(std::process::id()) - load_cpu_before;
    let metrics = http_get(ports.http, "/metrics").expect("GET /metrics");
    let close = metric_in(&metrics, "evoctf_close_seconds_total");
    let close_cpu = metrics
        .lines()
        .find_map(|l| l.strip_prefix("evoctf_close_cpu_seconds_total "))
        .and_then(|v| v.trim().parse::<f64>().ok());
    let rss_mb = rss_kib(coordinator.child.id()) as f64 / 1024.0;
    let results = counters.results.load(Ordering::Relaxed) as f64;
    let checks = metric(ports.http, "evoctf_check_plays_total")
        / metric(ports.http, r#"evoctf_results_total{outcome="accepted"}"#).max(1.0);
    // The coordinator's own count of the reports it took more than 100 ms
    // to answer (`None` from a coordinator that does not count them).
    let sample = |name: &str| {
        metrics
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().parse::<f64>().ok())
    };
    let coordinator_slow = match (
        sample(r#"evoctf_report_duration_seconds_bucket{le="0.1"} "#),
        sample("evoctf_report_duration_seconds_count "),
    ) {
        (Some(fast), Some(all)) if all > 0.0 => Some(1.0 - fast / all),
        _ => None,
    };
    drop(coordinator);
    // All reports, and those sent after the first run's generation 0
    // closed (the window of the rate: the first generation's start-up, every
    // worker joining and filling its cache at once, left out).
    let quantiles = |mut ms: Vec<f64>| {
        ms.sort_by(f64::total_cmp);
        let at = |q: f64| {
            ms.get(((ms.len() as f64 - 1.0) * q) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        (at(0.5), at(0.99))
    };
    let (p50, p99) = quantiles(
        latencies
            .iter()
            .map(|(_, d)| d.as_secs_f64() * 1000.0)
            .collect(),
    );
    let (_, steady_p99) = quantiles(
        latencies
            .iter()
            .filter(|(sent, _)| {
                started_of_day + sent.saturating_duration_since(started).as_secs_f64() >= first
            })
            .map(|(_, d)| d.as_secs_f64() * 1000.0)
            .collect(),
    );
    Measured {
        workers,
        results_per_second: games_after_first / span,
        leases_per_second: counters.leases.load(Ordering::Relaxed) as f64 / wall,
        report_p50_ms: p50,
        report_p99_ms: p99,
        steady_p99_ms: steady_p99,
        coordinator_slow,
        cpu_ms_per_result: cpu * 1000.0 / results.max(1.0),
        close_cpu_ms_per_result: close_cpu.map(|c| c * 1000.0 / results.max(1.0)),
        close_ms_per_result: close * 1000.0 / results.max(1.0),
        load_ms_per_result: load_cpu * 1000.0 / results.max(1.0),
        rss_mb,
        idle,
        checks,
        unknown: counters.unknown.load(Ordering::Relaxed),
    }
}

/// [`start_coordinator`] of `variant`'s binary, pinned to CPU 0.
fn start_variant(
    variant: &Variant,
    db: &std::path::Path,
    ports: &Ports,
    extra: &[&str],
    log: &std::path::Path,
) -> Proc {
    let env: Vec<(&str, &str)> = variant
        .env
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    let p = start_coordinator_binary(&variant.binary, db, ports, extra, &env, log);
    pin(p.child.id(), "0");
    p
}

fn main() {
    use_release();
    // The load generator (this process) on the CPUs the coordinator is not
    // pinned to; its CPU time is counted apart.
    pin(std::process::id(), &load_cpus());
    let dir = tempfile::tempdir().expect("temp dir");
    // EVOCTF_CAPACITY_KEEP=1 keeps the databases and logs (for a profile).
    let kept = std::env::var_os("EVOCTF_CAPACITY_KEEP").map(|_| dir.path().to_path_buf());
    let started = Instant::now();
    // EVOCTF_CAPACITY_RECORDING=FILE keeps the recording in FILE and
    // reads it from there next time (an A/B of two trees plays the same
    // games: record once). It must be of the same configuration.
    let recorded = Arc::new(match std::env::var_os("EVOCTF_CAPACITY_RECORDING") {
        Some(file) => match std::fs::read(&file) {
            Ok(bytes) => {
                let rows: Vec<(Key, serde_json::Value)> =
                    serde_json::from_slice(&bytes).expect("a recording of this bench");
                rows.into_iter().collect()
            }
            Err(_) => {
                let recorded = record(dir.path());
                let rows: Vec<(&Key, &serde_json::Value)> = recorded.iter().collect();
                std::fs::write(&file, serde_json::to_vec(&rows).expect("a recording"))
                    .expect("write the recording");
                recorded
            }
        },
        None => record(dir.path()),
    });
    eprintln!(
        "recorded {} results in {:.1} s",
        recorded.len(),
        started.elapsed().as_secs_f64()
    );
    let results = recorded.len() * runs() as usize;
    let recorded = Arc::new(prepare(&recorded));
    let workers: Vec<usize> = std::env::var("EVOCTF_CAPACITY_WORKERS")
        .ok()
        .map(|v| v.split(',').filter_map(|w| w.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 8, 64, 256]);
    let batch = env_or("EVOCTF_CAPACITY_BATCH", 64_u32);
    // EVOCTF_CAPACITY_UNTRUSTED=1 adds a line per count with workers
    // untrusted at join (every result waits for a second opinion until the
    // worker has earned trust: docs/RELIABILITY.md §3a).
    let untrusted = std::env::var_os("EVOCTF_CAPACITY_UNTRUSTED").is_some();
    println!(
        "P = {}, {} games an individual, batches of {batch}, {} run(s) at once, {} ms a game played",
        population(),
        2 * opponents(),
        runs(),
        play().as_secs_f64() * 1000.0,
    );
    println!(
        "variant   workers  trusted  results/s  leases/s  report/ack p50 ms  p99 ms  p99 after g0  coord >100ms  CPU ms/result  outside close  close CPU  close wall  load ms/result  RSS MB  checks  idle"
    );
    let variants = variants();
    for (i, w) in workers.into_iter().enumerate() {
        for trusted in [true, false] {
            if !trusted && !untrusted {
                continue;
            }
            // The variants one after the other, in an order that turns
            // with the count, so that none is always measured first.
            let mut order = variants.clone();
            order.rotate_left(i % variants.len().max(1));
            for variant in &order {
                let spans_before = trace_sink().map_or(0, |s| s.count());
                let m = load(dir.path(), w, batch, &recorded, trusted, variant);
                if !variant.env.is_empty() {
                    let spans = trace_sink().map_or(0, |s| s.count()) - spans_before;
                    eprintln!(
                        "{} at {w}: the receiver took {spans} spans ({:.3} a result of the run's {results})",
                        variant.name,
                        spans as f64 / results.max(1) as f64
                    );
                }
                assert_eq!(m.unknown, 0, "a leased game was not in the recording");
                // The close's CPU, and the rest (`-` from a coordinator
                // that does not count it).
                let (outside, close_cpu) = match m.close_cpu_ms_per_result {
                    Some(c) => (format!("{:.4}", m.cpu_ms_per_result - c), format!("{c:.4}")),
                    None => ("-".into(), "-".into()),
                };
                println!(
                    "{:<8}  {:>7}  {:>7}  {:>9.0}  {:>8.0}  {:>17.2}  {:>6.2}  {:>12.2}  {:>12}  {:>13.4}  {:>13}  {:>9}  {:>10.4}  {:>14.4}  {:>6.1}  {:>5.1} %  {:>5}",
                    variant.name,
                    m.workers,
                    match (trusted, operator()) {
                        (_, true) => "token",
                        (true, false) => "at join",
                        (false, false) => "no",
                    },
                    m.results_per_second,
                    m.leases_per_second,
                    m.report_p50_ms,
                    m.report_p99_ms,
                    m.steady_p99_ms,
                    m.coordinator_slow
                        .map_or("-".into(), |s| format!("{:.1} %", 100.0 * s)),
                    m.cpu_ms_per_result,
                    outside,
                    close_cpu,
                    m.close_ms_per_result,
                    m.load_ms_per_result,
                    m.rss_mb,
                    100.0 * m.checks,
                    m.idle.map_or("-".into(), |i| format!("{:.1} %", 100.0 * i)),
                );
            }
        }
    }
    if let Some(path) = kept {
        let _ = dir.keep();
        eprintln!("kept: {}", path.display());
    }
}
