"""3D networks of straight rods crosslinked within a capture distance (issue 18, item 1;
semiflex.generate.rods3d): the cell-list contact search against a brute-force search over all
pairs and images, the kinked polylines through the contact midpoints, ℓ_c against the closed
form of docs/theory_3d.md, and the linear response of a generated network by the same engine
as in 2D (agreeing with Newton at finite strain)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species, theory
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError, NotRigidError
from semiflex.generate.prune import mean_crosslink_spacing
from semiflex.generate.rods3d import (_closest_points, build_rod_network, contact_gaps, contact_midpoints,
                                      find_contacts, nematic_order_3d, place_rods)
from semiflex.solve.response import linear_response

SP = Species.from_bending_length("a", 1.0, 0.05, Monodisperse(2.0))


def _brute_force(fs, rc, images=2):
    """Every (a, b, n) with segment distance ≤ rc between rod a and rod b shifted by n·L,
    a ≤ b, n ≠ 0 (first non-zero component > 0) when a = b; dense over all pairs and images."""
    box = fs.box
    ptr = fs.vertex_ptr
    p0 = fs.vertices[ptr[:-1]]
    L = fs.lengths
    u = (fs.vertices[ptr[:-1] + 1] - p0) / L[:, None]
    out = {}
    N = fs.n_filaments
    for n in itertools.product(range(-images, images + 1), repeat=3):
        n = np.array(n)
        a, b = np.triu_indices(N)
        if not n.any():
            keep = a != b
        else:
            first = n[np.flatnonzero(n)[0]]
            keep = (a != b) | (first > 0)
        a, b = a[keep], b[keep]
        q0 = p0[b] + n * box.lengths
        s, t = _closest_points(p0[a], u[a], L[a], q0, u[b], L[b])
        d = np.hypot.reduce(p0[a] + s[:, None] * u[a] - q0 - t[:, None] * u[b], axis=1)
        for k in np.flatnonzero(d <= rc):
            out[(int(a[k]), int(b[k])) + tuple(int(v) for v in n)] = (float(s[k]), float(t[k]))
    return out


@pytest.mark.parametrize("W, N, L, rc, seed", [(3.0, 60, 1.0, 0.15, 0), (3.0, 40, 2.9, 0.4, 4)])
def test_contact_search_equals_brute_force(W, N, L, rc, seed):
    """The periodic k-d tree over rod pieces finds exactly the contacts of a dense search over
    every pair and image (the second case: rods of 5/6 of the box, which meet their own
    periodic images), with the same closest-approach arcs."""
    sp = Species.from_bending_length("a", 1.0, 0.05, Monodisperse(L))
    fs = place_rods(Box(W, W, W), (sp,), (N,), np.random.default_rng(seed))
    c = find_contacts(fs, rc)
    got = {(int(a), int(b)) + tuple(int(v) for v in n): (float(s), float(t))
           for a, b, s, t, n in zip(c.fa, c.fb, c.sa, c.sb, c.shift)}
    want = _brute_force(fs, rc)
    assert len(want) > 20 and set(got) == set(want)
    if L > W / 2:
        assert any(k[0] == k[1] for k in want)  # self-image contacts occur and are found
    for k, (s, t) in want.items():
        assert got[k] == pytest.approx((s, t), abs=1e-12)
    assert np.all(np.hypot.reduce(contact_gaps(fs, c), axis=1) <= rc)


def test_contact_search_refuses_what_it_cannot_do():
    fs = place_rods(Box(3.0, 3.0, 3.0), (SP,), (10,), np.random.default_rng(0))
    with pytest.raises(InputError, match="half"):
        find_contacts(fs, 1.4)
    with pytest.raises(InputError, match="positive"):
        find_contacts(fs, 0.0)
    with pytest.raises(InputError, match="3D box"):
        place_rods(Box(3.0, 3.0), (SP,), (10,), np.random.default_rng(0))
    from semiflex.generate import CrosslinkSpec

    with pytest.raises(InputError, match="max_segment"):
        build_rod_network(Box(4.0, 4.0, 4.0), (SP,), (500,), 0.1, seed=1,
                          crosslinks=CrosslinkSpec(mode="spring", k=10.0))
    with pytest.raises(NotRigidError, match="all three"):
        build_rod_network(Box(4.0, 4.0, 4.0), (SP,), (20,), 0.05, seed=1)


@pytest.mark.parametrize("W, N, rc", [(6.0, 3000, 0.05), (5.0, 2000, 0.2)])
def test_crosslink_spacing_matches_the_closed_form(W, N, rc):
    """ℓ_c of all contacts (before any rule) against (3D.5) with the end contacts of (3D.4):
    within 2 % and 4σ over three seeds (measured: +0.1 %, σ 0.4 %; −0.02 %, σ 0.1 % at
    r_c/L = 0.1, where merging the contacts clamped to a rod's end into one point gave −10 %)."""
    vals = []
    for seed in range(3):
        fs = place_rods(Box(W, W, W), (SP,), (N,), np.random.default_rng(seed))
        c = find_contacts(fs, rc)
        lc, _ = mean_crosslink_spacing(c, fs.n_filaments, contact_midpoints(fs, c))
        vals.append(2.0 / lc)
    th = theory.L_over_lc_rods_3d(N * 2.0 / W**3, 2.0, rc)
    m, se = np.mean(vals), np.std(vals, ddof=1) / np.sqrt(len(vals))
    assert abs(m / th - 1) < 0.02 and abs(m - th) < 4 * se + 1e-3 * th, (m, se, th)
    # the leading-order count (3D.1) alone would be 4 % (= 2 r_c/L·2) low at r_c = 0.05: the test sees it
    w, e = theory.contacts_per_rod_3d(N * 2.0 / W**3, 2.0, rc)
    assert (w + e) / theory.crossings_per_rod_3d(N * 2.0 / W**3, 2.0, rc) > 1.1


def _each_contact_spacing(c, n):
    """ℓ_c with every contact entry a point of its own (the count of (3D.5)), written out."""
    return _each_contact_spacing_of_arcs(np.concatenate([c.fa, c.fb]), np.concatenate([c.sa, c.sb]), n)


@pytest.fixture(scope="module")
def rods():
    net, rep = build_rod_network(Box(3.0, 3.0, 3.0), (SP,), (400,), 0.12, seed=2)  # 50k DOF
    return net, rep


def test_contacts_clamped_to_a_rods_end_are_crosslinks_of_their_own(rods):
    """Two rods that pass within r_c of a rod's end both clamp to that end (the same arc) but
    are two pins at two midpoints: the build report counts each as (3D.5) does. Merged into
    one point they made ℓ_c longer (0.8 % for examples/mono3d.toml, 10 % at r_c/L = 0.1),
    which moved the L/ℓ_c axis of the rod studies."""
    _, rep = rods
    fs = place_rods(Box(3.0, 3.0, 3.0), (SP,), (400,), np.random.default_rng(2))  # the fixture's rods
    c = find_contacts(fs, 0.12)
    f = np.concatenate([c.fa, c.fb])
    s = np.concatenate([c.sa, c.sb])
    o = np.lexsort((s, f))
    clamped = (np.diff(f[o]) == 0) & (np.diff(s[o]) <= 1e-9)
    assert clamped.sum() >= 5 and np.all(np.isin(s[o][1:][clamped].round(9), [0.0, 2.0]))
    each = _each_contact_spacing(c, fs.n_filaments)
    assert rep.l_c == pytest.approx(each, rel=1e-12)
    assert mean_crosslink_spacing(c, fs.n_filaments)[0] > 1.005 * each  # the lines' rule would merge them
    # the two pins of a clamped pair are distinct vertices of the kinked rod
    w = np.concatenate(contact_midpoints(fs, c))[o]  # each entry's pin, in its own rod's frame
    i = np.flatnonzero(clamped)
    assert np.all(np.hypot.reduce(w[i] - w[i + 1], axis=1) > 1e-6)


def test_springs_sharing_an_anchor_are_two_crosslinks_of_the_network():
    """Spring-joined rods keep every contact (no spacing rule), so two springs can anchor at one
    rod end. The network's ℓ_c (Γ(r)'s and the maps' r/ℓ_c) counts them as two, as the build
    report does; merged by arc, it was 5–11 % longer than the report's at r_c/L = 0.1–0.15."""
    import copy

    from networks import RODS3D_SPRINGS
    from semiflex.config import spec_from_dict
    from semiflex.generate import build_from_spec

    d = copy.deepcopy(RODS3D_SPRINGS)
    d["rods"]["capture"] = 0.15
    d["species"][0]["lengths"]["L"] = 1.0
    d["species"][0]["density"]["L_over_lc"] = 9.0
    net, rep = build_from_spec(spec_from_dict(d))
    assert np.all(net.xl_node < 0)  # springs
    f, s = net.crosslink_arcs_by_filament()
    shared = (np.diff(f) == 0) & (np.diff(s) <= 1e-9)
    assert shared.sum() >= 3
    assert net.crosslink_spacing() == pytest.approx(rep["l_c_network"], rel=1e-12)
    assert _each_contact_spacing_of_arcs(f, s, net.n_filaments) == pytest.approx(rep["l_c_network"], rel=1e-12)


def _each_contact_spacing_of_arcs(f, s, n):
    """ℓ_c of crosslink entries (filament f, arc s μm), every entry a point of its own."""
    k = np.bincount(f, minlength=n)
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    np.minimum.at(lo, f, s)
    np.maximum.at(hi, f, s)
    m = k >= 2
    return float((hi[m] - lo[m]).sum() / (k[m] - 1).sum())


def test_a_built_rod_network_is_pinned_at_the_contact_midpoints(rods):
    net, rep = rods
    assert net.box.dim == 3 and net.positions.shape[1] == 3 and net.n_dof == 3 * net.n_nodes
    net.validate()  # every invariant of a Network, in 3D
    # each pin is the midpoint of its two rods' closest approach, and the kinked rods pass through it
    src = net.source
    pa = src.point_at(net.filament_source[net.xl_filaments[:, 0]], net.xl_arc[:, 0])
    pb = src.point_at(net.filament_source[net.xl_filaments[:, 1]], net.xl_arc[:, 1])
    np.testing.assert_allclose(pa - pb - net.xl_shift * net.box.lengths, 0.0, atol=1e-12)
    np.testing.assert_allclose(net.box.minimum_image(net.positions[net.xl_node] - pa), 0.0, atol=1e-9)
    # the kinks are small (|g|/2 over the spacing) and every rod carries ≥ 2 crosslinks
    assert rep.removed["filaments_lt2_crosslinks"] >= 0 and np.all(np.bincount(net.xl_filaments.ravel()) >= 2)
    assert 0 < rep.l_c < 2.0 and abs(rep.S_measured) < 0.15  # isotropic placement


@pytest.mark.slow
def test_rod_network_linear_response_agrees_with_newton(rods):
    """The 3D rod network through the one engine: G from the linear response (E_uu factorised
    once) equals the energy modulus of Newton minimisations at γ = ±1e-4 (measured: 2.5e-5
    apart, the O(γ²) of the energy), and lies below the affine (Born) bound."""
    from semiflex.box import simple_shear
    from semiflex.solve.minimize import minimize_newton

    net, _ = rods
    m = EnergyModel(net)
    assert m.dim == 3
    lr = linear_response(m)
    assert lr.C.shape == (3, 3, 3, 3)
    assert 0 < lr.G < lr.G_born
    g = 1e-4
    Es = []
    for sign in (1, -1):
        r = minimize_newton(m, simple_shear(sign * g, 3), tol=1e-8)
        assert r.converged
        Es.append(r.energy)
    G_newton = (Es[0] + Es[1]) / (net.box.measure * g * g)  # E(±γ) = ½ V G γ² ± O(γ³)
    assert G_newton == pytest.approx(lr.G, rel=1e-3)
    # the symmetries of an elastic tensor at zero prestress
    C = lr.C
    np.testing.assert_allclose(C, C.transpose(2, 3, 0, 1), atol=1e-9 * np.abs(C).max())
    np.testing.assert_allclose(C, C.transpose(1, 0, 2, 3), atol=1e-9 * np.abs(C).max())


def test_nematic_order_3d():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(20000, 3))
    v /= np.hypot.reduce(v, axis=1)[:, None]
    assert abs(nematic_order_3d(v)) < 0.03
    assert nematic_order_3d(np.tile([0.0, 0.0, 1.0], (5, 1))) == pytest.approx(1.0)
    assert nematic_order_3d(np.array([[1.0, 0, 0], [0, 1.0, 0]])) == pytest.approx(0.25)


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_3d_network_files_round_trip_and_the_planar_formats_refuse(rods, tmp_path):
    """A 3D network is stored as a semiflex-network file of version 2 (a box with Lz, three
    spatial columns) and reads back array for array with the same energy model; the filament
    JSON holds it too; the command line reads it (its G is the API's)."""
    import h5py

    from semiflex.io import network_to_json
    from semiflex.store import load_network, save_network

    net, rep = rods
    p = save_network(tmp_path / "n.h5", net, report=rep.to_dict())
    with h5py.File(p, "r") as f:
        assert f.attrs["format_version"] == 2 and '"Lz"' in f.attrs["box"]
    back = load_network(p)
    assert back.box == net.box
    for name in ("positions", "filament_nodes", "filament_arc", "xl_shift", "xl_r0", "xl_arc"):
        np.testing.assert_array_equal(getattr(back, name), getattr(net, name))
    np.testing.assert_array_equal(back.source.vertices, net.source.vertices)
    G = linear_response(EnergyModel(net)).G
    assert linear_response(EnergyModel(back)).G == G
    # a version-1 (planar) file may not hold a 3D box, nor a version-2 file a 2D one
    with h5py.File(p, "r+") as f:
        f.attrs["format_version"] = 1
    with pytest.raises(InputError, match="version 1 file holds a 2D network"):
        load_network(p)
    assert len(network_to_json(net)["box"]) == 3  # the filament JSON holds it (tests/test_cli_3d.py)
    from semiflex.cli import main

    import contextlib
    import io
    import json

    p2 = save_network(tmp_path / "m.h5", net, report=rep.to_dict())
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["shear", str(p2), "--json"]) == 0
    out = json.loads(buf.getvalue())
    assert out["dim"] == 3 and out["G"] == G
    assert out["l_c_theory"] is None  # built outside a configuration: no placed density recorded


