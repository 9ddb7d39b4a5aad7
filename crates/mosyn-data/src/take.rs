//! A take: one recorded motion with its name, labels, frame rate, layout (what the columns mean) and values.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use ndarray::{Array2, Array3, ArrayView2, s};

use crate::bvh::{Bvh, Motion, read_bvh};
use crate::error::{Error, Result};
use crate::expmap_skeleton::ExpmapSkeleton;
use crate::expmap_text::read_expmap_text;
use crate::fk::{bvh_positions, expmap_positions};
use crate::manifest::Manifest;
use crate::npy::read_matrix;
use crate::skeleton::Skeleton;

/// What the columns of a take's values mean.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// BVH channels in file order and units (degrees).
    Bvh(Arc<Skeleton>),
    /// 3 root positions, then 3 exponential-map values per joint (radians).
    Expmap(Arc<ExpmapSkeleton>),
    /// Plain columns without a skeleton (a `.npy` matrix).
    Plain {
        /// Number of columns.
        dims: usize,
    },
}

impl Layout {
    /// Columns per frame.
    pub fn width(&self) -> usize {
        match self {
            Layout::Bvh(s) => s.channel_count(),
            Layout::Expmap(s) => s.width(),
            Layout::Plain { dims } => *dims,
        }
    }

    /// A name for each column.
    pub fn column_names(&self) -> Vec<String> {
        match self {
            Layout::Bvh(s) => s.channel_names(),
            Layout::Expmap(s) => {
                let mut names: Vec<String> =
                    ["x", "y", "z"].iter().map(|a| format!("root.position_{a}")).collect();
                for j in &s.joint_names {
                    names.extend(["x", "y", "z"].iter().map(|a| format!("{j}.expmap_{a}")));
                }
                names
            }
            Layout::Plain { dims } => (0..*dims).map(|d| format!("dim{d}")).collect(),
        }
    }

    /// The joint names of a skeleton layout (none for a plain matrix).
    pub fn joint_names(&self) -> Vec<String> {
        match self {
            Layout::Bvh(s) => s.joints.iter().map(|j| j.name.clone()).collect(),
            Layout::Expmap(s) => s.joint_names.clone(),
            Layout::Plain { .. } => Vec::new(),
        }
    }

    /// The parent of each joint (`None` for a root), or `None` for a plain matrix.
    pub fn parents(&self) -> Option<Vec<Option<usize>>> {
        match self {
            Layout::Bvh(s) => Some(s.parents()),
            Layout::Expmap(s) => Some(s.parents.clone()),
            Layout::Plain { .. } => None,
        }
    }

    /// World joint positions `(frames, joints, 3)` of stored `values` (forward kinematics, in the skeleton's
    /// offset units); an error for a plain matrix.
    pub fn positions(&self, values: ArrayView2<'_, f64>) -> Result<Array3<f64>> {
        match self {
            Layout::Bvh(s) => Ok(bvh_positions(s, values)),
            Layout::Expmap(s) => expmap_positions(s, values),
            Layout::Plain { .. } => Err(Error::usage("a plain matrix has no skeleton")),
        }
    }

    /// How many of the skeleton's position units one stored root-position unit is: the expmap skeleton's
    /// `position_scale`, 1 for BVH (its position channels are in the offsets' units) and plain matrices.
    pub fn position_scale(&self) -> f64 {
        match self {
            Layout::Expmap(s) => s.position_scale,
            _ => 1.0,
        }
    }

    /// True when takes in `self` and `other` can share one model: the same columns with the same meaning (for
    /// BVH: the same joints, parents, channels and End Sites). Offsets may differ — performers differ in bone
    /// length, and a model sees only channel values; results are written with one take's skeleton.
    pub fn same_structure(&self, other: &Layout) -> bool {
        match (self, other) {
            (Layout::Bvh(a), Layout::Bvh(b)) => {
                a.len() == b.len()
                    && a.joints.iter().zip(&b.joints).all(|(x, y)| {
                        x.name == y.name
                            && x.parent == y.parent
                            && x.channels == y.channels
                            && x.end_site.is_some() == y.end_site.is_some()
                    })
            }
            (a, b) => a == b,
        }
    }

    /// A short description: `bvh (31 joints)`, `expmap cmu (38 joints)`, `plain`.
    pub fn describe(&self) -> String {
        match self {
            Layout::Bvh(s) => format!("bvh ({} joints, {} channels)", s.len(), s.channel_count()),
            Layout::Expmap(s) => {
                format!("expmap {} ({} joints, {} values per row)", s.name, s.len(), s.width())
            }
            Layout::Plain { dims } => format!("plain matrix ({dims} columns)"),
        }
    }
}

