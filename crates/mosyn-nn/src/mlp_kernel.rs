//! One band's MLP on row-major slices, forward and backward: the kernel under [`super::FusedBandMlp`] and under
//! model crates' fused ops (the VRNN's training ELBO), so that each writes its own data flow and none its own
//! matmul chain.

use ndarray::ArrayViewMut2;

use crate::activation::Activation;
use crate::gemm::gemm;
use crate::real::Real;
use crate::storage::view;

/// Layer widths `widths[0] -> ... -> widths[L]` with `act` after every layer but the last.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpKernel {
    /// The widths, input first.
    pub widths: Vec<usize>,
    /// The nonlinearity between layers.
    pub act: Activation,
}

/// One layer's parameters: the weight (`in x out`, row-major) and the bias (`out`).
pub type LayerParams<'a, T> = (&'a [T], &'a [T]);

/// One layer's gradients, shaped as its [`LayerParams`].
pub type LayerGrads<T> = (Vec<T>, Vec<T>);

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

/// `y = x W + b` for `rows` rows into `y` (`rows x cols`): `x` is `rows x inner`, `w` is `inner x cols`.
pub fn affine<T: Real>(x: &[T], w: &[T], b: &[T], rows: usize, inner: usize, cols: usize, y: &mut [T]) {
    for row in y.chunks_exact_mut(cols) {
        row.copy_from_slice(b);
    }
    gemm(
        T::one(),
        &view(x, rows, inner),
        &view(w, inner, cols),
        T::one(),
        &mut ArrayViewMut2::from_shape((rows, cols), y).expect("size"),
    );
}

/// `x W + b` for `rows` rows as a new `rows x cols` vector, built from the bias rows (no zero-fill first).
pub fn affine_new<T: Real>(x: &[T], w: &[T], b: &[T], rows: usize, inner: usize, cols: usize) -> Vec<T> {
    let mut y = Vec::with_capacity(rows * cols);
    for _ in 0..rows {
        y.extend_from_slice(b);
    }
    gemm(
        T::one(),
        &view(x, rows, inner),
        &view(w, inner, cols),
        T::one(),
        &mut ArrayViewMut2::from_shape((rows, cols), &mut y[..]).expect("size"),
    );
    y
}

impl MlpKernel {
    /// The number of layers.
    pub fn layers(&self) -> usize {
        self.widths.len() - 1
    }

    /// The outputs of the first `upto` layers for the `n` rows `x` (`n x widths[0]`), each `n x width`: activated,
    /// except the last layer's.
    pub fn forward<T: Real>(
        &self,
        params: &[LayerParams<'_, T>],
        x: &[T],
        n: usize,
        upto: usize,
    ) -> Vec<Vec<T>> {
        let layers = self.layers();
        let mut outs: Vec<Vec<T>> = Vec::with_capacity(upto);
        for (i, (&(w, b), fw)) in params.iter().zip(self.widths.windows(2)).enumerate().take(upto) {
            let (fi, fo) = (fw[0], fw[1]);
            let input: &[T] = if i == 0 { x } else { &outs[i - 1] };
            let mut y = affine_new(input, w, b, n, fi, fo);
            if i + 1 < layers {
                for v in &mut y {
                    *v = act_fwd(self.act, *v);
                }
            }
            outs.push(y);
        }
        outs
    }

    /// The backward pass from `g`, the gradient of the last layer's output (`n x out`), given the input `x` and
    /// the hidden layers' outputs `hidden` (the first `L - 1` of [`Self::forward`]): every layer's gradients, and
    /// the input's added into `gx` (`n x widths[0]`) when given.
    pub fn backward<T: Real>(
        &self,
        params: &[LayerParams<'_, T>],
        x: &[T],
        hidden: &[Vec<T>],
        mut g: Vec<T>,
        n: usize,
        gx: Option<&mut [T]>,
    ) -> Vec<LayerGrads<T>> {
        let one = T::one();
        let layers = self.layers();
        let mut grads: Vec<LayerGrads<T>> = Vec::with_capacity(layers);
        let mut gx = gx;
        for i in (0..layers).rev() {
            let (fi, fo) = (self.widths[i], self.widths[i + 1]);
            let input: &[T] = if i == 0 { x } else { &hidden[i - 1] };
            let mut gw = vec![T::zero(); fi * fo];
            gemm(
                one,
                &view(input, n, fi).t(),
                &view(&g, n, fo),
                T::zero(),
                &mut ArrayViewMut2::from_shape((fi, fo), &mut gw[..]).expect("size"),
            );
            let mut gb = vec![T::zero(); fo];
            for row in g.chunks_exact(fo) {
                for (acc, v) in gb.iter_mut().zip(row) {
                    *acc += *v;
                }
            }
            grads.push((gw, gb));
            let w = view(params[i].0, fi, fo);
            if i == 0 {
                if let Some(gx) = gx.take() {
                    gemm(
                        one,
                        &view(&g, n, fo),
                        &w.t(),
                        one,
                        &mut ArrayViewMut2::from_shape((n, fi), gx).expect("size"),
                    );
                }
            } else {
                let mut gi = vec![T::zero(); n * fi];
                gemm(
                    one,
                    &view(&g, n, fo),
                    &w.t(),
                    T::zero(),
                    &mut ArrayViewMut2::from_shape((n, fi), &mut gi[..]).expect("size"),
                );
                for (v, h) in gi.iter_mut().zip(&hidden[i - 1]) {
                    *v *= act_grad(self.act, *h);
                }
                g = gi;
            }
        }
        grads.reverse();
        grads
    }
}
