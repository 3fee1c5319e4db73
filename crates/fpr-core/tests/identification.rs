//! Tests of `fpr_core::identification` against independent references: Newton–Euler at
//! the centre of mass, the existing CRBA + RNEA dynamics, hand-derived groupings
//! (Khalil's rules), closed forms and Monte Carlo runs.

use fpr_core::description::JointKind;
use fpr_core::identification::base::{Identifiability, Pivoting, base_parameters};
use fpr_core::identification::drone::{drone_rows, sample_from_mocap, zyx_body_rates};
use fpr_core::identification::rigid_body::{body_regressor, standard_parameters};
use fpr_core::identification::rng::SplitMix64;
use fpr_core::identification::robot::{BodySelection, RobotRegressor};
use fpr_core::model::{Attachment, InertiaSet, Model};
use fpr_core::rotation::{bryant_xyz, zyx};
use fpr_core::{Data, dynamics, full_model, kinematics};
use nalgebra::{DMatrix, DVector, Matrix3, SVector, Vector3, Vector4};

const ROBOTS: [&str; 4] = [
    "three_drones",
    "two_drones_sim",
    "two_drones_prototype",
    "two_drones_nopivot",
];

fn load(name: &str) -> Model {
    fpr_core::parse::load(format!("{}/../../robots/{name}.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap()
        .0
}

fn random_inertia(rng: &mut SplitMix64) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let m = 0.1 + 2.0 * rng.uniform();
    let c = rng.vector3(0.5);
    let l = Matrix3::from_fn(|_, _| rng.symmetric(1.0));
    let ig = l * l.transpose() * 0.05 + Matrix3::identity() * 0.01;
    (m, c, ig)
}

/// Newton–Euler at the centre of mass, moment carried to the origin: the wrench
/// `[f; n_O]` (body frame) the world applies, `a` = origin acceleration minus gravity.
fn wrench_at_com(
    m: f64,
    c: &Vector3<f64>,
    ig: &Matrix3<f64>,
    a: &Vector3<f64>,
    w: &Vector3<f64>,
    dw: &Vector3<f64>,
) -> SVector<f64, 6> {
    let ag = a + dw.cross(c) + w.cross(&w.cross(c));
    let f = ag * m;
    let n = ig * dw + w.cross(&(ig * w)) + c.cross(&f);
    SVector::<f64, 6>::new(f[0], f[1], f[2], n[0], n[1], n[2])
}

/// Standard parameters (Khalil order) from (m, OG, I_G) by the parallel-axis theorem.
fn khalil(m: f64, c: &Vector3<f64>, ig: &Matrix3<f64>) -> SVector<f64, 10> {
    let io = ig + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    SVector::<f64, 10>::from_row_slice(&[
        io[(0, 0)],
        io[(0, 1)],
        io[(0, 2)],
        io[(1, 1)],
        io[(1, 2)],
        io[(2, 2)],
        m * c[0],
        m * c[1],
        m * c[2],
        m,
    ])
}

#[test]
fn body_regressor_matches_newton_euler_at_the_centre_of_mass() {
    let mut rng = SplitMix64::new(7);
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        let (m, c, ig) = random_inertia(&mut rng);
        let (a, w, dw) = (rng.vector3(10.0), rng.vector3(5.0), rng.vector3(20.0));
        let chi = khalil(m, &c, &ig);
        let got = body_regressor(&a, &w, &dw) * chi;
        let want = wrench_at_com(m, &c, &ig, &a, &w, &dw);
        worst = worst.max((got - want).norm() / want.norm());
        let b = fpr_core::spatial::BodyInertia::from_khalil(
            m,
            [chi[6], chi[7], chi[8]],
            [chi[0], chi[3], chi[5], chi[1], chi[2], chi[4]],
        );
        assert_eq!(SVector::<f64, 10>::from_row_slice(&standard_parameters(&b)), chi);
    }
    println!("body regressor: worst relative error {worst:e}");
    assert!(worst < 1e-13, "worst relative error {worst:e}");
}

