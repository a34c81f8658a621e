//! States as bytes: the fast path of `Model.step`, `Model.output` and `Stream.state`.
//!
//! A state object that a model builds from the core holds the core's flat layout as an
//! immutable `bytes` (`_raw`) and the model it came from (`_src`); its per-family
//! attributes (`.z`, `.w`, nested states) are built from the bytes on first use
//! (python/sopi/_state.py). Building one here, without running Python code, is what
//! makes a step from Python cost little more than the call itself.

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyType};
use pyo3::{ffi, intern};

/// `sopi._state.State`, the base of every state class (registered once on import).
static STATE_BASE: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Register the base class of the state classes `new_state` may build.
#[pyfunction]
pub(crate) fn register_state_base(py: Python<'_>, base: Py<PyType>) -> PyResult<()> {
    let _ = STATE_BASE.set(py, base);
    Ok(())
}

/// The core's flat state from its bytes (native-endian float64, as numpy reads them).
pub(crate) fn from_bytes(raw: &[u8]) -> PyResult<Vec<f64>> {
    if raw.len() % 8 != 0 {
        return Err(PyValueError::new_err(format!(
            "a state's bytes must hold float64 values, got {} bytes",
            raw.len()
        )));
    }
    let mut out =
        sopi_core::alloc::with_capacity("state", raw.len() / 8).map_err(crate::value_error)?;
    out.extend(
        raw.chunks_exact(8)
            .map(|c| f64::from_ne_bytes(c.try_into().expect("chunks of 8"))),
    );
    Ok(out)
}

/// The bytes of a flat state.
pub(crate) fn to_bytes<'py>(py: Python<'py>, state: &[f64]) -> PyResult<Bound<'py, PyBytes>> {
    PyBytes::new_with(py, state.len() * 8, |buf| {
        for (c, x) in buf.chunks_exact_mut(8).zip(state) {
            c.copy_from_slice(&x.to_ne_bytes());
        }
        Ok(())
    })
}

/// An instance of the state class `cls` (a subclass of `sopi._state.State`) holding
/// `raw` and `src`, made as `object.__new__(cls)` makes it and filled through the slots'
/// descriptors (the class's `__setattr__` refuses every write, which is the point).
pub(crate) fn new_state<'py>(
    py: Python<'py>,
    cls: &Bound<'py, PyType>,
    raw: &Bound<'py, PyBytes>,
    src: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let base = STATE_BASE
        .get(py)
        .ok_or_else(|| PyTypeError::new_err("the state classes are not registered"))?;
    if !cls.is_subclass(base.bind(py))? {
        return Err(PyTypeError::new_err(format!(
            "{} is not a sopi state class",
            cls.name()?
        )));
    }
    // SAFETY: `cls` is a live type object; tp_alloc returns a new reference with every
    // slot empty (or null with an exception set), which `from_owned_ptr_or_err` takes.
    let obj = unsafe {
        let tp = cls.as_type_ptr();
        let alloc = ffi::PyType_GetSlot(tp, ffi::Py_tp_alloc);
        let obj = if alloc.is_null() {
            ffi::PyType_GenericAlloc(tp, 0)
        } else {
            let alloc: ffi::allocfunc = std::mem::transmute(alloc);
            alloc(tp, 0)
        };
        Bound::from_owned_ptr_or_err(py, obj)?
    };
    for (name, value) in [
        (intern!(py, "_raw"), raw.as_any()),
        (intern!(py, "_src"), src),
    ] {
        // SAFETY: three live objects; the generic setter finds the slot's descriptor in
        // the type and stores a new reference to `value` (-1 with an exception set when
        // the class has no such slot).
        let rc =
            unsafe { ffi::PyObject_GenericSetAttr(obj.as_ptr(), name.as_ptr(), value.as_ptr()) };
        if rc != 0 {
            return Err(PyErr::take(py).unwrap_or_else(|| {
                PyTypeError::new_err("a state class must have the slots _raw and _src")
            }));
        }
    }
    Ok(obj)
}

/// `new_state` from Python: a state of class `cls` from the bytes `raw` of model `src`.
#[pyfunction]
pub(crate) fn lazy_state<'py>(
    py: Python<'py>,
    cls: &Bound<'py, PyType>,
    raw: &Bound<'py, PyBytes>,
    src: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    new_state(py, cls, raw, src)
}
