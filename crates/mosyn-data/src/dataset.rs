//! Datasets for training: a collection turned into model-space takes (downsampled, in a representation,
//! constant columns dropped, normalised on training takes only) with train / validation / test split by take,
//! and fixed-length windows over them.

use std::collections::BTreeMap;

use ndarray::{Array2, ArrayView2, s};

use crate::collection::{Collection, split_by_take};
use crate::error::{Error, Result};
use crate::features::FeatureSpace;
use crate::hinge::{HingeAngles, Hinges};
use crate::mirror::Mirror;
use crate::repr::{Representation, decode, encode, feature_names};
use crate::rest_pose::shared_rest_frames;
use crate::root::{Anchor, Floor, Heading, RootFrame};
use crate::take::{Layout, Take};

/// How a collection becomes a dataset.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DatasetConfig {
    /// Keep every n-th frame (1: all).
    pub downsample: usize,
    /// Rotation representation.
    pub representation: Representation,
    /// How the root is presented: [`RootFrame::Ground`] by default (the lowest point's height and the tilt
    /// absolute, turning and horizontal steps per frame); configurations written before it had the choice read
    /// as [`RootFrame::World`], the stored root they were trained on.
    #[serde(default = "world_root")]
    pub root: RootFrame,
    /// Where a heading-frame root's floor is: [`Floor::Level`] by default (every converted window, context or
    /// take stands at height 0: the takes of one set were captured at different floor heights), ignored by the
    /// world root, which is always as stored. Configurations written before the choice read as
    /// [`Floor::Stored`], as they were trained; a stored floor is not written, so that they write back as
    /// they were.
    #[serde(default = "stored_floor", skip_serializing_if = "is_stored")]
    pub floor: Floor,
    /// Window length in frames.
    pub window: usize,
    /// Frames between window starts.
    pub stride: usize,
    /// Normalise every modelled dimension to zero mean and unit variance (training statistics).
    pub normalize: bool,
    /// A column whose range on the training takes is at most this is dropped (and put back on output). 1e-5 by
    /// default: the CMU expmap rows of 1-DOF joints carry conversion noise of ~1e-7 rad (ranges 2-4e-6) in the
    /// axes they do not turn about, which normalising would make a white-noise dimension to be modelled.
    pub constant_tolerance: f64,
    /// Fraction of training takes held out for validation (by whole take).
    pub valid_fraction: f64,
    /// Fraction of takes held out for testing when the collection has no test split.
    pub test_fraction: f64,
    /// Seed of the take-level splits.
    pub split_seed: u64,
    /// Frames dropped from the start of every take (before downsampling), e.g. 1 for the rest pose the CMU
    /// benchmark files begin with (frame 0 differs from frame 1 by 1.4 rad in the median file). 0 by default.
    #[serde(default)]
    pub skip_frames: usize,
    /// Convert every window to the representation on its own, from its own first frame, as the benchmark and
    /// `mosyn predict` convert the contexts they are given (true by default). Unwrapped angles (Euler angles,
    /// continuous expmaps and quaternion signs) then start every window in their principal range, instead of
    /// carrying the turns a whole take accumulates: a joint near gimbal lock spins its first and third Euler
    /// angles by whole turns (the CMU training take `directing_traffic_1` carries the right upper arm to -20
    /// rad), which no test window, context or sample start ever has, and which widens that channel's training
    /// statistics three-fold. The normalisation is fitted on the training windows so converted.
    /// Configurations written before the choice read as `false` (whole takes), as they were trained.
    #[serde(default)]
    pub encode_windows: bool,
    /// Train on every training take and its mirror image ([`Mirror`]: left and right exchanged across the
    /// skeleton's sagittal plane), twice the training windows; validation and test takes are not mirrored.
    /// Everything fitted to the training takes (the root's heading frame, the hinge axes, the normalisation) is
    /// fitted on the recorded takes alone, so the model space, and so the likelihoods, are those of the same
    /// configuration without mirroring. Needs a skeleton whose halves mirror each other at rest (the CMU set,
    /// CMU BVH files). Off by default and for configurations written before it; written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirror: bool,
    /// Cut every training take where its body root turns faster than this many degrees a second from one frame
    /// to the next (after downsampling), and drop a frame between two such jumps: a recording glitch, not motion
    /// (the CMU training takes flip their root by 80-156 degrees within one frame in places, where the root
    /// turns by 9 degrees a frame at the 99th percentile). No training window spans a cut. Validation and test
    /// takes, and everything fitted to the training takes (the heading frame, the normalisation, the hinge
    /// axes), are as recorded, so the model space and the test windows are those of the same configuration
    /// without the cut. `None` (the default, and configurations written before the choice): training takes as
    /// recorded; written only when set (docs/data.md has what it changes in the quick experiment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut_root_jumps: Option<f64>,
    /// Compand the heading-frame root's horizontal steps ([`crate::root::Heading::compand_steps`]): another
    /// model space (likelihoods are not comparable with those of the plain steps). Off by default and for
    /// configurations written before the choice; written only when on; ignored by the world root.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub compand_steps: bool,
    /// Model every hinge joint of an expmap layout ([`Dataset::hinges`]: the CMU knees, elbows, wrists, fingers
    /// and toes) by its one angle about its axis instead of the representation's three or four columns
    /// ([`HingeAngles`]): a joint that can only bend about one axis then cannot be drawn turning about another,
    /// nor trembling between the axes. Another model space (likelihoods are not comparable with those of the
    /// same representation without it). Ignored for layouts without hinges; off for configurations written
    /// before the choice; written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hinge_angles: bool,
}

