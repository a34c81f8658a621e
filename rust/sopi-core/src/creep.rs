//! Hysteresis with creep: a hysteresis model plus a linear creep operator, after Kuhnen's
//! creep model for piezo stacks: after a step of the input the displacement keeps drifting,
//! slowly and in the direction of the step, for seconds.
//!
//! ```text
//! y_k = H[v]_k + sum_i c_i x_{i,k},   x_{i,k} = a_i x_{i,k-1} + (1 - a_i) v_k
//! ```
//!
//! with H a hysteresis model (a play model in Kuhnen's form), the x_i first-order lags of the input with time constants tau_i
//! (a_i = exp(-1 / (tau_i fs)) at the sample rate fs) and creep weights c_i >= 0. A step
//! Delta of the input moves y at once by H's step plus b Delta, b = sum c_i (1 - a_i), then
//! creeps on towards sum c_i Delta in all.
//!
//! The compensator: the sample's output is (H[v]_k + b v_k) + sum_i c_i a_i x_{i,k-1} with
//! b = sum c_i (1 - a_i), so per sample it subtracts the creep's memory from the target
//! and runs the compensator of H + b v on the rest. For a play model H + b v is the play
//! model with linear term q + b, whose exact inverse (4.10-4.14) is a stop model; the
//! play operators of H and of H + b v move alike. H may also be a rate-dependent PI, KP
//! or Preisach model (H + b v: the same model with linear term q + b) or a Bouc-Wen model
//! (d + b, with the same alpha d, so that h moves as H's does, bit for bit); its
//! compensator is then that family's (exact, or the generic solver with its stated
//! accuracy). The lags follow the commands, as the plant's do. The modified and the
//! generalized PI models have no such linear term in v (theirs acts after the dead zones
//! or the envelopes): lags of their input are refused.
//!
//! The lags may instead act on the hysteresis output (`CreepOn::Output`):
//!
//! ```text
//! y_k = h_k + sum_i c_i x_{i,k},   x_{i,k} = a_i x_{i,k-1} + (1 - a_i) h_k,   h = H[v]
//! ```
//!
//! a linear filter after H, as the strain of a stack relaxes in proportion to the
//! hysteretic displacement rather than to the voltage. H may then be a model of any
//! hysteresis family. The filter's inverse is closed-form as well:
//! y_k = (1 + b) h_k + sum_i c_i a_i x_{i,k-1}, so h_k = (target - memory) / (1 + b), and
//! H's own compensator (closed-form, or the generic solver) turns h_k into the command.
//! Where that compensator is the generic solver (accuracy e in H's output), H's output
//! for the command misses h_k by at most e; the compensator's lags follow that output, as
//! the plant's do (their states stay equal bit for bit), and the error of y is at most
//! (1 + b) e.
//!
//! State layout: H's state, then x_1..x_K. Initially H's zero state and the lags at rest:
//! settled at 0 on the input, at H's output for input 0 on the output (not 0 for every
//! family, and a stage at rest does not creep).

use crate::check;
use crate::error::{Error, Result};
use crate::kp::Kp;
use crate::model::{Hysteresis, Model};
use crate::play::PlayModel;
use crate::preisach::Preisach;
use crate::prelude::*;
use crate::rate::RatePlay;
use crate::series::TILE;
use crate::solve::Tolerance;

/// The creep lags: weights c_i >= 0, time constants tau_i > 0 (seconds), sample rate fs.
#[derive(Debug, Clone, PartialEq)]
struct Lags {
    c: Vec<f64>,
    tau: Vec<f64>,
    fs: f64,
    // a_i = exp(-1 / (tau_i fs)), the lags' poles
    a: Vec<f64>,
}

