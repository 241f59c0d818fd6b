"""From filaments and crosslinks to a discretised :class:`~semiflex.network.Network`.

Nodes that the input fixes: every crosslink (pins: one node shared by both filaments) and
every interior polyline vertex between a chain's outermost crosslinks. A vertex that lies
within ``MERGE_RTOL`` × the median crosslink spacing (along the filaments) of a pin — or,
for springs, of a chain end — *is* that node (an import that lists every node of another
code's network as a vertex gives exactly that discrete model, not a second node joined by
a zero-length segment). Dangling ends beyond the outermost crosslinks are not discretised.

Pins: every span between consecutive fixed nodes (crosslinks and vertices) of length d gets
max(ceil(d / max_segment) − 1, interior_nodes, n_lb − 1) evenly spaced interior nodes so it
can bend, with n_lb = min(max(ceil(d / lb_segment), min(lb_min_elements, ⌊d / f⌋)),
lb_max_elements) the elements of the bending-length rule and f = max(MIN_ELEMENT_LB · lb_segment,
1e-3 μm, the pins' min_spacing). ``lb_segment`` is ℓ_b by default: see
``semiflex.generate.NetworkSpec`` and docs/results_mesh.md.

Springs: every span between consecutive fixed nodes (the chain ends and its vertices) of
length d is cut into ceil(d / max_segment) equal segments — for a straight filament one
uniform grid between its outermost crosslinks — with at least n_xl − 1 segments per
chain; each crosslink is a spring between interpolated points of one segment on each
filament (6.2–6.7).

The node count is computed before any node array is allocated and refused above
``MAX_NODES``.
"""

from __future__ import annotations

import numpy as np

from semiflex.generate.crossings import Crossings
from semiflex.filaments import FilamentSet
from semiflex.generate.prune import connected_components, entries
from semiflex import limits
from semiflex.errors import InputError
from semiflex.network import MERGE_RTOL, POSITION_RTOL, Network


#: the bending-length rule's minimum per span never makes an element shorter than this × lb_segment,
#: than 1e-3 μm (the lower end of the max_segment range, semiflex.limits) or than the pins'
#: min_spacing. Measured: four elements on every span put 0.75 nm elements on the 3 nm spans at
#: ℓ_b = 12 nm and Newton's round-off floor at 4.5e-12 (stop 36); the ℓ_b/8 floor alone, 1.5 nm
#: there, still left residual floors of 6–9e-12 and five tests below 1e-11 failing (stop 37)
MIN_ELEMENT_LB = 0.125


def _interior_counts(d: np.ndarray, max_segment: float | None, interior_nodes: int,
                     lb_segment: float | None = None, lb_max_elements: int = 12,
                     lb_min_elements: int = 1, lb_min_length: float = 0.0) -> np.ndarray:
    """Interior nodes of spans of lengths ``d`` (μm): at least ``interior_nodes``, enough for
    elements ≤ ``max_segment`` μm, and from the bending length rule enough for elements ≤
    ``lb_segment`` μm and at least ``lb_min_elements`` elements where they are no shorter than
    ``MIN_ELEMENT_LB × lb_segment``, 1e-3 μm and ``lb_min_length`` μm (the pins' min_spacing:
    the minimum never makes an element shorter than the shortest span the pins leave), but from
    that rule at most ``lb_max_elements`` per span."""
    n = np.full(d.shape, int(interior_nodes), dtype=np.int64)
    if max_segment is not None:
        n = np.maximum(n, np.ceil(d / max_segment).astype(np.int64) - 1)
    if lb_segment is not None:
        k = np.ceil(d / lb_segment)
        if int(lb_min_elements) > 1:
            floor = max(MIN_ELEMENT_LB * lb_segment, limits.LIMITS["max_segment"].lo, float(lb_min_length))
            k = np.maximum(k, np.minimum(int(lb_min_elements), np.floor(d / floor)))
        n = np.maximum(n, np.minimum(k, int(lb_max_elements)).astype(np.int64) - 1)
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


def _merge_tolerance(f: np.ndarray, s: np.ndarray, box) -> float:
    """MERGE_RTOL × the median spacing of consecutive crosslink entries (f, s sorted), μm."""
    gaps = np.diff(s)[(f[1:] == f[:-1])]
    gaps = gaps[gaps > 0]
    typical = float(np.median(gaps)) if gaps.size else float(box.lengths.max())
    return MERGE_RTOL * typical


