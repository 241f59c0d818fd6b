"""Tests of semiflex.io: the semiflex-filaments JSON and CSV formats for user networks."""

from __future__ import annotations

import copy
import dataclasses
import json
import os

import numpy as np
import pytest
from scipy import stats

from semiflex import Box, InputError, Monodisperse, Species, TruncatedExponential, UserLengths
from semiflex import io as sio
from semiflex.generate import (CrosslinkSpec, Density, NetworkSpec, build_network, find_crossings,
                            find_crossings_bruteforce)
from semiflex.network import Network

INT_ARRAYS = ("filament_ptr", "filament_nodes", "filament_species", "xl_filaments", "xl_shift",
              "xl_node", "xl_segments")
FLOAT_ARRAYS = ("positions", "filament_arc", "xl_arc", "xl_frac", "xl_k", "xl_r0")

ACTIN = Species.from_bending_length("actin", 1.0, 0.012, TruncatedExponential(2.0, 0.5))
MT = Species.from_bending_length("mt", 5.0, 0.05, Monodisperse(3.0))
SETTINGS = {"pin": dict(max_segment=None, interior_nodes=0),
            "spring": dict(max_segment=0.1, interior_nodes=1)}
LB_DEFAULTS = {"max_segment_lb": 1.0, "max_elements_lb": 12, "min_elements_lb": 4}  # NetworkSpec's ℓ_b rule

# Several fixtures here have filaments longer than the box side on purpose (self-crossing
# through the periodic images, e.g. grid_doc's H0 and V1); the ModelWarning this raises is
# tested in tests/test_build.py.
pytestmark = pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")


def _build(mode: str):
    if mode == "pin":
        spec = NetworkSpec(Box(8.0, 7.0), (ACTIN, MT), (Density(count=110), Density(count=40)),
                           crosslinks=CrosslinkSpec(min_spacing=0.02), seed=0)
    else:
        spec = NetworkSpec(Box.square(8.0), (ACTIN, MT), (Density(count=120), Density(count=40)),
                           crosslinks=CrosslinkSpec(mode="spring", k=100.0, forbidden=(("mt", "mt"),)),
                           max_segment=0.1, seed=3)
    return build_network(spec)


@pytest.fixture(scope="module", params=["pin", "spring"])
def built(request):
    net, report = _build(request.param)
    return request.param, net, report


def grid_doc(kink: bool = False) -> dict:
    """A 3×3 box with horizontals H0..H2 (y≈0.5, 1.5, 2.5) and verticals V0..V2 (x≈0.5,
    1.5, 2.5). H0 (slightly tilted) and V1 (slightly tilted) are 3.6 μm long and cross the
    box edge, so H0 passes x = 0.5 twice and V1 passes y = 1.5 twice (at different points,
    no collinear overlaps); the others are 2.8 μm long and stay in the box."""
    doc = {"format": "semiflex-filaments", "version": 1, "box": {"Lx": 3.0, "Ly": 3.0},
           "species": [{"name": "a", "mu": 1.0, "l_b": 0.01}],
           "filaments": [
               {"species": "a", "points": [[0.2, 0.5], [3.8, 0.8]]},   # H0
               {"species": "a", "points": [[0.1, 1.5], [2.9, 1.5]]},   # H1
               {"species": "a", "points": [[0.1, 2.5], [2.9, 2.5]]},   # H2
               {"species": "a", "points": [[0.5, 0.1], [0.5, 2.9]]},   # V0
               {"species": "a", "points": [[1.5, 1.2], [1.8, 4.8]]},   # V1
               {"species": "a", "points": [[2.5, 0.1], [2.5, 2.9]]},   # V2
           ]}
    if kink:  # H2 becomes a 3-vertex polyline that still crosses each vertical once
        doc["filaments"][2]["points"] = [[0.1, 2.5], [1.0, 2.3], [2.9, 2.6]]
    return doc


def assert_networks_match(a: Network, b: Network, exact: bool) -> None:
    for name in INT_ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in FLOAT_ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        if exact:
            assert np.array_equal(x, y), name
        else:  # the subset FilamentSet may round arc lengths differently (ulps)
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12, err_msg=name)
    assert a.box == b.box and a.crosslink_mode == b.crosslink_mode
    assert a.species == b.species


