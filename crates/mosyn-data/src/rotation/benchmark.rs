//! The motion-prediction benchmark's own conversions (Martinez et al. 2017, reused by the CMU benchmark of
//! Li et al. 2018), reproduced formula for formula so that errors computed here match published tables.
//!
//! `expmap2rotmat` adds float32's epsilon to the angle before normalising the axis, and `rotmat2euler` tests
//! `R[0][2] == ±1` exactly for its gimbal branch; both quirks are kept on purpose.

use super::{Axis, Mat3, Real, Vec3, axis_rotation, mat_mul};

/// `expmap2rotmat(r)`: Rodrigues' formula with the axis `r / (|r| + eps_f32)`.
pub fn expmap2rotmat<F: Real>(r: Vec3<F>) -> Mat3<F> {
    let theta = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let d = theta + F::c(f64::from(f32::EPSILON));
    let [x, y, z] = [r[0] / d, r[1] / d, r[2] / d];
    let k = [[F::zero(), -z, y], [z, F::zero(), -x], [-y, x, F::zero()]];
    let k2 = mat_mul(&k, &k);
    let (s, c) = theta.sin_cos();
    let one_c = F::one() - c;
    let mut out = [[F::zero(); 3]; 3];
    for (rr, row) in out.iter_mut().enumerate() {
        for (cc, v) in row.iter_mut().enumerate() {
            let eye = if rr == cc { F::one() } else { F::zero() };
            *v = eye + s * k[rr][cc] + one_c * k2[rr][cc];
        }
    }
    out
}

/// `rotmat2euler(R)`: returns `[E1, E2, E3]` with `E2 = -asin(R[0][2])`, `E1 = atan2(R[1][2], R[2][2])`,
/// `E3 = atan2(R[0][1], R[0][0])` (the two atan2 arguments divided by `cos E2`), and the published special
/// case when `R[0][2]` is exactly ±1.
pub fn rotmat2euler<F: Real>(m: &Mat3<F>) -> [F; 3] {
    let half_pi = F::FRAC_PI_2();
    if m[0][2] == F::one() || m[0][2] == -F::one() {
        let e3 = F::zero();
        let dlta = m[0][1].atan2(m[0][2]);
        if m[0][2] == -F::one() { [e3 + dlta, half_pi, e3] } else { [-e3 + dlta, -half_pi, e3] }
    } else {
        let e2 = -m[0][2].asin();
        let c2 = e2.cos();
        let e1 = (m[1][2] / c2).atan2(m[2][2] / c2);
        let e3 = (m[0][1] / c2).atan2(m[0][0] / c2);
        [e1, e2, e3]
    }
}

/// `rotmat2euler(expmap2rotmat(r))`: how the benchmark turns one joint's expmap into the Euler angles it scores.
pub fn benchmark_expmap_to_euler<F: Real>(r: Vec3<F>) -> [F; 3] {
    rotmat2euler(&expmap2rotmat(r))
}

/// The inverse of [`rotmat2euler`]: `R = Rx(-E1) * Ry(-E2) * Rz(-E3)`.
pub fn benchmark_euler_to_matrix<F: Real>(e: [F; 3]) -> Mat3<F> {
    mat_mul(
        &mat_mul(&axis_rotation(Axis::X, -e[0]), &axis_rotation(Axis::Y, -e[1])),
        &axis_rotation(Axis::Z, -e[2]),
    )
}
