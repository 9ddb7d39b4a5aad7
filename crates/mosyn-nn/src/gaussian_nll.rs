//! The reconstruction term of a Gaussian decoder head as one op: from the head's raw output `(K, M, 2D)`
//! (means, then raw variances) and the data `(K, M, D)`, per band `sum_{m, d} log N(x; μ, softplus(r) + floor)`,
//! with a hand-written backward. It replaces a dozen elementwise ops over the largest tensors of a training step
//! (and their backward passes) with one pass each way. [`Head`] is the kernel, shared with the residual form
//! (`gaussian_carry.rs`), whose means start from a carry of the previous frame.
//!
//! The data gets no gradient (it must not be tracked); the raw output gets the exact one.

use crate::NnError;
use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};

use crate::real::Real;

use crate::fast_math::{softplus, softplus_sigmoid};

use crate::storage::{storage_slice, values};
use mosyn_elbo::gaussian::LN_2PI;

/// Per band `k`, `sum_{m, d} log N(x[k, m, d]; raw[k, m, d], softplus(raw[k, m, D + d]) + floor)`: `(K)`.
/// `raw` is `(K, M, 2D)`, `x` is `(K, M, D)` data.
pub fn gaussian_head_log_density(raw: &Tensor, x: &Tensor, floor: f64) -> Result<Tensor> {
    let (k, m, w) = raw.dims3()?;
    if x.dims() != [k, m, w / 2] || w % 2 != 0 {
        return Err(NnError::shape("gaussian head", format!("raw {:?} for data {:?}", raw.dims(), x.dims())));
    }
    let x = x.detach().to_dtype(raw.dtype())?.contiguous()?;
    raw.contiguous()?.apply_op2(&x, HeadOp(Head { k, m, d: w / 2, n: 1, floor }))
}

/// The sum of `v` in 8 interleaved partial sums (vectorisable, unlike one running sum).
fn lane_sum<T: Real>(v: &[T]) -> T {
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

/// What a residual head's means start from, per band: `c ⊙ x_{t-1}` of the frames `from` (`k m d`: the data
/// itself, or what a model was fed as its previous frames) and, with a velocity carry `a`, `a ⊙ (y_{t-1} -
/// y_{t-2})` of the frames `changes` (`y`, the data: fed noise perturbs the pose carried over, not the change;
/// zero in a band's first two frames). `c` and `a` are `k x d`, band-major.
#[derive(Debug, Clone, Copy)]
pub struct Carried<'a, T> {
    /// The carry of the previous frame.
    pub c: &'a [T],
    /// The carry of the previous frame-to-frame change (`None`: none).
    pub a: Option<&'a [T]>,
    /// The frames carried over.
    pub from: &'a [T],
    /// The frames whose last change is carried over.
    pub changes: &'a [T],
}

impl<'a, T> Carried<'a, T> {
    /// One band's carry from its packed coefficients `cv`: `c` (`d`), then `a` (`d`) with `velocity`.
    pub fn band(cv: &'a [T], velocity: bool, from: &'a [T], changes: &'a [T]) -> Self {
        let d = if velocity { cv.len() / 2 } else { cv.len() };
        Carried { c: &cv[..d], a: velocity.then(|| &cv[d..]), from, changes }
    }
}

/// The kernel of the Gaussian head ops: `k` bands of `m` rows of `d` dimensions, frame-major with `n` rows a
/// frame. With a carry ([`Carried`]), row `r`'s mean starts from its previous frame `r - n` (zeros for the first
/// frame) and, with a velocity carry, from that frame's change `(r - n) - (r - 2n)` (zeros for the first two).
#[derive(Debug, Clone, Copy)]
pub struct Head {
    /// Bands.
    pub k: usize,
    /// Rows per band.
    pub m: usize,
    /// Dimensions.
    pub d: usize,
    /// Rows per frame.
    pub n: usize,
    /// The variance floor.
    pub floor: f64,
}

impl Head {
    /// Row `row` (of band `j`)'s offset into `off`, its previous frame into `prev` and that frame's change into
    /// `vel` (zeros where there is none or without a carry).
    fn carried<T: Real>(
        &self,
        c: Option<Carried<'_, T>>,
        j: usize,
        row: usize,
        (off, prev, vel): (&mut [T], &mut [T], &mut [T]),
    ) {
        let d = self.d;
        let at = row - j * self.m;
        let Some(c) = c.filter(|_| at >= self.n) else {
            for v in [off, prev, vel] {
                v.fill(T::zero());
            }
            return;
        };
        let (cj, p) = (&c.c[j * d..(j + 1) * d], &c.from[(row - self.n) * d..(row - self.n + 1) * d]);
        prev.copy_from_slice(p);
        match c.a.filter(|_| at >= 2 * self.n) {
            Some(a) => {
                let (n, ch) = (self.n, c.changes);
                let aj = &a[j * d..(j + 1) * d];
                let (p1, p2) =
                    (&ch[(row - n) * d..(row - n + 1) * d], &ch[(row - 2 * n) * d..(row - 2 * n + 1) * d]);
                for i in 0..d {
                    vel[i] = p1[i] - p2[i];
                    off[i] = cj[i] * p[i] + aj[i] * vel[i];
                }
            }
            None => {
                vel.fill(T::zero());
                for i in 0..d {
                    off[i] = cj[i] * p[i];
                }
            }
        }
    }

