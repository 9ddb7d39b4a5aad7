//! The embedded CMU set as a model sees it, and back: builds the dataset (`mosyn train`'s defaults: unwrapped
//! Euler angles, the root in its ground frame, normalised with training statistics), converts one test take
//! back to joint angles and joint positions, and writes it as a BVH file that Blender opens.
//!
//! Run: `cargo run --release -p mosyn-data --example model_space -- [OUT_DIR]` (default: a folder under the
//! system's temporary directory).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_data::{Precision, write_bvh, write_bytes_atomic};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out =
        std::env::args().nth(1).map_or_else(|| std::env::temp_dir().join("mosyn-data-example"), Into::into);
    std::fs::create_dir_all(&out)?;
    let data = mosyn_data::embedded::embedded_dataset(64, 16)?;
    println!(
        "{} training, {} validation and {} test takes; {} model dimensions ({} stored columns), root frame {:?}",
        data.train.len(),
        data.valid.len(),
        data.test.len(),
        data.space.dims(),
        data.layout.width(),
        data.config.root
    );
    let names = data.space.kept_names();
    println!("first model dimensions: {}", names.iter().take(6).cloned().collect::<Vec<_>>().join(", "));

    // One test take, from the model space back to the skeleton's channels: exact up to rounding once the root
    // starts where the take's did (the ground frame models steps and turns, not where the body stands).
    let take = data.test.first().ok_or("no test takes")?;
    let anchor = match &data.heading {
        Some(h) => h.encode(&data.layout, take.values.view(), data.space.representation)?.1,
        None => mosyn_data::Anchor::origin(),
    };
    let back = data.to_take_from(&take.name, take.fps, take.x.view(), &anchor)?;
    let err = (&back.values - &take.values).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!("{}: {} frames back to its stored channels to {err:.1e}", take.name, take.x.nrows());

    // Joint positions by forward kinematics, and the take as a BVH file.
    let p = back.positions()?;
    let head = back.layout.joint_names().iter().position(|n| n == "head").ok_or("no head joint")?;
    println!("the head starts at ({:.1}, {:.1}, {:.1})", p[[0, head, 0]], p[[0, head, 1]], p[[0, head, 2]]);
    let path = out.join(format!("{}.bvh", take.name.replace('/', "_")));
    write_bytes_atomic(&path, write_bvh(&back.to_bvh()?, Precision::Decimals(6)).as_bytes())?;
    println!("wrote {}", path.display());
    Ok(())
}
