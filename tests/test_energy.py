"""Tests of the energy model (semiflex.energy): derivatives, closed forms and invariances.

Independent references used here:

* central finite differences with one Richardson step (error O(h⁴)) of the energy, the
  gradient and ∂E/∂F, on random two-species networks (pin and spring crosslinks) with
  elements across the periodic boundary, a general (non-symmetric) cell deformation F and
  random non-affine displacements; the energy differences are summed element by element
  so that roundoff does not swamp the O(h) differences;
* closed forms for one element: a Hookean segment μ/(2ℓ0)(ℓ−ℓ0)², a bend κ/(2ℓ̄)θ² with θ
  measured from the node positions (including θ = 0, where the Hessian is the beam stencil
  (κ/ℓ³)[1, −2, 1]⊗[1, −2, 1], and θ across ±π), a zero-rest-length crosslink spring
  k/2|r|² between interpolated attachment points;
* symmetries: translation and rotation invariance, E = 0 at the stress-free reference,
  exact scaling of each species' energy with its own μ and κ.
"""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, CrosslinkSpring, HookeanStretch

RTOL = 1e-6
F_GEN = np.array([[1.03, 0.07], [-0.02, 0.98]])  # general: shear, stretch and rotation parts


def species_pair(mu_b=4.0, kappa_b=2.0e-3):
    return (Species("a", 1.0, 1.44e-4, Monodisperse(2.0)),
            Species("b", mu_b, kappa_b, Monodisperse(1.5)))


def build(mode, species=None, seed=3):
    species = species_pair() if species is None else species
    # pins: two elements per span (max_segment_lb = 0), the size these derivative checks were
    # made for (500 < DOF < 5000); the energy terms do not depend on the mesh rule
    kw = (dict(crosslinks=CrosslinkSpec(min_spacing=0.05), max_segment_lb=0, interior_nodes=1) if mode == "pin" else
          dict(crosslinks=CrosslinkSpec(mode="spring", k=100.0), max_segment=0.2))
    net, _ = build_network(NetworkSpec(Box.square(4.0), species, (Density(count=30), Density(count=30)),
                                       seed=seed, **kw))
    return net


class Case:
    """A network, its model and a random state (x, F) away from equilibrium."""

    def __init__(self, mode):
        self.mode = mode
        self.net = build(mode)
        self.model = EnergyModel(self.net)
        _, d0, _ = self.net.segments
        self.lmin = float(np.hypot(d0[:, 0], d0[:, 1]).min())
        rng = np.random.default_rng(11)
        self.x = 0.1 * self.lmin * rng.standard_normal(self.model.n_free)
        self.F = F_GEN.copy()
        self.h = 1e-4 * self.lmin
        self.rng = rng


_CASES: dict = {}


def get_case(mode):
    if mode not in _CASES:
        _CASES[mode] = Case(mode)
    return _CASES[mode]


@pytest.fixture(params=["pin", "spring"])
def case(request):
    return get_case(request.param)


TERM_CASES = [("pin", "total"), ("pin", "stretch"), ("pin", "bend"),
              ("spring", "total"), ("spring", "stretch"), ("spring", "bend"), ("spring", "crosslink")]


def term_model(case, name):
    if name == "total":
        return case.model
    (t,) = [t for t in case.model.terms if t.name == name]
    return EnergyModel(case.net, terms=[t], pinned=case.model.pinned)


# ------------------------------------------------------------------ finite differences
def richardson(D, h):
    return (4.0 * D(h / 2) - D(h)) / 3.0


def fd_energy_dir(model, x, F, v, h, dF=None):
    """d/dt E(x + t v, F + t dF) at t = 0, element-wise differences summed."""
    dF = np.zeros((2, 2)) if dF is None else dF

    def D(s):
        p = model.term_energies(x + s * v, F + s * dF)
        q = model.term_energies(x - s * v, F - s * dF)
        return sum(float((p[k] - q[k]).sum()) for k in p) / (2 * s)

    return richardson(D, h)


def fd_vec_dir(fun, x, F, v, h, dF=None):
    dF = np.zeros((2, 2)) if dF is None else dF
    return richardson(lambda s: (fun(x + s * v, F + s * dF) - fun(x - s * v, F - s * dF)) / (2 * s), h)


def grad(model):
    return lambda x, F: model.value_and_gradient(x, F)[1]


def unit(n, j):
    e = np.zeros(n)
    e[j] = 1.0
    return e


