"""The core is dimension-generic (issue 17): the same EnergyModel, linear response and Newton
code path that computes every planar result runs on a 3D face-centred-cubic spring lattice in a
periodic cube, whose elastic constants are known exactly. Nearest-neighbour springs of
stiffness k on an FCC lattice of cubic lattice constant a (each node has 12 neighbours at
a/√2, every node a centre of inversion, so the response is affine):

    C11 = 2k/a,   C12 = C44 = k/a          (moduli per volume, pN/μm²)

A disordered lattice (random spring constants) relaxes non-affinely: there linear response
and Newton equilibria at a small finite strain must agree, and the energy, gradient, Hessian
and mixed derivatives must match finite differences.
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from semiflex import Box
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, HookeanStretch
from semiflex.errors import InputError
from semiflex.solve.minimize import minimize_newton
from semiflex.solve.response import linear_response


def fcc(n_cells: int, a: float, k, rng=None):
    """(network-like object, stretch term) of an n³-cell FCC spring lattice in a periodic cube.
    ``k``: spring stiffness (pN/μm), a number or one per bond."""
    basis = np.array([[0, 0, 0], [0, 1, 1], [1, 0, 1], [1, 1, 0]])  # in units of a/2
    cells = 2 * np.array(list(itertools.product(range(n_cells), repeat=3)))
    keys = (cells[:, None, :] + basis[None]).reshape(-1, 3)  # integer positions, a/2 units
    index = {tuple(p): i for i, p in enumerate(keys)}
    half = [v for v in itertools.product((-1, 0, 1), repeat=3)
            if sum(map(abs, v)) == 2 and v > (0, 0, 0)]  # 6 of the 12 neighbour vectors
    nodes, d0 = [], []
    for i, p in enumerate(keys):
        for v in half:
            j = index[tuple((p + v) % (2 * n_cells))]
            nodes.append((i, j))
            d0.append(np.array(v) * a / 2)
    nodes, d0 = np.array(nodes), np.array(d0)[:, None, :]
    nb = len(nodes)
    kk = np.broadcast_to(np.asarray(k, float), (nb,))
    L0 = a / np.sqrt(2.0)
    term = HookeanStretch(nodes=nodes, weights=np.broadcast_to([[-1.0, 1.0]], (nb, 1, 2)), d0=d0,
                          group=np.zeros(nb, np.int64), mu=kk * L0)  # k = μ/ℓ0
    L = n_cells * a
    net = SimpleNamespace(n_nodes=len(keys), filament_nodes=np.array([0]),
                          box=Box.cube(L),
                          species=(SimpleNamespace(name="spring", mu=float(kk.max() * L0)),))
    return net, term


@pytest.mark.parametrize("n_cells", [2, 3])
def test_fcc_spring_lattice_has_the_exact_elastic_constants(n_cells):
    a, k = 0.5, 20.0
    net, term = fcc(n_cells, a, k)
    model = EnergyModel(net, [term], pinned=0)
    assert model.dim == 3 and model.n_free == 3 * (4 * n_cells**3 - 1) and model.area == (n_cells * a) ** 3
    lr = linear_response(model)
    C = lr.C
    assert C.shape == (3, 3, 3, 3)
    for (i, j, kk, l), want in (((0, 0, 0, 0), 2 * k / a), ((1, 1, 1, 1), 2 * k / a), ((2, 2, 2, 2), 2 * k / a),
                                ((0, 0, 1, 1), k / a), ((1, 1, 2, 2), k / a), ((0, 0, 2, 2), k / a),
                                ((0, 1, 0, 1), k / a), ((1, 2, 1, 2), k / a), ((0, 2, 0, 2), k / a)):
        assert C[i, j, kk, l] == pytest.approx(want, rel=1e-10), (i, j, kk, l)
    assert lr.G == pytest.approx(k / a, rel=1e-10)  # C_xyxy: simple shear along x
    np.testing.assert_allclose(C, lr.C_born, rtol=0, atol=1e-10 * k / a)  # affine: inversion symmetry


def test_disordered_3d_lattice_linear_response_agrees_with_newton():
    """Random spring constants: the nodes relax, G < G_born, and the energy modulus of Newton
    equilibria at ±γ agrees with the linear response (the same checks the planar networks have)."""
    rng = np.random.default_rng(7)
    net, term = fcc(2, 0.5, rng.uniform(5.0, 40.0, 6 * 32))
    model = EnergyModel(net, [term], pinned=0)
    lr = linear_response(model)
    assert lr.G < 0.99 * lr.G_born
    g = 1e-4
    E = []
    for s in (g, -g):
        F = np.eye(3)
        F[0, 1] = s
        r = minimize_newton(model, F, tol=1e-10)
        assert r.converged
        E.append(r.energy)
    G_newton = (E[0] + E[1]) / (model.area * g * g)
    assert G_newton == pytest.approx(lr.G, rel=1e-6)


def test_3d_energy_derivatives_match_finite_differences():
    rng = np.random.default_rng(3)
    net, term = fcc(2, 0.5, rng.uniform(5.0, 40.0, 6 * 32))
    model = EnergyModel(net, [term], pinned=0)
    x = rng.normal(scale=0.02, size=model.n_free)
    F = np.eye(3) + rng.normal(scale=0.03, size=(3, 3))
    E, g, gF = model.value_gradient_F(x, F)
    h = 1e-6
    for i in rng.choice(model.n_free, 12, replace=False):
        e = np.zeros(model.n_free)
        e[i] = h
        fd = (model.energy(x + e, F) - model.energy(x - e, F)) / (2 * h)
        assert fd == pytest.approx(g[i], rel=1e-6, abs=1e-8)
    for a in range(3):
        for b in range(3):
            dF = np.zeros((3, 3))
            dF[a, b] = h
            fd = (model.energy(x, F + dF) - model.energy(x, F - dF)) / (2 * h)
            assert fd == pytest.approx(gF[a, b], rel=1e-6, abs=1e-8)
    H, HuF, HFF = model.second_derivatives(x, F)
    for i in rng.choice(model.n_free, 8, replace=False):
        e = np.zeros(model.n_free)
        e[i] = h
        col = (model.value_and_gradient(x + e, F)[1] - model.value_and_gradient(x - e, F)[1]) / (2 * h)
        np.testing.assert_allclose(H[:, i].toarray().ravel(), col, rtol=1e-5, atol=1e-6)
    for j in range(9):
        dF = np.zeros(9)
        dF[j] = h
        dF = dF.reshape(3, 3)
        colu = (model.value_and_gradient(x, F + dF)[1] - model.value_and_gradient(x, F - dF)[1]) / (2 * h)
        np.testing.assert_allclose(HuF[:, j], colu, rtol=1e-5, atol=1e-6)
        colF = (model.value_gradient_F(x, F + dF)[2] - model.value_gradient_F(x, F - dF)[2]).ravel() / (2 * h)
        np.testing.assert_allclose(HFF[:, j], colF, rtol=1e-5, atol=1e-6)


def test_3d_model_refuses_a_planar_deformation_gradient():
    net, term = fcc(2, 0.5, 10.0)
    model = EnergyModel(net, [term], pinned=0)
    with pytest.raises(InputError, match="3×3"):
        model.energy(model.zeros(), np.eye(2))


def test_3d_stress_control_gives_gamma_equal_sigma_over_G():
    """Stress control is dimension-generic: a shear force f on the top face of the disordered
    FCC lattice gives γ = σ/G with σ = f L_y / V (force per face area) and G the linear
    response's C_xyxy, and the stress it reports is σ."""
    from semiflex.solve.stress import stress_equilibrium

    rng = np.random.default_rng(7)
    net, term = fcc(2, 0.5, rng.uniform(5.0, 40.0, 6 * 32))
    model = EnergyModel(net, [term], pinned=0)
    G = linear_response(model).G
    f = 1e-3  # pN
    eq = stress_equilibrium(model, f, tol=1e-10)
    assert eq.converged
    sigma = f * net.box.Ly / net.box.volume
    assert eq.stress == pytest.approx(sigma, rel=1e-6)
    assert eq.gamma == pytest.approx(sigma / G, rel=1e-4)  # linear regime: γ ~ 1e-5


