//! The C interface of sopi-core (`include/sopi.h`): models read from sopi's JSON files
//! or built from arrays, their compensators, and streams that run them sample by sample
//! in a controller's loop.
//!
//! Conventions, for every entry point:
//! - Errors are codes (`SOPI_OK` = 0, negative otherwise; functions returning a pointer
//!   return NULL) with a message in a thread-local buffer, `sopi_last_error()`.
//! - No panic crosses the boundary: each entry point runs inside `catch_unwind`, and a
//!   panic (a bug of sopi's) becomes `SOPI_ERR_INTERNAL`. Every pointer is checked for
//!   NULL.
//! - A model is immutable once built and may be shared by threads; a stream is used by
//!   one thread at a time. The only global is the thread-local last error.
//! - The stream's real-time calls (step, process, reset, get/set state, clip count) do
//!   not allocate. `Stream::step` is a finiteness check and the model's `advance`, which
//!   works in the stream's own state (series pass samples on the stack, the solvers of
//!   numerical compensators work on fixed-size arrays). A block runs through the core's
//!   batch kernel where that kernel is allocation-free, else sample by sample
//!   (`batch_allocates`; the same bits either way). Errors are written into the fixed
//!   thread-local buffer.
//!   `tests/no_alloc.rs` counts the allocations of every family's step to hold this.

// The C names are the public contract.
#![allow(non_camel_case_types)]

pub mod error;
pub mod json;
pub mod schema;

use std::ffi::{c_char, c_int};
use std::panic::{catch_unwind, AssertUnwindSafe};

use sopi_core::{
    Hysteresis, Limits, Model, Offset, PlayModel, Series, StopModel, Stream, Tolerance,
};

use error::{FfiError, SOPI_ERR_INTERNAL, SOPI_ERR_PARAMETER, SOPI_OK};

/// A model: immutable, shareable between threads (opaque to C).
#[derive(Debug, Clone)]
pub struct sopi_model {
    model: Model,
}

/// A model with its state, advanced sample by sample (opaque to C).
#[derive(Debug)]
pub struct sopi_stream {
    stream: Stream<Model>,
    // the state `sopi_stream_reset` returns to, kept so a reset does not allocate
    zero: Vec<f64>,
    // room for a copy of the state, to read the clip count without allocating
    scratch: Vec<f64>,
    // blocks sample by sample: the model's batch kernel would allocate
    per_sample: bool,
}

type Result<T> = std::result::Result<T, FfiError>;

/// The message of a caught panic.
struct Panic(Box<dyn std::any::Any + Send>);

impl std::fmt::Display for Panic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if let Some(s) = self.0.downcast_ref::<&str>() {
            s
        } else if let Some(s) = self.0.downcast_ref::<String>() {
            s.as_str()
        } else {
            "unknown panic"
        };
        write!(f, "internal error in sopi (please report it): {what}")
    }
}

/// Runs `f`, recording its error (or a caught panic) as this thread's last error and
/// returning `failed` instead of its value.
fn guard<T>(failed: T, f: impl FnOnce() -> Result<T>) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(value)) => value,
        Ok(Err(e)) => {
            error::set(e.code(), &e);
            failed
        }
        Err(payload) => {
            error::set(SOPI_ERR_INTERNAL, &Panic(payload));
            failed
        }
    }
}

/// `guard` for entry points that return a status code.
fn status(f: impl FnOnce() -> Result<()>) -> c_int {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => SOPI_OK,
        Ok(Err(e)) => {
            error::set(e.code(), &e);
            e.code()
        }
        Err(payload) => {
            error::set(SOPI_ERR_INTERNAL, &Panic(payload));
            SOPI_ERR_INTERNAL
        }
    }
}

/// `n` doubles at `p` (NULL allowed when `n` is 0).
///
/// # Safety
/// `p` must point to `n` readable doubles that stay valid and unchanged for `'a`.
unsafe fn doubles<'a>(p: *const f64, n: usize, what: &'static str) -> Result<&'a [f64]> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(FfiError::null(what));
    }
    if n > isize::MAX as usize / std::mem::size_of::<f64>() {
        return Err(FfiError::new(
            SOPI_ERR_PARAMETER,
            "the array length is too large",
        ));
    }
    // SAFETY: non-null, and the caller guarantees n readable doubles
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// A PI model's thresholds and weights, copied from `n` doubles at each pointer.
///
/// # Safety
/// `thresholds` and `weights` must each point to `n` readable doubles (NULL if n is 0).
unsafe fn operators(
    thresholds: *const f64,
    weights: *const f64,
    n: usize,
) -> Result<(Vec<f64>, Vec<f64>)> {
    // SAFETY: as the caller guarantees
    let r = unsafe { doubles(thresholds, n, "the thresholds are NULL")? };
    let w = unsafe { doubles(weights, n, "the weights are NULL")? };
    Ok((r.to_vec(), w.to_vec()))
}

