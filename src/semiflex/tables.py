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

from pydantic import Field

from semiflex.schema import Finite, Table

__all__ = ["Ranged", "Count", "Lengths", "Orientation", "Stiffness", "CrosslinksTable", "DiscretizationTable",
           "IsotropicOrientation"]

#: a finite real number whose range semiflex.limits states
Ranged = Finite
#: an integer ≥ 0
Count = Annotated[int, Field(ge=0)]


class MonoLengths(Table):
    """Every filament of one length L (μm)."""

    kind: Literal["mono", "monodisperse"]
    L: Ranged = Field(description="filament length, μm")


class BidisperseLengths(Table):
    """Two lengths, L_short and ratio·L_short (Sec. 4.2); one of the two long fractions."""

    kind: Literal["bidisperse"]
    L_short: Ranged = Field(description="the short length, μm")
    ratio: Ranged = Field(description="L_long/L_short, ≥ 1")
    long_number_fraction: Optional[Ranged] = Field(None, description="fraction of the filaments that are long")
    long_length_fraction: Optional[Ranged] = Field(None, description="fraction of the filament length in long ones")


class ExponentialLengths(Table):
    """Exponential lengths with mean mean_length, truncated below cutoff (Sec. 4.3)."""

    kind: Literal["exponential"]
    mean_length: Ranged = Field(description="mean length, μm")
    cutoff: Ranged = Field(description="shortest length ℓ0, μm (0 ≤ ℓ0 < mean_length)")


class IsotropicOrientation(Table):
    """Uniformly random orientations."""

    kind: Literal["isotropic"]


class NematicOrientation(Table):
    """Nematic orientations of order S about the director (Sec. 5.1)."""

    kind: Literal["nematic"]
    S: Ranged = Field(description="nematic order parameter, 0 ≤ S < 1")
    director: Finite = Field(0.0, description="director angle, radians from the x axis")


Lengths = Annotated[Union[MonoLengths, BidisperseLengths, ExponentialLengths], Field(discriminator="kind")]
Orientation = Annotated[Union[IsotropicOrientation, NematicOrientation], Field(discriminator="kind")]


class Stiffness(Table):
    """The name and the elastic constants of a species (one of kappa, l_b, Lp)."""

    name: Annotated[str, Field(min_length=1)] = Field(description="label used in crosslink rules and reports")
    mu: Ranged = Field(description="stretching modulus μ, pN")
    kappa: Optional[Ranged] = Field(None, description="bending modulus κ, pN·μm² (one of kappa, l_b, Lp)")
    l_b: Optional[Ranged] = Field(None, description="bending length ℓ_b = sqrt(κ/μ), μm")
    Lp: Optional[Ranged] = Field(None, description="persistence length L_p = κ/k_BT, μm")


class CrosslinksTable(Table):
    """``[crosslinks]``: where filaments cross, a shared node (pin) or a spring."""

    mode: Optional[Literal["pin", "spring"]] = Field(None, description="pin (default) or spring")
    k: Optional[Finite] = Field(None, description="spring stiffness, pN/μm (springs)")
    min_spacing: Optional[Finite] = Field(None, description="crossings closer than this along a filament merge, μm")
    forbidden: Optional[list[Annotated[list[str], Field(min_length=2, max_length=2)]]] = Field(
        None, description="[species, species] pairs that are not crosslinked")


class DiscretizationTable(Table):
    """``[discretization]``: the finite-element mesh (defaults: docs/results_mesh.md)."""

    max_segment: Optional[Ranged] = Field(None, description="μm, elements at most this long (required for springs)")
    interior_nodes: Optional[Count] = Field(None, description="at least this many interior nodes per crosslink span")
    max_segment_lb: Optional[Ranged] = Field(None, description="elements ≤ this × ℓ_b of the stiffest species; 0 = off")
    max_elements_lb: Optional[Annotated[int, Field(ge=1)]] = Field(
        None, description="… but the ℓ_b rule gives a crosslink span at most this many elements")
    min_elements_lb: Optional[Annotated[int, Field(ge=1)]] = Field(
        None, description="… and at least this many, none shorter than ℓ_b/8 or min_spacing (stiff filaments)")
