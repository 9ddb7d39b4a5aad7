//! Scores the zero-velocity baseline on the embedded CMU test takes under the published protocol (the 8 windows
//! per action numpy's `RandomState(1234567890)` draws, 50 context and 25 predicted frames, the Euler-angle error
//! at 80 ... 1000 ms): the first row of every prediction table `mosyn benchmark` writes.
//!
//! Run: `cargo run --release -p mosyn-eval --example zero_velocity -- [DATA]` (default: the embedded set; any
//! folder in the CMU layout works, e.g. `../shared/data/cmu-mocap-subset` at its source rate).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_data::Manifest;
use mosyn_eval::baseline::zero_velocity;
use mosyn_eval::protocol::{Protocol, REPORTED_FRAMES, REPORTED_MS, mean_error};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = match std::env::args().nth(1) {
        Some(p) => p.into(),
        None => mosyn_data::paths::require_embedded_cmu()?,
    };
    // The protocol keeps every 2nd frame of the 120 frames/s source files; a folder whose manifest says it is
    // stored that way already (the embedded set) is read as it is.
    let manifest = root.join("manifest.json");
    let stored = if manifest.is_file() { Manifest::read(&manifest)?.downsampled_by } else { 1 };
    let p = Protocol { downsample: 2 / stored.clamp(1, 2), ..Protocol::default() };
    let set = p.test_set(&root)?;
    println!(
        "{}: {} actions with a test file, absent: {}",
        root.display(),
        set.actions.len(),
        set.absent.join(", ")
    );

    let header: Vec<String> = REPORTED_MS.iter().map(|ms| format!("{ms:>6} ms")).collect();
    println!("{:<12} {}", "action", header.join(" "));
    let mut average = [0.0; REPORTED_FRAMES.len()];
    for aw in &set.actions {
        // Every predicted frame is the last context frame.
        let errors = mean_error(aw, &p, |context| zero_velocity(context, p.horizon))?;
        let at: Vec<f64> = REPORTED_FRAMES.iter().map(|&f| errors[f]).collect();
        for (acc, e) in average.iter_mut().zip(&at) {
            *acc += e / set.actions.len() as f64;
        }
        let cells: Vec<String> = at.iter().map(|e| format!("{e:>9.3}")).collect();
        println!("{:<12} {}", aw.action, cells.join(" "));
    }
    let cells: Vec<String> = average.iter().map(|e| format!("{e:>9.3}")).collect();
    println!("{:<12} {}", "average", cells.join(" "));
    Ok(())
}
