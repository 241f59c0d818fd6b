"""Mesh convergence of one network (semiflex.protocols.converge, `semiflex converge`) and the
one-line warning for filaments longer than the box side."""

import dataclasses
import json
import math

import numpy as np
import pytest

from semiflex import Box, InputError, Monodisperse, NotRigidError, Species
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.cli import main
from semiflex.protocols.converge import DISCRETIZATION_FIELDS, converge_mesh, refine
from semiflex.protocols.measure import measure_shear

LB = 0.012
ACTIN = Species.from_bending_length("actin", 1.0, LB, Monodisperse(2.0))
CONFIG = """
seed = 2
[box]
W = 4.0
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 2.0 }
density = { L_over_lambda = 4.0 }
"""


def small_spec(**kw):
    return NetworkSpec(Box.square(4.0), (ACTIN,), (Density(L_over_lambda=4.0),), seed=2, **kw)


def _spans(net):
    """(length μm, elements) of every crosslink-to-crosslink span of a pinned network."""
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[net.xl_node] = True
    d, n = [], []
    for f in range(net.n_filaments):
        lo, hi = net.filament_ptr[f], net.filament_ptr[f + 1]
        k = np.flatnonzero(is_xl[net.filament_nodes[lo:hi]])
        d.append(np.diff(net.filament_arc[lo:hi][k]))
        n.append(np.diff(k))
    return np.concatenate(d), np.concatenate(n)


@pytest.fixture(scope="module")
def result():
    return converge_mesh(small_spec(), tol=0.002, max_levels=4)


def test_levels_are_the_same_network_refined(result):
    spec = small_spec()
    disc = {k: getattr(spec, k) for k in DISCRETIZATION_FIELDS}
    assert len(result.levels) >= 3
    for lv in result.levels:
        # each level is exactly build_network of the refined spec (paired: same network)
        net, rep = build_network(dataclasses.replace(spec, **disc))
        assert lv.n_dof == measure_shear(net, rep.to_dict()).n_dof
        assert lv.G == measure_shear(net, rep.to_dict()).G
        assert (lv.interior_nodes, lv.max_segment, lv.max_segment_lb, lv.max_elements_lb) == \
            (disc["interior_nodes"], disc["max_segment"], disc["max_segment_lb"], disc["max_elements_lb"])
        disc = refine(disc)


def test_table_consistent_and_converged(result):
    lv = result.levels
    G = np.array([x.G for x in lv])
    dof = np.array([x.n_dof for x in lv])
    assert np.all(np.diff(dof) > 0) and np.all(dof[1:] / dof[:-1] > 1.5)  # each level ~doubles
    rel = np.abs(np.diff(G)) / np.abs(G[1:])
    np.testing.assert_allclose([x.rel_change for x in lv[1:]], rel, rtol=1e-12)
    assert math.isnan(lv[0].rel_change)
    assert np.all(np.diff(G) > 0)  # coarse meshes are soft: G rises monotonically
    # error ∝ (elements per span)^-2: each doubling cuts the change by about 4
    ratio = np.abs(np.diff(G))[:-1] / np.abs(np.diff(G))[1:]
    assert np.all((ratio > 2.5) & (ratio < 6.0)), ratio
    assert result.converged and rel[-1] < result.tol and np.all(rel[:-1] >= result.tol)
    p = np.log2((G[-2] - G[-3]) / (G[-1] - G[-2]))  # observed order, ≈ 2 for pins
    assert result.order_observed and result.order == pytest.approx(p, rel=1e-12) and 1.5 < p < 2.5
    G_ext = G[-1] + (G[-1] - G[-2]) / (2 ** p - 1)
    assert result.G == G[-1] and result.G_extrapolated == pytest.approx(G_ext, rel=1e-14)
    np.testing.assert_allclose([x.error_vs_extrapolated for x in lv], G / G_ext - 1, rtol=1e-10)
    assert result.error_first == pytest.approx(abs(G[0] / G_ext - 1), rel=1e-10)
    assert result.error_first < 0.01  # the default mesh is converged to 1 % (docs/results_mesh.md)


