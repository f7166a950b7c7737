//! What the store refuses to hold, or to hand out: a body that is not the
//! genome of its id, and a tournament game without two genomes.

use rand::SeedableRng;
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{ConnectOptions, Connection};
use std::sync::Arc;
use store::Store;

/// A connection of the test's own to the database file, past the store.
async fn raw(db: &std::path::Path) -> sqlx::SqliteConnection {
    SqliteConnectOptions::new()
        .filename(db)
        .connect()
        .await
        .unwrap()
}

fn genome(seed: u64) -> neural::Genome {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    neural::random_genome(150, 2, &neural::InitConfig::default(), &mut rng).unwrap()
}

#[tokio::test]
async fn a_body_that_is_not_the_genome_of_its_id_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let store = Store::open(&db).await.unwrap();
    let a = store.put_genome(&genome(1)).await.unwrap();
    let b = store.put_genome(&genome(2)).await.unwrap();
    assert_ne!(a, b);
    assert_eq!(store.genome(&a).await.unwrap().unwrap(), genome(1));
    store.close().await;
    // Another genome's body under a's id (a damaged or tampered file).
    let mut c = raw(&db).await;
    sqlx::query(
        "UPDATE genomes SET body = (SELECT body FROM genomes WHERE hash = ?)
         WHERE hash = ?",
    )
    .bind(b)
    .bind(a)
    .execute(&mut c)
    .await
    .unwrap();
    c.close().await.unwrap();
    let store = Store::open(&db).await.unwrap();
    let err = store.genome(&a).await.unwrap_err().to_string();
    assert!(err.contains(&a.to_string()), "names the genome: {err}");
    assert!(err.contains("another genome"), "says why: {err}");
    // The other genome still reads back, and the lookup of many refuses
    // the whole answer rather than hand out the wrong genome.
    assert_eq!(store.genome(&b).await.unwrap().unwrap(), genome(2));
    assert!(store.genomes(&[a, b]).await.is_err());
}

#[tokio::test]
async fn a_tournament_game_needs_two_genomes() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let store = Store::open(&db).await.unwrap();
    let g = store.put_genome(&genome(3)).await.unwrap();
    store.close().await;
    let mut c = raw(&db).await;
    // Foreign keys off, so that only the games table's own CHECK decides.
    sqlx::query("PRAGMA foreign_keys = OFF")
        .execute(&mut c)
        .await
        .unwrap();
    let insert = |red: Option<ids::GenomeId>, green: Option<ids::GenomeId>| {
        format!(
            "INSERT INTO games (id, run_id, generation, purpose, slot, leg, world, red, green, seed)
             VALUES (1, 1, 0, {}, 0, 0, 0, {}, {}, 7)",
            store::purpose!(tournament),
            red.map_or("NULL".into(), |_| "(SELECT id FROM genomes)".to_string()),
            green.map_or("NULL".into(), |_| "(SELECT id FROM genomes)".to_string()),
        )
    };
    let some = Some(g);
    for (red, green) in [(None, some), (some, None), (None, None)] {
        let err = sqlx::query(sqlx::AssertSqlSafe(insert(red, green)))
            .execute(&mut c)
            .await
            .unwrap_err()
            .to_string();
        assert!(err.contains("CHECK constraint failed"), "{err}");
    }
    // With two genomes the same row is taken: the CHECK is what refused.
    sqlx::query(sqlx::AssertSqlSafe(insert(some, some)))
        .execute(&mut c)
        .await
        .unwrap();
}

/// A genome whose body another kept genome's is compressed against stays
/// while that one stays, though the run that named it is deleted; and goes
/// with the last one that needs it.
#[tokio::test]
async fn a_genome_another_is_compressed_against_is_kept_while_that_one_is() {
    use store::{NewGenome, NewPopulation};
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let store = Store::open(&db).await.unwrap();
    let (a, b) = (genome(4), genome(5));
    let (ia, ib) = (evolution::genome_hash(&a), evolution::genome_hash(&b));
    let config = |name: &str| -> evolution::RunConfig {
        serde_json::from_value(serde_json::json!({"name": name, "population": 1})).unwrap()
    };
    let first = store
        .create_run(
            &config("first"),
            &NewPopulation {
                hashes: &[ia],
                genomes: &[NewGenome::new(&ia, Arc::new(a.clone()), None)],
            },
            &[],
            None,
        )
        .await
        .unwrap();
    // b bred from a: its body is stored as a difference from a's.
    let second = store
        .create_run(
            &config("second"),
            &NewPopulation {
                hashes: &[ib],
                genomes: &[NewGenome::new(
                    &ib,
                    Arc::new(b.clone()),
                    Some((&ia, Arc::new(a.clone()))),
                )],
            },
            &[],
            None,
        )
        .await
        .unwrap();
    let stored = || async {
        let mut c = raw(&db).await;
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM genomes")
            .fetch_one(&mut c)
            .await
            .unwrap();
        let based: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM genomes g JOIN genomes p ON p.id = g.base WHERE g.hash = ? AND p.hash = ?",
        )
        .bind(ib)
        .bind(ia)
        .fetch_one(&mut c)
        .await
        .unwrap();
        (n, based)
    };
    assert_eq!(stored().await, (2, 1), "b is compressed against a");
    // The run that named a goes; a stays, for b.
    let deleted = store.delete_run(first).await.unwrap().unwrap();
    assert_eq!(deleted.genomes, 0);
    assert_eq!(stored().await, (2, 1));
    assert_eq!(store.genome(&ib).await.unwrap().unwrap(), b);
    assert_eq!(
        store.population(second, 0).await.unwrap(),
        vec![(ib, Arc::new(b))]
    );
    // With the last run that needs either, both go.
    let deleted = store.delete_run(second).await.unwrap().unwrap();
    assert_eq!(deleted.genomes, 2);
    assert_eq!(stored().await.0, 0);
}