# ----------------------------------------------------------------------------- round trips
def test_network_json_network(built, tmp_path):
    mode, net, _ = built
    assert set(np.unique(net.filament_species)) == {0, 1}
    path = tmp_path / "net.json"
    doc = sio.network_to_json(net, path, **SETTINGS[mode])
    assert json.loads(path.read_text(encoding="utf-8")) == doc
    assert len(doc["filaments"]) == net.n_filaments
    assert len(doc["crosslinks"]["explicit"]) == net.n_crosslinks
    net2, report2 = sio.build_from_json(path)
    assert_networks_match(net, net2, exact=False)
    assert np.array_equal(net2.filament_source, np.arange(net.n_filaments))
    assert report2.n_crossings == net.n_crosslinks
    net2.validate()


def test_network_json_network_all_filaments_is_exact(built):
    mode, net, _ = built
    assert net.n_filaments < net.source.n_filaments  # pruned filaments exist
    doc = sio.network_to_json(net, all_filaments=True, **SETTINGS[mode])
    assert len(doc["filaments"]) == net.source.n_filaments
    net2, _ = sio.build_from_json(doc)
    assert_networks_match(net, net2, exact=True)
    assert np.array_equal(net2.filament_source, net.filament_source)
    assert np.array_equal(net2.source.vertices, net.source.vertices)
    for x, y in zip(net.segments, net2.segments):
        assert np.array_equal(x, y)


def test_json_network_json(built, tmp_path):
    mode, net, _ = built
    doc = sio.network_to_json(net, **SETTINGS[mode])
    text = sio.dumps_filaments_json(doc)
    (tmp_path / "a.json").write_text(text, encoding="utf-8")
    net2, _ = sio.build_from_json(tmp_path / "a.json")
    doc2 = sio.network_to_json(net2, tmp_path / "b.json")  # settings recorded in net2.meta
    assert doc2 == doc
    assert (tmp_path / "b.json").read_text(encoding="utf-8") == text
    # and from the JSON text itself
    assert sio.network_to_json(sio.build_from_json(text)[0]) == doc


def test_exported_species_and_settings(built):
    mode, net, _ = built
    doc = sio.network_to_json(net, **SETTINGS[mode])
    assert doc["species"] == [ACTIN.to_dict(), MT.to_dict()]
    assert doc["discretization"] == {"max_segment": SETTINGS[mode]["max_segment"],
                                     "interior_nodes": SETTINGS[mode]["interior_nodes"], **LB_DEFAULTS}
    assert doc["crosslinks"]["mode"] == mode
    if mode == "spring":
        assert doc["crosslinks"]["k"] == 100.0
    e = doc["crosslinks"]["explicit"][0]
    assert set(e) == {"a", "s_a", "b", "s_b", "shift"} and all(type(t) is int for t in e["shift"])


def test_export_with_wrong_discretisation_is_refused(built):
    mode, net, _ = built
    if mode == "pin":
        with pytest.raises(InputError, match="max_segment"):
            sio.network_to_json(net, max_segment=0.05)
    else:
        # the build records its discretisation in meta, so a plain export works ...
        assert sio.network_to_json(net)["discretization"]["max_segment"] == net.meta["discretization"]["max_segment"]
        # ... and a contradicting one is refused
        with pytest.raises(InputError, match="does not rebuild"):
            sio.network_to_json(net, max_segment=0.3)


def test_user_lengths_exported_as_mono_mean():
    sp = Species.from_bending_length("u", 1.0, 0.012, UserLengths(stats.uniform(1.5, 1.0)))
    net, _ = build_network(NetworkSpec(Box.square(6.0), (sp,), (Density(count=200),), seed=2))
    doc = sio.network_to_json(net)
    L = net.source.lengths[net.filament_source]
    assert doc["species"][0]["lengths"] == {"kind": "mono", "L": float(np.mean(L))}
    net2, _ = sio.build_from_json(doc)
    assert net2.n_crosslinks == net.n_crosslinks


