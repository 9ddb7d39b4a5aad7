//! The `BandElbo` contract for every model on real embedded CMU windows (`mosyn_elbo::conformance`): finite
//! terms with KL >= 0, IWAE, generation and prediction shapes, reproducible draws, the recurrent models' ancestral
//! draws consistent with their means; the one-band identity of the
//! sequence ELBO; and the gradient of the whole band ELBO against finite differences (f64, tiny models).

use candle_core::{DType, Device, Result};
use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_data::embedded::embedded_windows;
use mosyn_elbo::conformance::{check_contract, check_gradient, check_one_band_sequence_elbo};
use mosyn_elbo::{BandBatch, BandElbo, ParamStore};
use mosyn_latent_ode::{LatentOde, LatentOdeConfig, OdeMethod};
use mosyn_nn::recurrent::VARIANCE_CAP;
use mosyn_storn::{Storn, StornConfig};
use mosyn_vrnn::{Vrnn, VrnnConfig};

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

fn model<M: BandElbo>(cfg: &M::Config, b: &BandBatch, seed: u64, dtype: DType) -> Result<(M, ParamStore)> {
    let store = ParamStore::new(seed);
    let m = M::new(cfg, &b.spec, b.dims(), store.var_builder(dtype, &Device::Cpu))?;
    Ok((m, store))
}

/// The three checks: the default configuration's contract for 1 and 3 bands; for `tiny` in f64, the one-band
/// identity and the gradient of the band ELBO (at least `min_checked` parameter entries).
fn conforms<M: BandElbo>(tiny: &M::Config, min_checked: usize) -> Result<()> {
    for bands in [1usize, 3] {
        let b = batch(4, 12, usize::MAX, bands, DType::F32);
        let (m, _) = model::<M>(&M::Config::default(), &b, 1, DType::F32)?;
        check_contract(&m, &b)?;
    }
    let b = batch(3, 10, usize::MAX, 1, DType::F64);
    check_one_band_sequence_elbo(&model::<M>(tiny, &b, 2, DType::F64)?.0, &b)?;
    let b = batch(2, 8, 6, 2, DType::F64);
    let (m, store) = model::<M>(tiny, &b, 5, DType::F64)?;
    let checked = check_gradient(&m, &store, &b, 1e-6)?;
    assert!(checked >= min_checked, "{}: {checked} entries", M::NAME);
    Ok(())
}

/// An autoregressive carry (scored by the graph, fitted to the windows): the contract for 3 bands, with and
/// without a level, and the gradient after the fit, which reaches neither the fitted coefficients (the
/// innovations' too, where there are some) nor the level's bound.
fn lagged_conforms<M: BandElbo>(cfg: &M::Config) -> Result<()> {
    let b = batch(4, 12, usize::MAX, 3, DType::F64);
    let (m, store) = model::<M>(cfg, &b, 1, DType::F64)?;
    m.fit_to_windows(&b, &store)?;
    check_contract(&m, &b)?;
    let b = batch(2, 8, 6, 2, DType::F64);
    let (m, store) = model::<M>(cfg, &b, 5, DType::F64)?;
    m.fit_to_windows(&b, &store)?;
    let lags = store.get("decoder.autoregression").expect("an autoregression");
    assert_eq!(lags.dims(), [2, 3, 6], "{}", M::NAME);
    assert!(lags.as_tensor().abs()?.max_all()?.to_scalar::<f64>()? > 0.0, "{}: not fitted", M::NAME);
    if let Some(inner) = store.get("decoder.innovation_autoregression") {
        assert_eq!(inner.dims(), [2, 2, 6], "{}", M::NAME);
        let fitted = inner.as_tensor().get(0)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(fitted > 0.0, "{}: the innovations not fitted", M::NAME);
    }
    let checked = check_gradient(&m, &store, &b, 1e-6)?;
    assert!(checked >= 30, "{}: {checked} entries", M::NAME);
    Ok(())
}

/// A noise correlation fitted after training (`noise_correlation`): the fit sets the factor, the contract holds
/// with it (the draws consistent with their means), the one-band sequence ELBO (a full Gaussian per frame)
/// equals the band ELBO (the diagonal one and the correlation's change), and the gradient of the band ELBO is
/// right with it and reaches neither it nor the autoregression.
fn correlated_conforms<M: BandElbo>(cfg: &M::Config) -> Result<()> {
    for bands in [1usize, 3] {
        let b = batch(4, 12, usize::MAX, bands, DType::F64);
        let (m, store) = model::<M>(cfg, &b, 1, DType::F64)?;
        m.fit_to_windows(&b, &store)?;
        assert!(m.fit_after_training(&b, Some(&b), &store)?.is_some(), "{}: nothing fitted", M::NAME);
        let factor = store.get("decoder.noise_correlation").expect("the factor").as_tensor().clone();
        assert_eq!(factor.dims(), [b.dims(), b.dims()], "{}", M::NAME);
        let below = factor.get(1)?.get(0)?.to_scalar::<f64>()?;
        assert!(below != 0.0 && factor.get(0)?.get(1)?.to_scalar::<f64>()? == 0.0, "{}: {factor}", M::NAME);
        check_contract(&m, &b)?;
        if bands == 1 {
            check_one_band_sequence_elbo(&m, &b)?;
        }
    }
    let b = batch(2, 8, 6, 2, DType::F64);
    let (m, store) = model::<M>(cfg, &b, 5, DType::F64)?;
    m.fit_to_windows(&b, &store)?;
    assert_eq!(m.fit_after_training(&b, None, &store)?, Some(0.0), "no held-out windows: not shrunk");
    assert!(M::fitted(&m).contains(&"decoder.noise_correlation"));
    let checked = check_gradient(&m, &store, &b, 1e-6)?;
    assert!(checked >= 30, "{}: {checked} entries", M::NAME);
    Ok(())
}

