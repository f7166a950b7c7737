//! The simulated video range finder (paper §III, docs/MODEL.md §3).
//!
//! The forward field of view is split into `S` equal angular sectors. For
//! each sector and each of five classes the sensor reports the proximity
//! `1 − d / range` of the nearest object of that class inside the sector, or
//! 0 if there is none within range.
//!
//! **Layout** (documented once, here): sector-major. Element `5·k + c` is
//! sector `k`, class `c`; sector 0 is the rightmost (clockwise-most) and
//! sectors go counter-clockwise to the left; classes are [`Class`] in order
//! wall, teammate, opponent, own goal, opponent goal. Classes are relative to
//! the sensing robot's team (Reading), so one controller can play either
//! colour.
//!
//! **Geometry** (Reading, where the paper is silent):
//! * For a wall, `d` is the distance to the nearest point of the wall inside
//!   the sector's wedge. A wall is always visible (the nearest wall point in
//!   a wedge cannot be hidden by another wall further away).
//! * For a disc (a robot or a goal), `d` is the distance to the nearest point
//!   of the disc inside the wedge: `D − ρ` where the wedge contains the
//!   centre direction, otherwise where the wedge's edge ray nearest the
//!   centre enters the disc.
//! * Walls occlude: a disc is seen only when the line of sight from the
//!   sensing robot's centre to the disc's nearest point crosses no interior
//!   wall (outer walls cannot be between two things inside the world).
//!   Robots and goals do not occlude.
//!
//! Everything is computed analytically — no ray is cast: each wall is
//! clipped against the wedges it spans, each disc covers the wedges its
//! boundary rays pass through, and sector indices come from a binary search
//! on cross products. No trigonometry runs per tick except one `sin`/`cos`
//! of the robot's heading.

use crate::geom::{Vec2, cross, segments_cross, unit_in};
use neural::Engine;

/// Number of object classes per sector.
pub const CLASSES: usize = 5;
/// Most sectors a sensor may have.
pub const MAX_SECTORS: usize = 30;

/// The five object classes, relative to the sensing robot's team.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Class {
    Wall = 0,
    Teammate = 1,
    Opponent = 2,
    OwnGoal = 3,
    OpponentGoal = 4,
}

/// A disc the sensor can see, in world coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Disc {
    pub centre: Vec2,
    pub radius: f32,
    pub class: Class,
}

/// A wall segment in world coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Segment {
    pub a: Vec2,
    pub b: Vec2,
}

/// A configured sensor: sector count, field of view and range.
#[derive(Debug, Clone)]
pub struct Sensor {
    sectors: usize,
    range: f32,
    /// `sectors + 1` unit boundary directions in the robot frame (x forward,
    /// y left), from −fov/2 (right) to +fov/2 (left).
    bounds: Vec<Vec2>,
    half_fov: f32,
    /// Sectors per radian.
    inv_width: f32,
    /// Whose trigonometry (docs/MODEL.md §7).
    engine: Engine,
    /// `bounds` in engine 3's lanes (`crate::sensor3`).
    lanes: crate::sensor3::BoundLanes,
}

impl Sensor {
    /// `sectors` in `1..=MAX_SECTORS`, `fov` in radians (at most π), `range`
    /// in metres. The configuration is validated by [`crate::GameConfig`].
    pub fn new(sectors: usize, fov: f32, range: f32) -> Sensor {
        Sensor::for_engine(Engine::V1, sectors, fov, range)
    }

    /// [`Sensor::new`] as `engine` computes it: engines 2 and 3 take their
    /// `sin` and `cos` from [`neural::det`] and a sector's centre angle
    /// from the sector's number, not from `atan2`. (Engine 3's readings are
    /// computed by the game, in lanes: `crate::sensor3`.)
    pub fn for_engine(engine: Engine, sectors: usize, fov: f32, range: f32) -> Sensor {
        let sectors = sectors.clamp(1, MAX_SECTORS);
        let fov = fov.clamp(0.01, std::f32::consts::PI);
        let bounds: Vec<Vec2> = (0..=sectors)
            .map(|k| unit_in(engine, -fov / 2.0 + fov * k as f32 / sectors as f32))
            .collect();
        let lanes = crate::sensor3::BoundLanes::new(&bounds);
        Sensor {
            sectors,
            range,
            bounds,
            half_fov: fov / 2.0,
            inv_width: sectors as f32 / fov,
            engine,
            lanes,
        }
    }

    pub fn sectors(&self) -> usize {
        self.sectors
    }

    pub fn range(&self) -> f32 {
        self.range
    }

    /// The `sectors + 1` boundary directions in the robot frame.
    pub(crate) fn bounds(&self) -> &[Vec2] {
        &self.bounds
    }

    /// The boundary directions in engine 3's lanes.
    pub(crate) fn lanes(&self) -> &crate::sensor3::BoundLanes {
        &self.lanes
    }

