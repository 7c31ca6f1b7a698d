"""Numba kernels of the planar cable (docs/theory.md, section 5), to the loop protocol.

The model is handed over as a :class:`PlanarData` named tuple of flat arrays; the four
protocol kernels are :func:`evaluate`, :func:`audit`, :func:`after_step` and
:func:`record` (their argument lists are those of ``/work/notes/protocol.md``).

Node layout.  Every span has its own axis (unit vector ``e``, normal ``n = (-e_y, e_x)``,
start point ``P0``); a node has an axial displacement u along the axis and a transverse
displacement w along n, in three slots:

``node_dof`` (n_nodes, 3) int64, ``node_c`` (n_nodes, 3) float64
    ``u = node_c[., 0] q[node_dof[., 0]] + node_c[., 1] q[node_dof[., 1]]`` and
    ``w = node_c[., 2] q[node_dof[., 2]]`` (-1: no DOF).  Interior node: its own u and w
    DOFs.  Tangent point at a pulley: carriage x (sign s) and wheel angle (w r) in the
    axial slots, no transverse DOF (w = 0, the wheel's transverse position).  Point mass:
    its axial DOF (sign s) and, if free, its transverse DOF.
``node_s`` (n_nodes, 2), ``node_s0`` (n_nodes,)
    Reference coordinate ``S = node_s0 + node_s[., 0] q[dof0] + node_s[., 1] q[dof1]``,
    nonzero ``node_s`` only at tangent points (material flows over the wheel).

Element law (exact geometry): chord ``c = (h + delta, omega)`` with ``h = S_j - S_i``,
``delta = u_j - u_i``, ``omega = w_j - w_i``; ``l = |c|``; strain beyond pretension
``eps = l/h - 1``; material strain rate ``deps = (dl/dt - (l/h) dh/dt)/h``; tension
``N = T0 + EA eps + etaA deps`` (zero when slack).  The force on the nodes is ``N g``
with ``g = e_c . d(delta, omega)/dq`` at fixed h, ``e_c = c/l`` (the chord direction).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import drive
from fem.drive import DriveData
from fem.history import Loads, Motions, add_forces, constrain, motion_power
from fem.history import record as record_reactions
from fem.kernels import U, body_audit, interp_sorted, tension

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = [
    "PlanarData",
    "evaluate",
    "audit",
    "after_step",
    "record",
    "N_ENERGY",
    "N_POWER",
    "N_EVENT",
    "N_SPAN_CHANNELS",
    "SPAN_CHANNELS",
]

N_ENERGY = 4  # kinetic, strain, spring, gravity
N_POWER = 7  # torque, applied_force, body_damping, drag, cable_damping, flux, hydrodynamic_drag
# event row: step, span, h_first, h_mid, h_last, h_new, P_before, P_after, Pw_before, Pw_after
N_EVENT = 10

# per-span scalar channels written by ``record`` in this order: (name, unit, description)
SPAN_CHANNELS = (
    ("tension_max", "N", "largest element tension"),
    ("tension_min", "N", "smallest element tension"),
    ("tension_mean", "N", "mean element tension"),
    ("tension_start", "N", "tension at the span's start (end-node force balance)"),
    ("tension_end", "N", "tension at the span's end (end-node force balance)"),
    ("elongation", "m", "stretched length minus reference length (beyond pretension)"),
    ("slack_count", "1", "number of slack elements"),
    ("length", "m", "chord length between the span's end points in space"),
    ("arc_length", "m", "stretched length of the cable in the span"),
    ("momentum", "kg m/s", "axial momentum of the span (along its axis)"),
    ("transverse_momentum", "kg m/s", "transverse momentum of the span (along its normal)"),
    ("transverse_max", "m", "largest |w| over the nodes (from the span's axis)"),
    ("transverse_mid", "m", "w at mid-span (S halfway between the ends)"),
    ("sag", "m", "largest distance from the chord (+ toward gravity, - bowed up), parabolic"),
    ("angle_start", "rad", "cable angle at the start, from the span axis toward n"),
    ("angle_end", "rad", "cable angle at the end, from the span axis toward n"),
)
N_SPAN_CHANNELS = len(SPAN_CHANNELS)


class PlanarData(NamedTuple):
    """Flat arrays of a :class:`fem.planar_model.PlanarModel` (layout: module docstring)."""

    elem: np.ndarray  # (n_elem, 2) node indices
    node_dof: np.ndarray  # (n_nodes, 3)
    node_c: np.ndarray  # (n_nodes, 3)
    node_s: np.ndarray  # (n_nodes, 2)
    node_s0: np.ndarray  # (n_nodes,) changed in place by remeshing
    scatter: np.ndarray  # (n_elem, 36): CSC position of local entry (a, b), -1 if none
    diag_pos: np.ndarray  # (ndof,) CSC position of each diagonal entry
    elem_span: np.ndarray  # (n_elem,) span of each element
    elem_flow: np.ndarray  # (n_elem,) 1 / 2 if node i / j is a tangent point, else 0
    elem_plain: np.ndarray  # (n_elem,) 1 if both nodes are span-interior (the fast path)
    span_e0: np.ndarray  # first element of each span
    span_n0: np.ndarray  # first node
    span_d0: np.ndarray  # first interior DOF (u of the first interior node)
    span_N: np.ndarray  # elements
    span_moving: np.ndarray  # (n_spans, 2) start/end is a tangent point
    span_geom: np.ndarray  # (n_spans, 4): P0x, P0y (m), ex, ey (axis unit vector)
    span_wnet: np.ndarray  # (n_spans,) weight minus buoyancy per reference length, N/m
    span_drag: np.ndarray  # (n_spans, 2) normal, tangential drag factors, N s^2/m^3
    # (n_spans, 2) Morison added mass per reference length along / across the axis, kg/m
    span_added: np.ndarray
    m_diag: np.ndarray  # (ndof,) body masses and inertias
    k_diag: np.ndarray  # (ndof,) body springs
    c_diag: np.ndarray  # (ndof,) body dampers
    f_const: np.ndarray  # (ndof,) constant applied body forces (tensioners)
    f_grav: np.ndarray  # (ndof,) constant gravity + buoyancy on body DOFs (free mass)
    drag: np.ndarray  # (ndof,) quadratic drag coefficient on body DOFs
    torque_dof: np.ndarray  # (n_driven,) theta DOFs with a feed-forward torque
    torque_par: np.ndarray  # (n_driven, 6): r, M_eff, c_d, V, t_ramp, t_hold
    # EA, etaA, T0, mu, slack, mass w, mass o, band lo, band hi, cubic transfer, full,
    # transverse momentum correction
    par: np.ndarray
    n_body: int
    drive: DriveData  # the drive of the (first) driven pulley (fem.drive)
    history: Loads  # tabulated forces and torques (fem.history; empty: none)
    motion: Motions  # prescribed body speeds (fem.history; empty: none)


# ------------------------------------------------------------------- element pieces


@njit(cache=True, inline="always", _nrt=False)
def _node(nd, nc, ns, ns0, n, q, v):
    """(u, du, w, dw, S, dS) of node n (the node arrays of PlanarData: passing them,
    not the whole named tuple, keeps this call cheap when it is not inlined)."""
    u = 0.0
    du = 0.0
    S = ns0[n]
    dS = 0.0
    d = nd[n, 0]
    if d >= 0:  # the two axial slots, written out
        c = nc[n, 0]
        u += c * q[d]
        du += c * v[d]
        S += ns[n, 0] * q[d]
        dS += ns[n, 0] * v[d]
    d = nd[n, 1]
    if d >= 0:
        c = nc[n, 1]
        u += c * q[d]
        du += c * v[d]
        S += ns[n, 1] * q[d]
        dS += ns[n, 1] * v[d]
    w = 0.0
    dw = 0.0
    d = nd[n, 2]
    if d >= 0:
        w = nc[n, 2] * q[d]
        dw = nc[n, 2] * v[d]
    return u, du, w, dw, S, dS


@njit(cache=True, inline="always", _nrt=False)
def _interior(plain, e0, N, k):
    """Node k of the span of N elements from e0 is span-interior if an element beside it
    is plain (``elem_plain``: DOFs (d, d + 1), coefficients 1, S fixed), so that its
    values are ``q[d], q[d + 1], node_s0`` directly: hot loops read them so (a call of
    :func:`_node` there cost about 20 ns)."""
    return 0 < k < N and (plain[e0 + k - 1] != 0 or plain[e0 + k] != 0)


@njit(cache=True, _nrt=False)
def _node_S(nd, ns, ns0, n, q):
    S = ns0[n]
    for k in range(2):
        d = nd[n, k]
        if d >= 0:
            S += ns[n, k] * q[d]
    return S


@njit(cache=True, inline="always", _nrt=False)
def chord(h, dh, delta, ddelta, omega, domega):
    """Chord length l, strain eps = l/h - 1 and material strain rate deps of an element.

    Written without cancellation: ``l - h = (delta (2h + delta) + omega^2) / (l + h)``,
    and ``dl/dt - dh/dt = (c_x ddelta + c_y domega - c_y^2 dh / (c_x + l)) / l``; with
    omega = 0 they reduce to the axial model's delta/h and (ddelta - eps dh)/h.  For a
    chord turned back (c_x <= 0) ``c_y^2 / (c_x + l)`` is ``l - c_x`` (no cancellation
    there; c_x + l is 0 when the chord lies along -x).  A chord of zero length (l = 0,
    outside the domain: the callers return code 2) has no rate: deps = 0.
    """
    cx = h + delta
    l = math.sqrt(cx * cx + omega * omega)
    eps = (delta * (2.0 * h + delta) + omega * omega) / ((l + h) * h)
    if l <= 0.0:
        return cx, l, eps, 0.0
    if cx > 0.0:
        rel = (cx * ddelta + omega * domega - omega * omega * dh / (cx + l)) / l
    else:
        rel = (cx * ddelta + omega * domega - (l - cx) * dh) / l
    deps = (rel - eps * dh) / h
    return cx, l, eps, deps


@njit(cache=True, inline="always", _nrt=False)
def _strain_density(eps, EA, T0, slack):
    """W(eps) = int_0^eps N_el: stored energy per unit reference length (J/m)."""
    if slack and T0 + EA * eps <= 0.0:
        return -0.5 * T0 * T0 / EA
    return T0 * eps + 0.5 * EA * eps * eps


@njit(cache=True, inline="always", _nrt=False)
def _drag_force(cn, ct, l, e1, e2, Vx, Vy):
    """Morison drag on an element (N, local axes) at mean velocity (Vx, Vy) relative to
    still water: normal ``-cn |Vn| Vn`` and tangential ``-ct |Vt| Vt`` per current length."""
    Vt = Vx * e1 + Vy * e2
    Vn = -Vx * e2 + Vy * e1
    fn = -cn * abs(Vn) * Vn * l
    ft = -ct * abs(Vt) * Vt * l
    return ft * e1 - fn * e2, ft * e2 + fn * e1, Vt, Vn


@njit(cache=True, _nrt=False)
def _torque(m, k, t):
    """Torque on driven pulley k: its feed-forward law on the drive's reference, or the
    drive's held controller output (fem.drive; as the axial model's)."""
    return drive.pulley_torque(m.drive, m.torque_par[k], t)


# ----------------------------------------------------------------------- evaluate


@njit(cache=True, _nrt=False)
def evaluate(m, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """Forces, M a and (if ``matrices``) the data of K, C, M on the fixed pattern.

    Returns 0, 1 if an element's reference length h <= 0, 2 if a chord length is 0.
    The tangents are the symmetric parts (docs/theory.md, 5.3): material stiffness
    ``(EA - etaA dh/h)/h g g^T``, geometric ``N/l B^T (I - e e^T) B``, viscous ``etaA/h
    g g^T``, drag ``dF/dV``; left to the Newton iterations are the O(eps) terms of the
    wheel angle in h, the viscous rotation term and the q-derivatives of the loads.
    """
    nd, nc, ns, ns0 = m.node_dof, m.node_c, m.node_s, m.node_s0
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, mw, mo = m.par[4] > 0.0, m.par[5], m.par[6]
    f_int[:] = 0.0
    f_ext[:] = 0.0
    Ma[:] = 0.0
    if matrices:
        K[:] = 0.0
        C[:] = 0.0
        M[:] = 0.0
    dd00 = dd01 = dd11 = 0.0  # the drag tangent's (u, w) block of a general element
    for e in range(m.elem.shape[0]):
        if m.elem_plain[e]:
            # the fast path for an element between two span-interior nodes (most of them):
            # DOFs (u_i, w_i, u_j, w_j) = (d_i, d_i + 1, d_j, d_j + 1), h fixed; the same
            # law and tangents as the general path below, written out in this loop
            i, j = m.elem[e, 0], m.elem[e, 1]
            di, dj = m.node_dof[i, 0], m.node_dof[j, 0]
            # unsigned indices: no negative-index wraparound (fem.kernels.U)
            i0, i1, j0, j1 = U(di), U(di + 1), U(dj), U(dj + 1)
            h = m.node_s0[U(j)] - m.node_s0[U(i)]
            if h <= 0.0:
                return 1
            s = U(m.elem_span[e])
            dl, om = q[j0] - q[i0], q[j1] - q[i1]
            ddl, dom = v[j0] - v[i0], v[j1] - v[i1]
            # chord() with dh = 0, with one division per length
            cx = h + dl
            l = math.sqrt(cx * cx + om * om)
            if l <= 0.0:
                return 2
            il, ih = 1.0 / l, 1.0 / h
            eps = (dl * (2.0 * h + dl) + om * om) * ih / (l + h)
            e1, e2 = cx * il, om * il
            deps = (e1 * ddl + e2 * dom) * ih
            N, _ = tension(eps, deps, EA, etaA, T0, slack)
            taut = N > 0.0 or not slack
            wnet = m.span_wnet[s]
            qu = -wnet * m.span_geom[s, 3] * 0.5 * h
            qw = -wnet * m.span_geom[s, 2] * 0.5 * h
            cn, ct = m.span_drag[s, 0], m.span_drag[s, 1]
            wet = cn > 0.0 or ct > 0.0
            Fx = 0.0
            Fy = 0.0
            D00 = 0.0
            D01 = 0.0
            D11 = 0.0
            if wet:
                Vx = 0.5 * (v[i0] + v[j0])
                Vy = 0.5 * (v[i1] + v[j1])
                Fx, Fy, Vt, Vn = _drag_force(cn, ct, l, e1, e2, Vx, Vy)
                # 2 c |V| l / 4: each node carries half, V is the mean of the two
                an = 0.5 * cn * abs(Vn) * l
                at = 0.5 * ct * abs(Vt) * l
                D00 = an * e2 * e2 + at * e1 * e1
                D11 = an * e1 * e1 + at * e2 * e2
                D01 = (at - an) * e1 * e2
            fu, fw = N * e1, N * e2
            f_int[i0] -= fu
            f_int[i1] -= fw
            f_int[j0] += fu
            f_int[j1] += fw
            lu, lw = qu + 0.5 * Fx, qw + 0.5 * Fy
            f_ext[i0] += lu
            f_ext[i1] += lw
            f_ext[j0] += lu
            f_ext[j1] += lw
            mh = mu * h
            Ma[i0] += mh * (mw * a[i0] + mo * a[j0])
            Ma[i1] += mh * (mw * a[i1] + mo * a[j1])
            Ma[j0] += mh * (mo * a[i0] + mw * a[j0])
            Ma[j1] += mh * (mo * a[i1] + mw * a[j1])
            # the water's added mass, on the material acceleration in span axes (theory
            # 5.12); a separate term, so that a span without it runs as before to the bit
            hu, hw = m.span_added[s, 0] * h, m.span_added[s, 1] * h
            added = hu != 0.0 or hw != 0.0
            if added:
                Ma[i0] += hu * (mw * a[i0] + mo * a[j0])
                Ma[i1] += hw * (mw * a[i1] + mo * a[j1])
                Ma[j0] += hu * (mo * a[i0] + mw * a[j0])
                Ma[j1] += hw * (mo * a[i1] + mw * a[j1])
            if not matrices:
                continue
            # local (u_i, w_i, u_j, w_j) = element slots (0, 2, 3, 5), B signs (-, -, +, +):
            # K = [[k, -k], [-k, k]] with k the 2 x 2 (u, w) block, the same for C's
            # element part; the drag block is unsigned (it acts on the mean velocity)
            ke, ce, geo = 0.0, 0.0, 0.0
            if taut:
                ke, ce, geo = EA / h, etaA / h, N / l
            kuu = ke * e1 * e1 + geo * e2 * e2
            kww = ke * e2 * e2 + geo * e1 * e1
            kuw = (ke - geo) * e1 * e2
            cuu, cww, cuw = ce * e1 * e1, ce * e2 * e2, ce * e1 * e2
            sc = m.scatter[e]
            mdi, moi = mh * mw, mh * mo
            # same node (i, i) and (j, j): slots (0, 2) and (3, 5)
            for o in (0, 3):
                p_uu, p_uw = U(sc[7 * o]), U(sc[7 * o + 2])
                p_wu, p_ww = U(sc[7 * o + 12]), U(sc[7 * o + 14])
                K[p_uu] += kuu
                K[p_ww] += kww
                K[p_uw] += kuw
                K[p_wu] += kuw
                C[p_uu] += cuu + D00
                C[p_ww] += cww + D11
                C[p_uw] += cuw + D01
                C[p_wu] += cuw + D01
                M[p_uu] += mdi
                M[p_ww] += mdi
                if added:
                    M[p_uu] += hu * mw
                    M[p_ww] += hw * mw
            # node pairs (i, j) and (j, i)
            for r0, c0 in ((0, 3), (3, 0)):
                b0 = 6 * r0 + c0
                p_uu, p_uw = U(sc[b0]), U(sc[b0 + 2])
                p_wu, p_ww = U(sc[b0 + 12]), U(sc[b0 + 14])
                K[p_uu] -= kuu
                K[p_ww] -= kww
                K[p_uw] -= kuw
                K[p_wu] -= kuw
                C[p_uu] += D00 - cuu
                C[p_ww] += D11 - cww
                C[p_uw] += D01 - cuw
                C[p_wu] += D01 - cuw
                if moi != 0.0:  # zero for the lumped mass
                    M[p_uu] += moi
                    M[p_ww] += moi
                    if added:
                        M[p_uu] += hu * mo
                        M[p_ww] += hw * mo
            continue
        i, j = m.elem[e, 0], m.elem[e, 1]
        s = m.elem_span[e]
        ui, dui, wi, dwi, Si, dSi = _node(nd, nc, ns, ns0, i, q, v)
        uj, duj, wj, dwj, Sj, dSj = _node(nd, nc, ns, ns0, j, q, v)
        h = Sj - Si
        if h <= 0.0:
            return 1
        dh = dSj - dSi
        cx, l, eps, deps = chord(h, dh, uj - ui, duj - dui, wj - wi, dwj - dwi)
        if l <= 0.0:
            return 2
        e1 = cx / l
        e2 = (wj - wi) / l
        N, _ = tension(eps, deps, EA, etaA, T0, slack)
        taut = N > 0.0 or not slack
        dofs = (nd[i, 0], nd[i, 1], nd[i, 2], nd[j, 0], nd[j, 1], nd[j, 2])
        # the signed coefficients of B (node i negative) and g = e_c . B (theory 5.2)
        cf = (-nc[i, 0], -nc[i, 1], -nc[i, 2], nc[j, 0], nc[j, 1], nc[j, 2])
        g = (cf[0] * e1, cf[1] * e1, cf[2] * e2, cf[3] * e1, cf[4] * e1, cf[5] * e2)
        # distributed load (weight - buoyancy), half an element's on each node
        wnet = m.span_wnet[s]
        ex, ey = m.span_geom[s, 2], m.span_geom[s, 3]
        qu = -wnet * ey * 0.5 * h
        qw = -wnet * ex * 0.5 * h
        # drag on the element's mean material velocity
        cn, ct = m.span_drag[s, 0], m.span_drag[s, 1]
        wet = cn > 0.0 or ct > 0.0
        Fx = 0.0
        Fy = 0.0
        if wet:
            Vx = 0.5 * (dui + duj)
            Vy = 0.5 * (dwi + dwj)
            Fx, Fy, Vt, Vn = _drag_force(cn, ct, l, e1, e2, Vx, Vy)
            if matrices:
                an = 2.0 * cn * abs(Vn) * l
                at = 2.0 * ct * abs(Vt) * l
                dd00 = an * e2 * e2 + at * e1 * e1
                dd11 = an * e1 * e1 + at * e2 * e2
                dd01 = (at - an) * e1 * e2
        # node accelerations (for M a)
        aui, _, awi, _, _, _ = _node(nd, nc, ns, ns0, i, a, a)
        auj, _, awj, _, _, _ = _node(nd, nc, ns, ns0, j, a, a)
        mh = mu * h
        hu, hw = m.span_added[s, 0] * h, m.span_added[s, 1] * h
        added = hu != 0.0 or hw != 0.0
        for b in range(6):
            d = dofs[b]
            if d < 0:
                continue
            c_node = m.node_c[i, b] if b < 3 else m.node_c[j, b - 3]
            f_int[d] += N * g[b]
            if b % 3 < 2:
                f_ext[d] += c_node * (qu + 0.5 * Fx)
                acc = mw * aui + mo * auj if b < 3 else mo * aui + mw * auj
                ha = hu
            else:
                f_ext[d] += c_node * (qw + 0.5 * Fy)
                acc = mw * awi + mo * awj if b < 3 else mo * awi + mw * awj
                ha = hw
            Ma[d] += c_node * mh * acc
            if added:
                Ma[d] += c_node * ha * acc
            if not matrices:
                continue
            for c in range(6):
                p = m.scatter[e, 6 * b + c]
                if p < 0:
                    continue
                ra, rc = b % 3 < 2, c % 3 < 2  # axial directions
                c_node2 = m.node_c[i, c] if c < 3 else m.node_c[j, c - 3]
                if ra == rc:
                    M[p] += mh * (mw if (b < 3) == (c < 3) else mo) * c_node * c_node2
                    if added:
                        ha2 = hu if ra else hw
                        M[p] += ha2 * (mw if (b < 3) == (c < 3) else mo) * c_node * c_node2
                if taut:
                    gg = g[b] * g[c]
                    ce = etaA / h
                    ke = (EA - etaA * dh / h) / h
                    if ra and rc:
                        P = e2 * e2
                    elif not ra and not rc:
                        P = e1 * e1
                    else:
                        P = -e1 * e2
                    K[p] += ke * gg + N / l * cf[b] * cf[c] * P
                    C[p] += ce * gg
                if wet:
                    D = dd00 if ra and rc else (dd11 if not ra and not rc else dd01)
                    C[p] += 0.25 * c_node * c_node2 * D
    for k in range(m.n_body):  # the body arrays are zero beyond the body DOFs
        f_int[k] += m.k_diag[k] * q[k] + m.c_diag[k] * v[k]
        f_ext[k] += m.f_const[k] + m.f_grav[k]
        if m.drag[k] != 0.0:
            f_ext[k] -= m.drag[k] * v[k] * abs(v[k])
        Ma[k] += m.m_diag[k] * a[k]
        if matrices:
            p = m.diag_pos[k]
            K[p] += m.k_diag[k]
            C[p] += m.c_diag[k] + 2.0 * m.drag[k] * abs(v[k])
            M[p] += m.m_diag[k]
    for k in range(m.torque_dof.shape[0]):
        f_ext[m.torque_dof[k]] += _torque(m, k, t)
    add_forces(m.history, t, f_ext)
    constrain(m.motion, t, v, a, f_int, f_ext, Ma, K, C, M, matrices)
    return 0


# -------------------------------------------------------------------------- audit


@njit(cache=True, inline="always", _nrt=False)
def _added_form(mau, maw, mw, mo, dui, duj, dwi, dwj):
    """The element's added-mass form on its nodal velocities, per reference length: the
    water's kinetic energy is h times it (mass ``ma h [[w, o], [o, w]]`` per direction)."""
    form = 0.5 * mw * (mau * (dui * dui + duj * duj) + maw * (dwi * dwi + dwj * dwj))
    return form + mo * (mau * dui * duj + maw * dwi * dwj)


