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

A 3D network of straight rods: ``[box]`` with ``Lz`` (or ``dim = 3`` and ``W`` for a cube)
and a ``[rods]`` table (densities are then per μm³; ``L_over_lc`` uses the rod-contact
formula (3D.5), ``L_over_lambda`` is planar only)::

    dim = 3
    [box]
    W = 4.0
    [rods]
    capture = 0.04              # μm: rods whose axes pass within r_c are crosslinked
    S = 0.0                     # 3D nematic order ⟨P2⟩ (Watson), director = [0, 0, 1]

A diluted lattice instead of a random network (no [box], [crosslinks], [discretization])::

    [lattice]
    kind = "fcc"                # or "sc" (simple cubic), "triangular" (2D)
    n = 6                       # cells per side (fcc) or sites per row (triangular)
    a = 1.0                     # lattice constant, μm
    p = 0.8                     # bond occupation probability
    [[species]]
    name = "fibre"
    mu = 1.0
    l_b = 0.01

Unknown keys are errors (a typo must not be silently ignored).
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from semiflex.box import Box
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, RodContacts
from semiflex.errors import ConfigError, InputError
from semiflex.solve import SHEAR_METHODS
from semiflex.species import Species

_TOP = {"seed", "dim", "box", "rods", "lattice", "species", "crosslinks", "discretization", "shear", "creep",
        "rheology", "name", "description"}


def _table(d, name, allowed):
    if not isinstance(d, dict):
        raise ConfigError(f"[{name}] must be a table, got {type(d).__name__}")
    unknown = set(d) - set(allowed)
    if unknown:
        raise ConfigError(f"[{name}]: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    return d


def spec_from_dict(doc: dict) -> NetworkSpec:
    """Validate a parsed configuration into a :class:`NetworkSpec` (planar or 3D rods), or a
    :class:`~semiflex.generate.lattice.LatticeSpec` when it has a [lattice] table."""
    try:
        _table(doc, "top level", _TOP)
        if "lattice" in doc:
            return lattice_spec_from_dict(doc)
        box = _box(doc)
        rods = None
        if box.dim == 3:
            if "rods" not in doc:
                raise ConfigError("a 3D box needs a [rods] table: capture = r_c (μm; rods whose axes pass "
                                  "within r_c are crosslinked), optional S (⟨P2⟩) and director = [x, y, z]")
            rods_d = _table(doc["rods"], "rods", {"capture", "S", "director"})
            if "capture" not in rods_d:
                raise ConfigError("[rods]: needs capture = r_c, the distance (μm) within which two rods' axes "
                                  "are crosslinked")
            rods = RodContacts(**rods_d)
        elif "rods" in doc:
            raise ConfigError("[rods] is for 3D networks (dim = 3, or [box] with Lz); this box is planar")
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
        return NetworkSpec(box=box, species=tuple(species), densities=tuple(dens), crosslinks=crosslinks,
                           **{k: disc[k] for k in ("interior_nodes", "max_segment_lb", "max_elements_lb")
                              if k in disc},
                           max_segment=disc.get("max_segment"),
                           seed=_seed(doc), rods=rods)
    except ConfigError:
        raise
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    except TypeError as exc:
        raise ConfigError(f"invalid configuration: {exc}") from None


def _seed(doc: dict) -> int:
    seed = doc.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return seed


def _box(doc: dict) -> Box:
    """The [box] of a configuration: W (a square, or a cube when ``dim = 3``), or Lx, Ly (and Lz,
    which makes it 3D), μm."""
    dim = doc.get("dim", None)
    if dim is not None and (isinstance(dim, bool) or dim not in (2, 3)):
        raise ConfigError(f"dim must be 2 or 3, got {dim!r}")
    box_d = _table(doc.get("box", None) or {}, "box", {"W", "Lx", "Ly", "Lz"})
    if "W" in box_d:
        if set(box_d) != {"W"}:
            raise ConfigError("[box]: give either W or Lx, Ly (and Lz in 3D)")
        return Box(box_d["W"], box_d["W"], box_d["W"] if dim == 3 else None)
    if "Lx" in box_d and "Ly" in box_d:
        if dim == 3 and "Lz" not in box_d:
            raise ConfigError("[box]: dim = 3 needs Lz (or give W for a cube)")
        if dim == 2 and "Lz" in box_d:
            raise ConfigError("[box]: Lz makes the box 3D, but dim = 2")
        return Box(box_d["Lx"], box_d["Ly"], box_d.get("Lz"))
    raise ConfigError("[box]: give W (square; a cube with dim = 3) or Lx and Ly (and Lz in 3D), in μm")


def lattice_spec_from_dict(doc: dict):
    """The [lattice] configuration (a diluted triangular or FCC lattice of straight filaments):
    a :class:`~semiflex.generate.lattice.LatticeSpec`."""
    from semiflex.generate.lattice import LatticeSpec

    for k in ("box", "rods", "crosslinks", "discretization", "dim"):
        if k in doc:
            raise ConfigError(f"[lattice] sets the box, the crosslinks (a pin at every occupied site) and the mesh "
                              f"(one element per bond); remove {k!r}")
    lat = _table(doc["lattice"], "lattice", {"kind", "n", "a", "p", "phantom", "rows"})
    sp_list = doc.get("species")
    if not isinstance(sp_list, list) or len(sp_list) != 1:
        raise ConfigError("a [lattice] needs exactly one [[species]] table (name, mu and one of kappa, l_b, Lp)")
    s = dict(_table(sp_list[0], "species[0]", {"name", "mu", "kappa", "l_b", "Lp"}))
    try:
        a = lat.get("a", 1.0)
        s["lengths"] = {"kind": "mono", "L": a}  # the bond length: lattice filaments are lines of bonds
        species = Species.from_dict(s)
        shear_table(doc)
        return LatticeSpec(kind=lat.get("kind"), n=lat.get("n"), a=a, p=lat.get("p", 1.0),
                           species=species, phantom=lat.get("phantom", False), rows=lat.get("rows"),
                           seed=_seed(doc))
    except InputError as exc:
        raise ConfigError(f"[lattice]: {exc}") from None


SHEAR_KEYS = ("method", "strain")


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
    """Read a TOML file; returns the network spec (a NetworkSpec, or a LatticeSpec for a
    [lattice] file) and the raw document (for [shear] etc.)."""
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
