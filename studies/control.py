"""Speed stability by design: the drive strategies compared on the towing loop.

    python -m studies.control                 # continuum model, 16 elements per span
    python -m studies.control --quick         # the 8-DOF model, fewer points
    python -m studies.control --workers 4 --scheduler tcp://head:8786   # a Dask cluster

Writes ``data/results/control.h5`` (layout: docs/control.md), the figures
``control_*.png`` beside it (drawn from the file) and prints the tables.  Parts:

1. **modes**: the loop's eigen-analysis at the vehicle's cruise position (frequency,
   damping, and the vibration the unshaped ramp leaves in the vehicle's speed), which
   picks the modes a shaper covers;
2. **strategies**: feed-forward (today), PI on the vehicle speed (non-collocated) and on
   the drive wheel's encoder (collocated), ZV / ZVD / EI shaping of the first mode and ZV
   of the three modes that matter, each at 1, 2, 3 and 4 m/s with the paper's 2 s ramp:
   cruise ripple (peak to peak over the 2 s cruise, relative to V), peak tension, peak
   torque, energy;
3. **trade-off**: ripple, peak torque and peak tension against the ramp time at 2 m/s
   (a strategy may not buy its ripple with a longer ramp: where it needs one, both show);
4. **robustness**: each strategy, designed on the nominal loop, with the tensioner
   stiffness and damping off by +-20 % and the vehicle mass at 100 and 1500 kg;
5. **gain map**: PI on the vehicle speed over (kp, ki): simulated ripple and the
   linearised loop's stability (largest real part, critical gain);
6. **targets** at 2 m/s: ripple <= 0.3 %, peak torque <= 1.2 x 1026 N m, peak tension <=
   the feed-forward case's, ripple <= 0.6 % with the tensioner stiffness +-20 %.

Every simulation goes through the sweep executor (:func:`studies.sweep.make_executor`:
local processes or a Dask cluster).  Importable: :class:`ControlConfig`, :func:`run`,
:func:`plot`, :func:`tables`, :func:`main`; nothing runs on import.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studies.cli import default_workers, interruptible
from studies.figures import save_figure

__all__ = [
    "STRATEGIES",
    "TARGETS",
    "ControlConfig",
    "ControlResult",
    "strategy_overrides",
    "case_metrics",
    "run",
    "tables",
    "plot",
    "main",
]

# name -> description; the overrides are built by strategy_overrides
STRATEGIES = {
    "feedforward": "rigid-loop feed-forward of the cosine ramp (today)",
    "pi_vehicle": "PI on the vehicle speed (non-collocated) + feed-forward",
    "pi_wheel": "PI on the drive wheel's encoder (collocated) + feed-forward",
    "zv": "ZV shaper of the first mode",
    "zvd": "ZVD shaper of the first mode",
    "ei": "EI shaper of the first mode (5 % tolerance)",
    "zv3": "ZV shapers of the three modes that matter, convolved",
    # issue 24: the torque limit on a shaped feed-forward without a controller
    "zv3_limited": "ZV shapers of the three modes, torque limited to the target (1231 N m)",
}

# at 2 m/s (issue 12)
TARGETS = {
    "ripple": 0.003,  # peak to peak over the cruise, relative to V
    "peak_torque": 1.2 * 1026.0,  # N m, 1.2 x the paper's
    "ripple_robust": 0.006,  # with the tensioner stiffness +-20 %
}


# N m, the limited shaper's torque limit: the torque target, rounded down to 0.1 N m
TORQUE_LIMIT = math.floor(10.0 * TARGETS["peak_torque"]) / 10.0


def _carriages(key: str, value: float) -> tuple[str, str]:
    return (f"towing_wheel.{key}={value!r}", f"guide_wheel.{key}={value!r}")


# the loop the nominal design runs on: the tensioners +-20 % (the paper gives neither) and
# the rig's range of vehicle masses
ROBUSTNESS = (
    ("stiffness -20 %", _carriages("carriage_stiffness", 8000.0)),
    ("stiffness +20 %", _carriages("carriage_stiffness", 12000.0)),
    ("damping -20 %", _carriages("carriage_damping", 1600.0)),
    ("damping +20 %", _carriages("carriage_damping", 2400.0)),
    ("vehicle 100 kg", ("vehicle.mass=100.0",)),
    ("vehicle 1500 kg", ("vehicle.mass=1500.0",)),
)


@dataclass(frozen=True, kw_only=True)
class ControlConfig:
    """What the study runs (SI units); :meth:`quick` gives the short version."""

    base: str = "paper"  # the loop's config: a TOML file or a shipped config's name
    # --set overrides of it for every case, before the study's own (STUDY_KEYS refused)
    overrides: tuple[str, ...] = ()
    model: str = "fe"  # "fe" (continuum) or "paper" (8-DOF)
    elements_per_span: int = 16
    dt: float = 1e-3  # s
    speeds: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)  # m/s
    strategies: tuple[str, ...] = tuple(STRATEGIES)
    pi_vehicle: tuple[float, float] = (2500.0, 1250.0)  # kp N m s/m, ki N m/m
    pi_wheel: tuple[float, float] = (1000.0, 500.0)
    ramp_times: tuple[float, ...] = (2.0, 2.2, 2.4, 2.6, 2.8, 3.0, 3.4)  # s, at 2 m/s
    tradeoff_strategies: tuple[str, ...] = ("feedforward", "pi_vehicle", "zv", "zvd", "ei", "zv3")
    robustness: tuple[str, ...] = tuple(lab for lab, _ in ROBUSTNESS)  # variants; (): none
    gain_kp: tuple[float, ...] = (500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0, 4000.0)
    gain_ki: tuple[float, ...] = (0.0, 500.0, 1000.0, 2000.0, 4000.0)
    # the linearised loop along the travel (issue 24): positions of the 8-DOF model and of
    # the continuum model, from the start of the cruise to its end
    travel_points: int = 37  # about 1 m apart: the critical kp has a minimum per mode
    travel_points_fe: int = 13
    design_margin: float = 2.0  # gain margin of the fixed PI design over the whole travel
    check_speeds: tuple[float, ...] = (1.0, 2.0, 4.0)  # m/s, its longest-cruise runs
    workers: int = field(default_factory=default_workers)  # local processes: the CPUs
    scheduler: str | None = None  # Dask scheduler address; None: local processes
    out: str = "data/results/control.h5"
    overwrite: bool = False  # replace an existing ``out`` (else it is an error)
    progress: bool = True

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {allowed}")

        check(self.model in ("fe", "paper"), "model", "'fe' or 'paper'")
        check(self.elements_per_span >= 2, "elements_per_span", ">= 2")
        check(self.dt > 0, "dt", "> 0 s")
        check(bool(self.speeds) and min(self.speeds) > 0, "speeds", "non-empty, > 0 m/s")
        check(2.0 in self.speeds, "speeds", "including 2.0 m/s (the targets' speed)")
        unknown = [s for s in (*self.strategies, *self.tradeoff_strategies) if s not in STRATEGIES]
        check(not unknown, "strategies", f"among {sorted(STRATEGIES)}")
        check("feedforward" in self.strategies, "strategies", "including 'feedforward'")
        check(bool(self.ramp_times) and min(self.ramp_times) > 0, "ramp_times", "> 0 s")
        check(2.0 in self.ramp_times, "ramp_times", "including the paper's 2.0 s")
        check(all(k > 0 for k in self.gain_kp), "gain_kp", "> 0")
        check(all(k >= 0 for k in self.gain_ki), "gain_ki", ">= 0")
        check(self.travel_points >= 11, "travel_points", ">= 11 (positions along the travel)")
        check(self.travel_points_fe >= 2, "travel_points_fe", ">= 2")
        check(self.design_margin > 1.0, "design_margin", "> 1 (a gain margin)")
        check(all(v > 0 for v in self.check_speeds), "check_speeds", "> 0 m/s")
        check(self.workers >= 1, "workers", ">= 1")
        labels = [lab for lab, _ in ROBUSTNESS]
        check(all(r in labels for r in self.robustness), "robustness", f"among {labels}")
        object.__setattr__(self, "overrides", tuple(self.overrides))
        from studies.cli import refuse_study_keys

        refuse_study_keys(self.overrides, study_keys(), "studies.control")

    @classmethod
    def quick(cls, **kw) -> ControlConfig:
        """The 8-DOF model (within 0.003 % of the continuum's cruise speeds), fewer points."""
        q = dict(
            model="paper",
            ramp_times=(2.0, 2.4, 2.8, 3.2),
            gain_kp=(1000.0, 2000.0, 3000.0, 4000.0),
            gain_ki=(0.0, 1000.0, 3000.0),
            travel_points_fe=5,  # the continuum model's eigenvalues cost 4 s a position
        )
        return cls(**(q | kw))


# ------------------------------------------------------------------------- the cases


def study_keys() -> dict[str, str]:
    """What the study sets itself, case by case, after the user's ``--set``: an override
    of one of these would be replaced without a word (key -> where its value comes from,
    for :func:`studies.cli.refuse_study_keys`)."""
    from fem import config as config_mod

    return {
        "system.model": "--model",
        "mesh.elements_per_span": "ControlConfig.elements_per_span",
        "tank.vehicle_start": "the positions along the travel",
        **dict.fromkeys(("load.speed", "load.ramp_time", "load.hold_time"), "each case's profile"),
        **dict.fromkeys(("solver.dt", "solver.t_end"), "ControlConfig.dt and the profiles"),
        **dict.fromkeys(("output.every", "output.fields"), "what the metrics read"),
        **{f"drive.{f.name}": "each strategy" for f in dataclasses.fields(config_mod.Drive)},
        **{
            f"{w}.{k}": "the robustness variants, relative to the paper's loop"
            for w in ("towing_wheel", "guide_wheel")
            for k in ("carriage_stiffness", "carriage_damping")
        },
    }


MODELS = ("paper", "fe")  # the travel's linearisation runs both


def check_config(cc: ControlConfig) -> None:
    """The loop's config (``cc.base`` with ``cc.overrides``) for both models, before
    anything runs: ``ValueError`` naming a bad key or value, or ``--config`` if it is not
    a towing loop (the strategies drive its W1)."""
    from fem import config as config_mod

    kind = config_mod.load(cc.base, list(cc.overrides)).system.kind
    if kind != "towing_loop":
        raise ValueError(
            f"--config {cc.base}: system.kind = {kind!r}; the control study drives the towing "
            "loop's W1 (system.kind = 'towing_loop')"
        )
    for model in MODELS:
        c2 = dataclasses.replace(cc, model=model)
        config_mod.load(cc.base, [*_user_sets(c2), f"system.model={model!r}"])


def _user_sets(cc: ControlConfig) -> list[str]:
    # a continuum-only key (the mesh, the planar cable's) is for the continuum runs: the
    # 8-DOF ones take it back to its default, which they accept
    from fem import config as config_mod

    return config_mod.shared_overrides(cc.model, MODELS, cc.overrides) if cc.overrides else []


def _base_sets(cc: ControlConfig) -> list[str]:
    return [
        *_user_sets(cc),
        f"system.model={cc.model!r}",
        # the 8-DOF model has no mesh (a mesh key is an error there)
        *([f"mesh.elements_per_span={cc.elements_per_span}"] if cc.model != "paper" else []),
        f"solver.dt={cc.dt!r}",
        "output.every=1",
        'output.fields="spans"',
    ]


def _profile_sets(speed: float, ramp: float, hold: float = 2.0) -> list[str]:
    return [
        f"load.speed={float(speed)!r}",
        f"load.ramp_time={float(ramp)!r}",
        f"load.hold_time={float(hold)!r}",
        f"solver.t_end={float(2 * ramp + hold)!r}",  # the whole profile
    ]


def _floats(xs) -> str:
    return "[" + ", ".join(repr(float(x)) for x in xs) + "]"


def strategy_overrides(
    name: str, cc: ControlConfig, modes: Sequence[tuple[float, float]] = ()
) -> list[str]:
    """The [drive] overrides of a strategy; shapers get their modes given (``modes``: the
    nominal loop's, so that a perturbed loop keeps the nominal design)."""
    if name == "feedforward":
        return []
    if name in ("pi_vehicle", "pi_wheel"):
        kp, ki = cc.pi_vehicle if name == "pi_vehicle" else cc.pi_wheel
        return [
            'drive.controller="pi"',
            f'drive.measure="{name.split("_")[1]}"',
            f"drive.kp={float(kp)!r}",
            f"drive.ki={float(ki)!r}",
        ]
    if name == "zv3_limited":
        return [*strategy_overrides("zv3", cc, modes), f"drive.torque_limit={TORQUE_LIMIT!r}"]
    kind = "zv" if name == "zv3" else name
    n = 3 if name == "zv3" else 1
    sets = [f'drive.shaper="{kind}"']
    if modes:
        m = list(modes)[:n]
        sets += [f"drive.shaper_frequency={_floats(f for f, _ in m)}"]
        sets += [f"drive.shaper_damping={_floats(z for _, z in m)}"]
    else:
        sets += [f"drive.shaper_modes={n}"]
    return sets


def case_metrics(base: str, sets: Sequence[str], name: str = "") -> dict:
    """Run one case (pure function of its config) and return its metrics:
    ripple (relative), ripple_abs (m/s), peak_tension (N), peak_torque (N m), energy (J,
    net work of the drive), energy_positive (J, what the drive delivered), mean cruise
    speed, a decimated vehicle-speed history, and the status (``ok``: the run ended);
    ``run_status`` is the run's own (``complete``, or ``complete, audit failed: ...``) and
    ``notes`` its warnings, one line each naming the case (``name``)."""
    import warnings

    from fem import config as config_mod
    from studies.run import case_warnings
    from studies.run import run as run_one

    cfg = config_mod.load(base, list(sets))
    t0 = _time.perf_counter()
    notes: list[str] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with case_warnings(name or ", ".join(sets), notes):
                res = run_one(cfg)
    except Exception as exc:  # an unstable gain: reported as such
        return {"status": f"failed: {type(exc).__name__}: {exc}", "wall": _time.perf_counter() - t0}
    s, d = res.summary, res.data
    V = cfg.load.speed
    spans = [k.removeprefix("max_tension_") for k in s if k.startswith("max_tension_")]
    torque = d["W1/torque"]
    power = torque * d["W1/rate"]
    stride = max(1, int(round(0.01 / cfg.solver.dt)))
    return {
        "status": "ok",
        "ripple": (s["cruise_speed_max"] - s["cruise_speed_min"]) / V,
        "ripple_abs": s["cruise_speed_max"] - s["cruise_speed_min"],
        "cruise_speed_mean": s["cruise_speed_mean"],
        "peak_tension": max(s[f"max_tension_{n}"] for n in spans),
        "peak_torque": float(np.abs(torque).max()),
        "energy": float(res.audit.work["torque"]) if res.audit else float("nan"),
        "energy_positive": float(np.trapezoid(np.maximum(power, 0.0), res.time)),
        "saturated_time": float(s.get("saturated_time", 0.0)),
        "audit_relative": float(s.get("audit_relative", float("nan"))),
        "warnings": len(caught) + len(notes),
        "run_status": res.status,
        "notes": tuple(notes),
        "time": res.time[::stride],
        "speed": d["vehicle/velocity"][::stride],
        "wall": _time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------- the study


@dataclass
class ControlResult:
    """Everything the study computed (arrays by strategy x speed, ramp, variant, gains)."""

    config: ControlConfig
    modes: dict[float, list] = field(default_factory=dict)  # speed -> [(f, z, residual m/s)]
    strategies: dict[tuple[str, float], dict] = field(default_factory=dict)  # (name, V)
    tradeoff: dict[tuple[str, float], dict] = field(default_factory=dict)  # (name, ramp)
    robustness: dict[tuple[str, str], dict] = field(default_factory=dict)  # (name, variant)
    robust_ramp: float = float("nan")  # s, the longer ramp of the robust design also tested
    gain: dict[tuple[float, float], dict] = field(default_factory=dict)  # (kp, ki)
    gain_growth: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # max Re, 1/s
    growth_fine: tuple = ()  # (kp (n,), ki (m,), max Re (n, m)) on a fine grid
    gain_critical: dict[float, float] = field(default_factory=dict)  # ki/kp -> kp_crit
    critical_mode: float = float("nan")  # Hz
    growth_cruise: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # at cruise
    worst_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # m
    cruise_position: float = float("nan")  # m from W2, where the modes are analysed
    travel: dict[str, TravelAnalysis] = field(default_factory=dict)  # model -> analysis
    design: tuple[float, float] = (float("nan"), float("nan"))  # (kp, ki), fixed PI
    schedule: GainSchedule | None = None  # the scheduled PI design (issue 24)
    recommendation: str = ""  # "fixed" or "schedule" (:func:`recommend`)
    checks: dict[tuple[str, float], dict] = field(default_factory=dict)  # (design, V)
    wall: float = 0.0
    warnings: list[str] = field(default_factory=list)  # the runs', one line each naming it

    @property
    def failed_checks(self) -> int:
        """Runs that ended but whose results failed a check (the energy audit)."""
        return sum(
            _failed_checks(m)
            for part in (self.strategies, self.tradeoff, self.robustness, self.gain)
            for m in part.values()
        )


def _modes(cc: ControlConfig, speed: float, ramp: float) -> list[tuple[float, float, float]]:
    """(frequency Hz, damping, residual m/s) of the loop's modes at cruise, ranked by the
    vibration the unshaped ramp leaves in the vehicle speed (fem.linearise)."""
    from fem import config as config_mod
    from fem.linearise import cruise_linearisation, modal_residuals
    from studies.run import build_model

    cfg = config_mod.load(cc.base, [*_base_sets(cc), *_profile_sets(speed, ramp)])
    model, lin, _ = cruise_linearisation(cfg, build_model)
    res = modal_residuals(lin, model.drive, cfg.load.ramp_time)
    return [(m.frequency, m.damping, a) for m, a in res if m.damping <= 0.7]


def _gain_stability(cc: ControlConfig) -> tuple[np.ndarray, float]:
    """Largest real part of the linearised closed loop (continuous controller) at the one
    cruise position of the 2 m/s, 2 s profile, for every (kp, ki) of the map, and that
    position (m from W2): what the map judged by before issue 24."""
    from fem import config as config_mod
    from fem.linearise import cruise_config, cruise_linearisation
    from studies.run import build_model

    sets = [*_base_sets(cc), *_profile_sets(2.0, 2.0), *strategy_overrides("pi_vehicle", cc)]
    cfg = config_mod.load(cc.base, sets)
    _, lin, _ = cruise_linearisation(cfg, build_model)
    G = np.array([[growth_rate(lin, kp, ki) for ki in cc.gain_ki] for kp in cc.gain_kp])
    return G, float(cruise_config(cfg).tank.vehicle_start)


# ------------------------------------------------------------------------- the travel


MODEL_NAMES = {"paper": "8-DOF model", "fe": "continuum model"}
DESIGN_RATIO = 0.5  # 1/s, ki / kp of the critical-gain scan and of the recommended design


def travel_span(cc: ControlConfig) -> tuple[float, float]:
    """(start, end) in m from W2 of the cruise over the travel: from where the vehicle
    starts to cruise to where it stops, for the longest cruise the tank allows at each of
    ``cc.check_speeds`` and 2 m/s (the reference profile, ``fem.config.reference_travel``:
    a ramp covers V t_r / 2), their union: the positions the loop cruises through."""
    from fem import config as config_mod

    cfg = config_mod.load(cc.base, _user_sets(cc))
    ramp = 2.0
    v_min = min((*cc.check_speeds, 2.0))
    limit = cfg.tank.length - cfg.towing_wheel.radius  # fem.config: W1's rim
    start = cfg.tank.vehicle_start + config_mod.reference_travel(ramp, v_min, ramp, 0.0)
    return start, limit - 0.5 * v_min * ramp


def travel_positions(cc: ControlConfig, n: int | None = None) -> np.ndarray:
    """``n`` (default ``cc.travel_points``) vehicle positions (m from W2), evenly spaced
    from the start of the cruise to its end (:func:`travel_span`)."""
    start, end = travel_span(cc)
    return np.linspace(start, end, cc.travel_points if n is None else n)


def linearisation_at(cc: ControlConfig, model: str, position: float, speed: float = 2.0):
    """The loop of ``model`` with PI on the vehicle speed linearised with the vehicle at
    ``position`` (m from W2) in steady rigid motion at ``speed`` (drag linearised there)."""
    from fem import config as config_mod
    from fem.linearise import linearise, rigid_velocity
    from studies.run import build_model

    c2 = dataclasses.replace(cc, model=model)
    sets = [
        *_base_sets(c2),
        *_profile_sets(speed, 2.0),
        *strategy_overrides("pi_vehicle", c2),
        f"tank.vehicle_start={float(position)!r}",
        # linearised there, not run: a run of a few steps keeps the travel check satisfied
        # to the end of the tank
        f"solver.t_end={10 * cc.dt!r}",
    ]
    m = build_model(config_mod.load(cc.base, sets))
    return linearise(m, None, rigid_velocity(m, speed))


def growth_rate(lin, kp: float, ki: float, floor: float = 1e-6) -> float:
    """Largest real part (1/s) of the closed loop's eigenvalues at (kp, ki), the rigid
    rotation's zero (|lambda| < floor) left out."""
    lam = lin.with_gains(kp, ki).eigenvalues()
    return float(lam[np.abs(lam) > floor].real.max())


def least_damping(lin, kp: float, ki: float, floor: float = 1e-6) -> float:
    """The least damping ratio -Re lambda / |lambda| of the closed loop at (kp, ki) over
    its eigenvalues (a real one counts as 1 or -1); below 0: unstable."""
    lam = lin.with_gains(kp, ki).eigenvalues()
    lam = lam[np.abs(lam) > floor]
    return float((-lam.real / np.abs(lam)).min())


@dataclass
class TravelAnalysis:
    """The linearised loop of one model along the travel (arrays over ``position``)."""

    model: str
    position: np.ndarray  # m from W2
    critical_kp: np.ndarray  # N m s/m, at ki = DESIGN_RATIO kp
    critical_frequency: np.ndarray  # Hz, the mode that crosses
    min_kp: float = float("nan")  # N m s/m, the least critical kp, refined between points
    min_position: float = float("nan")  # m, where it is
    least_damping: dict[str, np.ndarray] = field(default_factory=dict)  # design -> (n,)
    lins: list = field(default_factory=list, repr=False)


def travel_analysis(
    cc: ControlConfig, model: str, positions: Sequence[float], refine: bool = True
) -> TravelAnalysis:
    """Critical kp (ki = kp / 2) of the linearised loop at each position and its least
    value over the travel, refined (``refine``) around each local minimum of the grid by
    a bounded scalar search: the critical kp falls from the start, and has a minimum for
    each mode that crosses in turn (3.8 Hz at 22 m, 4.6 Hz at 28 m on the paper's loop),
    so that a grid alone would overstate the margin."""
    from scipy.optimize import minimize_scalar

    from fem.linearise import critical_gain

    def crit(s: float, lin=None):
        lin = linearisation_at(cc, model, s) if lin is None else lin
        kc, mode = critical_gain(lin, DESIGN_RATIO, kp_min=10.0, kp_max=2e4, rtol=1e-7)
        return lin, kc, (mode.frequency if mode is not None else float("nan"))

    pos = np.asarray(positions, float)
    out = [crit(s) for s in pos]
    kc = np.array([o[1] for o in out])
    ta = TravelAnalysis(model, pos, kc, np.array([o[2] for o in out]), lins=[o[0] for o in out])
    i = int(np.argmin(kc))
    ta.min_kp, ta.min_position = float(kc[i]), float(pos[i])
    # every local minimum of the grid: the curve has several (one per crossing mode), and
    # the least between two points may lie at another than the grid's least
    for i in range(len(pos) if refine else 0):
        if len(pos) < 3 or kc[i] > min(kc[max(i - 1, 0)], kc[min(i + 1, len(pos) - 1)]):
            continue
        lo, hi = pos[max(i - 1, 0)], pos[min(i + 1, len(pos) - 1)]
        r = minimize_scalar(
            lambda s: crit(s)[1], bounds=(lo, hi), method="bounded",
            # 2 cm: the critical kp is flat at its minimum (+1.7 % 1 m either side of 22.3 m
            # on the 8-DOF model: 2 cm off costs 1e-5)
            options={"xatol": 0.02, "maxiter": 20},
        )  # fmt: skip
        if r.fun < ta.min_kp:
            ta.min_kp, ta.min_position = float(r.fun), float(r.x)
    return ta


def fixed_design(analyses: Sequence[TravelAnalysis], margin: float) -> tuple[float, float]:
    """(kp, ki) of the fixed PI design: the least critical kp over the travel and the
    models divided by the gain margin, rounded down to 10 N m s/m, ki = kp / 2."""
    kmin = min(a.min_kp for a in analyses)
    kp = 10.0 * math.floor(kmin / margin / 10.0)
    return kp, DESIGN_RATIO * kp


@dataclass(frozen=True)
class GainSchedule:
    """A scheduled PI design: gains at positions along the travel (arrays, m from W2)."""

    position: np.ndarray  # m
    kp: np.ndarray  # N m s/m
    ki: np.ndarray  # N m/m
    margin: float  # the least gain margin over every analysed position of both models

    def at(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(kp, ki) at x, linear between the points, held beyond (as fem.drive does)."""
        return np.interp(x, self.position, self.kp), np.interp(x, self.position, self.ki)

    def overrides(self) -> list[str]:
        """The ``--set`` overrides of ``[drive.schedule]``."""
        return [
            f"drive.schedule.position={_floats(self.position)}",
            f"drive.schedule.kp={_floats(self.kp)}",
            f"drive.schedule.ki={_floats(self.ki)}",
        ]


def schedule_design(analyses: Sequence[TravelAnalysis], margin: float) -> GainSchedule:
    """The scheduled PI design: at each position of the first analysis (the 8-DOF model's
    grid), the least critical kp of the models there and at the two neighbouring positions
    (each model's curve interpolated linearly between its own positions) over the gain
    margin, rounded down to 10 N m s/m,
    ki = kp / 2.  Its achieved margin is the least ratio of a model's critical kp to the
    schedule's kp (interpolated as the drive does) over every analysed position of every
    model and each model's refined minimum: the curve between the points is checked, not
    assumed; where it falls below the margin the whole schedule is scaled down to keep it."""
    x = np.asarray(analyses[0].position, float)
    kc = np.min([np.interp(x, a.position, a.critical_kp) for a in analyses], axis=0)
    # each point takes the least of its neighbours too: between two points the drive
    # interpolates the gain linearly, and a critical kp that rises convexly between them
    # (towards W1) lies below the chord (margin 1.88 instead of 2 at 38.1 m, found at 150
    # positions); the least of the two ends bounds a monotone stretch from below, and a
    # minimum between the points is the refined one, checked below
    kc = np.minimum(kc, np.minimum(np.r_[kc[0], kc[:-1]], np.r_[kc[1:], kc[-1]]))

    def least_ratio(kp: np.ndarray) -> float:
        ratios = []
        for a in analyses:
            ratios += list(np.asarray(a.critical_kp) / np.interp(a.position, x, kp))
            ratios.append(a.min_kp / float(np.interp(a.min_position, x, kp)))
        return float(min(ratios))

    kp = 10.0 * np.floor(kc / margin / 10.0)
    r = least_ratio(kp)
    if r < margin:  # a minimum between the points: the whole schedule scaled down to it
        kp = 10.0 * np.floor(kp * (r / margin) / 10.0)
        r = least_ratio(kp)
    return GainSchedule(x, kp, DESIGN_RATIO * kp, r)


def recommend(res: ControlResult) -> str:
    """ "schedule" or "fixed": both keep the design margin over the whole travel, so the
    time simulation decides: the design with the lower worst ripple over the quarters and
    the checked speeds, if every one of its runs completed (the fixed design on a tie)."""

    def worst(name: str) -> float:
        ms = [res.checks.get((name, V)) for V in res.config.check_speeds]
        if not all(_ok(m) for m in ms):
            return math.inf
        return float(max(np.nanmax(m["ripple"]) for m in ms))

    return "schedule" if worst("schedule") < worst("fixed") else "fixed"


def _weak_points(critical_kp: np.ndarray, worst: np.ndarray) -> np.ndarray:
    """Indices of the positions where the loop is weakest: each local minimum of the
    critical kp, and each position that is a coarse cell's worst."""
    n = len(critical_kp)
    idx = {int(i) for i in worst.ravel()}
    for i in range(n):
        lo, hi = max(i - 1, 0), min(i + 1, n - 1)
        if critical_kp[i] <= min(critical_kp[lo], critical_kp[hi]):
            idx.add(i)
    return np.array(sorted(idx))


def gain_stability_travel(
    cc: ControlConfig, lins: Sequence, positions: np.ndarray, critical_kp: np.ndarray | None = None
):
    """The gain map judged over the travel: for each (kp, ki) of the map, the largest real
    part over every analysed position and the position where it is largest (the worst);
    the same over a fine grid of the map's ranges; the least critical kp over the travel
    for a few ki / kp ratios and the frequency of the mode crossing at ki = kp / 2.

    With ``critical_kp`` (ki = kp / 2, at ``positions``) the fine grid and the ratios are
    judged at the weak points only (:func:`_weak_points`: the local minima of the critical
    kp and the coarse cells' worst positions): on the continuum model every position costs
    41 x 31 eigenvalue problems of order 101 for the fine grid alone (a minute each), and the
    loop's stability limit is set where it is weakest.  The coarse cells are judged at every
    position whatever.
    """
    from fem.linearise import critical_gain

    def worst(kp, ki, subset):
        g = [growth_rate(lins[i], kp, ki) for i in subset]
        j = int(np.argmax(g))
        return g[j], positions[subset[j]]

    every = np.arange(len(lins))
    cells = [[worst(kp, ki, every) for ki in cc.gain_ki] for kp in cc.gain_kp]
    G = np.array([[c[0] for c in row] for row in cells])
    W = np.array([[c[1] for c in row] for row in cells])
    weak = every
    if critical_kp is not None:
        W_idx = np.array([[int(np.argmin(np.abs(positions - w))) for w in row] for row in W])
        weak = _weak_points(np.asarray(critical_kp), W_idx)
    kpf = np.linspace(min(cc.gain_kp), max(cc.gain_kp), 41)
    kif = np.linspace(min(cc.gain_ki), max(cc.gain_ki), 31)
    Gf = np.array([[worst(kp, ki, weak)[0] for ki in kif] for kp in kpf])
    crit, freq = {}, float("nan")
    for r in (0.0, 0.5, 1.0, 2.0, 4.0):
        best = (float("inf"), None)
        for i in weak:
            kc, mode = critical_gain(lins[i], r, kp_min=10.0, kp_max=2e4, rtol=1e-7)
            if kc < best[0]:
                best = (kc, mode)
        crit[r] = best[0]
        if r == 0.5 and best[1] is not None:
            freq = best[1].frequency
    return G, W, crit, freq, (kpf, kif, Gf)


def execute_cases(
    pool,
    cases: dict,
    *,
    fn=None,
    desc: str = "",
    progress: bool = False,
    warnings: list | None = None,
    drop: tuple[str, ...] = (),
) -> dict:
    """Run ``fn(base, sets, label)`` (default :func:`case_metrics`) for each case of
    ``cases`` (key -> (base, sets, label)) on ``pool`` (a :func:`studies.sweep.
    make_executor`): key -> its result.  A worker that itself failed gives ``{"status":
    "failed: <type>: <message>"}``.  Each result's ``notes`` join ``warnings`` (if given)
    and its keys in ``drop`` are removed as it arrives; a progress bar when ``progress``
    and there are cases."""
    fn = case_metrics if fn is None else fn
    bar = None
    if progress and cases:
        from studies.cli import progress_bar

        bar = progress_bar(total=len(cases), desc=desc, unit="run")
    futs = {pool.submit(fn, b, list(s), lab): k for k, (b, s, lab) in cases.items()}
    done: dict = {}
    for fut in pool.as_completed(list(futs)):
        k = futs[fut]
        try:
            m = fut.result()
        except Exception as exc:  # the worker itself failed
            m = {"status": f"failed: {type(exc).__name__}: {exc}"}
        for key in drop:
            m.pop(key, None)
        if warnings is not None:
            warnings.extend(m.get("notes", ()))
        done[k] = m
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return done


def quarter_metrics(base: str, sets: Sequence[str], name: str = "") -> dict:
    """Run one long-cruise case and return, per quarter of the cruise's travel (from the
    end of the ramp up to the start of the ramp down, by the vehicle's position), the
    ripple (peak to peak of the vehicle speed there, relative to V) and the peak tension
    anywhere in the loop (N) while the vehicle is there; also the whole run's peak
    tension and the quarters' edges (m from W2).  ``status``: ``ok`` if the run ended."""
    import warnings

    from fem import config as config_mod
    from studies.run import case_warnings
    from studies.run import run as run_one

    cfg = config_mod.load(base, list(sets))
    ld = cfg.load
    notes: list[str] = []
    s0 = cfg.tank.vehicle_start
    a = s0 + config_mod.reference_travel(ld.ramp_time, ld.speed, ld.ramp_time, ld.hold_time)
    b = a + ld.speed * ld.hold_time
    edges = np.linspace(a, b, 5)
    nan4 = np.full(4, np.nan)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an unstable design strains the rope: expected
            with case_warnings(name or ", ".join(sets), notes):
                res = run_one(cfg)
    except Exception as exc:  # an unstable design: reported as such
        return {"status": f"failed: {type(exc).__name__}: {exc}", "edges": edges,
                "ripple": nan4, "peak_tension": nan4, "run_peak_tension": float("nan")}  # fmt: skip
    d, t = res.data, res.time
    x = s0 + d["vehicle/position"]
    v = d["vehicle/velocity"]
    spans = sorted({k.split("/")[1] for k in d if k.startswith("spans/")})
    T = np.max([d[f"spans/{n}/tension_max"] for n in spans], axis=0)
    cruise = (t >= ld.ramp_time) & (t <= ld.ramp_time + ld.hold_time)
    rip, ten = nan4.copy(), nan4.copy()
    for q in range(4):
        sel = cruise & (x >= edges[q]) & (x <= edges[q + 1])
        if sel.any():
            rip[q] = (v[sel].max() - v[sel].min()) / ld.speed
            ten[q] = T[sel].max()
    return {"status": "ok", "edges": edges, "ripple": rip, "peak_tension": ten,
            "run_peak_tension": float(T.max())}  # fmt: skip


def longest_hold(cc: ControlConfig, speed: float, ramp: float = 2.0) -> float:
    """The longest cruise (s) the tank allows at ``speed`` after a ``ramp`` s ramp: the
    profile's travel V (t_r + t_h) ends a wheel radius short of W1 (fem.config's check),
    less 1 mm of travel for round-off."""
    from fem import config as config_mod

    cfg = config_mod.load(cc.base, _user_sets(cc))
    room = cfg.tank.length - cfg.towing_wheel.radius - cfg.tank.vehicle_start - 1e-3
    # a whole number of steps (fem.config: dt divides t_end = 2 t_r + t_h)
    hold = round(cc.dt * math.floor((room / speed - ramp) / cc.dt), 12)
    if hold < 0.0:
        raise ValueError(
            f"check_speeds: {speed:g} m/s has no cruise in the tank (two {ramp:g} s ramps "
            f"cover {speed * ramp:.4g} m, the vehicle has {room:.4g} m); at most "
            f"{room / ramp:.4g} m/s"
        )
    return hold


def check_sets(
    cc: ControlConfig, gains: tuple[float, float] | GainSchedule, speed: float
) -> list[str]:
    """The overrides of a long-cruise check of PI on the vehicle speed at ``gains`` (fixed,
    or a :class:`GainSchedule`)."""
    if isinstance(gains, GainSchedule):
        drive = [*strategy_overrides("pi_vehicle", cc)[:2], *gains.overrides()]
    else:
        drive = strategy_overrides("pi_vehicle", dataclasses.replace(cc, pi_vehicle=gains))
    return [*_base_sets(cc), *_profile_sets(speed, 2.0, longest_hold(cc, speed)), *drive]


def run(cc: ControlConfig) -> ControlResult:
    """Run the study, write ``cc.out`` and return the results.

    An existing ``cc.out`` is an error (``FileExistsError``, before anything runs) unless
    ``cc.overwrite``; it is then replaced only when the study has finished (written under
    a temporary name and renamed), so a failed study leaves the earlier file as it was.
    """
    from fem import config as config_mod
    from studies.cli import check_new_output
    from studies.sweep import make_executor

    out_path = check_new_output(cc.out, cc.overwrite)
    check_config(cc)
    t_start = _time.perf_counter()
    res = ControlResult(config=cc)
    for V in cc.speeds:
        res.modes[V] = _modes(cc, V, 2.0)
    tr_modes = {r: _modes(cc, 2.0, r) for r in cc.ramp_times}
    nominal = lambda V: [(f, z) for f, z, _ in res.modes[V]]  # noqa: E731

    base = [*_base_sets(cc)]
    jobs: dict[tuple, list[str]] = {}
    for name in cc.strategies:
        for V in cc.speeds:
            jobs[("strategies", name, V)] = [
                *base,
                *_profile_sets(V, 2.0),
                *strategy_overrides(name, cc, nominal(V)),
            ]
    for name in cc.tradeoff_strategies:
        for r in cc.ramp_times:
            m = [(f, z) for f, z, _ in tr_modes[r]]
            jobs[("tradeoff", name, r)] = [
                *base,
                *_profile_sets(2.0, r),
                *strategy_overrides(name, cc, m),
            ]
    for kp in cc.gain_kp:
        for ki in cc.gain_ki:
            c2 = dataclasses.replace(cc, pi_vehicle=(kp, ki))
            jobs[("gain", kp, ki)] = [
                *base,
                *_profile_sets(2.0, 2.0),
                *strategy_overrides("pi_vehicle", c2),
            ]

    for V in cc.check_speeds:  # the long-cruise checks' profiles, before anything runs
        config_mod.load(cc.base, check_sets(cc, cc.pi_vehicle, V))

    def execute(pool, todo: dict[tuple, list[str]], desc: str) -> dict[tuple, dict]:
        from fem import config as config_mod

        # one run per distinct config; every config validated before anything runs
        distinct: dict[tuple, tuple] = {}
        for key, sets in todo.items():
            config_mod.load(cc.base, sets)
            distinct.setdefault(tuple(sets), key)
        cases = {s: (cc.base, s, _case_label(cc, k)) for s, k in distinct.items()}
        done = execute_cases(pool, cases, desc=desc, progress=cc.progress, warnings=res.warnings)
        return {key: done[tuple(sets)] for key, sets in todo.items()}

    with make_executor(cc.workers, cc.scheduler) as pool:
        # inside: an unreachable scheduler is reported before the analysis, not after
        _travel(cc, res)
        _run_cases(cc, res, jobs, tr_modes, base, lambda todo, desc: execute(pool, todo, desc))
        checks = {
            (name, V): check_sets(cc, gains, V)
            for name, gains in designs(res)
            for V in cc.check_speeds
        }
        for sets in checks.values():
            config_mod.load(cc.base, sets)  # every config valid before anything runs
        cases = {
            k: (cc.base, sets, f"{k[0]} PI, V={k[1]:g} m/s, longest") for k, sets in checks.items()
        }
        res.checks.update(execute_cases(pool, cases, fn=quarter_metrics))
        res.recommendation = recommend(res)
    study = res.travel[cc.model]
    G, W, crit, freq, fine = gain_stability_travel(
        cc, study.lins, study.position, study.critical_kp
    )
    res.gain_growth, res.worst_position, res.gain_critical = G, W, crit
    res.critical_mode, res.growth_fine = freq, fine
    res.growth_cruise, res.cruise_position = _gain_stability(cc)
    res.wall = _time.perf_counter() - t_start
    import os

    tmp = out_path.with_name(out_path.name + ".tmp")
    try:
        _write(tmp, res)
        os.replace(tmp, out_path)
    finally:
        tmp.unlink(missing_ok=True)
    return res


def _travel(cc: ControlConfig, res: ControlResult) -> None:
    """The loop of both models along the travel, the fixed design it gives and the least
    damping at today's gains and at that design."""
    for model, n in (("paper", cc.travel_points), ("fe", cc.travel_points_fe)):
        # a coarse grid (the continuum model's in --quick) is not refined: it is a check
        # on the 8-DOF model's, within 1 % of it
        res.travel[model] = travel_analysis(cc, model, travel_positions(cc, n), n >= 11)
    res.design = fixed_design(list(res.travel.values()), cc.design_margin)
    res.schedule = schedule_design([res.travel["paper"], res.travel["fe"]], cc.design_margin)
    for ta in res.travel.values():
        for name, (kp, ki) in (("today", cc.pi_vehicle), ("fixed", res.design)):
            ta.least_damping[name] = np.array([least_damping(lin, kp, ki) for lin in ta.lins])
        kp, ki = res.schedule.at(ta.position)
        ta.least_damping["schedule"] = np.array(
            [least_damping(lin, a, b) for lin, a, b in zip(ta.lins, kp, ki, strict=True)]
        )


def designs(res: ControlResult) -> list[tuple[str, tuple[float, float] | GainSchedule]]:
    """The designs checked over the longest cruise, in the file's order."""
    return [("fixed", res.design), ("schedule", res.schedule), ("today", res.config.pi_vehicle)]


def _run_cases(cc, res, jobs, tr_modes, base, execute) -> None:
    """The runs: strategies, trade-off and gain map in one batch, then the robustness runs
    (which need the trade-off's least ramp)."""
    out = execute(jobs, "control")
    for key, m in out.items():
        if key[0] == "strategies":
            res.strategies[(key[1], key[2])] = m
        elif key[0] == "tradeoff":
            res.tradeoff[(key[1], key[2])] = m
        else:
            res.gain[(key[1], key[2])] = m

    if cc.robustness:
        # beside the paper's ramp, the robust design at the least ramp of the trade-off grid
        # where it meets the nominal targets (known only now)
        ramps = [2.0]
        least = _least_ramp(res, "zv3")
        if "zv3" in cc.tradeoff_strategies and math.isfinite(least) and least != 2.0:
            ramps.append(least)
            res.robust_ramp = least
        rjobs: dict[tuple, list[str]] = {}
        for r in ramps:
            m = [(f, z) for f, z, _ in tr_modes[r]]
            names = cc.strategies if r == 2.0 else ("zv3",)
            for name in names:
                for label, extra in ROBUSTNESS:
                    if label not in cc.robustness:
                        continue
                    rjobs[(name, r, label)] = [
                        *base,
                        *_profile_sets(2.0, r),
                        *strategy_overrides(name, cc, m),
                        *extra,
                    ]
        for (name, r, label), m in execute(rjobs, "robustness").items():
            tag = name if r == 2.0 else f"{name} @ {r:g} s"
            res.robustness[(tag, label)] = m


# -------------------------------------------------------------------------- analysis


def _ok(m: dict | None) -> bool:
    return m is not None and m.get("status") == "ok"


def _failed_checks(m: dict | None) -> bool:
    """The run ended, but its results failed a check (the energy audit): its metrics are
    kept, and marked."""
    from studies.run import judged_failed

    return _ok(m) and judged_failed(m.get("run_status", "complete"))


def _case_label(cc: ControlConfig, key: tuple) -> str:
    """A run in a message: ``strategy zv3, V=2 m/s, ramp 2 s, fe N=16``."""
    model = "8-DOF model" if cc.model == "paper" else f"fe N={cc.elements_per_span}"
    if key[0] == "strategies":
        return f"strategy {key[1]}, V={key[2]:g} m/s, ramp 2 s, {model}"
    if key[0] == "tradeoff":
        return f"strategy {key[1]}, V=2 m/s, ramp {key[2]:g} s, {model}"
    if key[0] == "gain":
        return f"pi_vehicle kp={key[1]:g}, ki={key[2]:g}, V=2 m/s, ramp 2 s, {model}"
    name, ramp, variant = key  # robustness
    return f"strategy {name}, V=2 m/s, ramp {ramp:g} s, {variant}, {model}"


def _reference_tension(res: ControlResult) -> float:
    """The peak tension of the feed-forward case at 2 m/s and the paper's ramp."""
    m = res.strategies.get(("feedforward", 2.0))
    return m["peak_tension"] if _ok(m) else float("nan")


def _meets(res: ControlResult, m: dict | None) -> bool:
    if not _ok(m):
        return False
    return (
        m["ripple"] <= TARGETS["ripple"]
        and m["peak_torque"] <= TARGETS["peak_torque"]
        and m["peak_tension"] <= _reference_tension(res)
    )


def _least_ramp(res: ControlResult, name: str) -> float:
    """The shortest ramp of the trade-off grid at which ``name`` meets the three nominal
    targets (ripple, peak torque, peak tension), inf if none."""
    for r in sorted(res.config.ramp_times):
        if _meets(res, res.tradeoff.get((name, r))):
            return r
    return float("inf")


def _target_row(res: ControlResult, label: str, m: dict | None, robust_name: str, least) -> dict:
    if not _ok(m):
        return {"strategy": label, "status": (m or {}).get("status", "missing")}
    rob = [
        res.robustness.get((robust_name, lab)) for lab, _ in ROBUSTNESS if lab.startswith("stiff")
    ]
    rr = max((x["ripple"] for x in rob if _ok(x)), default=float("nan"))
    return {
        "strategy": label,
        "status": "ok",
        "ripple": m["ripple"],
        "ripple_ok": m["ripple"] <= TARGETS["ripple"],
        "peak_torque": m["peak_torque"],
        "torque_ok": m["peak_torque"] <= TARGETS["peak_torque"],
        "peak_tension": m["peak_tension"],
        "tension_ok": m["peak_tension"] <= _reference_tension(res),
        "ripple_robust": rr,
        "robust_ok": rr <= TARGETS["ripple_robust"],
        "least_ramp": least,
    }


def target_rows(res: ControlResult) -> list[dict]:
    """Per strategy at 2 m/s and the paper's ramp, and the robust design at its longer
    ramp: the four targets, each met or not, and the least ramp meeting the first three."""
    cc = res.config
    rows = []
    for name in cc.strategies:
        least = _least_ramp(res, name) if name in cc.tradeoff_strategies else float("nan")
        rows.append(_target_row(res, name, res.strategies.get((name, 2.0)), name, least))
    if math.isfinite(res.robust_ramp):
        r = res.robust_ramp
        tag = f"zv3 @ {r:g} s"
        rows.append(_target_row(res, tag, res.tradeoff.get(("zv3", r)), tag, r))
    return rows


def best_stable_feedback(res: ControlResult) -> tuple[float, float, float]:
    """(ripple, kp, ki) of the smallest simulated ripple over the gain map's points where
    the linearised loop is stable: what feedback alone can do."""
    cc = res.config
    best = (float("inf"), float("nan"), float("nan"))
    for i, kp in enumerate(cc.gain_kp):
        for j, ki in enumerate(cc.gain_ki):
            m = res.gain.get((kp, ki))
            if _ok(m) and res.gain_growth[i, j] < 0.0 and m["ripple"] < best[0]:
                best = (m["ripple"], kp, ki)
    return best


# ------------------------------------------------------------------------------ HDF5


def _ds(g, name: str, data, units: str, description: str, dims: tuple[str, ...] = ()):
    """A dataset on the named dimensions ``dims`` (a 1-D one named like its dimension is
    that dimension's coordinate): ``studies.results.write_array``."""
    from studies.results import write_array

    return write_array(g, name, data, units, description, dims)


METRICS = (
    ("ripple", "1", "cruise speed ripple, peak to peak over the cruise, relative to V"),
    ("ripple_abs", "m/s", "cruise speed ripple, peak to peak"),
    ("cruise_speed_mean", "m/s", "mean vehicle speed over the cruise"),
    ("peak_tension", "N", "largest tension anywhere in the loop"),
    ("peak_torque", "N m", "largest |torque| on W1"),
    ("energy", "J", "net work of the drive torque"),
    ("energy_positive", "J", "work delivered by the drive (positive power only)"),
    ("saturated_time", "s", "time the drive's torque was held by a torque or rate limit"),
)


def _metric_arrays(g, get, shape, dims: tuple[str, str]) -> None:
    for key, unit, what in METRICS:
        A = np.full(shape, np.nan)
        for idx in np.ndindex(*shape):
            m = get(idx)
            if _ok(m):
                # NaN for a metric the case did not give (metrics built by hand, in tests)
                A[idx] = m.get(key, np.nan)
        _ds(g, key, A, unit, what, dims)
    ok = np.zeros(shape, dtype=np.int8)
    checks = np.zeros(shape, dtype=np.int8)
    for idx in np.ndindex(*shape):
        ok[idx] = int(_ok(get(idx)))
        checks[idx] = int(_failed_checks(get(idx)))
    _ds(g, "ok", ok, "1", "1: the run completed", dims)
    _ds(
        g, "failed_checks", checks, "1",
        "1: the run completed but failed its energy audit (metrics kept, suspect)", dims,
    )  # fmt: skip


def _write(path: Path, res: ControlResult) -> None:
    """Layout: docs/control.md ('Output')."""
    import h5py

    from studies.results import mark_conventions, provenance

    cc = res.config
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs.update(provenance())
        mark_conventions(f)
        f.attrs["study"] = "studies.control"
        f.attrs["config"] = json.dumps(dataclasses.asdict(cc))
        f.attrs["wall_time"] = res.wall
        f.attrs["targets"] = json.dumps(TARGETS)
        f.attrs["reference_tension"] = _reference_tension(res)
        f.attrs["failed_checks"] = res.failed_checks  # runs that failed the energy audit

        g = f.create_group("modes")
        g.attrs["description"] = "oscillatory modes at cruise, ranked by the ramp's residual"
        for V, ms in res.modes.items():
            h = g.create_group(f"V{V:g}")
            h.attrs["speed"] = V
            _ds(h, "mode", np.arange(len(ms)), "1", "rank of the mode", ("mode",))
            for k, (key, unit, what) in enumerate(
                (
                    ("frequency", "Hz", "undamped frequency |lambda| / 2 pi"),
                    ("damping", "1", "damping ratio -Re lambda / |lambda|"),
                    ("residual", "m/s", "vehicle-speed vibration at ramp end"),
                )
            ):
                _ds(h, key, [m[k] for m in ms], unit, what, ("mode",))

        g = f.create_group("strategies")
        names, speeds = list(cc.strategies), list(cc.speeds)
        _ds(g, "strategy", names, "1", "drive strategy", ("strategy",))
        strategy = [STRATEGIES[n] for n in names]
        _ds(g, "descriptions", strategy, "1", "what the strategy is", ("strategy",))
        _ds(g, "speed", speeds, "m/s", "cruise speeds", ("speed",))
        _metric_arrays(
            g,
            lambda i: res.strategies.get((names[i[0]], speeds[i[1]])),
            (len(names), len(speeds)),
            ("strategy", "speed"),
        )
        h = g.create_group("histories")
        for n in names:
            m = res.strategies.get((n, 2.0))
            if _ok(m):
                s = h.create_group(n)
                _ds(s, "time", m["time"], "s", "time", ("time",))
                # not "speed": that is the coordinate of the strategies' tables, which
                # xarray's tree gives to the groups below them
                what = "vehicle speed at 2 m/s"
                _ds(s, "vehicle_speed", m["speed"], "m/s", what, ("time",))

        g = f.create_group("tradeoff")
        tn, ramps = list(cc.tradeoff_strategies), list(cc.ramp_times)
        _ds(g, "strategy", tn, "1", "drive strategy", ("strategy",))
        ramp = ("ramp_time",)
        _ds(g, "ramp_time", ramps, "s", "ramp time (the cruise follows it, 2 s long)", ramp)
        _metric_arrays(
            g,
            lambda i: res.tradeoff.get((tn[i[0]], ramps[i[1]])),
            (len(tn), len(ramps)),
            ("strategy", "ramp_time"),
        )
        _ds(
            g,
            "least_ramp",
            [_least_ramp(res, n) for n in tn],
            "s",
            "shortest ramp of the grid meeting ripple, torque and tension targets",
            ("strategy",),
        )

        if res.robustness:
            g = f.create_group("robustness")
            tags = {k[0] for k in res.robustness}
            rn = [n for n in names if n in tags] + sorted(t for t in tags if t not in names)
            labels = [lab for lab, _ in ROBUSTNESS if lab in cc.robustness]
            _ds(g, "strategy", rn, "1", "drive strategy (or design)", ("strategy",))
            _ds(g, "variant", labels, "1", "perturbation of the loop", ("variant",))
            g.attrs["robust_ramp"] = res.robust_ramp
            _metric_arrays(
                g,
                lambda i: res.robustness.get((rn[i[0]], labels[i[1]])),
                (len(rn), len(labels)),
                ("strategy", "variant"),
            )

        g = f.create_group("gain_map")
        g.attrs["description"] = "PI on the vehicle speed + feed-forward, 2 m/s, 2 s ramp"
        _ds(g, "kp", cc.gain_kp, "N m s/m", "proportional gain", ("kp",))
        _ds(g, "ki", cc.gain_ki, "N m/m", "integral gain", ("ki",))
        _metric_arrays(
            g,
            lambda i: res.gain.get((cc.gain_kp[i[0]], cc.gain_ki[i[1]])),
            (len(cc.gain_kp), len(cc.gain_ki)),
            ("kp", "ki"),
        )
        what = "largest Re lambda of the linearised loop over every position of the travel"
        _ds(g, "growth", res.gain_growth, "1/s", what, ("kp", "ki"))
        if res.worst_position.shape == res.gain_growth.shape:  # a study from run()
            what = "vehicle position (from W2) where the linearised loop is least stable"
            _ds(g, "worst_position", res.worst_position, "m", what, ("kp", "ki"))
            what = "largest Re lambda of the linearised loop at the one cruise position"
            _ds(g, "growth_cruise", res.growth_cruise, "1/s", what, ("kp", "ki"))
            g.attrs["cruise_position"] = res.cruise_position
        kpf, kif, Gf = res.growth_fine
        _ds(g, "kp_fine", kpf, "N m s/m", "fine grid of kp for the linearised loop", ("kp_fine",))
        _ds(g, "ki_fine", kif, "N m/m", "fine grid of ki for the linearised loop", ("ki_fine",))
        what = "largest Re lambda over the travel on the fine grid"
        _ds(g, "growth_fine", Gf, "1/s", what, ("kp_fine", "ki_fine"))
        ratios = sorted(res.gain_critical)
        crit = ("critical_ratio",)
        _ds(g, "critical_ratio", ratios, "1/s", "ki / kp of the critical-gain curve", crit)
        _ds(
            g,
            "critical_kp",
            [res.gain_critical[r] for r in ratios],
            "N m s/m",
            "least kp over the travel at which the linearised loop loses stability",
            crit,
        )
        g.attrs["critical_frequency"] = res.critical_mode
        best = best_stable_feedback(res)
        g.attrs["best_stable_ripple"] = best[0]
        g.attrs["best_stable_kp"] = best[1]
        g.attrs["best_stable_ki"] = best[2]

        if res.travel:
            _write_travel(f, res)

        rows = target_rows(res)
        g = f.create_group("targets")
        _ds(g, "strategy", [r["strategy"] for r in rows], "1", "strategy", ("strategy",))
        for key, unit in (
            ("ripple", "1"),
            ("peak_torque", "N m"),
            ("peak_tension", "N"),
            ("ripple_robust", "1"),
            ("least_ramp", "s"),
        ):
            what = key.replace("_", " ")
            _ds(g, key, [r.get(key, np.nan) for r in rows], unit, what, ("strategy",))
        for key in ("ripple_ok", "torque_ok", "tension_ok", "robust_ok"):
            _ds(g, key, [int(r.get(key, False)) for r in rows], "1", "1: target met", ("strategy",))


def _write_travel(f, res: ControlResult) -> None:
    """Groups ``travel/<model>`` (on ``position``) and ``design`` (on ``design``, ``speed``
    and ``quarter``): docs/control.md ('Output')."""
    cc = res.config
    g = f.create_group("travel")
    g.attrs["description"] = (
        "linearised loop with PI on the vehicle speed along the travel, steady motion at "
        "2 m/s, ki = kp / 2"
    )
    pos = ("position",)
    for model, ta in res.travel.items():
        h = g.create_group(model)
        h.attrs["model"] = MODEL_NAMES[model]
        _ds(h, "position", ta.position, "m", "vehicle position from W2", pos)
        what = "kp at which the linearised loop loses stability, ki = kp / 2"
        _ds(h, "critical_kp", ta.critical_kp, "N m s/m", what, pos)
        what = "undamped frequency of the mode that crosses"
        _ds(h, "critical_frequency", ta.critical_frequency, "Hz", what, pos)
        for name, gains in (("today", cc.pi_vehicle), ("fixed", res.design)):
            what = f"least damping ratio of the closed loop, kp = {gains[0]:g}, ki = {gains[1]:g}"
            _ds(h, f"least_damping_{name}", ta.least_damping[name], "1", what, pos)
        what = "least damping ratio of the closed loop, the scheduled gains at each position"
        _ds(h, "least_damping_schedule", ta.least_damping["schedule"], "1", what, pos)
        h.attrs["min_critical_kp"] = ta.min_kp
        h.attrs["min_critical_position"] = ta.min_position

    g = f.create_group("design")
    g.attrs["description"] = (
        "PI on the vehicle speed with the gain margin over the whole travel: fixed (the "
        "least critical kp over the travel and both models over the margin, ki = kp / 2) and "
        "scheduled (the critical kp at each position over the margin); checked over the "
        "longest cruise the tank allows against today's gains; attr recommendation"
    )
    kp_min = min(ta.min_kp for ta in res.travel.values())
    sch = res.schedule
    g.attrs.update(
        kp=res.design[0], ki=res.design[1], margin=cc.design_margin, min_critical_kp=kp_min,
        achieved_margin=kp_min / res.design[0], today_kp=cc.pi_vehicle[0],
        today_ki=cc.pi_vehicle[1], schedule_margin=sch.margin,
        recommendation=res.recommendation,
    )  # fmt: skip
    names, speeds = [n for n, _ in designs(res)], list(cc.check_speeds)
    what = "PI gains: the fixed design, the schedule (schedule_*), today's"
    _ds(g, "design", names, "1", what, ("design",))
    nan = float("nan")
    what = "proportional gain (NaN: the schedule's, schedule_kp)"
    _ds(g, "kp", [res.design[0], nan, cc.pi_vehicle[0]], "N m s/m", what, ("design",))
    what = "integral gain (NaN: the schedule's, schedule_ki)"
    _ds(g, "ki", [res.design[1], nan, cc.pi_vehicle[1]], "N m/m", what, ("design",))
    sp = ("schedule_point",)
    _ds(g, "schedule_point", np.arange(len(sch.position)), "1", "point of the schedule", sp)
    _ds(g, "schedule_position", sch.position, "m", "vehicle position from W2", sp)
    _ds(g, "schedule_kp", sch.kp, "N m s/m", "scheduled proportional gain", sp)
    _ds(g, "schedule_ki", sch.ki, "N m/m", "scheduled integral gain", sp)
    _ds(g, "speed", speeds, "m/s", "cruise speed", ("speed",))
    what = "cruise time of the longest run the tank allows"
    _ds(g, "hold_time", [longest_hold(cc, V) for V in speeds], "s", what, ("speed",))
    _ds(g, "quarter", [1, 2, 3, 4], "1", "quarter of the cruise's travel", ("quarter",))
    shape = (len(names), len(speeds), 4)
    dims = ("design", "speed", "quarter")
    for key, unit, what in (
        ("ripple", "1", "vehicle speed ripple, peak to peak in the quarter, relative to V"),
        ("peak_tension", "N", "largest tension in the loop while the vehicle is in the quarter"),
    ):
        A = np.full(shape, np.nan)
        for i, j in np.ndindex(*shape[:2]):
            A[i, j] = res.checks.get((names[i], speeds[j]), {}).get(key, np.nan)
        _ds(g, key, A, unit, what, dims)
    E = np.full((len(speeds), 5), np.nan)
    for j, V in enumerate(speeds):
        E[j] = res.checks.get(("fixed", V), {}).get("edges", np.nan)
    what = "edges of the quarters: vehicle position from W2"
    _ds(g, "quarter_edges", E, "m", what, ("speed", "edge"))
    ok = [[int(_ok(res.checks.get((n, V)))) for V in speeds] for n in names]
    _ds(g, "ok", np.array(ok, dtype=np.int8), "1", "1: the run completed", ("design", "speed"))


# ---------------------------------------------------------------------------- tables


def tables(path: str | Path) -> str:
    """The study's tables (Markdown) from its file."""
    import h5py

    out = []
    with h5py.File(path, "r") as f:
        T_ref = float(f.attrs["reference_tension"])
        g = f["modes"]
        out.append(
            "Modes at cruise (2 m/s), ranked by the vibration the 2 s ramp leaves in the "
            "vehicle speed:\n"
        )
        out.append("| f [Hz] | damping | residual [m/s] |\n|---:|---:|---:|")
        h = g["V2"]
        rows = zip(h["frequency"][()], h["damping"][()], h["residual"][()], strict=True)
        for fr, z, a in list(rows)[:6]:  # the rest leave less than 1e-6 m/s
            out.append(f"| {fr:.3f} | {z:.3f} | {a:.2e} |")
        g = f["strategies"]
        names = [n.decode() for n in g["strategy"][()]]
        V = g["speed"][()]
        out.append(
            "\nStrategies at the paper's 2 s ramp (ripple peak to peak / V; tension: the "
            "loop's peak; energy: delivered by the drive):\n"
        )
        out.append(
            "| strategy | V [m/s] | ripple [%] | peak tension [N] | peak torque [N m] | "
            "energy [kJ] | saturated [s] |\n|---|---:|---:|---:|---:|---:|---:|"
        )
        for i, n in enumerate(names):
            for j, v in enumerate(V):
                if not g["ok"][i, j]:
                    out.append(f"| {n} | {v:g} | failed | | | | |")
                    continue
                out.append(
                    f"| {n} | {v:g} | {100 * g['ripple'][i, j]:.3f} | {g['peak_tension'][i, j]:.0f}"
                    f" | {g['peak_torque'][i, j]:.0f} | {g['energy_positive'][i, j] / 1e3:.3f} |"
                    f" {g['saturated_time'][i, j]:.3g} |"
                )
        g = f["targets"]
        tn = [n.decode() for n in g["strategy"][()]]
        out.append(
            f"\nTargets at 2 m/s (ripple <= 0.3 %, torque <= {TARGETS['peak_torque']:.0f} "
            f"N m, tension <= {T_ref:.0f} N, ripple with stiffness +-20 % <= 0.6 %):\n"
        )
        out.append(
            "| strategy | ripple [%] | torque [N m] | tension [N] | ripple, k +-20 % [%] "
            "| least ramp meeting the first three [s] |\n|---|---:|---:|---:|---:|---:|"
        )

        def mark(ok):
            return "" if ok else " (x)"

        for i, n in enumerate(tn):
            lr = g["least_ramp"][i]
            out.append(
                f"| {n} | {100 * g['ripple'][i]:.3f}{mark(g['ripple_ok'][i])} | "
                f"{g['peak_torque'][i]:.0f}{mark(g['torque_ok'][i])} | "
                f"{g['peak_tension'][i]:.0f}{mark(g['tension_ok'][i])} | "
                f"{100 * g['ripple_robust'][i]:.3f}{mark(g['robust_ok'][i])} | "
                f"{'-' if not np.isfinite(lr) else f'{lr:g}'} |"
            )
        g = f["tradeoff"]
        tn = [n.decode() for n in g["strategy"][()]]
        R = g["ramp_time"][()]
        out.append(
            "\nTrade-off at 2 m/s: ripple [%] / peak torque [N m] / peak tension [N] "
            "against the ramp time:\n"
        )
        out.append("| strategy | " + " | ".join(f"{r:g} s" for r in R) + " |")
        out.append("|---|" + "---:|" * len(R))
        for i, n in enumerate(tn):
            cells = [
                f"{100 * g['ripple'][i, j]:.3f} / {g['peak_torque'][i, j]:.0f} / "
                f"{g['peak_tension'][i, j]:.0f}"
                if g["ok"][i, j]
                else "failed"
                for j in range(len(R))
            ]
            out.append(f"| {n} | " + " | ".join(cells) + " |")
        if "robustness" in f:
            g = f["robustness"]
            rn = [n.decode() for n in g["strategy"][()]]
            labels = [v.decode() for v in g["variant"][()]]
            out.append(
                "\nRobustness at 2 m/s: ripple [%] (peak torque [N m]) of the nominal "
                "design on a perturbed loop:\n"
            )
            out.append("| strategy | " + " | ".join(labels) + " |")
            out.append("|---|" + "---:|" * len(labels))
            for i, n in enumerate(rn):
                cells = [
                    f"{100 * g['ripple'][i, j]:.3f} ({g['peak_torque'][i, j]:.0f})"
                    if g["ok"][i, j]
                    else "failed"
                    for j in range(len(labels))
                ]
                out.append(f"| {n} | " + " | ".join(cells) + " |")
        g = f["gain_map"]
        kp, ki = g["kp"][()], g["ki"][()]
        out.append(
            "\nGain map, PI on the vehicle speed + feed-forward, 2 m/s: ripple [%] "
            "(simulated over the 2 s cruise); * : the linearised loop is unstable somewhere "
            "on the travel:\n"
        )
        out.append("| kp \\ ki | " + " | ".join(f"{k:g}" for k in ki) + " |")
        out.append("|---|" + "---:|" * len(ki))
        for i, k in enumerate(kp):
            cells = []
            for j in range(len(ki)):
                st = "*" if g["growth"][i, j] > 0 else ""
                cells.append(
                    f"{100 * g['ripple'][i, j]:.3f}{st}" if g["ok"][i, j] else f"failed{st}"
                )
            out.append(f"| {k:g} | " + " | ".join(cells) + " |")
        out.append(
            f"\nBest ripple where the linearised loop is stable: "
            f"{100 * g.attrs['best_stable_ripple']:.3f} % at kp = {g.attrs['best_stable_kp']:g}, "
            f"ki = {g.attrs['best_stable_ki']:g}"
        )
        cr, ck = g["critical_ratio"][()], g["critical_kp"][()]
        out.append(
            f"Least critical kp over the travel ({g.attrs['critical_frequency']:.2f} Hz mode): "
            + ", ".join(f"ki/kp = {r:g}: {k:.0f}" for r, k in zip(cr, ck, strict=True))
        )
        if "growth_cruise" in g:
            x_c = float(g.attrs["cruise_position"])
            hidden = [
                f"kp = {kp[i]:g}, ki = {ki[j]:g} (worst at {g['worst_position'][i, j]:.1f} m)"
                for i, j in np.ndindex(*g["growth"].shape)
                if g["growth"][i, j] > 0 >= g["growth_cruise"][i, j]
            ]
            if hidden:
                out.append(
                    f"Stable at the cruise position {x_c:g} m but not over the travel: "
                    + "; ".join(hidden)
                )
        if "travel" in f:
            out.append(_travel_tables(f))
        n_checks = int(f.attrs.get("failed_checks", 0))
        if n_checks:
            out.append(
                f"\n{n_checks} run(s) ended but failed their energy audit (`failed_checks` in "
                "each group): their figures above are suspect; a smaller dt resolves them"
            )
    return "\n".join(out)


def _travel_tables(f) -> str:
    """The travel's and the fixed design's tables (Markdown)."""
    out = []
    d = f["design"]
    kp_d, ki_d = float(d.attrs["kp"]), float(d.attrs["ki"])
    kp_t = float(d.attrs["today_kp"])
    sx, skp = d["schedule_position"][()], d["schedule_kp"][()]
    for model in f["travel"]:
        h = f["travel"][model]
        out.append(
            f"\nThe linearised loop along the travel, {h.attrs['model']} (2 m/s, ki = kp / 2): "
            f"critical kp, the crossing mode, the least damping ratio at today's gains (kp = "
            f"{kp_t:g}), at the fixed design (kp = {kp_d:g}) and at the schedule (its kp "
            "there):\n"
        )
        out.append(
            "| position [m] | critical kp [N m s/m] | mode [Hz] | least damping, today | "
            "least damping, fixed | scheduled kp | least damping, schedule |\n"
            "|---:|---:|---:|---:|---:|---:|---:|"
        )
        rows = zip(
            h["position"][()], h["critical_kp"][()], h["critical_frequency"][()],
            h["least_damping_today"][()], h["least_damping_fixed"][()],
            np.interp(h["position"][()], sx, skp), h["least_damping_schedule"][()], strict=True,
        )  # fmt: skip
        for x, k, fr, zt, zd, ks, zs in rows:
            out.append(
                f"| {x:.2f} | {k:.0f} | {fr:.2f} | {zt:+.4f} | {zd:+.4f} | {ks:.0f} | {zs:+.4f} |"
            )
        out.append(
            f"\nLeast critical kp: {h.attrs['min_critical_kp']:.0f} N m s/m at "
            f"{h.attrs['min_critical_position']:.2f} m"
        )
    out.append(
        f"\nFixed PI: kp = {kp_d:g} N m s/m, ki = {ki_d:g} N m/m: the least "
        f"critical kp over the travel and both models, {d.attrs['min_critical_kp']:.0f}, over "
        f"a gain margin of {d.attrs['margin']:g} (achieved: {d.attrs['achieved_margin']:.2f}); "
        f"today's kp = {kp_t:g} has a margin of {d.attrs['min_critical_kp'] / kp_t:.2f}"
    )
    out.append(
        f"\nScheduled PI: kp from {skp.max():.0f} to {skp.min():.0f} N m s/m over "
        f"{len(sx)} positions ({sx[0]:.2f} to {sx[-1]:.2f} m), ki = kp / 2: the least critical "
        f"kp of the models at each over the margin of {d.attrs['margin']:g} (achieved over "
        f"every analysed position and refined minimum: {d.attrs['schedule_margin']:.2f})"
    )
    rec = d.attrs["recommendation"]
    rec = rec.decode() if isinstance(rec, bytes) else str(rec)
    out.append(
        f"\n**Recommended: the {'scheduled' if rec == 'schedule' else 'fixed'} PI** (both "
        "keep the margin over the whole travel; the lower worst ripple over the quarters and "
        "speeds of the longest cruises below decides)"
    )
    out.append(
        "\nThe longest cruise the tank allows: ripple [%] / peak tension [N] per quarter of "
        "the cruise's travel:\n"
    )
    out.append(
        "| design | V [m/s] | cruise [s] | Q1 | Q2 | Q3 | Q4 |\n|---|---:|---:|---:|---:|---:|---:|"
    )
    names = [n.decode() for n in d["design"][()]]
    for i, n in enumerate(names):
        for j, V in enumerate(d["speed"][()]):
            gain = "scheduled" if n == "schedule" else f"kp = {d['kp'][i]:g}"
            head = f"| {n} ({gain}) | {V:g} | {d['hold_time'][j]:.2f} |"
            if not d["ok"][i, j]:
                out.append(head + " failed | | | |")
                continue
            cells = [
                f"{100 * d['ripple'][i, j, q]:.3g} / {d['peak_tension'][i, j, q]:.0f}"
                for q in range(4)
            ]
            out.append(head + " " + " | ".join(cells) + " |")
    E = d["quarter_edges"][()]
    out.append(
        "\nQuarters (m from W2): "
        + "; ".join(
            f"{V:g} m/s: " + ", ".join(f"{x:.1f}" for x in E[j])
            for j, V in enumerate(d["speed"][()])
        )
    )
    return "\n".join(out)


# ----------------------------------------------------------------------------- plots


def _colour(name: str) -> str:
    """One colour per strategy in every figure."""
    base = name.split(" @ ")[0]
    i = list(STRATEGIES).index(base) if base in STRATEGIES else len(STRATEGIES)
    return f"C{i + (3 if ' @ ' in name else 0)}"


# the cruise window's y range: the curves' extent there, and never less than this (%), so
# that the 0.3 % band stays readable when every curve is inside it
CRUISE_MIN_RANGE = 0.5
# the gain map's colour scale ends at the upper fence of a box plot (Tukey: Q3 + 1.5 IQR):
# one corner of the map (low kp, high ki) lies far above the rest and would otherwise take
# the whole scale; the cells above the fence are marked and their values written
FENCE_IQR = 1.5


def _cruise_limits(curves: Sequence[np.ndarray]) -> tuple[float, float]:
    """y limits (%) holding every curve of the cruise window whole, with a margin."""
    vals = np.concatenate([c[np.isfinite(c)] for c in curves] + [np.zeros(1)])
    lo, hi = float(vals.min()), float(vals.max())
    pad = max(0.05 * (hi - lo), 0.5 * max(CRUISE_MIN_RANGE - (hi - lo), 0.0))
    return lo - pad, hi + pad


def robust_limits(values: np.ndarray, k: float = FENCE_IQR) -> tuple[float, float]:
    """(vmin, vmax) of a colour scale robust to outliers: the smallest value and the
    smaller of the largest and the upper fence Q3 + k (Q3 - Q1); the values above vmax are
    outliers, off the scale, for the figure to mark (NaNs are ignored)."""
    v = values[np.isfinite(values)]
    if not len(v):
        return 0.0, 1.0
    q1, q3 = np.percentile(v, [25.0, 75.0])
    vmin, vmax = float(v.min()), float(min(v.max(), q3 + k * (q3 - q1)))
    return vmin, vmax if vmax > vmin else vmin + 1.0


def plot(path: str | Path, fig_dir: str | Path | None = None) -> list[Path]:
    """Figures from the study file (not from memory); legends name the strategies as
    :func:`studies.figures.label` does ("ZV, 3 modes", not ``zv3``)."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    from studies.figures import label

    path = Path(path)
    fig_dir = Path(fig_dir) if fig_dir is not None else path.parent
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs = []
    with h5py.File(path, "r") as f:
        T_ref = float(f.attrs["reference_tension"])
        # 1. speed histories and the strategy table at 2 m/s
        g = f["strategies"]
        fig, ax = plt.subplots(1, 2, figsize=(14, 4.8), constrained_layout=True)
        order = [n.decode() for n in g["strategy"][()] if n.decode() in g["histories"]]
        window = []
        for n in order:
            s = g["histories"][n]
            t, v = s["time"][()], s["vehicle_speed"][()]
            ax[0].plot(t, v, lw=1.0, color=_colour(n), label=label(n))
            dev = (v / 2.0 - 1.0) * 100
            ax[1].plot(t, dev, lw=1.0, color=_colour(n), label=label(n))
            window.append(dev[(t >= 2.0) & (t <= 4.0)])
        ax[0].set_xlabel("t [s]")
        ax[0].set_ylabel("vehicle speed [m/s]")
        ax[0].set_title("2 m/s, 2 s ramp", fontsize=10)
        ax[0].legend(fontsize=8)
        ax[1].set_xlim(2.0, 4.0)
        ax[1].set_ylim(*_cruise_limits(window))
        ax[1].axhspan(-0.15, 0.15, color="0.85", label="0.3 % band", zorder=0)
        ax[1].set_xlabel("t [s]")
        ax[1].set_ylabel("v / V - 1 [%]")
        ax[1].set_title("the cruise window (grey: the 0.3 % target band)", fontsize=10)
        figs.append(save_figure(fig, fig_dir / "control_speed.png"))

        # 2. trade-off against the ramp time
        g = f["tradeoff"]
        names = [n.decode() for n in g["strategy"][()]]
        R = g["ramp_time"][()]
        fig, ax = plt.subplots(1, 3, figsize=(16, 4.5), constrained_layout=True)
        for i, n in enumerate(names):
            ok = g["ok"][i].astype(bool)
            c = _colour(n)
            ax[0].semilogy(R[ok], 100 * g["ripple"][i][ok], "o-", color=c, label=label(n))
            ax[1].plot(R[ok], g["peak_torque"][i][ok], "o-", color=c, label=label(n))
            ax[2].plot(R[ok], g["peak_tension"][i][ok], "o-", color=c, label=label(n))
        # the strategies in one legend below the panels (inside, it hid points), each
        # panel's target in its own
        fig.legend(*ax[0].get_legend_handles_labels(), loc="outside lower center",
                   ncol=len(names), fontsize=8)  # fmt: skip
        targets = (
            (100 * TARGETS["ripple"], "target 0.3 %"),
            (TARGETS["peak_torque"], "target 1.2 x 1026 N m"),
            (T_ref, "feed-forward's at 2 s"),
        )
        for a, lab, (y, what) in zip(
            ax, ("cruise ripple [%]", "peak torque [N m]", "peak tension [N]"), targets,
            strict=True,
        ):  # fmt: skip
            line = a.axhline(y, color="k", ls=":", label=what)
            a.legend(handles=[line], fontsize=8, loc="upper right")
            a.axvline(2.0, color="0.6", lw=0.8)
            a.set_xlabel("ramp time [s] (the paper's: 2 s)")
            a.set_ylabel(lab)
        ax[0].set_title("2 m/s: what each strategy needs of the ramp", fontsize=10)
        figs.append(save_figure(fig, fig_dir / "control_tradeoff.png"))

        # 3. gain map
        g = f["gain_map"]
        kp, ki = g["kp"][()], g["ki"][()]
        rip = np.where(g["ok"][()] == 1, 100 * g["ripple"][()], np.nan)
        fig, ax = plt.subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
        vmin, vmax = robust_limits(rip)
        off = np.isfinite(rip) & (rip > vmax)
        im = ax[0].pcolormesh(
            ki, kp, rip, shading="nearest", cmap="viridis", norm=Normalize(vmin, vmax)
        )
        fig.colorbar(
            im, ax=ax[0], extend="max" if off.any() else "neither",
            label="cruise ripple [%] (simulated; each cell's value written)",
        )  # fmt: skip
        for i, j in np.ndindex(*rip.shape):
            if not np.isfinite(rip[i, j]):
                ax[0].text(ki[j], kp[i], "failed", ha="center", va="center", fontsize=7)
                continue
            light = im.norm(min(rip[i, j], vmax)) < 0.6  # dark cells get white text
            ax[0].text(
                ki[j], kp[i], f"{rip[i, j]:.2f}",
                ha="center", va="center", fontsize=7, color="w" if light else "k",
                fontweight="bold" if off[i, j] else "normal",
                gid="off_scale" if off[i, j] else None,
            )  # fmt: skip
        kpf, kif, Gf = g["kp_fine"][()], g["ki_fine"][()], g["growth_fine"][()]
        for a in ax:
            a.contour(kif, kpf, Gf, levels=[0.0], colors="r")
        ax[0].plot([], [], "r-", label="stability limit of the linearised loop")
        ax[0].set_xlabel("ki [N m/m]")
        ax[0].set_ylabel("kp [N m s/m]")
        title = "PI on the vehicle speed + feed-forward, 2 m/s"
        if off.any():
            title += f"\nbold: {int(off.sum())} outlier(s) above the colour scale's end, "
            title += f"{vmax:.2f} % (Q3 + {FENCE_IQR:g} IQR)"
        ax[0].set_title(title, fontsize=10)
        # below the map: inside, it hid a cell's value
        ax[0].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13))
        lim = float(np.abs(Gf).max())
        im = ax[1].pcolormesh(kif, kpf, Gf, shading="nearest", cmap="coolwarm", vmin=-lim, vmax=lim)
        fig.colorbar(im, ax=ax[1], label="largest Re(lambda) [1/s]")
        ax[1].set_xlabel("ki [N m/m]")
        ax[1].set_ylabel("kp [N m s/m]")
        ax[1].set_title(
            f"linearised loop at cruise (critical mode {g.attrs['critical_frequency']:.2f} Hz)",
            fontsize=10,
        )
        figs.append(save_figure(fig, fig_dir / "control_gain_map.png"))

        # 4. the linearised loop along the travel and the fixed design's long cruises
        if "travel" in f:
            figs.append(_plot_travel(f, fig_dir, plt))

        # 5. robustness
        if "robustness" in f:
            g = f["robustness"]
            rn = [n.decode() for n in g["strategy"][()]]
            labels = [v.decode() for v in g["variant"][()]]
            fig, ax = plt.subplots(figsize=(12, 4.8), constrained_layout=True)
            w = 0.8 / len(rn)
            x = np.arange(len(labels))
            ok = g["ok"][()] == 1
            checks = g["failed_checks"][()] == 1 if "failed_checks" in g else np.zeros_like(ok)
            for i, n in enumerate(rn):
                ax.bar(
                    x + i * w,
                    100 * np.where(ok[i], g["ripple"][i], np.nan),
                    w,
                    label=label(n),
                    color=_colour(n),
                    hatch=["//" if c else "" for c in checks[i]],
                    edgecolor="k" if checks[i].any() else None,
                    linewidth=0.0,
                )
            ax.axhline(100 * TARGETS["ripple_robust"], color="k", ls=":", label="0.6 %")
            ax.set_yscale("log")
            # a run that did not reach its end has no bar: say so where the bar would be
            for i, j in zip(*np.nonzero(~ok), strict=True):
                ax.text(
                    x[j] + i * w, 0.03, "did not finish", transform=ax.get_xaxis_transform(),
                    rotation=90, ha="center", va="bottom", fontsize=8, color=_colour(rn[i]),
                    gid="failed_run",
                )  # fmt: skip
            ax.set_xticks(x + 0.4 - w / 2, labels)
            ax.set_ylabel("cruise ripple [%]")
            title = "designed on the nominal loop, run on a perturbed one (2 m/s)"
            if (~ok).any():
                title += (
                    f"; {int((~ok).sum())} run(s) did not finish (no bar: the loop went "
                    "unstable or the solver failed)"
                )
            if checks.any():
                title += f"; hatched: {int(checks.sum())} failed the energy audit"
            ax.set_title(title, fontsize=10)
            ax.legend(fontsize=8, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.12))
            figs.append(save_figure(fig, fig_dir / "control_robustness.png"))
    return figs


def _plot_travel(f, fig_dir: Path, plt) -> Path:
    """Critical kp and least damping against the position, both models; ripple per
    quarter of the longest cruise, the fixed and scheduled designs and today's."""
    d = f["design"]
    kp_d, kp_t = float(d.attrs["kp"]), float(d.attrs["today_kp"])
    fig, ax = plt.subplots(1, 3, figsize=(17, 4.8), constrained_layout=True)
    styles = {"paper": ("o-", "C0"), "fe": ("s--", "C1")}
    for model in f["travel"]:
        h = f["travel"][model]
        mk, c = styles.get(model, ("x-", "C2"))
        x = h["position"][()]
        ax[0].plot(x, h["critical_kp"][()], mk, color=c, ms=4, label=h.attrs["model"])
        for name, ls in (("today", "-"), ("fixed", ":"), ("schedule", "--")):
            z = h[f"least_damping_{name}"][()]
            gain = {"today": f"kp = {kp_t:g}", "fixed": f"kp = {kp_d:g}", "schedule": "scheduled"}
            lab = f"{h.attrs['model']}, {name} ({gain[name]})"
            ax[1].plot(x, z, mk[0] + ls, color=c, ms=4, label=lab)
    rec = d.attrs["recommendation"]
    rec = rec.decode() if isinstance(rec, bytes) else str(rec)
    star = {"fixed": " (recommended)" if rec == "fixed" else ""}
    star["schedule"] = " (recommended)" if rec == "schedule" else ""
    ax[0].axhline(kp_t, color="k", ls="-", lw=0.8, label=f"today's kp = {kp_t:g}")
    ax[0].axhline(kp_d, color="k", ls=":", label=f"fixed kp = {kp_d:g}{star['fixed']}")
    ax[0].plot(
        d["schedule_position"][()], d["schedule_kp"][()], "k--", drawstyle="default",
        label=f"scheduled kp{star['schedule']}",
    )  # fmt: skip
    ax[0].set_xlabel("vehicle position from W2 [m]")
    ax[0].set_ylabel("critical kp [N m s/m] (ki = kp / 2)")
    ax[0].set_title("linearised loop, 2 m/s: where each gain loses stability", fontsize=10)
    ax[0].legend(fontsize=8)
    ax[1].axhline(0.0, color="r", lw=0.8)
    ax[1].set_xlabel("vehicle position from W2 [m]")
    ax[1].set_ylabel("least damping ratio of the closed loop")
    ax[1].set_title("below the red line: unstable there", fontsize=10)
    # below the panel: inside, it hid the curves' minima
    ax[1].legend(fontsize=8, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    names = [n.decode() for n in d["design"][()]]
    speeds = d["speed"][()]
    w = 0.8 / (len(names) * len(speeds))
    k = 0
    for i, n in enumerate(names):
        for j, V in enumerate(speeds):
            r = 100 * d["ripple"][i, j]
            ax[2].bar(
                np.arange(4) + k * w, r, w, label=f"{n}, {V:g} m/s",
                color=f"C{j}", hatch={"today": "//", "schedule": ".."}.get(n, ""),
                edgecolor="k", lw=0.3,
            )  # fmt: skip
            k += 1
    ax[2].set_yscale("log")
    ax[2].set_xticks(np.arange(4) + 0.4 - w / 2, ["Q1", "Q2", "Q3", "Q4"])
    ax[2].set_xlabel("quarter of the cruise's travel (Q1 nearest W2)")
    ax[2].set_ylabel("vehicle speed ripple in the quarter [%]")
    ax[2].set_title(
        "the longest cruise the tank allows (//: today's gains, ..: the schedule)", fontsize=10
    )
    ax[2].legend(fontsize=7, ncol=2)
    return save_figure(fig, fig_dir / "control_travel.png")


# ------------------------------------------------------------------------------- CLI


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit codes: 0 done, 1 failed (the --out file as it was), 2 bad input,
    3 done but one or more runs failed their energy audit (each named in a ``warning:``
    line; ``failed_checks`` in the file)."""
    from studies.cli import (
        EXIT_FAILED,
        USER_ERRORS,
        ArgumentParser,
        check_new_output,
        error,
        one_line,
        report_on_interrupt,
    )

    p = ArgumentParser(
        prog="python -m studies.control",
        description="Drive strategies for speed stability: table, figures, HDF5 (docs/control.md).",
    )
    p.add_argument("--quick", action="store_true", help="the 8-DOF model, fewer points")
    p.add_argument(
        "--config",
        default="paper",
        help="the towing loop (default %(default)s): a TOML file or a shipped config's name "
        "(docs/config.md)",
    )
    p.add_overrides(
        "config override of the loop for every case, e.g. vehicle.mass=1000 (repeatable; the "
        "study sets the drive, the speed profile, the step, the model and the mesh size, "
        "the vehicle's start and the carriages' stiffness and damping itself: refused)"
    )
    p.add_argument(
        "--model",
        choices=("fe", "paper"),
        help="the model of every case: fe (continuum) or paper (8-DOF) (default fe; paper "
        "with --quick)",
    )
    p.add_workers(default_workers())
    p.add_scheduler()
    p.add_argument(
        "--out",
        default="data/results/control.h5",
        help="HDF5 file (default %(default)s); figures beside it",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_quiet()
    a = p.parse_args(argv)
    kw = dict(
        out=a.out, overwrite=a.overwrite, workers=a.workers, scheduler=a.scheduler,
        progress=not a.quiet, base=a.config, overrides=tuple(a.overrides),
    )  # fmt: skip
    if a.model:
        kw["model"] = a.model
    try:
        cc = ControlConfig.quick(**kw) if a.quick else ControlConfig(**kw)
        check_new_output(cc.out, cc.overwrite)
        check_config(cc)
    except USER_ERRORS as exc:
        return error(exc)
    report_on_interrupt(cc.out, run_by_run=False)
    from studies.sweep import SchedulerUnreachable

    try:
        res = run(cc)
    except SchedulerUnreachable as exc:  # bad input, as in studies.sweep: exit code 2
        return error(f"{one_line(exc)} (nothing was written; {cc.out} is as it was)")
    except Exception as exc:
        return error(f"{one_line(exc)} (nothing was written; {cc.out} is as it was)", EXIT_FAILED)
    print(tables(cc.out))
    figs = plot(cc.out)
    print(f"\nwrote {cc.out} and {', '.join(str(f) for f in figs)}")
    from studies.run import EXIT_CHECKS_FAILED

    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return EXIT_CHECKS_FAILED if res.failed_checks else 0


if __name__ == "__main__":
    raise SystemExit(main())
