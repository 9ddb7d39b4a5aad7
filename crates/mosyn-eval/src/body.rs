//! What a viewer sees of a body at once, from world joint positions: how far it leans from upright, whether its
//! feet go through the floor or slide while planted, whether it freezes, and whether its limbs bend as the
//! data's never do.
//!
//! Model-space statistics (speed, band energies) cannot see these: a body lying on the floor can have the
//! right joint speeds. Every figure here is measured the same way on generated sequences and on the test data,
//! with the floor and the body's size taken from the test data ([`BodyScale`]).

use std::collections::BTreeMap;

use mosyn_data::Vertical;
use mosyn_data::rotation::{dot3, norm3};
use ndarray::{Array2, ArrayView3};

/// A frame whose root-to-head axis leans more than this many degrees from the vertical counts as fallen.
pub const FALLEN_DEGREES: f64 = 45.0;
/// A foot point more than this share of the body's height below the floor is through it (about 9 cm for a
/// 1.7 m body).
pub const BELOW_FLOOR: f64 = 0.05;
/// A foot point within this share of the body's height above the floor is planted (about 5 cm).
pub const CONTACT: f64 = 0.03;
/// A frame whose root-relative joints move on average slower than this many body heights per second is still.
pub const STILL: f64 = 0.02;
/// A joint bends oddly when the angle between its bone and its parent's leaves the training data's range by
/// more than this many degrees.
pub const ODD_BEND_DEGREES: f64 = 10.0;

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
    /// Each joint's parent (bends are measured between a joint's bone and its parent's).
    pub parents: Vec<Option<usize>>,
    /// The arms' joints (upper arms to fingers), for the arms' own jitter.
    pub arms: Vec<usize>,
    /// The legs' joints (thighs to toes), for the legs' own jitter.
    pub legs: Vec<usize>,
    /// Every joint's name (empty where not known): [`BodyStats::odd_bends_by_joint`] names the joints by them.
    pub names: Vec<String>,
}

/// Parts of joint names (any case) that make a joint an arm's: CMU `lhumerus` .. `lthumb`, BVH `UpperArm_L`,
/// `Hand_L`, `LeftForeArm` and the like.
const ARM_WORDS: [&str; 8] = ["humerus", "radius", "wrist", "hand", "finger", "thumb", "arm", "elbow"];
/// Parts of joint names that make a joint a leg's.
const LEG_WORDS: [&str; 8] = ["femur", "tibia", "foot", "toe", "leg", "thigh", "knee", "ankle"];

impl BodyJoints {
    /// The joints of a skeleton from its joint names: `head` (else a name containing it), every joint whose
    /// name contains `foot` or `toe` (any case), and the arms' and legs' joints by the words of their names.
    /// `None` without a head or feet.
    pub fn from_names(
        names: &[String],
        parents: Vec<Option<usize>>,
        root: usize,
        up: Vertical,
    ) -> Option<BodyJoints> {
        let head = mosyn_data::root::head_joint(names)?;
        let lower: Vec<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
        let feet: Vec<usize> =
            (0..lower.len()).filter(|&j| lower[j].contains("foot") || lower[j].contains("toe")).collect();
        let with = |words: &[&str]| -> Vec<usize> {
            (0..lower.len()).filter(|&j| words.iter().any(|w| lower[j].contains(w))).collect()
        };
        let (arms, legs) = (with(&ARM_WORDS), with(&LEG_WORDS));
        let names = names.to_vec();
        (!feet.is_empty()).then_some(BodyJoints { root, head, feet, up, parents, arms, legs, names })
    }

    /// The angle (degrees) at frame `f` between joint `j`'s bone (from its parent) and its parent's bone, or
    /// `None` where either bone is shorter than `min_bone` (joints at their parent's place).
    fn bend(&self, p: &ArrayView3<'_, f64>, f: usize, j: usize, min_bone: f64) -> Option<f64> {
        let q = self.parents.get(j).copied().flatten()?;
        let g = self.parents.get(q).copied().flatten()?;
        let bone = |a: usize, b: usize| [0, 1, 2].map(|c| p[[f, a, c]] - p[[f, b, c]]);
        let (u, v) = (bone(j, q), bone(q, g));
        let (nu, nv) = (norm3(&u), norm3(&v));
        (nu >= min_bone && nv >= min_bone)
            .then(|| (dot3(&u, &v) / (nu * nv)).clamp(-1.0, 1.0).acos().to_degrees())
    }

