//! `mosyn decompose FILE --bands K ... --out OUT.npy [--plot OUT.png --channels 0,1,2]`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use mosyn_bands::{BandSpec, Boundary, Filter};
use mosyn_data::{Representation, encode, feature_names, write_array3};

use crate::input::{OutKind, check_out_dir, out_kind, read_take};
use crate::plot::{Figure, band_panels, plot};

/// Arguments of `decompose`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A .bvh (channel values as stored), expmap .txt / .txt.gz, or .npy (frames x dims) file.
    pub file: PathBuf,
    /// Number of bands k (k - 1 smoothings; the seed code's 3 smoothings are --bands 4).
    #[arg(long, default_value_t = 3)]
    pub bands: usize,
    /// Smoothing filter: box3, box5, binomial5, gaussian:SIGMA.
    #[arg(long, default_value = "box3")]
    pub filter: Filter,
    /// Boundary: odd (point reflection, the default), reflect, replicate, zero (the seed code's).
    #[arg(long, default_value = "odd")]
    pub boundary: Boundary,
    /// Decompose the values as stored, or converted first: stored, euler, expmap, quat.
    #[arg(long, default_value = "stored")]
    pub repr: Representation,
    /// Output: (K, T, D) float64 .npy, band 0 = base, then textures coarse to fine.
    #[arg(long)]
    pub out: PathBuf,
    /// Also draw the original and every band of the chosen channels as a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Channels (columns) to plot, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [0usize, 1, 2])]
    pub channels: Vec<usize>,
}

/// Runs the decomposition.
pub fn run(a: &Args) -> Result<()> {
    out_kind(&a.out, &[OutKind::Npy])?;
    check_out_dir(&a.out)?;
    if let Some(p) = &a.plot {
        check_out_dir(p)?;
    }
    let spec = BandSpec { bands: a.bands, filter: a.filter, boundary: a.boundary };
    spec.validate()?;
    let take = read_take(&a.file)?;
    let x = encode(&take.layout, take.values.view(), a.repr)?;
    let bands = spec.decompose(x.view()).with_context(|| a.file.display().to_string())?;
    if let Some(p) = &a.plot {
        let names = feature_names(&take.layout, a.repr)?;
        let title =
            format!("{} - {} bands, {}, {} boundary", take.name, spec.bands, spec.filter, spec.boundary);
        let panels = band_panels(x.view(), bands.as_array().view());
        plot(p, &Figure { title, fps: take.fps, panels, channels: &a.channels, names: &names })?;
    }
    write_array3(&a.out, bands.as_array())?;
    Ok(())
}
