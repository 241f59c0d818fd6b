"""HDF5 storage of built networks (atomic writing of any result file: :mod:`semiflex.atomic`).

Layout of a network file (format ``"semiflex-network"``, version 1 for planar networks and 2
for 3D ones, whose box has ``Lz`` and whose spatial arrays have 3 columns; docs/formats.md):

* root attributes (all strings are UTF-8 variable-length strings, JSON where noted):
  ``format`` = "semiflex-network", ``format_version`` = 1, ``semiflex_version``,
  ``box`` (JSON ``{"Lx", "Ly"}``, with ``"Lz"`` in version 2), ``species`` (JSON list of ``Species.to_dict()``),
  ``crosslink_mode`` ("pin" | "spring"), ``meta`` (JSON), ``report`` (JSON
  ``BuildReport.to_dict()``, optional), ``extra`` (JSON object of the caller's
  ``extra_attrs``, optional) and ``complete`` = True, written last.
* one dataset per array field of :class:`~semiflex.network.Network` (``positions``,
  ``filament_ptr``, ..., ``xl_r0``), int64 or float64, with the same name, chunked with
  Fletcher-32 checksums (metadata and chunk indexes are checksummed too: HDF5 ≥ 1.10
  file layout);
* group ``source`` with datasets ``vertex_ptr``, ``vertices``, ``species``: the
  :class:`~semiflex.filaments.FilamentSet` the network was built from.

Files are written atomically (:func:`semiflex.atomic.atomic_write`): a temporary file in the target's
directory is written completely, flushed to disk and then renamed onto the target, so a
crash never leaves a half-written file under the target name; a failed write (disk full, …)
removes the temporary file and raises :class:`~semiflex.errors.OutputError`. HDF5 files are
built in memory and written with plain file I/O (:func:`semiflex.h5safe.write_h5`). Loading
treats the file as untrusted input: it must be a regular, self-contained HDF5 file
(:func:`semiflex.h5safe.open_h5_readonly`), and every attribute and dataset is checked
(presence, dtype kind, shape consistency, index ranges, finiteness); any problem raises
:class:`InputError` naming the offending entry. No pickle is ever used.
"""

from __future__ import annotations

import contextlib
import json
import os

import numpy as np


from semiflex.jsonio import record
from semiflex.box import Box
from semiflex.errors import InputError
from semiflex.filaments import FilamentSet
from semiflex.network import Network
from semiflex.species import Species

_MAX_DATASET_ELEMENTS = 200_000_000  # 1.6 GB of float64: far above any network semiflex builds

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "save_network", "load_network", "load_report",
           "load_extra_attrs", "write_network_h5", "read_network_h5"]

FORMAT_NAME = "semiflex-network"
FORMAT_VERSION = 1  # planar networks (files of this version are unchanged since it was defined)
FORMAT_VERSION_3D = 2  # version 2: the same layout with a box {"Lx", "Ly", "Lz"} and 3 spatial columns
_D = "D"  # the spatial dimension as a column count (2 in version 1, the box's in version 2)

# (dataset name, dtype kind "i"/"f", number of columns or None for 1-D, or _D)
_NETWORK_ARRAYS = (
    ("positions", "f", _D),
    ("filament_ptr", "i", None),
    ("filament_nodes", "i", None),
    ("filament_arc", "f", None),
    ("filament_species", "i", None),
    ("filament_source", "i", None),
    ("xl_filaments", "i", 2),
    ("xl_arc", "f", 2),
    ("xl_shift", "i", _D),
    ("xl_node", "i", None),
    ("xl_segments", "i", 2),
    ("xl_frac", "f", 2),
    ("xl_k", "f", None),
    ("xl_r0", "f", _D),
)
_SOURCE_ARRAYS = (("vertex_ptr", "i", None), ("vertices", "f", _D), ("species", "i", None))


# ============================================================================ writing
def _dataset(group, name: str, data) -> None:
    # Fletcher-32 checksums: a corrupted data chunk fails to read instead of giving wrong numbers
    group.create_dataset(name, data=np.asarray(data), fletcher32=True)


def _write_arrays(group, net: Network) -> None:
    for name, _, _ in _NETWORK_ARRAYS:
        _dataset(group, name, getattr(net, name))


def _write_source(group, fs: FilamentSet) -> None:
    g = group.create_group("source")
    g.attrs["box"] = record(fs.box.to_dict(), "source box")
    for name, _, _ in _SOURCE_ARRAYS:
        _dataset(g, name, getattr(fs, name))


def _species_json(species) -> str:
    out = []
    for i, s in enumerate(species):
        try:
            out.append(s.to_dict())
        except InputError as exc:
            raise InputError(f"species[{i}] ({s.name!r}) cannot be saved: {exc}") from None
    return record(out, "species")


