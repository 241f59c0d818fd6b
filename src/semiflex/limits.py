"""The stated range of every physical input, with the reason for each bound — in one table.

Every constructor that takes a physical number (:class:`~semiflex.species.Species` and its
length distributions, :class:`~semiflex.generate.NetworkSpec` with its box,
:class:`~semiflex.generate.Density`, :class:`~semiflex.generate.CrosslinkSpec`, the strain of
:func:`~semiflex.protocols.shear.check_strain`, the creep force) checks it with
:func:`check`, which raises :class:`~semiflex.errors.InputError` naming the field, the value,
the range and the reason. Two ranges are ratios that only a network knows: ℓ_b/⟨L⟩ (checked
on the species) and ℓ_b/ℓ_c (checked by :func:`check_lb_over_lc` when the crossings are
known, when a stored network is loaded and before a modulus is measured).

The bounds are of three kinds: float64 headroom (a value whose products overflow or
underflow, e.g. W = 1e-200 gave a box area of 0), the range where the solvers' residual
criterion means something (measured, see ``lb_over_lc``), and a physical scale a few decades
beyond every filament of the cytoskeleton (outside, the number is a unit error, not a
different physics). ``docs/formats.md`` ("Physical ranges") prints this table;
:func:`markdown_table` writes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from semiflex.errors import InputError


@dataclass(frozen=True)
class Limit:
    """Closed range [lo, hi] (``lo_open``: (lo, hi]) of one input, its unit and the reason."""

    what: str
    lo: float
    hi: float
    unit: str
    why: str  # one clause, for error messages
    reason: str  # the full reason, for the documentation
    lo_open: bool = False

    def contains(self, v: float) -> bool:
        return (v > self.lo if self.lo_open else v >= self.lo) and v <= self.hi

    def interval(self) -> str:
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"


_EPS_REASON = ("bending and stretching stiffness of the shortest segment differ by (ℓ_b/ℓ)²; "
               "see ``lb_over_lc``")

LIMITS: dict[str, Limit] = {
    "box_side": Limit(
        "box side Lx, Ly (or W)", 1e-3, 1e5, "μm",
        "float64 headroom of the area and crossing estimates",
        "float64 headroom: the area Lx·Ly and the crossing estimate (ΣL)²/(πA) must be representable "
        "(W = 1e-200 gave A = 0); at 1e5 μm a position still has ε·W = 2e-11 μm absolute precision, "
        "1e8 below the default pin spacing 0.003 μm. Boxes with more than 1e7 filaments are refused "
        "separately (generate.MAX_FILAMENTS)."),
    "length": Limit(
        "filament length (L, L_short, L_long, mean_length, cutoff)", 1e-3, 1e4, "μm",
        "beyond every cytoskeletal filament by decades",
        "physical scale: 1 nm (a monomer) to 1 cm, beyond every cytoskeletal filament (F-actin "
        "0.1–20 μm, microtubules ≤ 100 μm); keeps the theory's ρL² and the crossing search finite"),
    "mu": Limit(
        "stretching modulus μ", 1e-6, 1e9, "pN",
        "creep force tolerance vs round-off above, thermal scale below",
        "filaments have μ ≈ 1e2–1e6 pN (the dissertation uses μ = 1 in reduced units). Upper: "
        "Bell-law kinetics and creep equilibrate to an absolute force tolerance tol·k_BT/δ "
        "(4e-6 pN at the defaults); the round-off ε·μ of an element force exceeds it above "
        "μ ≈ 2e10 pN (μ = 1.3e304 overflowed the Hessian). Lower: at μ = 1e-6 pN, k_BT/μ = 4 mm — "
        "thermal energy alone would strain any filament far beyond the athermal model"),
    "l_b": Limit(
        "bending length ℓ_b = sqrt(κ/μ) (from kappa, l_b or Lp)", 1e-7, 1e4, "μm",
        "float64 headroom of κ = μ ℓ_b²",
        "float64 headroom for κ = μ ℓ_b² (ℓ_b = 1e200 overflowed); the ratios lb_over_L and "
        "lb_over_lc below are the binding ones; exactly 0 is a central-force species ([lattice] only)"),
    "lb_over_L": Limit(
        "ℓ_b/⟨L⟩ of a species", 1e-8, 30.0, "",
        "needed for ℓ_b/ℓ_c in [1e-4, 100] in a network that spans the box",
        "a network that spans the box has ⟨L⟩/ℓ_c ≳ 3 (the ρ → 0 limit of A.16) and ⟨L⟩/ℓ_c ≤ 1e4 "
        "(L_over_lc), so ℓ_b/ℓ_c in its range needs ℓ_b/⟨L⟩ in about [1e-8, 33]; checked on the "
        "species alone, before any network is built (ℓ_b = 1e12 μm used to give \"G\": 0 with "
        "exit 0: E_uu was not positive definite in float64)"),
    "lb_over_lc": Limit(
        "ℓ_b/ℓ_c (each species against the mean crosslink spacing of the network)", 1e-4, 100.0, "",
        "where the residual criterion and linear response are meaningful",
        "measured on a W = 6 μm, L = 2 μm, L/ℓ_c = 8 network (ℓ_c = 0.28 μm), with the default mesh "
        "(elements ≤ ℓ_b, ≤ 12 per span) and with one interior node per span. Lower: bending forces "
        "are ~(ℓ_b/ℓ_c)² of the tension μγ that the residual criterion divides by, and "
        "G/G_Born ≈ 15 (ℓ_b/ℓ_c)²; at ℓ_b/ℓ_c = 3.6e-6 Newton stalled (residual 2–4e-5) and "
        "G/G_Born = 2e-10 is at the floppy threshold (measure.FLOPPY_REL = 1e-10); from 3.6e-5 up "
        "Newton and linear response agree to the O(γ) non-linearity. Upper: G stops depending on "
        "ℓ_b (G/G_Born = 0.65, 0.700, 0.701 at 3.6, 36, 357) while the condition number grows as "
        "(ℓ_b/ℓ)²: Newton's residual stalls above 1e-6 from ℓ_b/ℓ_c ≈ 36 (interior node) or 357 "
        "(default mesh) — an honest ConvergenceError — and the linear response drifts "
        "(2e-3 at 3600 and 1.2 % at 36000 with the interior node, 6e-4 at 36000 with the default mesh)"),
    "number_density": Limit(
        "number_density", 0.0, 1e8, "1/μm²",
        "a positive number of filaments per μm²",
        "positive; 1e8 per μm² is one filament per 100 nm² — the filament-count limit refuses "
        "the network before this matters", lo_open=True),
    "length_density": Limit(
        "length_density ρ⟨L⟩", 0.0, 1e6, "μm/μm²",
        "positive; at most a filament length of 1 m per μm²",
        "positive; 1e6 μm of filament per μm² (ℓ_c ≈ 1e-6 μm) is far beyond the node limit, "
        "which refuses the network before allocating", lo_open=True),
    "L_over_lc": Limit(
        "L_over_lc", 0.0, 1e4, "",
        "positive; theory.rho_for_L_over_lc refuses targets below the ρ → 0 limit; 1e4 exceeds the node limit",
        "positive; the exact lower limit is that of ρ → 0, 3 for monodisperse lengths (A.16) and "
        "3⟨L⟩⟨L²⟩/⟨L³⟩ ≤ 3 for polydisperse ones, which theory.rho_for_L_over_lc refuses with the "
        "value; 1e4 crosslinks per filament exceed the node limit for any network of more than 2500 "
        "filaments", lo_open=True),
    "L_over_lambda": Limit(
        "L_over_lambda", 0.0, 1e4, "",
        "positive, at most far into the affine regime",
        "positive; 1e4 is far into the affine regime (G/G_affine = 1 beyond L/λ ≈ 30, Fig. 3.4)",
        lo_open=True),
    "z": Limit(
        "exponent z of λ = ℓ_c (ℓ_c/ℓ_b)^z", 0.0, 1.0, "",
        "λ between ℓ_c and the bending limit",
        "z = 1/3 (Head, Levine, MacKintosh) or 1/5; outside [0, 1] λ is not between ℓ_c and "
        "the bending-dominated limit"),
    "k": Limit(
        "crosslink spring stiffness k", 1e-6, 1e12, "pN/μm",
        "the range of μ, per μm",
        "Chapter 6 uses 1e5 pN/μm against μ/ℓ ≈ 3e4 pN/μm; the bounds are those of μ (per μm): "
        "a softer spring carries less than the creep force tolerance 4e-6 pN at 4 μm of stretch, "
        "a stiffer one loses its force to round-off like μ > 1e9 pN"),
    "min_spacing": Limit(
        "crosslinks.min_spacing", 0.0, 1.0, "μm",
        "above 1 μm most crosslinks would be dropped",
        "0 keeps every crossing (spans of 1e-5 μm appear and the residual floors at ~1e-8 of the "
        "tension, see CrosslinkSpec); above 1 μm (half the dissertation's L_0 = 2 μm) the rule "
        "removes most crosslinks of any filament"),
    "capture": Limit(
        "rods.capture r_c", 1e-3, 1e3, "μm",
        "between the default pin spacing and a box of rods",
        "3D rods are crosslinked where their axes pass within r_c. Below 1e-3 μm (the default pin "
        "spacing is 3e-3 μm) a network needs ~1/r_c² more rods for the same connectivity; above "
        "1e3 μm every rod of any box touches every other (the rod length limit is 1e4 μm, and the "
        "pins kink the rods by ≈ r_c/ℓ_c, docs/results_3d.md)",
        lo_open=False),
    "max_segment": Limit(
        "discretization.max_segment", 1e-3, 1e4, "μm",
        "shorter segments make E_uu ill-conditioned",
        "below the default pin spacing 0.003 μm the bending stiffness κ/ℓ³ of the segments "
        "makes E_uu ill-conditioned (" + _EPS_REASON + "); the node limit (generate.MAX_NODES) "
        "refuses fine meshes of big networks separately"),
    "interior_nodes": Limit(
        "discretization.interior_nodes", 0, 100, "",
        "nodes per span between crosslinks",
        "nodes per span between crosslinks; 100 resolves a buckled span far beyond the "
        "first modes (node limit applies as well)"),
    "strain": Limit(
        "shear strain γ", -2.0, 2.0, "",
        "Lees–Edwards shear of at most 2",
        "Lees–Edwards shear up to 2 (63°); the models are for small to moderate strain "
        "(straight filaments, Sec. 2.1)"),
    "viscosity": Limit(
        "rheology.drag eta (solvent viscosity)", 1e-6, 1e6, "pN·s/μm² (= Pa·s)",
        "from below any gas to a million times water",
        "water is 1e-3 Pa·s, glycerol 1.4, the cytoplasm's effective viscosity ≲ 10; outside "
        "[1e-6, 1e6] the number is a unit error (1 Pa·s = 1 pN·s/μm²). Only ω·η sets the response "
        "of a network in a solvent, so any other viscosity is a change of frequency. At η = 1e250 "
        "the friction matrix overflowed inside LAPACK, which printed into the --json output"),
    "friction": Limit(
        "rheology.drag zeta_perp, zeta_par (friction per length)", 1e-7, 1e7, "pN·s/μm²",
        "the slender-body friction of the viscosity range",
        "ζ⊥ = 4πη/(ln(L/b) + 0.84) is 1–4 η for any slender filament, so the range is that of "
        "the viscosity with a decade's margin"),
    "force": Limit(
        "creep force on the top boundary", -1e9, 1e9, "pN",
        "beyond the largest μ every network yields at once",
        "beyond the largest μ (1e9 pN) every network yields at once: the strain is F/(G·L_x)"),
}


def _as_float(value, field: str) -> float:
    if isinstance(value, bool) or isinstance(value, str):
        raise InputError(f"{field} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{field} must be a number, got {value!r}") from None


def check(key: str, value, field: str | None = None) -> float:
    """``value`` as a float if it is finite and inside ``LIMITS[key]``; otherwise InputError
    naming ``field`` (default: the table's name), the value, the range and why."""
    lim = LIMITS[key]
    field = field or lim.what
    v = _as_float(value, field)
    if not math.isfinite(v) or not lim.contains(v):
        unit = f" {lim.unit}" if lim.unit else ""
        raise InputError(f"{field} = {v:.6g} is outside its stated range {lim.interval()}{unit} "
                         f"({lim.why}; see docs/formats.md, 'Physical ranges')")
    return v


def check_lb_over_lc(species, l_c: float, where: str = "network") -> None:
    """Every species' ℓ_b/ℓ_c inside ``LIMITS['lb_over_lc']``, ℓ_c (μm) the mean crosslink
    spacing (a non-finite or non-positive ℓ_c is refused too: no ratio can be formed)."""
    try:
        lc = float(l_c)
    except (TypeError, ValueError):
        raise InputError(f"{where}: mean crosslink spacing l_c must be a number, got {l_c!r}") from None
    if not (math.isfinite(lc) and lc > 0):
        raise InputError(f"{where}: mean crosslink spacing l_c must be a positive length in μm, got {l_c!r}")
    for s in species:
        if getattr(s, "central", False):  # κ = 0: no bending, no ratio to bound
            continue
        r = s.l_b / lc
        if not LIMITS["lb_over_lc"].contains(r):
            lim = LIMITS["lb_over_lc"]
            raise InputError(
                f"{where}: species {s.name!r} has l_b/l_c = {s.l_b:.3g}/{lc:.3g} = {r:.3g}, outside the "
                f"stated range {lim.interval()} where the solvers' residual criterion and linear response "
                f"are meaningful (see docs/formats.md, 'Physical ranges')")


def markdown_table() -> str:
    """The table of :data:`LIMITS` as Markdown (what docs/formats.md prints)."""
    rows = ["| key | input | range | unit | reason |", "|---|---|---|---|---|"]
    for k, lim in LIMITS.items():
        rows.append(f"| `{k}` | {lim.what} | {lim.interval()} | {lim.unit} | {lim.reason} |")
    return "\n".join(rows)
