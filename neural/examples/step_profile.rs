//! A fixed workload for instruction-count profiling (callgrind), steadier
//! than wall-clock time on a shared machine:
//! `cargo build --release -p neural --example step_profile &&
//!  valgrind --tool=callgrind target/release/examples/step_profile`
use neural::{InitConfig, MutationConfig, Network, mutate, random_genome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut g = random_genome(150, 2, &InitConfig::default(), &mut rng).expect("valid config");
    let config = MutationConfig {
        add_neuron_rate: 1.0,
        add_connection_rate: 1.0,
        ..MutationConfig::default()
    };
    while g.neuron_count() < 172 {
        g = mutate(&g, &config, &mut rng);
    }
    let net = Network::new(&g);
    let frames: Vec<Vec<f64>> = (0..64)
        .map(|_| (0..150).map(|_| rng.random_range(0.0..1.0)).collect())
        .collect();
    let mut state = net.new_state();
    let mut out = [0.0; 2];
    let mut sum = 0.0;
    for i in 0..100_000 {
        net.step(&mut state, &frames[i % 64], &mut out)
            .expect("valid inputs");
        sum += out[0];
    }
    println!("{} connections, {sum}", net.connections());
}
