//! The paper's §V-C protocol for measuring a controller against an opponent:
//! a series of games, each from new random places, half with each colour,
//! summarised as wins, losses, draws and a 95 % confidence interval.
//!
//! Shared by `evoctf evaluate`, `evoctf experiment` and the absolute fitness
//! (in-process and in the coordinator), so all of them measure the same
//! thing.

use crate::GameConfig;
use crate::game::{Arena, Controller, GameError};
use crate::outcome::{Outcome, Team, Winner};
use serde::Serialize;

/// Game `index` of an evaluation seeded with `seed`: its game seed and the
/// colour the evaluated controller plays (red on even games, green on odd).
pub fn evaluation_game(seed: u64, index: u64) -> (u64, Team) {
    let team = if index.is_multiple_of(2) {
        Team::Red
    } else {
        Team::Green
    };
    (crate::derive_seed(seed, index), team)
}

/// Plays game `index` of an evaluation seeded with `seed`: `me` on the
/// colour [`evaluation_game`] gives it, `them` on the other. Returns that
/// colour and the outcome.
pub fn play_evaluation_game(
    arena: &Arena,
    config: &GameConfig,
    me: Controller<'_>,
    them: Controller<'_>,
    seed: u64,
    index: u64,
) -> Result<(Team, Outcome), GameError> {
    let (game_seed, side) = evaluation_game(seed, index);
    let (red, green) = match side {
        Team::Red => (me, them),
        Team::Green => (them, me),
    };
    Ok((side, arena.play(config, red, green, game_seed)?))
}

/// Wins, losses and draws from one side's point of view.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    pub wins: u32,
    pub losses: u32,
    pub draws: u32,
}

impl Tally {
    pub fn add(&mut self, outcome: &Outcome, side: Team) {
        match (outcome.winner, side) {
            (Winner::Draw, _) => self.draws += 1,
            (Winner::Red, Team::Red) | (Winner::Green, Team::Green) => self.wins += 1,
            _ => self.losses += 1,
        }
    }

    pub fn games(&self) -> u32 {
        self.wins + self.losses + self.draws
    }

    /// Wins ÷ games (0 for no games).
    pub fn win_rate(&self) -> f64 {
        match self.games() {
            0 => 0.0,
            n => f64::from(self.wins) / f64::from(n),
        }
    }

    /// The Wilson score interval at 95 % for the win rate.
    pub fn ci95(&self) -> (f64, f64) {
        wilson(self.wins, self.games(), 1.959_963_985)
    }
}

/// The Wilson score interval for `successes` out of `n` at normal quantile
/// `z`; `(0, 1)` when `n` is 0.
pub fn wilson(successes: u32, n: u32, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n = f64::from(n);
    let p = f64::from(successes) / n;
    let z2 = z * z;
    let denominator = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denominator;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denominator;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_hand_computed_values() {
        // 8 of 10 at z = 1.96: centre 0.7156, half 0.2346 (textbook values).
        let (lo, hi) = wilson(8, 10, 1.96);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0, 1.96), (0.0, 1.0));
        let (lo, hi) = wilson(0, 20, 1.96);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.1611).abs() < 1e-3, "{hi}");
        let (lo, hi) = wilson(20, 20, 1.96);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0);
    }

    #[test]
    fn colours_alternate() {
        assert_eq!(evaluation_game(1, 0).1, Team::Red);
        assert_eq!(evaluation_game(1, 1).1, Team::Green);
        assert_ne!(evaluation_game(1, 0).0, evaluation_game(1, 1).0);
    }
}
