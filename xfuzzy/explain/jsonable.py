"""Turn explanation data (dataclasses of numpy arrays) into JSON-ready Python values.

NaN and infinities (for example the excluded sky rows of a saliency map) become ``None``, so the
result passes ``json.dumps(..., allow_nan=False)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def jsonable(value: Any) -> Any:
    """Return ``value`` as nested dicts, lists, str, int, float, bool and None (NaN and inf -> None).

    Args:
        value: numpy arrays and scalars, dataclass instances, mappings, sequences, plain scalars.

    >>> jsonable({"map": np.array([[0.5, np.nan]]), "rows": np.array([True, False]), "k": np.int64(3)})
    {'map': [[0.5, None]], 'rows': [True, False], 'k': 3}
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f":
            obj = value.astype(object)
            obj[~np.isfinite(value)] = None
            return obj.tolist()
        return value.tolist()
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, str | int | bool):
        return value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    raise TypeError(f"jsonable: cannot convert a value of type {type(value).__name__}")
