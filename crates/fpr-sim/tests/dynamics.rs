//! Two independent dynamics codes agreeing: rapier's multibody (the plant) against
//! fpr-core's CRBA/RNEA models, and the plant's conservation laws.

mod common;
use common::*;
use fpr_core::model::{Attachment, InertiaSet};
use fpr_core::rotation::bryant_t;
use fpr_core::{Data, allocation, decoupled, dynamics, full_model, kinematics};
use fpr_sim::{Plant, PlantOptions};
use nalgebra::{DVector, Vector3, Vector4};

/// Random rotor speeds within each drone's limits.
fn random_speeds(m: &fpr_core::Model, rng: &mut Rng) -> Vec<[f64; 4]> {
    m.drones
        .iter()
        .map(|d| {
            let (lo, hi) = (d.rotors.params.speed_min, d.rotors.params.speed_max);
            core::array::from_fn(|_| lo + (hi - lo) * 0.5 * (rng.next() + 1.0))
        })
        .collect()
}

fn omega_sq(s: &[f64; 4]) -> Vector4<f64> {
    Vector4::new(s[0] * s[0], s[1] * s[1], s[2] * s[2], s[3] * s[3])
}

/// fpr-core's accelerations `(q̈, η̈)` at a state with rotor speeds.
fn reference_accelerations(
    m: &fpr_core::Model,
    q: &[f64],
    qd: &[f64],
    eta: &[f64],
    etad: &[f64],
    speeds: &[[f64; 4]],
) -> (DVector<f64>, DVector<f64>) {
    let mut d = Data::new(m);
    if m.n_spherical() == 0 {
        // Full model E3.40: M q̈ + c = Jᵀ w, w = Q Ω at each rotor frame.
        full_model::evaluate(m, &mut d, q, qd).unwrap();
        let mut w = DVector::zeros(6 * m.n_drones());
        for (i, dr) in m.drones.iter().enumerate() {
            w.rows_mut(6 * i, 6)
                .copy_from(&allocation::wrench(&dr.rotors, &omega_sq(&speeds[i])));
        }
        let qdd = d.m.clone().lu().solve(&(d.j.transpose() * w - &d.c)).unwrap();
        (qdd, DVector::zeros(0))
    } else {
        // Decoupled model E2.24 + attitude model E2.22.
        decoupled::evaluate(m, &mut d, q, qd, eta, etad).unwrap();
        let n = m.n_drones();
        let mut fz = DVector::zeros(n);
        let mut mom = DVector::zeros(3 * n);
        for (i, dr) in m.drones.iter().enumerate() {
            let w = allocation::wrench(&dr.rotors, &omega_sq(&speeds[i]));
            fz[i] = w[2];
            mom.rows_mut(3 * i, 3).copy_from(&w.fixed_rows::<3>(3));
        }
        let qpdd = d
            .m_t
            .clone()
            .lu()
            .solve(&(d.j_p.transpose() * (&d.r_r * fz) - &d.c_t))
            .unwrap();
        let mut qdd = DVector::zeros(m.nq());
        for (k, &c) in m.passive_coordinates.iter().enumerate() {
            qdd[c] = qpdd[k];
        }
        let etadd = d.m_a.clone().lu().solve(&(mom - &d.c_a)).unwrap();
        (qdd, etadd)
    }
}

/// Plant accelerations from the velocity change over one step of `dt`.
fn plant_accelerations(
    m: &fpr_core::Model,
    q: &[f64],
    qd: &[f64],
    eta: &[f64],
    etad: &[f64],
    speeds: &[[f64; 4]],
    dt: f64,
) -> (DVector<f64>, DVector<f64>) {
    let mut p = Plant::new(m, q, qd, eta, etad).unwrap();
    for (i, s) in speeds.iter().enumerate() {
        p.set_rotor_speeds(i, *s);
    }
    p.step(dt);
    let s = p.state();
    let qdd = (DVector::from_column_slice(&s.qd) - DVector::from_column_slice(qd)) / dt;
    let etadd = (DVector::from_column_slice(&s.eta_dot) - DVector::from_column_slice(etad)) / dt;
    (qdd, etadd)
}

#[test]
fn plant_accelerations_match_fpr_core_models_to_first_order_in_dt() {
    let mut rng = Rng(0x2545f4914f6cdd1d);
    for name in ROBOTS {
        let m = robot(name);
        let mut worst = [0.0f64; 3];
        for _ in 0..10 {
            let (q, qd, eta, etad) = random_state(&m, &mut rng, 1.0, 1.0);
            let speeds = random_speeds(&m, &mut rng);
            let (rq, re) = reference_accelerations(&m, &q, &qd, &eta, &etad, &speeds);
            let scale = rq.amax().max(re.amax()).max(1.0);
            let mut errs = [0.0; 3];
            let mut acc = Vec::new();
            for (k, dt) in [1e-4, 1e-5].into_iter().enumerate() {
                let (pq, pe) = plant_accelerations(&m, &q, &qd, &eta, &etad, &speeds, dt);
                errs[k] = (&pq - &rq).amax().max((&pe - &re).amax()) / scale;
                acc.push((pq, pe));
            }
            // Richardson extrapolation to dt → 0 of the first-order plant accelerations.
            let xq = (&acc[1].0 * 10.0 - &acc[0].0) / 9.0;
            let xe = (&acc[1].1 * 10.0 - &acc[0].1) / 9.0;
            errs[2] = (xq - &rq).amax().max((xe - &re).amax()) / scale;
            eprintln!(
                "{name}: |q̈| {:.2} relative error dt=1e-4: {:.1e}, dt=1e-5: {:.1e}, extrapolated: {:.1e}",
                scale, errs[0], errs[1], errs[2]
            );
            for k in 0..3 {
                worst[k] = worst[k].max(errs[k]);
            }
            // First order in dt: ten times smaller step, about ten times smaller error.
            assert!(errs[1] < 0.2 * errs[0] + 1e-9, "{name}: error not O(dt): {errs:?}");
        }
        eprintln!(
            "{name}: worst relative error {:.1e} (dt = 1e-4), {:.1e} (dt = 1e-5), {:.1e} (extrapolated)",
            worst[0], worst[1], worst[2]
        );
        assert!(
            worst[0] < 2e-3 && worst[1] < 2e-4 && worst[2] < 1e-6,
            "{name}: {worst:?}"
        );
    }
}