/// A limit for [`DatasetConfig::cut_root_jumps`]: 1000 degrees a second, 33 a frame at 30 frames/s (the CMU
/// takes turn their root by 9 degrees a frame at the 99th percentile; their glitches flip it by 80-156).
pub const ROOT_JUMP_DEGREES_PER_SECOND: f64 = 1000.0;

fn world_root() -> RootFrame {
    RootFrame::World
}

fn stored_floor() -> Floor {
    Floor::Stored
}

fn is_stored(f: &Floor) -> bool {
    *f == Floor::Stored
}

impl Default for DatasetConfig {
    fn default() -> Self {
        DatasetConfig {
            downsample: 1,
            representation: Representation::Euler,
            root: RootFrame::Ground,
            floor: Floor::Level,
            window: 64,
            stride: 16,
            normalize: true,
            constant_tolerance: 1e-5,
            valid_fraction: 0.1,
            test_fraction: 0.2,
            split_seed: 0,
            skip_frames: 0,
            encode_windows: true,
            mirror: false,
            cut_root_jumps: None,
            compand_steps: false,
            hinge_angles: false,
        }
    }
}

impl DatasetConfig {
    /// Checks the values before any data is touched.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(Error::usage(format!("dataset config: {m}")));
        if self.downsample == 0 {
            return bad("downsample must be at least 1");
        }
        if self.window == 0 || self.stride == 0 {
            return bad("window and stride must be at least 1");
        }
        if !(0.0..1.0).contains(&self.valid_fraction) || !(0.0..1.0).contains(&self.test_fraction) {
            return bad("valid_fraction and test_fraction must be in [0, 1)");
        }
        if self.constant_tolerance.is_nan() || self.constant_tolerance < 0.0 {
            return bad("constant_tolerance must be >= 0");
        }
        if self.cut_root_jumps.is_some_and(|r| !(r.is_finite() && r > 0.0)) {
            return bad("cut_root_jumps must be a positive number of degrees a second");
        }
        Ok(())
    }
}

/// `takes` cut where the body root turns faster than `rate` degrees a second between two frames
/// ([`DatasetConfig::cut_root_jumps`]): each piece of two frames or more is a take named `<name>@<first frame>`
/// (the first piece keeps the name).
fn cut_at_root_jumps(takes: Vec<Take>, rate: f64) -> Result<Vec<Take>> {
    let mut out = Vec::new();
    for t in takes {
        let limit = rate.to_radians() / t.fps;
        let angles = crate::root::root_turn_angles(&t)?;
        if angles.iter().all(|&a| a <= limit) {
            out.push(t);
            continue;
        }
        let mut start = 0;
        for end in (1..=angles.len()).filter(|&i| angles[i - 1] > limit).chain([t.values.nrows()]) {
            if end - start >= 2 {
                let name = if start == 0 { t.name.clone() } else { format!("{}@{start}", t.name) };
                out.push(Take { name, values: t.values.slice(s![start..end, ..]).to_owned(), ..t.clone() });
            }
            start = end;
        }
    }
    Ok(out)
}

