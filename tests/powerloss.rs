//! Power loss: the coordinator's database on `powercut`, a FUSE file system
//! that keeps every write in memory until it is fsynced (LazyFS's
//! semantics). Killing it is a power cut: what is left is what a disk
//! would hold. Needs root and /dev/fuse (ignored otherwise; CI runs it with
//! `--ignored`).
//!
//! The store runs SQLite in WAL mode with `synchronous = NORMAL`: a commit
//! of results is in the WAL, not yet synced, so a power cut may take the
//! results stored since the last synced commit (never a part of a commit,
//! never one without those before it); they are played again, to the same
//! results. What is acted on or shown is synced before it is: a
//! generation's close, a run's creation and changes, a quarantine, a
//! credential's change (`Store::durable`).

#[path = "liar.rs"]
mod liar;

use e2e::*;
use ids::WorkerId;
use powercut::Mounted;
use std::path::Path;
use std::time::{Duration, Instant};
use store::Store;

const LIMIT: Duration = Duration::from_secs(900);

fn mount(dir: &Path) -> Mounted {
    Mounted::start(
        &bin_dir().join("powercut"),
        &dir.join("disk"),
        &dir.join("mnt"),
        &dir.join("powercut.log"),
    )
    .expect("powercut mounts (root and /dev/fuse are needed)")
}

/// The store's view of worker `id`: seen at all, and quarantined.
async fn worker(store: &Store, id: &str) -> (bool, bool) {
    let rows = store.workers().await.unwrap();
    match rows.iter().find(|w| w.id.as_str() == id) {
        Some(w) => (true, w.quarantined_at.is_some()),
        None => (false, false),
    }
}

#[test]
#[ignore = "needs root and /dev/fuse; run with --ignored"]
fn a_quarantine_is_on_the_disk_before_it_is_acted_on_and_a_plain_write_may_not_be() {
    let dir = tempfile::tempdir().unwrap();
    let mut fs = mount(dir.path());
    let db = fs.path().join("evoctf.db");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let store = Store::open(&db).await.unwrap();
        for w in ["honest", "liar", "plain-liar"] {
            store
                .upsert_worker(&WorkerId::new(w), w, 1, true)
                .await
                .unwrap();
        }
        // Closing checkpoints the WAL into the database, synced: the
        // workers are on the disk.
        store.close().await;

        // A quarantine written as every other write is (NORMAL), and the
        // power cut right after it: gone.
        let store = Store::open(&db).await.unwrap();
        store
            .quarantine_worker(&WorkerId::new("plain-liar"), "lied")
            .await
            .unwrap();
        assert_eq!(worker(&store, "plain-liar").await, (true, true));
        fs.cut().unwrap();
        std::mem::forget(store);
        fs.restart().unwrap();
        let store = Store::open(&db).await.unwrap();
        assert_eq!(
            worker(&store, "plain-liar").await,
            (true, false),
            "an unsynced commit survived the cut: the file system does not cut"
        );

        // The coordinator's quarantine (with the discard of what the liar
        // said), then a plain write after it, then the cut: the quarantine
        // stands, the write after it is lost.
        store
            .quarantine_and_discard(&WorkerId::new("liar"), "lied")
            .await
            .unwrap();
        store
            .upsert_worker(&WorkerId::new("after"), "after", 1, true)
            .await
            .unwrap();
        assert_eq!(worker(&store, "after").await, (true, false));
        fs.cut().unwrap();
        std::mem::forget(store);
        fs.restart().unwrap();
        let store = Store::open(&db).await.unwrap();
        assert_eq!(worker(&store, "liar").await, (true, true), "the quarantine");
        assert_eq!(worker(&store, "honest").await, (true, false));
        assert_eq!(
            worker(&store, "after").await,
            (false, false),
            "the plain write after the quarantine"
        );
        let problems: Vec<String> = {
            use sqlx::{ConnectOptions, Connection};
            let mut c = sqlx::sqlite::SqliteConnectOptions::new()
                .filename(&db)
                .connect()
                .await
                .unwrap();
            let p = sqlx::query_scalar("PRAGMA integrity_check")
                .fetch_all(&mut c)
                .await
                .unwrap();
            c.close().await.unwrap();
            p
        };
        assert_eq!(problems, ["ok"]);
        store.close().await;
    });
    eprintln!(
        "power cuts: {}; a plain commit lost, a quarantine kept",
        fs.cuts
    );
}

const CONFIG: &str = r#"
name = "powerloss"
seed = 43
population = 6
generations = 120

[game]
max_ticks = 150

[absolute_fitness]
every = 30
games = 4
"#;

