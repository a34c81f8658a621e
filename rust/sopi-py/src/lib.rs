//! The Python binding of sopi-core, compiled as `sopi._core`.
//!
//! Thin on purpose: convert arrays, release the GIL around the loops, turn core errors
//! into `ValueError`. Every formula lives in sopi-core; the public API is in `python/sopi`.

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use sopi_core::{BoucWen, Hysteresis, Model, PlayModel, Series, StopModel, Stream, Tolerance};

mod generalized;
mod kp;
mod modified;
mod preisach;
mod rate;

/// An output array and the final state.
pub(crate) type WithState<'py, T> = (Bound<'py, T>, Bound<'py, PyArray1<f64>>);

/// Outputs and final states of many channels, both channels first.
type WithState2<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// A bank's outputs and final states.
type WithStates<'py> = (Bound<'py, PyArray2<f64>>, Vec<Bound<'py, PyArray1<f64>>>);

// The core's error variants as Python exceptions, all subclasses of ValueError (what a
// user already catches); `sopi` exports them.
pyo3::create_exception!(
    sopi._core,
    NonFiniteError,
    PyValueError,
    "A NaN or infinite value where a finite one is needed."
);
pyo3::create_exception!(
    sopi._core,
    LengthMismatchError,
    PyValueError,
    "Arrays whose lengths must agree do not."
);
pyo3::create_exception!(
    sopi._core,
    NotInvertibleError,
    PyValueError,
    "A model without an inverse (no compensator exists)."
);
pyo3::create_exception!(
    sopi._core,
    ParameterError,
    PyValueError,
    "A model parameter outside its admissible set."
);
pyo3::create_exception!(
    sopi._core,
    IdentificationError,
    PyValueError,
    "Measurement data that cannot determine the model."
);

/// A core error as the Python exception of its kind.
pub(crate) fn value_error(e: sopi_core::Error) -> PyErr {
    use sopi_core::Error as E;
    let msg = e.to_string();
    match e {
        E::NonFinite { .. } => NonFiniteError::new_err(msg),
        E::LengthMismatch { .. } => LengthMismatchError::new_err(msg),
        E::NotInvertible { .. } => NotInvertibleError::new_err(msg),
        E::NotIncreasing { .. } | E::ThresholdOutOfRange { .. } | E::InvalidParameter { .. } => {
            ParameterError::new_err(msg)
        }
    }
}

/// A borrowed slice of a 1-D float64 array; a non-contiguous array is an error, never a
/// panic (the Python layer makes inputs contiguous first).
pub(crate) fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a contiguous array")))
}

