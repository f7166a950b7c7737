//! `cargo bench -p e2e --bench audit`
//!
//! The audit (docs/RELIABILITY.md §3a, "The audit"), measured through the
//! whole service with release binaries.
//!
//! 1. Trials: a turncoat (honest for its first 30 results, then flipping
//!    the winner of a share of them) beside two honest workers, no local
//!    worker, default verification, in runs of P = 10 with 300-tick games,
//!    15 and 50 generations long; each trial compared with the run
//!    in-process. `EVOCTF_AUDIT_TRIALS` trials a size and share (default
//!    100), `EVOCTF_AUDIT_GENERATIONS` (default `15,50`) and
//!    `EVOCTF_AUDIT_SHARES` (default `0.05,0.01`).
//! 2. Cost: the paper's run (P = 20, `EVOCTF_AUDIT_PAPER_GENERATIONS`,
//!    default 500) with four honest external worker processes (one thread
//!    each, no local worker, trusted after 10 agreeing results), with the
//!    audit and without it (`--audit-share 0`: the flat 3 % alone), in
//!    alternating order: checks played as a share of the run's tournament
//!    games, and the time from the last generation's last result to the
//!    run's end as a share of the run. `EVOCTF_AUDIT_COST_ROUNDS` rounds
//!    (default 1; 0 skips the part), `EVOCTF_AUDIT_SKIP_TRIALS` skips part 1.

#[path = "liar.rs"]
mod liar;

use e2e::*;
use liar::{Trial, reference_run, turncoat_run, turncoat_trial};
use std::time::Duration;

fn env_list<T: std::str::FromStr>(name: &str, default: &str) -> Vec<T> {
    std::env::var(name)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .filter_map(|v| v.trim().parse().ok())
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn trials() {
    let n: u64 = env_list("EVOCTF_AUDIT_TRIALS", "100")[0];
    println!(
        "trials: a turncoat honest for 30 results, then flipping a share; two honest workers; P = 10, 300-tick games"
    );
    println!(
        "generations  share  trials  lied  caught  identical  ok    checks/games  rollbacks  s/trial (median)"
    );
    for generations in env_list::<u32>("EVOCTF_AUDIT_GENERATIONS", "15,50") {
        let config = turncoat_run(generations);
        let reference = reference_run(&config);
        for share in env_list::<f64>("EVOCTF_AUDIT_SHARES", "0.05,0.01") {
            let mut done: Vec<Trial> = Vec::new();
            for seed in 0..n {
                let dir = tempfile::tempdir().expect("temp dir");
                let t = turncoat_trial(dir.path(), &config, &reference, 1000 + seed, share, &[]);
                if !t.ok() {
                    eprintln!("trial {seed} ({generations} generations, share {share}): {t:?}");
                }
                done.push(t);
            }
            let lied = done.iter().filter(|t| t.told.lies > 0).count();
            let caught = done
                .iter()
                .filter(|t| t.told.lies > 0 && t.told.quarantined)
                .count();
            let identical = done.iter().filter(|t| t.difference.is_none()).count();
            let ok = done.iter().filter(|t| t.ok()).count();
            let checks: f64 = done.iter().map(|t| t.check_plays).sum();
            let games: f64 = done.iter().map(|t| t.games).sum();
            let rollbacks: f64 = done.iter().map(|t| t.rollbacks).sum();
            println!(
                "{generations:>11}  {share:>5}  {n:>6}  {lied:>4}  {caught:>6}  {identical:>9}  {ok:>4}  {:>11.1} %  {rollbacks:>9}  {:>6.1}",
                100.0 * checks / games.max(1.0),
                median(done.iter().map(|t| t.seconds).collect())
            );
        }
    }
}

/// What one paper run with four external workers measured.
struct Cost {
    check_plays: f64,
    games: f64,
    /// From the run's creation to its end, and from the last generation's
    /// last result to its end (seconds).
    run: f64,
    tail: f64,
    audits: f64,
}

fn paper_run(audit: bool, generations: u32) -> Cost {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = dir.path().join("paper.toml");
    std::fs::write(
        &config,
        format!(
            "name = \"paper\"\nseed = 1\npopulation = 20\ngenerations = {generations}\n[game]\nengine = 1\n"
        ),
    )
    .expect("write config");
    let ports = Ports::new();
    let log = dir.path().join("coordinator.log");
    let mut args = vec![
        "--run-config",
        config.to_str().unwrap_or_default(),
        "--local-workers",
        "0",
    ];
    if !audit {
        args.extend(["--audit-share", "0"]);
    }
    let _coordinator = start_coordinator(&dir.path().join("paper.db"), &ports, &args, &log);
    let _workers: Vec<Proc> = (0..4)
        .map(|i| {
            start_worker(
                &ports,
                &["--threads", "1", "--name", &format!("honest-{i}")],
                &log,
            )
        })
        .collect();
    wait_for(Duration::from_secs(3600), || run_finished(ports.http, 1));
    let run = json(ports.http, "/api/runs/1");
    let stamps = items(ports.http, "/api/runs/1/generations");
    let last = generations - 1;
    let end = seconds_of_day(&stamps[last as usize]["finished_at"]);
    let games = items(ports.http, &format!("/api/runs/1/games?generation={last}"));
    let last_result = games
        .iter()
        .map(|g| {
            let id = g["id"].as_i64().unwrap_or_default();
            seconds_of_day(&json(ports.http, &format!("/api/games/{id}"))["finished_at"])
        })
        .fold(f64::MIN, f64::max);
    let day = |s: f64| if s < 0.0 { s + 86_400.0 } else { s };
    Cost {
        check_plays: metric(ports.http, "evoctf_check_plays_total"),
        games: metric(ports.http, r#"evoctf_results_total{outcome="accepted"}"#),
        run: day(end - seconds_of_day(&run["created_at"])),
        tail: day(end - last_result),
        audits: metric(ports.http, "evoctf_audits_total"),
    }
}

fn cost() {
    let rounds: usize = env_list("EVOCTF_AUDIT_COST_ROUNDS", "1")[0];
    if rounds == 0 {
        return;
    }
    let generations: u32 = env_list("EVOCTF_AUDIT_PAPER_GENERATIONS", "500")[0];
    println!(
        "cost: the paper's run ({generations} generations, P = 20), four honest external workers of one thread, no local worker"
    );
    println!("round  audit  checks/games  run s  tail s  tail/run  audits");
    for round in 0..rounds {
        let order = if round % 2 == 0 {
            [true, false]
        } else {
            [false, true]
        };
        for audit in order {
            let c = paper_run(audit, generations);
            println!(
                "{round:>5}  {:>5}  {:>10.2} %  {:>5.1}  {:>6.2}  {:>6.2} %  {:>6}",
                if audit { "on" } else { "off" },
                100.0 * c.check_plays / c.games.max(1.0),
                c.run,
                c.tail,
                100.0 * c.tail / c.run.max(1e-9),
                c.audits
            );
        }
    }
}

fn main() {
    // `cargo bench` passes --bench; no other arguments are used.
    use_release();
    if std::env::var_os("EVOCTF_AUDIT_SKIP_TRIALS").is_none() {
        trials();
    }
    cost();
}