#[test]
fn rng_moments() {
    let mut r = SplitMix64::new(1);
    let n = 200_000;
    let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
    for _ in 0..n {
        su += r.uniform();
        let x = r.normal();
        sn += x;
        sn2 += x * x;
    }
    let n = n as f64;
    assert!((su / n - 0.5).abs() < 5e-3);
    assert!((sn / n).abs() < 1e-2);
    assert!((sn2 / n - 1.0).abs() < 2e-2);
}

#[test]
fn zyx_rates_match_finite_differences_of_the_rotation() {
    let mut rng = SplitMix64::new(3);
    for _ in 0..50 {
        let eta = Vector3::new(rng.symmetric(3.0), rng.symmetric(1.3), rng.symmetric(3.0));
        let ed = rng.vector3(2.0);
        let edd = rng.vector3(5.0);
        let at = |t: f64| eta + ed * t + edd * (t * t / 2.0);
        let r = |t: f64| {
            let e = at(t);
            zyx(e[0], e[1], e[2])
        };
        let h = 1e-5;
        // [ω]× = Rᵀ Ṙ, by central differences.
        let omega_at = |t: f64| {
            let s = r(t).transpose() * (r(t + h) - r(t - h)) / (2.0 * h);
            Vector3::new(s[(2, 1)], s[(0, 2)], s[(1, 0)])
        };
        let (w, dw) = zyx_body_rates(&eta, &ed, &edd);
        assert!((w - omega_at(0.0)).norm() < 1e-7, "ω");
        let dw_fd = (omega_at(1e-4) - omega_at(-1e-4)) / 2e-4;
        assert!((dw - dw_fd).norm() < 1e-5, "ω̇ {dw} vs {dw_fd}");
    }
}

#[test]
fn e4_9_equals_newton_euler_and_the_rotor_allocation() {
    let model = load("two_drones_prototype");
    let rotors = &model.drones[0].rotors;
    let (kt, kd) = (rotors.params.k_t, rotors.params.k_d);
    let mut rng = SplitMix64::new(11);
    let g = Vector3::new(0.0, 0.0, -9.81);
    for _ in 0..100 {
        let (m, c, ig) = random_inertia(&mut rng);
        let eta = Vector3::new(rng.symmetric(3.0), rng.symmetric(1.3), rng.symmetric(3.0));
        let (ed, edd, acc) = (rng.vector3(2.0), rng.vector3(5.0), rng.vector3(3.0));
        let omega_sq = [
            1e5 * (1.0 + rng.uniform()),
            1e5 * (1.0 + rng.uniform()),
            1e5 * (1.0 + rng.uniform()),
            1e5 * (1.0 + rng.uniform()),
        ];
        let s = sample_from_mocap(&acc, &g, &eta, &ed, &edd, omega_sq);
        // The printed d_m of E4.9 (η = [ψ, θ, φ]).
        let (st, ct) = eta[1].sin_cos();
        let (sf, cf) = eta[2].sin_cos();
        let a_b = zyx(eta[0], eta[1], eta[2]).transpose() * acc;
        let printed = Vector3::new(a_b[0] - 9.81 * st, a_b[1] + 9.81 * sf * ct, a_b[2] + 9.81 * cf * ct);
        assert!((s.specific_force - printed).norm() < 1e-12);
        let rows = drone_rows(rotors, &s);
        let k = khalil(m, &c, &ig);
        // χ = [MX MY MZ XX YY ZZ XY XZ YZ] from the Khalil-ordered vector.
        let chi = SVector::<f64, 9>::from_row_slice(&[k[6], k[7], k[8], k[0], k[3], k[5], k[1], k[2], k[4]]);
        let lhs = rows.d_m * m + rows.d * chi;
        let want = wrench_at_com(m, &c, &ig, &s.specific_force, &s.omega, &s.omega_dot);
        assert!((lhs - want).norm() < 1e-12 * want.norm());
        let rhs = rows.d_k * nalgebra::Vector2::new(kt, kd);
        let q = rotors.allocation * Vector4::from(omega_sq);
        assert!((rhs - q).norm() < 1e-12 * q.norm(), "{rhs} vs {q}");
    }
}

