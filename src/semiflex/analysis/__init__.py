"""Analyses of networks and their deformations. Most read results only (non-affinity,
energy partition, buckling, maps); :mod:`~semiflex.analysis.nematic` and
:mod:`~semiflex.analysis.composite` also build networks and drive solvers and protocols to
measure the quantities of Chapters 4–5. Analyses sit above :mod:`semiflex.protocols` in the
layering (the import contract in pyproject.toml): protocols never import analyses."""
