//! `cargo bench -p e2e --bench storage`
//!
//! Database bytes per generation: the paper's run (the coordinator's
//! default run: P = 20, 500 generations, absolute fitness every 10, replays
//! at the default `replays_every`) to its end, and a run of P = 1000 for
//! `EVOCTF_BENCH_P1000_GENERATIONS` generations (default 10). Release
//! binaries, one local worker per CPU. The coordinator is stopped cleanly
//! (SIGTERM: the write-ahead log is checkpointed into the file) and the
//! file measured, with each table's share (SQLite's `dbstat`, indexes
//! counted with their table). Then the run is deleted through the API and
//! the file measured again.

use e2e::*;
use std::time::Duration;

struct Report {
    name: &'static str,
    generations: u64,
    bytes: u64,
    tables: Vec<(String, i64)>,
    replays: i64,
    /// The file once the run is deleted (`DELETE /api/runs/1`).
    after_delete: u64,
}

fn measure(name: &'static str, config: Option<&str>, generations: u64, absolute: usize) -> Report {
    let dir = tempfile::tempdir().expect("temp dir");
    let db = dir.path().join("storage.db");
    let ports = Ports::new();
    let log = dir.path().join("coordinator.log");
    let mut extra = Vec::new();
    let config_file = dir.path().join("run.toml");
    if let Some(text) = config {
        std::fs::write(&config_file, text).expect("write config");
        extra.extend([
            "--no-default-run",
            "--run-config",
            config_file.to_str().unwrap_or_default(),
        ]);
    }
    let mut coordinator = start_coordinator(&db, &ports, &extra, &log);
    wait_for(Duration::from_secs(3600), || {
        http_get(ports.http, "/api/runs/1")
            .ok()
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v["status"] == "finished")
    });
    wait_for(Duration::from_secs(600), || {
        json(ports.http, "/api/runs/1/absolute")
            .as_array()
            .map_or(0, Vec::len)
            >= absolute
    });
    let code = coordinator.terminate(Duration::from_secs(60));
    assert_eq!(
        code,
        Some(0),
        "clean stop; log:\n{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let bytes = std::fs::metadata(&db).expect("database").len();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let (tables, replays) = rt.block_on(async {
        use sqlx::ConnectOptions;
        let mut c = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&db)
            .read_only(true)
            .connect()
            .await
            .expect("open the database");
        let tables: Vec<(String, i64)> = sqlx::query_as(
            "SELECT COALESCE(s.tbl_name, d.name) AS t, SUM(d.pgsize) AS bytes
             FROM dbstat d LEFT JOIN sqlite_schema s ON s.name = d.name
             GROUP BY t ORDER BY bytes DESC",
        )
        .fetch_all(&mut c)
        .await
        .expect("dbstat");
        let replays: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM games WHERE replay IS NOT NULL")
                .fetch_one(&mut c)
                .await
                .expect("replays");
        (tables, replays)
    });
    // Deleting the run gives the space back.
    let coordinator = start_coordinator(
        &db,
        &ports,
        &["--no-default-run", "--local-workers", "0"],
        &log,
    );
    let (status, body) = http(ports.http, "DELETE", "/api/runs/1", None).expect("delete");
    assert_eq!(status, 200, "{body}");
    let mut coordinator = coordinator;
    assert_eq!(coordinator.terminate(Duration::from_secs(60)), Some(0));
    let after_delete = std::fs::metadata(&db).expect("database").len();
    Report {
        name,
        generations,
        bytes,
        tables,
        replays,
        after_delete,
    }
}

fn main() {
    use_release();
    let p1000: u64 = std::env::var("EVOCTF_BENCH_P1000_GENERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    let reports = [
        measure("paper run (P = 20, 500 generations)", None, 500, 50),
        measure(
            "P = 1000",
            Some(&format!(
                "name = \"p1000\"\nseed = 3\npopulation = 1000\ngenerations = {p1000}\n"
            )),
            p1000,
            (p1000 / 10) as usize,
        ),
    ];
    for r in &reports {
        println!(
            "{}: {} bytes, {:.1} KB a generation ({} replays stored); {} bytes once the run is deleted",
            r.name,
            r.bytes,
            r.bytes as f64 / r.generations as f64 / 1000.0,
            r.replays,
            r.after_delete
        );
        for (table, bytes) in &r.tables {
            println!(
                "  {table:<18} {:>10} bytes  {:>7.2} KB a generation",
                bytes,
                *bytes as f64 / r.generations as f64 / 1000.0
            );
        }
    }
}
