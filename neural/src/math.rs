//! The one transcendental function evaluation needs.
//!
//! With `std`, `exp` is the platform's (what every stored result was computed
//! with, so results stay bit for bit what they were). Without it, `libm`'s
//! port of FreeBSD's `e_exp.c`, which is within one unit in the last place
//! of the platform's on x86-64 glibc (they differ on about 10 % of
//! arguments, by exactly one ulp). `neural/nostd-check` measures what that
//! does to a controller's outputs.

#[cfg(feature = "std")]
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    x.exp()
}

#[cfg(not(feature = "std"))]
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    libm::exp(x)
}
