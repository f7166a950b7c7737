//! The benchmark controller and sensor frames, shared by `benches/network.rs`
//! and `examples/step_profile.rs` so both measure the same thing.
#![allow(dead_code)]

use neural::{Genome, Kind, Neuron};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The benchmark controller: 150 inputs, 20 hidden neurons, 2
/// outputs, δ = 3, each entry of W present with probability `density`.
pub fn controller(density: f64, seed: u64) -> Genome {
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

pub fn sensor_frames(count: usize) -> Vec<Vec<f64>> {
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
