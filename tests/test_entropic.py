"""Tests of the exact entropic (MacKintosh) stretching law, semiflex.energy.entropic.

Independent references: the transverse mode sum L_arc − L = m (k_BT/2) Σ_n 1/(κ(nπ/L)² + τ)
summed numerically term by term (m = 1 planar, m = 2 the printed 3D (2.16)); a scipy ``brentq``
root solve of the dimensionless relation (2.17) written directly in φ (coth for φ > 0, its
continuation cot for φ < 0); ``scipy.integrate.quad`` of τ for the energy; central finite
differences for every derivative; closed-form limits derived in the module docstring (rest
length m L0²/(12 L_p), 180κ²/(m k_BT L⁴), C/(L_arc − L)², Euler −κπ²/L²); and, for the span
law, an independent equilibrium solve of a chain of 1–8 elements in series.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import integrate, optimize

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.entropic import (EntropicStretch, contour_length, crosslink_spans, entropic_law,
                                      entropic_stretch, entropic_terms, extension_coefficient,
                                      matched_hookean_terms, rest_length, small_force_stiffness)
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, HookeanStretch
from semiflex.errors import InputError, NumericalError
from semiflex.solve.response import linear_response

XARCS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)
MODES = (1, 2)   # planar filament (default) and the printed 3D (2.16)


# ----------------------------------------------------------------------------- reference
def _rhs(phi, x):
    """(1/2φ)[x√φ coth(x√φ) − 1] of (2.17), continued to φ < 0 with cot."""
    if phi > 0:
        q = x * np.sqrt(phi)
        return (q / np.tanh(q) - 1.0) / (2.0 * phi)
    q = x * np.sqrt(-phi)
    return (q / np.tan(q) - 1.0) / (2.0 * phi)


def phi_brentq(x, xa, m):
    """φ(x) solving x_arc − x = (m/2) rhs(φ, x) (m transverse modes; m = 2 is (2.17) as printed)
    by brentq on a bracket with |φ| x² ≥ 1e-4 (where the float rhs has no cancellation); NaN
    if the root lies closer to φ = 0."""
    f = lambda p: xa - x - 0.5 * m * _rhs(p, x)  # noqa: E731 - increasing in φ
    x0 = 2 * xa / (1 + np.sqrt(1 + m * xa / 3))
    kw = dict(xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    if x > x0:   # large φ: (m/2) rhs → m x/(4√φ)
        lo, hi = 1e-4 / x ** 2, 4 * (m * x / (4 * (xa - x))) ** 2 + 10 / x ** 2
    else:
        lo, hi = -(np.pi / x) ** 2 * (1 - 1e-15), -1e-4 / x ** 2
    if f(lo) * f(hi) > 0:
        return np.nan
    return optimize.brentq(f, lo, hi, **kw)


def sample_points(xa, m):
    """x across compression (x/x0 from 1e-3) and tension (up to 1 − 1e-6 of the slack),
    keeping |φ| x² ≥ 1e-3 so the float reference has no cancellation."""
    x0 = rest_length(xa, 1.0, m)
    comp = x0 * (1 - np.geomspace(1e-3, 0.999, 25))
    ten = xa - (xa - x0) * np.geomspace(1e-6, 0.95, 25)
    xs = np.concatenate([comp, ten])
    phi = np.array([phi_brentq(x, xa, m) for x in xs])
    keep = np.abs(phi) * xs ** 2 >= 1e-3   # (False for NaN)
    return xs[keep], phi[keep]


def mode_sum_slack(ell, tau, kappa, kBT, m, N=200_000):
    """L_arc − L = m (k_BT/2) Σ_{n≥1} 1/(κ q_n² + τ), q_n = nπ/L: the slack of m transverse
    polarisations of hinged undulation modes, summed term by term (n ≤ N) plus the midpoint
    tail ∫_{N+½}^∞ dn/(a n²)·(1 − τ/(a n²)), a = κπ²/L². Independent of the closed form."""
    a = kappa * np.pi ** 2 / ell ** 2
    n = np.arange(1, N + 1, dtype=float)
    M = N + 0.5
    tail = 1.0 / (a * M) - tau / (3.0 * a * a * M ** 3)
    return 0.5 * m * kBT * (np.sum(1.0 / (a * n * n + tau)) + tail)


# ----------------------------------------------------------------------------- the scalar law
@pytest.mark.parametrize("m", MODES)
def test_law_is_the_transverse_mode_sum(m):
    """The closed form against the mode sum it comes from (tension and compression down to
    0.9 of the Euler load −κπ²/L²): for given (L, τ), L_arc := L + mode sum, and the law at
    (L, L_arc) must return τ. m = 1 is the planar law, m = 2 the printed (2.16)."""
    kappa, kBT = 0.0697, 4.1e-3
    for ell in (0.05, 0.5, 3.0):
        euler = kappa * np.pi ** 2 / ell ** 2
        for tau in np.array([-0.9, -0.3, -1e-3, 1e-3, 0.5, 5.0, 50.0, 1e3]) * euler:
            La = ell + mode_sum_slack(ell, tau, kappa, kBT, m)
            _, t, _ = entropic_law(ell, La, kappa, kBT, transverse_modes=m)
            assert t == pytest.approx(tau, rel=1e-8, abs=1e-12 * euler), (ell, tau)
    # zero tension: the rest slack m L0²/(12 L_p) (2D: L0²/(12 L_p); printed 3D: L0²/(6 L_p))
    L0 = 0.5
    slack = mode_sum_slack(L0, 0.0, kappa, kBT, m)
    assert slack == pytest.approx(m * L0 ** 2 * kBT / (12 * kappa), rel=1e-10)
    assert contour_length(L0, kappa / kBT, m) == pytest.approx(L0 + slack, rel=1e-14)


def test_planar_law_is_the_printed_law_at_half_the_temperature():
    """One polarisation at k_BT is the printed two-polarisation law at k_BT/2 (same κ)."""
    rng = np.random.default_rng(3)
    La = rng.uniform(0.05, 3.0, 50)
    L0 = rest_length(La, 0.0697 / 4.1e-3, 1)
    L = L0 * rng.uniform(0.3, 1.0, 50) + (La - L0) * rng.uniform(0.0, 0.99, 50)
    e1, t1, k1 = entropic_law(L, La, 0.0697, 4.1e-3, transverse_modes=1)
    e2, t2, k2 = entropic_law(L, La, 0.0697, 2.05e-3, transverse_modes=2)
    np.testing.assert_allclose(t1, t2, rtol=1e-13)
    np.testing.assert_allclose(k1, k2, rtol=1e-13)
    np.testing.assert_allclose(e1, e2, rtol=1e-13)
    # the default is the planar law
    np.testing.assert_array_equal(entropic_law(L, La, 0.0697, 4.1e-3)[1], t1)
    with pytest.raises(InputError, match="transverse_modes"):
        entropic_law(L, La, 0.0697, 4.1e-3, transverse_modes=3)
    with pytest.raises(InputError, match="transverse_modes"):
        rest_length(La, 17.0, transverse_modes=True)


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_tension_matches_brentq(xa, m):
    xs, ref = sample_points(xa, m)
    assert (ref < 0).sum() >= 10 and (ref > 0).sum() >= 10
    _, tau, _ = entropic_law(xs, xa, 1.0, 1.0, transverse_modes=m)   # κ = k_BT = 1: L_p = 1, τ = φ
    np.testing.assert_allclose(tau, ref, rtol=1e-9, atol=0)


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", (0.01, 1.0, 10.0))
def test_dimensional_scaling(xa, m):
    """τ = φ κ/L_p², E = k_BT ∫φ dx: the dimensional law is the dimensionless one rescaled
    (L_p = 16 so that L = x·L_p is exact; then to rounding)."""
    kappa, kBT = 4.0, 0.25
    Lp = kappa / kBT
    xs, ref = sample_points(xa, m)
    E, tau, k = entropic_law(xs * Lp, xa * Lp, kappa, kBT, transverse_modes=m)
    e1, t1, k1 = entropic_law(xs, xa, 1.0, 1.0, transverse_modes=m)
    np.testing.assert_allclose(tau, ref * kappa / Lp ** 2, rtol=1e-9)
    np.testing.assert_allclose(tau, t1 * kappa / Lp ** 2, rtol=1e-13)
    np.testing.assert_allclose(k, k1 * kappa / Lp ** 3, rtol=1e-13)
    np.testing.assert_allclose(E, e1 * kBT, rtol=1e-13)


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_rest_length(xa, m):
    L0 = rest_length(xa, 1.0, m)
    assert xa - L0 == pytest.approx(m * L0 ** 2 / 12, rel=1e-12)
    # the leading-order form L_arc − L0 ≈ m L_arc²/(12 L_p), ratio (L0/L_arc)² = 1 − O(x_arc)
    assert (xa - L0) / (m * xa ** 2 / 12) == pytest.approx((L0 / xa) ** 2, rel=1e-12)
    assert contour_length(L0, 1.0, m) == pytest.approx(xa, rel=1e-15)
    E, tau, k = entropic_law(L0, xa, 1.0, 1.0, L0=L0, transverse_modes=m)
    assert E == 0.0 and tau == 0.0 and k > 0
    # τ changes sign at L0
    _, t2, _ = entropic_law(L0 * np.array([1 - 1e-9, 1 + 1e-9]), xa, 1.0, 1.0, transverse_modes=m)
    assert t2[0] < 0 < t2[1]


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_linear_stiffness(xa, m):
    kappa, kBT = 0.0697, 4.1e-3
    Lp = kappa / kBT
    La = xa * Lp
    L0 = rest_length(La, Lp, m)
    k0 = small_force_stiffness(La, kappa, kBT, m)
    _, _, k = entropic_law(L0, La, kappa, kBT, transverse_modes=m)
    assert k == pytest.approx(k0, rel=1e-10)
    h = 1e-5 * (La - L0)
    _, t, _ = entropic_law(L0 + np.array([-h, h]), La, kappa, kBT, transverse_modes=m)
    assert (t[1] - t[0]) / (2 * h) == pytest.approx(k0, rel=1e-6)
    # the small-force modulus 180 κ²/(m k_BT L_arc⁴) for L_arc ≪ L_p: ratio 1 + m x_arc/2 + O(x_arc²)
    ratio = k0 / (180 * kappa ** 2 / (m * kBT * La ** 4))
    assert abs(ratio - 1 - m * xa / 2) < 0.5 * (m * xa / 2) ** 2


@pytest.mark.parametrize("m", MODES)
def test_linear_stiffness_limit(m):
    """k0 → 180κ²/(k_BT L⁴) for a planar filament, 90κ²/(k_BT L⁴) for the printed 3D law."""
    kappa, kBT = 0.0697, 4.1e-3
    La = 1e-4 * kappa / kBT
    _, _, k = entropic_law(rest_length(La, kappa / kBT, m), La, kappa, kBT, transverse_modes=m)
    assert k == pytest.approx({1: 180, 2: 90}[m] * kappa ** 2 / (kBT * La ** 4), rel=2e-4)


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_stiffness_is_derivative_of_tension(xa, m):
    """dτ/dL against a 5-point central difference of τ (points at least 1e-3 of the slack
    from full extension, where the difference is well conditioned)."""
    xs, _ = sample_points(xa, m)
    x0 = rest_length(xa, 1.0, m)
    xs = xs[xa - xs >= 1e-3 * (xa - x0)]
    h = 1e-3 * np.minimum(xs, xa - xs)
    t = [entropic_law(xs + j * h, xa, 1.0, 1.0, order=1, transverse_modes=m)[1] for j in (-2, -1, 1, 2)]
    fd = (t[0] - 8 * t[1] + 8 * t[2] - t[3]) / (12 * h)
    _, _, k = entropic_law(xs, xa, 1.0, 1.0, transverse_modes=m)
    np.testing.assert_allclose(k, fd, rtol=1e-7)
    assert np.all(k > 0)


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_energy_is_integral_of_tension(xa, m):
    """E(x) = ∫_{x0}^{x} τ against quad, in log-distance variables that make the integrand
    smooth: y = x_arc − e^u towards full extension, y = e^u towards 0."""
    xs, _ = sample_points(xa, m)
    L0 = rest_length(xa, 1.0, m)
    # closer, L itself carries the error ulp(L_arc)/δ; every 4th point (11 of 41, the ends kept): each is a quad
    xs = xs[xa - xs >= 1e-4 * (xa - L0)][::4]
    E, _, _ = entropic_law(xs, xa, 1.0, 1.0, L0=L0, transverse_modes=m)
    tau = lambda y: entropic_law(y, xa, 1.0, 1.0, order=1, L0=L0, transverse_modes=m)[1]  # noqa: E731
    kw = dict(epsabs=0, epsrel=1e-11, limit=200)
    for x, e in zip(xs, E):
        if x > L0:
            ref, _ = integrate.quad(lambda u: tau(xa - np.exp(u)) * np.exp(u), np.log(xa - x), np.log(xa - L0), **kw)
        else:
            ref, _ = integrate.quad(lambda u: -tau(np.exp(u)) * np.exp(u), np.log(x), np.log(L0), **kw)
        assert e == pytest.approx(ref, rel=1e-10), (x, e, ref)
        assert e > 0


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_full_extension_divergence(xa, m):
    """τ = C/δ² − B/δ + A + O(δ), δ = L_arc − L, with C = m² k_BT² L_arc²/(16κ) (the leading
    divergence) and, in terms of the slack temperature k = m k_BT/2 and ℓ_p = κ/k,
    B = k(1 + L_arc/(2ℓ_p)), A = κ/(4ℓ_p²) − κ/L_arc² (module notes)."""
    kappa, kBT = 0.0697, 4.1e-3
    Lp = kappa / kBT
    La = xa * Lp
    C = extension_coefficient(La, kappa, kBT, m)
    assert C == pytest.approx(m * m * kBT ** 2 * La ** 2 / (16 * kappa), rel=1e-14)
    kt = 0.5 * m * kBT
    lp = kappa / kt
    B = kt * (1 + La / (2 * lp))
    A = kappa / (4 * lp ** 2) - kappa / La ** 2
    # B δ/C = 8(1 + m x_arc/4) δ/(m x_arc L_arc) = (4 + m x_arc)·1e-3… with δ ∝ m: comparable for both m
    L = La - La * xa * (m / 2) * np.array([1e-3, 1e-4, 1e-5, 1e-6])
    d = La - L                                               # exact (Sterbenz)
    _, tau, _ = entropic_law(L, La, kappa, kBT, transverse_modes=m)
    assert np.all(np.abs(tau * d ** 2 / C - 1) <= 1.5 * B * d / C)           # the leading divergence
    r = tau * d ** 2 / (C - B * d + A * d ** 2)
    np.testing.assert_allclose(r[0], 1.0, rtol=3e-7)      # O(δ³) relative remainder
    np.testing.assert_allclose(r[1:], 1.0, rtol=1e-9)


@pytest.mark.parametrize("m", MODES)
@pytest.mark.parametrize("xa", XARCS)
def test_compressive_euler_limit(xa, m):
    """L → 0: τ = −κπ²/L² + (m k_BT/2)/(L_arc − L) + O(L²); E·L → κπ². No divergence at L > 0."""
    kappa, kBT = 0.0697, 4.1e-3
    La = xa * kappa / kBT
    L0 = rest_length(La, kappa / kBT, m)
    L = L0 * np.array([1e-3, 1e-4])
    E, tau, _ = entropic_law(L, La, kappa, kBT, transverse_modes=m)
    corr = tau + kappa * np.pi ** 2 / L ** 2
    np.testing.assert_allclose(corr, 0.5 * m * kBT / (La - L), rtol=1e-3)
    np.testing.assert_allclose(E * L / (kappa * np.pi ** 2), 1.0, rtol=2e-3)
    # τ is finite, negative and increasing everywhere in (0, L0)
    Ls = L0 * np.geomspace(1e-6, 1 - 1e-6, 400)
    _, t, k = entropic_law(Ls, La, kappa, kBT, transverse_modes=m)
    assert np.all(np.isfinite(t)) and np.all(t < 0) and np.all(np.diff(t) > 0) and np.all(k > 0)


def test_out_of_range_returns_inf_without_warnings():
    E, tau, k = entropic_law(np.array([0.0, 1.0, 1.5, np.nan, 0.5]), 1.0, 1.0, 1.0)
    assert np.all(np.isinf(E[:4])) and np.all(np.isnan(tau[:4])) and np.all(np.isnan(k[:4]))
    assert np.isfinite(E[4]) and np.isfinite(tau[4])


def test_vectorised_mixed_lengths_match_scalar():
    rng = np.random.default_rng(0)
    xa = np.exp(rng.uniform(np.log(0.005), np.log(20), 400))
    x0 = rest_length(xa, 1.0)
    u = rng.uniform(-1, 1, xa.size)
    x = np.where(u < 0, x0 * (1 + 0.999 * u), x0 + (xa - x0) * 0.999999 * u)
    E, t, k = entropic_law(x, xa, 1.0, 1.0)
    for i in range(0, xa.size, 37):
        e1, t1, k1 = entropic_law(x[i], xa[i], 1.0, 1.0)
        assert (e1, t1, k1) == (pytest.approx(E[i], rel=1e-14), pytest.approx(t[i], rel=1e-14),
                                pytest.approx(k[i], rel=1e-14))


# ----------------------------------------------------------------------------- the term
def _term(n=40, seed=1, m=1):
    """n elements in spans of 1–4 elements with random shares f (Σ f = 1 per span), each
    span with its own κ and rest length; and bond vectors across both branches."""
    rng = np.random.default_rng(seed)
    kBT = 4.1e-3
    sizes = []
    while sum(sizes) < n:
        sizes.append(int(rng.integers(1, 5)))
    sizes[-1] -= sum(sizes) - n
    span = np.repeat(np.arange(len(sizes)), sizes)
    w = rng.uniform(0.2, 1.0, n)
    f = w / np.bincount(span, weights=w)[span]
    kappa = rng.uniform(0.01, 0.1, len(sizes))[span]
    L0s = rng.uniform(0.05, 2.0, len(sizes))[span]
    L0 = f * L0s
    ang = rng.uniform(0, 2 * np.pi, n)
    d0 = (L0[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1))[:, None, :]
    t = EntropicStretch(nodes=np.stack([np.arange(n), np.arange(n) + n], 1),
                        weights=np.broadcast_to([[-1.0, 1.0]], (n, 1, 2)), d0=d0,
                        group=np.zeros(n, int), L_arc=f * contour_length(L0s, kappa / kBT, m),
                        kappa=kappa, kBT=kBT, L0=L0, span_fraction=f, span=span, transverse_modes=m)
    La = t.L_arc
    # end-to-end lengths across both branches, rotated off the reference direction
    u = rng.uniform(-1, 1, n)
    ell = np.where(u < 0, L0 * (1 + 0.9 * u), L0 + (La - L0) * 0.99 * u)
    a2 = ang + rng.uniform(-1, 1, n)
    d = (ell[:, None] * np.stack([np.cos(a2), np.sin(a2)], 1))[:, None, :]
    return t, d


@pytest.mark.parametrize("m", MODES)
def test_term_is_the_span_law_on_each_share(m):
    """An element holding the share f of a span: τ_e(ℓ) = τ_span(ℓ/f), E_e(ℓ) = f·E_span(ℓ/f),
    dτ_e/dℓ = (dτ_span/dL)/f, with the span law evaluated directly at the span's length."""
    t, d = _term(m=m, seed=4)
    f = t.span_fraction
    assert np.any(f < 0.5) and t.n_spans < t.n_elements
    ell = np.hypot(d[:, 0, 0], d[:, 0, 1])
    e, g, K = t.law(d, order=2)
    Es, ts, ks = entropic_law(ell / f, t.span_contour_length, t.kappa, t.kBT, transverse_modes=m)
    np.testing.assert_allclose(e, f * Es, rtol=1e-11)
    np.testing.assert_allclose(t.tension(ell)[0], ts, rtol=1e-11)
    np.testing.assert_allclose(t.tension(ell, order=2)[1], ks / f, rtol=1e-11)
    # span parameters: L_arc,span = L0,span + m L0,span²/(12 L_p); linear stiffness k0_span/f
    L0s = t.span_rest_length
    np.testing.assert_allclose(t.span_contour_length, L0s + m * L0s ** 2 / (12 * t.persistence_length), rtol=1e-13)
    np.testing.assert_allclose(t.linear_stiffness,
                               small_force_stiffness(t.span_contour_length, t.kappa, t.kBT, m) / f, rtol=1e-12)
    np.testing.assert_allclose(t.linear_modulus, small_force_stiffness(t.span_contour_length, t.kappa, t.kBT, m)
                               * L0s, rtol=1e-12)


