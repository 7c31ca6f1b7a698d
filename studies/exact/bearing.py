"""Exact results of Coulomb bearing friction on a wheel (SI units; derivations in
docs/theory.md, 3.10).

- the Coulomb-damped torsional oscillator ``J theta'' + k theta = -tau_b sign(theta')``,
  started at ``theta = 0`` with ``theta' = w0 > 0``: its turning points and their times,
  piecewise harmonic (:func:`coulomb_turning_points`);
- the rigid loop driven by a feed-forward torque against a Coulomb resistance it does not
  know, integrated as an ODE with the stop and the stick (:func:`rigid_loop_distance`).

Functions of numbers and numpy arrays only: nothing here imports the models.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["coulomb_turning_points", "rigid_loop_distance"]


def coulomb_turning_points(
    J: float, k: float, tau_b: float, w0: float
) -> tuple[np.ndarray, np.ndarray]:
    """(angles rad, times s) of the oscillator's turning points, the last one where it
    stops for good (``k |theta| <= tau_b``).

    Turning in the direction s, the wheel oscillates harmonically at ``w = sqrt(k/J)``
    about ``c = -s tau_b / k``: each half cycle lasts ``pi / w`` and ends ``2 tau_b / k``
    closer to zero than it started (``4 tau_b / k`` per cycle).  The first starts at
    ``theta = 0`` with amplitude ``A0 = sqrt((tau_b/k)^2 + (w0/w)^2)`` about ``-tau_b/k``
    and phase ``asin(tau_b / (k A0))`` before its quarter period."""
    if not (J > 0.0 and k > 0.0 and tau_b > 0.0 and w0 > 0.0):
        raise ValueError("J, k, tau_b and w0 must be > 0")
    w = math.sqrt(k / J)
    band = tau_b / k
    A0 = math.hypot(band, w0 / w)
    th = [A0 - band]
    t = [(0.5 * math.pi - math.asin(band / A0)) / w]
    while abs(th[-1]) > band:
        s = math.copysign(1.0, th[-1])
        th.append(-(th[-1] - s * 2.0 * band))
        t.append(t[-1] + math.pi / w)
    return np.array(th), np.array(t)


def rigid_loop_distance(
    m_eff: float,
    c_d: float,
    F_b: float,
    force,
    t_end: float,
    dt: float = 1e-4,
) -> float:
    """Distance (m) of a rigid loop ``m_eff v' = force(t) - c_d v|v| - F_b sign(v)`` from
    rest, with the Coulomb resistance ``F_b`` (N) held at ``v = 0`` while
    ``|force - 0| <= F_b`` (it starts at rest, and stays stopped once it has stopped and
    the force cannot move it).  Classical RK4 on ``dt``; a step that would change the
    sign of v ends at v = 0 (its overshoot is O(dt^2) of distance, below the test's use)."""
    v = 0.0
    x = 0.0
    t = 0.0

    def acc(t_, v_, s_):
        return (force(t_) - c_d * v_ * abs(v_) - F_b * s_) / m_eff

    n = int(round(t_end / dt))
    for i in range(n):
        t = i * dt
        if v == 0.0:
            f = force(t)
            if abs(f) <= F_b:
                continue  # held
            s = math.copysign(1.0, f)
        else:
            s = math.copysign(1.0, v)
        k1 = acc(t, v, s)
        k2 = acc(t + dt / 2, v + dt / 2 * k1, s)
        k3 = acc(t + dt / 2, v + dt / 2 * k2, s)
        k4 = acc(t + dt, v + dt * k3, s)
        v_new = v + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if v != 0.0 and v_new * s < 0.0:  # stopped within the step
            x += 0.5 * v * dt * v / (v - v_new)
            v = 0.0
            continue
        x += 0.5 * (v + v_new) * dt
        v = v_new
    return x
