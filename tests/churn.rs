//! Workers that come and go leave nothing behind: ten thousand workers
//! join, lease a batch and leave without a word, while the coordinator's
//! own worker plays the run on. Each is forgotten two lease lengths after
//! it was last heard from (its leases long run out and played by others),
//! with the genomes it was sent, so the coordinator's memory stays flat.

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

/// Resident memory of process `pid`, in KiB (`/proc`).
fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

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
                })
                .await
                .expect("join")
                .into_inner();
            let lease = client
                .lease(v1::LeaseRequest {
                    worker_id: joined.worker_id,
                    max_games: 4,
                })
                .await
                .expect("lease")
                .into_inner();
            lease.games.len() as u64
        });
    }
    let mut leased = 0;
    while let Some(n) = tasks.join_next().await {
        leased += n.expect("a worker's calls");
    }
    leased
}

#[test]
fn ten_thousand_workers_that_come_and_go_leave_nothing_behind() {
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
    let mut leased = runtime.block_on(wave(&grpc, 0, 1000));
    settled("after 1,000 joins and leaves");
    let generations_then = generations_done(ports.http, 1).unwrap_or(0);
    let after_first = rss_kib(pid);
    for w in 1..10 {
        leased += runtime.block_on(wave(&grpc, w * 1000, 1000));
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
