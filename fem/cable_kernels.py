"""Numba kernels of the continuum model: assembly, remesh transfer, energy audit, records.

These are the model's side of the time loop's protocol (docs/theory.md, section 4.1):
:func:`evaluate`, :func:`audit`, :func:`after_step` and :func:`record`, on the model's
data, a :class:`Mesh` named tuple of flat arrays built by
:class:`fem.cable_model.CableModel`.  ``remesh_span`` and ``audit_terms`` are the only
implementations of the remesh transfer and of the energy audit; the Python methods of
the model call them too.  Nothing here steps in time.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import bearing, drive, history, hoist, kernels, traction
from fem.drive import DriveData
from fem.kernels import U

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = [
    "Mesh",
    "remesh_span",
    "audit_terms",
    "evaluate",
    "audit",
    "after_step",
    "record",
    "N_WORK",
    "N_ENERGY",
    "EVENT_WIDTH",
]

N_WORK = 7  # torque, applied_force, body_damping, drag, cable_damping, flux, remesh
N_ENERGY = 4  # kinetic, strain, spring, gravity


class Mesh(NamedTuple):
    """Flat arrays of a CableModel (see fem/kernels.py for the node/element layout)."""

    elem: np.ndarray
    node_dof: np.ndarray
    node_u: np.ndarray
    node_s: np.ndarray
    node_s0: np.ndarray  # changed in place by remeshing
    scatter: np.ndarray
    diag_pos: np.ndarray
    up_pos: np.ndarray  # (ndof,) CSC position of (d, d + 1), -1 if not in the pattern
    low_pos: np.ndarray  # (ndof,) CSC position of (d + 1, d)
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
    # (n_spans,) a drum span's target element length h_t (m), its initial one: the span
    # gains or loses an element at the drum (SPLIT, MERGE; docs/theory.md 3.7); 0: the span
    # keeps its element count
    span_target: np.ndarray
    span_drum: np.ndarray  # (n_spans,) where a span's drum is: 0 its start, 1 its end, -1 none
    # (n_spans,) the per-element channels' width of each span: its count, or for a span
    # that gains elements the most it can have (NaN, slack -1, past its count)
    span_cap: np.ndarray
    par: np.ndarray  # EA, etaA, T0, mu, slack, w, o, paper, band lo, band hi
    n_body: int  # body DOFs come first; interior DOFs after
    # what record() writes: per body kind (0 anchor, 1 mass, 2 pulley), its x and theta
    # DOFs (-1: none) and the index of its torque law (-1: not driven)
    body_kind: np.ndarray
    body_x: np.ndarray
    body_theta: np.ndarray
    body_torque: np.ndarray
    full: int  # 1: per-element fields in the records
    drive: DriveData  # the drive of the (first) driven pulley (fem.drive)
    hoist: hoist.HoistData  # weight along the spans, the drums (fem.hoist, issue 26)
    history: history.Loads  # tabulated forces and torques (fem.history; empty: none)
    motion: history.Motions  # prescribed body speeds (fem.history; empty: none)
    traction: traction.TractionData  # friction at the drive wheel (fem.traction; off: 0)
    bearing: bearing.BearingData  # the wheels' bearing friction (fem.bearing; none: 0 rows)


# ----------------------------------------------------------------------- shared kernels


@njit(cache=True, _nrt=True)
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


@njit(cache=True, _nrt=True)
def remesh_span(S, u, du, ua, h, e0, n0, N, mu, paper):
    """Transfer one span to N equal elements between its end coordinates
    (:func:`transfer_span`)."""
    Sn = S[n0 : n0 + N + 1]
    return transfer_span(S, u, du, ua, h, e0, n0, N, np.linspace(Sn[0], Sn[-1], N + 1), mu, paper)


@njit(cache=True, _nrt=True)
def transfer_span(S, u, du, ua, h, e0, n0, N, S_new, mu, paper):
    """Transfer one span of N elements onto the nodes ``S_new`` (N_new + 1 reference
    coordinates, the same ends): u, v and a interpolated linearly in S, then a uniform
    velocity on the interior nodes that makes the momentum exact.  A remesh's nodes are
    equally spaced; a drum's span that gains or loses an element keeps its nodes and adds
    or drops one next to the drum (docs/theory.md, sections 3.5 and 3.7).

    Returns new interior (S, u, v, a), the momentum before and after, and the uniform
    velocity correction that makes them equal.
    """
    N_new = S_new.shape[0] - 1
    Sn = S[n0 : n0 + N + 1]
    Si = S_new[1:-1].copy()
    u_new, v_new, a_new = np.empty(N_new - 1), np.empty(N_new - 1), np.empty(N_new - 1)
    kernels.interp_sorted(Si, Sn, u[n0 : n0 + N + 1], u_new)
    kernels.interp_sorted(Si, Sn, du[n0 : n0 + N + 1], v_new)
    kernels.interp_sorted(Si, Sn, ua[n0 : n0 + N + 1], a_new)
    P_old, _ = span_momentum(h, du, e0, n0, N, mu, paper)
    # the new span's own arrays: element lengths, nodal velocities (its ends kept)
    hh = np.empty(N_new)
    for k in range(N_new):
        hh[k] = S_new[k + 1] - S_new[k]
    vv = np.empty(N_new + 1)
    vv[0], vv[N_new] = du[n0], du[n0 + N]
    vv[1:N_new] = v_new
    P_new, wgt = span_momentum(hh, vv, 0, 0, N_new, mu, paper)
    w_sum = 0.0
    for k in range(N_new - 1):
        w_sum += wgt[k]
    dv = (P_old - P_new) / w_sum
    v_new = v_new + dv
    vv[1:N_new] = v_new
    P_after, _ = span_momentum(hh, vv, 0, 0, N_new, mu, paper)
    return Si, u_new, v_new, a_new, P_old, P_after, dv


@njit(cache=True, _nrt=False)
def _strain_density(eps, EA, T0, slack):
    """w(eps) = int_0^eps N_el: stored energy per unit reference length (J/m)."""
    if slack and T0 + EA * eps <= 0.0:
        return -0.5 * T0 * T0 / EA
    return T0 * eps + 0.5 * EA * eps * eps


@njit(cache=True, _nrt=False)
def _element_audit(h, dh, eps, deps, vi, vj, EA, etaA, T0, slack, mu, w, o):
    """One element's (strain energy, viscous power, kinetic energy, flux power) for
    :func:`audit_terms` (docs/theory.md 3.6): the element mass form on the nodal velocities
    times h is its kinetic energy, times dh/dt ``1/2 v^T (dM/dt) v`` (material flowing over
    the wheels)."""
    N, N_el = kernels.tension(eps, deps, EA, etaA, T0, slack)
    wd = _strain_density(eps, EA, T0, slack)
    form = 0.5 * mu * (w * (vi * vi + vj * vj) + 2.0 * o * vi * vj)
    flux = (wd - N * eps) * dh + dh * form if dh != 0.0 else 0.0
    return h * wd, -(N - N_el) * h * deps, h * form, flux


@njit(cache=True, _nrt=False)
def audit_terms(m, t, q, v, energy, power):
    """Fill energy (kinetic, strain, spring, gravity) in J and power (torque, applied_force,
    body_damping, drag, cable_damping, flux) in W at (t, q, v) (docs/theory.md, 3.6)."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    strain = 0.0
    damp = 0.0
    flux = 0.0
    kin = 0.0
    for s in range(m.span_e0.shape[0]):
        e0, n0, d0, Ns = m.span_e0[s], m.span_n0[s], m.span_d0[s], m.span_N[s]
        for k in range(Ns):
            e = e0 + k
            if 0 < k < Ns - 1:  # between interior nodes: constant h, no flux
                di, dj = U(d0 + k - 1), U(d0 + k)  # no wraparound (fem.kernels.U)
                h = m.node_s0[U(n0 + k + 1)] - m.node_s0[U(n0 + k)]
                eps = (q[dj] - q[di]) / h
                deps = (v[dj] - v[di]) / h
                vi, vj = v[di], v[dj]
                dh = 0.0
            else:
                _, _, h, dh, eps, deps, vi, vj = _element(m, e, q, v)
            es, ed, ek, ef = _element_audit(h, dh, eps, deps, vi, vj, EA, etaA, T0, slack, mu, w, o)
            strain += es
            damp += ed
            kin += ek
            flux += ef
    if m.par[7] > 0.0:  # paper lumping: the span masses on the interior nodes
        for s in range(m.span_e0.shape[0]):
            n0, d0, Ns = m.span_n0[s], m.span_d0[s], m.span_N[s]
            L = _node_S(m, n0 + Ns, q) - _node_S(m, n0, q)
            dL = 0.0
            for nd in (n0, n0 + Ns):
                for k in range(m.node_dof.shape[1]):
                    dof = m.node_dof[nd, k]
                    if dof >= 0:
                        dL += (m.node_s[nd, k] * v[dof]) * (1.0 if nd != n0 else -1.0)
            v2 = 0.0
            for k in range(Ns - 1):
                v2 += v[d0 + k] ** 2
            kin += 0.5 * mu * L / (Ns - 1) * v2
            flux += 0.5 * mu * dL / (Ns - 1) * v2
    if m.traction.on == 2:  # the elements of the wheel's arc (fem.traction)
        s_arc, k_arc, d_arc, f_arc = _arc_audit(m, q, v)
        strain += s_arc
        kin += k_arc
        damp += d_arc
        flux += f_arc
    spring, body_kin, body_damp, applied, drag, torque = kernels.body_audit(m, t, q, v)
    grav, grav_flux, hold = hoist.audit_terms(m, q, v)
    flux += grav_flux
    torque += hold
    if m.hoist.drum_span.shape[0] > 0:  # the rope stored on the drums turns with them
        rope_kin, rope_flux = hoist.drum_energy(m, q, v)
        kin += rope_kin
        flux += rope_flux
    if m.motion.dofs.shape[0] > 0:  # the reactions that hold prescribed speeds
        applied += history.motion_power(m.motion, v)
    energy[0], energy[1], energy[2], energy[3] = kin + body_kin, strain, spring, grav
    power[0], power[1], power[2] = torque, applied, body_damp
    power[3], power[4], power[5] = drag, damp, flux
    if m.traction.on != 0:  # the friction at the drive wheel (fem.traction)
        power[6] = _traction_power(m, q, v)
    if m.bearing.slot >= 0:  # the wheels' bearings (fem.bearing)
        power[m.bearing.slot] = bearing.power(m.bearing, v)


