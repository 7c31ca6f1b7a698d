"""Direct solver for bordered-banded symmetric systems, compiled (docs/theory.md, 4.3).

The iteration matrices of the cable models have one structure: a few body DOFs
(carriages, wheels, vehicle) first, then the interior DOFs of every span, ordered
span by span and node by node, so that inside a span each DOF couples only to
neighbours within a half-bandwidth ``b`` (1 for the axial string, 3 for the planar
one with (u, w) per node), and spans couple to each other only through the bodies:

    S = [[D, B^T],      D: body block (nb x nb, dense),
         [B,  T ]],     T: banded (one independent band, a "chain", per span), B: border.

``S x = r`` is solved by a banded LDL^T of T, the Schur complement
``Z = D - B^T T^{-1} B`` on the body DOFs, ``x_b = Z^{-1}(r_b - B^T T^{-1} r_i)`` and
``x_i = T^{-1}(r_i - B x_b)``: O(n b^2) per factorisation, exact.  With no interior
DOFs (the 8-DOF model) it is a dense solve.

Two ways to the Schur complement:

* in general ``W = T^{-1} B`` is formed, one chain solve per body column and chain
  it touches;
* for a tridiagonal T whose border rows are chain ends (the axial string), ``T^{-1} B``
  lies in the span of each chain's two end columns ``g_lo = T^{-1} e_lo`` and
  ``g_hi = T^{-1} e_hi``, which the factors give in passes without divisions: with
  L's subdiagonal l and ``p_k = prod_{j <= k} (-l_j)``, ``(L^{-1} e_lo)_k = p_k``, so
  ``g_lo = L^{-T} D^{-1} p`` and ``g_hi = L^{-T} D^{-1} e_hi``.

:func:`structure` analyses a CSC pattern once; :func:`factor` and :func:`solve` are the
linear-solver kernels that the time loop (:mod:`solvers.loop`) calls.  The factors live
in the structure's arrays, overwritten in place.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["Banded", "structure", "factor", "solve"]


class Banded(NamedTuple):
    """Where the entries of the pattern go, and the factor's storage."""

    nb: int  # body DOFs (first)
    band: int  # half-bandwidth b of the interior block
    diag: np.ndarray  # (ni,) CSC position of T[k, k]
    low_pos: np.ndarray  # (n_low,) CSC positions of T[k, k - d], d = 1..b
    low_k: np.ndarray  # (n_low,) k
    low_d: np.ndarray  # (n_low,) d
    bor_pos: np.ndarray  # border entries S[interior row, body col]: position, row, col
    bor_row: np.ndarray
    bor_col: np.ndarray
    body_pos: np.ndarray  # body block entries: position, i, j
    body_i: np.ndarray
    body_j: np.ndarray
    chain_lo: np.ndarray  # (n_chains,) interior index range of each chain
    chain_hi: np.ndarray
    col_chain: np.ndarray  # (nb, n_chains) 1 where body column c has border entries
    bor_chain: np.ndarray  # (n_bor,) chain of each border entry's row
    bor_end: np.ndarray  # (n_bor,) 0: its row is its chain's first DOF, 1: its last
    ends: int  # 1: tridiagonal with border rows at chain ends (the end-column method)
    # factor storage (overwritten by factor)
    L: np.ndarray  # (ni, b + 1): L[k, d] = L(k, k - d) for d >= 1, L[k, 0] = 1 / D(k)
    Wt: np.ndarray  # (nb, ni) W^T, one contiguous row per body DOF (general method)
    g_lo: np.ndarray  # (ni,) T^{-1} e_lo of each chain, on its range (end-column method)
    g_hi: np.ndarray  # (ni,) T^{-1} e_hi of each chain
    Z: np.ndarray  # (nb, nb): the Schur complement's inverse after factor
    Bd: np.ndarray  # (n_bor,) border values of the factorised matrix
    y: np.ndarray  # (ni,) scratch of solve
    z: np.ndarray  # (nb,) scratch of solve
    info: np.ndarray  # (2,) int64: negative pivots of the last factorisation; count


