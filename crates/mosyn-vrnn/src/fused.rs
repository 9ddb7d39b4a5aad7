//! The VRNN's per-frame recurrence for all frames of all bands as one candle op with a hand-written backward
//! through time: per band and frame, from `h_{t-1}` and the frame's projections `a_t = from_x(φ^x(x_t))`,
//! `hh = from_h(h)`, `e = tanh(a_t[..M] + hh[..M])`, `[μ, r] = enc_out(e)`, `σ² = softplus(r) + floor`,
//! `z = μ + σ ε`, `φ^z = tanh(φ^z_lin(z))`, `gi = a_t[M..] + from_z(φ^z)`, and the GRU update from `gi` and
//! `hh[M..]`. The op returns, as flat segments, the decoder's input `[φ^z, h_{t-1}]`, `h_{t-1}` again (the
//! prior's input), `μ`, `σ²` and `z` of every frame; the prior and the decoder read those after it, with no
//! concatenation or strided slicing of tracked tensors. Same values as the stepped candle graph (`Vrnn::filter`, tanh activations), tested to 1e-10.
//!
//! One op instead of ~40 graph nodes per frame forward and backward; the weight gradients are one product over
//! all frames each.

use std::any::Any;
use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};
use mosyn_nn::kernels::{Real, affine, gemm, gru_row, softplus, storage_slice, transposed, values, view};

const OP: &str = "vrnn filter";
use ndarray::{ArrayView2, ArrayViewMut2};

/// Sizes: bands, frames, rows, GRU state, encoder width, latent, features.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sizes {
    pub k: usize,
    pub t: usize,
    pub n: usize,
    pub h: usize,
    pub m: usize,
    pub z: usize,
    pub f: usize,
}

impl Sizes {
    /// `from_h`'s output width, `M + 3H`.
    pub fn w(&self) -> usize {
        self.m + 3 * self.h
    }
    /// The output row: `[h, φ^z, μ, σ², z]`.
    pub fn out(&self) -> usize {
        self.h + self.f + 3 * self.z
    }
    /// Widths of the op's output segments: the decoder's input `[φ^z, h_{t-1}]`, `h_{t-1}` (the prior's input),
    /// `μ`, `σ²`, `z`; each segment is `(K, T, N, width)`, one after another in a flat output.
    pub fn segments(&self) -> [usize; 5] {
        [self.f + self.h, self.h, self.z, self.z, self.z]
    }

    /// Offset of each segment in the flat output, and its length.
    pub fn segment_offsets(&self) -> ([usize; 5], usize) {
        let rows = self.k * self.t * self.n;
        let mut o = [0; 5];
        let mut at = 0;
        for (i, w) in self.segments().iter().enumerate() {
            o[i] = at;
            at += rows * w;
        }
        (o, at)
    }

    /// `(rows, cols)` of the eight packed parameters, per band, in order: `W_h, b_h, W_q, b_q, W_z, b_z, W_g, b_g`.
    fn shapes(&self) -> [(usize, usize); 8] {
        let (h, m, z, f, w) = (self.h, self.m, self.z, self.f, self.w());
        [(h, w), (1, w), (m, 2 * z), (1, 2 * z), (z, f), (1, f), (f, 3 * h), (1, 3 * h)]
    }
    /// Offsets of the eight parameters (each `K` bands long) in the packed vector, and its length.
    pub fn offsets(&self) -> ([usize; 8], usize) {
        let mut o = [0; 8];
        let mut at = 0;
        for (i, (r, c)) in self.shapes().iter().enumerate() {
            o[i] = at;
            at += self.k * r * c;
        }
        (o, at)
    }
}

/// The op; `floor` is the variance floor.
pub(crate) struct FilterOp {
    pub sizes: Sizes,
    pub floor: f64,
    cache: Mutex<Option<Box<dyn Any + Send>>>,
}

impl FilterOp {
    pub fn new(sizes: Sizes, floor: f64) -> FilterOp {
        FilterOp { sizes, floor, cache: Mutex::new(None) }
    }
}

