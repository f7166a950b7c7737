//! `cargo bench -p arena --bench game`
//!
//! The benchmark game: world `fig6`, 3 robots a side, 30 sectors
//! (150 inputs), two controllers of 20 hidden neurons, 1000 ticks. The
//! figure of merit is robot-ticks per second on one core: 6 × ticks played ÷
//! time. Also the parts: sensing alone, network alone, and a whole game of
//! knowledge-based controllers.

use arena::{Controller, Game, GameConfig, World};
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
    let config = GameConfig::default();
    let mut group = c.benchmark_group("game_fig6_3v3_30sectors");
    group.sample_size(20);
    for density in [0.1, 0.3] {
        let a = Network::new(&controller(density, 1));
        let b = Network::new(&controller(density, 2));
        let (ca, cb) = (Controller::Network(&a), Controller::Network(&b));
        let t = ticks(&world, &config, ca, cb, 7);
        group.throughput(Throughput::Elements(6 * t));
        group.bench_function(
            format!("nets_20hidden_{:.0}pct_{t}ticks", density * 100.0),
            |bench| bench.iter(|| black_box(Game::new(&world, &config, ca, cb, 7).unwrap().run())),
        );
    }
    let kb = Controller::KnowledgeBased;
    let long = GameConfig {
        max_ticks: 1000,
        ..GameConfig::default()
    };
    // KB games end early in captures; report them per robot-tick too.
    let t = ticks(&world, &long, kb, kb, 11);
    group.throughput(Throughput::Elements(6 * t));
    group.bench_function(format!("kb_vs_kb_{t}ticks"), |bench| {
        bench.iter(|| black_box(Game::new(&world, &long, kb, kb, 11).unwrap().run()))
    });
    group.finish();

    // Sensing alone: one robot's 150 readings.
    let mut g = Game::new(&world, &config, kb, kb, 7).unwrap();
    for _ in 0..20 {
        g.step();
    }
    let mut group = c.benchmark_group("parts");
    group.throughput(Throughput::Elements(1));
    let mut i = 0;
    group.bench_function("sense_one_robot_fig6_30sectors", |bench| {
        bench.iter(|| {
            i = (i + 1) % 6;
            black_box(g.sense(i)[0])
        })
    });
    group.finish();
}

criterion_group!(benches, game);
criterion_main!(benches);
