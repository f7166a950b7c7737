//! The REST API against its OpenAPI document, by an established
//! property-based API tester: Schemathesis (`schemathesis run`, every
//! check, the stateful phase included) against a real coordinator.
//!
//! The coordinator first finishes a small run with a local worker, so that
//! champions, replays, games and charts exist; then it is restarted without
//! workers and with a token, so runs the tester creates stay at generation 0
//! and do not load the machine. The tester gets the token; the checks that
//! are off for an operation are in `tests/schemathesis.toml`, each with its
//! reason.
//!
//! Needs Schemathesis (`pip install schemathesis==4.32.5`; `.ci/run`
//! installs it into a virtual environment and sets `EVOCTF_SCHEMATHESIS`),
//! so it is ignored by a plain `cargo test`; run with `--ignored` without it,
//! it fails and says what is missing.

use e2e::*;
use std::process::Command;
use std::time::Duration;

const TOKEN: &str = "contract-token";

fn schemathesis() -> String {
    let bin = std::env::var("EVOCTF_SCHEMATHESIS").unwrap_or_else(|_| "schemathesis".into());
    match Command::new(&bin).arg("--version").output() {
        Ok(out) if out.status.success() => bin,
        _ => panic!(
            "this test needs Schemathesis: `pip install schemathesis==4.32.5`, then put \
             `schemathesis` on PATH or set EVOCTF_SCHEMATHESIS to it (tried {bin:?})"
        ),
    }
}

#[test]
#[ignore = "needs Schemathesis (pip); .ci/run installs it and runs this with --ignored"]
fn the_api_keeps_its_openapi_document() {
    let st = schemathesis();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("contract.db");
    let config = dir.path().join("small.toml");
    std::fs::write(
        &config,
        "name = \"small\"\npopulation = 4\ngenerations = 3\n",
    )
    .unwrap();
    let ports = Ports::new();
    {
        let mut c = start_coordinator(
            &db,
            &ports,
            &[
                "--run-config",
                config.to_str().unwrap(),
                "--local-workers",
                "1",
            ],
            &dir.path().join("first.log"),
        );
        wait_for(Duration::from_secs(120), || {
            json(ports.http, "/api/runs/1")["status"] == "finished"
        });
        wait_for(Duration::from_secs(60), || {
            http_get(ports.http, "/api/runs/1/replay").is_ok()
        });
        c.kill();
    }
    let log = dir.path().join("coordinator.log");
    let _c = start_coordinator(
        &db,
        &ports,
        &["--local-workers", "0", "--token", TOKEN],
        &log,
    );
    let addr = format!("127.0.0.1:{}", ports.http);
    // Two answers the tester would only stumble on: a finished run cannot
    // be paused (409), and a stored genome answers by its id.
    let (status, body) =
        http_with_token(&addr, "POST", "/api/runs/1/pause", None, Some(TOKEN)).unwrap();
    assert_eq!(status, 409, "{body}");
    let champion = http_get(ports.http, "/api/runs/1/champion").unwrap();
    let (status, body) =
        http_with_token(&addr, "POST", "/api/genomes", Some(&champion), Some(TOKEN)).unwrap();
    assert!(status == 201 || status == 200, "{status} {body}");
    let hash = serde_json::from_str::<serde_json::Value>(&body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();

    let out = Command::new(&st)
        .arg("--config-file")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/schemathesis.toml"))
        .args(["run", &format!("http://{addr}/api/openapi.json")])
        // Every check is on unless tests/schemathesis.toml turns it off for
        // an operation (`--checks all` would override that file).
        .arg("--generation-deterministic")
        .args(["-H", &format!("Authorization: Bearer {TOKEN}")])
        .env("EVOCTF_GENOME_HASH", &hash)
        .output()
        .expect("schemathesis runs");
    let report = String::from_utf8_lossy(&out.stdout);
    println!("{report}");
    assert!(
        out.status.success(),
        "schemathesis found failures (above); stderr:\n{}\ncoordinator log tail:\n{}",
        String::from_utf8_lossy(&out.stderr),
        std::fs::read_to_string(&log)
            .unwrap_or_default()
            .lines()
            .rev()
            .take(20)
            .collect::<Vec<_>>()
            .join("\n")
    );
}
