//! The banded latent ODE on real windows: shapes, KL >= 0, finite ELBOs, the sequence ELBO equals the band ELBO for
//! one band, and the gradient of the whole band ELBO against finite differences (f64, tiny model).

use candle_core::{DType, Device, Result};
use mosyn_bands::BandSpec;
use mosyn_data::{Dataset, DatasetConfig, Split, load_collection};
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, ParamStore, iwae_bound};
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
fn terms_are_finite_and_shaped() -> Result<()> {
    let (w, fps, dims) = windows(4, 12);
    let views: Vec<_> = w.iter().map(|a| a.view()).collect();
    for bands in [1usize, 3] {
        let spec = BandSpec::with_bands(bands);
        let batch = BandBatch::from_windows(&views, &spec, fps, DType::F32, &Device::Cpu)?;
        let store = ParamStore::new(1);
        let model = LatentOde::new(
            &LatentOdeConfig::default(),
            &spec,
            dims,
            store.var_builder(DType::F32, &Device::Cpu),
        )?;
        let mut ctx = ElboCtx::eval(3);
        let e = model.elbo(&batch, &mut ctx)?.values()?;
        assert_eq!((e.recon.len(), e.kl.len()), (bands, bands));
        assert!(e.kl.iter().all(|k| *k >= 0.0) && e.elbo.is_finite(), "{e:?}");
        let s = model.sequence_elbo(&batch, &mut ctx)?.values()?;
        assert!(s.elbo.is_finite() && s.recon.len() == 1);
        let iw = iwae_bound(&model, &batch, 4, &mut ctx)?;
        assert!(iw.is_finite());
        let g = model.generate(2, 30, fps, &mut ctx)?;
        assert_eq!(g.mean.dims(), &[2, bands, 30, dims]);
        let p = model.predict(&batch, 7, 3, &mut ctx)?;
        assert_eq!(p.mean.dims(), &[4 * 3, bands, 7, dims]);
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
    let a = model.elbo(&batch, &mut ElboCtx::eval(9))?.values()?;
    let b = model.sequence_elbo(&batch, &mut ElboCtx::eval(9))?.values()?;
    assert!((a.elbo - b.elbo).abs() < 1e-9 * a.elbo.abs(), "{} vs {}", a.elbo, b.elbo);
    Ok(())
}

#[test]
fn band_elbo_gradient_matches_finite_differences() -> Result<()> {
    let (w, fps, dims) = windows(2, 8);
    let w: Vec<_> = w.iter().map(|a| a.slice(ndarray::s![.., ..6]).to_owned()).collect();
    let views: Vec<_> = w.iter().map(|a| a.view()).collect();
    let spec = BandSpec::with_bands(2);
    let batch = BandBatch::from_windows(&views, &spec, fps, DType::F64, &Device::Cpu)?;
    let store = ParamStore::new(5);
    let model = LatentOde::new(&tiny(), &spec, dims.min(6), store.var_builder(DType::F64, &Device::Cpu))?;
    let ctx0 = ElboCtx::eval(11);
    let loss = |m: &LatentOde| -> f64 {
        m.elbo(&batch, &mut ctx0.clone()).unwrap().loss(1.0).unwrap().to_scalar::<f64>().unwrap()
    };
    let grads = model.elbo(&batch, &mut ctx0.clone())?.loss(1.0)?.backward()?;
    let mut checked = 0;
    for (name, var) in store.vars() {
        let g = grads.get(var.as_tensor()).map(|g| g.flatten_all().unwrap().to_vec1::<f64>().unwrap());
        let base: Vec<f64> = var.as_tensor().flatten_all()?.to_vec1()?;
        for i in [0, base.len() / 2, base.len() - 1] {
            let at = |d: f64| -> f64 {
                let mut v = base.clone();
                v[i] += d;
                var.set(&candle_core::Tensor::from_vec(v, var.as_tensor().shape(), &Device::Cpu).unwrap())
                    .unwrap();
                let l = loss(&model);
                var.set(
                    &candle_core::Tensor::from_vec(base.clone(), var.as_tensor().shape(), &Device::Cpu)
                        .unwrap(),
                )
                .unwrap();
                l
            };
            let h = 1e-5;
            let fd = (at(h) - at(-h)) / (2.0 * h);
            let an = g.as_ref().map_or(0.0, |g| g[i]);
            assert!((fd - an).abs() <= 1e-6 * (1.0 + fd.abs()), "{name}[{i}]: analytic {an} vs numeric {fd}");
            checked += 1;
        }
    }
    assert!(checked >= 30);
    Ok(())
}