/// A take in model space.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelTake {
    /// The take's name.
    pub name: String,
    /// Its labels.
    pub labels: BTreeMap<String, String>,
    /// Frames per second after downsampling.
    pub fps: f64,
    /// frames x model dimensions (the whole take converted at once).
    pub x: Array2<f64>,
    /// The take's stored values after downsampling (frames x stored columns), which windows are converted
    /// from when [`DatasetConfig::encode_windows`] is set.
    pub values: Array2<f64>,
    /// A recorded take's mirror image ([`DatasetConfig::mirror`]), not a recording: statistics of the
    /// training data (a baseline, the bends a body made) leave it out.
    pub mirrored: bool,
}

/// Which part of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// Training takes.
    Train,
    /// Validation takes (held out of training by take).
    Valid,
    /// Test takes.
    Test,
}

/// A window: `window` frames of take `take` from frame `start`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowRef {
    /// Index of the take in its split.
    pub take: usize,
    /// First frame.
    pub start: usize,
}

/// A dataset ready for training.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// How it was made.
    pub config: DatasetConfig,
    /// The stored layout of every take (for writing results back as files).
    pub layout: Layout,
    /// The fitted feature space.
    pub space: FeatureSpace,
    /// The hinge joints of an expmap layout, found on the training takes (none for other layouts):
    /// [`Self::to_skeleton_take`] keeps their rotations to their axis.
    pub hinges: Hinges,
    /// The model space's hinge angles ([`DatasetConfig::hinge_angles`]), `None` when the representation's
    /// columns are modelled as they are.
    pub hinge_angles: Option<HingeAngles>,
    /// The root in its heading frame (with the vertical found on the training takes), or `None` for the
    /// stored root ([`RootFrame::World`]).
    pub heading: Option<Heading>,
    /// Training takes.
    pub train: Vec<ModelTake>,
    /// Validation takes.
    pub valid: Vec<ModelTake>,
    /// Test takes.
    pub test: Vec<ModelTake>,
    /// Frames at the start of every take that are a rest pose shared by all of them (after
    /// [`DatasetConfig::skip_frames`]): 1 for the CMU subset, whose files all begin with one calibration pose,
    /// 0 when the takes start in motion ([`crate::rest_pose::shared_rest_frames`]). Training and the likelihoods
    /// see these frames as recorded; statistics of how the data moves start after them.
    pub rest_frames: usize,
}

