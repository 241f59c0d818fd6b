"""From filaments and crosslinks to a discretised :class:`~semiflex.network.Network`.

Pins: nodes at every crosslink (shared by both filaments), at interior polyline vertices,
and regular interior nodes in every crosslink-to-crosslink span so it can bend: a span of
length d gets max(ceil(d / max_segment) − 1, interior_nodes) interior nodes. Dangling
ends beyond the outermost crosslinks are not discretised.

Springs: every filament is discretised uniformly between its outermost crosslinks into
max(ceil(len / max_segment), n_xl − 1 + …) segments; each crosslink is a spring between
interpolated points of one segment on each filament (6.2–6.7).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from semiflex.build.crossings import Crossings
from semiflex.build.filaments import FilamentSet
from semiflex.build.prune import entries
from semiflex.errors import InputError
from semiflex.network import Network


def _interior_counts(d: np.ndarray, max_segment: float | None, interior_nodes: int) -> np.ndarray:
    n = np.full(d.shape, int(interior_nodes), dtype=np.int64)
    if max_segment is not None:
        n = np.maximum(n, np.ceil(d / max_segment).astype(np.int64) - 1)
    return np.maximum(n, 0)


def _spread(starts: np.ndarray, d: np.ndarray, n: np.ndarray):
    """Arc positions of n evenly spaced interior points in each span [start, start+d]."""
    tot = int(n.sum())
    span = np.repeat(np.arange(n.size), n)
    k = np.arange(tot) - np.repeat(np.cumsum(n) - n, n) + 1
    return span, starts[span] + d[span] * k / (n[span] + 1)


def _vertex_entries(fs: FilamentSet, fil_src: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Interior polyline vertices (source arc) lying strictly inside [lo, hi] of each chain."""
    nv = np.diff(fs.vertex_ptr)
    if np.all(nv == 2):
        return np.zeros(0, np.int64), np.zeros(0)
    va = fs.vertex_arc
    chain_of_src = np.full(fs.n_filaments, -1)
    chain_of_src[fil_src] = np.arange(fil_src.size)
    src_of_v = np.repeat(np.arange(fs.n_filaments), nv)
    ch = chain_of_src[src_of_v]
    ok = ch >= 0
    ok[ok] = (va[ok] > lo[ch[ok]]) & (va[ok] < hi[ch[ok]])
    return ch[ok], va[ok]


