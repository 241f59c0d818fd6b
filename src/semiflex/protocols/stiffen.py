"""Nonlinear shear elasticity as a rheometer measures it: K(γ), σ(γ), normal stresses.

A quasi-static shear sweep by continuation. From an equilibrium (x, γ) the next strain
γ + h is approached from the tangent predictor x + h·dx/dγ, dx/dγ = −E_uu⁻¹ E_uγ the
non-affine field of the linear response *about the deformed state*, and corrected by damped
Newton (:func:`~semiflex.solve.minimize.minimize_newton`). A step whose corrector fails (or
whose predictor lies outside the energy's domain, e.g. beyond an entropic spring's full
extension) is halved; a step that succeeds lets the next one grow by ×2 up to the spacing of
the requested strains. At every requested strain the state is an equilibrium to the solver's
tolerance, and there

* K(γ) = (1/A) d²E*/dγ² = (1/A)[E_γγ − E_γu E_uu⁻¹ E_uγ], E* the relaxed energy, is exact
  (:func:`~semiflex.solve.response.linear_response` at (x, F(γ)); no finite differences):
  the *differential* (tangent) shear modulus dσ/dγ;
* σ = (1/A) (∂E/∂F) Fᵀ is the Cauchy stress (D×D; A the area in 2D, pN/μm, or the volume in
  3D, pN/μm²), the virial Σ f ⊗ d / A of the element forces at force balance; its shear
  component t̂·σ·m̂ is the shear stress σ = (1/A) ∂E*/∂γ conjugate to γ (so K = dσ/dγ), its
  diagonal the normal stresses. Sign: tension positive (continuum convention). A network that
  pulls the rheometer's plates together — the "negative normal stress" of semiflexible
  networks (Janmey et al., Nat. Mater. 6, 48 (2007)) — has σ_yy > 0 here; the rheometer's normal
  stress is −σ_yy (:attr:`StiffeningCurve.normal_stress`);
* the energy partition of the state (stretch, bend, crosslink, pN·μm) and of the differential
  modulus (the harmonic energy ½ δqᵀ H δq of the tangent response, element by element, split
  by term: fractions of K that sum to 1), and the root-mean-square non-affine displacement.

:func:`prestress_sweep` is the stress-controlled measurement (a prestress σ0 held by the
constant boundary force of :mod:`semiflex.solve.stress`, then the small-amplitude K about it);
:func:`critical_strain` finds the onset strain γ_c of sub-isostatic networks by bisection.
Shear along x with gradient along y (Lees–Edwards), or in 2D at any shear angle φ to a
director (:mod:`semiflex.box`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from semiflex.errors import ConvergenceError, InputError, NotRigidError, NumericalError
from semiflex.progress import ProgressCallback, report
from semiflex.solve.minimize import minimize_newton
from semiflex.solve.response import linear_response

log = logging.getLogger(__name__)

__all__ = ["StiffeningCurve", "strain_stiffening", "prestress_sweep", "strain_grid", "grid", "CriticalStrain",
           "critical_strain", "stress_tensor", "even_normal_stress"]

#: corrector iterations before a step counts as failed (and is halved): from the tangent predictor
#: Newton converges in 2–8 (measured on 26k–107k-DOF Mikado networks); a failed corrector costs
#: all of them, and at 40 one failure took ~40 s at 107k DOF
NEWTON_MAXITER = 12
#: the largest strain step of the continuation: a Mikado network's equilibrium branch is rough
#: (the tangent predictor misses the corrected state by 20–40 % of its own step whether the step
#: is 0.05 or 0.1, measured on a 7.8k-DOF network), and a large step can land in the basin of
#: another equilibrium: one stress-controlled step 0 → σ(γ = 0.1) on that network ended at
#: γ = 0.0998 on another branch, where a hundred stress steps end at γ = 0.1 to 1e-14 (and a hundred
#: strain steps at the σ of one step of 0.1 to 1e-12)
MAX_STEP = 0.01
#: the smallest step: below it the branch ends (strain locking, or a fold of the branch)
MIN_STEP = 1e-4
#: a corrected state may lie at most this multiple of the predictor's step h·|dx/dγ| (max norm)
#: from the predicted one, else the corrector has jumped to another equilibrium and the step is
#: halved: a guard against gross jumps only. A Mikado branch is rough (see MAX_STEP): a stricter
#: 0.5 crept through one near-fold of a 58k-DOF network (examples/mono.toml at W = 6, γ ≈ 0.012)
#: in steps down to 1.6e-4, 4× slower, for a K at γ = 0.02 different by 8e-6 of itself
BRANCH_ETA = 2.0


def _on_branch(x_new, x_pred, step_vec, h: float, L: float) -> bool:
    """Whether the corrector stayed near the predictor: |x_new − x_pred|∞ ≤ BRANCH_ETA ·
    |h dx/dγ|∞ + 1e-9·h·L (the last term for affine branches, where dx/dγ = 0)."""
    return float(np.abs(x_new - x_pred).max(initial=0.0)) <= (BRANCH_ETA * float(np.abs(step_vec).max(initial=0.0))
                                                              + 1e-9 * abs(h) * L)
#: iterations of the unpredicted relaxations tried where the branch ends (a snap-through), and
#: the strains beyond the last equilibrium at which they are tried, in turn
SNAP_MAXITER = 100
SNAP_STEPS = (1e-4, 1e-3, 1e-2)
#: rms of the displacement (× the largest box side) that moves a relaxation off a saddle
SADDLE_KICK = 1e-6
#: consecutive refusals after which an equilibrium off the branch is accepted as where the network
#: snaps to (a corrector that ran out of iterations is instead continued at once, from its last
#: iterate, up to SNAP_MAXITER: creeping through halved steps cost 280 of 411 s of the 107k-DOF
#: benchmark sweep to γ = 0.5, docs/nonlinear.md). 1: accepted at the first refusal. Against 3 on
#: that sweep: 152 s instead of 284 s, 8 rejected steps instead of 23, and K at every recorded
#: strain the same to 1.3e-6 of G0 (the halved steps found the same equilibrium after the fold)
SNAP_AFTER = 1
SPACINGS = ("linear", "log")


def grid(max_value: float, points: int = 50, spacing: str = "linear", min_value: float | None = None) -> np.ndarray:
    """``points`` increasing values up to ``max_value`` (> 0): evenly spaced (``"linear"``:
    max/points, 2·max/points, …) or geometrically from ``min_value`` (``"log"``, default
    max/1000)."""
    if not (np.isfinite(max_value) and max_value > 0):
        raise InputError(f"the largest value of a sweep must be positive, got {max_value!r}")
    if isinstance(points, bool) or int(points) != points or not 1 <= int(points) <= 100_000:
        raise InputError(f"points must be an integer in [1, 100000], got {points!r}")
    n = int(points)
    if spacing == "linear":
        return max_value * np.arange(1, n + 1) / n
    if spacing == "log":
        lo = max_value * 1e-3 if min_value is None else float(min_value)
        if not (np.isfinite(lo) and 0 < lo < max_value):
            raise InputError(f"the smallest value must lie in (0, {max_value:g}), got {min_value!r}")
        return np.geomspace(lo, max_value, n)
    raise InputError(f"spacing must be one of {SPACINGS}, got {spacing!r}")


def strain_grid(max_strain: float = 1.0, points: int = 50, spacing: str = "linear",
                min_strain: float | None = None) -> np.ndarray:
    """The strains a sweep records (:func:`grid`), the maximum checked against the strain range
    of :mod:`semiflex.limits`."""
    from semiflex import limits

    return grid(limits.check("strain", max_strain, "maximum strain"), points, spacing, min_strain)


def _axes(model, phi: float, director: float):
    """(t̂, m̂) of the shear and the deformation F(γ) = I + γ t̂ m̂ᵀ as a function."""
    D = model.dim
    if D == 2:
        from semiflex.box import shear_axes

        t, m = shear_axes(phi, director)
    else:
        if phi != 0.0 or director != 0.0:
            raise InputError("in 3D the sweep shears along x with gradient along y (phi = director = 0)")
        t, m = np.eye(D)[0], np.eye(D)[1]
    return t, m, (lambda g: np.eye(D) + float(g) * np.outer(t, m))


def stress_tensor(model, x, F) -> np.ndarray:
    """Cauchy stress σ = (1/A) (∂E/∂F) Fᵀ (D, D) at an equilibrium (x, F): pN/μm in 2D, pN/μm²
    in 3D, tension positive. Equal to the virial (1/A) Σ_elements f ⊗ d because the node
    forces vanish; for the volume-preserving shears used here J = det F = 1."""
    gF = model.gradient_F(x, F)
    return gF @ np.asarray(F, float).T / model.area


@dataclass(frozen=True)
class StiffeningCurve:
    """The nonlinear shear response at a sequence of equilibria (one entry per equilibrium).

    gamma : (n,) strains. sigma : (n,) shear stress t̂·σ·m̂ (pN/μm in 2D, pN/μm² in 3D).
    K : (n,) exact differential modulus dσ/dγ; K_born : (n,) its affine part E_γγ/A.
    stress : (n, D, D) Cauchy stress (tension positive). energy : (n,) pN·μm.
    energy_parts : {"stretch", "bend", "crosslink": (n,)} pN·μm of the state.
    K_parts : {term: (n,)} fractions of K in each term (harmonic energy of the tangent response).
    nonaffine_rms : (n,) √⟨|u − ū|²⟩ of the non-affine node displacements, μm.
    G0, G0_born : linear-response moduli at the start (γ = 0 for a strain sweep); G0_born is the
        Born modulus of stretching and crosslinks (``LinearResponse.G_born_stretch``: the
        stretching scale, the full Born modulus for straight filaments, and mesh-converged where
        the reference is kinked).
    control : "strain" or "stress"; requested : the strains (or stresses) asked for.
    converged : every requested point was reached at a converged equilibrium;
    stop_reason : why the sweep ended ("" when all were reached).
    substeps, rejected, snaps, newton_iterations : continuation counters (snaps: places where
    the branch ended and one unpredicted relaxation found a new equilibrium).
    gamma_reached, K_reached : the strain and K of the last equilibrium the continuation reached,
    beyond the last recorded point when the sweep stopped early (where an entropic network
    strain-locks); state_reached : its DOF vector (with ``keep_states``).
    """

    gamma: np.ndarray
    sigma: np.ndarray
    K: np.ndarray
    K_born: np.ndarray
    stress: np.ndarray = field(repr=False)
    energy: np.ndarray = field(repr=False)
    energy_parts: dict = field(repr=False)
    K_parts: dict = field(repr=False)
    nonaffine_rms: np.ndarray = field(repr=False)
    G0: float
    G0_born: float
    control: str
    requested: np.ndarray = field(repr=False)
    converged: bool
    stop_reason: str
    n_dof: int
    substeps: int = 0
    rejected: int = 0
    snaps: int = 0
    newton_iterations: int = 0
    wall_s: float = 0.0
    phi: float = 0.0
    director: float = 0.0
    states: tuple = field(default=(), repr=False)
    gamma_reached: float = float("nan")
    K_reached: float = float("nan")
    state_reached: np.ndarray | None = field(default=None, repr=False)

    @property
    def sigma_xx(self) -> np.ndarray:
        return self.stress[:, 0, 0]

    @property
    def sigma_yy(self) -> np.ndarray:
        return self.stress[:, 1, 1]

    @property
    def sigma_zz(self) -> np.ndarray | None:
        return self.stress[:, 2, 2] if self.stress.shape[1] == 3 else None

    @property
    def normal_stress(self) -> np.ndarray:
        """The rheometer's normal stress −σ_yy (positive: the network pushes the plates apart)."""
        return -self.sigma_yy

    def csv_text(self) -> str:
        """One row per equilibrium: strain, stresses (pN/μm in 2D, pN/μm² in 3D), K, its
        affine part, the state's energies (pN·μm), the shares of K and the non-affine rms (μm)."""
        cols = {"gamma": self.gamma, "sigma_xy": self.sigma, "K": self.K,
                "K_over_G0": self.K / self.G0 if self.G0 else np.full_like(self.K, np.nan),
                "K_born": self.K_born, "sigma_xx": self.sigma_xx, "sigma_yy": self.sigma_yy}
        if self.sigma_zz is not None:
            cols["sigma_zz"] = self.sigma_zz
        cols["energy"] = self.energy
        cols.update({f"E_{k}": v for k, v in self.energy_parts.items()})
        cols.update({f"K_share_{k}": v for k, v in self.K_parts.items()})
        cols["nonaffine_rms"] = self.nonaffine_rms
        lines = [",".join(cols)]
        for i in range(self.gamma.size):
            lines.append(",".join(repr(float(v[i])) for v in cols.values()))
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """Plain JSON-ready dict (arrays as lists), the keys of ``semiflex stiffen --json``."""
        d = {"G0": self.G0, "G0_born": self.G0_born, "control": self.control,
             "gamma": self.gamma.tolist(), "sigma": self.sigma.tolist(), "K": self.K.tolist(),
             "K_born": self.K_born.tolist(), "sigma_xx": self.sigma_xx.tolist(),
             "sigma_yy": self.sigma_yy.tolist(), "energy": self.energy.tolist(),
             "nonaffine_rms": self.nonaffine_rms.tolist(),
             "energy_parts": {k: v.tolist() for k, v in self.energy_parts.items()},
             "K_fractions": {k: v.tolist() for k, v in self.K_parts.items()},
             "converged": self.converged, "stop_reason": self.stop_reason, "n_dof": self.n_dof,
             "points_requested": int(self.requested.size), "points_reached": int(self.gamma.size),
             "substeps": self.substeps, "rejected": self.rejected, "snaps": self.snaps,
             "newton_iterations": self.newton_iterations, "wall_s": self.wall_s, "phi": self.phi,
             "gamma_reached": self.gamma_reached, "K_reached": self.K_reached}
        if self.sigma_zz is not None:
            d["sigma_zz"] = self.sigma_zz.tolist()
        return d


