"""Network integrity (issue #15): no silently wrong modulus from an imported or loaded network.

* Polyline vertices at a crosslink are that crosslink's node: a network given with every node
  as a vertex imports as exactly that discrete model, with the G of the same network built
  from straight filaments.
* A network file whose tables disagree with each other (in range, but permuted or edited) is
  refused, naming the dataset; the untouched file gives the same G.
* Segments too short to compute with are refused, whatever built them.
"""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, InputError, Monodisperse, Species
from semiflex import store
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network, network_from_filaments
from semiflex.generate.crossings import Crossings
from semiflex.filaments import FilamentSet
from semiflex.energy.model import EnergyModel
from semiflex.io import network_to_json, read_filaments_json
from semiflex.network import MIN_SEGMENT_RTOL, Network
from semiflex.solve.response import linear_response

A = Species.from_bending_length("a", 1.0, 0.02, Monodisperse(2.0))
B = Species.from_bending_length("b", 3.0, 0.05, Monodisperse(2.5))


def G_of(net) -> float:
    return linear_response(EnergyModel(net)).G


# ============================================================================ item 1: vertices at pins
@pytest.fixture(scope="module")
def straight():
    """A small pin network (interior_nodes = 0) and its JSON export with explicit crosslinks."""
    spec = NetworkSpec(Box.square(5.0), (A,), (Density(L_over_lc=15.0),), interior_nodes=0,
                       crosslinks=CrosslinkSpec(min_spacing=0.01), seed=2)
    net, _ = build_network(spec)
    return net, network_to_json(net, interior_nodes=0)


def _with_vertices(doc: dict, at_vertex_arcs: bool) -> dict:
    """The same network with every crosslink of a filament given as a polyline vertex.

    The vertices are the straight filament's points at the crosslink arcs, so the geometry is
    unchanged. ``at_vertex_arcs``: rewrite each crosslink's arc as the polyline's own arc of
    that vertex (exactly coincident); otherwise keep the straight-filament arcs (coincident
    to rounding, ~1e-16 μm)."""
    fils = [dict(f) for f in doc["filaments"]]
    arcs: dict[int, list[float]] = {i: [] for i in range(len(fils))}
    for x in doc["crosslinks"]["explicit"]:
        arcs[x["a"]].append(x["s_a"])
        arcs[x["b"]].append(x["s_b"])
    vertex_arc: dict[int, dict[float, float]] = {}
    for i, f in enumerate(fils):
        p0, p1 = np.array(f["points"], float)
        L = float(np.hypot(*(p1 - p0)))
        inner = sorted(s for s in set(arcs[i]) if 0.0 < s < L)
        pts = np.array([p0] + [p0 + s / L * (p1 - p0) for s in inner] + [p1])
        f["points"] = pts.tolist()
        va = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        vertex_arc[i] = dict(zip(inner, va[1:-1].tolist()))
    explicit = []
    for x in doc["crosslinks"]["explicit"]:
        y = dict(x)
        if at_vertex_arcs:
            y["s_a"] = vertex_arc[x["a"]].get(x["s_a"], x["s_a"])
            y["s_b"] = vertex_arc[x["b"]].get(x["s_b"], x["s_b"])
        explicit.append(y)
    out = dict(doc, filaments=fils, crosslinks=dict(doc["crosslinks"], explicit=explicit))
    out["discretization"] = {"max_segment": None, "interior_nodes": 0}
    return out


@pytest.mark.parametrize("at_vertex_arcs", [True, False], ids=["exact", "rounding"])
def test_every_node_given_as_vertex_imports_as_that_model(straight, at_vertex_arcs):
    net, doc = straight
    poly_doc = _with_vertices(doc, at_vertex_arcs)
    n_vertices = sum(len(f["points"]) - 2 for f in poly_doc["filaments"])
    assert n_vertices > 0.8 * net.n_crosslinks  # most crosslinks are now also vertices
    net2, _ = read_filaments_json(poly_doc).build()
    # exactly the discrete model: same nodes, same chains, same segments
    assert net2.n_nodes == net.n_nodes
    np.testing.assert_array_equal(net2.filament_ptr, net.filament_ptr)
    np.testing.assert_array_equal(net2.filament_nodes, net.filament_nodes)
    (s1, d1, _), (s2, d2, _) = net.segments, net2.segments
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_allclose(d2, d1, rtol=0, atol=1e-12)
    # and the same modulus (the straight network's G is an independent computation)
    assert G_of(net2) == pytest.approx(G_of(net), rel=1e-9)
    # the round trip network → JSON → network works and keeps it
    net3, _ = read_filaments_json(network_to_json(net2)).build()
    assert net3.n_nodes == net2.n_nodes
    np.testing.assert_array_equal(net3.filament_nodes, net2.filament_nodes)
    assert G_of(net3) == pytest.approx(G_of(net), rel=1e-9)


