"""Traction at the drive wheel: Coulomb friction between the wheel and the cable on its wrap
arc, as a lumped capstan element (docs/theory.md, section 3.9; issue 25).

The material on the wheel's arc has a DOF of its own, ``phi`` (m, along the cable in the
direction a positive wheel rotation moves it), which the tangent points follow instead of
``r theta``; the slip is ``g = phi - r theta``.  The contact force ``F`` on the material
(on the wheel: ``-r F``) is an elastic-plastic Coulomb law with a return mapping: a trial
``k_t (g - z)`` from the committed slip ``z``, limited to the force the arc can transmit,

    F_max = 2 tanh(mu theta_w / 2) (T_mean - m v^2),

the capstan condition ``T_tight - m v^2 <= (T_slack - m v^2) exp(mu theta_w)`` written
with the mean of the two tangent-point tensions.  ``z`` is committed after each accepted
step (:func:`commit`), as in plasticity.  Nothing here knows the element law: the caller
hands in the two tensions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)

__all__ = [
    "TractionData",
    "I_PHI",
    "I_THETA",
    "I_ELEM_A",
    "I_ELEM_B",
    "I_POS",
    "P_RADIUS",
    "P_COEF",
    "P_STIFFNESS",
    "P_LINE_MASS",
    "P_FRICTION",
    "P_WRAP",
    "N_RECORD",
    "contact_force",
    "forces",
    "stiffness",
    "power",
    "commit",
    "record",
    "arc_forces",
    "arc_stiffness",
    "arc_power",
    "arc_commit",
    "arc_record",
]

# idx: the DOFs, the two elements at the wheel and the CSC positions of the 2 x 2 block
I_PHI, I_THETA, I_ELEM_A, I_ELEM_B = 0, 1, 2, 3
I_POS = 4  # (phi, phi), (theta, phi), (phi, theta), (theta, theta): idx[4:8]
N_IDX = 8
# par
P_RADIUS, P_COEF, P_STIFFNESS, P_LINE_MASS, P_FRICTION, P_WRAP = range(6)
N_PAR = 6
# state: committed slip z (m), 1.0 if the last accepted step slid, its contact force (N)
S_SLIP, S_SLIDING, S_FORCE = range(3)
N_STATE = 3
# record: slip velocity, contact force, friction power, sliding, slip arc, tension ratio
N_RECORD = 6
# the distributed arc: columns of nodes and node_state
C_DOF, C_LEFT, C_RIGHT, C_POS = 0, 1, 2, 3  # C_POS: (phi, phi), (theta, phi), (phi, theta), (t, t)
C_WIDTH = 7
A_FORCE, A_PHI, A_THETA, A_SLIDING = range(4)
A_WIDTH = 4


class TractionData(NamedTuple):
    """The friction wheel for the kernels (layouts: the I_*, P_*, S_*, C_* and A_*
    constants).  ``on``: 0 no friction DOF (today's no-slip model), 1 the lumped capstan
    element (idx, par, state), 2 the distributed arc (the arrays after ``state``; idx
    holds the wheel's theta DOF, par the radius, line mass, mu and wrap)."""

    on: int
    idx: np.ndarray  # (N_IDX,) int64
    par: np.ndarray  # (N_PAR,) radius m, 2 tanh(mu theta/2), k_t N/m, kg/m, mu, theta rad
    state: np.ndarray  # (N_STATE,) changed by commit() after accepted steps
    # the distributed arc: one contact per arc node (Eulerian, fixed on the wheel)
    nodes: np.ndarray  # (n_c, C_WIDTH) int64: DOF, arc element before, after (-1), 4 positions
    node_len: np.ndarray  # (n_c,) m, the node's share of the arc (spatial length)
    node_kt: np.ndarray  # (n_c,) N/m, its stick stiffness
    node_state: np.ndarray  # (n_c, A_WIDTH) committed force, phi, theta, sliding
    node_force: np.ndarray  # (n_c,) N, scratch: the contact forces of the last evaluation
    node_stick: np.ndarray  # (n_c,) scratch: 1.0 where the last evaluation stuck
    tens: np.ndarray  # (n_arc, 2) scratch: each arc element's tension (N) and strain
    arc_e: np.ndarray  # (2,) int64: the arc elements' range [e0, e1) in the mesh


@njit(cache=True, _nrt=False)
def contact_force(d, q, v, Na, Nb):
    """(F, F_max, sticking): the return-mapped contact force on the arc's material (N)
    at (q, v) from the committed slip, with ``Na``, ``Nb`` the tensions at the two
    tangent points."""
    p = d.par
    r, kt, ml = p[P_RADIUS], p[P_STIFFNESS], p[P_LINE_MASS]
    vm = v[d.idx[I_PHI]]
    # no contact pressure once the tensions fall below the centrifugal term: no friction
    f_max = max(p[P_COEF] * (0.5 * (Na + Nb) - ml * vm * vm), 0.0)
    g = q[d.idx[I_PHI]] - r * q[d.idx[I_THETA]]
    trial = kt * (g - d.state[S_SLIP])
    if abs(trial) <= f_max:
        return trial, f_max, True
    return (f_max if trial > 0.0 else -f_max), f_max, False


@njit(cache=True, _nrt=False)
def forces(d, q, v, Na, Nb, f_int):
    """Add the contact force to ``f_int`` (material +F, wheel -r F); returns whether the
    arc sticks (then :func:`stiffness` belongs in the iteration matrix)."""
    F, _, stick = contact_force(d, q, v, Na, Nb)
    r = d.par[P_RADIUS]
    f_int[d.idx[I_PHI]] += F
    f_int[d.idx[I_THETA]] -= r * F
    return stick


@njit(cache=True, _nrt=False)
def stiffness(d, K):
    """Add the stick stiffness ``k_t [[1, -r], [-r, r^2]]`` on (phi, theta) to K's data.

    Sliding, nothing is added: the dependence of F_max on the tensions would make the
    iteration matrix unsymmetric, and is left to Newton, which converges on the exact
    residual (as for the O(eps) terms of docs/theory.md, 3.2)."""
    r, kt = d.par[P_RADIUS], d.par[P_STIFFNESS]
    K[d.idx[I_POS]] += kt
    K[d.idx[I_POS + 1]] -= r * kt
    K[d.idx[I_POS + 2]] -= r * kt
    K[d.idx[I_POS + 3]] += r * r * kt


@njit(cache=True, _nrt=False)
def _slip_rate(d, v):
    return v[d.idx[I_PHI]] - d.par[P_RADIUS] * v[d.idx[I_THETA]]


@njit(cache=True, _nrt=False)
def power(d, q, v, Na, Nb):
    """The contact force's power into the system, ``-F dg/dt`` (W): the friction's
    dissipation while sliding, plus the rate of the stick spring's bounded energy."""
    if d.on == 0:
        return 0.0
    F, _, _ = contact_force(d, q, v, Na, Nb)
    return -F * _slip_rate(d, v)


@njit(cache=True, _nrt=False)
def commit(d, q, v, Na, Nb):
    """After an accepted step: commit the slip (the return mapping's ``z``)."""
    if d.on == 0:
        return
    F, _, stick = contact_force(d, q, v, Na, Nb)
    d.state[S_SLIDING] = 0.0 if stick else 1.0
    d.state[S_FORCE] = F
    if not stick:
        g = q[d.idx[I_PHI]] - d.par[P_RADIUS] * q[d.idx[I_THETA]]
        d.state[S_SLIP] = g - F / d.par[P_STIFFNESS]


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
    F, _, _ = contact_force(d, q, v, Na, Nb)
    rate = _slip_rate(d, v)
    vm = v[d.idx[I_PHI]]
    ta = Na - p[P_LINE_MASS] * vm * vm
    tb = Nb - p[P_LINE_MASS] * vm * vm
    hi, lo = max(ta, tb), min(ta, tb)
    ratio = hi / lo if lo > 0.0 else np.inf
    sliding = d.state[S_SLIDING]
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
def _arc_contact(d, j, q, v):
    """(F, stick, slip rate) of arc node j: the rate form of the elastic-plastic law on the
    material's spatial speed over the rim, ``dg/dt = (1 + eps) d phi/dt - r theta'``,
    from the committed force; the limit mu (T - m v^2) l_j / r of the node's share l_j."""
    p = d.par
    r, ml, mu = p[P_RADIUS], p[P_LINE_MASS], p[P_FRICTION]
    dof, th = d.nodes[j, C_DOF], d.idx[I_THETA]
    T, eps = _node_tension(d, j)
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
    slip arc (a node sliding inside the stick zone, as the entry node's contact does while it
    takes up the step from the span's tension, is not part of it); tension ratio: of the
    tensions ``Na``, ``Nb`` at the two
    tangent points, the spans' end elements), then the tension of every arc element and
    whether each node slid; returns the next k."""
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
    n_arc = d.tens.shape[0]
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