def structure(
    indptr: np.ndarray, indices: np.ndarray, nb: int, chains: list[tuple[int, int]]
) -> Banded:
    """Analyse a symmetric CSC pattern with ``nb`` body DOFs first.

    ``chains`` are the (start, stop) global DOF ranges of the spans' interior DOFs, in
    order and covering ``[nb, n)``.  Raises ValueError when an interior entry couples two
    chains; the half-bandwidth is the largest |i - j| inside a chain.
    """
    n = len(indptr) - 1
    ni = n - nb
    lo = np.array([c[0] - nb for c in chains], dtype=np.int64)
    hi = np.array([c[1] - nb for c in chains], dtype=np.int64)
    if ni and (lo[0] != 0 or hi[-1] != ni or np.any(lo[1:] != hi[:-1]) or np.any(hi <= lo)):
        raise ValueError(f"chains {chains} do not tile the interior DOFs [{nb}, {n})")
    chain_of = np.repeat(np.arange(len(chains)), hi - lo)
    diag = -np.ones(ni, dtype=np.int64)
    low, bor, body = [], [], []
    band = 0
    for j in range(n):
        for p in range(indptr[j], indptr[j + 1]):
            i = int(indices[p])
            if i < nb and j < nb:
                body.append((p, i, j))
            elif i >= nb and j < nb:
                bor.append((p, i - nb, j))
            elif i >= nb and j >= nb:
                ki, kj = i - nb, j - nb
                if chain_of[ki] != chain_of[kj]:
                    raise ValueError(f"entry ({i}, {j}) couples two spans' interior DOFs")
                if i == j:
                    diag[ki] = p
                elif i > j:
                    low.append((p, ki, ki - kj))
                    band = max(band, ki - kj)
    if (diag < 0).any():
        raise ValueError("a diagonal entry is missing from the pattern")
    low_a = np.array(low, dtype=np.int64).reshape(-1, 3)
    bor_a = np.array(bor, dtype=np.int64).reshape(-1, 3)
    body_a = np.array(body, dtype=np.int64).reshape(-1, 3)
    col_chain = np.zeros((nb, len(chains)), dtype=np.int64)
    for r, c in zip(bor_a[:, 1], bor_a[:, 2], strict=True):
        col_chain[c, chain_of[r]] = 1
    bor_chain = chain_of[bor_a[:, 1]] if len(bor_a) else np.zeros(0, dtype=np.int64)
    at_start = bor_a[:, 1] == lo[bor_chain] if len(bor_a) else np.zeros(0, dtype=bool)
    at_end = bor_a[:, 1] == hi[bor_chain] - 1 if len(bor_a) else np.zeros(0, dtype=bool)
    ends = int(band <= 1 and bool(np.all(at_start | at_end)))
    return Banded(
        nb,
        max(band, 1),
        diag,
        low_a[:, 0].copy(),
        low_a[:, 1].copy(),
        low_a[:, 2].copy(),
        bor_a[:, 0].copy(),
        bor_a[:, 1].copy(),
        bor_a[:, 2].copy(),
        body_a[:, 0].copy(),
        body_a[:, 1].copy(),
        body_a[:, 2].copy(),
        lo,
        hi,
        col_chain,
        np.asarray(bor_chain, dtype=np.int64),
        np.where(at_start, 0, 1).astype(np.int64),
        ends,
        np.zeros((ni, max(band, 1) + 1)),
        np.zeros((nb, 0 if ends else ni)),
        np.zeros(ni if ends else 0),
        np.zeros(ni if ends else 0),
        np.zeros((nb, nb)),
        np.zeros(len(bor_a)),
        np.zeros(ni),
        np.zeros(nb),
        np.zeros(2, dtype=np.int64),
    )


@njit(cache=True)
def _band_solve(L, y, lo, hi, b):
    """In place: y[lo:hi] <- T^{-1} y[lo:hi] for one chain (factors in L)."""
    if b == 1:  # tridiagonal: forward, then backward with the pivots' inverses
        for k in range(lo + 1, hi):
            y[k] -= L[k, 1] * y[k - 1]
        y[hi - 1] *= L[hi - 1, 0]
        for k in range(hi - 2, lo - 1, -1):
            y[k] = y[k] * L[k, 0] - L[k + 1, 1] * y[k + 1]
        return
    for k in range(lo + 1, hi):
        s = y[k]
        for d in range(1, min(b, k - lo) + 1):
            s -= L[k, d] * y[k - d]
        y[k] = s
    for k in range(lo, hi):
        y[k] *= L[k, 0]
    for k in range(hi - 2, lo - 1, -1):
        s = y[k]
        for d in range(1, min(b, hi - 1 - k) + 1):
            s -= L[k + d, d] * y[k + d]
        y[k] = s


