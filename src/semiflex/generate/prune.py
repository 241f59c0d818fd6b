"""Crosslink rules, the minimum-spacing rule and pruning of what cannot carry load.

All functions act on the filament-level :class:`Crossings` table (before discretisation)
and return new tables plus counts, so the build report can say what was removed and why.
"""

from __future__ import annotations

import numpy as np

from semiflex.generate.crossings import Crossings
from semiflex.network import spacing_of_points


def entries(c: Crossings):
    """Per-filament crossing entries (filament, arc, crossing id), sorted by filament then arc."""
    f = np.concatenate([c.fa, c.fb])
    s = np.concatenate([c.sa, c.sb])
    cid = np.concatenate([np.arange(c.n), np.arange(c.n)])
    o = np.lexsort((s, f))
    return f[o], s[o], cid[o]


def mean_crosslink_spacing(c: Crossings, n_filaments: int,
                           junctions: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, np.ndarray]:
    """ℓ_c of a crossing table (:func:`semiflex.network.spacing_of_points`), μm, NaN without two
    points on any filament; and the number of entries per filament.

    ``junctions`` None: entries at one arc of a filament are one crosslink point (lines that
    cross at one point: a lattice site of k lines is listed as k(k − 1)/2 pairwise crossings;
    counting each entry put an exported FCC lattice's ℓ_c at 0.12 μm instead of its bond,
    0.71 μm). Else (in a's frame, in b's frame), (c.n, D) each, μm: where each crosslink sits
    (3D rod contacts: the pin at the contact midpoint); entries at one arc are one point only if their
    crosslinks sit at one place too. Two rods that pass within r_c of a rod's end both clamp
    to that end (arc 0 or L) but are two pins at two midpoints, two vertices of the kinked rod,
    and two contacts of (3D.5); merged, they made the build report's ℓ_c 0.8 % longer at
    r_c/L = 0.033 (examples/mono3d.toml)."""
    if junctions is None:
        f, s, _ = entries(c)
        return spacing_of_points(f, s, n_filaments), np.bincount(f, minlength=n_filaments)
    f = np.concatenate([c.fa, c.fb])
    s = np.concatenate([c.sa, c.sb])
    n = np.bincount(f, minlength=n_filaments)
    w = np.concatenate([np.asarray(junctions[0], float), np.asarray(junctions[1], float)])
    o = np.lexsort((*w.T[::-1], s, f))
    return spacing_of_points(f[o], s[o], n_filaments, key=w[o]), n


def apply_rule(c: Crossings, filament_species: np.ndarray, allowed: np.ndarray) -> tuple[Crossings, int]:
    """Keep crossings whose species pair may crosslink (``allowed`` (n_sp, n_sp) bool)."""
    ok = allowed[filament_species[c.fa], filament_species[c.fb]]
    return c.subset(ok), int((~ok).sum())


def enforce_min_spacing(c: Crossings, min_spacing: float) -> tuple[Crossings, int]:
    """Drop crosslinks closer than ``min_spacing`` (μm) along a filament (Sec. 2.1.4).

    Of every too-close consecutive pair the later one along the filament is dropped, in
    passes until no pair is closer than the limit. Returns the table and the number dropped.
    """
    if min_spacing <= 0 or c.n == 0:
        return c, 0
    alive = np.ones(c.n, bool)
    f_all, s_all, cid_all = entries(c)  # sorted once: dropping entries keeps the order
    while True:
        keep = alive[cid_all]
        f, s, cid = f_all[keep], s_all[keep], cid_all[keep]
        close = (f[1:] == f[:-1]) & (np.diff(s) < min_spacing)
        if not close.any():
            break
        later = cid[1:][close]
        earlier = cid[:-1][close]
        # do not drop a crossing whose partner in the pair is itself being dropped this pass
        drop = later[~np.isin(earlier, later)]
        if drop.size == 0:
            # every close pair's earlier crosslink is itself a later one: the pairs form
            # cycles (e.g. three filaments crossing in a tiny triangle). Break every
            # cluster of close pairs at its first later crosslink in the same pass
            # (one per pass made the rule O(N²) in dense networks).
            _, lab = connected_components(c.n, earlier, later)
            _, first = np.unique(lab[later], return_index=True)
            drop = later[first]
        alive[drop] = False
    return c.subset(alive), int((~alive).sum())


def prune_degree(c: Crossings, n_filaments: int) -> tuple[Crossings, np.ndarray, int]:
    """Iteratively remove filaments crosslinked at fewer than 2 distinct points and their
    crosslinks. Points, not crosslinks: several filaments through one point (a lattice node,
    or explicit crosslinks of three filaments at one spot) are one node of each of them, and a
    filament held at one node only carries no load (and would be a chain of one node).

    Returns the table, the boolean mask of surviving filaments and the number of
    filaments removed (those that had ≥ 1 crossing at the start count too).
    """
    alive = np.ones(n_filaments, bool)
    f, s, cid = entries(c)  # sorted by filament, then arc, once: removals keep the order
    live = np.ones(c.n, bool)
    while True:
        k = live[cid]
        fk, sk = f[k], s[k]
        new = np.ones(fk.size, bool)
        new[1:] = (fk[1:] != fk[:-1]) | (sk[1:] != sk[:-1])
        points = np.bincount(fk[new], minlength=n_filaments)
        dead = alive & (points < 2)
        if not dead.any():
            break
        alive &= ~dead
        live &= alive[c.fa] & alive[c.fb]
    return c.subset(live), alive, int((~alive).sum())


