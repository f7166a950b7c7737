//! Whole games: determinism, the reciprocal game, replays, the
//! knowledge-based controller against random controllers, and worlds.

use arena::*;
use neural::{InitConfig, Network, random_genome};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn random_net(seed: u64) -> Network {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Network::new(&random_genome(150, 2, &InitConfig::default(), &mut rng).unwrap())
}

#[test]
fn same_inputs_same_game_bit_for_bit() {
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig::default();
    let (a, b) = (random_net(1), random_net(2));
    let play = |seed| {
        Game::new(
            &world,
            &config,
            Controller::Network(&a),
            Controller::Network(&b),
            seed,
        )
        .unwrap()
        .run_with_replay(Some(0))
    };
    let (o1, r1) = play(42);
    let (o2, r2) = play(42);
    assert_eq!(o1, o2);
    assert_eq!(r1, r2);
    assert_eq!(
        serde_json::to_string(&r1).unwrap(),
        serde_json::to_string(&r2).unwrap()
    );
    // A replay reports the same outcome as a plain run.
    let plain = arena::play(
        &world,
        &config,
        Controller::Network(&a),
        Controller::Network(&b),
        42,
    )
    .unwrap();
    assert_eq!(plain, o1);
    // In an arena (the world's walls built once for many games): the same
    // game, replay and all.
    let shared = Arena::new(world.clone());
    for _ in 0..2 {
        let (o, r) = Game::in_arena(
            &shared,
            &config,
            Controller::Network(&a),
            Controller::Network(&b),
            42,
        )
        .unwrap()
        .run_with_replay(Some(0));
        assert_eq!((o, &r), (o1, &r1));
    }
    let in_arena = shared
        .play(
            &config,
            Controller::Network(&a),
            Controller::Network(&b),
            42,
        )
        .unwrap();
    assert_eq!(in_arena, o1);
    // Different seeds: different places, different games.
    let (_, r3) = play(43);
    assert_ne!(r1.goals, r3.goals);
    assert_ne!(r1.robots, r3.robots);
}

#[test]
fn the_reciprocal_game_swaps_colours_and_places() {
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig::default();
    let a = random_net(5);
    let (o, r) = Game::new(
        &world,
        &config,
        Controller::Network(&a),
        Controller::KnowledgeBased,
        9,
    )
    .unwrap()
    .run_with_replay(None);
    let (o_rec, r_rec) = Game::new(
        &world,
        &config,
        Controller::KnowledgeBased,
        Controller::Network(&a),
        9,
    )
    .unwrap()
    .run_with_replay(None);
    // Same seed: same goals and start places.
    assert_eq!(r.goals, r_rec.goals);
    for (x, y) in r.robots.iter().zip(&r_rec.robots) {
        assert_eq!((x.x_mm[0], x.y_mm[0]), (y.x_mm[0], y.y_mm[0]));
    }
    // The KB controller wins from either side against a random network.
    assert_eq!(o.winner, Winner::Green, "{o:?}");
    assert_eq!(o_rec.winner, Winner::Red, "{o_rec:?}");
}

#[test]
fn kb_beats_random_controllers_in_nearly_every_game() {
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig::default();
    let games = 40;
    let mut kb_wins = 0;
    for i in 0..games {
        let net = random_net(1000 + i);
        let seed = derive_seed(77, i);
        let (red, green, kb) = if i % 2 == 0 {
            (
                Controller::KnowledgeBased,
                Controller::Network(&net),
                Winner::Red,
            )
        } else {
            (
                Controller::Network(&net),
                Controller::KnowledgeBased,
                Winner::Green,
            )
        };
        let o = play(&world, &config, red, green, seed).unwrap();
        if o.winner == kb {
            kb_wins += 1;
        }
    }
    assert!(kb_wins >= 36, "KB won only {kb_wins} of {games}");
}

#[test]
fn kb_never_saturates_and_explores_when_it_sees_no_goal() {
    // On the random maze worlds the KB controller still finds the goal.
    let config = GameConfig::default();
    let mut wins = 0;
    for seed in 0..10 {
        let world = World::random(seed);
        let o = play(
            &world,
            &config,
            Controller::KnowledgeBased,
            Controller::KnowledgeBased,
            seed,
        )
        .unwrap();
        assert!(!o.red.saturated && !o.green.saturated);
        if o.winner != Winner::Draw {
            wins += 1;
        }
    }
    assert!(
        wins >= 8,
        "only {wins} of 10 KB-vs-KB games ended in a capture"
    );
}

