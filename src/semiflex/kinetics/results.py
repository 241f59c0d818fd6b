"""The frozen record of a labile-crosslink run.

:class:`KineticResult` holds the time series (one row per recorded step; columns
:data:`~semiflex.kinetics.engine.SERIES_FIELDS`), the event log (one row per unbinding or
rebinding; columns :data:`~semiflex.kinetics.engine.EVENT_FIELDS`), force-change
snapshots, the parameters and the counters. Units: time in simulation-time units (those
of 1/p_off), strain dimensionless, displacements μm, forces pN, energies pN·μm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from semiflex.store import json_default as _jsonable

__all__ = ["KineticResult"]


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
                   n_sites=sim.n_sites, n_filaments=sim.network.n_filaments, box=(box.Lx, box.Ly),
                   seed=sim.seed, steps=sim.step, n_breaks=sim.n_breaks, n_binds=sim.n_binds,
                   t_final=sim.t, wall_s=sim.wall_s, n_unconverged=sim.n_unconverged,
                   max_residual=sim.max_residual, n_refactor=sim.eq.n_refactor,
                   n_solves=sim.eq.n_solves, xl_filaments=_ro(sim.network.xl_filaments),
                   original_final=_ro(sim.original), active_final=_ro(sim.energy.active),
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
        keys = ("kinetics", "schedule", "options", "n_sites", "n_filaments", "box", "seed", "steps",
                "n_breaks", "n_binds", "t_final", "wall_s", "n_unconverged", "max_residual",
                "n_refactor", "n_solves", "yielded", "provenance")
        return {k: getattr(self, k) for k in keys}


def _provenance_of(sim) -> dict:
    """The run's provenance as recorded when it started (``sim.run_meta``), else as now."""
    stored = (getattr(sim, "run_meta", None) or {}).get("provenance")
    if isinstance(stored, dict):
        return dict(stored)
    from semiflex.provenance import provenance

    return provenance(sim.eq.backend, equilibration=sim.eq.method)


# ============================================================================ files
RESULT_FORMAT = "semiflex-kinetic-result"


def save_result(path, res: KineticResult) -> str:
    """Write a :class:`KineticResult` to HDF5 (atomically; arrays as datasets, the rest as
    JSON attributes)."""
    import json

    from semiflex.h5safe import write_h5

    meta = res.to_dict()

    def fill(f):
        f.attrs["format"] = RESULT_FORMAT
        f.attrs["meta"] = json.dumps(meta, default=_jsonable)
        for gname, cols in (("series", res.series), ("events", res.events)):
            g = f.create_group(gname)
            for k, v in cols.items():
                g.create_dataset(k, data=np.asarray(v))
        for k in ("xl_filaments", "original_final", "active_final"):
            f.create_dataset(k, data=np.asarray(getattr(res, k)))
        sg = f.create_group("snapshots")
        for j, snap in enumerate(res.snapshots):
            h = sg.create_group(f"{j:06d}")
            h.attrs["meta"] = json.dumps({k: v for k, v in snap.items() if not isinstance(v, np.ndarray)},
                                         default=_jsonable)
            for k, v in snap.items():
                if isinstance(v, np.ndarray):
                    h.create_dataset(k, data=v)
        f.attrs["complete"] = True

    # in memory, then plain file I/O (semiflex.h5safe.write_h5: a full disk is an OutputError)
    return write_h5(path, fill, libver=("earliest", "latest"))




def load_result(path) -> KineticResult:
    """Read a file written by :func:`save_result`."""
    import json

    from semiflex.errors import InputError
    from semiflex.h5safe import open_h5_readonly

    try:
        # a regular, self-contained HDF5 file (no external links/storage, no virtual datasets)
        with open_h5_readonly(path, "kinetic result file") as f:
            if f.attrs.get("format") != RESULT_FORMAT or not bool(f.attrs.get("complete", False)):
                raise InputError(f"{path}: not a complete {RESULT_FORMAT} file")
            meta = json.loads(f.attrs["meta"])
            series = {k: _ro(f["series"][k][()]) for k in f["series"]}
            events = {k: _ro(f["events"][k][()]) for k in f["events"]}
            arrays = {k: _ro(f[k][()]) for k in ("xl_filaments", "original_final", "active_final")}
            snaps = []
            for key in sorted(f["snapshots"]):
                h = f["snapshots"][key]
                s = json.loads(h.attrs["meta"])
                for k in h:
                    s[k] = _ro(h[k][()])
                snaps.append(s)
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: cannot read kinetic result: {exc}") from None
    meta["box"] = tuple(meta["box"])
    if not isinstance(meta.get("provenance", {}), dict):
        raise InputError(f"{path}: kinetic result attribute provenance must be a JSON object")
    return KineticResult(series=series, events=events, snapshots=tuple(snaps), **meta, **arrays)
