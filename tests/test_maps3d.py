"""The grid maps in 3D (semiflex.analysis.maps, semiflex.analysis.buckling): the n×n×n grid's
indexing, the exact length deposit, the periodic correlation, and the planar limit (a planar
network lifted into a 3D box with one z-slab gives the 2D maps)."""

from __future__ import annotations

import numpy as np
import pytest
from networks import lifted_planar_network

from semiflex.analysis.buckling import buckling_map_linear, min_critical_strain_map
from semiflex.analysis.maps import (_deposit, box_index, correlation_function, gamma_map, grid_centers,
                                    grid_shape, grid_sum)
from semiflex.box import Box
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError
from semiflex.solve.minimize import minimize_newton
from semiflex.solve.response import linear_response


def test_the_3d_grid_is_indexed_z_y_x():
    box = Box(2.0, 3.0, 4.0)
    assert grid_shape(5, 3) == (5, 5, 5)
    assert grid_shape((2, 3, 4), 3) == (4, 3, 2)
    with pytest.raises(InputError, match="3 box counts"):
        grid_shape((2, 3), 3)
    X = np.array([[0.1, 0.1, 0.1], [1.9, 2.9, 3.9], [2.1, -0.1, 4.5]])  # the last wraps to (0.1, 2.9, 0.5)
    iz, iy, ix = box_index(box, X, (2, 3, 4))
    np.testing.assert_array_equal(ix, [0, 1, 0])
    np.testing.assert_array_equal(iy, [0, 2, 2])
    np.testing.assert_array_equal(iz, [0, 3, 0])
    m = grid_sum(box, X, np.array([1.0, 2.0, 4.0]), (2, 3, 4))
    assert m.shape == (4, 3, 2) and m[0, 0, 0] == 1.0 and m[3, 2, 1] == 2.0 and m[0, 2, 0] == 4.0
    assert m.sum() == 7.0
    x, y, z = grid_centers(box, (2, 3, 4))
    np.testing.assert_allclose(z, [0.5, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(x, [0.5, 1.5])


def test_the_3d_length_deposit_is_exact():
    """A segment is cut at the planes it crosses: (0.25, 0.25, 0.25) + t (1.5, 0.75, 1.0) in a
    2 μm cube with 2 boxes per side crosses x = 1 at t = 1/2 and z = 1 at t = 3/4 (y stays below 1),
    so its length lies ½, ¼, ¼ in three boxes; one that runs out through x = 2 is wrapped into ix = 0."""
    box = Box.cube(2.0)
    v = np.array([1.5, 0.75, 1.0])
    L = np.linalg.norm(v)
    m = _deposit(box, np.array([[0.25, 0.25, 0.25]]), v[None, :], 2)
    expect = np.zeros((2, 2, 2))
    expect[0, 0, 0] = 0.5 * L
    expect[0, 0, 1] = expect[1, 0, 1] = 0.25 * L
    np.testing.assert_allclose(m, expect, rtol=1e-14, atol=1e-15)
    w = np.array([1.0, 0.0, 0.0])  # from x = 1.5 to 2.5: half in ix = 1, half wrapped to ix = 0
    m2 = _deposit(box, np.array([[1.5, 1.5, 0.5]]), w[None, :], 2)
    assert m2[0, 1, 1] == pytest.approx(0.5) and m2[0, 1, 0] == pytest.approx(0.5) and m2.sum() == pytest.approx(1)


def test_the_3d_correlation_of_a_plane_wave():
    """C(Δ) of a map with itself is the plane wave's cosine along its axis and 1 across it."""
    box = Box(3.0, 2.0, 4.0)
    nx, ny, nz = 6, 4, 8
    ix = np.arange(nx)
    a = np.broadcast_to(np.cos(2 * np.pi * ix / nx), (nz, ny, nx)).copy()
    d, f, C = correlation_function(a, a, box)
    np.testing.assert_allclose(C[0, 0, :], np.cos(2 * np.pi * ix / nx), atol=1e-12)
    np.testing.assert_allclose(C[:, :, 0], 1.0, atol=1e-12)
    assert d[0] == 0 and f[0] == pytest.approx(1.0)
    with pytest.raises(InputError, match="3D arrays"):
        correlation_function(a[0], a[0], box)


@pytest.fixture(scope="module")
def lifted():
    """A 2D Mikado network and the same network lifted into a 3D box (z = 0.75, height 1.5 μm),
    its model and its relaxed flat state (see tests/test_dimension_generic.py)."""
    net2, m2, lr2, net3, m3 = lifted_planar_network(1.5)
    r = minimize_newton(m3, np.eye(3), tol=1e-12)
    return net2, m2, lr2, net3, m3, r.x


def test_a_planar_network_in_3d_has_the_planar_maps(lifted):
    """The Γ map and the buckling map of an in-plane field on a grid of one z-slab are the 2D
    maps: Γ pair for pair (3D pairs have Δz = 0 and the unsigned angle's square is the signed one's),
    B, ΔE_c and ΔE_tot to 1e-8 (the 3D bending law's curvature at the flat state is the 2D one)."""
    net2, m2, lr2, net3, m3, x3 = lifted
    v2 = lr2.nonaffine_per_strain
    v3 = np.c_[v2, np.zeros(net2.n_nodes)]
    l_c = 0.3
    g2 = gamma_map(net2, v2, linear=True, n_grid=9, l_c=l_c)
    g3 = gamma_map(net3, v3, linear=True, n_grid=(9, 9, 1), l_c=l_c)
    assert g3.values.shape == (1, 9, 9)
    np.testing.assert_array_equal(g3.n_pairs[0], g2.n_pairs)
    np.testing.assert_allclose(g3.values[0], g2.values, rtol=1e-12)
    assert np.isfinite(g2.values).sum() > 40
    b2 = buckling_map_linear(net2, v2, model=m2, n_grid=9)
    b3 = buckling_map_linear(net3, v3, model=m3, n_grid=(9, 9, 1))
    for k in ("dE_c", "dE_tot", "B"):
        np.testing.assert_allclose(getattr(b3, k)[0], getattr(b2, k), rtol=1e-8, atol=1e-12 * np.abs(b2.dE_tot).max())
    assert b3.B_total == pytest.approx(b2.B_total, rel=1e-8)
    with pytest.raises(InputError, match="3×3"):
        buckling_map_linear(net3, v3, model=m3, dF=np.zeros((2, 2)))


def test_3d_rod_maps():
    """On 3D rods: the density map holds every segment's length (exact deposit), Γ is positive
    and finite where boxes have pairs, the buckling map's boxes hold the harmonic energy ½ G V
    of the linear response, and most boxes hold a span with a finite Euler threshold."""
    import tomllib

    from semiflex.config import spec_from_dict
    from semiflex.analysis.maps import length_density_map
    from semiflex.generate import build_from_spec

    doc = tomllib.loads("""
seed = 2
dim = 3
[box]
W = 1.6  # 2.0 checks the same in 2.6× the time
[rods]
capture = 0.05
[[species]]
name = "fibre"
mu = 1.0
l_b = 0.02
lengths = { kind = "mono", L = 1.0 }
density = { L_over_lc = 9.0 }
[crosslinks]
mode = "pin"
min_spacing = 0.003
""")
    net, _ = build_from_spec(spec_from_dict(doc))
    m = EnergyModel(net)
    lr = linear_response(m)
    v = lr.nonaffine_per_strain
    dm = length_density_map(net, "fibre", n_grid=4)
    _, d0, _ = net.segments
    assert dm.values.shape == (4, 4, 4)
    assert dm.total_length == pytest.approx(np.linalg.norm(d0, axis=1).sum(), rel=1e-12)
    assert (dm.values * net.box.volume / 64).sum() == pytest.approx(dm.total_length, rel=1e-12)
    gm = gamma_map(net, v, linear=True, n_grid=4)
    fin = gm.values[np.isfinite(gm.values)]
    assert fin.size > 32 and np.all(fin > 0)
    bm = buckling_map_linear(net, v, model=m, n_grid=4)
    assert bm.B.shape == (4, 4, 4)
    assert 0 < bm.B_total < 1  # some compression energy goes into bending
    # with every term counted, the boxes hold the whole harmonic energy per unit strain², ½ G V
    every = buckling_map_linear(net, v, model=m, n_grid=4, total="all")
    assert every.dE_tot.sum() == pytest.approx(0.5 * lr.G * net.box.volume, rel=1e-9)
    gc = min_critical_strain_map(net, 4)
    assert gc.shape == (4, 4, 4) and np.isfinite(gc).mean() > 0.9
