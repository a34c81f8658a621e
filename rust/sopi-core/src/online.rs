//! Online identification of a POPI model: recursive least squares of its slopes, sample by
//! sample, with forgetting, so the model follows a stage that drifts (temperature, load,
//! ageing) while the loop runs.
//!
//! In the slopes a_0 = q, a_j = q + p_1 + ... + p_j (2.26) the model is linear,
//! y = a_0 (u - F_1) + a_1 (F_1 - F_2) + ... + a_n F_n (+ c), with F_j the play outputs of
//! the input seen so far (fixed thresholds, so the regressor does not depend on the
//! weights), and it is invertible (4.10-4.14) exactly when every a_j > 0. Each update is the
//! textbook exponentially weighted recursive least squares,
//!
//!     k = P phi / (lambda + phi' P phi),  theta += k (y - phi' theta),
//!     P = (P - k phi' P) / lambda,
//!
//! with P kept as U D U' (U unit upper triangular, D diagonal > 0: Bierman's U-D update),
//! since the plain update loses positive definiteness in long runs, after which forgetting
//! amplifies the negative direction without bound (seen: slopes of 1e20 after 4000 samples).
//! Each update is followed by a projection onto the invertible models: every slope is kept
//! at or above a floor. Forgetting is suspended while the covariance's trace exceeds its
//! starting value (no wind-up while the input does not excite the model, e.g. at rest).

use nalgebra::{DMatrix, DVector};

use crate::check;
use crate::error::{Error, Result};
use crate::play::{play, PlayModel};

/// Recursive least squares of a play model's slopes (and an output offset).
#[derive(Debug, Clone)]
pub struct OnlineFit {
    r: Vec<f64>,
    lambda: f64,
    offset: bool,
    floor: f64,
    theta: DVector<f64>,
    // P = U D U'
    u: DMatrix<f64>,
    d: DVector<f64>,
    trace_max: f64,
    // the play outputs of the input seen so far (deviations from the input offset)
    z: Vec<f64>,
    input_offset: Option<f64>,
    samples: u64,
    phi: DVector<f64>,
    f: DVector<f64>,
    g: DVector<f64>,
    col: DVector<f64>,
}