/// A variance cap fitted after training (`variance_cap`, on in the presets): the fit sets every band's and
/// dimension's cap to a positive value, the contract holds with it, the draws' variances (generation and
/// prediction) never exceed it, and no gradient reaches it.
fn capped_conforms<M: BandElbo>(cfg: &M::Config) -> Result<()> {
    let b = batch(4, 12, usize::MAX, 3, DType::F64);
    let (m, store) = model::<M>(cfg, &b, 1, DType::F64)?;
    m.fit_to_windows(&b, &store)?;
    assert!(M::fitted(&m).contains(&VARIANCE_CAP), "{}", M::NAME);
    let zeros = store.get(VARIANCE_CAP).expect("the cap").as_tensor().clone();
    assert_eq!(zeros.dims(), [3, 1, b.dims()], "{}", M::NAME);
    assert_eq!(zeros.abs()?.max_all()?.to_scalar::<f64>()?, 0.0, "zeros until fitted");
    m.fit_after_training(&b, Some(&b), &store)?;
    let cap = store.get(VARIANCE_CAP).expect("the cap").as_tensor().clone();
    assert!(cap.min_all()?.to_scalar::<f64>()? > 0.0, "{}: not fitted: {cap}", M::NAME);
    check_contract(&m, &b)?;
    let limit = cap.unsqueeze(0)?; // (1, K, 1, D) against (N, K, F, D)
    let mut ctx = mosyn_elbo::ElboCtx::eval(3);
    for g in [m.generate(3, 20, b.fps, &mut ctx)?, m.predict(&b, 6, 2, &mut ctx)?] {
        let over = g.var.broadcast_sub(&limit)?.max_all()?.to_scalar::<f64>()?;
        assert!(over <= 0.0, "{}: a draw's variance {over} over its cap", M::NAME);
    }
    let b = batch(2, 8, 6, 2, DType::F64);
    let (m, store) = model::<M>(cfg, &b, 5, DType::F64)?;
    m.fit_to_windows(&b, &store)?;
    m.fit_after_training(&b, None, &store)?;
    let checked = check_gradient(&m, &store, &b, 1e-6)?;
    assert!(checked >= 30, "{}: {checked} entries", M::NAME);
    Ok(())
}

/// Whether the default model's generation returns its ancestral draws (checked by `check_contract` when it does).
fn has_draws<M: BandElbo>() -> Result<bool> {
    let b = batch(2, 6, usize::MAX, 3, DType::F32);
    let (m, _) = model::<M>(&M::Config::default(), &b, 1, DType::F32)?;
    Ok(m.generate(2, 5, b.fps, &mut mosyn_elbo::ElboCtx::eval(1))?.draws.is_some())
}

fn tiny_latent_ode(learned_prior: bool) -> LatentOdeConfig {
    LatentOdeConfig {
        latent: 3,
        encoder_hidden: 5,
        ode_hidden: 6,
        ode_layers: 1,
        decoder_hidden: 4,
        method: OdeMethod::Rk4,
        step: 0.05,
        learned_prior,
        ..LatentOdeConfig::default()
    }
}

/// Both priors: N(0, I), and the learned one (whose parameters are checked too); the free field beside the
/// Hamiltonian default; gradients by the adjoint method (from `backward()` alone); the solver reports its work.
#[test]
fn the_latent_ode_conforms() -> Result<()> {
    conforms::<LatentOde>(&tiny_latent_ode(false), 30)?;
    conforms::<LatentOde>(&tiny_latent_ode(true), 36)?;
    let free = LatentOdeConfig { hamiltonian: false, ode_layers: 2, ..tiny_latent_ode(false) };
    conforms::<LatentOde>(&free, 30)?;
    let adjoint = LatentOdeConfig {
        adjoint: true,
        method: OdeMethod::Dopri5,
        rtol: 1e-10,
        atol: 1e-12,
        ..tiny_latent_ode(false)
    };
    conforms::<LatentOde>(&adjoint, 30)?;
    let b = batch(2, 8, usize::MAX, 3, DType::F32);
    let (m, _) = model::<LatentOde>(&LatentOdeConfig::default(), &b, 1, DType::F32)?;
    m.elbo(&b, &mut mosyn_elbo::ElboCtx::eval(1))?;
    assert!(m.last_nfe() > 0);
    assert!(
        !has_draws::<LatentOde>()?,
        "the latent ODE's frames are independent given z0: no draws fed back"
    );
    Ok(())
}

