//! `C = alpha A B + beta C` for the fused kernels. On CPUs with AVX-512 (f32): a 12 x 32 register-tile
//! microkernel (24 accumulators, two 16-lane loads of a row of B and 12 broadcasts from A per step of k) that
//! reads A through its strides and B and C by rows, masked at the edges, so nothing is packed per call (a
//! transposed B, small weights, is copied once). ndarray's `general_mat_mul` (AVX2 at best) does everything else. Measured on
//! this project's machine, one core: ~70 GFLOP/s for `general_mat_mul` against ~150 for PyTorch's oneDNN at the
//! shapes of a training step; see docs/performance.md.
//!
//! The only unsafe code in the workspace: the microkernel's pointer reads and masked vector loads and stores, in
//! bounds by the views' shapes and strides (checked before the call), behind a runtime CPU-feature check.
#![allow(unsafe_code)]

use ndarray::linalg::general_mat_mul;
use ndarray::{ArrayView2, ArrayViewMut2};

use crate::real::Real;

const MR: usize = 12;
const NR: usize = 32;

/// `c = alpha a b + beta c` (any strides), through the AVX-512 kernel for `f32` where the CPU has it.
pub fn gemm<T: Real>(
    alpha: T,
    a: &ArrayView2<'_, T>,
    b: &ArrayView2<'_, T>,
    beta: T,
    c: &mut ArrayViewMut2<'_, T>,
) {
    T::gemm(alpha, a, b, beta, c);
}

/// The `f32` product: the AVX-512 kernel for products big enough to pay for the packing, else ndarray's.
pub(crate) fn gemm_f32(
    alpha: f32,
    a: &ArrayView2<'_, f32>,
    b: &ArrayView2<'_, f32>,
    beta: f32,
    c: &mut ArrayViewMut2<'_, f32>,
) {
    #[cfg(target_arch = "x86_64")]
    {
        let (m, k) = a.dim();
        if m * b.dim().1 * k >= 8192 && avx512() {
            return gemm_avx512(alpha, a, b, beta, c);
        }
    }
    general_mat_mul(alpha, a, b, beta, c);
}

#[cfg(target_arch = "x86_64")]
fn avx512() -> bool {
    static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *HAS.get_or_init(|| std::is_x86_feature_detected!("avx512f"))
}

#[cfg(target_arch = "x86_64")]
fn gemm_avx512(
    alpha: f32,
    a: &ArrayView2<'_, f32>,
    b: &ArrayView2<'_, f32>,
    beta: f32,
    c: &mut ArrayViewMut2<'_, f32>,
) {
    let (m, k) = a.dim();
    let n = b.dim().1;
    let (ars, acs) = (a.strides()[0], a.strides()[1]);
    let crs = c.strides()[0];
    // The kernel reads A through any non-negative strides, B and C by rows of unit stride.
    if ars < 0 || acs < 0 || crs < 0 || c.strides()[1] != 1 || (n > 1 && c.dim() != (m, n)) {
        return general_mat_mul(alpha, a, b, beta, c);
    }
    // B by rows: as it is when its rows are contiguous, else copied (the weights of a transposed product: small).
    let packed;
    let (bptr, brs) = if b.strides()[1] == 1 && b.strides()[0] >= 0 {
        (b.as_ptr(), b.strides()[0] as usize)
    } else {
        packed = b.as_standard_layout().into_owned();
        (packed.as_ptr(), n)
    };
    let (ars, acs, crs) = (ars as usize, acs as usize, crs as usize);
    let aptr = a.as_ptr();
    let cptr = c.as_mut_ptr();
    for p in (0..n).step_by(NR) {
        let cols = NR.min(n - p);
        for t in (0..m).step_by(MR) {
            let rows = MR.min(m - t);
            // SAFETY: the CPU has AVX-512F (checked by the caller). A's rows t..t+rows and columns 0..k, B's rows
            // 0..k and columns p..p+cols, and C's rows t..t+rows and columns p..p+cols are in bounds of their
            // views (m x k, k x n, m x n, strides as read above); the kernel touches only those elements (rows
            // past `rows` repeat the last valid row of A and are not stored; columns past `cols` are masked).
            unsafe {
                kernel(
                    k,
                    Operand { ptr: aptr.add(t * ars), rs: ars, cs: acs },
                    rows,
                    bptr.add(p),
                    brs,
                    cols,
                    cptr.add(t * crs + p),
                    crs,
                    alpha,
                    beta,
                );
            }
        }
    }
}

/// A strided read-only matrix operand.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Operand {
    ptr: *const f32,
    rs: usize,
    cs: usize,
}

