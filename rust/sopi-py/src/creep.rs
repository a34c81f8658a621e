//! The binding of the creep model (sopi-core's `creep.rs`).

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use sopi_core::{Creep, CreepOn, Model};

use crate::{owned, value_error, PyModel};

/// The hysteresis model, creep weights, time constants and sample rate.
type Parts<'py> = (
    PyModel,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
);

/// A hysteresis model with creep lags c_i >= 0 of time constants tau_i > 0 s at fs Hz,
/// which follow the input (a play model's) or, with `on_output`, the model's output.
#[pyfunction]
#[pyo3(signature = (hysteresis, weights, time_constants, fs, on_output = false))]
pub(crate) fn creep_new(
    hysteresis: &PyModel,
    weights: PyReadonlyArray1<'_, f64>,
    time_constants: PyReadonlyArray1<'_, f64>,
    fs: f64,
    on_output: bool,
) -> PyResult<PyModel> {
    let c = owned(&weights, "weights")?;
    let tau = owned(&time_constants, "time_constants")?;
    let on = if on_output {
        CreepOn::Output
    } else {
        CreepOn::Input
    };
    let m = Creep::with(hysteresis.inner.clone(), c, tau, fs, on).map_err(value_error)?;
    Ok(PyModel::wrap(Model::Creep(m)))
}

/// (hysteresis model, weights, time constants, fs) of a creep model or of its compensator.
#[pyfunction]
pub(crate) fn creep_parts<'py>(py: Python<'py>, model: &PyModel) -> PyResult<Parts<'py>> {
    let m = match &model.inner {
        Model::Creep(m) => m,
        Model::CreepInverse(m) => m.plant(),
        _ => return Err(PyTypeError::new_err("not a creep model")),
    };
    Ok((
        PyModel::wrap(m.hysteresis().clone()),
        PyArray1::from_slice(py, m.weights()),
        PyArray1::from_slice(py, m.time_constants()),
        m.fs(),
    ))
}

/// Whether a creep model's (or its compensator's) lags follow the hysteresis output.
#[pyfunction]
pub(crate) fn creep_on_output(model: &PyModel) -> PyResult<bool> {
    let m = match &model.inner {
        Model::Creep(m) => m,
        Model::CreepInverse(m) => m.plant(),
        _ => return Err(PyTypeError::new_err("not a creep model")),
    };
    Ok(m.on() == CreepOn::Output)
}
