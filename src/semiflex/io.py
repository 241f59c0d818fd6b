"""User-supplied networks: a documented JSON format and a simple CSV of vertices.

JSON (format ``"semiflex-filaments"``, version 1; full description in docs/formats.md)::

    {"format": "semiflex-filaments", "version": 1,
     "box": {"Lx": 3.0, "Ly": 3.0},
     "species": [{"name": "actin", "mu": 1.0, "kappa": 1.44e-4}],
     "filaments": [{"species": "actin", "points": [[0.2, 0.5], [3.8, 0.5]]}, ...],
     "crosslinks": {"mode": "pin", "min_spacing": 0.0, "forbidden": [],
                    "explicit": [{"a": 0, "s_a": 0.3, "b": 3, "s_b": 0.3, "shift": [0, 0]}]},
     "discretization": {"max_segment": null, "interior_nodes": 0, "max_segment_lb": 1.0,
                        "max_elements_lb": 12, "min_elements_lb": 4}}

Points are in μm, unwrapped: the first point of a filament lies in the box
[0, Lx) × [0, Ly), later points may leave it (filaments are periodic). Without
``crosslinks.explicit`` the crosslinks are found by the periodic crossing search; with it,
exactly those crosslinks are used: filament ``a`` at arc length ``s_a`` (μm from its first
point) joined to filament ``b`` at ``s_b``, with x_a(s_a) = x_b(s_b) + shift·(Lx, Ly).

Every input is treated as untrusted: any problem raises one :class:`InputError` whose
message names the field path, e.g. ``filaments[3].points: need at least 2 points``.
Only ``json.loads`` is used to parse (:func:`semiflex.jsonio.loads_strict`: NaN/Infinity and duplicate
keys are rejected).

CSV: header ``filament,species,x,y`` and one row per vertex, the rows of one filament
consecutive and in polyline order (see :func:`read_filaments_csv`).
"""

from __future__ import annotations

import csv
import dataclasses
import io as _stdio
import math
import os
import re
import reprlib
from dataclasses import dataclass

import numpy as np

from typing import Annotated, Literal, Optional


from semiflex.box import Box
from semiflex.generate import (DEFAULT_INTERIOR_NODES, DEFAULT_MAX_ELEMENTS_LB, DEFAULT_MAX_SEGMENT_LB,
                               DEFAULT_MIN_ELEMENTS_LB,
                            CrosslinkSpec, check_discretization, network_from_filaments)
from semiflex.generate.crossings import MAX_CROSSINGS, Crossings, crossing_estimate
from semiflex.filaments import FilamentSet
from semiflex.errors import ConfigError, InputError, NotRigidError
from semiflex.network import COINCIDENCE_TOL, Network
from semiflex.species import Species
from semiflex.atomic import atomic_write_text
from semiflex.jsonio import loads_strict, pretty
from semiflex.schema import Finite, Meta, Table, describe, dump, parse
from semiflex.tables import Count, CrosslinksTable, DiscretizationTable, Lengths, Orientation, Stiffness

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "COINCIDENCE_TOL", "ImportedNetwork",
           "read_filaments_json", "build_from_json", "network_to_json", "dumps_filaments_json",
           "read_filaments_csv", "write_filaments_csv"]

FORMAT_NAME = "semiflex-filaments"
FORMAT_VERSION = 1
# COINCIDENCE_TOL (semiflex.network, 1e-6 μm): explicit crosslink points must coincide to this
_ARC_RTOL = 1e-12  # explicit arcs may exceed the filament length by this relative amount
_MAX_SHIFT = 1 << 40
_MAX_BOX = 1e9  # μm
_MAX_EXTENT = 1000.0  # points must lie within this many box lengths of the box
_MAX_SEGMENTS = 100_000_000  # refuse discretisations that would need more segments
# JSON/CSV files larger than this are refused before they are read: parsing takes ~7× the
# file size in memory (measured: a 44 MB JSON of 1e6 points peaked at 310 MB), so ≤ ~2 GB
_MAX_FILE_BYTES = 256 * 1024 * 1024
_MAX_MESSAGE = 1000  # characters of one error message (user strings in it are cut shorter)
_SHOW = reprlib.Repr()  # (keyword arguments to Repr() need Python ≥ 3.12)
_SHOW.maxstring, _SHOW.maxother, _SHOW.maxlong = 60, 60, 40
_SHOW.maxlist, _SHOW.maxtuple, _SHOW.maxdict, _SHOW.maxlevel = 6, 6, 4, 2
# numbers in CSV are plain ASCII decimals: float()/int() also accept "3_8", "١٢", "nan", "inf"
_CSV_FLOAT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d{1,4})?", re.ASCII)
_CSV_INT = re.compile(r"[+-]?\d{1,18}", re.ASCII)
_CSV_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)

_UNSET = object()


