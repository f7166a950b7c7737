//! Workers with their own identity, end to end: a credential issued over
//! REST, a worker that joins with it under its name, a pool whose members
//! are numbered, a revocation from the command line on the running
//! coordinator's file that cuts the worker off within a second or two, a
//! restart that keeps what was issued and what was revoked, a rotation
//! that refuses the old token.

use e2e::*;
use std::time::{Duration, Instant};

const TOKEN: &str = "operator-s3cret";

const CONFIG: &str = r#"
name = "identities"
seed = 9
population = 6
generations = 100000
replays = false

[game]
max_ticks = 60

[absolute_fitness]
every = 0
"#;

/// The names of the workers the coordinator lists that played a game.
fn names_that_played(http: u16) -> Vec<String> {
    let mut names: Vec<String> = json(http, "/api/workers")["items"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .filter(|w| w["games"].as_i64().unwrap_or(0) > 0)
        .filter_map(|w| w["name"].as_str().map(str::to_string))
        .collect();
    names.sort();
    names.dedup();
    names
}

/// Waits until `worker` exits; returns its code.
fn exits(worker: &mut Proc, limit: Duration, what: &str) -> Option<i32> {
    let start = Instant::now();
    loop {
        if let Ok(Some(status)) = worker.child.try_wait() {
            return status.code();
        }
        assert!(
            start.elapsed() < limit,
            "{what}: still running after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn issue(addr: &str, body: &str, token: Option<&str>) -> (u16, serde_json::Value) {
    let (status, body) = http_with_token(addr, "POST", "/api/workers", Some(body), token).unwrap();
    (status, serde_json::from_str(&body).unwrap_or_default())
}

#[test]
fn a_worker_joins_with_its_credential_and_is_cut_off_when_it_is_revoked() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let db = dir.path().join("id.db");
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    let args = [
        "--no-default-run",
        "--run-config",
        config.to_str().unwrap(),
        "--local-workers",
        "0",
        "--trust-after",
        "0",
        "--token",
        TOKEN,
    ];
    let mut coordinator = start_coordinator(&db, &ports, &args, &log);
    let addr = format!("127.0.0.1:{}", ports.http);
    // Issued with the operator's token only, a name once, a name that is one.
    let (status, rack) = issue(&addr, r#"{"name": "rack-1"}"#, Some(TOKEN));
    assert_eq!(status, 201, "{rack}");
    let rack_token = rack["token"].as_str().unwrap().to_string();
    assert_eq!(rack_token.len(), 64);
    assert_eq!(issue(&addr, r#"{"name": "rack-2"}"#, None).0, 401);
    let (status, again) = issue(&addr, r#"{"name": "rack-1"}"#, Some(TOKEN));
    assert_eq!(status, 409, "{again}");
    for bad in [
        r#"{"name": ""}"#,
        r#"{"name": "a/b"}"#,
        r#"{"name": "x\ny"}"#,
        r#"{"nom": "x"}"#,
    ] {
        let (status, e) = issue(&addr, bad, Some(TOKEN));
        assert_eq!(status, 400, "{bad}: {e}");
    }
    let (status, pool) = issue(&addr, r#"{"name": "k8s", "pool": true}"#, Some(TOKEN));
    assert_eq!(status, 201, "{pool}");
    let pool_token = pool["token"].as_str().unwrap().to_string();
    // Listed, never with a token.
    let listed = json(ports.http, "/api/workers/credentials");
    let names: Vec<&str> = listed
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["k8s", "rack-1"]);
    assert!(!listed.to_string().contains(&rack_token), "{listed}");
    assert!(!listed.to_string().contains("token"), "{listed}");
    // A worker joins under its credential's name, whatever it calls
    // itself; a pool's members are numbered.
    let wlog = dir.path().join("workers.log");
    let mut rack_worker = start_worker(
        &ports,
        &["--threads", "1", "--token", &rack_token, "--name", "host-a"],
        &wlog,
    );
    let _members: Vec<Proc> = (0..2)
        .map(|_| start_worker(&ports, &["--threads", "1", "--token", &pool_token], &wlog))
        .collect();
    wait_for(Duration::from_secs(60), || {
        names_that_played(ports.http) == ["k8s/1", "k8s/2", "rack-1"]
    });
    // Revoked on the file, from the command line, while the coordinator
    // runs: the worker is refused at its next call and stops.
    let out = std::process::Command::new(bin_dir().join("coordinator"))
        .args(["workers", "revoke", "rack-1", "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let revoked_at = Instant::now();
    let code = exits(
        &mut rack_worker,
        Duration::from_secs(15),
        "the revoked worker",
    );
    eprintln!(
        "the revoked worker stopped {:.1} s after the revocation (exit {code:?})",
        revoked_at.elapsed().as_secs_f64()
    );
    assert_ne!(code, Some(0));
    let wtext = std::fs::read_to_string(&wlog).unwrap_or_default();
    assert!(wtext.contains("refused this worker"), "{wtext}");
    // The run goes on with the pool's members.
    let done = generations_done(ports.http, 1).unwrap_or(0);
    wait_for(Duration::from_secs(60), || {
        generations_done(ports.http, 1).unwrap_or(0) > done + 1
    });
    // A restart keeps what was issued and what was revoked.
    coordinator.kill();
    let _coordinator = start_coordinator(&db, &ports, &args, &log);
    let listed = json(ports.http, "/api/workers/credentials");
    assert_eq!(listed.as_array().unwrap().len(), 1, "{listed}");
    let mut again = start_worker(&ports, &["--threads", "1", "--token", &rack_token], &wlog);
    assert_ne!(
        exits(
            &mut again,
            Duration::from_secs(15),
            "a worker with a revoked token"
        ),
        Some(0)
    );
    // Rotated: the old token is refused from now on, the new one joins.
    let (status, body) =
        http_with_token(&addr, "POST", "/api/workers/k8s/rotate", None, Some(TOKEN)).unwrap();
    assert_eq!(status, 200, "{body}");
    let rotated: serde_json::Value = serde_json::from_str(&body).unwrap();
    let new_token = rotated["token"].as_str().unwrap();
    assert_ne!(new_token, pool_token);
    let mut old = start_worker(&ports, &["--threads", "1", "--token", &pool_token], &wlog);
    assert_ne!(
        exits(
            &mut old,
            Duration::from_secs(15),
            "a worker with the old token"
        ),
        Some(0)
    );
    let _new = start_worker(&ports, &["--threads", "1", "--token", new_token], &wlog);
    let before = json(ports.http, "/api/workers")["items"]
        .as_array()
        .map_or(0, |w| w.len());
    wait_for(Duration::from_secs(60), || {
        json(ports.http, "/api/workers")["items"]
            .as_array()
            .is_some_and(|w| w.len() > before)
    });
    // Revoked over REST: gone, and a second revocation finds nothing.
    let (status, _) =
        http_with_token(&addr, "DELETE", "/api/workers/k8s", None, Some(TOKEN)).unwrap();
    assert_eq!(status, 200);
    let (status, _) =
        http_with_token(&addr, "DELETE", "/api/workers/k8s", None, Some(TOKEN)).unwrap();
    assert_eq!(status, 404);
}

/// The trust of `name`'s workers of this coordinator process (those it
/// knows: a null trust is a worker of an earlier process).
fn trust_of(http: u16, name: &str) -> Vec<String> {
    json(http, "/api/workers")["items"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .filter(|w| w["name"] == name)
        .filter_map(|w| w["trust"].as_str().map(str::to_string))
        .collect()
}

#[test]
fn trust_a_credential_earned_is_kept_across_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let db = dir.path().join("trust.db");
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    let args = |trust_after: &'static str| {
        vec![
            "--no-default-run".to_string(),
            "--run-config".into(),
            config.to_str().unwrap().into(),
            "--local-workers".into(),
            "0".into(),
            "--trust-after".into(),
            trust_after.into(),
            "--token".into(),
            TOKEN.into(),
        ]
    };
    let first = args("2");
    let first: Vec<&str> = first.iter().map(String::as_str).collect();
    let mut coordinator = start_coordinator(&db, &ports, &first, &log);
    let addr = format!("127.0.0.1:{}", ports.http);
    let tokens: Vec<String> = ["a", "b"]
        .iter()
        .map(|name| {
            let (status, v) = issue(&addr, &format!(r#"{{"name": "{name}"}}"#), Some(TOKEN));
            assert_eq!(status, 201, "{v}");
            v["token"].as_str().unwrap().to_string()
        })
        .collect();
    let wlog = dir.path().join("workers.log");
    let _workers: Vec<Proc> = tokens
        .iter()
        .map(|t| start_worker(&ports, &["--threads", "1", "--token", t], &wlog))
        .collect();
    // Untrusted at first; two agreeing results each and both are trusted.
    wait_for(Duration::from_secs(120), || {
        trust_of(ports.http, "a") == ["trusted"] && trust_of(ports.http, "b") == ["trusted"]
    });
    // The list says with which credential each joined, and how often
    // another worker agreed with it.
    for name in ["a", "b"] {
        let listed = json(ports.http, "/api/workers");
        let w = listed["items"]
            .as_array()
            .unwrap()
            .iter()
            .find(|w| w["name"] == name && w["trust"] == "trusted")
            .cloned()
            .unwrap_or_default();
        assert_eq!(w["credential"], name, "{listed}");
        assert!(w["agreed"].as_u64().unwrap_or(0) >= 2, "{listed}");
    }
    // After a restart that would trust nobody before a thousand agreeing
    // results, they join trusted: the trust they earned was kept.
    coordinator.kill();
    let second = args("1000");
    let second: Vec<&str> = second.iter().map(String::as_str).collect();
    let _coordinator = start_coordinator(&db, &ports, &second, &log);
    wait_for(Duration::from_secs(60), || {
        !trust_of(ports.http, "a").is_empty() && !trust_of(ports.http, "b").is_empty()
    });
    assert_eq!(trust_of(ports.http, "a"), ["trusted"]);
    assert_eq!(trust_of(ports.http, "b"), ["trusted"]);
    // Revoked, a credential's trust goes with it: issued again under the
    // same name, it starts untrusted.
    let (status, _) =
        http_with_token(&addr, "DELETE", "/api/workers/a", None, Some(TOKEN)).unwrap();
    assert_eq!(status, 200);
    let (status, v) = issue(&addr, r#"{"name": "a"}"#, Some(TOKEN));
    assert_eq!(status, 201, "{v}");
    let _again = start_worker(
        &ports,
        &["--threads", "1", "--token", v["token"].as_str().unwrap()],
        &wlog,
    );
    wait_for(Duration::from_secs(60), || {
        trust_of(ports.http, "a").contains(&"untrusted".to_string())
    });
}

/// `coordinator workers` on a database file that does not exist is
/// refused, naming the file (a credential in a new database would be
/// refused by the coordinator meant), and makes no file; `workers add
/// --create` makes one.
#[test]
fn the_workers_command_refuses_a_database_that_does_not_exist() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("typo.db");
    let run = |args: &[&str]| {
        std::process::Command::new(bin_dir().join("coordinator"))
            .args(args)
            .arg("--db")
            .arg(&db)
            .output()
            .unwrap()
    };
    for args in [
        &["workers", "add", "rack-1"][..],
        &["workers", "list"],
        &["workers", "revoke", "rack-1"],
        &["workers", "clear", "rack-1"],
    ] {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}: {err}");
        assert!(
            err.contains("typo.db") && err.contains("does not exist") && err.contains("--create"),
            "{args:?}: {err}"
        );
        assert!(!db.exists(), "{args:?} made the file");
    }
    let out = run(&["workers", "add", "rack-1", "--create"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !String::from_utf8_lossy(&out.stdout).trim().is_empty(),
        "a token"
    );
    let out = run(&["workers", "list"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("rack-1\t"));
}

/// Reads made private (`--private-reads`, as beyond loopback): nothing but
/// `/healthz` answers without a token. A reader issued with `coordinator
/// readers add` on the running coordinator's file reads within a second or
/// two and changes nothing; revoked, it reads nothing; the scrape token
/// reads `/metrics` only. `coordinator readers` refuses a database file
/// that does not exist.
#[test]
fn a_reader_issued_on_the_file_reads_and_is_refused_once_revoked() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("reads.db");
    let ports = Ports::new();
    let _c = start_coordinator(
        &db,
        &ports,
        &[
            "--private-reads",
            "--token",
            TOKEN,
            "--scrape-token",
            "scraper-s3cret",
            "--no-default-run",
            "--local-workers",
            "0",
        ],
        &dir.path().join("coordinator.log"),
    );
    let addr = format!("127.0.0.1:{}", ports.http);
    let get = |path: &str, token: Option<&str>| {
        http_with_token(&addr, "GET", path, None, token).unwrap().0
    };
    assert_eq!(get("/healthz", None), 200);
    for path in ["/api/runs", "/metrics", "/", "/api/workers/credentials"] {
        assert_eq!(get(path, None), 401, "{path}");
        assert_eq!(get(path, Some(TOKEN)), 200, "{path}");
    }
    assert_eq!(get("/metrics", Some("scraper-s3cret")), 200);
    assert_eq!(get("/api/runs", Some("scraper-s3cret")), 403);
    let readers = |args: &[&str]| {
        let out = std::process::Command::new(bin_dir().join("coordinator"))
            .arg("readers")
            .args(args)
            .arg("--db")
            .arg(&db)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "readers {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    let token = readers(&["add", "lab"]);
    assert_eq!(token.len(), 64, "{token}");
    assert!(readers(&["list"]).starts_with("lab\t"));
    let noticed = Instant::now();
    while get("/api/runs", Some(&token)) != 200 {
        assert!(
            noticed.elapsed() < Duration::from_secs(10),
            "the running coordinator never noticed the reader"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!(
        "a reader issued on the file read after {:?}",
        noticed.elapsed()
    );
    assert_eq!(get("/metrics", Some(&token)), 200);
    let (status, body) = http_with_token(
        &addr,
        "POST",
        "/api/runs",
        Some(r#"{"population": 4, "generations": 1}"#),
        Some(&token),
    )
    .unwrap();
    assert_eq!(status, 403, "a reader changes nothing: {body}");
    readers(&["revoke", "lab"]);
    let revoked = Instant::now();
    while get("/api/runs", Some(&token)) != 401 {
        assert!(
            revoked.elapsed() < Duration::from_secs(10),
            "the revoked reader still reads"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!(
        "a reader revoked on the file was refused after {:?}",
        revoked.elapsed()
    );
    let missing = std::process::Command::new(bin_dir().join("coordinator"))
        .args(["readers", "list", "--db"])
        .arg(dir.path().join("typo.db"))
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("does not exist"));
    assert!(!dir.path().join("typo.db").exists());
}
