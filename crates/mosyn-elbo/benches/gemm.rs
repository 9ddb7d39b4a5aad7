//! The product rate of the fused kernels' `gemm` (f32, one thread), in FLOP/s (divan's items/s, one item a
//! FLOP): at a square size, where it is near its peak, and at the shapes of a recurrent training step (32 rows
//! a frame; all frames' rows for a weight gradient). `cargo xtask bench` takes the best rate as the machine's
//! product peak and reports each training step's share of it.
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p mosyn-elbo --bench gemm`.

use divan::counter::ItemsCount;
use mosyn_elbo::layers::kernels::gemm;
use ndarray::Array2;

fn main() {
    divan::main();
}

/// `(m, k, n)`: `m x k` times `k x n`.
const SHAPES: [(usize, usize, usize); 4] = [(512, 512, 512), (256, 256, 256), (2048, 64, 256), (32, 64, 256)];

#[divan::bench(args = SHAPES, sample_count = 30)]
fn gemm_f32(bencher: divan::Bencher<'_, '_>, (m, k, n): (usize, usize, usize)) {
    let a = Array2::from_shape_fn((m, k), |(i, j)| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = Array2::from_shape_fn((k, n), |(i, j)| ((i * 5 + j) % 13) as f32 * 0.1);
    let mut c = Array2::<f32>::zeros((m, n));
    // Enough products per sample to time the small shape well.
    let reps = (1 << 24) / (m * k * n).min(1 << 24);
    bencher.counter(ItemsCount::new(2 * m * k * n * reps)).bench_local(|| {
        for _ in 0..reps {
            gemm(1.0f32, &a.view(), &b.view(), 0.0, &mut c.view_mut());
        }
    });
}