@pytest.mark.parametrize("S, director", [(0.7, (0.0, 0.0, 1.0)), (0.4, (1.0, 1.0, 0.0)), (-0.3, (0.0, 1.0, 0.0))])
def test_nematic_rods_have_their_order_and_affine_modulus(S, director):
    """Watson-distributed rods: the measured order about the director is S, and the sample's
    ⟨(t·u)²(m·u)²⟩ (the stretching Born modulus per μρ of straight rods) is the closed form
    (3D.6) — within 4 standard errors of the 4·10⁴-rod sample."""
    from semiflex.generate.rods3d import watson_directions

    u = watson_directions(40000, S, director, np.random.default_rng(5))
    d = np.asarray(director, float) / np.linalg.norm(director)
    c = u @ d
    P2 = 1.5 * c * c - 0.5
    assert abs(P2.mean() - S) < 4 * P2.std() / np.sqrt(u.shape[0])
    q = (u[:, 0] * u[:, 1]) ** 2
    th = theory.g_affine_rods_3d_nematic(1.0, 1.0, S, director=director)
    assert abs(q.mean() - th) < 4 * q.std() / np.sqrt(q.size), (q.mean(), th)
    if S > 0:
        assert nematic_order_3d(u) == pytest.approx(S, abs=0.02)


