//! The VRNN's band ELBO for training (tanh activations) as one candle op: per band, the projection
//! `a_t = from_x(φ^x(x_t))`, the posterior recurrence ([`crate::fused`]), the decoder and its Gaussian
//! log-density (with the residual carry), the prior and the closed-form KL, forward and backward by hand.
//!
//! Why one op: candle's backward pass gives every tracked tensor a zero-filled gradient and adds into it, and
//! every `narrow` a zero-padded copy of its source. With the recurrence, decoder, prior and KL as separate nodes,
//! that bookkeeping on the `(K, T, N, ·)` intermediates cost more than their arithmetic. Here the only tracked
//! tensors are the packed parameters and the `(2K)` output: per band the summed log-density, then per band the
//! summed KL. Same values and gradients as the graph (`Vrnn::terms` unfused), tested to 1e-10 in f64.

use std::any::Any;
use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};
use mosyn_elbo::layers::Activation;
use mosyn_elbo::layers::kernels::{
    Head, LayerParams, MlpKernel, Real, per_band, softplus, softplus_sigmoid, storage_slice, values,
};

use crate::fused::{Cache, Sizes, backward_band, forward_band};

const OP: &str = "vrnn band elbo";

/// The op: the recurrence's sizes, the frame dimension `d`, the three MLPs' widths, the variance floor and
/// whether the decoder is residual (then the packed parameters end with the carry `c`, `K x D`).
pub(crate) struct ElboOp {
    pub s: Sizes,
    pub d: usize,
    pub proj: Vec<usize>,
    pub dec: Vec<usize>,
    pub prior: Vec<usize>,
    pub floor: f64,
    pub residual: bool,
    cache: Mutex<Option<Box<dyn Any + Send>>>,
}

/// What one band's forward pass keeps for its backward pass.
struct BandCache<T> {
    proj: Vec<Vec<T>>,
    out: Vec<T>,
    filter: Cache<T>,
    dec_in: Vec<T>,
    dec: Vec<Vec<T>>,
    hp: Vec<T>,
    prior: Vec<Vec<T>>,
}

/// Each MLP's layer parameters for band `j`, and where they sit in the packed vector.
struct Layout3<'a, T> {
    proj: Vec<LayerParams<'a, T>>,
    dec: Vec<LayerParams<'a, T>>,
    prior: Vec<LayerParams<'a, T>>,
    carry: Option<&'a [T]>,
}

