//! The service end to end: real `coordinator` and `worker` processes,
//! killed and restarted, must give exactly the results of an undisturbed run.

use e2e::*;
use std::path::Path;
use std::sync::OnceLock;
use std::time::Duration;

/// A small run: six controllers, short games.
const CONFIG: &str = r#"
name = "e2e"
seed = 11
population = 6
generations = 20

[game]
max_ticks = 150
"#;

const LIMIT: Duration = Duration::from_secs(240);

fn write_config(dir: &Path) -> String {
    let path = dir.join("run.toml");
    std::fs::write(&path, CONFIG).unwrap();
    path.display().to_string()
}

fn wait_finished(port: u16) {
    wait_for(LIMIT, || {
        http_get(port, "/api/runs/1")
            .ok()
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v["status"] == "finished")
    });
}

/// The undisturbed run: the coordinator with two local workers.
fn reference() -> &'static (Vec<serde_json::Value>, String) {
    static REFERENCE: OnceLock<(Vec<serde_json::Value>, String)> = OnceLock::new();
    REFERENCE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = write_config(dir.path());
        let ports = Ports::new();
        let log = dir.path().join("reference.log");
        let _c = start_coordinator(
            &dir.path().join("ref.db"),
            &ports,
            &["--run-config", &config, "--local-workers", "2"],
            &log,
        );
        wait_finished(ports.http);
        let r = results(ports.http, 1);
        assert_eq!(r.0.len(), 20, "twenty generations of statistics");
        // Beside the tournament: absolute fitness every 10 generations, and
        // the champion's games replayed — the very games of the tournament.
        wait_for(LIMIT, || {
            json(ports.http, "/api/runs/1/absolute")
                .as_array()
                .is_some_and(|a| a.len() == 2)
        });
        let absolute = json(ports.http, "/api/runs/1/absolute");
        assert_eq!(absolute[0]["generation"], 9);
        assert_eq!(absolute[0]["games"], 40);
        wait_for(LIMIT, || {
            http_get(ports.http, "/api/runs/1/replay?generation=19&index=1").is_ok()
        });
        let replay = json(ports.http, "/api/runs/1/replay?generation=19&index=1");
        let games = json(ports.http, "/api/runs/1/games?generation=19");
        let champion_hash = r.0[19]["champion"].clone();
        let played = games
            .as_array()
            .unwrap()
            .iter()
            .find(|g| g["leg"] == 1 && g["green"] == champion_hash)
            .expect("the champion's game as green");
        let outcome =
            |v: &serde_json::Value| serde_json::from_value::<arena::Outcome>(v.clone()).unwrap();
        assert_eq!(
            outcome(&replay["outcome"]),
            outcome(&played["result"]),
            "the replay is the tournament game"
        );
        assert_eq!(
            replay["sensor"]["robot"], 3,
            "the champion's first robot (green)"
        );
        r
    })
}

