//! Static hover: with the rotor speeds of the trim (fpr-core's static balance and E1.5)
//! the plant stays still.

mod common;
use common::*;
use fpr_sim::{Plant, trim};

#[test]
fn hover_trim_holds_every_robot_still_for_one_second() {
    for name in ROBOTS {
        let m = robot(name);
        let h = trim::hover(&m, &reference_q(&m)).unwrap();
        eprintln!(
            "{name}: trim residual {:.1e}, speeds {:?}, q {:?}",
            h.residual, h.speeds, h.q
        );
        let nq = m.nq();
        let ns = h.eta.len();
        let mut p = Plant::new(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns]).unwrap();
        for (i, s) in h.speeds.iter().enumerate() {
            p.set_rotor_speeds(i, *s);
        }
        for _ in 0..1000 {
            p.step(1e-3);
        }
        let s = p.state().clone();
        let (dq, dqd) = (max_abs_diff(&s.q, &h.q), max_abs_diff(&s.qd, &vec![0.0; nq]));
        let (de, ded) = (max_abs_diff(&s.eta, &h.eta), max_abs_diff(&s.eta_dot, &vec![0.0; ns]));
        eprintln!("{name}: after 1 s |Δq| {dq:.1e} |q̇| {dqd:.1e} |Δη| {de:.1e} |η̇| {ded:.1e}");
        assert!(dq < 1e-6 && dqd < 1e-6 && de < 1e-6 && ded < 1e-6, "{name} drifted");
        // Still awake and free: a small push on drone 0 moves the robot's centre of mass
        // by ½ (F/M) t² (the rotor forces barely turn in 0.1 s).
        let c0 = p.center_of_mass();
        let f = nalgebra::Vector3::new(0.2, -0.1, 0.0);
        p.set_drone_external_wrench(0, f, nalgebra::Vector3::zeros());
        for _ in 0..100 {
            p.step(1e-3);
        }
        let moved = p.center_of_mass() - c0;
        let expect = f * (0.5 * 0.1 * 0.1 / p.total_mass());
        eprintln!(
            "{name}: push moved the centre of mass by {:?}, expected {:?}",
            moved.as_slice(),
            expect.as_slice()
        );
        assert!(
            (moved - expect).norm() < 0.05 * expect.norm(),
            "{name}: {moved:?} vs {expect:?}"
        );
    }
}
