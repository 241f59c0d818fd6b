"""Breaking and rebinding of labile crosslinks with re-equilibration (Sec. 6.2.3, 7.2).

A :class:`LabileSimulation` holds a spring network whose every crossing is a *site*
(bonded or open), the mechanical state (node displacements x and the boundary
displacement d = γ L_y), a load :class:`Schedule` (stress or strain control, piecewise
constant in time), the random generator, and the recorded observables. Two schemes:

``"dissertation"`` (Sec. 6.2.3) — discrete steps. Before each step the unbinding
probability of every bonded site is p_i = s·p_off·exp(f_i δ/k_BT) (6.13) and the rebinding
probability of every open site is s·p_on (6.14). The common scale s (the prefactors
p0 = s·p_off and p_f = s·p_on keep their ratio) is kept from step to step while the
expected number of unbinding events Σ p_i stays in the window (0.5, 1.5); when it leaves,
s is reset so that Σ p_i = 1. One uniform number per site decides (p < p_i breaks a bonded
site, p < s·p_on rebinds an open one, with zero initial spring force); then the network is
re-equilibrated once. **Time**: p_off and p_on are rates per unit simulation time, so a
step with scale s covers Δt = s (per-step probability = rate × Δt; in the limit of small
steps this is the same Markov process as the event-driven scheme). s is also capped so
that no probability exceeds 1, and shortened to land exactly on a load change.

``"gillespie"`` (Sec. 7.2) — event-driven kinetic Monte Carlo in continuous time with the
rates k_off,i = p_off exp(f_i δ/k_BT) and k_on = p_on: the waiting time is exponential with
the total rate R, the event is drawn ∝ its rate, the network is re-equilibrated and all
rates are recomputed from the new forces. A load change at t_c interrupts the waiting
time (memoryless): t jumps to t_c, the load changes, the network relaxes (elastic jump),
and a new waiting time is drawn.

Re-equilibration reuses one factorisation (:class:`~semiflex.kinetics.equilibrium.Equilibrator`);
it is rebuilt at the current state every ``refactor_every`` steps (and whenever the Newton
residual stops dropping). Checkpoints are written only at those rebuild boundaries, where
the solver state is fresh in both an uninterrupted and a resumed run, so a resumed run
reproduces the uninterrupted trajectory bit for bit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from semiflex.energy.model import EnergyModel, affine
from semiflex.errors import ConvergenceError, InputError, NumericalError
from semiflex.kinetics.bell import Kinetics
from semiflex.kinetics.bonds import Bonds
from semiflex.kinetics.equilibrium import Equilibrator
from semiflex.kinetics.results import EVENT_FIELDS, SERIES_FIELDS, event_fields  # the record's columns
from semiflex.driver import Driver
from semiflex.progress import ProgressCallback, report
from semiflex.solve.linalg import SHIFT as _SHIFT

__all__ = ["Phase", "Schedule", "EngineOptions", "LabileSimulation", "SERIES_FIELDS", "EVENT_FIELDS",
           "load_checkpoint"]

BREAK, BIND = -1, 1
_CONTROL_CODE = {"stress": 0, "strain": 1}


@dataclass(frozen=True)
class Phase:
    """From time ``t`` on, apply ``value``: a shear force (pN) under ``control="stress"``
    or a shear strain under ``control="strain"``."""

    t: float
    control: str = "stress"
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.control not in _CONTROL_CODE:
            raise InputError(f"phase control must be 'stress' or 'strain', got {self.control!r}")
        for name in ("t", "value"):
            v = float(getattr(self, name))
            if not np.isfinite(v):
                raise InputError(f"phase {name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        if self.t < 0:
            raise InputError(f"phase start time must be ≥ 0, got {self.t}")

    def to_dict(self) -> dict:
        return {"t": self.t, "control": self.control, "value": self.value}


@dataclass(frozen=True)
class Schedule:
    """Piecewise-constant load: ``phases`` sorted by start time (the first starts at t = 0),
    run until ``t_end``."""

    phases: tuple[Phase, ...]
    t_end: float

    def __post_init__(self) -> None:
        ph = tuple(p if isinstance(p, Phase) else Phase(**p) for p in self.phases)
        object.__setattr__(self, "phases", ph)
        if not ph:
            raise InputError("a schedule needs at least one phase")
        if ph[0].t != 0.0:
            raise InputError(f"the first phase must start at t = 0, got {ph[0].t}")
        if any(b.t <= a.t for a, b in zip(ph, ph[1:])):
            raise InputError("schedule phases must have strictly increasing start times")
        t_end = float(self.t_end)
        if not (np.isfinite(t_end) and t_end > ph[-1].t):
            raise InputError(f"t_end must be after the last phase start, got {self.t_end}")
        object.__setattr__(self, "t_end", t_end)

    @classmethod
    def creep(cls, force: float, t_release: float | None, t_end: float) -> "Schedule":
        """Load with ``force`` at t = 0, release to F = 0 at ``t_release`` (None: never)."""
        ph = [Phase(0.0, "stress", force)]
        if t_release is not None:
            ph.append(Phase(t_release, "stress", 0.0))
        return cls(tuple(ph), t_end)

    def to_dict(self) -> dict:
        return {"phases": [p.to_dict() for p in self.phases], "t_end": self.t_end}

    @classmethod
    def from_dict(cls, d: dict) -> "Schedule":
        return cls(tuple(Phase(**p) for p in d["phases"]), d["t_end"])


ORDERINGS = ("default", "natural", "amd", "metis", "nesdis", "colamd", "best")  # CHOLMOD's


@dataclass(frozen=True)
class EngineOptions:
    """Numerical options (none changes the physics beyond the tolerance).

    method, border, ordering, shift : of the :class:`Equilibrator`.
    tol : equilibrium tolerance relative to k_BT/δ (residual forces < tol·k_BT/δ pN). A force
        error ε changes a Bell rate by exp(εδ/k_BT) ≈ 1 + tol, so the default 1e-5 keeps every
        rate to 1e-5 relative, far below the sampling noise of any run (measured: the default
        40 000-step creep run gives the same 85 575 events and simulated time to all digits
        at 1e-5 and 1e-6, strain equal to 5e-9 relative, in 281 s instead of 341 s).
    refactor_every : rebuild the factorisation every this many steps (and checkpoint only
        at these boundaries).
    record_every : keep every n-th step of the time series (load changes and the end are
        always kept). events are always logged.
    checkpoint_every : write a checkpoint every this many steps (rounded up to a multiple
        of refactor_every); 0 = never.
    snapshot_breaks : unbinding-event ordinals (0-based) at which the whole field of
        crosslink force changes is stored (Fig. 6.12).
    max_strain : the run stops (``yielded``) when |γ| exceeds this: under a constant force
        a network that has lost rigidity has no equilibrium and flows without bound.
    """

    method: str = "auto"
    border: str = "factor"
    ordering: str = "nesdis"
    shift: float = _SHIFT.regularise  # the shift policy's zero-mode regulariser (1e-10 × the median diagonal)
    tol: float = 1e-5
    refactor_every: int = 256
    record_every: int = 1
    checkpoint_every: int = 0
    snapshot_breaks: tuple[int, ...] = ()
    max_strain: float = 1.0

    def __post_init__(self) -> None:
        if not (self.max_strain > 0):
            raise InputError(f"max_strain must be positive, got {self.max_strain}")
        if self.ordering not in ORDERINGS:
            raise InputError(f"ordering must be one of {ORDERINGS}, got {self.ordering!r}")
        for name in ("tol", "shift"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v!r}")
        for name in ("refactor_every", "record_every"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if int(self.checkpoint_every) < 0:
            raise InputError(f"checkpoint_every must be ≥ 0, got {self.checkpoint_every}")
        object.__setattr__(self, "snapshot_breaks", tuple(int(i) for i in self.snapshot_breaks))
        if any(i < 0 for i in self.snapshot_breaks):
            raise InputError(f"snapshot_breaks are event ordinals ≥ 0, got {self.snapshot_breaks}")

    @property
    def checkpoint_interval(self) -> int:
        c, r = int(self.checkpoint_every), int(self.refactor_every)
        return 0 if c == 0 else r * ((c + r - 1) // r)

    def to_dict(self) -> dict:
        return {"method": self.method, "border": self.border, "ordering": self.ordering,
                "shift": self.shift, "tol": self.tol, "refactor_every": int(self.refactor_every),
                "record_every": int(self.record_every), "checkpoint_every": int(self.checkpoint_every),
                "snapshot_breaks": list(self.snapshot_breaks), "max_strain": self.max_strain}

    @classmethod
    def from_dict(cls, d: dict) -> "EngineOptions":
        kw = dict(d)
        kw["snapshot_breaks"] = tuple(kw.get("snapshot_breaks", ()))
        return cls(**kw)


def _site_geometry(net):
    """Reference position of the first attachment point of every site and the segment
    nodes/weights of that end."""
    nodes, d0, _ = net.segments
    seg = net.xl_segments[:, 0]
    xi = net.xl_frac[:, 0]
    ref = net.positions[nodes[seg, 0]] + xi[:, None] * d0[seg]
    return ref, nodes[seg], np.stack([1.0 - xi, xi], axis=1)


#: the largest rebinding probability p_on·Δt of one step of the dissertation scheme. With the
#: default rates it binds only where fewer than about 80 sites are bonded (p_on·Δt = 4/N_bonded at
#: one expected unbinding per step); the scheme's probabilities are first order in Δt
MAX_BIND_PROBABILITY = 0.05


class LabileSimulation:
    """A spring network with labile crosslinks under a load schedule (module docstring).

    Build with :meth:`create`; advance with :meth:`run`; :meth:`result` freezes the record.
    Checkpoints: :func:`semiflex.kinetics.checkpoint.save_checkpoint` /
    :func:`load_checkpoint`.
    """

    def __init__(self, net, kinetics: Kinetics, schedule: Schedule, options: EngineOptions,
                 rng: np.random.Generator, active: np.ndarray, original: np.ndarray,
                 r0: np.ndarray | None = None, seed=None, terms=None):
        if net.crosslink_mode != "spring":
            raise InputError("labile crosslinks need a spring network (crosslinks.mode = 'spring')")
        self.network = net
        self.kinetics = kinetics
        self.schedule = schedule
        self.options = options
        self.rng = rng
        self.seed = seed
        # terms: the network's energy terms with another law for the filaments (e.g.
        # semiflex.energy.entropic.entropic_terms); None = network_terms (Hookean). A checkpoint
        # stores the network, not the laws, so a run with other terms cannot be checkpointed
        self.custom_terms = terms is not None
        self.bonds = Bonds(EnergyModel(net, terms), active=active, r0=r0)
        self.original = np.array(original, bool)
        p0 = schedule.phases[0]
        # unloaded until the first phase is applied (so its elastic jump is recorded)
        self.eq = Equilibrator(self.bonds, control=p0.control, force=0.0, gamma=0.0,
                               method=options.method, border=options.border, tol=options.tol,
                               f_unit=kinetics.f_beta if np.isfinite(kinetics.f_beta) else 1.0,
                               shift=options.shift, ordering=options.ordering)
        self.t = 0.0
        self.step = 0
        self.n_breaks = 0
        self.n_binds = 0
        self.scale = 0.0  # dissertation scheme: current s (0 = not yet set)
        self.next_phase = 0  # index of the next phase to apply
        self.work = 0.0
        self.n_unconverged = 0
        self.max_residual = 0.0
        self.wall_s = 0.0
        self.checkpoint_path = None
        self._series: list[tuple] = []
        self._events: list[tuple] = []
        self.snapshots: list[dict] = []
        self._last_iter = 0
        self._last_dt = 0.0
        self._geom = _site_geometry(net)
        self._dof_map = self.bonds.dof_map
        self._boundary = -1  # step of the last refactorisation boundary handled
        self._loaded_at = -1  # step of the checkpoint this object was loaded from
        self._saved_at = None  # step of the last checkpoint written by run()

    # ------------------------------------------------------------------ construction
    @classmethod
    def create(cls, net, kinetics: Kinetics, schedule: Schedule, *, bonded_fraction: float = 0.8,
               seed: int = 0, options: EngineOptions | None = None, active=None,
               terms=None) -> "LabileSimulation":
        """Initial bond states: each site bonded with probability ``bonded_fraction``
        (independently, from the run's generator) unless ``active`` is given. ``terms``: the
        energy terms (default the network's Hookean ones; e.g. ``entropic_terms(net)`` for
        entropic stretching with labile crosslinks; such a run cannot be checkpointed)."""
        if not (0.0 <= float(bonded_fraction) <= 1.0):
            raise InputError(f"bonded_fraction must lie in [0, 1], got {bonded_fraction}")
        rng = np.random.default_rng(seed)
        n = net.n_crosslinks
        act = (rng.random(n) < bonded_fraction) if active is None else np.asarray(active, bool)
        if act.shape != (n,):
            raise InputError(f"active must have shape ({n},)")
        sim = cls(net, kinetics, schedule, options or EngineOptions(), rng, act, act.copy(), seed=seed, terms=terms)
        return sim

    # ------------------------------------------------------------------ observables
    @property
    def n_sites(self) -> int:
        return self.bonds.n_sites

    @property
    def gamma(self) -> float:
        return self.eq.gamma

    @property
    def bonded_fraction(self) -> float:
        return float(self.bonds.active.mean())

    @property
    def finished(self) -> bool:
        return self.t >= self.schedule.t_end or self.yielded

    @property
    def yielded(self) -> bool:
        """True once |γ| exceeded ``options.max_strain`` (or the state became non-finite)."""
        g = self.eq.gamma
        return not np.isfinite(g) or abs(g) > self.options.max_strain

    @property
    def dim(self) -> int:
        return self.bonds.dim

    def spring_forces(self) -> np.ndarray:
        """(n_xl, D) force vectors of the bonded springs, pN (0 at open sites)."""
        return self.eq.spring_forces()

    def force_magnitudes(self) -> np.ndarray:
        f = self.spring_forces()
        if self.dim != 2:
            return np.sqrt(np.sum(f * f, axis=1))
        return np.sqrt(f[:, 0] ** 2 + f[:, 1] ** 2)

    def site_positions(self, sites=None) -> np.ndarray:
        """Current positions (wrapped into the sheared cell) of the first attachment point
        of the given sites (default all), μm."""
        ref, nodes, w = self._geom
        sites = np.arange(self.n_sites) if sites is None else np.atleast_1d(sites)
        dm = self.bonds.dof_map
        x = self.eq.x
        D = self.dim
        nd = nodes[sites]  # (n, 2): the two nodes of the segment
        u = np.zeros(nd.shape + (D,))
        for a in range(D):
            dof = dm[D * nd + a]
            ok = dof >= 0
            u[..., a][ok] = x[dof[ok]]
        F = self.eq.F
        pos = affine(F, ref[sites]) + w[sites, :1] * u[:, 0] + w[sites, 1:] * u[:, 1]
        # wrap in the reference frame of the sheared cell
        if D != 2:
            Finv = np.linalg.inv(F)
        else:
            Finv = np.array([[F[1, 1], -F[0, 1]], [-F[1, 0], F[0, 0]]]) / (F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0])
        s = affine(Finv, pos)
        L = self.network.box.lengths
        s = s - np.floor(s / L) * L
        return affine(F, s)

    def _sample(self) -> tuple:
        ev = self.eq.evaluation()
        e = ev.parts
        act = self.bonds.active
        return (self.t, self.step, self.n_breaks + self.n_binds, self.eq.gamma, self.eq.d,
                self.eq.force if self.eq.control == "stress" else np.nan,
                _CONTROL_CODE[self.eq.control], int(act.sum()), int((act & self.original).sum()),
                e.get("stretch", 0.0), e.get("bend", 0.0), e.get("crosslink", 0.0), self.work, self.eq.residual(),
                self._last_iter, self._last_dt)

    def _record(self) -> None:
        self._series.append(self._sample())

    # ------------------------------------------------------------------ mechanics
    def _relax(self) -> None:
        d0 = self.eq.d
        E0 = self.eq.evaluation().energy if self.eq.control == "strain" else 0.0
        info = self.eq.relax()
        self._last_iter = info.iterations
        if self.eq.control == "stress":
            self.work += self.eq.force * (self.eq.d - d0)
        else:
            self.work += self.eq.evaluation().energy - E0 if self.eq.d != d0 else 0.0
        self.max_residual = max(self.max_residual, info.residual)
        self._require_converged(info)

    def _require_converged(self, info) -> None:
        """A re-equilibration that missed its tolerance ends the run with ConvergenceError
        (a non-equilibrium state must not be reported as a creep result) — unless the network
        has yielded: it then has no equilibrium and the run stops, flagged ``yielded``."""
        if info.converged:
            return
        self.n_unconverged += 1
        if not self.yielded:
            raise ConvergenceError(
                f"re-equilibration at step {self.step} (t = {self.t:.6g}) did not converge: residual "
                f"force {info.residual:.3g} pN above the tolerance {self.eq.tol_abs:.3g} pN after "
                f"{info.iterations} iterations; refusing to report results from non-equilibrium states")

    def _apply_phase(self, k: int) -> None:
        ph = self.schedule.phases[k]
        self._record()  # the state just before the load change
        if ph.control == "stress":
            self.eq.set_control("stress", force=ph.value)
            self._relax()
        else:
            # a strain jump is applied affinely, then relaxed
            E0 = self.eq.evaluation().energy
            self.eq.set_control("strain", gamma=ph.value)
            self.eq.reset()
            info = self.eq.relax()
            self._last_iter = info.iterations
            self.work += self.eq.evaluation().energy - E0
            self._require_converged(info)
        self.next_phase = k + 1
        self._record()  # and just after (the elastic jump)

    def _phase_time(self) -> float:
        ph = self.schedule.phases
        return ph[self.next_phase].t if self.next_phase < len(ph) else np.inf

    def _site_position(self, i: int) -> tuple:
        """:meth:`site_positions` of one site with scalar arithmetic (the per-event log)."""
        if self.dim != 2:
            return tuple(float(v) for v in self.site_positions(i)[0])
        ref, nodes, w = self._geom
        dm = self._dof_map
        x = self.eq.x
        F = self.eq.F
        px = F[0, 0] * ref[i, 0] + F[0, 1] * ref[i, 1]
        py = F[1, 0] * ref[i, 0] + F[1, 1] * ref[i, 1]
        for m in range(2):
            j = dm[2 * nodes[i, m]]
            if j >= 0:
                px += w[i, m] * x[j]
                py += w[i, m] * x[j + 1]
        det = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
        sx = (F[1, 1] * px - F[0, 1] * py) / det
        sy = (-F[1, 0] * px + F[0, 0] * py) / det
        Lx, Ly = self.network.box.Lx, self.network.box.Ly
        sx -= np.floor(sx / Lx) * Lx
        sy -= np.floor(sy / Ly) * Ly
        return float(F[0, 0] * sx + F[0, 1] * sy), float(F[1, 0] * sx + F[1, 1] * sy)

    def _log(self, kind: int, site: int, f: np.ndarray) -> None:
        p = self._site_position(int(site))
        if self.dim != 2:  # columns event_fields(3): f, fx, fy, fz, x, y, z
            fv = tuple(float(c) for c in f)
            self._events.append((self.t, self.step, kind, int(site), float(np.sqrt(sum(c * c for c in fv))),
                                 *fv, *p))
            return
        px, py = p
        fx, fy = float(f[0]), float(f[1])
        self._events.append((self.t, self.step, kind, int(site), float(np.hypot(fx, fy)), fx, fy, px, py))

    def _snapshot_due(self, n_new_breaks: int) -> bool:
        sb = self.options.snapshot_breaks
        return any(self.n_breaks <= b < self.n_breaks + n_new_breaks for b in sb)

    # ------------------------------------------------------------------ schemes
    def _gillespie_event(self) -> None:
        kin = self.kinetics
        act = self.bonds.active
        fmag = self.force_magnitudes()
        rates = np.where(act, kin.off_rates(fmag), kin.p_on)
        cum = np.cumsum(rates)
        R = float(cum[-1])
        if not np.isfinite(R):  # finite rates whose sum overflows: no event can be drawn
            raise NumericalError(f"the total event rate overflows ({self.n_sites} sites, largest rate "
                                 f"{float(rates.max()):.3g} /s); lower kinetics.max_force or p_off")
        tau = float(self.rng.exponential(1.0)) / R if R > 0 else np.inf
        u = float(self.rng.random())
        t_next = min(self._phase_time(), self.schedule.t_end)
        if self.t + tau >= t_next:
            self._last_dt = t_next - self.t
            self.t = t_next
            return
        self.t += tau
        self._last_dt = tau
        i = int(np.searchsorted(cum, u * R, side="right"))
        i = min(i, self.n_sites - 1)
        if act[i]:
            snap = self._snapshot_due(1)
            f = self.spring_forces()
            before = f.copy() if snap else None
            self._log(BREAK, i, f[i])
            self.original[i] = False
            self.eq.set_bond(i, False)
            self.n_breaks += 1
            self._relax()
            if snap:
                self.snapshots.append({"break": self.n_breaks - 1, "t": self.t, "sites": [i],
                                       "before": before, "after": self.spring_forces()})
        else:
            self.eq.set_bond(i, True)
            self._log(BIND, i, np.zeros(self.dim))
            self.n_binds += 1
            self._relax()  # zero initial force: normally no iteration at all

    def _dissertation_step(self) -> None:
        kin = self.kinetics
        act = self.bonds.active
        fmag = self.force_magnitudes()
        base_off = kin.off_rates(fmag[act])
        n_open = int((~act).sum())
        S1 = float(base_off.sum()) + (kin.p_on * n_open if kin.count == "all" else 0.0)
        lo, hi = kin.window
        s = self.scale
        if S1 > 0 and not (lo < s * S1 < hi):
            s = kin.target / S1
        elif S1 <= 0:
            s = kin.target / max(kin.p_on * n_open, 1e-300)
        pmax = max(kin.p_on if n_open else 0.0, float(base_off.max()) if base_off.size else 0.0)
        if pmax > 0:
            s = min(s, 1.0 / pmax)
        if n_open:
            # the window counts unbinding only (count "off"): with few bonded sites it allowed
            # p_on·s = 1, and every open site rebound in one step (b rose to 0.999 above the
            # stationary 0.8); a step is first order in its probabilities, so keep p_on·s small
            s = min(s, MAX_BIND_PROBABILITY / kin.p_on)
        self.scale = s
        t_next = min(self._phase_time(), self.schedule.t_end)
        dt = s
        capped = self.t + dt >= t_next
        if capped:
            dt = t_next - self.t
        r = self.rng.random(self.n_sites)
        p = np.where(act, 0.0, dt * kin.p_on)
        p[act] = dt * base_off
        hit = r < p
        breaks = np.flatnonzero(hit & act)
        binds = np.flatnonzero(hit & ~act)
        self._last_dt = dt
        t_new = t_next if capped else self.t + dt
        if breaks.size or binds.size:
            self.t = t_new  # events are stamped with the end of the step
            snap = self._snapshot_due(int(breaks.size))
            f = self.spring_forces()
            before = f.copy() if snap else None
            for i in breaks:
                self._log(BREAK, i, f[i])
            self.original[breaks] = False
            # zero force at the (unrelaxed) current positions, Fig. 6.3(c–d); one factor
            # update for all breaks and one for all rebinds of the step
            self.eq.set_bonds(breaks, binds)
            for i in binds:
                self._log(BIND, i, np.zeros(self.dim))
            self.n_breaks += int(breaks.size)
            self.n_binds += int(binds.size)
            self._relax()
            if snap:
                self.snapshots.append({"break": self.n_breaks - int(breaks.size), "t": self.t,
                                       "sites": [int(i) for i in breaks], "before": before,
                                       "after": self.spring_forces()})
        else:
            self._last_iter = 0
        self.t = t_new

    def _report(self, progress: ProgressCallback) -> None:
        report(progress, "kinetics", float(self.t), float(self.schedule.t_end), step=int(self.step),
               events=int(self.n_breaks + self.n_binds), breaks=int(self.n_breaks), rebinds=int(self.n_binds),
               strain=float(self.gamma), bonded_fraction=self.bonded_fraction)

    # ------------------------------------------------------------------ driver
    @property
    def nsteps(self) -> int:
        """Kinetic steps taken (events with ``gillespie``, time steps with ``dissertation``);
        the :class:`semiflex.driver.Stepper` count, continued by a resumed run."""
        return int(self.step)

    def start(self) -> None:
        """Apply the first load phase (t = 0) if not done yet."""
        if self.next_phase == 0:
            self.eq.reset()
            self._relax()  # the initial state (normally already in equilibrium)
            self._apply_phase(0)

    def advance(self) -> None:
        """One unit of the :class:`semiflex.driver.Stepper` protocol: at a refactorisation
        boundary a fresh factorisation first; then either the load change that is due (not a
        step: ``nsteps`` is unchanged, the driver tests ``finished`` again) or one kinetic
        step."""
        if self.step % self.options.refactor_every == 0 and self._boundary != self.step:
            self.eq.reset()
            self._boundary = self.step
        if self.t >= self._phase_time():
            self._apply_phase(self.next_phase)
            return
        if self.kinetics.scheme == "gillespie":
            self._gillespie_event()
        else:
            self._dissertation_step()
        self.step += 1

    def driver(self, progress: ProgressCallback | None = None) -> Driver:
        """A :class:`semiflex.driver.Driver` of this simulation with its own observers
        attached: the time series (every ``options.record_every`` steps) and, when
        ``progress`` is given, a ``"kinetics"`` report at the start and after every step.
        Attach more (e.g. :meth:`checkpoint_observer`) before running it."""
        drv = Driver(self)
        drv.attach(LabileSimulation._record, self.options.record_every, at_start=False)
        if progress is not None:
            drv.attach(lambda s: s._report(progress))
        return drv

    def checkpoint_observer(self, wall: Callable[[], float]):
        """An observer that writes ``checkpoint_path`` every ``options.checkpoint_interval``
        steps (a multiple of ``refactor_every``: the next step starts with a fresh
        factorisation, so a resumed run is bit-identical), except at the step the run was
        loaded at and once the run is finished. ``wall()`` is the wall time to store."""
        from semiflex.kinetics.checkpoint import save_checkpoint

        def observe(s: "LabileSimulation") -> None:
            if s.finished or s._loaded_at == s.step:
                return
            s.wall_s = wall()
            save_checkpoint(s, s.checkpoint_path)
            s._saved_at = s.step

        return observe

    def run(self, max_steps: int | None = None,
            progress: ProgressCallback | None = None) -> "LabileSimulation":
        """Advance until ``schedule.t_end`` (or at most ``max_steps`` more steps) with
        :meth:`driver`. Writes checkpoints to ``self.checkpoint_path`` every
        ``options.checkpoint_interval`` steps (:meth:`checkpoint_observer`), and once more
        when it stops early because of ``max_steps``.

        ``progress`` (:mod:`semiflex.progress`) gets stage ``"kinetics"`` at the start and after
        every step: done = simulated time t of total ``schedule.t_end`` (units of 1/p_off),
        info ``step``, ``events`` (breaks + rebinds), ``breaks``, ``rebinds``, ``strain`` γ
        and ``bonded_fraction``."""
        from semiflex.kinetics.checkpoint import save_checkpoint

        if self.custom_terms and self.checkpoint_path is not None:
            raise InputError("a run with energy terms other than the network's Hookean ones cannot be "
                             "checkpointed (the checkpoint stores the network, not the laws): unset "
                             "checkpoint_path")
        t0 = time.perf_counter()
        wall0 = self.wall_s

        def wall() -> float:
            return wall0 + time.perf_counter() - t0

        drv = self.driver(progress)
        ck = self.options.checkpoint_interval
        if ck and self.checkpoint_path is not None:
            drv.attach(self.checkpoint_observer(wall), ck, at_start=False)
        self._saved_at = None
        try:
            n_done = drv.run(max_steps)
            if self.finished and (not self._series or self._series[-1][1] != self.step
                                  or self._series[-1][0] != self.t):
                self._record()
            elif (not self.finished and self.checkpoint_path is not None and n_done > 0
                  and self._saved_at != self.step):
                # stopped early (max_steps): leave a checkpoint to resume from. Exact
                # (bit-identical continuation) when the step is a refactorisation boundary;
                # otherwise the resumed run starts with a fresh factorisation (same physics,
                # equal to roundoff).
                self.wall_s = wall()
                save_checkpoint(self, self.checkpoint_path)
        finally:
            self.wall_s = wall()
        return self

    # ------------------------------------------------------------------ results
    def series_arrays(self) -> dict[str, np.ndarray]:
        rows = self._series
        cols = list(zip(*rows)) if rows else [() for _ in SERIES_FIELDS]
        out = {}
        for name, c in zip(SERIES_FIELDS, cols):
            dt = np.int64 if name in ("step", "events", "control", "n_bonded", "n_original", "iterations") else float
            out[name] = np.array(c, dtype=dt)
        return out

    def event_arrays(self) -> dict[str, np.ndarray]:
        rows = self._events
        names = event_fields(self.dim)
        cols = list(zip(*rows)) if rows else [() for _ in names]
        out = {}
        for name, c in zip(names, cols):
            dt = np.int64 if name in ("step", "kind", "site") else float
            out[name] = np.array(c, dtype=dt)
        return out

    def result(self):
        from semiflex.kinetics.results import KineticResult

        return KineticResult.from_simulation(self)


def load_checkpoint(path, *, checkpoint_path=None) -> "LabileSimulation":
    """Rebuild a :class:`LabileSimulation` from a checkpoint
    (:mod:`semiflex.kinetics.checkpoint`: the file is read and checked by ``read_checkpoint``).
    Further checkpoints go to ``checkpoint_path`` (default: the same file)."""
    import os

    from semiflex.kinetics.checkpoint import read_checkpoint

    st = read_checkpoint(path)
    p = st["path"]
    try:
        sched = Schedule.from_dict(st["schedule"])
        opts = EngineOptions.from_dict(st["options"])
    except InputError:
        raise
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{p}: corrupt checkpoint: {type(exc).__name__}: {exc}") from None
    net, kin, sc = st["network"], st["kinetics"], st["scalars"]
    x, active, original, r0 = st["x"], st["active"], st["original"], st["r0"]
    series, events, snaps, run_meta = st["series"], st["events"], st["snapshots"], st["run_meta"]
    sim = LabileSimulation(net, kin, sched, opts, st["rng"], active, original, r0=r0, seed=st["seed"])
    if x.shape != (sim.bonds.n_free,):
        raise InputError(f"{p}: x has the wrong length for the network")
    eq = sim.eq
    eq.set_control(sc["control"], force=sc["force"])
    eq.x = x
    eq.d = float(sc["d"])
    eq.reset()
    eq.n_refactor, eq.n_solves, eq.n_updates = sc["n_refactor"], sc["n_solves"], sc["n_updates"]
    sim.t = float(sc["t"])
    sim.step = int(sc["step"])
    sim.n_breaks, sim.n_binds = int(sc["n_breaks"]), int(sc["n_binds"])
    sim.scale = float(sc["scale"])
    sim.next_phase = int(sc["next_phase"])
    sim.work = float(sc["work"])
    sim.n_unconverged = int(sc["n_unconverged"])
    sim.max_residual = float(sc["max_residual"])
    sim.wall_s = float(sc["wall_s"])
    sim._last_iter, sim._last_dt = int(sc["last_iter"]), float(sc["last_dt"])
    sim._series = [tuple(row) for row in zip(*(series[k].tolist() for k in SERIES_FIELDS))]
    sim._events = [tuple(row) for row in zip(*(events[k].tolist() for k in event_fields(sim.dim)))]
    sim.snapshots = snaps
    sim._loaded_at = sim.step
    sim.run_meta = run_meta
    sim.checkpoint_path = os.fspath(checkpoint_path) if checkpoint_path is not None else p
    return sim