@njit(cache=True, _nrt=False)
def audit(m, t, q, v, energy, power):
    """Stored energies (J) and source powers (W, + into the system); returns 0.

    energy: kinetic, strain, spring, gravity (weight minus buoyancy, heights from the
    span geometry).  power: torque, applied_force, body_damping, drag (bodies),
    cable_damping, flux (energy carried with material over the wheels: strain, kinetic
    and potential), hydrodynamic_drag (cable).  docs/theory.md, 5.6.
    """
    nd, nc, ns, ns0 = m.node_dof, m.node_c, m.node_s, m.node_s0
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, mw, mo = m.par[4] > 0.0, m.par[5], m.par[6]
    strain = 0.0
    damp = 0.0
    flux = 0.0
    kin = 0.0
    grav = 0.0
    hydro = 0.0
    for e in range(m.elem.shape[0]):
        s = m.elem_span[e]
        i, j = m.elem[e, 0], m.elem[e, 1]
        if m.elem_plain[e]:
            # span-interior element (as in evaluate): h fixed, no flux
            di, dj = nd[i, 0], nd[j, 0]
            i0, i1, j0, j1 = U(di), U(di + 1), U(dj), U(dj + 1)  # no wraparound (U)
            h = ns0[U(j)] - ns0[U(i)]
            delta, omega = q[j0] - q[i0], q[j1] - q[i1]
            dui, duj, dwi, dwj = v[i0], v[j0], v[i1], v[j1]
            cx = h + delta
            l = math.sqrt(cx * cx + omega * omega)
            il, ih = 1.0 / l, 1.0 / h
            eps = (delta * (2.0 * h + delta) + omega * omega) * ih / (l + h)
            e1, e2 = cx * il, omega * il
            deps = (e1 * (duj - dui) + e2 * (dwj - dwi)) * ih
            N, N_el = tension(eps, deps, EA, etaA, T0, slack)
            strain += h * _strain_density(eps, EA, T0, slack)
            damp -= (N - N_el) * h * deps
            kin += h * (
                0.5 * mu * mw * (dui * dui + duj * duj + dwi * dwi + dwj * dwj)
                + mu * mo * (dui * duj + dwi * dwj)
            )
            mau, maw = m.span_added[s, 0], m.span_added[s, 1]
            if mau != 0.0 or maw != 0.0:  # the water's, as in evaluate (theory 5.12)
                kin += h * _added_form(mau, maw, mw, mo, dui, duj, dwi, dwj)
            P0y, ex, ey = m.span_geom[s, 1], m.span_geom[s, 2], m.span_geom[s, 3]
            ybar = P0y + 0.5 * ((ns0[U(i)] + q[i0] + ns0[U(j)] + q[j0]) * ey + (q[i1] + q[j1]) * ex)
            grav += m.span_wnet[s] * h * ybar
            cn, ct = m.span_drag[s, 0], m.span_drag[s, 1]
            if cn > 0.0 or ct > 0.0:
                Vx = 0.5 * (dui + duj)
                Vy = 0.5 * (dwi + dwj)
                Fx, Fy, _, _ = _drag_force(cn, ct, l, e1, e2, Vx, Vy)
                hydro += Fx * Vx + Fy * Vy
            continue
        ui, dui, wi, dwi, Si, dSi = _node(nd, nc, ns, ns0, i, q, v)
        uj, duj, wj, dwj, Sj, dSj = _node(nd, nc, ns, ns0, j, q, v)
        h = Sj - Si
        dh = dSj - dSi
        delta = uj - ui
        omega = wj - wi
        cx, l, eps, deps = chord(h, dh, delta, duj - dui, omega, dwj - dwi)
        N, N_el = tension(eps, deps, EA, etaA, T0, slack)
        Wd = _strain_density(eps, EA, T0, slack)
        strain += h * Wd
        damp -= (N - N_el) * h * deps
        X = (cx * delta + omega * omega) / (h * l)  # l/h - e_1: the flux of the chord
        # the element mass form on the nodal velocities: times h, the kinetic energy;
        # times dh/dt, 1/2 v^T (dM/dt) v (material flowing over the wheels)
        form = 0.5 * mu * (mw * (dui * dui + duj * duj + dwi * dwi + dwj * dwj))
        form += mu * mo * (dui * duj + dwi * dwj)
        mau, maw = m.span_added[s, 0], m.span_added[s, 1]
        if mau != 0.0 or maw != 0.0:  # the water's, carried with the span's material too
            form += _added_form(mau, maw, mw, mo, dui, duj, dwi, dwj)
        kin += h * form
        flux += (Wd - N * X) * dh + dh * form
        P0y, ex, ey = m.span_geom[s, 1], m.span_geom[s, 2], m.span_geom[s, 3]
        ybar = P0y + 0.5 * ((Si + ui + Sj + uj) * ey + (wi + wj) * ex)
        wnet = m.span_wnet[s]
        grav += wnet * h * ybar
        flux += wnet * (dh * ybar + 0.5 * h * (dSi + dSj) * ey)
        cn, ct = m.span_drag[s, 0], m.span_drag[s, 1]
        if cn > 0.0 or ct > 0.0:
            Vx = 0.5 * (dui + duj)
            Vy = 0.5 * (dwi + dwj)
            Fx, Fy, _, _ = _drag_force(cn, ct, l, cx / l, omega / l, Vx, Vy)
            hydro += Fx * Vx + Fy * Vy
    spring, body_kin, body_damp, applied, drag, torque = body_audit(m, t, q, v)
    if m.motion.dofs.shape[0] > 0:  # the reactions that hold prescribed speeds
        applied += motion_power(m.motion, v)
    kin += body_kin
    for k in range(m.n_body):
        grav -= m.f_grav[k] * q[k]
    energy[0], energy[1], energy[2], energy[3] = kin, strain, spring, grav
    power[0], power[1], power[2], power[3] = torque, applied, body_damp, drag
    power[4], power[5], power[6] = damp, flux, hydro
    return 0


