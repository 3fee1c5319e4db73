//! Base parameters by the numerical method of Gautier (1990): stack the regressor at
//! many random states, find its independent columns with a rank-revealing Householder
//! QR with column pivoting, and express the dependent columns through them:
//! `W P = Q [R₁ R₂]`, `β = R₁⁻¹ R₂`, so `W χ = W_b χ_b` with
//! `χ_b = χ_indep + β χ_dep` for every `χ`.
//!
//! Written by hand rather than with nalgebra's `ColPivQR`: nalgebra 0.35 pivots on the
//! column holding the largest *entry* of the trailing block (`icamax_full`), not on the
//! largest remaining column *norm* (Businger–Golub), so its `R` diagonal does not reveal
//! the rank reliably; and we need the choice of the independent columns to follow a
//! priority order (see [`Pivoting::Ordered`]).
//!
//! Rank decision: a column is independent if its residual, orthogonal to the columns
//! already chosen, is above `tolerance` times its own norm. Columns of norm below
//! `tolerance` × the largest column norm are *not identifiable* (no effect on the
//! dynamics). With random states structural dependencies leave residuals ~1e-14 and
//! independent columns ≳ 1e-3; the report keeps the smallest accepted and the largest
//! rejected relative residuals so that the margin is visible.

use crate::fmath::sqrt;
use alloc::format;
use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};

/// How the next independent column is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pivoting {
    /// The first column, in the given column order, whose relative residual exceeds the
    /// tolerance. With the tree's bodies parents first and Khalil's parameter order
    /// within a body, the dependent (eliminated) parameters are those of Khalil's
    /// grouping rules (e.g. `YY_j`, `MZ_j`, `M_j` for a revolute joint `j`).
    Ordered,
    /// The column of largest residual norm (Businger–Golub).
    Norm,
}

/// Why the base parameters could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaseParametersError {
    /// Entry `(row, col)` of the stacked regressor is not finite.
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The tolerance is not in `(0, 1)`.
    Tolerance(f64),
    /// Fewer rows than columns: stack more samples.
    TooFewRows {
        /// Rows given.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// Every column is zero.
    ZeroRegressor,
}

impl core::fmt::Display for BaseParametersError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite { row, col } => write!(f, "regressor entry ({row}, {col}) is not finite"),
            Self::Tolerance(t) => write!(f, "tolerance {t} must be in (0, 1)"),
            Self::TooFewRows { rows, cols } => {
                write!(f, "{rows} rows for {cols} columns: stack more samples")
            }
            Self::ZeroRegressor => f.write_str("every column of the regressor is zero"),
        }
    }
}

impl core::error::Error for BaseParametersError {}

/// How one standard parameter enters the base parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum Identifiability {
    /// Identifiable alone: it is base parameter `base` and nothing is grouped with it.
    Alone {
        /// Index of the base parameter.
        base: usize,
    },
    /// Identifiable only in groups: it appears in base parameters `groups` (with its
    /// coefficient in each: 1 if it is the group's leading parameter).
    Grouped {
        /// `(base index, coefficient)`.
        groups: Vec<(usize, f64)>,
    },
    /// No effect on the dynamics (zero column): not identifiable.
    Unidentifiable,
}

/// The result: which columns are independent, and the grouping coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParameters {
    /// Number of standard parameters (columns of the regressor).
    pub n_standard: usize,
    /// Independent columns (the base parameters' leading standard parameters), in the
    /// order of the base vector.
    pub independent: Vec<usize>,
    /// Dependent, non-zero columns, in the order of the columns of `beta`.
    pub dependent: Vec<usize>,
    /// Zero columns (not identifiable).
    pub zero: Vec<usize>,
    /// `β` (`n_b × n_dep`): `χ_b = χ_indep + β χ_dep`. Entries below `1e-10` in
    /// magnitude (relative to the largest) are set to zero.
    pub beta: DMatrix<f64>,
    /// Relative residual of each independent column when it was chosen.
    pub accepted_residual: Vec<f64>,
    /// Largest relative residual among the dependent columns (≤ tolerance).
    pub max_rejected_residual: f64,
}

