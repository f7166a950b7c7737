//! A fixed workload for counting (callgrind's instructions, `perf stat`'s
//! user cycles), steadier than wall-clock time on a shared machine:
//! STEPS (default 200,000) steps of the benchmark controller of `benches/network.rs`
//! (150 inputs, 20 hidden, 2 outputs, δ = 3) at DENSITY (default 0.3): `step_profile [DENSITY [STEPS]]`.
//! `cargo build --release -p neural --example step_profile &&
//!  perf stat -e cycles:u,instructions:u target/release/examples/step_profile 0.3`
use neural::{Genome, Kind, Network, Neuron};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

fn main() {
    let density: f64 = std::env::args()
        .nth(1)
        .map_or(0.3, |a| a.parse().expect("DENSITY is a number"));
    let net = Network::new(&controller(density, 1));
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let frames: Vec<Vec<f64>> = (0..64)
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
        .collect();
    let mut state = net.new_state();
    let mut out = [0.0; 2];
    let mut sum = 0.0;
    let steps: usize = std::env::args()
        .nth(2)
        .map_or(200_000, |a| a.parse().expect("STEPS is a number"));
    for i in 0..steps {
        net.step(&mut state, &frames[i % 64], &mut out)
            .expect("valid inputs");
        sum += out[0];
    }
    println!("{} connections, {sum}", net.connections());
}
