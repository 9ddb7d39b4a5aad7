//! The kinematic tree behind expmap rows: parents and bone offsets, as the benchmark's `fkl` uses them.

use std::sync::OnceLock;

use crate::error::{Error, Result};

/// Joint names of the 38-joint CMU benchmark skeleton. The file gives only parents and offsets; these names are
/// the CMU ASF bone names, matched to the tree by its branching and the offsets' directions (`*_end` are the
/// zero-rotation leaf joints).
const CMU_NAMES: [&str; 38] = [
    "root",
    "lhipjoint",
    "lfemur",
    "ltibia",
    "lfoot",
    "ltoes",
    "ltoes_end",
    "rhipjoint",
    "rfemur",
    "rtibia",
    "rfoot",
    "rtoes",
    "rtoes_end",
    "lowerback",
    "upperback",
    "thorax",
    "lowerneck",
    "upperneck",
    "head",
    "head_end",
    "lclavicle",
    "lhumerus",
    "lradius",
    "lwrist",
    "lhand",
    "lfingers",
    "lfingers_end",
    "lthumb",
    "lthumb_end",
    "rclavicle",
    "rhumerus",
    "rradius",
    "rwrist",
    "rhand",
    "rfingers",
    "rfingers_end",
    "rthumb",
    "rthumb_end",
];

/// A skeleton for expmap rows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExpmapSkeleton {
    /// A short name (`cmu`, or `expmap-N` for an unknown N-joint layout).
    pub name: String,
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Parent of each joint (`None` for the root, joint 0, and for every joint of an unknown tree).
    pub parents: Vec<Option<usize>>,
    /// Bone offsets (millimetres for CMU), when known; forward kinematics needs them.
    pub offsets: Option<Vec<[f64; 3]>>,
    /// The offsets' units per unit of a row's root position. The CMU offsets are the published bone vectors
    /// times 70 while the rows' root positions are in the published units, so world positions (forward
    /// kinematics, BVH) multiply the root's by 70; without it a walk covers 1/70 of its ground and planted
    /// feet slide at walking speed. 1 for other layouts.
    pub position_scale: f64,
    /// Joints whose rotation is exactly constant in the whole data set.
    pub constant_joints: Vec<usize>,
}

#[derive(serde::Deserialize)]
struct SkeletonFile {
    joints: usize,
    parents: Vec<i64>,
    offsets: Vec<[f64; 3]>,
    position_scale: f64,
    joints_constant_in_data: Vec<usize>,
}

impl ExpmapSkeleton {
    /// The 38-joint CMU motion-prediction skeleton (117 values per row).
    pub fn cmu() -> &'static ExpmapSkeleton {
        static CMU: OnceLock<ExpmapSkeleton> = OnceLock::new();
        CMU.get_or_init(|| {
            let f: SkeletonFile = serde_json::from_str(include_str!("cmu_skeleton.json"))
                .expect("the embedded CMU skeleton parses");
            assert_eq!(f.joints, CMU_NAMES.len());
            ExpmapSkeleton {
                name: "cmu".into(),
                joint_names: CMU_NAMES.iter().map(|s| (*s).to_string()).collect(),
                parents: f.parents.iter().map(|&p| usize::try_from(p).ok()).collect(),
                offsets: Some(f.offsets),
                position_scale: f.position_scale,
                constant_joints: f.joints_constant_in_data,
            }
        })
    }

    /// The skeleton for rows of `width` values: CMU for 117; otherwise a layout whose tree is unknown (every
    /// parent `None`, no offsets): Human3.6M rows (99 values) can be read, decomposed and converted between
    /// rotation forms, but not put through forward kinematics or written as BVH.
    pub fn for_width(width: usize) -> Result<ExpmapSkeleton> {
        if width == 117 {
            return Ok(Self::cmu().clone());
        }
        if width < 6 || !(width - 3).is_multiple_of(3) {
            return Err(Error::usage(format!("{width} values per row is not 3 + 3 * joints")));
        }
        let joints = (width - 3) / 3;
        Ok(ExpmapSkeleton {
            name: format!("expmap-{joints}"),
            joint_names: (0..joints).map(|j| format!("joint{j}")).collect(),
            parents: vec![None; joints],
            offsets: None,
            position_scale: 1.0,
            constant_joints: Vec::new(),
        })
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.parents.len()
    }

    /// True when there are no joints.
    pub fn is_empty(&self) -> bool {
        self.parents.is_empty()
    }

    /// Values per row: 3 + 3 * joints.
    pub fn width(&self) -> usize {
        3 + 3 * self.len()
    }

    /// The root joint's world position in a row (`offset_0 + position_scale * row[0..3]`), in the offsets'
    /// units.
    pub fn root_position(&self, offsets: &[[f64; 3]], row: &[f64]) -> [f64; 3] {
        [0, 1, 2].map(|c| offsets[0][c] + self.position_scale * row[c])
    }

    /// The bone offsets, checking that rows of `width` values belong to this skeleton; `purpose` says what
    /// needs them, for the error ("forward kinematics", "BVH").
    pub fn offsets_for(&self, width: usize, purpose: &str) -> Result<&[[f64; 3]]> {
        let offsets = self.offsets.as_deref().ok_or_else(|| {
            Error::usage(format!("the {} layout has no bone offsets: {purpose} is not possible", self.name))
        })?;
        if width != self.width() {
            return Err(Error::usage(format!(
                "rows have {width} values, the {} skeleton needs {}",
                self.name,
                self.width()
            )));
        }
        Ok(offsets)
    }
}
