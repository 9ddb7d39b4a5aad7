//! The root in its heading frame: how high the body is and how it leans stay absolute, where it faces and where
//! it goes become per-frame changes in the frame of its heading, and the way back to stored values.
//!
//! A stored root holds an absolute position and orientation. A model that generates them frame after frame
//! integrates them: an absolute yaw/pitch/roll or an absolute horizontal position is a random walk, and a small
//! error in a carried rotation tilts the whole body. Character-animation models (Holden et al.'s phase-functioned
//! networks, Pavllo et al.'s QuaterNet) keep instead the bounded parts absolute and the unbounded ones as
//! changes. Here the root's world rotation is split about the data's vertical `u` into a twist (the heading
//! `ψ`) and a swing (the tilt, whose axis is horizontal: `R = R_u(ψ) S`), and its seven features per frame are:
//!
//! | feature | meaning |
//! |---|---|
//! | `root.heading_velocity_a`, `_b` | the horizontal step `p_t - p_{t-1}` turned into frame `t`'s heading (`R_u(-ψ_t)`) |
//! | `root.height_u` | the position along the vertical, absolute |
//! | `root.tilt_x`, `_y`, `_z` | the swing `S = R_u(-ψ_t) R_t` as an exponential map (its `u` part is 0: dropped as constant) |
//! | `root.turn` | `ψ_t - ψ_{t-1}`, wrapped to `[-π, π]` |
//!
//! Decoding integrates turn and steps from an [`Anchor`], the heading and position before the first frame; a
//! take encoded whole decodes exactly with the anchor [`Heading::encode`] returns, and a generated sequence
//! starts from [`Anchor::origin`].
//!
//! The root's height and steps say nothing of where the feet are: a crouched pose at a standing root's height
//! puts the feet through the floor, and a root that steps on while the legs stand still slides the planted
//! foot. A model that generates root and pose as separate signals does both whenever they disagree.
//! [`Reference::Lowest`] (`root.lowest_velocity_a`, `_b`, `root.lowest_u`) puts the body's lowest joint in
//! the root's place: the height of the joint that is lowest in frame `t` (a foot when the body stands), and
//! that joint's horizontal step from `t - 1` to `t` (zero while it is planted), turned into the heading as
//! before. Decoding places the root from the pose's own root-to-joint offsets, which depend on the rotations
//! alone: whatever pose a model generates, its lowest point stands at the modelled height and a planted foot
//! stays where the modelled step puts it.

use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

use ndarray::{Array2, ArrayView2, s};

use crate::continuity::{nearest_equivalent, unwrap_euler};
use crate::error::{Error, Result};
use crate::repr::{Representation, encode, feature_names, joint_columns};
use crate::rotation::{
    Axis, EulerOrder, Mat3, Quat, Vec3, axis_rotation, dot3, euler_to_matrix, expmap_to_matrix, mat_mul,
    mat_vec, matrix_to_euler, matrix_to_expmap, norm3, transpose,
};
use crate::take::{Layout, Take};

/// Root features per frame in the heading frame.
pub const HEADING_FEATURES: usize = 7;

/// How the root (the body's place and orientation in the world) is presented to a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RootFrame {
    /// As stored: absolute position and orientation, the orientation in the other joints' representation.
    World,
    /// Reference and tilt absolute, turning and horizontal steps per frame in the heading frame (this module).
    Heading,
    /// As [`RootFrame::Heading`], with the height of the body's lowest point in place of the root's
    /// ([`Reference::Lowest`]).
    Ground,
}

impl RootFrame {
    /// The point a heading-frame root follows, `None` for the stored root.
    pub fn reference(self) -> Option<Reference> {
        match self {
            RootFrame::World => None,
            RootFrame::Heading => Some(Reference::Root),
            RootFrame::Ground => Some(Reference::Lowest),
        }
    }
}

/// The point of the body whose height and horizontal steps a heading-frame root holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reference {
    /// The root itself (heading frames written before the choice).
    #[default]
    Root,
    /// The lowest joint of each frame (among the root and the joints below it), in stored root-position units.
    Lowest,
}

