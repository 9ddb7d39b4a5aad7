//! Does generated motion move like the data? Mean frame-to-frame speed and per-band energy of sequences in model
//! space (normalised units), for comparing samples with test windows.

use mosyn_bands::BandSpec;
use ndarray::Array2;

/// Movement statistics of a set of sequences.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionStats {
    /// Sequences measured.
    pub sequences: usize,
    /// Mean |x_{t+1} - x_t| over frames and dimensions (normalised units per frame).
    pub speed: f64,
    /// Mean energy (mean square) of each band of the sequences' own decomposition.
    pub band_energy: Vec<f64>,
    /// Mean per-dimension variance over time within a sequence (does it move at all?).
    pub variance: f64,
    /// Frames per block of [`Self::band_energy_by_block`].
    #[serde(default)]
    pub block: usize,
    /// `[block][band]`: [`Self::band_energy`] of frames `b * block ..` only (each band's squares in those frames
    /// of the whole sequence's decomposition, per frame and dimension): how the energy moves with the time since
    /// the sequence began, such as a drift that grows or a start that is too still. Empty in files written
    /// before it.
    #[serde(default)]
    pub band_energy_by_block: Vec<Vec<f64>>,
}

/// The statistics of `seqs` (each frames x dims, at least 2 frames, all of one length), decomposed with `spec`,
/// the energies also by blocks of `block` frames (the last block may be shorter; `0` is read as 1).
pub fn motion_stats(
    seqs: &[Array2<f64>],
    spec: &BandSpec,
    block: usize,
) -> Result<MotionStats, mosyn_bands::BandError> {
    let block = block.max(1);
    let mut speed = 0.0;
    let mut var = 0.0;
    let mut energy = vec![0.0; spec.bands];
    let frames = seqs.first().map_or(0, |s| s.nrows());
    // Per block and band: the sum of squares, and how many values it holds.
    let mut by_block = vec![vec![(0.0, 0usize); spec.bands]; frames.div_ceil(block)];
    for s in seqs {
        let (t, d) = s.dim();
        let mut sp = 0.0;
        for i in 1..t {
            for j in 0..d {
                sp += (s[[i, j]] - s[[i - 1, j]]).abs();
            }
        }
        speed += sp / ((t.max(2) - 1) * d) as f64;
        let mean = s.mean_axis(ndarray::Axis(0)).expect("frames");
        var += s
            .rows()
            .into_iter()
            .map(|r| r.iter().zip(&mean).map(|(x, m)| (x - m).powi(2)).sum::<f64>())
            .sum::<f64>()
            / (t * d) as f64;
        let bands = spec.decompose(s.view())?;
        for (e, b) in energy.iter_mut().zip(bands.energy()) {
            *e += b;
        }
        for i in 0..t.min(frames) {
            for (j, cell) in by_block[i / block].iter_mut().enumerate() {
                cell.0 += bands.band(j).row(i).iter().map(|v| v * v).sum::<f64>();
                cell.1 += d;
            }
        }
    }
    let n = seqs.len().max(1) as f64;
    Ok(MotionStats {
        sequences: seqs.len(),
        speed: speed / n,
        band_energy: energy.iter().map(|e| e / n).collect(),
        variance: var / n,
        block,
        band_energy_by_block: by_block
            .into_iter()
            .map(|b| b.into_iter().map(|(e, c)| e / c.max(1) as f64).collect())
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` sequences of `t` frames and 3 dimensions whose amplitude grows linearly with time.
    fn growing(n: usize, t: usize) -> Vec<Array2<f64>> {
        (0..n)
            .map(|s| {
                Array2::from_shape_fn((t, 3), |(i, j)| {
                    (i as f64 / t as f64) * (0.2 * i as f64 + s as f64 + j as f64).sin()
                })
            })
            .collect()
    }

    #[test]
    fn blocks_average_to_the_whole_and_show_growth() {
        let spec = BandSpec::with_bands(3);
        let seqs = growing(4, 70);
        let m = motion_stats(&seqs, &spec, 32).unwrap();
        assert_eq!((m.block, m.band_energy_by_block.len()), (32, 3));
        // Weighted by the frames in each block (32, 32, 6), the blocks give back the whole sequences' energy.
        for band in 0..3 {
            let whole: f64 =
                m.band_energy_by_block.iter().zip([32.0, 32.0, 6.0]).map(|(b, w)| b[band] * w).sum::<f64>()
                    / 70.0;
            let e = m.band_energy[band];
            assert!((whole - e).abs() <= 1e-12 * e.abs(), "band {band}: {whole} against {e}");
        }
        // The amplitude grows: each block of the base band holds more energy than the one before.
        let base: Vec<f64> = m.band_energy_by_block.iter().map(|b| b[0]).collect();
        assert!(base[0] < base[1] && base[1] < base[2], "{base:?}");
        assert!(base[2] > 4.0 * base[0], "{base:?}");
        // A block of 0 frames is read as 1: one block per frame.
        assert_eq!(motion_stats(&seqs, &spec, 0).unwrap().band_energy_by_block.len(), 70);
    }
}
