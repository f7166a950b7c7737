//! Engine 3's range finder (docs/MODEL.md §3, §7): the readings engine 2
//! defines, computed in fixed-width lanes.
//!
//! Engine 2 walks each wall and disc sector by sector, finding the sectors
//! by search. Engine 3 computes, for every wall and every disc, its values
//! against all sector boundaries at once, then every sector at once, in
//! loops over fixed-size arrays of [`LANES`] values; each lane does the
//! same IEEE operations in the same order whatever the CPU's vector width
//! (or none), so the bits are the same everywhere. It works in the world
//! frame (the boundaries are turned to the robot's heading, not every wall
//! to the robot's frame), and what does not change during a game (each
//! wall's direction and length, the occluders in lane order) is computed
//! once per world, in [`Walls3`].
//!
//! **Walls.** A point `a + t·(b − a)` of a wall is in sector `k`'s wedge
//! when it is left of boundary `k` and right of boundary `k + 1`: two
//! linear conditions on `t`, so the wall's piece in the wedge is an
//! interval `[t0, t1]` of `[0, 1]`, and its nearest point to the robot is
//! the foot of the perpendicular clamped to that interval. **Discs.** A
//! wedge that holds the disc's centre direction sees it at `D − ρ`; any
//! other sees it where the wedge's edge nearest the centre enters the disc
//! (if that edge meets it). **Occlusion**: the line of sight to a disc's
//! nearest point is tested against every interior wall at once.
//!
//! Where engine 2 and engine 3 may differ (besides rounding, within 1e-4
//! relative or 1e-5 absolute): a disc whose line of sight grazes a wall's
//! end, and a wall or disc exactly on a sector boundary (each engine gives
//! the boundary to its own side).

use crate::geom::{Vec2, cross};
use crate::sensor::{CLASSES, Class, MAX_SECTORS, Segment, Sensor};

/// Width of a lane loop (the results never depend on it).
pub const LANES: usize = 8;
/// Sector lanes: `MAX_SECTORS` rounded up to whole lanes.
const SECTOR_LANES: usize = MAX_SECTORS.div_ceil(LANES) * LANES;
/// Boundary lanes: one more than the sectors, rounded up.
const BOUND_LANES: usize = (MAX_SECTORS + 1).div_ceil(LANES) * LANES;

type Sectors = [f32; SECTOR_LANES];
type Bounds = [f32; BOUND_LANES + LANES];

/// What engine 3's sensor needs of a world's walls, computed once per
/// world.
#[derive(Debug, Clone, Default)]
pub(crate) struct Walls3 {
    walls: Vec<Wall3>,
    /// The interior walls in lanes: first ends, directions (`b − a`),
    /// and 1 for a real wall, 0 for the padding of the last lane.
    occ_ax: Vec<[f32; LANES]>,
    occ_ay: Vec<[f32; LANES]>,
    occ_bx: Vec<[f32; LANES]>,
    occ_by: Vec<[f32; LANES]>,
    occ_real: Vec<[bool; LANES]>,
}

#[derive(Debug, Clone, Copy)]
struct Wall3 {
    a: Vec2,
    b: Vec2,
    ab: Vec2,
    inv_len2: f32,
}

impl Walls3 {
    pub(crate) fn new(all: &[Segment], occluders: &[Segment]) -> Walls3 {
        let walls = all
            .iter()
            .filter_map(|w| {
                let ab = w.b - w.a;
                let len2 = ab.length_squared();
                (len2 > 0.0).then(|| Wall3 {
                    a: w.a,
                    b: w.b,
                    ab,
                    inv_len2: 1.0 / len2,
                })
            })
            .collect();
        let mut w = Walls3 {
            walls,
            ..Walls3::default()
        };
        for chunk in occluders.chunks(LANES) {
            let mut lane = ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
            let mut real = [false; LANES];
            for (l, s) in chunk.iter().enumerate() {
                (lane.0[l], lane.1[l], lane.2[l], lane.3[l]) = (s.a.x, s.a.y, s.b.x, s.b.y);
                real[l] = true;
            }
            w.occ_ax.push(lane.0);
            w.occ_ay.push(lane.1);
            w.occ_bx.push(lane.2);
            w.occ_by.push(lane.3);
            w.occ_real.push(real);
        }
        w
    }

