"""Diluted face-centred cubic (FCC) and simple cubic (SC) networks of straight filaments; the FCC
one is the standard model of 3D rigidity percolation in fibre networks (Broedersz et al., Nat.
Phys. 7, 983 (2011); issue 18).

The FCC lattice of ``n`` conventional cells of side ``a`` per direction (4n³ nodes, 12 bonds of
length a/√2 per node) in a periodic cube of side n·a; its bonds lie on straight lines along the
six ⟨110⟩ directions, and every line closes on itself through the box after 2n bonds. Dilution,
filaments, pins, the phantom variant, pruning and discretisation are those of the shared
lattice builder, :func:`semiflex.generate.lattice.diluted_lattice`; the phantom variant lowers
the connectivity of an undiluted node from 12 to 4.

The SC lattice of ``n`` cells of side ``a`` (n³ nodes, bonds of length a along x, y and z, lines
closing after n bonds) has 6 bonds per node: with freely rotating pins it has a zero-energy
shear mode (columns tilt, every filament stays straight), so G = 0 even undiluted, while it
resists extension along its axes (C_xxxx = μ/a²).
"""

from __future__ import annotations

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError
from semiflex.generate.lattice import check_lattice_args, diluted_lattice
from semiflex.network import Network

__all__ = ["diluted_fcc", "diluted_sc", "FCC_DIRECTIONS", "SC_DIRECTIONS"]

#: the six ⟨110⟩ bond directions of the FCC lattice, in units of a/2
FCC_DIRECTIONS = np.array([[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]], np.int64)
_BASIS = np.array([[0, 0, 0], [0, 1, 1], [1, 0, 1], [1, 1, 0]], np.int64)
#: the three bond directions of the simple cubic lattice, in units of a
SC_DIRECTIONS = np.eye(3, dtype=np.int64)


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
    check_lattice_args(a, p)
    if 4 * n**3 * 6 > 50_000_000:
        raise InputError(f"{n} cells per direction: {24 * n**3:.3g} bonds is too many")
    rng = np.random.default_rng(seed) if rng is None else rng
    m = 2 * n  # lattice period in units of a/2
    h = 0.5 * float(a)
    box = Box(n * float(a), n * float(a), n * float(a))
    cells = np.stack(np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 3)
    sites = (2 * cells[:, None, :] + _BASIS[None]).reshape(-1, 3)  # (4n³, 3), units of a/2
    return diluted_lattice(box, sites, np.full(3, m), np.full(3, h), FCC_DIRECTIONS, h * np.sqrt(2.0), p, species,
                           rng, phantom=phantom, name="FCC", meta={"source": "fcc", "n_cells": n, "a": float(a)})


def diluted_sc(n: int, a: float, p: float, species, *, seed: int | None = None,
               rng: np.random.Generator | None = None, phantom: bool = False) -> tuple[Network, dict]:
    """The diluted simple cubic filament network (module docstring): ``n`` cells of side ``a`` μm
    per direction, bond occupation ``p`` ∈ (0, 1], filaments of ``species`` (one Species).
    Returns (network, report) as :func:`diluted_fcc`; NotRigidError if no cluster wraps the box
    in all three directions."""
    n = int(n)
    if n < 2:
        raise InputError(f"need at least 2 cells per direction, got {n}")
    check_lattice_args(a, p)
    if 3 * n**3 > 50_000_000:
        raise InputError(f"{n} cells per direction: {3 * n**3:.3g} bonds is too many")
    rng = np.random.default_rng(seed) if rng is None else rng
    box = Box(n * float(a), n * float(a), n * float(a))
    sites = np.stack(np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 3)
    return diluted_lattice(box, sites, np.full(3, n), np.full(3, float(a)), SC_DIRECTIONS, float(a), p, species,
                           rng, phantom=phantom, name="SC", meta={"source": "sc", "n_cells": n, "a": float(a)})
