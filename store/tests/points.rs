//! A chart of a long run reads a few hundred rows: the store thins a run's
//! statistics in SQL as the charts thin them (buckets of consecutive
//! generations, each its highest best, mean of means, lowest poorest, most
//! wins and positive, at its first generation).

use ids::RunId;
use store::{PointRow, Store};

mod common;
use common::raw_sql;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/release-0.4.0-f0afaac.db"
);

/// Generations in the grown run: not a multiple of any bucket below.
const GENERATIONS: u32 = 1_237;

/// The fixture's run 1 grown to [`GENERATIONS`] generations whose
/// statistics differ from one to the next.
async fn long_run(dir: &std::path::Path) -> Store {
    let db = dir.join("evoctf.db");
    std::fs::copy(FIXTURE, &db).unwrap();
    Store::open(&db).await.unwrap().close().await;
    let grow = format!(
        "WITH RECURSIVE n(g) AS (SELECT 10 UNION ALL SELECT g + 1 FROM n WHERE g + 1 < {GENERATIONS})
             INSERT INTO generations (run_id, generation, best, mean, poorest, wins, positive,
                                      champion, duration_ms, finished_at)
             SELECT 1, g, 0, 0, 0, 0, 0, champion, duration_ms, finished_at
             FROM n, generations WHERE run_id = 1 AND generation = 9"
    );
    raw_sql(
        &db,
        &[
            &grow,
            "UPDATE generations SET best = ((generation * 37) % 101) / 7.0,
                                    mean = ((generation * 13) % 17) / 3.0 - 2.0,
                                    poorest = -((generation * 7) % 23) / 5.0,
                                    wins = (generation * 11) % 13,
                                    positive = (generation * 5) % 9
             WHERE run_id = 1",
        ],
    )
    .await;
    Store::open(&db).await.unwrap()
}

/// What the charts draw of `raw` in buckets of `k` (`dashboard::charts`).
fn thinned(raw: &[PointRow], k: usize) -> Vec<PointRow> {
    raw.chunks(k)
        .map(|b| PointRow {
            generation: b[0].generation,
            best: b.iter().map(|p| p.best).fold(f64::NEG_INFINITY, f64::max),
            mean: b.iter().map(|p| p.mean).sum::<f64>() / b.len() as f64,
            poorest: b.iter().map(|p| p.poorest).fold(f64::INFINITY, f64::min),
            wins: b.iter().map(|p| p.wins).max().unwrap(),
            positive: b.iter().map(|p| p.positive).max().unwrap(),
        })
        .collect()
}

fn assert_close(got: &[PointRow], want: &[PointRow]) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert_eq!(
            (g.generation, g.best, g.poorest, g.wins, g.positive),
            (w.generation, w.best, w.poorest, w.wins, w.positive)
        );
        assert!((g.mean - w.mean).abs() < 1e-12, "{g:?} against {w:?}");
    }
}

#[tokio::test]
async fn a_long_runs_chart_points_are_thinned_in_sql_as_the_charts_thin_them() {
    let dir = tempfile::tempdir().unwrap();
    let store = long_run(dir.path()).await;
    let run = RunId::new(1);

    // All of them, in order, without thinning.
    let all = store.generation_points(run, 0, u32::MAX, 0).await.unwrap();
    assert_eq!(all.points.len(), GENERATIONS as usize);
    assert_eq!((all.bucket, all.last), (1, Some(GENERATIONS - 1)));
    assert!(
        all.points
            .iter()
            .enumerate()
            .all(|(i, p)| p.generation == i as u32)
    );
    assert_eq!(all.points[100].best, f64::from((100 * 37) % 101) / 7.0);

    // At most 600: buckets of 3, the last one short.
    let drawn = store
        .generation_points(run, 0, u32::MAX, 600)
        .await
        .unwrap();
    assert_eq!((drawn.bucket, drawn.last), (3, Some(GENERATIONS - 1)));
    assert_eq!(drawn.points.len(), 413);
    assert_close(&drawn.points, &thinned(&all.points, 3));

    // A range: buckets start at its first generation.
    let zoom = store.generation_points(run, 100, 900, 100).await.unwrap();
    assert_eq!((zoom.bucket, zoom.last), (9, Some(900)));
    assert_close(&zoom.points, &thinned(&all.points[100..=900], 9));

    // Few enough: as they are.
    let few = store.generation_points(run, 5, 20, 600).await.unwrap();
    assert_eq!(few.points, all.points[5..=20]);

    // Nothing in range.
    let none = store.generation_points(run, 900, 100, 600).await.unwrap();
    assert!(none.points.is_empty() && none.last.is_none());
    let other = store
        .generation_points(RunId::new(99), 0, u32::MAX, 600)
        .await
        .unwrap();
    assert!(other.points.is_empty() && other.last.is_none());

    // One row for the latest generation and for a given one.
    let latest = store.latest_generation(run).await.unwrap().unwrap();
    assert_eq!(latest.generation, GENERATIONS - 1);
    let fifth = store.generation(run, 5).await.unwrap().unwrap();
    assert_eq!((fifth.generation, fifth.best), (5, all.points[5].best));
    assert!(
        store
            .latest_generation(RunId::new(99))
            .await
            .unwrap()
            .is_none()
    );
    store.close().await;
}