def test_vertices_at_pins_with_interior_nodes(straight):
    """interior_nodes > 0: the polyline network has the straight network's G (the spans
    between pins get their interior nodes; vertices at the pins add none)."""
    net, doc = straight
    for k in (1, 2):
        d = dict(doc, discretization={"max_segment": None, "interior_nodes": k})
        ref, _ = read_filaments_json(d).build()
        p = _with_vertices(doc, False)
        p["discretization"] = {"max_segment": None, "interior_nodes": k}
        poly, _ = read_filaments_json(p).build()
        assert poly.n_nodes == ref.n_nodes
        assert G_of(poly) == pytest.approx(G_of(ref), rel=1e-9)


def test_straight_interior_node_placement_unchanged():
    """Straight filaments with interior_nodes > 0: the interior nodes of every span sit at
    start + d·j/(k+1), as an independent loop over the pins computes them."""
    spec = NetworkSpec(Box.square(5.0), (A,), (Density(L_over_lc=12.0),), interior_nodes=2,
                       crosslinks=CrosslinkSpec(min_spacing=0.01), seed=5,
                       max_segment_lb=0)  # interior_nodes alone (the ℓ_b rule off)
    net, _ = build_network(spec)
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[net.xl_node] = True
    ptr = net.filament_ptr
    for i in range(net.n_filaments):
        arcs = net.filament_arc[ptr[i]:ptr[i + 1]]
        flags = is_xl[net.filament_nodes[ptr[i]:ptr[i + 1]]]
        pins = np.flatnonzero(flags)
        for a, b in zip(pins[:-1], pins[1:]):
            assert b - a == 3
            want = arcs[a] + (arcs[b] - arcs[a]) * np.arange(1, 3) / 3
            np.testing.assert_allclose(arcs[a + 1:b], want, rtol=0, atol=1e-12)


@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # box-spanning hand-made lines
@pytest.mark.parametrize("mode", ["pin", "spring"])
def test_polyline_vertex_where_a_regular_node_would_be(mode):
    """A collinear vertex placed exactly where the straight filament's regular node is (pins:
    the interior node at a span's midpoint; springs: a node of the uniform grid). The vertex
    is a node, there is no zero-length segment, every segment is ≤ max_segment."""
    box = Box.square(3.0)
    h = 0.1
    lines = [[[0.1, 1.5], [3.7, 1.62]],  # H0: straight, tilted, wraps in x
             [[0.1, 0.7], [2.9, 0.7]], [[0.45, 0.1], [0.45, 2.9]],
             [[1.0, 0.1], [1.2, 3.9]], [[2.65, 0.1], [2.65, 2.9]]]

    def fset(lines):
        ptr = np.concatenate([[0], np.cumsum([len(p) for p in lines])])
        return FilamentSet(box, ptr, np.concatenate([np.array(p, float) for p in lines]),
                           np.zeros(len(lines), int))

    xl = CrosslinkSpec(mode=mode, k=5.0, min_spacing=0.0)
    kw = dict(crosslinks=xl, max_segment=h if mode == "spring" else None, interior_nodes=1)
    ref, _ = network_from_filaments(fset(lines), (A,), **kw)
    arcs0 = ref.filament_arc[ref.filament_ptr[0]:ref.filament_ptr[1]]
    v_arc = arcs0[3]  # pins: a span midpoint (interior_nodes = 1); springs: a grid node
    is_xl = np.isin(ref.filament_nodes[ref.filament_ptr[0] + 3], ref.xl_node)
    assert not is_xl
    p0, p1 = np.array(lines[0][0]), np.array(lines[0][1])
    v = p0 + v_arc / np.hypot(*(p1 - p0)) * (p1 - p0)
    bent = [[lines[0][0], v.tolist(), lines[0][1]]] + lines[1:]
    net, _ = network_from_filaments(fset(bent), (A,), **kw)
    _, d0, _ = net.segments
    ln = np.hypot(*d0.T)
    assert ln.min() > 0.01
    if mode == "spring":
        assert ln.max() <= h + 1e-12
    arcs = net.filament_arc[net.filament_ptr[0]:net.filament_ptr[1]]
    assert np.min(np.abs(arcs - net.source.vertex_arc[1])) == 0.0  # the vertex is a node
    assert G_of(net) == pytest.approx(G_of(ref), rel=2e-2)  # same geometry, finer nodes


