"""Tests of the network generator (semiflex.generate).

Independent references used here: an explicit per-edge-pair, per-image loop for the
crossings of periodic polylines (no cell list, no vectorisation); the closed forms of
the dissertation (A.15, A.16, 5.2) for the mean crosslink spacing of random networks;
hand-built filament sets whose crossings, clusters and windings are known by
construction; and geometric identities (a crosslink is one point of both filaments, a
chain node lies on its source filament, a straight segment's midpoint lies on the
polyline) for the discretised networks.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from semiflex import (Bidisperse, Box, InputError, Monodisperse, Nematic, NotRigidError, Species,
                      TruncatedExponential)
from semiflex import theory as th
from semiflex.generate import (CrosslinkSpec, Density, FilamentSet, NetworkSpec, build_network,
                            count_for_density, find_crossings, find_crossings_bruteforce,
                            network_from_filaments)

LB = 0.012


def mono(L=2.0, orientation=None, name="a", mu=1.0):
    kw = {} if orientation is None else {"orientation": orientation}
    return Species.from_bending_length(name, mu, LB, Monodisperse(L), **kw)


# ============================================================================ helpers
def reference_crossings(fs: FilamentSet):
    """Slow independent crossing list: every ordered edge pair, every image that can reach.

    Returns sorted tuples (fa, fb, sa, sb, sx, sy) with (fa, sa) < (fb, sb) and
    x_a(sa) = x_b(sb) + (sx, sy)·L; a filament and its own un-shifted copy are skipped.
    """
    L = fs.box.lengths
    ptr, V, va = fs.vertex_ptr, fs.vertices, fs.vertex_arc
    edges = [(f, k) for f in range(fs.n_filaments) for k in range(ptr[f], ptr[f + 1] - 1)]
    out = []
    for fa, ka in edges:
        pa, qa = V[ka], V[ka + 1]
        ra = qa - pa
        for fb, kb in edges:
            pb, qb = V[kb], V[kb + 1]
            lo = np.floor((np.minimum(pa, qa) - np.maximum(pb, qb)) / L).astype(int) - 1
            hi = np.ceil((np.maximum(pa, qa) - np.minimum(pb, qb)) / L).astype(int) + 1
            for sx in range(lo[0], hi[0] + 1):
                for sy in range(lo[1], hi[1] + 1):
                    if fa == fb and sx == 0 and sy == 0:
                        continue
                    b0 = pb + np.array([sx, sy]) * L
                    rb = qb - pb
                    den = ra[0] * rb[1] - ra[1] * rb[0]
                    if abs(den) < 1e-14 * np.hypot(*ra) * np.hypot(*rb):
                        continue
                    w = b0 - pa
                    ta = (w[0] * rb[1] - w[1] * rb[0]) / den
                    tb = (w[0] * ra[1] - w[1] * ra[0]) / den
                    if 0 <= ta < 1 and 0 <= tb < 1:
                        sa = va[ka] + ta * np.hypot(*ra)
                        sb = va[kb] + tb * np.hypot(*rb)
                        if (fa, sa) < (fb, sb):
                            out.append((fa, fb, sa, sb, sx, sy))
    return sorted(out)


def assert_same_crossings(a, b):
    a, b = a.canonical(), b.canonical()
    assert a.n == b.n
    np.testing.assert_array_equal(a.fa, b.fa)
    np.testing.assert_array_equal(a.fb, b.fb)
    np.testing.assert_array_equal(a.shift, b.shift)
    np.testing.assert_allclose(a.sa, b.sa, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.sb, b.sb, rtol=0, atol=1e-9)


def assert_matches_reference(c, fs):
    ref = reference_crossings(fs)
    c = c.canonical()
    assert c.n == len(ref)
    if ref:
        r = np.array(ref)
        np.testing.assert_array_equal(c.fa, r[:, 0].astype(int))
        np.testing.assert_array_equal(c.fb, r[:, 1].astype(int))
        np.testing.assert_allclose(c.sa, r[:, 2], atol=1e-9)
        np.testing.assert_allclose(c.sb, r[:, 3], atol=1e-9)
        np.testing.assert_array_equal(c.shift, r[:, 4:].astype(int))


def assert_points_coincide(c, fs):
    pa = fs.point_at(c.fa, c.sa)
    pb = fs.point_at(c.fb, c.sb) + c.shift * fs.box.lengths
    np.testing.assert_allclose(pa, pb, rtol=0, atol=1e-9)
    lengths = fs.lengths
    assert np.all(c.sa >= 0) and np.all(c.sa <= lengths[c.fa] + 1e-12)
    assert np.all(c.sb >= 0) and np.all(c.sb <= lengths[c.fb] + 1e-12)


def random_straight(box, n, lmin, lmax, seed):
    rng = np.random.default_rng(seed)
    return FilamentSet.straight(box, rng.uniform(0, 1, (n, 2)) * box.lengths,
                                rng.uniform(0, 2 * np.pi, n), rng.uniform(lmin, lmax, n),
                                np.zeros(n, int))


def random_polylines(box, n, nv, step, seed, turn=0.6):
    """Random-walk polylines with nv vertices; first vertex in the box, rest unwrapped."""
    rng = np.random.default_rng(seed)
    ptr, V = [0], []
    for _ in range(n):
        p = rng.uniform(0, 1, 2) * box.lengths
        V.append(p)
        a = rng.uniform(0, 2 * np.pi)
        for _ in range(nv - 1):
            a += rng.normal(0, turn)
            p = p + step * np.array([np.cos(a), np.sin(a)])
            V.append(p)
        ptr.append(len(V))
    return FilamentSet(box, np.array(ptr), np.array(V), np.zeros(n, int))


def lattice_set():
    """Filaments with round coordinates: crossings exactly on cell lines and cell corners."""
    box = Box(8.0, 6.0)
    segs = []
    for y in (1.0, 2.0, 3.0, 4.5):
        segs.append(((0.5, y), (7.5, y)))  # horizontal, left to right
    for x in (2.0, 4.0, 6.0):
        segs.append(((x, 5.5), (x, 0.5)))  # vertical, downwards
    segs += [((0.0, 0.0), (6.0, 6.0)),  # diagonals through lattice corners, both senses
             ((6.0, 0.0), (0.0, 6.0)),
             ((7.0, 5.0), (2.0, 0.0)),
             ((1.0, 1.0), (9.0, 5.0)),  # leaves the box
             ((4.0, 2.5), (-2.0, 2.5))]  # horizontal, right to left, leaves the box
    V = np.array([v for s in segs for v in s], float)
    return FilamentSet(box, np.arange(0, V.shape[0] + 1, 2), V, np.zeros(len(segs), int))


# ============================================================================ crossings
STRAIGHT_CASES = [
    (Box.square(5.0), 60, 0.3, 2.0, 0),
    (Box(4.0, 1.3), 30, 0.2, 3.5, 1),  # non-square, filaments longer than the box in y and x
    (Box(1.0, 2.7), 25, 0.5, 6.0, 2),  # much longer than the box: repeated crossings of a pair
]


@pytest.mark.parametrize("box,n,lmin,lmax,seed", STRAIGHT_CASES)
@pytest.mark.parametrize("cell_size", [None, 0.13, 0.5, 1.1, 50.0])
def test_crossings_straight_match_bruteforce(box, n, lmin, lmax, seed, cell_size):
    fs = random_straight(box, n, lmin, lmax, seed)
    c = find_crossings(fs, cell_size=cell_size)
    assert_same_crossings(c, find_crossings_bruteforce(fs))
    assert_points_coincide(c, fs)


@pytest.mark.parametrize("box,n,lmin,lmax,seed", STRAIGHT_CASES)
def test_crossings_straight_match_independent_loop(box, n, lmin, lmax, seed):
    fs = random_straight(box, n, lmin, lmax, seed)
    c = find_crossings(fs)
    assert_matches_reference(c, fs)
    assert_matches_reference(find_crossings_bruteforce(fs), fs)
    if lmax > max(box.Lx, box.Ly):
        # some pair must cross more than once (through different images)
        cc = c.canonical()
        pairs = cc.fa * n + cc.fb
        assert np.unique(pairs).size < pairs.size


POLY_CASES = [
    (Box(2.0, 1.5), 10, 6, 0.8, 0),
    (Box(1.0, 1.0), 3, 12, 0.7, 1),  # each filament several box lengths long
    (Box(3.0, 1.2), 8, 5, 0.9, 2),
]


@pytest.mark.parametrize("box,n,nv,step,seed", POLY_CASES)
@pytest.mark.parametrize("cell_size", [None, 0.11, 0.45, 10.0])
def test_crossings_polylines_match_bruteforce(box, n, nv, step, seed, cell_size):
    fs = random_polylines(box, n, nv, step, seed)
    c = find_crossings(fs, cell_size=cell_size)
    assert_same_crossings(c, find_crossings_bruteforce(fs))
    assert_points_coincide(c, fs)


@pytest.mark.parametrize("box,n,nv,step,seed", POLY_CASES)
def test_crossings_polylines_match_independent_loop(box, n, nv, step, seed):
    fs = random_polylines(box, n, nv, step, seed)
    c = find_crossings(fs)
    assert_matches_reference(c, fs)
    assert_matches_reference(find_crossings_bruteforce(fs), fs)
    # the sets are long enough that filaments cross their own periodic images
    self_x = c.fa == c.fb
    assert self_x.any()
    assert np.all(np.any(c.shift[self_x] != 0, axis=1))


@pytest.mark.parametrize("cell_size", [None, 0.5, 1.0, 2.0, 3.0, 7.0])
def test_crossings_on_cell_boundaries(cell_size):
    """Round coordinates put crossings exactly on grid lines/corners of the cell list."""
    fs = lattice_set()
    c = find_crossings(fs, cell_size=cell_size)
    assert_matches_reference(c, fs)
    assert_same_crossings(c, find_crossings_bruteforce(fs))
    assert_points_coincide(c, fs)


def test_two_filament_crossing_exact():
    """An X of two segments crossing at a point known by construction."""
    box = Box(10.0, 10.0)
    fs = FilamentSet(box, np.array([0, 2, 4]), np.array([[4, 4], [6, 6], [6, 4], [4, 6.0]]),
                     np.zeros(2, int))
    for cs in (None, 1.0, 2.5, 5.0):
        c = find_crossings(fs, cell_size=cs).canonical()
        assert c.n == 1
        np.testing.assert_allclose([c.sa[0], c.sb[0]], [np.sqrt(2), np.sqrt(2)])
        np.testing.assert_array_equal(c.shift, [[0, 0]])


def test_crossing_through_box_edge_shift():
    """A filament leaving the box meets another one in the neighbouring image."""
    box = Box(4.0, 3.0)
    # a: from (3.5, 1) to (5.5, 1) (unwrapped); b: vertical at x = 0.5 from y=0.2 to 2.2
    fs = FilamentSet(box, np.array([0, 2, 4]), np.array([[3.5, 1.0], [5.5, 1.0], [0.5, 0.2], [0.5, 2.2]]),
                     np.zeros(2, int))
    c = find_crossings(fs).canonical()
    assert c.n == 1
    assert (c.fa[0], c.fb[0]) == (0, 1)
    np.testing.assert_allclose([c.sa[0], c.sb[0]], [1.0, 0.8])
    np.testing.assert_array_equal(c.shift[0], [1, 0])  # x_a = x_b + (Lx, 0)


# ============================================================================ ℓ_c vs theory
def lc_theory(sp: Species, rho: float) -> float:
    S = sp.orientation.order_parameter
    if S > 0:
        return th.lc_nematic(rho, sp.lengths.L, S)
    if isinstance(sp.lengths, Monodisperse):
        return th.lc_monodisperse(rho, sp.lengths.L)
    return th.lc_polydisperse(rho, sp.lengths)


def rho_target(sp: Species, target: float) -> float:
    S = sp.orientation.order_parameter
    if S > 0:
        return th.rho_for_L_over_lc(target, L=sp.lengths.L, S=S)
    if isinstance(sp.lengths, Monodisperse):
        return th.rho_for_L_over_lc(target, L=sp.lengths.L)
    return th.rho_for_L_over_lc(target, dist=sp.lengths)


def spacing_from_table(c, n_filaments):
    """ℓ_c = Σ(last − first) / Σ(n − 1) over filaments with n ≥ 2 crossings (A.9), by loop."""
    arcs = [[] for _ in range(n_filaments)]
    for fa, fb, sa, sb in zip(c.fa, c.fb, c.sa, c.sb):
        arcs[fa].append(sa)
        arcs[fb].append(sb)
    tot, pairs = 0.0, 0
    for a in arcs:
        if len(a) >= 2:
            tot += max(a) - min(a)
            pairs += len(a) - 1
    return tot / pairs


# (label, species, target L/ℓc, filaments per network, networks). The sizes keep the
# seed-to-seed standard error of the mean ℓc at ≤ 0.6 % (measured with 40 seeds × 2000
# filaments: 0.1-0.3 %), so the 2 % tolerance is ≥ 3σ.
LC_CASES = [
    ("mono L/lc=10", mono(), 10.0, 3000, 8),
    ("mono L/lc=25", mono(), 25.0, 1500, 6),
    ("mono L/lc=50", mono(), 50.0, 1200, 6),
    ("bidisperse r=5 phi_l=0.3",
     Species.from_bending_length("b", 1.0, LB, Bidisperse(1.0, 5.0, long_length_fraction=0.3)), 20.0, 1500, 6),
    pytest.param("exponential mean 2 cutoff 0.5",
                 Species.from_bending_length("e", 1.0, LB, TruncatedExponential(2.0, 0.5)), 20.0, 3000, 8,
                 marks=pytest.mark.slow),  # 8 s each: long checks (README), run by .ci/run
    pytest.param("nematic S=0.7", mono(orientation=Nematic(0.7, director=0.3)), 20.0, 3000, 8,
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize("label,sp,target,N,nseeds", LC_CASES,
                         ids=[c.values[0] if hasattr(c, "values") else c[0] for c in LC_CASES])
def test_measured_lc_matches_theory(label, sp, target, N, nseeds):
    """rep.l_c counts every crossing (also of filaments later pruned), as the Poisson theory does."""
    rho = rho_target(sp, target)
    box = Box.square(np.sqrt(N / rho))
    rho_actual = N / box.area
    seeds = range(nseeds)
    lcs = []
    for s in seeds:
        _, rep = build_network(NetworkSpec(box, (sp,), (Density(count=N),), seed=s))
        assert rep.n_placed == N
        lcs.append(rep.l_c)
    expected = lc_theory(sp, rho_actual)
    assert np.mean(lcs) == pytest.approx(expected, rel=0.02), (label, np.mean(lcs), expected)


def test_report_lc_is_all_crossings_before_min_spacing():
    sp = mono()
    box = Box(9.0, 7.0)
    spec = NetworkSpec(box, (sp,), (Density(L_over_lc=12),), seed=4)
    net, rep = build_network(spec)
    # recompute from the full crossing table of the placed filaments (independent loop)
    c = find_crossings_bruteforce(net.source)
    assert rep.n_crossings == c.n
    assert rep.l_c == pytest.approx(spacing_from_table(c, net.source.n_filaments), rel=1e-12)
    # with a minimum spacing the reported l_c is unchanged (measured before the rule) ...
    spec2 = NetworkSpec(box, (sp,), (Density(L_over_lc=12),), crosslinks=CrosslinkSpec(min_spacing=0.15), seed=4)
    net2, rep2 = build_network(spec2)
    assert rep2.l_c == pytest.approx(rep.l_c, rel=1e-12)
    assert rep2.removed["crosslinks_min_spacing"] > 0
    # ... while the load-bearing spacing grows
    assert rep2.l_c_network > rep.l_c_network


# ============================================================================ nematic order
@pytest.mark.parametrize("S,director", [(0.3, 0.4), (0.7, -1.0), (0.9, 2.5)])
def test_nematic_order_measured(S, director):
    sp = mono(orientation=Nematic(S, director=director))
    N = 8000
    rho = th.rho_for_L_over_lc(12.0, L=2.0, S=S)
    box = Box(np.sqrt(N / rho) * 1.25, np.sqrt(N / rho) / 1.25)
    net, rep = build_network(NetworkSpec(box, (sp,), (Density(count=N),), seed=11))
    assert abs(rep.S_measured - S) < 0.02
    S2, d2 = th.nematic_order(net.source.orientations())
    assert S2 == pytest.approx(rep.S_measured, abs=1e-12)
    dd = (d2 - director + np.pi / 2) % np.pi - np.pi / 2  # director is defined modulo π
    assert abs(dd) < 0.05


# ============================================================================ density solving
@pytest.mark.parametrize("sp,target", [
    (mono(), 10.0),
    (mono(), 30.0),
    (Species.from_bending_length("e", 1.0, LB, TruncatedExponential(2.0, 0.5)), 15.0),
    (mono(orientation=Nematic(0.6)), 15.0),
])
@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # the exponential tail passes the box side
def test_density_L_over_lc(sp, target):
    box = Box(12.0, 10.0)
    got = []
    for seed in range(3):
        _, rep = build_network(NetworkSpec(box, (sp,), (Density(L_over_lc=target),), seed=seed))
        got.append(rep.mean_length / rep.l_c)
    assert np.mean(got) == pytest.approx(target, rel=0.03)


@pytest.mark.parametrize("target,z", [(4.0, 1 / 3), (10.0, 1 / 3), (6.0, 0.5)])
def test_density_L_over_lambda(target, z):
    sp = mono()
    box = Box.square(12.0)
    got = []
    for seed in range(3):
        _, rep = build_network(NetworkSpec(box, (sp,), (Density(L_over_lambda=target, z=z),), seed=seed))
        lam = rep.l_c * (rep.l_c / sp.l_b) ** z
        got.append(2.0 / lam)
    assert np.mean(got) == pytest.approx(target, rel=0.04)


@pytest.mark.parametrize("na", [1234.4, 1234.6, 801.0])
def test_density_number_density(na):
    box = Box(8.0, 5.5)
    rho = na / box.area
    sp = mono()
    _, rep = build_network(NetworkSpec(box, (sp,), (Density(number_density=rho),), seed=0))
    assert rep.n_placed == int(np.floor(na + 0.5))
    assert count_for_density(sp, Density(count=77), box) == 77


def test_two_species_counts():
    a = mono(name="actin")
    m = Species.from_bending_length("mt", 10.0, 0.5, Monodisperse(4.0))
    box = Box.square(10.0)
    net, rep = build_network(NetworkSpec(box, (a, m), (Density(count=700), Density(count=150)), seed=2))
    assert rep.n_placed == 850
    assert np.bincount(net.source.species).tolist() == [700, 150]
    assert sum(rep.counts_by_species.values()) == net.n_filaments
    np.testing.assert_allclose(net.source.lengths[net.source.species == 1], 4.0, rtol=1e-12)


# ============================================================================ determinism
ARRAYS = ("positions", "filament_ptr", "filament_nodes", "filament_arc", "filament_species",
          "filament_source", "xl_filaments", "xl_arc", "xl_shift", "xl_node", "xl_segments",
          "xl_frac", "xl_k")


@pytest.mark.parametrize("mode", ["pin", "spring"])
@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # the exponential tail passes the box side
def test_same_seed_bit_identical(mode):
    sp = Species.from_bending_length("e", 1.0, LB, TruncatedExponential(2.0, 0.5), Nematic(0.4))
    xl = CrosslinkSpec(mode=mode, k=5.0) if mode == "spring" else CrosslinkSpec(min_spacing=0.05)
    spec = NetworkSpec(Box(9.0, 8.0), (sp,), (Density(count=600),), crosslinks=xl, max_segment=0.2, seed=123)
    n1, r1 = build_network(spec)
    n2, r2 = build_network(spec)
    for name in ARRAYS:
        a, b = getattr(n1, name), getattr(n2, name)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert n1.source.vertices.tobytes() == n2.source.vertices.tobytes()
    assert r1.to_dict() == r2.to_dict()
    n3, _ = build_network(NetworkSpec(Box(9.0, 8.0), (sp,), (Density(count=600),), crosslinks=xl,
                                      max_segment=0.2, seed=124))
    assert not np.array_equal(n1.source.vertices, n3.source.vertices)
    assert n1.positions.shape != n3.positions.shape or not np.array_equal(n1.positions, n3.positions)


def test_explicit_rng_overrides_seed():
    spec = NetworkSpec(Box.square(8.0), (mono(),), (Density(count=500),), seed=1)
    a, _ = build_network(spec, rng=np.random.default_rng(99))
    b, _ = build_network(NetworkSpec(Box.square(8.0), (mono(),), (Density(count=500),), seed=99))
    assert a.positions.tobytes() == b.positions.tobytes()


# ============================================================================ pruning
def chain_xl_counts(net):
    return np.bincount(net.xl_filaments.ravel(), minlength=net.n_filaments)


class _ChainTable:
    """The network's crosslinks as a crossing table on chain indices."""

    def __init__(self, net):
        self.fa, self.fb = net.xl_filaments[:, 0], net.xl_filaments[:, 1]
        self.sa, self.sb = net.xl_arc[:, 0], net.xl_arc[:, 1]


