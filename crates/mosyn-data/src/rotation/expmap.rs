//! Exponential maps (axis times angle) and their conversions.

use super::{Mat3, Quat, Real, Vec3, norm3};

/// Below this angle the series expansions are used (their error is far below rounding there).
fn small<F: Real>() -> F {
    F::c(1e-4)
}

/// The rotation matrix of exponential map `r` (Rodrigues' formula, with series terms near 0).
pub fn expmap_to_matrix<F: Real>(r: Vec3<F>) -> Mat3<F> {
    let t2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    let t = t2.sqrt();
    let (a, b) = if t < small() {
        (F::one() - t2 / F::c(6.0), F::c(0.5) - t2 / F::c(24.0))
    } else {
        (t.sin() / t, (F::one() - t.cos()) / t2)
    };
    let [x, y, z] = r;
    let o = F::one();
    // R = I + a K + b K^2 with K = [r]_x; K^2 = r r^T - |r|^2 I.
    [
        [o + b * (x * x - t2), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, o + b * (y * y - t2), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, o + b * (z * z - t2)],
    ]
}

/// The unit quaternion of exponential map `r` (`w >= 0` when the angle is at most π).
pub fn expmap_to_quat<F: Real>(r: Vec3<F>) -> Quat<F> {
    let t = norm3(&r);
    let half = F::c(0.5);
    let (w, k) = if t < small() {
        let t2 = t * t;
        (F::one() - t2 / F::c(8.0), half - t2 / F::c(48.0))
    } else {
        ((half * t).cos(), (half * t).sin() / t)
    };
    Quat { w, x: k * r[0], y: k * r[1], z: k * r[2] }
}

/// The exponential map of a unit quaternion, angle in [0, π].
pub fn quat_to_expmap<F: Real>(q: Quat<F>) -> Vec3<F> {
    let q = if q.w < F::zero() { -q } else { q };
    let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
    // angle = 2 atan2(s, w); r = v * angle / s, with angle / s -> 2 / w as s -> 0.
    let k = if s < small() {
        let two = F::c(2.0);
        two / q.w * (F::one() - s * s / (F::c(3.0) * q.w * q.w))
    } else {
        F::c(2.0) * s.atan2(q.w) / s
    };
    [k * q.x, k * q.y, k * q.z]
}

/// The exponential map of a rotation matrix, angle in [0, π].
pub fn matrix_to_expmap<F: Real>(m: &Mat3<F>) -> Vec3<F> {
    quat_to_expmap(Quat::from_matrix(m))
}
