//! The validated, precomputed model of one robot.

use crate::description::{
    AttachmentDescription, BodyPart, InertialParameters, JointKind, RobotDescription, RotorsDescription,
};
use crate::error::{ModelError, ModelErrorKind as K};
use crate::rotation::{rot_x, rot_z};
use crate::spatial::BodyInertia;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, Matrix3, Matrix4, Matrix6x4, Vector3};

/// One body of the DHKK tree, with its constant transform precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Name from the description.
    pub name: String,
    /// Index of the antecedent body (`None`: the world frame `F_o`). Always smaller
    /// than this body's index (bodies are stored parents first).
    pub parent: Option<usize>,
    /// Joint kind.
    pub joint: JointKind,
    /// Index of the joint's coordinate in `q` (`None` for fixed joints).
    pub coordinate: Option<usize>,
    /// DHKK parameters `[γ, b, α, d, θ, r]` (rad, m; `θ`, `r` constant parts).
    pub dhkk: [f64; 6],
    /// Rotation `Rot(z,γ) Rot(x,α)` of the constant part of the transform.
    pub fixed_rotation: Matrix3<f64>,
    /// Translation `Rot(z,γ) [d, 0, b]` of the constant part, m, antecedent frame.
    pub fixed_translation: Vector3<f64>,
    /// `Rot(z,γ) Rot(x,α) Rot(z,θ)` for joints that do not rotate (prismatic, fixed).
    pub constant_rotation: Matrix3<f64>,
    /// Inertia (Khalil's parameters) in the body frame.
    pub inertia: BodyInertia,
    /// Passive architecture or drone.
    pub part: BodyPart,
}

impl Body {
    /// Transform `ᵃⁿᵗT_j` for joint value `q` (ignored for fixed joints):
    /// `(R, p)` with `R = Rot(z,γ)Rot(x,α)Rot(z,θ + q_rev)`,
    /// `p = Rot(z,γ)[d,0,b] + Rot(z,γ)Rot(x,α)[0,0,r + q_pri]`.
    pub fn local_transform(&self, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (theta, r) = match self.joint {
            JointKind::Revolute => (self.dhkk[4] + q, self.dhkk[5]),
            JointKind::Prismatic => (self.dhkk[4], self.dhkk[5] + q),
            JointKind::Fixed => (self.dhkk[4], self.dhkk[5]),
        };
        let f = &self.fixed_rotation;
        let rot = if self.joint == JointKind::Revolute {
            // R_f Rot(z,θ) by columns: [c·x_f + s·y_f, −s·x_f + c·y_f, z_f].
            let (s, c) = crate::fmath::sin_cos(theta);
            let (x, y) = (f.column(0), f.column(1));
            Matrix3::from_columns(&[x * c + y * s, y * c - x * s, f.column(2).into_owned()])
        } else {
            self.constant_rotation
        };
        let p = self.fixed_translation + f.column(2) * r;
        (rot, p)
    }
}

/// Rotors of one quadrotor, with the allocation of E1.3–E1.5 precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Rotors {
    /// The description's constants (`k_t`, `k_d`, `d`, spins, speed limits).
    pub params: RotorsDescription,
    /// Rotor positions `D_1..D_4` in the rotor frame `F_d`, m. Going counter-clockwise
    /// about `z_d`, `x_d` meets rotors 2, 4, 1, 3 (the bisector convention of §1.1.1),
    /// at distance `d/√2` from `D`.
    pub positions: [Vector3<f64>; 4],
    /// `Q` of E1.4: wrench `[f; m]` at `D` in `F_d` = `Q Ω`, `Ω = [ω_1², …, ω_4²]`.
    pub allocation: Matrix6x4<f64>,
    /// `Q_r⁻¹` of E1.5 (inverse of rows 3..6 of `Q`): `Ω = Q_r⁻¹ [f_z; m]`.
    pub allocation_inverse: Matrix4<f64>,
}