def write_network_h5(group, net: Network, report=None) -> None:
    """Write ``net`` (and optionally its build report) into an open h5py File or Group.

    Lower-level than :func:`save_network`: for embedding a network in a larger HDF5 file
    (the caller is responsible for atomic writing and the file-level ``complete`` flag).
    """
    if not isinstance(net, Network):
        raise InputError(f"expected a Network, got {type(net).__name__}")
    # serialise everything that can fail before writing anything
    species = _species_json(net.species)
    meta = record(net.meta, "network meta")
    rep = None
    if report is not None:
        rep = record(report.to_dict() if hasattr(report, "to_dict") else dict(report), "build report")
    from semiflex import __version__

    a = group.attrs
    a["format"] = FORMAT_NAME
    a["format_version"] = FORMAT_VERSION if net.box.dim == 2 else FORMAT_VERSION_3D
    a["semiflex_version"] = str(__version__)
    a["box"] = record(net.box.to_dict(), "box")
    a["species"] = species
    a["crosslink_mode"] = str(net.crosslink_mode)
    a["meta"] = meta
    if rep is not None:
        a["report"] = rep
    _write_arrays(group, net)
    _write_source(group, net.source)


def save_network(path: str | os.PathLike, net: Network, report=None,
                 extra_attrs: dict | None = None) -> str:
    """Save a network to an HDF5 file, atomically.

    ``report`` : the :class:`~semiflex.generate.BuildReport` (or its dict), stored as JSON.
    ``extra_attrs`` : any JSON-serialisable dict (numpy scalars/arrays allowed), stored as
    the JSON attribute ``extra`` and returned by :func:`load_extra_attrs`.
    Raises InputError if a species (e.g. one with ``UserLengths``) or the metadata cannot
    be serialised; in that case no file is written. Returns ``path``.
    """
    from semiflex.h5safe import write_h5

    extra = None if extra_attrs is None else record(dict(extra_attrs), "extra_attrs")
    # fail before touching the disk if the species cannot be stored
    _species_json(net.species)

    def fill(f) -> None:
        write_network_h5(f, net, report)
        if extra is not None:
            f.attrs["extra"] = extra
        f.attrs["complete"] = True

    # built in memory, then written with plain file I/O (semiflex.h5safe.write_h5: a full disk
    # is an OutputError, not a crash); HDF5 ≥ 1.10 layout: checksummed metadata and chunk indexes
    return write_h5(path, fill, libver=("v110", "latest"))


# ============================================================================ reading
class _Reader:
    """Checked access to one HDF5 group; every failure is an InputError naming the entry."""

    def __init__(self, group, where: str):
        self.g = group
        self.where = where

    def fail(self, name: str, msg: str):
        raise InputError(f"{self.where}: {name}: {msg}")

    def attr_str(self, name: str) -> str:
        if name not in self.g.attrs:
            self.fail(f"attribute {name!r}", "missing")
        from semiflex.h5safe import attr_text

        try:
            return attr_text(self.g.attrs[name])
        except ValueError as exc:
            self.fail(f"attribute {name!r}", str(exc))

    def attr_json(self, name: str):
        text = self.attr_str(name)
        try:
            return json.loads(text)
        except (ValueError, RecursionError) as exc:
            self.fail(f"attribute {name!r}", f"is not valid JSON ({exc})")

    def array(self, name: str, kind: str, ncol: int | None, length: int | None = None) -> np.ndarray:
        import h5py

        if name not in self.g:
            self.fail(f"dataset {name!r}", "missing")
        ds = self.g[name]
        if not isinstance(ds, h5py.Dataset):
            self.fail(f"dataset {name!r}", "is not a dataset")
        dk = ds.dtype.kind
        if kind == "i" and dk not in "iu":
            self.fail(f"dataset {name!r}", f"must hold integers, has dtype {ds.dtype}")
        if kind == "f" and dk != "f":
            self.fail(f"dataset {name!r}", f"must hold floating-point numbers, has dtype {ds.dtype}")
        want_ndim = 1 if ncol is None else 2
        if ds.ndim != want_ndim:
            self.fail(f"dataset {name!r}", f"must be {want_ndim}-D, has shape {ds.shape}")
        if ncol is not None and ds.shape[1] != ncol:
            self.fail(f"dataset {name!r}", f"must have {ncol} columns, has shape {ds.shape}")
        if length is not None and ds.shape[0] != length:
            self.fail(f"dataset {name!r}", f"must have {length} rows to match the other "
                                           f"datasets, has shape {ds.shape}")
        if ds.size > _MAX_DATASET_ELEMENTS:  # checked before reading: a small file can declare 1e10
            self.fail(f"dataset {name!r}", f"declares {ds.size:.3g} elements; at most "
                                           f"{_MAX_DATASET_ELEMENTS:.3g} are read")
        try:
            a = np.asarray(ds[()])
        except (OSError, ValueError, TypeError) as exc:
            self.fail(f"dataset {name!r}", f"cannot be read ({exc})")
        if kind == "i":
            if dk == "u" and a.size and a.max() > np.iinfo(np.int64).max:
                self.fail(f"dataset {name!r}", "holds integers too large for int64")
            return a.astype(np.int64, copy=False)
        if not np.all(np.isfinite(a)):
            self.fail(f"dataset {name!r}", "holds non-finite values (NaN or inf)")
        return a.astype(np.float64, copy=False)

    def in_range(self, name: str, a: np.ndarray, lo: int, hi: int) -> None:
        if a.size and (a.min() < lo or a.max() >= hi):
            self.fail(f"dataset {name!r}", f"values must lie in [{lo}, {hi}), found "
                                           f"[{a.min()}, {a.max()}]")


