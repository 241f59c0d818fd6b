"""Creep under a constant shear force, recovery after release, and the unloaded test (Ch. 6).

* :func:`run_creep` — apply the force F at t = 0 (elastic jump), hold it while crosslinks
  break and rebind (creep), release to F = 0 at ``t_release`` (elastic jump back) and
  record the recovery until ``t_end`` (Figs. 6.5, 6.7, 6.9).
* :func:`run_unloaded` — no load, a given initial bonded fraction (30 % in Fig. 6.4): the
  bonded fraction must approach p_on/(p_on + p_off).
* :func:`force_sweep` — one creep run per force (Figs. 6.5, 6.6, 6.8).

Each returns a frozen :class:`CreepResult` with the full record
(:class:`~semiflex.kinetics.results.KineticResult`) and the derived observables:

* ``elastic_strain``: the jump of γ when the load is applied (before any event);
* ``release_jump``: the jump back when it is removed;
* ``creep_rate`` v: slope of a least-squares line γ(t) over the creep regime, the part
  [t0 + fit_from·T, t0 + T] of the loading window of length T (default the second half);
* Δx_c = v·T, the creep deformation (Sec. 6.3.2: "the product of creep velocity v and
  simulation time T"), in strain (``creep_strain``) and as top-boundary displacement
  (``dx_c``, μm = strain × L_y); ``creep_strain_measured`` = γ(release⁻) − γ(0⁺);
* Δx_f, the residual plastic deformation after unloading and relaxation: γ averaged over
  the last ``tail`` fraction of the recovery window (``residual_strain``, ``dx_f`` μm);
* ``recovery_ratio`` = Δx_f/Δx_c (Fig. 6.8), ``original_at_release`` = fraction of the
  initial crosslinks never broken at the release (Fig. 6.7);
* time-averaged bonded fractions over the second half of the run and of the loading window.

Times are in simulation-time units (the unit of 1/p_off), strains dimensionless, forces pN.

What the configured force F means is ``force_definition`` (:data:`FORCE_DEFINITIONS`):
``"boundary"`` (default) — F is the total shear force on the top boundary, work F·d (6.8),
stress σ = F/L_x; ``"strain_conjugate"`` — F is conjugate to the strain, work F·γ, so the
physical boundary force is F/L_y (σ = F/A). Every result reports the physical
``boundary_force`` as well as ``force`` in the configured sense (docs/results_ch6_reading.md
measures both readings against the dissertation's statements).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from typing import Annotated, Literal, Optional

from semiflex.driver import Driver, Each
from semiflex.errors import ConfigError, InputError
from semiflex.jsonio import canonical, digest
from semiflex.kinetics.bell import SCHEMES, Kinetics
from semiflex.kinetics.engine import ORDERINGS, EngineOptions, LabileSimulation, Schedule
from semiflex.kinetics.equilibrium import BORDERS
from semiflex.kinetics.equilibrium import METHODS as EQ_METHODS
from semiflex.schema import Finite, Meta, Positive, PositiveInt, Table, describe, dump, parse, real
from semiflex.kinetics.results import KineticResult

__all__ = ["CreepConfig", "CreepResult", "run_creep", "run_unloaded", "force_sweep", "resume",
           "creep_summary", "load_creep_config", "creep_config_from_dict", "analyse", "creep_config_hash"]

CREEP_TABLE = "creep"
FORCE_DEFINITIONS = ("boundary", "strain_conjugate")


def boundary_force(force: float, force_definition: str, Ly: float) -> float:
    """The physical total shear force on the top boundary, pN, of a configured force F:
    F itself (``"boundary"``: work F·d) or F/L_y (``"strain_conjugate"``: work F·γ, γ = d/L_y)."""
    if force_definition not in FORCE_DEFINITIONS:
        raise InputError(f"creep.force_definition must be one of {FORCE_DEFINITIONS}, got {force_definition!r}")
    return float(force) if force_definition == "boundary" else float(force) / float(Ly)


# ============================================================================ configuration
@dataclass(frozen=True)
class CreepConfig:
    """The ``[creep]`` table of a configuration (all optional; defaults of Sec. 6.2.3).

    force : shear force, pN, in the sense of ``force_definition`` ("boundary": the total
    force on the top boundary; "strain_conjugate": conjugate to γ, boundary force F/L_y).
    t_release : when it is removed (None =
    never). t_end : end of the run. bonded_fraction : initial fraction of bonded sites.
    seed : seed of the kinetic random generator (default: the network seed).
    forces : forces of a sweep. fit_from : start of the creep-rate fit as a fraction of the
    loading window. kinetics, options : see :class:`Kinetics`, :class:`EngineOptions`.
    """

    force: float = 10.0
    t_release: float | None = None
    t_end: float = 20.0
    bonded_fraction: float = 0.8
    seed: int | None = None
    forces: tuple[float, ...] = ()
    fit_from: float = 0.5
    tail: float = 0.1
    force_definition: str = "boundary"
    kinetics: Kinetics = Kinetics()
    options: EngineOptions = EngineOptions()

    def __post_init__(self) -> None:
        from semiflex import limits  # the stated range of a force (docs/formats.md)

        limits.check("force", self.force, "creep.force")
        for f in self.forces:
            limits.check("force", f, "creep.forces")
        if self.t_release is not None and not (0 < self.t_release < self.t_end):
            raise InputError(f"creep.t_release must lie in (0, t_end), got {self.t_release}")
        if not (self.t_end > 0):
            raise InputError(f"creep.t_end must be positive, got {self.t_end}")
        if not (0 <= self.bonded_fraction <= 1):
            raise InputError(f"creep.bonded_fraction must lie in [0, 1], got {self.bonded_fraction}")
        if not (0 <= self.fit_from < 1) or not (0 < self.tail <= 1):
            raise InputError("creep.fit_from must lie in [0, 1) and creep.tail in (0, 1]")
        if self.force_definition not in FORCE_DEFINITIONS:
            raise InputError(f"creep.force_definition must be one of {FORCE_DEFINITIONS}, "
                             f"got {self.force_definition!r}")
        object.__setattr__(self, "forces", tuple(float(f) for f in self.forces))

    def schedule(self, force: float | None = None, Ly: float = 1.0) -> Schedule:
        """The load schedule in physical boundary forces (pN) for a box of height ``Ly`` μm."""
        f = self.force if force is None else force
        return Schedule.creep(boundary_force(f, self.force_definition, Ly), self.t_release, self.t_end)


# ----------------------------------------------------------------------------- the [creep] schema
class CreepKineticsTable(Table):
    """``[creep.kinetics]``: Bell's law and the time-stepping scheme (:class:`Kinetics`)."""

    p_off: describe(Optional[Positive], 'unloaded unbinding rate, per unit simulation time') = None
    p_on: describe(Optional[Positive], 'rebinding rate of an open site, per unit simulation time') = None
    delta: describe(Optional[real(ge=0)], 'Bell distance δ, μm') = None
    kBT: describe(Optional[Positive], 'thermal energy, pN·μm') = None
    scheme: describe(Optional[Literal[SCHEMES]], 'dissertation (Sec. 6.2.3) or gillespie (Sec. 7.2)') = None
    window: describe(Optional[Annotated[list[Positive], Meta(min_length=2, max_length=2)]], '[lo, hi] expected unbinding events per step of the dissertation scheme') = None
    target: describe(Optional[Positive], 'expected events per step after a rescaling') = None
    count: describe(Optional[Literal['off', 'all']], 'what the window counts') = None
    max_force: describe(Optional[Positive], 'forces above this are clipped in the exponential, pN') = None


