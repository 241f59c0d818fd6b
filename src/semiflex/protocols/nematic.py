"""Nematic (anisotropic) networks: elastic constants, G(φ), nonlinear ΔG_γ and the
two-class floppy-mode model (dissertation Chapter 5 and Appendix B).

Conventions
-----------
* **Director frame.** Index 1 is along the director n̂, index 2 perpendicular to it. Lab
  tensors from :func:`semiflex.solve.response.linear_response` (C_ijkl = ∂²(E/A)/∂F_ij∂F_kl,
  lab axes) are rotated with :func:`director_frame`.
* **Shear angle φ** is the package's one convention, defined in :mod:`semiflex.box`: the
  angle *from the shear (displacement) direction to the director* (Fig. 5.1, Fig. B.1), so
  the lab shear direction is ``box.shear_angle(φ, director) = director − φ``; every call
  here passes the sample's (or nominal) director to ``rotated_shear``/``strain_sweep``/
  ``shear_modulus``. Positive shear γ at φ = +π/4 *stretches* filaments along n̂ and at
  φ = −π/4 *compresses* them (Sec. 5.3: "shearing along φ = π/4 puts the nematic
  filaments under tension"). The linear modulus is even in φ; at exactly φ = ±π/4 the
  linear moduli of any tensor with the minor symmetries are identical (the odd terms carry
  a factor cos²φ − sin²φ), so ΔG_γ is a purely nonlinear quantity.
* **Density.** ρ = N_placed/A, the number of filaments *placed* (before pruning) per area,
  which is what (5.1)–(5.8) describe. L/λ quoted with a network uses ℓ_c of *all*
  crossings (``report["l_c"]``, before the minimum-spacing rule), the project convention.

Floppy-mode model (5.9)
-----------------------
The gel is idealised as two classes: a fraction f_N = (1 + S)/2 of *nematic* filaments at
θ = 0 and f_I = (1 − S)/2 of *impurity* filaments at θ = π/2 (so ⟨cos 2θ⟩ = S; the text
prints "2S − 1" for this fraction, which does not reproduce S — e.g. it is negative for
S < 1/2). The minimum bent-segment length of each class solves

    1/ℓ_min,N³ = n_N ∫_{ℓ_min,I}^∞ P_I(ℓ) ℓ⁻³ dℓ,      1/ℓ_min,I³ = n_I ∫_{ℓ_min,N}^∞ P_N(ℓ) ℓ⁻³ dℓ

(κδ_na² cancels), where n_c is the number of crossings on one class-c filament (all of
them with the other class: its neighbours) and P_c the segment-length distribution on
class-c filaments. Assumptions made here (the text does not specify them):

* P_c(ℓ) is exponential with mean ℓ_c,class = L·[1 + e^{−n} − (2/n)(1 − e^{−n})]/[n − (1 −
  e^{−n})] at n = n_c (the Poisson mean segment length, A.11/A.14, → L/(n+1) when dense);
  then ∫_a^∞ P ℓ⁻³ dℓ = E_3(a/ℓ_c)/(ℓ_c a²) with E_3 the exponential integral.
* ``crossings="distribution"`` (default): n_N = n_c(θ=0) and n_I = n_c(π/2) of (5.1) for
  the actual distribution (B.11); at S = 0 both equal 2ρL²/π. ``crossings="two_class"``:
  crossings of the idealised gel itself, n_N = ρL² f_I and n_I = ρL² f_N.
* δ_na is the same for both classes, and the energy per class-c filament is κδ²/ℓ_min,c³,
  so G_fm ∝ ρ [f_N ℓ_min,N⁻³ + f_I ℓ_min,I⁻³] (arbitrary prefactor κδ²/γ²). Only the
  ratio G(S)/G(0) at fixed ρ is a prediction (Fig. 5.3), and G ∝ ρ⁷ at high density.
* The relevant solution is the smallest ℓ_min,N (the branch that is continuous with
  ℓ_min → 2ℓ_c²/L of the dense isotropic limit). Below n_c ≈ 8.7 (isotropic) there is
  none and the model does not apply (NaN).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy  # scipy.optimize/.special load on first use (SciPy ≥ 1.9)

from semiflex import theory
from semiflex.box import Box, rotated_shear, shear_axes
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError, NotRigidError
from semiflex.solve.response import LinearResponse, linear_response

__all__ = [
    "director_frame", "nematic_parameters", "bending_length_for", "build_nematic",
    "ElasticConstants", "elastic_constants", "AngleScan", "shear_modulus_vs_angle",
    "TangentSweep", "tangent_sweep", "affine_tangent_modulus", "DeltaGGamma", "delta_G_gamma", "buckling_strains",
    "FloppyModeSolution", "floppy_mode_solution", "floppy_mode_G_ratio",
]

_COMPONENTS = {"C1111": (0, 0, 0, 0), "C2222": (1, 1, 1, 1), "C1212": (0, 1, 0, 1),
               "C1122": (0, 0, 1, 1)}


# ----------------------------------------------------------------------------- helpers
def director_frame(C, director: float) -> np.ndarray:
    """Components of a lab-frame rank-4 tensor in the director frame (1 ∥ n̂, 2 ⊥ n̂).

    C'_ijkl = b_i^a b_j^b b_k^c b_l^d C_abcd with b_1 = (cos θ_n, sin θ_n),
    b_2 = (−sin θ_n, cos θ_n).
    """
    C = np.asarray(C, float)
    if C.shape != (2, 2, 2, 2):
        raise InputError(f"elastic tensor must have shape (2, 2, 2, 2), got {C.shape}")
    c, s = np.cos(director), np.sin(director)
    B = np.array([[c, s], [-s, c]])
    return np.einsum("ia,jb,kc,ld,abcd->ijkl", B, B, B, B, C)


def nematic_parameters(net, species: int = 0, order: str = "sample") -> dict:
    """μ, L, ℓ_b, ρ = N_placed/A and the order (S, director) of one monodisperse species.

    ``order="sample"`` (default): S and director measured from the angles of all *placed*
    filaments of the species (``net.source``; :func:`semiflex.theory.nematic_order`);
    ``order="nominal"``: the species' requested S and director. The sample values remove
    the finite-sample tilt (~1/√N rad) and S scatter that otherwise leak into the
    comparison with (5.6): e.g. for N ≈ 500 filaments a tilt of 0.02 rad and δS ≈ 0.02 bias
    C2222 by ~10 % and make G(φ) ≠ G(−φ) — see docs/results_nematic.md.
    Both are always returned as S_nominal/director_nominal and S_sample/director_sample.
    """
    sp = net.species[species]
    if not hasattr(sp.lengths, "L"):
        raise InputError("nematic analysis needs a monodisperse species (theory 5.1–5.8)")
    counts = net.meta.get("counts_placed")
    if counts is None:
        raise InputError("the network does not record counts_placed (needed for ρ = N/A)")
    if order not in ("sample", "nominal"):
        raise InputError(f"order must be 'sample' or 'nominal', got {order!r}")
    S0 = float(sp.orientation.order_parameter)
    d0 = float(getattr(sp.orientation, "director", 0.0))
    ang = net.source.orientations()[net.source.species == species]
    Ss, ds = theory.nematic_order(ang)
    if S0 == 0.0:  # isotropic species: the sample director is meaningless; keep S = 0
        Ss, ds = 0.0, d0
    use_sample = order == "sample"
    return {"mu": sp.mu, "L": float(sp.lengths.L), "S": Ss if use_sample else S0,
            "director": ds if use_sample else d0, "S_nominal": S0, "director_nominal": d0,
            "S_sample": Ss, "director_sample": ds, "order": order,
            "l_b": sp.l_b, "rho": int(counts[species]) / net.box.area, "n_placed": int(counts[species])}


def bending_length_for(L: float, L_over_lc: float, L_over_lambda: float, z: float = 1.0 / 3.0) -> float:
    """ℓ_b (μm) that gives the requested L/λ at the requested L/ℓ_c, from
    L/λ = (L/ℓ_c)^{1+z} (ℓ_b/L)^z (4.1): ℓ_b = L [(L/λ)/(L/ℓ_c)^{1+z}]^{1/z}."""
    return float(L * (L_over_lambda / L_over_lc ** (1.0 + z)) ** (1.0 / z))


def build_nematic(W: float, L: float, l_b: float, S: float, *, L_over_lambda: float | None = None,
                  number_density: float | None = None, director: float = 0.0, seed: int = 0,
                  mu: float = 1.0, min_spacing: float = 0.003):
    """Build a monodisperse nematic network (species "f") in a W×W periodic box.

    Give the density either as a target ``L_over_lambda`` (analytic ℓ_c of 5.2) or as
    ``number_density`` ρ (1/μm²). Returns (net, report) of :func:`semiflex.generate.build_network`.
    """
    from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
    from semiflex.species import Isotropic, Monodisperse, Nematic, Species

    if (L_over_lambda is None) == (number_density is None):
        raise InputError("give exactly one of L_over_lambda, number_density")
    orient = Nematic(S, director) if S > 0 else Isotropic()
    sp = Species.from_bending_length("f", mu, l_b, Monodisperse(L), orient)
    dens = Density(L_over_lambda=L_over_lambda) if L_over_lambda is not None \
        else Density(number_density=number_density)
    spec = NetworkSpec(Box.square(W), (sp,), (dens,), crosslinks=CrosslinkSpec(min_spacing=min_spacing),
                       seed=seed)
    return build_network(spec)


def _report_dict(report):
    if report is None:
        return None
    return report.to_dict() if hasattr(report, "to_dict") else dict(report)


def _L_over_lambda(p: dict, report) -> float:
    rd = _report_dict(report)
    if rd is not None and np.isfinite(rd.get("l_c", np.nan)):
        return float(theory.L_over_lambda(p["L"], rd["l_c"], p["l_b"]))
    lc = theory.lc_nematic(p["rho"], p["L"], p["S"]) if p["S"] > 0 else theory.lc_monodisperse(p["rho"], p["L"])
    return float(theory.L_over_lambda(p["L"], lc, p["l_b"]))


def _response(net, response, model, backend) -> LinearResponse:
    if response is not None:
        return response
    return linear_response(EnergyModel(net) if model is None else model, backend=backend)


# ----------------------------------------------------------------------------- elastic constants
@dataclass(frozen=True)
class ElasticConstants:
    """Measured (relaxed), Born (affine, same network) and analytic (5.6) elastic constants
    in the director frame, pN/μm. ``measured``/``born``/``affine`` map C1111, C2222, C1212,
    C1122 to values; the full tensors are kept too. ``S`` and ``director`` are the values
    used for the frame and for (5.6) (sample or nominal, ``order``); ``S_measured`` is the
    sample's order parameter; ``L_over_lambda`` uses ℓ_c of all crossings (report["l_c"])."""

    S: float
    S_measured: float
    director: float
    order: str
    rho: float
    L: float
    mu: float
    L_over_lambda: float
    measured: dict
    born: dict
    affine: dict
    C: np.ndarray = field(repr=False)
    C_born: np.ndarray = field(repr=False)
    C_affine: np.ndarray = field(repr=False)

    def ratios(self) -> dict:
        """measured / affine (5.6) per component."""
        return {k: self.measured[k] / self.affine[k] for k in _COMPONENTS}

    def born_ratios(self) -> dict:
        """Born (exact affine modulus of this network) / (5.6) per component."""
        return {k: self.born[k] / self.affine[k] for k in _COMPONENTS}

    @property
    def max_deviation(self) -> float:
        """max_k |measured_k/affine_k − 1| over the four independent components."""
        return float(max(abs(r - 1.0) for r in self.ratios().values()))

    @property
    def off_axis(self) -> dict:
        """C1112 and C2212 (measured, director frame): zero for an orthotropic solid,
        nonzero only by sample noise."""
        return {"C1112": float(self.C[0, 0, 0, 1]), "C2212": float(self.C[1, 1, 0, 1])}


