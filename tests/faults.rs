//! Faults a process kill does not reach (docs/RELIABILITY.md): a backup
//! taken while a run goes on, restored after the original is lost; and the
//! wall clock jumping an hour forward and back under a running coordinator.
//! Each run must end identical to the same run in-process.

use e2e::*;
use std::time::Duration;

const CONFIG: &str = r#"
name = "faults"
seed = 41
population = 6
generations = 80

[game]
max_ticks = 150

[absolute_fitness]
every = 20
games = 4
"#;

const LIMIT: Duration = Duration::from_secs(600);

#[test]
fn a_backup_taken_mid_run_restores_and_continues_to_the_same_result() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("faults.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let config = config.display().to_string();
    let db = dir.path().join("live.db");
    let log = dir.path().join("coordinator.log");
    let ports = Ports::new();
    let mut live = start_coordinator(
        &db,
        &ports,
        &["--run-config", &config, "--local-workers", "1"],
        &log,
    );
    wait_for(LIMIT, || {
        generations_done(ports.http, 1).is_some_and(|g| g >= 20)
    });
    // While the run goes on.
    let copy = dir.path().join("backup.db");
    let (ok, said) = coordinator_backup(&db, &copy);
    assert!(ok, "the backup failed: {said}");
    assert!(said.contains("integrity check passed"), "{said}");
    let after = generations_done(ports.http, 1).unwrap();
    assert!(
        !run_finished(ports.http, 1),
        "the run ended before the backup"
    );

    // A backup never overwrites a file, a backup among them.
    let before = std::fs::read(&copy).unwrap();
    let (ok, said) = coordinator_backup(&db, &copy);
    assert!(!ok && said.contains("exists"), "{said}");
    assert_eq!(std::fs::read(&copy).unwrap(), before);

    // The original goes on a little, and is then lost with its machine.
    wait_for(LIMIT, || {
        generations_done(ports.http, 1).is_some_and(|g| g >= after + 5)
    });
    live.kill();
    std::fs::remove_file(&db).unwrap();

    // Restored: a coordinator on the copy continues from where the copy
    // was taken, to the result the run would have had.
    let ports = Ports::new();
    let log = dir.path().join("restored.log");
    let _restored = start_coordinator(
        &copy,
        &ports,
        &["--no-default-run", "--local-workers", "1"],
        &log,
    );
    let resumed = generations_done(ports.http, 1).unwrap();
    assert!(
        (20..=after).contains(&resumed),
        "the copy holds generation {resumed}; it was taken between 20 and {after}"
    );
    wait_for(LIMIT, || run_finished(ports.http, 1));
    assert_same_as_in_process(ports.http, 1, CONFIG);
    eprintln!("backup: taken at generation {resumed} (of 80), restored and finished identical");
}

/// Seconds since the Unix epoch of a time as the API writes it
/// (`2026-12-18T04:08:26.123Z`).
fn epoch_seconds(stamp: &serde_json::Value) -> f64 {
    let t = stamp.as_str().expect("a time");
    let num = |r: std::ops::Range<usize>| -> i64 { t[r].parse().expect("a time") };
    let (y, m, d) = (num(0..4), num(5..7), num(8..10));
    // Days from the civil date (Howard Hinnant's algorithm).
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    days as f64 * 86_400.0 + seconds_of_day(stamp)
}

const FAKETIME: &str = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1";

