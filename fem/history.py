"""Numba kernels of time-history inputs: tabulated forces and torques, prescribed speeds.

A table is a strictly increasing column of times and one column of values per input,
interpolated linearly in time inside the compiled loop (before the first time the first
value, after the last the last: a run's table covers it, :mod:`fem.inputs` checks that).
The models' data carry two such tables (empty ones for a run without them, so that the
compiled loop is the same for every run and such runs keep their bits):

* :class:`Loads`: forces (N) and torques (N m) added to the body DOFs' ``f_ext``
  (:func:`add_forces`), their power in the audit's applied-force power (:func:`power`);
* :class:`Motions`: body DOFs whose velocity follows a law (m/s, rad/s), eliminated from
  the Newton system (:func:`constrain`, docs/theory.md section 4.4): the DOF's row of the
  residual is replaced by ``c (v - v_p(t))`` and its rows and columns of K, C, M by the
  constraint's own diagonal, so the law holds to round-off after one correction; the
  force the rest of the model needs there, the reaction, is kept and recorded, and its
  power enters the audit (:func:`motion_power`).

The Python side (reading files, checking them, building these tuples) is
:mod:`fem.inputs`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)

# compiled without Numba's runtime (_nrt=False): nothing here allocates

__all__ = ["Loads", "Motions", "at", "add_forces", "power", "constrain", "motion_power"]


class Loads(NamedTuple):
    """Tabulated forces and torques on body DOFs."""

    times: np.ndarray  # (n,) s, strictly increasing
    values: np.ndarray  # (n, k) N or N m, column j on DOF dofs[j]
    dofs: np.ndarray  # (k,) int64


class Motions(NamedTuple):
    """Body DOFs whose velocity follows a tabulated law, and what eliminating them needs."""

    times: np.ndarray  # (n,) s, strictly increasing
    values: np.ndarray  # (n, k) m/s or rad/s, the law of DOF dofs[j]
    dofs: np.ndarray  # (k,) int64
    c: np.ndarray  # (k,) N s/m (N m s/rad): the constraint's scale, its C diagonal
    eps: np.ndarray  # (k,) kg (kg m^2): its M diagonal, c * 1e-14 s (only start() needs it)
    diag: np.ndarray  # (k,) CSC position of (d, d)
    zero: np.ndarray  # (z,) CSC positions off the diagonal in the rows and columns of dofs
    reaction: np.ndarray  # (k,) N (N m): written by constrain at each evaluation
    row0: np.ndarray  # (1,) int64: the record column of the first reaction


@njit(cache=True, _nrt=False)
def at(times, values, j, t):
    """(value, slope) of column ``j`` at ``t``: linear between the knots, the end values
    held outside them (slope 0); at a knot the slope of the interval that starts there."""
    n = times.shape[0]
    if n == 1 or t <= times[0]:
        return values[0, j], 0.0
    if t >= times[n - 1]:
        return values[n - 1, j], 0.0
    lo, hi = 0, n - 1
    while hi - lo > 1:  # bisection: no state between calls (any t, steps halved or not)
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid
        else:
            hi = mid
    slope = (values[hi, j] - values[lo, j]) / (times[hi] - times[lo])
    return values[lo, j] + slope * (t - times[lo]), slope


@njit(cache=True, _nrt=False)
def add_forces(h, t, f_ext):
    """Add the tabulated loads at ``t`` to ``f_ext``."""
    for j in range(h.dofs.shape[0]):
        f, _ = at(h.times, h.values, j, t)
        f_ext[h.dofs[j]] += f


@njit(cache=True, _nrt=False)
def power(h, t, v):
    """Power of the tabulated loads at (t, v), W."""
    p = 0.0
    for j in range(h.dofs.shape[0]):
        f, _ = at(h.times, h.values, j, t)
        p += f * v[h.dofs[j]]
    return p


@njit(cache=True, _nrt=False)
def constrain(p, t, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """Eliminate the prescribed DOFs from an evaluation (module docstring).

    The reaction ``Ma + f_int - f_ext`` of each DOF (the force an actuator must add for
    the law to hold) is kept in ``p.reaction``; then the DOF's residual becomes
    ``eps a + c (v - v_p) - eps a_p``: zero when the law holds, linear in the unknown,
    and with ``eps`` 1e-14 s of ``c`` it changes the law by 1e-14 s times an
    acceleration.  ``eps`` makes the mass matrix regular at the start, where it gives
    the law's own acceleration.  The columns of the other DOFs' equations are dropped
    from the tangent only (their residuals keep the DOF's motion), which Newton's
    later iterations absorb.
    """
    for j in range(p.dofs.shape[0]):
        d = p.dofs[j]
        vp, ap = at(p.times, p.values, j, t)
        p.reaction[j] = Ma[d] + f_int[d] - f_ext[d]
        Ma[d] = p.eps[j] * a[d]
        f_int[d] = p.c[j] * (v[d] - vp)
        f_ext[d] = p.eps[j] * ap
        if matrices:
            K[p.diag[j]] = 0.0
            C[p.diag[j]] = p.c[j]
            M[p.diag[j]] = p.eps[j]
    if matrices:
        for i in range(p.zero.shape[0]):
            K[p.zero[i]] = 0.0
            C[p.zero[i]] = 0.0
            M[p.zero[i]] = 0.0


@njit(cache=True, _nrt=False)
def motion_power(p, v):
    """Power of the reactions at the last evaluation, W (the work that holds the laws)."""
    s = 0.0
    for j in range(p.dofs.shape[0]):
        s += p.reaction[j] * v[p.dofs[j]]
    return s


@njit(cache=True, _nrt=False)
def record(p, row):
    """Write the reactions into their record columns."""
    for j in range(p.dofs.shape[0]):
        row[p.row0[0] + j] = p.reaction[j]