def even_normal_stress(plus: StiffeningCurve, minus: StiffeningCurve) -> dict:
    """The normal stress of shear as a rheologist means it, from sweeps to +γ and −γ at the
    same |γ|: σ_N = ½[σ_yy(γ) + σ_yy(−γ)] and σ_N,xx likewise, the part even in γ (a finite
    random sample also has a part odd in γ, C_yyxy γ + …, from its anisotropy, which averages to
    zero over samples of an isotropic network but not in one), with the odd shear stress
    σ = ½[σ_xy(γ) − σ_xy(−γ)]. Returns {"gamma", "sigma", "sigma_yy", "sigma_xx", "ratio"}
    (ratio σ_N/σ; > 0: the network pulls the plates together, a negative rheometer normal stress)."""
    n = min(plus.gamma.size, minus.gamma.size)
    if n == 0 or not np.allclose(plus.gamma[:n], -minus.gamma[:n], rtol=1e-12, atol=0):
        raise InputError("the two sweeps must reach the same strains with opposite signs")
    g = plus.gamma[:n]
    sig = 0.5 * (plus.sigma[:n] - minus.sigma[:n])
    syy = 0.5 * (plus.sigma_yy[:n] + minus.sigma_yy[:n])
    sxx = 0.5 * (plus.sigma_xx[:n] + minus.sigma_xx[:n])
    return {"gamma": g, "sigma": sig, "sigma_yy": syy, "sigma_xx": sxx,
            "ratio": np.divide(syy, sig, out=np.full_like(sig, np.nan), where=sig != 0)}


