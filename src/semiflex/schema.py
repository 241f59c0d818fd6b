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
from typing import Annotated, Any, Mapping, TypeVar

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

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60


class Table(BaseModel):
    """Base of every input table: strict types, unknown keys refused, immutable."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


def _is_branch(k) -> bool:
    """A union branch's name in an error location (e.g. 'OmegaRange', 'list[...]'), not a key."""
    return isinstance(k, str) and (k[:1].isupper() or "[" in k)


def _where(table: str, loc: tuple) -> str:
    keys = [str(k) for k in loc if not isinstance(k, int) and not _is_branch(k)]
    idx = [k for k in loc if isinstance(k, int)]
    head = f"[{table}{'.' + '.'.join(keys[:-1]) if len(keys) > 1 else ''}]"
    name = keys[-1] if keys else ""
    if idx:
        name += f"[{idx[-1]}]"
    return f"{head} {name}".rstrip()


#: errors that only say the input has another container type than one branch of a union
_TYPE_ONLY = {"model_type": "a table", "list_type": "a list", "dict_type": "a table",
              "model_attributes_type": "a table"}


def _union_errors(errors: list) -> list:
    """Of the errors of a union-typed key, those of the branch the input was meant for (the
    branches whose container type matched); if none matched, one error naming the branches."""
    out, groups = [], {}
    for e in errors:
        if any(_is_branch(k) for k in e["loc"]):
            stem = tuple(k for k in e["loc"][:next(i for i, k in enumerate(e["loc"]) if _is_branch(k))])
            groups.setdefault(stem, []).append(e)
        else:
            out.append(e)
    for stem, g in groups.items():
        real = [e for e in g if not (e["type"] in _TYPE_ONLY and _is_branch(e["loc"][-1]))]
        if real:
            out.extend(real)
        else:
            kinds = " or ".join(dict.fromkeys(_TYPE_ONLY.get(e["type"], e["type"]) for e in g))
            out.append({"loc": stem, "type": "union", "msg": f"Must be {kinds}", "input": g[0]["input"]})
    return out


def parse(model: type[T], data: Any, table: str) -> T:
    """``model`` validated from ``data`` (the contents of the TOML table ``[table]``); a
    ConfigError naming every offending key, what it must be and what it was."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{table}] must be a table, got {type(data).__name__}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        errors = _union_errors(exc.errors())
        unknown = [e for e in errors if e["type"] == "extra_forbidden"]
        msgs = []
        if unknown:
            sub = {tuple(str(k) for k in e["loc"][:-1] if not _is_branch(k)) for e in unknown}
            for path in sorted(sub):
                names = sorted(str(e["loc"][-1]) for e in unknown
                               if tuple(str(k) for k in e["loc"][:-1] if not _is_branch(k)) == path)
                m = model
                for k in path:  # the allowed keys of the (sub-)table
                    ann = m.model_fields[k].annotation
                    m = next((a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type)
                              and issubclass(a, BaseModel)), ann)
                where = f"[{'.'.join((table,) + path)}]"
                msgs.append(f"{where}: unknown key(s) {_short.repr(names)}; allowed: {sorted(m.model_fields)}")
        seen = set()
        for e in errors:
            if e["type"] == "extra_forbidden":
                continue
            w = _where(table, e["loc"])
            text = e["msg"].removeprefix("Value error, ")
            text = text[0].lower() + text[1:]
            if (w, text) in seen:
                continue
            seen.add((w, text))
            got = "" if e["type"] == "missing" else f", got {_short.repr(e['input'])}"
            msgs.append(f"{w}: {text}{got}")
        raise ConfigError("; ".join(msgs)) from None


def json_schema(model: type[Table], table: str) -> str:
    """The JSON Schema (draft 2020-12, as pydantic emits it) of ``[table]``, pretty-printed."""
    s = model.model_json_schema()
    s["title"] = f"[{table}]"
    return json.dumps(s, indent=2, ensure_ascii=False, sort_keys=True)