def test_zero_length_segment_refused():
    """Whatever builds it, a Network with a segment far below the median is refused."""
    spec = NetworkSpec(Box.square(5.0), (A,), (Density(L_over_lc=12.0),), interior_nodes=1,
                       crosslinks=CrosslinkSpec(min_spacing=0.01), seed=5)
    net, _ = build_network(spec)
    i = 1  # interior node of chain 0, moved next to its predecessor
    _, d0, _ = net.segments
    med = float(np.median(np.hypot(*d0.T)))
    fields = {k: getattr(net, k) for k in ("positions", "filament_ptr", "filament_nodes",
                                           "filament_species", "filament_source", "xl_filaments",
                                           "xl_arc", "xl_shift", "xl_node", "xl_segments",
                                           "xl_frac", "xl_k", "xl_r0")}
    for delta in (0.0, 0.1 * MIN_SEGMENT_RTOL * med):
        arc = net.filament_arc.copy()
        arc[i] = arc[i - 1] + delta
        pos = net.positions.copy()
        fsrc = net.filament_source[0]
        pos[net.filament_nodes[i]] = net.box.wrap(net.source.point_at([fsrc], [arc[i]]))[0]
        f = dict(fields, positions=pos)
        with pytest.raises(InputError, match="filament_arc: segment 0 .* below"):
            Network(box=net.box, species=net.species, source=net.source, crosslink_mode="pin",
                    filament_arc=arc, meta={}, **{k: v for k, v in f.items()})


@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # box-spanning hand-made lines
def test_close_crossings_without_min_spacing_refused_with_advice():
    """Two crossings 1e-7 μm apart (min_spacing = 0; farther apart than the 3e-9 μm within which
    crossings are one junction): a segment of 1e-7 μm, below 1e-6 × the median segment, is
    refused with a message that says how to avoid it, instead of a modulus computed on it."""
    box = Box.square(3.0)
    eps = 1e-7
    h0 = ((0.1, 1.5), (3.7, 1.62))  # tilted, wraps in x; V1 wraps in y
    y0 = h0[0][1] + (h0[1][1] - h0[0][1]) / (h0[1][0] - h0[0][0]) * (0.45 + eps - h0[0][0])
    lines = [h0, ((0.1, 0.7), (2.9, 0.7)), ((0.45, 0.1), (0.45, 2.9)),
             ((1.0, 0.1), (1.2, 3.9)), ((2.65, 0.1), (2.65, 2.9)),
             ((0.05 + eps, y0 - 0.4), (0.85 + eps, y0 + 0.4))]  # crosses H0 at x = 0.45 + eps
    v = np.array([p for ln in lines for p in ln], float)
    fs = FilamentSet(box, np.arange(0, 2 * len(lines) + 1, 2), v, np.zeros(len(lines), int))
    with pytest.raises(InputError, match="min_spacing"):
        network_from_filaments(fs, (A,), crosslinks=CrosslinkSpec(min_spacing=0.0), interior_nodes=0,
                               max_segment_lb=0)  # one element per span: median segment ≈ 0.5 μm
    # with the dissertation's minimum spacing the close pin is dropped and the network builds
    net, rep = network_from_filaments(fs, (A,), crosslinks=CrosslinkSpec(min_spacing=0.003),
                                      interior_nodes=0, max_segment_lb=0)
    assert rep.removed["crosslinks_min_spacing"] >= 1


