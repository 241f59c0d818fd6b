"""The frozen record of a labile-crosslink run.

:class:`KineticResult` holds the time series (one row per recorded step; columns
:data:`SERIES_FIELDS`), the event log (one row per unbinding or
rebinding; columns :data:`EVENT_FIELDS`), force-change
snapshots, the parameters and the counters. Units: time in simulation-time units (those
of 1/p_off), strain dimensionless, displacements μm, forces pN, energies pN·μm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from semiflex.jsonio import record

__all__ = ["KineticResult", "SERIES_FIELDS", "EVENT_FIELDS", "EVENT_FIELDS_3D", "event_fields", "SERIES_UNITS", "EVENT_UNITS", "RESULT_FORMAT",
           "RESULT_VERSION"]

# columns of the recorded time series (one row per sample)
SERIES_FIELDS = ("t", "step", "events", "gamma", "displacement", "force", "control", "n_bonded",
                 "n_original", "E_stretch", "E_bend", "E_crosslink", "work", "residual",
                 "iterations", "dt")
# columns of the event log (one row per unbinding / rebinding event): the spring force |f|
# and its components, and the position of the site; of a 3D network: EVENT_FIELDS_3D
EVENT_FIELDS = ("t", "step", "kind", "site", "f", "fx", "fy", "x", "y")
EVENT_FIELDS_3D = ("t", "step", "kind", "site", "f", "fx", "fy", "fz", "x", "y", "z")


def event_fields(dim: int) -> tuple:
    """The event-log columns of a ``dim``-dimensional network (2 or 3)."""
    return EVENT_FIELDS_3D if dim == 3 else EVENT_FIELDS


#: unit of every column, written as the ``unit`` attribute of its dataset (UDUNITS-style
#: strings, "1" for dimensionless numbers and counts; simulation time is in units of 1/p_off,
#: which are seconds when the rates are given in 1/s). ``displacement`` is the boundary
#: displacement d, ``force`` the boundary force under stress control (NaN under strain
#: control), ``residual`` the largest residual force after re-equilibration.
SERIES_UNITS = {"t": "1/p_off", "step": "1", "events": "1", "gamma": "1", "displacement": "um",
                "force": "pN", "control": "1", "n_bonded": "1", "n_original": "1",
                "E_stretch": "pN um", "E_bend": "pN um", "E_crosslink": "pN um", "work": "pN um",
                "residual": "pN", "iterations": "1", "dt": "1/p_off"}
EVENT_UNITS = {"t": "1/p_off", "step": "1", "kind": "1", "site": "1", "f": "pN", "fx": "pN", "fy": "pN",
               "fz": "pN", "x": "um", "y": "um", "z": "um"}
#: the series columns stored as H5MD observables (t and step are their shared time and step)
OBSERVABLES = tuple(k for k in SERIES_FIELDS if k not in ("t", "step"))


def _ro(a):
    a = np.array(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class KineticResult:
    """Record of one run (see the module docstring)."""

    series: dict = field(repr=False)
    events: dict = field(repr=False)
    snapshots: tuple = field(repr=False)
    kinetics: dict
    schedule: dict
    options: dict
    n_sites: int
    n_filaments: int
    box: tuple
    seed: object
    steps: int
    n_breaks: int
    n_binds: int
    t_final: float
    wall_s: float
    n_unconverged: int
    max_residual: float
    n_refactor: int
    n_solves: int
    xl_filaments: np.ndarray = field(repr=False)
    original_final: np.ndarray = field(repr=False)
    active_final: np.ndarray = field(repr=False)
    yielded: bool = False
    provenance: dict = field(default_factory=dict)  # code identity, linear solver, equilibration method

    @classmethod
    def from_simulation(cls, sim) -> "KineticResult":
        ser = {k: _ro(v) for k, v in sim.series_arrays().items()}
        ev = {k: _ro(v) for k, v in sim.event_arrays().items()}
        snaps = tuple({k: (_ro(v) if isinstance(v, np.ndarray) else v) for k, v in s.items()}
                      for s in sim.snapshots)
        box = sim.network.box
        return cls(series=ser, events=ev, snapshots=snaps, kinetics=sim.kinetics.to_dict(),
                   schedule=sim.schedule.to_dict(), options=sim.options.to_dict(),
                   n_sites=sim.n_sites, n_filaments=sim.network.n_filaments, box=tuple(float(v) for v in box.lengths),
                   seed=sim.seed, steps=sim.step, n_breaks=sim.n_breaks, n_binds=sim.n_binds,
                   t_final=sim.t, wall_s=sim.wall_s, n_unconverged=sim.n_unconverged,
                   max_residual=sim.max_residual, n_refactor=sim.eq.n_refactor,
                   n_solves=sim.eq.n_solves, xl_filaments=_ro(sim.network.xl_filaments),
                   original_final=_ro(sim.original), active_final=_ro(sim.bonds.active),
                   yielded=bool(sim.yielded), provenance=_provenance_of(sim))

    # ------------------------------------------------------------------ series helpers
    @property
    def t(self) -> np.ndarray:
        return self.series["t"]

    @property
    def gamma(self) -> np.ndarray:
        return self.series["gamma"]

    @property
    def bonded_fraction(self) -> np.ndarray:
        """N_b / N_total over time."""
        return self.series["n_bonded"] / self.n_sites

    @property
    def original_fraction(self) -> np.ndarray:
        """Fraction of the crosslinks bonded at t = 0 that have never broken (N_original/N_b(0))."""
        n0 = max(int(self.series["n_original"][0]), 1)
        return self.series["n_original"] / n0

    @property
    def events_total(self) -> int:
        return self.n_breaks + self.n_binds

    def time_average(self, name: str, t0: float | None = None, t1: float | None = None) -> float:
        """Time average of a recorded column over [t0, t1] (default: the second half of the
        run), weighting each sample by the time until the next one (piecewise constant)."""
        t = self.t
        y = self.bonded_fraction if name == "bonded_fraction" else self.series[name]
        if t.size == 0:
            return float("nan")
        t0 = 0.5 * (t[0] + t[-1]) if t0 is None else float(t0)
        t1 = t[-1] if t1 is None else float(t1)
        if t1 <= t0:
            return float(y[-1])
        # y[i] holds on [t[i], t[i+1])
        lo = np.clip(t[:-1], t0, t1)
        hi = np.clip(t[1:], t0, t1)
        w = hi - lo
        if w.sum() <= 0:
            return float(y[-1])
        return float(np.dot(w, y[:-1]) / w.sum())

    def to_dict(self) -> dict:
        """Everything but the arrays (JSON-friendly)."""
        return {k: getattr(self, k) for k in _META_KEYS}


def _provenance_of(sim) -> dict:
    """The run's provenance as recorded when it started (``sim.run_meta``), else as now."""
    stored = (getattr(sim, "run_meta", None) or {}).get("provenance")
    if isinstance(stored, dict):
        return dict(stored)
    from semiflex.provenance import provenance

    return provenance(sim.eq.backend, equilibration=sim.eq.method)


