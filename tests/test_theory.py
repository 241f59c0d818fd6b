"""Tests of semiflex.theory against independent computations.

Independent references used here: explicit Poisson-pmf sums (scipy.stats.poisson,
n ≤ 200) of (A.9)/(A.11); brute-force nested quadrature of (5.1)/(B.5)/(5.8);
explicit tensor rotation with einsum; a Monte Carlo of the Appendix C construction.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, special, stats

from semiflex import theory as th
from semiflex.errors import NumericalError

N_MAX = 200
NS = np.arange(N_MAX + 1)


# ----------------------------------------------------------------------------- test distributions
class Delta:
    def __init__(self, L):
        self.L = float(L)

    def mean(self):
        return self.L

    def expect(self, f):
        return float(np.asarray(f(self.L)))


class TwoPoint:
    def __init__(self, L1, L2, p1):
        self.L1, self.L2, self.p1 = float(L1), float(L2), float(p1)

    def mean(self):
        return self.p1 * self.L1 + (1 - self.p1) * self.L2

    def expect(self, f):
        return float(self.p1 * np.asarray(f(self.L1)) + (1 - self.p1) * np.asarray(f(self.L2)))


class TruncatedExponential:
    """(3.11): P(L) = exp(-(L - l0)/ell)/ell for L ≥ l0; mean l0 + ell (3.12)."""

    def __init__(self, l0, ell):
        self.l0, self.ell = float(l0), float(ell)

    def pdf(self, L):
        return np.exp(-(L - self.l0) / self.ell) / self.ell

    def mean(self):
        return self.l0 + self.ell

    def expect(self, f):
        val, _ = integrate.quad(lambda L: float(np.asarray(f(L))) * self.pdf(L), self.l0, np.inf,
                                epsabs=0.0, epsrel=1e-12, limit=200)
        return val


# ----------------------------------------------------------------------------- reference sums
def pmf_sums(lam):
    """Explicit (A.9)/(A.11) sums with the Poisson pmf, n = 2..200."""
    p = stats.poisson.pmf(NS, lam)
    m = NS >= 2
    span = np.sum(p[m] * (NS[m] - 1) / (NS[m] + 1))
    pairs = np.sum(p[m] * (NS[m] - 1))
    return span, pairs


def nc_quad_ref(theta, rho, L, alpha):
    """(5.1) by quad, with P(θ) written with scipy.special.iv."""
    P = lambda x: np.exp(alpha * np.cos(2 * x)) / (2 * np.pi * special.iv(0, alpha))
    val, _ = integrate.quad(lambda psi: np.sin(psi) * P(theta + psi), 0, np.pi, epsabs=0, epsrel=1e-11,
                            limit=200)
    return 2 * rho * L * L * val


# ----------------------------------------------------------------------------- Poisson sums
@pytest.mark.parametrize("lam", [1e-7, 1e-4, 1e-3, 0.2, 0.4999, 0.5, 0.5001, 1.0, 3.7, 20.0, 80.0])
def test_poisson_sums_vs_pmf(lam):
    span, pairs = pmf_sums(lam)
    assert th.poisson_span_factor(lam) == pytest.approx(span, rel=1e-11, abs=1e-300)
    assert th.poisson_pair_count(lam) == pytest.approx(pairs, rel=1e-11, abs=1e-300)


def test_poisson_sums_closed_form_and_vectorised():
    lam = np.array([0.7, 2.0, 9.0])
    np.testing.assert_allclose(th.poisson_span_factor(lam), 1 + np.exp(-lam) - 2 / lam * (1 - np.exp(-lam)),
                               rtol=1e-13)
    np.testing.assert_allclose(th.poisson_pair_count(lam), lam - (1 - np.exp(-lam)), rtol=1e-13)
    assert th.poisson_span_factor(0.0) == 0.0 and th.poisson_pair_count(0.0) == 0.0
    with pytest.raises(ValueError):
        th.poisson_span_factor(-1.0)


def test_poisson_crossings():
    assert th.poisson_crossings(3.0, 2.0, 1.5) == pytest.approx(2 * 3.0 * 2.0 * 1.5 / np.pi, rel=1e-15)
    np.testing.assert_allclose(th.poisson_crossings(1.0, np.array([1.0, 2.0]), 1.0), [2 / np.pi, 4 / np.pi])
    for bad in [(0.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, np.nan)]:
        with pytest.raises(ValueError):
            th.poisson_crossings(*bad)


# ----------------------------------------------------------------------------- monodisperse
@pytest.mark.parametrize("rho,L", [(0.01, 1.0), (1.0, 1.0), (5.0, 2.0), (20.0, 2.0)])
def test_L_over_lc_monodisperse_vs_pmf(rho, L):
    lam = 2 * rho * L * L / np.pi
    span, pairs = pmf_sums(lam)
    assert th.L_over_lc_monodisperse(rho, L) == pytest.approx(pairs / span, rel=1e-10)
    assert th.lc_monodisperse(rho, L) == pytest.approx(L * span / pairs, rel=1e-10)


def test_L_over_lc_limits():
    assert th.L_over_lc_monodisperse(1e-10, 1.0) == pytest.approx(3.0, rel=1e-8)  # two crosslinks: ℓc = L/3
    lam = 1e4
    rho = lam * np.pi / 2
    assert th.L_over_lc_monodisperse(rho, 1.0) == pytest.approx(lam + 1, rel=1e-6)
    with pytest.raises(ValueError):
        th.L_over_lc_monodisperse(-1.0, 1.0)
    with pytest.raises(ValueError):
        th.lc_monodisperse(1.0, 0.0)


# ----------------------------------------------------------------------------- polydisperse
@pytest.mark.parametrize("rho", [0.05, 3.0, 40.0])
def test_lc_polydisperse_delta_equals_A16(rho):
    d = Delta(1.3)
    assert th.lc_polydisperse(rho, d) == pytest.approx(th.lc_monodisperse(rho, 1.3), rel=1e-12)
    assert th.L_over_lc_polydisperse(rho, d) == pytest.approx(th.L_over_lc_monodisperse(rho, 1.3), rel=1e-12)


@pytest.mark.parametrize("rho", [0.02, 3.0, 10.0])
def test_lc_polydisperse_bidisperse_vs_explicit_sums(rho):
    d = TwoPoint(1.0, 5.0, 0.8)
    mL = d.mean()
    Lam = Nc = 0.0
    for L, w in [(d.L1, d.p1), (d.L2, 1 - d.p1)]:
        span, pairs = pmf_sums(2 * rho * L * mL / np.pi)
        Lam += w * L * span
        Nc += w * pairs
    assert th.Lambda_c_polydisperse(rho, d) == pytest.approx(Lam, rel=1e-10)
    assert th.n_c_polydisperse(rho, d) == pytest.approx(Nc, rel=1e-10)
    assert th.lc_polydisperse(rho, d) == pytest.approx(Lam / Nc, rel=1e-10)
    # printed A.13 and corrected A.14 (⟨λ⟩ − (1 − ⟨e^{−λ}⟩)), literally
    lam = lambda L: 2 * rho * L * mL / np.pi
    e_lam = d.expect(lambda L: np.exp(-lam(L)))
    mean_lam = d.expect(lam)
    A13 = mL + d.expect(lambda L: L * np.exp(-lam(L))) - 2 * mL / mean_lam * (1 - e_lam)
    A14 = mean_lam - (1 - e_lam)
    assert th.Lambda_c_polydisperse(rho, d) == pytest.approx(A13, rel=1e-8)
    assert th.n_c_polydisperse(rho, d) == pytest.approx(A14, rel=1e-8)
    assert mean_lam == pytest.approx(2 * rho * mL ** 2 / np.pi, rel=1e-14)  # text after A.15


def test_lc_polydisperse_exponential_vs_explicit_sums():
    d = TruncatedExponential(0.5, 1.5)
    rho = 2.0
    mL = d.mean()

    def sums(L):
        return pmf_sums(2 * rho * L * mL / np.pi)

    Lam, _ = integrate.quad(lambda L: d.pdf(L) * L * sums(L)[0], d.l0, np.inf, epsrel=1e-11, limit=200)
    Nc, _ = integrate.quad(lambda L: d.pdf(L) * sums(L)[1], d.l0, np.inf, epsrel=1e-11, limit=200)
    assert th.lc_polydisperse(rho, d) == pytest.approx(Lam / Nc, rel=1e-8)
    # (A.19) == (A.18)
    mu = 3.0
    assert th.g_affine_polydisperse(mu, rho, d) == pytest.approx(mu * rho * Lam / 8, rel=1e-8)
    assert th.g_affine_polydisperse(mu, rho, d) == pytest.approx(
        mu * rho * th.lc_polydisperse(rho, d) / 8 * Nc, rel=1e-8)


def test_polydisperse_low_density_limit():
    d = TwoPoint(1.0, 4.0, 0.5)
    m1 = d.mean()
    m2 = d.expect(lambda L: L ** 2)
    m3 = d.expect(lambda L: L ** 3)
    assert th.L_over_lc_polydisperse(1e-9, d) == pytest.approx(3 * m1 * m2 / m3, rel=1e-7)


def test_g_affine_delta_vs_monodisperse_rho():
    mu, rho, L = 2.5, 7.0, 1.2
    lam = 2 * rho * L * L / np.pi
    ref = mu * rho / 8 * L * (1 + np.exp(-lam) - 2 / lam * (1 - np.exp(-lam)))
    assert th.g_affine_monodisperse_rho(mu, rho, L) == pytest.approx(ref, rel=1e-13)
    assert th.g_affine_polydisperse(mu, rho, Delta(L)) == pytest.approx(ref, rel=1e-12)


def test_eq42_vs_A18_asymptotic():
    """(4.2) is the high-density form of (A.18): relative error ∝ (ℓc/L)²."""
    mu, L = 1.0, 2.0
    rel = {}
    for x in [5.0, 10.0, 30.0, 100.0]:
        rho = th.rho_for_L_over_lc(x, L=L)
        lc = th.lc_monodisperse(rho, L)
        rel[x] = th.g_affine_monodisperse(mu, L, lc) / th.g_affine_monodisperse_rho(mu, rho, L) - 1
    assert 0 < rel[30.0] < 0.01      # ≈ 0.5 % at L/ℓc = 30
    assert 0 < rel[100.0] < 1e-3     # ≈ 0.04 % at L/ℓc = 100
    assert 0.05 < rel[10.0] < 0.10   # ≈ 7 % at L/ℓc = 10
    assert rel[5.0] > 0.5            # not usable near the dilute limit
    assert 8 < rel[30.0] / rel[100.0] < 15  # ~ (100/30)^2 ≈ 11
    # explicit formula
    assert th.g_affine_monodisperse(2.0, 1.0, 0.1) == pytest.approx(np.pi * 2 / 16 * (10 + 0.2 - 3))


# ----------------------------------------------------------------------------- nonaffinity length
def test_nonaffinity_length():
    assert th.nonaffinity_length(0.1, 0.012) == pytest.approx(0.1 * (0.1 / 0.012) ** (1 / 3), rel=1e-14)
    assert th.nonaffinity_length(0.1, 0.012, z=0.4) == pytest.approx(0.1 * (0.1 / 0.012) ** 0.4, rel=1e-14)
    assert th.L_over_lambda(2.0, 0.1, 0.012) == pytest.approx(2.0 / (0.1 * (0.1 / 0.012) ** (1 / 3)))
    with pytest.raises(ValueError):
        th.nonaffinity_length(0.1, 0.0)


# ----------------------------------------------------------------------------- nematic
@pytest.mark.parametrize("S", [1e-6, 0.1, 0.5, 0.7, 0.95, 0.999])
def test_nematic_alpha_roundtrip(S):
    a = th.nematic_alpha(S)
    assert special.iv(1, a) / special.iv(0, a) == pytest.approx(S, rel=1e-11)


def test_nematic_alpha_edge_cases():
    assert th.nematic_alpha(0.0) == 0.0
    np.testing.assert_allclose(th.nematic_alpha(np.array([0.0, 0.5])), [0.0, th.nematic_alpha(0.5)])
    assert th.nematic_alpha(0.9999) == pytest.approx(1 / (2 * 1e-4), rel=1e-3)  # α ≈ 1/(2(1−S))
    for bad in [1.0, -0.1, 1.5, np.nan]:
        with pytest.raises(ValueError):
            th.nematic_alpha(bad)


@pytest.mark.parametrize("S,director", [(0.0, 0.0), (0.3, 0.0), (0.7, 0.4), (0.95, -1.0)])
def test_nematic_pdf_normalised_and_B10(S, director):
    f = lambda t: th.nematic_pdf(t, S, director)
    pts = [director + k * np.pi / 2 for k in range(-2, 3)]
    norm, _ = integrate.quad(f, director - np.pi, director + np.pi, points=pts, epsrel=1e-12, limit=200)
    s, _ = integrate.quad(lambda t: f(t) * np.cos(2 * (t - director)), director - np.pi, director + np.pi,
                          points=pts, epsrel=1e-12, limit=200)
    assert norm == pytest.approx(1.0, rel=1e-10)
    assert s == pytest.approx(S, rel=1e-9, abs=1e-12)
    if S == 0:
        assert th.nematic_pdf(0.7, 0.0) == pytest.approx(1 / (2 * np.pi))


@pytest.mark.parametrize("S", [0.0, 0.2, 0.6, 0.9, 0.99])
def test_nematic_crossings_closed_form_vs_quadrature(S):
    rho, L = 1.7, 2.0
    a = th.nematic_alpha(S)
    thetas = np.linspace(-np.pi, np.pi, 17)
    ref = np.array([nc_quad_ref(t, rho, L, a) for t in thetas])
    np.testing.assert_allclose(th.nematic_crossings(thetas, rho, L, S), ref, rtol=1e-9)
    np.testing.assert_allclose(th.nematic_crossings_closed_form(thetas, rho, L, S), ref, rtol=1e-9)


def test_printed_B13_is_wrong():
    """The printed (B.13) has e^{−α cos θ}, e^{α sin θ}; it disagrees with (B.4) (also as α → 0)."""
    rho, L, S = 1.0, 1.0, 0.6
    a = th.nematic_alpha(S)
    t = 0.8
    r = np.sqrt(2 * a)
    printed = rho * L ** 2 / (np.sqrt(2 * np.pi * a) * special.iv(0, a)) * (
        np.exp(-a * np.cos(t)) * special.erfi(r * np.cos(t)) + np.exp(a * np.sin(t)) * special.erf(r * np.sin(t)))
    corrected = rho * L ** 2 / (np.sqrt(2 * np.pi * a) * special.iv(0, a)) * (
        np.cos(t) * np.exp(-a) * special.erfi(r * np.cos(t)) + np.sin(t) * np.exp(a) * special.erf(r * np.sin(t)))
    ref = nc_quad_ref(t, rho, L, a)
    assert abs(printed / ref - 1) > 0.05
    assert corrected == pytest.approx(ref, rel=1e-10)
    assert th.nematic_crossings_closed_form(t, rho, L, S) == pytest.approx(ref, rel=1e-10)


def test_nematic_crossings_isotropic():
    rho, L = 2.0, 1.5
    np.testing.assert_allclose(th.nematic_crossings(np.array([0.0, 0.3, 2.0]), rho, L, 0.0),
                               2 * rho * L * L / np.pi, rtol=1e-12)
    assert th.nematic_crossings_closed_form(0.3, rho, L, 0.0) == pytest.approx(2 * rho * L * L / np.pi)


@pytest.mark.parametrize("rho", [0.1, 3.0, 30.0])
def test_lc_nematic_S0_is_isotropic(rho):
    assert th.lc_nematic(rho, 2.0, 0.0) == pytest.approx(th.lc_monodisperse(rho, 2.0), rel=1e-8)


def test_lc_nematic_vs_bruteforce():
    """(B.5) by nested quadrature with explicit Poisson-pmf sums."""
    rho, L, S = 2.0, 1.5, 0.6
    a = th.nematic_alpha(S)
    P = lambda x: np.exp(a * np.cos(2 * x)) / (2 * np.pi * special.iv(0, a))

    def both(t):
        return pmf_sums(nc_quad_ref(t, rho, L, a))

    Lam, _ = integrate.quad(lambda t: P(t) * both(t)[0], 0, 2 * np.pi, epsrel=1e-10, limit=200)
    Nc, _ = integrate.quad(lambda t: P(t) * both(t)[1], 0, 2 * np.pi, epsrel=1e-10, limit=200)
    assert th.lc_nematic(rho, L, S) == pytest.approx(L * Lam / Nc, rel=1e-8)
    assert th.L_over_lc_nematic(rho, L, S) == pytest.approx(Nc / Lam, rel=1e-8)


def test_g_affine_nematic_vs_bruteforce():
    """(B.8) at φ = 0 and φ = π/4 by direct quadrature with pmf sums."""
    mu, rho, L, S = 1.5, 2.0, 1.5, 0.7
    a = th.nematic_alpha(S)
    P = lambda x: np.exp(a * np.cos(2 * x)) / (2 * np.pi * special.iv(0, a))
    for phi in [0.0, np.pi / 4]:
        ref, _ = integrate.quad(
            lambda t: P(t) * (np.sin(t + phi) * np.cos(t + phi)) ** 2 * pmf_sums(nc_quad_ref(t, rho, L, a))[0],
            0, 2 * np.pi, epsrel=1e-10, limit=200)
        assert th.g_affine_nematic(mu, rho, L, S, phi) == pytest.approx(mu * rho * L * ref, rel=1e-8)


def test_affine_tensor_isotropic():
    mu, rho, L = 1.3, 4.0, 2.0
    C = th.affine_elastic_tensor(mu, rho, L, 0.0)
    assert C.shape == (2, 2, 2, 2)
    G = th.g_affine_monodisperse_rho(mu, rho, L)
    assert C[0, 0, 0, 0] == pytest.approx(C[1, 1, 1, 1], rel=1e-12)
    assert C[0, 0, 0, 0] == pytest.approx(3 * C[0, 0, 1, 1], rel=1e-12)
    assert C[0, 0, 0, 0] == pytest.approx(3 * C[0, 1, 0, 1], rel=1e-12)
    assert C[0, 1, 0, 1] == pytest.approx(G, rel=1e-12)
    assert abs(C[0, 0, 0, 1]) < 1e-12 * G and abs(C[1, 1, 1, 0]) < 1e-12 * G
    phis = np.linspace(-1.0, 2.0, 7)
    np.testing.assert_allclose(th.g_affine_nematic(mu, rho, L, 0.0, phis), G, rtol=1e-12)
    # isotropic tensor is invariant under a change of director
    np.testing.assert_allclose(th.affine_elastic_tensor(mu, rho, L, 0.0, director=0.7), C, rtol=1e-10, atol=1e-12 * G)


def _rot(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("S", [0.3, 0.7, 0.95])
def test_g_affine_nematic_equals_rotated_tensor(S):
    mu, rho, L = 1.0, 5.0, 2.0
    C0 = th.affine_elastic_tensor(mu, rho, L, S)  # director along x
    # full symmetry of C_ijkl
    for perm in [(1, 0, 2, 3), (0, 1, 3, 2), (2, 3, 0, 1), (0, 2, 1, 3)]:
        np.testing.assert_allclose(C0.transpose(perm), C0, rtol=1e-14)
    assert abs(C0[0, 0, 0, 1]) < 1e-10 * C0[0, 0, 0, 0]
    for phi in [0.0, 0.3, np.pi / 4, -np.pi / 4, 1.1]:
        R = _rot(phi)
        C_lab = np.einsum("ia,jb,kc,ld,abcd->ijkl", R, R, R, R, C0)
        np.testing.assert_allclose(th.affine_elastic_tensor(mu, rho, L, S, director=phi), C_lab,
                                   rtol=1e-9, atol=1e-10 * C0[0, 0, 0, 0])
        assert th.g_affine_nematic(mu, rho, L, S, phi) == pytest.approx(C_lab[0, 1, 0, 1], rel=1e-9)
    phis = np.linspace(-1.5, 1.5, 9)
    G = th.g_affine_nematic(mu, rho, L, S, phis)
    np.testing.assert_allclose(th.g_affine_nematic(mu, rho, L, S, phis + np.pi / 2), G, rtol=1e-12)
    np.testing.assert_allclose(th.g_affine_nematic(mu, rho, L, S, -phis), G, rtol=1e-12)
    # ordered networks: maximal shear modulus at φ = ±π/4 (Sec. 5.2)
    assert th.g_affine_nematic(mu, rho, L, S, np.pi / 4) > th.g_affine_nematic(mu, rho, L, S, 0.0)


def test_nematic_order_of_samples():
    rng = np.random.default_rng(12345)
    S, d = 0.7, 0.5
    a = th.nematic_alpha(S)
    n = 100_000
    psi = rng.vonmises(0.0, a, size=n)  # 2(θ − d) is von Mises(α) for (B.11)
    angles = d + 0.5 * psi + np.pi * rng.integers(0, 2, size=n)
    S_m, d_m = th.nematic_order(angles)
    assert S_m == pytest.approx(S, abs=0.01)
    assert d_m == pytest.approx(d, abs=0.01)
    S_iso, _ = th.nematic_order(rng.uniform(0, 2 * np.pi, size=n))
    assert S_iso < 0.01
    assert th.nematic_order([0.2, 0.2 + np.pi]) == pytest.approx((1.0, 0.2))
    with pytest.raises(ValueError):
        th.nematic_order([])


# ----------------------------------------------------------------------------- dangling ends
@pytest.mark.parametrize("rho,L,mL", [(0.5, 1.0, 1.0), (3.0, 2.0, 1.5), (0.01, 1.0, 1.0)])
def test_dangling_end_pdf_normalised(rho, L, mL):
    norm, _ = integrate.quad(lambda u: th.dangling_end_pdf(u, L, rho, mL), 0, L, epsrel=1e-12)
    assert norm == pytest.approx(1.0, rel=1e-10)
    mean, _ = integrate.quad(lambda u: u * th.dangling_end_pdf(u, L, rho, mL), 0, L, epsrel=1e-12)
    assert th.dangling_end_mean(L, rho, mL) == pytest.approx(mean, rel=1e-9)
    np.testing.assert_array_equal(th.dangling_end_pdf(np.array([-0.1, 1.01 * L]), L, rho, mL), 0.0)


def test_dangling_end_printed_normalisation_is_wrong():
    rho, L, mL = 3.0, 2.0, 1.5
    om = 2 * rho * L * mL / np.pi
    raw, _ = integrate.quad(lambda u: om ** 2 * u * np.exp(-om * u / L) / L ** 2, 0, L, epsrel=1e-12)
    assert raw == pytest.approx(1 - (1 + om) * np.exp(-om), rel=1e-10)
    assert abs(raw / (1 - np.exp(-om * (1 + om))) - 1) > 1e-3  # printed denominator


def test_dangling_end_mean_vs_monte_carlo():
    rng = np.random.default_rng(2012)
    rho, L, mL = 1.0, 2.0, 1.5
    om = 2 * rho * L * mL / np.pi  # ≈ 1.9: conditioning on n ≥ 2 matters
    m = 200_000
    n = np.empty(0, dtype=int)
    while n.size < m:  # n ~ Poisson(ω) conditioned on n ≥ 2
        draw = rng.poisson(om, size=2 * m)
        n = np.concatenate([n, draw[draw >= 2]])
    n = n[:m]
    nmax = n.max()
    pos = rng.uniform(0, L, size=(m, nmax))
    valid = np.arange(nmax)[None, :] < n[:, None]
    s1 = np.where(valid, pos, L).min(axis=1)
    s2 = L - np.where(valid, pos, 0.0).max(axis=1)
    L_end = s1 + s2
    mc = L_end.mean()
    assert th.dangling_end_mean(L, rho, mL) == pytest.approx(mc, rel=0.01)
    mean_pdf, _ = integrate.quad(lambda u: u * th.dangling_end_pdf(u, L, rho, mL), 0, L, epsrel=1e-12)
    assert mean_pdf == pytest.approx(mc, rel=0.01)
    # and E[2L/(n+1) | n ≥ 2] exactly
    k = np.arange(2, N_MAX)
    pk = stats.poisson.pmf(k, om)
    assert th.dangling_end_mean(L, rho, mL) == pytest.approx(np.sum(pk * 2 * L / (k + 1)) / pk.sum(), rel=1e-10)


# ----------------------------------------------------------------------------- density inversion
@pytest.mark.parametrize("target", [3.2, 10.0, 50.0, 500.0])
def test_rho_for_L_over_lc_mono_roundtrip(target):
    rho = th.rho_for_L_over_lc(target, L=2.0)
    assert th.L_over_lc_monodisperse(rho, 2.0) == pytest.approx(target, rel=1e-10)


def test_rho_for_L_over_lc_poly_and_nematic_roundtrip():
    d = TwoPoint(1.0, 5.0, 0.8)
    rho = th.rho_for_L_over_lc(20.0, dist=d)
    assert d.mean() / th.lc_polydisperse(rho, d) == pytest.approx(20.0, rel=1e-10)
    e = TruncatedExponential(0.5, 1.5)
    rho = th.rho_for_L_over_lc(15.0, dist=e)
    assert e.mean() / th.lc_polydisperse(rho, e) == pytest.approx(15.0, rel=1e-9)
    rho = th.rho_for_L_over_lc(25.0, L=2.0, S=0.7)
    assert 2.0 / th.lc_nematic(rho, 2.0, 0.7) == pytest.approx(25.0, rel=1e-9)
    # at fixed ρ, nematic order lowers L/ℓc (fewer crossings)
    assert th.rho_for_L_over_lc(25.0, L=2.0, S=0.7) > th.rho_for_L_over_lc(25.0, L=2.0)


def test_rho_for_L_over_lambda_roundtrip():
    lb, L = 0.012, 2.0
    for target in [1.0, 7.9, 30.0]:
        rho = th.rho_for_L_over_lambda(target, lb, L=L)
        assert th.L_over_lambda(L, th.lc_monodisperse(rho, L), lb) == pytest.approx(target, rel=1e-9)
    rho = th.rho_for_L_over_lambda(5.0, lb, z=0.4, L=L, S=0.5)
    assert th.L_over_lambda(L, th.lc_nematic(rho, L, 0.5), lb, z=0.4) == pytest.approx(5.0, rel=1e-9)
    d = TwoPoint(1.0, 5.0, 0.8)
    rho = th.rho_for_L_over_lambda(10.0, lb, dist=d)
    assert th.L_over_lambda(d.mean(), th.lc_polydisperse(rho, d), lb) == pytest.approx(10.0, rel=1e-9)


def test_rho_inversion_errors():
    with pytest.raises(ValueError, match="not reachable"):
        th.rho_for_L_over_lc(2.5, L=1.0)  # L/ℓc > 3 always
    with pytest.raises(ValueError, match="not reachable"):
        th.rho_for_L_over_lc(3.0, L=1.0, S=0.5)
    with pytest.raises(ValueError):
        th.rho_for_L_over_lc(10.0)  # neither L nor dist
    with pytest.raises(ValueError):
        th.rho_for_L_over_lc(10.0, L=1.0, dist=Delta(1.0))
    with pytest.raises(ValueError):
        th.rho_for_L_over_lc(10.0, dist=Delta(1.0), S=0.5)
    with pytest.raises(ValueError):
        th.rho_for_L_over_lc(10.0, L=1.0, S=1.0)
    with pytest.raises(ValueError):
        th.rho_for_L_over_lc(-1.0, L=1.0)
    with pytest.raises(ValueError):
        th.rho_for_L_over_lambda(5.0, 0.0, L=1.0)


# ----------------------------------------------------------------------------- buckling
def test_critical_buckling_strain():
    lb, ell = 0.012, 0.3
    gc = th.critical_buckling_strain(lb, ell)
    assert gc == pytest.approx(2 * np.pi ** 2 * (lb / ell) ** 2, rel=1e-15)
    # independent: axial force μ·γ/2 of a segment along −π/4 equals the Euler load π²κ/ℓ²
    mu = 100.0
    kappa = mu * lb ** 2
    assert mu * gc / 2 == pytest.approx(np.pi ** 2 * kappa / ell ** 2, rel=1e-12)
    with pytest.raises(ValueError):
        th.critical_buckling_strain(lb, 0.0)


def test_invalid_inputs():
    with pytest.raises(ValueError):
        th.lc_polydisperse(0.0, Delta(1.0))
    with pytest.raises(ValueError):
        th.lc_polydisperse(1.0, Delta(-1.0))
    with pytest.raises(ValueError):
        th.lc_polydisperse(1.0, object())
    with pytest.raises(ValueError):
        th.lc_nematic(1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        th.nematic_pdf(0.0, -0.2)
    with pytest.raises(ValueError):
        th.affine_elastic_tensor(1.0, 1.0, -1.0, 0.5)
    with pytest.raises(ValueError):
        th.g_affine_nematic(0.0, 1.0, 1.0, 0.5, 0.0)
    with pytest.raises(ValueError):
        th.dangling_end_pdf(0.1, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        th.g_affine_monodisperse(1.0, 1.0, 0.0)


def test_density_root_finder_agrees_with_brentq():
    """The bracketed root finder behind the density inversion (theory._illinois, kept off
    scipy.optimize for start-up) against scipy's brentq: the same roots to 1e-12 on the
    inversions users ask for and on functions that stall plain regula falsi."""
    from scipy import optimize

    cases = [(th.L_over_lc_monodisperse, (2.0,), t) for t in (3.0001, 3.2, 10.0, 50.0, 500.0, 5e3)]
    d = TwoPoint(1.0, 5.0, 0.8)
    cases += [(lambda r, d=d: d.mean() / th.lc_polydisperse(r, d), (), t) for t in (3.0, 20.0)]
    cases += [(lambda r: 2.0 / th.lc_nematic(r, 2.0, 0.7), (), 25.0)]
    for func, args, target in cases:
        def f(r):
            return float(func(r, *args)) - target
        lo, hi = 1e-9, 1.0
        while f(hi) <= 0:
            hi *= 4.0
        ref = optimize.brentq(f, lo, hi, xtol=1e-300, rtol=1e-14, maxiter=500)
        got = th._illinois(f, lo, hi, f(lo), f(hi), rtol=1e-13)
        assert got == pytest.approx(ref, rel=1e-12), (target, got, ref)
    calls = []
    for g, a, b in [(lambda x: x**9 - 1e-3, 0.0, 4.0),      # flat, then steep: one side sticks
                    (lambda x: np.expm1(40 * (x - 0.3)), -1.0, 1.0),
                    (lambda x: np.cbrt(x - 0.7), 0.0, 10.0)]:
        def counted(x, g=g):
            calls.append(x)
            return float(g(x))
        n0 = len(calls)
        ref = optimize.brentq(g, a, b, xtol=1e-300, rtol=1e-14)
        got = th._illinois(counted, a, b, float(g(a)), float(g(b)), rtol=1e-13)
        assert got == pytest.approx(ref, rel=1e-12)
        assert len(calls) - n0 < 100  # superlinear, not bisection-slow or stuck
    with pytest.raises(NumericalError):
        th._illinois(lambda x: x**3 - 0.3, 0.0, 1.0, -0.3, 0.7, rtol=1e-13, maxiter=3)
