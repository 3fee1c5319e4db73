//! Error types. One enum (or struct) per operation, all implementing
//! [`core::error::Error`]; messages name the field and the offending value.

use alloc::string::String;
use core::fmt;

/// Why a robot description was refused by [`crate::Model::from_description`].
#[derive(Debug, Clone, PartialEq)]
pub enum ModelErrorKind {
    /// A number is NaN or infinite.
    NonFinite,
    /// A body's antecedent names no body (nor `world`).
    UnknownAntecedent,
    /// The antecedent relation has a cycle through this body.
    Cycle,
    /// Two bodies, drones or coordinates share a name.
    Duplicate,
    /// A mass is zero or negative.
    NonPositiveMass,
    /// A mass is negative (virtual bodies may have zero mass, not less).
    NegativeMass,
    /// An inertia matrix (at the centre of mass) is not positive definite.
    NotPositiveDefinite,
    /// Principal moments at the centre of mass violate `I₁ + I₂ ≥ I₃`.
    TriangleInequality,
    /// A drone or a setting refers to a body that does not exist.
    MissingBody,
    /// Rotor speed limits are not `0 ≤ min < max`, or a rotor constant is not positive.
    RotorLimits,
    /// A joint's coordinate is missing, unknown, or used twice.
    Coordinate,
    /// An axis or frame is not orthonormal / not a unit vector.
    Frame,
    /// The description is inconsistent in some other way (explained in the message).
    Invalid(&'static str),
}

/// A refused robot description: which field, which value, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError {
    /// Path of the field in the description, e.g. `body.B1.inertia.mass`.
    pub field: String,
    /// The offending value as written (or as computed, for derived checks).
    pub value: String,
    /// What is wrong with it.
    pub kind: ModelErrorKind,
}

impl ModelError {
    /// Builds an error for `field` holding `value`.
    pub fn new(field: impl Into<String>, value: impl Into<String>, kind: ModelErrorKind) -> Self {
        Self {
            field: field.into(),
            value: value.into(),
            kind,
        }
    }
}

impl fmt::Display for ModelErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Self::NonFinite => "must be a finite number",
            Self::UnknownAntecedent => "names no body of the robot (nor `world`)",
            Self::Cycle => "closes a cycle in the antecedent relation (the passive structure must be a tree)",
            Self::Duplicate => "is defined twice",
            Self::NonPositiveMass => "mass must be strictly positive",
            Self::NegativeMass => "mass must not be negative",
            Self::NotPositiveDefinite => "inertia at the centre of mass is not positive definite",
            Self::TriangleInequality => "principal moments of inertia violate the triangle inequality I1 + I2 >= I3",
            Self::MissingBody => "names no body of the robot",
            Self::RotorLimits => "rotor limits must satisfy 0 <= min < max and rotor constants must be positive",
            Self::Coordinate => "is not a valid generalized coordinate (unknown, missing or used twice)",
            Self::Frame => "must be a unit vector / orthonormal frame",
            Self::Invalid(why) => why,
        };
        f.write_str(s)
    }
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field `{}` = {}: {}", self.field, self.value, self.kind)
    }
}

impl core::error::Error for ModelError {}

/// An argument of a model function has the wrong length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DimensionError {
    /// Name of the argument.
    pub argument: &'static str,
    /// Length the model expects.
    pub expected: usize,
    /// Length received.
    pub got: usize,
}

impl fmt::Display for DimensionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "argument `{}` has length {}, the model expects {}",
            self.argument, self.got, self.expected
        )
    }
}

impl core::error::Error for DimensionError {}

/// Checks that `got == expected`.
#[inline]
pub(crate) fn check_len(argument: &'static str, expected: usize, got: usize) -> Result<(), DimensionError> {
    if expected == got {
        Ok(())
    } else {
        Err(DimensionError {
            argument,
            expected,
            got,
        })
    }
}
