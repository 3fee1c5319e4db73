//! Sliding-mode attitude control (E2.40–E2.49) with a boundary layer:
//! `σ = ė + Λ e + Λ_i ∫e`, `ν_a = q̈^d − Λ ė − Λ_i e − K_s sat(σ/ε)`; the caller maps
//! `ν_a` to moments through the attitude inverse model (`m = M_a ν_a + c_a`, E2.49,
//! or E3.57 for the two-drone robot).
//!
//! (E2.44 prints `V̇ = −2σᵀσ̇`; it is `+2σᵀσ̇`, and with this law `σ̇ = −K_s sat(σ/ε)`,
//! so `|σ|` decreases wherever `|σ| > ε` — checked by tests.)

use alloc::vec;
use alloc::vec::Vec;

/// Gains, one per controlled angle.
#[derive(Debug, Clone, PartialEq)]
pub struct SlidingModeParams {
    /// `Λ`, 1/s.
    pub lambda: Vec<f64>,
    /// `Λ_i`, 1/s².
    pub lambda_i: Vec<f64>,
    /// `K_s`, rad/s².
    pub ks: Vec<f64>,
    /// Boundary-layer width `ε`, rad/s.
    pub epsilon: Vec<f64>,
}

impl SlidingModeParams {
    /// The same gains on `n` angles.
    pub fn uniform(n: usize, lambda: f64, lambda_i: f64, ks: f64, epsilon: f64) -> Self {
        Self {
            lambda: vec![lambda; n],
            lambda_i: vec![lambda_i; n],
            ks: vec![ks; n],
            epsilon: vec![epsilon; n],
        }
    }
    /// Number of angles.
    pub fn len(&self) -> usize {
        self.lambda.len()
    }
    /// Whether there are no angles.
    pub fn is_empty(&self) -> bool {
        self.lambda.is_empty()
    }
    /// `Λ, K_s, ε > 0`, `Λ_i ≥ 0`, equal lengths.
    pub fn validate(&self) -> Result<(), &'static str> {
        let n = self.lambda.len();
        if self.lambda_i.len() != n || self.ks.len() != n || self.epsilon.len() != n {
            return Err("sliding-mode gain vectors have different lengths");
        }
        let pos = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        if !pos(&self.lambda) || !pos(&self.ks) || !pos(&self.epsilon) {
            return Err("Λ, K_s and ε must be positive and finite");
        }
        if !self.lambda_i.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return Err("Λ_i must be non-negative and finite");
        }
        Ok(())
    }
}

/// Integrator state.
#[derive(Debug, Clone, PartialEq)]
pub struct SlidingModeState {
    /// `∫e dt`.
    pub integral: Vec<f64>,
}

impl SlidingModeState {
    /// Zero state for `n` angles.
    pub fn new(n: usize) -> Self {
        Self { integral: vec![0.0; n] }
    }
    /// Clears the integrator.
    pub fn reset(&mut self) {
        self.integral.fill(0.0);
    }
}

/// `sat(x)` of E2.48.
#[inline]
pub fn sat(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}

/// One tick for the angles `offset..offset + e.len()` of the parameter vectors:
/// integrates `e` and writes `σ` and `ν_a` (slices indexed from 0).
pub fn step(
    p: &SlidingModeParams,
    s: &mut SlidingModeState,
    offset: usize,
    e: &[f64],
    e_dot: &[f64],
    qdd_d: &[f64],
    dt: f64,
    sigma: &mut [f64],
    nu_a: &mut [f64],
) {
    for k in 0..e.len() {
        let j = offset + k;
        s.integral[j] += e[k] * dt;
        sigma[k] = e_dot[k] + p.lambda[j] * e[k] + p.lambda_i[j] * s.integral[j];
        nu_a[k] = qdd_d[k] - p.lambda[j] * e_dot[k] - p.lambda_i[j] * e[k] - p.ks[j] * sat(sigma[k] / p.epsilon[j]);
    }
}