impl ElboOp {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        s: Sizes,
        d: usize,
        proj: Vec<usize>,
        dec: Vec<usize>,
        prior: Vec<usize>,
        floor: f64,
        residual: bool,
    ) -> Self {
        ElboOp { s, d, proj, dec, prior, floor, residual, cache: Mutex::new(None) }
    }

    fn kernels(&self) -> [MlpKernel; 3] {
        [&self.proj, &self.dec, &self.prior].map(|w| MlpKernel { widths: w.clone(), act: Activation::Tanh })
    }

    /// Offsets of every layer's weight and bias (each `K` bands long), MLP after MLP after the recurrence's
    /// parameters, then the carry's; and the packed length.
    fn offsets(&self) -> (Vec<Vec<(usize, usize)>>, usize, usize) {
        let (_, mut at) = self.s.offsets();
        let k = self.s.k;
        let mlps = [&self.proj, &self.dec, &self.prior]
            .iter()
            .map(|widths| {
                widths
                    .windows(2)
                    .map(|w| {
                        let wo = at;
                        at += k * w[0] * w[1];
                        let bo = at;
                        at += k * w[1];
                        (wo, bo)
                    })
                    .collect()
            })
            .collect();
        let carry = at;
        if self.residual {
            at += k * self.d;
        }
        (mlps, carry, at)
    }

    fn band<'a, T: Real>(&self, p: &'a [T], j: usize) -> Layout3<'a, T> {
        let (offs, carry, _) = self.offsets();
        let layers = |m: usize, widths: &[usize]| -> Vec<LayerParams<'a, T>> {
            offs[m]
                .iter()
                .zip(widths.windows(2))
                .map(|(&(wo, bo), w)| {
                    let (fi, fo) = (w[0], w[1]);
                    (&p[wo + j * fi * fo..wo + (j + 1) * fi * fo], &p[bo + j * fo..bo + (j + 1) * fo])
                })
                .collect()
        };
        let d = self.d;
        Layout3 {
            proj: layers(0, &self.proj),
            dec: layers(1, &self.dec),
            prior: layers(2, &self.prior),
            carry: self.residual.then(|| &p[carry + j * d..carry + (j + 1) * d]),
        }
    }

    fn head(&self) -> Head {
        Head { k: 1, m: self.s.t * self.s.n, d: self.d, n: self.s.n, floor: self.floor }
    }

    /// Band `j`: its summed log-density and summed KL, and what its backward pass needs.
    fn forward_band<T: Real>(&self, p: &[T], x: &[T], eps: &[T], j: usize) -> (T, T, BandCache<T>) {
        let s = self.s;
        let (rows, (h, f, z)) = (s.t * s.n, (s.h, s.f, s.z));
        let o = s.out();
        let floor = T::from_f64(self.floor);
        let [proj, dec, prior] = self.kernels();
        let b = self.band(p, j);
        let proj_outs = proj.forward(&b.proj, x, rows, proj.layers());
        let mut out = vec![T::zero(); rows * o];
        let filter = forward_band(p, proj_outs.last().expect("layers"), eps, &s, floor, j, &mut out);
        // The decoder reads [φ^z, h_{t-1}], the prior h_{t-1}: rows of the recurrence's output.
        let mut dec_in = Vec::with_capacity(rows * (f + h));
        let mut hp = Vec::with_capacity(rows * h);
        for row in out.chunks_exact(o) {
            dec_in.extend_from_slice(&row[h..h + f]);
            dec_in.extend_from_slice(&row[..h]);
            hp.extend_from_slice(&row[..h]);
        }
        let mut dec_outs = dec.forward(&b.dec, &dec_in, rows, dec.layers());
        let mut prior_outs = prior.forward(&b.prior, &hp, rows, prior.layers());
        let raw = dec_outs.pop().expect("layers");
        let recon = self.head().fwd(&raw, x, b.carry)[0];
        let praw = prior_outs.pop().expect("layers");
        let (half, one) = (T::from_f64(0.5), T::one());
        let mut kl = 0.0f64;
        for (row, pr) in out.chunks_exact(o).zip(praw.chunks_exact(2 * z)) {
            let (mu, var) = (&row[h + f..h + f + z], &row[h + f + z..h + f + 2 * z]);
            for i in 0..z {
                let pv = softplus(pr[z + i]) + floor;
                let e = mu[i] - pr[i];
                kl += (half * (pv.ln() - var[i].ln() + (var[i] + e * e) / pv - one)).to_f64();
            }
        }
        // The backward pass needs the heads' raw outputs too: keep them as the last "layer".
        dec_outs.push(raw);
        prior_outs.push(praw);
        let cache = BandCache { proj: proj_outs, out, filter, dec_in, dec: dec_outs, hp, prior: prior_outs };
        (recon, T::from_f64(kl), cache)
    }

    /// Band `j`'s backward pass from the gradients `g_rec`, `g_kl` of its two outputs: its parameters'
    /// gradients written into `gp`.
    #[allow(clippy::too_many_arguments)]
    fn backward_band<T: Real>(
        &self,
        p: &[T],
        x: &[T],
        eps: &[T],
        c: &BandCache<T>,
        g_rec: T,
        g_kl: T,
        j: usize,
        gp: &mut [T],
    ) {
        let s = self.s;
        let (rows, (h, f, z)) = (s.t * s.n, (s.h, s.f, s.z));
        let o = s.out();
        let (floor, half, one) = (T::from_f64(self.floor), T::from_f64(0.5), T::one());
        let [proj, dec, prior] = self.kernels();
        let b = self.band(p, j);
        let (offs, carry_at, _) = self.offsets();
        // The decoder: the head, then its MLP into the gradient of [φ^z, h_{t-1}].
        let raw = c.dec.last().expect("raw");
        let (graw, gc) = self.head().bwd(raw, x, b.carry, &[g_rec]);
        let mut gdec_in = vec![T::zero(); rows * (f + h)];
        let dec_grads =
            dec.backward(&b.dec, &c.dec_in, &c.dec[..dec.layers() - 1], graw, rows, Some(&mut gdec_in));
        // The KL into the posterior's moments and the prior's raw output, then the prior's MLP into h_{t-1}.
        let praw = c.prior.last().expect("raw");
        let mut gpraw = vec![T::zero(); rows * 2 * z];
        let mut g = vec![T::zero(); rows * o]; // the recurrence's output rows [h, φ^z, μ, σ², z]
        for r in 0..rows {
            let row = &c.out[r * o..(r + 1) * o];
            let (mu, var) = (&row[h + f..h + f + z], &row[h + f + z..h + f + 2 * z]);
            let pr = &praw[r * 2 * z..(r + 1) * 2 * z];
            let (gm, gv) = g[r * o + h + f..r * o + h + f + 2 * z].split_at_mut(z);
            let (gpm, gpv) = gpraw[r * 2 * z..(r + 1) * 2 * z].split_at_mut(z);
            for i in 0..z {
                let (sp, sig) = softplus_sigmoid(pr[z + i]);
                let inv = one / (sp + floor);
                let e = mu[i] - pr[i];
                gm[i] = g_kl * e * inv;
                gv[i] = g_kl * half * (inv - one / var[i]);
                gpm[i] = T::zero() - gm[i];
                gpv[i] = g_kl * half * (inv - (var[i] + e * e) * inv * inv) * sig;
            }
        }
        let mut ghp = vec![T::zero(); rows * h];
        let prior_grads =
            prior.backward(&b.prior, &c.hp, &c.prior[..prior.layers() - 1], gpraw, rows, Some(&mut ghp));
        for r in 0..rows {
            let gd = &gdec_in[r * (f + h)..(r + 1) * (f + h)];
            let gr = &mut g[r * o..r * o + h + f];
            for i in 0..h {
                gr[i] = gd[f + i] + ghp[r * h + i];
            }
            gr[h..h + f].copy_from_slice(&gd[..f]);
        }
        // The recurrence, then the projection (the data needs no gradient).
        let mut da = vec![T::zero(); rows * s.w()];
        backward_band(p, &c.out, eps, &s, &c.filter, &g, j, &mut da, gp);
        let proj_grads = proj.backward(&b.proj, x, &c.proj[..proj.layers() - 1], da, rows, None);
        for (m, (grads, widths)) in
            [(proj_grads, &self.proj), (dec_grads, &self.dec), (prior_grads, &self.prior)]
                .into_iter()
                .enumerate()
        {
            for ((gw, gb), (&(wo, bo), w)) in grads.iter().zip(offs[m].iter().zip(widths.windows(2))) {
                let (fi, fo) = (w[0], w[1]);
                gp[wo + j * fi * fo..wo + (j + 1) * fi * fo].copy_from_slice(gw);
                gp[bo + j * fo..bo + (j + 1) * fo].copy_from_slice(gb);
            }
        }
        if self.residual {
            gp[carry_at + j * self.d..carry_at + (j + 1) * self.d].copy_from_slice(&gc);
        }
    }

    fn fwd<T: Real>(&self, p: &[T], x: &[T], eps: &[T]) -> Vec<T> {
        let s = self.s;
        let (bx, be) = (s.t * s.n * self.d, s.t * s.n * s.z);
        // Bands are independent: one task each when rayon has more than one thread.
        let bands: Vec<(T, T, BandCache<T>)> =
            per_band(s.k, |j| self.forward_band(p, &x[j * bx..(j + 1) * bx], &eps[j * be..(j + 1) * be], j));
        let mut out = vec![T::zero(); 2 * s.k];
        let mut caches = Vec::with_capacity(s.k);
        for (j, (rec, kl, c)) in bands.into_iter().enumerate() {
            out[j] = rec;
            out[s.k + j] = kl;
            caches.push(c);
        }
        if let Ok(mut slot) = self.cache.lock() {
            *slot = Some(Box::new(caches));
        }
        out
    }

    fn bwd_t<T: Real + candle_core::WithDType>(
        &self,
        p: &Tensor,
        x: &Tensor,
        eps: &Tensor,
        grad: &Tensor,
    ) -> Result<Tensor> {
        let s = self.s;
        let (bx, be) = (s.t * s.n * self.d, s.t * s.n * s.z);
        let (pv, xv, ev, gv) = (values::<T>(p)?, values::<T>(x)?, values::<T>(eps)?, values::<T>(grad)?);
        let kept = self.cache.lock().ok().and_then(|mut slot| slot.take());
        let caches: Vec<BandCache<T>> = match kept.and_then(|c| c.downcast::<Vec<BandCache<T>>>().ok()) {
            Some(c) => *c,
            None => (0..s.k)
                .map(|j| self.forward_band(&pv, &xv[j * bx..(j + 1) * bx], &ev[j * be..(j + 1) * be], j).2)
                .collect(),
        };
        // Each band writes only its own parameters' slots: per-band vectors, summed.
        let grads: Vec<Vec<T>> = per_band(s.k, |j| {
            let mut gp = vec![T::zero(); pv.len()];
            let (xj, ej) = (&xv[j * bx..(j + 1) * bx], &ev[j * be..(j + 1) * be]);
            self.backward_band(&pv, xj, ej, &caches[j], gv[j], gv[s.k + j], j, &mut gp);
            gp
        });
        let mut bands = grads.into_iter();
        let mut gp = bands.next().unwrap_or_else(|| vec![T::zero(); pv.len()]);
        for g in bands {
            for (a, b) in gp.iter_mut().zip(g) {
                *a += b;
            }
        }
        Tensor::from_vec(gp, pv.len(), p.device())
    }
}

