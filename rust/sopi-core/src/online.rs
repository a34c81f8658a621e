//! Online identification of a POPI model: recursive least squares of its slopes, sample by
//! sample, with forgetting, so the model follows a stage that drifts (temperature, load,
//! ageing) while the loop runs.
//!
//! In the slopes a_0 = q, a_j = q + p_1 + ... + p_j (2.26) the model is linear,
//! y = a_0 (u - F_1) + a_1 (F_1 - F_2) + ... + a_n F_n (+ c), with F_j the play outputs of
//! the input seen so far (fixed thresholds, so the regressor does not depend on the
//! weights), and it is invertible (4.10-4.14) exactly when every a_j > 0.
//!
//! The estimate after sample k minimises the exponentially weighted squared error with a
//! fixed prior,
//!
//! ```text
//! sum_i lambda^(k-i) (y_i - phi_i' theta)^2 + (theta - theta_0)' R_0 (theta - theta_0),
//! ```
//!
//! kept recursively in information form: R_k = lambda R_{k-1} + phi phi' + (1 - lambda) R_0,
//! b_k = lambda b_{k-1} + phi y + (1 - lambda) R_0 theta_0 (which add up to R_0 + sum
//! lambda^(k-i) phi_i phi_i', and likewise b), theta = R^-1 b by a Cholesky factorisation
//! per sample. Forgetting with the prior ("stabilised forgetting") forgets only what the
//! data keep telling: a direction the input does not excite (a threshold it never
//! reaches, the rest at standstill) relaxes to the prior instead of winding up, which the
//! covariance form of exponential forgetting does without bound (and, after it loses
//! definiteness, with slopes of 1e20). R stays positive definite, R >= R_0.
//!
//! The model in use is that estimate projected onto the invertible models, a_j >= a floor,
//! in the metric of R (what the data determine least moves most), which for one active
//! slope is the constrained least-squares solution itself; the projection is recomputed
//! from R and b at every sample, so it never feeds back into the estimate.

use nalgebra::{DMatrix, DVector};

use crate::alloc;
use crate::check;
use crate::error::{Error, Result};
use crate::play::{play, PlayModel};
use crate::prelude::*;

/// Recursive least squares of a play model's slopes (and an output offset).
#[derive(Debug, Clone)]
pub struct OnlineFit {
    r: Vec<f64>,
    lambda: f64,
    offset: bool,
    floor: f64,
    // the prior: R_0 = I / covariance, theta_0
    prior: f64,
    theta0: DVector<f64>,
    // R, of which only the upper half (column j down to the diagonal) is kept current
    info: DMatrix<f64>,
    b: DVector<f64>,
    // the estimate in use (projected), its Cholesky factor's scratch
    theta: DVector<f64>,
    // the lower Cholesky factor of R, row-major (rows contiguous for the inner products)
    chol: Vec<f64>,
    inv_diag: Vec<f64>,
    // the play outputs of the input seen so far (deviations from the input offset)
    z: Vec<f64>,
    input_offset: Option<f64>,
    samples: u64,
    phi: DVector<f64>,
    col: DVector<f64>,
}

