//! Hinge joints of an expmap skeleton: joints that turn about one fixed axis in every training frame (the
//! CMU knees, elbows, wrists, fingers and toes), found from the data, the projection of a decoded pose onto
//! them, and a model space that gives each of them its one angle.
//!
//! A model of Euler angles gives such a joint three angles that only this constraint ties together, and does
//! not learn it exactly: decoded, its rotation also turns about axes the joint cannot (docs/data.md). Written
//! back, each hinge joint's rotation keeps its twist about the joint's axis (the swing-twist split); modelled
//! by its angle ([`HingeAngles`]), it cannot turn about another axis at all.

use ndarray::{Array2, ArrayView2};

use crate::continuity::unwrap_angles;
use crate::error::{Error, Result};
use crate::repr::Representation;
use crate::rotation::{Quat, dot3, expmap_to_matrix, expmap_to_quat, norm3, rotmat2euler};
use crate::take::Layout;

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

/// The suffix of a hinge joint's one column in a model space of hinge angles: `ltibia.hinge`.
pub const HINGE_SUFFIX: &str = "hinge";

/// One hinge joint's place in a representation's columns.
#[derive(Debug, Clone, PartialEq)]
struct HingeColumns {
    /// Its first stored (expmap) column.
    stored: usize,
    /// Its unit axis.
    axis: [f64; 3],
    /// Its first column among the representation's.
    at: usize,
    /// How many columns the representation gives it (3; 4 for quaternions).
    width: usize,
}

/// A representation's columns with every hinge joint's columns replaced by one, the angle of its rotation about
/// its axis (the twist of the swing-twist split, continuous over time): the constraint that the joint turns
/// about that axis alone becomes exact, for any values a model gives. The root (joint 0) is never collapsed.
/// Decoded ([`HingeAngles::expand`]), a hinge joint turns by its angle about its axis, so an encoded take
/// decodes to the hinges' projection ([`Hinges::project`]) of its rotations: on the CMU takes the stored
/// rotations differ from it by the conversion noise about the other axes (docs/data.md, "Hinge joints").
#[derive(Debug, Clone, PartialEq)]
pub struct HingeAngles {
    joints: Vec<HingeColumns>,
    /// The representation's column names (every joint's own).
    full: Vec<String>,
    repr: Representation,
}

impl HingeAngles {
    /// The hinge joints of `hinges` in `names`, the columns of `layout` in representation `repr` (a joint's
    /// columns are the consecutive names that begin with its name and a dot).
    pub fn new(hinges: &Hinges, layout: &Layout, names: &[String], repr: Representation) -> HingeAngles {
        let joint_names = match layout {
            Layout::Expmap(s) => s.joint_names.clone(),
            _ => Vec::new(),
        };
        let joints = hinges
            .joints
            .iter()
            .filter_map(|&(stored, axis)| {
                let j = stored.checked_sub(3)? / 3;
                if j == 0 {
                    return None;
                }
                let prefix = format!("{}.", joint_names.get(j)?);
                let at = names.iter().position(|n| n.starts_with(&prefix))?;
                let width = names[at..].iter().take_while(|n| n.starts_with(&prefix)).count();
                Some(HingeColumns { stored, axis, at, width })
            })
            .collect();
        HingeAngles { joints, full: names.to_vec(), repr }
    }

    /// The number of hinge joints collapsed.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether no joint is collapsed.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The collapsed columns' names: a hinge joint's become `<joint>.hinge`.
    pub fn names(&self) -> Vec<String> {
        let mut out = Vec::new();
        self.walk(|c| match c {
            Col::Keep(i) => out.push(self.full[i].clone()),
            Col::Hinge(h) => {
                let name = &self.full[h.at];
                let joint = name.rsplit_once('.').map_or(name.as_str(), |(j, _)| j);
                out.push(format!("{joint}.{HINGE_SUFFIX}"));
            }
        });
        out
    }

    /// Visits the collapsed columns in order.
    fn walk<'a>(&'a self, mut f: impl FnMut(Col<'a>)) {
        let mut i = 0;
        while i < self.full.len() {
            match self.joints.iter().find(|h| h.at == i) {
                Some(h) => {
                    f(Col::Hinge(h));
                    i += h.width;
                }
                None => {
                    f(Col::Keep(i));
                    i += 1;
                }
            }
        }
    }

    /// `features` (frames x the representation's columns) of the stored `values` (the same frames, expmap)
    /// with every hinge joint's columns replaced by its angle, read from `values`.
    pub fn collapse(
        &self,
        values: ArrayView2<'_, f64>,
        features: ArrayView2<'_, f64>,
    ) -> Result<Array2<f64>> {
        if features.ncols() != self.full.len() || values.nrows() != features.nrows() {
            return Err(Error::usage(format!(
                "{} x {} features of {} frames, the hinge angles need {} columns",
                features.nrows(),
                features.ncols(),
                values.nrows(),
                self.full.len()
            )));
        }
        let mut cols: Vec<Vec<f64>> = Vec::new();
        self.walk(|c| match c {
            Col::Keep(i) => cols.push(features.column(i).to_vec()),
            Col::Hinge(h) => {
                let mut a: Vec<f64> = values
                    .rows()
                    .into_iter()
                    .map(|r| {
                        let v = [r[h.stored], r[h.stored + 1], r[h.stored + 2]];
                        expmap_to_quat(v).twist_angle(&h.axis)
                    })
                    .collect();
                unwrap_angles(&mut a, std::f64::consts::TAU);
                cols.push(a);
            }
        });
        Ok(Array2::from_shape_fn((features.nrows(), cols.len()), |(f, c)| cols[c][f]))
    }

    /// Collapsed columns `x` back to the representation's: a hinge joint's rotation is its angle about its
    /// axis, in the representation's form.
    pub fn expand(&self, x: ArrayView2<'_, f64>) -> Result<Array2<f64>> {
        let width = self.full.len() - self.joints.iter().map(|h| h.width - 1).sum::<usize>();
        if x.ncols() != width {
            return Err(Error::usage(format!("{} columns, the hinge angles have {width}", x.ncols())));
        }
        let mut out = Array2::zeros((x.nrows(), self.full.len()));
        let (mut from, mut to) = (0, 0);
        self.walk(|c| match c {
            Col::Keep(_) => {
                out.column_mut(to).assign(&x.column(from));
                from += 1;
                to += 1;
            }
            Col::Hinge(h) => {
                for (f, &angle) in x.column(from).iter().enumerate() {
                    let v = h.axis.map(|a| angle * a);
                    let cols: Vec<f64> = match self.repr {
                        Representation::Euler => rotmat2euler(&expmap_to_matrix(v)).to_vec(),
                        Representation::Quaternion => Quat::to_array(expmap_to_quat(v)).to_vec(),
                        Representation::Expmap | Representation::Stored => v.to_vec(),
                    };
                    for (k, value) in cols.into_iter().take(h.width).enumerate() {
                        out[[f, to + k]] = value;
                    }
                }
                from += 1;
                to += h.width;
            }
        });
        Ok(out)
    }
}

/// A collapsed column: a representation column kept, or a hinge joint's angle.
enum Col<'a> {
    Keep(usize),
    Hinge(&'a HingeColumns),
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
