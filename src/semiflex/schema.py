"""The declarative schema layer for user input (issue 17 item 3): msgspec structs with strict
types, no unknown keys and stated bounds, and one translation of their errors into
:class:`~semiflex.errors.ConfigError`.

A table of a TOML (or JSON) file is described once, as a :class:`Table` subclass whose fields
carry their types, bounds and units (in ``description``); :func:`parse` validates a mapping
against it, and :func:`json_schema` gives the JSON Schema that docs/formats.md shows (a test
checks that the two agree). Strict means what a TOML file says is what it gets: ``true`` is
not the number 1, ``64.0`` is not the integer 64, ``"1e-3"`` is not a number, ``inf`` and
``nan`` are refused where a finite value is needed (an integer is accepted where a real number
is asked for: ``amplitude = 1`` is 1.0).

Why msgspec (not pydantic, which this layer used first): every ``semiflex`` command validates
its input, so the schema library's import and the building of its validators are paid by every
process. pydantic cost 0.2-0.3 s of a 1.3 s TOML ``shear`` (its import, and about 2-5 ms per
model class); msgspec imports in about 20 ms and a struct class costs microseconds
(docs/results.md, start-up).

msgspec stops at the first error; :func:`parse` then walks the input against the schema once
more, field by field, so that one message names every offending key (what it must be and what
it was), as users of this layer expect.

Tables described here: ``[rheology]`` with ``[rheology.drag]`` and ``[rheology.kinetics]``
(:mod:`semiflex.protocols.rheology`), ``[creep]`` with ``[creep.kinetics]`` and
``[creep.solver]`` (:mod:`semiflex.protocols.creep`), the network tables
(:mod:`semiflex.tables`, :mod:`semiflex.config`), the filament JSON (:mod:`semiflex.io`), the
options and results of every study task (:mod:`semiflex.study_tasks`), the structure of a study
file (:class:`semiflex.study.StudyTable`) and the scalar state of a creep checkpoint
(:class:`semiflex.kinetics.checkpoint.CheckpointScalars`).
"""

from __future__ import annotations

import inspect
import json
import math
import re
import reprlib
import sys
import types
import typing
from typing import Annotated, Any, Literal, Mapping, TypeVar

import msgspec
from msgspec import Meta, Struct

from semiflex.errors import ConfigError

__all__ = ["Table", "Tagged", "parse", "problems", "dump", "fields", "json_schema", "real", "describe", "Positive",
           "PositiveInt", "Finite", "Meta"]

T = TypeVar("T", bound="Table")

#: the largest finite float: a real number that must be finite is bounded by it (msgspec has
#: no finiteness constraint; every comparison with NaN is false, so NaN fails the bound too)
_BIG = sys.float_info.max


def real(*, gt: float | None = None, ge: float | None = None, lt: float | None = None,
         le: float | None = None, description: str | None = None):
    """A finite real number with the given bounds (the type of a field): NaN and ±inf are
    refused (``input should be a finite number``)."""
    lo = {"gt": gt} if gt is not None else {"ge": -_BIG if ge is None else ge}
    hi = {"lt": lt} if lt is not None else {"le": _BIG if le is None else le}
    extra = {"description": description} if description is not None else {}
    return Annotated[float, Meta(**lo, **hi, **extra)]


def describe(tp, description: str):
    """``tp`` with a description (units; what the key means) for the JSON Schema."""
    return Annotated[tp, Meta(description=description)]


#: a finite real number > 0
Positive = real(gt=0)
#: a finite real number
Finite = real()
#: an integer ≥ 1
PositiveInt = Annotated[int, Meta(ge=1)]

#: errors listed in one message at most
_MAX_ERRORS = 10

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60


