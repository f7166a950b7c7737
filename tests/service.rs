//! The service end to end: real `coordinator` and `worker` processes,
//! killed and restarted, must give exactly the results of an undisturbed run.

#[path = "stream.rs"]
mod stream;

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
        // The champion's compact form (for libevoctf on a robot) is the
        // same genome as its JSON.
        let (status, kind, bin) = http_get_bytes(ports.http, "/api/runs/1/champion.bin").unwrap();
        assert_eq!(
            (status, kind.as_str()),
            (200, proto::COMPACT_GENOME_MEDIA_TYPE)
        );
        assert_eq!(
            proto::genome_from_compact(&bin).unwrap(),
            neural::Genome::from_json(&r.1).unwrap()
        );
        assert!(bin.len() * 3 < r.1.len(), "compact: {} bytes", bin.len());
        // The drawings honour ?generation= as the genome's forms do.
        for form in ["champion.dot", "champion.svg"] {
            let at = |query: &str| http_get(ports.http, &format!("/api/runs/1/{form}{query}"));
            let last = at("?generation=19").unwrap();
            assert_eq!(
                at("").unwrap(),
                last,
                "{form}: the latest is generation 19's"
            );
            assert_eq!(
                at("?generation=0").unwrap() == last,
                r.0[0]["champion"] == r.0[19]["champion"],
                "{form}: generation 0's champion drawn"
            );
            let missing = at("?generation=20").unwrap_err().to_string();
            assert!(
                missing.contains("404") && missing.contains("generation 20"),
                "{missing}"
            );
        }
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
        let games = items(ports.http, "/api/runs/1/games?generation=19");
        let champion_hash = r.0[19]["champion"].clone();
        let played = games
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
        // Two workers check each other until both are trusted; one alone
        // has nobody to check it, so it is trusted from the start.
        let trust_after = if workers == 1 { "0" } else { "10" };
        let _c = start_coordinator(
            &dir.path().join("run.db"),
            &ports,
            &[
                "--run-config",
                &config,
                "--local-workers",
                "0",
                "--trust-after",
                trust_after,
            ],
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
    // A failure is a seed: printed, and replayed with EVOCTF_KILL_SEED=SEED.
    let seed = match std::env::var("EVOCTF_KILL_SEED") {
        Ok(s) => s.parse().expect("EVOCTF_KILL_SEED is a number"),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .subsec_nanos(),
    };
    eprintln!("kill schedule seed: {seed} (replay with EVOCTF_KILL_SEED={seed})");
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
    assert_eq!(runs["total"], 1, "restarts created no run");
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
            // The one honest worker has nobody to check it: it holds the
            // operator's token, so it joins trusted (no --trust-after 0).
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
                version: proto::RELEASE.into(),
                protocol: proto::PROTOCOL,
                engines: vec![1, 2],
            })
            .await
            .unwrap()
            .into_inner()
            .worker_id;
        // A worker of another protocol version, or with a name past the
        // bound, is refused at join with a status that says why.
        for (name, protocol, code, says) in [
            (
                "old".to_string(),
                1,
                tonic::Code::PermissionDenied,
                "protocol",
            ),
            (
                "x".repeat(10_000),
                proto::PROTOCOL,
                tonic::Code::InvalidArgument,
                "name",
            ),
        ] {
            let refused = client
                .join(proto::v1::JoinRequest {
                    name,
                    threads: 1,
                    version: proto::RELEASE.into(),
                    protocol,
                    engines: vec![1, 2],
                })
                .await
                .unwrap_err();
            assert_eq!(refused.code(), code, "{refused:?}");
            assert!(refused.message().starts_with(says), "{refused:?}");
        }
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
            ..forged.clone()
        };
        let reply = client
            .report(proto::v1::ReportRequest {
                worker_id: id.clone(),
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
        // A message over the limit (16 MiB), sent over the socket by a
        // client that allows itself more, is refused before it is read.
        let mut big = client.max_encoding_message_size(64 << 20);
        let oversize = proto::v1::GameResult {
            game_id: 1,
            replay: vec![b' '; proto::MAX_MESSAGE_BYTES + 1024],
            ..forged.clone()
        };
        let refused = big
            .report(proto::v1::ReportRequest {
                worker_id: id.clone(),
                results: vec![oversize],
            })
            .await
            .unwrap_err();
        assert!(
            matches!(
                refused.code(),
                tonic::Code::OutOfRange | tonic::Code::ResourceExhausted
            ),
            "{refused:?}"
        );
    });

    // The run is unharmed: a proper worker finishes it with the reference results.
    let _w = start_worker(&ports, &["--token", "s3cret"], &log);
    wait_finished(ports.http);
    assert_eq!(&results(ports.http, 1), want);
    // It played the run alone, its word counting at once: trusted at join.
    let workers = json(ports.http, "/api/workers")["items"].clone();
    let played: Vec<&serde_json::Value> = workers
        .as_array()
        .into_iter()
        .flatten()
        .filter(|w| w["games"].as_i64().unwrap_or(0) > 0)
        .collect();
    assert!(
        played.len() == 1 && played[0]["trust"] == "trusted",
        "{workers}"
    );
    // Mutating REST calls need the token too.
    let (status, body) = http(ports.http, "POST", "/api/runs", Some("{}")).unwrap();
    assert_eq!(status, 401, "{body}");
}

/// Every training option at once, small.
const TRAINING: &str = r#"
name = "training"
seed = 5
population = 6
generations = 12

[game]
max_ticks = 150
placement = "home"

[absolute_fitness]
every = 4
games = 6

[training]
opponents = 2
worlds = ["open", { random = 5 }]
max_ticks = 100
final_opponents = 4

[training.hall_of_fame]
size = 3
every = 2
opponents = 1
"#;

