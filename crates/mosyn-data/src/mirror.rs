//! Mirrored takes: a motion reflected left for right across the skeleton's sagittal plane, for training-set
//! augmentation (as QuaterNet mirrors Human3.6M).
//!
//! With `M` the reflection that negates the skeleton's lateral axis `a` (for CMU, `x`), the mirrored motion has
//! root position `M p`, and every joint takes its counterpart's rotation conjugated by `M`, `R' = M R M`: for
//! expmap rows the exponential map `-M r` (the `a` component kept, the other two negated), for BVH channels the
//! same joint's Euler order re-read from `M R M`, and its position channels `M p`. Forward kinematics of the
//! mirrored motion on the mirrored skeleton (offsets `M o`, left and right exchanged) puts every joint exactly
//! at `M` times its counterpart's position; on the skeleton itself it does so up to the skeleton's own
//! asymmetry (CMU's paired bones differ by 3-10%).

use std::collections::HashMap;
use std::sync::Arc;

use ndarray::{Array2, ArrayView2};

use crate::error::{Error, Result};
use crate::rotation::{Mat3, axis_rotation, identity, mat_mul, matrix_to_euler};
use crate::skeleton::Skeleton;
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
    /// The BVH skeleton whose channels the rows are (`None`: expmap rows).
    bvh: Option<Arc<Skeleton>>,
}

/// The other side's name: `l…` / `r…`, `left…` / `right…` anywhere, `…_l` / `…_r` and `….l` / `….r` (any
/// case), if it names another joint.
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
    for (a, b) in [("_l", "_r"), ("_r", "_l"), (".l", ".r"), (".r", ".l")] {
        if let Some(stem) = lower.strip_suffix(a) {
            out.push(format!("{stem}{b}"));
        }
    }
    out
}

/// A rotation conjugated by the reflection that negates `axis`: `M R M`.
fn reflect(r: &Mat3<f64>, axis: usize) -> Mat3<f64> {
    let sign = |i: usize| if i == axis { -1.0 } else { 1.0 };
    let mut out = *r;
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v *= sign(i) * sign(j);
        }
    }
    out
}

/// Each joint's counterpart by name and the lateral axis, checking that the halves mirror each other: paired
/// joints hang from each other's mirror, and their bones are mirror images within [`SYMMETRY_TOLERANCE`].
fn pair(
    skeleton: &str,
    names: &[String],
    parents: &[Option<usize>],
    offsets: &[[f64; 3]],
) -> Result<(Vec<usize>, usize)> {
    let refuse = |why: String| Err(Error::usage(format!("cannot mirror the {skeleton} skeleton: {why}")));
    let index: HashMap<String, usize> =
        names.iter().enumerate().map(|(i, n)| (n.to_ascii_lowercase(), i)).collect();
    let counterpart: Vec<usize> = names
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
    let spread = |c: usize| pairs.iter().map(|&(j, k)| (offsets[j][c] - offsets[k][c]).abs()).sum::<f64>();
    let axis = (0..3).max_by(|&a, &b| spread(a).total_cmp(&spread(b))).unwrap_or(0);
    for (j, &c) in counterpart.iter().enumerate() {
        if counterpart[c] != j || parents[c] != parents[j].map(|p| counterpart[p]) {
            return refuse(match parents[j] {
                Some(p) if c == j => format!(
                    "{} has no other side, but hangs from {}, which has ({})",
                    names[j], names[p], names[counterpart[p]]
                ),
                _ => {
                    format!("{} and {} hang from joints that are not each other's mirror", names[j], names[c])
                }
            });
        }
        let mut m = offsets[j];
        m[axis] = -m[axis];
        let diff = (0..3).map(|i| (m[i] - offsets[c][i]).powi(2)).sum::<f64>().sqrt();
        let len = |o: &[f64; 3]| o.iter().map(|v| v * v).sum::<f64>().sqrt();
        let scale = len(&offsets[j]).max(len(&offsets[c]));
        if scale > 0.0 && diff > SYMMETRY_TOLERANCE * scale {
            let share = 100.0 * diff / scale;
            return refuse(if c == j {
                format!(
                    "the bone of {} leaves the mirror plane ({share:.0}% of its length across it)",
                    names[j]
                )
            } else {
                format!(
                    "the bones of {} and {} are not mirror images ({share:.0}% apart)",
                    names[j], names[c]
                )
            });
        }
    }
    Ok((counterpart, axis))
}

