"""The `sopi` command line: the demo, the paper's tables, and the same pipeline on a
user's own measurement files. Errors end the command with one line naming the problem
and a non-zero exit status, never a traceback."""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import io
from ._core import __version__
from .files import load
from .identify import LoadedFit
from .lag import led
from .models import Model, StopModel
from .stages import Limits, Offset


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 1."""


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- reading DATA files: the same column options wherever a measurement is read ----------
def _column(text: str) -> int | str | bool:
    """An integer is a 0-based index, "none" leaves the column out, else a name."""
    if text.strip().lower() == "none":
        return False
    return int(text) if text.strip().lstrip("+-").isdigit() else text


def _read_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("reading the measurement file")
    for role, what in (("v", "input"), ("y", "output"), ("t", "time")):
        g.add_argument(
            f"--{role}",
            type=_column,
            metavar="COL",
            help=f"the {what} column: a header name or a 0-based index ('none': leave it "
            "out; default: found by name, see sopi.io.NAMES)",
        )
    g.add_argument(
        "--fs", type=float, metavar="HZ", help="sample rate in Hz (default: from the file)"
    )
    g.add_argument(
        "--delimiter",
        metavar="D",
        help="text delimiter: ',', ';', tab or whitespace (default: detected)",
    )


def _read(args: argparse.Namespace, path: str, *columns: str) -> io.Measurement:
    m = io.read(path, args.v, args.y, args.t, args.fs, args.delimiter)
    m.require(*columns)
    return m


def _warmup(text: str) -> tuple[int, float | None]:
    """--warmup N (samples) or --warmup 1s / 0.5 s / 200ms (seconds): (samples, seconds)."""
    t = text.strip().lower().replace(" ", "")
    try:
        if t.endswith("ms"):
            seconds = float(t[:-2]) / 1000.0
        elif t.endswith("s"):
            seconds = float(t[:-1])
        else:
            return int(t), None
    except ValueError:
        seconds = math.nan
    if not (math.isfinite(seconds) and seconds >= 0):
        raise CliError(
            f"--warmup {text!r}: give samples (--warmup 2000) or seconds (--warmup 0.5s)"
        )
    return 0, seconds


def _lag(text: str | None) -> int | str:
    if text is None:
        return 0
    if text == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise CliError(f"--lag {text!r}: give samples (--lag 2) or --lag auto") from None


def _load_fit(path: str) -> LoadedFit:
    obj = load(path)
    if isinstance(obj, LoadedFit):
        return obj
    if isinstance(obj, Model):
        # A bare model file of any family: no offsets; a compensator (a stop model, or a
        # family's compensator class) maps desired outputs to commands, the rest is a plant
        inverse = isinstance(obj, StopModel) or type(obj).__name__.endswith("Compensator")
        return LoadedFit(obj, kind="compensator" if inverse else "plant")
    raise CliError(f"{path}: not a sopi model or fit file")


def cmd_demo(args: argparse.Namespace) -> None:
    from .demo import run_demo

    kwargs: dict[str, Any] = {"fs": 2_000.0, "duration": 2.0} if args.quick else {}
    result = run_demo(args.out, seed=args.seed, progress=_say, stage=args.stage, **kwargs)
    assert result.report is not None  # run_demo always writes the report
    for title, table in result.tables.items():
        print(f"\n{title}\n\n{table}")
    print(f"\nReport and figures are in {result.out.resolve()} (open {result.report.name}).")


def cmd_reproduce(args: argparse.Namespace) -> None:
    from .reproduce import reproduce

    print(reproduce(progress=_say))


def _families() -> dict:
    from .select import FAMILIES

    return FAMILIES


def cmd_fit(args: argparse.Namespace) -> None:
    from .select import FAMILIES, fit

    m = _read(args, args.data, "v", "y")
    assert m.v is not None and m.y is not None  # required above
    family = FAMILIES[args.model]
    options: dict[str, Any] = {}
    if "n" in family.options:
        options["n"] = args.n if args.n is not None else 10
    elif args.n is not None:
        raise CliError(
            f"-n (play operators) does not apply to --model {args.model}: its fit chooses "
            "its own grid"
        )
    if args.model == "play":
        options["family"] = args.family or "free"
    elif args.family is not None:
        raise CliError(
            f"--family {args.family} (the play model's weights) does not apply to --model "
            f"{args.model}"
        )
    if args.creep_on and not args.creep:
        raise CliError(f"--creep-on {args.creep_on} needs --creep K (the lags to fit)")
    if args.creep and args.model == "play" and (args.family or "free") != "free":
        raise CliError(
            f"--creep fits the play model's free weights: drop --family {args.family}, or "
            "fit without --creep"
        )
    fs = args.fs if args.fs is not None else m.sample_rate
    if (family.needs_fs or args.creep) and fs is None:
        what = "creep lags need" if args.creep else f"the {args.model} fit needs"
        raise CliError(
            f"{args.data}: {what} the sample rate: a t column, a '# fs = ...' line or --fs HZ"
        )
    warmup, warmup_s = _warmup(args.warmup)
    if warmup_s is not None and fs is None:
        raise CliError(f"--warmup {args.warmup}: seconds need the sample rate (a t column or --fs)")
    result = fit(
        m.v,
        m.y,
        model=args.model,
        fs=fs,
        warmup=warmup,
        warmup_s=warmup_s,
        lag=_lag(args.lag),
        **({"creep": args.creep} if args.creep else {}),
        **({"creep_on": args.creep_on} if args.creep and args.creep_on else {}),
        **options,
    )
    result.save(args.output)
    print(f"{result}\nwrote {args.output}")
    note = result.transient_note()
    if note:
        print(f"note: {note} (--warmup {result.suggested_warmup()})")


def _limits(args: argparse.Namespace) -> Any:
    if args.no_limits:
        if args.limits is not None:
            raise CliError("--limits and --no-limits exclude each other")
        return None
    return "fitted" if args.limits is None else tuple(args.limits)


def cmd_compensate(args: argparse.Namespace) -> None:
    fit = _load_fit(args.model)
    if fit.kind != "plant":
        raise CliError(f"{args.model}: holds a compensator already, not a plant")
    limits = _limits(args)
    if limits == "fitted" and fit.input_range is None:
        raise CliError(
            f"{args.model}: the file does not say which input range it was fitted on (written "
            "by an older sopi?): give the rails with --limits LO HI, or --no-limits"
        )
    # The whole command path: output offset off, inverse, input offset on, limits.
    path = fit.compensator(limits, args.slew)
    # (a rate-dependent model in the path carries its own sample rate; the output range
    # the fit saw goes along, for `sopi apply` to say when targets leave it)
    # (and the sensor lag, for `sopi apply` to lead the targets by it as fit.compensate does)
    LoadedFit(path, kind="compensator", output_range=fit.output_range, lag=fit.lag).save(
        args.output
    )
    comp = next(m for m in path.models if not isinstance(m, (Offset, Limits)))
    if isinstance(comp, StopModel):
        what = f"exact compensator: {comp.n} stop operators + linear term {comp.q:.6g}"
    elif comp.accuracy == 0.0:
        what = f"compensator: {type(comp).__name__}, exact to rounding"
    else:
        what = f"compensator: {type(comp).__name__}, accurate to {comp.accuracy:.3g}"
    rails = path.models[-1]
    if isinstance(rails, Limits):
        slew = "" if rails.slew is None else f", at most {rails.slew:g} per sample"
        what += f"\ncommands limited to [{rails.lo:.6g}, {rails.hi:.6g}]{slew}"
    else:
        what += "\ncommands not limited (--no-limits)"
    if fit.lag:
        what += f"\ncommands lead the targets by the sensor lag, {fit.lag} samples"
    print(f"{what}\nwrote {args.output}")


def cmd_apply(args: argparse.Namespace) -> None:
    fit = _load_fit(args.model)
    column = args.column or ("y" if fit.kind == "compensator" else "v")
    m = _read(args, args.data, column)
    x = getattr(m, column)
    if fit.kind == "compensator":
        fit._warn_outside(x)  # as fit.compensate warns
        # with a sensor lag the command leads the targets by it, as fit.compensate's does
        y, state = fit.model.simulate(led(x - fit.input_offset, fit.lag), **fit._rate())
        out = fit.output_offset + y
    else:
        # the measured output follows the input `lag` samples late, as fit.predict's does
        out, state = fit.plant().simulate(x)
    result = (
        io.Measurement(v=out, y=x, fs=m.fs, t=m.t)
        if fit.kind == "compensator"
        else io.Measurement(v=x, y=out, fs=m.fs, t=m.t)
    )
    io.write(args.output, result)
    what = "command v for the desired y" if fit.kind == "compensator" else "predicted y"
    clipped = f", {state.clipped} clipped to the limits" if fit.kind == "compensator" else ""
    print(f"{what}: {len(x)} samples{clipped}, wrote {args.output}")


#: Where `sopi compare` writes its figure unless told otherwise.
DEFAULT_COMPARE_FIGURE = "sopi-compare.png"


def cmd_compare(args: argparse.Namespace) -> None:
    from .select import CANDIDATES, compare

    train = _read(args, args.data, "v", "y")
    held = _read(args, args.holdout, "v", "y") if args.holdout else None
    assert train.v is not None and train.y is not None  # required above
    holdout = None
    if held is not None:
        assert held.v is not None and held.y is not None  # required above
        holdout = (held.v, held.y)
    _say(f"fitting {', '.join(label for label, _, _ in CANDIDATES)}")
    result = compare(
        train.v,
        train.y,
        holdout,
        warmup=_warmup(args.warmup)[0],
        warmup_s=_warmup(args.warmup)[1],
        lag=_lag(args.lag),
        fs=train.sample_rate if (train.fs or train.t is not None) else None,
        segments=args.segments,
        detrend=args.detrend,
        units=args.units,
        progress=_say,
    )
    print(result.table())
    notes = {f.transient_note() is not None for _, f, _, _ in result.rows}
    if True in notes:
        k = max(f.suggested_warmup() or 0 for _, f, _, _ in result.rows)
        print(
            f"\nnote: the start of the record dominates the errors (a start-up transient?): "
            f"try --warmup {k}"
        )
    what = "segment-detrended " if args.detrend else ""
    print(
        f"\nbest: {result.best} (lowest {'holdout' if holdout else 'training'} "
        f"{what}RMS error, among the families with a compensator)"
    )
    if args.no_figure:
        return
    if args.output is None:
        # the figure is part of the command, but not a reason to fail without the extra
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            _say("no figure: matplotlib is not installed (pip install 'sopi[plot]')")
            return
        args.output = DEFAULT_COMPARE_FIGURE
    if args.output:
        from . import plot

        panels = [
            (
                "training: " + Path(args.data).name,
                train.time,
                [(label, f.prediction - f.target) for label, f, _, _ in result.rows],
            )
        ]
        if held is not None:
            assert held.v is not None and held.y is not None  # required above
            panels.append(
                (
                    "holdout: " + Path(args.holdout).name,
                    held.time,
                    [(label, f.predict(held.v) - held.y) for label, f, _, _ in result.rows],
                )
            )
        w = result.rows[0][1].warmup
        starts = [float(train.time[w]) if 0 < w < len(train.time) else None]
        if held is not None:
            w2 = min(w, len(held.time) // 2)
            starts.append(float(held.time[w2]) if w2 > 0 else None)
        timed = train.t is not None or train.fs is not None
        plot.errors(
            panels,
            args.output,
            ylabel=f"model error: predicted - measured ({args.units})",
            scored_from=starts,
            xlabel="time t (s)" if timed else "sample",
        )
        print(f"wrote {args.output}")


def cmd_plot(args: argparse.Namespace) -> None:
    from . import plot

    m = _read(args, args.data, "v", "y")
    assert m.v is not None and m.y is not None  # required above
    prediction = None
    title = Path(args.data).name
    if args.model:
        fit = _load_fit(args.model)
        if fit.kind != "plant":
            raise CliError(
                f"{args.model}: holds a compensator; sopi plot compares a plant's prediction "
                "with the measurement: give the file written by 'sopi fit'"
            )
        prediction = fit.predict(m.v)
        title = f"{type(fit.model).__name__} ({Path(args.model).name}) on {title}"
    t = m.time if (m.t is not None or m.fs) else None
    warmup, warmup_s = _warmup(args.warmup)
    start: float | None = None
    if warmup_s is not None:
        start = float(t[0]) + warmup_s if t is not None else warmup_s * (m.sample_rate or 0.0)
    elif warmup:
        start = float(t[warmup]) if t is not None and warmup < len(t) else float(warmup)
    plot.measurement(
        m.v, m.y, prediction, args.output, t, title, start, (args.input_units, args.units)
    )
    print(f"wrote {args.output}")


# -- sopi export: a model as code for a controller ---------------------------------------
def cmd_export(args: argparse.Namespace) -> None:
    from .export import c_header, describe_source

    obj = load(args.model)
    text = c_header(obj, args.name)
    with open(args.output, "w", encoding="utf-8") as f:
        f.write(text)
    print(
        f"{describe_source(obj)}: C header with {args.name}_state, {args.name}_reset and "
        f"{args.name}_step ({len(text.encode())} bytes), wrote {args.output}"
    )
    # the header's notes (where it departs from sopi) on the terminal too
    for line in text.split("*/", 1)[0].splitlines():
        if line.startswith(" * Note: "):
            _say("note: " + line[len(" * Note: ") :])


def _add_export(sub: Any) -> None:
    e = sub.add_parser(
        "export", help="a model or fit file as a self-contained C header (no library needed)"
    )
    e.add_argument("model", help="a model or fit file (sopi fit, sopi compensate, model.save)")
    e.add_argument(
        "--c", action="store_true", required=True, help="write C99 (the one target so far)"
    )
    e.add_argument("-o", "--output", required=True, help="header file to write (.h)")
    e.add_argument(
        "--name",
        default="sopi_model",
        help="prefix of the C names: NAME_state, NAME_reset, NAME_step (default sopi_model)",
    )
    e.set_defaults(func=cmd_export)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sopi",
        description="Hysteresis modelling and compensation for piezo stages "
        "(play/stop operator Prandtl-Ishlinskii models).",
    )
    p.add_argument("--version", action="version", version=f"sopi {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = sub.add_parser("demo", help="the whole pipeline on the simulated stage, with figures")
    d.add_argument("--out", default="sopi-demo", help="output folder (default: ./sopi-demo)")
    d.add_argument("--seed", type=int, default=0, help="noise seed of the simulated stage")
    d.add_argument("--quick", action="store_true", help="short records (2 s at 2 kHz)")
    d.add_argument(
        "--stage",
        choices=["piezo", "asymmetric", "rate-dependent"],
        default="piezo",
        help="the simulated stage: a piezo stage (default), one with asymmetric loops, "
        "one whose loops widen with the rate",
    )
    d.set_defaults(func=cmd_demo)

    r = sub.add_parser("reproduce", help="the dissertation's simulation tables, beside sopi's")
    r.set_defaults(func=cmd_reproduce)

    f = sub.add_parser("fit", help="identify a model (any family) from a measurement file")
    f.add_argument("data", help="CSV (columns v, y, optional t), NPZ or MAT file")
    f.add_argument("-o", "--output", required=True, help="model file to write (JSON)")
    f.add_argument("-n", type=int, default=None, help="number of play operators (default 10)")
    f.add_argument(
        "--model",
        choices=list(_families()),
        default="play",
        help="model family (default play): "
        + "; ".join(f"{name}: {fam.summary}" for name, fam in _families().items()),
    )
    f.add_argument(
        "--family",
        choices=["free", "exponential"],
        default=None,
        help="weights of the play model (--model play): free (default) or the paper's exponential",
    )
    f.add_argument(
        "--warmup",
        default="0",
        help="start-up transient left out of the fit: samples (2000) or seconds (0.5s)",
    )
    f.add_argument(
        "--lag",
        help="sensor delay in samples, or 'auto' to estimate it (0-99 samples) from the record",
    )
    f.add_argument(
        "--creep",
        type=int,
        metavar="K",
        help="fit K creep lags on the hysteresis output of any --model (0: none; needs the "
        "sample rate: a t column, a '# fs = ...' line or --fs)",
    )
    f.add_argument(
        "--creep-on",
        choices=("output", "input"),
        help="with --creep: what the lags follow, the hysteresis output (default) or the "
        "input (every --model but modified and generalized)",
    )
    _read_options(f)
    f.set_defaults(func=cmd_fit)

    c = sub.add_parser(
        "compensate",
        help="the compensator of a fitted model (exact, or numerical with its stated accuracy)",
    )
    c.add_argument("model", help="a model file written by 'sopi fit'")
    c.add_argument("-o", "--output", required=True, help="compensator file to write (JSON)")
    c.add_argument(
        "--limits",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="rails of the command (default: the input range the fit saw, widened by 5 %%)",
    )
    c.add_argument("--no-limits", action="store_true", help="do not clamp the command")
    c.add_argument("--slew", type=float, help="largest change of the command per sample")
    c.set_defaults(func=cmd_compensate)

    a = sub.add_parser("apply", help="run a model or compensator file on a measurement file")
    a.add_argument("model", help="a file written by 'sopi fit' or 'sopi compensate'")
    a.add_argument("data", help="input file; a compensator reads the desired output y")
    a.add_argument("-o", "--output", required=True, help="CSV, NPZ or MAT file to write")
    a.add_argument(
        "--column",
        choices=["v", "y"],
        help="input column (default: y for a compensator, v for a plant)",
    )
    _read_options(a)
    a.set_defaults(func=cmd_apply)

    cp = sub.add_parser("compare", help="fit every model family and compare their errors")
    cp.add_argument("data", help="training measurement (v, y)")
    cp.add_argument("--holdout", help="validation measurement of the same device")
    cp.add_argument(
        "--warmup", default="0", help="start-up transient left out: samples or seconds (0.5s)"
    )
    cp.add_argument("--lag", help="sensor delay in samples for every family, or 'auto'")
    cp.add_argument(
        "--segments", type=int, help="score each of this many equal blocks (with --detrend)"
    )
    cp.add_argument(
        "--detrend",
        choices=["mean", "linear"],
        help="remove each block's mean error (a wandering sensor zero) or its linear drift",
    )
    cp.add_argument("--units", default="um", help="units of the output y (default um)")
    cp.add_argument(
        "-o",
        "--output",
        default=None,
        help=f"the PNG figure of each fit's error (default: {DEFAULT_COMPARE_FIGURE})",
    )
    cp.add_argument("--no-figure", action="store_true", help="print the table only")
    _read_options(cp)
    cp.set_defaults(func=cmd_compare)

    pl = sub.add_parser("plot", help="plot a measurement, with a model's prediction")
    pl.add_argument("data")
    pl.add_argument("model", nargs="?", help="optional model file")
    pl.add_argument("-o", "--output", required=True, help="PNG file to write")
    pl.add_argument("--warmup", default="0", help="start-up part to shade: samples or 0.5s")
    pl.add_argument("--units", default="um", help="units of the output y (default um)")
    pl.add_argument("--input-units", default="V", help="units of the input v (default V)")
    _read_options(pl)
    pl.set_defaults(func=cmd_plot)

    _add_export(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        return 0
    args = parser.parse_args(argv)

    def one_line(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: Any = None,
        line: str | None = None,
    ) -> None:
        # a warning as one line of its own, not Python's two (file, line and source)
        _say(f"sopi {args.command}: {category.__name__}: {message}")

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line
            args.func(args)
    except (CliError, ValueError, TypeError, OSError) as e:
        _say(f"sopi {args.command}: error: {e}")
        return 1
    except ImportError as e:
        _say(f"sopi {args.command}: error: {e}")
        return 1
    except Exception as e:  # a bug of sopi's: still one line, never a traceback
        _say(f"sopi {args.command}: internal error ({type(e).__name__}: {e}); please report it")
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
