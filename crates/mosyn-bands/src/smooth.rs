//! The decomposition kernel: all `k - 1` smoothings of a block of frames in one pass over cache-sized scratch
//! rows, writing every band element exactly once.
//!
//! A block of output rows `[r0, r1)` needs level `U_i` on `[r0 - (k-i) h, r1 + (k-i) h)` (clipped to the signal),
//! `h` the filter's half-width. Each level is computed from the one before into a small scratch buffer, and the
//! texture `U_(i-1) - U_i` is written to its band while both rows are hot in cache. Blocks are independent, so a
//! long take is split into blocks that run in parallel; a take shorter than two blocks is one block (then the
//! boundary rules may look anywhere in the signal, as reflection of a very short signal must).

use ndarray::NdFloat;
use rayon::prelude::*;

use crate::boundary::{Boundary, Source};

/// Output rows per block (at least; grown for wide filters so that the overlap stays small).
const BLOCK_ROWS: usize = 512;

/// One decomposition to run: `k` bands of `x` (`frames x dims`, row-major).
pub(crate) struct Job<'a, F> {
    /// Filter taps (odd length, symmetric).
    pub taps: &'a [F],
    /// Boundary rule.
    pub boundary: Boundary,
    /// Number of bands.
    pub k: usize,
    /// The signal.
    pub x: &'a [F],
    /// Rows of `x`.
    pub frames: usize,
    /// Columns of `x`.
    pub dims: usize,
}

/// Fills `out` (`k` bands of `frames x dims`, band-major, contiguous) with the bands of `job.x`.
pub(crate) fn decompose_into<F: NdFloat>(job: &Job<'_, F>, out: &mut [F]) {
    let &Job { taps, k, x, frames, dims, .. } = job;
    debug_assert_eq!(x.len(), frames * dims);
    debug_assert_eq!(out.len(), k * frames * dims);
    if k == 1 {
        out.copy_from_slice(x);
        return;
    }
    let h = taps.len() / 2;
    let block = BLOCK_ROWS.max(8 * (k - 1) * h);
    let band_len = frames * dims;
    if frames < 2 * block || dims == 0 {
        let mut bands: Vec<&mut [F]> = out.chunks_mut(band_len.max(1)).collect();
        run_block(job, 0, frames, &mut bands);
        return;
    }
    // Per block, its rows of every band.
    let n_blocks = frames.div_ceil(block);
    let mut per_block: Vec<Vec<&mut [F]>> = (0..n_blocks).map(|_| Vec::with_capacity(k)).collect();
    for band in out.chunks_mut(band_len) {
        for (b, rows) in band.chunks_mut(block * dims).enumerate() {
            per_block[b].push(rows);
        }
    }
    per_block.into_par_iter().enumerate().for_each(|(b, mut bands)| {
        let r0 = b * block;
        let r1 = (r0 + block).min(frames);
        run_block(job, r0, r1, &mut bands);
    });
}

/// `out[i] = w * a[i]`.
#[inline]
fn scale_into<F: NdFloat>(out: &mut [F], a: &[F], w: F) {
    for (o, &v) in out.iter_mut().zip(a) {
        *o = w * v;
    }
}

/// `out[i] += w * (a[i] + b[i])`.
#[inline]
fn add_pair<F: NdFloat>(out: &mut [F], a: &[F], b: &[F], w: F) {
    for ((o, &u), &v) in out.iter_mut().zip(a).zip(b) {
        *o += w * (u + v);
    }
}

/// `out[i] += w * a[i]`.
#[inline]
fn add_one<F: NdFloat>(out: &mut [F], a: &[F], w: F) {
    for (o, &v) in out.iter_mut().zip(a) {
        *o += w * v;
    }
}

/// `out[i] = a[i] - b[i]`.
#[inline]
fn difference<F: NdFloat>(out: &mut [F], a: &[F], b: &[F]) {
    for ((o, &u), &v) in out.iter_mut().zip(a).zip(b) {
        *o = u - v;
    }
}

/// Computes the band rows `[r0, r1)`; `bands[j]` holds band `j`'s rows `r0..r1`.
fn run_block<F: NdFloat>(job: &Job<'_, F>, r0: usize, r1: usize, bands: &mut [&mut [F]]) {
    let &Job { taps, boundary, k, x, frames, dims } = job;
    let h = taps.len() / 2;
    let centre = taps[h];
    let side = &taps[h + 1..];
    // The previous level: X itself (all rows) at first, then a scratch buffer holding rows [prev_a, prev_b).
    let mut prev_buf: Vec<F> = Vec::new();
    let mut cur_buf: Vec<F> = Vec::new();
    let mut prev_a = 0usize;
    for level in 2..=k {
        let reach = (k - level) * h;
        let a = r0.saturating_sub(reach);
        let b = (r1 + reach).min(frames);
        cur_buf.clear();
        cur_buf.resize((b - a) * dims, F::zero());
        let prev: &[F] = if level == 2 { x } else { &prev_buf };
        let row = |t: usize| {
            let i = t - prev_a;
            &prev[i * dims..(i + 1) * dims]
        };
        let texture = k - level + 1;
        for (i, out_row) in cur_buf.chunks_exact_mut(dims).enumerate() {
            let t = a + i;
            scale_into(out_row, row(t), centre);
            if t >= h && t + h < frames {
                for (j, &w) in side.iter().enumerate() {
                    add_pair(out_row, row(t - j - 1), row(t + j + 1), w);
                }
            } else {
                let ti = isize::try_from(t).unwrap_or(isize::MAX);
                for (j, &w) in side.iter().enumerate() {
                    let d = isize::try_from(j + 1).unwrap_or(isize::MAX);
                    for s in [ti - d, ti + d] {
                        match boundary.source(s, frames) {
                            Source::Zero => {}
                            Source::Sample(s) => add_one(out_row, row(s), w),
                            Source::Odd { end, mirror } => {
                                add_one(out_row, row(end), w + w);
                                add_one(out_row, row(mirror), -w);
                            }
                        }
                    }
                }
            }
            if (r0..r1).contains(&t) {
                let o = (t - r0) * dims;
                difference(&mut bands[texture][o..o + dims], row(t), out_row);
            }
        }
        std::mem::swap(&mut prev_buf, &mut cur_buf);
        prev_a = a;
    }
    // The base: U_k on [r0, r1) (the last level's range is exactly that).
    debug_assert_eq!(prev_a, r0);
    bands[0].copy_from_slice(&prev_buf[..(r1 - r0) * dims]);
}
