//! The GRU update of one row as separate elementwise passes, the inner step of the fused GRU kernels.

use crate::real::Real;

/// The GRU update of one row, as separate elementwise passes over contiguous slices (so the gates' `exp`
/// vectorises): from input gates `gi` and hidden gates `gh` (`3H` each, gates r, z, n), the hidden biases
/// `bh` (`3H`) and the previous state `hp` (`H`), writes `r`, `u` (the update gate), `ghn = gh_n + bh_n`, `n`
/// and the new state `h` (`H` each).
#[allow(clippy::too_many_arguments)]
pub fn gru_row<T: Real>(
    gi: &[T],
    gh: &[T],
    bh: &[T],
    hp: &[T],
    r: &mut [T],
    u: &mut [T],
    ghn: &mut [T],
    n: &mut [T],
    h: &mut [T],
) {
    let w = hp.len();
    let (gi_r, gi_u, gi_n) = (&gi[..w], &gi[w..2 * w], &gi[2 * w..3 * w]);
    let (gh_r, gh_u, gh_n) = (&gh[..w], &gh[w..2 * w], &gh[2 * w..3 * w]);
    let (b_r, b_u, b_n) = (&bh[..w], &bh[w..2 * w], &bh[2 * w..3 * w]);
    for (((o, a), b), c) in r.iter_mut().zip(gi_r).zip(gh_r).zip(b_r) {
        *o = (*a + *b + *c).sigmoid();
    }
    for (((o, a), b), c) in u.iter_mut().zip(gi_u).zip(gh_u).zip(b_u) {
        *o = (*a + *b + *c).sigmoid();
    }
    for ((o, b), c) in ghn.iter_mut().zip(gh_n).zip(b_n) {
        *o = *b + *c;
    }
    for (((o, a), rv), g) in n.iter_mut().zip(gi_n).zip(r.iter()).zip(ghn.iter()) {
        *o = (*a + *rv * *g).tanh();
    }
    for (((o, nv), uv), p) in h.iter_mut().zip(n.iter()).zip(u.iter()).zip(hp) {
        *o = *nv + *uv * (*p - *nv);
    }
}
