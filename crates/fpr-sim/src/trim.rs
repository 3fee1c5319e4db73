//! Static hover trims: rotor speeds (and drone attitudes) that hold a robot still at a
//! given configuration, from fpr-core's models.
//!
//! * Spherical drones (chapter 2): solve the static balance of the decoupled model
//!   `J_pᵀ F = c_t` (E2.24 at rest, `q̇ = 0`), then per drone the thrust `f_z = ‖F_i‖`
//!   and the tilt `φ_i = −atan2(F_y, F_z)`, `θ_i = asin(F_x / f_z)`, `ψ_i = 0`
//!   (E2.31–E2.32); zero moments, rotor speeds by E1.5 ([`allocation::omega_squared`]).
//! * Rigid drones (§3.2): the same planar balance gives each drone's force; the drone's
//!   own joint turns its thrust axis onto it; then Newton iterations (minimum-norm steps)
//!   on the full model's static balance `Jᵀ Q Ω = c(q, 0)` (E3.40 at rest) solve for the
//!   squared rotor speeds `Ω` and the drone-body coordinates together (the rotor moments
//!   balance the drones' weight about their joints, which the planar model leaves out).

use fpr_core::model::{Attachment, Model};
use fpr_core::{Data, allocation, decoupled, full_model, kinematics};
use nalgebra::{DMatrix, DVector, Vector3, Vector4};
use std::fmt;

/// A hover trim.
#[derive(Debug, Clone, PartialEq)]
pub struct Hover {
    /// Configuration (the input, with the drone-body coordinates of rigid drones adjusted).
    pub q: Vec<f64>,
    /// Bryant angles `[φ, θ, ψ]` of the spherical drones (3 each, drone order).
    pub eta: Vec<f64>,
    /// Rotor speeds of each drone, rad/s.
    pub speeds: Vec<[f64; 4]>,
    /// Largest remaining generalized-force imbalance, N or N·m.
    pub residual: f64,
}

/// Why no trim was found.
#[derive(Debug, Clone, PartialEq)]
pub enum TrimError {
    /// Wrong input or a robot the trim does not handle.
    Model(String),
    /// The balance needs negative squared rotor speeds (pulling rotors).
    Infeasible(String),
    /// Newton iterations did not converge (largest imbalance left).
    NotConverged(f64),
}

impl fmt::Display for TrimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Model(m) => write!(f, "hover trim: {m}"),
            Self::Infeasible(m) => write!(f, "hover trim infeasible: {m}"),
            Self::NotConverged(r) => write!(f, "hover trim did not converge (imbalance {r:e})"),
        }
    }
}

impl std::error::Error for TrimError {}

fn speeds_of(name: &str, omega_sq: &Vector4<f64>) -> Result<[f64; 4], TrimError> {
    if omega_sq.iter().any(|&w| w < 0.0) {
        return Err(TrimError::Infeasible(format!(
            "drone {name}: Ω = {:?}",
            omega_sq.as_slice()
        )));
    }
    Ok(core::array::from_fn(|j| omega_sq[j].sqrt()))
}

/// World force of each drone holding the passive architecture still: `J_pᵀ F = c_t` at
/// rest (minimum-norm solution), components outside the model's force axes zero.
fn static_forces(model: &Model, data: &mut Data, q: &[f64]) -> Result<(Vec<Vector3<f64>>, f64), TrimError> {
    let nq = model.nq();
    let ns = 3 * model.n_spherical();
    decoupled::evaluate(model, data, q, &vec![0.0; nq], &vec![0.0; ns], &vec![0.0; ns])
        .map_err(|e| TrimError::Model(e.to_string()))?;
    let jpt = data.j_p.transpose();
    let pinv = jpt
        .clone()
        .pseudo_inverse(1e-12)
        .map_err(|e| TrimError::Model(e.to_string()))?;
    let f = &pinv * &data.c_t;
    let residual = (&jpt * &f - &data.c_t).amax();
    let na = model.force_axes.len();
    let forces = (0..model.n_drones())
        .map(|i| {
            let mut v = Vector3::zeros();
            for (ai, &axis) in model.force_axes.iter().enumerate() {
                v[axis] = f[i * na + ai];
            }
            v
        })
        .collect();
    Ok((forces, residual))
}

/// Hover trim at configuration `q` (see the [module documentation](self)).
pub fn hover(model: &Model, q: &[f64]) -> Result<Hover, TrimError> {
    if q.len() != model.nq() {
        return Err(TrimError::Model(format!(
            "q has length {}, expected {}",
            q.len(),
            model.nq()
        )));
    }
    let ns = model.n_spherical();
    if ns == model.n_drones() {
        hover_spherical(model, q)
    } else if ns == 0 {
        hover_rigid(model, q)
    } else {
        Err(TrimError::Model(
            "robots mixing spherical and rigid drones are not handled".into(),
        ))
    }
}