class Table(Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of every input table: strict types, unknown keys refused, immutable.

    A rule that types and bounds cannot state goes in ``__post_init__``, which raises
    ValueError; a message that begins with a key's name and a colon (``"strain: must be
    nonzero"``) is reported at that key, any other at the table."""


class Tagged(Table, tag_field="kind"):
    """Base of the alternatives of a table chosen by its ``kind`` key (the class's tag)."""


# ----------------------------------------------------------------------------- reading types
def _unwrap(tp):
    """``tp`` without its ``Annotated`` layers."""
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _alternatives(tp) -> list:
    """The members of a union type (each unwrapped), None left out; ``[tp]`` for another type."""
    tp = _unwrap(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return [x for a in typing.get_args(tp) for x in _alternatives(a)]
    return [] if tp is type(None) else [tp]


def _is_struct(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, Struct)


def fields(model: type[Table]) -> tuple[str, ...]:
    """The keys of a table type, in order."""
    tag = model.__struct_config__.tag_field
    return ((tag,) if tag else ()) + tuple(model.__struct_fields__)


def _tag(s) -> str | None:
    return s.__struct_config__.tag


# ----------------------------------------------------------------------------- error messages
_KINDS = {"float": "a valid number", "int": "a valid integer", "str": "a valid string", "bool": "a valid boolean",
          "array": "a valid list", "object": "a table", "null": "None"}
_CONTAINER = {"array": "a list", "object": "a table"}
_OPS = {">": "greater than", ">=": "greater than or equal to", "<": "less than", "<=": "less than or equal to"}
_AT = re.compile(r" - at `\$[^`]*`$")
_EXPECTED = re.compile(r"Expected `([^`]+)`(.*)")
_BOUND = re.compile(r" (>=|>|<=|<) (\S+)$")
_LENGTH = re.compile(r" of length (>=|<=) (\d+)$")


def _number(text: str) -> str:
    return text[:-2] if text.endswith(".0") else text


def _one_of(values) -> str:
    r = [repr(v) for v in values]
    return r[0] if len(r) == 1 else f"{', '.join(r[:-1])} or {r[-1]}"


def _message(err: str, value, tp, paths: str) -> str:
    """msgspec's message for ``value`` against ``tp`` in this layer's words."""
    text = _AT.sub("", err)
    literals = [v for a in _alternatives(tp) if typing.get_origin(a) is Literal for v in typing.get_args(a)]
    if literals:
        return f"input should be {_one_of(literals)}"
    if isinstance(value, float) and not math.isfinite(value) and float in _alternatives(tp):
        return "input should be a finite number"
    m = _EXPECTED.fullmatch(text)
    if m is None:
        return text  # a rule of the table (its __post_init__), in its own words
    kinds, rest = m[1].split(" | "), m[2]
    if rest.startswith(", got"):
        named = [k for k in kinds if k != "null"] or kinds
        if len(named) > 1 and all(k in _CONTAINER for k in named):
            return "must be " + " or ".join(_CONTAINER[k] for k in named)
        kind = _KINDS.get(named[0], named[0])
        if kind == "a table" and paths == "json":
            kind = "an object {...}"
        return f"input should be {kind}"
    b = _BOUND.fullmatch(rest)
    if b is not None:
        return f"input should be {_OPS[b[1]]} {_number(b[2])}"
    n = _LENGTH.fullmatch(rest)
    if n is not None:
        k, what = int(n[2]), ("List", "item") if kinds[0] == "array" else ("String", "character")
        most = "at least" if n[1] == ">=" else "at most"
        got = f" after validation, not {len(value)}" if what[0] == "List" else ""
        return f"{what[0].lower()} should have {most} {k} {what[1]}{'s' * (k != 1)}{got}"
    return text


class _Error(typing.NamedTuple):
    path: tuple
    text: str
    value: Any  # _MISSING for a missing key
    unknown: tuple = ()  # the unknown keys of a table, and
    allowed: tuple = ()  # the keys it has


_MISSING = object()


def _check(tp, value) -> str | None:
    try:
        msgspec.convert(value, tp)
    except msgspec.ValidationError as exc:
        return str(exc)
    return None


def _collect(tp, value, path: tuple, out: list, paths: str, err: str | None = None) -> None:
    """Every error of ``value`` against ``tp`` (``err``: msgspec's first, if known), appended to
    ``out``: tables and lists are walked key by key and item by item."""
    err = _check(tp, value) if err is None else err
    if err is None:
        return
    alts = _alternatives(tp)
    structs = [a for a in alts if _is_struct(a)]
    if isinstance(value, dict) and structs:
        _collect_table(structs, value, path, out, paths, err)
        return
    base = next((a for a in alts if typing.get_origin(a) in (list, tuple, dict)), None)
    n = len(out)
    if isinstance(value, list) and base is not None and typing.get_origin(base) in (list, tuple):
        item = typing.get_args(base)[0]  # list[X], or tuple[X, ...]
        for i, v in enumerate(value):
            _collect(item, v, path + (i,), out, paths)
    elif isinstance(value, dict) and base is not None and typing.get_origin(base) is dict:
        _, vt = typing.get_args(base)
        for k, v in value.items():
            _collect(vt, v, path + (k,), out, paths)
    if len(out) == n:  # the container itself (its type, its length)
        out.append(_Error(path, _message(err, value, tp, paths), value))


def _collect_table(structs: list, value: dict, path: tuple, out: list, paths: str, err: str) -> None:
    if len(structs) > 1:  # alternatives chosen by their tag
        key = structs[0].__struct_config__.tag_field
        if key not in value:
            out.append(_Error(path + (key,), "field required", _MISSING))
            return
        match = [s for s in structs if _tag(s) == value[key]]
        if not match:
            tags = ", ".join(repr(_tag(s)) for s in structs)
            out.append(_Error(path, f"input tag {_short.repr(value[key])} found using {key!r} does not match any "
                                    f"of the expected tags: {tags}", _MISSING))
            return
        s = match[0]
    else:
        s = structs[0]
    n = len(out)
    names = fields(s)
    unknown = tuple(k for k in value if k not in names) if s.__struct_config__.forbid_unknown_fields else ()
    if unknown:
        out.append(_Error(path, "", None, unknown, names))
    for f in msgspec.structs.fields(s):
        if f.encode_name not in value:
            if f.required:
                out.append(_Error(path + (f.encode_name,), "field required", _MISSING))
            continue
        _collect(f.type, value[f.encode_name], path + (f.encode_name,), out, paths)
    if len(out) == n:  # every key is right: a rule of the table (its __post_init__)
        text = _message(_check(s, value) or err, value, s, paths)
        key, sep, rest = text.partition(": ")
        if sep and key in names:  # a rule about one key names it first: 'strain: must be ...'
            out.append(_Error(path + (key,), rest, value.get(key, _MISSING)))
        else:  # (the table itself is not repeated after its rule)
            out.append(_Error(path, text, _MISSING))


# ----------------------------------------------------------------------------- where, in words
def _components(path) -> list[str]:
    """Location path → its written components: ``["species", 0, "lengths"]`` →
    ``["species[0]", "lengths"]``."""
    comps: list[str] = []
    for k in path:
        if isinstance(k, int) and comps:
            comps[-1] += f"[{k}]"
        else:
            comps.append(str(k))
    return comps


def _header(table: str, comps: list[str]) -> str:
    """``[table.sub.sub]``, or ``top level`` for a whole file's own keys."""
    head = ".".join(([table] if table else []) + comps)
    return f"[{head}]" if head else "top level"


def _where(table: str, path) -> str:
    """``[table.sub] key[i]`` for a location path (keys and indices); ``key`` alone for a key
    of a whole file (``table`` empty)."""
    comps = _components(path)
    if not comps:
        return _header(table, [])
    if not table and len(comps) == 1:
        return comps[0]
    return f"{_header(table, comps[:-1])} {comps[-1]}"


def _messages(model, data, table: str, paths: str, first: str) -> list[str]:
    """One message per offending key of ``data`` (unknown keys grouped by table)."""
    if paths == "json":
        where = lambda p: ".".join([table] * bool(table) + _components(p)) or "(top level)"  # noqa: E731
        header = where
    else:
        where = lambda p: _where(table, p)  # noqa: E731
        header = lambda p: _header(table, _components(p))  # noqa: E731
    errors: list[_Error] = []
    _collect(model, data, (), errors, paths, first)
    msgs = [f"{header(list(e.path))}: unknown key(s) {_short.repr(sorted(map(str, e.unknown)))}; "
            f"allowed: {sorted(e.allowed)}" for e in errors if e.unknown]
    seen = set()
    for e in errors:
        if e.unknown:
            continue
        w = where(list(e.path))
        text = e.text[0].lower() + e.text[1:]
        if (w, text) in seen:
            continue
        seen.add((w, text))
        got = "" if e.value is _MISSING else f", got {_short.repr(e.value)}"
        msgs.append(f"{w}: {text}{got}")
    return msgs or [first]  # (the walk finds what msgspec found; its words if not)


def _python_floats(x):
    """``x`` with every instance of a subclass of float (numpy.float64, from a program rather
    than a file) made a float: msgspec takes float itself only."""
    if isinstance(x, float):
        return float(x)
    if isinstance(x, dict):
        return {k: _python_floats(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_python_floats(v) for v in x]
    return x


def _convert(model, data):
    """(the validated value, None), or (None, (msgspec's first error, the data it was for)).
    A refused input is tried once more with its numpy reals made floats (a numpy.float64 is
    a real number here, as it is to Python); a valid input costs one conversion."""
    try:
        return msgspec.convert(data, model), None
    except msgspec.ValidationError:
        data = _python_floats(data)
    try:
        return msgspec.convert(data, model), None
    except msgspec.ValidationError as exc:
        return None, (str(exc), data)


def problems(model: type, data: Any) -> list[str]:
    """What is wrong with ``data`` (a JSON-like mapping) as ``model``, one message per key named
    as a JSON path; [] if nothing is."""
    _, bad = _convert(model, data)
    return [] if bad is None else _messages(model, bad[1], "", "json", bad[0])


def parse(model: type[T], data: Any, table: str, *, paths: Literal["toml", "json"] = "toml") -> T:
    """``model`` validated from ``data`` (the contents of the TOML table ``[table]``; ``table``
    empty for a whole file); a ConfigError naming every offending key, what it must be and what
    it was. ``paths="json"`` names keys as JSON paths (``filaments[2].points``, ``(top level)``)
    instead of TOML tables (``[species[0].lengths] L``)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{table}] must be a table, got {type(data).__name__}" if table else
                          f"the file must hold a table of keys, got {type(data).__name__}")
    t, bad = _convert(model, dict(data))
    if bad is None:
        return t
    msgs = _messages(model, bad[1], table, paths, bad[0])
    if len(msgs) > _MAX_ERRORS:  # a file of a million bad numbers: the first few, and a count
        msgs = msgs[:_MAX_ERRORS] + [f"… and {len(msgs) - _MAX_ERRORS} more"]
    raise ConfigError("; ".join(msgs)) from None


def dump(t: Table, *, exclude_none: bool = False, exclude: typing.Iterable[str] = ()) -> dict:
    """A table as plain data (dicts, lists, numbers, strings; the ``kind`` of a tagged table
    included; a tuple-typed field as a list): keys that are None left out with ``exclude_none``
    (at every level), the top-level keys in ``exclude`` left out."""
    d = msgspec.to_builtins(t)
    for k in exclude:
        d.pop(k, None)
    return _plain(d, exclude_none)


def _plain(x, exclude_none: bool):
    if isinstance(x, dict):
        return {k: _plain(v, exclude_none) for k, v in x.items() if not (exclude_none and v is None)}
    if isinstance(x, (list, tuple)):
        return [_plain(v, exclude_none) for v in x]
    return x


def _tidy(s):
    """A JSON Schema without the ±(largest float) bounds that stand for 'finite' (JSON numbers
    are finite by definition), in one form for every msgspec release: descriptions dedented
    (msgspec 0.19 and later dedent a class's docstring), ``null`` last among alternatives."""
    if isinstance(s, dict):
        out = {}
        for k, v in s.items():
            if k in ("maximum", "minimum") and isinstance(v, float) and abs(v) == _BIG:
                continue
            if k == "description" and isinstance(v, str):
                v = inspect.cleandoc(v)
            elif k == "anyOf" and isinstance(v, list):
                v = sorted(v, key=lambda x: x == {"type": "null"})
            out[k] = _tidy(v)
        return out
    if isinstance(s, list):
        return [_tidy(v) for v in s]
    return s


def json_schema(model: type[Table], table: str, title: str | None = None) -> str:
    """The JSON Schema (draft 2020-12, as msgspec emits it) of ``[table]`` (or of a whole file,
    named by ``title``), pretty-printed."""
    s = _tidy(msgspec.json.schema(model))
    defs = s.get("$defs", {})
    top = defs.pop(model.__name__)
    if defs:
        top["$defs"] = defs
    top["title"] = title or f"[{table}]"
    return json.dumps(top, indent=2, ensure_ascii=False, sort_keys=True)
