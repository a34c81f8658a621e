//! Scalar arguments as sopi's Python layer takes them (`sopi._arrays.as_real`).

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyFloat;

/// `sopi._arrays.as_real`, looked up once.
static AS_REAL: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `x` as a float: a float as it is (the per-sample path), anything else through
/// `sopi._arrays.as_real`, so that a stream's step takes what `Model.step` takes and
/// refuses the same (bools, complex numbers, decimals: a TypeError naming `name`).
pub(crate) fn real(x: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if let Ok(f) = x.cast_exact::<PyFloat>() {
        return Ok(f.value());
    }
    let py = x.py();
    let as_real = AS_REAL.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("sopi._arrays")?.getattr("as_real")?.unbind())
    })?;
    as_real.bind(py).call1((x, name))?.extract()
}
