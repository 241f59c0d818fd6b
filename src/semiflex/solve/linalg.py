"""Sparse symmetric solves: CHOLMOD (scikit-sparse, the ``fast`` extra), else PARDISO (MKL, the
``pardiso`` extra), else CHOLMOD from the cholespy wheel, else SuperLU.

* ``cholmod`` — scikit-sparse: the symbolic analysis (fill-reducing ordering on the node graph)
  is done once per sparsity pattern and reused for every numeric factorisation of a matrix with
  the same pattern (``cholesky_inplace``) — the cheap path for Newton iterations and repeated
  linear-response solves — and factors can be updated (kinetics).
* ``pardiso`` — Intel MKL's PARDISO through the pypardiso wheel (pip alone, x86-64 Linux and
  Windows; MKL and its runtimes are ≈ 320 MB to download): supernodal Cholesky, METIS ordering and symbolic
  analysis once per pattern, numeric factorisation per matrix, threaded. No updates. It is the
  fast path for users without Debian's SuiteSparse: on the demo's 84 278-DOF Hessian one
  numeric factorisation takes 0.055 s and a refusal 0.017 s, against 0.55 s and 0.40 s for
  cholespy, which orders the matrix at every call (docs/results.md).
* ``cholespy`` — the same library (CHOLMOD, simplicial LLᵀ, nested-dissection ordering) from a
  self-contained wheel that pip installs everywhere it has wheels; it cannot reuse the ordering,
  so every factorisation pays it again, and it has no updates (benchmarks/bench_cholesky.py).
* ``superlu`` — scipy's LU in symmetric mode, the fallback that always installs.

All four certify positive definiteness (raise :class:`NotPositiveDefinite`). An exact zero mode
(λ = 0 up to round-off) is refused deterministically by SuperLU only (its pivots are compared
with a relative threshold); CHOLMOD, in either package, and PARDISO refuse it when round-off
makes its pivot ≤ 0 and otherwise solve with an arbitrary component along the mode (measured:
the semiflex CHOLMOD path and PARDISO pass a periodic grid Laplacian with a pivot of 6e-15 of
the largest, cholespy refuses it; all refuse the hinged networks of tests/test_zero_modes.py).

Every shift τ·I that semiflex adds to a stiffness matrix follows one rule, :data:`SHIFT`
(:class:`ShiftPolicy`): the round-off threshold (against the mean |diagonal|), the zero-mode
regulariser (against the median diagonal) and one escalation ladder for indefinite matrices.

Two entry points, the only code in semiflex that calls a factorisation library:
:class:`SymmetricSolver` (``factor(A, shift)`` → solve; supernodal LLᵀ with the ordering on
the node graph, kept per pattern) for minimisers, linear response and dynamics, and
:class:`UpdatableFactor` (``factor``, ``solve``, ``update``; ``can_update``) for the kinetics,
whose crosslinks break and rebind between solves.
"""

from __future__ import annotations

import copy
import importlib.util
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import scipy.sparse as sp

from semiflex.errors import InputError, NumericalError

try:  # optional fast path
    from sksparse import cholmod as _cholmod
except ImportError:  # pragma: no cover - depends on the machine
    _cholmod = None
# PARDISO (the ``pardiso`` extra): found here, imported at the first factorisation
# (:func:`_load_pypardiso`), which commands that factorise nothing should not pay
_HAS_PARDISO = importlib.util.find_spec("pypardiso") is not None
_pypardiso = None
try:  # CHOLMOD from a wheel (a required dependency where cholespy has wheels: pyproject.toml)
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - depends on the machine
    _cholespy = None

BACKENDS = ("auto", "cholmod", "pardiso", "cholespy", "superlu")

#: what each backend does — recorded with results (semiflex.provenance), because the algorithm,
#: and with it the last digits of every number and which singular matrices are refused, differs
METHODS = {
    "cholmod": "CHOLMOD Cholesky (scikit-sparse), METIS ordering of the node graph, symbolic "
               "analysis reused per pattern; refuses non-positive-definite matrices",
    "pardiso": "Intel MKL PARDISO supernodal Cholesky (pypardiso wheel), METIS ordering and symbolic "
               "analysis reused per pattern; refuses non-positive-definite matrices",
    "cholespy": "CHOLMOD simplicial Cholesky LL^T (cholespy wheel, bundled SuiteSparse), METIS nested-"
                "dissection ordering recomputed at every factorisation (no symbolic reuse); refuses "
                "non-positive-definite matrices",
    "superlu": "SuperLU LU (scipy) in symmetric mode with diagonal pivots and minimum-degree "
               "ordering on A + A^T; positive definiteness certified by the signs of the pivots",
}


class NotPositiveDefinite(NumericalError):
    """The matrix is not positive definite (an unstable/floppy or buckling direction)."""


_T = TypeVar("_T")


