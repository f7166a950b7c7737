//! The ceiling of a game (docs/RESULTS.md, "The ceiling"): how well any
//! controller could do against the knowledge-based controller (KB).
//!
//! ```sh
//! cargo run --release -p arena --example ceiling -- [--games 240] [--eval-seed 1] [--json FILE]
//! ```
//!
//! For each world (fig6, open, random:9001..9005) and both placements, on
//! the evaluation placements of `evoctf evaluate --seed 1` (game `i` of the
//! §V-C protocol: the measured team red in even games, green in odd):
//!
//! - **KB against a motionless team**: when KB captures (the distribution
//!   of its capture tick).
//! - **The oracle** against KB by §V-C: a pilot that knows the map and the
//!   goals and follows a shortest-path distance field to the opponent's goal
//!   (it spins in place when its heading is far off, else steers at full
//!   speed); and the same with one robot guarding its own goal. A strong
//!   reference, not a bound.
//! - **An upper bound U** on any controller's win rate: a game is KB's
//!   whatever the other team does when KB, playing a motionless team,
//!   captures before the fastest possible robot of ours could, and no robot
//!   of ours could have come near enough to any KB robot to change what it
//!   does in time. U = 1 − the share of such games.
//!
//! Test and bench code only: the pilots here never play a tournament game.

use arena::config::{CAPTURE_RADIUS, GOAL_RADIUS, MAX_SPEED, ROBOT_RADIUS, TICK};
use arena::evaluation::{Tally, evaluation_game, play_evaluation_game};
use arena::geom::Vec2;
use arena::{
    Arena, Controller, Game, GameConfig, Pilot, PilotView, Placement, PlacementRule, Pose, Team,
    Winner, World, WorldSpec,
};
use rayon::prelude::*;
use std::collections::BinaryHeap;
use std::fmt::Write as _;

/// Grid cell of the distance fields (m).
const CELL: f32 = 0.02;
/// How far a robot moves in a tick at full speed (m).
const STEP: f32 = MAX_SPEED * TICK;
/// Centre distances within which a robot of ours could change what a KB
/// robot does on a tick, by the rule it follows (`arena::kb`; readings are
/// to the nearest point of a disc, so a robot's radius more). Seeking the
/// goal it ignores robots: only a collision in this tick's move changes its
/// path (two robots' radii and two moves).
const COLLISION: f32 = 2.0 * ROBOT_RADIUS + 2.0 * STEP;
/// Following a wall it reacts to anything within 0.45 m ahead or on its
/// right.
const FOLLOWING: f32 = 0.45 + ROBOT_RADIUS;
/// Avoiding, it turns to the side less crowded within 0.9 m.
const AVOIDING: f32 = 0.9 + ROBOT_RADIUS;

fn reaction(rule: arena::kb::Rule) -> f32 {
    match rule {
        arena::kb::Rule::GoalSeeking => COLLISION,
        arena::kb::Rule::WallFollowing => FOLLOWING,
        arena::kb::Rule::Avoidance => AVOIDING,
    }
}

/// A distance field on a grid over a world: the length of the shortest path
/// of a robot's centre to the field's target from each cell (∞ where it
/// cannot go).
#[derive(Debug)]
struct Field {
    nx: usize,
    ny: usize,
    dist: Vec<f32>,
}

impl Field {
    /// Cells a robot's centre may be in: at least `clearance` from every
    /// wall and `clearance + GOAL_RADIUS − ROBOT_RADIUS` from each goal in
    /// `goals`.
    fn free(world: &World, goals: &[Vec2], clearance: f32) -> (usize, usize, Vec<bool>) {
        let nx = (world.width / CELL).floor() as usize;
        let ny = (world.height / CELL).floor() as usize;
        let free = (0..nx * ny)
            .map(|i| {
                let p = centre(i, nx);
                world.clearance(p) >= clearance
                    && goals
                        .iter()
                        .all(|g| g.distance(p) >= GOAL_RADIUS + clearance)
            })
            .collect();
        (nx, ny, free)
    }

