//! What every hysteresis model offers: a flat state, a per-sample step, and batch
//! evaluation into a caller's buffer (no allocation per sample).

use crate::alloc;
use crate::bouc_wen::BoucWen;
use crate::check;
use crate::creep::{Creep, CreepInverse};
use crate::delay::Delay;
use crate::error::{Error, Result};
use crate::generalized::{GeneralizedInverse, GeneralizedPlay, GeneralizedStop};
use crate::kp::Kp;
use crate::limits::Limits;
use crate::modified::{ModifiedInverse, ModifiedPlay};
use crate::offset::Offset;
use crate::play::PlayModel;
use crate::preisach::Preisach;
use crate::prelude::*;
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
    /// `y`. Nothing is changed when the input or the state is invalid; an output that
    /// overflows (|y| beyond 1.8e308 for a finite input) is `Error::Overflow`, with the
    /// state advanced through the block of `BLOCK` samples that holds it.
    fn simulate_into(&self, v: &[f64], state: &mut [f64], y: &mut [f64]) -> Result<()> {
        self.check_state(state)?;
        check::length("output buffer", v.len(), y.len())?;
        check::finite("input", v)?;
        let result = run_checked(self, state, v, y, 0);
        self.sync_state(state);
        result
    }

    /// The output for `v` from the zero state.
    fn simulate(&self, v: &[f64]) -> Result<Vec<f64>> {
        let mut state = self.zero_state();
        let mut y = alloc::zeros("outputs", v.len())?;
        self.simulate_into(v, &mut state, &mut y)?;
        Ok(y)
    }

    /// One validated sample: on an invalid state or sample the state is left untouched;
    /// an output that overflows is `Error::Overflow`, with the state advanced.
    fn step(&self, state: &mut [f64], x: f64) -> Result<f64> {
        self.check_state(state)?;
        check::finite_scalar("input sample", x)?;
        let y = self.advance(state, x);
        // the state as the caller sees it, and as the next step's check expects it
        self.sync_state(state);
        check::outputs(&[y], 0)?;
        Ok(y)
    }
}

/// Samples per block of a checked run: each block's outputs are checked while they are
/// still in cache.
pub const BLOCK: usize = 4096;

/// The input of a run, read a block at a time.
pub trait Source: Sync {
    /// Samples in all.
    fn len(&self) -> usize;

    /// Whether there are no samples.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples `start..start + buf.len()`: borrowed from the source, or copied into
    /// `buf`. A source whose memory another thread may change copies (each sample is then
    /// read once, and what the run validates is what it uses).
    fn block<'a>(&'a self, start: usize, buf: &'a mut [f64]) -> &'a [f64];
}

impl Source for [f64] {
    fn len(&self) -> usize {
        <[f64]>::len(self)
    }

    fn block<'a>(&'a self, start: usize, buf: &'a mut [f64]) -> &'a [f64] {
        &self[start..start + buf.len()]
    }
}

/// `model.run` over validated input, a block at a time, each block's outputs checked
/// (`offset` + k names output k in an error).
pub(crate) fn run_checked<M: Hysteresis + ?Sized>(
    model: &M,
    state: &mut [f64],
    v: &[f64],
    y: &mut [f64],
    offset: usize,
) -> Result<()> {
    for (b, (vb, yb)) in v.chunks(BLOCK).zip(y.chunks_mut(BLOCK)).enumerate() {
        model.run(state, vb, yb);
        check::outputs(yb, offset + b * BLOCK)?;
    }
    Ok(())
}

/// `model.run` over `src` (`y.len()` samples from `start`), a block at a time: each block
/// is read, checked finite, run and its outputs checked (`offset` + k names sample k).
pub(crate) fn run_source<M: Hysteresis + ?Sized, S: Source + ?Sized>(
    model: &M,
    state: &mut [f64],
    src: &S,
    start: usize,
    y: &mut [f64],
    offset: usize,
) -> Result<()> {
    // on the heap, and no larger than the run: a small call does not clear 32 KB
    let mut buf = alloc::zeros("input block", y.len().min(BLOCK))?;
    for (b, yb) in y.chunks_mut(BLOCK).enumerate() {
        let at = b * BLOCK;
        let vb = src.block(start + at, &mut buf[..yb.len()]);
        check::finite("input", vb).map_err(|e| e.shifted(offset + at))?;
        model.run(state, vb, yb);
        check::outputs(yb, offset + at)?;
    }
    Ok(())
}

/// The output for `src` from `state` (updated) into `y`, reading the input once, a
/// block at a time (`Source`): for input in memory that another thread may change, as
/// the Python binding's arrays. The state is checked first; a non-finite sample or an
/// overflowing output in a later block is an error with the state advanced through the
/// blocks before it (pass a copy to keep the original).
pub fn simulate_source<M: Hysteresis + ?Sized, S: Source + ?Sized>(
    model: &M,
    src: &S,
    state: &mut [f64],
    y: &mut [f64],
) -> Result<()> {
    model.check_state(state)?;
    check::length("output buffer", src.len(), y.len())?;
    let result = run_source(model, state, src, 0, y, 0);
    model.sync_state(state);
    result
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

            /// `kind` with a terminating NUL, for C callers (from the same list, so no
            /// kind is missing there).
            pub fn kind_nul(&self) -> &'static str {
                match self { $(Model::$variant(_) => concat!($kind, "\0"),)* }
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
    /// Rails and a slew limit on a command.
    Limits(Limits) = "limits",
    /// A constant shift y = x + c.
    Offset(Offset) = "offset",
    /// A delay of k samples.
    Delay(Delay) = "delay",
    /// A hysteresis model with creep (first-order lags of its input or output).
    Creep(Creep) = "creep",
    /// The creep model's compensator (exact where its hysteresis part's is).
    CreepInverse(CreepInverse) = "creep-inverse",
}

