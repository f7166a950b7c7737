//! A fixed workload for counting (callgrind's instructions, `perf stat`'s
//! user cycles), steadier than wall-clock time on a shared machine:
//! STEPS (default 200,000) steps of the benchmark controller of `benches/network.rs`
//! (150 inputs, 20 hidden, 2 outputs, δ = 3) at DENSITY (default 0.3) on
//! ENGINE (default 1): `step_profile [DENSITY [STEPS [ENGINE]]]`.
//! `cargo build --release -p neural --example step_profile &&
//!  perf stat -e cycles:u,instructions:u target/release/examples/step_profile 0.3`
use neural::{Engine, Network};

#[path = "../benches/common/mod.rs"]
mod common;
use common::{controller, sensor_frames};

fn main() {
    let density: f64 = std::env::args()
        .nth(1)
        .map_or(0.3, |a| a.parse().expect("DENSITY is a number"));
    let net = Network::new(&controller(density, 1));
    let frames: Vec<Vec<f32>> = sensor_frames(64)
        .iter()
        .map(|f| f.iter().map(|&x| x as f32).collect())
        .collect();
    let engine: Engine = std::env::args()
        .nth(3)
        .map_or(Engine::V1, |a| a.parse().expect("ENGINE is 1, 2 or 3"));
    let mut state = net.new_state_for(engine);
    let mut out = [0.0; 2];
    let mut sum = 0.0;
    let steps: usize = std::env::args()
        .nth(2)
        .map_or(200_000, |a| a.parse().expect("STEPS is a number"));
    for i in 0..steps {
        net.step_engine(engine, &mut state, &frames[i % 64], &mut out)
            .expect("valid inputs");
        sum += out[0];
    }
    println!("{} connections, {sum}", net.connections());
}