impl Mirror {
    /// The mirror of a layout's skeleton: counterparts by name (`lfemur` / `rfemur`, `LeftArm` / `RightArm`,
    /// `Hand_L` / `Hand_R`), the lateral axis from the paired bones' offsets. An error, naming the reason, when
    /// the layout has no skeleton, no left and right joints, or halves that do not mirror each other.
    pub fn of(layout: &Layout) -> Result<Mirror> {
        match layout {
            Layout::Expmap(s) => {
                let offsets = s.offsets.as_deref().ok_or_else(|| {
                    Error::usage(format!("cannot mirror the {} skeleton: it has no bone offsets", s.name))
                })?;
                let (counterpart, axis) = pair(&s.name, &s.joint_names, &s.parents, offsets)?;
                Ok(Mirror { counterpart, axis, bvh: None })
            }
            Layout::Bvh(s) => {
                let names: Vec<String> = s.joints.iter().map(|j| j.name.clone()).collect();
                let offsets: Vec<[f64; 3]> = s.joints.iter().map(|j| j.offset).collect();
                let (counterpart, axis) = pair("BVH", &names, &s.parents(), &offsets)?;
                for (j, &c) in counterpart.iter().enumerate() {
                    let (a, b) = (&s.joints[j], &s.joints[c]);
                    if a.channels != b.channels {
                        return Err(Error::usage(format!(
                            "cannot mirror the BVH skeleton: {} and {} have different channels",
                            a.name, b.name
                        )));
                    }
                    let rotations = a.rotation_axes().len();
                    if rotations > 0 && a.rotation_order().is_none() {
                        return Err(Error::usage(format!(
                            "cannot mirror the BVH skeleton: {} has {rotations} rotation channels, not three",
                            a.name
                        )));
                    }
                }
                Ok(Mirror { counterpart, axis, bvh: Some(s.clone()) })
            }
            Layout::Plain { dims } => Err(Error::usage(format!(
                "mirroring needs a skeleton; the data is a plain matrix of {dims} columns"
            ))),
        }
    }

    /// Mirrored rows of the layout [`Self::of`] was made from (frames x its columns).
    pub fn rows(&self, values: ArrayView2<'_, f64>) -> Result<Array2<f64>> {
        let width = match &self.bvh {
            None => 3 + 3 * self.counterpart.len(),
            Some(s) => s.channel_count(),
        };
        if values.ncols() != width {
            return Err(Error::usage(format!(
                "rows have {} values, the mirror needs {width}",
                values.ncols()
            )));
        }
        Ok(match &self.bvh {
            None => self.expmap_rows(values),
            Some(s) => self.bvh_rows(s, values),
        })
    }

    /// Mirrored expmap rows: the root position reflected, each joint its counterpart's `-M r`.
    fn expmap_rows(&self, values: ArrayView2<'_, f64>) -> Array2<f64> {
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
        out
    }

