//! The chapter-2 cascade controller on the exact model of the three-drone robot.

mod common;
use common::{Rng, data, robot};
use fpr_core::allocation::wrench;
use fpr_core::control::adaptive::AdaptiveParams;
use fpr_core::control::cascade::{self, CascadeEstimate, CascadeParams, CascadeSetpoint, CascadeState, OuterLaw};
use fpr_core::control::rotor_command::rotor_speeds;
use fpr_core::control::sliding_mode::{self, SlidingModeParams, SlidingModeState};
use fpr_core::control::thrust_direction::thrust_direction;
use fpr_core::rotation::bryant_xyz;
use fpr_core::{Data, Model, attitude, decoupled};
use nalgebra::{DVector, Matrix3, Rotation3, Vector3, Vector4};

/// Exact decoupled plant (E2.24 + E2.22) driven by rotor speeds; `kt_scale[i]` is the
/// true thrust coefficient over the model's (the controller's estimate).
struct Plant {
    q: Vec<f64>,
    qd: Vec<f64>,
    eta: Vec<f64>,
    eta_d: Vec<f64>,
    kt_scale: Vec<f64>,
}

impl Plant {
    fn accel(&self, m: &Model, d: &mut Data, x: &[Vec<f64>; 4], omega: &[[f64; 4]]) -> [Vec<f64>; 2] {
        decoupled::evaluate(m, d, &x[0], &x[1], &x[2], &x[3]).unwrap();
        let n = m.n_drones();
        let mut f = DVector::zeros(n);
        let mut mom = DVector::zeros(3 * n);
        for i in 0..n {
            let om2 = Vector4::from_iterator(omega[i].iter().map(|w| w * w));
            let w = wrench(&m.drones[i].rotors, &om2);
            f[i] = w[2] * self.kt_scale[i];
            for k in 0..3 {
                // Roll/pitch moments scale with k_t too; yaw drag with k_d (unchanged).
                mom[3 * i + k] = w[3 + k] * if k < 2 { self.kt_scale[i] } else { 1.0 };
            }
        }
        let qdd = d
            .m_t
            .clone()
            .cholesky()
            .unwrap()
            .solve(&(d.j_p.transpose() * (&d.r_r * f) - &d.c_t));
        let etadd = d.m_a.clone().lu().solve(&(mom - &d.c_a)).unwrap();
        [qdd.as_slice().to_vec(), etadd.as_slice().to_vec()]
    }

    /// RK4 over `dt` with rotor speeds held.
    fn step(&mut self, m: &Model, d: &mut Data, omega: &[[f64; 4]], dt: f64) {
        let x0 = [self.q.clone(), self.qd.clone(), self.eta.clone(), self.eta_d.clone()];
        let add = |x: &[Vec<f64>; 4], k: &[Vec<f64>; 4], h: f64| -> [Vec<f64>; 4] {
            core::array::from_fn(|j| x[j].iter().zip(&k[j]).map(|(a, b)| a + h * b).collect())
        };
        let deriv = |x: &[Vec<f64>; 4], d: &mut Data| -> [Vec<f64>; 4] {
            let [qdd, edd] = self.accel(m, d, x, omega);
            [x[1].clone(), qdd, x[3].clone(), edd]
        };
        let k1 = deriv(&x0, d);
        let k2 = deriv(&add(&x0, &k1, dt / 2.0), d);
        let k3 = deriv(&add(&x0, &k2, dt / 2.0), d);
        let k4 = deriv(&add(&x0, &k3, dt), d);
        let x: [Vec<f64>; 4] = core::array::from_fn(|j| {
            (0..x0[j].len())
                .map(|i| x0[j][i] + dt / 6.0 * (k1[j][i] + 2.0 * k2[j][i] + 2.0 * k3[j][i] + k4[j][i]))
                .collect()
        });
        [self.q, self.qd, self.eta, self.eta_d] = x;
    }
}

fn hover_setpoint(q: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    (q.to_vec(), vec![0.0; q.len()], vec![0.0; q.len()])
}