/// Rank-revealing QR of the stacked regressor `w` (`rows × n`, e.g. from
/// [`super::robot::RobotRegressor::stack_random`]); see the module documentation.
/// [`Pivoting::Ordered`] takes the columns' own order as the priority (reorder the
/// columns of `w` to change it). `tolerance`: relative residual below which a column is
/// dependent (`1e-8` is a safe choice with random states). Allocates (an analysis done
/// once per robot, not per sample).
pub fn base_parameters(
    w: &DMatrix<f64>,
    pivoting: Pivoting,
    tolerance: f64,
) -> Result<BaseParameters, BaseParametersError> {
    if !(tolerance > 0.0 && tolerance < 1.0) {
        return Err(BaseParametersError::Tolerance(tolerance));
    }
    let (m, n) = w.shape();
    for c in 0..n {
        for r in 0..m {
            if !w[(r, c)].is_finite() {
                return Err(BaseParametersError::NonFinite { row: r, col: c });
            }
        }
    }
    if m < n {
        return Err(BaseParametersError::TooFewRows { rows: m, cols: n });
    }
    let norm0: Vec<f64> = (0..n).map(|c| w.column(c).norm()).collect();
    let max_norm = norm0.iter().cloned().fold(0.0, f64::max);
    if max_norm == 0.0 {
        return Err(BaseParametersError::ZeroRegressor);
    }
    let zero: Vec<usize> = (0..n).filter(|&c| norm0[c] <= tolerance * max_norm).collect();
    // Work on the non-zero columns; `pos[i]` = original column at position i.
    let mut pos: Vec<usize> = (0..n).filter(|c| !zero.contains(c)).collect();
    let nz = pos.len();
    let mut a = DMatrix::zeros(m, nz);
    for (i, &c) in pos.iter().enumerate() {
        a.set_column(i, &w.column(c));
    }
    let mut rank = 0;
    let mut accepted_residual = Vec::new();
    let mut hv = DVector::zeros(m);
    while rank < nz.min(m) {
        // Residual norms of the remaining columns below row `rank`.
        let mut pick: Option<(usize, f64)> = None;
        for p in rank..nz {
            let res = a.view((rank, p), (m - rank, 1)).norm();
            let rel = res / norm0[pos[p]];
            if rel <= tolerance {
                continue;
            }
            match pivoting {
                Pivoting::Ordered => {
                    if pick.is_none_or(|(q, _)| pos[p] < pos[q]) {
                        pick = Some((p, rel));
                    }
                }
                Pivoting::Norm => {
                    let better = pick.is_none_or(|(q, _)| res > a.view((rank, q), (m - rank, 1)).norm());
                    if better {
                        pick = Some((p, rel));
                    }
                }
            }
        }
        let Some((p, rel)) = pick else { break };
        a.swap_columns(rank, p);
        pos.swap(rank, p);
        accepted_residual.push(rel);
        householder_step(&mut a, rank, &mut hv);
        rank += 1;
    }
    // β = R₁⁻¹ R₂ by back substitution.
    let ndep = nz - rank;
    let mut beta = DMatrix::zeros(rank, ndep);
    let mut max_rejected: f64 = 0.0;
    for d in 0..ndep {
        let c = rank + d;
        let res = if rank < m {
            a.view((rank, c), (m - rank, 1)).norm()
        } else {
            0.0
        };
        max_rejected = max_rejected.max(res / norm0[pos[c]]);
        for i in (0..rank).rev() {
            let mut s = a[(i, c)];
            for j in (i + 1)..rank {
                s -= a[(i, j)] * beta[(j, d)];
            }
            beta[(i, d)] = s / a[(i, i)];
        }
    }
    let bmax = beta.iter().fold(0.0f64, |x, v| x.max(v.abs()));
    for v in beta.iter_mut() {
        if v.abs() <= 1e-10 * bmax.max(1.0) {
            *v = 0.0;
        }
    }
    // Order the base parameters by their original column index (a stable report).
    let mut idx: Vec<usize> = (0..rank).collect();
    idx.sort_by_key(|&i| pos[i]);
    let independent: Vec<usize> = idx.iter().map(|&i| pos[i]).collect();
    let mut beta_sorted = DMatrix::zeros(rank, ndep);
    for (new, &old) in idx.iter().enumerate() {
        beta_sorted.set_row(new, &beta.row(old));
    }
    let accepted_sorted: Vec<f64> = idx.iter().map(|&i| accepted_residual[i]).collect();
    Ok(BaseParameters {
        n_standard: n,
        independent,
        dependent: pos[rank..].to_vec(),
        zero,
        beta: beta_sorted,
        accepted_residual: accepted_sorted,
        max_rejected_residual: max_rejected,
    })
}

/// One Householder reflection zeroing column `k` of `a` below row `k` (rows `k..`,
/// columns `k..`). `hv`: scratch of length `rows`.
pub(crate) fn householder_step(a: &mut DMatrix<f64>, k: usize, hv: &mut DVector<f64>) {
    let (m, n) = a.shape();
    let mut norm2 = 0.0;
    for i in k..m {
        norm2 += a[(i, k)] * a[(i, k)];
    }
    let norm = sqrt(norm2);
    if norm == 0.0 {
        return;
    }
    let alpha = if a[(k, k)] > 0.0 { -norm } else { norm };
    for i in k..m {
        hv[i] = a[(i, k)];
    }
    hv[k] -= alpha;
    let vnorm2 = norm2 - a[(k, k)] * a[(k, k)] + hv[k] * hv[k];
    if vnorm2 == 0.0 {
        return;
    }
    for c in k..n {
        let mut dot = 0.0;
        for i in k..m {
            dot += hv[i] * a[(i, c)];
        }
        let f = 2.0 * dot / vnorm2;
        for i in k..m {
            a[(i, c)] -= f * hv[i];
        }
    }
    for i in (k + 1)..m {
        a[(i, k)] = 0.0;
    }
    a[(k, k)] = alpha;
}

