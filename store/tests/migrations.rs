//! The migrations on a database written by the first release (commit
//! 124c5d1): nothing stored is lost, and rows that point at the rebuilt
//! `games` table still do. (`tests/service.rs` continues the fixture's
//! interrupted run to the first release's result.)

use ids::GenomeId;
use ids::{GameId, RunId};
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{ConnectOptions, Connection};
use std::path::Path;
use store::Store;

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
    let games = store
        .games(RunId::new(2), runs[1].generations_done)
        .await
        .unwrap();
    assert_eq!(games.len(), 12, "P = 6, two games each");
    assert!(games.iter().all(|g| g.world == 0 && g.leg < 2));
    store.close().await;
    for (t, n) in tables.iter().zip(before) {
        // Exhibition games are in the one games table now.
        let now = match *t {
            "games" => "SELECT COUNT(*) FROM games WHERE purpose = 0".to_string(),
            "exhibitions" => "SELECT COUNT(*) FROM games WHERE purpose <> 0".into(),
            t => format!("SELECT COUNT(*) FROM {t}"),
        };
        assert_eq!(count(&db, &now).await, n, "{t}");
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
    // The store credits workers a batch at a time now (store_results), not
    // a trigger a row at a time.
    assert_eq!(
        count(
            &db,
            "SELECT COUNT(*) FROM sqlite_master WHERE type = 'trigger'"
        )
        .await,
        0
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
    let before = store.absolute(RunId::new(1)).await.unwrap();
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
    assert_eq!(
        store.absolute(RunId::new(1)).await.unwrap().len(),
        before.len() - 1
    );
    assert_eq!(store.close_absolutes().await.unwrap(), 1);
    let after = store.absolute(RunId::new(1)).await.unwrap();
    assert_eq!(
        serde_json::to_value(&after).unwrap(),
        serde_json::to_value(&before).unwrap()
    );
}

/// (id, red, green, seed, result JSON, worker, finished_at)
type OldGame = (
    i64,
    String,
    String,
    i64,
    Option<String>,
    Option<String>,
    Option<String>,
);

/// (id, purpose, red, green, winner, has a replay); `None` players are KB.
type NewExhibition = (
    i64,
    String,
    Option<String>,
    Option<String>,
    Option<i64>,
    bool,
);

/// Rows of an earlier release's database, read with its own schema: what
/// every later release must read back exactly.
#[derive(Debug, Default)]
struct Old {
    /// (hash, evoctf-genome/1 JSON)
    genomes: Vec<(String, String)>,
    /// (id, red, green, seed, result JSON, worker, finished_at)
    games: Vec<OldGame>,
    /// (run, generation, champion)
    champions: Vec<(i64, i64, String)>,
    /// (run, generation, slot, genome, fitness)
    population: Vec<(i64, i64, i64, String, Option<f64>)>,
    /// (id, kind, red, green, result JSON, has a replay)
    exhibitions: Vec<(i64, String, String, String, Option<String>, bool)>,
}

async fn read_old(db: &Path) -> Old {
    let mut c = SqliteConnectOptions::new()
        .filename(db)
        .connect()
        .await
        .unwrap();
    let old = Old {
        genomes: sqlx::query_as("SELECT hash, body FROM genomes ORDER BY hash")
            .fetch_all(&mut c)
            .await
            .unwrap(),
        games: sqlx::query_as(
            "SELECT id, red, green, seed, result, worker, finished_at FROM games ORDER BY id",
        )
        .fetch_all(&mut c)
        .await
        .unwrap(),
        champions: sqlx::query_as(
            "SELECT run_id, generation, champion FROM generations ORDER BY run_id, generation",
        )
        .fetch_all(&mut c)
        .await
        .unwrap(),
        population: sqlx::query_as(
            "SELECT run_id, generation, slot, genome, fitness FROM population ORDER BY run_id, generation, slot",
        )
        .fetch_all(&mut c)
        .await
        .unwrap(),
        exhibitions: sqlx::query_as(
            "SELECT id, kind, red, green, result, replay IS NOT NULL FROM exhibitions ORDER BY id",
        )
        .fetch_all(&mut c)
        .await
        .unwrap(),
    };
    c.close().await.unwrap();
    old
}

/// Every value an earlier release stored reads back exactly after the
/// compact-storage migration: each genome's JSON byte for byte (now kept
/// in the compact form), each game's players, seed, result, worker and
/// time, each population and champion, each exhibition's players and
/// result. And the file is smaller.
async fn migrates_value_for_value(fixture: &str) {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures")
            .join(fixture),
        &db,
    )
    .unwrap();
    let old = read_old(&db).await;
    assert!(!old.genomes.is_empty() && !old.games.is_empty() && !old.exhibitions.is_empty());
    let size_before = std::fs::metadata(&db).unwrap().len();
    let store = Store::open(&db).await.unwrap();
    for (hash, json) in &old.genomes {
        let id = GenomeId::parse(hash).unwrap();
        let genome = store.genome(&id).await.unwrap().unwrap();
        assert_eq!(&genome.to_json(), json, "genome {hash}");
    }
    for (id, red, green, seed, result, worker, finished_at) in &old.games {
        let game = store.game(GameId::new(*id)).await.unwrap().unwrap();
        assert_eq!(game.game.red.to_string(), red.as_str(), "game {id}");
        assert_eq!(game.game.green.to_string(), green.as_str(), "game {id}");
        assert_eq!(game.game.seed, *seed as u64, "game {id}");
        let result: Option<arena::Outcome> =
            result.as_ref().map(|r| serde_json::from_str(r).unwrap());
        assert_eq!(game.game.result, result, "game {id}");
        assert_eq!(game.worker.as_deref(), worker.as_deref(), "game {id}");
        assert_eq!(
            game.finished_at.as_deref(),
            finished_at.as_deref(),
            "game {id}"
        );
    }
    for (run, generation, champion) in &old.champions {
        let row = store
            .generation(RunId::new(*run), *generation as u32)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(&row.champion.to_string(), champion);
    }
    let mut population = Vec::new();
    for run in store.runs().await.unwrap() {
        for g in 0..=run.generations_done {
            for (slot, (hash, _)) in store
                .population(run.id, g)
                .await
                .unwrap()
                .into_iter()
                .enumerate()
            {
                population.push((run.id, i64::from(g), slot as i64, hash.to_string()));
            }
        }
    }
    let old_population: Vec<_> = old
        .population
        .iter()
        .map(|(r, g, s, h, _)| (RunId::new(*r), *g, *s, h.clone()))
        .collect();
    assert_eq!(population, old_population);
    store.close().await;
    let mut c = SqliteConnectOptions::new()
        .filename(&db)
        .connect()
        .await
        .unwrap();
    let fitness: Vec<Option<f64>> =
        sqlx::query_scalar("SELECT fitness FROM population ORDER BY run_id, generation, slot")
            .fetch_all(&mut c)
            .await
            .unwrap();
    assert_eq!(
        fitness,
        old.population.iter().map(|p| p.4).collect::<Vec<_>>()
    );
    let exhibitions: Vec<NewExhibition> = sqlx::query_as(
        "SELECT e.id, CASE e.purpose WHEN 1 THEN 'replay' WHEN 2 THEN 'absolute' END, iif(e.red IS NULL, NULL, lower(hex(r.hash))),
                iif(e.green IS NULL, NULL, lower(hex(g.hash))), e.winner, e.replay IS NOT NULL
         FROM games e LEFT JOIN genomes r ON r.id = e.red LEFT JOIN genomes g ON g.id = e.green
         WHERE e.purpose <> 0 ORDER BY e.id",
    )
    .fetch_all(&mut c)
    .await
    .unwrap();
    assert_eq!(exhibitions.len(), old.exhibitions.len());
    // Numbered after every tournament game, in their old order.
    let after = old.games.iter().map(|g| g.0).max().unwrap();
    for (k, (new, (id, kind, red, green, result, replay))) in
        exhibitions.iter().zip(&old.exhibitions).enumerate()
    {
        let name = |h: &Option<String>| h.clone().unwrap_or_else(|| "kb".into());
        assert!(new.0 > after, "exhibition {id} is now game {}", new.0);
        if k > 0 {
            assert_eq!(new.0, exhibitions[k - 1].0 + 1, "exhibition {id}");
        }
        assert_eq!(
            (&new.1, name(&new.2), name(&new.3), new.5),
            (kind, red.clone(), green.clone(), *replay)
        );
        let winner = result.as_ref().map(|r| {
            let v: serde_json::Value = serde_json::from_str(r).unwrap();
            match v["winner"].as_str().unwrap() {
                "red" => 0,
                "green" => 1,
                _ => 2,
            }
        });
        assert_eq!(new.4, winner, "exhibition {id}");
    }
    let text: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM genomes WHERE typeof(body) = 'text'")
        .fetch_one(&mut c)
        .await
        .unwrap();
    assert_eq!(text, 0, "every genome is compacted");
    let vacuum: i64 = sqlx::query_scalar("PRAGMA auto_vacuum")
        .fetch_one(&mut c)
        .await
        .unwrap();
    assert_eq!(vacuum, 2, "incremental vacuum is on");
    c.close().await.unwrap();
    let size_after = std::fs::metadata(&db).unwrap().len();
    assert!(
        size_after < size_before,
        "{fixture}: {size_before} bytes before, {size_after} after"
    );
}