#[test]
fn e2_32_reproduces_the_desired_force_exactly() {
    let mut rng = Rng(101);
    for _ in 0..1000 {
        let nu = [rng.next() * 20.0, rng.next() * 20.0, 5.0 + 30.0 * (rng.next() + 1.0)];
        let td = thrust_direction(nu, 1.0);
        assert!(!td.vertical_clamped);
        let z = bryant_xyz(&Vector3::new(td.phi, td.theta, rng.next() * 3.0))
            .column(2)
            .into_owned()
            * td.thrust;
        for k in 0..3 {
            assert!((z[k] - nu[k]).abs() < 1e-12 * td.thrust, "{z} vs {nu:?}");
        }
    }
    // A downward request is tilted back to the minimum vertical force and flagged.
    let td = thrust_direction([1.0, 0.0, -5.0], 2.0);
    assert!(td.vertical_clamped && td.thrust > 0.0 && td.theta.is_finite());
}

#[test]
fn with_a_perfect_model_the_outer_loop_yields_qdd_p_equal_nu_p() {
    let m = robot("three_drones");
    let p = CascadeParams::thesis(&m, 1e-3).unwrap();
    let mut s = CascadeState::new(&m);
    let mut d = data(&m);
    let mut rng = Rng(7);
    for _ in 0..50 {
        let q: Vec<f64> = (0..9)
            .map(|k| {
                if k < 6 {
                    rng.next() * 0.3
                } else {
                    -0.3 - 0.5 * (rng.next() + 1.0)
                }
            })
            .collect();
        let qd = rng.vec(9, 0.5);
        let eta = rng.vec(9, 0.2);
        let eta_d = rng.vec(9, 0.3);
        let (mut qr, qdr, qddr) = hover_setpoint(&q);
        for v in qr.iter_mut() {
            *v += 0.05 * rng.next();
        }
        let psi = [0.1, -0.2, 0.3];
        let z3 = [0.0; 3];
        s.reset();
        let flags = cascade::step(
            &p,
            &m,
            &mut s,
            &CascadeSetpoint {
                q: &qr,
                qd: &qdr,
                qdd: &qddr,
                psi: &psi,
                psi_d: &z3,
                psi_dd: &z3,
            },
            &CascadeEstimate {
                q: &q,
                qd: &qd,
                eta: &eta,
                eta_dot: &eta_d,
            },
            1e-3,
        );
        assert!(!flags.invalid_input && !flags.vertical_thrust_clamped);
        // Drones at the desired (unfiltered) attitude with the desired thrust.
        let eta_des = s.status.qa_desired_raw.clone();
        decoupled::evaluate(&m, &mut d, &q, &qd, &eta_des, &eta_d).unwrap();
        let f = DVector::from_column_slice(&s.status.thrust_desired);
        let qdd = d
            .m_t
            .clone()
            .cholesky()
            .unwrap()
            .solve(&(d.j_p.transpose() * (&d.r_r * f) - &d.c_t));
        for k in 0..9 {
            assert!(
                (qdd[k] - s.status.nu_p[k]).abs() < 1e-9 * (1.0 + s.status.nu_p[k].abs()),
                "q̈_p[{k}] {} vs ν_p {}",
                qdd[k],
                s.status.nu_p[k]
            );
        }
        // ν_p is the PID law of E2.35 (first tick: ∫e = e dt).
        for k in 0..9 {
            let e = q[k] - qr[k];
            let expect = -4.0 * e - 4.0 * qd[k] - 1.0 * e * 1e-3;
            assert!((s.status.nu_p[k] - expect).abs() < 1e-12);
        }
    }
}

/// Body angular velocity of Bryant angles `R = R_x(φ) R_y(θ) R_z(ψ)` from their rates,
/// written here from the rotation matrices (not the crate's `bryant_t`):
/// `ω = R_zᵀ R_yᵀ [φ̇ 0 0]ᵀ + R_zᵀ [0 θ̇ 0]ᵀ + [0 0 ψ̇]ᵀ`, as the matrix of that map.
fn body_rate_map(eta: &[f64]) -> Matrix3<f64> {
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), eta[1]);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), eta[2]);
    let c0 = (rz.inverse() * ry.inverse()) * Vector3::x();
    let c1 = rz.inverse() * Vector3::y();
    Matrix3::from_columns(&[c0, c1, Vector3::z()])
}

