"""Sparse linear solvers: CHOLMOD symbolic reuse, symmetry check, non-SPD fallback."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import tolerances as tol

from solvers import linear
from solvers.linear import CholmodSolver, LinearSolverError, SuperLUSolver, make_solver

needs_cholmod = pytest.mark.skipif(not linear.HAVE_CHOLMOD, reason="scikit-sparse missing")


def spd_chain(n: int, values_seed: int) -> sp.csc_matrix:
    """An SPD tridiagonal-plus-coupling matrix (fixed pattern, values from the seed)."""
    rng = np.random.default_rng(values_seed)
    k = rng.uniform(1.0, 3.0, n + 1)  # springs of a fixed-fixed chain
    main = k[:-1] + k[1:]
    off = -k[1:-1]
    A = sp.diags([off, main, off], [-1, 0, 1], format="lil")
    A[0, n - 1] = A[n - 1, 0] = -0.5  # a loop closure, as in the cable loop
    A = A.tocsc() + sp.diags(rng.uniform(0.5, 1.0, n))  # mass term: strictly SPD
    A = A.tocsc()
    A.sort_indices()
    return A


def relative_error(x, x_ref):
    return np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref)


@needs_cholmod
def test_cholmod_reuses_symbolic_analysis():
    A1, A2 = spd_chain(50, 1), spd_chain(50, 2)
    assert np.array_equal(A1.indptr, A2.indptr) and np.array_equal(A1.indices, A2.indices)
    assert abs(A1 - A2).max() > 0.1  # same pattern, different values
    b = np.random.default_rng(3).normal(size=50)
    s = CholmodSolver()
    s.factorize(A1)
    x1 = s.solve(b)
    s.factorize(A2)
    x2 = s.solve(b)
    assert s.analyses == 1 and s.factorizations == 2
    assert relative_error(x1, spla.spsolve(A1, b)) <= tol.LINEAR_SOLVE_RTOL
    assert relative_error(x2, spla.spsolve(A2, b)) <= tol.LINEAR_SOLVE_RTOL
    # a different pattern needs a new analysis
    A3 = spd_chain(60, 1)
    s.factorize(A3)
    assert s.analyses == 2
    b3 = np.ones(60)
    assert relative_error(s.solve(b3), spla.spsolve(A3, b3)) <= tol.LINEAR_SOLVE_RTOL


@needs_cholmod
def test_cholmod_rejects_non_symmetric_matrix():
    A = spd_chain(20, 1).tolil()
    A[2, 3] += 0.3
    with pytest.raises(LinearSolverError, match="not symmetric"):
        CholmodSolver().factorize(A.tocsc())


@needs_cholmod
@pytest.mark.parametrize("n", [3, 40])
def test_cholmod_indefinite_falls_back_to_superlu(monkeypatch, n):
    monkeypatch.setattr(linear, "_warned", False)  # the warning is issued once per process
    A = spd_chain(n, 4).tolil()
    A[n // 2, n // 2] = -5.0  # symmetric, indefinite, still non-singular
    A = A.tocsc()
    A.sort_indices()
    assert np.linalg.eigvalsh(A.toarray()).min() < 0.0
    b = np.arange(1.0, n + 1.0)
    s = CholmodSolver()
    with pytest.warns(RuntimeWarning, match="not positive definite"):
        s.factorize(A)
    x = s.solve(b)
    assert relative_error(x, spla.spsolve(A, b)) <= tol.LINEAR_SOLVE_RTOL
    # the next SPD matrix of the same pattern is Cholesky again, silently
    B = A.copy()
    B[n // 2, n // 2] = 5.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.factorize(B)
    assert s._lu is None and s.analyses == 1
    assert relative_error(s.solve(b), spla.spsolve(B, b)) <= tol.LINEAR_SOLVE_RTOL


def test_superlu_agrees_with_spsolve_and_cholmod():
    A = spd_chain(50, 5)
    b = np.random.default_rng(6).normal(size=50)
    lu = SuperLUSolver()
    lu.factorize(A)
    x = lu.solve(b)
    assert relative_error(x, spla.spsolve(A, b)) <= tol.LINEAR_SOLVE_RTOL
    if linear.HAVE_CHOLMOD:
        ch = CholmodSolver()
        ch.factorize(A)
        assert relative_error(ch.solve(b), x) <= tol.LINEAR_SOLVE_RTOL


def test_superlu_reports_singular_matrix():
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(LinearSolverError, match="singular"):
        SuperLUSolver().factorize(A)


def test_solve_before_factorize_is_an_error():
    with pytest.raises(LinearSolverError):
        SuperLUSolver().solve(np.ones(2))
    if linear.HAVE_CHOLMOD:
        with pytest.raises(LinearSolverError):
            CholmodSolver().solve(np.ones(2))


def test_make_solver_choices():
    assert isinstance(make_solver("superlu"), SuperLUSolver)
    if linear.HAVE_CHOLMOD:
        assert isinstance(make_solver("auto"), CholmodSolver)
    with pytest.raises(ValueError, match="linear solver"):
        make_solver("umfpack")
