"""The JSON policy of semiflex, in one place.

Three kinds of JSON, three rules:

* **Output for people and scripts** (``--json`` of every command): :func:`plain` turns numpy
  scalars and arrays into Python numbers and lists and every non-finite number into ``null``,
  so the document is standard JSON (``NaN`` is not JSON) and a missing value is visibly missing.
* **Internal records** (HDF5 attributes, checkpoints, the study catalogue): ``json.dumps(...,
  default=default)`` — :func:`default` converts numpy values, tuples and sets; ``NaN`` and
  ``Infinity`` are kept (Python's JSON tokens) because a record must round-trip exactly.
* **Files users hand in** (filament JSON): strict parsing, no ``NaN``/``Infinity`` tokens and
  no duplicate keys (:func:`semiflex.io.read_filaments_json`).

This module imports nothing heavy: numpy values are recognised only once numpy is loaded (the
CLI starts without it).
"""

from __future__ import annotations

import math
import numbers
import sys

__all__ = ["plain", "default"]


def plain(obj):
    """``obj`` with numpy values as Python ones, tuples as lists, dict keys as strings and
    non-finite numbers as None (recursively): ready for standard JSON output."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, (bool, str)) or obj is None:
        return obj
    if isinstance(obj, numbers.Integral):  # int, numpy integers
        return int(obj)
    if isinstance(obj, numbers.Real):  # float, numpy floats
        v = float(obj)
        return v if math.isfinite(v) else None
    np = sys.modules.get("numpy")  # no numpy loaded: no numpy values to convert
    if np is not None and isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if np is not None and isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def default(o):
    """``json.dumps(default=...)`` hook of every internal record: numpy scalars and arrays,
    tuples and sets → Python values and lists; anything else is a TypeError."""
    np = sys.modules.get("numpy")
    if np is not None:
        if isinstance(o, np.integer):
            return int(o)
        if isinstance(o, np.floating):
            return float(o)
        if isinstance(o, np.bool_):
            return bool(o)
        if isinstance(o, np.ndarray):
            return o.tolist()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    raise TypeError(f"object of type {type(o).__name__} is not JSON serialisable")
