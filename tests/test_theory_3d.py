"""3D rod-network theory (semiflex.theory, docs/theory_3d.md): the affine modulus μρ/15 against
the Born term of the energy model, exactly on a spherical 5-design; the crossing density
ω = (π/2)ρ L r_c against a Monte Carlo count of closest approaches; the ρ → 0 and high-density
limits of L/ℓ_c."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from semiflex import Box
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import HookeanStretch
from semiflex.theory import (ISOSTATIC_Z_3D, L_over_lc_monodisperse, L_over_lc_rods_3d, crossings_per_rod_3d,
                             g_affine_rods_3d)


def _icosahedral_axes():
    g = (1 + 5**0.5) / 2
    v = np.array([[0, 1, g], [0, 1, -g], [1, g, 0], [1, -g, 0], [g, 0, 1], [-g, 0, 1]], float)
    return v / np.linalg.norm(v, axis=1)[:, None]  # the 6 axes: a spherical 5-design


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_affine_modulus_is_mu_rho_over_15(seed):
    """Segments along the six icosahedral axes (any rotation) average every polynomial of degree
    ≤ 5 as the sphere does, so their Born shear modulus is exactly μρ/15."""
    Q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    n = _icosahedral_axes() @ Q.T
    ell, mu, W = 0.4, 3.0, 2.0
    m = n.shape[0]
    st = HookeanStretch(nodes=np.arange(2 * m).reshape(m, 2), weights=np.broadcast_to([[-1.0, 1.0]], (m, 1, 2)),
                        d0=(ell * n)[:, None, :], group=np.zeros(m, np.int64), mu=np.full(m, mu))
    net = SimpleNamespace(n_nodes=2 * m, filament_nodes=np.array([0]), box=Box.cube(W),
                          species=(SimpleNamespace(name="rod", mu=mu),))
    model = EnergyModel(net, [st], pinned=0)
    _, _, HFF = model.second_derivatives(model.zeros(), np.eye(3))
    G_born = HFF[1, 1] / model.area
    rho = m * ell / W**3
    assert G_born == pytest.approx(g_affine_rods_3d(mu, rho), rel=1e-12)


def _closest_approach(p, t, q, s):
    """For lines p + a t (a ∈ [0, L]) and q + b s: the line-line distance and the parameters of
    the closest points (arrays)."""
    w = p - q
    B = np.einsum("ij,ij->i", t, s)
    d_, e_ = np.einsum("ij,ij->i", t, w), np.einsum("ij,ij->i", s, w)
    den = 1.0 - B * B
    a = (B * e_ - d_) / den
    b = (e_ - B * d_) / den
    dist = np.linalg.norm(w + a[:, None] * t - b[:, None] * s, axis=1)
    return dist, a, b


def test_crossings_per_rod_match_a_monte_carlo_count():
    """Random isotropic rods in a periodic cube; a crossing is a pair whose axes come within r_c
    with the closest points inside both rods (the parallelepiped of relative positions whose
    volume 2 r_c L² sin ψ gives ω exactly). Three seeds, ~10⁴ crossings: within 3σ (≈ 3 %)."""
    W, L, r_c, omega = 10.0, 2.0, 0.2, 3.0
    N = int(round(omega * 2 * W**3 / (np.pi * L * L * r_c)))
    counts = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        p = rng.uniform(0, W, (N, 3))
        t = rng.normal(size=(N, 3))
        t /= np.linalg.norm(t, axis=1)[:, None]
        c = 0
        for i in range(N - 1):
            q = p[i + 1:]
            s = t[i + 1:]
            mid_i = p[i] + 0.5 * L * t[i]
            mid_j = q + 0.5 * L * s
            q = q - np.round((mid_j - mid_i) / W) * W  # the image of rod j nearest rod i
            dist, a, b = _closest_approach(np.broadcast_to(p[i], q.shape), np.broadcast_to(t[i], q.shape), q, s)
            c += int(np.count_nonzero((dist < r_c) & (a >= 0) & (a <= L) & (b >= 0) & (b <= L)))
        counts.append(c)
    rho = N * L / W**3
    measured = 2 * sum(counts) / (3 * N)
    expected = crossings_per_rod_3d(rho, L, r_c)
    assert expected == pytest.approx(omega, rel=1e-3)
    sigma = expected / np.sqrt(sum(counts))
    assert abs(measured - expected) < 3 * sigma, (measured, expected, sigma)


def test_L_over_lc_limits_and_the_2d_algebra():
    from semiflex.theory import _L_over_lc_with_ends, contacts_per_rod_3d

    L, r_c = 2.0, 0.01
    assert L_over_lc_rods_3d(1e-6, L, 1e-7) == pytest.approx(3.0, rel=1e-6)  # two crosslinks: ℓ_c = L/3
    # two contacts at low density, a = e/2 at each end, w along: E span / L = a² + a w + w²/6
    w, e = contacts_per_rod_3d(1e-6, L, r_c)
    a = e / 2
    assert L_over_lc_rods_3d(1e-6, L, r_c) == pytest.approx((w + e) ** 2 / 2 / (a * a + a * w + w * w / 6), rel=1e-5)
    # the closed form against a direct quadrature of the span
    from scipy.integrate import quad

    for w, a in ((0.004, 0.3), (3.0, 0.2), (25.0, 1.5)):
        span = quad(lambda y: (1 - np.exp(-a - w * y)) * (1 - np.exp(-a - w * (1 - y))), 0, 1, epsabs=1e-15)[0]
        om = w + 2 * a
        assert _L_over_lc_with_ends(w, 2 * a) == pytest.approx((om - 1 + np.exp(-om)) / span, rel=1e-10)
    w, e = contacts_per_rod_3d(1.0, L, r_c)
    assert w + e == pytest.approx(crossings_per_rod_3d(1.0, L, r_c) * (1 + 4 * r_c / L + 8 / 3 * (r_c / L) ** 2),
                                  rel=1e-14)
    om = 200.0
    rho = om / (0.5 * np.pi * L * r_c)
    w, e = contacts_per_rod_3d(rho, L, r_c)
    assert L_over_lc_rods_3d(rho, L, r_c) == pytest.approx(w + e + 1, rel=1e-2)
    # without end contacts: the same Poisson algebra as (A.16), ω in the role of λ = 2ρL²/π
    for om in (0.3, 7.0, 40.0):
        rho2 = np.pi * om / (2 * L * L)
        assert _L_over_lc_with_ends(om, 0.0) == pytest.approx(L_over_lc_monodisperse(rho2, L), rel=1e-13)
    # end contacts alone: all crosslinks at the two ends, ℓ_c = L / (n − 1)⁺ / P(both ends)
    a = 1.5
    assert _L_over_lc_with_ends(1e-9, 2 * a) == pytest.approx(
        (2 * a - 1 + np.exp(-2 * a)) / (1 - np.exp(-a)) ** 2, rel=1e-6)
    assert ISOSTATIC_Z_3D == 6