    /// The centre angle of sector `k` relative to the heading (radians,
    /// positive to the left).
    pub fn sector_angle(&self, k: usize) -> f32 {
        if self.engine != Engine::V1 {
            return -self.half_fov + (k as f32 + 0.5) / self.inv_width;
        }
        let a = self.bounds[k];
        let b = self.bounds[k + 1];
        let m = a + b;
        m.y.atan2(m.x)
    }

    /// Index of the sector containing direction `p` (robot frame), for `p`
    /// within the field of view (or on its edge; clamped to 0..S).
    ///
    /// A fast polynomial arctangent guesses the sector (it is within 0.1°,
    /// far less than a sector), then cross products against the boundary
    /// directions settle it exactly, so sector membership is decided by the
    /// same boundaries everywhere.
    #[inline]
    fn sector_of(&self, p: Vec2) -> usize {
        let last = self.sectors - 1;
        // Truncation is floor for positive guesses (and avoids a libm call);
        // negative ones clamp to 0 either way.
        let guess = (fast_atan2(p.y, p.x) + self.half_fov) * self.inv_width;
        // (An i32 cast is a single instruction; guess is within ±31.)
        let mut k = (guess as i32).clamp(0, last as i32) as usize;
        while k > 0 && cross(self.bounds[k], p) < 0.0 {
            k -= 1;
        }
        while k < last && cross(self.bounds[k + 1], p) > 0.0 {
            k += 1;
        }
        k
    }

    #[inline]
    fn in_fov(&self, p: Vec2) -> bool {
        cross(self.bounds[0], p) >= 0.0 && cross(p, self.bounds[self.sectors]) >= 0.0
    }

