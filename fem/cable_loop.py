"""Compiled pieces of the continuum model: remesh transfer, energy audit, and a run loop.

``remesh_span`` and ``audit_terms`` are the only implementations of the remesh transfer
and of the energy audit: :class:`fem.cable_model.CableModel` calls them from Python,
and ``run_loop`` (``solver.backend = "compiled"``) calls them from compiled code.
``run_loop`` is the HHT-alpha step of :class:`solvers.hht.HHT` (docs/theory.md,
section 4) with modified Newton, compiled together with the assembly and a direct
solver for the structure of these systems: every span is a chain of interior DOFs
(a tridiagonal block), bordered by the few body DOFs (a dense block).  The solver
eliminates the chains (tridiagonal LDL^T) and solves the Schur complement on the
body DOFs: O(n) per factorisation, like CHOLMOD on this pattern, without leaving
Numba.  ``tests/test_cable_loop.py`` checks the loop against the Python one.

A model is handed over as a :class:`Mesh` named tuple of flat arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from fem import kernels
from fem.paper_kernels import speed_profile
from solvers.hht_kernels import newmark_parameters, weighted_residual

__all__ = ["Mesh", "remesh_span", "audit_terms", "run_loop", "N_WORK", "N_ENERGY"]

N_WORK = 7  # torque, applied_force, body_damping, drag, cable_damping, flux, remesh
N_ENERGY = 3  # kinetic, strain, spring


class Mesh(NamedTuple):
    """Flat arrays of a CableModel (see fem/kernels.py for the node/element layout)."""

    elem: np.ndarray
    node_dof: np.ndarray
    node_u: np.ndarray
    node_s: np.ndarray
    node_s0: np.ndarray  # changed in place by remeshing
    scatter: np.ndarray
    diag_pos: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    m_diag: np.ndarray
    k_diag: np.ndarray
    c_diag: np.ndarray
    f_const: np.ndarray
    drag: np.ndarray
    torque_dof: np.ndarray  # (n_driven,) theta DOFs with a feed-forward torque
    torque_par: np.ndarray  # (n_driven, 6): r, M_eff, c_d, V, t_ramp, t_hold
    span_e0: np.ndarray  # first element of each span
    span_n0: np.ndarray  # first node
    span_d0: np.ndarray  # first interior DOF
    span_N: np.ndarray  # elements
    span_moving: np.ndarray  # (n_spans, 2) start/end is a tangent point
    par: np.ndarray  # EA, etaA, T0, mu, slack, w, o, paper, band lo, band hi
    n_body: int  # body DOFs come first; interior DOFs after
    # where the CSC entries go in the bordered-tridiagonal solver (from bordered_split)
    tri_diag: np.ndarray  # (ni,) position of S[k, k], k interior
    tri_off: np.ndarray  # (ni,) position of S[k, k+1] or -1
    bor_pos: np.ndarray  # border entries S[interior row, body col]: position, row, col
    bor_row: np.ndarray
    bor_col: np.ndarray
    body_pos: np.ndarray  # body block entries: position, i, j
    body_i: np.ndarray
    body_j: np.ndarray
    col_chain: np.ndarray  # (n_body, n_spans): body DOF c couples to span s's chain


def bordered_split(indptr: np.ndarray, indices: np.ndarray, nb: int) -> tuple:
    """Classify the CSC entries of a bordered-tridiagonal pattern (once per model).

    Raises ValueError if the pattern couples interior DOFs farther than neighbours.
    """
    n = len(indptr) - 1
    ni = n - nb
    tri_diag = -np.ones(ni, dtype=np.int64)
    tri_off = -np.ones(ni, dtype=np.int64)
    bor, body = [], []
    for j in range(n):
        for p in range(indptr[j], indptr[j + 1]):
            i = int(indices[p])
            if i < nb and j < nb:
                body.append((p, i, j))
            elif i >= nb and j < nb:
                bor.append((p, i - nb, j))
            elif i >= nb and j >= nb:
                if i == j:
                    tri_diag[i - nb] = p
                elif j == i + 1:
                    tri_off[i - nb] = p
                elif i != j + 1:
                    raise ValueError(f"entry ({i}, {j}) is not bordered-tridiagonal")
    if (tri_diag < 0).any():
        raise ValueError("a diagonal entry is missing from the pattern")
    bor_a = np.array(bor, dtype=np.int64).reshape(-1, 3)
    body_a = np.array(body, dtype=np.int64).reshape(-1, 3)
    return (
        tri_diag,
        tri_off,
        bor_a[:, 0].copy(),
        bor_a[:, 1].copy(),
        bor_a[:, 2].copy(),
        body_a[:, 0].copy(),
        body_a[:, 1].copy(),
        body_a[:, 2].copy(),
    )


def chain_map(bor_row: np.ndarray, bor_col: np.ndarray, nb: int, span_d0, span_N) -> np.ndarray:
    """(nb, n_spans) int mask: body DOF c has a border entry in span s's chain."""
    out = np.zeros((nb, len(span_d0)), dtype=np.int64)
    for r, c in zip(bor_row, bor_col, strict=True):
        for s, (d0, N) in enumerate(zip(span_d0, span_N, strict=True)):
            if d0 - nb <= r < d0 - nb + N - 1:
                out[c, s] = 1
    return out