def elastic_constants(net, report=None, *, response: LinearResponse | None = None,
                      model: EnergyModel | None = None, backend: str = "auto",
                      species: int = 0, order: str = "sample") -> ElasticConstants:
    """C_ijkl of ``net`` from exact linear response, rotated into the director frame, with
    the affine prediction (5.6) at ρ = N_placed/A (``theory.affine_elastic_tensor``, director 0
    in that frame) and the Born tensor of the same network. ``order`` chooses the S and
    director used (see :func:`nematic_parameters`)."""
    p = nematic_parameters(net, species, order)
    lr = _response(net, response, model, backend)
    C = director_frame(lr.C, p["director"])
    Cb = director_frame(lr.C_born, p["director"])
    Ca = theory.affine_elastic_tensor(p["mu"], p["rho"], p["L"], p["S"], 0.0)
    pick = lambda T: {k: float(T[i]) for k, i in _COMPONENTS.items()}  # noqa: E731
    return ElasticConstants(S=p["S"], S_measured=p["S_sample"], director=p["director"], order=order,
                            rho=p["rho"], L=p["L"],
                            mu=p["mu"], L_over_lambda=_L_over_lambda(p, report), measured=pick(C),
                            born=pick(Cb), affine=pick(Ca), C=C, C_born=Cb, C_affine=Ca)