    /// Dijkstra over 8-connected free cells from the `sources` (cell,
    /// distance), on the mask `free`.
    fn from_sources(
        nx: usize,
        ny: usize,
        free: &[bool],
        sources: impl IntoIterator<Item = (usize, f32)>,
    ) -> Field {
        #[derive(PartialEq)]
        struct Entry(f32, usize);
        impl Eq for Entry {}
        impl PartialOrd for Entry {
            fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
                Some(self.cmp(o))
            }
        }
        impl Ord for Entry {
            fn cmp(&self, o: &Self) -> std::cmp::Ordering {
                o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
            }
        }
        let mut dist = vec![f32::INFINITY; nx * ny];
        let mut heap = BinaryHeap::new();
        for (i, d) in sources {
            if free[i] && d < dist[i] {
                dist[i] = d;
                heap.push(Entry(d, i));
            }
        }
        let diagonal = CELL * std::f32::consts::SQRT_2;
        while let Some(Entry(d, i)) = heap.pop() {
            if d > dist[i] {
                continue;
            }
            let (x, y) = ((i % nx) as i64, (i / nx) as i64);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= nx as i64 || v >= ny as i64 {
                    continue;
                }
                let j = v as usize * nx + u as usize;
                if !free[j] {
                    continue;
                }
                // No corner cutting between two blocked cells.
                if dx != 0 && dy != 0 {
                    let a = y as usize * nx + u as usize;
                    let b = v as usize * nx + x as usize;
                    if !free[a] || !free[b] {
                        continue;
                    }
                }
                let step = if dx != 0 && dy != 0 { diagonal } else { CELL };
                if d + step < dist[j] {
                    dist[j] = d + step;
                    heap.push(Entry(d + step, j));
                }
            }
        }
        Field { nx, ny, dist }
    }

    fn cell_of(&self, p: Vec2) -> usize {
        let x = ((p.x / CELL).floor().max(0.0) as usize).min(self.nx - 1);
        let y = ((p.y / CELL).floor().max(0.0) as usize).min(self.ny - 1);
        y * self.nx + x
    }

    /// The field at `p`: its cell's value, or the least of the cells
    /// around it when its own is blocked (a robot pressed against a wall).
    fn at(&self, p: Vec2) -> f32 {
        let i = self.cell_of(p);
        if self.dist[i].is_finite() {
            return self.dist[i];
        }
        self.around(i, 3)
            .map(|(_, d)| d)
            .fold(f32::INFINITY, f32::min)
    }

    /// The cells within `r` cells of cell `i` (a square), with their values.
    fn around(&self, i: usize, r: i64) -> impl Iterator<Item = (usize, f32)> + '_ {
        let (x, y) = ((i % self.nx) as i64, (i / self.nx) as i64);
        (-r..=r).flat_map(move |dy| {
            (-r..=r).filter_map(move |dx| {
                let (u, v) = (x + dx, y + dy);
                (u >= 0 && v >= 0 && u < self.nx as i64 && v < self.ny as i64).then(|| {
                    let j = v as usize * self.nx + u as usize;
                    (j, self.dist[j])
                })
            })
        })
    }

    /// Where to head from `p`: a point a few cells down the field's
    /// steepest descent (so that the path is followed smoothly).
    fn ahead(&self, p: Vec2, cells: usize) -> Option<Vec2> {
        let mut i = self.cell_of(p);
        if !self.dist[i].is_finite() {
            i = self
                .around(i, 3)
                .filter(|(_, d)| d.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1))?
                .0;
        }
        for _ in 0..cells {
            let (j, d) = self
                .around(i, 1)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a cell has itself around it");
            if d >= self.dist[i] {
                break;
            }
            i = j;
        }
        Some(centre(i, self.nx))
    }

    /// The least value within a square of half-width `r` metres around
    /// every cell (a lower bound of the least within the disc of radius r).
    fn min_filter(&self, r: f32) -> Field {
        let k = (r / CELL).ceil() as usize;
        let slide = |line: &[f32]| -> Vec<f32> {
            (0..line.len())
                .map(|i| {
                    line[i.saturating_sub(k)..(i + k + 1).min(line.len())]
                        .iter()
                        .copied()
                        .fold(f32::INFINITY, f32::min)
                })
                .collect()
        };
        let mut rows = vec![0.0; self.dist.len()];
        for y in 0..self.ny {
            let line = slide(&self.dist[y * self.nx..(y + 1) * self.nx]);
            rows[y * self.nx..(y + 1) * self.nx].copy_from_slice(&line);
        }
        let mut dist = rows.clone();
        for x in 0..self.nx {
            let column: Vec<f32> = (0..self.ny).map(|y| rows[y * self.nx + x]).collect();
            for (y, v) in slide(&column).into_iter().enumerate() {
                dist[y * self.nx + x] = v;
            }
        }
        Field {
            nx: self.nx,
            ny: self.ny,
            dist,
        }
    }
}