/// Random `x = [q; η]` state of a robot.
fn random_state(rng: &mut SplitMix64, model: &Model, nx: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let nq = model.nq();
    let x: Vec<f64> = (0..nx)
        .map(|i| rng.symmetric(if i >= nq && (i - nq) % 3 == 1 { 1.2 } else { 3.0 }))
        .collect();
    let xd: Vec<f64> = (0..nx).map(|_| rng.symmetric(2.0)).collect();
    let xdd: Vec<f64> = (0..nx).map(|_| rng.symmetric(5.0)).collect();
    (x, xd, xdd)
}

/// `M q̈ + c` (and the attitude rows) by the existing dynamics code, and the rotor
/// generalized forces `Jᵀ Q Ω`, for a robot file.
fn reference_dynamics(
    model: &Model,
    data: &mut Data,
    x: &[f64],
    xd: &[f64],
    xdd: &[f64],
    omega_sq: &[f64],
) -> (DVector<f64>, DVector<f64>) {
    let nq = model.nq();
    let ns = model.n_spherical();
    let nx = nq + 3 * ns;
    let (q, qd, qdd) = (&x[..nq], &xd[..nq], &xdd[..nq]);
    let mut tau = DVector::zeros(nx);
    let mut rotor = DVector::zeros(nx);
    if ns == 0 {
        full_model::evaluate(model, data, q, qd).unwrap();
        let t = &data.m * DVector::from_column_slice(qdd) + &data.c;
        tau.rows_mut(0, nq).copy_from(&t);
        for (i, d) in model.drones.iter().enumerate() {
            let w = d.rotors.allocation * Vector4::from_column_slice(&omega_sq[4 * i..4 * i + 4]);
            let j = data.j.rows(6 * i, 6);
            rotor += j.transpose() * w;
        }
    } else {
        kinematics::update(model, data, q, qd).unwrap();
        dynamics::mass_matrix(model, data, InertiaSet::Lumped);
        let mq = &data.mass_matrix * DVector::from_column_slice(qdd);
        dynamics::bias_forces(model, data, InertiaSet::Lumped, qd);
        tau.rows_mut(0, nq).copy_from(&(mq + &data.tau));
        kinematics::joint_jacobians(model, data);
        fpr_core::attitude::attitude_dynamics(model, data, &x[nq..], &xd[nq..]).unwrap();
        let ta = &data.m_a * DVector::from_column_slice(&xdd[nq..]) + &data.c_a;
        tau.rows_mut(nq, 3 * ns).copy_from(&ta);
        for (s, (i, d)) in model.drones.iter().enumerate().enumerate() {
            let w = d.rotors.allocation * Vector4::from_column_slice(&omega_sq[4 * i..4 * i + 4]);
            assert!(matches!(d.attachment, Attachment::Spherical { .. }));
            let e = Vector3::new(x[nq + 3 * s], x[nq + 3 * s + 1], x[nq + 3 * s + 2]);
            let f = bryant_xyz(&e) * Vector3::new(w[0], w[1], w[2]);
            let jv = data.joint_jacobians[i].rows(0, 3);
            let t = jv.transpose() * f;
            rotor.rows_mut(0, nq).add_assign(&t);
            for a in 0..3 {
                rotor[nq + 3 * s + a] += w[3 + a];
            }
        }
    }
    (tau, rotor)
}

trait AddAssign {
    fn add_assign(&mut self, o: &DVector<f64>);
}
impl AddAssign for nalgebra::DVectorViewMut<'_, f64> {
    fn add_assign(&mut self, o: &DVector<f64>) {
        for i in 0..o.len() {
            self[i] += o[i];
        }
    }
}