/// One 12 x 32 tile of C: `C = alpha A B + beta C` over `k`, `rows` <= 12 rows of A from `a`, `cols` <= 32
/// columns of B from `b` (row stride `brs`) and of C from `c` (row stride `crs`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn kernel(
    k: usize,
    a: Operand,
    rows: usize,
    b: *const f32,
    brs: usize,
    cols: usize,
    c: *mut f32,
    crs: usize,
    alpha: f32,
    beta: f32,
) {
    use std::arch::x86_64::{
        __m512, _mm512_fmadd_ps, _mm512_mask_storeu_ps, _mm512_maskz_loadu_ps, _mm512_mul_ps, _mm512_set1_ps,
        _mm512_setzero_ps,
    };
    let lanes = |from: usize| -> u16 {
        let n = cols.saturating_sub(from).min(16);
        if n == 16 { u16::MAX } else { (1u16 << n) - 1 }
    };
    let (m0, m1) = (lanes(0), lanes(16));
    // Row offsets of A, the rows past `rows` repeating the last valid one (computed, never stored).
    let mut arow = [0usize; MR];
    for (i, r) in arow.iter_mut().enumerate() {
        *r = i.min(rows - 1) * a.rs;
    }
    let mut acc: [[__m512; 2]; MR] = [[_mm512_setzero_ps(); 2]; MR];
    for kk in 0..k {
        // SAFETY (whole block): in bounds by the caller's contract; masked lanes are not read.
        unsafe {
            let bk = b.add(kk * brs);
            let b0 = _mm512_maskz_loadu_ps(m0, bk);
            let b1 = _mm512_maskz_loadu_ps(m1, bk.add(16));
            let ak = a.ptr.add(kk * a.cs);
            for (i, row) in acc.iter_mut().enumerate() {
                let av = _mm512_set1_ps(*ak.add(arow[i]));
                row[0] = _mm512_fmadd_ps(av, b0, row[0]);
                row[1] = _mm512_fmadd_ps(av, b1, row[1]);
            }
        }
    }
    let (va, vb) = (_mm512_set1_ps(alpha), _mm512_set1_ps(beta));
    for (i, row) in acc.iter().enumerate().take(rows) {
        // SAFETY: row i < rows of C, masked to `cols` columns.
        unsafe {
            let ci = c.add(i * crs);
            let (mut r0, mut r1) = (_mm512_mul_ps(va, row[0]), _mm512_mul_ps(va, row[1]));
            if beta != 0.0 {
                r0 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m0, ci), r0);
                r1 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m1, ci.add(16)), r1);
            }
            _mm512_mask_storeu_ps(ci, m0, r0);
            _mm512_mask_storeu_ps(ci.add(16), m1, r1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    fn filled(r: usize, c: usize, seed: f32) -> Array2<f32> {
        Array2::from_shape_fn((r, c), |(i, j)| ((i * 31 + j * 17) as f32 * 0.37 + seed).sin())
    }

    /// Against ndarray's product for tile-aligned and ragged shapes, transposed operands (A and B), and beta 0 / 1:
    /// `gemm` as callers see it and, where the CPU has AVX-512, the AVX-512 kernel itself on every shape (also
    /// those `gemm` leaves to ndarray). Without AVX-512 (AMD EPYC, many users' CPUs) the kernel cannot run, and
    /// the test says so instead of passing as if it had been checked.
    #[test]
    #[allow(clippy::print_stdout)] // which path was tested (shown with --nocapture)
    fn matches_ndarray() {
        #[cfg(target_arch = "x86_64")]
        let kernel = avx512();
        #[cfg(not(target_arch = "x86_64"))]
        let kernel = false;
        if kernel {
            println!("gemm: the AVX-512 kernel is tested on this CPU");
        } else {
            println!(
                "gemm: this CPU has no AVX-512, so the AVX-512 kernel is NOT tested here (ndarray's path only)"
            );
        }
        let mut checked = 0;
        for &(m, k, n) in
            &[(12, 16, 32), (32, 64, 192), (7, 5, 3), (50, 33, 70), (2048, 64, 152), (13, 128, 31)]
        {
            let (a, b) = (filled(m, k, 0.1), filled(k, n, 0.7));
            let (at, bt) = (filled(k, m, 0.3), filled(n, k, 0.9));
            for beta in [0.0f32, 1.0] {
                for transposed in [false, true] {
                    let av = if transposed { at.t() } else { a.view() };
                    let bv = if transposed { bt.t() } else { b.view() };
                    let mut want = filled(m, n, 0.5);
                    let mut got = want.clone();
                    general_mat_mul(0.5, &av, &bv, beta, &mut want.view_mut());
                    gemm(0.5, &av, &bv, beta, &mut got.view_mut());
                    let mut products = vec![("gemm", got)];
                    #[cfg(target_arch = "x86_64")]
                    if kernel {
                        let mut direct = filled(m, n, 0.5);
                        gemm_avx512(0.5, &av, &bv, beta, &mut direct.view_mut());
                        products.push(("the AVX-512 kernel", direct));
                    }
                    for (name, got) in products {
                        let err = (&want - &got).iter().fold(0.0f32, |e, v| e.max(v.abs()));
                        let at = format!("{name}, {m}x{k}x{n} beta {beta} transposed {transposed}");
                        assert!(err <= 1e-4 * k as f32, "{at}: {err}");
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, if kernel { 48 } else { 24 });
    }
}