impl Model {
    /// The model's compensator: a model whose output, fed to this one, reproduces the
    /// desired output. Closed-form where the family has one (the play model's exact
    /// inverse in stop form, 4.10-4.14), else the generic solver with tolerance `tol` (not
    /// for the rate-dependent model, whose pieces it walks exactly). A series is inverted
    /// stage by stage in reverse order. `NotInvertible` when the model
    /// has no compensator.
    pub fn compensator(&self, tol: Tolerance) -> Result<Model> {
        match self {
            Model::Play(m) => Ok(Model::Stop(m.compensator()?)),
            Model::Stop(m) => Ok(Model::Stop(m.compensator()?)),
            Model::BoucWen(m) => Ok(Model::BoucWenInverse(Solved::new(m.clone(), tol)?)),
            // its pieces are linear and walked exactly: no tolerance applies (as the
            // binding's own compensator says), whichever way it is reached
            Model::RateDependent(m) => Ok(Model::RateDependentInverse(Solved::new(
                m.clone(),
                Tolerance::default(),
            )?)),
            Model::Kp(m) => Ok(Model::KpInverse(Solved::new(m.clone(), tol)?)),
            Model::Preisach(m) => Ok(Model::PreisachInverse(Solved::new(m.clone(), tol)?)),
            Model::Modified(m) => Ok(Model::ModifiedInverse(m.compensator()?)),
            // the exact inverse is two-sided: the compensator of the compensator is the model
            Model::ModifiedInverse(m) => Ok(Model::Modified(m.model().clone())),
            Model::Generalized(m) => Ok(Model::GeneralizedInverse(m.compensator()?)),
            Model::GeneralizedStop(m) => Ok(Model::GeneralizedInverse(m.compensator()?)),
            Model::GeneralizedInverse(m) => Ok(Model::Generalized(m.plant().clone())),
            Model::Offset(m) => Ok(Model::Offset(m.inverse())),
            Model::Creep(m) => Ok(Model::CreepInverse(m.compensator(tol)?)),
            Model::CreepInverse(m) => Ok(Model::Creep(m.plant().clone())),
            Model::Delay(d) if d.samples() == 0 => Ok(Model::Delay(d.clone())),
            Model::Delay(d) => Err(Error::NotInvertible {
                reason: format!(
                    "a delay of {} samples has no causal compensator: lead the trajectory by \
                     that many samples instead",
                    d.samples()
                ),
            }),
            Model::Limits(_) => Err(Error::NotInvertible {
                reason: "command limits have no compensator: a clamped command cannot be \
                         recovered"
                    .into(),
            }),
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
            Model::CreepInverse(m) => m.accuracy(),
            Model::Series(s) => s.stages().iter().map(Model::accuracy).fold(0.0, f64::max),
            _ => 0.0,
        }
    }

    /// One sample of this model as a compensator: the command for `target`, and the
    /// plant's output for that command where it may differ from the target: from the
    /// generic solver (bit for bit what the plant gives from the same state), and from
    /// the generalized PI inverse for a target beyond its envelopes' reach (to rounding);
    /// `None` where the closed form meets the target.
    #[inline]
    pub fn advance_with_output(&self, state: &mut [f64], target: f64) -> (f64, Option<f64>) {
        let solved = |(x, y): (f64, f64)| (x, Some(y));
        match self {
            Model::BoucWenInverse(m) => solved(m.advance_with_output(state, target)),
            Model::RateDependentInverse(m) => solved(m.advance_with_output(state, target)),
            Model::KpInverse(m) => solved(m.advance_with_output(state, target)),
            Model::PreisachInverse(m) => solved(m.advance_with_output(state, target)),
            Model::GeneralizedInverse(m) => m.advance_reaching(state, target),
            _ => (self.advance(state, target), None),
        }
    }

    /// The solver options of a numerical compensator (the generic solver's, or those of
    /// the solver inside a creep compensator); `None` for closed-form models.
    pub fn tolerance(&self) -> Option<Tolerance> {
        match self {
            Model::BoucWenInverse(m) => Some(m.tolerance()),
            Model::RateDependentInverse(m) => Some(m.tolerance()),
            Model::KpInverse(m) => Some(m.tolerance()),
            Model::PreisachInverse(m) => Some(m.tolerance()),
            Model::CreepInverse(m) => m.inverse().tolerance(),
            _ => None,
        }
    }

    /// Samples clipped so far by the command limits in this model (a `Limits` stage, or
    /// every one of a series), read from a state of this model; 0 for models without limits.
    pub fn clipped(&self, state: &[f64]) -> f64 {
        match self {
            Model::Limits(_) => Limits::clipped(state),
            Model::Series(s) => (0..s.stages().len())
                .map(|i| s.stages()[i].clipped(s.stage_state(state, i)))
                .sum(),
            _ => 0.0,
        }
    }
}