/// A new 1-D float64 array from numpy's allocator, left uninitialised: the kernels write
/// every element before it is returned (on error it is dropped unseen). numpy's
/// allocator reuses freed blocks, which spares a large output its page faults.
fn output(py: Python<'_>, len: usize) -> Bound<'_, PyArray1<f64>> {
    // SAFETY: callers fill all `len` elements before the array reaches Python.
    unsafe { PyArray1::<f64>::new(py, [len], false) }
}

/// Any core model.
#[pyclass(frozen, module = "sopi._core", name = "Model")]
pub(crate) struct PyModel {
    pub(crate) inner: Model,
}

impl PyModel {
    pub(crate) fn wrap(inner: Model) -> Self {
        Self { inner }
    }

    fn play(&self) -> PyResult<&PlayModel> {
        match &self.inner {
            Model::Play(m) => Ok(m),
            _ => Err(PyTypeError::new_err("not a play model")),
        }
    }

    fn stop(&self) -> PyResult<&StopModel> {
        match &self.inner {
            Model::Stop(m) => Ok(m),
            _ => Err(PyTypeError::new_err("not a stop model")),
        }
    }

    /// The state to start from: a copy of `state`, or the zero state.
    fn start_state(&self, state: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Vec<f64>> {
        match state {
            Some(s) => Ok(slice(&s, "state")?.to_vec()),
            None => Ok(self.inner.zero_state()),
        }
    }

    /// (thresholds, weights, q) of a play or stop model.
    fn parts(&self) -> PyResult<(&[f64], &[f64], f64)> {
        match &self.inner {
            Model::Play(m) => Ok((m.thresholds(), m.weights(), m.q())),
            Model::Stop(m) => Ok((m.thresholds(), m.weights(), m.q())),
            _ => Err(PyTypeError::new_err("this model has no thresholds")),
        }
    }
}

#[pymethods]
impl PyModel {
    #[staticmethod]
    fn new_play(
        thresholds: PyReadonlyArray1<'_, f64>,
        weights: PyReadonlyArray1<'_, f64>,
        q: f64,
    ) -> PyResult<Self> {
        let r = slice(&thresholds, "thresholds")?.to_vec();
        let p = slice(&weights, "weights")?.to_vec();
        let m = PlayModel::new(r, p, q).map_err(value_error)?;
        Ok(Self::wrap(Model::Play(m)))
    }

    #[staticmethod]
    fn new_stop(
        thresholds: PyReadonlyArray1<'_, f64>,
        weights: PyReadonlyArray1<'_, f64>,
        q: f64,
    ) -> PyResult<Self> {
        let s = slice(&thresholds, "thresholds")?.to_vec();
        let g = slice(&weights, "weights")?.to_vec();
        let m = StopModel::new(s, g, q).map_err(value_error)?;
        Ok(Self::wrap(Model::Stop(m)))
    }

    #[staticmethod]
    fn new_series(stages: Vec<Bound<'_, PyModel>>) -> PyResult<Self> {
        let stages = stages.iter().map(|m| m.get().inner.clone()).collect();
        let m = Series::new(stages).map_err(value_error)?;
        Ok(Self::wrap(Model::Series(m)))
    }

    #[staticmethod]
    fn play_exponential(sigma: f64, alpha: f64, beta: f64, q: f64, n: usize) -> PyResult<Self> {
        let m = PlayModel::exponential(sigma, alpha, beta, q, n).map_err(value_error)?;
        Ok(Self::wrap(Model::Play(m)))
    }

    #[staticmethod]
    fn stop_exponential(sigma: f64, alpha: f64, beta: f64, n: usize, q: f64) -> PyResult<Self> {
        let m = StopModel::exponential(sigma, alpha, beta, n, q).map_err(value_error)?;
        Ok(Self::wrap(Model::Stop(m)))
    }

    #[staticmethod]
    fn new_bouc_wen(d: f64, alpha: f64, beta: f64, gamma: f64) -> PyResult<Self> {
        let m = BoucWen::new(d, alpha, beta, gamma).map_err(value_error)?;
        Ok(Self::wrap(Model::BoucWen(m)))
    }

    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind()
    }

    fn thresholds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_slice(py, self.parts()?.0))
    }

    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_slice(py, self.parts()?.1))
    }

    fn q(&self) -> PyResult<f64> {
        Ok(self.parts()?.2)
    }

    /// The stages of a series, first-acting first.
    fn stages(&self) -> PyResult<Vec<PyModel>> {
        match &self.inner {
            Model::Series(s) => Ok(s.stages().iter().cloned().map(Self::wrap).collect()),
            _ => Err(PyTypeError::new_err("not a series")),
        }
    }

    #[getter]
    fn state_len(&self) -> usize {
        self.inner.state_len()
    }

    /// The state before the first sample, in the core's layout.
    fn zero_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.zero_state().into_pyarray(py)
    }

    /// Check a state of this model in full (length, finiteness, internal consistency).
    fn check_state(&self, state: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        self.inner
            .check_state(slice(&state, "state")?)
            .map_err(value_error)
    }

    /// (y, next state) for one input sample from `state`, which is left as it is.
    fn step<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f64>,
        x: f64,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>)> {
        let mut st = slice(&state, "state")?.to_vec();
        let y = self.inner.step(&mut st, x).map_err(value_error)?;
        self.inner.sync_state(&mut st);
        Ok((y, st.into_pyarray(py)))
    }

    /// (y, final state) for the input `v` from `state` (`None`: the zero state).
    #[pyo3(signature = (v, state=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        state: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<WithState<'py, PyArray1<f64>>> {
        let v = slice(&v, "input")?;
        let mut state = self.start_state(state)?;
        let out = output(py, v.len());
        {
            let mut rw = out.readwrite();
            let y = rw
                .as_slice_mut()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            py.detach(|| self.inner.simulate_into(v, &mut state, y))
                .map_err(value_error)?;
        }
        Ok((out, state.into_pyarray(py)))
    }

    /// Every channel of `v` (channels x samples, C-contiguous) from its own state
    /// (channels x state_len; `None`: zero states), in parallel threads without the GIL.
    #[pyo3(signature = (v, states=None))]
    fn simulate_channels<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray2<'py, f64>,
        states: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<WithState2<'py>> {
        let (channels, samples) = (v.shape()[0], v.shape()[1]);
        let v = v
            .as_slice()
            .map_err(|_| PyValueError::new_err("input must be a C-contiguous array"))?;
        let len = self.inner.state_len();
        let mut st = match states {
            Some(s) => s
                .as_slice()
                .map_err(|_| PyValueError::new_err("states must be a C-contiguous array"))?
                .to_vec(),
            None => self.inner.zero_state().repeat(channels),
        };
        let mut y = vec![0.0; v.len()];
        py.detach(|| {
            sopi_core::channels::simulate_channels(
                &self.inner,
                v,
                (channels, samples),
                &mut st,
                &mut y,
            )
        })
        .map_err(value_error)?;
        let y = Array2::from_shape_vec((channels, samples), y)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let st = Array2::from_shape_vec((channels, len), st)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((y.into_pyarray(py), st.into_pyarray(py)))
    }

    /// (operator outputs of shape (len(v), n), final state).
    #[pyo3(signature = (v, state=None))]
    fn operators<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        state: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<WithState<'py, PyArray2<f64>>> {
        let v = slice(&v, "input")?;
        let mut state = self.start_state(state)?;
        let n = self.parts()?.0.len();
        let mut out = vec![0.0; v.len() * n];
        py.detach(|| match &self.inner {
            Model::Play(m) => m.operators_into(v, &mut state, &mut out),
            Model::Stop(m) => m.operators_into(v, &mut state, &mut out),
            _ => unreachable!("parts() accepts play and stop models only"),
        })
        .map_err(value_error)?;
        let out = Array2::from_shape_vec((v.len(), n), out)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((out.into_pyarray(py), state.into_pyarray(py)))
    }

    /// The initial loading curve at each x (2.18-2.25).
    fn initial_loading<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = slice(&x, "x")?;
        sopi_core::check::finite("x", x).map_err(value_error)?;
        let y: Vec<f64> = match &self.inner {
            Model::Play(m) => x.iter().map(|&a| m.initial_loading(a)).collect(),
            Model::Stop(m) => x.iter().map(|&a| m.initial_loading(a)).collect(),
            _ => return Err(PyTypeError::new_err("this model has no shape function")),
        };
        Ok(y.into_pyarray(py))
    }

    fn inverse(&self) -> PyResult<Self> {
        let m = self.play()?.inverse().map_err(value_error)?;
        Ok(Self::wrap(Model::Play(m)))
    }

    /// The compensator (closed form, or the core's solver to `tol` within `max_iter`
    /// refinement steps).
    #[pyo3(signature = (tol=0.0, max_iter=100))]
    fn compensator(&self, tol: f64, max_iter: u32) -> PyResult<Self> {
        let tol = Tolerance::new(tol, max_iter).map_err(value_error)?;
        Ok(Self::wrap(
            self.inner.compensator(tol).map_err(value_error)?,
        ))
    }

    /// The stated accuracy of this model as a compensator (0: exact to rounding).
    #[getter]
    fn accuracy(&self) -> f64 {
        self.inner.accuracy()
    }

    /// (d, alpha, beta, gamma) of a Bouc-Wen model or of its inverse.
    fn bouc_wen_parameters(&self) -> PyResult<(f64, f64, f64, f64)> {
        let m = match &self.inner {
            Model::BoucWen(m) => m,
            Model::BoucWenInverse(m) => m.plant(),
            _ => return Err(PyTypeError::new_err("not a Bouc-Wen model")),
        };
        Ok((m.d(), m.alpha(), m.beta(), m.gamma()))
    }

    fn as_stop(&self) -> PyResult<Self> {
        Ok(Self::wrap(Model::Stop(self.play()?.as_stop())))
    }

    fn as_play(&self) -> PyResult<Self> {
        Ok(Self::wrap(Model::Play(self.stop()?.as_play())))
    }

    /// A stream from `state` (`None`: the zero state).
    #[pyo3(signature = (state=None))]
    fn stream(&self, state: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<PyStream> {
        let state = state
            .map(|s| slice(&s, "state").map(<[f64]>::to_vec))
            .transpose()?;
        let inner = Stream::new(self.inner.clone(), state).map_err(value_error)?;
        Ok(PyStream { inner })
    }
}

