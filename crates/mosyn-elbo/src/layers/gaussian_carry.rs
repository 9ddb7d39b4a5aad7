//! The reconstruction term of a residual Gaussian decoder head as one op: the head's mean starts from a carry
//! `c ⊙ x_{t-1}` of the band's previous frame, so per band `sum_{m, d} log N(x; c ⊙ x_prev + μ, softplus(r) +
//! floor)`. The previous frame is read from `x` itself (rows are frame-major, `n` rows a frame), so no offset
//! tensor is built or differentiated; the carry `c` (`(K, 1, D)`, learned) gets its gradient here.
//!
//! The data gets no gradient; the raw output and the carry get exact ones.

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};

use super::gaussian_nll::Head;
use super::real::{Real, storage_slice, values};

/// Per band `k`, `sum_{m, d} log N(x[k, m, d]; c[k, d] x[k, m - n, d] + raw[k, m, d], softplus(raw[k, m, D + d])
/// + floor)`, the previous row taken as 0 for the first `n` rows (the first frame): `(K)`. `raw` is `(K, M, 2D)`,
/// `x` is `(K, M, D)` data with `M = T n` rows frame-major, `carry` is `(K, 1, D)`.
pub fn gaussian_head_log_density_carry(
    raw: &Tensor,
    x: &Tensor,
    carry: &Tensor,
    n: usize,
    floor: f64,
) -> Result<Tensor> {
    let (k, m, w) = raw.dims3()?;
    let d = w / 2;
    if x.dims() != [k, m, d] || w % 2 != 0 || carry.dims() != [k, 1, d] || n == 0 || m % n != 0 {
        candle_core::bail!(
            "gaussian carry head: raw {:?}, data {:?}, carry {:?}, {n} rows a frame",
            raw.dims(),
            x.dims(),
            carry.dims()
        );
    }
    let x = x.detach().to_dtype(raw.dtype())?.contiguous()?;
    let c = carry.to_dtype(raw.dtype())?.contiguous()?;
    raw.contiguous()?.apply_op3(&x, &c, CarryOp(Head { k, m, d, n, floor }))
}

#[derive(Debug, Clone, Copy)]
struct CarryOp(Head);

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
        let (n, nd) = (h.k * h.m * h.d, h.k * h.d);
        let out = match s1 {
            CpuStorage::F32(_) => {
                let x = storage_slice::<f32>(s2, l2, Some(n), OP, "data")?;
                f32::storage(h.fwd(
                    storage_slice::<f32>(s1, l1, Some(2 * n), OP, "raw output")?,
                    x,
                    Some((storage_slice::<f32>(s3, l3, Some(nd), OP, "carry")?, x)),
                ))
            }
            CpuStorage::F64(_) => {
                let x = storage_slice::<f64>(s2, l2, Some(n), OP, "data")?;
                f64::storage(h.fwd(
                    storage_slice::<f64>(s1, l1, Some(2 * n), OP, "raw output")?,
                    x,
                    Some((storage_slice::<f64>(s3, l3, Some(nd), OP, "carry")?, x)),
                ))
            }
            _ => candle_core::bail!("{OP}: f32 or f64 only"),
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
            h: Head,
            (raw, x, c, grad): (&Tensor, &Tensor, &Tensor, &Tensor),
        ) -> Result<(Tensor, Tensor)> {
            let g = grad.to_dtype(raw.dtype())?;
            let cv = values::<T>(c)?;
            let xv = values::<T>(x)?;
            let (gr, gc) = h.bwd(&values::<T>(raw)?, &xv, Some((&cv, &xv)), &values::<T>(&g)?);
            Ok((
                Tensor::from_vec(gr, raw.shape(), raw.device())?,
                Tensor::from_vec(gc, c.shape(), c.device())?,
            ))
        }
        let (gr, gc) = match raw.dtype() {
            DType::F32 => run::<f32>(self.0, (raw, x, c, grad))?,
            DType::F64 => run::<f64>(self.0, (raw, x, c, grad))?,
            other => candle_core::bail!("{OP}: f32 or f64 only, got {other:?}"),
        };
        Ok((Some(gr), None, Some(gc)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaussian::{floored_variance, log_density};
    use candle_core::{Device, Var};

    /// Values and gradients (raw output and carry) against the op-by-op formula (f64), two frames of three rows.
    #[test]
    fn matches_the_elementwise_formula_and_its_gradients() -> Result<()> {
        let dev = Device::Cpu;
        let (k, t, n, d) = (2, 4, 3, 5);
        let m = t * n;
        let raw = Var::from_tensor(
            &Tensor::arange(0.0f64, (k * m * 2 * d) as f64, &dev)?.affine(0.7, -3.0)?.sin()?.reshape((
                k,
                m,
                2 * d,
            ))?,
        )?;
        let x =
            Tensor::arange(0.0f64, (k * m * d) as f64, &dev)?.affine(0.3, 1.0)?.cos()?.reshape((k, m, d))?;
        let c = Var::from_tensor(
            &Tensor::arange(0.0f64, (k * d) as f64, &dev)?.affine(0.2, 0.1)?.reshape((k, 1, d))?,
        )?;
        let fused = gaussian_head_log_density_carry(raw.as_tensor(), &x, c.as_tensor(), n, 1e-3)?;
        // The previous frame: rows shifted by n within each band, zeros first.
        let prev = Tensor::cat(&[&Tensor::zeros((k, n, d), DType::F64, &dev)?, &x.narrow(1, 0, m - n)?], 1)?;
        let mean = (raw.as_tensor().narrow(2, 0, d)? + prev.broadcast_mul(c.as_tensor())?)?;
        let var = floored_variance(&raw.as_tensor().narrow(2, d, d)?, 1e-3)?;
        let plain = log_density(&x, &mean, &var)?.sum((1, 2))?;
        let diff = (&fused - &plain)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(diff < 1e-12, "values differ by {diff}");
        let w = Tensor::new(&[0.7f64, -1.3], &dev)?;
        let ga = (fused * &w)?.sum_all()?.backward()?;
        let gb = (plain * &w)?.sum_all()?.backward()?;
        for v in [&raw, &c] {
            let (a, b) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
            let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(diff < 1e-10, "gradients differ by {diff}");
        }
        Ok(())
    }
}