def _away_from(vf, va, f, s, tol):
    """Mask of the vertices (chain vf, arc va) farther than tol from every entry (f, s) of
    their chain. Exact: one lexsort of both sets, nearest entry before and after each vertex."""
    if va.size == 0 or f.size == 0:
        return np.ones(va.size, bool)
    ch = np.concatenate([f, vf])
    arc = np.concatenate([s, va])
    is_x = np.concatenate([np.ones(f.size, bool), np.zeros(vf.size, bool)])
    o = np.lexsort((arc, ch))
    ch, arc, is_x = ch[o], arc[o], is_x[o]
    pos = np.arange(o.size)
    prev = np.maximum.accumulate(np.where(is_x, pos, -1))
    nxt = np.minimum.accumulate(np.where(is_x, pos, o.size)[::-1])[::-1]
    near = np.zeros(o.size, bool)
    for j in (prev, nxt):
        ok = (j >= 0) & (j < o.size)
        jj = np.where(ok, j, 0)
        near |= ok & (ch[jj] == ch) & (np.abs(arc[jj] - arc) <= tol)
    keep = np.empty(o.size, bool)
    keep[o] = ~near
    return keep[f.size:]


MAX_NODES = 25_000_000  # 5e7 DOF: ~100 GiB for a linear response; refused before allocating


def _check_node_count(n: float) -> None:
    if n > MAX_NODES:
        raise InputError(f"the discretised network would have {n:.3g} nodes; "
                         f"semiflex builds at most {MAX_NODES:.3g} nodes. Reduce interior_nodes "
                         f"or use a larger max_segment")


