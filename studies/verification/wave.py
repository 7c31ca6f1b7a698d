"""Problem 1, wave transit: a velocity step at a pulley against d'Alembert and the Airy front.

A pulley starts turning at t = 0 and sends a tension step ``rho A c dV`` along the span.
Measured: the step height, the arrival time at mid-span (against d'Alembert and against the
Airy-front delay predicted from the scheme's dispersion) and the L1 error of the tension
profile.  The exact solutions are in :mod:`studies.exact.axial`.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from dataclasses import dataclass

import numpy as np

from fem import config as config_mod
from fem.config import Config
from studies.exact.axial import (
    airy_front,
    airy_half_delay,
    front_dispersion,
    front_width,
    tension_step,
)
from studies.verification.common import NEWTON_TOL, WAVE, load_config, replace_body, wave_speed

__all__ = ["wave_config", "wave_step_height", "WaveRun", "wave_transit"]


def wave_config(
    elements: int,
    courant: float,
    *,
    speed_step: float = 0.1,
    wrap: int = -1,
    mass_matrix: str = "lumped",
    alpha: float = 0.0,
    front_at: float = 0.75,
) -> Config:
    """``data/examples/wave.toml`` with ``elements`` elements and ``dt = courant h / c``.

    The pulley turns at ``speed_step / r`` from t = 0; ``wrap = -1`` hauls the cable in
    (tension rises), ``+1`` pays it out (tension falls).  The run ends when the exact
    front has crossed the fraction ``front_at`` of the span (before it reflects).
    """
    if not 0.0 < front_at < 1.0:
        raise ValueError(f"front_at = {front_at!r}: must be in (0, 1) (before the reflection)")
    base = load_config(WAVE)
    c, L = wave_speed(base), base.spans[0].length
    h = L / elements
    dt = courant * h / c
    n_steps = int(math.ceil(front_at * L / c / dt))
    cfg = load_config(
        WAVE,
        f"mesh.elements_per_span={elements}",
        f"solver.dt={float(dt)!r}",
        f"solver.t_end={float(n_steps * dt)!r}",
        f'mesh.mass_matrix="{mass_matrix}"',
        f"solver.alpha={float(alpha)!r}",
        f"solver.newton_tol={float(NEWTON_TOL)!r}",
        "output.every=1",
        'output.fields="full"',
        "output.energy_audit=false",
    )
    drive = next(b for b in cfg.bodies if b.kind == "pulley")
    cfg = replace_body(cfg, drive.name, initial_velocity=speed_step / drive.radius)
    span = dataclasses.replace(cfg.spans[0], start_wrap=wrap)
    return dataclasses.replace(cfg, spans=(span,))


def wave_step_height(cfg: Config) -> float:
    """Exact tension step (N) of :func:`wave_config`: ``-wrap rho A c r omega``
    (:func:`studies.exact.axial.tension_step` of the config's pulley and span)."""
    drive = next(b for b in cfg.bodies if b.kind == "pulley")
    c = wave_speed(cfg)
    return tension_step(
        cfg.cable.mu, c, drive.radius, drive.initial_velocity, cfg.spans[0].start_wrap
    )


@dataclass
class WaveRun:
    """One wave-transit run, reduced to what is measured (SI units)."""

    elements: int
    courant: float
    alpha: float
    dt: float  # s
    h: float  # m, element length
    c: float  # m/s
    step_exact: float  # N
    x: np.ndarray  # (N,) element centres (reference coordinate), m
    arrival: np.ndarray  # (N,) half-height crossing time per element (NaN: not reached), s
    profile: np.ndarray  # (N,) tension change at the last time, N
    t_end: float  # s
    time: np.ndarray  # (n,) s
    stations: np.ndarray  # (3,) m, element centres near 0.25 L, 0.5 L, 0.7 L
    history: np.ndarray  # (n, 3) tension change at the stations, N
    plateau: float  # N, mean tension change over 0.1 L .. 0.5 L at t_end
    arrival_mid: float  # s, at x = L/2
    delay_predicted: float  # s, Airy-front delay at L/2
    dispersion: float  # a in omega = c k (1 - a (k h)^2)
    l1: float  # m: int |T - T_exact| dx / |step| at t_end (an equivalent front width)
    l1_front: float  # m, the same over the window c t_end -/+ 4 front widths
    l1_front_airy: float  # m, the Airy model's over that window
    config_text: str
    wall: float

    @property
    def length(self) -> float:
        return self.elements * self.h

    @property
    def delay(self) -> float:  # s, measured arrival at L/2 minus d'Alembert
        return self.arrival_mid - 0.5 * self.length / self.c


def wave_transit(elements: int, courant: float = 0.5, **kw) -> WaveRun:
    """Run :func:`wave_config` and measure the front (keywords as there)."""
    from studies.run import run as run_one

    cfg = wave_config(elements, courant, **kw)
    t0 = _time.perf_counter()
    res = run_one(cfg)
    wall = _time.perf_counter() - t0
    span = cfg.spans[0].name
    T = res.data[f"spans/{span}/tension"] - cfg.cable.pretension  # (n, N)
    t = res.time
    L, N = cfg.spans[0].length, elements
    h, c = L / N, wave_speed(cfg)
    dT = wave_step_height(cfg)
    x = (np.arange(N) + 0.5) * h
    # first crossing of half the step at each element, linear in time between steps
    above = (T / dT) >= 0.5
    j = np.argmax(above, axis=0)
    reached = above.any(axis=0) & (j > 0)
    arrival = np.full(N, np.nan)
    e = np.flatnonzero(reached)
    y0, y1 = T[j[e] - 1, e] / dT, T[j[e], e] / dT
    arrival[e] = t[j[e] - 1] + (0.5 - y0) / (y1 - y0) * (t[j[e]] - t[j[e] - 1])
    ok = np.isfinite(arrival)
    arrival_mid = float(np.interp(0.5 * L, x[ok], arrival[ok]))
    t_end = float(t[-1])
    # exact profile as element averages (the element holding the front is partly stepped)
    exact = dT * np.clip((c * t_end - (x - 0.5 * h)) / h, 0.0, 1.0)
    prof = T[-1]
    l1 = float(np.sum(np.abs(prof - exact)) * h / abs(dT))
    band = (x > 0.1 * L) & (x < 0.5 * L)
    idx = np.array([int(round(f * N - 0.5)) for f in (0.25, 0.5, 0.7)])
    a = front_dispersion(cfg.mesh.mass_matrix, courant, cfg.solver.alpha)
    win = np.abs(x - c * t_end) <= 4.0 * front_width(h, t_end, c, a) + 0.5 * h
    model = airy_front(x[win], h, t_end, c, a)
    l1_front = float(np.sum(np.abs(prof[win] / dT - exact[win] / dT)) * h)
    l1_front_airy = float(np.sum(np.abs(model - exact[win] / dT)) * h)
    return WaveRun(
        elements=N,
        courant=courant,
        alpha=cfg.solver.alpha,
        dt=cfg.solver.dt,
        h=h,
        c=c,
        step_exact=dT,
        x=x,
        arrival=arrival,
        profile=prof,
        t_end=t_end,
        time=t,
        stations=x[idx],
        history=T[:, idx],
        plateau=float(prof[band].mean()),
        arrival_mid=arrival_mid,
        delay_predicted=airy_half_delay(0.5 * L, h, c, a),
        dispersion=a,
        l1=l1,
        l1_front=l1_front,
        l1_front_airy=l1_front_airy,
        config_text=config_mod.to_toml(cfg),
        wall=wall,
    )
