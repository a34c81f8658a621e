//! The rate-independent Bouc-Wen model for piezo actuators (n = 1):
//!
//!   y = d u - h,   dh/dt = alpha d du/dt - beta |du/dt| h - gamma du/dt |h|.
//!
//! Dividing by du/dt removes time: on a monotone stretch with direction sigma = sgn(du),
//! dh/du = alpha d - (beta sigma + gamma sgn(h)) h, a linear ODE in u while h keeps its sign.
//! Each input increment is therefore integrated exactly, in closed form, split where h
//! crosses zero, so the model is exactly rate independent and needs no time step.
//!
//! State layout: `[h, u_prev]`, zero initially.

use crate::check;
use crate::error::{Error, Result};
use crate::model::Hysteresis;
use crate::solve::{Monotone, Solved};

/// Rate-independent Bouc-Wen model with exponent n = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct BoucWen {
    d: f64,
    alpha: f64,
    beta: f64,
    gamma: f64,
}

impl BoucWen {
    /// d > 0 (piezo coefficient), alpha >= 0, and beta + gamma > 0, beta - gamma >= 0 so
    /// that h stays bounded by alpha d / (beta + gamma) (bounded-input bounded-output).
    pub fn new(d: f64, alpha: f64, beta: f64, gamma: f64) -> Result<Self> {
        for (what, x) in [("d", d), ("alpha", alpha), ("beta", beta), ("gamma", gamma)] {
            check::finite_scalar(what, x)?;
        }
        let invalid = |what, reason: &str| Error::InvalidParameter {
            what,
            reason: reason.to_string(),
        };
        if d <= 0.0 {
            return Err(invalid("d", "the piezo coefficient d must be > 0"));
        }
        if alpha < 0.0 {
            return Err(invalid("alpha", "alpha must be >= 0"));
        }
        if beta + gamma <= 0.0 || beta - gamma < 0.0 {
            return Err(invalid(
                "beta/gamma",
                "need beta + gamma > 0 and beta >= gamma for a bounded hysteresis",
            ));
        }
        if alpha * 2.0 * beta >= beta + gamma {
            return Err(invalid(
                "alpha",
                "outside the monotone range: need alpha < (beta + gamma) / (2 beta), or the \
                 output falls while the input rises and no inverse exists",
            ));
        }
        Ok(Self {
            d,
            alpha,
            beta,
            gamma,
        })
    }

