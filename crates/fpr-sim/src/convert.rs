//! nalgebra (fpr-core) ↔ glam (rapier 0.36) conversions.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Vector};

pub(crate) fn to_glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v[0], v[1], v[2])
}

pub(crate) fn to_na(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

pub(crate) fn iso(r: &Matrix3<f64>, p: &Vector3<f64>) -> Isometry3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Isometry3::from_parts(Translation3::from(*p), q)
}

pub(crate) fn to_pose(i: &Isometry3<f64>) -> Pose {
    Pose::from(*i)
}

pub(crate) fn to_iso(p: &Pose) -> Isometry3<f64> {
    (*p).into()
}

pub(crate) fn rot(i: &Isometry3<f64>) -> Matrix3<f64> {
    i.rotation.to_rotation_matrix().into_inner()
}
