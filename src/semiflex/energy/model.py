"""The energy model: sums its terms over the flat degree-of-freedom vector.

DOFs are the non-affine node displacements u (μm), flattened node-major
(u_0x, u_0y, [u_0z,] u_1x, …), with the D global translation modes removed by pinning one
node (``pinned``). The cell deformation F (D×D) is an explicit argument, so E(u, F) and
all its first and second derivatives in u and F are available:

* ``gradient`` → ∂E/∂u (n_free,) and ∂E/∂F (D, D)
* ``hessian``  → E_uu (sparse CSR, n_free²) assembled into a pattern fixed per topology
* ``mixed``    → E_uF (n_free, D²) and E_FF (D², D²), F flattened row-major (F00, F01, …)

Nothing here assumes two dimensions: D is the last axis of the terms' ``d0`` (2 for the
planar networks of the dissertation, 3 for a network in a periodic cube), and the model needs
of its network only ``n_nodes``, ``box`` (``area`` in 2D, ``volume`` in 3D: the measure the
moduli are per), ``species`` (for the partition) and ``filament_nodes`` (the default pinned
node). Energies in pN·μm; forces in pN.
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
    """Fixed sparsity pattern of E_uu on the free DOFs, built once per topology.

    The CSR pattern is that of the distinct node-pair blocks (D×D) of all elements. Assembly
    is one ``np.bincount`` per term: ``csr_slots`` sends every entry of the term's element
    Hessians, in the (e, m, a, b, n) layout :meth:`EnergyModel._element_blocks` produces,
    straight to its place in the CSR data (entries of the pinned node → trash slots ≥
    ``nnz``, cut off after summing). ``mixed_slots`` does the same for E_uF: entry
    (e, m, a, j) → D²·dof + j.
    """

    csr_slots: tuple  # per term: (n_el*m*D*D*m,) int64 index into CSR data; pinned → ≥ nnz
    mixed_slots: tuple  # per term: (n_el*m*D*D²,) int64 index into flat E_uF; pinned → D²*n_free + j
    nnz: int
    n_slots: int  # length of the scatter target: nnz + the trash slots
    indptr: np.ndarray
    indices: np.ndarray


class EnergyModel:
    """E(u, F) of a network: stretching, bending and (for spring networks) crosslinks.

    Parameters
    ----------
    network : the :class:`~semiflex.network.Network`.
    terms : energy terms (default :func:`network_terms`).
    pinned : node whose displacement is fixed to 0 (removes the D translation modes);
        default the first node of the first filament.

    ``dim`` (D) is taken from the terms; ``area`` is the box's area (2D, μm²) or volume (3D,
    μm³), the measure every modulus is per.
    """

    def __init__(self, network, terms: list[Term] | None = None, pinned: int | None = None):
        self.network = network
        self.terms = tuple(network_terms(network) if terms is None else terms)
        dims = {int(t.d0.shape[2]) for t in self.terms}
        if len(dims) > 1:
            raise InputError(f"energy terms of different dimensions {sorted(dims)}")
        D = self.dim = dims.pop() if dims else 2
        n = network.n_nodes
        self.pinned = int(network.filament_nodes[0] if pinned is None else pinned)
        if not 0 <= self.pinned < n:
            raise InputError(f"pinned node {pinned} does not exist")
        dof_map = np.arange(D * n, dtype=np.int64)
        dof_map[D * self.pinned: D * self.pinned + D] = -1
        dof_map[D * self.pinned + D:] -= D
        self.dof_map = dof_map
        self.dof_map.flags.writeable = False
        self.n_free = D * n - D
        if getattr(network.box, "dim", D) != D:
            raise InputError(f"the terms' bond vectors are {D}D but the box is {network.box.dim}D")
        self.area = network.box.measure

    # ---------------------------------------------------------------- DOF helpers
    def displacements(self, x: np.ndarray) -> np.ndarray:
        """(n_nodes, D) displacements from the flat free DOF vector x (n_free,)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_free,):
            raise InputError(f"DOF vector must have shape ({self.n_free},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise NumericalError("displacements contain NaN/inf (stage: DOF vector given to the energy)")
        u = np.zeros(self.dim * self.network.n_nodes)
        u[self.dof_map >= 0] = x
        return u.reshape(-1, self.dim)

    def flatten(self, u: np.ndarray) -> np.ndarray:
        """Free DOF vector of node displacements u (n_nodes, D) (pinned node's u dropped)."""
        return np.asarray(u, float).reshape(-1)[self.dof_map >= 0]

    def zeros(self) -> np.ndarray:
        return np.zeros(self.n_free)

    def _check_F(self, F) -> np.ndarray:
        F = np.asarray(F, dtype=float)
        D = self.dim
        if F.shape != (D, D) or not np.all(np.isfinite(F)):
            raise InputError(f"deformation F must be a finite {D}×{D} matrix, got {F!r}")
        return F

    def bond_vectors(self, term: Term, u: np.ndarray, F: np.ndarray) -> np.ndarray:
        """d[e, v] = F·d0[e, v] + Σ_m W[e, v, m] u[nodes[e, m]]  (n_el, V, D)."""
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

    @staticmethod
    def term_totals(grouped: dict) -> dict[str, float]:
        """{term: total} from :meth:`group_totals` (or :meth:`partition`): the species split summed."""
        return {k: (sum(v.values()) if isinstance(v, dict) else v) for k, v in grouped.items()}

    def value_and_gradient(self, x, F) -> tuple[float, np.ndarray]:
        """E and ∂E/∂x (n_free,) — the pair L-BFGS-B needs."""
        E, g, _ = self._value_gradients(x, F, with_F=False)
        return E, g

    def value_gradient_F(self, x, F) -> tuple[float, np.ndarray, np.ndarray]:
        """E, ∂E/∂x (n_free,) and ∂E/∂F (D, D) from one evaluation of every term's law."""
        return self._value_gradients(x, F, with_F=True)

    def value_gradient_shear(self, x, F) -> tuple[float, np.ndarray, float]:
        """E, ∂E/∂x (n_free,) and ∂E/∂F_xy (pN·μm; for simple shear F = F0 + γ e_x e_yᵀ this is
        ∂E/∂γ) from one evaluation of every term's law: what stress control needs per step."""
        return self._value_gradients(x, F, with_F="shear")

    def _value_gradients(self, x, F, with_F):
        F = self._check_F(F)
        u = self.displacements(x)
        E = 0.0
        D = self.dim
        g = np.zeros(D * self.network.n_nodes)
        gF = np.zeros((D, D))
        dEdg = 0.0
        for t in self.terms:
            e, ge, _ = t.law(self.bond_vectors(t, u, F), order=1)
            E += e.sum()
            gn = np.einsum("evm,evk->emk", t.weights, ge)
            idx = D * t.nodes[:, :, None] + np.arange(D)
            g += np.bincount(idx.ravel(), weights=gn.ravel(), minlength=g.size)
            if with_F == "shear":
                dEdg += float(np.einsum("ev,ev->", ge[..., 0], t.d0[..., 1]))
            elif with_F:
                gF += np.einsum("eva,evb->ab", ge, t.d0)
        if not np.isfinite(E) or not np.all(np.isfinite(g)) or not np.isfinite(dEdg):
            raise NumericalError("energy or gradient is NaN/inf (stage: energy evaluation); "
                                 "a segment may have collapsed to zero length")
        if with_F == "shear":
            return float(E), g[self.dof_map >= 0], dEdg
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
        """∂E/∂F (D, D), pN·μm; for simple shear ∂E/∂γ = ∂E/∂F01 (the shear force × height)."""
        F = self._check_F(F)
        u = self.displacements(x)
        gF = np.zeros((self.dim, self.dim))
        for t in self.terms:
            _, ge, _ = t.law(self.bond_vectors(t, u, F), order=1)
            gF += np.einsum("eva,evb->ab", ge, t.d0)
        return gF

    @cached_property
    def _patterns(self) -> _Pattern:
        """The fixed pattern of E_uu: distinct node-pair blocks of all elements, the pinned
        node's row and column dropped, and the scatter maps of every term into it."""
        N = self.network.n_nodes
        D = self.dim
        nmap = np.arange(N, dtype=np.int64)
        nmap[self.pinned] = -1
        nmap[self.pinned + 1:] -= 1
        Nf = N - 1
        keys = []
        for t in self.terms:
            bn = nmap[t.nodes]
            k = bn[:, :, None] * Nf + bn[:, None, :]
            k[(bn[:, :, None] < 0) | (bn[:, None, :] < 0)] = -1
            keys.append(k.ravel())
        allk = np.concatenate(keys)
        order = np.argsort(allk)
        sk = allk[order]
        new = np.empty(sk.size, bool)
        new[:1] = True
        new[1:] = sk[1:] != sk[:-1]
        n_invalid = int(np.searchsorted(sk, 0))  # the −1 keys sort first
        new[:n_invalid] = False
        ukey = sk[new]
        nb = ukey.size
        bslot = np.empty(allk.size, np.int64)
        bslot[order] = np.cumsum(new) - 1
        bslot[order[:n_invalid]] = nb  # trash block
        brow = ukey // Nf
        nbr = np.bincount(brow, minlength=Nf)  # blocks per block row
        bindptr = np.concatenate([[0], np.cumsum(nbr)])
        # CSR layout of D×D blocks with sorted block columns: row D r + a holds, block by block,
        # columns (D c, …, D c + D − 1), so entry (a, b) of block s in block row r sits at
        #     D s + D (D − 1) bindptr[r] + D a nbr[r] + b
        nnz = D * D * nb
        base = D * np.arange(nb, dtype=np.int64) + D * (D - 1) * bindptr[brow]
        ab = np.arange(D)
        itype = np.int32 if D * Nf < 2**31 else np.int64
        csr = sp.bsr_matrix((np.ones((nb, D, D)), (ukey % Nf).astype(itype), bindptr.astype(itype)),
                            shape=(D * Nf, D * Nf)).tocsr()  # scipy C++: the CSR pattern
        indptr, indices = csr.indptr, csr.indices
        # an entry of the pinned node goes to a trash slot ≥ nnz
        base = np.append(base, nnz)
        rowoff = np.append(D * nbr, 0)[nmap]  # per node: D nbr of its block row (pinned: 0)
        csr_slots, mixed_slots, start = [], [], 0
        D2 = D * D
        dof4 = np.where(self.dof_map >= 0, D2 * self.dof_map, D2 * self.n_free)
        for t, k in zip(self.terms, keys):
            e, m = t.nodes.shape
            sl = bslot[start:start + k.size].reshape(e, m, m)
            start += k.size
            # layout (e, m, a, b, n) of _element_blocks
            off = rowoff[t.nodes][:, :, None, None] * ab[:, None] + ab  # (e, m, a, b)
            csr_slots.append(np.add(base[sl][:, :, None, None, :], off[..., None]).ravel())
            d4 = dof4[D * t.nodes[:, :, None] + ab]  # (e, m, a); pinned → D² n_free
            mixed_slots.append((d4[..., None] + np.arange(D2)).ravel())
        n_slots = nnz + D * (D - 1) * int(nbr.max(initial=0)) + D  # above every trash slot
        return _Pattern(tuple(csr_slots), tuple(mixed_slots), nnz, n_slots, indptr, indices)

    def _local(self, t: Term, u, F):
        d = self.bond_vectors(t, u, F)
        e, ge, K = t.law(d, order=2)
        return e, ge, K

    def hessian(self, x, F) -> sp.csr_matrix:
        """E_uu on the free DOFs as a CSR matrix (sorted indices, no duplicates): every
        element-Hessian entry summed straight into the CSR data of the fixed pattern of this
        topology (one ``np.bincount`` per term)."""
        F = self._check_F(F)
        u = self.displacements(x)
        return self._hessian_from([self._local(t, u, F)[2] for t in self.terms])

    @staticmethod
    def _element_blocks(t: Term, K: np.ndarray) -> np.ndarray:
        """Node-block Hessians Wᵀ K W of every element of term t, laid out (e, m, a, b, n)
        (row node, row component, column component, column node), contiguous.
        Two batched matmuls (measured 2× faster than the equivalent einsum)."""
        e, V, m = t.weights.shape
        D = t.d0.shape[2]
        WK = np.matmul(t.weights.transpose(0, 2, 1), K.reshape(e, V, D * D * V))  # (e, m, (a w b))
        WK = WK.reshape(e, m, D, V, D).transpose(0, 1, 2, 4, 3).reshape(e, D * D * m, V)
        return np.matmul(WK, t.weights)  # (e, (m a b), n)

    def _hessian_from(self, Ks):
        pat = self._patterns
        data = np.zeros(pat.n_slots)
        for t, K, slot in zip(self.terms, Ks, pat.csr_slots):
            data += np.bincount(slot, weights=self._element_blocks(t, K).ravel(), minlength=pat.n_slots)
        data = data[:pat.nnz]
        if not np.all(np.isfinite(data)):
            raise NumericalError("Hessian has NaN/inf entries (stage: Hessian assembly)")
        out = sp.csr_matrix((data, pat.indices, pat.indptr), shape=(self.n_free, self.n_free))
        out.has_sorted_indices = True
        return out

    def mixed(self, x, F) -> tuple[np.ndarray, np.ndarray]:
        """E_uF (n_free, D²) and E_FF (D², D²) with F flattened row-major."""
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
        pat = self._patterns
        D = self.dim
        D2 = D * D
        n4 = D2 * self.n_free
        HuF = np.zeros(n4 + D2)  # + the pinned node's trash slots
        HFF = np.zeros((D, D, D, D))
        for t, K, slot in zip(self.terms, Ks, pat.mixed_slots):
            e, V, m = t.weights.shape
            # ∂d[e,w,c]/∂F[c',b] = δ_cc' d0[e,w,b]:  KF[e, v, a, c, b] = Σ_w K[e,v,a,w,c] d0[e,w,b]
            Kr = K.reshape(e, D * V, V, D).transpose(0, 1, 3, 2).reshape(e, D2 * V, V)
            KF = np.matmul(Kr, t.d0).reshape(e, V, D2 * D)  # (e, v, (a c b))
            loc = np.matmul(t.weights.transpose(0, 2, 1), KF)  # (e, m, (a c b))
            HuF += np.bincount(slot, weights=loc.ravel(), minlength=n4 + D2)
            # E_FF[a,b,c,d] = Σ_{e,v} d0[e,v,b] KF[e,v,a,c,d]
            HFF += np.tensordot(t.d0, KF.reshape(e, V, D, D, D), axes=([0, 1], [0, 1])).transpose(1, 0, 2, 3)
        return HuF[:n4].reshape(self.n_free, D2), HFF.reshape(D2, D2)
