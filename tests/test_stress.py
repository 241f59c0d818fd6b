"""Stress (force) control on Lees–Edwards boundaries (Sec. 6.2.2): the pseudo-node DOF d."""

import numpy as np
import pytest
import scipy.sparse as sp

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError
from semiflex.solve.minimize import minimize_newton
from semiflex.solve.response import linear_response
from semiflex.solve.stress import StressControlled, bordered, stress_equilibrium

KBT = 4.1e-3


def _mt(L):
    kappa = 2000 * KBT
    return Species("mt", kappa / 0.025**2, kappa, Monodisperse(L))


@pytest.fixture(scope="module")
def spring_net():
    spec = NetworkSpec(Box(6.0, 5.0), (_mt(3.0),), (Density(count=80),),
                       crosslinks=CrosslinkSpec(mode="spring", k=1e5), max_segment=0.3, seed=4)
    net, _ = build_network(spec)
    return net


@pytest.fixture(scope="module")
def pin_net():
    sp_ = Species.from_bending_length("actin", 1.0, 0.02, Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(6.0), (sp_,), (Density(L_over_lc=14.0),), seed=3))
    return net


def test_gradient_and_hessian_match_finite_differences(spring_net):
    sc = StressControlled(EnergyModel(spring_net), 3.0)
    rng = np.random.default_rng(0)
    x = rng.normal(size=sc.n_free) * 1e-3
    E, g = sc.value_and_gradient(x)
    H = sc.hessian(x)
    h = 1e-7
    for i in (0, 7, sc.n_free - 1):
        e = np.zeros(sc.n_free)
        e[i] = h
        fd = (sc.value_and_gradient(x + e)[0] - sc.value_and_gradient(x - e)[0]) / (2 * h)
        assert abs(fd - g[i]) <= 1e-6 * max(1.0, abs(g[i]))
        col = (sc.value_and_gradient(x + e)[1] - sc.value_and_gradient(x - e)[1]) / (2 * h)
        np.testing.assert_allclose(H[:, i].toarray().ravel(), col, atol=1e-5 * np.abs(col).max())
    assert abs(H - H.T).max() <= 1e-9 * abs(H).max()
    # the boundary component is a force: (1/L_y) ∂E/∂γ − F
    F = simple_shear(sc.gamma(x))
    dEdg = sc.model.gradient_F(x[:-1], F)[0, 1]
    assert g[-1] == pytest.approx(dEdg / spring_net.box.Ly - 3.0, rel=1e-10, abs=1e-10)


def test_bordered_pattern_is_fixed_and_dense():
    H = sp.csr_matrix(np.array([[2.0, 0.0, 1.0], [0.0, 3.0, 0.0], [1.0, 0.0, 4.0]]))
    b = np.array([0.0, 5.0, 0.0])
    A = bordered(H, b, 7.0)
    dense = np.block([[H.toarray(), b[:, None]], [b[None, :], np.array([[7.0]])]])
    np.testing.assert_array_equal(A.toarray(), dense)
    assert A.nnz == H.nnz + 2 * 3 + 1  # the zero border entries are stored
    assert A.has_sorted_indices


@pytest.mark.parametrize("which", ["spring", "pin"])
def test_minimize_newton_unchanged_gives_linear_response(which, spring_net, pin_net):
    net = spring_net if which == "spring" else pin_net
    m = EnergyModel(net)
    G = linear_response(m).G
    f = 1e-3 * G * net.box.Lx * 1e-2  # γ ≈ 1e-5: linear regime
    res = stress_equilibrium(m, f)
    assert res.converged
    assert res.gamma == pytest.approx(f / (G * net.box.Lx), rel=2e-3)
    assert res.stress * net.box.Lx == pytest.approx(f, rel=1e-6)
    # elastic energy = half the work in the linear regime
    assert res.elastic_energy == pytest.approx(0.5 * res.work, rel=5e-3)


def test_strains_scale_linearly_with_force(spring_net):
    m = EnergyModel(spring_net)
    g = [stress_equilibrium(m, f).gamma for f in (0.05, 0.1, 0.2)]
    np.testing.assert_allclose(np.array(g) / g[0], [1, 2, 4], rtol=0.01)


def test_switch_strain_to_stress_control_keeps_state(spring_net):
    m = EnergyModel(spring_net)
    gam = 2e-4
    r = minimize_newton(m, simple_shear(gam), tol=1e-8)
    sigma = m.gradient_F(r.x, simple_shear(gam))[0, 1] / m.area
    sc = StressControlled(m, sigma * spring_net.box.Lx)
    x_ext = sc.from_strain(r.x, gam)
    assert sc.gamma(x_ext) == gam
    E, g = sc.value_and_gradient(x_ext)
    assert np.abs(g).max() < 1e-6  # already in equilibrium under the equivalent force
    r2 = minimize_newton(sc, np.eye(2), x_ext, tol=1e-3)
    assert r2.converged and sc.gamma(r2.x) == pytest.approx(gam, rel=1e-6)
    # unloading: force control with F = 0 goes back to γ = 0 (elastic, no kinetics)
    r3 = minimize_newton(sc.with_force(0.0), np.eye(2), r2.x, tol=1e-3)
    assert abs(sc.gamma(r3.x)) < 1e-9


def test_input_checks(spring_net):
    m = EnergyModel(spring_net)
    with pytest.raises(InputError):
        StressControlled(m, float("nan"))
    with pytest.raises(InputError):
        StressControlled(m, 1.0).split(np.zeros(3))