#[test]
fn robot_regressor_equals_crba_plus_rnea_for_every_robot_file() {
    for name in ROBOTS {
        let model = load(name);
        let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
        let mut data = Data::new(&model);
        let chi = reg.model_parameters(&model);
        let k = reg.model_inputs(&model);
        let mut rng = SplitMix64::new(42);
        let (mut worst, mut worst_k): (f64, f64) = (0.0, 0.0);
        for _ in 0..100 {
            let (x, xd, xdd) = random_state(&mut rng, &model, reg.nx);
            let omega_sq: Vec<f64> = (0..4 * model.n_drones()).map(|_| 1e5 * (0.5 + rng.uniform())).collect();
            reg.evaluate(&model, &x, &xd, &xdd, Some(&omega_sq)).unwrap();
            let (tau, rotor) = reference_dynamics(&model, &mut data, &x, &xd, &xdd, &omega_sq);
            let got = &reg.w * &chi;
            worst = worst.max((&got - &tau).norm() / tau.norm());
            let got_k = &reg.w_k * &k;
            worst_k = worst_k.max((&got_k - &rotor).norm() / rotor.norm());
        }
        println!(
            "{name}: n_x = {}, {} parameters; max relative error W chi vs M qdd + c: {worst:.2e}, W_k k vs J^T Q Omega: {worst_k:.2e}",
            reg.nx,
            reg.n_parameters()
        );
        assert!(worst < 1e-10, "{name}: {worst:e}");
        assert!(worst_k < 1e-10, "{name}: {worst_k:e}");
    }
}

#[test]
fn regressor_refuses_bad_input() {
    use fpr_core::identification::robot::RegressorError;
    let model = load("two_drones_prototype");
    let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
    let n = reg.nx;
    let z = vec![0.0; n];
    let mut bad = z.clone();
    bad[3] = f64::NAN;
    assert_eq!(
        reg.evaluate(&model, &bad, &z, &z, None),
        Err(RegressorError::NonFinite {
            argument: "x",
            index: 3
        })
    );
    assert!(matches!(
        reg.evaluate(&model, &z[1..], &z, &z, None),
        Err(RegressorError::Dimension(_))
    ));
    let mut o = vec![1.0; 8];
    o[5] = -1.0;
    assert_eq!(
        reg.evaluate(&model, &z, &z, &z, Some(&o)),
        Err(RegressorError::NegativeOmegaSquared { index: 5 })
    );
    let other = load("three_drones");
    assert_eq!(
        reg.evaluate(&other, &z, &z, &z, None),
        Err(RegressorError::ModelMismatch)
    );
}

#[test]
fn base_parameters_reproduce_the_dynamics_for_every_robot_file() {
    for name in ROBOTS {
        let model = load(name);
        let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
        let stacked = reg.stack_random(&model, 60, 1).unwrap();
        let base = base_parameters(&stacked, Pivoting::Ordered, 1e-8).unwrap();
        let by_norm = base_parameters(&stacked, Pivoting::Norm, 1e-8).unwrap();
        assert_eq!(base.n_base(), by_norm.n_base(), "{name}: rank by both pivotings");
        let min_acc = base.accepted_residual.iter().cloned().fold(f64::INFINITY, f64::min);
        let (ns, nb, ng, nu) = base.counts();
        println!(
            "{name}: {ns} standard, {nb} base, {ng} identifiable only in groups, {nu} not identifiable; \
             smallest accepted residual {min_acc:.1e}, largest rejected {:.1e}",
            base.max_rejected_residual
        );
        assert!(
            min_acc > 1e-4 && base.max_rejected_residual < 1e-11,
            "{name}: unclear rank"
        );
        // W_b χ_b = W χ at fresh states.
        let chi = reg.model_parameters(&model);
        let chib = base.base_values(&chi).unwrap();
        let mut rng = SplitMix64::new(99);
        let mut worst: f64 = 0.0;
        let mut wb = DMatrix::zeros(reg.nx, base.n_base());
        let mut data = Data::new(&model);
        for _ in 0..50 {
            let (x, xd, xdd) = random_state(&mut rng, &model, reg.nx);
            reg.evaluate(&model, &x, &xd, &xdd, None).unwrap();
            assert!(base.base_regressor_into(&reg.w, &mut wb));
            let omega_sq = vec![0.0; 4 * model.n_drones()];
            let (tau, _) = reference_dynamics(&model, &mut data, &x, &xd, &xdd, &omega_sq);
            worst = worst.max((&wb * &chib - &tau).norm() / tau.norm());
            // And for arbitrary (non-physical) standard parameters too.
            let chi_r = DVector::from_iterator(chi.len(), (0..chi.len()).map(|_| rng.symmetric(1.0)));
            let d = (&wb * base.base_values(&chi_r).unwrap() - &reg.w * &chi_r).norm() / (&reg.w * &chi_r).norm();
            worst = worst.max(d);
        }
        println!("{name}: W_b chi_b vs M qdd + c: max relative error {worst:.2e}");
        assert!(worst < 1e-10, "{name}: {worst:e}");
        for i in 0..base.n_base() {
            let names: Vec<String> = reg.parameters.iter().map(|p| p.name.clone()).collect();
            println!("  {name} base {i}: {}", base.expression(i, &names).unwrap());
        }
    }
}