#[test]
#[ignore = "needs Debian's faketime (.ci/run installs it); run with --ignored"]
fn the_wall_clock_jumping_an_hour_either_way_changes_no_lease_and_no_result() {
    assert!(
        std::path::Path::new(FAKETIME).exists(),
        "{FAKETIME} is missing: apt-get install faketime"
    );
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("faults.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let config = config.display().to_string();
    let db = dir.path().join("clock.db");
    let log = dir.path().join("clock.log");
    // The coordinator's wall clock is the real one plus the offset in this
    // file, read at every call; its monotonic clock is left alone.
    let offset = dir.path().join("faketime.rc");
    std::fs::write(&offset, "+0\n").unwrap();
    let offset_path = offset.display().to_string();
    let env = [
        ("LD_PRELOAD", FAKETIME),
        ("FAKETIME_TIMESTAMP_FILE", offset_path.as_str()),
        ("FAKETIME_NO_CACHE", "1"),
        ("FAKETIME_DONT_FAKE_MONOTONIC", "1"),
    ];
    let ports = Ports::new();
    let _coordinator = start_coordinator_with(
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
        &env,
        &log,
    );
    let worker = |i: u32| {
        start_worker(
            &ports,
            &["--threads", "1", "--name", &format!("clock-{i}")],
            &log,
        )
    };
    let mut workers: Vec<Proc> = (0..2).map(worker).collect();
    let expired = || metric(ports.http, "evoctf_leases_expired_total");

    wait_for(LIMIT, || {
        generations_done(ports.http, 1).is_some_and(|g| g >= 20)
    });
    std::fs::write(&offset, "+1h\n").unwrap();
    wait_for(LIMIT, || {
        generations_done(ports.http, 1).is_some_and(|g| g >= 40)
    });
    // An hour on: no lease of 2 s ran out for it.
    assert_eq!(expired(), 0.0, "leases expired when the clock jumped on");
    std::fs::write(&offset, "-1h\n").unwrap();
    wait_for(LIMIT, || {
        generations_done(ports.http, 1).is_some_and(|g| g >= 50)
    });
    assert_eq!(expired(), 0.0, "leases expired when the clock jumped back");
    // Two hours back: a lease does not live on for them. The worker killed
    // now holds leases that must run out in 2 s of the monotonic clock, or
    // the run stalls here.
    workers[0].kill();
    workers[0] = worker(2);
    wait_for(LIMIT, || run_finished(ports.http, 1));
    assert!(
        !std::fs::read_to_string(&log)
            .unwrap_or_default()
            .contains("panicked"),
        "a panic in the log"
    );

    assert_same_as_in_process(ports.http, 1, CONFIG);
    // What the API shows never goes back: the generations' times rise,
    // with the hour's jump in them, and then stand still until the clock
    // catches up.
    let generations = items(ports.http, "/api/runs/1/generations");
    let times: Vec<f64> = generations
        .iter()
        .map(|g| epoch_seconds(&g["finished_at"]))
        .collect();
    for (g, w) in times.windows(2).enumerate() {
        assert!(w[1] >= w[0], "generation {} finished before {g}", g + 1);
    }
    let jump = times.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        jump >= 3500.0,
        "the hour's jump is not in the times: {jump} s"
    );
    let last = times.last().copied().unwrap();
    for w in items(ports.http, "/api/workers") {
        let seen = epoch_seconds(&w["last_seen"]);
        assert!(
            seen >= times[20],
            "worker {} last seen at {seen}, before generation 20",
            w["name"]
        );
    }
    // A game's time too: each generation's games finished after the
    // generation before it closed, and before their own closed.
    let mut games = 0;
    for g in 1..times.len() {
        for game in items(ports.http, &format!("/api/runs/1/games?generation={g}")) {
            let at = json(ports.http, &format!("/api/games/{}", game["id"]))["finished_at"].clone();
            let at = epoch_seconds(&at);
            assert!(
                times[g - 1] <= at && at <= times[g],
                "game {} of generation {g} finished at {at}, outside {}..={}",
                game["id"],
                times[g - 1],
                times[g]
            );
            games += 1;
        }
    }
    assert!(games > 0);
    let run = json(ports.http, "/api/runs/1");
    assert!(epoch_seconds(&run["updated_at"]) >= last, "{run}");
    eprintln!(
        "clock: +1 h at generation 20, -1 h at 40; {} leases expired (the killed worker's); times rise, the largest step {jump:.0} s",
        expired()
    );
}

#[test]
#[ignore = "a few minutes; CI runs it with --ignored"]
fn a_short_soak_keeps_memory_descriptors_and_growth_flat() {
    let soak = Soak {
        generations: 2_000,
        population: 20,
        max_ticks: 20,
        churn: Duration::from_secs(10),
        rate: 50,
    };
    let dir = tempfile::tempdir().unwrap();
    let report = e2e::soak(&soak, dir.path());
    let table = report.table(10, soak.generations);
    eprintln!(
        "short soak: {} worker kills, {} requests\n{table}",
        report.worker_kills,
        report.requests.len()
    );
    assert!(
        report.failed.is_empty(),
        "requests failed: {:?}",
        &report.failed[..report.failed.len().min(5)]
    );
    assert!(
        report.worker_kills >= 3,
        "churn: {} kills",
        report.worker_kills
    );
    // Flat, from the second tenth (warmed up) to the last.
    let part = |k| report.part(k, 10, soak.generations).0;
    let (early, late) = (part(1), part(9));
    assert!(
        !early.is_empty() && !late.is_empty(),
        "samples in every part"
    );
    let median = |s: &[SoakSample], f: fn(&SoakSample) -> u64| {
        let mut v: Vec<u64> = s.iter().map(f).collect();
        v.sort_unstable();
        v[v.len() / 2]
    };
    let (rss0, rss1) = (
        median(&early, |s| s.coordinator_rss_kib),
        median(&late, |s| s.coordinator_rss_kib),
    );
    assert!(
        rss1 <= rss0 + rss0 / 2 + 16 * 1024,
        "the coordinator's RSS grew from {rss0} KiB to {rss1} KiB\n{table}"
    );
    let most = |s: &[SoakSample], f: fn(&SoakSample) -> u64| s.iter().map(f).max().unwrap_or(0);
    assert!(
        most(&late, |s| s.fds) <= most(&early, |s| s.fds) + 8,
        "file descriptors grew\n{table}"
    );
    // The database grows by about the same bytes a generation throughout.
    let growth = |s: &[SoakSample]| {
        let (a, b) = (s[0], s[s.len() - 1]);
        (b.db_bytes as f64 - a.db_bytes as f64)
            / (b.generation.saturating_sub(a.generation).max(1)) as f64
    };
    let first_half: Vec<SoakSample> = (1..5).flat_map(part).collect();
    let second_half: Vec<SoakSample> = (5..10).flat_map(part).collect();
    let (g0, g1) = (growth(&first_half), growth(&second_half));
    assert!(
        g1 <= 1.5 * g0 + 1024.0,
        "the database grew {g0:.0} bytes a generation, then {g1:.0}\n{table}"
    );
    assert_same_as_in_process(report.http, 1, &report.config);
}