# ============================================================================ files
RESULT_FORMAT = "semiflex-kinetic-result"
#: 2: the time series as H5MD observables (/h5md, /observables/<name>/{step,time,value}, a unit
#: attribute per dataset); 1: format_version attribute, Fletcher-32 checksums, series in
#: /series; files without format_version are version 0. All three are read.
RESULT_VERSION = 2
H5MD_VERSION = (1, 1)
_META_KEYS = ("kinetics", "schedule", "options", "n_sites", "n_filaments", "box", "seed", "steps",
              "n_breaks", "n_binds", "t_final", "wall_s", "n_unconverged", "max_residual",
              "n_refactor", "n_solves", "yielded", "provenance")
_META_TYPES = {"kinetics": dict, "schedule": dict, "options": dict, "provenance": dict, "box": list,
               "yielded": bool, "n_sites": int, "n_filaments": int, "steps": int, "n_breaks": int,
               "n_binds": int, "n_unconverged": int, "n_refactor": int, "n_solves": int,
               "t_final": (int, float), "wall_s": (int, float), "max_residual": (int, float)}


def save_result(path, res: KineticResult) -> str:
    """Write a :class:`KineticResult` to HDF5 (atomically; arrays as datasets with Fletcher-32
    checksums, the rest as JSON attributes; ``format``, ``format_version`` and, written last,
    ``complete``)."""
    from semiflex.h5safe import write_h5

    meta = res.to_dict()

    def fill(f):
        f.attrs["format"] = RESULT_FORMAT
        f.attrs["format_version"] = RESULT_VERSION
        f.attrs["meta"] = record(meta, "kinetic result meta")
        # H5MD 1.1 (https://www.nongnu.org/h5md/): the series as observables sharing one step
        # and one time dataset (hard links), each dataset with its unit
        h = f.create_group("h5md")
        h.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
        h.create_group("author").attrs["name"] = "semiflex"
        cr = h.create_group("creator")
        cr.attrs["name"] = "semiflex"
        prov = meta.get("provenance", {})
        cr.attrs["version"] = f"{prov.get('semiflex_version', 'unknown')}+{prov.get('code_sha256', 'unknown')}"
        h.create_group("modules").create_group("units").attrs["version"] = np.array((1, 0), dtype=np.int32)
        obs = f.create_group("observables")
        step = time = None
        for k in OBSERVABLES:
            g = obs.create_group(k)
            if step is None:
                step = g.create_dataset("step", data=np.asarray(res.series["step"]), fletcher32=True)
                time = g.create_dataset("time", data=np.asarray(res.series["t"]), fletcher32=True)
                time.attrs["unit"] = SERIES_UNITS["t"]
            else:
                g["step"], g["time"] = step, time
            v = g.create_dataset("value", data=np.asarray(res.series[k]), fletcher32=True)
            v.attrs["unit"] = SERIES_UNITS[k]
        ev = f.create_group("events")
        for k, v in res.events.items():
            ev.create_dataset(k, data=np.asarray(v), fletcher32=True).attrs["unit"] = EVENT_UNITS[k]
        for k in ("xl_filaments", "original_final", "active_final"):
            f.create_dataset(k, data=np.asarray(getattr(res, k)), fletcher32=True)
        sg = f.create_group("snapshots")
        for j, snap in enumerate(res.snapshots):
            h = sg.create_group(f"{j:06d}")
            h.attrs["meta"] = record({k: v for k, v in snap.items() if not isinstance(v, np.ndarray)},
                                    "snapshot meta")
            for k, v in snap.items():
                if isinstance(v, np.ndarray):
                    h.create_dataset(k, data=v, fletcher32=True)
        f.attrs["complete"] = True

    # in memory, then plain file I/O (semiflex.h5safe.write_h5: a full disk is an OutputError)
    return write_h5(path, fill, libver=("earliest", "latest"))




