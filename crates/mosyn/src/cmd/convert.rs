//! `mosyn convert FILE --to bvh|euler|expmap|quat|positions --out OUT`.

use std::path::PathBuf;

use anyhow::{Result, bail};
use mosyn_data::{
    Layout, Precision, Representation, encode, feature_names, write_bvh, write_bytes_atomic, write_csv,
    write_matrix,
};
use ndarray::Array2;

use crate::input::{OutKind, check_out_dir, out_kind, read_take};

/// What to convert to.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// A BVH file (expmap rows get the benchmark skeleton as a BVH hierarchy).
    Bvh,
    /// Euler angles in radians, unwrapped over time (positions kept).
    Euler,
    /// Exponential maps, continuous over time (positions kept).
    Expmap,
    /// Unit quaternions w, x, y, z, signs continuous over time (positions kept).
    Quat,
    /// World joint positions by forward kinematics (x, y, z per joint).
    Positions,
}

/// Arguments of `convert`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A .bvh or expmap .txt / .txt.gz file.
    pub file: PathBuf,
    /// Target form.
    #[arg(long, value_enum)]
    pub to: Target,
    /// Output file: .bvh for --to bvh, otherwise .csv (with a header row) or .npy (frames x columns, float64).
    #[arg(long)]
    pub out: PathBuf,
    /// Keep every n-th frame first.
    #[arg(long, default_value_t = 1)]
    pub downsample: usize,
    /// Decimals for BVH values (default: the shortest text that reads back exactly).
    #[arg(long)]
    pub decimals: Option<usize>,
}

/// Runs the conversion.
pub fn run(a: &Args) -> Result<()> {
    let kind = if a.to == Target::Bvh {
        out_kind(&a.out, &[OutKind::Bvh])?
    } else {
        out_kind(&a.out, &[OutKind::Csv, OutKind::Npy])?
    };
    check_out_dir(&a.out)?;
    let take = read_take(&a.file)?.downsample(a.downsample)?;
    if matches!(take.layout, Layout::Plain { .. }) {
        bail!("{}: a plain matrix has no skeleton to convert", a.file.display());
    }
    let (names, values): (Vec<String>, Array2<f64>) = match a.to {
        Target::Bvh => {
            let bvh = take.to_bvh()?;
            let precision = a.decimals.map_or(Precision::Shortest, Precision::Decimals);
            write_bytes_atomic(&a.out, write_bvh(&bvh, precision).as_bytes())?;
            return Ok(());
        }
        Target::Positions => {
            let p = take.positions()?;
            let (t, j, _) = p.dim();
            let names = take
                .layout
                .joint_names()
                .iter()
                .flat_map(|n| ["x", "y", "z"].map(|a| format!("{n}.{a}")))
                .collect();
            (names, p.into_shape_with_order((t, j * 3))?)
        }
        Target::Euler | Target::Expmap | Target::Quat => {
            let repr = match a.to {
                Target::Euler => Representation::Euler,
                Target::Expmap => Representation::Expmap,
                _ => Representation::Quaternion,
            };
            (feature_names(&take.layout, repr)?, encode(&take.layout, take.values.view(), repr)?)
        }
    };
    match kind {
        OutKind::Csv => write_csv(&a.out, &names, values.view())?,
        _ => write_matrix(&a.out, &values)?,
    }
    Ok(())
}
