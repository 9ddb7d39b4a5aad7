//! Mirrored takes: a motion reflected left for right across the skeleton's sagittal plane, for training-set
//! augmentation (as QuaterNet mirrors Human3.6M).
//!
//! For expmap rows on a skeleton whose left and right halves mirror each other across the plane normal to a
//! lateral axis `a` (for CMU, `x`): with `M` the reflection that negates `a`, the mirrored motion has root
//! position `M p`, and every joint takes its counterpart's rotation conjugated by `M`, `R' = M R M`, whose
//! exponential map is `-M r` (the `a` component kept, the other two negated). Forward kinematics of the mirrored
//! rows on the mirrored skeleton (offsets `M o`, left and right exchanged) puts every joint exactly at `M` times
//! its counterpart's position; on the skeleton itself it does so up to the skeleton's own asymmetry (CMU's
//! paired bones differ by 3-10%).

use std::collections::HashMap;

use ndarray::{Array2, ArrayView2};

use crate::error::{Error, Result};
use crate::expmap_skeleton::ExpmapSkeleton;
use crate::take::{Layout, Take};

/// Largest difference between a bone's offset and its mirrored counterpart's, relative to the longer of the
/// two, for the skeleton to count as symmetric (CMU's largest is 9.5%, the thumbs' tips; the hips' 3%).
const SYMMETRY_TOLERANCE: f64 = 0.15;

/// How to mirror the rows of one skeleton: each joint's counterpart and the lateral axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Mirror {
    /// Per joint, the joint whose motion it takes (itself on the midline).
    pub counterpart: Vec<usize>,
    /// The axis the reflection negates (0 = x).
    pub axis: usize,
}

/// The other side's name: `l…` / `r…` and `left…` / `right…` (any case), if it names another joint.
fn other_side(name: &str) -> Vec<String> {
    let lower = name.to_ascii_lowercase();
    let mut out = Vec::new();
    for (a, b) in [("left", "right"), ("right", "left"), ("l", "r"), ("r", "l")] {
        if let Some(rest) = lower.strip_prefix(a) {
            out.push(format!("{b}{rest}"));
        }
        if let Some(i) = lower.find(a).filter(|_| a.len() > 1) {
            out.push(format!("{}{b}{}", &lower[..i], &lower[i + a.len()..]));
        }
    }
    out
}

impl Mirror {
    /// The mirror of a layout's skeleton: counterparts by name (`lfemur` / `rfemur`, `LeftArm` / `RightArm`),
    /// the lateral axis from the paired bones' offsets. An error, naming the reason, when the layout is not
    /// expmap rows on a known tree, has no left and right joints, or its halves do not mirror each other.
    pub fn of(layout: &Layout) -> Result<Mirror> {
        let skeleton = match layout {
            Layout::Expmap(s) => s,
            other => {
                return Err(Error::usage(format!(
                    "mirroring needs expmap rows on a known skeleton; the data is {}",
                    other.describe()
                )));
            }
        };
        Self::of_expmap(skeleton)
    }

    fn of_expmap(skeleton: &ExpmapSkeleton) -> Result<Mirror> {
        let refuse =
            |why: String| Err(Error::usage(format!("cannot mirror the {} skeleton: {why}", skeleton.name)));
        let Some(offsets) = skeleton.offsets.as_deref() else {
            return refuse("it has no bone offsets".into());
        };
        let index: HashMap<String, usize> =
            skeleton.joint_names.iter().enumerate().map(|(i, n)| (n.to_ascii_lowercase(), i)).collect();
        let counterpart: Vec<usize> = skeleton
            .joint_names
            .iter()
            .enumerate()
            .map(|(j, n)| other_side(n).iter().find_map(|o| index.get(o).copied()).unwrap_or(j))
            .collect();
        let pairs: Vec<(usize, usize)> =
            counterpart.iter().enumerate().filter(|(j, c)| *j < **c).map(|(j, &c)| (j, c)).collect();
        if pairs.is_empty() {
            return refuse("no joint names a left and a right side".into());
        }
        // The lateral axis: the one along which paired offsets differ most (they are opposite along it).
        let spread =
            |c: usize| pairs.iter().map(|&(j, k)| (offsets[j][c] - offsets[k][c]).abs()).sum::<f64>();
        let axis = (0..3).max_by(|&a, &b| spread(a).total_cmp(&spread(b))).unwrap_or(0);
        for (j, &c) in counterpart.iter().enumerate() {
            let parent = skeleton.parents[j].map(|p| counterpart[p]);
            if skeleton.parents[c] != parent {
                return refuse(format!(
                    "{} and {} hang from joints that are not each other's mirror",
                    skeleton.joint_names[j], skeleton.joint_names[c]
                ));
            }
            let mut m = offsets[j];
            m[axis] = -m[axis];
            let diff = (0..3).map(|i| (m[i] - offsets[c][i]).powi(2)).sum::<f64>().sqrt();
            let len = |o: &[f64; 3]| o.iter().map(|v| v * v).sum::<f64>().sqrt();
            let scale = len(&offsets[j]).max(len(&offsets[c]));
            if scale > 0.0 && diff > SYMMETRY_TOLERANCE * scale {
                return refuse(format!(
                    "the bones of {} and {} are not mirror images ({:.0}% apart)",
                    skeleton.joint_names[j],
                    skeleton.joint_names[c],
                    100.0 * diff / scale
                ));
            }
        }
        Ok(Mirror { counterpart, axis })
    }