/// Bryant angles of `R = R_x(φ) R_y(θ) R_z(ψ)` (|θ| < π/2).
fn bryant_angles(r: &Matrix3<f64>) -> [f64; 3] {
    [
        (-r[(1, 2)]).atan2(r[(2, 2)]),
        r[(0, 2)].asin(),
        (-r[(0, 1)]).atan2(r[(0, 0)]),
    ]
}

#[test]
fn sliding_variable_decreases_outside_the_boundary_layer() {
    // The drones' attitudes integrated from Euler's equations `I ω̇ + ω × I ω = m` (body
    // frame, rotation matrices, not the code's angle model), under the moments
    // `m = M_a ν_a + c_a` the cascade would apply. A wrong `M_a` or `c_a` makes the
    // realised `η̈` differ from `ν_a` (checked every step) and the sliding variable
    // misbehave.
    let m = robot("three_drones");
    let mut d = data(&m);
    let p = SlidingModeParams::uniform(9, 15.0, 0.0, 15.0, 1.0);
    let mut s = SlidingModeState::new(9);
    let inertia: Vec<Matrix3<f64>> = m
        .drones
        .iter()
        .map(|dr| match &dr.attachment {
            fpr_core::model::Attachment::Spherical { inertia } => *inertia,
            _ => panic!("three_drones has spherical drones"),
        })
        .collect();
    let eta0 = [0.6, -0.5, 0.8, 0.3, 0.2, -0.4, -0.2, 0.1, 0.5];
    let rate0 = [3.0, -2.0, 1.0, -1.0, 0.5, 2.0, 0.0, 1.5, -1.0];
    // Plant state per drone: R = R_x R_y R_z and body ω.
    let mut rot: Vec<Matrix3<f64>> = (0..3)
        .map(|i| {
            (Rotation3::from_axis_angle(&Vector3::x_axis(), eta0[3 * i])
                * Rotation3::from_axis_angle(&Vector3::y_axis(), eta0[3 * i + 1])
                * Rotation3::from_axis_angle(&Vector3::z_axis(), eta0[3 * i + 2]))
            .into_inner()
        })
        .collect();
    let mut omega: Vec<Vector3<f64>> = (0..3)
        .map(|i| body_rate_map(&eta0[3 * i..3 * i + 3]) * Vector3::from_column_slice(&rate0[3 * i..3 * i + 3]))
        .collect();
    let dt = 1e-4;
    let (mut sigma, mut nu) = (vec![0.0; 9], vec![0.0; 9]);
    let mut prev = [f64::INFINITY; 9];
    let mut entered = [false; 9];
    let mut prev_rate: Option<(Vec<f64>, Vec<f64>)> = None;
    let mut worst_accel: f64 = 0.0;
    let (mut eta, mut eta_d) = (vec![0.0; 9], vec![0.0; 9]);
    for step in 0..20000 {
        // Angles and their rates measured from the plant.
        for i in 0..3 {
            let e = bryant_angles(&rot[i]);
            let ed = body_rate_map(&e).try_inverse().unwrap() * omega[i];
            eta[3 * i..3 * i + 3].copy_from_slice(&e);
            eta_d[3 * i..3 * i + 3].copy_from_slice(ed.as_slice());
        }
        // The realised η̈ of the last step against the ν it was commanded with.
        if let Some((rate, nu_prev)) = &prev_rate {
            for k in 0..9 {
                let a = (eta_d[k] - rate[k]) / dt;
                worst_accel = worst_accel.max((a - nu_prev[k]).abs() / (1.0 + nu_prev[k].abs()));
            }
        }
        let zero = vec![0.0; 9];
        sliding_mode::step(&p, &mut s, 0, &eta, &eta_d, &zero, dt, &mut sigma, &mut nu);
        for k in 0..9 {
            if sigma[k].abs() > 1.0 {
                assert!(!entered[k], "σ_{k} left the boundary layer at step {step}");
                assert!(
                    sigma[k].abs() < prev[k] + 1e-9,
                    "σ_{k} grew outside the layer: {} -> {}",
                    prev[k],
                    sigma[k]
                );
            } else {
                entered[k] = true;
            }
            prev[k] = sigma[k].abs();
        }
        // m = M_a ν_a + c_a (the code's inverse model) into Euler's equations.
        attitude::attitude_dynamics(&m, &mut d, &eta, &eta_d).unwrap();
        let mom = &d.m_a * DVector::from_column_slice(&nu) + &d.c_a;
        prev_rate = Some((eta_d.clone(), nu.clone()));
        for i in 0..3 {
            let mi = Vector3::new(mom[3 * i], mom[3 * i + 1], mom[3 * i + 2]);
            let w = omega[i];
            let wd = inertia[i].try_inverse().unwrap() * (mi - w.cross(&(inertia[i] * w)));
            // Midpoint rotation update with the mean rate (second order).
            let w_new = w + wd * dt;
            rot[i] *= Rotation3::new(0.5 * (w + w_new) * dt).into_inner();
            omega[i] = w_new;
        }
    }
    assert!(entered.iter().all(|x| *x), "{entered:?}");
    assert!(eta.iter().all(|x| x.abs() < 1e-3), "{eta:?}");
    // First-order differences over 0.1 ms: η̈ = ν_a to about dt · (jerk of η).
    assert!(
        worst_accel < 2e-2,
        "realised η̈ differs from ν_a by {worst_accel} (relative)"
    );
}

