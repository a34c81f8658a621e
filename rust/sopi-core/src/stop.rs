//! The stop operator E_s (2.7, 2.14) and the stop operator-based Prandtl-Ishlinskii
//! (SOPI) model y = q v + sum_j g_j E_{s_j}[v] (2.10, 2.11).
//!
//! The textbook recurrence w_k = e_s(v_k - v_{k-1} + w_{k-1}) adds and subtracts input
//! samples, so rounding accumulates along a long stream. We evaluate it through the
//! complementary property (2.15-2.17) instead: w_k = v_k - z_k with z_k the output of the
//! play operator of the same threshold. z_k is always either z_{k-1} or a fresh v_k -+ s,
//! so nothing accumulates, and the result equals the recurrence in exact arithmetic.
//! The operators' own outputs (`operators_into`) clamp x - z to [-s, s] once more, since
//! rounding can put it one ulp outside the band that (2.14) guarantees. The model's
//! weighted sum takes E = v - F from the new F without the clamp (one subtraction per
//! operator, exact by Sterbenz when F is near v): its error follows the outputs, not the
//! size of v, and |E| <= s holds to within the rounding of F.
//!
//! Each term g_j E_j is bounded by |g_j| s_j, and sum_j |g_j| s_j is at most
//! `check::REACH`, so the sum never overflows; the output overflows only where the exact
//! one does (|q v| near 1.8e308). E carries the rounding of F, at most half an ulp of |v|
//! per operator: outputs are exact to rounding while the thresholds are large against
//! the ulp of the input (2.2e-16 |v|); at |v| = 1e16 an operator of threshold 1 is off by
//! up to 1, at 1e307 an operator's output by up to its threshold when that is below
//! about 1e291 (F itself cannot hold it).
//!
//! State layout: `[z_1, ..., z_n, v_prev]`, the companion play outputs and the previous
//! input, so w_j = v_prev - z_j. All zero initially (w = 0, v_prev = 0, as in 2.7).

use crate::alloc;
use crate::check;
use crate::error::Result;
use crate::kernel;
use crate::model::Hysteresis;
use crate::play::corrupted_stack;
use crate::play::{exponential_density, PlayModel};
use crate::prelude::*;
use crate::stack::{self, Stack};

/// e_s(v) = min(max(-s, v), s) (2.14; 2.8 drops the minus sign).
#[inline(always)]
pub fn stop(v: f64, s: f64) -> f64 {
    v.max(-s).min(s)
}

/// The play form of the stop weights (2.17): q v + sum g E_s = (q + sum g) v - sum g F_s.
fn play_form(g: &[f64], q: f64) -> Result<(Vec<f64>, f64)> {
    let mut neg = alloc::with_capacity("play weights", g.len())?;
    neg.extend(g.iter().map(|g| -g));
    Ok((neg, q + g.iter().sum::<f64>()))
}

/// The SOPI model (2.10, 2.11) with thresholds s_j > 0 and an optional linear term q.
#[derive(Debug, Clone, PartialEq)]
pub struct StopModel {
    s: Vec<f64>,
    g: Vec<f64>,
    q: f64,
    // Many operators: the memory-stack kernel (the same stop form); its stack follows
    // v_prev in the state.
    stack: Option<Stack>,
}

impl StopModel {
    /// A SOPI model; thresholds finite, strictly increasing and > 0, weights finite
    /// (any sign), q finite; sum_j |g_j| s_j at most `check::REACH`.
    pub fn new(thresholds: Vec<f64>, weights: Vec<f64>, q: f64) -> Result<Self> {
        check::thresholds("thresholds", &thresholds, false)?;
        check::length("weights", thresholds.len(), weights.len())?;
        check::finite("weights", &weights)?;
        check::finite_scalar("q", q)?;
        Self::from_parts(thresholds, weights, q)
    }

    /// s_j = sigma j, g_j = alpha exp(-beta s_j), j = 1..n (4.5).
    pub fn exponential(sigma: f64, alpha: f64, beta: f64, n: usize, q: f64) -> Result<Self> {
        let (s, g) = exponential_density(sigma, alpha, beta, n)?;
        Self::new(s, g, q)
    }