/// Khalil's grouping rules (Khalil & Dombre 2002 §12.4; Gautier & Khalil 1990) for the
/// revolute joint of B2 (parallel to B1's joint, `d = 0.356 m`, `α = r = 0`), derived by
/// hand: moving body j's parameters that do not act through its own rotation onto j−1:
/// * `YY_j` = `XX_j` reduced: `XX_j − YY_j` and `XX_{j−1}, YY_{j−1} += YY_j` (the part
///   `YY_j (1 − z zᵀ)` is invariant under rotation about `z_j`);
/// * `M_j` at `O_j = d x_{j−1}`: `M_{j−1} += M_j`, `MX_{j−1} += d M_j`,
///   `YY_{j−1}, ZZ_{j−1} += d² M_j`;
/// * `MZ_j` on the axis: `MZ_{j−1} += MZ_j`, `XZ_{j−1} −= d MZ_j`.
///
/// Each gives a direction of the kernel of `W`, and the base parameters must map it to 0.
#[test]
fn hand_derived_khalil_groupings_on_the_prototype() {
    let model = load("two_drones_prototype");
    let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
    let names: Vec<String> = reg.parameters.iter().map(|p| p.name.clone()).collect();
    let col = |n: &str| names.iter().position(|x| x == n).unwrap();
    let b2 = model.body_index("B2").unwrap();
    assert_eq!(model.bodies[b2].joint, JointKind::Revolute);
    let d = model.bodies[b2].dhkk[3];
    assert!((d - 0.356).abs() < 1e-12 && model.bodies[b2].dhkk[2] == 0.0);
    let stacked = reg.stack_random(&model, 60, 5).unwrap();
    let base = base_parameters(&stacked, Pivoting::Ordered, 1e-8).unwrap();
    let n = names.len();
    let v = |terms: &[(&str, f64)]| {
        let mut e = DVector::zeros(n);
        for (name, c) in terms {
            e[col(name)] += c;
        }
        e
    };
    let kernels = [
        v(&[("B2.YY", 1.0), ("B2.XX", 1.0), ("B1.XX", -1.0), ("B1.YY", -1.0)]),
        v(&[
            ("B2.M", 1.0),
            ("B1.M", -1.0),
            ("B1.MX", -d),
            ("B1.YY", -d * d),
            ("B1.ZZ", -d * d),
        ]),
        v(&[("B2.MZ", 1.0), ("B1.MZ", -1.0), ("B1.XZ", d)]),
    ];
    for (i, k) in kernels.iter().enumerate() {
        let wk = (&stacked * k).norm() / stacked.norm();
        let bk = base.base_values(k).unwrap().norm();
        println!("kernel {i}: |W v|/|W| = {wk:.1e}, |beta map| = {bk:.1e}");
        assert!(wk < 1e-13 && bk < 1e-10, "kernel {i}");
    }
    // A perturbation that is not a grouping (B2.XX alone) changes the dynamics.
    let report = base.report(&names);
    assert!(report.contains("B2.YY: identifiable only in B1.XX"), "{report}");
    assert!(report.contains("40 standard parameters, 33 base parameters"));
    let e = v(&[("B2.XX", 1.0)]);
    assert!((&stacked * &e).norm() / stacked.norm() > 1e-3);
    // The ordered pivoting eliminates YY, MZ and M of B2 (Khalil's choice), with the
    // coefficient −1 of YY_j in XX_j's group.
    let cl = base.classify();
    for p in ["B2.YY", "B2.MZ", "B2.M"] {
        assert!(base.dependent.contains(&col(p)), "{p} should be grouped");
        assert!(matches!(cl[col(p)], Identifiability::Grouped { .. }));
    }
    let ixx = base.independent.iter().position(|&c| c == col("B2.XX")).unwrap();
    let dyy = base.dependent.iter().position(|&c| c == col("B2.YY")).unwrap();
    assert!((base.beta[(ixx, dyy)] + 1.0).abs() < 1e-9, "XXR = XX - YY");
    let izz = base.independent.iter().position(|&c| c == col("B2.ZZ")).unwrap();
    assert_eq!(base.beta[(izz, dyy)], 0.0, "ZZ_j is not grouped with YY_j");
}

