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
from fem import stick
from fem.stick import commit_set, decide, hold, hold_matrices

__all__ = ["BearingData", "settle", "power", "commit", "record", "B_TAU", "B_HOLD"]

# par columns: the Coulomb torque tau_b (N m), the hold constraint's scale c (N m s/rad)
B_TAU, B_HOLD = 0, 1
N_PAR = 2
# state columns: the shared stick's (fem.stick: committed set, 0 held, +-1 turning that
# way, and torque of the last accepted step; the working set and torque of the last
# evaluation; the time of the step being solved and how often its set changed there)
S_SET_C, S_SET, N_STATE = stick.S_SET_C, stick.S_SET, stick.N_STATE
S_TAU_C, S_TAU = stick.S_FORCE_C, stick.S_FORCE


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
        tau_b = b.par[j, B_TAU]
        reaction = f_ext[d] - f_int[d] - Ma[d]  # the bearing torque that would hold theta
        if decide(st, t, reaction, tau_b, v[d]) and not matrices:
            out = 1
        s = st[S_SET]
        if s != 0.0:
            tau = s * tau_b
            f_int[d] += tau
        else:
            tau = reaction
            c = b.par[j, B_HOLD]
            hold(d, c, v, a, f_int, f_ext, Ma)
            if matrices:
                hold_matrices(b.diag[j], b.zero[j], c, K, C, M)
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
        commit_set(b.state[j], b.dof[j], v, a, restart)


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
