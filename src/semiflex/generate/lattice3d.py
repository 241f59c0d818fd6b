"""Diluted face-centred cubic (FCC) networks of straight filaments, the standard model of 3D
rigidity percolation in fibre networks (Broedersz et al., Nat. Phys. 7, 983 (2011); issue 18).

The FCC lattice of ``n`` conventional cells of side ``a`` per direction (4n³ nodes, 12 bonds of
length a/√2 per node) in a periodic cube of side n·a. Its bonds lie on straight lines along
the six ⟨110⟩ directions; every line closes on itself through the periodic box after 2n bonds.
Each bond is present with probability ``p``; the maximal runs of consecutive present bonds on a
line are the filaments (straight: stretching μ per bond, bending κ between consecutive bonds
of one filament, exactly as for the rods of the 2D model), and at every node the filaments
that pass through it are pinned together (freely rotating crosslinks: one shared node). A
line whose 2n bonds are all present is one filament that meets itself at its first node.

``phantom=True``: at each node the filaments through it are paired at random and only the
two of a pair share a node (the pairs at one point are separate crosslinks), so each crosslink
joins two filaments, as in a network of binary crosslinks; this lowers the connectivity of an
undiluted node from 12 to 4.

The network is built with the 2D pipeline's pruning and discretisation
(:func:`semiflex.generate.discretize.discretize`): a node at every lattice site of a
filament, one element per bond; pruning removes filaments held at fewer than two nodes.
"""

from __future__ import annotations

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError, NotRigidError
from semiflex.filaments import FilamentSet
from semiflex.generate.crossings import Crossings
from semiflex.generate.discretize import discretize
from semiflex.generate.prune import prune_degree, spanning_cluster
from semiflex.network import Network

__all__ = ["diluted_fcc", "FCC_DIRECTIONS"]

#: the six ⟨110⟩ bond directions of the FCC lattice, in units of a/2
FCC_DIRECTIONS = np.array([[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]], np.int64)
_BASIS = np.array([[0, 0, 0], [0, 1, 1], [1, 0, 1], [1, 1, 0]], np.int64)


