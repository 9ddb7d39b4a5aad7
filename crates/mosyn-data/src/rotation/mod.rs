//! Rotations in f32 and f64: matrices, Euler angles in the six BVH orders, unit quaternions, exponential maps,
//! and the CMU/Human3.6M benchmark's own expmap -> matrix -> Euler convention.
//!
//! Conventions: matrices are row-major `[[F; 3]; 3]` acting on column vectors (`v' = R v`); a joint's world
//! rotation is `R_parent * R_local`. Euler angles are intrinsic, applied in the written order, as BVH channels are:
//! order `ZXY` with angles `[a, b, c]` is `Rz(a) * Rx(b) * Ry(c)`. Angles are radians everywhere in this module.

mod benchmark;
mod convert;
mod euler;
mod expmap;
mod matrix;
mod quat;

pub use benchmark::{benchmark_euler_to_matrix, benchmark_expmap_to_euler, expmap2rotmat, rotmat2euler};
pub use convert::{euler_to_expmap, euler_to_quat, expmap_to_euler, quat_to_euler};
pub use euler::{Axis, EulerOrder, euler_to_matrix, matrix_to_euler};
pub use expmap::{expmap_to_matrix, expmap_to_quat, matrix_to_expmap, quat_to_expmap};
pub use matrix::{Mat3, Vec3, axis_rotation, dot3, identity, mat_mul, mat_vec, norm3, transpose};
pub use quat::Quat;

/// The float types rotations work in (`f32` and `f64`).
pub trait Real:
    num_traits::Float + num_traits::FloatConst + Default + std::fmt::Debug + Send + Sync + 'static
{
    /// Converts an `f64` constant into this type.
    fn c(x: f64) -> Self;
}

impl Real for f32 {
    #[allow(clippy::cast_possible_truncation)]
    fn c(x: f64) -> Self {
        x as f32
    }
}

impl Real for f64 {
    fn c(x: f64) -> Self {
        x
    }
}