# ============================================================================ dataclass
@dataclass(frozen=True, eq=False)
class ImportedNetwork:
    """A validated user network description, ready to build.

    box : periodic box; species : tuple of Species (``filaments.species`` indexes it);
    filaments : the polylines; crosslinks : rule/mode/stiffness; explicit : the explicit
    crosslink list (filament indices into ``filaments``) or None for the crossing search;
    max_segment, interior_nodes, max_segment_lb, max_elements_lb, min_elements_lb : discretisation
    settings (those of :class:`semiflex.generate.NetworkSpec`, same defaults; a file's
    "discretization" that records max_elements_lb but not min_elements_lb was written before
    that key and means 1).
    """

    box: Box
    species: tuple[Species, ...]
    filaments: FilamentSet
    crosslinks: CrosslinkSpec
    explicit: Crossings | None
    max_segment: float | None
    interior_nodes: int
    max_segment_lb: float = DEFAULT_MAX_SEGMENT_LB
    max_elements_lb: int = DEFAULT_MAX_ELEMENTS_LB
    min_elements_lb: int = DEFAULT_MIN_ELEMENTS_LB

    def build(self):
        """(Network, BuildReport) via :func:`semiflex.generate.network_from_filaments`.

        The discretisation settings are recorded in ``net.meta["discretization"]`` so
        that :func:`network_to_json` can re-export the network without being told them.
        """
        net, report = network_from_filaments(
            self.filaments, self.species, crosslinks=self.crosslinks, explicit=self.explicit,
            max_segment=self.max_segment, interior_nodes=self.interior_nodes,
            max_segment_lb=self.max_segment_lb, max_elements_lb=self.max_elements_lb,
            min_elements_lb=self.min_elements_lb)
        meta = dict(net.meta)
        meta.setdefault("discretization", {"max_segment": self.max_segment,
                                           "interior_nodes": int(self.interior_nodes),
                                           "max_segment_lb": float(self.max_segment_lb),
                                           "max_elements_lb": int(self.max_elements_lb),
                                           "min_elements_lb": int(self.min_elements_lb)})
        return dataclasses.replace(net, meta=meta), report


# ============================================================================ validation helpers
class _Ctx:
    """Error context: the source name (file) prefixed to every message."""

    def __init__(self, src: str | None):
        self.src = src

    def fail(self, path: str | None, msg: str):
        if len(msg) > _MAX_MESSAGE:  # a last guard; user strings are cut where they are echoed
            msg = msg[:_MAX_MESSAGE] + f"… ({len(msg)} characters)"
        parts = [p for p in (self.src, path) if p]
        raise InputError(": ".join(parts + [msg]))


def _show(v) -> str:
    """repr of a user-supplied value, cut to a few dozen characters (a 100 MB key must not be
    echoed into a message)."""
    return _SHOW.repr(v)


def _tname(v) -> str:
    if v is None:
        return "null"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "an object"}.get(type(v), type(v).__name__)


def _check_polylines(ctx: _Ctx, a: np.ndarray, ptr: np.ndarray, box: Box, path) -> None:
    """All polylines at once: a (V, D) float, ptr (N+1,) CSR offsets, each ≥ 2 points. Points
    finite, within _MAX_EXTENT box lengths, the first of each in the box, no point repeating
    the previous one. ``path(i)`` names filament i's points in messages. O(V)."""
    def first(mask):
        k = int(np.flatnonzero(mask)[0])
        i = int(np.searchsorted(ptr, k, side="right") - 1)
        return i, k - int(ptr[i])

    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        i, k = first(bad)
        ctx.fail(f"{path(i)}[{k}]", "coordinates must be finite numbers")
    far = np.any(np.abs(a) > _MAX_EXTENT * box.lengths, axis=1)
    if far.any():
        i, k = first(far)
        ctx.fail(f"{path(i)}[{k}]", f"lies more than {_MAX_EXTENT:g} box lengths from the box")
    p0 = a[ptr[:-1]]
    out = ~np.all((p0 >= 0.0) & (p0 < box.lengths), axis=1)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        pt = ", ".join(repr(float(v)) for v in p0[i])
        cell = " × ".join(f"[0, {float(v)!r})" for v in box.lengths)
        ctx.fail(f"{path(i)}[0]", f"first point ({pt}) must lie in the box {cell} (later points may leave it)")
    rep = np.zeros(a.shape[0], bool)
    rep[1:] = np.all(a[1:] == a[:-1], axis=1)
    rep[ptr[:-1]] = False  # the first point of a filament repeats nothing
    if rep.any():
        i, k = first(rep)
        ctx.fail(f"{path(i)}[{k}]", "repeats the previous point (zero-length edge)")


def _loads(text: str, src: str | None):
    ctx = _Ctx(src)
    return loads_strict(text, lambda msg: ctx.fail(None, msg))


