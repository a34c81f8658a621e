//! The exact inverse of a POPI model (Krejci and Kuhnen; 4.10-4.14), as a play model and
//! as a stop model plus a linear term (the exact compensator).

use crate::error::{Error, Result};
use crate::play::PlayModel;
use crate::stop::StopModel;

/// The inverse's parameters: thresholds h_j, weights p'_j, linear term q' and the last
/// slope a_n = q + sum p (its reciprocal is the compensator's linear term).
struct Inverse {
    h: Vec<f64>,
    p: Vec<f64>,
    q: f64,
    last_slope: f64,
}

/// The slopes a_j = q + p_1 + ... + p_j of the loading curve must all be positive.
/// An operator with r = 0 is the identity, so it joins q in a_0.
fn inverse_parameters(m: &PlayModel) -> Result<Inverse> {
    let (r, p) = (m.thresholds(), m.weights());
    let skip = usize::from(r.first() == Some(&0.0));
    let mut slope = m.q() + p[..skip].iter().sum::<f64>();
    // A slope within the rounding of the partial sums is zero: a stop model with q = 0
    // has q + sum g - g_1 - ... - g_n = 0 exactly, but computed it may come out 1e-16,
    // whose inverse (1e16) would be a silently wrong compensator.
    let noise = 4.0
        * (r.len() as f64 + 1.0)
        * f64::EPSILON
        * (m.q().abs() + p.iter().map(|x| x.abs()).sum::<f64>());
    let not_invertible = |reason: String| Error::NotInvertible {
        reason: format!("the play model cannot be inverted: {reason}"),
    };
    if !slope.is_finite() {
        return Err(not_invertible(format!("its slope {slope} overflows")));
    }
    if slope <= noise {
        let reason = if skip == 1 {
            format!("q + p_1 = {slope} (with r_1 = 0) must be > 0")
        } else {
            format!("q = {slope} must be > 0 (the initial slope of the loading curve)")
        };
        return Err(not_invertible(reason));
    }
    let q_inv = 1.0 / slope;
    let n = r.len() - skip;
    let (mut h, mut p_inv) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut h_prev, mut r_prev) = (0.0, 0.0);
    for j in skip..r.len() {
        // (4.12) in incremental form: h_j = h_{j-1} + a_{j-1} (r_j - r_{j-1}).
        let hj = h_prev + slope * (r[j] - r_prev);
        let next = slope + p[j];
        if !next.is_finite() {
            return Err(not_invertible(format!(
                "the partial sum q + p_1 + ... + p_{} = {next} overflows",
                j + 1
            )));
        }
        if next <= noise {
            return Err(not_invertible(format!(
                "the partial sum q + p_1 + ... + p_{} = {next} must be > 0 (the loading \
                 curve would stop rising; values within {noise:.1e} are rounding)",
                j + 1
            )));
        }
        // (4.13): p'_j = -p_j / (a_j a_{j-1}).
        p_inv.push(-p[j] / (next * slope));
        h.push(hj);
        h_prev = hj;
        r_prev = r[j];
        slope = next;
    }
    Ok(Inverse {
        h,
        p: p_inv,
        q: q_inv,
        last_slope: slope,
    })
}

impl PlayModel {
    /// The exact inverse Phi^{-1} (4.10-4.14): a play model with thresholds
    /// h_j = q r_j + sum_{i<j} p_i (r_j - r_i), weights
    /// p'_j = -p_j / ((q + sum_{i<=j} p_i)(q + sum_{i<j} p_i)) and linear term 1/q.
    ///
    /// Fails when a slope q + p_1 + ... + p_j is not positive: the model is then not
    /// strictly increasing and has no inverse.
    pub fn inverse(&self) -> Result<PlayModel> {
        let inv = inverse_parameters(self)?;
        PlayModel::new(inv.h, inv.p, inv.q)
    }

    /// The exact inverse written as a stop model plus a linear term, substituting
    /// F_h = v - E_h in (4.14): linear term q' + sum p'_j = 1/(q + sum p_j), stop
    /// weights -p'_j. Fed to this plant, it reproduces its input to rounding.
    pub fn compensator(&self) -> Result<StopModel> {
        let inv = inverse_parameters(self)?;
        let g = inv.p.iter().map(|p| -p).collect();
        StopModel::new(inv.h, g, 1.0 / inv.last_slope)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Hysteresis, Model};
    use crate::series::Series;
    use crate::testing::{max_abs_diff, random_input, random_model};