@njit(cache=True, _nrt=False)
def _wheel_tensions(m, q, v):
    """Tensions (N) of the two elements at the friction wheel's tangent points
    (fem.traction)."""
    EA, etaA, T0, slack = m.par[0], m.par[1], m.par[2], m.par[4] > 0.0
    _, _, _, _, eps, deps, _, _ = _element(m, m.traction.idx[traction.I_ELEM_A], q, v)
    Na, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
    _, _, _, _, eps, deps, _, _ = _element(m, m.traction.idx[traction.I_ELEM_B], q, v)
    Nb, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
    return Na, Nb


@njit(cache=True, _nrt=False)
def _arc_tensions(m, q, v):
    """Fill the traction data's ``tens`` with the tension and strain of every element of the
    wheel's arc, then of the entering and the leaving span's end elements (fem.traction,
    the distributed arc)."""
    EA, etaA, T0, slack = m.par[0], m.par[1], m.par[2], m.par[4] > 0.0
    d = m.traction
    for e in range(d.arc_e[0], d.arc_e[1]):
        _, _, _, _, eps, deps, _, _ = _element(m, e, q, v)
        N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
        d.tens[e - d.arc_e[0], 0] = N
        d.tens[e - d.arc_e[0], 1] = eps
    n = d.arc_e[1] - d.arc_e[0]  # then the spans' end elements at the entry and the exit
    for k in range(2):
        _, _, _, _, eps, deps, _, _ = _element(m, d.idx[traction.I_ELEM_A + k], q, v)
        N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
        d.tens[n + k, 0] = N
        d.tens[n + k, 1] = eps


