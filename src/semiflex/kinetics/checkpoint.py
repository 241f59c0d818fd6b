"""Checkpoints of a labile-crosslink run (HDF5, written atomically, no pickle).

Layout (format ``"semiflex-kinetics-checkpoint"``, version 2; version 1, the same layout
without checksums on the series, events and snapshots, is still read):

* root attributes: ``format``, ``format_version``, ``semiflex_version``, ``kinetics``,
  ``schedule``, ``options`` (JSON), ``rng_state`` (JSON of
  ``Generator.bit_generator.state``), ``seed`` (JSON), ``scalars`` (JSON: t, step,
  counters, scale s, next phase, work, control, force, d, wall_s, …), optionally
  ``run_meta`` (JSON object of the caller's ``sim.run_meta``, e.g. the creep config hash that
  ``semiflex creep --resume`` compares) and ``complete`` = True, written last;
* group ``network``: the network (:func:`semiflex.store.write_network_h5`);
* datasets ``x`` (node DOFs), ``active``, ``original`` (bool as int8), ``r0`` (spring
  reference vectors (n, D), incl. those set at rebinding; the rest lengths (n,) of central
  springs, 3D rods);
* groups ``series`` and ``events``: one dataset per column recorded so far;
* group ``snapshots``: one subgroup per force-change snapshot;
* every non-scalar dataset with a Fletcher-32 checksum (version 2), checked with the header by
  :func:`semiflex.h5safe.check_header`.

The file is built in memory and written to a temporary name, then renamed
(:func:`semiflex.h5safe.write_h5`), so a run killed while writing, or a full disk, leaves the
previous checkpoint intact; loading follows the shared rule of
:func:`semiflex.h5safe.open_h5_readonly`. Periodic checkpoints
are taken at the engine's refactorisation boundaries, so
:func:`semiflex.kinetics.engine.load_checkpoint` followed
by ``run()`` continues bit for bit the trajectory of an uninterrupted run. A run stopped by
``max_steps`` also leaves a checkpoint at the stop; if that step is not a boundary the
resumed run starts from a fresh factorisation (the same events, states equal to ≈ 1e-10).
"""

from __future__ import annotations

import json
import os
from typing import Annotated, Literal

import numpy as np

from semiflex.errors import ConfigError, InputError
from semiflex.jsonio import record
from semiflex.schema import Finite, Meta, Table, describe, parse, real

FORMAT = "semiflex-kinetics-checkpoint"
VERSION = 2
#: versions read: 1 had no checksums on series, events and snapshots
READ_VERSIONS = (1, 2)

__all__ = ["save_checkpoint", "read_checkpoint", "FORMAT", "VERSION"]


def _scalars(sim) -> dict:
    eq = sim.eq
    return {"t": sim.t, "step": sim.step, "n_breaks": sim.n_breaks, "n_binds": sim.n_binds,
            "scale": sim.scale, "next_phase": sim.next_phase, "work": sim.work,
            "n_unconverged": sim.n_unconverged, "max_residual": sim.max_residual,
            "wall_s": sim.wall_s, "control": eq.control, "force": eq.force, "d": eq.d,
            "last_iter": sim._last_iter, "last_dt": sim._last_dt,
            "n_refactor": eq.n_refactor, "n_solves": eq.n_solves, "n_updates": eq.n_updates}


#: a run counter: an integer in [0, 2⁶²]
Counter = Annotated[int, Meta(ge=0, le=2 ** 62)]


class CheckpointScalars(Table):
    """The scalar state of a checkpoint (attribute ``scalars``, JSON): every key present,
    counters integers in [0, 2⁶²], the rest finite numbers, the time ≥ 0 (s), the control one
    of the engine's."""

    t: describe(real(ge=0), 'simulated time (s)')
    step: Counter
    n_breaks: Counter
    n_binds: Counter
    next_phase: Counter
    n_unconverged: Counter
    last_iter: Counter
    n_refactor: Counter
    n_solves: Counter
    n_updates: Counter
    scale: describe(Finite, 'the rate scale s of the schedule')
    work: describe(Finite, 'work done by the boundary force (pN·μm)')
    max_residual: Finite
    wall_s: Finite
    force: describe(Finite, 'boundary force (pN)')
    d: describe(Finite, 'boundary displacement (μm)')
    last_dt: describe(Finite, 'last time step (s)')
    control: Literal["stress", "strain"]


def _check_scalars(sc, p: str) -> None:
    """``sc`` validated as :class:`CheckpointScalars`; InputError naming the file and key."""
    try:
        parse(CheckpointScalars, sc, "checkpoint scalars")
    except ConfigError as exc:
        raise InputError(f"{p}: {exc}") from None


