//! A full disk: the coordinator's database on a small tmpfs fills up in the
//! middle of a run. The coordinator must not fail the run nor lose an
//! acknowledged result: it stops leasing, says the runs wait for storage,
//! keeps serving reads, and `/healthz` says it is degraded. When the tmpfs
//! is remounted larger it goes on by itself, and the run ends identical to
//! the same run in-process; the database then opens (integrity check).
//!
//! Needs root (mount), so it is ignored by a plain `cargo test` and run by
//! CI (as root) with `--ignored`; run that way without root it fails.

use e2e::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const CONFIG: &str = r#"
name = "diskfull"
seed = 41
population = 6
generations = 80

[game]
max_ticks = 150

[absolute_fitness]
every = 20
games = 4
"#;

const LIMIT: Duration = Duration::from_secs(300);

/// A tmpfs mounted for the test, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Tmpfs {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()
            .unwrap()
            .success();
        assert!(ok, "cannot mount a tmpfs on {}", dir.display());
        Tmpfs(dir.to_path_buf())
    }

    fn grow(&self, size: &str) {
        let ok = Command::new("mount")
            .args(["-o", &format!("remount,size={size}")])
            .arg(&self.0)
            .status()
            .unwrap()
            .success();
        assert!(ok, "cannot remount {}", self.0.display());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn health(port: u16) -> serde_json::Value {
    serde_json::from_str(&http_get(port, "/healthz").unwrap_or_default())
        .unwrap_or(serde_json::Value::Null)
}

#[test]
#[ignore = "needs root (mounts a tmpfs); CI runs it as root with --ignored"]
fn a_full_disk_stops_leasing_loses_nothing_and_the_run_goes_on_when_space_returns() {
    let root = Command::new("id").arg("-u").output().unwrap();
    assert_eq!(
        String::from_utf8_lossy(&root.stdout).trim(),
        "0",
        "the disk-full test cannot run: it needs root to mount a tmpfs (CI runs it as root)"
    );
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("diskfull.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let tmpfs = Tmpfs::mount(&dir.path().join("db"), "2m");
    let db = tmpfs.0.join("run.db");
    let ports = Ports::new();
    let log = dir.path().join("coordinator.log");
    let mut coordinator = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            config.to_str().unwrap(),
            "--local-workers",
            "2",
        ],
        &log,
    );
    // The disk fills up in the middle of the run.
    wait_for(LIMIT, || health(ports.http)["status"] == "degraded");
    let said = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(said.contains("the database's disk is full"), "{said}");
    assert!(!said.contains("run failed"), "{said}");
    let run = json(ports.http, "/api/runs/1");
    assert_eq!(run["status"], "waiting_for_storage", "{run}");
    let done = run["generations_done"].as_u64().unwrap();
    assert!(done > 0 && done < 80, "the disk filled mid-run: {run}");
    // Reads go on; writes say why they cannot be done.
    assert!(json(ports.http, "/api/runs/1/generations")["items"].is_array());
    let (status, body) = http(ports.http, "POST", "/api/runs", Some("{}")).unwrap();
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("disk is full"), "{body}");
    // Nothing is played while nothing can be stored: the coordinator
    // tries to write again (the counter says it did, and failed) and the
    // run stays where it was.
    let tried = metric(ports.http, "evoctf_storage_retries_failed_total");
    wait_for(LIMIT, || {
        metric(ports.http, "evoctf_storage_retries_failed_total") >= tried + 3.0
    });
    assert_eq!(generations_done(ports.http, 1), Some(done), "no progress");
    assert_eq!(health(ports.http)["status"], "degraded");

    // Space returns: the run goes on by itself.
    tmpfs.grow("256m");
    wait_for(LIMIT, || health(ports.http)["status"] == "ok");
    wait_for(LIMIT, || {
        json(ports.http, "/api/runs/1")["status"] == "finished"
    });
    let said = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(said.contains("the database can be written again"), "{said}");
    for line in said
        .lines()
        .filter(|l| l.contains("disk") || l.contains("written again"))
    {
        eprintln!("{line}");
    }
    eprintln!("the disk filled after generation {done}");
    assert!(!said.contains("run failed"), "{said}");

    assert_same_as_in_process(ports.http, 1, CONFIG);
    // The database is sound: a new coordinator opens it (its integrity
    // check passes) and finds the run finished.
    coordinator.kill();
    let _again = start_coordinator(
        &db,
        &ports,
        &["--no-default-run", "--local-workers", "0"],
        &log,
    );
    assert_eq!(json(ports.http, "/api/runs/1")["status"], "finished");
    drop(_again);
}
