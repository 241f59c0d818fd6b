"""Tests of the deformation analyses (semiflex.analysis.nonaffinity / maps / partition /
buckling) and their figures (semiflex.viz.analysis).

Independent references: an O(n²) all-pairs evaluation of Γ(r) with explicit minimum images
(no KD-tree); the closed form Γ = 3A²k²/16 of the smooth field u = A sin(ky) x̂ at small r;
the exact harmonic identity Σ ½ δdᵀKδd = ½ G A of linear response; fine point sampling of
the filaments for the length density; direct per-element recomputation for B (5.10);
closed-form Fisher-z intervals; and the qualitative results of the dissertation
(Figs. 3.8/4.4, Sec. 4.3) with thresholds calibrated on measured values (see
docs/results_analysis.md for the numbers).
"""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, Monodisperse, NotRigidError, Species
from semiflex import theory as th
from semiflex.analysis.buckling import (buckling_map, buckling_map_linear, min_critical_strain_map,
                                        span_critical_strains)
from semiflex.analysis.maps import (correlation_function, fisher_interval, gamma_map, length_density_map,
                                    map_correlation)
from semiflex.analysis.nonaffinity import (crosslink_spacing, node_species_mask, nonaffinity,
                                           nonaffinity_linear)
from semiflex.analysis.partition import (energy_partition, energy_partition_linear, terms_without_stretching,
                                         zero_stretch_model)
from semiflex.box import simple_shear
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError
from semiflex.solve.response import linear_response

L = 2.0


def lb_for(L_over_lambda, L_over_lc=25.0):
    """ℓ_b giving L/λ at fixed L/ℓ_c, from λ = ℓ_c (ℓ_c/ℓ_b)^(1/3) (4.1)."""
    lc = L / L_over_lc
    return lc / ((L / L_over_lambda) / lc) ** 3


def _solve(net):
    m = EnergyModel(net)
    return net, m, linear_response(m)


@pytest.fixture(scope="module")
def sparse():
    """Density-varied, ℓ_b = 0.012 μm, L/λ = 3 (≈ 800 nodes)."""
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(L))
    net, _ = build_network(NetworkSpec(Box.square(6.0), (sp,), (Density(L_over_lambda=3.0),), seed=1))
    return _solve(net)


@pytest.fixture(scope="module")
def fixed_lc():
    """L/ℓ_c = 25 in a 6 μm box with ℓ_b chosen for L/λ = 3 and 25 (same geometry)."""
    out = {}
    for LL in (3.0, 25.0):
        sp = Species.from_bending_length("actin", 1.0, lb_for(LL), Monodisperse(L))
        net, _ = build_network(NetworkSpec(Box.square(6.0), (sp,), (Density(L_over_lc=25.0),), seed=1))
        out[LL] = _solve(net)
    return out


@pytest.fixture(scope="module")
def composite():
    """Matrix (L/ℓ_c = 25, L/λ = 3) with 6 stiff impurities that never crosslink each other."""
    a = Species.from_bending_length("actin", 1.0, lb_for(3.0), Monodisperse(L))
    mt = Species.from_bending_length("mt", 100.0, 0.5, Monodisperse(4.0))
    # two elements per span (max_segment_lb = 0): the identities tested on it hold on any mesh,
    # and with ℓ_b = 1.4e-4 μm the default mesh (12 elements per span) costs 7× the DOF and
    # leaves the Schur-complement G 7e-5 from the harmonic energy (1e-7 on this mesh)
    net, _ = build_network(NetworkSpec(Box.square(6.0), (a, mt), (Density(L_over_lc=25.0), Density(count=6)),
                                       crosslinks=CrosslinkSpec(forbidden=(("mt", "mt"),)), seed=3,
                                       max_segment_lb=0, interior_nodes=1))
    return _solve(net)


# ============================================================================ Γ(r)
def brute_force_gamma(net, v, edges):
    """All ordered pairs i ≠ j, explicit minimum image, linearised δθ; mean per bin."""
    X = net.positions
    Lb = net.box.lengths
    out = []
    d = X[None, :, :] - X[:, None, :]
    d -= np.round(d / Lb) * Lb
    dv = v[None, :, :] - v[:, None, :]
    r = np.hypot(d[..., 0], d[..., 1])
    th_ = (d[..., 0] * dv[..., 1] - d[..., 1] * dv[..., 0]) / np.where(r > 0, r * r, 1.0)
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (r >= lo) & (r < hi)
        out.append((th_[m] ** 2).mean() if m.any() else np.nan)
    return np.array(out)


