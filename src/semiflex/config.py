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
    min_elements_lb = 4         # … and at least 4 (none shorter than ℓ_b/8 or min_spacing)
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
from typing import Annotated, Any, Literal, Optional

from semiflex.box import Box
from semiflex.errors import ConfigError, InputError
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, RodContacts
from semiflex.generate.lattice import LATTICE_KINDS
from semiflex.schema import Finite, Meta, Table, describe, dump, fields, parse
from semiflex.tables import (Count, CrosslinksTable, DiscretizationTable, IsotropicOrientation, Lengths,
                             Orientation, Ranged, Stiffness)
from semiflex.solve import SHEAR_METHODS
from semiflex.species import Species

# ----------------------------------------------------------------------------- the schema
# Types, keys and signs here and in semiflex.tables (the tables a filament JSON shares); the
# physical ranges and the rules that join keys in the constructors the tables feed, once.

_SEED = Annotated[int, Meta(ge=0, le=2**63 - 1)]


class BoxTable(Table):
    """``[box]``: a square (a cube with ``dim = 3``) of side W, or Lx, Ly (and Lz: a 3D box), μm."""

    W: describe(Optional[Ranged], "side of a square box (a cube with dim = 3), μm") = None
    Lx: describe(Optional[Ranged], "box width, μm") = None
    Ly: describe(Optional[Ranged], "box height (the sheared direction's normal), μm") = None
    Lz: describe(Optional[Ranged], "box depth, μm; makes the box 3D") = None


class DensityTable(Table):
    """How many filaments of a species: exactly one of the five measures (and z for λ)."""

    count: describe(Optional[Count], "number of filaments") = None
    number_density: describe(Optional[Ranged], "filaments per μm² (per μm³ in 3D)") = None
    length_density: describe(Optional[Ranged], "filament length per area, μm/μm² (per volume in 3D)") = None
    L_over_lc: describe(Optional[Ranged], "⟨L⟩/ℓ_c, the mean length over the mean crosslink distance") = None
    L_over_lambda: describe(Optional[Ranged], "⟨L⟩/λ with λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1); planar only") = None
    z: describe(Optional[Ranged], "the exponent of λ (4.1), default 1/3") = None


class SpeciesTable(Stiffness, kw_only=True):
    """``[[species]]`` of a random network: stiffness, lengths, orientations and density."""

    lengths: Lengths
    density: DensityTable
    orientation: Orientation = IsotropicOrientation()


class LatticeSpeciesTable(Stiffness):
    """The one ``[[species]]`` of a lattice: its stiffness (the lattice sets lengths and places)."""


class RodsTable(Table):
    """``[rods]``: the contact rule and the order of a 3D network of straight rods."""

    capture: describe(Ranged, "μm: rods whose axes pass within r_c are crosslinked")
    S: describe(Optional[Ranged], "3D nematic order ⟨P2⟩ (Watson), −0.45 … 0.95") = None
    director: describe(Optional[Annotated[list[Finite], Meta(min_length=3, max_length=3)]],
                       "[x, y, z], default [0, 0, 1]") = None


class LatticeTable(Table):
    """``[lattice]``: a diluted lattice of straight filaments."""

    kind: describe(Literal[LATTICE_KINDS], "triangular (2D), fcc or sc (3D)")
    n: describe(Annotated[int, Meta(ge=1)], "sites per row (triangular) or cells per side")
    a: describe(Optional[Ranged], "lattice constant, μm (default 1)") = None
    p: describe(Optional[Ranged], "bond occupation probability (default 1)") = None
    phantom: describe(Optional[bool], "binary crosslinks: a line passes some sites unpaired") = None
    rows: describe(Optional[Annotated[int, Meta(ge=1)]], "rows of the triangular lattice (default n)") = None


class ShearTable(Table):
    """``[shear]``: the defaults of ``semiflex shear`` for this network."""

    method: describe(Optional[Literal[SHEAR_METHODS]], "linear (exact linear response), newton or lbfgsb") = None
    strain: describe(Optional[Finite], "γ of the energy methods; non-zero, range 'strain' of section 5") = None

    def __post_init__(self):
        from semiflex.limits import LIMITS

        lim = LIMITS["strain"]
        g = self.strain
        if g is not None and (g == 0 or not lim.contains(g)):
            raise ValueError(f"strain: must be a number in {lim.interval()} other than 0")


class _File(Table):
    seed: describe(_SEED, "seed of the placement (and of a labile run's kinetics)") = 0
    shear: ShearTable = ShearTable()
    creep: describe(Optional[dict[str, Any]], "[creep]: its own schema below") = None
    rheology: describe(Optional[dict[str, Any]], "[rheology]: its own schema below") = None
    name: Optional[str] = None
    description: Optional[str] = None


class NetworkFile(_File, kw_only=True):
    """A network TOML of a random network of filaments (planar) or rods (3D)."""

    species: Annotated[list[SpeciesTable], Meta(min_length=1)]
    dim: describe(Optional[Literal[2, 3]], "3 with [box] W: a cube") = None
    box: Optional[BoxTable] = None
    rods: Optional[RodsTable] = None
    crosslinks: CrosslinksTable = CrosslinksTable()
    discretization: DiscretizationTable = DiscretizationTable()