@pytest.mark.parametrize("m", MODES)
def test_term_law_derivatives_fd(m):
    t, d = _term(m=m)
    e, g, K = t.law(d, order=2)
    ell = np.hypot(d[:, 0, 0], d[:, 0, 1])
    h = 1e-7 * np.minimum(ell, t.L_arc - ell)
    for a in range(2):
        dp = d.copy()
        dm = d.copy()
        dp[:, 0, a] += h
        dm[:, 0, a] -= h
        ep, gp, _ = t.law(dp, order=1)
        em, gm, _ = t.law(dm, order=1)
        np.testing.assert_allclose(g[:, 0, a], (ep - em) / (2 * h), rtol=1e-5,
                                   atol=1e-7 * np.abs(g).max())
        fd = (gp[:, 0, :] - gm[:, 0, :]) / (2 * h[:, None])
        scale = np.abs(K[:, 0, :, 0, :]).reshape(-1, 4).max(axis=1)
        np.testing.assert_allclose(K[:, 0, :, 0, a], fd, rtol=1e-5, atol=0)
        assert np.all(np.abs(K[:, 0, :, 0, a] - fd).max(axis=1) <= 1e-5 * scale)
    # symmetric; dE/dd = τ n̂
    np.testing.assert_allclose(K[:, 0, 0, 0, 1], K[:, 0, 1, 0, 0], rtol=1e-14)
    tau, _ = t.tension(ell)
    np.testing.assert_allclose(np.hypot(g[:, 0, 0], g[:, 0, 1]), np.abs(tau), rtol=1e-14)


