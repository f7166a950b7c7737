//! Engine 2's transcendental functions, made of basic IEEE-754 operations
//! only (`+ − × ÷`, comparisons, conversions and bit moves), so that they
//! give the same bits on every CPU and in every build.
//!
//! The platform's `exp`, `sin` and `cos` do not: glibc picks an FMA variant
//! at run time on CPUs that have it, and other platforms round their own
//! way. Rust neither fuses a multiply and an add by itself nor reorders
//! floating-point operations, so code written with operators alone is
//! exact to the bit wherever it runs. Each function works in `f64` and
//! rounds once to `f32`: within one unit in the last place of the true
//! value (the tests measure it against `f64` libm).

use core::f64::consts::{FRAC_PI_2, LN_2, LOG2_E};

/// The nearest integer to `x` (halves away from zero), for |x| < 2³¹.
#[inline(always)]
fn round_to_i32(x: f64) -> i32 {
    // A float-to-int `as` truncates toward zero: one instruction, exact.
    if x >= 0.0 {
        (x + 0.5) as i32
    } else {
        (x - 0.5) as i32
    }
}

/// `2^n` for `n` in −1022..=1023, from its bits.
#[inline(always)]
fn pow2(n: i32) -> f64 {
    f64::from_bits(((n + 1023) as u64) << 52)
}

/// `e^x` in `f32`. Saturates: `+∞` above 88.8, `0` below −104.
#[inline]
pub fn exp(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x > 88.8 {
        return f32::INFINITY;
    }
    if x < -104.0 {
        return 0.0;
    }
    let x = f64::from(x);
    // x = n·ln 2 + r with |r| ≤ ln 2 / 2 (n·ln 2 is exact enough in f64
    // for |n| ≤ 150: the f64 rounding of LN_2 is 1e-17 relative).
    let n = round_to_i32(x * LOG2_E);
    let r = x - f64::from(n) * LN_2;
    // e^r by its Taylor series to r⁷/7!: the first term left out is below
    // 5.2e-9 (relative) for |r| ≤ 0.347, under f32's half unit (6e-8). In
    // Estrin's form, so the multiplications overlap instead of waiting on
    // each other.
    let r2 = r * r;
    let p = (1.0 + r)
        + r2 * ((1.0 / 2.0 + r * (1.0 / 6.0))
            + r2 * ((1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0 + r * (1.0 / 5040.0))));
    (p * pow2(n)) as f32
}

