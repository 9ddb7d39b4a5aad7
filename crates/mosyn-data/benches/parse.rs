//! Parse throughput (MB/s of text) of the BVH and expmap readers on real files, from memory (no disk time).
//! Uses the shared data when present (a 1102-frame CMU BVH, a Bandai BVH, the largest CMU expmap file), else
//! the embedded fixtures. Run: `cargo bench -p mosyn-data`.

use std::path::PathBuf;

use divan::counter::BytesCount;
use mosyn_data::{parse_bvh, parse_expmap_text, read_text};

fn main() {
    divan::main();
}

fn text(shared: &str, fixture: &str) -> String {
    let p: PathBuf = mosyn_data::paths::shared_data(shared)
        .unwrap_or_else(|| mosyn_data::paths::fixtures_dir().expect("fixtures").join(fixture));
    read_text(&p).expect("readable")
}

#[divan::bench(sample_count = 30)]
fn bvh_cmu(bencher: divan::Bencher<'_, '_>) {
    let t = text("bvh-samples/cmu_131_03.bvh", "bvh/cmu_02_01_first120.bvh");
    bencher.counter(BytesCount::new(t.len())).bench(|| parse_bvh(divan::black_box(&t)).unwrap());
}

#[divan::bench(sample_count = 30)]
fn bvh_bandai(bencher: divan::Bencher<'_, '_>) {
    let t = text(
        "bandai-namco-1/data/dataset-1_dance-short_normal_001.bvh",
        "bvh/bandai_walk_normal_001_first60.bvh",
    );
    bencher.counter(BytesCount::new(t.len())).bench(|| parse_bvh(divan::black_box(&t)).unwrap());
}

#[divan::bench(sample_count = 30)]
fn expmap_rows(bencher: divan::Bencher<'_, '_>) {
    let t = text(
        "cmu-mocap-subset/train/basketball_signal/basketball_signal_1.txt",
        "cmu/train/basketball_signal/basketball_signal_1.txt.gz",
    );
    bencher.counter(BytesCount::new(t.len())).bench(|| parse_expmap_text(divan::black_box(&t)).unwrap());
}
