"""Tests of semiflex.species: sampling, moments and validation of the distributions.

References: scipy.stats distributions (KS tests), scipy.integrate.quad of the explicit
densities, the nematic density (B.11) with α solved here from S = I1(α)/I0(α) (B.12)
by brentq, and composition counts derived by hand from ρ_l/ρ = x r / (x r + 1 − x).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, optimize, special, stats

from semiflex import (KBT, Bidisperse, InputError, Isotropic, Monodisperse, Nematic, Species,
                      TruncatedExponential, UserLengths)
from semiflex import theory as th
from semiflex.species import length_distribution_from_dict, orientation_from_dict

P_MIN = 1e-3


# ----------------------------------------------------------------------------- exponential
@pytest.mark.parametrize("mean,cutoff", [(2.0, 0.5), (1.0, 0.0), (3.0, 2.9)])
def test_truncated_exponential_sampling_ks(mean, cutoff):
    d = TruncatedExponential(mean, cutoff)
    x = d.sample(np.random.default_rng(1), 20000)
    assert x.min() >= cutoff
    ref = stats.expon(loc=cutoff, scale=mean - cutoff)
    assert stats.kstest(x, ref.cdf).pvalue > P_MIN
    # a wrong scale is detected (the test has power)
    assert stats.kstest(x, stats.expon(loc=cutoff, scale=1.1 * (mean - cutoff)).cdf).pvalue < P_MIN


def _quad_expect(pdf, f, lo, hi=np.inf):
    return integrate.quad(lambda L: f(L) * pdf(L), lo, hi, epsabs=1e-13, epsrel=1e-11, limit=200)[0]


FUNCS = [lambda L: L, lambda L: L ** 2, lambda L: L ** 3, lambda L: np.exp(-0.7 * L),
         lambda L: L * np.exp(-0.3 * L), lambda L: 1.0 / L]


@pytest.mark.parametrize("fi", range(len(FUNCS)))
def test_truncated_exponential_expect_vs_quad(fi):
    f = FUNCS[fi]
    mean, l0 = 2.0, 0.5
    d = TruncatedExponential(mean, l0)
    ell = mean - l0
    pdf = lambda L: np.exp(-(L - l0) / ell) / ell  # (3.11)
    assert d.expect(f) == pytest.approx(_quad_expect(pdf, f, l0), rel=1e-9)
    assert d.mean() == pytest.approx(_quad_expect(pdf, lambda L: L, l0), rel=1e-12)


def test_truncated_exponential_moments_closed_form():
    d = TruncatedExponential(2.0, 0.5)
    ell, l0 = 1.5, 0.5
    assert d.scale == pytest.approx(ell)
    assert d.expect(lambda L: L ** 2) == pytest.approx(l0 ** 2 + 2 * l0 * ell + 2 * ell ** 2, rel=1e-10)
    assert d.max_length == np.inf


# ----------------------------------------------------------------------------- bidisperse
def test_bidisperse_exact_number_composition():
    d = Bidisperse(1.0, 4.0, long_number_fraction=0.37)
    for n, seed in [(1000, 0), (999, 1), (7, 2), (1, 3)]:
        x = d.sample(np.random.default_rng(seed), n)
        assert set(np.unique(x)) <= {1.0, 4.0}
        assert int(np.sum(x == 4.0)) == int(np.floor(0.37 * n + 0.5))
    # the long ones are placed at random
    a = d.sample(np.random.default_rng(10), 500)
    b = d.sample(np.random.default_rng(11), 500)
    assert not np.array_equal(a, b) and np.sum(a == 4.0) == np.sum(b == 4.0)


@pytest.mark.parametrize("r,phi", [(5.0, 0.3), (2.0, 0.5), (10.0, 0.9), (3.0, 0.0), (3.0, 1.0)])
def test_bidisperse_length_fraction_composition(r, phi):
    d = Bidisperse(0.8, r, long_length_fraction=phi)
    # ρ_l/ρ = x r/(x r + 1 − x) solved for the number fraction x by hand: x = φ/(r(1−φ)+φ)
    x = phi / (r * (1 - phi) + phi)
    assert d.number_fraction == pytest.approx(x, rel=1e-12, abs=1e-15)
    assert d.length_fraction == pytest.approx(phi, rel=1e-12, abs=1e-15)
    n = 4000
    L = d.sample(np.random.default_rng(5), n)
    nl = int(np.sum(L == d.L_long))
    assert nl == int(np.floor(n * x + 0.5))
    measured = L[L == d.L_long].sum() / L.sum()
    # composition exact up to rounding the count to an integer (±½ filament)
    dphi = r / (n * (x * r + 1 - x))  # ∂φ/∂N_l ≈ r / Σ(L/L_s)
    assert abs(measured - phi) <= 0.5 * dphi + 1e-12
    assert d.L_long == pytest.approx(0.8 * r)


def test_bidisperse_mean_and_expect():
    d = Bidisperse(1.5, 3.0, long_number_fraction=0.25)
    assert d.mean() == pytest.approx(0.75 * 1.5 + 0.25 * 4.5)
    f = lambda L: np.exp(-L) * L ** 2
    assert d.expect(f) == pytest.approx(0.75 * f(1.5) + 0.25 * f(4.5), rel=1e-14)
    assert d.max_length == pytest.approx(4.5)
    assert Bidisperse(1.5, 3.0, long_number_fraction=0.0).max_length == pytest.approx(1.5)


def test_monodisperse():
    d = Monodisperse(2.5)
    np.testing.assert_array_equal(d.sample(np.random.default_rng(0), 5), 2.5)
    assert d.mean() == 2.5 and d.max_length == 2.5
    assert d.expect(lambda L: L ** 3) == pytest.approx(2.5 ** 3)


# ----------------------------------------------------------------------------- user
def test_user_scipy_distribution():
    g = stats.gamma(a=3.0, scale=0.7)
    d = UserLengths(g)
    x = d.sample(np.random.default_rng(4), 20000)
    assert stats.kstest(x, g.cdf).pvalue > P_MIN
    assert d.mean() == pytest.approx(2.1, rel=1e-12)
    f = lambda L: L * np.exp(-L)
    assert d.expect(f) == pytest.approx(_quad_expect(g.pdf, f, 0.0), rel=1e-7)


def test_user_callable_distribution_deterministic():
    gen = lambda rng, n: 1.0 + rng.random(n)
    d = UserLengths(gen, n_estimate=100_000)
    assert d.mean() == pytest.approx(1.5, abs=0.01)
    assert UserLengths(gen, n_estimate=100_000).mean() == d.mean()  # a fresh object: same fixed-seed sample
    assert d.expect(lambda L: L ** 2) == pytest.approx(7.0 / 3.0, abs=0.02)
    bad = UserLengths(lambda rng, n: -np.ones(n))
    with pytest.raises(InputError, match="positive"):
        bad.sample(np.random.default_rng(0), 3)


# ----------------------------------------------------------------------------- orientations
def alpha_of(S):
    if S == 0:
        return 0.0
    return optimize.brentq(lambda a: special.ive(1, a) / special.ive(0, a) - S, 1e-12, 1e4, xtol=1e-14)


def nematic_cdf(S):
    """CDF of φ = (θ − θ_n) mod π for P ∝ exp(α cos 2φ) on [0, π), tabulated."""
    a = alpha_of(S)
    u = np.linspace(0.0, np.pi, 40001)
    w = np.exp(a * (np.cos(2 * u) - 1))
    c = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(u))])
    c /= c[-1]
    return lambda x: np.interp(x, u, c)


@pytest.mark.parametrize("S,director", [(0.3, 0.0), (0.7, 1.2), (0.9, -2.0), (0.0, 0.5)])
def test_nematic_sampling(S, director):
    d = Nematic(S, director=director)
    assert d.alpha == pytest.approx(alpha_of(S), rel=1e-8, abs=1e-12)
    n = 40000
    th_ = d.sample(np.random.default_rng(7), n)
    assert np.all((th_ >= 0) & (th_ < 2 * np.pi))
    phi = np.mod(th_ - director, np.pi)
    assert stats.kstest(phi, nematic_cdf(S)).pvalue > P_MIN
    S_m, d_m = th.nematic_order(th_)
    assert abs(S_m - S) < 4 * np.sqrt(0.5 / n) + 1e-3
    if S > 0:
        dd = (d_m - director + np.pi / 2) % np.pi - np.pi / 2
        assert abs(dd) < 0.02
    # both senses of the director appear equally (filaments are polar lines in the plane)
    fwd = np.mean(np.cos(th_ - director) > 0)
    assert abs(fwd - 0.5) < 4 * np.sqrt(0.25 / n)


def test_nematic_sampling_detects_wrong_S():
    th_ = Nematic(0.7).sample(np.random.default_rng(3), 40000)
    assert stats.kstest(np.mod(th_, np.pi), nematic_cdf(0.65)).pvalue < P_MIN


def test_isotropic_sampling():
    x = Isotropic().sample(np.random.default_rng(2), 20000)
    assert stats.kstest(x, stats.uniform(0, 2 * np.pi).cdf).pvalue > P_MIN
    assert Isotropic().order_parameter == 0.0


# ----------------------------------------------------------------------------- species
def test_species_moduli():
    s = Species.from_bending_length("a", 2.0, 0.05, Monodisperse(1.0))
    assert s.kappa == pytest.approx(2.0 * 0.05 ** 2)
    assert s.l_b == pytest.approx(0.05)
    p = Species.from_persistence_length("b", 3.0, 17.0, Monodisperse(1.0))
    assert p.kappa == pytest.approx(17.0 * 4.1e-3)
    assert KBT == pytest.approx(4.1e-3)
    assert p.persistence_length == pytest.approx(17.0)


def test_persistence_length_at_the_species_own_temperature():
    """A species given L_p at another temperature reports that L_p back (it used to divide by
    room temperature's k_BT whatever the species was built with), keeps its k_BT through
    to_dict/from_dict, and a room-temperature species' dictionary is unchanged (no kBT key)."""
    hot = Species.from_persistence_length("hot", 3.0, 17.0, Monodisperse(1.0), kBT=8.2e-3)
    assert hot.kappa == pytest.approx(17.0 * 8.2e-3, rel=1e-15)
    assert hot.persistence_length == pytest.approx(17.0, rel=1e-15)
    assert hot.kBT == 8.2e-3 and Species.from_dict(hot.to_dict()) == hot
    room = Species.from_persistence_length("room", 3.0, 17.0, Monodisperse(1.0))
    assert "kBT" not in room.to_dict() and room.kBT == KBT
    given = Species.from_dict({"name": "t", "mu": 3.0, "Lp": 17.0, "kBT": 8.2e-3,
                               "lengths": {"kind": "mono", "L": 1.0}})
    assert given.kappa == pytest.approx(17.0 * 8.2e-3, rel=1e-15) and given.persistence_length == pytest.approx(17.0)
    with pytest.raises(InputError, match="kBT"):
        Species("bad", 1.0, 1e-3, Monodisperse(1.0), kBT=-1.0)


@pytest.mark.parametrize("sp", [
    Species("a", 1.0, 1e-4, Monodisperse(2.0)),
    Species("b", 5.0, 0.2, Bidisperse(1.0, 5.0, long_length_fraction=0.3), Nematic(0.4, 0.3)),
    Species("c", 5.0, 0.2, Bidisperse(1.0, 5.0, long_number_fraction=0.1)),
    Species("d", 1.0, 1e-3, TruncatedExponential(2.0, 0.5), Isotropic()),
])
def test_species_roundtrip(sp):
    assert Species.from_dict(sp.to_dict()) == sp


def test_species_from_dict_variants_and_errors():
    base = {"name": "x", "mu": 2.0, "lengths": {"kind": "mono", "L": 1.0}}
    assert Species.from_dict({**base, "l_b": 0.1}).kappa == pytest.approx(0.02)
    assert Species.from_dict({**base, "Lp": 10.0}).kappa == pytest.approx(0.041)
    with pytest.raises(InputError, match="kappa"):
        Species.from_dict({**base, "kappa": 1.0, "l_b": 0.1})
    with pytest.raises(InputError, match="colour"):
        Species.from_dict({**base, "kappa": 1.0, "colour": "red"})
    with pytest.raises(InputError, match="kind"):
        length_distribution_from_dict({"kind": "lognormal", "mean": 1})
    with pytest.raises(InputError, match="S"):
        orientation_from_dict({"kind": "nematic"})
    with pytest.raises(InputError, match="name"):
        Species("", 1.0, 1.0, Monodisperse(1.0))


@pytest.mark.parametrize("make,field", [
    (lambda: Monodisperse(float("nan")), "length"),
    (lambda: Monodisperse(float("inf")), "length"),
    (lambda: Bidisperse(1.0, 0.5, long_number_fraction=0.5), "ratio"),
    (lambda: Bidisperse(1.0, 2.0, long_number_fraction=-0.1), "long_number_fraction"),
    (lambda: TruncatedExponential(2.0, -0.1), "cutoff"),
    (lambda: Nematic(float("nan")), "S"),
    (lambda: Nematic("high"), "S"),
    (lambda: Species("a", "stiff", 1.0, Monodisperse(1.0)), "mu"),
])
def test_distribution_bad_input(make, field):
    with pytest.raises(InputError, match=field):
        make()