# ----------------------------------------------------------------------------- G(φ)
@dataclass(frozen=True)
class AngleScan:
    """Linear shear modulus vs shear angle φ (from the shear direction to the director).

    phis (rad), G (measured), G_born (exact affine of this network), G_affine ((5.7) at
    ρ = N_placed/A), all pN/μm; ratio = G/G_affine.
    """

    phis: np.ndarray
    G: np.ndarray
    G_born: np.ndarray
    G_affine: np.ndarray
    L_over_lambda: float
    S: float

    @property
    def ratio(self) -> np.ndarray:
        return self.G / self.G_affine

    @property
    def spread(self) -> float:
        """(max − min)/mean of G(φ)/G_affine(φ) over the scanned angles."""
        r = self.ratio
        return float((r.max() - r.min()) / r.mean())


def shear_modulus_vs_angle(net, phis, report=None, *, response: LinearResponse | None = None,
                           model: EnergyModel | None = None, backend: str = "auto",
                           species: int = 0, order: str = "sample") -> AngleScan:
    """Measured G(φ) = C_ijkl t_i m_j t_k m_l ((t̂, m̂) = ``box.shear_axes(φ, director)``) vs (5.7)."""
    p = nematic_parameters(net, species, order)
    lr = _response(net, response, model, backend)
    phis = np.atleast_1d(np.asarray(phis, float))
    G = np.array([lr.shear_modulus(f, p["director"]) for f in phis])
    axes = [shear_axes(f, p["director"]) for f in phis]
    Gb = np.array([lr.along(t, m, born=True) for t, m in axes])
    Ga = np.asarray(theory.g_affine_nematic(p["mu"], p["rho"], p["L"], p["S"], phis), float) \
        if p["S"] > 0 else np.full(phis.shape, float(theory.g_affine_monodisperse_rho(p["mu"], p["rho"], p["L"])))
    return AngleScan(phis, G, Gb, np.broadcast_to(Ga, phis.shape).copy(), _L_over_lambda(p, report), p["S"])


