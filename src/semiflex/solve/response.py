"""Exact linear response from the Hessian (the JAX-MD ``athermal_moduli`` idea).

At a relaxed state (u*, F0) the second derivatives of E with respect to the cell
deformation, after the non-affine relaxation of the nodes, are

    C = (1/A) [ E_FF − E_Fu · E_uu⁻¹ · E_uF ]          (4×4, F flattened row-major)

one sparse factorisation and 4 back-substitutions. For simple shear (F01 = γ) this is
G = (1/A)[E_γγ − E_γu E_uu⁻¹ E_uγ]; the Born (affine) term E_γγ/A alone is the exact affine
modulus of the same network, an upper bound on G. The non-affine displacement per unit
strain is δu/δγ = −E_uu⁻¹ E_uγ. Moduli are 2D, pN/μm.

The formula is the response of an *equilibrium*: off equilibrium the same algebra returns a
number that is no modulus (or calls a state floppy that is merely unrelaxed). So the state
is checked first with the project's convergence criterion (docs/architecture.md,
"Convergence"; :func:`semiflex.solve.minimize.force_scale`): residual = max|∂E/∂u| /
(μ_max · max(‖F − I‖_max, 1e-8)) must not exceed ``tol`` (default 1e-6, the tolerance of
:func:`~semiflex.solve.minimize.minimize_newton`), else ConvergenceError.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from semiflex.box import shear_axes
from semiflex.errors import ConvergenceError, InputError, NotRigidError, NumericalError
from semiflex.progress import ProgressCallback, report
from semiflex.solve.linalg import SHIFT, NotPositiveDefinite, SymmetricSolver

log = logging.getLogger(__name__)

_SHEAR = 1  # index of F01 in the row-major flattening


#: Voigt index pairs (0-based) in 2D and 3D: 11, 22, 12 and 11, 22, 33, 23, 13, 12
VOIGT_PAIRS = {2: ((0, 0), (1, 1), (0, 1)), 3: ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))}


@dataclass(frozen=True)
class LinearResponse:
    """Linear elastic response of a network at a relaxed state.

    G : shear modulus (pN/μm) for simple shear along x (Lees–Edwards).
    G_born : exact affine modulus E_γγ/A of the same network (of its discretisation: see
        ``G_born_stretch``).
    C : (D, D, D, D) elastic tensor C_ijkl = ∂²(E/A)/∂F_ij∂F_kl after relaxation, A the area
        (2D) or volume (3D) (at zero prestress C_xyxy = G and the tensor has the symmetries of
        (5.6)).
    C_born : the affine (unrelaxed) tensor.
    C_born_bend : the bending term's part of C_born. An affine map keeps a straight filament
        straight, so this is 0 for straight references; at a kink (the midpoint pins of 3D
        rods, the vertices of a user polyline) the affine change of the kink angle is bent
        over the two elements beside it, κΔθ²/ℓ, which grows without bound as the mesh is
        refined (docs/results_3d.md). ``C_born_stretch`` = C_born − C_born_bend, the Born
        tensor of stretching and crosslinks, is mesh-independent: the converged affine
        normaliser.
    nonaffine_per_strain : (n_nodes, 2) δu/δγ for simple shear, μm per unit strain (with zero
        modes: the minimum-norm field, no component along them).
    zero_modes : {} when E_uu was positive definite; else how the pseudo-inverse response was
        obtained (reason, the two shifts, the relative change of the extrapolation).
    """

    G: float
    G_born: float
    C: np.ndarray = field(repr=False)
    C_born: np.ndarray = field(repr=False)
    nonaffine_per_strain: np.ndarray = field(repr=False)
    wall_s: float = 0.0
    backend: str = ""
    n_dof: int = 0
    zero_modes: dict = field(default_factory=dict)  # non-empty if E_uu was singular (see _response_with_zero_modes)
    nonaffine_basis: np.ndarray | None = field(default=None, repr=False)  # (n_free, D²) −E_uu⁺E_uF
    C_born_bend: np.ndarray | None = field(default=None, repr=False)  # None: no bending term

    @property
    def C_born_stretch(self) -> np.ndarray:
        """The Born tensor without the bending term's part (stretching and crosslinks), (D, D, D, D)."""
        return self.C_born if self.C_born_bend is None else self.C_born - self.C_born_bend

    @property
    def G_born_stretch(self) -> float:
        """Born modulus of simple shear along x without bending (pN/μm; pN/μm² in 3D)."""
        D = self.C_born.shape[0]
        return float(self.C_born_stretch.reshape(D * D, D * D)[_SHEAR, _SHEAR])

    def nonaffine_field(self, dF) -> np.ndarray:
        """δu/δs (n_free,) flat, μm per unit s, for the cell deformation F = I + s·dF (dF (2, 2)):
        −E_uu⁺ E_uF vec(dF), from the same factorisation (flatten with the model's layout)."""
        return self.nonaffine_basis @ np.asarray(dF, float).ravel()

    def voigt(self) -> np.ndarray:
        """The elastic tensor in Voigt notation (pN/μm in 2D, pN/μm² in 3D): (3, 3) with the
        index pairs 11, 22, 12 in 2D, (6, 6) with 11, 22, 33, 23, 13, 12 in 3D, so that
        σ_I = C_IJ ε_J with engineering shear strains ε_4,5,6 = 2ε_23, 2ε_13, 2ε_12. Taken from
        the symmetrised tensor ½(C_ijkl + C_jikl) symmetrised again in kl (at zero prestress C
        has the minor symmetries; under prestress the antisymmetric parts, rotations, are not
        strains and drop out)."""
        C = np.asarray(self.C, float)
        C = 0.25 * (C + C.transpose(1, 0, 2, 3) + C.transpose(0, 1, 3, 2) + C.transpose(1, 0, 3, 2))
        pairs = VOIGT_PAIRS[C.shape[0]]
        return np.array([[C[i, j, k, l] for (k, l) in pairs] for (i, j) in pairs])

    def along(self, t, m, born: bool | str = False) -> float:
        """C_ijkl t_i m_j t_k m_l (pN/μm in 2D, pN/μm² in 3D): the modulus of simple shear along the
        unit vector t with gradient along m (D,) each; ``born``: True of the affine tensor
        C_born, "stretch" of C_born_stretch (without the bending part)."""
        if born not in (False, True, "stretch"):
            raise InputError(f"born must be False, True or 'stretch', got {born!r}")
        C = self.C_born_stretch if born == "stretch" else (self.C_born if born else self.C)
        return float(np.einsum("ijkl,i,j,k,l->", C, t, m, t, m))

    def shear_modulus(self, phi: float, director: float = 0.0) -> float:
        """G(φ) = C_ijkl t_i m_j t_k m_l (pN/μm) at shear angle φ from the shear direction to
        a director at lab angle ``director`` (Sec. 5.2; convention in :mod:`semiflex.box`)."""
        return self.along(*shear_axes(phi, director))


