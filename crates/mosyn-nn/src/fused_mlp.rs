//! `K` per-band MLPs plus an optional fixed linear map, `f(x) = x A + MLP(x)`, as one candle op with a
//! hand-written backward: the form of an ODE field evaluated hundreds of times per solve, where one graph node
//! per evaluation instead of ten is most of the cost. Same results as [`super::BandMlp::forward`].

use crate::NnError;
use std::any::Any;
use std::sync::{Arc, Mutex};

use crate::gemm::gemm;
use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};
use ndarray::ArrayViewMut2;

use crate::activation::Activation;
use crate::mlp::BandMlp;
use crate::mlp_kernel::{LayerParams, MlpKernel};
use crate::real::Real;
use crate::storage::{storage_slice, values, view};

/// A [`BandMlp`] with its parameters packed once (a differentiable `cat`), to be evaluated many times.
#[derive(Debug, Clone)]
pub struct FusedBandMlp {
    packed: Tensor,
    /// `(K, in, in)` values in the parameters' dtype, fixed (no gradient), read once; or none.
    linear: Option<Arc<CpuStorage>>,
    widths: Vec<usize>,
    k: usize,
    act: Activation,
}

impl FusedBandMlp {
    /// Packs `mlp`'s parameters; `linear` (`(K, in, in)`, treated as a constant) is added as `x A`. Build it once
    /// per solve: gradients reach the MLP's variables through the packing.
    pub fn new(mlp: &BandMlp, linear: Option<&Tensor>) -> Result<FusedBandMlp> {
        let first = mlp.layers.first().ok_or_else(|| NnError::shape("fused MLP", "no layers"))?;
        let (k, d_in, _) = first.weight.dims3()?;
        let mut widths = vec![d_in];
        let mut parts = Vec::new();
        for l in &mlp.layers {
            widths.push(l.weight.dim(2)?);
            parts.push(l.weight.flatten_all()?);
            parts.push(l.bias.flatten_all()?);
        }
        if let Some(a) = linear
            && (a.dims() != [k, d_in, d_in] || widths.last() != Some(&d_in))
        {
            return Err(NnError::shape(
                "fused MLP",
                format!("linear part {:?} for widths {widths:?}", a.dims()),
            ));
        }
        let packed = Tensor::cat(&parts, 0)?;
        let linear = match linear {
            None => None,
            Some(a) => Some(Arc::new(match packed.dtype() {
                DType::F32 => f32::storage(values::<f32>(a)?),
                DType::F64 => f64::storage(values::<f64>(a)?),
                other => return Err(NnError::dtype("fused MLP", other)),
            })),
        };
        Ok(FusedBandMlp { packed, linear, widths, k, act: mlp.act })
    }

    /// `(K, ..., in)` -> `(K, ..., out)`: every row of every band (a frame-major `(K, T, N, in)` needs no reshape,
    /// which would be one more full-size node in the backward pass).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dims = x.dims();
        let (k, d) = (dims.first().copied().unwrap_or(0), dims.last().copied().unwrap_or(0));
        if dims.len() < 3 || k != self.k || d != self.widths[0] {
            let message = format!("input {:?} for {} bands of width {}", x.dims(), self.k, self.widths[0]);
            return Err(NnError::shape("fused MLP", message));
        }
        let n = dims[1..dims.len() - 1].iter().product();
        let mut out_dims = dims.to_vec();
        *out_dims.last_mut().expect("rank") = *self.widths.last().expect("widths");
        let op = FusedOp {
            widths: self.widths.clone(),
            k,
            n,
            out_dims,
            act: self.act,
            linear: self.linear.clone(),
            // Data inputs (untracked) need no gradient: skip that matmul.
            input_grad: x.track_op(),
            hidden: Mutex::new(None),
        };
        x.contiguous()?.apply_op2(&self.packed, op)
    }
}

struct FusedOp {
    widths: Vec<usize>,
    k: usize,
    n: usize,
    out_dims: Vec<usize>,
    act: Activation,
    linear: Option<Arc<CpuStorage>>,
    input_grad: bool,
    /// The forward pass's hidden layers' outputs per band (`Vec<Vec<Vec<T>>>`), kept for the backward pass,
    /// which otherwise recomputes them.
    hidden: Mutex<Option<Box<dyn Any + Send>>>,
}

