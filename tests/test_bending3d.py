"""The 3D bending law (issue 18 item 2 on the dimension-generic core): E = κ/(2ℓ̄)(θ − θ0)²,
θ = atan2(|d1 × d2|, d1 · d2). Gradient and Hessian against finite differences to 1e-7 in the
straight, nearly straight and bent cases; rotation invariance; a planar state gives the 2D
law's energy and in-plane gradient; a straight 3D chain in an EnergyModel."""
from __future__ import annotations

import numpy as np
import pytest

from semiflex.energy.terms import Bending
from semiflex.errors import NumericalError


def _term(d0, kappa=0.7):
    n = d0.shape[0]
    return Bending(nodes=np.tile([0, 1, 2], (n, 1)), weights=np.broadcast_to([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]], (n, 2, 3)),
                   d0=d0, group=np.zeros(n, np.int64), kappa=np.full(n, kappa))


def _random_unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None]


def _bent_pair(rng, n, theta, lengths=(0.3, 0.5)):
    """n pairs (d1, d2) with the angle theta between them, random orientation."""
    t = _random_unit(rng, n)
    p = np.cross(t, _random_unit(rng, n))
    p /= np.linalg.norm(p, axis=1)[:, None]
    d2dir = np.cos(theta)[:, None] * t + np.sin(theta)[:, None] * p
    return np.stack([lengths[0] * t, lengths[1] * d2dir], axis=1)


def _fd_check(term, d, h=1e-6, rtol=1e-7):
    e, g, K = term.law(d, 2)
    n = d.shape[0]
    gs = np.zeros_like(g)
    Ks = np.zeros_like(K)
    for v in range(2):
        for a in range(3):
            dp, dm = d.copy(), d.copy()
            dp[:, v, a] += h
            dm[:, v, a] -= h
            ep, gp, _ = term.law(dp, 1)
            em, gm, _ = term.law(dm, 1)
            gs[:, v, a] = (ep - em) / (2 * h)
            Ks[:, :, :, v, a] = (gp - gm) / (2 * h)
    scale_g = np.abs(g).reshape(n, -1).max(axis=1)[:, None, None] + 1e-300
    scale_K = np.abs(K).reshape(n, -1).max(axis=1)[:, None, None, None, None]
    assert np.all(np.abs(gs - g) <= rtol * np.maximum(scale_g, 1e-3 * term.stiffness.max())), np.abs(gs - g).max()
    assert np.all(np.abs(Ks - K) <= rtol * scale_K), np.abs(Ks - K).max()
    np.testing.assert_allclose(K, np.transpose(K, (0, 3, 4, 1, 2)), rtol=0, atol=1e-12 * scale_K.max())


@pytest.mark.parametrize("theta", [0.0, 1e-7, 1e-4, 0.03, 0.09, 0.11, 0.7, 2.5])
def test_straight_reference_derivatives_match_finite_differences(theta):
    rng = np.random.default_rng(1)
    d0 = _bent_pair(rng, 6, np.zeros(6))
    d0 = np.stack([d0[:, 0], d0[:, 0] * (0.5 / 0.3)], axis=1)  # exactly parallel reference
    term = _term(d0)
    assert np.all(term.theta0 == 0.0)
    d = _bent_pair(np.random.default_rng(2), 6, np.full(6, theta))
    e, g, K = term.law(d, 2)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(K))
    np.testing.assert_allclose(e, 0.5 * term.stiffness * theta**2, rtol=1e-9, atol=1e-30)
    _fd_check(term, d)


def test_exactly_straight_state_has_the_isotropic_bending_hessian():
    """At θ = 0 the Hessian of (k/2)θ² is k times that of θ²/2, isotropic about the axis: for
    d1 = a t, d2 = b t the transverse stiffness of d2 is k/b² (θ ≈ |d2⊥|/b)."""
    t = np.array([[0.0, 0.0, 1.0]])
    a, b = 0.3, 0.5
    term = _term(np.stack([a * t, b * t], axis=1))
    e, g, K = term.law(np.stack([a * t, b * t], axis=1), 2)
    kb = term.stiffness[0]
    assert e[0] == 0.0 and np.all(g == 0.0)
    np.testing.assert_allclose(K[0, 1, :, 1, :], kb / b**2 * np.diag([1.0, 1.0, 0.0]), atol=1e-12 * kb / b**2)
    np.testing.assert_allclose(K[0, 0, :, 0, :], kb / a**2 * np.diag([1.0, 1.0, 0.0]), atol=1e-12 * kb / a**2)