impl OnlineFit {
    /// Thresholds r (finite, strictly increasing, > 0), forgetting factor 0 < lambda <= 1,
    /// an output offset fitted too (`offset`), the prior slopes (one more than the
    /// thresholds) and output offset, the prior's covariance `covariance` I (large: little
    /// trust in it), the slope floor `min_slope` > 0, and the input offset (None: the first
    /// input sample).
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
        let mut theta0 = DVector::zeros(dim);
        for (i, a) in slopes.iter().enumerate() {
            theta0[i] = a.max(min_slope);
        }
        if offset {
            theta0[n + 1] = output_offset;
        }
        let prior = 1.0 / covariance;
        // (n + 1)^2 values twice, so fallible: n = 10^5 asked for 80 GB and aborted
        let cells = alloc::product("online fit's information matrix values", dim, dim)?;
        let mut info = alloc::zeros("online fit's information matrix values", cells)?;
        for i in 0..dim {
            info[i * dim + i] = prior;
        }
        let chol = alloc::zeros("online fit's Cholesky factor values", cells)?;
        Ok(Self {
            r: thresholds,
            lambda,
            offset,
            floor: min_slope,
            prior,
            info: DMatrix::from_vec(dim, dim, info),
            b: &theta0 * prior,
            theta: theta0.clone(),
            theta0,
            chol,
            inv_diag: vec![0.0; dim],
            z: vec![0.0; n],
            input_offset,
            samples: 0,
            phi: DVector::zeros(dim),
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

    /// The current model: a play model with weights p_j = a_j - a_{j-1} and q = a_0
    /// (an error only where its sums overflow, for data in the 1e300s).
    pub fn model(&self) -> Result<PlayModel> {
        let a = self.slopes();
        let p = a.windows(2).map(|w| w[1] - w[0]).collect();
        PlayModel::from_parts(self.r.clone(), p, a[0])
    }

    /// trace(R^-1), the estimate's covariance (up to the noise level).
    pub fn covariance_trace(&self) -> f64 {
        let mut m = self.clone();
        m.factor();
        let dim = m.theta.len();
        (0..dim)
            .map(|j| {
                m.solve_unit(j);
                m.col[j]
            })
            .sum()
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

    /// The lower Cholesky factor of R into `chol` (R is positive definite: R >= R_0),
    /// the reciprocals of its diagonal into `inv_diag`.
    ///
    /// Right-looking (outer products): once a column of the factor is known, it is taken
    /// off the rest of the matrix row by row, independent contiguous updates, where the
    /// left-looking order waits on one inner product and one division after another.
    fn factor(&mut self) {
        let dim = self.theta.len();
        let info = self.info.as_slice(); // column-major; its column i holds R_0i..R_ii
        let l = &mut self.chol;
        for i in 0..dim {
            l[i * dim..i * dim + i + 1].copy_from_slice(&info[i * dim..i * dim + i + 1]);
        }
        let c = self.col.as_mut_slice();
        for k in 0..dim {
            // rounding cannot take it below the prior's share, which R always holds, nor
            // below the rounding of R's own diagonal: with samples of 1e10 R_kk is 1e20
            // and more, the elimination's noise a million times the prior, and a pivot
            // left at the prior's share turned that noise into NaN estimates
            let noise = 4.0 * dim as f64 * f64::EPSILON * info[k * dim + k];
            let d = l[k * dim + k].max(self.prior * 1e-3).max(noise).sqrt();
            let inv = 1.0 / d;
            l[k * dim + k] = d;
            self.inv_diag[k] = inv;
            for i in k + 1..dim {
                let v = l[i * dim + k] * inv;
                l[i * dim + k] = v;
                c[i] = v;
            }
            // the trailing rows: R_ij -= L_ik L_jk for k < j <= i
            for i in k + 1..dim {
                let ci = c[i];
                let row = &mut l[i * dim + k + 1..i * dim + i + 1];
                for (w, &cj) in row.iter_mut().zip(&c[k + 1..=i]) {
                    *w -= ci * cj;
                }
            }
        }
    }

    /// x = R^-1 x in place (`chol` and `inv_diag` hold the factor).
    fn solve(&self, x: &mut DVector<f64>) {
        let dim = x.len();
        let (l, inv) = (&self.chol, &self.inv_diag);
        let x = x.as_mut_slice();
        for i in 0..dim {
            let row = &l[i * dim..i * dim + i];
            x[i] = (x[i] - dot(row, &x[..i])) * inv[i];
        }
        // L' x = y by columns of L' (rows of L): each solved value is taken off the rest
        // at once, an axpy over a contiguous row instead of a strided inner product
        for i in (0..dim).rev() {
            let xi = x[i] * inv[i];
            x[i] = xi;
            for (xk, &lik) in x[..i].iter_mut().zip(&l[i * dim..i * dim + i]) {
                *xk -= lik * xi;
            }
        }
    }

    /// `col` = R^-1 e_j.
    fn solve_unit(&mut self, j: usize) {
        let mut col = core::mem::take(&mut self.col);
        col.fill(0.0);
        col[j] = 1.0;
        self.solve(&mut col);
        self.col = col;
    }

    /// theta = R^-1 b, projected onto the invertible models in the metric of R: for each
    /// slope below the floor, in turn, the smallest such move that puts it on the floor,
    /// a few rounds; then a hard clamp for what rounding leaves.
    fn estimate(&mut self) {
        let slopes = self.r.len() + 1;
        self.factor();
        let mut theta = core::mem::take(&mut self.theta);
        theta.copy_from(&self.b);
        self.solve(&mut theta);
        // The model holds weights p_j = a_j - a_{j-1}, whose partial sums carry the rounding
        // of the largest slope: a floor below it (1e-6 under slopes of 1e11) would come
        // back as a slope of 0, and the model as not invertible. So the floor is at least
        // that rounding, with the margin the inverse's own test asks for.
        let top = theta.as_slice()[..slopes]
            .iter()
            .fold(0.0f64, |m, a| m.max(a.abs()));
        let k = slopes as f64;
        let floor = self.floor.max(16.0 * k * k * f64::EPSILON * top);
        for _ in 0..3 {
            let mut moved = false;
            for j in 0..slopes {
                let gap = floor - theta[j];
                if gap > 0.0 {
                    self.solve_unit(j);
                    if self.col[j] > 0.0 {
                        theta.axpy(gap / self.col[j], &self.col, 1.0);
                        moved = true;
                    }
                }
            }
            if !moved {
                break;
            }
        }
        for a in theta.as_mut_slice()[..slopes].iter_mut() {
            *a = a.max(floor);
        }
        self.theta = theta;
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
        // R = lambda R + phi phi' + (1 - lambda) R_0, b likewise
        let (lambda, leak) = (self.lambda, (1.0 - self.lambda) * self.prior);
        let dim = self.theta.len();
        let phi = self.phi.as_slice();
        let info = self.info.as_mut_slice();
        // only the half the factorisation reads (column j down to the diagonal, which is
        // row j up to it in the column-major storage): R stays symmetric where it is read
        for (j, &pj) in phi.iter().enumerate() {
            let col = &mut info[j * dim..j * dim + j + 1];
            for (r, &pk) in col.iter_mut().zip(phi) {
                *r = lambda * *r + pj * pk;
            }
            col[j] += leak;
        }
        for ((b, &p), &t0) in self.b.iter_mut().zip(phi).zip(self.theta0.iter()) {
            *b = lambda * *b + y * p + leak * t0;
        }
        self.estimate();
        self.samples += 1;
        error
    }
}

/// The inner product of `a` and `b` in four running sums: independent additions, so
/// the short products of the factorisation do not wait on one chain of roundings.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            s[i] += x[i] * y[i];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (s[0] + s[2]) + (s[1] + s[3]) + tail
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
        let m = of.model().unwrap();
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
        let m = of.model().unwrap();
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
    fn is_the_weighted_least_squares_with_a_prior() {
        // theta_k = argmin sum lambda^(k-i) (y_i - phi_i' theta)^2 + |theta - theta_0|^2 / c
        let v = random_input(3, 300, 5.0);
        let plant = PlayModel::new(vec![0.5, 1.5], vec![0.3, 0.2], 0.7).unwrap();
        let y = plant.simulate(&v).unwrap();
        let (lambda, c) = (0.97, 10.0);
        let theta0 = DVector::from_vec(vec![0.5, 0.5, 0.5, 0.1]);
        let mut of = OnlineFit::new(
            vec![0.5, 1.5],
            lambda,
            true,
            vec![0.5; 3],
            0.1,
            c,
            1e-9,
            Some(0.0),
        )
        .unwrap();
        let mut rows = Vec::new();
        let mut z = [0.0; 2];
        for (k, (&x, &t)) in v.iter().zip(&y).enumerate() {
            of.update(x, t).unwrap();
            z = [play(x, 0.5, z[0]), play(x, 1.5, z[1])];
            rows.push((DVector::from_vec(vec![x - z[0], z[0] - z[1], z[1], 1.0]), t));
            if k % 50 != 49 {
                continue;
            }
            let mut info = DMatrix::<f64>::identity(4, 4) / c;
            let mut b = &theta0 / c;
            for (i, (phi, t)) in rows.iter().enumerate() {
                let w = lambda.powi((k - i) as i32);
                info += phi * phi.transpose() * w;
                b += phi * (t * w);
            }
            let want = info.lu().solve(&b).unwrap();
            for j in 0..4 {
                assert!(
                    (of.theta[j] - want[j]).abs() < 1e-8 * (1.0 + want[j].abs()),
                    "{k}"
                );
            }
        }
    }

    #[test]
    fn a_block_is_its_samples_one_by_one() {
        let r: Vec<f64> = (1..=20).map(|j| 2.0 * j as f64).collect();
        let plant = PlayModel::exponential(2.0, 0.02, 0.03, 0.6, 20).unwrap();
        let v = random_input(4, 3000, 40.0);
        let y = plant.simulate(&v).unwrap();
        for sign in [1.0, -1.0] {
            // (falling data puts slopes on the floor: the projection runs too)
            let y: Vec<f64> = y.iter().map(|y| sign * y + 1.0).collect();
            let new = || {
                OnlineFit::new(r.clone(), 0.999, true, vec![1.0; 21], 0.0, 1e4, 1e-3, None).unwrap()
            };
            let (mut single, mut block) = (new(), new());
            let e1: Vec<f64> = v
                .iter()
                .zip(&y)
                .map(|(&a, &b)| single.update(a, b).unwrap())
                .collect();
            let mut e2 = vec![0.0; v.len()];
            for (k, range) in [(0, 1), (1, 700), (700, 3000)].iter().enumerate() {
                let (a, b) = *range;
                block
                    .update_block(&v[a..b], &y[a..b], &mut e2[a..b])
                    .unwrap_or_else(|e| panic!("block {k}: {e}"));
            }
            assert_eq!(e1, e2);
            assert_eq!(single.slopes(), block.slopes());
            assert_eq!(single.output_offset(), block.output_offset());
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
        // the directions the rest does not excite stay at the prior's covariance
        let trace = of.covariance_trace();
        assert!(trace.is_finite() && trace <= 10.0 * 4.0 * 1.0001, "{trace}");
        assert!(of.theta.iter().all(|t| t.is_finite()));
    }
}