    /// Mirrored expmap rows (frames x `3 + 3 * joints`).
    pub fn rows(&self, values: ArrayView2<'_, f64>) -> Result<Array2<f64>> {
        let width = 3 + 3 * self.counterpart.len();
        if values.ncols() != width {
            return Err(Error::usage(format!(
                "rows have {} values, the mirror needs {width}",
                values.ncols()
            )));
        }
        let mut out = Array2::zeros(values.raw_dim());
        for (src, mut dst) in values.rows().into_iter().zip(out.rows_mut()) {
            for c in 0..3 {
                dst[c] = if c == self.axis { -src[c] } else { src[c] };
            }
            for (j, &from) in self.counterpart.iter().enumerate() {
                for c in 0..3 {
                    let v = src[3 + 3 * from + c];
                    dst[3 + 3 * j + c] = if c == self.axis { v } else { -v };
                }
            }
        }
        Ok(out)
    }

    /// A take mirrored, named `<name>~mirrored`, with the same labels, frame rate and layout.
    pub fn take(&self, take: &Take) -> Result<Take> {
        Ok(Take {
            name: format!("{}~mirrored", take.name),
            values: self.rows(take.values.view())?,
            ..take.clone()
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::fk::expmap_positions;

    /// The embedded set's walking test take (`fixtures/` is part of the repository).
    fn walk() -> Take {
        let root = crate::paths::embedded_cmu().expect("the embedded CMU set is in fixtures/");
        Take::read(&root.join("test/walking/walking_1.txt.gz"), None).expect("the walking take reads")
    }

    /// CMU's pairs are the l/r joints and its lateral axis is x; mirroring twice gives the rows back bitwise.
    #[test]
    fn cmu_pairs_by_name_and_mirrors_back() {
        let m = Mirror::of(&Layout::Expmap(Arc::new(ExpmapSkeleton::cmu().clone()))).unwrap();
        let names = &ExpmapSkeleton::cmu().joint_names;
        assert_eq!(m.axis, 0);
        let name = |j: usize| names[j].as_str();
        assert_eq!(name(m.counterpart[2]), "rfemur");
        assert_eq!(name(m.counterpart[30]), "lhumerus");
        for (j, &c) in m.counterpart.iter().enumerate() {
            assert_eq!(m.counterpart[c], j, "{}", name(j));
            if c == j {
                assert!(!name(j).starts_with('r') || name(j) == "root", "{} has no counterpart", name(j));
            }
        }
        let paired = m.counterpart.iter().enumerate().filter(|(j, c)| j != *c).count();
        assert_eq!(paired, 2 * 15, "six leg and nine arm joints a side");
        let take = walk();
        let twice = m.rows(m.rows(take.values.view()).unwrap().view()).unwrap();
        assert_eq!(twice, take.values);
    }

    /// Forward kinematics of a mirrored real take on the mirrored skeleton puts every joint at the reflection
    /// of its counterpart, to 1e-9 of the body's size (measured: exactly); on the CMU skeleton itself within its
    /// own asymmetry (measured: 29 mm of a 1,845 mm body).
    #[test]
    fn mirrored_rows_move_the_reflected_body() {
        let take = walk();
        let cmu = ExpmapSkeleton::cmu();
        let m = Mirror::of(&take.layout).unwrap();
        let offsets = cmu.offsets.as_deref().unwrap();
        let mut reflected = cmu.clone();
        reflected.offsets = Some(
            (0..cmu.len())
                .map(|j| {
                    let mut o = offsets[m.counterpart[j]];
                    o[0] = -o[0];
                    o
                })
                .collect(),
        );
        let values = take.values.view();
        let before = expmap_positions(cmu, values).unwrap();
        let rows = m.rows(values).unwrap();
        let exact = expmap_positions(&reflected, rows.view()).unwrap();
        let own = expmap_positions(cmu, rows.view()).unwrap();
        let ys = before.slice(ndarray::s![.., .., 1]);
        let height = ys.fold(f64::MIN, |a, &b| a.max(b)) - ys.fold(f64::MAX, |a, &b| a.min(b));
        let (mut worst, mut worst_own) = (0.0f64, 0.0f64);
        for f in 0..before.dim().0 {
            for j in 0..cmu.len() {
                let c = m.counterpart[j];
                for i in 0..3 {
                    let want = if i == 0 { -before[[f, c, i]] } else { before[[f, c, i]] };
                    worst = worst.max((exact[[f, j, i]] - want).abs());
                    worst_own = worst_own.max((own[[f, j, i]] - want).abs());
                }
            }
        }
        assert!(worst < 1e-9 * height, "mirrored skeleton: {worst}");
        assert!(worst_own > 1.0 && worst_own < 0.05 * height, "CMU skeleton: {worst_own}");
    }

    /// Layouts that cannot be mirrored are refused by reason, in one line.
    #[test]
    fn refuses_what_it_cannot_mirror() {
        let plain = Mirror::of(&Layout::Plain { dims: 4 }).unwrap_err().to_string();
        assert!(plain.contains("expmap") && plain.contains("plain"), "{plain}");
        let h36m = Layout::Expmap(Arc::new(ExpmapSkeleton::for_width(99).unwrap()));
        assert!(Mirror::of(&h36m).unwrap_err().to_string().contains("no bone offsets"));
        let mut lopsided = ExpmapSkeleton::cmu().clone();
        lopsided.offsets.as_mut().unwrap()[3][1] *= 1.5;
        let e = Mirror::of(&Layout::Expmap(Arc::new(lopsided))).unwrap_err().to_string();
        assert!(e.contains("ltibia") && e.contains("rtibia") && !e.contains('\n'), "{e}");
    }
}
