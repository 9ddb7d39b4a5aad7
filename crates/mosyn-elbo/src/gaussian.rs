//! Diagonal Gaussian terms: log-density, closed-form KL, and a variance floor.

use candle_core::{Result, Tensor};

/// `ln(2π)`.
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// `softplus(raw) + floor`: a variance that is positive, smooth, and never below `floor` (unfloored variances
/// are where public VRNN code got its NaNs). Computed stably as `relu(x) + ln(1 + e^{-|x|})`.
pub fn floored_variance(raw: &Tensor, floor: f64) -> Result<Tensor> {
    let soft = (raw.relu()? + (raw.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    soft + floor
}

/// Elementwise `log N(x; mu, var)`; all three broadcast-compatible.
pub fn log_density(x: &Tensor, mu: &Tensor, var: &Tensor) -> Result<Tensor> {
    let d = x.broadcast_sub(mu)?;
    let q = d.sqr()?.broadcast_div(var)?;
    // -0.5 (ln 2π + ln var + (x - mu)^2 / var)
    (q.broadcast_add(&var.log()?)? + LN_2PI)?.affine(-0.5, 0.0)
}

/// Elementwise `KL(N(mq, vq) || N(mp, vp))` for diagonal Gaussians.
pub fn kl_diag(mq: &Tensor, vq: &Tensor, mp: &Tensor, vp: &Tensor) -> Result<Tensor> {
    // 0.5 (ln vp - ln vq + (vq + (mq - mp)^2) / vp - 1)
    let d2 = mq.broadcast_sub(mp)?.sqr()?;
    let ratio = (vq.broadcast_add(&d2)?).broadcast_div(vp)?;
    ((vp.log()?.broadcast_sub(&vq.log()?)? + ratio)? - 1.0)?.affine(0.5, 0.0)
}

/// Elementwise `KL(N(mu, exp(logvar)) || N(0, 1))`.
pub fn kl_std_normal(mu: &Tensor, logvar: &Tensor) -> Result<Tensor> {
    // 0.5 (exp(logvar) + mu^2 - 1 - logvar)
    ((logvar.exp()? + mu.sqr()?)? - 1.0)?.sub(logvar)?.affine(0.5, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn s(t: &Tensor) -> f64 {
        t.to_scalar::<f64>().unwrap()
    }

    #[test]
    fn closed_forms() {
        let dev = Device::Cpu;
        let x = Tensor::new(1.5f64, &dev).unwrap();
        let m = Tensor::new(0.5f64, &dev).unwrap();
        let v = Tensor::new(4.0f64, &dev).unwrap();
        let want = -0.5 * (LN_2PI + 4f64.ln() + 0.25);
        assert!((s(&log_density(&x, &m, &v).unwrap()) - want).abs() < 1e-15);
        let z = Tensor::new(0.0f64, &dev).unwrap();
        let one = Tensor::new(1.0f64, &dev).unwrap();
        assert!(s(&kl_diag(&m, &v, &m, &v).unwrap()).abs() < 1e-15);
        // KL(N(0.5, e^lv) || N(0,1)) two ways.
        let lv = Tensor::new(0.3f64, &dev).unwrap();
        let a = s(&kl_std_normal(&m, &lv).unwrap());
        let b = s(&kl_diag(&m, &lv.exp().unwrap(), &z, &one).unwrap());
        assert!((a - b).abs() < 1e-15 && a > 0.0);
        let raw = Tensor::new(&[-50.0f64, 0.0, 50.0], &dev).unwrap();
        let fv: Vec<f64> = floored_variance(&raw, 1e-4).unwrap().to_vec1().unwrap();
        assert!(
            (fv[0] - 1e-4).abs() < 1e-12
                && (fv[1] - (2f64.ln() + 1e-4)).abs() < 1e-12
                && (fv[2] - 50.0001).abs() < 1e-9
        );
    }
}
