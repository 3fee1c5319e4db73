//! Attitude and heading reference system (AHRS) of annex B.1: the attitude of a drone
//! from its IMU alone — gyroscope, accelerometer and, optionally, magnetometer — for
//! the IMU route of the identification (§4.2.2, item 1).
//!
//! # What the annex says, and what we built
//! Annex B.1 does not give the vendor's algorithm (the Pelican's LLP computes it); it
//! names the steps: (1) integrate the gyro rates (`ᵈω = T η̇`, "E2.19"), which drifts;
//! (2) an attitude from the accelerometer (gravity direction `u_a`, "E2.1"–"E2.2") and
//! the magnetometer (field direction `u_b`, "E2.3"), solving `z_o = R u_a` ("E2.4") and
//! `ᵒu_b* = R u_b` ("E2.5") under the approximation that the accelerometer reads gravity
//! only; (3) fuse both, possibly estimating the measurement biases, citing the
//! complementary filter on SO(3) of Mahony, Hamel & Pflimlin (2008) and Madgwick (2011).
//! We implement the first of those: Mahony's *explicit complementary filter with bias
//! correction* (Mahony et al. 2008, eq. 32), on a unit quaternion (no representation
//! singularity; the angles are outputs only):
//!
//! * measured directions in `F_d`: `v_a = a_m/‖a_m‖` (≈ `Rᵀ z_o`), `v_b = m_m/‖m_m‖`;
//!   estimated ones `v̂_a = R̂ᵀ z_o`, `v̂_b = R̂ᵀ ᵒu_b*`;
//! * innovation `ω_mes = k_a (v_a × v̂_a) + k_b (v_b × v̂_b)` (rad/s per unit gain; it is
//!   Mahony's `−vex(Σ k_i/2 (v_i v̂_iᵀ − v̂_i v_iᵀ))` with the ½ absorbed in the gains);
//! * `R̂̇ = R̂ [ω_m − b̂ + k_P ω_mes]×`, `b̂̇ = −k_I ω_mes`.
//!
//! Discretised over each IMU period `dt` as `q̂ ← q̂ ⊗ Exp((ω_m − b̂ + k_P ω_mes) dt)`,
//! `b̂ ← b̂ − k_I ω_mes dt` (innovation from the attitude before the step). Near the
//! truth the tilt error obeys `δ̇ = −k_P δ − δb + k_P n_ref`, `δḃ = k_I δ`: a second-order
//! loop of natural frequency `√k_I`, damping `k_P / (2√k_I)`, which low-passes the
//! accelerometer's reference (cut-off ≈ `k_P` rad/s) and high-passes the gyro. A constant
//! gyro bias is rejected (integral action): its components orthogonal to the measured
//! directions are estimated; with the accelerometer alone the component about the
//! vertical — and the yaw — are unobservable (yaw then drifts at the residual bias), as
//! for any gravity-only AHRS. With a magnetometer the whole bias and the yaw converge.
//!
//! Convention: `R = ᵒR_d` (maps `F_d` vectors to `F_o`), `z_o` up, gravity `[0, 0, −g]`;
//! angles `[ψ, θ, φ]` of `R = R_z(ψ) R_y(θ) R_x(φ)` (§4.2.1, [`crate::rotation::zyx`]).
//! The accelerometer reads the specific force `Rᵀ(ξ̈ − g)`, `≈ [0, 0, +g]` at rest.
//!
//! # Misprints of annex B.1 (its equations are numbered E2.1–E2.5, clashing with ch. 2)
//! * "E2.1" `a_d = R_dᵀ g` (with `g = [0 0 −g]`) has the sign of the gravity *vector*:
//!   an accelerometer at rest reads `−R_dᵀ g = +g R_dᵀ z_o` (B.2's E2.6 has it right:
//!   `a_m = ᵈξ̈ − R_dᵀ g`). Hence "E2.2" `u_a = −R_dᵀ z_o` is `u_a = +R_dᵀ z_o`, the
//!   only sign consistent with "E2.4" `z_o − R_d u_a = 0`.
//! * The first item says the accelerometer "measures the acceleration `ᵈξ̈`"; it
//!   measures the specific force `ᵈξ̈ − R_dᵀ g` (§4.2.1 writes `ᵈξ̈ + R_d⁻¹ g`, §4.2.2
//!   `ᵈξ̈ − R⁻¹ g`: the second is right).
//! * "E2.19" (`ᵈω = T_d η̇`, Bryant angles) is cited for the drone, whose angles follow
//!   `R_z R_y R_x`; irrelevant here (no angle integration).
//!
//! # Parameters ([`AhrsParams::default`]; the thesis gives none — the vendor's are unknown)
//! Ours: `k_P = 1 rad/s`, `k_I = 0.1 rad/s²` (damping `k_P/(2√k_I) ≈ 1.6`, no
//! overshoot; the slow pole `≈ k_I/k_P` gives the bias a time constant of ≈ 10 s),
//! `k_a = 1`, `k_b = 1` (relative weights, gravity and field), an accelerometer gate: no
//! accelerometer correction when `|‖a_m‖ − g| > 0.2 g` (ours: the reading is then far
//! from gravity, B.1's approximation at its worst; the gate does not see horizontal
//! accelerations, which change `‖a_m‖` only at second order).
//!
//! Accuracy (what the tests check): in the linearised loop the tilt error is the
//! accelerometer's direction error `ε` (the angle between the specific force and the
//! true vertical, `≈ ‖a_h‖/g`) through `k_P s / (s² + k_P s + k_I)`, plus the gyro noise
//! through `s / (s² + k_P s + k_I)`; hence `|δ| ≤ ‖h‖₁ max ε + noise`, `‖h‖₁ ≈ 1.67` for
//! the defaults (1 with `k_I = 0`).
//!
//! No allocation, no panic in [`Ahrs::update`].

