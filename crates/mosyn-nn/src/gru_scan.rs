//! A whole GRU sequence for `K` bands as one candle op with a hand-written backward (backpropagation through
//! time): the input gates of every step come in as one tensor (one big matmul outside the loop, or any tracked
//! expression), then per step one hidden matmul and fused gate arithmetic, with no graph nodes per step. Same
//! equations as [`super::BandGruCell`].
//!
//! Gradients flow to the hidden weights and to the input gates (and through those to whatever made them).

use crate::NnError;
use std::any::Any;
use std::sync::Mutex;

use crate::gemm::gemm;
use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};
use ndarray::ArrayViewMut2;

use crate::gru::BandGruCell;
use crate::gru_row::gru_row;
use crate::linear::BandLinear;
use crate::mlp::BandMlp;
use crate::real::Real;
use crate::storage::{storage_slice, transposed, values, view};

const OP: &str = "band-gru-scan";

/// Runs `cell` over `xs` (`(K, T, B, D)`) from a zero state, forwards in time or (`reverse`) backwards; returns
/// every state, `(K, T, B, H)`, where entry `t` is the state after reading `x_t` (so with `reverse` the final
/// state is entry 0). Differentiable in the cell's parameters and in `xs`.
pub fn band_gru_scan(cell: &BandGruCell, xs: &Tensor, reverse: bool) -> Result<Tensor> {
    xs.dims4()?;
    let input = BandMlp::from(cell.input.clone());
    let gi = input.forward_fused(xs)?;
    band_gru_scan_gates(&cell.hidden, &gi, reverse)
}

/// The GRU recurrence from precomputed input gates `gi` (`(K, T, B, 3H)`: `x_t W_i + b_i`, gates r, z, n) and
/// the hidden map `hidden` (`(K, H, 3H)`, `(K, 1, 3H)`), from a zero state: every state, `(K, T, B, H)`.
pub fn band_gru_scan_gates(hidden: &BandLinear, gi: &Tensor, reverse: bool) -> Result<Tensor> {
    let (k, t, b, g) = gi.dims4()?;
    let h = g / 3;
    if g % 3 != 0 || hidden.weight.dims() != [k, h, g] {
        let message = format!("input gates {:?} for hidden weights {:?}", gi.dims(), hidden.weight.dims());
        return Err(NnError::shape("band_gru_scan", message));
    }
    let dtype = hidden.weight.dtype();
    let packed = Tensor::cat(&[hidden.weight.flatten_all()?, hidden.bias.flatten_all()?], 0)?;
    let op = ScanOp { dims: Dims { t, k, b, h }, reverse, cache: Mutex::new(None) };
    packed.apply_op2(&gi.to_dtype(dtype)?.contiguous()?, op)
}

#[derive(Debug, Clone, Copy)]
struct Dims {
    t: usize,
    k: usize,
    b: usize,
    h: usize,
}

impl Dims {
    /// Offset of `b_h` in the packed parameters (`W_h` starts at 0).
    fn bias_offset(&self) -> usize {
        self.k * self.h * 3 * self.h
    }

    fn packed_len(&self) -> usize {
        self.bias_offset() + self.k * 3 * self.h
    }

    /// Elements of one band's gates, `(T, B, 3H)`.
    fn band_gates(&self) -> usize {
        self.t * self.b * 3 * self.h
    }

    /// Elements of one band's states, `(T, B, H)`.
    fn band_states(&self) -> usize {
        self.t * self.b * self.h
    }
}

struct ScanOp {
    dims: Dims,
    reverse: bool,
    /// The forward pass's gates (`Vec<ScanCache<T>>`), taken by the backward pass.
    cache: Mutex<Option<Box<dyn Any + Send>>>,
}

/// One band's GRU over a whole sequence from its precomputed input gates, forward and backward on row-major
/// slices: `t` steps of `b` rows, state `h`, forwards in time or (`reverse`) backwards. The kernel under
/// [`band_gru_scan_gates`], and under model crates' fused ops (STORN's training ELBO).
#[derive(Debug, Clone, Copy)]
pub struct GruScan {
    /// Steps.
    pub t: usize,
    /// Rows a step.
    pub b: usize,
    /// State width.
    pub h: usize,
    /// Backwards in time.
    pub reverse: bool,
}