    fn identity_error(first: Model, second: Model, v: &[f64]) -> f64 {
        let y = Series::new(vec![first, second])
            .unwrap()
            .simulate(v)
            .unwrap();
        max_abs_diff(&y, v)
    }

    #[test]
    fn inverse_and_compensator_cancel_the_plant() {
        for seed in 0..20 {
            let (r, p) = random_model(seed, 1 + seed as usize % 12);
            let plant = PlayModel::new(r, p, 0.3 + 0.05 * seed as f64).unwrap();
            let v = random_input(100 + seed, 20_000, 30.0);
            let inv = plant.inverse().unwrap();
            let comp = plant.compensator().unwrap();
            let (pl, iv, cp) = (
                Model::Play(plant.clone()),
                Model::Play(inv),
                Model::Stop(comp),
            );
            assert!(identity_error(iv.clone(), pl.clone(), &v) < 1e-9);
            assert!(identity_error(pl.clone(), iv, &v) < 1e-9);
            assert!(identity_error(cp, pl, &v) < 1e-9);
        }
    }

    #[test]
    fn follows_4_12_and_4_13_literally() {
        let (r, p) = random_model(40, 9);
        let q = 0.7;
        let inv = PlayModel::new(r.clone(), p.clone(), q)
            .unwrap()
            .inverse()
            .unwrap();
        for j in 0..r.len() {
            let h: f64 = q * r[j] + (0..j).map(|i| p[i] * (r[j] - r[i])).sum::<f64>();
            let a_j: f64 = q + p[..=j].iter().sum::<f64>();
            let a_prev: f64 = q + p[..j].iter().sum::<f64>();
            assert!((inv.thresholds()[j] - h).abs() < 1e-12 * h);
            assert!((inv.weights()[j] + p[j] / (a_j * a_prev)).abs() < 1e-14);
        }
        assert_eq!(inv.q(), 1.0 / q);
    }

    #[test]
    fn inverse_of_inverse_is_the_plant() {
        let (r, p) = random_model(41, 10);
        let plant = PlayModel::new(r, p, 0.65).unwrap();
        let back = plant.inverse().unwrap().inverse().unwrap();
        assert!(max_abs_diff(back.thresholds(), plant.thresholds()) < 1e-12);
        assert!(max_abs_diff(back.weights(), plant.weights()) < 1e-12);
        assert!((back.q() - plant.q()).abs() < 1e-12);
    }

    #[test]
    fn compensator_linear_term_is_one_over_total_slope() {
        let plant = PlayModel::new(vec![1.0, 2.0], vec![0.5, 0.25], 0.25).unwrap();
        let comp = plant.compensator().unwrap();
        assert_eq!(comp.q(), 1.0);
        assert!(comp.weights().iter().all(|&g| g > 0.0));
    }

    #[test]
    fn zero_threshold_joins_the_linear_term() {
        let plant = PlayModel::new(vec![0.0, 1.0], vec![0.5, 0.25], 0.0).unwrap();
        let inv = plant.inverse().unwrap();
        assert_eq!(inv.q(), 2.0);
        assert_eq!(inv.n(), 1);
        let v = random_input(42, 5000, 4.0);
        let e = identity_error(Model::Play(inv), Model::Play(plant), &v);
        assert!(e < 1e-12);
    }

    #[test]
    fn refuses_models_without_inverse() {
        let no_q = PlayModel::new(vec![1.0], vec![1.0], 0.0).unwrap();
        let err = no_q.inverse().unwrap_err();
        assert!(matches!(err, Error::NotInvertible { .. }));
        assert!(err.to_string().contains("q = 0"));
        let falling = PlayModel::new(vec![1.0, 2.0], vec![-0.5, -0.6], 1.0).unwrap();
        let err = falling.compensator().unwrap_err();
        assert!(err.to_string().contains("p_2"), "{err}");
        // a negative weight that keeps every slope positive is fine
        let fine = PlayModel::new(vec![1.0, 2.0], vec![-0.5, 0.6], 1.0).unwrap();
        assert!(fine.inverse().is_ok());
        assert!(PlayModel::new(vec![], vec![], -1.0)
            .unwrap()
            .inverse()
            .is_err());
    }
}
