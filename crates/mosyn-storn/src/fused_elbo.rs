//! STORN's band ELBO for training as one candle op (a [`BandElboKernel`] in mosyn-elbo's op shell): per band the inference GRU over the band, the posterior and
//! its draw, the generative GRU on `[z_t, x_{t-1}]`, the decoder and its Gaussian log-density (with the residual
//! carry), and the KL to N(0, I), forward and backward by hand on per-band slices with the shared kernels
//! ([`GruScan`], [`MlpKernel`], the Gaussian head).
//!
//! Why one op: candle's backward pass gives every tracked tensor a zero-filled gradient and adds into it, and
//! every `narrow` a zero-padded copy of its source; the posterior's head, the draw and the KL were a dozen such
//! nodes on `(K, T, N, Z)` tensors, and the GRUs' inputs and outputs more on `(K, T, N, 3H)`. Here the only
//! tracked tensors are the packed parameters and the `(2K)` output: per band the summed log-density, then per
//! band the summed KL. Same values and gradients as the graph (`Storn::graph_terms`), tested to 1e-10 in f64.

use mosyn_nn::Activation;
use mosyn_nn::kernels::{
    BandElboKernel, Carried, GruScan, Head, LayerParams, MlpKernel, Real, ScanCache, affine_new, gemm,
    softplus, split_fed, view,
};
use ndarray::ArrayViewMut2;

/// Sizes: bands, frames, rows a frame, frame dimension, latent, inference and generative states.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sizes {
    pub k: usize,
    pub t: usize,
    pub n: usize,
    pub d: usize,
    pub z: usize,
    pub hq: usize,
    pub h: usize,
}

/// The op: sizes, the decoder's widths and activation, the variance floor, whether the decoder is residual
/// (then the packed parameters end with the carry `c`, `K x D`, or per band `c` then the velocity carry `a`,
/// `K x 2D`, with `velocity`), and whether the generative path is fed other
/// previous frames than the data (`fed`: each band's data is then followed by the frames fed back, of its size;
/// see `StornConfig::input_noise`).
pub(crate) struct ElboKernel {
    pub s: Sizes,
    pub dec: MlpKernel,
    pub floor: f64,
    pub residual: bool,
    pub velocity: bool,
    pub fed: bool,
}

/// What one band's forward pass keeps for its backward pass.
pub(crate) struct BandCache<T> {
    states_q: Vec<T>,
    scan_q: ScanCache<T>,
    raw_var: Vec<T>,
    var: Vec<T>,
    sd: Vec<T>,
    mu: Vec<T>,
    z: Vec<T>,
    states: Vec<T>,
    scan: ScanCache<T>,
    dec: Vec<Vec<T>>,
}

/// One band's parameters, in packing order.
struct Band<'a, T> {
    wiq: &'a [T],
    biq: &'a [T],
    whq: &'a [T],
    bhq: &'a [T],
    wp: &'a [T],
    bp: &'a [T],
    wig: &'a [T],
    big: &'a [T],
    whg: &'a [T],
    bhg: &'a [T],
    dec: Vec<LayerParams<'a, T>>,
    carry: Option<&'a [T]>,
}

impl ElboKernel {
    pub fn new(
        s: Sizes,
        dec_widths: Vec<usize>,
        act: Activation,
        floor: f64,
        residual: bool,
        fed: bool,
    ) -> Self {
        let dec = MlpKernel { widths: dec_widths, act };
        ElboKernel { s, dec, floor, residual, velocity: false, fed }
    }

    /// `(rows, cols)` of every packed parameter per band, in order: the inference GRU's input and hidden maps,
    /// the posterior, the generative GRU's input (`Z + D` rows: `z` first) and hidden maps, the decoder's layers,
    /// then the carry.
    fn shapes(&self) -> Vec<(usize, usize)> {
        let Sizes { d, z, hq, h, .. } = self.s;
        let mut v = vec![
            (d, 3 * hq),
            (1, 3 * hq),
            (hq, 3 * hq),
            (1, 3 * hq),
            (hq, 2 * z),
            (1, 2 * z),
            (z + d, 3 * h),
            (1, 3 * h),
            (h, 3 * h),
            (1, 3 * h),
        ];
        for w in self.dec.widths.windows(2) {
            v.push((w[0], w[1]));
            v.push((1, w[1]));
        }
        if self.residual {
            v.push((1, if self.velocity { 2 * d } else { d }));
        }
        v
    }