/// `(sin x, cos x)` in `f32`, for |x| up to about 10⁶ (angles in a game
/// are within a few turns; beyond 10⁶ the reduction loses accuracy, never
/// determinism).
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    if !x.is_finite() {
        return (f32::NAN, f32::NAN);
    }
    let x = f64::from(x);
    // x = k·π/2 + r, |r| ≤ π/4, with π/2 in two parts (Cody and Waite):
    // k·PIO2_HI is exact for |k| < 2²¹.
    const PIO2_HI: f64 = 1.570_796_326_734_125_6; // 33 bits of π/2
    const PIO2_LO: f64 = FRAC_PI_2 - PIO2_HI;
    let k = round_to_i32(x * (2.0 / core::f64::consts::PI));
    let kf = f64::from(k);
    let r = (x - kf * PIO2_HI) - kf * PIO2_LO;
    let r2 = r * r;
    // Taylor series to r⁹ (sin) and r¹⁰ (cos): the terms left out are
    // below 2e-9 and 2e-10 for |r| ≤ π/4, under f32's half unit. In
    // Estrin's form (powers of r² side by side).
    let r4 = r2 * r2;
    let s = r
        * ((1.0 - r2 * (1.0 / 6.0))
            + r4 * ((1.0 / 120.0 - r2 * (1.0 / 5040.0)) + r4 * (1.0 / 362_880.0)));
    let c = (1.0 - r2 * 0.5)
        + r4 * ((1.0 / 24.0 - r2 * (1.0 / 720.0))
            + r4 * (1.0 / 40_320.0 - r2 * (1.0 / 3_628_800.0)));
    let (s, c) = match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    };
    (s as f32, c as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units of the last place between two finite f32s.
    fn ulps(a: f32, b: f32) -> u32 {
        let key = |v: f32| {
            let bits = v.to_bits() as i32;
            if bits < 0 { i32::MIN - bits } else { bits }
        };
        key(a).abs_diff(key(b))
    }

    #[test]
    fn exp_is_within_one_ulp_of_the_true_value() {
        let mut worst = 0;
        let mut x = -103.9f32;
        while x < 88.7 {
            let want = libm::exp(f64::from(x)) as f32;
            worst = worst.max(ulps(exp(x), want));
            x += 0.001_37;
        }
        assert!(worst <= 1, "worst {worst} ulps");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert_eq!(exp(-200.0), 0.0);
        assert!(exp(f32::NAN).is_nan());
    }

    #[test]
    fn sin_and_cos_are_within_one_ulp_of_the_true_values() {
        let mut worst = 0;
        let mut x = -40.0f32;
        while x < 40.0 {
            let (s, c) = sin_cos(x);
            let (ws, wc) = (
                libm::sin(f64::from(x)) as f32,
                libm::cos(f64::from(x)) as f32,
            );
            // Near a zero of sin or cos an ulp is tiny; compare absolutely there.
            for (got, want) in [(s, ws), (c, wc)] {
                if want.abs() > 1e-3 {
                    worst = worst.max(ulps(got, want));
                } else {
                    assert!((got - want).abs() < 1e-9, "{x}: {got} vs {want}");
                }
            }
            x += 0.000_731;
        }
        assert!(worst <= 1, "worst {worst} ulps");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert!(sin_cos(f32::INFINITY).0.is_nan());
    }

    /// The bits of 2,000,000 values of each, pinned by a hash: any change
    /// to these functions (a shorter series, another reduction) changes
    /// some engine-2 game, so it must fail here first, even where a corpus
    /// of games does not notice.
    #[test]
    fn the_bits_of_a_dense_grid_are_pinned() {
        let fnv = |h: u64, bits: u64| (h ^ bits).wrapping_mul(0x0000_0100_0000_01b3);
        let (mut e, mut t) = (0xcbf2_9ce4_8422_2325u64, 0xcbf2_9ce4_8422_2325u64);
        for i in 0..2_000_000 {
            let x = (-20.0 + f64::from(i) * 0.000_021_3) as f32;
            e = fnv(e, u64::from(exp(x).to_bits()));
            let (s, c) = sin_cos((-7.0 + f64::from(i) * 0.000_007_13) as f32);
            t = fnv(t, u64::from(s.to_bits()) | u64::from(c.to_bits()) << 32);
        }
        assert_eq!(
            (e, t),
            (0xef23_d490_dd85_b7db, 0x0baf_df81_38d6_7a36),
            "{e:016x} {t:016x}"
        );
    }

    /// The bits of a few values, pinned: any change to these functions
    /// changes every engine-2 game, so it must show here first.
    #[test]
    fn the_bits_are_pinned() {
        let e: [u32; 4] = [exp(-1.5), exp(0.25), exp(10.0), exp(-87.0)].map(f32::to_bits);
        let t: [u32; 4] = {
            let (a, b) = sin_cos(1.0);
            let (c, d) = sin_cos(-3.0);
            [a, b, c, d].map(f32::to_bits)
        };
        assert_eq!(
            e,
            [0x3e64_7c3c, 0x3fa4_5af2, 0x46ac_14ee, 0x00b3_3687],
            "{e:08x?}"
        );
        assert_eq!(
            t,
            [0x3f57_6aa4, 0x3f0a_5140, 0xbe10_81c3, 0xbf7d_7026],
            "{t:08x?}"
        );
    }
}