class _Recorder:
    """Accumulates the per-equilibrium quantities of a sweep."""

    def __init__(self, model, t, m):
        self.model, self.t, self.m = model, t, m
        self.rows: list[dict] = []

    def add(self, x, g, F, lr, dF):
        model = self.model
        S = stress_tensor(model, x, F)
        part = model.partition(x, F)
        tot = model.term_totals(part)
        v = lr.nonaffine_field(dF)
        q = model.group_totals(model.quadratic_energies(x, F, v, dF))
        qt = model.term_totals(q)
        qs = sum(qt.values())
        u = model.displacements(x)
        u = u - u.mean(axis=0)
        self.rows.append(dict(
            gamma=float(g), sigma=float(self.t @ S @ self.m), K=lr.along(self.t, self.m),
            K_born=lr.along(self.t, self.m, born=True),
            stress=S, energy=float(sum(tot.values())), parts=tot,
            kparts={k: (w / qs if qs > 0 else float("nan")) for k, w in qt.items()},
            rms=float(np.sqrt(np.mean(np.einsum("ij,ij->i", u, u)))), x=x))

    def curve(self, *, G0, G0_born, control, requested, converged, stop_reason, counters, wall,
              phi, director, keep_states, reached) -> StiffeningCurve:
        """``reached``: (γ, K, x) of the last equilibrium the continuation reached."""
        r = self.rows
        names = sorted({k for row in r for k in row["parts"]}) if r else []
        D = self.model.dim
        return StiffeningCurve(
            gamma=np.array([w["gamma"] for w in r]), sigma=np.array([w["sigma"] for w in r]),
            K=np.array([w["K"] for w in r]), K_born=np.array([w["K_born"] for w in r]),
            stress=np.array([w["stress"] for w in r]).reshape(-1, D, D),
            energy=np.array([w["energy"] for w in r]),
            energy_parts={k: np.array([w["parts"].get(k, 0.0) for w in r]) for k in names},
            K_parts={k: np.array([w["kparts"].get(k, 0.0) for w in r]) for k in names},
            nonaffine_rms=np.array([w["rms"] for w in r]), G0=float(G0), G0_born=float(G0_born),
            control=control, requested=np.asarray(requested, float), converged=bool(converged),
            stop_reason=stop_reason, n_dof=int(self.model.n_free), wall_s=wall, phi=float(phi),
            director=float(director), states=tuple(w["x"] for w in r) if keep_states else (),
            gamma_reached=float(reached[0]), K_reached=float(reached[1]),
            state_reached=np.array(reached[2]) if keep_states else None, **counters)


