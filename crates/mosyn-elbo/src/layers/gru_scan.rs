//! A whole GRU sequence for `K` bands as one candle op with a hand-written backward (backpropagation through
//! time), for GRUs that read data (encoders): one matmul for every step's input gates, then per step one hidden
//! matmul and fused gate arithmetic, with no graph nodes per step. Same equations as [`super::BandGruCell`].
//!
//! The inputs are treated as constants (no gradient flows to them); the parameters get exact gradients.

use std::any::Any;
use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};
use ndarray::ArrayViewMut2;
use ndarray::linalg::general_mat_mul;

use super::gru::BandGruCell;
use super::real::{Real, values, view};

/// Runs `cell` over `xs` (`(T, K, B, D)`, constant data) from a zero state, forwards in time or (`reverse`)
/// backwards; returns every state, `(T, K, B, H)`, where entry `t` is the state after reading `x_t` (so with
/// `reverse` the final state is entry 0). Differentiable in the cell's parameters.
pub fn band_gru_scan(cell: &BandGruCell, xs: &Tensor, reverse: bool) -> Result<Tensor> {
    let (t, k, b, d) = xs.dims4()?;
    let h = cell.size;
    let dtype = cell.hidden.weight.dtype();
    if cell.input.weight.dims() != [k, d, 3 * h] {
        candle_core::bail!(
            "band_gru_scan: input of {:?} for weights {:?}",
            xs.dims(),
            cell.input.weight.dims()
        );
    }
    let packed = Tensor::cat(
        &[
            cell.input.weight.flatten_all()?,
            cell.input.bias.flatten_all()?,
            cell.hidden.weight.flatten_all()?,
            cell.hidden.bias.flatten_all()?,
        ],
        0,
    )?;
    let op = ScanOp {
        xs: xs.detach().to_dtype(dtype)?.contiguous()?,
        dims: Dims { t, k, b, d, h },
        reverse,
        cache: Mutex::new(None),
    };
    packed.apply_op1(op)
}

#[derive(Debug, Clone, Copy)]
struct Dims {
    t: usize,
    k: usize,
    b: usize,
    d: usize,
    h: usize,
}

impl Dims {
    /// Offsets of `W_i`, `b_i`, `W_h`, `b_h` in the packed parameters.
    fn offsets(&self) -> [usize; 4] {
        let g = 3 * self.h;
        let wi = 0;
        let bi = wi + self.k * self.d * g;
        let wh = bi + self.k * g;
        let bh = wh + self.k * self.h * g;
        [wi, bi, wh, bh]
    }

    fn packed_len(&self) -> usize {
        self.offsets()[3] + self.k * 3 * self.h
    }

    /// The step order: time index of step `s`.
    fn time(&self, s: usize, reverse: bool) -> usize {
        if reverse { self.t - 1 - s } else { s }
    }
}

struct ScanOp {
    xs: Tensor,
    dims: Dims,
    reverse: bool,
    /// The forward pass's gates (`Vec<Cache<T>>`), taken by the backward pass.
    cache: Mutex<Option<Box<dyn Any + Send>>>,
}

/// What the backward pass needs from the forward pass of one band: per step (in time index order) the state
/// before the step and the gates `r`, `z`, `n` and `W_hn h + b_hn`, each `(B, H)`.
struct Cache<T> {
    h_prev: Vec<T>,
    r: Vec<T>,
    z: Vec<T>,
    n: Vec<T>,
    ghn: Vec<T>,
}

/// Band `j`'s inputs gathered to `(T B, D)`.
fn band_inputs<T: Real>(x: &[T], dm: Dims, j: usize) -> Vec<T> {
    let (b, d) = (dm.b, dm.d);
    let mut out = Vec::with_capacity(dm.t * b * d);
    for t in 0..dm.t {
        let at = (t * dm.k + j) * b * d;
        out.extend_from_slice(&x[at..at + b * d]);
    }
    out
}

