//! The full-system model of the two-drone robot (§3.2.4) against the decoupled
//! planar model plus the lever-arm term (E3.34–E3.37), and the attitude inverse
//! model (E3.44–E3.48).

mod common;
use common::{Rng, data, random_state, robot};
use fpr_core::decoupled;
use fpr_core::description::InertialParameters;
use fpr_core::full_model::{self, attitude_inverse_dynamics, lever_arm_force, rotor_frame};
use fpr_core::kinematics::{body_point, point_jacobian, point_jdot_qdot};
use fpr_core::model::Attachment;
use fpr_core::parse::parse_str;
use fpr_core::{Data, Model};
use nalgebra::{DMatrix, DVector, Vector3};

/// The simulation robot with its drones' out-of-plane mass offsets removed, so that
/// planar motion is exactly invariant (the premise of §3.2.4).
fn planar_robot() -> Model {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_sim.toml");
    let mut rf = parse_str(&std::fs::read_to_string(p).unwrap(), "two_drones_sim.toml").unwrap();
    for b in rf.description.bodies.iter_mut() {
        let InertialParameters {
            mass,
            first_moment: ms,
            inertia: i,
        } = b.inertia;
        // Out-of-plane axis in the DHKK frame: z for D1 (joint axis), y for D2p (pivot at 0).
        match b.name.as_str() {
            "D1" => {
                b.inertia = InertialParameters {
                    mass,
                    first_moment: [ms[0], ms[1], 0.0],
                    inertia: [i[0], i[1], i[2], i[3], 0.0, 0.0],
                }
            }
            "D2p" => {
                b.inertia = InertialParameters {
                    mass,
                    first_moment: [ms[0], 0.0, ms[2]],
                    inertia: [i[0], i[1], i[2], 0.0, i[4], 0.0],
                }
            }
            _ => {}
        }
    }
    Model::from_description(&rf.description).unwrap()
}

/// Angular acceleration (world) of `body` for q̈, after `full_model::evaluate`.
fn angular_acceleration(m: &Model, d: &Data, body: usize, qdd: &DVector<f64>) -> Vector3<f64> {
    let p = d.positions[body];
    let mut j = DMatrix::zeros(6, m.nq());
    point_jacobian(m, d, body, &p, &mut j);
    let jd = point_jdot_qdot(d, body, &p);
    let a = j * qdd;
    Vector3::new(a[3] + jd[3], a[4] + jd[4], a[5] + jd[5])
}

#[test]
fn full_model_in_the_plane_equals_e3_37_with_the_lever_arm_term() {
    let m = planar_robot();
    let mut d = data(&m);
    let mut dp = data(&m);
    let ix = |n: &str| m.coordinate_index(n).unwrap();
    let mut rng = Rng(81);
    for _ in 0..20 {
        let (mut q, mut qd) = random_state(&m, &mut rng, 1.2);
        for c in ["x", "psi", "theta", "q4"] {
            q[ix(c)] = 0.0;
            qd[ix(c)] = 0.0;
        }
        full_model::evaluate(&m, &mut d, &q, &qd).unwrap();
        // In-plane inputs: thrust along z_d, moment about the joint axis x_o only.
        let mut w = DVector::zeros(12);
        let mut world_thrust = [Vector3::zeros(); 2];
        for i in 0..2 {
            let (r, _) = rotor_frame(&m, &d, i).unwrap();
            let fz = 15.0 + 5.0 * rng.next();
            let mx = r.transpose() * Vector3::new(0.5 * rng.next(), 0.0, 0.0);
            w[6 * i + 2] = fz;
            for k in 0..3 {
                w[6 * i + 3 + k] = mx[k];
            }
            world_thrust[i] = r.column(2) * fz;
        }
        let qdd = d.m.clone().cholesky().unwrap().solve(&(d.j.transpose() * &w - &d.c));
        // The motion stays in the plane.
        for c in ["x", "psi", "theta", "q4"] {
            assert!(qdd[ix(c)].abs() < 1e-10, "{c}: {}", qdd[ix(c)]);
        }
        // Lever-arm forces from the drones' angular accelerations.
        let mut p = [Vector3::zeros(); 2];
        for i in 0..2 {
            let Attachment::Rigid { body, .. } = m.drones[i].attachment else {
                panic!()
            };
            let wd = angular_acceleration(&m, &d, body, &qdd);
            p[i] = lever_arm_force(&m, &d, i, &wd).unwrap();
            // E3.34: in F_i plane coordinates p = [−m ℓ_G φ̇², m ℓ_G φ̈].
            let bi = &m.bodies[body].inertia;
            let com = body_point(&d, body, &(bi.ms / bi.mass));
            let o = body_point(&d, m.drones[i].joint_body, &m.drones[i].joint_point);
            let lg = (com - o).norm();
            let y = (com - o) / lg;
            let z = Vector3::x().cross(&y);
            let phid = d.omega[body][0];
            let expect = (y * (-phid * phid) + z * wd[0]) * (bi.mass * lg);
            assert!((p[i] - expect).norm() < 1e-10, "drone {i}: {} vs {}", p[i], expect);
        }
        // E3.37: M_t q̈_p + c_t = J_pᵀ (R f − p) on q_p = [y z φ q2].
        decoupled::evaluate(&m, &mut dp, &q, &qd, &[], &[]).unwrap();
        let qdd_p = DVector::from_iterator(4, m.passive_coordinates.iter().map(|&c| qdd[c]));
        let lhs = &dp.m_t * qdd_p + &dp.c_t;
        let mut f = DVector::zeros(4);
        for i in 0..2 {
            let net = world_thrust[i] - p[i];
            f[2 * i] = net[1];
            f[2 * i + 1] = net[2];
        }
        let rhs = dp.j_p.transpose() * f;
        assert!((&lhs - &rhs).norm() < 1e-9 * (1.0 + lhs.norm()), "\n{lhs}\n{rhs}");
    }
}