def check_chains(net):
    """≥ 2 crosslinks per chain, chains run from first to last crosslink, one cluster."""
    assert np.all(chain_xl_counts(net) >= 2)
    ptr, arc = net.filament_ptr, net.filament_arc
    f = net.xl_filaments.ravel()
    s = net.xl_arc.ravel()
    lo = np.full(net.n_filaments, np.inf)
    hi = np.full(net.n_filaments, -np.inf)
    np.minimum.at(lo, f, s)
    np.maximum.at(hi, f, s)
    np.testing.assert_allclose(arc[ptr[:-1]], lo, atol=1e-12)
    np.testing.assert_allclose(arc[ptr[1:] - 1], hi, atol=1e-12)
    # arcs increase along every chain
    same = np.repeat(np.arange(net.n_filaments), np.diff(ptr))
    d = np.diff(arc)[same[1:] == same[:-1]]
    assert np.all(d >= 0)
    # the kept network is one connected cluster
    n = net.n_filaments
    g = coo_matrix((np.ones(net.n_crosslinks), (net.xl_filaments[:, 0], net.xl_filaments[:, 1])), shape=(n, n))
    ncomp, _ = connected_components(g, directed=False)
    assert ncomp == 1
    if net.crosslink_mode == "pin":
        xl_nodes = set(net.xl_node.tolist())
        assert all(int(net.filament_nodes[p]) in xl_nodes for p in ptr[:-1])
        assert all(int(net.filament_nodes[p - 1]) in xl_nodes for p in ptr[1:])


