//! A seeded, splittable random stream: reproducible weight init, batching and sampling noise on CPU (candle's
//! CPU RNG cannot be seeded), with a state that checkpoints can save and restore.

use candle_core::{DType, Device, Result, Shape, Tensor};
use rand_distr::{Distribution, StandardNormal};

/// xoshiro256** seeded through SplitMix64.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SeededRng {
    s: [u64; 4],
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a of a label, for deriving independent streams by name.
fn fnv(label: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for b in label.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl SeededRng {
    /// A stream from a seed.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        SeededRng { s: [splitmix(&mut sm), splitmix(&mut sm), splitmix(&mut sm), splitmix(&mut sm)] }
    }

    /// An independent stream for `label` derived from `seed` (the same seed and label always give the same
    /// stream, whatever else was drawn): `SeededRng::derive(seed, "init/encoder.0.weight")`.
    pub fn derive(seed: u64, label: &str) -> Self {
        SeededRng::new(seed ^ fnv(label).rotate_left(17))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (the ziggurat method, `rand_distr::StandardNormal`).
    pub fn normal(&mut self) -> f64 {
        StandardNormal.sample(self)
    }

    /// Uniform in `[0, n)`.
    pub fn below(&mut self, n: usize) -> usize {
        #[allow(clippy::cast_possible_truncation)]
        let r = ((u128::from(self.next_u64()) * n as u128) >> 64) as usize;
        r
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i + 1);
            v.swap(i, j);
        }
    }

    /// A tensor of standard normal draws.
    pub fn normal_tensor(
        &mut self,
        shape: impl Into<Shape>,
        dtype: DType,
        device: &Device,
    ) -> Result<Tensor> {
        let shape = shape.into();
        let n = shape.elem_count();
        if dtype == DType::F32 {
            let v: Vec<f32> = (0..n).map(|_| StandardNormal.sample(self)).collect();
            return Tensor::from_vec(v, shape, device);
        }
        let v: Vec<f64> = (0..n).map(|_| self.normal()).collect();
        Tensor::from_vec(v, shape, device)?.to_dtype(dtype)
    }

    /// A tensor uniform in `[lo, hi)`.
    pub fn uniform_tensor(
        &mut self,
        shape: impl Into<Shape>,
        lo: f64,
        hi: f64,
        dtype: DType,
        device: &Device,
    ) -> Result<Tensor> {
        let shape = shape.into();
        let v: Vec<f64> = (0..shape.elem_count()).map(|_| lo + (hi - lo) * self.uniform()).collect();
        Tensor::from_vec(v, shape, device)?.to_dtype(dtype)
    }
}

/// The stream as a `rand` generator (for `rand_distr`'s samplers).
impl rand_core::RngCore for SeededRng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        SeededRng::next_u64(self)
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let bytes = SeededRng::next_u64(self).to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproducible_and_roughly_normal() {
        let mut a = SeededRng::new(42);
        let mut b = SeededRng::new(42);
        assert_eq!(a.next_u64(), b.next_u64());
        assert_ne!(SeededRng::derive(1, "x").next_u64(), SeededRng::derive(1, "y").next_u64());
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| a.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
        // The tails too: P(|x| > 2) = 0.0455, P(|x| > 3) = 0.0027 (the ziggurat's tail sampler).
        let beyond = |c: f64| xs.iter().filter(|x| x.abs() > c).count() as f64 / n as f64;
        assert!(
            (beyond(2.0) - 0.0455).abs() < 0.006 && (beyond(3.0) - 0.0027).abs() < 0.0015,
            "{} {}",
            beyond(2.0),
            beyond(3.0)
        );
        // f32 tensors are drawn in f32, as the same kind of values.
        let t = SeededRng::new(3).normal_tensor(n, DType::F32, &Device::Cpu).and_then(|t| t.to_vec1::<f32>());
        let t = t.expect("tensor");
        let m32 = t.iter().map(|x| f64::from(*x)).sum::<f64>() / n as f64;
        let v32 = t.iter().map(|x| (f64::from(*x) - m32).powi(2)).sum::<f64>() / n as f64;
        assert!(m32.abs() < 0.03 && (v32 - 1.0).abs() < 0.05, "{m32} {v32}");
        let mut v: Vec<usize> = (0..10).collect();
        a.shuffle(&mut v);
        let mut s = v.clone();
        s.sort_unstable();
        assert_eq!(s, (0..10).collect::<Vec<_>>());
    }
}
