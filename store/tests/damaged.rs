//! A damaged database file is reported at start, naming the file and what
//! to do, and is left exactly as it was.

use ids::RunId;
use std::path::{Path, PathBuf};
use store::Store;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/release-0.1.0-124c5d1.db"
);

fn copy(dir: &Path) -> PathBuf {
    let db = dir.join("evoctf.db");
    std::fs::copy(FIXTURE, &db).unwrap();
    db
}

async fn refused(db: &Path) -> String {
    let before = std::fs::read(db).unwrap();
    let err = match Store::open(db).await {
        Ok(_) => panic!("a damaged database was opened"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        err.contains(&db.display().to_string()),
        "names the file: {err}"
    );
    assert!(
        err.contains("Restore it from a backup"),
        "says what to do: {err}"
    );
    assert_eq!(std::fs::read(db).unwrap(), before, "the file is unchanged");
    println!("{err}");
    err
}

#[tokio::test]
async fn a_whole_database_opens() {
    let dir = tempfile::tempdir().unwrap();
    let db = copy(dir.path());
    let store = Store::open(&db).await.unwrap();
    assert_eq!(store.runs().await.unwrap().len(), 2);
    store.close().await;
}

#[tokio::test]
async fn a_truncated_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = copy(dir.path());
    let bytes = std::fs::read(&db).unwrap();
    std::fs::write(&db, &bytes[..bytes.len() / 2]).unwrap();
    let err = refused(&db).await;
    assert!(err.contains("is damaged"), "{err}");
}

#[tokio::test]
async fn garbage_in_the_middle_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = copy(dir.path());
    let mut bytes = std::fs::read(&db).unwrap();
    let page = 4096;
    // Scribble over a few pages in the middle (page headers included).
    let mid = bytes.len() / 2 / page * page;
    for (i, b) in bytes[mid..mid + 3 * page].iter_mut().enumerate() {
        *b = (i as u8).wrapping_mul(37).wrapping_add(11);
    }
    std::fs::write(&db, &bytes).unwrap();
    let err = refused(&db).await;
    assert!(err.contains("is damaged"), "{err}");
}

#[tokio::test]
async fn a_file_that_is_not_a_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("notes.db");
    std::fs::write(&db, "these are my notes, not a database\n".repeat(100)).unwrap();
    let err = refused(&db).await;
    assert!(err.contains("not an SQLite header"), "{err}");
}

#[tokio::test]
async fn a_stored_value_that_does_not_read_back_is_a_typed_error_naming_it() {
    use sqlx::{ConnectOptions, Connection};
    use store::StoreError;
    let dir = tempfile::tempdir().unwrap();
    let db = copy(dir.path());
    {
        let mut c = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&db)
            .connect()
            .await
            .unwrap();
        sqlx::query("UPDATE runs SET config = '{\"population\": \"many\"}' WHERE id = 2")
            .execute(&mut c)
            .await
            .unwrap();
        sqlx::query("UPDATE runs SET generations_done = -1 WHERE id = 1")
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
    }
    let store = Store::open(&db).await.unwrap();
    match store.run(RunId::new(2)).await {
        Err(StoreError::Corrupt { what, why }) => {
            assert_eq!(what, "run configuration");
            assert!(why.contains("expected usize"), "{why}");
        }
        other => panic!("{other:?}"),
    }
    let e = store.run(RunId::new(1)).await.unwrap_err();
    assert_eq!(
        e.to_string(),
        "stored runs.generations_done does not read back: -1 is out of range"
    );
    store.close().await;
}