def save_checkpoint(sim, path) -> str:
    """Write the complete state of ``sim`` to ``path`` atomically."""
    if getattr(sim, "custom_terms", False):
        raise InputError("a run with energy terms other than the network's Hookean ones cannot be "
                         "checkpointed: the checkpoint stores the network, not the laws")
    from semiflex import __version__
    from semiflex.h5safe import write_h5
    from semiflex.store import write_network_h5

    series = sim.series_arrays()
    events = sim.event_arrays()
    rng_state = record(sim.rng.bit_generator.state)

    run_meta = getattr(sim, "run_meta", None)
    run_meta_json = None if run_meta is None else record(dict(run_meta))

    def fill(f) -> None:
        a = f.attrs
        a["format"] = FORMAT
        a["format_version"] = VERSION
        a["semiflex_version"] = str(__version__)
        a["kinetics"] = record(sim.kinetics.to_dict())
        a["schedule"] = record(sim.schedule.to_dict())
        a["options"] = record(sim.options.to_dict())
        a["rng_state"] = rng_state
        a["seed"] = record(sim.seed)
        a["scalars"] = record(_scalars(sim))
        if run_meta_json is not None:
            a["run_meta"] = run_meta_json
        write_network_h5(f.create_group("network"), sim.network)
        for name, arr in (("x", sim.eq.x), ("active", sim.bonds.active.astype(np.int8)),
                          ("original", sim.original.astype(np.int8)), ("r0", sim.bonds.r0)):
            f.create_dataset(name, data=np.asarray(arr), fletcher32=True)
        for gname, cols in (("series", series), ("events", events)):
            g = f.create_group(gname)
            for k, v in cols.items():
                g.create_dataset(k, data=v, fletcher32=True)
        sg = f.create_group("snapshots")
        for j, snap in enumerate(sim.snapshots):
            h = sg.create_group(f"{j:06d}")
            h.attrs["meta"] = record({k: v for k, v in snap.items() if not isinstance(v, np.ndarray)})
            for k, v in snap.items():
                if isinstance(v, np.ndarray):
                    h.create_dataset(k, data=v, **({"fletcher32": True} if v.shape else {}))
        a["complete"] = True

    if sim.checkpoint_path is None:
        sim.checkpoint_path = os.fspath(path)
    # in memory, then plain file I/O: a full disk is an OutputError and the previous
    # checkpoint stays whole (semiflex.h5safe.write_h5)
    return write_h5(path, fill, libver=("v110", "latest"))


def read_checkpoint(path) -> dict:
    """The checked state of a checkpoint, as plain values (the engine rebuilds its simulation
    from it: :func:`semiflex.kinetics.engine.load_checkpoint`): ``kinetics`` (Kinetics),
    ``schedule`` and ``options`` (dicts for the engine's from_dict), ``scalars``, ``seed``,
    ``network``, ``x``, ``active``, ``original``, ``r0``, ``series``, ``events``,
    ``snapshots``, ``rng`` (Generator in its saved state), ``run_meta`` and ``path``.
    InputError for anything that is not a complete, consistent checkpoint of this version."""
    from semiflex.h5safe import check_header, open_h5_readonly
    from semiflex.kinetics.bell import Kinetics
    from semiflex.kinetics.results import SERIES_FIELDS, event_fields
    from semiflex.store import read_network_h5

    p = os.fspath(path)
    run_meta = None
    # a regular, self-contained HDF5 file (no external links/storage, no virtual datasets)
    with open_h5_readonly(p, "checkpoint") as f:
        try:
            check_header(f, p, fmt=FORMAT, versions=READ_VERSIONS, what="checkpoint", checksums_from=2)
            kin = Kinetics.from_dict(json.loads(f.attrs["kinetics"]))
            sched = json.loads(f.attrs["schedule"])
            opts = json.loads(f.attrs["options"])
            if not isinstance(sched, dict) or not isinstance(opts, dict):
                raise InputError(f"{p}: checkpoint attributes schedule and options must be JSON objects")
            sc = json.loads(f.attrs["scalars"])
            seed = json.loads(f.attrs["seed"])
            net = read_network_h5(f["network"], f"{p}:network")
            x = np.array(f["x"], float)
            active = np.array(f["active"]).astype(bool)
            original = np.array(f["original"]).astype(bool)
            r0 = np.array(f["r0"], float)
            series = {k: np.array(f["series"][k]) for k in SERIES_FIELDS}
            events = {k: np.array(f["events"][k]) for k in event_fields(net.box.dim)}
            snaps = []
            for key in sorted(f["snapshots"]):
                h = f["snapshots"][key]
                s = json.loads(h.attrs["meta"])
                for k in h:
                    s[k] = np.array(h[k])
                snaps.append(s)
            rng = np.random.default_rng()
            rng.bit_generator.state = json.loads(f.attrs["rng_state"])
            if "run_meta" in f.attrs:
                run_meta = json.loads(f.attrs["run_meta"])
                if not isinstance(run_meta, dict):
                    raise InputError(f"{p}: checkpoint attribute run_meta must be a JSON object")
        except (KeyError, ValueError, TypeError, OSError) as exc:
            raise InputError(f"{p}: corrupt checkpoint: {type(exc).__name__}: {exc}") from None
    _check_scalars(sc, p)
    for name, cols in (("series", series), ("events", events)):
        if len({np.shape(v) for v in cols.values()}) > 1 or any(np.ndim(v) != 1 for v in cols.values()):
            raise InputError(f"{p}: the {name} columns are not 1-D arrays of one length")
    if not np.all(np.isfinite(x)):
        raise InputError(f"{p}: x holds non-finite values")
    n = net.n_crosslinks
    central = net.crosslink_mode == "spring" and bool(np.any(net.xl_r0 != 0))  # rest lengths, not vectors
    if x.ndim != 1 or active.shape != (n,) or original.shape != (n,) or r0.shape != ((n,) if central else (n, net.box.dim)):
        raise InputError(f"{p}: checkpoint arrays do not match the network")
    return {"kinetics": kin, "schedule": sched, "options": opts, "scalars": sc, "seed": seed, "network": net,
            "x": x, "active": active, "original": original, "r0": r0, "series": series, "events": events,
            "snapshots": snaps, "rng": rng, "run_meta": run_meta, "path": p}
