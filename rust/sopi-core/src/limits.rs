//! Command limits: the last stage of a command path, between a compensator and the
//! amplifier. It clamps every sample to the rails [lo, hi] and, optionally, limits the
//! change from one sample to the next to `slew` (input units per sample), so that no
//! command, whatever the target or the model, can drive a stage outside its range or
//! faster than it may move. It counts the samples it changed.
//!
//! Per sample, with c the previous output: y = clamp(clamp(x, lo, hi), c - slew, c + slew),
//! with |y - c| <= slew exactly (a band end c +- slew that rounds past the exact band is
//! the float inside it; where the floats near c are farther apart than slew, beyond
//! 2^52 slew, the output cannot move).
//! Since c is within the rails, so is y. Before the first sample there is no previous
//! output, and the first sample is only clamped to the rails (a stream that must ramp
//! from a known command starts from `Limits::state_at`).
//!
//! State layout: `[previous output, started (0 or 1), samples clipped]`; the zero state
//! is all zeros (not started, nothing clipped).

use crate::check;
use crate::error::{Error, Result};
use crate::model::Hysteresis;
use crate::prelude::*;

/// Rails and an optional slew limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    lo: f64,
    hi: f64,
    // +inf when there is no slew limit: the clamp is then a no-op.
    slew: f64,
}

/// Whether |y - c| > slew exactly: the rounded difference and its rounding error (Knuth's
/// two-sum), where the rounded one equals slew.
#[inline(always)]
fn beyond(y: f64, c: f64, slew: f64) -> bool {
    let d = y - c;
    if d.abs() != slew {
        return d.abs() > slew;
    }
    let back = d - y;
    let err = (y - (d - back)) + (-c - back);
    // |d + err| > |d| where err has d's sign
    err != 0.0 && (err > 0.0) == (d > 0.0)
}

/// The largest exactly countable number of clipped samples (2^53).
const MAX_COUNT: f64 = 9_007_199_254_740_992.0;

impl Limits {
    /// Rails lo < hi (finite) and a slew limit > 0 per sample (`None`: none).
    pub fn new(lo: f64, hi: f64, slew: Option<f64>) -> Result<Self> {
        check::rails(lo, hi)?;
        let slew = match slew {
            None => f64::INFINITY,
            Some(s) => {
                check::finite_scalar("slew", s)?;
                if s <= 0.0 {
                    return Err(Error::InvalidParameter {
                        what: "slew",
                        reason: format!("the change per sample must be > 0, got {s}"),
                    });
                }
                s
            }
        };
        Ok(Self { lo, hi, slew })
    }

    pub fn lo(&self) -> f64 {
        self.lo
    }

    pub fn hi(&self) -> f64 {
        self.hi
    }

    /// The slew limit per sample, `None` when there is none.
    pub fn slew(&self) -> Option<f64> {
        self.slew.is_finite().then_some(self.slew)
    }

    /// A state whose previous output is `command` (clamped to the rails), so the next
    /// samples ramp from it at the slew limit.
    pub fn state_at(&self, command: f64) -> Result<Vec<f64>> {
        check::finite_scalar("command", command)?;
        Ok(vec![command.clamp(self.lo, self.hi), 1.0, 0.0])
    }

    /// Samples clipped so far, read from a state of this model.
    pub fn clipped(state: &[f64]) -> f64 {
        state[2]
    }

    #[inline(always)]
    fn limit(&self, state: &[f64], x: f64) -> f64 {
        if x.is_nan() {
            return x;
        }
        let y = x.clamp(self.lo, self.hi);
        if state[1] != 0.0 {
            let c = state[0];
            let y = y.clamp(c - self.slew, c + self.slew);
            // c +- slew, rounded to the nearest float, can lie past the exact band by up
            // to half an ulp: such an end is stepped in, so that |y - c| <= slew holds
            // exactly (508 of 1500 steps of a ramp at slew 0.1 toward 150 had exceeded it)
            if self.slew.is_finite() && beyond(y, c, self.slew) {
                crate::solve::next_float(y, c > y)
            } else {
                y
            }
        } else {
            y
        }
    }
}

impl Hysteresis for Limits {
    fn state_len(&self) -> usize {
        3
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("limits state", 3, state.len())?;
        check::finite("limits state", state)?;
        let bad = |reason: String| {
            Err(Error::InvalidParameter {
                what: "limits state",
                reason,
            })
        };
        let (c, started, count) = (state[0], state[1], state[2]);
        if started != 0.0 && started != 1.0 {
            return bad(format!("element 1 (started) must be 0 or 1, got {started}"));
        }
        if started == 1.0 && !(self.lo..=self.hi).contains(&c) {
            return bad(format!(
                "the previous output {c} lies outside the rails [{}, {}]",
                self.lo, self.hi
            ));
        }
        if started == 0.0 && c != 0.0 {
            return bad(format!(
                "a state that has not started has previous output 0, got {c}"
            ));
        }
        if !(0.0..=MAX_COUNT).contains(&count) || count.fract() != 0.0 {
            return bad(format!(
                "element 2 (samples clipped) must be a count, got {count}"
            ));
        }
        Ok(())
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        if x.is_nan() {
            // a NaN from an earlier stage passes (the series reports it); the state keeps
            // the last command, so the clamp's bounds stay numbers
            return x;
        }
        let y = self.limit(state, x);
        state[0] = y;
        state[1] = 1.0;
        // saturates at 2^53 instead of losing exactness
        state[2] = (state[2] + f64::from(u8::from(y != x))).min(MAX_COUNT);
        y
    }

