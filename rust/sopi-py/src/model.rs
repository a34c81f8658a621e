//! `sopi._core.Model`: any model of the core, with the protocol every family shares
//! (simulate, channels, states, step, stream, compensator) and the play and stop models'
//! own methods (thresholds, operators, inverse, as_stop/as_play).

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyType};
use sopi_core::{BoucWen, Hysteresis, Model, PlayModel, Series, StopModel, Stream, Tolerance};

use crate::errors::value_error;
use crate::stream::PyStream;
use crate::{fill, output, output2, owned, shared, slice, WithState, WithState2};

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

    /// The state to start from: a copy of `state` (a run changes only the copy, which an
    /// error drops), or the zero state.
    fn start_state(&self, state: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Vec<f64>> {
        match state {
            Some(s) => sopi_core::alloc::copy("state", slice(&s, "state")?).map_err(value_error),
            None => Ok(self.inner.zero_state()),
        }
    }

    /// The flat state from its bytes (`None`: the zero state), unchecked.
    fn state_of(&self, state: Option<&[u8]>) -> PyResult<Vec<f64>> {
        match state {
            Some(raw) => crate::state::from_bytes(raw),
            None => Ok(self.inner.zero_state()),
        }
    }

    /// The one-step output from `state` (checked, with `x`), the state left as it is.
    fn peek_checked(&self, state: &[f64], x: f64) -> PyResult<f64> {
        self.inner.check_state(state).map_err(value_error)?;
        sopi_core::check::finite_scalar("input sample", x).map_err(value_error)?;
        let y = self.inner.peek(state, x);
        sopi_core::check::outputs(&[y], 0).map_err(value_error)?;
        Ok(y)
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
        let r = owned(&thresholds, "thresholds")?;
        let p = owned(&weights, "weights")?;
        let m = PlayModel::new(r, p, q).map_err(value_error)?;
        Ok(Self::wrap(Model::Play(m)))
    }

    #[staticmethod]
    fn new_stop(
        thresholds: PyReadonlyArray1<'_, f64>,
        weights: PyReadonlyArray1<'_, f64>,
        q: f64,
    ) -> PyResult<Self> {
        let s = owned(&thresholds, "thresholds")?;
        let g = owned(&weights, "weights")?;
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
        let mut st =
            sopi_core::alloc::copy("state", slice(&state, "state")?).map_err(value_error)?;
        let y = self.inner.step(&mut st, x).map_err(value_error)?;
        self.inner.sync_state(&mut st);
        Ok((y, st.into_pyarray(py)))
    }

    /// `step` on a state's bytes (`None`: the zero state), the next state built as an
    /// instance of the state class `cls` of the model `src` (state.rs): the fast path of
    /// `Model.step`.
    fn step_state<'py>(
        &self,
        py: Python<'py>,
        state: Option<&[u8]>,
        x: f64,
        cls: &Bound<'py, PyType>,
        src: &Bound<'py, PyAny>,
    ) -> PyResult<(f64, Bound<'py, PyAny>)> {
        let mut st = self.state_of(state)?;
        let y = self.inner.step(&mut st, x).map_err(value_error)?;
        self.inner.sync_state(&mut st);
        let raw = crate::state::to_bytes(py, &st)?;
        Ok((y, crate::state::new_state(py, cls, &raw, src)?))
    }

    /// The output for the next sample `x` from a state's bytes (`None`: the zero
    /// state), the state left as it is: `step`'s y without the next state.
    fn output_state(&self, state: Option<&[u8]>, x: f64) -> PyResult<f64> {
        let st = self.state_of(state)?;
        self.peek_checked(&st, x)
    }

    /// `output_state` for each sample of `x`, every one from the same state.
    fn outputs_state<'py>(
        &self,
        py: Python<'py>,
        state: Option<&[u8]>,
        x: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let st = self.state_of(state)?;
        self.inner.check_state(&st).map_err(value_error)?;
        let x = slice(&x, "x")?;
        sopi_core::check::finite("x", x).map_err(value_error)?;
        let out = output(py, x.len())?;
        fill(&out, |y| {
            for (o, &a) in y.iter_mut().zip(x) {
                *o = self.inner.peek(&st, a);
            }
            sopi_core::check::outputs(y, 0).map_err(value_error)
        })?;
        Ok(out)
    }

    /// The state's bytes as an instance of `cls` of the model `src`, checked in full.
    fn state_object<'py>(
        &self,
        py: Python<'py>,
        raw: &Bound<'py, PyBytes>,
        cls: &Bound<'py, PyType>,
        src: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let st = crate::state::from_bytes(raw.as_bytes())?;
        self.inner.check_state(&st).map_err(value_error)?;
        crate::state::new_state(py, cls, raw, src)
    }

    /// (y, final state) for the input `v` from `state` (`None`: the zero state).
    #[pyo3(signature = (v, state=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        state: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<WithState<'py, PyArray1<f64>>> {
        let src = shared(&v, "input")?;
        let mut state = self.start_state(state)?;
        let out = output(py, src.len)?;
        fill(&out, |y| {
            py.detach(|| sopi_core::simulate_source(&self.inner, &src, &mut state, y))
                .map_err(value_error)
        })?;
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
        let src = shared(&v, "input")?;
        let len = self.inner.state_len();
        let st_len = sopi_core::alloc::product("states", channels, len).map_err(value_error)?;
        let mut st = match states {
            Some(s) => {
                let s = s
                    .as_slice()
                    .map_err(|_| PyValueError::new_err("states must be a C-contiguous array"))?;
                sopi_core::alloc::copy("states", s).map_err(value_error)?
            }
            None => {
                let zero = self.inner.zero_state();
                let mut all =
                    sopi_core::alloc::with_capacity("states", st_len).map_err(value_error)?;
                if !zero.is_empty() {
                    // (a stateless model needs no loop over a billion empty channels)
                    for _ in 0..channels {
                        all.extend_from_slice(&zero);
                    }
                }
                all
            }
        };
        let y = output2(py, channels, samples)?;
        fill(&y, |out| {
            py.detach(|| {
                sopi_core::channels::simulate_channels_from(
                    &self.inner,
                    &src,
                    (channels, samples),
                    &mut st,
                    out,
                )
            })
            .map_err(value_error)
        })?;
        let st = Array2::from_shape_vec((channels, len), st)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((y, st.into_pyarray(py)))
    }

    /// (operator outputs of shape (len(v), n), final state).
    #[pyo3(signature = (v, state=None))]
    fn operators<'py>(
        &self,
        py: Python<'py>,
        v: PyReadonlyArray1<'py, f64>,
        state: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<WithState<'py, PyArray2<f64>>> {
        let v = owned(&v, "input")?;
        let mut state = self.start_state(state)?;
        let n = self.parts()?.0.len();
        sopi_core::alloc::product("operator outputs", v.len(), n).map_err(value_error)?;
        let out = output2(py, v.len(), n)?;
        fill(&out, |o| {
            py.detach(|| match &self.inner {
                Model::Play(m) => m.operators_into(&v, &mut state, o),
                Model::Stop(m) => m.operators_into(&v, &mut state, o),
                _ => Err(sopi_core::Error::InvalidParameter {
                    what: "model",
                    reason: "only play and stop models have operators".into(),
                }),
            })
            .map_err(value_error)
        })?;
        Ok((out, state.into_pyarray(py)))
    }

    /// The initial loading curve at each x (2.18-2.25).
    fn initial_loading<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = slice(&x, "x")?;
        sopi_core::check::finite("x", x).map_err(value_error)?;
        let loading = |a: f64| match &self.inner {
            Model::Play(m) => Ok(m.initial_loading(a)),
            Model::Stop(m) => Ok(m.initial_loading(a)),
            _ => Err(PyTypeError::new_err("this model has no shape function")),
        };
        loading(0.0)?;
        let out = output(py, x.len())?;
        fill(&out, |y| {
            for (o, &a) in y.iter_mut().zip(x) {
                *o = loading(a)?;
            }
            sopi_core::check::outputs(y, 0).map_err(value_error)
        })?;
        Ok(out)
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

    /// (tol, max_iter) of a compensator whose model the core's solver inverts (or of a
    /// creep compensator whose hysteresis part it inverts); `None` for the others.
    fn solver_tolerance(&self) -> Option<(f64, u32)> {
        self.inner.tolerance().map(|t| (t.abs, t.max_iter))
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
        let m = self.play()?.as_stop().map_err(value_error)?;
        Ok(Self::wrap(Model::Stop(m)))
    }

    fn as_play(&self) -> PyResult<Self> {
        let m = self.stop()?.as_play().map_err(value_error)?;
        Ok(Self::wrap(Model::Play(m)))
    }

    /// A stream from `state` (`None`: the zero state).
    #[pyo3(signature = (state=None))]
    fn stream(&self, state: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<PyStream> {
        let state = state
            .map(|s| slice(&s, "state").map(<[f64]>::to_vec))
            .transpose()?;
        let inner = Stream::new(self.inner.clone(), state).map_err(value_error)?;
        Ok(PyStream { inner, owner: None })
    }
}