impl OnlineFit {
    /// Thresholds r (finite, strictly increasing, > 0), forgetting factor 0 < lambda <= 1,
    /// an output offset fitted too (`offset`), the initial slopes (one more than the
    /// thresholds, each >= `min_slope`) and output offset, the initial covariance
    /// `covariance` I (large: little trust in the start), the slope floor `min_slope` > 0,
    /// and the input offset (None: the first input sample).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        thresholds: Vec<f64>,
        lambda: f64,
        offset: bool,
        slopes: Vec<f64>,
        output_offset: f64,
        covariance: f64,
        min_slope: f64,
        input_offset: Option<f64>,
    ) -> Result<Self> {
        check::thresholds("thresholds", &thresholds, false)?;
        let n = thresholds.len();
        check::length("initial slopes", n + 1, slopes.len())?;
        check::finite("initial slopes", &slopes)?;
        for (what, x) in [
            ("forgetting", lambda),
            ("covariance", covariance),
            ("min_slope", min_slope),
            ("output offset", output_offset),
        ] {
            check::finite_scalar(what, x)?;
        }
        let bad =
            |what: &'static str, reason: String| Err(Error::InvalidParameter { what, reason });
        if !(lambda > 0.0 && lambda <= 1.0) {
            return bad("forgetting", format!("must be in (0, 1], got {lambda}"));
        }
        if covariance <= 0.0 {
            return bad("covariance", format!("must be > 0, got {covariance}"));
        }
        if min_slope <= 0.0 {
            return bad("min_slope", format!("must be > 0, got {min_slope}"));
        }
        if let Some(x0) = input_offset {
            check::finite_scalar("input offset", x0)?;
        }
        let dim = n + 1 + usize::from(offset);
        let mut theta = DVector::zeros(dim);
        for (i, a) in slopes.iter().enumerate() {
            theta[i] = a.max(min_slope);
        }
        if offset {
            theta[n + 1] = output_offset;
        }
        Ok(Self {
            r: thresholds,
            lambda,
            offset,
            floor: min_slope,
            theta,
            u: DMatrix::identity(dim, dim),
            d: DVector::from_element(dim, covariance),
            trace_max: covariance * dim as f64,
            z: vec![0.0; n],
            input_offset,
            samples: 0,
            phi: DVector::zeros(dim),
            f: DVector::zeros(dim),
            g: DVector::zeros(dim),
            col: DVector::zeros(dim),
        })
    }

    pub fn thresholds(&self) -> &[f64] {
        &self.r
    }

    /// The slopes a_0..a_n of the current model.
    pub fn slopes(&self) -> &[f64] {
        &self.theta.as_slice()[..self.r.len() + 1]
    }

    /// The current output offset (0 without `offset`).
    pub fn output_offset(&self) -> f64 {
        if self.offset {
            self.theta[self.r.len() + 1]
        } else {
            0.0
        }
    }

    /// The input offset (None until the first sample when not given).
    pub fn input_offset(&self) -> Option<f64> {
        self.input_offset
    }

    /// Samples seen.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The play outputs of the input seen so far.
    pub fn play_state(&self) -> &[f64] {
        &self.z
    }

    /// The current model: a play model with weights p_j = a_j - a_{j-1} and q = a_0.
    pub fn model(&self) -> PlayModel {
        let a = self.slopes();
        let p = a.windows(2).map(|w| w[1] - w[0]).collect();
        PlayModel::from_parts_unchecked(self.r.clone(), p, a[0])
    }

    /// One sample: the model's prediction error before the update (a priori).
    pub fn update(&mut self, v: f64, y: f64) -> Result<f64> {
        check::finite_scalar("v", v)?;
        check::finite_scalar("y", y)?;
        Ok(self.advance(v, y))
    }

    /// A block of samples; the a priori errors into `errors`. Nothing changes when an
    /// input is invalid.
    pub fn update_block(&mut self, v: &[f64], y: &[f64], errors: &mut [f64]) -> Result<()> {
        check::length("y", v.len(), y.len())?;
        check::length("errors", v.len(), errors.len())?;
        check::finite("v", v)?;
        check::finite("y", y)?;
        for ((&v, &y), e) in v.iter().zip(y).zip(errors.iter_mut()) {
            *e = self.advance(v, y);
        }
        Ok(())
    }

    /// The projection onto the invertible models, in the metric of P^-1 (what the least
    /// squares trust least moves most): for each slope below the floor, in turn, the
    /// smallest such move that puts it on the floor, a few rounds; then a hard clamp for
    /// what rounding leaves. Clamping alone lets the other slopes run away (to 1e24 on a
    /// sign-inverted record) to make up for the pinned one.
    fn project(&mut self, slopes: usize) {
        for _ in 0..3 {
            let mut moved = false;
            for j in 0..slopes {
                let gap = self.floor - self.theta[j];
                if gap > 0.0 {
                    self.p_column(j);
                    let pjj = self.col[j];
                    if pjj > 0.0 {
                        self.theta.axpy(gap / pjj, &self.col, 1.0);
                        moved = true;
                    }
                }
            }
            if !moved {
                break;
            }
        }
        for a in self.theta.as_mut_slice()[..slopes].iter_mut() {
            *a = a.max(self.floor);
        }
    }

    /// Column j of P = U D U' into `col`.
    fn p_column(&mut self, j: usize) {
        let dim = self.d.len();
        // w = D U' e_j: w_k = d_k U_jk for k >= j (U is unit upper triangular)
        for k in 0..dim {
            self.g[k] = if k < j {
                0.0
            } else {
                self.d[k] * self.u[(j, k)]
            };
        }
        for i in 0..dim {
            let mut s = 0.0;
            for k in i.max(j)..dim {
                s += self.u[(i, k)] * self.g[k];
            }
            self.col[i] = s;
        }
    }

    /// trace(P) = sum_k d_k sum_i U_ik^2.
    pub fn covariance_trace(&self) -> f64 {
        let dim = self.d.len();
        (0..dim)
            .map(|k| self.d[k] * (0..=k).map(|i| self.u[(i, k)].powi(2)).sum::<f64>())
            .sum()
    }

    /// Bierman's U-D measurement update with forgetting `lambda`: updates U and D and
    /// returns the gain P phi / (lambda + phi' P phi) in `g`, scaled: g / beta is the gain.
    fn ud_update(&mut self, lambda: f64) -> f64 {
        let dim = self.d.len();
        // f = U' phi, g = D f
        for j in 0..dim {
            let mut s = self.phi[j];
            for i in 0..j {
                s += self.u[(i, j)] * self.phi[i];
            }
            self.f[j] = s;
            self.g[j] = self.d[j] * s;
        }
        let mut beta = lambda;
        for j in 0..dim {
            let previous = beta;
            beta += self.f[j] * self.g[j];
            self.d[j] *= previous / (beta * lambda);
            let mu = -self.f[j] / previous;
            let gj = self.g[j];
            for i in 0..j {
                let t = self.u[(i, j)];
                self.u[(i, j)] = t + self.g[i] * mu;
                self.g[i] += t * gj;
            }
        }
        beta
    }

    fn advance(&mut self, v: f64, y: f64) -> f64 {
        let x0 = *self.input_offset.get_or_insert(v);
        let u = v - x0;
        let n = self.r.len();
        for (z, &r) in self.z.iter_mut().zip(&self.r) {
            *z = play(u, r, *z);
        }
        // the regressor in slope form
        let phi = &mut self.phi;
        if n == 0 {
            phi[0] = u;
        } else {
            phi[0] = u - self.z[0];
            for j in 1..n {
                phi[j] = self.z[j - 1] - self.z[j];
            }
            phi[n] = self.z[n - 1];
        }
        if self.offset {
            phi[n + 1] = 1.0;
        }
        let error = y - phi.dot(&self.theta);
        let lambda = if self.covariance_trace() <= self.trace_max {
            self.lambda
        } else {
            1.0
        };
        let beta = self.ud_update(lambda);
        if beta.is_finite() && beta > 0.0 {
            self.theta.axpy(error / beta, &self.g, 1.0);
            self.project(n + 1);
        }
        self.samples += 1;
        error
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Hysteresis;
    use crate::testing::random_input;

    #[test]
    fn recovers_a_fixed_play_model() {
        let plant = PlayModel::exponential(3.548, 0.097, 0.034, 0.65, 10).unwrap();
        let v = random_input(1, 20_000, 40.0);
        let y: Vec<f64> = plant
            .simulate(&v)
            .unwrap()
            .iter()
            .map(|y| y + 3.0)
            .collect();
        let mut of = OnlineFit::new(
            plant.thresholds().to_vec(),
            1.0,
            true,
            vec![1.0; 11],
            0.0,
            1e4,
            1e-9,
            Some(0.0),
        )
        .unwrap();
        let mut e = vec![0.0; v.len()];
        of.update_block(&v, &y, &mut e).unwrap();
        let m = of.model();
        for (a, b) in m.weights().iter().zip(plant.weights()) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        assert!((m.q() - plant.q()).abs() < 1e-6);
        assert!((of.output_offset() - 3.0).abs() < 1e-5);
        assert!(e[e.len() - 1].abs() < 1e-6);
    }

    #[test]
    fn keeps_every_slope_above_the_floor() {
        // an output that falls as the input rises: unconstrained, the slopes go negative
        let v = random_input(2, 5000, 10.0);
        let y: Vec<f64> = v.iter().map(|v| -2.0 * v).collect();
        let mut of = OnlineFit::new(
            vec![1.0, 3.0],
            0.99,
            false,
            vec![1.0; 3],
            0.0,
            1e3,
            1e-3,
            None,
        )
        .unwrap();
        let mut e = vec![0.0; v.len()];
        of.update_block(&v, &y, &mut e).unwrap();
        assert!(of.slopes().iter().all(|a| *a >= 1e-3));
        let m = of.model();
        assert!(m.compensator().is_ok(), "{m:?} {:?}", m.compensator());
    }

    #[test]
    fn rejects_bad_settings_and_samples() {
        let new = |lambda, cov, floor| {
            OnlineFit::new(
                vec![1.0],
                lambda,
                true,
                vec![1.0, 1.0],
                0.0,
                cov,
                floor,
                None,
            )
        };
        assert!(new(0.0, 1.0, 1e-6).is_err());
        assert!(new(1.5, 1.0, 1e-6).is_err());
        assert!(new(0.9, 0.0, 1e-6).is_err());
        assert!(new(0.9, 1.0, 0.0).is_err());
        assert!(OnlineFit::new(vec![1.0], 0.9, true, vec![1.0], 0.0, 1.0, 1e-6, None).is_err());
        let mut of = new(0.9, 1.0, 1e-6).unwrap();
        assert!(of.update(f64::NAN, 1.0).is_err());
        let mut e = vec![0.0; 2];
        assert!(of.update_block(&[1.0, 2.0], &[1.0], &mut e).is_err());
        assert_eq!(of.samples(), 0);
    }

    #[test]
    fn the_u_d_update_is_recursive_least_squares() {
        // a few samples, where the plain update is still exact: the same estimates
        let v = random_input(3, 40, 5.0);
        let plant = PlayModel::new(vec![0.5, 1.5], vec![0.3, 0.2], 0.7).unwrap();
        let y = plant.simulate(&v).unwrap();
        let mut of = OnlineFit::new(
            vec![0.5, 1.5],
            0.97,
            true,
            vec![0.5; 3],
            0.1,
            10.0,
            1e-9,
            Some(0.0),
        )
        .unwrap();
        let dim = 4;
        let mut p = DMatrix::<f64>::identity(dim, dim) * 10.0;
        let mut theta = DVector::from_vec(vec![0.5, 0.5, 0.5, 0.1]);
        let mut z = [0.0; 2];
        for (&x, &t) in v.iter().zip(&y) {
            of.update(x, t).unwrap();
            z = [play(x, 0.5, z[0]), play(x, 1.5, z[1])];
            let phi = DVector::from_vec(vec![x - z[0], z[0] - z[1], z[1], 1.0]);
            // forgetting suspended while the trace exceeds its start, 40
            let lambda = if p.trace() <= 40.0 { 0.97 } else { 1.0 };
            let pphi = &p * &phi;
            let den = lambda + phi.dot(&pphi);
            theta += &pphi * ((t - phi.dot(&theta)) / den);
            p = (&p - &pphi * pphi.transpose() / den) / lambda;
            for k in 0..dim {
                assert!((of.theta[k] - theta[k]).abs() < 1e-9 * (1.0 + theta[k].abs()));
            }
            assert!((of.covariance_trace() - p.trace()).abs() < 1e-9 * p.trace());
        }
    }

    #[test]
    fn no_wind_up_at_rest() {
        let mut of = OnlineFit::new(
            vec![1.0, 2.0],
            0.95,
            true,
            vec![1.0; 3],
            0.0,
            10.0,
            1e-6,
            None,
        )
        .unwrap();
        for _ in 0..100_000 {
            of.update(5.0, 5.0).unwrap();
        }
        // it may overshoot the cap by one division by lambda, never more
        let trace = of.covariance_trace();
        assert!(trace.is_finite() && trace <= of.trace_max / 0.95 * 1.0001);
        assert!(of.theta.iter().all(|t| t.is_finite()));
    }
}