/// One band's parameters as slices.
struct Band<'a, T> {
    wh: &'a [T],
    bh: &'a [T],
    wq: &'a [T],
    bq: &'a [T],
    wz: &'a [T],
    bz: &'a [T],
    wg: &'a [T],
    bg: &'a [T],
}

fn band<'a, T: Real>(p: &'a [T], s: &Sizes, j: usize) -> Band<'a, T> {
    let (o, _) = s.offsets();
    let sh = s.shapes();
    let part = |i: usize| {
        let len = sh[i].0 * sh[i].1;
        &p[o[i] + j * len..o[i] + (j + 1) * len]
    };
    Band {
        wh: part(0),
        bh: part(1),
        wq: part(2),
        bq: part(3),
        wz: part(4),
        bz: part(5),
        wg: part(6),
        bg: part(7),
    }
}

/// What the backward pass keeps of one band's forward pass, all frames in order: `hh` (`T N x W`), `e`
/// (`T N x M`), the raw variances (`T N x Z`), `σ` (`T N x Z`), and the gates `r`, `u`, `n` (`T N x H` each).
pub(crate) struct Cache<T> {
    hh: Vec<T>,
    e: Vec<T>,
    raw: Vec<T>,
    sd: Vec<T>,
    r: Vec<T>,
    u: Vec<T>,
    nn: Vec<T>,
}

/// The forward pass of band `j`: writes its `(T, N, O)` output rows, returns the cache.
pub(crate) fn forward_band<T: Real>(
    p: &[T],
    a: &[T],
    eps: &[T],
    s: &Sizes,
    floor: T,
    j: usize,
    out: &mut [T],
) -> Cache<T> {
    let Sizes { t: nt, n, h, m, z, f, .. } = *s;
    let (w, o) = (s.w(), s.out());
    let b = band(p, s, j);
    let mut c = Cache {
        hh: Vec::with_capacity(nt * n * w),
        e: Vec::with_capacity(nt * n * m),
        raw: vec![T::zero(); nt * n * z],
        sd: vec![T::zero(); nt * n * z],
        r: vec![T::zero(); nt * n * h],
        u: vec![T::zero(); nt * n * h],
        nn: vec![T::zero(); nt * n * h],
    };
    let mut hcur = vec![T::zero(); n * h];
    // from_h's bias already sits in `hh`; the GRU rows need no other.
    let (no_bias, mut gi, mut ghn) = (vec![T::zero(); 3 * h], vec![T::zero(); 3 * h], vec![T::zero(); h]);
    let (mut q, mut zs, mut fz, mut gz) = (
        vec![T::zero(); n * 2 * z],
        vec![T::zero(); n * z],
        vec![T::zero(); n * f],
        vec![T::zero(); n * 3 * h],
    );
    for t in 0..nt {
        let at = &a[t * n * w..(t + 1) * n * w];
        // hh and e grow frame by frame (no zero-fill of buffers that are written whole).
        for _ in 0..n {
            c.hh.extend_from_slice(b.bh);
        }
        gemm(
            T::one(),
            &view(&hcur, n, h),
            &view(b.wh, h, w),
            T::one(),
            &mut ArrayViewMut2::from_shape((n, w), &mut c.hh[t * n * w..]).expect("size"),
        );
        let hh = &c.hh[t * n * w..(t + 1) * n * w];
        for row in 0..n {
            c.e.extend(
                hh[row * w..row * w + m].iter().zip(&at[row * w..row * w + m]).map(|(p, q)| (*p + *q).tanh()),
            );
        }
        let e = &c.e[t * n * m..(t + 1) * n * m];
        affine(e, b.wq, b.bq, n, m, 2 * z, &mut q);
        let orow = &mut out[t * n * o..(t + 1) * n * o];
        for row in 0..n {
            for i in 0..z {
                let raw = q[row * 2 * z + z + i];
                let var = softplus(raw) + floor;
                let sd = var.sqrt();
                let mu = q[row * 2 * z + i];
                let zi = mu + sd * eps[(t * n + row) * z + i];
                let at_c = (t * n + row) * z + i;
                c.raw[at_c] = raw;
                c.sd[at_c] = sd;
                zs[row * z + i] = zi;
                let base = row * o + h + f;
                orow[base + i] = mu;
                orow[base + z + i] = var;
                orow[base + 2 * z + i] = zi;
            }
        }
        affine(&zs, b.wz, b.bz, n, z, f, &mut fz);
        for v in &mut fz {
            *v = v.tanh();
        }
        affine(&fz, b.wg, b.bg, n, f, 3 * h, &mut gz);
        for row in 0..n {
            orow[row * o..row * o + h].copy_from_slice(&hcur[row * h..(row + 1) * h]);
            orow[row * o + h..row * o + h + f].copy_from_slice(&fz[row * f..(row + 1) * f]);
            for ((g, a), zz) in
                gi.iter_mut().zip(&at[row * w + m..(row + 1) * w]).zip(&gz[row * 3 * h..(row + 1) * 3 * h])
            {
                *g = *a + *zz;
            }
            let k = (t * n + row) * h..(t * n + row + 1) * h;
            gru_row(
                &gi,
                &hh[row * w + m..(row + 1) * w],
                &no_bias,
                &orow[row * o..row * o + h],
                &mut c.r[k.clone()],
                &mut c.u[k.clone()],
                &mut ghn,
                &mut c.nn[k],
                &mut hcur[row * h..(row + 1) * h],
            );
        }
    }
    c
}

