//! A small seeded pseudo-random generator (SplitMix64, Steele–Lea–Flood 2014) for the
//! random sampling of the base-parameter computation and for tests: deterministic,
//! `no_std`, no dependency. Not cryptographic.

use crate::fmath::{sin_cos, sqrt};
use nalgebra::{ComplexField, Vector3};

/// SplitMix64 generator: 64-bit state, period 2⁶⁴, passes BigCrush.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator started from `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` (53 random bits).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[−scale, scale)`.
    pub fn symmetric(&mut self, scale: f64) -> f64 {
        (2.0 * self.uniform() - 1.0) * scale
    }

    /// Standard normal sample (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = sqrt(-2.0 * <f64 as ComplexField>::ln(u1));
        let (s, _) = sin_cos(core::f64::consts::TAU * u2);
        r * s
    }

    /// Vector with components uniform in `[−scale, scale)`.
    pub fn vector3(&mut self, scale: f64) -> Vector3<f64> {
        Vector3::new(self.symmetric(scale), self.symmetric(scale), self.symmetric(scale))
    }
}
