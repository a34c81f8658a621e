"""Reading what sopi writes: a model (`Model.save`) or a fit (`Fit.save`), told apart by
the schema named in the file."""

from __future__ import annotations

import json
import os

from ._json import prefixed
from .identify import LoadedFit
from .models import Model, from_dict

#: Model and fit files are small (a model of a million operators takes about 40 MB); a
#: larger file is refused before it is parsed, which would take several times its size.
MAX_BYTES = 64 * 2**20


def _unique_keys(pairs: list[tuple[str, object]]) -> dict[str, object]:
    """An object of the file, refusing a key given twice (json's default keeps the last
    one silently; the C interface's reader refuses it too)."""
    d: dict[str, object] = {}
    for key, value in pairs:
        if key in d:
            raise ValueError(f"the key {key!r} appears twice in one object")
        d[key] = value
    return d


def load(path: str | os.PathLike[str]) -> Model | LoadedFit:
    """Read a model written by `Model.save` (or a fit written by `Fit.save`).

    ValueError or TypeError naming the file, and the field where there is one, for a
    file that is not such a model or fit: not JSON (a key given twice in one object
    included), nested too deeply, too large, or with a field of the wrong type or value.
    OSError when the file cannot be opened."""
    name = os.fspath(path)
    with open(path, "rb") as f:
        raw = f.read(MAX_BYTES + 1)
    if len(raw) > MAX_BYTES:
        raise ValueError(f"{name}: larger than {MAX_BYTES // 2**20} MB, not a sopi model file")
    try:
        d = json.loads(raw.decode("utf-8-sig"), object_pairs_hook=_unique_keys)
    except RecursionError:
        raise ValueError(f"{name} is not a sopi model: its JSON is nested too deeply") from None
    except ValueError as e:  # JSONDecodeError, UnicodeDecodeError, integers of > 4300 digits
        raise ValueError(f"{name} is not valid JSON: {e}") from None
    try:
        if isinstance(d, dict) and d.get("schema") == "sopi-fit":
            return LoadedFit.from_dict(d)
        return from_dict(d)
    except RecursionError:
        raise ValueError(f"{name}: the model is nested too deeply") from None
    except (ValueError, TypeError) as e:
        raise prefixed(e, f"{name}: ") from None
