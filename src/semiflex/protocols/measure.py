"""One call from a network to its shear modulus and what explains it.

:func:`measure_shear` computes G by exact linear response (default) or from equilibria at
±γ (Newton or L-BFGS-B), and reports G_affine (theory), the exact affine (Born) modulus,
ℓ_c, L/λ and the energy partition. It refuses to report a modulus from an unconverged
state (ConvergenceError).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from semiflex import limits
from semiflex.affine import L_over_lambda, affine_modulus, l_c_theory, matrix_l_c, network_kind
from semiflex.box import shear_angle, shear_axes
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError, ModelWarning, NotRigidError
from semiflex.protocols.shear import check_strain, energy_modulus
from semiflex.solve import SHEAR_METHODS
from semiflex.solve.response import linear_response

FLOPPY_REL = 1e-10  # G/G_Born below this is round-off (rigid networks just above threshold: ≳ 1e-6)


def _stretch_scale(model) -> float:
    """Σ_e μ_e ℓ_e / (area or volume) over the stretching elements (μ_e = k_e ℓ_e, or the entropic
    law's linear modulus; ℓ_e the reference length), pN/μm (2D) or pN/μm² (3D): what every bond
    would add if it lay along the stretch of a unit shear, an upper bound of the Born modulus
    (isotropic 2D rods: 16 G_aff); a Born term below 1e-10 of it is round-off."""
    for t in model.terms:
        if t.name == "stretch":
            k = getattr(t, "mu", None)
            k = t.linear_modulus if k is None else k
            ell = np.linalg.norm(t.d0[:, 0, :], axis=1)
            return float(np.sum(np.asarray(k, float) * ell) / model.area)
    return 0.0


def floppy_message(model, G: float, G_energy: float, G_born: float) -> str | None:
    """The one test of a floppy spanning cluster: the linear-response modulus ``G`` or the
    relaxed energy 2E/A ``G_energy`` (a sum of non-negative element terms, free of the
    cancellation in E_γγ − E_γu E_uu⁻¹ E_uγ) at the round-off level (:data:`FLOPPY_REL`) of the
    Born modulus ``G_born`` (of the stretching scale when that is round-off itself). Returns the
    reason, or None for a rigid network."""
    scale = _stretch_scale(model)
    born_zero = abs(G_born) <= FLOPPY_REL * scale  # E_γγ itself round-off (a simple cubic lattice)
    if min(G, G_energy) <= FLOPPY_REL * (scale if born_zero else G_born):
        return (f"the spanning cluster is floppy: G = {G:.2g} and 2E/A = {G_energy:.2g} pN/μm are "
                f"round-off of the affine modulus {0.0 if born_zero else G_born:.3g} pN/μm, so G = 0")
    return None


def require_rigid(model, lr, what: str) -> None:
    """Refuse (NotRigidError) a quantity computed from the non-affine field of the linear
    response ``lr`` (Γ(r), the displacement field, C_ijkl) when the spanning cluster is floppy:
    the field of a zero-energy mode is round-off and so is any number made from it.
    :func:`floppy_message` decides, on simple shear (x displaced along y)."""
    D = model.dim
    t, m = np.eye(D)[0], np.eye(D)[1]
    dF = np.outer(t, m)
    G, G_born = lr.along(t, m), lr.along(t, m, born=True)
    per = model.quadratic_energies(model.zeros(), np.eye(D), lr.nonaffine_field(dF), dF)
    G_energy = 2.0 * float(sum(e.sum() for e in per.values())) / model.area
    msg = floppy_message(model, G, G_energy, G_born)
    if msg is not None:
        raise NotRigidError(f"{what} is not defined: {msg}")


@dataclass(frozen=True)
class ShearSummary:
    """Shear measurement of one network. Moduli in pN/μm, lengths in μm, times in s.

    ``partition``: energy by term and species per unit strain² (pN·μm), for every method — the
    harmonic energy of the linear response, or E(γ)/γ² of the equilibrium at +γ (``to_dict``
    calls it ``partition_per_strain2``). ``G_affine_formula`` names the normaliser: a closed form
    of the dissertation for generated networks, the exact Born modulus of stretching and
    crosslinks for imported ones. ``G_born`` is the exact affine modulus of the discretised
    network, bending included; ``G_born_stretch`` the same without the bending term. They agree
    for straight filaments (an affine map bends nothing). Where the reference is kinked (3D
    rods at their pins, user polylines) the bending part grows as the mesh is refined, so
    ``G_born`` is not mesh-converged and ``G_born_stretch`` is the normaliser to cite."""

    G: float
    G_affine: float
    G_affine_formula: str
    G_born: float
    l_c: float
    l_c_network: float
    l_c_theory: float
    L_over_lambda: float
    stretch_fraction: float
    bend_fraction: float
    crosslink_fraction: float
    partition: dict
    n_filaments: int
    n_crosslinks: int
    n_dof: int
    method: str
    strain: float
    converged: bool
    residual: float
    wall_s: float
    backend: str = ""
    extras: dict = field(default_factory=dict)
    #: ℓ_c of the matrix (species 0): its own crosslinks with the matrix where there are several
    #: species (:func:`semiflex.affine.matrix_l_c`), the ℓ_c of L/λ, G_affine and l_c_over_theory
    l_c_matrix: float = float("nan")
    #: the Born modulus without the bending term's part (LinearResponse.C_born_stretch), pN/μm
    G_born_stretch: float = float("nan")

    @property
    def G_over_G_affine(self) -> float:
        return self.G / self.G_affine if self.G_affine > 0 else float("nan")

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("extras", "partition")}
        d["partition_per_strain2"] = self.partition  # pN·μm per unit strain², any method
        d["G_over_G_affine"] = self.G_over_G_affine
        d["G_over_G_born"] = self.G / self.G_born if self.G_born > 0 else float("nan")
        d["G_over_G_born_stretch"] = self.G / self.G_born_stretch if self.G_born_stretch > 0 else float("nan")
        # the closed form is the matrix's: compared with the matrix's own ℓ_c (Chapter 4)
        lc = self.l_c_matrix if np.isfinite(self.l_c_matrix) else self.l_c
        d["l_c_over_theory"] = lc / self.l_c_theory if self.l_c_theory > 0 else float("nan")
        d.update(self.extras)
        return d


def _fractions(model, per_term) -> tuple[float, float, float, dict]:
    part = model.group_totals(per_term)
    tot = model.term_totals(part)
    E = sum(tot.values())
    if not E > 0:  # no deformation energy: no fractions of it
        nan = float("nan")
        return nan, nan, nan, part
    return (tot.get("stretch", 0.0) / E, tot.get("bend", 0.0) / E, tot.get("crosslink", 0.0) / E, part)


#: relative difference between an energy method's G and the linear response above which the
#: network is reported as nonlinear at the strain used (a ModelWarning)
NONLINEAR_WARN = 0.01


def measure_shear(net, report, *, method: str = "linear", strain: float = 1e-3,
                  backend: str = "auto", tol: float = 1e-6, model: EnergyModel | None = None,
                  phi: float = 0.0, affine: str = "auto", progress=None, **solver_kw) -> ShearSummary:
    """Shear modulus and its explanation for ``net`` (built with ``report``).

    ``phi`` (radians): the shear angle of Sec. 5.2 from the shear (displacement) direction to
    the director of the matrix species (x for isotropic networks); convention and sign in
    :mod:`semiflex.box` (φ = +π/4 stretches the director, −π/4 compresses it). G(φ) is
    compared with the affine prediction at the same angle. ``affine``: which closed
    form G_affine is (``semiflex.affine.AFFINE_FORMULAS``; a figure names its own); the exact
    affine (Born) modulus ``G_born`` of the network is always reported beside it.
    ``progress`` (:mod:`semiflex.progress`): the ``"response"`` stages of the linear response,
    then (newton, lbfgsb) the ``"minimise"`` iterations of the equilibria at ±γ."""
    if method not in SHEAR_METHODS:
        raise InputError(f"--method must be one of {SHEAR_METHODS}, got {method!r}")
    strain = check_strain(strain)
    # before any solve: ℓ_b/ℓ_c where the solvers mean something (docs/formats.md, "Physical ranges")
    limits.check_lb_over_lc(net.species, report["l_c"], "build report")
    t0 = time.perf_counter()
    model = EnergyModel(net) if model is None else model
    D = net.box.dim
    kind = network_kind(net)
    # a planar director angle only for planar networks (3D: shear along x, gradient along y)
    director = float(net.species[0].orientation.director) if D == 2 else 0.0
    t_dir, n_dir = shear_axes(phi, director, D)
    lr = linear_response(model, backend=backend, progress=progress)
    dF = np.outer(t_dir, n_dir)
    G_lin = lr.along(t_dir, n_dir)
    if D == 2 and shear_angle(phi, director) == 0.0:  # dF is simple shear along x
        v = model.flatten(lr.nonaffine_per_strain)
    else:  # non-affine field for this shear direction: −E_uu⁺ E_uF · vec(dF), same factorisation
        v = lr.nonaffine_field(dF)
    per_lin = model.quadratic_energies(model.zeros(), np.eye(D), v, dF)
    if method == "linear":
        G, resid, conv, be = G_lin, 0.0, True, lr.backend
        per = per_lin
    else:
        kw = {"backend": backend} if method == "newton" else {}
        em = energy_modulus(model, strain, method=method, phi=phi, director=director, tol=tol,
                            progress=progress, **kw, **solver_kw)
        G, resid, conv, be = em.G, em.residual, em.converged, em.plus.backend
        # energies per unit strain², like the linear response's: one definition of the partition
        per = {k: v / strain**2 for k, v in model.term_energies(em.plus.x, np.eye(D) + strain * dF).items()}
    # a Born term at the round-off of the stretching scale is 0: the shear stretches no bond to
    # first order (a simple cubic lattice)
    G_born, G_born_stretch = (0.0 if abs(g) <= FLOPPY_REL * _stretch_scale(model) else g
                              for g in (float(np.einsum("ijkl,ij,kl->", C, dF, dF))
                                        for C in (lr.C_born, lr.C_born_stretch)))
    fs, fb, fx, part = _fractions(model, per)
    extras_floppy = {}
    # The energy of the relaxed state per unit strain², 2E/(A γ²): for the linear response ½ A G
    # exactly, for newton/lbfgsb the +γ equilibrium's (see floppy_message). Floppiness is a
    # small-strain property, so the linear response decides for every method; an energy method's
    # own G is tested too. The G of a floppy network's ±γ equilibria is round-off or what the
    # minimiser left: newton gave G = 1.3e-15 ("rigid", stretch fraction 0.996), and 6.9e-11
    # (3.4e-10 of the Born modulus) after a round-off change of its gradient.
    G_energy_lin = 2.0 * float(sum(e.sum() for e in per_lin.values())) / model.area
    G_energy = 2.0 * float(sum(e.sum() for e in per.values())) / model.area
    msg = floppy_message(model, G_lin, G_energy_lin, G_born)
    if msg is None and method != "linear":
        msg = floppy_message(model, G, G_energy, G_born)
    if msg is None and method != "linear" and conv and G_lin > 0 and abs(G / G_lin - 1.0) > NONLINEAR_WARN:
        # the energy modulus at ±γ is a secant modulus: soft filaments buckle below γ = 1e-3 and it
        # was 6–29 % below G with converged = true and no word (audit, stop 36)
        warnings.warn(f"the {method} energy modulus at γ = {strain:g} is {100 * (G / G_lin - 1):+.1f} % off the "
                      f"linear-response G = {G_lin:.6g}: the network is nonlinear at this strain, so this G is "
                      "the secant modulus [E(+γ) + E(−γ)]/(A γ²) there, not the small-strain one (use --method "
                      "linear, or a smaller --strain)", ModelWarning, stacklevel=2)
    if msg is not None:
        extras_floppy = {"floppy": True, "G_raw": float(G), "G_energy_raw": G_energy, "message": msg}
        G = 0.0
        # and the energy of the relaxed field is 0: its split into terms is round-off too
        # (fractions of −1.6 and 2.6 were reported), so there are no fractions and no partition
        fs = fb = fx = float("nan")
        part = {}
    # several species: G_affine and L/λ of the matrix alone, with the matrix's own ℓ_c (Ch. 4)
    l_c_aff = matrix_l_c(net, report)
    if affine == "auto" and kind in ("user", "lattice"):
        # an imported network or a lattice is not a random Mikado network: the closed forms do
        # not describe it, its own exact affine (Born) modulus does
        # — of its stretching and crosslinks: the bending part is mesh-dependent at kinks
        Ga, formula = G_born_stretch, f"Born (the exact affine modulus of this {kind} network's stretching and crosslinks)"
    else:
        Ga, formula = affine_modulus(net, l_c_aff, phi, formula=affine)
    lct, lct_eq = l_c_theory(net)
    return ShearSummary(
        G=float(G), G_affine=Ga, G_affine_formula=formula, G_born=G_born, l_c=report["l_c"],
        l_c_network=report["l_c_network"], l_c_theory=lct, L_over_lambda=L_over_lambda(net, l_c_aff),
        stretch_fraction=fs, bend_fraction=fb, crosslink_fraction=fx, partition=part,
        n_filaments=net.n_filaments, n_crosslinks=net.n_crosslinks, n_dof=model.n_free, method=method,
        strain=strain if method != "linear" else 0.0, converged=bool(conv), residual=float(resid),
        wall_s=time.perf_counter() - t0, backend=be, l_c_matrix=l_c_aff, G_born_stretch=G_born_stretch,
        extras={"dim": D, "kind": kind, "l_c_theory_formula": lct_eq, "G_linear": G_lin, "phi": float(phi),
                "zero_modes": bool(lr.zero_modes),
                **extras_floppy})
