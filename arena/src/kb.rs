//! The knowledge-based controller (paper §V-C): a hand-written opponent "of
//! well-defined abilities". It reads the same sensor vector as an evolved
//! network and drives the same two wheels, and it holds no memory between
//! ticks, so its behaviour is a function of what it sees:
//!
//! 1. **Goal seeking.** If the opponent's goal is visible in any sector, it
//!    turns towards the sector where it is nearest and drives at it, slowing
//!    its forward speed in proportion to how far it has to turn.
//! 2. **Avoidance.** Otherwise, if a wall, a robot or its own goal is closer
//!    than 0.45 m in the central third of its view, it turns on the spot —
//!    to the left (the side a right-hand wall follower turns to), unless the
//!    left half of its view is more crowded than the right.
//! 3. **Exploring by wall following** (right hand). Otherwise it keeps a wall
//!    on its right at about 0.3 m: it bears right when the nearest thing on
//!    its right is further than 0.45 m (or absent), left when nearer than
//!    0.2 m, and drives straight in between.
//!
//! Commands stay within `[−1, 1]`, so it never saturates.

use crate::sensor::{CLASSES, Class, Sensor};

/// Obstacle distance that triggers avoidance (m).
const AVOID: f32 = 0.45;
/// Wall-following band on the right (m).
const FOLLOW_NEAR: f32 = 0.2;
const FOLLOW_FAR: f32 = 0.45;

/// Which of its three rules the controller follows on a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// 1: the opponent's goal is in view; robots and walls are ignored.
    GoalSeeking,
    /// 2: something is nearer than 0.45 m ahead; the side it turns to is
    /// chosen by what is within 0.9 m on either half of its view.
    Avoidance,
    /// 3: right-hand wall following, by what is within 0.45 m on its right.
    WallFollowing,
}

/// Wheel commands `[left, right]` for one tick.
pub fn command(readings: &[f32], sensor: &Sensor) -> [f32; 2] {
    decide(readings, sensor).1
}

/// The rule followed on a tick with these readings, and the commands.
pub fn decide(readings: &[f32], sensor: &Sensor) -> (Rule, [f32; 2]) {
    let s = sensor.sectors();
    let range = sensor.range();
    let at = |k: usize, c: Class| readings[k * CLASSES + c as usize];
    let distance = |p: f32| {
        if p > 0.0 {
            (1.0 - p) * range
        } else {
            f32::INFINITY
        }
    };

    // 1. Head for the opponent goal.
    let best = (0..s)
        .map(|k| (k, at(k, Class::OpponentGoal)))
        .filter(|(_, p)| *p > 0.0)
        .fold(None, |best: Option<(usize, f32)>, (k, p)| match best {
            Some((_, bp)) if bp >= p => best,
            _ => Some((k, p)),
        });
    let half = sensor.sector_angle(s - 1).abs().max(1e-3);
    if let Some((k, _)) = best {
        let turn = (sensor.sector_angle(k) / half).clamp(-1.0, 1.0);
        let forward = 1.0 - 0.6 * turn.abs();
        return (
            Rule::GoalSeeking,
            [
                (forward - 0.5 * turn).clamp(-1.0, 1.0),
                (forward + 0.5 * turn).clamp(-1.0, 1.0),
            ],
        );
    }

    // Nearest obstacle (wall, robot, own goal) per sector.
    let obstacle = |k: usize| {
        [
            Class::Wall,
            Class::Teammate,
            Class::Opponent,
            Class::OwnGoal,
        ]
        .iter()
        .map(|c| distance(at(k, *c)))
        .fold(f32::INFINITY, f32::min)
    };
    let nearest = |ks: std::ops::Range<usize>| ks.map(obstacle).fold(f32::INFINITY, f32::min);

    // 2. Avoid what is in front.
    let third = s / 3;
    if nearest(third..s - third) < AVOID {
        let crowd = |ks: std::ops::Range<usize>| -> f32 {
            ks.map(|k| (AVOID * 2.0 - obstacle(k)).max(0.0)).sum()
        };
        let left_crowded = crowd(s / 2..s) > crowd(0..s / 2) + 0.5;
        let turn = if left_crowded {
            [0.6, -0.6]
        } else {
            [-0.6, 0.6]
        };
        return (Rule::Avoidance, turn);
    }

    // 3. Follow the wall on the right.
    let right = nearest(0..third.max(1));
    let bear = if right > FOLLOW_FAR {
        [1.0, 0.55]
    } else if right < FOLLOW_NEAR {
        [0.55, 1.0]
    } else {
        [1.0, 1.0]
    };
    (Rule::WallFollowing, bear)
}
