//! Kinematics, collisions, rules and stuck detection in hand-built scenes.

use arena::Pose;
use arena::config::*;
use arena::geom::Vec2;
use arena::world::Wall;
use arena::*;
use neural::{Genome, Kind, Network, Neuron};

/// A network that ignores its sensors and always commands `(left, right)`:
/// two linear output neurons with only a bias.
fn constant(left: f64, right: f64, config: &GameConfig) -> Network {
    let inputs = config.inputs();
    let lin = Neuron::new(Kind::Linear, 1);
    let mut g = Genome::unconnected(inputs, 1, &[lin, lin], vec![inputs, inputs + 1]).unwrap();
    let bias = g.bias_column();
    g.set_weight(inputs, bias, left).unwrap();
    g.set_weight(inputs + 1, bias, right).unwrap();
    Network::new(&g)
}

fn one_a_side() -> GameConfig {
    GameConfig {
        robots_per_team: 1,
        ..GameConfig::default()
    }
}

fn pose(x: f32, y: f32, heading: f32) -> Pose {
    Pose {
        position: Vec2::new(x, y),
        heading,
    }
}

fn scene<'a>(
    world: &'a World,
    config: &GameConfig,
    red: Controller<'a>,
    green: Controller<'a>,
    robots: Vec<Pose>,
    goals: [Vec2; 2],
) -> Game<'a> {
    Game::with_placement(world, config, red, green, Placement { goals, robots }).unwrap()
}

/// Goals out of the way in the corners of the 5 × 5 open world.
const FAR_GOALS: [Vec2; 2] = [Vec2::new(0.4, 0.4), Vec2::new(4.6, 0.4)];

#[test]
fn straight_line_at_top_speed() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let go = constant(1.0, 1.0, &config);
    let stop = constant(0.0, 0.0, &config);
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&stop),
        vec![pose(1.0, 2.5, 0.0), pose(1.0, 4.0, 0.0)],
        FAR_GOALS,
    );
    for _ in 0..10 {
        g.step();
    }
    let p: Vec<Pose> = g.poses().collect();
    let expected = 1.0 + 10.0 * MAX_SPEED * TICK;
    assert!((p[0].position.x - expected).abs() < 1e-4, "{:?}", p[0]);
    assert!((p[0].position.y - 2.5).abs() < 1e-5);
    assert_eq!(
        p[1].position,
        Vec2::new(1.0, 4.0),
        "a stopped robot stays put"
    );
}

#[test]
fn spinning_on_the_spot() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let spin = constant(-1.0, 1.0, &config);
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&spin),
        Controller::Network(&spin),
        vec![pose(2.0, 2.5, 0.0), pose(3.0, 4.0, 0.0)],
        FAR_GOALS,
    );
    g.step();
    let p = g.poses().next().unwrap();
    let omega = 2.0 * MAX_SPEED / WHEEL_BASE;
    assert!((p.heading - omega * TICK).abs() < 1e-5, "{p:?}");
    assert!(p.position.distance(Vec2::new(2.0, 2.5)) < 1e-5);
}

#[test]
fn arc_turns_left_when_the_right_wheel_is_faster() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let arc = constant(0.5, 1.0, &config);
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&arc),
        Controller::Network(&arc),
        vec![pose(2.0, 2.0, 0.0), pose(3.0, 4.0, 0.0)],
        FAR_GOALS,
    );
    for _ in 0..5 {
        g.step();
    }
    let p = g.poses().next().unwrap();
    assert!(
        p.heading > 0.0 && p.position.y > 2.0 && p.position.x > 2.0,
        "{p:?}"
    );
}

#[test]
fn a_robot_driven_into_a_wall_stays_outside_it() {
    // Interior wall at x = 3; the robot drives at it, then keeps pushing.
    let world = World::new("wall", 5.0, 5.0, vec![Wall::new(3.0, 1.0, 3.0, 4.0)]).unwrap();
    let config = one_a_side();
    let go = constant(1.0, 1.0, &config);
    // A slight angle makes it slide along the wall too.
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&go),
        vec![pose(2.0, 2.5, 0.1), pose(4.0, 2.5, 0.0)],
        FAR_GOALS,
    );
    for _ in 0..300 {
        g.step();
        for p in g.poses() {
            assert!(
                world.clearance(p.position) >= ROBOT_RADIUS,
                "{p:?} overlaps a wall"
            );
        }
    }
    let red = g.poses().next().unwrap();
    assert!(red.position.x < 3.0, "it never passes through: {red:?}");
    let green = g.poses().nth(1).unwrap();
    assert!(
        green.position.x <= 5.0 - ROBOT_RADIUS + 1e-3,
        "nor through the outer wall"
    );
}