/// Forward pass of band `j`: writes its states into `states` (`(T, K, B, H)`); returns the cache when asked.
fn forward_band<T: Real>(
    p: &[T],
    x: &[T],
    dm: Dims,
    j: usize,
    reverse: bool,
    states: &mut [T],
    keep: bool,
) -> Option<Cache<T>> {
    let Dims { t: nt, k, b, d, h } = dm;
    let g = 3 * h;
    let [owi, obi, owh, obh] = dm.offsets();
    let wi = view(&p[owi + j * d * g..owi + (j + 1) * d * g], d, g);
    let bi = &p[obi + j * g..obi + (j + 1) * g];
    let wh = view(&p[owh + j * h * g..owh + (j + 1) * h * g], h, g);
    let bh = &p[obh + j * g..obh + (j + 1) * g];
    // Input gates of every step at once: (T B, 3H).
    let xj = band_inputs(x, dm, j);
    let mut gi = vec![T::zero(); nt * b * g];
    general_mat_mul(
        T::one(),
        &view(&xj, nt * b, d),
        &wi,
        T::zero(),
        &mut ArrayViewMut2::from_shape((nt * b, g), &mut gi[..]).expect("size"),
    );
    let mut cache = keep.then(|| Cache {
        h_prev: vec![T::zero(); nt * b * h],
        r: vec![T::zero(); nt * b * h],
        z: vec![T::zero(); nt * b * h],
        n: vec![T::zero(); nt * b * h],
        ghn: vec![T::zero(); nt * b * h],
    });
    let mut hcur = vec![T::zero(); b * h];
    let mut gh = vec![T::zero(); b * g];
    for s in 0..nt {
        let t = dm.time(s, reverse);
        general_mat_mul(
            T::one(),
            &view(&hcur, b, h),
            &wh,
            T::zero(),
            &mut ArrayViewMut2::from_shape((b, g), &mut gh[..]).expect("size"),
        );
        let out = &mut states[(t * k + j) * b * h..(t * k + j + 1) * b * h];
        for row in 0..b {
            let gir = &gi[(t * b + row) * g..(t * b + row + 1) * g];
            let ghr = &gh[row * g..(row + 1) * g];
            for c in 0..h {
                let i = row * h + c;
                let r = (gir[c] + bi[c] + ghr[c] + bh[c]).sigmoid();
                let z = (gir[h + c] + bi[h + c] + ghr[h + c] + bh[h + c]).sigmoid();
                let ghn = ghr[2 * h + c] + bh[2 * h + c];
                let n = (gir[2 * h + c] + bi[2 * h + c] + r * ghn).tanh();
                let hp = hcur[i];
                out[i] = n + z * (hp - n);
                if let Some(cc) = cache.as_mut() {
                    let at = t * b * h + i;
                    cc.h_prev[at] = hp;
                    cc.r[at] = r;
                    cc.z[at] = z;
                    cc.n[at] = n;
                    cc.ghn[at] = ghn;
                }
            }
        }
        hcur.copy_from_slice(out);
    }
    cache
}

