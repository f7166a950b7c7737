//! Worlds: rectangular mazes of outer and interior walls, in metres.
//!
//! Coordinates: x to the right, y up, the origin at the lower left corner;
//! headings are counter-clockwise from +x, in radians.

use crate::geom::{Vec2, segment_distance};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Smallest and largest side of a world, in metres.
pub const MIN_SIDE: f32 = 1.0;
pub const MAX_SIDE: f32 = 100.0;
/// Most interior walls a world may have.
pub const MAX_WALLS: usize = 256;
/// Shortest wall, in metres.
pub const MIN_WALL: f32 = 0.01;

/// A wall: a segment from `a` to `b` (walls have no thickness; robots, being
/// discs, keep their radius away from it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    pub a: [f32; 2],
    pub b: [f32; 2],
}

impl Wall {
    pub fn new(ax: f32, ay: f32, bx: f32, by: f32) -> Wall {
        Wall {
            a: [ax, ay],
            b: [bx, by],
        }
    }
    pub fn a(&self) -> Vec2 {
        Vec2::new(self.a[0], self.a[1])
    }
    pub fn b(&self) -> Vec2 {
        Vec2::new(self.b[0], self.b[1])
    }
}

/// Which world to play in, as written in a run configuration: a built-in
/// name (`"open"`, `"fig6"`) or `{"random": SEED}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum WorldSpec {
    Named(String),
    Random { random: u64 },
}

impl Default for WorldSpec {
    fn default() -> Self {
        WorldSpec::Named("fig6".into())
    }
}

impl std::str::FromStr for WorldSpec {
    type Err = WorldError;
    /// `fig6`, `open`, `random:SEED` or the JSON form `{"random": SEED}`.
    fn from_str(s: &str) -> Result<WorldSpec, WorldError> {
        let s = s.trim();
        if let Some(seed) = s.strip_prefix("random:") {
            let seed = seed.trim().parse().map_err(|_| WorldError::Invalid {
                field: "world".into(),
                reason: format!("\"{s}\": the seed after `random:` must be an unsigned integer"),
            })?;
            return Ok(WorldSpec::Random { random: seed });
        }
        if s.starts_with('{') || s.starts_with('"') {
            return serde_json::from_str(s).map_err(|e| WorldError::Invalid {
                field: "world".into(),
                reason: format!("{e}"),
            });
        }
        Ok(WorldSpec::Named(s.to_string()))
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    #[error("world: unknown built-in world \"{0}\" (known: {known})", known = BUILTIN.join(", "))]
    Unknown(String),
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
}

/// Names of the built-in worlds.
pub const BUILTIN: [&str; 2] = ["open", "fig6"];

/// A validated world: a `width × height` rectangle (the outer walls are
/// implicit in the bounds and also listed by [`World::outer_walls`]) and its
/// interior walls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub name: String,
    pub width: f32,
    pub height: f32,
    /// Interior walls.
    pub walls: Vec<Wall>,
}

impl World {
    /// Builds a world, checking its size and that every wall is finite, lies
    /// within the bounds and has a length of at least [`MIN_WALL`].
    pub fn new(name: &str, width: f32, height: f32, walls: Vec<Wall>) -> Result<World, WorldError> {
        let invalid = |field: String, reason: String| WorldError::Invalid { field, reason };
        for (field, v) in [("width", width), ("height", height)] {
            if !(MIN_SIDE..=MAX_SIDE).contains(&v) {
                return Err(invalid(
                    format!("world.{field}"),
                    format!("must be within {MIN_SIDE}..={MAX_SIDE} metres, found {v}"),
                ));
            }
        }
        if walls.len() > MAX_WALLS {
            return Err(invalid(
                "world.walls".into(),
                format!("at most {MAX_WALLS} walls, found {}", walls.len()),
            ));
        }
        for (i, w) in walls.iter().enumerate() {
            let inside = |p: [f32; 2]| {
                p.iter().all(|v| v.is_finite())
                    && (0.0..=width).contains(&p[0])
                    && (0.0..=height).contains(&p[1])
            };
            if !inside(w.a) || !inside(w.b) {
                return Err(invalid(
                    format!("world.walls[{i}]"),
                    format!(
                        "endpoints {:?} and {:?} must lie within the {width} × {height} world",
                        w.a, w.b
                    ),
                ));
            }
            if w.a().distance(w.b()) < MIN_WALL {
                return Err(invalid(
                    format!("world.walls[{i}]"),
                    format!("shorter than {MIN_WALL} m"),
                ));
            }
        }
        Ok(World {
            name: name.into(),
            width,
            height,
            walls,
        })
    }

    /// The world a [`WorldSpec`] names.
    pub fn from_spec(spec: &WorldSpec) -> Result<World, WorldError> {
        match spec {
            WorldSpec::Named(name) => World::builtin(name),
            WorldSpec::Random { random } => Ok(World::random(*random)),
        }
    }

    /// A built-in world by name.
    ///
    /// * `open`: 5 m × 5 m, no interior walls.
    /// * `fig6`: 5 m × 5 m, a maze in the manner of the paper's Fig. 6: three
    ///   long walls that turn the arena into a serpentine of corridors, with
    ///   two short stubs that make corners to hide behind.
    pub fn builtin(name: &str) -> Result<World, WorldError> {
        match name {
            "open" => World::new("open", 5.0, 5.0, vec![]),
            "fig6" => World::new(
                "fig6",
                5.0,
                5.0,
                vec![
                    Wall::new(1.25, 0.0, 1.25, 3.4),
                    Wall::new(2.5, 1.6, 2.5, 5.0),
                    Wall::new(3.75, 0.0, 3.75, 3.4),
                    Wall::new(0.0, 4.0, 0.6, 4.0),
                    Wall::new(4.4, 1.0, 5.0, 1.0),
                    Wall::new(2.5, 2.6, 3.1, 2.6),
                ],
            ),
            other => Err(WorldError::Unknown(other.into())),
        }
    }

