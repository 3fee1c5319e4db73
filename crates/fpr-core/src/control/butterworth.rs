//! Digital Butterworth low-pass filters of any order (1..=8) and cut-off, designed in
//! code from `(order, f_c, dt)` — no coefficient tables — that also output the
//! filtered signal's first and second derivatives (§2.4.4: the inner loop
//! differentiates its reference twice).
//!
//! Design: the analog Butterworth prototype `H(s) = ω_a^N / B_N(s/ω_a)` (poles on the
//! circle of radius `ω_a`, `B_N` the normalised Butterworth polynomial computed from
//! its poles) in controllable canonical form, whose states are `y, ẏ, …, y^(N−1)`,
//! discretised by the trapezoidal (Tustin) rule with frequency pre-warping
//! `ω_a = (2/dt)·tan(π f_c dt)`. Consequences, all checked by tests:
//! * the discrete transfer function is exactly the bilinear-transform Butterworth:
//!   `|H(e^{jωdt})|² = 1 / (1 + (tan(ω dt/2) / tan(π f_c dt))^{2N})`, −3 dB at `f_c`;
//! * the derivative outputs are consistent with the output: `y[k+1] − y[k] =
//!   dt·(ẏ[k] + ẏ[k+1])/2` exactly (states `ẏ`, `ÿ` for `N ≥ 2`, `N ≥ 3`; for lower
//!   orders the highest derivatives come from the state equation and, for `N = 1`,
//!   `ÿ` uses a backward difference of the input — prefer `N ≥ 3`);
//! * unit DC gain; the first sample initialises the filter at rest on it (no start-up
//!   transient).

use crate::fmath::{abs, cos, sin, tan};

/// Highest supported order.
pub const MAX_ORDER: usize = 8;

/// Why a filter design was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FilterError {
    /// Order outside `1..=MAX_ORDER`.
    Order(usize),
    /// Cut-off not in `(0, Nyquist)` or not finite, Hz.
    Cutoff(f64),
    /// Sample time not positive and finite, s.
    SampleTime(f64),
}

impl core::fmt::Display for FilterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Order(n) => write!(f, "filter order {n} is outside 1..={MAX_ORDER}"),
            Self::Cutoff(c) => write!(f, "cut-off {c} Hz must be positive and below the Nyquist frequency"),
            Self::SampleTime(t) => write!(f, "sample time {t} s must be positive and finite"),
        }
    }
}

impl core::error::Error for FilterError {}

/// A designed filter (constants). One design can drive many channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth {
    order: usize,
    cutoff_hz: f64,
    dt: f64,
    /// `Φ = (I − A dt/2)⁻¹ (I + A dt/2)`.
    phi: [[f64; MAX_ORDER]; MAX_ORDER],
    /// `Γ = (I − A dt/2)⁻¹ B dt/2`, applied to `u[k] + u[k+1]`.
    gamma: [f64; MAX_ORDER],
    /// Last row of `A` (`y^(N) = Σ a_k y^(k) + b u`) and `b = ω_a^N`.
    a_last: [f64; MAX_ORDER],
    b: f64,
}

/// State of one filtered channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FilterState {
    x: [f64; MAX_ORDER],
    u_prev: f64,
    started: bool,
}

impl FilterState {
    /// Forgets the history: the next sample re-initialises the filter at rest.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// Filtered value and its derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Filtered {
    /// `y`, unit of the input.
    pub value: f64,
    /// `ẏ`, unit/s.
    pub rate: f64,
    /// `ÿ`, unit/s².
    pub accel: f64,
}