impl Dataset {
    /// Builds a dataset. The split is by whole take: the collection's test split if it has one (else
    /// `test_fraction` of its takes), and `valid_fraction` of the remaining training takes.
    ///
    /// ```
    /// use mosyn_data::{Dataset, DatasetConfig, Split, load_collection};
    ///
    /// let Some(root) = mosyn_data::paths::embedded_cmu() else { return Ok(()) }; // no fixtures: nothing to read
    /// let config = DatasetConfig { downsample: 2, window: 32, stride: 8, ..DatasetConfig::default() };
    /// let data = Dataset::build(load_collection(&root)?, config)?;
    /// let w = data.windows(Split::Train);
    /// let x = data.window(Split::Train, w[0])?; // 32 frames x the model's dimensions, normalised
    /// assert_eq!(x.dim(), (32, data.space.dims()));
    /// // Back to a take in the stored layout: a window decodes from the origin, standing on the level floor.
    /// let take = data.to_take("window", 30.0, x.view())?;
    /// assert_eq!(take.frames(), 32);
    /// // A stored take comes back where it was, through its anchor.
    /// let original = &load_collection(&root)?.test[0];
    /// let back = data.to_take_from("back", 30.0, data.prepare(original)?.view(), &data.anchor(original)?.unwrap())?;
    /// let stored = original.downsample(2)?;
    /// let moved = (&back.positions()? - &stored.positions()?).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    /// assert!(moved < 1e-6, "{moved}");
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn build(collection: Collection, config: DatasetConfig) -> Result<Dataset> {
        config.validate()?;
        let Collection { train, test, root } = collection;
        let layout = train
            .first()
            .or(test.first())
            .map(|t| t.layout.clone())
            .ok_or_else(|| Error::invalid(&root, "no takes"))?;
        let (train, test) = if test.is_empty() {
            split_by_take(train, config.test_fraction, config.split_seed)
        } else {
            (train, test)
        };
        let (train, valid) = split_by_take(train, config.valid_fraction, config.split_seed.wrapping_add(1));
        if train.is_empty() {
            return Err(Error::invalid(&root, "no training takes"));
        }
        let repr = config.representation;
        let cut = |takes: Vec<Take>| -> Result<Vec<Take>> {
            takes
                .into_iter()
                .map(|t| {
                    let skip = config.skip_frames.min(t.values.nrows());
                    Take { values: t.values.slice(s![skip.., ..]).to_owned(), ..t }
                        .downsample(config.downsample)
                })
                .collect()
        };
        let (mut train, valid, test) = (cut(train)?, cut(valid)?, cut(test)?);
        let rest_frames = shared_rest_frames(&train.iter().chain(&valid).chain(&test).collect::<Vec<_>>())?;
        // What is fitted to the training takes (the heading frame, the normalisation, the hinge axes) is fitted
        // on the takes as recorded; the takes cut where the root jumps are only what training windows come from.
        let uncut = match config.cut_root_jumps {
            Some(rate) => {
                let pieces = cut_at_root_jumps(train.clone(), rate)?;
                Some(std::mem::replace(&mut train, pieces))
            }
            None => None,
        };
        let heading = match config.root.reference() {
            None => None,
            Some(h) => Some(
                Heading::fit(&layout, &uncut.as_ref().unwrap_or(&train).iter().collect::<Vec<_>>(), h)?
                    .levelled(config.floor == Floor::Level)
                    .companded(config.compand_steps),
            ),
        };
        let recorded = train.len();
        let hinges = match layout {
            Layout::Expmap(_) => Hinges::fit(
                &uncut.as_ref().unwrap_or(&train).iter().map(|t| t.values.view()).collect::<Vec<_>>(),
            ),
            _ => Hinges::default(),
        };
        let full_names = match &heading {
            Some(h) => h.feature_names(&layout, repr)?,
            None => feature_names(&layout, repr)?,
        };
        let hinge_angles = config
            .hinge_angles
            .then(|| HingeAngles::new(&hinges, &layout, &full_names, repr))
            .filter(|h| !h.is_empty());
        let names = hinge_angles.as_ref().map_or(full_names, HingeAngles::names);
        let ha = hinge_angles.as_ref();
        if config.mirror {
            let mirror = Mirror::of(&layout).map_err(|e| Error::invalid(&root, e.to_string()))?;
            let mirrored = train.iter().map(|t| mirror.take(t)).collect::<Result<Vec<_>>>()?;
            train.extend(mirrored);
        }
        let prepare = |takes: Vec<Take>| -> Result<Vec<(Take, Array2<f64>)>> {
            takes
                .into_iter()
                .map(|t| {
                    let f = features(heading.as_ref(), ha, &t.layout, t.values.view(), repr)?;
                    Ok((t, f))
                })
                .collect()
        };
        let (train, valid, test) = (prepare(train)?, prepare(valid)?, prepare(test)?);
        let recorded_train: Vec<&Take> = match &uncut {
            Some(takes) => takes.iter().collect(),
            None => train[..recorded].iter().map(|(t, _)| t).collect(),
        };
        // The statistics of what the model is given: every training window converted on its own, or the
        // whole takes (also when no training take is as long as a window).
        let own: Vec<Array2<f64>> = if config.encode_windows {
            let mut out = Vec::new();
            for t in &recorded_train {
                for start in starts(t.values.nrows(), config.window, config.stride) {
                    let v = t.values.slice(s![start..start + config.window, ..]);
                    out.push(features(heading.as_ref(), ha, &t.layout, v, repr)?);
                }
            }
            out
        } else {
            Vec::new()
        };
        let whole: Vec<Array2<f64>> = if own.is_empty() {
            let f = |t: &&Take| features(heading.as_ref(), ha, &t.layout, t.values.view(), repr);
            recorded_train.iter().map(f).collect::<Result<_>>()?
        } else {
            Vec::new()
        };
        let views: Vec<ArrayView2<'_, f64>> = own.iter().chain(&whole).map(|f| f.view()).collect();
        let space = FeatureSpace::fit(repr, names, &views, config.constant_tolerance, config.normalize)?;
        drop((own, whole));
        let to_model = |v: Vec<(Take, Array2<f64>)>, recorded: usize| -> Result<Vec<ModelTake>> {
            v.into_iter()
                .enumerate()
                .map(|(i, (t, f))| {
                    Ok(ModelTake {
                        x: space.to_model(f.view())?,
                        name: t.name,
                        labels: t.labels,
                        fps: t.fps,
                        values: t.values,
                        mirrored: i >= recorded,
                    })
                })
                .collect()
        };
        let (train, valid, test) =
            (to_model(train, recorded)?, to_model(valid, usize::MAX)?, to_model(test, usize::MAX)?);
        Ok(Dataset { config, layout, space, hinges, hinge_angles, heading, train, valid, test, rest_frames })
    }

