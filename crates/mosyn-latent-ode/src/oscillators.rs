//! The latent field's fixed oscillators: per band, 2x2 rotations at log-spaced frequencies, as the linear map
//! `R^T` the field adds and as its exact flow `exp(s R^T)`, which the rotating frame turns by.

use candle_core::{DType, Device, Result, Tensor};

/// Per band (`K` of them) a block-diagonal rotation generator on a latent of size `L`: 2x2 blocks
/// `[[0, -w], [w, 0]]` on the pairs `(z_2p, z_2p+1)`, stored transposed for `z R^T`; an odd last latent has none.
#[derive(Debug, Clone)]
pub struct Oscillators {
    /// Radians per ODE time unit, `K x pairs`, band-major (0 for a band without oscillators).
    omega: Vec<f64>,
    latent: usize,
    /// `R^T`, `(K, L, L)`.
    generator: Tensor,
}

impl Oscillators {
    /// Oscillators for a latent of size `latent`, per band at frequencies log-spaced over that band's `[lo, hi]`
    /// Hz (`[0, 0]`: none), converted to radians per ODE time unit with `time_scale` (ODE time per second).
    /// `None` when no band has any.
    pub fn new(
        latent: usize,
        ranges: &[[f64; 2]],
        time_scale: f64,
        dtype: DType,
        device: &Device,
    ) -> Result<Option<Oscillators>> {
        if ranges.iter().all(|r| *r == [0.0, 0.0]) {
            return Ok(None);
        }
        let pairs = latent / 2;
        let mut omega = Vec::with_capacity(ranges.len() * pairs);
        for hz in ranges {
            for p in 0..pairs {
                let f = if *hz == [0.0, 0.0] {
                    0.0
                } else if pairs == 1 {
                    hz[0]
                } else {
                    hz[0] * (hz[1] / hz[0]).powf(p as f64 / (pairs - 1) as f64)
                };
                omega.push(std::f64::consts::TAU * f / time_scale);
            }
        }
        let generator = blocks(&omega, ranges.len(), latent, |w| [0.0, w]);
        let generator =
            Tensor::from_vec(generator, (ranges.len(), latent, latent), device)?.to_dtype(dtype)?;
        Ok(Some(Oscillators { omega, latent, generator }))
    }

    /// `R^T`, `(K, L, L)`: the field's linear part is `z R^T`.
    pub fn generator(&self) -> &Tensor {
        &self.generator
    }

    /// The exact flow of `dz/dt = z R^T` over each time span in `spans`: `exp(s R^T)` (rotations by `w s`), as
    /// `(spans.len(), K, L, L)` in the generator's dtype; `z(t0 + s) = z(t0) exp(s R^T)`.
    pub fn flow(&self, spans: &[f64]) -> Result<Tensor> {
        let k = self.generator.dim(0)?;
        let l = self.latent;
        let mut all = Vec::with_capacity(spans.len() * k * l * l);
        for &s in spans {
            all.extend(blocks(&self.omega, k, l, |w| [(w * s).cos(), (w * s).sin()]));
        }
        Tensor::from_vec(all, (spans.len(), k, l, l), self.generator.device())?
            .to_dtype(self.generator.dtype())
    }
}

/// `K` block-diagonal `L x L` matrices, row-major: for pair `p` of band `j` with rate `w`, `entry(w) = [d, o]`
/// gives the block `[[d, o], [-o, d]]`; an unpaired last latent gets `entry(0)[0]`.
fn blocks(omega: &[f64], k: usize, l: usize, entry: impl Fn(f64) -> [f64; 2]) -> Vec<f64> {
    let pairs = l / 2;
    let mut m = vec![0.0f64; k * l * l];
    for j in 0..k {
        let band = &mut m[j * l * l..(j + 1) * l * l];
        for p in 0..pairs {
            let [d, o] = entry(omega[j * pairs + p]);
            let (a, b) = (2 * p, 2 * p + 1);
            band[a * l + a] = d;
            band[b * l + b] = d;
            band[a * l + b] = o;
            band[b * l + a] = -o;
        }
        if l % 2 == 1 {
            band[(l - 1) * l + (l - 1)] = entry(0.0)[0];
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The flow is the generator's exponential: the identity at 0, a group in time (`E(a) E(b) = E(a + b)`),
    /// orthogonal, and its derivative at 0 the generator; each band turns at its own rates.
    #[test]
    fn the_flow_is_the_exponential_of_the_generator() -> Result<()> {
        let dev = Device::Cpu;
        let osc =
            Oscillators::new(5, &[[0.25, 4.0], [1.5, 5.0], [0.0, 0.0]], 2.0, DType::F64, &dev)?.unwrap();
        let close = |a: &Tensor, b: &Tensor, tol: f64| -> Result<()> {
            let d = (a - b)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f64>()?;
            assert!(d < tol, "{d}");
            Ok(())
        };
        let e = osc.flow(&[0.0, 0.3, 0.5, 0.8])?;
        let eye = Tensor::eye(5, DType::F64, &dev)?.unsqueeze(0)?.broadcast_as((3, 5, 5))?;
        close(&e.get(0)?, &eye, 1e-15)?;
        close(&e.get(1)?.matmul(&e.get(2)?)?, &e.get(3)?, 1e-12)?;
        close(&e.get(3)?.matmul(&e.get(3)?.transpose(1, 2)?)?, &eye, 1e-12)?;
        let h = 1e-6;
        let d = osc.flow(&[h, -h])?;
        close(&((d.get(0)? - d.get(1)?)? / (2.0 * h))?, osc.generator(), 1e-6)?;
        // Band 0's pairs turn at 0.25 and 4 Hz, band 1's at 1.5 and 5 Hz; the third band's not at all.
        let g: Vec<Vec<Vec<f64>>> = osc.generator().to_vec3()?;
        let w = |hz: f64| std::f64::consts::TAU * hz / 2.0;
        for (band, a, hz) in [(0, 0, 0.25), (0, 2, 4.0), (1, 0, 1.5), (1, 2, 5.0)] {
            approx::assert_relative_eq!(g[band][a][a + 1], w(hz), max_relative = 1e-12);
            assert_eq!(g[band][a + 1][a], -g[band][a][a + 1]);
        }
        assert!(g[2].iter().flatten().all(|&v| v == 0.0));
        assert!(Oscillators::new(4, &[[0.0, 0.0]; 2], 1.0, DType::F64, &dev)?.is_none());
        Ok(())
    }
}
