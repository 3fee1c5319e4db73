//! One quadrotor flying alone (the identification flights of thesis §4.2.5): position
//! PID → thrust vector → attitude PD on SO(3) → rotor speeds (E1.5 with the
//! saturation priorities of [`super::rotor_command`]).
//!
//! Ours: the thesis's drones flew the identification trajectories manually (§4.2.5) and
//! gives no law; this is the usual cascade of geometric quadrotor control (Lee, Leok,
//! McClamroch 2010), written for a rotor frame whose origin `D` is not the centre of
//! mass (the Pelican's `MZ = −0.16 kg·m`, T4.1), so the moments feed forward the
//! Newton–Euler terms about `D` (E4.3).
//!
//! Robot requirements (checked by [`SingleDrone::new`]): one rigid drone, coordinates
//! `x, y, z` (the world position of `D`, the passive coordinates `q_p`, forces along
//! `x, y, z`) and `psi, theta, phi` with `R_d = R_z(ψ) R_y(θ) R_x(φ)` (the convention
//! of §4.2.1), verified by forward kinematics at a test configuration.
//!
//! One tick, with `e = p^d − p`, `ė = ṗ^d − ṗ`:
//! * `a = p̈^d + K_p e + K_d ė + K_i ∫e` (integral bounded per axis);
//! * `f = m (a − g)` with `m` the robot's mass, `g = [0 0 −g]`; its horizontal part is
//!   scaled down so that the tilt stays below `max_tilt`, and `f_z ≥ 0.2 m g`;
//! * `z^d = f/|f|`, `x^d` in the plane of `z^d` and `[cos ψ^d, sin ψ^d, 0]` (`ψ^d` from
//!   the reference's heading, 0 by default); thrust `T = f · z_d` (current axis), at
//!   most 80 % of the rotors' maximum (the moments keep some authority);
//! * `e_R = ½ (R^dᵀ R − Rᵀ R^d)^∨`, `ω` the body rate (from `η̇`, ZYX);
//!   `α = −K_R e_R − K_ω ω`;
//! * moments at `D` in `F_d`: `m = J_D α + ω × J_D ω + ms × [0 0 T/m]` (E4.3 with the
//!   specific force of the commanded thrust; `Rᵀ(a − g)` would be unbounded when the
//!   position error saturates the tilt);
//! * rotor speeds by [`rotor_speeds`].

use super::rotor_command::{RotorCommand, rotor_speeds};
use super::{Controller, Estimate, Flags, Reference, ReferenceSpace, Signal};
use crate::data::Data;
use crate::fmath::{sin_cos, sqrt};
use crate::kinematics;
use crate::model::{Attachment, Model};
use crate::rotation::zyx;
use alloc::boxed::Box;
use nalgebra::{Matrix3, Vector3};

/// Gains and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct SingleDroneParams {
    /// Position gains `K_p` (1/s²), `K_d` (1/s), `K_i` (1/s³) per world axis x, y, z.
    pub kp: [f64; 3],
    /// See `kp`.
    pub kd: [f64; 3],
    /// See `kp`.
    pub ki: [f64; 3],
    /// Bound on each `|∫e|`, m·s.
    pub integral_limit: [f64; 3],
    /// Attitude gain `K_R`, rad/s² per rad.
    pub k_attitude: f64,
    /// Rate gain `K_ω`, 1/s.
    pub k_rate: f64,
    /// Largest tilt of the thrust vector, rad, in `(0, π/2)`.
    pub max_tilt: f64,
}

impl SingleDroneParams {
    /// Our defaults (position ω_n ≈ 2.4 rad/s, attitude ω_n = 10 rad/s).
    pub fn default_gains() -> Self {
        Self {
            kp: [6.0; 3],
            kd: [5.0; 3],
            ki: [1.0; 3],
            integral_limit: [0.5; 3],
            k_attitude: 100.0,
            k_rate: 20.0,
            max_tilt: 0.6,
        }
    }