/// A rollback of a run below the generation a fork was made at fails the
/// fork and the forks of it, with the reason: their inherited history
/// rested on the discarded results and they have no games of it to play
/// again. A fork made at or before the generation gone back to stays.
#[tokio::test]
async fn a_rollback_below_a_forks_generation_fails_the_fork() {
    use store::{NewGenome, NewPopulation, RunStatus};
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("f.db");
    let store = Store::open(&db).await.unwrap();
    let a = genome(7);
    let ia = evolution::genome_hash(&a);
    let config = |name: &str| -> evolution::RunConfig {
        serde_json::from_value(serde_json::json!({"name": name, "population": 2, "generations": 9}))
            .unwrap()
    };
    let source = store
        .create_run(
            &config("source"),
            &NewPopulation {
                hashes: &[ia, ia],
                genomes: &[NewGenome::new(&ia, Arc::new(a.clone()), None)],
            },
            &[],
            None,
        )
        .await
        .unwrap();
    // Five generations done; generation 2 holds a result of worker w1 no
    // one confirmed; populations of generations 1 and 4 to fork from.
    let mut c = raw(&db).await;
    for sql in [
        "UPDATE runs SET generations_done = 5 WHERE id = 1",
        "INSERT INTO population (run_id, generation, slot, genome)
         SELECT 1, g.value, s.value, (SELECT id FROM genomes LIMIT 1)
         FROM json_each('[1, 4]') g, json_each('[0, 1]') s",
        "INSERT INTO games (run_id, generation, purpose, slot, leg, world, red, green, seed,
                            winner, ticks, red_distance, red_stuck, red_saturated,
                            green_distance, green_stuck, green_saturated, worker, verified)
         SELECT 1, 2, 0, 0, 0, 0, id, id, 7, 0, 10, 1.0, 0, 0, 1.0, 0, 0, 'w1', 0
         FROM genomes LIMIT 1",
    ] {
        sqlx::query(sql).execute(&mut c).await.unwrap();
    }
    c.close().await.unwrap();
    let late = store
        .fork_run(source, 4, &config("late"), &[])
        .await
        .unwrap();
    let early = store
        .fork_run(source, 1, &config("early"), &[])
        .await
        .unwrap();
    let of_late = store
        .fork_run(late, 4, &config("of late"), &[])
        .await
        .unwrap();
    let discarded = store
        .discard_worker(&ids::WorkerId::new("w1"), "lied")
        .await
        .unwrap();
    assert_eq!(discarded.len(), 1);
    let rollback = discarded[0].rollback.expect("back to generation 2");
    assert_eq!((rollback.from, rollback.to), (5, 2));
    let mut failed = discarded[0].failed_forks.clone();
    failed.sort();
    assert_eq!(failed, [late, of_late]);
    for (id, status) in [
        (late, RunStatus::Failed),
        (of_late, RunStatus::Failed),
        (early, RunStatus::Running),
    ] {
        let run = store.run(id).await.unwrap().unwrap();
        assert_eq!(run.status, status, "run {id}");
        if status == RunStatus::Failed {
            let why = run.error.unwrap_or_default();
            assert!(
                why.contains("quarantined worker") && why.contains("generation 2"),
                "{why}"
            );
        }
    }
}

/// A disagreeing duplicate whose game is gone by the time it is recorded
/// (its generation rolled back, its run deleted) records nothing and is no
/// error: the violations table refers to games. (A report failed with a
/// foreign key error when a rollback came between the look-up and the
/// insert.)
#[tokio::test]
async fn a_violation_of_a_game_that_is_gone_records_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("s.db")).await.unwrap();
    let team = arena::TeamStats {
        best_distance: 1.0,
        stuck: false,
        saturated: false,
    };
    let outcome = |winner| arena::Outcome {
        winner,
        ticks: 10,
        red: team,
        green: team,
    };
    let recorded = store
        .record_violation(
            ids::GameId::new(12345),
            &ids::WorkerId::new("w1-abc"),
            &outcome(arena::Winner::Red),
            &outcome(arena::Winner::Green),
        )
        .await
        .unwrap();
    assert!(!recorded);
    assert_eq!(store.violations().await.unwrap(), 0);
}