impl BaseParameters {
    /// Number of base parameters `n_b` (the rank).
    pub fn n_base(&self) -> usize {
        self.independent.len()
    }

    /// `χ_b = χ_indep + β χ_dep` from a standard vector `chi` (length [`Self::n_standard`]).
    /// Returns `None` if the length is wrong.
    pub fn base_values(&self, chi: &DVector<f64>) -> Option<DVector<f64>> {
        if chi.len() != self.n_standard {
            return None;
        }
        let mut b = DVector::zeros(self.n_base());
        for (i, &c) in self.independent.iter().enumerate() {
            let mut v = chi[c];
            for (d, &dc) in self.dependent.iter().enumerate() {
                v += self.beta[(i, d)] * chi[dc];
            }
            b[i] = v;
        }
        Some(b)
    }

    /// Copies the independent columns of `w` (`rows × n_standard`) into `out`
    /// (`rows × n_b`): the base regressor `W_b`. Returns `false` on a size mismatch.
    pub fn base_regressor_into(&self, w: &DMatrix<f64>, out: &mut DMatrix<f64>) -> bool {
        if w.ncols() != self.n_standard || out.shape() != (w.nrows(), self.n_base()) {
            return false;
        }
        for (i, &c) in self.independent.iter().enumerate() {
            out.set_column(i, &w.column(c));
        }
        true
    }

    /// How each standard parameter is identifiable (indexed like the columns).
    pub fn classify(&self) -> Vec<Identifiability> {
        let mut out = vec![Identifiability::Unidentifiable; self.n_standard];
        for (i, &c) in self.independent.iter().enumerate() {
            let alone = (0..self.dependent.len()).all(|d| self.beta[(i, d)] == 0.0);
            out[c] = if alone {
                Identifiability::Alone { base: i }
            } else {
                Identifiability::Grouped { groups: vec![(i, 1.0)] }
            };
        }
        for (d, &c) in self.dependent.iter().enumerate() {
            let groups: Vec<(usize, f64)> = (0..self.n_base())
                .filter(|&i| self.beta[(i, d)] != 0.0)
                .map(|i| (i, self.beta[(i, d)]))
                .collect();
            out[c] = if groups.is_empty() {
                Identifiability::Unidentifiable
            } else {
                Identifiability::Grouped { groups }
            };
        }
        out
    }

    /// Base parameter `i` written as a linear combination of standard parameters,
    /// e.g. `B2.XX - 1.000000*B2.YY`, with `names` the names of the columns (`?` for a
    /// missing name). `None` if `i ≥ n_b`.
    pub fn expression(&self, i: usize, names: &[String]) -> Option<String> {
        let lead = *self.independent.get(i)?;
        let mut s = names.get(lead).cloned().unwrap_or_else(|| String::from("?"));
        for (d, &c) in self.dependent.iter().enumerate() {
            let b = self.beta[(i, d)];
            if b != 0.0 {
                let sign = if b < 0.0 { '-' } else { '+' };
                s.push_str(&format!(
                    " {sign} {:.6}*{}",
                    b.abs(),
                    names.get(c).map_or("?", |x| x.as_str())
                ));
            }
        }
        Some(s)
    }

    /// Counts `(standard, base, grouped, unidentifiable)`: `grouped` is the number of
    /// standard parameters identifiable only in a group (leaders included).
    pub fn counts(&self) -> (usize, usize, usize, usize) {
        let cl = self.classify();
        let grouped = cl
            .iter()
            .filter(|c| matches!(c, Identifiability::Grouped { .. }))
            .count();
        let un = cl
            .iter()
            .filter(|c| matches!(c, Identifiability::Unidentifiable))
            .count();
        (self.n_standard, self.n_base(), grouped, un)
    }

    /// A plain-text report: one line per standard parameter (`names`, indexed like the
    /// columns) saying whether it is identifiable alone, only in groups (listing the
    /// groups as linear combinations) or not at all, then the counts.
    pub fn report(&self, names: &[String]) -> String {
        let name = |c: usize| names.get(c).map_or("?", |x| x.as_str());
        let mut out = String::new();
        for (c, id) in self.classify().iter().enumerate() {
            let line = match id {
                Identifiability::Alone { .. } => format!("{}: identifiable alone\n", name(c)),
                Identifiability::Unidentifiable => format!("{}: not identifiable (no effect)\n", name(c)),
                Identifiability::Grouped { groups } => {
                    let mut l = format!("{}: identifiable only in", name(c));
                    for (k, (i, _)) in groups.iter().enumerate() {
                        let sep = if k == 0 { " " } else { "; " };
                        l.push_str(sep);
                        l.push_str(&self.expression(*i, names).unwrap_or_default());
                    }
                    l.push('\n');
                    l
                }
            };
            out.push_str(&line);
        }
        let (ns, nb, ng, nu) = self.counts();
        out.push_str(&format!(
            "{ns} standard parameters, {nb} base parameters, {ng} identifiable only in groups, {nu} not identifiable\n"
        ));
        out
    }
}