/// The coordinator and `evolution::Run` (the in-process run the
/// `experiment` command makes) compute the same generations, absolute
/// fitness and champion — also with every training option on, robots
/// starting by their goals (the placement travels to the workers in the
/// game spec, the champion is measured against KB in the run's own game),
/// tournament games shorter than the games against KB, a last generation of
/// more games,
/// and across a SIGKILL of the coordinator (the hall of fame is rebuilt
/// from the store). A `--run-config` that names the run but differs from
/// its stored configuration is refused, naming the field.
#[test]
fn the_service_and_an_in_process_run_agree() {
    let config = evolution::RunConfig::parse(TRAINING, evolution::config::Format::Toml).unwrap();
    let mut run = evolution::Run::new(config.clone(), &[]).unwrap();
    run.run_to_end(2).unwrap();

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("training.toml");
    std::fs::write(&path, TRAINING).unwrap();
    let db = dir.path().join("run.db");
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    let mut coordinator = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            path.to_str().unwrap(),
            "--local-workers",
            "2",
        ],
        &log,
    );
    wait_for(LIMIT, || {
        generations_done(ports.http, 1).is_some_and(|g| g >= 5)
    });
    coordinator.kill();
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        TRAINING.replace("placement = \"home\"", "placement = \"anywhere\""),
    )
    .unwrap();
    let stderr = coordinator_refuses(&db, &["--run-config", other.to_str().unwrap()]);
    assert!(
        stderr.contains("game.placement: \"home\" stored, \"anywhere\" in the file"),
        "{stderr}"
    );
    let _c = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            path.to_str().unwrap(),
            "--local-workers",
            "2",
        ],
        &log,
    );
    let stored = json(ports.http, "/api/runs/1");
    assert_eq!(stored["config"]["game"]["placement"], "home");
    assert_eq!(stored["config"]["game"]["home_radius"], 1.0);
    wait_finished(ports.http);
    assert_same_as_run(ports.http, 1, &run);
    // The champion's replay shows where the robots started.
    wait_for(LIMIT, || {
        http_get(ports.http, "/api/runs/1/replay?generation=11&index=0").is_ok()
    });
    let replay = json(ports.http, "/api/runs/1/replay?generation=11&index=0");
    assert_eq!(replay["placement"], "home");
    let history = run.history();
    // Absolute fitness, measured through the workers, as in-process.
    wait_for(LIMIT, || {
        json(ports.http, "/api/runs/1/absolute")
            .as_array()
            .is_some_and(|a| a.len() == 3)
    });
    let absolute = json(ports.http, "/api/runs/1/absolute");
    let measured: Vec<_> = history
        .iter()
        .filter_map(|r| r.absolute.map(|t| (r.generation, t)))
        .collect();
    assert_eq!(measured.len(), 3);
    for (got, (g, tally)) in absolute.as_array().unwrap().iter().zip(measured) {
        assert_eq!(got["generation"], g);
        assert_eq!(
            (
                got["wins"].as_u64(),
                got["losses"].as_u64(),
                got["draws"].as_u64()
            ),
            (
                Some(tally.wins.into()),
                Some(tally.losses.into()),
                Some(tally.draws.into())
            ),
            "generation {g}"
        );
    }
    // Games name the world they were played in, and hall-of-fame games
    // are among them.
    let last = items(ports.http, "/api/runs/1/games?generation=11");
    assert_eq!(
        last.len(),
        6 * 10,
        "the last generation: four members and the hall"
    );
    let games = items(ports.http, "/api/runs/1/games?generation=10");
    assert_eq!(games.len(), 6 * 6);
    let worlds: std::collections::BTreeSet<String> =
        games.iter().map(|g| g["world"].to_string()).collect();
    assert!(worlds.len() > 1, "{worlds:?}");
}

/// A database written by the first release (commit 124c5d1: one finished
/// run, one killed at generation 20 of 40) opens after the migrations, its
/// finished run reads as before, and its interrupted run continues to
/// exactly the generations and absolute fitness that release computed for
/// the same run uninterrupted.
#[test]
fn a_database_of_the_first_release_opens_and_its_run_continues() {
    let (_dir, ports, _c, expected) = open_fixture("release-0.1.0-124c5d1");
    // The finished run: as it was.
    let finished = json(ports.http, "/api/runs/1");
    assert_eq!(finished["status"], "finished");
    assert_eq!(finished["generations_done"], 6);
    assert_eq!(items(ports.http, "/api/runs/1/generations").len(), 6);
    let replay = json(ports.http, "/api/runs/1/replay?generation=5&index=0");
    assert!(replay["outcome"]["winner"].is_string(), "{replay}");
    let games = items(ports.http, "/api/runs/1/games?generation=5");
    assert_eq!(games.len(), 8);
    assert_eq!(games[0]["world"], serde_json::json!({"random": 5}));
    // The interrupted run: continued to the first release's result.
    assert_continues_to(ports.http, 2, &expected);
}

/// A database written by release 0.2 (commit 9f8c27a: a run with every
/// training option, killed at generation 12 of 30, and an imported genome)
/// opens after the compact-storage migration and its run continues to
/// exactly the generations and absolute fitness that release computed for
/// the same run uninterrupted.
#[test]
fn a_database_of_release_0_2_opens_and_its_run_continues() {
    let (_dir, ports, _c, expected) = open_fixture("release-0.2.0-9f8c27a");
    let imported = "cd7506844011bce61faf4f6d807e873f211274f1ed81a7f3a99e210ee5b44b4f";
    let genome = http_get(ports.http, &format!("/api/genomes/{imported}")).unwrap();
    assert!(genome.contains("evoctf-genome/1"), "{genome}");
    assert_continues_to(ports.http, 1, &expected);
}