def _read_text(path, what: str = "file") -> str:
    p = os.fspath(path)
    try:
        with open(p, "r", encoding="utf-8") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > _MAX_FILE_BYTES:
                raise InputError(f"{p}: {size / 2**20:.0f} MiB is larger than the {_MAX_FILE_BYTES / 2**20:.0f} "
                                 f"MiB semiflex reads (parsing needs ~7× the file size in memory)")
            text = fh.read(_MAX_FILE_BYTES + 1)  # bounded also where st_size says nothing (a pipe)
            if len(text) > _MAX_FILE_BYTES:
                raise InputError(f"{p}: larger than the {_MAX_FILE_BYTES / 2**20:.0f} MiB semiflex reads")
            return text
    except FileNotFoundError:
        raise InputError(f"{p}: no such {what}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not UTF-8 text ({exc})") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read: {exc}") from None


# ============================================================================ JSON reading
# ----------------------------------------------------------------------------- the schema
_Side = Annotated[float, Meta(gt=0, le=_MAX_BOX)]


class ImportedBox(Table):
    """``box``: the periodic reference box [0, Lx) × [0, Ly) (× [0, Lz) in 3D), μm."""

    Lx: describe(_Side, "box width, μm")
    Ly: describe(_Side, "box height, μm")
    Lz: describe(Optional[_Side], "box depth, μm; makes the description 3D") = None


class ImportedSpecies(Stiffness):
    """A species of an imported network (the ``Species.to_dict()`` layout): lengths and
    orientation are descriptive (the filaments have their own)."""

    lengths: describe(Optional[Lengths], "default: mono at the mean length of its filaments") = None
    orientation: describe(Optional[Orientation], "default isotropic; descriptive only") = None


class ImportedFilament(Table):
    """One filament: its species and its unwrapped polyline."""

    species: describe(str, "name of one of the species")
    points: describe(Annotated[list[list[Finite]], Meta(min_length=2)],
                     "[x, y] (or [x, y, z]) points, μm; the first in the box, the rest unwrapped")


class ExplicitCrosslink(Table):
    """x_a(s_a) = x_b(s_b) + shift·(Lx, Ly[, Lz]) in the filaments' unwrapped coordinates."""

    a: describe(Count, "filament index (0-based)")
    s_a: describe(Finite, "arc length along filament a, μm")
    b: describe(Count, "filament index (0-based)")
    s_b: describe(Finite, "arc length along filament b, μm")
    shift: describe(list[Annotated[int, Meta(ge=-_MAX_SHIFT, le=_MAX_SHIFT)]],
                    "periodic image shift, one integer per dimension")


class ImportedCrosslinks(CrosslinksTable):
    """``crosslinks``: the rules of the TOML table, and optionally the crosslinks themselves."""

    explicit: describe(Optional[Annotated[list[ExplicitCrosslink], Meta(min_length=1)]],
                       "used instead of the crossing search (required in 3D)") = None


class FilamentsFile(Table):
    """A ``semiflex-filaments`` JSON document (version 1)."""

    format: Literal[FORMAT_NAME]
    version: Literal[FORMAT_VERSION]
    box: ImportedBox
    species: Annotated[list[ImportedSpecies], Meta(min_length=1)]
    filaments: Annotated[list[ImportedFilament], Meta(min_length=1)]
    crosslinks: Optional[ImportedCrosslinks] = None
    discretization: Optional[DiscretizationTable] = None


def _species_raw(ctx: _Ctx, t: FilamentsFile) -> list[dict]:
    names = []
    for i, s in enumerate(t.species):
        if s.name in names:
            ctx.fail(f"species[{i}].name", f"duplicate species name {_show(s.name)}")
        names.append(s.name)
        given = [k for k in ("kappa", "l_b", "Lp") if getattr(s, k) is not None]
        if len(given) != 1:
            ctx.fail(f"species[{i}]", f"give exactly one of kappa, l_b, Lp (got {given or 'none'})")
    return [dump(s, exclude_none=True) for s in t.species]


def _make_species(ctx: _Ctx, raw: list[dict], fs: FilamentSet) -> tuple[Species, ...]:
    lengths = fs.lengths
    out = []
    for i, d in enumerate(raw):
        d = dict(d)
        if "lengths" not in d:
            mine = lengths[fs.species == i]
            if mine.size == 0:
                ctx.fail(f"species[{i}].lengths", "required when no filament is of this species")
            d["lengths"] = {"kind": "mono", "L": float(np.mean(mine))}
        try:
            sp = Species.from_dict(d)
        except (ValueError, TypeError) as exc:  # InputError is a ValueError
            ctx.fail(f"species[{i}]", str(exc))
        if sp.central:
            ctx.fail(f"species[{i}]", "kappa = 0 (central forces) is for [lattice] configurations; an imported "
                                      "network needs a bending stiffness (its mesh rule is in units of l_b)")
        out.append(sp)
    return tuple(out)