/// How a drone is attached, resolved to indices.
#[derive(Debug, Clone, PartialEq)]
pub enum Attachment {
    /// Spherical joint at the drone's centre of mass (chapter 2).
    Spherical {
        /// Drone inertia at its centre of mass, in `F_i`, kg·m².
        inertia: Matrix3<f64>,
    },
    /// The drone is tree body `body`; its rotor frame is `(rotation, origin)` in that body's frame.
    Rigid {
        /// Tree body carrying the rotors.
        body: usize,
        /// Columns: rotor-frame axes `x_d, y_d, z_d` in the body frame.
        rotation: Matrix3<f64>,
        /// Rotor-frame origin `D` in the body frame, m.
        origin: Vector3<f64>,
        /// First body of the drone's chain (its joint with the passive architecture).
        root: usize,
    },
}

/// One drone, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Drone {
    /// Name.
    pub name: String,
    /// Attachment.
    pub attachment: Attachment,
    /// Rotors.
    pub rotors: Rotors,
    /// Passive body on which the drone's force acts in the decoupled model.
    pub joint_body: usize,
    /// Point `O_i` of [`Drone::joint_body`] where it acts (body frame), m: the spherical
    /// joint, or the joint axis point of a rigid drone's chain (its DHKK origin).
    pub joint_point: Vector3<f64>,
    /// Drone mass (lumped at `O_i` in `M_t`, `c_t`), kg.
    pub mass: f64,
}

/// A validated robot model: constants only. Pair it with a [`crate::Data`].
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Robot name.
    pub name: String,
    /// Gravity vector `[0, 0, −g]`, m/s², world frame.
    pub gravity: Vector3<f64>,
    /// Names of the generalized coordinates, in the order of `q`.
    pub coordinates: Vec<String>,
    /// Bodies, parents before children.
    pub bodies: Vec<Body>,
    /// Drones.
    pub drones: Vec<Drone>,
    /// Indices (in `q`) of the passive coordinates `q_p`.
    pub passive_coordinates: Vec<usize>,
    /// World axes (0 = x, 1 = y, 2 = z) along which drone forces act in the passive model.
    pub force_axes: Vec<usize>,
    /// Names of the full-model orientation coordinates `q_a` (§3.2.4).
    pub attitude_names: Vec<String>,
    /// `Ψ` (E3.44): `q̇_a = Ψ q̇`, size `n_a × n_q`.
    pub psi: DMatrix<f64>,
    /// For each body, the bodies with a movable joint from the root to it (itself included).
    pub(crate) chains: Vec<Vec<usize>>,
    /// Inertias of the passive architecture alone (drone bodies zeroed): `M_p`, `c_p`.
    pub(crate) inertia_passive: Vec<BodyInertia>,
    /// Passive inertias plus the drone masses lumped at `O_i`: `M_t`, `c_t`.
    pub(crate) inertia_lumped: Vec<BodyInertia>,
    /// All bodies' inertias (full model).
    pub(crate) inertia_full: Vec<BodyInertia>,
}

/// Which inertias a dynamics algorithm uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InertiaSet {
    /// Passive architecture only (`M_p`, `c_p`, E2.10).
    Passive,
    /// Passive architecture with the drone masses lumped at their joints (`M_t`, `c_t`, E2.17).
    Lumped,
    /// Every body of the tree (full-system model, E3.40).
    Full,
}

impl Model {
    /// Number of generalized coordinates `n_q`.
    pub fn nq(&self) -> usize {
        self.coordinates.len()
    }
    /// Number of passive coordinates `n_p`.
    pub fn np(&self) -> usize {
        self.passive_coordinates.len()
    }
    /// Number of drones `n`.
    pub fn n_drones(&self) -> usize {
        self.drones.len()
    }
    /// Number of rows of `J_p`: `n × (number of force axes)`.
    pub fn n_force_rows(&self) -> usize {
        self.drones.len() * self.force_axes.len()
    }
    /// Number of drones attached by spherical joints (they carry `η_i` in `q_a`).
    pub fn n_spherical(&self) -> usize {
        self.drones
            .iter()
            .filter(|d| matches!(d.attachment, Attachment::Spherical { .. }))
            .count()
    }
    /// Index of a body by name.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }
    /// Index of a coordinate by name.
    pub fn coordinate_index(&self, name: &str) -> Option<usize> {
        self.coordinates.iter().position(|c| c == name)
    }
    /// Inertias of one set, indexed like [`Model::bodies`].
    pub fn inertias(&self, set: InertiaSet) -> &[BodyInertia] {
        match set {
            InertiaSet::Passive => &self.inertia_passive,
            InertiaSet::Lumped => &self.inertia_lumped,
            InertiaSet::Full => &self.inertia_full,
        }
    }
    /// Bodies with a movable joint between the world and `body` (itself included), root first.
    pub fn chain(&self, body: usize) -> &[usize] {
        &self.chains[body]
    }

