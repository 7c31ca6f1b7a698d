"""Numba kernels of the 8-DOF model: its forces, energy audit and records.

``paper_forces`` is the single implementation of the model's forces: the Python
:class:`fem.paper_model.PaperModel` calls it too.  :func:`evaluate`, :func:`audit`,
:func:`after_step` and :func:`record` are the model's side of the time loop's
protocol (docs/theory.md, section 4.1) on a :class:`PaperData`.

Parameter vector ``p`` (see :func:`fem.paper_model.PaperModel.parameters`)::

    0 m1, 1 m2, 2 m3, 3 J1, 4 J2, 5 r1, 6 r2, 7 EA, 8 etaA, 9 mu, 10 T0, 11 L, 12 s0,
    13 k0, 14 k7, 15 c0, 16 c7, 17 c_d, 18 V, 19 t_ramp, 20 t_hold, 21 M_eff,
    22 torque on (1/0), 23 slack (1/0)

The torque on W1 comes from the model's :class:`fem.drive.DriveData` (``PaperData.drive``):
the feed-forward of ``[load]`` by default, or the drive of ``[drive]``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import drive
from fem.drive import DriveData, speed_profile  # speed_profile: kept importable from here

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = [
    "speed_profile",
    "paper_forces",
    "PaperData",
    "evaluate",
    "audit",
    "after_step",
    "record",
    "N_PARAMS",
]

N_PARAMS = 24


@njit(cache=True, _nrt=False)
def paper_forces(t, q, v, p, B, f_int, f_ext, K, C, m, T):
    """Fill f_int, f_ext (8,), K, C (8, 8) and the mass diagonal m (8,) at (t, q, v), with
    the torque T (N m) on W1.

    Returns False if the vehicle left the tank (a span length <= 0), else True.
    """
    lb = p[12] + q[2]
    la = p[11] - p[12] - q[2]
    if lb <= 0.0 or la <= 0.0:
        return False
    lengths = (lb, lb, la, la, p[11], p[11])
    f_int[:] = 0.0
    K[:, :] = 0.0
    C[:, :] = 0.0
    for s in range(6):
        half = 0.5 * lengths[s]
        k = p[7] / half
        c = p[8] / half
        d = 0.0
        dd = 0.0
        for j in range(8):
            d += B[s, j] * q[j]
            dd += B[s, j] * v[j]
        N = p[10] + k * d + c * dd
        if p[23] > 0.0 and N < 0.0:
            continue  # slack: no force, no tangent
        for i in range(8):
            if B[s, i] != 0.0:
                f_int[i] += B[s, i] * N
                for j in range(8):
                    K[i, j] += k * B[s, i] * B[s, j]
                    C[i, j] += c * B[s, i] * B[s, j]
    f_int[0] += p[13] * q[0] + p[15] * v[0]
    f_int[1] += p[14] * q[1] + p[16] * v[1]
    K[0, 0] += p[13]
    K[1, 1] += p[14]
    C[0, 0] += p[15]
    C[1, 1] += p[16]
    f_ext[:] = 0.0
    f_ext[0] = 2.0 * p[10]
    f_ext[1] = 2.0 * p[10]
    f_ext[2] = -p[17] * v[2] * abs(v[2])
    C[2, 2] += 2.0 * p[17] * abs(v[2])
    f_ext[6] = T
    m[0], m[1], m[2] = p[0], p[1], p[2]
    m[3], m[4], m[5] = p[9] * lb, p[9] * la, p[9] * p[11]
    m[6], m[7] = p[3], p[4]
    return True


# ------------------------------------------------------------- the loop's protocol


class PaperData(NamedTuple):
    """The 8-DOF model for the kernels: parameters, segment matrix and scratch arrays."""

    p: np.ndarray  # (N_PARAMS,) the parameter vector (module docstring)
    B: np.ndarray  # (6, 8) segment elongations delta = B q
    K: np.ndarray  # (8, 8) scratch
    C: np.ndarray  # (8, 8) scratch
    m: np.ndarray  # (8,) scratch: the mass diagonal
    full: int  # 1: per-segment fields in the records
    drive: DriveData  # the torque on W1 (fem.drive)


DOMAIN = 2  # evaluate's status when the vehicle left the tank


@njit(cache=True, _nrt=False)
def evaluate(d, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """Forces, M a and the dense 8 x 8 K, C, M (column-major data of the full pattern)."""
    T = drive.torque(d.drive, t)
    if not paper_forces(t, q, v, d.p, d.B, f_int, f_ext, d.K, d.C, d.m, T):
        return DOMAIN
    for i in range(8):
        Ma[i] = d.m[i] * a[i]
    if matrices:
        for j in range(8):
            for i in range(8):
                K[8 * j + i] = d.K[i, j]
                C[8 * j + i] = d.C[i, j]
                M[8 * j + i] = d.m[i] if i == j else 0.0
    return 0


@njit(cache=True, _nrt=True)
def _segments(d, q, v):
    """Segment stiffness k, damping c (span lengths from x3), elongation and its rate."""
    p = d.p
    lb = p[12] + q[2]
    la = p[11] - p[12] - q[2]
    lengths = (lb, lb, la, la, p[11], p[11])
    k, c = np.empty(6), np.empty(6)
    delta, ddelta = np.zeros(6), np.zeros(6)
    for s in range(6):
        k[s] = p[7] / (lengths[s] / 2.0)
        c[s] = p[8] / (lengths[s] / 2.0)
        for j in range(8):
            delta[s] += d.B[s, j] * q[j]
            ddelta[s] += d.B[s, j] * v[j]
    return k, c, delta, ddelta, lb, la


@njit(cache=True, _nrt=True)
def audit(d, t, q, v, energy, power):
    """Energies (kinetic, strain, spring; J) and powers (torque, tensioner_force,
    tensioner_damping, drag, cable_damping, parametric; W).

    ``parametric`` is the power of the variable coefficients: the span masses and
    stiffnesses change with x3 while the equations keep the form M a = f.
    """
    p = d.p
    T0, slack = p[10], p[23] > 0.0
    k, c, delta, ddelta, lb, la = _segments(d, q, v)
    m = np.array([p[0], p[1], p[2], p[9] * lb, p[9] * la, p[9] * p[11], p[3], p[4]])
    kin = 0.0
    for i in range(8):
        kin += v[i] * (m[i] * v[i])
    strain = 0.0
    damp = 0.0
    dk_term = 0.0
    vx3 = v[2]
    span_len = (lb, lb, la, la, 1.0, 1.0)
    dk_sign = (-1.0, -1.0, 1.0, 1.0, 0.0, 0.0)
    for s in range(6):
        N_el = T0 + k[s] * delta[s]
        U = T0 * delta[s] + 0.5 * k[s] * delta[s] ** 2
        if slack and not N_el > 0.0:  # tension-only: no energy below the slack elongation
            U = -0.5 * T0**2 / k[s]
        strain += U
        taut = (N_el + c[s] * ddelta[s] > 0.0) or not slack
        if taut:
            damp -= c[s] * ddelta[s] * ddelta[s]
            dk = dk_sign[s] * k[s] * vx3 / span_len[s]
            dk_term += dk * delta[s] ** 2
    dM_term = p[9] * vx3 * v[3] * v[3] - p[9] * vx3 * v[4] * v[4]
    energy[0] = 0.5 * kin
    energy[1] = strain
    energy[2] = 0.5 * (p[13] * q[0] ** 2 + p[14] * q[1] ** 2)
    power[0] = drive.torque(d.drive, t) * v[6]
    power[1] = 2.0 * T0 * (v[0] + v[1])
    power[2] = -(p[15] * v[0] ** 2 + p[16] * v[1] ** 2)
    power[3] = -p[17] * abs(vx3) ** 3
    power[4] = damp
    power[5] = 0.5 * dM_term + 0.5 * dk_term
    return 0


@njit(cache=True, _nrt=False)
def after_step(d, t, q, v, a, events, n_ev, step, restart):
    """No remeshing in the 8-DOF model; the drive's controller samples (fem.drive)."""
    drive.after_step(d.drive, t, q, v, a, step, restart, 1.0)
    return n_ev