# ----------------------------------------------------------------------------- hand-made networks
def test_grid_crosslink_count():
    """Crossings of Hj and Vi = (passes of Hj over x_i) × (passes of Vi over y_j):
    H0×V0 = 2, H1×V1 = 2, the other 7 pairs 1 each: 11, all load-bearing."""
    imp = sio.read_filaments_json(grid_doc())
    assert imp.explicit is None and imp.crosslinks == CrosslinkSpec()
    assert imp.species[0].kappa == pytest.approx(1e-4)
    L = imp.filaments.lengths
    assert imp.species[0].lengths == Monodisperse(float(np.mean(L)))  # filled in: mean length
    assert find_crossings_bruteforce(imp.filaments).n == 11
    assert find_crossings(imp.filaments).n == 11
    net, report = imp.build()
    assert report.n_crossings == 11 and net.n_crosslinks == 11 and net.n_filaments == 6
    assert np.bincount(net.xl_filaments.ravel(), minlength=6).tolist() == [4, 4, 3, 4, 4, 3]
    # H0 meets V0 once directly and once through the periodic image in x
    h0v0 = np.flatnonzero((np.sort(net.xl_filaments, axis=1) == [0, 3]).all(axis=1))
    assert sorted(np.abs(net.xl_shift[h0v0]).sum(axis=1).tolist()) == [0, 1]
    x = net.positions[net.xl_node[h0v0]]
    assert np.allclose(x[:, 0], 0.5) and np.allclose(np.sort(x[:, 1]), [0.525, 0.775])


def test_explicit_crosslinks_reproduce_network_exactly():
    for kink in (False, True):
        imp = sio.read_filaments_json(grid_doc(kink))
        net, _ = imp.build()
        assert net.n_crosslinks == 11
        doc = sio.network_to_json(net)
        assert len(doc["crosslinks"]["explicit"]) == 11
        net2, _ = sio.build_from_json(doc)
        assert_networks_match(net, net2, exact=True)
        assert sio.network_to_json(net2) == doc


def test_explicit_crosslinks_subset_and_shift():
    imp = sio.read_filaments_json(grid_doc())
    c = find_crossings_bruteforce(imp.filaments)
    keep = (c.fa != 2) & (c.fb != 2)  # drop H2's three crossings: H2 is then pruned
    c = c.subset(keep)
    doc = grid_doc()
    doc["crosslinks"] = {"explicit": [
        {"a": int(a), "s_a": float(sa), "b": int(b), "s_b": float(sb), "shift": sh}
        for a, b, sa, sb, sh in zip(c.fa, c.fb, c.sa, c.sb, c.shift.tolist())]}
    imp2 = sio.read_filaments_json(doc)
    assert imp2.explicit.n == 8
    assert np.array_equal(imp2.explicit.shift, c.shift) and np.array_equal(imp2.explicit.sa, c.sa)
    net, report = imp2.build()
    assert report.n_crossings == 8 and net.n_crosslinks == 8 and net.n_filaments == 5
    assert net.filament_source.tolist() == [0, 1, 3, 4, 5]
    assert np.array_equal(net.xl_arc, np.stack([c.sa, c.sb], axis=1))
    assert np.array_equal(net.xl_shift, c.shift)
    assert {tuple(s) for s in np.abs(net.xl_shift).tolist()} >= {(1, 0), (0, 1)}


def test_spring_grid_and_discretisation_fields():
    doc = grid_doc()
    doc["crosslinks"] = {"mode": "spring", "k": 50.0}
    doc["discretization"] = {"max_segment": 0.25, "interior_nodes": 0}
    imp = sio.read_filaments_json(json.dumps(doc))
    assert imp.crosslinks.mode == "spring" and imp.crosslinks.k == 50.0
    assert imp.max_segment == 0.25 and imp.interior_nodes == 0
    net, _ = imp.build()
    assert net.n_crosslinks == 11 and np.all(net.xl_k == 50.0)
    assert net.meta["discretization"] == {"max_segment": 0.25, "interior_nodes": 0, **LB_DEFAULTS}


def _spans(net):
    """(length μm, elements) of every crosslink-to-crosslink span of a pinned network."""
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[net.xl_node] = True
    d, n = [], []
    for f in range(net.n_filaments):
        lo, hi = net.filament_ptr[f], net.filament_ptr[f + 1]
        k = np.flatnonzero(is_xl[net.filament_nodes[lo:hi]])
        d.extend(np.diff(net.filament_arc[lo:hi][k]).tolist())
        n.extend(np.diff(k).tolist())
    return np.array(d), np.array(n)


