"""Stress (force) control of Lees–Edwards shear: the shear becomes a degree of freedom.

Sec. 6.2.2 (6.8–6.12): a constant external force F (pN) acts on the top boundary (and −F
on the bottom one) of the periodic cell of height h = L_y. Its work F·d, with d the shear
displacement of the top boundary relative to the bottom one, is subtracted from the
elastic energy,

    Π(u, d) = E(u, F0 + (d/L_y) e_x e_yᵀ) − F·d,                                  (6.8)

and (u, d) is found by minimising Π. d is the dissertation's *pseudo node*: a single
extra degree of freedom in μm, like the node displacements, whose conjugate force is

    ∂Π/∂d = (1/L_y) ∂E/∂γ − F                                                    (6.9–6.12)

(in this code every element — filament segments and crosslink springs alike — stores its
reference vector incl. the periodic image shift, so ∂E/∂γ collects the x-force of every
element weighted by its height, not only of the crosslinks "mapped" across the boundary
as in (6.10–6.11); the variational statement (6.8) is the same). Because the extra DOF is
a length, every component of the gradient is a force in pN and the residual test of
:func:`~semiflex.solve.minimize.minimize_newton` applies unchanged. At equilibrium the
shear stress is σ = (1/A) ∂E/∂γ = F/L_x (pN/μm, a 2D stress) and for small F the strain
is γ = F/(G L_x) with G the linear shear modulus.

:class:`StressControlled` wraps an :class:`~semiflex.energy.model.EnergyModel` and offers
the interface the minimisers use (``zeros``, ``value_and_gradient(x, F0)``,
``hessian(x, F0)``, ``network``, ``area``, ``n_free``, ``displacements``) on the extended
vector x_ext = [x, d]. ``F0`` is the deformation at d = 0 (normally I). The Hessian is the
bordered matrix

    [[ E_uu        E_uγ/L_y   ],
     [ E_γu/L_y    E_γγ/L_y²  ]]

with the border stored dense (explicit zeros kept), so its sparsity pattern — and the
CHOLMOD symbolic analysis — is fixed for a topology.

Switching control mid-run: a strain-controlled state (x, γ) becomes the stress-controlled
state [x, γ L_y]; unloading is stress control with F = 0 (:meth:`with_force`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from semiflex.errors import InputError

_SHEAR = 1  # index of F01 in the row-major flattening of F

__all__ = ["StressControlled", "StressEquilibrium", "stress_equilibrium", "shear_deformation"]


def shear_deformation(F0, gamma: float) -> np.ndarray:
    """F = F0 + γ e_x e_yᵀ (additive, so ∂F/∂γ = e_x e_yᵀ for any F0)."""
    F = np.array(F0, dtype=float, copy=True)
    F[0, 1] += float(gamma)
    return F


class StressControlled:
    """The energy Π(u, d) = E(u, F0 + (d/L_y) e_x e_yᵀ) − F·d of a model under a constant
    shear force ``force`` (pN, total force on the top boundary) with d (μm) as the last DOF.

    Parameters
    ----------
    model : an :class:`~semiflex.energy.model.EnergyModel` (or anything with its interface).
    force : applied shear force F, pN (0 = free boundary, e.g. after unloading).
    """

    def __init__(self, model, force: float = 0.0):
        f = float(force)
        if not np.isfinite(f):
            raise InputError(f"shear force must be finite (pN), got {force!r}")
        self.model = model
        self.force = f
        self.network = model.network
        self.area = model.area
        self.Lx = float(model.network.box.Lx)
        self.Ly = float(model.network.box.Ly)
        self.n_free = int(model.n_free) + 1

    # ------------------------------------------------------------------ DOF helpers
    def _check_F(self, F0) -> np.ndarray:
        """Validate the base deformation F0 (the minimisers call this)."""
        return self.model._check_F(np.eye(self.model.dim) if F0 is None else F0)

    def with_force(self, force: float) -> "StressControlled":
        """The same model under another force (same DOF layout)."""
        return StressControlled(self.model, force)

    def zeros(self) -> np.ndarray:
        return np.zeros(self.n_free)

    def split(self, x_ext) -> tuple[np.ndarray, float]:
        x_ext = np.asarray(x_ext, dtype=float)
        if x_ext.shape != (self.n_free,):
            raise InputError(f"extended DOF vector must have shape ({self.n_free},), got {x_ext.shape}")
        return x_ext[:-1], float(x_ext[-1])

    def join(self, x, d: float) -> np.ndarray:
        """x_ext from node DOFs x and boundary displacement d (μm)."""
        return np.concatenate([np.asarray(x, float), [float(d)]])

    def from_strain(self, x, gamma: float) -> np.ndarray:
        """x_ext of a strain-controlled state (x, γ): d = γ L_y."""
        return self.join(x, float(gamma) * self.Ly)

    def displacement(self, x_ext) -> float:
        """Top-boundary shear displacement d, μm."""
        return self.split(x_ext)[1]

    def gamma(self, x_ext) -> float:
        """Shear strain γ = d / L_y."""
        return self.split(x_ext)[1] / self.Ly

    def deformation(self, x_ext, F0=None) -> np.ndarray:
        F0 = np.eye(self.model.dim) if F0 is None else F0
        return shear_deformation(F0, self.gamma(x_ext))

    def displacements(self, x_ext) -> np.ndarray:
        """(n_nodes, 2) non-affine node displacements."""
        return self.model.displacements(self.split(x_ext)[0])

    # ------------------------------------------------------------------ evaluation
    def elastic_energy(self, x_ext, F0=None) -> float:
        """E(u, F) without the work term, pN·μm."""
        x, _ = self.split(x_ext)
        return self.model.energy(x, self.deformation(x_ext, F0))

    def work(self, x_ext) -> float:
        """Work F·d done by the (constant) load from d = 0, pN·μm."""
        return self.force * self.displacement(x_ext)

    def value_and_gradient(self, x_ext, F0=None) -> tuple[float, np.ndarray]:
        """Π and ∂Π/∂x_ext; the last component is (1/L_y) ∂E/∂γ − F, a force in pN."""
        x, d = self.split(x_ext)
        ev = self.model.evaluate(x, self.deformation(x_ext, F0))
        return self.merit(ev, d), self.extended_gradient(ev)

    # the filter applied to an evaluation of the model at (x, F0 + (d/L_y) e_x e_yᵀ): the one
    # definition of Π and its gradient, for the minimisers (above) and the re-equilibration of
    # the kinetics (which keeps and patches its evaluations between events)
    def merit(self, ev, d: float) -> float:
        """Π = E − F·d, pN·μm."""
        return ev.energy - self.force * float(d)

    def boundary_residual(self, ev) -> float:
        """∂Π/∂d = (1/L_y) ∂E/∂γ − F, pN: the unbalanced force on the top boundary."""
        return ev.dE_dgamma / self.Ly - self.force

    def extended_gradient(self, ev) -> np.ndarray:
        """∂Π/∂x_ext = [∂E/∂x, ∂Π/∂d] (n_free,), pN."""
        return np.concatenate([ev.grad, [self.boundary_residual(ev)]])

    def stress(self, x_ext, F0=None) -> float:
        """Shear stress σ = (1/A) ∂E/∂γ, pN/μm (= F/L_x at equilibrium)."""
        x, _ = self.split(x_ext)
        return self.model.value_gradient_shear(x, self.deformation(x_ext, F0))[2] / self.area

    def hessian(self, x_ext, F0=None) -> sp.csr_matrix:
        """The bordered Hessian (n_free × n_free, CSR, sorted indices, dense border)."""
        x, _ = self.split(x_ext)
        F = self.deformation(x_ext, F0)
        H, EuF, EFF = self.model.second_derivatives(x, F)
        return bordered(H, EuF[:, _SHEAR] / self.Ly, EFF[_SHEAR, _SHEAR] / self.Ly**2)

    def term_energies(self, x_ext, F0=None) -> dict[str, np.ndarray]:
        x, _ = self.split(x_ext)
        return self.model.term_energies(x, self.deformation(x_ext, F0))

    def partition(self, x_ext, F0=None) -> dict:
        x, _ = self.split(x_ext)
        return self.model.partition(x, self.deformation(x_ext, F0))


def bordered(H, b, c: float) -> sp.csr_matrix:
    """[[H, b], [bᵀ, c]] as CSR with the border stored densely (fixed pattern).

    H must be CSR with sorted indices (as EnergyModel.hessian returns)."""
    H = sp.csr_matrix(H)
    if not H.has_sorted_indices:
        H = H.sorted_indices()
    n = H.shape[0]
    b = np.asarray(b, float).reshape(n)
    counts = np.diff(H.indptr)
    rows = np.concatenate([[0], np.cumsum(counts + 1)])  # starts of rows 0..n
    indptr = np.concatenate([rows, [rows[-1] + n + 1]])
    nnz = int(indptr[-1])
    idx_dtype = np.int64 if nnz >= 2**31 else np.int32
    indices = np.empty(nnz, idx_dtype)
    data = np.empty(nnz)
    # row i < n: H's entries (shifted by the i border entries of earlier rows), then column n
    pos_h = np.arange(H.nnz) + np.repeat(np.arange(n), counts)
    indices[pos_h] = H.indices
    data[pos_h] = H.data
    last = rows[1:] - 1
    indices[last] = n
    data[last] = b
    indices[rows[-1]:] = np.arange(n + 1)
    data[rows[-1]:-1] = b
    data[-1] = float(c)
    return sp.csr_matrix((data, indices, indptr), shape=(n + 1, n + 1))


@dataclass(frozen=True)
class StressEquilibrium:
    """Equilibrium under a constant shear force. Lengths μm, forces pN, energies pN·μm."""

    x: np.ndarray = field(repr=False)
    gamma: float
    displacement: float
    force: float
    stress: float
    elastic_energy: float
    work: float
    converged: bool
    residual: float  # largest residual force, pN
    iterations: int
    wall_s: float


def stress_equilibrium(model, force: float, *, F0=None, x0=None, tol: float = 1e-6,
                       **newton_kw) -> StressEquilibrium:
    """Minimise Π(u, d) under the shear force ``force`` (pN) with
    :func:`~semiflex.solve.minimize.minimize_newton` (unchanged). ``x0`` is an extended
    start vector (default zeros). Converged when every residual force (nodes and boundary)
    is below ``tol``·|force| pN; minimize_newton's own scale μ_max·max(|F0 − I|, 1e-8) would
    ask for roundoff-level forces at F0 = I, so ``tol`` is translated into it."""
    from semiflex.solve.minimize import force_scale, minimize_newton

    sc = StressControlled(model, force)
    F0 = np.eye(model.dim) if F0 is None else np.asarray(F0, float)
    fs = force_scale(sc, F0)
    tol_mn = tol if force == 0 else float(np.clip(tol * abs(force) / fs, 1e-15, 0.5))
    r = minimize_newton(sc, F0, sc.zeros() if x0 is None else x0, tol=tol_mn, **newton_kw)
    return StressEquilibrium(
        x=r.x, gamma=sc.gamma(r.x), displacement=sc.displacement(r.x), force=sc.force,
        stress=sc.stress(r.x, F0), elastic_energy=sc.elastic_energy(r.x, F0), work=sc.work(r.x),
        converged=r.converged, residual=r.residual * fs, iterations=r.iterations, wall_s=r.wall_s)