def test_pruned_network_structure():
    sp = mono()
    net, rep = build_network(NetworkSpec(Box(11.0, 9.0), (sp,), (Density(L_over_lc=7.0),), seed=5))
    check_chains(net)
    net.validate()
    rem = rep.removed
    assert rem["filaments_lt2_crosslinks"] > 0  # at this density some filaments are dangling
    assert net.n_filaments == rep.n_placed - rem["filaments_lt2_crosslinks"] - rem["filaments_nonspanning"]
    assert net.n_crosslinks == (rep.n_crossings - rem["crosslinks_forbidden_pair"]
                                - rem["crosslinks_min_spacing"] - rem["crosslinks_pruned"])
    # every filament of the source with < 2 crossings is absent from the network
    c = find_crossings(net.source)
    deg = np.bincount(np.concatenate([c.fa, c.fb]), minlength=rep.n_placed)
    assert not np.any(np.isin(net.filament_source, np.flatnonzero(deg < 2)))
    assert rep.crosslinks_per_filament == pytest.approx(chain_xl_counts(net).mean(), rel=1e-12)
    # l_c_network: the same A.9 spacing, over the crosslinks of the kept network only
    assert rep.l_c_network == pytest.approx(
        spacing_from_table(_ChainTable(net), net.n_filaments), rel=1e-12)
    # dangling length: placed length of kept filaments minus their load-bearing length
    kept = net.source.lengths[net.filament_source].sum()
    assert rep.dangling_length_removed == pytest.approx(kept - net.filament_lengths.sum(), rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_below_percolation_raises(seed):
    sp = mono()
    spec = NetworkSpec(Box.square(20.0), (sp,), (Density(L_over_lc=4.0),), seed=seed)
    with pytest.raises(NotRigidError, match="percolation"):
        build_network(spec)


def _fs(box, segs):
    V = np.array([v for s in segs for v in s], float)
    return FilamentSet(box, np.arange(0, V.shape[0] + 1, 2), V, np.zeros(len(segs), int))


def tilted_grid():
    """3 + 3 filaments longer than the 10 × 10 box, slightly tilted (no filament overlaps
    its own image), wrapping in x resp. y: a cluster that spans both ways."""
    return ([((0.3, y), (10.9, y + 0.3)) for y in (0.5, 1.25, 2.0)]
            + [((x, 0.2), (x + 0.3, 10.9)) for x in (0.6, 1.4, 2.1)])


@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # box-spanning hand-made lines
def test_small_cluster_and_dangling_filaments_removed():
    box = Box.square(10.0)
    grid = tilted_grid()
    small = [((4.0, 5.0), (7.0, 5.0)), ((4.0, 6.0), (7.0, 6.0)),
             ((5.0, 4.0), (5.0, 7.0)), ((6.0, 4.0), (6.0, 7.0))]
    loose = [((3.0, 0.0), (3.0, 0.9)),  # one crossing (with y = 0.5)
             ((8.0, 8.5), (9.0, 9.0))]  # none
    fs = _fs(box, grid + small + loose)
    net, rep = network_from_filaments(fs, (mono(),))
    # grid: a horizontal (x in [0.3, 10.9]) passes the first vertical twice (images 0, 1),
    # the others once; a vertical passes the first horizontal twice, the others once. A pair
    # meets n(h)·n(v) times, so the grid has (2+1+1)·(2+1+1) = 16 crossings.
    assert rep.n_crossings == 16 + 4 + 1
    assert rep.removed["filaments_lt2_crosslinks"] == 2
    assert rep.removed["filaments_nonspanning"] == 4
    assert rep.removed["clusters_nonspanning"] == 1
    assert rep.removed["crosslinks_pruned"] == 5
    assert sorted(net.filament_source.tolist()) == list(range(6))
    assert net.n_crosslinks == 16
    check_chains(net)
    net.validate()


@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # box-spanning hand-made lines
def test_cluster_wrapping_one_direction_is_not_rigid():
    box = Box.square(10.0)
    segs = ([((0.3, y), (10.9, y + 0.2)) for y in (1.0, 2.0)]  # wrap in x
            + [((x, 0.5), (x, 2.5)) for x in (0.5, 5.0)])
    with pytest.raises(NotRigidError, match="percolation"):
        network_from_filaments(_fs(box, segs), (mono(),))
    # adding two vertical filaments that wrap in y makes it span both ways
    segs += [((x, 0.4), (x + 0.2, 11.4)) for x in (3.0, 7.0)]  # wrap in y, cross y ≈ 1 twice
    net, rep = network_from_filaments(_fs(box, segs), (mono(),))
    assert rep.removed["clusters_nonspanning"] == 0
    net.validate()


@pytest.mark.parametrize("seed", range(6))
def test_connected_components_match_csgraph(seed):
    """The numpy component labelling used by pruning (kept off scipy.sparse.csgraph for
    start-up) against csgraph: the same partition and the same numbering, on random graphs
    with isolated nodes, self-loops, repeated edges and long chains numbered backwards."""
    from semiflex.generate.prune import connected_components as cc

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    m = int(rng.integers(0, 2 * n))
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    if seed % 2:  # a chain through a random permutation, the worst order for root hooking
        perm = rng.permutation(n)
        a, b = np.concatenate([a, perm[:-1]]), np.concatenate([b, perm[1:]])
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    ncomp_ref, lab_ref = connected_components(g, directed=False)
    ncomp, lab = cc(n, a, b)
    assert ncomp == ncomp_ref
    np.testing.assert_array_equal(lab, lab_ref)


def _spanning_reference(c, alive):
    """spanning_cluster as it was written on scipy.sparse.csgraph (BFS tree, winding rank)."""
    from scipy.sparse.csgraph import breadth_first_order

    n, D = alive.size, c.shift.shape[1]
    keep = np.zeros(n, bool)
    g = coo_matrix((np.ones(c.n), (c.fa, c.fb)), shape=(n, n)).tocsr()
    ncomp, label = connected_components(g, directed=False)
    sizes = np.bincount(label[alive], minlength=ncomp)
    for comp in np.argsort(-sizes):
        if sizes[comp] == 0:
            break
        root = int(np.flatnonzero((label == comp) & alive)[0])
        order, pred = breadth_first_order(g + g.T, root, directed=False, return_predecessors=True)
        off = np.zeros((n, D), np.int64)
        for ch in order[1:]:  # parents precede children; the shift of one crossing of the pair
            pa = pred[ch]
            k = np.flatnonzero((c.fa == pa) & (c.fb == ch))
            off[ch] = off[pa] + c.shift[k[0]] if k.size else off[pa] - c.shift[
                np.flatnonzero((c.fa == ch) & (c.fb == pa))[0]]
        inc = label[c.fa] == comp
        cyc = (off[c.fa[inc]] + c.shift[inc] - off[c.fb[inc]]).astype(float)
        if cyc.size and np.linalg.matrix_rank(cyc.T @ cyc) == D:
            keep[order] = True
            break
    return keep, int(np.sum(sizes > 0)) - (1 if keep.any() else 0)


@pytest.mark.parametrize("seed", range(16))
def test_spanning_cluster_matches_a_csgraph_reference(seed):
    """Random crossing tables (random image shifts, 2D and 3D, several clusters) give the same
    spanning cluster and the same count of dropped clusters as the csgraph implementation."""
    from semiflex.generate.crossings import Crossings
    from semiflex.generate.prune import spanning_cluster

    rng = np.random.default_rng(100 + seed)
    D = 2 + seed % 2
    n = int(rng.integers(5, 80))
    m = int(rng.integers(1, 3 * n))
    fa, fb = rng.integers(0, n, m), rng.integers(0, n, m)
    # shifts from hidden image offsets (tree-consistent) plus a few winding crossings, so that
    # clusters wrap in 0, 1, …, D directions
    hidden = rng.integers(-2, 3, size=(n, D))
    shift = hidden[fb] - hidden[fa]
    wind = rng.choice(m, size=min(m, seed % 4 + 1), replace=False)
    shift[wind, rng.integers(0, D, wind.size)] += rng.choice([-1, 1], wind.size)
    shift = shift.astype(np.int64)
    c = Crossings(fa, fb, rng.random(m), rng.random(m), shift)
    alive = np.zeros(n, bool)
    alive[fa] = alive[fb] = True
    keep, dropped = spanning_cluster(c, alive)
    keep_ref, dropped_ref = _spanning_reference(c, alive)
    np.testing.assert_array_equal(keep, keep_ref)
    assert dropped == dropped_ref


@pytest.mark.parametrize("dmin", [0.05, 0.2])
def test_min_spacing(dmin):
    sp = mono()
    spec = NetworkSpec(Box.square(10.0), (sp,), (Density(L_over_lc=15.0),),
                       crosslinks=CrosslinkSpec(min_spacing=dmin), seed=3)
    net, rep = build_network(spec)
    assert rep.removed["crosslinks_min_spacing"] > 0
    f, s = net.crosslink_arcs_by_filament()
    gaps = np.diff(s)[f[1:] == f[:-1]]
    assert gaps.min() >= dmin
    check_chains(net)
    net.validate()
    assert net.n_crosslinks == (rep.n_crossings - rep.removed["crosslinks_forbidden_pair"]
                                - rep.removed["crosslinks_min_spacing"] - rep.removed["crosslinks_pruned"])


def _triangles(n_tri, d=0.004):
    """n_tri independent triples of filaments (a, b, c) whose three crossings lie within d
    of each other and are ordered cyclically: Y < X on a, Z < Y on b, X < Z on c."""
    t = np.arange(n_tri)
    a, b, cc = 3 * t, 3 * t + 1, 3 * t + 2
    base = 1.0 + 0.0 * t
    # X = (a, c), Y = (a, b), Z = (b, c)
    fa = np.concatenate([a, a, b])
    fb = np.concatenate([cc, b, cc])
    sa = np.concatenate([base, base - 0.25 * d, base])           # X on a, Y on a, Z on b
    sb = np.concatenate([base, base + 0.25 * d, base + 0.25 * d])  # X on c, Y on b, Z on c
    from semiflex.generate import Crossings
    return Crossings(fa, fb, sa, sb, np.zeros((3 * n_tri, 2), np.int64))


def test_min_spacing_cyclic_triangles_fast():
    """Mutually close crossings in a cycle (tiny triangles, frequent in dense networks)
    stall the "drop the later one" rule; breaking one cycle per pass is O(N²)."""
    import time

    from semiflex.generate.prune import enforce_min_spacing, entries

    n_tri = 6000
    c = _triangles(n_tri)
    t0 = time.perf_counter()
    kept, ndrop = enforce_min_spacing(c, 0.01)
    dt = time.perf_counter() - t0
    assert ndrop == 2 * n_tri  # each triangle keeps exactly one crosslink
    assert np.all(np.bincount(kept.fa // 3, minlength=n_tri) == 1)
    f, s, _ = entries(kept)
    assert not np.any((f[1:] == f[:-1]) & (np.diff(s) < 0.01))
    assert dt < 1.0, f"min-spacing rule took {dt:.2f} s for {c.n} crossings"


def test_forbidden_species_pair():
    actin = mono(name="actin", L=1.5)
    mt = Species.from_bending_length("mt", 10.0, 0.5, Monodisperse(3.0))
    spec = NetworkSpec(Box.square(7.0), (actin, mt), (Density(count=250), Density(count=120)),
                       crosslinks=CrosslinkSpec(forbidden=(("mt", "mt"),)), seed=8)
    net, rep = build_network(spec)
    sp = net.filament_species[net.xl_filaments]
    assert not np.any((sp[:, 0] == 1) & (sp[:, 1] == 1))
    assert np.any((sp[:, 0] == 1) | (sp[:, 1] == 1))  # mt still crosslinks to actin
    c = find_crossings_bruteforce(net.source)
    ss = net.source.species
    n_mm = int(np.sum((ss[c.fa] == 1) & (ss[c.fb] == 1)))
    assert n_mm > 0
    assert rep.removed["crosslinks_forbidden_pair"] == n_mm
    net.validate()


# ============================================================================ discretisation
def node_positions_on_source(net):
    """Every chain node lies on its source filament at its arc (modulo the box)."""
    fil = np.repeat(np.arange(net.n_filaments), np.diff(net.filament_ptr))
    p = net.source.point_at(net.filament_source[fil], net.filament_arc)
    gap = net.box.minimum_image(net.positions[net.filament_nodes] - p)
    return np.abs(gap).max()


@pytest.mark.parametrize("h", [0.3, 0.05])
@pytest.mark.parametrize("mode", ["pin", "spring"])
def test_max_segment(h, mode):
    xl = CrosslinkSpec(mode=mode, k=20.0) if mode == "spring" else CrosslinkSpec()
    spec = NetworkSpec(Box(10.0, 8.0), (mono(),), (Density(L_over_lc=12.0),), crosslinks=xl,
                       max_segment=h, interior_nodes=0, seed=6)
    net, _ = build_network(spec)
    _, d0, _ = net.segments
    seg = np.hypot(d0[:, 0], d0[:, 1])
    assert seg.max() <= h + 1e-12
    assert seg.min() > 0
    # total segment length equals the load-bearing length
    assert seg.sum() == pytest.approx(net.filament_lengths.sum(), rel=1e-10)
    assert node_positions_on_source(net) < 1e-9
    net.validate()
    check_chains(net)


@pytest.mark.parametrize("k", [0, 1, 3])
def test_interior_nodes(k):
    spec = NetworkSpec(Box(10.0, 8.0), (mono(),), (Density(L_over_lc=12.0),), interior_nodes=k, seed=6,
                       max_segment_lb=0)  # interior_nodes alone (the ℓ_b rule off)
    net, _ = build_network(spec)
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[net.xl_node] = True
    assert np.all(net.xl_node >= 0)
    ptr = net.filament_ptr
    n_spans = 0
    for i in range(net.n_filaments):
        flags = is_xl[net.filament_nodes[ptr[i]:ptr[i + 1]]]
        pos = np.flatnonzero(flags)
        between = np.diff(pos) - 1  # non-crosslink nodes between consecutive crosslinks
        assert np.all(between >= k)
        if k == 0:
            assert np.all(between == 0)
        n_spans += between.size
    assert n_spans == 2 * net.n_crosslinks - net.n_filaments
    assert node_positions_on_source(net) < 1e-9
    # pins: the crosslink node is one point of both filaments
    pa = net.source.point_at(net.filament_source[net.xl_filaments[:, 0]], net.xl_arc[:, 0])
    pb = net.source.point_at(net.filament_source[net.xl_filaments[:, 1]], net.xl_arc[:, 1])
    np.testing.assert_allclose(pa, pb + net.xl_shift * net.box.lengths, atol=1e-9)
    np.testing.assert_allclose(net.box.minimum_image(net.positions[net.xl_node] - pa), 0, atol=1e-9)
    net.validate()


def _span_lengths_and_elements(net):
    """(length μm, elements) of every crosslink-to-crosslink span (pins), from the nodes' arcs."""
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[net.xl_node] = True
    d, n = [], []
    for i in range(net.n_filaments):
        lo, hi = net.filament_ptr[i], net.filament_ptr[i + 1]
        k = np.flatnonzero(is_xl[net.filament_nodes[lo:hi]])
        d.append(np.diff(net.filament_arc[lo:hi][k]))
        n.append(np.diff(k))
    return np.concatenate(d), np.concatenate(n)


def _lb_rule(d, h, nmin, nmax, min_spacing=0.003):
    """Elements of the ℓ_b rule written out: ≤ h each, at least nmin where none is shorter
    than h/8 (nor than 1e-3 μm, nor than the pins' min_spacing), at most nmax."""
    floor = max(h / 8, 1e-3, min_spacing)
    return np.minimum(np.maximum(np.ceil(d / h), np.minimum(nmin, np.floor(d / floor))), nmax)


@pytest.mark.parametrize("kw, elements", [
    ({}, lambda d: _lb_rule(d, LB, 4, 12)),  # the default: elements ≤ ℓ_b, 4–12 per span, none < ℓ_b/8
    (dict(min_elements_lb=1), lambda d: np.minimum(np.ceil(d / LB), 12)),  # the default before stop 37
    (dict(max_segment_lb=2.5, max_elements_lb=4), lambda d: _lb_rule(d, 2.5 * LB, 4, 4)),
    (dict(interior_nodes=2), lambda d: np.maximum(3, _lb_rule(d, LB, 4, 12))),
    (dict(max_segment=0.02, max_elements_lb=3),  # max_segment is not capped
     lambda d: np.maximum(np.ceil(d / 0.02), _lb_rule(d, LB, 4, 3))),
])
def test_bending_length_rule(kw, elements):
    spec = NetworkSpec(Box(8.0, 7.0), (mono(),), (Density(L_over_lc=12.0),), seed=6, **kw)
    net, _ = build_network(spec)
    d, n = _span_lengths_and_elements(net)
    # every branch of the rule occurs: spans above 12 ℓ_b, and below 4 × 3 nm (the pins' min_spacing,
    # here above ℓ_b/8), where the minimum of 4 gives way to that floor
    assert d.size > 100 and (d > 12 * LB).any() and (d < 0.012).sum() > 10
    np.testing.assert_array_equal(n, elements(d))
    assert net.meta["discretization"] == {"max_segment": kw.get("max_segment"),
                                          "interior_nodes": kw.get("interior_nodes", 0),
                                          "max_segment_lb": kw.get("max_segment_lb", 1.0),
                                          "max_elements_lb": kw.get("max_elements_lb", 12),
                                          "min_elements_lb": kw.get("min_elements_lb", 4)}
    net.validate()
    # the size estimate is an upper bound of what was built
    assert spec.size_estimate()["nodes"] >= net.n_nodes


def test_bending_length_rule_uses_the_smallest_lb_present():
    soft = Species.from_bending_length("soft", 1.0, 0.006, Monodisperse(2.0))
    absent = Species.from_bending_length("absent", 1.0, 0.001, Monodisperse(2.0))  # no filaments
    spec = NetworkSpec(Box.square(7.0), (mono(), soft, absent),
                       (Density(L_over_lc=6.0), Density(L_over_lc=6.0), Density(count=0)), seed=2)
    net, _ = build_network(spec)
    d, n = _span_lengths_and_elements(net)
    np.testing.assert_array_equal(n, _lb_rule(d, 0.006, 4, 12))


def test_bending_length_rule_element_floor():
    # ℓ_b = 2e-4 μm: elements are not made shorter than 1e-3 μm (the max_segment range, limits.py),
    # nor by the minimum of 4 per span
    sp = Species.from_bending_length("soft", 1.0, 2e-4, Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lc=12.0),), seed=4))
    d, n = _span_lengths_and_elements(net)
    assert (d < 0.012).any() and (d > 0.012).any()
    np.testing.assert_array_equal(n, np.minimum(np.maximum(np.ceil(d / 1e-3), np.minimum(4, np.floor(d / 1e-3))), 12))