    /// A random maze of 1 m cells whose free space is connected ("maze worlds
    /// of varying configurations", paper §V): 4–7 × 4–7 cells, a random
    /// spanning tree of the cells (so every cell reaches every other), then
    /// 40 % of the remaining walls knocked down so robots have room to pass.
    /// Collinear wall pieces are merged. A pure function of `seed`.
    pub fn random(seed: u64) -> World {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005E_ED0F_3A2E);
        let cols = rng.random_range(4..=7usize);
        let rows = rng.random_range(4..=7usize);
        // Walls between cells: east of (c, r) and north of (c, r).
        let mut east = vec![vec![true; rows]; cols - 1];
        let mut north = vec![vec![true; rows - 1]; cols];
        // Randomised depth-first search: a spanning tree of the cells.
        let mut seen = vec![vec![false; rows]; cols];
        let mut stack = vec![(rng.random_range(0..cols), rng.random_range(0..rows))];
        seen[stack[0].0][stack[0].1] = true;
        while let Some(&(c, r)) = stack.last() {
            let mut next = Vec::with_capacity(4);
            if c > 0 && !seen[c - 1][r] {
                next.push((c - 1, r));
            }
            if c + 1 < cols && !seen[c + 1][r] {
                next.push((c + 1, r));
            }
            if r > 0 && !seen[c][r - 1] {
                next.push((c, r - 1));
            }
            if r + 1 < rows && !seen[c][r + 1] {
                next.push((c, r + 1));
            }
            if next.is_empty() {
                stack.pop();
                continue;
            }
            let (nc, nr) = next[rng.random_range(0..next.len())];
            if nc != c {
                east[c.min(nc)][r] = false;
            } else {
                north[c][r.min(nr)] = false;
            }
            seen[nc][nr] = true;
            stack.push((nc, nr));
        }
        for column in east.iter_mut() {
            for w in column.iter_mut() {
                if *w && rng.random_bool(0.4) {
                    *w = false;
                }
            }
        }
        for column in north.iter_mut() {
            for w in column.iter_mut() {
                if *w && rng.random_bool(0.4) {
                    *w = false;
                }
            }
        }
        let mut walls = Vec::new();
        // Vertical walls at x = c + 1, merged along y.
        for (c, column) in east.iter().enumerate() {
            let x = (c + 1) as f32;
            let mut start = None;
            for r in 0..=rows {
                let on = r < rows && column[r];
                match (on, start) {
                    (true, None) => start = Some(r),
                    (false, Some(s)) => {
                        walls.push(Wall::new(x, s as f32, x, r as f32));
                        start = None;
                    }
                    _ => {}
                }
            }
        }
        // Horizontal walls at y = r + 1, merged along x.
        for r in 0..rows - 1 {
            let y = (r + 1) as f32;
            let mut start = None;
            for c in 0..=cols {
                let on = c < cols && north[c][r];
                match (on, start) {
                    (true, None) => start = Some(c),
                    (false, Some(s)) => {
                        walls.push(Wall::new(s as f32, y, c as f32, y));
                        start = None;
                    }
                    _ => {}
                }
            }
        }
        World {
            name: format!("random:{seed}"),
            width: cols as f32,
            height: rows as f32,
            walls,
        }
    }

    /// The four outer walls, counter-clockwise from the lower left corner.
    pub fn outer_walls(&self) -> [Wall; 4] {
        let (w, h) = (self.width, self.height);
        [
            Wall::new(0.0, 0.0, w, 0.0),
            Wall::new(w, 0.0, w, h),
            Wall::new(w, h, 0.0, h),
            Wall::new(0.0, h, 0.0, 0.0),
        ]
    }

    /// Outer and interior walls together.
    pub fn all_walls(&self) -> Vec<Wall> {
        let mut all = self.outer_walls().to_vec();
        all.extend_from_slice(&self.walls);
        all
    }

    /// Half the world's greatest dimension: the paper's `D` (Eq. 8).
    pub fn minimal_competence_distance(&self) -> f32 {
        0.5 * self.width.max(self.height)
    }

    /// Distance from `p` to the nearest wall, outer walls included.
    pub fn clearance(&self, p: Vec2) -> f32 {
        let outer = p.x.min(p.y).min(self.width - p.x).min(self.height - p.y);
        self.walls
            .iter()
            .map(|w| segment_distance(p, w.a(), w.b()))
            .fold(outer, f32::min)
    }

    /// Whether every place a disc of `radius` fits is reachable from every
    /// other, checked on a grid of `cell`-sized squares.
    pub fn is_connected(&self, radius: f32, cell: f32) -> bool {
        let nx = (self.width / cell).floor() as usize;
        let ny = (self.height / cell).floor() as usize;
        let free: Vec<bool> = (0..nx * ny)
            .map(|i| {
                let p = Vec2::new(
                    ((i % nx) as f32 + 0.5) * cell,
                    ((i / nx) as f32 + 0.5) * cell,
                );
                self.clearance(p) >= radius
            })
            .collect();
        let Some(start) = free.iter().position(|f| *f) else {
            return false;
        };
        let mut seen = vec![false; free.len()];
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = (i % nx, i / nx);
            let mut visit = |j: usize| {
                if free[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < nx {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - nx);
            }
            if y + 1 < ny {
                visit(i + nx);
            }
        }
        free.iter().zip(&seen).all(|(f, s)| !f || *s)
    }
}
