//! `sopi._core.Stream`: a model of any family with its state, for per-sample loops.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyType};
use sopi_core::{Model, Stream};

use crate::errors::value_error;
use crate::slice;

/// A model with its state, for per-sample loops.
#[pyclass(module = "sopi._core", name = "Stream")]
pub(crate) struct PyStream {
    pub(crate) inner: Stream<Model>,
    /// The state class and the Python model of `state` (state.rs), set by `bind`.
    pub(crate) owner: Option<(Py<PyType>, Py<PyAny>)>,
}

/// The stream, borrowed for a call (see busy.rs).
fn busy<'py>(slf: &Bound<'py, PyStream>) -> PyResult<PyRefMut<'py, PyStream>> {
    crate::busy::mutable(
        slf,
        "the stream is in use by another thread (its process() is running): a stream \
         serves one thread at a time; give each thread its own, model.stream()",
    )
}

#[pymethods]
impl PyStream {
    fn step(slf: &Bound<'_, Self>, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = crate::args::real(x, "x")?;
        busy(slf)?.inner.step(x).map_err(value_error)
    }

    fn process<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = slice(&v, "input")?;
        let mut y = vec![0.0; v.len()];
        let mut this = busy(slf)?;
        let inner = &mut this.inner;
        py.detach(|| inner.process(v, &mut y))
            .map_err(value_error)?;
        Ok(y.into_pyarray(py))
    }

    fn get_state<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_slice(py, busy(slf)?.inner.state()))
    }

    /// Samples clipped so far by the command limits in the stream's model.
    #[getter]
    fn clipped(slf: &Bound<'_, Self>) -> PyResult<u64> {
        let mut this = busy(slf)?;
        let state = this.inner.state().to_vec();
        Ok(this.inner.model().clipped(&state) as u64)
    }

    /// Name the state class and the model whose states `state` builds.
    fn bind(&mut self, cls: Py<PyType>, src: Py<PyAny>) {
        self.owner = Some((cls, src));
    }

    /// The current state as a state object of the bound class (state.rs).
    #[getter]
    fn current<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut this = busy(slf)?;
        let Some((cls, src)) = &this.owner else {
            return Err(PyTypeError::new_err("the stream has no state class (bind)"));
        };
        let (cls, src) = (cls.bind(py).clone(), src.bind(py).clone());
        let raw = crate::state::to_bytes(py, this.inner.state())?;
        crate::state::new_state(py, &cls, &raw, &src)
    }

    /// Replace the state by one given as its bytes, after checking it in full.
    fn set_state_bytes(slf: &Bound<'_, Self>, raw: &Bound<'_, PyBytes>) -> PyResult<()> {
        let st = crate::state::from_bytes(raw.as_bytes())?;
        busy(slf)?.inner.set_state(&st).map_err(value_error)
    }

    fn set_state(slf: &Bound<'_, Self>, state: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        busy(slf)?
            .inner
            .set_state(slice(&state, "state")?)
            .map_err(value_error)
    }
}
