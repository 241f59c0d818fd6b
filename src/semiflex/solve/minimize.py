"""Equilibrium at fixed cell deformation F: L-BFGS-B (the dissertation's baseline) and a
sparse Newton method with a line search and Hessian shifts for indefinite Hessians.

Both return a :class:`MinimizeResult`. Convergence is judged on the residual force:
``residual = max|∂E/∂u| / force_scale`` where ``force_scale`` = μ_max·max(‖F − I‖_max, 1e-8)
is the tension in a filament stretched affinely by the applied strain (pN). A result with
``converged=False`` must not be used for a modulus (:meth:`MinimizeResult.require`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy  # scipy.optimize loads on first use (SciPy ≥ 1.9): only L-BFGS-B needs it

from semiflex.errors import ConvergenceError, InputError, NumericalError
from semiflex.progress import ProgressCallback, report
from semiflex.solve.linalg import SHIFT, NotPositiveDefinite, SymmetricSolver

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MinimizeResult:
    """Outcome of one equilibration. Energies pN·μm, forces pN, times s."""

    x: np.ndarray = field(repr=False)
    energy: float
    converged: bool
    iterations: int
    residual: float
    force_scale: float
    wall_s: float
    method: str
    message: str = ""
    n_evaluations: int = 0
    n_factorizations: int = 0
    backend: str = ""

    def require(self, what: str = "this result") -> "MinimizeResult":
        """Raise ConvergenceError unless converged."""
        if not self.converged:
            raise ConvergenceError(
                f"{self.method} did not converge ({self.message}; residual {self.residual:.3g} "
                f"after {self.iterations} iterations): refusing to report {what}")
        return self


def force_scale(model, F) -> float:
    F = model._check_F(F)
    mu = max(s.mu for s in model.network.species)
    return float(mu * max(np.abs(np.asarray(F) - np.eye(F.shape[0])).max(), 1e-8))


def _check_tol(tol):
    if not (0 < tol < 1):
        raise InputError(f"tolerance must lie in (0, 1), got {tol}")


def minimize_lbfgsb(model, F, x0=None, *, tol: float = 1e-6, maxiter: int = 200_000, m: int = 10,
                    progress: ProgressCallback | None = None) -> MinimizeResult:
    """L-BFGS-B (scipy) on E(u; F), the dissertation's method (Sec. 2.2), as the baseline.

    Stops when max|g| ≤ tol·force_scale (``pgtol``); the relative-reduction test on f that
    stopped the original code early is disabled (``ftol`` at machine precision).
    ``progress`` (:mod:`semiflex.progress`) gets stage ``"minimise"`` after every iteration:
    done = iterations, total None, info energy (pN·μm) and residual (the convergence measure,
    NaN when the iterate is not the last point evaluated), and a last report with total = done
    and ``converged``; raising StopIteration in it stops the run with an unconverged result.
    """
    _check_tol(tol)
    t0 = time.perf_counter()
    x0 = model.zeros() if x0 is None else np.asarray(x0, float)
    fs = force_scale(model, F)
    nev = [0]
    last = {}  # the last evaluated point, its energy and gradient (for the progress report)

    def fun(x):
        nev[0] += 1
        E_, g_ = model.value_and_gradient(x, F)
        if progress is not None:
            last.update(x=np.array(x), E=E_, g=g_)  # a copy: the optimiser may reuse its buffer
        return E_, g_

    callback = None
    if progress is not None:
        it = [0]

        def callback(xk):
            it[0] += 1
            same = "x" in last and np.array_equal(last["x"], xk)
            report(progress, "minimise", it[0], None, method="lbfgsb",
                   energy=float(last["E"]) if same else float("nan"),
                   residual=float(np.abs(last["g"]).max() / fs) if same and last["g"].size else float("nan"))

    res = scipy.optimize.minimize(fun, x0, jac=True, method="L-BFGS-B", callback=callback,
                                  options={"maxiter": maxiter, "maxfun": 4 * maxiter, "maxcor": m,
                                           "gtol": tol * fs, "ftol": 1e-300})
    E, g = model.value_and_gradient(res.x, F)
    resid = float(np.abs(g).max() / fs) if g.size else 0.0
    if progress is not None:  # the last report: total = done, the minimisation has ended
        n_it = max(int(res.nit), it[0])
        try:
            report(progress, "minimise", n_it, n_it, method="lbfgsb", energy=float(E), residual=resid,
                   converged=bool(resid <= tol))
        except StopIteration:  # a callback that stops the run (e.g. at a deadline): it has stopped
            pass
    log.info("lbfgsb: %s after %d iterations, residual %.3g", res.message, res.nit, resid)
    return MinimizeResult(res.x, E, bool(resid <= tol), int(res.nit), resid, fs,
                          time.perf_counter() - t0, "lbfgsb", str(res.message), nev[0])


def minimize_newton(model, F, x0=None, *, tol: float = 1e-6, maxiter: int = 200,
                    backend: str = "auto", solver: SymmetricSolver | None = None,
                    progress: ProgressCallback | None = None) -> MinimizeResult:
    """Damped Newton on the assembled sparse Hessian.

    Each iteration factorises E_uu (+ τI if it is not positive definite: τ on the ladder of
    :data:`semiflex.solve.linalg.SHIFT`, from the last τ/3 up by ×3 until the factorisation
    succeeds and gives a descent direction; a τ below 1e-10 × mean|diag E_uu| is 0; the rung is
    found by galloping where the backend's refusals cost a full factorisation, and from τ = 0 by
    bisection below the Gershgorin bound: the same rung in fewer factorisations; an iteration
    after one whose τ/3 was refused starts at τ without probing τ/3 again: the demo's Newton
    with cholespy in 29 factorisations instead of 33 on the same path, and on the other networks
    of benchmarks/bench_newton_shift.py 49 instead of 55 (35 iterations against 33), 26 instead
    of 24 (18 against 16) and 3 as before, the same minima) and backtracks
    along the Newton direction until the Armijo condition holds. Near a minimum τ = 0 and the
    convergence is quadratic. ``progress`` (:mod:`semiflex.progress`) gets stage
    ``"minimise"`` after every iteration: done = iterations, total None, info energy (pN·μm),
    residual and the shift τ; and a last report with total = done and ``converged``.
    """
    _check_tol(tol)
    t0 = time.perf_counter()
    solver = SymmetricSolver(backend) if solver is None else solver
    x = model.zeros() if x0 is None else np.array(x0, dtype=float)
    fs = force_scale(model, F)
    E, g = model.value_and_gradient(x, F)
    nev, it, msg = 1, 0, "maximum iterations reached"
    tau = 0.0
    held = False  # whether τ was kept at the last iteration because τ/3 was refused
    converged = False
    stalled = 0
    shifted = False  # whether the last factorisation needed τ > 0 (E_uu not positive definite)
    for it in range(1, maxiter + 1):
        resid = np.abs(g).max() / fs
        if resid <= tol:
            if shifted and not _positive_semidefinite(solver, model.hessian(x, F)):
                # forces vanish but E_uu has negative curvature: a saddle point, not an
                # equilibrium to report (zero modes, e.g. a hinged sub-cluster, are fine)
                msg = _SADDLE
            else:
                converged, msg = True, "residual force below tolerance"
            it -= 1
            break
        if stalled >= 4:
            msg = (f"stalled at residual {resid:.3g} (roundoff floor; very short segments make "
                   f"the Hessian ill-conditioned, see CrosslinkSpec.min_spacing)")
            it -= 1
            break
        H = model.hessian(x, F)
        # τ that could not fall at the last iteration is kept at this one without probing τ/3
        # first (the buckled filaments' negative curvature changes slowly); every backend does
        # so, and so follows the same path
        start = tau * SHIFT.shrink if held else tau
        try:
            # a direction is computed at once from its factor, so it stays valid (keeps_results)
            p, tau_new = SHIFT.escalate(lambda t: _newton_step(solver, H, g, t), H, start,
                                        accept=lambda p_: bool(np.all(np.isfinite(p_)) and g @ p_ < 0),
                                        gallop=not solver.failures_are_cheap, keeps_results=True)
        except NotPositiveDefinite:
            msg = "could not find a descent direction"
            break
        held = not held and tau > 0.0 and tau_new >= tau  # τ/3 was refused (or gave no descent)
        tau = tau_new
        shifted = tau > 0.0
        # backtracking Armijo line search
        step, gp = 1.0, float(g @ p)
        for _ in range(50):
            xn = x + step * p
            try:
                En, gn = model.value_and_gradient(xn, F)
            except NumericalError:  # trial point outside a law's domain (e.g. entropic full extension)
                step *= 0.5
                continue
            finally:
                nev += 1
            if En <= E + 1e-4 * step * gp:
                break
            # energy change lost in roundoff of the summed energy: judge by the force instead
            if abs(En - E) <= 1e-12 * max(abs(E), 1e-300) and np.abs(gn).max() < np.abs(g).max():
                break
            step *= 0.5
        else:
            msg = "line search failed"
            break
        # neither the energy (beyond roundoff) nor the force decreases: the floor is reached
        no_drop = (E - En) <= 1e-13 * abs(E) and np.abs(gn).max() >= 0.9 * np.abs(g).max()
        stalled = stalled + 1 if no_drop else 0
        x, E, g = xn, En, gn
        if progress is not None:
            report(progress, "minimise", it, None, method="newton", energy=float(E),
                   residual=float(np.abs(g).max() / fs), shift=float(tau))
    else:
        it = maxiter
    resid = float(np.abs(g).max() / fs)
    if not converged and resid <= tol and msg != _SADDLE:  # reached at the last iteration
        converged = not shifted or _positive_semidefinite(solver, model.hessian(x, F))
        if not converged:
            msg = _SADDLE
    wall = time.perf_counter() - t0
    if progress is not None:  # the last report: total = done, the minimisation has ended
        report(progress, "minimise", it, it, method="newton", energy=float(E), residual=resid,
               converged=bool(converged))
    log.info("newton: %s after %d iterations, residual %.3g, %d factorisations (%s), %.2f s",
             msg, it, resid, solver.n_factorizations, solver.backend, wall)
    return MinimizeResult(x, float(E), bool(converged), it, resid, fs, wall,
                          "newton", msg, nev, solver.n_factorizations, solver.backend)


_SADDLE = "converged to a stationary point that is not a minimum (E_uu has negative curvature)"


def _newton_step(solver, H, g, tau):
    """The Newton direction p = −(E_uu + τI)⁻¹ g."""
    return -solver.factor(H, shift=tau)(g)


def _positive_semidefinite(solver, H) -> bool:
    """Whether E_uu has no negative curvature (:meth:`ShiftPolicy.semidefinite`): zero modes
    pass, a saddle does not."""
    return SHIFT.semidefinite(solver, H)
