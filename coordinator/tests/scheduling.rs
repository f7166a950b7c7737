//! Leases, expiry, duplicates and fair sharing, through the coordinator's
//! own API (no sockets), on a real store.

use arena::{Outcome, TeamStats, Winner};
use coordinator::game::GenomeId;
use coordinator::game::{Player, WorkerId};
use coordinator::scheduler::Rank;
use coordinator::service::{
    Assignment, Clock, Coordinator, ManualClock, RESULT_FLUSH, Reported, Verdict, Verification,
};
use coordinator::store::Store;
use evolution::RunConfig;
use std::time::Duration;

/// A coordinator on a fresh store and a clock that moves only when told,
/// and a handle on that store of the test's own, to check what the engine
/// wrote.
async fn coordinator(
    lease: Duration,
) -> (
    std::sync::Arc<Coordinator>,
    Store,
    tempfile::TempDir,
    ManualClock,
) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("s.db")).await.unwrap();
    let clock = ManualClock::new();
    let c = Coordinator::load_with(
        store.clone(),
        lease,
        Verification::default(),
        std::sync::Arc::new(clock.clone()),
    )
    .await
    .unwrap();
    (c, store, dir, clock)
}

/// `worker` reports `results` and waits for its answer, moving the clock
/// on to the short waits the engine makes meanwhile (the flush that stores
/// results together, `RESULT_FLUSH`), so that no test waits it out in real time;
/// never as far as a lease's end.
async fn report(
    c: &std::sync::Arc<Coordinator>,
    clock: &ManualClock,
    worker: &WorkerId,
    results: &[Reported],
) -> Vec<Verdict> {
    let answer = c.report(worker, results);
    tokio::pin!(answer);
    loop {
        tokio::select! {
            biased;
            verdicts = &mut answer => return verdicts.unwrap(),
            _ = clock.advance_to_next_within(Some(Duration::from_millis(250))) => {}
        }
    }
}

