//! Bad input on the gRPC service, call by call (`SchedulerService`
//! in-process on a real store): each is refused with a status or a
//! rejection that names the problem, refused results are counted, and none
//! disturbs the run: the game a liar held still takes an honest result.

use coordinator::grpc::SchedulerService;
use coordinator::service::Coordinator;
use coordinator::store::Store;
use proto::{Scheduler, v1};
use std::sync::atomic::Ordering;
use std::time::Duration;
use tonic::{Code, Request};

async fn service() -> (SchedulerService, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("g.db")).await.unwrap();
    let coordinator = Coordinator::load(store, Duration::from_secs(30))
        .await
        .unwrap();
    let config = serde_json::from_str(
        r#"{"name": "g", "population": 4, "generations": 2, "game": {"max_ticks": 50, "engine": 1}}"#,
    )
    .unwrap();
    coordinator.create_run(config).await.unwrap();
    // The unary calls never read `stopping` (only a session drains on it).
    let stopping = tokio::sync::watch::channel(false).1;
    (
        SchedulerService {
            coordinator,
            stopping,
        },
        dir,
    )
}

/// [`service`] with a second run, "g2", on engine 2 beside "g" on engine 1.
async fn service_with_both_engines() -> (SchedulerService, tempfile::TempDir) {
    let (s, dir) = service().await;
    let config = serde_json::from_str(
        r#"{"name": "g2", "population": 4, "generations": 2, "game": {"max_ticks": 50, "engine": 2}}"#,
    )
    .unwrap();
    s.coordinator.create_run(config).await.unwrap();
    (s, dir)
}

async fn join(s: &SchedulerService, name: &str) -> String {
    s.join(Request::new(v1::JoinRequest {
        name: name.into(),
        threads: 1,
        version: proto::RELEASE.into(),
        protocol: proto::PROTOCOL,
        engines: vec![1, 2],
    }))
    .await
    .unwrap()
    .into_inner()
    .worker_id
}

fn stats(d: f32) -> Option<v1::TeamStats> {
    Some(v1::TeamStats {
        best_distance: d,
        stuck: false,
        saturated: false,
    })
}

fn result(game_id: i64) -> v1::GameResult {
    v1::GameResult {
        game_id,
        winner: v1::Winner::Red as i32,
        ticks: 50,
        red: stats(0.5),
        green: stats(0.5),
        replay: vec![],
    }
}

async fn report(
    s: &SchedulerService,
    worker: &str,
    results: Vec<v1::GameResult>,
) -> Result<v1::ReportReply, tonic::Status> {
    s.report(Request::new(v1::ReportRequest {
        worker_id: worker.into(),
        results,
    }))
    .await
    .map(|r| r.into_inner())
}

#[tokio::test]
async fn unknown_workers_are_told_to_join_again() {
    let (s, _dir) = service().await;
    let lease = s
        .lease(Request::new(v1::LeaseRequest {
            worker_id: "w999".into(),
            max_games: 1,
        }))
        .await
        .unwrap_err();
    assert_eq!(lease.code(), Code::NotFound);
    assert_eq!(lease.message(), "unknown worker: join again");
    let r = report(&s, "w999", vec![result(1)]).await.unwrap_err();
    assert_eq!(
        (r.code(), r.message()),
        (Code::NotFound, "unknown worker: join again")
    );
    let hb = s
        .heartbeat(Request::new(v1::HeartbeatRequest {
            worker_id: "nobody".into(),
        }))
        .await
        .unwrap()
        .into_inner();
    assert!(!hb.known);
}

