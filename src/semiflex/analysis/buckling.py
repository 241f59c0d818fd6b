"""Buckling measure B (5.10) per grid box and its spatial correlation (Figs. 5.8–5.9).

Sec. 5.3 defines, between two shear steps,

    B = (ΔE_c / ΔE_tot) / (ΔE_c,affine / ΔE_tot,affine)                       (5.10)

"where E_c is the compressive energy, E_tot is the total energy including both compressive
and bending", the affine quantities being those of a purely affine deformation of the
same network and Δ the change between the two steps. The text is terse; what is
implemented (and selectable):

* ``axial="compressive"`` (default): E_c = stretching energy of the segments that are
  *shorter* than their rest length in that state (|F·d0 + Δu| < ℓ0), i.e. the energy
  stored in compression, a state function; ΔE_c = E_c(b) − E_c(a).
  ``axial="all"``: E_c = all stretching (tension and compression) energy.
* ``total="compressive+bend"`` (default): E_tot = E_c + E_bend, the literal reading
  ("total energy including both compressive and bending"); ``total="all"``: every term
  (all stretching, bending, crosslink springs).

For straight filaments an affine deformation bends nothing, so with the defaults
ΔE_c,aff/ΔE_tot,aff = 1 and B = ΔE_c/(ΔE_c + ΔE_bend): compression energy converted into
bending (buckling) lowers B below 1, as the text says. The affine ratio is still computed
(it differs from 1 for curved user filaments or ``total="all"``). Per box, segments are
assigned by their reference midpoint, bends by their middle node, crosslink springs by
their first node (grid convention of :mod:`semiflex.analysis.maps`).

"Spatial correlation of B" (Figs. 5.8–5.9): the text writes 𝐁 = ⟨(1 − B − ⟨1 − B⟩)²⟩ and
plots it "as a function of positions (x, y)"; implemented as the periodic normalised
autocorrelation of b = 1 − B over box lags, C(Δ) = ⟨δb(x) δb(x + Δ)⟩/⟨δb²⟩ (a 2D lag map,
whose anisotropy along −π/4 is what Fig. 5.8 shows) and its radial average vs |Δ|.

Two inputs: two finite states (u_a, F_a), (u_b, F_b) (:func:`buckling_map`), or linear
response (:func:`buckling_map_linear`): E(γ) − E(0) = γ² e with e the harmonic energy per
unit strain² and compression decided by the sign of δℓ = n̂·δd at γ > 0; the small-strain
baseline, before any buckling.

Euler buckling thresholds reuse :func:`semiflex.theory.critical_buckling_strain`
(γ_c = 2π²(ℓ_b/ℓ)², Sec. 5.3) per crosslink-to-crosslink span (:func:`span_critical_strains`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex import theory
from semiflex.analysis.maps import box_index, correlation_function, grid_shape, grid_sum
from semiflex.analysis.nonaffinity import check_field, shear_rate, strain_of
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError

AXIAL = ("compressive", "all")
TOTAL = ("compressive+bend", "all")


@dataclass(frozen=True)
class BucklingMap:
    """B (5.10) per grid box and overall.

    B : (ny, nx) buckling measure, (nz, ny, nx) in 3D (NaN where ΔE_tot or the affine ratio
        vanishes); every map below has its shape.
    ratio, ratio_affine : ΔE_c/ΔE_tot of the network and of the affine deformation.
    dE_c, dE_tot, dE_c_affine, dE_tot_affine : energy changes per box, pN·μm
        (per unit strain² for ``linear``).
    B_total : B of the whole network. b_corr_distance (k,) μm, b_corr (k,): radial average of
    the normalised autocorrelation of 1 − B; b_corr_map the lag map (zero lag at index 0).
    strains : (γ_a, γ_b) of the two states (``(0, 1)`` per unit strain for linear).
    """

    B: np.ndarray
    ratio: np.ndarray
    ratio_affine: np.ndarray
    dE_c: np.ndarray
    dE_tot: np.ndarray
    dE_c_affine: np.ndarray
    dE_tot_affine: np.ndarray
    B_total: float
    b_corr_distance: np.ndarray
    b_corr: np.ndarray
    b_corr_map: np.ndarray
    box: object
    axial: str
    total: str
    strains: tuple
    linear: bool

    @property
    def extent(self):
        return (0.0, self.box.Lx, 0.0, self.box.Ly)


def _positions(net, model):
    """Reference positions used to bin every element of every term."""
    out = {}
    for t in model.terms:
        if t.name == "stretch":
            out[t.name] = net.positions[t.nodes[:, 0]] + 0.5 * t.d0[:, 0, :]
        elif t.name == "bend":
            out[t.name] = net.positions[t.nodes[:, 1]]
        else:
            out[t.name] = net.positions[t.nodes[:, 0]]
    return out


def _stretch_term(model):
    for t in model.terms:
        if t.name == "stretch":
            return t
    raise InputError("the model has no stretching term")


def _box_energies(net, model, per, compressed, axial, total, n_grid):
    """(E_c map, E_tot map) of per-element energies ``per`` and the compressed-segment mask."""
    pos = _positions(net, model)
    es = per["stretch"]
    ec = es * compressed if axial == "compressive" else es
    Ec = grid_sum(net.box, pos["stretch"], ec, n_grid)
    if total == "compressive+bend":
        Et = Ec.copy()
        if "bend" in per:
            Et += grid_sum(net.box, pos["bend"], per["bend"], n_grid)
    else:
        Et = np.zeros_like(Ec)
        for name, e in per.items():
            Et += grid_sum(net.box, pos[name], e, n_grid)
    return Ec, Et


def _lengths(term, u, F):
    d = np.einsum("ab,eb->ea", F, term.d0[:, 0, :])
    d = d + np.einsum("em,emk->ek", term.weights[:, 0, :], u[term.nodes])
    return np.linalg.norm(d, axis=1)


def _check_modes(axial, total):
    if axial not in AXIAL:
        raise InputError(f"axial must be one of {AXIAL}, got {axial!r}")
    if total not in TOTAL:
        raise InputError(f"total must be one of {TOTAL}, got {total!r}")


def _zero_small(*maps, rtol=1e-10):
    """Set entries below rtol × the largest |entry| of the same map to exactly 0, so that
    roundoff (e.g. ~1e-32 pN·μm of bending under an affine map) does not make ratios."""
    out = []
    for m in maps:
        s = np.abs(m).max() if m.size else 0.0
        out.append(np.where(np.abs(m) <= rtol * s, 0.0, m))
    return out


def _finish(net, dEc, dEt, dEca, dEta, axial, total, strains, linear) -> BucklingMap:
    dEc, dEt, dEca, dEta = _zero_small(dEc, dEt, dEca, dEta)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(dEt != 0, dEc / dEt, np.nan)
        ratio_a = np.where(dEta != 0, dEca / dEta, np.nan)
        B = np.where(np.isfinite(ratio) & np.isfinite(ratio_a) & (ratio_a != 0), ratio / ratio_a, np.nan)
    tot = (dEc.sum() / dEt.sum()) / (dEca.sum() / dEta.sum()) if dEt.sum() and dEta.sum() and dEca.sum() else np.nan
    b = 1.0 - B
    ok = np.isfinite(b)
    if ok.sum() >= 2 and np.nanstd(b) > 0:
        d, f, C = correlation_function(b, b, net.box)
    else:
        d, f, C = np.zeros(0), np.zeros(0), np.full(B.shape, np.nan)
    return BucklingMap(B, ratio, ratio_a, dEc, dEt, dEca, dEta, float(tot), d, f, C, net.box, axial, total,
                       tuple(float(s) for s in strains), bool(linear))


def buckling_map(net, u_a, F_a, u_b, F_b, *, n_grid=18, model: EnergyModel | None = None,
                 axial: str = "compressive", total: str = "compressive+bend") -> BucklingMap:
    """B (5.10) per box between two equilibrium states a → b (u (n_nodes, D) μm, F (D, D)),
    e.g. consecutive steps of :func:`~semiflex.protocols.shear.strain_sweep`
    (``u = model.displacements(sweep.states[i])``). Affine reference: u = 0 at F_a, F_b."""
    _check_modes(axial, total)
    u_a = check_field(net, u_a, "u_a", planar=False)
    u_b = check_field(net, u_b, "u_b", planar=False)
    F_a = np.asarray(F_a, float)
    F_b = np.asarray(F_b, float)
    model = EnergyModel(net) if model is None else model
    st = _stretch_term(model)
    L0 = st.rest_length
    zero = np.zeros_like(u_a)

    def maps(u, F):
        x = model.flatten(u - u[model.pinned])
        per = model.term_energies(x, F)
        comp = (_lengths(st, u, F) < L0).astype(float)
        return _box_energies(net, model, per, comp, axial, total, n_grid)

    Ec_a, Et_a = maps(u_a, F_a)
    Ec_b, Et_b = maps(u_b, F_b)
    Eca_a, Eta_a = maps(zero, F_a)
    Eca_b, Eta_b = maps(zero, F_b)
    return _finish(net, Ec_b - Ec_a, Et_b - Et_a, Eca_b - Eca_a, Eta_b - Eta_a, axial, total,
                   (strain_of(F_a), strain_of(F_b)), False)


def buckling_map_linear(net, du, *, dF=None, n_grid=18, model: EnergyModel | None = None,
                        axial: str = "compressive", total: str = "compressive+bend") -> BucklingMap:
    """B (5.10) at linear order from the per-unit-strain field du = δu/δγ (n_nodes, D) μm
    about the reference state, for strain direction dF (default simple shear), γ > 0."""
    _check_modes(axial, total)
    du = check_field(net, du, "du", planar=False)
    D = net.box.dim
    dF = shear_rate(D) if dF is None else np.asarray(dF, float)
    if dF.shape != (D, D):
        raise InputError(f"dF must be a {D}×{D} strain direction, got shape {dF.shape}")
    model = EnergyModel(net) if model is None else model
    st = _stretch_term(model)
    x0 = model.zeros()
    zero = np.zeros_like(du)

    def maps(v):
        dx = model.flatten(v - v[model.pinned])
        per = model.quadratic_energies(x0, np.eye(D), dx, dF)
        d0 = st.d0[:, 0, :]
        dd = d0 @ dF.T + np.einsum("em,emk->ek", st.weights[:, 0, :], v[st.nodes])
        dl = np.einsum("ek,ek->e", d0, dd) / np.linalg.norm(d0, axis=1)
        return _box_energies(net, model, per, (dl < 0).astype(float), axial, total, n_grid)

    Ec, Et = maps(du)
    Eca, Eta = maps(zero)
    return _finish(net, Ec, Et, Eca, Eta, axial, total, (0.0, 1.0), True)


# ----------------------------------------------------------------------------- Euler thresholds
@dataclass(frozen=True)
class SpanThresholds:
    """Crosslink-to-crosslink spans and their affine Euler buckling strains (Sec. 5.3).

    filament : (n,) chain index; length : (n,) span length ℓ, μm; midpoint : (n, D) reference
    position of the span's midpoint (μm, unwrapped); gamma_c : (n,) 2π²(ℓ_b/ℓ)².
    """

    filament: np.ndarray
    length: np.ndarray
    midpoint: np.ndarray
    gamma_c: np.ndarray

    def fraction_below(self, gamma: float) -> float:
        """Fraction of spans whose γ_c < γ (would Euler-buckle under affine shear γ)."""
        return float(np.mean(self.gamma_c < gamma)) if self.gamma_c.size else float("nan")


def span_critical_strains(net) -> SpanThresholds:
    """γ_c = :func:`semiflex.theory.critical_buckling_strain` (ℓ_b of the species, ℓ) of every
    crosslink-to-crosslink span of every chain."""
    f, s = net.crosslink_arcs_by_filament()
    same = f[1:] == f[:-1]
    ds = s[1:] - s[:-1]
    k = np.flatnonzero(same & (ds > 0))
    fil = f[k]
    ell = ds[k]
    lb = np.array([sp.l_b for sp in net.species])[net.filament_species[fil]]
    src = net.filament_source[fil]
    mid = net.source.point_at(src, s[k] + 0.5 * ell)
    gc = np.asarray(theory.critical_buckling_strain(lb, ell), float) if ell.size else np.zeros(0)
    return SpanThresholds(fil, ell, mid, np.atleast_1d(gc))


def min_critical_strain_map(net, n_grid=18) -> np.ndarray:
    """Smallest γ_c of the spans whose midpoint lies in each box (inf if none): a map of
    :func:`~semiflex.analysis.maps.grid_shape` ((ny, nx); 3D (nz, ny, nx))."""
    t = span_critical_strains(net)
    shape = grid_shape(n_grid, net.box.dim)
    out = np.full(int(np.prod(shape)), np.inf)
    if t.gamma_c.size:
        np.minimum.at(out, np.ravel_multi_index(box_index(net.box, t.midpoint, n_grid), shape), t.gamma_c)
    return out.reshape(shape)