fn centre(i: usize, nx: usize) -> Vec2 {
    Vec2::new(
        ((i % nx) as f32 + 0.5) * CELL,
        ((i / nx) as f32 + 0.5) * CELL,
    )
}

/// The field of the shortest paths to capturing `goal` (centre within the
/// capture radius), for a robot kept `margin` further from walls than its
/// radius and out of the other goal.
fn capture_field(world: &World, goal: Vec2, other: Vec2, margin: f32) -> Field {
    let (nx, ny, free) = Field::free(world, &[goal, other], ROBOT_RADIUS + margin);
    let sources = (0..nx * ny)
        .filter(|&i| centre(i, nx).distance(goal) <= CAPTURE_RADIUS - CELL)
        .map(|i| (i, 0.0));
    Field::from_sources(nx, ny, &free, sources)
}

fn wrap(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let a = a.rem_euclid(TAU);
    if a > PI { a - TAU } else { a }
}

/// Wheel commands that head for `target`: spin in place while the heading
/// is more than 0.6 rad off, else full speed with the inner wheel slowed.
fn steer(pose: Pose, target: Vec2) -> [f32; 2] {
    let to = target - pose.position;
    let error = wrap(to.y.atan2(to.x) - pose.heading);
    if error.abs() > 0.6 {
        return if error > 0.0 {
            [-1.0, 1.0]
        } else {
            [1.0, -1.0]
        };
    }
    let inner = (1.0 - 5.0 * error.abs()).clamp(-1.0, 1.0);
    if error > 0.0 {
        [inner, 1.0]
    } else {
        [1.0, inner]
    }
}

/// The oracle: every robot follows the shortest-path field to the
/// opponent's goal; with `guard`, the team's first robot instead stands
/// between its own goal and the nearest opponent.
#[derive(Debug)]
struct Oracle {
    attack: Field,
    home: Field,
    own_goal: Vec2,
    guard: bool,
}

impl Oracle {
    fn new(world: &World, placement: &Placement, team: Team, guard: bool) -> Oracle {
        let own = placement.goals[team.index()];
        let theirs = placement.goals[team.other().index()];
        Oracle {
            attack: capture_field(world, theirs, own, 0.04),
            home: capture_field(world, own, theirs, 0.04),
            own_goal: own,
            guard,
        }
    }
}