#[test]
fn attitude_inverse_model_e3_48_realises_the_requested_accelerations() {
    for name in ["two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut rng = Rng(91);
        assert_eq!(m.psi.nrows(), 5);
        for _ in 0..20 {
            let (q, qd) = random_state(&m, &mut rng, 0.8);
            full_model::evaluate(&m, &mut d, &q, &qd).unwrap();
            // A_m = Ψ M⁻¹ J_ωᵀ has full row rank (4 in E3.47; 5 here with the pivot and ψ).
            let sv = d.a_m.clone().svd(false, false).singular_values;
            assert!(sv.min() > 1e-6 * sv.max(), "{sv}");
            let f: Vec<f64> = (0..6)
                .map(|k| if k % 3 == 2 { 18.0 + rng.next() } else { 0.0 })
                .collect();
            let qdd_a: Vec<f64> = rng.vec(5, 2.0);
            let mo = attitude_inverse_dynamics(&m, &d, &qdd_a, &f).unwrap();
            // Full dynamics with these moments: Ψ q̈ = q̈_a.
            let mut w = DVector::zeros(12);
            for i in 0..2 {
                for k in 0..3 {
                    w[6 * i + k] = f[3 * i + k];
                    w[6 * i + 3 + k] = mo[3 * i + k];
                }
            }
            let qdd = d.m.clone().cholesky().unwrap().solve(&(d.j.transpose() * &w - &d.c));
            let got = &m.psi * qdd;
            for k in 0..5 {
                assert!(
                    (got[k] - qdd_a[k]).abs() < 1e-8,
                    "{name} q̈_a[{k}] {} vs {}",
                    got[k],
                    qdd_a[k]
                );
            }
            // Minimum norm: m lies in the row space of A_m (P m = m with P its projector).
            let a = &d.a_m;
            let proj = a.transpose() * (a * a.transpose()).try_inverse().unwrap() * a;
            assert!((&proj * &mo - &mo).norm() < 1e-9 * mo.norm());
        }
    }
}

/// The kinematics-only rotor Jacobians equal the full evaluation's, and their twists
/// match finite differences of the rotor frames (the estimator's `q̇` relies on them).
#[test]
fn rotor_jacobians_alone_match_the_full_evaluation_and_finite_differences() {
    for name in ["two_drones_sim", "two_drones_prototype", "two_drones_nopivot"] {
        let m = robot(name);
        let (mut a, mut b) = (data(&m), data(&m));
        let mut rng = Rng(31);
        for _ in 0..10 {
            let (q, qd) = random_state(&m, &mut rng, 1.0);
            full_model::evaluate(&m, &mut a, &q, &qd).unwrap();
            full_model::rotor_jacobians(&m, &mut b, &q, &qd).unwrap();
            assert_eq!(a.j, b.j, "{name}: J");
            assert_eq!(a.j_v, b.j_v);
            assert_eq!(a.j_w, b.j_w);
            // Linear rows: d/dt of the rotor-frame origin, in F_d.
            let h = 1e-6;
            let qp: Vec<f64> = q.iter().zip(&qd).map(|(x, v)| x + h * v).collect();
            let qm: Vec<f64> = q.iter().zip(&qd).map(|(x, v)| x - h * v).collect();
            let mut c = data(&m);
            for i in 0..2 {
                fpr_core::kinematics::forward_kinematics(&m, &mut c, &qp).unwrap();
                let (rp, op) = rotor_frame(&m, &c, i).unwrap();
                fpr_core::kinematics::forward_kinematics(&m, &mut c, &qm).unwrap();
                let (rm, om) = rotor_frame(&m, &c, i).unwrap();
                let (r, _) = rotor_frame(&m, &b, i).unwrap();
                let fd = r.transpose() * (op - om) / (2.0 * h);
                for k in 0..3 {
                    let jv: f64 = (0..m.nq()).map(|col| b.j[(6 * i + k, col)] * qd[col]).sum();
                    assert!((jv - fd[k]).abs() < 1e-6, "{name}: drone {i} axis {k}: {jv} vs {fd}");
                }
                // Angular rows: ω in F_d = vee(Rᵀ Ṙ), Ṙ by the same central difference.
                let w = r.transpose() * (rp - rm) / (2.0 * h);
                let fdw = [
                    0.5 * (w[(2, 1)] - w[(1, 2)]),
                    0.5 * (w[(0, 2)] - w[(2, 0)]),
                    0.5 * (w[(1, 0)] - w[(0, 1)]),
                ];
                for k in 0..3 {
                    let jw: f64 = (0..m.nq()).map(|col| b.j[(6 * i + 3 + k, col)] * qd[col]).sum();
                    assert!(
                        (jw - fdw[k]).abs() < 1e-6,
                        "{name}: drone {i} angular axis {k}: {jw} vs {fdw:?}"
                    );
                }
            }
        }
    }
}
