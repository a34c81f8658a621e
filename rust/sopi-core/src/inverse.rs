//! The exact inverse of a POPI model (Krejci and Kuhnen; 4.10-4.14), as a play model and
//! as a stop model plus a linear term (the exact compensator).

use crate::alloc;
use crate::error::{Error, Result};
use crate::play::PlayModel;
use crate::prelude::*;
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
    // (each term scaled by epsilon first, so that the bound itself cannot overflow)
    let noise = 4.0
        * (r.len() as f64 + 1.0)
        * (m.q().abs() * f64::EPSILON + p.iter().map(|x| x.abs() * f64::EPSILON).sum::<f64>());
    let not_invertible = |reason: String| Error::NotInvertible {
        reason: format!("the play model cannot be inverted: {reason}"),
    };
    let within_noise = |what: String, value: f64| {
        let why = if value > 0.0 {
            format!(
                "{what} = {value:e} is positive but within the rounding of the weights' \
                 partial sums ({noise:.1e}) of zero, so the inverse's slopes (its \
                 reciprocal) would be rounding noise"
            )
        } else {
            format!("{what} = {value:e} must be > 0")
        };
        not_invertible(why)
    };
    if !slope.is_finite() {
        return Err(not_invertible(format!("its slope {slope:e} overflows")));
    }
    if slope <= noise {
        let what = if skip == 1 {
            "q + p_1 (with r_1 = 0)".to_string()
        } else {
            "q (the initial slope of the loading curve)".to_string()
        };
        return Err(within_noise(what, slope));
    }
    let q_inv = 1.0 / slope;
    if !q_inv.is_finite() {
        return Err(not_invertible(format!(
            "the inverse's linear term 1 / q = 1 / {slope:e} overflows"
        )));
    }
    let n = r.len() - skip;
    let (mut h, mut p_inv) = (
        alloc::with_capacity("inverse thresholds", n)?,
        alloc::with_capacity("inverse weights", n)?,
    );
    let (mut h_prev, mut r_prev) = (0.0, 0.0);
    // a_{i-1} of the first operator on the current (last pushed) threshold
    let mut group_slope = slope;
    for j in skip..r.len() {
        // (4.12) in incremental form: h_j = h_{j-1} + a_{j-1} (r_j - r_{j-1}).
        let hj = h_prev + slope * (r[j] - r_prev);
        let next = slope + p[j];
        if !next.is_finite() {
            return Err(not_invertible(format!(
                "the partial sum q + p_1 + ... + p_{} = {next:e} overflows",
                j + 1
            )));
        }
        if next <= noise {
            return Err(within_noise(
                format!("the partial sum q + p_1 + ... + p_{}", j + 1),
                next,
            ));
        }
        // (4.13): p'_j = -p_j / (a_j a_{j-1}), divided in turn: the product of two tiny
        // slopes would underflow to 0 (and give 0 / 0 for p_j = 0)
        let pj = -(p[j] / next) / slope;
        if !(pj.is_finite() && hj.is_finite()) {
            return Err(not_invertible(format!(
                "the inverse's operator {} overflows (threshold {hj:e}, weight {pj:e}): \
                 the slopes a_{j0} = {slope:e} and a_{} = {next:e} of the loading curve are \
                 too small for it in doubles",
                j + 1 - skip,
                j + 1,
                j0 = j,
            )));
        }
        if hj <= h_prev && !h.is_empty() {
            // a_{j-1} (r_j - r_{j-1}) below half an ulp of h: the two thresholds round to
            // one, and two operators on one threshold are one whose weight is the sum,
            // 1/a_j - 1/a_{i-1} for the operators i..j merged (telescoping p'_i = 1/a_i -
            // 1/a_{i-1}: the weights' own sum cancels, 1e13 - 1e13 for a slope of 1e-13)
            let last = p_inv.len() - 1;
            p_inv[last] = 1.0 / next - 1.0 / group_slope;
        } else {
            p_inv.push(pj);
            h.push(hj);
            group_slope = slope;
        }
        h_prev = hj.max(h_prev);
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

/// A parameter error of the inverse as the reason the model has no compensator.
pub(crate) fn out_of_range(e: Error) -> Error {
    match e {
        // (the inverse's thresholds: a user never gave them, so name them as its)
        Error::NotIncreasing { .. } | Error::ThresholdOutOfRange { .. } => Error::NotInvertible {
            reason: format!(
                "the play model cannot be inverted in doubles: its inverse's thresholds \
                 are out of range ({e})"
            ),
        },
        Error::InvalidParameter { reason, .. } | Error::TooLarge { reason, .. } => {
            Error::NotInvertible {
                reason: format!(
                    "the play model cannot be inverted in doubles: its inverse's parameters \
                     are out of range ({reason})"
                ),
            }
        }
        other => other,
    }
}

impl PlayModel {
    /// The exact inverse Phi^{-1} (4.10-4.14): a play model with thresholds
    /// h_j = q r_j + sum_{i<j} p_i (r_j - r_i), weights
    /// p'_j = -p_j / ((q + sum_{i<=j} p_i)(q + sum_{i<j} p_i)) and linear term 1/q.
    ///
    /// Fails when a slope q + p_1 + ... + p_j is not positive (the model is then not
    /// strictly increasing and has no inverse) or when the inverse's parameters overflow.
    pub fn inverse(&self) -> Result<PlayModel> {
        let inv = inverse_parameters(self)?;
        PlayModel::new(inv.h, inv.p, inv.q).map_err(out_of_range)
    }

    /// The exact inverse written as a stop model plus a linear term, substituting
    /// F_h = v - E_h in (4.14): linear term q' + sum p'_j = 1/(q + sum p_j), stop
    /// weights -p'_j. Fed to this plant, it reproduces its input to rounding.
    pub fn compensator(&self) -> Result<StopModel> {
        let inv = inverse_parameters(self)?;
        let mut g = alloc::with_capacity("compensator weights", inv.p.len())?;
        g.extend(inv.p.iter().map(|p| -p));
        StopModel::new(inv.h, g, 1.0 / inv.last_slope).map_err(out_of_range)
    }
}

impl StopModel {
    /// The exact compensator of the same map in play form (`as_play`, then
    /// `PlayModel::compensator`).
    pub fn compensator(&self) -> Result<StopModel> {
        self.as_play().map_err(out_of_range)?.compensator()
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
    fn tiny_slopes_invert_or_are_refused_naming_the_cause() {
        // p'_1 = -p_1 / (a_1 a_0) gave 0 / 0 = NaN once a_1 a_0 underflowed to 0 (for
        // slopes near 1e-300), and "element 0 is NaN" was all the error said; divided in
        // turn the inverse exists and is exact
        let v = random_input(43, 3000, 5.0);
        for (r, p, q) in [
            (vec![1.0], vec![0.0], 1e-300),
            (vec![1.0], vec![1e-310], 1e-300),
            (vec![1.0, 2.0], vec![0.0, 1e-290], 1e-200),
        ] {
            let plant = PlayModel::new(r, p, q).unwrap();
            let comp = plant.compensator().unwrap();
            let e = identity_error(Model::Stop(comp), Model::Play(plant.clone()), &v);
            assert!(e < 1e-12, "{e}");
            let stop = plant.as_stop().unwrap();
            assert!(stop.compensator().is_ok() && plant.inverse().is_ok());
        }
        // a subnormal initial slope: 1/q overflows
        let plant = PlayModel::new(vec![1.0], vec![1e-300], 1e-310).unwrap();
        for e in [
            plant.compensator().unwrap_err(),
            plant.inverse().unwrap_err(),
            plant.as_stop().unwrap().compensator().unwrap_err(),
        ] {
            assert!(matches!(e, Error::NotInvertible { .. }), "{e}");
            let msg = e.to_string();
            let named = msg.contains("1 / q = 1 / 1") && msg.contains("e-310 overflows");
            assert!(
                !msg.contains("NaN") && (named || msg.contains("rounding")),
                "{msg}"
            );
        }
        // a positive q within the rounding of the weights is named as such
        let e = PlayModel::new(vec![1.0, 2.0], vec![1.0, 1.0], 1e-300)
            .unwrap()
            .compensator()
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("= 1e-300 is positive but within the rounding"),
            "{msg}"
        );
    }

    #[test]
    fn thresholds_that_round_to_one_are_merged() {
        // slopes 1, 1e-9, 1 with a gap of 1e-9: h_2 = h_1 + 1e-9 * 1e-9 rounds to h_1, and
        // the two operators on one threshold are one with the weights' sum (the
        // compensator was refused for "thresholds not strictly increasing")
        // Commands within the input band that the rounded output cannot resolve (the gap
        // 1e-9, and 0.001 under a slope of 1e-13) set the plant's memory, so the series
        // misses by up to that band times the weights after it: inherent in doubles.
        let v = random_input(44, 3000, 5.0);
        for (r, p, q, bound) in [
            (vec![1.0, 1.0 + 1e-9], vec![-(1.0 - 1e-9), 1.0], 1.0, 1e-8),
            (
                vec![1.0, 1.001, 2.0],
                vec![-(1.0 - 1e-13), 0.5, 0.25],
                1.0,
                1e-3,
            ),
        ] {
            let plant = PlayModel::new(r.clone(), p, q).unwrap();
            let comp = plant.compensator().unwrap();
            assert!(comp.thresholds().len() < r.len(), "{:?}", comp.thresholds());
            let e = identity_error(Model::Stop(comp), Model::Play(plant.clone()), &v);
            assert!(e < bound, "{e}");
            let inv = plant.inverse().unwrap();
            let e = identity_error(Model::Play(inv), Model::Play(plant.clone()), &v);
            assert!(e < bound, "{e}");
            assert!(plant.as_stop().unwrap().compensator().is_ok());
        }
    }

    #[test]
    fn refuses_models_without_inverse() {
        let no_q = PlayModel::new(vec![1.0], vec![1.0], 0.0).unwrap();
        let err = no_q.inverse().unwrap_err();
        assert!(matches!(err, Error::NotInvertible { .. }));
        assert!(err.to_string().contains("q (the initial slope"), "{err}");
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