impl Lags {
    fn new(c: Vec<f64>, tau: Vec<f64>, fs: f64) -> Result<Self> {
        check::length("creep time constants", c.len(), tau.len())?;
        check::finite("creep weights", &c)?;
        check::finite("creep time constants", &tau)?;
        check::finite_scalar("fs", fs)?;
        let bad = |what: &'static str, reason: String| Error::InvalidParameter { what, reason };
        if fs <= 0.0 {
            return Err(bad(
                "fs",
                format!("the sample rate must be > 0 Hz, got {fs}"),
            ));
        }
        if let Some((i, w)) = c.iter().enumerate().find(|(_, w)| **w < 0.0) {
            return Err(bad(
                "creep weights",
                format!("must be >= 0 (creep moves with the step), but element {i} is {w}"),
            ));
        }
        if let Some((i, t)) = tau.iter().enumerate().find(|(_, t)| **t <= 0.0) {
            return Err(bad(
                "creep time constants",
                format!("must be > 0 s, but element {i} is {t}"),
            ));
        }
        let a = tau.iter().map(|t| (-1.0 / (t * fs)).exp()).collect();
        let lags = Self { c, tau, fs, a };
        // the lags' gains must stay floats: b, which the compensator adds to H's linear
        // term or divides by, and sum c_i, their output's bound per unit of what they follow
        let total: f64 = lags.c.iter().sum();
        if !(lags.immediate().is_finite() && total.is_finite()) {
            return Err(bad(
                "creep weights",
                format!(
                    "their sum ({total:e}) or immediate gain b = sum c_i (1 - a_i) ({:e}) \
                     overflows",
                    lags.immediate()
                ),
            ));
        }
        Ok(lags)
    }

    /// The immediate gain b = sum c_i (1 - a_i) of the creep's response to this sample.
    fn immediate(&self) -> f64 {
        self.c.iter().zip(&self.a).map(|(c, a)| c * (1.0 - a)).sum()
    }

    /// sum c_i a_i x_i: what the creep contributes before the sample's input.
    #[inline]
    fn memory(&self, x: &[f64]) -> f64 {
        let mut m = 0.0;
        for ((c, a), x) in self.c.iter().zip(&self.a).zip(x) {
            m += c * a * x;
        }
        m
    }

    /// Advance the lags with input v; returns sum c_i x_i.
    #[inline]
    fn advance(&self, x: &mut [f64], v: f64) -> f64 {
        let mut y = 0.0;
        for ((c, a), x) in self.c.iter().zip(&self.a).zip(x.iter_mut()) {
            *x = a * *x + (1.0 - a) * v;
            y += c * *x;
        }
        y
    }
}

/// What the creep lags follow: the input v (Kuhnen's form) or the hysteresis output H[v].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CreepOn {
    Input,
    Output,
}

/// A hysteresis model with creep.
#[derive(Debug, Clone, PartialEq)]
pub struct Creep {
    hysteresis: Box<Model>,
    lags: Lags,
    on: CreepOn,
}

impl Creep {
    /// H = `play`, creep weights c_i >= 0 with time constants tau_i > 0 (s), at fs (Hz),
    /// the lags following the input.
    pub fn new(
        play: PlayModel,
        weights: Vec<f64>,
        time_constants: Vec<f64>,
        fs: f64,
    ) -> Result<Self> {
        Self::with(
            Model::Play(play),
            weights,
            time_constants,
            fs,
            CreepOn::Input,
        )
    }

    /// H = `hysteresis` with the lags following `on` (the input or H's output). On the
    /// input H is a play, rate-dependent, KP, Preisach or Bouc-Wen model (the compensator
    /// inverts H + b v, a model of the same family: `plus_linear`); on the output H is a
    /// model of any hysteresis family.
    pub fn with(
        hysteresis: Model,
        weights: Vec<f64>,
        time_constants: Vec<f64>,
        fs: f64,
        on: CreepOn,
    ) -> Result<Self> {
        let family = matches!(
            hysteresis,
            Model::Play(_)
                | Model::BoucWen(_)
                | Model::RateDependent(_)
                | Model::Kp(_)
                | Model::Preisach(_)
                | Model::Modified(_)
                | Model::Generalized(_)
        );
        if !family {
            return Err(Error::InvalidParameter {
                what: "creep hysteresis",
                reason: format!(
                    "must be a hysteresis model (play, bouc-wen, rate-dependent, kp, preisach, \
                     modified or generalized), not a model of kind {:?}",
                    hysteresis.kind()
                ),
            });
        }
        if on == CreepOn::Input && matches!(hysteresis, Model::Modified(_) | Model::Generalized(_))
        {
            return Err(Error::InvalidParameter {
                what: "creep hysteresis",
                reason: format!(
                    "lags of the input go with a play, rate-dependent, kp, preisach or \
                     bouc-wen model (H + b v is then a model of its family, which the \
                     compensator inverts); a {:?} model has no linear term in its input: let \
                     the lags follow its output",
                    hysteresis.kind()
                ),
            });
        }
        Ok(Self {
            hysteresis: Box::new(hysteresis),
            lags: Lags::new(weights, time_constants, fs)?,
            on,
        })
    }

