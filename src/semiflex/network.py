"""The discretised network: nodes, filaments as node chains, crosslinks, box.

Pure data plus invariants; no solver state. Geometry of every element is stored as
*reference bond vectors* d0 that already include the periodic image shift, so that under a
homogeneous deformation F and non-affine node displacements u a bond becomes
d = F·d0 + (u_j − u_i) (DESIGN §1). Lees–Edwards periodicity then needs no special case.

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
from semiflex.build.filaments import FilamentSet
from semiflex.errors import InputError
from semiflex.species import Species


def _ro(a, dtype):
    a = np.ascontiguousarray(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Network:
    """A discretised periodic filament network.

    Attributes
    ----------
    box : the reference periodic box.
    species : tuple of :class:`Species`; ``filament_species`` indexes it.
    positions : (n_nodes, 2) reference node positions in the box, μm.
    filament_ptr, filament_nodes : CSR node chains, one per load-bearing filament.
    filament_arc : (len(filament_nodes),) arc position of each chain node on its source
        filament, μm (so the dangling ends cut off are visible as the arc range).
    filament_species : (n_filaments,) species index.
    filament_source : (n_filaments,) index of the source filament in ``source``.
    source : the full-length filament polylines the network was built from.
    crosslink_mode : "pin" or "spring".
    xl_filaments : (n_xl, 2) filament indices (into the chains) joined by each crosslink.
    xl_arc : (n_xl, 2) arc positions on the two source filaments, μm.
    xl_shift : (n_xl, 2) integer image shift: x_a(s_a) = x_b(s_b) + shift·(Lx, Ly).
    xl_node : (n_xl,) shared node of a pin (−1 for springs).
    xl_segments : (n_xl, 2) segment index on each filament (springs; −1 for pins).
    xl_frac : (n_xl, 2) position ξ of the attachment along that segment (springs).
    xl_k : (n_xl,) spring stiffness, pN/μm (0 for pins).
    xl_r0 : (n_xl, 2) reference crosslink vector c_b − c_a incl. image shift (0 at a crossing).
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
        if self.crosslink_mode not in ("pin", "spring"):
            raise InputError(f"crosslink_mode must be 'pin' or 'spring', got {self.crosslink_mode!r}")
        n = self.n_nodes
        if self.positions.shape != (n, 2):
            raise InputError("positions must have shape (n_nodes, 2)")
        if self.filament_nodes.size and (self.filament_nodes.min() < 0 or self.filament_nodes.max() >= n):
            raise InputError("filament_nodes index a node that does not exist")
        if np.any(np.diff(self.filament_ptr) < 2):
            raise InputError("every filament chain needs at least 2 nodes")

    # ----------------------------------------------------------------- counts
    @property
    def n_nodes(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_dof(self) -> int:
        """Non-affine displacement degrees of freedom, 2·n_nodes."""
        return 2 * self.n_nodes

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
        """(nodes (n_seg, 2), d0 (n_seg, 2) μm, filament (n_seg,)) of all stretching elements."""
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
        """(nodes (n_b, 3), d0 (n_b, 2, 2) μm, filament (n_b,)) of consecutive segment pairs."""
        snodes, sd0, sfil = self.segments
        same = sfil[1:] == sfil[:-1]
        k = np.flatnonzero(same)
        nodes = np.stack([snodes[k, 0], snodes[k, 1], snodes[k + 1, 1]], axis=1)
        d0 = np.stack([sd0[k], sd0[k + 1]], axis=1)
        return nodes, d0, sfil[k]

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

    def validate(self, atol: float = 1e-9) -> None:
        """Check the periodic geometry: every segment's d0 joins its nodes modulo the box."""
        nodes, d0, _ = self.segments
        gap = self.positions[nodes[:, 1]] - self.positions[nodes[:, 0]] - d0
        gap = self.box.minimum_image(gap)
        if gap.size and np.abs(gap).max() > atol * max(1.0, self.box.lengths.max()):
            raise InputError(f"inconsistent network geometry: segment mismatch {np.abs(gap).max():.3g} μm")