/// A database written by release 0.3 (commit 39d3af5: a run with every
/// training option and replays every 4 generations, killed at generation
/// 10 of 30 with exhibition games waiting, and an imported genome) opens
/// after its two game tables become one, and its run continues to exactly
/// the generations and absolute fitness that release computed for the same
/// run uninterrupted; its waiting replays are played and shown.
#[test]
fn a_database_of_release_0_3_opens_and_its_run_continues() {
    let (_dir, ports, _c, expected) = open_fixture("release-0.3.0-39d3af5");
    let imported = "f5fd1c8d495334e8e15a60d4509a096885f89bf43568f462521bf79d642de522";
    let genome = http_get(ports.http, &format!("/api/genomes/{imported}")).unwrap();
    assert!(genome.contains("evoctf-genome/1"), "{genome}");
    assert_continues_to(ports.http, 1, &expected);
    // Generation 8 recorded replays (every 4th); the kill left them waiting.
    for index in 0..2 {
        let replay = json(
            ports.http,
            &format!("/api/runs/1/replay?generation=8&index={index}"),
        );
        assert!(replay["outcome"]["winner"].is_string(), "{replay}");
    }
}

/// A database of release 0.4 (commit f0afaac: robots placed by their own
/// goals, interrupted at generation 10 of 30, before engines were named)
/// opens, reads as engine 1, and its run continues to exactly the
/// generations and absolute fitness that release computed uninterrupted.
#[test]
fn a_database_of_release_0_4_opens_and_its_run_continues() {
    let (_dir, ports, _c, expected) = open_fixture("release-0.4.0-f0afaac");
    let run = json(ports.http, "/api/runs/1");
    assert_eq!(run["config"]["game"]["engine"], 1, "{run}");
    assert_eq!(run["config"]["game"]["placement"], "home", "{run}");
    assert_continues_to(ports.http, 1, &expected);
}

/// A database of the release before engine 2 became the default for new
/// runs (commit d8d4ce4): an experiment of two seeds (`FIXTURE_EXPERIMENT`,
/// which names no engine) killed with both runs at generation 2 or later.
/// Started again with the same file, it is not refused: the stored
/// experiment reads as engine 1 (migration), its runs continue on engine 1
/// to exactly what that release computed uninterrupted, statistics,
/// absolute fitness and §V-C evaluations alike.
#[test]
fn an_experiment_of_the_release_before_engine_2_continues_on_engine_1() {
    let name = "release-d8d4ce4-experiment";
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../store/tests/fixtures");
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(fixtures.join(format!("{name}.db")), &db).unwrap();
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures.join(format!("{name}.expected.json"))).unwrap(),
    )
    .unwrap();
    let file = fixtures.join(format!("{name}.toml"));
    let ports = Ports::new();
    let _c = start_coordinator(
        &db,
        &ports,
        &[
            "--experiment",
            file.to_str().unwrap(),
            "--local-workers",
            "2",
        ],
        &dir.path().join("run.log"),
    );
    let e = json(ports.http, "/api/experiments/1");
    assert_eq!(
        e["experiment"]["spec"]["config"]["game"]["engine"], 1,
        "{e}"
    );
    // Every run finished, with its evaluations and as many absolute-fitness
    // measurements as that release's (the last may be stored after the
    // run's last generation closes).
    let measured = |arms: &serde_json::Value| -> Vec<(String, usize, usize)> {
        let runs = arms.as_array().cloned().unwrap_or_default();
        let mut v: Vec<(String, usize, usize)> = runs
            .iter()
            .flat_map(|a| a["runs"].as_array().cloned().unwrap_or_default())
            .filter(|r| r["status"] == "finished")
            .map(|r| {
                let n = |k: &str| r[k].as_array().map_or(0, Vec::len);
                (r["name"].to_string(), n("absolute"), n("evaluation"))
            })
            .collect();
        v.sort();
        v
    };
    let want = measured(&expected["arms"]);
    assert_eq!(want.len(), 2, "{want:?}");
    let done = || {
        let x = json(ports.http, "/api/experiments/1/export.json");
        (measured(&x["arms"]) == want).then_some(x)
    };
    wait_for(LIMIT, || done().is_some());
    let got = done().unwrap();
    assert_eq!(got["arms"], expected["arms"]);
    for r in items(ports.http, "/api/runs") {
        assert_eq!(r["config"]["game"]["engine"], 1, "{r}");
    }
}

/// A copy of a fixture database of an earlier release opened by a
/// coordinator with two local workers, and what that release computed for
/// its interrupted run uninterrupted (`NAME.expected.json`).
fn open_fixture(name: &str) -> (tempfile::TempDir, Ports, Proc, serde_json::Value) {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../store/tests/fixtures");
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(fixtures.join(format!("{name}.db")), &db).unwrap();
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures.join(format!("{name}.expected.json"))).unwrap(),
    )
    .unwrap();
    let ports = Ports::new();
    let log = dir.path().join("run.log");
    let coordinator = start_coordinator(
        &db,
        &ports,
        &["--no-default-run", "--local-workers", "2"],
        &log,
    );
    (dir, ports, coordinator, expected)
}

/// Waits for run `id` to finish and checks its generations and absolute
/// fitness against what an earlier release computed uninterrupted.
fn assert_continues_to(port: u16, id: u32, expected: &serde_json::Value) {
    wait_for(LIMIT, || {
        http_get(port, &format!("/api/runs/{id}"))
            .ok()
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v["status"] == "finished")
    });
    let keys = [
        "generation",
        "best",
        "mean",
        "poorest",
        "wins",
        "positive",
        "champion",
    ];
    let got: Vec<serde_json::Value> = items(port, &format!("/api/runs/{id}/generations"))
        .iter()
        .map(|g| keys.iter().map(|k| (k.to_string(), g[k].clone())).collect())
        .collect();
    assert_eq!(&serde_json::Value::Array(got), &expected["generations"]);
    wait_for(LIMIT, || {
        json(port, &format!("/api/runs/{id}/absolute"))
            .as_array()
            .is_some_and(|a| a.len() == expected["absolute"].as_array().unwrap().len())
    });
    let keys = ["generation", "games", "wins", "losses", "draws"];
    let got: Vec<serde_json::Value> = json(port, &format!("/api/runs/{id}/absolute"))
        .as_array()
        .unwrap()
        .iter()
        .map(|g| keys.iter().map(|k| (k.to_string(), g[k].clone())).collect())
        .collect();
    assert_eq!(&serde_json::Value::Array(got), &expected["absolute"]);
}

