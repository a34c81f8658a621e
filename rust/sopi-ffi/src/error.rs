//! Error codes and the thread-local last error of the C interface.
//!
//! The message lives in a fixed buffer per thread, so reporting an error never allocates
//! (a rejected sample in a real-time loop stays allocation-free); a message longer than
//! the buffer is cut at a character boundary and ends in "...".

use std::borrow::Cow;
use std::cell::RefCell;
use std::fmt::{self, Write};

/// Success.
pub const SOPI_OK: i32 = 0;
/// A pointer argument was NULL.
pub const SOPI_ERR_NULL: i32 = -1;
/// A sample, parameter or state value is NaN or infinite.
pub const SOPI_ERR_NON_FINITE: i32 = -2;
/// A length does not match (a state buffer, weights and thresholds).
pub const SOPI_ERR_LENGTH: i32 = -3;
/// A parameter or state outside its admissible set.
pub const SOPI_ERR_PARAMETER: i32 = -4;
/// The model has no compensator.
pub const SOPI_ERR_NOT_INVERTIBLE: i32 = -5;
/// The text is not valid JSON, or not a sopi model or fit file.
pub const SOPI_ERR_FORMAT: i32 = -6;
/// A model family, or a feature of one, that the C interface does not read.
pub const SOPI_ERR_UNSUPPORTED: i32 = -7;
/// A bug in sopi (a panic caught at the boundary); please report it.
pub const SOPI_ERR_INTERNAL: i32 = -8;
/// Memory for the model or its buffers could not be allocated.
pub const SOPI_ERR_MEMORY: i32 = -9;

/// An error of the C interface: a core error as it is (so that reporting a rejected
/// sample allocates nothing), or a code with a message.
#[derive(Debug, Clone, PartialEq)]
pub enum FfiError {
    Core(sopi_core::Error),
    Other {
        code: i32,
        message: Cow<'static, str>,
    },
}

impl FfiError {
    pub fn new(code: i32, message: impl Into<Cow<'static, str>>) -> Self {
        Self::Other {
            code,
            message: message.into(),
        }
    }

    /// Not JSON, or not what a sopi file holds.
    pub fn format(message: impl Into<Cow<'static, str>>) -> Self {
        Self::new(SOPI_ERR_FORMAT, message)
    }

    /// A NULL pointer argument, named.
    pub fn null(what: &'static str) -> Self {
        Self::Other {
            code: SOPI_ERR_NULL,
            message: Cow::Borrowed(what),
        }
    }

    pub fn code(&self) -> i32 {
        match self {
            Self::Core(e) => core_code(e),
            Self::Other { code, .. } => *code,
        }
    }
}

impl fmt::Display for FfiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Core(e) => write!(f, "{e}"),
            Self::Other { message, .. } => f.write_str(message),
        }
    }
}

/// The code of a core error.
pub fn core_code(e: &sopi_core::Error) -> i32 {
    use sopi_core::Error as E;
    match e {
        E::NonFinite { .. } => SOPI_ERR_NON_FINITE,
        E::LengthMismatch { .. } => SOPI_ERR_LENGTH,
        E::NotInvertible { .. } => SOPI_ERR_NOT_INVERTIBLE,
        E::NotIncreasing { .. }
        | E::ThresholdOutOfRange { .. }
        | E::InvalidParameter { .. }
        | E::TooLarge { .. } => SOPI_ERR_PARAMETER,
        // an output beyond the doubles: as a non-finite value, which Python raises too
        E::Overflow { .. } => SOPI_ERR_NON_FINITE,
        E::OutOfMemory { .. } => SOPI_ERR_MEMORY,
    }
}

impl FfiError {
    /// A core error's element index moved on by `offset` (a block of a longer call).
    pub fn shifted(self, offset: usize) -> Self {
        match self {
            Self::Core(e) => Self::Core(e.shifted(offset)),
            other => other,
        }
    }
}

