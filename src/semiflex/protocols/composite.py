"""Composite networks: a soft semiflexible matrix with long, stiff impurity filaments
(dissertation Chapter 4, Figs. 4.2–4.3).

Model (Sec. 4.2): matrix filaments ("actin") of length L, stretching modulus μ and bending
modulus κ = μℓ_b², isotropic, pinned at all their crossings; impurity filaments ("mt") of
length L_I = 5L, the same μ and κ_I = 250κ, pinned to the matrix where they cross it but
**never** to each other (``CrosslinkSpec(forbidden=(("mt", "mt"),))``), so the impurities
alone never form a load-bearing network.

Measured quantities
-------------------
* G of the composite by exact linear response, normalised by the *matrix-only* affine
  modulus G_affine (4.2) with ℓ_c of the matrix: the mean spacing of *all* matrix–matrix
  crossings along matrix filaments (before the minimum-spacing rule), recomputed from the
  same placement (the matrix filaments are drawn first, so for a given seed the matrix is
  identical at every impurity density). ``semiflex.affine.affine_modulus`` gives (4.2)
  for species 0 = the matrix.
* The energy partition of the linear response (exact harmonic energies of the non-affine
  mode per unit strain², ``EnergyModel.quadratic_energies``) by term and species; the
  matrix stretching fraction E_stretch^M/(E_stretch^M + E_bend^M) is Fig. 4.3's main panel
  and the per-filament energies per γ² its inset.
* L/λ of the matrix uses that same matrix ℓ_c and the matrix ℓ_b (λ = ℓ_c(ℓ_c/ℓ_b)^{1/3}).

Impurity density: the dissertation does not state the unit of n_I. Here ``n_I`` is the
number density of impurity filaments in 1/μm² (the project's unit for ρ); results also
carry the dimensionless n_I L_I² (impurities per L_I × L_I area) and the impurity fraction
of the filament length.

Floppy dangling pieces: at the matrix's rigidity threshold a few small clusters hang on
the spanning cluster by one pin. They are exact zero modes of E_uu that do not couple to
the strain (E_uF is orthogonal to them), so G is still well defined, but the Cholesky
factorisation of E_uu fails. :func:`robust_linear_response` then repeats the solve with
E_uu + τI for τ = 10⁻¹²·mean(diag) and 10⁻¹³·mean(diag), accepts the result only if the
two agree to 1e-3 (a mode that does couple to shear would make G ∝ τ), and reports that it
was regularised. (SuperLU, the fallback backend, factorises the roundoff-perturbed singular
matrix without complaint; G is then still correct — the zero mode carries no energy — but
``nonaffine_per_strain`` has an arbitrary component along the zero mode.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from semiflex import theory
from semiflex.affine import affine_modulus
from semiflex.box import Box
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError, NotRigidError
from semiflex.solve.linalg import SHIFT, SymmetricSolver
from semiflex.solve.response import LinearResponse, linear_response

__all__ = ["MATRIX", "IMPURITY", "KAPPA_RATIO", "LENGTH_RATIO", "composite_species", "composite_spec",
           "matrix_crosslink_spacing", "build_composite", "robust_linear_response",
           "CompositeMeasurement", "measure_composite", "composite_point"]

MATRIX = "actin"
IMPURITY = "mt"
KAPPA_RATIO = 250.0  # κ_I/κ (Sec. 4.2)
LENGTH_RATIO = 5.0  # L_I/L (Sec. 4.2)
_SHIFTS = (1e-12, 1e-13)
_SHIFT_AGREE = 1e-3


def composite_species(L: float = 2.0, l_b: float = 0.001, mu: float = 1.0, *,
                      kappa_ratio: float = KAPPA_RATIO, length_ratio: float = LENGTH_RATIO):
    """(matrix, impurity) species: matrix μ, κ = μℓ_b², length L; impurity μ, κ_I = kappa_ratio·κ,
    length L_I = length_ratio·L; both isotropic."""
    from semiflex.species import Monodisperse, Species

    if not (kappa_ratio > 0 and length_ratio > 0):
        raise InputError("kappa_ratio and length_ratio must be positive")
    m = Species.from_bending_length(MATRIX, mu, l_b, Monodisperse(L))
    imp = Species(IMPURITY, mu, kappa_ratio * m.kappa, Monodisperse(length_ratio * L))
    return m, imp


def composite_spec(W: float, L_over_lambda: float, n_I: float, *, seed: int = 0, L: float = 2.0,
                   l_b: float = 0.001, mu: float = 1.0, kappa_ratio: float = KAPPA_RATIO,
                   length_ratio: float = LENGTH_RATIO, min_spacing: float = 0.003):
    """NetworkSpec of a composite in a W×W periodic box.

    The matrix density is set by the analytic target L/λ (A.16 + 4.1); the impurity count is
    round(n_I·W²). With no impurities the spec has the matrix species only (same matrix
    filaments for the same seed, since the matrix is placed first).
    """
    from semiflex.generate import CrosslinkSpec, Density, NetworkSpec

    if not (n_I >= 0 and np.isfinite(n_I)):
        raise InputError(f"impurity density n_I must be ≥ 0 (1/μm²), got {n_I}")
    box = Box.square(W)
    m, imp = composite_species(L, l_b, mu, kappa_ratio=kappa_ratio, length_ratio=length_ratio)
    N_I = int(round(n_I * box.area))
    if N_I == 0:
        return NetworkSpec(box, (m,), (Density(L_over_lambda=L_over_lambda),),
                           crosslinks=CrosslinkSpec(min_spacing=min_spacing), seed=seed)
    return NetworkSpec(box, (m, imp), (Density(L_over_lambda=L_over_lambda), Density(count=N_I)),
                       crosslinks=CrosslinkSpec(min_spacing=min_spacing, forbidden=((IMPURITY, IMPURITY),)),
                       seed=seed)


def matrix_crosslink_spacing(spec) -> tuple[float, int]:
    """ℓ_c (μm) of the matrix (species 0): mean spacing of all matrix–matrix crossings along
    matrix filaments, before the minimum-spacing rule (A.9), from the same placement as
    ``build_network(spec)``; also the number of matrix filaments placed."""
    from semiflex.generate import find_crossings
    from semiflex.generate.filaments import place_random
    from semiflex.generate.prune import mean_crosslink_spacing

    rng = np.random.default_rng(spec.seed)
    counts = spec.counts()
    fs = place_random(spec.box, spec.species, counts, rng)
    c = find_crossings(fs)
    c = c.subset((fs.species[c.fa] == 0) & (fs.species[c.fb] == 0))
    lc, _ = mean_crosslink_spacing(c, fs.n_filaments)
    return float(lc), int(counts[0])


def build_composite(W: float, L_over_lambda: float, n_I: float, **kw):
    """Build a composite (see :func:`composite_spec`). Returns (net, report, spec, l_c_matrix).
    Raises NotRigidError if no cluster spans the box."""
    from semiflex.generate import build_network

    spec = composite_spec(W, L_over_lambda, n_I, **kw)
    lc, _ = matrix_crosslink_spacing(spec)
    net, rep = build_network(spec)
    return net, rep, spec, lc


class _ShiftedSolver:
    """SymmetricSolver factorising A + τI (regularised linear response)."""

    def __init__(self, backend: str, tau: float):
        self._s = SymmetricSolver(backend)
        self.backend = self._s.backend
        self.tau = float(tau)

    @property
    def n_factorizations(self) -> int:
        return self._s.n_factorizations

    def factor(self, A, shift: float = 0.0):
        return self._s.factor(A, shift=self.tau + shift)


def robust_linear_response(model: EnergyModel, backend: str = "auto") -> tuple[LinearResponse, bool]:
    """Exact linear response; if E_uu is singular, the regularised fallback described in the
    module notes. Returns (response, regularised). Raises NotRigidError if the network is
    genuinely floppy under shear (regularised G depends on τ)."""
    try:
        return linear_response(model, backend=backend), False
    except NotRigidError:
        pass
    H = model.hessian(model.zeros(), np.eye(2))
    d = SHIFT.scale(H)  # the shift policy's scale, mean |diag|
    res = []
    for s in _SHIFTS:
        try:
            res.append(linear_response(model, backend=backend, solver=_ShiftedSolver(backend, s * d)))
        except NotRigidError:
            raise NotRigidError(f"E_uu + {s:g}·mean(diag)·I is not positive definite: the network "
                                "is unstable, not merely floppy") from None
    g1, g2 = res[0].G, res[1].G
    if not (g2 > 0 and abs(g1 - g2) <= _SHIFT_AGREE * abs(g2)):
        raise NotRigidError(f"the regularised shear modulus depends on the shift (G = {g1:.6g} at "
                            f"τ = {_SHIFTS[0]:g}, {g2:.6g} at τ = {_SHIFTS[1]:g}): floppy modes couple "
                            "to shear, G = 0")
    return res[1], True


@dataclass(frozen=True)
class CompositeMeasurement:
    """One composite network's linear shear response (moduli pN/μm, energies per γ² in pN·μm).

    ``energies`` = {"stretch": {species: E}, "bend": {species: E}} of the non-affine linear
    mode for unit strain (E/A summed over all terms equals G/2). ``per_filament`` divides
    by the number of load-bearing filaments of each species (Fig. 4.3 inset).
    ``rigid`` False means no spanning cluster or floppy under shear (G = 0).
    """

    L_over_lambda_target: float
    n_I: float
    N_I: int
    n_I_LI2: float
    impurity_length_fraction: float
    seed: int
    rigid: bool
    status: str
    l_c_matrix: float
    L_over_lc_matrix: float
    L_over_lambda: float
    G: float
    G_affine: float
    G_born: float
    energies: dict = field(default_factory=dict)
    per_filament: dict = field(default_factory=dict)
    n_filaments: dict = field(default_factory=dict)
    n_dof: int = 0
    regularized: bool = False
    wall_s: float = 0.0

    @property
    def G_over_G_affine(self) -> float:
        return self.G / self.G_affine if self.G_affine > 0 else float("nan")

    def _frac(self, sp: str) -> float:
        s = self.energies.get("stretch", {}).get(sp, 0.0)
        b = self.energies.get("bend", {}).get(sp, 0.0)
        return s / (s + b) if s + b > 0 else float("nan")

    @property
    def matrix_stretch_fraction(self) -> float:
        """E_stretch^M / E_total^M (Fig. 4.3 main panel)."""
        return self._frac(MATRIX)

    @property
    def impurity_stretch_fraction(self) -> float:
        return self._frac(IMPURITY)

    def fractions_of_total(self) -> dict:
        """Stretch and bend energies of matrix and impurities as fractions of the total."""
        tot = sum(sum(v.values()) for v in self.energies.values())
        return {f"{t}_{sp}": (v / tot if tot > 0 else float("nan"))
                for t, d in self.energies.items() for sp, v in d.items()}

    def to_row(self) -> dict:
        row = {k: getattr(self, k) for k in ("L_over_lambda_target", "n_I", "N_I", "n_I_LI2",
                                             "impurity_length_fraction", "seed", "rigid", "status",
                                             "l_c_matrix", "L_over_lc_matrix", "L_over_lambda", "G",
                                             "G_affine", "G_born", "n_dof", "regularized", "wall_s")}
        row["G_over_G_affine"] = self.G_over_G_affine
        row["matrix_stretch_fraction"] = self.matrix_stretch_fraction
        row["impurity_stretch_fraction"] = self.impurity_stretch_fraction
        for t in ("stretch", "bend"):
            for sp in (MATRIX, IMPURITY):
                row[f"{t}_{sp}_per_filament"] = self.per_filament.get(t, {}).get(sp, 0.0)
        return row


def measure_composite(net, report, l_c_matrix: float, *, backend: str = "auto",
                      L_over_lambda_target: float = float("nan"), seed: int = -1) -> CompositeMeasurement:
    """Linear response of a built composite and its species-resolved energy partition."""
    import time

    t0 = time.perf_counter()
    mat = net.species[0]
    if mat.name != MATRIX:
        raise InputError(f"species 0 must be the matrix {MATRIX!r}, got {mat.name!r}")
    L = float(mat.lengths.L)
    counts = list(net.meta.get("counts_placed", []))
    N_I = int(counts[1]) if len(counts) > 1 else 0
    A = net.box.area
    L_I = float(net.species[1].lengths.L) if len(net.species) > 1 else LENGTH_RATIO * L
    frac_len = N_I * L_I / (N_I * L_I + counts[0] * L) if counts else float("nan")
    model = EnergyModel(net)
    lr, reg = robust_linear_response(model, backend=backend)
    dF = np.array([[0.0, 1.0], [0.0, 0.0]])
    q = model.quadratic_energies(model.zeros(), np.eye(2), model.flatten(lr.nonaffine_per_strain), dF)
    part = model.group_totals(q)
    energies = {t: dict(part[t]) for t in ("stretch", "bend") if t in part}
    nfil = {s.name: int(np.sum(net.filament_species == i)) for i, s in enumerate(net.species)}
    per = {t: {sp: (v / nfil[sp] if nfil.get(sp) else 0.0) for sp, v in d.items()} for t, d in energies.items()}
    Ga, _ = affine_modulus(net, l_c_matrix)
    return CompositeMeasurement(
        L_over_lambda_target=float(L_over_lambda_target), n_I=N_I / A, N_I=N_I, n_I_LI2=N_I / A * L_I ** 2,
        impurity_length_fraction=float(frac_len), seed=int(seed), rigid=True, status="rigid",
        l_c_matrix=float(l_c_matrix), L_over_lc_matrix=L / l_c_matrix,
        L_over_lambda=float(theory.L_over_lambda(L, l_c_matrix, mat.l_b)), G=float(lr.G), G_affine=float(Ga),
        G_born=float(lr.G_born), energies=energies, per_filament=per, n_filaments=nfil, n_dof=model.n_free,
        regularized=bool(reg), wall_s=time.perf_counter() - t0)


def composite_point(W: float, L_over_lambda: float, n_I: float, seed: int = 0, *, backend: str = "auto",
                    **kw) -> CompositeMeasurement:
    """Build and measure one composite; a network with no spanning cluster or floppy under
    shear is returned with rigid=False and G = 0 (its matrix ℓ_c and L/λ still measured)."""
    from semiflex.generate import build_network

    spec = composite_spec(W, L_over_lambda, n_I, seed=seed, **kw)
    lc, n_m = matrix_crosslink_spacing(spec)
    mat = spec.species[0]
    L = float(mat.lengths.L)
    counts = spec.counts()
    N_I = int(counts[1]) if len(counts) > 1 else 0
    L_I = float(spec.species[1].lengths.L) if len(spec.species) > 1 else LENGTH_RATIO * L
    A = spec.box.area
    Ga = float(theory.g_affine_monodisperse(mat.mu, L, lc))

    def failed(status: str) -> CompositeMeasurement:
        return CompositeMeasurement(
            L_over_lambda_target=float(L_over_lambda), n_I=N_I / A, N_I=N_I, n_I_LI2=N_I / A * L_I ** 2,
            impurity_length_fraction=N_I * L_I / (N_I * L_I + n_m * L), seed=int(seed), rigid=False,
            status=status, l_c_matrix=lc, L_over_lc_matrix=L / lc,
            L_over_lambda=float(theory.L_over_lambda(L, lc, mat.l_b)), G=0.0, G_affine=Ga, G_born=float("nan"))

    try:
        net, rep = build_network(spec)
    except NotRigidError:
        return failed("no_spanning_cluster")
    try:
        return measure_composite(net, rep, lc, backend=backend, L_over_lambda_target=L_over_lambda, seed=seed)
    except NotRigidError:
        return failed("floppy")