@dataclass(frozen=True)
class ShiftPolicy:
    """The one rule by which semiflex factorises a symmetric stiffness A (pN/μm) as A + τI.

    Two scales of A: ``scale(A)`` = mean |A_ii|, close to the norm that sets the round-off of
    its assembly and factorisation, and ``typical(A)`` = the median positive A_ii, the
    stiffness of a typical node (stiff minority elements, e.g. impurities 100× stiffer or
    crosslink springs, move the mean by up to 1e5× and leave the median alone). Both are
    1 where A has no positive diagonal. Two levels:

    * ``negligible`` (1e-10 × scale): a curvature below −negligible·scale is negative, one
      above it is round-off. Used to certify that A is positive semidefinite
      (``semidefinite``: A + εI factorises; zero modes pass, a saddle does not), as the first
      rung and the floor of the escalation ladder, and as CG's negative-curvature test.
    * ``regularise`` (1e-10 × typical): the shift of a factor that only preconditions an
      iteration on the exact, unshifted residual (the pseudo-inverse response's CG, the
      kinetics' chord steps); the answer does not depend on it. Too small a shift lets
      round-off along the zero modes, amplified by 1/ε, into the non-affine field (with
      1e-12 × typical the field of tests/test_zero_modes.py's hinged networks came out 5–11×
      off the pseudo-inverse one); too large a one leaves more soft bending modes below ε for
      CG to resolve one by one (λ ≈ 7e-9 × typical at ℓ_b = 0.001 μm). ``regularised``
      climbs from this ε to negligible·scale if round-off keeps A + εI from factorising.

    ``escalate`` is the ladder for a matrix that may be indefinite (buckled filaments under
    finite strain): from the caller's last τ divided by ``shrink`` (0 if that falls below
    negligible·scale), τ is multiplied by ``grow`` (first rung negligible·scale) until
    A + τI factorises and the caller accepts the result. With (3, 3) Newton needs 40
    factorisations instead of 108 for the demo network at γ = 0.05 and 65 instead of 179 at
    γ = 0.1 against the earlier (÷100, ×10) ladder (benchmarks/bench_newton_shift.py); galloping
    up the same ladder (``escalate(gallop=True)``, where refusals are dear) finds the same rungs
    in 33 and 58 (``--compare gallop``). On the mesh of stop 37, with cholespy, bisecting a cold
    start below the Gershgorin rung and keeping Newton's directions took the demo's Newton from
    38 to 33 factorisations, the γ = 0.1 case from 58 to 55, and two 10–12-step strain sweeps
    from 179 to 147 and 169 to 146, every equilibrium the same bit for bit (stop 39)."""

    negligible: float = 1e-10
    regularise: float = 1e-10
    grow: float = 3.0
    shrink: float = 3.0
    max_rungs: int = 60

    def scale(self, A) -> float:
        """mean |A_ii| (pN/μm), or 1 where the diagonal is empty or zero."""
        d = np.abs(A.diagonal())
        m = float(d.mean()) if d.size else 0.0
        return m if m > 0 else 1.0

    def typical(self, A) -> float:
        """The median positive A_ii (pN/μm), or 1 where there is none."""
        d = A.diagonal()
        d = d[d > 0]
        return float(np.median(d)) if d.size else 1.0

    def epsilon(self, A) -> float:
        """The zero-mode regulariser ε = regularise × typical(A) (pN/μm)."""
        return self.regularise * self.typical(A)

    def semidefinite(self, solver, A) -> bool:
        """Whether A has no curvature below −negligible·scale: A + negligible·scale·I
        factorises with ``solver`` (a :class:`SymmetricSolver`)."""
        try:
            solver.factor(A, shift=self.negligible * self.scale(A))
            return True
        except NotPositiveDefinite:
            return False

    def regularised(self, factor: Callable[[float], _T], A) -> tuple[_T, float]:
        """(factor(ε), ε) for the regulariser ε = epsilon(A), or, where round-off keeps
        A + εI from factorising, the first rung ×grow above it that does, up to
        negligible·scale(A); NotPositiveDefinite beyond (A has negative curvature)."""
        eps, top = self.epsilon(A), self.negligible * self.scale(A)
        while True:
            try:
                return factor(eps), eps
            except NotPositiveDefinite:
                if eps >= top:
                    raise
                eps = min(self.grow * eps, top)

    def gershgorin(self, A) -> float:
        """τ_G = max_i (Σ_{j≠i} |A_ij| − A_ii) (pN/μm), 0 if negative: A + τI is strictly
        diagonally dominant with a positive diagonal, so positive definite, for every τ > τ_G."""
        A = sp.csr_matrix(A)
        d = A.diagonal()
        off = np.asarray(abs(A).sum(axis=1)).ravel() - np.abs(d)
        return float(max(0.0, (off - d).max())) if d.size else 0.0

    def escalate(self, factor: Callable[[float], _T], A, tau: float = 0.0,
                 accept: Callable[[_T], bool] | None = None, *, gallop: bool = False,
                 keeps_results: bool = False) -> tuple[_T, float]:
        """(factor(τ), τ) for the smallest τ on the ladder from ``tau`` / shrink at which
        ``factor`` (a function of τ that factorises A + τI, raising NotPositiveDefinite if it
        is not positive definite) succeeds and ``accept`` (if given) approves its result.
        NotPositiveDefinite after ``max_rungs`` rungs.

        The rungs are tried one by one from the bottom, unless ``gallop``: then rungs 0, 1, 2,
        4, 8, … until one factorises, and bisection between it and the last that failed, so
        that the k-th rung is found in about 2 log₂ k factorisations instead of k + 1. The rung
        returned is the same (A + τI positive definite at one rung is so at every higher one),
        and ``accept`` is then asked from that rung upwards, one by one, as before. It pays
        where a failed factorisation costs as much as a successful one (cholespy and SuperLU
        order and factorise in full before they can refuse; the first Newton iteration of the
        demo is refused 15 times, galloping 7), not with scikit-sparse's supernodal CHOLMOD, which keeps its
        analysis and stops at the first bad pivot (:attr:`SymmetricSolver.failures_are_cheap`).

        A cold start (``tau`` = 0: rung 0 is τ = 0, nothing is known of the negative curvature)
        that is refused bisects instead, between rung 0 and the first rung above the Gershgorin
        bound :meth:`gershgorin` (A + τI is positive definite there, so it is not probed): the
        k-th rung in about log₂ of that rung's index, against 2 log₂ k + 1 (the demo's first Newton
        iteration, k = 14, bracket 27: 6 factorisations instead of 10). ``keeps_results``: the
        results of ``factor`` stay valid after later calls (a Newton direction, computed at once),
        so a rung factorised earlier is not factorised again."""
        s = self.scale(A)
        tau = tau / self.shrink
        rungs = [0.0 if tau < self.negligible * s else tau]
        for _ in range(self.max_rungs - 1):
            rungs.append(max(self.grow * rungs[-1], self.negligible * s))
        last = len(rungs) - 1

        latest: list = [None, False, None]  # the rung factorised last, whether it was, the factor
        kept: dict = {}  # rung → result, where results stay valid (keeps_results)

        def attempt(j: int):
            """(True, factor(rung j)) or (False, None) if A + τ_j I is refused; the last call's
            result again if it was for rung j (a backend may keep only its latest factor)."""
            if j in kept:
                return True, kept[j]
            if latest[0] != j:
                try:
                    latest[:] = j, True, factor(rungs[j])
                    if keeps_results:
                        kept[j] = latest[2]
                except NotPositiveDefinite:
                    latest[:] = j, False, None
            return latest[1], latest[2]

        start = 0
        if gallop:
            failed, j = -1, 0
            ok, _ = attempt(j)
            if not ok and rungs[0] == 0.0 and last > 1:  # cold start: bisect below the Gershgorin rung
                tg = self.gershgorin(A)
                failed, j = 0, int(min(max(np.searchsorted(rungs, tg, side="right"), 1), last))
                ok = rungs[j] > tg  # positive definite without a factorisation (not probed)
                if not ok:  # the bound is beyond the ladder: probe its top
                    ok, _ = attempt(j)
            while not ok and j < last:
                failed, j = j, min(max(2 * j, 1), last)
                ok, _ = attempt(j)
            if ok:  # rung j factorises and rung `failed` does not: the first that does lies between
                while j - failed > 1:
                    mid = (failed + j) // 2
                    okm, _ = attempt(mid)
                    failed, j = (failed, mid) if okm else (mid, j)
            # the rungs below j are refused; j is factorised again below if a probe came after it,
            # so that a backend that keeps its latest factor (scikit-sparse's, the kinetics'
            # UpdatableFactor) holds that of the rung returned
            start = j if ok else len(rungs)
        for j in range(start, len(rungs)):
            ok, out = attempt(j)
            if ok and (accept is None or accept(out)):
                return out, rungs[j]
        raise NotPositiveDefinite(f"A + τI did not factorise (or give an accepted step) for τ up to "
                                  f"{rungs[-1]:.3g} pN/μm ({self.max_rungs} rungs from "
                                  f"{self.negligible:g} × the mean diagonal {s:.3g} pN/μm)")


