"""Closed-form (analytic) predictions of the dissertation.

Every function here is a pure function of its arguments. Units throughout:

* lengths (L, ⟨L⟩, ℓ_c, ℓ_b, λ, Λ_c) in μm;
* filament stretching modulus μ in pN, bending modulus κ in pN·μm²
  (bending length ℓ_b = sqrt(κ/μ) in μm);
* ρ is the **number** density of filaments N/A in 1/μm² (not the length density
  N⟨L⟩/A of eq. 3.7);
* 2D moduli (G, C_ijkl) in pN/μm.

Equation numbers refer to M. Bai, *Modeling the Mechanics of the Cytoskeleton*
(PhD dissertation, UCLA 2012): Sec. 3.2 (3.1–3.5), eqs. (4.1)–(4.2), Sec. 5.2
(5.1)–(5.8), Sec. 5.3 (buckling strain), Appendix A (A.1–A.19, polydisperse
ℓ_c and G_affine), Appendix B (B.1–B.13, nematic networks) and Appendix C
(dangling-end length distribution).

Integrals are evaluated to ~1e-11 relative accuracy with adaptive quadrature
(``scipy.integrate.quad``); the Poisson sums of (A.11) are done in closed form,
with a rapidly convergent power series (to machine precision) used for small λ
to avoid catastrophic cancellation.

Typos found in the printed equations (and corrected here):

* (A.14) prints N_c = ⟨λ⟩ − 1⟨e^{−λ}⟩; the correct sum is
  N_c = ⟨λ⟩ − (1 − ⟨e^{−λ}⟩), as in (3.4) and the numerator of (A.15).
* (B.13) prints exponents e^{−α cos θ} and e^{α sin θ}; the correct closed form
  has *prefactors*: cos θ · e^{−α} · erfi(√(2α) cos θ) + sin θ · e^{α} · erf(√(2α) sin θ)
  (see :func:`nematic_crossings_closed_form`).
* Appendix C prints the normalisation 1 − e^{−ω(1+ω)}; the correct one is
  P(n ≥ 2) = 1 − (1+ω) e^{−ω} (see :func:`dangling_end_pdf`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Protocol

import numpy as np
import scipy  # scipy.integrate/.optimize/.special load on first use (SciPy ≥ 1.9), not at import

from semiflex.errors import InputError, NumericalError

__all__ = [
    "poisson_crossings",
    "poisson_span_factor",
    "poisson_pair_count",
    "L_over_lc_monodisperse",
    "lc_monodisperse",
    "Lambda_c_polydisperse",
    "n_c_polydisperse",
    "lc_polydisperse",
    "L_over_lc_polydisperse",
    "g_affine_polydisperse",
    "g_affine_monodisperse",
    "g_affine_monodisperse_rho",
    "nonaffinity_length",
    "L_over_lambda",
    "nematic_alpha",
    "nematic_pdf",
    "nematic_crossings",
    "nematic_crossings_closed_form",
    "L_over_lc_nematic",
    "lc_nematic",
    "affine_elastic_tensor",
    "g_affine_nematic",
    "nematic_order",
    "dangling_end_pdf",
    "dangling_end_mean",
    "rho_for_L_over_lc",
    "rho_for_L_over_lambda",
    "critical_buckling_strain",
    "ISOSTATIC_Z_3D",
    "crossings_per_rod_3d",
    "L_over_lc_rods_3d",
    "rho_for_L_over_lc_rods_3d",
    "g_affine_rods_3d",
]

_EPSREL = 1e-12
_EPSABS = 0.0
_QUAD_LIMIT = 400
_SERIES_LAMBDA = 0.5  # below this λ the Poisson sums use their power series
_SERIES_N = np.arange(2, 31, dtype=float)  # n = 2..30: λ^30/30! < 1e-41 at λ = 0.5
_SERIES_LOGFACT = np.array([math.lgamma(n + 1.0) for n in _SERIES_N])  # log n!


class LengthDistribution(Protocol):
    """Anything with ``mean()`` -> ⟨L⟩ (μm) and ``expect(f)`` -> ∫ f(L) P(L) dL."""

    def mean(self) -> float: ...

    def expect(self, f: Callable[[np.ndarray], Any]) -> float: ...


# ----------------------------------------------------------------------------- validation
def _pos(name: str, value, allow_array: bool = True) -> np.ndarray | float:
    """Return ``value`` as float / float array, raising InputError unless all > 0 and finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number, got {value!r}") from None
    if arr.size == 0:
        raise InputError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise InputError(f"{name} must be positive and finite, got {value!r}")
    if arr.ndim == 0:
        return float(arr)
    if not allow_array:
        raise InputError(f"{name} must be a scalar, got an array of shape {arr.shape}")
    return arr


def _finite(name: str, value) -> np.ndarray | float:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a real number, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {value!r}")
    return float(arr) if arr.ndim == 0 else arr


def _order_parameter(S) -> float:
    try:
        s = float(S)
    except (TypeError, ValueError):
        raise InputError(f"nematic order parameter S must be a number in [0, 1), got {S!r}") from None
    if not np.isfinite(s) or not (0.0 <= s < 1.0):
        raise InputError(f"nematic order parameter S must lie in [0, 1), got {S!r}")
    return s


def _check_dist(dist) -> float:
    if not (hasattr(dist, "mean") and hasattr(dist, "expect")):
        raise InputError("dist must provide mean() -> <L> and expect(f) -> ∫ f(L) P(L) dL")
    return float(_pos("mean filament length <L> = dist.mean()", dist.mean(), allow_array=False))


def _scalar_out(x):
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


# ----------------------------------------------------------------------------- Poisson sums
def poisson_crossings(rho, L, mean_L):
    """Mean number of crossings on a filament of length L (A.3, A.8).

    λ(L) = N P_cross(L) = 2 ρ L ⟨L⟩ / π for isotropic orientations.

    Parameters
    ----------
    rho : float or array_like
        Number density of filaments N/A, 1/μm².
    L : float or array_like
        Length of the filament considered, μm.
    mean_L : float or array_like
        Mean filament length ⟨L⟩ of the network, μm.

    Returns
    -------
    float or ndarray
        λ(L), dimensionless (Poisson mean of the crosslink count).
    """
    rho = _pos("number density rho", rho)
    L = _pos("filament length L", L)
    mean_L = _pos("mean filament length mean_L", mean_L)
    return _scalar_out(2.0 * rho * L * mean_L / np.pi)


