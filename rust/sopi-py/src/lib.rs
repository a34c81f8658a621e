//! The Python binding of sopi-core, compiled as `sopi._core`.
//!
//! Thin on purpose: convert arrays, release the GIL around the loops, turn core errors
//! into `ValueError`. Every formula lives in sopi-core; the public API is in `python/sopi`.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pub(crate) use errors::value_error;
pub(crate) use model::PyModel;

mod args;
mod bank;
mod busy;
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
mod stage;
mod state;
mod stream;

/// An output array and the final state.
pub(crate) type WithState<'py, T> = (Bound<'py, T>, Bound<'py, PyArray1<f64>>);

/// Outputs and final states of many channels, both channels first.
pub(crate) type WithState2<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// A borrowed slice of a 1-D float64 array; a non-contiguous array is an error, never a
/// panic (the Python layer makes inputs contiguous first). For parameters and states,
/// read while the GIL is held; what a GIL-free run reads comes from `shared` or `owned`.
pub(crate) fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a contiguous array")))
}

/// A copy of a 1-D float64 array (MemoryError when there is no room), for a GIL-free run
/// that reads its input more than once: another Python thread may write the array
/// while the GIL is released, and the copy is what gets validated and used.
pub(crate) fn owned(a: &PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<Vec<f64>> {
    let s = slice(a, what)?;
    sopi_core::alloc::copy("input copy", s).map_err(value_error)
}

/// A contiguous float64 array's memory as the core's `Source`: a GIL-free run copies
/// each block out of it once, then checks and uses the copy, so a write by another
/// thread meanwhile (the GIL is released) can change which values are read, never make
/// unchecked ones reach the kernels.
pub(crate) struct Shared<'a> {
    ptr: *const f64,
    len: usize,
    _array: std::marker::PhantomData<&'a [f64]>,
}

// SAFETY: the memory is only read, by bulk copies (`block`); the array it belongs to
// outlives the borrow ('a), and no Rust reference to it is formed while others may write.
unsafe impl Send for Shared<'_> {}
unsafe impl Sync for Shared<'_> {}

impl sopi_core::Source for Shared<'_> {
    fn len(&self) -> usize {
        self.len
    }

    fn block<'b>(&'b self, start: usize, buf: &'b mut [f64]) -> &'b [f64] {
        assert!(start + buf.len() <= self.len);
        // SAFETY: start + buf.len() <= len values of the array, checked above; buf is
        // our own memory, so the ranges do not overlap.
        unsafe { std::ptr::copy_nonoverlapping(self.ptr.add(start), buf.as_mut_ptr(), buf.len()) };
        buf
    }
}

/// The memory of a contiguous float64 array (any dimension, C order) as a `Shared`
/// source; non-contiguous arrays are an error.
pub(crate) fn shared<'a, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, f64, D>,
    what: &str,
) -> PyResult<Shared<'a>> {
    if !a.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{what} must be a C-contiguous array"
        )));
    }
    Ok(Shared {
        ptr: a.data(),
        len: a.len(),
        _array: std::marker::PhantomData,
    })
}

/// A new float64 array of shape `dims` from numpy's allocator, left uninitialised: the
/// kernels write every element before it is returned (on error it is dropped unseen).
/// numpy's allocator reuses freed blocks, which spares a large output its page faults.
/// MemoryError (numpy's) when it cannot be allocated.
fn empty<'py>(py: Python<'py>, dims: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    use numpy::npyffi::{get_type_object, npy_intp, NpyTypes, PY_ARRAY_API};
    use numpy::{Element, PyArrayDescrMethods};
    let mut shape = dims
        .iter()
        .map(|&d| npy_intp::try_from(d))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| pyo3::exceptions::PyMemoryError::new_err("the output is too large"))?;
    // SAFETY: the arguments are those of numpy's own `PyArray::new` (type, dtype with a
    // reference handed over, shape, no strides or data); a null result carries numpy's
    // exception, which from_owned_ptr_or_err returns.
    unsafe {
        let ptr = PY_ARRAY_API.PyArray_NewFromDescr(
            py,
            get_type_object(py, NpyTypes::PyArray_Type),
            f64::get_dtype(py).into_dtype_ptr(),
            shape.len() as std::os::raw::c_int,
            shape.as_mut_ptr(),
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            std::ptr::null_mut(),
        );
        Bound::from_owned_ptr_or_err(py, ptr.cast())
    }
}

/// A new 1-D float64 output array of `len` values, uninitialised (`empty`).
pub(crate) fn output(py: Python<'_>, len: usize) -> PyResult<Bound<'_, PyArray1<f64>>> {
    Ok(empty(py, &[len])?.cast_into::<PyArray1<f64>>()?)
}

/// A new 2-D float64 output array of `rows x cols` values, uninitialised (`empty`).
pub(crate) fn output2(
    py: Python<'_>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'_, PyArray2<f64>>> {
    Ok(empty(py, &[rows, cols])?.cast_into::<PyArray2<f64>>()?)
}

/// `f` with a writable view of a fresh output array's values, released before it returns.
pub(crate) fn fill<T, D: numpy::ndarray::Dimension>(
    out: &Bound<'_, numpy::PyArray<f64, D>>,
    f: impl FnOnce(&mut [f64]) -> PyResult<T>,
) -> PyResult<T> {
    let mut rw = out.readwrite();
    let y = rw
        .as_slice_mut()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    f(y)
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
    m.add_function(wrap_pyfunction!(kp::kp_operators, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_new, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_state, m)?)?;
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
    m.add_function(wrap_pyfunction!(creep::creep_on_output, m)?)?;
    m.add_function(wrap_pyfunction!(limits::delay_new, m)?)?;
    m.add_function(wrap_pyfunction!(limits::delay_samples, m)?)?;
    m.add_function(wrap_pyfunction!(state::lazy_state, m)?)?;
    m.add_function(wrap_pyfunction!(state::register_state_base, m)?)?;
    m.add_class::<online::PyOnlineFit>()?;
    m.add_class::<online::PyAdaptive>()?;
    m.add_class::<PyModel>()?;
    m.add_class::<stream::PyStream>()?;
    m.add_class::<bank::PyBank>()?;
    m.add_class::<stage::PyStage>()?;
    m.add_class::<stage::PyStageStream>()?;
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
