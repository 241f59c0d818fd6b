"""Strain-controlled simple shear (Lees–Edwards) and the shear modulus from energies.

Every step is equilibrated from the previous step's state (quasi-static loading). G is
read off either from the energy, E/A = ½ G γ² + O(γ³) (as in Fig. 5.2), or from the
stress σ = (1/A) ∂E/∂γ. A finite sample responds differently to +γ and −γ, so the
default estimate from energies is symmetric: G = [E(+γ) + E(−γ)] / (A γ²), which cancels
the cubic term.

``phi`` is the shear angle of :mod:`semiflex.box` (from the shear direction to a director at
lab angle ``director``, default x): φ = +π/4 stretches the director, −π/4 compresses it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from semiflex.box import rotated_shear, shear_axes
from semiflex.errors import ConvergenceError, InputError
from semiflex.driver import Driver, Each
from semiflex.progress import ProgressCallback, report
from semiflex.solve.minimize import MinimizeResult, minimize_lbfgsb, minimize_newton

METHODS = ("newton", "lbfgsb")


def _minimizer(method: str):
    if method == "newton":
        return minimize_newton
    if method == "lbfgsb":
        return minimize_lbfgsb
    raise InputError(f"method must be one of {METHODS}, got {method!r}")


def check_strain(gamma: float) -> float:
    """γ as a float inside its stated range (semiflex.limits, docs/formats.md), else InputError."""
    from semiflex import limits

    return limits.check("strain", gamma, "shear strain γ")


@dataclass(frozen=True)
class StrainSweep:
    """Energies and stresses along a quasi-static strain path.

    gammas : (n,) applied strains; energy : (n,) pN·μm; stress : (n,) σ = ∂E/∂γ / A, pN/μm;
    steps : the minimiser result of every step (all must be converged to be used).
    phi, director : shear angle and director lab angle (radians, :mod:`semiflex.box`).
    """

    gammas: np.ndarray
    energy: np.ndarray
    stress: np.ndarray
    area: float
    phi: float
    steps: tuple[MinimizeResult, ...] = field(repr=False)
    states: tuple[np.ndarray, ...] = field(repr=False, default=())
    director: float = 0.0

    @property
    def converged(self) -> bool:
        return all(s.converged for s in self.steps)

    def require_converged(self) -> None:
        bad = [(float(g), s) for g, s in zip(self.gammas, self.steps) if not s.converged]
        if bad:
            steps = ", ".join(f"γ = {g:g} ({s.message}; residual {s.residual:.3g})" for g, s in bad)
            raise ConvergenceError(f"strain steps did not converge: {steps}; nothing is reported from them "
                                   f"(a state is converged to the tolerance of its strain increments, so a step far "
                                   f"smaller than its strain, |Δγ| ≲ 1e-6·|γ|, is below round-off)")

    def modulus_fit(self, degree: int = 4) -> float:
        """G from a polynomial fit of E/A vs γ through the origin (Fig. 5.2): 2 × the γ² coefficient."""
        self.require_converged()
        g = self.gammas
        if g.size < 2:
            raise InputError("a polynomial fit needs at least 2 strain points")
        deg = int(min(degree, g.size + 1))
        powers = np.arange(2, deg + 1)
        A = g[:, None] ** powers[None, :]
        coef, *_ = np.linalg.lstsq(A, self.energy / self.area, rcond=None)
        return float(2.0 * coef[0])

    def tangent_modulus(self) -> np.ndarray:
        """G_γ = d²(E/A)/dγ² = dσ/dγ by central differences of the stress (Figs. 5.4–5.7)."""
        self.require_converged()
        return np.gradient(self.stress, self.gammas)


def step_tols(tol: float, gammas, from_reference: bool = True) -> np.ndarray:
    """The residual tolerance of each state of a sweep through ``gammas`` that resolves the
    differences between neighbouring states.

    The residual is measured against μ·|γ| (:func:`~semiflex.solve.minimize.force_scale`),
    but two neighbouring states differ only by the forces of their increment, ~μ·|Δγ|. With
    |Δγ| < tol·|γ| the second state starts converged and returns the first unchanged, and
    every difference of the two (the stress for K(γ), the energy changes of the buckling
    measure B) reads the affine change alone: 0.01 → 0.01000001 gave B = 0.99996 instead of
    0.677. Each state's tolerance is therefore ``tol`` × the smaller of |Δγ|/|γ| to its two
    neighbours (capped at 1; the first state's lower neighbour is the reference state γ = 0
    when ``from_reference``), so both ends of every increment are resolved to ``tol`` of it. A
    step too small to resolve above round-off then fails to converge, and is refused, instead of
    being reported."""
    g = np.asarray(gammas, float)
    out = np.full(g.shape, float(tol))
    for i, gi in enumerate(g):
        nb = ([g[i - 1]] if i > 0 else [0.0] if from_reference else []) + ([g[i + 1]] if i + 1 < g.size else [])
        for h in nb:
            if h != gi:
                out[i] = min(out[i], tol * abs(gi - h) / max(abs(gi), abs(h)))
    return out


def strain_sweep(model, gammas, *, method: str = "newton", phi: float = 0.0, director: float = 0.0,
                 tol: float = 1e-6, x0=None, progress: ProgressCallback | None = None,
                 **solver_kw) -> StrainSweep:
    """Shear ``rotated_shear(γ, phi, director)`` (shear angle φ to the director, radians; see
    :mod:`semiflex.box`) through the strains ``gammas`` in order, each step started from
    the previous equilibrium and converged to ``tol`` of the strain increments to its
    neighbours (:func:`step_tols`). σ = t̂·(∂E/∂F)·m̂ / A along the same shear axes.
    ``progress`` (:mod:`semiflex.progress`) gets stage ``"sweep"`` (done = strain steps
    finished, info gamma and energy pN·μm) and the minimiser's ``"minimise"`` of every step."""
    run = _minimizer(method)
    if method == "newton" and "solver" not in solver_kw:  # one symbolic analysis for the whole sweep
        from semiflex.solve.linalg import SymmetricSolver

        solver_kw["solver"] = SymmetricSolver(solver_kw.pop("backend", "auto"))
    gammas = np.array([check_strain(g) for g in np.atleast_1d(gammas)], float)
    t, n = shear_axes(phi, director, model.dim)
    x = model.zeros() if x0 is None else np.asarray(x0, float)
    tols = step_tols(tol, gammas, from_reference=x0 is None)  # a caller's x0: its strain is unknown

    def equilibrium(step):
        """One step: the equilibrium at strain g, started from the previous one; (result, σ)."""
        nonlocal x
        g, tol_g = step
        F = rotated_shear(g, phi, director, model.dim)
        r = run(model, F, x, tol=tol_g, progress=progress, **solver_kw)
        x = r.x
        return r, float(t @ model.gradient_F(x, F) @ n) / model.area

    sweep = Each(list(zip(gammas, tols)), equilibrium)
    Driver(sweep).attach(lambda s: report(progress, "sweep", s.nsteps, len(gammas), gamma=float(gammas[s.nsteps - 1]),
                                          energy=float(s.last[0].energy), converged=s.last[0].converged),
                         at_start=False).run()
    steps = tuple(r for r, _ in sweep.results)
    return StrainSweep(gammas, np.array([r.energy for r in steps]), np.array([sg for _, sg in sweep.results]),
                       model.area, float(phi), steps, tuple(r.x for r in steps), float(director))


