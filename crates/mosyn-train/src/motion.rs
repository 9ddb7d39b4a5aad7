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
}

/// The statistics of `seqs` (each frames x dims, at least 2 frames), decomposed with `spec`.
pub fn motion_stats(seqs: &[Array2<f64>], spec: &BandSpec) -> Result<MotionStats, mosyn_bands::BandError> {
    let mut speed = 0.0;
    let mut var = 0.0;
    let mut energy = vec![0.0; spec.bands];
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
        for (e, b) in energy.iter_mut().zip(spec.decompose(s.view())?.energy()) {
            *e += b;
        }
    }
    let n = seqs.len().max(1) as f64;
    Ok(MotionStats {
        sequences: seqs.len(),
        speed: speed / n,
        band_energy: energy.iter().map(|e| e / n).collect(),
        variance: var / n,
    })
}
