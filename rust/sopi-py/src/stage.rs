//! The binding of the simulated stage (sopi-core's `stage.rs`).

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use sopi_core::stage::{self, Stage, StageOptions, StageStream};

use crate::{fill, output, owned, slice, value_error};

/// The options of a simulated stage, checked once.
#[pyclass(module = "sopi._core", name = "Stage", frozen)]
pub(crate) struct PyStage {
    options: StageOptions,
}

#[pymethods]
impl PyStage {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (d, alpha, beta, gamma, resonance, damping, noise, sensor_offset,
        amplifier_gain, saturation, bandwidth, creep, quadratic, creep_times))]
    fn new(
        d: f64,
        alpha: f64,
        beta: f64,
        gamma: f64,
        resonance: f64,
        damping: f64,
        noise: f64,
        sensor_offset: f64,
        amplifier_gain: f64,
        saturation: Option<(f64, f64)>,
        bandwidth: Option<f64>,
        creep: f64,
        quadratic: f64,
        creep_times: Vec<f64>,
    ) -> PyResult<Self> {
        let options = StageOptions {
            d,
            alpha,
            beta,
            gamma,
            resonance,
            damping,
            noise,
            sensor_offset,
            amplifier_gain,
            saturation,
            bandwidth,
            creep,
            quadratic,
            creep_times,
        };
        options.check().map_err(value_error)?;
        Ok(Self { options })
    }

    /// The displacement for `v` at `fs` Hz from rest, noise seeded with `seed`.
    fn measure<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        fs: f64,
        seed: u64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = owned(&v, "v")?;
        let options = &self.options;
        let y = py
            .detach(|| stage::measure(options, fs, seed, &v))
            .map_err(value_error)?;
        let out = output(py, y.len())?;
        fill(&out, |o| {
            o.copy_from_slice(&y);
            Ok(())
        })?;
        Ok(out)
    }

    /// The stage sampled at `fs` Hz, from rest, noise seeded with `seed`.
    fn stream(&self, fs: f64, seed: u64) -> PyResult<PyStageStream> {
        let stage = Stage::new(&self.options, fs).map_err(value_error)?;
        Ok(PyStageStream {
            inner: StageStream::new(stage, seed),
        })
    }
}

/// A stage with its state.
#[pyclass(module = "sopi._core", name = "StageStream")]
pub(crate) struct PyStageStream {
    inner: StageStream,
}

#[pymethods]
impl PyStageStream {
    /// One voltage sample (a real number, not a bool) in, one displacement out.
    fn step(&mut self, v: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = crate::args::real(v, "v")?;
        self.inner.step(x).map_err(value_error)
    }

    fn process<'py>(
        &mut self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = slice(&v, "block")?;
        let out = output(py, v.len())?;
        let inner = &mut self.inner;
        fill(&out, |y| inner.process(v, y).map_err(value_error))?;
        Ok(out)
    }

    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.state())
    }

    fn set_state(&mut self, state: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        self.inner
            .set_state(slice(&state, "state")?)
            .map_err(value_error)
    }

    #[getter]
    fn fs(&self) -> f64 {
        self.inner.stage().fs()
    }
}
