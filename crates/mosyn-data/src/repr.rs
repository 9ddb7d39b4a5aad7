//! Representations of a take's rotations for modelling — as stored, unwrapped Euler angles (radians),
//! exponential maps, quaternions — and the way back to the stored form.
//!
//! Positions (BVH position channels, the expmap root position) are kept as they are in every representation.
//! Every representation is made continuous in time; decoding goes through rotation matrices, so an encoded
//! take decodes to the same rotations (not necessarily the same angle triples) as it had.

use std::fmt;
use std::str::FromStr;

use ndarray::{Array2, ArrayView2};

use crate::continuity::{unflip_quats, unwrap_angles, unwrap_euler, unwrap_expmaps};
use crate::error::{Error, Result};
use crate::rotation::{
    EulerOrder, Mat3, Quat, benchmark_euler_to_matrix, euler_to_matrix, expmap_to_matrix, expmap_to_quat,
    matrix_to_euler, matrix_to_expmap, quat_to_expmap, rotmat2euler,
};
use crate::take::Layout;

/// How rotations are presented to a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Representation {
    /// The stored values, untouched (BVH degrees, or expmap).
    Stored,
    /// Euler angles in radians, unwrapped over time: BVH joints keep their channel order; expmap joints use the
    /// benchmark's angle convention (`rotmat2euler` of the rotation matrix), with the flips it makes removed.
    Euler,
    /// Exponential maps (3 per joint), continuous over time.
    Expmap,
    /// Unit quaternions `w, x, y, z` (4 per joint), signs continuous over time.
    Quaternion,
}

impl fmt::Display for Representation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Representation::Stored => "stored",
            Representation::Euler => "euler",
            Representation::Expmap => "expmap",
            Representation::Quaternion => "quat",
        })
    }
}

impl FromStr for Representation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "stored" => Ok(Representation::Stored),
            "euler" => Ok(Representation::Euler),
            "expmap" => Ok(Representation::Expmap),
            "quat" | "quaternion" => Ok(Representation::Quaternion),
            _ => Err(format!("unknown representation '{s}': expected stored, euler, expmap or quat")),
        }
    }
}

/// A group of stored columns that is converted as a unit.
#[derive(Debug, Clone)]
enum Block {
    /// A column kept as it is (positions, plain columns).
    Copy { col: usize },
    /// A lone BVH rotation channel (a joint with fewer than three): degrees <-> radians.
    Angle { col: usize },
    /// A BVH joint's three rotation channels (degrees, in channel order).
    Euler { cols: [usize; 3], order: EulerOrder, joint: String },
    /// An expmap joint's three values.
    Expmap { cols: [usize; 3], joint: String },
}

fn blocks(layout: &Layout) -> Vec<Block> {
    let mut out = Vec::new();
    match layout {
        Layout::Bvh(s) => {
            let starts = s.channel_starts();
            for (j, joint) in s.joints.iter().enumerate() {
                let rot: Vec<usize> =
                    (0..joint.channels.len()).filter(|&k| joint.channels[k].is_rotation()).collect();
                for (k, c) in joint.channels.iter().enumerate() {
                    if !c.is_rotation() {
                        out.push(Block::Copy { col: starts[j] + k });
                    }
                }
                match (joint.rotation_order(), rot.as_slice()) {
                    (Some(order), &[a, b, c]) => out.push(Block::Euler {
                        cols: [starts[j] + a, starts[j] + b, starts[j] + c],
                        order,
                        joint: joint.name.clone(),
                    }),
                    _ => out.extend(rot.iter().map(|&k| Block::Angle { col: starts[j] + k })),
                }
            }
        }
        Layout::Expmap(s) => {
            out.extend((0..3).map(|col| Block::Copy { col }));
            for (j, name) in s.joint_names.iter().enumerate() {
                let c = 3 + 3 * j;
                out.push(Block::Expmap { cols: [c, c + 1, c + 2], joint: name.clone() });
            }
        }
        Layout::Plain { dims } => out.extend((0..*dims).map(|col| Block::Copy { col })),
    }
    out
}

/// The representation columns of joint `joint` (for expmap layouts, joint 0 includes the root position):
/// every representation keeps a joint's columns together, in joint order.
pub(crate) fn joint_columns(layout: &Layout, repr: Representation, joint: usize) -> std::ops::Range<usize> {
    let width = |j: usize| -> usize {
        match layout {
            Layout::Bvh(s) => {
                let joint = &s.joints[j];
                let rot = joint.rotation_axes().len();
                let pos = joint.channels.len() - rot;
                match (repr, joint.rotation_order()) {
                    (Representation::Stored, _) | (_, None) => pos + rot,
                    (Representation::Quaternion, Some(_)) => pos + 4,
                    _ => pos + 3,
                }
            }
            Layout::Expmap(_) => rotation_width(repr) + if j == 0 { 3 } else { 0 },
            Layout::Plain { dims } => {
                if j == 0 {
                    *dims
                } else {
                    0
                }
            }
        }
    };
    let start: usize = (0..joint).map(width).sum();
    start..start + width(joint)
}

