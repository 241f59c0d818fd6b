"""Filament geometry before discretisation: polylines in unwrapped coordinates.

A :class:`FilamentSet` holds N filaments as polylines (CSR layout: ``vertex_ptr`` (N+1,),
``vertices`` (V, 2) μm). The first vertex of each filament lies in the reference box; the
rest continue in unwrapped coordinates, so a filament may cross the box edges and is
understood periodically. Randomly generated filaments are straight (2 vertices); user
filaments traced from microscopy may have many.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError


@dataclass(frozen=True, eq=False)
class FilamentSet:
    """Polyline filaments. Arrays are treated as immutable (flags set read-only)."""

    box: Box
    vertex_ptr: np.ndarray  # (N+1,) int64
    vertices: np.ndarray  # (V, 2) float64, unwrapped, first vertex of each filament in box
    species: np.ndarray  # (N,) int64 index into the network's species tuple

    def __post_init__(self) -> None:
        ptr = np.ascontiguousarray(self.vertex_ptr, dtype=np.int64)
        v = np.ascontiguousarray(self.vertices, dtype=float)
        sp = np.ascontiguousarray(self.species, dtype=np.int64)
        if ptr.ndim != 1 or ptr.size < 1 or ptr[0] != 0 or np.any(np.diff(ptr) < 2):
            raise InputError("every filament needs at least 2 vertices")
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] != ptr[-1]:
            raise InputError(f"vertices must have shape ({ptr[-1]}, 2), got {v.shape}")
        if sp.shape != (ptr.size - 1,):
            raise InputError(f"species must have shape ({ptr.size - 1},), got {sp.shape}")
        if not np.all(np.isfinite(v)):
            raise InputError("filament vertices must be finite")
        seg = np.diff(v, axis=0)
        mask = np.ones(len(seg), bool)
        mask[ptr[1:-1] - 1] = False  # differences that straddle two filaments
        if np.any(np.hypot(seg[mask, 0], seg[mask, 1]) <= 0):
            raise InputError("filament polylines must not repeat a vertex (zero-length edge)")
        for a in (ptr, v, sp):
            a.flags.writeable = False
        object.__setattr__(self, "vertex_ptr", ptr)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "species", sp)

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

    @property
    def vertex_arc(self) -> np.ndarray:
        """(V,) arc length of every vertex from its filament's start, μm."""
        v = self.vertices
        ptr = self.vertex_ptr
        seg = np.hypot(*np.diff(v, axis=0).T)
        arc = np.zeros(v.shape[0])
        first = ptr[:-1]
        nv = np.diff(ptr)
        # accumulate within each filament only, so arcs do not depend on other filaments
        for k in range(1, int(nv.max())):
            m = nv > k
            i = first[m] + k
            arc[i] = arc[i - 1] + seg[i - 1]
        return arc

    @property
    def lengths(self) -> np.ndarray:
        """(N,) contour length of each filament, μm."""
        return self.vertex_arc[self.vertex_ptr[1:] - 1]

    def point_at(self, filament: np.ndarray, arc: np.ndarray) -> np.ndarray:
        """Unwrapped position (n, 2) of arc position ``arc`` on filament ``filament``."""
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
        offset = np.concatenate([[0.0], np.cumsum(self.lengths + 1.0)])[:-1]
        g = np.repeat(offset, nvert) + va
        key = offset[f] + s
        idx = np.searchsorted(g, key, side="right") - 1
        idx = np.clip(idx, ptr[f], ptr[f + 1] - 2)
        t = (s - va[idx]) / (va[idx + 1] - va[idx])
        return self.vertices[idx] + t[:, None] * (self.vertices[idx + 1] - self.vertices[idx])

    def orientations(self) -> np.ndarray:
        """(N,) end-to-end direction angle of each filament, radians."""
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


def place_random(box: Box, species_list, counts, rng: np.random.Generator) -> FilamentSet:
    """Random straight filaments: uniform start points in the box, angles and lengths from
    each species' distributions (Sec. 2.2, 5.2). Same Generator state → identical output.

    ``counts[i]`` filaments of ``species_list[i]``.
    """
    starts, angles, lengths, sp = [], [], [], []
    for i, (s, n) in enumerate(zip(species_list, counts)):
        n = int(n)
        if n < 0:
            raise InputError(f"species {s.name!r}: filament count must be ≥ 0, got {n}")
        if n == 0:
            continue
        starts.append(rng.uniform(0.0, 1.0, size=(n, 2)) * box.lengths)
        angles.append(s.orientation.sample(rng, n))
        lengths.append(s.lengths.sample(rng, n))
        sp.append(np.full(n, i))
    if not starts:
        raise InputError("the network has no filaments (all counts are 0)")
    return FilamentSet.straight(box, np.concatenate(starts), np.concatenate(angles),
                                np.concatenate(lengths), np.concatenate(sp))