@njit(cache=True)
def _invert(Z):
    """In place: Z <- Z^{-1} by Gauss-Jordan with partial pivoting (Z is small: the
    body DOFs).  Returns 1 if Z is singular to working precision, else 0."""
    n = Z.shape[0]
    A = np.zeros((n, 2 * n))
    A[:, :n] = Z
    scale = 0.0
    for i in range(n):
        A[i, n + i] = 1.0
        for j in range(n):
            scale = max(scale, abs(Z[i, j]))
    if not (scale > 0.0 and np.isfinite(scale)):
        return 1
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(A[i, c]) > abs(A[piv, c]):
                piv = i
        if not abs(A[piv, c]) > 1e-14 * scale:
            return 1
        if piv != c:
            for j in range(2 * n):
                A[c, j], A[piv, j] = A[piv, j], A[c, j]
        inv = 1.0 / A[c, c]
        for j in range(2 * n):
            A[c, j] *= inv
        for i in range(n):
            if i != c and A[i, c] != 0.0:
                f = A[i, c]
                for j in range(2 * n):
                    A[i, j] -= f * A[c, j]
    Z[:, :] = A[:, n:]
    return 0


@njit(cache=True)
def _ldl(ls, M, C, K, cc, ck):
    """Banded LDL^T of T (data of M + cc C + ck K) into ls.L; returns (status, negative
    pivots): status 1 if a pivot is zero or not finite."""
    b = ls.band
    L = ls.L
    ni = L.shape[0]
    L[:, :] = 0.0
    for k in range(ni):
        p = ls.diag[k]
        L[k, 0] = M[p] + cc * C[p] + ck * K[p]
    for e in range(ls.low_pos.shape[0]):
        p = ls.low_pos[e]
        L[ls.low_k[e], ls.low_d[e]] = M[p] + cc * C[p] + ck * K[p]
    bad = 0
    if b == 1:  # L(k, k-1) = T(k, k-1) / D(k-1), D(k) = T(k, k) - L(k, k-1) T(k, k-1)
        for k in range(ni):
            s = L[k, 0]
            if k > 0:
                off = L[k, 1]
                lk = off * L[k - 1, 0]
                L[k, 1] = lk
                s -= lk * off
            if not (s != 0.0 and np.isfinite(s)):
                return 1, bad
            if s < 0.0:
                bad += 1
            L[k, 0] = 1.0 / s
        return 0, bad
    # row by row: L(k, j) = (T(k, j) - sum_{p < j} L(k, p) D(p) L(j, p)) / D(j)
    for k in range(ni):
        for d in range(b, 0, -1):  # j = k - d, from the farthest
            j = k - d
            if j < 0:
                continue
            s = L[k, d]
            for e in range(d + 1, b + 1):  # p = k - e < j; j - p = e - d <= b
                p = k - e
                if p < 0:
                    continue
                s -= L[k, e] * L[j, e - d] / L[p, 0]  # L(k, p) L(j, p) D(p)
            L[k, d] = s * L[j, 0]
        s = L[k, 0]
        for d in range(1, min(b, k) + 1):
            s -= L[k, d] * L[k, d] / L[k - d, 0]
        if not (s != 0.0 and np.isfinite(s)):
            return 1, bad
        if s < 0.0:
            bad += 1
        L[k, 0] = 1.0 / s
    return 0, bad


@njit(cache=True)
def _end_columns(ls):
    """g_lo = T^{-1} e_lo and g_hi = T^{-1} e_hi of every chain (tridiagonal T), and the
    Schur update Z -= B^T T^{-1} B from their end entries."""
    L, glo, ghi = ls.L, ls.g_lo, ls.g_hi
    for c_ in range(ls.chain_lo.shape[0]):
        lo, hi = ls.chain_lo[c_], ls.chain_hi[c_]
        prod = 1.0
        glo[lo] = 1.0  # forward: L^{-1} e_lo = p
        for k in range(lo + 1, hi):
            prod *= -L[k, 1]
            glo[k] = prod
        glo[hi - 1] *= L[hi - 1, 0]
        ghi[hi - 1] = L[hi - 1, 0]
        for k in range(hi - 2, lo - 1, -1):  # backward: L^{-T} D^{-1}
            lk = L[k + 1, 1]
            glo[k] = glo[k] * L[k, 0] - lk * glo[k + 1]
            ghi[k] = -lk * ghi[k + 1]
    nbor = ls.bor_pos.shape[0]
    for e1 in range(nbor):
        c1, ch = ls.bor_col[e1], ls.bor_chain[e1]
        lo, hi = ls.chain_lo[ch], ls.chain_hi[ch]
        for e2 in range(nbor):
            if ls.bor_chain[e2] == ch:
                g = ls.g_lo if ls.bor_end[e2] == 0 else ls.g_hi
                gv = g[lo] if ls.bor_end[e1] == 0 else g[hi - 1]
                ls.Z[c1, ls.bor_col[e2]] -= ls.Bd[e1] * gv * ls.Bd[e2]


