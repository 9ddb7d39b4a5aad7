//! The remaining pairs of conversions (Euler <-> quaternion, Euler <-> exponential map), through matrices.

use super::{
    EulerOrder, Quat, Real, Vec3, euler_to_matrix, expmap_to_matrix, matrix_to_euler, matrix_to_expmap,
};

/// The unit quaternion (`w >= 0`) of Euler angles in `order`.
pub fn euler_to_quat<F: Real>(order: EulerOrder, angles: [F; 3]) -> Quat<F> {
    Quat::from_matrix(&euler_to_matrix(order, angles))
}

/// Euler angles in `order` of a unit quaternion (ranges as [`matrix_to_euler`]).
pub fn quat_to_euler<F: Real>(order: EulerOrder, q: Quat<F>) -> [F; 3] {
    matrix_to_euler(order, &q.normalized().to_matrix())
}

/// The exponential map (angle in [0, π]) of Euler angles in `order`.
pub fn euler_to_expmap<F: Real>(order: EulerOrder, angles: [F; 3]) -> Vec3<F> {
    matrix_to_expmap(&euler_to_matrix(order, angles))
}

/// Euler angles in `order` of an exponential map.
pub fn expmap_to_euler<F: Real>(order: EulerOrder, r: Vec3<F>) -> [F; 3] {
    matrix_to_euler(order, &expmap_to_matrix(r))
}
