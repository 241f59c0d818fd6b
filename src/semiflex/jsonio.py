"""The JSON policy of semiflex, in one place.

Three kinds of JSON, three rules:

* **Output for people and scripts** (``--json`` of every command): :func:`plain` turns numpy
  scalars and arrays into Python numbers and lists and every non-finite number into ``null``,
  so the document is standard JSON (``NaN`` is not JSON) and a missing value is visibly missing.
* **Internal records** (HDF5 attributes, checkpoints, the study catalogue): ``json.dumps(...,
  default=default)`` — :func:`default` converts numpy values, tuples and sets; ``NaN`` and
  ``Infinity`` are kept (Python's JSON tokens) because a record must round-trip exactly.
* **Files users hand in** (filament JSON): strict parsing, :func:`loads_strict` — no
  ``NaN``/``Infinity`` tokens and no duplicate keys (:func:`semiflex.io.read_filaments_json`);
  semiflex writes them with :func:`pretty` (one filament per line where it fits, floats exact).

Internal records are written by :func:`record`; identities (a study run's cache key, a creep
run's configuration hash) are :func:`digest` of a canonical form (:func:`canonical` where
``W = 12`` and ``W = 12.0`` must be the same).

This module imports nothing heavy: numpy values are recognised only once numpy is loaded (the
CLI starts without it).
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import sys

from semiflex.errors import InputError

__all__ = ["plain", "default", "record", "digest", "canonical", "loads_strict", "pretty"]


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


def record(value, what: str = "value") -> str:
    """The JSON text of an internal record (HDF5 attribute, checkpoint state): :func:`default`
    for numpy values, NaN and Infinity kept (they must round-trip). InputError naming ``what``
    if the value cannot be stored."""
    try:
        return json.dumps(value, default=default)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} cannot be stored: {exc}") from None


def digest(obj) -> str:
    """SHA-256 (64 hex digits) of ``obj`` as compact JSON with sorted keys: the identity of a
    run's parameters (``obj`` must already be JSON-ready: see :func:`canonical`)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def canonical(o):
    """JSON-ready canonical form for :func:`digest`: dict keys as strings, tuples as lists, and
    integers below 2⁵³ as floats (``W = 12`` and ``W = 12.0`` are the same configuration).
    InputError for any other type."""
    if isinstance(o, dict):
        return {str(k): canonical(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [canonical(v) for v in o]
    if isinstance(o, bool) or o is None or isinstance(o, str):
        return o
    if isinstance(o, numbers.Integral):  # int, numpy integers (numpy's bool_ is neither)
        return float(o) if abs(int(o)) < 2**53 else int(o)
    if isinstance(o, numbers.Real):
        return float(o)
    raise InputError(f"cannot hash a configuration value of type {type(o).__name__}: {o!r}")


def loads_strict(text: str, fail):
    """Parse JSON that a user handed in: no ``NaN``/``Infinity`` tokens, no duplicate keys.
    ``fail(msg)`` raises the caller's error (it names the file); every problem goes through it."""

    def no_constant(name):
        fail(f"{name} is not a valid JSON number (values must be finite)")

    def pairs(kv):
        d = {}
        for k, v in kv:
            if k in d:
                fail(f"duplicate key {k!r} in a JSON object")
            d[k] = v
        return d

    try:
        return json.loads(text, parse_constant=no_constant, object_pairs_hook=pairs)
    except json.JSONDecodeError as exc:
        fail(f"malformed JSON: {exc}")
    except RecursionError:
        fail("malformed JSON: nested too deeply")
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        fail(f"malformed JSON: {str(exc)[:120]}")


def pretty(v, indent: int = 0, width: int = 140) -> str:
    """Readable, exact JSON of plain data (``allow_nan=False``): a container that fits in
    ``width`` on one line stays on it; lists of 2- or 3-number points go several to a line;
    floats are written with ``repr``, which round-trips."""
    compact = json.dumps(v, ensure_ascii=False, allow_nan=False)
    if len(compact) + indent <= width or not isinstance(v, (dict, list)) or not v:
        return compact
    pad = " " * (indent + 2)
    if isinstance(v, dict):
        items = [f"{pad}{json.dumps(k, ensure_ascii=False)}: {pretty(x, indent + 2, width).lstrip()}"
                 for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    if all(isinstance(x, list) and len(x) in (2, 3) and all(type(y) in (int, float) for y in x)
           for x in v):
        parts = [json.dumps(x, allow_nan=False) for x in v]
        lines, cur = [], ""
        for p in parts:
            if cur and len(cur) + len(p) + indent + 4 > width:
                lines.append(cur)
                cur = p
            else:
                cur = f"{cur}, {p}" if cur else p
        lines.append(cur)
        return "[\n" + ",\n".join(pad + ln for ln in lines) + "\n" + " " * indent + "]"
    items = [pad + pretty(x, indent + 2, width) for x in v]
    return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"
