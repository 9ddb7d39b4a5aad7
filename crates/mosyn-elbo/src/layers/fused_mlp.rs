//! `K` per-band MLPs plus an optional fixed linear map, `f(x) = x A + MLP(x)`, as one candle op with a
//! hand-written backward: the form of an ODE field evaluated hundreds of times per solve, where one graph node
//! per evaluation instead of ten is most of the cost. Same results as [`super::BandMlp::forward`].

use std::sync::Arc;

use super::gemm::gemm;
use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};
use ndarray::ArrayViewMut2;

use super::activation::Activation;
use super::mlp::BandMlp;
use super::real::{Real, storage_slice, values, view};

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
        let first = mlp.layers.first().ok_or_else(|| candle_core::Error::Msg("empty MLP".into()))?;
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
            candle_core::bail!("fused MLP: linear part {:?} for widths {widths:?}", a.dims());
        }
        let packed = Tensor::cat(&parts, 0)?;
        let linear = match linear {
            None => None,
            Some(a) => Some(Arc::new(match packed.dtype() {
                DType::F32 => f32::storage(values::<f32>(a)?),
                DType::F64 => f64::storage(values::<f64>(a)?),
                other => candle_core::bail!("fused MLP: f32 or f64 only, got {other:?}"),
            })),
        };
        Ok(FusedBandMlp { packed, linear, widths, k, act: mlp.act })
    }

    /// `(K, N, in)` -> `(K, N, out)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (k, n, d) = x.dims3()?;
        if k != self.k || d != self.widths[0] {
            candle_core::bail!(
                "fused MLP: input {:?} for {} bands of width {}",
                x.dims(),
                self.k,
                self.widths[0]
            );
        }
        let op = FusedOp {
            widths: self.widths.clone(),
            k,
            n,
            act: self.act,
            linear: self.linear.clone(),
            // Data inputs (untracked) need no gradient: skip that matmul.
            input_grad: x.track_op(),
        };
        x.contiguous()?.apply_op2(&self.packed, op)
    }
}

struct FusedOp {
    widths: Vec<usize>,
    k: usize,
    n: usize,
    act: Activation,
    linear: Option<Arc<CpuStorage>>,
    input_grad: bool,
}

fn act_fwd<T: Real>(act: Activation, a: T) -> T {
    let zero = T::zero();
    match act {
        Activation::Tanh => a.tanh(),
        Activation::Relu => {
            if a > zero {
                a
            } else {
                zero
            }
        }
        Activation::Elu => {
            if a > zero {
                a
            } else {
                a.exp() - T::one()
            }
        }
    }
}

/// The activation's derivative from its output `h`.
fn act_grad<T: Real>(act: Activation, h: T) -> T {
    let (zero, one) = (T::zero(), T::one());
    match act {
        Activation::Tanh => one - h * h,
        Activation::Relu => {
            if h > zero {
                one
            } else {
                zero
            }
        }
        // elu'(a) = 1 for a > 0, exp(a) = h + 1 otherwise (h > 0 exactly when a > 0).
        Activation::Elu => {
            if h > zero {
                one
            } else {
                h + one
            }
        }
    }
}

impl FusedOp {
    /// Offsets of each layer's weight and bias in the packed parameters.
    fn offsets(&self) -> Vec<(usize, usize)> {
        let mut at = 0;
        self.widths
            .windows(2)
            .map(|w| {
                let wo = at;
                at += self.k * w[0] * w[1];
                let bo = at;
                at += self.k * w[1];
                (wo, bo)
            })
            .collect()
    }

    /// Band `j`: the outputs of the first `upto` layers (activated, except the last layer's) for rows `x_j`
    /// (`(N, in)`).
    fn forward_band<T: Real>(
        &self,
        p: &[T],
        xj: &[T],
        a: Option<&[T]>,
        j: usize,
        upto: usize,
    ) -> Vec<Vec<T>> {
        let n = self.n;
        let offs = self.offsets();
        let layers = offs.len();
        let mut outs: Vec<Vec<T>> = Vec::with_capacity(layers);
        for (i, (&(wo, bo), w)) in offs.iter().zip(self.widths.windows(2)).enumerate().take(upto) {
            let (fi, fo) = (w[0], w[1]);
            let input: &[T] = if i == 0 { xj } else { &outs[i - 1] };
            let mut y = Vec::with_capacity(n * fo);
            let bias = &p[bo + j * fo..bo + (j + 1) * fo];
            for _ in 0..n {
                y.extend_from_slice(bias);
            }
            gemm(
                T::one(),
                &view(input, n, fi),
                &view(&p[wo + j * fi * fo..wo + (j + 1) * fi * fo], fi, fo),
                T::one(),
                &mut ArrayViewMut2::from_shape((n, fo), &mut y[..]).expect("size"),
            );
            if i + 1 < layers {
                for v in &mut y {
                    *v = act_fwd(self.act, *v);
                }
            } else if let Some(a) = a {
                let d = self.widths[0];
                gemm(
                    T::one(),
                    &view(xj, n, d),
                    &view(&a[j * d * d..(j + 1) * d * d], d, d),
                    T::one(),
                    &mut ArrayViewMut2::from_shape((n, fo), &mut y[..]).expect("size"),
                );
            }
            outs.push(y);
        }
        outs
    }