def test_default_discretisation_is_the_converged_one():
    # docs/results_mesh.md: elements ≤ ℓ_b, 4–12 per span (none of the 4 shorter than ℓ_b/8), no
    # forced interior node
    spec = NetworkSpec(Box.square(5.0), (mono(),), (Density(count=10),))
    keys = ("interior_nodes", "max_segment", "max_segment_lb", "max_elements_lb", "min_elements_lb")
    assert tuple(getattr(spec, k) for k in keys) == (0, None, 1.0, 12, 4)
    sig = __import__("inspect").signature(network_from_filaments).parameters
    assert [sig[k].default for k in keys] == [0, None, 1.0, 12, 4]
    sig = __import__("inspect").signature(__import__("semiflex.generate.rods3d", fromlist=["x"]).build_rod_network).parameters
    assert sig["min_elements_lb"].default == 4


@pytest.mark.parametrize("kw, match", [
    (dict(max_segment_lb=-0.5), "max_segment_lb"),
    (dict(max_segment_lb=float("nan")), "max_segment_lb"),
    (dict(max_segment_lb="1"), "max_segment_lb"),
    (dict(max_elements_lb=0), "max_elements_lb"),
    (dict(max_elements_lb=2.0), "max_elements_lb"),
    (dict(max_elements_lb=True), "max_elements_lb"),
    (dict(max_elements_lb=101), "max_elements_lb"),
])
def test_bending_length_rule_fields_refused(kw, match):
    with pytest.raises(InputError, match=match):
        NetworkSpec(Box.square(5.0), (mono(),), (Density(count=10),), **kw)