/// `n` writable doubles at `p` (NULL allowed when `n` is 0).
///
/// # Safety
/// `p` must point to `n` writable doubles that nothing else accesses during `'a`.
unsafe fn doubles_mut<'a>(p: *mut f64, n: usize, what: &'static str) -> Result<&'a mut [f64]> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(FfiError::null(what));
    }
    if n > isize::MAX as usize / std::mem::size_of::<f64>() {
        return Err(FfiError::new(
            SOPI_ERR_PARAMETER,
            "the array length is too large",
        ));
    }
    // SAFETY: non-null, and the caller guarantees n writable, unaliased doubles
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// # Safety
/// `m` is NULL or a model from this library that has not been freed.
unsafe fn model_ref<'a>(m: *const sopi_model) -> Result<&'a Model> {
    // SAFETY: the caller passes NULL or a live model
    unsafe { m.as_ref() }
        .map(|m| &m.model)
        .ok_or_else(|| FfiError::null("the model is NULL"))
}

/// # Safety
/// `s` is NULL or a stream from this library, not freed and not used by another thread.
unsafe fn stream_mut<'a>(s: *mut sopi_stream) -> Result<&'a mut sopi_stream> {
    // SAFETY: the caller passes NULL or a live stream that no one else uses meanwhile
    unsafe { s.as_mut() }.ok_or_else(|| FfiError::null("the stream is NULL"))
}

fn boxed(model: Model) -> *mut sopi_model {
    Box::into_raw(Box::new(sopi_model { model }))
}

/// The library's version, e.g. "0.1.0" (a static string).
#[no_mangle]
pub extern "C" fn sopi_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The message of the last error on this thread ("" if none): a NUL-terminated string in
/// a buffer of the thread's own, valid until the next error on this thread.
#[no_mangle]
pub extern "C" fn sopi_last_error() -> *const c_char {
    error::last_message_ptr()
}

/// The code of the last error on this thread (`SOPI_OK` if none).
#[no_mangle]
pub extern "C" fn sopi_last_error_code() -> c_int {
    error::last_code()
}

/// A model from the text of a sopi model or fit file (`len` bytes of UTF-8, no NUL
/// needed). NULL on error.
///
/// # Safety
/// `json` points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn sopi_model_from_json(json: *const c_char, len: usize) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        if json.is_null() {
            return Err(FfiError::null("the JSON text is NULL"));
        }
        if len > isize::MAX as usize {
            return Err(FfiError::new(
                SOPI_ERR_PARAMETER,
                "the text length is too large",
            ));
        }
        // SAFETY: non-null, and the caller guarantees len readable bytes
        let bytes = unsafe { std::slice::from_raw_parts(json.cast::<u8>(), len) };
        Ok(boxed(schema::read(bytes)?))
    })
}

/// The play model y = q v + sum_j weights[j] F_{thresholds[j]}[v] (n operators). NULL on
/// error.
///
/// # Safety
/// `thresholds` and `weights` point to `n` readable doubles each (NULL if n is 0).
#[no_mangle]
pub unsafe extern "C" fn sopi_model_play_new(
    thresholds: *const f64,
    weights: *const f64,
    n: usize,
    q: f64,
) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        // SAFETY: the caller guarantees n doubles at each
        let (r, p) = unsafe { operators(thresholds, weights, n)? };
        Ok(boxed(Model::Play(PlayModel::new(r, p, q)?)))
    })
}

/// The stop model y = q v + sum_j weights[j] E_{thresholds[j]}[v] (n operators). NULL on
/// error.
///
/// # Safety
/// `thresholds` and `weights` point to `n` readable doubles each (NULL if n is 0).
#[no_mangle]
pub unsafe extern "C" fn sopi_model_stop_new(
    thresholds: *const f64,
    weights: *const f64,
    n: usize,
    q: f64,
) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        // SAFETY: the caller guarantees n doubles at each
        let (s, g) = unsafe { operators(thresholds, weights, n)? };
        Ok(boxed(Model::Stop(StopModel::new(s, g, q)?)))
    })
}

