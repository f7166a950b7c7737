//! `cargo bench -p arena --bench game`
//!
//! The benchmark game: world `fig6`, 3 robots a side, 30 sectors
//! (150 inputs), two controllers of 20 hidden neurons, 1000 ticks. The
//! figure of merit is robot-ticks per second on one core: 6 × ticks played ÷
//! time. Also the parts: sensing alone, network alone, a whole game of
//! knowledge-based controllers and short games of an evolved champion
//! against KB; each on both engines (docs/MODEL.md §7), side by side.

use arena::{Controller, Engine, Game, GameConfig, World};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use neural::Network;
use std::hint::black_box;

#[path = "common/mod.rs"]
mod common;
use common::controller;

/// Ticks a game between these two controllers lasts (for throughput).
fn ticks(world: &World, config: &GameConfig, a: Controller, b: Controller, seed: u64) -> u64 {
    u64::from(Game::new(world, config, a, b, seed).unwrap().run().ticks)
}

fn game(c: &mut Criterion) {
    let world = World::builtin("fig6").unwrap();
    let champion = neural::GenomeDocument::from_json(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../runtime/examples/champion.json"
        ))
        .unwrap(),
    )
    .unwrap()
    .genome;
    let champion = Network::new(&champion);
    let mut group = c.benchmark_group("game_fig6_3v3_30sectors");
    group.sample_size(20);
    for engine in Engine::ALL {
        let config = GameConfig {
            engine,
            ..GameConfig::default()
        };
        for density in [0.1, 0.3] {
            let a = Network::new(&controller(density, 1));
            let b = Network::new(&controller(density, 2));
            let (ca, cb) = (Controller::Network(&a), Controller::Network(&b));
            let t = ticks(&world, &config, ca, cb, 7);
            group.throughput(Throughput::Elements(6 * t));
            group.bench_function(
                format!(
                    "engine{engine}/nets_20hidden_{:.0}pct_{t}ticks",
                    density * 100.0
                ),
                |bench| {
                    bench.iter(|| black_box(Game::new(&world, &config, ca, cb, 7).unwrap().run()))
                },
            );
        }
        let kb = Controller::KnowledgeBased;
        // KB games end early in captures; report them per robot-tick too.
        let t = ticks(&world, &config, kb, kb, 11);
        group.throughput(Throughput::Elements(6 * t));
        group.bench_function(format!("engine{engine}/kb_vs_kb_{t}ticks"), |bench| {
            bench.iter(|| black_box(Game::new(&world, &config, kb, kb, 11).unwrap().run()))
        });
        // Short evolved games: the committed champion against KB, 16 seeds
        // (as a tournament or an evaluation plays them).
        let ch = Controller::Network(&champion);
        let t: u64 = (0..16)
            .map(|seed| ticks(&world, &config, ch, kb, seed))
            .sum();
        group.throughput(Throughput::Elements(6 * t));
        group.bench_function(
            format!("engine{engine}/champion_vs_kb_16games_{t}ticks"),
            |bench| {
                bench.iter(|| {
                    for seed in 0..16 {
                        black_box(Game::new(&world, &config, ch, kb, seed).unwrap().run());
                    }
                })
            },
        );
    }
    group.finish();

    // Sensing alone: one robot's 150 readings.
    let mut group = c.benchmark_group("parts");
    group.throughput(Throughput::Elements(1));
    for engine in Engine::ALL {
        let config = GameConfig {
            engine,
            ..GameConfig::default()
        };
        let kb = Controller::KnowledgeBased;
        let mut g = Game::new(&world, &config, kb, kb, 7).unwrap();
        for _ in 0..20 {
            g.step();
        }
        let mut i = 0;
        group.bench_function(
            format!("engine{engine}/sense_one_robot_fig6_30sectors"),
            |bench| {
                bench.iter(|| {
                    i = (i + 1) % 6;
                    black_box(g.sense(i)[0])
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, game);
criterion_main!(benches);