/// What the backward pass needs from the forward pass of one band: per step (in time index order) the state
/// before the step and the gates `r`, `z`, `n` and `W_hn h + b_hn`, each `(B, H)`.
pub struct ScanCache<T> {
    h_prev: Vec<T>,
    r: Vec<T>,
    z: Vec<T>,
    n: Vec<T>,
    ghn: Vec<T>,
}

impl GruScan {
    /// The step order: time index of step `s`.
    fn time(&self, s: usize) -> usize {
        if self.reverse { self.t - 1 - s } else { s }
    }

    /// The forward pass from the gates `gi` (`(T, B, 3H)`, gates r, z, n) with hidden weights `wh` (`H x 3H`) and
    /// bias `bh` (`3H`), from a zero state: writes the states into `out` (`(T, B, H)`).
    pub fn forward<T: Real>(&self, wh: &[T], bh: &[T], gi: &[T], out: &mut [T]) -> ScanCache<T> {
        let GruScan { t: nt, b, h, .. } = *self;
        let g = 3 * h;
        let wh = view(wh, h, g);
        let mut cc = ScanCache {
            h_prev: vec![T::zero(); nt * b * h],
            r: vec![T::zero(); nt * b * h],
            z: vec![T::zero(); nt * b * h],
            n: vec![T::zero(); nt * b * h],
            ghn: vec![T::zero(); nt * b * h],
        };
        let mut hcur = vec![T::zero(); b * h];
        let mut gh = vec![T::zero(); b * g];
        for s in 0..nt {
            let t = self.time(s);
            gemm(
                T::one(),
                &view(&hcur, b, h),
                &wh,
                T::zero(),
                &mut ArrayViewMut2::from_shape((b, g), &mut gh[..]).expect("size"),
            );
            let o = &mut out[t * b * h..(t + 1) * b * h];
            cc.h_prev[t * b * h..(t + 1) * b * h].copy_from_slice(&hcur);
            for row in 0..b {
                let at = (t * b + row) * h..(t * b + row + 1) * h;
                gru_row(
                    &gi[(t * b + row) * g..(t * b + row + 1) * g],
                    &gh[row * g..(row + 1) * g],
                    bh,
                    &hcur[row * h..(row + 1) * h],
                    &mut cc.r[at.clone()],
                    &mut cc.z[at.clone()],
                    &mut cc.ghn[at.clone()],
                    &mut cc.n[at],
                    &mut o[row * h..(row + 1) * h],
                );
            }
            hcur.copy_from_slice(o);
        }
        cc
    }

