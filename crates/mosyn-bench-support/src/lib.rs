//! Plumbing of the workspace's benchmarks, kept out of the published crates: the batch of real windows a
//! benchmark times, and the same batch written for its PyTorch peer (`scripts/peer/`).

use std::path::{Path, PathBuf};

use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_data::embedded::embedded_windows;
use mosyn_elbo::BandBatch;
use mosyn_elbo::candle_core::{DType, Device};

/// Where the benchmarks write what they leave for their peers: the workspace's `target/bench`.
pub fn out_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/bench")
}

/// `batch` windows of `frames` frames spread over the embedded CMU training set, in `bands` bands (f32, CPU);
/// also written for the peer as `target/bench/NAME.npy`, the bands `(B, K, T, D)` stored as `(B K, T, D)`
/// float64, with `NAME.json` holding the sizes and the frame rate.
pub fn peer_batch(
    name: &str,
    frames: usize,
    batch: usize,
    bands: usize,
) -> Result<BandBatch, Box<dyn std::error::Error>> {
    let w = embedded_windows(frames, frames, Split::Train)?;
    let spec = BandSpec::with_bands(bands);
    let b = BandBatch::from_windows(&w.spread(batch), &spec, w.fps, DType::F32, &Device::Cpu)?;
    let (n, k, t, d) = b.bands.dims4()?;
    let values = b.bands.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
    let dir = out_dir();
    std::fs::create_dir_all(&dir).map_err(|e| mosyn_data::Error::io(&dir, e))?;
    let a = ndarray::Array3::from_shape_vec((n * k, t, d), values)?;
    mosyn_data::write_array3(&dir.join(format!("{name}.npy")), &a)?;
    let meta = format!(r#"{{"batch": {n}, "bands": {k}, "frames": {t}, "dims": {d}, "fps": {}}}"#, b.fps);
    mosyn_data::write_bytes_atomic(&dir.join(format!("{name}.json")), meta.as_bytes())?;
    Ok(b)
}