@pytest.mark.parametrize("disc, expect", [
    # absent: elements ≤ ℓ_b, 4–12 per span, none of the minimum shorter than ℓ_b/8
    (None, lambda d: np.minimum(np.maximum(np.ceil(d / 0.01), np.minimum(4, np.floor(d / 0.00125))), 12)),
    ({"interior_nodes": 1, "max_segment_lb": 0}, lambda d: np.full(d.shape, 2.0)),  # rule off
    # a record with max_elements_lb but no min_elements_lb was exported before that key: minimum 1
    ({"max_segment_lb": 20.0, "max_elements_lb": 3}, lambda d: np.minimum(np.ceil(d / 0.2), 3)),
    ({"max_segment_lb": 20.0, "max_elements_lb": 3, "min_elements_lb": 2},
     lambda d: np.minimum(np.maximum(np.ceil(d / 0.2), np.minimum(2, np.floor(d / 0.025))), 3)),
    ({"max_segment_lb": 20.0, "max_elements_lb": 3, "interior_nodes": 4}, lambda d: np.full(d.shape, 5.0)),
])
def test_bending_length_rule_in_json(disc, expect):
    doc = grid_doc()  # ℓ_b = 0.01 μm
    if disc is not None:
        doc["discretization"] = disc
    imp = sio.read_filaments_json(doc)
    net, _ = imp.build()
    d, n = _spans(net)
    assert d.size > 5 and np.array_equal(n, expect(d))
    exported = sio.network_to_json(net)["discretization"]  # recorded in meta, exported as given
    assert exported == {"max_segment": None, "interior_nodes": imp.interior_nodes,
                        "max_segment_lb": imp.max_segment_lb, "max_elements_lb": imp.max_elements_lb,
                        "min_elements_lb": imp.min_elements_lb}
    assert {k: exported[k] for k in (disc or {})} == (disc or {})


@pytest.mark.parametrize("disc, msg", [
    ({"max_segment_lb": -1.0}, r"discretization.max_segment_lb must be a number in \[0, 1000\]"),
    ({"max_segment_lb": "1"}, "discretization.max_segment_lb: input should be a valid number"),
    ({"max_elements_lb": 0}, "discretization.max_elements_lb: input should be greater than or equal to 1"),
    ({"max_elements_lb": 1.5}, "discretization.max_elements_lb: input should be a valid integer"),
    ({"max_elements_lb": 101}, r"discretization.max_elements_lb must be an integer in \[1, 100\]"),
    ({"min_elements_lb": 0}, "discretization.min_elements_lb: input should be greater than or equal to 1"),
    ({"min_elements_lb": 2.5}, "discretization.min_elements_lb: input should be a valid integer"),
    ({"min_elements_lb": 101}, r"discretization.min_elements_lb must be an integer in \[1, 100\]"),
])
def test_bending_length_rule_fields_refused(disc, msg):
    doc = grid_doc()
    doc["discretization"] = disc
    with pytest.raises(InputError, match=msg):
        sio.read_filaments_json(doc)


def test_export_of_network_built_before_the_lb_rule():
    # a discretisation record without the ℓ_b keys predates the rule: exported with it off
    net, _ = sio.build_from_json({**grid_doc(), "discretization": {"interior_nodes": 1, "max_segment_lb": 0}})
    old = dataclasses.replace(net, meta={**net.meta, "discretization": {"max_segment": None, "interior_nodes": 1}})
    doc = sio.network_to_json(old)
    assert doc["discretization"]["max_segment_lb"] == 0.0


def test_forbidden_pairs_and_min_spacing_parsed():
    doc = grid_doc()
    doc["species"].append({"name": "b", "mu": 2.0, "kappa": 1e-3})
    doc["filaments"][5]["species"] = "b"
    doc["crosslinks"] = {"mode": "pin", "min_spacing": 0.1, "forbidden": [["a", "b"]]}
    imp = sio.read_filaments_json(doc)
    assert imp.crosslinks.forbidden == (("a", "b"),) and imp.crosslinks.min_spacing == 0.1
    assert imp.species[1].lengths == Monodisperse(float(imp.filaments.lengths[5]))
    assert imp.filaments.species.tolist() == [0, 0, 0, 0, 0, 1]
    net, report = imp.build()
    assert report.removed["crosslinks_forbidden_pair"] == 3
    assert report.removed["crosslinks_min_spacing"] == 0
    assert net.n_crosslinks == 8 and net.n_filaments == 5


# ----------------------------------------------------------------------------- bad input
def _mutated(fn):
    doc = grid_doc()
    doc["crosslinks"] = {"mode": "pin", "explicit": [
        {"a": 1, "s_a": 0.4, "b": 3, "s_b": 1.4, "shift": [0, 0]},    # H1 × V0 at (0.5, 1.5)
        {"a": 2, "s_a": 2.4, "b": 5, "s_b": 2.4, "shift": [0, 0]}]}   # H2 × V2 at (2.5, 2.5)
    fn(doc)
    return doc