    /// The backward pass given `ds` (`(T, B, H)`, the loss gradient of the states): writes the gradient of the
    /// gates into `dgi` (`(T, B, 3H)`), of `wh` into `gwh` and of `bh` into `gbh`.
    pub fn backward<T: Real>(
        &self,
        wh: &[T],
        cc: &ScanCache<T>,
        ds: &[T],
        dgi: &mut [T],
        gwh: &mut [T],
        gbh: &mut [T],
    ) {
        let GruScan { t: nt, b, h, .. } = *self;
        let g = 3 * h;
        // W_h^T by rows, once: the per-step products then read it without a copy.
        let wht = transposed(wh, h, g);
        let wh_t = view(&wht, g, h);
        // Every step's hidden-gate gradient (time index order), for one weight-gradient GEMM at the end.
        let mut dgh_all = vec![T::zero(); nt * b * g];
        let mut dbh = vec![T::zero(); g];
        let mut dh = vec![T::zero(); b * h];
        let mut dh_prev = vec![T::zero(); b * h];
        let one = T::one();
        for s in (0..nt).rev() {
            let t = self.time(s);
            let dst = &ds[t * b * h..(t + 1) * b * h];
            for row in 0..b {
                let dgir = &mut dgi[(t * b + row) * g..(t * b + row + 1) * g];
                let dghr = &mut dgh_all[(t * b + row) * g..(t * b + row + 1) * g];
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
            let dgh = &dgh_all[t * b * g..(t + 1) * b * g];
            let dgh_v = view(dgh, b, g);
            // db_h += sum over rows; dh_prev += dGH W_h^T.
            for row in dgh.chunks_exact(g) {
                for (acc, v) in dbh.iter_mut().zip(row) {
                    *acc += *v;
                }
            }
            gemm(
                one,
                &dgh_v,
                &wh_t,
                one,
                &mut ArrayViewMut2::from_shape((b, h), &mut dh_prev[..]).expect("size"),
            );
            std::mem::swap(&mut dh, &mut dh_prev);
        }
        // dW_h = sum over steps of h_prev^T dGH, as one GEMM over all steps' rows.
        gemm(
            one,
            &view(&cc.h_prev, nt * b, h).t(),
            &view(&dgh_all, nt * b, g),
            T::zero(),
            &mut ArrayViewMut2::from_shape((h, g), gwh).expect("size"),
        );
        gbh.copy_from_slice(&dbh);
    }
}

impl ScanOp {
    fn kernel(&self) -> GruScan {
        let dm = self.dims;
        GruScan { t: dm.t, b: dm.b, h: dm.h, reverse: self.reverse }
    }

    /// Band `j`'s hidden weights and bias in the packed parameters.
    fn band<'a, T>(&self, p: &'a [T], j: usize) -> (&'a [T], &'a [T]) {
        let (h, ob) = (self.dims.h, self.dims.bias_offset());
        (&p[j * h * 3 * h..(j + 1) * h * 3 * h], &p[ob + j * 3 * h..ob + (j + 1) * 3 * h])
    }

    fn run_fwd<T: Real + candle_core::WithDType>(&self, p: &[T], gi: &[T]) -> CpuStorage {
        let dm = self.dims;
        let (ng, ns) = (dm.band_gates(), dm.band_states());
        let mut states = vec![T::zero(); dm.k * ns];
        let kernel = self.kernel();
        let caches: Vec<ScanCache<T>> = states
            .chunks_mut(ns)
            .enumerate()
            .map(|(j, out)| {
                let (wh, bh) = self.band(p, j);
                kernel.forward(wh, bh, &gi[j * ng..(j + 1) * ng], out)
            })
            .collect();
        // Kept for the backward pass (which would otherwise recompute them).
        if let Ok(mut slot) = self.cache.lock() {
            *slot = Some(Box::new(caches));
        }
        T::storage(states)
    }

    fn run_bwd<T: Real + candle_core::WithDType>(
        &self,
        params: &Tensor,
        gates: &Tensor,
        grad: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let dm = self.dims;
        let (ng, ns) = (dm.band_gates(), dm.band_states());
        let p = values::<T>(params)?;
        let ds = values::<T>(&grad.to_dtype(params.dtype())?)?;
        let kept = self.cache.lock().ok().and_then(|mut slot| slot.take());
        let kernel = self.kernel();
        let caches: Vec<ScanCache<T>> = match kept.and_then(|c| c.downcast::<Vec<ScanCache<T>>>().ok()) {
            Some(c) => *c,
            None => {
                let gi = values::<T>(gates)?;
                let mut scratch = vec![T::zero(); ns];
                (0..dm.k)
                    .map(|j| {
                        let (wh, bh) = self.band(&p, j);
                        kernel.forward(wh, bh, &gi[j * ng..(j + 1) * ng], &mut scratch)
                    })
                    .collect()
            }
        };
        let mut gp = vec![T::zero(); dm.packed_len()];
        let mut dgi = vec![T::zero(); dm.k * ng];
        let (h, g) = (dm.h, 3 * dm.h);
        let (gw, gb) = gp.split_at_mut(dm.bias_offset());
        for (j, cc) in caches.iter().enumerate() {
            let dgj = &mut dgi[j * ng..(j + 1) * ng];
            let (gwh, gbh) = (&mut gw[j * h * g..(j + 1) * h * g], &mut gb[j * g..(j + 1) * g]);
            kernel.backward(self.band(&p, j).0, cc, &ds[j * ns..(j + 1) * ns], dgj, gwh, gbh);
        }
        Ok((
            Tensor::from_vec(gp, dm.packed_len(), params.device())?,
            Tensor::from_vec(dgi, gates.shape(), gates.device())?,
        ))
    }
}