/// Where the lowest joint is against the root in one frame, from the rotations alone (stored root-position
/// units, world axes).
#[derive(Debug, Clone, Copy)]
struct Contact {
    /// The root's vertical coordinate minus the lowest joint's.
    lift: f64,
    /// How far the lowest joint of this frame moves against the root from the previous frame to this one
    /// (zero in the first frame).
    shift: Vec3<f64>,
}

impl fmt::Display for RootFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RootFrame::World => "world",
            RootFrame::Heading => "heading",
            RootFrame::Ground => "ground",
        })
    }
}

impl FromStr for RootFrame {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "world" => Ok(RootFrame::World),
            "heading" => Ok(RootFrame::Heading),
            "ground" => Ok(RootFrame::Ground),
            _ => Err(format!("unknown root frame '{s}': expected world, heading or ground")),
        }
    }
}

/// Where a heading-frame root's floor is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Floor {
    /// As captured: the root's height as stored.
    Stored,
    /// Each encoded sequence (a training window, a context, a take) has its floor moved to height 0
    /// ([`Heading::level`]); decoding puts it back.
    Level,
}

impl fmt::Display for Floor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Floor::Stored => "stored",
            Floor::Level => "level",
        })
    }
}

impl FromStr for Floor {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "stored" => Ok(Floor::Stored),
            "level" => Ok(Floor::Level),
            _ => Err(format!("unknown floor '{s}': expected level or stored")),
        }
    }
}

/// The data's vertical: a coordinate axis and its sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Vertical {
    /// The axis.
    pub axis: Axis,
    /// True when up is the axis' positive direction.
    pub positive: bool,
}

impl Vertical {
    /// `+Y`, BVH's usual up.
    pub const Y_UP: Vertical = Vertical { axis: Axis::Y, positive: true };

    /// The unit vector.
    pub fn unit(self) -> Vec3<f64> {
        let mut u = [0.0; 3];
        u[self.axis.index()] = if self.positive { 1.0 } else { -1.0 };
        u
    }

    /// The rotation by `angle` about up (right-handed about `unit()`).
    pub fn rotation(self, angle: f64) -> Mat3<f64> {
        axis_rotation(self.axis, if self.positive { angle } else { -angle })
    }

    /// The two horizontal axes, in index order.
    pub fn horizontal(self) -> [usize; 2] {
        match self.axis {
            Axis::X => [1, 2],
            Axis::Y => [0, 2],
            Axis::Z => [0, 1],
        }
    }

    /// The signed coordinate axis nearest to direction `d` (`+Y` for a zero vector).
    pub fn nearest(d: Vec3<f64>) -> Vertical {
        let i = (0..3).max_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs())).unwrap_or(1);
        if d[i] == 0.0 {
            return Vertical::Y_UP;
        }
        Vertical { axis: Axis::from_index(i).expect("0..3"), positive: d[i] > 0.0 }
    }

    /// The heading of world rotation `m`: the angle of its twist about up, in `[-π, π]`.
    pub fn heading(self, m: &Mat3<f64>) -> f64 {
        wrap(Quat::from_matrix(m).twist_angle(&self.unit()))
    }

    /// The angle in degrees between direction `d` and up (0 upright, 90 lying, 180 upside down).
    pub fn lean_degrees(self, d: Vec3<f64>) -> f64 {
        let n = norm3(&d);
        if n == 0.0 {
            return 0.0;
        }
        (dot3(&self.unit(), &d) / n).clamp(-1.0, 1.0).acos().to_degrees()
    }
}

impl fmt::Display for Vertical {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", if self.positive { '+' } else { '-' }, self.axis.letter())
    }
}

/// `a` moved by whole turns into `[-π, π]`.
fn wrap(a: f64) -> f64 {
    nearest_equivalent(a, 0.0, TAU)
}

/// The heading and position before a sequence's first frame, from which decoding integrates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Anchor {
    /// Heading (radians about up).
    pub heading: f64,
    /// Position in stored units; only its horizontal part is used (height is a feature).
    pub position: Vec3<f64>,
    /// With a levelled floor ([`Heading::level`]), the height (stored units, along the vertical axis) that
    /// encoding took off the root: decoding puts it back. 0 for generated motion, which stands on the level
    /// floor, and for anchors written before the choice.
    #[serde(default)]
    pub floor: f64,
}