/// One recorded motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Take {
    /// A name unique within its collection (the file stem, or `action/stem`).
    pub name: String,
    /// Labels such as `action`, `content`, `style`.
    pub labels: BTreeMap<String, String>,
    /// Frames per second.
    pub fps: f64,
    /// What the columns mean.
    pub layout: Layout,
    /// frames x columns, in the layout's units.
    pub values: Array2<f64>,
}

/// The frame rate of expmap files when no manifest says otherwise: the CMU benchmark subset is captured at
/// 120 frames/s (the benchmark keeps every second frame), Human3.6M at 50.
fn default_expmap_fps(width: usize) -> f64 {
    if width == 117 { 120.0 } else { 50.0 }
}

fn file_stem(path: &Path) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    name.rsplit_once('.').map_or(name, |(stem, _)| stem).to_string()
}

impl Take {
    /// A take from a parsed BVH file.
    pub fn from_bvh(name: impl Into<String>, bvh: Bvh) -> Take {
        Take {
            name: name.into(),
            labels: BTreeMap::new(),
            fps: bvh.motion.fps(),
            layout: Layout::Bvh(Arc::new(bvh.skeleton)),
            values: bvh.motion.values,
        }
    }

    /// Reads one file by its extension: `.bvh`; `.txt` / `.txt.gz` expmap rows (frame rate from a
    /// `manifest.json` in the file's folder or up to three folders above, else 120 for 117-value CMU rows and 50
    /// for others); `.npy` (frames x dims, float64 or float32, frame rate 1 unless `fps` is given).
    pub fn read(path: &Path, fps: Option<f64>) -> Result<Take> {
        let name = path.to_string_lossy().to_ascii_lowercase();
        let stem = file_stem(path);
        let mut take = if name.ends_with(".bvh") || name.ends_with(".bvh.gz") {
            Take::from_bvh(stem, read_bvh(path)?)
        } else if name.ends_with(".txt") || name.ends_with(".txt.gz") {
            let values = read_expmap_text(path)?;
            let skel =
                ExpmapSkeleton::for_width(values.ncols()).map_err(|e| Error::invalid(path, e.to_string()))?;
            let fps = Manifest::find_for(path)?.map_or_else(|| default_expmap_fps(values.ncols()), |m| m.fps);
            Take { name: stem, labels: BTreeMap::new(), fps, layout: Layout::Expmap(Arc::new(skel)), values }
        } else if name.ends_with(".npy") {
            let values = read_matrix(path)?;
            let dims = values.ncols();
            Take { name: stem, labels: BTreeMap::new(), fps: 1.0, layout: Layout::Plain { dims }, values }
        } else {
            return Err(Error::invalid(path, "unknown file type: expected .bvh, .txt, .txt.gz or .npy"));
        };
        if let Some(fps) = fps {
            take.fps = fps;
        }
        if take.values.nrows() == 0 {
            return Err(Error::invalid(path, "the motion has no frames"));
        }
        Ok(take)
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.values.nrows()
    }

    /// Every `n`-th frame starting with frame 0 (what the benchmark does with `n = 2`); the frame rate drops by `n`.
    pub fn downsample(&self, n: usize) -> Result<Take> {
        if n == 0 {
            return Err(Error::usage("downsample factor must be at least 1"));
        }
        let step = isize::try_from(n).map_err(|_| Error::usage("downsample factor too large"))?;
        Ok(Take {
            values: self.values.slice(s![..;step, ..]).to_owned(),
            fps: self.fps / n as f64,
            ..self.clone()
        })
    }

    /// World joint positions `(frames, joints, 3)` by forward kinematics.
    pub fn positions(&self) -> Result<Array3<f64>> {
        match &self.layout {
            Layout::Plain { .. } => {
                Err(Error::usage(format!("{}: a plain matrix has no skeleton", self.name)))
            }
            l => l.positions(self.values.view()),
        }
    }

    /// This take as a BVH file: BVH layouts as they are, expmap layouts through [`crate::expmap_to_bvh`].
    pub fn to_bvh(&self) -> Result<Bvh> {
        match &self.layout {
            Layout::Bvh(s) => Ok(Bvh {
                skeleton: (**s).clone(),
                motion: Motion { frame_time: 1.0 / self.fps, values: self.values.clone() },
            }),
            Layout::Expmap(s) => crate::expmap_to_bvh(s, self.values.view(), self.fps),
            Layout::Plain { .. } => {
                Err(Error::usage(format!("{}: a plain matrix has no skeleton for BVH", self.name)))
            }
        }
    }
}