    /// Validates a description and builds the model. Errors name the field
    /// (e.g. `body.B1.inertia.mass`) and the offending value.
    pub fn from_description(desc: &RobotDescription) -> Result<Self, ModelError> {
        build(desc)
    }
}

fn finite(field: &str, v: f64) -> Result<f64, ModelError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ModelError::new(field, format!("{v}"), K::NonFinite))
    }
}

fn finite_all(field: &str, vs: &[f64]) -> Result<(), ModelError> {
    for v in vs {
        finite(field, *v)?;
    }
    Ok(())
}

fn fmt_slice(v: &[f64]) -> String {
    let mut s = String::from("[");
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        s.push_str(&format!("{x}"));
    }
    s.push(']');
    s
}

/// Checks mass and inertia of a body; `allow_zero` for virtual bodies.
pub(crate) fn check_inertia(field: &str, p: &BodyInertia, allow_zero: bool) -> Result<(), ModelError> {
    let mf = format!("{field}.mass");
    if p.mass < 0.0 || (!allow_zero && p.mass == 0.0) {
        let kind = if allow_zero {
            K::NegativeMass
        } else {
            K::NonPositiveMass
        };
        return Err(ModelError::new(mf, format!("{}", p.mass), kind));
    }
    if p.mass == 0.0 {
        if p.ms.norm() > 0.0 || p.i_o.norm() > 0.0 {
            return Err(ModelError::new(
                mf,
                "0",
                K::Invalid("a massless body must have zero first moments and inertia"),
            ));
        }
        return Ok(());
    }
    let ig = p.inertia_at_com();
    let sym = (ig - ig.transpose()).norm();
    let eig = ig.symmetric_eigen().eigenvalues;
    let mut e = [eig[0], eig[1], eig[2]];
    e.sort_by(|a, b| a.total_cmp(b));
    let value = fmt_slice(&[ig[(0, 0)], ig[(1, 1)], ig[(2, 2)], ig[(0, 1)], ig[(0, 2)], ig[(1, 2)]]);
    let scale = e[2].abs().max(1e-300);
    if sym > 1e-12 * scale || e[0] <= 1e-12 * scale {
        return Err(ModelError::new(
            format!("{field}.inertia"),
            format!("{value} at the centre of mass (principal moments {})", fmt_slice(&e)),
            K::NotPositiveDefinite,
        ));
    }
    if e[0] + e[1] < e[2] * (1.0 - 1e-9) {
        return Err(ModelError::new(
            format!("{field}.inertia"),
            format!("{value} at the centre of mass (principal moments {})", fmt_slice(&e)),
            K::TriangleInequality,
        ));
    }
    Ok(())
}

fn inertia_of(p: &InertialParameters) -> BodyInertia {
    BodyInertia::from_khalil(p.mass, p.first_moment, p.inertia)
}

