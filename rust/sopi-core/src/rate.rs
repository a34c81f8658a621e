//! The rate-dependent PI model (the dissertation's future work 3): play thresholds that
//! grow with the input's rate, r_j(k) = r_j + c |v_k - v_{k-1}| fs, with c the rate gain
//! (threshold per unit/s) and fs the sample rate:
//!
//!   y_k = q v_k + sum_j p_j z_j,  z_j = max(v_k - r_j(k), min(v_k + r_j(k), z_j)).
//!
//! The threshold gaps r_j(k) - r_i(k) never shrink (they are constant), so the inverse is
//! exact; it is solved per sample from the plant's own state, since the threshold depends
//! on the very input being sought: for q > 0, p_j >= 0 and c fs < 1 the output is
//! increasing in the current input, and bisection on a bracket from that slope bound
//! finds it to the last bit.
//!
//! State layout: `[z_1, ..., z_n, v_prev]`, zero initially.

use crate::check;
use crate::error::{Error, Result};
use crate::kernel::{max, min};

/// Operators, weights, linear term and rate gain; `fs` is given per call.
#[derive(Debug, Clone, PartialEq)]
pub struct RatePlay {
    r: Vec<f64>,
    p: Vec<f64>,
    q: f64,
    gain: f64,
}

impl RatePlay {
    pub fn new(r: Vec<f64>, p: Vec<f64>, q: f64, gain: f64) -> Result<Self> {
        check::thresholds("thresholds", &r, true)?;
        check::length("weights", r.len(), p.len())?;
        check::finite("weights", &p)?;
        check::finite_scalar("q", q)?;
        check::finite_scalar("rate_gain", gain)?;
        if gain < 0.0 {
            return Err(Error::InvalidParameter {
                what: "rate_gain",
                reason: format!("must be >= 0, got {gain}"),
            });
        }
        Ok(Self { r, p, q, gain })
    }

    /// Number of play operators.
    pub fn n(&self) -> usize {
        self.r.len()
    }

    fn check(&self, state: &[f64], fs: f64) -> Result<()> {
        check::length("rate-dependent state", self.r.len() + 1, state.len())?;
        check::finite("rate-dependent state", state)?;
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::InvalidParameter {
                what: "fs",
                reason: format!("the sample rate must be finite and > 0 Hz, got {fs}"),
            });
        }
        Ok(())
    }

    /// The output for input x from `state` without changing it.
    fn output(&self, state: &[f64], x: f64, fs: f64) -> f64 {
        let n = self.r.len();
        let extra = self.gain * (x - state[n]).abs() * fs;
        let mut acc = self.q * x;
        for ((&z, &r), &p) in state[..n].iter().zip(&self.r).zip(&self.p) {
            let rk = r + extra;
            acc += p * max(x - rk, min(x + rk, z));
        }
        acc
    }

    fn advance(&self, state: &mut [f64], x: f64, fs: f64) -> f64 {
        let n = self.r.len();
        let extra = self.gain * (x - state[n]).abs() * fs;
        let mut acc = self.q * x;
        for ((z, &r), &p) in state[..n].iter_mut().zip(&self.r).zip(&self.p) {
            let rk = r + extra;
            *z = max(x - rk, min(x + rk, *z));
            acc += p * *z;
        }
        state[n] = x;
        acc
    }

    /// Outputs for `v` sampled at `fs`, from `state` (updated).
    pub fn simulate_into(
        &self,
        v: &[f64],
        fs: f64,
        state: &mut [f64],
        y: &mut [f64],
    ) -> Result<()> {
        self.check(state, fs)?;
        check::finite("input", v)?;
        check::length("output buffer", v.len(), y.len())?;
        for (&x, out) in v.iter().zip(y.iter_mut()) {
            *out = self.advance(state, x, fs);
        }
        Ok(())
    }

    /// Each operator's output, row-major (`v.len()` rows of n), from `state` (updated).
    pub fn operators_into(
        &self,
        v: &[f64],
        fs: f64,
        state: &mut [f64],
        out: &mut [f64],
    ) -> Result<()> {
        self.check(state, fs)?;
        check::finite("input", v)?;
        let n = self.r.len();
        check::length("operator output buffer", v.len() * n, out.len())?;
        for (k, &x) in v.iter().enumerate() {
            self.advance(state, x, fs);
            out[k * n..(k + 1) * n].copy_from_slice(&state[..n]);
        }
        Ok(())
    }

    /// The inputs that drive the plant (from `state`, updated as the plant's) to `y`.
    pub fn invert_into(&self, y: &[f64], fs: f64, state: &mut [f64], v: &mut [f64]) -> Result<()> {
        self.check(state, fs)?;
        check::finite("desired output", y)?;
        check::length("output buffer", y.len(), v.len())?;
        if !(self.q > 0.0 && self.p.iter().all(|&p| p >= 0.0) && self.gain * fs < 1.0) {
            return Err(Error::NotInvertible {
                reason: format!(
                    "the exact rate-dependent inverse needs q > 0, weights >= 0 and \
                     rate_gain * fs < 1 (here {})",
                    self.gain * fs
                ),
            });
        }
        let n = self.r.len();
        for (&target, out) in y.iter().zip(v.iter_mut()) {
            let prev = state[n];
            let now = self.output(state, prev, fs);
            // y(x) - y(prev) >= q (x - prev) for x >= prev (and the mirror below): a bracket
            let far = prev + (target - now) / self.q;
            let (mut lo, mut hi) = if far >= prev {
                (prev, far)
            } else {
                (far, prev)
            };
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                if self.output(state, mid, fs) < target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let x = if (self.output(state, lo, fs) - target).abs()
                <= (self.output(state, hi, fs) - target).abs()
            {
                lo
            } else {
                hi
            };
            self.advance(state, x, fs);
            *out = x;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{random_input, random_model};
    use crate::{Hysteresis, PlayModel};

    #[test]
    fn zero_gain_is_the_classical_model() {
        let (r, p) = random_model(80, 8);
        let m = RatePlay::new(r.clone(), p.clone(), 0.5, 0.0).unwrap();
        let v = random_input(81, 1000, 10.0);
        let (mut st, mut y) = (vec![0.0; 9], vec![0.0; 1000]);
        m.simulate_into(&v, 1000.0, &mut st, &mut y).unwrap();
        let classic = PlayModel::new(r, p, 0.5).unwrap().simulate(&v).unwrap();
        for (a, b) in y.iter().zip(&classic) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn inverse_is_exact() {
        let (r, p) = random_model(82, 6);
        let m = RatePlay::new(r, p, 0.4, 2e-4).unwrap();
        let y_d = random_input(83, 5000, 8.0);
        let (mut s_inv, mut s_plant) = (vec![0.0; 7], vec![0.0; 7]);
        let (mut v, mut y) = (vec![0.0; 5000], vec![0.0; 5000]);
        m.invert_into(&y_d, 1000.0, &mut s_inv, &mut v).unwrap();
        m.simulate_into(&v, 1000.0, &mut s_plant, &mut y).unwrap();
        for (a, b) in y.iter().zip(&y_d) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert_eq!(s_inv, s_plant);
        let mut bad = vec![0.0; 7];
        assert!(m.invert_into(&y_d, 1e4, &mut bad, &mut v).is_err()); // gain * fs = 2
    }
}