class _Branch:
    """Continuation of the equilibrium branch in γ: the state, its linear response, counters."""

    def __init__(self, model, Fof, dF, x, g, lr, *, tol, solver, newton_maxiter, min_step, max_step=MAX_STEP,
                 progress: ProgressCallback | None = None):
        self.model, self.Fof, self.dF = model, Fof, dF
        self.progress = progress  # the correctors' "minimise" and the responses' "response" stages
        self.x, self.g, self.lr = x, float(g), lr
        self.tol, self.solver, self.maxiter, self.min_step = tol, solver, newton_maxiter, min_step
        self.max_step = float(max_step)
        self.counters = dict(substeps=0, rejected=0, snaps=0, newton_iterations=0)
        self.L = float(np.max(model.network.box.lengths))

    def _correct(self, xp, g, maxiter, step_vec=None, step=0.0):
        """Newton from xp at γ = g: (the result if it converged on the branch, else None; the
        last iterate, or None when the start is outside the energy's domain; whether it converged)."""
        try:
            r = minimize_newton(self.model, self.Fof(g), xp, tol=self.tol, maxiter=maxiter, solver=self.solver,
                                progress=self.progress)
        except NumericalError:  # the start lies outside the energy's domain (entropic full extension)
            log.debug("γ = %.6g (step %.3g): the start is outside the energy's domain", g, step)
            return None, None, False
        self.counters["newton_iterations"] += r.iterations
        if not r.converged:
            log.debug("γ = %.6g (step %.3g): corrector failed after %d iterations (%s)", g, step, r.iterations,
                      r.message)
            return None, r.x, False
        if step_vec is not None and not _on_branch(r.x, xp, step_vec, step, self.L):
            log.debug("γ = %.6g (step %.3g): the corrector left the branch", g, step)
            return None, r, True
        return r, r.x, True

    def _stable(self, r, g):
        """The linear response at the corrected state, or None when there is none to continue
        from: E_uu indefinite (the corrector stopped at a saddle, or at a fold of the branch)."""
        if r is None:
            return None
        try:
            return linear_response(self.model, self.Fof(g), r.x, tol=self.tol, solver=self.solver, progress=self.progress)
        except (NotRigidError, ConvergenceError) as exc:
            log.debug("γ = %.6g: no linear response at the corrected state (%s)", g, exc)
            return None

    def _snap(self, target: float):
        """Where the branch ends (steps down to min_step fail): relax from the last equilibrium,
        without predictor, at γ + s for s in SNAP_STEPS (a start just past a fold can converge onto
        the saddle that annihilates the branch there; a little further on, the descent leaves it),
        with 10 × SNAP_MAXITER iterations; a relaxation that ends on a saddle (zero force, E_uu
        indefinite) is restarted from it displaced by a fixed pseudo-random field of rms
        SADDLE_KICK × the box side (Newton cannot leave a saddle, the energy is bounded below,
        so a minimum exists). Returns (result, response, s) of the first stable equilibrium
        found, or None."""
        for s in SNAP_STEPS:
            s = min(s, target - self.g)
            r, last, _ = self._correct(self.x, self.g + s, 10 * SNAP_MAXITER)
            lr = self._stable(r, self.g + s)
            if lr is None and last is not None:
                kick = np.random.default_rng(0).standard_normal(last.size) * (SADDLE_KICK * self.L)
                r, _, _ = self._correct(last + kick, self.g + s, 10 * SNAP_MAXITER)
                lr = self._stable(r, self.g + s)
            if lr is not None:
                return r, lr, s
            if s >= target - self.g:
                break
        return None

    def advance(self, target: float, h: float) -> tuple[float, str]:
        """Continue to γ = target with first step h; returns (the next step, '' or why it ended)."""
        fails = 0
        while self.g < target:
            step = min(h, self.max_step, target - self.g)
            if target - (self.g + step) < 1e-12 * max(1.0, abs(target)):
                step = target - self.g
            v = self.lr.nonaffine_field(self.dF)
            xp = self.x + step * v
            r, last, converged = self._correct(xp, self.g + step, self.maxiter, step * v, step)
            lr = self._stable(r, self.g + step)
            snapped = None
            if lr is None:
                self.counters["rejected"] += 1
                fails += 1
                if not converged and last is not None:
                    # the corrector ran out of iterations: continued as one long relaxation from
                    # its last iterate (past a fold it fails however small the step — measured:
                    # steps halved from 0.01 to 3e-4 near γ = 0.14 of a 107k-DOF network, every
                    # corrector at 12 iterations, ~8 s each)
                    r, _, _ = self._correct(last, self.g + step, SNAP_MAXITER)
                    lr = self._stable(r, self.g + step)
                elif converged and r is None and fails >= SNAP_AFTER:
                    # an equilibrium off the branch (``last`` is that result; an on-branch state
                    # that is unstable, a saddle, comes back as r with last = its x, and is not
                    # accepted): the branch has ended (a fold) and this is where the network snaps to
                    r = last
                    lr = self._stable(r, self.g + step)
                if lr is not None:
                    snapped = (r, lr, step)
                if snapped is None and step > self.min_step:
                    h = 0.5 * step
                    continue
                if snapped is None:
                    snapped = self._snap(target)
                if snapped is None:
                    return h, (f"no stable equilibrium found beyond γ = {self.g:.6g} (steps down to {step:.2g} "
                               f"and relaxations up to {SNAP_STEPS[-1]:g} further failed): the branch ends "
                               "(strain locking or an instability)")
                r, lr, step = snapped
                self.counters["snaps"] += 1
                log.debug("γ = %.6g: relaxed onto a stable equilibrium (a snap-through) after %d refused steps",
                          self.g + step, fails)
            self.x, self.g, self.lr = r.x, self.g + step, lr
            self.counters["substeps"] += 1
            fails = 0
            h = 2.0 * step
        return h, ""