    /// The takes of one split.
    pub fn split(&self, split: Split) -> &[ModelTake] {
        match split {
            Split::Train => &self.train,
            Split::Valid => &self.valid,
            Split::Test => &self.test,
        }
    }

    /// Every window of the configured length and stride in a split; takes shorter than a window give none.
    pub fn windows(&self, split: Split) -> Vec<WindowRef> {
        window_starts(self.split(split), self.config.window, self.config.stride)
    }

    /// [`Self::windows`] of the recorded takes alone (without [`DatasetConfig::mirror`]'s images): what
    /// statistics of the data, rather than training, read.
    pub fn recorded_windows(&self, split: Split) -> Vec<WindowRef> {
        let takes = self.split(split);
        self.windows(split).into_iter().filter(|w| !takes[w.take].mirrored).collect()
    }

    /// The frames of one window (window x dims), as the model is given them.
    pub fn window(&self, split: Split, w: WindowRef) -> Result<Array2<f64>> {
        self.span(split, w.take, w.start, self.config.window)
    }

    /// Frames `start..start + len` of take `take` of a split in model space: converted on their own when
    /// [`DatasetConfig::encode_windows`] is set (as [`Self::prepare`] converts a context), else cut from the
    /// whole take's conversion.
    pub fn span(&self, split: Split, take: usize, start: usize, len: usize) -> Result<Array2<f64>> {
        let t = self
            .split(split)
            .get(take)
            .ok_or_else(|| Error::usage(format!("no take {take} in the {split:?} split")))?;
        if start + len > t.x.nrows() {
            return Err(Error::usage(format!(
                "{}: frames {start}..{} past its {} frames",
                t.name,
                start + len,
                t.x.nrows()
            )));
        }
        if !self.config.encode_windows {
            return Ok(t.x.slice(s![start..start + len, ..]).to_owned());
        }
        let v = t.values.slice(s![start..start + len, ..]);
        let f = features(
            self.heading.as_ref(),
            self.hinge_angles.as_ref(),
            &self.layout,
            v,
            self.space.representation,
        )?;
        self.space.to_model(f.view())
    }

    /// Frames at the start of `take` that are the rest pose every take of this dataset starts with
    /// ([`Self::rest_frames`]): that many when its first pose is the same, else 0 (a take from elsewhere, or one
    /// already past it). Counted after downsampling.
    pub fn rest_frames_of(&self, take: &Take) -> Result<usize> {
        let Some(known) = self.test.first().or(self.train.first()).filter(|_| self.rest_frames > 0) else {
            return Ok(0);
        };
        let known = Take {
            name: known.name.clone(),
            labels: BTreeMap::new(),
            fps: known.fps,
            layout: self.layout.clone(),
            values: known.values.slice(s![..known.values.nrows().min(2), ..]).to_owned(),
        };
        Ok(if shared_rest_frames(&[take, &known])? > 0 { self.rest_frames } else { 0 })
    }

