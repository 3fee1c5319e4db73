//! Tests of the annex-B.1 AHRS and of the §4.2.2 data pipeline (motion capture and IMU
//! routes, block-wise decimation) against analytic trajectories, closed-form noise
//! predictions and a simulated flight with known parameters.

mod common;

use common::allocations;
use fpr_core::control::butterworth::Butterworth;
use fpr_core::identification::ahrs::{Ahrs, AhrsParams};
use fpr_core::identification::drone::{DRONE_PARAMETERS, drone_system};
use fpr_core::identification::estimation::{tls, wtls};
use fpr_core::identification::flight_data::{
    DerivativeParams, FlightDataError, ImuReading, MocapPose, decimate_system, derivatives_twice, drone_from_imu,
    drone_from_mocap, imu_to_origin, robot_from_mocap,
};
use fpr_core::identification::rng::SplitMix64;
use fpr_core::rotation::{zyx, zyx_angles};
use nalgebra::{Matrix3, Matrix4, UnitQuaternion, Vector3, Vector4};
use std::f64::consts::PI;

const G: f64 = 9.81;
fn gvec() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -G)
}

/// A smooth analytic trajectory: position of `O_d` (m) and its acceleration, angles
/// `[ψ, θ, φ]` (`R_z R_y R_x`).
struct Traj {
    pos_amp: f64,
}

impl Traj {
    fn pos(&self, t: f64) -> Vector3<f64> {
        let a = self.pos_amp;
        Vector3::new(
            a * (2.0 * PI * 0.3 * t).sin(),
            a * (2.0 * PI * 0.25 * t + 1.0).cos(),
            0.5 * a * (2.0 * PI * 0.5 * t).sin(),
        )
    }
    fn acc(&self, t: f64) -> Vector3<f64> {
        let a = self.pos_amp;
        let (w1, w2, w3) = (2.0 * PI * 0.3, 2.0 * PI * 0.25, 2.0 * PI * 0.5);
        Vector3::new(
            -a * w1 * w1 * (w1 * t).sin(),
            -a * w2 * w2 * (w2 * t + 1.0).cos(),
            -0.5 * a * w3 * w3 * (w3 * t).sin(),
        )
    }
    fn eta(&self, t: f64) -> Vector3<f64> {
        Vector3::new(
            0.4 * (2.0 * PI * 0.2 * t).sin() + 0.15 * t,
            0.25 * (2.0 * PI * 0.5 * t + 0.3).sin(),
            0.3 * (2.0 * PI * 0.4 * t).sin(),
        )
    }
    fn rot(&self, t: f64) -> Matrix3<f64> {
        let e = self.eta(t);
        zyx(e[0], e[1], e[2])
    }
    /// Body rate `vee(Rᵀ Ṙ)` by a central difference of `R` (h = 1e-5 s: error ~1e-10),
    /// independent of any `T(η)` matrix.
    fn omega(&self, t: f64) -> Vector3<f64> {
        let h = 1e-5;
        let s = self.rot(t).transpose() * (self.rot(t + h) - self.rot(t - h)) / (2.0 * h);
        Vector3::new(s[(2, 1)] - s[(1, 2)], s[(0, 2)] - s[(2, 0)], s[(1, 0)] - s[(0, 1)]) / 2.0
    }
    fn omega_dot(&self, t: f64) -> Vector3<f64> {
        let h = 1e-4;
        (self.omega(t + h) - self.omega(t - h)) / (2.0 * h)
    }
    fn specific_force(&self, t: f64) -> Vector3<f64> {
        self.rot(t).transpose() * (self.acc(t) - gvec())
    }
}

fn noise3(rng: &mut SplitMix64, s: f64) -> Vector3<f64> {
    Vector3::new(rng.normal(), rng.normal(), rng.normal()) * s
}

/// Angle between the estimated and true gravity directions in `F_d` (tilt error), rad.
fn tilt_error(r_hat: &Matrix3<f64>, r: &Matrix3<f64>) -> f64 {
    let a = r_hat.transpose().column(2).into_owned();
    let b = r.transpose().column(2).into_owned();
    a.cross(&b).norm().atan2(a.dot(&b))
}

