//! A game of Capture the Flag (paper §I, §III; docs/MODEL.md §3): two teams, two goals,
//! one world, until a capture or the time limit.
//!
//! A game is a pure function of (world, configuration, red controller, green
//! controller, seed): the seed places the robots and the goals; everything
//! after that is deterministic (sensing, networks, physics in a fixed order).
//! The reciprocal game is the same call with the two controllers swapped: the
//! same seed gives the same places, so each controller plays from the places
//! and with the colour the other had.

use crate::config::*;
use crate::geom::{Pose, Vec2, unit_in};
use crate::kb;
pub use crate::outcome::{Outcome, Team, TeamStats, Winner};
use crate::replay::{Replay, ReplayRecorder};
use crate::sensor::{Class, Disc, Segment, Sensor};
use crate::sensor3::{self, Body, Sensing, Walls3};
use crate::world::World;
use neural::Network;
use parry2d::math::Pose2;
use parry2d::query::PointQuery;
use parry2d::shape::{Ball, Segment as ParrySegment};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::borrow::Cow;

/// Who drives a team.
#[derive(Debug, Clone, Copy)]
pub enum Controller<'a> {
    /// An evolved network; each robot of the team runs its own copy (state).
    Network(&'a Network),
    /// The hand-written knowledge-based controller ([`crate::kb`]).
    KnowledgeBased,
    /// A scripted pilot that sees the whole game ([`Pilot`]).
    Pilot(&'a dyn Pilot),
}

/// A controller that sees the whole game, not only its sensor — the map,
/// the goals, every robot — for references and tests (the ceiling of
/// docs/RESULTS.md: an oracle that knows the shortest path, a team that
/// stands still). Never a tournament player: a tournament's players are
/// genomes (`evolution::Seat` has no other kind), and nothing on the wire
/// can name a pilot.
pub trait Pilot: Sync + std::fmt::Debug {
    /// Wheel commands `[left, right]` for robot `view.robot` this tick.
    fn command(&self, view: &PilotView<'_>) -> [f32; 2];
}

/// What a [`Pilot`] sees when it drives one robot for one tick.
#[derive(Debug, Clone, Copy)]
pub struct PilotView<'a> {
    /// The robot driven (index into `poses`: red robots first).
    pub robot: usize,
    pub team: Team,
    /// Ticks played so far.
    pub tick: u32,
    pub world: &'a World,
    /// Red's goal, then green's.
    pub goals: [Vec2; 2],
    /// Every robot's pose at the start of this tick, red first.
    pub poses: &'a [Pose],
    /// The robot's own sensor readings this tick.
    pub readings: &'a [f32],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GameError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{team:?} controller: the network has {found} {what}, the game needs {expected}")]
    Controller {
        team: Team,
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("invalid placement: {0}")]
    InvalidPlacement(String),
    #[error(
        "world {world}: no room to place {what} (seed {seed}, {rule}); the world is too cramped for this configuration"
    )]
    Placement {
        world: String,
        what: &'static str,
        seed: u64,
        /// The placement rule, as people read it.
        rule: String,
    },
}

/// Start positions and goals drawn from a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Red's goal, then green's.
    pub goals: [Vec2; 2],
    /// Red robots first, then green.
    pub robots: Vec<Pose>,
}