def _solver(solver, backend):
    from semiflex.solve.linalg import SymmetricSolver

    return SymmetricSolver(backend) if solver is None else solver


def strain_stiffening(model, gammas, *, phi: float = 0.0, director: float = 0.0, x0=None,
                      tol: float = 1e-6, max_stress: float | None = None, backend: str = "auto",
                      solver=None, newton_maxiter: int = NEWTON_MAXITER, min_step: float = MIN_STEP,
                      max_step: float = MAX_STEP, keep_states: bool = False,
                      progress: ProgressCallback | None = None) -> StiffeningCurve:
    """Strain-controlled sweep through the strains ``gammas`` (all positive and increasing, or
    all negative and decreasing: away from γ = 0) from the reference state (``x0`` at γ = 0, default x = 0: must be an equilibrium), by continuation
    (module docstring), recording K, σ, the stress tensor, the partitions and the non-affinity at
    every requested strain. ``max_stress``: stop after the first point whose |σ| exceeds it.
    The sweep stops early (``converged`` False, ``stop_reason`` says why; the points reached are
    kept) when the branch ends. ``progress`` gets stage ``"stiffen"`` (done = points recorded,
    total = requested, info gamma, K_over_G0, sigma), and the ``"minimise"`` stage of every
    corrector and the ``"response"`` stages of every linear response on the way. Raises NotRigidError if the network has
    no linear response at γ = 0 (floppy)."""
    t0 = time.perf_counter()
    gammas = np.asarray(gammas, float).ravel()
    sign = 1.0 if gammas.size and gammas[0] > 0 else -1.0
    a = sign * gammas  # |γ|, the continuation parameter
    if gammas.size == 0 or not np.all(np.isfinite(gammas)) or a[0] <= 0 or np.any(np.diff(a) <= 0):
        raise InputError("the strains of a stiffening sweep must move away from γ = 0: all positive and "
                         "increasing, or all negative and decreasing")
    if max_stress is not None and not (np.isfinite(max_stress) and max_stress > 0):
        raise InputError(f"the stress ceiling must be a positive stress, got {max_stress!r}")
    t, m, Fof = _axes(model, phi, director)
    dF = np.outer(t, m)
    solver = _solver(solver, backend)
    x = model.zeros() if x0 is None else np.asarray(x0, float)
    lr0 = linear_response(model, Fof(0.0), x, tol=tol, solver=solver, progress=progress)
    G0, G0b = lr0.along(t, m), lr0.along(t, m, born="stretch")
    if not (np.isfinite(max_step) and max_step > 0 and 0 < min_step <= max_step):
        raise InputError(f"steps must satisfy 0 < min_step ≤ max_step, got {min_step!r}, {max_step!r}")
    br = _Branch(model, lambda q: Fof(sign * q), sign * dF, x, 0.0, lr0, tol=tol, solver=solver,
                 newton_maxiter=newton_maxiter, min_step=min_step, max_step=max_step, progress=progress)
    rec = _Recorder(model, t, m)
    h = float(a[0])
    why = ""
    for k, gt in enumerate(gammas):
        spacing = a[k] - (a[k - 1] if k else 0.0)
        h, why = br.advance(float(a[k]), min(h, spacing))
        if why:
            break
        rec.add(br.x, sign * br.g, Fof(sign * br.g), br.lr, dF)
        row = rec.rows[-1]
        report(progress, "stiffen", k + 1, gammas.size, gamma=float(gt), K_over_G0=row["K"] / G0 if G0 else np.nan,
               sigma=row["sigma"])
        log.info("stiffen: γ = %.5g, K/G0 = %.5g, σ = %.5g", gt, row["K"] / G0 if G0 else np.nan, row["sigma"])
        if max_stress is not None and abs(row["sigma"]) > max_stress:
            why = f"stress ceiling {max_stress:g} reached at γ = {gt:.6g}"
            break
    done = len(rec.rows)
    ceiling = why.startswith("stress ceiling")
    return rec.curve(G0=G0, G0_born=G0b, control="strain", requested=gammas,
                     converged=(done == gammas.size) or ceiling, stop_reason=why, counters=br.counters,
                     wall=time.perf_counter() - t0, phi=phi, director=director, keep_states=keep_states,
                     reached=(sign * br.g, br.lr.along(t, m), br.x))