def test_refine_doubles_the_elements_of_every_span():
    spec = small_spec()
    disc = {k: getattr(spec, k) for k in DISCRETIZATION_FIELDS}
    net0, _ = build_network(spec)
    net1, _ = build_network(dataclasses.replace(spec, **refine(disc)))
    d0, n0 = _spans(net0)
    d1, n1 = _spans(net1)
    np.testing.assert_array_equal(d0, d1)
    # (ceil rounds up by one element at most; spans below 8 × the pins' 3 nm min_spacing are not
    # doubled, since the minimum per span never makes an element shorter than that spacing)
    dn = n1 - 2 * n0
    long = d0 >= 8 * spec.crosslinks.min_spacing
    assert long.mean() > 0.8 and dn[long].min() >= -1 and dn[long].max() <= 0 and np.mean(dn[long] == 0) > 0.8
    assert (n1 >= n0).all()
    # an explicit max_segment and interior_nodes are refined too
    r = refine({"interior_nodes": 2, "max_segment": 0.1, "max_segment_lb": 0.0, "max_elements_lb": 12,
                "min_elements_lb": 4})
    assert r == {"interior_nodes": 5, "max_segment": 0.05, "max_segment_lb": 0.0, "max_elements_lb": 12,
                 "min_elements_lb": 4}
    assert refine({"interior_nodes": 0, "max_segment": None, "max_segment_lb": 1.0, "max_elements_lb": 12,
                   "min_elements_lb": 4})["min_elements_lb"] == 8
    assert refine({"interior_nodes": 0, "max_segment": 0.4, "max_segment_lb": 1.0, "max_elements_lb": 12},
                  "spring") == {"interior_nodes": 0, "max_segment": 0.2, "max_segment_lb": 1.0,
                                "max_elements_lb": 12}


def test_spring_network_refines_max_segment():
    spec = NetworkSpec(Box.square(5.0), (ACTIN,), (Density(L_over_lc=9.0),), seed=3,
                       crosslinks=CrosslinkSpec(mode="spring", k=50.0), max_segment=0.2)
    res = converge_mesh(spec, tol=0.01, max_levels=3)
    assert [lv.max_segment for lv in res.levels] == [0.2 / 2 ** i for i in range(len(res.levels))]
    assert all(lv.element_lb is None for lv in res.levels) and res.crosslink_mode == "spring"
    assert len(res.levels) >= 2 and all(lv.G > 0 for lv in res.levels)
    # two levels: the nominal first order of springs (interpolated attachments)
    two = converge_mesh(spec, tol=0.5, max_levels=3)
    assert len(two.levels) == 2 and not two.order_observed and two.order == 1.0
    g0, g1 = two.levels[0].G, two.levels[1].G
    assert two.G_extrapolated == pytest.approx(g1 + (g1 - g0), rel=1e-14)


def test_max_dof_and_levels_stop():
    res = converge_mesh(small_spec(), tol=1e-9, max_levels=1)
    assert len(res.levels) == 2 and not res.converged and "max-levels" in res.reason
    res = converge_mesh(small_spec(), tol=1e-9, max_dof=1000)
    assert len(res.levels) == 1 and not res.converged and "--max-dof" in res.reason
    assert math.isnan(res.G_extrapolated)


