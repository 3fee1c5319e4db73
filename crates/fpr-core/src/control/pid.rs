//! Computed-torque PID of the passive architecture (E2.33–E2.37):
//! `ν_p = q̈_p^d − K_p e_p − K_d ė_p − K_i ∫e_p` and `ν = M_t ν_p + c_t`.
//! The integral is bounded component-wise (anti-windup; `integral_limit`, in the
//! coordinate's unit·s, documented default ∞ as in the thesis).

use alloc::vec;
use alloc::vec::Vec;

/// Gains (one per coordinate of `q_p`).
#[derive(Debug, Clone, PartialEq)]
pub struct PidParams {
    /// `K_p`, 1/s².
    pub kp: Vec<f64>,
    /// `K_d`, 1/s.
    pub kd: Vec<f64>,
    /// `K_i`, 1/s³.
    pub ki: Vec<f64>,
    /// Bound on each `|∫e|` (unit·s).
    pub integral_limit: Vec<f64>,
}

impl PidParams {
    /// The same gains on `n` coordinates, unbounded integral.
    pub fn uniform(n: usize, kp: f64, kd: f64, ki: f64) -> Self {
        Self {
            kp: vec![kp; n],
            kd: vec![kd; n],
            ki: vec![ki; n],
            integral_limit: vec![f64::INFINITY; n],
        }
    }
    /// Number of coordinates.
    pub fn len(&self) -> usize {
        self.kp.len()
    }
    /// Whether there are no coordinates.
    pub fn is_empty(&self) -> bool {
        self.kp.is_empty()
    }
    /// Checks sizes and signs: `K_p, K_d > 0`, `K_i ≥ 0`, limits > 0.
    pub fn validate(&self) -> Result<(), &'static str> {
        let n = self.kp.len();
        if self.kd.len() != n || self.ki.len() != n || self.integral_limit.len() != n {
            return Err("PID gain vectors have different lengths");
        }
        let pos = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        if !pos(&self.kp) || !pos(&self.kd) {
            return Err("K_p and K_d must be positive and finite");
        }
        if !self.ki.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return Err("K_i must be non-negative and finite");
        }
        if !self.integral_limit.iter().all(|x| *x > 0.0) {
            return Err("integral limits must be positive");
        }
        Ok(())
    }
}

/// Integrator state.
#[derive(Debug, Clone, PartialEq)]
pub struct PidState {
    /// `∫e_p dt`.
    pub integral: Vec<f64>,
}

impl PidState {
    /// Zero state for `n` coordinates.
    pub fn new(n: usize) -> Self {
        Self { integral: vec![0.0; n] }
    }
    /// Clears the integrator.
    pub fn reset(&mut self) {
        self.integral.fill(0.0);
    }
}

/// One tick: integrates `e` over `dt` and writes `ν_p` (E2.35) into `nu_p`.
pub fn step(p: &PidParams, s: &mut PidState, e: &[f64], e_dot: &[f64], qdd_d: &[f64], dt: f64, nu_p: &mut [f64]) {
    for i in 0..p.kp.len() {
        let lim = p.integral_limit[i];
        s.integral[i] = (s.integral[i] + e[i] * dt).clamp(-lim, lim);
        nu_p[i] = qdd_d[i] - p.kp[i] * e[i] - p.kd[i] * e_dot[i] - p.ki[i] * s.integral[i];
    }
}
