//! Reference trajectories: point-to-point polynomials with boundary conditions on
//! the derivatives `0..=k` at both ends (degree `2k + 1`), chained through waypoints,
//! evaluated with derivatives up to the 5th (flatness needs C⁵, §2.4.1).
//!
//! The thesis uses `k = 4` (degree 9, §4.3.1, T5.2): between waypoints with all end
//! derivatives zero a segment is `p0 + Δ·(126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹)`.
//! Such a chain is C⁴ at the waypoints — its 5th derivative jumps there (by
//! `15120 Δ/T⁵` at a rest-to-rest start); choose `k = 5` (degree 11) for a trajectory
//! that is C⁵ everywhere. Before the first and after the last waypoint the trajectory
//! holds the end value (derivatives zero).

use alloc::vec::Vec;

/// Derivatives `[p, ṗ, p̈, p⁽³⁾, p⁽⁴⁾, p⁽⁵⁾]` at a segment end (unit, unit/s, …);
/// a segment of continuity order `k` uses the first `k + 1`.
pub type Boundary = [f64; 6];

/// Highest continuity order (degree 11).
pub const MAX_CONTINUITY: usize = 5;

/// Why a trajectory was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrajectoryError {
    /// A segment duration is not positive and finite (index of the segment).
    Duration(usize),
    /// A boundary value is not finite (index of the waypoint).
    NonFinite(usize),
    /// Waypoints have different numbers of coordinates (index of the waypoint).
    Dimension(usize),
    /// Continuity order above [`MAX_CONTINUITY`].
    Continuity(usize),
    /// Fewer than one waypoint.
    Empty,
}

impl core::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Duration(i) => write!(f, "segment {i}: waypoint times must strictly increase"),
            Self::NonFinite(i) => write!(f, "waypoint {i}: values must be finite"),
            Self::Dimension(i) => write!(f, "waypoint {i}: wrong number of coordinates"),
            Self::Empty => f.write_str("a trajectory needs at least one waypoint"),
            Self::Continuity(k) => write!(f, "continuity order {k} above {MAX_CONTINUITY}"),
        }
    }
}

impl core::error::Error for TrajectoryError {}

/// One polynomial segment (degree `2k + 1`) of a scalar coordinate on `[t0, t0 + duration]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    t0: f64,
    duration: f64,
    /// Coefficients in the normalised time `τ = (t − t0)/duration`.
    c: [f64; 12],
}

/// `k!/(k−j)!` (0 if `j > k`).
fn falling(k: usize, j: usize) -> f64 {
    if j > k {
        return 0.0;
    }
    ((k - j + 1)..=k).fold(1.0, |a, x| a * x as f64)
}

impl Segment {
    /// The segment from `start` to `end` (derivatives `0..=k` in physical time, `k =
    /// continuity`) lasting `duration` seconds from `t0`; degree `2k + 1`.
    pub fn new(
        t0: f64,
        duration: f64,
        start: &Boundary,
        end: &Boundary,
        continuity: usize,
    ) -> Result<Self, TrajectoryError> {
        let k = continuity;
        if k > MAX_CONTINUITY {
            return Err(TrajectoryError::Continuity(k));
        }
        if !(duration.is_finite() && duration > 0.0 && t0.is_finite()) {
            return Err(TrajectoryError::Duration(0));
        }
        if start[..=k].iter().chain(end[..=k].iter()).any(|x| !x.is_finite()) {
            return Err(TrajectoryError::NonFinite(0));
        }
        let m_ = k + 1; // unknowns on each side
        let mut c = [0.0; 12];
        let mut tp = 1.0;
        let mut scaled_end = [0.0; 6];
        for j in 0..m_ {
            c[j] = start[j] * tp / falling(j, j);
            scaled_end[j] = end[j] * tp;
            tp *= duration;
        }
        // Σ_{i=m..2m−1} c_i i!/(i−j)! = T^j end_j − Σ_{i<m} c_i i!/(i−j)!, j = 0..k.
        let mut m = [[0.0; 7]; 6];
        for j in 0..m_ {
            let mut rhs = scaled_end[j];
            for i in 0..m_ {
                rhs -= c[i] * falling(i, j);
            }
            for i in m_..2 * m_ {
                m[j][i - m_] = falling(i, j);
            }
            m[j][m_] = rhs;
        }
        for col in 0..m_ {
            let mut p = col;
            for r in col + 1..m_ {
                if m[r][col].abs() > m[p][col].abs() {
                    p = r;
                }
            }
            m.swap(col, p);
            for r in 0..m_ {
                if r != col {
                    let f = m[r][col] / m[col][col];
                    for j in col..=m_ {
                        m[r][j] -= f * m[col][j];
                    }
                }
            }
        }
        for i in 0..m_ {
            c[m_ + i] = m[i][m_] / m[i][i];
        }
        Ok(Self { t0, duration, c })
    }