/// Closed loop on the exact model from an off-equilibrium start (drones level, as in §3.1.3).
fn fly(m: &Model, p: &CascadeParams, kt_scale: f64, seconds: f64, excite: bool) -> (Plant, CascadeState, Vec<f64>) {
    let mut s = CascadeState::new(m);
    let mut d = data(m);
    let q0 = vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5];
    let mut plant = Plant {
        q: q0.clone(),
        qd: vec![0.0; 9],
        eta: vec![0.0; 9],
        eta_d: vec![0.0; 9],
        kt_scale: vec![kt_scale; 3],
    };
    // Off equilibrium: leg 1 displaced by 0.1 rad and every drone tilted 0.15 rad away
    // from the static-balance attitude (level drones cannot hold this configuration:
    // the platform would fall while they tilt).
    let z9 = vec![0.0; 9];
    let z3 = [0.0; 3];
    let (qr, qdr, qddr) = hover_setpoint(&q0);
    cascade::step(
        p,
        m,
        &mut s,
        &CascadeSetpoint {
            q: &qr,
            qd: &qdr,
            qdd: &qddr,
            psi: &z3,
            psi_d: &z3,
            psi_dd: &z3,
        },
        &CascadeEstimate {
            q: &q0,
            qd: &z9,
            eta: &z9,
            eta_dot: &z9,
        },
        1e-3,
    );
    for k in 0..9 {
        plant.eta[k] = s.status.qa_desired_raw[k] + if k % 3 == 2 { 0.2 } else { 0.15 };
    }
    s.reset();
    plant.q[6] = -0.4;
    let dt = 1e-3;
    let mut max_err = vec![0.0f64; 9];
    for k in 0..(seconds / dt) as usize {
        let t = k as f64 * dt;
        let (mut qr, mut qdr, mut qddr) = hover_setpoint(&q0);
        if excite {
            // Persistent excitation: slow vertical and lateral oscillation.
            let w = 1.5;
            qr[2] += 0.2 * (w * t).sin();
            qdr[2] = 0.2 * w * (w * t).cos();
            qddr[2] = -0.2 * w * w * (w * t).sin();
            qr[0] += 0.2 * (0.7 * t).sin();
            qdr[0] = 0.14 * (0.7 * t).cos();
            qddr[0] = -0.098 * (0.7 * t).sin();
        }
        let flags = cascade::step(
            p,
            m,
            &mut s,
            &CascadeSetpoint {
                q: &qr,
                qd: &qdr,
                qdd: &qddr,
                psi: &z3,
                psi_d: &z3,
                psi_dd: &z3,
            },
            &CascadeEstimate {
                q: &plant.q,
                qd: &plant.qd,
                eta: &plant.eta,
                eta_dot: &plant.eta_d,
            },
            dt,
        );
        assert!(!flags.invalid_input);
        let omega: Vec<[f64; 4]> = s.rotor_speeds().collect();
        for w in &omega {
            for x in w {
                assert!(*x >= 100.0 - 1e-9 && *x <= 1000.0 + 1e-9 && x.is_finite());
            }
        }
        plant.step(m, &mut d, &omega, dt);
        if t > seconds - 2.0 {
            for j in 0..9 {
                max_err[j] = max_err[j].max((plant.q[j] - qr[j]).abs());
            }
        }
    }
    (plant, s, max_err)
}

