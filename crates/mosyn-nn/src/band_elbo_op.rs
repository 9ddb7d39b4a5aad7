//! The shell of a model's one-op training ELBO: a [`BandElboKernel`] says how one band's summed log-density and
//! summed KL are computed and differentiated on slices; [`band_elbo_op`] makes that a candle op over the packed
//! parameters, the band-major data and the noise, with its `(2K)` output (per band the log-density, then per band
//! the KL), the bands in parallel at more than one thread ([`crate::per_band`]), and the forward pass's caches
//! kept for the backward pass. The VRNN and STORN crates implement the kernel.

use crate::NnError;
use std::any::Any;
use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};

use crate::per_band::per_band;
use crate::real::Real;
use crate::storage::{storage_slice, values};

/// One band's training ELBO terms, forward and backward, on slices.
pub trait BandElboKernel: Send + Sync + 'static {
    /// What a band's forward pass keeps for its backward pass.
    type Cache<T: Real + 'static>: Send + Sync + 'static;
    /// The op's name in errors.
    const NAME: &'static str;
    /// Bands `K`.
    fn bands(&self) -> usize;
    /// Lengths of the packed parameters, of one band's data and of one band's noise.
    fn lens(&self) -> (usize, usize, usize);
    /// Band `j`'s summed log-density and summed KL from its data `x` and noise `eps`.
    fn forward_band<T: Real + 'static>(
        &self,
        p: &[T],
        x: &[T],
        eps: &[T],
        j: usize,
    ) -> (T, T, Self::Cache<T>);
    /// Band `j`'s parameter gradients from those of its two outputs, written into `gp` (packed, zeros elsewhere).
    #[allow(clippy::too_many_arguments)]
    fn backward_band<T: Real + 'static>(
        &self,
        p: &[T],
        x: &[T],
        eps: &[T],
        cache: &Self::Cache<T>,
        g_rec: T,
        g_kl: T,
        j: usize,
        gp: &mut [T],
    );
}

/// A band's slice of an op's data as the scored frames and the previous frames its model was fed: with `fed`
/// the slice is the data followed by those frames, of its size (`recurrent::data_and_noisy_frames`); without,
/// both are the data.
pub fn split_fed<T>(x: &[T], fed: bool) -> (&[T], &[T]) {
    if fed { x.split_at(x.len() / 2) } else { (x, x) }
}

/// `(2K)`: per band `sum log p(x | ·)`, then per band the summed KL, for packed parameters `packed`, band-major
/// data `x` (`K` bands of the kernel's data length) and noise `eps`, differentiable in `packed`.
pub fn band_elbo_op<K: BandElboKernel>(
    kernel: K,
    packed: &Tensor,
    x: &Tensor,
    eps: &Tensor,
) -> Result<Tensor> {
    let (x, eps) = (x.to_dtype(packed.dtype())?.contiguous()?, eps.to_dtype(packed.dtype())?.contiguous()?);
    packed.contiguous()?.apply_op3(&x, &eps, ElboOp { kernel, cache: Mutex::new(None) })
}

struct ElboOp<K> {
    kernel: K,
    cache: Mutex<Option<Box<dyn Any + Send>>>,
}

impl<K: BandElboKernel> ElboOp<K> {
    fn fwd<T: Real + 'static>(&self, p: &[T], x: &[T], eps: &[T]) -> Vec<T> {
        let (k, (_, bx, be)) = (self.kernel.bands(), self.kernel.lens());
        let bands = per_band(k, |j| {
            self.kernel.forward_band(p, &x[j * bx..(j + 1) * bx], &eps[j * be..(j + 1) * be], j)
        });
        let mut out = vec![T::zero(); 2 * k];
        let mut caches = Vec::with_capacity(k);
        for (j, (rec, kl, c)) in bands.into_iter().enumerate() {
            out[j] = rec;
            out[k + j] = kl;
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
        let (k, (_, bx, be)) = (self.kernel.bands(), self.kernel.lens());
        let (pv, xv, ev, gv) = (values::<T>(p)?, values::<T>(x)?, values::<T>(eps)?, values::<T>(grad)?);
        let kept = self.cache.lock().ok().and_then(|mut slot| slot.take());
        let caches: Vec<K::Cache<T>> = match kept.and_then(|c| c.downcast::<Vec<K::Cache<T>>>().ok()) {
            Some(c) => *c,
            None => (0..k)
                .map(|j| {
                    self.kernel.forward_band(&pv, &xv[j * bx..(j + 1) * bx], &ev[j * be..(j + 1) * be], j).2
                })
                .collect(),
        };
        // Each band writes only its own parameters' slots: per-band vectors, summed.
        let grads: Vec<Vec<T>> = per_band(k, |j| {
            let mut gp = vec![T::zero(); pv.len()];
            let (xj, ej) = (&xv[j * bx..(j + 1) * bx], &ev[j * be..(j + 1) * be]);
            self.kernel.backward_band(&pv, xj, ej, &caches[j], gv[j], gv[k + j], j, &mut gp);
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

impl<K: BandElboKernel> CustomOp3 for ElboOp<K> {
    fn name(&self) -> &'static str {
        K::NAME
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
        let (k, (np, bx, be)) = (self.kernel.bands(), self.kernel.lens());
        let (nx, ne, op) = (k * bx, k * be, K::NAME);
        let out = match s1 {
            CpuStorage::F32(_) => f32::storage(self.fwd(
                storage_slice::<f32>(s1, l1, Some(np), op, "parameters")?,
                storage_slice(s2, l2, Some(nx), op, "bands")?,
                storage_slice(s3, l3, Some(ne), op, "noise")?,
            )),
            CpuStorage::F64(_) => f64::storage(self.fwd(
                storage_slice::<f64>(s1, l1, Some(np), op, "parameters")?,
                storage_slice(s2, l2, Some(nx), op, "bands")?,
                storage_slice(s3, l3, Some(ne), op, "noise")?,
            )),
            _ => return Err(NnError::dtype(op, candle_core::backend::BackendStorage::dtype(s1))),
        };
        Ok((out, Shape::from(2 * k)))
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
            other => return Err(NnError::dtype(K::NAME, other)),
        };
        Ok((Some(gp), None, None))
    }
}