def _series(lam: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """e^{-λ} Σ_{n=2}^{30} coef_n λ^n / n!  (exact to machine precision for λ < 0.5)."""
    n = _SERIES_N
    terms = coef[None, :] * np.exp(n[None, :] * np.log(lam[:, None]) - _SERIES_LOGFACT[None, :])
    return np.exp(-lam) * terms.sum(axis=1)


def _poisson_sum(lam, coef, closed_form):
    """Evaluate a Poisson-weighted sum: the exact series for small λ (no cancellation),
    the closed form otherwise; λ ≥ 0 array, λ = 0 gives 0."""
    lam = np.asarray(lam, dtype=float)
    shape = lam.shape
    lam = lam.ravel()
    out = np.zeros_like(lam)
    small = lam < _SERIES_LAMBDA
    pos = small & (lam > 0)
    if np.any(pos):
        out[pos] = _series(lam[pos], coef)
    big = ~small
    if np.any(big):
        out[big] = closed_form(lam[big])
    return out.reshape(shape)


def _span_factor(lam):
    """Σ_{n≥2} p_n (n−1)/(n+1) = 1 + e^{−λ} − (2/λ)(1 − e^{−λ})  (A.11); λ ≥ 0 array."""
    return _poisson_sum(lam, (_SERIES_N - 1.0) / (_SERIES_N + 1.0),
                        lambda lb: 1.0 + np.exp(-lb) + (2.0 / lb) * np.expm1(-lb))


def _pair_count(lam):
    """Σ_{n≥2} p_n (n−1) = λ − (1 − e^{−λ})  (A.14 / 3.4); λ ≥ 0 array."""
    return _poisson_sum(lam, _SERIES_N - 1.0, lambda lb: lb + np.expm1(-lb))


def poisson_span_factor(lam):
    """Mean load-bearing fraction of a filament, Σ_{n≥2} p_n (n−1)/(n+1) (A.11).

    For n uniformly placed crosslinks the span between the outermost ones is
    L (n−1)/(n+1) on average; averaging over n ~ Poisson(λ) gives
    1 + e^{−λ} − (2/λ)(1 − e^{−λ}). Evaluated with ``expm1`` for λ ≥ 0.5 and with
    its power series (to machine precision) below, so it is accurate for λ → 0
    (where it behaves as λ²/6).

    Parameters
    ----------
    lam : float or array_like
        Poisson mean λ ≥ 0 (dimensionless).

    Returns
    -------
    float or ndarray
        Dimensionless factor in [0, 1).
    """
    lam = _finite("Poisson mean lambda", lam)
    if np.any(np.asarray(lam) < 0):
        raise InputError(f"Poisson mean lambda must be ≥ 0, got {lam!r}")
    return _scalar_out(_span_factor(lam))


def poisson_pair_count(lam):
    """Mean number of crosslink pairs (segments), Σ_{n≥2} p_n (n−1) = λ − (1 − e^{−λ}) (A.14, 3.4).

    Parameters
    ----------
    lam : float or array_like
        Poisson mean λ ≥ 0 (dimensionless).

    Returns
    -------
    float or ndarray
        Dimensionless mean segment count per filament (≈ λ²/2 for small λ).
    """
    lam = _finite("Poisson mean lambda", lam)
    if np.any(np.asarray(lam) < 0):
        raise InputError(f"Poisson mean lambda must be ≥ 0, got {lam!r}")
    return _scalar_out(_pair_count(lam))


# ----------------------------------------------------------------------------- monodisperse
def L_over_lc_monodisperse(rho, L):
    """L/ℓ_c of an isotropic monodisperse network (A.16, Head et al.).

    L/ℓ_c = [λ − (1 − e^{−λ})] / [1 + e^{−λ} − (2/λ)(1 − e^{−λ})],  λ = 2ρL²/π.

    Tends to 3 as ρ → 0 (a filament with exactly two crosslinks has ℓ_c = L/3)
    and to λ + 1 + O(1/λ) at high density.

    Parameters
    ----------
    rho : float or array_like
        Number density N/A, 1/μm².
    L : float or array_like
        Filament length, μm.

    Returns
    -------
    float or ndarray
        L/ℓ_c, dimensionless.
    """
    rho = _pos("number density rho", rho)
    L = _pos("filament length L", L)
    lam = 2.0 * np.asarray(rho) * np.asarray(L) ** 2 / np.pi
    return _scalar_out(_pair_count(lam) / _span_factor(lam))


def lc_monodisperse(rho, L):
    """Mean distance between crosslinks ℓ_c = L / (L/ℓ_c) of (A.16), μm.

    Parameters
    ----------
    rho : float or array_like
        Number density N/A, 1/μm².
    L : float or array_like
        Filament length, μm.

    Returns
    -------
    float or ndarray
        ℓ_c in μm.
    """
    return _scalar_out(np.asarray(L, dtype=float) / np.asarray(L_over_lc_monodisperse(rho, L)))


# ----------------------------------------------------------------------------- polydisperse
def _lam_of(rho: float, mean_L: float):
    c = 2.0 * rho * mean_L / np.pi
    return lambda L: c * np.asarray(L, dtype=float)


def Lambda_c_polydisperse(rho, dist: LengthDistribution) -> float:
    """Mean load-bearing length per filament Λ_c (A.9, A.12–A.13; 3.3), μm.

    Λ_c = ∫ dL P(L) L Σ_{n≥2} p_n(L) (n−1)/(n+1)
        = ⟨L⟩ + ⟨L e^{−λ}⟩ − (2⟨L⟩/⟨λ⟩)(1 − ⟨e^{−λ}⟩),   λ(L) = 2ρL⟨L⟩/π.

    Evaluated as ⟨L · span_factor(λ(L))⟩ (identical to A.13 since L/λ(L) is
    independent of L, but free of cancellation at low density).

    Parameters
    ----------
    rho : float
        Number density N/A, 1/μm².
    dist : object
        Length distribution with ``mean()`` (⟨L⟩, μm) and ``expect(f)`` (∫ f P dL).

    Returns
    -------
    float
        Λ_c in μm.
    """
    rho = _pos("number density rho", rho, allow_array=False)
    mL = _check_dist(dist)
    lam = _lam_of(rho, mL)
    return float(dist.expect(lambda L: np.asarray(L, dtype=float) * _span_factor(lam(L))))


def n_c_polydisperse(rho, dist: LengthDistribution) -> float:
    """Mean number of crosslink pairs per filament N_c (A.9, A.14; 3.4), dimensionless.

    N_c = ∫ dL P(L) Σ_{n≥2} p_n(L)(n−1) = ⟨λ⟩ − (1 − ⟨e^{−λ}⟩).

    Note: the printed (A.14) reads "⟨λ⟩ − 1⟨e^{−λ}⟩", a typo for
    ⟨λ⟩ − (1 − ⟨e^{−λ}⟩), as (3.4) and the numerator of (A.15) show; the correct
    form is implemented.

    Parameters
    ----------
    rho : float
        Number density N/A, 1/μm².
    dist : object
        Length distribution with ``mean()`` and ``expect(f)``.

    Returns
    -------
    float
        N_c (dimensionless).
    """
    rho = _pos("number density rho", rho, allow_array=False)
    mL = _check_dist(dist)
    lam = _lam_of(rho, mL)
    return float(dist.expect(lambda L: _pair_count(lam(L))))


def lc_polydisperse(rho, dist: LengthDistribution) -> float:
    """Mean distance between crosslinks ℓ_c = Λ_c/N_c of a polydisperse network (A.15; 3.3–3.4), μm.

    Parameters
    ----------
    rho : float
        Number density N/A, 1/μm².
    dist : object
        Length distribution with ``mean()`` and ``expect(f)``.

    Returns
    -------
    float
        ℓ_c in μm. ⟨L⟩/ℓ_c is (A.15); for a delta distribution this reduces to (A.16).
    """
    return Lambda_c_polydisperse(rho, dist) / n_c_polydisperse(rho, dist)


def L_over_lc_polydisperse(rho, dist: LengthDistribution) -> float:
    """⟨L⟩/ℓ_c of a polydisperse network (A.15), dimensionless.

    Tends to 3⟨L⟩⟨L²⟩/⟨L³⟩ as ρ → 0.
    """
    return _check_dist(dist) / lc_polydisperse(rho, dist)


def g_affine_polydisperse(mu, rho, dist: LengthDistribution) -> float:
    """Affine shear modulus of an isotropic polydisperse network (A.17–A.18; 3.5), pN/μm.

    G_affine = (μρ/8) Λ_c, with Λ_c of (A.13).

    Parameters
    ----------
    mu : float
        Filament stretching modulus μ, pN.
    rho : float
        Number density N/A, 1/μm².
    dist : object
        Length distribution with ``mean()`` and ``expect(f)``.

    Returns
    -------
    float
        G_affine in pN/μm.
    """
    mu = _pos("stretching modulus mu", mu, allow_array=False)
    return mu * rho * Lambda_c_polydisperse(rho, dist) / 8.0


def g_affine_monodisperse(mu, L, lc):
    """Affine shear modulus in terms of ℓ_c (4.2; Head et al.), pN/μm.

    G_affine = πμ/(16L) · (L/ℓ_c + 2ℓ_c/L − 3).

    This form follows from (A.18) with a delta distribution after the high-density
    substitution λ = 2ρL²/π ≈ L/ℓ_c. It therefore agrees with
    :func:`g_affine_monodisperse_rho` only asymptotically: both brackets are
    λ − 2 + O(1/λ), so with ℓ_c from (A.16) at the same density (4.2) is larger by
    ≈ 0.5 % at L/ℓ_c = 30, ≈ 0.04 % at L/ℓ_c = 100 (relative error ∝ (ℓ_c/L)²),
    but ≈ 7 % at L/ℓ_c = 10 and ≈ 80 % at L/ℓ_c = 5; it is not meaningful near
    the low-density limit L/ℓ_c → 3.

    Parameters
    ----------
    mu : float or array_like
        Filament stretching modulus, pN.
    L : float or array_like
        Filament length, μm.
    lc : float or array_like
        Mean distance between crosslinks, μm.

    Returns
    -------
    float or ndarray
        G_affine in pN/μm.
    """
    mu = _pos("stretching modulus mu", mu)
    L = _pos("filament length L", L)
    lc = _pos("crosslink distance lc", lc)
    x = np.asarray(L) / np.asarray(lc)
    return _scalar_out(np.pi * np.asarray(mu) / (16.0 * np.asarray(L)) * (x + 2.0 / x - 3.0))


def g_affine_monodisperse_rho(mu, rho, L):
    """Affine shear modulus of an isotropic monodisperse network from its density (A.18), pN/μm.

    (A.18) with P(L) = δ(L − L0):  G_affine = (μρ/8) · L [1 + e^{−λ} − (2/λ)(1 − e^{−λ})],
    λ = 2ρL²/π.

    Parameters
    ----------
    mu : float or array_like
        Filament stretching modulus, pN.
    rho : float or array_like
        Number density N/A, 1/μm².
    L : float or array_like
        Filament length, μm.

    Returns
    -------
    float or ndarray
        G_affine in pN/μm.
    """
    mu = _pos("stretching modulus mu", mu)
    rho = _pos("number density rho", rho)
    L = _pos("filament length L", L)
    lam = 2.0 * np.asarray(rho) * np.asarray(L) ** 2 / np.pi
    return _scalar_out(np.asarray(mu) * np.asarray(rho) / 8.0 * np.asarray(L) * _span_factor(lam))


# ----------------------------------------------------------------------------- nonaffinity length
def nonaffinity_length(lc, lb, z=1.0 / 3.0):
    """Nonaffinity length λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1; Sec. 3.2), μm.

    Parameters
    ----------
    lc : float or array_like
        Mean distance between crosslinks, μm.
    lb : float or array_like
        Bending length ℓ_b = sqrt(κ/μ), μm.
    z : float, optional
        Exponent; z = 1/3 (Head et al., used throughout the dissertation).

    Returns
    -------
    float or ndarray
        λ in μm.
    """
    lc = _pos("crosslink distance lc", lc)
    lb = _pos("bending length lb", lb)
    z = _finite("exponent z", z)
    return _scalar_out(np.asarray(lc) * (np.asarray(lc) / np.asarray(lb)) ** np.asarray(z))


def L_over_lambda(L, lc, lb, z=1.0 / 3.0):
    """L/λ with λ = ℓ_c(ℓ_c/ℓ_b)^z (4.1), dimensionless.

    Parameters
    ----------
    L : float or array_like
        Filament length (or ⟨L⟩ for polydisperse networks), μm.
    lc, lb : float or array_like
        Crosslink distance and bending length, μm.
    z : float, optional
        Exponent (default 1/3).
    """
    L = _pos("filament length L", L)
    return _scalar_out(np.asarray(L) / np.asarray(nonaffinity_length(lc, lb, z)))


# ----------------------------------------------------------------------------- nematic (Ch. 5, App. B)
def _alpha_scalar(S: float) -> float:
    S = _order_parameter(S)
    if S == 0.0:
        return 0.0

    def f(a: float) -> float:
        return scipy.special.i1e(a) / scipy.special.i0e(a) - S

    hi = max(1.0, 2.0 / (1.0 - S))  # I1/I0 ≈ 1 − 1/(2α): root ≈ 1/(2(1−S)) < hi
    while f(hi) < 0.0:
        hi *= 2.0
    return float(scipy.optimize.brentq(f, 0.0, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=500))


def nematic_alpha(S):
    """Concentration α of the nematic distribution (B.11) for order parameter S (B.12).

    Solves S = I1(α)/I0(α) with brentq (using exponentially scaled Bessel
    functions ``i1e/i0e`` so large α cannot overflow). S = 0 gives α = 0.

    Parameters
    ----------
    S : float or array_like
        Nematic order parameter in [0, 1).

    Returns
    -------
    float or ndarray
        α ≥ 0 (dimensionless).
    """
    S_arr = np.asarray(S, dtype=float) if np.ndim(S) else None
    if S_arr is None:
        return _alpha_scalar(S)
    return np.vectorize(_alpha_scalar, otypes=[float])(S_arr)


def _pdf_alpha(theta, alpha: float):
    """(B.11) in overflow-safe form: e^{α(cos 2θ − 1)} / (2π i0e(α))."""
    theta = np.asarray(theta, dtype=float)
    return np.exp(alpha * (np.cos(2.0 * theta) - 1.0)) / (2.0 * np.pi * scipy.special.i0e(alpha))


def nematic_pdf(theta, S, director=0.0):
    """Nematic filament-orientation density P(θ) = e^{α cos 2(θ−θ_n)} / (2π I0(α)) (B.11).

    Normalised on any interval of length 2π; S = ∫ P(θ) cos 2(θ−θ_n) dθ (B.10).

    Parameters
    ----------
    theta : float or array_like
        Filament angle(s), radians.
    S : float
        Nematic order parameter in [0, 1); α from (B.12).
    director : float, optional
        Director angle θ_n, radians.

    Returns
    -------
    float or ndarray
        P(θ) in 1/rad.
    """
    theta = _finite("angle theta", theta)
    director = float(_finite("director", director))
    alpha = _alpha_scalar(S)
    return _scalar_out(_pdf_alpha(np.asarray(theta) - director, alpha))


def _nc_quad_scalar(theta: float, pref: float, alpha: float) -> float:
    # integrand peaks where θ + ψ ≡ 0 (mod π)
    psi_star = np.mod(-theta, np.pi)
    pts = [psi_star] if 1e-9 < psi_star < np.pi - 1e-9 else None
    val, _ = scipy.integrate.quad(lambda psi: np.sin(psi) * _pdf_alpha(theta + psi, alpha), 0.0, np.pi,
                            points=pts, epsabs=_EPSABS, epsrel=_EPSREL, limit=_QUAD_LIMIT)
    return pref * val


def nematic_crossings(theta, rho, L, S):
    """Mean crosslink number n_c(θ) of a filament at angle θ to the director (5.1, B.4), by quadrature.

    n_c(θ) = 2ρL² ∫_0^π dψ sin ψ P(θ + ψ), with P of (B.11); the integral is done
    with adaptive quadrature (break point at the peak of P). For S = 0 this is the
    isotropic λ = 2ρL²/π.

    Parameters
    ----------
    theta : float or array_like
        Filament angle relative to the nematic director, radians.
    rho : float
        Number density N/A, 1/μm².
    L : float
        Filament length (monodisperse), μm.
    S : float
        Nematic order parameter in [0, 1).

    Returns
    -------
    float or ndarray
        n_c(θ), dimensionless.
    """
    theta = _finite("angle theta", theta)
    rho = _pos("number density rho", rho, allow_array=False)
    L = _pos("filament length L", L, allow_array=False)
    alpha = _alpha_scalar(S)
    pref = 2.0 * rho * L * L
    th = np.asarray(theta, dtype=float)
    out = np.array([_nc_quad_scalar(float(t), pref, alpha) for t in th.ravel()]).reshape(th.shape)
    return _scalar_out(out)


def _nc_closed(theta, rho: float, L: float, alpha: float):
    theta = np.asarray(theta, dtype=float)
    if alpha == 0.0:
        return np.full(theta.shape, 2.0 * rho * L * L / np.pi)
    c, s = np.cos(theta), np.sin(theta)
    r = np.sqrt(2.0 * alpha)
    i0e = scipy.special.i0e(alpha)
    # e^{-α} erfi(√(2α) c)/I0(α) = (2/√π) D(√(2α)c) e^{α(cos2θ−1)} / i0e(α);   e^{α}/I0(α) = 1/i0e(α)
    t1 = c * (2.0 / np.sqrt(np.pi)) * scipy.special.dawsn(r * c) * np.exp(alpha * (np.cos(2.0 * theta) - 1.0))
    t2 = s * scipy.special.erf(r * s)
    return rho * L * L / (np.sqrt(2.0 * np.pi * alpha) * i0e) * (t1 + t2)


def nematic_crossings_closed_form(theta, rho, L, S):
    """Closed form of n_c(θ) = λ(θ) for the distribution (B.11) — corrected (B.13).

    Derivation: with u = θ + ψ, sin ψ = sin u cos θ − cos u sin θ and
    cos 2u = 2cos²u − 1 = 1 − 2sin²u, so

        ∫_0^π sin ψ e^{α cos 2(θ+ψ)} dψ
          = √(π/(2α)) [cos θ e^{−α} erfi(√(2α) cos θ) + sin θ e^{α} erf(√(2α) sin θ)],

    hence

        λ(θ) = ρL² / (√(2πα) I0(α)) · [cos θ e^{−α} erfi(√(2α) cos θ)
                                        + sin θ e^{α} erf(√(2α) sin θ)].

    The printed (B.13) writes the factors as exponents, "e^{−α cos θ} erfi(...) +
    e^{α sin θ} erf(...)", which is wrong (it does not even reduce to 2ρL²/π as
    α → 0); the prefactors cos θ, sin θ multiply e^{∓α}. The corrected form is
    implemented, in overflow-safe form via Dawson's function
    (erfi(x) = 2/√π e^{x²} D(x)) and i0e; α → 0 gives 2ρL²/π.

    Parameters
    ----------
    theta : float or array_like
        Filament angle relative to the director, radians.
    rho : float
        Number density N/A, 1/μm².
    L : float
        Filament length, μm.
    S : float
        Nematic order parameter in [0, 1).

    Returns
    -------
    float or ndarray
        λ(θ), dimensionless.
    """
    theta = _finite("angle theta", theta)
    rho = _pos("number density rho", rho, allow_array=False)
    L = _pos("filament length L", L, allow_array=False)
    alpha = _alpha_scalar(S)
    return _scalar_out(_nc_closed(theta, rho, L, alpha))


def _nematic_average(f: Callable[[float], float], alpha: float) -> float:
    """⟨f⟩ = ∫_0^{2π} P(θ) f(θ) dθ for f even and π-periodic in θ (θ from the director).

    Uses the symmetries θ → −θ, θ → θ + π: ⟨f⟩ = 4 ∫_0^{π/2} P f dθ.
    """
    val, _ = scipy.integrate.quad(lambda t: _pdf_alpha(t, alpha) * f(t), 0.0, 0.5 * np.pi,
                            epsabs=_EPSABS, epsrel=_EPSREL, limit=_QUAD_LIMIT)
    return 4.0 * val


def _nematic_L_over_lc(rho: float, L: float, alpha: float) -> float:
    num = _nematic_average(lambda t: float(_pair_count(_nc_closed(t, rho, L, alpha))), alpha)
    den = _nematic_average(lambda t: float(_span_factor(_nc_closed(t, rho, L, alpha))), alpha)
    return num / den


def L_over_lc_nematic(rho, L, S) -> float:
    """L/ℓ_c of a monodisperse nematic network (5.2, B.6), dimensionless.

    L/ℓ_c = [⟨λ⟩ − (1 − ⟨e^{−λ}⟩)] / [1 + ⟨e^{−λ}⟩ − 2(⟨1/λ⟩ − ⟨e^{−λ}/λ⟩)],
    λ = n_c(θ) of (5.1), ⟨·⟩ = ∫_0^{2π} dθ P(θ)(·). The θ-average is done by
    adaptive quadrature, n_c(θ) by its (corrected, quadrature-verified) closed
    form (B.13). S = 0 reduces to (A.16).

    Parameters
    ----------
    rho : float
        Number density N/A, 1/μm².
    L : float
        Filament length, μm.
    S : float
        Nematic order parameter in [0, 1).
    """
    rho = _pos("number density rho", rho, allow_array=False)
    L = _pos("filament length L", L, allow_array=False)
    alpha = _alpha_scalar(S)
    return _nematic_L_over_lc(rho, L, alpha)


def lc_nematic(rho, L, S) -> float:
    """Mean distance between crosslinks ℓ_c of a monodisperse nematic network (5.2, B.6), μm.

    Parameters
    ----------
    rho : float
        Number density N/A, 1/μm².
    L : float
        Filament length, μm.
    S : float
        Nematic order parameter in [0, 1).

    Returns
    -------
    float
        ℓ_c in μm (θ-averaged; equals :func:`lc_monodisperse` at S = 0).
    """
    return float(L) / L_over_lc_nematic(rho, L, S)


def affine_elastic_tensor(mu, rho, L, S, director=0.0) -> np.ndarray:
    """Affine elastic stiffness tensor C_ijkl of a monodisperse nematic network (5.5–5.6), pN/μm.

    C_ijkl = μρL ∫_0^{2π} dθ P(θ) e_i e_j e_k e_l Σ_{n≥2} p_n(θ)(n−1)/(n+1),
    e = (cos θ, sin θ) in the lab frame, P(θ) of (B.11) centred on ``director``,
    p_n Poisson with mean n_c(θ − director) (5.1) and the sum equal to
    1 + e^{−λ} − (2/λ)(1 − e^{−λ}) (A.11; series for small λ). Integrals over one
    period [θ_n − π/2, θ_n + π/2] (the integrand has period π) by adaptive quadrature.

    The energy density is U = ½ C_ijkl u_ij u_kl and the simple-shear modulus along
    x is C_1212 (index [0, 1, 0, 1]). For S = 0: C_1111 = C_2222 = 3 C_1122 = 3 C_1212.

    Parameters
    ----------
    mu : float
        Filament stretching modulus, pN.
    rho : float
        Number density N/A, 1/μm².
    L : float
        Filament length, μm.
    S : float
        Nematic order parameter in [0, 1).
    director : float, optional
        Director angle with respect to the lab x axis, radians.

    Returns
    -------
    ndarray, shape (2, 2, 2, 2)
        C_ijkl in pN/μm (fully symmetric).
    """
    mu = _pos("stretching modulus mu", mu, allow_array=False)
    rho = _pos("number density rho", rho, allow_array=False)
    L = _pos("filament length L", L, allow_array=False)
    director = float(_finite("director", director))
    alpha = _alpha_scalar(S)

    def weight(t: float) -> float:  # t: lab-frame angle
        rel = t - director
        return float(_pdf_alpha(rel, alpha) * _span_factor(_nc_closed(rel, rho, L, alpha)))

    moments = np.empty(5)  # k = number of sin factors in cos^{4-k} sin^k
    a, b = director - 0.5 * np.pi, director + 0.5 * np.pi
    for k in range(5):
        val, _ = scipy.integrate.quad(lambda t: weight(t) * np.cos(t) ** (4 - k) * np.sin(t) ** k, a, b,
                                points=[director], epsabs=1e-14 * (1.0 + alpha), epsrel=_EPSREL,
                                limit=_QUAD_LIMIT)
        moments[k] = 2.0 * val
    C = np.empty((2, 2, 2, 2))
    for idx in np.ndindex(2, 2, 2, 2):
        C[idx] = moments[sum(idx)]
    return mu * rho * L * C


def g_affine_nematic(mu, rho, L, S, phi):
    """Affine shear modulus G_affine(φ) of a nematic network (5.7–5.8, B.8–B.9), pN/μm.

    G(φ) = G(0)[1 − 8 sin²φ cos²φ] + Δ sin²φ cos²φ with
    G(0) = μρL ⟨sin²θ cos²θ Σ p_n(θ)(n−1)/(n+1)⟩ and Δ (Γ in 5.8) = μρL ⟨Σ p_n(θ)(n−1)/(n+1)⟩,
    θ measured from the director; φ is the angle between the shear (displacement)
    direction and the director. Invariant under φ → φ + π/2 (and φ → −φ); at S = 0
    independent of φ and equal to :func:`g_affine_monodisperse_rho`.

    Parameters
    ----------
    mu : float
        Filament stretching modulus, pN.
    rho : float
        Number density N/A, 1/μm².
    L : float
        Filament length, μm.
    S : float
        Nematic order parameter in [0, 1).
    phi : float or array_like
        Shear orientation angle, radians.

    Returns
    -------
    float or ndarray
        G_affine(φ) in pN/μm.
    """
    mu = _pos("stretching modulus mu", mu, allow_array=False)
    rho = _pos("number density rho", rho, allow_array=False)
    L = _pos("filament length L", L, allow_array=False)
    phi = _finite("shear angle phi", phi)
    alpha = _alpha_scalar(S)

    def w(t: float) -> float:
        return float(_span_factor(_nc_closed(t, rho, L, alpha)))

    G0 = mu * rho * L * _nematic_average(lambda t: (np.sin(t) * np.cos(t)) ** 2 * w(t), alpha)
    Delta = mu * rho * L * _nematic_average(w, alpha)
    sc2 = (np.sin(np.asarray(phi)) * np.cos(np.asarray(phi))) ** 2
    return _scalar_out(G0 * (1.0 - 8.0 * sc2) + Delta * sc2)


def nematic_order(angles):
    """Measured nematic order of sampled filament angles.

    S = |⟨e^{2iθ}⟩| and director θ_n = ½ arg⟨e^{2iθ}⟩ (the sample estimate of B.10;
    filament directions θ and θ + π are equivalent).

    Parameters
    ----------
    angles : array_like
        Filament angles, radians (at least one).

    Returns
    -------
    (S, director) : tuple of float
        S in [0, 1]; director in (−π/2, π/2], radians.
    """
    a = np.asarray(angles, dtype=float).ravel()
    if a.size == 0:
        raise InputError("nematic_order needs at least one angle")
    if not np.all(np.isfinite(a)):
        raise InputError("angles must be finite")
    z = np.mean(np.exp(2j * a))
    return float(abs(z)), float(0.5 * np.angle(z))


# ----------------------------------------------------------------------------- dangling ends (App. C)
def dangling_end_pdf(L_end, L, rho, mean_L):
    """Density of the total dangling-end length L_end = s1 + s2 of a filament with n ≥ 2 crosslinks (App. C), 1/μm.

    Construction: n ~ Poisson(ω), ω = 2ρL⟨L⟩/π (3.2), conditioned on n ≥ 2;
    given n, the crosslinks are uniform on [0, L] and the mechanically relevant
    length L_mech = L − L_end has density n(n−1)/L² (L_mech/L)^{n−2} (L − L_mech).
    Summing over n with p_n gives ω² u e^{−ωu/L} / L², u = L_end, and dividing
    by P(n ≥ 2) gives

        p(L_end, L) = ω² L_end e^{−ω L_end/L} / (L² [1 − (1+ω) e^{−ω}]),  0 ≤ L_end ≤ L.

    The printed normalisation "1 − e^{−ω(1+ω)}" is a typo: ∫_0^L ω² u e^{−ωu/L} du / L²
    = 1 − (1+ω)e^{−ω} = P(n ≥ 2). The correct denominator (computed stably as the
    regularised incomplete gamma function P(2, ω)) is implemented; the density is 0
    outside [0, L].

    Parameters
    ----------
    L_end : float or array_like
        Total dangling-end length, μm.
    L : float
        Filament length, μm.
    rho : float
        Number density N/A, 1/μm².
    mean_L : float
        Mean filament length ⟨L⟩, μm.

    Returns
    -------
    float or ndarray
        Probability density in 1/μm.
    """
    u = _finite("dangling-end length L_end", L_end)
    L = _pos("filament length L", L, allow_array=False)
    rho = _pos("number density rho", rho, allow_array=False)
    mean_L = _pos("mean filament length mean_L", mean_L, allow_array=False)
    om = 2.0 * rho * L * mean_L / np.pi
    u = np.asarray(u, dtype=float)
    inside = (u >= 0.0) & (u <= L)
    uc = np.clip(u, 0.0, L)
    p = om * om * uc * np.exp(-om * uc / L) / (L * L * scipy.special.gammainc(2.0, om))
    return _scalar_out(np.where(inside, p, 0.0))


def dangling_end_mean(L, rho, mean_L) -> float:
    """Mean total dangling-end length ⟨L_end⟩ of a filament with n ≥ 2 crosslinks (App. C), μm.

    ⟨L_end⟩ = (L/ω) · 2P(3, ω) / P(2, ω) = E[2L/(n+1) | n ≥ 2], with P the regularised
    lower incomplete gamma function and ω = 2ρL⟨L⟩/π.

    Parameters
    ----------
    L : float
        Filament length, μm.
    rho : float
        Number density N/A, 1/μm².
    mean_L : float
        Mean filament length ⟨L⟩, μm.
    """
    L = _pos("filament length L", L, allow_array=False)
    rho = _pos("number density rho", rho, allow_array=False)
    mean_L = _pos("mean filament length mean_L", mean_L, allow_array=False)
    om = 2.0 * rho * L * mean_L / np.pi
    return float(L / om * 2.0 * scipy.special.gammainc(3.0, om) / scipy.special.gammainc(2.0, om))


# ----------------------------------------------------------------------------- density inversion
def _invert_rho(func: Callable[[float], float], target: float, scale: float, what: str) -> float:
    """Solve func(ρ) = target for ρ; func increasing, scale = natural density (λ ~ 1)."""
    lo = scale * 1e-7
    f_lo = func(lo) - target
    if f_lo >= 0.0:
        raise InputError(
            f"{what} = {target:g} is not reachable: as rho → 0 it tends to {func(lo):.10g} "
            "(its minimum), so the target must exceed that value")
    hi = scale
    f_hi = func(hi) - target
    n = 0
    while f_hi <= 0.0:
        lo, hi = hi, hi * 4.0
        f_hi = func(hi) - target
        n += 1
        if n > 60:
            raise InputError(f"{what} = {target:g} is not reachable for any finite density")
    return _illinois(lambda r: func(r) - target, lo, hi, f_lo, f_hi, rtol=1e-13)


def _illinois(f: Callable[[float], float], a: float, b: float, fa: float, fb: float,
              rtol: float, maxiter: int = 200) -> float:
    """Root of the increasing function f on the bracket [a, b] (fa < 0 < fb): regula falsi with
    the Illinois modification (superlinear; the bracket always holds the root), stopped when the
    bracket is narrower than ``rtol``·|x| or f(x) = 0.

    Written here instead of calling ``scipy.optimize.brentq`` only because importing
    scipy.optimize costs 0.2–0.3 s, more than the whole linear response of a 15k-DOF network
    (issue 16: the start-up of ``semiflex shear config.toml``); tests/test_theory.py checks it
    against brentq to 1e-12.
    """
    side = 0
    for _ in range(maxiter):
        x = b - fb * (b - a) / (fb - fa)
        if not a < x < b:  # roundoff at a converged bracket: bisect
            x = 0.5 * (a + b)
        fx = f(x)
        if fx == 0.0:
            return float(x)
        if fx < 0.0:
            a, fa = x, fx
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = x, fx
            if side == 1:
                fa *= 0.5
            side = 1
        if b - a <= rtol * abs(x):
            return float(x)
    raise NumericalError(f"root bracket [{a:.17g}, {b:.17g}] did not close in {maxiter} iterations")


def _L_over_lc_func(L, dist, S):
    S = _order_parameter(S)
    if (L is None) == (dist is None):
        raise InputError("give exactly one of L (monodisperse / nematic) or dist (polydisperse)")
    if dist is not None:
        if S != 0.0:
            raise InputError("nematic order S > 0 is only supported for monodisperse networks (give L)")
        mL = _check_dist(dist)
        return mL, (lambda r: L_over_lc_polydisperse(r, dist)), "<L>/lc"
    L = _pos("filament length L", L, allow_array=False)
    if S == 0.0:
        return L, (lambda r: float(L_over_lc_monodisperse(r, L))), "L/lc"
    alpha = _alpha_scalar(S)
    return L, (lambda r: _nematic_L_over_lc(r, L, alpha)), "L/lc"


def rho_for_L_over_lc(target, L=None, dist=None, S=0.0) -> float:
    """Number density ρ (1/μm²) at which the analytic L/ℓ_c equals ``target``.

    * ``L`` given, S = 0: monodisperse isotropic (A.16);
    * ``dist`` given: polydisperse isotropic, ⟨L⟩/ℓ_c of (A.15);
    * ``L`` given, S > 0: monodisperse nematic (5.2, B.6).

    L/ℓ_c increases monotonically with ρ from its ρ → 0 limit (3 for monodisperse
    and nematic networks, 3⟨L⟩⟨L²⟩/⟨L³⟩ for polydisperse ones) to ∞; a bracket is
    built by expanding from ρ ≈ π/(2⟨L⟩²)·1e-7 and the root found with brentq.

    Parameters
    ----------
    target : float
        Desired L/ℓ_c (or ⟨L⟩/ℓ_c), dimensionless.
    L : float, optional
        Filament length, μm.
    dist : object, optional
        Length distribution with ``mean()`` and ``expect(f)``.
    S : float, optional
        Nematic order parameter in [0, 1).

    Returns
    -------
    float
        ρ in 1/μm².

    Raises
    ------
    InputError (a ValueError)
        If the target is not above the ρ → 0 limit, inputs are invalid, or both/neither
        of L and dist are given.
    """
    target = _pos("target L/lc", target, allow_array=False)
    length, func, what = _L_over_lc_func(L, dist, S)
    scale = np.pi / (2.0 * length * length)
    return _invert_rho(func, target, scale, what)


def rho_for_L_over_lambda(target, lb, z=1.0 / 3.0, L=None, dist=None, S=0.0) -> float:
    """Number density ρ (1/μm²) at which the analytic L/λ (⟨L⟩/λ if polydisperse) equals ``target``.

    With λ = ℓ_c(ℓ_c/ℓ_b)^z (4.1), L/λ = (L/ℓ_c)^{1+z} (ℓ_b/L)^z, so the target is
    converted to L/ℓ_c = [target (L/ℓ_b)^z]^{1/(1+z)} and :func:`rho_for_L_over_lc`
    is used (same choice of model via L / dist / S).

    Parameters
    ----------
    target : float
        Desired L/λ, dimensionless.
    lb : float
        Bending length ℓ_b, μm.
    z : float, optional
        Nonaffinity exponent (default 1/3); must satisfy 1 + z > 0.
    L, dist, S :
        As in :func:`rho_for_L_over_lc`.

    Returns
    -------
    float
        ρ in 1/μm².
    """
    target = _pos("target L/lambda", target, allow_array=False)
    lb = _pos("bending length lb", lb, allow_array=False)
    z = float(_finite("exponent z", z))
    if 1.0 + z <= 0.0:
        raise InputError(f"exponent z must satisfy 1 + z > 0, got {z}")
    length, _, _ = _L_over_lc_func(L, dist, S)
    x = (target * (length / lb) ** z) ** (1.0 / (1.0 + z))
    return rho_for_L_over_lc(x, L=L, dist=dist, S=S)


# ----------------------------------------------------------------------------- buckling (Sec. 5.3)
def critical_buckling_strain(lb, l):
    """Affine shear strain at which a segment of length ℓ Euler-buckles (Sec. 5.3), dimensionless.

    Compressive force μγ/2 along −π/4 reaches F_c = π²κ/ℓ² at γ_c = 2π²(ℓ_b/ℓ)²,
    ℓ_b = sqrt(κ/μ).

    Parameters
    ----------
    lb : float or array_like
        Bending length, μm.
    l : float or array_like
        Segment length (between crosslinks), μm.
    """
    lb = _pos("bending length lb", lb)
    l = _pos("segment length l", l)
    return _scalar_out(2.0 * np.pi ** 2 * (np.asarray(lb) / np.asarray(l)) ** 2)



# ----------------------------------------------------------------------------- 3D rod networks
#: Maxwell's isostatic coordination of central-force networks in three dimensions, z = 2D = 6
ISOSTATIC_Z_3D = 6


def crossings_per_rod_3d(rho, L, r_c):
    """Mean number ω of other rods that pass within the capture distance r_c of a rod of length
    L in an isotropic 3D network of length density ρ (total rod length per volume, μm⁻²):

        ω = (π/2) ρ L r_c       (docs/theory_3d.md, eq. 3D.1)

    The excluded volume of two randomly oriented segments of lengths L and L′ whose axes come
    within r_c is 2 r_c L L′ ⟨sin ψ⟩ with ⟨sin ψ⟩ = π/4 over the sphere (L, L′ ≫ r_c); summed over
    the other rods, whose number per volume times mean length is ρ, it gives ω.

    Parameters
    ----------
    rho : float or array_like
        Length density ρ, μm of rod per μm³.
    L : float or array_like
        Rod length, μm.
    r_c : float or array_like
        Capture distance between rod axes, μm.
    """
    rho = _pos("length density rho", rho)
    L = _pos("rod length L", L)
    r_c = _pos("capture distance r_c", r_c)
    return _scalar_out(0.5 * np.pi * np.asarray(rho) * np.asarray(L) * np.asarray(r_c))


def _watson_sin_table(S: float):
    """(c, weight, ⟨sin ψ⟩ given c): Gauss–Legendre nodes c = u1·d of one rod (96) with their
    Watson weights (normalised), and the mean sine of its angle to a second rod drawn from the
    same distribution (96 nodes in c2, 96-point midpoint rule in the relative azimuth), with
    cos ψ = c1 c2 + √((1 − c1²)(1 − c2²)) cos Δφ."""
    a = watson_alpha_for_order(S)
    x, wx = np.polynomial.legendre.leggauss(96)
    wc = wx * watson_weight(x, a)
    wc = wc / wc.sum()
    phi = np.pi * (np.arange(96) + 0.5) / 96  # [0, π]: the integrand is even in Δφ
    c1, c2, ph = x[:, None, None], x[None, :, None], phi[None, None, :]
    cos = c1 * c2 + np.sqrt((1 - c1 * c1) * (1 - c2 * c2)) * np.cos(ph)
    sin = np.sqrt(np.maximum(0.0, 1.0 - cos * cos))
    return x, wc, np.einsum("j,ijk->i", wc, sin) / phi.size


def mean_sin_angle_watson(S: float) -> float:
    """⟨sin ψ⟩ of the angle between two rods drawn independently from the Watson distribution
    of nematic order S (π/4 for S = 0; docs/theory_3d.md, 3D.7)."""
    _, wc, sin_c = _watson_sin_table(S)
    return float(wc @ sin_c)


def contacts_per_rod_3d(rho, L, r_c, S: float = 0.0):
    """Mean numbers (w, e) of contacts of a rod of length L in an isotropic monodisperse 3D
    network of length density ρ (μm⁻²), a contact being another rod (or a periodic image) whose
    axis segment comes within r_c of this one's — the crosslinks of
    :func:`semiflex.generate.rods3d.build_rod_network` (docs/theory_3d.md, eq. 3D.4): w with the
    closest point inside the rod (uniform along it), e at one of its two ends,

        w = π ρ r_c (L/2 + r_c),      e = π ρ r_c² (1 + 4 r_c / (3L)),

    from Onsager's excluded volume of two segments, 2 r_c L L′ sin ψ + π r_c² (L + L′) +
    (4π/3) r_c³, split by where the closest points lie. w + e = (π/2) ρ L r_c (1 + 4 r_c/L +
    (8/3)(r_c/L)²), which tends to (3D.1) for r_c ≪ L. Nematic rods (Watson distribution of
    order S): ⟨sin ψ⟩ = π/4 becomes :func:`mean_sin_angle_watson` (S); only the slab term of the
    excluded volume depends on the angle (3D.7)."""
    rho = np.asarray(_pos("length density rho", rho), dtype=float)
    L = np.asarray(_pos("rod length L", L), dtype=float)
    r_c = np.asarray(_pos("capture distance r_c", r_c), dtype=float)
    sin_mean = np.pi / 4 if float(S) == 0.0 else mean_sin_angle_watson(S)
    w = rho * r_c * (2.0 * sin_mean * L + np.pi * r_c)
    e = np.pi * rho * r_c**2 * (1.0 + 4.0 * r_c / (3.0 * L))
    return _scalar_out(w), _scalar_out(e)


def _pairs_and_span(w, e):
    """(E[(n − 1)⁺], E[span]/L) of a rod with Poisson contacts, mean w uniform along it and
    e/2 at each end (docs/theory_3d.md, eq. 3D.5), written without cancellation (every term of
    the span is positive) so that it holds down to ω → 0."""
    w = np.asarray(w, dtype=float)
    a = 0.5 * np.asarray(e, dtype=float)
    om = w + 2.0 * a
    s_om = om < 1e-3
    pairs = np.where(s_om, om**2 / 2 - om**3 / 6 + om**4 / 24, om + np.expm1(-np.where(s_om, 1.0, om)))
    s_w = w < 1e-2
    ws = np.where(s_w, 1.0, w)
    f = np.where(s_w, 1 - w / 2 + w**2 / 6 - w**3 / 24, -np.expm1(-ws) / ws)  # (1 − e^{−w})/w
    k = np.where(s_w, w / 6 - w**2 / 12 + w**3 / 40 - w**4 / 180,
                 (ws - 2 + (2 + ws) * np.exp(-ws)) / ws**2)  # [w − 2 + (2 + w)e^{−w}]/w²
    u = -np.expm1(-a)  # 1 − e^{−a}
    span = u * u + w * (1.0 - u) * (k + u * f)  # ∫ (1 − e^{−a−wy})(1 − e^{−a−w(1−y)}) dy
    return pairs, span


def _L_over_lc_with_ends(w, e):
    """L/ℓ_c (A.9) of rods with Poisson contacts: mean w uniform along the rod and mean e/2 at
    each end (docs/theory_3d.md, eq. 3D.5); e = 0 is the algebra of (A.16)."""
    pairs, span = _pairs_and_span(w, e)
    return pairs / span


def L_over_lc_rods_3d(rho, L, r_c, S: float = 0.0):
    """L/ℓ_c of an isotropic monodisperse 3D rod network whose crosslinks are the contacts
    within r_c (:func:`contacts_per_rod_3d`; docs/theory_3d.md, eq. 3D.5): with w contacts
    uniform along a rod and e/2 at each end, all Poisson,

        L/ℓ_c = (ω − 1 + e^{−ω}) / (1 − 2 e^{−e/2} (1 − e^{−w})/w + e^{−e−w}),   ω = w + e,

    ℓ_c the mean distance between consecutive crosslinks of the rods with at least two (the
    dangling ends pruned, (A.9)). For r_c ≪ L (e → 0) this is (A.16) with ω of (3D.1)
    in place of λ = 2ρL²/π (eq. 3D.2); it tends to 3 at low density and to ω + 1 at high.
    ``S``: nematic order of Watson-distributed rods (3D.7): a rod's contacts are Poisson with a
    mean that depends on its tilt to the director, and pairs and spans are averaged over the
    tilt before their ratio is taken."""
    if float(S) == 0.0:
        w, e = contacts_per_rod_3d(rho, L, r_c)
        return _scalar_out(_L_over_lc_with_ends(w, e))
    # nematic: a rod's mean contact count depends on its own tilt c = u·d, so its count is a
    # mixture of Poisson laws; (A.9) is the ratio of the tilt-averaged pairs and spans
    rho = float(_pos("length density rho", rho, allow_array=False))
    L = float(_pos("rod length L", L, allow_array=False))
    r_c = float(_pos("capture distance r_c", r_c, allow_array=False))
    _, wc, sin_c = _watson_sin_table(S)
    w = rho * r_c * (2.0 * sin_c * L + np.pi * r_c)
    e = np.pi * rho * r_c**2 * (1.0 + 4.0 * r_c / (3.0 * L))
    pairs, span = _pairs_and_span(w, e)
    return float((wc @ pairs) / (wc @ span))


def rho_for_L_over_lc_rods_3d(target, L, r_c, S: float = 0.0) -> float:
    """Length density ρ (μm⁻²) of monodisperse 3D rods at which (3D.5) gives L/ℓ_c = ``target``
    (:func:`L_over_lc_rods_3d`, capture distance r_c μm, Watson order S); L/ℓ_c rises from its
    ρ → 0 limit, a little below 3 with the end contacts (2.77 at r_c/L = 0.05, 2.44 at 0.2), so
    the target must exceed it. The rod count of a box of volume V is ρV/L."""
    target = _pos("target L/lc", target, allow_array=False)
    L = float(_pos("rod length L", L, allow_array=False))
    r_c = float(_pos("capture distance r_c", r_c, allow_array=False))
    S = float(S)
    scale = 1.0 / (L * r_c)  # ω ~ 1: one contact per rod
    return _invert_rho(lambda r: float(L_over_lc_rods_3d(r, L, r_c, S)), target, scale, "L/lc (3D rods)")


def g_affine_rods_3d(mu, rho):
    """Affine shear modulus of an isotropic 3D network of stretchable rods, pN/μm²:

        G_affine = μ ρ ⟨n_x² n_y²⟩ = μ ρ / 15      (docs/theory_3d.md, eq. 3D.3)

    (a segment along n is stretched by the strain γ n_x n_y under simple shear γ; ⟨n_x² n_y²⟩ =
    1/15 over the sphere, against ⟨cos²θ sin²θ⟩ = 1/8 on the circle in 2D). ρ is the length
    density of the load-bearing rods (the span between their outermost crosslinks), μm⁻².

    Parameters
    ----------
    mu : float or array_like
        Stretching modulus μ, pN.
    rho : float or array_like
        Load-bearing length density, μm⁻².
    """
    mu = _pos("stretching modulus mu", mu)
    rho = _pos("length density rho", rho)
    return _scalar_out(np.asarray(mu) * np.asarray(rho) / 15.0)


# ----------------------------------------------------------------------------- 3D nematic rods
def watson_weight(c, alpha: float) -> np.ndarray:
    """The Watson density exp(α c²) of c = u·d, up to a constant factor chosen so that it
    does not overflow at large α (divided by e^α for α > 0)."""
    c = np.asarray(c, float)
    return np.exp(alpha * (c * c - (1.0 if alpha > 0 else 0.0)))


def watson_moments(alpha: float) -> tuple[float, float]:
    """⟨c²⟩ and ⟨c⁴⟩ of c = u·d for the Watson (Maier–Saupe) distribution of rod directions
    about a director d, f(u) ∝ exp(α (u·d)²) (α = 0 isotropic: 1/3 and 1/5; α → ∞ all along d)."""
    a = float(alpha)
    if not np.isfinite(a):
        raise InputError(f"alpha must be finite, got {alpha!r}")
    c = np.linspace(-1.0, 1.0, 4001)
    w = watson_weight(c, a)
    from scipy.integrate import simpson

    z = simpson(w, x=c)
    return float(simpson(w * c**2, x=c) / z), float(simpson(w * c**4, x=c) / z)


def watson_alpha_for_order(S: float) -> float:
    """The Watson concentration α whose rods have nematic order S = ⟨P2(u·d)⟩ =
    (3⟨c²⟩ − 1)/2, for −0.45 ≤ S ≤ 0.95 (S = 0: α = 0)."""
    S = float(S)
    if not (-0.45 <= S <= 0.95):
        raise InputError(f"3D nematic order S must lie in [-0.45, 0.95], got {S!r}")
    if S == 0.0:
        return 0.0
    f = lambda a: 1.5 * watson_moments(a)[0] - 0.5 - S  # noqa: E731
    lo, hi = (0.0, 1.0) if S > 0 else (-1.0, 0.0)
    while f(hi) < 0:
        hi *= 2.0
    while f(lo) > 0:
        lo *= 2.0
    return float(scipy.optimize.brentq(f, lo, hi, xtol=1e-12, rtol=1e-12))


def g_affine_rods_3d_nematic(mu, rho, S, director=(0.0, 0.0, 1.0), t=(1.0, 0.0, 0.0),
                             m=(0.0, 1.0, 0.0)) -> float:
    """Affine modulus μρ⟨(t·u)²(m·u)²⟩ (pN/μm²) of stretchable rods of load-bearing length
    density ρ whose directions u follow the Watson distribution of order S about ``director``,
    for shear along t with gradient along m (docs/theory_3d.md, eq. 3D.6). With c = u·d and
    u = c d + √(1 − c²) e, e uniform about d:

        ⟨(t·u)²(m·u)²⟩ = t∥² m∥² ⟨c⁴⟩ + (t∥²|m⊥|² + m∥²|t⊥|² + 4 t∥ m∥ t⊥·m⊥)(⟨c²⟩ − ⟨c⁴⟩)/2
                         + (|t⊥|²|m⊥|² + 2 (t⊥·m⊥)²)(1 − 2⟨c²⟩ + ⟨c⁴⟩)/8,

    which is 1/15 for S = 0 (eq. 3D.3)."""
    d = np.asarray(director, float)
    t = np.asarray(t, float)
    m = np.asarray(m, float)
    for name, v in (("director", d), ("t", t), ("m", m)):
        if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.linalg.norm(v) > 0:
            raise InputError(f"{name} must be a non-zero 3-vector, got {v!r}")
    d, t, m = d / np.linalg.norm(d), t / np.linalg.norm(t), m / np.linalg.norm(m)
    c2, c4 = watson_moments(watson_alpha_for_order(S))
    tp, mp = t @ d, m @ d
    tq, mq = t - tp * d, m - mp * d
    q = (tp * tp * mp * mp * c4
         + (tp * tp * (mq @ mq) + mp * mp * (tq @ tq) + 4 * tp * mp * (tq @ mq)) * (c2 - c4) / 2
         + ((tq @ tq) * (mq @ mq) + 2 * (tq @ mq) ** 2) * (1 - 2 * c2 + c4) / 8)
    return float(_pos("stretching modulus mu", mu, allow_array=False) * _pos("length density rho", rho, allow_array=False) * q)
