//! The errors of the core: every invalid input is reported, nothing panics.

use crate::prelude::*;
use core::fmt;

/// Why a model could not be built, run or inverted.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A value that must be finite is NaN or infinite.
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    /// Thresholds must be strictly increasing.
    NotIncreasing {
        what: &'static str,
        index: usize,
        previous: f64,
        value: f64,
    },
    /// A threshold below its lower bound (negative for play, non-positive for stop).
    ThresholdOutOfRange {
        what: &'static str,
        index: usize,
        value: f64,
        bound: &'static str,
    },
    /// Two arrays that must have the same length do not.
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A model without an inverse (4.10-4.14 need every slope of a play model to be
    /// positive; the numerical inverses a monotone model). `reason` names the model.
    NotInvertible { reason: String },
    /// A scalar parameter outside its admissible set.
    InvalidParameter { what: &'static str, reason: String },
    /// The allocator refused a buffer of `bytes` bytes (0: a buffer that grows).
    OutOfMemory { what: &'static str, bytes: usize },
    /// A size beyond what the core can hold (an operator count, a grid, a matrix).
    TooLarge { what: &'static str, reason: String },
    /// A finite input whose output is not a finite double (it overflows).
    Overflow {
        what: &'static str,
        index: usize,
        value: f64,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // through `Tidy`, without allocating: the C interface reports errors of its
        // real-time calls into a fixed buffer
        let mut out = Tidy {
            f,
            buf: [0; TOKEN],
            len: 0,
            point: false,
            passing: false,
        };
        fmt::write(&mut out, format_args!("{}", Raw(self)))?;
        out.flush()
    }
}

/// The message as composed, before `Tidy`.
struct Raw<'a>(&'a Error);

/// Numbers written out in more than this many characters are shortened.
const LONG_NUMBER: usize = 24;

/// Room for the longest number a message holds (Display of a double: 309 digits for
/// 1e308, 326 characters for 5e-324); a longer run of digits passes unchanged.
const TOKEN: usize = 400;

/// A writer passing text through, but every number written out in more than
/// `LONG_NUMBER` characters (Rust prints 1e308 in 309 digits) in its shortest exponent
/// form; a number is digits with at most one point followed by a digit.
struct Tidy<'a, 'b> {
    f: &'a mut fmt::Formatter<'b>,
    buf: [u8; TOKEN],
    len: usize,
    /// The token holds a point already.
    point: bool,
    /// Within a run of digits too long for `buf`, passed on as text.
    passing: bool,
}

impl Tidy<'_, '_> {
    /// The number held so far, shortened where long; a point it ends with (a full stop,
    /// no digit followed) is text.
    fn flush(&mut self) -> fmt::Result {
        let mut len = self.len;
        let stop = len > 0 && self.buf[len - 1] == b'.';
        if stop {
            len -= 1;
        }
        // digits and points only: ASCII
        let token = core::str::from_utf8(&self.buf[..len]).unwrap_or("");
        match token.parse::<f64>() {
            Ok(x) if len > LONG_NUMBER => write!(self.f, "{x:e}")?,
            _ => self.f.write_str(token)?,
        }
        if stop {
            self.f.write_str(".")?;
        }
        self.len = 0;
        self.point = false;
        Ok(())
    }
}

impl fmt::Write for Tidy<'_, '_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let mut text = 0; // start of the text not yet passed on
        for (i, b) in s.bytes().enumerate() {
            let digit = b.is_ascii_digit();
            let point = b == b'.' && self.len > 0 && !self.point;
            if self.passing {
                // the rest of a run of digits longer than any double's: text
                self.passing = digit || b == b'.';
                continue;
            }
            if (digit || point) && self.len == TOKEN {
                // not a double's: the run passes unchanged
                let run = core::str::from_utf8(&self.buf).unwrap_or("");
                self.f.write_str(run)?;
                (self.len, self.point, self.passing, text) = (0, false, true, i);
                continue;
            }
            if digit || point {
                if self.len == 0 {
                    self.f.write_str(&s[text..i])?;
                }
                self.buf[self.len] = b;
                self.len += 1;
                self.point |= point;
                text = i + 1;
            } else if self.len > 0 {
                self.flush()?;
                text = i;
            }
        }
        if self.len == 0 {
            self.f.write_str(&s[text..])?;
        }
        Ok(())
    }
}

impl fmt::Display for Raw<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Error::NonFinite { what, index, value } => {
                write!(f, "{what} must be finite, but element {index} is {value}")
            }
            Error::NotIncreasing {
                what,
                index,
                previous,
                value,
            } => write!(
                f,
                "{what} must be strictly increasing, but element {index} ({value}) \
                 does not exceed element {} ({previous})",
                index - 1
            ),
            Error::ThresholdOutOfRange {
                what,
                index,
                value,
                bound,
            } => write!(f, "{what} must be {bound}, but element {index} is {value}"),
            Error::LengthMismatch {
                what,
                expected,
                got,
            } => write!(
                f,
                "length mismatch: {what} has length {got}, expected {expected}"
            ),
            Error::NotInvertible { reason } => write!(f, "{reason}"),
            Error::InvalidParameter { what, reason } => write!(f, "invalid {what}: {reason}"),
            Error::OutOfMemory { what, bytes: 0 } => write!(f, "out of memory for the {what}"),
            Error::OutOfMemory { what, bytes } => {
                write!(f, "out of memory: the {what} need {bytes} bytes")
            }
            Error::TooLarge { what, reason } => write!(f, "too large: the {what}: {reason}"),
            Error::Overflow { what, index, value } => write!(
                f,
                "{what} overflows: element {index} is {value} for a finite input (its exact \
                 value lies beyond the doubles, +-1.8e308)"
            ),
        }
    }
}

impl Error {
    /// The error with its element index moved on by `offset` (a check of one block of a
    /// longer signal).
    pub fn shifted(self, offset: usize) -> Self {
        match self {
            Error::NonFinite { what, index, value } => Error::NonFinite {
                what,
                index: index + offset,
                value,
            },
            Error::Overflow { what, index, value } => Error::Overflow {
                what,
                index: index + offset,
                value,
            },
            other => other,
        }
    }
}

impl core::error::Error for Error {}

/// Result with the core's error.
pub type Result<T> = core::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_numbers_are_written_in_exponent_form() {
        let e = Error::NonFinite {
            what: "q",
            index: 12,
            value: 1e308,
        };
        assert_eq!(e.to_string(), "q must be finite, but element 12 is 1e308");
        let e = Error::InvalidParameter {
            what: "d",
            reason: format!("must be > {} and < {}, got {}.", 5e-324, -1.5e300, 0.25),
        };
        assert_eq!(
            e.to_string(),
            "invalid d: must be > 5e-324 and < -1.5e300, got 0.25."
        );
        let e = Error::OutOfMemory {
            what: "outputs",
            bytes: 80_003_200_032,
        };
        assert_eq!(
            e.to_string(),
            "out of memory: the outputs need 80003200032 bytes"
        );
        // digits no double prints pass unchanged, however long
        let digits = "7".repeat(1000);
        let e = Error::InvalidParameter {
            what: "x",
            reason: format!("{digits}.5 and 1.25.3"),
        };
        assert_eq!(e.to_string(), format!("invalid x: {digits}.5 and 1.25.3"));
    }
}
