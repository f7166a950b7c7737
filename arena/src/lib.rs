//! The Capture the Flag arena (paper §I, §III, §V; docs/MODEL.md §3): maze worlds,
//! differential-drive disc robots with collisions (parry2d), the video range
//! sensor, the rules, the knowledge-based controller and replays.
//!
//! A pure library: no I/O, no threads, no clock. A game is a pure function of
//! (world, [`GameConfig`], red controller, green controller, seed); the seed
//! only places robots and goals, and everything after that is deterministic.

pub mod config;
pub mod evaluation;
pub mod game;
pub mod geom;
pub mod kb;
pub mod outcome;
pub mod replay;
pub mod sensor;
mod sensor3;
pub mod world;

pub use config::{ConfigError, Engine, GameConfig, PlacementRule};
pub use game::{Arena, Controller, Game, GameError, Pilot, PilotView, Placement};
pub use geom::Pose;
pub use outcome::{Outcome, Team, TeamStats, Winner};
pub use replay::{Replay, SensorTrack, Track};
pub use sensor::{CLASSES, Class, Sensor};
pub use world::{World, WorldError, WorldSpec};

/// Derives an independent seed for stream `index` of `seed` (SplitMix64's
/// finaliser over both): game seeds of a generation, games of an
/// evaluation. Stable across versions and platforms.
pub fn derive_seed(seed: u64, index: u64) -> u64 {
    let mut z = seed
        .wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Plays one game to its end. (Many games in one world:
/// [`Arena::play`], which builds the world's walls once for all of them.)
pub fn play(
    world: &World,
    config: &GameConfig,
    red: Controller<'_>,
    green: Controller<'_>,
    seed: u64,
) -> Result<Outcome, GameError> {
    Ok(Game::new(world, config, red, green, seed)?.run())
}