    pub fn thresholds(&self) -> &[f64] {
        &self.s
    }

    pub fn weights(&self) -> &[f64] {
        &self.g
    }

    pub fn q(&self) -> f64 {
        self.q
    }

    /// Number of stop operators.
    pub fn n(&self) -> usize {
        self.s.len()
    }

    /// Each operator's output over `v` from `state` (updated), row-major into `out`.
    pub fn operators_into(&self, v: &[f64], state: &mut [f64], out: &mut [f64]) -> Result<()> {
        self.check_state(state)?;
        check::finite("input", v)?;
        let len = alloc::product("operator outputs", v.len(), self.n())?;
        check::length("operator output buffer", len, out.len())?;
        let n = self.n();
        self.sync_state(state);
        kernel::operators::<true>(&self.s, &mut state[..n], v, out);
        if let Some(&last) = v.last() {
            state[n] = last;
        }
        if self.stack.is_some() {
            Stack::invalidate(&mut state[n + 1..]);
        }
        Ok(())
    }

    /// The initial loading curve (2.18-2.20): theta_e(x) = q x + sum_j g_j min(x, s_j)
    /// for x >= 0, odd in x.
    pub fn initial_loading(&self, x: f64) -> f64 {
        let a = x.abs();
        let y = self.q * a
            + self
                .s
                .iter()
                .zip(&self.g)
                .map(|(&s, &g)| g * a.min(s))
                .sum::<f64>();
        if x < 0.0 {
            -y
        } else {
            y
        }
    }

    /// The same map as a play model, through E_s = v - F_s (2.17):
    /// q v + sum g_j E_{s_j} = (q + sum g_j) v - sum g_j F_{s_j}. An error when memory
    /// runs out or q + sum g_j overflows.
    pub fn as_play(&self) -> Result<PlayModel> {
        let (neg, q_play) = play_form(&self.g, self.q)?;
        PlayModel::from_parts(alloc::copy("thresholds", &self.s)?, neg, q_play)
    }

    /// The state after the stop outputs `w` with previous input `v_prev`: z = v_prev - w,
    /// so `outputs_of_state` gives w back to within one rounding of that subtraction.
    pub fn state_from_outputs(&self, w: &[f64], v_prev: f64) -> Result<Vec<f64>> {
        check::length("stop state w", self.n(), w.len())?;
        check::finite("stop state w", w)?;
        check::finite_scalar("stop state v_prev", v_prev)?;
        let mut state = alloc::zeros("stop state", self.state_len())?;
        for (z, wj) in state.iter_mut().zip(w) {
            *z = v_prev - wj;
        }
        state[self.n()] = v_prev; // no stack yet (zeros): rebuilt on the first step
        Ok(state)
    }

    /// The stop outputs w_j = v_prev - z_j held in `state`.
    pub fn outputs_of_state(&self, state: &[f64]) -> Result<Vec<f64>> {
        self.check_state(state)?;
        let n = self.n();
        Ok(state[..n].iter().map(|z| state[n] - z).collect())
    }

    /// The model from checked thresholds and weights: the limit on the sums, then the
    /// memory stack.
    pub(crate) fn from_parts(s: Vec<f64>, g: Vec<f64>, q: f64) -> Result<Self> {
        check::reach("stop weights", &s, &g)?;
        let stack = if s.len() >= stack::MIN_OPERATORS {
            Stack::new(&s, &g, q)?
        } else {
            None
        };
        Ok(Self { s, g, q, stack })
    }

    /// Whether this model runs the memory-stack kernel; its state then carries the
    /// stack after v_prev.
    pub fn uses_stack(&self) -> bool {
        self.stack.is_some()
    }
}