/// Backward pass of band `j` given `ds` (`(T, K, B, H)`, the loss gradient of every state); accumulates into the
/// packed gradient `gp`.
#[allow(clippy::too_many_arguments)]
fn backward_band<T: Real>(
    p: &[T],
    x: &[T],
    dm: Dims,
    j: usize,
    reverse: bool,
    cc: &Cache<T>,
    ds: &[T],
    gp: &mut [T],
) {
    let Dims { t: nt, k, b, d, h } = dm;
    let g = 3 * h;
    let [owi, obi, owh, obh] = dm.offsets();
    let wh = view(&p[owh + j * h * g..owh + (j + 1) * h * g], h, g);
    let mut dgi = vec![T::zero(); nt * b * g];
    let mut dgh = vec![T::zero(); b * g];
    let mut dwh = vec![T::zero(); h * g];
    let mut dbh = vec![T::zero(); g];
    let mut dh = vec![T::zero(); b * h];
    let mut dh_prev = vec![T::zero(); b * h];
    let one = T::one();
    for s in (0..nt).rev() {
        let t = dm.time(s, reverse);
        let dst = &ds[(t * k + j) * b * h..(t * k + j + 1) * b * h];
        for row in 0..b {
            let dgir = &mut dgi[(t * b + row) * g..(t * b + row + 1) * g];
            let dghr = &mut dgh[row * g..(row + 1) * g];
            for c in 0..h {
                let i = row * h + c;
                let at = t * b * h + i;
                let (r, z, n, ghn, hp) = (cc.r[at], cc.z[at], cc.n[at], cc.ghn[at], cc.h_prev[at]);
                let dhi = dh[i] + dst[i];
                let dn = dhi * (one - z);
                let dz = dhi * (hp - n);
                dh_prev[i] = dhi * z;
                let dnp = dn * (one - n * n);
                let drp = dnp * ghn * r * (one - r);
                let dzp = dz * z * (one - z);
                dgir[c] = drp;
                dgir[h + c] = dzp;
                dgir[2 * h + c] = dnp;
                dghr[c] = drp;
                dghr[h + c] = dzp;
                dghr[2 * h + c] = dnp * r;
            }
        }
        let hprev = &cc.h_prev[t * b * h..(t + 1) * b * h];
        let dgh_v = view(&dgh, b, g);
        // dW_h += h_prev^T dGH; db_h += sum over rows; dh_prev += dGH W_h^T.
        general_mat_mul(
            one,
            &view(hprev, b, h).t(),
            &dgh_v,
            one,
            &mut ArrayViewMut2::from_shape((h, g), &mut dwh[..]).expect("size"),
        );
        for row in 0..b {
            for (acc, v) in dbh.iter_mut().zip(&dgh[row * g..(row + 1) * g]) {
                *acc += *v;
            }
        }
        general_mat_mul(
            one,
            &dgh_v,
            &wh.t(),
            one,
            &mut ArrayViewMut2::from_shape((b, h), &mut dh_prev[..]).expect("size"),
        );
        std::mem::swap(&mut dh, &mut dh_prev);
    }
    // dW_i = X^T dGI, db_i = column sums of dGI.
    let xj = band_inputs(x, dm, j);
    general_mat_mul(
        one,
        &view(&xj, nt * b, d).t(),
        &view(&dgi, nt * b, g),
        T::zero(),
        &mut ArrayViewMut2::from_shape((d, g), &mut gp[owi + j * d * g..owi + (j + 1) * d * g])
            .expect("size"),
    );
    let dbi = &mut gp[obi + j * g..obi + (j + 1) * g];
    for row in 0..nt * b {
        for (acc, v) in dbi.iter_mut().zip(&dgi[row * g..(row + 1) * g]) {
            *acc += *v;
        }
    }
    gp[owh + j * h * g..owh + (j + 1) * h * g].copy_from_slice(&dwh);
    gp[obh + j * g..obh + (j + 1) * g].copy_from_slice(&dbh);
}

impl ScanOp {
    fn run_fwd<T: Real + candle_core::WithDType>(&self, p: &[T]) -> Result<CpuStorage> {
        let dm = self.dims;
        let x = values::<T>(&self.xs)?;
        let mut states = vec![T::zero(); dm.t * dm.k * dm.b * dm.h];
        let caches: Vec<Cache<T>> = (0..dm.k)
            .map(|j| forward_band(p, &x, dm, j, self.reverse, &mut states, true).expect("kept"))
            .collect();
        // Kept for the backward pass (which would otherwise recompute them).
        if let Ok(mut slot) = self.cache.lock() {
            *slot = Some(Box::new(caches));
        }
        Ok(T::storage(states))
    }

