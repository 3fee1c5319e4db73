//! Polynomial trajectories: boundary conditions, the closed-form rest-to-rest
//! quintic-to-nonic profile, derivative consistency and continuity at waypoints.

use fpr_core::control::trajectory::{Boundary, Segment, Trajectory, TrajectoryError, Waypoint};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[test]
fn boundary_conditions_hold_at_both_ends() {
    let mut rng = Rng(3);
    for k in 0..=5 {
        for _ in 0..20 {
            let (t0, d) = (rng.next() * 10.0, 0.5 + 3.0 * (rng.next() + 1.0));
            let mut a: Boundary = [0.0; 6];
            let mut b: Boundary = [0.0; 6];
            for j in 0..=k {
                a[j] = rng.next() * 2.0;
                b[j] = rng.next() * 2.0;
            }
            let s = Segment::new(t0, d, &a, &b, k).unwrap();
            let (ea, eb) = (s.eval(t0), s.eval(t0 + d));
            for j in 0..=k {
                assert!(
                    (ea[j] - a[j]).abs() < 1e-9 * (1.0 + a[j].abs()),
                    "k={k} start d{j}: {} vs {}",
                    ea[j],
                    a[j]
                );
                assert!(
                    (eb[j] - b[j]).abs() < 1e-8 * (1.0 + b[j].abs()),
                    "k={k} end d{j}: {} vs {}",
                    eb[j],
                    b[j]
                );
            }
        }
    }
}

#[test]
fn rest_to_rest_segment_is_the_nonic_smoothstep() {
    let (p0, p1, d) = (0.3, -1.2, 3.0);
    let s = Segment::new(
        2.0,
        d,
        &[p0, 0.0, 0.0, 0.0, 0.0, 0.0],
        &[p1, 0.0, 0.0, 0.0, 0.0, 0.0],
        4,
    )
    .unwrap();
    for i in 0..=30 {
        let tau = i as f64 / 30.0;
        let smooth =
            126.0 * tau.powi(5) - 420.0 * tau.powi(6) + 540.0 * tau.powi(7) - 315.0 * tau.powi(8) + 70.0 * tau.powi(9);
        let ds = (630.0 * tau.powi(4) - 2520.0 * tau.powi(5) + 3780.0 * tau.powi(6) - 2520.0 * tau.powi(7)
            + 630.0 * tau.powi(8))
            / d;
        let e = s.eval(2.0 + tau * d);
        assert!((e[0] - (p0 + (p1 - p0) * smooth)).abs() < 1e-12);
        assert!((e[1] - (p1 - p0) * ds).abs() < 1e-11);
    }
    // Its 5th derivative jumps at the start: 15120 Δ/T⁵.
    let e = s.eval(2.0);
    assert!((e[5] - 15120.0 * (p1 - p0) / d.powi(5)).abs() < 1e-9);
}

#[test]
fn derivatives_match_finite_differences_and_waypoints_are_continuous() {
    let mut rng = Rng(9);
    for k in [4, 5] {
        let mut wps = Vec::new();
        let mut t = 0.0;
        for _ in 0..6 {
            let mut v = vec![[0.0; 6]; 3];
            for b in v.iter_mut() {
                b[0] = rng.next();
                b[1] = 0.3 * rng.next();
            }
            wps.push(Waypoint { t, values: v });
            t += 1.0 + rng.next().abs() * 2.0;
        }
        let traj = Trajectory::new(&wps, k).unwrap();
        let mut o = [[0.0; 6]; 3];
        let mut op = [[0.0; 6]; 3];
        let mut om = [[0.0; 6]; 3];
        let h = 1e-5;
        let (t0, t1) = traj.span();
        let mut scale = [0.0f64; 6];
        for i in 1..200 {
            let t = t0 + (t1 - t0) * i as f64 / 200.0;
            traj.eval(t, &mut o);
            traj.eval(t + h, &mut op);
            traj.eval(t - h, &mut om);
            for c in 0..3 {
                for j in 0..6 {
                    scale[j] = scale[j].max(o[c][j].abs());
                }
                for j in 0..5 {
                    let fd = (op[c][j] - om[c][j]) / (2.0 * h);
                    // Away from waypoints (where the (k+1)-th derivative may jump).
                    if j < k || wps.iter().all(|w| (w.t - t).abs() > 2.0 * h) {
                        assert!(
                            (fd - o[c][j + 1]).abs() < 1e-4 * (1.0 + o[c][j + 1].abs()),
                            "k={k} t={t} c={c} d{j}: {fd} vs {}",
                            o[c][j + 1]
                        );
                    }
                }
            }
        }
        // Continuity up to order k across every interior waypoint.
        for w in &wps[1..wps.len() - 1] {
            traj.eval(w.t - 1e-11, &mut om);
            traj.eval(w.t + 1e-11, &mut op);
            for c in 0..3 {
                for j in 0..=k {
                    // Evaluated 1e-11 s either side: allow the slope times 2e-11.
                    let slope = if j < 5 {
                        op[c][j + 1].abs().max(om[c][j + 1].abs())
                    } else {
                        0.0
                    };
                    assert!(
                        (op[c][j] - om[c][j]).abs() < 1e-9 * (1.0 + scale[j]) + 3e-11 * slope,
                        "k={k} d{j} jumps at {}: {} vs {}",
                        w.t,
                        om[c][j],
                        op[c][j]
                    );
                }
                assert!((op[c][0] - w.values[c][0]).abs() < 1e-8 && (op[c][1] - w.values[c][1]).abs() < 1e-6);
            }
        }
        // Holds the end values outside the span.
        traj.eval(t1 + 5.0, &mut o);
        for c in 0..3 {
            assert_eq!(o[c], [wps[5].values[c][0], 0.0, 0.0, 0.0, 0.0, 0.0]);
        }
    }
}