class CreepSolverTable(Table):
    """``[creep.solver]``: numerical options of the re-equilibration (:class:`EngineOptions`)."""

    method: describe(Optional[Literal[EQ_METHODS]], 're-equilibration after an event') = None
    border: describe(Optional[Literal[BORDERS]], 'stress control: bordered factor or Schur complement') = None
    ordering: describe(Optional[Literal[ORDERINGS]], 'CHOLMOD fill-reducing ordering') = None
    shift: describe(Optional[Positive], 'regularisation ε relative to the median diagonal of the stiffness') = None
    tol: describe(Optional[Positive], 'equilibrium tolerance relative to k_BT/δ') = None
    refactor_every: describe(Optional[PositiveInt], 'steps between fresh factorisations') = None
    record_every: describe(Optional[PositiveInt], 'keep every n-th step of the time series') = None
    checkpoint_every: describe(Optional[Annotated[int, Meta(ge=0)]], 'steps between checkpoints; 0 never') = None
    snapshot_breaks: describe(Optional[list[Annotated[int, Meta(ge=0)]]], 'unbinding-event ordinals whose force-change field is stored') = None
    max_strain: describe(Optional[Positive], '|γ| above which the run stops as yielded') = None


class CreepTable(Table):
    """``[creep]``: creep and recovery with labile crosslinks (:class:`CreepConfig`); every key
    optional, the defaults are those of Sec. 6.2.3."""

    force: describe(Optional[Finite], 'shear force, pN, in the sense of force_definition') = None
    t_release: describe(Optional[Positive], 'when the force is removed (absent: never)') = None
    t_end: describe(Optional[Positive], 'end of the run') = None
    bonded_fraction: describe(Optional[real(ge=0, le=1)], 'initial fraction of bonded sites') = None
    seed: describe(Optional[Annotated[int, Meta(ge=0, le=2 ** 63 - 1)]], 'seed of the kinetic random generator (default: the network seed)') = None
    forces: describe(Optional[list[Finite]], 'forces of a sweep, pN') = None
    fit_from: describe(Optional[Annotated[float, Meta(ge=0, lt=1)]], 'start of the creep-rate fit, fraction of the loading window') = None
    tail: describe(Optional[Annotated[float, Meta(gt=0, le=1)]], 'tail fraction averaged for final values') = None
    force_definition: describe(Optional[Literal[FORCE_DEFINITIONS]], 'boundary (work F·d) or strain_conjugate (work F·γ)') = None
    kinetics: CreepKineticsTable = CreepKineticsTable()
    solver: CreepSolverTable = CreepSolverTable()


