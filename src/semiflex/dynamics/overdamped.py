"""Overdamped (inertia-free) dynamics of a sheared network in a viscous solvent.

Force balance on every node (free draining, :mod:`semiflex.dynamics.drag`):

    D (ẋ − γ̇ S x) = −∂E/∂x(x, γ)                                                  (1)

with D the drag matrix (pN·s/μm), x the non-affine displacements (μm), and S x the vector
whose x-components are the nodes' u_y (the solvent moves affinely, v = γ̇ y e_x, so a node
at r = F·X + u moves through it with u̇ − γ̇ u_y e_x). The shear is either prescribed
(strain control, γ(t)) or the boundary force is (stress control, σ(t) in pN/μm — a 2D
stress, force per length of the boundary), and then γ is the solution of the boundary's
force balance, an algebraic equation (no drag on the Lees–Edwards boundary):

    (1/A) ∂E/∂γ(x, γ) = σ(t)                                                       (2)

Time stepping is implicit, so steps are not limited by the stiff stretching modes:
BDF2 with variable step (backward Euler on the first step), ẋ_{n+1} ≈ (a0 x_{n+1} + a1
x_n + a2 x_{n−1})/h. Each step solves the nonlinear equations by a modified Newton method
on the symmetric matrix

    J = (a0/h) D + E_xx     (bordered by E_xγ, E_γγ under stress control)

factorised once and reused while it converges quickly; it is refactorised when h changes,
when the energy changes (crosslink kinetics) and when convergence slows. In the linear
(small-amplitude) regime one factorisation serves a whole run. The advection term γ̇ S x
(second order in the strain amplitude) stays out of J; it is in the residual, so the
converged step is exact.

The shear stress is σ = (1/A) ∂E/∂γ (pN/μm), the network's elastic stress; the solvent's
own viscous stress η γ̇ (a 3D quantity) is not added.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from semiflex.driver import Driver
from semiflex.errors import ConvergenceError, InputError
from semiflex.progress import ProgressCallback, report
from semiflex.solve.linalg import NotPositiveDefinite, SymmetricSolver
from semiflex.solve.stress import StressControlled

__all__ = ["Sine", "StepLoad", "Trajectory", "OverdampedIntegrator", "OutputTimes", "integrate", "block_times"]

CONTROLS = ("strain", "stress")


@dataclass(frozen=True)
class Sine:
    """Oscillatory loading a·sin(ωt): strain a (dimensionless) or stress a (pN/μm); ω rad/s."""

    amplitude: float
    omega: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.amplitude) and np.isfinite(self.omega) and self.omega > 0):
            raise InputError(f"oscillation needs a finite amplitude and ω > 0 rad/s, got "
                             f"{self.amplitude!r}, {self.omega!r}")

    def value(self, t):
        return self.amplitude * np.sin(self.omega * t)

    def rate(self, t):
        return self.amplitude * self.omega * np.cos(self.omega * t)


@dataclass(frozen=True)
class StepLoad:
    """A step of size ``amplitude`` applied just before t = 0 (strain, or stress in pN/μm)."""

    amplitude: float

    def __post_init__(self) -> None:
        if not np.isfinite(self.amplitude):
            raise InputError(f"step amplitude must be finite, got {self.amplitude!r}")

    def value(self, t):
        return self.amplitude + 0.0 * np.asarray(t, float)

    def rate(self, t):
        return 0.0 * np.asarray(t, float)


@dataclass(frozen=True)
class Trajectory:
    """Recorded time series of an overdamped run.

    t (s), gamma (strain), stress σ = (1/A)∂E/∂γ (pN/μm), energy (pN·μm), bonded fraction
    (labile fields; else None) at every step including t = 0; counts of steps, modified
    Newton iterations, factorisations and kinetic state changes; ``residual`` the largest
    final relative force residual of any step; wall time s.
    """

    t: np.ndarray
    gamma: np.ndarray
    stress: np.ndarray
    energy: np.ndarray
    bonded_fraction: np.ndarray | None
    control: str
    n_steps: int
    n_iterations: int
    n_factorizations: int
    n_events: int
    residual: float
    wall_s: float


def block_times(t_first: float, t_end: float, steps_per_block: int = 8, growth: float = 2.0,
                h_max: float | None = None) -> np.ndarray:
    """Times 0, h, 2h, … with the step h multiplied by ``growth`` every ``steps_per_block``
    steps, from h = ``t_first`` until ``t_end``, never above ``h_max`` (e.g. to keep crosslink
    transition probabilities per step small): logarithmic coverage of many decades with one
    factorisation per block (step relaxation and creep)."""
    if not (0 < t_first < t_end) or steps_per_block < 1 or growth < 1 or (h_max is not None and h_max <= 0):
        raise InputError("block_times needs 0 < t_first < t_end, steps_per_block ≥ 1, growth ≥ 1, h_max > 0")
    ts = [0.0]
    h = float(t_first) if h_max is None else min(float(t_first), float(h_max))
    while ts[-1] < t_end * (1 - 1e-12):
        for _ in range(steps_per_block):
            # a last sliver of a step would amplify roundoff in (x_{n+1} − x_n)/h: merge it
            nxt = ts[-1] + h
            ts.append(t_end if t_end - nxt < 0.5 * h else nxt)
            if ts[-1] >= t_end:
                break
        h = h * growth if h_max is None else min(h * growth, float(h_max))
    return np.asarray(ts)


class _Diverged(Exception):
    """Internal: one implicit step failed; the caller halves it."""


class OverdampedIntegrator:
    """State and stepping of (1)–(2).

    Parameters
    ----------
    field : a force field (:mod:`semiflex.dynamics.fields`).
    drag : drag matrix D (n_free, n_free), pN·s/μm (:func:`~semiflex.dynamics.drag.drag_matrix`).
    loading : :class:`Sine` or :class:`StepLoad` (any object with ``value(t)``, ``rate(t)``).
    control : "strain" (loading is γ(t)) or "stress" (loading is σ(t), pN/μm).
    fixed : free-DOF indices held at x = 0 (e.g. clamped nodes), or None.
    rtol : a step has converged when every force residual is below rtol·f_ref, with
        f_ref = max(μ_max·max(|γ|, γ_scale), max|∂E/∂x| at the predictor) pN (γ_scale: the
        strain amplitude, or the affine strain of the stress amplitude).
    max_iter : modified Newton iterations per step before giving up (ConvergenceError);
        the matrix is refactorised after ``refactor_after`` iterations in one step.
    backend : sparse solver backend (semiflex.solve.linalg.BACKENDS: "auto", "cholmod", "pardiso", "cholespy", "superlu").
    """

    def __init__(self, field, drag, loading, *, control: str = "strain", fixed=None,
                 rtol: float = 1e-7, max_iter: int = 30, refactor_after: int = 4, backend: str = "auto"):
        if control not in CONTROLS:
            raise InputError(f"control must be one of {CONTROLS}, got {control!r}")
        D = sp.csr_matrix(drag)
        if D.shape != (field.n_free, field.n_free):
            raise InputError(f"drag matrix must be ({field.n_free}, {field.n_free}), got {D.shape}")
        if not (np.isfinite(rtol) and rtol > 0):
            raise InputError(f"rtol must be positive, got {rtol!r}")
        self.field, self.loading, self.control = field, loading, control
        self.rtol, self.max_iter, self.refactor_after = float(rtol), int(max_iter), int(refactor_after)
        n = field.n_free
        keep = np.ones(n, bool)
        if fixed is not None:
            fixed = np.asarray(fixed, np.int64)
            if fixed.size and (fixed.min() < 0 or fixed.max() >= n):
                raise InputError("fixed DOF index out of range")
            keep[fixed] = False
        self._idx = np.nonzero(keep)[0]
        self._all = bool(keep.all())
        self._fixed = ~keep
        self.D = D
        self._Dr = D if self._all else D[self._idx][:, self._idx].tocsr()
        self._solver = SymmetricSolver(backend)
        self._backend = backend
        # S x: the u_y of every node into its u_x slot (advection by the affine solvent flow)
        dm = field.dof_map
        dim = int(getattr(field, "dim", 2))
        ux, uy = dm[0::dim], dm[1::dim]
        ok = (ux >= 0) & (uy >= 0)
        self._sx, self._sy = ux[ok], uy[ok]
        self.t = 0.0
        self.x = np.zeros(n)
        self.gamma = float(loading.value(0.0)) if control == "strain" else 0.0
        self._prev = None  # (h_prev, x_{n-1}, γ_{n-1})
        self._fac = None   # (key, solve, y, s) of the current factorisation
        self.n_iterations = 0
        self.n_factorizations = 0
        self.n_events = 0
        self.n_splits = 0
        self.max_residual = 0.0
        self._last = None  # (∂E/∂γ, E) at the current state
        if control == "stress":
            self._initial_stress_balance()
        self._gscale = max(self._gamma_scale(), 1e-300)
        self._fref_last = np.nan  # the force scale of the last residual test, pN (for error messages)

    # ------------------------------------------------------------------ helpers
    def _S(self, x):
        out = np.zeros_like(x)
        out[self._sx] = x[self._sy]
        return out

    def _gamma_scale(self) -> float:
        a = abs(float(getattr(self.loading, "amplitude", 0.0)))
        if self.control == "strain":
            return a
        _, _, c = self.field.jacobian(self.x, self.gamma)  # E_γγ = A·G_affine
        return a * self.field.area / c if c > 0 else a

    def f_ref(self, gamma: float, g_scale: float) -> float:
        """Force scale of the residual test, pN: the larger of μ_max·max(|γ|, γ_scale) and the
        largest elastic node force at the start of the step (a relaxing initial state)."""
        return max(self.field.force_scale * max(abs(gamma), self._gscale), g_scale, 1e-300)

    def _initial_stress_balance(self) -> None:
        """Consistent start under stress control: γ(0) balances σ(0) with x = x(0)
        (a step stress is met by an affine jump — the nodes cannot move instantly)."""
        stress = self._stress(float(self.loading.value(0.0)))
        Ly = self.field.Ly
        for _ in range(50):
            r = stress.boundary_residual(self.field.evaluate(self.x, self.gamma))  # pN
            _, _, c = self.field.jacobian(self.x, self.gamma)
            if abs(r) <= 1e-13 * abs(stress.force) or c <= 0:
                break
            self.gamma -= r * Ly / c

    def _factor(self, x, gamma, c0: float, key) -> None:
        H, h, c = self.field.jacobian(x, gamma)
        J = self._with_drag(H, c0)
        J = J if self._all else J[self._idx][:, self._idx]
        try:
            solve = self._solver.factor(J)
        except NotPositiveDefinite:  # indefinite (buckling) at a large step: a general LU
            solve = spla.splu(sp.csc_matrix(J), permc_spec="COLAMD").solve
        self.n_factorizations += 1
        y = s = None
        if self.control == "stress":
            Ly = self.field.Ly
            b = (h if self._all else h[self._idx]) / Ly
            y = solve(b)
            s = c / Ly ** 2 - float(b @ y)
            if not s > 0:
                raise ConvergenceError("stress-controlled step: the boundary has no stiffness (the "
                                       "bordered matrix is singular); reduce the time step")
            self._b = b
        self._fac = (key, solve, y, s)

    def _with_drag(self, H, c0: float) -> sp.csr_matrix:
        """H + c0·D in H's own sparsity pattern (D's 2×2 node blocks lie inside it: every
        node is in a stretching element), explicit zeros kept — so the pattern, and the
        solver's symbolic analysis, stay fixed while crosslinks break and bind."""
        H = sp.csr_matrix(H)
        H.sort_indices()
        sig = (H.indices.size, hash(H.indptr.tobytes()))
        if getattr(self, "_dsig", None) != sig:
            n = H.shape[0]
            Dc = sp.coo_matrix(self.D)
            rows = np.repeat(np.arange(n), np.diff(H.indptr))
            kh = rows.astype(np.int64) * n + H.indices
            kd = Dc.row.astype(np.int64) * n + Dc.col
            pos = np.searchsorted(kh, kd)
            if np.any(pos >= kh.size) or np.any(kh[np.minimum(pos, kh.size - 1)] != kd):
                self._dsig, self._dpos = sig, None  # D not inside H's pattern: plain sum
            else:
                self._dsig, self._dpos, self._dval = sig, pos, Dc.data
        if self._dpos is None:
            return (H + c0 * self.D).tocsr()
        data = H.data.copy()
        data[self._dpos] += c0 * self._dval  # positions are distinct: D has no duplicates
        return sp.csr_matrix((data, H.indices, H.indptr), shape=H.shape)

    def _stale(self, key) -> bool:
        """The factorisation is for another energy (a crosslink bound or broke: a newly bound
        spring missing from J makes the modified Newton step overshoot — measured, it
        diverges) or for a step coefficient a0/h more than 1e-6 away (roundoff in h alone must
        not force a refactorisation: J only steers the iteration, the residual decides)."""
        if self._fac is None:
            return True
        (c_f, v_f), (c, v) = self._fac[0], key
        return v_f != v or abs(c - c_f) > 1e-6 * c

    def _stress(self, sigma: float) -> StressControlled:
        """The stress-control filter of the field's model at the stress σ (pN/μm): the
        boundary force F = σ·A/L_y (the same filter as the minimisers and the kinetics)."""
        return StressControlled(self.field.model, sigma * self.field.area / self.field.Ly)

    def _residual(self, x, gamma, rate, xs_term, c0, stress):
        ev = self.field.evaluate(x, gamma)
        g = ev.grad
        Rx = self.D @ (c0 * x + xs_term) - rate * (self.D @ self._S(x)) + g
        Rx = Rx if self._all else Rx[self._idx]
        Rg = stress.boundary_residual(ev) if stress is not None else 0.0
        return Rx, Rg, ev.dE_dgamma, ev.energy, float(np.abs(g).max(initial=0.0))

    # ------------------------------------------------------------------ stepping
    def step(self, h: float) -> None:
        """Advance by one time step h (s). Crosslink kinetics (labile fields) act first, with
        the forces at the start of the step. A step whose Newton iteration diverges even with
        a fresh matrix is split in two (at most ``max_split`` times, counted in
        ``n_splits``) — large-amplitude oscillation through buckling needs this."""
        if not (np.isfinite(h) and h > 0):
            raise InputError(f"time step must be positive, got {h!r}")
        if hasattr(self.field, "kinetic_step"):
            self.n_events += self.field.kinetic_step(self.x, self.gamma, h)
        self._advance(h, 0)

    max_split = 6

    def _advance(self, h: float, depth: int) -> None:
        try:
            self._solve_step(h)
        except _Diverged as exc:
            if depth >= self.max_split:
                tol = self.rtol * self._fref_last
                hint = ("" if not self._gscale < 1e-6 else
                        f"; the residual test asks for forces below {tol:.2g} pN, at their round-off for an "
                        f"amplitude this small (strain {self._gscale:.2g}): the linear response does not depend "
                        f"on the amplitude, use one of 1e-6 or more")
                raise ConvergenceError(f"overdamped step to t = {self.t + h:.6g} s diverges even after "
                                       f"{depth} halvings of the time step ({exc}){hint}") from None
            self.n_splits += 1
            self._advance(h / 2, depth + 1)
            self._advance(h / 2, depth + 1)

    def _solve_step(self, h: float) -> None:
        t1 = self.t + h
        if self._prev is None:  # backward Euler
            a0, a1, a2 = 1.0, -1.0, 0.0
            xm, gm = self.x, self.gamma
        else:
            hp, xm, gm = self._prev
            rho = h / hp
            a0, a1, a2 = (1 + 2 * rho) / (1 + rho), -(1 + rho), rho * rho / (1 + rho)
        c0 = a0 / h
        xs_term = (a1 * self.x + a2 * xm) / h
        gs_term = (a1 * self.gamma + a2 * gm) / h
        # predictor: linear extrapolation
        if self._prev is None:
            x, gamma = self.x.copy(), self.gamma
        else:
            x = self.x + (h / self._prev[0]) * (self.x - xm)
            gamma = self.gamma + (h / self._prev[0]) * (self.gamma - gm)
        if self.control == "strain":
            gamma = float(self.loading.value(t1))
            stress = None
        else:  # the stress-control filter at this step's σ
            stress = self._stress(float(self.loading.value(t1)))
        x[self._fixed] = 0.0
        key = (c0, self.field.version)
        fresh = False
        it_step = 0
        x_prev, gamma_prev, res_prev = x, gamma, np.inf  # the last iterate (set from the first on)
        while True:
            rate = float(self.loading.rate(t1)) if self.control == "strain" else c0 * gamma + gs_term
            Rx, Rg, dEg, E, gmax = self._residual(x, gamma, rate, xs_term, c0, stress)
            if it_step == 0:
                g0 = gmax
            fref = self._fref_last = self.f_ref(gamma, g0)
            res = max(float(np.abs(Rx).max(initial=0.0)), abs(Rg)) / fref
            if res <= self.rtol:
                break
            if not np.isfinite(res) or (it_step > 0 and res > 2 * res_prev):
                if it_step == 0:  # nothing to go back to: the step itself is too long
                    raise _Diverged(f"non-finite residual ({res}) at the predictor")
                if fresh:
                    raise _Diverged(f"residual {res_prev:.1e} → {res:.1e} with a fresh matrix")
                x, gamma, res = x_prev, gamma_prev, res_prev  # back, and refactorise there
                self._factor(x, gamma, c0, key)
                fresh = True
                Rx, Rg, dEg, E, _ = self._residual(x, gamma, (float(self.loading.rate(t1)) if self.control == "strain"
                                                              else c0 * gamma + gs_term), xs_term, c0, stress)
            if it_step >= self.max_iter:
                raise _Diverged(f"no convergence in {self.max_iter} iterations (relative residual {res:.2e} > "
                                f"{self.rtol:g})")
            x_prev, gamma_prev, res_prev = x.copy(), gamma, res
            if self._stale(key) or (it_step >= self.refactor_after and not fresh):
                self._factor(x, gamma, c0, key)
                fresh = True
            _, solve, y, s = self._fac
            w = solve(Rx)
            if self.control == "stress":
                dd = -(Rg - float(self._b @ w)) / s
                dx = -w - y * dd
                gamma += dd / self.field.Ly
            else:
                dx = -w
            if self._all:
                x += dx
            else:
                x[self._idx] += dx
            it_step += 1
        self.n_iterations += it_step
        self.max_residual = max(self.max_residual, res)
        self._prev = (h, self.x, self.gamma)
        self.x, self.gamma, self.t = x, float(gamma), t1
        self._last = (dEg, E)

    def observe(self) -> tuple[float, float]:
        """(σ pN/μm, E pN·μm) at the current state."""
        if self._last is None:
            ev = self.field.evaluate(self.x, self.gamma)
            self._last = (ev.dE_dgamma, ev.energy)
        dEg, E = self._last
        return dEg / self.field.area, E

    def run(self, times, progress: ProgressCallback | None = None) -> Trajectory:
        """Step through the increasing ``times`` (s; the first must be the current time) and
        record every one. ``progress`` (:mod:`semiflex.progress`) gets stage ``"integrate"``
        after every recorded time: done = times recorded of ``len(times)``, info ``t_s``."""
        times = np.asarray(times, float)
        if times.ndim != 1 or times.size < 2 or not np.all(np.diff(times) > 0):
            raise InputError("times must be an increasing 1D array of at least 2 values")
        if abs(times[0] - self.t) > 1e-12 * max(1.0, abs(self.t)):
            raise InputError(f"times must start at the current time {self.t}")
        from threadpoolctl import threadpool_limits

        t0 = time.perf_counter()
        ev0, it0, fa0 = self.n_events, self.n_iterations, self.n_factorizations
        with threadpool_limits(limits=1):  # triangular solves of one vector: threads only cost
            out = self._run(times, progress)
        g, s, e, bf = out
        n = times.size
        return Trajectory(t=times.copy(), gamma=g, stress=s, energy=e, bonded_fraction=bf,
                          control=self.control, n_steps=n - 1, n_iterations=self.n_iterations - it0,
                          n_factorizations=self.n_factorizations - fa0, n_events=self.n_events - ev0,
                          residual=self.max_residual, wall_s=time.perf_counter() - t0)

    def _run(self, times, progress):
        n = times.size
        rec = _Recorder(self, n)
        drv = Driver(OutputTimes(self, times)).attach(rec)
        if progress is not None:
            drv.attach(lambda s: report(progress, "integrate", s.nsteps + 1, n, t_s=float(s.times[s.nsteps])))
        drv.run()
        return rec.g, rec.s, rec.e, rec.bf


