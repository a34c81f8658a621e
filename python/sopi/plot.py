"""Figures (matplotlib, the optional extra `sopi[plot]`). Figures are built on
`matplotlib.figure.Figure` directly, never through pyplot, so they render headless (Agg)
and leave a user's interactive backend alone."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .models import PlayModel, StopModel

Curve = tuple[str, np.ndarray, np.ndarray]


def _figure(ncols: int = 1, width: float = 6.4, height: float = 4.4) -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise ImportError("plots need matplotlib: pip install 'sopi[plot]'") from None
    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    return fig, [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]


def _save(fig: Any, path: str | os.PathLike[str] | None) -> Any:
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def loops(
    panels: Sequence[tuple[str, Sequence[Curve]]],
    path: str | os.PathLike[str] | None = None,
    xlabel: str = "command v (V)",
    ylabel: str = "displacement y (um)",
) -> Any:
    """Input-output loops, one panel per (title, curves); a curve is (label, x, y)."""
    fig, axes = _figure(len(panels), width=4.6, height=4.2)
    for ax, (title, curves) in zip(axes, panels, strict=True):
        for label, x, y in curves:
            ax.plot(x, y, lw=1.0, label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def errors(
    panels: Sequence[tuple[str, np.ndarray, Sequence[tuple[str, np.ndarray]]]],
    path: str | os.PathLike[str] | None = None,
    ylabel: str = "error (% of peak)",
) -> Any:
    """Error time histories, one panel per (title, t, [(label, error)])."""
    fig, axes = _figure(len(panels), width=4.6, height=3.6)
    for ax, (title, t, curves) in zip(axes, panels, strict=True):
        for label, e in curves:
            ax.plot(t, e, lw=0.9, label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def densities(
    models: Sequence[tuple[str, PlayModel | StopModel]],
    path: str | os.PathLike[str] | None = None,
) -> Any:
    """Density functions: each model's weights against its thresholds (Figures 3.5b,
    4.10b), with the linear term q noted in the legend."""
    fig, (ax,) = _figure(1)
    for label, m in models:
        kind = "p(r)" if isinstance(m, PlayModel) else "g(s)"
        ax.plot(m.thresholds, m.weights, "o-", ms=3, lw=1, label=f"{label}: {kind}, q = {m.q:.3g}")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel("threshold r or s (V or um)")
    ax.set_ylabel("density p or g (1)")
    ax.set_title("density functions", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def measurement(
    v: np.ndarray,
    y: np.ndarray,
    prediction: np.ndarray | None = None,
    path: str | os.PathLike[str] | None = None,
    t: np.ndarray | None = None,
) -> Any:
    """A measurement's loop and time history, with a model's prediction if given."""
    fig, (a, b) = _figure(2, width=4.8, height=4.0)
    tt = np.arange(len(v)) if t is None else t
    a.plot(v, y, lw=0.9, label="measured")
    if prediction is None:
        b.plot(tt, y, lw=0.9, label="measured")
        b.set_ylabel("output y (um)")
    else:
        a.plot(v, prediction, lw=0.9, ls="--", label="model")
        b.plot(tt, y - prediction, lw=0.9, label="measured - model")
        b.set_ylabel("model error (um)")
    a.set_xlabel("input v (V)")
    a.set_ylabel("output y (um)")
    b.set_xlabel("time t (s)" if t is not None else "sample")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)
