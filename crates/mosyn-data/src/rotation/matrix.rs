//! 3x3 rotation matrices as plain arrays (row-major, acting on column vectors).

use super::{Axis, Real};

/// A 3-vector.
pub type Vec3<F> = [F; 3];
/// A row-major 3x3 matrix; `m[r][c]`.
pub type Mat3<F> = [[F; 3]; 3];

/// The identity matrix.
pub fn identity<F: Real>() -> Mat3<F> {
    let (o, z) = (F::one(), F::zero());
    [[o, z, z], [z, o, z], [z, z, o]]
}

/// `a * b`.
pub fn mat_mul<F: Real>(a: &Mat3<F>, b: &Mat3<F>) -> Mat3<F> {
    let mut out = [[F::zero(); 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
    out
}

/// `m * v`.
pub fn mat_vec<F: Real>(m: &Mat3<F>, v: &Vec3<F>) -> Vec3<F> {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `a . b`.
pub fn dot3<F: Real>(a: &Vec3<F>, b: &Vec3<F>) -> F {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|v|`.
pub fn norm3<F: Real>(v: &Vec3<F>) -> F {
    dot3(v, v).sqrt()
}

/// `m^T` (the inverse of a rotation).
pub fn transpose<F: Real>(m: &Mat3<F>) -> Mat3<F> {
    [[m[0][0], m[1][0], m[2][0]], [m[0][1], m[1][1], m[2][1]], [m[0][2], m[1][2], m[2][2]]]
}

/// The rotation by `angle` radians about one coordinate axis (right-handed).
pub fn axis_rotation<F: Real>(axis: Axis, angle: F) -> Mat3<F> {
    let (s, c) = angle.sin_cos();
    let (o, z) = (F::one(), F::zero());
    match axis {
        Axis::X => [[o, z, z], [z, c, -s], [z, s, c]],
        Axis::Y => [[c, z, s], [z, o, z], [-s, z, c]],
        Axis::Z => [[c, -s, z], [s, c, z], [z, z, o]],
    }
}
