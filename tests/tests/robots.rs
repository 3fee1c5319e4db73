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
