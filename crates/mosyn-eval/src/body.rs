//! What a viewer sees of a body at once, from world joint positions: how far it leans from upright, whether its
//! feet go through the floor or slide while planted, and whether it freezes.
//!
//! Model-space statistics (speed, band energies) cannot see these: a body lying on the floor can have the
//! right joint speeds. Every figure here is measured the same way on generated sequences and on the test data,
//! with the floor and the body's size taken from the test data ([`BodyScale`]).

use mosyn_data::Vertical;
use mosyn_data::rotation::norm3;
use ndarray::ArrayView3;

/// A frame whose root-to-head axis leans more than this many degrees from the vertical counts as fallen.
pub const FALLEN_DEGREES: f64 = 45.0;
/// A foot point more than this share of the body's height below the floor is through it (about 9 cm for a
/// 1.7 m body).
pub const BELOW_FLOOR: f64 = 0.05;
/// A foot point within this share of the body's height above the floor is planted (about 5 cm).
pub const CONTACT: f64 = 0.03;
/// A frame whose root-relative joints move on average slower than this many body heights per second is still.
pub const STILL: f64 = 0.02;

/// The joints the checks use.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyJoints {
    /// The joint that carries the body (the pelvis).
    pub root: usize,
    /// The head.
    pub head: usize,
    /// Foot and toe points, the body's lowest when it stands.
    pub feet: Vec<usize>,
    /// The data's vertical.
    pub up: Vertical,
}

impl BodyJoints {
    /// The joints of a skeleton from its joint names: `head` (else a name containing it), and every joint whose
    /// name contains `foot` or `toe` (any case). `None` without a head or feet.
    pub fn from_names(names: &[String], root: usize, up: Vertical) -> Option<BodyJoints> {
        let head = mosyn_data::root::head_joint(names)?;
        let lower: Vec<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
        let feet: Vec<usize> =
            (0..lower.len()).filter(|&j| lower[j].contains("foot") || lower[j].contains("toe")).collect();
        (!feet.is_empty()).then_some(BodyJoints { root, head, feet, up })
    }

    fn height(&self, p: &ArrayView3<'_, f64>, f: usize, j: usize) -> f64 {
        let u = self.up.axis.index();
        if self.up.positive { p[[f, j, u]] } else { -p[[f, j, u]] }
    }

    /// The lowest foot point's height at frame `f`.
    fn lowest(&self, p: &ArrayView3<'_, f64>, f: usize) -> f64 {
        self.feet.iter().map(|&j| self.height(p, f, j)).fold(f64::INFINITY, f64::min)
    }
}

/// The floor and the body's size, from reference sequences.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyScale {
    /// The floor's height: the median over frames of the lowest foot point.
    pub floor: f64,
    /// The body's height: the median over frames of the head above the lowest foot point.
    pub height: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl BodyScale {
    /// The scale of `reference` (each `(frames, joints, 3)`).
    pub fn of(joints: &BodyJoints, reference: &[ArrayView3<'_, f64>]) -> BodyScale {
        let (mut low, mut tall) = (Vec::new(), Vec::new());
        for p in reference {
            for f in 0..p.dim().0 {
                let l = joints.lowest(p, f);
                low.push(l);
                tall.push(joints.height(p, f, joints.head) - l);
            }
        }
        BodyScale { floor: median(low), height: median(tall) }
    }
}

/// What a viewer sees of a set of sequences.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyStats {
    /// Frames measured.
    pub frames: usize,
    /// Mean angle (degrees) between the root-to-head axis and the vertical.
    pub lean_mean: f64,
    /// Share of frames leaning more than [`FALLEN_DEGREES`].
    pub fallen_share: f64,
    /// Share of frames whose lowest foot point is [`BELOW_FLOOR`] body heights or more under the floor.
    pub below_floor_share: f64,
    /// Mean height of the lowest foot point above the floor, in body heights (a hovering or sunken body).
    pub foot_height: f64,
    /// Mean horizontal speed (body heights per second) of foot points while planted in two frames in a row:
    /// sliding feet.
    pub foot_slide: f64,
    /// Share of frames whose root-relative joints move slower than [`STILL`] body heights per second.
    pub still_share: f64,
}