@njit(cache=True, _nrt=False)
def _traction_forces(m, q, v, a, f_int, K, C, M, Ma, matrices):
    """The distributed arc's elements and contacts (with ``matrices``, their stiffness);
    returns the elements' smallest h.  (The lumped element is settled in :func:`evaluate`,
    once every other force is in.)"""
    d = m.traction
    hmin = np.inf
    for e in range(d.arc_e[0], d.arc_e[1]):
        if matrices:
            h = _assemble_element(m, e, q, v, f_int, K, C, M)
            _element_Ma(m, e, h, a, Ma)
        else:
            h = _forces_element(m, e, q, v, a, f_int, Ma)
        hmin = min(hmin, h)
    _arc_tensions(m, q, v)
    traction.arc_forces(d, q, v, f_int)
    if matrices:
        traction.arc_stiffness(d, K)
    return hmin


@njit(cache=True, _nrt=False)
def _traction_power(m, q, v):
    """The friction's power into the system (W, fem.traction)."""
    if m.traction.on == 1:
        Na, Nb = _wheel_tensions(m, q, v)
        return traction.power(m.traction, q, v, Na, Nb)
    _arc_tensions(m, q, v)
    return traction.arc_power(m.traction, q, v)


@njit(cache=True, _nrt=False)
def _arc_audit(m, q, v):
    """(strain energy, kinetic energy, viscous power, flux power) of the wheel's arc
    elements: the terms of :func:`audit_terms` for elements of any node kinds."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    strain = 0.0
    kin = 0.0
    damp = 0.0
    flux = 0.0
    for e in range(m.traction.arc_e[0], m.traction.arc_e[1]):
        _, _, h, dh, eps, deps, vi, vj = _element(m, e, q, v)
        es, ed, ek, ef = _element_audit(h, dh, eps, deps, vi, vj, EA, etaA, T0, slack, mu, w, o)
        strain += es
        damp += ed
        kin += ek
        flux += ef
    return strain, kin, damp, flux


@njit(cache=True, _nrt=False)
def _torque(m, k, t):
    """Torque on driven pulley k at t: its feed-forward law on the drive's reference (the
    [load] profile, or the shaped one), or the drive's held controller output (then
    there is exactly one driven pulley)."""
    return drive.pulley_torque(m.drive, m.torque_par[k], t)


# ------------------------------------------------------------------------- assembly


@njit(cache=True, _nrt=False)
def _element(m, e, q, v):
    """(i, j, h, dh, eps, deps, du_i, du_j) of element e: the element law's inputs."""
    i, j = m.elem[e, 0], m.elem[e, 1]
    ui, dui, Si, dSi = kernels.node_kin(m, i, q, v)
    uj, duj, Sj, dSj = kernels.node_kin(m, j, q, v)
    h = Sj - Si
    dh = dSj - dSi
    eps = (uj - ui) / h
    return i, j, h, dh, eps, (duj - dui - eps * dh) / h, dui, duj