def born_has_bending(G_born, G_born_stretch) -> bool:
    """Whether the bending part of a Born modulus is above 1e-6 of it (pN/μm or pN/μm², either
    may be None or NaN: False): a kinked reference, whose G_born grows as the mesh is refined
    while G_born_stretch does not (:class:`LinearResponse`)."""
    if G_born is None or G_born_stretch is None:
        return False
    b, bs = float(G_born), float(G_born_stretch)
    return bool(b > 0 and np.isfinite(bs) and abs(b - bs) > 1e-6 * b)


def equilibrium_residual(model, x, F) -> float:
    """The convergence measure of docs/architecture.md at (x, F): max|∂E/∂u| / force_scale
    (dimensionless; 0 for a model without free DOFs)."""
    from semiflex.solve.minimize import force_scale

    _, g = model.value_and_gradient(x, F)
    if not g.size:
        return 0.0
    r = float(np.abs(g).max() / force_scale(model, F))
    return r if np.isfinite(r) else float("inf")


#: forces below this × machine ε × max|diag E_uu| × the largest box side are round-off of their
#: own assembly (the force of a node displaced by one ulp of its coordinate)
ROUND_OFF_FORCE = 16.0


def _round_off_forces(model, x, F, H) -> bool:
    """Whether the forces at (x, F) are at the round-off of their own assembly:
    max|∂E/∂u| ≤ ROUND_OFF_FORCE · ε · max|diag E_uu| · max(L) (pN). At the reference of a 3D
    rod network this is all the relative test can see: the segment vectors of a straight rod
    are parallel only to round-off (angles ≲ 1e-12 rad), which the bending law counts as
    straight, leaving forces ~1e-11 pN, while the relative test's scale at F = I is
    μ·1e-8 pN (measured: 6.5e-11 pN against a floor of 5.7e-10 pN on a 115k-DOF rod network)."""
    if not H.shape[0]:
        return True
    _, g = model.value_and_gradient(x, F)
    scale = float(np.abs(H.diagonal()).max()) * float(np.max(model.network.box.lengths))
    return bool(np.abs(g).max() <= ROUND_OFF_FORCE * np.finfo(float).eps * scale)