impl Placement {
    /// Draws goals, then robots, uniformly by rejection, with the
    /// separations documented in [`crate::config`] and the configuration's
    /// [`PlacementRule`]: `anywhere` draws robots in all free space, `home`
    /// in the ring around their own goal (where a ring has no room for
    /// them, the goals are drawn again, up to [`HOME_GOAL_DRAWS`] times).
    pub fn draw(world: &World, config: &GameConfig, seed: u64) -> Result<Placement, GameError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let fail = |what| GameError::Placement {
            world: world.name.clone(),
            what,
            seed,
            rule: placement_rule_text(config),
        };
        let n = config.robots_per_team;
        match config.placement {
            PlacementRule::Anywhere => {
                // Exactly the draws of every release before the option.
                let goals = draw_goals(world, &mut rng).ok_or_else(|| fail("the goals"))?;
                let robots = draw_robots(n, &goals, Apart::BothGoals, &mut rng, |rng, _| {
                    sample(world, START_WALL_CLEARANCE, rng)
                })
                .ok_or_else(|| fail("the robots"))?;
                Ok(Placement { goals, robots })
            }
            PlacementRule::Home => {
                let (near, far) = (config.home_min, config.home_radius);
                for _ in 0..HOME_GOAL_DRAWS {
                    let goals = draw_goals(world, &mut rng).ok_or_else(|| fail("the goals"))?;
                    let robots = draw_robots(n, &goals, Apart::OpponentGoal, &mut rng, |rng, i| {
                        let home = goals[usize::from(i >= n)];
                        sample_ring(config.engine, world, home, near, far, rng)
                    });
                    if let Some(robots) = robots {
                        return Ok(Placement { goals, robots });
                    }
                }
                Err(fail("the robots"))
            }
        }
    }
}

/// The goals a robot starts `START_GOAL_SEPARATION` away from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Apart {
    /// Both (`anywhere`).
    BothGoals,
    /// The opponent's only: the ring keeps the own goal at its distance
    /// (`home`).
    OpponentGoal,
}

/// How often a `home` placement draws the goals again when a ring has no
/// room for its robots.
pub const HOME_GOAL_DRAWS: usize = 50;

/// The placement rule as an error message states it.
fn placement_rule_text(config: &GameConfig) -> String {
    match config.placement {
        PlacementRule::Anywhere => format!(
            "placement anywhere: robots at least {START_WALL_CLEARANCE} m from walls, {START_ROBOT_SEPARATION} m apart and {START_GOAL_SEPARATION} m from both goals"
        ),
        PlacementRule::Home => format!(
            "placement home: robots {}–{} m from their own goal, at least {START_GOAL_SEPARATION} m from the other, {START_WALL_CLEARANCE} m from walls and {START_ROBOT_SEPARATION} m apart",
            config.home_min, config.home_radius
        ),
    }
}

/// A point uniformly in the world with at least `clearance` to every wall,
/// by rejection (2000 tries).
fn sample(world: &World, clearance: f32, rng: &mut ChaCha8Rng) -> Option<Vec2> {
    for _ in 0..2000 {
        let p = Vec2::new(
            rng.random_range(clearance..world.width - clearance),
            rng.random_range(clearance..world.height - clearance),
        );
        if world.clearance(p) >= clearance {
            return Some(p);
        }
    }
    None
}

/// A point uniformly (by area) in the ring `near..far` around `centre`,
/// inside the world and at least `START_WALL_CLEARANCE` from every wall, by
/// rejection (2000 tries).
fn sample_ring(
    engine: neural::Engine,
    world: &World,
    centre: Vec2,
    near: f32,
    far: f32,
    rng: &mut ChaCha8Rng,
) -> Option<Vec2> {
    let (near2, far2) = (near * near, far * far);
    for _ in 0..2000 {
        let r = rng.random_range(near2..far2).sqrt();
        let angle = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
        let p = centre + unit_in(engine, angle) * r;
        let inside = p.x >= START_WALL_CLEARANCE
            && p.y >= START_WALL_CLEARANCE
            && p.x <= world.width - START_WALL_CLEARANCE
            && p.y <= world.height - START_WALL_CLEARANCE;
        let distance = p.distance(centre);
        if inside && (near..=far).contains(&distance) && world.clearance(p) >= START_WALL_CLEARANCE
        {
            return Some(p);
        }
    }
    None
}

