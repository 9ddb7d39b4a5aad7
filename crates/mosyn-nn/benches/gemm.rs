//! The product rate of the fused kernels' `gemm` (f32, one thread), in FLOP/s (divan's items/s, one item a
//! FLOP): at a square size, where it is near its peak, and at the shapes of a recurrent training step (32 rows
//! a frame; all frames' rows for a weight gradient). `cargo xtask bench` takes the best rate as the machine's
//! product peak and reports each training step's share of it. Beside it, at the same shapes, ndarray's
//! `general_mat_mul` and candle's `matmul`: what the kernel is measured against on this CPU.
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p mosyn-elbo --bench gemm`.

use divan::counter::ItemsCount;
use mosyn_nn::kernels::gemm;
use ndarray::Array2;

fn main() {
    divan::main();
}

/// `(m, k, n)`: `m x k` times `k x n`.
const SHAPES: [(usize, usize, usize); 5] =
    [(512, 512, 512), (256, 256, 256), (2048, 64, 256), (2048, 76, 192), (32, 64, 256)];

fn operands(m: usize, k: usize, n: usize) -> (Array2<f32>, Array2<f32>) {
    let a = Array2::from_shape_fn((m, k), |(i, j)| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = Array2::from_shape_fn((k, n), |(i, j)| ((i * 5 + j) % 13) as f32 * 0.1);
    (a, b)
}

/// Products per sample, enough to time the small shape well.
fn reps(m: usize, k: usize, n: usize) -> usize {
    (1 << 24) / (m * k * n).min(1 << 24)
}

#[divan::bench(args = SHAPES, sample_count = 30)]
fn gemm_f32(bencher: divan::Bencher<'_, '_>, (m, k, n): (usize, usize, usize)) {
    let (a, b) = operands(m, k, n);
    let mut c = Array2::<f32>::zeros((m, n));
    let reps = reps(m, k, n);
    bencher.counter(ItemsCount::new(2 * m * k * n * reps)).bench_local(|| {
        for _ in 0..reps {
            gemm(1.0f32, &a.view(), &b.view(), 0.0, &mut c.view_mut());
        }
    });
}

#[divan::bench(args = SHAPES, sample_count = 30)]
fn ndarray_f32(bencher: divan::Bencher<'_, '_>, (m, k, n): (usize, usize, usize)) {
    let (a, b) = operands(m, k, n);
    let mut c = Array2::<f32>::zeros((m, n));
    let reps = reps(m, k, n);
    bencher.counter(ItemsCount::new(2 * m * k * n * reps)).bench_local(|| {
        for _ in 0..reps {
            ndarray::linalg::general_mat_mul(1.0f32, &a.view(), &b.view(), 0.0, &mut c.view_mut());
        }
    });
}

#[divan::bench(args = SHAPES, sample_count = 30)]
fn candle_f32(bencher: divan::Bencher<'_, '_>, (m, k, n): (usize, usize, usize)) {
    let (a, b) = operands(m, k, n);
    let dev = candle_core::Device::Cpu;
    let a = candle_core::Tensor::from_slice(a.as_slice().unwrap(), (m, k), &dev).unwrap();
    let b = candle_core::Tensor::from_slice(b.as_slice().unwrap(), (k, n), &dev).unwrap();
    let reps = reps(m, k, n);
    bencher.counter(ItemsCount::new(2 * m * k * n * reps)).bench_local(|| {
        for _ in 0..reps {
            divan::black_box(a.matmul(&b).unwrap());
        }
    });
}