fn small(name: &str) -> RunConfig {
    let mut c: RunConfig =
        serde_json::from_str(r#"{"population": 4, "generations": 3, "game": {"max_ticks": 50}}"#)
            .unwrap();
    c.name = name.into();
    c
}

/// Leases all `n` games of a run to `worker`, the only worker.
fn lease_all(c: &Coordinator, worker: &WorkerId, n: usize) -> Vec<Assignment> {
    let mut held = Vec::new();
    while held.len() < n {
        let batch = c.lease(worker, 8).unwrap().games;
        assert!(!batch.is_empty(), "a lone worker leases every game");
        held.extend(batch);
    }
    held
}

/// A result for the leased game `game`, as the engine takes it.
fn result_of(game: &Assignment, winner: Winner) -> Reported {
    let team = TeamStats {
        best_distance: 0.5,
        stuck: false,
        saturated: false,
    };
    Reported {
        game: game.id,
        outcome: Ok(Outcome {
            winner,
            ticks: 50,
            red: team,
            green: team,
        }),
        replay: vec![],
    }
}

/// Expiry itself is tested on virtual time in `coordinator::scheduler`;
/// here, on a real store, a second holder (an idle worker lent a copy).
#[tokio::test]
async fn only_holders_report_and_disagreeing_duplicates_are_flagged() {
    let (c, store, _dir, clock) = coordinator(Duration::from_secs(30)).await;
    c.create_run(small("a")).await.unwrap(); // 8 games
    let a = c.register_worker(1, Rank::Local);
    let held = lease_all(&c, &a, 8);
    let b = c.register_worker(1, Rank::Local);
    for w in [&a, &b] {
        store.upsert_worker(w, w.as_str(), 1, true).await.unwrap();
    }
    // b cannot report a's game.
    let v = report(&c, &clock, &b, &[result_of(&held[0], Winner::Red)]).await;
    assert!(
        matches!(&v[0], Verdict::Rejected(r) if r.contains("not leased")),
        "{v:?}"
    );
    // b is lent a copy of one of them, and its result comes first.
    let again = c.lease(&b, 1).unwrap().games;
    let first = held
        .iter()
        .filter(|g| g.id == again[0].id)
        .cloned()
        .collect::<Vec<_>>();
    assert_eq!(
        report(&c, &clock, &b, &[result_of(&again[0], Winner::Red)]).await,
        vec![Verdict::Committed]
    );
    // a wakes up: the same result is harmless, a different one is a violation.
    assert_eq!(
        report(&c, &clock, &a, &[result_of(&first[0], Winner::Red)]).await,
        vec![Verdict::Duplicate]
    );
    let v = report(&c, &clock, &a, &[result_of(&first[0], Winner::Green)]).await;
    assert!(
        matches!(&v[0], Verdict::Rejected(r) if r.contains("disagrees")),
        "{v:?}"
    );
    assert_eq!(store.violations().await.unwrap(), 1);
    // Invalid values are refused before they reach the store.
    let next = c.lease(&b, 1).unwrap().games;
    let mut bad = result_of(&next[0], Winner::Red);
    if let Ok(o) = &mut bad.outcome {
        o.ticks = 51;
    }
    let v = report(&c, &clock, &b, &[bad]).await;
    assert!(
        matches!(&v[0], Verdict::Rejected(r) if r.starts_with("ticks")),
        "{v:?}"
    );
    // An unknown worker must join again.
    assert!(c.lease(&WorkerId::new("nobody"), 1).is_none());
    // Each worker is credited with the results accepted from it, and
    // duplicates count for nobody.
    let counts: Vec<(WorkerId, i64)> = store
        .workers()
        .await
        .unwrap()
        .into_iter()
        .map(|w| (w.id, w.games))
        .collect();
    assert!(
        counts.contains(&(a.clone(), 0)) && counts.contains(&(b.clone(), 1)),
        "{counts:?}"
    );
}

#[tokio::test]
async fn concurrent_runs_share_the_workers() {
    let (c, _store, _dir, _clock) = coordinator(Duration::from_secs(30)).await;
    let r1 = c.create_run(small("one")).await.unwrap();
    let r2 = c.create_run(small("two")).await.unwrap();
    let w = c.register_worker(1, Rank::Local);
    let batch = c.lease(&w, 4).unwrap().games;
    let ids: Vec<i64> = batch.iter().map(|s| s.id.get()).collect();
    // Game ids are allocated per run in order: the first run's 8 games, then the second's.
    let from_first = ids.iter().filter(|id| **id <= 8).count();
    assert_eq!(
        (from_first, ids.len() - from_first),
        (2, 2),
        "{ids:?} ({r1}, {r2})"
    );
    // A paused run gets no workers.
    c.set_paused(r1, true).await.unwrap();
    let batch = c.lease(&w, 4).unwrap().games;
    assert!(
        batch.iter().all(|s| s.id.get() > 8),
        "{:?}",
        batch.iter().map(|s| s.id).collect::<Vec<_>>()
    );
}

#[tokio::test]
async fn an_experiments_runs_share_the_workers_with_each_other_and_other_runs() {
    let (c, _store, _dir, _clock) = coordinator(Duration::from_secs(30)).await;
    // Two arms of two seeds: four runs, made first (games 1 to 32), then a
    // run of its own (games 33 to 40).
    let spec: evolution::experiment::ExperimentSpec = serde_json::from_str(
        r#"{"name": "e", "seeds": [1, 2],
            "config": {"population": 4, "generations": 3, "game": {"max_ticks": 50}},
            "sweep": {"mutation.weight_rate": [0.05, 0.1]}}"#,
    )
    .unwrap();
    let (experiment, runs) = c.create_experiment(spec).await.unwrap();
    assert_eq!(runs.len(), 4);
    c.create_run(small("alone")).await.unwrap();
    let w = c.register_worker(1, Rank::Local);
    let run_of = |id: i64| (id - 1) / 8;
    let mut per_run = [0usize; 5];
    for game in c.lease(&w, 10).unwrap().games {
        per_run[run_of(game.id.get()) as usize] += 1;
    }
    assert_eq!(per_run, [2; 5], "every run its share, experiment or not");
    // The experiment paused: the run of its own has the worker.
    c.set_experiment_paused(experiment, true).await.unwrap();
    let batch = c.lease(&w, 4).unwrap().games;
    assert!(!batch.is_empty());
    assert!(
        batch.iter().all(|g| run_of(g.id.get()) == 4),
        "{:?}",
        batch.iter().map(|g| g.id).collect::<Vec<_>>()
    );
}

