//! The range sensor in hand-built scenes (docs/MODEL.md §3).

use arena::Pose;
use arena::config::*;
use arena::geom::Vec2;
use arena::sensor::{CLASSES, Class, Disc, Segment, Sensor};
use arena::world::Wall;
use arena::*;

const S: usize = 30;

fn sensor() -> Sensor {
    Sensor::new(S, std::f32::consts::PI, 4.0)
}

fn read(
    sensor: &Sensor,
    at: Vec2,
    heading: f32,
    walls: &[Segment],
    occluders: &[Segment],
    discs: &[Disc],
) -> Vec<f32> {
    let mut out = vec![-1.0; S * CLASSES];
    sensor.sense(at, heading, walls, occluders, discs, &mut out);
    out
}

fn seg(ax: f32, ay: f32, bx: f32, by: f32) -> Segment {
    Segment {
        a: Vec2::new(ax, ay),
        b: Vec2::new(bx, by),
    }
}

fn class_of(out: &[f32], class: Class) -> Vec<f32> {
    (0..S).map(|k| out[k * CLASSES + class as usize]).collect()
}

#[test]
fn a_wall_straight_ahead_lands_in_the_centre_sectors() {
    // Wall 1 m ahead, perpendicular to the heading, 3 m long.
    let wall = [seg(3.0, 1.0, 3.0, 4.0)];
    let out = read(&sensor(), Vec2::new(2.0, 2.5), 0.0, &wall, &wall, &[]);
    let walls = class_of(&out, Class::Wall);
    // Sectors are 6° wide; 0° is the boundary between sectors 14 and 15, and
    // the perpendicular foot (distance 1) lies on it.
    assert!((walls[14] - 0.75).abs() < 1e-5, "{walls:?}");
    assert!((walls[15] - 0.75).abs() < 1e-5, "{walls:?}");
    // Sector 16 spans 6°..12°: nearest point at 6°, distance 1/cos 6°.
    let d = 1.0 / 6f32.to_radians().cos();
    assert!((walls[16] - (1.0 - d / 4.0)).abs() < 1e-5, "{walls:?}");
    // The wall's ends are at ±56.3°; sectors beyond (0..=5 and 24..) see nothing.
    for k in (0..5).chain(25..S) {
        assert_eq!(walls[k], 0.0, "sector {k}: {walls:?}");
    }
    // Symmetric about the heading.
    for k in 0..S {
        assert!((walls[k] - walls[S - 1 - k]).abs() < 1e-5);
    }
    // No other class sees anything.
    for c in [
        Class::Teammate,
        Class::Opponent,
        Class::OwnGoal,
        Class::OpponentGoal,
    ] {
        assert!(class_of(&out, c).iter().all(|v| *v == 0.0));
    }
}

#[test]
fn things_to_the_left_land_in_high_sectors_and_behind_in_none() {
    let s = sensor();
    // A wall piece to the left (+y in the robot frame when heading 0).
    let left = [seg(1.5, 3.5, 2.5, 3.5)];
    let out = class_of(
        &read(&s, Vec2::new(2.0, 2.5), 0.0, &left, &left, &[]),
        Class::Wall,
    );
    assert!(
        out[..15].iter().all(|v| *v == 0.0) && out[15..].iter().any(|v| *v > 0.0),
        "{out:?}"
    );
    // The same wall behind the robot (heading π/2 turned around: heading −π/2).
    let out = class_of(
        &read(
            &s,
            Vec2::new(2.0, 2.5),
            -std::f32::consts::FRAC_PI_2,
            &left,
            &left,
            &[],
        ),
        Class::Wall,
    );
    assert!(out.iter().all(|v| *v == 0.0), "{out:?}");
    // Beyond range: nothing.
    let far = [seg(9.0, 0.0, 9.0, 5.0)];
    let out = class_of(
        &read(&s, Vec2::new(2.0, 2.5), 0.0, &far, &far, &[]),
        Class::Wall,
    );
    assert!(out.iter().all(|v| *v == 0.0));
}

#[test]
fn a_robot_ahead_is_seen_at_its_nearest_point_unless_a_wall_hides_it() {
    let s = sensor();
    let opponent = [Disc {
        centre: Vec2::new(4.0, 2.5),
        radius: ROBOT_RADIUS,
        class: Class::Opponent,
    }];
    let out = class_of(
        &read(&s, Vec2::new(2.0, 2.5), 0.0, &[], &[], &opponent),
        Class::Opponent,
    );
    // Centre 2 m ahead on the 14|15 boundary; nearest point 1.9 m away.
    let want = 1.0 - 1.9 / 4.0;
    assert!(
        (out[15] - want).abs() < 1e-5 || (out[14] - want).abs() < 1e-5,
        "{out:?}"
    );
    // It subtends ±2.9°, inside sectors 14 and 15 only.
    assert_eq!(out.iter().filter(|v| **v > 0.0).count(), 2, "{out:?}");
    // A wall between hides it; the wall itself is seen.
    let wall = [seg(3.0, 1.0, 3.0, 4.0)];
    let out = read(&s, Vec2::new(2.0, 2.5), 0.0, &wall, &wall, &opponent);
    assert!(class_of(&out, Class::Opponent).iter().all(|v| *v == 0.0));
    assert!(class_of(&out, Class::Wall)[14] > 0.7);
    // An outer wall (not an occluder) does not hide it.
    let out = read(&s, Vec2::new(2.0, 2.5), 0.0, &wall, &[], &opponent);
    assert!(class_of(&out, Class::Opponent).iter().any(|v| *v > 0.0));
}