@pytest.mark.slow
def test_gamma_matches_all_pairs_reference(sparse):
    net, _, lr = sparse
    v = lr.nonaffine_per_strain
    p = nonaffinity_linear(net, v, n_bins=10, pairs_per_bin=10**9)  # every node an anchor
    ref = brute_force_gamma(net, v, p.r_edges)
    assert np.all(p.n_anchors == net.n_nodes)
    np.testing.assert_allclose(p.nonaffinity, ref, rtol=1e-10)


def test_gamma_standard_error_matches_the_scatter_between_seeds(sparse):
    """The seed draws the anchors, so the scatter of Γ between seeds is the sampling error the
    standard error states. Treating pairs as independent made it 2–8× too small here (3–16× on
    3D rods, audit stop 36); the anchors as clusters give the scatter (median ratio ≈ 1)."""
    net, m, lr = sparse
    v = lr.nonaffine_per_strain
    ps = [nonaffinity_linear(net, v, seed=s, pairs_per_bin=1000) for s in range(16)]
    G = np.array([p.nonaffinity for p in ps])
    sem = np.nanmean([p.sem for p in ps], axis=0)
    sampled = ps[0].n_anchors < ps[0].meta["n_nodes_used"]  # all anchors: no scatter
    assert sampled.sum() >= 5
    ratio = G.std(axis=0, ddof=1)[sampled] / sem[sampled]
    assert 0.6 < np.median(ratio) < 1.6 and ratio.max() < 3.0, ratio


def test_gamma_of_affine_field_is_zero(sparse):
    net, _, _ = sparse
    z = np.zeros((net.n_nodes, 2))
    p = nonaffinity(net, z, simple_shear(0.3))
    assert np.all(p.nonaffinity[np.isfinite(p.nonaffinity)] == 0.0)
    assert np.all(nonaffinity_linear(net, z).nonaffinity == 0.0)


def test_gamma_smooth_field_closed_form(fixed_lc):
    """u = A sin(k y) x̂ per unit strain: δθ = −A k cos(ky) sin²φ at small r, so Γ → 3A²k²/16
    for isotropically oriented pairs spread uniformly in y (11 000 nodes of an isotropic network)."""
    net, _, _ = fixed_lc[25.0]
    A, k = 0.2, 2 * np.pi / net.box.Ly
    v = np.zeros((net.n_nodes, 2))
    v[:, 0] = A * np.sin(k * net.positions[:, 1])
    p = nonaffinity_linear(net, v, edges=np.array([0.02, 0.08]), pairs_per_bin=10**9)
    assert p.nonaffinity[0] == pytest.approx(3 * A * A * k * k / 16, rel=0.12)


def test_linear_and_finite_strain_agree(sparse):
    net, _, lr = sparse
    v = lr.nonaffine_per_strain
    g = 1e-5
    p_lin = nonaffinity_linear(net, v, seed=4)
    p_fin = nonaffinity(net, g * v, simple_shear(g), seed=4)
    assert p_fin.strain == pytest.approx(g)
    np.testing.assert_allclose(p_fin.nonaffinity, p_lin.nonaffinity, rtol=1e-3)


def test_sampling_bins_and_validation(fixed_lc):
    net, _, lr = fixed_lc[25.0]
    v = lr.nonaffine_per_strain
    p = nonaffinity_linear(net, v, pairs_per_bin=5000, seed=7)
    q = nonaffinity_linear(net, v, pairs_per_bin=5000, seed=7)
    np.testing.assert_array_equal(p.nonaffinity, q.nonaffinity)  # seeded
    assert p.r_edges[0] == pytest.approx(p.l_c / 10)
    assert p.r_edges[-1] < net.box.Lx / 2
    assert np.all((p.r >= p.r_edges[:-1]) & (p.r < p.r_edges[1:]))
    assert np.all(p.n_pairs[-6:] >= 2000)  # large-r bins are sampled, not exhausted
    assert np.all(p.n_anchors[-6:] < net.n_nodes)
    assert p.l_c == pytest.approx(crosslink_spacing(net))
    with pytest.raises(InputError):
        nonaffinity_linear(net, v, r_max=0.6 * net.box.Lx)
    with pytest.raises(InputError):
        nonaffinity_linear(net, v[:-1])