def test_bent_reference_and_its_kink():
    rng = np.random.default_rng(4)
    d0 = _bent_pair(rng, 5, np.full(5, 0.6))
    term = _term(d0)
    np.testing.assert_allclose(term.theta0, 0.6, rtol=1e-12)
    d = _bent_pair(np.random.default_rng(5), 5, np.array([0.2, 0.5, 0.6, 1.0, 2.0]))
    _fd_check(term, d)
    e, _, _ = term.law(d0, 2)
    np.testing.assert_allclose(e, 0.0, atol=1e-25)
    straight = np.stack([d0[:, 0], 2 * d0[:, 0]], axis=1)
    with pytest.raises(NumericalError, match="kink"):
        term.law(straight, 1)
    assert np.all(np.isfinite(term.law(straight, 0)[0]))  # the energy itself is defined


def test_rotation_invariance_and_the_planar_limit():
    rng = np.random.default_rng(6)
    d0 = _bent_pair(rng, 8, np.zeros(8))
    d0 = np.stack([d0[:, 0], d0[:, 0]], axis=1)
    term = _term(d0)
    d = _bent_pair(np.random.default_rng(7), 8, rng.uniform(0, 2, 8))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))  # a proper rotation
    e, g, _ = term.law(d, 1)
    eq, gq, _ = term.law(d @ Q.T, 1)
    np.testing.assert_allclose(eq, e, rtol=1e-12)
    np.testing.assert_allclose(gq, g @ Q.T, rtol=1e-10, atol=1e-14)
    # a planar state: the 3D law equals the 2D law (|θ|) and its gradient lies in the plane
    ang = rng.uniform(-1.5, 1.5, 8)
    p2 = np.stack([np.stack([np.full(8, 0.4), np.zeros(8)], 1), 0.6 * np.stack([np.cos(ang), np.sin(ang)], 1)], 1)
    ref2 = np.stack([p2[:, 0], p2[:, 0] * 1.5], axis=1)
    t2 = Bending(nodes=np.tile([0, 1, 2], (8, 1)), weights=term.weights, d0=ref2, group=term.group, kappa=term.kappa)
    t3 = _term(np.concatenate([ref2, np.zeros((8, 2, 1))], axis=2))
    e2, g2, _ = t2.law(p2, 1)
    e3, g3, _ = t3.law(np.concatenate([p2, np.zeros((8, 2, 1))], axis=2), 1)
    np.testing.assert_allclose(e3, e2, rtol=1e-12)
    np.testing.assert_allclose(g3[:, :, :2], g2, rtol=1e-9, atol=1e-12)
    assert np.all(g3[:, :, 2] == 0.0)


def test_3d_chain_in_the_energy_model_hessian_matches_finite_differences():
    """A straight 3D filament (stretch + bending) in an EnergyModel: the assembled gradient and
    Hessian against finite differences of the energy, at a bent, sheared state."""
    from types import SimpleNamespace

    from semiflex import Box
    from semiflex.energy.model import EnergyModel
    from semiflex.energy.terms import HookeanStretch

    n, L = 12, 1.2
    t = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    h = L / n
    seg = np.stack([np.arange(n), np.arange(1, n + 1)], axis=1)
    st = HookeanStretch(nodes=seg, weights=np.broadcast_to([[-1.0, 1.0]], (n, 1, 2)),
                        d0=np.broadcast_to(h * t, (n, 1, 3)), group=np.zeros(n, int), mu=np.full(n, 1.0))
    bn = np.stack([np.arange(n - 1), np.arange(1, n), np.arange(2, n + 1)], axis=1)
    be = Bending(nodes=bn, weights=np.broadcast_to([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]], (n - 1, 2, 3)),
                 d0=np.broadcast_to(h * t, (n - 1, 2, 3)), group=np.zeros(n - 1, int), kappa=np.full(n - 1, 0.01))
    net = SimpleNamespace(n_nodes=n + 1, filament_nodes=np.array([0]), box=Box.cube(4 * L),
                          species=(SimpleNamespace(name="f", mu=1.0),))
    model = EnergyModel(net, [st, be], pinned=0)
    rng = np.random.default_rng(8)
    x = rng.normal(scale=0.01, size=model.n_free)
    F = np.eye(3)
    F[0, 1] = 0.02
    E, g = model.value_and_gradient(x, F)
    H = model.hessian(x, F).toarray()
    eps = 1e-6
    for i in rng.choice(model.n_free, 10, replace=False):
        e = np.zeros(model.n_free)
        e[i] = eps
        gp = model.value_and_gradient(x + e, F)[1]
        gm = model.value_and_gradient(x - e, F)[1]
        np.testing.assert_allclose((gp - gm) / (2 * eps), H[:, i], rtol=1e-6, atol=1e-7 * np.abs(H).max())
        fd = (model.energy(x + e, F) - model.energy(x - e, F)) / (2 * eps)
        assert fd == pytest.approx(g[i], rel=1e-6, abs=1e-9)
    assert model.partition(x, F)["bend"]
