//! The VRNN's band ELBO for training (tanh activations) as one candle op (a [`BandElboKernel`] in mosyn-elbo's op shell): per band, the projection
//! `a_t = from_x(φ^x(x_t))`, the posterior recurrence ([`crate::fused`]), the decoder and its Gaussian
//! log-density (with the residual carry), the prior and the closed-form KL, forward and backward by hand.
//!
//! Why one op: candle's backward pass gives every tracked tensor a zero-filled gradient and adds into it, and
//! every `narrow` a zero-padded copy of its source. With the recurrence, decoder, prior and KL as separate nodes,
//! that bookkeeping on the `(K, T, N, ·)` intermediates cost more than their arithmetic. Here the only tracked
//! tensors are the packed parameters and the `(2K)` output: per band the summed log-density, then per band the
//! summed KL. Same values and gradients as the graph (`Vrnn::terms` unfused), tested to 1e-10 in f64.

use mosyn_nn::Activation;
use mosyn_nn::kernels::{
    BandElboKernel, Carried, Head, LayerParams, MlpKernel, Real, softplus, softplus_sigmoid, split_fed,
};

use crate::fused::{Cache, Sizes, backward_band, forward_band};

/// The op: the recurrence's sizes, the frame dimension `d`, the three MLPs' widths, the variance floor and
/// whether the decoder is residual (then the packed parameters end with the carry `c`, `K x D`, or with a
/// velocity carry per band `c` then `a`, `K x 2D`).
pub(crate) struct ElboKernel {
    pub s: Sizes,
    pub d: usize,
    pub proj: Vec<usize>,
    pub dec: Vec<usize>,
    pub prior: Vec<usize>,
    pub floor: f64,
    pub residual: bool,
    /// With `residual`: the carry holds a velocity carry too. Off from [`ElboKernel::new`].
    pub velocity: bool,
    /// The carry's previous frames are not the data: each band's data is followed by them, of its size (see
    /// `VrnnConfig::input_noise`). Off from [`ElboKernel::new`].
    pub fed: bool,
    /// With `fed`: the GRU's input gates read the projection of the fed frames, the encoder's that of the data
    /// (`VrnnConfig::noisy_recurrence`). Off from [`ElboKernel::new`].
    pub fed_recurrence: bool,
}

/// What one band's forward pass keeps for its backward pass.
pub(crate) struct BandCache<T> {
    proj: Vec<Vec<T>>,
    /// The projection's outputs for the fed frames (with `fed_recurrence`).
    proj_fed: Option<Vec<Vec<T>>>,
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

impl ElboKernel {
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
        ElboKernel {
            s,
            d,
            proj,
            dec,
            prior,
            floor,
            residual,
            velocity: false,
            fed: false,
            fed_recurrence: false,
        }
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
            at += k * self.carry_len();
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
        let w = self.carry_len();
        Layout3 {
            proj: layers(0, &self.proj),
            dec: layers(1, &self.dec),
            prior: layers(2, &self.prior),
            carry: self.residual.then(|| &p[carry + j * w..carry + (j + 1) * w]),
        }
    }

    /// A band's carry coefficients: `c`, then `a` with a velocity carry.
    fn carry_len(&self) -> usize {
        if self.velocity { 2 * self.d } else { self.d }
    }

    fn head(&self) -> Head {
        Head { k: 1, m: self.s.t * self.s.n, d: self.d, n: self.s.n, floor: self.floor }
    }
}

impl BandElboKernel for ElboKernel {
    type Cache<T: Real + 'static> = BandCache<T>;
    const NAME: &'static str = "vrnn band elbo";

    fn bands(&self) -> usize {
        self.s.k
    }

    fn lens(&self) -> (usize, usize, usize) {
        let x = self.s.t * self.s.n * self.d * if self.fed { 2 } else { 1 };
        (self.offsets().2, x, self.s.t * self.s.n * self.s.z)
    }

