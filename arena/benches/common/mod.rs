//! The benchmark controller, shared by `benches/game.rs` and
//! `examples/game_profile.rs` so both play the same games.

use neural::{Genome, Kind, Neuron};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 150 inputs, 20 hidden, 2 outputs, δ = 3, each entry of W present with
/// probability `density`; sigmoid outputs, so the robots keep moving and the
/// game runs its full 1000 ticks rather than ending early in a capture.
pub fn controller(density: f64, seed: u64) -> Genome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut non_inputs: Vec<Neuron> = (0..20)
        .map(|_| {
            Neuron::new(
                Kind::EVOLVABLE[rng.random_range(0..4)],
                rng.random_range(1..=3),
            )
        })
        .collect();
    non_inputs.push(Neuron::new(Kind::Sigmoid, 1));
    non_inputs.push(Neuron::new(Kind::Sigmoid, 1));
    let n = 150 + non_inputs.len();
    let mut g = Genome::unconnected(150, 3, &non_inputs, vec![n - 2, n - 1]).unwrap();
    for row in 150..n {
        for col in 0..=n {
            if rng.random_bool(density) {
                g.set_weight(row, col, rng.random_range(-1.0..1.0)).unwrap();
            }
        }
    }
    g
}