def test_box_in_two_and_three_dimensions():
    b2, b3 = Box(2.0, 3.0), Box(2.0, 3.0, 4.0)
    assert (b2.dim, b3.dim) == (2, 3) and b2.measure == 6.0 and b3.measure == b3.volume == 24.0
    with pytest.raises(InputError, match="volume"):
        b3.area
    with pytest.raises(InputError, match="area"):
        b2.volume
    x = np.array([[-0.5, 3.5, 9.0], [1.0, 1.0, -1e-18]])
    w = b3.wrap(x)
    np.testing.assert_allclose(w + b3.image(x) * b3.lengths, x, atol=1e-15)
    assert np.all((w >= 0) & (w < b3.lengths))
    np.testing.assert_allclose(b3.minimum_image(np.array([1.9, -2.0, 3.0])), [-0.1, 1.0, -1.0])
    assert Box.from_dict(b3.to_dict()) == b3 and Box.from_dict(b2.to_dict()) == b2 and "Lz" not in b2.to_dict()
    with pytest.raises(InputError, match="Lz"):
        Box.from_dict({"Lx": 1, "Ly": 1, "Lw": 1})
    with pytest.raises(InputError, match="positive"):
        Box(1.0, 1.0, -1.0)
    with pytest.raises(InputError, match="box is 2D"):
        net, term = fcc(2, 0.5, 1.0)
        net.box = Box(1.0, 1.0)
        EnergyModel(net, [term], pinned=0)


