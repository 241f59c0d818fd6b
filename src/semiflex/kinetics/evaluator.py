"""Fast energy and gradient of a spring-crosslinked network with mutable bond states.

The kinetic simulations evaluate the gradient once or twice per event, tens of thousands
of times. :class:`SpringEnergy` evaluates exactly the same energy as
:class:`~semiflex.energy.model.EnergyModel` with the network's terms (stretching, bending
and crosslink springs), but

* maps the free DOFs to all bond vectors with one precomputed sparse matrix (the linear map
  d = F·d0 + W·u of every element, docs/architecture.md) instead of per-call gathers and einsums, and
  scatters the gradient back with its transpose;
* keeps the crosslink states *mutable*: ``active`` (bonded or open) and the reference
  vectors ``r0`` of the springs (a spring rebound at a deformed state gets r0 such that its
  force is zero there, r0 = −F⁻¹ W·u);
* returns ∂E/∂γ for simple shear F = F0 + γ e_x e_yᵀ alongside ∂E/∂x (stress control).

:meth:`model` builds the equivalent :class:`EnergyModel` (a new frozen
:class:`~semiflex.energy.terms.CrosslinkSpring` via ``dataclasses.replace``) for Hessian
assembly, so the two can never disagree on the physics (tested to roundoff).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, CrosslinkSpring, HookeanStretch
from semiflex.errors import InputError, NumericalError

__all__ = ["SpringEnergy", "Evaluation", "dot", "affine"]


def dot(a, b) -> float:
    """Σ a·b without BLAS. numpy's OpenBLAS threads dot products of > 10⁴ elements; next to
    CHOLMOD's own BLAS threads on a busy machine that costs milliseconds per call."""
    return float(np.einsum("i,i->", np.ravel(a), np.ravel(b)))


def affine(F, v) -> np.ndarray:
    """F·v for an (n, 2) array of vectors v (row-wise, without BLAS)."""
    out = np.empty_like(v, dtype=float)
    out[:, 0] = F[0, 0] * v[:, 0] + F[0, 1] * v[:, 1]
    out[:, 1] = F[1, 0] * v[:, 0] + F[1, 1] * v[:, 1]
    return out


def _add_affine(out, F, v) -> None:
    """out += F·v row-wise for (n, 2) arrays, in place. Simple shear F = I + γ e_x e_yᵀ (the
    stress-controlled state) skips the zero and unit entries; the sums are the same numbers."""
    if F[1, 0] == 0.0 and F[0, 0] == 1.0 and F[1, 1] == 1.0:
        out[:, 0] += v[:, 0] + F[0, 1] * v[:, 1]
        out[:, 1] += v[:, 1]
    else:
        out += affine(F, v)


@dataclass(frozen=True)
class Evaluation:
    """One evaluation. Energies pN·μm, forces pN.

    energy : total elastic energy; parts : {"stretch", "bend", "crosslink"} totals;
    grad : ∂E/∂x (n_free,); dE_dgamma : ∂E/∂γ (pN·μm); r : (n_xl, 2) spring vectors
    (μm, zero-length springs: force = k·r on the second end, pointing to the first; an open
    site still has a geometric r).
    """

    energy: float
    parts: dict
    grad: np.ndarray
    dE_dgamma: float
    r: np.ndarray


def _operator(term, dof_map, n_free) -> sp.csr_matrix:
    """Sparse (n_el·V·2, n_free) matrix B with (B x) reshaped (n_el, V, 2) = Σ_m W u[nodes]."""
    n, V, m = term.weights.shape
    e = np.arange(n)[:, None, None, None]
    v = np.arange(V)[None, :, None, None]
    a = np.arange(2)[None, None, None, :]
    rows = ((e * V + v) * 2 + a) + 0 * np.arange(m)[None, None, :, None]
    cols = dof_map[2 * term.nodes[:, None, :, None] + a]
    cols = np.broadcast_to(cols, (n, V, m, 2))
    vals = np.broadcast_to(term.weights[:, :, :, None], (n, V, m, 2))
    keep = (cols >= 0) & (vals != 0)
    B = sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(n * V * 2, n_free))
    B.sum_duplicates()
    return B