#[tokio::test]
async fn bad_joins_are_refused_naming_the_field() {
    let (s, _dir) = service().await;
    for (threads, protocol, name, code, want) in [
        (
            0,
            proto::PROTOCOL,
            "a",
            Code::InvalidArgument,
            "threads: must be within 1..=4096",
        ),
        (
            u32::MAX,
            proto::PROTOCOL,
            "a",
            Code::InvalidArgument,
            "threads",
        ),
        (
            1,
            99,
            "a",
            Code::PermissionDenied,
            "protocol: this coordinator speaks worker protocols 2..=4, the worker protocol 99: it is newer than this coordinator (the worker's version \"0.1.0\")",
        ),
        (
            1,
            proto::PROTOCOL,
            &"n".repeat(10_000),
            Code::InvalidArgument,
            "name: at most 256 bytes",
        ),
        (
            1,
            proto::PROTOCOL,
            "",
            Code::InvalidArgument,
            "name: must not be empty",
        ),
        (
            1,
            proto::PROTOCOL,
            "  ",
            Code::InvalidArgument,
            "name: must not be empty",
        ),
        (
            1,
            proto::PROTOCOL,
            "rack-1\nERROR forged",
            Code::InvalidArgument,
            "name: must be printable, found the control character '\\n'",
        ),
        (
            1,
            proto::PROTOCOL,
            "bell\u{7}",
            Code::InvalidArgument,
            "name: must be printable",
        ),
    ] {
        let e = s
            .join(Request::new(v1::JoinRequest {
                name: name.into(),
                threads,
                version: proto::RELEASE.into(),
                protocol,
                engines: vec![1, 2],
            }))
            .await
            .unwrap_err();
        assert_eq!(e.code(), code, "{e:?}");
        assert!(e.message().starts_with(want), "{}", e.message());
    }
    // A worker of this protocol that names no engine this coordinator has.
    let e = s
        .join(Request::new(v1::JoinRequest {
            name: "future".into(),
            threads: 1,
            version: proto::RELEASE.into(),
            protocol: proto::PROTOCOL,
            engines: vec![7],
        }))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    assert!(
        e.message().starts_with(
            "engines: the worker names none that this coordinator has (1, 2, 3), found [7]"
        ),
        "{}",
        e.message()
    );
}

/// What a worker of release 0.3 (commit 8be344e) sends when it joins, byte
/// for byte: its JoinRequest has no protocol field (name "old", 2 threads,
/// version "0.1.0"). It speaks protocol 1 and is refused, with a status its
/// client stops on (PermissionDenied: it printed "the coordinator refused
/// this worker: …" and exited, run by hand against this coordinator).
#[tokio::test]
async fn a_worker_of_release_0_3_is_refused_at_join() {
    use prost::Message;
    const RELEASE_0_3_JOIN: &[u8] = b"\x0a\x03old\x10\x02\x1a\x050.1.0";
    let (s, _dir) = service().await;
    let old = v1::JoinRequest::decode(RELEASE_0_3_JOIN).unwrap();
    assert_eq!(old.protocol, 0, "release 0.3 sent no protocol");
    let e = s.join(Request::new(old)).await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    assert_eq!(
        e.message(),
        "protocol: this coordinator speaks worker protocols 2..=4, the worker protocol 1: its game specs say less than this coordinator's games need (protocol 2 added where robots start), so it would play some games wrongly (the worker's version \"0.1.0\"); run a worker built from the coordinator's release"
    );
    // This release's worker joins.
    join(&s, "new").await;
}

/// What a worker of release 0.4 (commit f0afaac, protocol 2) sends when it
/// joins, byte for byte (name "old", 2 threads, version "0.1.0", protocol
/// 2, and no engines: it has engine 1 alone). It joins, and is leased
/// engine-1 games only, while a worker of this release is leased the
/// engine-2 run's games too. (Run by hand with that release's worker binary
/// against this coordinator, it played run "g" and never a game of "g2".)
#[tokio::test]
async fn a_worker_of_release_0_4_is_leased_only_engine_1_games() {
    use prost::Message;
    const RELEASE_0_4_JOIN: &[u8] = b"\x0a\x03old\x10\x02\x1a\x050.1.0\x20\x02";
    let (s, _dir) = service_with_both_engines().await;
    let old = v1::JoinRequest::decode(RELEASE_0_4_JOIN).unwrap();
    assert_eq!((old.protocol, old.engines.len()), (2, 0));
    let old = s
        .join(Request::new(old))
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let new = join(&s, "new").await;
    let engines = |worker: String| {
        let s = &s;
        async move {
            let lease = s
                .lease(Request::new(v1::LeaseRequest {
                    worker_id: worker,
                    max_games: 8,
                }))
                .await
                .unwrap()
                .into_inner();
            lease.games.iter().map(|g| g.engine).collect::<Vec<_>>()
        }
    };
    let of_old = engines(old).await;
    assert!(
        !of_old.is_empty() && of_old.iter().all(|&e| e == 1),
        "{of_old:?}"
    );
    let of_new = engines(new).await;
    assert!(of_new.contains(&2), "{of_new:?}");
}