def creep_config_from_dict(d: dict, default_seed: int = 0) -> CreepConfig:
    """Validate a ``[creep]`` table (:class:`CreepTable`, strict; ConfigError) and build the
    :class:`CreepConfig` (whose constructors check the physical ranges)."""
    t = parse(CreepTable, d, CREEP_TABLE)
    kw = dump(t, exclude_none=True, exclude={"kinetics", "solver"})
    if "forces" in kw:
        kw["forces"] = tuple(kw["forces"])
    kw.setdefault("seed", default_seed)
    kd = dump(t.kinetics, exclude_none=True)
    if "window" in kd:
        kd["window"] = tuple(kd["window"])
    sd = dump(t.solver, exclude_none=True)
    if "snapshot_breaks" in sd:
        sd["snapshot_breaks"] = tuple(sd["snapshot_breaks"])
    try:
        return CreepConfig(kinetics=Kinetics(**kd), options=EngineOptions(**sd), **kw)
    except InputError as exc:
        raise ConfigError(f"[{CREEP_TABLE}]: {exc}") from None


def load_creep_config(path):
    """Read a creep TOML file: returns (NetworkSpec, CreepConfig, raw document).

    The network tables are validated by :func:`semiflex.config.spec_from_dict`, the
    ``[creep]`` table by :func:`creep_config_from_dict`."""
    from semiflex.config import read_toml, spec_from_dict

    p = Path(path)
    doc = read_toml(p, "config")
    net_doc = {k: v for k, v in doc.items() if k != CREEP_TABLE}
    try:
        spec = spec_from_dict(net_doc)
        cfg = creep_config_from_dict(doc.get(CREEP_TABLE, {}), default_seed=spec.seed)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    if spec.crosslinks.mode != "spring":
        raise ConfigError(f"{p}: labile crosslinks need [crosslinks] mode = \"spring\"")
    return spec, cfg, doc