#[test]
fn replay_snapshot_of_a_seeded_game() {
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig::default();
    let net = random_net(3);
    let (outcome, replay) = Game::new(
        &world,
        &config,
        Controller::KnowledgeBased,
        Controller::Network(&net),
        2024,
    )
    .unwrap()
    .run_with_replay(Some(0));
    let json = serde_json::to_string(&replay).unwrap();
    let tracks: Vec<String> = replay
        .robots
        .iter()
        .map(|t| {
            let last = t.x_mm.len() - 1;
            let path: f64 = (1..=last)
                .map(|i| {
                    let dx = f64::from(t.x_mm[i] - t.x_mm[i - 1]);
                    let dy = f64::from(t.y_mm[i] - t.y_mm[i - 1]);
                    (dx * dx + dy * dy).sqrt()
                })
                .sum();
            format!(
                "{:?}: ({}, {}) -> ({}, {}) mm, path {:.0} mm",
                t.team, t.x_mm[0], t.y_mm[0], t.x_mm[last], t.y_mm[last], path
            )
        })
        .collect();
    let sensor = replay.sensor.as_ref().unwrap();
    let summary = format!(
        "outcome: {outcome:?}\ngoals: {:?}\n{}\nsensor frames: {} of {} values\nreplay JSON: {} bytes (under 150 kB: {})",
        replay.goals,
        tracks.join("\n"),
        sensor.readings.len(),
        sensor.readings[0].len(),
        json.len() / 1000 * 1000,
        json.len() < 150_000,
    );
    insta::assert_snapshot!(summary);
}

#[test]
fn worlds_are_valid_and_connected() {
    for name in arena::world::BUILTIN {
        let w = World::builtin(name).unwrap();
        assert!(w.is_connected(config_radius(), 0.05), "{name}");
    }
    for seed in 0..25 {
        let w = World::random(seed);
        // A random world passes the same checks as a hand-made one.
        let again = World::new(&w.name, w.width, w.height, w.walls.clone()).unwrap();
        assert_eq!(again, w);
        assert!(w.is_connected(config_radius(), 0.05), "random:{seed}");
        assert_eq!(World::random(seed), w, "a pure function of the seed");
        // Every seed gives a placeable game.
        assert!(Placement::draw(&w, 3, seed).is_ok(), "random:{seed}");
    }
    assert_ne!(World::random(1), World::random(2));
}

fn config_radius() -> f32 {
    arena::config::ROBOT_RADIUS
}

#[test]
fn world_specs_and_errors() {
    assert_eq!(
        "fig6".parse::<WorldSpec>().unwrap(),
        WorldSpec::Named("fig6".into())
    );
    assert_eq!(
        "random:7".parse::<WorldSpec>().unwrap(),
        WorldSpec::Random { random: 7 }
    );
    assert_eq!(
        r#"{"random": 7}"#.parse::<WorldSpec>().unwrap(),
        WorldSpec::Random { random: 7 }
    );
    assert!("random:x".parse::<WorldSpec>().is_err());
    let err = World::from_spec(&WorldSpec::Named("moon".into())).unwrap_err();
    assert_eq!(
        err.to_string(),
        "world: unknown built-in world \"moon\" (known: open, fig6)"
    );
    let err = World::new("w", 0.5, 5.0, vec![]).unwrap_err();
    assert!(err.to_string().starts_with("world.width"), "{err}");
    let err = World::new(
        "w",
        5.0,
        5.0,
        vec![arena::world::Wall::new(1.0, 1.0, 6.0, 1.0)],
    )
    .unwrap_err();
    assert!(err.to_string().starts_with("world.walls[0]"), "{err}");
    let err = World::new(
        "w",
        5.0,
        5.0,
        vec![arena::world::Wall::new(1.0, f32::NAN, 2.0, 1.0)],
    )
    .unwrap_err();
    assert!(err.to_string().starts_with("world.walls[0]"), "{err}");
}

#[test]
fn placements_keep_their_separations() {
    use arena::config::*;
    let world = World::builtin("fig6").unwrap();
    for seed in 0..50 {
        let p = Placement::draw(&world, 3, seed).unwrap();
        assert!(p.goals[0].distance(p.goals[1]) >= world.minimal_competence_distance());
        for g in p.goals {
            assert!(world.clearance(g) >= GOAL_WALL_CLEARANCE);
        }
        for (i, r) in p.robots.iter().enumerate() {
            assert!(world.clearance(r.position) >= START_WALL_CLEARANCE);
            for g in p.goals {
                assert!(g.distance(r.position) >= START_GOAL_SEPARATION);
            }
            for o in &p.robots[..i] {
                assert!(o.position.distance(r.position) >= START_ROBOT_SEPARATION);
            }
        }
    }
}
