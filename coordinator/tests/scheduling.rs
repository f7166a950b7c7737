//! Leases, expiry, duplicates and fair sharing, through the coordinator's
//! own API (no sockets), on a real store.

use coordinator::evolution::RunConfig;
use coordinator::service::{Coordinator, Verdict};
use coordinator::store::Store;
use proto::v1;
use std::time::Duration;

async fn coordinator(lease: Duration) -> (std::sync::Arc<Coordinator>, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("s.db")).await.unwrap();
    (Coordinator::load(store, lease).await.unwrap(), dir)
}

fn small(name: &str) -> RunConfig {
    let mut c: RunConfig =
        serde_json::from_str(r#"{"population": 4, "generations": 3, "game": {"max_ticks": 50}}"#)
            .unwrap();
    c.name = name.into();
    c
}

fn result_of(spec: &v1::GameSpec, winner: v1::Winner) -> v1::GameResult {
    v1::GameResult {
        game_id: spec.game_id,
        winner: winner as i32,
        ticks: 50,
        red: Some(v1::TeamStats {
            best_distance: 0.5,
            stuck: false,
            saturated: false,
        }),
        green: Some(v1::TeamStats {
            best_distance: 0.5,
            stuck: false,
            saturated: false,
        }),
        replay: vec![],
    }
}

#[tokio::test]
async fn expired_leases_go_to_another_worker_and_disagreeing_duplicates_are_flagged() {
    let (c, _dir) = coordinator(Duration::from_millis(100)).await;
    c.create_run(small("a")).await.unwrap();
    let (a, b) = (c.register_worker(), c.register_worker());
    let first = c.lease(&a, 1).await.unwrap();
    assert_eq!(first.len(), 1);
    // b cannot report a's game.
    let v = c
        .report(&b, &[result_of(&first[0], v1::Winner::Red)])
        .await
        .unwrap();
    assert!(
        matches!(&v[0], Verdict::Rejected(r) if r.contains("not leased")),
        "{v:?}"
    );
    // a goes silent; after the deadline the game is handed to b first.
    tokio::time::sleep(Duration::from_millis(150)).await;
    let again = c.lease(&b, 1).await.unwrap();
    assert_eq!(
        again[0].game_id, first[0].game_id,
        "the expired game comes back first"
    );
    assert_eq!(
        c.report(&b, &[result_of(&again[0], v1::Winner::Red)])
            .await
            .unwrap(),
        vec![Verdict::Accepted]
    );
    // a wakes up: the same result is harmless, a different one is a violation.
    assert_eq!(
        c.report(&a, &[result_of(&first[0], v1::Winner::Red)])
            .await
            .unwrap(),
        vec![Verdict::Accepted]
    );
    let v = c
        .report(&a, &[result_of(&first[0], v1::Winner::Green)])
        .await
        .unwrap();
    assert!(
        matches!(&v[0], Verdict::Rejected(r) if r.contains("disagrees")),
        "{v:?}"
    );
    assert_eq!(c.store.violations().await.unwrap(), 1);
    // Invalid values are refused before they reach the store.
    let next = c.lease(&b, 1).await.unwrap();
    let mut bad = result_of(&next[0], v1::Winner::Red);
    bad.ticks = 51;
    let v = c.report(&b, &[bad]).await.unwrap();
    assert!(
        matches!(&v[0], Verdict::Rejected(r) if r.starts_with("ticks")),
        "{v:?}"
    );
    // An unknown worker must join again.
    assert!(c.lease("nobody", 1).await.is_none());
}

#[tokio::test]
async fn concurrent_runs_share_the_workers() {
    let (c, _dir) = coordinator(Duration::from_secs(30)).await;
    let r1 = c.create_run(small("one")).await.unwrap();
    let r2 = c.create_run(small("two")).await.unwrap();
    let w = c.register_worker();
    let batch = c.lease(&w, 4).await.unwrap();
    let ids: Vec<i64> = batch.iter().map(|s| s.game_id).collect();
    // Game ids are allocated per run in order: the first run's 8 games, then the second's.
    let from_first = ids.iter().filter(|id| **id <= 8).count();
    assert_eq!(
        (from_first, ids.len() - from_first),
        (2, 2),
        "{ids:?} ({r1}, {r2})"
    );
    // A paused run gets no workers.
    c.set_paused(r1, true).await.unwrap();
    let batch = c.lease(&w, 4).await.unwrap();
    assert!(
        batch.iter().all(|s| s.game_id > 8),
        "{:?}",
        batch.iter().map(|s| s.game_id).collect::<Vec<_>>()
    );
}