# ============================================================================ item 2: HDF5 consistency
@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(mode → (network, path)) of a small two-species pin network and a spring network."""
    out = {}
    d = tmp_path_factory.mktemp("integrity")
    pin = NetworkSpec(Box.square(6.0), (A, B), (Density(L_over_lc=12.0), Density(count=25)),
                      crosslinks=CrosslinkSpec(min_spacing=0.01), seed=3)
    spring = NetworkSpec(Box.square(6.0), (A,), (Density(L_over_lc=12.0),),
                         crosslinks=CrosslinkSpec(mode="spring", k=50.0), max_segment=0.15, seed=3)
    for mode, spec in (("pin", pin), ("spring", spring)):
        net, rep = build_network(spec)
        p = d / f"{mode}.h5"
        store.save_network(p, net, rep)
        out[mode] = (net, p)
    return out


def _swap_rows(a, i, j):
    a = a.copy()
    a[[i, j]] = a[[j, i]]
    return a


def _two_chain_entries(net, interior=True):
    """Entry indices of two interior nodes on different chains."""
    ptr = net.filament_ptr
    return int(ptr[0] + 1), int(ptr[1] + 1)


def _pin_corruptions(net):
    """(name, dataset, new value) edits that keep every value in its documented range."""
    nx, nf = net.n_crosslinks, net.n_filaments
    ptr = net.filament_ptr
    xf = net.xl_filaments
    i_diff = int(np.flatnonzero(net.xl_arc[:, 0] != net.xl_arc[:, 1])[0])
    j_other = int(np.flatnonzero((xf[:, 0] != xf[0, 0]) & (xf[:, 1] != xf[0, 1]))[0])
    long_chain = int(np.flatnonzero(np.diff(ptr) >= 4)[0])
    e0, e1 = _two_chain_entries(net)
    sp_other = int(np.flatnonzero(net.filament_species != net.filament_species[0])[0])
    arc_mid = net.filament_arc.copy()
    k = int(ptr[long_chain] + 1)
    arc_mid[k] = 0.5 * (arc_mid[k] + arc_mid[k + 1])  # still monotone, node not moved
    arc_perm = net.filament_arc.copy()
    arc_perm[[k, k + 1]] = arc_perm[[k + 1, k]]
    xl_arc_nudge = net.xl_arc.copy()
    xl_arc_nudge[3, 0] += 0.01
    ptr_moved = ptr.copy()
    ptr_moved[1] += 1 if ptr[2] - ptr[1] > 2 else -1
    xls = net.xl_shift.copy()
    xls[0, 0] += 1
    nodes_swap = net.filament_nodes.copy()
    nodes_swap[[e0, e1]] = nodes_swap[[e1, e0]]
    xf_cols = xf.copy()
    xf_cols[i_diff] = xf_cols[i_diff, ::-1]
    fs_perm = _swap_rows(net.filament_source, 0, 1)
    return [
        ("permute filament_source", "filament_source", fs_perm),
        ("permute xl_filaments rows", "xl_filaments", _swap_rows(xf, 0, j_other)),
        ("swap xl_filaments columns", "xl_filaments", xf_cols),
        ("permute positions rows", "positions", _swap_rows(net.positions, net.filament_nodes[e0],
                                                           net.filament_nodes[e1])),
        ("permute filament_arc in a chain", "filament_arc", arc_perm),
        ("move an interior filament_arc", "filament_arc", arc_mid),
        ("permute filament_nodes", "filament_nodes", nodes_swap),
        ("permute xl_node", "xl_node", _swap_rows(net.xl_node, 0, nx - 1)),
        ("swap xl_arc columns", "xl_arc", np.where(np.arange(nx)[:, None] == i_diff,
                                                    net.xl_arc[:, ::-1], net.xl_arc)),
        ("nudge xl_arc", "xl_arc", xl_arc_nudge),
        ("change filament_species", "filament_species",
         np.where(np.arange(nf) == sp_other, net.filament_species[0], net.filament_species)),
        ("change xl_shift", "xl_shift", xls),
        ("move a filament_ptr boundary", "filament_ptr", ptr_moved),
        ("pin with xl_segments", "xl_segments", np.zeros_like(net.xl_segments)),
        ("pin with xl_frac", "xl_frac", np.full_like(net.xl_frac, 0.5)),
        ("pin with xl_k", "xl_k", np.ones_like(net.xl_k)),
        ("pin with xl_r0", "xl_r0", np.full_like(net.xl_r0, 0.01)),
        ("source species changed", "source/species",
         np.where(np.arange(net.source.n_filaments) == net.filament_source[sp_other],
                  net.filament_species[0], net.source.species)),
    ]


def _spring_corruptions(net):
    nx = net.n_crosslinks
    seg = net.xl_segments.copy()
    seg_m1 = seg.copy()
    seg_m1[0, 0] = -1  # the documented range [-1, M − F) allows it
    nodes, _, sfil = net.segments
    # a crosslink whose segment has a neighbour on the same chain
    i = int(np.flatnonzero(sfil[np.minimum(seg[:, 0] + 1, sfil.size - 1)] == sfil[seg[:, 0]])[0])
    seg_p1 = seg.copy()
    seg_p1[i, 0] += 1
    fr = net.xl_frac.copy()
    j = int(np.flatnonzero(np.abs(fr[:, 0] - 0.5) > 0.1)[0])
    fr[j, 0] = 1.0 - fr[j, 0]
    shared = net.filament_nodes.copy()
    shared[net.filament_ptr[1] + 1] = shared[1]
    i_diff = int(np.flatnonzero(net.xl_arc[:, 0] != net.xl_arc[:, 1])[0])
    r0 = net.xl_r0.copy()
    r0[2] = [0.01, 0.0]
    return [
        ("xl_segments = -1 in spring mode", "xl_segments", seg_m1),
        ("xl_segments on the neighbouring segment", "xl_segments", seg_p1),
        ("xl_frac mirrored", "xl_frac", fr),
        ("xl_node set in spring mode", "xl_node", np.zeros(nx, np.int64)),
        ("permute filament_source (springs)", "filament_source", _swap_rows(net.filament_source, 0, 1)),
        ("spring chains share a node", "filament_nodes", shared),
        ("swap xl_arc columns (springs)", "xl_arc", np.where(np.arange(nx)[:, None] == i_diff,
                                                              net.xl_arc[:, ::-1], net.xl_arc)),
        ("prestressed xl_r0", "xl_r0", r0),
    ]


def _edit(src_path, dst_path, dataset, value):
    import shutil

    import h5py

    shutil.copyfile(src_path, dst_path)
    with h5py.File(dst_path, "r+") as f:
        old = f[dataset]
        assert old.shape == np.shape(value) and old.dtype.kind == np.asarray(value).dtype.kind
        old[...] = value


def _cases():
    return ([("pin", i) for i in range(18)] + [("spring", i) for i in range(8)])


@pytest.mark.parametrize("mode,idx", _cases())
def test_inconsistent_file_refused(saved, tmp_path, mode, idx):
    net, path = saved[mode]
    cases = _pin_corruptions(net) if mode == "pin" else _spring_corruptions(net)
    assert len(cases) == (18 if mode == "pin" else 8)
    what, dataset, value = cases[idx]
    assert not np.array_equal(value, store.load_network(path).__getattribute__(dataset.split("/")[-1])
                              if "/" not in dataset else net.source.species), what
    bad = tmp_path / "bad.h5"
    _edit(path, bad, dataset, value)
    with pytest.raises(InputError) as exc:
        store.load_network(bad)
    msg = str(exc.value)
    assert str(bad) in msg
    assert "dataset '" in msg or "source" in msg, msg


def test_crosslink_mode_flipped_refused(saved, tmp_path):
    import shutil

    import h5py

    net, path = saved["pin"]
    bad = tmp_path / "flip.h5"
    shutil.copyfile(path, bad)
    with h5py.File(bad, "r+") as f:
        f.attrs["crosslink_mode"] = "spring"
    with pytest.raises(InputError, match="dataset 'xl_(k|node)'"):
        store.load_network(bad)


@pytest.mark.parametrize("mode", ["pin", "spring"])
def test_untouched_file_loads_with_the_same_G(saved, mode):
    net, path = saved[mode]
    back = store.load_network(path)
    assert G_of(back) == G_of(net)


# ============================================================================ item 4: duplicates
@pytest.mark.parametrize("mode", ["pin", "spring"])
def test_duplicate_explicit_crosslink_refused(straight, mode):
    _, doc = straight
    d = dict(doc)
    ex = list(doc["crosslinks"]["explicit"])
    x = ex[5]
    swapped = {"a": x["b"], "s_a": x["s_b"], "b": x["a"], "s_b": x["s_a"],
               "shift": [-x["shift"][0], -x["shift"][1]]}
    for dup in (dict(x), swapped):
        xl = {"mode": mode, "explicit": ex + [dup]}
        if mode == "spring":
            xl["k"] = 10.0
        d = dict(doc, crosslinks=xl,
                 discretization={"max_segment": 0.2 if mode == "spring" else None, "interior_nodes": 0})
        with pytest.raises(InputError, match=rf"crosslinks.explicit\[{len(ex)}\].*crosslinks.explicit\[5\]"):
            read_filaments_json(d)


@pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # box-spanning hand-made lines
def test_explicit_crossings_object_with_duplicates_refused():
    """The same check where a Crossings table is handed to the builder directly."""
    box = Box.square(3.0)
    lines = [((0.1, 1.5), (3.7, 1.62)), ((0.1, 0.7), (2.9, 0.7)), ((0.45, 0.1), (0.45, 2.9)),
             ((1.0, 0.1), (1.2, 3.9)), ((2.65, 0.1), (2.65, 2.9))]
    v = np.array([p for ln in lines for p in ln], float)
    fs = FilamentSet(box, np.arange(0, 2 * len(lines) + 1, 2), v, np.zeros(len(lines), int))
    from semiflex.generate import find_crossings

    c = find_crossings(fs)
    xl = CrosslinkSpec(mode="spring", k=1.0)
    network_from_filaments(fs, (A,), explicit=c, crosslinks=xl, max_segment=0.5)  # builds
    dup = Crossings(*(np.concatenate([getattr(c, k), getattr(c, k)[2:3]])
                      for k in ("fa", "fb", "sa", "sb", "shift")))
    with pytest.raises(InputError, match=rf"listed twice: filament {c.fa[2]} at arc"):
        network_from_filaments(fs, (A,), explicit=dup, crosslinks=xl, max_segment=0.5)


# ============================================================================ item 3: bounded memory and time
_LIMITED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 * 1024 ** 3, 2 * 1024 ** 3))
from semiflex.errors import InputError
try:
{body}
    print("OK")
except InputError as exc:
    print("InputError:", exc)
"""