def _set(path, value):
    def fn(doc):
        obj = doc
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return fn


def _delete(path):
    def fn(doc):
        obj = doc
        for k in path[:-1]:
            obj = obj[k]
        del obj[path[-1]]
    return fn


BAD = [
    (_set(("format",), "other"), "format: expected 'semiflex-filaments'"),
    (_set(("version",), 2), "version:"),
    (_set(("version",), "1"), "version:"),
    (_delete(("box",)), "box: field required"),
    (_set(("colour",), "red"), "(top level): unknown key(s) ['colour']"),
    (_set(("box",), [3.0, 3.0]), "box: input should be an object {...}"),
    (_set(("box", "Lx"), "3"), "box.Lx: input should be a valid number"),
    (_set(("box", "Ly"), True), "box.Ly: input should be a valid number"),
    (_set(("box", "Ly"), -3.0), "box.Ly: input should be greater than 0"),
    (_set(("box", "Lz"), 1.0), "filaments[0].points[0]: expected a point [x, y, z] of three numbers"),  # Lz: a 3D box
    (_set(("box", "Lw"), 1.0), "box: unknown key(s) ['Lw']"),
    (_set(("species",), []), "species: list should have at least 1 item after validation, not 0"),
    (_delete(("species", 0, "mu")), "species[0].mu: field required"),
    (_set(("species", 0, "mu"), None), "species[0].mu: input should be a valid number"),
    (_set(("species", 0, "mu"), -1.0), "species[0]"),
    (_set(("species", 0, "kappa"), 1.0), "species[0]: give exactly one of kappa, l_b, Lp"),
    (_delete(("species", 0, "l_b")), "species[0]: give exactly one of kappa, l_b, Lp"),
    (_set(("species", 0, "lengths"), {"kind": "weird"}), "species[0].lengths: input tag 'weird' found using 'kind' does not match any of the expected tags: 'mono', 'monodisperse', 'bidisperse', 'exponential'"),
    (_set(("species", 0, "lengths"), {"kind": "mono", "L": "2"}), "species[0].lengths.L: input should be a valid number"),
    (_set(("species", 0, "orientation"), {"kind": "nematic", "S": 2.0}), "species[0]: nematic"),
    (_set(("species", 0, "colour"), 1), "species[0]: unknown key(s) ['colour']"),
    (_set(("species", 0, "name"), 5), "species[0].name: input should be a valid string"),
    (_set(("filaments",), {}), "filaments: input should be a valid list"),
    (_set(("filaments",), []), "filaments: list should have at least 1 item after validation, not 0"),
    (_set(("filaments", 2, "species"), "b"), "filaments[2].species: unknown species 'b'"),
    (_set(("filaments", 2, "width"), 1), "filaments[2]: unknown key(s) ['width']"),
    (_delete(("filaments", 2, "points")), "filaments[2].points: field required"),
    (_set(("filaments", 3, "points"), [[0.5, 0.5]]), "filaments[3].points: list should have at least 2 items after validation, not 1"),
    (_set(("filaments", 3, "points"), "0 0 1 1"), "filaments[3].points: input should be a valid list"),
    (_set(("filaments", 3, "points"), [[0.5, 0.5], [1, 2, 3]]), "filaments[3].points[1]: expected a point [x, y]"),
    (_set(("filaments", 3, "points"), [[0.5, 0.5], ["1", 2]]), "filaments[3].points[1][0]: input should be a valid number"),
    (_set(("filaments", 3, "points"), [[0.5, 0.5], [1e400, 2]]), "filaments[3].points[1][0]: input should be a finite number"),
    (_set(("filaments", 4, "points"), [[3.5, 0.5], [4.0, 2.0]]), "filaments[4].points[0]: first point"),
    (_set(("filaments", 4, "points"), [[-0.1, 0.5], [1.0, 2.0]]), "filaments[4].points[0]: first point"),
    (_set(("filaments", 4, "points"), [[3.0, 0.5], [1.0, 2.0]]), "filaments[4].points[0]: first point"),
    (_set(("filaments", 4, "points"), [[0.5, 0.5], [1.0, 2.0], [1.0, 2.0]]),
     "filaments[4].points[2]: repeats the previous point"),
    (_set(("crosslinks", "mode"), "glue"), "crosslinks.mode: input should be 'pin' or 'spring'"),
    (_set(("crosslinks", "mode"), "spring"), "crosslinks.k must be a positive stiffness"),
    (_set(("crosslinks",), {"mode": "spring", "k": 10.0}), "discretization.max_segment: required for spring"),
    (_set(("crosslinks", "k"), "stiff"), "crosslinks.k: input should be a valid number"),
    (_set(("crosslinks", "min_spacing"), -1.0), "crosslinks.min_spacing"),
    (_set(("crosslinks", "forbidden"), [["a", "zz"]]), "crosslinks.forbidden[0][1]: unknown species 'zz'"),
    (_set(("crosslinks", "forbidden"), ["a"]), "crosslinks.forbidden[0]: input should be a valid list"),
    (_set(("crosslinks", "glue"), 1), "crosslinks: unknown key(s) ['glue']"),
    (_set(("crosslinks", "explicit"), []), "crosslinks.explicit: list should have at least 1 item after validation, not 0"),
    (_set(("crosslinks", "explicit", 0, "a"), 6), "crosslinks.explicit[0].a: must be < 6"),
    (_set(("crosslinks", "explicit", 0, "a"), 1.0), "crosslinks.explicit[0].a: input should be a valid integer"),
    (_set(("crosslinks", "explicit", 0, "b"), -1), "crosslinks.explicit[0].b: input should be greater than or equal to 0"),
    (_set(("crosslinks", "explicit", 1, "s_a"), 2.9), "crosslinks.explicit[1].s_a: arc length 2.9"),
    (_set(("crosslinks", "explicit", 1, "s_b"), -0.1), "crosslinks.explicit[1].s_b: arc length -0.1"),
    (_set(("crosslinks", "explicit", 1, "s_b"), 2.4 + 2e-6), "crosslinks.explicit[1]: the two points do not coincide"),
    (_set(("crosslinks", "explicit", 1, "shift"), [1, 0]), "crosslinks.explicit[1]: the two points do not coincide"),
    (_set(("crosslinks", "explicit", 1, "shift"), [1.0, 0]), "crosslinks.explicit[1].shift[0]: input should be a valid integer"),
    (_set(("crosslinks", "explicit", 1, "shift"), [1]), "crosslinks.explicit[1].shift: expected two integers"),
    (_delete(("crosslinks", "explicit", 1, "shift")), "crosslinks.explicit[1].shift: field required"),
    (_set(("crosslinks", "explicit", 1, "x"), 0), "crosslinks.explicit[1]: unknown key(s) ['x']"),
    (_set(("crosslinks", "explicit", 1), {"a": 1, "s_a": 0.4, "b": 1, "s_b": 0.4, "shift": [0, 0]}),
     "crosslinks.explicit[1]: joins filament 1 to itself"),
    (_set(("discretization",), {"max_segment": 0.0}), "discretization.max_segment must be a positive length (μm)"),
    (_set(("discretization",), {"interior_nodes": -1}), "discretization.interior_nodes: input should be greater than or equal to 0"),
    (_set(("discretization",), {"interior_nodes": 1.5}), "discretization.interior_nodes: input should be a valid integer"),
    (_set(("discretization",), {"segments": 3}), "discretization: unknown key(s) ['segments']"),
    # limits that keep absurd input from exhausting memory or overflowing
    (_set(("discretization",), {"max_segment": 1e-300}), "discretization.max_segment = 1e-300 is outside its stated range [0.001, 10000] μm"),
    (_set(("discretization",), {"interior_nodes": 10**30}), "discretization.interior_nodes = 1e+30 is outside its stated range [0, 100]"),
    (_set(("filaments", 3, "points"), [[0.5, 0.5], [1e6, 0.5]]),
     "filaments[3].points[1]: lies more than 1000 box lengths from the box"),
    (_set(("box", "Lx"), 1e308), "box.Lx: input should be less than or equal to 1000000000"),
    (_set(("crosslinks", "explicit", 0, "shift"), [2**50, 0]), "crosslinks.explicit[0].shift[0]: input should be less than or equal to 1099511627776"),
]