    fn run_bwd<T: Real + candle_core::WithDType>(&self, arg: &Tensor, grad: &Tensor) -> Result<Tensor> {
        let dm = self.dims;
        let p = values::<T>(arg)?;
        let x = values::<T>(&self.xs)?;
        let ds = values::<T>(&grad.to_dtype(arg.dtype())?)?;
        let kept = self.cache.lock().ok().and_then(|mut slot| slot.take());
        let caches: Vec<Cache<T>> = match kept.and_then(|c| c.downcast::<Vec<Cache<T>>>().ok()) {
            Some(c) => *c,
            None => {
                let mut scratch = vec![T::zero(); dm.t * dm.k * dm.b * dm.h];
                (0..dm.k)
                    .map(|j| forward_band(&p, &x, dm, j, self.reverse, &mut scratch, true).expect("kept"))
                    .collect()
            }
        };
        let mut gp = vec![T::zero(); dm.packed_len()];
        for (j, cc) in caches.iter().enumerate() {
            backward_band(&p, &x, dm, j, self.reverse, cc, &ds, &mut gp);
        }
        Tensor::from_vec(gp, dm.packed_len(), arg.device())
    }
}

impl CustomOp1 for ScanOp {
    fn name(&self) -> &'static str {
        "band-gru-scan"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let dm = self.dims;
        let range = layout.contiguous_offsets().filter(|(a, b)| b - a == dm.packed_len());
        let Some((start, end)) = range else {
            candle_core::bail!("band-gru-scan: parameters not contiguous");
        };
        let out = if let Some(p) = f32::slice(storage) {
            self.run_fwd(&p[start..end])?
        } else if let Some(p) = f64::slice(storage) {
            self.run_fwd(&p[start..end])?
        } else {
            candle_core::bail!("band-gru-scan: f32 or f64 parameters only");
        };
        Ok((out, Shape::from((dm.t, dm.k, dm.b, dm.h))))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let g = match arg.dtype() {
            DType::F32 => self.run_bwd::<f32>(arg, grad_res)?,
            DType::F64 => self.run_bwd::<f64>(arg, grad_res)?,
            other => candle_core::bail!("band-gru-scan: f32 or f64 only, got {other:?}"),
        };
        Ok(Some(g))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ParamStore;
    use candle_core::Device;

    /// The fused scan against stepping the cell with candle ops: the same states and the same parameter
    /// gradients (f64), forwards and backwards in time.
    #[test]
    fn matches_the_stepped_cell_and_its_gradients() -> Result<()> {
        let (t, k, b, d, h) = (5, 2, 3, 4, 6);
        let dev = Device::Cpu;
        let store = ParamStore::new(3);
        let cell = BandGruCell::new(k, d, h, store.var_builder(DType::F64, &dev).pp("gru"))?;
        let xs = Tensor::arange(0.0f64, (t * k * b * d) as f64, &dev)?
            .affine(0.37, 0.0)?
            .sin()?
            .reshape((t, k, b, d))?;
        let weights = Tensor::arange(0.0f64, (t * k * b * h) as f64, &dev)?
            .affine(0.11, 0.3)?
            .cos()?
            .reshape((t, k, b, h))?;
        for reverse in [false, true] {
            let fused = band_gru_scan(&cell, &xs, reverse)?;
            let mut hcur = Tensor::zeros((k, b, h), DType::F64, &dev)?;
            let mut states = vec![None; t];
            for s in 0..t {
                let i = if reverse { t - 1 - s } else { s };
                hcur = cell.step(&xs.get(i)?, &hcur)?;
                states[i] = Some(hcur.clone());
            }
            let stepped = Tensor::stack(&states.into_iter().map(Option::unwrap).collect::<Vec<_>>(), 0)?;
            let diff = (&fused - &stepped)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(diff < 1e-12, "states differ by {diff}");
            let ga = (fused * &weights)?.sum_all()?.backward()?;
            let gb = (stepped * &weights)?.sum_all()?.backward()?;
            for (name, v) in store.vars() {
                let (a, b) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
                let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(diff < 1e-12, "{name}: gradients differ by {diff} (reverse {reverse})");
            }
        }
        Ok(())
    }
}
