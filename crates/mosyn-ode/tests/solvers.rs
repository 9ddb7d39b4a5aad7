//! The solvers on problems with known solutions: accuracy, convergence order, tolerance scaling, backward
//! integration, batched and higher-rank states, dtypes, and the error variants.

use candle_core::{DType, Device, Result, Tensor};
use mosyn_ode::problems::{CosScalar, DampedRotation, ExpDecay, Mlp};
use mosyn_ode::{Method, OdeError, OdeFunc, SolveOptions, odeint};

fn max_abs(a: &Tensor, b: &Tensor) -> f64 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_scalar::<f64>()
        .unwrap()
}

fn rotation_problem() -> (DampedRotation, Tensor) {
    let y0 = Tensor::new(&[[1.0f64, 0.0], [0.3, -0.7], [-2.0, 0.5]], &Device::Cpu).unwrap();
    (DampedRotation { alpha: 0.1, omega: 2.0 }, y0)
}

#[test]
fn dopri5_matches_closed_forms() -> Result<()> {
    let ts = [0.0, 0.3, 1.0, 2.5, 5.0];
    let opts = SolveOptions::dopri5(1e-10, 1e-12);
    let (rot, y0) = rotation_problem();
    let sol = odeint(&rot, &y0, &ts, &opts)?;
    assert_eq!(sol.ys.dims(), &[5, 3, 2]);
    assert_eq!(max_abs(&sol.ys.get(0)?, &y0), 0.0, "ys[0] == y0");
    for (i, &t) in ts.iter().enumerate() {
        assert!(max_abs(&sol.ys.get(i)?, &rot.exact(&y0, 0.0, t)?) < 1e-9, "rotation at t = {t}");
    }
    let decay = ExpDecay { rates: Tensor::new(&[0.5f64, 1.0, 3.0], &Device::Cpu)? };
    let y0 = Tensor::new(&[[1.0f64, 2.0, -1.0], [0.5, 0.5, 0.5]], &Device::Cpu)?;
    let sol = odeint(&decay, &y0, &ts, &opts)?;
    for (i, &t) in ts.iter().enumerate() {
        assert!(max_abs(&sol.ys.get(i)?, &decay.exact(&y0, 0.0, t)?) < 1e-9, "decay at t = {t}");
    }
    let y0 = Tensor::new(&[1.0f64, -0.5, 2.0], &Device::Cpu)?;
    let sol = odeint(&CosScalar, &y0, &ts, &opts)?;
    for (i, &t) in ts.iter().enumerate() {
        assert!(max_abs(&sol.ys.get(i)?, &CosScalar.exact(&y0, 0.0, t)?) < 1e-9, "cos at t = {t}");
    }
    assert!(sol.stats.nfe > 0 && sol.stats.accepted > 0);
    assert_eq!(sol.stats.nfe, 2 + 6 * (sol.stats.accepted + sol.stats.rejected));
    Ok(())
}

#[test]
fn integrating_backwards_in_time() -> Result<()> {
    let y_end = Tensor::new(&[1.5f64, -0.2], &Device::Cpu)?;
    let ts = [4.0, 2.0, 0.5, -1.0];
    for method in [Method::Dopri5, Method::Rk4] {
        let opts = SolveOptions {
            method,
            rtol: 1e-10,
            atol: 1e-12,
            step_size: Some(1e-3).filter(|_| method != Method::Dopri5),
            ..SolveOptions::default()
        };
        let sol = odeint(&CosScalar, &y_end, &ts, &opts)?;
        for (i, &t) in ts.iter().enumerate() {
            assert!(max_abs(&sol.ys.get(i)?, &CosScalar.exact(&y_end, 4.0, t)?) < 1e-8, "{method:?} t = {t}");
        }
    }
    // Forward then back returns to the start.
    let (rot, y0) = rotation_problem();
    let there = odeint(&rot, &y0, &[0.0, 3.0], &SolveOptions::dopri5(1e-11, 1e-13))?.ys.get(1)?;
    let back = odeint(&rot, &there, &[3.0, 0.0], &SolveOptions::dopri5(1e-11, 1e-13))?.ys.get(1)?;
    assert!(max_abs(&back, &y0) < 1e-9);
    Ok(())
}

/// Error at t = 1 of a fixed-step method with step `h` on the rotation problem.
fn fixed_error(method: Method, h: f64) -> f64 {
    let (rot, y0) = rotation_problem();
    let sol = odeint(&rot, &y0, &[0.0, 1.0], &SolveOptions::fixed(method, h)).unwrap();
    max_abs(&sol.ys.get(1).unwrap(), &rot.exact(&y0, 0.0, 1.0).unwrap())
}

