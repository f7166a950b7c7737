//! Game configuration and the documented physical constants.

use serde::{Deserialize, Serialize};

pub use neural::Engine;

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

/// Where robots start (docs/MODEL.md §3.4).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlacementRule {
    /// Anywhere in free space at least `START_GOAL_SEPARATION` from both
    /// goals: the rule of every release before the option existed, and the
    /// yardstick game of `evoctf evaluate`.
    #[default]
    Anywhere,
    /// By their own goal, as the paper's Fig. 4a shows them ("clustered
    /// around their respective goal objects"): each robot at a straight-line
    /// distance within `home_min..=home_radius` of its own team's goal
    /// centre, and at least `START_GOAL_SEPARATION` from the opponent's.
    Home,
}

impl PlacementRule {
    /// The name configurations and the wire use: `anywhere`, `home`.
    pub fn name(self) -> &'static str {
        match self {
            PlacementRule::Anywhere => "anywhere",
            PlacementRule::Home => "home",
        }
    }
}

impl std::fmt::Display for PlacementRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PlacementRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "anywhere" => Ok(PlacementRule::Anywhere),
            "home" => Ok(PlacementRule::Home),
            other => Err(format!(
                "{other:?} is not a placement: `anywhere` or `home`"
            )),
        }
    }
}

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
    /// Where robots start: `anywhere` (default) or `home`.
    pub placement: PlacementRule,
    /// With `home`: the least distance from a robot's centre to its own
    /// goal's centre, in metres, 0.3..=5. Default 0.4. Checked with
    /// `anywhere` too (the value is stored and shown).
    pub home_min: f32,
    /// With `home`: the greatest such distance, in metres, above
    /// `home_min` and at most 10. Default 1.
    pub home_radius: f32,
    /// The engine that computes the game (docs/MODEL.md §7): 1, 2 or 3. A
    /// document that leaves it out asks for [`Engine::FOR_NEW_RUNS`]; a
    /// `GameConfig::default()` in code is engine 1, the yardstick's.
    #[serde(default = "Engine::for_new_runs")]
    pub engine: Engine,
}

impl Default for GameConfig {
    fn default() -> Self {
        GameConfig {
            robots_per_team: 3,
            sensor_sectors: 30,
            max_ticks: 1000,
            field_of_view: 180.0,
            sensor_range: 4.0,
            placement: PlacementRule::Anywhere,
            home_min: 0.4,
            home_radius: 1.0,
            engine: Engine::V1,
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
    /// Metres: `home_min`. A robot this close to its goal's centre is
    /// clear of the goal (0.25 m would touch it).
    pub const HOME_MIN: RangeInclusive<f32> = 0.3..=5.0;
    /// Metres: `home_radius`, which must also exceed `home_min` by
    /// [`HOME_WIDTH`] at least.
    pub const HOME_RADIUS: RangeInclusive<f32> = 0.4..=10.0;
    /// Metres: the least width of the ring robots start in.
    pub const HOME_WIDTH: f32 = 0.1;
}

impl GameConfig {
    /// The default game on [`Engine::FOR_NEW_RUNS`]: what a configuration
    /// document that leaves the game (or its engine) out reads as.
    pub fn for_new_runs() -> GameConfig {
        GameConfig {
            engine: Engine::FOR_NEW_RUNS,
            ..GameConfig::default()
        }
    }

    /// The game in one line, for people (the run page).
    pub fn summary(&self) -> String {
        let start = match self.placement {
            PlacementRule::Anywhere => format!(
                "robots start anywhere (at least {START_GOAL_SEPARATION} m from both goals)"
            ),
            PlacementRule::Home => format!(
                "robots start by their own goal ({}–{} m from it)",
                self.home_min, self.home_radius
            ),
        };
        format!(
            "{} robots a side, {start}; at most {} ticks; {} sectors over {}°, range {} m; engine {}",
            self.robots_per_team,
            self.max_ticks,
            self.sensor_sectors,
            self.field_of_view,
            self.sensor_range,
            self.engine
        )
    }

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
        if !HOME_MIN.contains(&self.home_min) {
            return err(
                "home_min",
                format!(
                    "must be within {}..={} metres, found {}",
                    HOME_MIN.start(),
                    HOME_MIN.end(),
                    self.home_min
                ),
            );
        }
        if !HOME_RADIUS.contains(&self.home_radius) {
            return err(
                "home_radius",
                format!(
                    "must be within {}..={} metres, found {}",
                    HOME_RADIUS.start(),
                    HOME_RADIUS.end(),
                    self.home_radius
                ),
            );
        }
        if self.home_radius < self.home_min + HOME_WIDTH {
            return err(
                "home_radius",
                format!(
                    "must exceed home_min ({}) by {HOME_WIDTH} m at least, found {}",
                    self.home_min, self.home_radius
                ),
            );
        }
        Ok(())
    }
}