#[tokio::test]
async fn genomes_travel_to_each_worker_once() {
    let (c, store, _dir, _clock) = coordinator(Duration::from_secs(30)).await;
    c.create_run(small("g")).await.unwrap();
    let a = c.register_worker(1, Rank::Local);
    let named = |games: &[Assignment]| {
        let mut h: Vec<GenomeId> = games
            .iter()
            .flat_map(|g| [&g.red, &g.green])
            .filter_map(Player::genome)
            .cloned()
            .collect();
        h.sort();
        h.dedup();
        h
    };
    let sent = |l: &coordinator::service::Lease| {
        let mut h: Vec<GenomeId> = l.genomes.iter().map(|(id, _)| *id).collect();
        h.sort();
        h
    };
    // Lease everything, a batch at a time: each lease brings exactly the
    // genomes of its games this worker has not been sent yet.
    let mut known: Vec<GenomeId> = Vec::new();
    let mut leased = 0;
    loop {
        let lease = c.lease(&a, 8).unwrap();
        if lease.games.is_empty() {
            break;
        }
        leased += lease.games.len();
        let new: Vec<GenomeId> = named(&lease.games)
            .into_iter()
            .filter(|h| !known.contains(h))
            .collect();
        assert_eq!(sent(&lease), new, "only genomes this worker lacks");
        for (id, genome) in &lease.genomes {
            assert_eq!(&evolution::genome_hash(genome), id);
        }
        known.extend(new);
    }
    assert_eq!(leased, 8);
    // Nothing is left for b (but a copy of one of a's games, at the end of
    // a generation), and what it asks for by name it gets, from the
    // population in memory or from the store alike.
    let b = c.register_worker(1, Rank::Local);
    assert!(c.lease(&b, 4).unwrap().games.len() <= 1);
    let all = known;
    let fetched = c.genomes(&all).await.unwrap();
    assert_eq!(fetched.len(), all.len());
    let stored = store.genomes(&all).await.unwrap();
    assert_eq!(stored.len(), all.len());
    for (id, genome) in stored {
        let (_, at_hand) = fetched.iter().find(|(f, _)| *f == id).unwrap();
        assert_eq!(evolution::genome_hash(&genome), id);
        assert_eq!(**at_hand, genome);
    }
    let none = GenomeId::parse(&"0".repeat(64)).unwrap();
    assert!(c.genomes(&[none]).await.unwrap().is_empty());
}

#[tokio::test]
async fn batches_shrink_and_no_worker_holds_more_than_its_share() {
    let (c, _store, _dir, clock) = coordinator(Duration::from_secs(30)).await;
    c.create_run(small("tail")).await.unwrap(); // 8 games
    let (a, b) = (
        c.register_worker(1, Rank::Local),
        c.register_worker(1, Rank::Local),
    );
    let size = |w: &WorkerId| c.lease(w, 8).unwrap().games;
    // At most the waiting games over twice the threads: 8 / 4, then 6 / 4.
    let a1 = size(&a);
    let a2 = size(&a);
    assert_eq!((a1.len(), a2.len()), (2, 2));
    // a holds 4 of the 8 left, its share: nothing more until it reports.
    assert!(size(&a).is_empty());
    assert_eq!(size(&b).len(), 1); // 4 waiting: one at a time now
    let v = report(&c, &clock, &a, &[result_of(&a1[0], Winner::Red)]).await;
    assert_eq!(v, vec![Verdict::Committed]);
    // 7 left, a holds 3 of its 4: one more.
    assert_eq!(size(&a).len(), 1);
    assert!(size(&a).is_empty());
}

#[tokio::test]
async fn an_idle_worker_is_lent_a_copy_and_the_first_result_settles_it() {
    let (c, store, _dir, clock) = coordinator(Duration::from_secs(30)).await;
    c.create_run(small("backup")).await.unwrap(); // 8 games
    let a = c.register_worker(1, Rank::Local);
    let held = lease_all(&c, &a, 8);
    let b = c.register_worker(1, Rank::Local);
    // Nothing is waiting: b gets a copy of the game a leased last.
    let lent = c.lease(&b, 8).unwrap().games;
    let last = held.iter().map(|g| g.id).max().unwrap();
    assert_eq!(lent.iter().map(|g| g.id).collect::<Vec<_>>(), vec![last]);
    // One copy at a time.
    assert!(c.lease(&b, 8).unwrap().games.is_empty());
    // b's result comes first and is accepted; a is told to drop its copy.
    let v = report(&c, &clock, &b, &[result_of(&lent[0], Winner::Red)]).await;
    assert_eq!(v, vec![Verdict::Committed]);
    // Committed means in the store, when the reply comes.
    let stored = store.game(lent[0].id).await.unwrap().unwrap();
    assert!(stored.game.result.is_some(), "{stored:?}");
    let next = c.lease(&a, 8).unwrap();
    assert_eq!(next.cancelled, vec![last]);
    // Had a finished it anyway, the same result would be a harmless duplicate.
    let spec = held.iter().find(|g| g.id == last).unwrap();
    let v = report(&c, &clock, &a, &[result_of(spec, Winner::Red)]).await;
    assert_eq!(v, vec![Verdict::Duplicate]);
    // b may be lent the next one.
    let again = c.lease(&b, 8).unwrap().games;
    assert_eq!(again.len(), 1);
    assert_ne!(again[0].id, last);
}