/// Listening beyond loopback without a token is refused at start, for gRPC
/// (anyone could join as a worker) as for HTTP, naming the address.
#[test]
fn a_coordinator_open_to_the_network_needs_a_token() {
    let dir = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    for (flag, addr) in [
        ("--grpc", format!("0.0.0.0:{}", ports.grpc)),
        ("--http", format!("0.0.0.0:{}", ports.http)),
    ] {
        let out = std::process::Command::new(bin_dir().join("coordinator"))
            .args([
                "--db",
                dir.path().join("x.db").to_str().unwrap(),
                "--no-default-run",
            ])
            .args([flag, &addr])
            .output()
            .unwrap();
        assert!(
            !out.status.success(),
            "{flag} {addr} started without a token"
        );
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(said.contains(&addr) && said.contains("--token"), "{said}");
    }
}

/// Certificates for the TLS test, made with rcgen: a CA, a server
/// certificate it signs (for `localhost` and 127.0.0.1), and a CA that
/// signed nothing of ours.
struct Certificates {
    ca: String,
    server: String,
    key: String,
    stranger: String,
}

fn certificates() -> Certificates {
    use rcgen::{BasicConstraints, CertificateParams, IsCa, KeyPair};
    let ca_key = KeyPair::generate().unwrap();
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(rcgen::DnType::CommonName, "evoctf test CA");
    let ca = ca_params.self_signed(&ca_key).unwrap();
    let issuer = rcgen::Issuer::from_params(&ca_params, &ca_key);
    let key = KeyPair::generate().unwrap();
    let server = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])
        .unwrap()
        .signed_by(&key, &issuer)
        .unwrap();
    let stranger_key = KeyPair::generate().unwrap();
    let mut stranger = CertificateParams::new(Vec::<String>::new()).unwrap();
    stranger.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    stranger
        .distinguished_name
        .push(rcgen::DnType::CommonName, "a stranger's CA");
    let stranger = stranger.self_signed(&stranger_key).unwrap();
    Certificates {
        ca: ca.pem(),
        server: server.pem(),
        key: key.serialize_pem(),
        stranger: stranger.pem(),
    }
}

/// gRPC over TLS: a worker that trusts the coordinator's CA plays beside a
/// local worker (which reaches the service on a loopback port of its own)
/// and the run ends with the reference result; a worker that trusts
/// another CA is refused and says why; a coordinator given a bad key does
/// not start and names the files.
#[test]
fn workers_reach_a_tls_coordinator_and_a_wrong_ca_is_refused() {
    let want = reference();
    let dir = tempfile::tempdir().unwrap();
    let certs = certificates();
    let file = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path.display().to_string()
    };
    let (ca, cert, key, stranger) = (
        file("ca.pem", &certs.ca),
        file("server.pem", &certs.server),
        file("server.key", &certs.key),
        file("stranger.pem", &certs.stranger),
    );
    let bad_key = file("bad.key", "-----BEGIN PRIVATE KEY-----\nnot a key\n");

    // A bad key: the coordinator does not start, and says which files.
    let ports = Ports::new();
    let log = dir.path().join("bad-key.log");
    let args: Vec<String> = [
        "--db",
        &dir.path().join("bad.db").display().to_string(),
        "--http",
        &format!("127.0.0.1:{}", ports.http),
        "--grpc",
        &format!("127.0.0.1:{}", ports.grpc),
        "--tls-cert",
        &cert,
        "--tls-key",
        &bad_key,
        "--no-default-run",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut bad = spawn("coordinator", &args, &log);
    wait_for(Duration::from_secs(60), || {
        matches!(bad.child.try_wait(), Ok(Some(_)))
    });
    assert!(!bad.child.wait().unwrap().success());
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(
        said.contains("--tls-key") && said.contains("bad.key"),
        "{said}"
    );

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
            "1",
            "--tls-cert",
            &cert,
            "--tls-key",
            &key,
        ],
        &log,
    );
    let https = format!("https://localhost:{}", ports.grpc);
    // A worker that trusts another CA is refused, and says why.
    let wrong_log = dir.path().join("wrong-ca.log");
    let mut wrong = spawn(
        "worker",
        &[
            "--coordinator".to_string(),
            https.clone(),
            "--tls-ca".into(),
            stranger,
            "--name".into(),
            "wrong-ca".into(),
        ],
        &wrong_log,
    );
    wait_for(Duration::from_secs(60), || {
        matches!(wrong.child.try_wait(), Ok(Some(_)))
    });
    assert!(!wrong.child.wait().unwrap().success());
    let said = std::fs::read_to_string(&wrong_log).unwrap();
    assert!(
        said.contains("TLS certificate is refused: invalid peer certificate: UnknownIssuer")
            && said.contains("--tls-ca"),
        "{said}"
    );
    // --tls-ca with a plain-text address is a mistake, said at once.
    let plain_log = dir.path().join("plain.log");
    let mut plain = start_worker(&ports, &["--tls-ca", &ca], &plain_log);
    wait_for(Duration::from_secs(60), || {
        matches!(plain.child.try_wait(), Ok(Some(_)))
    });
    assert!(!plain.child.wait().unwrap().success());
    let said = std::fs::read_to_string(&plain_log).unwrap();
    assert!(said.contains("https://"), "{said}");

    let _w = spawn(
        "worker",
        &[
            "--coordinator".to_string(),
            https,
            "--tls-ca".into(),
            ca,
            "--name".into(),
            "over-tls".into(),
            "--threads".into(),
            "1".into(),
        ],
        &dir.path().join("worker.log"),
    );
    wait_finished(ports.http);
    assert_eq!(&results(ports.http, 1), want);
    // The TLS worker took part.
    let workers = json(ports.http, "/api/workers");
    let over_tls = workers["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["name"] == "over-tls")
        .unwrap_or_else(|| panic!("the TLS worker never joined: {workers}"));
    assert!(over_tls["games"].as_i64().unwrap() > 0, "{workers}");
}

