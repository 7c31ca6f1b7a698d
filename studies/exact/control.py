"""Closed forms for the drive-control verification (docs/verification.md, problems 6-9).

Written from the defining equations alone, sharing no code with :mod:`fem.drive`:

* input shapers for a mode (w, z): ZV and ZVD impulse trains, and the residual vibration
  of any impulse train (Singer and Seering 1990);
* the PI speed loop of a rigid inertia, ``J_eq v' = kp (r - v) + ki int (r - v)``: its
  step response (a second-order system with a zero), overshoot and settling time.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "zv_impulses",
    "zvd_impulses",
    "residual_vibration",
    "pi_loop",
    "pi_step_response",
    "pi_ramp_response",
    "pi_step_overshoot",
    "pi_peak_time",
    "pi_settling_time",
]


def _damped_period_K(f: float, z: float) -> tuple[float, float]:
    wd = 2.0 * math.pi * f * math.sqrt(1.0 - z * z)
    return 2.0 * math.pi / wd, math.exp(-z * math.pi / math.sqrt(1.0 - z * z))


def zv_impulses(f: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """(times s, amplitudes) of the ZV shaper of a mode at f Hz, damping ratio z.

    Two impulses cancel the mode's free vibration when the second, half a damped period
    later, has the first's amplitude reduced by the decay over that half period.
    """
    Td, K = _damped_period_K(f, z)
    return np.array([0.0, Td / 2]), np.array([1.0, K]) / (1.0 + K)


def zvd_impulses(f: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, amplitudes) of the ZVD shaper: the ZV shaper convolved with itself."""
    Td, K = _damped_period_K(f, z)
    return np.array([0.0, Td / 2, Td]), np.array([1.0, 2 * K, K * K]) / (1.0 + K) ** 2


def residual_vibration(
    times: np.ndarray, amplitudes: np.ndarray, f: float | np.ndarray, z: float
) -> np.ndarray:
    """Residual vibration of a mode (f Hz, damping z) after an impulse train, relative to a
    single unit impulse: the amplitude after the last impulse, at t_n, over the unit
    impulse's at 0::

        V = exp(-z w t_n) sqrt(C^2 + S^2),  C, S = sum A_i exp(z w t_i) (cos, sin)(w_d t_i)
    """
    f = np.atleast_1d(np.asarray(f, float))
    w = 2 * np.pi * f
    wd = w * math.sqrt(1 - z * z)
    t, A = np.asarray(times, float), np.asarray(amplitudes, float)
    e = np.exp(z * w[:, None] * t[None, :])
    C = (A * e * np.cos(wd[:, None] * t[None, :])).sum(axis=1)
    S = (A * e * np.sin(wd[:, None] * t[None, :])).sum(axis=1)
    return np.exp(-z * w * t[-1]) * np.hypot(C, S)


def pi_loop(kp: float, ki: float, J_eq: float) -> tuple[float, float]:
    """(natural frequency rad/s, damping ratio) of ``J_eq s^2 + kp s + ki``: the PI loop
    of a rigid inertia ``J_eq`` (torque units per speed: ``J_eq = M_eff r`` for a line
    speed and a wheel torque)."""
    wn = math.sqrt(ki / J_eq)
    return wn, kp / (2.0 * J_eq * wn)


def pi_step_response(t: np.ndarray, wn: float, z: float) -> np.ndarray:
    """Unit-step response of ``(2 z wn s + wn^2) / (s^2 + 2 z wn s + wn^2)`` (z < 1)::

    y = 1 - exp(-s t) (cos wd t - (s / wd) sin wd t),  s = z wn,  wd = wn sqrt(1 - z^2)
    """
    t = np.asarray(t, float)
    s, wd = z * wn, wn * math.sqrt(1 - z * z)
    y = 1.0 - np.exp(-s * t) * (np.cos(wd * t) - s / wd * np.sin(wd * t))
    return np.where(t >= 0.0, y, 0.0)


def pi_ramp_response(t: np.ndarray, wn: float, z: float, t_ramp: float) -> np.ndarray:
    """Response of the same loop to a cosine ramp of the reference from 0 to 1 over
    ``t_ramp`` (the profile of docs/theory.md 1.3): the step response convolved with the
    ramp's acceleration pulse ``(pi / 2 t_r) sin(pi s / t_r)``, by 48-point Gauss-Legendre
    quadrature on each side of the step response's kink at s = t."""
    t = np.atleast_1d(np.asarray(t, float))
    x, w = np.polynomial.legendre.leggauss(48)
    out = np.empty_like(t)
    for k, tk in enumerate(t):
        total = 0.0
        cut = min(max(tk, 0.0), t_ramp)
        for a, b in ((0.0, cut), (cut, t_ramp)):
            if b <= a:
                continue
            s = 0.5 * (b - a) * x + 0.5 * (a + b)
            p = math.pi / (2 * t_ramp) * np.sin(math.pi * s / t_ramp)
            total += 0.5 * (b - a) * np.sum(w * p * pi_step_response(tk - s, wn, z))
        out[k] = total
    return out


def pi_peak_time(wn: float, z: float) -> float:
    """Time of the first maximum: ``wd t_p = acos(2 z^2 - 1)``."""
    return math.acos(2 * z * z - 1) / (wn * math.sqrt(1 - z * z))


def pi_step_overshoot(z: float) -> float:
    """Relative overshoot ``exp(-z acos(2 z^2 - 1) / sqrt(1 - z^2))`` (at the extrema the
    bracket of :func:`pi_step_response` is -+1, so each is ``exp(-s t_k)`` from 1)."""
    return math.exp(-z * math.acos(2 * z * z - 1) / math.sqrt(1 - z * z))


def pi_settling_time(wn: float, z: float, band: float = 0.02) -> float:
    """The last time |y - 1| = band: after the last extremum outside the band (extremum
    k at ``t_k = t_p + k pi / wd`` with |y - 1| = exp(-z wn t_k)), the root of
    |y - 1| = band before the next one (bisection on the closed form)."""
    wd = wn * math.sqrt(1 - z * z)
    tp = pi_peak_time(wn, z)
    k = 0
    while math.exp(-z * wn * (tp + (k + 1) * math.pi / wd)) > band:
        k += 1
    if math.exp(-z * wn * tp) <= band:  # never leaves the band after the rise: the rise
        lo, hi = 0.0, tp
        g = lambda t: (1.0 - pi_step_response(np.array([t]), wn, z)[0]) - band  # noqa: E731
    else:
        lo, hi = tp + k * math.pi / wd, tp + (k + 1) * math.pi / wd
        sgn = 1.0 if k % 2 == 0 else -1.0  # y - 1 > 0 at even extrema

        def g(t: float) -> float:
            return sgn * (pi_step_response(np.array([t]), wn, z)[0] - 1.0) - band

    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