impl CustomOp3 for ElboOp {
    fn name(&self) -> &'static str {
        "vrnn-band-elbo"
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
        let s = self.s;
        let (np, nx, ne) = (self.offsets().2, s.k * s.t * s.n * self.d, s.k * s.t * s.n * s.z);
        let out = match s1 {
            CpuStorage::F32(_) => f32::storage(self.fwd(
                storage_slice::<f32>(s1, l1, Some(np), OP, "parameters")?,
                storage_slice(s2, l2, Some(nx), OP, "bands")?,
                storage_slice(s3, l3, Some(ne), OP, "noise")?,
            )),
            CpuStorage::F64(_) => f64::storage(self.fwd(
                storage_slice::<f64>(s1, l1, Some(np), OP, "parameters")?,
                storage_slice(s2, l2, Some(nx), OP, "bands")?,
                storage_slice(s3, l3, Some(ne), OP, "noise")?,
            )),
            _ => candle_core::bail!("{OP}: f32 or f64 only"),
        };
        Ok((out, Shape::from(2 * s.k)))
    }

    fn bwd(
        &self,
        p: &Tensor,
        x: &Tensor,
        eps: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let gp = match p.dtype() {
            DType::F32 => self.bwd_t::<f32>(p, x, eps, grad)?,
            DType::F64 => self.bwd_t::<f64>(p, x, eps, grad)?,
            other => candle_core::bail!("{OP}: f32 or f64 only, got {other:?}"),
        };
        Ok((Some(gp), None, None))
    }
}