/// A result acknowledged to a worker is committed: a worker's report is
/// answered, the coordinator is SIGKILLed at once, and after a restart
/// every game the answer counted has that worker's result in the store
/// (none is played again).
#[test]
fn a_result_acknowledged_survives_a_kill_right_after_the_ack() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let db = dir.path().join("ack.db");
    let ports = Ports::new();
    let log = dir.path().join("ack.log");
    // No worker of its own: only this test's worker plays. It holds the
    // operator's token, so its word counts at once.
    let args = [
        "--run-config",
        &config,
        "--local-workers",
        "0",
        "--token",
        "ack-token",
    ];
    let mut coordinator = start_coordinator(&db, &ports, &args, &log);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (reported, accepted) = rt.block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(ports.grpc_url())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let token: tonic::metadata::MetadataValue<_> = "Bearer ack-token".parse().unwrap();
        let mut client =
            proto::SchedulerClient::with_interceptor(channel, move |mut req: tonic::Request<()>| {
                req.metadata_mut().insert("authorization", token.clone());
                Ok(req)
            })
            .max_decoding_message_size(proto::MAX_MESSAGE_BYTES);
        let id = client
            .join(proto::v1::JoinRequest {
                name: "acked".into(),
                threads: 1,
                version: proto::RELEASE.into(),
                protocol: proto::PROTOCOL,
                engines: vec![1, 2],
            })
            .await
            .unwrap()
            .into_inner()
            .worker_id;
        let lease = client
            .lease(proto::v1::LeaseRequest {
                worker_id: id.clone(),
                max_games: 8,
            })
            .await
            .unwrap()
            .into_inner();
        assert!(!lease.games.is_empty(), "games to play");
        let nets: std::collections::HashMap<String, neural::Network> = lease
            .genomes
            .into_iter()
            .map(|b| {
                let genome = b.genome.unwrap().to_genome().unwrap();
                (b.hash, neural::Network::new(&genome))
            })
            .collect();
        let results: Vec<proto::v1::GameResult> =
            lease.games.iter().map(|spec| play(spec, &nets)).collect();
        let reply = client
            .report(proto::v1::ReportRequest {
                worker_id: id,
                results: results.clone(),
            })
            .await
            .unwrap()
            .into_inner();
        (results, reply.accepted)
    });
    // Killed the moment the answer arrived.
    coordinator.kill();
    assert_eq!(accepted as usize, reported.len(), "every result counted");
    let _again = start_coordinator(&db, &ports, &args, &log);
    assert_stored(ports.http, &reported);
}

/// Each of `reported` is stored, with the result it claimed.
fn assert_stored(port: u16, reported: &[proto::v1::GameResult]) {
    let stored = items(port, "/api/runs/1/games?generation=0");
    for r in reported {
        let game = stored
            .iter()
            .find(|g| g["id"] == r.game_id)
            .unwrap_or_else(|| panic!("game {} is stored", r.game_id));
        let kept: Option<arena::Outcome> = serde_json::from_value(game["result"].clone()).ok();
        assert_eq!(
            kept,
            Some(r.claimed_outcome().unwrap()),
            "game {}: the result acknowledged is the one stored",
            r.game_id
        );
    }
}

/// The same on protocol 4: a batch of results sent on the stream and
/// acknowledged as committed survives a kill of the coordinator the moment
/// the acknowledgement arrived.
#[test]
fn a_batch_acknowledged_on_the_stream_survives_a_kill_right_after_the_ack() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let db = dir.path().join("ack.db");
    let ports = Ports::new();
    let log = dir.path().join("ack.log");
    let args = [
        "--run-config",
        &config,
        "--local-workers",
        "0",
        "--token",
        "ack-token",
    ];
    let mut coordinator = start_coordinator(&db, &ports, &args, &log);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (reported, ack) = rt.block_on(async {
        let mut client =
            stream::StreamClient::open(&ports.grpc_url(), Some("ack-token"), "acked", 1, 8)
                .await
                .unwrap();
        let games = match client.next().await.unwrap() {
            Some(stream::Pushed::Games(games)) => games,
            _ => panic!("games to play first"),
        };
        let results: Vec<proto::v1::GameResult> = games.iter().map(|g| client.play(g)).collect();
        let batch = client.report(results.clone(), 0).await.unwrap();
        let ack = client.ack().await.unwrap();
        assert_eq!(ack.batch, batch);
        (results, ack)
    });
    // Killed the moment the acknowledgement arrived.
    coordinator.kill();
    assert_eq!(
        (ack.committed as usize, ack.rejected.len()),
        (reported.len(), 0),
        "every result committed: {ack:?}"
    );
    let _again = start_coordinator(&db, &ports, &args, &log);
    assert_stored(ports.http, &reported);
}

