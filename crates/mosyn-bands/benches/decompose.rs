//! Decomposition throughput on the whole CMU training set (the shared 120 frames/s files when present, else
//! the embedded 60 frames/s copy): frames/s and bytes/s of input, per filter and band count, all takes in one
//! parallel batch. Run: `cargo bench -p mosyn-bands` (set `RAYON_NUM_THREADS` to choose the thread count).
#![allow(clippy::print_stderr)]

use std::sync::OnceLock;

use divan::counter::{BytesCount, ItemsCount};
use mosyn_bands::{BandSpec, Boundary, Filter};
use mosyn_data::{Collection, load_collection};
use ndarray::Array2;

fn training_set() -> &'static (String, Vec<Array2<f64>>) {
    static SET: OnceLock<(String, Vec<Array2<f64>>)> = OnceLock::new();
    SET.get_or_init(|| {
        let (name, dir) = match mosyn_data::paths::shared_data("cmu-mocap-subset") {
            Some(d) => ("shared CMU training set (120 fps)".to_string(), d),
            None => (
                "embedded CMU training set (60 fps)".to_string(),
                mosyn_data::paths::embedded_cmu().expect("fixtures/cmu"),
            ),
        };
        let c: Collection = load_collection(&dir).expect("CMU collection");
        let takes: Vec<Array2<f64>> = c.train.into_iter().map(|t| t.values).collect();
        let frames: usize = takes.iter().map(Array2::nrows).sum();
        eprintln!(
            "{name}: {} takes, {frames} frames x 117 dims, {:.1} MB of f64",
            takes.len(),
            (frames * 117 * 8) as f64 / 1e6
        );
        (name, takes)
    })
}

fn main() {
    divan::main();
}

/// The training set's takes, and `bencher` counting their frames and input bytes.
fn counted<'a, 'b>(bencher: divan::Bencher<'a, 'b>) -> (&'static [Array2<f64>], divan::Bencher<'a, 'b>) {
    let (_, takes) = training_set();
    let frames: usize = takes.iter().map(Array2::nrows).sum();
    let bytes = takes.iter().map(|t| t.len() * 8).sum::<usize>();
    (takes, bencher.counter(ItemsCount::new(frames)).counter(BytesCount::new(bytes)))
}

fn run(bencher: divan::Bencher<'_, '_>, spec: BandSpec) {
    let (takes, bencher) = counted(bencher);
    let views: Vec<_> = takes.iter().map(|t| t.view()).collect();
    bencher.bench(|| spec.decompose_batch(divan::black_box(&views)).unwrap());
}

#[divan::bench(args = [2, 4, 6], sample_count = 20)]
fn box3_reflect(bencher: divan::Bencher<'_, '_>, bands: usize) {
    run(bencher, BandSpec { bands, filter: Filter::Box(3), boundary: Boundary::Reflect });
}

/// The same work into arrays allocated once (what a training loop that reuses buffers sees): the difference to
/// `box3_reflect` is the cost of fresh output memory (page faults and zeroing).
#[divan::bench(args = [4], sample_count = 20)]
fn box3_reflect_into(bencher: divan::Bencher<'_, '_>, bands: usize) {
    let (takes, bencher) = counted(bencher);
    let spec = BandSpec { bands, filter: Filter::Box(3), boundary: Boundary::Reflect };
    let mut outs: Vec<ndarray::Array3<f64>> =
        takes.iter().map(|t| ndarray::Array3::zeros((bands, t.nrows(), t.ncols()))).collect();
    bencher.bench_local(|| {
        use rayon::prelude::*;
        outs.par_iter_mut()
            .zip(takes.par_iter())
            .for_each(|(o, t)| spec.decompose_into(t.view(), o).unwrap());
    });
}

/// Take by take, each take's bands freed before the next is decomposed: what `scripts/peer/bands_scipy.py`
/// does without `--keep`, so the allocator hands the same memory back every take.
#[divan::bench(args = [4], sample_count = 20)]
fn box3_reflect_each(bencher: divan::Bencher<'_, '_>, bands: usize) {
    let (takes, bencher) = counted(bencher);
    let spec = BandSpec { bands, filter: Filter::Box(3), boundary: Boundary::Reflect };
    bencher.bench_local(|| {
        for t in takes {
            divan::black_box(spec.decompose(t.view()).unwrap());
        }
    });
}

#[divan::bench(args = [4], sample_count = 20)]
fn box3_zero(bencher: divan::Bencher<'_, '_>, bands: usize) {
    run(bencher, BandSpec { bands, filter: Filter::Box(3), boundary: Boundary::Zero });
}

#[divan::bench(args = [4], sample_count = 20)]
fn binomial5_reflect(bencher: divan::Bencher<'_, '_>, bands: usize) {
    run(bencher, BandSpec { bands, filter: Filter::Binomial(5), boundary: Boundary::Reflect });
}

#[divan::bench(args = [4], sample_count = 20)]
fn gaussian2_reflect(bencher: divan::Bencher<'_, '_>, bands: usize) {
    run(bencher, BandSpec { bands, filter: Filter::Gaussian(2.0), boundary: Boundary::Reflect });
}
