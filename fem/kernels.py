"""Numba kernels of the axially moving Kelvin-Voigt string (docs/theory.md, section 3).

Data layout (flat arrays, built by :class:`fem.cable_model.CableModel`):

``node_dof`` (n_nodes, n_c) int64
    Generalised coordinates that move a node, -1 for none: n_c = 2 (a carriage or mass,
    and a pulley's angle), 3 with the lumped friction wheel (its tangent points also
    follow the arc's slip, docs/theory.md 3.9).
``node_u`` (n_nodes, n_c) float64
    Coefficients of the nodal displacement: ``u_n = sum_k node_u[n, k] q[node_dof[n, k]]``.
``node_s`` (n_nodes, n_c) float64 and ``node_s0`` (n_nodes,)
    Reference (material) coordinate of a node: ``S_n = node_s0[n] + sum_k node_s[n, k]
    q[node_dof[n, k]]``; nonzero ``node_s`` only at a pulley's tangent point, where
    material flows on or off the wheel.
``elem`` (n_elem, 2) int64
    Node indices of each two-node element.
``scatter`` (n_elem, (2 n_c)^2) int64
    Position in the CSC data array of entry (a, b) of the element's 2 n_c x 2 n_c matrix
    (local DOF order: node i's n_c slots, then node j's), -1 where a slot is empty.

Element law: ``h = S_j - S_i``, ``delta = u_j - u_i``, ``eps = delta / h``, material
strain rate ``deps = (d delta/dt - eps dh/dt) / h``, tension
``N = T0 + EA eps + etaA deps`` (zero if ``slack`` and N < 0).
"""

from __future__ import annotations

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import drive, history

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = ["U", "node_fields", "element_state", "tension", "body_audit"]


@njit(cache=True, _nrt=True)
def node_fields(node_dof, node_u, node_s, node_s0, q, v):
    """Nodal displacement u, velocity du/dt, reference coordinate S and its rate, (n_nodes,)."""
    n = node_dof.shape[0]
    u = np.zeros(n)
    du = np.zeros(n)
    S = node_s0.copy()
    dS = np.zeros(n)
    for i in range(n):
        for k in range(node_dof.shape[1]):
            d = node_dof[i, k]
            if d >= 0:
                u[i] += node_u[i, k] * q[d]
                du[i] += node_u[i, k] * v[d]
                S[i] += node_s[i, k] * q[d]
                dS[i] += node_s[i, k] * v[d]
    return u, du, S, dS


@njit(cache=True, _nrt=False)
def interp_sorted(x, xp, fp, out):
    """out[i] = the piecewise-linear interpolant of (xp, fp) at x[i], constant beyond the ends.

    ``np.interp``'s formula and edge cases (the same bits), for ``xp`` increasing and ``x``
    increasing or not (the search restarts when it goes back). Written here, not called,
    because Numba's ``np.interp`` ties the cached loop to ``numba.np.arraymath``, whose
    import pulls in SciPy's linear algebra when a process loads the loop (docs/performance.md,
    start-up).
    """
    n = xp.shape[0]
    j = 0
    for i in range(x.shape[0]):
        xv = x[i]
        if n == 1:
            out[i] = fp[0]
            continue
        if xv != xv:
            out[i] = xv
            continue
        if xv < xp[0]:
            out[i] = fp[0]
            continue
        if xv >= xp[n - 1]:
            out[i] = fp[n - 1]
            continue
        if xv < xp[j]:
            j = 0
        while xp[j + 1] <= xv:
            j += 1
        if xp[j] == xv:
            out[i] = fp[j]
            continue
        slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
        r = slope * (xv - xp[j]) + fp[j]
        if r != r:
            r = slope * (xv - xp[j + 1]) + fp[j + 1]
            if r != r and fp[j] == fp[j + 1]:
                r = fp[j]
        out[i] = r


# The index type of the hot loops.  Numba maps a negative signed index to the array's end,
# which costs a shift, a mask and an add for every access whose index it cannot prove
# non-negative (an index read from an array, say); an unsigned index skips that.  A free
# cast, for indices known to be >= 0 only (docs/performance.md, kernels).
U = np.uint64


@njit(cache=True, inline="always", _nrt=False)
def tension(eps, deps, EA, etaA, T0, slack):
    """Kelvin-Voigt tension (N) and the elastic part alone; both zero when slack (the one
    element law of the axial and the planar models)."""
    N_el = T0 + EA * eps
    N = N_el + etaA * deps
    if slack and N < 0.0:
        return 0.0, 0.0
    return N, N_el


@njit(cache=True, _nrt=False)
def node_kin(m, n, q, v):
    """Displacement, velocity, reference coordinate and its rate of node n of an axial model's
    data ``m`` (its ``node_dof``, ``node_u``, ``node_s``, ``node_s0``; fem.cable_kernels)."""
    u = 0.0
    du = 0.0
    S = m.node_s0[n]
    dS = 0.0
    for k in range(m.node_dof.shape[1]):
        d = m.node_dof[n, k]
        if d >= 0:
            u += m.node_u[n, k] * q[d]
            du += m.node_u[n, k] * v[d]
            S += m.node_s[n, k] * q[d]
            dS += m.node_s[n, k] * v[d]
    return u, du, S, dS


@njit(cache=True, _nrt=True)
def element_state(elem, u, du, S, dS):
    """Reference length h, its rate, elongation delta beyond pretension and its rate."""
    ne = elem.shape[0]
    h = np.empty(ne)
    dh = np.empty(ne)
    d = np.empty(ne)
    dd = np.empty(ne)
    for e in range(ne):
        i, j = elem[e, 0], elem[e, 1]
        h[e] = S[j] - S[i]
        dh[e] = dS[j] - dS[i]
        d[e] = u[j] - u[i]
        dd[e] = du[j] - du[i]
    return h, dh, d, dd


@njit(cache=True, _nrt=False)
def body_audit(m, t, q, v):
    """The bodies' share of the energy audit, for the data ``m`` of either continuum
    model: (spring energy, kinetic energy, damper power, applied-force power, drag power,
    drive torque power), J and W.  The body arrays are zero beyond the body DOFs."""
    spring = 0.0
    kin = 0.0
    damp = 0.0
    applied = 0.0
    drag = 0.0
    for i in range(m.n_body):
        spring += 0.5 * m.k_diag[i] * q[i] ** 2
        kin += 0.5 * m.m_diag[i] * v[i] ** 2
        damp -= m.c_diag[i] * v[i] ** 2
        applied += m.f_const[i] * v[i]
        drag -= m.drag[i] * abs(v[i]) ** 3
    if m.history.dofs.shape[0] > 0:  # tabulated loads (fem.history)
        applied += history.power(m.history, t, v)
    torque = 0.0
    for k in range(m.torque_dof.shape[0]):
        torque += drive.pulley_torque(m.drive, m.torque_par[k], t) * v[m.torque_dof[k]]
    return spring, kin, damp, applied, drag, torque