def _run_limited(body: str, timeout: float = 120.0) -> str:
    """Run ``body`` (indented 4 spaces) in a fresh interpreter whose address space is capped at
    2 GiB; return its output. A MemoryError, a kill or a hang fails the test."""
    import subprocess
    import sys
    import textwrap

    code = _LIMITED.format(body=textwrap.indent(textwrap.dedent(body), "    "))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def _winding_doc() -> dict:
    """~2 KB of JSON: 20 filaments, each ~1100 box lengths long, in a 1 μm box."""
    fils = [{"species": "a", "points": [[0.05 * i + 0.01, 0.3], [900.0 + 0.3 * i, 700.0 - 0.2 * i]]}
            for i in range(20)]
    return {"format": "semiflex-filaments", "version": 1, "box": {"Lx": 1.0, "Ly": 1.0},
            "species": [{"name": "a", "mu": 1.0, "l_b": 0.01}], "filaments": fils}


def test_winding_json_refused_in_bounded_memory(tmp_path):
    import json

    p = tmp_path / "wind.json"
    p.write_text(json.dumps(_winding_doc()))
    assert p.stat().st_size < 2500
    out = _run_limited(f"""
        from semiflex.io import read_filaments_json
        read_filaments_json({str(p)!r}).build()
    """)
    assert out.startswith("InputError:") and "filaments: total length" in out and "cross about" in out
    # the crossing search itself refuses too (a FilamentSet handed to the builder directly)
    out = _run_limited(f"""
        import json, numpy as np
        from semiflex import Box
        from semiflex.generate import network_from_filaments
        from semiflex.filaments import FilamentSet
        from semiflex.species import Species, Monodisperse
        doc = json.load(open({str(p)!r}))
        pts = [np.array(f["points"]) for f in doc["filaments"]]
        fs = FilamentSet(Box.square(1.0), np.arange(0, 2 * len(pts) + 1, 2), np.concatenate(pts),
                         np.zeros(len(pts), int))
        network_from_filaments(fs, (Species("a", 1.0, 1e-4, Monodisperse(1.0)),))
    """)
    assert out.startswith("InputError: the crossing search would need to find about"), out