def _numeric(a, where: str):
    from semiflex.errors import InputError

    a = np.asarray(a)
    if a.dtype.kind not in "biuf":
        raise InputError(f"{where}: must be numeric, got dtype {a.dtype}")
    return _ro(a)


def _read_series(f, version: int, path, bad) -> dict:
    """The series columns of a version-2 file: H5MD 1.1 (``/h5md`` with its version) and one
    group ``/observables/<name>`` with ``step``, ``time`` and ``value`` per column of
    :data:`OBSERVABLES`, all on the same steps and times."""
    h = f.get("h5md")
    if h is None or tuple(np.asarray(h.attrs.get("version", ())).tolist()) != H5MD_VERSION:
        bad(f"(version {version}) has no /h5md group of H5MD version {H5MD_VERSION}")
    obs = f["observables"]
    if set(obs) != set(OBSERVABLES):
        bad(f"group observables: columns {sorted(obs)}, expected {list(OBSERVABLES)}")
    out = {}
    for k in OBSERVABLES:
        g = obs[k]
        if set(g) != {"step", "time", "value"}:
            bad(f"observables/{k}: entries {sorted(g)}, expected ['step', 'time', 'value']")
        step = _numeric(g["step"][()], f"{path}: observables/{k}/step")
        time = _numeric(g["time"][()], f"{path}: observables/{k}/time")
        if "step" not in out:
            out["t"], out["step"] = time, step
        elif not (np.array_equal(step, out["step"]) and np.array_equal(time, out["t"], equal_nan=True)):
            bad(f"observables/{k}: step and time differ from those of observables/{OBSERVABLES[0]}")
        out[k] = _numeric(g["value"][()], f"{path}: observables/{k}/value")
    return {k: out[k] for k in SERIES_FIELDS}