def test_gamma_plateau_vs_growth_fixed_density(fixed_lc):
    """Figs. 3.8/4.4: affine (L/λ = 25) Γ plateaus as r → 0, non-affine (L/λ = 3) keeps
    growing. Measured on this geometry (6 seeds): Γ(ℓc/10)/Γ(2ℓc) = 0.94–1.09 (L/λ = 25)
    and 21–33 (L/λ = 3)."""
    ratio = {}
    for LL, (net, _, lr) in fixed_lc.items():
        p = nonaffinity_linear(net, lr.nonaffine_per_strain)
        ratio[LL] = p.nonaffinity[0] / p.at(2 * p.l_c)
    assert ratio[25.0] < 1.6
    assert ratio[3.0] > 10.0
    assert ratio[3.0] > 5 * ratio[25.0]


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_gamma_magnitude_density_varied(sparse):
    """At fixed ℓ_b = 0.012 μm the sparse network is far more non-affine at r = ℓ_c
    (measured Γ(ℓc) 0.37–0.80 for L/λ = 3 vs 0.081–0.097 for L/λ = 25, 6 seeds)."""
    net3, _, lr3 = sparse
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(L))
    net25, _, lr25 = _solve(build_network(NetworkSpec(Box.square(6.0), (sp,), (Density(L_over_lambda=25.0),),
                                                      seed=1))[0])
    g3 = nonaffinity_linear(net3, lr3.nonaffine_per_strain)
    g25 = nonaffinity_linear(net25, lr25.nonaffine_per_strain)
    assert g3.at(g3.l_c) > 2.5 * g25.at(g25.l_c)
    # the dense network plateaus below ~ℓc (measured 1.10–1.26)
    assert g25.nonaffinity[0] / g25.at(2 * g25.l_c) < 1.6


# ============================================================================ maps
def test_length_density_totals_and_fine_sampling(composite):
    net, _, _ = composite
    dm = length_density_map(net, "mt", n_grid=12)
    _, d0, sfil = net.segments
    seg_len = np.hypot(d0[:, 0], d0[:, 1])
    mt = net.filament_species[sfil] == 1
    area = net.box.area / 144
    assert dm.values.sum() * area == pytest.approx(seg_len[mt].sum(), rel=1e-12)
    # independent: points every 1 nm along each segment, histogrammed
    nodes, _, _ = net.segments
    pts, w = [], []
    for a, d, ln in zip(net.positions[nodes[mt, 0]], d0[mt], seg_len[mt]):
        n = int(np.ceil(ln / 1e-3))
        t = (np.arange(n) + 0.5) / n
        pts.append(a + t[:, None] * d)
        w.append(np.full(n, ln / n))
    P = net.box.wrap(np.concatenate(pts))
    H, _, _ = np.histogram2d(P[:, 1], P[:, 0], bins=12, range=[[0, net.box.Ly], [0, net.box.Lx]],
                             weights=np.concatenate(w))
    np.testing.assert_allclose(dm.values * area, H, atol=2e-3)  # sampling error ≤ 1 nm per crossing
    full = length_density_map(net, "mt", n_grid=12, source="filaments")
    src_len = net.source.lengths[net.source.species == 1].sum()
    assert full.total_length == pytest.approx(src_len, rel=1e-12)


def test_gamma_map_consistency(composite):
    net, _, lr = composite
    v = lr.nonaffine_per_strain
    gm = gamma_map(net, v, linear=True, species="actin", n_grid=9, min_pairs=1)
    ok = np.isfinite(gm.values)
    assert ok.all()
    w = (gm.values * gm.n_pairs)[ok].sum() / gm.n_pairs[ok].sum()
    assert w == pytest.approx(gm.global_value, rel=1e-10)
    assert gm.r == pytest.approx(1.3 * crosslink_spacing(net))
    z = gamma_map(net, np.zeros_like(v), simple_shear(0.2), n_grid=9)
    assert np.all(z.values[np.isfinite(z.values)] == 0.0)
    with pytest.raises(InputError):
        gamma_map(net, v)  # finite-strain map without F