    fn run_fwd<T: Real + candle_core::WithDType>(&self, x: &[T], p: &[T]) -> Result<CpuStorage> {
        let (k, n, d) = (self.k, self.n, self.widths[0]);
        let out_w = *self.widths.last().expect("widths");
        let a = self.linear.as_deref().and_then(T::slice);
        let mut out = Vec::with_capacity(k * n * out_w);
        for j in 0..k {
            let mut outs = self.forward_band(p, &x[j * n * d..(j + 1) * n * d], a, j, self.widths.len() - 1);
            out.append(outs.last_mut().expect("layers"));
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
        let xs = values::<T>(x)?;
        let p = values::<T>(packed)?;
        let g_out = values::<T>(&grad.to_dtype(packed.dtype())?)?;
        let a = self.linear.as_deref().and_then(T::slice);
        let offs = self.offsets();
        let out_w = *self.widths.last().expect("widths");
        let mut gp = vec![T::zero(); p.len()];
        let mut gx = vec![T::zero(); k * n * d];
        let one = T::one();
        for j in 0..k {
            let xj = &xs[j * n * d..(j + 1) * n * d];
            // The backward pass reads the hidden layers' outputs only (not the last layer's).
            let outs = self.forward_band(&p, xj, a, j, offs.len() - 1);
            let mut g: Vec<T> = g_out[j * n * out_w..(j + 1) * n * out_w].to_vec();
            let gxj = &mut gx[j * n * d..(j + 1) * n * d];
            if let (Some(a), true) = (a, self.input_grad) {
                gemm(
                    one,
                    &view(&g, n, d),
                    &view(&a[j * d * d..(j + 1) * d * d], d, d).t(),
                    one,
                    &mut ArrayViewMut2::from_shape((n, d), &mut gxj[..]).expect("size"),
                );
            }
            for i in (0..offs.len()).rev() {
                let (wo, bo) = offs[i];
                let (fi, fo) = (self.widths[i], self.widths[i + 1]);
                let input: &[T] = if i == 0 { xj } else { &outs[i - 1] };
                gemm(
                    one,
                    &view(input, n, fi).t(),
                    &view(&g, n, fo),
                    T::zero(),
                    &mut ArrayViewMut2::from_shape(
                        (fi, fo),
                        &mut gp[wo + j * fi * fo..wo + (j + 1) * fi * fo],
                    )
                    .expect("size"),
                );
                let gb = &mut gp[bo + j * fo..bo + (j + 1) * fo];
                for row in g.chunks_exact(fo) {
                    for (acc, v) in gb.iter_mut().zip(row) {
                        *acc += *v;
                    }
                }
                let w = view(&p[wo + j * fi * fo..wo + (j + 1) * fi * fo], fi, fo);
                if i == 0 {
                    if !self.input_grad {
                        break;
                    }
                    gemm(
                        one,
                        &view(&g, n, fo),
                        &w.t(),
                        one,
                        &mut ArrayViewMut2::from_shape((n, d), &mut gxj[..]).expect("size"),
                    );
                } else {
                    let mut gi = vec![T::zero(); n * fi];
                    gemm(
                        one,
                        &view(&g, n, fo),
                        &w.t(),
                        T::zero(),
                        &mut ArrayViewMut2::from_shape((n, fi), &mut gi[..]).expect("size"),
                    );
                    for (v, h) in gi.iter_mut().zip(&outs[i - 1]) {
                        *v *= act_grad(self.act, *h);
                    }
                    g = gi;
                }
            }
        }
        let dev = packed.device();
        Ok((Tensor::from_vec(gx, (k, n, d), dev)?, Tensor::from_vec(gp, packed.dims1()?, dev)?))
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
            _ => candle_core::bail!("fused MLP: f32 or f64 only"),
        };
        Ok((out, Shape::from((self.k, self.n, *self.widths.last().expect("widths")))))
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
            other => candle_core::bail!("fused MLP: f32 or f64 only, got {other:?}"),
        };
        Ok((self.input_grad.then_some(gx), Some(gp)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ParamStore;
    use candle_core::{Device, Var};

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