/// A worker that keeps its stream open but says nothing (wedged, or
/// SIGSTOPped while its connection lives) loses its games when its leases
/// run out, as on protocol 3: the session renews them only while it hears
/// from the worker.
#[test]
fn a_silent_worker_on_an_open_stream_loses_its_games_when_its_leases_run_out() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let ports = Ports::new();
    let log = dir.path().join("silent.log");
    let args = [
        "--run-config",
        &config,
        "--local-workers",
        "0",
        "--token",
        "silent-token",
        "--lease-seconds",
        "2",
    ];
    let _coordinator = start_coordinator(&dir.path().join("silent.db"), &ports, &args, &log);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (held, expired) = rt.block_on(async {
        let mut silent =
            stream::StreamClient::open(&ports.grpc_url(), Some("silent-token"), "silent", 1, 4)
                .await
                .unwrap();
        let held = match silent.next().await.unwrap() {
            Some(stream::Pushed::Games(games)) => games.len(),
            _ => panic!("games pushed first"),
        };
        // Three seconds of silence on an open stream: past its 2 s lease.
        tokio::time::sleep(Duration::from_secs(3)).await;
        let expired = metric(ports.http, "evoctf_leases_expired_total");
        drop(silent);
        (held, expired)
    });
    assert!(held > 0);
    assert_eq!(
        expired as usize, held,
        "each game it held ran out while its stream was open"
    );
}

/// Extending a finished run (`PATCH /api/runs/{id} {"generations": N}`)
/// goes on as if it had been planned that long: 4 + 3 generations give the
/// statistics, champions and absolute fitness of a run planned for 7, also
/// with the coordinator killed the moment the extension was answered.
#[test]
fn an_extended_run_ends_as_one_planned_that_long() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("extend.db");
    let ports = Ports::new();
    let log = dir.path().join("extend.log");
    let args = ["--no-default-run", "--local-workers", "2"];
    let mut coordinator = start_coordinator(&db, &ports, &args, &log);
    let config = |generations: u32| {
        serde_json::json!({
            "name": format!("planned {generations}"), "seed": 5, "population": 4,
            "generations": generations, "replays_every": 2, "game": {"max_ticks": 150},
            "absolute_fitness": {"every": 2, "games": 4},
            "training": {"hall_of_fame": {"size": 2, "every": 1, "opponents": 1}},
        })
        .to_string()
    };
    let create = |body: String| {
        let (status, body) = http(ports.http, "POST", "/api/runs", Some(&body)).unwrap();
        assert_eq!(status, 201, "{body}");
    };
    create(config(4));
    let status = |id: u32| json(ports.http, &format!("/api/runs/{id}"))["status"].clone();
    let absolute = |id: u32| -> Vec<serde_json::Value> {
        let keys = ["generation", "games", "wins", "losses", "draws"];
        json(ports.http, &format!("/api/runs/{id}/absolute"))
            .as_array()
            .unwrap()
            .iter()
            .map(|a| keys.iter().map(|k| (k.to_string(), a[k].clone())).collect())
            .collect()
    };
    wait_for(LIMIT, || status(1) == "finished" && absolute(1).len() == 2);
    let (code, body) = http(
        ports.http,
        "PATCH",
        "/api/runs/1",
        Some(r#"{"generations": 7}"#),
    )
    .unwrap();
    assert_eq!(code, 200, "{body}");
    coordinator.kill();
    let _coordinator = start_coordinator(&db, &ports, &args, &log);
    let run = json(ports.http, "/api/runs/1");
    assert_eq!(
        (
            &run["generations"],
            &run["extended_from"],
            &run["config"]["generations"]
        ),
        (
            &serde_json::json!(7),
            &serde_json::json!(4),
            &serde_json::json!(4)
        ),
        "{run}"
    );
    create(config(7));
    wait_for(LIMIT, || {
        status(1) == "finished"
            && status(2) == "finished"
            && absolute(1).len() == 3
            && absolute(2).len() == 3
    });
    let (extended, planned) = (results(ports.http, 1), results(ports.http, 2));
    assert!(
        extended.0 == planned.0,
        "the generations of the extended run and the planned one differ"
    );
    let genome = |json: &str| neural::Genome::from_json(json).expect("a champion");
    assert!(
        genome(&extended.1) == genome(&planned.1),
        "the champions differ"
    );
    assert_eq!(absolute(1), absolute(2));
    let reference = evolution::RunConfig::parse(&config(7), evolution::config::Format::Json)
        .expect("a valid configuration");
    let mut reference = evolution::Run::new(reference, &[]).unwrap();
    reference.run_to_end(2).unwrap();
    assert_same_as_run(ports.http, 1, &reference);
    // A finished run is extended, not shortened; a planned length is
    // checked as a created one.
    for (body, code_wanted, want) in [
        (r#"{"generations": 7}"#, 409, "not shortened"),
        (r#"{"generations": 0}"#, 400, "generations"),
        (r#"{"generations": 2000000}"#, 400, "generations"),
    ] {
        let (code, text) = http(ports.http, "PATCH", "/api/runs/1", Some(body)).unwrap();
        assert_eq!(code, code_wanted, "{text}");
        assert!(text.contains(want), "{text}");
    }
}

/// An experiment from a file (`coordinator --experiment`): its runs end as
/// in-process runs of their configurations do, each champion's §V-C
/// evaluation (own world and unseen, as exhibition games through the
/// workers) is the tally `evoctf experiment` computes with the same
/// evaluation seed, and starting again on the same file starts nothing
/// new; a file asking for it otherwise is refused.
#[test]
fn an_experiment_from_a_file_evaluates_its_champions_as_in_process() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("experiment.db");
    let file = dir.path().join("tiny.toml");
    let text = "name = \"tiny\"\nseeds = [1, 2]\nunseen = [\"open\"]\ngames = 10\n\
                [config]\npopulation = 4\ngenerations = 3\n[config.game]\nmax_ticks = 120\n";
    std::fs::write(&file, text).unwrap();
    let spec = evolution::experiment::ExperimentSpec::parse(text, evolution::config::Format::Toml)
        .unwrap();
    let ports = Ports::new();
    let log = dir.path().join("experiment.log");
    let args = [
        "--experiment",
        file.to_str().unwrap(),
        "--local-workers",
        "2",
    ];
    let mut coordinator = start_coordinator(&db, &ports, &args, &log);
    let export = || json(ports.http, "/api/experiments/1/export.json");
    wait_for(LIMIT, || {
        let e = export();
        let runs: Vec<serde_json::Value> =
            e["arms"][0]["runs"].as_array().cloned().unwrap_or_default();
        runs.len() == 2
            && runs
                .iter()
                .all(|r| r["evaluation"].as_array().is_some_and(|v| v.len() == 2))
    });
    let e = export();
    for (i, planned) in spec.runs().unwrap().into_iter().enumerate() {
        let run = &e["arms"][0]["runs"][i];
        assert_eq!(run["name"], planned.config.name);
        let id = run["id"].as_u64().unwrap() as u32;
        let config = planned.config.clone();
        let mut reference = evolution::Run::new(config.clone(), &[]).unwrap();
        reference.run_to_end(2).unwrap();
        assert_same_as_run(ports.http, id, &reference);
        let champion = neural::Network::new(&reference.champion().unwrap().genome);
        let worlds = [config.world.clone(), "open".parse().unwrap()];
        for (k, world) in worlds.iter().enumerate() {
            let arena = arena::Arena::new(arena::World::from_spec(world).unwrap());
            let mut tally = arena::evaluation::Tally::default();
            for g in 0..10 {
                let (side, outcome) = arena::evaluation::play_evaluation_game(
                    &arena,
                    &config.game,
                    arena::Controller::Network(&champion),
                    arena::Controller::KnowledgeBased,
                    spec.eval_seed,
                    g,
                )
                .unwrap();
                tally.add(&outcome, side);
            }
            let got = &run["evaluation"][k];
            assert_eq!(got["trained"], k == 0);
            assert_eq!(
                (
                    got["wins"].as_u64(),
                    got["losses"].as_u64(),
                    got["draws"].as_u64()
                ),
                (
                    Some(u64::from(tally.wins)),
                    Some(u64::from(tally.losses)),
                    Some(u64::from(tally.draws))
                ),
                "run {id}, world {k}"
            );
        }
    }
    // Again on the same file: the same experiment, nothing new.
    coordinator.kill();
    let _again = start_coordinator(&db, &ports, &args, &log);
    assert_eq!(json(ports.http, "/api/experiments")["total"], 1);
    assert_eq!(json(ports.http, "/api/runs")["total"], 2);
    // The page draws its arms and Fig. 8 with the evaluation.
    let page = http_get(ports.http, "/experiments/1").unwrap();
    assert!(
        page.contains("tiny, own world") && page.contains("tiny, unseen"),
        "{page}"
    );
    // The same name asked for otherwise: refused, naming what differs.
    let other = dir.path().join("other.toml");
    std::fs::write(&other, text.replace("games = 10", "games = 20")).unwrap();
    let stderr = coordinator_refuses(&db, &["--experiment", other.to_str().unwrap()]);
    assert!(
        stderr.contains("asked for otherwise (games differ)"),
        "{stderr}"
    );
}

/// `coordinator --run-config FILE --set KEY=VALUE`: the run is created with
/// the value set; the same file without it describes another run, which is
/// refused with the difference named. `--set` with both kinds of file, or
/// a key the configuration lacks, is refused before anything starts.
#[test]
fn a_run_config_takes_overrides_and_is_compared_with_them() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("set.db");
    let file = dir.path().join("small.toml");
    std::fs::write(&file, "name = \"small\"\npopulation = 4\ngenerations = 2\n").unwrap();
    let ports = Ports::new();
    let log = dir.path().join("set.log");
    let path = file.to_str().unwrap();
    let c = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            path,
            "--set",
            "population=6",
            "--set",
            "game.placement=home",
            "--local-workers",
            "0",
        ],
        &log,
    );
    let run = json(ports.http, "/api/runs/1");
    assert_eq!(
        (
            &run["config"]["population"],
            &run["config"]["game"]["placement"]
        ),
        (&serde_json::json!(6), &serde_json::json!("home"))
    );
    drop(c);
    let start = |args: &[&str]| coordinator_refuses(&db, args);
    let stderr = start(&["--run-config", path]);
    assert!(
        stderr.contains("population: 6 stored, 4 in the file"),
        "{stderr}"
    );
    let stderr = start(&["--run-config", path, "--set", "populaton=6"]);
    assert!(stderr.contains("populaton"), "{stderr}");
    let stderr = start(&["--set", "population=6"]);
    assert!(
        stderr.contains("--set overrides a value of one kind of file"),
        "{stderr}"
    );
}