@pytest.mark.parametrize("m", MODES)
def test_term_law_in_3d(m):
    """The law of a 3D bond vector is that of its length, with gradient τ n̂ and Hessian
    k n̂n̂ᵀ + τ/ℓ (I − n̂n̂ᵀ), checked by central differences in x, y and z. The length was
    hypot(x, y): an element along z at rest had E = inf, and the full FCC lattice G < 0
    (audit, stop 36)."""
    t2, d2 = _term(m=m, seed=5)
    rng = np.random.default_rng(5)
    n = d2.shape[0]
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    # the planar vectors lifted to 3D and rotated: tilted out of the xy plane, same lengths
    d3 = (np.concatenate([d2[:, 0, :], np.zeros((n, 1))], axis=1) @ R.T)[:, None, :]
    d03 = (np.concatenate([t2.d0[:, 0, :], np.zeros((n, 1))], axis=1) @ R.T)[:, None, :]
    t = dataclasses.replace(t2, d0=d03)
    e2, _, _ = t2.law(d2, order=2)
    e, g, K = t.law(d3, order=2)
    np.testing.assert_allclose(e, e2, rtol=1e-10)  # rotation rounds the lengths
    ell = np.sqrt(np.einsum("ij,ij->i", d3[:, 0], d3[:, 0]))
    h = 1e-7 * np.minimum(ell, t.L_arc - ell)
    for a in range(3):
        dp, dm = d3.copy(), d3.copy()
        dp[:, 0, a] += h
        dm[:, 0, a] -= h
        ep, gp, _ = t.law(dp, order=1)
        em, gm, _ = t.law(dm, order=1)
        np.testing.assert_allclose(g[:, 0, a], (ep - em) / (2 * h), rtol=1e-5, atol=1e-7 * np.abs(g).max())
        fd = (gp[:, 0, :] - gm[:, 0, :]) / (2 * h[:, None])
        scale = np.abs(K[:, 0, :, 0, :]).reshape(n, -1).max(axis=1)
        assert np.all(np.abs(K[:, 0, :, 0, a] - fd).max(axis=1) <= 1e-5 * scale)
    at_rest = (t.L0[:, None] * np.tile([0.0, 0.0, 1.0], (n, 1)))[:, None, :]  # along z
    e0, g0, _ = t.law(at_rest, order=1)
    np.testing.assert_allclose(e0, 0.0, atol=1e-12 * np.abs(e).max())
    np.testing.assert_allclose(g0, 0.0, atol=1e-9 * np.abs(g).max())