/// The engine waits on the clock it is given: a result that counts is
/// answered once the flush that stores it with others has run, which is
/// due `RESULT_FLUSH` after it came in, on that clock, and not before.
#[tokio::test]
async fn a_result_is_answered_when_the_flush_on_the_engines_clock_has_stored_it() {
    let (c, store, _dir, clock) = coordinator(Duration::from_secs(30)).await;
    c.create_run(small("flush")).await.unwrap();
    let a = c.register_worker(1, Rank::Local);
    let game = c.lease(&a, 1).unwrap().games.remove(0);
    let start = clock.now();
    let answer = tokio::spawn({
        let (c, a, result) = (c.clone(), a.clone(), result_of(&game, Winner::Red));
        async move { c.report(&a, &[result]).await.unwrap() }
    });
    // The flush is due RESULT_FLUSH on, and until the clock gets there
    // nothing is stored or answered.
    assert_eq!(clock.until_sleeping().await, vec![start + RESULT_FLUSH]);
    assert!(!answer.is_finished());
    let waiting = store.game(game.id).await.unwrap().unwrap();
    assert!(waiting.game.result.is_none(), "{waiting:?}");
    clock.advance(RESULT_FLUSH);
    assert_eq!(answer.await.unwrap(), vec![Verdict::Committed]);
    let stored = store.game(game.id).await.unwrap().unwrap();
    assert!(stored.game.result.is_some(), "{stored:?}");
}

/// A close queues the next generation before it is stored (the workers
/// are waiting), and holds the writer lock until it is: a result of the
/// next generation that comes in meanwhile is written after its game, so
/// the `Committed` it is answered with is true. Each close is caught in
/// that window by a write lock on the database file of the test's own;
/// five closes, since which of two writers waiting on the file goes first
/// is SQLite's choice (without the writer lock, a close and a flush race
/// for the file when it is let go).
#[tokio::test]
async fn a_result_of_a_generation_queued_but_not_yet_stored_is_committed_after_it() {
    use sqlx::{ConnectOptions, Connection};
    let (c, store, dir, clock) = coordinator(Duration::from_secs(30)).await;
    let mut config = small("window");
    config.generations = 6;
    let run = c.create_run(config).await.unwrap(); // 8 games a generation
    let a = c.register_worker(1, Rank::Local);
    tokio::spawn(c.clone().drive());
    let mut held = lease_all(&c, &a, 8);
    for g in 0..5_u32 {
        // Every result but the last in; then the file is locked, and the
        // last one lets the driver close generation g.
        let (last, rest) = held.split_last().unwrap();
        let rest: Vec<Reported> = rest.iter().map(|g| result_of(g, Winner::Red)).collect();
        let verdicts = report(&c, &clock, &a, &rest).await;
        assert!(
            verdicts.iter().all(|v| *v == Verdict::Committed),
            "{verdicts:?}"
        );
        let mut lock = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(dir.path().join("s.db"))
            .connect()
            .await
            .unwrap();
        sqlx::query("BEGIN IMMEDIATE")
            .execute(&mut lock)
            .await
            .unwrap();
        let last_answer = tokio::spawn({
            let (c, a, last) = (c.clone(), a.clone(), result_of(last, Winner::Red));
            async move { c.report(&a, &[last]).await.unwrap() }
        });
        // The driver closes generation g once the last result is accepted,
        // and queues generation g + 1 at once.
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        let next = loop {
            let games = c.lease(&a, 1).unwrap().games;
            // (An exhibition of an earlier close may come first: it is left
            // unplayed, its lease far from its end on this clock.)
            let tournament = |g: &Assignment| {
                g.replay_of.is_none() && g.red.genome().is_some() && g.green.genome().is_some()
            };
            if games.first().is_some_and(tournament) {
                break games;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "generation {} was never queued",
                g + 1
            );
            tokio::task::yield_now().await;
        };
        // Queued, not stored: the close waits for the file.
        assert!(store.games(run, g + 1).await.unwrap().is_empty());
        // A result of generation g + 1 comes in now, and its flush comes
        // due while the close still waits.
        let answer = tokio::spawn({
            let (c, a, result) = (c.clone(), a.clone(), result_of(&next[0], Winner::Green));
            async move { c.report(&a, &[result]).await.unwrap() }
        });
        clock.advance(Duration::from_millis(250));
        sqlx::query("ROLLBACK").execute(&mut lock).await.unwrap();
        lock.close().await.unwrap();
        assert_eq!(last_answer.await.unwrap(), vec![Verdict::Committed]);
        assert_eq!(answer.await.unwrap(), vec![Verdict::Committed]);
        let stored = store.game(next[0].id).await.unwrap().unwrap();
        assert_eq!(stored.generation, g + 1);
        assert_eq!(
            stored.game.result.map(|o| o.winner),
            Some(Winner::Green),
            "committed means stored: {stored:?}"
        );
        held = lease_all(&c, &a, 7);
    }
}