/// A `--run-config` file that leaves the engine unsaid continues a stored
/// run on the engine it was created with (a run of an earlier release is
/// engine 1, while a new run gets engine 2); one that names another engine
/// is refused, naming it.
#[test]
fn a_file_without_an_engine_continues_its_run_on_its_engine() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("engine.db");
    let file = dir.path().join("e.toml");
    let text = "name = \"e\"\npopulation = 4\ngenerations = 2\n[game]\nmax_ticks = 50\n";
    std::fs::write(&file, format!("{text}engine = 1\n")).unwrap();
    let path = file.to_str().unwrap();
    let ports = Ports::new();
    let args = ["--run-config", path, "--local-workers", "0"];
    let c = start_coordinator(&db, &ports, &args, &dir.path().join("1.log"));
    assert_eq!(
        json(ports.http, "/api/runs/1")["config"]["game"]["engine"],
        1
    );
    drop(c);
    // The engine left out: the stored run goes on, on engine 1.
    std::fs::write(&file, text).unwrap();
    let ports = Ports::new();
    let c = start_coordinator(&db, &ports, &args, &dir.path().join("2.log"));
    let runs = items(ports.http, "/api/runs");
    assert_eq!(runs.len(), 1, "{runs:?}");
    assert_eq!(runs[0]["config"]["game"]["engine"], 1);
    // A run of another name from a file without an engine: engine 2.
    let (status, body) = http(
        ports.http,
        "POST",
        "/api/runs",
        Some(r#"{"name": "new", "population": 4, "generations": 2}"#),
    )
    .unwrap();
    assert_eq!(status, 201, "{body}");
    assert_eq!(
        json(ports.http, "/api/runs/2")["config"]["game"]["engine"],
        2
    );
    drop(c);
    std::fs::write(&file, format!("{text}engine = 2\n")).unwrap();
    let stderr = coordinator_refuses(&db, &["--run-config", path]);
    assert!(
        stderr.contains("game.engine: 1 stored, 2 in the file"),
        "{stderr}"
    );
}

