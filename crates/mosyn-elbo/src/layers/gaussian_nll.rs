//! The reconstruction term of a Gaussian decoder head as one op: from the head's raw output `(K, M, 2D)`
//! (means, then raw variances) and the data `(K, M, D)`, per band `sum_{m, d} log N(x; μ, softplus(r) + floor)`,
//! with a hand-written backward. It replaces a dozen elementwise ops over the largest tensors of a training step
//! (and their backward passes) with one pass each way.
//!
//! The data gets no gradient (it must not be tracked); the raw output gets the exact one.

use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};

use super::real::{Real, storage_slice, values};
use crate::gaussian::LN_2PI;

/// Per band `k`, `sum_{m, d} log N(x[k, m, d]; raw[k, m, d], softplus(raw[k, m, D + d]) + floor)`: `(K)`.
/// `raw` is `(K, M, 2D)`, `x` is `(K, M, D)` data.
pub fn gaussian_head_log_density(raw: &Tensor, x: &Tensor, floor: f64) -> Result<Tensor> {
    let (k, m, w) = raw.dims3()?;
    if x.dims() != [k, m, w / 2] || w % 2 != 0 {
        candle_core::bail!("gaussian head: raw {:?} for data {:?}", raw.dims(), x.dims());
    }
    let x = x.detach().to_dtype(raw.dtype())?.contiguous()?;
    raw.contiguous()?.apply_op2(&x, HeadOp { k, m, d: w / 2, floor })
}

#[derive(Debug, Clone, Copy)]
struct HeadOp {
    k: usize,
    m: usize,
    d: usize,
    floor: f64,
}

pub(crate) fn softplus<T: Real>(r: T) -> T {
    let zero = T::zero();
    let a = if r > zero { r } else { zero };
    let neg_abs = if r > zero { zero - r } else { r };
    a + (T::one() + neg_abs.exp()).ln()
}

/// The sum of `v` in 8 interleaved partial sums (vectorisable, unlike one running sum).
pub(crate) fn lane_sum<T: Real>(v: &[T]) -> T {
    let mut lanes = [T::zero(); 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (l, x) in lanes.iter_mut().zip(c) {
            *l += *x;
        }
    }
    lanes.iter().chain(rest).fold(T::zero(), |a, b| a + *b)
}

impl HeadOp {
    fn fwd<T: Real>(&self, raw: &[T], x: &[T]) -> Vec<T> {
        let (d, floor) = (self.d, T::from_f64(self.floor));
        let half = T::from_f64(-0.5);
        let c = T::from_f64(LN_2PI);
        (0..self.k)
            .map(|j| {
                let mut acc = 0.0f64;
                // Elementwise into a row buffer (loops without a carried sum vectorise), then summed in lanes.
                let mut ll = vec![T::zero(); d];
                for row in j * self.m..(j + 1) * self.m {
                    let (r, xr) = (&raw[row * 2 * d..(row + 1) * 2 * d], &x[row * d..(row + 1) * d]);
                    let (mu, rv) = r.split_at(d);
                    for (((l, &m), &rr), &xv) in ll.iter_mut().zip(mu).zip(rv).zip(xr) {
                        let v = softplus(rr) + floor;
                        let e = xv - m;
                        *l = half * (c + v.ln() + e * e / v);
                    }
                    acc += lane_sum(&ll).to_f64();
                }
                T::from_f64(acc)
            })
            .collect()
    }

    fn bwd<T: Real>(&self, raw: &[T], x: &[T], g: &[T]) -> Vec<T> {
        let (d, floor) = (self.d, T::from_f64(self.floor));
        let (one, half) = (T::one(), T::from_f64(0.5));
        let mut out = vec![T::zero(); raw.len()];
        for (j, &gj) in g.iter().enumerate().take(self.k) {
            for row in j * self.m..(j + 1) * self.m {
                let (mu, rv) = raw[row * 2 * d..(row + 1) * 2 * d].split_at(d);
                let xr = &x[row * d..(row + 1) * d];
                let (om, ov) = out[row * 2 * d..(row + 1) * 2 * d].split_at_mut(d);
                for ((((dm, dv), &m), &rr), &xv) in om.iter_mut().zip(ov.iter_mut()).zip(mu).zip(rv).zip(xr) {
                    let v = softplus(rr) + floor;
                    let inv = one / v;
                    let e = xv - m;
                    *dm = gj * e * inv;
                    // d/dv = (e^2 / v^2 - 1 / v) / 2; dv/dr = sigmoid(r).
                    *dv = gj * half * (e * e * inv * inv - inv) * rr.sigmoid();
                }
            }
        }
        out
    }
}

