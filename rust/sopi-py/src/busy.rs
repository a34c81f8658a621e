//! Borrowing a Python object's Rust value for a call, with a message that says why it
//! failed: a block call on another thread holds it (with the GIL released), where pyo3
//! says only "Already borrowed".

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::pyclass::boolean_struct::False;
use pyo3::PyClass;

/// The value, mutably; `message` names the object and the fix where another thread
/// holds it.
pub(crate) fn mutable<'py, T: PyClass<Frozen = False>>(
    slf: &Bound<'py, T>,
    message: &'static str,
) -> PyResult<PyRefMut<'py, T>> {
    slf.try_borrow_mut()
        .map_err(|_| PyRuntimeError::new_err(message))
}

/// The value, shared, as `mutable`.
pub(crate) fn shared<'py, T: PyClass>(
    slf: &Bound<'py, T>,
    message: &'static str,
) -> PyResult<PyRef<'py, T>> {
    slf.try_borrow()
        .map_err(|_| PyRuntimeError::new_err(message))
}