def test_filament_longer_than_box_side_warns():
    from semiflex.errors import ModelWarning

    # L = 2 μm in a 1.8 μm wide box: a warning (one message), the network is still built
    spec = NetworkSpec(Box(1.8, 6.0), (mono(),), (Density(L_over_lc=12.0),), seed=1)
    with pytest.warns(ModelWarning, match=r"2 μm long, longer than the box side 1\.8 μm") as rec:
        net, _ = build_network(spec)
    assert len(rec) == 1 and net.n_crosslinks > 0
    # the same for user filaments
    fs = FilamentSet(Box.square(3.0), np.array([0, 2, 4, 6, 8]),
                     np.array([[0.1, 0.5], [3.7, 0.6], [0.1, 1.5], [3.7, 1.4],
                               [0.5, 0.1], [0.6, 3.7], [1.5, 0.1], [1.4, 3.7]]), np.zeros(4, int))
    with pytest.warns(ModelWarning, match="3.601 μm long"):
        network_from_filaments(fs, (mono(),))
    # a filament as long as the box side is not warned about (filterwarnings = error)
    build_network(NetworkSpec(Box(2.0, 6.0), (mono(),), (Density(L_over_lc=12.0),), seed=1))


def test_spring_attachment_points_coincide():
    spec = NetworkSpec(Box(9.0, 11.0), (mono(),), (Density(L_over_lc=14.0),),
                       crosslinks=CrosslinkSpec(mode="spring", k=7.5), max_segment=0.12, seed=9)
    net, _ = build_network(spec)
    assert net.crosslink_mode == "spring"
    assert np.all(net.xl_node == -1)
    np.testing.assert_array_equal(net.xl_k, 7.5)
    assert np.all((net.xl_frac >= 0) & (net.xl_frac <= 1))
    nodes, d0, sfil = net.segments
    seg = net.xl_segments
    assert seg.min() >= 0 and seg.max() < nodes.shape[0]
    # the segment holding each end belongs to the right filament
    np.testing.assert_array_equal(sfil[seg], net.xl_filaments)
    ends = []
    for j in (0, 1):
        x0 = net.positions[nodes[seg[:, j], 0]]
        ends.append(x0 + net.xl_frac[:, j, None] * d0[seg[:, j]])
    gap = net.box.minimum_image(ends[0] - ends[1])
    assert np.abs(gap).max() < 1e-9
    # and that point is the crossing of the two source filaments
    pa = net.source.point_at(net.filament_source[net.xl_filaments[:, 0]], net.xl_arc[:, 0])
    assert np.abs(net.box.minimum_image(ends[0] - pa)).max() < 1e-9
    # uniform segments per chain
    for i in range(0, net.n_filaments, 7):
        L = np.hypot(*d0[sfil == i].T)
        np.testing.assert_allclose(L, L[0], rtol=1e-9)
    net.validate()


