//! `cargo bench -p neural --bench network`
//!
//! The hot path (one network step of a robot controller) and the cost of
//! mutating one genome. Figures go to docs/BENCHMARKS.md.

use criterion::{Criterion, criterion_group, criterion_main};
use neural::{Engine, Genome, MutationConfig, Network, mutate};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

#[path = "common/mod.rs"]
mod common;
use common::{controller, sensor_frames};

fn step(c: &mut Criterion) {
    let frames = sensor_frames(64);
    let frames32: Vec<Vec<f32>> = frames
        .iter()
        .map(|f| f.iter().map(|&x| x as f32).collect())
        .collect();
    let mut group = c.benchmark_group("network_step");
    for density in [0.1, 0.3, 1.0] {
        let genome = controller(density, 1);
        let net = Network::new(&genome);
        let mut state = net.new_state();
        let mut out = [0.0; 2];
        let mut t = 0;
        group.bench_function(
            format!(
                "150in_20hid_d3_{:.0}pct_{}conn",
                density * 100.0,
                net.connections()
            ),
            |b| {
                b.iter(|| {
                    t = (t + 1) % frames.len();
                    net.step(&mut state, black_box(&frames[t]), &mut out)
                        .unwrap();
                    black_box(out)
                })
            },
        );
        // Both engines on the same frames, as a sensor gives them (f32).
        for engine in Engine::ALL {
            let mut state = net.new_state();
            group.bench_function(format!("engine{engine}_{:.0}pct", density * 100.0), |b| {
                b.iter(|| {
                    t = (t + 1) % frames32.len();
                    net.step_engine(engine, &mut state, black_box(&frames32[t]), &mut out)
                        .unwrap();
                    black_box(out)
                })
            });
        }
    }
    group.finish();
}

fn mutation(c: &mut Criterion) {
    let parent = controller(0.3, 2);
    let config = MutationConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    c.bench_function("mutate_150in_20hid_30pct", |b| {
        b.iter(|| black_box(mutate(black_box(&parent), &config, &mut rng)))
    });
    c.bench_function("compile_150in_20hid_30pct", |b| {
        b.iter(|| black_box(Network::new(black_box(&parent))))
    });
    let text = parent.to_json();
    c.bench_function("json_read_150in_20hid_30pct", |b| {
        b.iter(|| black_box(Genome::from_json(black_box(&text)).unwrap()))
    });
}

criterion_group!(benches, step, mutation);
criterion_main!(benches);
