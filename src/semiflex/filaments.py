"""Filament geometry before discretisation: polylines in unwrapped coordinates.

A :class:`FilamentSet` holds N filaments as polylines (CSR layout: ``vertex_ptr`` (N+1,),
``vertices`` (V, D) μm, D = the box's dimension, 2 or 3). The first vertex of each filament lies in the reference box; the
rest continue in unwrapped coordinates, so a filament may cross the box edges and is
understood periodically. Randomly generated filaments are straight (2 vertices); user
filaments traced from microscopy may have many.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError


@dataclass(frozen=True, eq=False)
class FilamentSet:
    """Polyline filaments. Arrays are treated as immutable (flags set read-only)."""

    box: Box
    vertex_ptr: np.ndarray  # (N+1,) int64
    vertices: np.ndarray  # (V, D) float64, unwrapped, first vertex of each filament in box
    species: np.ndarray  # (N,) int64 index into the network's species tuple

    def __post_init__(self) -> None:
        ptr = np.ascontiguousarray(self.vertex_ptr, dtype=np.int64)
        v = np.ascontiguousarray(self.vertices, dtype=float)
        sp = np.ascontiguousarray(self.species, dtype=np.int64)
        if ptr.ndim != 1 or ptr.size < 1 or ptr[0] != 0 or np.any(np.diff(ptr) < 2):
            raise InputError("every filament needs at least 2 vertices")
        D = self.box.dim
        if v.ndim != 2 or v.shape[1] != D or v.shape[0] != ptr[-1]:
            raise InputError(f"vertices must have shape ({ptr[-1]}, {D}) in a {D}D box, got {v.shape}")
        if sp.shape != (ptr.size - 1,):
            raise InputError(f"species must have shape ({ptr.size - 1},), got {sp.shape}")
        if not np.all(np.isfinite(v)):
            raise InputError("filament vertices must be finite")
        seg = np.diff(v, axis=0)
        mask = np.ones(len(seg), bool)
        mask[ptr[1:-1] - 1] = False  # differences that straddle two filaments
        if np.any(np.hypot.reduce(seg[mask], axis=1) <= 0):
            raise InputError("filament polylines must not repeat a vertex (zero-length edge)")
        for a in (ptr, v, sp):
            a.flags.writeable = False
        object.__setattr__(self, "vertex_ptr", ptr)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "species", sp)
        # an edge so short that adding it does not change the arc length (1e-17 μm at s = 1 μm)
        # would make two vertices one arc position: point_at could not tell them apart
        da = np.diff(self.vertex_arc)[mask]
        if np.any(da <= 0):
            e = int(np.flatnonzero(mask)[np.flatnonzero(da <= 0)[0]])
            fil = int(np.searchsorted(ptr, e, side="right") - 1)
            raise InputError(f"filament {fil}: edge {e - int(ptr[fil])} is too short to change the "
                             f"arc length (|edge| = {float(np.hypot.reduce(seg[e])):.3g} μm at arc "
                             f"{float(self.vertex_arc[e]):.6g} μm)")

    # ------------------------------------------------------------------ basic views
    @property
    def n_filaments(self) -> int:
        return self.vertex_ptr.size - 1

    @property
    def edge_filament(self) -> np.ndarray:
        """(E,) filament of each polyline edge."""
        counts = np.diff(self.vertex_ptr) - 1
        return np.repeat(np.arange(self.n_filaments), counts)

    @property
    def edge_start_index(self) -> np.ndarray:
        """(E,) index of the first vertex of each edge."""
        is_last = np.zeros(self.vertices.shape[0], bool)
        is_last[self.vertex_ptr[1:] - 1] = True
        return np.flatnonzero(~is_last)

    @cached_property
    def vertex_arc(self) -> np.ndarray:
        """(V,) arc length of every vertex from its filament's start, μm (read-only, cached).

        Accumulated left to right within each filament only (so a filament's arcs do not
        depend on the other filaments of the set): filaments with the same number of vertices
        are the rows of one 2-D ``cumsum``. O(V log N) time and O(V) memory for any mix of
        polyline lengths (one polyline of 10⁶ vertices: milliseconds).
        """
        v = self.vertices
        ptr = self.vertex_ptr
        arc = np.zeros(v.shape[0])
        d = np.diff(v, axis=0)
        seg = np.hypot.reduce(d, axis=1)  # = np.hypot(dx, dy) bit for bit in 2D
        nv = np.diff(ptr)
        order = np.argsort(nv, kind="stable")
        counts = nv[order]
        cut = np.flatnonzero(np.diff(counts)) + 1
        for grp in np.split(order, cut):
            k = int(nv[grp[0]])
            idx = ptr[grp][:, None] + np.arange(k)[None, :]  # (m, k) vertex indices
            arc[idx[:, 1:]] = np.cumsum(seg[idx[:, :-1]], axis=1)
        arc.flags.writeable = False
        return arc

    @cached_property
    def _arc_key(self) -> tuple[np.ndarray, np.ndarray]:
        """Global arc axis (offset of each filament, key of every vertex) for ``point_at``."""
        offset = np.concatenate([[0.0], np.cumsum(self.lengths + 1.0)])[:-1]
        return offset, np.repeat(offset, np.diff(self.vertex_ptr)) + self.vertex_arc

    @property
    def lengths(self) -> np.ndarray:
        """(N,) contour length of each filament, μm."""
        return self.vertex_arc[self.vertex_ptr[1:] - 1]

    def point_at(self, filament: np.ndarray, arc: np.ndarray) -> np.ndarray:
        """Unwrapped position (n, D) of arc position ``arc`` on filament ``filament``."""
        f = np.asarray(filament, dtype=np.int64)
        s = np.asarray(arc, dtype=float)
        va = self.vertex_arc
        ptr = self.vertex_ptr
        nvert = np.diff(ptr)
        if np.all(nvert == 2):  # straight filaments: direct formula
            p0 = self.vertices[ptr[f]]
            p1 = self.vertices[ptr[f] + 1]
            L = va[ptr[f] + 1]
            return p0 + (s / L)[:, None] * (p1 - p0)
        # general polylines: locate the edge on a global arc axis with gaps between filaments
        # (a fast guess), then check it against the filament's own arcs: the global key
        # rounds at the scale of the total length, so near a vertex the guess can be one
        # edge off; those queries are located exactly by a merge on (filament, arc)
        offset, g = self._arc_key
        lo, hi = ptr[f], ptr[f + 1] - 2
        idx = np.clip(np.searchsorted(g, offset[f] + s, side="right") - 1, lo, hi)
        bad = ((s < va[idx]) & (idx > lo)) | ((s >= va[idx + 1]) & (idx < hi))
        if bad.any():
            idx[bad] = self._locate_exact(f[bad], s[bad])
        t = (s - va[idx]) / (va[idx + 1] - va[idx])
        return self.vertices[idx] + t[:, None] * (self.vertices[idx + 1] - self.vertices[idx])

    def _locate_exact(self, f: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Edge (index of its first vertex) holding arc s of filament f: the last vertex with
        arc ≤ s, clipped to the filament's edges; exact, by one lexsort of vertices and queries."""
        ptr = self.vertex_ptr
        vf = np.repeat(np.arange(self.n_filaments), np.diff(ptr))
        fil = np.concatenate([vf, f])
        arc = np.concatenate([self.vertex_arc, s])
        kind = np.concatenate([np.zeros(vf.size, np.int8), np.ones(f.size, np.int8)])
        o = np.lexsort((kind, arc, fil))  # a vertex at exactly s counts as ≤ s
        n_before = np.cumsum(kind[o] == 0)
        idx = np.empty(f.size, np.int64)
        q = kind[o] == 1
        idx[o[q] - vf.size] = n_before[q] - 1
        return np.clip(idx, ptr[f], ptr[f + 1] - 2)

    def directions(self) -> np.ndarray:
        """(N, D) unit end-to-end direction of each filament."""
        ptr = self.vertex_ptr
        d = self.vertices[ptr[1:] - 1] - self.vertices[ptr[:-1]]
        return d / np.hypot.reduce(d, axis=1)[:, None]

    def orientations(self) -> np.ndarray:
        """(N,) end-to-end direction angle of each filament, radians (2D boxes only)."""
        if self.box.dim != 2:
            raise InputError("filament angles are planar: use directions() in a 3D box")
        ptr = self.vertex_ptr
        d = self.vertices[ptr[1:] - 1] - self.vertices[ptr[:-1]]
        return np.arctan2(d[:, 1], d[:, 0])

    @classmethod
    def straight(cls, box: Box, starts: np.ndarray, angles: np.ndarray, lengths: np.ndarray,
                 species: np.ndarray) -> "FilamentSet":
        """Straight filaments from start points (N, 2), angles (N,) rad and lengths (N,) μm."""
        starts = box.wrap(np.asarray(starts, float).reshape(-1, 2))
        n = starts.shape[0]
        lengths = np.asarray(lengths, float)
        if np.any(~np.isfinite(lengths)) or np.any(lengths <= 0):
            raise InputError("filament lengths must be positive and finite")
        e = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        verts = np.empty((2 * n, 2))
        verts[0::2] = starts
        verts[1::2] = starts + lengths[:, None] * e
        return cls(box, np.arange(0, 2 * n + 1, 2), verts, np.asarray(species))