/// Models, one per channel, run in parallel threads without the GIL.
#[pyclass(frozen, module = "sopi._core", name = "Bank")]
struct PyBank {
    models: Vec<Model>,
}

#[pymethods]
impl PyBank {
    #[new]
    fn new(models: Vec<Bound<'_, PyModel>>) -> Self {
        Self {
            models: models.iter().map(|m| m.get().inner.clone()).collect(),
        }
    }

    fn zero_states<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray1<f64>>> {
        self.models
            .iter()
            .map(|m| m.zero_state().into_pyarray(py))
            .collect()
    }

    /// (y of shape channels x samples, final states) for `v` (channels x samples).
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray2<'py, f64>,
        states: Vec<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<WithStates<'py>> {
        let (channels, samples) = (v.shape()[0], v.shape()[1]);
        let v = v
            .as_slice()
            .map_err(|_| PyValueError::new_err("input must be a C-contiguous array"))?;
        let mut st = states
            .iter()
            .map(|s| slice(s, "state").map(<[f64]>::to_vec))
            .collect::<PyResult<Vec<_>>>()?;
        let mut y = vec![0.0; v.len()];
        py.detach(|| sopi_core::channels::simulate_bank(&self.models, v, samples, &mut st, &mut y))
            .map_err(value_error)?;
        let y = Array2::from_shape_vec((channels, samples), y)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((
            y.into_pyarray(py),
            st.into_iter().map(|s| s.into_pyarray(py)).collect(),
        ))
    }
}