fn rotation_width(repr: Representation) -> usize {
    if repr == Representation::Quaternion { 4 } else { 3 }
}

fn check_repr(layout: &Layout, repr: Representation) -> Result<()> {
    if matches!(layout, Layout::Plain { .. }) && repr != Representation::Stored {
        return Err(Error::usage(format!(
            "a plain matrix has no rotations: representation {repr} needs a skeleton"
        )));
    }
    if matches!(repr, Representation::Expmap | Representation::Quaternion)
        && let Layout::Bvh(s) = layout
        && let Some(j) =
            s.joints.iter().find(|j| !j.rotation_axes().is_empty() && j.rotation_order().is_none())
    {
        return Err(Error::usage(format!(
            "joint {} has {} rotation channels: representation {repr} needs 3",
            j.name,
            j.rotation_axes().len()
        )));
    }
    Ok(())
}

/// Column names of `layout` in representation `repr`.
pub fn feature_names(layout: &Layout, repr: Representation) -> Result<Vec<String>> {
    check_repr(layout, repr)?;
    let stored = layout.column_names();
    if repr == Representation::Stored {
        return Ok(stored);
    }
    let mut names = Vec::new();
    for b in blocks(layout) {
        match b {
            Block::Copy { col } | Block::Angle { col } => names.push(stored[col].clone()),
            Block::Euler { cols, joint, .. } | Block::Expmap { cols, joint } => match repr {
                Representation::Euler => {
                    if matches!(layout, Layout::Bvh(_)) {
                        names.extend(cols.iter().map(|&c| stored[c].clone()));
                    } else {
                        names.extend((1..=3).map(|k| format!("{joint}.euler_{k}")));
                    }
                }
                Representation::Expmap => {
                    names.extend(["x", "y", "z"].map(|a| format!("{joint}.expmap_{a}")))
                }
                Representation::Quaternion => {
                    names.extend(["w", "x", "y", "z"].map(|a| format!("{joint}.quat_{a}")))
                }
                Representation::Stored => unreachable!("handled above"),
            },
        }
    }
    Ok(names)
}

/// Number of columns of `layout` in representation `repr`.
pub fn feature_width(layout: &Layout, repr: Representation) -> Result<usize> {
    Ok(feature_names(layout, repr)?.len())
}

fn triple(values: &ArrayView2<'_, f64>, f: usize, cols: [usize; 3]) -> [f64; 3] {
    cols.map(|c| values[[f, c]])
}

/// Converts stored `values` (frames x `layout.width()`) to representation `repr`.
pub fn encode(layout: &Layout, values: ArrayView2<'_, f64>, repr: Representation) -> Result<Array2<f64>> {
    check_repr(layout, repr)?;
    if values.ncols() != layout.width() {
        return Err(Error::usage(format!("{} columns, the layout has {}", values.ncols(), layout.width())));
    }
    if repr == Representation::Stored {
        return Ok(values.to_owned());
    }
    let frames = values.nrows();
    let mut cols_out: Vec<Vec<f64>> = Vec::new();
    for b in blocks(layout) {
        match b {
            Block::Copy { col } => cols_out.push(values.column(col).to_vec()),
            Block::Angle { col } => {
                let mut a: Vec<f64> = values.column(col).iter().map(|v| v.to_radians()).collect();
                unwrap_angles(&mut a, std::f64::consts::TAU);
                cols_out.push(a);
            }
            Block::Euler { cols, order, .. } => {
                let rad = |f: usize| triple(&values, f, cols).map(f64::to_radians);
                match repr {
                    Representation::Euler => {
                        for c in cols {
                            let mut a: Vec<f64> = values.column(c).iter().map(|v| v.to_radians()).collect();
                            unwrap_angles(&mut a, std::f64::consts::TAU);
                            cols_out.push(a);
                        }
                    }
                    _ => {
                        let mats: Vec<Mat3<f64>> =
                            (0..frames).map(|f| euler_to_matrix(order, rad(f))).collect();
                        push_rotations(&mut cols_out, &mats, repr);
                    }
                }
            }
            Block::Expmap { cols, .. } => match repr {
                Representation::Euler => {
                    // The benchmark's angle convention on the exact Rodrigues matrix (the published expmap2rotmat
                    // is off by float32's epsilon, which would make the round trip inexact).
                    let mut e: Vec<[f64; 3]> = (0..frames)
                        .map(|f| rotmat2euler(&expmap_to_matrix(triple(&values, f, cols))))
                        .collect();
                    unwrap_euler(&mut e);
                    push_columns(&mut cols_out, &e);
                }
                Representation::Expmap => {
                    let mut r: Vec<[f64; 3]> = (0..frames).map(|f| triple(&values, f, cols)).collect();
                    unwrap_expmaps(&mut r);
                    push_columns(&mut cols_out, &r);
                }
                _ => {
                    let mut q: Vec<Quat<f64>> =
                        (0..frames).map(|f| expmap_to_quat(triple(&values, f, cols))).collect();
                    unflip_quats(&mut q);
                    let q: Vec<[f64; 4]> = q.into_iter().map(Quat::to_array).collect();
                    push_columns(&mut cols_out, &q);
                }
            },
        }
    }
    Ok(from_columns(frames, &cols_out))
}

