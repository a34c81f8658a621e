"""A model as a self-contained C header, for controllers that cannot link a library.

`c_header(model, name)` writes C99 source that needs nothing but a C compiler (no sopi
library, no allocation, no global state): the parameters as `static const double`
arrays, a state struct and two functions,

    NAME_state s;             NAME_reset(&s);             y = NAME_step(&s, x);

plus `NAME_clipped(&s)`, the samples the command limits in the model clipped so far.
`sopi export MODEL.json --c -o FILE.h [--name NAME]` is the command line's way to it.

The step function is the core's recurrence written out: the same operations in the same
order (the weighted sums in sixteen lanes combined as the core combines them, in the stop
form the core runs: a play model as (q + sum p_j) v - sum p_j (v - F_j), a stop operator as
E = v - F from its play form; the core's own tanh), so compiled without contraction of
multiplies and adds into fused ones (`-ffp-contract=off` with GCC and Clang; x86-64 builds
for CPUs without FMA never contract) its outputs are sopi's bit for bit (tested), and to
rounding (a few ulps) where a model has 64 or more operators (the core then runs its
memory-stack kernel).

What exports: play and stop models, series, Offset, Limits, Delay, the modified PI model
and its compensator, the generalized PI models (play and stop form) and their compensator
with Linear or Tanh envelopes, creep models (and their compensators) of those, and fit
files (the map they predict, output_offset + model(x - input_offset) with the input delayed
by the fit's lag, so the command path `sopi compensate` writes exports whole). Other
families are refused with `ExportError` naming the kind.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from . import _core
from ._core import __version__
from .creep import CreepCompensator, CreepModel
from .envelopes import Envelope, Linear, Tanh
from .generalized import GeneralizedCompensator, GeneralizedPlayModel, GeneralizedStopModel
from .identify import _OffsetModel
from .models import Model, PlayModel, Series, StopModel
from .modified import ModifiedCompensator, ModifiedPlayModel
from .stages import Delay, Limits, Offset

#: The models sopi runs with its memory-stack kernel from this many operators on; the
#: exported dense recurrence then agrees with sopi to rounding, not bit for bit.
STACK_OPERATORS = 64

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary".split()
)

# the largest finite double: a clamp bound that acts as an infinite one on finite input
_HUGE = "1.7976931348623157e308"


class ExportError(ValueError):
    """A model the C export cannot write (its family, or a part such as a Table
    envelope, has no C form), or a name that is not a C identifier."""


def _literal(x: float) -> str:
    """A C double literal that reads back as exactly x (Python's shortest repr)."""
    x = float(x)
    if not np.isfinite(x):
        raise ExportError(f"a parameter is not finite ({x}): it has no C literal")
    return repr(x)


def _array(values: Any) -> str:
    items = [_literal(v) for v in np.asarray(values, dtype=np.float64)]
    lines, line = [], "    "
    for item in items:
        if len(line) + len(item) + 2 > 92:
            lines.append(line.rstrip())
            line = "    "
        line += item + ", "
    lines.append(line.rstrip().rstrip(","))
    return "{\n" + "\n".join(lines) + "\n}"


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ExportError(f"the name must be a C identifier (letters, digits, _), got {name!r}")
    if name in _C_KEYWORDS:
        raise ExportError(f"the name {name!r} is a C keyword")
    if name.startswith("__") or re.match(r"_[A-Z]", name):
        raise ExportError(f"the name {name!r} is reserved in C (a leading __ or _X)")
    return name


def _stages(source: Model | _OffsetModel[Any]) -> list[Model]:
    """The models acting in turn, series flattened; a fit as its predicted map."""
    if isinstance(source, _OffsetModel):
        stages: list[Model] = []
        if source.input_offset != 0.0:
            stages.append(Offset(-source.input_offset))
        # the sensor's delay is part of the predicted map (fit.plant() has it too)
        if getattr(source, "lag", 0):
            stages.append(Delay(source.lag))
        stages += _stages(source.model)
        if source.output_offset != 0.0:
            stages.append(Offset(source.output_offset))
        return stages
    if isinstance(source, Series):
        return list(source.models)
    if isinstance(source, Model):
        return [source]
    raise TypeError(f"c_header takes a sopi model or fit, got {type(source).__name__}")


class _Writer:
    """Collects a header's parts stage by stage."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.params: list[str] = []
        self.fields: list[str] = []
        self.reset: list[str] = []
        self.step: list[str] = []
        self.clipped: list[str] = []
        self.helpers: set[str] = set()
        self.notes: list[str] = []

    # -- pieces -------------------------------------------------------------------------
    def array(self, key: str, values: Any) -> str:
        ident = f"{self.name}_{key}"
        self.params.append(f"static const double {ident}[{len(values)}] = {_array(values)};")
        return ident

    def state(self, decl: str, key: str, zero: str = "0.0", count: int | None = None) -> str:
        self.fields.append(f"    {decl} {key}{'' if count is None else f'[{count}]'};")
        if count is None:
            self.reset.append(f"    s->{key} = {zero};")
        else:
            self.reset.append(f"    for (j = 0; j < {count}; j++) s->{key}[j] = {zero};")
        return f"s->{key}"

    def operators(self, key: str, m: PlayModel | StopModel, stop: bool, arg: str = "u") -> str:
        """The expression of a play or stop model's output for input `arg`."""
        self.helpers.add("pi")
        n = m.n
        if n >= STACK_OPERATORS:
            self.notes.append(
                f"{key}: {n} operators: sopi runs its memory-stack kernel here, so the "
                "outputs agree with sopi to rounding (a few ulps), not bit for bit"
            )
        q, weights = m.q, m.weights
        if not stop:
            # a play model in the stop form the core runs it in (play.rs): weights -p_j
            # and linear term q + sum_j p_j, summed in order as Rust's `sum` does, so
            # weights that nearly cancel cancel alike (q x + sum p_j F_j lost 1e-8 far
            # from the thresholds)
            total = -0.0
            for p in weights.tolist():
                total += p
            q, weights, stop = q + total, -weights, True
        if n == 0:
            r = w = z = "0"
        else:
            r = self.array(f"{key}_r", m.thresholds)
            w = self.array(f"{key}_w", weights)
            z = self.state("double", f"{key}_z", count=n)
        return f"{self.name}__pi({r}, {w}, {z}, {n}, {_literal(q)}, {arg}, {int(stop)})"

    def dead_zone(self, key: str, z: np.ndarray, slope: np.ndarray, arg: str = "u") -> str:
        """sum_s slope_s (clamp(x, lo_s, hi_s) - anchor_s), the core's segment form."""
        self.helpers.add("zone")
        m = len(z)
        i0 = int(np.flatnonzero(z == 0.0)[0])
        lo, hi, anchor = [], [], []
        for i in range(m):
            below = float(z[i - 1]) if i > 0 else -np.inf
            above = float(z[i + 1]) if i + 1 < m else np.inf
            # the core's pieces: z_i > 0 starts [z_i, z_i+1], z_i < 0 ends [z_i-1, z_i],
            # z_i = 0 is the central piece, anchored at 0
            if i == i0:
                piece = (below, above, 0.0)
            elif i > i0:
                piece = (float(z[i]), above, float(z[i]))
            else:
                piece = (below, float(z[i]), float(z[i]))
            lo.append(piece[0])
            hi.append(piece[1])
            anchor.append(piece[2])
        # infinite ends as the largest double: the same clamp for finite input
        big = float(_HUGE)
        lo = [max(v, -big) for v in lo]
        hi = [min(v, big) for v in hi]
        parts = zip("lhas", (lo, hi, anchor, slope), strict=True)
        names = [self.array(f"{key}_{p}", v) for p, v in parts]
        return f"{self.name}__zone({', '.join(names)}, {m}, {arg})"

    def envelope(self, e: Envelope, arg: str, inverse: bool) -> str:
        if isinstance(e, Linear):
            k, c = _literal(e.k), _literal(e.c)
            return f"({arg} - {c}) / {k}" if inverse else f"{k} * {arg} + {c}"
        if isinstance(e, Tanh):
            self.helpers.add("tanh")
            a0, a1, a2, a3 = (_literal(v) for v in (e.a0, e.a1, e.a2, e.a3))
            if inverse:
                self.helpers.add("atanh")
                return f"({self.name}__atanh_sat(({arg} - {a3}) / {a0}) - {a2}) / {a1}"
            return f"{a0} * {self.name}__tanh({a1} * {arg} + {a2}) + {a3}"
        raise ExportError(
            f"a {type(e).__name__} envelope has no C form in the export (Linear and Tanh have)"
        )

    # -- stages -------------------------------------------------------------------------
    def add(self, i: int | str, m: Model) -> None:
        key = f"s{i}"
        if isinstance(m, PlayModel | StopModel):
            self.step.append(f"    u = {self.operators(key, m, isinstance(m, StopModel))};")
        elif isinstance(m, Offset):
            self.step.append(f"    u = u + {_literal(m.c)};")
        elif isinstance(m, Limits):
            prev = self.state("double", f"{key}_prev")
            started = self.state("int", f"{key}_started", "0")
            count = self.state("double", f"{key}_clipped")
            lo, hi = _literal(m.lo), _literal(m.hi)
            body = [
                "    {",
                f"        double y = u < {lo} ? {lo} : u;",
                f"        y = y > {hi} ? {hi} : y;",
            ]
            if m.slew is not None:
                slew = _literal(m.slew)
                self.helpers.add("slew")
                body += [
                    f"        if ({started}) {{",
                    f"            double a = {prev} - {slew}, b = {prev} + {slew};",
                    "            y = y < a ? a : y;",
                    "            y = y > b ? b : y;",
                    f"            y = {self.name}__within({prev}, y, {slew});",
                    "        }",
                ]
            body += [
                f"        if (y != u && {count} < 9007199254740992.0) {count} += 1.0;",
                f"        {prev} = y;",
                f"        {started} = 1;",
                "        u = y;",
                "    }",
            ]
            self.step += body
            self.clipped.append(count)
        elif isinstance(m, Delay):
            if m.k > 0:
                line = self.state("double", f"{key}_line", count=m.k)
                head = self.state("int", f"{key}_head", "0")
                self.step += [
                    "    {",
                    f"        double y = {line}[{head}];",
                    f"        {line}[{head}] = u;",
                    f"        {head} = {head} + 1 == {m.k} ? 0 : {head} + 1;",
                    "        u = y;",
                    "    }",
                ]
        elif isinstance(m, ModifiedPlayModel):
            dz = m.dead_zone
            slopes = _core.dead_zone_slopes(dz.z, dz.d)
            self.step.append(f"    u = {self.operators(key, m.plant, False)};")
            self.step.append(f"    u = {self.dead_zone(key + 'd', dz.z, slopes)};")
        elif isinstance(m, ModifiedCompensator):
            dz = m.plant.dead_zone
            z_inv, _, slopes = _core.dead_zone_inverse(dz.z, dz.d)
            self.step.append(f"    u = {self.dead_zone(key + 'd', z_inv, slopes)};")
            self.step.append(f"    u = {self.operators(key, m.stop, True)};")
        elif isinstance(m, GeneralizedPlayModel | GeneralizedStopModel):
            w = self.state("double", f"{key}_w")
            lo = self.envelope(m.rising, "u", False)
            if m.rising == m.falling:
                self.step.append(f"    u = {lo};")  # a band of zero width: S_0 = g(v)
            else:
                hi = self.envelope(m.falling, "u", False)
                self.step += [
                    "    {",
                    f"        double lo = {lo}, hi = {hi};",
                    f"        double c = hi < {w} ? hi : {w};",
                    "        u = lo > c ? lo : c;",
                    "    }",
                ]
            self.step.append(f"    {w} = u;")
            stop = isinstance(m, GeneralizedStopModel)
            self.step.append(f"    u = {self.operators(key, m.inner, stop)};")
        elif isinstance(m, GeneralizedCompensator):
            plant = m.plant
            w = self.state("double", f"{key}_w")
            # the zero state's last command lies where the band holds S_0 = 0 (not always 0)
            v = self.state("double", f"{key}_v", _literal(m._core.zero_state()[1]))
            if any(isinstance(g, Tanh) for g in (plant.rising, plant.falling)):
                self.notes.append(
                    f"{key}: for targets beyond a Tanh envelope's reach the command saturates "
                    "as in sopi, but this step does not bring its memory back to the level "
                    "the plant reached, as sopi's compensator does: after such targets the "
                    "two differ"
                )
            up = self.envelope(plant.rising, "u", True)
            down = self.envelope(plant.falling, "u", True)
            self.step += [
                f"    u = {self.operators(key, m._state_model, True)};",
                "    {",
                f"        double v = u > {w} ? {up} : u < {w} ? {down} : {v};",
                f"        {w} = u;",
                f"        {v} = v;",
                "        u = v;",
                "    }",
            ]
        elif isinstance(m, CreepModel | CreepCompensator):
            self.creep(key, m)
        else:
            raise ExportError(
                f"a {type(m).__name__} has no C form in the export; it writes play and stop "
                "models, series, Offset, Limits, Delay, the modified and the generalized PI models "
                "and their compensators, and creep models of those (use the C library, "
                "include/sopi.h, for the others)"
            )

    def creep(self, key: str, m: CreepModel | CreepCompensator) -> None:
        """The creep lags around the hysteresis part's (or its inverse's) own statements,
        in the core's order of operations (rust/sopi-core/src/creep.rs)."""
        h, c, tau, fs = m._parts()
        if not isinstance(h, PlayModel | ModifiedPlayModel | GeneralizedPlayModel):
            raise ExportError(
                f"a {type(m).__name__} of a {type(h).__name__} has no C form in the export "
                "(creep models export with play, modified and generalized PI models; use the "
                "C library, include/sopi.h, for the others)"
            )
        # math.exp is the C library's exp, as the core's: np.exp can differ by an ulp
        a = np.array([math.exp(-1.0 / (float(t) * fs)) for t in tau])
        k = len(c)
        b = 0.0
        for ci, ai in zip(c, a, strict=True):
            b += float(ci) * (1.0 - float(ai))
        on_output = m.on == "output"
        # the lags at rest: H's output for input 0 on the output, 0 on the input
        rest = float(h(np.zeros(1))[0]) if on_output else 0.0
        if isinstance(m, CreepModel):
            inner: Model = h
        elif on_output:
            inner = h.compensator()
        else:
            assert isinstance(h, PlayModel)
            inner = PlayModel(h.thresholds, h.weights, h.q + b).compensator()
        if k == 0:
            self.add_inner(key, inner)
            return
        cw, aw = self.array(f"{key}_c", c), self.array(f"{key}_a", a)
        x = self.state("double", f"{key}_x", _literal(rest), count=k)

        def lags(arg: str, total: str | None) -> list[str]:
            out = [f"        for ({key}_j = 0; {key}_j < {k}; {key}_j++) {{"]
            out.append(
                f"            {x}[{key}_j] = {aw}[{key}_j] * {x}[{key}_j] + "
                f"(1.0 - {aw}[{key}_j]) * {arg};"
            )
            if total is not None:
                out.append(f"            {total} += {cw}[{key}_j] * {x}[{key}_j];")
            return out + ["        }"]

        self.step += ["    {", f"        int {key}_j;"]
        if isinstance(m, CreepModel):
            # y = H[v] + sum_i c_i x_i, the lags following v or H's output
            self.step.append(
                f"        double {key}_sum = 0.0;"
                if on_output
                else f"        double {key}_in = u, {key}_sum = 0.0;"
            )
            self.add_inner(key, inner)
            self.step += lags("u" if on_output else f"{key}_in", f"{key}_sum")
            self.step.append(f"        u = u + {key}_sum;")
        else:
            # the target less the lags' memory; on the output divided by 1 + b and the lags
            # fed with that h, on the input the lags fed with the command
            self.step.append(f"        double {key}_m = 0.0;")
            self.step.append(
                f"        for ({key}_j = 0; {key}_j < {k}; {key}_j++) "
                f"{key}_m += {cw}[{key}_j] * {aw}[{key}_j] * {x}[{key}_j];"
            )
            self.step.append(f"        u = u - {key}_m;")
            if on_output:
                self.step.append(f"        u = u / {_literal(1.0 + b)};")
                self.step += lags("u", None)
                self.add_inner(key, inner)
                if isinstance(inner, GeneralizedCompensator) and any(
                    isinstance(e, Tanh) for e in (inner.plant.rising, inner.plant.falling)
                ):
                    self.notes.append(
                        f"{key}: the creep lags follow the output asked of the generalized "
                        "model, where sopi's follow the one it reaches: after targets beyond "
                        "a Tanh envelope's reach the two differ"
                    )
            else:
                self.add_inner(key, inner)
                self.step += lags("u", None)
        self.step.append("    }")

    def add_inner(self, key: str, m: Model) -> None:
        """The statements of a creep model's hysteresis part (or its inverse)."""
        self.add(f"{key[1:]}h", m)

    # -- the header ---------------------------------------------------------------------
    def render(self, what: str) -> str:
        n = self.name
        # the name as given (plant and PLANT are two headers) and a suffix of sopi's own,
        # so that no other header's guard (the C library's SOPI_H) hides this one
        guard = f"{n}_SOPI_EXPORT_H"
        helpers = []
        if "pi" in self.helpers:
            helpers.append(_PI.replace("NAME", n))
        if "zone" in self.helpers:
            helpers.append(_ZONE.replace("NAME", n))
        if self.helpers & {"tanh", "atanh", "slew"}:
            helpers.append(_BITS.replace("NAME", n))
        if "slew" in self.helpers:
            helpers.append(_WITHIN.replace("NAME", n))
        if "tanh" in self.helpers:
            helpers.append(_TANH.replace("NAME", n))
        if "atanh" in self.helpers:
            helpers.append(_ATANH.replace("NAME", n))
        fields = self.fields or ["    int unused; /* the model keeps no state */"]
        reset = self.reset or ["    s->unused = 0;"]
        uses_j = any("for (j" in line for line in reset)
        notes = "".join(f"\n * Note: {note}." for note in self.notes)
        bits = self.helpers & {"tanh", "atanh", "slew"}
        includes = "#include <stdint.h>\n#include <string.h>\n" if bits else ""
        clipped = " + ".join(self.clipped) or "0.0"
        parts = [
            f"/* {n}.h: {what}, generated by sopi {__version__} (sopi export --c).\n"
            " *\n"
            " * Self-contained C99: no sopi library, no allocation, no global state. Use:\n"
            f" *     {n}_state s;  {n}_reset(&s);  y = {n}_step(&s, x);  (per sample)\n"
            f" *     {n}_clipped(&s): the samples the command limits changed so far.\n"
            " * One state per channel; a state is plain data (copy it to save it).\n"
            " * The step repeats sopi's recurrence operation by operation: compiled without\n"
            " * fused multiply-adds (-ffp-contract=off for GCC and Clang), it gives sopi's\n"
            " * outputs bit for bit." + notes + "\n */",
            f"#ifndef {guard}\n#define {guard}\n",
            includes + "/* parameters */",
            *self.params,
            "",
            "/* the state: zero it with " + n + "_reset before the first sample */",
            "typedef struct {\n" + "\n".join(fields) + f"\n}} {n}_state;",
            "",
            *helpers,
            f"/* the state before the first sample (every operator output and previous input"
            f" 0) */\nstatic inline void {n}_reset({n}_state *s) {{\n"
            + ("    int j;\n" if uses_j else "")
            + "\n".join(reset)
            + "\n}\n",
            f"/* one sample: the output for the input x (x must be finite) */\n"
            f"static inline double {n}_step({n}_state *s, double x) {{\n"
            "    double u = x;\n"
            + ("    (void)s;\n" if not self.fields else "")
            + "\n".join(self.step)
            + "\n    return u;\n}\n",
            f"/* the samples clipped so far by the command limits (0 without limits) */\n"
            f"static inline double {n}_clipped(const {n}_state *s) {{\n"
            + ("    (void)s;\n" if not self.clipped else "")
            + f"    return {clipped};\n}}\n",
            f"#endif /* {guard} */\n",
        ]
        return "\n".join(parts)


def describe(stages: list[Model]) -> str:
    """A short description of the exported stages, for the header's first line."""
    names = []
    for m in stages:
        n = getattr(m, "n", None)
        names.append(type(m).__name__ + ("" if n is None else f"(n={n})"))
    return " -> ".join(names)


def describe_source(source: Model | _OffsetModel[Any]) -> str:
    """What `c_header` exports from `source`, e.g. "Offset -> StopModel(n=10) -> Limits"."""
    return describe(_stages(source))


def c_header(source: Model | _OffsetModel[Any], name: str = "sopi_model") -> str:
    """C99 source of a header defining `NAME_state`, `NAME_reset`, `NAME_step` and
    `NAME_clipped` for `source`: a sopi model, or a fit (its predicted map, offsets
    included). ExportError for a family without a C form or a name that is not a C
    identifier."""
    name = _check_name(name)
    stages = _stages(source)
    writer = _Writer(name)
    for i, m in enumerate(stages):
        writer.add(i, m)
    return writer.render(describe(stages))


_PI = r"""/* a play (stop = 0) or stop (stop = 1) model of n operators: q x + sum_j w_j op_j, the
 * weighted sum in sixteen lanes (operator j in lane j % 16) combined as sopi combines them;
 * a stop operator contributes E = x - F from its play form F. */
static inline double NAME__pi(const double *r, const double *w, double *z, int n, double q,
                              double x, int stop) {
    double acc[16] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                      0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double t0, t1, t2, t3;
    int j;
    for (j = 0; j < n; j++) {
        double lo = x - r[j], hi = x + r[j], old = z[j];
        double m = hi < old ? hi : old;
        double f = lo > m ? lo : m;
        z[j] = f;
        acc[j & 15] += w[j] * (stop ? x - f : f);
    }
    t0 = (acc[0] + acc[4]) + (acc[8] + acc[12]);
    t1 = (acc[1] + acc[5]) + (acc[9] + acc[13]);
    t2 = (acc[2] + acc[6]) + (acc[10] + acc[14]);
    t3 = (acc[3] + acc[7]) + (acc[11] + acc[15]);
    return (q * x + ((t0 + t1) + (t2 + t3))) + 0.0;
}
"""

_ZONE = r"""/* dead zones in segment form: sum_s a_s (clamp(x, lo_s, hi_s) - c_s) */
static inline double NAME__zone(const double *lo, const double *hi, const double *c,
                                const double *a, int m, double x) {
    double acc = 0.0;
    int s;
    for (s = 0; s < m; s++) {
        double t = x < hi[s] ? x : hi[s];
        t = t > lo[s] ? t : lo[s];
        acc += a[s] * (t - c[s]);
    }
    return acc;
}
"""

_BITS = r"""static inline uint64_t NAME__bits(double x) {
    uint64_t b;
    memcpy(&b, &x, sizeof b);
    return b;
}

static inline double NAME__double(uint64_t b) {
    double x;
    memcpy(&x, &b, sizeof x);
    return x;
}
"""

_WITHIN = r"""/* y, or the float next to it toward c where |y - c| > slew exactly: the band's ends
 * c +- slew, rounded to the nearest float, can lie past it by half an ulp (the difference
 * and its rounding error by Knuth's two-sum: additions only, which no compiler fuses). */
static inline double NAME__within(double c, double y, double slew) {
    double d = y - c, back = d - y, err = (y - (d - back)) + (-c - back);
    double ad = d < 0.0 ? -d : d;
    int up = c > y;
    if (!(ad > slew || (ad == slew && err != 0.0 && (err > 0.0) == (d > 0.0)))) return y;
    if (y == 0.0) return up ? 4.9406564584124654e-324 : -4.9406564584124654e-324;
    return NAME__double((y > 0.0) == up ? NAME__bits(y) + 1 : NAME__bits(y) - 1);
}

"""

_TANH = r"""/* exp(y) for 0 <= y <= 40: y = k ln2 + r, a degree-13 polynomial in r times 2^k */
static inline double NAME__exp_small(double y) {
    const double magic = 0x1.8p+52; /* 1.5 * 2^52: adding it rounds to an integer */
    const double ln2_hi = 0x1.62e42fee00000p-1, ln2_lo = 0x1.a39ef35793c76p-33;
    double t = y * 0x1.71547652b82fep+0 + magic; /* log2(e) */
    double k = t - magic;
    double r = (y - k * ln2_hi) - k * ln2_lo;
    double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
    double p01 = 1.0 + 1.0 * r, p23 = 1.0 / 2.0 + (1.0 / 6.0) * r;
    double p45 = 1.0 / 24.0 + (1.0 / 120.0) * r, p67 = 1.0 / 720.0 + (1.0 / 5040.0) * r;
    double p89 = 1.0 / 40320.0 + (1.0 / 362880.0) * r;
    double p1011 = 1.0 / 3628800.0 + (1.0 / 39916800.0) * r;
    double p1213 = 1.0 / 479001600.0 + (1.0 / 6227020800.0) * r;
    double lo = (p01 + r2 * p23) + r4 * (p45 + r2 * p67);
    double hi = (p89 + r2 * p1011) + r4 * p1213;
    double p = lo + r8 * hi;
    uint64_t k_int = NAME__bits(t) - NAME__bits(magic);
    return p * NAME__double((k_int + 1023u) << 52);
}

/* tanh(x) = 1 - 2 / (exp(2|x|) + 1) with the sign of x, |x| capped at 20 */
static inline double NAME__tanh(double x) {
    double a = NAME__double(NAME__bits(x) & 0x7fffffffffffffffu);
    double t = a < 20.0 ? a : 20.0;
    double e = NAME__exp_small(2.0 * t);
    double m = 1.0 - 2.0 / (e + 1.0);
    return NAME__double((NAME__bits(m) & 0x7fffffffffffffffu) |
                        (NAME__bits(x) & 0x8000000000000000u));
}
"""

_ATANH = r"""/* ln(z) for normal z > 0: z = 2^e m, m in [sqrt(1/2), sqrt(2)), ln m = 2 atanh(s) */
static inline double NAME__ln(double z) {
    const double ln2_hi = 0x1.62e42fee00000p-1, ln2_lo = 0x1.a39ef35793c76p-33;
    uint64_t bits = NAME__bits(z);
    uint64_t shifted = bits - 0x3fe6a09e667f3bcdu;
    int64_t ei = (int64_t)(shifted >> 52);
    double e, m, s, s2, s4, s8, lo, hi;
    if (ei >= 2048) ei -= 4096; /* the arithmetic shift, portably */
    e = (double)ei;
    m = NAME__double(bits - (shifted & 0xfff0000000000000u));
    s = (m - 1.0) / (m + 1.0);
    s2 = s * s;
    s4 = s2 * s2;
    s8 = s4 * s4;
#define NAME__T(a, b) (1.0 / (a) + s2 * (1.0 / (b)))
    lo = (NAME__T(1.0, 3.0) + s4 * NAME__T(5.0, 7.0)) +
         s8 * (NAME__T(9.0, 11.0) + s4 * NAME__T(13.0, 15.0));
    hi = (NAME__T(17.0, 19.0) + s4 * NAME__T(21.0, 23.0)) * (s8 * s8);
#undef NAME__T
    return e * ln2_hi + (2.0 * s * (lo + hi) + e * ln2_lo);
}

/* atanh of x clamped to the largest double below 1 in magnitude (a saturating inverse) */
static inline double NAME__atanh_sat(double x) {
    const double below_one = 0x1.fffffffffffffp-1;
    x = x < -below_one ? -below_one : x;
    x = x > below_one ? below_one : x;
    return 0.5 * NAME__ln((1.0 + x) / (1.0 - x));
}
"""