def discretize(fs: FilamentSet, species, c: Crossings, alive: np.ndarray, *, mode: str = "pin",
               max_segment: float | None = None, interior_nodes: int = 1, k: float = 0.0,
               meta: dict | None = None, lb_segment: float | None = None,
               lb_max_elements: int = 12, xl_r0: np.ndarray | None = None,
               lb_min_elements: int = 1, lb_min_length: float = 0.0) -> Network:
    """Build the Network of the filaments in ``alive`` joined by the crossings ``c``.

    ``lb_segment`` (μm, pins only): spans also get elements ≤ lb_segment and at least
    ``lb_min_elements`` (none shorter than MIN_ELEMENT_LB × lb_segment or ``lb_min_length``), but
    from this rule at most ``lb_max_elements`` per span (see :func:`_interior_counts`). ``xl_r0`` (springs,
    3D): the reference crosslink vectors c_b − c_a (default 0: crosslinks at crossings)."""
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
    box = fs.box
    i, j = c.duplicate_pairs(POSITION_RTOL * max(1.0, float(box.lengths.max())))
    if i.size:
        k = int(j[0])
        raise InputError(f"one crosslink is listed twice: filament {int(c.fa[k])} at arc "
                         f"{float(c.sa[k]):.6g} μm to filament {int(c.fb[k])} at {float(c.sb[k]):.6g} μm, "
                         f"image shift {c.shift[k].tolist()} (a duplicate would be a second spring "
                         f"or a second pin at one point)")
    nf = src.size
    ca, cb = chain[c.fa], chain[c.fb]
    cc = Crossings(ca, cb, c.sa, c.sb, c.shift)
    f, s, cid = entries(cc)  # sorted by chain then arc
    if f.size == 0:
        raise InputError("no crosslinks")
    first = np.searchsorted(f, np.arange(nf), side="left")
    last = np.searchsorted(f, np.arange(nf), side="right") - 1
    lo, hi = s[first], s[last]
    nx = c.n

    if mode == "pin":
        # crosslinks at one point of a filament (≥ 3 filaments through a point) share one
        # node; separate nodes would leave zero-length segments (|d0| = 0) between them
        dup = (f[1:] == f[:-1]) & (np.diff(s) <= 1e-9 * max(1.0, float(box.lengths.max())))
        # no duplicates: xl_node = 0..nx-1
        nxn, xl_node = connected_components(nx, cid[:-1][dup], cid[1:][dup])
        keep = np.concatenate([[True], ~dup])
        f, s, cid = f[keep], s[keep], xl_node[cid[keep]]
        rep_xl = np.empty(nxn, np.int64)
        rep_xl[xl_node[::-1]] = np.arange(nx)[::-1]  # first crosslink of each node
        # polyline vertices at a pin are that pin's node (a second node there would be
        # joined to it by a zero-length segment: NaN or rounding-sized d0)
        vf, va = _vertex_entries(fs, src, lo, hi)
        if va.size:
            keep_v = _away_from(vf, va, f, s, _merge_tolerance(f, s, box))
            vf, va = vf[keep_v], va[keep_v]
        # spans between consecutive fixed nodes (crosslinks and vertices) get interior nodes;
        # node ids: crosslink nodes 0..nxn-1, then regular interior nodes, then vertices
        fix_f = np.concatenate([f, vf])
        fix_s = np.concatenate([s, va])
        o = np.lexsort((fix_s, fix_f))
        fix_f, fix_s = fix_f[o], fix_s[o]
        same = fix_f[1:] == fix_f[:-1]
        sp_start = fix_s[:-1][same]
        sp_d = np.diff(fix_s)[same]
        sp_fil = fix_f[:-1][same]
        nint = _interior_counts(sp_d, max_segment, interior_nodes, lb_segment, lb_max_elements, lb_min_elements,
                                lb_min_length)
        _check_node_count(float(nxn) + float(nint.sum()) + float(va.size))
        span, arcs = _spread(sp_start, sp_d, nint)
        int_f = sp_fil[span]
        n_int = arcs.size + va.size
        all_f = np.concatenate([f, int_f, vf])
        all_s = np.concatenate([s, arcs, va])
        all_node = np.concatenate([cid, nxn + np.arange(n_int)])
        o = np.lexsort((all_s, all_f))
        all_f, all_s, all_node = all_f[o], all_s[o], all_node[o]
        pos = np.empty((nxn + n_int, box.dim))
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
        n_xl = np.bincount(f, minlength=nf)
        # fixed nodes: the chain ends and the polyline vertices between them (a vertex at a
        # chain end is that end); every span between them gets its own uniform grid
        vf, va = _vertex_entries(fs, src, lo, hi)
        if va.size:
            ends_f = np.concatenate([np.arange(nf), np.arange(nf)])
            keep_v = _away_from(vf, va, ends_f, np.concatenate([lo, hi]), _merge_tolerance(f, s, box))
            vf, va = vf[keep_v], va[keep_v]
        has_v = np.bincount(vf, minlength=nf) > 0
        # straight chains (no vertex): nseg = max(ceil(len / max_segment), n_xl − 1) segments
        nseg = np.maximum(1, np.ceil(length / max_segment).astype(np.int64)) if max_segment else np.full(nf, 1)
        nseg = np.maximum(nseg, n_xl - 1)
        # spans: one per straight chain; chains with vertices are cut at them
        fix_f = np.concatenate([np.arange(nf), vf, np.arange(nf)])
        fix_s = np.concatenate([lo, va, hi])
        o = np.lexsort((fix_s, fix_f))
        fix_f, fix_s = fix_f[o], fix_s[o]
        same = fix_f[1:] == fix_f[:-1]
        sp_fil = fix_f[:-1][same]
        sp_start = fix_s[:-1][same]
        sp_d = np.diff(fix_s)[same]
        bent = has_v[sp_fil]
        sp_n = nseg[sp_fil].copy()  # straight chains: the one span is the whole chain
        if bent.any():
            d, fb = sp_d[bent], sp_fil[bent]
            nb = np.ones(d.size, np.int64)
            if max_segment:
                nb = np.maximum(nb, np.ceil(d / max_segment).astype(np.int64))
            short = np.bincount(fb, weights=nb, minlength=nf) < n_xl - 1
            if short[fb].any():  # at least n_xl − 1 segments, spread in proportion to length
                need = np.ceil(d * (n_xl[fb] - 1) / length[fb]).astype(np.int64)
                nb = np.where(short[fb], np.maximum(nb, need), nb)
            sp_n[bent] = nb
        _check_node_count(float(sp_n.sum()) + float(nf))
        # nodes: j = 0..n−1 of every span, plus the end of the last span of each chain
        last = np.ones(sp_n.size, bool)
        last[:-1] = sp_fil[1:] != sp_fil[:-1]
        cnt = sp_n + last
        sp_of = np.repeat(np.arange(sp_n.size), cnt)
        j = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        fil_of = sp_fil[sp_of]
        fil_arc = sp_start[sp_of] + sp_d[sp_of] * j / sp_n[sp_of]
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
                   xl_r0=np.zeros((nx, box.dim)) if xl_r0 is None else xl_r0, meta=dict(meta or {}))