/// `acc (rows x cols) = x^T y` summed over all frames' rows: `x` is `(R, rows)`, `y` is `(R, cols)`, either
/// strided (columns of wider rows).
fn weight_grad<T: Real>(x: ArrayView2<'_, T>, y: ArrayView2<'_, T>, acc: &mut [T]) {
    let (rows, cols) = (x.ncols(), y.ncols());
    gemm(T::one(), &x.t(), &y, T::zero(), &mut ArrayViewMut2::from_shape((rows, cols), acc).expect("size"));
}

fn col_sums<T: Real>(y: ArrayView2<'_, T>, acc: &mut [T]) {
    for row in y.rows() {
        for (a, v) in acc.iter_mut().zip(row) {
            *a += *v;
        }
    }
}

/// Columns `from..to` of the `rows x width` row-major `s`, as a strided view.
fn columns<T: Real>(s: &[T], rows: usize, width: usize, from: usize, to: usize) -> ArrayView2<'_, T> {
    view(s, rows, width).slice_move(ndarray::s![.., from..to])
}

/// `out (rows x inner) = g (rows x cols) W^T`, from `wt` = `W^T` by rows (`cols x inner`), accumulated when
/// `add`; `g` may be strided (columns of wider rows).
fn back<T: Real>(g: ArrayView2<'_, T>, wt: &[T], inner: usize, add: bool, out: &mut [T]) {
    let (rows, cols) = g.dim();
    let beta = if add { T::one() } else { T::zero() };
    gemm(
        T::one(),
        &g,
        &view(wt, cols, inner),
        beta,
        &mut ArrayViewMut2::from_shape((rows, inner), out).expect("size"),
    );
}