def test_nematic_affine_modulus_limits():
    assert theory.g_affine_rods_3d_nematic(2.0, 3.0, 0.0) == pytest.approx(2.0 * 3.0 / 15, rel=1e-12)
    # rods along the director z carry nothing under x-y shear; along x-y diagonal the most
    assert theory.g_affine_rods_3d_nematic(1.0, 1.0, 0.95) < 0.01
    assert theory.g_affine_rods_3d_nematic(1.0, 1.0, 0.95, director=(1, 1, 0)) > 0.2
    with pytest.raises(InputError):
        theory.watson_alpha_for_order(0.99)


def test_spring_crosslinked_rods_are_central_and_consistent():
    """Springs between rods that do not touch: rest length = the closest-approach distance, a
    central force (a rigid rotation of the whole network costs nothing, which a zero-rest-length
    vector spring k/2|F r0 − r0|² would not give); the linear response's field, applied at a
    small strain, stores ½VGγ² (the quadratic form of E_uu, E_uF, E_FF of the central term).
    The linear regime of this network is tiny: along the same field 2E/(Vγ²) is G to 1.4e-5 at
    γ = 1e-9, 1.4e-3 at 1e-8, 14 % above at 1e-7 and 15× at 1e-6 (central springs of rest
    length down to ~1e-3 μm, displaced sideways by far more than that); Newton at γ = 1e-4
    stalls. Noted in docs/results_3d.md."""
    from semiflex.box import simple_shear
    from semiflex.energy.terms import CentralCrosslinkSpring
    from semiflex.generate import CrosslinkSpec

    net, _ = build_rod_network(Box(3.0, 3.0, 3.0), (SP,), (400,), 0.12, seed=2, max_segment=0.1,
                               crosslinks=CrosslinkSpec(mode="spring", k=50.0))
    net.validate()
    r0 = np.hypot.reduce(net.xl_r0, axis=1)
    assert np.all((r0 > 0) & (r0 <= 0.12))
    m = EnergyModel(net)
    xl = [t for t in m.terms if t.name == "crosslink"]
    assert len(xl) == 1 and isinstance(xl[0], CentralCrosslinkSpring)
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    E_rot = m.term_energies(m.zeros(), Q)
    assert max(float(v.sum()) for v in E_rot.values()) < 1e-20  # every term is rotation invariant
    lr = linear_response(m)
    assert 0 < lr.G < lr.G_born
    g = 1e-9
    v = m.flatten(lr.nonaffine_per_strain)
    E = m.energy(g * v, simple_shear(g, 3))
    assert 2 * E / (net.box.measure * g * g) == pytest.approx(lr.G, rel=1e-3)