def test_piled_up_csv_refused_in_bounded_memory(tmp_path):
    """20 000 short filaments through one spot (a 1.5 MB CSV): the expected crossings are few,
    but every pair of them is a candidate in one cell (2e8 pairs, ~40 GB before the bound)."""
    rng = np.random.default_rng(0)
    n = 20000
    ang = rng.uniform(0, np.pi, n)
    c = 5.0 + rng.uniform(-0.01, 0.01, (n, 2))
    d = 0.05 * np.stack([np.cos(ang), np.sin(ang)], 1)
    lines = ["filament,species,x,y"]
    for i in range(n):
        for q in (c[i] - d[i], c[i] + d[i]):
            lines.append(f"{i},a,{float(q[0])!r},{float(q[1])!r}")
    p = tmp_path / "pile.csv"
    p.write_text("\n".join(lines) + "\n")
    out = _run_limited(f"""
        from semiflex import Box, Species, Monodisperse
        from semiflex.io import read_filaments_csv
        from semiflex.generate import network_from_filaments
        sp = Species("a", 1.0, 1e-4, Monodisperse(0.1))
        fs = read_filaments_csv({str(p)!r}, Box.square(10.0), [sp])
        network_from_filaments(fs, (sp,))
    """)
    assert out.startswith("InputError: the crossing search would need candidate pairs"), out
    assert "in one cell" in out


