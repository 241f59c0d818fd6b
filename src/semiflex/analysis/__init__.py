"""Analyses of networks and their deformations: they read networks and results (non-affinity,
energy partition, buckling, maps, connectivity, scaling collapses) and never build a network or
drive a solver; the measurements of Chapters 4–5 that do (composite and nematic networks) are
protocols (:mod:`semiflex.protocols.composite`, :mod:`semiflex.protocols.nematic`). Analyses sit
above :mod:`semiflex.protocols` in the layering (the import contract in pyproject.toml)."""