def load_result(path) -> KineticResult:
    """Read a file written by :func:`save_result`: untrusted input, checked — a regular,
    self-contained HDF5 file (:func:`semiflex.h5safe.open_h5_readonly`) of this format and a
    known version, complete, checksums intact (version ≥ 1), exactly the expected attributes
    with their JSON types, and the series and event columns of :data:`SERIES_FIELDS` and
    :data:`EVENT_FIELDS` as numeric 1-D arrays of one length each (version 2: the series as
    H5MD observables on one set of steps and times; versions 0–1: the group ``series``). Anything else is an
    InputError naming the entry."""
    import json

    from semiflex.errors import InputError
    from semiflex.h5safe import check_header, open_h5_readonly

    def bad(msg):
        raise InputError(f"{path}: kinetic result {msg}")

    try:
        # a regular, self-contained HDF5 file (no external links/storage, no virtual datasets)
        with open_h5_readonly(path, "kinetic result file") as f:
            # version 0 had no format_version attribute and no checksums
            version = check_header(f, str(path), fmt=RESULT_FORMAT, versions=range(RESULT_VERSION + 1),
                                   what="kinetic result file", unversioned=0, checksums_from=1)
            meta = json.loads(f.attrs["meta"])
            cols = {"series": _read_series(f, int(version), path, bad) if version >= 2 else None}
            ev_names = EVENT_FIELDS_3D if set(f["events"]) == set(EVENT_FIELDS_3D) else EVENT_FIELDS
            for gname, names in (("series", SERIES_FIELDS), ("events", ev_names)):
                if cols.get(gname) is None:
                    if set(f[gname]) != set(names):
                        bad(f"group {gname}: columns {sorted(f[gname])}, expected {list(names)}")
                    cols[gname] = {k: _numeric(f[gname][k][()], f"{path}: {gname}/{k}") for k in names}
                lens = {c.shape for c in cols[gname].values()}
                if len(lens) != 1 or len(next(iter(lens))) != 1:
                    bad(f"group {gname}: columns must be 1-D of one length, got shapes {sorted(lens)}")
            arrays = {k: _numeric(f[k][()], f"{path}: {k}") for k in ("xl_filaments", "original_final", "active_final")}
            snaps = []
            for key in sorted(f["snapshots"]):
                h = f["snapshots"][key]
                s = json.loads(h.attrs["meta"])
                if not isinstance(s, dict):
                    bad(f"snapshot {key}: meta must be a JSON object")
                for k in h:
                    s[k] = _numeric(h[k][()], f"{path}: snapshots/{key}/{k}")
                snaps.append(s)
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:  # a failed checksum is an OSError
        raise InputError(f"{path}: cannot read kinetic result: {exc}") from None
    if not isinstance(meta, dict) or set(meta) != set(_META_KEYS):
        got = sorted(meta) if isinstance(meta, dict) else type(meta).__name__
        bad(f"attribute meta: keys {got}, expected {sorted(_META_KEYS)}")
    for k, t in _META_TYPES.items():
        v = meta[k]
        if not isinstance(v, t) or (t is not bool and isinstance(v, bool)):  # True is no count
            bad(f"attribute meta.{k} must be {getattr(t, '__name__', t)}, got {type(v).__name__}")
    dim = 3 if ev_names is EVENT_FIELDS_3D else 2  # the event columns say the dimension; the box agrees
    if len(meta["box"]) != dim or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in meta["box"]):
        bad(f"attribute meta.box must be [Lx, Ly{', Lz' if dim == 3 else ''}] (the events have {dim}D columns), "
            f"got {meta['box']!r}")
    meta["box"] = tuple(meta["box"])
    return KineticResult(series=cols["series"], events=cols["events"], snapshots=tuple(snaps), **meta, **arrays)
