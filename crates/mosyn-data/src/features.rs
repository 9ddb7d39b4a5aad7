//! The model's feature space: which representation columns are modelled (those not constant on the training
//! takes), and their per-dimension mean and standard deviation, fitted on training takes only.

use ndarray::{Array2, ArrayView2};

use crate::error::{Error, Result};
use crate::repr::Representation;

/// A fitted map between representation columns and model dimensions.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureSpace {
    /// The representation the columns are in.
    pub representation: Representation,
    /// Names of all representation columns.
    pub names: Vec<String>,
    /// Indices of the columns that are modelled (not constant on the training takes), ascending.
    pub kept: Vec<usize>,
    /// The value of every column on the first training frame; dropped columns are put back with it.
    pub fill: Vec<f64>,
    /// Mean of each kept column over the training frames.
    pub mean: Vec<f64>,
    /// Standard deviation of each kept column (1 when not normalising).
    pub std: Vec<f64>,
}

impl FeatureSpace {
    /// Fits on training takes in representation columns (each frames x columns). A column is constant when its
    /// range over all training frames is at most `tol`; `normalize` false keeps mean 0 and std 1.
    pub fn fit(
        representation: Representation,
        names: Vec<String>,
        train: &[ArrayView2<'_, f64>],
        tol: f64,
        normalize: bool,
    ) -> Result<FeatureSpace> {
        let width = names.len();
        let frames: usize = train.iter().map(|t| t.nrows()).sum();
        if frames == 0 {
            return Err(Error::usage("no training frames to fit the feature space on"));
        }
        if let Some(t) = train.iter().find(|t| t.ncols() != width) {
            return Err(Error::usage(format!("a training take has {} columns, expected {width}", t.ncols())));
        }
        let first = train.iter().find(|t| t.nrows() > 0).expect("frames > 0");
        let fill: Vec<f64> = first.row(0).to_vec();
        let mut lo = fill.clone();
        let mut hi = fill.clone();
        let mut sum = vec![0.0; width];
        for t in train {
            for row in t.rows() {
                for (c, &v) in row.iter().enumerate() {
                    lo[c] = lo[c].min(v);
                    hi[c] = hi[c].max(v);
                    sum[c] += v;
                }
            }
        }
        let kept: Vec<usize> = (0..width).filter(|&c| hi[c] - lo[c] > tol).collect();
        if kept.is_empty() {
            return Err(Error::usage("every column is constant on the training takes: nothing to model"));
        }
        let n = frames as f64;
        let (mean, std) = if normalize {
            let mean: Vec<f64> = kept.iter().map(|&c| sum[c] / n).collect();
            let mut ss = vec![0.0; kept.len()];
            for t in train {
                for row in t.rows() {
                    for (k, &c) in kept.iter().enumerate() {
                        ss[k] += (row[c] - mean[k]).powi(2);
                    }
                }
            }
            // Floor: a column that barely moves must not be blown up to unit variance.
            let std = ss.iter().map(|s| (s / n).sqrt().max(1e-6)).collect();
            (mean, std)
        } else {
            (vec![0.0; kept.len()], vec![1.0; kept.len()])
        };
        Ok(FeatureSpace { representation, names, kept, fill, mean, std })
    }

    /// Number of modelled dimensions.
    pub fn dims(&self) -> usize {
        self.kept.len()
    }

    /// Names of the modelled dimensions.
    pub fn kept_names(&self) -> Vec<String> {
        self.kept.iter().map(|&c| self.names[c].clone()).collect()
    }

    /// Representation columns (frames x all columns) -> model dimensions (frames x `dims()`), normalised.
    pub fn to_model(&self, x: ArrayView2<'_, f64>) -> Result<Array2<f64>> {
        if x.ncols() != self.names.len() {
            return Err(Error::usage(format!(
                "{} columns, the feature space has {}",
                x.ncols(),
                self.names.len()
            )));
        }
        Ok(Array2::from_shape_fn((x.nrows(), self.kept.len()), |(f, k)| {
            (x[[f, self.kept[k]]] - self.mean[k]) / self.std[k]
        }))
    }

    /// Model dimensions (frames x `dims()`) -> representation columns, with dropped columns put back.
    pub fn from_model(&self, z: ArrayView2<'_, f64>) -> Result<Array2<f64>> {
        if z.ncols() != self.kept.len() {
            return Err(Error::usage(format!(
                "{} model dimensions, the feature space has {}",
                z.ncols(),
                self.kept.len()
            )));
        }
        let mut out = Array2::from_shape_fn((z.nrows(), self.names.len()), |(_, c)| self.fill[c]);
        for (k, &c) in self.kept.iter().enumerate() {
            for f in 0..z.nrows() {
                out[[f, c]] = z[[f, k]] * self.std[k] + self.mean[k];
            }
        }
        Ok(out)
    }
}