    /// Where each parameter's band `j` sits in the packed vector, and the packed length.
    fn ranges(&self, j: usize) -> (Vec<std::ops::Range<usize>>, usize) {
        let mut at = 0;
        let r = self
            .shapes()
            .iter()
            .map(|(r, c)| {
                let len = r * c;
                let range = at + j * len..at + (j + 1) * len;
                at += self.s.k * len;
                range
            })
            .collect();
        (r, at)
    }

    fn band<'a, T: Real>(&self, p: &'a [T], j: usize) -> Band<'a, T> {
        let (r, _) = self.ranges(j);
        let part = |i: usize| &p[r[i].clone()];
        let layers = self.dec.layers();
        Band {
            wiq: part(0),
            biq: part(1),
            whq: part(2),
            bhq: part(3),
            wp: part(4),
            bp: part(5),
            wig: part(6),
            big: part(7),
            whg: part(8),
            bhg: part(9),
            dec: (0..layers).map(|l| (part(10 + 2 * l), part(11 + 2 * l))).collect(),
            carry: self.residual.then(|| part(10 + 2 * layers)),
        }
    }

    fn scans(&self) -> (GruScan, GruScan) {
        let Sizes { t, n, hq, h, .. } = self.s;
        (GruScan { t, b: n, h: hq, reverse: false }, GruScan { t, b: n, h, reverse: false })
    }
}

impl BandElboKernel for ElboKernel {
    type Cache<T: Real + 'static> = BandCache<T>;
    const NAME: &'static str = "storn band elbo";

    fn bands(&self) -> usize {
        self.s.k
    }

    fn lens(&self) -> (usize, usize, usize) {
        let x = self.s.t * self.s.n * self.s.d * if self.fed { 2 } else { 1 };
        (self.ranges(0).1, x, self.s.t * self.s.n * self.s.z)
    }

