//! The reconstruction term of a residual Gaussian decoder head as one op: the head's mean starts from a carry
//! `c ⊙ x_{t-1}` of the band's previous frame and, optionally, `a ⊙ (x_{t-1} - x_{t-2})` of its last change, so
//! per band `sum_{m, d} log N(x; c ⊙ x_prev + a ⊙ v_prev + μ, softplus(r) + floor)`. The previous frames are
//! read from `x` itself (rows are frame-major, `n` rows a frame), so no offset tensor is built or
//! differentiated; the coefficients (learned) get their gradients here.
//!
//! The data gets no gradient; the raw output and the carry get exact ones.

use crate::NnError;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};

use crate::gaussian_nll::{Carried, Head};
use crate::real::Real;
use crate::storage::{storage_slice, values};

/// Per band `k`, `sum_{m, d} log N(x[k, m, d]; c[k, d] x[k, m - n, d] + raw[k, m, d], v[k, m, d])` with
/// `v = softplus(raw[k, m, D + d]) + floor`, the previous row taken as 0 for the first `n` rows (the first
/// frame): `(K)`. `raw` is `(K, M, 2D)`, `x` is `(K, M, D)` data with `M = T n` rows frame-major, `carry` is
/// `(K, 1, D)`; or `(K, 1, 2D)`, `c` then the velocity carry `a`, when the means also start from `a[k, d]
/// (x[k, m - n, d] - x[k, m - 2n, d])` (0 in the first two frames).
pub fn gaussian_head_log_density_carry(
    raw: &Tensor,
    x: &Tensor,
    carry: &Tensor,
    n: usize,
    floor: f64,
) -> Result<Tensor> {
    let (k, m, w) = raw.dims3()?;
    let d = w / 2;
    let velocity = carry.dims() == [k, 1, 2 * d];
    if x.dims() != [k, m, d] || w % 2 != 0 || !(velocity || carry.dims() == [k, 1, d]) || n == 0 || m % n != 0
    {
        let message =
            format!("raw {:?}, data {:?}, carry {:?}, {n} rows a frame", raw.dims(), x.dims(), carry.dims());
        return Err(NnError::shape("gaussian carry head", message));
    }
    let x = x.detach().to_dtype(raw.dtype())?.contiguous()?;
    // Band-major `(K, 1, 2D)` as `(2K, 1, D)`: every band's `c`, then every band's `a` (what [`Carried`] reads).
    let c = if velocity {
        Tensor::cat(&[carry.narrow(2, 0, d)?, carry.narrow(2, d, d)?], 0)?
    } else {
        carry.clone()
    };
    let c = c.to_dtype(raw.dtype())?.contiguous()?;
    raw.contiguous()?.apply_op3(&x, &c, CarryOp(Head { k, m, d, n, floor }, velocity))
}

/// The kernel, and whether the coefficients hold a velocity carry after the position carry.
#[derive(Debug, Clone, Copy)]
struct CarryOp(Head, bool);

impl CarryOp {
    /// The head's carry from the coefficients `cv` (`k d`, or `2 k d` with a velocity carry) of the frames `x`.
    fn carried<'a, T>(&self, cv: &'a [T], x: &'a [T]) -> Carried<'a, T> {
        let kd = self.0.k * self.0.d;
        Carried { c: &cv[..kd], a: self.1.then(|| &cv[kd..]), from: x, changes: x }
    }
}

const OP: &str = "gaussian carry head";

