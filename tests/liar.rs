//! A lying worker for the tests that need one (`liars.rs`, `powerloss.rs`):
//! a gRPC client of the test's own that plays every game honestly, then
//! reports a false winner when its policy says so. Each test binary uses
//! a part of it.
#![allow(dead_code)]

#[path = "stream.rs"]
mod stream;

use e2e::*;
use neural::Network;
use proto::v1;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Long enough for a liar to give a hundred honest results, earn trust
/// and then lie.
pub const RUN: &str = r#"
name = "liars"
seed = 23
population = 12
generations = 30

[game]
max_ticks = 120

[absolute_fitness]
every = 8
games = 4
"#;

/// When a liar lies.
#[derive(Debug, Clone, Copy)]
pub enum Policy {
    /// On every tournament game.
    Always,
    /// After this many honest results.
    After(u32),
    /// On this share of tournament games (seeded).
    Share(f64, u64),
    /// Honest for its first `after` results, then on this share of
    /// tournament games (seeded): a turncoat.
    Turncoat { after: u32, share: f64, seed: u64 },
    /// Never: an honest worker of the test's own.
    Never,
}

/// What a liar did.
#[derive(Debug, Default)]
pub struct Told {
    pub reported: u32,
    pub lies: u32,
    /// The coordinator refused it (PERMISSION_DENIED).
    pub quarantined: bool,
    pub refusal: String,
}

impl Policy {
    fn seed(self) -> u64 {
        match self {
            Policy::Share(_, seed) | Policy::Turncoat { seed, .. } => seed,
            _ => 0,
        }
    }
}

impl Told {
    /// Reports `result`, a lie if `policy` says so (tournament games only:
    /// an exhibition game records a replay or plays the knowledge-based
    /// controller).
    fn tell(
        &mut self,
        policy: Policy,
        rng: &mut u64,
        tournament: bool,
        result: &mut v1::GameResult,
    ) {
        let mut draw = || (splitmix(rng) >> 11) as f64 / (1u64 << 53) as f64;
        let lie = tournament
            && match policy {
                Policy::Always => true,
                Policy::After(n) => self.reported >= n,
                Policy::Share(p, _) => draw() <= p,
                Policy::Turncoat { after, share, .. } => self.reported >= after && draw() <= share,
                Policy::Never => false,
            };
        if lie {
            result.winner = flip(result.winner);
            self.lies += 1;
        }
        self.reported += 1;
    }

    /// The coordinator refused the liar (quarantined, revoked, unknown):
    /// it stops. Whether it did.
    fn refused(&mut self, status: &tonic::Status) -> bool {
        let stops = matches!(
            status.code(),
            tonic::Code::PermissionDenied | tonic::Code::Unauthenticated | tonic::Code::NotFound
        );
        self.quarantined = status.code() == tonic::Code::PermissionDenied;
        self.refusal = status.message().to_string();
        if !self.quarantined {
            eprintln!("a test worker's call failed: {status}");
        }
        stops
    }
}

/// A false winner that every liar tells alike (so colluders agree).
fn flip(winner: i32) -> i32 {
    match v1::Winner::try_from(winner) {
        Ok(v1::Winner::Red) => v1::Winner::Green as i32,
        _ => v1::Winner::Red as i32,
    }
}

/// A lying worker: leases, plays, lies as `policy` says, reports, until the
/// coordinator refuses it or `stop` is set.
pub async fn liar(url: String, name: String, policy: Policy, stop: Arc<AtomicBool>) -> Told {
    liar_on(3, url, name, policy, stop).await
}