#: the shift policy of every factorisation in semiflex (minimisers, linear response, kinetics)
SHIFT = ShiftPolicy()


def available_backends() -> list[str]:
    """The backends installed here, in the order ``auto`` prefers them."""
    return ((["cholmod"] if _cholmod is not None else []) + (["pardiso"] if _HAS_PARDISO else [])
            + (["cholespy"] if _cholespy is not None else []) + ["superlu"])


def resolve_backend(backend: str) -> str:
    """The backend that ``backend`` runs here ("auto": the first of :func:`available_backends`)."""
    if backend not in BACKENDS:
        raise InputError(f"linear solver backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "auto":
        return available_backends()[0]
    if backend == "cholmod" and _cholmod is None:
        raise InputError("backend 'cholmod' needs scikit-sparse (pip install 'semiflex[fast]', "
                         "after apt-get install libsuitesparse-dev)")
    if backend == "pardiso" and not _HAS_PARDISO:
        raise InputError("backend 'pardiso' needs pypardiso and MKL (pip install 'semiflex[pardiso]'; "
                         "MKL has wheels for x86-64 Linux and Windows only)")
    if backend == "cholespy" and _cholespy is None:
        raise InputError("backend 'cholespy' needs the cholespy wheel (pip install cholespy; it has no "
                         "wheel for this platform if that fails)")
    return backend


def _silence_cholespy() -> bool:
    """Switch off the printing of cholespy's bundled SuiteSparse: CHOLMOD prints "CHOLMOD warning:
    not positive definite …" with C's printf — to standard output, in the middle of ``--json``
    output — every time it refuses a matrix, which damped Newton does on purpose.

    SuiteSparse (≤ 6) documents ``SuiteSparse_config.printf_func = NULL`` as the way to turn its
    printing off; the struct is {malloc, calloc, realloc, free, printf, hypot, divcomplex}. The
    wheel exports it, and the write is done only after checking that the hypot and divcomplex
    slots hold the library's own functions (so the layout is that one); otherwise nothing is
    changed and False is returned (the message then still appears on standard output)."""
    import ctypes
    import sys

    try:
        lib = ctypes.CDLL(sys.modules["cholespy._cholespy_core"].__file__)
        cfg = (ctypes.c_void_p * 7).in_dll(lib, "SuiteSparse_config")
        own = [ctypes.cast(getattr(lib, f), ctypes.c_void_p).value
               for f in ("SuiteSparse_hypot", "SuiteSparse_divcomplex")]
    except (KeyError, AttributeError, OSError, ValueError):  # pragma: no cover - another build
        return False
    if [cfg[5], cfg[6]] != own:  # pragma: no cover - another SuiteSparse layout
        return False
    cfg[4] = None
    return True


CHOLESPY_SILENT = _silence_cholespy() if _cholespy is not None else False


def node_block_ordering(A: sp.spmatrix) -> np.ndarray:
    """Fill-reducing permutation of a matrix whose DOFs come in (x, y) pairs per node.

    CHOLMOD's METIS ordering is computed on the node graph — half the rows and a quarter of
    the entries of A — and expanded to the two DOFs of each node. Measured on the 1e5-DOF
    reference network: 0.3 s instead of 0.5 s for METIS on A, same fill within 2 % (AMD on
    the node graph takes 0.03 s but gives 1.7× the fill and twice the numeric time). The
    pairing is a heuristic only: any permutation is exact, so a matrix without that
    structure merely gets a worse ordering.
    """
    A = sp.csc_matrix(A)
    n = A.shape[0]
    if n < 4:
        return np.arange(n)
    g = np.arange(n) // 2
    cols = np.repeat(np.arange(n), np.diff(A.indptr))
    m = (n + 1) // 2
    B = sp.csc_matrix((np.ones(A.indices.size), (g[A.indices], g[cols])), shape=(m, m))
    B.sum_duplicates()
    B = B + sp.identity(m, format="csc")  # every node present even if its block is empty
    try:  # METIS: on the node graph CHOLMOD's default picks AMD, with 1.7× the fill (measured)
        pn = np.asarray(_cholmod.analyze(B, mode="simplicial", ordering_method="metis").P())
    except Exception:  # pragma: no cover - a CHOLMOD built without METIS
        pn = np.asarray(_cholmod.analyze(B, mode="simplicial").P())
    perm = (2 * pn[:, None] + np.arange(2)).ravel()
    return perm[perm < n]


def _check_pair_blocks(A, shift: float = 0.0) -> None:
    """Raise NotPositiveDefinite if some 2×2 diagonal block (DOFs 2k, 2k+1: a node's x and y)
    has an eigenvalue ≤ 2·ε × its trace (measured: an exact zero mode gives ±1e-16, a mode
    stiffened by 1e-8 of the modulus 7e-16).

    By the Rayleigh quotient λ_min(A) is at most that eigenvalue, so A is then not positive
    definite to machine precision — e.g. a node with no stiffness along some direction, an
    exact zero mode that SuperLU, unlike CHOLMOD, factorises without complaint (roundoff
    turns its zero pivot into a tiny one). Sufficient, not necessary: CHOLMOD remains the
    backend that certifies definiteness. ``shift``: the blocks of A + shift·I are checked."""
    n = A.shape[0] - A.shape[0] % 2
    if n == 0:
        return
    d = A.diagonal() + shift  # of A + shift·I
    b = A.diagonal(1)[0:n - 1:2]  # A[k, k + 1], k even
    a, c = d[0:n:2], d[1:n:2]
    lam = 0.5 * (a + c) - np.sqrt(0.25 * (a - c) ** 2 + b * b)
    scale = np.abs(a) + np.abs(c)
    bad = lam <= 2 * np.finfo(float).eps * scale
    if np.any(bad):
        i = int(np.argmax(bad))
        raise NotPositiveDefinite(f"DOFs {2 * i}, {2 * i + 1} have (almost) no stiffness in some direction "
                                  f"(2×2 block eigenvalues {lam[i]:.2e} and {scale[i] - lam[i]:.2e}): a zero mode")


def _check_symmetric(A: sp.csc_matrix, rtol: float = 1e-8) -> None:
    """Raise InputError unless A is symmetric to ``rtol``: a randomised test,
    |xᵀAy − yᵀAx| ≤ rtol·(|x|ᵀ|Ay| + |y|ᵀ|Ax|) for fixed random x, y (two sparse products,
    ~6 ms at 1e5 DOF, 1–2 % of a factorisation). An antisymmetric part fails it with
    probability 1; round-off in the assembly of a symmetric matrix gives ~1e-16."""
    n = A.shape[0]
    if A.shape != (n, n):
        raise InputError(f"matrix must be square, got shape {A.shape}")
    rng = np.random.default_rng(12345)
    x, y = rng.standard_normal(n), rng.standard_normal(n)
    Ay, Ax = A @ y, A @ x
    asym = abs(x @ Ay - y @ Ax)
    scale = np.abs(x) @ np.abs(Ay) + np.abs(y) @ np.abs(Ax)
    if not (np.isfinite(asym) and np.isfinite(scale)):
        raise NumericalError("matrix has NaN/inf entries (stage: sparse factorisation)")
    if not asym <= rtol * scale:
        raise InputError(f"matrix is not symmetric (|xᵀAy − yᵀAx| = {asym:.3g} against a scale of "
                         f"{scale:.3g}); SymmetricSolver factorises symmetric matrices only")


ZERO_PIVOT_RTOL = 1e-13  # SuperLU: a pivot below this fraction of the largest is a zero mode


class SymmetricSolver:
    """Factorises symmetric matrices sharing one sparsity pattern. Every backend certifies
    positive definiteness (CHOLMOD and cholespy by Cholesky, SuperLU by the signs of its
    diagonal pivots).

    The matrix must be symmetric (a CSR matrix is read as its transpose, without conversion);
    every ``factor`` checks that with :func:`_check_symmetric` and raises InputError if not.

    ``factor(A, shift=0)`` factorises A + shift·I and returns a callable solve(b) (b of shape
    (n,) or (n, k)). A non-positive-definite matrix raises :class:`NotPositiveDefinite`.
    """

    def __init__(self, backend: str = "auto"):
        self.backend = resolve_backend(backend)
        self._symbolic = None
        self._pattern_key = None
        self._perm = None
        self.n_factorizations = 0

    @property
    def failures_are_cheap(self) -> bool:
        """Whether refusing a matrix costs much less than factorising one: scikit-sparse's
        supernodal CHOLMOD keeps its analysis and stops at the first bad pivot (0.013 s against
        0.15 s on the demo's 80k-DOF Hessian, measured); cholespy orders the matrix anew at every
        call and SuperLU factorises it in full before its pivots are read (0.35 s against 0.40 s
        with cholespy). PARDISO, which keeps its analysis too, refuses in 0.017 s against 0.055 s.
        :meth:`ShiftPolicy.escalate` gallops where they are not."""
        return self.backend in ("cholmod", "pardiso")

    def factor(self, A: sp.spmatrix, shift: float = 0.0):
        if sp.issparse(A) and A.format == "csr":
            # A is symmetric, so its CSR arrays are those of A in CSC: no conversion pass
            A = sp.csc_matrix((A.data, A.indices, A.indptr), shape=A.shape)
        else:
            A = sp.csc_matrix(A)
        _check_symmetric(A)
        self.n_factorizations += 1
        if self.backend == "cholmod":
            A.sort_indices()
            key = (A.shape, A.indices.size, hash(A.indptr.tobytes()), hash(A.indices.tobytes()))
            if self._symbolic is None or key != self._pattern_key:
                self._perm = node_block_ordering(A)
                # where each stored entry of A lands in the permuted matrix (fixed pattern)
                tag = sp.csc_matrix((np.arange(1, A.indices.size + 1, dtype=float), A.indices, A.indptr),
                                    shape=A.shape)
                Pt = tag[self._perm][:, self._perm].tocsc()
                Pt.sort_indices()
                self._pmap = (Pt.data - 1).astype(np.int64)
                self._pstruct = (Pt.indices.copy(), Pt.indptr.copy())
                # supernodal LLᵀ always: a simplicial factor is LDLᵀ, which CHOLMOD computes for an
                # indefinite matrix without complaint (measured: no error with two negative eigenvalues)
                self._symbolic = _cholmod.analyze(Pt, mode="supernodal", ordering_method="natural")
                self._pattern_key = key
            Ap = sp.csc_matrix((A.data[self._pmap], *self._pstruct), shape=A.shape)
            try:
                self._symbolic.cholesky_inplace(Ap, beta=shift)
            except _cholmod.CholmodNotPositiveDefiniteError as exc:
                raise NotPositiveDefinite(str(exc)) from None
            f, perm = self._symbolic, self._perm

            def solve(b):
                b = np.asarray(b, float)
                x = np.empty_like(b)
                x[perm] = np.asarray(f(b[perm])).reshape(b.shape)
                return x
            return solve
        _check_pair_blocks(A, shift)
        if self.backend == "pardiso":
            if self._symbolic is None:
                self._symbolic = _Pardiso()
            return self._symbolic.factor(A, shift)
        M = A + shift * sp.identity(A.shape[0], format="csc") if shift else A
        if self.backend == "cholespy":
            return _cholespy_factor(M)
        try:
            # symmetric mode with diagonal pivots: P A Pᵀ = L U with U = D Lᵀ, so the signs of the
            # pivots are the inertia of A (Sylvester) and A is positive definite iff all are
            # positive — SuperLU then certifies definiteness as CHOLMOD does (an indefinite
            # Hessian sent Newton to another equilibrium). Minimum degree on A + Aᵀ: 2.5× less
            # fill and time than COLAMD on a 4.5e4-DOF network (measured).
            import scipy.sparse.linalg as spla  # here only: the CHOLMOD paths never load it

            lu = spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
        except RuntimeError as exc:  # exactly singular
            raise NotPositiveDefinite(f"singular matrix: {exc}") from None
        piv = lu.U.diagonal()
        if not np.array_equal(lu.perm_r, lu.perm_c):  # SuperLU left the diagonal: no inertia
            raise NotPositiveDefinite("SuperLU had to pivot off the diagonal (a zero or tiny pivot)")
        if piv.size and (piv.min() <= 0 or (not shift and not piv.min() > ZERO_PIVOT_RTOL * np.abs(piv).max())):
            # a negative pivot: indefinite; a roundoff-sized one: a zero mode (LU would succeed, but
            # the solution has an arbitrary component along the mode: G off by 4e-4, measured); not
            # for a shifted matrix, whose smallest pivots are of the order of the shift by design
            raise NotPositiveDefinite(f"SuperLU pivots: {int((piv <= 0).sum())} ≤ 0, smallest {piv.min():.2e} "
                                      f"against {np.abs(piv).max():.2e}: not positive definite")
        return lu.solve


class UpdatableFactor:
    """One factorisation of a symmetric positive-definite A + shift·I, kept for solves and, with
    CHOLMOD from scikit-sparse, updated in place by rank-k changes (a crosslink breaking or
    rebinding: the kinetics' re-equilibration).

    ``can_update`` says whether :meth:`update` exists for this backend (scikit-sparse's CHOLMOD
    only; the others re-solve by the Woodbury formula, in the caller). With CHOLMOD the factor
    is simplicial (the kind CHOLMOD can update) and its symbolic analysis is kept while the
    pattern stays the same (``ordering``: "default" = CHOLMOD's choice, or a CHOLMOD ordering
    name); other backends factorise through :class:`SymmetricSolver`. A matrix that is not
    positive definite raises :class:`NotPositiveDefinite` on every backend: the simplicial
    factor is LDLᵀ, which CHOLMOD computes for an indefinite matrix without complaint, so the
    signs of D (the inertia, by Sylvester's law) are checked."""

    def __init__(self, backend: str = "auto", ordering: str = "default"):
        self.backend = resolve_backend(backend)
        self.ordering = ordering
        self._f = None
        self._key = None
        self._solver = None if self.backend == "cholmod" else SymmetricSolver(self.backend)
        self._solve = None

    @property
    def can_update(self) -> bool:
        return self.backend == "cholmod"

    @property
    def failures_are_cheap(self) -> bool:
        """False: the simplicial LDLᵀ (CHOLMOD) is refused after it is computed in full, from the
        signs of D, and the other backends are (:attr:`SymmetricSolver.failures_are_cheap`)."""
        return False

    def factor(self, A: sp.spmatrix, shift: float = 0.0) -> None:
        A = sp.csc_matrix(A)
        if self.backend != "cholmod":
            self._solve = self._solver.factor(A, shift=shift)
            return
        key = (A.shape, hash(A.indptr.tobytes()), hash(A.indices.tobytes()))
        if self._f is None or key != self._key:
            kw = {} if self.ordering == "default" else {"ordering_method": self.ordering}
            self._f = _cholmod.analyze(A, mode="simplicial", **kw)
            self._key = key
        try:
            self._f.cholesky_inplace(A, beta=shift)
        except _cholmod.CholmodNotPositiveDefiniteError as exc:
            raise NotPositiveDefinite(str(exc)) from None
        D = self._f.D()
        if D.size and not D.min() > 0:  # the analysis stays: a retry has the same pattern
            raise NotPositiveDefinite(f"LDLᵀ pivots: {int((D <= 0).sum())} ≤ 0 (smallest {D.min():.3g}): "
                                      f"not positive definite")

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with (A + shift·I) x = b; b of shape (n,) or (n, k)."""
        if self.backend == "cholmod":
            return np.asarray(self._f(b)).reshape(np.shape(b))
        return self._solve(b)

    def update(self, C: sp.csc_matrix, subtract: bool) -> None:
        """Replace the factored matrix A by A ± C Cᵀ (C: n × k sparse), in place. A downdate
        that leaves A indefinite (a broken bond that makes the old state unstable) raises
        :class:`NotPositiveDefinite`, like a factorisation of it would; the factor is then
        unusable until the next :meth:`factor`."""
        if not self.can_update:
            raise InputError(f"the {self.backend} backend cannot update a factor (scikit-sparse's CHOLMOD can)")
        self._f.update_inplace(C, subtract=subtract)
        if subtract:
            D = self._f.D()  # 0.1 ms at 26k DOF: the signs of D are the inertia
            if D.size and not D.min() > 0:
                raise NotPositiveDefinite(f"after a downdate: LDLᵀ pivots {int((D <= 0).sum())} ≤ 0 "
                                          f"(smallest {D.min():.3g}): not positive definite")


def _mkl_rt_path() -> str | None:
    """Where pip put MKL's runtime library (libmkl_rt.so.N, mkl_rt.N.dll), from the ``mkl``
    distribution's file list, or None."""
    from importlib import metadata

    try:
        files = metadata.files("mkl") or []
    except metadata.PackageNotFoundError:
        return None
    found = sorted((f for f in files if f.name.startswith(("libmkl_rt.so", "mkl_rt."))), key=lambda f: len(str(f)))
    return str(found[0].locate()) if found else None


def _load_pypardiso():
    """The pypardiso module, imported on first use (it loads MKL). pypardiso looks for MKL by a
    recursive search of sys.prefix unless PYPARDISO_MKL_RT names the library (0.3–0.4 s of a
    command's start-up, measured); the path pip installed is given to it for the import, and the
    environment is restored afterwards."""
    global _pypardiso
    if _pypardiso is None:
        import os

        given = os.environ.get("PYPARDISO_MKL_RT")
        lib = given or _mkl_rt_path()
        try:
            if lib and not given:
                os.environ["PYPARDISO_MKL_RT"] = lib
            import pypardiso
        except (ImportError, OSError) as exc:  # pragma: no cover - pypardiso without its MKL
            raise InputError(f"backend 'pardiso': pypardiso did not load MKL ({exc}); "
                             f"reinstall with pip install 'semiflex[pardiso]'") from None
        finally:
            if lib and not given:
                del os.environ["PYPARDISO_MKL_RT"]
        _pypardiso = pypardiso
    return _pypardiso


def load_libraries() -> None:
    """Load the factorisation library that ``auto`` runs here now, so that a thread limit set
    next covers it (threadpoolctl limits only loaded libraries; :func:`semiflex.study.run_task`):
    PARDISO's MKL is otherwise loaded at the first factorisation."""
    if resolve_backend("auto") == "pardiso":
        _load_pypardiso()


def _free_pardiso(ps) -> None:
    """Release all of PARDISO's memory for the handle ``ps`` (phase −1)."""
    try:
        ps.free_memory(everything=True)
    except Exception:  # pragma: no cover - interpreter shutdown: MKL may be gone already
        pass


class _Pardiso:
    """PARDISO (MKL, matrix type 2: real symmetric positive definite) for matrices of one
    sparsity pattern: the analysis (phase 11: METIS ordering and symbolic factorisation) once
    per pattern, a numeric supernodal Cholesky (phase 22) per matrix, solves (phase 33).

    PARDISO reads the upper triangle in CSR with every diagonal entry stored; that is the lower
    triangle of the symmetric matrix in CSC, the same arrays. A non-positive pivot is error −4
    → :class:`NotPositiveDefinite` (measured on the demo's Hessian: the refusal threshold in τ
    agrees with CHOLMOD's to 1e-10). The handle holds one factor: a solve with a factor that a
    later ``factor`` replaced raises NumericalError rather than use the new one. pypardiso's
    phase call (``_call_pardiso``) is used directly, because its public ``factorize`` repeats
    the analysis at every call (4× the numeric time here); pyproject pins the minor version."""

    def __init__(self):
        pp = _load_pypardiso()
        # pypardiso's constructor searches sys.prefix for MKL (0.15 s here); its import made one
        # solver, pypardiso.ps, and every handle here is a copy of it with its own PARDISO state
        # (the internal pointers pt, the parameters iparm) on the library it found
        self._ps = copy.copy(pp.ps)
        self._ps.mtype = 2  # real symmetric positive definite
        self._ps.pt = np.zeros_like(pp.ps.pt)
        self._ps.iparm = np.zeros_like(pp.ps.iparm)
        self._ps.perm = np.zeros(0, dtype=np.int32)
        self._error = pp.pardiso_wrapper.PyPardisoError
        self._key = None  # the pattern of A analysed
        self._tri = None  # (positions of A's lower triangle in A.data, its indices, its indptr)
        self._generation = 0
        weakref.finalize(self, _free_pardiso, self._ps)

    def _triangle(self, A: sp.csc_matrix):
        """A's lower triangle with its diagonal as the first entry of every column, as (where
        each entry comes from in A.data, −1 for a diagonal A does not store; indices; indptr),
        computed once per pattern."""
        n = A.shape[0]
        key = (n, hash(A.indptr.tobytes()), hash(A.indices.tobytes()))
        if self._tri is not None and self._tri[0] == key:
            return self._tri[1:]
        tag = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr), shape=A.shape)
        Lo = sp.tril(tag, format="csc")
        C = Lo.tocoo()
        # every diagonal entry stored (PARDISO needs it), tagged 0 where A has none
        Lo = sp.csc_matrix((np.concatenate([C.data, np.zeros(n)]),
                            (np.concatenate([C.row, np.arange(n)]), np.concatenate([C.col, np.arange(n)]))),
                           shape=A.shape)
        Lo.sort_indices()
        if Lo.nnz >= 2**31:
            raise InputError(f"matrix too large for the pardiso backend ({Lo.nnz} entries in a triangle)")
        src = np.rint(Lo.data).astype(np.int64) - 1
        self._tri = (key, src, Lo.indices.astype(np.int32), Lo.indptr.astype(np.int32))
        return self._tri[1:]

    def _run(self, phase: int, U, b):
        self._ps.set_phase(phase)
        return self._ps._call_pardiso(U, b)

    def factor(self, A: sp.csc_matrix, shift: float):
        n = A.shape[0]
        if n == 0:
            return lambda b: np.zeros_like(np.asarray(b, float))
        A.sort_indices()
        src, indices, indptr = self._triangle(A)
        data = np.where(src >= 0, A.data[np.maximum(src, 0)], 0.0)
        data[indptr[:-1]] += shift  # the first entry of each column is its diagonal
        U = sp.csr_matrix((data, indices, indptr), shape=A.shape)  # = the upper triangle, CSR
        key = self._tri[0]
        self._generation += 1
        gen = self._generation
        try:
            if key != self._key:
                self._key = None
                _free_pardiso(self._ps)
                self._run(11, U, np.zeros((n, 1)))
                if self._ps.iparm[0] == 1:  # PARDISO's defaults now stand in iparm
                    # no iterative refinement of solves (iparm(8), default 2 steps): 3× the time of
                    # a solve of the demo-sized Hessian's 4 right-hand sides for a residual of
                    # 1.5e-11 instead of 2.0e-11 (measured, 108k DOF); Cholesky needs none
                    self._ps.iparm[7] = 0
                self._key = key
            self._run(22, U, np.zeros((n, 1)))
        except self._error as exc:
            if exc.value == -4:
                raise NotPositiveDefinite("PARDISO (MKL): a pivot ≤ 0 (error −4): not positive definite") from None
            raise NumericalError(f"PARDISO (MKL) failed with error {exc.value} (stage: sparse factorisation)") from None

        def solve(b):
            if self._generation != gen:
                raise NumericalError("a PARDISO factor was used after the solver factorised another matrix")
            b = np.asarray(b, dtype=float)
            x = self._run(33, U, np.asfortranarray(b.reshape(n, -1)))
            return x.reshape(b.shape)
        return solve