    /// What the lags follow.
    pub fn on(&self) -> CreepOn {
        self.on
    }

    /// The hysteresis part H.
    pub fn hysteresis(&self) -> &Model {
        &self.hysteresis
    }

    pub fn weights(&self) -> &[f64] {
        &self.lags.c
    }

    pub fn time_constants(&self) -> &[f64] {
        &self.lags.tau
    }

    pub fn fs(&self) -> f64 {
        self.lags.fs
    }

    /// The compensator (module docs): on the input the compensator of H + b v
    /// (`NotInvertible` when it has none), on the output H's own after the filter's exact
    /// inverse; `tol` for the families that the generic solver inverts.
    pub fn compensator(&self, tol: Tolerance) -> Result<CreepInverse> {
        let b = self.lags.immediate();
        let (inverse, gain) = match self.on {
            CreepOn::Input => (plus_linear(&self.hysteresis, b)?.compensator(tol)?, 1.0),
            CreepOn::Output => (self.hysteresis.compensator(tol)?, 1.0 + b),
        };
        Ok(CreepInverse {
            plant: self.clone(),
            inverse: Box::new(inverse),
            gain,
        })
    }

    fn split<'a>(&self, state: &'a mut [f64]) -> (&'a mut [f64], &'a mut [f64]) {
        let n = self.hysteresis.state_len();
        state.split_at_mut(n)
    }

    /// The lags' state at rest, before the first sample: settled at what they follow for
    /// input 0 (0 on the input; H's output on the output, which is not 0 for every family
    /// from its zero state). A stage at rest does not creep.
    fn rest(&self) -> f64 {
        match self.on {
            CreepOn::Input => 0.0,
            CreepOn::Output => self.hysteresis.peek(&self.hysteresis.zero_state(), 0.0),
        }
    }
}

impl Hysteresis for Creep {
    fn state_len(&self) -> usize {
        self.hysteresis.state_len() + self.lags.c.len()
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("creep state", self.state_len(), state.len())?;
        check::finite("creep state", state)?;
        self.hysteresis
            .check_state(&state[..self.hysteresis.state_len()])
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let (p, lags) = self.split(state);
        let h = self.hysteresis.advance(p, x);
        match self.on {
            CreepOn::Input => h + self.lags.advance(lags, x),
            CreepOn::Output => h + self.lags.advance(lags, h),
        }
    }

    /// H's own block kernel, then the lags over the block: they do not feed back into H.
    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let (p, lags) = self.split(state);
        self.hysteresis.run(p, v, y);
        match self.on {
            CreepOn::Input => {
                for (y, &x) in y.iter_mut().zip(v) {
                    *y += self.lags.advance(lags, x);
                }
            }
            CreepOn::Output => {
                for y in y.iter_mut() {
                    *y += self.lags.advance(lags, *y);
                }
            }
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        let n = self.hysteresis.state_len();
        self.hysteresis.sync_state(&mut state[..n]);
    }

    fn zero_state(&self) -> Vec<f64> {
        let mut s = self.hysteresis.zero_state();
        s.resize(self.state_len(), self.rest());
        s
    }
}

/// H + b v for a model H whose family has a linear term in v (`Creep::with` admits no
/// other on the input): q + b, or for Bouc-Wen d + b with h's dynamics kept bit for bit.
fn plus_linear(h: &Model, b: f64) -> Result<Model> {
    Ok(match h {
        Model::Play(m) => Model::Play(PlayModel::new(
            m.thresholds().to_vec(),
            m.weights().to_vec(),
            m.q() + b,
        )?),
        Model::RateDependent(m) => Model::RateDependent(RatePlay::new(
            m.thresholds().to_vec(),
            m.weights().to_vec(),
            m.q() + b,
            m.rate_gain(),
            m.fs(),
        )?),
        Model::Kp(m) => Model::Kp(Kp::new(
            m.grid().to_vec(),
            m.weights().to_vec(),
            m.a(),
            m.q() + b,
        )?),
        Model::Preisach(m) => Model::Preisach(Preisach::new(m.grid(), m.weights(), m.q() + b)?),
        Model::BoucWen(m) => Model::BoucWen(m.plus_linear(b)?),
        other => {
            return Err(Error::InvalidParameter {
                what: "creep hysteresis",
                reason: format!("a {:?} model has no linear term in its input", other.kind()),
            })
        }
    })
}

