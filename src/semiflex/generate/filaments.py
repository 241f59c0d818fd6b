"""Random placement of straight filaments (Sec. 2.2, 5.2). The polyline container
:class:`~semiflex.filaments.FilamentSet` lives in :mod:`semiflex.filaments` (a base type: the
network and the store use it without importing the builders)."""

from __future__ import annotations

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError
from semiflex.filaments import FilamentSet

__all__ = ["FilamentSet", "place_random"]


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
