//! Evaluating the model into a preallocated `Data` never allocates: a counting
//! global allocator (in `common`) proves it.

mod common;
use common::{allocations, data, robot};
use fpr_core::singularity::{SvdWorkspace, jp_singular_values, platform_det_d};
use fpr_core::{decoupled, full_model};

#[test]
fn model_evaluation_does_not_allocate() {
    let three = robot("three_drones");
    let mut d3 = data(&three);
    let mut ws = SvdWorkspace::new(&three);
    let q = [0.1, -0.2, 1.0, 0.05, -0.04, 0.3, -0.4, -0.5, -0.6];
    let qd = [0.2, 0.1, -0.1, 0.3, -0.2, 0.1, 0.4, -0.3, 0.2];
    let eta = [0.05, -0.02, 0.1, 0.03, 0.02, -0.1, -0.04, 0.01, 0.2];
    // The counter works: a Vec allocates.
    assert!(allocations(|| drop(std::hint::black_box(vec![1.0f64; 16]))) >= 1);
    let n = allocations(|| {
        for _ in 0..10 {
            decoupled::evaluate(&three, &mut d3, &q, &qd, &eta, &eta).unwrap();
            decoupled::passive_dynamics(&three, &mut d3, &qd);
            std::hint::black_box(platform_det_d(&three, &d3));
            std::hint::black_box(jp_singular_values(&d3, &mut ws));
        }
    });
    assert_eq!(n, 0, "three_drones evaluation allocated {n} times");

    // One full chapter-2 controller tick (model evaluation included), PID and adaptive.
    use fpr_core::control::cascade::{self, CascadeEstimate, CascadeParams, CascadeSetpoint, CascadeState, OuterLaw};
    let mut params = CascadeParams::thesis(&three, 1e-3).unwrap();
    let mut cs = CascadeState::new(&three);
    let z3 = [0.0; 3];
    let z9 = [0.0; 9];
    let qr = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5];
    for adaptive in [false, true] {
        if adaptive {
            params.outer = OuterLaw::Adaptive(fpr_core::control::adaptive::AdaptiveParams::thesis());
        }
        let n = allocations(|| {
            for _ in 0..10 {
                let sp = CascadeSetpoint {
                    q: &qr,
                    qd: &z9,
                    qdd: &z9,
                    psi: &z3,
                    psi_d: &z3,
                    psi_dd: &z3,
                };
                let est = CascadeEstimate {
                    q: &q,
                    qd: &qd,
                    eta: &eta,
                    eta_dot: &eta,
                };
                std::hint::black_box(cascade::step(&params, &three, &mut cs, &sp, &est, 1e-3));
            }
        });
        assert_eq!(n, 0, "cascade tick (adaptive = {adaptive}) allocated {n} times");
    }

    for name in ["two_drones_sim", "two_drones_prototype"] {
        let two = robot(name);
        let mut d2 = data(&two);
        let q2 = [0.0, 0.01, 1.2, 0.02, -0.03, 0.4, 1.2, -0.3, 0.2, 0.05];
        let qd2 = [0.1, -0.1, 0.2, 0.05, 0.02, 0.3, -0.2, 0.1, 0.1, 0.0];
        let n = allocations(|| {
            for _ in 0..10 {
                full_model::evaluate(&two, &mut d2, &q2, &qd2).unwrap();
                decoupled::evaluate(&two, &mut d2, &q2, &qd2, &[], &[]).unwrap();
                std::hint::black_box(full_model::lever_arm_force(&two, &d2, 0, &nalgebra::Vector3::zeros()));
            }
        });
        assert_eq!(n, 0, "{name} evaluation allocated {n} times");
        // One full two-drone controller tick (full + planar models, both loops).
        use fpr_core::control::two_drone::{self, TwoDroneParams, TwoDroneSetpoint, TwoDroneState};
        let p = TwoDroneParams::thesis(&two, 1e-3).unwrap();
        let mut ts = TwoDroneState::new(&two);
        use std::f64::consts::PI;
        let hover = [0.0, 0.0, 1.2, 0.0, 0.0, -PI / 3.0, 2.0 * PI / 3.0, -PI / 3.0, PI, 0.0];
        let sp = TwoDroneSetpoint {
            q: [0.0, 1.2, 0.856, 1.2],
            ..Default::default()
        };
        let n = allocations(|| {
            for _ in 0..10 {
                std::hint::black_box(two_drone::step(&p, &two, &mut ts, &sp, &hover, &qd2, 1e-3));
            }
        });
        assert_eq!(n, 0, "{name} two-drone tick allocated {n} times");
    }
}
