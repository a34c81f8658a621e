/*
 * sopi.h: the C interface of sopi, hysteresis models and their compensators for a
 * stage controller's loop (libsopi.a / libsopi.so, built by
 * `cargo build -p sopi-ffi --release` into target/release/).
 *
 * Link the static library by its path (-lsopi would pick libsopi.so next to it):
 *     cc prog.c -Iinclude target/release/libsopi.a -lpthread -ldl -lm   (Linux)
 *
 * Objects and ownership
 *   sopi_model   an immutable model: a plant, a compensator, limits, offsets, a series.
 *                Made by sopi_model_* functions; the caller owns it and frees it with
 *                sopi_model_free. Nothing else keeps a pointer to it: a series or a
 *                stream made from a model copies it, so the model may be freed at once.
 *   sopi_stream  a model with its state, advanced sample by sample. Made by
 *                sopi_stream_new, owned by the caller, freed with sopi_stream_free.
 *   strings      every const char * returned is owned by the library: never free it.
 *
 * Errors
 *   Functions returning int return SOPI_OK (0) or a negative SOPI_ERR_* code; functions
 *   returning a pointer return NULL on error. Either way the code and a message are
 *   kept per thread: sopi_last_error_code() and sopi_last_error(). A successful call
 *   leaves them as they are. No call aborts or unwinds into C: a NULL pointer is an
 *   error (SOPI_ERR_NULL), and a bug inside sopi becomes SOPI_ERR_INTERNAL.
 *
 * Threads
 *   A model is immutable: any number of threads may use one model at once (build
 *   streams from it, read its kind). A stream must be used by one thread at a time
 *   (it may move between threads). The library has no global state other than the
 *   per-thread last error, and takes no locks.
 *
 * Real time
 *   sopi_stream_step, sopi_stream_process, sopi_stream_reset, sopi_stream_get_state,
 *   sopi_stream_set_state and sopi_stream_clipped do not allocate memory, also when they
 *   fail (the error message goes into a fixed per-thread buffer). Building models and
 *   streams allocates.
 *
 * States
 *   A stream's state is a flat array of doubles of fixed length for its model
 *   (sopi_model_state_len, sopi_stream_state_len), in sopi-core's documented layout (a
 *   play model's is its operator outputs; a series' is its stages' states end to end).
 *   The caller allocates it, e.g. to save and restore a loop's state.
 */
#ifndef SOPI_H
#define SOPI_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SOPI_VERSION "0.1.0"

/* Status codes. */
#define SOPI_OK 0
#define SOPI_ERR_NULL (-1)           /* a pointer argument is NULL */
#define SOPI_ERR_NON_FINITE (-2)     /* a sample, parameter or state value is NaN or inf */
#define SOPI_ERR_LENGTH (-3)         /* a length does not match (state buffer, arrays) */
#define SOPI_ERR_PARAMETER (-4)      /* a parameter or state outside its admissible set */
#define SOPI_ERR_NOT_INVERTIBLE (-5) /* the model has no compensator */
#define SOPI_ERR_FORMAT (-6)         /* not JSON, or not a sopi model or fit file */
#define SOPI_ERR_UNSUPPORTED (-7)    /* a model type the C interface does not read */
#define SOPI_ERR_INTERNAL (-8)       /* a bug in sopi: please report it */
#define SOPI_ERR_MEMORY (-9)         /* memory for the model or its buffers ran out */

typedef struct sopi_model sopi_model;
typedef struct sopi_stream sopi_stream;

/* ---- library ------------------------------------------------------------------------ */

/* The library's version, e.g. "0.1.0" (static). Thread-safe. */
const char *sopi_version(void);

/* The message of the last error on the calling thread ("" if none yet). The string is in
 * a per-thread buffer of the library's: valid until the next error on the same thread;
 * copy it to keep it. Thread-safe (each thread sees its own). */
const char *sopi_last_error(void);

/* The code of the last error on the calling thread (SOPI_OK if none yet). Thread-safe. */
int sopi_last_error_code(void);

/* ---- models ------------------------------------------------------------------------- */

/* A model from the text of a file written by sopi: a model (Python's model.save(),
 * schema "sopi-model": every family sopi has, their compensators, series, Limits,
 * Offset) or a fit (fit.save(), schema "sopi-fit"), which becomes what the fit predicts,
 * output_offset + model(x - input_offset): for a fitted plant the plant with its
 * offsets, for a fitted compensator (`sopi compensate`) the whole command path.
 * `json` holds `len` bytes of UTF-8 (no terminating NUL needed). The reader is strict
 * JSON and reads every number bit for bit as Python wrote it.
 * Returns a new model (free with sopi_model_free), NULL on error (SOPI_ERR_FORMAT,
 * SOPI_ERR_UNSUPPORTED, or the code of an invalid parameter). Thread-safe. */
sopi_model *sopi_model_from_json(const char *json, size_t len);

/* The play operator model y = q v + sum_j weights[j] F_{thresholds[j]}[v] with n
 * operators: thresholds finite, strictly increasing, >= 0; weights and q finite. The
 * arrays are copied (NULL allowed when n is 0). Returns a new model, NULL on error.
 * Thread-safe. */
