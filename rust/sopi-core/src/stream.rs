//! Per-sample streaming: a model and its state, for a real-time loop.

use crate::check;
use crate::error::Result;
use crate::model::Hysteresis;
use crate::prelude::*;

/// A model with its own state, advanced one sample (or one block) at a time.
///
/// The state is validated once, when it is set; a rejected sample leaves it untouched.
#[derive(Debug, Clone)]
pub struct Stream<M: Hysteresis> {
    model: M,
    state: Vec<f64>,
}

impl<M: Hysteresis> Stream<M> {
    /// A stream starting from `state` (`None`: the zero state).
    pub fn new(model: M, state: Option<Vec<f64>>) -> Result<Self> {
        let state = match state {
            Some(s) => {
                model.check_state(&s)?;
                s
            }
            None => model.zero_state(),
        };
        Ok(Self { model, state })
    }

    pub fn model(&self) -> &M {
        &self.model
    }

    /// The current state (its layout is the model's).
    pub fn state(&mut self) -> &[f64] {
        self.model.sync_state(&mut self.state);
        &self.state
    }

    /// Replace the state after checking it.
    pub fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.model.check_state(state)?;
        self.state.copy_from_slice(state);
        Ok(())
    }

    /// One sample in, one sample out. An output that overflows (its exact value beyond
    /// the doubles) is `Error::Overflow`, with the state advanced, as `Hysteresis::step`.
    #[inline]
    pub fn step(&mut self, x: f64) -> Result<f64> {
        check::finite_scalar("input sample", x)?;
        let y = self.model.advance(&mut self.state, x);
        if !y.is_finite() {
            check::outputs(&[y], 0)?;
        }
        Ok(y)
    }

    /// A block of samples; all are checked before any is applied. An output that
    /// overflows is `Error::Overflow` (its index in the block), with the state advanced
    /// over the whole block.
    pub fn process(&mut self, v: &[f64], y: &mut [f64]) -> Result<()> {
        check::length("output buffer", v.len(), y.len())?;
        check::finite("input", v)?;
        self.model.run(&mut self.state, v, y);
        check::outputs(y, 0)
    }
}