/// What a worker of release 0.5 (commit aeb776d, protocol 3, the release
/// before this one) sends when it joins, byte for byte (name "old", 2
/// threads, version "0.1.0", protocol 3, engines 1 and 2). It joins with
/// the unary calls, is leased games of both engines, and its results are
/// taken. (Run by hand, that release's worker binary played a run of this
/// coordinator to its end with the same generations as this release's
/// worker, and this release's worker against that release's coordinator
/// fell back to protocol 3 and did the same.)
#[tokio::test]
async fn a_worker_of_the_release_before_joins_with_the_unary_calls_and_plays() {
    use prost::Message;
    const RELEASE_0_5_JOIN: &[u8] = b"\x0a\x03old\x10\x02\x1a\x050.1.0\x20\x03\x2a\x02\x01\x02";
    let (s, _dir) = service_with_both_engines().await;
    let old = v1::JoinRequest::decode(RELEASE_0_5_JOIN).unwrap();
    assert_eq!((old.protocol, old.engines.as_slice()), (3, &[1, 2][..]));
    let old = s
        .join(Request::new(old))
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let lease = s
        .lease(Request::new(v1::LeaseRequest {
            worker_id: old.clone(),
            max_games: 64,
        }))
        .await
        .unwrap()
        .into_inner();
    let engines: std::collections::BTreeSet<u32> = lease.games.iter().map(|g| g.engine).collect();
    assert_eq!(engines.into_iter().collect::<Vec<_>>(), [1, 2]);
    let nets: std::collections::HashMap<String, neural::Network> = lease
        .genomes
        .into_iter()
        .map(|b| {
            let genome = b.genome.unwrap().to_genome().unwrap();
            (b.hash, neural::Network::new(&genome))
        })
        .collect();
    let results: Vec<v1::GameResult> = lease
        .games
        .iter()
        .map(|spec| {
            let world = arena::World::from_spec(&spec.world_spec().unwrap()).unwrap();
            let side = |h: &str| match nets.get(h) {
                Some(n) => arena::Controller::Network(n),
                None => arena::Controller::KnowledgeBased,
            };
            let game = arena::Game::new(
                &world,
                &spec.game_config().unwrap(),
                side(&spec.red),
                side(&spec.green),
                spec.seed,
            )
            .unwrap();
            v1::GameResult::from_outcome(spec.game_id, &game.run(), Vec::new())
        })
        .collect();
    let reply = s
        .report(Request::new(v1::ReportRequest {
            worker_id: old,
            results: results.clone(),
        }))
        .await
        .unwrap()
        .into_inner();
    assert!(reply.rejected.is_empty(), "{:?}", reply.rejected);
    assert_eq!(reply.accepted as usize, results.len(), "{reply:?}");
}

#[tokio::test]
async fn oversized_repeated_fields_are_refused_before_any_work() {
    let (s, _dir) = service().await;
    let w = join(&s, "flood").await;
    let e = report(&s, &w, vec![result(1); 1_000_000])
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(
        e.message(),
        "results: at most 4096 per report, found 1000000"
    );
    let e = s
        .fetch_genomes(Request::new(v1::FetchGenomesRequest {
            hashes: vec!["0".repeat(64); 1_000_000],
        }))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(e.message(), "hashes: at most 4096 per call");
    let e = s
        .fetch_genomes(Request::new(v1::FetchGenomesRequest {
            hashes: vec!["not a hash".into()],
        }))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound, "{e:?}");
    // The first name missing in the request's order is the one named,
    // whether it is a well-formed id of no genome or no id at all.
    let absent = "0".repeat(64);
    let e = s
        .fetch_genomes(Request::new(v1::FetchGenomesRequest {
            hashes: vec![absent.clone(), "not a hash".into()],
        }))
        .await
        .unwrap_err();
    assert_eq!(
        (e.code(), e.message()),
        (Code::NotFound, format!("no genome {absent}").as_str())
    );
}

