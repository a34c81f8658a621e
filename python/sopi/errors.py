"""The exceptions of sopi: every one a `ValueError`, so code that catches `ValueError` keeps
working, with a subclass per kind of problem for code that wants to tell them apart.

- `NonFiniteError`: a NaN or infinite sample, parameter or state value.
- `LengthMismatchError`: arrays whose lengths must agree do not (input and output, thresholds
  and weights, a state and its model).
- `NotInvertibleError`: a model without an inverse, so no compensator (4.10-4.14 need every
  slope q + p_1 + ... + p_j > 0; the numerical inverses need a monotone model).
- `ParameterError`: a parameter outside its admissible set (thresholds not strictly
  increasing or negative, a negative rate gain, a sample rate <= 0, ...).
- `IdentificationError`: measurement data that cannot determine the model.
- `MissingSampleRateError` (a `ParameterError`, and a `TypeError` as before): a model or fit
  that needs the sample rate got none (a rate-dependent model, creep lags, `warmup_s=`).

One warning, `RangeWarning` (a `UserWarning`): a trajectory leaves the range a fit saw, or a
command was clipped to its limits.

The core raises them (their home is `sopi._core`); the Python layer raises the same classes.
"""

from __future__ import annotations

from ._core import (
    IdentificationError,
    LengthMismatchError,
    NonFiniteError,
    NotInvertibleError,
    ParameterError,
)


class MissingSampleRateError(ParameterError, TypeError):
    """A rate-dependent model, a fit with creep lags or a warmup in seconds, without a
    sample rate: neither the model's own `fs` nor one passed as `fs=`. A
    `ParameterError` (so a `ValueError`), and a `TypeError` as before."""


class IdentificationWarning(UserWarning):
    """A fit ran, but the record determines part of the model poorly (e.g. creep lags from
    a record in which the input never holds still)."""


class RangeWarning(UserWarning):
    """A desired trajectory leaves the output range the fit saw (the model is extrapolated
    there), or commands were clipped to the command limits."""


__all__ = [
    "IdentificationWarning",
    "MissingSampleRateError",
    "RangeWarning",
    "IdentificationError",
    "LengthMismatchError",
    "NonFiniteError",
    "NotInvertibleError",
    "ParameterError",
]
