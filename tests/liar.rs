//! A lying worker for the tests that need one (`liars.rs`, `powerloss.rs`):
//! a gRPC client of the test's own that plays every game honestly, then
//! reports a false winner when its policy says so. Each test binary uses
//! a part of it.
#![allow(dead_code)]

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
    let mut told = Told::default();
    // The coordinator is up (its /healthz answered); give its gRPC door
    // a minute, then say why not.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    let channel = loop {
        match tonic::transport::Endpoint::from_shared(url.clone())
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
    let mut client =
        proto::SchedulerClient::new(channel).max_decoding_message_size(proto::MAX_MESSAGE_BYTES);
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
            protocol: proto::PROTOCOL,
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
    let mut rng = match policy {
        Policy::Share(_, seed) => seed,
        _ => 0,
    };
    let refused = |told: &mut Told, status: tonic::Status| {
        told.quarantined = status.code() == tonic::Code::PermissionDenied;
        told.refusal = status.message().to_string();
    };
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
                refused(&mut told, status);
                break;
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
            let lie = tournament
                && match policy {
                    Policy::Always => true,
                    Policy::After(n) => told.reported >= n,
                    Policy::Share(p, _) => {
                        (splitmix(&mut rng) >> 11) as f64 / (1u64 << 53) as f64 <= p
                    }
                };
            if lie {
                result.winner = flip(result.winner);
                told.lies += 1;
            }
            told.reported += 1;
            results.push(result);
        }
        if let Err(status) = client
            .report(v1::ReportRequest {
                worker_id: id.clone(),
                results,
            })
            .await
        {
            refused(&mut told, status);
            break;
        }
    }
    told
}