def prestress_sweep(model, sigmas, *, tol: float = 1e-6, backend: str = "auto", solver=None,
                    newton_maxiter: int = NEWTON_MAXITER, min_step: float = MIN_STEP,
                    max_step: float = MAX_STEP, keep_states: bool = False, progress: ProgressCallback | None = None) -> StiffeningCurve:
    """Stress-controlled differential measurement: for each prestress σ0 in ``sigmas``
    (increasing, > 0; pN/μm in 2D, pN/μm² in 3D) the equilibrium under the constant boundary
    force f = σ0·A/L_y of :mod:`semiflex.solve.stress` (Sec. 6.2.2; shear along x), then the
    small-amplitude K about it (exact linear response). Each prestress is approached from the
    last by continuation in σ: predictor δγ = δσ/K, x + δγ·dx/dγ; Newton on the bordered
    system; halving on failure. ``tol`` bounds the residual forces relative to the boundary
    force (as :func:`~semiflex.solve.stress.stress_equilibrium`). Same record as
    :func:`strain_stiffening` (``control`` = "stress", ``requested`` = the prestresses), and the
    same ``progress`` reports."""
    from semiflex.solve.minimize import force_scale
    from semiflex.solve.stress import StressControlled

    t0 = time.perf_counter()
    sig = np.asarray(sigmas, float).ravel()
    if sig.size == 0 or not np.all(np.isfinite(sig)) or sig[0] <= 0 or np.any(np.diff(sig) <= 0):
        raise InputError("the prestresses of a sweep must be positive and increasing")
    t, m, Fof = _axes(model, 0.0, 0.0)
    dF = np.outer(t, m)
    solver = _solver(solver, backend)
    Ly = float(model.network.box.Ly)
    L = float(np.max(model.network.box.lengths))
    mu_max = max(s.mu for s in model.network.species)  # pN: the residual scale of linear_response
    x = model.zeros()
    lr = linear_response(model, Fof(0.0), x, tol=tol, solver=solver, progress=progress)
    G0 = float(lr.G)
    G0b = float(lr.G_born_stretch)
    rec = _Recorder(model, t, m)
    counters = dict(substeps=0, rejected=0, snaps=0, newton_iterations=0)
    g, s_now = 0.0, 0.0
    h = float(sig[0])
    why = ""
    for k, st in enumerate(sig):
        h = min(h, st - (sig[k - 1] if k else 0.0))
        while s_now < st:
            K = float(lr.G)
            ds = min(h, st - s_now, max_step * K if K > 0 else np.inf)
            if st - (s_now + ds) < 1e-12 * abs(st):
                ds = st - s_now
            dg = ds / K if K > 0 else 0.0
            sc = StressControlled(model, (s_now + ds) * model.area / Ly)
            xp = x + dg * lr.nonaffine_field(dF)
            xe0 = sc.join(xp, (g + dg) * Ly)
            fs = force_scale(sc, np.eye(model.dim))
            # residual forces ≤ tol of the boundary force, and ≤ half of what the linear response
            # below accepts at this strain (tol·μ·|γ|): the boundary-force test alone, clipped to
            # 0.5·fs, accepted states that linear_response then refused at |γ| < 5e-3 (audit, stop 36)
            target = tol * min(abs(sc.force), 0.5 * mu_max * abs(g + dg))
            tol_mn = float(np.clip(target / fs, 1e-15, 0.5))
            try:
                r = minimize_newton(sc, np.eye(model.dim), xe0, tol=tol_mn, maxiter=newton_maxiter, solver=solver,
                                    progress=progress)
                counters["newton_iterations"] += r.iterations
                if not r.converged and r.iterations >= newton_maxiter:
                    # ran out of iterations: continued from its last iterate as one long relaxation,
                    # as the strain branch does (3D rods ended at σ = 4e-5 of a 5e-3 sweep without
                    # it while strain control went on: audit, stop 36); the branch tests below apply
                    r = minimize_newton(sc, np.eye(model.dim), r.x, tol=tol_mn, maxiter=SNAP_MAXITER, solver=solver,
                                        progress=progress)
                    counters["newton_iterations"] += r.iterations
                    counters["snaps"] += 1
                ok = r.converged and _on_branch(sc.split(r.x)[0], xp, xp - x, dg, L) and \
                    abs(sc.gamma(r.x) - g - dg) <= BRANCH_ETA * abs(dg) + 1e-9 * abs(dg)
            except NumericalError:
                ok = False
            if not ok:
                counters["rejected"] += 1
                if ds <= min_step * max(abs(st), 1e-300):
                    why = f"no equilibrium found beyond σ = {s_now:.6g}: the branch ends"
                    break
                h = 0.5 * ds
                continue
            xn, gn = sc.split(r.x)[0], sc.gamma(r.x)
            try:
                lr = linear_response(model, Fof(gn), xn, tol=tol, solver=solver, progress=progress)
            except ConvergenceError as exc:
                why = f"no linear response at σ = {s_now + ds:.6g}: {exc}"
                break
            x, g, s_now = xn, gn, s_now + ds
            counters["substeps"] += 1
            h = 2.0 * ds
        if why:
            break
        rec.add(x, g, Fof(g), lr, dF)
        report(progress, "stiffen", k + 1, sig.size, gamma=float(g), K_over_G0=rec.rows[-1]["K"] / G0 if G0 else np.nan,
               sigma=float(st))
    return rec.curve(G0=G0, G0_born=G0b, control="stress", requested=sig, converged=len(rec.rows) == sig.size,
                     stop_reason=why, counters=counters, wall=time.perf_counter() - t0, phi=0.0, director=0.0,
                     keep_states=keep_states, reached=(g, lr.along(t, m), x))