@pytest.mark.parametrize("mode", ["pin", "spring"])
@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # polylines wind round the small box
def test_polyline_network_follows_polylines(mode):
    box = Box(2.0, 1.6)
    fs = random_polylines(box, 14, 7, 0.6, seed=3, turn=0.5)
    xl = CrosslinkSpec(mode=mode, k=3.0) if mode == "spring" else CrosslinkSpec()
    net, rep = network_from_filaments(fs, (mono(),), crosslinks=xl, max_segment=0.25)
    net.validate()
    check_chains(net)
    assert node_positions_on_source(net) < 1e-9
    # every straight segment lies on the polyline: its midpoint does (vertices became nodes)
    nodes, d0, sfil = net.segments
    fil = np.repeat(np.arange(net.n_filaments), np.diff(net.filament_ptr))
    same = fil[1:] == fil[:-1]
    i = np.flatnonzero(same)
    src = net.filament_source[fil[i]]
    a0, a1 = net.filament_arc[i], net.filament_arc[i + 1]
    mid = fs.point_at(src, 0.5 * (a0 + a1))
    chord_mid = 0.5 * (fs.point_at(src, a0) + fs.point_at(src, a1))
    np.testing.assert_allclose(mid, chord_mid, atol=1e-9)
    assert np.hypot(*d0.T).max() <= 0.25 + 1e-12


