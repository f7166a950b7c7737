//! Result verification end to end: a real coordinator, an honest worker,
//! and workers that lie (a gRPC client of this test: it plays every game
//! honestly, then reports a false winner when its policy says so). Each run
//! must end with exactly the generations and champion of the same run
//! in-process (`evolution::Run`), and each liar that lied must end
//! quarantined.

#[path = "liar.rs"]
mod liar;

use e2e::*;
use liar::{Policy, Told, liar_on};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

/// The liars' run (`liar::RUN`).
const CONFIG: &str = liar::RUN;

/// Runs CONFIG through a coordinator (with `extra` arguments) beside the
/// given liars (each speaking its protocol: 3, the unary calls of the
/// release before's worker, or 4, this release's one stream), and checks
/// that it ends as in-process. Returns what each liar did, the
/// coordinator's port, and the coordinator (still running).
fn run_with_liars(
    dir: &Path,
    extra: &[&str],
    liars: &[(&str, Policy, u32)],
) -> (Vec<Told>, Ports, Proc) {
    let config = dir.join("liars.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let ports = Ports::new();
    let log = dir.join("coordinator.log");
    let mut args = vec!["--run-config", config.to_str().unwrap()];
    args.extend_from_slice(extra);
    let coordinator = start_coordinator(&dir.join("run.db"), &ports, &args, &log);
    let stop = Arc::new(AtomicBool::new(false));
    let rt = tokio::runtime::Runtime::new().unwrap();
    let handles: Vec<_> = liars
        .iter()
        .map(|(name, policy, protocol)| {
            rt.spawn(liar_on(
                *protocol,
                ports.grpc_url(),
                name.to_string(),
                *policy,
                stop.clone(),
            ))
        })
        .collect();
    let finished = || run_finished(ports.http, 1);
    // Finished, with no check left that could still send it back.
    wait_for_or(
        LIMIT,
        || finished() && metric(ports.http, "evoctf_checks_pending") == 0.0,
        || {
            let get = |path: &str| http_get(ports.http, path).unwrap_or_else(|e| e.to_string());
            let metrics: String = get("/metrics")
                .lines()
                .filter(|l| !l.starts_with('#'))
                .collect::<Vec<_>>()
                .join("\n");
            let run = get("/api/runs/1");
            let done = serde_json::from_str::<serde_json::Value>(&run)
                .ok()
                .and_then(|v| v["generations_done"].as_u64())
                .unwrap_or(0);
            format!(
                "run: {run}\nits current generation's games: {}\nworkers: {}\nmetrics:\n{metrics}\nthe coordinator's log ends:\n{}",
                get(&format!("/api/runs/1/games?generation={done}&limit=100")),
                get("/api/workers"),
                log_tail(&log, 60)
            )
        },
    );
    stop.store(true, Ordering::Relaxed);
    let told: Vec<Told> = handles
        .into_iter()
        .map(|h| rt.block_on(h).unwrap())
        .collect();
    eprintln!("the liars did: {told:?}");
    let said = std::fs::read_to_string(&log).unwrap_or_default();
    eprintln!(
        "{}",
        said.lines()
            .filter(|l| l.contains("quarantin") || l.contains("rolled back"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert_same_as_in_process(ports.http, 1, CONFIG);
    (told, ports, coordinator)
}

fn trust_of(port: u16, name: &str) -> String {
    let workers = json(port, "/api/workers");
    workers["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["name"] == name)
        .map(|w| w["trust"].as_str().unwrap_or("").to_string())
        .unwrap_or_else(|| panic!("no worker {name}: {workers}"))
}

/// Each case runs twice: its liars speak protocol 3 (`protocol_3`), then
/// protocol 4 (`protocol_4`).
macro_rules! on_both_protocols {
    ($($case:ident),* $(,)?) => {$(
        mod $case {
            #[test]
            fn protocol_3() {
                super::$case(3)
            }
            #[test]
            fn protocol_4() {
                super::$case(4)
            }
        }
    )*};
}

on_both_protocols!(
    a_liar_from_its_first_result_is_quarantined_and_changes_nothing,
    a_worker_that_turns_bad_after_a_hundred_honest_results_is_rolled_back,
    a_worker_that_lies_on_five_per_cent_is_caught_at_its_first_lie,
    two_colluding_liars_against_one_honest_worker_are_both_quarantined,
);

/// A liar from its first result never counts: every result of an untrusted
/// worker waits for the local worker's, which decides.
fn a_liar_from_its_first_result_is_quarantined_and_changes_nothing(protocol: u32) {
    let dir = tempfile::tempdir().unwrap();
    let (told, ports, mut coordinator) = run_with_liars(
        dir.path(),
        &["--local-workers", "1"],
        &[("liar", Policy::Always, protocol)],
    );
    assert!(told[0].lies > 0 && told[0].quarantined, "{told:?}");
    assert!(told[0].refusal.contains("quarantined"), "{told:?}");
    assert_eq!(trust_of(ports.http, "liar"), "quarantined");
    assert_eq!(metric(ports.http, "evoctf_workers_quarantined_total"), 1.0);
    assert_eq!(
        metric(ports.http, "evoctf_rollbacks_total"),
        0.0,
        "nothing of it counted"
    );
    // It cannot come back under its name, also after a restart.
    let rt = tokio::runtime::Runtime::new().unwrap();
    let rejoin = || {
        rt.block_on(liar_on(
            protocol,
            ports.grpc_url(),
            "liar".into(),
            Policy::Always,
            Arc::new(AtomicBool::new(false)),
        ))
    };
    let again = rejoin();
    assert!(again.quarantined && again.reported == 0, "{again:?}");
    coordinator.kill();
    let _c = start_coordinator(
        &dir.path().join("run.db"),
        &ports,
        &["--no-default-run", "--local-workers", "0"],
        &dir.path().join("coordinator.log"),
    );
    let again = rejoin();
    assert!(again.quarantined && again.reported == 0, "{again:?}");
    assert!(again.refusal.contains("quarantined"), "{again:?}");
}

/// A worker that is honest for a hundred results earns trust, then lies:
/// a spot check catches it, everything that rested on its word is
/// discarded, the run goes back and ends as if it had never been there.
fn a_worker_that_turns_bad_after_a_hundred_honest_results_is_rolled_back(protocol: u32) {
    let dir = tempfile::tempdir().unwrap();
    let (told, ports, _c) = run_with_liars(
        dir.path(),
        &[
            "--local-workers",
            "1",
            "--trust-after",
            "10",
            "--spot-check",
            "0.5",
        ],
        &[("turncoat", Policy::After(100), protocol)],
    );
    assert!(told[0].reported > 100, "it played long enough: {told:?}");
    assert!(told[0].lies > 0 && told[0].quarantined, "{told:?}");
    assert_eq!(trust_of(ports.http, "turncoat"), "quarantined");
    let rollbacks = json(ports.http, "/api/runs/1/rollbacks");
    let rollbacks = rollbacks.as_array().unwrap();
    assert!(
        !rollbacks.is_empty() && metric(ports.http, "evoctf_rollbacks_total") >= 1.0,
        "its trusted results had fed closed generations: {rollbacks:?}"
    );
    assert!(
        rollbacks[0]["to_generation"].as_u64() < rollbacks[0]["from_generation"].as_u64()
            && rollbacks[0]["reason"]
                .as_str()
                .unwrap()
                .contains("disagreed"),
        "{rollbacks:?}"
    );
    // The run page says so.
    let page = http_get(ports.http, "/runs/1").unwrap();
    assert!(page.contains("Rollbacks"), "{page}");
}

/// A worker that lies on one result in twenty, and is never trusted
/// (`--trust-after` beyond the run): each of its results waits for another
/// worker's, so its first lie is its last.
fn a_worker_that_lies_on_five_per_cent_is_caught_at_its_first_lie(protocol: u32) {
    let dir = tempfile::tempdir().unwrap();
    let (told, ports, _c) = run_with_liars(
        dir.path(),
        &["--local-workers", "1", "--trust-after", "100000"],
        &[("sometimes", Policy::Share(0.05, 7), protocol)],
    );
    if told[0].lies > 0 {
        assert!(told[0].quarantined, "{told:?}");
        assert_eq!(trust_of(ports.http, "sometimes"), "quarantined");
    } else {
        assert_eq!(trust_of(ports.http, "sometimes"), "untrusted");
    }
    assert_eq!(metric(ports.http, "evoctf_rollbacks_total"), 0.0);
}

/// Two liars that tell the same lie, beside one honest (local) worker: a
/// result of an untrusted worker is checked by a worker of the best rank
/// live, and a local worker's word decides, so the two never vouch for each
/// other. (Without a local or trusted worker they could: see
/// docs/RELIABILITY.md.) On protocol 4, trudy speaks protocol 3: workers
/// of both releases on one coordinator.
fn two_colluding_liars_against_one_honest_worker_are_both_quarantined(protocol: u32) {
    let dir = tempfile::tempdir().unwrap();
    let (told, ports, _c) = run_with_liars(
        dir.path(),
        &["--local-workers", "1"],
        &[
            ("mallory", Policy::Always, protocol),
            ("trudy", Policy::Always, 3),
        ],
    );
    for (t, name) in told.iter().zip(["mallory", "trudy"]) {
        assert!(t.lies > 0 && t.quarantined, "{name}: {told:?}");
        assert_eq!(trust_of(ports.http, name), "quarantined");
    }
    assert_eq!(metric(ports.http, "evoctf_workers_quarantined_total"), 2.0);
}
