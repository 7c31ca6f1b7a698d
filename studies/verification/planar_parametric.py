"""Planar problem 6, parametric resonance of a string whose end tension varies in time.

A span from an anchor to a light point mass that pulls with ``T0 (1 + eps cos(Omega t))``
(``data/examples/planar_parametric.toml``: a harmonic body force, ``force_amplitude`` and
``force_frequency``).  The axial response is quasi-static, so the tension is
``T0 (1 + eps cos(Omega t))`` all along the span and the first transverse mode obeys
Mathieu's equation ``q'' + omega_1^2 (1 + eps cos(Omega t)) q = 0``: near Omega = 2 omega_1
the mode grows, inside the principal tongue Omega = 2 omega_1 (1 -+ eps/4), at the rate
``ln|mu| / (2 pi / Omega)`` with mu the Floquet multiplier
(:func:`studies.exact.planar.mathieu_multiplier`; first order:
:func:`~studies.exact.planar.mathieu_growth_rate`), and stays bounded outside.

The run starts from the static state under the force at t = 0 with a small first-mode
displacement and runs free in :class:`solvers.loop.Integrator` (HHT alpha = 0: no
algorithmic damping).  Sampled several times per forcing period: the modal
coordinate ``q_1 = (2/L) int w sin(pi x / L) dx`` and its rate (trapezoidal rule over the
nodes), and the tension at both ends.  At the stroboscopic instants ``t = k 2 pi / Omega``
the state (q_1, q_1') is mapped by the one-period map, whose eigenvalues are the Floquet
multipliers; it is fitted to the sequence (:func:`monodromy_multiplier`) and the growth
rate is ``ln|mu| Omega / (2 pi)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fem.config import Config
from studies.exact.planar import mathieu_growth_rate, mathieu_multiplier, mathieu_tongue
from studies.verification.common import EXAMPLES, load_config, replace_body
from studies.verification.planar_common import sampled_run, span_field, start_from

__all__ = [
    "PLANAR_PARAMETRIC",
    "parametric_config",
    "ParametricRun",
    "parametric_run",
    "monodromy_multiplier",
    "mathieu_history",
]

PLANAR_PARAMETRIC = EXAMPLES / "planar_parametric.toml"


def parametric_config(
    elements: int, eps: float, Omega: float, dt: float, t_end: float, *overrides: str
) -> Config:
    """``data/examples/planar_parametric.toml`` with the modulation ``eps`` at ``Omega``
    (rad/s), ``elements`` elements, the step and the end."""
    cfg = load_config(
        PLANAR_PARAMETRIC,
        f"mesh.elements_per_span={int(elements)}",
        f"solver.dt={float(dt)!r}",
        f"solver.t_end={float(t_end)!r}",
        *overrides,
    )
    return replace_body(
        cfg,
        "B",
        force_amplitude=float(eps * cfg.cable.pretension),
        force_frequency=float(Omega / (2 * math.pi)),
    )


@dataclass
class ParametricRun:
    """One run of the modulated string and what was measured on it."""

    elements: int
    eps: float
    detuning: float  # Omega / (2 omega_1) - 1
    omega1: float  # rad/s, pi c / L of the string at T0
    Omega: float  # rad/s
    dt: float  # s
    time: np.ndarray  # (k,) s, samples
    q1: np.ndarray  # (k,) m, first-mode coordinate
    dq1: np.ndarray  # (k,) m/s
    tension_start: np.ndarray  # (k,) N, at the anchor
    tension_end: np.ndarray  # (k,) N, at the moving end
    strobe: np.ndarray  # (p,) indices of the samples at t = k 2 pi / Omega
    growth: float  # 1/s, ln(multiplier) Omega / (2 pi)
    multiplier: float  # largest |eigenvalue| of the fitted one-period map
    growth_floquet: float  # 1/s, ln|mu| Omega / (2 pi)
    growth_floquet_mesh: float  # 1/s, the same with the mesh's omega_1
    omega1_mesh: float  # rad/s, first transverse frequency of the mesh at T0
    q1_mathieu: np.ndarray  # (k,) m, Mathieu's equation with omega1_mesh from (q1, dq1)(0)
    growth_first_order: float  # 1/s, mathieu_growth_rate
    modulation: float  # fitted amplitude of T(t) at Omega at the anchor / T0
    modulation_end: float  # the same at the moving end
    stats: dict

    @property
    def amplitude(self) -> np.ndarray:  # (k,) m, sqrt(q1^2 + (q1' / omega1)^2)
        return np.hypot(self.q1, self.dq1 / self.omega1)

    @property
    def growth_factor(self) -> float:  # largest amplitude over the run / the first
        A = self.amplitude
        return float(A.max() / A[0])

    @property
    def history_error(self) -> float:  # max |q1 - q1_mathieu| / max |q1_mathieu|
        return float(np.abs(self.q1 - self.q1_mathieu).max() / np.abs(self.q1_mathieu).max())

    @property
    def inside(self) -> bool:  # inside the first-order tongue
        lo, hi = mathieu_tongue(self.omega1, self.eps)
        return lo < self.Omega < hi


def monodromy_multiplier(q: np.ndarray, p: np.ndarray) -> float:
    """Largest |eigenvalue| of the 2 x 2 map X_{k+1} = Phi X_k, X = (q, p), fitted by least
    squares to a sequence of stroboscopic states: the Floquet multiplier of the mode.

    One trajectory holds both Floquet solutions (the growing one and its decaying partner,
    or two bounded ones), so Phi is determined without waiting for one of them to die out.
    """
    X = np.stack([q, p])
    s = np.abs(X).max(axis=1, keepdims=True)
    s[s == 0] = 1.0
    Y = X / s
    Phi = np.linalg.lstsq(Y[:, :-1].T, Y[:, 1:].T, rcond=None)[0].T
    return float(np.abs(np.linalg.eigvals(Phi)).max())


def mathieu_history(
    omega1: float, eps: float, Omega: float, q0: float, p0: float, t: np.ndarray
) -> np.ndarray:
    """q(t) of ``q'' + omega1^2 (1 + eps cos(Omega t)) q = 0`` from q(0) = q0, q'(0) = p0
    (8th-order Runge-Kutta to 1e-12)."""
    from scipy.integrate import solve_ivp

    def rhs(_t, y):
        return [y[1], -(omega1**2) * (1.0 + eps * math.cos(Omega * _t)) * y[0]]

    sol = solve_ivp(
        rhs, (0.0, float(t[-1])), [q0, p0], method="DOP853", t_eval=t, rtol=1e-12, atol=1e-18
    )
    return sol.y[0]


def _first_mode(x: np.ndarray, f: np.ndarray, L: float) -> float:
    """(2/L) int f sin(pi x / L) dx over the nodes (trapezoidal rule)."""
    g = f * np.sin(np.pi * x / L)
    return float(2.0 / L * np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(x)))


def parametric_run(
    elements: int,
    detuning: float,
    *,
    eps: float = 0.1,
    periods: int = 40,
    steps_per_period: int = 200,
    samples_per_period: int = 20,
    amplitude: float = 1e-4,
    tick: Callable[[], None] | None = None,
) -> ParametricRun:
    """The modulated string at ``Omega = 2 omega_1 (1 + detuning)`` for ``periods``
    forcing periods, ``steps_per_period`` steps each, started at rest with the first mode
    displaced by ``amplitude`` (m)."""
    if not 0.0 < eps < 1.0:
        raise ValueError(f"eps = {eps!r}: must be in (0, 1)")
    if steps_per_period % samples_per_period:
        raise ValueError(
            f"samples_per_period = {samples_per_period}: must divide steps_per_period = "
            f"{steps_per_period}"
        )
    probe = load_config(PLANAR_PARAMETRIC)
    T0, mu = probe.cable.pretension, probe.cable.mu
    L = probe.spans[0].length
    omega1 = math.pi * math.sqrt(T0 / mu) / L
    Omega = 2.0 * omega1 * (1.0 + detuning)
    T_f = 2.0 * math.pi / Omega
    dt = T_f / steps_per_period
    cfg = parametric_config(elements, eps, Omega, dt, periods * T_f)

    from fem.planar_model import PlanarModel
    from fem.planar_static import natural_modes, static_equilibrium

    # the mesh's own first frequency at T0 (the modulation off): the semi-discrete first
    # mode obeys Mathieu's equation with it (a uniform tension scales K, not the modes)
    plain = PlanarModel(replace_body(cfg, "B", force_amplitude=0.0, force_frequency=0.0))
    omega1_mesh = (
        2
        * math.pi
        * float(natural_modes(plain, static_equilibrium(plain).q, k=4, hold=["B.x"])[0][0])
    )
    model = PlanarModel(cfg)
    q0, v0 = model.initial_state()  # the static state under T0 (1 + eps) at t = 0
    span = model.spans[0]
    x = model.node_s0[span.nodes][1:-1]
    q0[span.dofs[1::2]] += amplitude * np.sin(np.pi * x / L)
    start_from(model, q0, v0)
    times, q1, dq1, ta, tb = [], [], [], [], []
    pa, pb = "spans/s/tension_start", "spans/s/tension_end"
    z = np.zeros(model.ndof)

    def sample(t, q, v):
        f = span_field(model, "s", q, v)
        times.append(t)
        q1.append(_first_mode(f["x"], f["w"], L))
        dq1.append(_first_mode(f["x"], f["dw"], L))
        rec = model.record_dict(t, q, v, z)
        ta.append(rec[pa])
        tb.append(rec[pb])

    every = steps_per_period // samples_per_period
    stats = sampled_run(model, cfg, every, sample)
    t, q1, dq1 = np.array(times), np.array(q1), np.array(dq1)
    ta, tb = np.array(ta), np.array(tb)
    strobe = np.arange(0, len(t), samples_per_period)
    multiplier = monodromy_multiplier(q1[strobe], dq1[strobe] / omega1)
    B = np.stack([np.ones_like(t), np.cos(Omega * t), np.sin(Omega * t)], axis=1)
    ca = np.linalg.lstsq(B, ta, rcond=None)[0]
    cb = np.linalg.lstsq(B, tb, rcond=None)[0]
    mu1 = mathieu_multiplier(omega1, eps, Omega)
    mu1_mesh = mathieu_multiplier(omega1_mesh, eps, Omega)
    ref = mathieu_history(omega1_mesh, eps, Omega, q1[0], dq1[0], t)
    if tick is not None:
        tick()
    return ParametricRun(
        elements=elements,
        eps=eps,
        detuning=detuning,
        omega1=omega1,
        Omega=Omega,
        dt=dt,
        time=t,
        q1=q1,
        dq1=dq1,
        tension_start=ta,
        tension_end=tb,
        strobe=strobe,
        growth=math.log(multiplier) / T_f,
        multiplier=multiplier,
        growth_floquet=math.log(mu1) / T_f,
        growth_floquet_mesh=math.log(mu1_mesh) / T_f,
        omega1_mesh=omega1_mesh,
        q1_mathieu=ref,
        growth_first_order=mathieu_growth_rate(omega1, eps, Omega),
        modulation=float(np.hypot(ca[1], ca[2]) / T0),
        modulation_end=float(np.hypot(cb[1], cb[2]) / T0),
        stats=stats,
    )
