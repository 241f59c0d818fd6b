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

    def misfit_at(self, z: float) -> float:
        return float(np.interp(z, self.z_grid, self.misfit))

    def to_dict(self) -> dict:
        return {"z": self.z, "z_range": list(self.z_range), "z_grid": self.z_grid.tolist(),
                "misfit": self.misfit.tolist(), "tolerance": self.tolerance, "n_points": self.n_points}


def lambda_scaled(L_over_lc, lb_over_L, z):
    """L/λ with λ = ℓ_c (ℓ_c/ℓ_b)^z: (L/ℓ_c)^{1+z} (ℓ_b/L)^z (dimensionless, arrays broadcast)."""
    return np.asarray(L_over_lc, float) ** (1.0 + z) * np.asarray(lb_over_L, float) ** z


def collapse_misfit(x, y, degree: int = 3) -> float:
    """Mean squared residual of log y about one least-squares polynomial of ``degree`` in log x
    (x > 0, y > 0)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    p = np.polynomial.Polynomial.fit(lx, ly, deg=min(int(degree), lx.size - 1))
    return float(np.mean((ly - p(lx)) ** 2))


def collapse_exponent(L_over_lc, lb_over_L, y, z_grid=None, tolerance: float = 1.25, degree: int = 3) -> CollapseFit:
    """The z of λ = ℓ_c (ℓ_c/ℓ_b)^z that best collapses ``y`` (e.g. G/G_Born, > 0) onto one curve
    of L/λ (module docstring). ``L_over_lc``, ``lb_over_L``, ``y``: one entry per network (at least
    two distinct ℓ_b, else z is not determined); ``z_grid``: the exponents scanned (default
    0 … 2 in steps of 0.01)."""
    a = np.asarray(L_over_lc, float)
    b = np.asarray(lb_over_L, float)
    y = np.asarray(y, float)
    if not (a.shape == b.shape == y.shape and a.ndim == 1 and a.size >= 3):
        raise InputError("collapse_exponent needs three arrays of the same length (≥ 3 networks)")
    if not (np.all(a > 0) and np.all(b > 0) and np.all(y > 0) and np.all(np.isfinite(a + b + y))):
        raise InputError("collapse_exponent needs positive, finite L/ℓ_c, ℓ_b/L and y (floppy networks, "
                         "y = 0, have no logarithm: leave them out)")
    if np.unique(b).size < 2:
        raise InputError("collapse_exponent needs networks of at least two bending lengths")
    zg = np.arange(0.0, 2.0 + 1e-9, 0.01) if z_grid is None else np.asarray(z_grid, float)
    r = np.array([collapse_misfit(lambda_scaled(a, b, z), y, degree) for z in zg])
    k = int(np.argmin(r))
    ok = zg[r <= tolerance * r[k]]
    return CollapseFit(float(zg[k]), (float(ok.min()), float(ok.max())), zg, r, float(tolerance), int(a.size))