@dataclass(frozen=True)
class EnergyModulus:
    """G = [E(+γ) + E(−γ)]/(A γ²) from two converged equilibria, with both results."""

    G: float
    G_plus: float
    G_minus: float
    gamma: float
    plus: MinimizeResult = field(repr=False)
    minus: MinimizeResult = field(repr=False)
    wall_s: float = 0.0

    @property
    def converged(self) -> bool:
        return self.plus.converged and self.minus.converged

    @property
    def residual(self) -> float:
        return max(self.plus.residual, self.minus.residual)


def energy_modulus(model, gamma: float = 1e-3, *, method: str = "newton", phi: float = 0.0,
                   director: float = 0.0, tol: float = 1e-6, require: bool = True,
                   progress: ProgressCallback | None = None, **solver_kw) -> EnergyModulus:
    """Symmetric finite-strain estimate of G from equilibria at ±γ (each from the affine map
    of the reference state), sheared at angle φ to the director (:mod:`semiflex.box`).
    Raises ConvergenceError unless both converged (``require``). ``progress``: the
    minimiser's ``"minimise"`` reports of both equilibria (:mod:`semiflex.progress`)."""
    gamma = check_strain(gamma)
    if gamma == 0:
        raise InputError("the strain for an energy-based modulus must be nonzero")
    run = _minimizer(method)
    if method == "newton" and "solver" not in solver_kw:
        from semiflex.solve.linalg import SymmetricSolver

        solver_kw["solver"] = SymmetricSolver(solver_kw.pop("backend", "auto"))
    t0 = time.perf_counter()
    rp = run(model, rotated_shear(gamma, phi, director, model.dim), tol=tol, progress=progress, **solver_kw)
    rm = run(model, rotated_shear(-gamma, phi, director, model.dim), tol=tol, progress=progress, **solver_kw)
    if require:
        rp.require("a shear modulus")
        rm.require("a shear modulus")
    A = model.area
    Gp = 2 * rp.energy / (A * gamma**2)
    Gm = 2 * rm.energy / (A * gamma**2)
    return EnergyModulus(0.5 * (Gp + Gm), Gp, Gm, gamma, rp, rm, time.perf_counter() - t0)
