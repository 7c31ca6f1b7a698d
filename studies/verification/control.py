"""Problems 6-9, the drive's control, against closed forms (:mod:`studies.exact.control`).

6. :func:`shaping_sensitivity`: a drum hauls a vehicle through one lightly damped mode
   (``data/examples/drum_vehicle.toml``); the residual vibration after a ZV- or
   ZVD-shaped move, relative to the unshaped move, against the shaper's closed-form
   sensitivity curve, as the shaper's design frequency is off the mode's.
7. :func:`critical_gain_check`: the gain at which non-collocated (vehicle-speed) PI
   feedback destabilises the towing loop, from the eigenvalues of the linearised sampled
   loop; simulations at 0.9 and 1.1 times it decay and grow at the rates of the
   eigenvalues' real parts (the critical mode's coordinate, projected with the left
   eigenvector, from the simulated states).
8. :func:`rigid_pi_step`: with a rigid cable and rigid carriages the PI loop on the
   vehicle speed is ``M_eff r v' = kp e + ki int e``: a second-order system with a
   zero, whose step overshoot and settling time are closed forms.
9. :func:`windup`: the same rigid loop follows the 2 s ramp with the feed-forward and a
   torque limit below its peak.  With anti-windup (clamping) the overshoot after the
   saturation is at most the closed-form overshoot times the speed deficit when the
   saturation ends; without it, the integrator must unwind the whole deficit
   (``int e dt -> 0``), and the overshoot grows with the saturation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fem.config import Config
from studies.exact.control import (
    pi_peak_time,
    pi_ramp_response,
    pi_settling_time,
    pi_step_overshoot,
    residual_vibration,
    zv_impulses,
    zvd_impulses,
)
from studies.figures import save_figure
from studies.verification.common import EXAMPLES, NEWTON_TOL, PAPER, load_config

# the drum problem's forces are small (no pretension, 0.01 m/s): the default 1e-12 relative
# residual is at the round-off floor there; 1e-10 leaves speeds exact to ~1e-12 m/s
NEWTON_TOL_DRUM = 1e-10

__all__ = [
    "DRUM_VEHICLE",
    "ShapingResult",
    "shaping_sensitivity",
    "CriticalResult",
    "critical_gain_check",
    "StepResult",
    "rigid_config",
    "rigid_pi_step",
    "WindupResult",
    "windup",
    "ControlResults",
    "run_control",
    "control_rows",
    "write_control",
    "plot_control",
]

DRUM_VEHICLE = EXAMPLES / "drum_vehicle.toml"


def _build(cfg: Config):
    from studies.run import build_model

    return build_model(cfg)


def _run(cfg: Config, linear: bool = False):
    """A run in memory; ``linear``: the cable is a linear string by design (no pretension,
    no slack), so its compression is expected and not warned about."""
    import warnings

    from studies.run import CompressionWarning, run

    with warnings.catch_warnings():
        if linear:
            warnings.simplefilter("ignore", CompressionWarning)
        return run(cfg)


# -------------------------------------------------------------- 6. input shaping


@dataclass
class ShapingResult:
    kind: str  # "zv" or "zvd"
    ratios: np.ndarray  # (n,) mode frequency / shaper design frequency
    measured: np.ndarray  # (n,) residual vibration, shaped over unshaped
    closed: np.ndarray  # (n,) closed form
    frequency: float  # Hz, the mode (eigen-analysis of the model)
    damping: float
    curve_ratios: np.ndarray = field(default_factory=lambda: np.zeros(0))
    curve: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _residual_amplitude(t, e, sigma, wd, t0, t_eval) -> float:
    """Amplitude at t_eval of ``exp(-sigma t) (a cos wd t + b sin wd t) + c`` fitted to e
    over t >= t0 (least squares; sigma, wd known)."""
    m = t >= t0
    tt = t[m]
    env = np.exp(-sigma * tt)
    X = np.column_stack([env * np.cos(wd * tt), env * np.sin(wd * tt), np.ones_like(tt)])
    a, b, _ = np.linalg.lstsq(X, e[m], rcond=None)[0]
    return float(math.hypot(a, b) * math.exp(-sigma * t_eval))


def shaping_sensitivity(
    kinds: Sequence[str] = ("zv", "zvd"),
    ratios: Sequence[float] = (0.7, 0.85, 1.0, 1.15, 1.3),
    *,
    base_ramp: float = 1.0,
    settle: float = 0.5,
    window: float = 3.0,
    dt: float = 1e-3,
) -> list[ShapingResult]:
    """Residual vibration of shaped moves of the drum and vehicle against the closed form.

    The mode (f, z) comes from the model's eigen-analysis; for each ratio the shaper is
    designed at f / ratio (damping z) and convolved with a ``base_ramp`` cosine ramp
    (``load.ramp_time`` = base ramp + shaper duration, so the base is the same for every
    case).  The residual ``v_vehicle - V`` after the move is fitted by a damped sinusoid
    of the mode over ``window`` seconds (from ``settle`` s after the move, when the cable's
    own modes, damping ratio >= 0.3, have died out) and its amplitude at the end of the
    move is compared with the unshaped move's at the end of its own.
    """
    from fem.linearise import linearise

    base = load_config(DRUM_VEHICLE, f"solver.dt={dt!r}", f"solver.newton_tol={NEWTON_TOL_DRUM!r}")
    mode = linearise(_build(base)).modes()[0]
    f, z = float(mode.frequency), float(mode.damping)
    sigma, wd = -mode.eigenvalue.real, mode.eigenvalue.imag
    V = base.load.speed

    def residual(kind: str | None, f_design: float) -> float:
        if kind is None:
            tn, sets = 0.0, []
        else:
            imp = zv_impulses if kind == "zv" else zvd_impulses
            tn = float(imp(f_design, z)[0][-1])
            sets = [
                f"drive.shaper={kind!r}",
                f"drive.shaper_frequency=[{f_design!r}]",
                f"drive.shaper_damping=[{z!r}]",
            ]
        ramp = base_ramp + tn
        # a whole number of steps (the config's rule), at least settle + window after the move
        t_end = math.ceil((ramp + settle + window) / dt - 1e-9) * dt
        cfg = load_config(
            DRUM_VEHICLE,
            f"solver.dt={dt!r}",
            f"solver.newton_tol={NEWTON_TOL_DRUM!r}",
            f"load.ramp_time={ramp!r}",
            f"solver.t_end={t_end!r}",
            *sets,
        )
        res = _run(cfg, linear=True)
        e = res.data["vehicle/velocity"] - V
        return _residual_amplitude(res.time, e, sigma, wd, ramp + settle, ramp)

    unshaped = residual(None, f)
    out = []
    for kind in kinds:
        imp = zv_impulses if kind == "zv" else zvd_impulses
        meas, closed = [], []
        for r in ratios:
            fd = f / r
            meas.append(residual(kind, fd) / unshaped)
            t, A = imp(fd, z)
            closed.append(float(residual_vibration(t, A, f, z)[0]))
        cr = np.linspace(0.5, 1.5, 201)
        curve = np.array([residual_vibration(*imp(f / r, z), f, z)[0] for r in cr])
        out.append(
            ShapingResult(
                kind, np.asarray(ratios, float), np.array(meas), np.array(closed), f, z, cr, curve
            )
        )
    return out


# ------------------------------------------------------------ 7. critical gain


class _Started:
    """A model whose run starts from (q0, v0) and the controller's integrator z0 instead of
    its own initial state (the time loop takes everything else from the model)."""

    def __init__(self, model, q0: np.ndarray, v0: np.ndarray, z0: float) -> None:
        self._model, self._q0, self._v0, self._z0 = model, q0, v0, z0

    def __getattr__(self, name):
        return getattr(self._model, name)

    def initial_state(self):
        from fem import drive as drv

        d = self._model.drive.data
        d.state[:] = 0.0
        d.state[drv.S_Z] = self._z0
        drv.sample(d, 0.0, np.ascontiguousarray(self._q0), np.ascontiguousarray(self._v0))
        return self._q0.copy(), self._v0.copy()


@dataclass
class CriticalResult:
    model: str
    ratio: float  # ki / kp, 1/s
    kp_critical: float  # N m s/m, sampled loop
    kp_critical_continuous: float  # the continuous controller's
    frequency: float  # Hz, of the mode that crosses
    factors: np.ndarray  # (k,) kp / kp_critical of the simulations
    predicted: np.ndarray  # (k,) Re lambda of that mode, sampled loop, 1/s
    measured: np.ndarray  # (k,) growth rate fitted to the simulated modal coordinate, 1/s
    predicted_imag: np.ndarray  # (k,) Im lambda
    measured_imag: np.ndarray
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))  # s, of the histories
    histories: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (k, n) |eta|

    @property
    def errors(self) -> np.ndarray:
        """Relative error of the measured growth rates."""
        return self.measured / self.predicted - 1.0


def critical_config(
    model: str = "paper",
    *,
    ratio: float = 1.0,
    kp: float = 1.0,
    elements: int = 8,
    position: float = 5.0,
    dt: float = 1e-3,
) -> Config:
    """The towing loop at rest with the vehicle at ``position`` (its cruise position at
    2 m/s), PI on the vehicle speed without feed-forward or reference (``load.speed = 0``)."""
    return load_config(
        PAPER,
        f"system.model={model!r}",
        # the 8-DOF model has no mesh (a mesh key is an error there)
        *([f"mesh.elements_per_span={elements}"] if model != "paper" else []),
        f"tank.vehicle_start={position!r}",
        "load.speed=0.0",
        f"solver.dt={dt!r}",
        f"solver.newton_tol={NEWTON_TOL!r}",
        "output.every=1",
        'drive.controller="pi"',
        'drive.measure="vehicle"',
        "drive.feedforward=false",
        'drive.anti_windup="none"',
        f"drive.kp={float(kp)!r}",
        f"drive.ki={float(ratio * kp)!r}",
    )


def critical_gain_check(
    model: str = "paper",
    *,
    ratio: float = 1.0,
    factors: Sequence[float] = (0.9, 1.1),
    t_end: float = 4.0,
    elements: int = 8,
    amplitude: float = 1e-4,
    stride: int = 10,
) -> CriticalResult:
    """Critical gain of vehicle-speed PI feedback (ki = ratio kp) and the growth rates
    around it, predicted and simulated.

    Each run starts at rest plus the real part of the crossing mode's eigenvector (vehicle
    speed ``amplitude``, m/s); after every step the state ``X_k = (q, v, z)`` is projected
    on the mode's left eigenvector of the sampled loop, ``eta_k = psi^H X_k``, which the
    linear loop multiplies by ``exp(lambda Ts)`` per sample whatever else is excited; the
    measured rate is the slope of ``log |eta|`` (least squares over the last three quarters
    of the run, every ``stride``-th step).
    """
    from fem import drive as drv
    from fem.linearise import critical_gain, linearise
    from solvers.loop import Integrator, Settings

    cfg0 = critical_config(model, ratio=ratio, kp=1.0, elements=elements)
    Ts = cfg0.solver.dt
    lin = linearise(_build(cfg0))
    kc, mode = critical_gain(lin, ratio, sampled=Ts)
    kc_cont, _ = critical_gain(lin, ratio)
    pred, meas, pred_i, meas_i, hist = [], [], [], [], []
    t_hist = None
    for fac in factors:
        kp = fac * kc
        L = lin.with_gains(kp, ratio * kp)
        P = L.sampled_matrix(Ts)
        mu, R = np.linalg.eig(P)
        lam = np.log(mu.astype(complex)) / Ts
        # the eigenvalue continued from the crossing one
        j = int(np.argmin(np.abs(lam - mode.eigenvalue)))
        Psi = np.linalg.inv(R)
        psi = Psi[j]
        n = lin.n
        x0 = np.real(R[:, j])
        scale = amplitude / max(abs(x0[n + np.flatnonzero(lin.c_vehicle)[0]]), 1e-300)
        x0 = x0 * scale
        cfg = critical_config(model, ratio=ratio, kp=kp, elements=elements)
        m = _build(cfg)
        started = _Started(m, x0[:n], x0[n : 2 * n], x0[2 * n])
        integ = Integrator(
            started,
            Settings.from_config(
                dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, t_end=t_end))
            ),
        )
        st = m.drive.data.state
        etas, ts = [], []
        first = True
        while first or not integ.done:
            ch = integ.advance(0 if first else stride)
            first = False
            if ch.status != 0:
                raise integ.error(ch)
            zk = st[drv.S_Z] - Ts * st[drv.S_E]  # the integrator the last sample used
            X = np.concatenate([integ.w.q, integ.w.v, [zk]])
            etas.append(psi @ X)
            ts.append(integ.t)
        ts, etas = np.array(ts), np.array(etas)
        keep = ts >= 0.25 * t_end  # past the start (the first samples carry the restart)
        slope = np.polyfit(ts[keep], np.log(np.abs(etas[keep])), 1)[0]
        phase = np.unwrap(np.angle(etas[keep]))
        omega = np.polyfit(ts[keep], phase, 1)[0]
        pred.append(lam[j].real)
        pred_i.append(abs(lam[j].imag))
        meas.append(slope)
        meas_i.append(abs(omega))
        hist.append(np.abs(etas) / abs(etas[0]))
        t_hist = ts
    return CriticalResult(
        model, ratio, kc, kc_cont, mode.frequency, np.asarray(factors, float),
        np.array(pred), np.array(meas), np.array(pred_i), np.array(meas_i),
        t_hist, np.array(hist),
    )  # fmt: skip


# ------------------------------------------------------- 8. rigid PI loop: step


def rigid_config(model: str = "paper", *, elements: int = 4, dt: float = 1e-3, **drive) -> Config:
    """The towing loop made rigid (cable E 1e13 Pa, carriage springs 1e8 N/m: its lowest
    elastic mode at 35 Hz) and without drag, with a PI controller (``drive`` keys) on the
    vehicle speed."""
    sets = [
        f"system.model={model!r}",
        # the 8-DOF model has no mesh (a mesh key is an error there)
        *([f"mesh.elements_per_span={elements}"] if model != "paper" else []),
        "cable.youngs_modulus=1e13",
        "towing_wheel.carriage_stiffness=1e8",
        "guide_wheel.carriage_stiffness=1e8",
        "vehicle.drag_coefficient=0.0",
        f"solver.dt={dt!r}",
        "output.every=1",
        'drive.controller="pi"',
        'drive.measure="vehicle"',
    ]
    for k, v in drive.items():
        if isinstance(v, bool):
            sets.append(f"drive.{k}={str(v).lower()}")
        elif isinstance(v, str):
            sets.append(f"drive.{k}={v!r}")
        else:
            sets.append(f"drive.{k}={float(v)!r}")
    return load_config(PAPER, *sets)


def _J_eq(cfg: Config) -> float:
    from fem.paper_model import effective_mass

    return effective_mass(cfg) * cfg.towing_wheel.radius


def _gains(cfg: Config, zeta: float, wn: float) -> tuple[float, float]:
    J = _J_eq(cfg)
    return 2.0 * zeta * wn * J, wn * wn * J


@dataclass
class StepResult:
    model: str
    zeta: float
    wn: float  # rad/s
    kp: float
    ki: float
    overshoot: float  # relative, measured
    overshoot_exact: float
    peak_time: float  # s, after the step
    peak_time_exact: float
    settling_time: float  # s, 2 % band, after the step
    settling_time_exact: float
    time: np.ndarray
    response: np.ndarray  # v / V
    exact: np.ndarray  # the closed form's response to the simulated (20-step) ramp


def rigid_pi_step(
    model: str = "paper", *, zeta: float = 0.5, wn: float = 2.0, speed: float = 0.1,
    t_end: float = 8.0, band: float = 0.02, dt: float = 1e-3,
) -> StepResult:  # fmt: skip
    """Step of the reference speed into the rigid loop's PI controller (no feed-forward):
    overshoot, peak and 2 % settling time against the closed form of
    ``(2 z wn s + wn^2) / (s^2 + 2 z wn s + wn^2)``.

    The "step" is the shortest ramp the config allows, 20 time steps (``t_r`` = 0.02 s at
    dt = 1 ms): a symmetric pulse of acceleration of width ``t_r``, which after it acts as
    a step at its centre up to O((wn t_r)^2), so overshoot, peak and settling time are
    compared with the step's closed forms delayed by ``t_r / 2``; the whole response with
    the closed form convolved with the ramp (``pi_ramp_response``).
    """
    cfg = rigid_config(model, dt=dt, kp=1.0)  # the plant only (a controller needs a gain)
    kp, ki = _gains(cfg, zeta, wn)
    t_r = 20 * dt
    cfg = dataclasses.replace(
        rigid_config(model, dt=dt, kp=kp, ki=ki, feedforward=False, anti_windup="none"),
        load=dataclasses.replace(cfg.load, speed=speed, ramp_time=t_r, hold_time=10 * t_end),
        solver=dataclasses.replace(cfg.solver, t_end=t_end),
    )
    res = _run(cfg)
    t = res.time - 0.5 * t_r
    y = res.data["vehicle/velocity"] / speed
    i = int(np.argmax(y))
    # parabola through the recorded maximum and its neighbours
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    den = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    peak = y1 - 0.25 * (y0 - y2) * shift
    tp = t[i] + shift * (t[1] - t[0])
    out = np.flatnonzero(np.abs(y - 1.0) > band)
    k = out[-1]
    # linear interpolation of the last crossing of the band
    g0, g1 = abs(y[k] - 1.0) - band, abs(y[k + 1] - 1.0) - band
    ts = t[k] + (t[k + 1] - t[k]) * g0 / (g0 - g1)
    return StepResult(
        model, zeta, wn, kp, ki, peak - 1.0, pi_step_overshoot(zeta), tp, pi_peak_time(wn, zeta),
        ts, pi_settling_time(wn, zeta, band), t, y,
        pi_ramp_response(res.time, wn, zeta, t_r),
    )  # fmt: skip


# ---------------------------------------------------- 9. saturation and anti-windup


@dataclass
class WindupResult:
    model: str
    zeta: float
    wn: float
    fractions: np.ndarray  # (k,) torque limit / peak feed-forward torque
    limits: np.ndarray  # (k,) N m
    # per anti-windup option ("none", "clamping", "back_calculation"): (k,) arrays
    overshoot: dict[str, np.ndarray]  # m/s, max(v - v_ref) over the run
    deficit: dict[str, np.ndarray]  # m/s, v_ref - v when the first saturation ended
    error_integral: dict[str, np.ndarray]  # m, int (v_ref - v) dt over the run
    deficit_area: dict[str, np.ndarray]  # m, int of the positive error
    bound_factor: float  # the closed-form overshoot of the loop: bound = factor * deficit
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    speeds: dict[str, np.ndarray] = field(default_factory=dict)  # (k, n) v, per option
    reference: np.ndarray = field(default_factory=lambda: np.zeros(0))


def windup(
    model: str = "paper",
    *,
    fractions: Sequence[float] = (0.8, 0.6, 0.4),
    options: Sequence[str] = ("none", "clamping"),
    zeta: float = 0.7,
    wn: float = 2.0,
    t_end: float = 12.0,
    dt: float = 1e-3,
) -> WindupResult:
    """The rigid loop on the 2 s, 2 m/s ramp with feed-forward and PI on the vehicle speed
    (natural frequency ``wn``, damping ``zeta``), the torque limited to ``fractions`` of the
    feed-forward's peak, for each anti-windup option.

    For the rigid loop the feed-forward cancels the reference exactly, so the error obeys
    ``J e' = -(kp e + ki z)`` once the torque is no longer limited; with clamping z is
    held at its value (0) through the saturation, the error after it is the deficit times
    ``1 - y(t)`` of the step response, and the overshoot is at most
    ``pi_step_overshoot(zeta)`` times the deficit.
    """
    base = rigid_config(model, dt=dt, kp=1.0)  # the plant only (a controller needs a gain)
    kp, ki = _gains(base, zeta, wn)
    ld = base.load
    peak = _J_eq(base) * ld.speed * math.pi / (2 * ld.ramp_time)  # r M_eff a_max, no drag
    keys = ("overshoot", "deficit", "error_integral", "deficit_area")
    acc: dict[str, dict[str, list]] = {k: {o: [] for o in options} for k in keys}
    speeds: dict[str, list] = {o: [] for o in options}
    t_out = ref = None
    for frac in fractions:
        for opt in options:
            cfg = rigid_config(
                model, dt=dt, kp=kp, ki=ki, anti_windup=opt, torque_limit=frac * peak
            )
            cfg = dataclasses.replace(
                cfg,
                load=dataclasses.replace(cfg.load, hold_time=2 * t_end),
                solver=dataclasses.replace(cfg.solver, t_end=t_end),
            )
            res = _run(cfg)
            t, v = res.time, res.data["vehicle/velocity"]
            vr = res.data["drive/reference_speed"]
            sat = res.data["drive/saturation"] != 0
            # the end of the first saturated interval: the torque-limited ramp
            k = int(np.argmax(sat))
            k += int(np.argmax(~sat[k:])) if sat.any() else 0
            e = vr - v
            acc["overshoot"][opt].append(float(np.max(-e)))
            acc["deficit"][opt].append(float(e[k]))
            acc["error_integral"][opt].append(float(np.trapezoid(e, t)))
            acc["deficit_area"][opt].append(float(np.trapezoid(np.maximum(e, 0.0), t)))
            speeds[opt].append(v)
            t_out, ref = t, vr
    return WindupResult(
        model, zeta, wn, np.asarray(fractions, float), np.asarray(fractions) * peak,
        *({o: np.array(acc[k][o]) for o in options} for k in keys),
        pi_step_overshoot(zeta), t_out, {o: np.array(s) for o, s in speeds.items()}, ref,
    )  # fmt: skip


# ------------------------------------------------------ the study's share (study.py)


@dataclass
class ControlResults:
    """What the verification study keeps of problems 6-9."""

    shaping: list[ShapingResult] = field(default_factory=list)
    critical: list[CriticalResult] = field(default_factory=list)
    step: StepResult | None = None
    windup: WindupResult | None = None


def run_control(
    *,
    shaping_ratios: Sequence[float] = (0.7, 0.85, 1.0, 1.15, 1.3),
    critical_models: Sequence[str] = ("paper", "fe"),
    windup_fractions: Sequence[float] = (0.8, 0.6, 0.4),
    tick=lambda: None,
) -> ControlResults:
    """Problems 6-9 as the verification study runs them."""
    out = ControlResults()
    out.shaping = shaping_sensitivity(("zv", "zvd"), shaping_ratios)
    tick()
    for m in critical_models:
        out.critical.append(critical_gain_check(m, elements=4 if m == "fe" else 8))
        tick()
    out.step = rigid_pi_step("paper")
    tick()
    out.windup = windup("paper", fractions=windup_fractions)
    tick()
    return out


def control_rows(res: ControlResults, Row) -> list:
    """The verification table's rows of problems 6-9 (``Row`` from studies.verification)."""
    rows = []
    for s in res.shaping:
        for r, m, c in zip(s.ratios, s.measured, s.closed, strict=True):
            rows.append(
                Row(
                    "6 shaping",
                    f"residual V, {s.kind.upper()}, mode/design frequency {r:g} "
                    f"({s.frequency:.3f} Hz, z={s.damping:.3f})",
                    c,
                    m,
                    m - c,
                    relative=False,
                )
            )
    for c in res.critical:
        rows.append(
            Row(
                "7 critical gain",
                f"kp_crit [N m s/m], {c.model}, sampled vs continuous loop, {c.frequency:.2f} Hz",
                c.kp_critical_continuous,
                c.kp_critical,
                c.kp_critical / c.kp_critical_continuous - 1.0,
                unit="N m s/m",
            )
        )
        for f, p, m in zip(c.factors, c.predicted, c.measured, strict=True):
            rows.append(
                Row(
                    "7 critical gain",
                    f"growth rate [1/s] at {f:g} kp_crit, {c.model}: simulated vs eigenvalue",
                    p,
                    m,
                    m / p - 1.0,
                    unit="1/s",
                )
            )
    s = res.step
    if s is not None:
        for what, ex, ours in (
            ("overshoot", s.overshoot_exact, s.overshoot),
            ("peak time [s]", s.peak_time_exact, s.peak_time),
            ("2 % settling time [s]", s.settling_time_exact, s.settling_time),
        ):
            rows.append(
                Row(
                    "8 rigid PI",
                    f"{what}, z={s.zeta:g}, wn={s.wn:g} rad/s",
                    ex,
                    ours,
                    ours / ex - 1.0,
                )
            )
    w = res.windup
    if w is not None:
        for i, f in enumerate(w.fractions):
            if "clamping" in w.overshoot:
                b = w.bound_factor * w.deficit["clamping"][i]
                o = w.overshoot["clamping"][i]
                rows.append(
                    Row(
                        "9 anti-windup",
                        f"overshoot [m/s], clamping, limit {f:g} x peak: vs closed-form bound",
                        b,
                        o,
                        o / b - 1.0,
                        unit="m/s",
                    )
                )
            if "none" in w.overshoot:
                a = w.deficit_area["none"][i]
                e = w.error_integral["none"][i]
                rows.append(
                    Row(
                        "9 anti-windup",
                        f"int e dt / deficit area, no anti-windup, limit {f:g} x peak "
                        f"(overshoot {w.overshoot['none'][i]:.3f} m/s)",
                        0.0,
                        e / a,
                        e / a,
                        relative=False,
                    )
                )
    return rows


