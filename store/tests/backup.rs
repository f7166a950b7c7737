//! `store::backup`: an online copy, taken while another connection writes,
//! that opens as the database it was taken of; and the refusals, which
//! leave no file behind.

use std::path::{Path, PathBuf};
use store::Store;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/release-0.1.0-124c5d1.db"
);

/// The fixture, brought to this release's schema, in `dir`.
async fn database(dir: &Path) -> (PathBuf, Store) {
    let db = dir.join("evoctf.db");
    std::fs::copy(FIXTURE, &db).unwrap();
    let store = Store::open(&db).await.unwrap();
    (db, store)
}

/// Everything of the runs a reader sees: rows, generations, games.
async fn contents(store: &Store) -> String {
    let mut out = String::new();
    for run in store.runs().await.unwrap() {
        out += &format!(
            "{:?}\n",
            (run.id, &run.name, run.status, run.generations_done)
        );
        for g in store.generations(run.id).await.unwrap() {
            out += &serde_json::to_string(&g).unwrap();
            out += "\n";
            for game in store.games(run.id, g.generation).await.unwrap() {
                out += &format!("{game:?}\n");
            }
        }
    }
    out
}

#[tokio::test]
async fn a_backup_taken_while_writes_go_on_opens_as_the_database() {
    let dir = tempfile::tempdir().unwrap();
    let (db, store) = database(dir.path()).await;
    // A writer commits all the while the copy is made (the coordinator's
    // own connection, as in service).
    let writer = store.clone();
    let writing = tokio::spawn(async move {
        for _ in 0..200 {
            writer.probe_write().await.unwrap();
            tokio::task::yield_now().await;
        }
    });
    let copy = dir.path().join("copy.db");
    let made = store::backup(&db, &copy).await.unwrap();
    writing.await.unwrap();
    assert_eq!(made.runs, 2);
    assert_eq!(made.bytes, std::fs::metadata(&copy).unwrap().len());
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");

    let restored = Store::open(&copy).await.unwrap();
    assert_eq!(contents(&restored).await, contents(&store).await);
    restored.close().await;
    store.close().await;
}

#[tokio::test]
async fn a_backup_never_overwrites_and_names_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let (db, store) = database(dir.path()).await;

    let existing = dir.path().join("existing.db");
    std::fs::write(&existing, b"keep me").unwrap();
    let err = store::backup(&db, &existing).await.unwrap_err().to_string();
    assert!(
        err.contains("existing.db") && err.contains("exists"),
        "{err}"
    );
    assert_eq!(std::fs::read(&existing).unwrap(), b"keep me");

    let nowhere = dir.path().join("no/such/dir/copy.db");
    let err = store::backup(&db, &nowhere).await.unwrap_err().to_string();
    assert!(err.contains("is not a directory"), "{err}");

    let missing = dir.path().join("missing.db");
    let err = store::backup(&missing, &dir.path().join("a.db"))
        .await
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.db"), "{err}");
    assert!(!missing.exists(), "a backup of a missing file creates none");

    let text = dir.path().join("notes.txt");
    std::fs::write(&text, b"not a database at all").unwrap();
    let err = store::backup(&text, &dir.path().join("b.db"))
        .await
        .unwrap_err()
        .to_string();
    assert!(err.contains("not an SQLite header"), "{err}");
    for name in ["a.db", "b.db"] {
        assert!(!dir.path().join(name).exists(), "{name} was left behind");
    }
    store.close().await;
}
