//! Workers that come and go leave nothing behind: ten thousand workers
//! join, lease a batch and leave without a word, while the coordinator's
//! own worker plays the run on. Each is forgotten two lease lengths after
//! it was last heard from (its leases long run out and played by others),
//! with the genomes it was sent, so the coordinator's memory stays flat.

#[path = "stream.rs"]
mod stream;

use e2e::*;
use proto::v1;
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
name = "churn"
seed = 5
population = 20
generations = 100000
replays = false

[game]
max_ticks = 30

[absolute_fitness]
every = 0
"#;

/// The tests of this file, one at a time: each loads the machine with a
/// crowd, and what they measure (memory, CPU a result) is the
/// coordinator's alone.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `n` workers join at once, over ten connections, each leases up to 4
/// games and says nothing more; returns the games they were leased. (A
/// lease that finds nothing waiting long-polls for 2 s: they wait
/// together.)
async fn wave(grpc: &str, first: usize, n: usize) -> u64 {
    let mut channels = Vec::new();
    for _ in 0..10 {
        channels.push(
            tonic::transport::Endpoint::from_shared(grpc.to_string())
                .expect("a gRPC URL")
                .connect()
                .await
                .expect("the coordinator's gRPC"),
        );
    }
    let mut tasks = tokio::task::JoinSet::new();
    for i in first..first + n {
        let mut client = proto::SchedulerClient::new(channels[i % channels.len()].clone())
            .max_decoding_message_size(proto::MAX_MESSAGE_BYTES);
        tasks.spawn(async move {
            let joined = client
                .join(v1::JoinRequest {
                    name: format!("passing-{i}"),
                    threads: 1,
                    version: proto::RELEASE.into(),
                    protocol: proto::PROTOCOL,
                    engines: vec![1, 2],
                })
                .await
                .expect("join")
                .into_inner();
            // A worker so slow to lease that it counts as departed is
            // forgotten (`NOT_FOUND`: join again): it leased nothing.
            match client
                .lease(v1::LeaseRequest {
                    worker_id: joined.worker_id,
                    max_games: 4,
                })
                .await
            {
                Ok(lease) => lease.into_inner().games.len() as u64,
                Err(s) if s.code() == tonic::Code::NotFound => 0,
                Err(s) => panic!("lease: {s}"),
            }
        });
    }
    let mut leased = 0;
    while let Some(n) = tasks.join_next().await {
        leased += n.expect("a worker's calls");
    }
    leased
}

/// [`wave`] on protocol 4: `n` workers each open a stream (a hundred at a
/// time, each on a connection of its own), take what is pushed first and
/// close it; returns the games pushed to them. (A stream that closes is a
/// worker that left: its games go back to their queues at once.)
async fn stream_wave(grpc: &str, first: usize, n: usize) -> u64 {
    let mut leased = 0;
    let mut i = first;
    while i < first + n {
        let mut tasks = tokio::task::JoinSet::new();
        for j in i..(i + 100).min(first + n) {
            let grpc = grpc.to_string();
            tasks.spawn(async move {
                let mut client =
                    stream::StreamClient::open(&grpc, None, &format!("passing-{j}"), 1, 4)
                        .await
                        .expect("a stream opens");
                match tokio::time::timeout(Duration::from_secs(2), client.next()).await {
                    Ok(Ok(Some(stream::Pushed::Games(games)))) => games.len() as u64,
                    Ok(Err(status)) => panic!("stream: {status}"),
                    _ => 0,
                }
            });
        }
        while let Some(n) = tasks.join_next().await {
            leased += n.expect("a worker's stream");
        }
        i += 100;
    }
    leased
}

#[test]
fn ten_thousand_workers_that_come_and_go_leave_nothing_behind() {
    come_and_go(3);
}

/// The same on protocol 4: ten thousand streams that open, take a push
/// and close leave nothing behind either (a session's caches go with it).
#[test]
fn ten_thousand_streams_that_come_and_go_leave_nothing_behind() {
    come_and_go(4);
}

