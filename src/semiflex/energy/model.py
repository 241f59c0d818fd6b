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

First derivatives come from one path, :meth:`EnergyModel.evaluate`: one precomputed sparse
operator B maps the free DOFs to every bond vector of every element (d = F·d0 + B x), each
term's law runs once on its rows, and Bᵀ scatters ∂E/∂d back. Its result, an
:class:`Evaluation`, carries E, the per-term totals, ∂E/∂x, ∂E/∂F and the bond vectors.
Per-element parameters are mutable through :meth:`EnergyModel.set_parameters` (OpenMM's
``setBondParameters`` + ``updateParametersInContext``): labile crosslinks change their
state and rest vector in place, the fixed Hessian pattern and the operator are kept, and
``version`` counts the changes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from typing import Mapping, Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from semiflex.energy.terms import Term, network_terms
from semiflex.errors import InputError, NumericalError


def dot(a, b) -> float:
    """Σ a·b without BLAS. numpy's OpenBLAS threads dot products of > 10⁴ elements; next to
    CHOLMOD's own BLAS threads on a busy machine that costs milliseconds per call."""
    return float(np.einsum("i,i->", np.ravel(a), np.ravel(b)))


def affine(F, v) -> np.ndarray:
    """F·v for an (n, D) array of vectors v (row-wise, without BLAS)."""
    F = np.asarray(F, float)
    v = np.asarray(v, float)
    if v.shape[1] == 2:
        out = np.empty_like(v)
        out[:, 0] = F[0, 0] * v[:, 0] + F[0, 1] * v[:, 1]
        out[:, 1] = F[1, 0] * v[:, 0] + F[1, 1] * v[:, 1]
        return out
    return np.einsum("ab,nb->na", F, v)


def _add_affine(out, F, v) -> None:
    """out += F·v row-wise for (n, D) arrays, in place. In 2D, simple shear F = I + γ e_x e_yᵀ
    (the stress-controlled state) skips the zero and unit entries; the sums are the same."""
    if v.shape[1] == 2 and F[1, 0] == 0.0 and F[0, 0] == 1.0 and F[1, 1] == 1.0:
        out[:, 0] += v[:, 0] + F[0, 1] * v[:, 1]
        out[:, 1] += v[:, 1]
    else:
        out += affine(F, v)


@dataclass(frozen=True)
class Evaluation:
    """One evaluation of E(u, F) and its first derivatives (:meth:`EnergyModel.evaluate`).

    energy : total E, pN·μm. parts : {term name: its total}, pN·μm. grad : ∂E/∂x (n_free,),
    pN. gradient_F : ∂E/∂F (D, D), pN·μm (for simple shear F = F0 + γ e_x e_yᵀ,
    ∂E/∂γ = ``gradient_F[0, 1]``). vectors : {term name: bond vectors (n_el, V, D), μm} at
    this state (for the crosslink springs: r, the spring vector; an open site too).
    """

    energy: float
    parts: Mapping[str, float]
    grad: np.ndarray
    gradient_F: np.ndarray
    vectors: Mapping[str, np.ndarray]

    @property
    def dE_dgamma(self) -> float:
        """∂E/∂F_xy, pN·μm: ∂E/∂γ of simple shear."""
        return float(self.gradient_F[0, 1])


def _total(parts: Mapping[str, np.ndarray], D: int) -> np.ndarray:
    """E_FF (D², D²): the sum of its parts by term (zeros for a model without terms)."""
    out = np.zeros((D * D, D * D))
    for v in parts.values():
        out += v
    return out


@runtime_checkable
class Energy(Protocol):
    """The interface of the energy engine: what the solvers, protocols and integrators call
    on a model (:class:`EnergyModel` is the implementation).

    x (n_free,) are the non-affine DOFs (μm), F (D, D) the cell deformation."""

    dim: int
    n_free: int
    area: float
    dof_map: np.ndarray
    version: int

    def evaluate(self, x, F) -> Evaluation: ...

    def value_and_gradient(self, x, F) -> tuple[float, np.ndarray]: ...

    def hessian(self, x, F) -> sp.csr_matrix: ...

    def mixed(self, x, F) -> tuple[np.ndarray, np.ndarray]: ...

    def second_derivatives(self, x, F) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]: ...

    def second_derivatives_by_term(self, x, F) -> tuple[sp.csr_matrix, np.ndarray, dict]: ...

    def partition(self, x, F) -> dict: ...

    def set_parameters(self, name: str, index=None, **values) -> None: ...


