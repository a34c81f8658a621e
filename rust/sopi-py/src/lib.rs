//! The Python binding of sopi-core, compiled as `sopi._core`.
//!
//! Thin on purpose: convert arrays, release the GIL around the loops, turn core errors
//! into `ValueError`. Every formula lives in sopi-core; the public API is in `python/sopi`.

use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pub(crate) use errors::value_error;
pub(crate) use model::PyModel;

mod bank;
mod creep;
mod errors;
mod generalized;
mod kp;
mod limits;
mod model;
mod modified;
mod online;
#[cfg(feature = "bench")]
mod portable;
mod preisach;
mod rate;
mod stream;

/// An output array and the final state.
pub(crate) type WithState<'py, T> = (Bound<'py, T>, Bound<'py, PyArray1<f64>>);

/// Outputs and final states of many channels, both channels first.
pub(crate) type WithState2<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// A borrowed slice of a 1-D float64 array; a non-contiguous array is an error, never a
/// panic (the Python layer makes inputs contiguous first).
pub(crate) fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a contiguous array")))
}

/// A new 1-D float64 array from numpy's allocator, left uninitialised: the kernels write
/// every element before it is returned (on error it is dropped unseen). numpy's
/// allocator reuses freed blocks, which spares a large output its page faults.
pub(crate) fn output(py: Python<'_>, len: usize) -> Bound<'_, PyArray1<f64>> {
    // SAFETY: callers fill all `len` elements before the array reaches Python.
    unsafe { PyArray1::<f64>::new(py, [len], false) }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(rate::rate_model, m)?)?;
    m.add_function(wrap_pyfunction!(rate::rate_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(rate::rate_operators, m)?)?;
    m.add_function(wrap_pyfunction!(generalized::envelope_values, m)?)?;
    m.add_function(wrap_pyfunction!(generalized::generalized_new, m)?)?;
    m.add_function(wrap_pyfunction!(generalized::generalized_parts, m)?)?;
    m.add_function(wrap_pyfunction!(generalized::generalized_band, m)?)?;
    #[cfg(feature = "bench")]
    m.add_function(wrap_pyfunction!(portable::simulate_portable, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_new, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_tolerance, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_operators, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_new, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_state, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_tolerance, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_relays, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_gram, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::gram_factor, m)?)?;
    m.add_function(wrap_pyfunction!(modified::new_modified, m)?)?;
    m.add_function(wrap_pyfunction!(modified::modified_parts, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_eval, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_inverse, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_slopes, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_design, m)?)?;
    m.add_function(wrap_pyfunction!(limits::limits_new, m)?)?;
    m.add_function(wrap_pyfunction!(limits::limits_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(limits::limits_state_at, m)?)?;
    m.add_function(wrap_pyfunction!(limits::offset_new, m)?)?;
    m.add_function(wrap_pyfunction!(limits::offset_value, m)?)?;
    m.add_function(wrap_pyfunction!(limits::clipped, m)?)?;
    m.add_function(wrap_pyfunction!(creep::creep_new, m)?)?;
    m.add_function(wrap_pyfunction!(creep::creep_parts, m)?)?;
    m.add_function(wrap_pyfunction!(limits::delay_new, m)?)?;
    m.add_function(wrap_pyfunction!(limits::delay_samples, m)?)?;
    m.add_class::<online::PyOnlineFit>()?;
    m.add_class::<online::PyAdaptive>()?;
    m.add_class::<PyModel>()?;
    m.add_class::<stream::PyStream>()?;
    m.add_class::<bank::PyBank>()?;
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
