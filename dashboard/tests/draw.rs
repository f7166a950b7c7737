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
    // Each robot's mark stands where its track ends, in the track's units.
    for (i, track) in replay.robots.iter().enumerate() {
        let at = format!(
            r#"class="robot" data-robot="{i}" transform="translate({} {}) rotate("#,
            track.x_mm.last().unwrap(),
            track.y_mm.last().unwrap()
        );
        assert!(svg.contains(&at), "{at}");
    }
    insta::assert_snapshot!(svg);
}

#[test]
fn network_drawing_snapshot() {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut g = neural::random_genome(35, 2, &neural::InitConfig::default(), &mut rng).unwrap();
    let config = neural::MutationConfig {
        add_neuron_rate: 0.5,
        add_connection_rate: 0.6,
        ..Default::default()
    };
    for _ in 0..30 {
        g = neural::mutate(&g, &config, &mut rng);
    }
    let svg = dashboard::draw::network_svg(&g);
    assert_eq!(svg.matches("class=\"input\"").count(), 35);
    assert_eq!(
        svg.matches("class=\"neuron\"").count(),
        g.neuron_count() - 35
    );
    assert_eq!(svg.matches("class=\"edge").count(), g.connection_count());
    assert!(svg.contains("left wheel") && svg.contains("right wheel"));
    insta::assert_snapshot!(svg);
    let dot = dashboard::draw::network_dot(&g);
    assert!(dot.starts_with("digraph controller {"));
    assert_eq!(dot.matches(" -> ").count(), g.connection_count());
}