# ============================================================================ bad input
BAD = [
    (lambda: Monodisperse(-1.0), "length"),
    (lambda: Monodisperse(0.0), "length"),
    (lambda: Bidisperse(0.0, 2.0, long_number_fraction=0.5), "L_short"),
    (lambda: TruncatedExponential(-2.0, 0.1), "mean_length"),
    (lambda: TruncatedExponential(2.0, 2.5), "cutoff"),
    (lambda: FilamentSet.straight(Box.square(3.0), [[0.0, 0.0]], [0.0], [-1.0], [0]), "lengths"),
    (lambda: Species("a", 0.0, 1.0, Monodisperse(1.0)), "mu"),
    (lambda: Species("a", 1.0, -1.0, Monodisperse(1.0)), "kappa"),
    (lambda: Species.from_bending_length("a", 1.0, -0.01, Monodisperse(1.0)), "l_b"),  # 0: central forces
    (lambda: Box(0.0, 1.0), "Lx"),
    (lambda: Box(1.0, -2.0), "Ly"),
    (lambda: Box.square(-3.0), "Lx"),
    (lambda: Nematic(1.0), "S"),
    (lambda: Nematic(-0.1), "S"),
    (lambda: Nematic(1.5), "S"),
    (lambda: Bidisperse(1.0, 3.0, long_number_fraction=0.2, long_length_fraction=0.3), "long_number_fraction"),
    (lambda: Bidisperse(1.0, 3.0), "long_length_fraction"),
    (lambda: Bidisperse(1.0, 3.0, long_length_fraction=1.2), "long_length_fraction"),
    (lambda: Density(), "count"),
    (lambda: Density(count=-1), "count"),
    (lambda: Density(L_over_lc=-5.0), "L_over_lc"),
    (lambda: CrosslinkSpec(min_spacing=-0.1), "min_spacing"),
    (lambda: CrosslinkSpec(mode="spring"), "k"),
    (lambda: NetworkSpec(Box.square(5.0), (mono(),), (Density(count=10),), max_segment=0.0), "max_segment"),
    (lambda: NetworkSpec(Box.square(5.0), (mono(),), (Density(count=10),), interior_nodes=-1), "interior_nodes"),
    (lambda: build_network(NetworkSpec(Box.square(5.0), (mono(name="actin"),), (Density(count=100),),
                                       crosslinks=CrosslinkSpec(forbidden=(("actin", "mt"),)))), "mt"),
]