/// Two goals at least `GOAL_WALL_CLEARANCE` from walls and `D` apart.
fn draw_goals(world: &World, rng: &mut ChaCha8Rng) -> Option<[Vec2; 2]> {
    let goal_gap = world.minimal_competence_distance();
    for _ in 0..200 {
        let a = sample(world, GOAL_WALL_CLEARANCE, rng)?;
        let b = sample(world, GOAL_WALL_CLEARANCE, rng)?;
        if a.distance(b) >= goal_gap {
            return Some([a, b]);
        }
    }
    None
}

/// `2n` robots, red first, each at a point `candidate` draws (given the
/// robot's index) and a uniform heading, at least `START_GOAL_SEPARATION`
/// from the goals `apart_from` names for it and `START_ROBOT_SEPARATION`
/// from the others (500 tries each).
fn draw_robots(
    n: usize,
    goals: &[Vec2; 2],
    apart_from: Apart,
    rng: &mut ChaCha8Rng,
    mut candidate: impl FnMut(&mut ChaCha8Rng, usize) -> Option<Vec2>,
) -> Option<Vec<Pose>> {
    let mut robots: Vec<Pose> = Vec::with_capacity(2 * n);
    for i in 0..2 * n {
        let own = usize::from(i >= n);
        let mut placed = false;
        for _ in 0..500 {
            let p = candidate(rng, i)?;
            let heading = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            let far_enough = goals.iter().enumerate().all(|(g, goal)| {
                (apart_from == Apart::OpponentGoal && g == own)
                    || goal.distance(p) >= START_GOAL_SEPARATION
            });
            if far_enough
                && robots
                    .iter()
                    .all(|r| r.position.distance(p) >= START_ROBOT_SEPARATION)
            {
                robots.push(Pose {
                    position: p,
                    heading,
                });
                placed = true;
                break;
            }
        }
        if !placed {
            return None;
        }
    }
    Some(robots)
}
#[derive(Debug, Clone)]
struct Robot {
    team: Team,
    pose: Pose,
    start: Vec2,
    /// Positions of the last `STUCK_WINDOW` ticks (a ring).
    trail: Vec<Vec2>,
    best_distance: f32,
}

/// A game in progress. [`Game::step`] advances it one tick.
#[derive(Debug)]
pub struct Game<'a> {
    world: &'a World,
    config: GameConfig,
    sensor: Sensor,
    /// Built once per world when the game is played in an [`Arena`].
    walls: Cow<'a, Walls>,
    goals: [Vec2; 2],
    controllers: [Controller<'a>; 2],
    states: Vec<Option<neural::State>>,
    robots: Vec<Robot>,
    tick: u32,
    stats: [TeamStats; 2],
    outcome: Option<Outcome>,
    // Scratch buffers, reused every tick.
    readings: Vec<f32>,
    discs: Vec<Disc>,
    /// Engine 3: every robot and goal, once a tick, for every sensor.
    bodies: Vec<Body>,
    commands: Vec<[f32; 2]>,
    before: Vec<Pose>,
    /// What a [`Pilot`] is shown (unused by other controllers).
    poses: Vec<Pose>,
}

/// What every game in a world needs of its walls, which never change: the
/// segments the sensor sees and the parry2d shapes robots are pushed out
/// of. Built once per world (in an [`Arena`]), not once per game.
#[derive(Debug, Clone)]
pub(crate) struct Walls {
    /// Every wall, the outer ones included.
    all: Vec<Segment>,
    /// The interior walls (those that hide what is behind them).
    occluders: Vec<Segment>,
    parry: Vec<ParrySegment>,
    /// Each wall's bounding box grown by the robot radius: a robot centre
    /// outside it cannot touch the wall, so parry2d is not asked.
    reach: Vec<(Vec2, Vec2)>,
    /// The same walls as engine 3's sensor reads them.
    lanes: Walls3,
}

