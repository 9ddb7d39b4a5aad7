//! Splits a real take of the embedded CMU set into three bands (the paper's decomposition) and shows what each
//! band holds (its root-mean-square value and its frame-to-frame change), and that the bands add back to the take.
//!
//! Run: `cargo run --release -p mosyn-bands --example decompose_take -- [FILE]` (default: the embedded walking
//! test take; any `.bvh` or expmap `.txt.gz` works).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_bands::{BandSpec, Boundary, Filter};
use mosyn_data::Take;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = match std::env::args().nth(1) {
        Some(p) => p.into(),
        None => mosyn_data::paths::embedded_cmu()
            .ok_or("the embedded CMU set (fixtures/cmu) is missing: set MOSYN_FIXTURES to a mosyn checkout's fixtures/")?
            .join("test/walking/walking_1.txt.gz"),
    };
    // Every second frame of the embedded 60 frames/s take: 30 frames/s, the rate the models train at.
    let take = Take::read(&path, None)?.downsample(2)?;
    println!(
        "{}: {} frames at {} frames/s, {} columns",
        path.display(),
        take.frames(),
        take.fps,
        take.values.ncols()
    );

    // U1 = X, Ui = f * U(i-1) with a 3-tap box filter, reflected at the ends; base = U3, textures the differences.
    let spec = BandSpec { bands: 3, filter: Filter::Box(3), boundary: Boundary::Odd };
    let bands = spec.decompose(take.values.view())?;
    for (i, e) in bands.energy().iter().enumerate() {
        let band = bands.band(i);
        let steps = &band.slice(ndarray::s![1.., ..]) - &band.slice(ndarray::s![..-1, ..]);
        let step = (steps.iter().map(|v| v * v).sum::<f64>() / steps.len() as f64).sqrt();
        let name = if i == 0 { "base".to_string() } else { format!("texture {i}") };
        println!(
            "  band {i} ({name}): RMS {:.4}, RMS change per frame {step:.4} (the take's units)",
            e.sqrt()
        );
    }
    let back = bands.reconstruct();
    let err = (&back - &take.values).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!("  the bands add back to the take to {err:.1e} (largest absolute difference)");
    Ok(())
}