/// A model with its state, for per-sample loops.
#[pyclass(module = "sopi._core", name = "Stream")]
struct PyStream {
    inner: Stream<Model>,
}

#[pymethods]
impl PyStream {
    fn step(&mut self, x: f64) -> PyResult<f64> {
        self.inner.step(x).map_err(value_error)
    }

    fn process<'py>(
        &mut self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = slice(&v, "input")?;
        let mut y = vec![0.0; v.len()];
        let inner = &mut self.inner;
        py.detach(|| inner.process(v, &mut y))
            .map_err(value_error)?;
        Ok(y.into_pyarray(py))
    }

    fn get_state<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.state())
    }

    fn set_state(&mut self, state: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        self.inner
            .set_state(slice(&state, "state")?)
            .map_err(value_error)
    }
}

/// The portable dense kernel alone (no AVX2, no memory stack), from the zero state: the
/// scalar baseline of `benches/compare.py`, built only with the `bench` feature (not part of
/// the wheel's API).
#[cfg(feature = "bench")]
#[pyfunction]
fn simulate_portable<'py>(
    py: Python<'py>,
    thresholds: PyReadonlyArray1<'py, f64>,
    weights: PyReadonlyArray1<'py, f64>,
    q: f64,
    v: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = PlayModel::new(
        slice(&thresholds, "thresholds")?.to_vec(),
        slice(&weights, "weights")?.to_vec(),
        q,
    )
    .map_err(value_error)?;
    let v = slice(&v, "input")?;
    sopi_core::check::finite("input", v).map_err(value_error)?;
    let mut z = vec![0.0; m.n()];
    let mut y = vec![0.0; v.len()];
    py.detach(|| {
        sopi_core::kernel::run_portable::<false>(m.thresholds(), m.weights(), q, &mut z, v, &mut y)
    });
    Ok(y.into_pyarray(py))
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
    m.add_function(wrap_pyfunction!(simulate_portable, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_new, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_tolerance, m)?)?;
    m.add_function(wrap_pyfunction!(kp::kp_operators, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_new, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_state, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_tolerance, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_relays, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_runs, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::preisach_gram, m)?)?;
    m.add_function(wrap_pyfunction!(preisach::gram_factor, m)?)?;
    m.add_function(wrap_pyfunction!(modified::new_modified, m)?)?;
    m.add_function(wrap_pyfunction!(modified::modified_parts, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_eval, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_inverse, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_slopes, m)?)?;
    m.add_function(wrap_pyfunction!(modified::dead_zone_design, m)?)?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyStream>()?;
    m.add_class::<PyBank>()?;
    let py = m.py();
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    m.add("LengthMismatchError", py.get_type::<LengthMismatchError>())?;
    m.add("NotInvertibleError", py.get_type::<NotInvertibleError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("IdentificationError", py.get_type::<IdentificationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
