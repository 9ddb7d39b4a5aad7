//! Hinge joints of an expmap skeleton: joints that turn about one fixed axis in every training frame (the
//! CMU knees, elbows, wrists, fingers and toes), found from the data, and the projection of a decoded pose onto
//! them.
//!
//! A model of Euler angles gives such a joint three angles that only this constraint ties together, and does
//! not learn it exactly: decoded, its rotation also turns about axes the joint cannot (docs/data.md). Written
//! back, each hinge joint's rotation keeps its twist about the joint's axis (the swing-twist split).

use ndarray::{Array2, ArrayView2};

use crate::rotation::{dot3, expmap_to_quat, norm3};

/// Frames whose rotation angle is below this (radians) say nothing of the axis.
const MIN_ANGLE: f64 = 0.05;
/// A joint needs this many frames above [`MIN_ANGLE`] to be judged.
const MIN_FRAMES: usize = 50;
/// A joint is a hinge when its unit axes, sign-aligned, average to a vector of length at least `1 - SPREAD`
/// (the CMU hinges read below 4e-12, the least spread other joint 3.7e-2).
const SPREAD: f64 = 1e-6;

/// The hinge joints of an expmap layout (3 root positions, then 3 expmap values per joint).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Hinges {
    /// Per hinge joint: its first column and its unit axis.
    pub joints: Vec<(usize, [f64; 3])>,
}

impl Hinges {
    /// Finds the hinge joints of `takes` (each frames x `3 + 3 J` stored expmap values).
    pub fn fit(takes: &[ArrayView2<'_, f64>]) -> Hinges {
        let Some(cols) = takes.first().map(|t| t.ncols()) else {
            return Hinges::default();
        };
        let mut joints = Vec::new();
        for c in (3..cols.saturating_sub(2)).step_by(3) {
            let (mut first, mut sum, mut n) = (None::<[f64; 3]>, [0.0; 3], 0usize);
            for row in takes.iter().flat_map(|t| t.rows()) {
                let v = [row[c], row[c + 1], row[c + 2]];
                let angle = norm3(&v);
                if angle < MIN_ANGLE {
                    continue;
                }
                let mut a = v.map(|x| x / angle);
                let r = *first.get_or_insert(a);
                if dot3(&a, &r) < 0.0 {
                    a = a.map(|x| -x);
                }
                (0..3).for_each(|i| sum[i] += a[i]);
                n += 1;
            }
            if n < MIN_FRAMES {
                continue;
            }
            let mean = sum.map(|x| x / n as f64);
            let len = norm3(&mean);
            if 1.0 - len < SPREAD {
                joints.push((c, mean.map(|x| x / len)));
            }
        }
        Hinges { joints }
    }

    /// Replaces every hinge joint's rotation in `values` (frames x columns, expmap) by its twist about the
    /// joint's axis `a`: with `q = (w, u)` the rotation's quaternion, the rotation about `a` by
    /// `2 atan2(u . a, w)`, the one left when the swing about an axis perpendicular to `a` is taken out.
    pub fn project(&self, values: &mut Array2<f64>) {
        for &(c, a) in &self.joints {
            if c + 3 > values.ncols() {
                continue;
            }
            for mut row in values.rows_mut() {
                let angle = expmap_to_quat([row[c], row[c + 1], row[c + 2]]).twist_angle(&a);
                (0..3).for_each(|i| row[c + i] = angle * a[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{Quat, quat_to_expmap};
    use ndarray::array;

    fn close(y: &Array2<f64>, want: [f64; 9]) -> bool {
        y.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-12)
    }

    #[test]
    fn a_fixed_axis_is_a_hinge_and_projection_keeps_its_twist() {
        // The joint at column 3 turns about (0, 0.6, 0.8) by angles of both signs; the one at 6 does not.
        let x = Array2::from_shape_fn((100, 9), |(r, c)| {
            let t = (r as f64 - 50.0) / 20.0;
            [0.0, 0.0, 0.0, 0.0, 0.6 * t, 0.8 * t, t.sin(), t.cos(), 0.3][c]
        });
        let h = Hinges::fit(&[x.view()]);
        assert_eq!(h.joints.len(), 1);
        let (c, a) = h.joints[0];
        assert_eq!(c, 3);
        assert!(a[0].abs() < 1e-12 && (a[1].abs() - 0.6).abs() < 1e-12 && (a[2].abs() - 0.8).abs() < 1e-12);
        // On the axis: unchanged; the other joint is untouched.
        let mut y = array![[0.0, 0.0, 0.0, 0.0, -0.3, -0.4, 1.0, 2.0, 3.0]];
        h.project(&mut y);
        assert!(close(&y, [0.0, 0.0, 0.0, 0.0, -0.3, -0.4, 1.0, 2.0, 3.0]), "{y}");
        // A twist of 0.9 about the axis after a swing of 0.4 about (1, 0, 0), perpendicular to it: the twist
        // comes back (angle * axis is the same for either sign of the fitted axis).
        let swing = Quat { w: 0.2f64.cos(), x: 0.2f64.sin(), y: 0.0, z: 0.0 };
        let twist = Quat { w: 0.45f64.cos(), x: 0.0, y: 0.6 * 0.45f64.sin(), z: 0.8 * 0.45f64.sin() };
        let v = quat_to_expmap(swing * twist);
        let mut y = array![[0.0, 0.0, 0.0, v[0], v[1], v[2], 1.0, 2.0, 3.0]];
        h.project(&mut y);
        assert!(close(&y, [0.0, 0.0, 0.0, 0.0, 0.54, 0.72, 1.0, 2.0, 3.0]), "{y}");
    }
}