impl CustomOp3 for CarryOp {
    fn name(&self) -> &'static str {
        "gaussian-carry-head-log-density"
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
        let h = self.0;
        let (n, nd) = (h.k * h.m * h.d, h.k * h.d * if self.1 { 2 } else { 1 });
        let out = match s1 {
            CpuStorage::F32(_) => {
                let x = storage_slice::<f32>(s2, l2, Some(n), OP, "data")?;
                f32::storage(h.fwd(
                    storage_slice::<f32>(s1, l1, Some(2 * n), OP, "raw output")?,
                    x,
                    Some(self.carried(storage_slice::<f32>(s3, l3, Some(nd), OP, "carry")?, x)),
                ))
            }
            CpuStorage::F64(_) => {
                let x = storage_slice::<f64>(s2, l2, Some(n), OP, "data")?;
                f64::storage(h.fwd(
                    storage_slice::<f64>(s1, l1, Some(2 * n), OP, "raw output")?,
                    x,
                    Some(self.carried(storage_slice::<f64>(s3, l3, Some(nd), OP, "carry")?, x)),
                ))
            }
            _ => return Err(NnError::dtype(OP, candle_core::backend::BackendStorage::dtype(s1))),
        };
        Ok((out, Shape::from(h.k)))
    }

    fn bwd(
        &self,
        raw: &Tensor,
        x: &Tensor,
        c: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        fn run<T: Real + candle_core::WithDType>(
            op: CarryOp,
            (raw, x, c, grad): (&Tensor, &Tensor, &Tensor, &Tensor),
        ) -> Result<(Tensor, Tensor)> {
            let g = grad.to_dtype(raw.dtype())?;
            let cv = values::<T>(c)?;
            let xv = values::<T>(x)?;
            let (gr, gc) = op.0.bwd(&values::<T>(raw)?, &xv, Some(op.carried(&cv, &xv)), &values::<T>(&g)?);
            Ok((
                Tensor::from_vec(gr, raw.shape(), raw.device())?,
                Tensor::from_vec(gc, c.shape(), c.device())?,
            ))
        }
        let (gr, gc) = match raw.dtype() {
            DType::F32 => run::<f32>(*self, (raw, x, c, grad))?,
            DType::F64 => run::<f64>(*self, (raw, x, c, grad))?,
            other => return Err(NnError::dtype(OP, other)),
        };
        Ok((Some(gr), None, Some(gc)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};
    use mosyn_elbo::gaussian::{floored_variance, log_density};

    /// Values and gradients (raw output and coefficients) against the op-by-op formula (f64), four frames of three
    /// rows, with the position carry alone and with a velocity carry.
    #[test]
    fn matches_the_elementwise_formula_and_its_gradients() -> Result<()> {
        let dev = Device::Cpu;
        let (k, t, n, d) = (2, 4, 3, 5);
        let m = t * n;
        for velocity in [false, true] {
            let raw = Var::from_tensor(
                &Tensor::arange(0.0f64, (k * m * 2 * d) as f64, &dev)?
                    .affine(0.7, -3.0)?
                    .sin()?
                    .reshape((k, m, 2 * d))?,
            )?;
            let x = Tensor::arange(0.0f64, (k * m * d) as f64, &dev)?
                .affine(0.3, 1.0)?
                .cos()?
                .reshape((k, m, d))?;
            let w = if velocity { 2 * d } else { d };
            let c = Var::from_tensor(
                &Tensor::arange(0.0f64, (k * w) as f64, &dev)?.affine(0.2, 0.1)?.reshape((k, 1, w))?,
            )?;
            let fused = gaussian_head_log_density_carry(raw.as_tensor(), &x, c.as_tensor(), n, 1e-3)?;
            // The previous frame: rows shifted by n within each band, zeros first; its change: zeros for the
            // first two frames.
            let zeros = |rows| Tensor::zeros((k, rows, d), DType::F64, &dev);
            let prev = Tensor::cat(&[&zeros(n)?, &x.narrow(1, 0, m - n)?], 1)?;
            let mut mean =
                (raw.as_tensor().narrow(2, 0, d)? + prev.broadcast_mul(&c.as_tensor().narrow(2, 0, d)?)?)?;
            if velocity {
                let change = (x.narrow(1, n, m - 2 * n)? - x.narrow(1, 0, m - 2 * n)?)?;
                let v = Tensor::cat(&[&zeros(2 * n)?, &change], 1)?;
                mean = (mean + v.broadcast_mul(&c.as_tensor().narrow(2, d, d)?)?)?;
            }
            let var = floored_variance(&raw.as_tensor().narrow(2, d, d)?, 1e-3)?;
            let plain = log_density(&x, &mean, &var)?.sum((1, 2))?;
            let diff = (&fused - &plain)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(diff < 1e-12, "values differ by {diff} (velocity {velocity})");
            let wt = Tensor::new(&[0.7f64, -1.3], &dev)?;
            let ga = (fused * &wt)?.sum_all()?.backward()?;
            let gb = (plain * &wt)?.sum_all()?.backward()?;
            for v in [&raw, &c] {
                let (a, b) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
                let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(diff < 1e-10, "gradients differ by {diff} (velocity {velocity})");
            }
        }
        Ok(())
    }
}
