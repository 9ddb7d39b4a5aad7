//! The banded latent ODE on real windows: the BandElbo contract (finite terms, KL >= 0, IWAE, shapes, reproducible
//! draws), the sequence ELBO equals the band ELBO for one band, and the gradient of the whole band ELBO against finite differences (f64, tiny model).

use candle_core::{DType, Device, Result};
use mosyn_bands::BandSpec;
use mosyn_data::{Dataset, DatasetConfig, Split, load_collection};
use mosyn_elbo::conformance::{check_contract, check_gradient, check_one_band_sequence_elbo};
use mosyn_elbo::{BandBatch, BandElbo, ParamStore};
use mosyn_latent_ode::{LatentOde, LatentOdeConfig, OdeMethod};

fn windows(n: usize, frames: usize) -> (Vec<ndarray::Array2<f64>>, f64, usize) {
    let dir = mosyn_data::paths::embedded_cmu().unwrap();
    let cfg = DatasetConfig { downsample: 2, window: frames, stride: frames, ..DatasetConfig::default() };
    let d = Dataset::build(load_collection(&dir).unwrap(), cfg).unwrap();
    let w: Vec<_> = d
        .windows(Split::Train)
        .into_iter()
        .step_by(37)
        .take(n)
        .map(|r| d.window(Split::Train, r).to_owned())
        .collect();
    (w, d.train[0].fps, d.space.dims())
}

fn tiny() -> LatentOdeConfig {
    LatentOdeConfig {
        latent: 3,
        encoder_hidden: 5,
        ode_hidden: 6,
        ode_layers: 1,
        decoder_hidden: 4,
        method: OdeMethod::Rk4,
        step: 0.05,
        ..LatentOdeConfig::default()
    }
}

#[test]
fn the_contract_holds_for_one_and_three_bands() -> Result<()> {
    let (w, fps, dims) = windows(4, 12);
    let views: Vec<_> = w.iter().map(|a| a.view()).collect();
    for bands in [1usize, 3] {
        let spec = BandSpec::with_bands(bands);
        let batch = BandBatch::from_windows(&views, &spec, fps, DType::F32, &Device::Cpu)?;
        let store = ParamStore::new(1);
        let cfg = LatentOdeConfig::default();
        let model = LatentOde::new(&cfg, &spec, dims, store.var_builder(DType::F32, &Device::Cpu))?;
        check_contract(&model, &batch)?;
        assert!(model.last_nfe() > 0);
    }
    Ok(())
}

#[test]
fn one_band_sequence_elbo_is_the_band_elbo() -> Result<()> {
    let (w, fps, dims) = windows(3, 10);
    let views: Vec<_> = w.iter().map(|a| a.view()).collect();
    let spec = BandSpec::with_bands(1);
    let batch = BandBatch::from_windows(&views, &spec, fps, DType::F64, &Device::Cpu)?;
    let model =
        LatentOde::new(&tiny(), &spec, dims, ParamStore::new(2).var_builder(DType::F64, &Device::Cpu))?;
    check_one_band_sequence_elbo(&model, &batch)
}

/// Both priors: N(0, I), and the learned one (its parameters are checked too).
#[test]
fn band_elbo_gradient_matches_finite_differences() -> Result<()> {
    let (w, fps, dims) = windows(2, 8);
    let w: Vec<_> = w.iter().map(|a| a.slice(ndarray::s![.., ..6]).to_owned()).collect();
    let views: Vec<_> = w.iter().map(|a| a.view()).collect();
    let spec = BandSpec::with_bands(2);
    let batch = BandBatch::from_windows(&views, &spec, fps, DType::F64, &Device::Cpu)?;
    for learned_prior in [false, true] {
        let store = ParamStore::new(5);
        let cfg = LatentOdeConfig { learned_prior, ..tiny() };
        let model = LatentOde::new(&cfg, &spec, dims.min(6), store.var_builder(DType::F64, &Device::Cpu))?;
        let checked = check_gradient(&model, &store, &batch, 1e-6)?;
        assert!(checked >= 30 + 6 * usize::from(learned_prior), "{checked} entries");
    }
    Ok(())
}