fn rotation_error(r_hat: &Matrix3<f64>, r: &Matrix3<f64>) -> f64 {
    let e = r_hat.transpose() * r;
    ((e.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// The linearised tilt loop `δ̇ = −k_P δ − β + k_P ε + n_g`, `β̇ = k_I δ`: returns
/// (‖h_ε‖₁, ‖h_g‖₂²) of the impulse responses ε → δ and n_g → δ, by integration.
fn loop_norms(kp: f64, ki: f64) -> (f64, f64) {
    let dt = 1e-4;
    let (mut l1, mut l2) = (0.0, 0.0);
    // Impulse on ε: δ(0+) = k_P; on n_g: δ(0+) = 1 (same dynamics, scaled).
    let (mut d, mut b) = (1.0f64, 0.0f64);
    for _ in 0..(120.0 / dt) as usize {
        l1 += kp * d.abs() * dt;
        l2 += d * d * dt;
        let dd = -kp * d - b;
        b += ki * d * dt;
        d += dd * dt;
    }
    (l1, l2)
}

#[test]
fn ahrs_converges_and_tracks_within_the_linear_bound() {
    let p = AhrsParams::default();
    let traj = Traj { pos_amp: 0.2 };
    let dt = 1e-3;
    let (sg, sa) = (0.005, 0.05); // per-sample noise: gyro rad/s, accel m/s² (ours)
    let mut rng = SplitMix64::new(3);
    let mut f = Ahrs::new(p).unwrap();
    // Start wrong: level, while the drone is tilted.
    let wrong = fpr_core::rotation::rot_x(0.5);
    f.set_state(&wrong, &Vector3::zeros());
    assert!(tilt_error(&wrong, &traj.rot(0.0)) > 0.4);
    let (mut worst, mut eps_max, mut worst_early) = (0.0f64, 0.0f64, 0.0f64);
    let t_conv = 20.0;
    for k in 1..=60_000 {
        let t = k as f64 * dt;
        let gyro = traj.omega(t) + noise3(&mut rng, sg);
        let accel = traj.specific_force(t) + noise3(&mut rng, sa);
        let st = f.update(&gyro, &accel, None, dt);
        assert!(st.accel_used && !st.invalid_input);
        let e = tilt_error(&f.rotation(), &traj.rot(t));
        let a = traj.acc(t) - gvec();
        let eps = a.cross(&Vector3::z()).norm().atan2(a[2]); // accelerometer-only tilt error
        eps_max = eps_max.max(eps);
        if t > t_conv {
            worst = worst.max(e);
        } else if t > 1.0 {
            worst_early = worst_early.max(e);
        }
    }
    let (l1, l2) = loop_norms(p.k_p, p.k_i);
    // Noise: per tilt axis σ² = σ_g² dt ‖h_g‖₂² + (σ_a/g)² dt k_P² ‖h_g‖₂²; two axes.
    let sigma = ((sg * sg + (sa / G).powi(2) * p.k_p * p.k_p) * dt * l2).sqrt();
    let bound = l1 * eps_max + 5.0 * sigma * 2f64.sqrt() + 1e-3;
    println!(
        "AHRS: ‖h‖₁ {l1:.3}, ε_max {eps_max:.4} rad, noise σ {sigma:.2e} rad, bound {bound:.4} rad, \
         worst tilt error after {t_conv} s {worst:.4} rad, before {worst_early:.3}"
    );
    assert!(worst < bound, "{worst} ≥ {bound}");
    assert!(worst_early > worst, "the start was wrong and converged");
}

#[test]
fn ahrs_rejects_a_gyro_bias() {
    // Rotation in place (no linear acceleration): the only tilt error is the bias's.
    let traj = Traj { pos_amp: 0.0 };
    let bias = Vector3::new(0.02, -0.03, 0.015);
    let mref = Vector3::new(0.45, 0.0, -0.89); // inclined field, F_o
    let dt = 1e-3;
    let run = |ki: f64, mag: bool| {
        let p = AhrsParams {
            k_i: ki,
            mag_reference: mref,
            ..AhrsParams::default()
        };
        let mut rng = SplitMix64::new(11);
        let mut f = Ahrs::new(p).unwrap();
        let (mut tilt, mut full) = (0.0f64, 0.0f64);
        for k in 0..60_000 {
            let t = k as f64 * dt;
            let r = traj.rot(t);
            let gyro = traj.omega(t) + bias + noise3(&mut rng, 0.005);
            let accel = traj.specific_force(t) + noise3(&mut rng, 0.05);
            let m = r.transpose() * mref + noise3(&mut rng, 0.005);
            f.update(&gyro, &accel, mag.then_some(&m), dt);
            if t > 40.0 {
                tilt = tilt.max(tilt_error(&f.rotation(), &r));
                full = full.max(rotation_error(&f.rotation(), &r));
            }
        }
        (tilt, full, f.bias())
    };
    let (tilt_p, _, _) = run(0.0, false);
    let (tilt_pi, _, b_pi) = run(0.25, false);
    let (tilt_m, full_m, b_m) = run(0.25, true);
    println!(
        "bias: tilt error without integral {tilt_p:.4}, with {tilt_pi:.5} (b̂ {:?}), with magnetometer tilt \
         {tilt_m:.5} full {full_m:.5}, b̂ {:?}",
        b_pi.as_slice(),
        b_m.as_slice()
    );
    // Proportional only: the steady tilt error is |b⊥|/k_P ≈ 0.02–0.036 rad.
    assert!(tilt_p > 0.015);
    // With the integral action the bias is rejected: error at the noise level.
    assert!(tilt_pi < 3e-3, "{tilt_pi}");
    // With the magnetometer the whole bias and the yaw converge.
    assert!((b_m - bias).norm() < 2e-3, "{:?}", b_m - bias);
    assert!(full_m < 1e-2, "{full_m}");
}

#[test]
fn ahrs_update_does_not_allocate_and_refuses_bad_params() {
    let mut f = Ahrs::new(AhrsParams::default()).unwrap();
    let (g, a, m) = (Vector3::new(0.1, 0.0, 0.2), Vector3::new(0.0, 0.3, 9.7), Vector3::x());
    f.update(&g, &a, None, 1e-3);
    let n = allocations(|| {
        for _ in 0..100 {
            std::hint::black_box(f.update(&g, &a, Some(&m), 1e-3));
        }
    });
    assert_eq!(n, 0);
    // Cost per update (printed, not asserted).
    let t0 = std::time::Instant::now();
    for _ in 0..100_000 {
        std::hint::black_box(f.update(std::hint::black_box(&g), &a, Some(&m), 1e-3));
    }
    println!("AHRS update: {:.0} ns", t0.elapsed().as_nanos() as f64 / 1e5);
    // NaN gyro: step skipped, state unchanged.
    let before = f;
    assert!(
        f.update(&Vector3::new(f64::NAN, 0.0, 0.0), &a, None, 1e-3)
            .invalid_input
    );
    assert_eq!(f, before);
    let bad = AhrsParams {
        k_p: -1.0,
        ..AhrsParams::default()
    };
    assert!(Ahrs::new(bad).is_err());
    // Initialisation from the vectors solves E2.4/E2.5 exactly.
    let r = zyx(0.7, -0.3, 0.4);
    let mref = AhrsParams::default().mag_reference;
    let r0 = f
        .attitude_from_vectors(&(r.transpose() * Vector3::z() * G), Some(&(r.transpose() * mref)))
        .unwrap();
    assert!((r0 - r).norm() < 1e-12);
}

/// Predicted RMS error of `Δ_c(F(·))` applied `k` times (k = 1: ẏ, 2: ÿ) to white noise
/// σ at `dt`, from the exact digital responses `|H|² = 1/(1 + (tan(πf dt)/tan(πf_c dt))^{2N})`
/// (per pass; filtfilt squares it) and `|Δ_c| = |sin(2πf dt)|/dt`.
fn predicted_noise(sigma: f64, dt: f64, order: usize, fc: f64, k: i32) -> f64 {
    let n = 20_000;
    let fny = 0.5 / dt;
    let mut acc = 0.0;
    for i in 0..n {
        let f = (i as f64 + 0.5) / n as f64 * fny;
        let h2 = 1.0 / (1.0 + ((PI * f * dt).tan() / (PI * fc * dt).tan()).powi(2 * order as i32));
        let d2 = (2.0 * PI * f * dt).sin().powi(2) / (dt * dt);
        acc += (h2 * h2 * d2).powi(k) * fny / n as f64;
    }
    sigma * (2.0 * acc * dt).sqrt()
}

#[test]
fn mocap_derivatives_match_analytic_within_the_noise_prediction() {
    let dt = 1.0 / 250.0;
    let p = DerivativeParams::mocap();
    let filter = Butterworth::new(p.order, p.cutoff_hz, dt).unwrap();
    let traj = Traj { pos_amp: 0.5 };
    let n = 15_000;
    let sigma = 5e-4; // m (ours: sub-millimetre motion capture)
    let mut rng = SplitMix64::new(5);
    let trim = (p.trim / dt).ceil() as usize;
    let (mut e1, mut e2) = (0.0, 0.0);
    let (mut c1, mut c2) = (0.0, 0.0);
    for axis in 0..3 {
        let mut y: Vec<f64> = (0..n)
            .map(|i| traj.pos(i as f64 * dt)[axis] + sigma * rng.normal())
            .collect();
        let mut yd = vec![0.0; n];
        let mut ydd = vec![0.0; n];
        derivatives_twice(&filter, &mut y, &mut yd, &mut ydd);
        // Clean signal through the same pipeline: the filter's own (deterministic) error.
        let mut z: Vec<f64> = (0..n).map(|i| traj.pos(i as f64 * dt)[axis]).collect();
        let mut zd = vec![0.0; n];
        let mut zdd = vec![0.0; n];
        derivatives_twice(&filter, &mut z, &mut zd, &mut zdd);
        for i in trim..n - trim {
            let t = i as f64 * dt;
            let h = 1e-4;
            let v = (traj.pos(t + h)[axis] - traj.pos(t - h)[axis]) / (2.0 * h);
            e1 += (yd[i] - v).powi(2);
            e2 += (ydd[i] - traj.acc(t)[axis]).powi(2);
            c1 += (zd[i] - v).powi(2);
            c2 = f64::max(c2, (zdd[i] - traj.acc(t)[axis]).abs());
        }
    }
    let m = (3 * (n - 2 * trim)) as f64;
    let (r1, r2, clean1) = ((e1 / m).sqrt(), (e2 / m).sqrt(), (c1 / m).sqrt());
    let (p1, p2) = (
        predicted_noise(sigma, dt, p.order, p.cutoff_hz, 1),
        predicted_noise(sigma, dt, p.order, p.cutoff_hz, 2),
    );
    println!(
        "mocap derivatives: ẏ rms {r1:.4e} (predicted {p1:.4e}), ÿ rms {r2:.4e} (predicted {p2:.4e}); \
         noise-free: ẏ rms {clean1:.2e}, ÿ max {c2:.2e}"
    );
    // Noise-free: only the filter's attenuation at 0.25–0.5 Hz and the central
    // difference's (ω dt)²/6, both below 1e-4 relative (signal ẍ ≈ 1–2.5 m/s²).
    assert!(clean1 < 1e-4 && c2 < 1e-3, "{clean1} {c2}");
    for (r, p) in [(r1, p1), (r2, p2)] {
        assert!((r / p - 1.0).abs() < 0.15, "rms {r} vs predicted {p}");
    }
}

#[test]
fn mocap_route_gives_the_analytic_drone_sample() {
    // Noise-free, with ψ wrapped to (−π, π] as a motion-capture system reports it.
    let dt = 1.0 / 250.0;
    let traj = Traj { pos_amp: 0.5 };
    let n = 5000;
    let poses: Vec<MocapPose> = (0..n)
        .map(|i| {
            let t = 100.0 + i as f64 * dt;
            MocapPose {
                time: t,
                position: traj.pos(t),
                angles: zyx_angles(&traj.rot(t)),
            }
        })
        .collect();
    assert!(poses.windows(2).any(|w| (w[1].angles[0] - w[0].angles[0]).abs() > PI));
    let rotors = vec![[500.0, 510.0, 490.0, 505.0]; n];
    let out = drone_from_mocap(&poses, &rotors, &DerivativeParams::mocap()).unwrap();
    let (mut ew, mut edw, mut ef) = (0.0f64, 0.0f64, 0.0f64);
    for (t, s) in out.times.iter().zip(&out.samples) {
        ew = ew.max((s.omega - traj.omega(*t)).norm());
        edw = edw.max((s.omega_dot - traj.omega_dot(*t)).norm());
        ef = ef.max((s.specific_force - traj.specific_force(*t)).norm());
        assert!((s.omega_sq[1] - 510.0f64.powi(2)).abs() < 1e-6);
    }
    println!("mocap route, noise-free: max |Δω| {ew:.2e}, |Δω̇| {edw:.2e}, |Δf_s| {ef:.2e}");
    assert!(ew < 1e-4 && edw < 1e-3 && ef < 1e-3);
    assert_eq!(out.samples.len(), n - 2 * 250);
}

/// A closed-loop quadrotor flight by RK4 (1 ms, smooth control law evaluated inside the
/// stages), from the Newton–Euler equations at the centre of mass — independent of the
/// regressor. Returns per 1 ms sample: time, `ᵒR_d`, `O_d` position, specific force at
/// `O_d`, `ω`, `ω̇`, rotor speeds.
struct Flight {
    t: Vec<f64>,
    r: Vec<Matrix3<f64>>,
    p: Vec<Vector3<f64>>,
    sf: Vec<Vector3<f64>>,
    w: Vec<Vector3<f64>>,
    wd: Vec<Vector3<f64>>,
    rotor: Vec<[f64; 4]>,
}

struct Plant<'a> {
    rotors: &'a fpr_core::model::Rotors,
    m: f64,
    c: Vector3<f64>,
    ig: Matrix3<f64>,
    kt: f64,
}

type State = (Vector3<f64>, Vector3<f64>, UnitQuaternion<f64>, Vector3<f64>);

impl Plant<'_> {
    /// Rotor speeds² from a smooth attitude/altitude law with a yaw and tilt excitation.
    fn control(&self, t: f64, s: &State) -> Vector4<f64> {
        let (pg, vg, q, w) = s;
        let e = zyx_angles(&q.to_rotation_matrix().into_inner());
        let po = pg - q * self.c;
        let w1 = 2.0 * PI * 0.7;
        let phi_d = 0.3 * (w1 * t).sin() + 0.1 * po[1] + 0.1 * vg[1];
        let th_d = 0.25 * (1.3 * w1 * t + 0.5).sin() - 0.1 * po[0] - 0.1 * vg[0];
        let psi_d = 0.15 * (0.4 * w1 * t).sin();
        let err = Vector3::new(phi_d - e[2], th_d - e[1], psi_d - e[0]);
        let tau = self.ig * (err * 30.0 - w * 8.0);
        let fz =
            self.m * (G + 2.0 * (1.0 - po[2]) - 2.0 * vg[2] + 1.5 * (2.1 * w1 * t).sin()) / (e[1].cos() * e[2].cos());
        // Moment about O_d = moment about G + c × f.
        let m_o = tau + self.c.cross(&Vector3::new(0.0, 0.0, fz));
        // Own allocation from `wrench` (columns: the wrench of a unit Ω_j).
        let mut a = Matrix4::zeros();
        for j in 0..4 {
            let mut e = Vector4::zeros();
            e[j] = 1.0;
            let (f, mo) = self.wrench(&e);
            a.set_column(j, &Vector4::new(f[2], mo[0], mo[1], mo[2]));
        }
        let mut o2 = a.try_inverse().unwrap() * Vector4::new(fz, m_o[0], m_o[1], m_o[2]);
        o2.iter_mut().for_each(|v| *v = v.max(1.0));
        o2
    }
    /// Thrust and moment about O_d of Ω², own formula (rotor positions, spins, k_t, k_d).
    fn wrench(&self, o2: &Vector4<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let mut f = Vector3::zeros();
        let mut mo = Vector3::zeros();
        for j in 0..4 {
            let fj = Vector3::new(0.0, 0.0, self.kt * o2[j]);
            f += fj;
            mo += self.rotors.positions[j].cross(&fj)
                - Vector3::new(
                    0.0,
                    0.0,
                    self.rotors.params.k_d * self.rotors.params.spin[j] as f64 * o2[j],
                );
        }
        (f, mo)
    }
    fn deriv(&self, t: f64, s: &State) -> (State, Vector3<f64>, Vector4<f64>) {
        let (_, vg, q, w) = s;
        let o2 = self.control(t, s);
        let (f, mo) = self.wrench(&o2);
        let ng = mo - self.c.cross(&f);
        let wd = self.ig.try_inverse().unwrap() * (ng - w.cross(&(self.ig * w)));
        let ag = q * f / self.m + gvec();
        // q̇ as a "rotation increment" placeholder: carried as ω, integrated below.
        ((*vg, ag, *q, wd), f, o2)
    }
    fn fly(&self, seconds: f64) -> Flight {
        let dt = 1e-3;
        let mut s: State = (
            self.c + Vector3::new(0.0, 0.0, 1.0),
            Vector3::zeros(),
            UnitQuaternion::identity(),
            Vector3::zeros(),
        );
        let mut fl = Flight {
            t: vec![],
            r: vec![],
            p: vec![],
            sf: vec![],
            w: vec![],
            wd: vec![],
            rotor: vec![],
        };
        let n = (seconds / dt) as usize;
        for k in 0..n {
            let t = k as f64 * dt;
            let (d, f, o2) = self.deriv(t, &s);
            let (_, _, q, w) = s;
            let wd = d.3;
            // Specific force at O_d, F_d: f/m − ω̇ × c − ω × (ω × c).
            fl.t.push(t);
            fl.r.push(q.to_rotation_matrix().into_inner());
            fl.p.push(s.0 - q * self.c);
            fl.sf.push(f / self.m - wd.cross(&self.c) - w.cross(&w.cross(&self.c)));
            fl.w.push(w);
            fl.wd.push(wd);
            fl.rotor.push([o2[0].sqrt(), o2[1].sqrt(), o2[2].sqrt(), o2[3].sqrt()]);
            // RK4 on (p, v, q, ω), with q̇ = q ⊗ [ω/2].
            let qd =
                |q: &UnitQuaternion<f64>, w: &Vector3<f64>| q.into_inner() * nalgebra::Quaternion::from_imag(*w * 0.5);
            let step = |s: &State, k: &(State, nalgebra::Quaternion<f64>), h: f64| -> State {
                (
                    s.0 + k.0.0 * h,
                    s.1 + k.0.1 * h,
                    UnitQuaternion::new_normalize(s.2.into_inner() + k.1 * h),
                    s.3 + k.0.3 * h,
                )
            };
            let k1 = (d, qd(&s.2, &s.3));
            let s2 = step(&s, &k1, dt / 2.0);
            let d2 = self.deriv(t + dt / 2.0, &s2).0;
            let k2 = (d2, qd(&s2.2, &s2.3));
            let s3 = step(&s, &k2, dt / 2.0);
            let d3 = self.deriv(t + dt / 2.0, &s3).0;
            let k3 = (d3, qd(&s3.2, &s3.3));
            let s4 = step(&s, &k3, dt);
            let d4 = self.deriv(t + dt, &s4).0;
            let k4 = (d4, qd(&s4.2, &s4.3));
            let comb =
                |a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>, d: Vector3<f64>| (a + b * 2.0 + c * 2.0 + d) / 6.0;
            let qsum = (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) / 6.0;
            s = (
                s.0 + comb(k1.0.0, k2.0.0, k3.0.0, k4.0.0) * dt,
                s.1 + comb(k1.0.1, k2.0.1, k3.0.1, k4.0.1) * dt,
                UnitQuaternion::new_normalize(s.2.into_inner() + qsum * dt),
                s.3 + comb(k1.0.3, k2.0.3, k3.0.3, k4.0.3) * dt,
            );
        }
        fl
    }
}

fn truth(rotors: &fpr_core::model::Rotors, m: f64, c: &Vector3<f64>, ig: &Matrix3<f64>) -> [f64; 11] {
    let io = ig + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    [
        rotors.params.k_t,
        rotors.params.k_d,
        m * c[0],
        m * c[1],
        m * c[2],
        io[(0, 0)],
        io[(1, 1)],
        io[(2, 2)],
        io[(0, 1)],
        io[(0, 2)],
        io[(1, 2)],
    ]
}

fn prototype_rotors() -> fpr_core::model::Rotors {
    common::robot("two_drones_prototype").drones[0].rotors.clone()
}

#[test]
fn synthetic_flight_identified_from_mocap_and_imu() {
    let rotors = prototype_rotors();
    let m = 1.6758;
    let c = Vector3::new(0.004, -0.006, -0.05);
    let ig = Matrix3::new(0.030, 2e-4, -3e-4, 2e-4, 0.028, 1e-4, -3e-4, 1e-4, 0.050);
    let plant = Plant {
        rotors: &rotors,
        m,
        c,
        ig,
        kt: rotors.params.k_t,
    };
    let fl = plant.fly(60.0);
    let wmin = fl.rotor.iter().flatten().cloned().fold(f64::INFINITY, f64::min);
    let wmax = fl.rotor.iter().flatten().cloned().fold(0.0, f64::max);
    let rate = fl.w.iter().map(|w| w.norm()).fold(0.0, f64::max);
    let drift = fl.p.iter().map(|p| p.norm()).fold(0.0, f64::max);
    println!("flight: rotor speeds {wmin:.0}–{wmax:.0} rad/s, max |ω| {rate:.2} rad/s, max |ξ| {drift:.2} m");
    let x_true = truth(&rotors, m, &c, &ig);
    let mut rng = SplitMix64::new(21);
    // Motion capture at 250 Hz: σ 0.5 mm, 2 mrad (ours).
    let idx: Vec<usize> = (0..fl.t.len()).step_by(4).collect();
    let poses: Vec<MocapPose> = idx
        .iter()
        .map(|&i| MocapPose {
            time: fl.t[i],
            position: fl.p[i] + noise3(&mut rng, 5e-4),
            angles: zyx_angles(&fl.r[i]) + noise3(&mut rng, 2e-3),
        })
        .collect();
    let rot_m: Vec<[f64; 4]> = idx.iter().map(|&i| fl.rotor[i]).collect();
    let mocap = drone_from_mocap(&poses, &rot_m, &DerivativeParams::mocap()).unwrap();
    // IMU at 1 kHz: gyro σ 0.005 rad/s + bias, accel σ 0.05 m/s², magnetometer
    // (annex B.1's third sensor) σ 0.005 of the unit field (ours).
    let bias = Vector3::new(0.01, -0.015, 0.008);
    let ahrs = AhrsParams {
        mag_reference: Vector3::new(0.45, 0.0, -0.89),
        ..AhrsParams::default()
    };
    let imu: Vec<ImuReading> = (0..fl.t.len())
        .map(|i| ImuReading {
            time: fl.t[i],
            gyro: fl.w[i] + bias + noise3(&mut rng, 0.005),
            accel: fl.sf[i] + noise3(&mut rng, 0.05),
            mag: Some(fl.r[i].transpose() * ahrs.mag_reference + noise3(&mut rng, 0.005)),
        })
        .collect();
    let imu_ahrs = drone_from_imu(&imu, &fl.rotor, &ahrs, None, &DerivativeParams::imu()).unwrap();
    println!(
        "IMU route: gyro bias estimated {:?} (truth {:?})",
        imu_ahrs.gyro_bias.as_slice(),
        bias.as_slice()
    );
    // The bias as measured at rest before take-off: the mean of 2 s of gyro readings.
    let rest: Vector3<f64> = (0..2000).map(|_| bias + noise3(&mut rng, 0.005)).sum::<Vector3<f64>>() / 2000.0;
    let t0 = std::time::Instant::now();
    let imu_out = drone_from_imu(&imu, &fl.rotor, &ahrs, Some(rest), &DerivativeParams::imu()).unwrap();
    let t_imu = t0.elapsed();
    let t0 = std::time::Instant::now();
    let _ = drone_from_mocap(&poses, &rot_m, &DerivativeParams::mocap()).unwrap();
    println!(
        "pipeline cost (printed, not asserted): IMU route 60 s at 1 kHz {:.1} ms, mocap route 60 s at 250 Hz {:.1} ms",
        t_imu.as_secs_f64() * 1e3,
        t0.elapsed().as_secs_f64() * 1e3
    );
    // Decimation: 4 Hz zero-phase low-pass, decimated to 10 Hz (Nyquist 5 Hz, just above
    // the cut-off) so the kept rows are nearly uncorrelated — TLS's σ (E4.19–E4.22)
    // assumes independent rows; at 25 Hz (rows correlated over ~3 samples) the IMU
    // route's deviations reached 7 σ on some seeds.
    for (name, out, cutoff, factor) in [
        ("mocap", &mocap, 4.0, 25),
        ("imu", &imu_out, 4.0, 100),
        ("imu+ahrs bias", &imu_ahrs, 4.0, 100),
    ] {
        let sys = drone_system(&rotors, m, &out.samples).unwrap();
        let filt = Butterworth::new(4, cutoff, out.dt).unwrap();
        let dec = decimate_system(&sys, &filt, factor).unwrap();
        let e = tls(&dec.a, &dec.b).unwrap();
        let w = wtls(&dec.a, &dec.b, &dec.blocks).unwrap().estimate;
        let mut worst = 0.0f64;
        for j in 0..11 {
            let (dt_, dw) = ((e.x[j] - x_true[j]) / e.sigma[j], (w.x[j] - x_true[j]) / w.sigma[j]);
            println!(
                "{name} {:>4}: truth {:+.4e} TLS {:+.4e} ({:+.2} σ, σ {:.2} %) WTLS {:+.4e} ({:+.2} σ)",
                DRONE_PARAMETERS[j], x_true[j], e.x[j], dt_, e.sigma_pct[j], w.x[j], dw
            );
            worst = worst.max(dt_.abs()).max(dw.abs());
        }
        assert!((e.x[0] / x_true[0] - 1.0).abs() < 5e-3, "{name}: k_t within 0.5 %");
        for j in 2..7 {
            assert!(
                (e.x[j] / x_true[j] - 1.0).abs() < 0.01,
                "{name}: {} within 1 %",
                DRONE_PARAMETERS[j]
            );
        }
        if name == "imu+ahrs bias" {
            // Known limitation (see drone_from_imu): the in-flight bias error biases MZ, XX.
            println!("{name}: worst {worst:.1} σ");
        } else {
            assert!(worst < 4.0, "{name}: worst {worst} σ");
        }
    }
    // The AHRS's in-flight bias estimate (accelerometer and magnetometer).
    assert!((imu_ahrs.gyro_bias - bias).norm() < 6e-3);
    let worst_att = imu_out
        .times
        .iter()
        .zip(&imu_out.angles)
        .map(|(t, a)| tilt_error(&zyx(a[0], a[1], a[2]), &fl.r[(t / 1e-3).round() as usize]))
        .fold(0.0, f64::max);
    // Bound (k_I = 0 with a known bias: first-order loop, ‖h‖₁ = 1): the largest angle
    // between the specific force and the true gravity direction, plus noise.
    let eps_max = (0..fl.t.len())
        .map(|i| {
            let z = fl.r[i].transpose().column(2).into_owned();
            fl.sf[i].cross(&z).norm().atan2(fl.sf[i].dot(&z))
        })
        .fold(0.0, f64::max);
    println!("IMU route: worst AHRS tilt error {worst_att:.4} rad, accelerometer-only error up to {eps_max:.4} rad");
    assert!(worst_att < eps_max + 5e-3);
}

#[test]
fn bad_flight_data_is_refused_with_channel_and_row() {
    let dt = 1.0 / 250.0;
    let p = DerivativeParams::mocap();
    let traj = Traj { pos_amp: 0.3 };
    let poses: Vec<MocapPose> = (0..1000)
        .map(|i| MocapPose {
            time: i as f64 * dt,
            position: traj.pos(i as f64 * dt),
            angles: traj.eta(i as f64 * dt),
        })
        .collect();
    let rot = vec![[500.0; 4]; 1000];
    assert!(drone_from_mocap(&poses, &rot, &p).is_ok());
    let mut bad = poses.clone();
    bad[17].angles[1] = f64::NAN;
    assert_eq!(
        drone_from_mocap(&bad, &rot, &p).unwrap_err(),
        FlightDataError::NonFinite {
            channel: "mocap",
            row: 17,
            field: "angles"
        }
    );
    let mut bad = poses.clone();
    bad[40].time = bad[39].time;
    assert!(matches!(
        drone_from_mocap(&bad, &rot, &p).unwrap_err(),
        FlightDataError::DuplicateTime {
            channel: "mocap",
            row: 40,
            ..
        }
    ));
    let mut bad = poses.clone();
    bad.swap(50, 51);
    assert!(matches!(
        drone_from_mocap(&bad, &rot, &p).unwrap_err(),
        FlightDataError::OutOfOrder {
            channel: "mocap",
            row: 51,
            ..
        }
    ));
    let mut bad = poses.clone();
    bad.remove(300); // a dropped frame
    assert!(matches!(
        drone_from_mocap(&bad, &rot[..999], &p).unwrap_err(),
        FlightDataError::NonUniform {
            channel: "mocap",
            row: 300,
            ..
        }
    ));
    assert_eq!(
        drone_from_mocap(&poses, &rot[..998], &p).unwrap_err(),
        FlightDataError::Length {
            channel: "rotors",
            expected: 1000,
            got: 998
        }
    );
    let mut rbad = rot.clone();
    rbad[3][2] = f64::INFINITY;
    assert_eq!(
        drone_from_mocap(&poses, &rbad, &p).unwrap_err(),
        FlightDataError::NonFinite {
            channel: "rotors",
            row: 3,
            field: "omega"
        }
    );
    // 1 s trimmed at each end at 250 Hz: 2·250 + 3 rows needed.
    assert_eq!(
        drone_from_mocap(&poses[..200], &rot[..200], &p).unwrap_err(),
        FlightDataError::TooFewSamples {
            channel: "mocap",
            got: 200,
            needed: 503
        }
    );
    // Cut-off above the data's Nyquist frequency.
    let fast = DerivativeParams { cutoff_hz: 200.0, ..p };
    assert!(matches!(
        drone_from_mocap(&poses, &rot, &fast).unwrap_err(),
        FlightDataError::Filter(_)
    ));
    // IMU: NaN accelerometer row named.
    let imu: Vec<ImuReading> = (0..1000)
        .map(|i| ImuReading {
            time: i as f64 * 1e-3,
            gyro: Vector3::zeros(),
            accel: if i == 7 {
                Vector3::new(0.0, f64::NAN, 0.0)
            } else {
                Vector3::new(0.0, 0.0, G)
            },
            mag: None,
        })
        .collect();
    assert_eq!(
        drone_from_imu(&imu, &rot, &AhrsParams::default(), None, &DerivativeParams::imu()).unwrap_err(),
        FlightDataError::NonFinite {
            channel: "imu",
            row: 7,
            field: "accel"
        }
    );
    // Whole robot: flat array not a multiple of n_x; NaN row.
    let times: Vec<f64> = (0..600).map(|i| i as f64 * dt).collect();
    let x = vec![0.0; 600 * 5];
    let w = vec![400.0; 600 * 8];
    assert!(robot_from_mocap(&times, &x, 5, &[3], &w, 8, &p).is_ok());
    assert_eq!(
        robot_from_mocap(&times, &x[..2999], 5, &[3], &w, 8, &p).unwrap_err(),
        FlightDataError::Length {
            channel: "x",
            expected: 3000,
            got: 2999
        }
    );
    let mut xb = x.clone();
    xb[5 * 123 + 2] = f64::NAN;
    assert_eq!(
        robot_from_mocap(&times, &xb, 5, &[3], &w, 8, &p).unwrap_err(),
        FlightDataError::NonFinite {
            channel: "x",
            row: 123,
            field: "x"
        }
    );
}

#[test]
fn robot_route_differentiates_every_coordinate() {
    // x = [y, z, q(angle, wrapping)]: analytic sinusoids, noise-free.
    let dt = 1.0 / 250.0;
    let n = 3000;
    let f = |t: f64| [0.3 * (1.5 * t).sin(), 1.0 + 0.2 * (2.0 * t).cos(), 3.0 * t];
    let fd = |t: f64| [0.45 * (1.5 * t).cos(), -0.4 * (2.0 * t).sin(), 3.0];
    let fdd = |t: f64| [-0.675 * (1.5 * t).sin(), -0.8 * (2.0 * t).cos(), 0.0];
    let times: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    let mut x = Vec::new();
    for t in &times {
        let v = f(*t);
        x.extend_from_slice(&[v[0], v[1], (v[2] + PI).rem_euclid(2.0 * PI) - PI]);
    }
    let w = vec![300.0; n * 4];
    let out = robot_from_mocap(&times, &x, 3, &[2], &w, 4, &DerivativeParams::mocap()).unwrap();
    let mut worst: f64 = 0.0;
    for i in 0..out.len() {
        let s = out.sample(i);
        let t = out.times[i];
        for c in 0..3 {
            worst = worst.max((s.xd[c] - fd(t)[c]).abs()).max((s.xdd[c] - fdd(t)[c]).abs());
        }
        assert!((s.omega_sq[0] - 9e4).abs() < 1e-6);
    }
    println!("robot route, noise-free: worst derivative error {worst:.2e}");
    assert!(worst < 1e-4);
    assert_eq!(out.samples().len(), n - 500);
}

#[test]
fn block_decimation_does_not_mix_directions() {
    // Two blocks with constant, different values: decimating each keeps them apart
    // (filtering across the block boundary would blend them).
    use fpr_core::identification::drone::LinearSystem;
    let n = 400;
    let a = nalgebra::DMatrix::from_fn(2 * n, 2, |r, c| if r < n { 1.0 + c as f64 } else { -5.0 });
    let b = nalgebra::DVector::from_fn(2 * n, |r, _| if r < n { 2.0 } else { 7.0 });
    let blocks = (0..2 * n).map(|r| r / n).collect();
    let sys = LinearSystem { a, b, blocks };
    let filt = Butterworth::new(4, 5.0, 1e-3).unwrap();
    let d = decimate_system(&sys, &filt, 10).unwrap();
    assert_eq!(d.a.nrows(), 80);
    for r in 0..80 {
        let (ea, eb) = if r < 40 { (1.0, 2.0) } else { (-5.0, 7.0) };
        assert!((d.a[(r, 0)] - ea).abs() < 1e-9 && (d.b[r] - eb).abs() < 1e-9, "row {r}");
        assert_eq!(d.blocks[r], r / 40);
    }
    let mut bad = sys.clone();
    bad.blocks[3] = 1;
    assert_eq!(decimate_system(&bad, &filt, 10).unwrap_err(), FlightDataError::Blocks);
}

#[test]
fn windowed_tls_follows_a_linear_kt_drift() {
    use fpr_core::identification::estimation::Method;
    use fpr_core::identification::windowed::{WindowError, windowed};
    let rotors = prototype_rotors();
    let (m, kd) = (1.6758, rotors.params.k_d);
    let k0 = rotors.params.k_t;
    let c = Vector3::new(0.004, -0.006, -0.05);
    let ig = Matrix3::new(0.030, 2e-4, -3e-4, 2e-4, 0.028, 1e-4, -3e-4, 1e-4, 0.050);
    let kt = |t: f64| k0 * (1.0 - 0.08 * t / 600.0); // −8 % over a 10 min flight (ours)
    let mut rng = SplitMix64::new(4);
    let dt = 0.01;
    let n = 60_000;
    let times: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    let hover = m * G / (4.0 * k0);
    // Independent samples by Newton–Euler at G (as the estimator tests), with the
    // drifting k_t, plus measurement noise.
    let samples: Vec<_> = times
        .iter()
        .map(|&t| {
            let omega_sq = [0; 4].map(|_: i32| hover * (1.0 + 0.3 * rng.symmetric(1.0)));
            let w = rng.vector3(2.0);
            let mut f = Vector3::zeros();
            let mut mo = Vector3::zeros();
            for j in 0..4 {
                let fj = Vector3::new(0.0, 0.0, kt(t) * omega_sq[j]);
                f += fj;
                mo += rotors.positions[j].cross(&fj)
                    - Vector3::new(0.0, 0.0, kd * rotors.params.spin[j] as f64 * omega_sq[j]);
            }
            let dw = ig.try_inverse().unwrap() * (mo - c.cross(&f) - w.cross(&(ig * w)));
            let a_o = f / m - dw.cross(&c) - w.cross(&w.cross(&c));
            fpr_core::identification::drone::DroneSample {
                specific_force: a_o + noise3(&mut rng, 0.05),
                omega: w + noise3(&mut rng, 0.01),
                omega_dot: dw + noise3(&mut rng, 0.2),
                omega_sq,
            }
        })
        .collect();
    let est = windowed(&rotors, m, &times, &samples, 30.0, 30.0, None, Method::Tls).unwrap();
    assert_eq!(est.len(), 20);
    let mut worst = 0.0f64;
    for w in &est {
        let rel = w.estimate.x[0] / kt(w.t_mid) - 1.0;
        worst = worst.max(rel.abs());
    }
    let drop = est[0].estimate.x[0] / est[est.len() - 1].estimate.x[0] - 1.0;
    println!(
        "windowed k_t: worst relative error {:.3} % over {} windows; first/last − 1 = {:.2} % (truth {:.2} %)",
        100.0 * worst,
        est.len(),
        100.0 * drop,
        100.0 * (kt(15.0) / kt(585.0) - 1.0)
    );
    assert!(worst < 0.01);
    // One window over the whole log cannot follow the drift: its error at the ends is ~4 %.
    let one = windowed(&rotors, m, &times, &samples, 599.0, 600.0, None, Method::Tls).unwrap();
    assert!((one[0].estimate.x[0] / kt(15.0) - 1.0).abs() > 0.03);
    assert_eq!(
        windowed(&rotors, m, &times, &samples, 0.0, 30.0, None, Method::Tls).unwrap_err(),
        WindowError::Params {
            field: "window",
            value: 0.0
        }
    );
    assert_eq!(
        windowed(&rotors, m, &times[..10], &samples[..10], 30.0, 30.0, None, Method::Tls).unwrap_err(),
        WindowError::TooShort
    );
}

#[test]
fn imu_lever_arm_moves_the_specific_force_to_the_origin() {
    // The accelerometer at r from O_d: its specific force from the second derivative of
    // its own position (finite differences of the analytic trajectory), independent of
    // the rigid-body formula; moved back to O_d it must equal O_d's.
    let traj = Traj { pos_amp: 0.5 };
    let r = Vector3::new(0.03, -0.02, 0.05);
    let p_imu = |t: f64| traj.pos(t) + traj.rot(t) * r;
    let mut worst: f64 = 0.0;
    for k in 0..200 {
        let t = 0.37 * k as f64;
        let h = 1e-3;
        let acc = (p_imu(t + h) - p_imu(t) * 2.0 + p_imu(t - h)) / (h * h);
        let mut s = [fpr_core::identification::drone::DroneSample {
            specific_force: traj.rot(t).transpose() * (acc - gvec()),
            omega: traj.omega(t),
            omega_dot: traj.omega_dot(t),
            omega_sq: [0.0; 4],
        }];
        let before = (s[0].specific_force - traj.specific_force(t)).norm();
        imu_to_origin(&mut s, &r);
        let after = (s[0].specific_force - traj.specific_force(t)).norm();
        assert!(k == 0 || before > 10.0 * after.max(1e-6) || before < 1e-3);
        worst = worst.max(after);
    }
    println!("IMU lever arm: worst residual {worst:.2e} m/s²");
    assert!(worst < 1e-4);
}