#[test]
fn results_do_not_depend_on_the_workers() {
    let want = reference();
    for workers in [2, 1] {
        let dir = tempfile::tempdir().unwrap();
        let config = write_config(dir.path());
        let ports = Ports::new();
        let log = dir.path().join("run.log");
        let _c = start_coordinator(
            &dir.path().join("run.db"),
            &ports,
            &["--run-config", &config, "--local-workers", "0"],
            &log,
        );
        let _w: Vec<Proc> = (0..workers)
            .map(|_| start_worker(&ports, &["--threads", "1"], &log))
            .collect();
        wait_finished(ports.http);
        let got = results(ports.http, 1);
        assert_eq!(
            &got,
            want,
            "{workers} worker process(es) vs local workers; log: {}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
    }
}

#[test]
fn kills_and_restarts_change_nothing() {
    let want = reference();
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let db = dir.path().join("run.db");
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    // A failure is a seed: print it so the schedule can be replayed.
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    eprintln!("kill schedule seed: {seed}");
    let jitter = |k: u32| {
        Duration::from_millis(u64::from(
            seed.wrapping_mul(2654435761).wrapping_add(k) % 400,
        ))
    };

    let mut coordinator = start_coordinator(
        &db,
        &ports,
        &["--run-config", &config, "--local-workers", "0"],
        &log,
    );
    let mut workers: Vec<Proc> = (0..2)
        .map(|_| start_worker(&ports, &["--threads", "1"], &log))
        .collect();
    for (kill, after) in [(1u32, 3u64), (2, 8)] {
        wait_for(LIMIT, || {
            generations_done(ports.http, 1).is_some_and(|g| g >= after)
        });
        std::thread::sleep(jitter(kill));
        coordinator.kill(); // SIGKILL
        // The kill must land mid-run, or this test proves nothing.
        let done = std::fs::read_to_string(&log)
            .unwrap_or_default()
            .matches("run finished")
            .count();
        assert_eq!(
            done, 0,
            "the run finished before kill {kill}; make it longer"
        );
        if kill == 2 {
            // A worker dies with its lease; a replacement joins later.
            workers[0].kill();
        }
        std::thread::sleep(Duration::from_millis(300));
        // Restart on the same database; no new run.
        coordinator = start_coordinator(
            &db,
            &ports,
            &["--no-default-run", "--local-workers", "0"],
            &log,
        );
        if kill == 2 {
            workers[0] = start_worker(&ports, &["--threads", "1"], &log);
        }
    }
    wait_finished(ports.http);
    let got = results(ports.http, 1);
    assert_eq!(
        &got,
        want,
        "log: {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let runs = json(ports.http, "/api/runs");
    assert_eq!(runs.as_array().unwrap().len(), 1, "restarts created no run");
    // SIGTERM: a clean exit.
    assert_eq!(coordinator.terminate(Duration::from_secs(20)), Some(0));
}

#[test]
fn wrong_tokens_and_foreign_results_are_refused() {
    let want = reference();
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    let _c = start_coordinator(
        &dir.path().join("run.db"),
        &ports,
        &[
            "--run-config",
            &config,
            "--local-workers",
            "0",
            "--token",
            "s3cret",
        ],
        &log,
    );
    // A worker with the wrong token is refused and says so.
    let bad_log = dir.path().join("bad.log");
    let mut bad = start_worker(&ports, &["--token", "wrong"], &bad_log);
    wait_for(Duration::from_secs(30), || {
        matches!(bad.child.try_wait(), Ok(Some(_)))
    });
    let status = bad.child.wait().unwrap();
    assert!(!status.success());
    let said = std::fs::read_to_string(&bad_log).unwrap();
    assert!(said.contains("refused"), "{said}");

    // A worker that reports a game it does not hold is rejected.
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(ports.grpc_url())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let token: tonic::metadata::MetadataValue<_> = "Bearer s3cret".parse().unwrap();
        let mut client =
            proto::SchedulerClient::with_interceptor(channel, move |mut req: tonic::Request<()>| {
                req.metadata_mut().insert("authorization", token.clone());
                Ok(req)
            });
        let id = client
            .join(proto::v1::JoinRequest {
                name: "rogue".into(),
                threads: 1,
                version: "0".into(),
            })
            .await
            .unwrap()
            .into_inner()
            .worker_id;
        let forged = proto::v1::GameResult {
            game_id: 1,
            winner: proto::v1::Winner::Red as i32,
            ticks: 10,
            red: Some(proto::v1::TeamStats {
                best_distance: 1.0,
                stuck: false,
                saturated: false,
            }),
            green: Some(proto::v1::TeamStats {
                best_distance: 1.0,
                stuck: false,
                saturated: false,
            }),
            replay: vec![],
        };
        let reply = client
            .report(proto::v1::ReportRequest {
                worker_id: id.clone(),
                results: vec![forged.clone()],
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(reply.accepted, 0);
        assert_eq!(reply.rejected.len(), 1);
        assert!(
            reply.rejected[0].reason.contains("not leased"),
            "{:?}",
            reply.rejected
        );
        let unknown = proto::v1::GameResult {
            game_id: 999_999,
            ..forged
        };
        let reply = client
            .report(proto::v1::ReportRequest {
                worker_id: id,
                results: vec![unknown],
            })
            .await
            .unwrap()
            .into_inner();
        assert!(
            reply.rejected[0].reason.contains("unknown game"),
            "{:?}",
            reply.rejected
        );
    });

    // The run is unharmed: a proper worker finishes it with the reference results.
    let _w = start_worker(&ports, &["--token", "s3cret"], &log);
    wait_finished(ports.http);
    assert_eq!(&results(ports.http, 1), want);
    // Mutating REST calls need the token too.
    let (status, body) = http(ports.http, "POST", "/api/runs", Some("{}")).unwrap();
    assert_eq!(status, 401, "{body}");
}
