"""semiflex: mechanics of 2D crosslinked semiflexible filament networks.

Units throughout: lengths in μm, forces in pN, energies in pN·μm, time in s;
2D moduli (G, C_ijkl) in pN/μm; k_BT = 4.1e-3 pN·μm at room temperature.
Equation numbers refer to M. Bai, *Modeling the Mechanics of the Cytoskeleton*
(PhD dissertation, UCLA 2012).
"""

from semiflex.box import Box
from semiflex.errors import (
    ConfigError,
    ConvergenceError,
    InputError,
    NotRigidError,
    NumericalError,
    SemiflexError,
)
from semiflex.species import (
    Bidisperse,
    Isotropic,
    Monodisperse,
    Nematic,
    Species,
    TruncatedExponential,
    UserLengths,
)

__version__ = "0.1.0"
KBT = 4.1e-3
"""Thermal energy at room temperature, pN·μm."""

__all__ = [
    "Box", "Species", "Monodisperse", "Bidisperse", "TruncatedExponential", "UserLengths",
    "Isotropic", "Nematic", "SemiflexError", "InputError", "ConfigError", "NotRigidError",
    "ConvergenceError", "NumericalError", "KBT", "__version__",
]