impl Walls {
    fn of(world: &World) -> Walls {
        let segment = |w: &crate::world::Wall| Segment { a: w.a(), b: w.b() };
        let all: Vec<Segment> = world.all_walls().iter().map(segment).collect();
        let occluders: Vec<Segment> = world.walls.iter().map(segment).collect();
        let parry = all.iter().map(|s| ParrySegment::new(s.a, s.b)).collect();
        let grow = Vec2::splat(ROBOT_RADIUS + SKIN);
        let reach = all
            .iter()
            .map(|s| (s.a.min(s.b) - grow, s.a.max(s.b) + grow))
            .collect();
        let lanes = Walls3::new(&all, &occluders);
        Walls {
            all,
            occluders,
            parry,
            reach,
            lanes,
        }
    }
}

/// A world ready for many games: its walls' shapes are built once, here,
/// and every game played in it ([`Game::in_arena`], [`Arena::play`])
/// borrows them. Immutable, so the shapes always are the world's.
#[derive(Debug, Clone)]
pub struct Arena {
    world: World,
    walls: Walls,
}

impl Arena {
    pub fn new(world: World) -> Arena {
        let walls = Walls::of(&world);
        Arena { world, walls }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Plays one game in this arena to its end ([`crate::play`], with the
    /// walls built once).
    pub fn play(
        &self,
        config: &GameConfig,
        red: Controller<'_>,
        green: Controller<'_>,
        seed: u64,
    ) -> Result<Outcome, GameError> {
        Ok(Game::in_arena(self, config, red, green, seed)?.run())
    }
}

impl From<World> for Arena {
    fn from(world: World) -> Arena {
        Arena::new(world)
    }
}

/// Where a game's robots and goals start.
enum Places {
    /// Drawn from the game's seed.
    Seed(u64),
    /// Given (a hand-built scene), to be checked.
    Given(Placement),
}

/// Nudge kept between touching bodies after a collision is resolved (m), so
/// that rounding never leaves them overlapping.
const SKIN: f32 = 1e-4;
/// Collision resolution passes per tick before the fallback (see
/// [`Game::resolve`]).
const PASSES: usize = 4;

impl<'a> Game<'a> {
    /// Sets up a game: checks the configuration and the controllers, draws
    /// the places from `seed`. (Many games in one world: [`Game::in_arena`].)
    pub fn new(
        world: &'a World,
        config: &GameConfig,
        red: Controller<'a>,
        green: Controller<'a>,
        seed: u64,
    ) -> Result<Game<'a>, GameError> {
        let walls = Cow::Owned(Walls::of(world));
        Game::set_up(world, walls, config, [red, green], Places::Seed(seed))
    }

    /// [`Game::new`] in an arena's world, with the walls it built once.
    pub fn in_arena(
        arena: &'a Arena,
        config: &GameConfig,
        red: Controller<'a>,
        green: Controller<'a>,
        seed: u64,
    ) -> Result<Game<'a>, GameError> {
        let walls = Cow::Borrowed(&arena.walls);
        Game::set_up(
            &arena.world,
            walls,
            config,
            [red, green],
            Places::Seed(seed),
        )
    }