/// The shift y = x + c. NULL on error.
#[no_mangle]
pub extern "C" fn sopi_model_offset_new(c: f64) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        Ok(boxed(Model::Offset(Offset::new(c)?)))
    })
}

/// Command limits: rails lo < hi and a slew limit per sample (`INFINITY`: none). NULL on
/// error.
#[no_mangle]
pub extern "C" fn sopi_model_limits_new(lo: f64, hi: f64, slew: f64) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        let slew = (slew != f64::INFINITY).then_some(slew);
        Ok(boxed(Model::Limits(Limits::new(lo, hi, slew)?)))
    })
}

/// The models in series, models[0] acting first (copied: the caller keeps and frees its
/// own). NULL on error.
///
/// # Safety
/// `models` points to `n` pointers, each a live model.
#[no_mangle]
pub unsafe extern "C" fn sopi_model_series_new(
    models: *const *const sopi_model,
    n: usize,
) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        if models.is_null() {
            return Err(FfiError::null("the array of models is NULL"));
        }
        if n > isize::MAX as usize / std::mem::size_of::<*const sopi_model>() {
            return Err(FfiError::new(
                SOPI_ERR_PARAMETER,
                "the array length is too large",
            ));
        }
        // SAFETY: non-null, and the caller guarantees n pointers
        let items = unsafe { std::slice::from_raw_parts(models, n) };
        let stages = items
            .iter()
            // SAFETY: each is NULL (refused) or a live model
            .map(|&m| unsafe { model_ref(m) }.cloned())
            .collect::<Result<Vec<_>>>()?;
        Ok(boxed(Model::Series(Series::new(stages)?)))
    })
}

/// The compensator of `m`: its output, fed to `m`, reproduces the desired output (exact
/// where the family has a closed form, else the core's solver to rounding). A new model;
/// NULL on error (`SOPI_ERR_NOT_INVERTIBLE` for a model without one).
///
/// # Safety
/// `m` is NULL or a live model.
#[no_mangle]
pub unsafe extern "C" fn sopi_model_compensator(m: *const sopi_model) -> *mut sopi_model {
    guard(std::ptr::null_mut(), || {
        // SAFETY: NULL or a live model
        let model = unsafe { model_ref(m)? };
        Ok(boxed(model.compensator(Tolerance::default())?))
    })
}

/// The model's kind ("play", "stop", "series", "limits", ...: a static string); NULL for
/// a NULL model.
///
/// # Safety
/// `m` is NULL or a live model.
#[no_mangle]
pub unsafe extern "C" fn sopi_model_kind(m: *const sopi_model) -> *const c_char {
    guard(std::ptr::null(), || {
        // SAFETY: NULL or a live model
        Ok(unsafe { model_ref(m)? }.kind_nul().as_ptr().cast())
    })
}

/// The length of the model's state (doubles); 0 for a NULL model (with the error set).
///
/// # Safety
/// `m` is NULL or a live model.
#[no_mangle]
pub unsafe extern "C" fn sopi_model_state_len(m: *const sopi_model) -> usize {
    guard(0, || {
        // SAFETY: NULL or a live model
        Ok(unsafe { model_ref(m)? }.state_len())
    })
}

/// Free a model (NULL: nothing happens). Streams made from it stay valid.
///
/// # Safety
/// `m` is NULL or a live model, not used again.
#[no_mangle]
pub unsafe extern "C" fn sopi_model_free(m: *mut sopi_model) {
    guard((), || {
        if !m.is_null() {
            // SAFETY: a model from `boxed`, freed once
            drop(unsafe { Box::from_raw(m) });
        }
        Ok(())
    })
}

/// A stream of `m` from its zero state, with its own copy of the model (`m` may be freed
/// afterwards). NULL on error.
///
/// # Safety
/// `m` is NULL or a live model.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_new(m: *const sopi_model) -> *mut sopi_stream {
    guard(std::ptr::null_mut(), || {
        // SAFETY: NULL or a live model
        let model = unsafe { model_ref(m)? }.clone();
        let zero = model.zero_state();
        let stream = Stream::new(model, Some(zero.clone()))?;
        let scratch = zero.clone();
        let per_sample = batch_allocates(stream.model());
        Ok(Box::into_raw(Box::new(sopi_stream {
            stream,
            zero,
            scratch,
            per_sample,
        })))
    })
}