@dataclass(frozen=True, eq=False)
class _Operator:
    """The sparse map from free DOFs to all bond vectors: rows (element, vector, component)
    of every term, stacked term after term; ``slices`` are each term's rows of the (rows/D, D)
    bond-vector table, ``shapes`` its (n_el, V, D)."""

    B: sp.csr_matrix
    Bt: sp.csr_matrix
    slices: tuple
    shapes: tuple


def _term_operator(term, dof_map, n_free, D) -> sp.csr_matrix:
    """Sparse (n_el·V·D, n_free) matrix with (B x) reshaped (n_el, V, D) = Σ_m W u[nodes]."""
    n, V, m = term.weights.shape
    e = np.arange(n)[:, None, None, None]
    v = np.arange(V)[None, :, None, None]
    a = np.arange(D)[None, None, None, :]
    rows = ((e * V + v) * D + a) + 0 * np.arange(m)[None, None, :, None]
    cols = dof_map[D * term.nodes[:, None, :, None] + a]
    cols = np.broadcast_to(cols, (n, V, m, D))
    vals = np.broadcast_to(term.weights[:, :, :, None], (n, V, m, D))
    keep = (cols >= 0) & (vals != 0)
    B = sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(n * V * D, n_free))
    B.sum_duplicates()
    return B