def test_full_fcc_lattice_with_the_entropic_law_is_its_closed_form():
    """The full FCC lattice deforms affinely: G = k0/a with the span's small-force stiffness
    k0, for either number of transverse modes, equal to the matched Hookean lattice's (it
    was −2.5e-4 pN/μm², exit 0)."""
    import tomllib

    from semiflex.config import spec_from_dict
    from semiflex.generate import build_from_spec

    doc = tomllib.loads('''
seed = 1
[lattice]
kind = "fcc"
n = 3
a = 1.0
p = 1.0
phantom = false
[[species]]
name = "fibre"
mu = 1.0
l_b = 0.01
''')
    net, _ = build_from_spec(spec_from_dict(doc))
    kappa, kBT, L0 = 1.0 * 0.01**2, 4.1e-3, 1.0 / np.sqrt(2.0)
    for m in MODES:
        k0 = small_force_stiffness(contour_length(L0, kappa / kBT, m), kappa, kBT, m)
        Ge = linear_response(EnergyModel(net, terms=entropic_terms(net, transverse_modes=m))).G
        Gh = linear_response(EnergyModel(net, terms=matched_hookean_terms(net, transverse_modes=m))).G
        assert Ge == pytest.approx(k0 / 1.0, rel=1e-9) and Gh == pytest.approx(Ge, rel=1e-9)