def test_correlation_and_fisher_interval():
    rng = np.random.default_rng(0)
    box = Box.square(6.0)
    a = rng.normal(size=(18, 18))
    assert map_correlation(a, a, box).pearson == pytest.approx(1.0)
    assert map_correlation(a, -a, box).pearson == pytest.approx(-1.0)
    # independent maps: the 95 % Fisher interval covers ρ = 0 in ~95 % of trials
    cover = [(lambda c: c.ci_low < 0 < c.ci_high)(map_correlation(rng.normal(size=(18, 18)),
                                                                  rng.normal(size=(18, 18)), box))
             for _ in range(400)]
    assert 0.92 < np.mean(cover) < 0.98
    lo, hi = fisher_interval(0.5, 103)
    assert lo == pytest.approx(np.tanh(np.arctanh(0.5) - 1.959964 / 10), rel=1e-6)
    assert hi == pytest.approx(np.tanh(np.arctanh(0.5) + 1.959964 / 10), rel=1e-6)
    d, f, C = correlation_function(a, a, box)
    assert d[0] == 0 and f[0] == pytest.approx(1.0) and C[0, 0] == pytest.approx(1.0)
    b = a.copy()
    b[0, 0] = np.nan
    assert map_correlation(a, b, box).n == 323


# ============================================================================ partition
def test_partition_linear_is_harmonic_energy(composite):
    net, m, lr = composite
    p = energy_partition_linear(net, lr.nonaffine_per_strain, model=m)
    # exact up to the solver's roundoff on this ill-conditioned (ℓ_b = 1.4e-4 μm) network
    assert p.total == pytest.approx(0.5 * lr.G * net.box.area, rel=1e-5)
    assert p.stretch_per_filament.sum() == pytest.approx(sum(p.by_term["stretch"].values()), rel=1e-12)
    assert p.bend_per_filament.sum() == pytest.approx(sum(p.by_term["bend"].values()), rel=1e-12)
    assert sum(p.fractions().values()) == pytest.approx(1.0)
    for i, s in enumerate(p.species):
        sel = p.filament_species == i
        assert p.stretch_per_filament[sel].sum() == pytest.approx(p.by_term["stretch"][s], rel=1e-12)
    # finite strain: E(γ) = γ² e + O(γ³) (the cubic term is ~1 % at γ = 1e-5 on this floppy network)
    g = 1e-7
    q = energy_partition(net, g * lr.nonaffine_per_strain, simple_shear(g), model=m)
    assert q.total == pytest.approx(g * g * p.total, rel=1e-3)
    assert q.stretch_fraction("actin") == pytest.approx(p.stretch_fraction("actin"), rel=1e-3)


def test_zero_impurity_stretching(composite):
    """Sec. 4.3, last paragraph: without impurity stretching the matrix stores less of its
    energy in stretching (measured here: 0.335 → 0.142) and G drops."""
    net, m, lr = composite
    terms = terms_without_stretching(net, "mt")
    st = [t for t in terms if t.name == "stretch"][0]
    assert np.all(st.mu[st.group == 1] == 0) and np.all(st.mu[st.group == 0] == 1.0)
    bend = [t for t in terms if t.name == "bend"][0]
    np.testing.assert_array_equal(bend.kappa, [t for t in m.terms if t.name == "bend"][0].kappa)
    with pytest.raises(NotRigidError):  # exact zero: axial sliding of interior nodes is a zero mode
        linear_response(EnergyModel(net, terms=terms))
    # (not smaller: below ~1e-8 the stiffening is at roundoff level and
    # the SuperLU backend, which cannot certify definiteness, rightly refuses it)
    m8, m9 = zero_stretch_model(net, "mt", rel=1e-7), zero_stretch_model(net, "mt", rel=1e-8)
    l8, l9 = linear_response(m8), linear_response(m9)
    assert l8.G == pytest.approx(l9.G, rel=1e-3)
    full = energy_partition_linear(net, lr.nonaffine_per_strain, model=m)
    zero = energy_partition_linear(net, l8.nonaffine_per_strain, model=m8)
    assert zero.by_term["stretch"]["mt"] < 1e-3 * zero.total
    assert zero.stretch_fraction("actin") < 0.7 * full.stretch_fraction("actin")
    assert l8.G < lr.G