/// With the fitted autoregression and its bounded level (the default), with an innovations factor on it, with
/// the residual decoder's learned carry (the fused op), with a fixed carry, without either, and with the
/// autoregression alone or with the earlier level form.
#[test]
fn the_vrnn_conforms() -> Result<()> {
    let tiny = VrnnConfig { hidden: 5, latent: 3, features: 4, mlp_hidden: 4, ..VrnnConfig::default() };
    assert!(tiny.residual && tiny.carry && tiny.autoregression > 0 && tiny.level_bound > 0.0);
    assert!(has_draws::<Vrnn>()?);
    conforms::<Vrnn>(&tiny, 30)?;
    lagged_conforms::<Vrnn>(&VrnnConfig { autoregression: 3, ..tiny.clone() })?;
    lagged_conforms::<Vrnn>(&VrnnConfig { autoregression: 3, innovation_lags: 2, ..tiny.clone() })?;
    correlated_conforms::<Vrnn>(&VrnnConfig { autoregression: 3, noise_correlation: true, ..tiny.clone() })?;
    capped_conforms::<Vrnn>(&VrnnConfig { autoregression: 3, innovation_lags: 2, ..tiny.clone() })?;
    let carried = VrnnConfig { autoregression: 0, level_bound: 0.0, ..tiny };
    conforms::<Vrnn>(&carried, 30)?;
    conforms::<Vrnn>(&VrnnConfig { carry: false, ..carried.clone() }, 30)?;
    lagged_conforms::<Vrnn>(&VrnnConfig { autoregression: 3, ..carried.clone() })?;
    lagged_conforms::<Vrnn>(&VrnnConfig { autoregression: 3, level: 3.0, ..carried.clone() })?;
    conforms::<Vrnn>(&VrnnConfig { residual: false, ..carried }, 30)
}

/// As the VRNN: the default, with innovations, the learned carry (the fused op), a fixed carry, neither, and the
/// autoregression alone or with the earlier level form.
#[test]
fn the_storn_conforms() -> Result<()> {
    let tiny =
        StornConfig { hidden: 5, inference_hidden: 4, latent: 3, mlp_hidden: 4, ..StornConfig::default() };
    assert!(tiny.residual && tiny.carry && tiny.autoregression > 0 && tiny.level_bound > 0.0);
    assert!(has_draws::<Storn>()?);
    conforms::<Storn>(&tiny, 30)?;
    lagged_conforms::<Storn>(&StornConfig { autoregression: 3, ..tiny.clone() })?;
    lagged_conforms::<Storn>(&StornConfig { autoregression: 3, innovation_lags: 2, ..tiny.clone() })?;
    correlated_conforms::<Storn>(&StornConfig {
        autoregression: 3,
        noise_correlation: true,
        ..tiny.clone()
    })?;
    capped_conforms::<Storn>(&StornConfig { autoregression: 3, innovation_lags: 2, ..tiny.clone() })?;
    let carried = StornConfig { autoregression: 0, level_bound: 0.0, ..tiny };
    conforms::<Storn>(&carried, 30)?;
    conforms::<Storn>(&StornConfig { carry: false, ..carried.clone() }, 30)?;
    lagged_conforms::<Storn>(&StornConfig { autoregression: 3, ..carried.clone() })?;
    lagged_conforms::<Storn>(&StornConfig { autoregression: 3, level: 3.0, ..carried.clone() })?;
    conforms::<Storn>(&StornConfig { residual: false, ..carried }, 30)
}

/// The innovations factor is the base band's smoothing's: a one-band model has none, whatever its config says;
/// a banded one has it.
#[test]
fn innovations_come_with_bands_only() -> Result<()> {
    fn check<M: BandElbo>(cfg: &M::Config) -> Result<()> {
        for (bands, has) in [(1usize, false), (3, true)] {
            let b = batch(2, 8, usize::MAX, bands, DType::F64);
            let (_, store) = model::<M>(cfg, &b, 1, DType::F64)?;
            let found = store.get("decoder.innovation_autoregression").is_some();
            assert_eq!(found, has, "{} with {bands} bands", M::NAME);
        }
        Ok(())
    }
    check::<Vrnn>(&VrnnConfig::default())?;
    check::<Storn>(&StornConfig { innovation_lags: 2, ..StornConfig::default() })
}

/// A run folder written before the residual decoder (or its learned carry) existed has no `residual` (`carry`)
/// field: it must load as the model it was trained as (off), while every preset has both on.
#[test]
fn configs_without_the_residual_field_read_as_off() {
    let v: VrnnConfig = serde_json::from_str(r#"{"hidden": 8}"#).unwrap();
    let s: StornConfig = serde_json::from_str(r#"{"hidden": 8}"#).unwrap();
    assert!(!v.residual && !s.residual && !v.carry && !s.carry);
    for name in ["small", "dvae", "large"] {
        let (v, s) = (VrnnConfig::preset(name).unwrap(), StornConfig::preset(name).unwrap());
        assert!(v.residual && s.residual && v.carry && s.carry, "{name}");
    }
}
