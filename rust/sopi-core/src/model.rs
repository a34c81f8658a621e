//! What every hysteresis model offers: a flat state, a per-sample step, and batch
//! evaluation into a caller's buffer (no allocation per sample).

use crate::bouc_wen::BoucWen;
use crate::check;
use crate::error::{Error, Result};
use crate::generalized::{GeneralizedInverse, GeneralizedPlay, GeneralizedStop};
use crate::kp::Kp;
use crate::modified::{ModifiedInverse, ModifiedPlay};
use crate::play::PlayModel;
use crate::preisach::Preisach;
use crate::rate::RatePlay;
use crate::series::Series;
use crate::solve::{Solved, Tolerance};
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

    /// The output for the next input `x` from `state`, leaving the state as it is (the
    /// one-step map that inverse solvers and side-effect-free steps evaluate). Models
    /// override the default, which advances a copy of the state.
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        let mut copy = state.to_vec();
        self.advance(&mut copy, x)
    }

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

/// Declares `Model`, the enum of every model of the core, and its `Hysteresis` impl by
/// dispatch: a family joins the core with one line in the list below.
macro_rules! models {
    ($($(#[$doc:meta])* $variant:ident($ty:ty) = $kind:literal,)*) => {
        /// Any model of the core, for callers that hold models of several kinds (series,
        /// banks, the Python binding).
        #[derive(Debug, Clone, PartialEq)]
        pub enum Model {
            $($(#[$doc])* $variant($ty),)*
        }

        impl Model {
            /// The model's kind, as the binding and the saved files name it.
            pub fn kind(&self) -> &'static str {
                match self { $(Model::$variant(_) => $kind,)* }
            }
        }

        impl Hysteresis for Model {
            fn state_len(&self) -> usize {
                match self { $(Model::$variant(m) => m.state_len(),)* }
            }

            fn check_state(&self, state: &[f64]) -> Result<()> {
                match self { $(Model::$variant(m) => m.check_state(state),)* }
            }

            #[inline]
            fn advance(&self, state: &mut [f64], x: f64) -> f64 {
                match self { $(Model::$variant(m) => m.advance(state, x),)* }
            }

            fn peek(&self, state: &[f64], x: f64) -> f64 {
                match self { $(Model::$variant(m) => m.peek(state, x),)* }
            }

            fn sync_state(&self, state: &mut [f64]) {
                match self { $(Model::$variant(m) => m.sync_state(state),)* }
            }

            fn zero_state(&self) -> Vec<f64> {
                match self { $(Model::$variant(m) => m.zero_state(),)* }
            }

            fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
                // Dispatch once per block, not per sample.
                match self { $(Model::$variant(m) => m.run(state, v, y),)* }
            }
        }
    };
}

models! {
    /// The POPI model (2.4, 2.5).
    Play(PlayModel) = "play",
    /// The SOPI model (2.10, 2.11).
    Stop(StopModel) = "stop",
    /// Models in series.
    Series(Series) = "series",
    /// The rate-independent Bouc-Wen model.
    BoucWen(BoucWen) = "bouc-wen",
    /// The Bouc-Wen model's compensator (the generic solver on its one-step map).
    BoucWenInverse(Solved<BoucWen>) = "bouc-wen-inverse",
    /// The rate-dependent PI model (thresholds r_j + c |dv/dt|, at a sample rate fs).
    RateDependent(RatePlay) = "rate-dependent",
    /// The rate-dependent model's compensator (the generic solver on its one-step map).
    RateDependentInverse(Solved<RatePlay>) = "rate-dependent-inverse",
    /// The Krasnosel'skii-Pokrovskii model (1.4-1.6).
    Kp(Kp) = "kp",
    /// The KP model's compensator (the generic solver on its one-step map).
    KpInverse(Solved<Kp>) = "kp-inverse",
    /// The discrete Preisach model (1.1-1.3).
    Preisach(Preisach) = "preisach",
    /// The Preisach model's compensator (the generic solver on its one-step map).
    PreisachInverse(Solved<Preisach>) = "preisach-inverse",
    /// Kuhnen's modified PI model: a play model, then dead zones.
    Modified(ModifiedPlay) = "modified",
    /// The modified PI model's exact compensator.
    ModifiedInverse(ModifiedInverse) = "modified-inverse",
    /// The generalized PI model: a POPI model of the envelope band S_0[v].
    Generalized(GeneralizedPlay) = "generalized",
    /// The generalized stop model: a SOPI model of S_0[v].
    GeneralizedStop(GeneralizedStop) = "generalized-stop",
    /// The generalized PI model's exact compensator.
    GeneralizedInverse(GeneralizedInverse) = "generalized-inverse",
}

impl Model {
    /// The model's compensator: a model whose output, fed to this one, reproduces the
    /// desired output. Closed-form where the family has one (the play model's exact
    /// inverse in stop form, 4.10-4.14), else the generic solver with tolerance `tol`. A
    /// series is inverted stage by stage in reverse order. `NotInvertible` when the model
    /// has no compensator.
    pub fn compensator(&self, tol: Tolerance) -> Result<Model> {
        match self {
            Model::Play(m) => Ok(Model::Stop(m.compensator()?)),
            Model::Stop(m) => Ok(Model::Stop(m.compensator()?)),
            Model::BoucWen(m) => Ok(Model::BoucWenInverse(Solved::new(m.clone(), tol)?)),
            Model::RateDependent(m) => {
                Ok(Model::RateDependentInverse(Solved::new(m.clone(), tol)?))
            }
            Model::Kp(m) => Ok(Model::KpInverse(Solved::new(m.clone(), tol)?)),
            Model::Preisach(m) => Ok(Model::PreisachInverse(Solved::new(m.clone(), tol)?)),
            Model::Modified(m) => Ok(Model::ModifiedInverse(m.compensator()?)),
            // the exact inverse is two-sided: the compensator of the compensator is the model
            Model::ModifiedInverse(m) => Ok(Model::Modified(m.model().clone())),
            Model::Generalized(m) => Ok(Model::GeneralizedInverse(m.compensator()?)),
            Model::GeneralizedStop(m) => Ok(Model::GeneralizedInverse(m.compensator()?)),
            Model::GeneralizedInverse(m) => Ok(Model::Generalized(m.plant().clone())),
            Model::Series(s) => {
                let stages = s
                    .stages()
                    .iter()
                    .rev()
                    .map(|m| m.compensator(tol))
                    .collect::<Result<Vec<_>>>()?;
                Ok(Model::Series(Series::new(stages)?))
            }
            other => Err(Error::NotInvertible {
                reason: format!("a {} model has no compensator in the core", other.kind()),
            }),
        }
    }

    /// The stated accuracy of this model as a compensator: for reachable targets,
    /// |plant(command) - target| is at most this plus rounding (0: exact to rounding).
    pub fn accuracy(&self) -> f64 {
        match self {
            Model::BoucWenInverse(m) => m.accuracy(),
            Model::RateDependentInverse(m) => m.accuracy(),
            Model::KpInverse(m) => m.accuracy(),
            Model::PreisachInverse(m) => m.accuracy(),
            Model::Series(s) => s.stages().iter().map(Model::accuracy).fold(0.0, f64::max),
            _ => 0.0,
        }
    }
}
