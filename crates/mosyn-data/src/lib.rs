//! `mosyn-data`: motion-capture files, rotations, forward kinematics and datasets.
//!
//! - [`bvh`]: BVH read/write ([`Skeleton`] + [`Motion`]); [`expmap_text`]: the benchmarks' expmap rows.
//! - [`rotation`]: Euler (six orders), matrices, quaternions, exponential maps, the benchmark's conventions.
//! - [`continuity`]: unwrapping angle, quaternion and expmap sequences over time.
//! - [`fk`]: world joint positions.
//! - [`root`]: the root in its heading frame (height and tilt absolute, turning and steps per frame), following the
//!   root itself or the body's lowest joint.
//! - [`rest_pose`]: the calibration pose every take of a collection may start with.
//! - [`hinge`]: the one-axis joints of an expmap skeleton, and written poses kept to their axes.
//! - [`Mirror`]: a take reflected left for right (training-set augmentation).
//! - [`Take`], [`Collection`], [`Dataset`]: from files to normalised model-space windows and back;
//!   [`embedded`]: windows of the embedded CMU set.
//!
//! This crate knows files and motion; it knows nothing of tensors or models.
//!
//! A take of the embedded CMU set as unwrapped Euler angles and back, exactly; and its joints' world positions:
//!
//! ```
//! use mosyn_data::{Representation, Take, decode, encode};
//!
//! let Some(root) = mosyn_data::paths::embedded_cmu() else { return Ok(()) }; // no fixtures: nothing to read
//! let take = Take::read(&root.join("test/walking/walking_1.txt.gz"), None)?;
//! let euler = encode(&take.layout, take.values.view(), Representation::Euler)?;
//! let back = decode(&take.layout, euler.view(), Representation::Euler)?;
//! let err = (&back - &take.values).iter().fold(0.0f64, |m, v| m.max(v.abs()));
//! assert!(err < 1e-9, "{err}");
//! let positions = take.positions()?; // (frames, joints, 3) by forward kinematics
//! assert_eq!(positions.dim().0, take.frames());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod atomic;
pub mod bvh;
mod checksum;
mod collection;
pub mod continuity;
mod dataset;
pub mod embedded;
mod error;
mod expmap_bvh;
mod expmap_skeleton;
pub mod expmap_text;
mod features;
pub mod fk;
pub mod hinge;
mod manifest;
mod mirror;
mod npy;
pub mod paths;
mod repr;
pub mod rest_pose;
pub mod root;
pub mod rotation;
mod skeleton;
mod table;
mod take;
mod text;

pub use atomic::{replace_atomic, write_atomic, write_bytes_atomic};
pub use bvh::{Bvh, Motion, Precision, parse_bvh, read_bvh, write_bvh};
pub use checksum::{bytes_checksum, folder_checksum};
pub use collection::{Collection, load_collection, split_by_take};
pub use dataset::{
    Dataset, DatasetConfig, ModelTake, ROOT_JUMP_DEGREES_PER_SECOND, Split, WindowRef, window_starts,
};
pub use error::{Error, Location, ParseError, Result};
pub use expmap_bvh::{EXPMAP_BVH_ORDER, expmap_to_bvh};
pub use expmap_skeleton::ExpmapSkeleton;
pub use expmap_text::{format_expmap_text, parse_expmap_text, read_expmap_text};
pub use features::FeatureSpace;
pub use manifest::Manifest;
pub use mirror::Mirror;
pub use npy::{read_array3, read_matrix, write_array3, write_matrix};
pub use repr::{Representation, decode, encode, feature_names, feature_width};
pub use root::{Anchor, Floor, Heading, Reference, RootFrame, Vertical};
pub use skeleton::{Channel, Joint, Skeleton};
pub use table::{read_csv, write_csv};
pub use take::{Layout, Take};
pub use text::{read_bytes, read_text, text_from_bytes};
