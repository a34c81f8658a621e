//! The rate-dependent PI family: constructor, parameters and operator matrix.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use sopi_core::{Hysteresis, Model, RatePlay};

use crate::{owned, slice, value_error, PyModel, WithState};

/// Rate-dependent parameters: (thresholds, weights, q, rate_gain, fs).
type RateParameters<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
    f64,
    f64,
);

fn plant(model: &PyModel) -> PyResult<&RatePlay> {
    match &model.inner {
        Model::RateDependent(m) => Ok(m),
        Model::RateDependentInverse(m) => Ok(m.plant()),
        _ => Err(PyTypeError::new_err("not a rate-dependent model")),
    }
}

/// The rate-dependent PI model with thresholds r_j + rate_gain |dv/dt| at sample rate fs.
#[pyfunction]
pub(crate) fn rate_model(
    thresholds: PyReadonlyArray1<'_, f64>,
    weights: PyReadonlyArray1<'_, f64>,
    q: f64,
    rate_gain: f64,
    fs: f64,
) -> PyResult<PyModel> {
    let r = owned(&thresholds, "thresholds")?;
    let p = owned(&weights, "weights")?;
    let m = RatePlay::new(r, p, q, rate_gain, fs).map_err(value_error)?;
    Ok(PyModel::wrap(Model::RateDependent(m)))
}

/// (thresholds, weights, q, rate_gain, fs) of a rate-dependent model or its compensator.
#[pyfunction]
pub(crate) fn rate_parameters<'py>(
    py: Python<'py>,
    model: &PyModel,
) -> PyResult<RateParameters<'py>> {
    let m = plant(model)?;
    Ok((
        PyArray1::from_slice(py, m.thresholds()),
        PyArray1::from_slice(py, m.weights()),
        m.q(),
        m.rate_gain(),
        m.fs(),
    ))
}

/// (each operator's output, shape (len(v), n), final state) from `state` (None: zero).
#[pyfunction]
#[pyo3(signature = (model, v, state=None))]
pub(crate) fn rate_operators<'py>(
    py: Python<'py>,
    model: &PyModel,
    v: PyReadonlyArray1<'py, f64>,
    state: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<WithState<'py, PyArray2<f64>>> {
    let m = plant(model)?;
    let v = slice(&v, "input")?;
    let mut st = match state {
        Some(s) => owned(&s, "state")?,
        None => m.zero_state(),
    };
    let n = m.n();
    let mut out = vec![0.0; v.len() * n];
    py.detach(|| m.operators_into(v, &mut st, &mut out))
        .map_err(value_error)?;
    let out = Array2::from_shape_vec((v.len(), n), out)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((out.into_pyarray(py), st.into_pyarray(py)))
}