# ----------------------------------------------------------------------- shared kernels


@njit(cache=True)
def span_momentum(h, du, e0, n0, N, mu, paper):
    """Axial momentum of one span (kg m/s) and the momentum weights of its interior nodes.

    Every lumped/consistent/average element mass has row sums mu h / 2; the paper's
    lumping puts mu L / (N - 1) on each interior node.
    """
    wgt = np.empty(N - 1)
    P = 0.0
    if paper:
        L = 0.0
        for k in range(N):
            L += h[e0 + k]
        m = mu * L / (N - 1)
        for k in range(N - 1):
            wgt[k] = m
            P += m * du[n0 + 1 + k]
        return P, wgt
    for k in range(N):
        P += 0.5 * mu * h[e0 + k] * (du[n0 + k] + du[n0 + k + 1])
    for k in range(N - 1):
        wgt[k] = 0.5 * mu * (h[e0 + k] + h[e0 + k + 1])
    return P, wgt


@njit(cache=True)
def remesh_span(S, u, du, ua, h, e0, n0, N, mu, paper):
    """Transfer one span to N equal elements between its end coordinates.

    Returns new interior (S, u, v, a), the momentum before and after, and the uniform
    velocity correction that makes them equal (docs/theory.md, section 3.5).
    """
    Sn = S[n0 : n0 + N + 1]
    S_new = np.linspace(Sn[0], Sn[-1], N + 1)
    Si = S_new[1:-1]
    u_new = np.interp(Si, Sn, u[n0 : n0 + N + 1])
    v_new = np.interp(Si, Sn, du[n0 : n0 + N + 1])
    a_new = np.interp(Si, Sn, ua[n0 : n0 + N + 1])
    P_old, _ = span_momentum(h, du, e0, n0, N, mu, paper)
    hh = h.copy()
    vv = du.copy()
    for k in range(N):
        hh[e0 + k] = S_new[k + 1] - S_new[k]
    vv[n0 + 1 : n0 + N] = v_new
    P_new, wgt = span_momentum(hh, vv, e0, n0, N, mu, paper)
    dv = (P_old - P_new) / wgt.sum()
    v_new = v_new + dv
    vv[n0 + 1 : n0 + N] = v_new
    P_after, _ = span_momentum(hh, vv, e0, n0, N, mu, paper)
    return Si, u_new, v_new, a_new, P_old, P_after, dv


@njit(cache=True)
def _strain_density(eps, EA, T0, slack):
    """w(eps) = int_0^eps N_el: stored energy per unit reference length (J/m)."""
    if slack and T0 + EA * eps <= 0.0:
        return -0.5 * T0 * T0 / EA
    return T0 * eps + 0.5 * EA * eps * eps


