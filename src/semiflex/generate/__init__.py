"""Network generation: random placement, periodic crossing search, pruning, discretisation.

:func:`build_network` runs the whole pipeline from a :class:`NetworkSpec` and returns the
:class:`~semiflex.network.Network` with a :class:`BuildReport` of what was measured and
removed. :func:`network_from_filaments` runs the same pipeline on user-supplied
filaments (optionally with an explicit crosslink list instead of the crossing search).
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field

import numpy as np

from semiflex.box import Box
from semiflex.generate.crossings import Crossings, find_crossings, find_crossings_bruteforce
from semiflex.generate.discretize import MAX_NODES, discretize
from semiflex.generate.filaments import place_random
from semiflex.filaments import FilamentSet
from semiflex.generate.prune import (apply_rule, enforce_min_spacing, mean_crosslink_spacing,
                                  prune_degree, spanning_cluster)
from semiflex import limits
from semiflex.errors import InputError, ModelWarning, NotRigidError
from semiflex.network import Network
from semiflex.progress import ProgressCallback
from semiflex.progress import report as report_progress
from semiflex.species import Species

log = logging.getLogger(__name__)

__all__ = ["Density", "CrosslinkSpec", "RodContacts", "NetworkSpec", "BuildReport", "build_network", "build_from_spec",
           "network_from_filaments", "count_for_density", "FilamentSet", "Crossings",
           "find_crossings", "find_crossings_bruteforce"]


@dataclass(frozen=True)
class Density:
    """How many filaments of a species: exactly one of the five fields is set.

    count : number of filaments.
    number_density : filaments per μm² (per μm³ in a 3D box).
    length_density : filament length per area ρ = N⟨L⟩/A, μm/μm² (3.7; the axes of Fig. 3.1
        are its long and short parts times L_s); per volume, μm/μm³, in a 3D box.
    L_over_lc : target ⟨L⟩/ℓ_c, solved for ρ from the analytic ℓ_c (A.16, A.15, 5.2; in 3D the
        rod contacts' (3D.5), monodisperse only).
    L_over_lambda : target ⟨L⟩/λ with λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1); planar networks only.
    """

    count: int | None = None
    number_density: float | None = None
    L_over_lc: float | None = None
    L_over_lambda: float | None = None
    length_density: float | None = None
    z: float = 1.0 / 3.0

    def __post_init__(self) -> None:
        given = [k for k in ("count", "number_density", "length_density", "L_over_lc", "L_over_lambda")
                 if getattr(self, k) is not None]
        if len(given) != 1:
            raise InputError(f"density: give exactly one of count, number_density, length_density, "
                             f"L_over_lc, L_over_lambda (got {given or 'none'})")
        v = getattr(self, given[0])
        if given[0] == "count":
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InputError(f"density.count must be a non-negative integer, got {v!r}")
        else:  # counts: generate.MAX_FILAMENTS, checked with the node estimate before allocating
            limits.check(given[0], v, f"density.{given[0]}")  # ranges: semiflex.limits
        limits.check("z", self.z, "density.z")


def count_for_density(species: Species, density: Density, box: Box, rods: RodContacts | None = None) -> int:
    """Number of filaments of ``species`` in ``box`` for the requested density; a 3D box needs
    ``rods`` (its capture distance sets L/ℓ_c)."""
    from semiflex import theory

    if density.count is not None:
        return int(density.count)
    if density.number_density is not None:
        rho = density.number_density
    elif density.length_density is not None:
        rho = density.length_density / species.lengths.mean()
    elif box.dim == 3:
        if density.L_over_lambda is not None:
            raise InputError("density.L_over_lambda is defined for planar networks (λ of (4.1)); in 3D give "
                             "L_over_lc, count, number_density or length_density")
        if rods is None:
            raise InputError("a 3D network needs its rod contact rule (RodContacts: the capture distance)")
        if not hasattr(species.lengths, "L"):
            raise InputError("a target L/ℓc for 3D rods needs monodisperse lengths ((3D.5) is for one length)")
        L = float(species.lengths.L)
        rho_len = theory.rho_for_L_over_lc_rods_3d(density.L_over_lc, L, rods.capture, S=rods.S)
        return int(round(rho_len / L * box.measure))
    else:
        dist = species.lengths
        S = species.orientation.order_parameter
        kw: dict = {}
        if S > 0:
            if not hasattr(dist, "L"):
                raise InputError("a target L/ℓc for a nematic network needs monodisperse lengths")
            kw = {"L": dist.L, "S": S}
        elif hasattr(dist, "L"):
            kw = {"L": dist.L}
        else:
            kw = {"dist": dist}
        if density.L_over_lc is not None:
            rho = theory.rho_for_L_over_lc(density.L_over_lc, **kw)
        else:
            rho = theory.rho_for_L_over_lambda(density.L_over_lambda, species.l_b, z=density.z, **kw)
    return int(round(rho * box.measure))


#: the default minimum pin spacing, μm (CrosslinkSpec.min_spacing; the dissertation's code)
DEFAULT_MIN_SPACING = 0.003


@dataclass(frozen=True)
class CrosslinkSpec:
    """How crossings become crosslinks.

    mode : "pin" (rigid, shared node) or "spring" (stiffness ``k`` pN/μm, Sec. 6.2.1).
    min_spacing : pins closer than this along a filament (μm) are dropped (Sec. 2.1.4).
        Default 0.003 μm, the value of the dissertation's code: shorter spans make the
        bending stiffness κ/ℓ³ of the tiny segments explode (condition numbers > 1e11,
        forces lost in roundoff). Set 0 to keep every crossing. The default is absolute: where
        it drops more than 20 % of a network's crossings (ℓ_c ≲ 0.03 μm) the build warns, more
        than 50 % it refuses (:data:`MIN_SPACING_WARN`); a value set explicitly is taken as
        meant (an excluded distance between crosslinkers).
    forbidden : species-name pairs that never crosslink, e.g. (("mt", "mt"),).
    """

    mode: str = "pin"
    k: float = 0.0
    min_spacing: float = DEFAULT_MIN_SPACING
    forbidden: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in ("pin", "spring"):
            raise InputError(f"crosslinks.mode must be 'pin' or 'spring', got {self.mode!r}")
        if self.mode == "spring" and not (self.k > 0):
            raise InputError(f"crosslinks.k must be a positive stiffness (pN/μm) for springs, got {self.k}")
        if self.mode == "spring":
            limits.check("k", self.k, "crosslinks.k")
        limits.check("min_spacing", self.min_spacing, "crosslinks.min_spacing")
        object.__setattr__(self, "forbidden", tuple(tuple(p) for p in self.forbidden))
        for p in self.forbidden:
            if len(p) != 2:
                raise InputError(f"crosslinks.forbidden entries are [species, species] pairs, got {p!r}")

    def allowed_matrix(self, species: tuple[Species, ...]) -> np.ndarray:
        names = [s.name for s in species]
        allowed = np.ones((len(names), len(names)), bool)
        for a, b in self.forbidden:
            for x in (a, b):
                if x not in names:
                    raise InputError(f"crosslinks.forbidden names unknown species {x!r}; species are {names}")
            i, j = names.index(a), names.index(b)
            allowed[i, j] = allowed[j, i] = False
        return allowed


# Default discretisation (docs/results_mesh.md): every crosslink span gets elements no longer
# than ℓ_b (the smallest bending length of the species; not below 1e-3 μm), from this rule at
# most 12 elements per span, and no interior node is forced (a span shorter than ℓ_b is one
# element). Within 1 % of the mesh-converged linear G at L/λ = 2.5–30 for ℓ_b/L = 0.0015–0.024
# (worst seed −0.74 %).
DEFAULT_INTERIOR_NODES = 0
DEFAULT_MAX_SEGMENT_LB = 1.0
DEFAULT_MAX_ELEMENTS_LB = 12
DEFAULT_MIN_ELEMENTS_LB = 4  # stiff filaments: docs/results_mesh.md, "Stiff filaments"
MAX_ELEMENTS_LB = 100  # as the interior_nodes limit


def bending_length_segment(species, max_segment_lb: float, present=None) -> float | None:
    """The element length bound of the ℓ_b rule, μm: ``max_segment_lb`` × the smallest ℓ_b
    of ``species`` (of those whose index is in ``present``, if given and not empty), but not
    below the lower end of the stated range of max_segment (1e-3 μm, semiflex.limits: shorter
    elements make E_uu ill-conditioned — with ℓ_b = 1.4e-4 μm, elements of ℓ_b made G from
    the Schur complement and from the harmonic energy differ by 3.5e-4, at 1e-3 μm by 7e-5,
    for the same accuracy in G); None when the rule is off (``max_segment_lb`` = 0)."""
    if not max_segment_lb:
        return None
    sel = [species[int(i)] for i in present] if present is not None and len(present) else list(species)
    return max(float(max_segment_lb) * min(float(s.l_b) for s in sel), limits.LIMITS["max_segment"].lo)


def check_discretization(max_segment, interior_nodes, max_segment_lb, max_elements_lb,
                         min_elements_lb) -> None:
    """The ranges of the five mesh settings (a TOML's [discretization], a filament JSON's
    "discretization"): max_segment None or in the range ``limits.LIMITS["max_segment"]``,
    interior_nodes in ``limits.LIMITS["interior_nodes"]``, and the ℓ_b rule."""
    if max_segment is not None:
        if (isinstance(max_segment, bool) or not isinstance(max_segment, (int, float, np.number))
                or not (max_segment > 0)):
            raise InputError(f"discretization.max_segment must be a positive length (μm), got {max_segment!r}")
        limits.check("max_segment", max_segment, "discretization.max_segment")
    if isinstance(interior_nodes, bool) or not isinstance(interior_nodes, (int, np.integer)):
        raise InputError(f"discretization.interior_nodes must be an integer in "
                         f"{limits.LIMITS['interior_nodes'].interval()}, got {interior_nodes!r}")
    limits.check("interior_nodes", interior_nodes, "discretization.interior_nodes")
    _check_lb_rule(max_segment_lb, max_elements_lb, min_elements_lb)


def _check_lb_rule(max_segment_lb, max_elements_lb, min_elements_lb) -> None:
    if (isinstance(max_segment_lb, bool) or not isinstance(max_segment_lb, (int, float, np.number))
            or not np.isfinite(max_segment_lb) or not 0 <= max_segment_lb <= 1e3):
        raise InputError(f"discretization.max_segment_lb must be a number in [0, 1000] (element length "
                         f"bound in units of ℓ_b; 0 turns the rule off), got {max_segment_lb!r}")
    if (isinstance(max_elements_lb, bool) or not isinstance(max_elements_lb, (int, np.integer))
            or not 1 <= max_elements_lb <= MAX_ELEMENTS_LB):
        raise InputError(f"discretization.max_elements_lb must be an integer in [1, {MAX_ELEMENTS_LB}] "
                         f"(elements per crosslink span from the ℓ_b rule), got {max_elements_lb!r}")
    if (isinstance(min_elements_lb, bool) or not isinstance(min_elements_lb, (int, np.integer))
            or not 1 <= min_elements_lb <= MAX_ELEMENTS_LB):
        raise InputError(f"discretization.min_elements_lb must be an integer in [1, {MAX_ELEMENTS_LB}] "
                         f"(least elements per crosslink span from the ℓ_b rule), got {min_elements_lb!r}")


MAX_FILAMENTS = 10_000_000


@dataclass(frozen=True)
class RodContacts:
    """How rods are placed and crosslinked in a 3D box (:mod:`semiflex.generate.rods3d`).

    capture : r_c, μm: two rods (or a rod and a periodic image) whose axes pass within r_c are
        crosslinked at their closest approach (pins at the midpoint, or springs of rest length
        the gap).
    S : nematic order ⟨P2(u·d)⟩ of the rod directions (Watson distribution), −0.45…0.95;
        0 is isotropic. This is the 3D order parameter, not the planar S = I1(α)/I0(α) of a
        species' orientation (which must stay isotropic in 3D).
    director : the nematic axis d, a 3-vector (normalised).
    """

    capture: float
    S: float = 0.0
    director: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        r = self.capture
        if isinstance(r, bool) or not isinstance(r, (int, float, np.number)) or not (np.isfinite(r) and r > 0):
            raise InputError(f"rods.capture must be a positive distance (μm), got {r!r}")
        limits.check("capture", float(r), "rods.capture")
        S = self.S
        if isinstance(S, bool) or not isinstance(S, (int, float, np.number)) or not -0.45 <= S <= 0.95:
            raise InputError(f"rods.S (3D nematic order ⟨P2⟩) must be a number in [-0.45, 0.95], got {S!r}")
        d = tuple(self.director) if isinstance(self.director, (list, tuple)) else None
        if (d is None or len(d) != 3 or any(isinstance(v, bool) or not isinstance(v, (int, float, np.number))
                                             for v in d)
                or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0):
            raise InputError(f"rods.director must be a non-zero 3-vector [x, y, z], got {self.director!r}")
        object.__setattr__(self, "capture", float(r))
        object.__setattr__(self, "S", float(S))
        object.__setattr__(self, "director", tuple(float(v) for v in d))


@dataclass(frozen=True)
class NetworkSpec:
    """Everything needed to generate a random network (validated, immutable).

    Discretisation of pinned networks: a crosslink span of length d (μm) gets
    max(interior_nodes, ceil(d / max_segment) − 1, n_lb − 1) interior nodes, where the ℓ_b rule
    gives n_lb = min(max(ceil(d / h_b), min(min_elements_lb, ⌊d / f⌋)), max_elements_lb)
    elements: elements ≤ h_b, at least min_elements_lb where they are no shorter than h_b/8
    (``discretize.MIN_ELEMENT_LB``), 1e-3 μm and the pins' min_spacing (f, the largest of the
    three), at most max_elements_lb; h_b = max(max_segment_lb·ℓ_b,
    1e-3 μm) with ℓ_b the smallest bending length of the species (:func:`bending_length_segment`).
    Defaults (0, None, 1.0, 12, 4), chosen by the convergence study docs/results_mesh.md: G within
    1 % of the converged mesh (0.74 % the worst case measured, stiff filaments included).
    ``max_segment_lb = 0`` turns the ℓ_b rule off (with ``interior_nodes = 1`` that is the
    earlier default mesh, 7–18 % low in G at L/λ = 2.5–5). Spring networks use max_segment only.
    """

    box: Box
    species: tuple[Species, ...]
    densities: tuple[Density, ...]
    crosslinks: CrosslinkSpec = CrosslinkSpec()
    max_segment: float | None = None
    interior_nodes: int = DEFAULT_INTERIOR_NODES
    seed: int = 0
    max_segment_lb: float = DEFAULT_MAX_SEGMENT_LB
    max_elements_lb: int = DEFAULT_MAX_ELEMENTS_LB
    min_elements_lb: int = DEFAULT_MIN_ELEMENTS_LB
    rods: RodContacts | None = None  # 3D boxes only: placement order and the contact rule

    def __post_init__(self) -> None:
        object.__setattr__(self, "species", tuple(self.species))
        object.__setattr__(self, "densities", tuple(self.densities))
        if not self.species:
            raise InputError("a network needs at least one species")
        if len(self.species) != len(self.densities):
            raise InputError("give one density per species")
        names = [s.name for s in self.species]
        if len(set(names)) != len(names):
            raise InputError(f"species names must be unique, got {names}")
        for sp in self.species:
            if sp.central:
                raise InputError(f"species {sp.name!r} has no bending stiffness (kappa = 0): a random network "
                                 f"of such filaments is floppy, and its mesh rule is in units of l_b; central "
                                 f"forces are for a [lattice]")
        limits.check("box_side", self.box.Lx, "box.Lx")  # ranges: semiflex.limits
        limits.check("box_side", self.box.Ly, "box.Ly")
        if self.box.dim == 3:
            limits.check("box_side", self.box.Lz, "box.Lz")
            if self.rods is None:
                raise InputError("a 3D network needs the rod contact rule: [rods] capture = r_c (μm)")
            for sp in self.species:
                if sp.orientation.order_parameter != 0.0:
                    raise InputError(f"species {sp.name!r}: in 3D the rods' nematic order is [rods] S "
                                     f"(⟨P2⟩ about [rods] director); the species orientation must be isotropic")
        elif self.rods is not None:
            raise InputError("[rods] (capture distance, 3D order) is for 3D boxes; this box is planar")
        check_discretization(self.max_segment, self.interior_nodes, self.max_segment_lb, self.max_elements_lb,
                             self.min_elements_lb)
        if self.crosslinks.mode == "spring" and self.max_segment is None:
            raise InputError("spring crosslinks need discretization.max_segment (uniform segments, Sec. 6.2.1)")

    def counts(self) -> list[int]:
        return [count_for_density(s, d, self.box, self.rods) for s, d in zip(self.species, self.densities)]

    def size_estimate(self, counts: list[int] | None = None) -> dict:
        """Expected size of the network before anything is allocated: filaments, crossings
        ≈ (ΣL)²/(πA) (isotropic straight filaments, measured within 2 %; fewer if nematic) and an
        upper estimate of the nodes, 2 crossings (1 + interior_nodes) + 2 filaments, or
        ΣL/max_segment + 2 filaments if larger (measured 1.5–2× the nodes actually built), or
        2 crossings + min(max(ΣL/h_b, 2 crossings (min_elements_lb − 1)), 2 crossings
        (max_elements_lb − 1)) + 2 filaments for the ℓ_b rule if larger."""
        counts = self.counts() if counts is None else counts
        total_length = float(sum(n * s.lengths.mean() for n, s in zip(counts, self.species)))
        if self.box.dim == 3:  # contacts of rods of the mean length, (3D.4), half per rod
            from semiflex import theory

            Lm = max(total_length / max(1, sum(counts)), 1e-9)
            rho = max(total_length / self.box.measure, 1e-300)
            w, e = theory.contacts_per_rod_3d(rho, Lm, self.rods.capture, self.rods.S)
            crossings = 0.5 * sum(counts) * float(w + e)
        else:
            crossings = total_length ** 2 / (np.pi * self.box.area)
        nodes = 2.0 * crossings * (1 + int(self.interior_nodes)) + 2.0 * sum(counts)
        if self.max_segment is not None:
            nodes = max(nodes, total_length / self.max_segment + 2.0 * sum(counts))
        h_lb = bending_length_segment(self.species, self.max_segment_lb,
                                      [i for i, c in enumerate(counts) if c > 0])
        if h_lb is not None and self.crosslinks.mode == "pin":
            nodes = max(nodes, 2.0 * crossings + 2.0 * sum(counts)
                        + min(max(total_length / h_lb, 2.0 * crossings * (int(self.min_elements_lb) - 1)),
                              2.0 * crossings * (int(self.max_elements_lb) - 1)))
        return {"filaments": int(sum(counts)), "total_length": total_length, "crossings": crossings,
                "nodes": nodes}


@dataclass(frozen=True)
class BuildReport:
    """What the build measured and removed. Lengths in μm."""

    n_placed: int
    n_crossings: int
    l_c: float  # mean spacing of all crosslinks (after the species rule, before dropping/pruning)
    l_c_network: float  # mean spacing along the load-bearing network
    l_c_matrix: float = float("nan")  # as l_c, matrix (species 0) crossings with the matrix only
    removed: dict = field(default_factory=dict)
    counts_by_species: dict = field(default_factory=dict)
    S_measured: float = 0.0  # nematic order of the placed matrix (species 0) filaments
    crosslinks_per_filament: float = 0.0
    mean_length: float = 0.0
    dangling_length_removed: float = 0.0

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _measured_order(fs: FilamentSet) -> float:
    """The nematic order of the placed filaments of the matrix (species 0, whose target S the
    reports print beside it; another species may be isotropic): the planar |⟨e^{2iθ}⟩|, or
    ⟨P2⟩ in 3D."""
    matrix = np.asarray(fs.species) == 0
    if fs.box.dim == 3:
        from semiflex.generate.rods3d import nematic_order_3d

        return nematic_order_3d(fs.directions()[matrix])
    return _order_parameter(fs.orientations()[matrix])


def _order_parameter(angles: np.ndarray) -> float:
    return float(np.abs(np.mean(np.exp(2j * angles)))) if angles.size else 0.0


def _warn_long_filaments(fs: FilamentSet) -> None:
    """ModelWarning when a filament is longer than the shorter box side: it can cross its own
    periodic image, and the box is too small for the network to stand for an infinite one."""
    if fs.n_filaments == 0:
        return
    L = float(fs.lengths.max())
    side = float(np.min(fs.box.lengths))  # in 3D Lz too
    if L > side * (1.0 + 1e-9):  # lengths from vertex differences carry round-off
        warnings.warn(ModelWarning(
            f"a filament is {L:.4g} μm long, longer than the box side {side:.4g} μm: it can cross its own "
            f"periodic image; use a box of at least 2× the longest filament for bulk properties"),
            stacklevel=4)


#: fractions of the crossings that the default minimum-spacing rule may drop: above the first a
#: ModelWarning, above the second the network is refused. At 0.003 μm the rule drops 4 % of
#: examples/mono.toml's crossings and G moves by ≤ 0.5 % if they are kept (docs/results_mesh.md,
#: "Minimum pin spacing"); the rule is absolute, so the same network scaled down 20× loses 55 % and
#: its G/G_affine falls 3× (L/λ and G_affine count every crossing)
MIN_SPACING_WARN, MIN_SPACING_REFUSE = 0.2, 0.5


def _check_min_spacing_drop(dropped: int, total: int, min_spacing: float, l_c: float) -> None:
    """ModelWarning or InputError when the default ``min_spacing`` (μm) dropped a large fraction
    of the ``total`` crossings of mean spacing ``l_c`` (μm): the network built is then sparser
    than the density it was asked for, which its L/λ and G_affine still describe. A value set
    by the user is a model choice and passes."""
    if min_spacing != DEFAULT_MIN_SPACING or total == 0 or dropped <= MIN_SPACING_WARN * total:
        return
    msg = (f"the default crosslinks.min_spacing = {min_spacing:g} μm dropped {dropped} of {total} crossings "
           f"({100 * dropped / total:.0f} %; mean spacing ℓ_c = {l_c:.3g} μm): the network is sparser than its "
           f"density, which L/λ and G_affine describe. Set crosslinks.min_spacing: a small fraction of ℓ_c "
           f"(the default is for ℓ_c ≳ 0.03 μm), or another value if excluded crosslinks are meant")
    if dropped > MIN_SPACING_REFUSE * total:
        raise InputError(msg)
    warnings.warn(ModelWarning(msg), stacklevel=4)


def _pipeline(fs: FilamentSet, species, crossings: Crossings, xl: CrosslinkSpec,
              max_segment, interior_nodes, meta, max_segment_lb: float = DEFAULT_MAX_SEGMENT_LB,
              max_elements_lb: int = DEFAULT_MAX_ELEMENTS_LB,
              progress: ProgressCallback | None = None,
              min_elements_lb: int = DEFAULT_MIN_ELEMENTS_LB) -> tuple[Network, BuildReport]:
    report_progress(progress, "build", 2, BUILD_STEPS, step="pruning", n_crossings=int(crossings.n))
    check_discretization(max_segment, interior_nodes, max_segment_lb, max_elements_lb, min_elements_lb)
    _warn_long_filaments(fs)
    n = fs.n_filaments
    meta = dict(meta)
    meta["discretization"] = {"max_segment": max_segment, "interior_nodes": int(interior_nodes),
                              "max_segment_lb": float(max_segment_lb), "max_elements_lb": int(max_elements_lb),
                              "min_elements_lb": int(min_elements_lb)}
    meta["crosslinks"] = {"mode": xl.mode, "k": float(xl.k), "min_spacing": float(xl.min_spacing),
                          "forbidden": [list(p) for p in xl.forbidden]}
    removed: dict = {}
    c, removed["crosslinks_forbidden_pair"] = apply_rule(crossings, fs.species, xl.allowed_matrix(species))
    l_c_all, _ = mean_crosslink_spacing(c, n)
    if np.isfinite(l_c_all) and l_c_all > 0:  # (none: NotRigidError below)
        limits.check_lb_over_lc(species, l_c_all, "network")
    if len(species) > 1:  # Chapter 4: the matrix's own ℓ_c, from matrix–matrix crosslinks only
        mm = (fs.species[c.fa] == 0) & (fs.species[c.fb] == 0)
        l_c_mat, _ = mean_crosslink_spacing(c.subset(mm), n)
    else:
        l_c_mat = l_c_all
    if xl.mode == "pin":
        n_before = c.n
        c, removed["crosslinks_min_spacing"] = enforce_min_spacing(c, xl.min_spacing)
        _check_min_spacing_drop(removed["crosslinks_min_spacing"], n_before, xl.min_spacing, l_c_all)
    else:
        removed["crosslinks_min_spacing"] = 0
    c, alive, nfew = prune_degree(c, n)
    removed["filaments_lt2_crosslinks"] = nfew
    span, nclus = spanning_cluster(c, alive)
    if not span.any():
        raise NotRigidError(
            f"no cluster of crosslinked filaments spans the periodic box in every direction "
            f"({int(alive.sum())} of {n} filaments have ≥ 2 crosslinks): the network is below "
            f"rigidity percolation and its shear modulus is G = 0. Increase the density.")
    removed["filaments_nonspanning"] = int(alive.sum() - span.sum())
    removed["clusters_nonspanning"] = nclus
    c = c.subset(span[c.fa] & span[c.fb])
    removed["crosslinks_pruned"] = int(crossings.n - removed["crosslinks_forbidden_pair"]
                                       - removed["crosslinks_min_spacing"] - c.n)
    l_c_net, nper = mean_crosslink_spacing(c, n)
    report_progress(progress, "build", 3, BUILD_STEPS, step="discretising", n_crosslinks=int(c.n))
    net = discretize(fs, species, c, span, mode=xl.mode, max_segment=max_segment,
                     interior_nodes=interior_nodes, k=xl.k, meta=meta,
                     lb_segment=(bending_length_segment(species, max_segment_lb, np.unique(fs.species[span]))
                                 if xl.mode == "pin" else None),
                     lb_max_elements=int(max_elements_lb), lb_min_elements=int(min_elements_lb),
                     lb_min_length=float(xl.min_spacing) if xl.mode == "pin" else 0.0)
    lengths = fs.lengths
    dangling = float(lengths[span].sum() - net.filament_lengths.sum())
    counts = {s.name: int(np.sum(net.filament_species == i)) for i, s in enumerate(species)}
    report = BuildReport(
        n_placed=n, n_crossings=crossings.n, l_c=l_c_all, l_c_network=l_c_net, l_c_matrix=l_c_mat,
        removed=removed,
        counts_by_species=counts, S_measured=_measured_order(fs),
        crosslinks_per_filament=float(2 * c.n / max(1, int(span.sum()))),
        mean_length=float(lengths.mean()), dangling_length_removed=dangling)
    report_progress(progress, "build", BUILD_STEPS, BUILD_STEPS, step="done", n_dof=int(net.n_dof))
    log.info("network: %d filaments, %d crosslinks, %d DOF (%d placed, %d crossings)", net.n_filaments,
             net.n_crosslinks, net.n_dof, n, crossings.n)
    return net, report


BUILD_STEPS = 4  # placing, crossing search, pruning, discretising: the "build" progress stage


def build_network(spec: NetworkSpec, rng: np.random.Generator | None = None, *,
                  progress: ProgressCallback | None = None) -> tuple[Network, BuildReport]:
    """Generate a random network from ``spec``; ``rng`` defaults to ``default_rng(spec.seed)``.

    Same seed → bit-identical network. Raises NotRigidError if nothing spans the box.
    ``progress`` (:mod:`semiflex.progress`) gets stage ``"build"``: done = steps finished of
    :data:`BUILD_STEPS`, info ``step`` (the one running now) and the counts known so far.
    """
    rng = np.random.default_rng(spec.seed) if rng is None else rng
    counts = spec.counts()
    size = spec.size_estimate(counts)
    if size["filaments"] > MAX_FILAMENTS or size["nodes"] > MAX_NODES:
        raise InputError(
            f"this network would have {size['filaments']:.3g} filaments and about {size['nodes']:.3g} nodes "
            f"({2 * size['nodes']:.3g} DOF); semiflex builds at most {MAX_FILAMENTS:.3g} filaments and "
            f"{MAX_NODES:.3g} nodes (a linear response needs ≈ 2.3 kB per DOF: 1e6 DOF took 2.3 GiB). "
            f"Reduce the box, the density, interior_nodes or refine max_segment less")
    report_progress(progress, "build", 0, BUILD_STEPS, step="placing filaments",
                    n_filaments=int(size["filaments"]))
    if spec.box.dim == 3:
        from semiflex.generate.rods3d import build_rod_network

        net, rep = build_rod_network(spec.box, spec.species, counts, spec.rods.capture, rng=rng,
                                     crosslinks=spec.crosslinks, S=spec.rods.S, director=spec.rods.director,
                                     max_segment=spec.max_segment, interior_nodes=int(spec.interior_nodes),
                                     max_segment_lb=spec.max_segment_lb, max_elements_lb=spec.max_elements_lb,
                                     min_elements_lb=spec.min_elements_lb, meta={"seed": int(spec.seed), "counts_placed": counts})
        report_progress(progress, "build", BUILD_STEPS, BUILD_STEPS, step="done", n_dof=int(net.n_dof))
        return net, rep
    fs = place_random(spec.box, spec.species, counts, rng)
    report_progress(progress, "build", 1, BUILD_STEPS, step="finding crossings", n_filaments=fs.n_filaments)
    crossings = find_crossings(fs)
    # λ's exponent z (4.1) of the matrix's density, so that a report's L/λ uses the same λ
    meta = {"seed": int(spec.seed), "counts_placed": counts, "lambda_z": float(spec.densities[0].z)}
    return _pipeline(fs, spec.species, crossings, spec.crosslinks, spec.max_segment,
                     int(spec.interior_nodes), meta, spec.max_segment_lb, spec.max_elements_lb,
                     progress=progress, min_elements_lb=spec.min_elements_lb)


def build_from_spec(spec, *, progress: ProgressCallback | None = None) -> tuple[Network, dict]:
    """(network, build report as a dict) of any configuration's spec: a random network
    (:class:`NetworkSpec`, planar or 3D rods) or a diluted lattice
    (:class:`~semiflex.generate.lattice.LatticeSpec`)."""
    from semiflex.generate.lattice import LatticeSpec

    if isinstance(spec, LatticeSpec):
        return spec.build(progress)
    if not isinstance(spec, NetworkSpec):
        raise InputError(f"not a network specification: {type(spec).__name__}")
    net, rep = build_network(spec, progress=progress)
    return net, rep.to_dict()


def network_from_filaments(fs: FilamentSet, species, *, crosslinks: CrosslinkSpec = CrosslinkSpec(),
                           explicit: Crossings | None = None, max_segment: float | None = None,
                           interior_nodes: int = DEFAULT_INTERIOR_NODES,
                           max_segment_lb: float = DEFAULT_MAX_SEGMENT_LB,
                           max_elements_lb: int = DEFAULT_MAX_ELEMENTS_LB,
                           min_elements_lb: int = DEFAULT_MIN_ELEMENTS_LB) -> tuple[Network, BuildReport]:
    """Build a network from given filaments; crosslinks from the crossing search, or the
    explicit list ``explicit`` (filament a at arc s_a joined to b at s_b, image shift).
    The discretisation settings are those of :class:`NetworkSpec` (same defaults)."""
    if fs.species.size and (fs.species.min() < 0 or fs.species.max() >= len(species)):
        raise InputError("a filament names a species index that does not exist")
    if crosslinks.mode == "spring" and max_segment is None:
        raise InputError("spring network needs max_segment (uniform segments, Sec. 6.2.1)")
    crossings = find_crossings(fs) if explicit is None else explicit
    return _pipeline(fs, tuple(species), crossings, crosslinks, max_segment, int(interior_nodes),
                     {"source": "user"}, max_segment_lb, max_elements_lb, min_elements_lb=min_elements_lb)