def _parse_filaments(ctx: _Ctx, filaments: list[ImportedFilament], box: Box, names: list[str]) -> FilamentSet:
    index = {n: i for i, n in enumerate(names)}
    D = box.dim
    want = "[x, y]" if D == 2 else "[x, y, z]"
    counts, sp, flat = [], [], []
    for i, f in enumerate(filaments):
        p = f"filaments[{i}]"
        if f.species not in index:
            ctx.fail(f"{p}.species", f"unknown species {_show(f.species)}; species are {_show(names)}")
        for k, q in enumerate(f.points):
            if len(q) != D:
                ctx.fail(f"{p}.points[{k}]", f"expected a point {want} of {'two' if D == 2 else 'three'} numbers, "
                                             f"got {_show(q)}")
        counts.append(len(f.points))
        sp.append(index[f.species])
        flat.extend(f.points)
    ptr = np.concatenate([[0], np.cumsum(counts)])
    a = np.array(flat, dtype=float)  # finite floats: the schema
    del flat
    _check_polylines(ctx, a, ptr, box, lambda i: f"filaments[{i}].points")
    try:
        return FilamentSet(box, ptr, a, np.array(sp, dtype=np.int64))
    except InputError as exc:
        ctx.fail("filaments", str(exc))


def _parse_crosslinks(ctx: _Ctx, t: ImportedCrosslinks | None, names: list[str], fs: FilamentSet):
    if t is None:
        return CrosslinkSpec(), None
    for i, pair in enumerate(t.forbidden or ()):
        for j, x in enumerate(pair):
            if x not in names:
                ctx.fail(f"crosslinks.forbidden[{i}][{j}]", f"unknown species {_show(x)}; species are {_show(names)}")
    try:
        spec = CrosslinkSpec(mode=t.mode or "pin", k=0.0 if t.k is None else t.k,
                             min_spacing=0.0 if t.min_spacing is None else t.min_spacing,
                             forbidden=tuple(tuple(p) for p in t.forbidden or ()))
    except InputError as exc:  # its messages already name crosslinks.<field>
        msg = str(exc)
        ctx.fail(None if msg.startswith("crosslinks.") else "crosslinks", msg)
    explicit = None
    if t.explicit is not None:
        explicit = _parse_explicit(ctx, t.explicit, fs)
    return spec, explicit


def _parse_explicit(ctx: _Ctx, links: list[ExplicitCrosslink], fs: FilamentSet) -> Crossings:
    n = fs.n_filaments
    D = fs.box.dim
    want = "[nx, ny]" if D == 2 else "[nx, ny, nz]"
    L = fs.lengths
    fa, fb, sa, sb, sh = [], [], [], [], []
    for i, x in enumerate(links):
        p = f"crosslinks.explicit[{i}]"
        for key in ("a", "b"):
            if getattr(x, key) >= n:
                ctx.fail(f"{p}.{key}", f"must be < {n} (the number of filaments), got {getattr(x, key)}")
        for key, f in (("s_a", x.a), ("s_b", x.b)):
            s = getattr(x, key)
            if s < 0 or s > L[f] * (1 + _ARC_RTOL):
                ctx.fail(f"{p}.{key}", f"arc length {s!r} μm lies outside filament {f} "
                                       f"(length {float(L[f])!r} μm)")
        if len(x.shift) != D:
            ctx.fail(f"{p}.shift", f"expected {'two' if D == 2 else 'three'} integers {want}, got {_show(x.shift)}")
        if x.a == x.b and not any(x.shift):
            ctx.fail(p, f"joins filament {x.a} to itself in the same periodic image")
        fa.append(x.a)
        fb.append(x.b)
        sa.append(x.s_a)
        sb.append(x.s_b)
        sh.append(x.shift)
    c = Crossings(np.array(fa, np.int64), np.array(fb, np.int64), np.array(sa, float),
                  np.array(sb, float), np.array(sh, np.int64).reshape(-1, D))
    gap = fs.point_at(c.fa, c.sa) - fs.point_at(c.fb, c.sb) - c.shift * fs.box.lengths
    dist = np.hypot.reduce(gap, axis=1)
    bad = ~(dist <= COINCIDENCE_TOL)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        ctx.fail(f"crosslinks.explicit[{i}]",
                 f"the two points do not coincide: |x_a(s_a) − x_b(s_b) − shift·L| = "
                 f"{dist[i]:.3g} μm > {COINCIDENCE_TOL:g} μm")
    i, j = c.duplicate_pairs(COINCIDENCE_TOL)
    if i.size:
        i, j = int(i[0]), int(j[0])
        ctx.fail(f"crosslinks.explicit[{j}]",
                 f"is the same crosslink as crosslinks.explicit[{i}] (filaments {int(c.fa[i])} and "
                 f"{int(c.fb[i])}, arcs within {COINCIDENCE_TOL:g} μm, same image shift): list each "
                 f"crosslink once (a duplicate would be a second spring)")
    return c