/// One body `S` on one joint about/along the vertical `z_0`, no drone.
fn single_body(joint: JointKind) -> Model {
    use fpr_core::description::*;
    let desc = RobotDescription {
        name: "single".into(),
        gravity: 9.81,
        coordinates: vec!["q".into()],
        bodies: vec![BodyDescription {
            name: "S".into(),
            ant: "world".into(),
            joint,
            coordinate: Some("q".into()),
            actuated: false,
            gamma: 0.0,
            b: 0.0,
            alpha: 0.0,
            d: 0.0,
            theta: 0.0,
            r: 0.0,
            inertia: InertialParameters::from_com(2.0, [0.1, 0.2, 0.3], [0.01, 0.02, 0.03, 0.0, 0.0, 0.0]),
            part: BodyPart::Passive,
        }],
        drones: vec![],
        passive: PassiveModelDescription {
            coordinates: vec![],
            force_axes: vec![],
        },
        attitude: vec![],
    };
    Model::from_description(&desc).unwrap()
}

#[test]
fn a_body_on_a_vertical_prismatic_joint_has_only_its_mass_identifiable() {
    // One body sliding along the vertical z_0: τ = m (q̈ + g) — only M acts.
    let model = single_body(JointKind::Prismatic);
    let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
    let stacked = reg.stack_random(&model, 20, 3).unwrap();
    let base = base_parameters(&stacked, Pivoting::Ordered, 1e-8).unwrap();
    assert_eq!(base.independent, vec![9], "only M");
    assert_eq!(base.zero.len(), 9);
    let cl = base.classify();
    assert_eq!(cl[9], Identifiability::Alone { base: 0 });
    assert_eq!(cl[0], Identifiability::Unidentifiable);
    reg.evaluate(&model, &[0.3], &[0.5], &[1.5], None).unwrap();
    assert!((reg.w[(0, 9)] - (1.5 + 9.81)).abs() < 1e-12);
}

#[test]
fn a_body_on_a_vertical_revolute_joint_has_zz_only() {
    // Rotation about the vertical: τ = ZZ q̈ (about the axis, at the origin) — the
    // classical result: only ZZ (which already contains m(x_G² + y_G²)) is identifiable.
    let model = single_body(JointKind::Revolute);
    let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
    let stacked = reg.stack_random(&model, 20, 3).unwrap();
    let base = base_parameters(&stacked, Pivoting::Ordered, 1e-8).unwrap();
    assert_eq!(base.independent, vec![5], "only ZZ");
    reg.evaluate(&model, &[0.3], &[0.5], &[1.5], None).unwrap();
    let zz = 0.03 + 2.0 * (0.1f64.powi(2) + 0.2f64.powi(2));
    let chi = reg.model_parameters(&model);
    assert!((chi[5] - zz).abs() < 1e-15);
    assert!(((&reg.w * &chi)[0] - zz * 1.5).abs() < 1e-12);
}

mod common;

#[test]
fn regressor_evaluation_does_not_allocate() {
    for name in ROBOTS {
        let model = load(name);
        let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
        let mut rng = SplitMix64::new(1);
        let (x, xd, xdd) = random_state(&mut rng, &model, reg.nx);
        let o = vec![2e5; 4 * model.n_drones()];
        reg.evaluate(&model, &x, &xd, &xdd, Some(&o)).unwrap();
        let n = common::allocations(|| reg.evaluate(&model, &x, &xd, &xdd, Some(&o)).unwrap());
        assert_eq!(n, 0, "{name}: {n} allocations per evaluation");
    }
}