fn come_and_go(protocol: u32) {
    let wave = |grpc: String, first, n| async move {
        if protocol == 4 {
            stream_wave(&grpc, first, n).await
        } else {
            wave(&grpc, first, n).await
        }
    };
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let ports = Ports::new();
    let log = dir.path().join("churn.log");
    let coordinator = start_coordinator(
        &dir.path().join("churn.db"),
        &ports,
        &[
            "--no-default-run",
            "--run-config",
            config.to_str().unwrap(),
            "--local-workers",
            "1",
            "--lease-seconds",
            "1",
        ],
        &log,
    );
    let pid = coordinator.child.id();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let grpc = ports.grpc_url();
    // Known: the local worker, and those not yet forgotten.
    let settled = |what: &str| {
        wait_for(Duration::from_secs(60), || {
            metric(ports.http, "evoctf_workers_known") <= 1.0
        });
        eprintln!("{what}: coordinator RSS {} KiB", rss_kib(pid));
    };
    let started = Instant::now();
    let mut leased = runtime.block_on(wave(grpc.clone(), 0, 1000));
    eprintln!("protocol {protocol}");
    settled("after 1,000 joins and leaves");
    let generations_then = generations_done(ports.http, 1).unwrap_or(0);
    let after_first = rss_kib(pid);
    for w in 1..10 {
        leased += runtime.block_on(wave(grpc.clone(), w * 1000, 1000));
    }
    settled("after 10,000");
    let after_all = rss_kib(pid);
    eprintln!(
        "10,000 workers came and went in {:.1} s, leased {leased} games; RSS {after_first} → {after_all} KiB",
        started.elapsed().as_secs_f64()
    );
    assert!(leased > 0, "the passing workers were leased games");
    // Every lease they took ran out and went to the worker that stayed:
    // the run went on.
    wait_for(Duration::from_secs(60), || {
        generations_done(ports.http, 1).unwrap_or(0) > generations_then + 2
    });
    // Flat: nine thousand more workers left at most a little behind (each
    // one remembered would keep its scheduler, referee and genomes-sent
    // entries: tens of MiB for ten thousand).
    assert!(
        after_all <= after_first + 8 * 1024,
        "RSS grew from {after_first} KiB to {after_all} KiB over 9,000 more workers"
    );
    assert_eq!(metric(ports.http, "evoctf_workers_known"), 1.0);
}

/// A run for the thousand workers: short games, no exhibitions.
const PLAYED: &str = r#"
name = "crowd"
seed = 17
population = 12
generations = 8
replays = false

[game]
max_ticks = 40

[absolute_fitness]
every = 0
"#;

/// What the simulated workers did, together.
#[derive(Default)]
struct Plays {
    /// Games played and reported (late ones included).
    played: std::sync::atomic::AtomicU64,
    /// Reports sent after the lease had run out.
    late: std::sync::atomic::AtomicU64,
    joins: std::sync::atomic::AtomicU64,
}

/// One simulated worker: joins, leases, plays what it is leased (for real:
/// the genomes it is sent, in the worlds named), and reports, until it is
/// aborted (it leaves without a word). A slow one reports each batch
/// `slow` after its lease ran out.
async fn playing_worker(
    channel: tonic::transport::Channel,
    n: usize,
    slow: Option<Duration>,
    plays: std::sync::Arc<Plays>,
) {
    use std::collections::HashMap;
    use std::sync::Arc;
    use std::sync::atomic::Ordering::Relaxed;
    let mut client =
        proto::SchedulerClient::new(channel).max_decoding_message_size(proto::MAX_MESSAGE_BYTES);
    let mut networks: HashMap<String, Arc<neural::Network>> = HashMap::new();
    'join: loop {
        let Ok(joined) = client
            .join(v1::JoinRequest {
                name: format!("crowd-{n}"),
                threads: 1,
                version: proto::RELEASE.into(),
                protocol: proto::PROTOCOL,
                engines: vec![1, 2],
            })
            .await
        else {
            tokio::time::sleep(Duration::from_millis(200)).await;
            continue;
        };
        plays.joins.fetch_add(1, Relaxed);
        let id = joined.into_inner().worker_id;
        loop {
            let Ok(lease) = client
                .lease(v1::LeaseRequest {
                    worker_id: id.clone(),
                    max_games: 4,
                })
                .await
            else {
                continue 'join;
            };
            let lease = lease.into_inner();
            if lease.games.is_empty() {
                tokio::time::sleep(Duration::from_millis(u64::from(
                    lease.retry_after_ms.max(20),
                )))
                .await;
                continue;
            }
            let mut bodies = lease.genomes;
            let missing: Vec<String> = lease
                .games
                .iter()
                .flat_map(|g| [g.red.clone(), g.green.clone()])
                .filter(|h| !networks.contains_key(h) && !bodies.iter().any(|b| &b.hash == h))
                .collect();
            if !missing.is_empty() {
                match client
                    .fetch_genomes(v1::FetchGenomesRequest { hashes: missing })
                    .await
                {
                    Ok(r) => bodies.extend(r.into_inner().genomes),
                    Err(_) => continue 'join,
                }
            }
            for b in bodies {
                let genome = b
                    .genome
                    .expect("a body")
                    .to_genome()
                    .expect("a valid genome");
                networks.insert(b.hash, Arc::new(neural::Network::new(&genome)));
            }
            let jobs: Vec<(v1::GameSpec, Arc<neural::Network>, Arc<neural::Network>)> = lease
                .games
                .into_iter()
                .map(|g| {
                    let (r, n) = (networks[&g.red].clone(), networks[&g.green].clone());
                    (g, r, n)
                })
                .collect();
            let results = tokio::task::spawn_blocking(move || {
                jobs.iter()
                    .map(|(spec, red, green)| {
                        let world = arena::World::from_spec(&spec.world_spec().unwrap()).unwrap();
                        let arena = arena::Arena::new(world);
                        let config = spec.game_config().unwrap();
                        let outcome = arena::Game::in_arena(
                            &arena,
                            &config,
                            arena::Controller::Network(red),
                            arena::Controller::Network(green),
                            spec.seed,
                        )
                        .unwrap()
                        .run();
                        v1::GameResult::from_outcome(spec.game_id, &outcome, Vec::new())
                    })
                    .collect::<Vec<_>>()
            })
            .await
            .expect("the games");
            if let Some(late) = slow {
                tokio::time::sleep(Duration::from_millis(u64::from(lease.lease_ms)) + late).await;
                plays.late.fetch_add(1, Relaxed);
            }
            plays.played.fetch_add(results.len() as u64, Relaxed);
            if client
                .report(v1::ReportRequest {
                    worker_id: id.clone(),
                    results,
                })
                .await
                .is_err()
            {
                continue 'join;
            }
        }
    }
}