#[tokio::test]
async fn bad_results_are_rejected_counted_and_change_nothing() {
    let (s, _dir) = service().await;
    let liar = join(&s, "liar").await;
    let honest = join(&s, "honest").await;
    let lease = s
        .lease(Request::new(v1::LeaseRequest {
            worker_id: liar.clone(),
            max_games: 1,
        }))
        .await
        .unwrap()
        .into_inner();
    let game = lease.games[0].game_id;
    let counted = || s.coordinator.counters.rejected.load(Ordering::Relaxed);
    let before = counted();

    let bad = |f: &dyn Fn(&mut v1::GameResult)| {
        let mut r = result(game);
        f(&mut r);
        r
    };
    let cases: Vec<(v1::GameResult, &str)> = vec![
        (
            bad(&|r| r.winner = 99),
            "winner: 99 is not red, green or draw",
        ),
        (
            bad(&|r| r.winner = 0),
            "winner: 0 is not red, green or draw",
        ),
        (bad(&|r| r.ticks = 0), "ticks: 0 is outside 1..=50"),
        (
            bad(&|r| r.ticks = u32::MAX),
            "ticks: 4294967295 is outside 1..=50",
        ),
        (
            bad(&|r| r.red = stats(f32::NAN)),
            "red: best_distance NaN is not a distance",
        ),
        (
            bad(&|r| r.green = stats(-1.0)),
            "green: best_distance -1 is not a distance",
        ),
        (
            bad(&|r| r.red = stats(1e30)),
            "red: best_distance 1000000000000000000000000000000 is not",
        ),
        (bad(&|r| r.green = None), "green: missing"),
        (result(999_999), "unknown game or not leased to this worker"),
        (result(-999_999), "unknown game"),
    ];
    let n = cases.len() as u64;
    let reply = report(&s, &liar, cases.iter().map(|(r, _)| r.clone()).collect())
        .await
        .unwrap();
    assert_eq!(reply.accepted, 0);
    assert_eq!(reply.rejected.len(), cases.len());
    for (rejection, (_, want)) in reply.rejected.iter().zip(&cases) {
        assert!(
            rejection.reason.starts_with(want),
            "{} does not start with {want}",
            rejection.reason
        );
    }
    assert_eq!(counted() - before, n, "every refused result is counted");

    // The game is still the liar's to play; another worker cannot report it.
    let reply = report(&s, &honest, vec![result(game)]).await.unwrap();
    assert_eq!(reply.accepted, 0);
    assert!(reply.rejected[0].reason.contains("not leased"), "{reply:?}");
    // A sound result for it is taken, once.
    let reply = report(&s, &liar, vec![result(game)]).await.unwrap();
    assert_eq!((reply.accepted, reply.rejected.len()), (1, 0), "{reply:?}");
}

/// A worker speaks only for itself: worker ids are no secret (the API
/// lists them), so a call for a worker that joined with another
/// credential (or with none) is refused, and a revoked credential's worker
/// is cut off.
#[tokio::test]
async fn a_call_for_a_worker_of_another_credential_is_refused() {
    use coordinator::grpc::Identity;
    use coordinator::service::credentials::Credential;
    let (s, _dir) = service().await;
    s.coordinator
        .issue_credential("rack-1", false)
        .await
        .unwrap();
    let rack = || {
        Identity(Credential {
            name: "rack-1".into(),
            pool: false,
        })
    };
    let with = |identity: Option<Identity>, worker: &str| {
        let mut r = Request::new(v1::LeaseRequest {
            worker_id: worker.into(),
            max_games: 1,
        });
        if let Some(i) = identity {
            r.extensions_mut().insert(i);
        }
        r
    };
    let mut joined = Request::new(v1::JoinRequest {
        name: "whatever-it-says".into(),
        threads: 1,
        version: proto::RELEASE.into(),
        protocol: proto::PROTOCOL,
        engines: vec![1, 2],
    });
    joined.extensions_mut().insert(rack());
    let a = s.join(joined).await.unwrap().into_inner().worker_id;
    let b = join(&s, "shared-token").await;
    // Each for itself, and no other.
    assert!(s.lease(with(Some(rack()), &a)).await.is_ok());
    assert!(s.lease(with(None, &b)).await.is_ok());
    for (identity, worker) in [(None, &a), (Some(rack()), &b)] {
        let e = s.lease(with(identity, worker)).await.unwrap_err();
        assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
        assert!(e.message().contains("only call for itself"), "{e:?}");
    }
    // Stored under its credential's name, whatever it called itself.
    let names: Vec<String> = s
        .coordinator
        .workers()
        .await
        .unwrap()
        .into_iter()
        .map(|w| w.name)
        .collect();
    assert!(names.contains(&"rack-1".to_string()), "{names:?}");
    // Revoked: its worker is cut off.
    s.coordinator.revoke_credential("rack-1").await.unwrap();
    let e = s.lease(with(Some(rack()), &a)).await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    assert!(!s.coordinator.knows(&coordinator::game::WorkerId::new(a)));
}
