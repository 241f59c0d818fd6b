"""Crossings of periodic polyline filaments, found with a cell list.

Each polyline edge is cut where it crosses the lines of a uniform grid (cells tile the
box); every piece ("chunk") is filed under the wrapped cell it lies in together with its
periodic image index. Only chunks in the same wrapped cell can meet, and each crossing
lies in exactly one cell, so every crossing is found once at O(N) cost for a fixed
density. :func:`find_crossings_bruteforce` is the O(N²) reference used by the tests.

A crossing is reported as (fa, fb, sa, sb, shift) meaning
``position_a(sa) = position_b(sb) + shift · (Lx, Ly)`` in each filament's unwrapped
coordinates; fa == fb with shift ≠ 0 is a filament crossing its own periodic image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex.filaments import FilamentSet
from semiflex.errors import InputError


@dataclass(frozen=True, eq=False)
class Crossings:
    """Crossing table; all arrays have length n (``shift`` is (n, D) int, D the box's dimension)."""

    fa: np.ndarray
    fb: np.ndarray
    sa: np.ndarray
    sb: np.ndarray
    shift: np.ndarray

    @property
    def n(self) -> int:
        return int(self.fa.size)

    def subset(self, mask: np.ndarray) -> "Crossings":
        return Crossings(self.fa[mask], self.fb[mask], self.sa[mask], self.sb[mask], self.shift[mask])

    def canonical(self) -> "Crossings":
        """Order each crossing so that (fa, sa) < (fb, sb), and sort the table (for comparisons)."""
        swap = (self.fa > self.fb) | ((self.fa == self.fb) & (self.sa > self.sb))
        fa = np.where(swap, self.fb, self.fa)
        fb = np.where(swap, self.fa, self.fb)
        sa = np.where(swap, self.sb, self.sa)
        sb = np.where(swap, self.sa, self.sb)
        shift = np.where(swap[:, None], -self.shift, self.shift)
        order = np.lexsort((sb, sa, fb, fa))
        return Crossings(fa[order], fb[order], sa[order], sb[order], shift[order])

    def duplicate_pairs(self, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (i, j), i < j, of entries that are one crosslink listed twice: the same two
        filaments and image shift (either way round: (b, s_b, a, s_a, −shift) is the same
        crosslink) with both arcs within ``tol`` μm. Neighbours in canonical order are
        compared, so every exact duplicate is found. Returns two index arrays."""
        swap = (self.fa > self.fb) | ((self.fa == self.fb) & (self.sa > self.sb))
        fa = np.where(swap, self.fb, self.fa)
        fb = np.where(swap, self.fa, self.fb)
        sa = np.where(swap, self.sb, self.sa)
        sb = np.where(swap, self.sa, self.sb)
        sh = np.where(swap[:, None], -self.shift, self.shift)
        o = np.lexsort((sb, sa) + tuple(sh[:, k] for k in range(sh.shape[1] - 1, -1, -1)) + (fb, fa))
        a, b = o[:-1], o[1:]
        dup = ((fa[a] == fa[b]) & (fb[a] == fb[b]) & np.all(sh[a] == sh[b], axis=1)
               & (np.abs(sa[a] - sa[b]) <= tol) & (np.abs(sb[a] - sb[b]) <= tol))
        i, j = a[dup], b[dup]
        return np.minimum(i, j), np.maximum(i, j)


def _edges(fs: FilamentSet):
    i0 = fs.edge_start_index
    p = fs.vertices[i0]
    q = fs.vertices[i0 + 1]
    return fs.edge_filament, p, q, fs.vertex_arc[i0]


def _segment_params(pa, qa, pb, qb):
    """Line parameters (ta, tb) of the intersection of pa+ta(qa−pa) and pb+tb(qb−pb)."""
    ra = qa - pa
    rb = qb - pb
    den = ra[:, 0] * rb[:, 1] - ra[:, 1] * rb[:, 0]
    w = pb - pa
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (w[:, 0] * rb[:, 1] - w[:, 1] * rb[:, 0]) / den
        tb = (w[:, 0] * ra[:, 1] - w[:, 1] * ra[:, 0]) / den
    ok = np.abs(den) > 1e-14 * np.hypot(*ra.T) * np.hypot(*rb.T)
    return ta, tb, ok


def _make_crossings(fs, ef, p, q, s0, ea, eb, shift_b, ta, tb):
    """Crossing table for edge pairs (ea, eb) where edge eb is translated by shift_b·L."""
    la = np.hypot(*(q[ea] - p[ea]).T)
    lb = np.hypot(*(q[eb] - p[eb]).T)
    sa = s0[ea] + ta * la
    sb = s0[eb] + tb * lb
    return Crossings(ef[ea].astype(np.int64), ef[eb].astype(np.int64), sa, sb,
                     np.asarray(shift_b, dtype=np.int64).reshape(-1, 2).copy()
                     if np.ndim(shift_b) else np.zeros((ea.size, 2), np.int64))


# Work and memory bounds of the crossing search, checked before the arrays they size are
# allocated. Measured (tracemalloc, random isotropic network, 1.07e6 chunks, 3.2e6 candidate
# pairs, 1.03e6 crossings): ~110 B per chunk for the cell list, ~200 B per candidate pair of
# one batch, ~100 B per crossing found (the table and its concatenation), ~1.5 μs per
# candidate pair on a 2-core machine. At the limits: ≤ 2.8 GB + 0.4 GB + 2.5 GB, ≤ ~3 min.
MAX_CROSSINGS = 25_000_000  # = generate.MAX_NODES: every crosslink is at least one node
MAX_CHUNKS = 25_000_000  # cell-list pieces; random networks have ~10 per filament
MAX_PAIRS = 100_000_000  # candidate chunk pairs tested; random networks have ~3 per chunk
_PAIR_BATCH = 2_000_000  # candidate pairs held in memory at once


def crossing_estimate(fs: FilamentSet) -> float:
    """Expected number of crossings of the filaments if they were isotropic and straight,
    (ΣL)²/(πA) (within 2 % for random networks; fewer if aligned). It counts every crossing
    of a filament with itself and with the periodic images of the others, so it is what a
    filament winding many times round a small box costs."""
    total = float(np.sum(fs.lengths))
    return total * total / (np.pi * fs.box.area)


def _too_big(what: str, n: float, limit: float, fs: FilamentSet, why: str) -> None:
    total = float(np.sum(fs.lengths))
    raise InputError(
        f"the crossing search would need {what} {n:.3g} (at most {limit:.3g}): {fs.n_filaments} "
        f"filaments of total length {total:.4g} μm (≈ {total / np.sqrt(fs.box.area):.3g} box "
        f"lengths) in a {fs.box.Lx:g} × {fs.box.Ly:g} μm box; {why}")


_WINDING = ("isotropic filaments of this total length cross (ΣL)²/(πA) times: use fewer or "
            "shorter filaments, a larger box, or filaments that wind round the box less often")


def find_crossings(fs: FilamentSet, cell_size: float | None = None) -> Crossings:
    """All crossings of the periodic filaments, periodic images included (cell list, ~O(N)).

    ``cell_size`` (μm) defaults to a value giving ~6 chunks per cell for this density.
    Bounded: refuses with InputError, before allocating, when the expected crossings
    (:func:`crossing_estimate`), the cell-list chunks or the candidate pairs exceed
    ``MAX_CROSSINGS``, ``MAX_CHUNKS`` or ``MAX_PAIRS``, or when more than ``MAX_CROSSINGS``
    crossings are found; candidate pairs are tested in batches of at most ``_PAIR_BATCH``
    chunk pairs, so the peak memory is ~110 B per chunk + 0.4 GB + 100 B per crossing.
    """
    est = crossing_estimate(fs)
    if est > MAX_CROSSINGS:
        _too_big("to find about", est, MAX_CROSSINGS, fs, _WINDING)
    box = fs.box
    Lxy = box.lengths
    ef, p, q, s0 = _edges(fs)
    E = ef.size
    if cell_size is None:
        mean_len = float(np.mean(np.hypot(*(q - p).T)))
        dens = E / box.area
        # chunks per cell m ≈ dens (c² + 1.27 ℓ c); solve for m = 6
        m = 6.0
        b = 1.27 * mean_len
        cell_size = (-b + np.sqrt(b * b + 4 * m / dens)) / 2.0
    if not (np.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"find_crossings: cell_size must be a positive length in μm, got {cell_size!r}")
    # at most MAX_CHUNKS cells: the cell count itself must not exhaust memory
    ncx = int(min(max(1.0, np.floor(Lxy[0] / cell_size)), MAX_CHUNKS))
    ncy = int(min(max(1.0, np.floor(Lxy[1] / cell_size)), max(1, MAX_CHUNKS // ncx)))
    cxy = Lxy / np.array([ncx, ncy])
    # grid origin at an irrational fraction of a cell: a crossing exactly on a cell
    # boundary (hand-built filaments with round coordinates) can have its two chunks filed
    # in different cells by the half-open rule and be missed. Only the cell bookkeeping
    # uses the offset; the intersection arithmetic below is on the untouched coordinates.
    off = np.array([0.6180339887498949, 0.4142135623730951]) * cxy

    # ---- cut edges at grid lines: parameters t of crossings with x = i cx and y = j cy
    kp = np.floor((p - off) / cxy).astype(np.int64)
    kq = np.floor((q - off) / cxy).astype(np.int64)
    nxy = np.abs(kq - kp)  # (E, 2) number of grid lines crossed
    n_chunks = E + float(nxy.sum())  # an edge crossing k grid lines becomes k + 1 chunks
    if n_chunks > MAX_CHUNKS:
        _too_big("cell-list pieces:", n_chunks, MAX_CHUNKS, fs,
                 f"their edges cross {n_chunks - E:.3g} cell boundaries of a {ncx} × {ncy} cell grid "
                 f"(long edges in a dense network)")
    t_parts, e_parts = [np.zeros(E), np.ones(E)], [np.arange(E), np.arange(E)]
    for ax in (0, 1):
        n = nxy[:, ax]
        tot = int(n.sum())
        if tot == 0:
            continue
        e = np.repeat(np.arange(E), n)
        start = np.cumsum(n) - n
        k = np.arange(tot) - np.repeat(start, n) + 1  # 1..n
        lo = np.minimum(kp[:, ax], kq[:, ax])[e]
        line = (lo + k) * cxy[ax] + off[ax]
        dx = (q[e, ax] - p[e, ax])
        t_parts.append((line - p[e, ax]) / dx)
        e_parts.append(e)
    t_all = np.concatenate(t_parts)
    e_all = np.concatenate(e_parts)
    del t_parts, e_parts
    order = np.lexsort((t_all, e_all))
    t_all, e_all = t_all[order], e_all[order]
    same = e_all[1:] == e_all[:-1]
    c_e = e_all[:-1][same]
    c_lo = t_all[:-1][same]
    c_hi = t_all[1:][same]
    del t_all, e_all, same, order
    keep = c_hi > c_lo
    c_e, c_lo, c_hi = c_e[keep], c_lo[keep], c_hi[keep]
    mid = p[c_e] + (0.5 * (c_lo + c_hi))[:, None] * (q[c_e] - p[c_e])
    kc = np.floor((mid - off) / cxy).astype(np.int64)
    img = np.stack([np.floor_divide(kc[:, 0], ncx), np.floor_divide(kc[:, 1], ncy)], axis=1)
    cell = np.mod(kc[:, 0], ncx) * ncy + np.mod(kc[:, 1], ncy)
    del mid, kc

    # ---- candidate pairs: all chunk pairs within each wrapped cell, in batches
    order = np.argsort(cell, kind="stable")
    cell_s = cell[order]
    bounds = np.flatnonzero(np.diff(cell_s)) + 1
    starts = np.concatenate([[0], bounds])
    sizes = np.diff(np.concatenate([starts, [cell_s.size]]))
    n_pairs = float(np.sum(sizes.astype(float) * (sizes - 1) / 2))
    if n_pairs > MAX_PAIRS:
        _too_big("candidate pairs:", n_pairs, MAX_PAIRS, fs,
                 f"{int(sizes.max())} filament pieces lie in one cell of the cell list (filaments "
                 f"piled on one spot cross each other pairwise)")
    rank = np.arange(cell_s.size) - np.repeat(starts, sizes)
    npart = np.repeat(sizes, sizes) - 1 - rank  # partners after each chunk in its cell
    del cell_s, rank
    cum = np.cumsum(npart)
    cuts = np.searchsorted(cum, np.arange(_PAIR_BATCH, int(cum[-1]) if cum.size else 0,
                                          _PAIR_BATCH), side="right")
    edges_b = np.unique(np.concatenate([[0], cuts, [npart.size]]))
    found: list[Crossings] = []
    n_found = 0
    for b0, b1 in zip(edges_b[:-1], edges_b[1:]):
        np_b = npart[b0:b1]
        tot = int(np_b.sum())
        if tot == 0:
            continue
        first = np.repeat(np.arange(b0, b1), np_b)
        pstart = np.cumsum(np_b) - np_b
        second = first + 1 + (np.arange(tot) - np.repeat(pstart, np_b))
        A = order[first]
        B = order[second]
        del first, second
        ea, eb = c_e[A], c_e[B]
        ia, ib = img[A], img[B]
        # chunks of the same filament in the same image are pieces of one polyline: skip
        other = ~((ef[ea] == ef[eb]) & np.all(ia == ib, axis=1))
        A, B, ea, eb, ia, ib = A[other], B[other], ea[other], eb[other], ia[other], ib[other]
        # bring chunk b into chunk a's image: translate edge b by (ia - ib)·L
        rel = ia - ib
        shift_vec = rel * Lxy
        ta, tb, ok = _segment_params(p[ea], q[ea], p[eb] + shift_vec, q[eb] + shift_vec)
        hit = ok & (ta >= c_lo[A]) & (ta < c_hi[A]) & (tb >= c_lo[B]) & (tb < c_hi[B])
        found.append(_make_crossings(fs, ef, p, q, s0, ea[hit], eb[hit], rel[hit], ta[hit], tb[hit]))
        n_found += found[-1].n
        if n_found > MAX_CROSSINGS:
            _too_big("to store more than", n_found, MAX_CROSSINGS, fs,
                     "that many crossings were found before the search was stopped")
    if not found:
        z = np.zeros(0)
        return Crossings(z.astype(np.int64), z.astype(np.int64), z, z, np.zeros((0, 2), np.int64))
    if len(found) == 1:
        return found[0]
    return Crossings(*(np.concatenate([getattr(c, k) for c in found]) for k in ("fa", "fb", "sa", "sb", "shift")))


def find_crossings_bruteforce(fs: FilamentSet) -> Crossings:
    """O(N²) reference: every edge pair against every periodic image that could reach it."""
    box = fs.box
    Lxy = box.lengths
    ef, p, q, s0 = _edges(fs)
    E = ef.size
    # edges of a polyline lie anywhere in its unwrapped extent, not just near the box
    ext = np.ptp(fs.vertices, axis=0)
    nimg = int(np.ceil(np.max(ext / Lxy))) + 1
    rng_ = np.arange(-nimg, nimg + 1)
    out = []
    ia, ib = np.triu_indices(E, k=0)
    for sx in rng_:
        for sy in rng_:
            sh = np.array([sx, sy])
            if sx == 0 and sy == 0:
                m = ia != ib
                a, b = ia[m], ib[m]
                m2 = ef[a] != ef[b]
                a, b = a[m2], b[m2]
            else:
                a, b = ia, ib
                # an edge and its own image: one sign only (a∩(a+s) ≡ (a−s)∩a); two different
                # edges a < b of one filament need both signs (a∩(b−s) ≡ b∩(a+s) is not a∩(b+s))
                if (sx, sy) < (0, 0):
                    a, b = a[a != b], b[a != b]
            ta, tb, ok = _segment_params(p[a], q[a], p[b] + sh * Lxy, q[b] + sh * Lxy)
            hit = ok & (ta >= 0) & (ta < 1) & (tb >= 0) & (tb < 1)
            if hit.any():
                out.append(_make_crossings(fs, ef, p, q, s0, a[hit], b[hit],
                                           np.tile(sh, (int(hit.sum()), 1)), ta[hit], tb[hit]))
    if not out:
        z = np.zeros(0)
        return Crossings(z.astype(np.int64), z.astype(np.int64), z, z, np.zeros((0, 2), np.int64))
    return Crossings(*(np.concatenate([getattr(c, k) for c in out]) for k in ("fa", "fb", "sa", "sb", "shift")))