impl HeadOp {
    /// The raw head output (`K M 2D` values) and the data (`K M D`).
    fn inputs<'a, T: Real>(
        &self,
        s1: &'a CpuStorage,
        l1: &Layout,
        s2: &'a CpuStorage,
        l2: &Layout,
    ) -> Result<(&'a [T], &'a [T])> {
        let n = self.k * self.m * self.d;
        let op = "gaussian head";
        Ok((
            storage_slice(s1, l1, Some(2 * n), op, "raw output")?,
            storage_slice(s2, l2, Some(n), op, "data")?,
        ))
    }
}

impl CustomOp2 for HeadOp {
    fn name(&self) -> &'static str {
        "gaussian-head-log-density"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let out = match s1 {
            CpuStorage::F32(_) => {
                let (r, x) = self.inputs::<f32>(s1, l1, s2, l2)?;
                f32::storage(self.fwd(r, x))
            }
            CpuStorage::F64(_) => {
                let (r, x) = self.inputs::<f64>(s1, l1, s2, l2)?;
                f64::storage(self.fwd(r, x))
            }
            _ => candle_core::bail!("gaussian head: f32 or f64 only"),
        };
        Ok((out, Shape::from(self.k)))
    }

    fn bwd(
        &self,
        raw: &Tensor,
        x: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let g = match raw.dtype() {
            DType::F32 => {
                let (r, xv, gv) =
                    (values::<f32>(raw)?, values::<f32>(x)?, values::<f32>(&grad.to_dtype(DType::F32)?)?);
                Tensor::from_vec(self.bwd(&r, &xv, &gv), raw.shape(), raw.device())?
            }
            DType::F64 => {
                let (r, xv, gv) =
                    (values::<f64>(raw)?, values::<f64>(x)?, values::<f64>(&grad.to_dtype(DType::F64)?)?);
                Tensor::from_vec(self.bwd(&r, &xv, &gv), raw.shape(), raw.device())?
            }
            other => candle_core::bail!("gaussian head: f32 or f64 only, got {other:?}"),
        };
        Ok((Some(g), None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaussian::{floored_variance, log_density};
    use candle_core::{Device, Var};

    /// Values and gradients against the op-by-op formula (f64).
    #[test]
    fn matches_the_elementwise_formula_and_its_gradient() -> Result<()> {
        let dev = Device::Cpu;
        let (k, m, d) = (2, 5, 3);
        let raw = Var::from_tensor(
            &Tensor::arange(0.0f64, (k * m * 2 * d) as f64, &dev)?
                .affine(0.7, -3.0)?
                .sin()?
                .affine(3.0, 0.0)?
                .reshape((k, m, 2 * d))?,
        )?;
        let x =
            Tensor::arange(0.0f64, (k * m * d) as f64, &dev)?.affine(0.3, 1.0)?.cos()?.reshape((k, m, d))?;
        let fused = gaussian_head_log_density(raw.as_tensor(), &x, 1e-3)?;
        let mean = raw.as_tensor().narrow(2, 0, d)?;
        let var = floored_variance(&raw.as_tensor().narrow(2, d, d)?, 1e-3)?;
        let plain = log_density(&x, &mean, &var)?.sum((1, 2))?;
        let diff = (&fused - &plain)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(diff < 1e-12, "values differ by {diff}");
        let w = Tensor::new(&[0.7f64, -1.3], &dev)?;
        let ga = (fused * &w)?.sum_all()?.backward()?;
        let gb = (plain * &w)?.sum_all()?.backward()?;
        let (a, b) = (ga.get(raw.as_tensor()).unwrap(), gb.get(raw.as_tensor()).unwrap());
        let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(diff < 1e-12, "gradients differ by {diff}");
        Ok(())
    }
}
