"""The bordered-banded direct solver (solvers/banded.py) against a dense solve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from solvers import banded

# Random diagonally dominant matrices of condition < 1e2: a direct solve is exact to a
# few ulps of the solution's size.
SOLVE_RTOL = 1e-13


def bordered(nb, chain_lengths, b, seed=0, middle_border=False, shift=1.0):
    """A symmetric bordered-banded matrix: nb body DOFs, then chains of half-band b;
    each body couples to one or two chain ends (or to a middle row if asked)."""
    rng = np.random.default_rng(seed)
    n = nb + sum(chain_lengths)
    A = np.zeros((n, n))
    chains, s = [], nb
    for L in chain_lengths:
        for k in range(s, s + L):
            for d in range(b + 1):
                if k - d >= s:
                    A[k, k - d] = A[k - d, k] = rng.standard_normal()
        if nb:
            rows = [s, s + L - 1] + ([s + L // 2] if middle_border and L > 2 else [])
            for r in rows:
                c = rng.integers(nb)
                A[r, c] = A[c, r] = rng.standard_normal()
        chains.append((s, s + L))
        s += L
    for i in range(nb):
        for j in range(nb):
            A[i, j] = A[j, i] = rng.standard_normal()
    A += np.diag(shift * (np.abs(A).sum(1) + 1.0))
    S = sp.csc_matrix(A)
    S.sort_indices()
    return A, S, chains


def solve_with(A, S, nb, chains):
    ls = banded.structure(S.indptr, S.indices, nb, chains)
    z = np.zeros_like(S.data)
    status = banded.factor(ls, S.data.copy(), z, z, 0.0, 0.0)
    r = np.random.default_rng(1).standard_normal(A.shape[0])
    x = np.zeros_like(r)
    banded.solve(ls, r, x)
    return ls, status, x, np.linalg.solve(A, r)


@pytest.mark.parametrize(
    "nb, lengths, b, middle",
    [
        (3, [5, 7], 1, False),  # the axial string
        (3, [1, 2, 30], 1, False),  # chains of one and two DOFs
        (3, [5, 9, 1, 4, 7, 2], 1, False),  # more chains than advance in lockstep
        (3, [6, 9], 1, True),  # a border row inside a chain
        (4, [6, 9, 4], 3, False),  # the planar string's band
        (2, [10], 2, False),
        (0, [12], 3, False),  # no bodies
        (8, [], 1, False),  # no chains: the dense 8-DOF model
    ],
)
def test_solves_like_a_dense_solve(nb, lengths, b, middle):
    A, S, chains = bordered(nb, lengths, b, middle_border=middle)
    ls, status, x, ref = solve_with(A, S, nb, chains)
    assert status == 0
    assert ls.band == max(b, 1)
    # one column T^{-1} e_r per distinct border row
    assert len(ls.g_row) == len(set(ls.bor_row.tolist()))
    assert np.abs(x - ref).max() <= SOLVE_RTOL * np.abs(ref).max()


@pytest.mark.parametrize("b", [1, 3])
def test_indefinite_matrix_is_solved_and_its_negative_pivots_counted(b):
    A, S, chains = bordered(2, [8, 5], b, seed=3)
    A2 = A - 1.05 * np.diag(np.diag(A)) * (np.arange(A.shape[0]) % 3 == 0)
    S2 = sp.csc_matrix(A2)
    S2.sort_indices()
    ls, status, x, ref = solve_with(A2, S2, 2, chains)
    assert status == 0 and ls.info[0] > 0
    # no pivoting: exact while the pivots stay away from zero (condition ~1e3 here)
    assert np.abs(x - ref).max() <= 1e-11 * np.abs(ref).max()


def test_singular_matrix_is_reported():
    A, S, chains = bordered(2, [6], 1)
    ls = banded.structure(S.indptr, S.indices, 2, chains)
    zero = np.zeros_like(S.data)
    assert banded.factor(ls, zero, zero, zero, 1.0, 1.0) == 1


def test_structure_rejects_coupled_chains():
    A, S, chains = bordered(1, [4, 4], 1)
    A[2, 6] = A[6, 2] = 1.0  # interior DOF of chain 0 with one of chain 1
    S = sp.csc_matrix(A)
    with pytest.raises(ValueError, match="couples two spans"):
        banded.structure(S.indptr, S.indices, 1, chains)


def block_tridiagonal(nb, n_blocks, s=2, seed=5):
    """Chains of s x s blocks coupled to their neighbour blocks only (the planar string:
    (u, w) per node), bodies coupled to each chain's first and last block."""
    rng = np.random.default_rng(seed)
    n = nb + s * sum(n_blocks)
    A = np.zeros((n, n))
    chains, start = [], nb
    for N in n_blocks:
        for k in range(N):
            r = start + s * k
            blk = rng.standard_normal((s, s))
            A[r : r + s, r : r + s] += blk + blk.T
            if k:
                off = rng.standard_normal((s, s))
                A[r : r + s, r - s : r] = off
                A[r - s : r, r : r + s] = off.T
        for r in (start, start + 1, start + s * N - 1):
            c = rng.integers(nb)
            A[r, c] = A[c, r] = rng.standard_normal()
        chains.append((start, start + s * N))
        start += s * N
    A += np.diag(np.abs(A).sum(1) + 1.0)
    S = sp.csc_matrix(A)
    S.sort_indices()
    return A, S, chains