/// A budget that leaves `genomes` bytes for genomes (no local workers).
fn budget(genomes: u64) -> coordinator::memory::Budget {
    coordinator::memory::Budget::new(
        coordinator::memory::Limit::Bytes(coordinator::memory::RESERVE + genomes),
        0,
        0,
    )
}

/// A close holds a run's generation twice: a run that would not fit beside
/// the others is refused, naming the limit, and fits once another is gone.
#[tokio::test]
async fn a_run_whose_close_would_not_fit_the_memory_limit_is_refused_naming_it() {
    let (c, store, _dir, _clock) = coordinator(Duration::from_secs(30)).await;
    let a = c.create_run(small("a")).await.unwrap();
    let held = c.genome_bytes_held();
    assert!(held > 4 * 150, "four genomes of 150 inputs: {held} bytes");
    // Room for one run's close (twice its genomes) and half a run more.
    c.set_memory(budget(held * 5 / 2)).await.unwrap();
    assert_eq!(
        c.memory_limit().map(|(_, s)| s),
        Some("--memory-limit".to_string())
    );
    // Beside run a: a conflict (it would fit alone).
    let err = c.create_run(small("b")).await.unwrap_err();
    assert!(
        matches!(&err, coordinator::service::EngineError::Conflict(m)
            if m.starts_with("a close of this run would hold")
                && m.contains("more than the")
                && m.contains("(--memory-limit) less 64.0 MiB kept for the coordinator")
                && m.ends_with("pause or delete other runs, or give the coordinator more memory")),
        "{err}"
    );
    // Too big by itself: the request is at fault, and says which field.
    let mut big = small("big");
    big.population = 40;
    let err = c.create_run(big).await.unwrap_err().to_string();
    assert!(
        err.starts_with("population: a close of this run would hold")
            && err.ends_with("make it smaller, or give the coordinator more memory"),
        "{err}"
    );

    assert_eq!(store.runs().await.unwrap().len(), 1, "nothing stored of it");
    assert_eq!(c.genome_bytes_held(), held);
    // Paused, a run still holds its genomes.
    c.set_paused(a, true).await.unwrap();
    assert!(c.create_run(small("b")).await.is_err());
    c.delete_run(a).await.unwrap();
    assert_eq!(c.genome_bytes_held(), 0);
    // Twice run a's genomes: too big to breed beside itself, but a run of
    // one generation breeds none, and its genomes count once.
    let mut twice = small("twice");
    twice.population = 8;
    assert!(
        c.create_run(twice.clone())
            .await
            .unwrap_err()
            .to_string()
            .starts_with("population: ")
    );
    twice.generations = 1;
    let once = c.create_run(twice).await.unwrap();
    c.set_paused(once, true).await.unwrap();
    c.delete_run(once).await.unwrap();
    c.create_run(small("b")).await.unwrap();
}