/// `coordinator --experiment FILE --set KEY=VALUE`: the override changes
/// every run of the experiment, as if the file said it; the same file
/// without it afterwards is another experiment of that name, and refused.
#[test]
fn an_experiment_file_takes_overrides() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("xset.db");
    let file = dir.path().join("x.toml");
    std::fs::write(
        &file,
        "name = \"x\"\nseeds = [1, 2]\n[config]\npopulation = 4\ngenerations = 2\n",
    )
    .unwrap();
    let ports = Ports::new();
    let log = dir.path().join("xset.log");
    let path = file.to_str().unwrap();
    let c = start_coordinator(
        &db,
        &ports,
        &[
            "--experiment",
            path,
            "--set",
            "config.population=6",
            "--local-workers",
            "0",
        ],
        &log,
    );
    let runs = items(ports.http, "/api/runs");
    assert_eq!(runs.len(), 2, "{runs:?}");
    for r in &runs {
        assert_eq!(r["config"]["population"], 6, "{r}");
    }
    drop(c);
    let stderr = coordinator_refuses(&db, &["--experiment", path]);
    assert!(
        stderr.contains(path) && stderr.contains("(config.population differ)"),
        "{stderr}"
    );
    let stderr = coordinator_refuses(&db, &["--experiment", path, "--set", "config.populaton=6"]);
    assert!(stderr.contains("populaton"), "{stderr}");
}

/// `POST /api/runs/{id}/fork`: a fork at generation 3 with no change goes
/// on exactly as its run did (its inherited generations included); one
/// with a change inherits the history before it and goes its own way; what
/// would make the population meaningless is refused.
#[test]
fn a_fork_goes_on_from_its_generation() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("fork.db");
    let ports = Ports::new();
    let log = dir.path().join("fork.log");
    let _c = start_coordinator(
        &db,
        &ports,
        &["--no-default-run", "--local-workers", "2"],
        &log,
    );
    let body = r#"{"name": "source", "seed": 6, "population": 4, "generations": 6, "game": {"max_ticks": 150},
        "absolute_fitness": {"every": 2, "games": 4},
        "training": {"hall_of_fame": {"size": 2, "every": 1, "opponents": 1}}}"#;
    let (status, text) = http(ports.http, "POST", "/api/runs", Some(body)).unwrap();
    assert_eq!(status, 201, "{text}");
    let finished = |id: u32| json(ports.http, &format!("/api/runs/{id}"))["status"] == "finished";
    let absolute = |id: u32| -> Vec<serde_json::Value> {
        json(ports.http, &format!("/api/runs/{id}/absolute"))
            .as_array()
            .cloned()
            .unwrap_or_default()
    };
    wait_for(LIMIT, || finished(1) && absolute(1).len() == 3);
    let fork = |body: &str| http(ports.http, "POST", "/api/runs/1/fork", Some(body)).unwrap();
    let (status, text) = fork(r#"{"generation": 3}"#);
    assert_eq!(status, 201, "{text}");
    let same: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        same["forked_from"],
        serde_json::json!({"run": 1, "generation": 3})
    );
    assert_eq!(
        same["generations_done"], 3,
        "the generations before 3 are inherited"
    );
    let (status, text) = fork(
        r#"{"generation": 2, "config": {"mutation": {"weight_rate": 0.4}}, "name": "wilder"}"#,
    );
    assert_eq!(status, 201, "{text}");
    wait_for(LIMIT, || {
        finished(2) && finished(3) && absolute(2).len() == 3
    });
    let (source, copy) = (results(ports.http, 1), results(ports.http, 2));
    assert!(
        source.0 == copy.0,
        "a fork without a change is its run again"
    );
    let genome = |json: &str| neural::Genome::from_json(json).expect("a champion");
    assert!(genome(&source.1) == genome(&copy.1));
    assert_eq!(absolute(1), absolute(2));
    let wilder = results(ports.http, 3);
    assert_eq!(wilder.0.len(), 6);
    assert!(
        wilder.0[..2] == source.0[..2],
        "the history before generation 2 is inherited"
    );
    assert_eq!(
        json(ports.http, "/api/runs/3")["config"]["mutation"]["weight_rate"],
        0.4
    );
    for (body, code, names) in [
        (
            r#"{"generation": 2, "config": {"population": 6}}"#,
            400,
            "population",
        ),
        (
            r#"{"generation": 2, "config": {"game": {"sensor_sectors": 10}}}"#,
            400,
            "game.sensor_sectors",
        ),
        (
            r#"{"generation": 2, "config": {"game": {"robots_per_team": 2}}}"#,
            400,
            "game.robots_per_team",
        ),
        (r#"{"generation": 6}"#, 400, "generations"),
        (
            r#"{"generation": 6, "config": {"generations": 10}}"#,
            409,
            "no population of generation 6",
        ),
        (
            r#"{"generation": 1, "config": {"populaton": 4}}"#,
            400,
            "populaton",
        ),
    ] {
        let (status, text) = fork(body);
        assert_eq!(status, code, "{body}: {text}");
        assert!(text.contains(names), "{body}: {text}");
    }
}