def test_node_count_refused_before_allocating():
    """interior_nodes = 10⁸ handed to the builder through the Python API (the readers cap it):
    ~10⁹ nodes, refused by the node count computed before the node arrays."""
    out = _run_limited("""
        import numpy as np
        from semiflex import Box, Species, Monodisperse
        from semiflex.generate import network_from_filaments
        from semiflex.filaments import FilamentSet
        lines = [((0.1, 1.5), (3.7, 1.62)), ((0.1, 0.7), (2.9, 0.7)), ((0.45, 0.1), (0.45, 2.9)),
                 ((1.0, 0.1), (1.2, 3.9)), ((2.65, 0.1), (2.65, 2.9))]
        v = np.array([p for ln in lines for p in ln], float)
        fs = FilamentSet(Box.square(3.0), np.arange(0, 11, 2), v, np.zeros(5, int))
        sp = Species.from_bending_length("a", 1.0, 0.02, Monodisperse(2.0))
        network_from_filaments(fs, (sp,), interior_nodes=10**8)
    """)
    assert out.startswith("InputError:") and "nodes" in out, out


def test_long_polyline_in_bounded_memory():
    """One polyline of 10⁶ vertices: arcs, lengths and points along it in a 2 GiB address
    space (vertex_arc used to loop in Python over the vertices: ~16 s per call)."""
    out = _run_limited("""
        import numpy as np
        from semiflex import Box
        from semiflex.filaments import FilamentSet
        n = 10**6
        rng = np.random.default_rng(0)
        v = np.cumsum(rng.normal(size=(n, 2)) * 0.005, axis=0)
        v -= v[0] - 5.0
        fs = FilamentSet(Box.square(10.0), np.array([0, n]), v, [0])
        L = fs.lengths[0]
        seg = np.hypot(*np.diff(v, axis=0).T)
        assert L == np.cumsum(seg)[-1]
        s = rng.uniform(0, L, 10**5)
        p = fs.point_at(np.zeros(s.size, int), s)
        arc = fs.vertex_arc
        i = np.searchsorted(arc, s, side="right") - 1
        t = (s - arc[i]) / (arc[i + 1] - arc[i])
        assert np.abs(p - (v[i] + t[:, None] * (v[i + 1] - v[i]))).max() < 1e-9
    """)
    assert out.strip() == "OK", out


def test_vertex_arc_is_the_per_filament_cumsum():
    """Mixed polyline lengths: each filament's arcs are its own cumulative edge lengths, bit
    for bit (independent of the other filaments), and point_at interpolates them exactly."""
    rng = np.random.default_rng(7)
    nv = np.concatenate([rng.integers(2, 9, 300), [5000, 2, 3000]])
    ptr = np.concatenate([[0], np.cumsum(nv)])
    v = np.cumsum(rng.normal(size=(ptr[-1], 2)) * 0.05, axis=0)
    v = v - np.repeat(v[ptr[:-1]], nv, axis=0) + np.repeat(rng.uniform(0, 4, (nv.size, 2)), nv, axis=0)
    fs = FilamentSet(Box.square(4.0), ptr, v, np.zeros(nv.size, int))
    for i in range(nv.size):
        w = v[ptr[i]:ptr[i + 1]]
        want = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w, axis=0).T))])
        np.testing.assert_array_equal(fs.vertex_arc[ptr[i]:ptr[i + 1]], want)
    # points at every vertex arc (the edge boundaries) and in between
    f = np.repeat(np.arange(nv.size), nv)
    np.testing.assert_allclose(fs.point_at(f, fs.vertex_arc), v, rtol=0, atol=1e-12)


def test_edge_too_short_to_change_the_arc_refused():
    """An edge of 2.2e-16 μm (one ulp of y = 1) at arc 4 μm (ulp 8.9e-16): the two vertices
    would have one arc position and point_at could not tell them apart."""
    w = np.array([[0.5, 1.0], [4.5, 1.0], [4.5, np.nextafter(1.0, 2.0)], [4.6, 2.0]])
    with pytest.raises(InputError, match="filament 0: edge 1 is too short to change the arc length"):
        FilamentSet(Box.square(5.0), [0, 4], w, [0])
    w = w.copy()
    w[2, 1] = 1.0 + 1e-12  # a short edge that does change the arc is a valid polyline
    assert np.all(np.diff(FilamentSet(Box.square(5.0), [0, 4], w, [0]).vertex_arc) > 0)


# ============================================================================ item 4: strict numbers, short messages
CSV_HEAD = "filament,species,x,y\n"