    /// Band `j`: its summed log-density and summed KL, and what its backward pass needs.
    fn forward_band<T: Real + 'static>(&self, p: &[T], x: &[T], eps: &[T], j: usize) -> (T, T, BandCache<T>) {
        let (x, fed) = split_fed(x, self.fed);
        let s = self.s;
        let (rows, (h, f, z)) = (s.t * s.n, (s.h, s.f, s.z));
        let o = s.out();
        let floor = T::from_f64(self.floor);
        let [proj, dec, prior] = self.kernels();
        let b = self.band(p, j);
        let proj_outs = proj.forward(&b.proj, x, rows, proj.layers());
        let proj_fed =
            (self.fed && self.fed_recurrence).then(|| proj.forward(&b.proj, fed, rows, proj.layers()));
        let a = match &proj_fed {
            // Per row the encoder's first `m` columns from the data, the GRU's gates from the fed frames.
            Some(pf) => {
                let (mut a, af) = (proj_outs.last().expect("layers").clone(), pf.last().expect("layers"));
                for (row, rf) in a.chunks_exact_mut(s.w()).zip(af.chunks_exact(s.w())) {
                    row[s.m..].copy_from_slice(&rf[s.m..]);
                }
                std::borrow::Cow::Owned(a)
            }
            None => std::borrow::Cow::Borrowed(proj_outs.last().expect("layers")),
        };
        let mut out = vec![T::zero(); rows * o];
        let filter = forward_band(p, &a, eps, &s, floor, j, &mut out);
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
        let recon = self.head().fwd(&raw, x, b.carry.map(|c| Carried::band(c, self.velocity, fed, x)))[0];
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
        let cache = BandCache {
            proj: proj_outs,
            proj_fed,
            out,
            filter,
            dec_in,
            dec: dec_outs,
            hp,
            prior: prior_outs,
        };
        (recon, T::from_f64(kl), cache)
    }

    /// Band `j`'s backward pass from the gradients `g_rec`, `g_kl` of its two outputs: its parameters'
    /// gradients written into `gp`.
    #[allow(clippy::too_many_arguments)]
    fn backward_band<T: Real + 'static>(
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
        let (x, fed) = split_fed(x, self.fed);
        let s = self.s;
        let (rows, (h, f, z)) = (s.t * s.n, (s.h, s.f, s.z));
        let o = s.out();
        let (floor, half, one) = (T::from_f64(self.floor), T::from_f64(0.5), T::one());
        let [proj, dec, prior] = self.kernels();
        let b = self.band(p, j);
        let (offs, carry_at, _) = self.offsets();
        // The decoder: the head, then its MLP into the gradient of [φ^z, h_{t-1}].
        let raw = c.dec.last().expect("raw");
        let (graw, gc) =
            self.head().bwd(raw, x, b.carry.map(|c| Carried::band(c, self.velocity, fed, x)), &[g_rec]);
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
        let hidden = proj.layers() - 1;
        let proj_grads = match &c.proj_fed {
            // The encoder's columns came from the data, the GRU's from the fed frames: each projection gets its
            // columns' gradient, and the parameters the sum.
            Some(pf) => {
                let mut da_fed = da.clone();
                for (row, rf) in da.chunks_exact_mut(s.w()).zip(da_fed.chunks_exact_mut(s.w())) {
                    row[s.m..].fill(T::zero());
                    rf[..s.m].fill(T::zero());
                }
                let from_data = proj.backward(&b.proj, x, &c.proj[..hidden], da, rows, None);
                let from_fed = proj.backward(&b.proj, fed, &pf[..hidden], da_fed, rows, None);
                from_data
                    .into_iter()
                    .zip(from_fed)
                    .map(|((mut gw, mut gb), (fw, fb))| {
                        gw.iter_mut().zip(fw).for_each(|(a, b)| *a += b);
                        gb.iter_mut().zip(fb).for_each(|(a, b)| *a += b);
                        (gw, gb)
                    })
                    .collect()
            }
            None => proj.backward(&b.proj, x, &c.proj[..hidden], da, rows, None),
        };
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
            let w = self.carry_len();
            gp[carry_at + j * w..carry_at + (j + 1) * w].copy_from_slice(&gc);
        }
    }
}