#[test]
fn fixed_step_methods_converge_with_their_order() {
    for (method, p) in [(Method::Euler, 1.0), (Method::Midpoint, 2.0), (Method::Rk4, 4.0)] {
        let hs = [0.02, 0.01, 0.005];
        let errs: Vec<f64> = hs.iter().map(|&h| fixed_error(method, h)).collect();
        for w in errs.windows(2) {
            let observed = (w[0] / w[1]).log2();
            assert!(
                (observed - p).abs() < 0.15,
                "{method:?}: halving h divides the error by 2^{observed:.3}, expected 2^{p}"
            );
        }
    }
}

#[test]
fn fixed_steps_without_step_size_go_from_output_to_output() -> Result<()> {
    let (rot, y0) = rotation_problem();
    let ts: Vec<f64> = (0..=100).map(|i| i as f64 * 0.01).collect();
    let grid = odeint(&rot, &y0, &ts, &SolveOptions::method(Method::Rk4))?;
    assert_eq!(grid.stats.nfe, 4 * 100);
    assert_eq!(grid.stats.accepted, 100);
    let fine = odeint(&rot, &y0, &[0.0, 1.0], &SolveOptions::fixed(Method::Rk4, 0.01))?;
    assert!(max_abs(&grid.ys.get(100)?, &fine.ys.get(1)?) < 1e-12);
    // With a step size, outputs between grid points are linear interpolations.
    let coarse = odeint(&rot, &y0, &[0.0, 0.25, 0.5], &SolveOptions::fixed(Method::Euler, 0.5))?;
    let mid = (coarse.ys.get(0)? + coarse.ys.get(2)?)?.affine(0.5, 0.0)?;
    assert!(max_abs(&coarse.ys.get(1)?, &mid) < 1e-15);
    Ok(())
}

#[test]
fn dopri5_error_follows_the_tolerance() -> Result<()> {
    let (rot, y0) = rotation_problem();
    let exact = rot.exact(&y0, 0.0, 10.0)?;
    let mut last = f64::INFINITY;
    let mut nfe = 0;
    for tol in [1e-4, 1e-6, 1e-8, 1e-10] {
        let sol = odeint(&rot, &y0, &[0.0, 10.0], &SolveOptions::dopri5(tol, tol))?;
        let err = max_abs(&sol.ys.get(1)?, &exact);
        assert!(err < 50.0 * tol, "tol {tol}: error {err}");
        assert!(err < last, "tol {tol}: error {err} not below {last}");
        assert!(sol.stats.nfe > nfe);
        last = err;
        nfe = sol.stats.nfe;
    }
    Ok(())
}

#[test]
fn batched_higher_rank_and_f32_states() -> Result<()> {
    let dev = Device::Cpu;
    let rot = DampedRotation { alpha: 0.2, omega: 1.0 };
    let y0 = Tensor::arange(0f64, 24.0, &dev)?.affine(0.1, -1.0)?.reshape((2, 3, 2, 2))?;
    let sol = odeint(&rot, &y0, &[0.0, 1.0, 2.0], &SolveOptions::dopri5(1e-9, 1e-11))?;
    assert_eq!(sol.ys.dims(), &[3, 2, 3, 2, 2]);
    assert!(max_abs(&sol.ys.get(2)?, &rot.exact(&y0, 0.0, 2.0)?) < 1e-8);
    let y32 = y0.to_dtype(DType::F32)?;
    let sol32 = odeint(&rot, &y32, &[0.0, 1.0, 2.0], &SolveOptions::dopri5(1e-6, 1e-8))?;
    assert_eq!(sol32.ys.dtype(), DType::F32);
    assert!(max_abs(&sol32.ys.get(2)?.to_dtype(DType::F64)?, &rot.exact(&y0, 0.0, 2.0)?) < 1e-5);
    let mlp = Mlp::seeded(&[4, 16, 4], 3, DType::F32, &dev)?;
    let y = Tensor::ones((5, 4), DType::F32, &dev)?;
    let s = odeint(&mlp, &y, &[0.0, 0.5], &SolveOptions::method(Method::Midpoint))?;
    assert_eq!((s.ys.dims(), s.ys.dtype()), (&[2usize, 5, 4][..], DType::F32));
    Ok(())
}

fn ode_error(r: std::result::Result<mosyn_ode::Solution, OdeError>) -> OdeError {
    r.expect_err("the solve must fail")
}