impl Pilot for Oracle {
    fn command(&self, view: &PilotView<'_>) -> [f32; 2] {
        let pose = view.poses[view.robot];
        let n = view.poses.len() / 2;
        let first_of_team = view.robot == if view.team == Team::Red { 0 } else { n };
        if self.guard && first_of_team {
            let opponents = match view.team {
                Team::Red => &view.poses[n..],
                Team::Green => &view.poses[..n],
            };
            let nearest = opponents
                .iter()
                .min_by(|a, b| {
                    a.position
                        .distance(self.own_goal)
                        .total_cmp(&b.position.distance(self.own_goal))
                })
                .map_or(self.own_goal + Vec2::X, |o| o.position);
            let away = nearest - self.own_goal;
            let post = self.own_goal + away.normalize_or(Vec2::X) * (GOAL_RADIUS + 0.17);
            if pose.position.distance(self.own_goal) > 0.6 {
                return match self.home.ahead(pose.position, 8) {
                    Some(t) => steer(pose, t),
                    None => [0.0, 0.0],
                };
            }
            if pose.position.distance(post) < 0.03 {
                return [0.0, 0.0];
            }
            return steer(pose, post);
        }
        match self.attack.ahead(pose.position, 8) {
            Some(t) => steer(pose, t),
            None => [0.0, 0.0],
        }
    }
}

/// A team that never moves.
#[derive(Debug)]
struct Still;

impl Pilot for Still {
    fn command(&self, _: &PilotView<'_>) -> [f32; 2] {
        [0.0, 0.0]
    }
}

/// One evaluation game of KB against the motionless team, and whether KB
/// wins it whatever the other team does.
#[derive(Debug, Clone, Copy)]
struct Certain {
    /// KB's capture tick against the motionless team (None: no capture).
    kb_capture: Option<u32>,
    /// KB wins whatever the other team does.
    certain: bool,
    /// A robot of ours could have reached KB's goal before KB reached ours.
    we_could_be_first: bool,
}

/// Game `index`: KB against a motionless team on `side`, and the bound.
fn certain(arena: &Arena, config: &GameConfig, seed: u64, index: u64) -> Certain {
    let world = arena.world();
    let (game_seed, side) = evaluation_game(seed, index);
    let kb = side.other();
    let placement = Placement::draw(world, config, game_seed).expect("placeable");
    let (red, green) = match side {
        Team::Red => (Controller::Pilot(&Still), Controller::KnowledgeBased),
        Team::Green => (Controller::KnowledgeBased, Controller::Pilot(&Still)),
    };
    // Played tick by tick, to know which rule each KB robot follows when:
    // what it could react to depends on it.
    let mut game = Game::in_arena(arena, config, red, green, game_seed).expect("a game");
    let sensor = arena::Sensor::new(
        config.sensor_sectors,
        config.field_of_view.to_radians(),
        config.sensor_range,
    );
    let n = config.robots_per_team;
    let kb_robots: Vec<usize> = (0..2 * n)
        .filter(|&i| (i < n) == (kb == Team::Red))
        .collect();
    // Per tick, per KB robot: where it was when it sensed, and within what
    // centre distance a robot of ours could have changed its move.
    let mut kb_track: Vec<Vec<(Vec2, f32)>> = vec![Vec::new(); kb_robots.len()];
    let outcome = loop {
        let poses: Vec<Pose> = game.poses().collect();
        for (k, &i) in kb_robots.iter().enumerate() {
            let rule = arena::kb::decide(game.sense(i), &sensor).0;
            kb_track[k].push((poses[i].position, reaction(rule)));
        }
        if let Some(outcome) = game.step() {
            break outcome;
        }
    };
    let won = matches!(
        (outcome.winner, kb),
        (Winner::Red, Team::Red) | (Winner::Green, Team::Green)
    );
    if !won {
        return Certain {
            kb_capture: None,
            certain: false,
            we_could_be_first: true,
        };
    }
    let t_kb = outcome.ticks;
    let ours: Vec<Vec2> = placement
        .robots
        .iter()
        .enumerate()
        .filter(|(i, _)| (*i < n) == (side == Team::Red))
        .map(|(_, r)| r.position)
        .collect();
    // Path lengths of our robots, bounded below: the grid admits a centre
    // a cell's half-diagonal closer to walls than a robot can be and
    // ignores the goals, and an 8-connected path is at most 8.24 % longer
    // than the straight one it stands for, plus two cells at its ends.
    let slack = CELL * std::f32::consts::SQRT_2;
    let (nx, ny, free) = Field::free(world, &[], ROBOT_RADIUS - slack / 2.0);
    let probe = Field {
        nx,
        ny,
        dist: vec![0.0; nx * ny],
    };
    let reach = Field::from_sources(nx, ny, &free, ours.iter().map(|p| (probe.cell_of(*p), 0.0)));
    let bound = |d: f32| ((d - 2.0 * slack) / 1.0824).max(0.0);
    // 1. We could not capture before KB does.
    let their_goal = placement.goals[kb.index()];
    let our_best = (0..nx * ny)
        .filter(|&i| centre(i, nx).distance(their_goal) <= CAPTURE_RADIUS + slack)
        .map(|i| bound(reach.dist[i]))
        .fold(f32::INFINITY, f32::min);
    if STEP * t_kb as f32 >= our_best {
        return Certain {
            kb_capture: Some(t_kb),
            certain: false,
            we_could_be_first: true,
        };
    }
    // 2. No KB robot could be disturbed before KB's capture: a robot of ours
    // within its reaction distance of it, or a KB robot disturbed before
    // (anywhere its speed could have taken it since) within it. Entry t is
    // what a robot sensed on tick t + 1; the capture follows the sensing of
    // entry t_kb − 1.
    let near: Vec<(f32, Field)> = [COLLISION, FOLLOWING, AVOIDING]
        .into_iter()
        .map(|r| (r, reach.min_filter(r)))
        .collect();
    let within = |r: f32| {
        &near
            .iter()
            .find(|(radius, _)| *radius >= r)
            .expect("a filter per reaction distance")
            .1
    };
    let mut disturbed: Vec<Option<usize>> = vec![None; kb_track.len()];
    for t in 0..t_kb as usize {
        for k in 0..kb_track.len() {
            if disturbed[k].is_some() {
                continue;
            }
            let (p, r) = kb_track[k][t];
            let by_us = bound(within(r).at(p)) <= STEP * t as f32 + 0.002;
            let by_team = (0..kb_track.len()).any(|m| {
                disturbed[m].is_some_and(|d| {
                    kb_track[m][d].0.distance(p) - r <= STEP * (t - d) as f32 + 0.002
                })
            });
            if by_us || by_team {
                disturbed[k] = Some(t);
            }
        }
    }
    Certain {
        kb_capture: Some(t_kb),
        certain: disturbed.iter().all(Option::is_none),
        we_could_be_first: false,
    }
}

