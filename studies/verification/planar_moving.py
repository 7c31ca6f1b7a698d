"""Planar problem 4, the axially moving string (Wickert & Mote 1990), in the time loop.

Material moves at V through a span between two tangent points that stay put (a belt over
two pulleys, ``data/examples/planar_belt.toml``).  The transverse modes of the span are

    omega_n = n pi c / L (1 - V^2/c^2),  psi_n(x) = sin(n pi x / L) exp(i n pi V x / (c L))

(:mod:`studies.exact.planar`).  The belt starts in a sum of the first modes (displacement
and material velocity of each) and runs free in :class:`solvers.loop.Integrator`; every
few steps the state of the span is projected on the exact complex modes (least squares on
the nodal displacements and material velocities), which gives each mode's complex
amplitude z_n(t): its phase slope is the frequency, its log-amplitude slope the damping.
The trapezoidal rule (HHT with alpha = 0) maps a semi-discrete frequency omega to
``(2/dt) atan(omega dt / 2)``, exactly for a linear system; that map is inverted, so the
frequency compared with the exact one is the semi-discrete system's (the time-step error
taken out).  The mode shape is measured at two fixed stations: the displacement history
at each is fitted with the modes' frequencies, and the ratio of the two complex amplitudes
of a mode is psi_n(x2) / psi_n(x1), whose phase n pi V (x2 - x1) / (c L) is the travelling
part of the mode.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fem.config import Config
from studies.exact.planar import moving_string_frequency, moving_string_mode
from studies.verification.common import EXAMPLES, load_config
from studies.verification.planar_common import field_at, sampled_run, span_field, start_from

__all__ = [
    "PLANAR_BELT",
    "belt_config",
    "modal_amplitudes",
    "MovingRun",
    "moving_string",
    "trapezoidal_inverse",
]

PLANAR_BELT = EXAMPLES / "planar_belt.toml"


def belt_config(elements: int, dt: float, t_end: float, *overrides: str) -> Config:
    """``data/examples/planar_belt.toml`` with ``elements`` per span, the step and the end."""
    return load_config(
        PLANAR_BELT,
        f"mesh.elements_per_span={int(elements)}",
        f"solver.dt={float(dt)!r}",
        f"solver.t_end={float(t_end)!r}",
        *overrides,
    )


def _submerge(cfg: Config, fraction: float) -> Config:
    """``cfg`` with span ``s`` submerged by ``fraction`` (unchanged if 0)."""
    if fraction == 0.0:
        return cfg
    spans = tuple(
        dataclasses.replace(s, submerged=fraction) if s.name == "s" else s for s in cfg.spans
    )
    return dataclasses.replace(cfg, spans=spans)


def trapezoidal_inverse(Omega: np.ndarray | float, dt: float) -> np.ndarray:
    """The semi-discrete frequency whose trapezoidal-rule image is ``Omega`` (rad/s):
    the rule advances a mode exp(i omega t) by the phase 2 atan(omega dt / 2) per step."""
    return 2.0 / dt * np.tan(0.5 * np.asarray(Omega) * dt)


def _mode_derivative(x: np.ndarray, n: int, c: float, V: float, L: float) -> np.ndarray:
    kap = n * math.pi * V / (c * L)
    k = n * math.pi / L
    return (k * np.cos(k * x) + 1j * kap * np.sin(k * x)) * np.exp(1j * kap * x)


def modal_amplitudes(
    x: np.ndarray,
    w: np.ndarray,
    dw: np.ndarray,
    c: float,
    V: float,
    L: float,
    n_modes: int,
) -> np.ndarray:
    """Complex amplitudes z_1 .. z_n of the exact modes in a transverse state.

    The Eulerian field is ``w(x, t) = sum_n Re(z_n(t) psi_n(x))`` with ``z_n ~ exp(i
    omega_n t)``, so the material velocity is ``Dw/Dt = sum_n Re(z_n (i omega_n psi_n + V
    psi_n'))``.  Both, at the nodes (positions x, displacements w, material velocities
    dw), are fitted by least squares, the velocities scaled by 1 / omega_1.
    """
    w1 = float(moving_string_frequency(1, c, V, L))
    cols_w, cols_v = [], []
    for n in range(1, n_modes + 1):
        psi = moving_string_mode(x, n, c, V, L)
        g = (1j * float(moving_string_frequency(n, c, V, L)) * psi) + V * _mode_derivative(
            x, n, c, V, L
        )
        g = g / w1
        cols_w += [psi.real, -psi.imag]  # Re(z psi) = Re z Re psi - Im z Im psi
        cols_v += [g.real, -g.imag]
    A = np.concatenate([np.array(cols_w).T, np.array(cols_v).T])
    coef, *_ = np.linalg.lstsq(A, np.concatenate([w, dw / w1]), rcond=None)
    return coef[0::2] + 1j * coef[1::2]


@dataclass
class MovingRun:
    """One free-vibration run of the moving string and what was measured on it."""

    elements: int
    speed_ratio: float  # V / c
    mass_matrix: str
    c: float  # m/s, transverse wave speed sqrt(T0 / (mu + m_a)), m_a the added mass
    V: float  # m/s
    L: float  # m
    dt: float  # s
    modes: np.ndarray  # (n,) mode numbers started and measured
    time: np.ndarray  # (k,) s, sample times
    z: np.ndarray  # (k, n) complex modal amplitudes, m
    stations: np.ndarray  # (2,) m, fixed positions of the shape measurement
    station_w: np.ndarray  # (k, 2) m, displacement at the stations
    measured: np.ndarray  # (n,) rad/s, phase slope of z_n: the fully discrete frequency
    semi_discrete: np.ndarray  # (n,) rad/s, trapezoidal_inverse(measured, dt)
    exact: np.ndarray  # (n,) rad/s, Wickert & Mote
    damping: np.ndarray  # (n,) damping ratio from the decay of |z_n|
    ratio: np.ndarray  # (n,) complex, fitted amplitude at station 2 / station 1
    ratio_exact: np.ndarray  # (n,) complex, psi_n(x2) / psi_n(x1)
    remeshes: int
    stats: dict

    @property
    def h(self) -> float:
        return self.L / self.elements

    @property
    def errors(self) -> np.ndarray:  # (n,) semi-discrete frequency, relative
        return self.semi_discrete / self.exact - 1.0

    @property
    def phase_errors(self) -> np.ndarray:  # (n,) rad, arg of the measured / exact ratio
        return np.angle(self.ratio / self.ratio_exact)

    @property
    def phase_exact(self) -> np.ndarray:  # (n,) rad, n pi V (x2 - x1) / (c L)
        return (
            self.modes
            * math.pi
            * self.V
            * (self.stations[1] - self.stations[0])
            / (self.c * self.L)
        )


def moving_string(
    elements: int,
    speed_ratio: float,
    *,
    modes: Sequence[int] = (1, 2, 3),
    periods: float = 8.0,
    steps_per_period: int = 400,
    amplitude: float = 1e-4,
    mass_matrix: str = "lumped",
    stations: tuple[float, float] = (0.3, 0.7),
    samples_per_period: int = 40,
    fit_modes: int = 6,
    transport_courant: float = 0.05,
    tol: float = 1e-9,
    overrides: Sequence[str] = (),
    submerged: float = 0.0,
    tick: Callable[[], None] | None = None,
) -> MovingRun:
    """Free vibration of the belt's span ``s`` at V = ``speed_ratio`` c, started in
    ``modes`` (each with amplitude ``amplitude``).

    Runs ``periods`` periods of the lowest mode with a step that gives the highest mode
    at least ``steps_per_period`` steps per period and moves material by at most
    ``transport_courant`` elements per step: the end elements change length during a
    step, and the trapezoidal rule integrates their stiffness ~ 1/h(t) with an error
    ~ (V dt / h)^2 that the atan map does not take out (measured: it dominates at 128
    elements and 400 steps per period for V/c = 0.66 unless V dt / h <= 0.06).  Samples
    ``samples_per_period`` times per period of the highest mode.  Stations are
    fractions of L; ``overrides`` are further config settings (``key=value``).
    ``submerged`` puts that fraction of span ``s`` under water: no gravity and no drag in
    the belt, so only the added mass m_a (``cable.added_mass_normal``) acts, and the exact
    modes are those of the string of mass mu + m_a (docs/theory.md, 5.12).
    """
    if not 0.0 <= speed_ratio < 1.0:
        raise ValueError(f"speed_ratio = {speed_ratio!r}: must be in [0, 1) (V < c)")
    from fem.planar_model import PlanarModel

    probe = _submerge(load_config(PLANAR_BELT, *overrides), submerged)
    T0, mu = probe.cable.pretension, probe.cable.mu
    L = next(s.length for s in probe.spans if s.name == "s")
    r = next(b.radius for b in probe.bodies if b.name == "in")
    pm = PlanarModel(probe)
    ma = float(pm.added_mass()[pm.span_index("s"), 1])  # kg/m across the span
    c = math.sqrt(T0 / mu) if ma == 0.0 else math.sqrt(T0 / (mu + ma))
    V = speed_ratio * c
    modes = np.asarray(sorted(modes), dtype=int)
    om = np.asarray(moving_string_frequency(modes, c, V, L), dtype=float)
    h = L / elements
    t_end = periods * 2.0 * math.pi / om[0]
    dt_max = 2.0 * math.pi / om[-1] / steps_per_period
    if V > 0.0:
        dt_max = min(dt_max, transport_courant * h / V)
    n_steps = int(math.ceil(t_end / dt_max))
    dt = t_end / n_steps
    every = max(1, int(round(2.0 * math.pi / om[-1] / dt / samples_per_period)))
    cfg = belt_config(elements, dt, t_end, f'mesh.mass_matrix="{mass_matrix}"', *overrides)
    cfg = _submerge(cfg, submerged)
    model = PlanarModel(cfg)
    q0, v0 = np.zeros(model.ndof), np.zeros(model.ndof)
    for b in ("in", "out"):
        v0[model.dof_names.index(f"{b}.theta")] = V / r
    for s in model.spans:  # the whole belt moves at V along its spans
        v0[s.dofs[0::2]] = V
    span = model.spans[model.span_index("s")]
    x = model.node_s0[span.nodes][1:-1]
    for n in modes:
        psi = moving_string_mode(x, int(n), c, V, L)
        wn = float(moving_string_frequency(int(n), c, V, L))
        q0[span.dofs[1::2]] += amplitude * psi.real
        rate = 1j * wn * psi + V * _mode_derivative(x, int(n), c, V, L)
        v0[span.dofs[1::2]] += amplitude * rate.real
    start_from(model, q0, v0)
    xs = np.array(stations) * L
    n_fit = max(fit_modes, int(modes[-1]) + 2)
    times, zs, ws = [], [], []

    def sample(t, q, v):
        f = span_field(model, "s", q, v)
        times.append(t)
        zs.append(modal_amplitudes(f["x"], f["w"], f["dw"], c, V, L, n_fit)[modes - 1])
        ws.append(field_at(f["x"], f["w"], xs))

    stats = sampled_run(model, cfg, every, sample, tol=tol)
    t, z, sw = np.array(times), np.array(zs), np.array(ws)
    measured = np.array([np.polyfit(t, np.unwrap(np.angle(zk)), 1)[0] for zk in z.T])
    rate = np.array([np.polyfit(t, np.log(np.abs(zk)), 1)[0] for zk in z.T])
    # each station's history fitted with the measured frequencies: w = sum Re(a_n e^{i W_n t})
    A = np.concatenate([np.cos(np.outer(t, measured)), -np.sin(np.outer(t, measured))], axis=1)
    coef, *_ = np.linalg.lstsq(A, sw, rcond=None)
    nm = len(modes)
    a = coef[:nm] + 1j * coef[nm:]  # (n, 2)
    ratio = a[:, 1] / a[:, 0]
    psi1 = np.array([moving_string_mode(xs[:1], int(n), c, V, L)[0] for n in modes])
    psi2 = np.array([moving_string_mode(xs[1:], int(n), c, V, L)[0] for n in modes])
    if tick is not None:
        tick()
    return MovingRun(
        elements=elements,
        speed_ratio=float(speed_ratio),
        mass_matrix=mass_matrix,
        c=c,
        V=V,
        L=L,
        dt=dt,
        modes=modes,
        time=t,
        z=z,
        stations=xs,
        station_w=sw,
        measured=measured,
        semi_discrete=trapezoidal_inverse(measured, dt),
        exact=om,
        damping=-rate / measured,
        ratio=ratio,
        ratio_exact=psi2 / psi1,
        remeshes=int(stats["remeshes"]),
        stats=stats,
    )
