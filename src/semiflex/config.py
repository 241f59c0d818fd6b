"""TOML configuration files, validated into frozen objects.

Example (all lengths μm, forces pN)::

    seed = 1
    [box]
    W = 12.0                    # or Lx = .., Ly = ..
    [[species]]
    name = "actin"
    mu = 1.0                    # stretching modulus μ, pN
    l_b = 0.012                 # or kappa (pN·μm²) or Lp (μm)
    lengths = { kind = "mono", L = 2.0 }
    orientation = { kind = "isotropic" }
    density = { L_over_lambda = 10.0 }   # or count / number_density / L_over_lc
    [crosslinks]
    mode = "pin"                # or "spring" (needs k, pN/μm)
    min_spacing = 0.003
    forbidden = [["mt", "mt"]]
    [discretization]            # all optional; defaults: docs/results_mesh.md
    max_segment_lb = 1.0        # elements ≤ 1.0 × ℓ_b (smallest species ℓ_b); 0 = off
    max_elements_lb = 12        # … but that rule gives a crosslink span at most 12 elements
    interior_nodes = 0          # at least this many interior nodes per span
    max_segment = 0.1           # μm, elements ≤ this (required for springs)

Unknown keys are errors (a typo must not be silently ignored).
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from semiflex.box import Box
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec
from semiflex.errors import ConfigError, InputError
from semiflex.species import Species

_TOP = {"seed", "box", "species", "crosslinks", "discretization", "shear", "creep", "rheology", "name", "description"}


def _table(d, name, allowed):
    if not isinstance(d, dict):
        raise ConfigError(f"[{name}] must be a table, got {type(d).__name__}")
    unknown = set(d) - set(allowed)
    if unknown:
        raise ConfigError(f"[{name}]: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    return d


def spec_from_dict(doc: dict) -> NetworkSpec:
    """Validate a parsed configuration into a :class:`NetworkSpec`."""
    try:
        _table(doc, "top level", _TOP)
        box_d = _table(doc.get("box", None) or {}, "box", {"W", "Lx", "Ly"})
        if "W" in box_d:
            if "Lx" in box_d or "Ly" in box_d:
                raise ConfigError("[box]: give either W or Lx and Ly")
            box = Box(box_d["W"], box_d["W"])
        elif "Lx" in box_d and "Ly" in box_d:
            box = Box(box_d["Lx"], box_d["Ly"])
        else:
            raise ConfigError("[box]: give W (square) or Lx and Ly, in μm")
        sp_list = doc.get("species")
        if not isinstance(sp_list, list) or not sp_list:
            raise ConfigError("give at least one [[species]] table")
        species, dens = [], []
        for i, s in enumerate(sp_list):
            s = dict(_table(s, f"species[{i}]", {"name", "mu", "kappa", "l_b", "Lp", "lengths",
                                                 "orientation", "density"}))
            if "density" not in s:
                raise ConfigError(f"species[{i}]: needs a density table (count, number_density, "
                                  f"L_over_lc or L_over_lambda)")
            d = _table(s.pop("density"), f"species[{i}].density",
                       {"count", "number_density", "length_density", "L_over_lc", "L_over_lambda", "z"})
            try:
                species.append(Species.from_dict(s))
                dens.append(Density(**d))
            except InputError as exc:
                raise ConfigError(f"species[{i}]: {exc}") from None
        xl = _table(doc.get("crosslinks", {}), "crosslinks", {"mode", "k", "min_spacing", "forbidden"})
        crosslinks = CrosslinkSpec(**{k: (tuple(tuple(p) for p in v) if k == "forbidden" else v)
                                      for k, v in xl.items()})
        crosslinks.allowed_matrix(tuple(species))  # unknown names fail here, before anything runs
        disc = _table(doc.get("discretization", {}), "discretization",
                      {"max_segment", "interior_nodes", "max_segment_lb", "max_elements_lb"})
        check_table_types(NetworkSpec, disc, "[discretization]")
        check_table_types(CrosslinkSpec, {k: v for k, v in xl.items() if k != "forbidden"}, "[crosslinks]")
        shear_table(doc)  # so `generate` refuses the [shear] tables that `shear` refuses
        seed = doc.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
        return NetworkSpec(box=box, species=tuple(species), densities=tuple(dens), crosslinks=crosslinks,
                           **{k: disc[k] for k in ("interior_nodes", "max_segment_lb", "max_elements_lb")
                              if k in disc},
                           max_segment=disc.get("max_segment"),
                           seed=seed)
    except ConfigError:
        raise
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    except TypeError as exc:
        raise ConfigError(f"invalid configuration: {exc}") from None


SHEAR_KEYS = ("method", "strain")


SHEAR_METHODS = ("linear", "newton", "lbfgsb")  # of semiflex.protocols.measure.measure_shear


def shear_table(doc: dict) -> dict:
    """The ``[shear]`` table of a configuration, validated ({} if absent): at most
    ``method`` (one of :data:`SHEAR_METHODS`) and ``strain``
    (a non-zero number in the stated range ``limits.LIMITS["strain"]``). The one check of this
    table, used by :func:`spec_from_dict` (hence ``semiflex generate``) and ``semiflex shear``."""
    d = _table(doc.get("shear", {}), "shear", SHEAR_KEYS)
    if "method" in d and (not isinstance(d["method"], str) or d["method"] not in SHEAR_METHODS):
        raise ConfigError(f"[shear] method must be one of {SHEAR_METHODS}, got {d['method']!r}")
    if "strain" in d:
        g = d["strain"]
        from semiflex.limits import LIMITS

        lim = LIMITS["strain"]
        if isinstance(g, bool) or not isinstance(g, (int, float)) or g == 0 or not lim.contains(g):
            raise ConfigError(f"[shear] strain must be a number in {lim.interval()} other than 0, got {g!r}")
    return dict(d)


def read_toml(path: str | Path, what: str = "config") -> dict:
    """Parse a TOML file (untrusted: only tomllib, errors as ConfigError naming the file)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a UTF-8 text (TOML) file (byte {exc.start}: {exc.reason})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays/tables recursively
        raise ConfigError(f"{p}: malformed TOML: arrays or inline tables nested too deeply "
                          f"(more than Python's recursion limit, {sys.getrecursionlimit()})") from None