    /// Band `j`: its summed log-density and summed KL, and what its backward pass needs.
    fn forward_band<T: Real + 'static>(&self, p: &[T], x: &[T], eps: &[T], j: usize) -> (T, T, BandCache<T>) {
        let Sizes { t, n, d, z, hq, h, .. } = self.s;
        let rows = t * n;
        let b = self.band(p, j);
        let (x, fed) = split_fed(x, self.fed);
        let (scan_q, scan_g) = self.scans();
        let (floor, half, one) = (T::from_f64(self.floor), T::from_f64(0.5), T::one());
        // Inference: s_t = GRU_q(x_t, s_{t-1}); q(z_t) from s_t; the draw.
        let gi = affine_new(x, b.wiq, b.biq, rows, d, 3 * hq);
        let mut states_q = vec![T::zero(); rows * hq];
        let cache_q = scan_q.forward(b.whq, b.bhq, &gi, &mut states_q);
        let q = affine_new(&states_q, b.wp, b.bp, rows, hq, 2 * z);
        let (mut mu, mut raw_var) = (vec![T::zero(); rows * z], vec![T::zero(); rows * z]);
        let (mut var, mut sd, mut zs) =
            (vec![T::zero(); rows * z], vec![T::zero(); rows * z], vec![T::zero(); rows * z]);
        let mut kl = 0.0f64;
        for r in 0..rows {
            for i in 0..z {
                let (m, rv) = (q[r * 2 * z + i], q[r * 2 * z + z + i]);
                let v = softplus(rv) + floor;
                let s = v.sqrt();
                let k = r * z + i;
                (mu[k], raw_var[k], var[k], sd[k]) = (m, rv, v, s);
                zs[k] = m + s * eps[k];
                kl += (half * (v + m * m - one - v.ln())).to_f64();
            }
        }
        // Generative: h_t = GRU_g([z_t, x_{t-1}], h_{t-1}), x_0 = 0; the input gates as z W_z + b + x_{t-1} W_x.
        let mut gg = affine_new(&zs, &b.wig[..z * 3 * h], b.big, rows, z, 3 * h);
        if t > 1 {
            let prev = rows - n;
            gemm(
                T::one(),
                &view(&fed[..prev * d], prev, d),
                &view(&b.wig[z * 3 * h..], d, 3 * h),
                T::one(),
                &mut ArrayViewMut2::from_shape((prev, 3 * h), &mut gg[n * 3 * h..]).expect("size"),
            );
        }
        let mut states = vec![T::zero(); rows * h];
        let cache_g = scan_g.forward(b.whg, b.bhg, &gg, &mut states);
        let dec = self.dec.forward(&b.dec, &states, rows, self.dec.layers());
        let head = Head { k: 1, m: rows, d, n, floor: self.floor };
        let recon = head.fwd(
            dec.last().expect("layers"),
            x,
            b.carry.map(|c| Carried::band(c, self.velocity, fed, x)),
        )[0];
        let cache =
            BandCache { states_q, scan_q: cache_q, raw_var, var, sd, mu, z: zs, states, scan: cache_g, dec };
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
        let Sizes { t, n, d, z, hq, h, .. } = self.s;
        let rows = t * n;
        let b = self.band(p, j);
        let (scan_q, scan_g) = self.scans();
        let (half, one) = (T::from_f64(0.5), T::one());
        let (x, fed) = split_fed(x, self.fed);
        let (r, _) = self.ranges(j);
        let mut put = |i: usize, g: &[T]| gp[r[i].clone()].copy_from_slice(g);
        // The decoder, then the generative GRU.
        let head = Head { k: 1, m: rows, d, n, floor: self.floor };
        let (graw, gc) = head.bwd(
            c.dec.last().expect("layers"),
            x,
            b.carry.map(|c| Carried::band(c, self.velocity, fed, x)),
            &[g_rec],
        );
        let layers = self.dec.layers();
        let mut dstates = vec![T::zero(); rows * h];
        let dec_grads =
            self.dec.backward(&b.dec, &c.states, &c.dec[..layers - 1], graw, rows, Some(&mut dstates));
        let mut dgg = vec![T::zero(); rows * 3 * h];
        let (mut gwh, mut gbh) = (vec![T::zero(); h * 3 * h], vec![T::zero(); 3 * h]);
        scan_g.backward(b.whg, &c.scan, &dstates, &mut dgg, &mut gwh, &mut gbh);
        put(8, &gwh);
        put(9, &gbh);
        // The generative input gates: W_x from the previous frames, then W_z and the bias as one layer (into dz).
        let mut gwig = vec![T::zero(); (z + d) * 3 * h];
        if t > 1 {
            let prev = rows - n;
            gemm(
                one,
                &view(&fed[..prev * d], prev, d).t(),
                &view(&dgg[n * 3 * h..], prev, 3 * h),
                T::zero(),
                &mut ArrayViewMut2::from_shape((d, 3 * h), &mut gwig[z * 3 * h..]).expect("size"),
            );
        }
        let from_z = MlpKernel { widths: vec![z, 3 * h], act: Activation::Tanh };
        let mut dz = vec![T::zero(); rows * z];
        let gz = from_z.backward(&[(&b.wig[..z * 3 * h], b.big)], &c.z, &[], dgg, rows, Some(&mut dz));
        gwig[..z * 3 * h].copy_from_slice(&gz[0].0);
        put(6, &gwig);
        put(7, &gz[0].1);
        // The draw z = μ + σ ε and the KL to N(0, I), into the posterior head's raw output.
        let mut dq = vec![T::zero(); rows * 2 * z];
        for row in 0..rows {
            for i in 0..z {
                let k = row * z + i;
                let (m, v, s) = (c.mu[k], c.var[k], c.sd[k]);
                let dmu = dz[k] + g_kl * m;
                let dvar = dz[k] * eps[k] * half / s + g_kl * half * (one - one / v);
                dq[row * 2 * z + i] = dmu;
                dq[row * 2 * z + z + i] = dvar * c.raw_var[k].sigmoid();
            }
        }
        let post = MlpKernel { widths: vec![hq, 2 * z], act: Activation::Tanh };
        let mut dsq = vec![T::zero(); rows * hq];
        let gpost = post.backward(&[(b.wp, b.bp)], &c.states_q, &[], dq, rows, Some(&mut dsq));
        put(4, &gpost[0].0);
        put(5, &gpost[0].1);
        // The inference GRU and its input map (the data needs no gradient).
        let mut dgi = vec![T::zero(); rows * 3 * hq];
        let (mut gwq, mut gbq) = (vec![T::zero(); hq * 3 * hq], vec![T::zero(); 3 * hq]);
        scan_q.backward(b.whq, &c.scan_q, &dsq, &mut dgi, &mut gwq, &mut gbq);
        put(2, &gwq);
        put(3, &gbq);
        let input = MlpKernel { widths: vec![d, 3 * hq], act: Activation::Tanh };
        let gin = input.backward(&[(b.wiq, b.biq)], x, &[], dgi, rows, None);
        put(0, &gin[0].0);
        put(1, &gin[0].1);
        for (l, (gw, gb)) in dec_grads.iter().enumerate() {
            put(10 + 2 * l, gw);
            put(11 + 2 * l, gb);
        }
        if self.residual {
            put(10 + 2 * layers, &gc);
        }
    }
}
