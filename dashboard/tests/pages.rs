//! The dashboard's pages, rendered from fixed data: snapshots of the whole
//! HTML (`cargo insta review` after an intended change), and the escaping of
//! every text that comes from a user.

use dashboard::pages::{
    ArmLine, ArmRun, ExperimentCharts, ExperimentLine, Pooled, RollbackLine, RunCard,
    experiment_html, index_html, run_html,
};

fn card(name: &str, training: Vec<(String, String)>) -> RunCard {
    RunCard {
        id: 3,
        name: name.into(),
        status: "running".into(),
        generations_done: 1,
        generations: 10,
        population: 60,
        world: "fig6".into(),
        game: arena::GameConfig {
            placement: arena::PlacementRule::Home,
            ..arena::GameConfig::default()
        }
        .summary(),
        training,
        tags: vec!["sweep".into(), "home start".into()],
        note: "Seed 3 of the **home** sweep.".into(),
        forked_from: None,
        error: None,
    }
}

#[test]
fn the_index_page() {
    let runs = [
        card("paper", vec![]),
        card("<b>bold</b> & \"quoted\"", vec![]),
    ];
    insta::assert_snapshot!(index_html(&runs, None, &[]));
}

#[test]
fn the_run_page() {
    let run = card(
        "strong",
        vec![(
            "training.opponents".into(),
            "6 opponents <from> the population".into(),
        )],
    );
    insta::assert_snapshot!(run_html(
        &run,
        "<svg id=\"f\"></svg>",
        "<svg id=\"w\"></svg>",
        "<svg id=\"a\"></svg>",
        Some("<svg id=\"n\"></svg>"),
        &[RollbackLine {
            from: 9,
            to: 4,
            worker: "w3-1f2e".into(),
            reason: "its result for game 812 disagreed with two other workers'".into(),
            at: "2026-12-14T04:00:00.000Z".into(),
        }],
    ));
}

#[test]
fn user_text_is_escaped_everywhere() {
    let evil = "<script>alert(1)</script>\"'&";
    let mut run = card(evil, vec![(evil.into(), evil.into())]);
    run.status = evil.into();
    run.world = evil.into();
    run.tags = vec![evil.into()];
    run.note = evil.into();
    for page in [
        index_html(std::slice::from_ref(&run), Some(evil), &[]),
        run_html(
            &run,
            "",
            "",
            "",
            None,
            &[RollbackLine {
                from: 2,
                to: 1,
                worker: evil.into(),
                reason: evil.into(),
                at: evil.into(),
            }],
        ),
    ] {
        assert!(!page.contains("<script>alert"), "{page}");
        assert!(
            page.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
            "{page}"
        );
    }
}

fn experiment(name: &str, arm: &str) -> (ExperimentLine, Vec<ArmLine>) {
    let pooled = Pooled {
        wins: 30,
        losses: 40,
        draws: 10,
        win_rate: 0.375,
        ci95: [0.28, 0.48],
    };
    (
        ExperimentLine {
            id: 2,
            name: name.into(),
            runs: 2,
            finished: 1,
            created_at: "2026-12-18T02:00:00.000Z".into(),
        },
        vec![ArmLine {
            label: arm.into(),
            runs: vec![
                ArmRun {
                    id: 5,
                    seed: 1,
                    status: "finished".into(),
                    generations_done: 10,
                    generations: 10,
                },
                ArmRun {
                    id: 6,
                    seed: 2,
                    status: "running".into(),
                    generations_done: 4,
                    generations: 10,
                },
            ],
            best: Some(2.5),
            mean: Some(0.75),
            absolute: Some(pooled),
            evaluated: 1,
            own: Some(pooled),
            unseen: None,
        }],
    )
}

#[test]
fn the_experiment_page() {
    let (e, arms) = experiment("placement", "game.placement=home");
    insta::assert_snapshot!(experiment_html(
        &e,
        "{\"name\": \"placement\"}",
        &arms,
        &ExperimentCharts {
            best: Some("<svg id=\"b\"></svg>"),
            mean: Some("<svg id=\"m\"></svg>"),
            wins: Some("<svg id=\"w\"></svg>"),
            absolute: None,
            fig8: Some("<svg id=\"8\"></svg>"),
        },
        false,
    ));
}

#[test]
fn an_experiments_text_is_escaped() {
    let evil = "<script>alert(1)</script>";
    let (e, arms) = experiment(evil, evil);
    let page = experiment_html(&e, evil, &arms, &ExperimentCharts::default(), true);
    assert!(!page.contains("<script>alert"), "{page}");
    assert!(
        page.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
        "{page}"
    );
    let index = index_html(&[], None, &[e]);
    assert!(!index.contains("<script>alert"), "{index}");
}

/// The login page: where to go next is kept (escaped), and the problem of
/// the last try is said.
#[test]
fn the_login_page() {
    insta::assert_snapshot!(dashboard::pages::login_html(
        "/runs/1?a=\"x\"&b=2",
        Some("That token is neither the operator's nor a reader's.")
    ));
}
