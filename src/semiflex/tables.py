"""The schema of the network description that a TOML configuration (:mod:`semiflex.config`) and
a ``semiflex-filaments`` JSON (:mod:`semiflex.io`) share: species, length and orientation
distributions, crosslinks and the mesh (issue 17 item 3: one declarative schema layer).

Types, keys and signs are checked here; the physical ranges (:mod:`semiflex.limits`,
docs/formats.md section 5) and the rules that join keys (exactly one of kappa, l_b, Lp; one
density measure) are checked once, by the constructors the tables feed (Species, Density,
CrosslinkSpec, :func:`semiflex.generate.check_discretization`).
"""
from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from semiflex.schema import Finite, Meta, Table, Tagged, describe

__all__ = ["Ranged", "Count", "Lengths", "Orientation", "Stiffness", "CrosslinksTable", "DiscretizationTable",
           "IsotropicOrientation"]

#: a finite real number whose range semiflex.limits states
Ranged = Finite
#: an integer ≥ 0
Count = Annotated[int, Meta(ge=0)]


class MonoLengths(Tagged, tag="mono"):
    """Every filament of one length L (μm)."""

    L: describe(Ranged, "filament length, μm")


class MonodisperseLengths(MonoLengths, tag="monodisperse"):
    """``kind = "monodisperse"``: the same as ``mono``."""


class BidisperseLengths(Tagged, tag="bidisperse"):
    """Two lengths, L_short and ratio·L_short (Sec. 4.2); one of the two long fractions."""

    L_short: describe(Ranged, "the short length, μm")
    ratio: describe(Ranged, "L_long/L_short, ≥ 1")
    long_number_fraction: describe(Optional[Ranged], "fraction of the filaments that are long") = None
    long_length_fraction: describe(Optional[Ranged], "fraction of the filament length in long ones") = None


class ExponentialLengths(Tagged, tag="exponential"):
    """Exponential lengths with mean mean_length, truncated below cutoff (Sec. 4.3)."""

    mean_length: describe(Ranged, "mean length, μm")
    cutoff: describe(Ranged, "shortest length ℓ0, μm (0 ≤ ℓ0 < mean_length)")


class IsotropicOrientation(Tagged, tag="isotropic"):
    """Uniformly random orientations."""


class NematicOrientation(Tagged, tag="nematic"):
    """Nematic orientations of order S about the director (Sec. 5.1)."""

    S: describe(Ranged, "nematic order parameter, 0 ≤ S < 1")
    director: describe(Finite, "director angle, radians from the x axis") = 0.0


Lengths = Union[MonoLengths, MonodisperseLengths, BidisperseLengths, ExponentialLengths]
Orientation = Union[IsotropicOrientation, NematicOrientation]


class Stiffness(Table):
    """The name and the elastic constants of a species (one of kappa, l_b, Lp)."""

    name: describe(Annotated[str, Meta(min_length=1)], "label used in crosslink rules and reports")
    mu: describe(Ranged, "stretching modulus μ, pN")
    kappa: describe(Optional[Ranged], "bending modulus κ, pN·μm² (one of kappa, l_b, Lp)") = None
    l_b: describe(Optional[Ranged], "bending length ℓ_b = sqrt(κ/μ), μm") = None
    Lp: describe(Optional[Ranged], "persistence length L_p = κ/k_BT, μm") = None


class CrosslinksTable(Table):
    """``[crosslinks]``: where filaments cross, a shared node (pin) or a spring."""

    mode: describe(Optional[Literal["pin", "spring"]], "pin (default) or spring") = None
    k: describe(Optional[Finite], "spring stiffness, pN/μm (springs)") = None
    min_spacing: describe(Optional[Finite], "crossings closer than this along a filament merge, μm") = None
    forbidden: describe(Optional[list[Annotated[list[str], Meta(min_length=2, max_length=2)]]],
                        "[species, species] pairs that are not crosslinked") = None


class DiscretizationTable(Table):
    """``[discretization]``: the finite-element mesh (defaults: docs/results_mesh.md)."""

    max_segment: describe(Optional[Ranged], "μm, elements at most this long (required for springs)") = None
    interior_nodes: describe(Optional[Count], "at least this many interior nodes per crosslink span") = None
    max_segment_lb: describe(Optional[Ranged], "elements ≤ this × ℓ_b of the stiffest species; 0 = off") = None
    max_elements_lb: describe(Optional[Annotated[int, Meta(ge=1)]],
                              "… but the ℓ_b rule gives a crosslink span at most this many elements") = None
    min_elements_lb: describe(Optional[Annotated[int, Meta(ge=1)]],
                              "… and at least this many, none shorter than ℓ_b/8 or min_spacing (stiff filaments)") = None