def test_3d_overdamped_dynamics_time_domain_equals_frequency_domain():
    """The overdamped dynamics (drag, BDF2 integrator, oscillation) on the disordered FCC
    lattice: G*(ω) from the time domain agrees with the exact frequency-domain solution, and
    G′ runs from the static G (ω → 0) to the affine G_born (ω → ∞)."""
    from semiflex.dynamics import Drag, PermanentField, drag_matrix, frequency_response, oscillate, relaxation_modes

    rng = np.random.default_rng(7)
    net, term = fcc(2, 0.5, rng.uniform(5.0, 40.0, 6 * 32))
    model = EnergyModel(net, [term], pinned=0)
    lr = linear_response(model)
    D = drag_matrix(model, Drag(zeta_perp=1.0, zeta_par=0.5))
    assert D.shape == (model.n_free, model.n_free) and abs(D - D.T).max() == 0
    lam, _ = relaxation_modes(model, D, k=1)
    G = frequency_response(model, D, np.array([1e-6, 1e6]) * lam[0])
    assert G[0].real == pytest.approx(lr.G, rel=1e-6) and G[1].real == pytest.approx(lr.G_born, rel=1e-3)
    w = lam[0]
    o = oscillate(PermanentField(model), D, w, 1e-4, steps_per_cycle=64)
    exact = frequency_response(model, D, np.array([w]))[0]
    assert o.G_storage == pytest.approx(exact.real, rel=2e-3) and o.G_loss == pytest.approx(exact.imag, rel=2e-2)
    assert lr.G < o.G_storage < lr.G_born and o.G_loss > 0


def _sc_filament_lattice(n, a, mu=1.0, kappa=0.01):
    """Simple cubic lattice of straight periodic filaments along x, y and z (n³ nodes, spacing
    a), joined by freely rotating pins at every node: stretch along each filament and bending
    between its consecutive segments only."""
    idx = np.arange(n**3).reshape(n, n, n)
    seg, seg_d0, bend, bend_d0 = [], [], [], []
    for ax in range(3):
        e = np.zeros(3)
        e[ax] = a
        line = np.moveaxis(idx, ax, -1).reshape(-1, n)  # one row per filament, nodes in order
        for row in line:
            for i in range(n):
                seg.append((row[i], row[(i + 1) % n]))
                seg_d0.append(e)
                bend.append((row[i - 1], row[i], row[(i + 1) % n]))
                bend_d0.append((e, e))
    ns, nb = len(seg), len(bend)
    st = HookeanStretch(nodes=np.array(seg), weights=np.broadcast_to([[-1.0, 1.0]], (ns, 1, 2)),
                        d0=np.array(seg_d0)[:, None, :], group=np.zeros(ns, np.int64), mu=np.full(ns, mu))
    be = Bending(nodes=np.array(bend), weights=np.broadcast_to([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]], (nb, 2, 3)),
                 d0=np.array(bend_d0), group=np.zeros(nb, np.int64), kappa=np.full(nb, kappa))
    net = SimpleNamespace(n_nodes=n**3, filament_nodes=np.array([0]), box=Box.cube(n * a),
                          species=(SimpleNamespace(name="f", mu=mu),))
    return net, [st, be]