# ------------------------------------------------------------------------- remesh


@njit(cache=True, _nrt=False)
def _span_momenta(m, s, q, v):
    """Axial and transverse momentum of span s (kg m/s): every lumped / consistent /
    average element mass has row sums mu h / 2; the transverse material velocity at a
    tangent point is (dh/h) w of its neighbour."""
    nd, nc, ns, ns0 = m.node_dof, m.node_c, m.node_s, m.node_s0
    mu = m.par[3]
    e0, N = m.span_e0[s], m.span_N[s]
    Pu = 0.0
    Pw = 0.0
    for k in range(N):
        e = e0 + k
        i, j = m.elem[e, 0], m.elem[e, 1]
        if m.elem_plain[e]:  # two span-interior nodes: the general path's values, directly
            di, dj = nd[i, 0], nd[j, 0]
            h = ns0[j] - ns0[i]
            Pu += 0.5 * mu * h * (v[di] + v[dj])
            Pw += 0.5 * mu * h * (v[di + 1] + v[dj + 1])
            continue
        _, dui, wi, dwi, Si, dSi = _node(nd, nc, ns, ns0, i, q, v)
        _, duj, wj, dwj, Sj, dSj = _node(nd, nc, ns, ns0, j, q, v)
        h = Sj - Si
        if m.elem_flow[e] == 1:
            dwi = (dSj - dSi) * (wj - wi) / h
        elif m.elem_flow[e] == 2:
            dwj = (dSj - dSi) * (wi - wj) / h
        Pu += 0.5 * mu * h * (dui + duj)
        Pw += 0.5 * mu * h * (dwi + dwj)
    return Pu, Pw


