//! Magnitudes the thesis states for the two-drone robot (§3.2.4, §3.2.6), from the robot
//! files' models (issue 14 §3). Each is the thesis's back-of-envelope figure set beside the
//! exact value of our model; a wrong mass, centre of mass, inertia or rotor figure in a
//! file moves the exact value out of the stated agreement.

mod common;
use common::{data, robot};
use fpr_core::full_model;
use std::f64::consts::PI;

/// `[y x z ψ θ φ q2 q3 φ1 (q4)]`: arms in a V below the drones (the "low" mode), drones level.
fn low_hover(n: usize) -> Vec<f64> {
    let mut q = vec![0.0, 0.0, 1.2, 0.0, 0.0, -PI / 3.0, 2.0 * PI / 3.0, -PI / 3.0, PI, 0.0];
    q.truncate(n);
    q
}

/// §3.2.4: the lever-arm term `p` (E3.35) is `m_i ℓ_G φ̇²` (centripetal) and
/// `m_i ℓ_G φ̈` (tangential). The thesis takes `m_i = 1.7 kg`, `ℓ_d = 0.27 m` "close to
/// the prototype's" and finds 1 N at 1.48 rad/s or 2.18 rad/s². With the prototype's own
/// drone 1 (T4.5: mass and centre of mass of body D1, at `ℓ_G` from joint ①) the same 1 N
/// needs within 5 % of those.
#[test]
fn lever_arm_term_of_one_newton_as_in_section_3_2_4() {
    let m = robot("two_drones_prototype");
    let fpr_core::model::Attachment::Rigid { body, .. } = m.drones[0].attachment else {
        panic!("drone 1 of the prototype is rigid on its body");
    };
    let b = &m.bodies[body];
    let mass = b.inertia.mass;
    let l_g = b.inertia.ms.norm() / mass;
    let rate = (1.0 / (mass * l_g)).sqrt();
    let accel = 1.0 / (mass * l_g);
    eprintln!(
        "§3.2.4: drone 1 m = {mass} kg, ℓ_G = {l_g:.4} m: 1 N at {rate:.3} rad/s (thesis 1.48) or {accel:.3} rad/s² (thesis 2.18)"
    );
    assert!((rate / 1.48 - 1.0).abs() < 0.05 && (accel / 2.18 - 1.0).abs() < 0.1);
    // The thesis's own arithmetic with its rounded figures.
    assert!(((1.0f64 / (1.7 * 0.27)).sqrt() - 1.48).abs() < 5e-3 && (1.0f64 / (1.7 * 0.27) - 2.18).abs() < 5e-3);
}

/// §3.2.6: the robot's yaw inertia about the vertical axis through its centre of mass,
/// approximated by two point masses `m_t/2` at the drones (E3.63, `m_t Δy²/4`), "about 1
/// kg·m²" for 4 kg and 1 m. Exact here: the mass matrix's ψ diagonal (the yaw axis passes
/// through the chain's root point at ψ = θ = 0) moved to the centre of mass by Steiner's
/// rule. E3.63 leaves out the drones' own inertias (adding) and puts the arms' mass at
/// the drones (removing: it lies nearer the centre); the exact value must stay within
/// 30 % of it.
/// And the largest yaw moment: `k_d (2 ω_max² − 2 ω_min²)` per drone, 0.80 N·m with our
/// speed limits (the files' headers), against the thesis's "about 1.5 N·m".
#[test]
fn robot_yaw_inertia_and_yaw_authority_as_in_section_3_2_6() {
    for name in ["two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut d = data(&m);
        let q = low_hover(m.nq());
        let qd = vec![0.0; m.nq()];
        full_model::evaluate(&m, &mut d, &q, &qd).unwrap();
        let psi = m.coordinate_index("psi").unwrap();
        let (m_t, g, _) = full_model::center_of_mass(&m, &d);
        // The ψ axis: vertical through the origin of the body ψ turns (V4), at (x, y) = (q_x, q_y).
        let p = d.positions[3];
        let r2 = (g[0] - p[0]).powi(2) + (g[1] - p[1]).powi(2);
        let exact = d.m[(psi, psi)] - m_t * r2;
        let y1 = full_model::drone_center_of_mass(&m, &d, 0)[1];
        let y2 = full_model::drone_center_of_mass(&m, &d, 1)[1];
        let e363 = m_t * (y2 - y1).powi(2) / 4.0;
        let r = &m.drones[0].rotors;
        let (k_d, lo, hi) = (r.params.k_d, r.params.speed_min, r.params.speed_max);
        let yaw_max: f64 = k_d * 2.0 * (hi * hi - lo * lo);
        eprintln!(
            "§3.2.6 {name}: m_t = {m_t:.3} kg, drones {:.3} m apart: yaw inertia at G {exact:.3} kg·m², E3.63 {e363:.3}; largest yaw moment {yaw_max:.3} N·m per drone (thesis ~1.5)",
            (y2 - y1).abs()
        );
        assert!((exact / e363 - 1.0).abs() < 0.3, "{name}: {exact} vs E3.63 {e363}");
        assert!((yaw_max - 0.80).abs() < 0.01, "{name}: largest yaw moment {yaw_max}");
    }
}