def test_term_out_of_range():
    t, d = _term(n=5)
    d = d.copy()
    d[0, 0] *= 1.2 * t.L_arc[0] / np.hypot(*d[0, 0])   # beyond full extension of its share
    d[1, 0] = 0.0                                        # collapsed
    e, g, K = t.law(d, order=2)
    assert np.isinf(e[0]) and np.isinf(e[1]) and np.all(np.isfinite(e[2:]))
    assert np.all(np.isnan(g[:2])) and np.all(np.isnan(K[:2]))
    np.testing.assert_array_equal(t.out_of_range(d), [True, True, False, False, False])
    with pytest.raises(NumericalError, match="physical range"):
        t.check(d)
    _, dok = _term(n=5)
    t.check(dok)  # in range: no error


def test_term_validates_parameters():
    t, _ = _term(n=3)
    kw = dict(nodes=t.nodes, weights=t.weights, d0=t.d0, group=t.group, kBT=4.1e-3)
    with pytest.raises(InputError):
        EntropicStretch(**kw, L_arc=t.L_arc, kappa=-t.kappa)
    with pytest.raises(InputError, match="zero-tension"):
        EntropicStretch(**kw, L_arc=t.L_arc, kappa=t.kappa, L0=t.L0 * 1.01, span_fraction=t.span_fraction,
                        span=t.span)
    with pytest.raises(InputError, match="add up to 1"):
        EntropicStretch(**kw, L_arc=t.L_arc, kappa=t.kappa, span_fraction=0.5)
    with pytest.raises(InputError, match="transverse_modes"):
        EntropicStretch(**kw, L_arc=t.L_arc, kappa=t.kappa, transverse_modes=3)
    # the 3D law's L0 is not the 2D law's: a 3D L_arc with the default 2D law is refused
    L0 = np.array([0.3, 0.5, 1.0])
    La3 = contour_length(L0, t.kappa / 4.1e-3, 2)
    EntropicStretch(**kw, L_arc=La3, kappa=t.kappa, L0=L0, transverse_modes=2)
    with pytest.raises(InputError, match="zero-tension"):
        EntropicStretch(**kw, L_arc=La3, kappa=t.kappa, L0=L0)