/// Coefficients `c_0..c_{N−1}` of the monic normalised Butterworth polynomial
/// `B_N(s) = s^N + c_{N−1} s^{N−1} + … + c_0` from its poles `e^{jπ(2k+N−1)/(2N)}`.
pub fn butterworth_polynomial(order: usize) -> [f64; MAX_ORDER + 1] {
    // Multiply (s − p_k) in complex arithmetic; coefficients come out real.
    let mut re = [0.0; MAX_ORDER + 1];
    let mut im = [0.0; MAX_ORDER + 1];
    re[0] = 1.0; // polynomial "1", coefficient of s^0
    for k in 1..=order {
        let ang = core::f64::consts::PI * (2 * k + order - 1) as f64 / (2 * order) as f64;
        let (pr, pi) = (cos(ang), sin(ang));
        // new = old·s − p·old
        let mut nr = [0.0; MAX_ORDER + 1];
        let mut ni = [0.0; MAX_ORDER + 1];
        for d in 0..k {
            nr[d + 1] += re[d];
            ni[d + 1] += im[d];
            nr[d] -= pr * re[d] - pi * im[d];
            ni[d] -= pr * im[d] + pi * re[d];
        }
        re = nr;
        im = ni;
    }
    re
}

impl Butterworth {
    /// Designs an `order`-th order low-pass with −3 dB at `cutoff_hz` for sample time `dt` (s).
    pub fn new(order: usize, cutoff_hz: f64, dt: f64) -> Result<Self, FilterError> {
        if order == 0 || order > MAX_ORDER {
            return Err(FilterError::Order(order));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FilterError::SampleTime(dt));
        }
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz * dt < 0.5) {
            return Err(FilterError::Cutoff(cutoff_hz));
        }
        let n = order;
        let wa = 2.0 / dt * tan(core::f64::consts::PI * cutoff_hz * dt);
        let c = butterworth_polynomial(n);
        // A (controllable canonical, states y^(0..N−1)): shift rows, last row −c_k ω^{N−k}.
        let mut a = [[0.0; MAX_ORDER]; MAX_ORDER];
        for i in 0..n - 1 {
            a[i][i + 1] = 1.0;
        }
        let mut a_last = [0.0; MAX_ORDER];
        let mut wpow = [1.0; MAX_ORDER + 1];
        for k in 1..=n {
            wpow[k] = wpow[k - 1] * wa;
        }
        for k in 0..n {
            a_last[k] = -c[k] * wpow[n - k];
            a[n - 1][k] = a_last[k];
        }
        let b = wpow[n];
        // M = I − A dt/2, P = I + A dt/2; Φ = M⁻¹P, Γ = M⁻¹ B dt/2 (Gauss–Jordan, pivoting).
        let h = dt / 2.0;
        let mut m = [[0.0; 2 * MAX_ORDER + 1]; MAX_ORDER];
        for i in 0..n {
            for j in 0..n {
                let id = if i == j { 1.0 } else { 0.0 };
                m[i][j] = id - a[i][j] * h;
                m[i][n + j] = id + a[i][j] * h;
            }
            m[i][2 * n] = if i == n - 1 { b * h } else { 0.0 };
        }
        for col in 0..n {
            let mut p = col;
            for r in col + 1..n {
                if abs(m[r][col]) > abs(m[p][col]) {
                    p = r;
                }
            }
            m.swap(col, p);
            let piv = m[col][col];
            for j in 0..=2 * n {
                m[col][j] /= piv;
            }
            for r in 0..n {
                if r != col {
                    let f = m[r][col];
                    if f != 0.0 {
                        for j in 0..=2 * n {
                            m[r][j] -= f * m[col][j];
                        }
                    }
                }
            }
        }
        let mut phi = [[0.0; MAX_ORDER]; MAX_ORDER];
        let mut gamma = [0.0; MAX_ORDER];
        for i in 0..n {
            for j in 0..n {
                phi[i][j] = m[i][n + j];
            }
            gamma[i] = m[i][2 * n];
        }
        Ok(Self {
            order,
            cutoff_hz,
            dt,
            phi,
            gamma,
            a_last,
            b,
        })
    }

    /// Order `N`.
    pub fn order(&self) -> usize {
        self.order
    }
    /// Cut-off frequency, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }
    /// Sample time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Zero-phase (forward, then backward on the reversed output) filtering of `L`
    /// channels of equal length in place, each starting at rest on its first sample as
    /// [`Self::step`] does: every output is bitwise the `value` that `step` run forward
    /// then backward gives (the same operations in the same order), the channels
    /// interleaved so that their recurrences overlap and the order a compile-time
    /// constant. Channels of unequal length: refused (`false`, nothing done). No allocation.
    pub fn filtfilt_lanes<const L: usize>(&self, x: &mut [&mut [f64]; L]) -> bool {
        if L == 0 {
            return true;
        }
        let len = x[0].len();
        if x.iter().any(|c| c.len() != len) {
            return false;
        }
        match self.order {
            1 => self.pass_lanes::<1, L>(x),
            2 => self.pass_lanes::<2, L>(x),
            3 => self.pass_lanes::<3, L>(x),
            4 => self.pass_lanes::<4, L>(x),
            5 => self.pass_lanes::<5, L>(x),
            6 => self.pass_lanes::<6, L>(x),
            7 => self.pass_lanes::<7, L>(x),
            _ => self.pass_lanes::<MAX_ORDER, L>(x),
        }
        true
    }

    /// Both passes of [`Self::filtfilt_lanes`] for order `N` (`N == self.order`).
    fn pass_lanes<const N: usize, const L: usize>(&self, x: &mut [&mut [f64]; L]) {
        let len = x[0].len();
        if len == 0 {
            return;
        }
        let mut phi = [[0.0; N]; N];
        let mut gamma = [0.0; N];
        for i in 0..N {
            gamma[i] = self.gamma[i];
            phi[i].copy_from_slice(&self.phi[i][..N]);
        }
        for backward in [false, true] {
            let at = |k: usize| if backward { len - 1 - k } else { k };
            // State `st[j][l]` (state j of channel l: the channels side by side, so that
            // the same operation on every channel is one vector instruction).
            // First sample: the state at rest on it (as `step`), output = input.
            let mut st = [[0.0; L]; N];
            let mut u_prev = [0.0; L];
            for l in 0..L {
                let u = x[l][at(0)];
                st[0][l] = u;
                u_prev[l] = u;
            }
            for k in 1..len {
                let idx = at(k);
                let mut uu = [0.0; L];
                let mut u = [0.0; L];
                for l in 0..L {
                    u[l] = x[l][idx];
                    uu[l] = u_prev[l] + u[l];
                }
                let mut next = [[0.0; L]; N];
                for i in 0..N {
                    let mut acc = [0.0; L];
                    for l in 0..L {
                        acc[l] = gamma[i] * uu[l];
                    }
                    for j in 0..N {
                        for l in 0..L {
                            acc[l] += phi[i][j] * st[j][l];
                        }
                    }
                    next[i] = acc;
                }
                st = next;
                u_prev = u;
                for l in 0..L {
                    x[l][idx] = st[0][l];
                }
            }
        }
    }

    /// Filters one sample `u` (taken `dt` after the previous one). No allocation.
    pub fn step(&self, s: &mut FilterState, u: f64) -> Filtered {
        let n = self.order;
        if !s.started {
            s.x = [0.0; MAX_ORDER];
            s.x[0] = u;
            s.u_prev = u;
            s.started = true;
        } else {
            let mut x = [0.0; MAX_ORDER];
            let uu = s.u_prev + u;
            for i in 0..n {
                let mut acc = self.gamma[i] * uu;
                for j in 0..n {
                    acc += self.phi[i][j] * s.x[j];
                }
                x[i] = acc;
            }
            s.x = x;
        }
        let du = (u - s.u_prev) / self.dt;
        s.u_prev = u;
        // y^(N) from the state equation.
        let mut top = self.b * u;
        for k in 0..n {
            top += self.a_last[k] * s.x[k];
        }
        let (rate, accel) = match n {
            1 => (top, self.a_last[0] * top + self.b * du),
            2 => (s.x[1], top),
            _ => (s.x[1], s.x[2]),
        };
        Filtered {
            value: s.x[0],
            rate,
            accel,
        }
    }
}

/// A bank of identical filters for a vector signal of up to `C` channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterBank<const C: usize> {
    /// Per-channel states.
    pub states: [FilterState; C],
}

impl<const C: usize> Default for FilterBank<C> {
    fn default() -> Self {
        Self {
            states: [FilterState::default(); C],
        }
    }
}

impl<const C: usize> FilterBank<C> {
    /// Resets every channel.
    pub fn reset(&mut self) {
        for s in &mut self.states {
            s.reset();
        }
    }
}
