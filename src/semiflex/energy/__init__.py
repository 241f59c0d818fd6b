"""Energy terms (stretching: Hookean or entropic; bending; crosslink springs) and the model."""

from semiflex.energy.entropic import EntropicStretch, entropic_terms, matched_hookean_terms
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, CrosslinkSpring, HookeanStretch, Term, network_terms

__all__ = ["EnergyModel", "Term", "HookeanStretch", "Bending", "CrosslinkSpring", "EntropicStretch",
           "network_terms", "entropic_terms", "matched_hookean_terms"]
