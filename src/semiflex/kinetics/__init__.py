"""Labile crosslinks (Chapter 6): Bell-law unbinding, rebinding, re-equilibration, records.

* :mod:`~semiflex.kinetics.bell` — :class:`Kinetics` (p_off, p_on, δ, k_BT, scheme);
* :mod:`~semiflex.kinetics.bonds` — :class:`Bonds`, the bond states and rest vectors of the
  crosslink springs, held by the one energy engine
  (:meth:`~semiflex.energy.model.EnergyModel.set_parameters`);
* :mod:`~semiflex.kinetics.equilibrium` — :class:`Equilibrator`, re-equilibration with
  CHOLMOD rank-2 updates of one factorisation (stress or strain control);
* :mod:`~semiflex.kinetics.engine` — :class:`LabileSimulation`, the dissertation's
  pseudo-time scheme and event-driven Gillespie KMC, load :class:`Schedule`;
* :mod:`~semiflex.kinetics.results` — :class:`KineticResult` (+ HDF5 save/load);
* :mod:`~semiflex.kinetics.checkpoint` — atomic HDF5 checkpoints, bit-exact resume;
* :mod:`~semiflex.kinetics.stats` — breakage statistics (Figs. 6.10–6.12);
* :mod:`~semiflex.viz.kinetics` — Figs. 6.4–6.12.

Protocols (creep, recovery, unloaded test, force sweep) are in
:mod:`semiflex.protocols.creep`.
"""

from semiflex.kinetics.bell import Kinetics
from semiflex.kinetics.bonds import Bonds
from semiflex.kinetics.engine import EngineOptions, LabileSimulation, Phase, Schedule
from semiflex.kinetics.equilibrium import Equilibrator, RelaxInfo
from semiflex.kinetics.results import KineticResult, load_result, save_result

__all__ = ["Kinetics", "EngineOptions", "LabileSimulation", "Phase", "Schedule", "Equilibrator",
           "RelaxInfo", "Bonds", "KineticResult", "load_result", "save_result"]