/// One sample: `*y` is the output for input `x`. On error (`x` not finite) the state and
/// `*y` are left as they are; an output that overflows is an error with the state
/// advanced and `*y` left as it is. Allocation-free.
///
/// # Safety
/// `s` is NULL or a live stream used by no other thread meanwhile; `y` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_step(s: *mut sopi_stream, x: f64, y: *mut f64) -> c_int {
    status(|| {
        // SAFETY: NULL or a live stream of this thread's
        let s = unsafe { stream_mut(s)? };
        if y.is_null() {
            return Err(FfiError::null("the output pointer y is NULL"));
        }
        let out = s.stream.step(x)?;
        // SAFETY: non-null and writable
        unsafe { y.write(out) };
        Ok(())
    })
}

/// Samples the in-place path copies at a time (on the stack).
const IN_PLACE_BLOCK: usize = 256;

/// Whether the core's batch kernel for `m` allocates a working copy per call (the
/// memory-stack kernel of models with many operators, the Preisach and KP kernels); the
/// stream then processes a block sample by sample, which gives the same bits (the core
/// keeps its batch kernels equal to its per-sample step) without allocating. Kinds not
/// listed as allocation-free take the per-sample path.
fn batch_allocates(m: &Model) -> bool {
    match m {
        Model::Play(p) => p.uses_stack(),
        Model::Stop(s) => s.uses_stack(),
        Model::Series(s) => s.stages().iter().any(batch_allocates),
        Model::Modified(p) => p.plant().uses_stack(),
        Model::ModifiedInverse(c) => c.stop().uses_stack(),
        Model::Generalized(g) => g.inner().uses_stack(),
        Model::GeneralizedStop(g) => g.inner().uses_stack(),
        Model::GeneralizedInverse(c) => c.inner().uses_stack(),
        // the lags run over the hysteresis part's block (or sample by sample) on the stack
        Model::Creep(c) => batch_allocates(c.hysteresis()),
        Model::CreepInverse(c) => batch_allocates(c.inverse()),
        Model::Offset(_)
        | Model::Limits(_)
        | Model::BoucWen(_)
        | Model::BoucWenInverse(_)
        | Model::RateDependent(_)
        | Model::RateDependentInverse(_)
        | Model::KpInverse(_)
        | Model::PreisachInverse(_) => false,
        _ => true,
    }
}

/// `input` through the stream into `output` (same lengths), without allocating. An
/// output that overflows is the error of the first such sample (its index in `input`),
/// with the state advanced over all of `input`, as the core's `Stream::process`.
fn run_block(s: &mut sopi_stream, input: &[f64], output: &mut [f64]) -> Result<()> {
    if s.per_sample {
        sopi_core::check::finite("input", input)?;
        let mut first = None;
        for (k, (&x, y)) in input.iter().zip(output.iter_mut()).enumerate() {
            match s.stream.step(x) {
                Ok(out) => *y = out,
                Err(e) => {
                    // (only an overflow: the inputs are finite) the state has advanced
                    first.get_or_insert(e.shifted(k));
                }
            }
        }
        if let Some(e) = first {
            return Err(e.into());
        }
    } else {
        s.stream.process(input, output)?;
    }
    Ok(())
}

/// `n` samples: y[k] is the output for x[k]. `y` may be `x` itself (in place) but must
/// not overlap it otherwise. Every sample is checked before any is applied: on error the
/// state and `y` are left as they are; an output that overflows is an error with the
/// state advanced and `y` unspecified. Allocation-free.
///
/// # Safety
/// `s` is NULL or a live stream used by no other thread; `x` and `y` point to `n`
/// doubles (NULL if n is 0), readable and writable.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_process(
    s: *mut sopi_stream,
    x: *const f64,
    y: *mut f64,
    n: usize,
) -> c_int {
    status(|| {
        // SAFETY: NULL or a live stream of this thread's
        let s = unsafe { stream_mut(s)? };
        if n == 0 {
            return Ok(());
        }
        if std::ptr::eq(x, y.cast_const()) {
            // in place: one slice only, each block copied out before it is overwritten
            // SAFETY: the caller guarantees n readable and writable doubles at y
            let y = unsafe { doubles_mut(y, n, "the samples x = y are NULL")? };
            sopi_core::check::finite("input", y)?;
            let mut block = [0.0; IN_PLACE_BLOCK];
            let mut first = None;
            for (i, chunk) in y.chunks_mut(IN_PLACE_BLOCK).enumerate() {
                let input = &mut block[..chunk.len()];
                input.copy_from_slice(chunk);
                // an overflow: the first one's index in x, the state advanced over all
                if let Err(e) = run_block(s, input, chunk) {
                    first.get_or_insert(e.shifted(i * IN_PLACE_BLOCK));
                }
            }
            return first.map_or(Ok(()), Err);
        }
        let (xa, ya) = (x as usize, y as usize);
        let bytes = n.saturating_mul(std::mem::size_of::<f64>());
        if xa < ya.saturating_add(bytes) && ya < xa.saturating_add(bytes) {
            return Err(FfiError::new(
                SOPI_ERR_PARAMETER,
                "x and y overlap without being the same array (process in place with y = x)",
            ));
        }
        // SAFETY: the caller guarantees n doubles at each, and they do not overlap
        let input = unsafe { doubles(x, n, "the input x is NULL")? };
        let output = unsafe { doubles_mut(y, n, "the output y is NULL")? };
        run_block(s, input, output)
    })
}

