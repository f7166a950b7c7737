//! `cargo bench -p e2e --bench pipeline`
//!
//! Pipeline efficiency: games per second through coordinator, gRPC workers
//! and SQLite, against the very same games played in-process on the same
//! number of threads (generation by generation, as evolution must). Also the
//! coordinator's own CPU time per game. Release binaries; the paper's game
//! (P = 20, `fig6`, 3 a side, 30 sectors, 1000 ticks), 30 generations.
//!
//! The service is timed in its steady state: from the end of generation 0
//! to the end of the last (the coordinator's own timestamps), which leaves
//! out process start-up and the workers' first connection; the in-process
//! side plays the same generations 1..N.
//!
//! Each round runs the service twice, in alternating order: with trusted
//! workers spot-checked at the default rate (`--trust-after 0 --spot-check
//! 0.03`) and with verification off (`--spot-check 0`), and reports what
//! verification costs: the games played again to check a result, and the
//! time. (Untrusted workers cost on top, once per coordinator start, about
//! `--trust-after` games per worker.)

use arena::{Controller, GameConfig, World, WorldSpec};
use e2e::*;
use neural::{Genome, Network};
use rayon::prelude::*;
use std::collections::HashMap;
use std::time::{Duration, Instant};

const GENERATIONS: u32 = 30;
/// Worker threads (one worker process each); `EVOCTF_BENCH_THREADS`
/// overrides the default of 2.
fn threads() -> usize {
    std::env::var("EVOCTF_BENCH_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2)
}

/// Rounds of (service, in-process) measured one after the other;
/// `EVOCTF_BENCH_ROUNDS` overrides the default of 7. This machine is shared
/// and its speed drifts from one second to the next: each service run is
/// compared with the in-process runs just before and just after it, and the
/// figure that counts is the median over the rounds.
fn rounds() -> usize {
    std::env::var("EVOCTF_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(7)
        .max(1)
}

/// What one run through the service measured.
struct Service {
    /// From the end of generation 0 to the end of the last.
    seconds: f64,
    coordinator_cpu: f64,
    worker_cpu: f64,
    /// The games of every generation, as the REST API gives them.
    generations: Vec<Vec<serde_json::Value>>,
    genomes: HashMap<String, Network>,
    /// Games played again to check results, and results accepted.
    check_plays: f64,
    games: f64,
}

fn through_the_service(round: usize, verify: bool) -> Service {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = dir.path().join("bench.toml");
    std::fs::write(
        &config,
        // Tournament games only: no replays, no absolute fitness.
        format!("name = \"pipeline\"\nseed = 5\npopulation = 20\ngenerations = {GENERATIONS}\nreplays = false\n[absolute_fitness]\nevery = 0\n"),
    )
    .expect("write config");
    let ports = Ports::new();
    let log = dir.path().join(format!("bench-{round}.log"));
    let coordinator = start_coordinator(
        &dir.path().join("bench.db"),
        &ports,
        &[
            "--run-config",
            config.to_str().unwrap_or_default(),
            "--local-workers",
            "0",
            "--trust-after",
            "0",
            "--spot-check",
            if verify { "0.03" } else { "0" },
            // EVOCTF_BENCH_SYNCHRONOUS: the coordinator's --synchronous.
            "--synchronous",
            &std::env::var("EVOCTF_BENCH_SYNCHRONOUS").unwrap_or_else(|_| "normal".into()),
        ],
        &log,
    );
    let workers: Vec<Proc> = (0..threads())
        .map(|_| start_worker(&ports, &["--threads", "1"], &log))
        .collect();
    wait_for(Duration::from_secs(600), || {
        http_get(ports.http, "/api/runs/1")
            .ok()
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v["status"] == "finished")
    });
    let stamps = items(ports.http, "/api/runs/1/generations");
    let check_plays = metric(ports.http, "evoctf_check_plays_total");
    let games = metric(ports.http, r#"evoctf_results_total{outcome="accepted"}"#);
    let coordinator_cpu = cpu_seconds(coordinator.child.id());
    let worker_cpu: f64 = workers.iter().map(|w| cpu_seconds(w.child.id())).sum();
    let mut generations = Vec::new();
    let mut genomes: HashMap<String, Network> = HashMap::new();
    for g in 0..GENERATIONS {
        let games = items(ports.http, &format!("/api/runs/1/games?generation={g}"));
        for game in &games {
            for side in ["red", "green"] {
                let hash = game[side].as_str().unwrap_or_default().to_string();
                if let std::collections::hash_map::Entry::Vacant(slot) = genomes.entry(hash) {
                    let body = http_get(ports.http, &format!("/api/genomes/{}", slot.key()))
                        .expect("genome");
                    let genome = Genome::from_json(&body).expect("valid genome");
                    slot.insert(Network::new(&genome));
                }
            }
        }
        generations.push(games);
    }
    drop(workers);
    drop(coordinator);
    let seconds = |g: usize| seconds_of_day(&stamps[g]["finished_at"]);
    Service {
        seconds: seconds(GENERATIONS as usize - 1) - seconds(0),
        coordinator_cpu,
        worker_cpu,
        generations,
        genomes,
        check_plays,
        games,
    }
}

/// Plays generations 1.. again in-process, generation by generation on
/// `threads()` rayon threads; the time, and how many outcomes differ from
/// the stored ones.
fn in_process(service: &Service) -> (f64, usize) {
    let first = &service.generations[0][0];
    let world: WorldSpec = serde_json::from_value(first["world"].clone()).expect("world");
    let world = World::from_spec(&world).expect("world");
    let game: GameConfig = serde_json::from_value(first["game"].clone()).expect("game config");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads())
        .build()
        .expect("pool");
    let genomes = &service.genomes;
    let start = Instant::now();
    let mut mismatches = 0;
    for games in &service.generations[1..] {
        let results: Vec<bool> = pool.install(|| {
            games
                .par_iter()
                .map(|g| {
                    let red = &genomes[g["red"].as_str().unwrap_or_default()];
                    let green = &genomes[g["green"].as_str().unwrap_or_default()];
                    let seed: u64 = g["seed"].as_str().and_then(|s| s.parse().ok()).unwrap_or(0);
                    let outcome = arena::play(
                        &world,
                        &game,
                        Controller::Network(red),
                        Controller::Network(green),
                        seed,
                    )
                    .expect("game plays");
                    serde_json::to_value(outcome).ok() == Some(g["result"].clone())
                })
                .collect()
        });
        mismatches += results.iter().filter(|same| !**same).count();
    }
    (start.elapsed().as_secs_f64(), mismatches)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes --bench; no other arguments are used.
    use_release();
    let mut rows = Vec::new();
    let mut costs = Vec::new();
    let mut before: Option<f64> = None;
    for round in 0..rounds() {
        // Verification on and off, in alternating order.
        let order = if round % 2 == 0 {
            [true, false]
        } else {
            [false, true]
        };
        let mut seconds = [0.0; 2];
        let mut checked = None;
        for verify in order {
            let service = through_the_service(round, verify);
            seconds[usize::from(verify)] = service.seconds;
            if verify {
                checked = Some((service.check_plays, service.games));
                continue;
            }
            let (after, mismatches) = in_process(&service);
            assert_eq!(mismatches, 0, "a stored outcome differs from its replay");
            let local = before.map_or(after, |b| (b + after) / 2.0);
            before = Some(after);
            let total: usize = service.generations[1..].iter().map(|g| g.len()).sum();
            let all: usize = service.generations.iter().map(|g| g.len()).sum();
            let efficiency = 100.0 * local / service.seconds;
            let cpu_ms = 1000.0 * service.coordinator_cpu / all as f64;
            println!(
                "round {}: {total} games; service {:.3} s ({:.1} games/s), in-process {:.3} s around it ({:.1} games/s): {efficiency:.1} %; coordinator CPU {:.3} s ({cpu_ms:.3} ms a game), workers' CPU {:.2} s; outcomes that differ: {mismatches}",
                round + 1,
                service.seconds,
                total as f64 / service.seconds,
                local,
                total as f64 / local,
                service.coordinator_cpu,
                service.worker_cpu,
            );
            rows.push((service.seconds, local, efficiency, cpu_ms));
        }
        let (plays, games) = checked.unwrap_or((0.0, 1.0));
        println!(
            "round {}: verification on: {plays} check plays for {games} results ({:.2} %), {:.3} s against {:.3} s off ({:+.1} %)",
            round + 1,
            100.0 * plays / games.max(1.0),
            seconds[1],
            seconds[0],
            100.0 * (seconds[1] / seconds[0] - 1.0)
        );
        costs.push((100.0 * plays / games.max(1.0), seconds[1] / seconds[0]));
    }
    let service = median(rows.iter().map(|r| r.0).collect());
    let local = median(rows.iter().map(|r| r.1).collect());
    println!(
        "pipeline ({} worker processes of 1 thread, generations 1..{GENERATIONS} of 40 games, {} rounds):",
        threads(),
        rows.len()
    );
    println!("  median service {service:.3} s, median in-process {local:.3} s");
    println!(
        "  median efficiency {:.1} % (ratio of the medians {:.1} %)",
        median(rows.iter().map(|r| r.2).collect()),
        100.0 * local / service
    );
    println!(
        "  median coordinator CPU {:.3} ms a game",
        median(rows.iter().map(|r| r.3).collect())
    );
    println!(
        "  verification (trusted workers, 3 % spot checks): median {:.2} % of results played again, median time on/off {:.3}",
        median(costs.iter().map(|c| c.0).collect()),
        median(costs.iter().map(|c| c.1).collect())
    );
}
