//! The whole service in this process: `coordinator::serve` on ports of the
//! test's own, with a local worker through the real gRPC path, a run from
//! a configuration to its end, the REST API read over a socket, and a
//! clean shutdown that stores what is in hand.

use coordinator::serve::{Config, Listeners, RunFile, Start, serve};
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_whole_service_serves_a_run_to_its_end_on_ports_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let any = "127.0.0.1:0".parse().unwrap();
    let listeners = Listeners::bind(any, any).await.unwrap();
    let http = listeners.http.local_addr().unwrap().port();
    let config = Config {
        db: db.clone(),
        synchronous: Synchronous::Normal,
        lease: Duration::from_secs(30),
        verification: Verification::default(),
        token: None,
        reads: Default::default(),
        scrape_token: None,
        tls: None,
        memory_limit: None,
        local_workers: 1,
        start: Start {
            run: Some(RunFile {
                path: "small.toml".into(),
                config: small(),
                names_engine: true,
            }),
            experiments: Vec::new(),
            default_run: true,
        },
    };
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