@njit(cache=True, inline="always", _nrt=False)
def _lagrange4(S, x, k0):
    """The 4 cubic Lagrange weights at x of the nodes k0 .. k0 + 3 (one division each)."""
    x0, x1, x2, x3 = S[k0], S[k0 + 1], S[k0 + 2], S[k0 + 3]
    d0, d1, d2, d3 = x - x0, x - x1, x - x2, x - x3
    l0 = d1 * d2 * d3 / ((x0 - x1) * (x0 - x2) * (x0 - x3))
    l1 = d0 * d2 * d3 / ((x1 - x0) * (x1 - x2) * (x1 - x3))
    l2 = d0 * d1 * d3 / ((x2 - x0) * (x2 - x1) * (x2 - x3))
    l3 = d0 * d1 * d2 / ((x3 - x0) * (x3 - x1) * (x3 - x2))
    return l0, l1, l2, l3


@njit(cache=True, _nrt=True)
def transfer_fields(S_old, F, S_new, cubic):
    """Interpolate the nodal fields F (k, n + 1) on S_old (increasing) at S_new: (k, m).

    Linear (``np.interp``'s formula) or 4-point Lagrange on the interval's neighbours (stencils
    shifted inward at the ends), error O(h^2) or O(h^4); the weights are found once for
    all k fields.
    """
    nf, nn, m = F.shape[0], S_old.shape[0], S_new.shape[0]
    out = np.empty((nf, m))
    if not cubic or nn < 4:
        for f in range(nf):
            interp_sorted(S_new, S_old, F[f], out[f])
        return out
    k = 0
    for p in range(m):
        x = S_new[p]
        while k < nn - 2 and S_old[k + 1] <= x:
            k += 1
        k0 = min(max(k - 1, 0), nn - 4)
        l0, l1, l2, l3 = _lagrange4(S_old, x, k0)
        for f in range(nf):
            out[f, p] = l0 * F[f, k0] + l1 * F[f, k0 + 1] + l2 * F[f, k0 + 2] + l3 * F[f, k0 + 3]
    return out