/// End to end on the prototype's whole tree: a synthetic "flight" by the existing forward
/// dynamics (`q̈ = M⁻¹(Jᵀ Q Ω − c)`, independent of the regressor), the homogeneous
/// observation `[W_b  −W_k] [χ_b; k] = 0`, the total mass as the known scale, then TLS.
#[test]
fn whole_robot_identification_recovers_the_base_parameters_of_the_prototype() {
    use fpr_core::identification::estimation::{split_known, tls};
    use fpr_core::identification::robot::RobotSample;
    let model = load("two_drones_prototype");
    let mut reg = RobotRegressor::new(&model, BodySelection::Massive);
    let stacked = reg.stack_random(&model, 60, 1).unwrap();
    let base = base_parameters(&stacked, Pivoting::Ordered, 1e-8).unwrap();
    let mut data = Data::new(&model);
    let mut rng = SplitMix64::new(77);
    let nq = model.nq();
    let n = 400;
    let mut states = Vec::new();
    for _ in 0..n {
        let q: Vec<f64> = (0..nq).map(|_| rng.symmetric(1.0)).collect();
        let qd: Vec<f64> = (0..nq).map(|_| rng.symmetric(1.0)).collect();
        let o: Vec<f64> = (0..8).map(|_| 2.5e5 * (1.0 + 0.3 * rng.symmetric(1.0))).collect();
        full_model::evaluate(&model, &mut data, &q, &qd).unwrap();
        let mut tau = -data.c.clone();
        for (i, d) in model.drones.iter().enumerate() {
            let w = d.rotors.allocation * Vector4::from_column_slice(&o[4 * i..4 * i + 4]);
            tau += data.j.rows(6 * i, 6).transpose() * w;
        }
        let qdd = data.m.clone().cholesky().unwrap().solve(&tau);
        states.push((q, qd, qdd.as_slice().to_vec(), o));
    }
    let samples: Vec<RobotSample> = states
        .iter()
        .map(|(x, xd, xdd, o)| RobotSample {
            x,
            xd,
            xdd,
            omega_sq: o,
        })
        .collect();
    let (obs, _blocks) = reg.stack_observations(&model, &samples).unwrap();
    // Base columns, then the 4 rotor coefficients.
    let np = reg.n_parameters();
    let cols: Vec<usize> = base.independent.iter().copied().chain(np..np + 4).collect();
    let reduced = DMatrix::from_fn(obs.nrows(), cols.len(), |r, c| obs[(r, cols[c])]);
    let chib = base.base_values(&reg.model_parameters(&model)).unwrap();
    let k = reg.model_inputs(&model);
    let truth: Vec<f64> = chib.iter().chain(k.iter()).copied().collect();
    // The total mass is the base parameter led by B1.M (B1.M + B2.M + D1.M + D2p.M).
    let names: Vec<String> = reg.parameters.iter().map(|p| p.name.clone()).collect();
    let lead = base.independent.iter().position(|&c| names[c] == "B1.M").unwrap();
    let total: f64 = model.bodies.iter().map(|b| b.inertia.mass).sum();
    assert!((truth[lead] - total).abs() < 1e-12);
    let split = split_known(&reduced, &[(lead, total)]).unwrap();
    let (a, b, unknown) = (split.a, split.b, split.unknown);
    let e = tls(&a, &b).unwrap();
    let mut worst: f64 = 0.0;
    for (i, &u) in unknown.iter().enumerate() {
        worst = worst.max((e.x[i] - truth[u]).abs() / truth[u].abs().max(1e-3));
    }
    println!(
        "prototype, exact synthetic data: {} unknowns, worst relative error {worst:.1e}",
        unknown.len()
    );
    assert!(worst < 1e-6, "{worst:e}");

    // Measured accelerations with noise (0.005 rad/s² or m/s²): the truth within 4σ
    // for at least 90 % of the unknowns, the rotor coefficients within 1 %.
    let noisy: Vec<Vec<f64>> = states
        .iter()
        .map(|(_, _, xdd, _)| xdd.iter().map(|v| v + 0.005 * rng.normal()).collect())
        .collect();
    let samples: Vec<RobotSample> = states
        .iter()
        .zip(&noisy)
        .map(|((x, xd, _, o), xdd)| RobotSample {
            x,
            xd,
            xdd,
            omega_sq: o,
        })
        .collect();
    let (obs, _) = reg.stack_observations(&model, &samples).unwrap();
    let reduced = DMatrix::from_fn(obs.nrows(), cols.len(), |r, c| obs[(r, cols[c])]);
    let split = split_known(&reduced, &[(lead, total)]).unwrap();
    let (a, b) = (split.a, split.b);
    let e = tls(&a, &b).unwrap();
    // OLS on the same data, for the report: the noise is in the regressor (errors in
    // variables), which biases OLS more than TLS.
    let o = fpr_core::identification::estimation::ols(&a, &b).unwrap();
    let rel = |x: &DVector<f64>| -> f64 {
        unknown
            .iter()
            .enumerate()
            .filter(|(_, u)| truth[**u].abs() > 1e-2 * truth[lead].abs().min(1.0) || **u >= base.n_base())
            .map(|(i, u)| ((x[i] - truth[*u]) / truth[*u]).abs())
            .fold(0.0, f64::max)
    };
    println!(
        "prototype, noisy: worst relative error on the non-small parameters TLS {:.2e}, OLS {:.2e}",
        rel(&e.x),
        rel(&o.x)
    );
    let mut inside = 0;
    for (i, &u) in unknown.iter().enumerate() {
        let dev = (e.x[i] - truth[u]) / e.sigma[i];
        if dev.abs() < 4.0 {
            inside += 1;
        }
        let name = if u < base.n_base() {
            names[base.independent[u]].clone()
        } else {
            reg.input_names[u - base.n_base()].clone()
        };
        println!(
            "  {name:>8}: truth {:+.4e}, TLS {:+.4e}, σ {:.1e} ({:.2} %), {dev:+.2} σ",
            truth[u], e.x[i], e.sigma[i], e.sigma_pct[i]
        );
    }
    println!(
        "prototype, noisy accelerations: truth within 4σ for {inside}/{}",
        unknown.len()
    );
    assert!(inside as f64 >= 0.9 * unknown.len() as f64);
    for j in 0..4 {
        let i = unknown.len() - 4 + j;
        let u = unknown[i];
        if j % 2 == 0 {
            assert!((e.x[i] / truth[u] - 1.0).abs() < 0.01, "{}", reg.input_names[j]);
        }
    }
}