#[tokio::test]
async fn the_first_releases_values_read_back_exactly() {
    migrates_value_for_value("release-0.1.0-124c5d1.db").await;
}

/// The database of release 0.2 (commit 9f8c27a: a run with every training
/// option, killed at generation 12 of 30, and a genome a user imported).
#[tokio::test]
async fn the_second_releases_values_read_back_exactly() {
    migrates_value_for_value("release-0.2.0-9f8c27a.db").await;
}

/// Deleting runs never deletes a genome a user imported: the migration
/// marks an earlier release's genomes that are in no population.
#[tokio::test]
async fn an_imported_genome_is_marked_so() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/release-0.2.0-9f8c27a.db"),
        &db,
    )
    .unwrap();
    Store::open(&db).await.unwrap().close().await;
    let imported: Vec<String> = {
        let mut c = SqliteConnectOptions::new()
            .filename(&db)
            .connect()
            .await
            .unwrap();
        let rows = sqlx::query_scalar("SELECT lower(hex(hash)) FROM genomes WHERE imported = 1")
            .fetch_all(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
        rows
    };
    assert_eq!(
        imported,
        ["cd7506844011bce61faf4f6d807e873f211274f1ed81a7f3a99e210ee5b44b4f"]
    );
}

/// Every column of a game row, as text (a BLOB as hex), for comparing a
/// release's rows with the same rows after the migrations.
const GAME_COLUMNS: &str =
    "quote(run_id) || ' ' || quote(generation) || ' ' || quote(world) || ' ' ||
     quote(red) || ' ' || quote(green) || ' ' || quote(seed) || ' ' || quote(winner) || ' ' ||
     quote(ticks) || ' ' || quote(red_distance) || ' ' || quote(red_stuck) || ' ' ||
     quote(red_saturated) || ' ' || quote(green_distance) || ' ' || quote(green_stuck) || ' ' ||
     quote(green_saturated) || ' ' || quote(worker)";

