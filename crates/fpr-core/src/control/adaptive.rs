//! Adaptive outer loop (§2.4.5, E2.50–E2.66): unknown thrust-coefficient ratios
//! `α_i = k_{t,i}/k̂_{t,i}` (battery, ground effect) estimated on line.
//!
//! `σ_p = ė_p + λ_p e_p + λ_i ∫e_p` (E2.53), `ν_p = q̈_p^d − λ_p ė_p − λ_i e_p − k_σ σ_p`
//! (E2.54), adaptation `dα̂_i/dt = γ σ_pᵀ M_t⁻¹ J_{v,i}ᵀ R_{r,i} f̄_{z,i}` (E2.65, α̂ = 1 at
//! start), and the forces solved with `J_{p,α}` (rows of drone `i` scaled by `α̂_i`,
//! E2.66). The Lyapunov term of E2.60 is `(1/2γ) Σ α̃_i²` (the thesis drops the square).
//!
//! Anti-windup (not in the thesis, documented choice): `α̂_i` is projected onto
//! `[alpha_min, alpha_max]` (defaults 0.5 and 2: a thrust coefficient off by more than
//! a factor 2 is a fault, not a drift) — the estimate stops at a bound instead of
//! integrating past it — and `∫e_p` is bounded by `integral_limit`.

use alloc::vec;
use alloc::vec::Vec;

/// Gains and bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveParams {
    /// `λ_p`, 1/s.
    pub lambda_p: f64,
    /// `λ_i`, 1/s².
    pub lambda_i: f64,
    /// `k_σ`, 1/s.
    pub k_sigma: f64,
    /// Adaptation gain `γ` (units such that `γ σᵀ M⁻¹ Jᵀ R f` is 1/s).
    pub gamma: f64,
    /// Lower bound of `α̂_i`.
    pub alpha_min: f64,
    /// Upper bound of `α̂_i`.
    pub alpha_max: f64,
    /// Bound on each `|∫e_p|`.
    pub integral_limit: f64,
}

impl AdaptiveParams {
    /// Thesis gains of §3.2.7 / §4.3.1 with the documented bounds.
    pub fn thesis() -> Self {
        Self {
            lambda_p: 2.0,
            lambda_i: 0.5,
            k_sigma: 3.0,
            gamma: 0.01,
            alpha_min: 0.5,
            alpha_max: 2.0,
            integral_limit: f64::INFINITY,
        }
    }
    /// Positive gains, `0 < alpha_min ≤ 1 ≤ alpha_max`.
    pub fn validate(&self) -> Result<(), &'static str> {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !(pos(self.lambda_p)
            && pos(self.k_sigma)
            && pos(self.gamma)
            && self.lambda_i.is_finite()
            && self.lambda_i >= 0.0)
        {
            return Err("adaptive gains must be positive (λ_i non-negative) and finite");
        }
        if !(self.alpha_min > 0.0 && self.alpha_min <= 1.0 && self.alpha_max >= 1.0 && self.alpha_max.is_finite()) {
            return Err("α̂ bounds must satisfy 0 < alpha_min <= 1 <= alpha_max");
        }
        if !(self.integral_limit > 0.0) {
            return Err("integral limit must be positive");
        }
        Ok(())
    }
}

/// Integrator and estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveState {
    /// `∫e_p dt`.
    pub integral: Vec<f64>,
    /// `α̂_i`, one per drone.
    pub alpha_hat: Vec<f64>,
}

impl AdaptiveState {
    /// Initial state (`α̂ = 1`) for `np` coordinates and `n` drones.
    pub fn new(np: usize, n: usize) -> Self {
        Self {
            integral: vec![0.0; np],
            alpha_hat: vec![1.0; n],
        }
    }
    /// Back to the initial state.
    pub fn reset(&mut self) {
        self.integral.fill(0.0);
        self.alpha_hat.fill(1.0);
    }
}

/// E2.53–E2.54: integrates `e` and writes `σ_p` and `ν_p`.
pub fn outer_step(
    p: &AdaptiveParams,
    s: &mut AdaptiveState,
    e: &[f64],
    e_dot: &[f64],
    qdd_d: &[f64],
    dt: f64,
    sigma: &mut [f64],
    nu_p: &mut [f64],
) {
    for i in 0..e.len() {
        s.integral[i] = (s.integral[i] + e[i] * dt).clamp(-p.integral_limit, p.integral_limit);
        sigma[i] = e_dot[i] + p.lambda_p * e[i] + p.lambda_i * s.integral[i];
        nu_p[i] = qdd_d[i] - p.lambda_p * e_dot[i] - p.lambda_i * e[i] - p.k_sigma * sigma[i];
    }
}

/// E2.65 with projection: `rates[i]` is `σ_pᵀ M_t⁻¹ J_{v,i}ᵀ R_{r,i} f̄_{z,i}` computed by
/// the caller; integrates `α̂_i += γ·rate·dt` and clamps to the bounds.
pub fn adapt(p: &AdaptiveParams, s: &mut AdaptiveState, rates: &[f64], dt: f64) {
    for (a, r) in s.alpha_hat.iter_mut().zip(rates) {
        *a = (*a + p.gamma * r * dt).clamp(p.alpha_min, p.alpha_max);
    }
}
