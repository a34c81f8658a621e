//! The binding of online identification and the adaptive compensator (sopi-core's
//! `online.rs`, `adaptive.rs`).

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use sopi_core::{AdaptiveInverse, Model, OnlineFit};

use crate::{owned, slice, value_error, PyModel};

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
    fn update(&mut self, v: f64, y: f64) -> PyResult<f64> {
        self.inner.update(v, y).map_err(value_error)
    }

    /// A block; the a priori prediction errors.
    fn update_block<'py>(
        &mut self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (v, y) = (slice(&v, "v")?, slice(&y, "y")?);
        let mut e = vec![0.0; v.len()];
        let inner = &mut self.inner;
        py.detach(|| inner.update_block(v, y, &mut e))
            .map_err(value_error)?;
        Ok(PyArray1::from_vec(py, e))
    }

    /// The current model.
    fn model(&self) -> PyResult<PyModel> {
        Ok(PyModel::wrap(Model::Play(
            self.inner.model().map_err(value_error)?,
        )))
    }

    fn slopes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.slopes())
    }

    #[getter]
    fn output_offset(&self) -> f64 {
        self.inner.output_offset()
    }

    #[getter]
    fn input_offset(&self) -> Option<f64> {
        self.inner.input_offset()
    }

    #[getter]
    fn samples(&self) -> u64 {
        self.inner.samples()
    }

    #[getter]
    fn covariance_trace(&self) -> f64 {
        self.inner.covariance_trace()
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

    fn set_model(&mut self, slopes: PyReadonlyArray1<'_, f64>, output_offset: f64) -> PyResult<()> {
        self.inner
            .set_model(slice(&slopes, "slopes")?, output_offset)
            .map_err(value_error)
    }

    fn step(&mut self, target: &Bound<'_, PyAny>) -> PyResult<f64> {
        let target = crate::args::real(target, "y_desired")?;
        self.inner.step(target).map_err(value_error)
    }

    fn process<'py>(
        &mut self,
        py: Python<'py>,
        targets: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = slice(&targets, "targets")?;
        let mut c = vec![0.0; t.len()];
        let inner = &mut self.inner;
        py.detach(|| inner.process(t, &mut c))
            .map_err(value_error)?;
        Ok(PyArray1::from_vec(py, c))
    }
}
