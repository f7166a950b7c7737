//! What a game ends with — the winner and each team's statistics — and
//! the teams themselves. Its own module so that replays (which carry an
//! outcome) and games (which make replays) do not depend on each other.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Team {
    Red,
    Green,
}

impl Team {
    pub fn index(self) -> usize {
        match self {
            Team::Red => 0,
            Team::Green => 1,
        }
    }
    pub fn other(self) -> Team {
        match self {
            Team::Red => Team::Green,
            Team::Green => Team::Red,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Winner {
    Red,
    Green,
    Draw,
}

/// What fitness needs to know about one team's game (docs/MODEL.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeamStats {
    /// The largest distance from its start point reached by the team's best
    /// robot (m).
    pub best_distance: f32,
    /// Whether any robot of the team got stuck at any time.
    pub stuck: bool,
    /// Whether the controller commanded a wheel beyond `[−1, 1]` at any time.
    pub saturated: bool,
}

/// The result of a game.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub winner: Winner,
    /// Ticks played (the capturing tick included).
    pub ticks: u32,
    pub red: TeamStats,
    pub green: TeamStats,
}

impl Outcome {
    pub fn team(&self, team: Team) -> &TeamStats {
        match team {
            Team::Red => &self.red,
            Team::Green => &self.green,
        }
    }
}