    /// Sets up a game from given places instead of a seed (for hand-built
    /// scenes). The places must hold `2 · robots_per_team` robots, red first,
    /// none overlapping a wall, a goal or another robot.
    pub fn with_placement(
        world: &'a World,
        config: &GameConfig,
        red: Controller<'a>,
        green: Controller<'a>,
        placement: Placement,
    ) -> Result<Game<'a>, GameError> {
        let walls = Cow::Owned(Walls::of(world));
        Game::set_up(world, walls, config, [red, green], Places::Given(placement))
    }

    fn set_up(
        world: &'a World,
        walls: Cow<'a, Walls>,
        config: &GameConfig,
        [red, green]: [Controller<'a>; 2],
        places: Places,
    ) -> Result<Game<'a>, GameError> {
        config.validate()?;
        let placement = match places {
            Places::Seed(seed) => {
                check_controllers(config, red, green)?;
                Placement::draw(world, config, seed)?
            }
            Places::Given(placement) => placement,
        };
        let n = config.robots_per_team;
        if placement.robots.len() != 2 * n {
            return Err(GameError::InvalidPlacement(format!(
                "{} robots placed, the configuration needs {}",
                placement.robots.len(),
                2 * n
            )));
        }
        for (i, r) in placement.robots.iter().enumerate() {
            let p = r.position;
            if !p.is_finite() || !r.heading.is_finite() || world.clearance(p) < ROBOT_RADIUS {
                return Err(GameError::InvalidPlacement(format!(
                    "robot {i} at ({}, {}) is not in free space",
                    p.x, p.y
                )));
            }
            if placement
                .goals
                .iter()
                .any(|g| g.distance(p) < GOAL_RADIUS + ROBOT_RADIUS)
            {
                return Err(GameError::InvalidPlacement(format!(
                    "robot {i} overlaps a goal"
                )));
            }
            if placement.robots[..i]
                .iter()
                .any(|o| o.position.distance(p) < 2.0 * ROBOT_RADIUS)
            {
                return Err(GameError::InvalidPlacement(format!(
                    "robot {i} overlaps another robot"
                )));
            }
        }
        check_controllers(config, red, green)?;
        let robots: Vec<Robot> = placement
            .robots
            .iter()
            .enumerate()
            .map(|(i, pose)| Robot {
                team: if i < n { Team::Red } else { Team::Green },
                pose: *pose,
                start: pose.position,
                trail: vec![pose.position; STUCK_WINDOW],
                best_distance: 0.0,
            })
            .collect();
        let controllers = [red, green];
        let states = robots
            .iter()
            .map(|r| match controllers[r.team.index()] {
                Controller::Network(net) => Some(net.new_state_for(config.engine)),
                Controller::KnowledgeBased | Controller::Pilot(_) => None,
            })
            .collect();
        let fresh = TeamStats {
            best_distance: 0.0,
            stuck: false,
            saturated: false,
        };
        Ok(Game {
            world,
            sensor: Sensor::for_engine(
                config.engine,
                config.sensor_sectors,
                config.field_of_view.to_radians(),
                config.sensor_range,
            ),
            config: config.clone(),
            walls,
            goals: placement.goals,
            controllers,
            states,
            robots,
            tick: 0,
            stats: [fresh, fresh],
            outcome: None,
            readings: vec![0.0; config.inputs()],
            discs: Vec::with_capacity(2 * n + 2),
            bodies: Vec::with_capacity(2 * n + 2),
            commands: vec![[0.0; 2]; 2 * n],
            before: Vec::with_capacity(2 * n),
            poses: Vec::new(),
        })
    }

    pub fn world(&self) -> &World {
        self.world
    }

    pub fn config(&self) -> &GameConfig {
        &self.config
    }

    pub fn goals(&self) -> [Vec2; 2] {
        self.goals
    }

    pub fn tick(&self) -> u32 {
        self.tick
    }

    /// Every robot's pose, red first.
    pub fn poses(&self) -> impl Iterator<Item = Pose> + '_ {
        self.robots.iter().map(|r| r.pose)
    }

    /// The outcome, once the game is over.
    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    /// The sensor readings robot `i` would get now (`5 · S` values).
    pub fn sense(&mut self, i: usize) -> &[f32] {
        self.place_bodies();
        self.sense_into(i);
        &self.readings
    }

    /// Engine 3: what every sensor sees of the robots and goals this tick.
    fn place_bodies(&mut self) {
        if self.config.engine != neural::Engine::V3 {
            return;
        }
        self.bodies.clear();
        self.bodies.extend(self.robots.iter().map(|r| Body {
            centre: r.pose.position,
            radius: ROBOT_RADIUS,
            team: r.team.index(),
            goal: false,
        }));
        self.bodies
            .extend(self.goals.iter().enumerate().map(|(team, &centre)| Body {
                centre,
                radius: GOAL_RADIUS,
                team,
                goal: true,
            }));
    }

    fn sense_into(&mut self, i: usize) {
        let me = &self.robots[i];
        if self.config.engine == neural::Engine::V3 {
            let (sin, cos) = neural::det::sin_cos(me.pose.heading);
            let sensing = Sensing {
                position: me.pose.position,
                cos,
                sin,
                sensor: &self.sensor,
                me: i,
                team: me.team.index(),
            };
            sensor3::sense(
                &sensing,
                &self.walls.lanes,
                &self.bodies,
                &mut self.readings,
            );
            return;
        }
        self.discs.clear();
        for (j, r) in self.robots.iter().enumerate() {
            if j != i {
                self.discs.push(Disc {
                    centre: r.pose.position,
                    radius: ROBOT_RADIUS,
                    class: if r.team == me.team {
                        Class::Teammate
                    } else {
                        Class::Opponent
                    },
                });
            }
        }
        for (g, centre) in self.goals.iter().enumerate() {
            self.discs.push(Disc {
                centre: *centre,
                radius: GOAL_RADIUS,
                class: if g == me.team.index() {
                    Class::OwnGoal
                } else {
                    Class::OpponentGoal
                },
            });
        }
        self.sensor.sense(
            me.pose.position,
            me.pose.heading,
            &self.walls.all,
            &self.walls.occluders,
            &self.discs,
            &mut self.readings,
        );
    }

    /// Advances the game one tick: every robot senses the current state,
    /// its controller chooses wheel commands, then all robots move and
    /// collisions are resolved; then captures, stuck robots and distances
    /// are checked. Returns the outcome when the game is over (on this tick
    /// or before).
    pub fn step(&mut self) -> Option<Outcome> {
        self.step_recording(None)
    }

    fn step_recording(&mut self, mut recorder: Option<&mut ReplayRecorder>) -> Option<Outcome> {
        if self.outcome.is_some() {
            return self.outcome;
        }
        // 1. Sense and decide, in robot order, all from the same state.
        self.place_bodies();
        for i in 0..self.robots.len() {
            self.sense_into(i);
            if let Some(rec) = recorder.as_deref_mut() {
                rec.sensed(i, &self.readings);
            }
            let team = self.robots[i].team;
            let command = match self.controllers[team.index()] {
                Controller::Network(net) => {
                    let mut out = [0.0f64; 2];
                    // Shapes were checked in `new`, inputs are finite: cannot fail.
                    let state = self.states[i].as_mut();
                    if let Some(state) = state
                        && net
                            .step_engine(self.config.engine, state, &self.readings, &mut out)
                            .is_err()
                    {
                        out = [0.0; 2];
                    }
                    [out[0] as f32, out[1] as f32]
                }
                Controller::KnowledgeBased => kb::command(&self.readings, &self.sensor),
                Controller::Pilot(pilot) => {
                    self.poses.clear();
                    self.poses.extend(self.robots.iter().map(|r| r.pose));
                    pilot.command(&PilotView {
                        robot: i,
                        team,
                        tick: self.tick,
                        world: self.world,
                        goals: self.goals,
                        poses: &self.poses,
                        readings: &self.readings,
                    })
                }
            };
            // Clipping to the actuator range counts as saturation (penalty m).
            let mut clipped = [0.0f32; 2];
            for (c, v) in clipped.iter_mut().zip(command) {
                if !(-1.0..=1.0).contains(&v) {
                    self.stats[team.index()].saturated = true;
                }
                *c = if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
            }
            self.commands[i] = clipped;
        }
        // 2. Move (differential drive, midpoint heading), then resolve.
        let mut before = std::mem::take(&mut self.before);
        before.clear();
        before.extend(self.robots.iter().map(|r| r.pose));
        let engine = self.config.engine;
        for (robot, cmd) in self.robots.iter_mut().zip(&self.commands) {
            let (vl, vr) = (cmd[0] * MAX_SPEED, cmd[1] * MAX_SPEED);
            let v = 0.5 * (vl + vr);
            let omega = (vr - vl) / WHEEL_BASE;
            let mid = robot.pose.heading + 0.5 * omega * TICK;
            robot.pose.position += unit_in(engine, mid) * (v * TICK);
            robot.pose.heading = wrap_angle(robot.pose.heading + omega * TICK);
        }
        self.resolve(&before);
        self.before = before;
        self.tick += 1;
        // 3. Bookkeeping: distances, stuck robots, captures.
        let slot = self.tick as usize % STUCK_WINDOW;
        for r in &mut self.robots {
            let stats = &mut self.stats[r.team.index()];
            r.best_distance = r.best_distance.max(r.pose.position.distance(r.start));
            stats.best_distance = stats.best_distance.max(r.best_distance);
            if self.tick as usize >= STUCK_WINDOW
                && r.pose.position.distance(r.trail[slot]) < STUCK_DISTANCE
            {
                stats.stuck = true;
            }
            r.trail[slot] = r.pose.position;
        }
        let mut captured = [false; 2];
        for r in &self.robots {
            let target = self.goals[r.team.other().index()];
            if r.pose.position.distance(target) <= CAPTURE_RADIUS {
                captured[r.team.index()] = true;
            }
        }
        if let Some(rec) = recorder {
            rec.moved(self.robots.iter().map(|r| r.pose));
        }
        let winner = match captured {
            [true, true] => Some(Winner::Draw),
            [true, false] => Some(Winner::Red),
            [false, true] => Some(Winner::Green),
            [false, false] if self.tick >= self.config.max_ticks => Some(Winner::Draw),
            _ => None,
        };
        if let Some(winner) = winner {
            self.outcome = Some(Outcome {
                winner,
                ticks: self.tick,
                red: self.stats[0],
                green: self.stats[1],
            });
        }
        self.outcome
    }

    /// Collision resolution. Robots are pushed out of walls and goals and
    /// apart from each other, in a fixed order, for up to `PASSES` passes
    /// (parry2d computes the contacts). If anything still overlaps after
    /// that (a robot wedged between others), the robots involved go back to
    /// their poses before this tick's move — which did not overlap — one at a
    /// time until nothing overlaps. So robots never overlap anything, and
    /// the result depends only on the state, never on timing.
    fn resolve(&mut self, before: &[Pose]) {
        let n = self.robots.len();
        for _ in 0..PASSES {
            let mut moved = false;
            for i in 0..n {
                moved |= self.push_out_of_statics(i);
            }
            for i in 0..n {
                for j in i + 1..n {
                    let (pi, pj) = (self.robots[i].pose.position, self.robots[j].pose.position);
                    if let Some((normal, depth)) = ball_contact(pi, ROBOT_RADIUS, pj, ROBOT_RADIUS)
                    {
                        let push = normal * (0.5 * (depth + SKIN));
                        self.robots[i].pose.position -= push;
                        self.robots[j].pose.position += push;
                        moved = true;
                    }
                }
            }
            if !moved {
                return;
            }
        }
        // Fallback: revert offenders to their (valid) previous poses.
        let mut reverted = vec![false; n];
        loop {
            let offender = (0..n).find_map(|i| {
                if self.overlaps_static(i) {
                    return Some(i);
                }
                (0..n)
                    .find(|&j| {
                        j != i
                            && self.robots[i]
                                .pose
                                .position
                                .distance(self.robots[j].pose.position)
                                < 2.0 * ROBOT_RADIUS
                    })
                    .map(|j| if reverted[i] { j } else { i })
            });
            let Some(i) = offender else { return };
            if reverted[i] {
                // Every reverted robot is where it was valid; cannot happen
                // unless the previous state overlapped. Stop rather than loop.
                return;
            }
            self.robots[i].pose = before[i];
            reverted[i] = true;
        }
    }

    fn push_out_of_statics(&mut self, i: usize) -> bool {
        let mut moved = false;
        let mut p = self.robots[i].pose.position;
        for (wall, (lo, hi)) in self.walls.parry.iter().zip(&self.walls.reach) {
            if p.cmplt(*lo).any() || p.cmpgt(*hi).any() {
                continue;
            }
            let proj = wall.project_local_point(p, true);
            let away = p - proj.point;
            let d = away.length();
            if d < ROBOT_RADIUS {
                // Moves are shorter than the radius, so the centre is still on
                // its own side of the wall: push along the contact normal.
                let normal = if d > 0.0 { away / d } else { Vec2::Y };
                p = proj.point + normal * (ROBOT_RADIUS + SKIN);
                moved = true;
            }
        }
        for g in self.goals {
            if let Some((normal, depth)) = ball_contact(g, GOAL_RADIUS, p, ROBOT_RADIUS) {
                p += normal * (depth + SKIN);
                moved = true;
            }
        }
        self.robots[i].pose.position = p;
        moved
    }

    fn overlaps_static(&self, i: usize) -> bool {
        let p = self.robots[i].pose.position;
        self.walls
            .parry
            .iter()
            .any(|w| w.project_local_point(p, true).point.distance(p) < ROBOT_RADIUS)
            || self
                .goals
                .iter()
                .any(|g| g.distance(p) < GOAL_RADIUS + ROBOT_RADIUS)
    }

    /// Plays the game to its end.
    pub fn run(mut self) -> Outcome {
        loop {
            if let Some(outcome) = self.step() {
                return outcome;
            }
        }
    }

    /// Plays the game to its end, recording a replay; `sensor_robot` also
    /// records that robot's sensor readings every tick (Fig. 4b).
    pub fn run_with_replay(mut self, sensor_robot: Option<usize>) -> (Outcome, Replay) {
        let sensor_robot = sensor_robot.filter(|&i| i < self.robots.len());
        let mut recorder = ReplayRecorder::new(
            self.world,
            &self.config,
            self.goals,
            self.robots.iter().map(|r| (r.team, r.pose)),
            sensor_robot,
        );
        loop {
            if let Some(outcome) = self.step_recording(Some(&mut recorder)) {
                return (outcome, recorder.finish(outcome));
            }
        }
    }
}