/// Appends rotation matrices as `repr` columns (expmap or quaternion), continuous over time.
fn push_rotations(cols_out: &mut Vec<Vec<f64>>, mats: &[Mat3<f64>], repr: Representation) {
    if repr == Representation::Quaternion {
        let mut q: Vec<Quat<f64>> = mats.iter().map(Quat::from_matrix).collect();
        unflip_quats(&mut q);
        let q: Vec<[f64; 4]> = q.into_iter().map(Quat::to_array).collect();
        push_columns(cols_out, &q);
    } else {
        let mut r: Vec<[f64; 3]> = mats.iter().map(matrix_to_expmap).collect();
        unwrap_expmaps(&mut r);
        push_columns(cols_out, &r);
    }
}

fn push_columns<const N: usize>(cols_out: &mut Vec<Vec<f64>>, rows: &[[f64; N]]) {
    for k in 0..N {
        cols_out.push(rows.iter().map(|r| r[k]).collect());
    }
}

fn from_columns(frames: usize, cols: &[Vec<f64>]) -> Array2<f64> {
    Array2::from_shape_fn((frames, cols.len()), |(f, c)| cols[c][f])
}

/// Converts `features` in representation `repr` back to the stored form of `layout`.
///
/// BVH rotations come back as degrees continuous over time; expmap joints as exponential maps with angle <= π
/// (from Euler or quaternion features) or as given (from expmap features).
pub fn decode(layout: &Layout, features: ArrayView2<'_, f64>, repr: Representation) -> Result<Array2<f64>> {
    let width = feature_width(layout, repr)?;
    if features.ncols() != width {
        return Err(Error::usage(format!(
            "{} feature columns, representation {repr} of this layout has {width}",
            features.ncols()
        )));
    }
    if repr == Representation::Stored {
        return Ok(features.to_owned());
    }
    let frames = features.nrows();
    let mut out = Array2::zeros((frames, layout.width()));
    let rw = rotation_width(repr);
    let mut at = 0;
    for b in blocks(layout) {
        match b {
            Block::Copy { col } => {
                out.column_mut(col).assign(&features.column(at));
                at += 1;
            }
            Block::Angle { col } => {
                out.column_mut(col).assign(&features.column(at).mapv(f64::to_degrees));
                at += 1;
            }
            Block::Euler { cols, order, .. } => {
                if repr == Representation::Euler {
                    for (k, c) in cols.iter().enumerate() {
                        out.column_mut(*c).assign(&features.column(at + k).mapv(f64::to_degrees));
                    }
                } else {
                    let mut e: Vec<[f64; 3]> = (0..frames)
                        .map(|f| matrix_to_euler(order, &rotation_at(&features, f, at, repr)))
                        .collect();
                    unwrap_euler(&mut e);
                    for (f, angles) in e.iter().enumerate() {
                        for k in 0..3 {
                            out[[f, cols[k]]] = angles[k].to_degrees();
                        }
                    }
                }
                at += if repr == Representation::Euler { 3 } else { rw };
            }
            Block::Expmap { cols, .. } => {
                for f in 0..frames {
                    let r = match repr {
                        Representation::Expmap => [0, 1, 2].map(|k| features[[f, at + k]]),
                        Representation::Euler => {
                            let e = [0, 1, 2].map(|k| features[[f, at + k]]);
                            matrix_to_expmap(&benchmark_euler_to_matrix(e))
                        }
                        _ => quat_to_expmap(quat_at(&features, f, at)),
                    };
                    for k in 0..3 {
                        out[[f, cols[k]]] = r[k];
                    }
                }
                at += rw;
            }
        }
    }
    Ok(out)
}

fn quat_at(features: &ArrayView2<'_, f64>, f: usize, at: usize) -> Quat<f64> {
    let q = Quat::from_array([0, 1, 2, 3].map(|k| features[[f, at + k]]));
    let n = q.norm();
    if n > 1e-12 { q.normalized() } else { Quat::identity() }
}

/// The rotation matrix in expmap or quaternion features at frame `f`, columns from `at`.
fn rotation_at(features: &ArrayView2<'_, f64>, f: usize, at: usize, repr: Representation) -> Mat3<f64> {
    if repr == Representation::Quaternion {
        quat_at(features, f, at).to_matrix()
    } else {
        expmap_to_matrix([0, 1, 2].map(|k| features[[f, at + k]]))
    }
}
