"""Traction at the drive wheel: Coulomb friction between the wheel and the cable on its wrap
arc, as a lumped capstan element (docs/theory.md, section 3.9; issue 25).

The arc's material has the **slip** ``g`` (m, material ahead of the rim) as its DOF: the two
tangent points follow ``phi = r theta + g`` (their maps name the carriage, the wheel's angle
and g).  The contact force ``F`` on the material acts on g alone (generalised force ``+F``
on g: the virtual work ``F dg``).  Its limit is the capstan law written with the mean of
the two tangent-point tensions,

    F_max = 2 tanh(mu theta_w / 2) (T_mean - m v^2),

and the law is exact Coulomb with an active set decided inside Newton (:func:`settle`):

* stick: g is held (``dg/dt = 0``), eliminated as a prescribed speed is
  (:func:`fem.history.constrain`): its residual row becomes ``eps a + c dg/dt`` and its
  rows and columns of K, C, M the constraint's diagonal; the force the rest of the model
  needs there, the reaction ``F = f_ext - f_int - M a`` of g's own row, is the contact
  force, checked against ``F_max``;
* slide in the direction ``s = +-1``: g is free and ``F = s F_max``.

Stick -> slide when ``|F| > F_max`` (s = sign F); slide -> stick when the slip rate at the
step's end has turned against s.  The working set lives in ``state`` between evaluations;
:func:`commit` makes it the step's after each accepted step.  Nothing here knows the
element law: the caller hands in the two tensions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import stick
from fem.stick import commit_set, decide, hold, hold_matrices

__all__ = [
    "TractionData",
    "I_SLIP",
    "I_THETA",
    "I_ELEM_A",
    "I_ELEM_B",
    "I_DIAG",
    "P_RADIUS",
    "P_COEF",
    "P_STIFFNESS",
    "P_LINE_MASS",
    "P_FRICTION",
    "P_WRAP",
    "P_HOLD",
    "N_RECORD",
    "settle",
    "power",
    "commit",
    "record",
    "arc_forces",
    "arc_stiffness",
    "arc_power",
    "arc_commit",
    "arc_record",
]

# idx: the slip DOF, the wheel's angle, the two elements at the wheel, the CSC position of
# (g, g); the lumped element's other positions in g's row and column are ``zero``
I_SLIP, I_THETA, I_ELEM_A, I_ELEM_B, I_DIAG = 0, 1, 2, 3, 4
N_IDX = 5
# par (P_STIFFNESS: the distributed arc's; P_HOLD: the lumped stick's constraint scale c)
P_RADIUS, P_COEF, P_STIFFNESS, P_LINE_MASS, P_FRICTION, P_WRAP, P_HOLD = range(7)
N_PAR = 7
# state: the shared stick's layout (fem.stick: committed set, 0 stick, +-1 sliding that
# way, and force of the last accepted step; the working set and force of the last
# evaluation; the time of the step being solved and how often its set changed there)
N_STATE = stick.N_STATE
S_SET_C, S_SET, S_FORCE = stick.S_SET_C, stick.S_SET, stick.S_FORCE
# record: slip velocity, contact force, friction power, sliding, slip arc, tension ratio
N_RECORD = 6
# the distributed arc: columns of nodes and node_state
C_DOF, C_LEFT, C_RIGHT, C_POS = 0, 1, 2, 3  # C_POS: (phi, phi), (theta, phi), (phi, theta), (t, t)
# C_UP, C_UP + 1: the rows of ``tens`` of the element upstream of the node for a flow toward
# the exit (the element before it; at the entry the entering span's end element) and toward
# the entry (the element after it; at the exit the leaving span's)
C_UP = 7
C_WIDTH = 9
A_FORCE, A_PHI, A_THETA, A_SLIDING = range(4)
A_WIDTH = 4


class TractionData(NamedTuple):
    """The friction wheel for the kernels (layouts: the I_*, P_*, S_*, C_* and A_*
    constants).  ``on``: 0 no friction DOF (today's no-slip model), 1 the lumped capstan
    element (idx, par, state, zero), 2 the distributed arc (the arrays after ``zero``; idx
    holds the wheel's theta DOF, par the radius, line mass, mu and wrap)."""

    on: int
    idx: np.ndarray  # (N_IDX,) int64
    par: np.ndarray  # (N_PAR,) radius m, 2 tanh(mu theta/2), k_t N/m, kg/m, mu, theta rad, c
    state: np.ndarray  # (N_STATE,) the working set (settle) and the committed one (commit)
    zero: np.ndarray  # (z,) int64: CSC positions off the diagonal in g's row and column
    # the distributed arc: one contact per arc node (Eulerian, fixed on the wheel)
    nodes: np.ndarray  # (n_c, C_WIDTH) int64: DOF, arc element before, after (-1), 4
    # positions, the rows of tens upstream for either direction of the flow
    node_len: np.ndarray  # (n_c,) m, the node's share of the arc (spatial length)
    node_kt: np.ndarray  # (n_c,) N/m, its stick stiffness
    node_state: np.ndarray  # (n_c, A_WIDTH) committed force, phi, theta, sliding
    node_force: np.ndarray  # (n_c,) N, scratch: the contact forces of the last evaluation
    node_stick: np.ndarray  # (n_c,) scratch: 1.0 where the last evaluation stuck
    tens: np.ndarray  # (n_arc + 2, 2) scratch: each arc element's tension (N) and strain,
    # then the entering and the leaving span's end elements'
    arc_e: np.ndarray  # (2,) int64: the arc elements' range [e0, e1) in the mesh


@njit(cache=True, _nrt=False)
def _material_speed(d, v):
    """The arc's material speed over the wheel, ``r theta' + g'`` (m/s)."""
    return d.par[P_RADIUS] * v[d.idx[I_THETA]] + v[d.idx[I_SLIP]]


@njit(cache=True, _nrt=False)
def f_max(d, v, Na, Nb):
    """The force the arc transmits at most (N), from the tangent points' tensions ``Na``,
    ``Nb``; none once they fall below the centrifugal term (no contact pressure)."""
    p = d.par
    vm = _material_speed(d, v)
    return max(p[P_COEF] * (0.5 * (Na + Nb) - p[P_LINE_MASS] * vm * vm), 0.0)


@njit(cache=True, _nrt=False)
def settle(d, t, v, a, Na, Nb, f_int, f_ext, Ma, K, C, M, matrices):
    """The contact at one evaluation: decide the active set at this iterate, then add the
    slide's force to g's row or eliminate g (module docstring).  Call it last but for the
    prescribed speeds, when every other force is in ``f_int``, ``f_ext`` and ``Ma``.

    Returns 1 if the set changed in an evaluation without matrices (a modified Newton
    step whose factorisation is of the other set: the step is then retried with full
    Newton from its start, the new set kept), else 0."""
    st = d.state
    g = d.idx[I_SLIP]
    fm = f_max(d, v, Na, Nb)
    reaction = f_ext[g] - f_int[g] - Ma[g]  # the contact force that would hold g
    changed = decide(st, t, reaction, fm, v[g])
    s = st[S_SET]
    if s != 0.0:
        F = s * fm
        f_int[g] += F
    else:
        F = reaction
        c = d.par[P_HOLD]
        hold(g, c, v, a, f_int, f_ext, Ma)
        if matrices:
            hold_matrices(d.idx[I_DIAG], d.zero, c, K, C, M)
    st[S_FORCE] = F
    return 1 if changed and not matrices else 0


@njit(cache=True, _nrt=False)
def _contact(d, v, Na, Nb):
    """The contact force (N) at (v, tensions) in the working set: sliding, its limit;
    sticking, the last evaluation's reaction."""
    s = d.state[S_SET]
    if s != 0.0:
        return s * f_max(d, v, Na, Nb)
    return d.state[S_FORCE]


@njit(cache=True, _nrt=False)
def power(d, q, v, Na, Nb):
    """The contact force's power into the system, ``-F dg/dt`` (W): the friction's
    dissipation while sliding, zero while g is held (but for the round-off of the held
    rate)."""
    if d.on == 0:
        return 0.0
    return -_contact(d, v, Na, Nb) * v[d.idx[I_SLIP]]


@njit(cache=True, _nrt=False)
def commit(d, v, a, restart):
    """After an accepted step: its working set and force become the committed ones.  When
    the arc has just stuck, the held slip's rate and acceleration are set to zero (the
    transition step leaves them at ``alpha r_n / c`` and its Newmark value) and the loop
    is asked to restart the step history, so that g then stays put to the bit."""
    if d.on == 0:
        return
    commit_set(d.state, d.idx[I_SLIP], v, a, restart)


@njit(cache=True, _nrt=False)
def record(d, q, v, Na, Nb, row, k):
    """Write the traction channels at ``row[k:]`` (none when off); returns the next k.

    slip velocity (m/s), contact force (N), friction power ``F dg/dt`` (W, dissipated),
    sliding (0/1, of the last accepted step), slip arc (rad: the whole wrap while sliding,
    else Euler-Eytelwein's creep arc ``ln(T1'/T2')/mu`` of the tension ratio), and the
    tension ratio ``T1'/T2'`` (tight over slack, ``T' = T - m v^2``), to compare with
    ``exp(mu theta)``."""
    if d.on == 0:
        return k
    p = d.par
    F = _contact(d, v, Na, Nb)
    rate = v[d.idx[I_SLIP]]
    vm = _material_speed(d, v)
    ta = Na - p[P_LINE_MASS] * vm * vm
    tb = Nb - p[P_LINE_MASS] * vm * vm
    hi, lo = max(ta, tb), min(ta, tb)
    ratio = hi / lo if lo > 0.0 else np.inf
    sliding = abs(d.state[S_SET_C])
    if sliding > 0.0:
        arc = p[P_WRAP]
    elif p[P_FRICTION] > 0.0 and lo > 0.0:
        arc = min(np.log(ratio) / p[P_FRICTION], p[P_WRAP])
    else:
        arc = p[P_WRAP]
    row[k] = rate
    row[k + 1] = F
    row[k + 2] = F * rate
    row[k + 3] = sliding
    row[k + 4] = arc
    row[k + 5] = ratio
    return k + N_RECORD


# ------------------------------------------------------------------ the distributed arc


@njit(cache=True, _nrt=False)
def _node_tension(d, j):
    """Tension (N) and strain at arc node j: the mean of its arc elements'."""
    e0 = d.arc_e[0]
    left, right = d.nodes[j, C_LEFT], d.nodes[j, C_RIGHT]
    n = 0.0
    tsum = 0.0
    esum = 0.0
    if left >= 0:
        tsum += d.tens[left - e0, 0]
        esum += d.tens[left - e0, 1]
        n += 1.0
    if right >= 0:
        tsum += d.tens[right - e0, 0]
        esum += d.tens[right - e0, 1]
        n += 1.0
    return tsum / n, esum / n


@njit(cache=True, _nrt=False)
def _node_upstream(d, j, v):
    """The strain of the material arriving at arc node j: that of the element upstream of
    it for the sign of its flow ``d phi_j/dt`` (the entering span's end element at the
    entry node while the flow is toward the exit)."""
    up = d.nodes[j, C_UP] if v[d.nodes[j, C_DOF]] >= 0.0 else d.nodes[j, C_UP + 1]
    return d.tens[up, 1]


@njit(cache=True, _nrt=False)
def _arc_contact(d, j, q, v):
    """(F, stick, slip rate) of arc node j: the rate form of the elastic-plastic law on the
    spatial speed over the rim of the material arriving at the node, ``dg/dt = (1 + eps_u)
    d phi/dt - r theta'`` with eps_u the upstream element's strain, from the committed
    force; the limit mu (T - m v^2) l_j / r of the node's share l_j, T the mean tension of
    its arc elements."""
    p = d.par
    r, ml, mu = p[P_RADIUS], p[P_LINE_MASS], p[P_FRICTION]
    dof, th = d.nodes[j, C_DOF], d.idx[I_THETA]
    T, _ = _node_tension(d, j)
    eps = _node_upstream(d, j, v)
    vm = (1.0 + eps) * v[dof]
    f_max = max(mu * (T - ml * vm * vm) * d.node_len[j] / r, 0.0)
    st = d.node_state
    dg = (1.0 + eps) * (q[dof] - st[j, A_PHI]) - r * (q[th] - st[j, A_THETA])
    trial = st[j, A_FORCE] + d.node_kt[j] * dg
    rate = vm - r * v[th]
    if abs(trial) <= f_max:
        return trial, True, rate, eps
    return (f_max if trial > 0.0 else -f_max), False, rate, eps


@njit(cache=True, _nrt=False)
def arc_forces(d, q, v, f_int):
    """Add every arc node's contact force to ``f_int`` (its material ``(1 + eps) F``, the
    wheel ``-r F``: the virtual work of F on dg); keep the forces and the stick flags for
    :func:`arc_stiffness` and the records.  ``tens`` must hold the arc's tensions."""
    r = d.par[P_RADIUS]
    th = d.idx[I_THETA]
    for j in range(d.nodes.shape[0]):
        F, stick, _, eps = _arc_contact(d, j, q, v)
        d.node_force[j] = F
        d.node_stick[j] = 1.0 if stick else 0.0
        f_int[d.nodes[j, C_DOF]] += (1.0 + eps) * F
        f_int[th] -= r * F


@njit(cache=True, _nrt=False)
def arc_stiffness(d, K):
    """The stick stiffness of the nodes that stuck at the last :func:`arc_forces`: the
    symmetric ``k_t [[1, -r], [-r, r^2]]`` (the (1 + eps) factor's O(eps) is left to Newton,
    as in docs/theory.md 3.2)."""
    r = d.par[P_RADIUS]
    for j in range(d.nodes.shape[0]):
        if d.node_stick[j] > 0.0:
            kt = d.node_kt[j]
            K[d.nodes[j, C_POS]] += kt
            K[d.nodes[j, C_POS + 1]] -= r * kt
            K[d.nodes[j, C_POS + 2]] -= r * kt
            K[d.nodes[j, C_POS + 3]] += r * r * kt


@njit(cache=True, _nrt=False)
def arc_power(d, q, v):
    """The contacts' power into the system, ``-sum F_j dg_j/dt`` (W)."""
    P = 0.0
    for j in range(d.nodes.shape[0]):
        F, _, rate, _ = _arc_contact(d, j, q, v)
        P -= F * rate
    return P


@njit(cache=True, _nrt=False)
def arc_commit(d, q, v):
    """After an accepted step: every node's force, phi and theta become the committed ones."""
    th = d.idx[I_THETA]
    for j in range(d.nodes.shape[0]):
        F, stick, _, _ = _arc_contact(d, j, q, v)
        st = d.node_state
        st[j, A_FORCE] = F
        st[j, A_PHI] = q[d.nodes[j, C_DOF]]
        st[j, A_THETA] = q[th]
        st[j, A_SLIDING] = 0.0 if stick else 1.0


@njit(cache=True, _nrt=False)
def arc_record(d, q, v, Na, Nb, row, k):
    """The channels of :func:`record` for the arc (slip velocity: the largest in size over
    the nodes; contact force and friction power: their sums; sliding: the sliding share of
    the arc; slip arc: the angle of the sliding zone that ends at the exit, Euler-Eytelwein's
    slip arc (a node sliding inside the stick zone is not part of it); tension ratio: of the
    tensions ``Na``, ``Nb`` at the two tangent points, the spans' end elements), then the
    tension of every arc element and whether each node slid; returns the next k."""
    p = d.par
    n = d.nodes.shape[0]
    rate_x = 0.0
    F_sum = 0.0
    P_sum = 0.0
    l_slide = 0.0
    l_all = 0.0
    for j in range(n):
        F, _, rate, _ = _arc_contact(d, j, q, v)
        if abs(rate) > abs(rate_x):
            rate_x = rate
        F_sum += F
        P_sum += F * rate
        l_all += d.node_len[j]
        if d.node_state[j, A_SLIDING] > 0.0:
            l_slide += d.node_len[j]
    n_arc = d.tens.shape[0] - 2  # the arc's elements (then the spans' two end elements)
    vm = v[d.nodes[0, C_DOF]]
    ta = Na - p[P_LINE_MASS] * vm * vm
    tb = Nb - p[P_LINE_MASS] * vm * vm
    hi, lo = max(ta, tb), min(ta, tb)
    row[k] = rate_x
    row[k + 1] = F_sum
    row[k + 2] = P_sum
    l_exit = 0.0
    for j in range(n - 1, -1, -1):
        if d.node_state[j, A_SLIDING] == 0.0:
            break
        l_exit += d.node_len[j]
    row[k + 3] = l_slide / l_all
    row[k + 4] = p[P_WRAP] * l_exit / l_all
    row[k + 5] = hi / lo if lo > 0.0 else np.inf
    k += N_RECORD
    for e in range(n_arc):
        row[k + e] = d.tens[e, 0]
    k += n_arc
    for j in range(n):
        row[k + j] = d.node_state[j, A_SLIDING]
    return k + n
