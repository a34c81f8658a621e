//! The play operator with a band that moves in time: w_k = max(lo_k, min(hi_k, w_{k-1})).
//!
//! With lo = g_l(v) and hi = g_r(v) it is the generalized play operator of threshold 0
//! (Al Janaideh, Rakheja and Su), the first stage of the generalized PI model; with
//! lo = v - r_k, hi = v + r_k a play operator whose threshold varies with time.

use crate::check;
use crate::error::{Error, Result};

/// Run the band over `lo`/`hi` from `w` (updated), writing each output into `out`.
/// Every band must satisfy lo_k <= hi_k.
pub fn band_run(lo: &[f64], hi: &[f64], w: &mut f64, out: &mut [f64]) -> Result<()> {
    check::length("upper band", lo.len(), hi.len())?;
    check::length("output buffer", lo.len(), out.len())?;
    check::finite("lower band", lo)?;
    check::finite("upper band", hi)?;
    check::finite_scalar("band state", *w)?;
    if let Some(k) = lo.iter().zip(hi).position(|(l, h)| l > h) {
        return Err(Error::InvalidParameter {
            what: "envelopes",
            reason: format!(
                "the rising envelope ({}) exceeds the falling one ({}) at sample {k}",
                lo[k], hi[k]
            ),
        });
    }
    let mut z = *w;
    for ((&l, &h), o) in lo.iter().zip(hi).zip(out.iter_mut()) {
        z = z.min(h).max(l);
        *o = z;
    }
    *w = z;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_a_play_operator_for_a_fixed_band() {
        let v = [0.0, 2.0, 1.5, -1.0, -0.5];
        let lo: Vec<f64> = v.iter().map(|x| x - 1.0).collect();
        let hi: Vec<f64> = v.iter().map(|x| x + 1.0).collect();
        let (mut w, mut out) = (0.0, [0.0; 5]);
        band_run(&lo, &hi, &mut w, &mut out).unwrap();
        assert_eq!(out, [0.0, 1.0, 1.0, 0.0, 0.0]);
        assert!(band_run(&[1.0], &[0.0], &mut w, &mut [0.0]).is_err());
    }
}