def write_control(f, res: ControlResults) -> None:
    """Group ``control`` of the verification file (layout: docs/verification.md)."""
    from studies.results import write_array

    g = f.create_group("control")
    g.attrs["description"] = "drive control: shaping, critical gain, rigid PI step, anti-windup"
    for s in res.shaping:
        h = g.create_group(f"shaping/{s.kind}")
        h.attrs.update(frequency=s.frequency, damping=s.damping)
        r = ("ratios",)
        write_array(h, "ratios", s.ratios, "1", "mode frequency / shaper design frequency", r)
        write_array(h, "measured", s.measured, "1", "residual vibration, shaped over unshaped", r)
        write_array(h, "closed_form", s.closed, "1", "closed-form sensitivity", r)
        cr = ("curve_ratios",)
        write_array(h, "curve_ratios", s.curve_ratios, "1", "ratios of the closed-form curve", cr)
        write_array(h, "curve", s.curve, "1", "closed-form sensitivity curve", cr)
    for c in res.critical:
        h = g.create_group(f"critical/{c.model}")
        h.attrs.update(
            ratio=c.ratio,
            kp_critical=c.kp_critical,
            kp_critical_continuous=c.kp_critical_continuous,
            frequency=c.frequency,
        )
        # every axis named (a netCDF reader refuses a variable with one axis named and one
        # not): the runs along "factors", the modal coordinate's samples along "time"
        write_array(h, "factors", c.factors, "1", "kp / kp_critical of the runs", ("factors",))
        for name, y, unit, what in (
            ("predicted", c.predicted, "1/s", "Re lambda of the sampled loop"),
            ("measured", c.measured, "1/s", "growth rate of the simulated modal coordinate"),
        ):
            write_array(h, name, y, unit, what, ("factors",))
        write_array(h, "time", c.time, "s", "times of the modal coordinate", ("time",))
        write_array(
            h, "modal_amplitude", c.histories, "1", "|eta(t)| / |eta(0)|, one row per run",
            ("factors", "time"),
        )  # fmt: skip
    s = res.step
    if s is not None:
        h = g.create_group("rigid_step")
        h.attrs.update(
            zeta=s.zeta, wn=s.wn, kp=s.kp, ki=s.ki, overshoot=s.overshoot,
            overshoot_exact=s.overshoot_exact, peak_time=s.peak_time,
            peak_time_exact=s.peak_time_exact, settling_time=s.settling_time,
            settling_time_exact=s.settling_time_exact,
        )  # fmt: skip
        write_array(h, "time", s.time, "s", "time after the step", ("time",))
        for name, y, what in (("response", s.response, "v / V"), ("exact", s.exact, "closed form")):
            write_array(h, name, y, "1", what, ("time",))
    w = res.windup
    if w is not None:
        h = g.create_group("windup")
        h.attrs.update(zeta=w.zeta, wn=w.wn, bound_factor=w.bound_factor)
        # the limits along "fractions" (in this group: the options' groups below see it)
        fr = ("fractions",)
        write_array(h, "fractions", w.fractions, "1", "torque limit / peak feed-forward torque", fr)
        write_array(h, "limits", w.limits, "N m", "torque limits", fr)
        write_array(h, "time", w.time, "s", "time", ("time",))
        write_array(h, "reference", w.reference, "m/s", "reference speed", ("time",))
        for opt in w.overshoot:
            o = h.create_group(opt)
            for name, y, unit, what in (
                ("overshoot", w.overshoot[opt], "m/s", "max (v - v_ref)"),
                ("deficit", w.deficit[opt], "m/s", "v_ref - v when the first saturation ended"),
                ("error_integral", w.error_integral[opt], "m", "int (v_ref - v) dt"),
                ("deficit_area", w.deficit_area[opt], "m", "int max(v_ref - v, 0) dt"),
            ):
                write_array(o, name, y, unit, what, fr)
            write_array(
                o, "speed", w.speeds[opt], "m/s", "vehicle speed, one row per limit",
                ("fractions", "time"),
            )  # fmt: skip