# ----------------------------------------------------------------------------- ΔG_γ
@dataclass(frozen=True)
class DeltaGGamma:
    """Nonlinear tangent moduli G_γ = d²(E/A)/dγ² along quasi-static sweeps at φ = ±|φ|.

    ``G_plus`` at φ = +|φ| (director stretched for γ > 0), ``G_minus`` at −|φ| (director
    compressed); ``delta`` = G_plus − G_minus (pN/μm). ``G_affine`` is (5.7) at |φ|.
    ``stretch_plus/minus`` are the fractions of the elastic energy in stretching at each
    state (Fig. 5.5b). ``G_plus_fd/G_minus_fd`` are the finite-difference tangents dσ/dγ of
    the same sweeps (``StrainSweep.tangent_modulus``) as a cross-check of the exact ones.
    """

    gammas: np.ndarray
    phi: float
    G_plus: np.ndarray
    G_minus: np.ndarray
    G_plus_fd: np.ndarray
    G_minus_fd: np.ndarray
    G_affine: float
    stretch_plus: np.ndarray
    stretch_minus: np.ndarray
    energy_plus: np.ndarray
    energy_minus: np.ndarray
    iterations_plus: tuple
    iterations_minus: tuple
    L_over_lambda: float
    S: float

    @property
    def delta(self) -> np.ndarray:
        return self.G_plus - self.G_minus

    @property
    def relative_delta(self) -> np.ndarray:
        """ΔG_γ / G_affine(|φ|)."""
        return self.delta / self.G_affine


