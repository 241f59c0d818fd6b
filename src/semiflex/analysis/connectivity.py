"""Mean connectivity z of a pinned network: the number of load-bearing spans per crosslink node.

The nodes are the crosslink nodes (shared by two or more filaments, ``Network.xl_node``); the
bonds are the spans of filament between consecutive crosslink nodes along it (the dangling
ends beyond a filament's outermost crosslinks carry no load and do not count); z = 2·bonds /
nodes. For a Mikado network with binary crossings z = 4 − 2 N_f / N_xl, which tends to 4 — the
central-force isostatic point in 2D (6 in 3D) — as the density grows. For a diluted lattice the
convention of the lattice literature (z = 6p in the triangular lattice) also counts the sites
crossed by one filament only (hinges); this measure does not.
"""

from __future__ import annotations

import numpy as np

from semiflex.errors import InputError


def connectivity(net) -> float:
    """z = 2·spans / crosslink nodes (module docstring), dimensionless. InputError for a
    network whose crosslinks are springs (no shared nodes)."""
    xl = np.asarray(net.xl_node)
    if xl.size == 0:
        return 0.0
    if np.any(xl < 0):
        raise InputError("connectivity counts shared crosslink nodes; this network's crosslinks are springs")
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[xl] = True
    spans = 0
    ptr = np.asarray(net.filament_ptr)
    fn = np.asarray(net.filament_nodes)
    hits = is_xl[fn]
    counts = np.add.reduceat(hits.astype(np.int64), ptr[:-1]) if fn.size else np.zeros(0, np.int64)
    counts = np.where(np.diff(ptr) > 0, counts, 0)
    spans = int(np.clip(counts - 1, 0, None).sum())
    return 2.0 * spans / int(is_xl.sum())