use crate::fmath::{atan2, sqrt};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Constants of the [`Ahrs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AhrsParams {
    /// Gravity magnitude `g`, m/s² (9.81).
    pub gravity: f64,
    /// Proportional gain `k_P` on the innovation, rad/s (1.0, ours).
    pub k_p: f64,
    /// Integral gain `k_I` (bias estimation), rad/s² (0.1, ours); 0 disables the bias.
    pub k_i: f64,
    /// Weight `k_a` of the accelerometer direction (1.0).
    pub k_accel: f64,
    /// Weight `k_b` of the magnetometer direction (1.0); used only when a reading is given.
    pub k_mag: f64,
    /// Accelerometer gate: the gravity direction is used only while
    /// `|‖a_m‖ − g| ≤ accel_gate · g` (0.2, ours). Dimensionless.
    pub accel_gate: f64,
    /// Earth's field direction `ᵒu_b*` in `F_o` (calibration, "E2.5"); any non-zero
    /// vector (normalised on use), any unit (e.g. µT). Default `[1, 0, 0]`.
    pub mag_reference: Vector3<f64>,
    /// Largest admitted estimated bias per axis, rad/s (0.5): the estimate is clamped.
    pub bias_limit: f64,
}

impl Default for AhrsParams {
    fn default() -> Self {
        Self {
            gravity: 9.81,
            k_p: 1.0,
            k_i: 0.1,
            k_accel: 1.0,
            k_mag: 1.0,
            accel_gate: 0.2,
            mag_reference: Vector3::new(1.0, 0.0, 0.0),
            bias_limit: 0.5,
        }
    }
}

/// Why [`AhrsParams`] were refused (field name and value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AhrsParamsError {
    /// A field is negative, zero where it must be positive, or not finite.
    Invalid {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
    },
    /// `mag_reference` is zero or not finite.
    MagReference,
}

impl core::fmt::Display for AhrsParamsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Invalid { field, value } => write!(f, "AHRS parameter `{field}` = {value} is invalid"),
            Self::MagReference => f.write_str("AHRS parameter `mag_reference` must be a finite non-zero vector"),
        }
    }
}

impl core::error::Error for AhrsParamsError {}

impl AhrsParams {
    /// Checks every field: `gravity`, `k_p`, `accel_gate`, `bias_limit` positive; `k_i`,
    /// `k_accel`, `k_mag` non-negative; all finite; `mag_reference` non-zero.
    pub fn validate(&self) -> Result<(), AhrsParamsError> {
        let pos = [
            ("gravity", self.gravity),
            ("k_p", self.k_p),
            ("accel_gate", self.accel_gate),
            ("bias_limit", self.bias_limit),
        ];
        for (field, value) in pos {
            if !(value.is_finite() && value > 0.0) {
                return Err(AhrsParamsError::Invalid { field, value });
            }
        }
        for (field, value) in [("k_i", self.k_i), ("k_accel", self.k_accel), ("k_mag", self.k_mag)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(AhrsParamsError::Invalid { field, value });
            }
        }
        let n = self.mag_reference.norm();
        if !(n.is_finite() && n > 0.0) {
            return Err(AhrsParamsError::MagReference);
        }
        Ok(())
    }
}

/// What one [`Ahrs::update`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AhrsStatus {
    /// This update initialised the attitude from the accelerometer (and magnetometer).
    pub initialized: bool,
    /// The accelerometer correction was used (reading finite, non-zero, within the gate).
    pub accel_used: bool,
    /// The magnetometer correction was used.
    pub mag_used: bool,
    /// The gyro reading or `dt` was not finite (or `dt ≤ 0`): the step was skipped.
    pub invalid_input: bool,
}

/// The filter's state: attitude `q̂` (`ᵒR_d`) and gyro bias `b̂` (rad/s, `F_d`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ahrs {
    params: AhrsParams,
    mag_ref: Vector3<f64>,
    q: UnitQuaternion<f64>,
    bias: Vector3<f64>,
    rate: Vector3<f64>,
    initialized: bool,
}

fn unit(v: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n = v.norm();
    (n.is_finite() && n > 0.0).then(|| v / n)
}

impl Ahrs {
    /// A filter with checked `params`, not initialised (the first update initialises it).
    pub fn new(params: AhrsParams) -> Result<Self, AhrsParamsError> {
        params.validate()?;
        Ok(Self {
            mag_ref: params.mag_reference / params.mag_reference.norm(),
            params,
            q: UnitQuaternion::identity(),
            bias: Vector3::zeros(),
            rate: Vector3::zeros(),
            initialized: false,
        })
    }

    /// Forgets the attitude and the bias: the next update re-initialises.
    pub fn reset(&mut self) {
        self.q = UnitQuaternion::identity();
        self.bias = Vector3::zeros();
        self.rate = Vector3::zeros();
        self.initialized = false;
    }

    /// Sets the attitude (`ᵒR_d`, normalised on use) and the gyro bias (rad/s, `F_d`),
    /// and marks the filter initialised.
    pub fn set_state(&mut self, rotation: &Matrix3<f64>, bias: &Vector3<f64>) {
        self.q = UnitQuaternion::from_matrix(rotation);
        self.bias = *bias;
        self.initialized = true;
    }

    /// The parameters.
    pub fn params(&self) -> &AhrsParams {
        &self.params
    }

    /// Estimated attitude as a unit quaternion (`ᵒR_d`).
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        self.q
    }

    /// Estimated `ᵒR_d`.
    pub fn rotation(&self) -> Matrix3<f64> {
        self.q.to_rotation_matrix().into_inner()
    }

    /// Estimated angles `[ψ, θ, φ]` of `R = R_z(ψ)R_y(θ)R_x(φ)`, rad (`θ ∈ [−π/2, π/2]`).
    pub fn angles_zyx(&self) -> Vector3<f64> {
        crate::rotation::zyx_angles(&self.rotation())
    }

    /// Estimated gyro bias `b̂`, rad/s, `F_d`.
    pub fn bias(&self) -> Vector3<f64> {
        self.bias
    }

    /// Bias-corrected angular velocity `ω_m − b̂` of the last update, rad/s, `F_d`.
    pub fn rate(&self) -> Vector3<f64> {
        self.rate
    }

    /// Whether the attitude has been initialised.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// The attitude that solves "E2.4" (and "E2.5" for the yaw when `mag` is given; else
    /// yaw 0) exactly: `θ = atan2(−v_x, √(v_y² + v_z²))`, `φ = atan2(v_y, v_z)` from
    /// `v = a_m/‖a_m‖ = Rᵀ z_o = [−sθ, cθ sφ, cθ cφ]`. `None` if `accel` is zero or not finite.
    pub fn attitude_from_vectors(&self, accel: &Vector3<f64>, mag: Option<&Vector3<f64>>) -> Option<Matrix3<f64>> {
        let v = unit(accel)?;
        let theta = atan2(-v[0], sqrt(v[1] * v[1] + v[2] * v[2]));
        let phi = atan2(v[1], v[2]);
        let tilt = crate::rotation::rot_y(theta) * crate::rotation::rot_x(phi);
        let mut psi = 0.0;
        if let Some(m) = mag.and_then(unit) {
            // R_z(ψ) (R_tilt m) = ᵒu_b*: ψ is the angle from the horizontal part of
            // h = R_tilt m to that of the reference.
            let h = tilt * m;
            let r = self.mag_ref;
            if h[0] * h[0] + h[1] * h[1] > 1e-12 && r[0] * r[0] + r[1] * r[1] > 1e-12 {
                psi = atan2(r[1], r[0]) - atan2(h[1], h[0]);
            }
        }
        Some(crate::rotation::rot_z(psi) * tilt)
    }

    /// One IMU period: `gyro` `ω_m` (rad/s, `F_d`), `accel` `a_m` (specific force, m/s²,
    /// `F_d`), optional `mag` (any unit, `F_d`), `dt` (s) since the previous reading.
    /// The first valid call initialises the attitude with
    /// [`Self::attitude_from_vectors`] (bias 0) and does not integrate. No allocation.
    pub fn update(
        &mut self,
        gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
        dt: f64,
    ) -> AhrsStatus {
        let mut st = AhrsStatus::default();
        if !self.initialized {
            if let Some(r) = self.attitude_from_vectors(accel, mag) {
                self.q = UnitQuaternion::from_matrix(&r);
                self.bias = Vector3::zeros();
                self.initialized = true;
                st.initialized = true;
                if gyro.iter().all(|v| v.is_finite()) {
                    self.rate = *gyro;
                }
            } else {
                st.invalid_input = true;
            }
            return st;
        }
        if !(dt.is_finite() && dt > 0.0 && gyro.iter().all(|v| v.is_finite())) {
            st.invalid_input = true;
            return st;
        }
        let p = &self.params;
        let rt = self.q.to_rotation_matrix().into_inner().transpose();
        let mut w_mes = Vector3::zeros();
        if let Some(va) = unit(accel) {
            let n = accel.norm();
            if (n - p.gravity).abs() <= p.accel_gate * p.gravity && p.k_accel > 0.0 {
                let va_hat = rt.column(2).into_owned(); // R̂ᵀ z_o
                w_mes += va.cross(&va_hat) * p.k_accel;
                st.accel_used = true;
            }
        }
        if let Some(vb) = mag.and_then(unit)
            && p.k_mag > 0.0
        {
            let vb_hat = rt * self.mag_ref;
            w_mes += vb.cross(&vb_hat) * p.k_mag;
            st.mag_used = true;
        }
        let rate = gyro - self.bias;
        let w = rate + w_mes * p.k_p;
        self.q = UnitQuaternion::new_normalize((self.q * UnitQuaternion::from_scaled_axis(w * dt)).into_inner());
        if p.k_i > 0.0 {
            let lim = p.bias_limit;
            self.bias -= w_mes * (p.k_i * dt);
            self.bias = self.bias.map(|b| b.clamp(-lim, lim));
        }
        self.rate = rate;
        st
    }
}
