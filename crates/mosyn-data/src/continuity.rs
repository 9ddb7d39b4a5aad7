//! Making rotation sequences continuous in time: Euler angles without 2π jumps (and, optionally, without the
//! flips that a matrix -> Euler conversion makes), quaternions without sign flips, exponential maps without
//! jumps between equivalent axis-angle pairs.
//!
//! Every function here changes only the representation, never the rotation a frame describes.

use crate::rotation::{EulerOrder, Quat, Real, Vec3, euler_to_matrix};

/// Removes jumps larger than half a `period` from one angle sequence (like `numpy.unwrap`): each sample moves by
/// a whole number of periods so that consecutive samples differ by at most `period / 2`.
pub fn unwrap_angles<F: Real>(angles: &mut [F], period: F) {
    let half = period / F::c(2.0);
    let mut shift = F::zero();
    let mut prev_raw = match angles.first() {
        Some(&a) => a,
        None => return,
    };
    for a in angles.iter_mut().skip(1) {
        let raw = *a;
        let d = raw - prev_raw;
        if d.abs() > half {
            shift = shift - (d / period).round() * period;
        }
        prev_raw = raw;
        *a = raw + shift;
    }
}

/// Moves `a` by a whole number of `period`s to the value nearest `reference`.
pub fn nearest_equivalent<F: Real>(a: F, reference: F, period: F) -> F {
    a - ((a - reference) / period).round() * period
}

/// Makes a sequence of Euler triples (radians) continuous: each frame takes, of its two equivalent triples
/// `(a, b, c)` and `(a + π, π - b, c + π)`, each moved by whole turns, the one nearest the previous frame.
///
/// The two triples are the same rotation for every Tait–Bryan order (and for the benchmark convention), so no
/// order is needed. Use it on angles that came out of a matrix (whose middle angle is confined to [-π/2, π/2]); on angles that
/// are already smooth apart from wrapping, [`unwrap_angles`] on each channel is enough.
pub fn unwrap_euler<F: Real>(frames: &mut [[F; 3]]) {
    let pi = F::PI();
    let tau = F::TAU();
    for t in 1..frames.len() {
        let prev = frames[t - 1];
        let [a, b, c] = frames[t];
        let candidates = [[a, b, c], [a + pi, pi - b, c + pi]];
        let mut best = frames[t];
        let mut best_d = F::infinity();
        for cand in candidates {
            let moved = [0, 1, 2].map(|i| nearest_equivalent(cand[i], prev[i], tau));
            let d = (0..3).fold(F::zero(), |acc, i| acc + (moved[i] - prev[i]).powi(2));
            if d < best_d {
                best_d = d;
                best = moved;
            }
        }
        frames[t] = best;
    }
}

/// Flips quaternion signs so that consecutive quaternions have a non-negative dot product.
pub fn unflip_quats<F: Real>(quats: &mut [Quat<F>]) {
    for t in 1..quats.len() {
        if quats[t].dot(quats[t - 1]) < F::zero() {
            quats[t] = -quats[t];
        }
    }
}

/// Makes a sequence of exponential maps continuous: each frame becomes the equivalent `u (θ + 2πn)` nearest the
/// previous frame (`u` its unit axis, `n` any integer, so the axis may reverse).
pub fn unwrap_expmaps<F: Real>(maps: &mut [Vec3<F>]) {
    let tau = F::TAU();
    for t in 1..maps.len() {
        let r = maps[t];
        let theta = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        if theta < F::c(1e-9) {
            continue;
        }
        let u = [r[0] / theta, r[1] / theta, r[2] / theta];
        let prev = maps[t - 1];
        let along = u[0] * prev[0] + u[1] * prev[1] + u[2] * prev[2];
        let centre = ((along - theta) / tau).round();
        let mut best = r;
        let mut best_d = F::infinity();
        for dn in [-1.0, 0.0, 1.0] {
            let angle = theta + (centre + F::c(dn)) * tau;
            let cand = [u[0] * angle, u[1] * angle, u[2] * angle];
            let d = (0..3).fold(F::zero(), |acc, i| acc + (cand[i] - prev[i]).powi(2));
            if d < best_d {
                best_d = d;
                best = cand;
            }
        }
        maps[t] = best;
    }
}

/// The rotation matrix that an Euler triple describes: the check that continuity changed nothing.
pub fn same_rotation<F: Real>(order: EulerOrder, a: [F; 3], b: [F; 3], tol: F) -> bool {
    let (ma, mb) = (euler_to_matrix(order, a), euler_to_matrix(order, b));
    (0..3).all(|r| (0..3).all(|c| (ma[r][c] - mb[r][c]).abs() <= tol))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn unwrap_matches_numpy_on_a_hand_example() {
        // numpy.unwrap([0, 3, -3, -0.5, 3.1, -3.1]) == [0, 3, 3.28318531, 5.78318531, 3.1, 3.18318531]
        let mut a = [0.0, 3.0, -3.0, -0.5, 3.1, -3.1];
        unwrap_angles(&mut a, 2.0 * PI);
        let want = [0.0, 3.0, 3.283_185_307_179_586, 5.783_185_307_179_586, 3.1, 3.183_185_307_179_586];
        for (x, y) in a.iter().zip(want) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
    }

    #[test]
    fn the_flipped_triple_is_the_same_rotation() {
        for order in EulerOrder::ALL {
            let e = [0.3, 1.2, -2.0];
            let f = [e[0] + PI, PI - e[1], e[2] + PI];
            assert!(same_rotation(order, e, f, 1e-12), "{order}");
        }
    }

    #[test]
    fn quats_and_expmaps_become_continuous() {
        let mut q = [Quat { w: 1.0, x: 0.0, y: 0.0, z: 0.0 }, Quat { w: -0.99, x: -0.1, y: 0.0, z: 0.0 }];
        unflip_quats(&mut q);
        assert!(q[1].w > 0.0);
        // 179 degrees about x, then 179 degrees about -x (= 181 about x): continuous is 181 degrees about x.
        let d = PI / 180.0;
        let mut r = [[179.0 * d, 0.0, 0.0], [-179.0 * d, 0.0, 0.0]];
        unwrap_expmaps(&mut r);
        assert!((r[1][0] - 181.0 * d).abs() < 1e-12, "{r:?}");
    }
}