def _tangent_at_states(model, sweep, phi: float, director: float, solver) -> np.ndarray:
    out = np.empty(sweep.gammas.size)
    for i, (g, x) in enumerate(zip(sweep.gammas, sweep.states)):
        try:
            lr = linear_response(model, F=rotated_shear(g, phi, director), x=x, solver=solver)
            out[i] = lr.shear_modulus(phi, director)
        except NotRigidError:  # the equilibrium found is not a strict minimum
            out[i] = np.nan
    return out


def _stretch_fractions(model, sweep, phi: float, director: float) -> np.ndarray:
    fr = np.full(sweep.gammas.size, np.nan)
    for i, (g, x) in enumerate(zip(sweep.gammas, sweep.states)):
        part = model.partition(x, rotated_shear(g, phi, director))
        s = sum(part.get("stretch", {}).values())
        b = sum(part.get("bend", {}).values())
        if s + b > 0:
            fr[i] = s / (s + b)
    return fr


@dataclass(frozen=True)
class TangentSweep:
    """One quasi-static sweep at shear angle φ (from the shear direction to the director).

    G : exact tangent modulus d²(E/A)/dγ² at each converged state (pN/μm; NaN where the
    state is not a strict minimum); G_fd : dσ/dγ by finite differences of the stress
    (``StrainSweep.tangent_modulus``); stretch_fraction : E_stretch/(E_stretch + E_bend);
    G_affine : (5.7) at |φ|.
    """

    gammas: np.ndarray
    phi: float
    G: np.ndarray
    G_fd: np.ndarray
    G_affine: float
    stretch_fraction: np.ndarray
    energy: np.ndarray
    iterations: tuple
    L_over_lambda: float
    S: float


def _g_affine(p: dict, phi) -> float:
    if p["S"] > 0:
        return float(theory.g_affine_nematic(p["mu"], p["rho"], p["L"], p["S"], phi))
    return float(theory.g_affine_monodisperse_rho(p["mu"], p["rho"], p["L"]))


def _check_gammas(gammas) -> np.ndarray:
    g = np.asarray(gammas, float)
    if g.ndim != 1 or g.size < 2 or np.any(g < 0) or np.any(np.diff(g) <= 0):
        raise InputError("gammas must be an increasing sequence of ≥ 2 non-negative strains")
    return g


