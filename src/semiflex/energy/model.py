"""The energy model: sums its terms over the flat degree-of-freedom vector.

DOFs are the non-affine node displacements u (μm), flattened node-major
(u_0x, u_0y, u_1x, …), with the two global translation modes removed by pinning one
node (``pinned``). The cell deformation F (2×2) is an explicit argument, so E(u, F) and
all its first and second derivatives in u and F are available:

* ``gradient`` → ∂E/∂u (n_free,) and ∂E/∂F (2, 2)
* ``hessian``  → E_uu (sparse CSR, n_free²) assembled into a pattern fixed per topology
* ``mixed``    → E_uF (n_free, 4) and E_FF (4, 4), F flattened row-major (F00, F01, F10, F11)

Energies in pN·μm; forces in pN.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from semiflex.energy.terms import Term, network_terms
from semiflex.errors import InputError, NumericalError


@dataclass(frozen=True, eq=False)
class _Pattern:
    """Fixed CSR pattern of one term's node-block Hessian on the free DOFs."""

    keep: np.ndarray  # (n_el*(2m)^2,) bool: entry has both DOFs free
    slot: np.ndarray  # (keep.sum(),) CSR data index of each kept entry


class EnergyModel:
    """E(u, F) of a network: stretching, bending and (for spring networks) crosslinks.

    Parameters
    ----------
    network : the :class:`~semiflex.network.Network`.
    terms : energy terms (default :func:`network_terms`).
    pinned : node whose displacement is fixed to 0 (removes the 2 translation modes);
        default the first node of the first filament.
    """

    def __init__(self, network, terms: list[Term] | None = None, pinned: int | None = None):
        self.network = network
        self.terms = tuple(network_terms(network) if terms is None else terms)
        n = network.n_nodes
        self.pinned = int(network.filament_nodes[0] if pinned is None else pinned)
        if not 0 <= self.pinned < n:
            raise InputError(f"pinned node {pinned} does not exist")
        dof_map = np.arange(2 * n, dtype=np.int64)
        dof_map[2 * self.pinned: 2 * self.pinned + 2] = -1
        dof_map[2 * self.pinned + 2:] -= 2
        self.dof_map = dof_map
        self.dof_map.flags.writeable = False
        self.n_free = 2 * n - 2
        self.area = network.box.area

    # ---------------------------------------------------------------- DOF helpers
    def displacements(self, x: np.ndarray) -> np.ndarray:
        """(n_nodes, 2) displacements from the flat free DOF vector x (n_free,)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_free,):
            raise InputError(f"DOF vector must have shape ({self.n_free},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise NumericalError("displacements contain NaN/inf (stage: DOF vector given to the energy)")
        u = np.zeros(2 * self.network.n_nodes)
        u[self.dof_map >= 0] = x
        return u.reshape(-1, 2)

    def flatten(self, u: np.ndarray) -> np.ndarray:
        """Free DOF vector of node displacements u (n_nodes, 2) (pinned node's u dropped)."""
        return np.asarray(u, float).reshape(-1)[self.dof_map >= 0]

    def zeros(self) -> np.ndarray:
        return np.zeros(self.n_free)

    @staticmethod
    def _check_F(F) -> np.ndarray:
        F = np.asarray(F, dtype=float)
        if F.shape != (2, 2) or not np.all(np.isfinite(F)):
            raise InputError(f"deformation F must be a finite 2×2 matrix, got {F!r}")
        return F

    def bond_vectors(self, term: Term, u: np.ndarray, F: np.ndarray) -> np.ndarray:
        """d[e, v] = F·d0[e, v] + Σ_m W[e, v, m] u[nodes[e, m]]  (n_el, V, 2)."""
        du = np.einsum("evm,emk->evk", term.weights, u[term.nodes])
        return np.einsum("ab,evb->eva", F, term.d0) + du

    # ---------------------------------------------------------------- evaluation
    def energy(self, x, F) -> float:
        return float(sum(e.sum() for e in self.term_energies(x, F).values()))

    def term_energies(self, x, F) -> dict[str, np.ndarray]:
        """Per-element energies of every term, keyed by term name (pN·μm)."""
        F = self._check_F(F)
        u = self.displacements(x)
        out = {}
        for t in self.terms:
            e, _, _ = t.law(self.bond_vectors(t, u, F), order=0)
            out[t.name] = e
        return out

    def partition(self, x, F) -> dict:
        """Energy by term and species: {'stretch': {species_name: E}, 'bend': …, 'crosslink': E}."""
        return self.group_totals(self.term_energies(x, F))

    def quadratic_energies(self, x, F, dx, dF) -> dict[str, np.ndarray]:
        """Second-order energy ½ δdᵀ K δd per element of every term for the perturbation
        (dx, dF) about (x, F): the exact harmonic energy partition of linear response."""
        F = self._check_F(F)
        u = self.displacements(x)
        du = self.displacements(dx)
        dF = np.asarray(dF, float)
        out = {}
        for t in self.terms:
            _, _, K = t.law(self.bond_vectors(t, u, F), order=2)
            dd = self.bond_vectors(t, du, dF)
            out[t.name] = 0.5 * np.einsum("eva,evawb,ewb->e", dd, K, dd)
        return out

    def group_totals(self, per_term: dict[str, np.ndarray]) -> dict:
        """Sum per-element energies by term and species (crosslinks: one total)."""
        names = [s.name for s in self.network.species]
        out: dict = {}
        for t in self.terms:
            e = per_term[t.name]
            if t.name == "crosslink":
                out[t.name] = float(e.sum())
            else:
                by = np.bincount(t.group, weights=e, minlength=len(names))
                out[t.name] = {n: float(v) for n, v in zip(names, by)}
        return out

    def value_and_gradient(self, x, F) -> tuple[float, np.ndarray]:
        """E and ∂E/∂x (n_free,) — the pair L-BFGS-B needs."""
        E, g, _ = self._value_gradients(x, F, with_F=False)
        return E, g

    def value_gradient_F(self, x, F) -> tuple[float, np.ndarray, np.ndarray]:
        """E, ∂E/∂x (n_free,) and ∂E/∂F (2, 2) from one evaluation of every term's law."""
        return self._value_gradients(x, F, with_F=True)

    def _value_gradients(self, x, F, with_F: bool):
        F = self._check_F(F)
        u = self.displacements(x)
        E = 0.0
        g = np.zeros(2 * self.network.n_nodes)
        gF = np.zeros((2, 2))
        for t in self.terms:
            e, ge, _ = t.law(self.bond_vectors(t, u, F), order=1)
            E += e.sum()
            gn = np.einsum("evm,evk->emk", t.weights, ge)
            idx = 2 * t.nodes[:, :, None] + np.arange(2)
            g += np.bincount(idx.ravel(), weights=gn.ravel(), minlength=g.size)
            if with_F:
                gF += np.einsum("eva,evb->ab", ge, t.d0)
        if not np.isfinite(E) or not np.all(np.isfinite(g)):
            raise NumericalError("energy or gradient is NaN/inf (stage: energy evaluation); "
                                 "a segment may have collapsed to zero length")
        return float(E), g[self.dof_map >= 0], gF

    def with_terms(self, terms: list[Term]) -> "EnergyModel":
        """A model of the same network and pinned node with new term parameters on the same
        element tables (e.g. changed crosslink states). It shares this model's fixed Hessian
        pattern, so no pattern is rebuilt. The node tables must be unchanged."""
        terms = tuple(terms)
        if len(terms) != len(self.terms) or any(
                a.nodes.shape != b.nodes.shape or not np.array_equal(a.nodes, b.nodes)
                for a, b in zip(terms, self.terms)):
            raise InputError("with_terms needs the same terms on the same element tables (node lists)")
        m = EnergyModel(self.network, list(terms), pinned=self.pinned)
        m.__dict__["_patterns"] = self._patterns  # computed once, here if not yet
        return m

    def gradient_F(self, x, F) -> np.ndarray:
        """∂E/∂F (2, 2), pN·μm; for simple shear ∂E/∂γ = ∂E/∂F01 (the shear force × height)."""
        F = self._check_F(F)
        u = self.displacements(x)
        gF = np.zeros((2, 2))
        for t in self.terms:
            _, ge, _ = t.law(self.bond_vectors(t, u, F), order=1)
            gF += np.einsum("eva,evb->ab", ge, t.d0)
        return gF

    def _element_dofs(self, t: Term):
        """Row and column DOF (−1 if pinned) of every local Hessian entry of term t, flattened
        in (element, m, a, n, b) order."""
        m = t.nodes.shape[1]
        dof = self.dof_map[2 * t.nodes[:, :, None] + np.arange(2)].reshape(t.n_elements, 2 * m)
        r = np.repeat(dof[:, :, None], 2 * m, axis=2).ravel()
        c = np.repeat(dof[:, None, :], 2 * m, axis=1).ravel()
        return r, c

    @cached_property
    def _patterns(self):
        """Fixed CSR pattern of E_uu, built at node-block level (m² keys per element instead
        of (2m)²) and expanded to DOFs analytically; the pinned node's rows/columns dropped.
        Returns (per-term _Pattern, indptr, indices)."""
        N = self.network.n_nodes
        keys = [(t.nodes[:, :, None] * N + t.nodes[:, None, :]).ravel() for t in self.terms]
        allk = np.concatenate(keys)
        order = np.argsort(allk, kind="stable")
        sk = allk[order]
        new = np.empty(sk.size, bool)
        new[:1] = True
        new[1:] = sk[1:] != sk[:-1]
        ukey = sk[new]
        bslot = np.empty(allk.size, np.int64)
        bslot[order] = np.cumsum(new) - 1
        brow = ukey // N
        bcol = ukey % N
        deg = np.bincount(brow, minlength=N)
        bptr = np.concatenate([[0], np.cumsum(deg)])
        # full 2N×2N pattern: row 2i+a holds columns 2j+b for j in the sorted neighbours of i
        nnz_full = 4 * int(bptr[-1])
        # data position of every (block slot, a, b)
        rank = np.arange(ukey.size) - bptr[brow]
        a_ = np.arange(2)[None, :, None]
        b_ = np.arange(2)[None, None, :]
        pos = 4 * bptr[brow][:, None, None] + a_ * 2 * deg[brow][:, None, None] + 2 * rank[:, None, None] + b_
        row_full = 2 * brow[:, None, None] + a_ + 0 * b_
        col_full = 2 * bcol[:, None, None] + b_ + 0 * a_
        rf = np.empty(nnz_full, np.int64)
        cf = np.empty(nnz_full, np.int64)
        rf[pos.ravel()] = row_full.ravel()
        cf[pos.ravel()] = col_full.ravel()
        keep = (self.dof_map[rf] >= 0) & (self.dof_map[cf] >= 0)
        newpos = np.cumsum(keep) - 1
        indices = self.dof_map[cf[keep]]
        indptr = np.concatenate([[0], np.cumsum(np.bincount(self.dof_map[rf[keep]], minlength=self.n_free))])
        pats, start = [], 0
        for t, k in zip(self.terms, keys):
            m = t.nodes.shape[1]
            bs = bslot[start:start + k.size].reshape(t.n_elements, m, m)
            start += k.size
            # local entry (e, m, a, n, b) → full position of block (e, m, n), row a, col b
            p_full = pos[bs][:, :, :, :, :]  # (e, m, n, a, b)
            p_full = np.transpose(p_full, (0, 1, 3, 2, 4)).reshape(-1)  # (e, m, a, n, b)
            ok = keep[p_full]
            pats.append(_Pattern(ok, newpos[p_full[ok]]))
        return pats, indptr.astype(np.int64), indices.astype(np.int32 if self.n_free < 2**31 else np.int64)

    def _local(self, t: Term, u, F):
        d = self.bond_vectors(t, u, F)
        e, ge, K = t.law(d, order=2)
        return e, ge, K

    def hessian(self, x, F) -> sp.csr_matrix:
        """E_uu on the free DOFs as a CSR matrix (sorted indices, no duplicates), values
        refilled into the fixed pattern of this topology with one ``np.bincount``."""
        F = self._check_F(F)
        u = self.displacements(x)
        return self._hessian_from([self._local(t, u, F)[2] for t in self.terms])

    def _hessian_from(self, Ks):
        blocks = []
        for t, K in zip(self.terms, Ks):
            H = np.einsum("evm,evawb,ewn->emanb", t.weights, K, t.weights, optimize=True)
            blocks.append(H.reshape(-1))
        pats, indptr, indices = self._patterns
        data = np.zeros(indices.size)
        for v, pat in zip(blocks, pats):
            data += np.bincount(pat.slot, weights=v[pat.keep], minlength=data.size)
        out = sp.csr_matrix((data, indices, indptr), shape=(self.n_free, self.n_free))
        if not np.all(np.isfinite(data)):
            raise NumericalError("Hessian has NaN/inf entries (stage: Hessian assembly)")
        return out

    def mixed(self, x, F) -> tuple[np.ndarray, np.ndarray]:
        """E_uF (n_free, 4) and E_FF (4, 4) with F flattened row-major."""
        F = self._check_F(F)
        u = self.displacements(x)
        return self._mixed_from([self._local(t, u, F)[2] for t in self.terms])

    def second_derivatives(self, x, F):
        """(E_uu CSR, E_uF, E_FF) with each term's local law evaluated once."""
        F = self._check_F(F)
        u = self.displacements(x)
        Ks = [self._local(t, u, F)[2] for t in self.terms]
        return self._hessian_from(Ks), *self._mixed_from(Ks)

    def _mixed_from(self, Ks):
        HuF = np.zeros((2 * self.network.n_nodes, 4))
        HFF = np.zeros((2, 2, 2, 2))
        for t, K in zip(self.terms, Ks):
            # ∂d[e,w,c]/∂F[c',b] = δ_cc' d0[e,w,b]
            KF = np.einsum("evawc,ewb->evacb", K, t.d0)  # (n, V, 2, 2, 2): (a) × F(c,b)
            loc = np.einsum("evm,evacb->emacb", t.weights, KF).reshape(t.n_elements, t.nodes.shape[1], 2, 4)
            idx = 2 * t.nodes[:, :, None] + np.arange(2)  # (n, m, 2)
            for j in range(4):
                HuF[:, j] += np.bincount(idx.ravel(), weights=loc[..., j].ravel(), minlength=HuF.shape[0])
            HFF += np.einsum("evb,evacd->abcd", t.d0, KF)
        return HuF[self.dof_map >= 0], HFF.reshape(4, 4)