@njit(cache=True)
def audit_terms(m, t, q, v, energy, power):
    """Fill energy (kinetic, strain, spring) in J and power (torque, applied_force,
    body_damping, drag, cable_damping, flux) in W at (t, q, v) (docs/theory.md, 3.6)."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    strain = 0.0
    damp = 0.0
    flux = 0.0
    kin = 0.0
    for e in range(m.elem.shape[0]):
        _, _, h, dh, eps, deps, vi, vj = _element(m, e, q, v)
        N, N_el = kernels.tension(eps, deps, EA, etaA, T0, slack)
        wd = _strain_density(eps, EA, T0, slack)
        strain += h * wd
        damp -= (N - N_el) * h * deps
        # the element mass form on the nodal velocities: times h, the kinetic energy;
        # times dh/dt, 1/2 v^T (dM/dt) v (material flowing over the wheels)
        form = 0.5 * mu * (w * (vi * vi + vj * vj) + 2.0 * o * vi * vj)
        kin += h * form
        flux += (wd - N * eps) * dh + dh * form
    if m.par[7] > 0.0:  # paper lumping: the span masses on the interior nodes
        for s in range(m.span_e0.shape[0]):
            n0, d0, Ns = m.span_n0[s], m.span_d0[s], m.span_N[s]
            L = _node_S(m, n0 + Ns, q) - _node_S(m, n0, q)
            dL = 0.0
            for nd in (n0, n0 + Ns):
                for k in range(2):
                    dof = m.node_dof[nd, k]
                    if dof >= 0:
                        dL += (m.node_s[nd, k] * v[dof]) * (1.0 if nd != n0 else -1.0)
            v2 = 0.0
            for k in range(Ns - 1):
                v2 += v[d0 + k] ** 2
            kin += 0.5 * mu * L / (Ns - 1) * v2
            flux += 0.5 * mu * dL / (Ns - 1) * v2
    spring = 0.0
    body_kin = 0.0
    body_damp = 0.0
    applied = 0.0
    drag = 0.0
    for i in range(q.shape[0]):
        spring += 0.5 * m.k_diag[i] * q[i] ** 2
        body_kin += 0.5 * m.m_diag[i] * v[i] ** 2
        body_damp -= m.c_diag[i] * v[i] ** 2
        applied += m.f_const[i] * v[i]
        drag -= m.drag[i] * abs(v[i]) ** 3
    torque = 0.0
    for k in range(m.torque_dof.shape[0]):
        torque += _torque(m, k, t) * v[m.torque_dof[k]]
    energy[0], energy[1], energy[2] = kin + body_kin, strain, spring
    power[0], power[1], power[2] = torque, applied, body_damp
    power[3], power[4], power[5] = drag, damp, flux


@njit(cache=True)
def _torque(m, k, t):
    p = m.torque_par[k]
    _, vr, ar = speed_profile(t, p[3], p[4], p[5])
    return p[0] * (p[1] * ar + p[2] * vr * abs(vr))


# --------------------------------------------------------------- assembly and solver


@njit(cache=True)
def _node_kin(m, n, q, v):
    """Displacement, velocity, reference coordinate and its rate of node n."""
    u = 0.0
    du = 0.0
    S = m.node_s0[n]
    dS = 0.0
    for k in range(2):
        d = m.node_dof[n, k]
        if d >= 0:
            u += m.node_u[n, k] * q[d]
            du += m.node_u[n, k] * v[d]
            S += m.node_s[n, k] * q[d]
            dS += m.node_s[n, k] * v[d]
    return u, du, S, dS


@njit(cache=True)
def _element(m, e, q, v):
    """(i, j, h, dh, eps, deps, du_i, du_j) of element e: the element law's inputs."""
    i, j = m.elem[e, 0], m.elem[e, 1]
    ui, dui, Si, dSi = _node_kin(m, i, q, v)
    uj, duj, Sj, dSj = _node_kin(m, j, q, v)
    h = Sj - Si
    dh = dSj - dSi
    eps = (uj - ui) / h
    return i, j, h, dh, eps, (duj - dui - eps * dh) / h, dui, duj