# ----------------------------------------------------------------------------- a span, meshed
def _chain(k, L0s, seed=0):
    """A straight span of rest length L0s along x cut into k elements of unequal lengths:
    nodes 0 … k, reference positions X (k + 1,), and the HookeanStretch geometry."""
    w = np.random.default_rng(seed).uniform(0.3, 1.0, k)
    X = np.concatenate([[0.0], np.cumsum(w / w.sum() * L0s)])
    X[-1] = L0s
    d0 = np.stack([np.diff(X), np.zeros(k)], 1)[:, None, :]
    h = HookeanStretch(nodes=np.stack([np.arange(k), np.arange(k) + 1], 1),
                       weights=np.broadcast_to([[-1.0, 1.0]], (k, 1, 2)), d0=d0, group=np.zeros(k, int),
                       mu=np.ones(k))
    return X, h


def _pull(term, X, ell):
    """End-to-end length ell imposed on the chain (node 0 at 0, node k at ell), interior nodes
    relaxed along the axis by an independent root solve of the force balance τ_j = τ_{j+1},
    started off the equilibrium. Returns (end tension, total energy)."""
    k = term.n_elements
    x_lo, x_hi = 0.0, ell

    def lengths(xi):
        return np.diff(np.concatenate([[x_lo], xi, [x_hi]]))

    def resid(xi):
        tau, _ = term.tension(lengths(xi))
        return tau[:-1] - tau[1:]           # net force on each interior node

    def jac(xi):
        _, kk = term.tension(lengths(xi), order=2)
        J = np.zeros((k - 1, k - 1))
        for j in range(k - 1):              # ∂ℓ_j/∂x_j = +1, ∂ℓ_{j+1}/∂x_j = −1
            J[j, j] = kk[j] + kk[j + 1]
            if j > 0:
                J[j, j - 1] = -kk[j]
            if j < k - 2:
                J[j, j + 1] = -kk[j + 1]
        return J

    xi = X[1:-1] * ell / X[-1]
    if k > 1:   # start off the equilibrium: interior nodes moved by 30 % of what their elements allow
        ln = lengths(xi)
        room = np.minimum(ln, term.L_arc - ln)
        xi = xi + 0.3 * np.minimum(room[:-1], room[1:]) * np.sin(np.arange(k - 1) + 1.0)
        r = resid(xi)
        for _ in range(100):    # Newton with backtracking on |r| (staying inside 0 < ℓ < L_arc)
            dx = np.linalg.solve(jac(xi), -r)
            step, better = 1.0, False
            while step > 1e-4 and not better:
                xn = xi + step * dx
                ln = lengths(xn)
                if np.all((ln > 0) & (ln < term.L_arc)):
                    rn = resid(xn)
                    better = np.abs(rn).max() < np.abs(r).max()
                step *= 0.5
            if not better:      # at the rounding floor
                break
            xi, r = xn, rn
    ln = lengths(xi)
    d = np.stack([ln, np.zeros(k)], 1)[:, None, :]
    e, _, _ = term.law(d, order=0)
    tau, _ = term.tension(ln)
    assert np.abs(tau - tau[0]).max() <= 1e-10 * max(abs(tau[0]), 1e-12)
    return float(tau[-1]), float(e.sum())


