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
        assert!(
            Placement::draw(&w, &GameConfig::default(), seed).is_ok(),
            "random:{seed}"
        );
        let home = GameConfig {
            placement: PlacementRule::Home,
            ..GameConfig::default()
        };
        assert!(Placement::draw(&w, &home, seed).is_ok(), "random:{seed}");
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
        let p = Placement::draw(&world, &GameConfig::default(), seed).unwrap();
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

/// A digest of the places `anywhere` draws for 200 seeds in four worlds
/// and three team sizes, computed with the code of release 0.3 (before the
/// placement option): the rule every earlier run was played with.
#[test]
fn anywhere_draws_the_places_of_every_earlier_release() {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |v: f32| {
        for b in v.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for w in [
        World::builtin("fig6").unwrap(),
        World::builtin("open").unwrap(),
        World::random(9001),
        World::random(101),
    ] {
        for n in [1usize, 3, 5] {
            let config = GameConfig {
                robots_per_team: n,
                ..GameConfig::default()
            };
            for seed in 0..200u64 {
                let p = Placement::draw(&w, &config, seed).unwrap();
                for g in p.goals {
                    eat(g.x);
                    eat(g.y);
                }
                for r in p.robots {
                    eat(r.position.x);
                    eat(r.position.y);
                    eat(r.heading);
                }
            }
        }
    }
    assert_eq!(h, ANYWHERE_DIGEST, "{h:#018x}");
}

const ANYWHERE_DIGEST: u64 = 0x9b55_ac46_7f34_ddf6;

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

    /// `home` places every robot in the ring around its own goal, clear of
    /// the opponent's goal, the walls and the other robots; goals as ever.
    #[test]
    fn home_placements_obey_their_rules(
        seed in proptest::prelude::any::<u64>(),
        world in 0u64..12,
        robots in 1usize..=4,
        near in 0.3f32..0.8,
        width in 0.1f32..1.5,
    ) {
        use arena::config::*;
        let world = match world {
            0 => World::builtin("fig6").unwrap(),
            1 => World::builtin("open").unwrap(),
            k => World::random(9000 + k),
        };
        let config = GameConfig {
            robots_per_team: robots,
            placement: PlacementRule::Home,
            home_min: near,
            home_radius: near + width,
            ..GameConfig::default()
        };
        proptest::prop_assert!(config.validate().is_ok());
        // A ring may have no room in a cramped maze: then the error names
        // the world, the seed and the rule.
        let p = match Placement::draw(&world, &config, seed) {
            Ok(p) => p,
            Err(e) => {
                let text = e.to_string();
                proptest::prop_assert!(
                    text.contains(&world.name) && text.contains(&seed.to_string())
                        && text.contains("placement home"),
                    "{}", text
                );
                return Ok(());
            }
        };
        proptest::prop_assert_eq!(&Placement::draw(&world, &config, seed).unwrap(), &p);
        proptest::prop_assert!(p.goals[0].distance(p.goals[1]) >= world.minimal_competence_distance());
        for g in p.goals {
            proptest::prop_assert!(world.clearance(g) >= GOAL_WALL_CLEARANCE);
        }
        proptest::prop_assert_eq!(p.robots.len(), 2 * robots);
        for (i, r) in p.robots.iter().enumerate() {
            let (own, other) = if i < robots { (0, 1) } else { (1, 0) };
            let home = r.position.distance(p.goals[own]);
            proptest::prop_assert!(home >= near && home <= near + width, "robot {} at {} m from its goal", i, home);
            proptest::prop_assert!(r.position.distance(p.goals[other]) >= START_GOAL_SEPARATION);
            proptest::prop_assert!(world.clearance(r.position) >= START_WALL_CLEARANCE);
            proptest::prop_assert!(r.heading.is_finite() && r.heading.abs() <= std::f32::consts::PI);
            for o in &p.robots[..i] {
                proptest::prop_assert!(o.position.distance(r.position) >= START_ROBOT_SEPARATION);
            }
        }
        // The game starts from those places.
        let game = arena::Game::new(&world, &config, Controller::KnowledgeBased, Controller::KnowledgeBased, seed).unwrap();
        let poses: Vec<_> = game.poses().collect();
        proptest::prop_assert_eq!(poses, p.robots);
    }
}

#[test]
fn home_placement_that_cannot_be_drawn_is_an_error_naming_world_seed_and_rule() {
    // Eight robots a side within 0.3–0.4 m of a goal cannot stand 0.4 m apart.
    let config = GameConfig {
        robots_per_team: 8,
        placement: PlacementRule::Home,
        home_min: 0.3,
        home_radius: 0.4,
        ..GameConfig::default()
    };
    let world = World::builtin("fig6").unwrap();
    let err = Placement::draw(&world, &config, 7).unwrap_err().to_string();
    assert_eq!(
        err,
        "world fig6: no room to place the robots (seed 7, placement home: robots 0.3–0.4 m from their own goal, at least 1 m from the other, 0.2 m from walls and 0.4 m apart); the world is too cramped for this configuration"
    );
}

#[test]
fn home_bounds_are_validated() {
    let home = |near: f32, far: f32| GameConfig {
        placement: PlacementRule::Home,
        home_min: near,
        home_radius: far,
        ..GameConfig::default()
    };
    assert!(home(0.4, 1.0).validate().is_ok());
    for (near, far, field) in [
        (0.2, 1.0, "game.home_min"),
        (f32::NAN, 1.0, "game.home_min"),
        (0.4, 0.45, "game.home_radius"),
        (0.4, 11.0, "game.home_radius"),
        (2.0, 1.0, "game.home_radius"),
    ] {
        assert_eq!(
            home(near, far).validate().unwrap_err().field,
            field,
            "{near} {far}"
        );
    }
    assert_eq!("home".parse::<PlacementRule>(), Ok(PlacementRule::Home));
    assert!(
        "near"
            .parse::<PlacementRule>()
            .unwrap_err()
            .contains("`anywhere` or `home`")
    );
}

/// A pilot sees the whole game: its robot, the goals and every pose; a
/// team whose pilot stands still never moves, and KB captures against it.
#[test]
fn a_pilot_drives_its_team_with_the_whole_game_in_view() {
    #[derive(Debug)]
    struct Still;
    impl Pilot for Still {
        fn command(&self, view: &PilotView<'_>) -> [f32; 2] {
            assert_eq!(view.poses.len(), 6);
            assert_eq!(view.team, Team::Green);
            assert!(view.robot >= 3);
            assert_eq!(view.readings.len(), 150);
            [0.0, 0.0]
        }
    }
    let world = World::builtin("open").unwrap();
    let config = GameConfig::default();
    let mut game = Game::new(
        &world,
        &config,
        Controller::KnowledgeBased,
        Controller::Pilot(&Still),
        4,
    )
    .unwrap();
    let start: Vec<Pose> = game.poses().collect();
    let outcome = loop {
        if let Some(o) = game.step() {
            break o;
        }
    };
    assert_eq!(outcome.winner, Winner::Red, "{outcome:?}");
    let end: Vec<Pose> = game.poses().collect();
    assert_eq!(&start[3..], &end[3..], "the still team stayed put");
    assert_ne!(&start[..3], &end[..3]);
}
