"""Reading what sopi writes: a model (`Model.save`) or a fit (`Fit.save`), told apart by
the schema named in the file."""

from __future__ import annotations

import json
import os

from .identify import LoadedFit
from .models import Model, from_dict


def load(path: str | os.PathLike[str]) -> Model | LoadedFit:
    """Read a model written by `Model.save` (or a fit written by `Fit.save`)."""
    with open(path, encoding="utf-8") as f:
        try:
            d = json.load(f)
        except json.JSONDecodeError as e:
            raise ValueError(f"{os.fspath(path)} is not valid JSON: {e}") from None
    if isinstance(d, dict) and d.get("schema") == "sopi-fit":
        return LoadedFit.from_dict(d)
    return from_dict(d)