@pytest.mark.parametrize("m", MODES)
def test_span_force_extension_does_not_depend_on_the_mesh(m):
    """Issue #14: the slack belongs to the crosslink-to-crosslink span. One span (L0 = 0.6 μm,
    L_p = 2 μm) meshed into 1, 2, 4, 8 unequal elements and pulled to end-to-end lengths from
    0.5 L0 to 0.995 of full extension: the end tension and the stored energy are those of the
    span law (one element; and entropic_law at the span's parameters) to 1e-6. The
    per-element slack (every element its own span, the old assignment) is far off."""
    kappa, kBT, L0s = 2.0 * 4.1e-3, 4.1e-3, 0.6
    La = contour_length(L0s, kappa / kBT, m)
    ells = np.concatenate([L0s * np.array([0.5, 0.8, 0.99]), L0s + (La - L0s) * np.array([0.01, 0.3, 0.8, 0.995])])
    E_ref, t_ref, _ = entropic_law(ells, La, kappa, kBT, transverse_modes=m)
    for k in (1, 2, 4, 8):
        X, h = _chain(k, L0s, seed=k)
        term = entropic_stretch(h, kappa, kBT, span=np.zeros(k, int), transverse_modes=m)
        np.testing.assert_allclose(term.span_contour_length, La, rtol=1e-14)
        tE = np.array([_pull(term, X, ell) for ell in ells])
        np.testing.assert_allclose(tE[:, 0], t_ref, rtol=1e-6)
        np.testing.assert_allclose(tE[:, 1], E_ref, rtol=1e-6)
        if k > 1:   # the old per-element slack: Σ ℓ0_e²/(12 L_p) < L0²/(12 L_p), a stiffer span
            old = entropic_stretch(h, kappa, kBT, transverse_modes=m)
            assert old.L_arc.sum() - L0s < 0.7 * (La - L0s)
            assert _pull(old, X, ells[3])[0] > 1.5 * t_ref[3]


# ----------------------------------------------------------------------------- on a network
@pytest.fixture(scope="module")
def net():
    # L_p = 2 μm (κ = 2 k_BT) so that the thermal slack of the segments is large enough for
    # finite-difference steps; pins at least 0.05 μm apart
    sp = Species.from_persistence_length("actin", 1.0, 2.0, Monodisperse(2.0))
    spec = NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lc=8),),
                       crosslinks=CrosslinkSpec(min_spacing=0.05), interior_nodes=1, seed=2)
    return build_network(spec)[0]


def test_entropic_terms_replace_only_stretch(net):
    base = [type(t) for t in EnergyModel(net).terms]
    terms = entropic_terms(net)
    assert [type(t) for t in terms] == [EntropicStretch if c is HookeanStretch else c for c in base]
    st = terms[0]
    assert st.transverse_modes == 1   # the 2D law is the default
    np.testing.assert_array_equal(st.rest_length, np.hypot(st.d0[:, 0, 0], st.d0[:, 0, 1]))
    # slack per span: L_arc,span = L0,span + L0,span²/(12 L_p), L0,span = Σ of its elements' |d0|
    L0s = np.bincount(st.span, weights=st.rest_length)[st.span]
    np.testing.assert_allclose(st.span_rest_length, L0s, rtol=1e-14)
    np.testing.assert_allclose(st.span_contour_length, L0s + L0s ** 2 / (12 * 2.0), rtol=1e-14)
    np.testing.assert_allclose(st.L_arc.sum(), (L0s + L0s ** 2 / 24.0)[np.unique(st.span, return_index=True)[1]].sum(),
                               rtol=1e-13)
    assert st.n_spans < st.n_elements   # interior_nodes = 1: two elements per span
    # the printed 3D law on request: L0²/(6 L_p)
    st3 = entropic_terms(net, transverse_modes=2)[0]
    np.testing.assert_allclose(st3.span_contour_length, L0s + L0s ** 2 / (6 * 2.0), rtol=1e-14)
    assert isinstance(terms[1], Bending)


def test_entropic_slack_at_each_species_temperature():
    """entropic_terms takes k_BT from each segment's species by default: a species given
    L_p = 2 μm at twice room temperature has the same L_p (hence the same slack
    L0²/(12 L_p)) as one given L_p = 2 μm at room temperature, although its κ is twice as
    large; an explicit kBT still overrides it for every segment."""
    for kBT in (4.1e-3, 8.2e-3):
        sp = Species.from_persistence_length("actin", 1.0, 2.0, Monodisperse(2.0), kBT=kBT)
        spec = NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lc=8),),
                           crosslinks=CrosslinkSpec(min_spacing=0.05), interior_nodes=1, seed=2)
        net_kbt = build_network(spec)[0]
        st = entropic_terms(net_kbt)[0]
        np.testing.assert_array_equal(np.broadcast_to(st.kBT, (st.n_elements,)), kBT)
        L0s = st.span_rest_length
        np.testing.assert_allclose(st.span_contour_length, L0s + L0s ** 2 / (12 * 2.0), rtol=1e-14)
    net_hot = net_kbt  # the last one built: k_BT = 8.2e-3
    forced = entropic_terms(net_hot, kBT=4.1e-3)[0]  # κ twice as large at room temperature: L_p = 4 μm
    L0s = forced.span_rest_length
    np.testing.assert_allclose(forced.span_contour_length, L0s + L0s ** 2 / (12 * 4.0), rtol=1e-14)


def test_crosslink_spans_run_from_crosslink_to_crosslink(net):
    """Every span starts at a chain start or a crosslink node, no crosslink node lies inside a
    span, and each span's elements are consecutive segments of one filament."""
    span = crosslink_spans(net)
    snodes, _, sfil = net.segments
    xl = set(net.xl_node[net.xl_node >= 0].tolist())
    first = np.r_[True, span[1:] != span[:-1]]
    assert np.all(np.diff(span) >= 0) and span[0] == 0 and np.all(np.diff(span) <= 1)
    chain_start = np.r_[True, sfil[1:] != sfil[:-1]]
    for e in range(span.size):
        if first[e]:
            assert chain_start[e] or int(snodes[e, 0]) in xl
        else:
            assert int(snodes[e, 0]) not in xl and sfil[e] == sfil[e - 1]
    assert span[-1] + 1 == net.n_crosslinks * 2 - net.n_filaments  # 2 ends per crosslink, n_xl − 1 spans per chain
    sp = Species.from_persistence_length("actin", 1.0, 2.0, Monodisperse(2.0))
    spring = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lc=8),),
                                       crosslinks=CrosslinkSpec(mode="spring", k=10.0), max_segment=0.5, seed=2))[0]
    with pytest.raises(InputError, match="pinned crosslinks"):
        entropic_terms(spring)


