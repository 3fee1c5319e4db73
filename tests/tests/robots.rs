//! Every robot file shipped in `robots/` loads, validates and yields a usable model:
//! a symmetric positive-definite `M_t`, a full-rank `J_p` at its reference pose, and
//! a hover solution whose resultant equals the robot's weight.

use fpr_core::model::{Attachment, InertiaSet};
use fpr_core::{Data, decoupled, full_model, parse};

#[test]
fn every_shipped_robot_loads_and_hovers() {
    let dir = fpr_tests::robot_path("");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        n += 1;
        let (m, _) = parse::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut d = Data::new(&m);
        // Reference pose: 1 m up, legs/arms bent (q2 = 1 rad for the two-drone robots).
        let mut q = vec![0.0; m.nq()];
        for (k, c) in m.coordinates.iter().enumerate() {
            q[k] = match c.as_str() {
                "z" => 1.0,
                "q1" | "q3" if m.n_spherical() == 3 => -0.5,
                "q2" if m.n_spherical() == 3 => -0.5,
                "q2" => 1.0,
                "q3" => -1.0,
                _ => 0.0,
            };
        }
        let ns = 3 * m.n_spherical();
        decoupled::evaluate(&m, &mut d, &q, &vec![0.0; m.nq()], &vec![0.0; ns], &vec![0.0; ns]).unwrap();
        let ev = d.m_t.clone().symmetric_eigen().eigenvalues;
        assert!(ev.min() > 0.0, "{}: M_t not positive definite", path.display());
        let sv = d.j_p.clone().svd(false, false).singular_values;
        assert!(
            sv.min() > 1e-3 * sv.max(),
            "{}: J_p singular at the reference pose",
            path.display()
        );
        // Forces at the joints holding the robot still: resultant = weight (vertical rows).
        let f = d.j_p.transpose().pseudo_inverse(1e-12).unwrap() * &d.c_t;
        let na = m.force_axes.len();
        let zrow = m.force_axes.iter().position(|&a| a == 2).unwrap();
        let fz: f64 = (0..m.n_drones()).map(|i| f[i * na + zrow]).sum();
        let weight = 9.81
            * (m.inertias(InertiaSet::Full).iter().map(|b| b.mass).sum::<f64>()
                + m.drones
                    .iter()
                    .filter(|dr| matches!(dr.attachment, Attachment::Spherical { .. }))
                    .map(|dr| dr.mass)
                    .sum::<f64>());
        assert!(
            (fz - weight).abs() < 1e-9 * weight,
            "{}: {fz} vs weight {weight}",
            path.display()
        );
        if m.n_spherical() == 0 {
            full_model::evaluate(&m, &mut d, &q, &vec![0.0; m.nq()]).unwrap();
        }
    }
    assert!(n >= 3, "expected the thesis robots in {}", dir.display());
}

/// The two corrections to T3.3 that the two-drone robot files' headers announce, checked
/// by forward kinematics at random configurations (any ψ, θ):
/// * the joints (1) (body D1), (2) (B2) and (3) (D2) turn about parallel axes — with
///   T3.3's printed α = 0 for row D1, joint (1) would turn about y of V5, at right
///   angles to the others; and they are the arm B1's own axis (joint φ);
/// * the extra pivot (body D2p, when present) has its z axis along x_D2, the arm from
///   joint (3) towards drone 2's centre, which lies on that axis (≈ 0.26 m out).
///
/// And the physical consequence: in the low hover pose (joint (2) below the drones,
/// both level) each drone's thrust axis `z_d` points up, so positive rotor speeds lift.
#[test]
fn two_drone_files_kinematic_corrections_hold() {
    use fpr_core::kinematics::forward_kinematics;
    use std::f64::consts::PI;
    for file in [
        "two_drones_prototype.toml",
        "two_drones_sim.toml",
        "two_drones_nopivot.toml",
    ] {
        let (m, _) = parse::load(fpr_tests::robot_path(file)).unwrap();
        let mut d = Data::new(&m);
        let body = |n: &str| m.body_index(n).unwrap_or_else(|| panic!("{file}: no body {n}"));
        let mut seed = 0x9e3779b97f4a7c15u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..50 {
            let q: Vec<f64> = (0..m.nq()).map(|_| 2.0 * rnd()).collect();
            forward_kinematics(&m, &mut d, &q).unwrap();
            let z = |b: usize| d.rotations[b].column(2).into_owned();
            let axis = z(body("B1"));
            for b in ["D1", "B2", "D2"] {
                let c = z(body(b)).dot(&axis).abs();
                assert!(
                    (c - 1.0).abs() < 1e-12,
                    "{file}: joint of {b} not parallel to B1's (|cos| = {c})"
                );
            }
            if let Some(p) = m.body_index("D2p") {
                let x_d2 = d.rotations[body("D2")].column(0).into_owned();
                let zp = z(p);
                assert!(
                    (zp - x_d2).norm() < 1e-12,
                    "{file}: z of D2p {zp} is not x of D2 {x_d2}"
                );
                let g = fpr_core::full_model::drone_center_of_mass(&m, &d, 1);
                let out = (g - d.positions[body("D2")]).dot(&x_d2);
                assert!(
                    out > 0.2,
                    "{file}: drone 2's centre is {out} m along the arm, not out on it"
                );
            }
        }
        // Low hover: q = [y x z ψ θ φ q2 q3 φ1 (q4)], joint (2) below the drones.
        let mut q = vec![0.0, 0.0, 1.2, 0.0, 0.0, -PI / 3.0, 2.0 * PI / 3.0, -PI / 3.0, PI, 0.0];
        q.truncate(m.nq());
        forward_kinematics(&m, &mut d, &q).unwrap();
        for i in 0..2 {
            let (r, _) = fpr_core::full_model::rotor_frame(&m, &d, i).unwrap();
            let zd = r.column(2).into_owned();
            assert!(
                zd[2] > 0.99,
                "{file}: drone {i}'s thrust axis {zd} does not point up in the hover pose"
            );
        }
    }
}
