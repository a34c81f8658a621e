"""sopi: stop operator-based Prandtl-Ishlinskii models for smart actuator hysteresis.

Model a piezo stage with a play model (POPI), cancel its hysteresis with a stop model
(SOPI) or the exact inverse, and run it all per sample with explicit state. The
recurrences run in a Rust core (`sopi._core`).

    >>> import numpy as np, sopi
    >>> plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, q=0.65, n=10)
    >>> v = 40 * np.sin(2 * np.pi * np.arange(0, 2, 1e-3))
    >>> y = sopi.series(plant.compensator(), plant)(v)
    >>> bool(np.max(np.abs(y - v)) < 1e-9)
    True
"""

from . import envelopes, errors, export, io, metrics
from ._core import __version__
from ._state import PlayState, SeriesState, State, StopState
from .actuator import ActuatorOptions, ActuatorStream, SimulatedActuator, Stage
from .bouc_wen import (
    BoucWenCompensator,
    BoucWenCompensatorState,
    BoucWenModel,
    BoucWenState,
)
from .creep import CreepCompensator, CreepModel, CreepState
from .errors import (
    IdentificationError,
    IdentificationWarning,
    LengthMismatchError,
    MissingSampleRateError,
    NonFiniteError,
    NotInvertibleError,
    ParameterError,
    RangeWarning,
)
from .files import load
from .generalized import (
    GeneralizedCompensator,
    GeneralizedPlayModel,
    GeneralizedState,
    GeneralizedStopModel,
)
from .identify import Fit, LoadedFit, Relations, fit_compensator, fit_play, relations
from .kp import KPCompensator, KPModel, KPState
from .models import (
    Bank,
    HysteresisModel,
    Model,
    PlayModel,
    Series,
    StopModel,
    Stream,
    from_dict,
    series,
)
from .modified import ModifiedCompensator, ModifiedPlayModel
from .online import AdaptiveStream, OnlineFit
from .preisach import PreisachCompensator, PreisachModel, PreisachState
from .rate_dependent import RateDependentCompensator, RateDependentPlayModel, RateState
from .select import Comparison, compare, fit
from .stages import Delay, DelayState, Limits, LimitsState, Offset, OffsetState

__all__ = [
    "AdaptiveStream",
    "OnlineFit",
    "IdentificationError",
    "LengthMismatchError",
    "MissingSampleRateError",
    "NonFiniteError",
    "NotInvertibleError",
    "ParameterError",
    "IdentificationWarning",
    "RangeWarning",
    "errors",
    "Delay",
    "DelayState",
    "Limits",
    "LimitsState",
    "Offset",
    "OffsetState",
    "ActuatorOptions",
    "ActuatorStream",
    "Bank",
    "BoucWenCompensator",
    "BoucWenModel",
    "BoucWenCompensatorState",
    "BoucWenState",
    "Comparison",
    "CreepCompensator",
    "CreepModel",
    "CreepState",
    "GeneralizedCompensator",
    "GeneralizedPlayModel",
    "GeneralizedState",
    "GeneralizedStopModel",
    "envelopes",
    "export",
    "KPCompensator",
    "KPModel",
    "KPState",
    "ModifiedCompensator",
    "PreisachCompensator",
    "PreisachModel",
    "PreisachState",
    "ModifiedPlayModel",
    "RateDependentCompensator",
    "RateDependentPlayModel",
    "RateState",
    "compare",
    "fit",
    "SimulatedActuator",
    "Stage",
    "io",
    "Fit",
    "LoadedFit",
    "Relations",
    "fit_compensator",
    "fit_play",
    "relations",
    "HysteresisModel",
    "Model",
    "PlayModel",
    "PlayState",
    "Series",
    "SeriesState",
    "State",
    "StopModel",
    "StopState",
    "Stream",
    "__version__",
    "from_dict",
    "load",
    "metrics",
    "series",
]