@njit(cache=True, _nrt=False)
def _body_terms(m, t, q, v, f_int, f_ext):
    for i in range(f_ext.shape[0]):
        f_ext[i] = m.f_const[i]
    history.add_forces(m.history, t, f_ext)
    for i in range(m.n_body):  # the body arrays are zero beyond the body DOFs
        f_int[i] += m.k_diag[i] * q[i] + m.c_diag[i] * v[i]
        if m.drag[i] != 0.0:
            f_ext[i] -= m.drag[i] * v[i] * abs(v[i])
    for k in range(m.torque_dof.shape[0]):
        f_ext[m.torque_dof[k]] += _torque(m, k, t)


@njit(cache=True, _nrt=False)
def _assemble_element(m, e, q, v, f_int, K, C, M):
    """One element's force and K, C, M entries, any node kinds; returns its h."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    i, j, h, dh, eps, deps, _, _ = _element(m, e, q, v)
    if h <= 0.0:
        return h
    N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
    taut = N > 0.0 or not slack
    # the element's local slots: node i's columns of the maps, then node j's (two each; three
    # at the lumped friction wheel's tangent points: carriage, angle, slip)
    nc = m.node_dof.shape[1]
    ce = etaA / h
    ke = EA / h - ce * dh / h
    mh = mu * h
    for a in range(2 * nc):
        na, ka = (i, a) if a < nc else (j, a - nc)
        da = m.node_dof[na, ka]
        if da < 0:
            continue
        ga = m.node_u[na, ka]
        ba = ga if a >= nc else -ga
        f_int[da] += N * ba
        for c in range(2 * nc):
            p = m.scatter[e, 2 * nc * a + c]
            if p < 0:
                continue
            nb, kb = (i, c) if c < nc else (j, c - nc)
            gc = m.node_u[nb, kb]
            bc = gc if c >= nc else -gc
            if taut:
                K[p] += ke * ba * bc
                C[p] += ce * ba * bc
            M[p] += mh * (w if (a < nc) == (c < nc) else o) * ga * gc
    return h


@njit(cache=True, _nrt=False)
def _assemble(m, t, q, v, a, f_int, f_ext, Ma, K, C, M):
    """Forces, M a and the data arrays of K, C, M in one pass over the elements; returns
    the smallest h.  M a is summed element by element as in :func:`_forces_light` (the
    same values in both), not as a product with the assembled M (a CSC pass of its own:
    6 of 24 microseconds at 512 per span).  The tangent is the symmetric part:
    ``(EA - etaA dh/h)/h b b^T`` and ``etaA/h b b^T`` with ``b = d delta / dq``
    (docs/theory.md, 3.2; the O(eps) terms of h's dependence on the wheel angle are left
    to the Newton iterations).

    Inside a span, elements between two interior nodes have constant reference length
    and unit DOF maps: they take a short path (the same arithmetic, in the same order)."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    f_int[:] = 0.0
    Ma[:] = 0.0
    K[:] = 0.0
    C[:] = 0.0
    M[:] = 0.0
    hmin = np.inf
    for s in range(m.span_e0.shape[0]):
        e0, n0, d0, Ns = m.span_e0[s], m.span_n0[s], m.span_d0[s], m.span_N[s]
        h0 = _assemble_element(m, e0, q, v, f_int, K, C, M)
        hmin = min(hmin, h0)
        _element_Ma(m, e0, h0, a, Ma)
        for k in range(1, Ns - 1):  # element e0 + k between DOFs d0 + k - 1 and d0 + k
            di, dj = U(d0 + k - 1), U(d0 + k)  # no wraparound (fem.kernels.U)
            h = m.node_s0[U(n0 + k + 1)] - m.node_s0[U(n0 + k)]
            hmin = min(hmin, h)
            eps = (q[dj] - q[di]) / h
            N, _ = kernels.tension(eps, (v[dj] - v[di]) / h, EA, etaA, T0, slack)
            f_int[di] -= N
            f_int[dj] += N
            pii, pij = U(m.diag_pos[di]), U(m.up_pos[di])
            pji, pjj = U(m.low_pos[di]), U(m.diag_pos[dj])
            if N > 0.0 or not slack:
                ke = EA / h
                ce = etaA / h
                K[pii] += ke
                K[pij] -= ke
                K[pji] -= ke
                K[pjj] += ke
                C[pii] += ce
                C[pij] -= ce
                C[pji] -= ce
                C[pjj] += ce
            mh = mu * h
            M[pii] += mh * w
            M[pij] += mh * o
            M[pji] += mh * o
            M[pjj] += mh * w
            Ma[di] += mh * (w * a[di] + o * a[dj])
            Ma[dj] += mh * (o * a[di] + w * a[dj])
        if Ns > 1:
            h1 = _assemble_element(m, e0 + Ns - 1, q, v, f_int, K, C, M)
            hmin = min(hmin, h1)
            _element_Ma(m, e0 + Ns - 1, h1, a, Ma)
    if m.par[7] > 0.0:  # paper lumping: the span mass on its interior nodes
        for s in range(m.span_e0.shape[0]):
            n0, d0, Ns = m.span_n0[s], m.span_d0[s], m.span_N[s]
            L = _node_S(m, n0 + Ns, q) - _node_S(m, n0, q)
            for k in range(Ns - 1):
                M[m.diag_pos[d0 + k]] += mu * L / (Ns - 1)
                Ma[d0 + k] += mu * L / (Ns - 1) * a[d0 + k]
    _body_terms(m, t, q, v, f_int, f_ext)
    if m.traction.on == 2:
        hmin = min(hmin, _traction_forces(m, q, v, a, f_int, K, C, M, Ma, True))
    for i in range(m.n_body):
        p = m.diag_pos[i]
        K[p] += m.k_diag[i]
        C[p] += m.c_diag[i] + 2.0 * m.drag[i] * abs(v[i])
        M[p] += m.m_diag[i]
        Ma[i] += m.m_diag[i] * a[i]
    return hmin


