//! What the processes tell an operator: a worker's own `/metrics`
//! (`worker --metrics ADDR`) counts what it played, and both it and the
//! coordinator's `/metrics` are valid Prometheus text (`promtool check
//! metrics`, in CI).

use e2e::*;
use std::time::Duration;

const CONFIG: &str = r#"
name = "observed"
seed = 3
population = 6
generations = 4

[game]
max_ticks = 120
"#;

/// A finished run played by one worker process that serves its metrics:
/// (the coordinator's and the worker's texts, the coordinator's HTTP port;
/// the directory and the processes, kept alive).
struct Observed {
    coordinator: String,
    /// The coordinator's text while a second run is running (its per-run
    /// gauges are there), read after the others.
    coordinator_running: String,
    worker: String,
    _procs: (Proc, Proc),
    _dir: tempfile::TempDir,
}

fn observed() -> Observed {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    let c = start_coordinator(
        &dir.path().join("o.db"),
        &ports,
        &[
            "--run-config",
            config.to_str().unwrap(),
            "--local-workers",
            "0",
            "--trust-after",
            "0",
        ],
        &log,
    );
    let metrics_port = free_port();
    let w = start_worker(
        &ports,
        &[
            "--threads",
            "1",
            "--metrics",
            &format!("127.0.0.1:{metrics_port}"),
        ],
        &log,
    );
    wait_for(Duration::from_secs(240), || {
        generations_done(ports.http, 1) == Some(4)
    });
    // The worker counts a report when it sends it; a game it played as the
    // run finished (a replay, a check) may still be on its way: wait for
    // every game it played to be reported.
    let read = || {
        http_get(metrics_port, "/metrics").unwrap_or_else(|e| {
            panic!(
                "the worker serves no metrics ({e}); log:\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            )
        })
    };
    let played = |text: &str| -> f64 {
        ["red", "green", "draw"]
            .iter()
            .map(|w| {
                metric_in(
                    text,
                    &format!("evoctf_worker_games_total{{winner=\"{w}\"}}"),
                )
            })
            .sum()
    };
    let mut worker = read();
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while metric_in(&worker, "evoctf_worker_results_reported_total") < played(&worker)
        && std::time::Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(50));
        worker = read();
    }
    let coordinator = http_get(ports.http, "/metrics").unwrap();
    // A second, long run, read while it runs: its per-run gauges.
    let (status, body) = http(
        ports.http,
        "POST",
        "/api/runs",
        Some(
            r#"{"name": "long", "population": 4, "generations": 10000, "game": {"max_ticks": 50}}"#,
        ),
    )
    .unwrap();
    assert_eq!(status, 201, "{body}");
    wait_for(Duration::from_secs(120), || {
        generations_done(ports.http, 2).is_some_and(|g| g >= 1)
    });
    let coordinator_running = http_get(ports.http, "/metrics").unwrap();
    Observed {
        coordinator,
        coordinator_running,
        worker,
        _procs: (c, w),
        _dir: dir,
    }
}

