//! Replays: what happened in a game, compact enough for a database row.
//!
//! Poses are quantised: positions to millimetres, headings to milliradians,
//! and stored per robot as one flat array per coordinate. Sensor readings
//! (optional, one robot) are quantised to 0–255. A 1000-tick game of six
//! robots is about 100 KB of JSON before compression.

use crate::config::{GameConfig, PlacementRule};
use crate::geom::Pose;
use crate::geom::Vec2;
use crate::outcome::{Outcome, Team};
use crate::world::World;
use serde::{Deserialize, Serialize};

/// One robot's path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub team: Team,
    /// Positions in millimetres and headings in milliradians, one entry per
    /// tick, the start pose first (so `ticks + 1` entries).
    pub x_mm: Vec<i32>,
    pub y_mm: Vec<i32>,
    pub heading_mrad: Vec<i16>,
}

impl Track {
    /// The pose at entry `t`, in metres and radians.
    pub fn pose(&self, t: usize) -> Option<(f32, f32, f32)> {
        Some((
            *self.x_mm.get(t)? as f32 / 1000.0,
            *self.y_mm.get(t)? as f32 / 1000.0,
            *self.heading_mrad.get(t)? as f32 / 1000.0,
        ))
    }
}

/// The sensor readings of one robot, every tick (Fig. 4b).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorTrack {
    /// Which robot (index into `Replay::robots`).
    pub robot: usize,
    pub sectors: usize,
    pub field_of_view: f32,
    pub range: f32,
    /// Per tick, `5 · sectors` readings scaled to 0–255, in the sensor's
    /// layout (sector-major, see `arena::sensor`). Entry `t` is what the
    /// robot sensed before moving on tick `t + 1`.
    pub readings: Vec<Vec<u8>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    pub world: World,
    pub robots_per_team: usize,
    /// Where the robots started by rule (absent in replays recorded before
    /// the option: `anywhere`, the only rule then).
    #[serde(default)]
    pub placement: PlacementRule,
    /// Red's goal, then green's, in metres.
    pub goals: [[f32; 2]; 2],
    pub robots: Vec<Track>,
    pub outcome: Outcome,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<SensorTrack>,
}

#[derive(Debug)]
pub(crate) struct ReplayRecorder {
    world: World,
    robots_per_team: usize,
    placement: PlacementRule,
    goals: [[f32; 2]; 2],
    robots: Vec<Track>,
    sensor: Option<SensorTrack>,
}

fn mm(v: f32) -> i32 {
    (v * 1000.0).round() as i32
}

fn mrad(v: f32) -> i16 {
    (v * 1000.0).round().clamp(-3200.0, 3200.0) as i16
}

impl ReplayRecorder {
    pub(crate) fn new(
        world: &World,
        config: &GameConfig,
        goals: [Vec2; 2],
        robots: impl Iterator<Item = (Team, Pose)>,
        sensor_robot: Option<usize>,
    ) -> ReplayRecorder {
        let capacity = config.max_ticks as usize + 1;
        let robots = robots
            .map(|(team, pose)| {
                let mut t = Track {
                    team,
                    x_mm: Vec::with_capacity(capacity),
                    y_mm: Vec::with_capacity(capacity),
                    heading_mrad: Vec::with_capacity(capacity),
                };
                t.x_mm.push(mm(pose.position.x));
                t.y_mm.push(mm(pose.position.y));
                t.heading_mrad.push(mrad(pose.heading));
                t
            })
            .collect();
        ReplayRecorder {
            world: world.clone(),
            robots_per_team: config.robots_per_team,
            placement: config.placement,
            goals: goals.map(|g| [g.x, g.y]),
            robots,
            sensor: sensor_robot.map(|robot| SensorTrack {
                robot,
                sectors: config.sensor_sectors,
                field_of_view: config.field_of_view,
                range: config.sensor_range,
                readings: Vec::with_capacity(capacity),
            }),
        }
    }

    pub(crate) fn sensed(&mut self, robot: usize, readings: &[f32]) {
        if let Some(s) = &mut self.sensor
            && s.robot == robot
        {
            s.readings.push(
                readings
                    .iter()
                    .map(|r| (r.clamp(0.0, 1.0) * 255.0).round() as u8)
                    .collect(),
            );
        }
    }

    pub(crate) fn moved(&mut self, poses: impl Iterator<Item = Pose>) {
        for (track, pose) in self.robots.iter_mut().zip(poses) {
            track.x_mm.push(mm(pose.position.x));
            track.y_mm.push(mm(pose.position.y));
            track.heading_mrad.push(mrad(pose.heading));
        }
    }

    pub(crate) fn finish(self, outcome: Outcome) -> Replay {
        Replay {
            world: self.world,
            robots_per_team: self.robots_per_team,
            placement: self.placement,
            goals: self.goals,
            robots: self.robots,
            outcome,
            sensor: self.sensor,
        }
    }
}
