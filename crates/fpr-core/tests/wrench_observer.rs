//! The generalized-momentum observer against the closed form of its residual: the
//! decoupled model's own dynamics `M_t q̈_p = J_pᵀ F + τ_e − c_t`, integrated by an RK4
//! written here (coordinates outside `q_p` frozen), with a known constant or step `τ_e`;
//! the estimate must follow `τ_e (1 − e^{−K_o t})`.

mod common;
use common::{allocations, robot};
use fpr_core::decoupled::{lumped_dynamics, passive_jacobian};
use fpr_core::estimation::wrench_observer::{
    self, ObserverModel, WrenchObserverError, WrenchObserverParams, WrenchObserverState,
};
use fpr_core::kinematics::{joint_jacobians, update};
use fpr_core::{Data, Model};
use nalgebra::{DMatrix, DVector, Vector3};

/// `(q, q̇)` start of each robot: hovering configuration, moving (so Coriolis terms act).
fn start(m: &Model) -> (Vec<f64>, Vec<f64>) {
    let q: Vec<f64> = m
        .coordinates
        .iter()
        .map(|c| match c.as_str() {
            "z" => 1.0,
            "q1" | "q2" | "q3" if m.n_spherical() == 3 => -0.5,
            "q2" => 1.0,
            "q3" => -1.0,
            _ => 0.0,
        })
        .collect();
    let mut qd = vec![0.0; m.nq()];
    let rates = [0.3, -0.2, 0.25, 0.8, -0.6, 0.5, 0.7, -0.4, 0.9];
    for (k, &c) in m.passive_coordinates.iter().enumerate() {
        qd[c] = rates[k % rates.len()];
    }
    (q, qd)
}

/// `q̈_p` of the decoupled model with thrust forces `f` (force rows) and `τ_e`.
fn accel(m: &Model, d: &mut Data, q: &[f64], qd: &[f64], f: &DVector<f64>, tau_e: &DVector<f64>) -> DVector<f64> {
    update(m, d, q, qd).unwrap();
    joint_jacobians(m, d);
    lumped_dynamics(m, d, qd);
    passive_jacobian(m, d);
    let rhs = d.j_p.transpose() * f + tau_e - &d.c_t;
    d.m_t.clone().lu().solve(&rhs).unwrap()
}

/// RK4 step of `(q_p, q̇_p)` over `h` (others frozen).
fn rk4(m: &Model, d: &mut Data, q: &mut [f64], qd: &mut [f64], f: &DVector<f64>, tau_e: &DVector<f64>, h: f64) {
    let pc = &m.passive_coordinates;
    let np = pc.len();
    let eval = |d: &mut Data, q: &[f64], qd: &[f64]| accel(m, d, q, qd, f, tau_e);
    let shifted = |base: &[f64], k: &[f64], s: f64| {
        let mut out = base.to_vec();
        for (i, &c) in pc.iter().enumerate() {
            out[c] += s * k[i];
        }
        out
    };
    let vel = |qd: &[f64]| pc.iter().map(|&c| qd[c]).collect::<Vec<_>>();
    let (k1q, k1v) = (vel(qd), eval(d, q, qd));
    let (q2, v2) = (shifted(q, &k1q, h / 2.0), shifted(qd, k1v.as_slice(), h / 2.0));
    let (k2q, k2v) = (vel(&v2), eval(d, &q2, &v2));
    let (q3, v3) = (shifted(q, &k2q, h / 2.0), shifted(qd, k2v.as_slice(), h / 2.0));
    let (k3q, k3v) = (vel(&v3), eval(d, &q3, &v3));
    let (q4, v4) = (shifted(q, &k3q, h), shifted(qd, k3v.as_slice(), h));
    let (k4q, k4v) = (vel(&v4), eval(d, &q4, &v4));
    for i in 0..np {
        let c = pc[i];
        q[c] += h / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
        qd[c] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
    }
}

