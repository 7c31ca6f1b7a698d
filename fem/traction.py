"""Traction at the drive wheel: Coulomb friction between the wheel and the cable on its wrap
arc, as a lumped capstan element (docs/theory.md, section 3.7; issue 25).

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


class TractionData(NamedTuple):
    """The friction wheel for the kernels (layouts: the I_*, P_* and S_* constants)."""

    on: int  # 0: no friction DOF (today's no-slip model)
    idx: np.ndarray  # (N_IDX,) int64
    par: np.ndarray  # (N_PAR,) radius m, 2 tanh(mu theta/2), k_t N/m, kg/m, mu, theta rad
    state: np.ndarray  # (N_STATE,) changed by commit() after accepted steps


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
