"""Free-draining viscous drag on the filament nodes (the missing force of Sec. 7.2).

Each filament segment of length ℓ_s and unit tangent t moves through a solvent of viscosity
η. Slender-body theory gives the drag per unit length of a rod of length L and diameter b
(Tirado & García de la Torre 1979–80; Howard, *Mechanics of Motor Proteins*, 2001,
Table 6.1; ln(L/b) ≫ 1):

    ζ⊥ = 4πη / (ln(L/b) + 0.84),        ζ∥ = 2πη / (ln(L/b) − 0.20)          (pN·s/μm²)

with η in pN·s/μm² (1 Pa·s = 1 pN·s/μm²; water 1e-3). Free draining means no hydrodynamic
interaction between segments: half of each segment's drag tensor

    ℓ_s/2 · (ζ∥ t tᵀ + ζ⊥ (I − t tᵀ))

goes to each of its two end nodes, so the drag matrix D (pN·s/μm) is block diagonal with
one symmetric positive definite D×D block per node (D = 2 or 3). The tangents are those of the
reference state (small deformations). The drag acts on the velocity of a node relative to
the affinely sheared solvent, ṙ − γ̇ y e_x; in the non-affine coordinates u of
:mod:`semiflex.energy.model` (r = F·X + u) this is u̇ − γ̇ u_y e_x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from semiflex import limits
from semiflex.errors import InputError

__all__ = ["Drag", "drag_matrix", "WATER_VISCOSITY"]

WATER_VISCOSITY = 1.0e-3  # pN·s/μm² (= Pa·s) at 20 °C


def _positive(name, v) -> float:
    v = float(v)
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive number, got {v!r}")
    return v


@dataclass(frozen=True)
class Drag:
    """Drag coefficients per unit filament length, pN·s/μm².

    zeta_perp : ζ⊥, motion perpendicular to the filament.
    zeta_par : ζ∥, motion along it (ζ⊥/2 for a very slender rod; ``zeta_par = zeta_perp``
        gives isotropic drag).
    """

    zeta_perp: float
    zeta_par: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "zeta_perp", limits.check("friction", self.zeta_perp, "drag zeta_perp"))
        object.__setattr__(self, "zeta_par", limits.check("friction", self.zeta_par, "drag zeta_par"))

    @classmethod
    def slender_body(cls, eta: float = WATER_VISCOSITY, diameter: float = 0.007,
                     length: float = 2.0) -> "Drag":
        """Slender-body drag of a rod of ``length`` L and ``diameter`` b (μm) in a solvent of
        viscosity ``eta`` (pN·s/μm²). Defaults: F-actin (b = 7 nm) of L = 2 μm in water."""
        eta = limits.check("viscosity", eta, "viscosity eta (pN·s/μm²)")
        b = _positive("filament diameter (μm)", diameter)
        L = _positive("filament length (μm)", length)
        if L / b < 10:
            raise InputError(f"slender-body drag needs L/b ≥ 10 (got L = {L} μm, b = {b} μm)")
        lg = np.log(L / b)
        return cls(zeta_perp=4 * np.pi * eta / (lg + 0.84), zeta_par=2 * np.pi * eta / (lg - 0.20))

    def to_dict(self) -> dict:
        return {"zeta_perp": self.zeta_perp, "zeta_par": self.zeta_par}


def drag_matrix(model, drag: Drag) -> sp.csr_matrix:
    """Block-diagonal drag matrix D (n_free, n_free), pN·s/μm, of a model's free DOFs.

    The segments are the elements of the model's stretching term (``name == "stretch"``,
    nodes (n, 2), reference vectors d0 (n, 1, D)); every node of a load-bearing filament
    belongs to at least one, so D is positive definite on the free DOFs.
    """
    st = [t for t in model.terms if t.name == "stretch"]
    if len(st) != 1:
        raise InputError("drag needs exactly one stretching term (the filament segments)")
    t = st[0]
    d0 = t.d0[:, 0, :]
    dim = d0.shape[1]
    ell = np.hypot.reduce(d0, axis=1)  # in 2D exactly np.hypot(x, y)
    tt = d0 / ell[:, None]
    P = tt[:, :, None] * tt[:, None, :]  # (n, D, D) t tᵀ
    blk = 0.5 * ell[:, None, None] * (drag.zeta_par * P + drag.zeta_perp * (np.eye(dim) - P))
    n_nodes = model.network.n_nodes
    B = np.zeros((n_nodes, dim, dim))
    for j in range(2):
        np.add.at(B, t.nodes[:, j], blk)
    tr = np.trace(B, axis1=1, axis2=2)
    if np.any(tr <= 0):
        # a node outside every segment (possible only in hand-made models) would have no drag
        lonely = np.nonzero(tr <= 0)[0]
        keep = model.dof_map[dim * lonely] >= 0
        if np.any(keep):
            raise InputError(f"nodes {lonely[keep][:5].tolist()} belong to no segment and would have no drag")
    ar = np.arange(dim)
    rows = dim * np.arange(n_nodes)[:, None, None] + ar[None, :, None] + 0 * ar[None, None, :]
    cols = dim * np.arange(n_nodes)[:, None, None] + ar[None, None, :] + 0 * ar[None, :, None]
    r = model.dof_map[rows.ravel()]
    c = model.dof_map[cols.ravel()]
    ok = (r >= 0) & (c >= 0)
    D = sp.csr_matrix((B.ravel()[ok], (r[ok], c[ok])), shape=(model.n_free, model.n_free))
    D.sum_duplicates()
    return D