def test_nematic_crosslink_spacing_matches_the_tilt_averaged_closed_form():
    """Nematic rods (S = 0.7): a rod's contact count is a mixture of Poisson laws over its tilt
    (measured variance 3.84 for a mean 3.43), and ℓ_c is the ratio of the tilt-averaged pairs
    and spans (3D.7): within 2 % and 4σ of three seeds (measured +0.8 %); the isotropic formula
    at the same ⟨sin ψ⟩ is 2.5 % off."""
    W, N, rc, S = 6.0, 3000, 0.05, 0.7
    vals = []
    for seed in range(3):
        fs = place_rods(Box(W, W, W), (SP,), (N,), np.random.default_rng(seed), S=S)
        lc, _ = mean_crosslink_spacing(find_contacts(fs, rc), fs.n_filaments)
        vals.append(2.0 / lc)
    th = theory.L_over_lc_rods_3d(N * 2.0 / W**3, 2.0, rc, S=S)
    m, se = np.mean(vals), np.std(vals, ddof=1) / np.sqrt(len(vals))
    assert abs(m / th - 1) < 0.02 and abs(m - th) < 4 * se + 1e-3 * th, (m, se, th)
    assert theory.mean_sin_angle_watson(0.0) == pytest.approx(np.pi / 4, rel=1e-7)


