//! Same steps as torchdiffeq: on the problems and weights of `fixtures/ode/` (written by
//! `scripts/torchdiffeq_reference.py`), the same number of function evaluations and the same values to 1e-6
//! relative (f64; f32 to its precision, see below).

use std::path::PathBuf;

use candle_core::{DType, Device, Result, Tensor};
use mosyn_ode::problems::{CosScalar, DampedRotation, ExpDecay, Mlp};
use mosyn_ode::{Method, OdeFunc, SolveOptions, odeint};

#[derive(serde::Deserialize)]
struct Case {
    name: String,
    problem: serde_json::Value,
    method: String,
    rtol: f64,
    atol: f64,
    step_size: Option<f64>,
    dtype: String,
    shape: Vec<usize>,
    y0: Vec<f64>,
    ts: Vec<f64>,
    ys: Vec<f64>,
    nfe: usize,
}

#[derive(serde::Deserialize)]
struct Reference {
    cases: Vec<Case>,
}

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/ode")
}

fn field(problem: &serde_json::Value, dtype: DType) -> Result<Box<dyn OdeFunc>> {
    let dev = Device::Cpu;
    Ok(match problem["kind"].as_str().unwrap() {
        "decay" => {
            let rates: Vec<f64> = serde_json::from_value(problem["rates"].clone()).unwrap();
            Box::new(ExpDecay { rates: Tensor::new(rates, &dev)?.to_dtype(dtype)? })
        }
        "rotation" => Box::new(DampedRotation {
            alpha: problem["alpha"].as_f64().unwrap(),
            omega: problem["omega"].as_f64().unwrap(),
        }),
        "cos" => Box::new(CosScalar),
        "mlp" => {
            let named = Tensor::read_npz(fixtures().join(problem["weights"].as_str().unwrap()))?;
            Box::new(Mlp::from_named(&named, dtype)?)
        }
        k => panic!("unknown problem {k}"),
    })
}

#[test]
fn same_nfe_and_values_as_torchdiffeq() -> Result<()> {
    let text = std::fs::read_to_string(fixtures().join("torchdiffeq.json")).unwrap();
    let r: Reference = serde_json::from_str(&text).unwrap();
    assert_eq!(r.cases.len(), 15);
    for c in &r.cases {
        let dtype = if c.dtype == "float32" { DType::F32 } else { DType::F64 };
        let f = field(&c.problem, dtype)?;
        let y0 = Tensor::from_vec(c.y0.clone(), c.shape.clone(), &Device::Cpu)?.to_dtype(dtype)?;
        let method: Method = c.method.parse().unwrap();
        let opts = SolveOptions {
            method,
            rtol: c.rtol,
            atol: c.atol,
            step_size: c.step_size,
            ..SolveOptions::default()
        };
        let sol = odeint(f.as_ref(), &y0, &c.ts, &opts)?;
        assert_eq!(sol.stats.nfe, c.nfe, "{}: NFE", c.name);
        let ours = sol.ys.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
        assert_eq!(ours.len(), c.ys.len());
        let scale = c.ys.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = ours.iter().zip(&c.ys).map(|(a, b)| (a - b).abs()).fold(0.0f64, f64::max) / scale;
        // f32: two f32 computations of this trajectory (candle's and PyTorch's gemm and ELU round differently)
        // agree only to f32's accumulated rounding: torch's own f32 and f64 runs differ by 4.3e-6 relative here,
        // ours and torch's f32 by 1.4e-5. f64 agrees to 1e-6 and better.
        let tol = if dtype == DType::F32 { 3e-5 } else { 1e-6 };
        assert!(worst < tol, "{}: relative difference {worst:e}", c.name);
    }
    Ok(())
}