@njit(cache=True)
def factor(ls, M, C, K, cc, ck):
    """Factorise S = M + cc C + ck K (data arrays on the analysed pattern).

    Returns 0, or 1 if a pivot is zero or not finite (the matrix is singular to working
    precision).  Negative pivots (an indefinite S) are allowed and counted in
    ``ls.info``: LDL^T without pivoting stays exact for them, but they are reported.
    """
    nb, b = ls.nb, ls.band
    status, bad = _ldl(ls, M, C, K, cc, ck)
    if status:
        return 1
    Z = ls.Z
    Z[:, :] = 0.0
    for e in range(ls.body_pos.shape[0]):
        p = ls.body_pos[e]
        Z[ls.body_i[e], ls.body_j[e]] = M[p] + cc * C[p] + ck * K[p]
    for e in range(ls.bor_pos.shape[0]):
        p = ls.bor_pos[e]
        ls.Bd[e] = M[p] + cc * C[p] + ck * K[p]
    if ls.ends:
        _end_columns(ls)
    else:
        Wt = ls.Wt
        Wt[:, :] = 0.0
        for e in range(ls.bor_pos.shape[0]):
            Wt[ls.bor_col[e], ls.bor_row[e]] = ls.Bd[e]
        for c in range(nb):
            row = Wt[c]
            for s_ in range(ls.chain_lo.shape[0]):
                if ls.col_chain[c, s_]:
                    _band_solve(ls.L, row, ls.chain_lo[s_], ls.chain_hi[s_], b)
        for e in range(ls.bor_pos.shape[0]):  # Z = D - B^T W, B sparse
            val = ls.Bd[e]
            r = ls.bor_row[e]
            for c2 in range(nb):
                Z[ls.bor_col[e], c2] -= val * Wt[c2, r]
    if nb > 0 and _invert(Z) != 0:
        return 1
    ls.info[0] = bad
    ls.info[1] += 1
    return 0


@njit(cache=True)
def solve(ls, r, x):
    """x = S^{-1} r with the factors of :func:`factor`. Returns 0."""
    nb, b = ls.nb, ls.band
    ni = ls.y.shape[0]
    y = ls.y
    for k in range(ni):
        y[k] = r[nb + k]
    for s_ in range(ls.chain_lo.shape[0]):
        _band_solve(ls.L, y, ls.chain_lo[s_], ls.chain_hi[s_], b)
    z = ls.z
    for c in range(nb):
        z[c] = r[c]
    for e in range(ls.bor_pos.shape[0]):  # z = r_b - B^T y
        z[ls.bor_col[e]] -= ls.Bd[e] * y[ls.bor_row[e]]
    for c in range(nb):  # x_b = Z^{-1} z
        s = 0.0
        for c2 in range(nb):
            s += ls.Z[c, c2] * z[c2]
        x[c] = s
    for k in range(ni):
        x[nb + k] = y[k]
    if ls.ends:  # x_i = y - T^{-1} B x_b, B x_b only at chain ends
        for e in range(ls.bor_pos.shape[0]):
            f = ls.Bd[e] * x[ls.bor_col[e]]
            if f == 0.0:
                continue
            ch = ls.bor_chain[e]
            g = ls.g_lo if ls.bor_end[e] == 0 else ls.g_hi
            for k in range(ls.chain_lo[ch], ls.chain_hi[ch]):
                x[nb + k] -= f * g[k]
    else:  # x_i = y - W x_b
        for c in range(nb):
            xb = x[c]
            if xb != 0.0:
                for k in range(ni):
                    x[nb + k] -= xb * ls.Wt[c, k]
    return 0