def linear_response(model, F=None, x=None, *, backend: str = "auto",
                    solver: SymmetricSolver | None = None, tol: float = 1e-6,
                    progress: ProgressCallback | None = None) -> LinearResponse:
    """Linear response at (x, F); default the undeformed reference state (x = 0, F = I),
    which is exactly relaxed for a stress-free network.

    ``x`` (n_free,) must be an equilibrium at F: if :func:`equilibrium_residual` exceeds
    ``tol`` (in (0, 1)) and the forces are above their round-off (:func:`_round_off_forces`),
    ConvergenceError — relax the state first (``minimize_newton``).
    ``progress`` (:mod:`semiflex.progress`) gets stage ``"response"``: done = steps finished
    of 3 (assemble the second derivatives, factorise E_uu, solve), info ``step`` (the one
    running now) and ``n_dof``."""
    t0 = time.perf_counter()
    D = getattr(model, "dim", 2)
    F = np.eye(D) if F is None else np.asarray(F, float)
    x = model.zeros() if x is None else np.asarray(x, float)
    if not (0 < tol < 1):
        raise InputError(f"tolerance must lie in (0, 1), got {tol}")
    resid = equilibrium_residual(model, x, F)
    solver = SymmetricSolver(backend) if solver is None else solver
    n = model.n_free
    report(progress, "response", 0, 3, step="assembling E_uu, E_uF, E_FF", n_dof=n)
    H, HuF, parts = model.second_derivatives_by_term(x, F)
    HFF = sum(parts.values(), np.zeros((D * D, D * D)))
    if not resid <= tol and not _round_off_forces(model, x, F, H):
        raise ConvergenceError(
            f"linear response asked at a state that is not an equilibrium: residual max|∂E/∂u|/"
            f"(μ_max·max|F − I|) = {resid:.3g} > {tol:g}; relax it first (minimize_newton) — "
            f"the response of an unrelaxed state is no modulus")
    A = model.area
    zero = {}
    direct = None  # C of the unshifted direct solve, kept if the zero-mode test diverts from it
    try:
        report(progress, "response", 1, 3, step=f"factorising E_uu ({solver.backend})", n_dof=n)
        solve = solver.factor(H)
        report(progress, "response", 2, 3, step="solving for the non-affine field", n_dof=n)
        Y = solve(HuF)  # (n_free, D²)
        if not np.all(np.isfinite(Y)):
            raise NotPositiveDefinite("non-finite solution")
        direct = (HFF - HuF.T @ Y) / A
        _refuse_zero_mode_solution(H, Y)
        C4 = direct
    except NotPositiveDefinite as exc:
        try:
            C4, Y, zero = _response_with_zero_modes(solver, H, HuF, HFF, A, str(exc))
        except NotRigidError as floppy:
            _refuse_undecidable(direct, HFF, A, exc, floppy)
            raise
    C4 = 0.5 * (C4 + C4.T)
    born = HFF / A
    u_per = model.displacements(-Y[:, _SHEAR])
    report(progress, "response", 3, 3, step="done", n_dof=n)
    wall = time.perf_counter() - t0
    log.info("linear response: %d DOF, %s, G = %.6g pN/μm%s, %.2f s", n, solver.backend,
             C4[_SHEAR, _SHEAR], " (zero modes)" if zero else "", wall)
    return LinearResponse(G=float(C4[_SHEAR, _SHEAR]), G_born=float(born[_SHEAR, _SHEAR]),
                          C=C4.reshape(D, D, D, D), C_born=born.reshape(D, D, D, D),
                          nonaffine_per_strain=u_per, wall_s=wall,
                          backend=solver.backend, n_dof=model.n_free, zero_modes=zero,
                          nonaffine_basis=-Y,
                          C_born_bend=(parts["bend"] / A).reshape(D, D, D, D) if "bend" in parts else None)


#: a direct-solve G above this × the Born term is a modulus, not the round-off of a zero mode
UNDECIDABLE_G = 1e-6