    /// A take (in the layout the dataset was built from) in model space: downsampled, converted to the
    /// representation, constant columns dropped, normalised with the training statistics.
    pub fn prepare(&self, take: &Take) -> Result<Array2<f64>> {
        if !take.layout.same_structure(&self.layout) {
            return Err(Error::usage(format!(
                "{} is {}, the model was trained on {}",
                take.name,
                take.layout.describe(),
                self.layout.describe()
            )));
        }
        let t = take.downsample(self.config.downsample)?;
        let repr = self.space.representation;
        let f =
            features(self.heading.as_ref(), self.hinge_angles.as_ref(), &t.layout, t.values.view(), repr)?;
        self.space.to_model(f.view())
    }

    /// The anchor that decodes [`Self::prepare`]'s frames of `take` back to it exactly (the heading frame
    /// integrates the root's turns and steps from it); `None` for the stored root.
    pub fn anchor(&self, take: &Take) -> Result<Option<Anchor>> {
        let Some(h) = &self.heading else { return Ok(None) };
        let t = take.downsample(self.config.downsample)?;
        Ok(Some(h.encode(&t.layout, t.values.view(), self.space.representation)?.1))
    }

    /// Model-space frames back to a take in the stored layout (dropped columns restored, de-normalised): the
    /// model's output as it is, which the benchmark scores. [`Self::to_skeleton_take`] is what files get. A
    /// heading-frame root starts at [`Anchor::origin`]: heading 0 at the horizontal origin.
    pub fn to_take(&self, name: &str, fps: f64, x: ArrayView2<'_, f64>) -> Result<Take> {
        self.to_take_from(name, fps, x, &Anchor::origin())
    }

    /// [`Self::to_take`] with a heading-frame root integrated from `anchor` (ignored for the stored root).
    pub fn to_take_from(
        &self,
        name: &str,
        fps: f64,
        x: ArrayView2<'_, f64>,
        anchor: &Anchor,
    ) -> Result<Take> {
        let mut features = self.space.from_model(x)?;
        if let Some(h) = &self.hinge_angles {
            features = h.expand(features.view())?;
        }
        let repr = self.space.representation;
        let values = match &self.heading {
            Some(h) => h.decode(&self.layout, features.view(), repr, anchor)?,
            None => decode(&self.layout, features.view(), repr)?,
        };
        Ok(Take { name: name.to_string(), labels: BTreeMap::new(), fps, layout: self.layout.clone(), values })
    }

    /// [`Self::to_take`] with every hinge joint's rotation kept to its axis ([`Hinges::project`]): a pose the
    /// skeleton can take, for files an animator opens.
    pub fn to_skeleton_take(&self, name: &str, fps: f64, x: ArrayView2<'_, f64>) -> Result<Take> {
        let mut take = self.to_take(name, fps, x)?;
        let before = take.values.clone();
        self.hinges.project(&mut take.values);
        if let Some(h) = &self.heading {
            // Straightened hinges move the lowest point; a modelled lowest point is kept where it was.
            h.reground(&self.layout, before.view(), &mut take.values)?;
        }
        Ok(take)
    }
}

/// Stored values in representation `repr`, with the root in its heading frame when `heading` is given and
/// every hinge joint by its angle when `hinges` is.
fn features(
    heading: Option<&Heading>,
    hinges: Option<&HingeAngles>,
    layout: &Layout,
    values: ArrayView2<'_, f64>,
    repr: Representation,
) -> Result<Array2<f64>> {
    let f = match heading {
        Some(h) => h.encode(layout, values, repr)?.0,
        None => encode(layout, values, repr)?,
    };
    match hinges {
        Some(h) => h.collapse(values, f.view()),
        None => Ok(f),
    }
}

/// Starts of all windows of `len` frames, `stride` apart, in each take.
pub fn window_starts(takes: &[ModelTake], len: usize, stride: usize) -> Vec<WindowRef> {
    takes
        .iter()
        .enumerate()
        .flat_map(|(i, t)| starts(t.x.nrows(), len, stride).map(move |start| WindowRef { take: i, start }))
        .collect()
}

/// The starts of the windows of `len` frames, `stride` apart, in `n` frames.
fn starts(n: usize, len: usize, stride: usize) -> impl Iterator<Item = usize> {
    (0..(n + 1).saturating_sub(len)).step_by(stride.max(1))
}