def _parse_discretization(ctx: _Ctx, t: DiscretizationTable | None):
    """(max_segment, interior_nodes, max_segment_lb, max_elements_lb, min_elements_lb); absent
    keys → the defaults of semiflex.generate.NetworkSpec, except min_elements_lb where the file
    records max_elements_lb (an export from before that key: 1, the mesh it was built with); the
    ranges of a TOML's [discretization]."""
    d = dump(t, exclude_none=True) if t is not None else {}
    nmin = d.get("min_elements_lb", 1 if "max_elements_lb" in d else DEFAULT_MIN_ELEMENTS_LB)
    out = (d.get("max_segment"), d.get("interior_nodes", DEFAULT_INTERIOR_NODES),
           d.get("max_segment_lb", DEFAULT_MAX_SEGMENT_LB), d.get("max_elements_lb", DEFAULT_MAX_ELEMENTS_LB), nmin)
    try:
        check_discretization(*out)
    except InputError as exc:  # its messages name discretization.<field>
        ctx.fail(None, str(exc))
    return out


def _parse_document(doc, src: str | None) -> ImportedNetwork:
    ctx = _Ctx(src)
    if not isinstance(doc, dict):
        ctx.fail("(top level)", f"expected an object {{...}}, got {_tname(doc)}")
    if doc.get("format") != FORMAT_NAME:
        ctx.fail("format", f"expected {FORMAT_NAME!r}, got {_show(doc.get('format'))}")
    if type(doc.get("version")) is not int or doc["version"] != FORMAT_VERSION:
        ctx.fail("version", f"this semiflex reads version {FORMAT_VERSION}, got {_show(doc.get('version'))}")
    try:
        t = parse(FilamentsFile, doc, "", paths="json")
    except ConfigError as exc:
        ctx.fail(None, str(exc))
    box = Box(t.box.Lx, t.box.Ly, t.box.Lz)
    raw = _species_raw(ctx, t)
    names = [s["name"] for s in raw]
    fs = _parse_filaments(ctx, t.filaments, box, names)
    species = _make_species(ctx, raw, fs)
    spec, explicit = _parse_crosslinks(ctx, t.crosslinks, names, fs)
    ms, ni, lb, nlb, nmin = _parse_discretization(ctx, t.discretization)
    if box.dim == 3 and explicit is None:
        ctx.fail("crosslinks.explicit", "required for 3D filaments: polylines in space do not cross, so "
                                        "there is no crossing search; list the crosslinks (coinciding points)")
    if explicit is None and crossing_estimate(fs) > MAX_CROSSINGS:
        total = float(np.sum(fs.lengths))
        ctx.fail("filaments", f"total length {total:.4g} μm in a {box.Lx:g} × {box.Ly:g} μm box "
                              f"(≈ {total / np.sqrt(box.area):.3g} box lengths of filament: they wind "
                              f"round the box that often) would cross about "
                              f"{crossing_estimate(fs):.3g} times, (ΣL)²/(πA); the crossing search "
                              f"finds at most {MAX_CROSSINGS:.3g}")
    if ms is not None:
        nseg = float(np.sum(np.ceil(fs.lengths / ms)))
        if nseg > _MAX_SEGMENTS:
            ctx.fail("discretization.max_segment", f"{ms!r} μm is too small: the filaments "
                                                   f"would need ~{nseg:.3g} segments")
    if spec.mode == "spring" and ms is None:
        ctx.fail("discretization.max_segment", "required for spring crosslinks "
                                               "(uniform segments, Sec. 6.2.1)")
    return ImportedNetwork(box=box, species=species, filaments=fs, crosslinks=spec,
                           explicit=explicit, max_segment=ms, interior_nodes=ni, max_segment_lb=lb,
                           max_elements_lb=nlb, min_elements_lb=nmin)


def read_filaments_json(source) -> ImportedNetwork:
    """Read and validate a user network in the ``semiflex-filaments`` JSON format.

    ``source`` : a path (str or PathLike), a JSON text (a str starting with ``{``), or an
    already parsed dict (e.g. from :func:`network_to_json`). Raises InputError naming the
    field path on any problem.
    """
    if isinstance(source, dict):
        return _parse_document(source, None)
    if isinstance(source, str) and source.lstrip().startswith("{"):
        if len(source) > _MAX_FILE_BYTES:
            raise InputError(f"JSON text: {len(source):.3g} characters is more than the "
                             f"{_MAX_FILE_BYTES / 2**20:.0f} MiB semiflex reads")
        return _parse_document(_loads(source, "JSON text"), "JSON text")
    if isinstance(source, (str, os.PathLike)):
        p = os.fspath(source)
        return _parse_document(_loads(_read_text(p), p), p)
    raise InputError(f"read_filaments_json: expected a path, JSON text or dict, got {type(source).__name__}")


