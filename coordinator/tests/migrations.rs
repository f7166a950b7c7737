//! The migrations on a database written by the first release (commit
//! 124c5d1): nothing stored is lost, and rows that point at the rebuilt
//! `games` table still do. (`tests/service.rs` continues the fixture's
//! interrupted run to the first release's result.)

use coordinator::store::Store;
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{ConnectOptions, Connection};
use std::path::Path;

fn fixture() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/release-0.1.0-124c5d1.db"),
        &db,
    )
    .unwrap();
    (dir, db)
}

async fn count(db: &Path, sql: &str) -> i64 {
    let sql = sql.to_string();
    let mut c = SqliteConnectOptions::new()
        .filename(db)
        .connect()
        .await
        .unwrap();
    let n = sqlx::query_scalar(sqlx::AssertSqlSafe(sql))
        .fetch_one(&mut c)
        .await
        .unwrap();
    c.close().await.unwrap();
    n
}

#[tokio::test]
async fn the_first_releases_database_migrates_without_loss() {
    let (_dir, db) = fixture();
    let tables = [
        "runs",
        "genomes",
        "population",
        "games",
        "generations",
        "exhibitions",
        "absolute_fitness",
    ];
    let mut before = Vec::new();
    for t in tables {
        before.push(count(&db, &format!("SELECT COUNT(*) FROM {t}")).await);
    }
    // A determinism violation recorded by the old release points at a game.
    {
        let mut c = SqliteConnectOptions::new()
            .filename(&db)
            .foreign_keys(true)
            .connect()
            .await
            .unwrap();
        sqlx::query("INSERT INTO violations (game_id, worker, detail) VALUES ((SELECT MIN(id) FROM games), 'w1', 'test')")
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
    }
    let store = Store::open(&db).await.unwrap();
    assert_eq!(store.violations().await.unwrap(), 1);
    let runs = store.runs().await.unwrap();
    assert_eq!(runs.len(), 2);
    let games = store.games(2, runs[1].generations_done).await.unwrap();
    assert_eq!(games.len(), 12, "P = 6, two games each");
    assert!(games.iter().all(|g| g.world == 0 && g.leg < 2));
    store.close().await;
    for (t, n) in tables.iter().zip(before) {
        assert_eq!(
            count(&db, &format!("SELECT COUNT(*) FROM {t}")).await,
            n,
            "{t}"
        );
    }
    assert_eq!(
        count(
            &db,
            "SELECT COUNT(*) FROM violations v JOIN games g ON g.id = v.game_id"
        )
        .await,
        1,
        "the violation still points at its game"
    );
    // The trigger that credits workers was made again on the new table.
    assert_eq!(
        count(&db, "SELECT COUNT(*) FROM sqlite_master WHERE type = 'trigger' AND name = 'games_count_for_worker'").await,
        1
    );
    // Opening again applies nothing twice.
    Store::open(&db).await.unwrap().close().await;
}

/// A release before 0.2 stored an absolute-fitness measurement's last game
/// and the measurement in two steps; a kill between them left the
/// measurement out for good. The store now stores it on start, from the
/// games, exactly as it would have been.
#[tokio::test]
async fn a_measurement_whose_games_are_all_in_is_stored_on_start() {
    let (_dir, db) = fixture();
    let store = Store::open(&db).await.unwrap();
    let before = store.absolute(1).await.unwrap();
    assert!(!before.is_empty());
    assert_eq!(
        store.close_absolutes().await.unwrap(),
        0,
        "nothing is missing"
    );
    let last = before.last().unwrap().generation;
    store.close().await;
    {
        let mut c = SqliteConnectOptions::new()
            .filename(&db)
            .connect()
            .await
            .unwrap();
        sqlx::query("DELETE FROM absolute_fitness WHERE run_id = 1 AND generation = ?")
            .bind(last)
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
    }
    let store = Store::open(&db).await.unwrap();
    assert_eq!(store.absolute(1).await.unwrap().len(), before.len() - 1);
    assert_eq!(store.close_absolutes().await.unwrap(), 1);
    let after = store.absolute(1).await.unwrap();
    assert_eq!(
        serde_json::to_value(&after).unwrap(),
        serde_json::to_value(&before).unwrap()
    );
}