impl Anchor {
    /// Heading 0 at the horizontal origin: where generated motion starts.
    pub fn origin() -> Anchor {
        Anchor { heading: 0.0, position: [0.0; 3], floor: 0.0 }
    }
}

/// How a stored root rotation reads.
#[derive(Debug, Clone, Copy)]
enum RootRotation {
    /// The benchmark's expmap (row-vector convention: the world rotation is the transposed Rodrigues matrix).
    Expmap,
    /// BVH degrees in channel order.
    Euler(EulerOrder),
}

/// Where the root's position (x, y, z) and rotation are in the stored columns.
#[derive(Debug, Clone, Copy)]
struct RootColumns {
    position: [usize; 3],
    rotation: [usize; 3],
    kind: RootRotation,
}

/// The root's stored columns: for expmap rows the first six, for BVH those of joint `joint`.
fn root_columns(layout: &Layout, joint: usize) -> Result<RootColumns> {
    match layout {
        Layout::Expmap(_) => {
            Ok(RootColumns { position: [0, 1, 2], rotation: [3, 4, 5], kind: RootRotation::Expmap })
        }
        Layout::Bvh(s) => {
            let root = s.joints.get(joint).ok_or_else(|| Error::usage(format!("no joint {joint}")))?;
            let bad = |m: &str| Error::usage(format!("joint {}: {m} (use the world root frame)", root.name));
            let start = s.channel_starts()[joint];
            let mut position = [usize::MAX; 3];
            let mut rotation = Vec::new();
            for (k, c) in root.channels.iter().enumerate() {
                match c {
                    crate::skeleton::Channel::Position(a) => position[a.index()] = start + k,
                    crate::skeleton::Channel::Rotation(_) => rotation.push(start + k),
                }
            }
            let order =
                root.rotation_order().ok_or_else(|| bad("the heading frame needs 3 rotation channels"))?;
            if position.contains(&usize::MAX) {
                return Err(bad("the heading frame needs 3 position channels"));
            }
            Ok(RootColumns {
                position,
                rotation: [rotation[0], rotation[1], rotation[2]],
                kind: RootRotation::Euler(order),
            })
        }
        Layout::Plain { .. } => Err(Error::usage(
            "a plain matrix has no root: the heading frame needs a skeleton (use --root world)",
        )),
    }
}

/// The joint that carries the body through space: for BVH the first joint with position and rotation channels
/// whose position moves in `takes` (Bandai Namco's files put a still `joint_Root` above the hips), else joint 0.
fn body_root(layout: &Layout, takes: &[&Take]) -> usize {
    let Layout::Bvh(s) = layout else { return 0 };
    (0..s.len())
        .find(|&j| {
            root_columns(layout, j).is_ok_and(|rc| {
                rc.position.iter().any(|&c| {
                    let col = takes.iter().flat_map(|t| t.values.column(c).to_vec());
                    let (lo, hi) =
                        col.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
                    hi - lo > 1e-9
                })
            })
        })
        .unwrap_or(0)
}