sopi_model *sopi_model_play_new(const double *thresholds, const double *weights, size_t n,
                                double q);

/* The stop operator model y = q v + sum_j weights[j] E_{thresholds[j]}[v]: thresholds
 * finite, strictly increasing, > 0. As sopi_model_play_new otherwise. */
sopi_model *sopi_model_stop_new(const double *thresholds, const double *weights, size_t n,
                                double q);

/* The shift y = x + c (c finite). Returns a new model, NULL on error. Thread-safe. */
sopi_model *sopi_model_offset_new(double c);

/* Command limits: every sample clamped to the rails [lo, hi] (finite, lo < hi) and, if
 * slew is finite, changed by at most slew (> 0) from the previous output; pass INFINITY
 * (math.h) for no slew limit. Counts the samples it changes (sopi_stream_clipped).
 * Returns a new model, NULL on error. Thread-safe. */
sopi_model *sopi_model_limits_new(double lo, double hi, double slew);

/* The n models in series, models[0] acting first (n >= 1). The models are copied: the
 * caller still owns and frees them. Returns a new model, NULL on error. Thread-safe. */
sopi_model *sopi_model_series_new(const sopi_model *const *models, size_t n);

/* The compensator of m: fed to m, its output reproduces the desired output (the exact
 * inverse where the family has one, else sopi's solver, to rounding). A series is
 * inverted stage by stage. Returns a new model (m is unchanged), NULL on error
 * (SOPI_ERR_NOT_INVERTIBLE for a model without one, e.g. limits). Thread-safe. */
sopi_model *sopi_model_compensator(const sopi_model *m);

/* The model's kind: "play", "stop", "series", "limits", "offset", "modified", ...
 * (static string); NULL for a NULL model. Thread-safe. */
const char *sopi_model_kind(const sopi_model *m);

/* The number of doubles in a state of m (fixed per model; 0 for a model without
 * memory, and 0 with SOPI_ERR_NULL set for a NULL model). Thread-safe. */
size_t sopi_model_state_len(const sopi_model *m);

/* Free a model made by this library (NULL: no-op). Streams and series made from it stay
 * valid. Do not use m afterwards. Not concurrently with other uses of m. */
void sopi_model_free(sopi_model *m);

/* ---- streams ------------------------------------------------------------------------ */

/* A stream of m from its zero state (the model's state before the first sample, as in
 * Python's model.stream(): operator outputs and the previous input 0 for the PI family;
 * Preisach and KP models start demagnetised, creep lags at rest). It holds its own copy of
 * m. Returns a new stream (free with sopi_stream_free), NULL on error. Thread-safe in m. */
sopi_stream *sopi_stream_new(const sopi_model *m);

/* One sample: *y = the output for the input x. On error (x NaN or infinite:
 * SOPI_ERR_NON_FINITE) the state and *y are unchanged. An output that overflows (its
 * exact value beyond the doubles, inputs near 1e308) is SOPI_ERR_NON_FINITE too, with the
 * state advanced and *y unchanged. Allocation-free. One thread at a time per stream. */
int sopi_stream_step(sopi_stream *s, double x, double *y);

/* n samples: y[k] = the output for x[k], exactly as n calls of sopi_stream_step. y may
 * be x itself (in place) but must not overlap it otherwise (SOPI_ERR_PARAMETER). Every
 * sample is checked first: on error nothing is written and the state is unchanged. An
 * output that overflows is SOPI_ERR_NON_FINITE naming the first such sample, with the
 * state advanced over all n samples and y's contents unspecified. NULL arrays are allowed when n is 0. Allocation-free. One thread at a
 * time. */
int sopi_stream_process(sopi_stream *s, const double *x, double *y, size_t n);

/* Return to the zero state (clip count 0 too). Allocation-free. One thread at a time. */
int sopi_stream_reset(sopi_stream *s);

/* The number of doubles in the stream's state (= sopi_model_state_len of its model; 0
 * with SOPI_ERR_NULL set for a NULL stream). One thread at a time. */
size_t sopi_stream_state_len(const sopi_stream *s);

/* Copy the current state into the caller's array state[0..len), len =
 * sopi_stream_state_len(s) (else SOPI_ERR_LENGTH). Allocation-free. One thread at a
 * time. */
int sopi_stream_get_state(sopi_stream *s, double *state, size_t len);

/* Continue from a state of len doubles (as sopi_stream_get_state gives), checked in full
 * (length, finite, consistent): on error the stream keeps its state. Allocation-free.
 * One thread at a time. */
int sopi_stream_set_state(sopi_stream *s, const double *state, size_t len);

/* *count = the samples clipped so far by the limits in the stream's model (0 for a model
 * without limits). Part of the state: a reset or set_state restores it. Allocation-free.
 * One thread at a time. */
int sopi_stream_clipped(sopi_stream *s, uint64_t *count);

/* Free a stream (NULL: no-op). Do not use s afterwards. */
void sopi_stream_free(sopi_stream *s);

#ifdef __cplusplus
}
#endif

#endif /* SOPI_H */
