"""Overdamped dynamics in a viscous solvent and oscillatory rheology (Sec. 7.2 future work).

* :mod:`~semiflex.dynamics.drag` — free-draining slender-body drag, the drag matrix D.
* :mod:`~semiflex.dynamics.fields` — elastic force fields (permanent, labile crosslinks).
* :mod:`~semiflex.dynamics.overdamped` — implicit (BDF2) strain- or stress-controlled dynamics.
* :mod:`~semiflex.dynamics.rheology` — G′(ω), G″(ω) in time and frequency domain, LAOS,
  relaxation modes, step strain and step stress.
"""

from semiflex.dynamics.drag import Drag, drag_matrix, WATER_VISCOSITY
from semiflex.dynamics.fields import LabileField, PermanentField
from semiflex.dynamics.overdamped import OverdampedIntegrator, Sine, StepLoad, Trajectory, block_times, integrate
from semiflex.dynamics.rheology import (Oscillation, StepResponse, fit_harmonics, frequency_response, log_omegas,
                                        oscillate, relaxation_modes, step_strain, step_stress)

__all__ = ["Drag", "drag_matrix", "WATER_VISCOSITY", "LabileField", "PermanentField", "OverdampedIntegrator",
           "Sine", "StepLoad", "Trajectory", "block_times", "integrate", "Oscillation", "StepResponse",
           "fit_harmonics", "frequency_response", "log_omegas", "oscillate", "relaxation_modes", "step_strain",
           "step_stress"]
