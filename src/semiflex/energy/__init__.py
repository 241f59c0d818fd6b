"""Energy terms (stretching: Hookean or entropic; bending; crosslink springs) and the model.

The names are loaded on first use (PEP 562), so that ``semiflex.energy.model`` does not
import the entropic law's scipy.special constants with it."""

from __future__ import annotations

from semiflex._lazy import lazy_names
from typing import TYPE_CHECKING

_LAZY = {
    "EntropicStretch": "semiflex.energy.entropic", "entropic_terms": "semiflex.energy.entropic",
    "matched_hookean_terms": "semiflex.energy.entropic", "EnergyModel": "semiflex.energy.model",
    "Energy": "semiflex.energy.model", "Evaluation": "semiflex.energy.model",
    "Bending": "semiflex.energy.terms", "CrosslinkSpring": "semiflex.energy.terms",
    "HookeanStretch": "semiflex.energy.terms", "Term": "semiflex.energy.terms",
    "network_terms": "semiflex.energy.terms",
}

if TYPE_CHECKING:
    from semiflex.energy.entropic import (
        EntropicStretch,
        entropic_terms,
        matched_hookean_terms,
    )
    from semiflex.energy.model import Energy, EnergyModel, Evaluation
    from semiflex.energy.terms import (
        Bending,
        CrosslinkSpring,
        HookeanStretch,
        Term,
        network_terms,
    )


__getattr__, __dir__ = lazy_names('semiflex.energy', _LAZY, globals())


__all__ = ["EnergyModel", "Energy", "Evaluation", "Term", "HookeanStretch", "Bending", "CrosslinkSpring", "EntropicStretch",
           "network_terms", "entropic_terms", "matched_hookean_terms"]