impl CustomOp2 for ScanOp {
    fn name(&self) -> &'static str {
        "band-gru-scan"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let dm = self.dims;
        let (np, ng) = (dm.packed_len(), dm.k * dm.band_gates());
        let out = match s1 {
            CpuStorage::F32(_) => self.run_fwd(
                storage_slice::<f32>(s1, l1, Some(np), OP, "weights")?,
                storage_slice::<f32>(s2, l2, Some(ng), OP, "gates")?,
            ),
            CpuStorage::F64(_) => self.run_fwd(
                storage_slice::<f64>(s1, l1, Some(np), OP, "weights")?,
                storage_slice::<f64>(s2, l2, Some(ng), OP, "gates")?,
            ),
            _ => {
                return Err(NnError::dtype("band-gru-scan", candle_core::backend::BackendStorage::dtype(s1)));
            }
        };
        Ok((out, Shape::from((dm.k, dm.t, dm.b, dm.h))))
    }

    fn bwd(
        &self,
        params: &Tensor,
        gates: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (gp, gg) = match params.dtype() {
            DType::F32 => self.run_bwd::<f32>(params, gates, grad)?,
            DType::F64 => self.run_bwd::<f64>(params, gates, grad)?,
            other => return Err(NnError::dtype("band-gru-scan", other)),
        };
        Ok((Some(gp), Some(gg)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use mosyn_elbo::ParamStore;

    /// The fused scan against stepping the cell with candle ops: the same states, the same parameter gradients
    /// and the same input gradients (f64), forwards and backwards in time.
    #[test]
    fn matches_the_stepped_cell_and_its_gradients() -> Result<()> {
        let (t, k, b, d, h) = (5, 2, 3, 4, 6);
        let dev = Device::Cpu;
        let store = ParamStore::new(3);
        let cell = BandGruCell::new(k, d, h, store.var_builder(DType::F64, &dev).pp("gru"))?;
        let xv = Tensor::arange(0.0f64, (k * t * b * d) as f64, &dev)?
            .affine(0.37, 0.0)?
            .sin()?
            .reshape((k, t, b, d))?;
        let xs = candle_core::Var::from_tensor(&xv)?;
        let weights = Tensor::arange(0.0f64, (t * k * b * h) as f64, &dev)?
            .affine(0.11, 0.3)?
            .cos()?
            .reshape((k, t, b, h))?;
        for reverse in [false, true] {
            let fused = band_gru_scan(&cell, &xs, reverse)?;
            let mut hcur = Tensor::zeros((k, b, h), DType::F64, &dev)?;
            let mut states = vec![None; t];
            for s in 0..t {
                let i = if reverse { t - 1 - s } else { s };
                hcur = cell.step(&xs.narrow(1, i, 1)?.squeeze(1)?, &hcur)?;
                states[i] = Some(hcur.clone());
            }
            let stepped = Tensor::stack(&states.into_iter().map(Option::unwrap).collect::<Vec<_>>(), 1)?;
            let diff = (&fused - &stepped)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(diff < 1e-12, "states differ by {diff}");
            let ga = (fused * &weights)?.sum_all()?.backward()?;
            let gb = (stepped * &weights)?.sum_all()?.backward()?;
            let (a, b) = (ga.get(xs.as_tensor()).unwrap(), gb.get(xs.as_tensor()).unwrap());
            assert!((a - b)?.abs()?.max_all()?.to_scalar::<f64>()? < 1e-12, "input gradients differ");
            for (name, v) in store.vars() {
                let (a, b) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
                let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(diff < 1e-12, "{name}: gradients differ by {diff} (reverse {reverse})");
            }
        }
        Ok(())
    }
}
