"""Bearing friction on the wheels: a Coulomb torque on a wheel's rotation relative to its
carriage (docs/theory.md, section 3.10; issue 25).

The resisting torque ``tau`` (N m) enters the wheel's row as ``f_int += tau`` (so the
bearing acts on the wheel with ``-tau``); the law is exact Coulomb with an active set
decided inside Newton, as the lumped capstan element's (:mod:`fem.traction`):

* stick: the wheel's angle is held (``dtheta/dt = 0``), eliminated as a prescribed speed is
  (:func:`fem.history.constrain`); the torque the rest of the model needs there, the
  reaction ``tau = f_ext - f_int - M a`` of the wheel's own row, is the bearing's, checked
  against ``tau_b``;
* turn in the direction ``s = +-1``: the angle is free and ``tau = s tau_b``.

Stick -> turn when ``|tau| > tau_b`` (s = sign tau); turn -> stick when the rate at the
step's end has turned against s.  Every wheel with ``tau_b > 0`` is one row of the arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)

__all__ = ["BearingData", "settle", "power", "commit", "record", "B_TAU", "B_HOLD"]

# par columns: the Coulomb torque tau_b (N m), the hold constraint's scale c (N m s/rad)
B_TAU, B_HOLD = 0, 1
N_PAR = 2
# state columns: committed set (0 held, +-1 turning that way) and torque (N m) of the last
# accepted step; the working set and torque of the last evaluation; the time of the step
# being solved and how often its set changed there
S_SET_C, S_TAU_C, S_SET, S_TAU, S_TIME, S_FLIPS = range(6)
N_STATE = 6
# the held angle's mass diagonal as a time times c (fem.traction.HOLD_EPS, for the same
# reason: M regular at the start, a pivot the bordered solver does not call zero)
HOLD_EPS = 1e-8
# the active set may change this often while one step is solved (fem.traction.MAX_FLIPS)
MAX_FLIPS = 8


class BearingData(NamedTuple):
    """The wheels with bearing friction (none: zero rows)."""

    dof: np.ndarray  # (n,) int64: each wheel's rotation DOF
    diag: np.ndarray  # (n,) int64: CSC position of (theta, theta)
    zero: np.ndarray  # (n, z) int64: CSC positions off theta's diagonal in its row, column (-1 pad)
    par: np.ndarray  # (n, N_PAR): tau_b N m, c N m s/rad
    state: np.ndarray  # (n, N_STATE)
    slot: int  # the audit's power column of the bearings' work (-1: none)


@njit(cache=True, _nrt=False)
def settle(b, t, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """The bearings at one evaluation: decide each active set at this iterate, then add the
    turning torque to the wheel's row or eliminate the wheel's angle (module docstring).
    Call it when every other torque on the wheels is in ``f_int``, ``f_ext`` and ``Ma``.

    Returns 1 if a set changed in an evaluation without matrices (the step is then retried
    with full Newton, the new set kept: fem.traction.settle), else 0."""
    out = 0
    for j in range(b.dof.shape[0]):
        st = b.state[j]
        d = b.dof[j]
        if t != st[S_TIME]:
            st[S_TIME] = t
            st[S_FLIPS] = 0.0
        tau_b = b.par[j, B_TAU]
        s = st[S_SET]
        reaction = f_ext[d] - f_int[d] - Ma[d]  # the bearing torque that would hold theta
        new = s
        if s == 0.0:
            if abs(reaction) > tau_b:
                new = 1.0 if reaction > 0.0 else -1.0
        elif s * v[d] < 0.0:  # the wheel stopped within the step
            new = 0.0
        changed = new != s and st[S_FLIPS] < MAX_FLIPS
        if changed:
            s = new
            st[S_FLIPS] += 1.0
            if not matrices:
                out = 1
        st[S_SET] = s
        if s != 0.0:
            tau = s * tau_b
            f_int[d] += tau
        else:
            tau = reaction
            c = b.par[j, B_HOLD]
            Ma[d] = HOLD_EPS * c * a[d]
            f_int[d] = c * v[d]
            f_ext[d] = 0.0
            if matrices:
                p = b.diag[j]
                K[p] = 0.0
                C[p] = c
                M[p] = HOLD_EPS * c
                for i in range(b.zero.shape[1]):
                    z = b.zero[j, i]
                    if z >= 0:
                        K[z] = 0.0
                        C[z] = 0.0
                        M[z] = 0.0
        st[S_TAU] = tau
    return out


@njit(cache=True, _nrt=False)
def power(b, v):
    """The bearings' power into the system, ``-sum tau dtheta/dt`` (W): ``-tau_b |omega|``
    while a wheel turns, zero while it is held (but for the round-off of the held rate)."""
    P = 0.0
    for j in range(b.dof.shape[0]):
        st = b.state[j]
        d = b.dof[j]
        tau = st[S_SET] * b.par[j, B_TAU] if st[S_SET] != 0.0 else st[S_TAU]
        P -= tau * v[d]
    return P


@njit(cache=True, _nrt=False)
def commit(b, v, a, restart):
    """After an accepted step: the working sets become the committed ones; a wheel that
    has just stopped gets its rate and acceleration set to zero and the loop restarts the
    step history (fem.traction.commit, for the same reason)."""
    for j in range(b.dof.shape[0]):
        st = b.state[j]
        d = b.dof[j]
        if st[S_SET] == 0.0 and (st[S_SET_C] != 0.0 or a[d] != 0.0 or v[d] != 0.0):
            v[d] = 0.0
            a[d] = 0.0
            restart[0] = 1
        st[S_SET_C] = st[S_SET]
        st[S_TAU_C] = st[S_TAU]


@njit(cache=True, _nrt=False)
def record(b, row, k):
    """Each wheel's bearing torque (N m, the resisting torque ``tau``: it acts on the wheel
    as ``-tau``) and whether it turned (0/1) in the last accepted step; returns the next k."""
    for j in range(b.dof.shape[0]):
        st = b.state[j]
        row[k] = st[S_TAU_C]
        row[k + 1] = abs(st[S_SET_C])
        k += 2
    return k