def plot_control(f, fig_dir) -> list:
    """``verification_control.png`` from the file's ``control`` group."""
    import h5py
    import matplotlib.pyplot as plt

    g = f["control"]
    fig, ax = plt.subplots(1, 4, figsize=(20, 4.5), constrained_layout=True)
    for i, kind in enumerate(g["shaping"]):
        s = g["shaping"][kind]
        ax[0].plot(s["curve_ratios"][()], s["curve"][()], "-", color=f"C{i}", lw=1,
                   label=f"{kind.upper()}, closed form")  # fmt: skip
        ax[0].plot(s["ratios"][()], s["measured"][()], "o", color=f"C{i}", mfc="none",
                   label=f"{kind.upper()}, simulated")  # fmt: skip
    ax[0].set_xlabel("mode frequency / shaper design frequency")
    ax[0].set_ylabel("residual vibration, shaped / unshaped")
    ax[0].set_title("6: shaper sensitivity (drum and vehicle, one mode)", fontsize=10)
    ax[0].legend(fontsize=8)
    for i, m in enumerate(g["critical"]):
        c = g["critical"][m]
        t = c["time"][()]
        for k, fac in enumerate(c["factors"][()]):
            ax[1].semilogy(t, c["modal_amplitude"][k], color=f"C{2 * i + k}",
                           label=f"{m}, {fac:g} kp_crit: sim")  # fmt: skip
            ax[1].semilogy(t, np.exp(c["predicted"][k] * (t - t[0])), "k:", lw=0.8)
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("|modal coordinate| / initial")
    ax[1].set_title("7: critical mode around kp_crit (dotted: eigenvalues)", fontsize=10)
    ax[1].legend(fontsize=8)
    s = g["rigid_step"]
    ax[2].plot(s["time"][()], s["response"][()], label="rigid loop, simulated")
    ax[2].plot(s["time"][()], s["exact"][()], "k:", label="closed form")
    ax[2].set_xlabel("t after the step [s]")
    ax[2].set_ylabel("v / V")
    ax[2].set_title(f"8: PI step, z = {s.attrs['zeta']:g}, wn = {s.attrs['wn']:g} rad/s",
                    fontsize=10)  # fmt: skip
    ax[2].legend(fontsize=8)
    w = g["windup"]
    t = w["time"][()]
    ax[3].plot(t, w["reference"][()], "k:", label="reference")
    styles = {"clamping": "-", "none": "--", "back_calculation": ":"}
    for opt in (o for o in w if isinstance(w[o], h5py.Group)):
        for k, fr in enumerate(w["fractions"][()]):
            ax[3].plot(t, w[opt]["speed"][k], color=f"C{k}", ls=styles.get(opt, "-."), lw=1,
                       label=f"{opt}, limit {fr:g} x peak")  # fmt: skip
    ax[3].set_xlabel("t [s]")
    ax[3].set_ylabel("vehicle speed [m/s]")
    ax[3].set_title("9: torque-limited ramp, clamping (-) and no anti-windup (--)", fontsize=10)
    ax[3].legend(fontsize=7)
    return [save_figure(fig, fig_dir / "verification_control.png")]