#[test]
fn a_robot_driven_into_its_own_goal_stays_outside_it() {
    // Goals are static discs: a robot that drives into its own goal (which
    // it cannot capture) slides round it, and is never inside it.
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let go = constant(1.0, 1.0, &config);
    let stop = constant(0.0, 0.0, &config);
    // Red's goal just ahead of red, a little off its line so that it also
    // slides; green's far away.
    let goals = [Vec2::new(3.0, 2.55), Vec2::new(4.6, 0.4)];
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&stop),
        vec![pose(2.0, 2.5, 0.0), pose(0.5, 4.5, 0.0)],
        goals,
    );
    let mut touched = false;
    for _ in 0..120 {
        if g.step().is_some() {
            break;
        }
        let red = g.poses().next().unwrap();
        let d = red.position.distance(goals[0]);
        assert!(
            d >= GOAL_RADIUS + ROBOT_RADIUS - 1e-4,
            "{red:?} overlaps its goal ({d} m from its centre)"
        );
        touched |= d < GOAL_RADIUS + ROBOT_RADIUS + 0.01;
    }
    assert!(touched, "the robot reached its goal and was held off");
}

#[test]
fn two_robots_driven_into_each_other_do_not_overlap() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let go = constant(1.0, 1.0, &config);
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&go),
        vec![pose(2.0, 2.5, 0.0), pose(3.0, 2.52, std::f32::consts::PI)],
        FAR_GOALS,
    );
    for _ in 0..200 {
        g.step();
        let p: Vec<Pose> = g.poses().collect();
        assert!(
            p[0].position.distance(p[1].position) >= 2.0 * ROBOT_RADIUS,
            "overlap at tick {}: {p:?}",
            g.tick()
        );
    }
}

#[test]
fn a_crowd_in_a_corner_never_overlaps() {
    // Three a side, all driving into the same corner.
    let world = World::builtin("open").unwrap();
    let config = GameConfig::default();
    let go = constant(1.0, 0.9, &config);
    let robots = (0..6)
        .map(|i| pose(1.0 + 0.45 * i as f32, 1.0 + 0.3 * (i % 2) as f32, 3.0))
        .collect();
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&go),
        robots,
        [Vec2::new(4.5, 4.5), Vec2::new(2.5, 4.5)],
    );
    for _ in 0..400 {
        g.step();
        let p: Vec<Pose> = g.poses().collect();
        for i in 0..6 {
            assert!(world.clearance(p[i].position) >= ROBOT_RADIUS);
            for j in i + 1..6 {
                assert!(p[i].position.distance(p[j].position) >= 2.0 * ROBOT_RADIUS);
            }
        }
    }
}

#[test]
fn first_capture_wins() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let go = constant(1.0, 1.0, &config);
    let stop = constant(0.0, 0.0, &config);
    // Red faces green's goal 1 m away; green stands still.
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&stop),
        vec![pose(1.0, 2.5, 0.0), pose(4.0, 4.5, 0.0)],
        [Vec2::new(0.4, 4.5), Vec2::new(2.0, 2.5)],
    );
    let outcome = loop {
        if let Some(o) = g.step() {
            break o;
        }
    };
    assert_eq!(outcome.winner, Winner::Red);
    // The centre must come within CAPTURE_RADIUS: 1 − 0.35 = 0.65 m at 4 cm a tick.
    assert_eq!(outcome.ticks, (0.65f32 / (MAX_SPEED * TICK)).ceil() as u32);
    assert!(!outcome.red.saturated && !outcome.green.saturated);
    assert_eq!(g.step(), Some(outcome), "a finished game stays finished");
}