/// What the workers' streams hold is counted beside the genomes: with more
/// streams open than the limit leaves room for, a run's close does not fit
/// (and a paused run may not resume, naming the streams); once they close,
/// it fits again.
#[tokio::test]
async fn the_workers_streams_are_counted_in_the_memory_budget() {
    use coordinator::memory::SESSION_BYTES;
    let (c, _store, _dir, _clock) = coordinator(Duration::from_secs(30)).await;
    let a = c.create_run(small("a")).await.unwrap();
    let held = c.genome_bytes_held();
    // Room for run a's close and fifteen streams.
    c.set_memory(budget(2 * held + 15 * SESSION_BYTES))
        .await
        .unwrap();
    let fifteen: Vec<_> = (0..15).map(|_| c.stream_opened()).collect();
    c.set_paused(a, true).await.unwrap();
    c.set_paused(a, false).await.unwrap();
    let sixteenth = c.stream_opened();
    assert_eq!(c.streams_open(), 16);
    c.set_paused(a, true).await.unwrap();
    let err = c.set_paused(a, false).await.unwrap_err().to_string();
    assert!(
        err.starts_with(&format!(
            "run {a} stays paused: a close of run {a} would hold"
        )) && err.contains("less 1.0 MiB for the 16 workers' streams open"),
        "{err}"
    );
    drop(sixteenth);
    c.set_paused(a, false).await.unwrap();
    drop(fifteen);
    assert_eq!(c.streams_open(), 0);
}

/// A run whose genomes grow past what its next close needs is paused after
/// the close that grew them, with the reason, and is not resumed while it
/// would not fit; given more memory (`Limit::Cgroup` is read at every
/// look; here a second budget cannot be set, so another run makes room),
/// it goes on.
#[tokio::test]
async fn a_run_that_grows_past_the_memory_limit_is_paused_after_its_close_with_the_reason() {
    let (c, store, _dir, clock) = coordinator(Duration::from_secs(30)).await;
    let mut config = small("grows");
    config.generations = 40;
    // Tournament games only.
    config.replays = false;
    config.absolute_fitness.every = 0;
    // Structure changes every generation: 30 connections a neuron from
    // the pattern mutation, and a neuron more.
    config.mutation.pattern_rate = 1.0;
    config.mutation.add_neuron_rate = 1.0;
    let run = c.create_run(config).await.unwrap();
    let own = c.genome_bytes_held();
    // A paused run four times its size.
    let mut big = small("ballast");
    big.population = 16;
    let ballast = c.create_run(big).await.unwrap();
    c.set_paused(ballast, true).await.unwrap();
    let start = c.genome_bytes_held();
    assert!(start > 4 * own, "{start} {own}");
    // The growing run's next close fits, with a fifth of it to spare.
    c.set_memory(budget(start + own + own / 5)).await.unwrap();
    let a = c.register_worker(1, Rank::Local);
    tokio::spawn(c.clone().drive());
    // Every game it is leased played, until it is paused.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let paused = loop {
        let row = store.run(run).await.unwrap().unwrap();
        if row.status == store::RunStatus::Paused {
            break row;
        }
        assert!(
            std::time::Instant::now() < deadline && row.generations_done < 30,
            "never paused: {} generations done, {} bytes held",
            row.generations_done,
            c.genome_bytes_held()
        );
        let games = c.lease(&a, 8).unwrap().games;
        let results: Vec<Reported> = games.iter().map(|g| result_of(g, Winner::Red)).collect();
        if results.is_empty() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        } else {
            report(&c, &clock, &a, &results).await;
        }
    };
    let grown = c.genome_bytes_held();
    eprintln!(
        "paused after {} closes, holding {grown} bytes (from {start})",
        paused.generations_done
    );
    assert!(paused.generations_done >= 1 && grown > start + own / 5);
    let reason = paused.error.unwrap();
    assert!(
        reason.starts_with(&format!("paused: a close of run {run} would hold"))
            && reason.contains("(--memory-limit)")
            && reason.ends_with(
                "give the coordinator more memory and resume it, or pause or delete other runs"
            ),
        "{reason}"
    );
    // Paused: nothing of it is leased; resuming is refused while it would
    // not fit.
    assert!(c.lease(&a, 8).unwrap().games.is_empty());
    let err = c.set_paused(run, false).await.unwrap_err();
    assert!(
        matches!(&err, coordinator::service::EngineError::Conflict(m) if m.starts_with(&format!("run {run} stays paused: a close of run {run} would hold"))),
        "{err}"
    );
    // The paused ballast's genomes make the difference: gone, it fits.
    c.delete_run(ballast).await.unwrap();
    c.set_paused(run, false).await.unwrap();
    assert_eq!(store.run(run).await.unwrap().unwrap().error, None);
    // It goes on: games to lease, or (every game of the generation was
    // played before the pause) its next close.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while c.lease(&a, 8).unwrap().games.is_empty()
        && store.run(run).await.unwrap().unwrap().generations_done == paused.generations_done
    {
        assert!(
            std::time::Instant::now() < deadline,
            "resumed, it never went on"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}