/// Thrust force rows that balance `c_t` at `(q, 0)` (static hover), and the `3n` world
/// vectors the observer takes.
fn hover_forces(m: &Model, d: &mut Data, q: &[f64]) -> (DVector<f64>, Vec<f64>) {
    hold_forces(m, d, q, &DVector::zeros(m.np()))
}

/// Thrust force rows that hold the robot still at `(q, 0)` against gravity and `τ_e`.
fn hold_forces(m: &Model, d: &mut Data, q: &[f64], tau_e: &DVector<f64>) -> (DVector<f64>, Vec<f64>) {
    let z = vec![0.0; m.nq()];
    update(m, d, q, &z).unwrap();
    joint_jacobians(m, d);
    lumped_dynamics(m, d, &z);
    passive_jacobian(m, d);
    let f = d.j_p.transpose().lu().solve(&(&d.c_t - tau_e)).unwrap();
    let na = m.force_axes.len();
    let mut world = vec![0.0; 3 * m.n_drones()];
    for i in 0..m.n_drones() {
        for (a, &axis) in m.force_axes.iter().enumerate() {
            world[3 * i + axis] = f[i * na + a];
        }
    }
    (f, world)
}

struct Run {
    /// `(t, estimate)` per tick.
    samples: Vec<(f64, Vec<f64>)>,
}

