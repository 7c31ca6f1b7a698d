"""The drive of a cable system's driven wheel: feed-forward, sampled speed feedback, shaping.

Equations: docs/theory.md, section 6.  A model's kernels call the Numba functions here
with the model's :class:`DriveData` (one field of its data named tuple):

* :func:`torque` in ``evaluate`` and ``audit``: the torque on the driven wheel now;
* :func:`after_step` in the model's ``after_step``: at the sample instants, measure,
  compute the new torque and hold it (zero-order hold); it sets ``restart[0] = 1``
  when the held torque changed, so that the time loop restarts the step history there;
* :func:`record` in ``record``: the drive's output channels (:meth:`Drive.fields`).

Three strategies, combinable: the rigid-loop feed-forward torque of the speed profile
(``[load]``, continuous in time: the default, as before this module); that profile
convolved with an input shaper (:class:`Shaper`: ZV, ZVD, EI; the shaped ramp ends at
``load.ramp_time``); a PI or PID controller on a measured speed (the drive wheel's
surface speed, collocated, or the vehicle's, non-collocated), sampled every
``sample_period`` with torque and torque-rate limits, anti-windup and sensor noise.

The controller's states (integrator, derivative filter, held torque, sample count) live
in ``DriveData.state`` and change only at sample instants: the controller is part of
the model's forces inside the implicit step, not a second integrator.  Sensor noise is
drawn once, from the seed, into ``DriveData.noise`` (one value per sample), so that a
run is reproducible and the RNG state is the sample count.

The 8-DOF, the axial and the planar model use it so: a ``drive`` field of their data (a
:class:`DriveData` built by :class:`Drive`, by :func:`pulley_drive` for the continuum
models), the three kernels called from theirs, :meth:`Drive.reset` in ``initial_state``,
:meth:`Drive.set_mass` once, and :meth:`Drive.fields` at the end of the record layout.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem.config import MAX_SHAPER_MODES, MIN_RAMP_STEPS, Config, drive_key
from fem.model import Field

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = [
    "speed_profile",
    "Shaper",
    "zv",
    "zvd",
    "ei",
    "shaper",
    "DriveData",
    "Drive",
    "reference",
    "feedforward",
    "torque",
    "sample",
    "after_step",
    "record",
    "cruise_window",
    "pulley_drive",
]

# parameter vector DriveData.par
P_R, P_MEFF, P_CD, P_V, P_TR, P_TH = range(6)  # feed-forward law and base profile
P_ON, P_SHAPED, P_SAMPLED, P_FF = range(6, 10)  # switches (1/0)
P_KP, P_KI, P_KD, P_TF = range(10, 14)  # gains, derivative filter time constant
P_TS, P_EVERY, P_TMAX, P_RATE, P_AW, P_TT, P_NOISE = range(14, 21)
# gain schedule (switch, DOF of the measured body's displacement, its start position m) and
# the limited feed-forward without a controller (switch): issue 24
P_SCHED, P_POS_DOF, P_POS0, P_LIMITED = range(21, 25)
# the bearings' Coulomb torques as one resistance on the cable line (N, sum tau_b / r):
# the feed-forward adds r F_b sign(v_ref) while the reference turns (docs/theory.md 6.1)
P_FB = 25
N_PAR = 26
AW_NONE, AW_CLAMP, AW_BACK = 0.0, 1.0, 2.0

# controller state DriveData.state (changed at sample instants only)
S_HELD, S_Z, S_W, S_E, S_SAT, S_DEMAND, S_Y, S_REF, S_K, S_FB = range(10)
S_KP = 10  # the proportional gain of the last sample (the schedule's, or drive.kp)
N_STATE = 11
SAT_LIMIT, SAT_RATE = 1, 2  # bits of the saturation code
# columns of DriveData.schedule and DriveData.limited
SC_X, SC_KP, SC_KI, SC_KD = range(4)
LM_T, LM_KIND, LM_Y, LM_SLOPE = range(4)  # segment start s, 0 track / 1 ramp, N m, N m/s


# ------------------------------------------------------------------- speed profile


@njit(cache=True, _nrt=False)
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


# ------------------------------------------------------------------------- shapers

# Impulses of a convolved shaper that lie within this fraction of the time step of each
# other are merged into one (their amplitudes summed, at their amplitude-weighted mean
# time), after each convolution: n modes convolved give 2^n (ZV) or 3^n (ZVD, EI)
# impulses otherwise, and every impulse is a term of the reference at every evaluation
# (16 ZV modes took 20 s, 24 took 0.9 GB).  Merged, a shaper of duration D has at most
# D / (MERGE_FRACTION dt) + 1 impulses.  The weighted mean keeps the train's first moment,
# so the merged reference speed differs from the unmerged one by at most w^2 / 8 times
# its second derivative, w = MERGE_FRACTION dt the width of a merged group (1.5e-9 of V
# for the paper's 2 s ramp at dt = 1e-3 s), far below the time integration's own O(dt^2)
# error; a mode's residual vibration changes by at most (omega w)^2 / 8 of the merged
# amplitude, 1.2e-2 at the step's Nyquist frequency and 1.2e-4 a decade below it.
# Coincident times (a mode listed twice, harmonics under ZVD) merge to round-off.
MERGE_FRACTION = 0.1


@dataclass(frozen=True)
class Shaper:
    """A train of impulses ``sum A_i delta(t - t_i)``, ``sum A_i = 1``, ``t_0 = 0`` (within
    the merge width of :meth:`merged`).

    ``modes``: the (frequency Hz, damping ratio) pairs it was designed for.
    """

    kind: str
    times: np.ndarray  # (n,) s, ascending, times[0] = 0
    amplitudes: np.ndarray  # (n,)
    modes: tuple[tuple[float, float], ...]

    @property
    def duration(self) -> float:  # s, the delay the shaper adds to a move
        return float(self.times[-1])

    def sensitivity(self, frequency: np.ndarray | float, damping: float) -> np.ndarray:
        """Residual vibration V of a mode (frequency Hz, damping ratio), relative to the
        unshaped input (Singer and Seering's normalisation; docs/theory.md, 6.3)::

            V = exp(-z w t_n) | sum_i A_i exp((z w + i w_d) t_i) |,   w_d = w sqrt(1 - z^2)

        i.e. the shaped move's residual amplitude at its end over the unshaped move's at
        its end.  Exact for a linear mode and any unshaped input.
        """
        w = 2.0 * np.pi * np.atleast_1d(np.asarray(frequency, float))
        z = float(damping)
        wd = w * math.sqrt(1.0 - z * z)
        t, A = self.times, self.amplitudes
        s = (A[None, :] * np.exp((z * w[:, None] + 1j * wd[:, None]) * t[None, :])).sum(axis=1)
        return np.exp(-z * w * t[-1]) * np.abs(s)

    def convolve(self, other: Shaper) -> Shaper:
        """The shaper that applies both (impulse trains convolved, every pair of impulses
        kept: ``len(self) * len(other)`` of them; :meth:`merged` joins coincident ones)."""
        t = (self.times[:, None] + other.times[None, :]).ravel()
        A = (self.amplitudes[:, None] * other.amplitudes[None, :]).ravel()
        order = np.argsort(t, kind="stable")
        return Shaper(f"{self.kind}*{other.kind}", t[order], A[order], self.modes + other.modes)

    def merged(self, width: float) -> Shaper:
        """The shaper with each group of impulses that lie within ``width`` (s) of the
        group's first merged into one: amplitudes summed, at their amplitude-weighted mean
        time (the train's first moment kept; the amplitudes are positive).  Groups start
        more than ``width`` apart, so at most ``duration / width + 1`` impulses remain;
        ``width = 0`` merges equal times only."""
        t, A = self.times, self.amplitudes
        if len(t) < 2 or np.all(np.diff(t) > width):
            return self
        start = np.empty(len(t), dtype=bool)  # where a group begins
        first = t[0]
        start[0] = True
        for i in range(1, len(t)):
            start[i] = t[i] - first > width
            if start[i]:
                first = t[i]
        group = np.cumsum(start) - 1
        amp = np.bincount(group, weights=A)
        at = np.bincount(group, weights=A * t) / amp
        return Shaper(self.kind, at, amp, self.modes)

    def __len__(self) -> int:
        return len(self.times)


def _check_mode(frequency: float, damping: float) -> None:
    if not (math.isfinite(frequency) and frequency > 0.0):
        raise ValueError(f"shaper frequency = {frequency!r}: must be > 0 Hz")
    if not (math.isfinite(damping) and 0.0 <= damping < 1.0):
        raise ValueError(f"shaper damping = {damping!r}: must be in [0, 1)")


def _K(damping: float) -> float:
    return math.exp(-damping * math.pi / math.sqrt(1.0 - damping * damping))


def zv(frequency: float, damping: float = 0.0) -> Shaper:
    """Zero-vibration shaper: V = 0 at the design mode; two impulses half a damped
    period apart, ``A = (1, K) / (1 + K)``, ``K = exp(-z pi / sqrt(1 - z^2))``."""
    _check_mode(frequency, damping)
    K = _K(damping)
    Td = 1.0 / (frequency * math.sqrt(1.0 - damping**2))
    return Shaper(
        "zv", np.array([0.0, 0.5 * Td]), np.array([1.0, K]) / (1.0 + K), ((frequency, damping),)
    )


def zvd(frequency: float, damping: float = 0.0) -> Shaper:
    """Zero-vibration-and-derivative shaper: V and dV/dw zero at the design mode; three
    impulses over one damped period, ``A = (1, 2K, K^2) / (1 + K)^2``."""
    _check_mode(frequency, damping)
    K = _K(damping)
    Td = 1.0 / (frequency * math.sqrt(1.0 - damping**2))
    return Shaper(
        "zvd",
        np.array([0.0, 0.5 * Td, Td]),
        np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2,
        ((frequency, damping),),
    )


def ei(frequency: float, damping: float = 0.0, tolerance: float = 0.05) -> Shaper:
    """Extra-insensitive shaper: three impulses with V = ``tolerance`` and dV/dw = 0 at the
    design frequency and V = 0 at two frequencies on either side of it.

    Undamped, the closed form ``A = ((1 + V)/4, (1 - V)/2, (1 + V)/4)`` at ``(0, T/2, T)``;
    damped, those seven conditions are solved for the amplitudes, the two later impulse
    times and the two zero frequencies by Newton's method, continued in the damping ratio
    from the undamped solution (the published curve fits hold only up to 0.3).
    """
    _check_mode(frequency, damping)
    Vt = float(tolerance)
    if not 0.0 < Vt < 0.5:
        raise ValueError(f"shaper tolerance = {tolerance!r}: must be in (0, 0.5)")
    A0 = np.array([(1 + Vt) / 4, (1 - Vt) / 2, (1 + Vt) / 4])
    t0 = np.array([0.0, 0.5, 1.0])  # in periods of the design frequency
    if damping == 0.0:
        return Shaper("ei", t0 / frequency, A0, ((frequency, 0.0),))
    from scipy.optimize import fsolve

    def V(x, z, W):
        """Complex residual at W = w / w0 of the shaper x, times in periods."""
        A = np.array([x[0], x[1], 1.0 - x[0] - x[1]])
        t = np.array([0.0, x[2], x[3]])
        s = 2.0 * np.pi * W * (z + 1j * math.sqrt(1.0 - z * z))
        return np.exp(-2.0 * np.pi * z * W * t[-1]) * np.sum(A * np.exp(s * t))

    def residuals(x, z):
        h = 1e-6
        dv = (abs(V(x, z, 1.0 + h)) - abs(V(x, z, 1.0 - h))) / (2 * h)
        lo, hi = V(x, z, x[4]), V(x, z, x[5])
        return [abs(V(x, z, 1.0)) - Vt, dv, lo.real, lo.imag, hi.real, hi.imag]

    # undamped, V(W) = |(1 + Vt) cos^2(pi W / 2) ... |: its zeros at W = 1 -+ d
    d = math.acos((1 - Vt) / (1 + Vt)) / math.pi
    x = np.array([A0[0], A0[1], 0.5, 1.0, 1.0 - d, 1.0 + d])
    n = max(1, int(math.ceil(damping / 0.01)))
    for z in np.linspace(damping / n, damping, n):
        x, _, ok, msg = fsolve(residuals, x, args=(z,), full_output=True, xtol=1e-13)
        if ok != 1 and max(abs(np.asarray(residuals(x, z)))) > 1e-10:
            why = " ".join(msg.split())  # fsolve's message spans lines: one line here
            raise ValueError(
                f"EI shaper at {frequency:g} Hz, damping {damping:g}, tolerance {Vt:g}: "
                f"no solution near damping {z:.3g} ({why}); change drive.shaper_tolerance "
                "or drive.shaper_damping, or use drive.shaper = 'zvd'"
            )
    A = np.array([x[0], x[1], 1.0 - x[0] - x[1]])
    t = np.array([0.0, x[2], x[3]]) / frequency
    if not (np.all(np.diff(t) > 0) and np.all(A > 0)):
        raise ValueError(
            f"EI shaper at {frequency:g} Hz, damping {damping:g}: the solution has "
            f"impulses out of order or negative ({t}, {A})"
        )
    return Shaper("ei", t, A, ((frequency, damping),))


def shaper(
    kind: str,
    modes: Sequence[tuple[float, float]],
    tolerance: float = 0.05,
    merge_width: float = 0.0,
) -> Shaper | None:
    """The shaper ``kind`` ("zv", "zvd", "ei") for every mode, convolved; None for "none".

    After each convolution the impulses within ``merge_width`` (s) of each other are
    merged (:meth:`Shaper.merged`; the drive passes ``MERGE_FRACTION * dt``): the work and
    the impulses are then bounded by the shaper's duration over ``merge_width``, not
    exponential in the number of modes.  At most ``fem.config.MAX_SHAPER_MODES`` modes.
    """
    if kind == "none":
        return None
    make = {"zv": zv, "zvd": zvd, "ei": lambda f, z: ei(f, z, tolerance)}
    if kind not in make:
        raise ValueError(f"shaper = {kind!r}: must be 'none', 'zv', 'zvd' or 'ei'")
    if not modes:
        raise ValueError("shaper: no mode to shape")
    if len(modes) > MAX_SHAPER_MODES:
        raise ValueError(
            f"shaper: {len(modes)} modes; at most {MAX_SHAPER_MODES} "
            "(fem.config.MAX_SHAPER_MODES: one shaper per mode, convolved)"
        )
    if not (math.isfinite(merge_width) and merge_width >= 0.0):
        raise ValueError(f"shaper merge_width = {merge_width!r}: must be >= 0 s")
    out = None
    for f, z in modes:
        s = make[kind](f, z)
        out = s if out is None else out.convolve(s).merged(merge_width)
    return out


# ---------------------------------------------------------------------- the kernels


class DriveData(NamedTuple):
    """The drive for the kernels (layouts: the P_* and S_* constants of this module)."""

    par: np.ndarray  # (N_PAR,) parameters
    impulses: np.ndarray  # (n, 2) shaper impulse times (s) and amplitudes
    state: np.ndarray  # (N_STATE,) controller state, changed at sample instants
    meas_dof: np.ndarray  # (k,) int64, DOFs of the measured speed y = sum g_i v[dof_i]
    meas_gain: np.ndarray  # (k,) m/s per DOF velocity unit
    noise: np.ndarray  # (n_samples,) m/s, the sensor noise of each sample; empty: none
    accel: np.ndarray  # (ndof,) M^-1 b: the acceleration jump of a unit torque step
    schedule: np.ndarray  # (n, 4) position m, kp, ki, kd of drive.schedule; (1, 4) unused
    limited: np.ndarray  # (m, 4) segments of the limited feed-forward (LM_*); (1, 4) unused


@njit(cache=True, _nrt=False)
def reference(d, t):
    """Reference (displacement m, speed m/s, acceleration m/s^2) at t: the base profile,
    or its convolution with the shaper's impulses."""
    p = d.par
    if p[P_SHAPED] == 0.0:
        return speed_profile(t, p[P_V], p[P_TR], p[P_TH])
    x = 0.0
    v = 0.0
    a = 0.0
    for i in range(d.impulses.shape[0]):
        xi, vi, ai = speed_profile(t - d.impulses[i, 0], p[P_V], p[P_TR], p[P_TH])
        A = d.impulses[i, 1]
        x += A * xi
        v += A * vi
        a += A * ai
    return x, v, a


@njit(cache=True, _nrt=False)
def feedforward(d, t):
    """Rigid-loop inverse dynamics of the reference:
    ``r (M_eff a_ref + c_d v_ref|v_ref| + F_b sign v_ref)``."""
    p = d.par
    _, vr, ar = reference(d, t)
    return p[P_R] * (p[P_MEFF] * ar + p[P_CD] * vr * abs(vr) + p[P_FB] * np.sign(vr))


@njit(cache=True, _nrt=False)
def torque(d, t):
    """The torque on the driven wheel at t (N m): the held controller output, or the
    continuous feed-forward; 0 if the drive is off."""
    if d.par[P_ON] == 0.0:
        return 0.0
    if d.par[P_SAMPLED] != 0.0:
        return d.state[S_HELD]
    if d.par[P_LIMITED] != 0.0:
        return limited_feedforward(d, t)
    return feedforward(d, t)


@njit(cache=True, _nrt=False)
def pulley_torque(d, p, t):
    """The driven pulley's torque at t (N m), for every model's kernels: the sampled
    controller's held command, or the feed-forward r (M_eff a_ref + c_d v_ref |v_ref|) of
    the (shaped) reference, ``p = (r, M_eff, c_d, ...)`` the torque law's parameters."""
    if d.par[P_SAMPLED] != 0.0:
        return torque(d, t)
    if d.par[P_LIMITED] != 0.0:
        return limited_feedforward(d, t)
    _, vr, ar = reference(d, t)
    return p[0] * (p[1] * ar + p[2] * vr * abs(vr) + d.par[P_FB] * np.sign(vr))


@njit(cache=True, _nrt=False)
def _segment(d, t):
    """Index of the segment of ``d.limited`` that holds t (the last that starts at or
    before t; bisection, as the loop's step halving evaluates earlier times again)."""
    lo, hi = 0, d.limited.shape[0] - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if d.limited[mid, LM_T] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, _nrt=False)
def limited_feedforward(d, t):
    """The feed-forward torque through the torque limit and the rate limit, without a
    controller (docs/theory.md 6.5): on a tracking segment the feed-forward clamped to
    ``+-P_TMAX``, on a ramp segment the straight line ``y0 + slope (t - t0)`` that
    :meth:`Drive.limited_segments` found.  A function of t alone, like the feed-forward."""
    i = _segment(d, t)
    row = d.limited[i]
    if row[LM_KIND] != 0.0:
        return row[LM_Y] + row[LM_SLOPE] * (t - row[LM_T])
    tmax = d.par[P_TMAX]
    return min(max(feedforward(d, t), -tmax), tmax)


@njit(cache=True, _nrt=False)
def limited_saturation(d, t):
    """The saturation code of the limited feed-forward at t: SAT_LIMIT where the torque
    limit holds it, SAT_RATE on a ramp segment of the rate limit."""
    row = d.limited[_segment(d, t)]
    if row[LM_KIND] != 0.0:
        return SAT_RATE
    return SAT_LIMIT if abs(feedforward(d, t)) > d.par[P_TMAX] else 0


@njit(cache=True, _nrt=False)
def feedforward_array(d, ts, out):
    """``out[i] = feedforward(d, ts[i])`` (the limiter's segments are found on a grid)."""
    for i in range(ts.shape[0]):
        out[i] = feedforward(d, ts[i])


@njit(cache=True, _nrt=False)
def scheduled_gains(d, x):
    """(kp, ki, kd) of the gain schedule at position x (m): linear between the schedule's
    positions, held at the end values beyond them (docs/theory.md 6.5)."""
    g = d.schedule
    n = g.shape[0]
    if x <= g[0, SC_X]:
        return g[0, SC_KP], g[0, SC_KI], g[0, SC_KD]
    if x >= g[n - 1, SC_X]:
        return g[n - 1, SC_KP], g[n - 1, SC_KI], g[n - 1, SC_KD]
    j = 1
    while g[j, SC_X] < x:
        j += 1
    w = (x - g[j - 1, SC_X]) / (g[j, SC_X] - g[j - 1, SC_X])
    return (
        g[j - 1, SC_KP] + w * (g[j, SC_KP] - g[j - 1, SC_KP]),
        g[j - 1, SC_KI] + w * (g[j, SC_KI] - g[j - 1, SC_KI]),
        g[j - 1, SC_KD] + w * (g[j, SC_KD] - g[j - 1, SC_KD]),
    )


@njit(cache=True, _nrt=False)
def measured_speed(d, v):
    """The sensed speed (m/s) at velocities v, without noise."""
    y = 0.0
    for i in range(d.meas_dof.shape[0]):
        y += d.meas_gain[i] * v[d.meas_dof[i]]
    return y


@njit(cache=True, _nrt=False)
def sample(d, t, q, v):
    """One controller sample at t with displacements q and velocities v; returns the change
    of the held torque.

    Measure ``y`` (plus the sample's noise), error ``e = v_ref - y``, derivative of the
    measurement through a first-order filter (backward Euler), demand
    ``u = u_ff + kp e + ki z + kd d``, limited in magnitude then in rate; the integrator
    ``z`` then takes the step ``Ts e`` (forward Euler), frozen (clamping) or corrected
    (back-calculation) while the output is limited (docs/theory.md, 6.2).  With a gain
    schedule the gains are those at the measured body's position ``P_POS0 + q[P_POS_DOF]``
    now (6.5).
    """
    p, s = d.par, d.state
    kp, ki, kd = p[P_KP], p[P_KI], p[P_KD]
    if p[P_SCHED] != 0.0:
        kp, ki, kd = scheduled_gains(d, p[P_POS0] + q[int(p[P_POS_DOF])])
    k = int(s[S_K])
    Ts = p[P_TS]
    y = measured_speed(d, v)
    if d.noise.shape[0] > 0:
        y += d.noise[k % d.noise.shape[0]]
    _, vr, ar = reference(d, t)
    e = vr - y
    w_prev = y if k == 0 else s[S_W]  # no derivative kick at the first sample
    deriv = -(y - w_prev) / (p[P_TF] + Ts)
    s[S_W] = (p[P_TF] * w_prev + Ts * y) / (p[P_TF] + Ts)
    ff = 0.0
    if p[P_FF] != 0.0:
        ff = p[P_R] * (p[P_MEFF] * ar + p[P_CD] * vr * abs(vr) + p[P_FB] * np.sign(vr))
    fb = kp * e + ki * s[S_Z] + kd * deriv
    demand = ff + fb
    u = min(max(demand, -p[P_TMAX]), p[P_TMAX])
    sat = SAT_LIMIT if u != demand else 0
    step = p[P_RATE] * Ts
    prev = s[S_HELD]
    ur = min(max(u, prev - step), prev + step)
    if ur != u:
        sat |= SAT_RATE
    # integrator, with anti-windup while the output is limited
    if p[P_AW] == AW_CLAMP:
        if not (sat != 0 and e * (demand - ur) > 0.0):
            s[S_Z] += Ts * e
    elif p[P_AW] == AW_BACK and ki > 0.0:
        s[S_Z] += Ts * (e + (ur - demand) / (ki * p[P_TT]))
    else:
        s[S_Z] += Ts * e
    s[S_HELD] = ur
    s[S_E] = e
    s[S_SAT] = sat
    s[S_DEMAND] = demand
    s[S_Y] = y
    s[S_REF] = vr
    s[S_FB] = fb
    s[S_K] = k + 1
    s[S_KP] = kp
    return ur - prev


@njit(cache=True, _nrt=False)
def after_step(d, t, q, v, a, step, restart, gain):
    """At a sample instant (every ``P_EVERY``-th accepted step) take a sample.  When the
    held torque changed by dT, the acceleration jumps by ``gain M^-1 b dT`` (``gain``: 1,
    or the model's correction of ``M^-1 b`` for a mass that changed since it was taken,
    fem.hoist.drive_gain; q and v are
    continuous): it is added to ``a`` and the loop is asked to restart its step history,
    so that the next step applies the new torque over the whole step, as a zero-order
    hold does (without the jump, HHT's update would blend the old torque into the new
    step and the energy audit would be off by O(dt), docs/theory.md 6.2)."""
    p = d.par
    if p[P_SAMPLED] == 0.0 or p[P_ON] == 0.0:
        return
    every = int(p[P_EVERY])
    if step % every == 0:
        dT = sample(d, t, q, v)
        if dT != 0.0:
            for i in range(a.shape[0]):
                a[i] += d.accel[i] * dT * gain
            restart[0] = 1


@njit(cache=True, _nrt=False)
def record(d, t, row, k):
    """Write the drive's channels into ``row`` from index k (layout :meth:`Drive.fields`);
    return the next index.  Nothing for the default drive."""
    p, s = d.par, d.state
    if p[P_SHAPED] == 0.0 and p[P_SAMPLED] == 0.0 and p[P_LIMITED] == 0.0:
        return k
    _, vr, _ = reference(d, t)
    row[k] = vr
    k += 1
    if p[P_LIMITED] != 0.0:
        row[k] = limited_feedforward(d, t)
        row[k + 1] = feedforward(d, t)
        row[k + 2] = limited_saturation(d, t)
        k += 3
    if p[P_SAMPLED] != 0.0:
        row[k] = s[S_HELD]
        row[k + 1] = s[S_DEMAND]
        row[k + 2] = s[S_E]
        row[k + 3] = s[S_Y]
        row[k + 4] = s[S_Z]
        row[k + 5] = s[S_FB]
        row[k + 6] = s[S_SAT]
        k += 7
        if p[P_SCHED] != 0.0:
            row[k] = s[S_KP]
            k += 1
    return k


# ----------------------------------------------------------------------- Python side

# Grid of the rate limiter's segment search, per time step: the feed-forward's rate is
# compared with the limit over each grid interval, and a ramp starts at the grid point
# before the first interval that is too steep.  The torque then never exceeds either
# limit; the ramp starts up to dt / LIMIT_GRID before an ideal limiter's would.
LIMIT_GRID = 8
LIMIT_BLOCK = 1 << 16  # grid points evaluated at a time: memory bounded for any run length


def limited_segments(d: DriveData, t_end: float, h: float) -> np.ndarray:
    """The segments of the feed-forward through the torque limit ``P_TMAX`` and the rate
    limit ``P_RATE`` over [0, t_end] (docs/theory.md 6.5), rows (start s, kind, y0 N m,
    slope N m/s): kind 0 tracks ``clamp(u(t), +-P_TMAX)``, kind 1 is a ramp at the rate
    limit from y0 until the clamped feed-forward meets it again (found by bisection to
    round-off).  The feed-forward is a known function of time, so the limited torque is
    one too: the limiter needs no state in the time loop.

    Parameters
    ----------
    d : DriveData
        The drive (its ``par``; ``limited`` is not read).
    t_end : float
        The run's end (s).
    h : float
        Grid spacing of the search (s).
    """
    tmax, rate = d.par[P_TMAX], d.par[P_RATE]
    rows = [(0.0, 0.0, 0.0, 0.0)]
    if not math.isfinite(rate):
        return np.array(rows)
    n = int(math.ceil(t_end / h)) + 2  # grid points; walked in blocks, never held whole

    def block(i0: int) -> tuple[np.ndarray, np.ndarray]:
        """Times and clamped feed-forward at the grid points i0 .. i0 + LIMIT_BLOCK."""
        ts = np.arange(i0, min(i0 + LIMIT_BLOCK + 1, n)) * h
        u = np.empty(len(ts))
        feedforward_array(d, ts, u)
        return ts, np.clip(u, -tmax, tmax)

    def uc(t: float) -> float:
        return min(max(feedforward(d, t), -tmax), tmax)

    step = rate * h * (1.0 + 1e-12)  # a rate at the limit to round-off is no ramp
    i = 0
    while i < n - 1:
        ts, u = block(i)  # tracking: the first grid interval that is too steep
        steep = np.flatnonzero(np.abs(np.diff(u)) > step)
        if not len(steep):
            i += len(ts) - 1
            continue
        i += int(steep[0])
        k = int(steep[0])
        # a ramp at the limit from the grid point i, towards the feed-forward
        sgn = 1.0 if u[k + 1] > u[k] else -1.0
        t0, y0 = ts[k], u[k]
        rows.append((t0, 1.0, y0, sgn * rate))

        j = i + 1  # the first grid point where the feed-forward has met the ramp
        met = False
        while j < n:
            ts, u = block(j)
            behind = np.flatnonzero(sgn * (u - y0) - rate * (ts - t0) <= 0.0)
            if len(behind):
                j += int(behind[0])
                met = True
                break
            j += len(ts)
        if not met:
            break  # the ramp lasts to the end of the run
        lo, hi = (j - 1) * h, j * h  # they meet in between: bisection to round-off
        while True:
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            lo, hi = (mid, hi) if sgn * (uc(mid) - y0) - rate * (mid - t0) > 0.0 else (lo, mid)
        rows.append((hi, 0.0, 0.0, 0.0))  # tracking again; the grid decides from point j
        i = j
    return np.array(rows)


def pulley_drive(cfg: Config, bodies, body_dof, laws, ndof: int, modes=None) -> Drive:
    """The :class:`Drive` of a system of bodies (the continuum models): on its one driven
    pulley, with that pulley's feed-forward law; measuring the mass body ``drive.vehicle``.

    ``body_dof``: body name -> {"x": DOF, "theta": DOF, ...}; ``laws``: theta DOF ->
    :class:`fem.loading.FeedForwardTorque` of each driven pulley (in their order).
    """
    driven = list(laws.items())
    if cfg.drive.active and len(driven) != 1:
        raise ValueError(
            f"{drive_key(cfg.drive)[0]}: needs "
            f"exactly one pulley with torque = 'feedforward', the system has {len(driven)}"
        )
    veh = next((b for b in bodies if b.name == cfg.drive.vehicle and b.kind == "mass"), None)
    vehicle = None if veh is None else (body_dof[veh.name]["x"], 1.0)
    if not driven:
        return Drive(
            cfg, radius=1.0, effective_mass=0.0, drag=0.0, ndof=ndof, input_dof=-1,
            wheel=(0, 0.0), vehicle=vehicle,
        )  # fmt: skip
    dof, law = driven[0]
    return Drive(
        cfg,
        radius=law.radius,
        effective_mass=law.effective_mass,
        drag=law.drag_coefficient,
        ndof=ndof,
        input_dof=dof,
        bearing=law.bearing,
        wheel=(dof, law.radius),
        vehicle=vehicle,
        modes=modes,
    )


def cruise_window(cfg: Config) -> tuple[float, float]:
    """(start, end) of the cruise phase (s): the reference holds V over it, shaped or not."""
    return cfg.load.ramp_time, cfg.load.ramp_time + cfg.load.hold_time


class Drive:
    """The drive of a model's driven wheel, from ``cfg.drive`` and ``cfg.load``.

    Parameters
    ----------
    cfg : Config
    radius, effective_mass, drag : float
        The feed-forward law ``T = radius (effective_mass a + drag v|v|)`` (m, kg,
        N s^2/m^2).
    bearing : float
        The bearings' Coulomb torques on the cable line, ``sum tau_b / r`` (N): the law
        adds ``radius bearing sign(v)`` (docs/theory.md 6.1).
    ndof : int
        The model's DOF count.
    input_dof : int
        The DOF the torque acts on (the driven wheel's rotation), -1 if none.
    wheel : (int, float)
        DOF and gain (m per unit) of the wheel's surface speed (encoder).
    vehicle : (int, float) or None
        DOF and gain of the vehicle's speed; None if the system has none.
    modes : callable or None
        ``modes(n) -> [(frequency Hz, damping), ...]``, the n modes to shape from the
        model's eigen-analysis; needed when ``drive.shaper_frequency = []``.
    """

    def __init__(
        self,
        cfg: Config,
        *,
        radius: float,
        effective_mass: float,
        drag: float,
        ndof: int,
        input_dof: int,
        bearing: float = 0.0,
        wheel: tuple[int, float],
        vehicle: tuple[int, float] | None,
        modes: Callable[[int], list[tuple[float, float]]] | None = None,
    ) -> None:
        dc, ld = cfg.drive, cfg.load
        self.cfg = cfg
        self.spec = dc
        self.input_dof = int(input_dof)
        on = ld.torque != "none" and input_dof >= 0
        self.on = on
        if dc.measure == "vehicle" and dc.controller != "none":
            if vehicle is None:
                raise ValueError(
                    f"drive.measure = 'vehicle': the system has no mass body named "
                    f"{dc.vehicle!r} (drive.vehicle); measure 'wheel' or name the body"
                )
            meas = vehicle
        else:
            meas = wheel if dc.measure == "wheel" or vehicle is None else vehicle
        self.meas_dof = np.array([meas[0]], dtype=np.int64)
        self.meas_gain = np.array([float(meas[1])])
        self.vehicle = vehicle
        self.wheel = wheel
        # the shaper, from given or computed modes
        self.shaper: Shaper | None = None
        if dc.shaper != "none":
            if dc.shaper_frequency:
                mode_list = list(zip(dc.shaper_frequency, dc.shaper_damping, strict=True))
            else:
                if modes is None:
                    raise ValueError(
                        "drive.shaper_frequency = [] asks for the model's eigen-analysis, "
                        "which this model does not provide: give drive.shaper_frequency"
                    )
                if vehicle is None:  # the modes are ranked by the vehicle's speed in them
                    raise ValueError(
                        "drive.shaper_frequency = []: the modes are ranked by their part in "
                        f"the vehicle's speed, and the system has no mass body named "
                        f"{dc.vehicle!r} (drive.vehicle); name the body or give "
                        "drive.shaper_frequency"
                    )
                mode_list = modes(dc.shaper_modes)
            self.shaper = shaper(
                dc.shaper, mode_list, dc.shaper_tolerance, MERGE_FRACTION * cfg.solver.dt
            )
            # the ramp the shaper convolves is what is left of load.ramp_time: it needs
            # the steps of any ramp (fem.config.MIN_RAMP_STEPS; with 1e-7 s left the
            # cruise came out at 0.043 m/s instead of 2)
            base = ld.ramp_time - self.shaper.duration
            if not base >= MIN_RAMP_STEPS * cfg.solver.dt * (1.0 - 1e-9):
                raise ValueError(
                    f"drive.shaper = {dc.shaper!r} lasts {self.shaper.duration:.4g} s (modes "
                    f"{', '.join(f'{f:.4g} Hz' for f, _ in self.shaper.modes)}): "
                    f"load.ramp_time = {ld.ramp_time!r} must exceed it by at least "
                    f"{MIN_RAMP_STEPS} time steps ({MIN_RAMP_STEPS * cfg.solver.dt:.4g} s), "
                    "the ramp the shaper convolves; lengthen the ramp"
                )
        dur = 0.0 if self.shaper is None else self.shaper.duration
        sampled = dc.controller != "none"
        steps = 1 if dc.sample_period == 0.0 else int(round(dc.sample_period / cfg.solver.dt))
        Ts = steps * cfg.solver.dt
        self.sample_period = Ts
        self.steps_per_sample = steps
        aw = {"none": AW_NONE, "clamping": AW_CLAMP, "back_calculation": AW_BACK}[dc.anti_windup]
        Tt = dc.tracking_time if dc.tracking_time > 0.0 else (dc.kp / dc.ki if dc.ki > 0 else 1.0)
        # without a controller the limits act on the feed-forward itself (issue 24)
        limited = on and not sampled and dc.limited
        if on and dc.torque_limit > 0.0 and ld.speed > 0.0:
            hold = radius * drag * ld.speed**2
            if not dc.torque_limit >= hold:
                raise ValueError(
                    f"drive.torque_limit = {dc.torque_limit!r}: must be at least {hold:.6g} N m, "
                    f"the torque that holds the cruise's drag at load.speed = {ld.speed:g} m/s "
                    f"(radius {radius:g} m x drag {drag:.6g} N s^2/m^2 x V^2; the model has no "
                    "static friction, so this is the least torque that can hold the cruise)"
                )
        par = np.zeros(N_PAR)
        par[[P_R, P_MEFF, P_CD, P_V, P_TR, P_TH]] = (
            radius, effective_mass, drag, ld.speed, ld.ramp_time - dur, ld.hold_time + dur,
        )  # fmt: skip
        par[[P_ON, P_SHAPED, P_SAMPLED, P_FF]] = (
            float(on), float(self.shaper is not None), float(sampled), float(dc.feedforward),
        )  # fmt: skip
        par[[P_KP, P_KI, P_KD, P_TF]] = dc.kp, dc.ki, dc.kd, dc.derivative_filter
        par[[P_TS, P_EVERY, P_TMAX, P_RATE, P_AW, P_TT, P_NOISE]] = (
            Ts, steps, dc.torque_limit or math.inf, dc.torque_rate_limit or math.inf, aw, Tt,
            dc.noise,
        )  # fmt: skip
        sched = np.zeros((1, 4))
        if sampled and dc.schedule.active:
            if vehicle is None:
                raise ValueError(
                    "drive.schedule: the gains follow the measured body's position, and the "
                    f"system has no mass body named {dc.vehicle!r} (drive.vehicle)"
                )
            g = dc.schedule
            sched = np.column_stack(
                [g.position, g.kp, g.ki, g.kd if g.kd else np.zeros(len(g.position))]
            )
            # the towing loop's positions are from W2, the DOF's from the vehicle's start
            x0 = cfg.tank.vehicle_start if cfg.system.kind == "towing_loop" else 0.0
            par[[P_SCHED, P_POS_DOF, P_POS0]] = 1.0, float(vehicle[0]), x0
        par[P_LIMITED] = float(limited)
        par[P_FB] = bearing if on else 0.0
        imp = (
            np.array([[0.0, 1.0]])
            if self.shaper is None
            else np.column_stack([self.shaper.times, self.shaper.amplitudes])
        )
        if sampled and dc.noise > 0.0:
            n = int(math.ceil(cfg.solver.t_end / Ts)) + 2
            noise = dc.noise * np.random.default_rng(dc.seed).standard_normal(n)
        else:
            noise = np.zeros(0)
        self.data = DriveData(
            par,
            np.ascontiguousarray(imp),
            np.zeros(N_STATE),
            self.meas_dof,
            self.meas_gain,
            noise,
            np.zeros(ndof),
            np.ascontiguousarray(sched),
            np.zeros((1, 4)),
        )
        if limited:
            seg = limited_segments(self.data, cfg.solver.t_end, cfg.solver.dt / LIMIT_GRID)
            self.data = self.data._replace(limited=seg)

    # -- what the models need --------------------------------------------------------
    @property
    def sampled(self) -> bool:
        return self.spec.controller != "none"

    @property
    def recorded(self) -> bool:
        """Whether the drive adds channels to the records."""
        return self.on and (self.sampled or self.shaper is not None or self.limited)

    @property
    def limited(self) -> bool:
        """The feed-forward through the torque and rate limits, without a controller."""
        return self.data.par[P_LIMITED] != 0.0

    @property
    def scheduled(self) -> bool:
        return self.data.par[P_SCHED] != 0.0

    def gains(self, position: float | None = None) -> tuple[float, float, float]:
        """(kp, ki, kd) at the measured body's ``position`` (m; the schedule's, linear
        between its points), or the fixed gains; None: at the body's start
        (``tank.vehicle_start`` for the towing loop), where a model's initial state is."""
        if not self.scheduled:
            return self.spec.kp, self.spec.ki, self.spec.kd
        x = self.data.par[P_POS0] if position is None else float(position)
        return tuple(float(g) for g in scheduled_gains(self.data, x))

    def set_mass(self, M) -> None:
        """Store ``M^-1 b`` (the acceleration of a unit torque) from the model's mass
        matrix M (dense or sparse, at the initial state): used at every torque change."""
        if not (self.on and self.sampled):
            return
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        b = np.zeros(M.shape[0])
        b[self.input_dof] = 1.0
        x = spla.spsolve(sp.csc_matrix(M), b) if sp.issparse(M) else np.linalg.solve(M, b)
        self.data.accel[:] = x

    def reset(self, v0: np.ndarray, q0: np.ndarray | None = None) -> None:
        """Controller state at t = 0: zero integrator and torque, then the first sample
        with the initial velocities v0 and displacements q0 (None: zero; its torque is
        held over the first period)."""
        self.data.state[:] = 0.0
        if self.on and self.sampled:
            v0 = np.ascontiguousarray(v0, dtype=float)
            q0 = np.zeros_like(v0) if q0 is None else np.ascontiguousarray(q0, dtype=float)
            sample(self.data, 0.0, q0, v0)

    def fields(self) -> list[Field]:
        """The channels :func:`record` writes, in its order (none for the default drive)."""
        if not self.recorded:
            return []
        out = [Field("drive/reference_speed", "m/s", "reference speed (shaped, if a shaper)")]
        if self.limited:
            out += [
                Field("drive/torque_command", "N m", "feed-forward torque after the limits"),
                Field("drive/torque_demand", "N m", "feed-forward torque before the limits"),
                Field(
                    "drive/saturation", "1", "1: torque limit, 2: rate limit, 3: both", dtype="i1"
                ),
            ]
        if self.sampled:
            what = "vehicle speed" if self.spec.measure == "vehicle" else "wheel surface speed"
            out += [
                Field("drive/torque_command", "N m", "held torque, after the limits"),
                Field("drive/torque_demand", "N m", "controller output before the limits"),
                Field("drive/error", "m/s", "reference minus measured speed at the last sample"),
                Field("drive/measured_speed", "m/s", f"sensed {what} (with noise)"),
                Field("drive/integrator", "m", "integrated speed error (controller state)"),
                Field("drive/feedback", "N m", "feedback part of the demand"),
                Field(
                    "drive/saturation", "1", "1: torque limit, 2: rate limit, 3: both", dtype="i1"
                ),
            ]
            if self.scheduled:
                out.append(Field("drive/kp", "N m s/m", "proportional gain of the schedule"))
        return out

    def reference(self, t: float) -> tuple[float, float, float]:
        """Reference (displacement, speed, acceleration) at t."""
        return reference(self.data, float(t))

    def feedforward(self, t: float) -> float:
        """The feed-forward torque of the (shaped) reference at t, N m."""
        return feedforward(self.data, float(t)) if self.on else 0.0

    def linear_feedforward(self, t: float) -> tuple[float, float]:
        """(feed-forward torque N m, reference speed m/s) at t for the loop linearised at
        the cruise speed V: ``T = r (M_eff a_ref + 2 c_d V v_ref)``, the drag linearised."""
        p = self.data.par
        _, vr, ar = self.reference(t)
        if not self.on:
            return 0.0, vr
        return p[P_R] * (p[P_MEFF] * ar + 2.0 * p[P_CD] * abs(p[P_V]) * vr), vr

    # -- the controller as a linear system (fem.linearise) ---------------------------------
    def controller_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The continuous-time controller (no limits, no sampling) as a state-space system
        from the measured speed y to the torque u (reference zero)::

            xc' = Ac xc + Bc y,   u = Cc xc + Dc y

        with ``xc = (z,)`` for PI and ``(z, w)`` for PID (w: the filtered measurement);
        empty for no controller."""
        dc = self.spec
        if not self.sampled:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
        kp, ki, kd = self.gains()  # a schedule's at the position the model is built at
        if dc.controller == "pi":
            return (
                np.zeros((1, 1)),
                np.array([[-1.0]]),
                np.array([[ki]]),
                np.array([[-kp]]),
            )
        Tf = dc.derivative_filter
        return (
            np.array([[0.0, 0.0], [0.0, -1.0 / Tf]]),
            np.array([[-1.0], [1.0 / Tf]]),
            np.array([[ki, kd / Tf]]),
            np.array([[-kp - kd / Tf]]),
        )

    def controller_state_names(self) -> list[str]:
        if not self.sampled:
            return []
        return ["integrator"] if self.spec.controller == "pi" else ["integrator", "filter"]