@njit(cache=True, _nrt=True)
def transfer(S_old, f, S_new, cubic):
    """One field of :func:`transfer_fields`."""
    F = np.empty((1, f.shape[0]))
    F[0] = f
    return transfer_fields(S_old, F, S_new, cubic)[0]


@njit(cache=True, _nrt=True)
def remesh_span(m, s, q, v, a):
    """Remesh span s into equal elements between its end coordinates, in place.

    Axial u, du, a: linear interpolation in S plus a uniform velocity that keeps the
    axial momentum (as the axial model); transverse w, dw, a: linear or cubic
    (``par[9]``) of the material's fields (at a tangent point the material velocity
    and acceleration, not the node's zero slot), with a uniform velocity that keeps the
    transverse momentum only if ``par[11]``.  Returns (Pu_before, Pu_after, Pw_before,
    Pw_after).
    """
    nd, nc, ns, ns0 = m.node_dof, m.node_c, m.node_s, m.node_s0
    cubic = m.par[9] > 0.0
    mu = m.par[3]
    n0, d0, N = m.span_n0[s], m.span_d0[s], m.span_N[s]
    Sn = np.empty(N + 1)
    un = np.empty(N + 1)
    vu = np.empty(N + 1)
    au = np.empty(N + 1)
    Wf = np.empty((3, N + 1))  # w, dw/dt and its acceleration
    wn, vw, aw = Wf[0], Wf[1], Wf[2]
    e0 = m.span_e0[s]
    for k in range(N + 1):
        if _interior(m.elem_plain, e0, N, k):
            d = nd[n0 + k, 0]
            u, du, w, dw, S = q[d], v[d], q[d + 1], v[d + 1], ns0[n0 + k]
            ua, wa = a[d], a[d + 1]
        else:
            u, du, w, dw, S, _ = _node(nd, nc, ns, ns0, n0 + k, q, v)
            ua, _, wa, _, _, _ = _node(nd, nc, ns, ns0, n0 + k, a, a)
        Sn[k], un[k], vu[k], au[k], wn[k], vw[k], aw[k] = S, u, du, ua, w, dw, wa
    # at a tangent point the node's transverse slot is 0, but the material there slides
    # along the sloped end element: interpolate the material's velocity and acceleration
    for e, kT, kP in ((e0, 0, 1), (e0 + N - 1, N, N - 1)):
        if m.elem_flow[e] == 0:
            continue
        _, _, _, _, ST, dST = _node(nd, nc, ns, ns0, n0 + kT, q, v)
        # d2S/dt2 of the tangent point from the accelerations
        _, _, _, _, ST_a, _ = _node(nd, nc, ns, ns0, n0 + kT, a, a)
        sgn = 1.0 if kT == N else -1.0
        h = sgn * (ST - Sn[kP])
        dh = sgn * dST
        d2h = sgn * (ST_a - m.node_s0[n0 + kT])
        WP, VP = wn[kP], vw[kP]
        vw[kT] = dh * WP / h
        aw[kT] = (d2h * WP + 2.0 * dh * VP) / h - 2.0 * dh * dh * WP / (h * h)
    Pu0, Pw0 = _span_momenta(m, s, q, v)
    S_new = np.linspace(Sn[0], Sn[N], N + 1)
    Si = S_new[1:N]
    u_new, vu_new, au_new = np.empty(N - 1), np.empty(N - 1), np.empty(N - 1)
    interp_sorted(Si, Sn, un, u_new)
    interp_sorted(Si, Sn, vu, vu_new)
    interp_sorted(Si, Sn, au, au_new)
    W = transfer_fields(Sn, Wf, Si, cubic)
    w_new, vw_new, aw_new = W[0], W[1], W[2]
    m.node_s0[n0 + 1 : n0 + N] = Si
    for k in range(N - 1):
        q[d0 + 2 * k] = u_new[k]
        v[d0 + 2 * k] = vu_new[k]
        a[d0 + 2 * k] = au_new[k]
        q[d0 + 2 * k + 1] = w_new[k]
        v[d0 + 2 * k + 1] = vw_new[k]
        a[d0 + 2 * k + 1] = aw_new[k]
    Pu1, Pw1 = _span_momenta(m, s, q, v)
    # interior nodal masses of equal elements: mu h each
    m_int = mu * (Sn[N] - Sn[0]) / N * (N - 1)
    du = (Pu0 - Pu1) / m_int
    dw = (Pw0 - Pw1) / m_int if m.par[11] > 0.0 else 0.0
    for k in range(N - 1):
        v[d0 + 2 * k] += du
        v[d0 + 2 * k + 1] += dw
    Pu2, Pw2 = _span_momenta(m, s, q, v)
    return Pu0, Pu2, Pw0, Pw2