def _check_format(r: _Reader, complete: bool = False) -> int:
    """The file's (or group's) format version (1: planar, 2: 3D) by the shared header check
    (:func:`semiflex.h5safe.check_header`); InputError for anything else."""
    from semiflex.h5safe import check_header

    return check_header(r.g, r.where, fmt=FORMAT_NAME, versions=(FORMAT_VERSION, FORMAT_VERSION_3D),
                        what="semiflex network file", complete=complete)


def _read_species(r: _Reader) -> tuple[Species, ...]:
    raw = r.attr_json("species")
    if not isinstance(raw, list) or not raw:
        r.fail("attribute 'species'", "must be a non-empty JSON list")
    out = []
    for i, d in enumerate(raw):
        try:
            out.append(Species.from_dict(d))
        except (ValueError, TypeError) as exc:  # InputError is a ValueError
            r.fail(f"attribute 'species'[{i}]", str(exc))
    return tuple(out)


def _read_box(r: _Reader, name: str = "box") -> Box:
    d = r.attr_json(name)
    if not isinstance(d, dict):
        r.fail(f"attribute {name!r}", "must be a JSON object {\"Lx\": .., \"Ly\": ..[, \"Lz\": ..]}")
    try:
        return Box.from_dict(d)
    except (ValueError, TypeError) as exc:
        r.fail(f"attribute {name!r}", str(exc))


def _read_source(group, where: str, n_species: int, D: int = 2) -> FilamentSet:
    import h5py

    if "source" not in group or not isinstance(group["source"], h5py.Group):
        raise InputError(f"{where}: group 'source': missing")
    r = _Reader(group["source"], f"{where} source")
    box = _read_box(r)
    ptr = r.array("vertex_ptr", "i", None)
    if ptr.size < 2:
        r.fail("dataset 'vertex_ptr'", "needs at least 2 entries (one filament)")
    if ptr[0] != 0 or np.any(np.diff(ptr) < 2):
        r.fail("dataset 'vertex_ptr'", "must start at 0 and give every filament ≥ 2 vertices")
    if box.dim != D:
        r.fail("attribute 'box'", f"the source filaments lie in a {box.dim}D box, the network's is {D}D")
    verts = r.array("vertices", "f", D, int(ptr[-1]))
    sp = r.array("species", "i", None, int(ptr.size - 1))
    r.in_range("species", sp, 0, n_species)
    try:
        return FilamentSet(box, ptr, verts, sp)
    except InputError as exc:
        raise InputError(f"{where} source: {exc}") from None