    /// Checks every gain (finite, non-negative; tilt in `(0, π/2)`).
    pub fn validate(&self) -> Result<(), &'static str> {
        let all = self
            .kp
            .iter()
            .chain(&self.kd)
            .chain(&self.ki)
            .chain([&self.k_attitude, &self.k_rate]);
        for v in all {
            if !(v.is_finite() && *v >= 0.0) {
                return Err("gains must be finite and non-negative");
            }
        }
        if self.integral_limit.iter().any(|v| v.is_nan() || *v < 0.0) {
            return Err("integral_limit must be non-negative");
        }
        if !(self.max_tilt > 0.0 && self.max_tilt < core::f64::consts::FRAC_PI_2) {
            return Err("max_tilt must be in (0, pi/2) rad");
        }
        Ok(())
    }
}

/// Why a robot cannot be flown by [`SingleDrone`].
#[derive(Debug, Clone, PartialEq)]
pub enum SingleDroneError {
    /// Not exactly one drone, or not a rigid one.
    NotSingleRigidDrone,
    /// A required coordinate is missing (its name).
    MissingCoordinate(&'static str),
    /// The passive coordinates are not `[x, y, z]` with forces along x, y, z.
    PassiveCoordinates,
    /// `x, y, z, psi, theta, phi` do not give the rotor frame's position and
    /// `R_z(ψ)R_y(θ)R_x(φ)` (forward kinematics differs by this much, m or rad).
    Convention(f64),
    /// Gains refused.
    Params(&'static str),
}

impl core::fmt::Display for SingleDroneError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotSingleRigidDrone => f.write_str("single_drone: the robot must have exactly one rigid drone"),
            Self::MissingCoordinate(c) => write!(f, "single_drone: the robot has no coordinate `{c}`"),
            Self::PassiveCoordinates => {
                f.write_str("single_drone: [passive] must be coordinates = [x, y, z], force_axes = [x, y, z]")
            }
            Self::Convention(e) => write!(
                f,
                "single_drone: x, y, z, psi, theta, phi are not the rotor frame's position and Z-Y-X angles (forward kinematics differs by {e:.3e})"
            ),
            Self::Params(m) => write!(f, "single_drone: {m}"),
        }
    }
}

/// Internal signals of the last tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SingleDroneStatus {
    /// Desired attitude `[φ^d, θ^d, ψ^d]` (Z-Y-X angles of `R^d`), rad.
    pub attitude_desired: [f64; 3],
    /// Thrust requested, N (after the 80 % cap of the module documentation).
    pub thrust: f64,
    /// Thrust the law demanded before that cap, N (one drone; the `thrust_desired_`
    /// signal every law reports, whose peak `fpr fly` prints).
    pub thrust_desired: [f64; 1],
    /// Moments requested at `D` in `F_d`, N·m.
    pub moment: [f64; 3],
    /// Position error `p^d − p`, m.
    pub position_error: [f64; 3],
    /// Flags.
    pub flags: Flags,
}

/// The law ([module documentation](self)).
#[derive(Debug, Clone)]
pub struct SingleDrone {
    params: SingleDroneParams,
    /// Indices of x, y, z, psi, theta, phi in `q`.
    idx: [usize; 6],
    mass: f64,
    /// Inertia at `D` in `F_d`, kg·m².
    j_d: Matrix3<f64>,
    /// First moment `m·DG` in `F_d`, kg·m.
    ms: Vector3<f64>,
    gravity: Vector3<f64>,
    integral: [f64; 3],
    rotors: [RotorCommand; 1],
    status: SingleDroneStatus,
}