def tangent_sweep(net, gammas, phi: float, report=None, *, model: EnergyModel | None = None,
                  tol: float = 1e-6, backend: str = "auto", species: int = 0,
                  order: str = "sample") -> TangentSweep:
    """Quasi-static damped-Newton sweep through ``gammas`` (ascending, ≥ 0; each step starts
    from the previous equilibrium) at shear angle φ, with the exact tangent modulus at every
    state: the linear response about the deformed equilibrium (x_γ, F_γ) contracted with the
    shear direction, (E_γγ − E_γu E_uu⁻¹ E_uγ)/A. Raises ConvergenceError if a step failed."""
    from semiflex.protocols.shear import strain_sweep
    from semiflex.solve.linalg import SymmetricSolver

    p = nematic_parameters(net, species, order)
    g = _check_gammas(gammas)
    model = EnergyModel(net) if model is None else model
    phi, d = float(phi), p["director"]
    solver = SymmetricSolver(backend)  # one symbolic analysis for the whole sweep (fixed pattern)
    sw = strain_sweep(model, g, method="newton", phi=phi, director=d, tol=tol, solver=solver)
    sw.require_converged()
    return TangentSweep(gammas=g, phi=phi, G=_tangent_at_states(model, sw, phi, d, solver),
                        G_fd=sw.tangent_modulus(), G_affine=_g_affine(p, abs(phi)),
                        stretch_fraction=_stretch_fractions(model, sw, phi, d), energy=sw.energy,
                        iterations=tuple(st.iterations for st in sw.steps),
                        L_over_lambda=_L_over_lambda(p, report), S=p["S"])


def affine_tangent_modulus(mu: float, rho: float, L: float, S: float, gammas, phi: float) -> np.ndarray:
    """Tangent modulus G_γ = d²(E/A)/dγ² (pN/μm) of the *affine* network at finite shear γ.

    Every crosslinked span is stretched affinely with finite-strain kinematics,
    E/A = (μρL/2) ⟨Σ p_n (n−1)/(n+1) · (λ − 1)²⟩_θ with λ = |F ê| = √(1 + 2γcs + γ²s²),
    (c, s) = (cos ψ, sin ψ), ψ = θ + φ the filament angle from the shear direction (θ from
    the director, φ from the shear direction to the director). Then
    G_γ = μρL ⟨span · (λ'² + (λ − 1)λ'')⟩; at γ = 0 this is (5.7)/(B.8). The difference
    G_γ(+π/4) − G_γ(−π/4) = O(γ) is the geometric (third-order) nonlinearity an affine
    network already has; it is the baseline for ΔG_γ. θ-average by the trapezoidal rule on
    one period (exponentially convergent for this smooth periodic integrand).
    """
    g = np.atleast_1d(np.asarray(gammas, float))
    S = float(S)
    n = 4096
    th = -0.5 * np.pi + np.pi * np.arange(n) / n
    w = theory.nematic_pdf(th, S) if S > 0 else np.full(n, 1.0 / (2.0 * np.pi))
    nc = theory.nematic_crossings_closed_form(th, rho, L, S)
    span = theory.poisson_span_factor(nc)
    wt = 2.0 * (np.pi / n) * w * span  # ∫_0^{2π} = 2 ∫_{−π/2}^{π/2} (period π)
    psi = th + float(phi)
    c, s = np.cos(psi), np.sin(psi)
    out = np.empty(g.size)
    for i, gm in enumerate(g):
        lam = np.sqrt(1.0 + 2.0 * gm * c * s + gm * gm * s * s)
        d1 = (c * s + gm * s * s) / lam
        d2 = (s * s - d1 * d1) / lam
        out[i] = mu * rho * L * float(np.sum(wt * (d1 * d1 + (lam - 1.0) * d2)))
    return out