def EF(a, b):
    e = np.zeros((2, 2))
    e[a, b] = 1.0
    return e


def boundary_dofs(case, k=3):
    """Free DOFs of nodes of segments that cross the periodic boundary."""
    sn, d0, _ = case.net.segments
    X = case.net.positions
    cross = np.abs(np.hypot(*(X[sn[:, 1]] - X[sn[:, 0]]).T) - np.hypot(*d0.T)) > 1e-6
    nodes = np.unique(sn[cross].ravel())
    dofs = case.model.dof_map[(2 * nodes[:, None] + np.arange(2)).ravel()]
    dofs = dofs[dofs >= 0]
    return case.rng.choice(dofs, size=min(k, dofs.size), replace=False)


# ------------------------------------------------------------------ the test networks
def test_networks_exercise_every_feature(case):
    net = case.net
    sn, d0, sfil = net.segments
    X = net.positions
    # some segment joins nodes on opposite sides of the box: |X_j − X_i| ≠ |d0|
    chord = np.hypot(*(X[sn[:, 1]] - X[sn[:, 0]]).T)
    assert np.any(np.abs(chord - np.hypot(*d0.T)) > 0.5), "no element crosses the periodic boundary"
    assert set(net.filament_species[sfil]) == {0, 1}
    names = {t.name for t in case.model.terms}
    assert {"stretch", "bend"} <= names
    if case.mode == "spring":
        assert "crosslink" in names and net.n_crosslinks > 10
        (xl,) = [t for t in case.model.terms if t.name == "crosslink"]
        assert xl.n_elements == net.n_crosslinks and np.all(xl.active)
        # attachments strictly inside segments are present (interpolation matters)
        assert np.any((net.xl_frac > 0.05) & (net.xl_frac < 0.95))
    assert 500 < case.model.n_free < 5000


# ------------------------------------------------------------------ gradient
@pytest.mark.parametrize("mode,which", TERM_CASES)
def test_gradient_directional_fd(mode, which):
    case = get_case(mode)
    m = term_model(case, which)
    E, g = m.value_and_gradient(case.x, case.F)
    assert E == pytest.approx(m.energy(case.x, case.F), rel=1e-13)
    for _ in range(3):
        v = case.rng.standard_normal(m.n_free)
        fd = fd_energy_dir(m, case.x, case.F, v, case.h)
        assert abs(g @ v - fd) <= RTOL * abs(fd), (which, g @ v, fd)


def test_gradient_columns_fd(case):
    m = case.model
    _, g = m.value_and_gradient(case.x, case.F)
    dofs = np.concatenate([[int(np.argmax(np.abs(g)))], boundary_dofs(case),
                           case.rng.choice(m.n_free, 2, replace=False)])
    for j in dofs:
        fd = fd_energy_dir(m, case.x, case.F, unit(m.n_free, j), case.h)
        assert abs(g[j] - fd) <= RTOL * max(abs(fd), 1e-3 * np.abs(g).max()), (j, g[j], fd)


def test_gradient_F_fd(case):
    m = case.model
    gF = m.gradient_F(case.x, case.F)
    assert gF.shape == (2, 2)
    zero = np.zeros(m.n_free)
    for a in range(2):
        for b in range(2):
            fd = fd_energy_dir(m, case.x, case.F, zero, 1e-4, dF=EF(a, b))
            assert abs(gF[a, b] - fd) <= RTOL * np.abs(gF).max(), (a, b, gF[a, b], fd)


# ------------------------------------------------------------------ Hessian
@pytest.mark.parametrize("mode,which", TERM_CASES)
def test_hessian_directional_fd(mode, which):
    case = get_case(mode)
    m = term_model(case, which)
    H = m.hessian(case.x, case.F)
    assert H.shape == (m.n_free, m.n_free)
    for _ in range(3):
        v = case.rng.standard_normal(m.n_free)
        Hv = H @ v
        fd = fd_vec_dir(grad(m), case.x, case.F, v, case.h)
        assert np.abs(Hv - fd).max() <= RTOL * np.abs(fd).max(), which


def test_hessian_columns_fd(case):
    m = case.model
    H = m.hessian(case.x, case.F).tocsc()
    dofs = np.concatenate([boundary_dofs(case), case.rng.choice(m.n_free, 2, replace=False)])
    for j in dofs:
        col = H[:, j].toarray().ravel()
        fd = fd_vec_dir(grad(m), case.x, case.F, unit(m.n_free, j), case.h)
        assert np.abs(col - fd).max() <= RTOL * np.abs(fd).max(), j
        # the pattern holds every nonzero of the true column
        assert np.all(np.abs(fd[col == 0]) <= 1e-9 * np.abs(fd).max())