#[test]
fn refusals() {
    let w = |t: f64, n: usize| Waypoint {
        t,
        values: vec![[0.0; 6]; n],
    };
    assert_eq!(Trajectory::new(&[], 4), Err(TrajectoryError::Empty));
    assert_eq!(
        Trajectory::new(&[w(0.0, 2), w(0.0, 2)], 4),
        Err(TrajectoryError::Duration(0))
    );
    assert_eq!(
        Trajectory::new(&[w(0.0, 2), w(1.0, 3)], 4),
        Err(TrajectoryError::Dimension(1))
    );
    assert_eq!(
        Trajectory::new(&[w(0.0, 2), w(1.0, 2)], 6),
        Err(TrajectoryError::Continuity(6))
    );
    let mut bad = w(1.0, 2);
    bad.values[1][0] = f64::NAN;
    assert_eq!(
        Trajectory::new(&[w(0.0, 2), bad], 4),
        Err(TrajectoryError::NonFinite(1))
    );
}

#[test]
fn thesis_trajectory_files_load_and_respect_their_workspaces() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../trajectories");
    let load = |f: &str| fpr_core::parse::load_trajectory(dir.join(f)).unwrap_or_else(|e| panic!("{e}"));
    let t = load("three_drones_17s.toml");
    assert_eq!((t.trajectory.span(), t.trajectory.dim()), ((0.0, 17.0), 9));
    let mut o = vec![[0.0; 6]; 9];
    for k in 0..=1700 {
        t.trajectory.eval(k as f64 * 0.01, &mut o);
        for leg in 6..9 {
            assert!(
                (-std::f64::consts::FRAC_PI_2..-0.1).contains(&o[leg][0]),
                "leg {leg} leaves the singularity-free box"
            );
        }
    }
    for (f, span, reach) in [
        ("two_drones_60s.toml", (0.0, 60.0), (0.0, 1.712)),
        ("experiment_54s.toml", (0.0, 76.0), (0.5, 1.212)),
        ("experiment_34s.toml", (0.0, 56.0), (0.5, 1.212)),
        ("experiment_26s.toml", (0.0, 48.0), (0.5, 1.212)),
    ] {
        let t = load(f);
        assert_eq!((t.trajectory.span(), t.coordinates.len()), (span, 4), "{f}");
        let mut o = vec![[0.0; 6]; 4];
        for k in 0..=(span.1 * 10.0) as usize {
            t.trajectory.eval(k as f64 * 0.1, &mut o);
            let dist = ((o[2][0] - o[0][0]).powi(2) + (o[3][0] - o[1][0]).powi(2)).sqrt();
            assert!(
                dist > reach.0 + 0.15 && dist < reach.1 - 0.1,
                "{f}: drones {dist} m apart at {} s",
                k as f64 * 0.1
            );
        }
    }
    // Errors name the file and the field.
    let bad =
        "name = \"x\"\ncoordinates = [\"a\"]\n[[waypoint]]\nt = 1.0\nq = [0.0]\n[[waypoint]]\nt = 0.5\nq = [1.0]\n";
    let e = fpr_core::parse::parse_trajectory(bad, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.toml") && e.contains("waypoint[1].t") && e.contains("0.5"),
        "{e}"
    );
    let bad = "name = \"x\"\ncoordinates = [\"a\", \"b\"]\n[[waypoint]]\nt = 0.0\nq = [0.0, 1.0, 2.0]\n";
    let e = fpr_core::parse::parse_trajectory(bad, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("waypoint[0].q") && e.contains("expected 2"), "{e}");
}
