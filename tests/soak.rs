//! The long soak (docs/RELIABILITY.md §2a): a run of 20,000 generations
//! (P = 20, games of 20 ticks) through the service, release build, one of
//! its two workers killed and replaced every minute, 50 requests a second
//! against the run's pages and JSON. Prints the curves of coordinator and
//! worker RSS, file descriptors, database bytes a generation and request
//! latency by tenths of the run.
//!
//! `cargo bench -p e2e --bench soak`; `EVOCTF_SOAK_GENERATIONS`,
//! `EVOCTF_SOAK_CHURN_SECONDS` and `EVOCTF_SOAK_RATE` override 20,000, 60
//! and 50. The short version (2,000 generations, debug build, asserting
//! what does not depend on the machine's speed) is
//! `tests/faults.rs::a_short_soak_keeps_memory_descriptors_and_growth_flat`.

use e2e::*;
use std::time::Duration;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    use_release();
    let soak = Soak {
        generations: env_or("EVOCTF_SOAK_GENERATIONS", 20_000),
        population: 20,
        max_ticks: 20,
        churn: Duration::from_secs(env_or("EVOCTF_SOAK_CHURN_SECONDS", 60)),
        rate: env_or("EVOCTF_SOAK_RATE", 50),
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let started = std::time::Instant::now();
    let report = e2e::soak(&soak, dir.path());
    println!(
        "soak: {} generations (P = {}, {} ticks), {} worker kills, {} requests ({} failed), {:.0} s",
        soak.generations,
        soak.population,
        soak.max_ticks,
        report.worker_kills,
        report.requests.len(),
        report.failed.len(),
        started.elapsed().as_secs_f64()
    );
    for f in report.failed.iter().take(5) {
        println!("  failed: {f}");
    }
    print!("{}", report.table(10, soak.generations));
}
