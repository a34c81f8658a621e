//! The play operator F_r (2.1, 2.2) and the play operator-based Prandtl-Ishlinskii
//! (POPI) model y = q v + sum_j p_j F_{r_j}[v] (2.4, 2.5).
//!
//! The kernels evaluate it in stop form, y = (q + sum_j p_j) v - sum_j p_j (v - F_j)
//! (2.17): each v - F_j lies within r_j, so the sum of the terms cannot overflow or
//! cancel with v (sum_j |p_j| r_j is at most `check::REACH`), and the result overflows
//! only where the exact output does, |y| > 1.8e308.
//!
//! State layout (a flat slice, so a controller can keep it in a fixed buffer):
//! `[z_1, ..., z_n]`, the operator outputs after the last sample; all zero initially.

use crate::alloc;
use crate::check;
use crate::error::{Error, Result};
use crate::kernel;
use crate::model::Hysteresis;
use crate::prelude::*;
use crate::stack::{self, Stack};
use crate::stop::StopModel;

/// f_r(v, z) = max(v - r, min(v + r, z)) (2.2): one step of the play operator.
#[inline(always)]
pub fn play(v: f64, r: f64, z: f64) -> f64 {
    z.min(v + r).max(v - r)
}

/// The POPI model (2.4, 2.5) with thresholds r_j >= 0 (r = 0 acts as a linear term).
#[derive(Debug, Clone, PartialEq)]
pub struct PlayModel {
    r: Vec<f64>,
    p: Vec<f64>,
    q: f64,
    // The stop form the kernels run: weights -p_j, linear term q + sum p_j.
    neg: Vec<f64>,
    lin: f64,
    // Many operators: the memory-stack kernel, whose stack follows z in the state.
    stack: Option<Stack>,
}

impl PlayModel {
    /// A POPI model; thresholds finite, strictly increasing and >= 0, weights finite
    /// (any sign: inverses have negative weights), q finite; sum_j |p_j| r_j at most
    /// `check::REACH` and q + sum_j p_j finite, so that no finite input makes the
    /// kernels' sums overflow.
    pub fn new(thresholds: Vec<f64>, weights: Vec<f64>, q: f64) -> Result<Self> {
        check::thresholds("thresholds", &thresholds, true)?;
        check::length("weights", thresholds.len(), weights.len())?;
        check::finite("weights", &weights)?;
        check::finite_scalar("q", q)?;
        Self::from_parts(thresholds, weights, q)
    }

    /// The paper's parametrisation: r_j = sigma j, p_j = alpha exp(-beta r_j), j = 1..n
    /// (3.1, 3.2).
    pub fn exponential(sigma: f64, alpha: f64, beta: f64, q: f64, n: usize) -> Result<Self> {
        let (r, p) = exponential_density(sigma, alpha, beta, n)?;
        Self::new(r, p, q)
    }

    pub fn thresholds(&self) -> &[f64] {
        &self.r
    }

    pub fn weights(&self) -> &[f64] {
        &self.p
    }

    pub fn q(&self) -> f64 {
        self.q
    }

    /// Number of play operators.
    pub fn n(&self) -> usize {
        self.r.len()
    }

    /// Each operator's output over `v` from `state` (updated), row-major into `out`.
    pub fn operators_into(&self, v: &[f64], state: &mut [f64], out: &mut [f64]) -> Result<()> {
        self.check_state(state)?;
        check::finite("input", v)?;
        let len = alloc::product("operator outputs", v.len(), self.n())?;
        check::length("operator output buffer", len, out.len())?;
        self.sync_state(state);
        let (z, mem) = state.split_at_mut(self.n());
        kernel::operators::<false>(&self.r, z, v, out);
        if self.stack.is_some() {
            Stack::invalidate(mem);
        }
        Ok(())
    }

    /// The initial loading curve (2.25): the output for an input rising monotonically
    /// from 0 to x from the zero state, theta_f(x) = q x + sum_j p_j max(x - r_j, 0).
    /// Odd in x (2.24), so a falling start gives -theta_f(-x).
    pub fn initial_loading(&self, x: f64) -> f64 {
        let a = x.abs();
        let y = self.q * a
            + self
                .r
                .iter()
                .zip(&self.p)
                .map(|(&r, &p)| p * (a - r).max(0.0))
                .sum::<f64>();
        if x < 0.0 {
            -y
        } else {
            y
        }
    }

    /// The same map as a stop model, through F_r = v - E_r (2.17):
    /// q v + sum p_j F_{r_j} = (q + sum p_j) v - sum p_j E_{r_j}; an operator with
    /// r = 0 is the identity and joins the linear term. An error only when memory runs
    /// out.
    pub fn as_stop(&self) -> Result<StopModel> {
        let n = self.n();
        let (mut s, mut g) = (
            alloc::with_capacity("stop thresholds", n)?,
            alloc::with_capacity("stop weights", n)?,
        );
        for (&r, &p) in self.r.iter().zip(&self.p) {
            if r == 0.0 {
                // F_0[v] = v exactly, so this weight stays in the linear term only.
                continue;
            }
            s.push(r);
            g.push(-p);
        }
        StopModel::from_parts(s, g, self.lin)
    }