# ============================================================================ results
@dataclass(frozen=True)
class CreepResult:
    """A creep (or unloaded) run with its derived observables (module docstring)."""

    record: KineticResult = field(repr=False)
    force: float
    yielded: bool
    t_release: float | None
    t_end: float
    Ly: float
    elastic_strain: float
    release_jump: float
    creep_rate: float
    creep_fit: tuple
    creep_strain: float
    creep_strain_measured: float
    residual_strain: float
    recovery_ratio: float
    original_at_release: float
    bonded_fraction_mean: float
    bonded_fraction_mean_loaded: float
    bonded_fraction_final: float
    strain_final: float
    boundary_force: float = float("nan")
    force_definition: str = "boundary"

    @property
    def dx_c(self) -> float:
        """Δx_c = v·T as a top-boundary displacement, μm."""
        return self.creep_strain * self.Ly

    @property
    def dx_f(self) -> float:
        """Δx_f, residual top-boundary displacement after recovery, μm."""
        return self.residual_strain * self.Ly

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "record"}
        d["dx_c"], d["dx_f"] = self.dx_c, self.dx_f
        return d


def _at(t, y, t0, side):
    """y just before (side='before') or just after (side='after') the jump at t0."""
    i = np.flatnonzero(np.isclose(t, t0, rtol=0, atol=1e-12 * max(1.0, abs(t0))))
    if i.size == 0:
        j = int(np.searchsorted(t, t0))
        return float(y[min(j, y.size - 1)])
    return float(y[i[0]] if side == "before" else y[i[-1]])


def analyse(rec: KineticResult, *, fit_from: float = 0.5, tail: float = 0.1,
            force_definition: str = "boundary") -> CreepResult:
    """Derived observables of a creep record (module docstring). The record's schedule holds
    physical boundary forces; ``force`` is reported in the sense of ``force_definition``."""
    sched = rec.schedule
    phases = sched["phases"]
    f_b = float(phases[0]["value"]) if phases[0]["control"] == "stress" else float("nan")
    force = f_b / boundary_force(1.0, force_definition, float(rec.box[1]))
    t_rel = float(phases[1]["t"]) if len(phases) > 1 else None
    t_end = float(sched["t_end"])
    t = rec.t
    g = rec.gamma
    Ly = float(rec.box[1])
    nan = float("nan")
    if rec.yielded and t.size:
        # the last record is the state at which |γ| passed max_strain: no equilibrium (its
        # re-equilibration is let fail, engine._require_converged), so no strain derived from it
        t, g = t[:-1], g[:-1]
    loaded = t.size and np.count_nonzero(np.isclose(t, 0.0, rtol=0, atol=1e-12)) >= 2  # before and after
    el = _at(t, g, 0.0, "after") - _at(t, g, 0.0, "before") if loaded else nan
    t_load_end = min(t_rel if t_rel is not None else t_end, float(t[-1]) if t.size else t_end)
    T = t_load_end
    lo = fit_from * T
    sel = (t >= lo) & (t <= t_load_end)
    if t_rel is not None:
        sel &= ~np.isclose(t, t_rel, rtol=0, atol=1e-12 * max(1.0, t_rel))
    sel &= t > 0
    if sel.sum() >= 3 and np.ptp(t[sel]) > 0:
        A = np.stack([t[sel], np.ones(int(sel.sum()))], axis=1)
        (v, c), *_ = np.linalg.lstsq(A, g[sel], rcond=None)
        v, c = float(v), float(c)
    else:
        v, c = float("nan"), float("nan")
    creep_strain = v * T
    released = t_rel is not None and t.size and float(t[-1]) >= t_rel and not rec.yielded
    if released:
        g_before = _at(t, g, t_rel, "before")
        g_after = _at(t, g, t_rel, "after")
        rj = g_before - g_after
        creep_meas = g_before - _at(t, g, 0.0, "after")
        rec_sel = t >= t_end - tail * (t_end - t_rel)
        resid = rec.time_average("gamma", t_end - tail * (t_end - t_rel), t_end) if rec_sel.any() else float("nan")
        i_rel = int(np.flatnonzero(t <= t_rel)[-1])
        orig = float(rec.original_fraction[i_rel])
        ratio = resid / creep_strain if creep_strain else float("nan")
    else:
        rj, resid, ratio = float("nan"), float("nan"), float("nan")
        creep_meas = (float(g[-1]) - _at(t, g, 0.0, "after")) if loaded else nan
        # a release that did not happen (the run yielded or was stopped before it) has no
        # fraction at release; without a release scheduled it is that at the end of the load
        orig = float(rec.original_fraction[-1]) if (t.size and t_rel is None) else nan
    bf_loaded = rec.time_average("bonded_fraction", 0.5 * t_load_end, t_load_end) if t.size else float("nan")
    return CreepResult(
        record=rec, force=force, yielded=bool(rec.yielded), t_release=t_rel, t_end=t_end, Ly=Ly, elastic_strain=float(el),
        release_jump=float(rj), creep_rate=v, creep_fit=(float(lo), float(t_load_end), v, c),
        creep_strain=float(creep_strain), creep_strain_measured=float(creep_meas),
        residual_strain=float(resid), recovery_ratio=float(ratio), original_at_release=orig,
        bonded_fraction_mean=rec.time_average("bonded_fraction") if t.size else float("nan"),
        bonded_fraction_mean_loaded=bf_loaded,
        bonded_fraction_final=float(rec.bonded_fraction[-1]) if t.size else float("nan"),
        strain_final=float(g[-1]) if (t.size and not rec.yielded) else nan, boundary_force=f_b,
        force_definition=force_definition)


