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
    if slope <= 0.0 {
        let reason = if skip == 1 {
            format!("q + p_1 = {slope} (with r_1 = 0) must be > 0")
        } else {
            format!("q = {slope} must be > 0 (the initial slope of the loading curve)")
        };
        return Err(Error::NotInvertible { reason });
    }
    let q_inv = 1.0 / slope;
    let n = r.len() - skip;
    let (mut h, mut p_inv) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut h_prev, mut r_prev) = (0.0, 0.0);
    for j in skip..r.len() {
        // (4.12) in incremental form: h_j = h_{j-1} + a_{j-1} (r_j - r_{j-1}).
        let hj = h_prev + slope * (r[j] - r_prev);
        let next = slope + p[j];
        if next <= 0.0 {
            return Err(Error::NotInvertible {
                reason: format!(
                    "the partial sum q + p_1 + ... + p_{} = {next} must be > 0 \
                     (the loading curve would stop rising)",
                    j + 1
                ),
            });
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
