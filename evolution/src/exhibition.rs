//! The games a generation adds beside its tournament, for people rather
//! than for evolution: the champion's first two games again, recorded as
//! replays, and every `absolute_fitness.every` generations the champion
//! against the knowledge-based controller (the §V-C protocol). They never
//! feed fitness, selection, the hall of fame or the choice of a champion.

use crate::config::RunConfig;
use crate::cycle::{PlannedGame, Seat};
use arena::Team;
use arena::evaluation::evaluation_game;

/// What an exhibition game is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExhibitionKind {
    /// One of the champion's tournament games, played again with a replay
    /// recorded.
    Replay,
    /// One game of an absolute-fitness measurement against KB.
    Absolute,
}

impl ExhibitionKind {
    pub fn name(self) -> &'static str {
        match self {
            ExhibitionKind::Replay => "replay",
            ExhibitionKind::Absolute => "absolute",
        }
    }
}

/// Who plays a side of an exhibition game: a seat of the generation, or
/// the knowledge-based controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Seat(Seat),
    /// The knowledge-based controller.
    Kb,
}

/// One exhibition game of generation `g`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exhibition {
    pub kind: ExhibitionKind,
    /// Its number among the generation's games of this kind.
    pub idx: u32,
    pub red: Side,
    pub green: Side,
    /// Index into the run's training worlds.
    pub world: usize,
    pub seed: u64,
    /// The champion's side.
    pub side: Team,
    /// The robot whose sensor readings a replay records (the champion's
    /// first robot; red robots come first).
    pub sensor_robot: u32,
}

/// The seed of generation `g`'s absolute-fitness measurement.
pub fn absolute_seed(config: &RunConfig, generation: u32) -> u64 {
    arena::derive_seed(config.seed ^ 0x000A_B501_u64, u64::from(generation))
}

/// Whether generation `g` measures its champion against KB.
pub fn measures_absolute(config: &RunConfig, generation: u32) -> bool {
    let every = config.absolute_fitness.every;
    every > 0 && (generation + 1).is_multiple_of(every)
}

/// Whether generation `g` records its champion's games as replays
/// (`replays`, `replays_every`, `replays_on_change`); `champion_changed`:
/// its champion is not the previous generation's.
pub fn records_replays(config: &RunConfig, generation: u32, champion_changed: bool) -> bool {
    config.replays
        && (generation == 0
            || generation + 1 == config.generations
            || generation.is_multiple_of(config.replays_every.max(1))
            || (config.replays_on_change && champion_changed))
}

/// The exhibition games of generation `g`, whose champion is in slot
/// `champion` and whose tournament was `planned`: when it
/// [`records_replays`], the champion's first reciprocal pair (legs 0 and
/// 1); then, when
/// [`measures_absolute`], `absolute_fitness.games` games against KB in the
/// run's `world`, new places each, half with each colour.
pub fn exhibitions(
    config: &RunConfig,
    generation: u32,
    champion: usize,
    champion_changed: bool,
    planned: &[PlannedGame],
) -> Vec<Exhibition> {
    let robots = config.game.robots_per_team as u32;
    let replays = records_replays(config, generation, champion_changed);
    let mut out: Vec<Exhibition> = planned
        .iter()
        .filter(|game| replays && game.slot == champion && game.leg < 2)
        .map(|game| Exhibition {
            kind: ExhibitionKind::Replay,
            idx: game.leg,
            red: Side::Seat(game.red),
            green: Side::Seat(game.green),
            world: game.world,
            seed: game.seed,
            side: game.side(),
            sensor_robot: if game.side() == Team::Red { 0 } else { robots },
        })
        .collect();
    if measures_absolute(config, generation) {
        let seed = absolute_seed(config, generation);
        let me = Side::Seat(Seat::Member(champion));
        for i in 0..config.absolute_fitness.games {
            let (game_seed, side) = evaluation_game(seed, u64::from(i));
            let (red, green) = match side {
                Team::Red => (me, Side::Kb),
                Team::Green => (Side::Kb, me),
            };
            out.push(Exhibition {
                kind: ExhibitionKind::Absolute,
                idx: i,
                red,
                green,
                world: 0,
                seed: game_seed,
                side,
                sensor_robot: 0,
            });
        }
    }
    out
}
