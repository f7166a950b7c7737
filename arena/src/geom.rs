//! Small geometric helpers on parry2d's (glam) `Vec2`.

pub use parry2d::math::Vec2;

/// The z component of `a × b`: positive when `b` is counter-clockwise of `a`.
#[inline(always)]
pub fn cross(a: Vec2, b: Vec2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Distance from `p` to the segment `a`–`b`.
pub fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t).distance(p)
}

/// Whether the segments `p1`–`p2` and `q1`–`q2` cross (touching counts).
#[inline]
pub fn segments_cross(p1: Vec2, p2: Vec2, q1: Vec2, q2: Vec2) -> bool {
    let d = p2 - p1;
    let e = q2 - q1;
    let d1 = cross(d, q1 - p1);
    let d2 = cross(d, q2 - p1);
    if (d1 > 0.0 && d2 > 0.0) || (d1 < 0.0 && d2 < 0.0) {
        return false;
    }
    let d3 = cross(e, p1 - q1);
    let d4 = cross(e, p2 - q1);
    !((d3 > 0.0 && d4 > 0.0) || (d3 < 0.0 && d4 < 0.0))
}

/// The unit vector at `angle` radians from +x (engine 1: the platform's
/// `cos` and `sin`).
#[inline]
pub fn unit(angle: f32) -> Vec2 {
    Vec2::new(angle.cos(), angle.sin())
}

/// The unit vector at `angle` radians from +x, as `engine` computes it
/// (engines 2 and 3: [`neural::det::sin_cos`], the same bits on every CPU).
#[inline]
pub fn unit_in(engine: neural::Engine, angle: f32) -> Vec2 {
    match engine {
        neural::Engine::V1 => unit(angle),
        neural::Engine::V2 | neural::Engine::V3 => {
            let (sin, cos) = neural::det::sin_cos(angle);
            Vec2::new(cos, sin)
        }
    }
}

/// A robot's pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vec2,
    pub heading: f32,
}
