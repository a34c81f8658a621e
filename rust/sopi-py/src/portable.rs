//! Benchmark-only entry points (the `bench` feature; not part of the wheel's API).

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use sopi_core::PlayModel;

use crate::errors::value_error;
use crate::{owned, slice};

/// The portable dense kernel alone (no AVX2, no memory stack), from the zero state: the
/// scalar baseline of `benches/compare.py`, built only with the `bench` feature (not part of
/// the wheel's API).
#[pyfunction]
pub(crate) fn simulate_portable<'py>(
    py: Python<'py>,
    thresholds: PyReadonlyArray1<'py, f64>,
    weights: PyReadonlyArray1<'py, f64>,
    q: f64,
    v: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = PlayModel::new(
        owned(&thresholds, "thresholds")?,
        owned(&weights, "weights")?,
        q,
    )
    .map_err(value_error)?;
    let v = slice(&v, "input")?;
    sopi_core::check::finite("input", v).map_err(value_error)?;
    let mut z = vec![0.0; m.n()];
    let mut y = vec![0.0; v.len()];
    py.detach(|| {
        sopi_core::kernel::run_portable::<false>(m.thresholds(), m.weights(), q, &mut z, v, &mut y)
    });
    Ok(y.into_pyarray(py))
}
