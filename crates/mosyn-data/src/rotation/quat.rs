//! Unit quaternions `w + xi + yj + zk` for rotations.

use std::ops::{Mul, Neg};

use super::{Mat3, Real};

/// A quaternion; rotations use unit ones. `q` and `-q` are the same rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Quat<F> {
    /// Real part.
    pub w: F,
    /// i part.
    pub x: F,
    /// j part.
    pub y: F,
    /// k part.
    pub z: F,
}

impl<F: Real> Quat<F> {
    /// The identity rotation.
    pub fn identity() -> Self {
        Quat { w: F::one(), x: F::zero(), y: F::zero(), z: F::zero() }
    }

    /// `[w, x, y, z]`.
    pub fn to_array(self) -> [F; 4] {
        [self.w, self.x, self.y, self.z]
    }

    /// From `[w, x, y, z]`.
    pub fn from_array(a: [F; 4]) -> Self {
        Quat { w: a[0], x: a[1], y: a[2], z: a[3] }
    }

    /// The 4-d dot product.
    pub fn dot(self, o: Self) -> F {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The Euclidean norm.
    pub fn norm(self) -> F {
        self.dot(self).sqrt()
    }

    /// `q / |q|`.
    pub fn normalized(self) -> Self {
        let n = self.norm();
        Quat { w: self.w / n, x: self.x / n, y: self.y / n, z: self.z / n }
    }

    /// The angle of this unit quaternion's twist about the unit `axis` (the rotation about `axis` left when the
    /// swing about an axis perpendicular to it is taken out): `2 atan2(v . axis, w)`, in `(-2π, 2π]`.
    pub fn twist_angle(self, axis: &super::Vec3<F>) -> F {
        F::c(2.0) * super::dot3(&[self.x, self.y, self.z], axis).atan2(self.w)
    }

    /// The rotation matrix of a unit quaternion.
    pub fn to_matrix(self) -> Mat3<F> {
        let Quat { w, x, y, z } = self;
        let two = F::c(2.0);
        let o = F::one();
        [
            [o - two * (y * y + z * z), two * (x * y - w * z), two * (x * z + w * y)],
            [two * (x * y + w * z), o - two * (x * x + z * z), two * (y * z - w * x)],
            [two * (x * z - w * y), two * (y * z + w * x), o - two * (x * x + y * y)],
        ]
    }

    /// The unit quaternion of a rotation matrix (Shepperd's method: divide by the largest diagonal term),
    /// with `w >= 0`.
    pub fn from_matrix(m: &Mat3<F>) -> Self {
        let one = F::one();
        let quarter = F::c(0.25);
        let tr = m[0][0] + m[1][1] + m[2][2];
        let q = if tr >= m[0][0] && tr >= m[1][1] && tr >= m[2][2] {
            let s = (one + tr).sqrt() * F::c(2.0);
            Quat {
                w: quarter * s,
                x: (m[2][1] - m[1][2]) / s,
                y: (m[0][2] - m[2][0]) / s,
                z: (m[1][0] - m[0][1]) / s,
            }
        } else if m[0][0] >= m[1][1] && m[0][0] >= m[2][2] {
            let s = (one + m[0][0] - m[1][1] - m[2][2]).sqrt() * F::c(2.0);
            Quat {
                w: (m[2][1] - m[1][2]) / s,
                x: quarter * s,
                y: (m[0][1] + m[1][0]) / s,
                z: (m[0][2] + m[2][0]) / s,
            }
        } else if m[1][1] >= m[2][2] {
            let s = (one + m[1][1] - m[0][0] - m[2][2]).sqrt() * F::c(2.0);
            Quat {
                w: (m[0][2] - m[2][0]) / s,
                x: (m[0][1] + m[1][0]) / s,
                y: quarter * s,
                z: (m[1][2] + m[2][1]) / s,
            }
        } else {
            let s = (one + m[2][2] - m[0][0] - m[1][1]).sqrt() * F::c(2.0);
            Quat {
                w: (m[1][0] - m[0][1]) / s,
                x: (m[0][2] + m[2][0]) / s,
                y: (m[1][2] + m[2][1]) / s,
                z: quarter * s,
            }
        };
        let q = q.normalized();
        if q.w < F::zero() { -q } else { q }
    }
}

impl<F: Real> Neg for Quat<F> {
    type Output = Self;
    /// `-q`, the same rotation.
    fn neg(self) -> Self {
        Quat { w: -self.w, x: -self.x, y: -self.y, z: -self.z }
    }
}

impl<F: Real> Mul for Quat<F> {
    type Output = Self;
    /// The Hamilton product `self * o` (rotate by `o`, then by `self`).
    fn mul(self, o: Self) -> Self {
        Quat {
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        }
    }
}
