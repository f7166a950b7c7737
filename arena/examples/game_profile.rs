//! Fixed workloads of whole games for A/B timing on a shared machine (run
//! two builds alternately, compare user times):
//! * `game_profile bench N`: N benchmark games of `benches/game.rs` (fig6,
//!   3 v 3, 20-hidden networks at 10 %, 1000 ticks), set-up included;
//! * `game_profile champion GENOME N`: N games of an evolved champion
//!   against itself from seeds 0..N (short games: set-up counts);
//! * `game_profile setup GENOME N`: only the set-up (`Game::new`) of those
//!   N games, none played;
//! * `game_profile arena-setup GENOME N`: the same set-up in one
//!   [`arena::Arena`] (the world's walls built once, as the worker and the
//!   in-process run do).
//!
//! `EVOCTF_ENGINE=2` (or 3) plays them on that engine (docs/MODEL.md §7;
//! default 1).
use arena::{Arena, Controller, Game, GameConfig, World};
use neural::Network;

#[path = "../benches/common/mod.rs"]
mod common;
use common::controller;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig {
        engine: std::env::var("EVOCTF_ENGINE").map_or(arena::Engine::V1, |e| {
            e.parse().expect("EVOCTF_ENGINE is 1, 2 or 3")
        }),
        ..GameConfig::default()
    };
    let (a, b, n) = match args.get(1).map(String::as_str) {
        Some("bench") => (controller(0.1, 1), controller(0.1, 2), &args[2]),
        Some("champion" | "setup" | "arena-setup") => {
            let text = std::fs::read_to_string(&args[2]).expect("GENOME is readable");
            let g = neural::GenomeDocument::from_json(&text)
                .expect("GENOME is a genome")
                .genome;
            (g.clone(), g, &args[3])
        }
        _ => {
            panic!("usage: game_profile bench N | game_profile champion|setup|arena-setup GENOME N")
        }
    };
    let n: u64 = n.parse().expect("N is a number");
    let bench = args[1] == "bench";
    let (na, nb) = (Network::new(&a), Network::new(&b));
    let mut ticks = 0u64;
    let arena = Arena::new(world.clone());
    for seed in 0..n {
        let seed = if bench { 7 } else { seed };
        let (red, green) = (Controller::Network(&na), Controller::Network(&nb));
        let g = if args[1] == "arena-setup" {
            Game::in_arena(&arena, &config, red, green, seed)
        } else {
            Game::new(&world, &config, red, green, seed)
        }
        .unwrap();
        if args[1].ends_with("setup") {
            ticks += u64::from(g.tick());
        } else {
            ticks += u64::from(g.run().ticks);
        }
    }
    println!("{n} games, {ticks} ticks");
}