    /// Fills `out` (`5 · sectors` values, layout in the module docs) with the
    /// readings of a robot at `position` facing `heading`.
    ///
    /// `walls` are all walls (outer ones included), `occluders` the interior
    /// walls only, `discs` every robot and goal except the sensing robot.
    pub fn sense(
        &self,
        position: Vec2,
        heading: f32,
        walls: &[Segment],
        occluders: &[Segment],
        discs: &[Disc],
        out: &mut [f32],
    ) {
        let s = self.sectors;
        let out = &mut out[..s * CLASSES];
        out.fill(0.0);
        let (sin, cos) = match self.engine {
            Engine::V1 => heading.sin_cos(),
            Engine::V2 | Engine::V3 => neural::det::sin_cos(heading),
        };
        let local = |p: Vec2| {
            let d = p - position;
            Vec2::new(d.x * cos + d.y * sin, d.y * cos - d.x * sin)
        };
        let range = self.range;
        let range2 = range * range;

        // Walls: nearest point of each wall inside each wedge it spans. The
        // nearest point of a straight piece is its foot of perpendicular if
        // that lies on the piece, otherwise one of the piece's ends; the ends
        // are the wall's endpoints and the points where boundary rays cross
        // it — no clipping per wedge.
        // Distances are kept as their inverses: the ray distance to the
        // wall's line along `e` is num / cross(e, ab), so its inverse costs a
        // multiplication by 1/num, and the per-wall work has one division.
        let inv_range = 1.0 / range;
        let mut wall = [inv_range; MAX_SECTORS];
        for w in walls {
            let a = local(w.a);
            let b = local(w.b);
            if a.x <= 0.0 && b.x <= 0.0 {
                continue; // entirely behind (the field of view is at most 180°)
            }
            let ab = b - a;
            let len2 = ab.length_squared();
            if len2 <= 0.0 {
                continue;
            }
            let t_foot = -a.dot(ab) / len2;
            let foot = a + ab * t_foot.clamp(0.0, 1.0);
            if foot.length_squared() >= range2 {
                continue; // entirely out of range
            }
            // Keep the part in front (x ≥ 0).
            let (mut t_a, mut t_b) = (0.0f32, 1.0f32);
            if a.x < 0.0 {
                t_a = a.x / (a.x - b.x);
            } else if b.x < 0.0 {
                t_b = a.x / (a.x - b.x);
            }
            let (mut pa, mut pb) = (a + ab * t_a, a + ab * t_b);
            let (mut ka, mut kb) = (self.sector_of(pa), self.sector_of(pb));
            if ka > kb {
                std::mem::swap(&mut ka, &mut kb);
                std::mem::swap(&mut pa, &mut pb);
            }
            let num = cross(a, ab);
            if num == 0.0 {
                continue; // the wall's line passes through the robot's centre
            }
            let inv_num = 1.0 / num;
            // Inverse ray distance from the robot to the wall's line along `e`.
            let crossing = |e: Vec2| (cross(e, ab) * inv_num).abs();
            // With a field of view under 180°, an end may lie outside it: the
            // piece then starts where the outermost boundary crosses the wall.
            let (first, last) = (self.bounds[0], self.bounds[s]);
            let right_out = cross(first, pa) < 0.0;
            let left_out = cross(pb, last) < 0.0;
            if (right_out && cross(first, pb) < 0.0) || (left_out && cross(pa, last) < 0.0) {
                continue; // entirely to one side of the field of view
            }
            let ia = if right_out {
                crossing(first)
            } else {
                1.0 / pa.length()
            };
            let ib = if left_out {
                crossing(last)
            } else {
                1.0 / pb.length()
            };
            // Each sector's piece runs from where it enters on the right to
            // where it leaves on the left; its nearest point is one of those
            // ends (or the foot, below).
            let mut right = ia;
            // The foot of the perpendicular, if it is on the front piece, is
            // the nearest point of the sector that holds it.
            let mut foot_pending = t_foot > t_a && t_foot < t_b && self.in_fov(foot);
            for k in ka..=kb {
                let left = if k == kb {
                    ib
                } else {
                    crossing(self.bounds[k + 1])
                };
                let mut nearer = if right > left { right } else { left };
                if foot_pending && (k == kb || cross(self.bounds[k + 1], foot) <= 0.0) {
                    foot_pending = false;
                    nearer = (len2.sqrt() * inv_num).abs();
                }
                if nearer > wall[k] {
                    wall[k] = nearer;
                }
                right = left;
            }
        }
        for k in 0..s {
            if wall[k] > inv_range {
                out[k * CLASSES] = 1.0 - 1.0 / (wall[k] * range);
            }
        }

        // Discs: robots and goals.
        for disc in discs {
            let q = local(disc.centre);
            let rho = disc.radius;
            let d2 = q.length_squared();
            if d2 <= rho * rho || q.x < -rho {
                continue; // overlapping (cannot happen) or entirely behind
            }
            let dist = d2.sqrt();
            let near = dist - rho;
            if near >= range {
                continue;
            }
            let hits = |e: Vec2| {
                let c = cross(e, q);
                e.dot(q) > 0.0 && c * c < rho * rho
            };
            let class = disc.class as usize;
            let mut record = |k: usize, d: f32| {
                let p = 1.0 - d.max(0.0) / range;
                let slot = &mut out[k * CLASSES + class];
                if p > *slot {
                    *slot = p;
                }
            };
            // Distance to where edge ray `e` enters the disc.
            let entry = |e: Vec2| {
                let c = cross(e, q);
                e.dot(q) - (rho * rho - c * c).max(0.0).sqrt()
            };
            let in_view = self.in_fov(q);
            if !in_view && !hits(self.bounds[0]) && !hits(self.bounds[s]) {
                continue; // outside the field of view
            }
            // Walls occlude: line of sight to the disc's nearest point.
            let nearest = disc.centre + (position - disc.centre) * (rho / dist);
            let (lo, hi) = (position.min(nearest), position.max(nearest));
            if occluders.iter().any(|w| {
                // Bounding boxes first: most walls are nowhere near the line.
                w.a.max(w.b).cmpge(lo).all()
                    && w.a.min(w.b).cmple(hi).all()
                    && segments_cross(position, nearest, w.a, w.b)
            }) {
                continue;
            }
            if in_view {
                let k0 = self.sector_of(q);
                record(k0, near);
                // Leftwards while the boundary between k and k+1 cuts the disc.
                let mut k = k0;
                while k + 1 < s && hits(self.bounds[k + 1]) {
                    k += 1;
                    record(k, entry(self.bounds[k]));
                }
                let mut k = k0;
                while k > 0 && hits(self.bounds[k]) {
                    k -= 1;
                    record(k, entry(self.bounds[k + 1]));
                }
            } else if hits(self.bounds[0]) {
                // Centre right of the field of view; the disc pokes in.
                let mut k = 0;
                record(0, entry(self.bounds[0]));
                while k + 1 < s && hits(self.bounds[k + 1]) {
                    k += 1;
                    record(k, entry(self.bounds[k]));
                }
            } else if hits(self.bounds[s]) {
                let mut k = s - 1;
                record(k, entry(self.bounds[s]));
                while k > 0 && hits(self.bounds[k]) {
                    k -= 1;
                    record(k, entry(self.bounds[k + 1]));
                }
            }
        }
    }
}

/// atan2 to within about 0.0015 rad (a rational-free polynomial in
/// y/x or x/y); only used to guess a sector.
#[inline(always)]
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::FRAC_PI_2;
    let (ax, ay) = (x.abs(), y.abs());
    let fast_atan = |z: f32| {
        let a = z.abs();
        std::f32::consts::FRAC_PI_4 * z - z * (a - 1.0) * (0.2447 + 0.0663 * a)
    };
    if ax >= ay {
        if ax == 0.0 {
            return 0.0;
        }
        let t = fast_atan(y / x);
        if x >= 0.0 {
            t
        } else if y >= 0.0 {
            t + std::f32::consts::PI
        } else {
            t - std::f32::consts::PI
        }
    } else {
        let t = fast_atan(x / y);
        if y > 0.0 {
            FRAC_PI_2 - t
        } else {
            -FRAC_PI_2 - t
        }
    }
}