def delta_G_gamma(net, gammas, report=None, *, phi: float = np.pi / 4, model: EnergyModel | None = None,
                  tol: float = 1e-6, backend: str = "auto", species: int = 0,
                  order: str = "sample") -> DeltaGGamma:
    """G_γ at φ = +|φ| and −|φ| from two quasi-static Newton sweeps (:func:`tangent_sweep`)
    and ΔG_γ = G_γ(+|φ|) − G_γ(−|φ|) (Figs. 5.4–5.5). Raises ConvergenceError if any step
    failed to converge."""
    model = EnergyModel(net) if model is None else model
    phi = abs(float(phi))
    kw = dict(model=model, tol=tol, backend=backend, species=species, order=order)
    sp = tangent_sweep(net, gammas, +phi, report, **kw)
    sm = tangent_sweep(net, gammas, -phi, report, **kw)
    return DeltaGGamma(
        gammas=sp.gammas, phi=phi, G_plus=sp.G, G_minus=sm.G, G_plus_fd=sp.G_fd, G_minus_fd=sm.G_fd,
        G_affine=sp.G_affine, stretch_plus=sp.stretch_fraction, stretch_minus=sm.stretch_fraction,
        energy_plus=sp.energy, energy_minus=sm.energy, iterations_plus=sp.iterations,
        iterations_minus=sm.iterations, L_over_lambda=sp.L_over_lambda, S=sp.S)


def buckling_strains(net, species: int = 0, near_director: float = np.pi / 8, order: str = "sample") -> dict:
    """Affine Euler-buckling strain γ_c = 2π²(ℓ_b/ℓ)² (Sec. 5.3) for typical and long
    compressed segments.

    Returns γ_c for ℓ = ℓ_c(θ=0) (analytic mean crosslink spacing on a filament along the
    director, from n_c(0) of 5.1), and for the longest and the 95th-percentile crosslink
    spacing measured on the network's filaments within ``near_director`` of n̂ (the
    filaments compressed at φ = −π/4), with those lengths (μm).
    """
    p = nematic_parameters(net, species, order)
    n0 = float(theory.nematic_crossings_closed_form(0.0, p["rho"], p["L"], p["S"]))
    l0 = p["L"] * theory.poisson_span_factor(n0) / theory.poisson_pair_count(n0)
    src = net.source
    ang = src.orientations()[net.filament_source]
    rel = np.abs(np.angle(np.exp(2j * (ang - p["director"])))) / 2.0
    f, s = net.crosslink_arcs_by_filament()
    same = f[1:] == f[:-1]
    sp_len = np.diff(s)[same]
    sp_fil = f[1:][same]
    keep = (rel[sp_fil] <= near_director) & (net.filament_species[sp_fil] == species)
    spans = sp_len[keep]
    lmax = float(spans.max()) if spans.size else float("nan")
    l95 = float(np.percentile(spans, 95)) if spans.size else float("nan")
    gc = lambda l: float(theory.critical_buckling_strain(p["l_b"], l)) if np.isfinite(l) and l > 0 else float("nan")  # noqa: E731
    return {"l_c_director": l0, "gamma_c_l_c_director": gc(l0), "l_max": lmax, "gamma_c_l_max": gc(lmax),
            "l_95": l95, "gamma_c_l_95": gc(l95)}


# ----------------------------------------------------------------------------- floppy modes (5.9)
@dataclass(frozen=True)
class FloppyModeSolution:
    """Solution of the two-class floppy-mode equations (5.9) (see the module notes).

    f_N : fraction of nematic (θ = 0) filaments, (1 + S)/2.
    n_N, n_I : crossings (neighbours) per nematic / impurity filament.
    ell_N, ell_I : mean segment lengths on each class (μm).
    ell_min_N, ell_min_I : minimum bent-segment lengths (μm); NaN if no solution.
    G : ρ [f_N/ℓ_min,N³ + f_I/ℓ_min,I³] in 1/μm⁵ — G_fm up to the factor κδ²/γ².
    """

    S: float
    rho: float
    L: float
    crossings: str
    f_N: float
    n_N: float
    n_I: float
    ell_N: float
    ell_I: float
    ell_min_N: float
    ell_min_I: float
    G: float

    @property
    def solved(self) -> bool:
        return bool(np.isfinite(self.G))