fn hover_spherical(model: &Model, q: &[f64]) -> Result<Hover, TrimError> {
    let mut data = Data::new(model);
    let (forces, residual) = static_forces(model, &mut data, q)?;
    let mut eta = Vec::new();
    let mut speeds = Vec::new();
    for (d, f) in model.drones.iter().zip(&forces) {
        let fz = f.norm();
        eta.extend_from_slice(&[-f[1].atan2(f[2]), (f[0] / fz).asin(), 0.0]);
        let om = allocation::omega_squared(&d.rotors, fz, &Vector3::zeros());
        speeds.push(speeds_of(&d.name, &om)?);
    }
    Ok(Hover {
        q: q.to_vec(),
        eta,
        speeds,
        residual,
    })
}

/// `Jᵀ Q Ω − c(q, 0)` of the full model.
fn full_residual(model: &Model, data: &mut Data, q: &[f64], omega_sq: &[f64]) -> Result<DVector<f64>, TrimError> {
    let nq = model.nq();
    full_model::evaluate(model, data, q, &vec![0.0; nq]).map_err(|e| TrimError::Model(e.to_string()))?;
    let n = model.n_drones();
    let mut w = DVector::zeros(6 * n);
    for (i, d) in model.drones.iter().enumerate() {
        let om = Vector4::new(
            omega_sq[4 * i],
            omega_sq[4 * i + 1],
            omega_sq[4 * i + 2],
            omega_sq[4 * i + 3],
        );
        w.rows_mut(6 * i, 6).copy_from(&allocation::wrench(&d.rotors, &om));
    }
    Ok(data.j.transpose() * w - &data.c)
}

fn hover_rigid(model: &Model, q: &[f64]) -> Result<Hover, TrimError> {
    let mut data = Data::new(model);
    let (forces, _) = static_forces(model, &mut data, q)?;
    let mut q = q.to_vec();
    // Turn each drone's chain-root joint so that its thrust axis lies along its force.
    for (i, d) in model.drones.iter().enumerate() {
        let Attachment::Rigid { root, .. } = d.attachment else {
            continue;
        };
        let Some(c) = model.bodies[root].coordinate else {
            continue;
        };
        for _ in 0..8 {
            kinematics::forward_kinematics(model, &mut data, &q).map_err(|e| TrimError::Model(e.to_string()))?;
            let Some((r, _)) = full_model::rotor_frame(model, &data, i) else {
                break;
            };
            let z = r.column(2).into_owned();
            let a = data.rotations[root].column(2).into_owned();
            let delta = a.dot(&z.cross(&forces[i])).atan2(z.dot(&forces[i]));
            q[c] += delta;
            if delta.abs() < 1e-15 {
                break;
            }
        }
    }
    // Newton on [Ω; drone-body coordinates] for the full static balance.
    let n = model.n_drones();
    let drone_coords: Vec<usize> = model
        .bodies
        .iter()
        .filter(|b| b.part == fpr_core::description::BodyPart::Drone)
        .filter_map(|b| b.coordinate)
        .collect();
    let mut om: Vec<f64> = Vec::with_capacity(4 * n);
    for (d, f) in model.drones.iter().zip(&forces) {
        om.extend(allocation::omega_squared(&d.rotors, f.norm(), &Vector3::zeros()).iter());
    }
    let scale = om.iter().map(|w| w.abs()).sum::<f64>() / om.len() as f64;
    let nu = 4 * n + drone_coords.len();
    for _ in 0..60 {
        let r = full_residual(model, &mut data, &q, &om)?;
        if r.amax() < 1e-11 {
            break;
        }
        let mut a = DMatrix::zeros(model.nq(), nu);
        // ∂r/∂Ω = Jᵀ blockdiag(Q_i) (exact), columns scaled by the hover Ω.
        for (i, d) in model.drones.iter().enumerate() {
            let jt = data.j.rows(6 * i, 6).transpose();
            let cols = jt * d.rotors.allocation * scale;
            a.columns_mut(4 * i, 4).copy_from(&cols);
        }
        // ∂r/∂q_d by central differences.
        let h = 1e-6;
        for (k, &c) in drone_coords.iter().enumerate() {
            let mut qp = q.clone();
            qp[c] += h;
            let rp = full_residual(model, &mut data, &qp, &om)?;
            qp[c] -= 2.0 * h;
            let rm = full_residual(model, &mut data, &qp, &om)?;
            a.set_column(4 * n + k, &((rp - rm) / (2.0 * h)));
        }
        let step = a.pseudo_inverse(1e-10).map_err(|e| TrimError::Model(e.to_string()))? * (-r);
        for j in 0..4 * n {
            om[j] += step[j] * scale;
        }
        for (k, &c) in drone_coords.iter().enumerate() {
            q[c] += step[4 * n + k];
        }
    }
    let r = full_residual(model, &mut data, &q, &om)?;
    let residual = r.amax();
    if residual > 1e-9 {
        return Err(TrimError::NotConverged(residual));
    }
    let mut speeds = Vec::new();
    for (i, d) in model.drones.iter().enumerate() {
        let o = Vector4::new(om[4 * i], om[4 * i + 1], om[4 * i + 2], om[4 * i + 3]);
        speeds.push(speeds_of(&d.name, &o)?);
    }
    Ok(Hover {
        q,
        eta: Vec::new(),
        speeds,
        residual,
    })
}