# ============================================================================ running
def _simulation(net, cfg: CreepConfig, force: float, *, checkpoint=None, bonded_fraction=None):
    sim = LabileSimulation.create(net, cfg.kinetics, cfg.schedule(force, Ly=net.box.Ly),
                                  bonded_fraction=cfg.bonded_fraction if bonded_fraction is None else bonded_fraction,
                                  seed=cfg.seed if cfg.seed is not None else 0, options=cfg.options)
    if checkpoint is not None:
        sim.checkpoint_path = os.fspath(checkpoint)
    return sim


def run_creep(net, cfg: CreepConfig | None = None, *, force: float | None = None, checkpoint=None,
              progress=None, max_steps: int | None = None, config_hash: str | None = None,
              **overrides) -> CreepResult:
    """Creep (and recovery, if ``t_release`` is set) of ``net`` under ``force`` pN.

    ``overrides`` replace fields of ``cfg`` (e.g. ``t_release=..``, ``seed=..``).
    ``checkpoint``: path of the checkpoint file written every
    ``cfg.options.checkpoint_every`` steps (resume with :func:`resume`).
    ``config_hash`` (:func:`creep_config_hash`) is stored in every checkpoint, so that
    :func:`resume` can refuse a checkpoint made from another configuration.
    ``progress`` (:mod:`semiflex.progress`): stage ``"kinetics"`` after every event or step
    (:meth:`~semiflex.kinetics.engine.LabileSimulation.run`).
    """
    cfg = replace(cfg or CreepConfig(), **overrides)
    f = cfg.force if force is None else float(force)
    sim = _simulation(net, cfg, f, checkpoint=checkpoint)
    sim.run_meta = {"force_definition": cfg.force_definition, "provenance": _provenance(sim)}
    if config_hash is not None:
        sim.run_meta["config_hash"] = str(config_hash)
    sim.run(max_steps=max_steps, progress=progress)
    return analyse(sim.result(), fit_from=cfg.fit_from, tail=cfg.tail, force_definition=cfg.force_definition)