/// Kinetic energy from fpr-core at a plant state: `½ q̇ᵀ M q̇` (full tree) for rigid
/// drones; `½ q̇ᵀ M_t q̇` (drone masses lumped at O_i) + `Σ ½ ωᵢᵀ I_i ωᵢ` for spherical ones.
fn model_kinetic_energy(m: &fpr_core::Model, q: &[f64], qd: &[f64], eta: &[f64], etad: &[f64]) -> f64 {
    let mut d = Data::new(m);
    kinematics::forward_kinematics(m, &mut d, q).unwrap();
    let set = if m.n_spherical() == 0 {
        InertiaSet::Full
    } else {
        InertiaSet::Lumped
    };
    dynamics::mass_matrix(m, &mut d, set);
    let v = DVector::from_column_slice(qd);
    let mut ke = 0.5 * v.dot(&(&d.mass_matrix * &v));
    let mut s = 0;
    for dr in &m.drones {
        if let Attachment::Spherical { inertia } = &dr.attachment {
            let e = Vector3::new(eta[3 * s], eta[3 * s + 1], eta[3 * s + 2]);
            let w = bryant_t(&e) * Vector3::new(etad[3 * s], etad[3 * s + 1], etad[3 * s + 2]);
            ke += 0.5 * w.dot(&(inertia * w));
            s += 1;
        }
    }
    ke
}

/// Largest drifts over `seconds` of free flight: `(|ΔKE|/KE0, |ΔP|/|P0|, |ΔL|/|L0|,
/// |KE_rapier − KE_fpr-core(state)|/KE0)`.
fn free_flight_drifts(
    m: &fpr_core::Model,
    state: &(Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>),
    substeps: usize,
) -> [f64; 4] {
    let (q, qd, eta, etad) = state;
    let opts = PlantOptions {
        gravity: false,
        substeps,
        floor: None,
    };
    let mut p = Plant::with_options(m, q, qd, eta, etad, opts).unwrap();
    let ke0 = p.kinetic_energy();
    let ke_model = model_kinetic_energy(m, q, qd, eta, etad);
    assert!(
        (ke0 - ke_model).abs() < 1e-12 * ke_model,
        "{}: rapier KE {ke0} vs fpr-core {ke_model}",
        m.name
    );
    let (p0, l0) = (p.linear_momentum(), p.angular_momentum());
    let mut drift = [0.0f64; 4];
    for k in 1..=3000 {
        p.step(1e-3);
        if k % 100 == 0 {
            let ke = p.kinetic_energy();
            drift[0] = drift[0].max((ke - ke0).abs() / ke0);
            drift[1] = drift[1].max((p.linear_momentum() - p0).norm() / p0.norm());
            drift[2] = drift[2].max((p.angular_momentum() - l0).norm() / l0.norm());
            let s = p.state().clone();
            let kem = model_kinetic_energy(m, &s.q, &s.qd, &s.eta, &s.eta_dot);
            drift[3] = drift[3].max((kem - ke).abs() / ke0);
        }
    }
    drift
}

#[test]
fn free_plant_conserves_energy_and_momentum_to_first_order() {
    let mut rng = Rng(0xd1b54a32d192ed03);
    for name in ROBOTS {
        let m = robot(name);
        let state = random_state(&m, &mut rng, 1.0, 1.0);
        // 3 s without gravity or rotors, 1 ms steps, then the same with 4 substeps.
        let d1 = free_flight_drifts(&m, &state, 1);
        let d4 = free_flight_drifts(&m, &state, 4);
        eprintln!(
            "{name}: over 3 s at 1 ms, max |ΔKE|/KE0 {:.1e}, |ΔP|/|P0| {:.1e}, |ΔL|/|L0| {:.1e} (4 substeps: {:.1e}, {:.1e}, {:.1e}); KE rapier vs fpr-core at the read state {:.1e}",
            d1[0], d1[1], d1[2], d4[0], d4[1], d4[2], d1[3]
        );
        // The readout is consistent with the rapier velocities to rounding.
        assert!(d1[3] < 1e-12 && d4[3] < 1e-12, "{name}: {d1:?} {d4:?}");
        // Drifts are the integrator's first-order error: small at 1 ms, 4× smaller at 0.25 ms.
        for k in 0..3 {
            assert!(d1[k] < 2e-2, "{name}: drift {k} = {}", d1[k]);
            assert!(
                d4[k] < 0.3 * d1[k],
                "{name}: drift {k} not O(dt): {} vs {}",
                d4[k],
                d1[k]
            );
        }
    }
}
