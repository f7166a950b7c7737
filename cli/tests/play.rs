//! `evoctf play` and `evoctf evaluate` as a user runs them.

mod common;
use common::evoctf;

#[test]
fn play_prints_the_outcome_and_writes_replays() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("game.json");
    let svg = dir.path().join("game.svg");
    let (ok, out, err) = evoctf(&[
        "play",
        "--red",
        "kb",
        "--green",
        "kb",
        "--seed",
        "3",
        "--sensor-robot",
        "0",
        "--replay",
        json.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(["red", "green", "draw"].contains(&v["winner"].as_str().unwrap()));
    assert!(v["ticks"].as_u64().unwrap() >= 1);
    assert!(v["red"]["best_distance"].as_f64().unwrap() > 0.0);
    assert_eq!(v["controllers"]["red"], "kb");
    let replay: arena::Replay =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(
        u64::from(replay.outcome.ticks),
        v["ticks"].as_u64().unwrap()
    );
    assert_eq!(replay.robots.len(), 6);
    assert!(replay.sensor.is_some());
    // Same arguments, same game; the SVG form renders it.
    let (ok, again, _) = evoctf(&[
        "play",
        "--red",
        "kb",
        "--green",
        "kb",
        "--seed",
        "3",
        "--replay",
        svg.to_str().unwrap(),
    ]);
    assert!(ok);
    assert_eq!(again, out);
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
}

#[test]
fn play_rejects_bad_arguments_with_a_message() {
    for (args, want) in [
        (
            vec![
                "play", "--red", "kb", "--green", "kb", "--seed", "1", "--world", "moon",
            ],
            "unknown built-in world",
        ),
        (
            vec![
                "play", "--red", "kb", "--green", "kb", "--seed", "1", "--replay", "x.txt",
            ],
            ".json or .svg",
        ),
        (
            vec!["play", "--red", "nope.json", "--green", "kb", "--seed", "1"],
            "cannot read genome file nope.json",
        ),
        (
            vec![
                "play",
                "--red",
                "kb",
                "--green",
                "kb",
                "--seed",
                "1",
                "--sensor-sectors",
                "40",
            ],
            "game.sensor_sectors",
        ),
        (
            vec![
                "evaluate",
                "--genome",
                "kb",
                "--opponent",
                "kb",
                "--games",
                "0",
                "--seed",
                "1",
            ],
            "--games",
        ),
    ] {
        let (ok, _, err) = evoctf(&args);
        assert!(!ok, "{args:?} should fail");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn evaluate_reports_the_tally_and_a_wilson_interval() {
    let (ok, out, err) = evoctf(&[
        "evaluate",
        "--genome",
        "kb",
        "--opponent",
        "kb",
        "--games",
        "12",
        "--seed",
        "5",
        "--json",
        "--threads",
        "2",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (w, l, d) = (
        v["wins"].as_u64().unwrap(),
        v["losses"].as_u64().unwrap(),
        v["draws"].as_u64().unwrap(),
    );
    assert_eq!(v["games"], 12);
    assert_eq!(w + l + d, 12);
    let rate = v["win_rate"].as_f64().unwrap();
    assert!((rate - w as f64 / 12.0).abs() < 1e-12);
    let ci = v["ci95"].as_array().unwrap();
    let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    assert!(lo <= rate && rate <= hi && lo >= 0.0 && hi <= 1.0);
    assert_eq!(
        v["as_red"]["wins"].as_u64().unwrap() + v["as_green"]["wins"].as_u64().unwrap(),
        w
    );
    // The thread count does not change the result.
    let (_, one_thread, _) = evoctf(&[
        "evaluate",
        "--genome",
        "kb",
        "--opponent",
        "kb",
        "--games",
        "12",
        "--seed",
        "5",
        "--json",
        "--threads",
        "1",
    ]);
    assert_eq!(one_thread, out);
}

/// `--placement` chooses where robots start; the default is `anywhere`,
/// the yardstick game; bad values and radii are refused, naming them.
#[test]
fn evaluate_and_play_take_the_placement() {
    let evaluate = |extra: &[&str]| {
        let mut args = vec![
            "evaluate",
            "--genome",
            "kb",
            "--opponent",
            "kb",
            "--games",
            "6",
            "--seed",
            "2",
            "--json",
        ];
        args.extend_from_slice(extra);
        evoctf(&args)
    };
    let (ok, default, err) = evaluate(&[]);
    assert!(ok, "{err}");
    let (ok, anywhere, _) = evaluate(&["--placement", "anywhere"]);
    assert!(ok);
    assert_eq!(default, anywhere, "anywhere is the default");
    let v: serde_json::Value = serde_json::from_str(&default).unwrap();
    assert_eq!(v["placement"], "anywhere");
    let (ok, home, err) = evaluate(&["--placement", "home", "--home-radius", "1.2"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&home).unwrap();
    assert_eq!(v["placement"], "home");
    for (args, want) in [
        (vec!["--placement", "near"], "`anywhere` or `home`"),
        (
            vec!["--placement", "home", "--home-min", "0.1"],
            "game.home_min",
        ),
        (
            vec![
                "--placement",
                "home",
                "--home-min",
                "1",
                "--home-radius",
                "0.5",
            ],
            "game.home_radius",
        ),
    ] {
        let (ok, _, err) = evaluate(&args);
        assert!(!ok, "{args:?} should fail");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    let (ok, out, err) = evoctf(&[
        "play",
        "--red",
        "kb",
        "--green",
        "kb",
        "--seed",
        "3",
        "--placement",
        "home",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["placement"], "home");
}

/// `--engine` chooses the engine (docs/MODEL.md §7); the default is engine
/// 1, the yardstick's; a number that names no engine is refused, naming it.
#[test]
fn evaluate_and_play_take_the_engine() {
    let evaluate = |extra: &[&str]| {
        let mut args = vec![
            "evaluate",
            "--genome",
            "../runtime/examples/champion.json",
            "--opponent",
            "kb",
            "--games",
            "40",
            "--seed",
            "1",
            "--json",
        ];
        args.extend_from_slice(extra);
        evoctf(&args)
    };
    let (ok, default, err) = evaluate(&[]);
    assert!(ok, "{err}");
    let (ok, one, _) = evaluate(&["--engine", "1"]);
    assert!(ok);
    assert_eq!(default, one, "engine 1 is the default");
    let v: serde_json::Value = serde_json::from_str(&default).unwrap();
    assert_eq!(v["engine"], 1);
    let (ok, two, err) = evaluate(&["--engine", "2"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&two).unwrap();
    assert_eq!(v["engine"], 2);
    assert_eq!(v["games"], 40);
    let (ok, three, err) = evaluate(&["--engine", "3"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&three).unwrap();
    assert_eq!(v["engine"], 3);
    let (ok, _, err) = evaluate(&["--engine", "4"]);
    assert!(!ok);
    assert!(err.contains("4 is not an engine this build has"), "{err}");
    let (ok, out, err) = evoctf(&[
        "play", "--red", "kb", "--green", "kb", "--seed", "3", "--engine", "2",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["engine"], 2);
    // A genome whose metadata says it was evolved on engine 2, played on
    // engine 1 (the default): it plays, with a warning that says so.
    let dir = tempfile::tempdir().unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string("../runtime/examples/champion.json").unwrap(),
    )
    .unwrap();
    doc["meta"]["engine"] = 2.into();
    let path = dir.path().join("engine2.json");
    std::fs::write(&path, doc.to_string()).unwrap();
    let path = path.to_str().unwrap();
    let play = |engine: &str| {
        evoctf(&[
            "play", "--red", path, "--green", "kb", "--seed", "3", "--engine", engine,
        ])
    };
    let (ok, _, err) = play("1");
    assert!(ok, "{err}");
    assert!(
        err.contains("was evolved on engine 2, and plays on engine 1 here"),
        "{err}"
    );
    let (ok, _, err) = play("2");
    assert!(ok && !err.contains("warning"), "{err}");
    // With no --engine, it plays on the engine its metadata names, as an
    // engine-1 genome (the committed champion names none) plays on 1.
    let (ok, out, err) = evoctf(&["play", "--red", path, "--green", "kb", "--seed", "3"]);
    assert!(ok && !err.contains("warning"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["engine"], 2, "{out}");
    let (ok, out, err) = evoctf(&[
        "evaluate",
        "--genome",
        path,
        "--opponent",
        "kb",
        "--games",
        "4",
        "--seed",
        "1",
        "--json",
    ]);
    assert!(ok && !err.contains("warning"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["engine"], 2, "{out}");
    // Two genomes that name different engines: refused, naming both,
    // unless --engine says which.
    let champion = "../runtime/examples/champion.json";
    let (ok, _, err) = evoctf(&["play", "--red", path, "--green", champion, "--seed", "3"]);
    assert!(!ok);
    assert!(
        err.contains("engine 2") && err.contains("engine 1") && err.contains("--engine"),
        "{err}"
    );
    let (ok, out, err) = evoctf(&[
        "play", "--red", path, "--green", champion, "--seed", "3", "--engine", "2",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("\"engine\":2"), "{out}");
    // And the other way: a champion of engine 1 (its metadata names no
    // engine) played on engine 2.
    let (ok, _, err) = evoctf(&[
        "play",
        "--red",
        "../runtime/examples/champion.json",
        "--green",
        "kb",
        "--seed",
        "3",
        "--engine",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(
        err.contains("was evolved on engine 1, and plays on engine 2 here"),
        "{err}"
    );
}
