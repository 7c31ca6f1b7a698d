"""Sparse symmetric linear solvers for the Newton iterations.

:class:`CholmodSolver` wraps CHOLMOD (scikit-sparse): the symbolic analysis (fill-reducing
ordering and elimination tree) is computed once per sparsity pattern and kept; each
new matrix with the same pattern costs only a numeric refactorisation.  If
scikit-sparse cannot be imported, :func:`make_solver` returns a :class:`SuperLUSolver`
and warns once.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["CholmodSolver", "SuperLUSolver", "LinearSolverError", "make_solver", "HAVE_CHOLMOD"]

try:
    from sksparse import cholmod as _cholmod

    HAVE_CHOLMOD = True
except ImportError:  # pragma: no cover - exercised only where scikit-sparse is missing
    _cholmod = None
    HAVE_CHOLMOD = False

_warned = False


class LinearSolverError(RuntimeError):
    """The iteration matrix could not be factorised."""


def _pattern_key(A: sp.csc_matrix) -> tuple:
    return (A.shape, A.nnz, hash(A.indptr.tobytes()), hash(A.indices.tobytes()))


def check_symmetric(A: sp.spmatrix, rtol: float = 1e-10) -> None:
    """Raise :class:`LinearSolverError` unless ``A`` is symmetric to ``rtol`` (max norm)."""
    D = (A - A.T).tocoo()
    scale = max(abs(A).max(), 1e-300)
    asym = abs(D.data).max() if D.nnz else 0.0
    if asym > rtol * scale:
        raise LinearSolverError(
            f"iteration matrix is not symmetric: max |A - A^T| = {asym:.3e} "
            f"> {rtol:g} * max |A| = {rtol * scale:.3e}; Cholesky needs a symmetric tangent"
        )


class CholmodSolver:
    """Cholesky factorisation with CHOLMOD, reusing the symbolic analysis.

    Parameters
    ----------
    check_symmetry : {"new-pattern", "always", "never"}
        When to verify symmetry of the matrix (it costs a transpose).
    """

    def __init__(self, check_symmetry: str = "new-pattern") -> None:
        if not HAVE_CHOLMOD:
            raise LinearSolverError("scikit-sparse (CHOLMOD) is not installed")
        self.check_symmetry = check_symmetry
        self._factor = None
        self._key: tuple | None = None
        self._indptr = self._indices = None
        self._lu: SuperLUSolver | None = None
        self.analyses = 0
        self.factorizations = 0

    def factorize(self, A: sp.csc_matrix) -> None:
        """Factorise ``A`` (symmetric positive definite, CSC with sorted indices)."""
        A = A.tocsc() if not sp.isspmatrix_csc(A) else A
        if A.indptr is self._indptr and A.indices is self._indices:
            new = False  # the same index arrays as last time: the same pattern, no hashing
        else:
            key = _pattern_key(A)
            new = key != self._key
            self._indptr, self._indices = A.indptr, A.indices
        if self.check_symmetry == "always" or (new and self.check_symmetry == "new-pattern"):
            check_symmetric(A)
        self.factorizations += 1
        self._lu = None
        try:
            if new:
                self._factor = _cholmod.analyze(A, mode="auto", ordering_method="amd")
                self._key = key
                self.analyses += 1
            self._factor.cholesky_inplace(A)
            # mode="auto" picks simplicial LDL' for small or very sparse matrices, which
            # factors an indefinite matrix without complaint: test the pivots ourselves.
            spd = bool(np.all(self._factor.D() > 0.0))
        except _cholmod.CholmodNotPositiveDefiniteError:
            spd = False
        if not spd:
            # Not SPD (a negative tangent, e.g. from a length-dependent term): keep going
            # with LU for this matrix, and say so once.
            _warn_once("iteration matrix is not positive definite; using SuperLU for it")
            self._lu = SuperLUSolver()
            self._lu.factorize(A)

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._lu is not None:
            return self._lu.solve(b)
        if self._factor is None:
            raise LinearSolverError("solve() called before factorize()")
        return self._factor(b)


class SuperLUSolver:
    """Sparse LU (scipy SuperLU): the fallback when CHOLMOD is missing or A is not SPD."""

    def __init__(self) -> None:
        self._lu = None
        self.analyses = 0
        self.factorizations = 0

    def factorize(self, A: sp.csc_matrix) -> None:
        self.factorizations += 1
        self.analyses += 1
        try:
            self._lu = spla.splu(sp.csc_matrix(A))
        except RuntimeError as exc:
            raise LinearSolverError(f"iteration matrix is singular: {exc}") from None

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._lu is None:
            raise LinearSolverError("solve() called before factorize()")
        return self._lu.solve(b)


def _warn_once(msg: str) -> None:
    global _warned
    if not _warned:
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
        _warned = True


def make_solver(kind: str = "auto") -> CholmodSolver | SuperLUSolver:
    """A linear solver: ``"cholmod"``, ``"superlu"`` or ``"auto"`` (CHOLMOD if available)."""
    if kind == "superlu":
        return SuperLUSolver()
    if kind == "cholmod" or (kind == "auto" and HAVE_CHOLMOD):
        return CholmodSolver()
    if kind == "auto":
        _warn_once("scikit-sparse is not installed; falling back to scipy's SuperLU")
        return SuperLUSolver()
    raise ValueError(f"linear solver {kind!r}: must be 'auto', 'cholmod' or 'superlu'")
