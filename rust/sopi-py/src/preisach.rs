//! The Preisach family's constructors, parameters, states and relay outputs.

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use sopi_core::{check, Hysteresis, Model, Preisach};

use crate::{fill, output2, owned, slice, value_error, PyModel};

/// (grid, weights, q).
type Parameters<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, f64);

/// Relay outputs (samples x relays) and the final state; also (L^T, L^-1 r) of a factor.
type Relays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// The fit's sums: (G^T G, G^T y, G^T u, column sums, switched, used samples).
type GramSums<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    usize,
);

/// The Preisach model of a Preisach model or of its compensator.
fn plant(m: &PyModel) -> PyResult<&Preisach> {
    match &m.inner {
        Model::Preisach(p) => Ok(p),
        Model::PreisachInverse(c) => Ok(c.plant()),
        _ => Err(PyTypeError::new_err("not a Preisach model")),
    }
}

/// A checked start state for the plant (`None`: the zero state).
fn start(p: &Preisach, state: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Vec<f64>> {
    match state {
        Some(s) => {
            let s = sopi_core::alloc::copy("state", slice(&s, "state")?).map_err(value_error)?;
            p.check_state(&s).map_err(value_error)?;
            Ok(s)
        }
        None => Ok(p.zero_state()),
    }
}

fn shape_error(e: impl ToString) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A Preisach model on `grid` with weights in `numpy.tril_indices` order and linear term q.
#[pyfunction]
pub(crate) fn preisach_new(
    grid: PyReadonlyArray1<'_, f64>,
    weights: PyReadonlyArray1<'_, f64>,
    q: f64,
) -> PyResult<PyModel> {
    let m = Preisach::new(slice(&grid, "grid")?, slice(&weights, "weights")?, q)
        .map_err(value_error)?;
    Ok(PyModel::wrap(Model::Preisach(m)))
}

/// (grid, weights, q) of a Preisach model or of its compensator.
#[pyfunction]
pub(crate) fn preisach_parameters<'py>(py: Python<'py>, m: &PyModel) -> PyResult<Parameters<'py>> {
    let p = plant(m)?;
    Ok((
        PyArray1::from_slice(py, p.grid()),
        PyArray1::from_slice(py, p.weights()),
        p.q(),
    ))
}

/// The state (core layout) whose staircase has the given extrema, merged where no grid
/// level separates them.
#[pyfunction]
pub(crate) fn preisach_state<'py>(
    py: Python<'py>,
    m: &PyModel,
    extrema: PyReadonlyArray1<'_, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let s = plant(m)?
        .state_from_extrema(slice(&extrema, "extrema")?)
        .map_err(value_error)?;
    Ok(s.into_pyarray(py))
}

/// (relay outputs, samples x relays; final state) for the input `v` from `state`.
#[pyfunction]
#[pyo3(signature = (m, v, state=None))]
pub(crate) fn preisach_relays<'py>(
    py: Python<'py>,
    m: &PyModel,
    v: PyReadonlyArray1<'py, f64>,
    state: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Relays<'py>> {
    let p = plant(m)?;
    let v = owned(&v, "input")?;
    check::finite("input", &v).map_err(value_error)?;
    let mut st = start(p, state)?;
    let n = p.relays();
    sopi_core::alloc::product("relay outputs", v.len(), n).map_err(value_error)?;
    let out = output2(py, v.len(), n)?;
    fill(&out, |o| {
        py.detach(|| p.relay_outputs(&mut st, &v, o))
            .map_err(value_error)
    })?;
    Ok((out, st.into_pyarray(py)))
}

/// The sums a least-squares fit on the relay outputs needs, over the samples from
/// `warmup` on: (G^T G, G^T y, G^T u, column sums of G, whether each relay switches,
/// samples).
#[pyfunction]
#[pyo3(signature = (m, u, y, warmup, state=None))]
pub(crate) fn preisach_gram<'py>(
    py: Python<'py>,
    m: &PyModel,
    u: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    warmup: usize,
    state: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<GramSums<'py>> {
    let p = plant(m)?;
    let (u, y) = (owned(&u, "u")?, owned(&y, "y")?);
    check::length("y", u.len(), y.len()).map_err(value_error)?;
    check::finite("u", &u).map_err(value_error)?;
    check::finite("y", &y).map_err(value_error)?;
    let mut st = start(p, state)?;
    let mut g = py
        .detach(|| p.relay_gram(&mut st, &u, &[&y, &u], warmup))
        .map_err(value_error)?;
    let n = p.relays();
    let gg = Array2::from_shape_vec((n, n), g.gg).map_err(shape_error)?;
    let gu = g.gx.pop().unwrap_or_default();
    let gy = g.gx.pop().unwrap_or_default();
    Ok((
        gg.into_pyarray(py),
        gy.into_pyarray(py),
        gu.into_pyarray(py),
        g.g1.into_pyarray(py),
        g.switched.into_pyarray(py),
        g.used,
    ))
}

/// (L^T, L^-1 r) for the Cholesky factor L of the symmetric positive definite `g`, or
/// None when it is not numerically positive definite: a square root of the fit's normal
/// equations for NNLS.
#[pyfunction]
pub(crate) fn gram_factor<'py>(
    py: Python<'py>,
    g: PyReadonlyArray2<'py, f64>,
    r: PyReadonlyArray1<'py, f64>,
) -> PyResult<Option<Relays<'py>>> {
    let n = g.shape()[0];
    if g.shape()[1] != n {
        return Err(PyValueError::new_err("the matrix must be square"));
    }
    let a = g
        .as_slice()
        .map_err(|_| PyValueError::new_err("the matrix must be C-contiguous"))?;
    let a = sopi_core::alloc::copy("matrix copy", a).map_err(value_error)?;
    let r = owned(&r, "r")?;
    check::length("r", n, r.len()).map_err(value_error)?;
    let factor = py.detach(|| -> sopi_core::Result<_> {
        let Some(l) = sopi_core::preisach::cholesky(&a, n)? else {
            return Ok(None);
        };
        let z = sopi_core::preisach::forward_solve(&l, &r);
        let mut lt = sopi_core::alloc::zeros("Cholesky factor", l.len())?;
        for i in 0..n {
            for j in 0..=i {
                lt[j * n + i] = l[i * n + j];
            }
        }
        Ok(Some((lt, z)))
    });
    let Some((lt, z)) = factor.map_err(value_error)? else {
        return Ok(None);
    };
    let lt = Array2::from_shape_vec((n, n), lt).map_err(shape_error)?;
    Ok(Some((lt.into_pyarray(py), z.into_pyarray(py))))
}