@njit(cache=True, _nrt=False)
def _element_Ma(m, e, h, a, Ma):
    """One element's M a (its node-space mass times the nodal accelerations), any node
    kinds; ``h`` is its reference length."""
    mu, w, o = m.par[3], m.par[5], m.par[6]
    i, j = m.elem[e, 0], m.elem[e, 1]
    ai, _, _, _ = kernels.node_kin(m, i, a, a)
    aj, _, _, _ = kernels.node_kin(m, j, a, a)
    mi = mu * h * (w * ai + o * aj)
    mj = mu * h * (o * ai + w * aj)
    for k in range(m.node_dof.shape[1]):
        di, dj = m.node_dof[i, k], m.node_dof[j, k]
        if di >= 0:
            Ma[di] += m.node_u[i, k] * mi
        if dj >= 0:
            Ma[dj] += m.node_u[j, k] * mj


@njit(cache=True, _nrt=False)
def _forces_element(m, e, q, v, a, f_int, Ma):
    """One element's force and M a, any node kinds; returns its h."""
    EA, etaA, T0 = m.par[0], m.par[1], m.par[2]
    slack = m.par[4] > 0.0
    i, j, h, dh, eps, deps, _, _ = _element(m, e, q, v)
    N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
    for k in range(m.node_dof.shape[1]):
        di, dj = m.node_dof[i, k], m.node_dof[j, k]
        if di >= 0:
            f_int[di] -= N * m.node_u[i, k]
        if dj >= 0:
            f_int[dj] += N * m.node_u[j, k]
    _element_Ma(m, e, h, a, Ma)
    return h