@pytest.mark.parametrize("mutate, msg", BAD)
def test_bad_input(mutate, msg, tmp_path):
    doc = _mutated(mutate)
    with pytest.raises(InputError) as exc:
        sio.read_filaments_json(doc)
    assert msg in str(exc.value)
    # same error from a file (with the file name in front; json.dumps writes 1e400 as Infinity)
    p = tmp_path / "bad.json"
    text = json.dumps(doc)
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as exc:
        sio.read_filaments_json(p)
    assert str(p) in str(exc.value)
    if "Infinity" not in text:
        assert msg in str(exc.value)


def test_valid_base_document_is_valid():
    imp = sio.read_filaments_json(_mutated(lambda d: None))
    assert imp.explicit.n == 2
    # the tolerance: 0.5e-6 μm off is accepted
    imp = sio.read_filaments_json(_mutated(_set(("crosslinks", "explicit", 1, "s_b"), 2.4 + 5e-7)))
    assert imp.explicit.sb[1] == 2.4 + 5e-7


@pytest.mark.parametrize("text, msg", [
    ("{not json", "malformed JSON"),
    ('{"format": "semiflex-filaments", "version": 1, "version": 1}', "duplicate key 'version'"),
    ('{"box": {"Lx": NaN}}', "NaN is not a valid JSON number"),
    ('{"box": {"Lx": -Infinity}}', "-Infinity is not a valid JSON number"),
    ('{"format": "semiflex-filaments"}', "version: this semiflex reads version 1, got None"),
    ('{"a": ' + "[" * 100000 + "]" * 100000 + "}", "malformed JSON: nested too deeply"),
])
def test_bad_json_text(text, msg):
    with pytest.raises(InputError) as exc:
        sio.read_filaments_json(text)
    assert str(exc.value).startswith("JSON text: ") and msg in str(exc.value)