def _provenance(sim) -> dict:
    """What computes this run (semiflex.provenance): the code identity, the linear solver and
    the re-equilibration method (CHOLMOD factor updates, PCG or refactorisation: the
    algorithm depends on what is installed)."""
    from semiflex.provenance import provenance

    eq = sim.eq
    return provenance(eq.backend, equilibration=eq.method)


def _check_same_code(checkpoint, sim) -> None:
    """Refuse to continue a trajectory with other code or another solver than began it: the
    result would be neither run (checkpoints record provenance since this check exists)."""
    stored = (getattr(sim, "run_meta", None) or {}).get("provenance")
    if not isinstance(stored, dict):
        raise InputError(f"{checkpoint}: the checkpoint records no provenance (written by an older "
                         f"semiflex), so it cannot be checked that the same code continues it; start "
                         f"over (semiflex creep --restart)")
    now = _provenance(sim)
    for key, what in (("code_sha256", "semiflex code"), ("linear_solver", "linear solver"),
                      ("equilibration", "re-equilibration method")):
        if stored.get(key) != now.get(key):
            raise InputError(f"{checkpoint}: the checkpoint was computed with a different {what} "
                             f"({str(stored.get(key))[:40]} against {str(now.get(key))[:40]} now): "
                             f"continuing would mix two algorithms in one trajectory; start over with "
                             f"--restart")


#: the TOML tables and keys that build the network (a 3D one: ``dim`` and ``[rods]``, the
#: capture distance and order; a lattice: ``[lattice]``). A planar random network's documents
#: have none of the last three, so its hash is what it was before they were added
NETWORK_TABLES = ("seed", "box", "species", "crosslinks", "discretization", "dim", "rods", "lattice")


def creep_config_hash(doc: dict, cfg: CreepConfig, force: float | None = None) -> str:
    """SHA-256 (hex) of what determines a creep run's trajectory: the network tables of the
    TOML document ``doc`` as written (:data:`NETWORK_TABLES`; an edit of them counts as a
    change even where it builds the same network) and the effective creep parameters —
    ``force`` (e.g. ``--force``, default ``cfg.force``), ``t_release``, ``t_end``,
    ``bonded_fraction``, the kinetic ``seed`` and the ``kinetics`` and ``solver`` tables with
    their defaults. Not included: ``forces``, ``fit_from`` and ``tail``, which do not change
    the run (only how its record is analysed or which forces a sweep uses)."""
    net_part = {k: doc[k] for k in NETWORK_TABLES if k in doc}
    creep_part = {"force": cfg.force if force is None else float(force), "t_release": cfg.t_release,
                  "t_end": cfg.t_end, "bonded_fraction": cfg.bonded_fraction,
                  "seed": cfg.seed if cfg.seed is not None else 0,
                  "kinetics": cfg.kinetics.to_dict(), "options": cfg.options.to_dict()}
    if cfg.force_definition != "boundary":  # (absent = the default: earlier hashes stay valid)
        creep_part["force_definition"] = cfg.force_definition
    return digest({"network": canonical(net_part), "creep": canonical(creep_part), "v": 1})


def resume(checkpoint, *, progress=None, max_steps: int | None = None, fit_from: float = 0.5,
           tail: float = 0.1, config_hash: str | None = None) -> CreepResult:
    """Continue a run from its checkpoint to the end of its schedule.

    With ``config_hash`` (:func:`creep_config_hash` of the configuration the caller means),
    a checkpoint made from another configuration — or one that records no hash — is
    refused with InputError before anything runs: continuing it would report the old run."""
    from semiflex.kinetics.engine import load_checkpoint

    sim = load_checkpoint(checkpoint)
    _check_same_code(checkpoint, sim)
    if config_hash is not None:
        stored = (getattr(sim, "run_meta", None) or {}).get("config_hash")
        if stored is None:
            raise InputError(f"{checkpoint}: the checkpoint records no configuration hash (written by "
                             f"an older semiflex?), so it cannot be checked against the configuration; "
                             f"start over (semiflex creep --restart)")
        if stored != config_hash:
            raise InputError(f"{checkpoint}: the checkpoint was made from a different configuration "
                             f"(hash {str(stored)[:12]}…, the configuration and options now give "
                             f"{config_hash[:12]}…): resuming would continue the old run. Start over with "
                             f"--restart, or restore the configuration the checkpoint was made from")
    sim.run(max_steps=max_steps, progress=progress)
    fdef = (getattr(sim, "run_meta", None) or {}).get("force_definition", "boundary")
    return analyse(sim.result(), fit_from=fit_from, tail=tail, force_definition=fdef)


