//! Scalar arguments as sopi's Python layer takes them (`sopi._arrays.as_real`).

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyFloat, PyInt, PyTuple};

/// `sopi._arrays.as_real` and `(numpy.floating, numpy.integer)`, looked up once.
static AS_REAL: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
static NUMPY_REAL: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `x` as a float, as `Model.step` takes it: a float or a subclass (numpy's float64,
/// which iterating over an array gives), an int (not a bool) or a numpy float or integer
/// scalar directly, the per-sample paths; anything else through `sopi._arrays.as_real`, which
/// refuses bools, complex numbers, decimals and text with a TypeError naming `name`
/// (and an int too large for a float with a ValueError).
pub(crate) fn real(x: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if let Ok(f) = x.cast::<PyFloat>() {
        return Ok(f.value());
    }
    let py = x.py();
    let direct = (x.is_instance_of::<PyInt>() && !x.is_instance_of::<PyBool>())
        || x.is_instance(
            NUMPY_REAL
                .get_or_try_init(py, || -> PyResult<Py<PyAny>> {
                    let np = py.import("numpy")?;
                    let kinds = [np.getattr("floating")?, np.getattr("integer")?];
                    Ok(PyTuple::new(py, kinds)?.into_any().unbind())
                })?
                .bind(py),
        )?;
    if direct {
        if let Ok(v) = x.extract::<f64>() {
            return Ok(v);
        }
    }
    let as_real = AS_REAL.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("sopi._arrays")?.getattr("as_real")?.unbind())
    })?;
    as_real.bind(py).call1((x, name))?.extract()
}