@njit(cache=True, _nrt=False)
def _forces_light(m, t, q, v, a, f_int, f_ext, Ma):
    """Forces and M a (into ``Ma``) without any matrix, in one pass over the elements
    (the Newton iterations that reuse a factorisation need only these); interior
    elements take the short path of :func:`_assemble`.  Returns the smallest h."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    Ma[:] = 0.0
    f_int[:] = 0.0
    hmin = np.inf
    for s in range(m.span_e0.shape[0]):
        e0, n0, d0, Ns = m.span_e0[s], m.span_n0[s], m.span_d0[s], m.span_N[s]
        hmin = min(hmin, _forces_element(m, e0, q, v, a, f_int, Ma))
        for k in range(1, Ns - 1):
            di, dj = U(d0 + k - 1), U(d0 + k)  # no wraparound (fem.kernels.U)
            h = m.node_s0[U(n0 + k + 1)] - m.node_s0[U(n0 + k)]
            hmin = min(hmin, h)
            eps = (q[dj] - q[di]) / h
            N, _ = kernels.tension(eps, (v[dj] - v[di]) / h, EA, etaA, T0, slack)
            mi = mu * h * (w * a[di] + o * a[dj])
            mj = mu * h * (o * a[di] + w * a[dj])
            f_int[di] -= N
            Ma[di] += mi
            f_int[dj] += N
            Ma[dj] += mj
        if Ns > 1:
            hmin = min(hmin, _forces_element(m, e0 + Ns - 1, q, v, a, f_int, Ma))
    if m.par[7] > 0.0:
        for s in range(m.span_e0.shape[0]):
            n0, d0, Ns = m.span_n0[s], m.span_d0[s], m.span_N[s]
            L = _node_S(m, n0 + Ns, q) - _node_S(m, n0, q)
            for k in range(Ns - 1):
                Ma[d0 + k] += mu * L / (Ns - 1) * a[d0 + k]
    _body_terms(m, t, q, v, f_int, f_ext)
    if m.traction.on == 2:
        hmin = min(hmin, _traction_forces(m, q, v, a, f_int, f_int, f_int, f_int, Ma, False))
    for i in range(m.n_body):
        Ma[i] += m.m_diag[i] * a[i]
    return hmin


# ------------------------------------------------------------------------ remeshing


@njit(cache=True, _nrt=False)
def _remesh(m, q, v, a, ev_rows, n_ev, step, restart):
    """Remesh every span out of band; append event rows; return the new event count.

    A drum's span whose drum-side element grew past SPLIT h_t, or shrank below MERGE h_t,
    asks the loop for a new element count instead (``restart[1] = span + 1``; the Python side,
    :meth:`fem.cable_model.CableModel.recount`, builds the new mesh): one span per step."""
    lo, hi = m.par[8], m.par[9]
    for s in range(m.span_e0.shape[0]):
        n0, N = m.span_n0[s], m.span_N[s]
        # the band test needs four reference coordinates, not the whole mesh
        S_a, S_b = _node_S(m, n0, q), _node_S(m, n0 + 1, q)
        S_y, S_z = _node_S(m, n0 + N - 1, q), _node_S(m, n0 + N, q)
        h_nom = (S_z - S_a) / N
        h_first, h_last = S_b - S_a, S_z - S_y
        test_first, test_last = m.span_moving[s, 0] != 0, m.span_moving[s, 1] != 0
        h_t = m.span_target[s]
        if h_t > 0.0:  # a drum's span: its drum-side element splits or merges
            at_end = m.span_drum[s] == 1
            h_d = h_last if at_end else h_first
            if restart.shape[0] > 1 and restart[1] == 0:
                if h_d > SPLIT * h_t or (h_d < MERGE * h_t and N > 2):
                    restart[1] = s + 1
                    continue
            if N > 2:  # the band then holds the span's other end only
                if at_end:
                    test_last = False
                else:
                    test_first = False
        out = (test_first and (h_first < lo * h_nom or h_first > hi * h_nom)) or (
            test_last and (h_last < lo * h_nom or h_last > hi * h_nom)
        )
        if out:
            n_ev = _remesh_one(m, s, q, v, a, ev_rows, n_ev, step, h_first, h_last, h_nom)
    return n_ev


@njit(cache=True, _nrt=True)
def _remesh_one(m, s, q, v, a, ev_rows, n_ev, step, h_first, h_last, h_nom):
    """Remesh span s (its wheel-side element left the band); append its event row."""
    mu, paper = m.par[3], m.par[7] > 0.0
    n0, d0, N = m.span_n0[s], m.span_d0[s], m.span_N[s]
    # the fields of this span's nodes and elements only (element e0 + k joins nodes
    # n0 + k and n0 + k + 1), not of the whole mesh
    nodes = slice(n0, n0 + N + 1)
    u, du, S, _ = kernels.node_fields(
        m.node_dof[nodes], m.node_u[nodes], m.node_s[nodes], m.node_s0[nodes], q, v
    )
    ua, _, _, _ = kernels.node_fields(
        m.node_dof[nodes], m.node_u[nodes], m.node_s[nodes], m.node_s0[nodes], a, a
    )
    h = S[1:] - S[:-1]
    h_mid = h[N // 2]
    Si, un, vn, an, P0, P1, dv = remesh_span(S, u, du, ua, h, 0, 0, N, mu, paper)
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
        ev_rows[n_ev, 8] = dv
        ev_rows[n_ev, 9] = N
        ev_rows[n_ev, 10] = N
    n_ev += 1
    return n_ev


@njit(cache=True, _nrt=False)
def _node_S(m, n, q):
    """Reference coordinate of node n."""
    S = m.node_s0[n]
    for k in range(m.node_dof.shape[1]):
        d = m.node_dof[n, k]
        if d >= 0:
            S += m.node_s[n, k] * q[d]
    return S


# ------------------------------------------------------------- the loop's protocol

# step, span, h_first, h_mid, h_last, h_new, P_before, P_after, dv, N_before, N_after
EVENT_WIDTH = 11
# a drum's span (docs/theory.md 3.7): its drum-side element splits, into h_t and the rest,
# when longer than SPLIT h_t, and merges with its neighbour when shorter than MERGE h_t
SPLIT, MERGE = 1.5, 0.1

DOMAIN = 2  # evaluate's status when an element reached zero reference length
# evaluate's status when the lumped contact's active set changed in an evaluation without
# matrices (the loop treats every nonzero status as a failed attempt: solvers.hht.advance)
SET_CHANGED = 1


@njit(cache=True, _nrt=False)
def evaluate(m, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """Forces, M a and (if ``matrices``) K, C, M on the pattern; DOMAIN if some element
    reached zero reference length (more cable hauled in than a span holds)."""
    if matrices:
        hmin = _assemble(m, t, q, v, a, f_int, f_ext, Ma, K, C, M)
    else:
        hmin = _forces_light(m, t, q, v, a, f_int, f_ext, Ma)
    hoist.add_loads(m, q, f_ext)
    if m.hoist.drum_span.shape[0] > 0:  # the rope stored on the drums turns with them
        hoist.add_drum_inertia(m, q, a, Ma, K, M, matrices)
    changed = 0
    if m.traction.on == 1:  # the lumped contact: its reaction needs every force on g
        Na, Nb = _wheel_tensions(m, q, v)
        changed = traction.settle(m.traction, t, v, a, Na, Nb, f_int, f_ext, Ma, K, C, M, matrices)
    if m.bearing.dof.shape[0] > 0:  # the bearings: their reactions need every torque too
        changed += bearing.settle(m.bearing, t, v, a, f_int, f_ext, Ma, K, C, M, matrices)
    # last: the elimination of prescribed speeds takes the reaction from every force
    history.constrain(m.motion, t, v, a, f_int, f_ext, Ma, K, C, M, matrices)
    if hmin <= 0.0 or hoist.out_of_rope(m, q):
        return DOMAIN
    # the contact's active set changed under a factorisation of the other one: the
    # step is retried with full Newton (solvers.hht.advance), the new set kept
    return SET_CHANGED if changed else 0


@njit(cache=True, _nrt=False)
def audit(m, t, q, v, energy, power):
    """The energy audit's terms (:func:`audit_terms`)."""
    audit_terms(m, t, q, v, energy, power)
    return 0