class SpringEnergy:
    """Energy of a spring network with bond states.

    Parameters
    ----------
    model : the reference :class:`EnergyModel` of a ``crosslink_mode == "spring"`` network
        with the default terms (stretch, bend, crosslink).
    active : (n_xl,) initial bond states (default: the model's crosslink term's).
    r0 : (n_xl, 2) initial spring reference vectors (default: the network's xl_r0).
    """

    def __init__(self, model: EnergyModel, active=None, r0=None):
        self.base = model
        self.network = model.network
        if model.network.crosslink_mode != "spring":
            raise InputError("labile crosslinks need a spring-crosslinked network (crosslinks.mode = 'spring')")
        by = {t.name: t for t in model.terms}
        if set(by) - {"stretch", "bend", "crosslink"} or "crosslink" not in by or "stretch" not in by:
            raise InputError(f"SpringEnergy needs stretch/bend/crosslink terms, got {sorted(by)}")
        self.stretch = by["stretch"]
        self.bend = by.get("bend")
        self.xl: CrosslinkSpring = by["crosslink"]
        if not isinstance(self.xl, CrosslinkSpring):
            raise InputError("the crosslink term must be a CrosslinkSpring")
        if model.dim != 2 or self.stretch.d0.shape[1] != 1 or (self.bend is not None and self.bend.d0.shape[1] != 2):
            raise InputError("SpringEnergy needs planar stretch elements (one bond vector) and bending elements (two)")
        # HookeanStretch and Bending have the hand-vectorised laws below (what every stored
        # kinetic result was computed with); any other law of these elements — e.g. the
        # entropic stretch — is evaluated by the term's own law on the same bond vectors
        self._fast_stretch = type(self.stretch) is HookeanStretch
        self._fast_bend = self.bend is not None and type(self.bend) is Bending
        self.n_free = model.n_free
        dm = model.dof_map
        ops = [_operator(self.stretch, dm, self.n_free)]
        d0 = [np.array(self.stretch.d0[:, 0, :])]
        ns = self.stretch.n_elements
        if self._fast_stretch:
            self._L0 = self.stretch.rest_length.copy()
            self._ks = self.stretch.mu / self._L0
        nb = 0
        if self.bend is not None:
            ops.append(_operator(self.bend, dm, self.n_free))
            d0.append(np.ascontiguousarray(self.bend.d0.reshape(-1, 2)))
            if self._fast_bend:
                self._kb = self.bend.stiffness.copy()
                self._th0 = self.bend.theta0.copy()
                self._curved = bool(np.any(self._th0 != 0))
            nb = self.bend.n_elements
        ops.append(_operator(self.xl, dm, self.n_free))
        n = self.xl.n_elements
        d0.append(np.array(self.xl.d0[:, 0, :] if r0 is None else r0, float))
        # one operator and one reference table for every bond vector of every element:
        # rows [stretch (ns) | bend (2 nb) | crosslink (n)], so one product gives all of them
        self._B = sp.vstack(ops, format="csr")
        self._Bt = self._B.T.tocsr()
        self._Bx = ops[-1]
        self._D0 = np.ascontiguousarray(np.concatenate(d0, axis=0))
        self._sl = (slice(0, ns), slice(ns, ns + 2 * nb), slice(ns + 2 * nb, ns + 2 * nb + n))
        self.k = np.array(self.xl.k, float)
        self.active = np.array(self.xl.active if active is None else active, bool).copy()
        self.r0 = self._D0[self._sl[2]]  # a view: rebinding writes r0 in place
        if self.active.shape != (n,) or self.r0.shape != (n, 2):
            raise InputError(f"bond states need shapes ({n},) and ({n}, 2)")

    @property
    def n_sites(self) -> int:
        return int(self.k.size)

    # ------------------------------------------------------------------ state
    def copy_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.active.copy(), self.r0.copy()

    def set_state(self, active, r0) -> None:
        self.active[:] = np.asarray(active, bool)
        self.r0[:] = np.asarray(r0, float)

    def model(self) -> EnergyModel:
        """An EnergyModel with the current bond states (for Hessians and cross-checks)."""
        xl = dataclasses.replace(self.xl, active=self.active.copy(), d0=self.r0[:, None, :].copy())
        terms = [self.stretch] + ([self.bend] if self.bend is not None else []) + [xl]
        return EnergyModel(self.network, terms, pinned=self.base.pinned)

    def reference_model(self) -> EnergyModel:
        """The base model if every spring in it is bonded, else a copy with all bonded
        (the fixed Hessian pattern with every spring's stiffness in it)."""
        if bool(np.all(self.xl.active)):
            return self.base
        xl = dataclasses.replace(self.xl, active=np.ones(self.n_sites, bool))
        terms = [self.stretch] + ([self.bend] if self.bend is not None else []) + [xl]
        return EnergyModel(self.network, terms, pinned=self.base.pinned)

    def spring_jacobian(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Free-DOF indices (≤ 4 per axis) and weights of spring i: r_a = Σ w·x[idx_a] + (F r0)_a.
        Returns (idx (2, 4) with −1 for pinned, w (4,))."""
        nodes = self.xl.nodes[i]
        w = self.xl.weights[i, 0]
        dm = self.base.dof_map
        idx = np.stack([dm[2 * nodes], dm[2 * nodes + 1]])
        return idx, w

    # ------------------------------------------------------------------ evaluation
    def spring_vectors(self, x, F) -> np.ndarray:
        """(n_xl, 2) r = F·r0 + W·u for every site (open ones too)."""
        return (self._Bx @ x).reshape(-1, 2) + affine(np.asarray(F), self.r0)

    def evaluate(self, x, F) -> Evaluation:
        x = np.asarray(x, float)
        F = np.asarray(F, float)
        sl_s, sl_b, sl_x = self._sl
        allv = (self._B @ x).reshape(-1, 2)
        _add_affine(allv, F, self._D0)  # += F·d0, in place
        G = np.empty_like(allv)  # ∂E/∂(bond vector) for every row
        # stretching
        d = allv[sl_s]
        if self._fast_stretch:
            ell = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])  # (np.hypot is ~20× slower)
            ext = ell - self._L0
            Es = 0.5 * dot(self._ks * ext, ext)
            G[sl_s] = (self._ks * ext / ell)[:, None] * d
        else:
            e, ge, _ = self.stretch.law(d[:, None, :], order=1)
            Es = float(e.sum())
            G[sl_s] = ge[:, 0, :]
        # bending, θ = atan2(d1 × d2, d1 · d2)
        Eb = 0.0
        if self.bend is not None and not self._fast_bend:
            e, ge, _ = self.bend.law(allv[sl_b].reshape(-1, 2, 2), order=1)
            Eb = float(e.sum())
            G[sl_b] = ge.reshape(-1, 2)
        elif self.bend is not None:
            db = allv[sl_b].reshape(-1, 4)
            x1, y1, x2, y2 = db[:, 0], db[:, 1], db[:, 2], db[:, 3]
            th = np.arctan2(x1 * y2 - y1 * x2, x1 * x2 + y1 * y2)
            if self._curved:
                th = th - self._th0
                th = th - 2 * np.pi * np.round(th / (2 * np.pi))
            c = self._kb * th
            Eb = 0.5 * dot(c, th)
            c1 = c / (x1 * x1 + y1 * y1)
            c2 = c / (x2 * x2 + y2 * y2)
            gb = G[sl_b].reshape(-1, 4)
            gb[:, 0] = c1 * y1
            gb[:, 1] = -c1 * x1
            gb[:, 2] = -c2 * y2
            gb[:, 3] = c2 * x2
        # crosslink springs
        r = allv[sl_x].copy()
        ka = np.where(self.active, self.k, 0.0)
        gx = ka[:, None] * r
        G[sl_x] = gx
        Ex = 0.5 * dot(gx, r)
        grad = self._Bt @ G.ravel()
        # ∂E/∂γ = Σ over all bond vectors of (∂E/∂d)_x · d0_y (d = F d0 + W u, ∂F/∂γ = e_x e_yᵀ)
        dEdg = dot(G[:, 0], self._D0[:, 1])
        E = Es + Eb + Ex
        if not (np.isfinite(E) and np.isfinite(dot(grad, grad))):  # a NaN/inf anywhere propagates
            raise NumericalError("energy or gradient is NaN/inf (stage: labile-network evaluation)")
        return Evaluation(E, {"stretch": Es, "bend": Eb, "crosslink": Ex}, grad, dEdg, r)