/// Flies `t_end` seconds at 1 kHz (4 RK4 substeps per tick) with `τ_e(t)`.
fn fly(m: &Model, gain: f64, t_end: f64, dt: f64, tau_e: &dyn Fn(f64) -> DVector<f64>) -> Run {
    let mut d = Data::new(m);
    let (mut q, mut qd) = start(m);
    let (f, world) = hover_forces(m, &mut d, &q);
    let p = WrenchObserverParams {
        gain,
        ..WrenchObserverParams::DEFAULT
    };
    let mut s = WrenchObserverState::new(m);
    wrench_observer::step(&p, m, &mut s, &q, &qd, &world, &[], dt).unwrap();
    let mut samples = vec![(0.0, s.external().to_vec())];
    let n = (t_end / dt).round() as usize;
    for k in 0..n {
        let te = tau_e(k as f64 * dt); // held over the tick (zero-order hold)
        for _ in 0..4 {
            rk4(m, &mut d, &mut q, &mut qd, &f, &te, dt / 4.0);
        }
        let est = wrench_observer::step(&p, m, &mut s, &q, &qd, &world, &[], dt).unwrap();
        samples.push(((k + 1) as f64 * dt, est.to_vec()));
    }
    Run { samples }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A generalized force of a few newtons on every coordinate of `q_p`.
fn some_force(m: &Model) -> DVector<f64> {
    let pattern = [5.0, -3.0, 4.0, 0.6, -0.8, 0.5, 0.3, -0.2, 0.4];
    DVector::from_iterator(m.np(), (0..m.np()).map(|k| pattern[k % pattern.len()]))
}

#[test]
fn no_external_force_gives_a_zero_estimate() {
    for name in ["three_drones", "two_drones_sim"] {
        let m = robot(name);
        let mut w = vec![];
        for dt in [1e-3, 5e-4] {
            let run = fly(&m, 15.0, 0.6, dt, &|_| DVector::zeros(m.np()));
            let worst = run.samples.iter().map(|(_, e)| norm(e)).fold(0.0, f64::max);
            eprintln!("{name} dt {dt}: moving, no external force: max |τ̂_e| {worst:.2e} N");
            w.push(worst);
        }
        // What is left is the trapezoidal integration of τ − β: second order in dt.
        let order = (w[0] / w[1]).log2();
        eprintln!("{name}: error order in dt {order:.2}");
        assert!(w[0] < 2e-3, "{name}: {w:?}");
        assert!((1.8..2.2).contains(&order), "{name}: order {order}");
    }
}

#[test]
fn constant_and_step_forces_follow_the_first_order_lag() {
    for name in ["three_drones", "two_drones_sim"] {
        let m = robot(name);
        let tau = some_force(&m);
        for gain in [15.0, 40.0] {
            // Constant from t = 0.
            let run = fly(&m, gain, 0.6, 1e-3, &|_| tau.clone());
            let mut worst: f64 = 0.0;
            let mut t63 = f64::NAN;
            for (t, e) in &run.samples {
                let expect = 1.0 - (-gain * t).exp();
                let err: Vec<f64> = e.iter().zip(tau.iter()).map(|(a, b)| a - b * expect).collect();
                worst = worst.max(norm(&err) / tau.norm());
                // Time constant: first sample where the projection on τ_e passes 1 − 1/e.
                let frac = e.iter().zip(tau.iter()).map(|(a, b)| a * b).sum::<f64>() / tau.norm_squared();
                if t63.is_nan() && frac >= 1.0 - (-1.0f64).exp() {
                    t63 = *t;
                }
            }
            let last = &run.samples.last().unwrap().1;
            let final_err = norm(&last.iter().zip(tau.iter()).map(|(a, b)| a - b).collect::<Vec<_>>()) / tau.norm();
            eprintln!(
                "{name} K_o {gain}: max |τ̂ − τ(1−e^(−Kt))|/|τ| {worst:.2e}, 63 % at {t63:.4} s (1/K_o = {:.4}), final rel. error {final_err:.2e}",
                1.0 / gain
            );
            assert!(worst < 2e-3, "{name} K_o {gain}: {worst}");
            assert!((t63 - 1.0 / gain).abs() <= 1.01e-3, "{name}: {t63}");
            assert!(final_err < 1.1 * (-gain * 0.6f64).exp() + 2e-3, "{name}: {final_err}");
            // Step at t_s = 0.2 s: zero before, the lag after.
            let ts = 0.2;
            let run = fly(&m, gain, 0.6, 1e-3, &|t| {
                if t >= ts - 1e-9 {
                    tau.clone()
                } else {
                    DVector::zeros(m.np())
                }
            });
            let mut worst: f64 = 0.0;
            for (t, e) in &run.samples {
                let expect = if *t > ts { 1.0 - (-gain * (t - ts)).exp() } else { 0.0 };
                let err: Vec<f64> = e.iter().zip(tau.iter()).map(|(a, b)| a - b * expect).collect();
                worst = worst.max(norm(&err) / tau.norm());
            }
            eprintln!("{name} K_o {gain}: step at {ts} s, max rel. deviation from the lag {worst:.2e}");
            assert!(worst < 2e-3, "{name} step K_o {gain}: {worst}");
        }
    }
}

/// `J_bᵀ w` on `q_p` of wrench `w = [f; m]` at body point `point` at configuration `q`.
fn point_force(
    m: &Model,
    d: &mut Data,
    q: &[f64],
    body: usize,
    point: &Vector3<f64>,
    w: &DVector<f64>,
) -> DVector<f64> {
    fpr_core::kinematics::forward_kinematics(m, d, q).unwrap();
    let world = fpr_core::kinematics::body_point(d, body, point);
    let mut jac = DMatrix::zeros(6, m.nq());
    fpr_core::kinematics::point_jacobian(m, d, body, &world, &mut jac);
    let full = jac.transpose() * w;
    DVector::from_iterator(m.np(), m.passive_coordinates.iter().map(|&c| full[c]))
}

#[test]
fn wrench_at_a_point_recovers_a_push_on_the_platform() {
    // A world force and moment at a platform point (mapped to q_p by the point's
    // Jacobian), held by the drones (their thrusts balance gravity and the push: the robot
    // stays still, as against a wall), come back from the estimate.
    let m = robot("three_drones");
    let body = m.body_index("P").expect("three_drones has a platform `P`");
    let point = Vector3::new(0.1, -0.05, 0.02);
    let (f, mo) = (Vector3::new(3.0, -4.0, 1.0), Vector3::new(0.2, 0.1, -0.3));
    let w = DVector::from_column_slice(&[f[0], f[1], f[2], mo[0], mo[1], mo[2]]);
    let (gain, dt, t_end) = (40.0, 1e-3, 0.3);
    let mut d = Data::new(&m);
    let (mut q, _) = start(&m);
    let mut qd = vec![0.0; m.nq()];
    let tau = point_force(&m, &mut d, &q, body, &point, &w);
    let (fh, wh) = hold_forces(&m, &mut d, &q, &tau);
    let q0 = q.clone();
    let p = WrenchObserverParams {
        gain,
        ..WrenchObserverParams::DEFAULT
    };
    let mut s = WrenchObserverState::new(&m);
    assert_eq!(
        wrench_observer::wrench_at(&m, &mut s, body, &point),
        Err(WrenchObserverError::NotStarted)
    );
    wrench_observer::step(&p, &m, &mut s, &q, &qd, &wh, &[], dt).unwrap();
    for _ in 0..(t_end / dt).round() as usize {
        for _ in 0..4 {
            rk4(&m, &mut d, &mut q, &mut qd, &fh, &tau, dt / 4.0);
        }
        wrench_observer::step(&p, &m, &mut s, &q, &qd, &wh, &[], dt).unwrap();
    }
    let moved = q.iter().zip(&q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved < 1e-9, "the held robot moved by {moved}");
    let pw = wrench_observer::wrench_at(&m, &mut s, body, &point).unwrap();
    let lag = 1.0 - (-gain * t_end).exp();
    let (ef, em) = (
        (pw.force - f * lag).norm() / f.norm(),
        (pw.moment - mo * lag).norm() / mo.norm(),
    );
    eprintln!(
        "wrench at a platform point after {t_end} s: force {:?} (true {:?}·{lag:.6}), moment {:?}, rank {}, residual {:.2e}, rel. errors {ef:.1e} {em:.1e}",
        pw.force.as_slice(),
        f.as_slice(),
        pw.moment.as_slice(),
        pw.rank,
        pw.residual
    );
    assert_eq!(pw.rank, 6);
    assert!(pw.residual < 1e-2, "{}", pw.residual);
    assert!(ef < 1e-6 && em < 1e-6, "{ef} {em}");
    let nb = m.bodies.len();
    assert_eq!(
        wrench_observer::wrench_at(&m, &mut s, nb, &point),
        Err(WrenchObserverError::UnknownBody(nb, nb))
    );
}

#[test]
fn ticks_do_not_allocate_and_bad_input_is_refused() {
    for name in ["three_drones", "two_drones_sim"] {
        let m = robot(name);
        let mut d = Data::new(&m);
        let (q, qd) = start(&m);
        let (_, world) = hover_forces(&m, &mut d, &q);
        let p = WrenchObserverParams::DEFAULT;
        let mut s = WrenchObserverState::new(&m);
        let n = allocations(|| {
            for _ in 0..10 {
                wrench_observer::step(&p, &m, &mut s, &q, &qd, &world, &[], 1e-3).unwrap();
            }
            std::hint::black_box(wrench_observer::wrench_at(&m, &mut s, 1, &Vector3::zeros()).unwrap());
        });
        assert_eq!(n, 0, "{name}: {n} allocations");
        let before = s.external().to_vec();
        let bad = |r: Result<&[f64], WrenchObserverError>| r.map(|x| x.to_vec()).unwrap_err();
        let e = bad(wrench_observer::step(&p, &m, &mut s, &q[1..], &qd, &world, &[], 1e-3));
        assert!(e.to_string().contains("`q` has length"), "{e}");
        let e = bad(wrench_observer::step(&p, &m, &mut s, &q, &qd, &world[1..], &[], 1e-3));
        assert!(e.to_string().contains("`forces`"), "{e}");
        let e = bad(wrench_observer::step(&p, &m, &mut s, &q, &qd, &world, &[], 0.0));
        assert_eq!(e, WrenchObserverError::TimeStep(0.0));
        let mut nan = qd.clone();
        nan[0] = f64::NAN;
        let e = bad(wrench_observer::step(&p, &m, &mut s, &q, &nan, &world, &[], 1e-3));
        assert_eq!(e, WrenchObserverError::NonFinite("qd"));
        let e = bad(wrench_observer::step(
            &WrenchObserverParams {
                gain: -1.0,
                ..WrenchObserverParams::DEFAULT
            },
            &m,
            &mut s,
            &q,
            &qd,
            &world,
            &[],
            1e-3,
        ));
        assert!(e.to_string().contains("K_o = -1"), "{e}");
        assert_eq!(s.external(), &before[..], "a refused tick changed the state");
        let full = WrenchObserverParams {
            model: ObserverModel::Full,
            ..WrenchObserverParams::DEFAULT
        };
        let moments = vec![0.0; world.len()];
        let e = wrench_observer::step(&full, &m, &mut s, &q, &qd, &world, &moments, 1e-3).map(|x| x.to_vec());
        if m.n_spherical() > 0 {
            assert_eq!(e, Err(WrenchObserverError::FullModelSphericalDrone));
        } else {
            let e = bad(wrench_observer::step(&full, &m, &mut s, &q, &qd, &world, &[], 1e-3));
            assert!(e.to_string().contains("`moments`"), "{e}");
            let n = allocations(|| {
                for _ in 0..10 {
                    wrench_observer::step(&full, &m, &mut s, &q, &qd, &world, &moments, 1e-3).unwrap();
                }
                std::hint::black_box(wrench_observer::wrench_at(&m, &mut s, 1, &Vector3::zeros()).unwrap());
            });
            assert_eq!(n, 0, "{name}, full model: {n} allocations");
            assert_eq!(s.external().len(), m.nq());
        }
        s.reset();
        assert!(!s.started() && s.external().iter().all(|x| *x == 0.0));
    }
}

/// The full tree (E3.40) of the two-drone robot integrated by RK4 on all of `q`, rotor
/// forces and moments at each rotor frame `D` held per tick, a step `τ_e` on every
/// coordinate: the full-model observer follows the lag (the decoupled one could not:
/// the drones' centres of mass are 25 cm from their pivots).
#[test]
fn full_model_observer_follows_a_step_on_the_whole_tree() {
    use fpr_core::full_model;
    let m = robot("two_drones_sim");
    let (nq, nd) = (m.nq(), m.n_drones());
    let (mut q, _) = start(&m);
    let mut qd: Vec<f64> = (0..nq)
        .map(|k| [0.3, -0.2, 0.25, 0.4, -0.3, 0.5, 0.7, -0.4, 0.6, -0.5][k % 10])
        .collect();
    let mut d = Data::new(&m);
    // Constant rotor wrenches: each drone's weight share along z_d, a small moment.
    let fz = [14.0, 13.0];
    let mz = [Vector3::new(0.05, -0.02, 0.01), Vector3::new(-0.03, 0.04, 0.0)];
    let (gain, dt, ts, t_end) = (15.0, 1e-3, 0.1, 0.5);
    let tau: DVector<f64> = DVector::from_iterator(
        nq,
        (0..nq).map(|k| [2.0, -1.0, 3.0, 0.4, -0.3, 0.2, 0.5, -0.6, 0.3, 0.2][k % 10]),
    );
    let wrench_world = |d: &mut Data, q: &[f64]| {
        fpr_core::kinematics::forward_kinematics(&m, d, q).unwrap();
        let mut f = vec![0.0; 3 * nd];
        let mut mo = vec![0.0; 3 * nd];
        for i in 0..nd {
            let (r, _) = full_model::rotor_frame(&m, d, i).unwrap();
            let z = r.column(2) * fz[i];
            let mw = r * mz[i];
            f[3 * i..3 * i + 3].copy_from_slice(z.as_slice());
            mo[3 * i..3 * i + 3].copy_from_slice(mw.as_slice());
        }
        (f, mo)
    };
    let accel = |d: &mut Data, q: &[f64], qd: &[f64], f: &[f64], mo: &[f64], te: &DVector<f64>| {
        full_model::evaluate(&m, d, q, qd).unwrap();
        let mut rhs = te - &d.c;
        let mut jac = DMatrix::zeros(6, nq);
        for i in 0..nd {
            let (_, dw) = full_model::rotor_frame(&m, d, i).unwrap();
            let fpr_core::model::Attachment::Rigid { body, .. } = m.drones[i].attachment else {
                unreachable!()
            };
            fpr_core::kinematics::point_jacobian(&m, d, body, &dw, &mut jac);
            let w = DVector::from_column_slice(&[
                f[3 * i],
                f[3 * i + 1],
                f[3 * i + 2],
                mo[3 * i],
                mo[3 * i + 1],
                mo[3 * i + 2],
            ]);
            rhs += jac.transpose() * w;
        }
        d.m.clone().lu().solve(&rhs).unwrap()
    };
    let p = WrenchObserverParams {
        gain,
        model: ObserverModel::Full,
    };
    let mut s = WrenchObserverState::new(&m);
    let (mut f, mut mo) = wrench_world(&mut d, &q);
    wrench_observer::step(&p, &m, &mut s, &q, &qd, &f, &mo, dt).unwrap();
    let mut worst: f64 = 0.0;
    for k in 0..(t_end / dt).round() as usize {
        let te = if k as f64 * dt >= ts - 1e-9 {
            tau.clone()
        } else {
            DVector::zeros(nq)
        };
        // The wrenches held over the tick are those at its start (drone attitudes then).
        let (fk, mk) = (f.clone(), mo.clone());
        let h = dt / 4.0;
        for _ in 0..4 {
            let add = |a: &[f64], b: &DVector<f64>, c: f64| {
                a.iter().zip(b.iter()).map(|(x, y)| x + c * y).collect::<Vec<_>>()
            };
            let v0 = DVector::from_column_slice(&qd);
            let a1 = accel(&mut d, &q, &qd, &fk, &mk, &te);
            let (q2, v2) = (add(&q, &v0, h / 2.0), add(&qd, &a1, h / 2.0));
            let a2 = accel(&mut d, &q2, &v2, &fk, &mk, &te);
            let v2v = DVector::from_column_slice(&v2);
            let (q3, v3) = (add(&q, &v2v, h / 2.0), add(&qd, &a2, h / 2.0));
            let a3 = accel(&mut d, &q3, &v3, &fk, &mk, &te);
            let v3v = DVector::from_column_slice(&v3);
            let (q4, v4) = (add(&q, &v3v, h), add(&qd, &a3, h));
            let a4 = accel(&mut d, &q4, &v4, &fk, &mk, &te);
            let v4v = DVector::from_column_slice(&v4);
            for c in 0..nq {
                q[c] += h / 6.0 * (v0[c] + 2.0 * v2v[c] + 2.0 * v3v[c] + v4v[c]);
                qd[c] += h / 6.0 * (a1[c] + 2.0 * a2[c] + 2.0 * a3[c] + a4[c]);
            }
        }
        // The observer is told the wrench of the tick at its end's pose for the Jacobian
        // and at the start's for the direction: give it the start's (what was applied).
        let est = wrench_observer::step(&p, &m, &mut s, &q, &qd, &fk, &mk, dt)
            .unwrap()
            .to_vec();
        let t = (k + 1) as f64 * dt;
        let lag = if t > ts { 1.0 - (-gain * (t - ts)).exp() } else { 0.0 };
        let err: Vec<f64> = est.iter().zip(tau.iter()).map(|(a, b)| a - b * lag).collect();
        worst = worst.max(norm(&err) / tau.norm());
        (f, mo) = wrench_world(&mut d, &q);
    }
    eprintln!("two_drones_sim, full model, K_o {gain}: step at {ts} s, max rel. deviation from the lag {worst:.2e}");
    assert!(worst < 5e-3, "{worst}");
}
