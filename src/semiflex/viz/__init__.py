"""Every figure semiflex draws, in one package (matplotlib is imported here only, on use; no
module sets a backend — the CLI picks Agg when nothing else has been chosen):

* :mod:`~semiflex.viz.figures` — networks, energy maps, ``save_figure`` (atomic);
* :mod:`~semiflex.viz.analysis` — displacement fields, Γ(r), Γ maps, partitions, buckling;
* :mod:`~semiflex.viz.study` — study figures and per-study reports;
* :mod:`~semiflex.viz.kinetics` — Figs. 6.4–6.12 (labile crosslinks);
* :mod:`~semiflex.viz.dynamics` — rheology (G′, G″, LAOS).
"""