    fn peek(&self, state: &[f64], x: f64) -> f64 {
        self.limit(state, x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::random_input;

    /// The limits written out per sample, from the definition.
    fn reference(lo: f64, hi: f64, slew: Option<f64>, v: &[f64]) -> (Vec<f64>, usize) {
        let mut prev: Option<f64> = None;
        let mut clipped = 0;
        let y = v
            .iter()
            .map(|&x| {
                let mut y = x.max(lo).min(hi);
                if let (Some(c), Some(s)) = (prev, slew) {
                    y = y.max(c - s).min(c + s);
                    // an end of the band rounded past the exact band: the float inside
                    if beyond(y, c, s) {
                        y = crate::solve::next_float(y, c > y);
                    }
                }
                prev = Some(y);
                clipped += usize::from(y != x);
                y
            })
            .collect();
        (y, clipped)
    }

    #[test]
    fn clamps_and_slews_like_the_definition() {
        let v = random_input(3, 5000, 10.0);
        for slew in [None, Some(0.05), Some(0.5), Some(100.0)] {
            let m = Limits::new(-4.0, 6.0, slew).unwrap();
            let (want, count) = reference(-4.0, 6.0, slew, &v);
            let mut state = m.zero_state();
            let mut y = vec![0.0; v.len()];
            m.simulate_into(&v, &mut state, &mut y).unwrap();
            assert_eq!(y, want);
            assert_eq!(Limits::clipped(&state), count as f64);
            assert!(y.iter().all(|y| (-4.0..=6.0).contains(y)));
            if let Some(s) = slew {
                assert!(y.windows(2).all(|w| !beyond(w[1], w[0], s)));
            }
            // chunked == whole, peek == advance
            let mut s2 = m.zero_state();
            let mut y2 = Vec::new();
            for chunk in v.chunks(77) {
                for &x in chunk {
                    let p = m.peek(&s2, x);
                    let a = m.step(&mut s2, x).unwrap();
                    assert_eq!(p, a);
                    y2.push(a);
                }
            }
            assert_eq!(y2, want);
            assert_eq!(s2, state);
        }
    }

    #[test]
    fn the_slew_limit_holds_exactly() {
        // c +- slew rounded to the nearest float had let 508 of 1500 steps of a ramp at
        // 0.1 toward 150 exceed 0.1 (by up to 8.5e-15; `beyond` is exact, and the Python
        // tests check the same ramp in rationals)
        let m = Limits::new(0.0, 150.0, Some(0.1)).unwrap();
        let mut v = vec![0.0];
        v.extend(vec![150.0; 1510]);
        let y = m.simulate(&v).unwrap();
        assert!(y.windows(2).all(|w| !beyond(w[1], w[0], 0.1)));
        // the band shrinks by an ulp at most: the ramp still reaches 150
        assert_eq!(*y.last().unwrap(), 150.0);
        assert!(y[1500] > 150.0 - 1e-9);
        // at 1e16 the floats are 2 apart: a slew of 1 cannot move the output there (the
        // band's rounded end, 2 away, is past it), one of 2 can
        let stuck = Limits::new(1e16, 1e16 + 1000.0, Some(1.0)).unwrap();
        assert_eq!(stuck.simulate(&[1e16, 2e16]).unwrap(), vec![1e16, 1e16]);
        let moves = Limits::new(1e16, 1e16 + 1000.0, Some(2.0)).unwrap();
        assert_eq!(
            moves.simulate(&[1e16, 2e16]).unwrap(),
            vec![1e16, 1e16 + 2.0]
        );
    }

    #[test]
    fn the_first_sample_is_only_clamped_unless_started() {
        let m = Limits::new(0.0, 100.0, Some(1.0)).unwrap();
        assert_eq!(m.simulate(&[50.0, 60.0]).unwrap(), vec![50.0, 51.0]);
        let mut s = m.state_at(0.0).unwrap();
        assert_eq!(m.step(&mut s, 50.0).unwrap(), 1.0);
        assert_eq!(Limits::clipped(&s), 1.0);
    }

    #[test]
    fn rejects_bad_parameters_and_states() {
        assert!(Limits::new(1.0, 1.0, None).is_err());
        assert!(Limits::new(2.0, 1.0, None).is_err());
        assert!(Limits::new(f64::NAN, 1.0, None).is_err());
        assert!(Limits::new(0.0, 1.0, Some(0.0)).is_err());
        assert!(Limits::new(0.0, 1.0, Some(f64::INFINITY)).is_err());
        let m = Limits::new(0.0, 1.0, None).unwrap();
        for bad in [
            vec![0.5, 0.5, 0.0],
            vec![2.0, 1.0, 0.0],
            vec![0.5, 0.0, 0.0],
            vec![0.5, 1.0, -1.0],
            vec![0.5, 1.0, 1.5],
            vec![0.5, 1.0],
        ] {
            assert!(m.check_state(&bad).is_err(), "{bad:?}");
        }
        assert!(m.check_state(&[0.5, 1.0, 7.0]).is_ok());
    }
}
