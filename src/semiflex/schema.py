"""The declarative schema layer for user input (issue 17 item 3): pydantic v2 models with strict
types, no unknown keys and stated bounds, and one translation of their errors into
:class:`~semiflex.errors.ConfigError`.

A table of a TOML (or JSON) file is described once, as a :class:`Table` subclass whose fields
carry their types, bounds and units (in ``description``); :func:`parse` validates a mapping
against it, and :func:`json_schema` gives the JSON Schema that docs/formats.md shows (a test
checks that the two agree). Strict means what a TOML file says is what it gets: ``true`` is
not the number 1, ``64.0`` is not the integer 64, ``"1e-3"`` is not a number, ``inf`` and
``nan`` are refused where a finite value is needed (an integer is accepted where a real number
is asked for: ``amplitude = 1`` is 1.0).

Tables described here so far: ``[rheology]`` with ``[rheology.drag]`` and
``[rheology.kinetics]`` (:mod:`semiflex.protocols.rheology`), ``[creep]`` with
``[creep.kinetics]`` and ``[creep.solver]`` (:mod:`semiflex.protocols.creep`), the options of
every study task (:mod:`semiflex.study_tasks`), the structure of a study file
(:class:`semiflex.study.StudyTable`) and the scalar state of a creep checkpoint
(:class:`semiflex.kinetics.checkpoint.CheckpointScalars`). The other tables still use
their own validators (docs/redesign_inventory.md lists them).
"""

from __future__ import annotations

import json
import reprlib
import types
import typing
from typing import Annotated, Any, Literal, Mapping, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from semiflex.errors import ConfigError

__all__ = ["Table", "parse", "json_schema", "Positive", "PositiveInt", "Finite"]

T = TypeVar("T", bound="Table")

#: a finite real number > 0
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
#: a finite real number
Finite = Annotated[float, Field(allow_inf_nan=False)]
#: an integer ≥ 1
PositiveInt = Annotated[int, Field(ge=1)]

#: errors listed in one message at most
_MAX_ERRORS = 10

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60