def test_bad_json_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        sio.read_filaments_json(tmp_path / "missing.json")
    p = tmp_path / "latin1.json"
    p.write_bytes(b'{"format": "\xe9"}')
    with pytest.raises(InputError, match="not UTF-8"):
        sio.read_filaments_json(p)
    p.write_text("[1, 2]")
    with pytest.raises(InputError, match=r"\(top level\): expected an object"):
        sio.read_filaments_json(p)
    with pytest.raises(InputError, match="expected a path"):
        sio.read_filaments_json(42)


def test_species_without_filaments_needs_lengths():
    doc = grid_doc()
    doc["species"].append({"name": "lonely", "mu": 1.0, "kappa": 1.0})
    with pytest.raises(InputError, match=r"species\[1\].lengths: required"):
        sio.read_filaments_json(doc)
    doc["species"][1]["lengths"] = {"kind": "mono", "L": 2.0}
    assert sio.read_filaments_json(doc).species[1].lengths == Monodisperse(2.0)


def test_input_is_not_modified():
    doc = grid_doc()
    before = copy.deepcopy(doc)
    sio.read_filaments_json(doc)
    assert doc == before


# ----------------------------------------------------------------------------- CSV
def test_csv_round_trip_filamentset(tmp_path):
    imp = sio.read_filaments_json(grid_doc(kink=True))
    fs = imp.filaments
    p = tmp_path / "f.csv"
    sio.write_filaments_csv(fs, p, species=imp.species)
    text = p.read_text()
    assert text.splitlines()[0] == "filament,species,x,y"
    assert text.splitlines()[1] == "0,a,0.2,0.5"
    back = sio.read_filaments_csv(p, imp.box, imp.species)
    for name in ("vertex_ptr", "vertices", "species"):
        assert np.array_equal(getattr(back, name), getattr(fs, name)), name
    with pytest.raises(InputError, match="pass species="):
        sio.write_filaments_csv(fs, p)


def test_csv_round_trip_network(built, tmp_path):
    _, net, _ = built
    p = tmp_path / "n.csv"
    sio.write_filaments_csv(net, p)
    fs = sio.read_filaments_csv(p, net.box, ["actin", "mt"])
    src = net.source
    idx = net.filament_source
    assert fs.n_filaments == net.n_filaments
    assert np.array_equal(fs.species, src.species[idx])
    assert np.array_equal(fs.vertices.reshape(-1, 2, 2), src.vertices.reshape(-1, 2, 2)[idx])
    # the re-read filaments carry the same crossings as the network's own source filaments
    c = find_crossings(fs)
    assert c.n >= net.n_crosslinks


