//! Rigid-body inertia in Khalil's standard parameters and small spatial helpers.

use crate::rotation::skew;
use nalgebra::{Matrix3, Vector3};

/// Inertia of a body about its frame origin, in its frame:
/// mass `m` (kg), first moment `ms = m·OG` (kg·m), inertia `i_o` about the origin (kg·m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyInertia {
    /// Mass, kg.
    pub mass: f64,
    /// First moment of mass `m·OG`, kg·m, body frame.
    pub ms: Vector3<f64>,
    /// Inertia tensor about the frame origin, kg·m², body frame.
    pub i_o: Matrix3<f64>,
}

impl BodyInertia {
    /// No mass (virtual body).
    pub const ZERO: Self = Self {
        mass: 0.0,
        ms: Vector3::new(0.0, 0.0, 0.0),
        i_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From Khalil's parameters `[XX, YY, ZZ, XY, XZ, YZ]` and `[MX, MY, MZ]`.
    pub fn from_khalil(mass: f64, first_moment: [f64; 3], inertia: [f64; 6]) -> Self {
        let [xx, yy, zz, xy, xz, yz] = inertia;
        Self {
            mass,
            ms: Vector3::from(first_moment),
            i_o: Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz),
        }
    }

    /// A point mass `m` at `p` (body frame).
    pub fn point_mass(mass: f64, p: &Vector3<f64>) -> Self {
        let s = skew(p);
        Self {
            mass,
            ms: p * mass,
            i_o: -(s * s) * mass,
        }
    }

    /// Inertia tensor at the centre of mass (axes of the body frame); zero for a massless body.
    pub fn inertia_at_com(&self) -> Matrix3<f64> {
        if self.mass <= 0.0 {
            return Matrix3::zeros();
        }
        let c = self.ms / self.mass;
        let s = skew(&c);
        // I_O = I_G − m [c]×[c]×  ⇒  I_G = I_O + m [c]×[c]×  (E1.14)
        self.i_o + s * s * self.mass
    }

    /// Sum of two inertias expressed in the same frame.
    pub fn add(&self, other: &Self) -> Self {
        Self {
            mass: self.mass + other.mass,
            ms: self.ms + other.ms,
            i_o: self.i_o + other.i_o,
        }
    }
}