#: fields of a term that define its element tables (fixed: the Hessian pattern and the
#: operator are built from them)
_TABLE_FIELDS = frozenset({"nodes", "weights", "group"})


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
        #: counts the changes of per-element parameters (:meth:`set_parameters`): a
        #: factorisation or cached evaluation made at another version is stale
        self.version = 0

    # ---------------------------------------------------------------- parameters
    def term(self, name: str) -> Term:
        """The (current) term called ``name``."""
        return self.terms[self._term_index(name)]

    @cached_property
    def _names(self) -> dict:
        """{term name: its index} for the names that occur once (set_parameters keeps the order)."""
        names = [t.name for t in self.terms]
        return {n: i for i, n in enumerate(names) if names.count(n) == 1}

    def _term_index(self, name: str) -> int:
        i = self._names.get(name)
        if i is None:
            n = sum(t.name == name for t in self.terms)
            raise InputError(f"the model has {n} terms named {name!r} (terms: {[t.name for t in self.terms]})")
        return i

    def set_parameters(self, name: str, index=None, **values) -> None:
        """Change per-element parameters of the term ``name`` in place (OpenMM's
        ``setBondParameters`` + ``updateParametersInContext``).

        ``values``: parameter fields of the term (e.g. a crosslink spring's ``active`` (n,)
        bool, ``k`` (n,) pN/μm, ``d0`` (n, 1, D) μm, its rest vector); ``index``: the elements
        to change (an int, index array or mask; None: whole arrays of the term's shape). The
        element tables (``nodes``, ``weights``, ``group``) cannot change: the Hessian pattern
        and the bond-vector operator are kept. The term's own checks run on the new values.
        Increments :attr:`version`."""
        i = self._term_index(name)
        t = self.terms[i]
        fields = {f.name for f in dataclasses.fields(t)}
        bad = sorted((set(values) & _TABLE_FIELDS) | (set(values) - fields))
        if bad:
            raise InputError(f"{name}: cannot set {bad} (settable: {sorted(fields - _TABLE_FIELDS)})")
        new = {}
        for key, v in values.items():
            cur = getattr(t, key)
            kind = np.asarray(v).dtype.kind
            if (cur.dtype.kind == "b") != (kind == "b") or kind not in "biuf":
                raise InputError(f"{name}.{key} takes {'bool' if cur.dtype.kind == 'b' else 'real'} values, "
                                 f"got {np.asarray(v).dtype}")
            if kind != "b" and not np.all(np.isfinite(v)):
                raise InputError(f"{name}.{key} must be finite")
            if index is None:
                arr = np.array(v, dtype=cur.dtype)
                if arr.shape != cur.shape:
                    raise InputError(f"{name}.{key} must have shape {cur.shape}, got {arr.shape}")
            else:
                arr = cur.copy()
                arr[index] = v
            new[key] = arr
        t2 = dataclasses.replace(t, **new)
        terms = list(self.terms)
        terms[i] = t2
        self.terms = tuple(terms)
        if "d0" in new and "_D0" in self.__dict__:
            sl = self._ops.slices[i]
            self._D0[sl] = t2.d0.reshape(-1, self.dim)
            if "_D0t" in self.__dict__:
                self._D0t[:, sl] = self._D0[sl].T
        self.version += 1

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

    # ---------------------------------------------------------------- first derivatives
    @cached_property
    def _ops(self) -> _Operator:
        """The bond-vector operator of every term (built once per topology)."""
        D = self.dim
        mats, slices, shapes, start = [], [], [], 0
        for t in self.terms:
            n, V, _ = t.weights.shape
            mats.append(_term_operator(t, self.dof_map, self.n_free, D))
            slices.append(slice(start, start + n * V))
            shapes.append((n, V, D))
            start += n * V
        B = sp.vstack(mats, format="csr") if mats else sp.csr_matrix((0, self.n_free))
        return _Operator(B, B.T.tocsr(), tuple(slices), tuple(shapes))

    @cached_property
    def _D0(self) -> np.ndarray:
        """Every term's reference vectors d0 as one (rows, D) table (rows as in ``_ops``);
        :meth:`set_parameters` keeps it current."""
        if not self.terms:
            return np.zeros((0, self.dim))
        return np.ascontiguousarray(np.concatenate([t.d0.reshape(-1, self.dim) for t in self.terms]))

    @cached_property
    def _D0t(self) -> np.ndarray:
        """The (D, rows) transpose of ``_D0``, contiguous (kept current with it)."""
        return np.ascontiguousarray(self._D0.T)

    def evaluate(self, x, F) -> Evaluation:
        """E, its parts, ∂E/∂x, ∂E/∂F and the bond vectors at (x, F), from one pass: d = F·d0
        + B x for every element, each term's law once (order 1), ∂E/∂x = Bᵀ ∂E/∂d and
        ∂E/∂F = Σ ∂E/∂d ⊗ d0."""
        F = self._check_F(F)
        x = self._check_x(x)
        ops = self._ops
        D0 = self._D0
        D = self.dim
        allv = (ops.B @ x).reshape(-1, D)
        _add_affine(allv, F, D0)  # += F·d0, in place
        G = np.empty_like(allv)  # ∂E/∂(bond vector), every row
        E = 0.0
        parts: dict = {}
        vectors: dict = {}
        for t, sl, shape in zip(self.terms, ops.slices, ops.shapes):
            d = allv[sl].reshape(shape)
            e, ge, _ = t.law(d, order=1)
            tot = float(e.sum())
            E += tot
            parts[t.name] = parts.get(t.name, 0.0) + tot
            G[sl] = ge.reshape(-1, D)
            vectors[t.name] = d
        grad = ops.Bt @ G.ravel()
        # ∂E/∂F[a, b] = Σ G[:, a] D0[:, b]: contiguous columns, dot products without BLAS threads
        Gt = np.ascontiguousarray(G.T)
        D0t = self._D0t
        gF = np.array([[dot(Gt[a], D0t[b]) for b in range(D)] for a in range(D)])
        if not (np.isfinite(E) and np.isfinite(dot(grad, grad)) and np.all(np.isfinite(gF))):
            raise NumericalError("energy or gradient is NaN/inf (stage: energy evaluation); "
                                 "a segment may have collapsed to zero length")
        return Evaluation(float(E), parts, grad, gF, vectors)

    def bond_operator(self, name: str) -> sp.csr_matrix:
        """The sparse (n_el·V·D, n_free) map of the term ``name``: its bond vectors are
        ``(op @ x).reshape(n_el, V, D) + F·d0`` (rows of the model's operator, built once)."""
        i = self._term_index(name)
        sl = self._ops.slices[i]
        D = self.dim
        return self._ops.B[sl.start * D: sl.stop * D]

    def _check_x(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_free,):
            raise InputError(f"DOF vector must have shape ({self.n_free},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise NumericalError("displacements contain NaN/inf (stage: DOF vector given to the energy)")
        return x

    def value_and_gradient(self, x, F) -> tuple[float, np.ndarray]:
        """E and ∂E/∂x (n_free,) — the pair L-BFGS-B needs."""
        ev = self.evaluate(x, F)
        return ev.energy, ev.grad

    def value_gradient_F(self, x, F) -> tuple[float, np.ndarray, np.ndarray]:
        """E, ∂E/∂x (n_free,) and ∂E/∂F (D, D) from one evaluation of every term's law."""
        ev = self.evaluate(x, F)
        return ev.energy, ev.grad, ev.gradient_F

    def value_gradient_shear(self, x, F) -> tuple[float, np.ndarray, float]:
        """E, ∂E/∂x (n_free,) and ∂E/∂F_xy (pN·μm; for simple shear F = F0 + γ e_x e_yᵀ this is
        ∂E/∂γ) from one evaluation of every term's law: what stress control needs per step."""
        ev = self.evaluate(x, F)
        return ev.energy, ev.grad, ev.dE_dgamma

    def with_terms(self, terms: list[Term]) -> "EnergyModel":
        """A model of the same network and pinned node with new term parameters on the same
        element tables (e.g. changed crosslink states). It shares this model's fixed Hessian
        pattern and bond-vector operator, so neither is rebuilt. The element tables (nodes,
        weights) must be unchanged."""
        terms = tuple(terms)
        if len(terms) != len(self.terms) or any(
                a.nodes.shape != b.nodes.shape or not np.array_equal(a.nodes, b.nodes)
                or a.weights.shape != b.weights.shape or not np.array_equal(a.weights, b.weights)
                for a, b in zip(terms, self.terms)):
            raise InputError("with_terms needs the same terms on the same element tables (node lists)")
        m = EnergyModel(self.network, list(terms), pinned=self.pinned)
        m.__dict__["_patterns"] = self._patterns  # computed once, here if not yet
        m.__dict__["_ops"] = self._ops
        return m

    def gradient_F(self, x, F) -> np.ndarray:
        """∂E/∂F (D, D), pN·μm; for simple shear ∂E/∂γ = ∂E/∂F01 (the shear force × height)."""
        return self.evaluate(x, F).gradient_F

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
        HuF, parts = self._mixed_from([self._local(t, u, F)[2] for t in self.terms])
        return HuF, _total(parts, self.dim)

    def second_derivatives(self, x, F):
        """(E_uu CSR, E_uF, E_FF) with each term's local law evaluated once."""
        H, HuF, parts = self.second_derivatives_by_term(x, F)
        return H, HuF, _total(parts, self.dim)

    def second_derivatives_by_term(self, x, F):
        """(E_uu CSR, E_uF, {term name: its part of E_FF (D², D²)}), pN·μm: as
        :meth:`second_derivatives`, with the affine block split by term (terms of one name
        summed) so that the Born modulus of one kind of energy can be read off — the bending
        part of a kinked reference is not a mesh-converged quantity (``LinearResponse``)."""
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
        parts: dict[str, np.ndarray] = {}
        for t, K, slot in zip(self.terms, Ks, pat.mixed_slots):
            e, V, m = t.weights.shape
            # ∂d[e,w,c]/∂F[c',b] = δ_cc' d0[e,w,b]:  KF[e, v, a, c, b] = Σ_w K[e,v,a,w,c] d0[e,w,b]
            Kr = K.reshape(e, D * V, V, D).transpose(0, 1, 3, 2).reshape(e, D2 * V, V)
            KF = np.matmul(Kr, t.d0).reshape(e, V, D2 * D)  # (e, v, (a c b))
            loc = np.matmul(t.weights.transpose(0, 2, 1), KF)  # (e, m, (a c b))
            HuF += np.bincount(slot, weights=loc.ravel(), minlength=n4 + D2)
            # E_FF[a,b,c,d] = Σ_{e,v} d0[e,v,b] KF[e,v,a,c,d]
            HFF = np.tensordot(t.d0, KF.reshape(e, V, D, D, D), axes=([0, 1], [0, 1])).transpose(1, 0, 2, 3)
            parts[t.name] = parts.get(t.name, 0.0) + HFF.reshape(D2, D2)
        return HuF[:n4].reshape(self.n_free, D2), parts