def diluted_fcc(n: int, a: float, p: float, species, *, seed: int | None = None,
                rng: np.random.Generator | None = None, phantom: bool = False) -> tuple[Network, dict]:
    """The diluted FCC filament network (module docstring): ``n`` cells of side ``a`` μm per
    direction, bond occupation probability ``p`` ∈ (0, 1], filaments of ``species`` (one
    :class:`~semiflex.species.Species`: μ, κ). Returns (network, report) with the counts of
    bonds, filaments and what pruning removed. NotRigidError if no cluster wraps the box in
    all three directions."""
    n = int(n)
    if n < 2:
        raise InputError(f"need at least 2 cells per direction, got {n}")
    if not (np.isfinite(a) and a > 0):
        raise InputError(f"the lattice constant a must be a positive length in μm, got {a!r}")
    if not (0 < p <= 1):
        raise InputError(f"the bond occupation probability p must lie in (0, 1], got {p!r}")
    if 4 * n**3 * 6 > 50_000_000:
        raise InputError(f"{n} cells per direction: {24 * n**3:.3g} bonds is too many")
    rng = np.random.default_rng(seed) if rng is None else rng
    m = 2 * n  # lattice period in units of a/2
    h = 0.5 * float(a)
    box = Box(n * float(a), n * float(a), n * float(a))
    cells = np.stack(np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 3)
    sites = (2 * cells[:, None, :] + _BASIS[None]).reshape(-1, 3)  # (4n³, 3), units of a/2
    index = np.full((m, m, m), -1, np.int64)
    index[sites[:, 0], sites[:, 1], sites[:, 2]] = np.arange(sites.shape[0])

    starts, ends, fil_sites = [], [], []  # per filament: first site, bond count; sites along it
    n_bonds = n_present = 0
    for d in FCC_DIRECTIONS:
        # lines along d: walk each once; a line has m bonds (it closes through the box)
        seen = np.zeros(sites.shape[0], bool)
        for s0 in range(sites.shape[0]):
            if seen[s0]:
                continue
            line = (sites[s0][None, :] + np.arange(m)[:, None] * d[None, :]) % m
            ids = index[line[:, 0], line[:, 1], line[:, 2]]
            seen[ids] = True
            bond = rng.random(m) < p  # bond k joins site k and k + 1 of the line
            n_bonds += m
            n_present += int(bond.sum())
            if bond.all():
                runs = [(0, m)]
            elif not bond.any():
                runs = []
            else:
                k0 = int(np.flatnonzero(~bond)[0]) + 1  # start just after a missing bond
                b = np.roll(bond, -k0)
                runs, k = [], 0
                while k < m:
                    if b[k]:
                        j = k
                        while j < m and b[j]:
                            j += 1
                        runs.append(((k + k0) % m, j - k))
                        k = j
                    else:
                        k += 1
            for first, length in runs:
                p0 = sites[ids[first]]
                starts.append(p0)
                ends.append(p0 + length * d)
                fil_sites.append(ids[(first + np.arange(length + 1)) % m])
    if not starts:
        raise NotRigidError("no bond is present: the network is empty (G = 0)")
    starts = np.array(starts) * h
    ends = np.array(ends) * h
    nf = starts.shape[0]
    verts = np.empty((2 * nf, 3))
    verts[0::2], verts[1::2] = starts, ends
    fs = FilamentSet(box, np.arange(0, 2 * nf + 1, 2), verts, np.zeros(nf, np.int64))
    # the filaments through each node: (filament, arc, unwrapped point)
    bond_len = h * np.sqrt(2.0)
    counts = np.array([s.size for s in fil_sites])
    f_of = np.repeat(np.arange(nf), counts)
    k_of = np.concatenate([np.arange(c) for c in counts])
    site_of = np.concatenate(fil_sites)
    arc = k_of * bond_len
    lengths = fs.lengths
    arc = np.minimum(arc, lengths[f_of])  # the last node at exactly the filament's length
    o = np.lexsort((arc, f_of, site_of))
    site_of, f_of, arc = site_of[o], f_of[o], arc[o]
    grp = np.flatnonzero(np.r_[True, site_of[1:] != site_of[:-1]])
    size = np.diff(np.r_[grp, site_of.size])
    fa, fb, sa, sb = [], [], [], []
    for g0, sz in zip(grp.tolist(), size.tolist()):
        if sz < 2:
            continue
        members = np.arange(g0, g0 + sz)
        if phantom:
            members = rng.permutation(members)
            pairs = members[: 2 * (sz // 2)].reshape(-1, 2)
        else:  # every pair: all filaments through the node share its node, whichever are pruned
            i, j = np.triu_indices(sz, 1)
            pairs = np.stack([members[i], members[j]], axis=1)
        fa.append(f_of[pairs[:, 0]])
        fb.append(f_of[pairs[:, 1]])
        sa.append(arc[pairs[:, 0]])
        sb.append(arc[pairs[:, 1]])
    if not fa:
        raise NotRigidError("no two filaments share a node: the network is floppy (G = 0)")
    fa, fb, sa, sb = (np.concatenate(v) for v in (fa, fb, sa, sb))
    # image shift: x_a(s_a) = x_b(s_b) + shift·L (both points are one lattice site)
    shift = np.rint((fs.point_at(fa, sa) - fs.point_at(fb, sb)) / box.lengths).astype(np.int64)
    c = Crossings(fa, fb, sa, sb, shift)
    c, alive, n_few = prune_degree(c, nf)
    span, nclus = spanning_cluster(c, alive)
    if not span.any():
        raise NotRigidError(f"no cluster of the diluted FCC network (p = {p:g}) wraps the box in all "
                            "three directions: below rigidity percolation, G = 0")
    c = c.subset(span[c.fa] & span[c.fb])
    meta = {"source": "fcc", "n_cells": n, "a": float(a), "p": float(p), "phantom": bool(phantom),
            "discretization": {"max_segment": bond_len * (1 + 1e-9), "interior_nodes": 0}}
    # a node at every lattice site of a filament (crosslinked or not): spans of k bonds get
    # k − 1 interior nodes, so that every bond is one element and bends at every site
    net = discretize(fs, tuple(species), c, span, mode="pin", max_segment=bond_len * (1 + 1e-9),
                     interior_nodes=0, meta=meta)
    report = {"bonds": n_bonds, "bonds_present": n_present, "filaments": nf,
              "filaments_lt2_crosslinks": n_few, "filaments_nonspanning": int(alive.sum() - span.sum()),
              "clusters_nonspanning": nclus, "crosslinks": int(c.n)}
    return net, report

