"""Verification of the continuum model against exact solutions (docs/verification.md).

    python -m studies.verification            # the full study, about 25 s on 2 cores
    python -m studies.verification --quick    # smaller meshes and fewer runs, about 7 s

Five problems, each with a solution known in closed form or as a converged series:

1. **wave transit**: a velocity step at a pulley sends a tension step ``rho A c dV`` along
   a span (d'Alembert).  Measured: step height, arrival time at mid-span (against d'Alembert
   and against the Airy-front delay predicted from the scheme's dispersion), L1 error of
   the tension profile; meshes at a fixed Courant number and Courant numbers at a fixed mesh.
2. **vehicle between two held spans**: lowest frequency of a point mass between two
   fixed-free cable spans, ``M w^2 = EA k (cot k L1 + cot k L2)``, at positions along the
   tank; second-order convergence in N; the massless formula as the limit.
3. **tip-mass bar released from pretension**: tip displacement history against the modal
   series of the fixed-free bar with a tip mass; spatial error vs N.
4. **temporal order of HHT-alpha** (alpha = 0, -0.1): tip-mass bar against the exact-in-time
   solution of the same semi-discrete system, and the towing loop (nonlinear: drag, moving
   tangent points, remeshing) by Richardson.
5. **algorithmic damping**: spectral radius of every mode of the fixed-fixed string, fitted
   from the simulated modal trajectories, against the closed-form HHT amplification matrix
   and its limit ``(1 + alpha) / (1 - alpha)``.

Writes ``data/results/verification.h5`` (a group per problem, a subgroup per run, the table
in ``table``) and ``verification_*.png`` beside it, and prints the table.  Importable:
:class:`VerificationConfig`, :func:`run`, :func:`plot`, :func:`main`, and one function per
problem (:func:`wave_transit`, :func:`vehicle_frequencies`, :func:`tip_release`,
:func:`tip_temporal_order`, :func:`loop_temporal_order`, :func:`string_damping`) with the
exact solutions they are measured against; nothing runs on import.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem import config as config_mod
from fem.config import Config

__all__ = [
    "VerificationConfig",
    "read_table",
    "markdown_table",
    "VerificationResult",
    "Row",
    "run",
    "plot",
    "table",
    "main",
    "wave_config",
    "wave_step_height",
    "front_dispersion",
    "airy_half_delay",
    "wave_transit",
    "vehicle_config",
    "vehicle_frequency_exact",
    "vehicle_frequency_massless",
    "vehicle_frequencies",
    "vehicle_mass_limit",
    "TipMassBar",
    "tip_release_config",
    "semi_discrete_tip",
    "tip_release",
    "tip_temporal_order",
    "loop_temporal_order",
    "hht_amplification",
    "spectral_radius",
    "string_damping",
    "fitted_order",
]

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "data" / "examples"
WAVE = EXAMPLES / "wave.toml"
VEHICLE = EXAMPLES / "vehicle_between_spans.toml"
TIP_MASS = EXAMPLES / "tip_mass.toml"
FIXED_FIXED = EXAMPLES / "fixed_fixed.toml"
PAPER = ROOT / "data" / "paper.toml"

# Newton tolerance of every time-domain run here: the default 1e-8 relative residual
# leaves an error comparable to the smallest time-step errors measured (1e-7 relative).
NEWTON_TOL = 1e-12
# ... except for the string at w dt up to 1e4 (problem 5): there the HHT residual's terms
# (alpha K q_n among them, not part of the solver's residual scale) cancel and round-off
# leaves 1e-9 .. 3e-9 of the scale; the project default 1e-8 still gives radii to 1e-8.
NEWTON_TOL_STIFF = 1e-8


# --------------------------------------------------------------------------- helpers


def fitted_order(x: Sequence[float], err: Sequence[float]) -> float:
    """Least-squares slope of log|err| against log x (x = h or dt): err ~ x^p gives p.

    NaN if fewer than two errors are nonzero.
    """
    x, err = np.asarray(x, float), np.abs(np.asarray(err, float))
    ok = err > 0
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(err[ok]), 1)[0])


def _load(path: Path, *overrides: str) -> Config:
    return config_mod.load(path, list(overrides))


def _replace_body(cfg: Config, name: str, **changes) -> Config:
    bodies = tuple(dataclasses.replace(b, **changes) if b.name == name else b for b in cfg.bodies)
    return dataclasses.replace(cfg, bodies=bodies)


def _wave_speed(cfg: Config) -> float:  # m/s, c = sqrt(E / rho)
    return math.sqrt(cfg.cable.youngs_modulus / cfg.cable.density)


# ===================================================================== 1. wave transit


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
    base = _load(WAVE)
    c, L = _wave_speed(base), base.spans[0].length
    h = L / elements
    dt = courant * h / c
    n_steps = int(math.ceil(front_at * L / c / dt))
    cfg = _load(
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
    cfg = _replace_body(cfg, drive.name, initial_velocity=speed_step / drive.radius)
    span = dataclasses.replace(cfg.spans[0], start_wrap=wrap)
    return dataclasses.replace(cfg, spans=(span,))


def wave_step_height(cfg: Config) -> float:
    """Exact tension step (N) of :func:`wave_config`: ``-wrap rho A c r omega``.

    The cable end at the wheel moves along the span axis at ``w r omega`` from t = 0;
    d'Alembert: ``u = w r omega (t - x / c)`` behind the front, strain ``-w r omega / c``,
    tension ``EA`` times that, and ``EA / c = rho A c``.
    """
    drive = next(b for b in cfg.bodies if b.kind == "pulley")
    c = _wave_speed(cfg)
    return -cfg.spans[0].start_wrap * cfg.cable.mu * c * drive.radius * drive.initial_velocity


def _phase_coefficient(alpha: float) -> float:
    """b in ``omega_num / omega = 1 - b (omega dt)^2`` of HHT-alpha (1/12 for alpha = 0)."""
    W = 1e-2
    lam = np.linalg.eigvals(hht_amplification(alpha, W))
    principal = lam[np.argmax(np.abs(lam))]  # of the complex pair; the spurious root is ~0
    return (1.0 - abs(float(np.angle(principal))) / W) / W**2


def front_dispersion(mass_matrix: str, courant: float, alpha: float = 0.0) -> float:
    """Coefficient a of the discrete dispersion ``omega_num = c k (1 - a (k h)^2)``.

    Space: linear elements give ``omega = c k (1 -/+ (k h)^2 / 24)`` with a lumped
    (consistent) mass and no ``(k h)^2`` term with their average.  Time: the trapezoidal
    rule lags by ``(omega dt)^2 / 12`` (HHT: the coefficient of its principal root), and
    ``omega dt = courant k h``.
    """
    space = {"lumped": 1.0 / 24.0, "consistent": -1.0 / 24.0, "average": 0.0}
    if mass_matrix not in space:
        raise ValueError(f"mass_matrix = {mass_matrix!r}: must be one of {sorted(space)}")
    return space[mass_matrix] + _phase_coefficient(alpha) * courant**2


def _airy_tail(z: float | np.ndarray) -> float | np.ndarray:
    """``int_z^inf Ai(s) ds`` for a scalar or an array z.

    Gauss-Legendre (10 points) on panels of width 0.05 from s = 20 down (the integral
    beyond 20 is < 1e-27), summed from the right: accurate to ~1e-14 for |z| < 1e3.
    (``scipy.special.itairy`` is not used: in scipy 1.17 it returns wrong values for
    5 < x < 10, e.g. itairy(8)[0] = 0.238 where the integral is 0.3333333.)
    """
    from scipy.special import airy

    shape = np.shape(z)
    zz = np.atleast_1d(np.asarray(z, float)).ravel()
    top, width = 20.0, 0.05
    xg, wg = np.polynomial.legendre.leggauss(10)
    n = int(np.ceil((top - min(zz.min(), 0.0)) / width)) + 1
    edges = top - width * np.arange(n + 1)  # descending
    mid = 0.5 * (edges[:-1] + edges[1:])
    panel = (airy(mid[:, None] + 0.5 * width * xg[None, :])[0] @ wg) * 0.5 * width
    tail = np.concatenate([[0.0], np.cumsum(panel)])  # int from edges[k] to top
    k = np.clip(np.floor((top - zz) / width).astype(int), 0, n)
    hi = edges[k]  # the panel edge at or above z
    half = 0.5 * (hi - zz)
    part = (airy(0.5 * (hi + zz)[:, None] + half[:, None] * xg[None, :])[0] @ wg) * half
    out = np.where(zz >= top, 0.0, tail[k] + part)
    return float(out[0]) if not shape else out.reshape(shape)


def airy_half_delay(x: float, h: float, c: float, a: float) -> float:
    """Delay (s) of the half-height crossing of a dispersed step behind d'Alembert's front.

    With ``omega = c k (1 - a (k h)^2)`` a step arriving at x is, near its front, the Airy
    integral ``int_z^inf Ai``, ``z = (x - c t) / s``, ``s = (3 a x h^2)^(1/3)``; it crosses
    1/2 at ``z* = -0.4096``, so the half-height arrives ``|z*| s / c`` late (a > 0: the
    short waves lag) or early (a < 0).
    """
    from scipy.optimize import brentq

    if a == 0.0:
        return 0.0
    z_half = brentq(lambda z: _airy_tail(z) - 0.5, -3.0, 0.0, xtol=1e-14)
    s = (3.0 * abs(a) * x * h * h) ** (1.0 / 3.0)
    return math.copysign(-z_half * s / c, a)


def airy_front(x: np.ndarray, h: float, t: float, c: float, a: float) -> np.ndarray:
    """Tension change over the step height near the front, Airy model, element averages.

    ``int_z^inf Ai(s) ds`` with ``z = (x - c t) / s``, ``s = (3 a c t h^2)^(1/3)`` (mirrored,
    ``z -> -z`` and ``1 - ...``, for a < 0), averaged over ``[x - h/2, x + h/2]`` by 8-point
    Gauss-Legendre: what element tensions are to be compared with.
    """
    xg, wg = np.polynomial.legendre.leggauss(8)
    s = (3.0 * abs(a) * c * t * h * h) ** (1.0 / 3.0)
    pts = np.asarray(x, float)[:, None] + 0.5 * h * xg[None, :]
    z = (pts - c * t) / s
    F = _airy_tail(z) if a > 0 else 1.0 - _airy_tail(-z)
    return (F * wg).sum(axis=1) / 2.0


def front_width(h: float, t: float, c: float, a: float) -> float:
    """Airy length ``(3 |a| c t h^2)^(1/3)`` (m) of the dispersed front at time t."""
    return (3.0 * abs(a) * c * t * h * h) ** (1.0 / 3.0)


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
    h, c = L / N, _wave_speed(cfg)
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


# ============================================================ 2. vehicle between spans


def vehicle_config(
    position: float, elements: int, *, mass: float | None = None, mass_matrix: str | None = None
) -> Config:
    """``data/examples/vehicle_between_spans.toml`` with the vehicle at ``position * L``
    from the left anchor, ``elements`` elements in each span, optionally another mass."""
    if not 0.0 < position < 1.0:
        raise ValueError(f"position = {position!r}: must be in (0, 1) (fraction of L)")
    cfg = _load(VEHICLE)
    L = sum(s.length for s in cfg.spans)
    b, a = cfg.spans
    spans = (
        dataclasses.replace(b, length=position * L, elements=elements),
        dataclasses.replace(a, length=(1.0 - position) * L, elements=elements),
    )
    cfg = dataclasses.replace(cfg, spans=spans)
    if mass is not None:
        cfg = _replace_body(cfg, "vehicle", mass=mass)
    if mass_matrix is not None:
        cfg = dataclasses.replace(cfg, mesh=dataclasses.replace(cfg.mesh, mass_matrix=mass_matrix))
    return cfg


def vehicle_frequency_exact(EA: float, mu: float, M: float, L1: float, L2: float) -> float:
    """Lowest axial frequency (Hz) of a mass M between two fixed-free spans L1, L2.

    Each span, fixed at its far end, vibrates as ``U sin(k s) / sin(k L_i)`` (s from the
    anchor, k = omega / c) and pulls the mass back with ``EA U k cot(k L_i)``:
    ``M omega^2 = EA k (cot k L1 + cot k L2)``.  ``cot k L1 + cot k L2 - M c^2 k / EA``
    falls monotonically from +inf at k = 0 to -inf at k = pi / max(L1, L2): one root there.
    """
    from scipy.optimize import brentq

    c = math.sqrt(EA / mu)

    def g(k: float) -> float:
        return 1.0 / math.tan(k * L1) + 1.0 / math.tan(k * L2) - M * c * c * k / EA

    k_max = math.pi / max(L1, L2)
    k = brentq(g, 1e-9 * k_max, k_max * (1.0 - 1e-13), xtol=1e-300, rtol=1e-15, maxiter=500)
    return k * c / (2.0 * math.pi)


def vehicle_frequency_massless(EA: float, M: float, L1: float, L2: float) -> float:
    """``omega^2 = EA (1/L1 + 1/L2) / M = EA L / (M L1 L2)``, in Hz."""
    return math.sqrt(EA * (L1 + L2) / (M * L1 * L2)) / (2.0 * math.pi)


@dataclass
class VehicleResult:
    positions: np.ndarray  # (P,) L1 / L
    meshes: np.ndarray  # (K,) elements per span
    exact: np.ndarray  # (P,) Hz, cable mass included
    massless: np.ndarray  # (P,) Hz
    ours: np.ndarray  # (P, K) Hz, CableModel.natural_frequencies(k=1)
    mass_matrix: str
    mu_L: float  # kg, cable mass of the two spans
    M: float  # kg

    @property
    def errors(self) -> np.ndarray:  # (P, K) relative to the exact (cable-mass) frequency
        return self.ours / self.exact[:, None] - 1.0

    @property
    def orders(self) -> np.ndarray:  # (P,) fitted order in h = L_i / N
        return np.array([fitted_order(1.0 / self.meshes, e) for e in self.errors])


def _props(cfg: Config) -> tuple[float, float, float, float]:
    M = next(b.mass for b in cfg.bodies if b.kind == "mass")
    return cfg.cable.EA, cfg.cable.mu, M, sum(s.length for s in cfg.spans)


def vehicle_frequencies(
    positions: Sequence[float],
    meshes: Sequence[int],
    *,
    mass_matrix: str = "lumped",
    tick: Callable[[], None] | None = None,
) -> VehicleResult:
    """Exact, massless and FE lowest frequency at each position, FE for each mesh."""
    from fem.cable_model import CableModel

    EA, mu, M, L = _props(vehicle_config(0.5, 2))
    P, K = len(positions), len(meshes)
    exact, massless, ours = np.zeros(P), np.zeros(P), np.zeros((P, K))
    for i, p in enumerate(positions):
        L1, L2 = p * L, (1.0 - p) * L
        exact[i] = vehicle_frequency_exact(EA, mu, M, L1, L2)
        massless[i] = vehicle_frequency_massless(EA, M, L1, L2)
        for j, n in enumerate(meshes):
            model = CableModel(vehicle_config(p, n, mass_matrix=mass_matrix))
            ours[i, j] = model.natural_frequencies(k=1)[0]
        if tick is not None:
            tick()
    return VehicleResult(
        np.asarray(positions, float),
        np.asarray(meshes),
        exact,
        massless,
        ours,
        mass_matrix,
        mu * L,
        M,
    )


@dataclass
class MassLimit:
    """The massless formula as the limit: (f0 / f - 1) against mu L / M."""

    position: float
    ratios: np.ndarray  # (R,) mu L / M
    exact: np.ndarray  # (R,) f0 / f_exact - 1
    ours: np.ndarray  # (R,) f0 / f_FE - 1 at the finest mesh
    elements: int

    @property
    def coefficient(self) -> np.ndarray:  # (f0 / f - 1) / (mu L / M), -> 1/6
        return self.exact / self.ratios

    @property
    def coefficient_ours(self) -> np.ndarray:
        return self.ours / self.ratios


def vehicle_mass_limit(
    ratios: Sequence[float], *, position: float = 0.3, elements: int = 64
) -> MassLimit:
    """Vary the vehicle mass so that mu L / M takes each value of ``ratios``.

    For k L small, ``cot x = 1/x - x/3``: ``omega^2 (M + mu (L1 + L2) / 3) = EA L/(L1 L2)``,
    so ``f0 / f - 1 = mu L / (6 M) + O((mu L / M)^2)``: each span adds a third of its mass.
    """
    from fem.cable_model import CableModel

    EA, mu, _, L = _props(vehicle_config(0.5, 2))
    L1, L2 = position * L, (1.0 - position) * L
    r = np.asarray(ratios, float)
    ex, fe = np.zeros(len(r)), np.zeros(len(r))
    for i, ratio in enumerate(r):
        M = mu * L / ratio
        f0 = vehicle_frequency_massless(EA, M, L1, L2)
        ex[i] = f0 / vehicle_frequency_exact(EA, mu, M, L1, L2) - 1.0
        f = CableModel(vehicle_config(position, elements, mass=M)).natural_frequencies(k=1)[0]
        fe[i] = f0 / f - 1.0
    return MassLimit(position, r, ex, fe, elements)


# ==================================================================== 3. tip-mass bar


class TipMassBar:
    """Exact solution of a fixed-free bar (E, rho, A, L) with a point mass m at x = L.

    Modes ``phi_n(x) = sin(beta_n x / L)`` with ``beta_n tan(beta_n) = rho A L / m`` (the
    tip condition ``EA u'(L) = m omega^2 u(L)``), ``omega_n = beta_n c / L``.  They are
    orthogonal in ``<f, g> = rho A int_0^L f g dx + m f(L) g(L)`` (the kinetic energy with
    the tip mass), modal mass ``M_n = <phi_n, phi_n>``.  A force F applied at t = 0 to the
    bar at rest and unstrained gives ``u = F x / EA - sum_n a_n phi_n(x) cos(omega_n t)``
    with ``a_n = <F x / EA, phi_n> / M_n = F phi_n(L) / (omega_n^2 M_n)`` (the second form
    from ``omega_n^2 <u, phi_n> = EA int u' phi_n' = F phi_n(L)`` for the static field).
    """

    def __init__(self, cfg: Config) -> None:
        c = cfg.cable
        self.E, self.rho, self.A = c.youngs_modulus, c.density, c.area
        self.L = cfg.spans[0].length
        self.m = next(b.mass for b in cfg.bodies if b.kind == "mass")
        self.c = math.sqrt(self.E / self.rho)
        self.ratio = self.rho * self.A * self.L / self.m

    def betas(self, n: int) -> np.ndarray:
        """The n lowest roots of beta tan(beta) = ratio, one in each (k pi, k pi + pi/2)."""
        from scipy.optimize import brentq

        def g(b: float) -> float:
            return b * math.tan(b) - self.ratio

        return np.array(
            [
                brentq(g, k * math.pi + 1e-14, (k + 0.5) * math.pi - 1e-12, xtol=1e-15, rtol=1e-15)
                for k in range(n)
            ]
        )

    def frequencies(self, n: int) -> np.ndarray:  # rad/s
        return self.betas(n) * self.c / self.L

    def modal_masses(self, b: np.ndarray) -> np.ndarray:  # kg
        return (
            self.rho * self.A * self.L * (0.5 - np.sin(2 * b) / (4 * b)) + self.m * np.sin(b) ** 2
        )

    def tip_step_response(self, t: np.ndarray, force: float, n_modes: int = 400) -> np.ndarray:
        """Tip displacement (m) at times t (s) under ``force`` (N) applied at t = 0.

        The static part is the exact ``F L / EA``; the modal terms fall as n^-4, so 400
        modes leave a truncation error ~1e-9 of it.
        """
        b = self.betas(n_modes)
        w = b * self.c / self.L
        coef = force * np.sin(b) ** 2 / (w**2 * self.modal_masses(b))
        return force * self.L / (self.E * self.A) - np.cos(np.outer(t, w)) @ coef

    def self_check(self, n: int = 12, force: float = -1.0) -> dict[str, float]:
        """Checks of the series by Gauss-Legendre quadrature of the inner product.

        Returns the largest off-diagonal of the normalised Gram matrix of the first n
        modes (orthogonality with the tip mass), the largest relative difference between
        the projection ``<F x / EA, phi_n> / M_n`` and ``F phi_n(L) / (omega_n^2 M_n)``, and
        ``|u_tip(0)|`` relative to ``F L / EA`` (the series must cancel the static part).
        """
        b = self.betas(n)
        xg, wg = np.polynomial.legendre.leggauss(200)
        x = 0.5 * self.L * (xg + 1.0)
        wq = 0.5 * self.L * wg
        phi = np.sin(np.outer(b, x) / self.L)  # (n, q)
        phiL = np.sin(b)
        G = self.rho * self.A * (phi * wq) @ phi.T + self.m * np.outer(phiL, phiL)
        d = np.sqrt(np.diag(G))
        Gn = G / np.outer(d, d)
        us = force * x / (self.E * self.A)
        proj = (
            self.rho * self.A * (phi * wq) @ us + self.m * phiL * force * self.L / (self.E * self.A)
        ) / np.diag(G)
        w = b * self.c / self.L
        closed = force * phiL / (w**2 * self.modal_masses(b))
        u0 = self.tip_step_response(np.array([0.0]), force)[0]
        return {
            "orthogonality": float(np.abs(Gn - np.eye(n)).max()),
            "projection": float(np.abs(proj / closed - 1.0).max()),
            "initial_tip": float(abs(u0) / (abs(force) * self.L / (self.E * self.A))),
        }


def tip_release_config(
    elements: int, dt: float, t_end: float, *, alpha: float = 0.0, mass_matrix: str | None = None
) -> Config:
    """``data/examples/tip_mass.toml`` released: the tip force holding T0 is set to 0."""
    extra = [] if mass_matrix is None else [f'mesh.mass_matrix="{mass_matrix}"']
    cfg = _load(
        TIP_MASS,
        f"mesh.elements_per_span={elements}",
        f"solver.dt={float(dt)!r}",
        f"solver.t_end={float(t_end)!r}",
        f"solver.alpha={float(alpha)!r}",
        f"solver.newton_tol={float(NEWTON_TOL)!r}",
        "output.every=1",
        'output.fields="spans"',
        "output.energy_audit=false",
        *extra,
    )
    tip = next(b for b in cfg.bodies if b.kind == "mass")
    return _replace_body(cfg, tip.name, force=0.0)


def semi_discrete_tip(cfg: Config, t: np.ndarray) -> np.ndarray:
    """Tip displacement (m) of the FE system integrated exactly in time.

    The system is linear (fixed ends, no viscosity): ``M q'' + K q = f``; with the
    M-orthonormal modes of (K, M), ``q(t) = q_s + sum_j phi_j (phi_j^T M (q0 - q_s))
    cos(w_j t)``.  Against the modal series this is the spatial error alone; against
    an HHT run, the temporal error alone.
    """
    import scipy.linalg as sla

    from fem.cable_model import CableModel

    model = CableModel(cfg)
    q0 = np.zeros(model.ndof)
    ev = model.evaluate(0.0, q0, q0)
    K, M = ev.K.toarray(), model.mass_matrix(q0).toarray()
    qs = np.linalg.solve(K, ev.f_ext - ev.f_int)
    lam, Phi = sla.eigh(K, M)
    amp = Phi.T @ (M @ (q0 - qs))
    tip = next(b for b in cfg.bodies if b.kind == "mass").name
    i = model.body_dof[tip]["x"]
    return qs[i] + np.cos(np.outer(t, np.sqrt(lam))) @ (Phi[i] * amp)


@dataclass
class TipResult:
    meshes: np.ndarray  # (K,) elements, HHT runs
    modal_meshes: np.ndarray  # (J,) elements, semi-discrete solutions
    dt: float  # s
    static: float  # m, |T0 L / EA|, the error scale
    time: np.ndarray  # (n,) s
    exact: np.ndarray  # (n,) m, modal series
    ours: np.ndarray  # (K, n) m, HHT runs
    error: np.ndarray  # (K,) rms_t |u - u_series| / static
    error_max: np.ndarray  # (K,) max_t |u - u_series| / static
    error_semi: np.ndarray  # (J,) rms error of the semi-discrete solutions (space only)
    checks: dict[str, float]
    mass_matrix: str

    @property
    def order(self) -> float:
        return fitted_order(1.0 / self.meshes, self.error)

    @property
    def order_semi(self) -> float:
        return fitted_order(1.0 / self.modal_meshes, self.error_semi)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def tip_release(
    meshes: Sequence[int],
    modal_meshes: Sequence[int],
    *,
    dt: float = 2.5e-5,
    t_end: float = 0.1,
    mass_matrix: str = "lumped",
    tick: Callable[[], None] | None = None,
) -> TipResult:
    """Tip displacement after release against the modal series, for each mesh.

    The error measure is the rms over the time window, relative to ``T0 L / EA``.  The
    maximum over time is recorded too but converges as ``h^2 log N`` (mode n's phase
    error ~ n^3 h^2 times its amplitude ~ n^-4: the coherent sum over n grows like
    log N), which blurs the observed order; the rms sums squares and has no log.
    """
    from studies.run import run as run_one

    cfg0 = tip_release_config(meshes[0], dt, t_end, mass_matrix=mass_matrix)
    bar = TipMassBar(cfg0)
    T0 = cfg0.cable.pretension
    static = T0 * bar.L / (bar.E * bar.A)
    ours, time = [], None
    for n in meshes:
        res = run_one(tip_release_config(n, dt, t_end, mass_matrix=mass_matrix))
        time = res.time
        ours.append(res.data["tip/position"])
        if tick is not None:
            tick()
    exact = bar.tip_step_response(time, -T0)
    err = [_rms(u - exact) / static for u in ours]
    err_max = [np.abs(u - exact).max() / static for u in ours]
    err_semi = []
    for n in modal_meshes:
        u = semi_discrete_tip(tip_release_config(n, dt, t_end, mass_matrix=mass_matrix), time)
        err_semi.append(_rms(u - exact) / static)
    return TipResult(
        np.asarray(meshes),
        np.asarray(modal_meshes),
        dt,
        static,
        time,
        exact,
        np.array(ours),
        np.array(err),
        np.array(err_max),
        np.array(err_semi),
        bar.self_check(),
        mass_matrix,
    )


# ============================================================== 4. temporal order


@dataclass
class OrderResult:
    problem: str  # "tip_mass" or "towing_loop"
    alpha: float
    dts: np.ndarray  # (K,) s
    error: np.ndarray  # (K,) tip: vs exact-in-time; loop: vs Richardson extrapolation
    differences: np.ndarray  # (K - 1,) |Q(dt_k) - Q(dt_k+1)|, for Richardson
    quantity: str
    unit: str

    @property
    def order(self) -> float:
        """Fitted order: of the errors (tip mass) or of successive differences (loop)."""
        if self.problem == "tip_mass":
            return fitted_order(self.dts, self.error)
        return fitted_order(self.dts[:-1], self.differences)


def tip_temporal_order(
    alpha: float,
    dts: Sequence[float],
    *,
    elements: int = 16,
    t_end: float = 0.1,
    tick: Callable[[], None] | None = None,
) -> OrderResult:
    """HHT error of the released tip-mass bar against its exact-in-time FE solution."""
    from studies.run import run as run_one

    err = []
    for dt in dts:
        cfg = tip_release_config(elements, dt, t_end, alpha=alpha)
        res = run_one(cfg)
        exact = semi_discrete_tip(cfg, res.time)
        err.append(_rms(res.data["tip/position"] - exact))
        if tick is not None:
            tick()
    return OrderResult(
        "tip_mass",
        alpha,
        np.asarray(dts, float),
        np.array(err),
        np.zeros(0),
        "rms tip displacement error",
        "m",
    )


def loop_temporal_order(
    alpha: float,
    dts: Sequence[float],
    *,
    elements: int = 8,
    t_end: float = 1.5,
    tick: Callable[[], None] | None = None,
) -> OrderResult:
    """Towing loop (data/paper.toml) over [0, t_end]: vehicle speed, Richardson in dt.

    ``dts`` must halve from one to the next; every run records at the coarsest step, so
    histories are compared at the same times.  The reference is the Richardson
    extrapolation of the two finest runs with order 2.
    """
    from studies.run import run as run_one

    dts = np.asarray(dts, float)
    if np.any(np.abs(dts[:-1] / dts[1:] - 2.0) > 1e-9):
        raise ValueError(f"dts = {dts.tolist()!r}: each step must be half the previous one")
    vs = []
    for dt in dts:
        every = int(round(dts[0] / dt))
        cfg = _load(
            PAPER,
            f"mesh.elements_per_span={elements}",
            f"solver.dt={float(dt)!r}",
            f"solver.t_end={float(t_end)!r}",
            f"solver.alpha={float(alpha)!r}",
            f"solver.newton_tol={float(NEWTON_TOL)!r}",
            "output.energy_audit=false",
            'output.fields="spans"',
            f"output.every={every}",
        )
        vs.append(run_one(cfg).data["vehicle/velocity"])
        if tick is not None:
            tick()
    diffs = np.array([np.abs(vs[k] - vs[k + 1]).max() for k in range(len(vs) - 1)])
    ref = vs[-1] + (vs[-1] - vs[-2]) / 3.0
    err = np.array([np.abs(v - ref).max() for v in vs])
    return OrderResult("towing_loop", alpha, dts, err, diffs, "max vehicle speed error", "m/s")


# ============================================================ 5. algorithmic damping


def hht_amplification(alpha: float, W: float) -> np.ndarray:
    """Closed-form HHT amplification matrix of ``x'' + w^2 x = 0`` at ``W = w dt``.

    State ``(q, dt v, dt^2 a)``; from ``a1 + (1 + alpha) W^2 q1 - alpha W^2 q0 = 0`` (dt = 1
    units) with the Newmark updates ``q1 = q0 + v0 + (1/2 - beta) a0 + beta a1``,
    ``v1 = v0 + (1 - gamma) a0 + gamma a1``.
    """
    g, b = 0.5 - alpha, 0.25 * (1.0 - alpha) ** 2
    W2 = W * W
    A = np.zeros((3, 3))
    for k in range(3):
        q0, v0, a0 = np.eye(3)[k]
        a1 = (-(1.0 + alpha) * W2 * (q0 + v0 + (0.5 - b) * a0) + alpha * W2 * q0) / (
            1.0 + (1.0 + alpha) * b * W2
        )
        A[:, k] = (q0 + v0 + (0.5 - b) * a0 + b * a1, v0 + (1.0 - g) * a0 + g * a1, a1)
    return A


def spectral_radius(alpha: float, W: float | np.ndarray) -> np.ndarray:
    """Largest |eigenvalue| of :func:`hht_amplification` at each W."""
    W = np.atleast_1d(np.asarray(W, float))
    return np.array([np.abs(np.linalg.eigvals(hht_amplification(alpha, w))).max() for w in W])


@dataclass
class DampingResult:
    alpha: float
    omega_dt: np.ndarray  # (n,) w_j dt of every mode and every dt
    measured: np.ndarray  # (n,) spectral radius fitted to the simulated modal trajectory
    closed: np.ndarray  # (n,) closed form at w_j dt
    dts: np.ndarray
    elements: int

    @property
    def rho_inf(self) -> float:
        return (1.0 + self.alpha) / (1.0 - self.alpha)

    @property
    def top(self) -> tuple[float, float]:
        """(w dt, measured radius) of the highest mode at the largest dt."""
        i = int(np.argmax(self.omega_dt))
        return float(self.omega_dt[i]), float(self.measured[i])


def _fit_radius(X: np.ndarray) -> float:
    """Spectral radius of the 3 x 3 matrix A with X[:, n + 1] = A X[:, n] (least squares)."""
    s = np.abs(X).max(axis=1, keepdims=True)
    s[s == 0] = 1.0
    Y = X / s  # row scaling (a similarity), for the conditioning of the fit
    A = np.linalg.lstsq(Y[:, :-1].T, Y[:, 1:].T, rcond=None)[0].T
    return float(np.abs(np.linalg.eigvals(A)).max())


def string_damping(
    alpha: float, dts: Sequence[float], *, elements: int = 64, steps: int = 16, seed: int = 1
) -> DampingResult:
    """Spectral radius of every mode of the fixed-fixed string under HHT-alpha.

    The string (``data/examples/fixed_fixed.toml``) starts from a random displacement, at
    rest, so that every mode is excited; each modal trajectory ``(y, dt y', dt^2 y'')``,
    ``y = phi^T M q`` with M-orthonormal modes, is fitted by a 3 x 3 amplification matrix.
    The system is linear with constant M and K, so the scheme acts on each mode alone.
    """
    import scipy.linalg as sla

    from fem.cable_model import CableModel
    from studies.run import make_stepper

    cfg = _load(
        FIXED_FIXED,
        f"mesh.elements_per_span={elements}",
        f"solver.alpha={float(alpha)!r}",
        f"solver.newton_tol={float(NEWTON_TOL_STIFF)!r}",
    )
    model = CableModel(cfg)
    z = np.zeros(model.ndof)
    K = model.evaluate(0.0, z, z).K.toarray()
    M = model.mass_matrix(z).toarray()
    lam, Phi = sla.eigh(K, M)
    w = np.sqrt(lam)
    P = Phi.T @ M  # modal projection
    q0 = np.random.default_rng(seed).standard_normal(model.ndof) * 1e-3
    W, meas = [], []
    for dt in dts:
        stepper = make_stepper(cfg)
        s = stepper.start(model, 0.0, q0, z)
        traj = [np.stack([P @ s.q, dt * (P @ s.v), dt * dt * (P @ s.a)])]
        for _ in range(steps):
            s = stepper.step(model, s, dt)
            traj.append(np.stack([P @ s.q, dt * (P @ s.v), dt * dt * (P @ s.a)]))
        X = np.stack(traj, axis=-1)  # (3, modes, steps + 1)
        W.append(w * dt)
        meas.append([_fit_radius(X[:, j, :]) for j in range(len(w))])
    W, meas = np.concatenate(W), np.concatenate(meas)
    return DampingResult(
        alpha, W, meas, spectral_radius(alpha, W), np.asarray(dts, float), elements
    )


# ======================================================================= the study


@dataclass(frozen=True, kw_only=True)
class VerificationConfig:
    """What the study runs (SI units); :meth:`quick` gives the short version."""

    out: str = "data/results/verification.h5"
    progress: bool = True
    # 1. wave transit
    wave_meshes: tuple[int, ...] = (128, 256, 512, 1024)  # elements, at wave_courant
    wave_courant: float = 0.5  # c dt / h of the mesh sweep
    wave_courants: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0)  # at wave_courant_mesh
    wave_courant_mesh: int = 512
    wave_alphas: tuple[float, ...] = (-0.05,)  # HHT runs at wave_courant_mesh, wave_courant
    wave_speed_step: float = 0.1  # m/s, surface speed of the pulley
    # 2. vehicle between two spans
    vehicle_positions: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
    vehicle_meshes: tuple[int, ...] = (2, 4, 8, 16, 32, 64)  # elements per span
    vehicle_mass_ratios: tuple[float, ...] = (1e-4, 1e-3, 7.3e-3, 0.03, 0.1, 0.3)  # mu L / M
    # 3. tip-mass release
    tip_meshes: tuple[int, ...] = (4, 8, 16, 32)  # HHT runs at tip_dt
    tip_modal_meshes: tuple[int, ...] = (4, 8, 16, 32, 64, 128)  # exact in time
    tip_dt: float = 2.5e-5  # s
    tip_t_end: float = 0.1  # s, 2.4 periods of the lowest mode
    tip_mass_matrices: tuple[str, ...] = ("lumped", "consistent")
    # 4. temporal order
    order_alphas: tuple[float, ...] = (0.0, -0.1)
    tip_order_dts: tuple[float, ...] = (4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5)  # s
    tip_order_mesh: int = 16
    loop_dts: tuple[float, ...] = (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)  # s, halving
    loop_t_end: float = 1.5  # s: the ramp, with ten remeshes of span b
    loop_mesh: int = 8
    # 5. algorithmic damping
    damping_alphas: tuple[float, ...] = (0.0, -0.05, -0.1, -0.2, -0.3, -1.0 / 3.0)
    damping_dts: tuple[float, ...] = (1e-4, 1e-2, 0.5)  # s: w dt from 0.04 to 1e4
    damping_mesh: int = 64
    damping_steps: int = 16

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {allowed}")

        check(
            len(self.wave_meshes) >= 2 and min(self.wave_meshes) >= 16,
            "wave_meshes",
            "at least two meshes of >= 16 elements",
        )
        check(0.0 < self.wave_courant <= 4.0, "wave_courant", "in (0, 4]")
        check(all(0.0 < c <= 4.0 for c in self.wave_courants), "wave_courants", "in (0, 4]")
        check(self.wave_speed_step > 0.0, "wave_speed_step", "> 0 m/s")
        check(
            all(0.0 < p < 1.0 for p in self.vehicle_positions),
            "vehicle_positions",
            "fractions of the tank length in (0, 1)",
        )
        check(
            len(self.vehicle_meshes) >= 2 and min(self.vehicle_meshes) >= 2,
            "vehicle_meshes",
            "at least two meshes of >= 2 elements",
        )
        check(all(r > 0.0 for r in self.vehicle_mass_ratios), "vehicle_mass_ratios", "> 0")
        check(
            len(self.tip_meshes) >= 2 and min(self.tip_meshes) >= 2,
            "tip_meshes",
            "at least two meshes of >= 2 elements",
        )
        check(
            len(self.tip_modal_meshes) >= 2 and min(self.tip_modal_meshes) >= 2,
            "tip_modal_meshes",
            "at least two meshes of >= 2 elements",
        )
        check(0.0 < self.tip_dt < self.tip_t_end, "tip_dt", "in (0, tip_t_end)")
        for name in ("wave_alphas", "order_alphas", "damping_alphas"):
            check(
                all(-1.0 / 3.0 - 1e-12 <= a <= 0.0 for a in getattr(self, name)),
                name,
                "HHT alphas in [-1/3, 0]",
            )
        check(len(self.tip_order_dts) >= 2, "tip_order_dts", "at least two steps")
        check(len(self.loop_dts) >= 3, "loop_dts", "at least three halving steps")
        check(self.damping_steps >= 6, "damping_steps", ">= 6 (a 3 x 3 fit needs them)")

    @classmethod
    def quick(cls, **kw) -> VerificationConfig:
        """Smaller meshes, fewer runs: the same checks in about a fifth of the time."""
        q = dict(
            wave_meshes=(64, 128, 256),
            wave_courants=(0.25, 0.5, 1.0),
            wave_courant_mesh=256,
            vehicle_positions=(0.1, 0.3, 0.5, 0.7, 0.9),
            vehicle_meshes=(2, 4, 8, 16, 32),
            vehicle_mass_ratios=(1e-3, 7.3e-3, 0.1),
            tip_meshes=(4, 8, 16),
            tip_modal_meshes=(4, 8, 16, 32, 64),
            tip_dt=5e-5,
            tip_t_end=0.05,
            tip_mass_matrices=("lumped",),
            tip_order_dts=(4e-4, 2e-4, 1e-4, 5e-5),
            loop_dts=(4e-3, 2e-3, 1e-3, 5e-4),
            loop_t_end=0.5,
            damping_alphas=(0.0, -0.1, -0.3, -1.0 / 3.0),
            damping_mesh=32,
        )
        return cls(**(q | kw))

    def n_tasks(self) -> int:
        return (
            len(self.wave_meshes)
            + len(self.wave_courants)
            + len(self.wave_alphas)
            + 1
            + len(self.vehicle_positions)
            + 1
            + len(self.tip_meshes) * len(self.tip_mass_matrices)
            + len(self.order_alphas) * (len(self.tip_order_dts) + len(self.loop_dts))
            + len(self.damping_alphas)
        )


@dataclass
class Row:
    """One line of the table: a quantity, its exact value, ours, the error and its order."""

    problem: str
    quantity: str
    exact: float
    ours: float
    error: float  # relative if `relative`, else absolute in `unit`
    relative: bool = True
    order: float = float("nan")  # observed
    expected: float = float("nan")  # expected order
    unit: str = ""


@dataclass
class VerificationResult:
    rows: list[Row]
    wave: list[WaveRun] = field(default_factory=list)
    wave_courant_runs: list[WaveRun] = field(default_factory=list)
    wave_alpha_runs: list[WaveRun] = field(default_factory=list)
    wave_payout: WaveRun | None = None
    vehicle: VehicleResult | None = None
    mass_limit: MassLimit | None = None
    tips: list[TipResult] = field(default_factory=list)
    orders: list[OrderResult] = field(default_factory=list)
    damping: list[DampingResult] = field(default_factory=list)
    wall: dict[str, float] = field(default_factory=dict)


def _rel(ours: float, exact: float) -> float:
    return ours / exact - 1.0


def _wave_rows(runs: list[WaveRun], cruns: list[WaveRun], payout: WaveRun) -> list[Row]:
    fine = runs[-1]
    h = np.array([r.h for r in runs])
    rows = [
        Row(
            "1 wave",
            f"step height [N], N={fine.elements} (plateau mean)",
            fine.step_exact,
            fine.plateau,
            _rel(fine.plateau, fine.step_exact),
            unit="N",
        ),
        Row(
            "1 wave",
            f"step height [N], pay-out (wrap +1), N={payout.elements}",
            payout.step_exact,
            payout.plateau,
            _rel(payout.plateau, payout.step_exact),
            unit="N",
        ),
        Row(
            "1 wave",
            f"arrival at L/2 [s], N={fine.elements}, C={fine.courant:g}",
            0.5 * fine.length / fine.c,
            fine.arrival_mid,
            fine.delay,
            relative=False,
            order=fitted_order(h, [r.delay for r in runs]),
            expected=2.0 / 3.0,
            unit="s",
        ),
    ]
    for r in runs:
        rows.append(
            Row(
                "1 wave",
                f"arrival delay vs Airy front [s], N={r.elements}, C={r.courant:g}",
                r.delay_predicted,
                r.delay,
                _rel(r.delay, r.delay_predicted),
                unit="s",
            )
        )
    seen = {(r.elements, r.courant, r.alpha) for r in runs}
    for r in cruns:
        if (r.elements, r.courant, r.alpha) in seen:
            continue
        tag = f", alpha={r.alpha:g}" if r.alpha else ""
        rows.append(
            Row(
                "1 wave",
                f"arrival delay vs Airy front [s], N={r.elements}, C={r.courant:g}{tag}",
                r.delay_predicted,
                r.delay,
                _rel(r.delay, r.delay_predicted),
                unit="s",
            )
        )
    rows.append(
        Row(
            "1 wave",
            f"L1 profile error / step [m], N={fine.elements}",
            0.0,
            fine.l1,
            fine.l1,
            relative=False,
            order=fitted_order(h, [r.l1 for r in runs]),
            expected=0.5,
            unit="m",
        )
    )
    rows.append(
        Row(
            "1 wave",
            f"L1 error / step near the front vs Airy model [m], N={fine.elements}",
            fine.l1_front_airy,
            fine.l1_front,
            _rel(fine.l1_front, fine.l1_front_airy),
            order=fitted_order(h, [r.l1_front for r in runs]),
            expected=2.0 / 3.0,
            unit="m",
        )
    )
    return rows


def _vehicle_rows(v: VehicleResult, ml: MassLimit) -> list[Row]:
    rows = []
    for i, p in enumerate(v.positions):
        rows.append(
            Row(
                "2 vehicle",
                f"f1 [Hz], L1/L={p:.1f}, N={v.meshes[-1]}/span",
                v.exact[i],
                v.ours[i, -1],
                v.errors[i, -1],
                order=v.orders[i],
                expected=2.0,
                unit="Hz",
            )
        )
    i = int(np.argmin(np.abs(v.positions - 0.5)))
    rows.append(
        Row(
            "2 vehicle",
            f"massless f0 [Hz] vs exact, L1/L={v.positions[i]:.1f}",
            v.exact[i],
            v.massless[i],
            _rel(v.massless[i], v.exact[i]),
            unit="Hz",
        )
    )
    k = int(np.argmin(ml.ratios))
    rows.append(
        Row(
            "2 vehicle",
            f"(f0/f - 1) M/(mu L), mu L/M={ml.ratios[k]:.0e}, exact",
            1.0 / 6.0,
            ml.coefficient[k],
            _rel(ml.coefficient[k], 1.0 / 6.0),
            order=fitted_order(ml.ratios, ml.coefficient - 1.0 / 6.0),
            expected=1.0,
        )
    )
    rows.append(
        Row(
            "2 vehicle",
            f"(f0/f - 1) M/(mu L), mu L/M={ml.ratios[k]:.0e}, N={ml.elements}",
            1.0 / 6.0,
            ml.coefficient_ours[k],
            _rel(ml.coefficient_ours[k], 1.0 / 6.0),
        )
    )
    return rows


def _tip_rows(tips: list[TipResult]) -> list[Row]:
    rows = []
    for t in tips:
        rows += [
            Row(
                "3 tip mass",
                f"rms |u_tip - series| / (T0 L/EA), {t.mass_matrix}, N={t.meshes[-1]}, dt={t.dt:g}",
                0.0,
                t.error[-1],
                t.error[-1],
                relative=False,
                order=t.order,
                expected=2.0,
            ),
            Row(
                "3 tip mass",
                f"  max over t, same runs, N={t.meshes[-1]}",
                0.0,
                t.error_max[-1],
                t.error_max[-1],
                relative=False,
                order=fitted_order(1.0 / t.meshes, t.error_max),
                expected=2.0,
            ),
            Row(
                "3 tip mass",
                f"  rms, exact in time (space error only), N={t.modal_meshes[-1]}",
                0.0,
                t.error_semi[-1],
                t.error_semi[-1],
                relative=False,
                order=t.order_semi,
                expected=2.0,
            ),
        ]
    t = tips[0]
    rows += [
        Row(
            "3 tip mass",
            "series: u_tip(0) / (T0 L/EA), 400 modes",
            0.0,
            t.checks["initial_tip"],
            t.checks["initial_tip"],
            relative=False,
        ),
        Row(
            "3 tip mass",
            "series: mode orthogonality with tip mass (12 modes)",
            0.0,
            t.checks["orthogonality"],
            t.checks["orthogonality"],
            relative=False,
        ),
        Row(
            "3 tip mass",
            "series: projection of F x/EA on phi_n vs F phi_n(L)/(w_n^2 M_n), 12 modes",
            0.0,
            t.checks["projection"],
            t.checks["projection"],
            relative=False,
        ),
    ]
    return rows


def _order_rows(results: list[OrderResult]) -> list[Row]:
    rows = []
    for o in results:
        what = (
            "tip mass, vs exact-in-time FE"
            if o.problem == "tip_mass"
            else "towing loop, Richardson"
        )
        rows.append(
            Row(
                "4 time order",
                f"{what}, alpha={o.alpha:g}, dt={o.dts[-1]:g} [{o.unit}]",
                0.0,
                o.error[-1],
                o.error[-1],
                relative=False,
                order=o.order,
                expected=2.0,
                unit=o.unit,
            )
        )
    return rows


def _damping_rows(results: list[DampingResult]) -> list[Row]:
    rows = []
    for d in results:
        W, rho = d.top
        rows.append(
            Row(
                "5 damping",
                f"rho, highest mode, w dt={W:.3g}, alpha={d.alpha:.3g}",
                d.rho_inf,
                rho,
                _rel(rho, d.rho_inf),
            )
        )
    worst = max(float(np.abs(d.measured / d.closed - 1.0).max()) for d in results)
    rows.append(
        Row(
            "5 damping",
            "max |rho_fit / rho_closed(w dt) - 1|, all modes, dt, alpha",
            0.0,
            worst,
            worst,
            relative=False,
        )
    )
    return rows


def run(vc: VerificationConfig) -> VerificationResult:
    """Run the five problems, write ``vc.out`` (rewritten whole) and return the results."""
    out = Path(vc.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()  # a study file is rewritten whole, never appended to
    bar = None
    if vc.progress:
        from tqdm import tqdm

        bar = tqdm(total=vc.n_tasks(), desc="verification", unit="run", disable=None)

    def tick() -> None:
        if bar is not None:
            bar.update(1)

    def stage(name: str) -> None:
        if bar is not None:
            bar.set_postfix_str(name)

    res = VerificationResult(rows=[])
    t0 = _time.perf_counter()
    try:
        stage("wave transit")
        for n in vc.wave_meshes:
            res.wave.append(wave_transit(n, vc.wave_courant, speed_step=vc.wave_speed_step))
            tick()
        for cr in vc.wave_courants:
            if cr == vc.wave_courant and vc.wave_courant_mesh in vc.wave_meshes:
                res.wave_courant_runs.append(res.wave[vc.wave_meshes.index(vc.wave_courant_mesh)])
            else:
                res.wave_courant_runs.append(
                    wave_transit(vc.wave_courant_mesh, cr, speed_step=vc.wave_speed_step)
                )
            tick()
        for a in vc.wave_alphas:
            res.wave_alpha_runs.append(
                wave_transit(
                    vc.wave_courant_mesh, vc.wave_courant, alpha=a, speed_step=vc.wave_speed_step
                )
            )
            tick()
        res.wave_payout = wave_transit(
            vc.wave_meshes[0], vc.wave_courant, wrap=+1, speed_step=vc.wave_speed_step
        )
        tick()
        res.rows += _wave_rows(
            res.wave, res.wave_courant_runs + res.wave_alpha_runs, res.wave_payout
        )
        res.wall["wave"] = _time.perf_counter() - t0

        t1 = _time.perf_counter()
        stage("vehicle frequencies")
        res.vehicle = vehicle_frequencies(vc.vehicle_positions, vc.vehicle_meshes, tick=tick)
        res.mass_limit = vehicle_mass_limit(vc.vehicle_mass_ratios, elements=vc.vehicle_meshes[-1])
        tick()
        res.rows += _vehicle_rows(res.vehicle, res.mass_limit)
        res.wall["vehicle"] = _time.perf_counter() - t1

        t1 = _time.perf_counter()
        stage("tip-mass release")
        for mm in vc.tip_mass_matrices:
            res.tips.append(
                tip_release(
                    vc.tip_meshes,
                    vc.tip_modal_meshes,
                    dt=vc.tip_dt,
                    t_end=vc.tip_t_end,
                    mass_matrix=mm,
                    tick=tick,
                )
            )
        res.rows += _tip_rows(res.tips)
        res.wall["tip"] = _time.perf_counter() - t1

        t1 = _time.perf_counter()
        stage("temporal order")
        for a in vc.order_alphas:
            res.orders.append(
                tip_temporal_order(
                    a, vc.tip_order_dts, elements=vc.tip_order_mesh, t_end=vc.tip_t_end, tick=tick
                )
            )
        for a in vc.order_alphas:
            res.orders.append(
                loop_temporal_order(
                    a, vc.loop_dts, elements=vc.loop_mesh, t_end=vc.loop_t_end, tick=tick
                )
            )
        res.rows += _order_rows(res.orders)
        res.wall["order"] = _time.perf_counter() - t1

        t1 = _time.perf_counter()
        stage("algorithmic damping")
        for a in vc.damping_alphas:
            res.damping.append(
                string_damping(a, vc.damping_dts, elements=vc.damping_mesh, steps=vc.damping_steps)
            )
            tick()
        res.rows += _damping_rows(res.damping)
        res.wall["damping"] = _time.perf_counter() - t1
        res.wall["total"] = _time.perf_counter() - t0
    finally:
        if bar is not None:
            bar.close()
    _write(out, vc, res)
    return res


# ------------------------------------------------------------------------------ HDF5


def _ds(g, name: str, data, units: str, description: str):
    ds = g.create_dataset(name, data=np.asarray(data))
    ds.attrs["units"] = units
    ds.attrs["description"] = description
    return ds


def _write(path: Path, vc: VerificationConfig, res: VerificationResult) -> None:
    """Layout: docs/verification.md (section 'Output')."""
    import h5py

    from studies.results import provenance

    with h5py.File(path, "w") as f:
        f.attrs.update(provenance())
        f.attrs["study"] = "studies.verification"
        f.attrs["config"] = json.dumps(dataclasses.asdict(vc))
        f.attrs["wall_time"] = json.dumps(res.wall)

        g = f.create_group("wave")
        g.attrs["description"] = (
            "velocity step at a pulley (wave.toml): tension change "
            "T - T0 against the d'Alembert step"
        )
        for label, runs in (
            ("mesh", res.wave),
            ("courant", res.wave_courant_runs),
            ("alpha", res.wave_alpha_runs),
            ("payout", [res.wave_payout]),
        ):
            for r in runs:
                name = f"{label}/N{r.elements:04d}_C{r.courant:g}"
                if label == "alpha":
                    name += f"_alpha{r.alpha:g}"
                s = g.create_group(name)
                s.attrs.update(
                    config=r.config_text,
                    elements=r.elements,
                    courant=r.courant,
                    alpha=r.alpha,
                    dt=r.dt,
                    h=r.h,
                    c=r.c,
                    step_exact=r.step_exact,
                    plateau=r.plateau,
                    arrival_mid=r.arrival_mid,
                    delay=r.delay,
                    delay_predicted=r.delay_predicted,
                    l1=r.l1,
                    l1_front=r.l1_front,
                    l1_front_airy=r.l1_front_airy,
                    dispersion=r.dispersion,
                    t_end=r.t_end,
                    wall_time=r.wall,
                )
                t = _ds(s, "time", r.time, "s", "output times")
                t.make_scale("time")
                _ds(s, "x", r.x, "m", "element centres (reference coordinate from the pulley)")
                _ds(s, "arrival", r.arrival, "s", "half-step crossing time per element")
                _ds(s, "profile", r.profile, "N", "tension change per element at t_end")
                _ds(s, "stations", r.stations, "m", "element centres near 0.25 L, 0.5 L, 0.7 L")
                h = _ds(s, "history", r.history, "N", "tension change at the stations")
                h.dims[0].attach_scale(t)

        v, ml = res.vehicle, res.mass_limit
        g = f.create_group("vehicle")
        g.attrs.update(
            description="lowest frequency of a mass between two held spans",
            mass_matrix=v.mass_matrix,
            mu_L=v.mu_L,
            M=v.M,
        )
        _ds(g, "positions", v.positions, "1", "L1 / L")
        _ds(g, "elements_per_span", v.meshes, "1", "FE meshes")
        _ds(g, "exact", v.exact, "Hz", "root of M w^2 = EA k (cot k L1 + cot k L2)")
        _ds(g, "massless", v.massless, "Hz", "sqrt(EA L / (M L1 L2)) / 2 pi")
        _ds(g, "ours", v.ours, "Hz", "CableModel.natural_frequencies(k=1), (position, mesh)")
        _ds(g, "observed_order", v.orders, "1", "fitted order in h per position")
        m = g.create_group("mass_limit")
        m.attrs.update(position=ml.position, elements=ml.elements)
        _ds(m, "mu_L_over_M", ml.ratios, "1", "cable mass over vehicle mass")
        _ds(m, "exact", ml.exact, "1", "f0 / f_exact - 1")
        _ds(m, "ours", ml.ours, "1", "f0 / f_FE - 1")

        g = f.create_group("tip_release")
        g.attrs["description"] = "tip-mass bar released from pretension vs modal series"
        for t in res.tips:
            s = g.create_group(t.mass_matrix)
            s.attrs.update(
                dt=t.dt,
                static=t.static,
                mass_matrix=t.mass_matrix,
                **{f"check_{k}": val for k, val in t.checks.items()},
            )
            ts = _ds(s, "time", t.time, "s", "output times")
            ts.make_scale("time")
            _ds(s, "exact", t.exact, "m", "tip displacement, modal series").dims[0].attach_scale(ts)
            _ds(s, "ours", t.ours, "m", "tip displacement per mesh (mesh, time)").dims[
                1
            ].attach_scale(ts)
            _ds(s, "elements", t.meshes, "1", "meshes of the HHT runs")
            _ds(s, "error", t.error, "1", "rms_t |u - series| / (T0 L / EA)")
            _ds(s, "error_max", t.error_max, "1", "max_t |u - series| / (T0 L / EA)")
            _ds(s, "modal_elements", t.modal_meshes, "1", "meshes of the exact-in-time solutions")
            _ds(s, "error_semi_discrete", t.error_semi, "1", "rms_t |u - series| / (T0 L / EA)")

        g = f.create_group("temporal_order")
        for o in res.orders:
            s = g.create_group(f"{o.problem}_alpha{o.alpha:g}")
            s.attrs.update(alpha=o.alpha, quantity=o.quantity, observed_order=o.order)
            _ds(s, "dt", o.dts, "s", "time steps")
            _ds(s, "error", o.error, o.unit, o.quantity)
            _ds(s, "differences", o.differences, o.unit, "|Q(dt_k) - Q(dt_k+1)|")

        g = f.create_group("damping")
        for d in res.damping:
            s = g.create_group(f"alpha{d.alpha:.4f}")
            s.attrs.update(alpha=d.alpha, rho_inf=d.rho_inf, elements=d.elements)
            _ds(s, "dt", d.dts, "s", "time steps")
            _ds(s, "omega_dt", d.omega_dt, "1", "w_j dt of every mode and dt")
            _ds(s, "measured", d.measured, "1", "spectral radius fitted to the trajectory")
            _ds(s, "closed_form", d.closed, "1", "spectral radius of the amplification matrix")

        g = f.create_group("table")
        sdt = h5py.string_dtype()
        g.create_dataset("problem", data=[r.problem for r in res.rows], dtype=sdt)
        g.create_dataset("quantity", data=[r.quantity for r in res.rows], dtype=sdt)
        for k in ("exact", "ours", "error", "order", "expected"):
            g.create_dataset(k, data=np.array([getattr(r, k) for r in res.rows], float))
        g.create_dataset("relative", data=np.array([r.relative for r in res.rows]))
        g.create_dataset("unit", data=[r.unit for r in res.rows], dtype=sdt)
        g.attrs["description"] = (
            "error: relative where 'relative', else absolute in the "
            "quantity's unit; order: observed, expected beside it"
        )


# ----------------------------------------------------------------------------- table


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "-"
    return f"{x:.6g}" if 1e-3 <= abs(x) < 1e6 or x == 0 else f"{x:.4e}"


def table(rows: Sequence[Row]) -> str:
    """The printed table: problem, quantity, exact, ours, error, observed order."""
    head = ("problem", "quantity", "exact", "ours", "error", "order (expected)")
    body = []
    for r in rows:
        err = f"{r.error:+.2e}" + (" rel" if r.relative else "")
        order = (
            "-"
            if not np.isfinite(r.order)
            else (
                f"{r.order:.2f} ({r.expected:.3g})" if np.isfinite(r.expected) else f"{r.order:.2f}"
            )
        )
        body.append((r.problem, r.quantity, _fmt(r.exact), _fmt(r.ours), err, order))
    w = [max(len(x[i]) for x in [head, *body]) for i in range(6)]
    fmt = f"{{:<{w[0]}}}  {{:<{w[1]}}}  {{:>{w[2]}}}  {{:>{w[3]}}}  {{:>{w[4]}}}  {{:>{w[5]}}}"
    out = [fmt.format(*head), "  ".join("-" * x for x in w)]
    out += [fmt.format(*b) for b in body]
    return "\n".join(out)


def read_table(path: str | Path) -> list[Row]:
    """The table rows back from a study file (group ``table``)."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["table"]
        cols = {k: g[k][()] for k in g}
    return [
        Row(
            problem=cols["problem"][i].decode(),
            quantity=cols["quantity"][i].decode(),
            exact=float(cols["exact"][i]),
            ours=float(cols["ours"][i]),
            error=float(cols["error"][i]),
            relative=bool(cols["relative"][i]),
            order=float(cols["order"][i]),
            expected=float(cols["expected"][i]),
            unit=cols["unit"][i].decode(),
        )
        for i in range(len(cols["problem"]))
    ]


def markdown_table(rows: Sequence[Row]) -> str:
    """The table as Markdown (docs/verification.md)."""
    out = [
        "| problem | quantity | exact | ours | error | order (expected) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        err = f"{r.error:+.2e}" + (" rel" if r.relative else "")
        order = (
            ""
            if not np.isfinite(r.order)
            else (
                f"{r.order:.2f} ({r.expected:.3g})" if np.isfinite(r.expected) else f"{r.order:.2f}"
            )
        )
        q = r.quantity.replace("|", "\\|").strip()  # a bare | would split the cell
        out.append(f"| {r.problem} | {q} | {_fmt(r.exact)} | {_fmt(r.ours)} | {err} | {order} |")
    return "\n".join(out)


# ----------------------------------------------------------------------------- plots


def plot(path: str | Path, fig_dir: str | Path | None = None) -> list[Path]:
    """Figures from the study file ``path`` (not from memory): one PNG per problem."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig_dir = Path(fig_dir) if fig_dir is not None else path.parent
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs: list[Path] = []
    with h5py.File(path, "r") as f:
        # 1. wave transit
        g = f["wave"]
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
        mesh = sorted(g["mesh"], key=lambda k: g["mesh"][k].attrs["elements"])
        for k in mesh:
            s = g["mesh"][k]
            ax[0].plot(s["x"][()], s["profile"][()], lw=0.9, label=f"N = {s.attrs['elements']}")
        s = g["mesh"][mesh[-1]]
        c, dT, te = s.attrs["c"], s.attrs["step_exact"], s.attrs["t_end"]
        L = s.attrs["elements"] * s.attrs["h"]
        xe = np.linspace(0, L, 2001)
        ax[0].plot(xe, np.where(xe < c * te, dT, 0.0), "k--", lw=1.2, label="d'Alembert")
        xa = np.linspace(c * te - 6.0, c * te + 2.0, 400)
        ax[0].plot(
            xa,
            dT * airy_front(xa, s.attrs["h"], te, c, s.attrs["dispersion"]),
            "k:",
            lw=1.5,
            label=f"Airy model, N = {s.attrs['elements']}",
        )
        ax[0].set_xlim(c * te - 6.0, c * te + 2.0)
        ax[0].set_xlabel("distance from the pulley x [m]")
        ax[0].set_ylabel("T - T0 [N]")
        ax[0].set_title(
            f"tension front at t = {te * 1e3:.2f} ms (C = {s.attrs['courant']:g})", fontsize=10
        )
        ax[0].legend(fontsize=8)
        t = s["time"][()]
        for i, xs in enumerate(s["stations"][()]):
            ax[1].plot(t * 1e3, s["history"][:, i], lw=0.9, label=f"x = {xs:.1f} m")
            ax[1].axvline(xs / c * 1e3, color="k", ls=":", lw=0.8)
        ax[1].set_xlabel("t [ms]")
        ax[1].set_ylabel("T - T0 [N]")
        ax[1].set_title(
            f"tension at three stations, N = {s.attrs['elements']} (dotted: x / c)", fontsize=10
        )
        ax[1].legend(fontsize=8)
        h = np.array([g["mesh"][k].attrs["h"] for k in mesh])
        dl = np.array([g["mesh"][k].attrs["delay"] for k in mesh])
        pr = np.array([g["mesh"][k].attrs["delay_predicted"] for k in mesh])
        l1 = np.array([g["mesh"][k].attrs["l1"] for k in mesh])
        lf = np.array([g["mesh"][k].attrs["l1_front"] for k in mesh])
        lfa = np.array([g["mesh"][k].attrs["l1_front_airy"] for k in mesh])
        ax[2].loglog(
            h,
            np.abs(dl) * c,
            "o-",
            label=f"arrival delay at L/2, x c (slope {fitted_order(h, dl):.2f})",
        )
        ax[2].loglog(h, np.abs(pr) * c, "k--", lw=0.9, label="  Airy-front prediction")
        cr = g["courant"]
        for k in cr:
            ss = cr[k]
            ax[2].plot(ss.attrs["h"], abs(ss.attrs["delay"]) * c, "^", color="C3", ms=5)
            ax[2].plot(ss.attrs["h"], abs(ss.attrs["delay_predicted"]) * c, "_", color="k", ms=9)
        ax[2].plot(
            [],
            [],
            "^",
            color="C3",
            label="  the same at C = " + ", ".join(f"{cr[k].attrs['courant']:g}" for k in cr),
        )
        ax[2].loglog(
            h, l1, "s-", label=f"L1 error / step, whole span (slope {fitted_order(h, l1):.2f})"
        )
        ax[2].loglog(
            h,
            lf,
            "d-",
            label=f"L1 error / step, front +/- 4 widths (slope {fitted_order(h, lf):.2f})",
        )
        ax[2].loglog(h, lfa, "k:", lw=0.9, label="  Airy model")
        ax[2].set_xlabel("element length h [m]")
        ax[2].set_ylabel("m")
        ax[2].set_title(f"front errors vs h at C = {s.attrs['courant']:g}", fontsize=10)
        ax[2].set_ylim(top=ax[2].get_ylim()[1] * 40)  # room for the legend above the data
        ax[2].legend(fontsize=7, loc="upper left", ncol=1)
        p = fig_dir / "verification_wave.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        figs.append(p)

        # 2. vehicle
        g = f["vehicle"]
        pos, ex, m0, ours = (g[k][()] for k in ("positions", "exact", "massless", "ours"))
        N = g["elements_per_span"][()]
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
        ax[0].plot(pos, ex, "ko", mfc="none", ms=8, label="exact (cable mass)")
        ax[0].plot(pos, m0, "k+", ms=8, label="massless cable")
        ax[0].plot(pos, ours[:, 0], "x", color="C3", label=f"ours, N = {N[0]} per span")
        ax[0].plot(pos, ours[:, -1], ".", color="C0", label=f"ours, N = {N[-1]} per span")
        mu_l, M = g.attrs["mu_L"], g.attrs["M"]
        ax[0].set_xlabel("vehicle position L1 / L")
        ax[0].set_ylabel("lowest frequency [Hz]")
        ax[0].set_title(f"M = {M:g} kg, cable {mu_l:.2f} kg", fontsize=10)
        ax[0].legend(fontsize=8)
        err = np.abs(ours / ex[:, None] - 1.0)
        for i in range(len(pos)):
            ax[1].loglog(N, err[i], "o-", lw=0.8, ms=3, label=f"L1/L = {pos[i]:.1f}")
        ax[1].loglog(N, err[:, 0].max() * (N / N[0]) ** -2.0, "k:", label="slope -2")
        ax[1].set_xlabel("elements per span N")
        ax[1].set_ylabel("|f_N / f_exact - 1|")
        ax[1].set_title(f"convergence ({g.attrs['mass_matrix']} mass)", fontsize=10)
        ax[1].legend(fontsize=7, ncol=2)
        m = g["mass_limit"]
        r = m["mu_L_over_M"][()]
        ax[2].loglog(r, m["exact"][()], "ko-", mfc="none", label="exact: f0 / f - 1")
        ax[2].loglog(
            r,
            m["ours"][()],
            "x",
            color="C3",
            ms=8,
            label=f"ours (N = {m.attrs['elements']}): f0 / f - 1",
        )
        ax[2].loglog(r, r / 6.0, "k:", label="mu L / (6 M)")
        ax[2].set_xlabel("cable mass / vehicle mass, mu L / M")
        ax[2].set_ylabel("relative error of the massless formula")
        ax[2].set_title(f"massless limit (L1/L = {m.attrs['position']:g})", fontsize=10)
        ax[2].legend(fontsize=8)
        p = fig_dir / "verification_vehicle.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        figs.append(p)

        # 3. tip mass
        g = f["tip_release"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
        first = True
        for i, mm in enumerate(g):
            s = g[mm]
            t, ex, ours = s["time"][()], s["exact"][()], s["ours"][()]
            N, err = s["elements"][()], s["error"][()]
            if first:
                ax[0].plot(t * 1e3, ex * 1e3, "k-", lw=2.5, label="modal series (400 modes)")
                for j in (0, len(N) - 1):
                    ax[0].plot(
                        t * 1e3, ours[j] * 1e3, "--", lw=1.0, label=f"ours ({mm}), N = {N[j]}"
                    )
                first = False
            Ns, es = s["modal_elements"][()], s["error_semi_discrete"][()]
            col = f"C{i}"
            ax[1].loglog(
                N,
                err,
                "o-",
                color=col,
                label=f"{mm}, HHT dt = {s.attrs['dt']:g} s "
                f"(slope {-fitted_order(1.0 / N, err):.2f})",
            )
            ax[1].loglog(
                Ns,
                es,
                "s--",
                color=col,
                mfc="none",
                label=f"{mm}, exact in time (slope {-fitted_order(1.0 / Ns, es):.2f})",
            )
            ax[1].loglog(N, s["error_max"][()], "x:", color=col, label=f"{mm}, HHT, max over t")
        ax[1].loglog(Ns, es[0] * (Ns / Ns[0]) ** -2.0, "k:", label="slope -2")
        ax[0].set_xlabel("t [ms]")
        ax[0].set_ylabel("tip displacement [mm]")
        ax[0].set_title("tip-mass bar released from pretension", fontsize=10)
        ax[0].legend(fontsize=8)
        ax[1].set_xlabel("elements N")
        ax[1].set_ylabel("rms |u - series| / (T0 L / EA)")
        ax[1].set_title("error vs mesh", fontsize=10)
        ax[1].legend(fontsize=7)
        p = fig_dir / "verification_tip_mass.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        figs.append(p)

        # 4. temporal order
        g = f["temporal_order"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
        for k in sorted(g):
            s = g[k]
            dt, e = s["dt"][()], s["error"][()]
            a = ax[0] if k.startswith("tip") else ax[1]
            a.loglog(
                dt,
                e,
                "o-",
                label=f"alpha = {s.attrs['alpha']:g} (order {s.attrs['observed_order']:.2f})",
            )
            if not k.startswith("tip"):
                a.loglog(
                    dt[:-1],
                    s["differences"][()],
                    "x:",
                    color=a.lines[-1].get_color(),
                    label="  successive differences",
                )
        for a, title in (
            (ax[0], "tip-mass bar, vs exact-in-time FE solution"),
            (ax[1], "towing loop (paper.toml), vs Richardson extrapolation"),
        ):
            ys = a.lines[0].get_ydata()
            x0 = a.lines[0].get_xdata()
            a.loglog(x0, ys[0] * (x0 / x0[0]) ** 2, "k:", label="slope 2")
            a.set_xlabel("dt [s]")
            a.set_title(title, fontsize=10)
            a.legend(fontsize=8)
        ax[0].set_ylabel("rms tip displacement error [m]")
        ax[1].set_ylabel("max vehicle speed error [m/s]")
        p = fig_dir / "verification_time_order.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        figs.append(p)

        # 5. damping
        g = f["damping"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
        Wc = np.logspace(-2, 4.5, 400)
        for i, k in enumerate(sorted(g, key=lambda k: -g[k].attrs["alpha"])):
            s = g[k]
            al = s.attrs["alpha"]
            col = f"C{i}"
            ax[0].semilogx(Wc, spectral_radius(al, Wc), "-", color=col, lw=0.9)
            ax[0].semilogx(
                s["omega_dt"][()],
                s["measured"][()],
                ".",
                color=col,
                ms=4,
                label=f"alpha = {al:.3g}",
            )
            ax[0].axhline(s.attrs["rho_inf"], color=col, ls=":", lw=0.7)
            dev = np.abs(s["measured"][()] / s["closed_form"][()] - 1.0)
            ax[1].loglog(
                s["omega_dt"][()],
                np.maximum(dev, 1e-16),
                ".",
                color=col,
                ms=4,
                label=f"alpha = {al:.3g}",
            )
        ax[0].set_xlabel("omega dt")
        ax[0].set_ylabel("spectral radius")
        ax[0].set_title(
            "every mode of the string: fitted (dots), closed form (lines), limit (dotted)",
            fontsize=9,
        )
        ax[0].legend(fontsize=8)
        ax[1].set_xlabel("omega dt")
        ax[1].set_ylabel("|rho_fitted / rho_closed form - 1|")
        ax[1].set_title("fitted against closed form, every mode (floor 1e-16)", fontsize=10)
        ax[1].legend(fontsize=8)
        p = fig_dir / "verification_damping.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        figs.append(p)
    return figs


# ----------------------------------------------------------------------------- CLI


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.verification",
        description="Verification of the continuum model against exact solutions "
        "(docs/verification.md).",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="smaller meshes and fewer runs (about 7 s instead of 25 s)",
    )
    p.add_argument(
        "--out",
        default="data/results/verification.h5",
        help="HDF5 file, rewritten whole (default %(default)s); figures beside it",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    try:
        kw = dict(out=a.out, progress=not a.quiet)
        vc = VerificationConfig.quick(**kw) if a.quick else VerificationConfig(**kw)
        res = run(vc)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table(res.rows))
    figs = plot(vc.out)
    print(f"\nwrote {vc.out} and {', '.join(str(f) for f in figs)}")
    print("wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in res.wall.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
