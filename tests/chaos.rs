//! Every fault in one run: the coordinator SIGKILLed at 20 seeded random
//! moments and restarted, workers SIGKILLed and replaced three times, one
//! worker SIGSTOPped past its lease and SIGCONTed later. The run must end
//! with exactly the generations and champion of the same run in-process.
//!
//! The seed is printed; `EVOCTF_CHAOS_SEED=SEED` replays a schedule.

use e2e::*;
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
name = "chaos"
seed = 31
population = 6
generations = 200

[game]
max_ticks = 150

[absolute_fitness]
every = 50
games = 4
"#;

const KILLS: u32 = 20;
const LIMIT: Duration = Duration::from_secs(600);

fn signal(p: &Proc, sig: &str) {
    let ok = std::process::Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(p.child.id().to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} {}", p.child.id());
}

#[test]
fn twenty_coordinator_kills_worker_kills_and_a_stopped_worker_change_nothing() {
    let seed: u64 = match std::env::var("EVOCTF_CHAOS_SEED") {
        Ok(s) => s.parse().expect("EVOCTF_CHAOS_SEED is a number"),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64,
    };
    eprintln!("chaos seed: {seed} (replay with EVOCTF_CHAOS_SEED={seed})");
    let mut rng = seed;

    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("chaos.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let config = config.display().to_string();
    let db = dir.path().join("chaos.db");
    let ports = Ports::new();
    let log = dir.path().join("chaos.log");
    let common = ["--local-workers", "0", "--lease-seconds", "2"];
    let mut args = vec!["--run-config", config.as_str()];
    args.extend_from_slice(&common);
    let mut coordinator = start_coordinator(&db, &ports, &args, &log);
    let worker = |i: u32| {
        start_worker(
            &ports,
            &["--threads", "1", "--name", &format!("chaos-{i}")],
            &log,
        )
    };
    let mut workers: Vec<Proc> = (0..3).map(worker).collect();
    let mut next_worker = 3;
    let (mut worker_kills, mut stops) = (0, 0);
    let started = Instant::now();
    let generations = 200u64;
    for kill in 1..=KILLS {
        // Kill k lands after generation 8k, plus up to 0.6 s: spread over
        // the run, and always before its end.
        let after = 8 * u64::from(kill);
        wait_for(LIMIT, || {
            generations_done(ports.http, 1).is_some_and(|g| g >= after)
        });
        std::thread::sleep(Duration::from_millis(splitmix(&mut rng) % 600));
        if kill == 7 {
            // A worker stops past its lease (2 s), within one coordinator's
            // life, and comes back. Its games are taken over meanwhile (as
            // copies lent to idle workers, or when its leases run out), so
            // what it reports then is stale: deduplicated or refused. The
            // run's result below shows nothing was counted twice.
            let before = http_get(ports.http, "/metrics").unwrap_or_default();
            signal(&workers[1], "STOP");
            std::thread::sleep(Duration::from_secs(4));
            signal(&workers[1], "CONT");
            stops += 1;
            std::thread::sleep(Duration::from_secs(1));
            let after = http_get(ports.http, "/metrics").unwrap_or_default();
            for name in [
                "evoctf_leases_expired_total",
                r#"evoctf_results_total{outcome="duplicate"}"#,
                r#"evoctf_results_total{outcome="rejected"}"#,
            ] {
                eprintln!(
                    "while a worker was stopped: {name} +{}",
                    metric_in(&after, name) - metric_in(&before, name)
                );
            }
        }
        coordinator.kill(); // SIGKILL
        // The kill must land mid-run, or this test proves nothing.
        let finished = std::fs::read_to_string(&log)
            .unwrap_or_default()
            .contains("run finished");
        assert!(
            !finished,
            "the run finished before kill {kill}; make it longer"
        );
        if kill % 6 == 0 {
            // A worker dies with its leases; a new one takes its place.
            let victim = (splitmix(&mut rng) % 3) as usize;
            workers[victim].kill();
            workers[victim] = worker(next_worker);
            next_worker += 1;
            worker_kills += 1;
        }
        std::thread::sleep(Duration::from_millis(splitmix(&mut rng) % 300));
        let mut args = vec!["--no-default-run"];
        args.extend_from_slice(&common);
        coordinator = start_coordinator(&db, &ports, &args, &log);
    }
    wait_for(LIMIT, || {
        http_get(ports.http, "/api/runs/1")
            .ok()
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v["status"] == "finished")
    });
    let elapsed = started.elapsed();

    assert_same_as_in_process(ports.http, 1, CONFIG);
    // Nothing lost, nothing counted twice: every game of every generation
    // has one result, and no two results for a game disagreed.
    let mut missing = 0;
    for g in 0..generations {
        let games = items(ports.http, &format!("/api/runs/1/games?generation={g}"));
        missing += games.iter().filter(|game| game["result"].is_null()).count();
    }
    assert_eq!(missing, 0, "games without a result");
    let metrics = http_get(ports.http, "/metrics").unwrap();
    assert_eq!(
        metric_in(&metrics, r#"evoctf_results_total{outcome="disagreed"}"#),
        0.0,
        "determinism violations"
    );
    eprintln!(
        "chaos: {KILLS} coordinator kills, {worker_kills} worker kills, {stops} stopped worker; \
         {generations} generations identical to in-process; results lost: {missing}; {:.0} s",
        elapsed.as_secs_f64()
    );
}