impl FusedOp {
    fn kernel(&self) -> MlpKernel {
        MlpKernel { widths: self.widths.clone(), act: self.act }
    }

    /// Band `j`'s layer parameters in the packed vector.
    fn params<'a, T: Real>(&self, p: &'a [T], j: usize) -> Vec<LayerParams<'a, T>> {
        let mut at = 0;
        self.widths
            .windows(2)
            .map(|w| {
                let (fi, fo) = (w[0], w[1]);
                let wo = at;
                at += self.k * fi * fo;
                let bo = at;
                at += self.k * fo;
                (&p[wo + j * fi * fo..wo + (j + 1) * fi * fo], &p[bo + j * fo..bo + (j + 1) * fo])
            })
            .collect()
    }

    fn run_fwd<T: Real + candle_core::WithDType>(&self, x: &[T], p: &[T]) -> Result<CpuStorage> {
        let (k, n, d) = (self.k, self.n, self.widths[0]);
        let kernel = self.kernel();
        let layers = kernel.layers();
        let out_w = *self.widths.last().expect("widths");
        let a = self.linear.as_deref().and_then(T::slice);
        let mut out = Vec::with_capacity(k * n * out_w);
        let mut hidden = Vec::with_capacity(k);
        for j in 0..k {
            let xj = &x[j * n * d..(j + 1) * n * d];
            let mut outs = kernel.forward(&self.params(p, j), xj, n, layers);
            let mut y = outs.pop().expect("layers");
            if let Some(a) = a {
                gemm(
                    T::one(),
                    &view(xj, n, d),
                    &view(&a[j * d * d..(j + 1) * d * d], d, d),
                    T::one(),
                    &mut ArrayViewMut2::from_shape((n, out_w), &mut y[..]).expect("size"),
                );
            }
            out.append(&mut y);
            hidden.push(outs);
        }
        if let Ok(mut slot) = self.hidden.lock() {
            *slot = Some(Box::new(hidden));
        }
        Ok(T::storage(out))
    }

    fn run_bwd<T: Real + candle_core::WithDType>(
        &self,
        x: &Tensor,
        packed: &Tensor,
        grad: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let (k, n, d) = (self.k, self.n, self.widths[0]);
        let kernel = self.kernel();
        let layers = kernel.layers();
        let xs = values::<T>(x)?;
        let p = values::<T>(packed)?;
        let g_out = values::<T>(&grad.to_dtype(packed.dtype())?)?;
        let a = self.linear.as_deref().and_then(T::slice);
        let out_w = *self.widths.last().expect("widths");
        let mut gp = vec![T::zero(); p.len()];
        let mut gx = vec![T::zero(); k * n * d];
        let kept = self.hidden.lock().ok().and_then(|mut slot| slot.take());
        let mut kept = kept.and_then(|h| h.downcast::<Vec<Vec<Vec<T>>>>().ok()).map(|h| h.into_iter());
        for j in 0..k {
            let xj = &xs[j * n * d..(j + 1) * n * d];
            let params = self.params(&p, j);
            // The hidden layers' outputs of the forward pass, or recomputed when a second backward pass finds
            // them taken.
            let hidden = match kept.as_mut().and_then(|h| h.next()) {
                Some(h) => h,
                None => kernel.forward(&params, xj, n, layers - 1),
            };
            let g = g_out[j * n * out_w..(j + 1) * n * out_w].to_vec();
            let gxj = &mut gx[j * n * d..(j + 1) * n * d];
            if let (Some(a), true) = (a, self.input_grad) {
                gemm(
                    T::one(),
                    &view(&g, n, d),
                    &view(&a[j * d * d..(j + 1) * d * d], d, d).t(),
                    T::one(),
                    &mut ArrayViewMut2::from_shape((n, d), &mut gxj[..]).expect("size"),
                );
            }
            let grads = kernel.backward(&params, xj, &hidden, g, n, self.input_grad.then_some(gxj));
            let mut at = 0;
            for ((gw, gb), w) in grads.iter().zip(self.widths.windows(2)) {
                let (fi, fo) = (w[0], w[1]);
                gp[at + j * fi * fo..at + (j + 1) * fi * fo].copy_from_slice(gw);
                at += k * fi * fo;
                gp[at + j * fo..at + (j + 1) * fo].copy_from_slice(gb);
                at += k * fo;
            }
        }
        let dev = packed.device();
        Ok((Tensor::from_vec(gx, x.shape(), dev)?, Tensor::from_vec(gp, packed.dims1()?, dev)?))
    }
}