def test_csv_species_names_with_commas(tmp_path):
    sp = (Species("a, b", 1.0, 1e-4, Monodisperse(3.6)),)
    fs = sio.read_filaments_json(grid_doc()).filaments
    p = tmp_path / "q.csv"
    sio.write_filaments_csv(fs, p, species=sp)
    back = sio.read_filaments_csv(p, Box.square(3.0), sp)
    assert np.array_equal(back.vertices, fs.vertices)


CSV_HEAD = "filament,species,x,y\n"
GOOD_ROWS = "0,a,0.2,0.5\n0,a,3.8,0.5\n7,a,0.5,0.2\n7,a,0.5,3.8\n"


@pytest.mark.parametrize("text, msg", [
    ("", "line 1: empty file"),
    ("x,y\n0,0\n", "line 1: header must be exactly filament,species,x,y"),
    (CSV_HEAD, "filaments: the file has no vertex rows"),
    (CSV_HEAD + "0,a,0.2\n", "line 2: expected 4 columns"),
    (CSV_HEAD + "zero,a,0.2,0.5\n", "line 2, column filament: not an integer"),
    (CSV_HEAD + "0,b,0.2,0.5\n", "line 2, column species: unknown species 'b'"),
    (CSV_HEAD + "0,a,0.2,abc\n", "line 2, column y: not a number"),
    (CSV_HEAD + "0,a,nan,0.5\n0,a,1,1\n", "line 2, column x: must be finite"),
    (CSV_HEAD + "0,a,0.2,0.5\n0,a,1e999,1\n", "line 3, column x: must be finite"),
    (CSV_HEAD + GOOD_ROWS + "0,a,1.0,1.0\n", "line 6, column filament: filament 0 appears again"),
    (CSV_HEAD + "0,a,0.2,0.5\n0,c,1.0,1.0\n", "line 3, column species: species 'c' differs"),
    (CSV_HEAD + GOOD_ROWS + "3,a,1.0,1.0\n", "filament 3 points: need at least 2 points"),
    (CSV_HEAD + "0,a,3.2,0.5\n0,a,1.0,1.0\n", "filament 0 points[0]: first point"),
    (CSV_HEAD + "0,a,0.2,0.5\n0,a,0.2,0.5\n", "filament 0 points[1]: repeats the previous point"),
])
def test_csv_bad_input(tmp_path, text, msg):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError) as exc:
        sio.read_filaments_csv(p, Box.square(3.0), [Species("a", 1.0, 1.0, Monodisperse(1.0)), "c"])
    assert msg in str(exc.value)
    assert str(p) in str(exc.value)


def test_csv_good_and_blank_lines(tmp_path):
    p = tmp_path / "ok.csv"
    p.write_text(CSV_HEAD + GOOD_ROWS.replace("7,a,0.5,0.2\n", "\n7,a,0.5,0.2\n"))
    fs = sio.read_filaments_csv(p, Box.square(3.0), ["a"])
    assert fs.n_filaments == 2 and fs.vertex_ptr.tolist() == [0, 2, 4]
    with pytest.raises(InputError, match="no such file"):
        sio.read_filaments_csv(tmp_path / "none.csv", Box.square(3.0), ["a"])


def test_json_file_written_atomically(built, tmp_path, monkeypatch):
    mode, net, _ = built
    p = tmp_path / "n.json"
    p.write_text("previous")
    monkeypatch.setattr(sio, "dumps_filaments_json", lambda d: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        sio.network_to_json(net, p, verify=False, **SETTINGS[mode])
    assert p.read_text() == "previous" and os.listdir(tmp_path) == ["n.json"]


def test_docs_example():
    """The JSON example in docs/formats.md is valid and gives the crosslinks it describes."""
    import re
    from pathlib import Path

    md = Path(__file__).resolve().parents[1] / "docs" / "formats.md"
    if not md.exists():
        pytest.skip("docs/formats.md not present")
    blocks = re.findall(r"```json\n(.*?)```", md.read_text(encoding="utf-8"), re.S)
    doc = json.loads(blocks[0])
    net, report = sio.build_from_json(json.dumps(doc))
    assert net.n_crosslinks == 11 and report.n_crossings == 11
    snippet = json.loads("{" + blocks[1] + "}")["crosslinks"]
    doc["crosslinks"] = snippet
    imp = sio.read_filaments_json(doc)  # the two shown crosslinks coincide as documented
    assert imp.explicit.n == 2 and imp.explicit.shift.tolist() == [[0, 0], [1, 0]]