@njit(cache=True)
def _body_terms(m, t, q, v, f_int, f_ext):
    f_ext[:] = m.f_const
    for i in range(q.shape[0]):
        f_int[i] += m.k_diag[i] * q[i] + m.c_diag[i] * v[i]
        if m.drag[i] != 0.0:
            f_ext[i] -= m.drag[i] * v[i] * abs(v[i])
    for k in range(m.torque_dof.shape[0]):
        f_ext[m.torque_dof[k]] += _torque(m, k, t)


@njit(cache=True)
def _assemble(m, t, q, v, f_int, f_ext, K, C, M):
    """Forces and the data arrays of K, C, M in one pass over the elements (the same
    element law and tangent as fem.kernels.assemble_cable); returns the smallest h."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    f_int[:] = 0.0
    K[:] = 0.0
    C[:] = 0.0
    M[:] = 0.0
    hmin = np.inf
    dofs = np.empty(4, dtype=np.int64)
    g = np.empty(4)
    for e in range(m.elem.shape[0]):
        i, j, h, dh, eps, deps, _, _ = _element(m, e, q, v)
        hmin = min(hmin, h)
        if h <= 0.0:
            continue
        N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
        taut = N > 0.0 or not slack
        for k in range(2):
            dofs[k], g[k] = m.node_dof[i, k], m.node_u[i, k]
            dofs[2 + k], g[2 + k] = m.node_dof[j, k], m.node_u[j, k]
        ce = etaA / h
        ke = EA / h - ce * dh / h
        mh = mu * h
        for a in range(4):
            if dofs[a] < 0:
                continue
            ba = g[a] if a >= 2 else -g[a]
            f_int[dofs[a]] += N * ba
            for c in range(4):
                p = m.scatter[e, 4 * a + c]
                if p < 0:
                    continue
                bc = g[c] if c >= 2 else -g[c]
                if taut:
                    K[p] += ke * ba * bc
                    C[p] += ce * ba * bc
                M[p] += mh * (w if (a < 2) == (c < 2) else o) * g[a] * g[c]
    if m.par[7] > 0.0:  # paper lumping: the span mass on its interior nodes
        for s in range(m.span_e0.shape[0]):
            n0, d0, Ns = m.span_n0[s], m.span_d0[s], m.span_N[s]
            L = _node_S(m, n0 + Ns, q) - _node_S(m, n0, q)
            for k in range(Ns - 1):
                M[m.diag_pos[d0 + k]] += mu * L / (Ns - 1)
    _body_terms(m, t, q, v, f_int, f_ext)
    for i in range(q.shape[0]):
        p = m.diag_pos[i]
        K[p] += m.k_diag[i]
        C[p] += m.c_diag[i] + 2.0 * m.drag[i] * abs(v[i])
        M[p] += m.m_diag[i]
    return hmin


@njit(cache=True)
def _forces_light(m, t, q, v, a, f_int, f_ext):
    """Forces and M a without any matrix, in one pass over the elements (the Newton
    iterations that reuse a factorisation need only these).  Returns (min h, M a)."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    n = q.shape[0]
    Ma = np.zeros(n)
    f_int[:] = 0.0
    hmin = np.inf
    for e in range(m.elem.shape[0]):
        i, j, h, dh, eps, deps, _, _ = _element(m, e, q, v)
        hmin = min(hmin, h)
        N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
        ai, _, _, _ = _node_kin(m, i, a, a)
        aj, _, _, _ = _node_kin(m, j, a, a)
        mi = mu * h * (w * ai + o * aj)  # node-space element mass times a
        mj = mu * h * (o * ai + w * aj)
        for k in range(2):
            di, dj = m.node_dof[i, k], m.node_dof[j, k]
            if di >= 0:
                f_int[di] -= N * m.node_u[i, k]
                Ma[di] += m.node_u[i, k] * mi
            if dj >= 0:
                f_int[dj] += N * m.node_u[j, k]
                Ma[dj] += m.node_u[j, k] * mj
    if m.par[7] > 0.0:
        for s in range(m.span_e0.shape[0]):
            n0, d0, Ns = m.span_n0[s], m.span_d0[s], m.span_N[s]
            L = _node_S(m, n0 + Ns, q) - _node_S(m, n0, q)
            for k in range(Ns - 1):
                Ma[d0 + k] += mu * L / (Ns - 1) * a[d0 + k]
    _body_terms(m, t, q, v, f_int, f_ext)
    for i in range(n):
        Ma[i] += m.m_diag[i] * a[i]
    return hmin, Ma


