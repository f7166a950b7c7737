//! Runs the sensor many times for a profiler (callgrind counts instructions,
//! which on this shared machine is steadier than time):
//! `cargo build --release -p arena --example sense_profile &&
//!  valgrind --tool=callgrind target/release/examples/sense_profile [WORLD]`
//! (WORLD: `fig6`, the default, or a builtin's name, or `random:N`);
//! `EVOCTF_ENGINE=2` (or 3) senses with that engine (default 1).
use arena::{Controller, Game, GameConfig, World};

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "fig6".into());
    let world = match name.strip_prefix("random:") {
        Some(n) => World::random(n.parse().expect("random:N has a number")),
        None => World::builtin(&name).expect("WORLD is a builtin world"),
    };
    let config = GameConfig {
        engine: std::env::var("EVOCTF_ENGINE").map_or(arena::Engine::V1, |e| {
            e.parse().expect("EVOCTF_ENGINE is 1, 2 or 3")
        }),
        ..GameConfig::default()
    };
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
