//! Game configuration and the documented physical constants.

use serde::{Deserialize, Serialize};

/// Robot radius (m). Robots are discs.
pub const ROBOT_RADIUS: f32 = 0.1;
/// Distance between the two wheels (m).
pub const WHEEL_BASE: f32 = 0.2;
/// Wheel speed at a command of ±1 (m/s).
pub const MAX_SPEED: f32 = 0.4;
/// Simulated time per tick (s). A robot moves at most `MAX_SPEED · TICK` =
/// 4 cm a tick, less than its radius, so it can never tunnel through a wall.
pub const TICK: f32 = 0.1;
/// Goal radius (m). Goals are static discs; robots collide with them.
pub const GOAL_RADIUS: f32 = 0.15;
/// A robot whose centre comes this close to the opponent's goal centre
/// captures it (m). Larger than `ROBOT_RADIUS + GOAL_RADIUS`, so a robot
/// touching the goal has captured it.
pub const CAPTURE_RADIUS: f32 = 0.35;
/// A robot is stuck when, at any tick from `STUCK_WINDOW` on, its centre is
/// less than `STUCK_DISTANCE` from where it was `STUCK_WINDOW` ticks
/// before (5 s with less than 5 cm of progress) — "immobilised by any
/// means": against a wall, pinned by robots, or turning on the spot.
pub const STUCK_WINDOW: usize = 50;
pub const STUCK_DISTANCE: f32 = 0.05;
/// Placement (drawn from the game seed): a robot starts at least this far
/// from every wall (m)…
pub const START_WALL_CLEARANCE: f32 = 0.2;
/// …at least this far from every other robot (centre to centre, m)…
pub const START_ROBOT_SEPARATION: f32 = 0.4;
/// …and at least this far from both goals (m).
pub const START_GOAL_SEPARATION: f32 = 1.0;
/// A goal is at least this far from every wall (m); the two goals are at
/// least the world's minimal-competence distance `D` apart.
pub const GOAL_WALL_CLEARANCE: f32 = 0.4;

/// What varies between experiments. Every field is optional in JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GameConfig {
    /// Robots on each team, 1..=8. Default 3 (the paper's).
    pub robots_per_team: usize,
    /// Angular sectors of the range sensor, 7..=30. Default 30 (150 inputs).
    pub sensor_sectors: usize,
    /// Ticks before the game is a draw, 1..=100000. Default 1000 (100 s).
    pub max_ticks: u32,
    /// Field of view in degrees, forward-centred, 30..=180. Default 180.
    pub field_of_view: f32,
    /// Sensor range in metres, 0.5..=100. Default 4.
    pub sensor_range: f32,
}

impl Default for GameConfig {
    fn default() -> Self {
        GameConfig {
            robots_per_team: 3,
            sensor_sectors: 30,
            max_ticks: 1000,
            field_of_view: 180.0,
            sensor_range: 4.0,
        }
    }
}

/// A configuration value is out of range; names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ConfigError {
    pub field: String,
    pub reason: String,
}

/// The bounds [`GameConfig::validate`] checks (the API's document states
/// the same ones).
pub mod limits {
    use std::ops::RangeInclusive;
    pub const ROBOTS_PER_TEAM: RangeInclusive<usize> = 1..=8;
    pub const SENSOR_SECTORS: RangeInclusive<usize> = 7..=30;
    pub const MAX_TICKS: RangeInclusive<u32> = 1..=100_000;
    /// Degrees.
    pub const FIELD_OF_VIEW: RangeInclusive<f32> = 30.0..=180.0;
    /// Metres.
    pub const SENSOR_RANGE: RangeInclusive<f32> = 0.5..=100.0;
}

impl GameConfig {
    /// The number of network inputs this configuration's sensor produces.
    pub fn inputs(&self) -> usize {
        crate::sensor::CLASSES * self.sensor_sectors
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let err = |field: &str, reason: String| {
            Err(ConfigError {
                field: format!("game.{field}"),
                reason,
            })
        };
        use limits::*;
        if !ROBOTS_PER_TEAM.contains(&self.robots_per_team) {
            return err(
                "robots_per_team",
                format!(
                    "must be within {ROBOTS_PER_TEAM:?}, found {}",
                    self.robots_per_team
                ),
            );
        }
        if !SENSOR_SECTORS.contains(&self.sensor_sectors) {
            return err(
                "sensor_sectors",
                format!(
                    "must be within {SENSOR_SECTORS:?}, found {}",
                    self.sensor_sectors
                ),
            );
        }
        if !MAX_TICKS.contains(&self.max_ticks) {
            return err(
                "max_ticks",
                format!("must be within {MAX_TICKS:?}, found {}", self.max_ticks),
            );
        }
        if !FIELD_OF_VIEW.contains(&self.field_of_view) {
            return err(
                "field_of_view",
                format!(
                    "must be within {}..={} degrees, found {}",
                    FIELD_OF_VIEW.start(),
                    FIELD_OF_VIEW.end(),
                    self.field_of_view
                ),
            );
        }
        if !SENSOR_RANGE.contains(&self.sensor_range) {
            return err(
                "sensor_range",
                format!(
                    "must be within {}..={} metres, found {}",
                    SENSOR_RANGE.start(),
                    SENSOR_RANGE.end(),
                    self.sensor_range
                ),
            );
        }
        Ok(())
    }
}