def _mean_segment(L: float, n: float) -> float:
    return float(L * theory.poisson_span_factor(n) / theory.poisson_pair_count(n))


def _class_crossings(S: float, rho: float, L: float, crossings: str) -> tuple[float, float]:
    fN = 0.5 * (1.0 + S)
    if crossings == "two_class":
        return rho * L * L * (1.0 - fN), rho * L * L * fN
    if crossings == "distribution":
        nN = float(theory.nematic_crossings_closed_form(0.0, rho, L, S))
        nI = float(theory.nematic_crossings_closed_form(0.5 * np.pi, rho, L, S))
        return nN, nI
    raise InputError(f"crossings must be 'distribution' or 'two_class', got {crossings!r}")


def _solve_floppy(nN: float, nI: float, lN: float, lI: float) -> tuple[float, float]:
    """Smallest root of (5.9) in terms of x_c = ℓ_min,c/ℓ_c; returns (ℓ_min,N, ℓ_min,I)."""

    def aI_of(aN: float) -> float:
        return (nI * scipy.special.expn(3, aN / lN) / (lN * aN * aN)) ** (-1.0 / 3.0)

    def resid(t: float) -> float:  # t = log(ℓ_min,N/ℓ_N)
        aN = lN * np.exp(t)
        aI = aI_of(aN)
        e3 = scipy.special.expn(3, aI / lI)
        if not (e3 > 0):
            return -np.inf if np.isfinite(aI) else np.inf
        return -3.0 * np.log(aN) - np.log(nN * e3 / (lI * aI * aI))

    grid = np.linspace(np.log(1e-7), np.log(20.0), 1200)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = np.array([resid(t) for t in grid])
        ok = np.isfinite(v)
        sign = np.sign(v)
        idx = np.flatnonzero(ok[:-1] & ok[1:] & (sign[:-1] > 0) & (sign[1:] < 0))
        if idx.size == 0:
            return float("nan"), float("nan")
        t = scipy.optimize.brentq(resid, grid[idx[0]], grid[idx[0] + 1], xtol=1e-14, rtol=1e-13, maxiter=200)
    aN = lN * float(np.exp(t))
    return aN, float(aI_of(aN))


def floppy_mode_solution(S: float, rho: float, L: float, crossings: str = "distribution") -> FloppyModeSolution:
    """Solve the two-class floppy-mode equations (5.9) at order S, density ρ (1/μm²) and
    filament length L (μm). See the module docstring for the assumptions."""
    S = float(S)
    if not (0.0 <= S < 1.0):
        raise InputError(f"S must lie in [0, 1), got {S}")
    rho, L = float(rho), float(L)
    if not (np.isfinite(rho) and rho > 0 and np.isfinite(L) and L > 0):
        raise InputError(f"rho and L must be positive and finite, got rho={rho}, L={L}")
    fN = 0.5 * (1.0 + S)
    nN, nI = _class_crossings(S, rho, L, crossings)
    lN, lI = _mean_segment(L, nN), _mean_segment(L, nI)
    aN, aI = _solve_floppy(nN, nI, lN, lI)
    G = rho * (fN / aN ** 3 + (1.0 - fN) / aI ** 3) if np.isfinite(aN) else float("nan")
    return FloppyModeSolution(S, rho, L, crossings, fN, nN, nI, lN, lI, aN, aI, float(G))


def floppy_mode_G_ratio(S_values, rho: float, L: float, crossings: str = "distribution") -> np.ndarray:
    """Floppy-mode prediction of G(S)/G(S=0) at fixed ρ and L (Fig. 5.3)."""
    G0 = floppy_mode_solution(0.0, rho, L, crossings).G
    return np.array([floppy_mode_solution(s, rho, L, crossings).G / G0 for s in np.atleast_1d(S_values)])