/// Contact between two discs via parry2d: `Some((normal from a to b,
/// penetration depth))` when they overlap.
fn ball_contact(a: Vec2, ra: f32, b: Vec2, rb: f32) -> Option<(Vec2, f32)> {
    let reach = ra + rb;
    if a.distance_squared(b) >= reach * reach {
        return None; // the common case, without building shapes
    }
    let contact = parry2d::query::contact(
        &Pose2::from_translation(a),
        &Ball::new(ra),
        &Pose2::from_translation(b),
        &Ball::new(rb),
        0.0,
    )
    .ok()
    .flatten()?;
    (contact.dist < 0.0).then_some((contact.normal1, -contact.dist))
}

fn wrap_angle(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}

fn check_controllers(
    config: &GameConfig,
    red: Controller,
    green: Controller,
) -> Result<(), GameError> {
    for (team, c) in [(Team::Red, red), (Team::Green, green)] {
        if let Controller::Network(net) = c {
            if net.inputs() != config.inputs() {
                return Err(GameError::Controller {
                    team,
                    what: "inputs",
                    expected: config.inputs(),
                    found: net.inputs(),
                });
            }
            if net.outputs() != 2 {
                return Err(GameError::Controller {
                    team,
                    what: "outputs",
                    expected: 2,
                    found: net.outputs(),
                });
            }
        }
    }
    Ok(())
}
