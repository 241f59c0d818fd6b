"""Data collapse of a normalised modulus onto one curve of L/λ, λ = ℓ_c (ℓ_c/ℓ_b)^z.

The planar networks of the dissertation collapse G/G_affine onto a master curve of L/λ with
z = 1/3 (4.1; Head et al.). For another model (3D rods, docs/results_3d.md) the exponent is a
result, not an input: :func:`collapse_exponent` scans z and measures, for each, how far the
points lie from one smooth curve of log(L/λ).

The measure: for each z, one polynomial of degree ``degree`` (default 3) in x = log(L/λ) is
fitted to log y of all points (every series pooled), and the mean squared residual is the
misfit. On a perfect collapse it is the scatter about the master curve (plus the polynomial's
own misfit, the same for all z near the best one); where series are offset it adds their
offsets. Its minimum over z is the collapse exponent; the spread is reported as the z range
within which the misfit stays within a factor ``tolerance`` of its minimum.

Near a rigidity threshold x* (in L/ℓ_c) the density may enter through its distance to x*:
:func:`threshold_collapse_exponent` scans q of X = (ℓ_b/L)(L/ℓ_c − x*)^q with x* measured
separately (the λ form is x* = 0, q = (1 + z)/z). A collapse exponent that is a property of the
data stays put when the lowest densities are left out; `tools/collapse_study.py` prints both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex.errors import InputError


@dataclass(frozen=True)
class CollapseFit:
    """Result of :func:`collapse_exponent`. ``z``: the exponent of the best collapse; ``z_range``:
    the z with misfit ≤ ``tolerance`` × the minimum; ``z_grid``, ``misfit``: the scan;
    ``misfit_at`` gives it at any listed z (e.g. the planar 1/3)."""

    z: float
    z_range: tuple[float, float]
    z_grid: np.ndarray
    misfit: np.ndarray
    tolerance: float
    n_points: int
    variable: str = "L/λ, λ = ℓ_c (ℓ_c/ℓ_b)^z"

    def misfit_at(self, z: float) -> float:
        return float(np.interp(z, self.z_grid, self.misfit))

    def to_dict(self) -> dict:
        return {"z": self.z, "z_range": list(self.z_range), "z_grid": self.z_grid.tolist(),
                "misfit": self.misfit.tolist(), "tolerance": self.tolerance, "n_points": self.n_points,
                "variable": self.variable}


def lambda_scaled(L_over_lc, lb_over_L, z):
    """L/λ with λ = ℓ_c (ℓ_c/ℓ_b)^z: (L/ℓ_c)^{1+z} (ℓ_b/L)^z (dimensionless, arrays broadcast)."""
    return np.asarray(L_over_lc, float) ** (1.0 + z) * np.asarray(lb_over_L, float) ** z


def collapse_misfit(x, y, degree: int = 3) -> float:
    """Mean squared residual of log y about one least-squares polynomial of ``degree`` in log x
    (x > 0, y > 0)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    p = np.polynomial.Polynomial.fit(lx, ly, deg=min(int(degree), lx.size - 1))
    return float(np.mean((ly - p(lx)) ** 2))


def _check_data(a, b, y, what: str):
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    y = np.asarray(y, float)
    if not (a.shape == b.shape == y.shape and a.ndim == 1 and a.size >= 3):
        raise InputError(f"{what} needs three arrays of the same length (≥ 3 networks)")
    if not (np.all(a > 0) and np.all(b > 0) and np.all(y > 0) and np.all(np.isfinite(a + b + y))):
        raise InputError(f"{what} needs positive, finite L/ℓ_c, ℓ_b/L and y (floppy networks, "
                         "y = 0, have no logarithm: leave them out)")
    if np.unique(b).size < 2:
        raise InputError(f"{what} needs networks of at least two bending lengths")
    return a, b, y


def _scan(variable, grid, y, tolerance, degree, label, n) -> CollapseFit:
    r = np.array([collapse_misfit(variable(q), y, degree) for q in grid])
    k = int(np.argmin(r))
    ok = grid[r <= tolerance * r[k]]
    return CollapseFit(float(grid[k]), (float(ok.min()), float(ok.max())), grid, r, float(tolerance), int(n), label)


def threshold_collapse_exponent(L_over_lc, lb_over_L, y, threshold: float, q_grid=None, tolerance: float = 1.25,
                                degree: int = 3) -> CollapseFit:
    """The q of X = (ℓ_b/L)·(L/ℓ_c − x*)^q that best collapses ``y`` onto one curve of X, x* =
    ``threshold`` the rigidity threshold in L/ℓ_c, measured separately (not fitted here). Only the
    ratio of the two exponents matters for a collapse (any power of X collapses as well), so ℓ_b
    enters with power 1. With x* = 0 this is the λ form of :func:`collapse_exponent`, q = (1 + z)/z
    (the planar z = 1/3 is q = 4). Every network needs L/ℓ_c > x*. Misfit and range as there;
    ``q_grid`` default 0.2 … 8 in steps of 0.05. The result's ``z`` fields hold q."""
    a, b, y = _check_data(L_over_lc, lb_over_L, y, "threshold_collapse_exponent")
    x_star = float(threshold)
    if not (np.isfinite(x_star) and x_star >= 0 and np.all(a > x_star)):
        raise InputError(f"the threshold x* = {threshold!r} must be finite, ≥ 0 and below every L/ℓ_c "
                         f"(smallest {a.min():.4g})")
    qg = np.round(np.arange(0.2, 8.0 + 1e-9, 0.05), 12) if q_grid is None else np.asarray(q_grid, float)
    return _scan(lambda q: b * (a - x_star) ** q, qg, y, tolerance, degree,
                 f"(ℓ_b/L)·(L/ℓ_c − {x_star:g})^q", a.size)


def collapse_exponent(L_over_lc, lb_over_L, y, z_grid=None, tolerance: float = 1.25, degree: int = 3) -> CollapseFit:
    """The z of λ = ℓ_c (ℓ_c/ℓ_b)^z that best collapses ``y`` (e.g. G/G_Born, > 0) onto one curve
    of L/λ (module docstring). ``L_over_lc``, ``lb_over_L``, ``y``: one entry per network (at least
    two distinct ℓ_b, else z is not determined); ``z_grid``: the exponents scanned (default
    0 … 2 in steps of 0.01)."""
    a, b, y = _check_data(L_over_lc, lb_over_L, y, "collapse_exponent")
    zg = np.arange(0.0, 2.0 + 1e-9, 0.01) if z_grid is None else np.asarray(z_grid, float)
    return _scan(lambda z: lambda_scaled(a, b, z), zg, y, tolerance, degree, "L/λ, λ = ℓ_c (ℓ_c/ℓ_b)^z", a.size)