def discretize(fs: FilamentSet, species, c: Crossings, alive: np.ndarray, *, mode: str = "pin",
               max_segment: float | None = None, interior_nodes: int = 1, k: float = 0.0,
               meta: dict | None = None) -> Network:
    """Build the Network of the filaments in ``alive`` joined by the crossings ``c``."""
    if mode not in ("pin", "spring"):
        raise InputError(f"crosslink mode must be 'pin' or 'spring', got {mode!r}")
    if max_segment is not None and not (max_segment > 0):
        raise InputError(f"max_segment must be a positive length in μm, got {max_segment}")
    if mode == "spring" and not (k > 0):
        raise InputError(f"spring crosslinks need a positive stiffness k (pN/μm), got {k}")
    src = np.flatnonzero(alive)
    chain = np.full(alive.size, -1, np.int64)
    chain[src] = np.arange(src.size)
    if np.any(chain[c.fa] < 0) or np.any(chain[c.fb] < 0):
        raise InputError("a crosslink joins a filament that was pruned")
    nf = src.size
    ca, cb = chain[c.fa], chain[c.fb]
    cc = Crossings(ca, cb, c.sa, c.sb, c.shift)
    f, s, cid = entries(cc)  # sorted by chain then arc
    if f.size == 0:
        raise InputError("no crosslinks")
    first = np.searchsorted(f, np.arange(nf), side="left")
    last = np.searchsorted(f, np.arange(nf), side="right") - 1
    lo, hi = s[first], s[last]
    box = fs.box
    nx = c.n

    if mode == "pin":
        # crosslinks at one point of a filament (≥ 3 filaments through a point) share one
        # node; separate nodes would leave zero-length segments (|d0| = 0) between them
        dup = (f[1:] == f[:-1]) & (np.diff(s) <= 1e-9 * max(1.0, float(box.lengths.max())))
        g = coo_matrix((np.ones(int(dup.sum())), (cid[:-1][dup], cid[1:][dup])), shape=(nx, nx))
        nxn, xl_node = connected_components(g, directed=False)  # no duplicates: xl_node = 0..nx-1
        keep = np.concatenate([[True], ~dup])
        f, s, cid = f[keep], s[keep], xl_node[cid[keep]]
        rep_xl = np.empty(nxn, np.int64)
        rep_xl[xl_node[::-1]] = np.arange(nx)[::-1]  # first crosslink of each node
        # node ids: crosslink nodes 0..nxn-1, then interior nodes
        same = f[1:] == f[:-1]
        sp_start = s[:-1][same]
        sp_d = np.diff(s)[same]
        sp_fil = f[:-1][same]
        nint = _interior_counts(sp_d, max_segment, interior_nodes)
        span, arcs = _spread(sp_start, sp_d, nint)
        int_f = sp_fil[span]
        vf, va = _vertex_entries(fs, src, lo, hi)
        n_int = arcs.size + va.size
        all_f = np.concatenate([f, int_f, vf])
        all_s = np.concatenate([s, arcs, va])
        all_node = np.concatenate([cid, nxn + np.arange(n_int)])
        o = np.lexsort((all_s, all_f))
        all_f, all_s, all_node = all_f[o], all_s[o], all_node[o]
        pos = np.empty((nxn + n_int, 2))
        pos[:nxn] = fs.point_at(c.fa[rep_xl], c.sa[rep_xl])
        pf = np.concatenate([int_f, vf])
        pos[nxn:] = fs.point_at(src[pf], np.concatenate([arcs, va]))
        ptr = np.concatenate([[0], np.cumsum(np.bincount(all_f, minlength=nf))])
        xl_segments = np.full((nx, 2), -1)
        xl_frac = np.zeros((nx, 2))
        xl_k = np.zeros(nx)
        fil_nodes, fil_arc = all_node, all_s
    else:
        length = hi - lo
        nseg = np.maximum(1, np.ceil(length / max_segment).astype(np.int64)) if max_segment else np.full(nf, 1)
        nseg = np.maximum(nseg, np.bincount(f, minlength=nf) - 1)
        nnode = nseg + 1
        ptr = np.concatenate([[0], np.cumsum(nnode)])
        fil_of = np.repeat(np.arange(nf), nnode)
        j = np.arange(ptr[-1]) - ptr[fil_of]
        fil_arc = lo[fil_of] + length[fil_of] * j / nseg[fil_of]
        vf, va = _vertex_entries(fs, src, lo, hi)
        if va.size:
            fil_of = np.concatenate([fil_of, vf])
            fil_arc = np.concatenate([fil_arc, va])
            o = np.lexsort((fil_arc, fil_of))
            fil_of, fil_arc = fil_of[o], fil_arc[o]
            ptr = np.concatenate([[0], np.cumsum(np.bincount(fil_of, minlength=nf))])
        fil_nodes = np.arange(ptr[-1])
        pos = fs.point_at(src[fil_of], fil_arc)
        # segment containing each crosslink end; segments are numbered as Network.segments does
        seg_start_of_fil = ptr[:-1] - np.arange(nf)
        segs, fracs = [], []
        for fch, sarc in ((ca, c.sa), (cb, c.sb)):
            key_off = np.concatenate([[0.0], np.cumsum(hi - lo + 1.0)])[:-1]
            gk = key_off[fil_of] + (fil_arc - lo[fil_of])
            q = key_off[fch] + (sarc - lo[fch])
            idx = np.searchsorted(gk, q, side="right") - 1
            idx = np.clip(idx, ptr[fch], ptr[fch + 1] - 2)
            frac = (sarc - fil_arc[idx]) / (fil_arc[idx + 1] - fil_arc[idx])
            segs.append(seg_start_of_fil[fch] + (idx - ptr[fch]))
            fracs.append(np.clip(frac, 0.0, 1.0))
        xl_node = np.full(nx, -1)
        xl_segments = np.stack(segs, axis=1)
        xl_frac = np.stack(fracs, axis=1)
        xl_k = np.full(nx, float(k))

    pos = box.wrap(pos)
    return Network(box=box, species=tuple(species), positions=pos, filament_ptr=ptr,
                   filament_nodes=fil_nodes, filament_arc=fil_arc,
                   filament_species=fs.species[src], filament_source=src, source=fs,
                   crosslink_mode=mode, xl_filaments=np.stack([ca, cb], axis=1),
                   xl_arc=np.stack([c.sa, c.sb], axis=1), xl_shift=c.shift, xl_node=xl_node,
                   xl_segments=xl_segments, xl_frac=xl_frac, xl_k=xl_k,
                   xl_r0=np.zeros((nx, 2)), meta=dict(meta or {}))