def test_span_parameters_do_not_depend_on_interior_nodes():
    """The same network meshed with 0, 1, 3 interior nodes per span: the same spans with the
    same contour and rest lengths and the same span stiffness k0 = f·(element stiffness)."""
    sp = Species.from_persistence_length("actin", 1.0, 2.0, Monodisperse(2.0))
    out, n_el = [], []
    for n_int in (0, 1, 3):
        spec = NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lc=8),),
                           crosslinks=CrosslinkSpec(min_spacing=0.05), interior_nodes=n_int, seed=2)
        st = entropic_terms(build_network(spec)[0])[0]
        first = np.unique(st.span, return_index=True)[1]
        assert np.all(np.bincount(st.span) >= n_int + 1)   # (a default ℓ_b rule may add elements)
        n_el.append(st.n_elements)
        out.append((st.span_contour_length[first], st.span_rest_length[first],
                    (st.linear_stiffness * st.span_fraction)[first]))
    assert n_el[0] < n_el[1] < n_el[2]   # three different meshes
    for o in out[1:]:
        for a, b in zip(o, out[0]):
            np.testing.assert_allclose(a, b, rtol=1e-12)


def test_reference_state_is_stress_free(net):
    m = EnergyModel(net, terms=entropic_terms(net))
    E, g = m.value_and_gradient(m.zeros(), np.eye(2))
    assert E == 0.0
    assert np.abs(g).max() == 0.0
    assert np.abs(m.gradient_F(m.zeros(), np.eye(2))).max() == 0.0


def test_linear_response_equals_matched_hookean(net):
    me = EnergyModel(net, terms=entropic_terms(net))
    mh = EnergyModel(net, terms=matched_hookean_terms(net))
    He, Hh = me.hessian(me.zeros(), np.eye(2)), mh.hessian(mh.zeros(), np.eye(2))
    assert abs(He - Hh).max() <= 1e-12 * abs(Hh).max()
    Ge, Gh = linear_response(me).G, linear_response(mh).G
    assert Ge == pytest.approx(Gh, rel=1e-6)   # (stiffness spread ∝ 1/L0⁴ amplifies rounding)
    assert Ge > 0


def _deformed(m, seed=0):
    """A random state with every segment in range, shrunk from (γ = 0.01, |u| ~ 2e-3 μm)."""
    rng = np.random.default_rng(seed)
    st = m.terms[0]
    z = rng.standard_normal(m.n_free)
    amp = 1.0
    while True:
        F = simple_shear(0.01 * amp)
        x = 2e-3 * amp * z
        d = m.bond_vectors(st, m.displacements(x), F)
        if not st.out_of_range(d).any():
            break
        amp *= 0.7
    ell = np.hypot(d[:, 0, 0], d[:, 0, 1])
    slack = (ell - st.L0) / (st.L_arc - st.L0)
    assert slack.max() > 0.5 and slack.min() < -0.3  # strongly nonlinear in both branches
    assert (ell > st.L0).any() and (ell < st.L0).any()
    return x, F


def test_model_gradient_and_hessian_fd(net):
    m = EnergyModel(net, terms=entropic_terms(net))
    x, F = _deformed(m)
    E, g = m.value_and_gradient(x, F)
    H = m.hessian(x, F)
    rng = np.random.default_rng(5)
    h = 2e-8

    def d5(f):  # 5-point central difference along the stencil offsets −2h … 2h
        v = [f(j * h) for j in (-2, -1, 1, 2)]
        return (v[0] - 8 * v[1] + 8 * v[2] - v[3]) / (12 * h)

    for _ in range(3):
        p = rng.standard_normal(m.n_free)
        p /= np.abs(p).max()
        assert d5(lambda t: m.energy(x + t * p, F)) == pytest.approx(g @ p, rel=1e-6)
        fd = d5(lambda t: m.value_and_gradient(x + t * p, F)[1])
        Hp = H @ p
        assert np.abs(Hp - fd).max() <= 1e-6 * np.abs(Hp).max()
    # ∂E/∂F and the mixed block E_uF against differences in F
    gF = m.gradient_F(x, F)
    HuF, HFF = m.mixed(x, F)
    for j in range(4):
        e = np.zeros(4)
        e[j] = 1.0
        e = e.reshape(2, 2)
        assert d5(lambda t: m.energy(x, F + t * e)) == pytest.approx(gF.reshape(-1)[j], rel=1e-6,
                                                                     abs=1e-9 * np.abs(gF).max())
        fd = d5(lambda t: m.value_and_gradient(x, F + t * e)[1])
        assert np.abs(HuF[:, j] - fd).max() <= 1e-6 * np.abs(HuF).max()
        fdF = d5(lambda t: m.gradient_F(x, F + t * e).reshape(-1))
        np.testing.assert_allclose(HFF[:, j], fdF, rtol=1e-6, atol=1e-6 * np.abs(HFF).max())


def test_model_rejects_overstretched_state(net):
    """Current engine behaviour: a non-finite energy raises NumericalError (see module notes)."""
    m = EnergyModel(net, terms=entropic_terms(net))
    with pytest.raises(NumericalError):
        m.value_and_gradient(m.zeros(), simple_shear(0.5))
