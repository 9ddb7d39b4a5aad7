//! Expmap rows as BVH: the benchmark skeleton becomes a BVH hierarchy that an animation tool can open.

use ndarray::{Array2, ArrayView2};

use crate::bvh::{Bvh, Motion};
use crate::continuity::unwrap_euler;
use crate::error::{Error, Result};
use crate::expmap_skeleton::ExpmapSkeleton;
use crate::rotation::{Axis, EulerOrder, expmap_to_matrix, matrix_to_euler, transpose};
use crate::skeleton::{Channel, Joint, Skeleton};

/// The BVH rotation order used for converted expmap skeletons (the CMU BVH files' order).
pub const EXPMAP_BVH_ORDER: EulerOrder = EulerOrder::Zyx;

/// Converts expmap rows (`values`: frames x (3 + 3 joints)) to BVH with the same world joint positions.
///
/// The root gets 6 channels (positions `offset_0 + row[0..3]` in the offsets' units, [`ExpmapSkeleton::root_position`], then `Zrotation Yrotation Xrotation`), every
/// other joint 3 rotation channels. A leaf joint that is its parent's only child and whose rotation is constant
/// in the data (the `*_end` joints of CMU) becomes that parent's `End Site`: its rotation moves nothing. Local
/// rotations are `Rodrigues(r)^T` (see [`crate::fk::expmap_positions`]), as Euler angles in
/// degrees made continuous over time.
pub fn expmap_to_bvh(skel: &ExpmapSkeleton, values: ArrayView2<'_, f64>, fps: f64) -> Result<Bvh> {
    let offsets = skel.offsets_for(values.ncols(), "writing BVH")?;
    let n = skel.len();
    let mut child_count = vec![0usize; n];
    for p in skel.parents.iter().flatten() {
        child_count[*p] += 1;
    }
    let is_end = |j: usize| {
        skel.parents[j].is_some_and(|p| child_count[p] == 1)
            && child_count[j] == 0
            && skel.constant_joints.contains(&j)
    };
    // Map expmap joints to BVH joints.
    let mut bvh_index = vec![None; n];
    let mut joints: Vec<Joint> = Vec::new();
    let rot_channels = EXPMAP_BVH_ORDER.axes().map(Channel::Rotation).to_vec();
    for j in 0..n {
        if is_end(j) {
            let p = skel.parents[j].and_then(|p| bvh_index[p]).expect("parents come first");
            let parent: &mut Joint = &mut joints[p];
            parent.end_site = Some(offsets[j]);
            continue;
        }
        let parent = match skel.parents[j] {
            Some(p) => Some(bvh_index[p].ok_or_else(|| Error::usage("an End Site cannot have children"))?),
            None => None,
        };
        let mut channels = Vec::new();
        if parent.is_none() {
            channels.extend([Axis::X, Axis::Y, Axis::Z].map(Channel::Position));
        }
        channels.extend(rot_channels.iter().copied());
        bvh_index[j] = Some(joints.len());
        joints.push(Joint {
            name: skel.joint_names[j].clone(),
            parent,
            offset: offsets[j],
            channels,
            end_site: None,
        });
    }
    let kept: Vec<usize> = (0..n).filter(|&j| bvh_index[j].is_some()).collect();
    let frames = values.nrows();
    let mut eulers = vec![vec![[0.0f64; 3]; frames]; n];
    for (f, row) in values.rows().into_iter().enumerate() {
        for &j in &kept {
            let local = transpose(&expmap_to_matrix([row[3 + 3 * j], row[4 + 3 * j], row[5 + 3 * j]]));
            eulers[j][f] = matrix_to_euler(EXPMAP_BVH_ORDER, &local);
        }
    }
    for &j in &kept {
        unwrap_euler(&mut eulers[j]);
    }
    let skeleton = Skeleton { joints };
    let mut out = Array2::zeros((frames, skeleton.channel_count()));
    for f in 0..frames {
        let mut c = 0;
        for &j in &kept {
            if skel.parents[j].is_none() {
                let row = values.row(f);
                for v in skel.root_position(offsets, &[row[0], row[1], row[2]]) {
                    out[[f, c]] = v;
                    c += 1;
                }
            }
            for angle in eulers[j][f] {
                out[[f, c]] = angle.to_degrees();
                c += 1;
            }
        }
    }
    Ok(Bvh { skeleton, motion: Motion { frame_time: 1.0 / fps, values: out } })
}
