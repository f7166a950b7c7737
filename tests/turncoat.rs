//! A worker that turns bad after earning trust, through the whole service
//! (docs/RELIABILITY.md §3a, "The audit"): a real coordinator with no
//! local worker and the default verification (`--trust-after 10
//! --spot-check 0.03`, the audit), two honest workers and a turncoat (gRPC
//! clients of the test that play every game honestly; the turncoat flips
//! the winner of 5 % of its results after its first 30) in the issue's
//! run (P = 10, 15 generations, 300-tick games). Every trial must end with
//! the run exactly as in-process, the turncoat quarantined if it lied.
//! The 100 trials a size, and the cost, are `cargo bench -p e2e --bench
//! audit` (docs/RELIABILITY.md gives the figures).

#[path = "liar.rs"]
mod liar;

use liar::{reference_run, turncoat_run, turncoat_trial};

#[test]
fn a_turncoat_is_caught_before_the_run_ends_and_the_run_is_as_in_process() {
    let config = turncoat_run(15);
    let reference = reference_run(&config);
    let mut lied = 0;
    for seed in 1..=3 {
        let dir = tempfile::tempdir().unwrap();
        let trial = turncoat_trial(dir.path(), &config, &reference, seed, 0.05, &[]);
        eprintln!("trial {seed}: {trial:?}");
        assert!(trial.ok(), "trial {seed}: {trial:?}");
        if trial.told.lies > 0 {
            lied += 1;
        }
        // The run's audit was decided (once, or again after a rollback),
        // and the honest workers show the checks they passed once trusted.
        assert!(trial.audits >= 1.0, "{trial:?}");
        for w in trial.workers["items"].as_array().unwrap() {
            if w["name"] != "turncoat" {
                assert_eq!(w["trust"], "trusted", "{w}");
                assert!(w["checks_passed"].as_u64().unwrap_or(0) > 0, "{w}");
            }
        }
    }
    assert!(lied > 0, "the turncoat lied in none of the trials");
}