class LatticeFile(_File, kw_only=True):
    """A network TOML of a diluted lattice."""

    lattice: LatticeTable
    species: Annotated[list[LatticeSpeciesTable], Meta(min_length=1, max_length=1)]


def spec_from_dict(doc: dict) -> NetworkSpec:
    """Validate a parsed configuration into a :class:`NetworkSpec` (planar or 3D rods), or a
    :class:`~semiflex.generate.lattice.LatticeSpec` when it has a [lattice] table: the schema
    (:class:`NetworkFile`, :class:`LatticeFile`: types, keys, signs), then the constructors
    (ranges, rules that join keys)."""
    if not isinstance(doc, dict):
        raise ConfigError(f"a configuration is a table of keys, got {type(doc).__name__}")
    if "lattice" in doc:
        return lattice_spec_from_dict(doc)
    t = parse(NetworkFile, doc, "")
    try:
        box = _box(t)
        if box.dim == 3 and t.rods is None:
            raise ConfigError("a 3D box needs a [rods] table: capture = r_c (μm; rods whose axes pass "
                              "within r_c are crosslinked), optional S (⟨P2⟩) and director = [x, y, z]")
        if box.dim == 2 and t.rods is not None:
            raise ConfigError("[rods] is for 3D networks (dim = 3, or [box] with Lz); this box is planar")
        rods = None
        if t.rods is not None:
            rd = dump(t.rods, exclude_none=True)
            rods = RodContacts(**{k: (tuple(v) if k == "director" else v) for k, v in rd.items()})
        species, dens = [], []
        for i, s in enumerate(t.species):
            try:
                species.append(Species.from_dict(dump(s, exclude_none=True, exclude={"density"})))
                dens.append(Density(**dump(s.density, exclude_none=True)))
            except InputError as exc:
                raise ConfigError(f"species[{i}]: {exc}") from None
        xl = dump(t.crosslinks, exclude_none=True)
        if "forbidden" in xl:
            xl["forbidden"] = tuple(tuple(p) for p in xl["forbidden"])
        crosslinks = CrosslinkSpec(**xl)
        crosslinks.allowed_matrix(tuple(species))  # unknown names fail here, before anything runs
        disc = dump(t.discretization, exclude_none=True)
        return NetworkSpec(box=box, species=tuple(species), densities=tuple(dens), crosslinks=crosslinks,
                           **disc, seed=t.seed, rods=rods)
    except InputError as exc:
        raise ConfigError(str(exc)) from None


def _box(t: NetworkFile) -> Box:
    """The [box] of a configuration: W (a square, or a cube when ``dim = 3``), or Lx, Ly (and Lz,
    which makes it 3D), μm."""
    b = dump(t.box, exclude_none=True) if t.box is not None else {}
    if "W" in b:
        if set(b) != {"W"}:
            raise ConfigError("[box]: give either W or Lx, Ly (and Lz in 3D)")
        return Box(b["W"], b["W"], b["W"] if t.dim == 3 else None)
    if "Lx" in b and "Ly" in b:
        if t.dim == 3 and "Lz" not in b:
            raise ConfigError("[box]: dim = 3 needs Lz (or give W for a cube)")
        if t.dim == 2 and "Lz" in b:
            raise ConfigError("[box]: Lz makes the box 3D, but dim = 2")
        return Box(b["Lx"], b["Ly"], b.get("Lz"))
    raise ConfigError("[box]: give W (square; a cube with dim = 3) or Lx and Ly (and Lz in 3D), in μm")


def lattice_spec_from_dict(doc: dict):
    """The [lattice] configuration (a diluted triangular or FCC lattice of straight filaments):
    a :class:`~semiflex.generate.lattice.LatticeSpec`."""
    from semiflex.generate.lattice import LatticeSpec

    for k in ("box", "rods", "crosslinks", "discretization", "dim"):
        if k in doc:
            raise ConfigError(f"[lattice] sets the box, the crosslinks (a pin at every occupied site) and the mesh "
                              f"(one element per bond); remove {k!r}")
    sp = doc.get("species")
    if not isinstance(sp, list) or len(sp) != 1:
        raise ConfigError("a [lattice] needs exactly one [[species]] table (name, mu and one of kappa, l_b, Lp)")
    t = parse(LatticeFile, doc, "")
    lat = dump(t.lattice, exclude_none=True)
    s = dump(t.species[0], exclude_none=True)
    try:
        a = lat.pop("a", 1.0)
        s["lengths"] = {"kind": "mono", "L": a}  # the bond length: lattice filaments are lines of bonds
        return LatticeSpec(a=a, p=lat.pop("p", 1.0), species=Species.from_dict(s), seed=t.seed, **lat)
    except InputError as exc:
        raise ConfigError(f"[lattice]: {exc}") from None


SHEAR_KEYS = fields(ShearTable)


def shear_table(doc: dict) -> dict:
    """The ``[shear]`` table of a configuration, validated ({} if absent): at most
    ``method`` (one of :data:`SHEAR_METHODS`) and ``strain`` (a non-zero number in the stated
    range ``limits.LIMITS["strain"]``); :class:`ShearTable`, which :func:`spec_from_dict` (hence
    ``semiflex generate``) checks too."""
    return dump(parse(ShearTable, doc.get("shear", {}), "shear"), exclude_none=True)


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