@pytest.mark.parametrize("make,field", BAD, ids=[f"{i}-{b[1]}" for i, b in enumerate(BAD)])
def test_bad_input_raises(make, field):
    with pytest.raises(InputError, match=field) as info:
        make()
    assert isinstance(info.value, ValueError)


def test_forbidden_unknown_species_message():
    spec = NetworkSpec(Box.square(5.0), (mono(name="actin"),), (Density(count=100),),
                       crosslinks=CrosslinkSpec(forbidden=(("actin", "mt"),)))
    with pytest.raises(InputError, match="forbidden"):
        build_network(spec)


@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # box-spanning hand-made lines
def test_three_filaments_through_one_point_share_a_pin():
    """Coincident crossings (a junction of ≥ 3 filaments) become one node, not a
    zero-length segment between two pins at the same place."""
    box = Box.square(10.0)
    grid = tilted_grid()
    fs0 = _fs(box, grid)
    c0 = find_crossings(fs0)
    P = fs0.point_at(c0.fa[:1], c0.sa[:1])[0]
    extra = [((P[0] - 0.5, P[1] + 0.2), (P[0] + 0.5, P[1] - 0.2)),
             ((P[0] - 0.3, P[1] + 0.7), (P[0] + 0.3, P[1] - 0.7))]
    fs = _fs(box, grid + extra)
    for k in (0, 2):
        net, _ = network_from_filaments(fs, (mono(),), interior_nodes=k,
                                        crosslinks=CrosslinkSpec(min_spacing=0.0))
        net.validate()
        check_chains(net)
        _, d0, _ = net.segments
        assert np.hypot(*d0.T).min() > 1e-3
        pa = net.source.point_at(net.filament_source[net.xl_filaments[:, 0]], net.xl_arc[:, 0])
        at_P = np.abs(net.box.minimum_image(pa - P)).max(axis=1) < 1e-9
        assert at_P.sum() == 6  # the pairs of 4 filaments through P
        assert np.unique(net.xl_node[at_P]).size == 1
        assert np.unique(net.xl_node[~at_P]).size == (~at_P).sum()
        assert node_positions_on_source(net) < 1e-9


def test_explicit_crosslink_list_reproduces_search():
    box = Box(7.0, 6.0)
    fs = random_straight(box, 400, 1.5, 2.5, seed=12)
    c = find_crossings_bruteforce(fs)
    n1, r1 = network_from_filaments(fs, (mono(),), explicit=c, max_segment=0.2)
    n2, r2 = network_from_filaments(fs, (mono(),), max_segment=0.2)
    assert r1.n_crossings == r2.n_crossings == c.n
    assert r1.l_c == pytest.approx(r2.l_c, rel=1e-12)
    assert n1.n_nodes == n2.n_nodes and n1.n_crosslinks == n2.n_crosslinks
    np.testing.assert_array_equal(n1.filament_source, n2.filament_source)
    np.testing.assert_allclose(n1.filament_lengths, n2.filament_lengths, atol=1e-12)
    # a subset of the crossings gives a sparser network
    n3, r3 = network_from_filaments(fs, (mono(),), explicit=c.subset(np.arange(c.n) % 5 != 0))
    assert r3.n_crossings < c.n
    n3.validate()
    # with a minimum spacing the coincident pins are dropped instead; still no tiny segment
    net, rep = network_from_filaments(fs, (mono(),), crosslinks=CrosslinkSpec(min_spacing=0.003))
    assert rep.removed["crosslinks_min_spacing"] >= 3
    _, d0, _ = net.segments
    assert np.hypot(*d0.T).min() > 1e-3
    net.validate()


def test_size_estimate_and_cap():
    """The size estimate is checked before anything is allocated: crossings ≈ (ΣL)²/(πA)
    within 5 % of the built isotropic network, nodes an upper estimate; a TOML-sized typo
    (10⁹ filaments, a 10⁵ μm box) is refused with a message instead of exhausting memory."""
    from semiflex.generate import MAX_NODES

    sp = Species.from_bending_length("a", 1.0, 0.012, Monodisperse(2.0))
    spec = NetworkSpec(Box.square(10.0), (sp,), (Density(L_over_lambda=10.0),), seed=1)
    est = spec.size_estimate()
    net, rep = build_network(spec)
    assert est["crossings"] == pytest.approx(rep.n_crossings, rel=0.05)
    assert net.n_nodes <= est["nodes"] <= 3 * net.n_nodes
    for box, dens in ((10.0, Density(count=10**9)), (1e5, Density(L_over_lambda=10.0))):
        big = NetworkSpec(Box.square(box), (sp,), (dens,), seed=1)
        assert big.size_estimate()["nodes"] > MAX_NODES
        with pytest.raises(InputError, match="at most"):
            build_network(big)


def test_pruning_counts_points_not_crosslinks():
    """A filament whose two crosslinks sit at one point (three filaments through it) is held at
    one node only: prune_degree removes it, and then whatever it alone held."""
    from semiflex.generate.crossings import Crossings
    from semiflex.generate.prune import prune_degree

    # filaments 0 and 1 cross at two points; filament 2 meets both at one point of its own (arc 0.5)
    c = Crossings(np.array([0, 0, 2, 2]), np.array([1, 1, 0, 1]), np.array([0.2, 0.8, 0.5, 0.5]),
                  np.array([0.3, 0.9, 0.2, 0.3]), np.zeros((4, 2), np.int64))
    kept, alive, n = prune_degree(c, 3)
    assert alive.tolist() == [True, True, False] and n == 1
    assert kept.n == 2 and set(kept.fa.tolist()) == {0}