const CUTS: u32 = 20;

/// A power cut under a running coordinator: it dies (SIGKILL) with the
/// file system, which loses every write not yet synced; the power comes
/// back, and the coordinator starts again on what the disk kept. Returns
/// the generations done before the cut and after the restart.
fn cut(
    coordinator: &mut Proc,
    fs: &mut Mounted,
    db: &Path,
    ports: &Ports,
    log: &Path,
) -> (u64, u64) {
    let before = generations_done(ports.http, 1).unwrap_or(0);
    coordinator.kill();
    fs.cut().unwrap();
    fs.restart().unwrap();
    *coordinator = start_coordinator(
        db,
        ports,
        &[
            "--no-default-run",
            "--local-workers",
            "0",
            "--lease-seconds",
            "2",
        ],
        log,
    );
    let after = generations_done(ports.http, 1).unwrap_or(0);
    (before, after)
}

#[test]
#[ignore = "needs root and /dev/fuse; run with --ignored"]
fn twenty_power_cuts_under_a_run_change_nothing() {
    let seed: u64 = match std::env::var("EVOCTF_POWERLOSS_SEED") {
        Ok(s) => s.parse().expect("EVOCTF_POWERLOSS_SEED is a number"),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64,
    };
    eprintln!("power-loss seed: {seed} (replay with EVOCTF_POWERLOSS_SEED={seed})");
    let mut rng = seed;
    let dir = tempfile::tempdir().unwrap();
    let mut fs = mount(dir.path());
    let db = fs.path().join("evoctf.db");
    let config = dir.path().join("powerloss.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let config = config.display().to_string();
    let log = dir.path().join("powerloss.log");
    let ports = Ports::new();
    let mut coordinator = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            &config,
            "--local-workers",
            "0",
            "--lease-seconds",
            "2",
        ],
        &log,
    );
    // The workers are other machines: the cut does not reach them.
    let _workers: Vec<Proc> = (0..2)
        .map(|i| {
            start_worker(
                &ports,
                &["--threads", "1", "--name", &format!("power-{i}")],
                &log,
            )
        })
        .collect();
    let mut after_ack = 0;
    for k in 1..=CUTS {
        // Cut k lands after generation 5k: at an odd k a seeded moment
        // within the generation (results are acknowledged all the while),
        // and at k = 3, 7, 11, ... the first acknowledgement after it seen
        // within 2 s (a result newly accepted and none waiting to be
        // stored: its report was answered, the worker told it is stored);
        // at an even k right after a generation's close.
        let after = 5 * u64::from(k);
        wait_for(LIMIT, || {
            generations_done(ports.http, 1).is_some_and(|g| g >= after)
        });
        if k % 2 == 1 {
            std::thread::sleep(Duration::from_millis(splitmix(&mut rng) % 400));
            if k % 4 == 3 {
                let accepted =
                    |m: &str| metric_in(m, r#"evoctf_results_total{outcome="accepted"}"#);
                let was = accepted(&http_get(ports.http, "/metrics").unwrap_or_default());
                let deadline = Instant::now() + Duration::from_secs(2);
                while Instant::now() < deadline {
                    let m = http_get(ports.http, "/metrics").unwrap_or_default();
                    if accepted(&m) > was && metric_in(&m, "evoctf_results_unstored") == 0.0 {
                        after_ack += 1;
                        break;
                    }
                }
            }
        } else {
            let at = generations_done(ports.http, 1).unwrap();
            wait_for(LIMIT, || {
                generations_done(ports.http, 1).is_some_and(|g| g > at)
            });
        }
        assert!(
            !std::fs::read_to_string(&log)
                .unwrap_or_default()
                .contains("run finished"),
            "the run finished before cut {k}; make it longer"
        );
        let (before, restarted) = cut(&mut coordinator, &mut fs, &db, &ports, &log);
        // A generation's close is synced before it is shown: no cut takes
        // one back (results since the last close it may take: they are
        // played again).
        // (A close may land between the look and the cut: more is fine.)
        if restarted < before {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(40).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            panic!(
                "cut {k} took closed generations back: {before} before, {restarted} after; the log's end:\n{}",
                tail.join("\n")
            );
        }
    }
    assert!(
        after_ack > 0,
        "no cut landed right after an acknowledgement"
    );
    wait_for(LIMIT, || run_finished(ports.http, 1));
    assert_same_as_in_process(ports.http, 1, CONFIG);
    let metrics = http_get(ports.http, "/metrics").unwrap();
    assert_eq!(
        metric_in(&metrics, r#"evoctf_results_total{outcome="disagreed"}"#),
        0.0,
        "determinism violations"
    );
    // One more cut after the end: the finished run is on the disk, whole.
    let (before, after) = cut(&mut coordinator, &mut fs, &db, &ports, &log);
    assert_eq!((before, after), (120, 120));
    assert_same_as_in_process(ports.http, 1, CONFIG);
    coordinator.kill();
    let (ok, said) = coordinator_backup(&db, &dir.path().join("checked.db"));
    assert!(ok && said.contains("integrity check passed"), "{said}");
    eprintln!(
        "power loss: {} cuts ({CUTS} under the run, one after it; {after_ack} right after an acknowledgement); none took a closed generation back; the run identical to in-process",
        fs.cuts
    );
}

/// A power cut right after a liar's quarantine: the worker earned trust,
/// lied, and a spot check caught it; the quarantine with the discard of
/// everything that rested on its word (and the rollback of the generations
/// they fed) is one transaction, synced before anything acts on it. The
/// cut comes the moment the coordinator has acted on it (its log says the
/// results are discarded). After the restart the quarantine and the
/// rollback are on the disk, none of the liar's results is back, and the
/// run ends identical to in-process.
#[test]
#[ignore = "needs root and /dev/fuse; run with --ignored"]
fn a_power_cut_right_after_a_liars_quarantine_undoes_none_of_it() {
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;
    let dir = tempfile::tempdir().unwrap();
    let mut fs = mount(dir.path());
    let db = fs.path().join("evoctf.db");
    let config = dir.path().join("turncoat.toml");
    std::fs::write(&config, liar::RUN).unwrap();
    let config = config.display().to_string();
    let log = dir.path().join("turncoat.log");
    let ports = Ports::new();
    let mut coordinator = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            &config,
            "--local-workers",
            "0",
            "--lease-seconds",
            "2",
            "--trust-after",
            "10",
            "--spot-check",
            "0.5",
        ],
        &log,
    );
    let _workers: Vec<Proc> = (0..2)
        .map(|i| {
            start_worker(
                &ports,
                &["--threads", "1", "--name", &format!("honest-{i}")],
                &log,
            )
        })
        .collect();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let turncoat = rt.spawn(liar::liar(
        ports.grpc_url(),
        "turncoat".into(),
        liar::Policy::After(100),
        Arc::new(AtomicBool::new(false)),
    ));
    // Acted on: the discard (and any rollback) is logged after its
    // transaction. The log is watched every millisecond and the power cut
    // the moment the line is there, before the next synced write (the
    // generation the rollback reopened is played again first).
    let deadline = Instant::now() + LIMIT;
    let mut seen = 0;
    let rolled_back = loop {
        let text = std::fs::read(&log).unwrap_or_default();
        let new = String::from_utf8_lossy(&text[seen.min(text.len())..]).into_owned();
        if new.contains("run rolled back: a quarantined worker") {
            break true;
        }
        if new.contains("a quarantined worker's results discarded") {
            break false;
        }
        seen = text.len().saturating_sub(200);
        assert!(
            Instant::now() < deadline,
            "no quarantine: {}",
            log_tail(&log, 40)
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    let (before, after) = cut(&mut coordinator, &mut fs, &db, &ports, &log);
    let rollbacks = json(ports.http, "/api/runs/1/rollbacks");
    assert!(
        after >= before,
        "the cut took closed generations back: {before} → {after}"
    );
    // (Without a rollback, the discarded results coming back would show
    // in the run's result, and a lost quarantine in the liar's row.)
    assert!(
        !rolled_back || rollbacks.as_array().is_some_and(|r| !r.is_empty()),
        "the rollback is on the disk: {rollbacks}"
    );
    // (Refused, or cut off by the power cut: it stops either way.)
    let told = rt.block_on(turncoat).unwrap();
    assert!(told.lies > 0, "{told:?}");
    wait_for(LIMIT, || run_finished(ports.http, 1));
    assert_same_as_in_process(ports.http, 1, liar::RUN);
    coordinator.kill();
    rt.block_on(async {
        let store = Store::open(&db).await.unwrap();
        let rows = store.workers().await.unwrap();
        let row = rows.iter().find(|w| w.name == "turncoat").unwrap();
        assert!(
            row.quarantine_reason
                .as_deref()
                .is_some_and(|r| r.contains("disagreed")),
            "{row:?}"
        );
        store.close().await;
    });
    eprintln!(
        "power cut right after a quarantine: {} rollback(s) kept, the liar told {} lies of {} results; the run identical to in-process",
        rollbacks.as_array().map_or(0, Vec::len),
        told.lies,
        told.reported
    );
}