/// The backward pass of band `j`: gradient of its `a` rows into `da`, of its parameters into `gp`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn backward_band<T: Real>(
    p: &[T],
    out: &[T],
    eps: &[T],
    s: &Sizes,
    c: &Cache<T>,
    g: &[T],
    j: usize,
    da: &mut [T],
    gp: &mut [T],
) {
    let Sizes { t: nt, n, h, m, z, f, .. } = *s;
    let (w, o) = (s.w(), s.out());
    let b = band(p, s, j);
    let one = T::one();
    let half = T::from_f64(0.5);
    let rn = nt * n;
    // The transposed weights by rows, once per band.
    let (wgt, wzt, wqt, wht) = (
        transposed(b.wg, f, 3 * h),
        transposed(b.wz, z, f),
        transposed(b.wq, m, 2 * z),
        transposed(b.wh, h, w),
    );
    // All frames' gradients of the maps' outputs, for one weight-gradient product each at the end (from_z's
    // are the GRU columns of `da`).
    let (mut dhh, mut dq, mut dfzp) =
        (vec![T::zero(); rn * w], vec![T::zero(); rn * 2 * z], vec![T::zero(); rn * f]);
    let mut dh = vec![T::zero(); n * h]; // gradient of the state after the current frame
    let (mut dfz, mut dz, mut de) = (vec![T::zero(); n * f], vec![T::zero(); n * z], vec![T::zero(); n * m]);
    let mut dh_prev = vec![T::zero(); n * h];
    for t in (0..nt).rev() {
        let orow = &out[t * n * o..(t + 1) * n * o];
        let grow = &g[t * n * o..(t + 1) * n * o];
        let hh = &c.hh[t * n * w..(t + 1) * n * w];
        let dat = &mut da[t * n * w..(t + 1) * n * w];
        let dhh_t = &mut dhh[t * n * w..(t + 1) * n * w];
        // GRU.
        for row in 0..n {
            for i in 0..h {
                let k = (t * n + row) * h + i;
                let (r, u, nv) = (c.r[k], c.u[k], c.nn[k]);
                let hp = orow[row * o + i];
                let dhi = dh[row * h + i];
                let dn = dhi * (one - u);
                let du = dhi * (hp - nv);
                dh_prev[row * h + i] = dhi * u + grow[row * o + i];
                let dnp = dn * (one - nv * nv);
                let ghn = hh[row * w + m + 2 * h + i];
                let drp = dnp * ghn * r * (one - r);
                let dup = du * u * (one - u);
                dat[row * w + m + i] = drp;
                dat[row * w + m + h + i] = dup;
                dat[row * w + m + 2 * h + i] = dnp;
                dhh_t[row * w + m + i] = drp;
                dhh_t[row * w + m + h + i] = dup;
                dhh_t[row * w + m + 2 * h + i] = dnp * r;
            }
        }
        // φ^z and from_z: dfz = dgz W_g^T + upstream; through tanh.
        back(columns(dat, n, w, m, w), &wgt, f, false, &mut dfz);
        let dfzp_t = &mut dfzp[t * n * f..(t + 1) * n * f];
        for row in 0..n {
            for i in 0..f {
                let fz = orow[row * o + h + i];
                dfzp_t[row * f + i] = (dfz[row * f + i] + grow[row * o + h + i]) * (one - fz * fz);
            }
        }
        back(view(dfzp_t, n, f), &wzt, z, false, &mut dz);
        // The sample and the head.
        let dq_t = &mut dq[t * n * 2 * z..(t + 1) * n * 2 * z];
        for row in 0..n {
            for i in 0..z {
                let base = row * o + h + f;
                let k = (t * n + row) * z + i;
                let dzi = dz[row * z + i] + grow[base + 2 * z + i];
                let dmu = dzi + grow[base + i];
                let dvar = dzi * eps[k] * half / c.sd[k] + grow[base + z + i];
                dq_t[row * 2 * z + i] = dmu;
                dq_t[row * 2 * z + z + i] = dvar * c.raw[k].sigmoid();
            }
        }
        back(view(dq_t, n, 2 * z), &wqt, m, false, &mut de);
        let e = &c.e[t * n * m..(t + 1) * n * m];
        for row in 0..n {
            for i in 0..m {
                let ev = e[row * m + i];
                let d = de[row * m + i] * (one - ev * ev);
                dat[row * w + i] = d;
                dhh_t[row * w + i] = d;
            }
        }
        // dh for the frame before: through from_h, plus the GRU's direct path and the output's h_{t-1}.
        back(view(dhh_t, n, w), &wht, h, true, &mut dh_prev);
        std::mem::swap(&mut dh, &mut dh_prev);
    }
    // Weight gradients, one product over all frames each.
    let (offs, _) = s.offsets();
    let sh = s.shapes();
    let slot = |i: usize| {
        let len = sh[i].0 * sh[i].1;
        offs[i] + j * len..offs[i] + (j + 1) * len
    };
    // h_{t-1}, φ^z and z of every frame: columns of the output rows.
    let (hs, fzs, zs) =
        (columns(out, rn, o, 0, h), columns(out, rn, o, h, h + f), columns(out, rn, o, o - z, o));
    let dgz = columns(da, rn, w, m, w);
    weight_grad(hs, view(&dhh, rn, w), &mut gp[slot(0)]);
    col_sums(view(&dhh, rn, w), &mut gp[slot(1)]);
    weight_grad(view(&c.e, rn, m), view(&dq, rn, 2 * z), &mut gp[slot(2)]);
    col_sums(view(&dq, rn, 2 * z), &mut gp[slot(3)]);
    weight_grad(zs, view(&dfzp, rn, f), &mut gp[slot(4)]);
    col_sums(view(&dfzp, rn, f), &mut gp[slot(5)]);
    weight_grad(fzs, dgz, &mut gp[slot(6)]);
    col_sums(dgz, &mut gp[slot(7)]);
}