async fn rows(db: &Path, sql: &str) -> Vec<(i64, String)> {
    let mut c = SqliteConnectOptions::new()
        .filename(db)
        .connect()
        .await
        .unwrap();
    let rows = sqlx::query_as(sqlx::AssertSqlSafe(sql.to_string()))
        .fetch_all(&mut c)
        .await
        .unwrap();
    c.close().await.unwrap();
    rows
}

/// The database of release 0.3 (commit 39d3af5: a run with every training
/// option, replays every 4 generations, killed at generation 10 of 30 with
/// exhibition games waiting, and an imported genome): its tournament and
/// exhibition games become the one games table, every column carried over
/// — tournament games keep their ids, exhibition games are numbered after
/// every id handed out, in their order — and the high-water mark of ids
/// covers both.
#[tokio::test]
async fn the_third_releases_games_become_one_table() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/release-0.3.0-39d3af5.db"),
        &db,
    )
    .unwrap();
    let games = rows(
        &db,
        &format!(
            "SELECT id, {GAME_COLUMNS} || ' ' || quote(slot) || ' ' || quote(leg) || ' ' ||
                 quote(finished_ms) || ' ' || quote(verified) FROM games ORDER BY id"
        ),
    )
    .await;
    let exhibitions = rows(
        &db,
        &format!(
            "SELECT id, {GAME_COLUMNS} || ' ' ||
                 quote(CASE kind WHEN 'replay' THEN 1 WHEN 'absolute' THEN 2 END) || ' ' || quote(idx) || ' ' ||
                 quote(side) || ' ' || quote(sensor_robot) || ' ' || quote(replay) FROM exhibitions ORDER BY id"
        ),
    )
    .await;
    let waiting =
        count(&db, "SELECT COUNT(*) FROM exhibitions WHERE winner IS NULL").await as usize;
    assert!(
        !games.is_empty() && exhibitions.len() > waiting && waiting > 0,
        "the fixture has games, and exhibitions done and waiting"
    );
    let sequence = count(&db, "SELECT seq FROM sqlite_sequence WHERE name = 'games'").await;
    let store = Store::open(&db).await.unwrap();
    assert_eq!(
        store.pending_exhibitions(None).await.unwrap().len(),
        waiting
    );
    store.close().await;
    let tournament = rows(
        &db,
        &format!(
            "SELECT id, {GAME_COLUMNS} || ' ' || quote(slot) || ' ' || quote(leg) || ' ' ||
                 quote(finished_ms) || ' ' || quote(verified) FROM games
             WHERE purpose = 0 ORDER BY id"
        ),
    )
    .await;
    assert_eq!(tournament, games);
    let shown = rows(
        &db,
        &format!(
            "SELECT id, {GAME_COLUMNS} || ' ' || quote(purpose) || ' ' || quote(idx) || ' ' ||
                 quote(side) || ' ' || quote(sensor_robot) || ' ' || quote(replay) FROM games
             WHERE purpose <> 0 ORDER BY id"
        ),
    )
    .await;
    let renumbered: Vec<(i64, String)> = exhibitions
        .iter()
        .enumerate()
        .map(|(k, (_, row))| (sequence + 1 + k as i64, row.clone()))
        .collect();
    assert_eq!(shown, renumbered);
    assert_eq!(
        count(&db, "SELECT seq FROM sqlite_sequence WHERE name = 'games'").await,
        sequence + exhibitions.len() as i64
    );
    assert_eq!(
        count(
            &db,
            "SELECT COUNT(*) FROM sqlite_master WHERE name = 'exhibitions'"
        )
        .await,
        0
    );
}

