//! numpy's legacy `RandomState`: the MT19937 generator seeded by `init_genrand` (what `RandomState(seed)` does
//! for an integer seed), and `randint` by numpy's masked rejection sampling (32-bit draws for ranges below 2^32,
//! 64-bit draws `(next << 32) | next` above), so the same seed gives the same integers as numpy.

use crate::EvalError;

const N: usize = 624;
const M: usize = 397;

/// The generator.
#[derive(Debug, Clone)]
pub struct RandomState {
    mt: Box<[u32; N]>,
    index: usize,
}

impl RandomState {
    /// `numpy.random.RandomState(seed)`.
    pub fn new(seed: u32) -> RandomState {
        let mut mt = Box::new([0u32; N]);
        mt[0] = seed;
        for i in 1..N {
            mt[i] = 1_812_433_253u32.wrapping_mul(mt[i - 1] ^ (mt[i - 1] >> 30)).wrapping_add(i as u32);
        }
        RandomState { mt, index: N }
    }

    fn twist(&mut self) {
        for i in 0..N {
            let y = (self.mt[i] & 0x8000_0000) | (self.mt[(i + 1) % N] & 0x7fff_ffff);
            let mut v = self.mt[(i + M) % N] ^ (y >> 1);
            if y & 1 != 0 {
                v ^= 0x9908_b0df;
            }
            self.mt[i] = v;
        }
        self.index = 0;
    }

    /// The next 32-bit output.
    pub fn next_u32(&mut self) -> u32 {
        if self.index >= N {
            self.twist();
        }
        let mut y = self.mt[self.index];
        self.index += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    fn next_u64(&mut self) -> u64 {
        (u64::from(self.next_u32()) << 32) | u64::from(self.next_u32())
    }

    /// `RandomState.randint(low, high)`: uniform in `[low, high)`, the same draws as numpy's legacy generator.
    pub fn randint(&mut self, low: i64, high: i64) -> Result<i64, EvalError> {
        if high <= low {
            return Err(EvalError::EmptyRange { low, high });
        }
        // numpy draws in [0, rng] with rng = high - 1 - low, masking to the next power of two minus one.
        let rng = (high - 1).wrapping_sub(low) as u64;
        if rng == 0 {
            return Ok(low);
        }
        let mask = u64::MAX >> rng.leading_zeros();
        let v = if rng <= u64::from(u32::MAX) {
            if rng == u64::from(u32::MAX) {
                u64::from(self.next_u32())
            } else {
                loop {
                    let v = u64::from(self.next_u32()) & mask;
                    if v <= rng {
                        break v;
                    }
                }
            }
        } else if rng == u64::MAX {
            self.next_u64()
        } else {
            loop {
                let v = self.next_u64() & mask;
                if v <= rng {
                    break v;
                }
            }
        };
        Ok(low.wrapping_add(v as i64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference output of MT19937 (Matsumoto & Nishimura's mt19937ar.c) for `init_genrand(5489)`.
    #[test]
    fn first_outputs_of_the_reference_generator() {
        let mut r = RandomState::new(5489);
        let first: Vec<u32> = (0..3).map(|_| r.next_u32()).collect();
        assert_eq!(first, [3_499_211_612, 581_869_302, 3_890_346_734]);
        assert!(r.randint(3, 3).is_err());
    }
}