    /// The model from checked thresholds and weights: the limits on the sums, then the
    /// stop form and the memory stack.
    pub(crate) fn from_parts(r: Vec<f64>, p: Vec<f64>, q: f64) -> Result<Self> {
        check::reach("play weights", &r, &p)?;
        let lin = q + p.iter().sum::<f64>();
        if !lin.is_finite() {
            return Err(Error::InvalidParameter {
                what: "play weights",
                reason: format!(
                    "q + sum_j p_j = {lin} overflows (the slope of the model's linear part)"
                ),
            });
        }
        let mut neg = alloc::with_capacity("play weights", p.len())?;
        neg.extend(p.iter().map(|p| -p));
        let stack = if r.len() >= stack::MIN_OPERATORS {
            Stack::new(&r, &neg, lin)?
        } else {
            None
        };
        Ok(Self {
            r,
            p,
            q,
            neg,
            lin,
            stack,
        })
    }

    /// Whether this model runs the memory-stack kernel (cost per sample independent of
    /// n); its state then carries the stack after the n play outputs.
    pub fn uses_stack(&self) -> bool {
        self.stack.is_some()
    }
}

impl Hysteresis for PlayModel {
    fn state_len(&self) -> usize {
        self.n()
            + self
                .stack
                .as_ref()
                .map_or(0, |_| stack::memory_len(self.n()))
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("play state", self.state_len(), state.len())?;
        check::finite("play state", state)?;
        match &self.stack {
            Some(s) if !s.state_ok(&state[..self.n()], &state[self.n()..]) => {
                Err(corrupted_stack())
            }
            _ => Ok(()),
        }
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        match &self.stack {
            Some(s) => {
                let (z, mem) = state.split_at_mut(self.n());
                s.step(z, mem, x)
            }
            None => kernel::output(
                self.lin,
                x,
                kernel::sample::<true>(&self.r, &self.neg, state, x),
            ),
        }
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        match &self.stack {
            Some(s) => {
                let (z, mem) = state.split_at_mut(self.n());
                s.run(z, mem, v, y);
            }
            None => kernel::run::<true>(&self.r, &self.neg, self.lin, state, v, y),
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        if let Some(s) = &self.stack {
            let (z, mem) = state.split_at_mut(self.n());
            s.materialise(z, mem);
        }
    }
}

pub(crate) fn corrupted_stack() -> crate::error::Error {
    crate::error::Error::InvalidParameter {
        what: "state",
        reason: "the memory stack after the operator outputs is corrupted, or it holds \
                 other outputs than those before it (pass a state returned by sopi, or the \
                 operator outputs alone)"
            .into(),
    }
}

/// r_j = sigma j and w_j = alpha exp(-beta r_j) for j = 1..n (3.1, 3.2, 4.5).
pub(crate) fn exponential_density(
    sigma: f64,
    alpha: f64,
    beta: f64,
    n: usize,
) -> Result<(Vec<f64>, Vec<f64>)> {
    check::finite_scalar("alpha", alpha)?;
    check::finite_scalar("beta", beta)?;
    check::count("operator count", n, check::MAX_OPERATORS)?;
    if !(sigma.is_finite() && sigma > 0.0) {
        return Err(crate::error::Error::InvalidParameter {
            what: "sigma",
            reason: format!("the threshold spacing must be finite and > 0, got {sigma}"),
        });
    }
    let (mut r, mut p) = (
        alloc::with_capacity("thresholds", n)?,
        alloc::with_capacity("weights", n)?,
    );
    r.extend((1..=n).map(|j| sigma * j as f64));
    p.extend(r.iter().map(|&rj| alpha * (-beta * rj).exp()));
    Ok((r, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use crate::testing::{max_abs_diff, random_input, random_model};

    #[test]
    fn play_operator_follows_2_2() {
        // r = 1: from 0, up to 2 (drags z to 1), back to 1.5 (inside the gap), down to -1.
        let m = PlayModel::new(vec![1.0], vec![1.0], 0.0).unwrap();
        let y = m.simulate(&[0.0, 2.0, 1.5, -1.0, -0.5]).unwrap();
        assert_eq!(y, vec![0.0, 1.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn first_sample_uses_zero_state() {
        // z(0) = f_r(v(0), 0): a start above the threshold is dragged at once.
        let m = PlayModel::new(vec![1.0, 3.0], vec![1.0, 10.0], 2.0).unwrap();
        let y = m.simulate(&[2.5]).unwrap();
        assert_eq!(y, vec![2.0 * 2.5 + 1.5]);
    }

    #[test]
    fn zero_threshold_is_a_linear_term() {
        let v = random_input(1, 500, 5.0);
        let with_zero = PlayModel::new(vec![0.0, 1.0], vec![0.7, 0.3], 0.2).unwrap();
        let merged = PlayModel::new(vec![1.0], vec![0.3], 0.9).unwrap();
        let d = max_abs_diff(
            &with_zero.simulate(&v).unwrap(),
            &merged.simulate(&v).unwrap(),
        );
        assert!(d < 1e-12, "{d}");
    }

    #[test]
    fn initial_loading_matches_a_rising_ramp() {
        let (r, p) = random_model(2, 8);
        let m = PlayModel::new(r, p, 0.4).unwrap();
        let ramp: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
        let y = m.simulate(&ramp).unwrap();
        for (x, yk) in ramp.iter().zip(&y) {
            assert!((m.initial_loading(*x) - yk).abs() < 1e-12);
            assert_eq!(m.initial_loading(-*x), -m.initial_loading(*x));
        }
    }

    #[test]
    fn as_stop_keeps_the_map() {
        let (mut r, p) = random_model(3, 6);
        r[0] = 0.0;
        let m = PlayModel::new(r, p, 0.3).unwrap();
        let v = random_input(4, 2000, 8.0);
        let stop = m.as_stop().unwrap();
        let d = max_abs_diff(&m.simulate(&v).unwrap(), &stop.simulate(&v).unwrap());
        assert!(d < 1e-12, "{d}");
        assert_eq!(stop.n(), 5);
    }

    #[test]
    fn operators_match_the_model() {
        let (r, p) = random_model(5, 4);
        let m = PlayModel::new(r.clone(), p.clone(), 0.5).unwrap();
        let v = random_input(6, 300, 3.0);
        let mut state = m.zero_state();
        let mut out = vec![0.0; v.len() * 4];
        m.operators_into(&v, &mut state, &mut out).unwrap();
        let y = m.simulate(&v).unwrap();
        for (k, row) in out.chunks(4).enumerate() {
            let sum: f64 = 0.5 * v[k] + row.iter().zip(&p).map(|(z, p)| z * p).sum::<f64>();
            assert!((sum - y[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn chunked_equals_whole() {
        let (r, p) = random_model(7, 5);
        let m = PlayModel::new(r, p, 0.5).unwrap();
        let v = random_input(8, 1000, 4.0);
        let whole = m.simulate(&v).unwrap();
        let mut state = m.zero_state();
        let mut y = vec![0.0; v.len()];
        let (a, b) = y.split_at_mut(377);
        m.simulate_into(&v[..377], &mut state, a).unwrap();
        m.simulate_into(&v[377..], &mut state, b).unwrap();
        assert_eq!(y, whole);
    }

    #[test]
    fn rejects_bad_parameters() {
        let bad = |r: Vec<f64>, p: Vec<f64>, q: f64| PlayModel::new(r, p, q).unwrap_err();
        assert!(matches!(
            bad(vec![1.0, f64::NAN], vec![1.0, 1.0], 0.0),
            Error::NonFinite { index: 1, .. }
        ));
        assert!(matches!(
            bad(vec![2.0, 1.0], vec![1.0, 1.0], 0.0),
            Error::NotIncreasing { index: 1, .. }
        ));
        assert!(matches!(
            bad(vec![1.0, 1.0], vec![1.0, 1.0], 0.0),
            Error::NotIncreasing { .. }
        ));
        assert!(matches!(
            bad(vec![-1.0], vec![1.0], 0.0),
            Error::ThresholdOutOfRange { .. }
        ));
        assert!(matches!(
            bad(vec![1.0], vec![1.0, 2.0], 0.0),
            Error::LengthMismatch { .. }
        ));
        assert!(matches!(
            bad(vec![1.0], vec![f64::INFINITY], 0.0),
            Error::NonFinite { .. }
        ));
        assert!(matches!(
            bad(vec![1.0], vec![1.0], f64::NAN),
            Error::NonFinite { .. }
        ));
        assert!(PlayModel::exponential(0.0, 1.0, 0.1, 1.0, 3).is_err());
        assert!(PlayModel::exponential(f64::NAN, 1.0, 0.1, 1.0, 3).is_err());
    }

    #[test]
    fn rejects_bad_input_and_state_without_change() {
        let m = PlayModel::new(vec![1.0], vec![1.0], 0.0).unwrap();
        let mut state = vec![0.25];
        let mut y = vec![0.0; 3];
        let e = m.simulate_into(&[0.0, f64::NAN, 1.0], &mut state, &mut y);
        assert!(matches!(e, Err(Error::NonFinite { index: 1, .. })));
        assert_eq!(state, vec![0.25]);
        assert!(m
            .simulate_into(&[0.0], &mut [0.0, 0.0], &mut [0.0])
            .is_err());
        assert!(m.step(&mut state, f64::INFINITY).is_err());
        assert_eq!(state, vec![0.25]);
        let e = m.simulate_into(&[1.0], &mut state, &mut [0.0, 0.0]);
        assert!(matches!(e, Err(Error::LengthMismatch { .. })));
    }
}