# ============================================================================ buckling
def test_buckling_total_from_definition(sparse):
    """B_total of two non-affine finite states recomputed from (5.10) element by element:
    E_c = stretching energy of the segments shorter than their rest length in that state,
    E_tot = E_c + E_bend, and the same for the affine states (u = 0) as the reference."""
    net, m, lr = sparse
    v = lr.nonaffine_per_strain
    rng = np.random.default_rng(7)
    ua, ub = 0.01 * v, 0.03 * v + 2e-4 * rng.normal(size=v.shape)
    Fa, Fb = simple_shear(0.01), simple_shear(0.03)
    b = buckling_map(net, ua, Fa, ub, Fb, model=m, n_grid=6)
    nodes, d0, _ = net.segments
    l0 = np.hypot(d0[:, 0], d0[:, 1])

    def parts(u, F):
        x = m.flatten(u - u[m.pinned])
        per = m.term_energies(x, F)
        d = d0 @ F.T + u[nodes[:, 1]] - u[nodes[:, 0]]
        comp = np.hypot(d[:, 0], d[:, 1]) < l0
        ec = per["stretch"][comp].sum()
        return ec, ec + per["bend"].sum()

    (ca, ta), (cb, tb) = parts(ua, Fa), parts(ub, Fb)
    z = np.zeros_like(v)
    (caf, taf), (cbf, tbf) = parts(z, Fa), parts(z, Fb)
    expect = ((cb - ca) / (tb - ta)) / ((cbf - caf) / (tbf - taf))
    assert b.B_total == pytest.approx(expect, rel=1e-9)
    assert b.dE_c.sum() == pytest.approx(cb - ca, rel=1e-9)
    assert 0 < b.B_total < 1  # relaxation converts compression into bending


def test_buckling_linear_against_direct(sparse):
    net, m, lr = sparse
    v = lr.nonaffine_per_strain
    b = buckling_map_linear(net, v, model=m, n_grid=6)
    ok = np.isfinite(b.ratio_affine)
    np.testing.assert_allclose(b.ratio_affine[ok], 1.0)  # straight filaments: affine bends nothing
    per = m.quadratic_energies(m.zeros(), np.eye(2), m.flatten(v - v[m.pinned]), [[0, 1], [0, 0]])
    _, d0, _ = net.segments
    nodes, _, _ = net.segments
    dd = d0 @ np.array([[0, 1], [0, 0]]).T + v[nodes[:, 1]] - v[nodes[:, 0]]
    comp = np.einsum("ij,ij->i", d0, dd) < 0
    ec = per["stretch"][comp].sum()
    assert b.B_total == pytest.approx(ec / (ec + per["bend"].sum()), rel=1e-10)
    assert b.B_total < 1.0
    assert b.dE_c.sum() == pytest.approx(ec, rel=1e-10)


def test_buckling_finite_bookkeeping(sparse):
    net, m, lr = sparse
    v = lr.nonaffine_per_strain
    rng = np.random.default_rng(1)
    ua, ub = 0.01 * v, 0.02 * v + 1e-4 * rng.normal(size=v.shape)
    Fa, Fb = simple_shear(0.01), simple_shear(0.02)
    b = buckling_map(net, ua, Fa, ub, Fb, model=m, axial="all", total="all")
    Ea = m.energy(m.flatten(ua - ua[m.pinned]), Fa)
    Eb = m.energy(m.flatten(ub - ub[m.pinned]), Fb)
    assert b.dE_tot.sum() == pytest.approx(Eb - Ea, rel=1e-9)
    assert b.strains == pytest.approx((0.01, 0.02))
    assert b.b_corr_map.shape == (18, 18)
    assert b.b_corr[0] == pytest.approx(1.0)
    with pytest.raises(InputError):
        buckling_map(net, ua, Fa, ub, Fb, axial="tension")


def test_buckling_between_close_strains_resolves_the_step(sparse):
    """A strain step far smaller than the strain starts inside the residual tolerance (measured
    against μ·|γ|): the second state was the first one unchanged and B read the affine change,
    0.99996 for 0.01 → 0.01000001 where the step's own B is 0.677 (audit, stop 36). Each step
    state is now converged to the tolerance of the increments to its neighbours
    (shear.step_tols): B of a 1e-4 step agrees with the same step solved to a 100× tighter
    tolerance, and with a 100× longer step, and a step below round-off is refused."""
    from semiflex.errors import ConvergenceError
    from semiflex.protocols.shear import strain_sweep

    net, m, _ = sparse

    def B(g1, g2, **kw):
        sw = strain_sweep(m, [g1, g2], **kw)
        sw.require_converged()
        return buckling_map(net, m.displacements(sw.states[0]), simple_shear(g1),
                            m.displacements(sw.states[1]), simple_shear(g2), model=m, n_grid=6).B_total

    near = B(0.01, 0.010001)
    assert near == pytest.approx(B(0.01, 0.010001, tol=1e-8), rel=1e-4)
    assert near == pytest.approx(B(0.01, 0.0101), rel=2e-3)  # B changes smoothly with the step
    assert near < 0.95  # not the affine 1
    with pytest.raises(ConvergenceError, match="strain increments"):
        B(0.01, 0.01 + 1e-10)