/// Rotor geometry and allocation (E1.3–E1.5) for the thesis's numbering.
pub(crate) fn build_rotors(field: &str, r: &RotorsDescription) -> Result<Rotors, ModelError> {
    finite_all(field, &[r.k_t, r.k_d, r.d, r.speed_min, r.speed_max])?;
    for (name, v) in [("k_t", r.k_t), ("k_d", r.k_d), ("d", r.d)] {
        if v <= 0.0 {
            return Err(ModelError::new(
                format!("{field}.{name}"),
                format!("{v}"),
                K::RotorLimits,
            ));
        }
    }
    if r.speed_min < 0.0 || r.speed_min >= r.speed_max {
        return Err(ModelError::new(
            format!("{field}.speed_min/speed_max"),
            format!("[{}, {}]", r.speed_min, r.speed_max),
            K::RotorLimits,
        ));
    }
    for s in r.spin {
        if s != 1 && s != -1 {
            return Err(ModelError::new(
                format!("{field}.spin"),
                format!("{:?}", r.spin),
                K::Invalid("each spin must be +1 (direct) or -1"),
            ));
        }
    }
    if r.spin.iter().map(|&s| s as i32).sum::<i32>() != 0 {
        return Err(ModelError::new(
            format!("{field}.spin"),
            format!("{:?}", r.spin),
            K::Invalid("two rotors must spin each way, or yaw cannot be controlled"),
        ));
    }
    let h = r.d / 2.0;
    // Rotor 1 at 225°, 2 at 45°, 3 at 315°, 4 at 135° from x_d (§1.1.1), radius d/√2.
    let positions = [
        Vector3::new(-h, -h, 0.0),
        Vector3::new(h, h, 0.0),
        Vector3::new(h, -h, 0.0),
        Vector3::new(-h, h, 0.0),
    ];
    let mut q = Matrix6x4::zeros();
    for j in 0..4 {
        let f = Vector3::new(0.0, 0.0, r.k_t);
        let m = positions[j].cross(&f) - Vector3::new(0.0, 0.0, r.k_d * r.spin[j] as f64);
        q[(2, j)] = f[2];
        q[(3, j)] = m[0];
        q[(4, j)] = m[1];
        q[(5, j)] = m[2];
    }
    let qr: Matrix4<f64> = q.fixed_rows::<4>(2).into_owned();
    let inv = qr.try_inverse().ok_or_else(|| {
        ModelError::new(
            format!("{field}.spin"),
            format!("{:?}", r.spin),
            K::Invalid("the allocation matrix Q_r is singular"),
        )
    })?;
    Ok(Rotors {
        params: *r,
        positions,
        allocation: q,
        allocation_inverse: inv,
    })
}

fn axis_name(a: &str) -> Option<usize> {
    match a {
        "x" => Some(0),
        "y" => Some(1),
        "z" => Some(2),
        _ => None,
    }
}