impl FilterOp {
    fn fwd<T: Real>(&self, p: &[T], a: &[T], eps: &[T]) -> Vec<T> {
        let s = self.sizes;
        let (ba, be, bo) = (s.t * s.n * s.w(), s.t * s.n * s.z, s.t * s.n * s.out());
        let mut out = vec![T::zero(); s.k * bo];
        let caches: Vec<Cache<T>> = out
            .chunks_mut(bo)
            .enumerate()
            .map(|(j, o)| {
                forward_band(
                    p,
                    &a[j * ba..(j + 1) * ba],
                    &eps[j * be..(j + 1) * be],
                    &s,
                    <T as Real>::from_f64(self.floor),
                    j,
                    o,
                )
            })
            .collect();
        let ext = self.scatter(&out);
        if let Ok(mut slot) = self.cache.lock() {
            *slot = Some(Box::new((caches, out)));
        }
        ext
    }

    /// The internal rows `[h, φ^z, μ, σ², z]` (`(K, T, N, out)`) as the flat segmented output.
    fn scatter<T: Real>(&self, internal: &[T]) -> Vec<T> {
        let s = self.sizes;
        let (o, (h, f, z)) = (s.out(), (s.h, s.f, s.z));
        let (off, len) = s.segment_offsets();
        let mut ext = vec![T::zero(); len];
        for (r, row) in internal.chunks_exact(o).enumerate() {
            let (hp, rest) = row.split_at(h);
            let (fz, rest) = rest.split_at(f);
            ext[off[0] + r * (f + h)..off[0] + r * (f + h) + f].copy_from_slice(fz);
            ext[off[0] + r * (f + h) + f..off[0] + (r + 1) * (f + h)].copy_from_slice(hp);
            ext[off[1] + r * h..off[1] + (r + 1) * h].copy_from_slice(hp);
            for p in 0..3 {
                ext[off[2 + p] + r * z..off[2 + p] + (r + 1) * z].copy_from_slice(&rest[p * z..(p + 1) * z]);
            }
        }
        ext
    }