#[test]
fn a_near_disc_covers_several_sectors_with_edge_distances() {
    let s = sensor();
    // A goal 0.5 m ahead: it subtends ±17.5°, sectors 12..=17.
    let goal = [Disc {
        centre: Vec2::new(2.5, 2.5),
        radius: GOAL_RADIUS,
        class: Class::OpponentGoal,
    }];
    let out = class_of(
        &read(&s, Vec2::new(2.0, 2.5), 0.0, &[], &[], &goal),
        Class::OpponentGoal,
    );
    let seen: Vec<usize> = (0..S).filter(|&k| out[k] > 0.0).collect();
    assert_eq!(seen, vec![12, 13, 14, 15, 16, 17], "{out:?}");
    assert!((out[14] - (1.0 - 0.35 / 4.0)).abs() < 1e-5);
    // Sector 16's nearest point is where its 6° edge enters the disc.
    let a = 6f32.to_radians();
    let d = 0.5 * a.cos() - (0.15f32.powi(2) - (0.5 * a.sin()).powi(2)).sqrt();
    assert!(
        (out[16] - (1.0 - d / 4.0)).abs() < 1e-4,
        "{} vs {}",
        out[16],
        1.0 - d / 4.0
    );
    assert!(out[17] < out[16] && out[16] < out[15]);
}

#[test]
fn a_narrower_field_of_view_sees_less() {
    // 60° field of view: a wall at 40° to the left is outside it.
    let s = Sensor::new(10, 60f32.to_radians(), 4.0);
    let wall = [seg(3.0, 3.3, 3.0, 4.0)];
    let mut out = vec![0.0; 50];
    s.sense(Vec2::new(2.0, 2.5), 0.0, &wall, &wall, &[], &mut out);
    assert!(out.iter().all(|v| *v == 0.0), "{out:?}");
    // A long wall straddling the edge is seen only inside it.
    let wall = [seg(3.0, 1.0, 3.0, 4.0)];
    s.sense(Vec2::new(2.0, 2.5), 0.0, &wall, &wall, &[], &mut out);
    let walls: Vec<f32> = (0..10).map(|k| out[k * 5]).collect();
    let edge = 1.0 - (1.0 / 30f32.to_radians().cos()) / 4.0;
    assert!(
        (walls[9] - (1.0 - (1.0 / 24f32.to_radians().cos()) / 4.0)).abs() < 1e-5,
        "{walls:?} {edge}"
    );
}

#[test]
fn classes_are_relative_to_the_team() {
    // Mirror-symmetric scene: red at left facing right, green at right facing
    // left, each with its own goal behind the opponent… as seen by each, the
    // readings are identical.
    let world = World::new("lane", 6.0, 5.0, vec![Wall::new(3.0, 4.0, 3.0, 5.0)]).unwrap();
    let config = GameConfig {
        robots_per_team: 1,
        ..GameConfig::default()
    };
    let placement = Placement {
        goals: [Vec2::new(5.0, 2.5), Vec2::new(1.0, 2.5)],
        robots: vec![
            Pose {
                position: Vec2::new(2.0, 2.5),
                heading: 0.0,
            },
            Pose {
                position: Vec2::new(4.0, 2.5),
                heading: std::f32::consts::PI,
            },
        ],
    };
    let mut g = Game::with_placement(
        &world,
        &config,
        Controller::KnowledgeBased,
        Controller::KnowledgeBased,
        placement,
    )
    .unwrap();
    let red = g.sense(0).to_vec();
    let green = g.sense(1).to_vec();
    let opp = |v: &[f32]| class_of(v, Class::Opponent);
    let own = |v: &[f32]| class_of(v, Class::OwnGoal);
    assert!(
        opp(&red).iter().any(|p| *p > 0.0),
        "red sees green as an opponent"
    );
    assert!(
        own(&red).iter().any(|p| *p > 0.0),
        "red sees its own goal beyond green"
    );
    assert!(
        class_of(&red, Class::OpponentGoal)
            .iter()
            .all(|p| *p == 0.0),
        "green's goal is behind red"
    );
    for k in 0..S * CLASSES {
        // The scene is the mirror image (left ↔ right) for green.
        let (sector, class) = (k / CLASSES, k % CLASSES);
        let mirrored = (S - 1 - sector) * CLASSES + class;
        assert!(
            (red[k] - green[mirrored]).abs() < 1e-4,
            "element {k}: {} vs {}",
            red[k],
            green[mirrored]
        );
    }
}