class OutputTimes:
    """:class:`semiflex.driver.Stepper` of an :class:`OverdampedIntegrator` through increasing
    output times ``times`` (s; ``times[0]`` is the integrator's current time): one step
    integrates to the next output time (the integrator chooses its own internal steps)."""

    def __init__(self, integrator: "OverdampedIntegrator", times):
        self.integrator = integrator
        self.times = times
        self._i = 0

    @property
    def nsteps(self) -> int:
        return self._i

    @property
    def finished(self) -> bool:
        return self._i >= self.times.size - 1

    def start(self) -> None:
        pass

    def advance(self) -> None:
        it = self.integrator
        it.step(self.times[self._i + 1] - it.t)
        self._i += 1


class _Recorder:
    """Observer: γ, σ, E (and the bonded fraction of a labile field) at every output time."""

    def __init__(self, integrator: "OverdampedIntegrator", n: int):
        self.integrator = integrator
        self.labile = hasattr(integrator.field, "bonded_fraction")
        self.g, self.s, self.e = np.empty(n), np.empty(n), np.empty(n)
        self.bf = np.empty(n) if self.labile else None

    def __call__(self, grid: OutputTimes) -> None:
        i, it = grid.nsteps, self.integrator
        self.g[i] = it.gamma
        self.s[i], self.e[i] = it.observe()
        if self.labile:
            self.bf[i] = it.field.bonded_fraction


def integrate(field, drag, loading, times, *, control: str = "strain",
              progress: ProgressCallback | None = None, **options) -> Trajectory:
    """Run (1)–(2) from the unstrained state over ``times`` (starting at 0); see
    :class:`OverdampedIntegrator` for the options."""
    return OverdampedIntegrator(field, drag, loading, control=control, **options).run(times, progress)