@pytest.mark.parametrize("n_blocks", [[12, 7, 1], [3], [30, 2], [5, 9, 1, 4, 7, 2]])
@pytest.mark.parametrize("s", [2, 3])  # 2 written out (the planar string), 3 the generic path
def test_block_tridiagonal_takes_the_corner_method(n_blocks, s):
    A, S, chains = block_tridiagonal(4, n_blocks, s=s)
    ls, status, x, ref = solve_with(A, S, 4, chains)
    assert status == 0 and ls.band == 2 * s - 1 and ls.blocks == s
    assert np.abs(x - ref).max() <= SOLVE_RTOL * np.abs(ref).max()


def indefinite_chains(nb, lengths, seed=7):
    """:func:`bordered`'s tridiagonal chains (the axial string) with the signs of the
    interior diagonal flipped at random: indefinite, and still strictly diagonally
    dominant by rows, so that every Schur complement of T is too and its pivots stay
    away from zero."""
    A, _, chains = bordered(nb, lengths, 1, seed=seed)
    signs = np.random.default_rng(seed + 1).choice([-1.0, 1.0], A.shape[0] - nb)
    A[np.arange(nb, A.shape[0]), np.arange(nb, A.shape[0])] *= signs
    return A, chains


def test_pivots_of_unequal_chains_count_the_negative_eigenvalues():
    # The chains' pivots are taken in lockstep (solvers.banded._top_down): each chain's
    # LDL^T must still be its own.  Sylvester's law of inertia: the negative pivots of T
    # are exactly its negative eigenvalues (T is the interior block, after the bodies).
    nb, lengths = 3, [9, 4, 13, 1]
    A, chains = indefinite_chains(nb, lengths)
    S = sp.csc_matrix(A)
    S.sort_indices()
    ls, status, x, ref = solve_with(A, S, nb, chains)
    assert status == 0 and ls.blocks == 1
    negative = int((np.linalg.eigvalsh(A[nb:, nb:]) < 0.0).sum())
    assert negative > 0 and ls.info[0] == negative
    # pivots well away from zero (diagonal dominance): exact to a few ulps times the
    # condition number (~1e1 here)
    assert np.abs(x - ref).max() <= 1e-12 * np.abs(ref).max()


def test_a_zero_pivot_deep_in_a_later_chain_is_reported():
    # rows 5 and 6 of the longest chain: decoupled from row 4, T[5:7, 5:7] = [[1, 1],
    # [1, 1]], so pivot 6 is 1 - 1 * 1 / 1 = 0 exactly, after the shorter chains ended
    nb, lengths = 2, [3, 4, 10]
    A, chains = indefinite_chains(nb, lengths, seed=11)
    lo = chains[2][0]
    A[lo + 5, lo + 4] = A[lo + 4, lo + 5] = 0.0
    A[lo + 5, lo + 5] = A[lo + 6, lo + 6] = 1.0
    A[lo + 6, lo + 5] = A[lo + 5, lo + 6] = 1.0
    S = sp.csc_matrix(A)
    S.sort_indices()
    ls = banded.structure(S.indptr, S.indices, nb, chains)
    z = np.zeros_like(S.data)
    assert banded.factor(ls, S.data.copy(), z, z, 0.0, 0.0) == 1
    A[lo + 6, lo + 6] = 1.5  # the same matrix with pivot 6 = 0.5 factorises
    S = sp.csc_matrix(A)
    S.sort_indices()
    assert banded.factor(ls, S.data.copy(), z, z, 0.0, 0.0) == 0


@pytest.mark.parametrize("s", [1, 2, 3])
def test_chains_solved_in_lockstep_are_the_same_bits_as_one_by_one(s):
    """The chains' solves advance LOCKSTEP chains at a time (banded._chains_solve): more
    chains than that, of unequal lengths (one of a single block), give the same bits as
    each chain's own solve (banded._block_solve) in turn."""
    n_blocks = [5, 9, 1, 4, 7, 2, 6]
    assert len(n_blocks) > banded.LOCKSTEP
    if s == 1:
        A, S, chains = bordered(3, n_blocks, 1, seed=3)
    else:
        A, S, chains = block_tridiagonal(3, n_blocks, s=s, seed=3)
    ls, status, _, _ = solve_with(A, S, 3, chains)
    assert status == 0 and ls.blocks == s
    y0 = np.random.default_rng(2).standard_normal(ls.y.shape[0])
    together, alone = y0.copy(), y0.copy()
    banded._chains_solve(ls, together)
    for lo, hi in zip(ls.chain_lo, ls.chain_hi, strict=True):
        banded._block_solve(ls, alone, lo, hi)
    assert np.array_equal(together, alone)
    Ti = np.linalg.inv(A[3:, 3:])  # and both are T^-1 y
    assert np.abs(together - Ti @ y0).max() <= SOLVE_RTOL * np.abs(Ti @ y0).max()
