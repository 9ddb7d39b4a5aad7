//! Linear combinations of tensors, `base + sum_i c_i x_i`, the only arithmetic the solvers do on states.

use candle_core::{Result, Tensor};

/// `sum_i c_i x_i` (terms with `c_i == 0` skipped), or `None` if every coefficient is 0.
pub(crate) fn weighted_sum(terms: &[(f64, &Tensor)]) -> Result<Option<Tensor>> {
    let mut acc: Option<Tensor> = None;
    for &(c, x) in terms {
        if c == 0.0 {
            continue;
        }
        let term = if c == 1.0 { x.clone() } else { x.affine(c, 0.0)? };
        acc = Some(match acc {
            None => term,
            Some(a) => (a + term)?,
        });
    }
    Ok(acc)
}

/// `base + sum_i c_i x_i`: the sum first, then the base (as torchdiffeq adds `y0` to the summed stages).
pub(crate) fn add_weighted(base: &Tensor, terms: &[(f64, &Tensor)]) -> Result<Tensor> {
    match weighted_sum(terms)? {
        None => Ok(base.clone()),
        Some(s) => base + s,
    }
}