@njit(cache=True, _nrt=False)
def after_step(m, t, q, v, a, events, n_ev, step, restart):
    """The drive's controller samples (fem.drive); then remesh the spans whose wheel-side
    element left the band (:func:`_remesh`)."""
    # the rope on a driven drum changes its inertia: the drive's M^-1 b follows it
    gain = hoist.drive_gain(m, q) if m.hoist.drum_span.shape[0] > 0 else 1.0
    drive.after_step(m.drive, t, q, v, a, step, restart, gain)
    if m.traction.on == 1:  # before the remesh: the active set of the accepted step
        traction.commit(m.traction, v, a, restart)
    elif m.traction.on == 2:
        _arc_tensions(m, q, v)
        traction.arc_commit(m.traction, q, v)
    bearing.commit(m.bearing, v, a, restart)
    return _remesh(m, q, v, a, events, n_ev, step, restart)


@njit(cache=True, _nrt=False)
def record(m, t, q, v, a, row):
    """One output record in the layout of :meth:`fem.cable_model.CableModel.record_layout`:
    bodies in order, then spans, then the conservation channels.  One pass over the
    elements, no allocation (it may run every step)."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, paper = m.par[4] > 0.0, m.par[7] > 0.0
    k = 0
    for b in range(m.body_kind.shape[0]):
        kind = m.body_kind[b]
        if kind == 1:
            i = m.body_x[b]
            row[k], row[k + 1], row[k + 2] = q[i], v[i], a[i]
            k += 3
        elif kind == 2:
            i = m.body_theta[b]
            row[k], row[k + 1] = q[i], v[i]
            k += 2
            if m.body_torque[b] >= 0:
                row[k] = _torque(m, m.body_torque[b], t)
                k += 1
            if m.body_x[b] >= 0:
                row[k] = q[m.body_x[b]]
                k += 1
    L_total = 0.0
    for s in range(m.span_e0.shape[0]):
        e0, n0, d0, N = m.span_e0[s], m.span_n0[s], m.span_d0[s], m.span_N[s]
        full = m.full != 0
        W = m.span_cap[s]  # the per-element channels' width (>= N)
        k_stats = k
        k_fields = k + 7
        k_tail = k_fields + (3 * W if full else 0)
        k_len = k_tail + 2
        n_slack = 0
        elong = 0.0
        t_max, t_min, t_sum, t_first, t_last = -np.inf, np.inf, 0.0, 0.0, 0.0
        P = 0.0  # span momentum (non-paper lumping: element row sums mu h / 2)
        v_interior = 0.0
        L_span = 0.0
        for j in range(N):
            e = e0 + j
            if 0 < j < N - 1:
                di, dj = U(d0 + j - 1), U(d0 + j)  # no wraparound (fem.kernels.U)
                h = m.node_s0[U(n0 + j + 1)] - m.node_s0[U(n0 + j)]
                d = q[dj] - q[di]
                eps = d / h
                deps = (v[dj] - v[di]) / h
                vi, vj = v[di], v[dj]
            else:
                i_, j_ = m.elem[e, 0], m.elem[e, 1]
                ui, vi, Si, dSi = kernels.node_kin(m, i_, q, v)
                uj, vj, Sj, dSj = kernels.node_kin(m, j_, q, v)
                h = Sj - Si
                d = uj - ui
                eps = d / h
                deps = (vj - vi - eps * (dSj - dSi)) / h
            Nt, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
            elong += d
            is_slack = slack and Nt <= 0.0
            if is_slack:
                n_slack += 1
            t_max = max(t_max, Nt)
            t_min = min(t_min, Nt)
            t_sum += Nt
            if j == 0:
                t_first = Nt
            t_last = Nt
            P += 0.5 * mu * h * (vi + vj)
            if j < N - 1:
                v_interior += vj
            L_span += h
            if full:
                row[k_fields + j] = Nt
                row[k_fields + W + j] = d
                row[k_fields + 2 * W + j] = 1.0 if is_slack else 0.0
                row[k_len + j] = h
        if full:  # past the span's count (a drum's span that gained or lost elements)
            for j in range(N, W):
                row[k_fields + j] = np.nan
                row[k_fields + W + j] = np.nan
                row[k_fields + 2 * W + j] = -1.0
                row[k_len + j] = np.nan
        row[k_stats] = t_max
        row[k_stats + 1] = t_min
        row[k_stats + 2] = t_sum / N
        row[k_stats + 3] = t_first
        row[k_stats + 4] = t_last
        row[k_stats + 5] = elong
        row[k_stats + 6] = n_slack
        S_a = _node_S(m, n0, q)
        S_b = _node_S(m, n0 + N, q)
        ua, _, _, _ = kernels.node_kin(m, n0, q, v)
        ub, _, _, _ = kernels.node_kin(m, n0 + N, q, v)
        row[k_tail] = S_b - S_a + ub - ua
        if paper:  # the span's mass in equal parts on its interior nodes
            P = mu * L_span / (N - 1) * v_interior
        row[k_tail + 1] = P
        k = k_len + (W if full else 0)
        L_total += L_span
    k = hoist.record(m, q, v, row, k)
    if m.traction.on == 2:  # and the cable on the wheel's arc (fem.traction)
        for e in range(m.traction.arc_e[0], m.traction.arc_e[1]):
            L_total += _node_S(m, m.elem[e, 1], q) - _node_S(m, m.elem[e, 0], q)
    row[k] = L_total
    row[k + 1] = mu * L_total
    k += 2
    if m.traction.on == 1:
        Na, Nb = _wheel_tensions(m, q, v)
        k = traction.record(m.traction, q, v, Na, Nb, row, k)
    elif m.traction.on == 2:
        Na, Nb = _wheel_tensions(m, q, v)
        _arc_tensions(m, q, v)
        k = traction.arc_record(m.traction, q, v, Na, Nb, row, k)
    k = bearing.record(m.bearing, row, k)
    drive.record(m.drive, t, row, k)
    history.record(m.motion, row)
    return 0