def test_hessian_symmetric(case):
    H = case.model.hessian(case.x, case.F)
    asym = abs(H - H.T).max()
    assert asym <= 1e-12 * abs(H).max()


@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_hessian_equals_dense_scatter_for_any_pinned_node(case, where):
    """The block-pattern assembly against a dense np.add.at scatter of every element's
    Wᵀ K W into the full 2N×2N matrix, with the pinned node's rows and columns deleted —
    for pinned nodes at the start, middle and end of the numbering (the DOF renumbering
    around the pinned node is where a pattern bug would show). Same state: x = u − u_pinned."""
    net = case.net
    N = net.n_nodes
    u = case.model.displacements(case.x)
    p = {"first": 0, "middle": N // 2, "last": N - 1}[where]
    m = EnergyModel(net, pinned=p)
    x = m.flatten(u - u[p])
    full = np.zeros((2 * N, 2 * N))
    for t in m.terms:
        _, _, K = t.law(m.bond_vectors(t, u - u[p], case.F), order=2)
        blk = np.einsum("evm,evawb,ewn->emanb", t.weights, K, t.weights)  # (e, m, a, n, b)
        dof = 2 * t.nodes[:, :, None] + np.arange(2)  # (e, m, a)
        r = np.broadcast_to(dof[:, :, :, None, None], blk.shape)
        c = np.broadcast_to(dof[:, None, None, :, :], blk.shape)
        np.add.at(full, (r.ravel(), c.ravel()), blk.ravel())
    keep = np.ones(2 * N, bool)
    keep[2 * p: 2 * p + 2] = False
    ref = full[np.ix_(keep, keep)]
    H = m.hessian(x, case.F)
    assert H.has_canonical_format
    np.testing.assert_allclose(H.toarray(), ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_mixed_uF_fd(case):
    m = case.model
    HuF, HFF = m.mixed(case.x, case.F)
    assert HuF.shape == (m.n_free, 4) and HFF.shape == (4, 4)
    zero = np.zeros(m.n_free)
    for a in range(2):
        for b in range(2):
            fd = fd_vec_dir(grad(m), case.x, case.F, zero, 1e-4, dF=EF(a, b))
            col = HuF[:, 2 * a + b]  # row-major flattening of F
            assert np.abs(col - fd).max() <= RTOL * np.abs(fd).max(), (a, b)


def test_mixed_FF_fd(case):
    m = case.model
    _, HFF = m.mixed(case.x, case.F)
    zero = np.zeros(m.n_free)
    for a in range(2):
        for b in range(2):
            fd = fd_vec_dir(m.gradient_F, case.x, case.F, zero, 1e-4, dF=EF(a, b)).reshape(4)
            assert np.abs(HFF[:, 2 * a + b] - fd).max() <= RTOL * np.abs(HFF).max(), (a, b)
    np.testing.assert_allclose(HFF, HFF.T, rtol=0, atol=1e-12 * np.abs(HFF).max())


# ------------------------------------------------------------------ single elements
class Stub:
    """Minimal stand-in for a Network: an EnergyModel over hand-made terms only needs
    the node count, a pinned node, the box and the species."""

    def __init__(self, n_nodes, species=None):
        self.n_nodes = n_nodes
        self.filament_nodes = np.array([n_nodes - 1])
        self.box = Box.square(10.0)
        self.species = species_pair()[:1] if species is None else species


def stub_model(term, n_nodes):
    """Model over one element; the last node is an extra, unconnected node that is pinned
    so every node of the element is free (DOFs 0 … 2·n_nodes−3 are nodes 0 … n−2)."""
    return EnergyModel(Stub(n_nodes), terms=[term], pinned=n_nodes - 1)


def x_of(u):
    """Free DOF vector for node displacements u (m, 2) of the element nodes."""
    return np.asarray(u, float).ravel()


def test_single_segment_closed_form():
    mu, d0 = 2.0, np.array([0.3, 0.4])  # ℓ0 = 0.5
    t = HookeanStretch(nodes=[[0, 1]], weights=[[[-1.0, 1.0]]], d0=[[d0]], group=[0], mu=[mu])
    m = stub_model(t, 3)
    rng = np.random.default_rng(5)
    for _ in range(5):
        u = 0.1 * rng.standard_normal((2, 2))
        F = np.eye(2) + 0.1 * rng.standard_normal((2, 2))
        d = F @ d0 + u[1] - u[0]
        ell = np.linalg.norm(d)
        E, g = m.value_and_gradient(x_of(u), F)
        assert E == pytest.approx(mu / (2 * 0.5) * (ell - 0.5) ** 2, rel=1e-12)
        f = mu / 0.5 * (ell - 0.5) * d / ell  # tension along the bond
        np.testing.assert_allclose(g, np.concatenate([-f, f]), rtol=1e-12, atol=1e-15)
        gF = m.gradient_F(x_of(u), F)
        np.testing.assert_allclose(gF, np.outer(f, d0), rtol=1e-12, atol=1e-15)
    # a pure rotation of the segment costs nothing, a pure stretch by 10 % costs μℓ0/2·0.01
    R = np.array([[np.cos(1.0), -np.sin(1.0)], [np.sin(1.0), np.cos(1.0)]])
    assert m.energy(np.zeros(4), R) == pytest.approx(0.0, abs=1e-30)
    assert m.energy(np.zeros(4), 1.1 * R) == pytest.approx(mu * 0.5 / 2 * 0.01, rel=1e-12)


def chain(points):
    """Bending term of the 3-node chain with reference node positions ``points``."""
    p = np.asarray(points, float)
    d0 = np.array([[p[1] - p[0], p[2] - p[1]]])
    return Bending(nodes=[[0, 1, 2]], weights=[[[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]]], d0=d0,
                   group=[0], kappa=[KAPPA])


KAPPA = 0.3


def polar(r, a):
    return r * np.array([np.cos(a), np.sin(a)])


def bent_points(l1, l2, theta, start=(0.2, -0.1), alpha=0.3):
    """Three points: first segment of length l1 at angle alpha, then turn by theta."""
    p0 = np.array(start)
    p1 = p0 + polar(l1, alpha)
    return np.array([p0, p1, p1 + polar(l2, alpha + theta)])


@pytest.mark.parametrize("theta0", [0.0, 0.4, -2.5])
@pytest.mark.parametrize("theta", [0.0, 0.7, -1.2, 2.9])
def test_single_bend_known_angle(theta0, theta):
    l1, l2 = 0.3, 0.5
    ref = bent_points(l1, l2, theta0)
    m = stub_model(chain(ref), 4)
    # deformed: different segment lengths, rotated, translated; turning angle theta
    cur = bent_points(0.35, 0.42, theta, start=(1.0, 0.5), alpha=-0.8)
    x = x_of(cur - ref)
    dth = np.angle(np.exp(1j * (theta - theta0)))  # in (−π, π]
    assert m.energy(x, np.eye(2)) == pytest.approx(KAPPA / (2 * 0.4) * dth**2, rel=1e-12, abs=1e-30)
    # the same configuration reached by a cell rotation + stretch instead of node motion
    F = 1.2 * np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    x2 = x_of(cur - ref @ F.T)
    assert m.energy(x2, F) == pytest.approx(m.energy(x, np.eye(2)), rel=1e-12, abs=1e-30)


@pytest.mark.parametrize("theta", [np.pi - 1e-3, -(np.pi - 1e-3)])
def test_bend_near_reversal(theta):
    """θ close to ±π (a hairpin) gives κ/(2ℓ̄)θ², the same for both senses."""
    ref = bent_points(0.3, 0.3, 0.0)
    m = stub_model(chain(ref), 4)
    x = x_of(bent_points(0.3, 0.3, theta) - ref)
    assert m.energy(x, np.eye(2)) == pytest.approx(KAPPA / (2 * 0.3) * (np.pi - 1e-3) ** 2, rel=1e-12)
    E, g = m.value_and_gradient(x, np.eye(2))
    for v in np.random.default_rng(2).standard_normal((3, 6)):
        fd = fd_energy_dir(m, x, np.eye(2), v, 1e-5)
        assert g @ v == pytest.approx(fd, rel=RTOL)


def test_bend_across_branch_cut():
    """Reference angle θ0 = 3.0 and current angles on both sides of ±π: the energy uses
    the wrapped difference and stays smooth where atan2 jumps by 2π."""
    ref = bent_points(0.3, 0.4, 3.0)
    m = stub_model(chain(ref), 4)
    kb = KAPPA / 0.35
    x = x_of(bent_points(0.3, 0.4, -3.0) - ref)
    assert m.energy(x, np.eye(2)) == pytest.approx(0.5 * kb * (2 * np.pi - 6.0) ** 2, rel=1e-12)
    # exactly at the cut (current θ = π); finite differences straddle it
    xc = x_of(bent_points(0.3, 0.4, np.pi) - ref)
    assert m.energy(xc, np.eye(2)) == pytest.approx(0.5 * kb * (np.pi - 3.0) ** 2, rel=1e-12)
    E, g = m.value_and_gradient(xc, np.eye(2))
    H = m.hessian(xc, np.eye(2)).toarray()
    for v in np.random.default_rng(3).standard_normal((3, 6)):
        assert g @ v == pytest.approx(fd_energy_dir(m, xc, np.eye(2), v, 1e-5), rel=RTOL)
        fdH = fd_vec_dir(grad(m), xc, np.eye(2), v, 1e-5)
        np.testing.assert_allclose(H @ v, fdH, rtol=0, atol=RTOL * np.abs(fdH).max())


@pytest.mark.parametrize("l1,l2,alpha", [(0.25, 0.25, 0.0), (0.25, 0.25, 1.1), (0.2, 0.45, -0.7)])
def test_straight_bend_hessian_is_beam_stencil(l1, l2, alpha):
    """At θ = 0 the Hessian is finite and equals k_b ∇θ ∇θᵀ with ∇θ = n̂·(1/ℓ1, −1/ℓ1−1/ℓ2,
    1/ℓ2): for equal segments the beam stencil (κ/ℓ³)[1, −2, 1]⊗[1, −2, 1]."""
    ref = bent_points(l1, l2, 0.0, alpha=alpha)
    m = stub_model(chain(ref), 4)
    H = m.hessian(np.zeros(6), np.eye(2)).toarray()
    assert np.all(np.isfinite(H))
    nrm = np.array([-np.sin(alpha), np.cos(alpha)])
    s = np.array([1 / l1, -1 / l1 - 1 / l2, 1 / l2])
    gth = np.kron(s, nrm)
    kb = KAPPA / (0.5 * (l1 + l2))
    np.testing.assert_allclose(H, kb * np.outer(gth, gth), rtol=0, atol=1e-12 * kb / l1**2)
    if l1 == l2 and alpha == 0.0:
        stencil = np.zeros((6, 6))
        iy = [1, 3, 5]
        stencil[np.ix_(iy, iy)] = KAPPA / l1**3 * np.outer([1, -2, 1], [1, -2, 1])
        np.testing.assert_allclose(H, stencil, rtol=0, atol=1e-12 * KAPPA / l1**3)
        # transverse displacement w of the middle node: E = (κ/ℓ)(2w/ℓ)²/2 to leading order
        for w in (1e-4 * l1, -3e-4 * l1):
            x = np.zeros(6)
            x[3] = w
            assert m.energy(x, np.eye(2)) == pytest.approx(0.5 * KAPPA / l1 * (2 * w / l1) ** 2, rel=1e-6)


def test_single_crosslink_spring_interpolated():
    """k/2|r|², r joining c_a = (1−ξa)x_i + ξa x_j and c_b = (1−ξb)x_k + ξb x_l, with the
    second filament one periodic image away (r0 carries the box shift)."""
    k, xa, xb = 7.0, 0.3, 0.65
    P = np.array([[0.0, 0.0], [0.4, 0.1], [9.9, -0.2], [10.3, 0.3]])  # b is imaged by −Lx
    shift = np.array([-10.0, 0.0])
    Pb = P[2:] + shift
    r0 = ((1 - xb) * Pb[0] + xb * Pb[1]) - ((1 - xa) * P[0] + xa * P[1])
    t = CrosslinkSpring(nodes=[[0, 1, 2, 3]], weights=[[[-(1 - xa), -xa, 1 - xb, xb]]],
                        d0=[[r0]], group=[-1], k=[k])
    m = stub_model(t, 5)
    rng = np.random.default_rng(8)
    for _ in range(4):
        u = 0.05 * rng.standard_normal((4, 2))
        F = np.eye(2) + 0.05 * rng.standard_normal((2, 2))
        X = np.vstack([P[:2], Pb]) @ F.T + u  # deformed positions (b's image)
        r = ((1 - xb) * X[2] + xb * X[3]) - ((1 - xa) * X[0] + xa * X[1])
        E, g = m.value_and_gradient(x_of(u), F)
        assert E == pytest.approx(0.5 * k * r @ r, rel=1e-12)
        np.testing.assert_allclose(g, np.concatenate([-(1 - xa) * k * r, -xa * k * r,
                                                      (1 - xb) * k * r, xb * k * r]), rtol=1e-12, atol=1e-14)
    # inactive (open) sites carry no energy
    t_off = CrosslinkSpring(nodes=t.nodes, weights=t.weights, d0=t.d0, group=t.group, k=t.k,
                            active=[False])
    assert stub_model(t_off, 5).energy(x_of(u), F) == 0.0


def test_network_crosslink_energies_from_geometry():
    """Spring energies of a built network, recomputed from the segments and positions alone:
    the reference attachment points are X_i + ξ d0 on each segment (minimum image)."""
    net = build("spring")
    m = EnergyModel(net)
    sn, d0, _ = net.segments
    X = net.positions
    rng = np.random.default_rng(4)
    u = 0.01 * rng.standard_normal((net.n_nodes, 2))
    u[m.pinned] = 0.0
    seg, fr = net.xl_segments, net.xl_frac
    ca = X[sn[seg[:, 0], 0]] + fr[:, :1] * d0[seg[:, 0]]
    cb = X[sn[seg[:, 1], 0]] + fr[:, 1:] * d0[seg[:, 1]]
    r0 = net.box.minimum_image(cb - ca)
    np.testing.assert_allclose(r0, net.xl_r0, atol=1e-9)
    ua = (1 - fr[:, :1]) * u[sn[seg[:, 0], 0]] + fr[:, :1] * u[sn[seg[:, 0], 1]]
    ub = (1 - fr[:, 1:]) * u[sn[seg[:, 1], 0]] + fr[:, 1:] * u[sn[seg[:, 1], 1]]
    r = r0 @ F_GEN.T + ub - ua
    expect = 0.5 * net.xl_k * np.einsum("ij,ij->i", r, r)
    got = m.term_energies(m.flatten(u), F_GEN)["crosslink"]
    np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-15)


# ------------------------------------------------------------------ invariances
def test_translation_invariance(case):
    """Moving every node by the same vector changes nothing: compare two models that pin
    different nodes, each fed the same displacement field shifted so its pin is at 0."""
    net = case.net
    m1 = case.model
    p2 = int(net.filament_nodes[-1])
    assert p2 != m1.pinned
    m2 = EnergyModel(net, pinned=p2)
    u = m1.displacements(case.x)
    u2 = u - u[p2]
    x2 = m2.flatten(u2)
    np.testing.assert_allclose(m2.displacements(x2), u2, atol=0)
    for F in (np.eye(2), case.F):
        assert m2.energy(x2, F) == pytest.approx(m1.energy(case.x, F), rel=1e-12)
        np.testing.assert_allclose(m2.gradient_F(x2, F), m1.gradient_F(case.x, F), rtol=1e-10,
                                   atol=1e-12 * np.abs(m1.gradient_F(case.x, F)).max())
    # and net force on all nodes vanishes: the pinned node's force (seen by m2) balances
    _, g1 = m1.value_and_gradient(case.x, case.F)
    _, g2 = m2.value_and_gradient(x2, case.F)
    f_p1 = g2[m2.dof_map[2 * m1.pinned: 2 * m1.pinned + 2]]
    np.testing.assert_allclose(g1.reshape(-1, 2).sum(0) + f_p1, 0.0, atol=1e-10 * np.abs(g1).max())


def rot(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def test_rotation_invariance(case):
    m = case.model
    zero = m.zeros()
    scale = m.energy(zero, np.array([[1.0, 0.01], [0.0, 1.0]]))
    assert scale > 0
    assert abs(m.energy(zero, np.eye(2))) <= 1e-14 * scale  # stress-free reference
    for a in (0.3, -1.2, 2.5):
        assert abs(m.energy(zero, rot(a))) <= 1e-12 * scale
        # E(R·u, R·F) = E(u, F) for any state
        u = m.displacements(case.x)
        xr = m.flatten(u @ rot(a).T)
        assert m.energy(xr, rot(a) @ case.F) == pytest.approx(m.energy(case.x, case.F), rel=1e-11)


# ------------------------------------------------------------------ partition
def test_partition_sums_to_total(case):
    m = case.model
    part = m.partition(case.x, case.F)
    assert set(part["stretch"]) == {"a", "b"} and set(part["bend"]) == {"a", "b"}
    tot = sum(sum(v.values()) if isinstance(v, dict) else v for v in part.values())
    assert tot == pytest.approx(m.energy(case.x, case.F), rel=1e-12)
    assert ("crosslink" in part) == (case.mode == "spring")
    assert all(v > 0 for v in part["stretch"].values()) and all(v > 0 for v in part["bend"].values())


@pytest.mark.parametrize("mode", ["pin", "spring"])
def test_affine_partition_per_species(mode):
    """Under an affine shear (u = 0) straight filaments stay straight (no bending) and each
    species stores Σ μ_s/(2ℓ0)(|F d0| − ℓ0)² over its own segments."""
    net = build(mode)
    m = EnergyModel(net)
    F = np.array([[1.0, 0.02], [0.0, 1.0]])
    part = m.partition(m.zeros(), F)
    sn, d0, sfil = net.segments
    spc = net.filament_species[sfil]
    l0 = np.hypot(*d0.T)
    ell = np.hypot(*(d0 @ F.T).T)
    for s, sp in enumerate(net.species):
        sel = spc == s
        expect = np.sum(sp.mu / (2 * l0[sel]) * (ell[sel] - l0[sel]) ** 2)
        assert part["stretch"][sp.name] == pytest.approx(expect, rel=1e-10)
        assert abs(part["bend"][sp.name]) <= 1e-20 * expect + 1e-30
    if mode == "spring":
        assert part["crosslink"] == pytest.approx(0.0, abs=1e-25)  # r0 = 0 at crossings


@pytest.mark.parametrize("mode", ["pin", "spring"])
def test_partition_scales_with_each_species_moduli(mode):
    """Same seed and counts give the same geometry; multiplying species b's μ by 3 and κ by 5
    multiplies exactly b's stretching and bending energies by 3 and 5 (any state)."""
    net1 = build(mode)
    net2 = build(mode, species_pair(mu_b=12.0, kappa_b=1.0e-2))
    np.testing.assert_array_equal(net1.positions, net2.positions)
    m1, m2 = EnergyModel(net1), EnergyModel(net2)
    x = 1e-3 * np.random.default_rng(1).standard_normal(m1.n_free)
    p1, p2 = m1.partition(x, F_GEN), m2.partition(x, F_GEN)
    assert p2["stretch"]["a"] == pytest.approx(p1["stretch"]["a"], rel=1e-12)
    assert p2["bend"]["a"] == pytest.approx(p1["bend"]["a"], rel=1e-12)
    assert p2["stretch"]["b"] == pytest.approx(3.0 * p1["stretch"]["b"], rel=1e-12)
    assert p2["bend"]["b"] == pytest.approx(5.0 * p1["bend"]["b"], rel=1e-12)
    if mode == "spring":
        assert p2["crosslink"] == pytest.approx(p1["crosslink"], rel=1e-12)


def test_quadratic_energies_are_second_order_energies(case):
    """At the stress-free reference every element has e = 0 and ∇e = 0, so its energy under
    the perturbation ε(dx, dF) is ε²·q + O(ε³): q from quadratic_energies, element by element."""
    m = case.model
    dx = case.rng.standard_normal(m.n_free) * case.lmin
    dF = np.array([[0.1, 1.0], [0.3, -0.2]])
    q = m.quadratic_energies(m.zeros(), np.eye(2), dx, dF)
    eps = 1e-4
    ep = m.term_energies(eps * dx, np.eye(2) + eps * dF)
    em = m.term_energies(-eps * dx, np.eye(2) - eps * dF)
    for name in q:
        sym = (ep[name] + em[name]) / (2 * eps**2)  # cubic terms cancel
        np.testing.assert_allclose(q[name], sym, rtol=1e-5, atol=1e-6 * np.abs(sym).max())
    # and the total equals ½ zᵀ ∇²E z with the assembled Hessian blocks
    H = m.hessian(m.zeros(), np.eye(2))
    HuF, HFF = m.mixed(m.zeros(), np.eye(2))
    f = dF.reshape(4)
    quad = 0.5 * (dx @ (H @ dx) + 2 * dx @ (HuF @ f) + f @ HFF @ f)
    assert sum(v.sum() for v in q.values()) == pytest.approx(quad, rel=1e-10)


# ------------------------------------------------------------------ one evaluation path, mutable parameters
def test_evaluate_equals_the_element_assembly(case):
    """The operator path (d = F·d0 + B x, ∂E/∂x = Bᵀ ∂E/∂d) gives the element-table assembly's
    E, parts, ∂E/∂x and ∂E/∂F, and the bond vectors of bond_vectors, at a general state."""
    m = case.model
    ev = m.evaluate(case.x, case.F)
    from networks import element_assembly

    E, g, gF, parts = element_assembly(m, case.x, case.F)
    assert ev.energy == pytest.approx(E, rel=1e-12)
    np.testing.assert_allclose(ev.grad, g, rtol=0, atol=1e-11 * np.abs(g).max())
    np.testing.assert_allclose(ev.gradient_F, gF, rtol=0, atol=1e-11 * np.abs(gF).max())
    assert ev.dE_dgamma == ev.gradient_F[0, 1]
    assert ev.parts.keys() == parts.keys()
    for k in parts:
        assert ev.parts[k] == pytest.approx(parts[k], rel=1e-12)
    u = m.displacements(case.x)
    for t in m.terms:
        np.testing.assert_allclose(ev.vectors[t.name], m.bond_vectors(t, u, case.F), rtol=0, atol=1e-14)
    from semiflex.energy.model import Energy

    assert isinstance(m, Energy)


def test_set_parameters_changes_the_model_in_place():
    """A crosslink spring opened, re-stiffened and given a new rest vector through
    set_parameters: the energy, gradient, Hessian and E_uF are those of a model built with the
    changed term; the version counts the changes; the element tables cannot be changed."""
    import dataclasses

    from semiflex.errors import InputError

    c = get_case("spring")
    m = EnergyModel(c.net)
    m.evaluate(c.x, c.F)  # the operator and the d0 table exist before the change
    xl = m.term("crosslink")
    i = np.array([0, 3, 5])
    r0 = c.rng.normal(size=(3, 1, 2)) * 1e-3
    m.set_parameters("crosslink", i, d0=r0, k=[50.0, 200.0, 1.0])
    m.set_parameters("crosslink", 7, active=False)
    assert m.version == 2
    d0, k, act = xl.d0.copy(), xl.k.copy(), xl.active.copy()
    d0[i], k[i], act[7] = r0, [50.0, 200.0, 1.0], False
    ref = EnergyModel(c.net, [t if t.name != "crosslink" else dataclasses.replace(xl, d0=d0, k=k, active=act)
                              for t in m.terms])
    ev, evr = m.evaluate(c.x, c.F), ref.evaluate(c.x, c.F)
    assert ev.energy == evr.energy and ev.energy != EnergyModel(c.net).evaluate(c.x, c.F).energy
    np.testing.assert_array_equal(ev.grad, evr.grad)
    np.testing.assert_array_equal(ev.gradient_F, evr.gradient_F)
    H, HuF, HFF = m.second_derivatives(c.x, c.F)
    Hr, HuFr, HFFr = ref.second_derivatives(c.x, c.F)
    assert abs(H - Hr).max() == 0 and np.array_equal(HuF, HuFr) and np.array_equal(HFF, HFFr)
    # a copy that shares the pattern and operator keeps its own parameters
    other = m.with_terms(m.terms)
    other.set_parameters("crosslink", None, active=np.ones(xl.n_elements, bool))
    assert m.term("crosslink").active[7] == False and m.evaluate(c.x, c.F).energy == ev.energy  # noqa: E712
    with pytest.raises(InputError, match="cannot set"):
        m.set_parameters("crosslink", 0, nodes=xl.nodes[:1])
    with pytest.raises(InputError, match="cannot set"):
        m.set_parameters("crosslink", 0, stiffness=1.0)
    with pytest.raises(InputError, match="shape"):
        m.set_parameters("crosslink", None, k=np.ones(3))
    with pytest.raises(InputError, match="terms named"):
        m.set_parameters("twist", 0, k=1.0)
    with pytest.raises(InputError, match="bool"):  # no silent cast of 0.5 to True
        m.set_parameters("crosslink", 0, active=0.5)
    with pytest.raises(InputError, match="real"):
        m.set_parameters("crosslink", 0, k=True)
    with pytest.raises(InputError, match="finite"):
        m.set_parameters("crosslink", 0, k=np.nan)
    assert m.version == 2