def _refuse_undecidable(direct, HFF, A, diverted, floppy) -> None:
    """NumericalError when the two paths disagree: E_uu factorised without a shift and its
    solution gives a clearly finite G (above UNDECIDABLE_G × the Born term), but its softest
    direction fell below the zero-mode threshold ε and the pseudo-inverse path then found no
    solution (floppy). A zero mode accepted by round-off gives G at round-off; a finite G means
    a soft mode below ε, i.e. an E_uu too ill-conditioned to tell the two apart. Measured: spring
    crosslinks of k = 1e9–1e12 pN/μm on μ = 1 pN filaments, whose springs set the median diagonal
    (ε = 0.1 pN/μm above the softest bending mode 1e-4), were reported floppy with G = 0 while
    G → 0.1606 pN/μm (audit, stop 36). Nothing is reported then."""
    if direct is None:
        return
    D = int(round(np.sqrt(HFF.shape[0])))
    g = float(direct[_SHEAR, _SHEAR])
    born = float(HFF[_SHEAR, _SHEAR]) / A
    if np.isfinite(g) and born > 0 and g > UNDECIDABLE_G * born:
        raise NumericalError(
            f"E_uu is too ill-conditioned to decide whether the network is rigid: its unshifted factor gives "
            f"G = {g:.6g} {'pN/μm' if D == 2 else 'pN/μm²'}, but {diverted}, and the pseudo-inverse path then "
            f"finds no solution (a driven zero mode, i.e. floppy). No modulus "
            "is reported; its stiffnesses span too many decades (e.g. crosslink springs far stiffer than the "
            "filaments, whose limit is pinned crosslinks, or elements far shorter than ℓ_b, as from a polyline "
            "sampled much more finely than the mesh needs)") from floppy


def _refuse_zero_mode_solution(H, Y) -> None:
    """NotPositiveDefinite if a column y of Y = E_uu⁻¹ E_uF lies along a zero mode.

    A factorisation that accepts an exactly singular E_uu (CHOLMOD's simplicial LLᵀ does when
    round-off leaves the pivot of a zero mode slightly positive) returns y with an arbitrary,
    possibly huge, component along the mode. The Rayleigh quotient q = yᵀE_uu y / yᵀy bounds the
    smallest eigenvalue from above and is dominated by it when that component is large, so
    q < ε (:meth:`ShiftPolicy.epsilon <semiflex.solve.linalg.ShiftPolicy.epsilon>`, 1e-10 × the
    median diagonal of E_uu: an eigenvalue the regularised path treats as zero) sends the response
    to :func:`_response_with_zero_modes`. Soft bending modes lie orders of magnitude above
    (≈1e-6 of the median diagonal at ℓ_b = 0.012 μm, measured); one that fell below would only
    take the pseudo-inverse path, which gives the same moduli for a regular E_uu."""
    if Y.size == 0:
        return
    eps = SHIFT.epsilon(H)
    yy = np.einsum("ij,ij->j", Y, Y)
    q = np.einsum("ij,ij->j", Y, H @ Y)
    live = yy > 0
    if np.any(q[live] < eps * yy[live]):
        raise NotPositiveDefinite("the solution lies along a zero mode of E_uu (Rayleigh quotient "
                                  f"{float((q[live] / yy[live]).min()):.3g} < ε = {eps:.3g} pN/μm)")


ZERO_MODE_GTOL = 1e-12   # iteration stops when C changes by ≤ this × the Born term (+ 1e-9 of C)
ZERO_MODE_MAXITER = 100
#: a change of C that stops falling at or below this × the Born term is round-off (measured: 1–4e-12
#: on 2D networks with a few zero modes, 8e-10 on a diluted FCC network with 40, where CG past that
#: floor steps along the zero modes and C drifts off by 190 pN/μm² within a hundred iterations)
ZERO_MODE_FLOOR = 1e-8
#: a residual |E_uF − E_uu Y| / |E_uF| above this where the pseudo-inverse iteration ends: the
#: system has no solution (a driven zero mode); consistent ones end at ≤ 1e-8 (measured: 1e-10 to
#: 6e-9 on the hinged test networks and the Fig. 4.6 full-preset network at L/λ = 1)
ZERO_MODE_INCONSISTENT = 1e-6