impl BodyStats {
    /// The statistics of `seqs` (each `(frames, joints, 3)` world positions at `fps`) against `scale`.
    pub fn of(joints: &BodyJoints, scale: &BodyScale, seqs: &[ArrayView3<'_, f64>], fps: f64) -> BodyStats {
        let h = scale.height.max(f64::MIN_POSITIVE);
        let [a, b] = joints.up.horizontal();
        let (mut frames, mut lean, mut fallen, mut below, mut foot_h) = (0usize, 0.0, 0usize, 0usize, 0.0);
        let (mut slide, mut planted, mut still, mut moved) = (0.0, 0usize, 0usize, 0usize);
        for p in seqs {
            let (t, nj, _) = p.dim();
            for f in 0..t {
                let d = [0, 1, 2].map(|c| p[[f, joints.head, c]] - p[[f, joints.root, c]]);
                let l = joints.up.lean_degrees(d);
                lean += l;
                fallen += usize::from(l > FALLEN_DEGREES);
                let low = (joints.lowest(p, f) - scale.floor) / h;
                below += usize::from(low < -BELOW_FLOOR);
                foot_h += low;
                frames += 1;
                if f == 0 {
                    continue;
                }
                for &j in &joints.feet {
                    let on = |g: usize| joints.height(p, g, j) - scale.floor < CONTACT * h;
                    if on(f) && on(f - 1) {
                        let step = (p[[f, j, a]] - p[[f - 1, j, a]]).hypot(p[[f, j, b]] - p[[f - 1, j, b]]);
                        slide += step * fps / h;
                        planted += 1;
                    }
                }
                let mut speed = 0.0;
                for j in 0..nj {
                    let r = |g: usize, c: usize| p[[g, j, c]] - p[[g, joints.root, c]];
                    speed += norm3(&[0, 1, 2].map(|c| r(f, c) - r(f - 1, c)));
                }
                still += usize::from(speed / nj as f64 * fps / h < STILL);
                moved += 1;
            }
        }
        let n = frames.max(1) as f64;
        BodyStats {
            frames,
            lean_mean: lean / n,
            fallen_share: fallen as f64 / n,
            below_floor_share: below as f64 / n,
            foot_height: foot_h / n,
            foot_slide: if planted > 0 { slide / planted as f64 } else { 0.0 },
            still_share: still as f64 / moved.max(1) as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array3;

    /// A stick body: root at height 1, head 1 above it leaning by `lean` degrees about z, one foot at
    /// `foot` height moving `slide` along x per frame.
    fn body(frames: usize, lean: f64, foot: f64, slide: f64) -> Array3<f64> {
        let mut p = Array3::zeros((frames, 3, 3));
        let r = lean.to_radians();
        for f in 0..frames {
            p[[f, 0, 1]] = 1.0;
            p[[f, 1, 0]] = -r.sin();
            p[[f, 1, 1]] = 1.0 + r.cos();
            p[[f, 2, 0]] = slide * f as f64;
            p[[f, 2, 1]] = foot;
        }
        p
    }

    fn joints() -> BodyJoints {
        BodyJoints { root: 0, head: 1, feet: vec![2], up: Vertical::Y_UP }
    }

    #[test]
    fn an_upright_still_body_on_the_floor() {
        let truth = body(10, 0.0, 0.0, 0.0);
        let scale = BodyScale::of(&joints(), &[truth.view()]);
        assert_eq!(scale, BodyScale { floor: 0.0, height: 2.0 });
        let s = BodyStats::of(&joints(), &scale, &[truth.view()], 30.0);
        assert_eq!((s.frames, s.lean_mean, s.fallen_share, s.below_floor_share), (10, 0.0, 0.0, 0.0));
        assert_eq!((s.foot_slide, s.still_share), (0.0, 1.0));
    }

    #[test]
    fn a_lying_sinking_sliding_body_is_seen() {
        let truth = body(10, 0.0, 0.0, 0.0);
        let scale = BodyScale::of(&joints(), &[truth.view()]);
        let fallen = body(10, 90.0, -0.3, 0.01);
        let s = BodyStats::of(&joints(), &scale, &[fallen.view()], 30.0);
        assert!((s.lean_mean - 90.0).abs() < 1e-9 && s.fallen_share == 1.0);
        assert_eq!(s.below_floor_share, 1.0);
        assert!((s.foot_height + 0.15).abs() < 1e-12);
        // 0.01 per frame at 30 frames/s is 0.3 units/s, 0.15 body heights/s.
        assert!((s.foot_slide - 0.15).abs() < 1e-9, "{}", s.foot_slide);
        let leaning = body(10, 30.0, 0.0, 0.0);
        let s = BodyStats::of(&joints(), &scale, &[leaning.view()], 30.0);
        assert!((s.lean_mean - 30.0).abs() < 1e-9 && s.fallen_share == 0.0);
    }

    #[test]
    fn joints_by_name() {
        let names: Vec<String> =
            ["root", "lfoot", "ltoes", "thorax", "head", "head_end"].iter().map(|s| s.to_string()).collect();
        let j = BodyJoints::from_names(&names, 0, Vertical::Y_UP).unwrap();
        assert_eq!((j.head, j.feet.clone()), (4, vec![1, 2]));
        assert!(BodyJoints::from_names(&names[..3], 0, Vertical::Y_UP).is_none());
    }
}
