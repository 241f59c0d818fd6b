"""The discretised network: nodes, filaments as node chains, crosslinks, box.

Pure data plus invariants; no solver state. Geometry of every element is stored as
*reference bond vectors* d0 that already include the periodic image shift, so that under a
homogeneous deformation F and non-affine node displacements u a bond becomes
d = F·d0 + (u_j − u_i) (docs/architecture.md, "Elements are linear in (u, F)"). Lees–Edwards periodicity then needs no special case.

Crosslinks come in two kinds (Sec. 2.1.4):

* ``"pin"``: rigid pins. Both filaments pass through one shared node (free rotation, no
  energy, no extra degrees of freedom).
* ``"spring"``: each filament has its own uniformly spaced nodes; a zero-rest-length
  spring of stiffness k joins the interpolated points c = (1−ξ) x_i + ξ x_j on one
  segment of each filament (6.2–6.7).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError
from semiflex.filaments import FilamentSet
from semiflex.species import Species

# Tolerances of the network invariants (checked by every Network on construction, so also by
# every file load; see Network.check_consistency and docs/formats.md).
POSITION_RTOL = 1e-9  # node positions = their source points, to 1e-9 × max(1 μm, box side)
COINCIDENCE_TOL = 1e-6  # μm: the two points a crosslink joins coincide to this distance
MERGE_RTOL = 1e-6  # a polyline vertex this close (× median crosslink spacing) to a pin is the pin
MIN_SEGMENT_RTOL = 1e-6  # segments shorter than this × the median segment are refused


def _ro(a, dtype):
    a = np.ascontiguousarray(a, dtype=dtype)
    a.flags.writeable = False
    return a


#: arcs (μm) closer than this on one filament are one crosslink point in ℓ_c: a node where k
#: filaments meet is listed as k(k − 1)/2 pairwise crosslinks (a lattice site, an imported
#: network's shared pins), each filament's arc repeated in k − 1 of them
SAME_POINT = 1e-9


def spacing_of_points(f: np.ndarray, s: np.ndarray, n_filaments: int, key: np.ndarray | None = None) -> float:
    """ℓ_c = Λ_c/N_c as in (A.9), μm: the first-to-last crosslink contour length of the
    filaments with ≥ 2 crosslink points over Σ_f (n_f − 1), from crosslink entries (filament
    ``f``, arc ``s`` μm) sorted by filament, then arc; n_f counts distinct points
    (:data:`SAME_POINT`). ``key`` (entries, k), optional: what else two entries at one arc must
    share to be one point (the position of a rod contact's pin, μm; the node of a pin), within
    SAME_POINT (entries at one arc with one key must be adjacent in the order). NaN where no
    filament has two points."""
    if f.size == 0:
        return float("nan")
    same = (f[1:] == f[:-1]) & (np.diff(s) <= SAME_POINT)
    if key is not None:
        w = np.asarray(key, float).reshape(f.size, -1)
        same &= np.abs(np.diff(w, axis=0)).max(axis=1) <= SAME_POINT
    new_point = np.r_[True, ~same]
    n = np.bincount(f[new_point], minlength=n_filaments)
    first = np.full(n_filaments, np.inf)
    last = np.full(n_filaments, -np.inf)
    np.minimum.at(first, f, s)
    np.maximum.at(last, f, s)
    m = n >= 2
    if not m.any():
        return float("nan")
    return float((last[m] - first[m]).sum() / (n[m] - 1).sum())


@dataclass(frozen=True, eq=False)
class Network:
    """A discretised periodic filament network.

    Attributes
    ----------
    box : the reference periodic box.
    species : tuple of :class:`Species`; ``filament_species`` indexes it.
    positions : (n_nodes, D) reference node positions in the box, μm (D = box.dim, 2 or 3).
    filament_ptr, filament_nodes : CSR node chains, one per load-bearing filament.
    filament_arc : (len(filament_nodes),) arc position of each chain node on its source
        filament, μm (so the dangling ends cut off are visible as the arc range).
    filament_species : (n_filaments,) species index.
    filament_source : (n_filaments,) index of the source filament in ``source``.
    source : the full-length filament polylines the network was built from.
    crosslink_mode : "pin" or "spring".
    xl_filaments : (n_xl, 2) filament indices (into the chains) joined by each crosslink.
    xl_arc : (n_xl, 2) arc positions on the two source filaments, μm.
    xl_shift : (n_xl, D) integer image shift: x_a(s_a) = x_b(s_b) + shift·(Lx, Ly[, Lz]).
    xl_node : (n_xl,) shared node of a pin (−1 for springs).
    xl_segments : (n_xl, 2) segment index on each filament (springs; −1 for pins).
    xl_frac : (n_xl, 2) position ξ of the attachment along that segment (springs).
    xl_k : (n_xl,) spring stiffness, pN/μm (0 for pins).
    xl_r0 : (n_xl, D) reference crosslink vector c_b − c_a incl. image shift: 0 at a crossing
        (2D), the closest-approach vector of two rods for 3D springs (central springs of rest
        length |r0|); so x_a(s_a) = x_b(s_b) + shift·L − r0.
    """

    box: Box
    species: tuple[Species, ...]
    positions: np.ndarray
    filament_ptr: np.ndarray
    filament_nodes: np.ndarray
    filament_arc: np.ndarray
    filament_species: np.ndarray
    filament_source: np.ndarray
    source: FilamentSet
    crosslink_mode: str
    xl_filaments: np.ndarray
    xl_arc: np.ndarray
    xl_shift: np.ndarray
    xl_node: np.ndarray
    xl_segments: np.ndarray
    xl_frac: np.ndarray
    xl_k: np.ndarray
    xl_r0: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = object.__setattr__
        f(self, "positions", _ro(self.positions, float))
        for name in ("filament_ptr", "filament_nodes", "filament_species", "filament_source",
                     "xl_filaments", "xl_shift", "xl_node", "xl_segments"):
            f(self, name, _ro(getattr(self, name), np.int64))
        for name in ("filament_arc", "xl_arc", "xl_frac", "xl_k", "xl_r0"):
            f(self, name, _ro(getattr(self, name), float))
        f(self, "species", tuple(self.species))
        self._check_structure()
        self.check_consistency()

    def _check_structure(self) -> None:
        """Shapes, index ranges and finiteness of every array (cheap; before any lookup)."""
        def bad(name, msg):
            raise InputError(f"{name}: {msg}")

        if self.crosslink_mode not in ("pin", "spring"):
            raise InputError(f"crosslink_mode must be 'pin' or 'spring', got {str(self.crosslink_mode)[:40]!r}")
        if not isinstance(self.source, FilamentSet):
            bad("source", f"must be a FilamentSet, got {type(self.source).__name__}")
        n = self.n_nodes
        D = self.box.dim
        if self.positions.ndim != 2 or self.positions.shape[1] != D:
            bad("positions", f"must have shape (n_nodes, {D}) in a {D}D box, got {self.positions.shape}")
        if self.source.box.dim != D:
            bad("source", f"its filaments lie in a {self.source.box.dim}D box, the network's is {D}D")
        ptr, nodes = self.filament_ptr, self.filament_nodes
        if ptr.ndim != 1 or ptr.size < 2 or ptr[0] != 0 or ptr[-1] != nodes.size:
            bad("filament_ptr", f"must run from 0 to len(filament_nodes) = {nodes.size} over ≥ 1 chain")
        if np.any(np.diff(ptr) < 2):
            bad("filament_ptr", "every filament chain needs at least 2 nodes")
        if nodes.size and (nodes.min() < 0 or nodes.max() >= n):
            bad("filament_nodes", "index a node that does not exist")
        nf, nx = self.n_filaments, self.xl_filaments.shape[0] if self.xl_filaments.ndim == 2 else -1
        shapes = {"filament_arc": (nodes.size,), "filament_species": (nf,), "filament_source": (nf,),
                  "xl_filaments": (nx, 2), "xl_arc": (nx, 2), "xl_shift": (nx, D), "xl_node": (nx,),
                  "xl_segments": (nx, 2), "xl_frac": (nx, 2), "xl_k": (nx,), "xl_r0": (nx, D)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape or nx < 0:
                bad(name, f"must have shape {shape}, got {getattr(self, name).shape}")
        for name in ("positions", "filament_arc", "xl_arc", "xl_frac", "xl_k", "xl_r0"):
            if not np.all(np.isfinite(getattr(self, name))):
                bad(name, "holds non-finite values (NaN or inf)")
        for name, a, hi in (("filament_species", self.filament_species, len(self.species)),
                            ("filament_source", self.filament_source, self.source.n_filaments),
                            ("xl_filaments", self.xl_filaments, nf)):
            if a.size and (a.min() < 0 or a.max() >= hi):
                bad(name, f"values must lie in [0, {hi}), found [{a.min()}, {a.max()}]")
        if nx == 0:
            bad("xl_filaments", "the network has no crosslinks")

    def check_consistency(self) -> None:
        """Check that every derived table agrees with the primary ones; InputError naming the
        field (the HDF5 dataset of the same name) otherwise. Vectorised, O(n log n).

        Primary: the source polylines, the chains (``filament_source``, ``filament_arc``,
        ``filament_ptr``) and the crosslinks (``xl_filaments``, ``xl_arc``, ``xl_shift``).
        Checked against them: ``filament_species`` = the source species; ``positions`` of every
        chain node = its source point at its arc modulo the box (to ``POSITION_RTOL`` ×
        max(1 μm, box side); ``COINCIDENCE_TOL`` more at pins); the two points of every
        crosslink coincide, x_a(s_a) = x_b(s_b) + shift·L, to ``COINCIDENCE_TOL``; every chain
        ends at its outermost crosslinks; pins: ``xl_node`` is the chain node at ``xl_arc`` on
        both chains, nodes shared by two chain entries are crosslink nodes, ``xl_segments`` =
        −1, ``xl_frac`` = ``xl_k`` = ``xl_r0`` = 0; springs: no shared nodes, ``xl_node`` = −1,
        ``xl_segments``/``xl_frac`` locate ``xl_arc`` on the chain's own segments, ``xl_k`` > 0,
        ``xl_r0`` = 0 (crosslinks sit at crossings); no segment shorter than
        ``MIN_SEGMENT_RTOL`` × the median segment (below that the stiffness matrix is singular
        to rounding: G off by up to 100 % with no error, measured).
        """
        def bad(name, msg):
            raise InputError(f"{name}: {msg}")

        src, box = self.source, self.box
        L = box.lengths
        scale = max(1.0, float(L.max()))
        tol_pos = POSITION_RTOL * scale
        tol_xl = COINCIDENCE_TOL + 2 * tol_pos
        ptr, nodes, arc = self.filament_ptr, self.filament_nodes, self.filament_arc
        nf, n = self.n_filaments, self.n_nodes
        fsrc = self.filament_source
        # ---- chains
        if np.unique(fsrc).size != nf:
            bad("filament_source", "a source filament is used by two chains")
        want = src.species[fsrc]
        if not np.array_equal(self.filament_species, want):
            i = int(np.flatnonzero(self.filament_species != want)[0])
            bad("filament_species", f"chain {i} has species {int(self.filament_species[i])} but its "
                                    f"source filament {int(fsrc[i])} has species {int(want[i])}")
        fil = self._chain
        same = fil[1:] == fil[:-1]
        L_src = src.lengths[fsrc][fil]
        if np.any(np.diff(arc)[same] < 0) or np.any(arc < -tol_pos) or np.any(arc > L_src + tol_pos):
            bad("filament_arc", "arc lengths must be non-decreasing along each chain and lie "
                                "within its source filament")
        is_xl_node = np.zeros(n, bool)
        if self.crosslink_mode == "pin":
            xn = self.xl_node
            if xn.min() < 0 or xn.max() >= n:
                bad("xl_node", f"every pin needs its node in [0, {n}), found [{xn.min()}, {xn.max()}]")
            is_xl_node[xn] = True
        p = src.point_at(fsrc[fil], arc)
        gap = np.hypot.reduce(box.minimum_image(self.positions[nodes] - p), axis=1)
        lim = np.where(is_xl_node[nodes], tol_xl, tol_pos)
        if not np.all(gap <= lim):
            j = int(np.flatnonzero(~(gap <= lim))[0])
            bad("positions", f"node {int(nodes[j])} (entry {j - int(ptr[fil[j]])} of chain {int(fil[j])}) "
                             f"lies {gap[j]:.3g} μm from its source filament's point at arc "
                             f"{arc[j]:.6g} μm (positions, filament_nodes, filament_arc and "
                             f"filament_source disagree)")
        # ---- no segment too short to compute with
        _, d0, sfil = self.segments
        ln = np.hypot.reduce(d0, axis=1)
        med = float(np.median(ln)) if ln.size else 0.0
        short = ~(ln >= MIN_SEGMENT_RTOL * med) | ~(ln > 0)
        if short.any():
            k = int(np.flatnonzero(short)[0])
            i = int(np.flatnonzero(same)[k])
            bad("filament_arc", f"segment {k} (chain {int(sfil[k])}, arcs {arc[i]!r} to {arc[i + 1]!r} μm of "
                                f"source filament {int(fsrc[sfil[k]])}) is {ln[k]:.3g} μm long, below "
                                f"{MIN_SEGMENT_RTOL:g} × the median segment {med:.3g} μm: nodes this "
                                f"close make the stiffness matrix singular to rounding. Move polyline "
                                f"vertices away from crosslinks (or onto them), or set a crosslink "
                                f"min_spacing > 0 so close crossings are dropped")
        use = np.bincount(nodes, minlength=n)
        if np.any(use == 0):
            bad("filament_nodes", f"node {int(np.flatnonzero(use == 0)[0])} lies on no chain")
        shared = use > 1
        if self.crosslink_mode == "spring" and shared.any():
            bad("filament_nodes", f"node {int(np.flatnonzero(shared)[0])} is on two chain entries; "
                                  f"spring networks share no nodes")
        if np.any(shared & ~is_xl_node):
            bad("filament_nodes", f"node {int(np.flatnonzero(shared & ~is_xl_node)[0])} is shared by two "
                                  f"chain entries but is no crosslink's node (xl_node)")
        # ---- crosslinks: the two points coincide (or, 3D springs, are r0 apart)
        xf, xa = self.xl_filaments, self.xl_arc
        pa = src.point_at(fsrc[xf[:, 0]], xa[:, 0])
        pb = src.point_at(fsrc[xf[:, 1]], xa[:, 1])
        d = np.hypot.reduce(pa - pb - self.xl_shift * L + self.xl_r0, axis=1)
        if not np.all(d <= tol_xl):
            i = int(np.flatnonzero(~(d <= tol_xl))[0])
            bad("xl_arc", f"crosslink {i}: x_a(s_a) and x_b(s_b) + shift·(Lx, Ly) are {d[i]:.3g} μm "
                          f"apart (xl_filaments, xl_arc and xl_shift disagree)")
        # every chain runs from its first to its last crosslink
        cf = xf.ravel()
        cs = xa.ravel()
        nper = np.bincount(cf, minlength=nf)
        if np.any(nper == 0):
            bad("xl_filaments", f"chain {int(np.flatnonzero(nper == 0)[0])} carries no crosslink")
        lo = np.full(nf, np.inf)
        hi = np.full(nf, -np.inf)
        np.minimum.at(lo, cf, cs)
        np.maximum.at(hi, cf, cs)
        ends = np.maximum(np.abs(arc[ptr[:-1]] - lo), np.abs(arc[ptr[1:] - 1] - hi))
        if not np.all(ends <= tol_xl):
            i = int(np.flatnonzero(~(ends <= tol_xl))[0])
            bad("filament_arc", f"chain {i} runs over arcs [{arc[ptr[i]]:.6g}, {arc[ptr[i + 1] - 1]:.6g}] μm "
                                f"but its crosslinks lie in [{lo[i]:.6g}, {hi[i]:.6g}] μm (a chain "
                                f"ends at its outermost crosslinks)")
        if self.crosslink_mode == "pin":
            self._check_pins(cf, cs, tol_xl, bad)
        else:
            self._check_springs(cf, cs, tol_xl, bad)

    def _entry_near(self, chain: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Index of the chain entry nearest to arc s on chain ``chain`` (exact merge)."""
        fil = self._chain
        m = fil.size
        ch = np.concatenate([fil, chain])
        a = np.concatenate([self.filament_arc, s])
        kind = np.concatenate([np.zeros(m, np.int8), np.ones(chain.size, np.int8)])
        o = np.lexsort((kind, a, ch))
        pos = np.where(kind[o] == 0, o, -1)
        prev = np.maximum.accumulate(pos)
        pos2 = np.where(kind[o] == 0, o, m)
        nxt = np.minimum.accumulate(pos2[::-1])[::-1]
        q = kind[o] == 1
        qi = o[q] - m
        best = np.empty(chain.size, np.int64)
        pv, nx_ = prev[q], nxt[q]
        pv_ok = (pv >= 0) & (fil[np.maximum(pv, 0)] == chain[qi])
        nx_ok = (nx_ < m) & (fil[np.minimum(nx_, m - 1)] == chain[qi])
        dp = np.where(pv_ok, np.abs(self.filament_arc[np.maximum(pv, 0)] - s[qi]), np.inf)
        dn = np.where(nx_ok, np.abs(self.filament_arc[np.minimum(nx_, m - 1)] - s[qi]), np.inf)
        best[qi] = np.where(dp <= dn, pv, nx_)
        return best

    def _check_pins(self, cf, cs, tol, bad) -> None:
        if np.any(self.xl_segments != -1):
            bad("xl_segments", "pins have no attachment segments: every entry must be −1")
        for name in ("xl_frac", "xl_k", "xl_r0"):
            if np.any(getattr(self, name) != 0):
                bad(name, "must be 0 for pins")
        j = self._entry_near(cf, cs)
        m = self.filament_arc.size
        ok = (j >= 0) & (j < m)
        jj = np.clip(j, 0, m - 1)
        node_ok = ok & (self.filament_nodes[jj] == np.repeat(self.xl_node, 2))
        arc_ok = ok & (np.abs(self.filament_arc[jj] - cs) <= tol)
        if not np.all(node_ok & arc_ok):
            e = int(np.flatnonzero(~(node_ok & arc_ok))[0])
            i, side = divmod(e, 2)
            bad("xl_node", f"crosslink {i}: chain {int(cf[e])} has no node at arc {cs[e]:.6g} μm that is "
                           f"its xl_node {int(self.xl_node[i])} (xl_node, xl_filaments, xl_arc and the "
                           f"chains disagree)")

    def _check_springs(self, cf, cs, tol, bad) -> None:
        if np.any(self.xl_node != -1):
            bad("xl_node", "springs have no shared node: every entry must be −1")
        if not np.all(self.xl_k > 0):
            bad("xl_k", "spring stiffnesses must be positive (pN/μm)")
        r0 = np.hypot.reduce(self.xl_r0, axis=1)
        if self.box.dim == 2 and not np.all(r0 <= tol):
            bad("xl_r0", f"crosslink {int(np.flatnonzero(~(r0 <= tol))[0])}: the reference spring vector "
                         f"must be 0 (crosslinks sit at crossings)")
        if self.box.dim == 3 and not np.all(r0 > 0):
            bad("xl_r0", f"crosslink {int(np.flatnonzero(~(r0 > 0))[0])}: a 3D spring crosslink joins "
                         f"two rods at their distance of closest approach, which must be > 0")
        fr = self.xl_frac.ravel()
        if fr.min() < 0 or fr.max() > 1:
            bad("xl_frac", f"fractions along a segment must lie in [0, 1], found [{fr.min():.3g}, {fr.max():.3g}]")
        ptr = self.filament_ptr
        seg = self.xl_segments.ravel()
        first = ptr[cf] - cf  # the chain's first segment (Network.segments numbering)
        nseg = ptr[cf + 1] - ptr[cf] - 1
        local = seg - first
        inside = (local >= 0) & (local < nseg)
        if not np.all(inside):
            e = int(np.flatnonzero(~inside)[0])
            bad("xl_segments", f"crosslink {e // 2}: segment {int(seg[e])} is not a segment of chain "
                               f"{int(cf[e])} (its segments are {int(first[e])}..{int(first[e] + nseg[e] - 1)})")
        a0 = self.filament_arc[ptr[cf] + local]
        a1 = self.filament_arc[ptr[cf] + local + 1]
        gap = np.abs(a0 + fr * (a1 - a0) - cs)
        if not np.all(gap <= tol):
            e = int(np.flatnonzero(~(gap <= tol))[0])
            bad("xl_frac", f"crosslink {e // 2}: segment {int(seg[e])} at fraction {fr[e]:.6g} is arc "
                           f"{a0[e] + fr[e] * (a1[e] - a0[e]):.6g} μm, not its xl_arc {cs[e]:.6g} μm "
                           f"(xl_segments, xl_frac and xl_arc disagree)")

    # ----------------------------------------------------------------- counts
    @property
    def n_nodes(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_dof(self) -> int:
        """Non-affine displacement degrees of freedom, D·n_nodes."""
        return self.box.dim * self.n_nodes

    @property
    def n_filaments(self) -> int:
        return int(self.filament_ptr.size - 1)

    @property
    def n_crosslinks(self) -> int:
        return int(self.xl_filaments.shape[0])

    # ----------------------------------------------------------------- elements
    @cached_property
    def _chain(self):
        ptr = self.filament_ptr
        fil = np.repeat(np.arange(self.n_filaments), np.diff(ptr))
        return fil

    @cached_property
    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(nodes (n_seg, 2), d0 (n_seg, D) μm, filament (n_seg,)) of all stretching elements."""
        fil = self._chain
        same = fil[1:] == fil[:-1]
        i = np.flatnonzero(same)
        nodes = np.stack([self.filament_nodes[i], self.filament_nodes[i + 1]], axis=1)
        src = self.filament_source[fil[i]]
        d0 = (self.source.point_at(src, self.filament_arc[i + 1])
              - self.source.point_at(src, self.filament_arc[i]))
        for a in (nodes, d0):
            a.flags.writeable = False
        return nodes, d0, fil[i]

    @cached_property
    def bends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(nodes (n_b, 3), d0 (n_b, 2, D) μm, filament (n_b,)) of consecutive segment pairs.

        A chain that ends on its own first node with its last segment continuing its first in a
        straight line (a lattice line with every bond present, closed through the periodic box)
        bends at that node too: without the pair its closing node was a free hinge (G of a
        diluted FCC lattice, n = 2, p = 0.45, 18 % low). A chain closed at an angle (a filament
        pinned where it crosses its own image) is pinned there, not bent."""
        snodes, sd0, sfil = self.segments
        same = sfil[1:] == sfil[:-1]
        k = np.flatnonzero(same)
        nodes = np.stack([snodes[k, 0], snodes[k, 1], snodes[k + 1, 1]], axis=1)
        d0 = np.stack([sd0[k], sd0[k + 1]], axis=1)
        fil = sfil[k]
        if sfil.size:
            starts = np.flatnonzero(np.r_[True, sfil[1:] != sfil[:-1]])
            ends = np.r_[starts[1:], sfil.size] - 1
            a, b = sd0[ends], sd0[starts]  # the last segment, then the first
            closes = (snodes[ends, 1] == snodes[starts, 0]) & (ends > starts)
            cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            straight = closes & (cos > 1.0 - 1e-12)
            if straight.any():
                e, st = ends[straight], starts[straight]
                nodes = np.concatenate([nodes, np.stack([snodes[e, 0], snodes[e, 1], snodes[st, 1]], axis=1)])
                d0 = np.concatenate([d0, np.stack([sd0[e], sd0[st]], axis=1)])
                fil = np.concatenate([fil, sfil[e]])
        return nodes, d0, fil

    def segment_of(self, filament: int) -> np.ndarray:
        """Indices of the segments of one filament chain, in order."""
        _, _, sfil = self.segments
        return np.flatnonzero(sfil == filament)

    # ----------------------------------------------------------------- statistics
    @cached_property
    def filament_lengths(self) -> np.ndarray:
        """(n_filaments,) load-bearing (crosslinked) contour length of each chain, μm."""
        a = self.filament_arc
        return a[self.filament_ptr[1:] - 1] - a[self.filament_ptr[:-1]]

    def crosslink_arcs_by_filament(self):
        """Arc positions of crosslinks per filament as (filament (2n,), arc (2n,)), sorted."""
        f = self.xl_filaments.ravel()
        s = self.xl_arc.ravel()
        o = np.lexsort((s, f))
        return f[o], s[o]

    def crosslink_spacing(self) -> float:
        """ℓ_c of the load-bearing network (μm): total first-to-last crosslink contour length over
        the number of crosslink pairs along filaments, Σ_f (n_f − 1) (as in (A.9)), n_f counting
        the crosslink points of filament f. Pins at one node are one point: a lattice site where
        k filaments meet is stored as several pairwise crosslinks (counting the entries made a
        lattice ℓ_c several times shorter than its bond). Springs are a point each, also where
        two share an anchor: two rods within r_c of a rod's end both clamp to it, two contacts
        of (3D.5) (merged, they made ℓ_c of spring-joined rods 5–11 % longer than the build
        report's at r_c/L = 0.1–0.15). InputError without crosslinks."""
        f = self.xl_filaments.ravel()
        s = self.xl_arc.ravel()
        if f.size == 0:
            raise InputError("the network has no crosslinks; ℓ_c is undefined")
        node = np.repeat(np.asarray(self.xl_node), 2)
        # a pin's key is its node; a spring's is its own index (never shared), below every node
        key = np.where(node >= 0, node, -1 - np.repeat(np.arange(self.xl_node.size), 2)).astype(float)
        o = np.lexsort((key, s, f))
        lc = spacing_of_points(f[o], s[o], self.n_filaments, key=key[o])
        if not np.isfinite(lc):
            raise InputError("no filament has two crosslinks; ℓ_c is undefined")
        return lc

    def validate(self, atol: float = 1e-9) -> None:
        """Check the periodic geometry: every segment's d0 joins its nodes modulo the box, to
        ``atol`` × max(1 μm, box side); and every invariant of :meth:`check_consistency`
        (segments shorter than ``MIN_SEGMENT_RTOL`` × the median segment included)."""
        self.check_consistency()
        nodes, d0, _ = self.segments
        gap = self.positions[nodes[:, 1]] - self.positions[nodes[:, 0]] - d0
        gap = self.box.minimum_image(gap)
        if gap.size and np.abs(gap).max() > atol * max(1.0, self.box.lengths.max()):
            raise InputError(f"inconsistent network geometry: segment mismatch {np.abs(gap).max():.3g} μm")