/// [`playing_worker`] on protocol 4: one stream, granting 4 credit (so it
/// holds at most 4 games, as a protocol-3 lease of 4 does), playing each
/// pushed batch and reporting it with its credit back. A slow one reports
/// each batch `slow` after its lease ran out, its stream open and silent.
/// Aborted, its stream breaks: the coordinator hands its games back at
/// once.
async fn playing_stream_worker(
    channel: tonic::transport::Channel,
    n: usize,
    slow: Option<Duration>,
    plays: std::sync::Arc<Plays>,
) {
    use std::sync::atomic::Ordering::Relaxed;
    use stream::{Pushed, StreamClient};
    'join: loop {
        let Ok(mut client) =
            StreamClient::open_on(channel.clone(), None, &format!("crowd-{n}"), 1, 4).await
        else {
            tokio::time::sleep(Duration::from_millis(200)).await;
            continue;
        };
        plays.joins.fetch_add(1, Relaxed);
        loop {
            match client.next().await {
                Ok(Some(Pushed::Games(games))) => {
                    // Short games, played where the stream is read (as
                    // the protocol-3 worker plays them on a blocking
                    // thread).
                    let results: Vec<v1::GameResult> = tokio::task::block_in_place(|| {
                        games.iter().map(|g| client.play(g)).collect()
                    });
                    if let Some(late) = slow {
                        tokio::time::sleep(CROWD_LEASE + late).await;
                        plays.late.fetch_add(1, Relaxed);
                    }
                    plays.played.fetch_add(results.len() as u64, Relaxed);
                    if client.report(results, games.len() as u32).await.is_none() {
                        continue 'join;
                    }
                }
                Ok(Some(Pushed::Ack(_))) => {}
                Ok(None) | Err(_) => continue 'join,
            }
        }
    }
}

/// The crowd's lease (`--lease-seconds 2`).
const CROWD_LEASE: Duration = Duration::from_secs(2);

/// A thousand workers over a run: every second 5 % of them leave without a
/// word and as many new ones join, and a tenth report past their lease.
/// The run ends exactly as in-process; every game played beyond one a game
/// is a re-lease of a vanished or late worker's game, a backup copy or a
/// spot check (each counted); and the coordinator's CPU a result while the
/// crowd churns stays within twice that of its first, steady generations.
#[test]
fn a_thousand_workers_that_come_and_go_change_no_result() {
    thousand(3);
}

/// [`a_thousand_workers_that_come_and_go_change_no_result`] on protocol 4:
/// one stream a worker (sixty-odd on each of 16 connections). A worker
/// that leaves breaks its stream, and its games go back to the queue at
/// once instead of at expiry: counted by `evoctf_leases_returned_total`,
/// each such game is one played again at most.
#[test]
fn a_thousand_streams_that_come_and_go_change_no_result() {
    thousand(4);
}