/// The compensator of a `Creep` model.
#[derive(Debug, Clone, PartialEq)]
pub struct CreepInverse {
    plant: Creep,
    // the compensator of H + b v (creep on the input) or H's (on the output): exact, or the
    // generic solver with its stated accuracy
    inverse: Box<Model>,
    // the filter's immediate gain 1 + b on the output, 1 on the input
    gain: f64,
}

impl CreepInverse {
    pub fn plant(&self) -> &Creep {
        &self.plant
    }

    /// The inverse of the hysteresis part it runs after the lags' (module docs).
    pub fn inverse(&self) -> &Model {
        &self.inverse
    }

    /// |plant(command) - target| for reachable targets at most this plus rounding (module
    /// docs): the accuracy of the inverse it runs (H + b v's on the input), times 1 + b on
    /// the output; 0 where that inverse is exact.
    pub fn accuracy(&self) -> f64 {
        self.inverse.accuracy() * self.gain
    }
}

impl Hysteresis for CreepInverse {
    fn state_len(&self) -> usize {
        self.inverse.state_len() + self.plant.lags.c.len()
    }

    /// The inverse's state as it checks it (a Bouc-Wen inverse's output slot may be
    /// infinite), then finite lags.
    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("creep compensator state", self.state_len(), state.len())?;
        let n = self.inverse.state_len();
        self.inverse.check_state(&state[..n])?;
        match state[n..].iter().position(|x| !x.is_finite()) {
            None => Ok(()),
            Some(i) => Err(Error::NonFinite {
                what: "creep compensator state",
                index: n + i,
                value: state[n + i],
            }),
        }
    }

    #[inline]
    fn advance(&self, state: &mut [f64], target: f64) -> f64 {
        let (s, lags) = state.split_at_mut(self.inverse.state_len());
        let rest = target - self.plant.lags.memory(lags);
        match self.plant.on {
            CreepOn::Input => {
                let v = self.inverse.advance(s, rest);
                self.plant.lags.advance(lags, v);
                v
            }
            CreepOn::Output => {
                let h = rest / self.gain;
                // the lags follow what H gives for the command, as the plant's do: where
                // H's compensator is the solver that is not exactly h
                let (v, reached) = self.inverse.advance_with_output(s, h);
                self.plant.lags.advance(lags, reached.unwrap_or(h));
                v
            }
        }
    }

    /// On the output with an inverse of H that meets every target (the play and modified
    /// models'), the lags follow the h_k asked for, which the targets alone give: a tile
    /// of them first, then the inverse's own block kernel over the tile. Otherwise (lags
    /// of the command, or of the output the solver or a saturating envelope reaches)
    /// sample by sample.
    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let (s, lags) = state.split_at_mut(self.inverse.state_len());
        let exact = matches!(*self.inverse, Model::Stop(_) | Model::ModifiedInverse(_));
        if self.plant.on == CreepOn::Output && exact {
            let mut tile = [0.0; TILE];
            for (vin, yout) in v.chunks(TILE).zip(y.chunks_mut(TILE)) {
                let h = &mut tile[..vin.len()];
                for (h, &target) in h.iter_mut().zip(vin) {
                    *h = (target - self.plant.lags.memory(lags)) / self.gain;
                    self.plant.lags.advance(lags, *h);
                }
                self.inverse.run(s, h, yout);
            }
            return;
        }
        for (&x, out) in v.iter().zip(y.iter_mut()) {
            *out = self.advance(state, x);
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        let n = self.inverse.state_len();
        self.inverse.sync_state(&mut state[..n]);
    }

    fn zero_state(&self) -> Vec<f64> {
        let mut s = self.inverse.zero_state();
        s.resize(self.state_len(), self.plant.rest());
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bouc_wen::BoucWen;
    use crate::preisach::Preisach;
    use crate::testing::random_input;

    fn model() -> Creep {
        let play = PlayModel::exponential(3.548, 0.097, 0.034, 0.65, 10).unwrap();
        Creep::new(play, vec![0.02, 0.03], vec![0.05, 1.5], 1000.0).unwrap()
    }

    #[test]
    fn is_the_play_model_plus_first_order_lags() {
        let m = model();
        let v = random_input(1, 3000, 40.0);
        let y = m.simulate(&v).unwrap();
        let h = m.hysteresis().simulate(&v).unwrap();
        let (mut x1, mut x2) = (0.0, 0.0);
        let (a1, a2) = ((-1.0f64 / 50.0).exp(), (-1.0f64 / 1500.0).exp());
        for k in 0..v.len() {
            x1 = a1 * x1 + (1.0 - a1) * v[k];
            x2 = a2 * x2 + (1.0 - a2) * v[k];
            let want = h[k] + 0.02 * x1 + 0.03 * x2;
            assert!((y[k] - want).abs() <= 1e-12 * (1.0 + want.abs()), "{k}");
        }
    }

    #[test]
    fn creeps_after_a_step_towards_the_full_gain() {
        let m = model();
        let mut v = vec![0.0; 10];
        v.extend(std::iter::repeat_n(10.0, 20_000));
        let y = m.simulate(&v).unwrap();
        assert!(y[11] < y[1000] && y[1000] < y[19_999]);
        let h = m.hysteresis().simulate(&v).unwrap();
        assert!((y[20_009] - h[20_009] - 0.05 * 10.0).abs() < 1e-4);
    }

    /// The compensator of `m` on random targets (seed `seed`): the model reproduces them,
    /// and chunks of `chunk` samples give the whole run's commands bit for bit. Returns
    /// the targets and the commands.
    fn assert_exact_and_chunked(m: &Creep, seed: u64, chunk: usize) -> (Vec<f64>, Vec<f64>) {
        let c = m.compensator(Tolerance::default()).unwrap();
        let target = random_input(seed, 5000, 30.0);
        let v = c.simulate(&target).unwrap();
        let y = m.simulate(&v).unwrap();
        for (a, b) in y.iter().zip(&target) {
            assert!((a - b).abs() <= 1e-10 * (1.0 + b.abs()));
        }
        let mut s = c.zero_state();
        let mut again = Vec::new();
        for part in target.chunks(chunk) {
            let mut out = vec![0.0; part.len()];
            c.simulate_into(part, &mut s, &mut out).unwrap();
            again.extend(out);
        }
        assert_eq!(again, v);
        (target, v)
    }

    #[test]
    fn compensator_is_exact_chunked_and_streamed() {
        assert_exact_and_chunked(&model(), 2, 333);
    }

    fn on_output() -> Creep {
        let m = model();
        let (c, tau) = (m.weights().to_vec(), m.time_constants().to_vec());
        Creep::with(m.hysteresis().clone(), c, tau, m.fs(), CreepOn::Output).unwrap()
    }

    #[test]
    fn on_the_output_is_the_play_model_then_the_lag_filter() {
        let m = on_output();
        assert_eq!(m.on(), CreepOn::Output);
        let v = random_input(3, 3000, 40.0);
        let y = m.simulate(&v).unwrap();
        let h = m.hysteresis().simulate(&v).unwrap();
        let (mut x1, mut x2) = (0.0, 0.0);
        let (a1, a2) = ((-1.0f64 / 50.0).exp(), (-1.0f64 / 1500.0).exp());
        for k in 0..v.len() {
            x1 = a1 * x1 + (1.0 - a1) * h[k];
            x2 = a2 * x2 + (1.0 - a2) * h[k];
            let want = h[k] + 0.02 * x1 + 0.03 * x2;
            assert!((y[k] - want).abs() <= 1e-12 * (1.0 + want.abs()), "{k}");
        }
    }

    #[test]
    fn on_the_output_the_compensator_is_exact_and_chunks() {
        let (target, v) = assert_exact_and_chunked(&on_output(), 4, 777);
        // the input form's compensator differs: the placement is part of the model
        assert!(
            model()
                .compensator(Tolerance::default())
                .unwrap()
                .simulate(&target)
                .unwrap()
                != v
        );
    }

    /// A creep model on the output of `h`, with the lags of `model()`.
    fn after(h: Model) -> Creep {
        let m = model();
        let (c, tau) = (m.weights().to_vec(), m.time_constants().to_vec());
        Creep::with(h, c, tau, m.fs(), CreepOn::Output).unwrap()
    }

    fn solver_families() -> Vec<Model> {
        let preisach = Preisach::new(
            &[-30.0, -10.0, 10.0, 30.0],
            &[0.05, 0.1, 0.02, 0.3, 0.1, 0.05, 0.2, 0.1, 0.05, 0.02],
            0.4,
        )
        .unwrap();
        vec![
            Model::BoucWen(BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap()),
            Model::Preisach(preisach),
        ]
    }

    #[test]
    fn any_family_on_the_output_is_that_model_then_the_lag_filter() {
        for h in solver_families() {
            let m = after(h.clone());
            let v = random_input(5, 3000, 40.0);
            let y = m.simulate(&v).unwrap();
            let hv = h.simulate(&v).unwrap();
            // the lags start settled at H's output for input 0
            let rest = h.simulate(&[0.0]).unwrap()[0];
            let (mut x1, mut x2) = (rest, rest);
            let (a1, a2) = ((-1.0f64 / 50.0).exp(), (-1.0f64 / 1500.0).exp());
            for k in 0..v.len() {
                x1 = a1 * x1 + (1.0 - a1) * hv[k];
                x2 = a2 * x2 + (1.0 - a2) * hv[k];
                let want = hv[k] + 0.02 * x1 + 0.03 * x2;
                assert!(
                    (y[k] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "{}",
                    h.kind()
                );
            }
        }
    }

    #[test]
    fn any_family_on_the_output_is_compensated_within_its_stated_accuracy() {
        for h in solver_families() {
            let m = after(h.clone());
            let tol = Tolerance::new(1e-6, 100).unwrap();
            let c = m.compensator(tol).unwrap();
            let e = c.accuracy();
            let of_h = h.compensator(tol).unwrap().accuracy();
            // (1 + b) e_H, b the lags' immediate gain
            let b: f64 = [(0.02, 50.0), (0.03, 1500.0)]
                .iter()
                .map(|(c, n): &(f64, f64)| c * (1.0 - (-1.0 / n).exp()))
                .sum();
            assert!(
                e > 0.0 && (e - of_h * (1.0 + b)).abs() <= 1e-15 * e,
                "{}",
                h.kind()
            );
            // targets the plant reaches: its own outputs for a random input
            let target = m.simulate(&random_input(6, 4000, 25.0)).unwrap();
            let v = c.simulate(&target).unwrap();
            let y = m.simulate(&v).unwrap();
            let worst = crate::testing::max_abs_diff(&y, &target);
            assert!(worst <= e + 1e-9, "{}: {worst} > {e}", h.kind());
            let mut s = c.zero_state();
            let mut again = Vec::new();
            for part in target.chunks(313) {
                let mut out = vec![0.0; part.len()];
                c.simulate_into(part, &mut s, &mut out).unwrap();
                again.extend(out);
            }
            assert_eq!(again, v, "{}", h.kind());
            // the compensator's state is the plant's, as the commands drive it (H's, with
            // the slots of H's own inverse after it, then the lags)
            let mut plant = m.zero_state();
            let mut out = vec![0.0; v.len()];
            m.simulate_into(&v, &mut plant, &mut out).unwrap();
            let (n, slots) = (h.state_len(), c.state_len() - m.state_len());
            assert_eq!(plant[..n], s[..n], "{}", h.kind());
            assert_eq!(plant[n..], s[n + slots..], "{}", h.kind());
        }
    }

    #[test]
    fn at_rest_nothing_creeps() {
        // a Preisach model rests at a nonzero output: its lags start settled there
        let h = solver_families().pop().unwrap();
        let h0 = h.simulate(&[0.0]).unwrap()[0];
        assert!(h0.abs() > 0.01, "{h0}");
        let m = after(h.clone());
        let mut want = h.zero_state();
        want.extend([h0, h0]);
        assert_eq!(m.zero_state(), want);
        let y = m.simulate(&vec![0.0; 5000]).unwrap();
        let settled = h0 * 1.05;
        assert!(
            y.iter().all(|y| (y - settled).abs() <= 1e-12),
            "{:?}",
            &y[..3]
        );
        let c = m.compensator(Tolerance::default()).unwrap();
        let mut inv = h.compensator(Tolerance::default()).unwrap().zero_state();
        inv.extend([h0, h0]);
        assert_eq!(c.zero_state(), inv);
    }

    /// The families whose H + b v is a model of the family: lags of their input.
    fn linear_families() -> Vec<Model> {
        let kp = Kp::new(
            vec![-30.0, 0.0, 30.0],
            vec![0.1, 0.2, 0.05, 0.1, 0.3, 0.1],
            4.0,
            0.3,
        );
        let rate = RatePlay::new(vec![0.0, 5.0, 15.0], vec![0.4, 0.2, 0.1], 0.3, 1e-4, 1e3);
        let mut all = solver_families();
        all.push(Model::Kp(kp.unwrap()));
        all.push(Model::RateDependent(rate.unwrap()));
        all
    }

    #[test]
    fn lags_of_the_input_with_any_family_that_has_a_linear_term() {
        // y = H[v] + sum c_i x_i with the lags of the input (the equations, for each
        // family); the compensator (H + b v's) meets reachable targets within its stated
        // accuracy, chunks as the whole run, and its lags are the plant's bit for bit
        let (c, tau) = (vec![0.02, 0.03], vec![0.05, 1.5]);
        for h in linear_families() {
            let m = Creep::with(h.clone(), c.clone(), tau.clone(), 1e3, CreepOn::Input).unwrap();
            let v = random_input(11, 3000, 25.0);
            let (y, hv) = (m.simulate(&v).unwrap(), h.simulate(&v).unwrap());
            let (a1, a2) = ((-1.0f64 / 50.0).exp(), (-1.0f64 / 1500.0).exp());
            let (mut x1, mut x2) = (0.0, 0.0);
            for k in 0..v.len() {
                x1 = a1 * x1 + (1.0 - a1) * v[k];
                x2 = a2 * x2 + (1.0 - a2) * v[k];
                let want = hv[k] + 0.02 * x1 + 0.03 * x2;
                assert!(
                    (y[k] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "{}",
                    h.kind()
                );
            }
            let comp = m.compensator(Tolerance::default()).unwrap();
            let e = h.compensator(Tolerance::default()).unwrap().accuracy();
            assert_eq!(comp.accuracy(), e, "{}", h.kind());
            let target = m.simulate(&random_input(12, 4000, 25.0)).unwrap();
            let cmd = comp.simulate(&target).unwrap();
            let back = m.simulate(&cmd).unwrap();
            let worst = crate::testing::max_abs_diff(&back, &target);
            assert!(worst <= e + 1e-11, "{}: {worst} > {e}", h.kind());
            let mut s = comp.zero_state();
            let mut again = Vec::new();
            for part in target.chunks(277) {
                let mut out = vec![0.0; part.len()];
                comp.simulate_into(part, &mut s, &mut out).unwrap();
                again.extend(out);
            }
            assert_eq!(again, cmd, "{}", h.kind());
            let mut plant = m.zero_state();
            m.simulate_into(&cmd, &mut plant, &mut vec![0.0; cmd.len()])
                .unwrap();
            let lags = |st: &[f64]| st[st.len() - 2..].to_vec();
            assert_eq!(lags(&plant), lags(&s), "{}", h.kind());
        }
    }

    #[test]
    fn bouc_wen_plus_a_linear_term_moves_h_as_the_model_does() {
        let m = BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap();
        let p = m.plus_linear(0.25).unwrap();
        assert_eq!(p.d(), 1.25);
        assert!((p.min_slope() - (m.min_slope() + 0.25)).abs() <= 1e-15);
        let (mut s, mut sp) = (m.zero_state(), p.zero_state());
        for x in random_input(13, 3000, 30.0) {
            let (y, yp) = (m.advance(&mut s, x), p.advance(&mut sp, x));
            assert_eq!(s, sp); // h and the last input
            assert_eq!(yp.to_bits(), (1.25 * x - sp[0]).to_bits());
            assert_eq!(y.to_bits(), (1.0 * x - s[0]).to_bits());
        }
        assert!(m.plus_linear(-0.1).is_err() && m.plus_linear(f64::NAN).is_err());
    }

    #[test]
    fn lags_of_the_input_need_a_linear_term_and_h_a_hysteresis_model() {
        let m = model();
        let (c, tau) = (m.weights().to_vec(), m.time_constants().to_vec());
        let Model::Play(play) = m.hysteresis() else {
            unreachable!("model() is a play model's")
        };
        let modified = Model::Modified(crate::modified::ModifiedPlay::new(
            play.clone(),
            crate::modified::DeadZone::new(vec![0.0], vec![1.0]).unwrap(),
        ));
        let e = Creep::with(modified, c.clone(), tau.clone(), 1e3, CreepOn::Input).unwrap_err();
        assert!(e.to_string().contains("output"), "{e}");
        let delay = Model::Delay(crate::delay::Delay::new(2).unwrap());
        let e = Creep::with(delay, c, tau, 1e3, CreepOn::Output).unwrap_err();
        assert!(e.to_string().contains("hysteresis model"), "{e}");
    }

    #[test]
    fn block_runs_are_the_per_sample_steps_bit_for_bit() {
        let mut models: Vec<Model> = vec![Model::Creep(model()), Model::Creep(on_output())];
        models.extend(
            solver_families()
                .into_iter()
                .map(|h| Model::Creep(after(h))),
        );
        for m in models {
            let c = m.compensator(Tolerance::default()).unwrap();
            // longer than a tile, with a ragged end
            let v = random_input(7, 2 * TILE + 77, 30.0);
            for model in [&m, &c] {
                let whole = model.simulate(&v).unwrap();
                let mut s = model.zero_state();
                let stepped: Vec<f64> = v.iter().map(|&x| model.step(&mut s, x).unwrap()).collect();
                assert_eq!(whole, stepped, "{}", model.kind());
            }
        }
    }

    #[test]
    fn the_lags_follow_what_a_saturating_envelope_reaches() {
        // a generalized PI model with tanh envelopes saturates: a target beyond its reach
        // gets the nearest reachable command, and the compensator's lags must follow the
        // output the plant gives then, not the target, or it drifts once targets return
        use crate::envelope::Envelope;
        use crate::generalized::Generalized;
        let env = Envelope::tanh(10.0, 0.1, 0.0, 0.0).unwrap();
        let pi = PlayModel::new(vec![0.0, 1.0, 2.0], vec![0.6, 0.3, 0.2], 0.0).unwrap();
        let g = Model::Generalized(Generalized::new(pi, env.clone(), env).unwrap());
        let m = after(g);
        let c = m.compensator(Tolerance::default()).unwrap();
        let mut target: Vec<f64> = (0..200).map(|k| 3.0 * (k as f64 / 40.0).sin()).collect();
        target.extend(std::iter::repeat_n(40.0, 300)); // out of reach
        target.extend((0..2000).map(|k| 2.0 * (k as f64 / 30.0).sin()));
        let v = c.simulate(&target).unwrap();
        let y = m.simulate(&v).unwrap();
        let back = &y[600..];
        let worst = crate::testing::max_abs_diff(back, &target[600..]);
        assert!(worst <= 1e-9, "{worst}");
        // and the block run is the per-sample one
        let mut s = c.zero_state();
        let stepped: Vec<f64> = target.iter().map(|&t| c.step(&mut s, t).unwrap()).collect();
        assert_eq!(stepped, v);
    }

    #[test]
    fn rejects_bad_parameters() {
        let play = PlayModel::new(vec![1.0], vec![0.5], 1.0).unwrap();
        assert!(Creep::new(play.clone(), vec![-0.1], vec![1.0], 100.0).is_err());
        assert!(Creep::new(play.clone(), vec![0.1], vec![0.0], 100.0).is_err());
        assert!(Creep::new(play.clone(), vec![0.1], vec![1.0], 0.0).is_err());
        assert!(Creep::new(play.clone(), vec![0.1], vec![1.0, 2.0], 100.0).is_err());
        assert!(Creep::new(play, vec![f64::NAN], vec![1.0], 100.0).is_err());
    }
}
