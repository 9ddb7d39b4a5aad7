//! Parameters with reproducible initialisation: a `VarMap` behind a candle `VarBuilder` whose new tensors are
//! drawn from a stream derived from (seed, parameter name), so the same seed gives the same weights whatever
//! order layers are built in; saved and loaded as safetensors.

use std::path::Path;

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};

use crate::error::ElboError;
use crate::rng::SeededRng;

/// A weights file's failure, with its path.
fn weights_err(path: &Path, e: candle_core::Error) -> candle_core::Error {
    ElboError::Weights { path: path.to_path_buf(), message: e.to_string() }.into_candle()
}

/// A model's parameters.
#[derive(Clone)]
pub struct ParamStore {
    map: VarMap,
    seed: u64,
}

impl std::fmt::Debug for ParamStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ParamStore {{ seed: {}, vars: {} }}", self.seed, self.names().len())
    }
}

struct Backend {
    map: VarMap,
    seed: u64,
}

impl SimpleBackend for Backend {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data =
            self.map.data().lock().map_err(|_| ElboError::Poisoned("the parameter map").into_candle())?;
        if let Some(v) = data.get(name) {
            if v.shape() != &s {
                return Err(ElboError::Parameter {
                    name: name.into(),
                    message: format!("shape {:?}, asked for {s:?}", v.shape()),
                }
                .into());
            }
            return Ok(v.as_tensor().clone());
        }
        let mut rng = SeededRng::derive(self.seed, name);
        let t = match h {
            Init::Const(c) => Tensor::full(c, s, dev)?.to_dtype(dtype)?,
            Init::Randn { mean, stdev } => {
                rng.normal_tensor(s, DType::F64, dev)?.affine(stdev, mean)?.to_dtype(dtype)?
            }
            Init::Uniform { lo, up } => rng.uniform_tensor(s, lo, up, dtype, dev)?,
            Init::Kaiming { dist, fan, non_linearity } => {
                let std = non_linearity.gain() / (fan.for_shape(&s) as f64).sqrt();
                match dist {
                    candle_nn::init::NormalOrUniform::Normal => {
                        rng.normal_tensor(s, DType::F64, dev)?.affine(std, 0.0)?.to_dtype(dtype)?
                    }
                    candle_nn::init::NormalOrUniform::Uniform => {
                        let bound = 3f64.sqrt() * std;
                        rng.uniform_tensor(s, -bound, bound, dtype, dev)?
                    }
                }
            }
        };
        let var = Var::from_tensor(&t)?;
        data.insert(name.to_string(), var.clone());
        Ok(var.as_tensor().clone())
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        let data =
            self.map.data().lock().map_err(|_| ElboError::Poisoned("the parameter map").into_candle())?;
        data.get(name)
            .map(|v| v.as_tensor().clone())
            .ok_or_else(|| candle_core::Error::CannotFindTensor { path: name.to_string() })
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.map.data().lock().is_ok_and(|d| d.contains_key(name))
    }
}

/// A backend that only counts: every parameter is a zero-stride view of one zero (nothing is allocated), and
/// asking for more than `limit` entries in all fails naming the parameter.
struct Counter {
    limit: usize,
    /// Entries counted so far, the names already counted, and the activations per frame so far.
    seen: std::sync::Arc<std::sync::Mutex<(usize, std::collections::HashSet<String>, usize)>>,
}

/// What a model configuration asks for, counted before it is built ([`ParamStore::size_within`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelSize {
    /// Parameter entries.
    pub params: usize,
    /// An estimate of the values one frame of a batch passes through: per parameter, its entries over its
    /// input width (a `(K, in, out)` layer's `K x out` outputs, a bias's entries), summed. One training step
    /// holds about `frames x activations_per_frame` values for its backward pass.
    pub activations_per_frame: usize,
}

impl SimpleBackend for Counter {
    fn get(&self, s: Shape, name: &str, _h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut seen =
            self.seen.lock().map_err(|_| ElboError::Poisoned("the parameter counter").into_candle())?;
        if seen.1.insert(name.to_string()) {
            let n = s.dims().iter().try_fold(1usize, |a, &d| a.checked_mul(d));
            let total = n.and_then(|n| seen.0.checked_add(n)).filter(|&t| t <= self.limit);
            let Some(total) = total else {
                return Err(ElboError::TooLarge {
                    limit: self.limit,
                    name: name.into(),
                    shape: s.dims().to_vec(),
                }
                .into());
            };
            seen.0 = total;
            let dims = s.dims();
            let per_frame = match dims.len() {
                0 | 1 => n.unwrap_or(usize::MAX),
                r => n.unwrap_or(usize::MAX) / dims[r - 2].max(1),
            };
            seen.2 = seen.2.saturating_add(per_frame);
        }
        Tensor::zeros((), dtype, dev)?.broadcast_as(s)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        Err(candle_core::Error::CannotFindTensor { path: name.to_string() })
    }

