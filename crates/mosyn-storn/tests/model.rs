//! The banded STORN on real embedded windows: the BandElbo contract (finite terms, KL >= 0, IWAE, generation and
//! prediction shapes, reproducible draws), the one-band sequence ELBO identity, and the gradient of the band ELBO
//! against finite differences (f64, tiny model).

use candle_core::{DType, Device, Result};
use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_data::embedded::embedded_windows;
use mosyn_elbo::conformance::{check_contract, check_gradient, check_one_band_sequence_elbo};
use mosyn_elbo::{BandBatch, BandElbo, ParamStore};
use mosyn_storn::{Storn, StornConfig};

/// `n` training windows of `frames` frames (every 37th), their first `dims` dimensions, banded.
fn batch(n: usize, frames: usize, dims: usize, bands: usize, dtype: DType) -> BandBatch {
    let w = embedded_windows(frames, frames, Split::Train).unwrap();
    let cut: Vec<_> = w
        .windows
        .iter()
        .step_by(37)
        .take(n)
        .map(|a| a.slice(ndarray::s![.., ..dims.min(w.dims)]).to_owned())
        .collect();
    let views: Vec<_> = cut.iter().map(|a| a.view()).collect();
    BandBatch::from_windows(&views, &BandSpec::with_bands(bands), w.fps, dtype, &Device::Cpu).unwrap()
}

fn tiny() -> StornConfig {
    StornConfig { hidden: 5, inference_hidden: 4, latent: 3, mlp_hidden: 4, ..StornConfig::default() }
}

#[test]
fn the_contract_holds_for_one_and_three_bands() -> Result<()> {
    for bands in [1usize, 3] {
        let b = batch(4, 12, usize::MAX, bands, DType::F32);
        let store = ParamStore::new(1);
        let model = Storn::new(
            &StornConfig::default(),
            &b.spec,
            b.dims(),
            store.var_builder(DType::F32, &Device::Cpu),
        )?;
        check_contract(&model, &b)?;
    }
    Ok(())
}

#[test]
fn one_band_sequence_elbo_is_the_band_elbo() -> Result<()> {
    let b = batch(3, 10, usize::MAX, 1, DType::F64);
    let model =
        Storn::new(&tiny(), &b.spec, b.dims(), ParamStore::new(2).var_builder(DType::F64, &Device::Cpu))?;
    check_one_band_sequence_elbo(&model, &b)
}

#[test]
fn band_elbo_gradient_matches_finite_differences() -> Result<()> {
    let b = batch(2, 8, 6, 2, DType::F64);
    let store = ParamStore::new(5);
    let model = Storn::new(&tiny(), &b.spec, b.dims(), store.var_builder(DType::F64, &Device::Cpu))?;
    let checked = check_gradient(&model, &store, &b, 1e-6)?;
    assert!(checked >= 30, "{checked} entries");
    Ok(())
}
