//! `cargo bench -p neural --bench network`
//!
//! The hot path (one network step of a robot controller) and the cost of
//! mutating one genome. Figures go to docs/BENCHMARKS.md.

use criterion::{Criterion, criterion_group, criterion_main};
use neural::{Genome, Kind, MutationConfig, Network, Neuron, mutate};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// The benchmark controller: 150 inputs, 20 hidden neurons, 2
/// outputs, δ = 3, each entry of W present with probability `density`.
fn controller(density: f64, seed: u64) -> Genome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inputs = 150;
    let non_inputs: Vec<Neuron> = (0..22)
        .map(|_| {
            Neuron::new(
                Kind::EVOLVABLE[rng.random_range(0..4)],
                rng.random_range(1..=3),
            )
        })
        .collect();
    let n = inputs + non_inputs.len();
    let mut g = Genome::unconnected(inputs, 3, &non_inputs, vec![n - 2, n - 1]).unwrap();
    for row in inputs..n {
        for col in 0..=n {
            if rng.random_bool(density) {
                g.set_weight(row, col, rng.random_range(-2.0..2.0)).unwrap();
            }
        }
    }
    g
}

fn sensor_frames(count: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    (0..count)
        .map(|_| {
            (0..150)
                .map(|_| {
                    if rng.random_bool(0.2) {
                        rng.random::<f64>()
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

fn step(c: &mut Criterion) {
    let frames = sensor_frames(64);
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