def load_config(path: str | Path) -> tuple[NetworkSpec, dict]:
    """Read a TOML file; returns the network spec and the raw document (for [shear] etc.)."""
    p = Path(path)
    doc = read_toml(p, "config")
    try:
        return spec_from_dict(doc), doc
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


def check_table_types(cls, d: dict, where: str) -> None:
    """Check the values of a TOML table against the field types of the dataclass ``cls``
    they will construct (float, int, str, bool, X | None, tuple[...]) — so a string where a
    number belongs is a ConfigError naming the key, not a TypeError deep inside."""
    import typing

    hints = typing.get_type_hints(cls)
    for k, v in d.items():
        t = hints.get(k)
        if t is None:
            continue
        args = typing.get_args(t)
        if type(None) in args:
            if v is None:
                continue
            t = next(a for a in args if a is not type(None))
        origin = typing.get_origin(t)
        if origin is tuple:
            inner = typing.get_args(t)[0] if typing.get_args(t) else None
            if not isinstance(v, (list, tuple)) or (inner is not None and not all(_is(x, inner) for x in v)):
                raise ConfigError(f"{where} {k} must be a list of {getattr(inner, '__name__', 'values')}s, got {v!r}")
        elif t in _KIND and not _is(v, t):
            raise ConfigError(f"{where} {k} must be {_KIND[t]}, got {v!r}")


_KIND = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}


def _is(v, t) -> bool:
    if t is float:
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    if t is int:
        return isinstance(v, int) and not isinstance(v, bool)
    return isinstance(v, t)