@pytest.mark.parametrize("bad, col", [("3_8", "x"), ("1_000.5", "x"), ("0x10", "x"), ("١٢", "x"),
                                      ("1e5000000", "x"), ("1.5.2", "y"), ("infinity", "y"),
                                      ("", "y")])
def test_csv_numbers_parsed_strictly(tmp_path, bad, col):
    x, y = (bad, "0.5") if col == "x" else ("0.5", bad)
    p = tmp_path / "n.csv"
    p.write_text(CSV_HEAD + f"0,a,{x},{y}\n0,a,1.0,1.0\n", encoding="utf-8")
    with pytest.raises(InputError, match=rf"line 2, column {col}: (not a number|must be finite)"):
        from semiflex.io import read_filaments_csv
        read_filaments_csv(p, Box.square(3.0), ["a"])


@pytest.mark.parametrize("lab", ["3_8", "+-3", "١", "1.0", "1" * 19])
def test_csv_labels_parsed_strictly(tmp_path, lab):
    from semiflex.io import read_filaments_csv

    p = tmp_path / "l.csv"
    p.write_text(CSV_HEAD + f"{lab},a,0.5,0.5\n{lab},a,1.0,1.0\n", encoding="utf-8")
    with pytest.raises(InputError, match="line 2, column filament: not an integer"):
        read_filaments_csv(p, Box.square(3.0), ["a"])


def test_csv_plain_decimals_accepted(tmp_path):
    from semiflex.io import read_filaments_csv

    p = tmp_path / "ok.csv"
    p.write_text(CSV_HEAD + "+7,a,.5,0.25e1\n+7,a, 1.,-0.5E-1 \n")
    fs = read_filaments_csv(p, Box.square(3.0), ["a"])
    np.testing.assert_array_equal(fs.vertices, [[0.5, 2.5], [1.0, -0.05]])


def _base_doc():
    return {"format": "semiflex-filaments", "version": 1, "box": {"Lx": 3.0, "Ly": 3.0},
            "species": [{"name": "a", "mu": 1.0, "l_b": 0.01}],
            "filaments": [{"species": "a", "points": [[0.2, 0.5], [2.8, 0.5]]}]}


@pytest.mark.parametrize("where", ["top", "species", "filament", "format", "mode", "points"])
def test_huge_user_strings_not_echoed(where):
    big = "k" * 10_000_000
    doc = _base_doc()
    if where == "top":
        doc[big] = 1
    elif where == "species":
        doc["species"][0]["name"] = big
    elif where == "filament":
        doc["filaments"][0]["species"] = big
    elif where == "format":
        doc["format"] = big
    elif where == "mode":
        doc["crosslinks"] = {"mode": big}
    else:
        doc["filaments"][0]["points"][1] = [big, 1.0]
    with pytest.raises(InputError) as exc:
        read_filaments_json(doc)
    assert len(str(exc.value)) < 1000, len(str(exc.value))


def test_huge_csv_species_not_echoed(tmp_path):
    from semiflex.io import read_filaments_csv

    p = tmp_path / "s.csv"
    p.write_text(CSV_HEAD + "0," + "z" * 100_000 + ",0.5,0.5\n")
    with pytest.raises(InputError, match="unknown species") as exc:
        read_filaments_csv(p, Box.square(3.0), ["a"])
    assert len(str(exc.value)) < 1000 + len(str(p))


def test_json_integer_with_too_many_digits():
    text = '{"format": "semiflex-filaments", "version": 1' + "0" * 5000 + "}"
    with pytest.raises(InputError, match="malformed JSON"):
        read_filaments_json(text)


def test_file_larger_than_the_limit_refused(tmp_path, monkeypatch):
    import json

    from semiflex import io as sio

    p = tmp_path / "f.json"
    p.write_text(json.dumps(_base_doc()))
    monkeypatch.setattr(sio, "_MAX_FILE_BYTES", 100)
    with pytest.raises(InputError, match="MiB"):
        read_filaments_json(str(p))


def test_export_needs_numeric_discretisation_in_meta(straight):
    """net.meta can come from a file: a max_segment string "3_8" is not read as 38."""
    import dataclasses

    net, _ = straight
    for bad in ({"max_segment": "3_8", "interior_nodes": 0}, {"max_segment": None, "interior_nodes": "1"},
                {"max_segment": None, "interior_nodes": 2.9}, {"max_segment": True, "interior_nodes": 0}):
        with pytest.raises(InputError, match="invalid discretisation settings"):
            network_to_json(dataclasses.replace(net, meta={"discretization": bad}))