    /// Start time, s.
    pub fn t0(&self) -> f64 {
        self.t0
    }
    /// End time, s.
    pub fn t1(&self) -> f64 {
        self.t0 + self.duration
    }

    /// `[p, ṗ, p̈, p⁽³⁾, p⁽⁴⁾, p⁽⁵⁾]` at time `t` (clamped to the segment).
    pub fn eval(&self, t: f64) -> [f64; 6] {
        let tau = ((t - self.t0) / self.duration).clamp(0.0, 1.0);
        let mut out = [0.0; 6];
        let mut scale = 1.0;
        for (j, o) in out.iter_mut().enumerate() {
            // Horner on the j-th derivative polynomial.
            let mut acc = 0.0;
            for k in (j..12).rev() {
                acc = acc * tau + self.c[k] * falling(k, j);
            }
            *o = acc / scale;
            scale *= self.duration;
        }
        out
    }
}

/// A waypoint: time and, per coordinate, derivatives 0..=5 (zeros for a stop).
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoint {
    /// Time, s.
    pub t: f64,
    /// One [`Boundary`] per coordinate.
    pub values: Vec<Boundary>,
}

/// A multi-coordinate trajectory through waypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    n: usize,
    times: Vec<f64>,
    /// `segments[s * n + i]`: segment `s` of coordinate `i`.
    segments: Vec<Segment>,
    first: Vec<f64>,
    last: Vec<f64>,
}

impl Trajectory {
    /// Chains segments of continuity order `continuity` (4: the thesis's degree 9)
    /// through `waypoints` (times strictly increasing).
    pub fn new(waypoints: &[Waypoint], continuity: usize) -> Result<Self, TrajectoryError> {
        let Some(w0) = waypoints.first() else {
            return Err(TrajectoryError::Empty);
        };
        let n = w0.values.len();
        for (i, w) in waypoints.iter().enumerate() {
            if w.values.len() != n {
                return Err(TrajectoryError::Dimension(i));
            }
            if !w.t.is_finite() || w.values.iter().flatten().any(|x| !x.is_finite()) {
                return Err(TrajectoryError::NonFinite(i));
            }
        }
        let mut segments = Vec::with_capacity(n * waypoints.len().saturating_sub(1));
        let mut times = Vec::with_capacity(waypoints.len());
        times.push(w0.t);
        for (s, pair) in waypoints.windows(2).enumerate() {
            let d = pair[1].t - pair[0].t;
            if d.is_nan() || d <= 0.0 {
                return Err(TrajectoryError::Duration(s));
            }
            for i in 0..n {
                segments.push(
                    Segment::new(pair[0].t, d, &pair[0].values[i], &pair[1].values[i], continuity).map_err(
                        |e| match e {
                            TrajectoryError::Continuity(k) => TrajectoryError::Continuity(k),
                            _ => TrajectoryError::Duration(s),
                        },
                    )?,
                );
            }
            times.push(pair[1].t);
        }
        let last_w = &waypoints[waypoints.len() - 1];
        Ok(Self {
            n,
            times,
            segments,
            first: w0.values.iter().map(|b| b[0]).collect(),
            last: last_w.values.iter().map(|b| b[0]).collect(),
        })
    }

    /// Number of coordinates.
    pub fn dim(&self) -> usize {
        self.n
    }
    /// Start and end times, s.
    pub fn span(&self) -> (f64, f64) {
        (self.times[0], self.times[self.times.len() - 1])
    }

    /// Writes derivatives 0..=5 of every coordinate at `t` into `out[i] = [p, ṗ, …, p⁽⁵⁾]`
    /// (`out.len()` must be `dim()`; extra entries are left untouched). No allocation.
    pub fn eval(&self, t: f64, out: &mut [[f64; 6]]) {
        let (t0, t1) = self.span();
        let n = self.n.min(out.len());
        if self.segments.is_empty() || t <= t0 || t >= t1 || t.is_nan() {
            let v = if t >= t1 { &self.last } else { &self.first };
            for i in 0..n {
                out[i] = [v[i], 0.0, 0.0, 0.0, 0.0, 0.0];
            }
            return;
        }
        // Segment index: last time ≤ t (binary search on the waypoint times).
        let s = match self.times.binary_search_by(|x| x.total_cmp(&t)) {
            Ok(k) => k.min(self.times.len() - 2),
            Err(k) => k - 1,
        };
        for i in 0..n {
            out[i] = self.segments[s * self.n + i].eval(t);
        }
    }
}