@njit(cache=True, _nrt=False)
def after_step(m, t, q, v, a, events, n_ev, step, restart):
    """Remesh every span whose wheel-side element left the band (protocol kernel; the
    loop restarts the step history after an event, so ``restart`` is left alone).

    Appends one row per remesh (columns: step, span, h_first, h_mid, h_last, h_new,
    Pu_before, Pu_after, Pw_before, Pw_after) if there is room; returns the new count.
    """
    drive.after_step(m.drive, t, q, v, a, step, restart, 1.0)  # a sample of the controller, if due
    return remesh_spans(m, q, v, a, events, n_ev, step)


@njit(cache=True, _nrt=False)
def remesh_spans(m, q, v, a, events, n_ev, step):
    """The remeshes of :func:`after_step`: every span whose wheel-side element left the
    band, with its event rows; returns the new event count.  Also called by the static
    solve between Newton iterates (fem.planar_static), where material flows over the
    wheels as the spans sag."""
    nd, ns, ns0 = m.node_dof, m.node_s, m.node_s0
    lo, hi = m.par[7], m.par[8]
    for s in range(m.span_e0.shape[0]):
        if m.span_moving[s, 0] == 0 and m.span_moving[s, 1] == 0:
            continue
        n0, N = m.span_n0[s], m.span_N[s]
        S_a, S_b = _node_S(nd, ns, ns0, n0, q), _node_S(nd, ns, ns0, n0 + 1, q)
        S_y, S_z = _node_S(nd, ns, ns0, n0 + N - 1, q), _node_S(nd, ns, ns0, n0 + N, q)
        h_nom = (S_z - S_a) / N
        h_first, h_last = S_b - S_a, S_z - S_y
        out = (m.span_moving[s, 0] != 0 and (h_first < lo * h_nom or h_first > hi * h_nom)) or (
            m.span_moving[s, 1] != 0 and (h_last < lo * h_nom or h_last > hi * h_nom)
        )
        if not out:
            continue
        h_mid = _node_S(nd, ns, ns0, n0 + N // 2 + 1, q) - _node_S(nd, ns, ns0, n0 + N // 2, q)
        Pu0, Pu1, Pw0, Pw1 = remesh_span(m, s, q, v, a)
        if n_ev < events.shape[0]:
            row = events[n_ev]
            row[0], row[1], row[2], row[3], row[4] = step, s, h_first, h_mid, h_last
            row[5], row[6], row[7], row[8], row[9] = h_nom, Pu0, Pu1, Pw0, Pw1
        n_ev += 1
    return n_ev


# ------------------------------------------------------------------------- record


@njit(cache=True, inline="always", _nrt=False)
def _position(m, s, S, u, w):
    """Global position of a point of span s with local (S + u, w)."""
    P0x, P0y, ex, ey = m.span_geom[s, 0], m.span_geom[s, 1], m.span_geom[s, 2], m.span_geom[s, 3]
    x = S + u
    return P0x + x * ex - w * ey, P0y + x * ey + w * ex


@njit(cache=True, _nrt=False)
def _chord_distance(m, s, n, q, xa, ya, nx, ny):
    """Reference coordinate of node n and its distance from the chord (point (xa, ya),
    normal (nx, ny)) of span s."""
    u, _, w, _, S, _ = _node(m.node_dof, m.node_c, m.node_s, m.node_s0, n, q, q)  # no rates
    x, y = _position(m, s, S, u, w)
    return S, (x - xa) * nx + (y - ya) * ny


@njit(cache=True, _nrt=False)
def _vertex(m, s, nk, q, xa, ya, nx, ny, d_node):
    """Extremum of the parabola in S through the chord distances of nodes nk - 1, nk,
    nk + 1: the sag between nodes to O(h^3), where the largest nodal distance is off by
    O(h^2) unless a node sits at the extremum."""
    S0, d0 = _chord_distance(m, s, nk - 1, q, xa, ya, nx, ny)
    S1, d1 = _chord_distance(m, s, nk, q, xa, ya, nx, ny)
    S2, d2 = _chord_distance(m, s, nk + 1, q, xa, ya, nx, ny)
    b = (d1 - d0) / (S1 - S0)
    a2 = ((d2 - d1) / (S2 - S1) - b) / (S2 - S0)
    if a2 == 0.0:
        return d_node
    x = 0.5 * (S0 + S1) - 0.5 * b / a2
    if x < S0 or x > S2:
        return d_node
    return d0 + b * (x - S0) + a2 * (x - S0) * (x - S1)


@njit(cache=True, _nrt=False)
def record(m, t, q, v, a, row):
    """Fill one output record (layout: PlanarModel.layout); returns 0.

    Bodies (q, v, a of every body DOF), applied torques, 16 channels per span
    (:data:`SPAN_CHANNELS`), cable length and mass, and with full fields per span:
    element tension, elongation, slack flag, reference length; node x, y, w, S.
    """
    nd, nc, ns, ns0 = m.node_dof, m.node_c, m.node_s, m.node_s0
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack = m.par[4] > 0.0
    full = m.par[10] > 0.0
    nb = m.n_body
    for k in range(nb):
        row[3 * k] = q[k]
        row[3 * k + 1] = v[k]
        row[3 * k + 2] = a[k]
    p = 3 * nb
    for k in range(m.torque_dof.shape[0]):
        row[p] = _torque(m, k, t)
        p += 1
    n_spans = m.span_e0.shape[0]
    p_full = p + N_SPAN_CHANNELS * n_spans + 2
    total = 0.0
    for s in range(n_spans):
        e0, n0, N = m.span_e0[s], m.span_n0[s], m.span_N[s]
        P0x, P0y, ex, ey = (
            m.span_geom[s, 0],
            m.span_geom[s, 1],
            m.span_geom[s, 2],
            m.span_geom[s, 3],
        )
        wnet = m.span_wnet[s]
        cn, ct = m.span_drag[s, 0], m.span_drag[s, 1]
        tmax = -np.inf
        tmin = np.inf
        tsum = 0.0
        elong = 0.0
        n_slack = 0
        arc = 0.0
        t_start = 0.0
        t_end = 0.0
        ang0 = 0.0
        ang1 = 0.0
        for k in range(N):
            i, j = m.elem[e0 + k, 0], m.elem[e0 + k, 1]
            if m.elem_plain[e0 + k]:  # span-interior nodes: _node's values, read directly
                i0, i1 = U(nd[i, 0]), U(nd[i, 0] + 1)  # no wraparound (fem.kernels.U)
                j0, j1 = U(nd[j, 0]), U(nd[j, 0] + 1)
                ui, dui, wi, dwi, Si, dSi = q[i0], v[i0], q[i1], v[i1], ns0[U(i)], 0.0
                uj, duj, wj, dwj, Sj, dSj = q[j0], v[j0], q[j1], v[j1], ns0[U(j)], 0.0
            else:
                ui, dui, wi, dwi, Si, dSi = _node(nd, nc, ns, ns0, i, q, v)
                uj, duj, wj, dwj, Sj, dSj = _node(nd, nc, ns, ns0, j, q, v)
            h = Sj - Si
            dh = dSj - dSi
            cx, l, eps, deps = chord(h, dh, uj - ui, duj - dui, wj - wi, dwj - dwi)
            N_t, _ = tension(eps, deps, EA, etaA, T0, slack)
            e1, e2 = cx / l, (wj - wi) / l
            tmax = max(tmax, N_t)
            tmin = min(tmin, N_t)
            tsum += N_t
            elong += l - h
            is_slack = slack and N_t <= 0.0
            if is_slack:
                n_slack += 1
            arc += l
            total += h
            if k == 0 or k == N - 1:
                # force balance of the end node: the element's pull and the loads
                # lumped there (half the element's weight and drag)
                Fx, Fy = 0.0, 0.0
                if cn > 0.0 or ct > 0.0:
                    Fx, Fy, _, _ = _drag_force(
                        cn, ct, l, e1, e2, 0.5 * (dui + duj), 0.5 * (dwi + dwj)
                    )
                lx = -wnet * ey * 0.5 * h + 0.5 * Fx
                ly = -wnet * ex * 0.5 * h + 0.5 * Fy
                if k == 0:
                    t_start = math.copysign(math.hypot(N_t * e1 + lx, N_t * e2 + ly), N_t)
                    ang0 = math.atan2(e2, e1)
                if k == N - 1:
                    t_end = math.copysign(math.hypot(N_t * e1 - lx, N_t * e2 - ly), N_t)
                    ang1 = math.atan2(e2, e1)
            if full:
                row[p_full + k] = N_t
                row[p_full + N + k] = l - h
                row[p_full + 2 * N + k] = 1.0 if is_slack else 0.0
                row[p_full + 3 * N + k] = h
        # nodes: transverse extremes, mid-span, sag relative to the chord
        ua, _, wa, _, Sa, _ = _node(nd, nc, ns, ns0, n0, q, v)
        ub, _, wb, _, Sb, _ = _node(nd, nc, ns, ns0, n0 + N, q, v)
        xa, ya = _position(m, s, Sa, ua, wa)
        xb, yb = _position(m, s, Sb, ub, wb)
        dx, dy = xb - xa, yb - ya
        Lc = math.hypot(dx, dy)
        # chord normal on gravity's side (-y); for a vertical chord the one to -x
        nx, ny = dy / Lc, -dx / Lc
        if ny > 0.0 or (ny == 0.0 and nx > 0.0):
            nx, ny = -nx, -ny
        wmax = 0.0
        sag = 0.0
        k_sag = 0
        S_mid = 0.5 * (Sa + Sb)
        w_mid = 0.0
        S_prev = Sa
        w_prev = wa
        for k in range(N + 1):
            if _interior(m.elem_plain, e0, N, k):
                d = nd[n0 + k, 0]
                u, w, S = q[d], q[d + 1], ns0[n0 + k]
            else:
                u, _, w, _, S, _ = _node(nd, nc, ns, ns0, n0 + k, q, v)
            wmax = max(wmax, abs(w))
            x, y = _position(m, s, S, u, w)
            dist = (x - xa) * nx + (y - ya) * ny
            if abs(dist) > abs(sag):
                sag = dist
                k_sag = k
            if k > 0 and S_prev <= S_mid <= S:
                w_mid = w_prev + (w - w_prev) * (S_mid - S_prev) / (S - S_prev)
            S_prev = S
            w_prev = w
            if full:
                row[p_full + 4 * N + k] = x
                row[p_full + 5 * N + 1 + k] = y
                row[p_full + 6 * N + 2 + k] = w
                row[p_full + 7 * N + 3 + k] = S
        Pu, Pw = _span_momenta(m, s, q, v)
        if 0 < k_sag < N:
            sag = _vertex(m, s, n0 + k_sag, q, xa, ya, nx, ny, sag)
        _ = P0x + P0y
        r = row[p : p + N_SPAN_CHANNELS]
        r[0], r[1], r[2], r[3], r[4] = tmax, tmin, tsum / N, t_start, t_end
        r[5], r[6], r[7], r[8], r[9] = elong, n_slack, Lc, arc, Pu
        r[10], r[11], r[12], r[13], r[14], r[15] = Pw, wmax, w_mid, sag, ang0, ang1
        p += N_SPAN_CHANNELS
        if full:
            p_full += 8 * N + 4
    row[p] = total
    row[p + 1] = mu * total
    drive.record(m.drive, t, row, p_full)  # after the full fields (p + 2 without them)
    record_reactions(m.motion, row)
    return 0
