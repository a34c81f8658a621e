/*
 * compensate.c: a sopi model file in a C control loop.
 *
 * Reads a model or fit file written by sopi (Python's model.save() or fit.save()),
 * builds the model's compensator, and runs compensator and plant in series, sample by
 * sample, as a stage controller would: the compensator turns each desired output into a
 * command, the plant model turns the command into the output it predicts (which should
 * equal the desired output, to rounding, within the compensator's range).
 *
 *   compensate MODEL.json [SIGNAL.txt]
 *
 * A fit with a sensor lag has no causal compensator (a delay cannot be undone): the
 * library says so and this program stops. In a loop of your own, load the command path
 * that `sopi compensate` writes (it leaves the lag out) and send it each target lag
 * samples ahead.
 *
 * SIGNAL.txt holds the desired outputs as numbers separated by white space; without it
 * the desired output is a sine of amplitude 10 over 1000 samples. Prints one line per
 * sample, "command output" with %.17g (so the numbers read back exactly), and the number
 * of commands the limits clipped, if any, to stderr.
 *
 * Build (from the repository root, after `cargo build -p sopi-ffi --release`):
 *   cc -std=c99 -O2 -Iinclude examples/c/compensate.c target/release/libsopi.a \
 *      -lpthread -ldl -lm -Wl,--gc-sections -o compensate
 * (--gc-sections drops the library's unused code: about 1 MB stripped instead of 2.)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "sopi.h"

/* The whole file as a buffer the caller frees; NULL on error (reported). */
static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    size_t cap = 0, n = 0;
    if (!f) {
        perror(path);
        return NULL;
    }
    for (;;) {
        if (n == cap) {
            size_t bigger = cap ? 2 * cap : 4096;
            char *p = realloc(buf, bigger);
            if (!p) {
                free(buf);
                fclose(f);
                fprintf(stderr, "%s: out of memory\n", path);
                return NULL;
            }
            buf = p;
            cap = bigger;
        }
        size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0) {
            break;
        }
    }
    if (ferror(f)) {
        perror(path);
        free(buf);
        fclose(f);
        return NULL;
    }
    fclose(f);
    *len = n;
    return buf;
}

/* The numbers of a text file (strtod reads them correctly rounded), or NULL. */
static double *read_signal(const char *path, size_t *count) {
    size_t len = 0;
    char *text = read_file(path, &len);
    double *x = NULL;
    size_t n = 0, cap = 0;
    char *p, *end;
    if (!text) {
        return NULL;
    }
    /* NUL-terminate for strtod */
    p = realloc(text, len + 1);
    if (!p) {
        free(text);
        return NULL;
    }
    text = p;
    text[len] = '\0';
    for (;;) {
        double v = strtod(p, &end);
        if (end == p) {
            break;
        }
        if (n == cap) {
            size_t bigger = cap ? 2 * cap : 1024;
            double *q = realloc(x, bigger * sizeof *q);
            if (!q) {
                free(x);
                free(text);
                return NULL;
            }
            x = q;
            cap = bigger;
        }
        x[n++] = v;
        p = end;
    }
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') {
        p++;
    }
    if (*p != '\0') {
        fprintf(stderr, "%s: not a number at byte %ld\n", path, (long)(p - text));
        free(x);
        free(text);
        return NULL;
    }
    free(text);
    *count = n;
    return x;
}

static int fail(const char *what) {
    fprintf(stderr, "%s: %s (code %d)\n", what, sopi_last_error(), sopi_last_error_code());
    return 1;
}

int main(int argc, char **argv) {
    size_t len = 0, n = 0, k;
    char *json;
    double *desired = NULL;
    sopi_model *plant, *comp;
    sopi_stream *cs = NULL, *ps = NULL;
    uint64_t clipped = 0;
    int status = 0;

    if (argc < 2 || argc > 3) {
        fprintf(stderr, "usage: %s MODEL.json [SIGNAL.txt]\n", argv[0]);
        return 2;
    }
    json = read_file(argv[1], &len);
    if (!json) {
        return 1;
    }
    plant = sopi_model_from_json(json, len);
    free(json);
    if (!plant) {
        return fail(argv[1]);
    }
    comp = sopi_model_compensator(plant);
    if (!comp) {
        sopi_model_free(plant);
        return fail("compensator");
    }

    if (argc == 3) {
        desired = read_signal(argv[2], &n);
        if (!desired) {
            status = 1;
            goto done;
        }
    } else {
        n = 1000;
        desired = malloc(n * sizeof *desired);
        if (!desired) {
            status = 1;
            goto done;
        }
        for (k = 0; k < n; k++) {
            desired[k] = 10.0 * sin(2.0 * 3.14159265358979323846 * (double)k / 250.0);
        }
    }

    /* the streams copy the models: the models could be freed here already */
    cs = sopi_stream_new(comp);
    ps = sopi_stream_new(plant);
    if (!cs || !ps) {
        status = fail("stream");
        goto done;
    }
    for (k = 0; k < n; k++) {
        double command, output;
        if (sopi_stream_step(cs, desired[k], &command) != SOPI_OK ||
            sopi_stream_step(ps, command, &output) != SOPI_OK) {
            fprintf(stderr, "sample %lu: ", (unsigned long)k);
            status = fail("step");
            goto done;
        }
        printf("%.17g %.17g\n", command, output);
    }
    if (sopi_stream_clipped(cs, &clipped) == SOPI_OK && clipped > 0) {
        fprintf(stderr, "%llu commands clipped to the limits\n", (unsigned long long)clipped);
    }

done:
    sopi_stream_free(cs);
    sopi_stream_free(ps);
    sopi_model_free(comp);
    sopi_model_free(plant);
    free(desired);
    return status;
}