/// Every run stored by an earlier release was played with robots placed
/// anywhere, by engine 1: after the placement and engine migrations its
/// stored configuration says so in full (`placement`, the ring's bounds at
/// their defaults, `engine`), and every other value is what that release
/// stored.
#[tokio::test]
async fn earlier_releases_runs_are_stored_with_their_placement_filled_in() {
    for fixture in [
        "release-0.1.0-124c5d1.db",
        "release-0.2.0-9f8c27a.db",
        "release-0.3.0-39d3af5.db",
    ] {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("old.db");
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/fixtures")
                .join(fixture),
            &db,
        )
        .unwrap();
        let before = rows(&db, "SELECT id, config FROM runs ORDER BY id").await;
        assert!(!before.is_empty(), "{fixture}");
        let store = Store::open(&db).await.unwrap();
        for run in store.runs().await.unwrap() {
            assert_eq!(
                run.config.game.placement,
                arena::PlacementRule::Anywhere,
                "{fixture}"
            );
            assert_eq!(run.config.game.engine, arena::Engine::V1, "{fixture}");
        }
        store.close().await;
        let after = rows(&db, "SELECT id, config FROM runs ORDER BY id").await;
        assert_eq!(after.len(), before.len());
        for ((id, old), (id_after, new)) in before.iter().zip(&after) {
            assert_eq!(id, id_after);
            let old: serde_json::Value = serde_json::from_str(old).unwrap();
            let mut new: serde_json::Value = serde_json::from_str(new).unwrap();
            assert!(old["game"].get("placement").is_none(), "{fixture}");
            let game = new["game"].as_object_mut().unwrap();
            assert_eq!(game.remove("placement"), Some("anywhere".into()));
            assert_eq!(game.remove("home_min"), Some(0.4.into()));
            assert_eq!(game.remove("home_radius"), Some(1.0.into()));
            assert_eq!(game.remove("engine"), Some(1.into()));
            if old.get("replays_every").is_none() {
                // Releases 0.1 and 0.2: the compact-storage migration keeps
                // their runs recording a replay every generation.
                let top = new.as_object_mut().unwrap();
                assert_eq!(top.remove("replays_every"), Some(1.into()));
            }
            assert_eq!(new, old, "{fixture}: run {id}");
        }
    }
}