def test_step_tolerance_scales_with_the_increments():
    """Both ends of every increment are resolved to tol of it (the state at 0.01 of a
    0.01 → 0.010001 sweep solved to 1e-6 of μ·γ put B 4 % off)."""
    from semiflex.protocols.shear import step_tols

    np.testing.assert_allclose(step_tols(1e-6, [0.01]), [1e-6])  # from the reference: the whole strain
    np.testing.assert_allclose(step_tols(1e-6, [0.01, 0.02]), [5e-7, 5e-7])
    np.testing.assert_allclose(step_tols(1e-6, [0.01, 0.010001]), [1e-10 / 1.0001, 1e-10 / 1.0001])
    np.testing.assert_allclose(step_tols(1e-6, [0.01, -0.01, 0.03]), [1e-6, 1e-6, 1e-6])  # capped at tol
    np.testing.assert_allclose(step_tols(1e-6, [0.01, 0.02, 0.021]), [5e-7, 1e-6 / 21, 1e-6 / 21])
    np.testing.assert_allclose(step_tols(1e-6, [0.01], from_reference=False), [1e-6])  # strain of x0 unknown
    np.testing.assert_allclose(step_tols(1e-6, [0.01, 0.01]), [1e-6, 1e-6])  # a repeated strain: nothing to resolve


def test_zero_stretch_of_the_only_species_is_refused(sparse):
    """With no other species μ_eff = rel × its own μ only rescales the network: G ∝ rel
    (1.7e-8 pN/μm at rel = 1e-8 was reported, audit stop 36); there is no stretch-free modulus."""
    net, _, _ = sparse
    with pytest.raises(InputError, match="no other species"):
        zero_stretch_model(net, "actin")


def test_span_critical_strains(sparse):
    net, _, _ = sparse
    t = span_critical_strains(net)
    np.testing.assert_allclose(t.gamma_c, th.critical_buckling_strain(0.012, t.length))
    n = np.bincount(net.xl_filaments.ravel(), minlength=net.n_filaments)
    assert t.length.size <= (n - 1)[n >= 1].sum()
    assert t.length.sum() == pytest.approx(net.filament_lengths.sum(), rel=1e-9)
    # γ_c = 2π²(ℓ_b/ℓ)² (Sec. 5.3) by hand, and the fraction of spans that buckle below γ
    np.testing.assert_allclose(t.gamma_c, 2 * np.pi ** 2 * (0.012 / t.length) ** 2, rtol=1e-12)
    g = float(np.median(t.gamma_c))
    assert t.fraction_below(g) == pytest.approx(np.count_nonzero(t.gamma_c < g) / t.gamma_c.size)


def test_min_critical_strain_map(sparse):
    """Per grid box, the smallest γ_c of the spans whose midpoint lies in it, by a plain
    loop over spans with the box found by floor division of the wrapped midpoint."""
    net, _, _ = sparse
    t = span_critical_strains(net)
    n = 6
    m = min_critical_strain_map(net, n_grid=n)
    ny, nx = m.shape
    ref = np.full((ny, nx), np.inf)
    for (x, y), g in zip(t.midpoint, t.gamma_c):
        ix = min(int((x % net.box.Lx) / net.box.Lx * nx), nx - 1)
        iy = min(int((y % net.box.Ly) / net.box.Ly * ny), ny - 1)
        ref[iy, ix] = min(ref[iy, ix], g)
    np.testing.assert_array_equal(m, ref)
    assert np.isfinite(m).sum() > 0.5 * m.size


