//! Scalar functions that work with and without `std` (through nalgebra's
//! `libm`-backed `ComplexField`/`RealField`), so no code depends on `f64`'s
//! inherent methods, which do not exist in `no_std`.

use nalgebra::{ComplexField, RealField};

/// Sine of `x` (radians).
#[inline]
pub fn sin(x: f64) -> f64 {
    <f64 as ComplexField>::sin(x)
}
/// Cosine of `x` (radians).
#[inline]
pub fn cos(x: f64) -> f64 {
    <f64 as ComplexField>::cos(x)
}
/// Sine and cosine of `x` (radians).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    (sin(x), cos(x))
}
/// Tangent of `x` (radians).
#[inline]
pub fn tan(x: f64) -> f64 {
    <f64 as ComplexField>::tan(x)
}
/// Square root.
#[inline]
pub fn sqrt(x: f64) -> f64 {
    <f64 as ComplexField>::sqrt(x)
}
/// Exponential `e^x`.
#[inline]
pub fn exp(x: f64) -> f64 {
    <f64 as ComplexField>::exp(x)
}
/// Four-quadrant arctangent of `y/x`, radians in `(−π, π]`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    <f64 as RealField>::atan2(y, x)
}
/// Arcsine, radians in `[−π/2, π/2]`; the argument is clamped to `[−1, 1]`.
#[inline]
pub fn asin(x: f64) -> f64 {
    <f64 as ComplexField>::asin(x.clamp(-1.0, 1.0))
}
/// Absolute value.
#[inline]
pub fn abs(x: f64) -> f64 {
    <f64 as ComplexField>::abs(x)
}
/// Nearest integer, half-way cases away from zero.
#[inline]
pub fn round(x: f64) -> f64 {
    <f64 as ComplexField>::round(x)
}

/// `a` wrapped to `(−π, π]`, rad.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    atan2(sin(a), cos(a))
}