impl SingleDrone {
    /// The law for `model` (requirements in the module documentation).
    pub fn new(params: SingleDroneParams, model: &Model) -> Result<Self, SingleDroneError> {
        params.validate().map_err(SingleDroneError::Params)?;
        let [drone] = model.drones.as_slice() else {
            return Err(SingleDroneError::NotSingleRigidDrone);
        };
        let Attachment::Rigid {
            body, rotation, origin, ..
        } = drone.attachment
        else {
            return Err(SingleDroneError::NotSingleRigidDrone);
        };
        let names = ["x", "y", "z", "psi", "theta", "phi"];
        let mut idx = [0; 6];
        for (k, n) in names.iter().enumerate() {
            idx[k] = model
                .coordinate_index(n)
                .ok_or(SingleDroneError::MissingCoordinate(n))?;
        }
        if model.passive_coordinates.as_slice() != &idx[..3] || model.force_axes != [0, 1, 2] {
            return Err(SingleDroneError::PassiveCoordinates);
        }
        // The convention, by forward kinematics at a configuration away from symmetries.
        let mut data = Data::new(model);
        let mut q = alloc::vec![0.0; model.nq()];
        let test = [0.3, -0.2, 1.1, 0.7, -0.4, 0.25];
        for k in 0..6 {
            q[idx[k]] = test[k];
        }
        kinematics::forward_kinematics(model, &mut data, &q).map_err(|_| SingleDroneError::Convention(f64::NAN))?;
        let r_b = data.rotations[body];
        let r_d = r_b * rotation;
        let p_d = data.positions[body] + r_b * origin;
        let err = (r_d - zyx(test[3], test[4], test[5])).abs().max()
            + (p_d - Vector3::new(test[0], test[1], test[2])).abs().max();
        if !(err < 1e-9) {
            return Err(SingleDroneError::Convention(err));
        }
        // Inertial parameters of the drone body moved to D and turned into F_d.
        let bi = model.bodies[body].inertia;
        let m_body = bi.mass;
        let c = bi.ms / m_body;
        let steiner = |r: &Vector3<f64>| (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * m_body;
        let i_g = bi.i_o - steiner(&c);
        let dc = c - origin;
        let j_d = rotation.transpose() * (i_g + steiner(&dc)) * rotation;
        let ms = rotation.transpose() * dc * m_body;
        let mass: f64 = model.bodies.iter().map(|b| b.inertia.mass).sum();
        Ok(Self {
            params,
            idx,
            mass,
            j_d,
            ms,
            gravity: model.gravity,
            integral: [0.0; 3],
            rotors: [RotorCommand::idle(&drone.rotors)],
            status: SingleDroneStatus::default(),
        })
    }

    /// The gains.
    pub fn params(&self) -> &SingleDroneParams {
        &self.params
    }

    /// The status of the last tick.
    pub fn status(&self) -> &SingleDroneStatus {
        &self.status
    }

    fn invalid(&mut self) -> Flags {
        let f = Flags {
            invalid_input: true,
            ..Flags::default()
        };
        self.status.flags = f;
        f
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Controller for SingleDrone {
    fn name(&self) -> &'static str {
        "single_drone"
    }

    fn reference_space(&self) -> ReferenceSpace {
        ReferenceSpace::Passive
    }

    fn reset(&mut self) {
        self.integral = [0.0; 3];
        let rotors = self.rotors;
        self.status = SingleDroneStatus::default();
        self.rotors = rotors;
    }

    fn step(&mut self, model: &Model, r: &Reference<'_>, e: &Estimate<'_>, dt: f64) -> Flags {
        let nq = model.nq();
        let psi_ok = r.psi.is_empty() || r.psi.len() == 1;
        if r.q.len() != 3
            || r.qd.len() != 3
            || r.qdd.len() != 3
            || e.q.len() != nq
            || e.qd.len() != nq
            || !psi_ok
            || !(dt.is_finite() && dt > 0.0)
            || !finite(r.q)
            || !finite(r.qd)
            || !finite(r.qdd)
            || !finite(r.psi)
            || !finite(e.q)
            || !finite(e.qd)
            || model.drones.len() != 1
        {
            return self.invalid();
        }
        let p = &self.params;
        let ix = &self.idx;
        let mut a = Vector3::zeros();
        for k in 0..3 {
            let ep = r.q[k] - e.q[ix[k]];
            let ev = r.qd[k] - e.qd[ix[k]];
            let lim = p.integral_limit[k];
            self.integral[k] = (self.integral[k] + ep * dt).clamp(-lim, lim);
            a[k] = r.qdd[k] + p.kp[k] * ep + p.kd[k] * ev + p.ki[k] * self.integral[k];
            self.status.position_error[k] = ep;
        }
        let mut f = (a - self.gravity) * self.mass;
        let g = self.gravity.norm();
        let mut clamped = false;
        if f[2] < 0.2 * self.mass * g {
            f[2] = 0.2 * self.mass * g;
            clamped = true;
        }
        let h = sqrt(f[0] * f[0] + f[1] * f[1]);
        let h_max = f[2] * crate::fmath::tan(p.max_tilt);
        if h > h_max {
            f[0] *= h_max / h;
            f[1] *= h_max / h;
        }
        let (psi, theta, phi) = (e.q[ix[3]], e.q[ix[4]], e.q[ix[5]]);
        let rot = zyx(psi, theta, phi);
        let psi_d = r.psi.first().copied().unwrap_or(0.0);
        let z_d = f.normalize();
        let (sp, cp) = sin_cos(psi_d);
        let y_d = z_d.cross(&Vector3::new(cp, sp, 0.0)).normalize();
        let x_d = y_d.cross(&z_d);
        let r_des = Matrix3::from_columns(&[x_d, y_d, z_d]);
        // Thrust at most 80 % of the rotors' maximum: the moments keep some authority
        // (the allocation keeps the thrust first, then scales the moments down).
        let rp = &model.drones[0].rotors.params;
        let t_max = 0.8 * 4.0 * rp.k_t * rp.speed_max * rp.speed_max;
        let demanded = f.dot(&rot.column(2).into_owned());
        let thrust = demanded.min(t_max);
        let m_err = r_des.transpose() * rot - rot.transpose() * r_des;
        let e_r = Vector3::new(m_err[(2, 1)], m_err[(0, 2)], m_err[(1, 0)]) * 0.5;
        // Body rates from the Z-Y-X rates.
        let (psd, thd, phd) = (e.qd[ix[3]], e.qd[ix[4]], e.qd[ix[5]]);
        let (st, ct) = sin_cos(theta);
        let (sf, cf) = sin_cos(phi);
        let w = Vector3::new(phd - st * psd, cf * thd + sf * ct * psd, -sf * thd + cf * ct * psd);
        let alpha = -e_r * p.k_attitude - w * p.k_rate;
        // The specific force the commanded thrust produces (bounded, unlike `a − g`).
        let sf_cmd = Vector3::new(0.0, 0.0, thrust / self.mass);
        let moment = self.j_d * alpha + w.cross(&(self.j_d * w)) + self.ms.cross(&sf_cmd);
        let cmd = rotor_speeds(&model.drones[0].rotors, thrust, &moment);
        self.rotors[0] = cmd;
        let ang = crate::rotation::zyx_angles(&r_des);
        let st = &mut self.status;
        st.attitude_desired = [ang[2], ang[1], ang[0]];
        st.thrust = thrust;
        st.thrust_desired = [demanded];
        st.moment = [moment[0], moment[1], moment[2]];
        st.flags = Flags {
            rotor_saturated: cmd.saturated(),
            vertical_thrust_clamped: clamped,
            ..Flags::default()
        };
        st.flags
    }

    fn rotors(&self) -> &[RotorCommand] {
        &self.rotors
    }

    fn attitude_setpoint(&self) -> &[f64] {
        &[]
    }

    fn flags(&self) -> Flags {
        self.status.flags
    }

    fn signals(&self, visit: &mut dyn FnMut(Signal<'_>)) {
        let st = &self.status;
        visit(Signal::Scalar("thrust", st.thrust));
        visit(Signal::Vector("thrust_desired_", &st.thrust_desired));
        visit(Signal::Vector("moment_", &st.moment));
        visit(Signal::Vector("attitude_desired_", &st.attitude_desired));
        visit(Signal::Vector("position_error_", &st.position_error));
    }

    fn as_any(&self) -> &dyn core::any::Any {
        self
    }

    fn boxed_clone(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}
