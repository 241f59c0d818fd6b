"""Mesh convergence of the shear modulus of one network (``semiflex converge``).

The network of a :class:`~semiflex.generate.NetworkSpec` is placed and its crossings are found
once; then only the discretisation changes (paired comparison: same filaments, same
crosslinks, same pruning). 3D rods are rebuilt from the same seed at every level (the random
draws place the rods and nothing else, so the rods and their contacts are the same; checked).
Moduli pN/μm in 2D, pN/μm² in 3D. Each refinement doubles the elements of every crosslink span:

    interior_nodes k → 2k + 1,   max_segment h → h/2,   max_segment_lb c → c/2,
    max_elements_lb N → 2N,      min_elements_lb m → 2m
    (spring networks: max_segment h → h/2 only). Spans shorter than 8 × the pins' min_spacing
    are doubled less or not at all: the minimum per span never makes an element shorter than
    that spacing (semiflex.generate.discretize.MIN_ELEMENT_LB).

G is the exact linear response (:func:`~semiflex.protocols.measure.measure_shear`, method
"linear") at every level, until |G_i − G_{i−1}| / G_i < ``tol``. The error of G falls as
h^p: p = 2 for pinned networks ((elements per span)⁻², docs/results_mesh.md), p = 1 for
spring networks (crosslinks interpolated inside segments: examples/creep.toml halves its
change per level, measured); with three or more levels p is the observed
log2(ΔG_{i−1}/ΔG_i) instead (clipped to [0.5, 4]). The extrapolated
G_∞ = G_i + (G_i − G_{i−1})/(2^p − 1) (Richardson) estimates the error of every level.
A level that cannot be solved (:class:`~semiflex.errors.ConvergenceError`: meshes much finer
than the default put 0.1 nm elements on 3 nm spans, and E_uu becomes ill-conditioned) ends
the refinement, unconverged, with the coarser levels kept and the reason stated.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from semiflex.generate import (MAX_ELEMENTS_LB, NetworkSpec, bending_length_segment, build_network,
                               find_crossings, network_from_filaments)
from semiflex.generate.filaments import place_random
from semiflex.errors import ConvergenceError, InputError
from semiflex.progress import ProgressCallback, report
from semiflex.protocols.measure import measure_shear

DISCRETIZATION_FIELDS = ("interior_nodes", "max_segment", "max_segment_lb", "max_elements_lb", "min_elements_lb")
DEFAULT_TOL = 0.01
DEFAULT_MAX_LEVELS = 5
DEFAULT_MAX_DOF = 2_000_000  # a linear response needs ≈ 2.3 kB per DOF (generate.MAX_NODES): ~4.6 GB
NOMINAL_ORDER = {"pin": 2.0, "spring": 1.0}


@dataclass(frozen=True)
class MeshLevel:
    """One mesh of the sequence. Lengths μm, G pN/μm, times s.

    rel_change = |G − G_prev| / |G| (NaN at level 0); error_vs_extrapolated = G/G_∞ − 1
    (NaN when fewer than two levels); element_lb = max_segment_lb × ℓ_b in μm (None: off)."""

    level: int
    interior_nodes: int
    max_segment: float | None
    max_segment_lb: float
    max_elements_lb: int
    min_elements_lb: int
    element_lb: float | None
    n_dof: int
    G: float
    rel_change: float
    error_vs_extrapolated: float
    wall_s: float

    def describe(self) -> str:
        parts = []
        if self.element_lb is not None:
            parts.append(f"≤{self.max_segment_lb:g} ℓ_b ({self.min_elements_lb}–{self.max_elements_lb}/span)")
        if self.max_segment is not None:
            parts.append(f"≤{self.max_segment:.4g} μm")
        if self.interior_nodes:
            parts.append(f"≥{self.interior_nodes + 1}/span")
        return ", ".join(parts) or "1 element/span"

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["mesh"] = self.describe()
        return d


@dataclass(frozen=True)
class ConvergeResult:
    """The mesh sequence of one network and its verdict.

    converged : the last relative change is below ``tol``; ``reason`` says why it stopped.
    G : of the finest mesh; G_extrapolated : Richardson G_∞ (NaN with one level) with the
    convergence order ``order`` (observed from the last three levels if ``order_observed``,
    else the nominal one); error_estimate : |G − G_∞| / G_∞ of the finest mesh; error_first :
    of the first mesh (the configured one); configured_converged : error_first ≤ tol (the
    refinement can converge while the configured mesh is off by more: 0.81 % between levels
    0 and 1 with the configured mesh 1.08 % off G_∞, stop 36)."""

    levels: tuple[MeshLevel, ...]
    tol: float
    converged: bool
    reason: str
    G: float
    G_extrapolated: float
    order: float
    order_observed: bool
    error_estimate: float
    error_first: float
    crosslink_mode: str
    L_over_lambda: float
    n_filaments: int
    n_crosslinks: int

    @property
    def configured_converged(self) -> bool:
        return bool(self.error_first <= self.tol)  # NaN (one level): False

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "levels"}
        d["configured_converged"] = self.configured_converged
        d["levels"] = [lv.to_dict() for lv in self.levels]
        return d


def refine(disc: dict, mode: str = "pin") -> dict:
    """The next mesh: every crosslink span gets (about) twice the elements."""
    out = dict(disc)
    if out.get("max_segment") is not None:
        out["max_segment"] = out["max_segment"] / 2.0
    if mode == "pin":
        out["interior_nodes"] = 2 * int(out["interior_nodes"]) + 1
        if out["max_segment_lb"]:
            out["max_segment_lb"] = out["max_segment_lb"] / 2.0
            out["max_elements_lb"] = min(2 * int(out["max_elements_lb"]), MAX_ELEMENTS_LB)
            out["min_elements_lb"] = min(2 * int(out["min_elements_lb"]), MAX_ELEMENTS_LB)
    return out


def converge_mesh(spec: NetworkSpec, *, tol: float = DEFAULT_TOL, max_levels: int = DEFAULT_MAX_LEVELS,
                  max_dof: int = DEFAULT_MAX_DOF, backend: str = "auto",
                  progress: ProgressCallback | None = None) -> ConvergeResult:
    """Refine the mesh of the network of ``spec`` until G changes by less than ``tol``
    (relative), at most ``max_levels`` refinements, no mesh above ``max_dof`` (estimated
    before it is built). ``progress`` (:mod:`semiflex.progress`) gets stage ``"converge"``
    after each level: done = levels finished of at most ``max_levels + 1``, info ``level``
    (the :class:`MeshLevel`), ``n_dof``, ``G`` pN/μm; and each level's ``"response"``.

    Raises NotRigidError if the network has no rigid spanning cluster (G = 0)."""
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (0 < tol < 1):
        raise InputError(f"--tol must be a relative change in (0, 1), got {tol!r}")
    for name, v, lo in (("--max-levels", max_levels, 1), ("--max-dof", max_dof, 100)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise InputError(f"{name} must be an integer ≥ {lo}, got {v!r}")
    mode = spec.crosslinks.mode
    if mode == "spring" and spec.max_segment is None:
        raise InputError("spring crosslinks need discretization.max_segment")
    planar = spec.box.dim == 2
    if planar:
        fs = place_random(spec.box, spec.species, spec.counts(), np.random.default_rng(spec.seed))
        crossings = find_crossings(fs)
    disc = {k: getattr(spec, k) for k in DISCRETIZATION_FIELDS}
    levels: list[MeshLevel] = []
    first = None  # 3D: the rods and contacts of level 0, which every level must repeat
    reason = ""
    summary = None
    for i in range(max_levels + 1):
        s_i = dataclasses.replace(spec, **disc)  # validates the refined settings
        est_dof = 2.0 * s_i.size_estimate()["nodes"]
        if i > 0 and est_dof > max_dof:
            reason = (f"stopped: the next mesh would have about {est_dof:.3g} DOF, above --max-dof "
                      f"{max_dof:.3g}")
            break
        t0 = time.perf_counter()
        if planar:
            net, rep = network_from_filaments(fs, spec.species, crosslinks=spec.crosslinks, explicit=crossings,
                                              **disc)
        else:  # 3D rods: the seed's placement and contacts again (the RNG draws only the placement)
            net, rep = build_network(s_i)
            rods = (net.n_filaments, net.n_crosslinks, net.source.vertices)
            if first is None:
                first = rods
            elif rods[:2] != first[:2] or not np.array_equal(rods[2], first[2]):
                raise InputError(f"mesh level {i} changed the rods or their contacts ({rods[0]} filaments, "
                                 f"{rods[1]} crosslinks, against {first[0]} and {first[1]}): not a paired comparison")
        try:
            summary = measure_shear(net, rep.to_dict(), method="linear", backend=backend, progress=progress)
        except ConvergenceError as exc:
            if not levels:
                raise
            # a mesh too fine to solve (elements of 0.1 nm on the shortest spans make E_uu
            # ill-conditioned): the coarser levels stand, the refinement ends here, unconverged
            reason = f"stopped: mesh level {i} could not be solved ({exc})"
            break
        wall = time.perf_counter() - t0
        G = float(summary.G)
        prev = levels[-1].G if levels else math.nan
        rel = abs(G - prev) / abs(G) if levels and G != 0 else math.nan
        h_lb = (bending_length_segment(spec.species, disc["max_segment_lb"], np.unique(net.filament_species))
                if mode == "pin" else None)
        lv = MeshLevel(level=i, interior_nodes=int(disc["interior_nodes"]), max_segment=disc["max_segment"],
                       max_segment_lb=float(disc["max_segment_lb"]), max_elements_lb=int(disc["max_elements_lb"]),
                       min_elements_lb=int(disc["min_elements_lb"]), element_lb=h_lb, n_dof=int(summary.n_dof), G=G, rel_change=rel,
                       error_vs_extrapolated=math.nan, wall_s=wall)
        levels.append(lv)
        report(progress, "converge", i + 1, max_levels + 1, level=lv, n_dof=lv.n_dof, G=lv.G)
        if G == 0:
            reason = "G = 0 (floppy spanning cluster): nothing to converge"
            break
        if levels and rel < tol:
            reason = f"converged: |ΔG|/G = {rel:.3g} < tol = {tol:g}"
            break
        if i == max_levels:
            reason = f"stopped after --max-levels {max_levels} refinements: |ΔG|/G = {rel:.3g} ≥ tol = {tol:g}"
            break
        nxt = refine(disc, mode)
        if mode == "spring" and nxt["max_segment"] < 1e-3:
            reason = "stopped: max_segment would fall below its stated range (1e-3 μm, semiflex.limits)"
            break
        if mode == "pin" and nxt["interior_nodes"] > 100:
            reason = "stopped: interior_nodes would exceed its stated range (100, semiflex.limits)"
            break
        disc = nxt
    p, observed = NOMINAL_ORDER[mode], False
    if len(levels) >= 3 and levels[-1].G != 0:
        d1, d0 = levels[-1].G - levels[-2].G, levels[-2].G - levels[-3].G
        if d1 != 0 and d0 / d1 > 0:
            p, observed = float(np.clip(np.log2(d0 / d1), 0.5, 4.0)), True
    if len(levels) >= 2 and levels[-1].G != 0:
        g1, g0 = levels[-1].G, levels[-2].G
        G_ext = g1 + (g1 - g0) / (2.0 ** p - 1.0)
        levels = [dataclasses.replace(lv, error_vs_extrapolated=lv.G / G_ext - 1.0) for lv in levels]
        err, err_first = abs(g1 - G_ext) / abs(G_ext), abs(levels[0].G / G_ext - 1.0)
    else:
        G_ext = err = err_first = math.nan
    last = levels[-1]
    return ConvergeResult(
        levels=tuple(levels), tol=float(tol), converged=bool(len(levels) >= 2 and last.rel_change < tol),
        reason=reason, G=last.G, G_extrapolated=G_ext, order=p, order_observed=observed,
        error_estimate=err, error_first=err_first,
        crosslink_mode=mode,
        L_over_lambda=math.nan if summary.L_over_lambda is None else float(summary.L_over_lambda),
        n_filaments=int(summary.n_filaments),
        n_crosslinks=int(summary.n_crosslinks))
