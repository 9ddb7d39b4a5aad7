//! Forward kinematics: world joint positions per frame, for BVH skeletons and for expmap rows.

use ndarray::{Array3, ArrayView2};

use crate::error::Result;
use crate::expmap_skeleton::ExpmapSkeleton;
use crate::rotation::{Mat3, Vec3, axis_rotation, expmap_to_matrix, identity, mat_mul, mat_vec, transpose};
use crate::skeleton::{Channel, Skeleton};

/// World positions of one frame: `pos_j = R_parent pos_local_j + pos_parent`, `R_j = R_parent L_j`.
/// `parents` must list every parent before its child.
fn chain(
    parents: &[Option<usize>],
    local_r: &[Mat3<f64>],
    local_t: &[Vec3<f64>],
    world_r: &mut [Mat3<f64>],
    out: &mut [Vec3<f64>],
) {
    for j in 0..parents.len() {
        match parents[j] {
            None => {
                world_r[j] = local_r[j];
                out[j] = local_t[j];
            }
            Some(p) => {
                let t = mat_vec(&world_r[p], &local_t[j]);
                out[j] = [t[0] + out[p][0], t[1] + out[p][1], t[2] + out[p][2]];
                world_r[j] = mat_mul(&world_r[p], &local_r[j]);
            }
        }
    }
}

/// World positions `(frames, joints, 3)` of a BVH motion (`values`: frames x channels, degrees).
///
/// A joint's local translation is its OFFSET, or, when it has position channels, those channels (they replace
/// the OFFSET, as Blender's importer reads them); its local rotation is the product of its rotation channels in
/// file order.
pub fn bvh_positions(skeleton: &Skeleton, values: ArrayView2<'_, f64>) -> Array3<f64> {
    let n = skeleton.len();
    let starts = skeleton.channel_starts();
    let parents = skeleton.parents();
    let mut out = Array3::zeros((values.nrows(), n, 3));
    let mut local_r = vec![identity(); n];
    let mut local_t = vec![[0.0; 3]; n];
    let mut world_r = vec![identity(); n];
    let mut pos = vec![[0.0; 3]; n];
    for (f, row) in values.rows().into_iter().enumerate() {
        for (j, joint) in skeleton.joints.iter().enumerate() {
            let mut r = identity();
            let mut t = joint.offset;
            let mut has_pos = false;
            for (k, ch) in joint.channels.iter().enumerate() {
                let v = row[starts[j] + k];
                match ch {
                    Channel::Rotation(axis) => r = mat_mul(&r, &axis_rotation(*axis, v.to_radians())),
                    Channel::Position(axis) => {
                        if !has_pos {
                            t = [0.0; 3];
                            has_pos = true;
                        }
                        t[axis.index()] = v;
                    }
                }
            }
            local_r[j] = r;
            local_t[j] = t;
        }
        chain(&parents, &local_r, &local_t, &mut world_r, &mut pos);
        for j in 0..n {
            for c in 0..3 {
                out[[f, j, c]] = pos[j][c];
            }
        }
    }
    out
}

/// World positions `(frames, joints, 3)` of expmap rows, in the benchmark's `fkl` convention: the root at
/// `offset_0 + row[0..3]` (times the skeleton's `position_scale`, which puts it in the offsets' units), and `R_i = Rodrigues(r_i)` used on row vectors (`xyz_i = offset_i R_parent +
/// xyz_parent`, `R_i <- R_i R_parent`). That equals column-vector kinematics with local rotations `R_i^T`, which
/// is what is computed here.
///
/// The published `expmap2rotmat` adds float32's epsilon to the angle, which makes its matrices slightly
/// non-orthogonal (bones change length by ~1e-7 relative); the exact Rodrigues matrix is used here so that bone
/// lengths are kept exactly. Positions differ from the published code's by that ~1e-7 relative.
pub fn expmap_positions(skeleton: &ExpmapSkeleton, values: ArrayView2<'_, f64>) -> Result<Array3<f64>> {
    let offsets = skeleton.offsets_for(values.ncols(), "forward kinematics")?;
    let n = skeleton.len();
    let mut out = Array3::zeros((values.nrows(), n, 3));
    let mut local_r = vec![identity(); n];
    let mut local_t = offsets.to_vec();
    let mut world_r = vec![identity(); n];
    let mut pos = vec![[0.0; 3]; n];
    for (f, row) in values.rows().into_iter().enumerate() {
        for j in 0..n {
            let r = [row[3 + 3 * j], row[4 + 3 * j], row[5 + 3 * j]];
            local_r[j] = transpose(&expmap_to_matrix(r));
        }
        local_t[0] = skeleton.root_position(offsets, &[row[0], row[1], row[2]]);
        chain(&skeleton.parents, &local_r, &local_t, &mut world_r, &mut pos);
        for j in 0..n {
            for c in 0..3 {
                out[[f, j, c]] = pos[j][c];
            }
        }
    }
    Ok(out)
}
