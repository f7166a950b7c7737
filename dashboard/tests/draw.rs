use arena::{Controller, Game, GameConfig, World};

#[test]
fn replay_svg_snapshot() {
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig {
        max_ticks: 60,
        ..GameConfig::default()
    };
    let (_, replay) = Game::new(
        &world,
        &config,
        Controller::KnowledgeBased,
        Controller::KnowledgeBased,
        5,
    )
    .unwrap()
    .run_with_replay(None);
    let svg = dashboard::draw::replay_svg(&replay);
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
    assert_eq!(svg.matches("class=\"path\"").count(), 6);
    assert_eq!(svg.matches("class=\"goal\"").count(), 2);
    assert_eq!(svg.matches("<line").count(), world.walls.len() + 6);
    insta::assert_snapshot!(svg);
}