@dataclass(frozen=True)
class CriticalStrain:
    """Onset of stretching in a sub-isostatic network: γ_c where the differential modulus K
    first reaches ``K_threshold`` = G0^(1−level)·G_born^level, the point at fraction ``level`` (½:
    the geometric mean) of the way on a log scale from the bending scale G0 (the linear modulus)
    to the stretching scale G_born (the affine modulus of stretching at γ = 0), bracketed to (lo, hi) by
    bisection; and the exponent f of K ∝ (γ − γ_c)^f fitted over ``fit_interval`` (strains; NaN
    with ``fit_note`` when fewer than 3 points qualify). Moduli pN/μm (2D)."""

    gamma_c: float
    bracket: tuple[float, float]
    level: float
    K_threshold: float
    exponent: float
    exponent_stderr: float
    fit_interval: tuple[float, float]
    fit_points: int
    fit_note: str
    bisections: int

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def critical_strain(model, curve: StiffeningCurve, *, level: float = 0.5, rtol: float = 1e-3,
                    fit_max_excess: float = 1.0, tol: float = 1e-6, backend: str = "auto",
                    max_bisections: int = 40) -> CriticalStrain:
    """γ_c of a strain sweep (:func:`strain_stiffening` with ``keep_states=True``): the first
    recorded strain where K reaches the threshold (:class:`CriticalStrain`) brackets the onset
    with the point before (γ = 0 before the first); the bracket is bisected, each trial continued
    from the lower equilibrium, until its width is ≤ ``rtol``·γ_c. For κ → 0 the threshold
    falls to 0 with G0 while K above γ_c stays on the stretching scale, so γ_c tends to the
    critical strain of the central-force network. The exponent f of K ∝ (γ − γ_c)^f (Sharma et
    al., Nat. Phys. 12, 584 (2016)) is the least-squares slope of log K against log(γ − γ_c) over
    the recorded points above γ_c with K above the threshold and γ − γ_c ≤ ``fit_max_excess``·γ_c.
    InputError if the curve has no states or never reaches the threshold."""
    if curve.control != "strain" or not curve.states or not np.all(curve.gamma > 0):
        raise InputError("critical_strain needs a strain sweep to positive strains run with keep_states=True")
    if not 0 < level < 1:
        raise InputError(f"the level is a fraction in (0, 1) of the way from G0 to G_born, got {level!r}")
    if not (curve.G0 > 0 and curve.G0_born > curve.G0):
        raise InputError(f"no bending-to-stretching scale: G0 = {curve.G0:.3g}, G_born = {curve.G0_born:.3g} pN/μm")
    thr = float(curve.G0 ** (1 - level) * curve.G0_born ** level)
    hit = np.flatnonzero(curve.K >= thr)
    if hit.size == 0:
        raise InputError(f"K never reaches the onset threshold {thr:.3g} pN/μm (G0 = {curve.G0:.3g}, G_born = "
                         f"{curve.G0_born:.3g}) up to γ = {curve.gamma[-1]:.3g}: no onset in this sweep "
                         "(extend it with a larger maximum strain)")
    k = int(hit[0])
    t, m, Fof = _axes(model, curve.phi, curve.director)
    dF = np.outer(t, m)
    solver = _solver(None, backend)
    if k == 0:
        lo_x, lo_g = model.zeros(), 0.0
    else:
        lo_x, lo_g = curve.states[k - 1], float(curve.gamma[k - 1])
    lo, hi = lo_g, float(curve.gamma[k])
    lr_lo = linear_response(model, Fof(lo_g), lo_x, tol=tol, solver=solver)
    n_bis = 0
    while hi - lo > rtol * hi and n_bis < max_bisections:
        mid = 0.5 * (lo + hi)
        br = _Branch(model, Fof, dF, lo_x, lo_g, lr_lo, tol=tol, solver=solver, newton_maxiter=NEWTON_MAXITER,
                     min_step=MIN_STEP)
        _, why = br.advance(mid, mid - lo_g)
        n_bis += 1
        if why:
            raise ConvergenceError(f"bisection for γ_c: {why}")
        K = br.lr.along(t, m)
        if K >= thr:
            hi = mid
        else:
            lo, lo_x, lo_g, lr_lo = mid, br.x, br.g, br.lr
    gc = 0.5 * (lo + hi)
    excess = curve.gamma - gc
    sel = (excess > 0) & (curve.K >= thr) & (excess <= fit_max_excess * gc)
    note = ""
    if sel.sum() >= 3:
        X, Y = np.log(excess[sel]), np.log(curve.K[sel])
        A = np.vstack([X, np.ones_like(X)]).T
        coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
        s2 = float(np.sum((Y - A @ coef) ** 2)) / max(int(sel.sum()) - 2, 1)
        f, fe = float(coef[0]), float(np.sqrt(s2 * np.linalg.inv(A.T @ A)[0, 0]))
        interval = (float(curve.gamma[sel].min()), float(curve.gamma[sel].max()))
    else:
        f = fe = float("nan")
        interval = (float("nan"), float("nan"))
        note = (f"{int(sel.sum())} recorded points above γ_c with K above the threshold and γ − γ_c ≤ "
                f"{fit_max_excess:g}·γ_c: too few to fit the exponent (record more points near γ_c)")
    return CriticalStrain(gamma_c=float(gc), bracket=(float(lo), float(hi)), level=float(level), K_threshold=thr,
                          exponent=f, exponent_stderr=fe, fit_interval=interval, fit_points=int(sel.sum()),
                          fit_note=note, bisections=n_bis)