/// The angle in radians by which the body's root turns from each frame of `take` to the next (`frames - 1`
/// values, any axis): where a recording glitches, its root flips by tens of degrees in one frame.
pub fn root_turn_angles(take: &Take) -> Result<Vec<f64>> {
    let rc = root_columns(&take.layout, body_root(&take.layout, &[take]))?;
    let r: Vec<Mat3<f64>> = take.values.rows().into_iter().map(|row| rc.world_rotation(row)).collect();
    Ok(r.windows(2)
        .map(|w| {
            let m = mat_mul(&transpose(&w[0]), &w[1]);
            ((m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
        })
        .collect())
}

impl RootColumns {
    fn world_rotation(&self, row: ndarray::ArrayView1<'_, f64>) -> Mat3<f64> {
        let r = self.rotation.map(|c| row[c]);
        match self.kind {
            RootRotation::Expmap => transpose(&expmap_to_matrix(r)),
            RootRotation::Euler(order) => euler_to_matrix(order, r.map(f64::to_radians)),
        }
    }

    fn position(&self, row: ndarray::ArrayView1<'_, f64>) -> Vec3<f64> {
        self.position.map(|c| row[c])
    }
}

/// The heading-frame root of one layout: the data's vertical, the joint that carries the body, and the seven
/// root features in place of that joint's columns.
///
/// The root's rotation and position are its channels as stored (local to its parent): for a body root under a
/// still parent, as in Bandai Namco's files, that is the world up to a fixed transform.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Heading {
    /// The data's vertical.
    pub up: Vertical,
    /// The joint whose channels become the root features (0 for expmap rows).
    pub joint: usize,
    /// The point whose height and steps are modelled.
    #[serde(default)]
    pub point: Reference,
    /// Level the floor: encoding moves the root of each sequence it is given down by that sequence's floor
    /// ([`Heading::floor`]), so that the body stands at height 0 whatever floor height the capture had, and
    /// returns the amount in the [`Anchor`] to decode it back. Off for heading frames written before the choice.
    #[serde(default)]
    pub level: bool,
    /// Compand the horizontal step ([`compand_step`]): its length becomes the square root of itself (in stored
    /// units), its direction is kept. The lowest point's step is zero while a foot is planted and tens of
    /// millimetres when it lands: a Gaussian's mean of such a signal is a small step in every frame, a planted
    /// foot sliding. Companded, a step that may or may not happen averages to far less. Off by default and for
    /// heading frames written before the choice; written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub compand_steps: bool,
}

/// A horizontal step `(a, b)` with its length `r` replaced by `sqrt(r)` (stored units), its direction kept;
/// [`expand_step`] is its inverse.
pub fn compand_step(a: f64, b: f64) -> (f64, f64) {
    let r = a.hypot(b);
    if r == 0.0 { (0.0, 0.0) } else { (a / r.sqrt(), b / r.sqrt()) }
}

/// The inverse of [`compand_step`]: the length `y` becomes `y²`.
pub fn expand_step(a: f64, b: f64) -> (f64, f64) {
    let y = a.hypot(b);
    (a * y, b * y)
}

impl Heading {
    /// The heading frame of `takes` (all of `layout`): the body root ([`body_root`]) and the vertical, the
    /// signed coordinate axis nearest to the mean direction from it to the head (a joint named `head`, any
    /// case) over their frames; `+Y` when the layout has no head or no joint offsets.
    pub fn fit(layout: &Layout, takes: &[&Take], point: Reference) -> Result<Heading> {
        let joint = body_root(layout, takes);
        root_columns(layout, joint)?;
        let mut sum = [0.0; 3];
        if let Some(h) = head_joint(&layout.joint_names()) {
            for t in takes {
                let Ok(p) = t.positions() else { continue };
                for f in 0..p.dim().0 {
                    (0..3).for_each(|c| sum[c] += p[[f, h, c]] - p[[f, joint, c]]);
                }
            }
        }
        Ok(Heading { up: Vertical::nearest(sum), joint, point, level: false, compand_steps: false })
    }

    /// This heading frame with the floor levelled ([`Heading::level`]) or not.
    pub fn levelled(self, level: bool) -> Heading {
        Heading { level, ..self }
    }

    /// This heading frame with its horizontal steps companded ([`Heading::compand_steps`]) or not.
    pub fn companded(self, compand_steps: bool) -> Heading {
        Heading { compand_steps, ..self }
    }

    /// The floor of stored `values`, in stored units along the vertical axis: the median over frames of the
    /// lowest joint at or below the root (a foot when the body stands), so that jumps and the odd kneeling
    /// frame do not move it. 0 for no frames.
    ///
    /// Takes of one dataset need not share a floor: the CMU benchmark's rows place every subject's root as
    /// captured, under one fixed skeleton, so the same skeleton's feet stand from -79 to +124 mm in the
    /// training takes (median over each take's frames) and at 45-101 mm in the test takes.
    pub fn floor(&self, layout: &Layout, values: ArrayView2<'_, f64>) -> Result<f64> {
        let rc = root_columns(layout, self.joint)?;
        Ok(self.floor_of(&rc, values, &self.contacts(layout, values)?))
    }

    /// [`Self::floor`] from the frames' contacts.
    fn floor_of(&self, rc: &RootColumns, values: ArrayView2<'_, f64>, contacts: &[Contact]) -> f64 {
        let u = self.up.axis.index();
        let mut low: Vec<f64> =
            contacts.iter().zip(values.rows()).map(|(c, r)| rc.position(r)[u] - c.lift).collect();
        if low.is_empty() {
            return 0.0;
        }
        low.sort_by(f64::total_cmp);
        low[low.len() / 2]
    }

    /// Feature names: the other joints' columns of `repr`, with the seven root features in place of the root's.
    pub fn feature_names(&self, layout: &Layout, repr: Representation) -> Result<Vec<String>> {
        root_columns(layout, self.joint)?;
        let names = feature_names(layout, repr)?;
        let at = joint_columns(layout, repr, self.joint);
        let [a, b] =
            self.up.horizontal().map(|i| Axis::from_index(i).expect("0..3").letter().to_ascii_lowercase());
        let u = self.up.axis.letter().to_ascii_lowercase();
        let mut out: Vec<String> = names[..at.start].to_vec();
        let (velocity, height) = match self.point {
            Reference::Root => ("heading_velocity", "height"),
            Reference::Lowest => ("lowest_velocity", "lowest"),
        };
        out.extend([
            format!("root.{velocity}_{a}"),
            format!("root.{velocity}_{b}"),
            format!("root.{height}_{u}"),
            "root.tilt_x".into(),
            "root.tilt_y".into(),
            "root.tilt_z".into(),
            "root.turn".into(),
        ]);
        out.extend(names[at.end..].iter().cloned());
        Ok(out)
    }

    /// Stored `values` as features: the joints in representation `repr`, the seven root features in place of
    /// the root's columns; and the anchor that decodes them back exactly (the state one frame before the first, extrapolated so
    /// that the first frame's step and turn equal the second's).
    pub fn encode(
        &self,
        layout: &Layout,
        values: ArrayView2<'_, f64>,
        repr: Representation,
    ) -> Result<(Array2<f64>, Anchor)> {
        let rc = root_columns(layout, self.joint)?;
        let all = encode(layout, values, repr)?;
        let at = joint_columns(layout, repr, self.joint);
        let (frames, r0) = (values.nrows(), at.start);
        let mut out = Array2::zeros((frames, all.ncols() - at.len() + HEADING_FEATURES));
        out.slice_mut(s![.., ..r0]).assign(&all.slice(s![.., ..r0]));
        out.slice_mut(s![.., r0 + HEADING_FEATURES..]).assign(&all.slice(s![.., at.end..]));
        let rots: Vec<Mat3<f64>> = values.rows().into_iter().map(|r| rc.world_rotation(r)).collect();
        let pos: Vec<Vec3<f64>> = values.rows().into_iter().map(|r| rc.position(r)).collect();
        let psi: Vec<f64> = rots.iter().map(|m| self.up.heading(m)).collect();
        let contacts = match self.level || self.point == Reference::Lowest {
            true => Some(self.contacts(layout, values)?),
            false => None,
        };
        let floor = match (&contacts, self.level) {
            (Some(c), true) => self.floor_of(&rc, values, c),
            _ => 0.0,
        };
        let contact = contacts.filter(|_| self.point == Reference::Lowest);
        let anchor = match frames {
            0 => Anchor::origin(),
            1 => Anchor { heading: psi[0], position: pos[0], floor },
            _ => Anchor {
                heading: psi[0] - wrap(psi[1] - psi[0]),
                position: [0, 1, 2].map(|c| 2.0 * pos[0][c] - pos[1][c]),
                floor,
            },
        };
        let (u, [ha, hb]) = (self.up.axis.index(), self.up.horizontal());
        let (mut prev_psi, mut prev_pos) = (anchor.heading, anchor.position);
        for t in 0..frames {
            let back = self.up.rotation(-psi[t]);
            let shift = contact.as_ref().map_or([0.0; 3], |c| c[t].shift);
            let step = mat_vec(&back, &[0, 1, 2].map(|c| pos[t][c] - prev_pos[c] + shift[c]));
            let tilt = matrix_to_expmap(&mat_mul(&back, &rots[t]));
            let h = pos[t][u] - contact.as_ref().map_or(0.0, |c| c[t].lift) - floor;
            let (sa, sb) =
                if self.compand_steps { compand_step(step[ha], step[hb]) } else { (step[ha], step[hb]) };
            let row = [sa, sb, h, tilt[0], tilt[1], tilt[2], wrap(psi[t] - prev_psi)];
            for (k, v) in row.into_iter().enumerate() {
                out[[t, r0 + k]] = v;
            }
            (prev_psi, prev_pos) = (psi[t], pos[t]);
        }
        Ok((out, anchor))
    }

    /// Features (as [`Self::encode`] makes them) back to stored values, integrating turn and steps from
    /// `anchor`. Rotations come back as [`crate::decode`] gives them (BVH degrees continuous over time, expmaps
    /// with angle <= π).
    pub fn decode(
        &self,
        layout: &Layout,
        features: ArrayView2<'_, f64>,
        repr: Representation,
        anchor: &Anchor,
    ) -> Result<Array2<f64>> {
        let rc = root_columns(layout, self.joint)?;
        let at = joint_columns(layout, repr, self.joint);
        let r0 = at.start;
        let width = feature_names(layout, repr)?.len() - at.len() + HEADING_FEATURES;
        if features.ncols() != width {
            return Err(Error::usage(format!(
                "{} feature columns, the heading frame with representation {repr} of this layout has {width}",
                features.ncols()
            )));
        }
        let frames = features.nrows();
        // The other joints through the representation, the root's columns held at identity for now.
        let mut full = Array2::zeros((frames, width - HEADING_FEATURES + at.len()));
        full.slice_mut(s![.., ..r0]).assign(&features.slice(s![.., ..r0]));
        full.slice_mut(s![.., at.end..]).assign(&features.slice(s![.., r0 + HEADING_FEATURES..]));
        if repr == Representation::Quaternion {
            full.column_mut(at.end - 4).fill(1.0);
        }
        let mut out = crate::repr::decode(layout, full.view(), repr)?;
        let (u, [ha, hb]) = (self.up.axis.index(), self.up.horizontal());
        // The rotations first: the lowest point's offsets from the root depend on them alone.
        let mut psi = anchor.heading;
        let mut turns = Vec::with_capacity(frames);
        let mut eulers = Vec::with_capacity(frames);
        for t in 0..frames {
            let f = features.slice(s![t, r0..r0 + HEADING_FEATURES]);
            psi += f[6];
            let turn = self.up.rotation(psi);
            let m = mat_mul(&turn, &expmap_to_matrix([f[3], f[4], f[5]]));
            turns.push(turn);
            match rc.kind {
                RootRotation::Expmap => {
                    let r = matrix_to_expmap(&transpose(&m));
                    for k in 0..3 {
                        out[[t, rc.rotation[k]]] = r[k];
                    }
                }
                RootRotation::Euler(order) => eulers.push(matrix_to_euler(order, &m)),
            }
        }
        if !eulers.is_empty() {
            unwrap_euler(&mut eulers);
            for (t, e) in eulers.iter().enumerate() {
                for k in 0..3 {
                    out[[t, rc.rotation[k]]] = e[k].to_degrees();
                }
            }
        }
        let contact = self.contact(layout, out.view())?;
        let mut pos = anchor.position;
        for t in 0..frames {
            let f = features.slice(s![t, r0..r0 + 3]);
            let mut step = [0.0; 3];
            (step[ha], step[hb]) = if self.compand_steps { expand_step(f[0], f[1]) } else { (f[0], f[1]) };
            let world = mat_vec(&turns[t], &step);
            let c = contact.as_ref().map(|c| c[t]);
            let shift = c.map_or([0.0; 3], |c| c.shift);
            pos[ha] += world[ha] - shift[ha];
            pos[hb] += world[hb] - shift[hb];
            pos[u] = f[2] + c.map_or(0.0, |c| c.lift) + anchor.floor;
            for k in 0..3 {
                out[[t, rc.position[k]]] = pos[k];
            }
        }
        Ok(out)
    }

    /// For [`Reference::Lowest`], moves the root of `after` (stored values: `before` with some rotations
    /// changed) so that each frame's lowest point is as high as in `before` and steps as it does there; nothing
    /// for [`Reference::Root`].
    pub fn reground(
        &self,
        layout: &Layout,
        before: ArrayView2<'_, f64>,
        after: &mut Array2<f64>,
    ) -> Result<()> {
        let (Some(was), Some(now)) = (self.contact(layout, before)?, self.contact(layout, after.view())?)
        else {
            return Ok(());
        };
        let rc = root_columns(layout, self.joint)?;
        let (u, h) = (self.up.axis.index(), self.up.horizontal());
        let mut drift = [0.0; 3];
        for (t, (w, n)) in was.into_iter().zip(now).enumerate() {
            after[[t, rc.position[u]]] += n.lift - w.lift;
            for c in h {
                drift[c] += w.shift[c] - n.shift[c];
                after[[t, rc.position[c]]] += drift[c];
            }
        }
        Ok(())
    }

    /// For [`Reference::Lowest`], per frame of stored `values`, where the lowest joint at or below the root
    /// is against the root ([`Contact`]). Translating the root moves all of those joints alike, so this
    /// depends on the rotations alone. `None` for [`Reference::Root`].
    fn contact(&self, layout: &Layout, values: ArrayView2<'_, f64>) -> Result<Option<Vec<Contact>>> {
        if self.point == Reference::Root {
            return Ok(None);
        }
        self.contacts(layout, values).map(Some)
    }

    /// [`Self::contact`] whatever the reference point.
    fn contacts(&self, layout: &Layout, values: ArrayView2<'_, f64>) -> Result<Vec<Contact>> {
        let parents = layout.parents().ok_or_else(|| Error::usage("a plain matrix has no skeleton"))?;
        let mut below = vec![false; parents.len()];
        for j in 0..parents.len() {
            below[j] = j == self.joint || parents[j].is_some_and(|p| below[p]);
        }
        let p = layout.positions(values)?;
        let (u, scale) = (self.up.axis.index(), layout.position_scale());
        let sign = if self.up.positive { 1.0 } else { -1.0 };
        // Joint `j`'s offset from the root in frame `f`, in stored units.
        let rel = |f: usize, j: usize| [0, 1, 2].map(|c| (p[[f, j, c]] - p[[f, self.joint, c]]) / scale);
        Ok((0..p.dim().0)
            .map(|f| {
                let low = (0..parents.len())
                    .filter(|&j| below[j])
                    .min_by(|&a, &b| (sign * p[[f, a, u]]).total_cmp(&(sign * p[[f, b, u]])))
                    .unwrap_or(self.joint);
                let now = rel(f, low);
                let before = if f == 0 { now } else { rel(f - 1, low) };
                Contact { lift: -now[u], shift: [0, 1, 2].map(|c| now[c] - before[c]) }
            })
            .collect())
    }
}

/// The first joint named `head` (any case), else the first whose name contains it (not an end point).
pub fn head_joint(names: &[String]) -> Option<usize> {
    let lower: Vec<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
    lower
        .iter()
        .position(|n| n == "head")
        .or_else(|| lower.iter().position(|n| n.contains("head") && !n.contains("end")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_and_tilt_split_a_rotation_about_up() {
        for up in [Vertical::Y_UP, Vertical { axis: Axis::Z, positive: false }] {
            // A swing: its axis is horizontal.
            let mut h = [0.0; 3];
            let [a, b] = up.horizontal();
            (h[a], h[b]) = (0.2, -0.3);
            let tilt = expmap_to_matrix(h);
            let m = mat_mul(&up.rotation(1.1), &tilt);
            assert!((up.heading(&m) - 1.1).abs() < 1e-12, "{up}: {}", up.heading(&m));
            // A tilt's expmap has no part along up.
            let s = matrix_to_expmap(&mat_mul(&up.rotation(-up.heading(&m)), &m));
            assert!(s[up.axis.index()].abs() < 1e-12);
        }
    }

    #[test]
    fn lean_is_the_angle_from_up() {
        let up = Vertical::Y_UP;
        assert!(up.lean_degrees([0.0, 2.0, 0.0]).abs() < 1e-12);
        assert!((up.lean_degrees([1.0, 0.0, 0.0]) - 90.0).abs() < 1e-12);
        assert!((up.lean_degrees([1.0, 1.0, 0.0]) - 45.0).abs() < 1e-9);
        assert_eq!(Vertical::nearest([0.1, -0.2, 3.0]), Vertical { axis: Axis::Z, positive: true });
        assert_eq!(Vertical::nearest([0.1, -3.2, 3.0]), Vertical { axis: Axis::Y, positive: false });
    }
}