    /// Whether the segment from `p` to `q` crosses an interior wall
    /// (touching counts), every wall at once.
    fn occluded(&self, p: Vec2, q: Vec2) -> bool {
        let d = q - p;
        let mut any = false;
        for i in 0..self.occ_ax.len() {
            let (ax, ay, bx, by, real) = (
                &self.occ_ax[i],
                &self.occ_ay[i],
                &self.occ_bx[i],
                &self.occ_by[i],
                &self.occ_real[i],
            );
            let mut hit = [false; LANES];
            for l in 0..LANES {
                // `segments_cross(p, q, a, b)`, one wall a lane.
                let d1 = d.x * (ay[l] - p.y) - d.y * (ax[l] - p.x);
                let d2 = d.x * (by[l] - p.y) - d.y * (bx[l] - p.x);
                let (ex, ey) = (bx[l] - ax[l], by[l] - ay[l]);
                let d3 = ex * (p.y - ay[l]) - ey * (p.x - ax[l]);
                let d4 = ex * (q.y - ay[l]) - ey * (q.x - ax[l]);
                let apart12 = (d1 > 0.0 && d2 > 0.0) || (d1 < 0.0 && d2 < 0.0);
                let apart34 = (d3 > 0.0 && d4 > 0.0) || (d3 < 0.0 && d4 < 0.0);
                hit[l] = real[l] & !apart12 & !apart34;
            }
            any |= hit.iter().fold(false, |a, &h| a | h);
        }
        any
    }
}

/// A robot or a goal as every robot's sensor sees it in one tick
/// (computed once a tick, not once a robot).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Body {
    pub centre: Vec2,
    pub radius: f32,
    /// The team it belongs to (a robot) or whose goal it is.
    pub team: usize,
    pub goal: bool,
}

/// A sensor's boundary directions (robot frame) in lanes; the lanes past
/// the last boundary repeat it, so that every lane computes something
/// finite.
#[derive(Debug, Clone)]
pub(crate) struct BoundLanes {
    x: Bounds,
    y: Bounds,
}

impl BoundLanes {
    pub(crate) fn new(bounds: &[Vec2]) -> BoundLanes {
        let last = bounds.len() - 1;
        let mut lanes = BoundLanes {
            x: [0.0; BOUND_LANES + LANES],
            y: [0.0; BOUND_LANES + LANES],
        };
        for k in 0..lanes.x.len() {
            let b = bounds[k.min(last)];
            (lanes.x[k], lanes.y[k]) = (b.x, b.y);
        }
        lanes
    }
}

/// One sensing: the robot's place and its sensor.
pub(crate) struct Sensing<'a> {
    pub position: Vec2,
    /// The robot's heading as a unit vector (engine 2's `sin`, `cos`).
    pub cos: f32,
    pub sin: f32,
    pub sensor: &'a Sensor,
    /// The sensing robot's index among the bodies (skipped) and team.
    pub me: usize,
    pub team: usize,
}

/// The sectors `k0..k1` (whole lanes) that may hold a piece of the segment
/// from `a` to `b` (relative to the robot, seeing less than 180° of it),
/// by the side of each lane's first boundary its ends are on. Generous by
/// a hair (at least 1e-3 of the distance), so that a piece on a lane's edge is in
/// both lanes: what is outside the span reads nothing. An end behind the
/// robot counts as straight to its side (the field of view is at most
/// 180°).
#[inline(always)]
fn lane_span(
    ex: &Bounds,
    ey: &Bounds,
    sectors: usize,
    heading: Vec2,
    a: Vec2,
    b: Vec2,
) -> (usize, usize) {
    let front = |p: Vec2| {
        if p.dot(heading) >= 0.0 {
            p
        } else if cross(heading, p) >= 0.0 {
            Vec2::new(-heading.y, heading.x)
        } else {
            Vec2::new(heading.y, -heading.x)
        }
    };
    let (a, b) = (front(a), front(b));
    // The end clockwise of the other comes first.
    let (first, last) = if cross(a, b) >= 0.0 { (a, b) } else { (b, a) };
    // (|x| + |y| is at least the length: no square root.)
    let (tf, tl) = (
        1e-3 * (first.x.abs() + first.y.abs()),
        1e-3 * (last.x.abs() + last.y.abs()),
    );
    let lanes = sectors.div_ceil(LANES);
    let (mut k0, mut k1) = (0, 1);
    for j in 1..lanes {
        let k = j * LANES;
        // Left of boundary k: in lane j or beyond.
        k0 += usize::from(ex[k] * first.y - ey[k] * first.x > tf);
        k1 += usize::from(ex[k] * last.y - ey[k] * last.x > -tl);
    }
    (k0 * LANES, k1.max(k0 + 1) * LANES)
}

