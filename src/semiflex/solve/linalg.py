"""Sparse symmetric solves: CHOLMOD (scikit-sparse) when installed, SuperLU otherwise.

CHOLMOD's symbolic analysis (fill-reducing ordering) is done once per sparsity pattern
and reused for every numeric factorisation of a matrix with the same pattern
(``cholesky_inplace``) — the cheap path for Newton iterations and repeated linear-response
solves (DESIGN §2). SuperLU (scipy) is the fallback that always installs; it cannot
certify positive definiteness, so callers check descent directions themselves.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from semiflex.errors import InputError, NumericalError

try:  # optional fast path
    from sksparse import cholmod as _cholmod
except ImportError:  # pragma: no cover - depends on the machine
    _cholmod = None

BACKENDS = ("auto", "cholmod", "superlu")


class NotPositiveDefinite(NumericalError):
    """The matrix is not positive definite (an unstable/floppy or buckling direction)."""


def available_backends() -> list[str]:
    return (["cholmod"] if _cholmod is not None else []) + ["superlu"]


def resolve_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise InputError(f"linear solver backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "auto":
        return "cholmod" if _cholmod is not None else "superlu"
    if backend == "cholmod" and _cholmod is None:
        raise InputError("backend 'cholmod' needs scikit-sparse (pip install 'semiflex[fast]', "
                         "after apt-get install libsuitesparse-dev)")
    return backend


class SymmetricSolver:
    """Factorises symmetric matrices sharing one sparsity pattern.

    ``factor(A, shift=0)`` factorises A + shift·I and returns a callable solve(b).
    With CHOLMOD a non-positive-definite matrix raises :class:`NotPositiveDefinite`.
    """

    def __init__(self, backend: str = "auto"):
        self.backend = resolve_backend(backend)
        self._symbolic = None
        self._pattern_key = None
        self.n_factorizations = 0

    def factor(self, A: sp.spmatrix, shift: float = 0.0):
        A = sp.csc_matrix(A)
        self.n_factorizations += 1
        if self.backend == "cholmod":
            key = (A.shape, A.indptr.tobytes().__hash__(), A.indices.size)
            if self._symbolic is None or key != self._pattern_key:
                self._symbolic = _cholmod.analyze(A, mode="auto")
                self._pattern_key = key
            try:
                self._symbolic.cholesky_inplace(A, beta=shift)
            except _cholmod.CholmodNotPositiveDefiniteError as exc:
                raise NotPositiveDefinite(str(exc)) from None
            f = self._symbolic
            return lambda b: np.asarray(f(b)).reshape(np.shape(b))
        M = A + shift * sp.identity(A.shape[0], format="csc") if shift else A
        try:
            lu = spla.splu(M, permc_spec="COLAMD")
        except RuntimeError as exc:  # exactly singular
            raise NotPositiveDefinite(f"singular matrix: {exc}") from None
        return lu.solve