def build_from_json(source):
    """(Network, BuildReport) of the network described by a ``semiflex-filaments`` JSON."""
    return read_filaments_json(source).build()


# ============================================================================ JSON writing
def _export_discretization(net: Network, max_segment, interior_nodes, max_segment_lb, max_elements_lb,
                           min_elements_lb):
    """The mesh settings used to build ``net``: the arguments, else net.meta["discretization"]
    (a record without the ℓ_b keys predates that rule: off; without min_elements_lb, its
    minimum: 1), else the defaults; in the ranges
    of :func:`semiflex.generate.check_discretization` (net.meta may come from a file)."""
    meta = net.meta if isinstance(net.meta, dict) else {}
    disc = meta.get("discretization") if isinstance(meta.get("discretization"), dict) else None
    d = disc or {}
    if max_segment is _UNSET:
        max_segment = d.get("max_segment", meta.get("max_segment"))
    if interior_nodes is _UNSET:
        interior_nodes = d.get("interior_nodes", meta.get("interior_nodes", 1))
    if max_segment_lb is _UNSET:
        max_segment_lb = DEFAULT_MAX_SEGMENT_LB if disc is None else disc.get("max_segment_lb", 0.0)
    if max_elements_lb is _UNSET:
        max_elements_lb = DEFAULT_MAX_ELEMENTS_LB if disc is None else disc.get("max_elements_lb",
                                                                               DEFAULT_MAX_ELEMENTS_LB)
    if min_elements_lb is _UNSET:
        min_elements_lb = DEFAULT_MIN_ELEMENTS_LB if disc is None else disc.get("min_elements_lb", 1)
    try:
        check_discretization(max_segment, interior_nodes, max_segment_lb, max_elements_lb, min_elements_lb)
    except InputError as exc:
        raise InputError(f"network_to_json: invalid discretisation settings: {exc}") from None
    return ((None if max_segment is None else float(max_segment)), int(interior_nodes), float(max_segment_lb),
            int(max_elements_lb), int(min_elements_lb))


def _species_export(sp: Species, lengths: np.ndarray) -> dict:
    try:
        return sp.to_dict()
    except InputError:  # UserLengths: record the mean length of its filaments instead
        L = float(np.mean(lengths)) if lengths.size else float(sp.lengths.mean())
        return {"name": sp.name, "mu": sp.mu, "kappa": sp.kappa,
                "lengths": {"kind": "mono", "L": L}, "orientation": sp.orientation.to_dict()}


def network_to_json(net: Network, path: str | os.PathLike | None = None, *,
                    max_segment=_UNSET, interior_nodes=_UNSET, all_filaments: bool = False,
                    verify: bool = True, max_segment_lb=_UNSET, max_elements_lb=_UNSET,
                    min_elements_lb=_UNSET) -> dict:
    """Export a built network as a ``semiflex-filaments`` dict (and file, if ``path``).

    The export holds the source polylines of the network's load-bearing filaments (in
    chain order, so filament i of the file is chain i) — or all source filaments with
    ``all_filaments=True`` — their species, the explicit crosslink list (one entry per
    crosslink, in the network's order, arcs on the source filaments), the crosslink mode
    and spring stiffness, and the discretisation. Rebuilding it reproduces the network
    crosslink for crosslink; re-exporting the rebuilt network gives the same dict.

    ``max_segment`` / ``interior_nodes`` : the discretisation used to build ``net``; taken
    from ``net.meta["discretization"]`` (or ``net.meta["max_segment"]``/
    ``["interior_nodes"]``) when not given, else None / 1. ``max_segment_lb`` /
    ``max_elements_lb`` / ``min_elements_lb`` (the ℓ_b rule): given, else from
    ``net.meta["discretization"]`` (a record without them predates the rule: 0, i.e. off; one
    without min_elements_lb predates the minimum: 1), else the defaults. ``verify`` rebuilds the export
    and raises InputError if it does not reproduce the network's node structure (e.g.
    wrong discretisation settings). Species with a non-serialisable length distribution
    are exported with ``{"kind": "mono", "L": <mean length of their filaments>}``.
    The file is written atomically.
    """
    if not isinstance(net, Network):
        raise InputError(f"network_to_json: expected a Network, got {type(net).__name__}")
    if net.crosslink_mode == "spring" and np.any(net.xl_r0 != 0.0):
        raise InputError("network_to_json: springs of non-zero rest length (3D rods crosslinked across their "
                         "gap) cannot be exported: the format's crosslinks join coinciding points")
    ms, ni, lb, nlb, nmin = _export_discretization(net, max_segment, interior_nodes, max_segment_lb,
                                                   max_elements_lb, min_elements_lb)
    if net.crosslink_mode == "spring" and ms is None:
        raise InputError("network_to_json: a spring network needs max_segment (pass the value "
                         "used to build it)")
    if net.n_crosslinks == 0:
        raise InputError("network_to_json: the network has no crosslinks")
    src = net.source
    if all_filaments:
        idx = np.arange(src.n_filaments)
        fmap = net.filament_source
    else:
        idx = net.filament_source
        fmap = np.arange(net.n_filaments)
    ptr = src.vertex_ptr
    verts = src.vertices
    names = [s.name for s in net.species]
    sp_idx = src.species[idx]
    filaments = [{"species": names[int(s)], "points": verts[ptr[j]:ptr[j + 1]].tolist()}
                 for j, s in zip(idx.tolist(), sp_idx.tolist())]
    lengths = src.lengths[idx]
    species = [_species_export(s, lengths[sp_idx == i]) for i, s in enumerate(net.species)]
    xf = fmap[net.xl_filaments]
    explicit = [{"a": a, "s_a": s_a, "b": b, "s_b": s_b, "shift": sh}
                for (a, b), (s_a, s_b), sh in zip(xf.tolist(), net.xl_arc.tolist(),
                                                  net.xl_shift.tolist())]
    xl: dict = {"mode": net.crosslink_mode}
    rec = net.meta.get("crosslinks") if isinstance(net.meta, dict) else None
    if net.crosslink_mode == "pin" and isinstance(rec, dict) and "min_spacing" in rec:
        # the explicit list already keeps it; the mesh's minimum per span depends on it (its floor)
        xl["min_spacing"] = float(rec["min_spacing"])
    if net.crosslink_mode == "spring":
        k = np.unique(net.xl_k)
        if k.size != 1:
            raise InputError("network_to_json: springs of different stiffness cannot be "
                             "exported (the format has one crosslinks.k)")
        xl["k"] = float(k[0])
    xl["explicit"] = explicit
    doc = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "box": net.box.to_dict(),
           "species": species, "filaments": filaments, "crosslinks": xl,
           "discretization": {"max_segment": ms, "interior_nodes": ni, "max_segment_lb": lb,
                              "max_elements_lb": nlb, "min_elements_lb": nmin}}
    if verify:
        _verify_export(net, doc)
    if path is not None:
        atomic_write_text(path, dumps_filaments_json(doc))
    return doc