def run_unloaded(net, cfg: CreepConfig | None = None, *, bonded_fraction: float = 0.3, t_end: float | None = None,
                 progress=None, **overrides) -> CreepResult:
    """No load from a given initial bonded fraction (Fig. 6.4)."""
    cfg = replace(cfg or CreepConfig(), force=0.0, t_release=None, bonded_fraction=bonded_fraction,
                  **({"t_end": t_end} if t_end is not None else {}), **overrides)
    sim = _simulation(net, cfg, 0.0)
    sim.run(progress=progress)
    return analyse(sim.result(), fit_from=cfg.fit_from, tail=cfg.tail, force_definition=cfg.force_definition)


def force_sweep(net, forces, cfg: CreepConfig | None = None, *, progress=None, **overrides) -> tuple[CreepResult, ...]:
    """One creep run per force, same network, same kinetic seed."""
    cfg = replace(cfg or CreepConfig(), **overrides)
    sweep = Each(forces, lambda f: run_creep(net, cfg, force=f, progress=progress))
    Driver(sweep).run()
    return tuple(sweep.results)


# ============================================================================ summary
def creep_summary(res: CreepResult, wall_s: float | None = None) -> dict:
    """The JSON summary of a run (for the CLI)."""
    rec = res.record
    wall = rec.wall_s if wall_s is None else float(wall_s)
    ev = rec.events_total
    kin = rec.kinetics
    return {
        "events": ev, "steps": rec.steps, "n_breaks": rec.n_breaks, "n_binds": rec.n_binds,
        "sim_time": rec.t_final, "scheme": kin["scheme"], "p_on": kin["p_on"], "p_off": kin["p_off"],
        "delta": kin["delta"], "kBT": kin["kBT"], "bonded_fraction_unloaded": kin["p_on"] / (kin["p_on"] + kin["p_off"]),
        "force": res.force, "force_definition": res.force_definition, "boundary_force_pN": res.boundary_force,
        "t_release": res.t_release, "t_end": res.t_end, "n_sites": rec.n_sites,
        "n_filaments": rec.n_filaments, "strain_final": res.strain_final,
        "bonded_fraction_initial": float(rec.bonded_fraction[0]) if rec.t.size else None,
        "bonded_fraction_final": res.bonded_fraction_final, "bonded_fraction_mean": res.bonded_fraction_mean,
        "bonded_fraction_mean_loaded": res.bonded_fraction_mean_loaded,
        "elastic_strain": res.elastic_strain, "release_jump": res.release_jump,
        "creep_rate": res.creep_rate, "creep_strain": res.creep_strain, "dx_c": res.dx_c,
        "creep_strain_measured": res.creep_strain_measured, "residual_strain": res.residual_strain,
        "dx_f": res.dx_f, "recovery_ratio": res.recovery_ratio, "original_at_release": res.original_at_release,
        "yielded": rec.yielded, "n_unconverged": rec.n_unconverged, "max_residual_pN": rec.max_residual,
        # whether the run reached t_end (not stopped by --max-steps or by yielding)
        "complete": bool(rec.t.size and rec.t_final >= res.t_end * (1 - 1e-12) and not rec.yielded),
        "n_refactor": rec.n_refactor, "n_solves": rec.n_solves, "wall_s": wall,
        "events_per_s": ev / wall if wall > 0 else None, "seed": rec.seed,
        "provenance": rec.provenance,
    }