impl From<sopi_core::Error> for FfiError {
    fn from(e: sopi_core::Error) -> Self {
        Self::Core(e)
    }
}

/// Bytes of the message buffer, the terminating NUL included.
const CAPACITY: usize = 512;

struct LastError {
    code: i32,
    len: usize,
    text: [u8; CAPACITY],
}

/// Writes into the buffer, cutting at a character boundary when it is full.
struct Cursor<'a> {
    buf: &'a mut [u8; CAPACITY],
    len: usize,
    full: bool,
}

impl Write for Cursor<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        if self.full {
            return Ok(());
        }
        // room for "..." and the NUL
        let room = CAPACITY - 4 - self.len;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        // a NUL inside the message would end the C string early: never written
        for (dst, &b) in self.buf[self.len..].iter_mut().zip(&s.as_bytes()[..take]) {
            *dst = if b == 0 { b' ' } else { b };
        }
        self.len += take;
        if take < s.len() {
            self.buf[self.len..self.len + 3].copy_from_slice(b"...");
            self.len += 3;
            self.full = true;
        }
        Ok(())
    }
}

thread_local! {
    static LAST: RefCell<LastError> = const {
        RefCell::new(LastError { code: SOPI_OK, len: 0, text: [0; CAPACITY] })
    };
}

/// Record an error for `sopi_last_error` on this thread, without allocating.
pub fn set(code: i32, message: &dyn fmt::Display) {
    LAST.with(|cell| {
        // a message being formatted cannot report an error itself; never reentered
        if let Ok(mut last) = cell.try_borrow_mut() {
            let last = &mut *last;
            let mut cursor = Cursor {
                buf: &mut last.text,
                len: 0,
                full: false,
            };
            let _ = write!(cursor, "{message}");
            let len = cursor.len;
            last.text[len] = 0;
            last.len = len;
            last.code = code;
        }
    });
}

/// The last error's code on this thread (`SOPI_OK` if none yet).
pub fn last_code() -> i32 {
    LAST.with(|cell| cell.try_borrow().map_or(SOPI_ERR_INTERNAL, |l| l.code))
}

/// The last error's message as a NUL-terminated string in this thread's buffer: valid
/// until the next error on this thread (or the thread's end).
pub fn last_message_ptr() -> *const std::ffi::c_char {
    LAST.with(|cell| match cell.try_borrow() {
        // the buffer lives as long as the thread; only the next `set` overwrites it
        Ok(last) => last.text.as_ptr().cast(),
        Err(_) => c"sopi: the error message is being written".as_ptr(),
    })
}

/// The last error's message (for the crate's tests).
pub fn last_message() -> String {
    LAST.with(|cell| {
        let last = cell.borrow();
        String::from_utf8_lossy(&last.text[..last.len]).into_owned()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_messages_are_cut_at_a_character_boundary() {
        let long = "é".repeat(1000);
        set(SOPI_ERR_PARAMETER, &long);
        let m = last_message();
        assert!(m.len() < CAPACITY);
        assert!(m.ends_with("..."));
        assert!(m.trim_end_matches("...").chars().all(|c| c == 'é'));
        assert_eq!(last_code(), SOPI_ERR_PARAMETER);
        set(SOPI_ERR_NULL, &"short\0message");
        assert_eq!(last_message(), "short message");
        let exact = "x".repeat(CAPACITY - 4);
        set(SOPI_ERR_NULL, &exact);
        assert_eq!(last_message(), exact);
    }

    #[test]
    fn the_last_error_is_per_thread() {
        set(SOPI_ERR_LENGTH, &"main thread");
        std::thread::spawn(|| {
            assert_eq!(last_code(), SOPI_OK);
            assert_eq!(last_message(), "");
            set(SOPI_ERR_NULL, &"other thread");
        })
        .join()
        .unwrap();
        assert_eq!(last_message(), "main thread");
    }
}