def _verify_export(net: Network, doc: dict) -> None:
    try:
        net2, _ = read_filaments_json(doc).build()
    except (InputError, NotRigidError) as exc:
        raise InputError(f"network_to_json: the export does not rebuild the network: {exc}") from None
    same = (net2.n_nodes == net.n_nodes and net2.n_crosslinks == net.n_crosslinks
            and np.array_equal(net2.filament_ptr, net.filament_ptr)
            and np.array_equal(net2.filament_nodes, net.filament_nodes)
            and np.array_equal(net2.xl_filaments, net.xl_filaments)
            and np.array_equal(net2.xl_segments, net.xl_segments))
    if not same:
        raise InputError(
            "network_to_json: the exported description does not rebuild this network "
            f"({net2.n_nodes} vs {net.n_nodes} nodes): pass the max_segment=, interior_nodes=, "
            "max_segment_lb=, max_elements_lb= and min_elements_lb= used to build it (or record them in "
            "net.meta['discretization'])")


def dumps_filaments_json(doc: dict) -> str:
    """JSON text of a ``semiflex-filaments`` dict: readable (one filament / crosslink per
    line where it fits) and exact (floats are written with ``repr``, which round-trips)."""
    return pretty(doc) + "\n"


# ============================================================================ CSV
_CSV_COLUMNS = ("filament", "species", "x", "y")