@njit(cache=True, _nrt=True)
def record(d, t, q, v, a, row):
    """One output record in the layout of :meth:`fem.paper_model.PaperModel.record_layout`."""
    p = d.p
    T0, slack = p[10], p[23] > 0.0
    k, c, delta, ddelta, lb, la = _segments(d, q, v)
    torque = drive.torque(d.drive, t)
    row[0], row[1], row[2] = q[2], v[2], a[2]
    row[3], row[4], row[5], row[6] = q[6], v[6], torque, q[0]
    row[7], row[8], row[9] = q[7], v[7], q[1]
    kk = 10
    lengths = (lb, la, p[11])
    for sp in range(3):
        N = np.empty(2)
        n_slack = 0
        for j in range(2):
            s = 2 * sp + j
            Nj = T0 + k[s] * delta[s] + c[s] * ddelta[s]
            taut = Nj > 0.0 or not slack
            N[j] = Nj if taut else 0.0
            if not taut:
                n_slack += 1
        row[kk] = max(N[0], N[1])
        row[kk + 1] = min(N[0], N[1])
        row[kk + 2] = 0.5 * (N[0] + N[1])
        row[kk + 3] = N[0]
        row[kk + 4] = N[1]
        row[kk + 5] = delta[2 * sp] + delta[2 * sp + 1]
        row[kk + 6] = n_slack
        kk += 7
        if d.full:
            for j in range(2):
                s = 2 * sp + j
                row[kk + j] = N[j]
                row[kk + 2 + j] = delta[s]
                row[kk + 4 + j] = 0.0 if (N[j] > 0.0 or not slack) else 1.0
            kk += 6
        row[kk] = lengths[sp]
        kk += 1
    drive.record(d.drive, t, row, kk)
    return 0