/// Release 0.4 (commit f0afaac) stored its runs filled in, but before
/// engines were named: after the engine migration a run reads as engine 1
/// and every other value is what that release stored (its placement
/// `home` included).
#[tokio::test]
async fn release_0_4s_runs_read_as_engine_1() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/release-0.4.0-f0afaac.db"),
        &db,
    )
    .unwrap();
    let before = rows(&db, "SELECT id, config FROM runs ORDER BY id").await;
    assert_eq!(before.len(), 1);
    let store = Store::open(&db).await.unwrap();
    let runs = store.runs().await.unwrap();
    assert_eq!(runs[0].config.game.engine, arena::Engine::V1);
    assert_eq!(runs[0].config.game.placement, arena::PlacementRule::Home);
    // No tags, no note, no extension: it runs the length it was created with.
    assert!(runs[0].tags.is_empty() && runs[0].note.is_empty());
    assert_eq!(runs[0].extended_from, None);
    assert_eq!(runs[0].created_config(), runs[0].config);
    store.close().await;
    let after = rows(&db, "SELECT id, config FROM runs ORDER BY id").await;
    let old: serde_json::Value = serde_json::from_str(&before[0].1).unwrap();
    let mut new: serde_json::Value = serde_json::from_str(&after[0].1).unwrap();
    assert!(old["game"].get("engine").is_none());
    let game = new["game"].as_object_mut().unwrap();
    assert_eq!(game.remove("engine"), Some(1.into()));
    assert_eq!(new, old);
}

/// An experiment stored by the release before engine 2 became the
/// default for new runs (d8d4ce4) names no engine; its runs were created on
/// engine 1. After the migration its spec says engine 1, and changes in
/// nothing else.
#[tokio::test]
async fn an_earlier_releases_experiment_reads_as_engine_1() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/release-d8d4ce4-experiment.db"),
        &db,
    )
    .unwrap();
    let before = rows(&db, "SELECT id, spec FROM experiments ORDER BY id").await;
    assert_eq!(before.len(), 1);
    let store = Store::open(&db).await.unwrap();
    for run in store.runs().await.unwrap() {
        assert_eq!(run.config.game.engine, arena::Engine::V1);
    }
    store.close().await;
    let after = rows(&db, "SELECT id, spec FROM experiments ORDER BY id").await;
    let old: serde_json::Value = serde_json::from_str(&before[0].1).unwrap();
    let mut new: serde_json::Value = serde_json::from_str(&after[0].1).unwrap();
    assert!(old["config"]["game"].get("engine").is_none(), "{old}");
    let game = new["config"]["game"].as_object_mut().unwrap();
    assert_eq!(game.remove("engine"), Some(1.into()));
    assert_eq!(new, old);
}
