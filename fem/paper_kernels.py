"""Numba kernels of the 8-DOF model: its forces, and a compiled HHT-alpha run loop.

``paper_forces`` is the single implementation of the model's forces: the Python
:class:`fem.paper_model.PaperModel` calls it too.  ``paper_hht_run`` is the same
HHT-alpha step as :class:`solvers.hht.HHT` (docs/theory.md, section 4), compiled
for this 8-DOF system with its diagonal mass matrix: the whole run without the
interpreter, for sweeps and for the benchmark.  ``tests/test_compiled.py`` checks
it against the Python integrator.

Parameter vector ``p`` (see :func:`fem.paper_model.PaperModel.parameters`)::

    0 m1, 1 m2, 2 m3, 3 J1, 4 J2, 5 r1, 6 r2, 7 EA, 8 etaA, 9 mu, 10 T0, 11 L, 12 s0,
    13 k0, 14 k7, 15 c0, 16 c7, 17 c_d, 18 V, 19 t_ramp, 20 t_hold, 21 M_eff,
    22 torque on (1/0), 23 slack (1/0)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from solvers.hht_kernels import newmark_parameters, weighted_residual

__all__ = ["speed_profile", "paper_forces", "paper_hht_run", "N_PARAMS"]

N_PARAMS = 24


@njit(cache=True)
def speed_profile(t, V, tr, th):
    """Cosine-ramp reference (displacement m, speed m/s, acceleration m/s^2) at t."""
    w = math.pi / tr
    t2 = tr + th
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t <= tr:
        return (
            0.5 * V * (t - math.sin(w * t) / w),
            0.5 * V * (1.0 - math.cos(w * t)),
            0.5 * V * w * math.sin(w * t),
        )
    x1 = 0.5 * V * tr
    if t <= t2:
        return x1 + V * (t - tr), V, 0.0
    x2 = x1 + V * th
    if t <= t2 + tr:
        s = t - t2
        return (
            x2 + 0.5 * V * (s + math.sin(w * s) / w),
            0.5 * V * (1.0 + math.cos(w * s)),
            -0.5 * V * w * math.sin(w * s),
        )
    return x2 + 0.5 * V * tr, 0.0, 0.0


@njit(cache=True)
def paper_forces(t, q, v, p, B, f_int, f_ext, K, C, m):
    """Fill f_int, f_ext (8,), K, C (8, 8) and the mass diagonal m (8,) at (t, q, v).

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
    if p[22] > 0.0:
        _, vr, ar = speed_profile(t, p[18], p[19], p[20])
        f_ext[6] = p[5] * (p[21] * ar + p[17] * vr * abs(vr))
    m[0], m[1], m[2] = p[0], p[1], p[2]
    m[3], m[4], m[5] = p[9] * lb, p[9] * la, p[9] * p[11]
    m[6], m[7] = p[3], p[4]
    return True


@njit(cache=True)
def paper_hht_run(p, B, q0, v0, dt, n_steps, alpha, tol, max_it, every):
    """Run HHT-alpha for ``n_steps`` from rest state (q0, v0) at t = 0.

    Returns (t, q, v, a, iterations, status, fail_step): the outputs every ``every``
    steps and at the last; status 0 ok, 1 Newton failed, 2 vehicle left the tank.
    """
    n = 8
    beta, gamma = newmark_parameters(alpha)
    n_out = n_steps // every + 1 + (1 if n_steps % every else 0)
    T = np.zeros(n_out)
    Q = np.zeros((n_out, n))
    Vv = np.zeros((n_out, n))
    A = np.zeros((n_out, n))
    f_int = np.zeros(n)
    f_ext = np.zeros(n)
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    m = np.zeros(n)
    q = q0.copy()
    v = v0.copy()
    if not paper_forces(0.0, q, v, p, B, f_int, f_ext, K, C, m):
        return T, Q, Vv, A, 0, 2, 0
    r = f_int - f_ext
    a = -r / m
    T[0] = 0.0
    Q[0] = q
    Vv[0] = v
    A[0] = a
    k_out = 1
    iterations = 0
    cc = (1.0 + alpha) * gamma * dt
    ck = (1.0 + alpha) * beta * dt * dt
    for step in range(1, n_steps + 1):
        t1 = step * dt
        q_pred = q + dt * v + dt * dt * (0.5 - beta) * a
        v_pred = v + dt * (1.0 - gamma) * a
        a1 = a.copy()
        converged = False
        for it in range(1, max_it + 1):
            q1 = q_pred + beta * dt * dt * a1
            v1 = v_pred + gamma * dt * a1
            if not paper_forces(t1, q1, v1, p, B, f_int, f_ext, K, C, m):
                return T, Q, Vv, A, iterations, 2, step
            R, r1, res = weighted_residual(m * a1, f_int, f_ext, r, alpha)
            if res <= tol and it > 1:
                converged = True
                iterations += it - 1
                break
            S = ck * K + cc * C
            for i in range(n):
                S[i, i] += m[i]
            a1 = a1 - np.linalg.solve(S, R)
        if not converged:
            return T, Q, Vv, A, iterations, 1, step
        q, v, a, r = q1, v1, a1, r1
        if step % every == 0 or step == n_steps:
            T[k_out] = t1
            Q[k_out] = q
            Vv[k_out] = v
            A[k_out] = a
            k_out += 1
    return T, Q, Vv, A, iterations, 0, n_steps