@njit(cache=True)
def _factor(m, S):
    """Bordered-tridiagonal LDL^T of the iteration matrix (data S on the model's pattern).

    Returns (ok, d, l, W, Zinv): chain pivots and multipliers, W = T^{-1} B and the
    inverse Schur complement on the body DOFs.  ok is False if a pivot is not
    positive.  Where each entry of S goes was worked out once (``bordered_split``);
    a body column of B touches one or two chains, and T^{-1} acts chain by chain,
    so W and B^T W are computed only there.
    """
    nb = m.n_body
    ni = m.tri_diag.shape[0]
    dpiv = np.empty(ni)
    lmul = np.zeros(ni)
    ok = True
    for k in range(ni):
        if k == 0:
            dpiv[0] = S[m.tri_diag[0]]
        else:
            p = m.tri_off[k - 1]
            b = S[p] if p >= 0 else 0.0
            lmul[k] = b / dpiv[k - 1]
            dpiv[k] = S[m.tri_diag[k]] - lmul[k] * b
        if dpiv[k] <= 0.0:
            ok = False
    Z = np.zeros((nb, nb))
    for k in range(m.body_pos.shape[0]):
        Z[m.body_i[k], m.body_j[k]] = S[m.body_pos[k]]
    Wt = np.zeros((nb, ni))  # W^T: one contiguous row per body DOF
    for k in range(m.bor_pos.shape[0]):
        Wt[m.bor_col[k], m.bor_row[k]] = S[m.bor_pos[k]]
    for c in range(nb):
        row = Wt[c]
        for s in range(m.span_e0.shape[0]):
            if m.col_chain[c, s]:
                lo = m.span_d0[s] - nb
                _tri_solve_range(dpiv, lmul, row, lo, lo + m.span_N[s] - 1)
    for k in range(m.bor_pos.shape[0]):  # Z = D - B^T W, B sparse
        val = S[m.bor_pos[k]]
        for c2 in range(nb):
            Z[m.bor_col[k], c2] -= val * Wt[c2, m.bor_row[k]]
    Zinv = np.linalg.inv(Z)
    return ok, dpiv, lmul, Wt, Zinv


@njit(cache=True)
def _tri_solve(dpiv, lmul, r):
    """T^{-1} r over all chains (they decouple: the multiplier at a chain's start is 0)."""
    y = r.copy()
    _tri_solve_range(dpiv, lmul, y, 0, y.shape[0])
    return y


@njit(cache=True)
def _tri_solve_range(dpiv, lmul, y, lo, hi):
    """In place: y[lo:hi] <- T^{-1} y[lo:hi] for one chain (pivots from _factor)."""
    for k in range(lo + 1, hi):
        y[k] -= lmul[k] * y[k - 1]
    for k in range(lo, hi):
        y[k] /= dpiv[k]
    for k in range(hi - 2, lo - 1, -1):
        y[k] -= lmul[k + 1] * y[k + 1]


@njit(cache=True)
def _solve(m, fac, S, r):
    """x = S^{-1} r with the factors of :func:`_factor` (S: the factorised data)."""
    _, dpiv, lmul, Wt, Zinv = fac
    nb = m.n_body
    y = _tri_solve(dpiv, lmul, r[nb:])
    x = np.empty_like(r)
    if nb > 0:
        z = r[:nb].copy()
        for k in range(m.bor_pos.shape[0]):  # z = r_b - B^T y
            z[m.bor_col[k]] -= S[m.bor_pos[k]] * y[m.bor_row[k]]
        xb = Zinv @ z
        x[:nb] = xb
        for c in range(nb):  # x_i = y - W x_b, W nonzero only on the touched chains
            if xb[c] != 0.0:
                y -= xb[c] * Wt[c]
        x[nb:] = y
    else:
        x[:] = y
    return x