/// Return the stream to its zero state (the state before the first sample, clip count
/// 0). Allocation-free.
///
/// # Safety
/// `s` is NULL or a live stream used by no other thread.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_reset(s: *mut sopi_stream) -> c_int {
    status(|| {
        // SAFETY: NULL or a live stream of this thread's
        let s = unsafe { stream_mut(s)? };
        s.stream.set_state(&s.zero)?;
        Ok(())
    })
}

/// The length of the stream's state (doubles, fixed for its model); 0 for a NULL stream
/// (with the error set).
///
/// # Safety
/// `s` is NULL or a live stream.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_state_len(s: *const sopi_stream) -> usize {
    guard(0, || {
        // SAFETY: NULL or a live stream
        let s = unsafe { s.as_ref() }.ok_or_else(|| FfiError::null("the stream is NULL"))?;
        Ok(s.zero.len())
    })
}

/// Copy the stream's state into `state` (`len` must be `sopi_stream_state_len`). Its
/// layout is the model's (documented in sopi-core); pass it back with
/// `sopi_stream_set_state` to continue from it. Allocation-free.
///
/// # Safety
/// `s` is NULL or a live stream used by no other thread; `state` points to `len`
/// writable doubles (NULL if len is 0).
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_get_state(
    s: *mut sopi_stream,
    state: *mut f64,
    len: usize,
) -> c_int {
    status(|| {
        // SAFETY: NULL or a live stream of this thread's
        let s = unsafe { stream_mut(s)? };
        let current = s.stream.state();
        sopi_core::check::length("state buffer", current.len(), len)?;
        // SAFETY: the caller guarantees len writable doubles
        let out = unsafe { doubles_mut(state, len, "the state buffer is NULL")? };
        out.copy_from_slice(current);
        Ok(())
    })
}

/// Continue from `state` (`len` doubles, as `sopi_stream_get_state` gives), checked in
/// full: on error the stream keeps its state. Allocation-free.
///
/// # Safety
/// `s` is NULL or a live stream used by no other thread; `state` points to `len`
/// readable doubles (NULL if len is 0).
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_set_state(
    s: *mut sopi_stream,
    state: *const f64,
    len: usize,
) -> c_int {
    status(|| {
        // SAFETY: NULL or a live stream of this thread's
        let s = unsafe { stream_mut(s)? };
        // SAFETY: the caller guarantees len readable doubles
        let new = unsafe { doubles(state, len, "the state is NULL")? };
        s.stream.set_state(new)?;
        Ok(())
    })
}

/// `*count`: the samples clipped so far by the command limits in the stream's model (0
/// for a model without limits); part of the state, so a reset or set state restores it.
///
/// # Safety
/// `s` is NULL or a live stream used by no other thread; `count` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_clipped(s: *mut sopi_stream, count: *mut u64) -> c_int {
    status(|| {
        // SAFETY: NULL or a live stream of this thread's
        let s = unsafe { stream_mut(s)? };
        if count.is_null() {
            return Err(FfiError::null("the count pointer is NULL"));
        }
        s.scratch.copy_from_slice(s.stream.state());
        // the count is a whole number below 2^53, exact in a u64
        let clipped = s.stream.model().clipped(&s.scratch) as u64;
        // SAFETY: non-null and writable
        unsafe { count.write(clipped) };
        Ok(())
    })
}

/// Free a stream (NULL: nothing happens).
///
/// # Safety
/// `s` is NULL or a live stream, not used again.
#[no_mangle]
pub unsafe extern "C" fn sopi_stream_free(s: *mut sopi_stream) {
    guard((), || {
        if !s.is_null() {
            // SAFETY: a stream from `sopi_stream_new`, freed once
            drop(unsafe { Box::from_raw(s) });
        }
        Ok(())
    })
}