#[derive(Debug, Default, serde::Serialize)]
struct Row {
    world: String,
    placement: String,
    games: u32,
    /// KB against a motionless team: games KB captured in, and the
    /// quartiles and 90th percentile of its capture tick.
    kb_captures: u32,
    kb_tick_p25: u32,
    kb_tick_median: u32,
    kb_tick_p75: u32,
    kb_tick_p90: u32,
    oracle: Tally,
    oracle_guard: Tally,
    /// Games a robot of ours could have captured in before KB did
    /// (whatever else happened).
    we_could_be_first: u32,
    /// Games KB wins whatever the other team does.
    kb_certain: u32,
    upper_bound: f64,
}

fn quantile(sorted: &[u32], q: f64) -> u32 {
    if sorted.is_empty() {
        return 0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn measure(spec: &WorldSpec, placement: PlacementRule, games: u32, seed: u64) -> Row {
    let world = World::from_spec(spec).expect("a world");
    let name = world.name.clone();
    let arena = Arena::new(world);
    let config = GameConfig {
        placement,
        ..GameConfig::default()
    };
    let indices: Vec<u64> = (0..u64::from(games)).collect();
    let bounds: Vec<Certain> = indices
        .par_iter()
        .map(|&i| certain(&arena, &config, seed, i))
        .collect();
    let play = |guard: bool| -> Tally {
        let outcomes: Vec<(Team, arena::Outcome)> = indices
            .par_iter()
            .map(|&i| {
                let (game_seed, side) = evaluation_game(seed, i);
                let places = Placement::draw(arena.world(), &config, game_seed).expect("placeable");
                let oracle = Oracle::new(arena.world(), &places, side, guard);
                play_evaluation_game(
                    &arena,
                    &config,
                    Controller::Pilot(&oracle),
                    Controller::KnowledgeBased,
                    seed,
                    i,
                )
                .expect("a game")
            })
            .collect();
        let mut tally = Tally::default();
        for (side, outcome) in &outcomes {
            tally.add(outcome, *side);
        }
        tally
    };
    let mut ticks: Vec<u32> = bounds.iter().filter_map(|b| b.kb_capture).collect();
    ticks.sort_unstable();
    let kb_certain = bounds.iter().filter(|b| b.certain).count() as u32;
    Row {
        world: name,
        placement: placement.to_string(),
        games,
        kb_captures: ticks.len() as u32,
        kb_tick_p25: quantile(&ticks, 0.25),
        kb_tick_median: quantile(&ticks, 0.5),
        kb_tick_p75: quantile(&ticks, 0.75),
        kb_tick_p90: quantile(&ticks, 0.9),
        oracle: play(false),
        oracle_guard: play(true),
        we_could_be_first: bounds.iter().filter(|b| b.we_could_be_first).count() as u32,
        kb_certain,
        upper_bound: 1.0 - f64::from(kb_certain) / f64::from(games),
    }
}

fn percent(t: &Tally) -> String {
    let (lo, hi) = t.ci95();
    format!(
        "{} / {} / {}: {:.1} % [{:.1}, {:.1}]",
        t.wins,
        t.losses,
        t.draws,
        100.0 * t.win_rate(),
        100.0 * lo,
        100.0 * hi
    )
}

fn main() -> Result<(), String> {
    let mut games = 240u32;
    let mut seed = 1u64;
    let mut json: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let value = args.next().ok_or(format!("{a} needs a value"))?;
        let number = |what: &str| format!("{a}: {value:?} is not {what}");
        match a.as_str() {
            "--games" => games = value.parse().map_err(|_| number("a number of games"))?,
            "--eval-seed" => seed = value.parse().map_err(|_| number("a seed"))?,
            "--json" => json = Some(value),
            other => {
                return Err(format!(
                    "unknown argument {other} (--games N, --eval-seed S, --json FILE)"
                ));
            }
        }
    }
    if games == 0 {
        return Err("--games must be at least 1".into());
    }
    let worlds: Vec<WorldSpec> = ["fig6", "open"]
        .into_iter()
        .map(|n| WorldSpec::Named(n.into()))
        .chain((9001..=9005).map(|random| WorldSpec::Random { random }))
        .collect();
    let mut rows = Vec::new();
    let mut md = String::from(
        "| world | placement | KB vs a motionless team: captures, tick p25 / median / p75 / p90 | oracle vs KB (W / L / D) | oracle with a guard vs KB | we could capture first | KB certain | U |\n|---|---|---|---|---|---|---|---|\n",
    );
    for placement in [PlacementRule::Anywhere, PlacementRule::Home] {
        for spec in &worlds {
            let row = measure(spec, placement, games, seed);
            let _ = writeln!(
                md,
                "| {} | {} | {} of {}, {} / {} / {} / {} | {} | {} | {} | {} | {:.1} % |",
                row.world,
                row.placement,
                row.kb_captures,
                row.games,
                row.kb_tick_p25,
                row.kb_tick_median,
                row.kb_tick_p75,
                row.kb_tick_p90,
                percent(&row.oracle),
                percent(&row.oracle_guard),
                row.we_could_be_first,
                row.kb_certain,
                100.0 * row.upper_bound
            );
            eprintln!("{}", md.lines().last().unwrap_or_default());
            rows.push(row);
        }
    }
    print!("{md}");
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?;
        std::fs::write(&path, text).map_err(|e| format!("cannot write {path}: {e}"))?;
    }
    Ok(())
}
