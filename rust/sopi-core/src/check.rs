//! Validation of parameters, states and input samples, shared by every model.

use crate::error::{Error, Result};

/// Every element of `values` is finite.
pub fn finite(what: &'static str, values: &[f64]) -> Result<()> {
    // Fast path, branch-free and vectorised: x * 0 is 0 for finite x and NaN for NaN or
    // +-inf, so a block's sum is 0 exactly when all its samples are finite. Sixteen
    // independent lanes keep the additions from waiting on each other.
    const LANES: usize = 16;
    let clean = values.chunks(4096).all(|block| {
        let mut acc = [0.0f64; LANES];
        let mut chunks = block.chunks_exact(LANES);
        for c in &mut chunks {
            for l in 0..LANES {
                acc[l] += c[l] * 0.0;
            }
        }
        for (l, x) in chunks.remainder().iter().enumerate() {
            acc[l] += x * 0.0;
        }
        acc.iter().sum::<f64>() == 0.0
    });
    if clean {
        return Ok(());
    }
    match values.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite {
            what,
            index,
            value: values[index],
        }),
    }
}

/// One finite scalar.
pub fn finite_scalar(what: &'static str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite {
            what,
            index: 0,
            value,
        })
    }
}

/// `got == expected`, else a length mismatch naming `what`.
pub fn length(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(Error::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

/// Thresholds: finite, strictly increasing, and `>= 0` (play, r = 0 is a linear term)
/// or `> 0` (stop, E_0 would be identically zero).
pub fn thresholds(what: &'static str, values: &[f64], allow_zero: bool) -> Result<()> {
    finite(what, values)?;
    if let Some(&first) = values.first() {
        let ok = if allow_zero {
            first >= 0.0
        } else {
            first > 0.0
        };
        if !ok {
            return Err(Error::ThresholdOutOfRange {
                what,
                index: 0,
                value: first,
                bound: if allow_zero { ">= 0" } else { "> 0" },
            });
        }
    }
    for (index, pair) in values.windows(2).enumerate() {
        if pair[1] <= pair[0] {
            return Err(Error::NotIncreasing {
                what,
                index: index + 1,
                previous: pair[0],
                value: pair[1],
            });
        }
    }
    Ok(())
}

/// The switching levels of a grid family (Preisach, KP) and their weights: levels finite,
/// strictly increasing and at least one; one finite weight per node alpha = grid[i] >=
/// beta = grid[j], (K+1)(K+2)/2 of them.
pub fn grid(levels: &[f64], weights: &[f64]) -> Result<()> {
    finite("grid", levels)?;
    if levels.is_empty() {
        return Err(Error::InvalidParameter {
            what: "grid",
            reason: "the grid must hold at least one switching level".into(),
        });
    }
    for (index, pair) in levels.windows(2).enumerate() {
        if pair[1] <= pair[0] {
            return Err(Error::NotIncreasing {
                what: "grid",
                index: index + 1,
                previous: pair[0],
                value: pair[1],
            });
        }
    }
    let k = levels.len();
    length("weights", k * (k + 1) / 2, weights.len())?;
    finite("weights", weights)
}