fn thousand(protocol: u32) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use std::sync::Arc;
    use std::sync::atomic::Ordering::Relaxed;
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, PLAYED).unwrap();
    let ports = Ports::new();
    let log = dir.path().join("crowd.log");
    let coordinator = start_coordinator(
        &dir.path().join("crowd.db"),
        &ports,
        &[
            "--no-default-run",
            "--run-config",
            config.to_str().unwrap(),
            "--local-workers",
            "0",
            "--trust-after",
            "0",
            "--lease-seconds",
            "2",
        ],
        &log,
    );
    let pid = coordinator.child.id();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let plays = Arc::new(Plays::default());
    let grpc = ports.grpc_url();
    let started = Instant::now();
    let (steady, churning) = runtime.block_on(async {
        let mut channels = Vec::new();
        for _ in 0..16 {
            channels.push(
                tonic::transport::Endpoint::from_shared(grpc.clone())
                    .unwrap()
                    .connect()
                    .await
                    .unwrap(),
            );
        }
        let spawn = |n: usize| {
            let slow = n.is_multiple_of(10).then_some(Duration::from_millis(500));
            let channel = channels[n % channels.len()].clone();
            if protocol == 4 {
                tokio::spawn(playing_stream_worker(channel, n, slow, plays.clone()))
            } else {
                tokio::spawn(playing_worker(channel, n, slow, plays.clone()))
            }
        };
        let mut crowd: Vec<tokio::task::JoinHandle<()>> = (0..1000).map(spawn).collect();
        let mut next = crowd.len();
        // Steady for the first generations, then the churn begins.
        let cpu_results = || {
            (
                cpu_seconds(pid),
                metric(ports.http, r#"evoctf_results_total{outcome="accepted"}"#),
            )
        };
        let mut marks = vec![cpu_results()];
        let mut seed = 23_u64;
        let mut churned = false;
        // A look every 100 ms (the run takes seconds: the windows of the
        // CPU figures must start and end with their generations), and 5 %
        // of the crowd replaced every second, 5 of them each look.
        loop {
            tokio::time::sleep(Duration::from_millis(100)).await;
            let done = generations_done(ports.http, 1).unwrap_or(0);
            if done >= 8 {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(600),
                "the run stalled at generation {done}"
            );
            if done >= 3 {
                if !churned {
                    marks.push(cpu_results());
                    churned = true;
                }
                for _ in 0..5 {
                    let k = (splitmix(&mut seed) % crowd.len() as u64) as usize;
                    crowd[k].abort();
                    crowd[k] = spawn(next);
                    next += 1;
                }
            }
        }
        marks.push(cpu_results());
        for w in &crowd {
            w.abort();
        }
        let per_result = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0) / (b.1 - a.1).max(1.0);
        (
            per_result(marks[0], marks[1]),
            per_result(marks[1], marks[2]),
        )
    });
    let games = 8 * 12 * 2;
    let played = plays.played.load(Relaxed) as f64;
    let expired = metric(ports.http, "evoctf_leases_expired_total");
    let backups = metric(ports.http, "evoctf_backup_copies_total");
    let checks = metric(ports.http, "evoctf_check_plays_total");
    let returned = metric(ports.http, "evoctf_leases_returned_total");
    eprintln!(
        "protocol {protocol}: {} joins, {} late reports; {played} games played for {games}: {expired} leases expired, {returned} handed back by workers that left, {backups} backup copies, {checks} checks; coordinator CPU a result {:.3} ms steady, {:.3} ms churning; {:.1} s",
        plays.joins.load(Relaxed),
        plays.late.load(Relaxed),
        steady * 1e3,
        churning * 1e3,
        started.elapsed().as_secs_f64()
    );
    assert_same_as_in_process(ports.http, 1, PLAYED);
    // A lease holds at most 4 games: each expiry or copy is a game at most
    // that often played again (and a worker aborted mid-game plays none);
    // so is each game handed back by a worker that left (protocol 4: its
    // stream broke), counted a game at a time.
    assert!(played >= games as f64);
    assert!(
        played <= games as f64 + 4.0 * expired + returned + backups + checks,
        "{played} plays for {games} games"
    );
    if protocol == 3 {
        assert_eq!(
            returned, 0.0,
            "a protocol-3 worker that leaves says nothing"
        );
    }
    assert!(
        churning <= 2.0 * steady,
        "CPU a result {churning} churning against {steady} steady"
    );
}
