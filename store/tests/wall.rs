//! The times the store writes never go back, across a restart too: a
//! database that holds a later time than the machine's clock (the clock
//! was set back while the coordinator was down) goes on from that time.

use ids::WorkerId;
use store::Store;

mod common;
use common::raw_sql;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/release-0.1.0-124c5d1.db"
);

#[tokio::test]
async fn a_restart_after_the_clock_went_back_writes_no_earlier_time() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("evoctf.db");
    std::fs::copy(FIXTURE, &db).unwrap();
    let store = Store::open(&db).await.unwrap();
    let worker = WorkerId::new("w-1".to_string());
    store.upsert_worker(&worker, "w", 1, true).await.unwrap();
    let seen = |rows: Vec<store::WorkerRow>| {
        rows.into_iter()
            .find(|w| w.id == worker)
            .map(|w| w.last_seen)
            .unwrap()
    };
    let first = seen(store.workers().await.unwrap());
    assert!(first.as_str() >= "2026-", "{first}");
    store.close().await;

    // The latest time written, as a coordinator whose clock was an hour
    // (here: many years) ahead left it.
    raw_sql(
        &db,
        &["INSERT OR REPLACE INTO settings (key, value) VALUES ('wall_ms', '4102444800000')"],
    )
    .await;
    let store = Store::open(&db).await.unwrap();
    store.upsert_worker(&worker, "w", 1, true).await.unwrap();
    let again = seen(store.workers().await.unwrap());
    assert_eq!(again, "2100-01-01T00:00:00.000Z", "after {first}");
    store.close().await;
}

/// The floor at open is the latest time of any table, not only of those
/// written most: here a rollback's.
#[tokio::test]
async fn the_floor_at_open_is_the_latest_time_of_any_table() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("evoctf.db");
    std::fs::copy(FIXTURE, &db).unwrap();
    Store::open(&db).await.unwrap().close().await;
    raw_sql(
        &db,
        &[
            "INSERT INTO rollbacks (run_id, from_generation, to_generation, worker, reason, at)
                     VALUES (1, 3, 2, 'w-0', 'a test', '2099-01-01T00:00:00.000Z')",
        ],
    )
    .await;
    let store = Store::open(&db).await.unwrap();
    let worker = WorkerId::new("w-2".to_string());
    store.upsert_worker(&worker, "w", 1, true).await.unwrap();
    let seen = store
        .workers()
        .await
        .unwrap()
        .into_iter()
        .find(|w| w.id == worker)
        .map(|w| w.last_seen)
        .unwrap();
    assert_eq!(seen, "2099-01-01T00:00:00.000Z");
    store.close().await;
}