    /// Every joint's position relative to the root in body heights (`height`), one row per frame and `x, y, z`
    /// per joint: the body's own motion as a viewer sees it, each joint weighted by how far it moves in space
    /// (a finger's angle by its few centimetres, a thigh's by the whole leg), where model-space statistics weigh
    /// every normalised channel alike.
    pub fn root_relative(&self, p: &ArrayView3<'_, f64>, height: f64) -> Array2<f64> {
        let (t, nj, _) = p.dim();
        let h = height.max(f64::MIN_POSITIVE);
        Array2::from_shape_fn((t, 3 * nj), |(f, k)| {
            let (j, c) = (k / 3, k % 3);
            (p[[f, j, c]] - p[[f, self.root, c]]) / h
        })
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

/// The floor and the body's size from reference sequences, and how far each joint bends in the data.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyScale {
    /// The floor's height: the median over frames of the lowest foot point.
    pub floor: f64,
    /// The body's height: the median over frames of the head above the lowest foot point.
    pub height: f64,
    /// Per joint, the least and the greatest angle (degrees) between its bone and its parent's in the poses
    /// given to [`BodyScale::of`]; `None` for a joint without both bones.
    pub bend: Vec<Option<[f64; 2]>>,
}

/// Bones shorter than this share of the body's height are not bones (joints at their parent's place).
const MIN_BONE: f64 = 1e-3;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl BodyScale {
    /// The floor and height of `reference`, the bends' ranges over `poses` (each `(frames, joints, 3)`: the
    /// training data, which may hold poses the reference does not).
    pub fn of(
        joints: &BodyJoints,
        reference: &[ArrayView3<'_, f64>],
        poses: &[ArrayView3<'_, f64>],
    ) -> BodyScale {
        let (mut low, mut tall) = (Vec::new(), Vec::new());
        for p in reference {
            for f in 0..p.dim().0 {
                let l = joints.lowest(p, f);
                low.push(l);
                tall.push(joints.height(p, f, joints.head) - l);
            }
        }
        let height = median(tall);
        let mut bend: Vec<Option<[f64; 2]>> = vec![None; joints.parents.len()];
        for p in poses {
            for f in 0..p.dim().0 {
                for (j, range) in bend.iter_mut().enumerate() {
                    if let Some(a) = joints.bend(p, f, j, MIN_BONE * height) {
                        let r = range.get_or_insert([a, a]);
                        *r = [r[0].min(a), r[1].max(a)];
                    }
                }
            }
        }
        BodyScale { floor: median(low), height, bend }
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
    /// Share of frames with a joint bent [`ODD_BEND_DEGREES`] or more outside the training data's range
    /// ([`BodyScale::bend`]): limbs folded as the data's never are.
    #[serde(default)]
    pub odd_bend_share: f64,
    /// Where the odd bends are: per joint whose bend it is (the parent of the bone that bends away from it: an
    /// upper arm raised past the data's reach counts at the shoulder, `lhumerus`), the share of frames bent
    /// past its range. A frame can count at several joints. `None` in files written before the field and
    /// where joints have no names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odd_bends_by_joint: Option<BTreeMap<String, f64>>,
    /// Jitter: the energy of the root-relative joints' frame-to-frame acceleration over that of their velocity.
    /// Steps that are white noise read 2; smooth motion reads far less (a body that trembles while it moves).
    /// Files written before the field read 0.
    #[serde(default)]
    pub jitter: f64,
    /// [`BodyStats::jitter`] of the arms' joints alone ([`BodyJoints::arms`]): trembling arms on a smooth body
    /// show here. `None` for a skeleton without arms and in files written before the field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_jitter: Option<f64>,
    /// The same of the legs' joints ([`BodyJoints::legs`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leg_jitter: Option<f64>,
}

impl BodyStats {
    /// The statistics of `seqs` (each `(frames, joints, 3)` world positions at `fps`) against `scale`.
    pub fn of(joints: &BodyJoints, scale: &BodyScale, seqs: &[ArrayView3<'_, f64>], fps: f64) -> BodyStats {
        let h = scale.height.max(f64::MIN_POSITIVE);
        let [a, b] = joints.up.horizontal();
        let (mut frames, mut lean, mut fallen, mut below, mut foot_h) = (0usize, 0.0, 0usize, 0usize, 0.0);
        let (mut slide, mut planted, mut still, mut moved) = (0.0, 0usize, 0usize, 0usize);
        let mut odd = 0usize;
        // Per joint a bend is at (a bend `j` of `BodyScale::bend` is at `j`'s parent), the frames bent past a
        // range there, and the last frame counted (a joint with several children counts a frame once).
        let mut odd_at = vec![(0usize, usize::MAX); joints.parents.len()];
        // Per joint, the velocity and acceleration energies (the jitters are ratios of their sums).
        let mut per_joint: Vec<(f64, f64)> = Vec::new();
        for p in seqs {
            let (t, nj, _) = p.dim();
            if per_joint.len() < nj {
                per_joint.resize(nj, (0.0, 0.0));
            }
            for f in 0..t {
                let d = [0, 1, 2].map(|c| p[[f, joints.head, c]] - p[[f, joints.root, c]]);
                let l = joints.up.lean_degrees(d);
                lean += l;
                fallen += usize::from(l > FALLEN_DEGREES);
                let low = (joints.lowest(p, f) - scale.floor) / h;
                below += usize::from(low < -BELOW_FLOOR);
                foot_h += low;
                frames += 1;
                let mut odd_bend = false;
                for (j, range) in scale.bend.iter().enumerate() {
                    let past = range
                        .zip(joints.bend(p, f, j, MIN_BONE * h))
                        .is_some_and(|([lo, hi], a)| a < lo - ODD_BEND_DEGREES || a > hi + ODD_BEND_DEGREES);
                    let at = joints.parents.get(j).copied().flatten().and_then(|q| odd_at.get_mut(q));
                    if let Some(at) = at.filter(|at| past && at.1 != frames) {
                        *at = (at.0 + 1, frames);
                    }
                    odd_bend |= past;
                }
                odd += usize::from(odd_bend);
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
                    let v = [0, 1, 2].map(|c| r(f, c) - r(f - 1, c));
                    speed += norm3(&v);
                    per_joint[j].0 += v.iter().map(|x| x * x).sum::<f64>();
                    if f >= 2 {
                        per_joint[j].1 += [0, 1, 2]
                            .map(|c| r(f, c) - 2.0 * r(f - 1, c) + r(f - 2, c))
                            .iter()
                            .map(|x| x * x)
                            .sum::<f64>();
                    }
                }
                still += usize::from(speed / nj as f64 * fps / h < STILL);
                moved += 1;
            }
        }
        let n = frames.max(1) as f64;
        let jitter_of = |js: &mut dyn Iterator<Item = usize>| {
            let (v, a) =
                js.filter_map(|j| per_joint.get(j)).fold((0.0, 0.0), |(v, a), &(jv, ja)| (v + jv, a + ja));
            if v > 0.0 { a / v } else { 0.0 }
        };
        let limb = |js: &[usize]| (!js.is_empty()).then(|| jitter_of(&mut js.iter().copied()));
        let odd_bends_by_joint = (!joints.names.is_empty()).then(|| {
            odd_at
                .iter()
                .zip(&joints.names)
                .filter(|((count, _), _)| *count > 0)
                .map(|((count, _), name)| (name.clone(), *count as f64 / n))
                .collect()
        });
        BodyStats {
            frames,
            lean_mean: lean / n,
            fallen_share: fallen as f64 / n,
            below_floor_share: below as f64 / n,
            foot_height: foot_h / n,
            foot_slide: if planted > 0 { slide / planted as f64 } else { 0.0 },
            still_share: still as f64 / moved.max(1) as f64,
            odd_bend_share: odd as f64 / n,
            odd_bends_by_joint,
            jitter: jitter_of(&mut (0..per_joint.len())),
            arm_jitter: limb(&joints.arms),
            leg_jitter: limb(&joints.legs),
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
        BodyJoints {
            root: 0,
            head: 1,
            feet: vec![2],
            up: Vertical::Y_UP,
            parents: vec![None, Some(0), Some(0)],
            arms: vec![1],
            legs: vec![2],
            names: Vec::new(),
        }
    }

    #[test]
    fn an_upright_still_body_on_the_floor() {
        let truth = body(10, 0.0, 0.0, 0.0);
        let scale = BodyScale::of(&joints(), &[truth.view()], &[truth.view()]);
        assert_eq!((scale.floor, scale.height), (0.0, 2.0));
        let s = BodyStats::of(&joints(), &scale, &[truth.view()], 30.0);
        assert_eq!((s.frames, s.lean_mean, s.fallen_share, s.below_floor_share), (10, 0.0, 0.0, 0.0));
        assert_eq!((s.foot_slide, s.still_share), (0.0, 1.0));
    }

    #[test]
    fn a_lying_sinking_sliding_body_is_seen() {
        let truth = body(10, 0.0, 0.0, 0.0);
        let scale = BodyScale::of(&joints(), &[truth.view()], &[truth.view()]);
        let fallen = body(10, 90.0, -0.3, 0.01);
        let s = BodyStats::of(&joints(), &scale, &[fallen.view()], 30.0);
        assert!((s.lean_mean - 90.0).abs() < 1e-9 && s.fallen_share == 1.0);
        assert_eq!(s.below_floor_share, 1.0);
        assert!((s.foot_height + 0.15).abs() < 1e-12);
        // 0.01 per frame at 30 frames/s is 0.3 units/s, 0.15 body heights/s.
        assert!((s.foot_slide - 0.15).abs() < 1e-9, "{}", s.foot_slide);
        assert!(s.jitter.abs() < 1e-9, "a steady slide has no acceleration: {}", s.jitter);
        let leaning = body(10, 30.0, 0.0, 0.0);
        let s = BodyStats::of(&joints(), &scale, &[leaning.view()], 30.0);
        assert!((s.lean_mean - 30.0).abs() < 1e-9 && s.fallen_share == 0.0);
    }

    /// A head that moves smoothly (a slow sine) reads little jitter; one that steps by white noise reads about 2.
    #[test]
    fn trembling_is_seen() {
        let truth = body(10, 0.0, 0.0, 0.0);
        let scale = BodyScale::of(&joints(), &[truth.view()], &[truth.view()]);
        let moving = |step: &dyn Fn(usize) -> f64| {
            let mut p = body(4000, 0.0, 0.0, 0.0);
            for f in 0..4000 {
                p[[f, 1, 0]] = step(f);
            }
            BodyStats::of(&joints(), &scale, &[p.view()], 30.0)
        };
        let smooth = moving(&|f| (0.05 * f as f64).sin()).jitter;
        assert!(smooth < 0.01, "{smooth}");
        // A deterministic white sequence: a hash of the frame, uniform in [-0.5, 0.5).
        let white = |f: usize| {
            let mut z = (f as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut walk = 0.0;
        let steps: Vec<f64> = (0..4000)
            .map(|f| {
                walk += white(f);
                walk
            })
            .collect();
        let s = moving(&|f| steps[f]);
        assert!((s.jitter - 2.0).abs() < 0.15, "{}", s.jitter);
        // The trembling joint is the test body's arm; its leg (the foot) stands still.
        assert!((s.arm_jitter.unwrap() - s.jitter).abs() < 1e-12 && s.leg_jitter == Some(0.0), "{s:?}");
    }

    #[test]
    fn root_relative_positions_are_in_body_heights() {
        // The head 1 above a root that walks along x: relative to the root the head stands still.
        let mut p = body(5, 0.0, 0.0, 0.0);
        for f in 0..5 {
            for j in 0..2 {
                p[[f, j, 0]] += 0.3 * f as f64;
            }
        }
        let r = joints().root_relative(&p.view(), 2.0);
        assert_eq!(r.dim(), (5, 9));
        for f in 0..5 {
            assert_eq!(&r.row(f).to_vec()[..6], &[0.0, 0.0, 0.0, 0.0, 0.5, 0.0]);
            // The foot (at the origin) falls behind the walking root.
            assert!((r[[f, 6]] + 0.15 * f as f64).abs() < 1e-12 && (r[[f, 7]] + 0.5).abs() < 1e-12);
        }
    }

    #[test]
    fn joints_by_name() {
        let names: Vec<String> =
            ["root", "lfoot", "ltoes", "thorax", "head", "head_end"].iter().map(|s| s.to_string()).collect();
        let j = BodyJoints::from_names(&names, vec![None; 6], 0, Vertical::Y_UP).unwrap();
        assert_eq!((j.head, j.feet.clone()), (4, vec![1, 2]));
        assert_eq!((j.arms.clone(), j.legs.clone()), (vec![], vec![1, 2]));
        // The CMU skeleton's and a Bandai Namco BVH file's limbs.
        let cmu = "root lhipjoint lfemur ltibia lfoot ltoes lowerback thorax lclavicle lhumerus lradius lwrist lhand \
                   lfingers lthumb head";
        let names: Vec<String> = cmu.split_whitespace().map(String::from).collect();
        let j = BodyJoints::from_names(&names, vec![None; names.len()], 0, Vertical::Y_UP).unwrap();
        assert_eq!((j.arms.clone(), j.legs.clone()), ((9..15).collect(), (2..6).collect()));
        let bandai =
            "Hips Spine Head Shoulder_L UpperArm_L LowerArm_L Hand_L UpperLeg_L LowerLeg_L Foot_L Toes_L";
        let names: Vec<String> = bandai.split_whitespace().map(String::from).collect();
        let j = BodyJoints::from_names(&names, vec![None; names.len()], 0, Vertical::Y_UP).unwrap();
        assert_eq!((j.arms, j.legs), ((4..7).collect(), (7..11).collect()));
        assert!(BodyJoints::from_names(&names[..3], vec![None; 3], 0, Vertical::Y_UP).is_none());
    }

    /// An arm: shoulder at the origin under a neck, the elbow out along x, the hand bent by `deg` at the elbow.
    fn arm(deg: &[f64]) -> Array3<f64> {
        let mut p = Array3::zeros((deg.len(), 4, 3));
        for (f, d) in deg.iter().enumerate() {
            let r = d.to_radians();
            p[[f, 0, 1]] = 1.0; // neck above the shoulder
            p[[f, 2, 0]] = 1.0; // elbow
            p[[f, 3, 0]] = 1.0 + r.cos();
            p[[f, 3, 1]] = r.sin();
        }
        p
    }

    #[test]
    fn limbs_bent_past_the_data_are_seen() {
        // Joints: 0 neck, 1 shoulder (child of 0), 2 elbow (child of 1), 3 hand (child of 2).
        let j = BodyJoints {
            root: 1,
            head: 0,
            feet: vec![1],
            up: Vertical::Y_UP,
            parents: vec![None, Some(0), Some(1), Some(2)],
            arms: vec![2, 3],
            legs: Vec::new(),
            names: ["neck", "shoulder", "elbow", "hand"].map(String::from).to_vec(),
        };
        let truth = arm(&[0.0, 30.0, 60.0]);
        let scale = BodyScale::of(&j, &[truth.view()], &[truth.view()]);
        // The elbow's bend is the angle between the forearm and the upper arm: 0-60 degrees in the data; the
        // upper arm is at 90 degrees to the neck-shoulder bone throughout.
        let [lo, hi] = scale.bend[3].unwrap();
        assert!(lo.abs() < 1e-9 && (hi - 60.0).abs() < 1e-9, "{lo} {hi}");
        assert!((scale.bend[2].unwrap()[0] - 90.0).abs() < 1e-9);
        assert_eq!(scale.bend[1], None);
        let s = |deg: &[f64]| BodyStats::of(&j, &scale, &[arm(deg).view()], 30.0);
        let within = s(&[0.0, 45.0, 65.0]);
        assert_eq!(within.odd_bend_share, 0.0, "within the range and its margin");
        assert_eq!(within.odd_bends_by_joint, Some(BTreeMap::new()));
        let past = s(&[0.0, 120.0, 170.0, 30.0]);
        assert_eq!(past.odd_bend_share, 0.5);
        // Bent at the elbow (the forearm against the upper arm), in 2 of the 4 frames.
        assert_eq!(past.odd_bends_by_joint, Some(BTreeMap::from([("elbow".to_string(), 0.5)])));
    }

    /// A joint with two children bent past their ranges in the same frame counts that frame once.
    #[test]
    fn a_frame_counts_once_at_a_joint() {
        // 0 pelvis, 1 chest above it, 2 and 3 its two arms: straight up in the data, out sideways in the sample.
        let j = BodyJoints {
            root: 0,
            head: 1,
            feet: vec![0],
            up: Vertical::Y_UP,
            parents: vec![None, Some(0), Some(1), Some(1)],
            arms: vec![2, 3],
            legs: Vec::new(),
            names: ["pelvis", "chest", "left", "right"].map(String::from).to_vec(),
        };
        let pose = |out: f64| {
            let mut p = Array3::zeros((3, 4, 3));
            for f in 0..3 {
                p[[f, 1, 1]] = 1.0;
                p[[f, 2, 0]] = -out;
                p[[f, 3, 0]] = out;
                p[[f, 2, 1]] = 1.0 + 1.0 - out;
                p[[f, 3, 1]] = 1.0 + 1.0 - out;
            }
            p
        };
        let truth = pose(0.0);
        let scale = BodyScale::of(&j, &[truth.view()], &[truth.view()]);
        let s = BodyStats::of(&j, &scale, &[pose(1.0).view()], 30.0);
        assert_eq!(s.odd_bend_share, 1.0);
        assert_eq!(s.odd_bends_by_joint, Some(BTreeMap::from([("chest".to_string(), 1.0)])));
    }
}