    pub fn d(&self) -> f64 {
        self.d
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    pub fn beta(&self) -> f64 {
        self.beta
    }

    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The least slope dy/du over every reachable state: d (1 - 2 alpha beta / (beta +
    /// gamma)), positive in the monotone range (h stays within alpha d / (beta + gamma)).
    pub fn min_slope(&self) -> f64 {
        self.d * (1.0 - 2.0 * self.alpha * self.beta / (self.beta + self.gamma))
    }

    /// h after the input moves by `du` from a state with hysteretic part `h`.
    pub fn advance_h(&self, mut h: f64, du: f64) -> f64 {
        if du == 0.0 {
            return h;
        }
        let sigma = du.signum();
        let a = self.alpha * self.d;
        let mut rest = du;
        // At most two pieces: one up to the zero crossing of h, one after it.
        for _ in 0..2 {
            let s_h = if h != 0.0 { h.signum() } else { sigma };
            let k = self.beta * sigma + self.gamma * s_h;
            if h * sigma < 0.0 {
                // h moves toward 0; find the increment at which it gets there.
                let to_zero = if k == 0.0 {
                    Some(-h / a)
                } else {
                    let ratio = (a - k * h) / a;
                    (ratio > 0.0).then(|| ratio.ln() / k)
                };
                if let Some(dz) = to_zero {
                    if dz.is_finite() && dz.abs() < rest.abs() {
                        h = 0.0;
                        rest -= dz;
                        continue;
                    }
                }
            }
            return solve(h, a, k, rest);
        }
        h
    }
}

/// h(u0 + du) for dh/du = a - k h with h(u0) = h.
#[inline]
fn solve(h: f64, a: f64, k: f64, du: f64) -> f64 {
    if k == 0.0 {
        h + a * du
    } else {
        let target = a / k;
        // exp_m1 keeps small increments accurate
        h - (h - target) * (-(-k * du).exp_m1())
    }
}

impl Hysteresis for BoucWen {
    fn state_len(&self) -> usize {
        2
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("Bouc-Wen state", 2, state.len())?;
        check::finite("Bouc-Wen state", state)
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let h = self.advance_h(state[0], x - state[1]);
        state[0] = h;
        state[1] = x;
        self.d * x - h
    }

    #[inline]
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        self.d * x - self.advance_h(state[0], x - state[1])
    }
}

impl Monotone for BoucWen {
    fn last_input(&self, state: &[f64]) -> f64 {
        state[1]
    }

    /// y(u) = d u - h(u) rises with a slope in [min_slope, d] from every state.
    fn min_slope(&self) -> f64 {
        self.min_slope()
    }

    fn check_monotone(&self) -> Result<()> {
        // `new` admits only the monotone range
        Ok(())
    }
}

/// The exact inverse of a Bouc-Wen plant as a model: desired output in, input out. Its
/// state is the plant's, `[h, u_prev]`, tracked as the plant would see the commands; the
/// one-step map is continuous and increasing, so the solver meets targets to rounding.
pub type BoucWenInverse = Solved<BoucWen>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::random_input;

    /// Fine explicit integration of the ODE, for comparison.
    fn euler(m: &BoucWen, v: &[f64], substeps: usize) -> Vec<f64> {
        let (mut h, mut prev) = (0.0, 0.0);
        v.iter()
            .map(|&x| {
                let du = (x - prev) / substeps as f64;
                for _ in 0..substeps {
                    h += m.alpha * m.d * du - m.beta * du.abs() * h - m.gamma * du * h.abs();
                }
                prev = x;
                m.d * x - h
            })
            .collect()
    }

    #[test]
    fn matches_fine_integration() {
        let m = BoucWen::new(1.2, 0.4, 0.03, 0.01).unwrap();
        let v = random_input(60, 2000, 40.0);
        let exact = m.simulate(&v).unwrap();
        let approx = euler(&m, &v, 2000);
        for (a, b) in exact.iter().zip(&approx) {
            assert!((a - b).abs() < 1e-3 * (1.0 + a.abs()), "{a} {b}");
        }
    }

    #[test]
    fn rate_independent() {
        // Splitting every increment into ten leaves the outputs unchanged.
        let m = BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap();
        let v = random_input(61, 500, 30.0);
        let mut fine = Vec::new();
        let mut prev = 0.0;
        for &x in &v {
            for k in 1..=10 {
                fine.push(prev + (x - prev) * k as f64 / 10.0);
            }
            prev = x;
        }
        let coarse = m.simulate(&v).unwrap();
        let y = m.simulate(&fine).unwrap();
        for (k, c) in coarse.iter().enumerate() {
            assert!((y[10 * k + 9] - c).abs() < 1e-9, "{} {}", y[10 * k + 9], c);
        }
    }

    #[test]
    fn stays_bounded_and_rejects_bad_parameters() {
        let m = BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap();
        let bound = 0.3 / (0.02 + 0.005) + 1e-9;
        let v = random_input(62, 5000, 200.0);
        let mut state = m.zero_state();
        for &x in &v {
            m.advance(&mut state, x);
            assert!(state[0].abs() <= bound);
        }
        assert!(BoucWen::new(0.0, 0.3, 0.02, 0.0).is_err());
        assert!(BoucWen::new(1.0, 0.3, 0.01, 0.02).is_err());
        assert!(BoucWen::new(1.0, f64::NAN, 0.01, 0.0).is_err());
        // alpha at (beta + gamma) / (2 beta) = 0.75 is outside the monotone range
        assert!(BoucWen::new(1.0, 0.75, 0.04, 0.02).is_err());
    }

    #[test]
    fn inverse_cancels_the_plant() {
        for (d, a, b, g) in [
            (1.06, 0.2, 0.04, 0.02),
            (2.0, 0.6, 0.05, 0.01),
            (0.5, 0.3, 0.1, 0.0),
        ] {
            let plant = BoucWen::new(d, a, b, g).unwrap();
            let inv = BoucWenInverse::new(plant.clone(), Default::default()).unwrap();
            let y_d = random_input(70, 20_000, 40.0);
            let mut s_inv = inv.zero_state();
            let mut s_plant = plant.zero_state();
            for &y in &y_d {
                let u = inv.advance(&mut s_inv, y);
                let out = plant.advance(&mut s_plant, u);
                assert!((out - y).abs() <= 1e-9 * (1.0 + y.abs()), "{out} vs {y}");
            }
        }
    }
}