#[test]
fn failures_are_variants() {
    let dev = Device::Cpu;
    let y0 = Tensor::new(&[1.0f64], &dev).unwrap();
    // y' = y^2 from 1 blows up at t = 1.
    let blow = |_t: f64, y: &Tensor| y.sqr();
    match ode_error(odeint(&blow, &y0, &[0.0, 2.0], &SolveOptions::default())) {
        OdeError::StepSizeTooSmall { t, .. } | OdeError::NonFinite { t } => {
            assert!((t - 1.0).abs() < 1e-2, "t = {t}")
        }
        e => panic!("{e:?}"),
    }
    let blow_min = SolveOptions { min_step: Some(1e-6), ..SolveOptions::default() };
    assert!(
        matches!(ode_error(odeint(&blow, &y0, &[0.0, 2.0], &blow_min)), OdeError::StepSizeTooSmall { dt, .. } if dt < 1e-6)
    );
    // Stiff: y' = -1e4 (y - cos t) with an explicit method and a small step budget.
    let stiff = |t: f64, y: &Tensor| y.affine(-1e4, 1e4 * t.cos());
    let few = SolveOptions { max_steps: 200, ..SolveOptions::dopri5(1e-8, 1e-10) };
    assert_eq!(
        ode_error(odeint(&stiff, &y0, &[0.0, 10.0], &few)).to_string().split(',').next().unwrap(),
        "more than 200 steps"
    );
    // NaN in f for t > 0.5.
    let nan_after = |t: f64, y: &Tensor| if t > 0.5 { y.affine(f64::NAN, 0.0) } else { y.neg() };
    match ode_error(odeint(&nan_after, &y0, &[0.0, 1.0], &SolveOptions::default())) {
        OdeError::NonFinite { t } => assert!((0.4..=0.5).contains(&t), "t = {t}"),
        e => panic!("{e:?}"),
    }
    assert!(
        matches!(ode_error(odeint(&nan_after, &y0, &[0.6, 1.0], &SolveOptions::default())), OdeError::NonFinite { t } if t == 0.6)
    );
    assert!(matches!(
        ode_error(odeint(&nan_after, &y0, &[0.0, 1.0], &SolveOptions::fixed(Method::Euler, 0.1))),
        OdeError::NonFinite { .. }
    ));
    // Bad times and options.
    assert!(matches!(
        ode_error(odeint(&blow, &y0, &[0.0, 1.0, 1.0], &SolveOptions::default())),
        OdeError::InvalidTimes(_)
    ));
    assert!(matches!(
        ode_error(odeint(&blow, &y0, &[0.0, 1.0, 0.5], &SolveOptions::default())),
        OdeError::InvalidTimes(_)
    ));
    assert!(matches!(
        ode_error(odeint(&blow, &y0, &[], &SolveOptions::default())),
        OdeError::InvalidTimes(_)
    ));
    assert!(matches!(
        ode_error(odeint(&blow, &y0, &[0.0, f64::NAN], &SolveOptions::default())),
        OdeError::InvalidTimes(_)
    ));
    assert!(matches!(
        ode_error(odeint(&blow, &y0, &[0.0, 1.0], &SolveOptions::dopri5(-1.0, 1e-9))),
        OdeError::InvalidOptions(_)
    ));
    let wrong_shape = |_t: f64, _y: &Tensor| Tensor::new(&[1.0f64, 2.0], &Device::Cpu);
    assert!(matches!(
        ode_error(odeint(&wrong_shape, &y0, &[0.0, 1.0], &SolveOptions::default())),
        OdeError::InvalidOptions(_)
    ));
    let ints = Tensor::new(&[1u32], &dev).unwrap();
    assert!(matches!(
        ode_error(odeint(&blow, &ints, &[0.0, 1.0], &SolveOptions::default())),
        OdeError::InvalidOptions(_)
    ));
    // A field whose own tensor code fails: the candle error, as `Tensor`.
    let failing = |_t: f64, y: &Tensor| y.matmul(y);
    match ode_error(odeint(&failing, &y0, &[0.0, 1.0], &SolveOptions::default())) {
        OdeError::Tensor(e) => {
            assert!(e.to_string().contains("matmul") || e.to_string().contains("rank"), "{e}")
        }
        e => panic!("{e:?}"),
    }
    // Through candle's error and back (tensor code calling the solver with `?`), a variant stays itself.
    let through: candle_core::Error = OdeError::NonFinite { t: 0.25 }.into();
    assert!(matches!(OdeError::from(through), OdeError::NonFinite { t } if t == 0.25));
    // A single output time returns y0 untouched.
    let one = odeint(&blow, &y0, &[3.0], &SolveOptions::default()).unwrap();
    assert_eq!((one.ys.dims(), one.stats.nfe), (&[1usize, 1][..], 0));
}

#[test]
fn closures_and_trait_objects_are_vector_fields() -> Result<()> {
    let k = 0.7;
    let f = move |_t: f64, y: &Tensor| y.affine(-k, 0.0);
    let dynf: &dyn OdeFunc = &f;
    let y0 = Tensor::new(&[2.0f64], &Device::Cpu)?;
    let y1 = odeint(dynf, &y0, &[0.0, 1.0], &SolveOptions::dopri5(1e-10, 1e-12))?
        .ys
        .get(1)?
        .get(0)?
        .to_scalar::<f64>()?;
    assert!((y1 - 2.0 * (-k).exp()).abs() < 1e-9);
    Ok(())
}
