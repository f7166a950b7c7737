//! `evoctf experiment` and `evoctf report` as a user runs them: real
//! processes, real files.

use std::path::Path;

mod common;
use common::evoctf;

/// Small and quick: four controllers, short games, one opponent from a hall
/// of fame, two training worlds.
const CONFIG: &str = r#"
name = "tiny"
population = 4
generations = 6
[game]
max_ticks = 120
[absolute_fitness]
every = 3
games = 4
[training]
worlds = [{ random = 11 }]
[training.hall_of_fame]
size = 2
"#;

fn run(dir: &Path, threads: &str) -> (bool, String) {
    let config = dir.join("tiny.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let out = dir.join("out");
    let (ok, _, err) = evoctf(&[
        "experiment",
        "--config",
        config.to_str().unwrap(),
        "--seeds",
        "1-2",
        "--out",
        out.to_str().unwrap(),
        "--games",
        "6",
        "--unseen",
        "open,random:9001",
        "--threads",
        threads,
    ]);
    (ok, err)
}

fn files(dir: &Path) -> Vec<(String, String)> {
    let mut all = Vec::new();
    for seed in ["seed-1", "seed-2"] {
        for f in [
            "generations.json",
            "generations.csv",
            "champion.json",
            "evaluation.json",
        ] {
            let path = dir.join("out").join(seed).join(f);
            all.push((
                format!("{seed}/{f}"),
                std::fs::read_to_string(path).unwrap(),
            ));
        }
    }
    for f in ["summary.json", "summary.md"] {
        all.push((
            f.into(),
            std::fs::read_to_string(dir.join("out").join(f)).unwrap(),
        ));
    }
    all
}

#[test]
fn an_experiment_writes_the_same_files_whatever_the_threads() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (ok, err) = run(a.path(), "1");
    assert!(ok, "{err}");
    let (ok, err) = run(b.path(), "2");
    assert!(ok, "{err}");
    let (one, two) = (files(a.path()), files(b.path()));
    assert_eq!(one, two);
    // What the files say.
    let generations: serde_json::Value = serde_json::from_str(&one[0].1).unwrap();
    assert_eq!(generations.as_array().unwrap().len(), 6);
    assert!(
        generations[2]["absolute"]["wins"].is_u64(),
        "measured at generation 2"
    );
    assert!(generations[0]["absolute"].is_null());
    let csv = &one[1].1;
    assert_eq!(csv.lines().count(), 7, "a header and six generations");
    let champion = neural::Genome::from_json(&one[2].1).unwrap();
    assert_eq!(champion.inputs(), 150);
    let evaluation: serde_json::Value = serde_json::from_str(&one[3].1).unwrap();
    assert_eq!(evaluation["trained"]["world"], "fig6");
    assert_eq!(evaluation["unseen"].as_array().unwrap().len(), 2);
    let games = |v: &serde_json::Value| {
        v["wins"].as_u64().unwrap() + v["losses"].as_u64().unwrap() + v["draws"].as_u64().unwrap()
    };
    assert_eq!(games(&evaluation["trained"]), 6);
    assert_eq!(games(&evaluation["unseen_pooled"]), 12);
    let summary: serde_json::Value = serde_json::from_str(&one[8].1).unwrap();
    assert_eq!(games(&summary["trained_pooled"]), 12, "two seeds");
    assert!(one[9].1.contains("| all |"), "{}", one[9].1);
    // When each seed passed the paper's Fig. 5 landmarks.
    let landmarks = &summary["per_seed"][0]["landmarks"];
    for key in ["first_win", "first_fitness_3", "mode2_from"] {
        assert!(
            landmarks[key].is_u64() || landmarks[key].is_null(),
            "{key}: {landmarks}"
        );
    }

    // The report draws from these files.
    let charts = a.path().join("charts");
    let out = a.path().join("out");
    let (ok, table, err) = evoctf(&[
        "report",
        "--out",
        charts.to_str().unwrap(),
        "--paper",
        out.to_str().unwrap(),
        "--strong",
        out.to_str().unwrap(),
        "--option",
        &format!("same again={}", out.display()),
        "--paper-home",
        out.to_str().unwrap(),
        "--strong-home",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert_eq!(table.lines().count(), 7, "{table}");
    assert!(
        table.contains("| strong recipe, home | anywhere |"),
        "{table}"
    );
    for svg in [
        "fig5-paper.svg",
        "fig5-strong.svg",
        "fig5-paper-home.svg",
        "fig5-strong-home.svg",
        "absolute.svg",
        "fig8.svg",
    ] {
        let text = std::fs::read_to_string(charts.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.len() > 1000, "{svg}");
    }
}

#[test]
fn bad_experiments_are_refused_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "population = 5\n").unwrap();
    let out = dir.path().join("out");
    let (o, c) = (out.to_str().unwrap(), config.to_str().unwrap());
    for (args, want) in [
        (vec!["experiment", "--config", c, "--out", o], "population"),
        (vec!["experiment", "--seeds", "5-1", "--out", o], "--seeds"),
        (
            vec!["experiment", "--unseen", "fig6", "--out", o],
            "training world",
        ),
        (vec!["experiment", "--unseen", "moon", "--out", o], "moon"),
        (vec!["experiment", "--games", "0", "--out", o], "--games"),
        (
            vec!["experiment", "--config", "/nonexistent.toml", "--out", o],
            "/nonexistent.toml",
        ),
        // An override is checked as the file's own keys are: it may mend
        // the file, or name what it breaks.
        (
            vec![
                "experiment",
                "--config",
                c,
                "--set",
                "populaton=4",
                "--out",
                o,
            ],
            "populaton",
        ),
        (
            vec!["experiment", "--set", "population=3", "--out", o],
            "population",
        ),
        (
            vec!["experiment", "--set", "population", "--out", o],
            "--set",
        ),
    ] {
        let (ok, _, err) = evoctf(&args);
        assert!(!ok, "{args:?} should fail");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// `--set` overrides a value of the configuration file: the experiment runs
/// what the file says with it (its summary shows the configuration run).
#[test]
fn an_override_changes_what_is_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        CONFIG.replace("generations = 6", "generations = 2"),
    )
    .unwrap();
    let out = dir.path().join("out");
    // `evoctf experiment ARGS --games 2 --unseen none --out OUT`: its
    // summary.
    let summary_of = |args: &[&str], out: &Path| -> serde_json::Value {
        let mut all = vec!["experiment"];
        all.extend_from_slice(args);
        all.extend([
            "--games",
            "2",
            "--unseen",
            "none",
            "--out",
            out.to_str().unwrap(),
        ]);
        let (ok, _, err) = evoctf(&all);
        assert!(ok, "{err}");
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
    };
    let summary = summary_of(
        &[
            "--config",
            config.to_str().unwrap(),
            "--set",
            "population=6",
            "--set",
            "game.placement=home",
        ],
        &out,
    );
    assert_eq!(summary["config"]["population"], 6);
    assert_eq!(summary["config"]["game"]["placement"], "home");
    assert_eq!(
        summary["config"]["generations"], 2,
        "the file's own values stay"
    );
    // A file that names no engine: the engine for new runs.
    assert_eq!(summary["config"]["game"]["engine"], 2);
    // No file: the paper's experiment, engine 1 (its figures' engine), with
    // the overrides on it.
    let summary = summary_of(
        &[
            "--set",
            "population=4",
            "--set",
            "generations=1",
            "--set",
            "game.max_ticks=50",
            "--set",
            "absolute_fitness.every=0",
        ],
        &dir.path().join("paper"),
    );
    assert_eq!(summary["config"]["game"]["engine"], 1, "{summary}");
    assert_eq!(summary["config"]["name"], "paper");
    assert_eq!(summary["config"]["population"], 4);
}

