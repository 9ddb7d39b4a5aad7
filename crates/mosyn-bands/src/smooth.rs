//! One smoothing pass `U_i = f * U_(i-1)` along time, vectorised over dimensions and parallel over time blocks.

use ndarray::NdFloat;
use rayon::prelude::*;

use crate::boundary::Boundary;

/// Rows (frames) per parallel task; below two blocks the pass runs on the calling thread.
const BLOCK_ROWS: usize = 2048;

/// `dst = taps * src` along time. `src` and `dst` are row-major `frames x dims` slices; `taps` are symmetric
/// with odd length.
pub(crate) fn smooth<F: NdFloat>(
    taps: &[F],
    boundary: Boundary,
    src: &[F],
    dst: &mut [F],
    frames: usize,
    dims: usize,
) {
    debug_assert_eq!(src.len(), frames * dims);
    debug_assert_eq!(dst.len(), frames * dims);
    if frames <= BLOCK_ROWS || dims == 0 {
        smooth_rows(taps, boundary, src, dst, frames, dims, 0);
    } else {
        dst.par_chunks_mut(BLOCK_ROWS * dims).enumerate().for_each(|(b, chunk)| {
            smooth_rows(taps, boundary, src, chunk, frames, dims, b * BLOCK_ROWS);
        });
    }
}

/// `out[i] = w * row[i]`.
#[inline]
fn scale_into<F: NdFloat>(out: &mut [F], row: &[F], w: F) {
    for (o, &r) in out.iter_mut().zip(row) {
        *o = w * r;
    }
}

/// `out[i] += w * (a[i] + b[i])`.
#[inline]
fn add_pair<F: NdFloat>(out: &mut [F], a: &[F], b: &[F], w: F) {
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o += w * (x + y);
    }
}

/// `out[i] += w * a[i]`.
#[inline]
fn add_one<F: NdFloat>(out: &mut [F], a: &[F], w: F) {
    for (o, &x) in out.iter_mut().zip(a) {
        *o += w * x;
    }
}

/// Computes output rows `first .. first + out.len() / dims`.
fn smooth_rows<F: NdFloat>(
    taps: &[F],
    boundary: Boundary,
    src: &[F],
    out: &mut [F],
    frames: usize,
    dims: usize,
    first: usize,
) {
    let h = taps.len() / 2;
    let centre = taps[h];
    let row = |t: usize| &src[t * dims..(t + 1) * dims];
    for (k, out_row) in out.chunks_exact_mut(dims).enumerate() {
        let t = first + k;
        scale_into(out_row, row(t), centre);
        if t >= h && t + h < frames {
            // Interior: every tap in range; pair the symmetric taps.
            for (i, &w) in taps[h + 1..].iter().enumerate() {
                add_pair(out_row, row(t - i - 1), row(t + i + 1), w);
            }
        } else {
            let ti = isize::try_from(t).unwrap_or(isize::MAX);
            for (i, &w) in taps[h + 1..].iter().enumerate() {
                let d = isize::try_from(i + 1).unwrap_or(isize::MAX);
                for s in [ti - d, ti + d] {
                    if let Some(s) = boundary.source(s, frames) {
                        add_one(out_row, row(s), w);
                    }
                }
            }
        }
    }
}