@njit(cache=True)
def _matvec(m, data, x):
    n = x.shape[0]
    y = np.zeros(n)
    for j in range(n):
        for p in range(m.indptr[j], m.indptr[j + 1]):
            y[m.indices[p]] += data[p] * x[j]
    return y


# ----------------------------------------------------------------------------- the loop


@njit(cache=True)
def _remesh(m, q, v, a, ev_rows, n_ev, step):
    """Remesh every span out of band; append event rows; return the new event count."""
    mu, paper, lo, hi = m.par[3], m.par[7] > 0.0, m.par[8], m.par[9]
    for s in range(m.span_e0.shape[0]):
        e0, n0, d0, N = m.span_e0[s], m.span_n0[s], m.span_d0[s], m.span_N[s]
        # the band test needs four reference coordinates, not the whole mesh
        S_a, S_b = _node_S(m, n0, q), _node_S(m, n0 + 1, q)
        S_y, S_z = _node_S(m, n0 + N - 1, q), _node_S(m, n0 + N, q)
        h_nom = (S_z - S_a) / N
        h_first, h_last = S_b - S_a, S_z - S_y
        out = (m.span_moving[s, 0] != 0 and (h_first < lo * h_nom or h_first > hi * h_nom)) or (
            m.span_moving[s, 1] != 0 and (h_last < lo * h_nom or h_last > hi * h_nom)
        )
        if not out:
            continue
        # rare: the whole fields, recomputed for each span that is remeshed
        u, du, S, dS = kernels.node_fields(m.node_dof, m.node_u, m.node_s, m.node_s0, q, v)
        h, _, _, _ = kernels.element_state(m.elem, u, du, S, dS)
        ua, _, _, _ = kernels.node_fields(m.node_dof, m.node_u, m.node_s, m.node_s0, a, a)
        h_mid = h[e0 + N // 2]
        Si, un, vn, an, P0, P1, _ = remesh_span(S, u, du, ua, h, e0, n0, N, mu, paper)
        m.node_s0[n0 + 1 : n0 + N] = Si
        q[d0 : d0 + N - 1] = un
        v[d0 : d0 + N - 1] = vn
        a[d0 : d0 + N - 1] = an
        if n_ev < ev_rows.shape[0]:
            ev_rows[n_ev, 0] = step
            ev_rows[n_ev, 1] = s
            ev_rows[n_ev, 2] = h_first
            ev_rows[n_ev, 3] = h_mid
            ev_rows[n_ev, 4] = h_last
            ev_rows[n_ev, 5] = h_nom
            ev_rows[n_ev, 6] = P0
            ev_rows[n_ev, 7] = P1
        n_ev += 1
    return n_ev


@njit(cache=True)
def _node_S(m, n, q):
    """Reference coordinate of node n."""
    S = m.node_s0[n]
    for k in range(2):
        d = m.node_dof[n, k]
        if d >= 0:
            S += m.node_s[n, k] * q[d]
    return S


@njit(cache=True)
def run_loop(m, q0, v0, dt, n_steps, alpha, tol, max_it, every, do_audit, max_events):
    """The whole run; see the module docstring.

    Returns (status, fail_step, T, Q, V, A, S0, works, energies, iterations, events,
    n_events): outputs every ``every`` steps and at the last (S0: the interior nodes'
    reference coordinates at those times), cumulative works (N_WORK) and energies
    (N_ENERGY) per output, and remesh event rows (step, span, h_first, h_mid, h_last,
    h_new, P_before, P_after).  status 0 ok, 1 Newton failed, 2 an element length
    reached zero, 3 the iteration matrix is not SPD or not bordered-tridiagonal.
    """
    n = q0.shape[0]
    nnz = m.indptr[n]
    beta, gamma = newmark_parameters(alpha)
    cc = (1.0 + alpha) * gamma * dt
    ck = (1.0 + alpha) * beta * dt * dt
    n_out = n_steps // every + 1 + (1 if n_steps % every else 0)
    T = np.zeros(n_out)
    Q = np.zeros((n_out, n))
    V = np.zeros((n_out, n))
    A = np.zeros((n_out, n))
    S0 = np.zeros((n_out, m.node_s0.shape[0]))
    works = np.zeros((n_out, N_WORK))
    energies = np.zeros((n_out, N_ENERGY))
    events = np.zeros((max_events, 8))
    f_int = np.zeros(n)
    f_ext = np.zeros(n)
    K = np.zeros(nnz)
    C = np.zeros(nnz)
    M = np.zeros(nnz)
    q = q0.copy()
    v = v0.copy()
    if _assemble(m, 0.0, q, v, f_int, f_ext, K, C, M) <= 0.0:
        return 2, 0, T, Q, V, A, S0, works, energies, 0, events, 0
    r = f_int - f_ext
    fac = _factor(m, M)
    if not fac[0]:
        return 3, 0, T, Q, V, A, S0, works, energies, 0, events, 0
    a = _solve(m, fac, M, -r)
    work = np.zeros(N_WORK)
    en = np.zeros(N_ENERGY)
    pw = np.zeros(6)
    pw_prev = np.zeros(6)
    if do_audit:
        audit_terms(m, 0.0, q, v, en, pw_prev)
    Q[0] = q
    V[0] = v
    A[0] = a
    S0[0] = m.node_s0
    energies[0] = en
    k_out = 1
    iterations = 0
    n_ev = 0
    for step in range(1, n_steps + 1):
        t1 = step * dt
        q_pred = q + dt * v + dt * dt * (0.5 - beta) * a
        v_pred = v + dt * (1.0 - gamma) * a
        a1 = a.copy()
        converged = False
        refactor = True
        for it in range(1, max_it + 1):
            q1 = q_pred + beta * dt * dt * a1
            v1 = v_pred + gamma * dt * a1
            # matrices only when this iteration factorises (modified Newton)
            if refactor or it % 5 == 0:
                if _assemble(m, t1, q1, v1, f_int, f_ext, K, C, M) <= 0.0:
                    return 2, step, T, Q, V, A, S0, works, energies, iterations, events, n_ev
                Ma = _matvec(m, M, a1)
            else:
                hmin, Ma = _forces_light(m, t1, q1, v1, a1, f_int, f_ext)
                if hmin <= 0.0:
                    return 2, step, T, Q, V, A, S0, works, energies, iterations, events, n_ev
            R, r1, res = weighted_residual(Ma, f_int, f_ext, r, alpha)
            if res <= tol and it > 1:
                converged = True
                iterations += it - 1
                break
            # modified Newton: one factorisation per step, refreshed if it stalls
            if refactor or it % 5 == 0:
                S_it = M + cc * C + ck * K
                fac = _factor(m, S_it)
                if not fac[0]:
                    return 3, step, T, Q, V, A, S0, works, energies, iterations, events, n_ev
                refactor = False
            a1 = a1 - _solve(m, fac, S_it, R)
        if not converged:
            return 1, step, T, Q, V, A, S0, works, energies, iterations, events, n_ev
        q, v, a, r = q1, v1, a1, r1
        if do_audit:
            audit_terms(m, t1, q, v, en, pw)
            for k in range(6):
                work[k] += 0.5 * dt * (pw_prev[k] + pw[k])
            pw_prev[:] = pw
        n_before = n_ev
        n_ev = _remesh(m, q, v, a, events, n_ev, step)
        if n_ev > n_before:
            _forces_light(m, t1, q, v, a, f_int, f_ext)
            r = f_int - f_ext
            if do_audit:
                before = en.sum()
                audit_terms(m, t1, q, v, en, pw_prev)
                work[6] += en.sum() - before
        if step % every == 0 or step == n_steps:
            T[k_out] = t1
            Q[k_out] = q
            V[k_out] = v
            A[k_out] = a
            S0[k_out] = m.node_s0
            works[k_out] = work
            energies[k_out] = en
            k_out += 1
    return 0, n_steps, T, Q, V, A, S0, works, energies, iterations, events, n_ev
