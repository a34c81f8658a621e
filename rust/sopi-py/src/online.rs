//! The binding of online identification and the adaptive compensator (sopi-core's
//! `online.rs`, `adaptive.rs`).

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use sopi_core::{AdaptiveInverse, Model, OnlineFit};

use crate::{owned, slice, value_error, PyModel};

const FIT_BUSY: &str = "the online fit is in use by another thread (its update() of a block \
     is running): use it from one thread at a time";
const ADAPTIVE_BUSY: &str = "the adaptive compensator is in use by another thread (its \
     process() is running): use it from one thread at a time";

fn fit<'py>(slf: &Bound<'py, PyOnlineFit>) -> PyResult<PyRef<'py, PyOnlineFit>> {
    crate::busy::shared(slf, FIT_BUSY)
}

fn fit_mut<'py>(slf: &Bound<'py, PyOnlineFit>) -> PyResult<PyRefMut<'py, PyOnlineFit>> {
    crate::busy::mutable(slf, FIT_BUSY)
}

fn adaptive<'py>(slf: &Bound<'py, PyAdaptive>) -> PyResult<PyRefMut<'py, PyAdaptive>> {
    crate::busy::mutable(slf, ADAPTIVE_BUSY)
}

/// Recursive least squares of a play model's slopes.
#[pyclass(module = "sopi._core", name = "OnlineFit")]
pub(crate) struct PyOnlineFit {
    inner: OnlineFit,
}

#[pymethods]
impl PyOnlineFit {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (thresholds, forgetting, offset, slopes, output_offset, covariance, min_slope, input_offset=None))]
    fn new(
        thresholds: PyReadonlyArray1<'_, f64>,
        forgetting: f64,
        offset: bool,
        slopes: PyReadonlyArray1<'_, f64>,
        output_offset: f64,
        covariance: f64,
        min_slope: f64,
        input_offset: Option<f64>,
    ) -> PyResult<Self> {
        let inner = OnlineFit::new(
            owned(&thresholds, "thresholds")?,
            forgetting,
            offset,
            owned(&slopes, "slopes")?,
            output_offset,
            covariance,
            min_slope,
            input_offset,
        )
        .map_err(value_error)?;
        Ok(Self { inner })
    }

    /// One sample; the a priori prediction error.
    fn update(slf: &Bound<'_, Self>, v: f64, y: f64) -> PyResult<f64> {
        fit_mut(slf)?.inner.update(v, y).map_err(value_error)
    }

    /// A block; the a priori prediction errors.
    fn update_block<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (v, y) = (slice(&v, "v")?, slice(&y, "y")?);
        let mut e = vec![0.0; v.len()];
        let mut this = fit_mut(slf)?;
        let inner = &mut this.inner;
        py.detach(|| inner.update_block(v, y, &mut e))
            .map_err(value_error)?;
        Ok(PyArray1::from_vec(py, e))
    }

    /// The current model.
    fn model(slf: &Bound<'_, Self>) -> PyResult<PyModel> {
        Ok(PyModel::wrap(Model::Play(
            fit(slf)?.inner.model().map_err(value_error)?,
        )))
    }

    fn slopes<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_slice(py, fit(slf)?.inner.slopes()))
    }

    #[getter]
    fn output_offset(slf: &Bound<'_, Self>) -> PyResult<f64> {
        Ok(fit(slf)?.inner.output_offset())
    }

    #[getter]
    fn input_offset(slf: &Bound<'_, Self>) -> PyResult<Option<f64>> {
        Ok(fit(slf)?.inner.input_offset())
    }

    #[getter]
    fn samples(slf: &Bound<'_, Self>) -> PyResult<u64> {
        Ok(fit(slf)?.inner.samples())
    }

    #[getter]
    fn covariance_trace(slf: &Bound<'_, Self>) -> PyResult<f64> {
        Ok(fit(slf)?.inner.covariance_trace())
    }
}

/// The adaptive exact compensator.
#[pyclass(module = "sopi._core", name = "AdaptiveInverse")]
pub(crate) struct PyAdaptive {
    inner: AdaptiveInverse,
}

#[pymethods]
impl PyAdaptive {
    #[new]
    fn new(
        thresholds: PyReadonlyArray1<'_, f64>,
        slopes: PyReadonlyArray1<'_, f64>,
        input_offset: f64,
        output_offset: f64,
        lo: f64,
        hi: f64,
    ) -> PyResult<Self> {
        let inner = AdaptiveInverse::new(
            owned(&thresholds, "thresholds")?,
            slice(&slopes, "slopes")?,
            input_offset,
            output_offset,
            lo,
            hi,
        )
        .map_err(value_error)?;
        Ok(Self { inner })
    }

    fn set_model(
        slf: &Bound<'_, Self>,
        slopes: PyReadonlyArray1<'_, f64>,
        output_offset: f64,
    ) -> PyResult<()> {
        adaptive(slf)?
            .inner
            .set_model(slice(&slopes, "slopes")?, output_offset)
            .map_err(value_error)
    }

    fn step(slf: &Bound<'_, Self>, target: &Bound<'_, PyAny>) -> PyResult<f64> {
        let target = crate::args::real(target, "y_desired")?;
        adaptive(slf)?.inner.step(target).map_err(value_error)
    }

    fn process<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        targets: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = slice(&targets, "targets")?;
        let mut c = vec![0.0; t.len()];
        let mut this = adaptive(slf)?;
        let inner = &mut this.inner;
        py.detach(|| inner.process(t, &mut c))
            .map_err(value_error)?;
        Ok(PyArray1::from_vec(py, c))
    }
}