#[test]
fn simultaneous_capture_is_a_draw_and_so_is_the_time_limit() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let go = constant(1.0, 1.0, &config);
    // Mirror-symmetric: both reach the opponent goal on the same tick.
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&go),
        Controller::Network(&go),
        vec![pose(1.0, 1.5, 0.0), pose(4.0, 3.5, std::f32::consts::PI)],
        [Vec2::new(3.0, 3.5), Vec2::new(2.0, 1.5)],
    );
    let o = loop {
        if let Some(o) = g.step() {
            break o;
        }
    };
    assert_eq!(o.winner, Winner::Draw);
    assert!(o.ticks < 50);

    let short = GameConfig {
        max_ticks: 7,
        ..one_a_side()
    };
    let stop = constant(0.0, 0.0, &short);
    let o = play(
        &world,
        &short,
        Controller::Network(&stop),
        Controller::Network(&stop),
        3,
    )
    .unwrap();
    assert_eq!((o.winner, o.ticks), (Winner::Draw, 7));
}

#[test]
fn commands_beyond_the_actuator_range_are_clipped_and_count_as_saturation() {
    let world = World::builtin("open").unwrap();
    let config = GameConfig {
        max_ticks: 10,
        ..one_a_side()
    };
    let over = constant(2.0, 2.0, &config);
    let fine = constant(1.0, -1.0, &config);
    let mut g = scene(
        &world,
        &config,
        Controller::Network(&over),
        Controller::Network(&fine),
        vec![pose(1.0, 2.5, 0.0), pose(3.0, 4.0, 0.0)],
        FAR_GOALS,
    );
    g.step();
    let p = g.poses().next().unwrap();
    assert!(
        (p.position.x - (1.0 + MAX_SPEED * TICK)).abs() < 1e-5,
        "clipped to full speed"
    );
    let o = loop {
        if let Some(o) = g.step() {
            break o;
        }
    };
    assert!(o.red.saturated);
    assert!(!o.green.saturated);
}

#[test]
fn stuck_detection() {
    let world = World::builtin("open").unwrap();
    let config = GameConfig {
        max_ticks: (STUCK_WINDOW + 10) as u32,
        ..one_a_side()
    };
    let stop = constant(0.0, 0.0, &config);
    let go = constant(0.5, 0.5, &config);
    let o = Game::with_placement(
        &world,
        &config,
        Controller::Network(&stop),
        Controller::Network(&go),
        Placement {
            goals: FAR_GOALS,
            robots: vec![pose(1.0, 2.5, 0.0), pose(1.0, 3.5, 0.0)],
        },
    )
    .unwrap()
    .run();
    assert!(o.red.stuck, "standing still for a window is stuck");
    assert!(!o.green.stuck, "driving freely is not");
    assert!(o.red.best_distance == 0.0);
    let expected = 60.0 * 0.5 * MAX_SPEED * TICK;
    assert!(
        (o.green.best_distance - expected).abs() < 1e-3,
        "{}",
        o.green.best_distance
    );

    // Not yet stuck before the window has passed.
    let short = GameConfig {
        max_ticks: (STUCK_WINDOW - 1) as u32,
        ..config
    };
    let stop = constant(0.0, 0.0, &short);
    let o = play(
        &world,
        &short,
        Controller::Network(&stop),
        Controller::Network(&stop),
        1,
    )
    .unwrap();
    assert!(!o.red.stuck && !o.green.stuck);
}

#[test]
fn bad_setups_are_errors() {
    let world = World::builtin("open").unwrap();
    let config = one_a_side();
    let small = GameConfig {
        sensor_sectors: 7,
        ..one_a_side()
    };
    let wrong_inputs = constant(0.0, 0.0, &small);
    let err = Game::new(
        &world,
        &config,
        Controller::Network(&wrong_inputs),
        Controller::KnowledgeBased,
        1,
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "Red controller: the network has 35 inputs, the game needs 150"
    );
    let bad = GameConfig {
        sensor_sectors: 31,
        ..GameConfig::default()
    };
    let err = Game::new(
        &world,
        &bad,
        Controller::KnowledgeBased,
        Controller::KnowledgeBased,
        1,
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .starts_with("game.sensor_sectors: must be within 7..=30"),
        "{err}"
    );
    let err = Game::with_placement(
        &world,
        &config,
        Controller::KnowledgeBased,
        Controller::KnowledgeBased,
        Placement {
            goals: FAR_GOALS,
            robots: vec![pose(0.05, 2.5, 0.0), pose(3.0, 3.0, 0.0)],
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("robot 0"), "{err}");
}