def connected_components(n: int, a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the undirected graph on ``n`` nodes with edges ``a[i]``–``b[i]``
    (self-loops and repeated edges allowed): (their number, each node's component, shape (n,)),
    numbered 0, 1, … in the order of their smallest node, as
    ``scipy.sparse.csgraph.connected_components(directed=False)`` numbers them."""
    roots, label = np.unique(component_labels(n, a, b), return_inverse=True)
    return int(roots.size), label.reshape(n)


def component_labels(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of the undirected graph on ``n`` nodes with edges ``a[i]``–``b[i]``:
    each node's label is the smallest node index of its component, shape (n,).

    Hooking of tree roots onto the smallest neighbouring root, then pointer jumping, repeated
    until no edge joins two trees (a few rounds, each O(edges) in numpy). Written here rather than
    calling ``scipy.sparse.csgraph.connected_components`` only because importing csgraph loads
    scipy.sparse.linalg and scipy.linalg (0.13 s, as long as the linear response of a 15k-DOF
    network: issue 16's start-up of ``semiflex shear config.toml``); tests/test_prune.py checks
    it against csgraph on random graphs.
    """
    label = np.arange(n)
    a = np.asarray(a, np.int64)
    b = np.asarray(b, np.int64)
    while True:
        la, lb = label[a], label[b]
        join = la != lb
        if not join.any():
            return label
        la, lb = la[join], lb[join]
        low = np.minimum(la, lb)
        np.minimum.at(label, la, low)  # roots hook onto the smaller root: pointers only decrease,
        np.minimum.at(label, lb, low)  # so the forest stays acyclic
        while True:
            up = label[label]
            if np.array_equal(up, label):
                break
            label = up


def _image_offsets(n: int, a: np.ndarray, b: np.ndarray, shift: np.ndarray, root: int) -> tuple[np.ndarray, np.ndarray]:
    """Breadth-first spanning tree of ``root``'s component with each node's periodic image offset
    (offset_b = offset_a + shift along an edge a→b; the reverse edge carries −shift).
    Returns (the component's nodes in BFS order, offsets (n, D) int64: zero outside it)."""
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    sh = np.concatenate([shift, -shift])
    o = np.argsort(src, kind="stable")
    dst, sh = dst[o], sh[o]
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
    off = np.zeros((n, shift.shape[1]), np.int64)
    seen = np.zeros(n, bool)
    seen[root] = True
    frontier = np.array([root], np.int64)
    layers = [frontier]
    while frontier.size:
        start, count = indptr[frontier], indptr[frontier + 1] - indptr[frontier]
        total = int(count.sum())
        if total == 0:
            break
        # the edge ids of every frontier node, as one index array
        edge = np.repeat(start - np.cumsum(count) + count, count) + np.arange(total)
        parent = np.repeat(frontier, count)
        child = dst[edge]
        new = ~seen[child]
        child, parent, edge = child[new], parent[new], edge[new]
        child, first = np.unique(child, return_index=True)  # one tree edge per newly reached node
        off[child] = off[parent[first]] + sh[edge[first]]
        seen[child] = True
        frontier = child
        layers.append(frontier)
    return np.concatenate(layers), off


def spanning_cluster(c: Crossings, alive: np.ndarray) -> tuple[np.ndarray, int]:
    """Filaments of the cluster that wraps the periodic box in every direction.

    Each connected cluster of filaments (linked by crosslinks) is tested for winding: with
    a spanning tree fixing each filament's image offset, every other crosslink closes a
    loop whose net image shift is a winding vector; the cluster spans if these vectors
    have rank D (2 or 3, the columns of ``shift``). At most one cluster can wrap every way. Returns
    (mask of its filaments, number of clusters dropped); the mask is all False if none spans.
    """
    n = alive.size
    keep = np.zeros(n, bool)
    if c.n == 0:
        return keep, 0
    label = component_labels(n, c.fa, c.fb)
    sizes = np.bincount(label[alive], minlength=n)
    for comp in np.argsort(-sizes, kind="stable"):
        if sizes[comp] == 0:
            break
        root = int(np.flatnonzero((label == comp) & alive)[0])
        order, off = _image_offsets(n, c.fa, c.fb, c.shift, root)
        in_comp = label[c.fa] == comp
        cyc = off[c.fa[in_comp]] + c.shift[in_comp] - off[c.fb[in_comp]]
        D = c.shift.shape[1]
        if cyc.size and np.linalg.matrix_rank(cyc.astype(float).T @ cyc.astype(float)) == D:
            keep[order] = True
            break
    n_clusters = int(np.sum(sizes > 0))
    return keep, n_clusters - (1 if keep.any() else 0)