    /// The gradient of the segmented output as internal rows (the two copies of `h_{t-1}` summed).
    fn gather<T: Real>(&self, ext: &[T]) -> Vec<T> {
        let s = self.sizes;
        let (o, (h, f, z)) = (s.out(), (s.h, s.f, s.z));
        let (off, _) = s.segment_offsets();
        let rows = s.k * s.t * s.n;
        let mut internal = vec![T::zero(); rows * o];
        for (r, row) in internal.chunks_exact_mut(o).enumerate() {
            let dec = &ext[off[0] + r * (f + h)..off[0] + (r + 1) * (f + h)];
            let hp = &ext[off[1] + r * h..off[1] + (r + 1) * h];
            for ((d, a), b) in row[..h].iter_mut().zip(&dec[f..]).zip(hp) {
                *d = *a + *b;
            }
            row[h..h + f].copy_from_slice(&dec[..f]);
            for p in 0..3 {
                row[h + f + p * z..h + f + (p + 1) * z]
                    .copy_from_slice(&ext[off[2 + p] + r * z..off[2 + p] + (r + 1) * z]);
            }
        }
        internal
    }

    fn bwd_t<T: Real + candle_core::WithDType>(
        &self,
        p: &Tensor,
        a: &Tensor,
        eps: &Tensor,
        grad: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let s = self.sizes;
        let (ba, be, bo) = (s.t * s.n * s.w(), s.t * s.n * s.z, s.t * s.n * s.out());
        let (pv, av, ev) = (values::<T>(p)?, values::<T>(a)?, values::<T>(eps)?);
        let gv = self.gather(&values::<T>(&grad.to_dtype(p.dtype())?)?);
        let kept = self.cache.lock().ok().and_then(|mut slot| slot.take());
        let (caches, ov): (Vec<Cache<T>>, Vec<T>) =
            match kept.and_then(|c| c.downcast::<(Vec<Cache<T>>, Vec<T>)>().ok()) {
                Some(c) => *c,
                None => {
                    let mut ov = vec![T::zero(); s.k * bo];
                    let caches = ov
                        .chunks_mut(bo)
                        .enumerate()
                        .map(|(j, o)| {
                            forward_band(
                                &pv,
                                &av[j * ba..(j + 1) * ba],
                                &ev[j * be..(j + 1) * be],
                                &s,
                                <T as Real>::from_f64(self.floor),
                                j,
                                o,
                            )
                        })
                        .collect();
                    (caches, ov)
                }
            };
        let (_, plen) = s.offsets();
        let mut gp = vec![T::zero(); plen];
        let mut da = vec![T::zero(); s.k * ba];
        for (j, c) in caches.iter().enumerate() {
            let daj = &mut da[j * ba..(j + 1) * ba];
            backward_band(
                &pv,
                &ov[j * bo..(j + 1) * bo],
                &ev[j * be..(j + 1) * be],
                &s,
                c,
                &gv[j * bo..(j + 1) * bo],
                j,
                daj,
                &mut gp,
            );
        }
        Ok((Tensor::from_vec(gp, plen, p.device())?, Tensor::from_vec(da, a.shape(), a.device())?))
    }
}

impl CustomOp3 for FilterOp {
    fn name(&self) -> &'static str {
        "vrnn-filter"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let s = self.sizes;
        let out = match s1 {
            CpuStorage::F32(_) => f32::storage(self.fwd(
                storage_slice::<f32>(s1, l1, None, OP, "weights")?,
                storage_slice(s2, l2, None, OP, "projections")?,
                storage_slice(s3, l3, None, OP, "noise")?,
            )),
            CpuStorage::F64(_) => f64::storage(self.fwd(
                storage_slice::<f64>(s1, l1, None, OP, "weights")?,
                storage_slice(s2, l2, None, OP, "projections")?,
                storage_slice(s3, l3, None, OP, "noise")?,
            )),
            _ => candle_core::bail!("vrnn filter: f32 or f64 only"),
        };
        Ok((out, Shape::from(s.segment_offsets().1)))
    }

    fn bwd(
        &self,
        p: &Tensor,
        a: &Tensor,
        eps: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (gp, ga) = match p.dtype() {
            DType::F32 => self.bwd_t::<f32>(p, a, eps, grad)?,
            DType::F64 => self.bwd_t::<f64>(p, a, eps, grad)?,
            other => candle_core::bail!("vrnn filter: f32 or f64 only, got {other:?}"),
        };
        Ok((Some(gp), Some(ga), None))
    }
}