def test_simple_cubic_filament_lattice_has_no_shear_modulus():
    """Straight filaments along the axes joined by freely rotating pins: simple shear tilts the
    y-filaments rigidly (no bending, stretch only at O(γ⁴)), so G is exactly 0 — reported as 0,
    not as a round-off modulus — while C_xxxx = μ/a² (the x-filaments per volume) and there
    is no Poisson coupling."""
    a, mu = 0.5, 2.0
    net, terms = _sc_filament_lattice(3, a, mu=mu)
    lr = linear_response(EnergyModel(net, terms, pinned=0))
    assert lr.G == 0.0 and lr.G_born == 0.0
    C = lr.C
    for i in range(3):
        assert C[i, i, i, i] == pytest.approx(mu / a**2, rel=1e-10)
    assert abs(C[0, 0, 1, 1]) <= 1e-12 * mu / a**2


def test_3d_energy_is_invariant_under_rotations_and_translations():
    rng = np.random.default_rng(11)
    net, terms = _sc_filament_lattice(3, 0.5)
    model = EnergyModel(net, terms, pinned=0)
    x = rng.normal(scale=0.03, size=model.n_free)
    F = np.eye(3) + rng.normal(scale=0.05, size=(3, 3))
    E = model.energy(x, F)
    assert E > 0
    for _ in range(3):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Q *= np.sign(np.linalg.det(Q))
        u = model.displacements(x)
        assert model.energy(model.flatten(u @ Q.T), Q @ F) == pytest.approx(E, rel=1e-12)
    # a translation of every node (the pinned one included): re-pin by moving the others
    c = rng.normal(size=3)
    u = model.displacements(x)
    # positions F·X + u + c with node 0 at u = 0: c moves every node, i.e. all bond vectors unchanged
    assert model.energy(model.flatten(u + c - c), F) == pytest.approx(E, rel=1e-15)
    d_before = model.bond_vectors(terms[0], u, F)
    d_after = model.bond_vectors(terms[0], u + c, F)
    np.testing.assert_allclose(d_after, d_before, rtol=0, atol=1e-15)


def test_a_planar_network_in_3d_gives_the_2d_shear_modulus():
    """A 2D network lifted into a 3D box (z = 0, box height Lz): in-plane and out-of-plane
    motions decouple at the flat state, so the 3D linear response's C_xyxy times Lz equals the
    2D G (the out-of-plane zero modes are handled by the pseudo-inverse)."""
    from networks import lifted_planar_network

    Lz = 0.7
    net2, m2, lr2, net3, m3 = lifted_planar_network(Lz)
    # the 2D generator's straight filaments have turning angles of round-off size (~1e-14 rad),
    # which the 3D law takes as straight (θ0 = 0): at x = 0 the forces are ~1e-13 pN, which the
    # equilibrium test (relative to μ·max|F − I|, floored at F = I) counts as 1e-2; relaxed,
    # the energy is ~1e-29 pN·μm and the forces stall at round-off
    r = minimize_newton(m3, np.eye(3), tol=1e-12)
    assert r.energy < 1e-25 and r.residual < 1e-3
    lr3 = linear_response(m3, x=r.x, tol=1e-3)
    assert lr3.C[0, 1, 0, 1] * Lz == pytest.approx(lr2.G, rel=1e-8)
    assert lr3.G_born * Lz == pytest.approx(lr2.G_born, rel=1e-12)
