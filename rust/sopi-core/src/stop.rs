//! The stop operator E_s (2.7, 2.14) and the stop operator-based Prandtl-Ishlinskii
//! (SOPI) model y = q v + sum_j g_j E_{s_j}[v] (2.10, 2.11).
//!
//! The textbook recurrence w_k = e_s(v_k - v_{k-1} + w_{k-1}) adds and subtracts input
//! samples, so rounding accumulates along a long stream. We evaluate it through the
//! complementary property (2.15-2.17) instead: w_k = v_k - z_k with z_k the output of the
//! play operator of the same threshold. z_k is always either z_{k-1} or a fresh v_k -+ s,
//! so nothing accumulates, and the result equals the recurrence in exact arithmetic.
//!
//! State layout: `[z_1, ..., z_n, v_prev]`, the companion play outputs and the previous
//! input, so w_j = v_prev - z_j. All zero initially (w = 0, v_prev = 0, as in 2.7).

use crate::check;
use crate::error::Result;
use crate::model::Hysteresis;
use crate::play::{exponential_density, play, PlayModel};

/// e_s(v) = min(max(-s, v), s) (2.14; 2.8 drops the minus sign).
#[inline(always)]
pub fn stop(v: f64, s: f64) -> f64 {
    v.max(-s).min(s)
}

/// Advance every stop operator by one sample; returns sum_j g_j E_{s_j}.
#[inline(always)]
pub fn stop_sample(s: &[f64], g: &[f64], z: &mut [f64], x: f64) -> f64 {
    let mut acc = 0.0;
    for ((zj, &sj), &gj) in z.iter_mut().zip(s).zip(g) {
        let next = play(x, sj, *zj);
        *zj = next;
        acc += gj * (x - next);
    }
    acc
}

/// Each stop operator's output over `v`, row-major into `out`.
pub fn stop_operators_kernel(s: &[f64], z: &mut [f64], v: &[f64], out: &mut [f64]) {
    let n = s.len();
    if n == 0 {
        return;
    }
    for (&x, row) in v.iter().zip(out.chunks_exact_mut(n)) {
        for ((zj, &sj), o) in z.iter_mut().zip(s).zip(row) {
            *zj = play(x, sj, *zj);
            *o = x - *zj;
        }
    }
}

/// The SOPI model (2.10, 2.11) with thresholds s_j > 0 and an optional linear term q.
#[derive(Debug, Clone, PartialEq)]
pub struct StopModel {
    s: Vec<f64>,
    g: Vec<f64>,
    q: f64,
}

impl StopModel {
    /// A SOPI model; thresholds finite, strictly increasing and > 0, weights finite
    /// (any sign), q finite.
    pub fn new(thresholds: Vec<f64>, weights: Vec<f64>, q: f64) -> Result<Self> {
        check::thresholds("thresholds", &thresholds, false)?;
        check::length("weights", thresholds.len(), weights.len())?;
        check::finite("weights", &weights)?;
        check::finite_scalar("q", q)?;
        Ok(Self {
            s: thresholds,
            g: weights,
            q,
        })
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
        check::length("operator output buffer", v.len() * self.n(), out.len())?;
        let n = self.n();
        stop_operators_kernel(&self.s, &mut state[..n], v, out);
        if let Some(&last) = v.last() {
            state[n] = last;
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
    /// q v + sum g_j E_{s_j} = (q + sum g_j) v - sum g_j F_{s_j}.
    pub fn as_play(&self) -> PlayModel {
        let q = self.q + self.g.iter().sum::<f64>();
        PlayModel::from_parts_unchecked(self.s.clone(), self.g.iter().map(|g| -g).collect(), q)
    }

    /// The state after the stop outputs `w` with previous input `v_prev`.
    pub fn state_from_outputs(&self, w: &[f64], v_prev: f64) -> Result<Vec<f64>> {
        check::length("stop state w", self.n(), w.len())?;
        check::finite("stop state w", w)?;
        check::finite_scalar("stop state v_prev", v_prev)?;
        let mut state: Vec<f64> = w.iter().map(|wj| v_prev - wj).collect();
        state.push(v_prev);
        Ok(state)
    }

    /// The stop outputs w_j = v_prev - z_j held in `state`.
    pub fn outputs_of_state(&self, state: &[f64]) -> Result<Vec<f64>> {
        self.check_state(state)?;
        let n = self.n();
        Ok(state[..n].iter().map(|z| state[n] - z).collect())
    }

    pub(crate) fn from_parts_unchecked(s: Vec<f64>, g: Vec<f64>, q: f64) -> Self {
        Self { s, g, q }
    }
}

impl Hysteresis for StopModel {
    fn state_len(&self) -> usize {
        self.n() + 1
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("stop state", self.n() + 1, state.len())?;
        check::finite("stop state", state)
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let n = self.n();
        let y = self.q * x + stop_sample(&self.s, &self.g, &mut state[..n], x);
        state[n] = x;
        y
    }
}