#[test]
fn cascade_stabilises_the_three_drone_robot_from_off_equilibrium() {
    let m = robot("three_drones");
    let p = CascadeParams::thesis(&m, 1e-3).unwrap();
    let (plant, _, err) = fly(&m, &p, 1.0, 20.0, false);
    for (j, e) in err.iter().enumerate() {
        assert!(
            *e < 1e-3,
            "coordinate {j}: |e| up to {e} over the last 2 s ({:?})",
            plant.q
        );
    }
}

#[test]
fn adaptive_law_recovers_a_20_percent_thrust_error() {
    let m = robot("three_drones");
    let mut p = CascadeParams::thesis(&m, 1e-3).unwrap();
    p.outer = OuterLaw::Adaptive(AdaptiveParams {
        gamma: 0.5,
        ..AdaptiveParams::thesis()
    });
    let (_, s, err) = fly(&m, &p, 0.8, 40.0, true);
    for (i, a) in s.status.alpha_hat.iter().enumerate() {
        assert!((a - 0.8).abs() < 0.02, "α̂_{i} = {a}, true 0.8");
    }
    for (j, e) in err.iter().enumerate() {
        assert!(*e < 0.05, "coordinate {j}: tracking error {e} while adapting");
    }
}

#[test]
fn rotor_commands_respect_limits_and_priorities() {
    let m = robot("three_drones");
    let r = &m.drones[0].rotors;
    let mut rng = Rng(17);
    for _ in 0..2000 {
        let f = 70.0 * (rng.next() + 1.0);
        let mo = Vector3::new(rng.next() * 3.0, rng.next() * 3.0, rng.next() * 1.0);
        let c = rotor_speeds(r, f, &mo);
        for w in c.omega {
            assert!((100.0 - 1e-9..=1000.0 + 1e-9).contains(&w));
        }
        // Produced wrench equals the reported one.
        let om2 = Vector4::from_iterator(c.omega.iter().map(|w| w * w));
        let wr = wrench(r, &om2);
        assert!((wr[2] - c.thrust).abs() < 1e-9 * c.thrust);
        for k in 0..3 {
            assert!(
                (wr[3 + k] - c.moment[k]).abs() < 1e-9 * (1.0 + c.moment[k].abs()),
                "{wr} vs {:?}",
                c.moment
            );
        }
        // Thrust kept whenever feasible; moments scaled, direction preserved.
        let (fmin, fmax) = (4.0 * 1.5e-5 * 1e4, 4.0 * 1.5e-5 * 1e6);
        if f >= fmin && f <= fmax {
            assert!(!c.thrust_clamped && (c.thrust - f).abs() < 1e-9 * f);
        }
        assert!((c.moment[0] * mo[1] - c.moment[1] * mo[0]).abs() < 1e-9);
        assert!(c.yaw_scale <= 1.0 && c.tilt_scale <= 1.0 && c.yaw_scale >= 0.0);
        // Priorities: the tilt scale is the largest feasible with no yaw moment, and
        // the yaw scale the largest feasible on top of it (1 % more breaks a limit).
        let feasible = |tilt: f64, yaw: f64| {
            let o = fpr_core::allocation::omega_squared(
                r,
                c.thrust,
                &Vector3::new(mo[0] * tilt, mo[1] * tilt, mo[2] * yaw),
            );
            o.iter().all(|x| (1e4 - 1e-6..=1e6 + 1e-6).contains(x))
        };
        assert!(feasible(c.tilt_scale, 0.0) && feasible(c.tilt_scale, c.yaw_scale));
        if c.tilt_scale < 1.0 {
            assert!(!feasible(c.tilt_scale * 1.01 + 1e-6, 0.0), "tilt could be larger");
        }
        if c.yaw_scale < 1.0 {
            assert!(
                !feasible(c.tilt_scale, c.yaw_scale * 1.01 + 1e-6),
                "yaw could be larger"
            );
        }
    }
    let c = rotor_speeds(r, f64::NAN, &Vector3::zeros());
    assert_eq!(c.omega, [100.0; 4]);
}