def read_network_h5(group, where: str = "network") -> Network:
    """Read and validate a network written by :func:`write_network_h5` from an h5py group."""
    r = _Reader(group, where)
    version = _check_format(r)
    box = _read_box(r)
    want = 2 if version == FORMAT_VERSION else 3
    if box.dim != want:
        r.fail("attribute 'box'", f"a version {version} file holds a {want}D network, but its box is {box.dim}D")
    D = box.dim
    species = _read_species(r)
    mode = r.attr_str("crosslink_mode")
    if mode not in ("pin", "spring"):
        r.fail("attribute 'crosslink_mode'", f"must be 'pin' or 'spring', got {mode[:40]!r}")
    meta = r.attr_json("meta")
    if not isinstance(meta, dict):
        r.fail("attribute 'meta'", "must be a JSON object")
    source = _read_source(group, where, len(species), D)
    if not np.allclose(source.box.lengths, box.lengths, rtol=1e-12, atol=0):
        r.fail("attribute 'box'", f"{box} differs from the box of the source filaments {source.box}")

    pos = r.array("positions", "f", D)
    n = pos.shape[0]
    ptr = r.array("filament_ptr", "i", None)
    if ptr.size < 1 or ptr[0] != 0 or np.any(np.diff(ptr) < 2):
        r.fail("dataset 'filament_ptr'", "must start at 0 and give every chain ≥ 2 nodes")
    nf = ptr.size - 1
    m = int(ptr[-1])
    nodes = r.array("filament_nodes", "i", None, m)
    r.in_range("filament_nodes", nodes, 0, n)
    arc = r.array("filament_arc", "f", None, m)
    fsp = r.array("filament_species", "i", None, nf)
    r.in_range("filament_species", fsp, 0, len(species))
    fsrc = r.array("filament_source", "i", None, nf)
    r.in_range("filament_source", fsrc, 0, source.n_filaments)
    xf = r.array("xl_filaments", "i", 2)
    nx = xf.shape[0]
    r.in_range("xl_filaments", xf, 0, nf)
    arrays = {"positions": pos, "filament_ptr": ptr, "filament_nodes": nodes, "filament_arc": arc,
              "filament_species": fsp, "filament_source": fsrc, "xl_filaments": xf}
    for name, kind, ncol in _NETWORK_ARRAYS:
        if name not in arrays:
            arrays[name] = r.array(name, kind, D if ncol == _D else ncol, nx)
    r.in_range("xl_node", arrays["xl_node"], -1, n)
    r.in_range("xl_segments", arrays["xl_segments"], -1, m - nf)
    # arc lengths: non-decreasing along every filament, within its source filament
    fil_of = np.repeat(np.arange(nf), np.diff(ptr))
    same = fil_of[1:] == fil_of[:-1]
    L_src = source.lengths[fsrc][fil_of]
    if np.any(arc < 0) or np.any(arc > L_src * (1 + 1e-9) + 1e-9) or np.any(np.diff(arc)[same] < 0):
        r.fail("dataset 'filament_arc'", "arc lengths must be non-decreasing along each filament and "
                                         "lie within its source filament")
    frac = arrays["xl_frac"]
    if frac.size and (frac.min() < 0 or frac.max() > 1):
        r.fail("dataset 'xl_frac'", f"fractions along a segment must lie in [0, 1], found "
                                    f"[{frac.min():.3g}, {frac.max():.3g}]")
    if mode == "spring" and arrays["xl_k"].size and not np.all(arrays["xl_k"] > 0):
        r.fail("dataset 'xl_k'", "spring stiffnesses must be positive (pN/μm)")
    # the Network checks that every derived table agrees with the primary ones
    # (Network.check_consistency: positions, pins, spring attachments, species, segment
    # lengths); its messages start with the field, which is the dataset of the same name
    try:
        return Network(box=box, species=species, source=source, crosslink_mode=mode, meta=meta,
                       **arrays)
    except InputError as exc:
        name, sep, rest = str(exc).partition(": ")
        if sep and name in arrays:
            r.fail(f"dataset {name!r}", rest)
        raise InputError(f"{where}: {exc}") from None


@contextlib.contextmanager
def _open_checked(path):
    """Open a network file for reading under the shared rule of
    :func:`semiflex.h5safe.open_h5_readonly` (a regular, self-contained HDF5 file); check
    format and the ``complete`` flag."""
    from semiflex.h5safe import open_h5_readonly

    p = os.fspath(path)
    with open_h5_readonly(p, "network file") as f:
        try:
            r = _Reader(f, p)
            _check_format(r, complete=True)
            yield f, r
        except InputError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise InputError(f"{p}: corrupt network file: {type(exc).__name__}: {exc}") from None


def load_network(path: str | os.PathLike) -> Network:
    """Load and validate a network saved by :func:`save_network`.

    Any problem with the file (not HDF5, truncated, wrong format, interrupted write,
    missing or malformed dataset, out-of-range index, NaN) raises InputError naming it.
    """
    with _open_checked(path) as (f, _):
        return read_network_h5(f, os.fspath(path))


def load_report(path: str | os.PathLike) -> dict | None:
    """The build report dict stored with the network, or None if none was saved."""
    with _open_checked(path) as (f, r):
        if "report" not in f.attrs:
            return None
        d = r.attr_json("report")
        if not isinstance(d, dict):
            r.fail("attribute 'report'", "must be a JSON object")
        for k in ("l_c", "l_c_network"):  # what the measurements read
            v = d.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0 and np.isfinite(v)):
                r.fail("attribute 'report'", f"{k!r} must be a positive length in μm, got {v!r}")
        return d


def load_extra_attrs(path: str | os.PathLike) -> dict:
    """The ``extra_attrs`` dict given to :func:`save_network` ({} if none)."""
    with _open_checked(path) as (f, r):
        if "extra" not in f.attrs:
            return {}
        d = r.attr_json("extra")
        if not isinstance(d, dict):
            r.fail("attribute 'extra'", "must be a JSON object")
        return d
