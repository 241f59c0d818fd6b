"""semiflex: mechanics of 2D crosslinked semiflexible filament networks.

Units throughout: lengths in μm, forces in pN, energies in pN·μm, time in s;
2D moduli (G, C_ijkl) in pN/μm; k_BT = 4.1e-3 pN·μm at room temperature.
Equation numbers refer to M. Bai, *Modeling the Mechanics of the Cytoskeleton*
(PhD dissertation, UCLA 2012).

The public names below are loaded on first use (PEP 562 module ``__getattr__``), so that
``import semiflex`` — and with it every ``semiflex`` command, ``--help`` and ``--version``
included — does not pay for numpy and scipy submodules it does not need
(tests/test_startup.py).
"""

from __future__ import annotations

from semiflex._lazy import lazy_names
from typing import TYPE_CHECKING

from semiflex.errors import (
    ConfigError,
    ConvergenceError,
    InputError,
    NotRigidError,
    NumericalError,
    SemiflexError,
)

from semiflex.units import KBT  # thermal energy at room temperature, pN·μm (defined once)

__version__ = "0.1.0"

#: public name -> module that defines it, imported on first access
_LAZY = {
    "Box": "semiflex.box",
    "Species": "semiflex.species",
    "Monodisperse": "semiflex.species",
    "Bidisperse": "semiflex.species",
    "TruncatedExponential": "semiflex.species",
    "UserLengths": "semiflex.species",
    "Isotropic": "semiflex.species",
    "Nematic": "semiflex.species",
}

if TYPE_CHECKING:  # static analysers and IDEs see the eager form
    from semiflex.box import Box
    from semiflex.species import (
        Bidisperse,
        Isotropic,
        Monodisperse,
        Nematic,
        Species,
        TruncatedExponential,
        UserLengths,
    )


__getattr__, __dir__ = lazy_names('semiflex', _LAZY, globals())


__all__ = [
    "Box", "Species", "Monodisperse", "Bidisperse", "TruncatedExponential", "UserLengths",
    "Isotropic", "Nematic", "SemiflexError", "InputError", "ConfigError", "NotRigidError",
    "ConvergenceError", "NumericalError", "KBT", "__version__",
]
