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

``T^{-1} B`` is formed from the columns ``g_r = T^{-1} e_r`` of the border rows r (the
few rows of each chain that couple to a body: its first and last node's): the forward
substitution of ``e_r`` starts at r, so a column near a chain's end costs one pass.  Then
``Z = D - sum B(r1, c1) g_r2[r1] B(r2, c2)`` and ``x_i = y - sum_e g_r(e) B_e x_b[c_e]``.

:func:`structure` analyses a CSC pattern once; :func:`factor` and :func:`solve` are the
linear-solver kernels that the time loop (:mod:`solvers.loop`) calls.  The factors live
in the structure's arrays, overwritten in place.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)

# unsigned row indices in the recurrences: no negative-index wraparound (as fem.kernels.U)
U = np.uint64

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = ["Banded", "structure", "factor", "solve"]


class Banded(NamedTuple):
    """Where the entries of the pattern go, and the factor's storage."""

    nb: int  # body DOFs (first)
    band: int  # half-bandwidth b of the interior block
    # (ni, b + 1): CSC position of T[k, k - d] (-1: not in the pattern), in the band
    # storage's order, so that one sequential pass fills it
    band_pos: np.ndarray
    bor_pos: np.ndarray  # border entries S[interior row, body col]: position, row, col
    bor_row: np.ndarray
    bor_col: np.ndarray
    bor_g: np.ndarray  # (n_bor,) index of the border entry's row among the border rows
    body_pos: np.ndarray  # body block entries: position, i, j
    body_i: np.ndarray
    body_j: np.ndarray
    chain_lo: np.ndarray  # (n_chains,) interior index range of each chain
    chain_hi: np.ndarray
    g_row: np.ndarray  # (n_g,) the distinct border rows
    g_lo: np.ndarray  # (n_g,) their chain's range
    g_hi: np.ndarray
    # the corner method (block tridiagonal T, border rows in each chain's end blocks)
    blocks: int  # block size s (1: the axial string, 2: the planar one); 0: not used
    bor_end: np.ndarray  # (n_bor,) 0: the entry's row is in its chain's first block, 1: last
    bor_off: np.ndarray  # (n_bor,) the row's place in its block
    bor_chain: np.ndarray  # (n_bor,) its chain
    # factor storage (overwritten by factor)
    L: np.ndarray  # (ni, b + 1): L[k, d] = L(k, k - d) for d >= 1, L[k, 0] = 1 / D(k)
    G: np.ndarray  # (n_g, ni): g_r = T^{-1} e_r on its chain's range
    Z: np.ndarray  # (nb, nb): the Schur complement's inverse after factor
    Bd: np.ndarray  # (n_bor,) border values of the factorised matrix
    lb: np.ndarray  # (n_blk, s, s): block L(k, k-1) (corner method)
    dinv: np.ndarray  # (n_blk, s, s): block D(k)^{-1}
    corner: np.ndarray  # (n_chains, 2, 2, s, s): the end blocks of each chain's T^{-1}
    work: np.ndarray  # (4, s, s) scratch of factor
    y: np.ndarray  # (ni,) scratch of solve
    z: np.ndarray  # (nb,) scratch of solve
    u: np.ndarray  # (b + 1,) scratch of factor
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
    band = max(band, 1)
    low_a = np.array(low, dtype=np.int64).reshape(-1, 3)
    band_pos = -np.ones((ni, band + 1), dtype=np.int64)
    band_pos[:, 0] = diag
    band_pos[low_a[:, 1], low_a[:, 2]] = low_a[:, 0]
    bor_a = np.array(bor, dtype=np.int64).reshape(-1, 3)
    body_a = np.array(body, dtype=np.int64).reshape(-1, 3)
    g_row, bor_g = np.unique(bor_a[:, 1], return_inverse=True)
    g_chain = chain_of[g_row] if len(g_row) else np.zeros(0, dtype=np.int64)
    # block tridiagonal with blocks of s = (b + 1) / 2 DOFs, border rows in end blocks?
    s = (band + 1) // 2
    blocks = 0
    if 2 * s - 1 == band and np.all((hi - lo) % s == 0):
        blk = (np.arange(ni) - lo[chain_of]) // s if ni else np.zeros(0, dtype=np.int64)
        nblk = ((hi - lo) // s)[chain_of] if ni else np.zeros(0, dtype=np.int64)
        ok = all(abs(blk[ki] - blk[ki - d]) <= 1 for _, ki, d in low_a)
        rows = bor_a[:, 1]
        ends = (blk[rows] == 0) | (blk[rows] == nblk[rows] - 1) if len(rows) else np.ones(0, bool)
        if ok and np.all(ends):
            blocks = s
    if blocks and len(bor_a):
        rows = bor_a[:, 1]
        bor_end = np.where(blk[rows] == 0, 0, 1).astype(np.int64)
        bor_off = ((rows - lo[chain_of[rows]]) % s).astype(np.int64)
        bor_chain = chain_of[rows].astype(np.int64)
    else:
        bor_end = bor_off = bor_chain = np.zeros(len(bor_a), dtype=np.int64)
    sb = max(blocks, 1)
    return Banded(
        nb,
        band,
        band_pos,
        bor_a[:, 0].copy(),
        bor_a[:, 1].copy(),
        bor_a[:, 2].copy(),
        bor_g.astype(np.int64).reshape(-1),
        body_a[:, 0].copy(),
        body_a[:, 1].copy(),
        body_a[:, 2].copy(),
        lo,
        hi,
        g_row.astype(np.int64),
        lo[g_chain].astype(np.int64),
        hi[g_chain].astype(np.int64),
        blocks,
        bor_end,
        bor_off,
        bor_chain,
        np.zeros((ni, band + 1)),
        np.zeros((0 if blocks else len(g_row), ni)),
        np.zeros((nb, nb)),
        np.zeros(len(bor_a)),
        np.zeros((ni // sb if blocks else 0, sb, sb)),
        np.zeros((ni // sb if blocks else 0, sb, sb)),
        np.zeros((len(chains), 2, 2, sb, sb)),
        np.zeros((4, sb, sb)),
        np.zeros(ni),
        np.zeros(nb),
        np.zeros(band + 1),
        np.zeros(2, dtype=np.int64),
    )


@njit(cache=True, _nrt=False)
def _band_solve(L, y, lo, hi, b):
    """In place: y[lo:hi] <- T^{-1} y[lo:hi] for one chain (factors in L)."""
    if b == 1:  # tridiagonal: forward, then backward with the pivots' inverses
        prev = y[lo]  # the recurrences carry their last value in a register (see _chains1)
        for k in range(lo + 1, hi):
            prev = y[k] - L[k, 1] * prev
            y[k] = prev
        prev *= L[hi - 1, 0]
        y[hi - 1] = prev
        for k in range(hi - 2, lo - 1, -1):
            prev = y[k] * L[k, 0] - L[k + 1, 1] * prev
            y[k] = prev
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


@njit(cache=True, _nrt=True)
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


@njit(cache=True, _nrt=False)
def _fill(ls, M, C, K, cc, ck):
    """The band of T (data of M + cc C + ck K) into ls.L: L[k, d] = T(k, k - d).

    One pass in storage order through ``band_pos`` (the positions of row k's entries
    are those of CSC column k, next to one another).  Measured against zeroing the band
    and scattering the entries into it: 9 against 24 us for the planar cable at 512
    elements per span, the factorisation 44 against 57 us."""
    L, pos = ls.L, ls.band_pos
    for k in range(L.shape[0]):
        for d in range(L.shape[1]):
            p = pos[k, d]
            if p >= 0:
                u = U(p)
                L[k, d] = M[u] + cc * C[u] + ck * K[u]
            else:
                L[k, d] = 0.0


@njit(cache=True, _nrt=False)
def _ldl(ls, M, C, K, cc, ck):
    """Banded LDL^T of T (data of M + cc C + ck K) into ls.L; returns (status, negative
    pivots): status 1 if a pivot is zero or not finite.  One division per row: with
    U(k, j) = L(k, j) D(j), ``U(k, j) = T(k, j) - sum_{p < j} U(k, p) L(j, p)`` and
    ``D(k) = T(k, k) - sum_j U(k, j) L(k, j)``."""
    b = ls.band
    L = ls.L
    ni = L.shape[0]
    _fill(ls, M, C, K, cc, ck)
    bad = 0
    u = ls.u
    for k in range(ni):
        for d in range(b, 0, -1):  # j = k - d, from the farthest: U(k, j) into u[d]
            j = k - d
            if j < 0:
                u[d] = 0.0
                continue
            s = L[k, d]
            for e in range(d + 1, b + 1):  # p = k - e < j
                s -= u[e] * L[j, e - d]
            u[d] = s
        s = L[k, 0]
        for d in range(1, b + 1):
            if k - d < 0:
                break
            lk = u[d] * L[k - d, 0]
            L[k, d] = lk
            s -= u[d] * lk
        if not (s != 0.0 and np.isfinite(s)):
            return 1, bad
        if s < 0.0:
            bad += 1
        L[k, 0] = 1.0 / s
    return 0, bad


@njit(cache=True, _nrt=False)
def _border_columns(ls):
    """g_r = T^{-1} e_r for every border row r, on its chain's range."""
    L, G, b = ls.L, ls.G, ls.band
    for c in range(ls.g_row.shape[0]):
        r, lo, hi = ls.g_row[c], ls.g_lo[c], ls.g_hi[c]
        g = G[c]
        for k in range(lo, hi):
            g[k] = 0.0
        g[r] = 1.0
        for k in range(r + 1, hi):  # forward: L^{-1} e_r is zero above r
            s = 0.0
            for d in range(1, min(b, k - r) + 1):
                s -= L[k, d] * g[k - d]
            g[k] = s
        for k in range(r, hi):
            g[k] *= L[k, 0]
        for k in range(hi - 2, lo - 1, -1):  # backward: L^{-T}
            s = g[k]
            for d in range(1, min(b, hi - 1 - k) + 1):
                s -= L[k + d, d] * g[k + d]
            g[k] = s


@njit(cache=True, _nrt=False)
def _mm(A, B, out, transpose_b):
    """out = A B (or A B^T) for small square blocks."""
    s = A.shape[0]
    for i in range(s):
        for j in range(s):
            acc = 0.0
            for k in range(s):
                acc += A[i, k] * (B[j, k] if transpose_b else B[k, j])
            out[i, j] = acc


@njit(cache=True, inline="always", _nrt=False)
def _pivot1(L, lb, dinv, kb, first):
    """Row kb's pivot of a chain of 1 x 1 blocks: l(k) = T(k, k-1) / D(k-1),
    D(k) = T(k, k) - l(k) T(k, k-1).  Returns -1 if it is zero or not finite, 1 if it is
    negative, else 0."""
    d = L[kb, 0]
    if first:
        lb[kb, 0, 0] = 0.0
    else:
        off = L[kb, 1]
        lk = off * dinv[kb - U(1), 0, 0]
        lb[kb, 0, 0] = lk
        d -= lk * off
    if not (d != 0.0 and np.isfinite(d)):
        return -1
    dinv[kb, 0, 0] = 1.0 / d
    return 1 if d < 0.0 else 0


@njit(cache=True, inline="always", _nrt=False)
def _pivot2(L, lb, dinv, kb, first):
    """Block kb's pivot of a chain of 2 x 2 blocks, written out (as :func:`_pivot1`;
    returns -1, or the number of negative diagonal entries of D(k))."""
    r = U(2) * kb
    r1 = r + U(1)
    t00, t10, t11 = L[r, 0], L[r1, 1], L[r1, 0]
    t01 = t10
    if first:
        lb[kb, 0, 0], lb[kb, 0, 1], lb[kb, 1, 0], lb[kb, 1, 1] = 0.0, 0.0, 0.0, 0.0
    else:
        # T(k, k-1) entries: (r, r-2), (r, r-1), (r+1, r-2), (r+1, r-1)
        a00, a01, a10, a11 = L[r, 2], L[r, 1], L[r1, 3], L[r1, 2]
        k0 = kb - U(1)
        e00, e01, e10, e11 = dinv[k0, 0, 0], dinv[k0, 0, 1], dinv[k0, 1, 0], dinv[k0, 1, 1]
        l00 = a00 * e00 + a01 * e10
        l01 = a00 * e01 + a01 * e11
        l10 = a10 * e00 + a11 * e10
        l11 = a10 * e01 + a11 * e11
        lb[kb, 0, 0], lb[kb, 0, 1], lb[kb, 1, 0], lb[kb, 1, 1] = l00, l01, l10, l11
        t00 -= l00 * a00 + l01 * a01
        t01 -= l00 * a10 + l01 * a11
        t10 -= l10 * a00 + l11 * a01
        t11 -= l10 * a10 + l11 * a11
    det = t00 * t11 - t01 * t10
    if not (det != 0.0 and np.isfinite(det)):
        return -1
    ir = 1.0 / det
    dinv[kb, 0, 0], dinv[kb, 0, 1] = t11 * ir, -t01 * ir
    dinv[kb, 1, 0], dinv[kb, 1, 1] = -t10 * ir, t00 * ir
    return (1 if t00 < 0.0 else 0) + (1 if t11 < 0.0 else 0)


@njit(cache=True, _nrt=False)
def _top_down(ls):
    """The top-down block pivots of every chain for 1 x 1 and 2 x 2 blocks into ls.lb,
    ls.dinv; returns (status, negative pivots).

    The chains are independent, and each is a recurrence through a division: they are
    advanced in lockstep, one block of each chain in turn, so that the divisions of
    different chains overlap (axial, 512 per span: 9.7 -> 6-7 us, planar 18.3 -> 14-15;
    the same operations on each chain in the same order, the same bits).  Summing the
    corners (:func:`_corners`) in the same pass was tried: twice as slow."""
    L, lb, dinv, s = ls.L, ls.lb, ls.dinv, ls.blocks
    lo, hi = ls.chain_lo, ls.chain_hi
    nmax = 0
    for c in range(lo.shape[0]):
        nmax = max(nmax, (hi[c] - lo[c]) // s)
    bad = 0
    for j in range(nmax):
        for c in range(lo.shape[0]):
            b0 = lo[c] // s
            if j >= (hi[c] - lo[c]) // s:
                continue
            if s == 1:
                k = _pivot1(L, lb, dinv, U(b0 + j), j == 0)
            else:
                k = _pivot2(L, lb, dinv, U(b0 + j), j == 0)
            if k < 0:
                return 1, bad
            bad += k
    return 0, bad


@njit(cache=True, _nrt=False)
def _corners(ls, b0, nbk, cr, P, D):
    """The end blocks of one chain's T^{-1} from its top-down factors, in one pass:
    with P(k) = (L^{-1})(k, first) (P(first) = I, P(k) = -l(k) P(k-1)),
    T^-1(first, first) = sum_k P(k)^T D(k)^-1 P(k), T^-1(last, first) = D(last)^-1
    P(last), T^-1(last, last) = D(last)^-1.  P decays along the chain; entries below
    1e-150 are dropped (their terms are far below round-off, and denormals are slow)."""
    s = ls.blocks  # 2 or more: chains of 1 x 1 blocks take _corners1
    lb, dinv = ls.lb, ls.dinv
    kl = b0 + nbk - 1
    if s == 2:  # written out: the generic loops below, in the same order of operations
        p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0
        a00, a01 = dinv[b0, 0, 0], dinv[b0, 0, 1]
        a10, a11 = dinv[b0, 1, 0], dinv[b0, 1, 1]
        for kb in range(b0 + 1, b0 + nbk):
            l00, l01, l10, l11 = lb[kb, 0, 0], lb[kb, 0, 1], lb[kb, 1, 0], lb[kb, 1, 1]
            n00 = -(l00 * p00 + l01 * p10)
            n01 = -(l00 * p01 + l01 * p11)
            n10 = -(l10 * p00 + l11 * p10)
            n11 = -(l10 * p01 + l11 * p11)
            p00 = n00 if abs(n00) >= 1e-150 else 0.0
            p01 = n01 if abs(n01) >= 1e-150 else 0.0
            p10 = n10 if abs(n10) >= 1e-150 else 0.0
            p11 = n11 if abs(n11) >= 1e-150 else 0.0
            e00, e01, e10, e11 = dinv[kb, 0, 0], dinv[kb, 0, 1], dinv[kb, 1, 0], dinv[kb, 1, 1]
            d00 = e00 * p00 + e01 * p10
            d01 = e00 * p01 + e01 * p11
            d10 = e10 * p00 + e11 * p10
            d11 = e10 * p01 + e11 * p11
            a00 += p00 * d00 + p10 * d10
            a01 += p00 * d01 + p10 * d11
            a10 += p01 * d00 + p11 * d10
            a11 += p01 * d01 + p11 * d11
        A = cr[0, 0]
        A[0, 0], A[0, 1], A[1, 0], A[1, 1] = a00, a01, a10, a11
        e00, e01, e10, e11 = dinv[kl, 0, 0], dinv[kl, 0, 1], dinv[kl, 1, 0], dinv[kl, 1, 1]
        cr[1, 1, 0, 0], cr[1, 1, 0, 1], cr[1, 1, 1, 0], cr[1, 1, 1, 1] = e00, e01, e10, e11
        c00 = e00 * p00 + e01 * p10
        c01 = e00 * p01 + e01 * p11
        c10 = e10 * p00 + e11 * p10
        c11 = e10 * p01 + e11 * p11
        cr[1, 0, 0, 0], cr[1, 0, 0, 1], cr[1, 0, 1, 0], cr[1, 0, 1, 1] = c00, c01, c10, c11
        cr[0, 1, 0, 0], cr[0, 1, 0, 1], cr[0, 1, 1, 0], cr[0, 1, 1, 1] = c00, c10, c01, c11
        return
    for i in range(s):
        for j in range(s):
            P[i, j] = 1.0 if i == j else 0.0
    A = cr[0, 0]
    for i in range(s):
        for j in range(s):
            A[i, j] = dinv[b0, i, j]
    for kb in range(b0 + 1, b0 + nbk):
        _mm(lb[kb], P, D, False)
        for i in range(s):
            for j in range(s):
                v = -D[i, j]
                P[i, j] = v if abs(v) >= 1e-150 else 0.0
        _mm(dinv[kb], P, D, False)  # D^-1 P, then A += P^T (D^-1 P)
        for i in range(s):
            for j in range(s):
                acc = 0.0
                for q in range(s):
                    acc += P[q, i] * D[q, j]
                A[i, j] += acc
    _mm(dinv[kl], P, cr[1, 0], False)
    for i in range(s):
        for j in range(s):
            cr[1, 1, i, j] = dinv[kl, i, j]
            cr[0, 1, i, j] = cr[1, 0, j, i]


@njit(cache=True, inline="always", _nrt=False)
def _corner_row1(lb, dinv, k, p, acc):
    """One row of :func:`_corners`' 1 x 1 recurrence: P(k) = -l(k) P(k-1), flushed to
    zero below 1e-150, and the sum of P(k)^2 / D(k)."""
    p = -lb[k, 0, 0] * p
    if abs(p) < 1e-150:
        p = 0.0
    return p, acc + p * p * dinv[k, 0, 0]


@njit(cache=True, inline="always", _nrt=False)
def _corner_end1(ls, c, a, n, p, acc):
    """Chain c's end blocks of T^-1 from its recurrence's result (as :func:`_corners`)."""
    if n > 0:
        cr, dl = ls.corner[c], ls.dinv[a + n - 1, 0, 0]
        cr[0, 0, 0, 0] = acc
        cr[1, 1, 0, 0] = dl
        cr[1, 0, 0, 0] = cr[0, 1, 0, 0] = dl * p


@njit(cache=True, _nrt=False)
def _corners1(ls, c0):
    """:func:`_corners` of 1 x 1 blocks on chains c0 .. c0 + 3 at once (LOCKSTEP): each
    chain's multiply chain in its own registers, so that they overlap (the same
    operations in the same order for each chain: the same bits)."""
    lb, dinv = ls.lb, ls.dinv
    a0, n0 = _ends(ls, c0)
    a1, n1 = _ends(ls, c0 + 1)
    a2, n2 = _ends(ls, c0 + 2)
    a3, n3 = _ends(ls, c0 + 3)
    nmax = max(max(n0, n1), max(n2, n3))
    p0 = p1 = p2 = p3 = 1.0
    s0 = dinv[a0, 0, 0] if n0 > 0 else 0.0
    s1 = dinv[a1, 0, 0] if n1 > 0 else 0.0
    s2 = dinv[a2, 0, 0] if n2 > 0 else 0.0
    s3 = dinv[a3, 0, 0] if n3 > 0 else 0.0
    for j in range(1, nmax):
        if j < n0:
            p0, s0 = _corner_row1(lb, dinv, U(a0 + j), p0, s0)
        if j < n1:
            p1, s1 = _corner_row1(lb, dinv, U(a1 + j), p1, s1)
        if j < n2:
            p2, s2 = _corner_row1(lb, dinv, U(a2 + j), p2, s2)
        if j < n3:
            p3, s3 = _corner_row1(lb, dinv, U(a3 + j), p3, s3)
    _corner_end1(ls, c0, a0, n0, p0, s0)
    _corner_end1(ls, c0 + 1, a1, n1, p1, s1)
    _corner_end1(ls, c0 + 2, a2, n2, p2, s2)
    _corner_end1(ls, c0 + 3, a3, n3, p3, s3)


@njit(cache=True, _nrt=False)
def _corner_factor(ls, M, C, K, cc, ck):
    """Block LDL^T of a block tridiagonal T (blocks of ls.blocks DOFs) and the end blocks
    of each chain's T^{-1} (:func:`_corners`); l(k) = T(k, k-1) D(k-1)^-1.  Returns
    (status, negative pivots)."""
    s = ls.blocks
    L = ls.L  # the banded storage of T: L[k, d] = T(k, k - d), L[k, 0] = T(k, k)
    _fill(ls, M, C, K, cc, ck)
    lb, dinv, W = ls.lb, ls.dinv, ls.work
    T, Tl, D, P = W[0], W[1], W[2], W[3]
    bad = 0
    if s <= 2:
        status, bad = _top_down(ls)
        if status:
            return 1, bad
    for c in range(ls.chain_lo.shape[0]):
        lo, hi = ls.chain_lo[c], ls.chain_hi[c]
        b0, nbk = lo // s, (hi - lo) // s
        for kb in range(b0, b0 + nbk if s > 2 else b0):
            r0 = kb * s
            for i in range(s):  # T(k, k) and T(k, k-1) from the band
                for j in range(s):
                    T[i, j] = L[r0 + i, i - j] if i >= j else L[r0 + j, j - i]
                    Tl[i, j] = L[r0 + i, i + s - j] if kb > b0 else 0.0
            if kb > b0:  # l = T(k, k-1) D(k-1)^{-1}, D(k) = T(k, k) - l T(k, k-1)^T
                _mm(Tl, dinv[kb - 1], lb[kb], False)
                _mm(lb[kb], Tl, D, True)
                for i in range(s):
                    for j in range(s):
                        T[i, j] -= D[i, j]
            else:
                lb[kb, :, :] = 0.0
            for i in range(s):
                if T[i, i] < 0.0:
                    bad += 1
            # blocks of s > 2 DOFs (1 x 1 and 2 x 2 take _top_down)
            for i in range(s):
                for j in range(s):
                    dinv[kb, i, j] = T[i, j]
            if _invert(dinv[kb]) != 0:
                return 1, bad
        if s != 1:  # chains of 1 x 1 blocks: _corners1 below, in lockstep
            _corners(ls, b0, nbk, ls.corner[c], P, D)
    if s == 1:
        for c0 in range(0, ls.chain_lo.shape[0], LOCKSTEP):
            _corners1(ls, c0)
    return 0, bad


@njit(cache=True, _nrt=False)
def _block_solve(ls, y, lo, hi):
    """In place: y[lo:hi] <- T^{-1} y[lo:hi] with the block factors (one chain), blocks of
    any size.  Chains of 1 x 1 and 2 x 2 blocks are solved by :func:`_chains_solve` (their
    recurrences written out, in lockstep); this general loop gives them the same bits and
    is the tests' reference for them."""
    s = ls.blocks
    b0, nbk = lo // s, (hi - lo) // s
    lb, dinv = ls.lb, ls.dinv
    tmp = ls.work[3, 0]  # factor's scratch, free during a solve
    for kb in range(b0 + 1, b0 + nbk):
        r0 = kb * s
        for i in range(s):
            acc = 0.0
            for j in range(s):
                acc += lb[kb, i, j] * y[r0 - s + j]
            y[r0 + i] -= acc
    for kb in range(b0, b0 + nbk):
        r0 = kb * s
        for i in range(s):
            acc = 0.0
            for j in range(s):
                acc += dinv[kb, i, j] * y[r0 + j]
            tmp[i] = acc
        for i in range(s):
            y[r0 + i] = tmp[i]
    for kb in range(b0 + nbk - 2, b0 - 1, -1):
        r0 = kb * s
        for i in range(s):
            acc = 0.0
            for j in range(s):
                acc += lb[kb + 1, j, i] * y[r0 + s + j]
            y[r0 + i] -= acc


# chains solved together by _chains_solve: each one's recurrences in registers of their own
LOCKSTEP = 4


@njit(cache=True, inline="always", _nrt=False)
def _ends(ls, c):
    """First block and number of blocks of chain c (0 blocks if there is no chain c)."""
    if c >= ls.chain_lo.shape[0]:
        return 0, 0
    s = ls.blocks
    return ls.chain_lo[c] // s, (ls.chain_hi[c] - ls.chain_lo[c]) // s


@njit(cache=True, inline="always", _nrt=False)
def _fwd1(y, lb, k, p):
    """One forward row of 1 x 1 blocks: y(k) - l(k) y(k-1), stored and returned."""
    p = y[k] - lb[k, 0, 0] * p
    y[k] = p
    return p


@njit(cache=True, inline="always", _nrt=False)
def _back1(y, lb, dinv, k, k1, p):
    """One backward row of 1 x 1 blocks (k1 = k + 1): D(k)^-1 y(k) - l(k+1) y(k+1)."""
    p = y[k] * dinv[k, 0, 0] - lb[k1, 0, 0] * p
    y[k] = p
    return p


@njit(cache=True, _nrt=False)
def _chains1(ls, y, c0):
    """:func:`_block_solve` of 1 x 1 blocks on chains c0 .. c0 + 3 at once (LOCKSTEP).

    Each chain's forward and backward recurrence is a chain of dependent multiply-adds;
    one chain after another, the processor waits for each.  Advanced in lockstep, one
    row of each chain in turn, the recurrences of different chains overlap.  Every
    chain gets the same operations in the same order as alone: the same bits.  Rows are
    indexed unsigned (fem.kernels.U: no negative-index wraparound)."""
    lb, dinv = ls.lb, ls.dinv
    a0, n0 = _ends(ls, c0)
    a1, n1 = _ends(ls, c0 + 1)
    a2, n2 = _ends(ls, c0 + 2)
    a3, n3 = _ends(ls, c0 + 3)
    nmax = max(max(n0, n1), max(n2, n3))
    p0 = y[U(a0)] if n0 > 0 else 0.0
    p1 = y[U(a1)] if n1 > 0 else 0.0
    p2 = y[U(a2)] if n2 > 0 else 0.0
    p3 = y[U(a3)] if n3 > 0 else 0.0
    for j in range(1, nmax):  # forward: y(k) -= l(k) y(k-1)
        if j < n0:
            p0 = _fwd1(y, lb, U(a0 + j), p0)
        if j < n1:
            p1 = _fwd1(y, lb, U(a1 + j), p1)
        if j < n2:
            p2 = _fwd1(y, lb, U(a2 + j), p2)
        if j < n3:
            p3 = _fwd1(y, lb, U(a3 + j), p3)
    if n0 > 0:
        p0 *= dinv[a0 + n0 - 1, 0, 0]
        y[a0 + n0 - 1] = p0
    if n1 > 0:
        p1 *= dinv[a1 + n1 - 1, 0, 0]
        y[a1 + n1 - 1] = p1
    if n2 > 0:
        p2 *= dinv[a2 + n2 - 1, 0, 0]
        y[a2 + n2 - 1] = p2
    if n3 > 0:
        p3 *= dinv[a3 + n3 - 1, 0, 0]
        y[a3 + n3 - 1] = p3
    for j in range(1, nmax):  # backward: D^-1 y(k) - l(k+1) y(k+1), from each chain's end
        if j < n0:
            p0 = _back1(y, lb, dinv, U(a0 + n0 - 1 - j), U(a0 + n0 - j), p0)
        if j < n1:
            p1 = _back1(y, lb, dinv, U(a1 + n1 - 1 - j), U(a1 + n1 - j), p1)
        if j < n2:
            p2 = _back1(y, lb, dinv, U(a2 + n2 - 1 - j), U(a2 + n2 - j), p2)
        if j < n3:
            p3 = _back1(y, lb, dinv, U(a3 + n3 - 1 - j), U(a3 + n3 - j), p3)


@njit(cache=True, inline="always", _nrt=False)
def _fwd2(y, lb, kb, y0, y1):
    """One forward row of 2 x 2 blocks: y(k) - l(k) y(k-1), stored and returned."""
    r = U(2) * kb
    r1 = r + U(1)
    n0 = y[r] - (lb[kb, 0, 0] * y0 + lb[kb, 0, 1] * y1)
    n1 = y[r1] - (lb[kb, 1, 0] * y0 + lb[kb, 1, 1] * y1)
    y[r], y[r1] = n0, n1
    return n0, n1


@njit(cache=True, inline="always", _nrt=False)
def _last2(y, dinv, kb, y0, y1):
    """The last block of a chain: D(k)^-1 y(k), stored and returned."""
    r = 2 * kb
    z0 = dinv[kb, 0, 0] * y0 + dinv[kb, 0, 1] * y1
    z1 = dinv[kb, 1, 0] * y0 + dinv[kb, 1, 1] * y1
    y[r], y[r + 1] = z0, z1
    return z0, z1


@njit(cache=True, inline="always", _nrt=False)
def _back2(y, lb, dinv, kb, kb1, z0, z1):
    """One backward row of 2 x 2 blocks (kb1 = kb + 1): D(k)^-1 y(k) - l(k+1)^T y(k+1)."""
    r = U(2) * kb
    r1 = r + U(1)
    y0, y1 = y[r], y[r1]
    n0 = dinv[kb, 0, 0] * y0 + dinv[kb, 0, 1] * y1 - (lb[kb1, 0, 0] * z0 + lb[kb1, 1, 0] * z1)
    n1 = dinv[kb, 1, 0] * y0 + dinv[kb, 1, 1] * y1 - (lb[kb1, 0, 1] * z0 + lb[kb1, 1, 1] * z1)
    y[r], y[r1] = n0, n1
    return n0, n1


@njit(cache=True, _nrt=False)
def _chains2(ls, y, c0):
    """:func:`_block_solve` of 2 x 2 blocks on chains c0 .. c0 + 3 at once (as
    :func:`_chains1`: each chain's operations in its own order, the same bits)."""
    lb, dinv = ls.lb, ls.dinv
    a0, n0 = _ends(ls, c0)
    a1, n1 = _ends(ls, c0 + 1)
    a2, n2 = _ends(ls, c0 + 2)
    a3, n3 = _ends(ls, c0 + 3)
    nmax = max(max(n0, n1), max(n2, n3))
    u0, v0 = (y[2 * a0], y[2 * a0 + 1]) if n0 > 0 else (0.0, 0.0)
    u1, v1 = (y[2 * a1], y[2 * a1 + 1]) if n1 > 0 else (0.0, 0.0)
    u2, v2 = (y[2 * a2], y[2 * a2 + 1]) if n2 > 0 else (0.0, 0.0)
    u3, v3 = (y[2 * a3], y[2 * a3 + 1]) if n3 > 0 else (0.0, 0.0)
    for j in range(1, nmax):
        if j < n0:
            u0, v0 = _fwd2(y, lb, U(a0 + j), u0, v0)
        if j < n1:
            u1, v1 = _fwd2(y, lb, U(a1 + j), u1, v1)
        if j < n2:
            u2, v2 = _fwd2(y, lb, U(a2 + j), u2, v2)
        if j < n3:
            u3, v3 = _fwd2(y, lb, U(a3 + j), u3, v3)
    if n0 > 0:
        u0, v0 = _last2(y, dinv, a0 + n0 - 1, u0, v0)
    if n1 > 0:
        u1, v1 = _last2(y, dinv, a1 + n1 - 1, u1, v1)
    if n2 > 0:
        u2, v2 = _last2(y, dinv, a2 + n2 - 1, u2, v2)
    if n3 > 0:
        u3, v3 = _last2(y, dinv, a3 + n3 - 1, u3, v3)
    for j in range(1, nmax):
        if j < n0:
            u0, v0 = _back2(y, lb, dinv, U(a0 + n0 - 1 - j), U(a0 + n0 - j), u0, v0)
        if j < n1:
            u1, v1 = _back2(y, lb, dinv, U(a1 + n1 - 1 - j), U(a1 + n1 - j), u1, v1)
        if j < n2:
            u2, v2 = _back2(y, lb, dinv, U(a2 + n2 - 1 - j), U(a2 + n2 - j), u2, v2)
        if j < n3:
            u3, v3 = _back2(y, lb, dinv, U(a3 + n3 - 1 - j), U(a3 + n3 - j), u3, v3)


@njit(cache=True, _nrt=False)
def _chains_solve(ls, y):
    """In place: y <- T^{-1} y on every chain, LOCKSTEP chains at a time for blocks of
    1 x 1 and 2 x 2 (:func:`_chains1`, :func:`_chains2`), else one by one."""
    nc = ls.chain_lo.shape[0]
    for c0 in range(0, nc, LOCKSTEP):
        if ls.blocks == 1:
            _chains1(ls, y, c0)
        elif ls.blocks == 2:
            _chains2(ls, y, c0)
        else:
            for c in range(c0, min(c0 + LOCKSTEP, nc)):
                _block_solve(ls, y, ls.chain_lo[c], ls.chain_hi[c])


@njit(cache=True, _nrt=False)
def factor(ls, M, C, K, cc, ck):
    """Factorise S = M + cc C + ck K (data arrays on the analysed pattern).

    Returns 0, or 1 if a pivot is zero or not finite (the matrix is singular to working
    precision).  Negative pivots (an indefinite S) are allowed and counted in
    ``ls.info``: LDL^T without pivoting stays exact for them, but they are reported.
    """
    nb = ls.nb
    if ls.blocks:
        status, bad = _corner_factor(ls, M, C, K, cc, ck)
    else:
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
    nbor = ls.bor_pos.shape[0]
    if ls.blocks:  # Z = D - B^T T^{-1} B from the end blocks of T^{-1}
        for e1 in range(nbor):
            ch, c1 = ls.bor_chain[e1], ls.bor_col[e1]
            for e2 in range(nbor):
                if ls.bor_chain[e2] != ch:
                    continue
                g = ls.corner[ch, ls.bor_end[e1], ls.bor_end[e2], ls.bor_off[e1], ls.bor_off[e2]]
                Z[c1, ls.bor_col[e2]] -= ls.Bd[e1] * g * ls.Bd[e2]
        if nb > 0 and _invert(Z) != 0:
            return 1
        ls.info[0] = bad
        ls.info[1] += 1
        return 0
    _border_columns(ls)
    for e1 in range(nbor):  # Z = D - B^T T^{-1} B over pairs of border entries
        r1, c1 = ls.bor_row[e1], ls.bor_col[e1]
        for e2 in range(nbor):
            g2 = ls.bor_g[e2]
            if ls.g_lo[g2] <= r1 < ls.g_hi[g2]:  # the same chain
                Z[c1, ls.bor_col[e2]] -= ls.Bd[e1] * ls.G[g2, r1] * ls.Bd[e2]
    if nb > 0 and _invert(Z) != 0:
        return 1
    ls.info[0] = bad
    ls.info[1] += 1
    return 0


@njit(cache=True, _nrt=False)
def solve(ls, r, x):
    """x = S^{-1} r with the factors of :func:`factor`. Returns 0."""
    nb, b = ls.nb, ls.band
    ni = ls.y.shape[0]
    y = ls.y
    for k in range(ni):
        y[k] = r[nb + k]
    if ls.blocks:
        _chains_solve(ls, y)
    else:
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
    if ls.blocks:  # x_i = T^{-1} (r_i - B x_b): the same solve once more
        for k in range(ni):
            y[k] = r[nb + k]
        for e in range(ls.bor_pos.shape[0]):
            y[ls.bor_row[e]] -= ls.Bd[e] * x[ls.bor_col[e]]
        _chains_solve(ls, y)
        for k in range(ni):
            x[nb + k] = y[k]
        return 0
    for k in range(ni):
        x[nb + k] = y[k]
    for e in range(ls.bor_pos.shape[0]):  # x_i = y - T^{-1} B x_b, column by column
        f = ls.Bd[e] * x[ls.bor_col[e]]
        if f == 0.0:
            continue
        g = ls.bor_g[e]
        for k in range(ls.g_lo[g], ls.g_hi[g]):
            x[nb + k] -= f * ls.G[g, k]
    return 0