def _response_with_zero_modes(solver, H, HuF, HFF, A, why: str):
    """The moduli when E_uu is singular: C = (1/A)[E_FF − E_Fu E_uu⁺ E_uF] with the
    pseudo-inverse.

    A network whose spanning cluster carries a rigid sub-cluster hinged at one pin (it can turn
    about it at no cost), or any other mechanism the cell deformation does not drive, has zero
    modes in E_uu but finite moduli: the elastic energy is bounded below, so the full Hessian is
    positive semidefinite and E_uF lies in the range of E_uu; the minimum over u is reached on
    that range. Y = E_uu⁺ E_uF is computed by conjugate gradients on E_uu Y = E_uF (the four
    columns side by side), preconditioned by one factorisation of E_uu + εI (ε of the shift policy,
    :data:`semiflex.solve.linalg.SHIFT`: 1e-10 × the median diagonal, more if round-off needs it). The preconditioner shares E_uu's eigenvectors, so from Y = 0 every
    iterate stays on the range and the zero modes are never touched; the preconditioned
    spectrum is λ/(λ + ε), clustered at 1 except for the soft modes with λ ≲ ε, which CG
    resolves in about one iteration each. (The iterated Tikhonov step used before,
    Y ← Y + (E_uu + εI)⁻¹(E_uF − E_uu Y), contracts by ε/(λ + ε) per iteration: on the full-preset
    Fig. 4.6 network at L/λ = 1, ℓ_b = 0.001 μm, seed 1, 120 962 DOF, its change of C was still
    6.8e-10 pN/μm after 100 iterations; CG reaches the round-off floor in 4.) The
    iteration stops when C changes by less than
    ZERO_MODE_GTOL × the Born term + 1e-9 × C, or when the change has stopped falling (three
    iterations without halving its smallest value) at a level of at most ZERO_MODE_FLOOR × the
    Born term: that level is the round-off of E_FF − E_Fu Y (measured 1–4e-12 × Born on an
    18 804-DOF network at L/λ = 1, where the first rule alone accepted or refused the same
    converged C by chance; 8e-10 × Born on a diluted FCC network with 40 zero modes); the
    iterate after the smallest change is returned, since past the floor CG steps along the
    zero modes and C drifts. ConvergenceError if neither is reached in ZERO_MODE_MAXITER
    iterations; NotRigidError if the residual |E_uF − E_uu Y| stays above
    ZERO_MODE_INCONSISTENT × |E_uF| at every iterate (a zero mode the deformation drives: no
    solution), ConvergenceError if it fell below that at some iterate and rose again before C
    settled (a consistent system CG could not resolve: ill-conditioned, not floppy). The
    info dict gives the last change and the floor (pN/μm), which bound the error of C. A matrix that is not even semidefinite (an unstable state)
    fails the shifted factorisation, or gives a direction of negative curvature in CG:
    NotRigidError. A network that is floppy as a whole comes out
    with C at round-off (measure_shear then reports G = 0).
    The loop is written out rather than calling scipy.sparse.linalg.cg because it stops on
    the change of C over all four columns together, which scipy's residual test cannot express
    (the residual has its own floor, ~1e-8 of E_uF, set by ε and round-off).
    Returns (C4 (4, 4), Y (n, 4), info dict)."""
    try:
        solve, eps = SHIFT.regularised(lambda t: solver.factor(H, shift=t), H)
    except NotPositiveDefinite as exc:
        raise NotRigidError(
            f"the stiffness matrix E_uu is not positive semidefinite ({exc}; unshifted: {why}): "
            f"the network is unstable at this state, so it has no linear response") from None
    born = float(np.abs(np.diag(HFF)).max() / A) or 1.0
    # one element's E_uF scale, √(E_FF E_uu per node) ~ kℓ (pN): an E_uF below ~1e3 ε of it is
    # round-off — the affine deformation leaves every node balanced (straight lines stretched
    # uniformly, e.g. a phantom lattice of closed central-force lines), nothing drives the zero
    # modes, and Y = 0 exactly; measured relative to |E_uF| itself that round-off read as a
    # residual of 5e6 and the network was called floppy (G = 0 instead of its Born value √2)
    D = max(1, int(round(np.sqrt(HFF.shape[0]))))
    per_node = float(np.abs(np.diag(HFF)).max()) * float(np.abs(H.diagonal()).max()) / max(1.0, H.shape[0] / D)
    if float(np.abs(HuF).max()) <= 1e3 * np.finfo(float).eps * np.sqrt(per_node):
        return HFF / A, np.zeros_like(HuF), {"reason": why, "shift": eps, "iterations": 0, "residual": 0.0,
                                             "last_change": 0.0, "floor": 0.0, "stopped": "E_uF is round-off"}
    Y = np.zeros_like(HuF)
    R = HuF.copy()
    Z = solve(R)
    P = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)
    C = HFF / A
    change = best = least = np.inf
    C_least, Y_least = C, Y
    stale, stopped = 0, "change below tolerance"
    scale_uF = float(np.abs(HuF).max()) or 1.0
    res_min = np.inf  # the smallest true residual |E_uF − E_uu Y| / |E_uF| of any iterate
    for it in range(1, ZERO_MODE_MAXITER + 1):
        HP = H @ P
        pHp = np.einsum("ij,ij->j", P, HP)
        pp = np.einsum("ij,ij->j", P, P)
        if np.any(pHp < -SHIFT.negligible * SHIFT.scale(H) * pp):
            raise NotRigidError("E_uu has a direction of negative curvature (conjugate gradients on "
                                f"the singular system, unshifted: {why}): the network is unstable at "
                                "this state, so it has no linear response")
        live = (pHp > 0) & (rz > 0)
        alpha = np.where(live, rz / np.where(live, pHp, 1.0), 0.0)
        Y = Y + P * alpha
        R = R - HP * alpha
        Z = solve(R)
        rz_new = np.einsum("ij,ij->j", R, Z)
        beta = np.where(live, rz_new / np.where(live, rz, 1.0), 0.0)
        P = Z + P * beta
        rz = rz_new
        C_new = (HFF - HuF.T @ Y) / A
        if not np.all(np.isfinite(C_new)):
            raise NotRigidError("the regularised solve of E_uu gave NaN/inf: no linear response")
        change = float(np.abs(C_new - C).max())
        C = C_new
        res_min = min(res_min, float(np.abs(HuF - H @ Y).max()) / scale_uF)
        if change <= ZERO_MODE_GTOL * born + 1e-9 * float(np.abs(C).max()):
            break
        if change <= least:  # the iterate after the smallest change: the answer at the floor
            least, C_least, Y_least = change, C, Y
        if change < 0.5 * best:
            best, stale = change, 0
        else:
            stale += 1
        if stale >= 3 and best <= ZERO_MODE_FLOOR * born:
            # past the floor CG loses orthogonality and wanders off (measured: the Fig. 4.2
            # composite at L/λ = 1 settles to 1e-12 pN/μm in 10 iterations, then drifts by 4e-6
            # of G over the next three): return the iterate at the smallest change
            stopped = "round-off floor"
            C, Y, change = C_least, Y_least, least
            break
    else:
        it = None
    res = float(np.abs(HuF - H @ Y).max() / scale_uF)
    if res > ZERO_MODE_INCONSISTENT and res_min <= ZERO_MODE_INCONSISTENT:
        # an earlier iterate solved the system: it is consistent (no driven zero mode, the network
        # is not floppy), but CG lost it again before C settled. Measured on a rigid Mikado network
        # meshed with 32 elements per crosslink span (42 412 DOF, elements down to 1e-4 μm, E_uu's
        # diagonal from 11 to 7.8e8 pN/μm, soft bending modes at 2ε): the residual fell to 3e-7 in
        # four iterations, C still changed by 2e-3 of itself, and the iterates then diverged.
        raise ConvergenceError(
            f"E_uu has zero modes ({why}) and is too ill-conditioned for the pseudo-inverse iteration: the system "
            f"is consistent (residual {res_min:.2g} of |E_uF| at its best iterate, so the network is not floppy), "
            f"but C did not settle (last change {change:.2g} pN/μm, smallest {least:.2g}). No modulus reported; "
            "a mesh without elements much shorter than ℓ_b (the default discretisation) conditions E_uu better")
    if res > ZERO_MODE_INCONSISTENT:
        # E_uF has a component along a zero mode: the cell deformation drives a mechanism, the
        # energy is unbounded below along it and there is no minimum to respond with (CG then
        # either diverges or stalls with alpha = 0 on a direction of zero curvature)
        raise NotRigidError(
            f"E_uu has zero modes ({why}) that the cell deformation drives: E_uu Y = E_uF has no solution "
            f"(residual {res:.2g} of |E_uF| after the pseudo-inverse iteration), so the network is floppy "
            "under this deformation and has no linear response")
    if it is None:
        raise ConvergenceError(
            f"E_uu has zero modes ({why}) and the pseudo-inverse iteration (preconditioned CG) did not settle: C still "
            f"changed by {change:.2g} pN/μm after {ZERO_MODE_MAXITER} iterations (residual {res:.2g}); "
            "no modulus reported")
    return C, Y, {"reason": why, "shift": eps, "iterations": it, "residual": res, "last_change": change,
                  "floor": min(best, change), "stopped": stopped}