/// Fills `out` (`5 · S` values, sector-major) with the readings of
/// `sensing` among `walls` and `bodies`.
pub(crate) fn sense(sensing: &Sensing<'_>, walls: &Walls3, bodies: &[Body], out: &mut [f32]) {
    let sensor = sensing.sensor;
    let s = sensor.sectors();
    let out = &mut out[..s * CLASSES];
    out.fill(0.0);
    let p = sensing.position;
    let (cos, sin) = (sensing.cos, sensing.sin);
    let range = sensor.range();
    let range2 = range * range;
    let inv_range = 1.0 / range;
    // The boundaries turned to the heading (world frame).
    let bounds = sensor.lanes();
    let mut ex: Bounds = [0.0; BOUND_LANES + LANES];
    let mut ey: Bounds = [0.0; BOUND_LANES + LANES];
    for k in 0..ex.len() {
        ex[k] = bounds.x[k] * cos - bounds.y[k] * sin;
        ey[k] = bounds.x[k] * sin + bounds.y[k] * cos;
    }
    let heading = Vec2::new(cos, sin);
    // The robot frame (x forward, y left).
    let local = |d: Vec2| Vec2::new(d.x * cos + d.y * sin, d.y * cos - d.x * sin);

    // Walls: the nearest squared distance per sector.
    let mut wall2: Sectors = [range2; SECTOR_LANES];
    for w in &walls.walls {
        let a = w.a - p;
        let b = w.b - p;
        let (ha, hb) = (a.dot(heading), b.dot(heading));
        if ha <= 0.0 && hb <= 0.0 {
            continue; // entirely behind (the field of view is at most 180°)
        }
        let t_foot = -a.dot(w.ab) * w.inv_len2;
        let foot = a + w.ab * t_foot.clamp(0.0, 1.0);
        if foot.length_squared() >= range2 {
            continue; // entirely out of range
        }
        // Which lanes the part in front spans.
        let (mut pa, mut pb) = (a, b);
        if ha < 0.0 {
            pa = a + w.ab * (ha / (ha - hb));
        } else if hb < 0.0 {
            pb = a + w.ab * (ha / (ha - hb));
        }
        let (k0, k1) = lane_span(&ex, &ey, s, heading, pa, pb);
        // Per boundary: where the wall's line crosses it (t = −c/d); the
        // wall is left of the boundary for t ≥ r if d > 0, t ≤ r if d < 0
        // (a wall parallel to it counts as d > 0: r is then ±∞ or 0).
        let inf = f32::INFINITY;
        let mut r: Bounds = [0.0; BOUND_LANES + LANES];
        let mut rising = [false; BOUND_LANES + LANES];
        for base in (k0..k1 + LANES).step_by(LANES) {
            let (ex, ey) = (lane(&ex, base), lane(&ey, base));
            let mut rl = [0.0; LANES];
            let mut up = [false; LANES];
            for l in 0..LANES {
                let c = ex[l] * a.y - ey[l] * a.x;
                let d = ex[l] * w.ab.y - ey[l] * w.ab.x;
                let d = if d == 0.0 { f32::MIN_POSITIVE } else { d };
                rl[l] = -c / d;
                up[l] = d > 0.0;
            }
            r[base..base + LANES].copy_from_slice(&rl);
            rising[base..base + LANES].copy_from_slice(&up);
        }
        for base in (k0..k1).step_by(LANES) {
            let (rk, rn) = (lane(&r, base), lane(&r, base + 1));
            let (uk, un) = (lane(&rising, base), lane(&rising, base + 1));
            let mut near = lane(&wall2, base);
            for l in 0..LANES {
                // Left of boundary k, right of boundary k + 1, within the
                // wall.
                let lo = max(
                    max(0.0, if uk[l] { rk[l] } else { -inf }),
                    if un[l] { -inf } else { rn[l] },
                );
                let hi = min(
                    min(1.0, if uk[l] { inf } else { rk[l] }),
                    if un[l] { rn[l] } else { inf },
                );
                let t = max(lo, min(hi, t_foot));
                let qx = a.x + w.ab.x * t;
                let qy = a.y + w.ab.y * t;
                let d2 = qx * qx + qy * qy;
                near[l] = if lo <= hi && d2 < near[l] {
                    d2
                } else {
                    near[l]
                };
            }
            wall2[base..base + LANES].copy_from_slice(&near);
        }
    }
    let mut reading: Sectors = [0.0; SECTOR_LANES];
    for k in 0..SECTOR_LANES {
        let r = 1.0 - wall2[k].sqrt() * inv_range;
        reading[k] = if wall2[k] < range2 { r } else { 0.0 };
    }
    for k in 0..s {
        out[k * CLASSES + Class::Wall as usize] = reading[k];
    }

    // Discs: robots and goals, each class in its own lanes.
    let mut classes = [[0.0f32; SECTOR_LANES]; CLASSES];
    let mut seen = [false; CLASSES];
    let (first, last) = (sensor.bounds()[0], sensor.bounds()[s]);
    for (j, body) in bodies.iter().enumerate() {
        if j == sensing.me {
            continue;
        }
        let q = body.centre - p;
        let rho = body.radius;
        let rho2 = rho * rho;
        let d2 = q.length_squared();
        if d2 <= rho2 || q.dot(heading) < -rho {
            continue; // overlapping (cannot happen) or entirely behind
        }
        let dist = d2.sqrt();
        let near = dist - rho;
        if near >= range {
            continue;
        }
        // In the field of view, or poking into it across an outer edge.
        let lq = local(q);
        let hits = |e: Vec2| {
            let c = cross(e, lq);
            e.dot(lq) > 0.0 && c * c < rho2
        };
        let in_view = cross(first, lq) >= 0.0 && cross(lq, last) >= 0.0;
        if !in_view && !hits(first) && !hits(last) {
            continue;
        }
        let nearest = body.centre + (p - body.centre) * (rho / dist);
        if walls.occluded(p, nearest) {
            continue;
        }
        // Which lanes it spans: its centre's sector, widened by its
        // angular radius (every sector when it is within two radii).
        let (k0, k1) = if dist < 2.0 * rho {
            (0, s.div_ceil(LANES) * LANES)
        } else {
            let side = Vec2::new(-q.y, q.x) * (2.0 * rho / dist);
            lane_span(&ex, &ey, s, heading, q - side, q + side)
        };

        let mut cr: Bounds = [0.0; BOUND_LANES + LANES];
        let mut entry: Bounds = [0.0; BOUND_LANES + LANES];
        for base in (k0..k1 + LANES).step_by(LANES) {
            let (ex, ey) = (lane(&ex, base), lane(&ey, base));
            let mut crl = [0.0; LANES];
            let mut el = [0.0; LANES];
            for l in 0..LANES {
                let c = ex[l] * q.y - ey[l] * q.x;
                let dt = ex[l] * q.x + ey[l] * q.y;
                let hit = dt > 0.0 && c * c < rho2;
                let e = dt - max(rho2 - c * c, 0.0).sqrt();
                crl[l] = c;
                el[l] = if hit { e } else { f32::INFINITY };
            }
            cr[base..base + LANES].copy_from_slice(&crl);
            entry[base..base + LANES].copy_from_slice(&el);
        }
        let class = match (body.goal, body.team == sensing.team) {
            (false, true) => Class::Teammate,
            (false, false) => Class::Opponent,
            (true, true) => Class::OwnGoal,
            (true, false) => Class::OpponentGoal,
        } as usize;
        seen[class] = true;
        let lanes = &mut classes[class];
        for base in (k0..k1).step_by(LANES) {
            let (ck, cn) = (lane(&cr, base), lane(&cr, base + 1));
            let (ek, en) = (lane(&entry, base), lane(&entry, base + 1));
            let mut seen = lane(&*lanes, base);
            for l in 0..LANES {
                let inside = ck[l] >= 0.0 && cn[l] <= 0.0;
                let d = if inside {
                    near
                } else if ck[l] < 0.0 {
                    ek[l]
                } else {
                    en[l]
                };
                let r = 1.0 - max(d, 0.0) * inv_range;
                let r = if d < range { r } else { 0.0 };
                seen[l] = max(seen[l], r);
            }
            lanes[base..base + LANES].copy_from_slice(&seen);
        }
    }
    for (class, lanes) in classes.iter().enumerate() {
        if seen[class] {
            for k in 0..s {
                out[k * CLASSES + class] = lanes[k];
            }
        }
    }
}

/// `LANES` values of `values` from `at`.
#[inline(always)]
fn lane<T: Copy + Default>(values: &[T], at: usize) -> [T; LANES] {
    let mut lane = [T::default(); LANES];
    lane.copy_from_slice(&values[at..at + LANES]);
    lane
}

/// The larger of two values, as one lane computes it (no NaN reaches it).
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// The smaller of two values.
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}
