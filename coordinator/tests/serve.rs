//! The whole service in this process: `coordinator::serve` on ports of the
//! test's own, with a local worker through the real gRPC path, a run from
//! a configuration to its end, the REST API read over a socket, and a
//! clean shutdown that stores what is in hand.

mod common;

use coordinator::serve::{Config, Listeners, ReadAccess, RunFile, Start, serve};
use coordinator::service::Verification;
use coordinator::store::{Store, Synchronous};
use evolution::RunConfig;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// GET `path` from the REST API on `port`; the body.
async fn get(port: u16, path: &str) -> std::io::Result<String> {
    let mut s = tokio::net::TcpStream::connect(("127.0.0.1", port)).await?;
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n").as_bytes())
        .await?;
    let mut text = String::new();
    s.read_to_string(&mut text).await?;
    Ok(text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default())
}

fn small() -> RunConfig {
    let mut c: RunConfig = serde_json::from_str(
        r#"{"population": 4, "generations": 3, "game": {"max_ticks": 50}, "replays": false,
            "absolute_fitness": {"every": 0}}"#,
    )
    .unwrap();
    c.name = "in-process".into();
    c
}

/// The service's configuration for these tests: a database in `db`, one
/// local worker, `start`; the rest as a user's defaults.
fn config(db: std::path::PathBuf, start: Start) -> Config {
    Config {
        db,
        synchronous: Synchronous::Normal,
        lease: Duration::from_secs(30),
        verification: Verification::default(),
        token: None,
        reads: Default::default(),
        scrape_token: None,
        tls: None,
        memory_limit: None,
        local_workers: 1,
        start,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_whole_service_serves_a_run_to_its_end_on_ports_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let any = "127.0.0.1:0".parse().unwrap();
    let listeners = Listeners::bind(any, any).await.unwrap();
    let http = listeners.http.local_addr().unwrap().port();
    let config = config(
        db.clone(),
        Start {
            run: Some(RunFile {
                path: "small.toml".into(),
                config: small(),
                names_engine: true,
            }),
            experiments: Vec::new(),
            default_run: true,
        },
    );
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let service = tokio::spawn(serve(config, listeners, async {
        let _ = stopped.await;
    }));
    let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
    loop {
        let run = get(http, "/api/runs/1").await.unwrap_or_default();
        if run.contains(r#""status":"finished""#) {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "the run did not finish: {run}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Only the run of the file: no default run beside it.
    let runs = get(http, "/api/runs").await.unwrap();
    assert!(runs.contains(r#""total":1"#), "{runs}");
    stop.send(()).unwrap();
    service.await.unwrap().unwrap();
    // It ended as the same run in-process, and the store is closed cleanly
    // (it opens again).
    let mut reference = evolution::Run::new(small(), &[]).unwrap();
    reference.run_to_end(1).unwrap();
    let store = Store::open(&db).await.unwrap();
    let stored = store
        .generations(coordinator::game::RunId::new(1))
        .await
        .unwrap();
    assert_eq!(stored.len(), reference.history().len());
    for (got, want) in stored.iter().zip(reference.history()) {
        assert_eq!(got.best, want.stats.best, "generation {}", want.generation);
        assert_eq!(
            got.champion, want.champion_id,
            "generation {}",
            want.generation
        );
    }
}

/// GET `path` on `port` with `token` as the bearer: the status and body.
async fn get_as(port: u16, path: &str, token: &str) -> (u16, String) {
    let mut s = tokio::net::TcpStream::connect(("127.0.0.1", port))
        .await
        .unwrap();
    s.write_all(
        format!(
            "GET {path} HTTP/1.1\r\nHost: t\r\nAuthorization: Bearer {token}\r\nConnection: close\r\n\r\n"
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    let mut bytes = Vec::new();
    s.read_to_end(&mut bytes).await.unwrap();
    let text = String::from_utf8_lossy(&bytes).to_string();
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

/// With reads private, every read of the OpenAPI document (walked) and
/// every page answers 200 to the operator's token and to a reader's, once
/// there is something to read: an experiment whose run finished with its
/// replays, its champion measured (the 401s without a token are
/// `tests/api.rs::with_reads_private_nothing_answers_without_a_token`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_reads_private_every_read_answers_200_with_a_token() {
    let dir = tempfile::tempdir().unwrap();
    let any = "127.0.0.1:0".parse().unwrap();
    let listeners = Listeners::bind(any, any).await.unwrap();
    let http = listeners.http.local_addr().unwrap().port();
    let config = Config {
        token: Some("op".into()),
        reads: ReadAccess::Private,
        ..config(
            dir.path().join("walk.db"),
            Start {
                run: None,
                experiments: Vec::new(),
                default_run: false,
            },
        )
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let service = tokio::spawn(serve(config, listeners, async {
        let _ = stopped.await;
    }));
    let post = |path: &'static str, body: &'static str| async move {
        let mut s = tokio::net::TcpStream::connect(("127.0.0.1", http))
            .await
            .unwrap();
        s.write_all(
            format!(
                "POST {path} HTTP/1.1\r\nHost: t\r\nAuthorization: Bearer op\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            )
            .as_bytes(),
        )
        .await
        .unwrap();
        let mut text = String::new();
        s.read_to_string(&mut text).await.unwrap();
        text
    };
    let created = post(
        "/api/experiments",
        r#"{"name": "walk", "seeds": [1, 2], "unseen": ["open"], "games": 2,
            "config": {"population": 4, "generations": 1, "replays": true,
                       "game": {"max_ticks": 50}, "absolute_fitness": {"every": 0}}}"#,
    )
    .await;
    assert!(created.starts_with("HTTP/1.1 201"), "{created}");
    let issued = post("/api/readers", r#"{"name": "lab"}"#).await;
    assert!(issued.starts_with("HTTP/1.1 201"), "{issued}");
    let issued: serde_json::Value =
        serde_json::from_str(issued.split_once("\r\n\r\n").unwrap().1).unwrap();
    let reader = issued["token"].as_str().unwrap().to_string();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(180);
    loop {
        // Finished, and its champion's replay played (a game of its own,
        // after the close).
        let (_, e) = get_as(http, "/api/experiments/1", "op").await;
        let (replay, _) = get_as(http, "/api/runs/1/replay", "op").await;
        if e.contains(r#""status":"finished""#) && replay == 200 {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "the experiment did not finish: {e}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (_, champion) = get_as(http, "/api/runs/1/champion", "op").await;
    let champion: serde_json::Value = serde_json::from_str(&champion).unwrap();
    let hash = champion["meta"]["id"]
        .as_str()
        .unwrap_or_else(|| panic!("the champion's id: {champion}"))
        .to_string();
    let (_, doc) = get_as(http, "/api/openapi.json", "op").await;
    let doc: serde_json::Value = serde_json::from_str(&doc).unwrap();
    let mut read = 0;
    for (method, uri) in common::operations_with(&doc, &hash) {
        if method != "GET" || uri == "/api/events" {
            continue; // (the event stream does not end)
        }
        for who in ["op", reader.as_str()] {
            let (status, body) = get_as(http, &uri, who).await;
            assert_eq!(status, 200, "GET {uri} as {who}: {body}");
        }
        read += 1;
    }
    assert!(read >= 25, "{read} reads: the walk found too few");
    for page in ["/", "/runs/1", "/experiments/1", "/compare?runs=1,2"] {
        for who in ["op", reader.as_str()] {
            let (status, body) = get_as(http, page, who).await;
            assert_eq!(status, 200, "GET {page} as {who}: {body}");
        }
    }
    stop.send(()).unwrap();
    service.await.unwrap().unwrap();
}