# ============================================================================ plots
@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_plots_smoke(tmp_path, composite):
    import matplotlib.figure

    from semiflex.viz.figures import save_figure
    from semiflex.viz.analysis import (plot_buckling_map, plot_displacement_field, plot_gamma_map,
                                        plot_map_correlation, plot_nonaffinity, plot_partition)

    net, m, lr = composite
    v = lr.nonaffine_per_strain
    p1 = nonaffinity_linear(net, v, label="all", pairs_per_bin=3000)
    p2 = nonaffinity_linear(net, v, species="actin", label="actin", pairs_per_bin=3000)
    gm = gamma_map(net, v, linear=True, species="actin")
    dm = length_density_map(net, "mt")
    figs = {
        "na": plot_nonaffinity([p1, p2]),
        "gm": plot_gamma_map(gm, net=net, overlay_species="mt"),
        "dm": plot_gamma_map(dm),
        "corr": plot_map_correlation(map_correlation(gm, dm, net.box)),
        "disp": plot_displacement_field(net, v, per_unit_strain=True, n_glyphs=100),
        "disp_f": plot_displacement_field(net, 0.01 * v, simple_shear(0.01), max_color_nodes=3000),
        "part": plot_partition(energy_partition_linear(net, v, model=m)),
        "bk": plot_buckling_map(buckling_map_linear(net, v, model=m)),
    }
    for name, fig in figs.items():
        assert isinstance(fig, matplotlib.figure.Figure)
        save_figure(fig, tmp_path / f"{name}.png", dpi=40)
        assert (tmp_path / f"{name}.png").stat().st_size > 500
    assert node_species_mask(net)[:, 1].sum() > 0


# ============================================================================ affine modulus
@pytest.mark.parametrize("S", [0.0, 0.5])
def test_affine_modulus_against_born(S):
    """G_affine from theory — (4.2) with the measured ℓ_c (isotropic), (5.7) (nematic) — against
    the exact affine modulus E_γγ/A of the same realised network (geometry only, no theory),
    at φ = 0 and π/4, where (5.7) predicts the angle dependence. Measured: within 3.2 %.
    Both sides without a factorisation (E_FF of one assembly; measure_shear reports the same
    G_born: test_protocols.py::test_partition_at_angle)."""
    from semiflex import Nematic
    from semiflex.affine import affine_modulus, l_c_theory, matrix_l_c
    from semiflex.box import shear_axes

    kw = {} if S == 0 else {"orientation": Nematic(S)}
    sp = Species.from_bending_length("a", 1.0, 0.012, Monodisperse(2.0), **kw)
    net, rep = build_network(NetworkSpec(Box.square(8.0), (sp,), (Density(L_over_lambda=15.0),), seed=3))
    m = EnergyModel(net)
    _, _, parts = m.second_derivatives_by_term(m.zeros(), np.eye(2))
    C_born = (sum(parts.values()) / m.area).reshape(2, 2, 2, 2)
    l_c = matrix_l_c(net, rep.to_dict())
    G_born, G_aff = {}, {}
    for phi in (0.0, np.pi / 4):
        t, n = shear_axes(phi, sp.orientation.director)
        dF = np.outer(t, n)
        G_born[phi] = float(np.einsum("ijkl,ij,kl->", C_born, dF, dF))
        G_aff[phi], formula = affine_modulus(net, l_c, phi)
        assert formula.startswith("(4.2)" if S == 0 else "(5.7)")
        assert G_aff[phi] == pytest.approx(G_born[phi], rel=0.05)
    if S > 0:  # the nematic anisotropy G(π/4)/G(0) = 1.30 (5.7) against 1.26 (Born)
        assert G_aff[np.pi / 4] / G_aff[0.0] == pytest.approx(G_born[np.pi / 4] / G_born[0.0], rel=0.05)
        assert G_born[np.pi / 4] / G_born[0.0] > 1.15
    assert rep.l_c == pytest.approx(l_c_theory(net)[0], rel=0.02)


@pytest.mark.parametrize("z0", [1.0 / 3.0, 0.7])
def test_collapse_exponent_recovers_a_known_exponent(z0):
    """Synthetic moduli that collapse exactly onto a sigmoid of L/λ with λ = ℓ_c(ℓ_c/ℓ_b)^z0 (five
    bending lengths, eight densities, 1 % noise): the scan finds z0 and its range contains it;
    a wrong exponent is rougher."""
    from semiflex.analysis.collapse import collapse_exponent, lambda_scaled

    rng = np.random.default_rng(3)
    Llc, lb = np.meshgrid(np.linspace(8.0, 25.0, 8), [0.04, 0.02, 0.01, 0.005, 0.0025])
    x = lambda_scaled(Llc.ravel(), lb.ravel(), z0)
    x = x / np.median(x)  # the crossover of the master curve inside the data
    y = x**2 / (x**2 + 1.0) * (1.0 + 0.01 * rng.standard_normal(x.size))
    fit = collapse_exponent(Llc.ravel(), lb.ravel(), y)
    assert abs(fit.z - z0) < 0.05 and fit.z_range[0] <= z0 <= fit.z_range[1]
    assert fit.misfit_at(z0 + 0.5) > 5 * fit.misfit_at(fit.z)
    with pytest.raises(InputError, match="two bending lengths"):
        collapse_exponent(Llc[0], np.full(8, 0.01), y[:8])
    with pytest.raises(InputError, match="positive"):
        collapse_exponent(Llc.ravel(), lb.ravel(), np.r_[0.0, y[1:]])


