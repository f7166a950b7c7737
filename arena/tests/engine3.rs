//! Engine 3 reads what engine 2 reads (docs/MODEL.md §7): the same scenes,
//! the robots where a game left them, every reading of every robot within
//! 1e-4 relative or 1e-5 absolute of engine 2's.
//!
//! What may differ, and only that: a reading where engine 2's own reading
//! jumps under a nudge of the robot smaller than any rounding matters to a
//! game (1e-4 m or 1e-4 rad): a disc whose line of sight grazes a wall's
//! end, a wall or a disc exactly on a sector boundary. Those are counted,
//! and must stay rare.

use arena::geom::Vec2;
use arena::{Controller, Engine, Game, GameConfig, Placement, PlacementRule, Pose, World};
use proptest::prelude::*;

const TOLERANCE_REL: f32 = 1e-4;
const TOLERANCE_ABS: f32 = 1e-5;
const NUDGE: f32 = 1e-4;

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= TOLERANCE_ABS.max(TOLERANCE_REL * a.abs().max(b.abs()))
}

fn world(n: u8) -> World {
    match n {
        0 => World::builtin("fig6").unwrap(),
        1 => World::builtin("open").unwrap(),
        n => World::random(u64::from(n)),
    }
}

/// Every robot's readings on `engine`, with the robots and goals placed
/// as given (`None` if the places are not free space).
fn readings(world: &World, engine: Engine, placement: &Placement) -> Option<Vec<Vec<f32>>> {
    let config = GameConfig {
        engine,
        ..GameConfig::default()
    };
    let kb = Controller::KnowledgeBased;
    let mut game = Game::with_placement(world, &config, kb, kb, placement.clone()).ok()?;
    Some(
        (0..placement.robots.len())
            .map(|i| game.sense(i).to_vec())
            .collect(),
    )
}

/// Robot `i` nudged: moved or turned by `NUDGE`.
fn nudged(placement: &Placement, i: usize, how: usize) -> Placement {
    let mut p = placement.clone();
    let r = &mut p.robots[i];
    match how {
        0 => r.heading += NUDGE,
        1 => r.heading -= NUDGE,
        2 => r.position += Vec2::new(NUDGE, 0.0),
        3 => r.position -= Vec2::new(NUDGE, 0.0),
        4 => r.position += Vec2::new(0.0, NUDGE),
        _ => r.position -= Vec2::new(0.0, NUDGE),
    }
    p
}

/// Compares the two engines at every tick of a KB game; returns (readings
/// compared, readings that differ where engine 2 jumps under a nudge).
fn compare(world: &World, placement: PlacementRule, seed: u64, ticks: u32) -> (usize, usize) {
    let config = GameConfig {
        engine: Engine::V2,
        placement,
        ..GameConfig::default()
    };
    let kb = Controller::KnowledgeBased;
    let mut game = Game::new(world, &config, kb, kb, seed).unwrap();
    let (mut compared, mut jumps) = (0, 0);
    for _ in 0..ticks {
        let places = Placement {
            goals: game.goals(),
            robots: game.poses().collect::<Vec<Pose>>(),
        };
        let two = readings(world, Engine::V2, &places).unwrap();
        let three = readings(world, Engine::V3, &places).unwrap();
        for (i, (a, b)) in two.iter().zip(&three).enumerate() {
            for (k, (&x, &y)) in a.iter().zip(b).enumerate() {
                compared += 1;
                if close(x, y) {
                    continue;
                }
                // Allowed only where engine 2 itself jumps under a nudge.
                let jumps_here = (0..6).any(|how| {
                    readings(world, Engine::V2, &nudged(&places, i, how))
                        .is_some_and(|n| !close(n[i][k], x))
                });
                assert!(
                    jumps_here,
                    "{} seed {seed} tick {}: robot {i} reading {k} (sector {}, class {}): engine 2 {x}, engine 3 {y}, and engine 2 does not jump there",
                    world.name,
                    game.tick(),
                    k / 5,
                    k % 5
                );
                jumps += 1;
            }
        }
        if game.step().is_some() {
            break;
        }
    }
    (compared, jumps)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn engine_3_reads_what_engine_2_reads(w in 0u8..6, home: bool, seed in 0u64..1000) {
        let placement = if home { PlacementRule::Home } else { PlacementRule::Anywhere };
        let (compared, jumps) = compare(&world(w), placement, seed, 40);
        // Discontinuities are rare: at most one reading in 500.
        prop_assert!(jumps * 500 <= compared, "{jumps} of {compared} readings differ at a jump");
    }
}

#[test]
fn engine_3_reads_the_fig6_games_of_the_benchmark() {
    let (compared, jumps) = compare(&world(0), PlacementRule::Anywhere, 7, 300);
    eprintln!("compared {compared}, jumps {jumps}");
    assert!(compared > 50_000, "{compared}");
    assert!(jumps * 500 <= compared, "{jumps} of {compared}");
}