/// [`liar`] speaking `protocol`: 3 (the unary calls, as the worker of the
/// release before) or 4 (one stream, as this release's worker).
pub async fn liar_on(
    protocol: u32,
    url: String,
    name: String,
    policy: Policy,
    stop: Arc<AtomicBool>,
) -> Told {
    if protocol == 4 {
        return stream_liar(url, name, policy, stop).await;
    }
    let mut told = Told::default();
    let mut client = connect(&url).await;
    let id = match client
        .join(v1::JoinRequest {
            name,
            // A turncoat claims more threads: a bigger share of the games,
            // so it reaches its hundred honest results early in the run.
            threads: if matches!(policy, Policy::After(_)) {
                4
            } else {
                1
            },
            version: proto::RELEASE.into(),
            protocol: 3,
            engines: vec![1, 2],
        })
        .await
    {
        Ok(joined) => joined.into_inner().worker_id,
        Err(status) => {
            told.quarantined = status.code() == tonic::Code::PermissionDenied;
            told.refusal = status.message().to_string();
            return told;
        }
    };
    let mut nets: HashMap<String, Network> = HashMap::new();
    let mut rng = policy.seed();
    // Refused (quarantined, revoked, unknown): it stops. Any other error
    // it takes as a real worker does (which reconnects): it goes on; what
    // it held is played again once its leases run out.
    let refused = |told: &mut Told, status: tonic::Status| told.refused(&status);
    while !stop.load(Ordering::Relaxed) {
        let lease = match client
            .lease(v1::LeaseRequest {
                worker_id: id.clone(),
                max_games: 4,
            })
            .await
        {
            Ok(l) => l.into_inner(),
            Err(status) => {
                if refused(&mut told, status) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        for body in lease.genomes {
            let genome = body.genome.unwrap().to_genome().unwrap();
            nets.insert(body.hash, Network::new(&genome));
        }
        let missing: Vec<String> = lease
            .games
            .iter()
            .flat_map(|g| [g.red.clone(), g.green.clone()])
            .filter(|h| h != proto::KB && !nets.contains_key(h))
            .collect();
        if !missing.is_empty() {
            let bodies = client
                .fetch_genomes(v1::FetchGenomesRequest { hashes: missing })
                .await
                .unwrap()
                .into_inner();
            for body in bodies.genomes {
                let genome = body.genome.unwrap().to_genome().unwrap();
                nets.insert(body.hash, Network::new(&genome));
            }
        }
        if lease.games.is_empty() {
            tokio::time::sleep(Duration::from_millis(lease.retry_after_ms.max(20).into())).await;
            continue;
        }
        let mut results = Vec::new();
        for spec in &lease.games {
            let mut result = play(spec, &nets);
            // Tournament games only: an exhibition game records a replay
            // or plays the knowledge-based controller.
            let tournament = !spec.record_replay && spec.red != "kb" && spec.green != "kb";
            told.tell(policy, &mut rng, tournament, &mut result);
            results.push(result);
        }
        if let Err(status) = client
            .report(v1::ReportRequest {
                worker_id: id.clone(),
                results,
            })
            .await
        {
            if refused(&mut told, status) {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    // Stopped after a lie whose verdict came after its last call (the
    // check that caught it was the run's last): one more call hears it.
    if told.lies > 0
        && told.refusal.is_empty()
        && let Err(status) = client
            .lease(v1::LeaseRequest {
                worker_id: id.clone(),
                max_games: 0,
            })
            .await
    {
        told.refused(&status);
    }
    told
}

/// A client of the coordinator at `url`. The coordinator is up (its
/// /healthz answered); its gRPC door is given a minute, then the test says
/// why not.
async fn connect(url: &str) -> proto::SchedulerClient<tonic::transport::Channel> {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    let channel = loop {
        match tonic::transport::Endpoint::from_shared(url.to_string())
            .unwrap()
            .connect()
            .await
        {
            Ok(c) => break c,
            Err(e) if tokio::time::Instant::now() >= deadline => {
                panic!("the liar cannot reach the coordinator at {url} in 60 s: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    };
    proto::SchedulerClient::new(channel).max_decoding_message_size(proto::MAX_MESSAGE_BYTES)
}

/// The liar on protocol 4: one stream, as this release's worker speaks it
/// (worker/src/stream.rs), playing each pushed batch at once and reporting
/// it as one batch of results with the credit it frees.
async fn stream_liar(url: String, name: String, policy: Policy, stop: Arc<AtomicBool>) -> Told {
    use stream::{Pushed, StreamClient};
    let mut told = Told::default();
    // The coordinator is up (its /healthz answered); its gRPC door is
    // given a minute.
    let threads = if matches!(policy, Policy::After(_)) {
        4
    } else {
        1
    };
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    let mut client = loop {
        match StreamClient::open(&url, None, &name, threads, 2 * threads).await {
            Ok(c) => break c,
            Err(s) if s.code() == tonic::Code::Unavailable => {
                assert!(
                    tokio::time::Instant::now() < deadline,
                    "the liar cannot reach the coordinator at {url} in 60 s: {s}"
                );
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(status) => {
                told.refused(&status);
                return told;
            }
        }
    };
    let mut rng = policy.seed();
    while !stop.load(Ordering::Relaxed) {
        let pushed = match tokio::time::timeout(Duration::from_millis(100), client.next()).await {
            Err(_) => continue, // nothing yet: look at `stop` again
            Ok(Ok(Some(pushed))) => pushed,
            Ok(Ok(None)) => break,
            Ok(Err(status)) => {
                // The stream is closed on a refusal; any other error ends
                // this test worker's session (what it held is re-queued at
                // once).
                told.refused(&status);
                break;
            }
        };
        let Pushed::Games(games) = pushed else {
            continue;
        };
        let mut results = Vec::with_capacity(games.len());
        for game in &games {
            let mut result = client.play(game);
            let tournament = game.replay_of.is_none() && game.red.is_some() && game.green.is_some();
            told.tell(policy, &mut rng, tournament, &mut result);
            results.push(result);
        }
        if client.report(results, games.len() as u32).await.is_none() {
            break;
        }
    }
    // Stopped after a lie whose verdict came after it last read the stream
    // (the check that caught it was the run's last): a quarantine closes
    // the stream within a second, so it listens a little longer.
    if told.lies > 0 && told.refusal.is_empty() {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        while let Ok(next) = tokio::time::timeout_at(deadline, client.next()).await {
            match next {
                Ok(Some(_)) => continue,
                Ok(None) => break,
                Err(status) => {
                    told.refused(&status);
                    break;
                }
            }
        }
    }
    told
}

/// The turncoat's runs (issue "A worker that turns bad"): P = 10 (20
/// games a generation), 300-tick games, `generations` long.
pub fn turncoat_run(generations: u32) -> String {
    format!(
        "name = \"turncoat\"\nseed = 29\npopulation = 10\ngenerations = {generations}\n\n[game]\nmax_ticks = 300\n"
    )
}

/// How one trial of a turncoat went.
#[derive(Debug)]
pub struct Trial {
    pub told: Told,
    /// Where the run differs from the in-process run, if it does.
    pub difference: Option<String>,
    /// Tournament results accepted, and games played again to check one.
    pub games: f64,
    pub check_plays: f64,
    pub rollbacks: f64,
    /// Audits decided (`evoctf_audits_total`).
    pub audits: f64,
    /// `GET /api/workers` at the end.
    pub workers: serde_json::Value,
    pub seconds: f64,
}

impl Trial {
    /// The run ended as in-process, and the turncoat is quarantined if it
    /// flipped a result.
    pub fn ok(&self) -> bool {
        self.difference.is_none() && (self.told.lies == 0 || self.told.quarantined)
    }
}

/// One trial: `config` through a coordinator of its own in `dir` (no local
/// worker; `--trust-after 10 --spot-check 0.03` and the audit by default,
/// `extra` beside), played by two honest workers and a turncoat that is
/// honest for its first 30 results and then flips the winner of `share` of
/// them (seeded by `seed`); the run compared with `reference`, the same
/// configuration in-process.
pub fn turncoat_trial(
    dir: &std::path::Path,
    config: &str,
    reference: &evolution::Run,
    seed: u64,
    share: f64,
    extra: &[&str],
) -> Trial {
    let started = std::time::Instant::now();
    let file = dir.join("turncoat.toml");
    std::fs::write(&file, config).unwrap();
    let ports = Ports::new();
    let log = dir.join("coordinator.log");
    let mut args = vec![
        "--run-config",
        file.to_str().unwrap(),
        "--local-workers",
        "0",
    ];
    args.extend_from_slice(extra);
    let mut coordinator = start_coordinator(&dir.join("run.db"), &ports, &args, &log);
    let stop = Arc::new(AtomicBool::new(false));
    let rt = tokio::runtime::Runtime::new().unwrap();
    let workers = [
        ("honest-1", Policy::Never),
        (
            "turncoat",
            Policy::Turncoat {
                after: 30,
                share,
                seed,
            },
        ),
        ("honest-2", Policy::Never),
    ];
    let handles: Vec<_> = workers
        .iter()
        .map(|(name, policy)| {
            rt.spawn(liar_on(
                4,
                ports.grpc_url(),
                name.to_string(),
                *policy,
                stop.clone(),
            ))
        })
        .collect();
    let finished = || run_finished(ports.http, 1);
    wait_for_or(
        Duration::from_secs(300),
        || finished() && metric(ports.http, "evoctf_checks_pending") == 0.0,
        || {
            format!(
                "run: {}\nworkers: {}\nthe coordinator's log ends:\n{}",
                http_get(ports.http, "/api/runs/1").unwrap_or_default(),
                http_get(ports.http, "/api/workers").unwrap_or_default(),
                log_tail(&log, 40)
            )
        },
    );
    // Read while the workers are connected: a worker whose stream ends is
    // forgotten at once (its standing with it).
    let workers = json(ports.http, "/api/workers");
    stop.store(true, Ordering::Relaxed);
    let mut told: Vec<Told> = handles
        .into_iter()
        .map(|h| rt.block_on(h).unwrap())
        .collect();
    for honest in [&told[0], &told[2]] {
        assert!(
            !honest.quarantined,
            "an honest worker was quarantined: {honest:?}"
        );
    }
    let trial = Trial {
        difference: differs_from_run(ports.http, 1, reference),
        games: metric_in(
            &http_get(ports.http, "/metrics").unwrap(),
            "evoctf_results_total{outcome=\"accepted\"}",
        ),
        check_plays: metric(ports.http, "evoctf_check_plays_total"),
        rollbacks: metric(ports.http, "evoctf_rollbacks_total"),
        audits: metric(ports.http, "evoctf_audits_total"),
        workers,
        told: told.swap_remove(1),
        seconds: started.elapsed().as_secs_f64(),
    };
    coordinator.kill();
    trial
}

/// The in-process run of `config` that a trial is compared with.
pub fn reference_run(config: &str) -> evolution::Run {
    let config = evolution::RunConfig::parse(config, evolution::config::Format::Toml)
        .expect("a valid run configuration");
    let mut reference = evolution::Run::new(config, &[]).expect("the run starts");
    reference.run_to_end(2).expect("the run ends");
    reference
}