impl CustomOp2 for FusedOp {
    fn name(&self) -> &'static str {
        "fused-band-mlp"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let op = "fused MLP";
        let out = match s1 {
            CpuStorage::F32(_) => self.run_fwd(
                storage_slice::<f32>(s1, l1, None, op, "input")?,
                storage_slice(s2, l2, None, op, "parameters")?,
            )?,
            CpuStorage::F64(_) => self.run_fwd(
                storage_slice::<f64>(s1, l1, None, op, "input")?,
                storage_slice(s2, l2, None, op, "parameters")?,
            )?,
            _ => return Err(NnError::dtype("fused MLP", candle_core::backend::BackendStorage::dtype(s1))),
        };
        Ok((out, Shape::from(self.out_dims.clone())))
    }

    fn bwd(
        &self,
        x: &Tensor,
        packed: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (gx, gp) = match packed.dtype() {
            DType::F32 => self.run_bwd::<f32>(x, packed, grad_res)?,
            DType::F64 => self.run_bwd::<f64>(x, packed, grad_res)?,
            other => return Err(NnError::dtype("fused MLP", other)),
        };
        Ok((self.input_grad.then_some(gx), Some(gp)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};
    use mosyn_elbo::ParamStore;

    /// Fused against candle ops: same outputs, same gradients for the input and every parameter (f64), for
    /// each activation, with and without the linear part.
    #[test]
    fn matches_the_band_mlp_and_its_gradients() -> Result<()> {
        let dev = Device::Cpu;
        let (k, n, d) = (2, 5, 4);
        for act in [Activation::Tanh, Activation::Elu, Activation::Relu] {
            for with_linear in [false, true] {
                let store = ParamStore::new(9);
                let mlp = BandMlp::new(k, &[d, 7, 6, d], act, store.var_builder(DType::F64, &dev).pp("f"))?;
                let x = Var::from_tensor(
                    &Tensor::arange(0.0f64, (k * n * d) as f64, &dev)?
                        .affine(0.7, -3.0)?
                        .sin()?
                        .reshape((k, n, d))?,
                )?;
                let a = Tensor::arange(0.0f64, (k * d * d) as f64, &dev)?
                    .affine(0.3, 0.0)?
                    .cos()?
                    .reshape((k, d, d))?;
                let lin = with_linear.then_some(&a);
                let w = Tensor::arange(0.0f64, (k * n * d) as f64, &dev)?
                    .affine(0.13, 0.2)?
                    .cos()?
                    .reshape((k, n, d))?;
                let fused = FusedBandMlp::new(&mlp, lin)?.forward(x.as_tensor())?;
                let mut plain = mlp.forward(x.as_tensor())?;
                if let Some(a) = lin {
                    plain = (plain + x.as_tensor().matmul(a)?)?;
                }
                let diff = (&fused - &plain)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(diff < 1e-12, "{act:?}: outputs differ by {diff}");
                let ga = (fused * &w)?.sum_all()?.backward()?;
                let gb = (plain * &w)?.sum_all()?.backward()?;
                let mut vars = store.vars();
                vars.push(("x".into(), x.clone()));
                for (name, v) in vars {
                    let (p, q) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
                    let diff = (p - q)?.abs()?.max_all()?.to_scalar::<f64>()?;
                    assert!(diff < 1e-12, "{act:?} linear {with_linear}: {name} gradients differ by {diff}");
                }
            }
        }
        Ok(())
    }
}