#[test]
fn pseudo_inertia_detects_the_triangle_inequality_violation_of_t4_5() {
    use fpr_core::identification::rigid_body::{consistency_margin, pseudo_inertia};
    // A physical body: J is positive definite and Σ = ∫ r rᵀ dm (checked on point masses).
    let mut rng = SplitMix64::new(9);
    let pts: Vec<(f64, Vector3<f64>)> = (0..6).map(|_| (0.1 + rng.uniform(), rng.vector3(0.4))).collect();
    let mut b = fpr_core::spatial::BodyInertia::ZERO;
    let mut second = Matrix3::zeros();
    for (m, p) in &pts {
        b = b.add(&fpr_core::spatial::BodyInertia::point_mass(*m, p));
        second += p * p.transpose() * *m;
    }
    let p = standard_parameters(&b);
    let j = pseudo_inertia(&p);
    assert!((j.fixed_view::<3, 3>(0, 0) - second).norm() < 1e-12);
    assert!(consistency_margin(&p) > 0.0);
    // The thesis's drone 1 (T4.5, as kept in the prototype file's comment): principal
    // moments at G [2.4e-3, 1.36e-2, 1.65e-2] kg·m² violate I1 + I2 ≥ I3: J has the
    // eigenvalue (I1 + I2 − I3)/2 < 0 (at G, no first moment).
    let bad = fpr_core::spatial::BodyInertia::from_khalil(1.68, [0.0; 3], [2.4e-3, 1.36e-2, 1.65e-2, 0.0, 0.0, 0.0]);
    let margin = consistency_margin(&standard_parameters(&bad));
    assert!((margin - (2.4e-3 + 1.36e-2 - 1.65e-2) / 2.0).abs() < 1e-15, "{margin}");
    // The robot files' bodies are all consistent.
    for name in ROBOTS {
        let model = load(name);
        for body in &model.bodies {
            if body.inertia.mass > 0.0 {
                assert!(
                    consistency_margin(&standard_parameters(&body.inertia)) > 0.0,
                    "{name}.{}",
                    body.name
                );
            }
        }
    }
}