impl Hysteresis for StopModel {
    fn state_len(&self) -> usize {
        self.n()
            + 1
            + self
                .stack
                .as_ref()
                .map_or(0, |_| stack::memory_len(self.n()))
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("stop state", self.state_len(), state.len())?;
        check::finite("stop state", state)?;
        match &self.stack {
            Some(s) if !s.state_ok(&state[..self.n()], &state[self.n() + 1..]) => {
                Err(corrupted_stack())
            }
            _ => Ok(()),
        }
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let n = self.n();
        let (z, rest) = state.split_at_mut(n);
        let y = match &self.stack {
            Some(s) => s.step(z, &mut rest[1..], x),
            None => kernel::output(self.q, x, kernel::sample::<true>(&self.s, &self.g, z, x)),
        };
        rest[0] = x;
        y
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let n = self.n();
        let (z, rest) = state.split_at_mut(n);
        match &self.stack {
            Some(s) => s.run(z, &mut rest[1..], v, y),
            None => kernel::run::<true>(&self.s, &self.g, self.q, z, v, y),
        }
        if let Some(&last) = v.last() {
            rest[0] = last;
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        if let Some(s) = &self.stack {
            let n = self.n();
            let (z, rest) = state.split_at_mut(n);
            s.materialise(z, &mut rest[1..]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use crate::testing::{max_abs_diff, random_input, random_model};

    /// The textbook recurrence (2.7): w_k = e_s(v_k - v_{k-1} + w_{k-1}).
    fn recurrence(s: &[f64], v: &[f64]) -> Vec<Vec<f64>> {
        let mut w = vec![0.0; s.len()];
        let mut prev = 0.0;
        v.iter()
            .map(|&x| {
                for (wj, &sj) in w.iter_mut().zip(s) {
                    *wj = stop(x - prev + *wj, sj);
                }
                prev = x;
                w.clone()
            })
            .collect()
    }

    #[test]
    fn far_from_zero_the_sum_keeps_the_precision_of_the_outputs() {
        // Around v = 2^20 with dyadic steps the recurrence (2.7) is exact in f64; the
        // model's error must scale with its output, not with v.
        let s: Vec<f64> = (1..=10).map(|j| 0.125 * j as f64).collect();
        let g: Vec<f64> = (1..=10).map(|j| 1.0 / (j as f64 + 0.3)).collect();
        let mut rng = crate::testing::Lcg::new(8);
        let v: Vec<f64> = (0..3000)
            .map(|_| 1048576.0 + ((rng.uniform() * 64.0) as i64 - 32) as f64 / 16.0)
            .collect();
        let w = recurrence(&s, &v);
        let model = StopModel::new(s.clone(), g.clone(), 0.0).unwrap();
        let y = model.simulate(&v).unwrap();
        for (yk, wk) in y.iter().zip(&w) {
            let exact: f64 = g.iter().zip(wk).map(|(g, w)| g * w).sum();
            assert!((yk - exact).abs() <= 1e-14, "{yk} vs {exact}");
        }
        // and a weight near the top of the range does not overflow through v
        let big = StopModel::new(vec![1.0], vec![1e300], 0.0).unwrap();
        assert_eq!(big.simulate(&[1e10]).unwrap(), vec![1e300]);
    }

    #[test]
    fn e_s_clamps_to_both_sides() {
        assert_eq!(stop(5.0, 2.0), 2.0);
        assert_eq!(stop(-5.0, 2.0), -2.0);
        assert_eq!(stop(1.5, 2.0), 1.5);
    }

    #[test]
    fn matches_the_recurrence_2_7() {
        let (s, _) = random_model(11, 7);
        let m = StopModel::new(s.clone(), vec![1.0; 7], 0.0).unwrap();
        let v = random_input(12, 3000, 6.0);
        let mut state = m.zero_state();
        let mut out = vec![0.0; v.len() * 7];
        m.operators_into(&v, &mut state, &mut out).unwrap();
        let reference = recurrence(&s, &v);
        for (row, expected) in out.chunks(7).zip(&reference) {
            assert!(max_abs_diff(row, expected) < 1e-12);
        }
        let w = m.outputs_of_state(&state).unwrap();
        assert!(max_abs_diff(&w, reference.last().unwrap()) < 1e-12);
        assert_eq!(state[7], *v.last().unwrap());
    }

    #[test]
    fn complementary_to_play_2_17() {
        let (s, _) = random_model(13, 5);
        let v = random_input(14, 2000, 5.0);
        let stop_m = StopModel::new(s.clone(), vec![1.0; 5], 0.0).unwrap();
        let play_m = PlayModel::new(s, vec![1.0; 5], 0.0).unwrap();
        let (mut a, mut b) = (vec![0.0; v.len() * 5], vec![0.0; v.len() * 5]);
        stop_m
            .operators_into(&v, &mut stop_m.zero_state(), &mut a)
            .unwrap();
        play_m
            .operators_into(&v, &mut play_m.zero_state(), &mut b)
            .unwrap();
        for (k, (ra, rb)) in a.chunks(5).zip(b.chunks(5)).enumerate() {
            for (e, f) in ra.iter().zip(rb) {
                assert!((e + f - v[k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn no_drift_over_ten_million_samples() {
        // A periodic input whose samples repeat bit for bit: once past the first period
        // the exact operator is periodic too, so every later period must equal the second
        // one exactly, and each output must stay within [-s, s].
        let period = 1000;
        let one: Vec<f64> = (0..period)
            .map(|k| 10.0 * (std::f64::consts::TAU * k as f64 / period as f64).sin() + 0.1)
            .collect();
        let s = vec![0.3, 2.5, 7.0];
        let m = StopModel::new(s.clone(), vec![1.0, 0.5, 0.25], 0.0).unwrap();
        let mut state = m.zero_state();
        let mut second = vec![0.0; period];
        let mut y = vec![0.0; period];
        m.simulate_into(&one, &mut state, &mut y).unwrap();
        m.simulate_into(&one, &mut state, &mut second).unwrap();
        for _ in 2..10_000 {
            m.simulate_into(&one, &mut state, &mut y).unwrap();
        }
        assert_eq!(y, second);
        let w = m.outputs_of_state(&state).unwrap();
        for (wj, sj) in w.iter().zip(&s) {
            assert!(wj.abs() <= *sj);
        }
    }

    #[test]
    fn initial_loading_is_concave_and_matches_a_ramp() {
        let (s, g) = random_model(15, 6);
        let m = StopModel::new(s, g, 0.1).unwrap();
        let ramp: Vec<f64> = (0..=800).map(|k| k as f64 * 0.01).collect();
        let y = m.simulate(&ramp).unwrap();
        for (x, yk) in ramp.iter().zip(&y) {
            assert!((m.initial_loading(*x) - yk).abs() < 1e-12);
        }
        for w in y.windows(3) {
            assert!(w[2] - 2.0 * w[1] + w[0] <= 1e-12);
        }
    }

    #[test]
    fn as_play_keeps_the_map() {
        let (s, g) = random_model(16, 5);
        let m = StopModel::new(s, g, 0.2).unwrap();
        let v = random_input(17, 2000, 8.0);
        let d = max_abs_diff(
            &m.simulate(&v).unwrap(),
            &m.as_play().unwrap().simulate(&v).unwrap(),
        );
        assert!(d < 1e-12, "{d}");
    }

    #[test]
    fn state_from_outputs_round_trips() {
        let m = StopModel::new(vec![1.0, 2.0], vec![1.0, 1.0], 0.0).unwrap();
        let state = m.state_from_outputs(&[0.5, -1.0], 3.0).unwrap();
        assert_eq!(m.outputs_of_state(&state).unwrap(), vec![0.5, -1.0]);
        // continuing from it follows (2.7): w = e_s(v - v_prev + w)
        let mut st = state.clone();
        let y = m.step(&mut st, 3.25).unwrap();
        assert_eq!(y, stop(0.75, 1.0) + stop(-0.75, 2.0));
        assert!(m.state_from_outputs(&[0.5], 3.0).is_err());
    }

    #[test]
    fn rejects_zero_threshold() {
        let e = StopModel::new(vec![0.0, 1.0], vec![1.0, 1.0], 0.0).unwrap_err();
        assert!(matches!(e, Error::ThresholdOutOfRange { index: 0, .. }));
        assert!(e.to_string().contains("> 0"));
    }
}