    /// Per band, the summed log-density.
    pub fn fwd<T: Real>(&self, raw: &[T], x: &[T], c: Option<Carried<'_, T>>) -> Vec<T> {
        let (d, floor) = (self.d, T::from_f64(self.floor));
        let (half, lc) = (T::from_f64(-0.5), T::from_f64(LN_2PI));
        let (mut off, mut prev, mut vel) = (vec![T::zero(); d], vec![T::zero(); d], vec![T::zero(); d]);
        (0..self.k)
            .map(|j| {
                let mut acc = 0.0f64;
                // Elementwise into a row buffer (loops without a carried sum vectorise), then summed in lanes.
                let mut ll = vec![T::zero(); d];
                for row in j * self.m..(j + 1) * self.m {
                    let (r, xr) = (&raw[row * 2 * d..(row + 1) * 2 * d], &x[row * d..(row + 1) * d]);
                    self.carried(c, j, row, (&mut off, &mut prev, &mut vel));
                    let (mu, rv) = r.split_at(d);
                    for i in 0..d {
                        let v = softplus(rv[i]) + floor;
                        let e = xr[i] - off[i] - mu[i];
                        ll[i] = half * (lc + v.ln() + e * e / v);
                    }
                    acc += lane_sum(&ll).to_f64();
                }
                T::from_f64(acc)
            })
            .collect()
    }

    /// Gradients of the raw output (`K M 2D`) and, with a carry, of the carry (`K D`, then `K D` for the velocity
    /// carry when there is one; empty without a carry).
    pub fn bwd<T: Real>(&self, raw: &[T], x: &[T], c: Option<Carried<'_, T>>, g: &[T]) -> (Vec<T>, Vec<T>) {
        let (d, floor) = (self.d, T::from_f64(self.floor));
        let (one, half) = (T::one(), T::from_f64(0.5));
        let (mut off, mut prev, mut vel) = (vec![T::zero(); d], vec![T::zero(); d], vec![T::zero(); d]);
        let mut out = vec![T::zero(); raw.len()];
        let kd = self.k * d;
        let mut gc = vec![T::zero(); c.map_or(0, |c| if c.a.is_some() { 2 * kd } else { kd })];
        for (j, &gj) in g.iter().enumerate().take(self.k) {
            for row in j * self.m..(j + 1) * self.m {
                let (mu, rv) = raw[row * 2 * d..(row + 1) * 2 * d].split_at(d);
                let xr = &x[row * d..(row + 1) * d];
                self.carried(c, j, row, (&mut off, &mut prev, &mut vel));
                let (om, ov) = out[row * 2 * d..(row + 1) * 2 * d].split_at_mut(d);
                for i in 0..d {
                    let (sp, sig) = softplus_sigmoid(rv[i]);
                    let inv = one / (sp + floor);
                    let e = xr[i] - off[i] - mu[i];
                    om[i] = gj * e * inv;
                    // d/dv = (e^2 / v^2 - 1 / v) / 2; dv/dr = sigmoid(r).
                    ov[i] = gj * half * (e * e * inv * inv - inv) * sig;
                }
                if let Some(c) = c {
                    // d/dc = (e / v) x_prev and d/da = (e / v) (x_prev - x_prev2): the mean's gradient times
                    // what each coefficient multiplies.
                    for ((acc, &dm), &pv) in gc[j * d..(j + 1) * d].iter_mut().zip(om.iter()).zip(&prev) {
                        *acc += dm * pv;
                    }
                    if c.a.is_some() {
                        let ga = &mut gc[kd + j * d..kd + (j + 1) * d];
                        for ((acc, &dm), &vv) in ga.iter_mut().zip(om.iter()).zip(&vel) {
                            *acc += dm * vv;
                        }
                    }
                }
            }
        }
        (out, gc)
    }
}

#[derive(Debug, Clone, Copy)]
struct HeadOp(Head);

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
        let (h, op) = (self.0, "gaussian head");
        let n = h.k * h.m * h.d;
        let out = match s1 {
            CpuStorage::F32(_) => f32::storage(h.fwd(
                storage_slice::<f32>(s1, l1, Some(2 * n), op, "raw output")?,
                storage_slice::<f32>(s2, l2, Some(n), op, "data")?,
                None,
            )),
            CpuStorage::F64(_) => f64::storage(h.fwd(
                storage_slice::<f64>(s1, l1, Some(2 * n), op, "raw output")?,
                storage_slice::<f64>(s2, l2, Some(n), op, "data")?,
                None,
            )),
            _ => return Err(NnError::dtype(op, candle_core::backend::BackendStorage::dtype(s1))),
        };
        Ok((out, Shape::from(h.k)))
    }

    fn bwd(
        &self,
        raw: &Tensor,
        x: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        fn run<T: Real + candle_core::WithDType>(
            h: Head,
            raw: &Tensor,
            x: &Tensor,
            grad: &Tensor,
        ) -> Result<Tensor> {
            let g = values::<T>(&grad.to_dtype(raw.dtype())?)?;
            let (gr, _) = h.bwd(&values::<T>(raw)?, &values::<T>(x)?, None, &g);
            Tensor::from_vec(gr, raw.shape(), raw.device())
        }
        let g = match raw.dtype() {
            DType::F32 => run::<f32>(self.0, raw, x, grad)?,
            DType::F64 => run::<f64>(self.0, raw, x, grad)?,
            other => return Err(NnError::dtype("gaussian head", other)),
        };
        Ok((Some(g), None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};
    use mosyn_elbo::gaussian::{floored_variance, log_density};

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
