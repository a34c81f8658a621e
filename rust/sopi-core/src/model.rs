//! What every hysteresis model offers: a flat state, a per-sample step, and batch
//! evaluation into a caller's buffer (no allocation per sample).

use crate::bouc_wen::{BoucWen, BoucWenInverse};
use crate::check;
use crate::error::Result;
use crate::play::PlayModel;
use crate::series::Series;
use crate::stop::StopModel;

/// A rate-independent hysteresis model driven sample by sample.
///
/// The state is a flat `f64` slice whose layout each model documents; `zero_state` is
/// the state before the first sample (every operator output 0, previous input 0).
pub trait Hysteresis {
    /// Length of the state slice.
    fn state_len(&self) -> usize;

    /// The state is of the right length and finite.
    fn check_state(&self, state: &[f64]) -> Result<()>;

    /// One sample, without validation: the caller has checked the state and `x`.
    fn advance(&self, state: &mut [f64], x: f64) -> f64;

    /// Bring the state's documented part (the operator outputs) up to date after `run`
    /// or `advance`: kernels that keep a lazy representation write it out here.
    fn sync_state(&self, _state: &mut [f64]) {}

    /// The state before the first sample.
    fn zero_state(&self) -> Vec<f64> {
        vec![0.0; self.state_len()]
    }

    /// Batch kernel, without validation. Models override it with a faster loop.
    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        for (&x, out) in v.iter().zip(y.iter_mut()) {
            *out = self.advance(state, x);
        }
    }

    /// The output for the samples `v` from `state` (updated to the final state) into
    /// `y`. Nothing is changed when the input or the state is invalid.
    fn simulate_into(&self, v: &[f64], state: &mut [f64], y: &mut [f64]) -> Result<()> {
        self.check_state(state)?;
        check::length("output buffer", v.len(), y.len())?;
        check::finite("input", v)?;
        self.run(state, v, y);
        self.sync_state(state);
        Ok(())
    }

    /// The output for `v` from the zero state.
    fn simulate(&self, v: &[f64]) -> Result<Vec<f64>> {
        let mut state = self.zero_state();
        let mut y = vec![0.0; v.len()];
        self.simulate_into(v, &mut state, &mut y)?;
        Ok(y)
    }

    /// One validated sample: on error the state is left untouched.
    fn step(&self, state: &mut [f64], x: f64) -> Result<f64> {
        self.check_state(state)?;
        check::finite_scalar("input sample", x)?;
        Ok(self.advance(state, x))
    }
}

/// Any model of the core, for callers that hold models of several kinds (series, the
/// Python binding).
#[derive(Debug, Clone, PartialEq)]
pub enum Model {
    Play(PlayModel),
    Stop(StopModel),
    Series(Series),
    BoucWen(BoucWen),
    BoucWenInverse(BoucWenInverse),
}

impl Hysteresis for Model {
    fn state_len(&self) -> usize {
        match self {
            Model::Play(m) => m.state_len(),
            Model::Stop(m) => m.state_len(),
            Model::Series(m) => m.state_len(),
            Model::BoucWen(m) => m.state_len(),
            Model::BoucWenInverse(m) => m.state_len(),
        }
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        match self {
            Model::Play(m) => m.check_state(state),
            Model::Stop(m) => m.check_state(state),
            Model::Series(m) => m.check_state(state),
            Model::BoucWen(m) => m.check_state(state),
            Model::BoucWenInverse(m) => m.check_state(state),
        }
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        match self {
            Model::Play(m) => m.advance(state, x),
            Model::Stop(m) => m.advance(state, x),
            Model::Series(m) => m.advance(state, x),
            Model::BoucWen(m) => m.advance(state, x),
            Model::BoucWenInverse(m) => m.advance(state, x),
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        match self {
            Model::Play(m) => m.sync_state(state),
            Model::Stop(m) => m.sync_state(state),
            Model::Series(m) => m.sync_state(state),
            Model::BoucWen(m) => m.sync_state(state),
            Model::BoucWenInverse(m) => m.sync_state(state),
        }
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        // Dispatch once per block, not per sample.
        match self {
            Model::Play(m) => m.run(state, v, y),
            Model::Stop(m) => m.run(state, v, y),
            Model::Series(m) => m.run(state, v, y),
            Model::BoucWen(m) => m.run(state, v, y),
            Model::BoucWenInverse(m) => m.run(state, v, y),
        }
    }
}
