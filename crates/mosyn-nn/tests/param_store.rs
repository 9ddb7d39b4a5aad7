//! `ParamStore`'s counting and sizing of a model before it is built, on a real layer (a band MLP).

use mosyn_elbo::candle_core::{DType, Device, Result};
use mosyn_elbo::candle_nn::VarBuilder;
use mosyn_elbo::{ModelSize, ParamStore};
use mosyn_nn::{Activation, BandMlp};

/// The count equals the built store's, nothing is allocated for a configuration far past any memory, and
/// the limit names the parameter that passes it.
#[test]
fn parameters_are_counted_without_allocating() -> Result<()> {
    let dev = Device::Cpu;
    let build = |w: usize| move |vb: VarBuilder<'static>| BandMlp::new(3, &[5, w, 4], Activation::Tanh, vb);
    let counted = ParamStore::count_within(10_000, DType::F32, &dev, build(7))?;
    let store = ParamStore::new(1);
    build(7)(store.var_builder(DType::F32, &dev))?;
    assert_eq!((counted, store.count()), (3 * (5 * 7 + 7 + 7 * 4 + 4), 3 * (5 * 7 + 7 + 7 * 4 + 4)));
    // Three bands' outputs of both layers, weights and biases: 3 x (7 + 7 + 4 + 4) values a frame.
    let size = ParamStore::size_within(10_000, DType::F32, &dev, build(7))?;
    assert_eq!(size, ModelSize { params: counted, activations_per_frame: 3 * (7 + 7 + 4 + 4) });
    // 10^11 hidden units: 1.5e12 entries in the first layer, refused before any allocation.
    let err = ParamStore::count_within(50_000_000, DType::F32, &dev, build(100_000_000_000)).unwrap_err();
    assert!(err.to_string().contains("l0.weight") && err.to_string().contains("50000000"), "{err}");
    // Even a shape whose entry count overflows a usize is refused, not wrapped.
    let err = ParamStore::count_within(usize::MAX, DType::F32, &dev, build(usize::MAX / 2)).unwrap_err();
    assert!(err.to_string().contains("more than"), "{err}");
    Ok(())
}
