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
    // A long run's genome: 400 mutants of a random one (232 neurons, 8,860
    // connections: the lineage of neural/tests/lineage.rs, seed 2).
    let evolved = evolved();
    c.bench_function("mutate_evolved_232neurons", |b| {
        b.iter(|| black_box(mutate(black_box(&evolved), &config, &mut rng)))
    });
    c.bench_function("compile_evolved_232neurons", |b| {
        b.iter(|| black_box(Network::new(black_box(&evolved))))
    });
    c.bench_function("json_write_evolved_232neurons", |b| {
        b.iter(|| black_box(black_box(&evolved).to_json()))
    });
}

fn evolved() -> Genome {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let init = neural::InitConfig {
        density: 0.1,
        ..neural::InitConfig::default()
    };
    let mut genome = neural::random_genome(150, 2, &init, &mut rng).unwrap();
    let config = MutationConfig {
        add_neuron_rate: 0.3,
        delete_neuron_rate: 0.1,
        add_connection_rate: 0.3,
        remove_connection_rate: 0.02,
        pattern_rate: 0.2,
        pattern_channels: 5,
        ..MutationConfig::default()
    };
    for _ in 0..400 {
        genome = mutate(&genome, &config, &mut rng);
    }
    assert_eq!(genome.neuron_count(), 232);
    genome
}

criterion_group!(benches, step, mutation);
criterion_main!(benches);