def test_a_3d_network_is_drawn(rods, tmp_path):
    """plot_network dispatches a 3D network to the perspective drawing, which saves a figure
    with one line per segment."""
    import matplotlib

    matplotlib.use("Agg")
    from semiflex.viz.figures import plot_network, save_figure

    net, _ = rods
    fig = plot_network(net)
    ax = fig.axes[0]
    assert ax.name == "3d"
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    lines = [c for c in ax.collections if isinstance(c, Line3DCollection)]
    assert len(lines) == 1 and len(lines[0].get_colors()) == net.segments[0].shape[0]  # a colour per segment
    save_figure(fig, tmp_path / "net3d.png")
    assert (tmp_path / "net3d.png").stat().st_size > 10_000


def test_the_reported_order_is_about_the_director_and_long_rods_warn(tmp_path, capsys):
    """A target S < 0 (rods perpendicular to the director) was reported as Q's largest
    eigenvalue, +0.21 beside S_target = −0.3; the report now gives d·Q·d. Rods longer than the
    box side warned in 2D only."""
    import json
    import warnings

    from semiflex.cli import main
    from semiflex.errors import ModelWarning

    assert nematic_order_3d(np.array([[1.0, 0, 0], [0, 1.0, 0]]), director=(0, 0, 1)) == pytest.approx(-0.5)
    cfg = tmp_path / "neg.toml"
    cfg.write_text('seed = 2\ndim = 3\n[box]\nW = 1.6\n[rods]\ncapture = 0.05\nS = -0.3\n[[species]]\n'
                   'name = "fibre"\nmu = 1.0\nl_b = 0.05\nlengths = { kind = "mono", L = 1.0 }\n'
                   'density = { L_over_lc = 12.0 }\n', encoding="utf-8")
    assert main(["generate", str(cfg), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["S_target"] == -0.3 and abs(d["S"] + 0.3) < 0.05
    from semiflex.config import load_config
    from semiflex.generate import build_from_spec

    small = tmp_path / "small.toml"
    small.write_text(cfg.read_text(encoding="utf-8").replace("W = 1.6", "W = 0.9").replace("S = -0.3", "S = 0.0"),
                     encoding="utf-8")
    spec, _ = load_config(small)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        try:
            build_from_spec(spec)
        except Exception:  # a tiny box may not percolate: the warning comes first
            pass
    assert any(issubclass(x.category, ModelWarning) and "longer than the box side" in str(x.message) for x in w)