    /// Mirrored BVH channels: each joint its counterpart's rotation reflected and re-read in its own Euler order
    /// (degrees: the middle angle in [-90, 90], the others in [-180, 180]), its position channels reflected.
    fn bvh_rows(&self, s: &Skeleton, values: ArrayView2<'_, f64>) -> Array2<f64> {
        let starts = s.channel_starts();
        let mut out = Array2::zeros(values.raw_dim());
        for (src, mut dst) in values.rows().into_iter().zip(out.rows_mut()) {
            for (j, joint) in s.joints.iter().enumerate() {
                let (from, to) = (starts[self.counterpart[j]], starts[j]);
                let mut r = identity();
                let mut slots = Vec::with_capacity(3);
                for (k, ch) in joint.channels.iter().enumerate() {
                    let v = src[from + k];
                    if ch.is_rotation() {
                        r = mat_mul(&r, &axis_rotation(ch.axis(), v.to_radians()));
                        slots.push(to + k);
                    } else {
                        dst[to + k] = if ch.axis().index() == self.axis { -v } else { v };
                    }
                }
                if let Some(order) = joint.rotation_order() {
                    let angles = matrix_to_euler(order, &reflect(&r, self.axis));
                    for (slot, a) in slots.into_iter().zip(angles) {
                        dst[slot] = a.to_degrees();
                    }
                }
            }
        }
        out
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
    use super::*;
    use crate::expmap_skeleton::ExpmapSkeleton;
    use crate::fk::expmap_positions;

    /// The embedded set's walking test take (`fixtures/` is part of the repository).
    fn walk() -> Take {
        let root = crate::paths::embedded_cmu().expect("the embedded CMU set is in fixtures/");
        Take::read(&root.join("test/walking/walking_1.txt.gz"), None).expect("the walking take reads")
    }

    /// The body's height in joint positions `(frames, joints, 3)`: the spread of their y coordinates.
    fn height(p: &ndarray::Array3<f64>) -> f64 {
        let ys = p.slice(ndarray::s![.., .., 1]);
        ys.fold(f64::MIN, |a, &b| a.max(b)) - ys.fold(f64::MAX, |a, &b| a.min(b))
    }

    /// The farthest any joint of `after` is from the reflection across x of its counterpart in `before`.
    fn off_reflection(
        before: &ndarray::Array3<f64>,
        after: &ndarray::Array3<f64>,
        counterpart: &[usize],
    ) -> f64 {
        let mut worst = 0.0f64;
        for f in 0..before.dim().0 {
            for (j, &c) in counterpart.iter().enumerate() {
                for i in 0..3 {
                    let want = if i == 0 { -before[[f, c, i]] } else { before[[f, c, i]] };
                    worst = worst.max((after[[f, j, i]] - want).abs());
                }
            }
        }
        worst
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
        let height = height(&before);
        let worst = off_reflection(&before, &exact, &m.counterpart);
        let worst_own = off_reflection(&before, &own, &m.counterpart);
        assert!(worst < 1e-9 * height, "mirrored skeleton: {worst}");
        assert!(worst_own > 1.0 && worst_own < 0.05 * height, "CMU skeleton: {worst_own}");
    }

    /// A BVH take of the fixtures (`bvh/<file>`).
    fn bvh_take(file: &str) -> Take {
        let dir = crate::paths::fixtures_dir().expect("fixtures/ is part of the repository").join("bvh");
        Take::read(&dir.join(file), None).expect("the fixture reads")
    }

    /// A CMU BVH skeleton pairs by `Left` / `Right` and `L` / `R` and mirrors across x. Mirroring twice moves no
    /// joint (the angles come back re-read in their principal range); the mirrored channels on the mirrored
    /// skeleton put every joint at the reflection of its counterpart, to 1e-9 of the body's size.
    #[test]
    fn bvh_channels_mirror_the_body() {
        let take = bvh_take("cmu_02_01_first120.bvh");
        let Layout::Bvh(skeleton) = &take.layout else { panic!("{} is not BVH", take.name) };
        let m = Mirror::of(&take.layout).unwrap();
        assert_eq!(m.axis, 0);
        let paired = m.counterpart.iter().enumerate().filter(|(j, c)| j != *c).count();
        assert_eq!(paired, 2 * 12);
        for (a, b) in
            [("LeftArm", "RightArm"), ("LHipJoint", "RHipJoint"), ("LThumb", "RThumb"), ("Spine", "Spine")]
        {
            let j = skeleton.joint_index(a).unwrap();
            assert_eq!(skeleton.joints[m.counterpart[j]].name, b);
        }
        let before = take.positions().unwrap();
        let height = height(&before);
        let once = m.rows(take.values.view()).unwrap();
        let twice = m.rows(once.view()).unwrap();
        let back = take.layout.positions(twice.view()).unwrap();
        let err = (&back - &before).iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(err < 1e-9 * height, "twice moved a joint by {err}");
        let mut reflected = (**skeleton).clone();
        for (j, joint) in reflected.joints.iter_mut().enumerate() {
            let c = &skeleton.joints[m.counterpart[j]];
            joint.offset = [-c.offset[0], c.offset[1], c.offset[2]];
        }
        let after = Layout::Bvh(Arc::new(reflected)).positions(once.view()).unwrap();
        let worst = off_reflection(&before, &after, &m.counterpart);
        assert!(worst < 1e-9 * height, "{worst} of {height}");
    }

    /// Layouts that cannot be mirrored are refused by reason, in one line.
    #[test]
    fn refuses_what_it_cannot_mirror() {
        let plain = Mirror::of(&Layout::Plain { dims: 4 }).unwrap_err().to_string();
        assert!(plain.contains("skeleton") && plain.contains("plain"), "{plain}");
        // Bandai's rest pose lays its bones along the axes of joint frames that are not mirror images (the
        // spine along x, the left and right legs along +x and -x): refused, naming the first bone that shows it.
        let bandai =
            Mirror::of(&bvh_take("bandai_walk_normal_001_first60.bvh").layout).unwrap_err().to_string();
        assert!(bandai.contains("bone of Spine leaves the mirror plane"), "{bandai}");
        let mut renamed = bvh_take("cmu_02_01_first120.bvh");
        let Layout::Bvh(s) = &renamed.layout else { unreachable!() };
        let mut s = (**s).clone();
        let j = s.joint_index("RightUpLeg").unwrap();
        s.joints[j].name = "RightThigh".into();
        renamed.layout = Layout::Bvh(Arc::new(s));
        let e = Mirror::of(&renamed.layout).unwrap_err().to_string();
        assert!(
            e.contains("LeftUpLeg has no other side, but hangs from LHipJoint") && !e.contains('\n'),
            "{e}"
        );
        let h36m = Layout::Expmap(Arc::new(ExpmapSkeleton::for_width(99).unwrap()));
        assert!(Mirror::of(&h36m).unwrap_err().to_string().contains("no bone offsets"));
        let mut lopsided = ExpmapSkeleton::cmu().clone();
        lopsided.offsets.as_mut().unwrap()[3][1] *= 1.5;
        let e = Mirror::of(&Layout::Expmap(Arc::new(lopsided))).unwrap_err().to_string();
        assert!(e.contains("ltibia") && e.contains("rtibia") && !e.contains('\n'), "{e}");
    }
}