def _cholespy_factor(M: sp.csc_matrix):
    """CHOLMOD's simplicial LLᵀ of the symmetric matrix M through cholespy, as a solve(b).

    cholespy hands CHOLMOD the lower triangle (stype −1; an upper triangle would be read as the
    diagonal alone) and orders it by nested dissection (METIS) at every call; CHOLMOD stops at
    the first pivot ≤ 0, which cholespy raises as a ValueError → :class:`NotPositiveDefinite`.
    The caller has run :func:`_check_pair_blocks`, as for SuperLU. Returns solve(b), b (n,) or
    (n, k), in the units of b / A."""
    n = M.shape[0]
    if n == 0:
        return lambda b: np.zeros_like(np.asarray(b, float))
    Lo = sp.tril(M, format="csc")
    Lo.sort_indices()
    if Lo.nnz >= 2**31:  # cholespy takes 32-bit indices
        raise InputError(f"matrix too large for the cholespy backend ({Lo.nnz} entries in its lower "
                         f"triangle, at most 2^31 − 1); install the fast extra (scikit-sparse)")
    try:
        f = _cholespy.CholeskySolverD(n, Lo.indptr.astype(np.int32), Lo.indices.astype(np.int32),
                                      np.ascontiguousarray(Lo.data, dtype=float), _cholespy.MatrixType.CSC)
    except ValueError as exc:
        if "positive definite" in str(exc):
            raise NotPositiveDefinite(f"cholespy (CHOLMOD): {exc}") from None
        raise

    def solve(b):
        b = np.ascontiguousarray(b, dtype=float)
        x = np.empty_like(b)
        f.solve(b, x)
        return x
    return solve