def read_filaments_csv(path, box: Box, species) -> FilamentSet:
    """Read filament polylines from a CSV file with header ``filament,species,x,y``.

    One row per vertex (x, y in μm, unwrapped as in the JSON format); the rows of one
    filament are consecutive and in polyline order; ``filament`` is an integer label
    (filaments are numbered in order of first appearance); ``species`` is the name of
    one of ``species`` (a sequence of :class:`Species` or of names), the same on every row
    of a filament. Returns a :class:`FilamentSet` whose species indices refer to
    ``species``. Problems raise InputError naming the line and column.
    """
    if not isinstance(box, Box):
        raise InputError(f"read_filaments_csv: box must be a Box, got {type(box).__name__}")
    names = [s.name if isinstance(s, Species) else str(s) for s in species]
    if not names:
        raise InputError("read_filaments_csv: give at least one species")
    index = {n: i for i, n in enumerate(names)}
    p = os.fspath(path)
    ctx = _Ctx(p)
    reader = csv.reader(_stdio.StringIO(_read_text(p), newline=""))
    try:
        header = next(reader, None)
        if header is None:
            ctx.fail("line 1", "empty file; expected the header filament,species,x,y")
        header = [h.strip() for h in header]
        if tuple(header) != _CSV_COLUMNS:
            ctx.fail("line 1", f"header must be exactly filament,species,x,y, got {_show(','.join(header))}")
        labels: list[int] = []
        seen: set[int] = set()
        sp: list[int] = []
        pts: list[list[tuple[float, float]]] = []
        cur = None
        full_f, full_i, isfinite = _CSV_FLOAT.fullmatch, _CSV_INT.fullmatch, math.isfinite
        for row in reader:  # one pass, O(rows); the message text is made only on failure
            if len(row) != 4:
                if not row or all(not c.strip() for c in row):
                    continue
                ctx.fail(f"line {reader.line_num}", f"expected 4 columns (filament,species,x,y), got {len(row)}")
            lab_s, name, xs, ys = row[0].strip(), row[1].strip(), row[2].strip(), row[3].strip()
            if not (full_i(lab_s) and full_f(xs) and full_f(ys) and name in index):
                where = f"line {reader.line_num}"
                if not full_i(lab_s):
                    ctx.fail(f"{where}, column filament", f"not an integer: {_show(lab_s)}")
                if name not in index:
                    ctx.fail(f"{where}, column species", f"unknown species {_show(name)}; species are {_show(names)}")
                for col, t in (("x", xs), ("y", ys)):  # plain decimals only: no "3_8", "nan", "inf"
                    if not full_f(t):
                        if _CSV_NONFINITE.fullmatch(t):
                            ctx.fail(f"{where}, column {col}", f"must be finite, got {_show(t)}")
                        ctx.fail(f"{where}, column {col}", f"not a number: {_show(t)}")
            lab = int(lab_s)
            x, y = float(xs), float(ys)
            if not (isfinite(x) and isfinite(y)):
                col, t = ("x", xs) if not isfinite(x) else ("y", ys)
                ctx.fail(f"line {reader.line_num}, column {col}", f"must be finite, got {_show(t)}")
            if lab != cur:
                if lab in seen:
                    ctx.fail(f"line {reader.line_num}, column filament", f"filament {lab} appears again "
                                                                        f"after other filaments (its rows must be consecutive)")
                seen.add(lab)
                labels.append(lab)
                sp.append(index[name])
                pts.append([])
                cur = lab
            elif index[name] != sp[-1]:
                ctx.fail(f"line {reader.line_num}, column species", f"species {_show(name)} differs from "
                                                                    f"{_show(names[sp[-1]])} earlier in filament {lab}")
            pts[-1].append((x, y))
    except csv.Error as exc:
        ctx.fail(f"line {reader.line_num}", f"malformed CSV: {exc}")
    if not pts:
        ctx.fail("filaments", "the file has no vertex rows")
    counts = [len(q) for q in pts]
    for lab, n in zip(labels, counts):
        if n < 2:
            ctx.fail(f"filament {lab} points", f"need at least 2 points, got {n}")
    ptr = np.concatenate([[0], np.cumsum(counts)])
    a = np.array([xy for q in pts for xy in q], dtype=float).reshape(-1, 2)
    del pts
    _check_polylines(ctx, a, ptr, box, lambda i: f"filament {labels[i]} points")
    try:
        return FilamentSet(box, ptr, a, np.array(sp, dtype=np.int64))
    except InputError as exc:
        ctx.fail("filaments", str(exc))


def write_filaments_csv(obj, path, species=None) -> str:
    """Write filament polylines as CSV (header ``filament,species,x,y``), atomically.

    ``obj`` : a :class:`Network` (its load-bearing source filaments in chain order, as in
    :func:`network_to_json`, with its species names) or a :class:`FilamentSet` (all its
    filaments; then ``species`` — a sequence of Species or names indexed by
    ``FilamentSet.species`` — is required). Coordinates are written with ``repr`` and
    read back exactly. Returns ``path``.
    """
    if isinstance(obj, Network):
        fs = obj.source
        idx = obj.filament_source
        names = [s.name for s in (obj.species if species is None else species)]
    elif isinstance(obj, FilamentSet):
        if species is None:
            raise InputError("write_filaments_csv: pass species= (names for the FilamentSet's "
                             "species indices)")
        fs = obj
        idx = np.arange(fs.n_filaments)
        names = [s.name if isinstance(s, Species) else str(s) for s in species]
    else:
        raise InputError(f"write_filaments_csv: expected a Network or FilamentSet, got {type(obj).__name__}")
    if fs.species.size and fs.species.max() >= len(names):
        raise InputError("write_filaments_csv: a filament's species index has no name in species")
    buf = _stdio.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_CSV_COLUMNS)
    ptr, verts = fs.vertex_ptr, fs.vertices
    for new, j in enumerate(idx.tolist()):
        name = names[int(fs.species[j])]
        for x, y in verts[ptr[j]:ptr[j + 1]].tolist():
            w.writerow((new, name, repr(x), repr(y)))
    return atomic_write_text(path, buf.getvalue())