@pytest.mark.parametrize("q0", [1.0, 2.5])
def test_threshold_collapse_recovers_a_known_exponent(q0):
    """Synthetic moduli on one sigmoid of X = (ℓ_b/L)(L/ℓ_c − x*)^q0 with x* = 7.5 (five bending
    lengths, six densities just above x*, 1 % noise): the scan at the true x* finds q0; the λ form
    (x* = 0) needs another exponent, and its best misfit is worse; data below x* are refused."""
    from semiflex.analysis.collapse import collapse_exponent, threshold_collapse_exponent

    rng = np.random.default_rng(4)
    Llc, lb = np.meshgrid(np.linspace(9.0, 17.0, 6), [0.04, 0.02, 0.01, 0.005, 0.0025])
    a, b = Llc.ravel(), lb.ravel()
    x = b * (a - 7.5) ** q0
    x = x / np.median(x)
    y = x**2 / (x**2 + 1.0) * (1.0 + 0.01 * rng.standard_normal(x.size))
    fit = threshold_collapse_exponent(a, b, y, 7.5)
    assert abs(fit.z - q0) <= 0.15 and fit.z_range[0] <= q0 <= fit.z_range[1]
    assert "7.5" in fit.variable
    lam = collapse_exponent(a, b, y)
    assert lam.misfit_at(lam.z) > 3 * fit.misfit_at(fit.z)
    with pytest.raises(InputError, match="below every L/ℓ_c"):
        threshold_collapse_exponent(a, b, y, 9.5)


def test_nonaffinity_of_a_planar_field_in_3d_is_the_planar_one():
    """Γ(r) in 3D (the unsigned angle between deformed and affine pair vectors): nodes in the plane
    z = const of a 3D box with an in-plane field give the planar Γ(r), pair for pair, linear and
    finite; an out-of-plane field, which the planar measure cannot see, gives |Δu_z|/|r0| exactly."""
    from types import SimpleNamespace

    from semiflex.analysis.nonaffinity import angle_deviation, nonaffinity, nonaffinity_linear

    rng = np.random.default_rng(5)
    n, W = 400, 3.0
    X2 = rng.uniform(0, W, (n, 2))
    du2 = 0.05 * rng.standard_normal((n, 2))
    net2 = SimpleNamespace(box=Box(W, W), positions=X2, n_nodes=n)
    net3 = SimpleNamespace(box=Box(W, W, 1.3), positions=np.c_[X2, np.full(n, 0.65)], n_nodes=n)
    du3 = np.c_[du2, np.zeros(n)]
    kw = dict(l_c=0.2, edges=np.geomspace(0.02, 0.6, 7), pairs_per_bin=10**9, seed=1)
    p2, p3 = nonaffinity_linear(net2, du2, **kw), nonaffinity_linear(net3, du3, **kw)
    np.testing.assert_array_equal(p2.n_pairs, p3.n_pairs)
    np.testing.assert_allclose(p3.nonaffinity, p2.nonaffinity, rtol=1e-12)
    np.testing.assert_allclose(p3.r, p2.r, rtol=1e-14)
    F2, F3 = np.eye(2), np.eye(3)
    F2[0, 1] = F3[0, 1] = 0.02
    f2, f3 = nonaffinity(net2, 0.02 * du2, F2, **kw), nonaffinity(net3, 0.02 * du3, F3, **kw)
    np.testing.assert_allclose(f3.nonaffinity, f2.nonaffinity, rtol=1e-10)
    r0 = np.c_[rng.standard_normal((50, 2)), np.zeros(50)]
    w = np.c_[np.zeros((50, 2)), rng.standard_normal(50)]
    np.testing.assert_allclose(angle_deviation(r0, w, linear=True),
                               np.abs(w[:, 2]) / np.linalg.norm(r0, axis=1), rtol=1e-14)