#[test]
fn invalid_inputs_hold_the_last_command_and_are_flagged() {
    let m = robot("three_drones");
    let p = CascadeParams::thesis(&m, 1e-3).unwrap();
    let mut s = CascadeState::new(&m);
    let q = vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5];
    let z9 = vec![0.0; 9];
    let z3 = [0.0; 3];
    let sp = CascadeSetpoint {
        q: &q,
        qd: &z9,
        qdd: &z9,
        psi: &z3,
        psi_d: &z3,
        psi_dd: &z3,
    };
    let est = CascadeEstimate {
        q: &q,
        qd: &z9,
        eta: &z9,
        eta_dot: &z9,
    };
    // Before any valid tick: idle.
    let mut bad_q = q.clone();
    bad_q[2] = f64::NAN;
    let f = cascade::step(&p, &m, &mut s, &sp, &CascadeEstimate { q: &bad_q, ..est }, 1e-3);
    assert!(f.invalid_input);
    assert!(s.rotor_speeds().all(|w| w == [100.0; 4]));
    cascade::step(&p, &m, &mut s, &sp, &est, 1e-3);
    let good: Vec<[f64; 4]> = s.rotor_speeds().collect();
    for (case, flags) in [
        (
            "nan",
            cascade::step(&p, &m, &mut s, &sp, &CascadeEstimate { q: &bad_q, ..est }, 1e-3),
        ),
        ("dt", cascade::step(&p, &m, &mut s, &sp, &est, 0.0)),
        (
            "len",
            cascade::step(&p, &m, &mut s, &CascadeSetpoint { q: &q[..8], ..sp }, &est, 1e-3),
        ),
        (
            "inf",
            cascade::step(
                &p,
                &m,
                &mut s,
                &CascadeSetpoint {
                    qdd: &[f64::INFINITY; 9],
                    ..sp
                },
                &est,
                1e-3,
            ),
        ),
    ] {
        assert!(flags.invalid_input, "{case}");
        assert_eq!(
            s.rotor_speeds().collect::<Vec<_>>(),
            good,
            "{case}: command must be held"
        );
    }
    // A setpoint outside the workspace is clamped and flagged.
    let mut pw = p.clone();
    pw.q_max[2] = 0.9;
    let f = cascade::step(&pw, &m, &mut s, &sp, &est, 1e-3);
    assert!(f.setpoint_clamped && !f.invalid_input);
    // A free fall request (q̈_z = −2g) needs downward forces: flagged, command finite.
    let mut qdd = z9.clone();
    qdd[2] = -20.0;
    let f = cascade::step(&p, &m, &mut s, &CascadeSetpoint { qdd: &qdd, ..sp }, &est, 1e-3);
    assert!(f.vertical_thrust_clamped);
    assert!(s.rotor_speeds().flatten().all(|w| w.is_finite()));
}