    fn contains_tensor(&self, _name: &str) -> bool {
        false
    }
}

impl ParamStore {
    /// How many parameters `build` creates through its `VarBuilder`, without allocating them (each comes back
    /// as a zero-stride view of one zero; model constructors only create parameters, they do not compute with
    /// them). Fails, naming the parameter, once the count passes `limit`: a configuration can be sized before
    /// it is built, and a huge one refused instead of aborting on allocation.
    pub fn count_within<T>(
        limit: usize,
        dtype: DType,
        device: &Device,
        build: impl FnOnce(VarBuilder<'static>) -> Result<T>,
    ) -> Result<usize> {
        Ok(Self::size_within(limit, dtype, device, build)?.params)
    }

    /// [`ParamStore::count_within`], with the activations per frame of a batch as well.
    pub fn size_within<T>(
        limit: usize,
        dtype: DType,
        device: &Device,
        build: impl FnOnce(VarBuilder<'static>) -> Result<T>,
    ) -> Result<ModelSize> {
        let seen = std::sync::Arc::new(std::sync::Mutex::new((0, Default::default(), 0)));
        let counter = Counter { limit, seen: seen.clone() };
        build(VarBuilder::from_backend(Box::new(counter), dtype, device.clone()))?;
        let seen = seen.lock().map_err(|_| ElboError::Poisoned("the parameter counter").into_candle())?;
        Ok(ModelSize { params: seen.0, activations_per_frame: seen.2 })
    }

    /// An empty store; parameters created through [`ParamStore::var_builder`] are drawn from `seed`.
    pub fn new(seed: u64) -> Self {
        ParamStore { map: VarMap::new(), seed }
    }

    /// A `VarBuilder` that creates (or returns existing) parameters in this store.
    pub fn var_builder(&self, dtype: DType, device: &Device) -> VarBuilder<'static> {
        VarBuilder::from_backend(
            Box::new(Backend { map: self.map.clone(), seed: self.seed }),
            dtype,
            device.clone(),
        )
    }

    /// Names of all parameters, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut n: Vec<String> =
            self.map.data().lock().map(|d| d.keys().cloned().collect()).unwrap_or_default();
        n.sort();
        n
    }

    /// All parameters, sorted by name (a stable order for optimisers and checkpoints).
    pub fn vars(&self) -> Vec<(String, Var)> {
        let data = self.map.data().lock().expect("parameter map");
        let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// The parameter called `name`.
    pub fn get(&self, name: &str) -> Option<Var> {
        self.map.data().lock().ok().and_then(|d| d.get(name).cloned())
    }

    /// Number of scalar parameters.
    pub fn count(&self) -> usize {
        self.vars().iter().map(|(_, v)| v.as_tensor().elem_count()).sum()
    }

    /// True if every parameter is finite.
    pub fn all_finite(&self) -> Result<bool> {
        Ok(self.first_non_finite()?.is_none())
    }

    /// The name of the first parameter (in name order) holding a NaN or an infinity, if any.
    pub fn first_non_finite(&self) -> Result<Option<String>> {
        for (name, v) in self.vars() {
            // Summed in f64, so that large finite f32 weights cannot overflow into a false alarm.
            if !v.as_tensor().to_dtype(DType::F64)?.sum_all()?.to_scalar::<f64>()?.is_finite() {
                return Ok(Some(name));
            }
        }
        Ok(None)
    }

    /// A copy of every parameter's current value, by name.
    pub fn snapshot(&self) -> Result<Vec<(String, Tensor)>> {
        self.vars().into_iter().map(|(n, v)| Ok((n, v.as_tensor().detach().copy()?))).collect()
    }

    /// Sets the parameters to a [`ParamStore::snapshot`] (names must exist, shapes match).
    pub fn restore(&self, snapshot: &[(String, Tensor)]) -> Result<()> {
        for (name, value) in snapshot {
            let v = self.get(name).ok_or_else(|| {
                ElboError::Parameter { name: name.clone(), message: "no such parameter".into() }.into_candle()
            })?;
            v.set(value)?;
        }
        Ok(())
    }

    /// Writes every parameter to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.map.save(path).map_err(|e| weights_err(path, e))
    }

    /// Overwrites the existing parameters with the values in a safetensors file (names and shapes must match).
    pub fn load(&mut self, path: &Path) -> Result<()> {
        self.map.load(path).map_err(|e| weights_err(path, e))
    }
}