fn build(desc: &RobotDescription) -> Result<Model, ModelError> {
    finite("gravity", desc.gravity)?;
    if desc.gravity < 0.0 {
        return Err(ModelError::new(
            "gravity",
            format!("{}", desc.gravity),
            K::Invalid("gravity magnitude must not be negative"),
        ));
    }
    // Coordinates.
    for (i, c) in desc.coordinates.iter().enumerate() {
        if desc.coordinates[..i].contains(c) {
            return Err(ModelError::new("coordinates", c.clone(), K::Duplicate));
        }
    }
    // Body names.
    let nb = desc.bodies.len();
    for (i, b) in desc.bodies.iter().enumerate() {
        if b.name == "world" || desc.bodies[..i].iter().any(|o| o.name == b.name) {
            return Err(ModelError::new(
                format!("body.{}.name", b.name),
                b.name.clone(),
                K::Duplicate,
            ));
        }
    }
    // Resolve antecedents and sort topologically (parents first), detecting cycles.
    let mut ant_idx: Vec<Option<usize>> = Vec::with_capacity(nb);
    for b in &desc.bodies {
        if b.ant == "world" {
            ant_idx.push(None);
        } else {
            match desc.bodies.iter().position(|o| o.name == b.ant) {
                Some(i) => ant_idx.push(Some(i)),
                None => {
                    return Err(ModelError::new(
                        format!("body.{}.ant", b.name),
                        b.ant.clone(),
                        K::UnknownAntecedent,
                    ));
                }
            }
        }
    }
    let mut order: Vec<usize> = Vec::with_capacity(nb);
    let mut placed = vec![false; nb];
    while order.len() < nb {
        let before = order.len();
        for i in 0..nb {
            if !placed[i] && ant_idx[i].is_none_or(|a| placed[a]) {
                placed[i] = true;
                order.push(i);
            }
        }
        if order.len() == before {
            let i = (0..nb).find(|&i| !placed[i]).unwrap_or(0);
            let b = &desc.bodies[i];
            return Err(ModelError::new(format!("body.{}.ant", b.name), b.ant.clone(), K::Cycle));
        }
    }
    let mut new_index = vec![0usize; nb];
    for (k, &i) in order.iter().enumerate() {
        new_index[i] = k;
    }
    let mut used = vec![false; desc.coordinates.len()];
    let mut bodies = Vec::with_capacity(nb);
    for &i in &order {
        let b = &desc.bodies[i];
        let f = format!("body.{}", b.name);
        finite_all(&format!("{f}.dhkk"), &[b.gamma, b.b, b.alpha, b.d, b.theta, b.r])?;
        let p = &b.inertia;
        finite_all(&format!("{f}.inertia"), &[p.mass])?;
        finite_all(&format!("{f}.inertia"), &p.first_moment)?;
        finite_all(&format!("{f}.inertia"), &p.inertia)?;
        let inertia = inertia_of(p);
        check_inertia(&format!("{f}.inertia"), &inertia, true)?;
        let coordinate = match (b.joint, &b.coordinate) {
            (JointKind::Fixed, None) => None,
            (JointKind::Fixed, Some(c)) => {
                return Err(ModelError::new(
                    format!("{f}.q"),
                    c.clone(),
                    K::Invalid("a fixed joint has no coordinate"),
                ));
            }
            (_, None) => {
                return Err(ModelError::new(format!("{f}.q"), "(missing)", K::Coordinate));
            }
            (_, Some(c)) => {
                let k = desc
                    .coordinates
                    .iter()
                    .position(|x| x == c)
                    .ok_or_else(|| ModelError::new(format!("{f}.q"), c.clone(), K::Coordinate))?;
                if used[k] {
                    return Err(ModelError::new(format!("{f}.q"), c.clone(), K::Coordinate));
                }
                used[k] = true;
                Some(k)
            }
        };
        let rz = rot_z(b.gamma);
        bodies.push(Body {
            name: b.name.clone(),
            parent: ant_idx[i].map(|a| new_index[a]),
            joint: b.joint,
            coordinate,
            dhkk: [b.gamma, b.b, b.alpha, b.d, b.theta, b.r],
            fixed_rotation: rz * rot_x(b.alpha),
            constant_rotation: rz * rot_x(b.alpha) * rot_z(b.theta),
            fixed_translation: rz * Vector3::new(b.d, 0.0, b.b),
            inertia,
            part: b.part,
        });
    }
    if let Some(k) = used.iter().position(|u| !u) {
        return Err(ModelError::new(
            "coordinates",
            desc.coordinates[k].clone(),
            K::Invalid("no joint moves this coordinate"),
        ));
    }
    // Movable chains.
    let mut chains: Vec<Vec<usize>> = Vec::with_capacity(nb);
    for k in 0..nb {
        let mut c = match bodies[k].parent {
            Some(p) => chains[p].clone(),
            None => Vec::new(),
        };
        if bodies[k].joint != JointKind::Fixed {
            c.push(k);
        }
        chains.push(c);
    }
    // A drone body's descendants are drone bodies too.
    for k in 0..nb {
        if let Some(p) = bodies[k].parent
            && bodies[p].part == BodyPart::Drone
            && bodies[k].part == BodyPart::Passive
        {
            return Err(ModelError::new(
                format!("body.{}.part", bodies[k].name),
                "passive",
                K::Invalid("a passive body cannot hang from a drone body"),
            ));
        }
    }
    // Drones.
    let mut drones = Vec::with_capacity(desc.drones.len());
    let inertia_passive: Vec<BodyInertia> = bodies
        .iter()
        .map(|b| {
            if b.part == BodyPart::Passive {
                b.inertia
            } else {
                BodyInertia::ZERO
            }
        })
        .collect();
    let inertia_full: Vec<BodyInertia> = bodies.iter().map(|b| b.inertia).collect();
    let mut lumps: Vec<(usize, BodyInertia)> = Vec::new();
    let mut drone_of_body: Vec<Option<usize>> = vec![None; nb];
    for (di, d) in desc.drones.iter().enumerate() {
        let f = format!("drone.{}", d.name);
        if desc.drones[..di].iter().any(|o| o.name == d.name) {
            return Err(ModelError::new(format!("{f}.name"), d.name.clone(), K::Duplicate));
        }
        let rotors = build_rotors(&format!("{f}.rotors"), &d.rotors)?;
        let find = |name: &str, field: &str| -> Result<usize, ModelError> {
            bodies
                .iter()
                .position(|b| b.name == name)
                .ok_or_else(|| ModelError::new(format!("{f}.{field}"), String::from(name), K::MissingBody))
        };
        let drone = match &d.attachment {
            AttachmentDescription::Spherical {
                body,
                point,
                mass,
                inertia,
            } => {
                let bi = find(body, "body")?;
                if bodies[bi].part != BodyPart::Passive {
                    return Err(ModelError::new(
                        format!("{f}.body"),
                        body.clone(),
                        K::Invalid("a spherical drone must be attached to a passive body"),
                    ));
                }
                finite_all(&format!("{f}.point"), point)?;
                finite_all(&format!("{f}.mass"), &[*mass])?;
                finite_all(&format!("{f}.inertia"), inertia)?;
                let bi_inertia = BodyInertia::from_khalil(*mass, [0.0; 3], *inertia);
                check_inertia(&f, &bi_inertia, false)?;
                let p = Vector3::from(*point);
                lumps.push((bi, BodyInertia::point_mass(*mass, &p)));
                Drone {
                    name: d.name.clone(),
                    attachment: Attachment::Spherical {
                        inertia: bi_inertia.i_o,
                    },
                    rotors,
                    joint_body: bi,
                    joint_point: p,
                    mass: *mass,
                }
            }
            AttachmentDescription::Rigid {
                body,
                origin,
                x_axis,
                z_axis,
            } => {
                let bi = find(body, "body")?;
                if bodies[bi].part != BodyPart::Drone {
                    return Err(ModelError::new(
                        format!("{f}.body"),
                        body.clone(),
                        K::Invalid("a rigid drone's body must have part = \"drone\""),
                    ));
                }
                if let Some(o) = drone_of_body[bi] {
                    return Err(ModelError::new(
                        format!("{f}.body"),
                        body.clone(),
                        K::Invalid(if o == di {
                            "duplicate"
                        } else {
                            "body already carries another drone"
                        }),
                    ));
                }
                finite_all(&format!("{f}.origin"), origin)?;
                finite_all(&format!("{f}.x_axis"), x_axis)?;
                finite_all(&format!("{f}.z_axis"), z_axis)?;
                let x = Vector3::from(*x_axis);
                let z = Vector3::from(*z_axis);
                if (x.norm() - 1.0).abs() > 1e-9 || (z.norm() - 1.0).abs() > 1e-9 || x.dot(&z).abs() > 1e-9 {
                    return Err(ModelError::new(
                        format!("{f}.x_axis/z_axis"),
                        format!("{} / {}", fmt_slice(x_axis), fmt_slice(z_axis)),
                        K::Frame,
                    ));
                }
                let rotation = Matrix3::from_columns(&[x, z.cross(&x), z]);
                // The chain root: walk up while the antecedent is a drone body.
                let mut root = bi;
                let mut total = BodyInertia::ZERO;
                let mut k = bi;
                loop {
                    total.mass += bodies[k].inertia.mass;
                    drone_of_body[k] = Some(di);
                    match bodies[k].parent {
                        Some(p) if bodies[p].part == BodyPart::Drone => {
                            root = p;
                            k = p;
                        }
                        _ => break,
                    }
                }
                // Drone-part bodies hanging from the drone's chain (a marker, a gimbal)
                // belong to the drone (bodies come parents first).
                for k in 0..nb {
                    if bodies[k].part == BodyPart::Drone
                        && drone_of_body[k].is_none()
                        && bodies[k].parent.is_some_and(|p| drone_of_body[p] == Some(di))
                    {
                        drone_of_body[k] = Some(di);
                        total.mass += bodies[k].inertia.mass;
                    }
                }
                if bodies[bi].inertia.mass <= 0.0 {
                    return Err(ModelError::new(
                        format!("body.{body}.inertia.mass"),
                        format!("{}", bodies[bi].inertia.mass),
                        K::NonPositiveMass,
                    ));
                }
                let Some(jb) = bodies[root].parent else {
                    return Err(ModelError::new(
                        format!("{f}.body"),
                        body.clone(),
                        K::Invalid("a drone chain must hang from the passive architecture"),
                    ));
                };
                if bodies[root].joint == JointKind::Prismatic {
                    return Err(ModelError::new(
                        format!("body.{}.joint", bodies[root].name),
                        "prismatic",
                        K::Invalid("a drone must be attached by a revolute or fixed joint"),
                    ));
                }
                // DHKK origin of the root drone body in its antecedent's frame: on the joint axis.
                let (_, p) = bodies[root].local_transform(0.0);
                lumps.push((jb, BodyInertia::point_mass(total.mass, &p)));
                Drone {
                    name: d.name.clone(),
                    attachment: Attachment::Rigid {
                        body: bi,
                        rotation,
                        origin: Vector3::from(*origin),
                        root,
                    },
                    rotors,
                    joint_body: jb,
                    joint_point: p,
                    mass: total.mass,
                }
            }
        };
        drones.push(drone);
    }
    // Drone bodies must belong to some drone (or their mass would vanish from M_t).
    for k in 0..nb {
        if bodies[k].part == BodyPart::Drone && drone_of_body[k].is_none() && bodies[k].inertia.mass > 0.0 {
            return Err(ModelError::new(
                format!("body.{}.part", bodies[k].name),
                "drone",
                K::Invalid("no drone's chain contains this body"),
            ));
        }
    }
    let mut inertia_lumped = inertia_passive.clone();
    for (b, p) in &lumps {
        inertia_lumped[*b] = inertia_lumped[*b].add(p);
    }
    // Passive model.
    let passive_coordinates: Vec<usize> = if desc.passive.coordinates.is_empty() {
        (0..desc.coordinates.len())
            .filter(|&c| {
                bodies
                    .iter()
                    .any(|b| b.coordinate == Some(c) && b.part == BodyPart::Passive)
            })
            .collect()
    } else {
        let mut v = Vec::new();
        for c in &desc.passive.coordinates {
            let k = desc
                .coordinates
                .iter()
                .position(|x| x == c)
                .ok_or_else(|| ModelError::new("passive.coordinates", c.clone(), K::Coordinate))?;
            let b = bodies.iter().find(|b| b.coordinate == Some(k));
            if b.is_none_or(|b| b.part != BodyPart::Passive) || v.contains(&k) {
                return Err(ModelError::new("passive.coordinates", c.clone(), K::Coordinate));
            }
            v.push(k);
        }
        v
    };
    let force_axes: Vec<usize> = if desc.passive.force_axes.is_empty() {
        vec![0, 1, 2]
    } else {
        let mut v = Vec::new();
        for a in &desc.passive.force_axes {
            let k = axis_name(a)
                .ok_or_else(|| ModelError::new("passive.force_axes", a.clone(), K::Invalid("axes are x, y or z")))?;
            if v.contains(&k) {
                return Err(ModelError::new("passive.force_axes", a.clone(), K::Duplicate));
            }
            v.push(k);
        }
        v
    };
    // Attitude coordinates (rows of Ψ).
    let nq = desc.coordinates.len();
    let mut psi = DMatrix::zeros(desc.attitude.len(), nq);
    let mut attitude_names = Vec::new();
    for (row, a) in desc.attitude.iter().enumerate() {
        if attitude_names.contains(&a.name) {
            return Err(ModelError::new("attitude.name", a.name.clone(), K::Duplicate));
        }
        attitude_names.push(a.name.clone());
        for (c, w) in &a.terms {
            let k = desc
                .coordinates
                .iter()
                .position(|x| x == c)
                .ok_or_else(|| ModelError::new(format!("attitude.{}", a.name), c.clone(), K::Coordinate))?;
            finite(&format!("attitude.{}.{c}", a.name), *w)?;
            psi[(row, k)] += *w;
        }
    }
    Ok(Model {
        name: desc.name.to_string(),
        gravity: Vector3::new(0.0, 0.0, -desc.gravity),
        coordinates: desc.coordinates.clone(),
        bodies,
        drones,
        passive_coordinates,
        force_axes,
        attitude_names,
        psi,
        chains,
        inertia_passive,
        inertia_lumped,
        inertia_full,
    })
}
