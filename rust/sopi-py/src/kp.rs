//! The binding of the Krasnosel'skii-Pokrovskii model (sopi-core's `kp.rs`).

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use sopi_core::{Hysteresis, Kp, Model};

use crate::{owned, slice, value_error, PyModel};

/// The kernel matrix and the final state.
type Operators<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// The KP model of a KP model or of its compensator.
fn kp(model: &PyModel) -> PyResult<&Kp> {
    match &model.inner {
        Model::Kp(m) => Ok(m),
        Model::KpInverse(m) => Ok(m.plant()),
        _ => Err(PyTypeError::new_err("not a KP model")),
    }
}

/// A KP model from its grid, weights (tril order), ramp width a and linear term q.
#[pyfunction]
pub(crate) fn kp_new(
    grid: PyReadonlyArray1<'_, f64>,
    weights: PyReadonlyArray1<'_, f64>,
    a: f64,
    q: f64,
) -> PyResult<PyModel> {
    let grid = owned(&grid, "grid")?;
    let weights = owned(&weights, "weights")?;
    let m = Kp::new(grid, weights, a, q).map_err(value_error)?;
    Ok(PyModel::wrap(Model::Kp(m)))
}

/// (grid, weights, a, q, half-widths) of a KP model or of its compensator.
#[allow(clippy::type_complexity)]
#[pyfunction]
pub(crate) fn kp_parameters<'py>(
    py: Python<'py>,
    model: &PyModel,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
    f64,
    Bound<'py, PyArray1<f64>>,
)> {
    let m = kp(model)?;
    Ok((
        PyArray1::from_slice(py, m.grid()),
        PyArray1::from_slice(py, m.weights()),
        m.a(),
        m.q(),
        PyArray1::from_slice(py, m.half_widths()),
    ))
}

/// (kernel outputs of shape (len(v), n), final state) from `state` (`None`: zero).
#[pyfunction]
#[pyo3(signature = (model, v, state=None))]
pub(crate) fn kp_operators<'py>(
    py: Python<'py>,
    model: &PyModel,
    v: PyReadonlyArray1<'py, f64>,
    state: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Operators<'py>> {
    let m = kp(model)?;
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