def test_a_level_that_cannot_be_solved_ends_the_refinement_unconverged(monkeypatch):
    """A mesh too fine to solve (32 elements on 3 nm spans: E_uu ill-conditioned, a
    ConvergenceError since the pseudo-inverse fix) keeps the coarser levels and says why it
    stopped; it used to end the command with an error and no table. On the first level the
    error is the user's: it propagates."""
    import semiflex.protocols.converge as conv
    from semiflex.errors import ConvergenceError

    real = conv.measure_shear
    calls = {"n": 0}

    def fails_third(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise ConvergenceError("E_uu: the pseudo-inverse iteration did not settle")
        return real(*a, **k)

    monkeypatch.setattr(conv, "measure_shear", fails_third)
    res = converge_mesh(small_spec(), tol=1e-9, max_levels=4)
    assert [lv.level for lv in res.levels] == [0, 1] and not res.converged
    assert "mesh level 2 could not be solved" in res.reason and "did not settle" in res.reason
    assert res.G == res.levels[-1].G > 0 and math.isfinite(res.G_extrapolated)
    calls["n"] = 2  # the next call (level 0) fails
    with pytest.raises(ConvergenceError):
        converge_mesh(small_spec(), tol=1e-9, max_levels=4)


@pytest.mark.parametrize("kw, match", [
    (dict(tol=0.0), "--tol"), (dict(tol=1.5), "--tol"), (dict(tol="0.1"), "--tol"),
    (dict(max_levels=0), "--max-levels"), (dict(max_dof=10), "--max-dof"),
])
def test_bad_arguments_refused(kw, match):
    with pytest.raises(InputError, match=match):
        converge_mesh(small_spec(), **kw)


def test_not_rigid_raises():
    spec = NetworkSpec(Box.square(6.0), (ACTIN,), (Density(L_over_lc=3.5),), seed=2)
    with pytest.raises(NotRigidError):
        converge_mesh(spec)


# ---------------------------------------------------------------------------- CLI
@pytest.fixture
def cfg(tmp_path):
    p = tmp_path / "net.toml"
    p.write_text(CONFIG)
    return p


def test_cli_converge_json(cfg, capsys):
    assert main(["converge", str(cfg), "--json", "--tol", "0.005"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1  # one object
    d = json.loads(out[0])
    assert d["converged"] and d["levels"][-1]["rel_change"] < 0.005 and d["tol"] == 0.005
    assert d["configured_converged"] is (abs(d["error_first"]) <= 0.005)
    G = [lv["G"] for lv in d["levels"]]
    assert d["levels"][0]["rel_change"] is None
    for a, b, lv in zip(G, G[1:], d["levels"][1:]):
        assert lv["rel_change"] == pytest.approx(abs(b - a) / b, rel=1e-12)
    net, rep = build_network(small_spec())
    assert G[0] == measure_shear(net, rep.to_dict()).G  # level 0 is the configured mesh
    assert {"mesh", "n_dof", "G", "rel_change", "wall_s"} <= set(d["levels"][0])


def test_cli_converge_table(cfg, capsys):
    assert main(["converge", str(cfg)]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "DOF" in out and "|ΔG|/G" in out


def test_cli_converge_says_when_the_configured_mesh_is_off(tmp_path, capsys):
    """'converged' is the refinement's: a configured mesh of one element per span is several %
    off G∞ while the finest levels agree; the table says so, and the JSON has
    configured_converged (stop 36: the table said 'converged' beside 'the configured mesh is
    1.08 % off' at tol 1 %)."""
    p = tmp_path / "coarse.toml"
    p.write_text(CONFIG + "[discretization]\ninterior_nodes = 0\nmax_segment_lb = 0\n")
    assert main(["converge", str(p), "--json", "--tol", "0.01"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert abs(d["error_first"]) > 0.01 and d["configured_converged"] is False
    assert main(["converge", str(p), "--tol", "0.01"]) == 0
    assert "the configured mesh is not converged" in capsys.readouterr().out


def test_cli_converge_needs_toml(tmp_path, capsys):
    p = tmp_path / "net.h5"
    p.write_bytes(b"")
    assert main(["converge", str(p)]) == 2
    assert "needs a TOML config" in capsys.readouterr().err


def test_cli_converge_not_rigid(tmp_path, capsys):
    p = tmp_path / "sparse.toml"
    p.write_text(CONFIG.replace("L_over_lambda = 4.0", "L_over_lc = 3.5").replace("W = 4.0", "W = 6.0"))
    assert main(["converge", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["G"] == 0.0 and d["rigid"] is False


def test_cli_warns_in_one_line_when_filaments_exceed_the_box(tmp_path, capsys):
    p = tmp_path / "small_box.toml"
    p.write_text(CONFIG.replace("W = 4.0", "W = 1.9").replace("L_over_lambda = 4.0", "L_over_lc = 12.0"))
    assert main(["generate", str(p), "--json"]) == 0
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("semiflex: warning: a filament is 2 μm long, longer than "
                                               "the box side 1.9 μm")
    assert json.loads(cap.out.strip().splitlines()[-1])["n_crosslinks"] > 0  # still built
    # converge builds the network at every level: still one line
    assert main(["converge", str(p), "--json", "--max-levels", "2"]) == 0
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    # a box as large as the filament: no warning
    p.write_text(CONFIG)
    assert main(["generate", str(p), "--json"]) == 0
    assert capsys.readouterr().err == ""


def test_default_mesh_is_converged_for_stiff_filaments():
    """Stiff filaments (ℓ_b = 0.2 μm on L = 2 μm, L/λ = 10): their crosslink spans are shorter
    than ℓ_b, and without the minimum of 4 elements per span the default was 1.1 % below the
    converged G (docs/results_mesh.md, "Stiff filaments"). Same placement and crossings at every
    mesh; the reference has elements ≤ ℓ_b/8 and ≥ 8 per span."""
    import warnings

    from semiflex.generate import find_crossings, network_from_filaments
    from semiflex.generate.filaments import place_random

    sp = Species.from_bending_length("stiff", 1.0, 0.2, Monodisperse(2.0))
    spec = NetworkSpec(Box.square(8.0), (sp,), (Density(L_over_lambda=10.0),), seed=1)
    fs = place_random(spec.box, spec.species, spec.counts(), np.random.default_rng(spec.seed))
    cr = find_crossings(fs)

    def G(**disc):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # filaments longer than a quarter box
            net, rep = network_from_filaments(fs, spec.species, explicit=cr, **disc)
        return measure_shear(net, rep.to_dict(), method="linear").G

    ref = G(max_segment_lb=0.125, max_elements_lb=96, min_elements_lb=8)
    assert abs(G() / ref - 1) < 0.007
    assert G(min_elements_lb=1) / ref - 1 < -0.01  # the rule before stop 37
