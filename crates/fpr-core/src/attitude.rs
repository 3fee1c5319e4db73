//! Attitude dynamics of drones attached at their centre of mass (E2.18–E2.22):
//! `Σ_i T_i η̈_i + Σ_i Ṫ_i η̇_i + T_i η̇_i × Σ_i T_i η̇_i = ⁱm_i`, stacked as
//! `M_a q̈_a + c_a = m` with `M_a = blockdiag(Σ_i T_i)` (not symmetric: it maps
//! angle accelerations to body-frame moments, as in the thesis).
//!
//! Angles are Bryant angles `η_i = [φ_i, θ_i, ψ_i]`, `R_i = R_x(φ)R_y(θ)R_z(ψ)`;
//! `T_i` is E2.20, body angular velocity `ⁱω_i = T_i η̇_i`.

use crate::data::Data;
use crate::error::{DimensionError, check_len};
use crate::model::{Attachment, Model};
use crate::rotation::{bryant_t, bryant_t_dot};
use nalgebra::Vector3;

/// `M_a`, `c_a` of the spherical drones into `data.m_a`, `data.c_a`.
/// `eta`, `eta_dot`: 3 Bryant angles (rad) and rates (rad/s) per spherical drone.
pub fn attitude_dynamics(model: &Model, data: &mut Data, eta: &[f64], eta_dot: &[f64]) -> Result<(), DimensionError> {
    let ns = model.n_spherical();
    check_len("eta", 3 * ns, eta.len())?;
    check_len("eta_dot", 3 * ns, eta_dot.len())?;
    let mut s = 0;
    for d in &model.drones {
        let Attachment::Spherical { inertia } = &d.attachment else {
            continue;
        };
        let e = Vector3::new(eta[3 * s], eta[3 * s + 1], eta[3 * s + 2]);
        let ed = Vector3::new(eta_dot[3 * s], eta_dot[3 * s + 1], eta_dot[3 * s + 2]);
        let t = bryant_t(&e);
        let td = bryant_t_dot(&e, &ed);
        let m = inertia * t;
        let w = t * ed;
        let c = inertia * (td * ed) + w.cross(&(inertia * w));
        for i in 0..3 {
            for j in 0..3 {
                data.m_a[(3 * s + i, 3 * s + j)] = m[(i, j)];
            }
            data.c_a[3 * s + i] = c[i];
        }
        s += 1;
    }
    Ok(())
}
