"""Tests of the exact entropic (MacKintosh) stretching law, semiflex.energy.entropic.

Independent references: a scipy ``brentq`` root solve of the dimensionless relation (2.17)
written directly in φ (coth for φ > 0, its continuation cot for φ < 0); ``scipy.integrate.quad``
of τ for the energy; central finite differences for every derivative; closed-form limits
derived in the module docstring (rest length, 90κ²/(k_BT L⁴), C/(L_arc − L)², Euler −κπ²/L²).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, optimize

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.build import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.entropic import (EntropicStretch, contour_length, entropic_law, entropic_terms,
                                      extension_coefficient, matched_hookean_terms, rest_length,
                                      small_force_stiffness)
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, HookeanStretch
from semiflex.errors import InputError, NumericalError
from semiflex.solve.response import linear_response

XARCS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)


# ----------------------------------------------------------------------------- reference
def _rhs(phi, x):
    """(1/2φ)[x√φ coth(x√φ) − 1] of (2.17), continued to φ < 0 with cot."""
    if phi > 0:
        q = x * np.sqrt(phi)
        return (q / np.tanh(q) - 1.0) / (2.0 * phi)
    q = x * np.sqrt(-phi)
    return (q / np.tan(q) - 1.0) / (2.0 * phi)


def phi_brentq(x, xa):
    """φ(x) solving x_arc − x = rhs(φ, x) by brentq on a bracket with |φ| x² ≥ 1e-4 (where the
    float rhs has no cancellation); NaN if the root lies closer to φ = 0."""
    f = lambda p: xa - x - _rhs(p, x)  # noqa: E731 - increasing in φ
    x0 = 2 * xa / (1 + np.sqrt(1 + 2 * xa / 3))
    kw = dict(xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    if x > x0:
        lo, hi = 1e-4 / x ** 2, 4 * (x / (2 * (xa - x))) ** 2 + 10 / x ** 2
    else:
        lo, hi = -(np.pi / x) ** 2 * (1 - 1e-15), -1e-4 / x ** 2
    if f(lo) * f(hi) > 0:
        return np.nan
    return optimize.brentq(f, lo, hi, **kw)


def sample_points(xa):
    """x across compression (x/x0 from 1e-3) and tension (up to 1 − 1e-6 of the slack),
    keeping |φ| x² ≥ 1e-3 so the float reference has no cancellation."""
    x0 = rest_length(xa, 1.0)
    comp = x0 * (1 - np.geomspace(1e-3, 0.999, 25))
    ten = xa - (xa - x0) * np.geomspace(1e-6, 0.95, 25)
    xs = np.concatenate([comp, ten])
    phi = np.array([phi_brentq(x, xa) for x in xs])
    keep = np.abs(phi) * xs ** 2 >= 1e-3   # (False for NaN)
    return xs[keep], phi[keep]


# ----------------------------------------------------------------------------- the scalar law
@pytest.mark.parametrize("xa", XARCS)
def test_tension_matches_brentq(xa):
    xs, ref = sample_points(xa)
    assert (ref < 0).sum() >= 10 and (ref > 0).sum() >= 10
    _, tau, _ = entropic_law(xs, xa, 1.0, 1.0)   # κ = k_BT = 1: L_p = 1, τ = φ
    np.testing.assert_allclose(tau, ref, rtol=1e-9, atol=0)


@pytest.mark.parametrize("xa", (0.01, 1.0, 10.0))
def test_dimensional_scaling(xa):
    """τ = φ κ/L_p², E = k_BT ∫φ dx: the dimensional law is the dimensionless one rescaled
    (L_p = 16 so that L = x·L_p is exact; then to rounding)."""
    kappa, kBT = 4.0, 0.25
    Lp = kappa / kBT
    xs, ref = sample_points(xa)
    E, tau, k = entropic_law(xs * Lp, xa * Lp, kappa, kBT)
    e1, t1, k1 = entropic_law(xs, xa, 1.0, 1.0)
    np.testing.assert_allclose(tau, ref * kappa / Lp ** 2, rtol=1e-9)
    np.testing.assert_allclose(tau, t1 * kappa / Lp ** 2, rtol=1e-13)
    np.testing.assert_allclose(k, k1 * kappa / Lp ** 3, rtol=1e-13)
    np.testing.assert_allclose(E, e1 * kBT, rtol=1e-13)


@pytest.mark.parametrize("xa", XARCS)
def test_rest_length(xa):
    L0 = rest_length(xa, 1.0)
    assert xa - L0 == pytest.approx(L0 ** 2 / 6, rel=1e-12)
    # the leading-order form L_arc − L0 ≈ L_arc²/(6 L_p), ratio (L0/L_arc)² = 1 − O(x_arc)
    assert (xa - L0) / (xa ** 2 / 6) == pytest.approx((L0 / xa) ** 2, rel=1e-12)
    assert contour_length(L0, 1.0) == pytest.approx(xa, rel=1e-15)
    E, tau, k = entropic_law(L0, xa, 1.0, 1.0, L0=L0)
    assert E == 0.0 and tau == 0.0 and k > 0
    # τ changes sign at L0
    _, t2, _ = entropic_law(L0 * np.array([1 - 1e-9, 1 + 1e-9]), xa, 1.0, 1.0)
    assert t2[0] < 0 < t2[1]


@pytest.mark.parametrize("xa", XARCS)
def test_linear_stiffness(xa):
    kappa, kBT = 0.0697, 4.1e-3
    Lp = kappa / kBT
    La = xa * Lp
    L0 = rest_length(La, Lp)
    k0 = small_force_stiffness(La, kappa, kBT)
    _, _, k = entropic_law(L0, La, kappa, kBT)
    assert k == pytest.approx(k0, rel=1e-10)
    h = 1e-5 * (La - L0)
    _, t, _ = entropic_law(L0 + np.array([-h, h]), La, kappa, kBT)
    assert (t[1] - t[0]) / (2 * h) == pytest.approx(k0, rel=1e-6)
    # the small-force modulus 90 κ²/(k_BT L_arc⁴) for L_arc ≪ L_p: ratio 1 + x_arc + O(x_arc²)
    ratio = k0 / (90 * kappa ** 2 / (kBT * La ** 4))
    assert abs(ratio - 1 - xa) < 0.5 * xa ** 2


def test_linear_stiffness_limit():
    kappa, kBT = 0.0697, 4.1e-3
    La = 1e-4 * kappa / kBT
    _, _, k = entropic_law(rest_length(La, kappa / kBT), La, kappa, kBT)
    assert k == pytest.approx(90 * kappa ** 2 / (kBT * La ** 4), rel=2e-4)


@pytest.mark.parametrize("xa", XARCS)
def test_stiffness_is_derivative_of_tension(xa):
    """dτ/dL against a 5-point central difference of τ (points at least 1e-3 of the slack
    from full extension, where the difference is well conditioned)."""
    xs, _ = sample_points(xa)
    x0 = rest_length(xa, 1.0)
    xs = xs[xa - xs >= 1e-3 * (xa - x0)]
    h = 1e-3 * np.minimum(xs, xa - xs)
    t = [entropic_law(xs + j * h, xa, 1.0, 1.0, order=1)[1] for j in (-2, -1, 1, 2)]
    fd = (t[0] - 8 * t[1] + 8 * t[2] - t[3]) / (12 * h)
    _, _, k = entropic_law(xs, xa, 1.0, 1.0)
    np.testing.assert_allclose(k, fd, rtol=1e-7)
    assert np.all(k > 0)


@pytest.mark.parametrize("xa", XARCS)
def test_energy_is_integral_of_tension(xa):
    """E(x) = ∫_{x0}^{x} τ against quad, in log-distance variables that make the integrand
    smooth: y = x_arc − e^u towards full extension, y = e^u towards 0."""
    xs, _ = sample_points(xa)
    L0 = rest_length(xa, 1.0)
    xs = xs[xa - xs >= 1e-4 * (xa - L0)][::2]   # closer, L itself carries the error ulp(L_arc)/δ
    E, _, _ = entropic_law(xs, xa, 1.0, 1.0, L0=L0)
    tau = lambda y: entropic_law(y, xa, 1.0, 1.0, order=1, L0=L0)[1]  # noqa: E731
    kw = dict(epsabs=0, epsrel=1e-11, limit=200)
    for x, e in zip(xs, E):
        if x > L0:
            ref, _ = integrate.quad(lambda u: tau(xa - np.exp(u)) * np.exp(u), np.log(xa - x), np.log(xa - L0), **kw)
        else:
            ref, _ = integrate.quad(lambda u: -tau(np.exp(u)) * np.exp(u), np.log(x), np.log(L0), **kw)
        assert e == pytest.approx(ref, rel=1e-10), (x, e, ref)
        assert e > 0


@pytest.mark.parametrize("xa", XARCS)
def test_full_extension_divergence(xa):
    """τ = C/δ² − B/δ + A + O(δ), δ = L_arc − L, with C = k_BT L_arc²/(4L_p) (the leading
    divergence), B = k_BT(1 + L_arc/(2L_p)), A = κ/(4L_p²) − κ/L_arc²."""
    kappa, kBT = 0.0697, 4.1e-3
    Lp = kappa / kBT
    La = xa * Lp
    C = extension_coefficient(La, kappa, kBT)
    assert C == pytest.approx(kBT ** 2 * La ** 2 / (4 * kappa), rel=1e-14)
    B = kBT * (1 + La / (2 * Lp))
    A = kappa / (4 * Lp ** 2) - kappa / La ** 2
    L = La - La * xa * np.array([1e-3, 1e-4, 1e-5, 1e-6])   # B δ/C = 4(1 + x_arc/2) δ/(x_arc L_arc)
    d = La - L                                               # exact (Sterbenz)
    _, tau, _ = entropic_law(L, La, kappa, kBT)
    assert np.all(np.abs(tau * d ** 2 / C - 1) <= 1.5 * B * d / C)           # the leading divergence
    r = tau * d ** 2 / (C - B * d + A * d ** 2)
    np.testing.assert_allclose(r[0], 1.0, rtol=3e-7)      # O(δ³) relative remainder
    np.testing.assert_allclose(r[1:], 1.0, rtol=1e-9)


@pytest.mark.parametrize("xa", XARCS)
def test_compressive_euler_limit(xa):
    """L → 0: τ = −κπ²/L² + k_BT/(L_arc − L) + O(L²); E·L → κπ². No divergence at L > 0."""
    kappa, kBT = 0.0697, 4.1e-3
    La = xa * kappa / kBT
    L0 = rest_length(La, kappa / kBT)
    L = L0 * np.array([1e-3, 1e-4])
    E, tau, _ = entropic_law(L, La, kappa, kBT)
    corr = tau + kappa * np.pi ** 2 / L ** 2
    np.testing.assert_allclose(corr, kBT / (La - L), rtol=1e-3)
    np.testing.assert_allclose(E * L / (kappa * np.pi ** 2), 1.0, rtol=2e-3)
    # τ is finite, negative and increasing everywhere in (0, L0)
    Ls = L0 * np.geomspace(1e-6, 1 - 1e-6, 400)
    _, t, k = entropic_law(Ls, La, kappa, kBT)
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
def _term(n=40, seed=1):
    rng = np.random.default_rng(seed)
    kappa = rng.uniform(0.01, 0.1, n)
    kBT = 4.1e-3
    L0 = rng.uniform(0.05, 2.0, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    d0 = (L0[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1))[:, None, :]
    t = EntropicStretch(nodes=np.stack([np.arange(n), np.arange(n) + n], 1),
                        weights=np.broadcast_to([[-1.0, 1.0]], (n, 1, 2)), d0=d0,
                        group=np.zeros(n, int), L_arc=contour_length(L0, kappa / kBT),
                        kappa=kappa, kBT=kBT, L0=L0)
    La = t.L_arc
    # end-to-end lengths across both branches, rotated off the reference direction
    f = rng.uniform(-1, 1, n)
    ell = np.where(f < 0, L0 * (1 + 0.9 * f), L0 + (La - L0) * 0.99 * f)
    a2 = ang + rng.uniform(-1, 1, n)
    d = (ell[:, None] * np.stack([np.cos(a2), np.sin(a2)], 1))[:, None, :]
    return t, d


def test_term_law_derivatives_fd():
    t, d = _term()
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


def test_term_out_of_range():
    t, d = _term(n=5)
    d = d.copy()
    d[0, 0] *= 1.2 * t.L_arc[0] / np.hypot(*d[0, 0])   # beyond full extension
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
    with pytest.raises(InputError):
        EntropicStretch(nodes=t.nodes, weights=t.weights, d0=t.d0, group=t.group, L_arc=t.L_arc,
                        kappa=-t.kappa, kBT=4.1e-3)
    with pytest.raises(InputError, match="zero-tension"):
        EntropicStretch(nodes=t.nodes, weights=t.weights, d0=t.d0, group=t.group, L_arc=t.L_arc,
                        kappa=t.kappa, kBT=4.1e-3, L0=t.L0 * 1.01)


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
    np.testing.assert_array_equal(st.rest_length, np.hypot(st.d0[:, 0, 0], st.d0[:, 0, 1]))
    np.testing.assert_allclose(st.L_arc, st.L0 + st.L0 ** 2 / (6 * 2.0), rtol=1e-14)
    assert isinstance(terms[1], Bending)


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