class Table(BaseModel):
    """Base of every input table: strict types, unknown keys refused, immutable."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


def _leaves(ann) -> list:
    """The alternatives of an annotation: ``Annotated`` and ``Optional``/unions unwrapped."""
    origin = typing.get_origin(ann)
    if origin is Annotated:
        return _leaves(typing.get_args(ann)[0])
    if origin is typing.Union or origin is types.UnionType:
        return [x for a in typing.get_args(ann) for x in _leaves(a)]
    return [] if ann is type(None) else [ann]


def _fields(c) -> dict:
    """name → annotation of the keys of a table type: a model, or a TypedDict (the fast form
    for long lists of small objects, e.g. the filaments of a JSON); {} for anything else."""
    if isinstance(c, type) and issubclass(c, BaseModel):
        return {k: f.annotation for k, f in c.model_fields.items()}
    if typing.is_typeddict(c):
        return typing.get_type_hints(c, include_extras=True)
    return {}


def _models(leaves: list) -> list:
    """The table types (models, TypedDicts) among the alternatives of an annotation."""
    return [a for a in leaves if _fields(a)]


def _is_branch_of(c, k: str) -> bool:
    """Whether the error-location element ``k`` names the union alternative ``c``: its class
    name (``function-after[check(), Name]`` when a validator wraps it), pydantic's
    ``list[...]``, or the tag of a discriminated union (a Literal field)."""
    name = getattr(c, "__name__", None)
    if name is not None and (k == name or k.endswith((f"[{name}]", f", {name}]"))):  # a validator wraps it
        return True
    if k.startswith("list[") and typing.get_origin(c) is list:
        return True
    return any(k in typing.get_args(a) for a in _fields(c).values() if typing.get_origin(a) is Literal)


def _walk(model, loc: tuple) -> tuple[list, int | None, list]:
    """An error location read against the model: the keys and list indices a user wrote (union
    branches left out), the position in ``loc`` of the first union branch (None if none), and the
    alternatives of the annotation at the end (the allowed keys of an unknown key's table)."""
    cur, path, first_branch = [model], [], None
    for i, k in enumerate(loc):
        if isinstance(k, int):
            path.append(k)
            cur = [x for c in cur if typing.get_origin(c) is list for x in _leaves(typing.get_args(c)[0])]
            continue
        owners = [_fields(m) for m in _models(cur) if k in _fields(m)]
        if owners:
            path.append(k)
            cur = [x for f in owners for x in _leaves(f[k])]
            continue
        branch = [c for c in cur if _is_branch_of(c, k)]
        if branch and len(cur) > 1:
            first_branch = i if first_branch is None else first_branch
            cur = branch
            continue
        path.append(k)
        cur = []
    return path, first_branch, cur


def _components(path: list) -> list[str]:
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


def _where(table: str, path: list) -> str:
    """``[table.sub] key[i]`` for a location path (keys and indices); ``key`` alone for a key
    of a whole file (``table`` empty)."""
    comps = _components(path)
    if not comps:
        return _header(table, [])
    if not table and len(comps) == 1:
        return comps[0]
    return f"{_header(table, comps[:-1])} {comps[-1]}"


#: errors that only say the input has another container type than one branch of a union
_TYPE_ONLY = {"model_type": "a table", "list_type": "a list", "dict_type": "a table",
              "model_attributes_type": "a table"}


def _union_errors(model, errors: list) -> list:
    """Of the errors of a union-typed key, those of the branch the input was meant for (the
    branches whose container type matched); if none matched, one error naming the branches."""
    out, groups = [], {}
    for e in errors:
        _, b, _ = _walk(model, e["loc"])
        if b is None:
            out.append(e)
        else:
            groups.setdefault(tuple(e["loc"][:b]), []).append((b, e))
    for stem, g in groups.items():
        real = [e for b, e in g if not (e["type"] in _TYPE_ONLY and len(e["loc"]) == b + 1)]
        if real:
            out.extend(real)
        else:
            kinds = " or ".join(dict.fromkeys(_TYPE_ONLY.get(e["type"], e["type"]) for _, e in g))
            out.append({"loc": stem, "type": "union", "msg": f"Must be {kinds}", "input": g[0][1]["input"]})
    return out


def parse(model: type[T], data: Any, table: str, *, paths: Literal["toml", "json"] = "toml") -> T:
    """``model`` validated from ``data`` (the contents of the TOML table ``[table]``; ``table``
    empty for a whole file); a ConfigError naming every offending key, what it must be and what
    it was. ``paths="json"`` names keys as JSON paths (``filaments[2].points``, ``(top level)``)
    instead of TOML tables (``[species[0].lengths] L``)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{table}] must be a table, got {type(data).__name__}" if table else
                          f"the file must hold a table of keys, got {type(data).__name__}")
    if paths == "json":
        where = lambda p: ".".join([table] * bool(table) + _components(p)) or "(top level)"  # noqa: E731
        header = where
    else:
        where = lambda p: _where(table, p)  # noqa: E731
        header = lambda p: _header(table, _components(p))  # noqa: E731
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        errors = _union_errors(model, exc.errors())
        msgs, unknown = [], {}
        for e in errors:
            if e["type"] == "extra_forbidden":
                parent, _, alts = _walk(model, e["loc"][:-1])
                unknown.setdefault(tuple(parent), (alts, []))[1].append(str(e["loc"][-1]))
        for parent, (alts, names) in sorted(unknown.items(), key=lambda t: [str(k) for k in t[0]]):
            allowed = sorted({k for m in _models(alts) for k in _fields(m)})
            w = header(list(parent))
            msgs.append(f"{w}: unknown key(s) {_short.repr(sorted(names))}; allowed: {allowed}")
        seen = set()
        for e in errors:
            if e["type"] == "extra_forbidden":
                continue
            w = where(_walk(model, e["loc"])[0])
            text = e["msg"].removeprefix("Value error, ")
            if e["type"] in ("model_type", "model_attributes_type", "dict_type"):  # not the class name
                text = "input should be " + ("an object {...}" if paths == "json" else "a table")
            text = text[0].lower() + text[1:]
            if (w, text) in seen:
                continue
            seen.add((w, text))
            got = "" if e["type"] == "missing" else f", got {_short.repr(e['input'])}"
            msgs.append(f"{w}: {text}{got}")
        if len(msgs) > _MAX_ERRORS:  # a file of a million bad numbers: the first few, and a count
            msgs = msgs[:_MAX_ERRORS] + [f"… and {len(msgs) - _MAX_ERRORS} more"]
        raise ConfigError("; ".join(msgs)) from None


def json_schema(model: type[Table], table: str, title: str | None = None) -> str:
    """The JSON Schema (draft 2020-12, as pydantic emits it) of ``[table]`` (or of a whole file,
    named by ``title``), pretty-printed."""
    s = model.model_json_schema()
    s["title"] = title or f"[{table}]"
    return json.dumps(s, indent=2, ensure_ascii=False, sort_keys=True)