#[test]
fn a_worker_counts_what_it_played() {
    let o = observed();
    let w = |name: &str| metric_in(&o.worker, name);
    let by_winner: f64 = ["red", "green", "draw"]
        .iter()
        .map(|winner| w(&format!("evoctf_worker_games_total{{winner=\"{winner}\"}}")))
        .sum();
    // The coordinator accepted every result from this worker, which played
    // each game it reported to the end (it is the only worker: no copy of
    // a game was lent, none was cancelled).
    let accepted = metric_in(
        &o.coordinator,
        r#"evoctf_results_total{outcome="accepted"}"#,
    );
    assert!(accepted > 0.0, "{}", o.coordinator);
    assert!(
        by_winner >= accepted,
        "played {by_winner}, accepted {accepted}"
    );
    assert_eq!(w("evoctf_worker_results_reported_total"), by_winner);
    assert_eq!(w("evoctf_worker_results_rejected_total"), 0.0);
    assert_eq!(w("evoctf_worker_game_seconds_count"), by_winner);
    assert!(w("evoctf_worker_game_seconds_sum") > 0.0);
    assert!(w("evoctf_worker_games_leased_total") >= by_winner);
    assert!(w("evoctf_worker_leases_total") >= 1.0);
    assert!(w("evoctf_worker_genomes_received_total") >= 6.0);
    assert_eq!(w("evoctf_worker_joins_total"), 1.0);
    assert_eq!(w("evoctf_worker_reconnects_total"), 0.0);
    assert_eq!(w("evoctf_worker_threads"), 1.0);
    assert!(
        o.worker.contains(&format!(
            "evoctf_worker_build_info{{version=\"{}\",protocol=\"{}\"}} 1",
            proto::RELEASE,
            proto::PROTOCOL
        )),
        "{}",
        o.worker
    );
}

#[test]
#[ignore = "needs promtool (Debian's prometheus); CI installs it and runs this with --ignored"]
fn the_metrics_pass_promtool() {
    use std::io::Write;
    let o = observed();
    assert!(
        o.coordinator_running
            .contains("evoctf_run_generations_done{run=\"2\"}"),
        "a running run's gauges: {}",
        o.coordinator_running
    );
    for (who, text) in [
        ("worker", &o.worker),
        ("coordinator", &o.coordinator),
        ("coordinator, a run running", &o.coordinator_running),
    ] {
        let mut check = std::process::Command::new("promtool")
            .args(["check", "metrics"])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("promtool runs (apt-get install prometheus)");
        check
            .stdin
            .take()
            .unwrap()
            .write_all(text.as_bytes())
            .unwrap();
        let out = check.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "the {who}'s metrics fail promtool:\n{}{}\n{text}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// The Grafana dashboard of the compose stack (deploy/grafana) names only
/// metrics the coordinator or a worker serves: every `evoctf_*` and
/// `process_*` name in its queries is a family of their texts (a
/// histogram's `_bucket`, `_sum` and `_count` its own).
#[test]
fn the_grafana_dashboard_names_only_metrics_there_are() {
    let o = observed();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/grafana/dashboards/evoctf.json");
    let dashboard: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap())
            .expect("the dashboard parses");
    let families = |text: &str| -> Vec<(String, String)> {
        text.lines()
            .filter_map(|l| l.strip_prefix("# TYPE "))
            .filter_map(|l| l.split_once(' '))
            .map(|(name, kind)| (name.to_string(), kind.to_string()))
            .collect()
    };
    let served: Vec<(String, String)> = [&o.coordinator, &o.worker]
        .into_iter()
        .flat_map(|t| families(t))
        .collect();
    let exists = |name: &str| {
        served.iter().any(|(family, kind)| {
            family == name
                || (kind == "histogram"
                    && ["_bucket", "_sum", "_count"]
                        .iter()
                        .any(|s| name.strip_suffix(s) == Some(family)))
        })
    };
    let mut named = std::collections::BTreeSet::new();
    for panel in dashboard["panels"].as_array().expect("panels") {
        for target in panel["targets"].as_array().expect("targets") {
            if target["datasource"]["type"] == "jaeger" {
                // The traces panel: a search of the coordinator's service.
                assert_eq!(target["service"], "evoctf-coordinator", "{target}");
                continue;
            }
            let expr = target["expr"].as_str().expect("a query");
            for word in expr.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
                if word.starts_with("evoctf_") || word.starts_with("process_") {
                    named.insert(word.to_string());
                }
            }
        }
    }
    assert!(named.len() >= 20, "the dashboard's metrics: {named:?}");
    let missing: Vec<&String> = named.iter().filter(|n| !exists(n)).collect();
    assert!(
        missing.is_empty(),
        "the dashboard names metrics no process serves: {missing:?}"
    );
}
