//! `motion_stats.json` (`mosyn sample`): how the samples move against the test windows of their length, in
//! model space and as a viewer sees their bodies (and the same movement statistics of the joints' positions), for
//! both the means and the draws.

use mosyn_eval::body::{BodyScale, BodyStats};
use mosyn_train::MotionStats;

/// Which frames of a model's Gaussians: their means or ancestral draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    /// The mean of every frame's Gaussian.
    Means,
    /// The frames drawn (for the VRNN and STORN, what they fed back).
    Draws,
}

/// What `mosyn sample` writes (and, as `tail`, the same of the samples' last frames).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionRecord {
    /// The frames written: the means, or the draws with `--noise`.
    pub samples: MotionStats,
    /// The means' (`None` in files from before both kinds were recorded, whose `samples` are the means).
    #[serde(default)]
    pub means: Option<MotionStats>,
    /// The draws'.
    #[serde(default)]
    pub draws: Option<MotionStats>,
    /// The reference windows' (`None` when there are none of that length).
    pub reference: Option<MotionStats>,
    /// Whether the frames written are the draws.
    #[serde(default)]
    pub noise: bool,
    /// What a viewer sees (`None` for a layout without a head and feet).
    #[serde(default)]
    pub body: Option<BodyRecord>,
    /// The same of every sample's last [`MotionRecord::frames`] frames (`--tail`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tail: Option<Box<MotionRecord>>,
    /// Frames measured, in a `tail`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
    /// The carry limit the samples were drawn with (`None`: as learned).
    #[serde(default)]
    pub carry_limit: Option<f64>,
    /// Whether a banded recurrent model generated with its texture bands at their means
    /// ([`mosyn_elbo::ElboCtx::texture_means`]; false in files written before the choice, whose textures were
    /// drawn; written only when set).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub texture_means: bool,
    /// The frames a recurrent model drew and dropped before each sample (`mosyn sample --burn-in`; 0 in files
    /// written before the choice, whose samples start at the first frame drawn; written only when set).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub burn_in: usize,
    /// The frame of every test take the reference windows start at: after the rest pose all takes share
    /// (`Dataset::rest_frames`; 1 for the CMU subset). `None` in files from before the choice, whose windows
    /// start at frame 0 (the CMU files' calibration pose in about half of the 128-frame windows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_from: Option<usize>,
    /// Where the latents were drawn from: `None` for the model's prior, `aggregate` for a Gaussian fitted to
    /// the training windows' encodings (`mosyn sample --latents aggregate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latents: Option<String>,
}

impl MotionRecord {
    /// The statistics of one kind of frames.
    pub fn of(&self, kind: MotionKind) -> Option<&MotionStats> {
        match kind {
            MotionKind::Means => self.means.as_ref().or(Some(&self.samples)),
            MotionKind::Draws => self.draws.as_ref(),
        }
    }
}

/// The bodies of the samples and of the reference windows, from forward kinematics.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyRecord {
    /// The floor, height and joint bends the statistics are measured against.
    pub scale: BodyScale,
    /// The data's vertical.
    pub up: String,
    /// The frames written.
    pub samples: Option<BodyStats>,
    /// The means'.
    #[serde(default)]
    pub means: Option<BodyStats>,
    /// The draws'.
    #[serde(default)]
    pub draws: Option<BodyStats>,
    /// The reference windows'.
    pub reference: BodyStats,
    /// The run's training windows' of the same length: the takes it was trained on, after any cut at root jumps
    /// and with their mirror images if it trained on them (`None` in files written before it, or when the
    /// reference windows are the training windows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<BodyStats>,
    /// Speed, variance and band energies of the joints' positions relative to the root (`None` in files
    /// written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<JointMotion>,
}

/// [`MotionStats`] of the joints' root-relative positions in body heights
/// ([`mosyn_eval::body::BodyJoints::root_relative`]) instead of the normalised model space: each joint counts by
/// how far it moves, as a viewer sees it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointMotion {
    /// The means'.
    pub means: MotionStats,
    /// The draws'.
    pub draws: MotionStats,
    /// The reference windows'.
    pub reference: MotionStats,
    /// The run's training windows' ([`BodyRecord::training`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<MotionStats>,
}

impl JointMotion {
    /// The statistics of one kind of frames.
    pub fn of(&self, kind: MotionKind) -> &MotionStats {
        match kind {
            MotionKind::Means => &self.means,
            MotionKind::Draws => &self.draws,
        }
    }
}

impl BodyRecord {
    /// The statistics of one kind of frames.
    pub fn of(&self, kind: MotionKind) -> Option<&BodyStats> {
        match kind {
            MotionKind::Means => self.means.as_ref().or(self.samples.as_ref()),
            MotionKind::Draws => self.draws.as_ref(),
        }
    }
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}
