//! Runs the sensor many times for a profiler (callgrind counts instructions,
//! which on this shared machine is steadier than time):
//! `cargo build --release -p arena --example sense_profile &&
//!  valgrind --tool=callgrind target/release/examples/sense_profile`
use arena::{Controller, Game, GameConfig, World};

fn main() {
    let world = World::builtin("fig6").expect("fig6 exists");
    let config = GameConfig::default();
    let kb = Controller::KnowledgeBased;
    let mut game = Game::new(&world, &config, kb, kb, 7).expect("valid game");
    for _ in 0..20 {
        game.step();
    }
    let mut sum = 0.0;
    for i in 0..60_000 {
        sum += game.sense(i % 6)[0];
    }
    println!("{sum}");
}