/// `evoctf report --experiment EXPORT`: every arm's figures and a table of
/// the arms from an experiment the service ran (tests/data holds the export
/// of a 2 × 2 experiment: `mutation.weight_rate` swept, two seeds).
#[test]
fn a_report_draws_an_experiments_arms() {
    let dir = tempfile::tempdir().unwrap();
    let export = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/experiment-export.json");
    let out = dir.path().join("report");
    let (ok, stdout, err) = evoctf(&[
        "report",
        "--experiment",
        export.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    for file in [
        "arms-best.svg",
        "arms-mean.svg",
        "arms-wins.svg",
        "absolute.svg",
        "fig8.svg",
    ] {
        let svg = std::fs::read_to_string(out.join(file)).unwrap();
        assert!(svg.starts_with("<svg"), "{file}");
    }
    let best = std::fs::read_to_string(out.join("arms-best.svg")).unwrap();
    assert!(
        best.contains("mutation.weight_rate=0.05 (mean of 2 seeds"),
        "{best}"
    );
    let wins = std::fs::read_to_string(out.join("arms-wins.svg")).unwrap();
    assert!(
        wins.contains("Games won per generation")
            && wins.contains("mutation.weight_rate=0.2 (mean of 2 seeds"),
        "{wins}"
    );
    let fig8 = std::fs::read_to_string(out.join("fig8.svg")).unwrap();
    assert!(
        fig8.contains("Nelson et al. 2003") && fig8.contains("mutation.weight_rate=0.2, unseen")
    );
    // Each arm's two runs pooled: 0 / 3 / 3 in fig6 and 0 / 6 / 0 in the
    // open arena each.
    let md = std::fs::read_to_string(out.join("arms.md")).unwrap();
    assert_eq!(stdout, md);
    assert!(md.contains("| mutation.weight_rate=0.05 | 2 |"), "{md}");
    assert!(
        md.contains("| 0 / 6 / 6 | 0.0 % [0.0, 24.2] | 0 / 12 / 0 |"),
        "{md}"
    );
    // Not an export: refused, naming the file.
    let (ok, _, err) = evoctf(&[
        "report",
        "--experiment",
        "/nonexistent.json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("/nonexistent.json"), "{err}");
    let (ok, _, err) = evoctf(&["report", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("--paper"), "{err}");
}
