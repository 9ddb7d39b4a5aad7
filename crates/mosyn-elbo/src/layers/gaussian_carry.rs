//! The reconstruction term of a residual Gaussian decoder head as one op: the head's mean starts from a carry
//! `c ⊙ x_{t-1}` of the band's previous frame, so per band `sum_{m, d} log N(x; c ⊙ x_prev + μ, softplus(r) +
//! floor)`. The previous frame is read from `x` itself (rows are frame-major, `n` rows a frame), so no offset
//! tensor is built or differentiated; the carry `c` (`(K, 1, D)`, learned) gets its gradient here.
//!
//! The data gets no gradient; the raw output and the carry get exact ones.

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};

use super::gaussian_nll::{lane_sum, softplus};
use super::real::{Real, storage_slice, values};
use crate::gaussian::LN_2PI;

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
    raw.contiguous()?.apply_op3(&x, &c, CarryOp { k, m, d, n, floor })
}

#[derive(Debug, Clone, Copy)]
struct CarryOp {
    k: usize,
    m: usize,
    d: usize,
    n: usize,
    floor: f64,
}

const OP: &str = "gaussian carry head";

impl CarryOp {
    /// The previous row of `row` within band `j` (zeros for the first frame).
    fn prev<'a, T: Real>(&self, x: &'a [T], j: usize, row: usize, zeros: &'a [T]) -> &'a [T] {
        let d = self.d;
        if row >= j * self.m + self.n { &x[(row - self.n) * d..(row - self.n + 1) * d] } else { zeros }
    }

    fn fwd<T: Real>(&self, raw: &[T], x: &[T], c: &[T]) -> Vec<T> {
        let (d, floor) = (self.d, T::from_f64(self.floor));
        let (half, lc) = (T::from_f64(-0.5), T::from_f64(LN_2PI));
        let zeros = vec![T::zero(); d];
        (0..self.k)
            .map(|j| {
                let cj = &c[j * d..(j + 1) * d];
                let mut acc = 0.0f64;
                let mut ll = vec![T::zero(); d];
                for row in j * self.m..(j + 1) * self.m {
                    let (r, xr) = (&raw[row * 2 * d..(row + 1) * 2 * d], &x[row * d..(row + 1) * d]);
                    let p = self.prev(x, j, row, &zeros);
                    let (mu, rv) = r.split_at(d);
                    for i in 0..d {
                        let v = softplus(rv[i]) + floor;
                        let e = xr[i] - cj[i] * p[i] - mu[i];
                        ll[i] = half * (lc + v.ln() + e * e / v);
                    }
                    acc += lane_sum(&ll).to_f64();
                }
                T::from_f64(acc)
            })
            .collect()
    }

    /// Gradients of the raw output (`K M 2D`) and of the carry (`K D`).
    fn bwd<T: Real>(&self, raw: &[T], x: &[T], c: &[T], g: &[T]) -> (Vec<T>, Vec<T>) {
        let (d, floor) = (self.d, T::from_f64(self.floor));
        let (one, half) = (T::one(), T::from_f64(0.5));
        let zeros = vec![T::zero(); d];
        let mut out = vec![T::zero(); raw.len()];
        let mut gc = vec![T::zero(); self.k * d];
        for (j, &gj) in g.iter().enumerate().take(self.k) {
            let cj = &c[j * d..(j + 1) * d];
            let gcj = &mut gc[j * d..(j + 1) * d];
            for row in j * self.m..(j + 1) * self.m {
                let (mu, rv) = raw[row * 2 * d..(row + 1) * 2 * d].split_at(d);
                let xr = &x[row * d..(row + 1) * d];
                let p = self.prev(x, j, row, &zeros);
                let (om, ov) = out[row * 2 * d..(row + 1) * 2 * d].split_at_mut(d);
                for i in 0..d {
                    let v = softplus(rv[i]) + floor;
                    let inv = one / v;
                    let e = xr[i] - cj[i] * p[i] - mu[i];
                    om[i] = gj * e * inv;
                    // d/dv = (e^2 / v^2 - 1 / v) / 2; dv/dr = sigmoid(r); d/dc = (e / v) x_prev.
                    ov[i] = gj * half * (e * e * inv * inv - inv) * rv[i].sigmoid();
                    gcj[i] += om[i] * p[i];
                }
            }
        }
        (out, gc)
    }
}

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
        let (n, nd) = (self.k * self.m * self.d, self.k * self.d);
        let out = match s1 {
            CpuStorage::F32(_) => f32::storage(self.fwd(
                storage_slice::<f32>(s1, l1, Some(2 * n), OP, "raw output")?,
                storage_slice::<f32>(s2, l2, Some(n), OP, "data")?,
                storage_slice::<f32>(s3, l3, Some(nd), OP, "carry")?,
            )),
            CpuStorage::F64(_) => f64::storage(self.fwd(
                storage_slice::<f64>(s1, l1, Some(2 * n), OP, "raw output")?,
                storage_slice::<f64>(s2, l2, Some(n), OP, "data")?,
                storage_slice::<f64>(s3, l3, Some(nd), OP, "carry")?,
            )),
            _ => candle_core::bail!("{OP}: f32 or f64 only"),
        };
        Ok((out, Shape::from(self.k)))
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
            op: &CarryOp,
            (raw, x, c, grad): (&Tensor, &Tensor, &Tensor, &Tensor),
        ) -> Result<(Tensor, Tensor)> {
            let g = grad.to_dtype(raw.dtype())?;
            let (gr, gc) = op.bwd(&values::<T>(raw)?, &values::<T>(x)?, &values::<T>(c)?, &values::<T>(&g)?);
            Ok((
                Tensor::from_vec(gr, raw.shape(), raw.device())?,
                Tensor::from_vec(gc, c.shape(), c.device())?,
            ))
        }
        let (gr, gc) = match raw.dtype() {
            DType::F32 => run::<f32>(self, (raw, x, c, grad))?,
            DType::F64 => run::<f64>(self, (raw, x, c, grad))?,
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
