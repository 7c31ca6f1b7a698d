"""Robust drive design: the drive's design space searched against the worst corner of the
loop's uncertainty (issue 24).

    python -m studies.robust                 # the 8-DOF search, confirmed on the continuum
    python -m studies.robust --quick         # a smaller design space, no confirmation
    python -m studies.robust --full --planar # the whole space (hours); the planar cable too

The design space (:class:`Design`): the ramp time, the shaper (none, ZV, ZVD, EI of the
1-3 modes of the nominal loop that the unshaped ramp excites most, the controller in it;
"ZV box": ZV of the dominant mode at 2-3 frequencies over the range it takes in the box),
and the feedback (none, PI on the drive wheel's encoder or on the vehicle's speed, with
their gains).  The uncertainty box (:data:`PARAMETERS`): the tensioners' stiffness and
damping +-20 %, the vehicle's mass +-20 % unknown to the feed-forward (which keeps the
nominal 1200 kg: ``drive.feedforward_mass``) and the drag coefficients +-30 % (the
feed-forward keeps the nominal drag: ``drive.feedforward_drag``), over the whole travel
(the longest cruise the tank allows at 2 m/s).  A design meets the targets
(:data:`TARGETS`: ripple over the whole cruise, peak torque, peak tension) when it meets
them at every corner of the box; its worst corner is the one of the largest score
(:func:`score`, the largest of the metrics over their targets).

The search (:func:`run`) goes up the ramp times: at each, every design not yet decided runs
on the nominal loop; those meeting the targets there run at the centres of the box's faces
(a design that misses them inside the box misses the box); those meeting them at every face
run at every corner.  It stops at the first ramp time some design meets at every corner
(``full``: it goes on over every ramp) and recommends, at that shortest ramp, the design of
the least worst-corner score, which it simulates at its worst corner on the continuum model
(and on the planar cable in water, ``--planar``).  A second check, the two-degree-of-freedom
drive (shaped feed-forward + PI), runs every shaper with every PI, up the ramp times, with
the vehicle's mass at -20 %, 0 and +20 % unknown to the feed-forward (:data:`TWO_DOF`: the
ripple and the mean cruise speed, with the torque and tension targets).

Every simulation goes through the sweep executor (:func:`studies.sweep.make_executor`: local
processes or a Dask cluster) as :func:`studies.control.case_metrics`.  Writes
``data/results/robust.h5`` (layout: docs/control.md, "Robust design") and ``robust.png``
beside it.  Importable: :class:`RobustConfig`, :func:`run`, :func:`tables`, :func:`plot`,
:func:`main`; nothing runs on import.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import sys
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studies.cli import default_workers, interruptible

__all__ = [
    "PARAMETERS",
    "TARGETS",
    "TWO_DOF",
    "Design",
    "RobustConfig",
    "RobustResult",
    "corners",
    "screening_points",
    "corner_sets",
    "design_sets",
    "score",
    "worst_corner",
    "run",
    "tables",
    "plot",
    "main",
]

# name -> (relative half-width of the box, what it is)
PARAMETERS: dict[str, tuple[float, str]] = {
    "stiffness": (0.2, "tensioner carriage stiffness (both carriages)"),
    "damping": (0.2, "tensioner carriage damping (both carriages)"),
    "mass": (0.2, "vehicle mass, unknown to the feed-forward"),
    "drag": (0.3, "drag coefficients (vehicle; rope on the planar cable), unknown to the drive"),
}

# at 2 m/s, at the worst corner (issue 24): the ripple over the whole cruise (peak to peak,
# relative to V), 1.2 x the paper's 1026 N m, the feed-forward's peak tension at the 2 s ramp
TARGETS = {"ripple": 0.003, "peak_torque": 1231.0, "peak_tension": 5071.0}
# the two-degree-of-freedom drive with the vehicle's mass +-20 % unknown (issue 24)
TWO_DOF = {"ripple": 0.003, "mean_speed": 0.005}  # relative to V
TWO_DOF_MASSES = (-1.0, 0.0, 1.0)  # corners of the mass alone

# "zv_box": ZV shapers of the dominant mode at 2-3 frequencies spread over the range it takes
# at the box's corners (convolved), the robust shaper of a designer who knows the box
SHAPERS = ("none", "zv", "zvd", "ei", "zv_box")
CONTROLLERS = ("none", "pi_wheel", "pi_vehicle")
FAMILY_KEYS = ("shaper", "modes", "controller", "kp", "ki")  # a design without its ramp


@dataclass(frozen=True, kw_only=True)
class Design:
    """One drive design: ramp time (s), shaper and how many modes it covers, feedback."""

    ramp: float  # s
    shaper: str = "none"  # "none", "zv", "zvd", "ei"
    modes: int = 0  # modes shaped (0 without a shaper); zv_box: frequencies over the range
    controller: str = "none"  # "none", "pi_wheel" (encoder), "pi_vehicle"
    kp: float = 0.0  # N m s/m
    ki: float = 0.0  # N m/m

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"design {name} = {getattr(self, name)!r}: must be {allowed}")

        check(math.isfinite(self.ramp) and self.ramp > 0.0, "ramp", "> 0 s")
        check(self.shaper in SHAPERS, "shaper", f"one of {list(SHAPERS)}")
        if self.shaper == "none":
            check(self.modes == 0, "modes", "0 without a shaper")
        else:
            low = 2 if self.shaper == "zv_box" else 1
            check(low <= self.modes <= 3, "modes", f"{low} to 3 with shaper {self.shaper!r}")
        check(self.controller in CONTROLLERS, "controller", f"one of {list(CONTROLLERS)}")
        if self.controller == "none":
            check(self.kp == 0.0 and self.ki == 0.0, "kp", "0 (and ki 0) without a controller")
        else:
            check(self.kp > 0.0 and math.isfinite(self.kp), "kp", "> 0 with a controller")
            check(self.ki >= 0.0 and math.isfinite(self.ki), "ki", ">= 0")

    @property
    def family(self) -> tuple:
        """The design without its ramp time: what the search lengthens the ramp of."""
        return (self.shaper, self.modes, self.controller, self.kp, self.ki)

    @property
    def label(self) -> str:
        sh = "no shaper" if self.shaper == "none" else f"{self.shaper.upper()} x{self.modes}"
        sh = sh.replace("ZV_BOX", "ZV box")
        fb = (
            "feed-forward"
            if self.controller == "none"
            else f"PI {self.controller[3:]} {self.kp:g}/{self.ki:g}"
        )
        return f"{sh}, {fb}"


def _families(shapers, feedback) -> list[tuple]:
    return [(s, n, *fb) for (s, n), fb in itertools.product(shapers, feedback)]


@dataclass(frozen=True, kw_only=True)
class RobustConfig:
    """What the study runs (SI units); :meth:`quick` and :meth:`full` are the other sizes."""

    base: str = "paper"
    speed: float = 2.0  # m/s, the targets' speed
    dt: float = 1e-3  # s
    ramp_times: tuple[float, ...] = (2.0, 2.4, 2.8, 3.2, 3.6, 4.0, 4.4, 4.8, 5.2, 5.6)  # s
    # (kind, modes): the shapers searched
    shapers: tuple[tuple[str, int], ...] = (
        ("none", 0), ("zv", 1), ("zv", 3), ("zvd", 1), ("zv_box", 2), ("zv_box", 3),
    )  # fmt: skip
    # (controller, kp N m s/m, ki N m/m): the feedback searched, PI on the drive wheel's
    # encoder (collocated: stable at any gain; PI on the vehicle at the control study's
    # 530/265 loses 3.6 % to the mass unknown to the feed-forward: --full)
    feedback: tuple[tuple[str, float, float], ...] = (
        ("none", 0.0, 0.0),
        ("pi_wheel", 8000.0, 4000.0),
        ("pi_wheel", 30000.0, 15000.0),
    )
    parameters: tuple[str, ...] = tuple(PARAMETERS)  # the box's dimensions
    full: bool = False  # every design at every ramp time (else: stop at the first that meets)
    prune: bool = True  # run a design's corners only if it meets the targets inside the box
    hold_time: float | None = None  # s of cruise; None: the longest (the whole travel)
    two_dof: bool = True  # the two-degree-of-freedom check (mass +-20 %)
    confirm: tuple[str, ...] = ("fe",)  # models of the worst-corner check: "fe", "planar"
    elements_per_span: int = 8  # the continuum models' mesh in the check
    workers: int = field(default_factory=default_workers)
    scheduler: str | None = None  # Dask scheduler address; None: local processes
    out: str = "data/results/robust.h5"
    overwrite: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {allowed}")

        check(math.isfinite(self.speed) and self.speed > 0.0, "speed", "> 0 m/s")
        check(math.isfinite(self.dt) and self.dt > 0.0, "dt", "> 0 s")
        r = self.ramp_times
        check(
            bool(r) and all(math.isfinite(x) and x > 0 for x in r) and list(r) == sorted(set(r)),
            "ramp_times",
            "non-empty, > 0 s, ascending, each once",
        )
        check(bool(self.shapers), "shapers", "non-empty")
        check(bool(self.feedback), "feedback", "non-empty")
        check(
            bool(self.parameters) and all(p in PARAMETERS for p in self.parameters)
            and len(set(self.parameters)) == len(self.parameters),
            "parameters",
            f"non-empty, each once, among {list(PARAMETERS)}",
        )  # fmt: skip
        check(all(m in ("fe", "planar") for m in self.confirm), "confirm", "among 'fe', 'planar'")
        check(self.elements_per_span >= 2, "elements_per_span", ">= 2")
        check(self.workers >= 1, "workers", ">= 1")
        h = self.hold_time
        check(h is None or (math.isfinite(h) and h > 0.0), "hold_time", "> 0 s, or None")
        for fam in _families(self.shapers, self.feedback):  # each a valid design
            Design(ramp=r[0], **dict(zip(FAMILY_KEYS, fam, strict=True)))

    @classmethod
    def quick(cls, **kw) -> RobustConfig:
        """The default's last two ramps and its two best shapers, with the encoder's PI
        (about 85 runs), no two-DOF check and no confirmation on the continuum model."""
        q = dict(
            ramp_times=(4.4, 4.8),
            shapers=(("zvd", 1), ("zv_box", 3)),
            feedback=(("pi_wheel", 30000.0, 15000.0),),
            two_dof=False,
            confirm=(),
        )
        return cls(**(q | kw))

    @classmethod
    def full_space(cls, **kw) -> RobustConfig:
        """Every shaper with 1-3 modes, more gains and ramps, every ramp time run."""
        q = dict(
            ramp_times=tuple(round(2.0 + 0.2 * i, 1) for i in range(21)),  # 2 ... 6 s
            shapers=(
                ("none", 0),
                *((s, n) for s in SHAPERS[1:4] for n in (1, 2, 3)),
                ("zv_box", 2),
                ("zv_box", 3),
            ),
            feedback=(
                ("none", 0.0, 0.0),
                ("pi_vehicle", 530.0, 265.0),
                ("pi_wheel", 2000.0, 1000.0),
                ("pi_wheel", 8000.0, 4000.0),
                ("pi_wheel", 30000.0, 15000.0),
                ("pi_wheel", 100000.0, 50000.0),
            ),
            full=True,
        )
        return cls(**(q | kw))

    def designs(self, ramp: float) -> list[Design]:
        return [
            Design(ramp=ramp, **dict(zip(FAMILY_KEYS, fam, strict=True)))
            for fam in _families(self.shapers, self.feedback)
        ]


# ------------------------------------------------------------------------- the cases


def corners(parameters: Sequence[str]) -> list[tuple[int, ...]]:
    """Every corner of the box, as signs (-1, +1) of each parameter, in a fixed order."""
    return list(itertools.product((-1, 1), repeat=len(parameters)))


def screening_points(parameters: Sequence[str]) -> list[tuple[int, ...]]:
    """The centres of the box's faces: one parameter at -1 or +1, the others nominal (0)."""
    n = len(parameters)
    return [tuple(s if j == i else 0 for j in range(n)) for i in range(n) for s in (-1, 1)]


def _nominal(base: str):
    from fem import config as config_mod

    return config_mod.load(base, [])


def nominal_drag(base: str, model: str, elements_per_span: int = 8) -> float:
    """The quadratic drag coefficient (N s^2/m^2) of the nominal loop's feed-forward law on
    ``model`` ("paper", "fe", "planar"): the vehicle's, and the rope's in water on the
    planar cable (built to read it: its submerged lengths come from the geometry)."""
    cfg = _nominal(base)
    if model != "planar":
        return cfg.vehicle.drag_coefficient
    from fem import config as config_mod
    from studies.run import build_model

    planar = config_mod.load(base, _model_sets(model, elements_per_span))
    law = next(iter(build_model(planar).torque.values()))
    return float(law.drag_coefficient)


def corner_sets(
    base: str,
    parameters: Sequence[str],
    signs: Sequence[int],
    model: str = "paper",
    ff_drag: float | None = None,
) -> list[str]:
    """The overrides of the loop at a point of the box: ``signs[i]`` in [-1, 1] scales
    parameter ``parameters[i]`` by ``1 + signs[i] * half-width``.  The feed-forward keeps
    the nominal vehicle mass and drag (``ff_drag``: the nominal law's drag coefficient, from
    :func:`nominal_drag`; needed when the drag moves)."""
    nom = _nominal(base)
    out: list[str] = []
    for p, s in zip(parameters, signs, strict=True):
        f = 1.0 + float(s) * PARAMETERS[p][0]
        if p in ("stiffness", "damping"):
            key = f"carriage_{p}"
            for w in ("towing_wheel", "guide_wheel"):
                out.append(f"{w}.{key}={getattr(getattr(nom, w), key) * f!r}")
        elif p == "mass":
            out += [
                f"vehicle.mass={nom.vehicle.mass * f!r}",
                f"drive.feedforward_mass={nom.vehicle.mass!r}",
            ]
        elif p == "drag":
            if ff_drag is None:
                raise ValueError("ff_drag: the nominal feed-forward drag is needed to move drag")
            out += [
                f"vehicle.drag_coefficient={nom.vehicle.drag_coefficient * f!r}",
                f"drive.feedforward_drag={float(ff_drag)!r}",
            ]
            if model == "planar":
                c = nom.cable
                out += [
                    f"cable.drag_tangential={c.drag_tangential * f!r}",
                    f"cable.drag_normal={c.drag_normal * f!r}",
                ]
    return out


def _model_sets(model: str, elements_per_span: int) -> list[str]:
    if model == "paper":
        return ["system.model='paper'"]
    sets = ["system.model='fe'", f"mesh.elements_per_span={elements_per_span}"]
    return sets + (["cable.kinematics='planar'"] if model == "planar" else [])


def _floats(xs) -> str:
    return "[" + ", ".join(repr(float(x)) for x in xs) + "]"


def design_sets(d: Design, modes: Sequence[tuple[float, float]] = ()) -> list[str]:
    """The [drive] overrides of a design; its shaper covers ``modes`` ((Hz, damping), the
    nominal loop's with the design's controller in it: a perturbed loop keeps them)."""
    sets: list[str] = []
    if d.controller != "none":
        sets += [
            "drive.controller='pi'",
            f"drive.measure='{d.controller.split('_')[1]}'",
            f"drive.kp={float(d.kp)!r}",
            f"drive.ki={float(d.ki)!r}",
        ]
    if d.shaper != "none":
        m = list(modes)[: d.modes]
        if len(m) < d.modes:
            raise ValueError(f"design {d.label}: the loop has {len(m)} modes to shape")
        sets += [
            f"drive.shaper='{d.shaper.removesuffix('_box')}'",
            f"drive.shaper_frequency={_floats(f for f, _ in m)}",
            f"drive.shaper_damping={_floats(z for _, z in m)}",
        ]
    return sets


def longest_hold(base: str, speed: float, ramp: float, dt: float) -> float:
    """The longest cruise (s) at ``speed`` after a ``ramp`` s ramp (the whole travel):
    :func:`studies.control.longest_hold`."""
    from studies.control import ControlConfig
    from studies.control import longest_hold as hold

    return hold(ControlConfig(base=base, dt=dt, model="paper"), speed, ramp)


def profile_sets(
    base: str, speed: float, ramp: float, dt: float, hold: float | None = None
) -> list[str]:
    """The profile's overrides: ``hold`` s of cruise (None: the longest, the whole travel)."""
    from studies.control import _profile_sets

    return [
        f"solver.dt={dt!r}",
        "output.every=1",
        "output.fields='spans'",
        *_profile_sets(speed, ramp, longest_hold(base, speed, ramp, dt) if hold is None else hold),
    ]


def design_modes(
    base: str,
    d: Design,
    speed: float,
    dt: float,
    parameters: Sequence[str] = tuple(PARAMETERS),
    cache: dict | None = None,
) -> list[tuple[float, float]]:
    """The modes (Hz, damping) a design's shaper covers: the nominal 8-DOF loop's, with the
    design's controller, ranked by the vibration the unshaped ramp leaves
    (:func:`fem.linearise.shaping_modes`).  ``zv_box``: the dominant mode at ``d.modes``
    frequencies from the lowest to the highest it takes at the corners of the box over
    ``parameters`` (its damping interpolated alike), found once per feedback (``cache``)."""
    if d.shaper == "none":
        return []
    from fem import config as config_mod
    from fem.linearise import shaping_modes
    from studies.run import build_model

    plain = dataclasses.replace(d, shaper="none", modes=0)
    sets = [*_model_sets("paper", 2), *profile_sets(base, speed, d.ramp, dt), *design_sets(plain)]
    if d.shaper != "zv_box":
        cfg = config_mod.load(base, sets)
        return [(float(f), float(z)) for f, z in shaping_modes(cfg, build_model, d.modes)]
    key = (d.controller, d.kp, d.ki, tuple(parameters))
    if cache is None or key not in cache:
        f0 = shaping_modes(config_mod.load(base, sets), build_model, 1)[0][0]
        ff = nominal_drag(base, "paper")
        span = []
        for c in corners(parameters):
            cfg = config_mod.load(base, [*sets, *corner_sets(base, parameters, c, ff_drag=ff)])
            # the corner's mode nearest the nominal dominant one (the ranking may change)
            span.append(min(shaping_modes(cfg, build_model, 3), key=lambda m: abs(m[0] - f0)))
        lo, hi = min(span), max(span)
        if cache is not None:
            cache[key] = (lo, hi)
    else:
        lo, hi = cache[key]
    w = np.linspace(0.0, 1.0, d.modes)
    return [(float(lo[0] + x * (hi[0] - lo[0])), float(lo[1] + x * (hi[1] - lo[1]))) for x in w]


def score(m: dict | None) -> float:
    """The largest of the metrics over their targets (<= 1: the case meets them); inf for a
    run that failed (a design that loses the vehicle meets nothing)."""
    if not m or m.get("status") != "ok":
        return math.inf
    return max(m[k] / TARGETS[k] for k in TARGETS)


def worst_corner(metrics: dict[tuple[int, ...], dict]) -> tuple[tuple[int, ...], float]:
    """The corner of the largest score, and that score (ties: the first in corner order)."""
    best, worst = None, -math.inf
    for c, m in metrics.items():
        s = score(m)
        if s > worst:
            best, worst = c, s
    return best, worst


# ------------------------------------------------------------------------- the study


@dataclass
class RobustResult:
    """What the search found (metrics keyed by design, and by corner: None is nominal)."""

    config: RobustConfig
    modes: dict[Design, list[tuple[float, float]]] = field(default_factory=dict)
    box_modes: dict[tuple, tuple] = field(default_factory=dict)  # zv_box's range, by feedback
    runs: dict[tuple[Design, tuple | None], dict] = field(default_factory=dict)
    searched: list[Design] = field(default_factory=list)
    chosen: Design | None = None
    two_dof: dict[tuple[Design, int], dict] = field(default_factory=dict)
    two_dof_chosen: Design | None = None
    confirm: dict[str, dict] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    wall: float = 0.0

    def corner_metrics(self, d: Design) -> dict[tuple[int, ...], dict]:
        return {
            c: m for (dd, c), m in self.runs.items() if dd == d and c is not None and 0 not in c
        }

    def meets(self, d: Design) -> bool:
        cm = self.corner_metrics(d)
        n = len(corners(self.config.parameters))
        return len(cm) == n and worst_corner(cm)[1] <= 1.0

    @property
    def shortest_ramp(self) -> float:
        ok = [d.ramp for d in self.searched if self.meets(d)]
        return min(ok) if ok else math.nan

    @property
    def failed_checks(self) -> int:
        return sum(1 for m in self.runs.values() if m.get("run_status", "").startswith("complete,"))


def _execute(pool, cases: dict, progress: bool, desc: str, res: RobustResult) -> dict:
    """Run ``cases`` (key -> (base, overrides, label)) through the pool: key -> metrics."""
    from studies.control import execute_cases

    return execute_cases(pool, cases, desc=desc, progress=progress, warnings=res.warnings)


def _case(rc: RobustConfig, d: Design, modes, signs, params=None, model="paper", ff_drag=None):
    params = rc.parameters if params is None else params
    from fem import config as config_mod

    sets = [
        *_model_sets(model, rc.elements_per_span),
        *profile_sets(rc.base, rc.speed, d.ramp, rc.dt, rc.hold_time),
        *design_sets(d, modes),
        *(corner_sets(rc.base, params, signs, model, ff_drag) if signs is not None else []),
    ]
    config_mod.load(rc.base, sets)  # valid before anything runs
    where = "nominal" if signs is None else _corner_label(params, signs)
    return rc.base, sets, f"{d.label}, ramp {d.ramp:g} s, {where}, {model}"


def _corner_label(params: Sequence[str], signs: Sequence[int]) -> str:
    pairs = zip(params, signs, strict=True)
    return ", ".join(f"{p} {100 * s * PARAMETERS[p][0]:+.0f} %" for p, s in pairs)


def search(rc: RobustConfig, execute: Callable[[dict, str], dict], res: RobustResult) -> None:
    """Up the ramp times: each open design family on the nominal loop, then the centres of
    the box's faces of those meeting the targets there, then the corners of those meeting
    them at every face; stop at the first ramp some design meets."""
    ff_drag = nominal_drag(rc.base, "paper")
    cs = corners(rc.parameters)
    closed: set[tuple] = set()
    for ramp in rc.ramp_times:
        todo = [d for d in rc.designs(ramp) if d.family not in closed]
        for d in todo:
            res.modes[d] = design_modes(rc.base, d, rc.speed, rc.dt, rc.parameters, res.box_modes)
        res.searched += todo
        nominal = {(d, None): _case(rc, d, res.modes[d], None) for d in todo}
        res.runs.update(execute(nominal, f"ramp {ramp:g} s, nominal"))
        hopeful = [d for d in todo if score(res.runs[(d, None)]) <= 1.0 or not rc.prune]
        # a design that fails inside the box fails the box: the faces' centres first
        faces = screening_points(rc.parameters)
        cases = {
            (d, c): _case(rc, d, res.modes[d], c, ff_drag=ff_drag) for d in hopeful for c in faces
        }
        res.runs.update(execute(cases, f"ramp {ramp:g} s, faces"))
        if rc.prune:
            hopeful = [d for d in hopeful if all(score(res.runs[(d, c)]) <= 1.0 for c in faces)]
        cases = {
            (d, c): _case(rc, d, res.modes[d], c, ff_drag=ff_drag) for d in hopeful for c in cs
        }
        res.runs.update(execute(cases, f"ramp {ramp:g} s, corners"))
        met = [d for d in hopeful if res.meets(d)]
        closed |= {d.family for d in met}
        if met and not rc.full:
            break
    best = [d for d in res.searched if res.meets(d)]
    if best:
        r = min(d.ramp for d in best)
        res.chosen = min(
            (d for d in best if d.ramp == r), key=lambda d: worst_corner(res.corner_metrics(d))[1]
        )


def two_dof_check(rc: RobustConfig, execute, res: RobustResult) -> None:
    """Every shaper with every PI, up the ramp times, with the vehicle mass -20 %, 0 and
    +20 % unknown to the feed-forward, to the first ramp time some design meets
    :data:`TWO_DOF` and the torque and tension targets at all three (``full``: every ramp);
    of those, the least worst score is the recommended two-degree-of-freedom drive."""
    for ramp in rc.ramp_times:
        designs = [d for d in rc.designs(ramp) if d.shaper != "none" and d.controller != "none"]
        for d in designs:
            if d not in res.modes:
                res.modes[d] = design_modes(
                    rc.base, d, rc.speed, rc.dt, rc.parameters, res.box_modes
                )
        cases = {
            (d, s): _case(rc, d, res.modes[d], (s,), params=("mass",))
            for d in designs
            for s in TWO_DOF_MASSES
        }
        res.two_dof.update(execute(cases, f"two-degree-of-freedom drive, ramp {ramp:g} s"))
        ok = [d for d in designs if _two_dof_meets(res, d)]
        if ok and res.two_dof_chosen is None:
            res.two_dof_chosen = min(
                ok, key=lambda d: max(_two_dof_score(res.two_dof[(d, s)]) for s in TWO_DOF_MASSES)
            )
        if ok and not rc.full:
            break


def _two_dof_score(m: dict, speed: float = 2.0) -> float:
    if not m or m.get("status") != "ok":
        return math.inf
    mean = abs(m["cruise_speed_mean"] / speed - 1.0)
    return max(m["ripple"] / TWO_DOF["ripple"], mean / TWO_DOF["mean_speed"], score(m))


def _two_dof_meets(res: RobustResult, d: Design) -> bool:
    sp = res.config.speed
    return all(_two_dof_score(res.two_dof.get((d, s)), sp) <= 1.0 for s in TWO_DOF_MASSES)


def confirm(rc: RobustConfig, pool, res: RobustResult, d: Design, signs) -> None:
    """The chosen design at its worst corner on the continuum models (time simulations)."""
    from studies.control import execute_cases

    for model in rc.confirm:
        ff = nominal_drag(rc.base, model, rc.elements_per_span)
        base, sets, lab = _case(rc, d, res.modes[d], signs, model=model, ff_drag=ff)
        nb, nsets, nlab = _case(rc, d, res.modes[d], None, model=model)
        cases = {"worst": (base, sets, lab), "nominal": (nb, nsets, nlab)}
        out: dict = {"feedforward_drag": ff}
        out.update(execute_cases(pool, cases, warnings=res.warnings))
        res.confirm[model] = out


def run(rc: RobustConfig) -> RobustResult:
    """Run the study, write ``rc.out`` and return the results.  An existing ``rc.out`` is
    an error (``FileExistsError``, before anything runs) unless ``rc.overwrite``; it is
    replaced only when the study has finished (written under a temporary name)."""
    import os

    from studies.cli import check_new_output
    from studies.sweep import make_executor

    out_path = check_new_output(rc.out, rc.overwrite)
    for r in rc.ramp_times:  # every profile fits the tank before anything runs
        profile_sets(rc.base, rc.speed, r, rc.dt, rc.hold_time)
    t0 = _time.perf_counter()
    res = RobustResult(config=rc)
    with make_executor(rc.workers, rc.scheduler) as pool:

        def execute(cases: dict, desc: str) -> dict:
            return _execute(pool, cases, rc.progress, desc, res)

        search(rc, execute, res)
        if rc.two_dof:
            two_dof_check(rc, execute, res)
        if res.chosen is not None and rc.confirm:
            c, _ = worst_corner(res.corner_metrics(res.chosen))
            confirm(rc, pool, res, res.chosen, c)
    res.wall = _time.perf_counter() - t0
    tmp = out_path.with_name(out_path.name + ".tmp")
    try:
        _write(tmp, res)
        os.replace(tmp, out_path)
    finally:
        tmp.unlink(missing_ok=True)
    return res


# ------------------------------------------------------------------------- output

METRICS = (
    ("ripple", "1", "cruise speed ripple, peak to peak over the whole cruise, relative to V"),
    ("cruise_speed_mean", "m/s", "mean vehicle speed over the cruise"),
    ("peak_tension", "N", "largest tension anywhere in the loop"),
    ("peak_torque", "N m", "largest |torque| on W1"),
)


def _ds(g, name, data, units, description, dims=()):
    from studies.results import write_array

    return write_array(g, name, data, units, description, dims)


def _design_table(g, designs: Sequence[Design], modes: dict) -> None:
    dim = ("design",)
    _ds(g, "design", np.arange(len(designs)), "1", "index of the design", dim)
    _ds(g, "label", [d.label for d in designs], "1", "shaper and feedback", dim)
    _ds(g, "ramp_time", [d.ramp for d in designs], "s", "ramp time", dim)
    _ds(g, "shaper", [d.shaper for d in designs], "1", "input shaper", dim)
    _ds(g, "shaper_modes", [d.modes for d in designs], "1", "modes shaped", dim)
    _ds(g, "controller", [d.controller for d in designs], "1", "feedback", dim)
    _ds(g, "kp", [d.kp for d in designs], "N m s/m", "proportional gain", dim)
    _ds(g, "ki", [d.ki for d in designs], "N m/m", "integral gain", dim)
    f = np.full((len(designs), 3), np.nan)
    z = np.full((len(designs), 3), np.nan)
    for i, d in enumerate(designs):
        for j, (fj, zj) in enumerate(modes.get(d, [])):
            f[i, j], z[i, j] = fj, zj
    what = "frequency of each shaped mode (nominal loop, with the design's controller)"
    _ds(g, "shaper_frequency", f, "Hz", what, ("design", "mode"))
    _ds(g, "shaper_damping", z, "1", "damping ratio of each shaped mode", ("design", "mode"))


def _metrics(g, get, shape, dims) -> None:
    for key, unit, what in METRICS:
        A = np.full(shape, np.nan)
        for idx in np.ndindex(*shape):
            m = get(idx)
            if m and m.get("status") == "ok":
                A[idx] = m[key]
        _ds(g, key, A, unit, what, dims)
    S = np.full(shape, np.nan)
    for idx in np.ndindex(*shape):
        m = get(idx)
        if m is not None:
            S[idx] = score(m)
    _ds(g, "score", S, "1", "largest metric over its target (inf: the run failed)", dims)


def _write(path: Path, res: RobustResult) -> None:
    """Layout: docs/control.md ("Robust design")."""
    import h5py

    from studies.results import mark_conventions, provenance

    rc = res.config
    path.parent.mkdir(parents=True, exist_ok=True)
    designs = res.searched
    cs = corners(rc.parameters)
    with h5py.File(path, "w") as f:
        f.attrs.update(provenance())
        mark_conventions(f)
        f.attrs["study"] = "studies.robust"
        f.attrs["config"] = json.dumps(dataclasses.asdict(rc))
        f.attrs["targets"] = json.dumps(TARGETS)
        f.attrs["wall_time"] = res.wall
        f.attrs["shortest_ramp"] = res.shortest_ramp
        f.attrs["chosen"] = res.chosen.label if res.chosen else ""
        f.attrs["failed_checks"] = res.failed_checks
        f.attrs["warnings"] = json.dumps(res.warnings)

        g = f.create_group("box")
        _ds(g, "parameter", list(rc.parameters), "1", "uncertain parameter", ("parameter",))
        what = [PARAMETERS[p][1] for p in rc.parameters]
        _ds(g, "description", what, "1", "what the parameter is", ("parameter",))
        hw = [PARAMETERS[p][0] for p in rc.parameters]
        _ds(g, "half_width", hw, "1", "relative half-width of the box", ("parameter",))
        _ds(g, "corner", np.arange(len(cs)), "1", "index of the corner", ("corner",))
        what = "sign of each parameter's offset at the corner"
        _ds(g, "signs", np.array(cs, dtype=np.int8), "1", what, ("corner", "parameter"))

        g = f.create_group("designs")
        g.attrs["description"] = "every design the search ran, at the nominal loop and corners"
        _design_table(g, designs, res.modes)
        h = g.create_group("nominal")
        _metrics(h, lambda i: res.runs.get((designs[i[0]], None)), (len(designs),), ("design",))
        h = g.create_group("corners")
        _metrics(
            h,
            lambda i: res.runs.get((designs[i[0]], cs[i[1]])),
            (len(designs), len(cs)),
            ("design", "corner"),
        )
        faces = screening_points(rc.parameters)
        h = g.create_group("faces")
        what = "sign of each parameter's offset at the face's centre (0: nominal)"
        _ds(h, "face", np.arange(len(faces)), "1", "index of the face", ("face",))
        _ds(h, "signs", np.array(faces, dtype=np.int8), "1", what, ("face", "parameter"))
        _metrics(
            h,
            lambda i: res.runs.get((designs[i[0]], faces[i[1]])),
            (len(designs), len(faces)),
            ("design", "face"),
        )
        wc = np.full(len(designs), -1)
        ws = np.full(len(designs), np.nan)
        for i, d in enumerate(designs):
            cm = res.corner_metrics(d)
            if len(cm) == len(cs):
                c, s = worst_corner(cm)
                wc[i], ws[i] = cs.index(c), s
        _ds(
            g, "worst_corner", wc, "1", "the corner of the largest score (-1: not run)", ("design",)
        )
        _ds(g, "worst_score", ws, "1", "the score at the worst corner (<= 1: meets)", ("design",))
        meets = np.array([int(res.meets(d)) for d in designs], dtype=np.int8)
        _ds(g, "meets", meets, "1", "1: meets the targets at every corner", ("design",))

        if res.chosen is not None:
            g = f.create_group("chosen")
            d = res.chosen
            c, s = worst_corner(res.corner_metrics(d))
            g.attrs.update(
                label=d.label, ramp_time=d.ramp, shaper=d.shaper, shaper_modes=d.modes,
                controller=d.controller, kp=d.kp, ki=d.ki, worst_score=s,
                worst_corner=_corner_label(rc.parameters, c),
            )  # fmt: skip
            _ds(
                g,
                "worst_signs",
                np.array(c, dtype=np.int8),
                "1",
                "its worst corner",
                ("parameter",),
            )
            for model, out in res.confirm.items():
                h = g.create_group(f"confirm_{model}")
                h.attrs["feedforward_drag"] = out["feedforward_drag"]
                for where in ("worst", "nominal"):
                    m = out[where]
                    k = h.create_group(where)
                    k.attrs["status"] = m.get("status", "")
                    if m.get("status") == "ok":
                        for key, *_ in METRICS:
                            k.attrs[key] = m[key]
                        k.attrs["score"] = score(m)
                        _ds(k, "time", m["time"], "s", "time", ("time",))
                        _ds(k, "vehicle_speed", m["speed"], "m/s", "vehicle speed", ("time",))

        if res.two_dof:
            g = f.create_group("two_dof")
            g.attrs["targets"] = json.dumps(TWO_DOF)
            g.attrs["chosen"] = res.two_dof_chosen.label if res.two_dof_chosen else ""
            tdesigns = list(dict.fromkeys(d for d, _ in res.two_dof))
            _design_table(g, tdesigns, res.modes)
            ms = list(TWO_DOF_MASSES)
            what = "vehicle mass offset, relative to the feed-forward's (-1: -20 %)"
            _ds(g, "mass_sign", np.array(ms, dtype=np.int8), "1", what, ("mass_case",))
            _metrics(
                g, lambda i: res.two_dof.get((tdesigns[i[0]], ms[i[1]])),
                (len(tdesigns), len(ms)), ("design", "mass_case"),
            )  # fmt: skip
            meets = np.array([int(_two_dof_meets(res, d)) for d in tdesigns], dtype=np.int8)
            _ds(g, "meets", meets, "1", "1: ripple and mean speed met at every mass", ("design",))


def tables(path: str | Path) -> str:
    """The study's tables, from its file."""
    import h5py

    lines: list[str] = []
    with h5py.File(path, "r") as f:
        g = f["designs"]
        labels = [x.decode() if isinstance(x, bytes) else str(x) for x in g["label"][()]]
        ramps, ws = g["ramp_time"][()], g["worst_score"][()]
        nom = g["nominal/score"][()]
        cor = g["corners"]
        par = [x.decode() if isinstance(x, bytes) else str(x) for x in f["box/parameter"][()]]
        signs = f["box/signs"][()]
        lines.append("Robust design at 2 m/s, whole travel: score = max(ripple / 0.3 %, torque /")
        lines.append("1231 N m, tension / 5071 N) at the worst corner of the box (<= 1 meets)")
        lines.append("")
        head = f"{'design':<34} {'ramp':>5} {'nominal':>8} {'worst':>8}  worst corner"
        lines += [head, "-" * len(head)]
        skipped = 0
        for i, lab in enumerate(labels):
            if not nom[i] <= 1.0:
                skipped += 1
                continue
            wc = int(g["worst_corner"][i])
            corner = _corner_label(par, signs[wc]) if wc >= 0 else "-"
            extra = ""
            if wc >= 0:
                r, t, T = (cor[k][i, wc] for k in ("ripple", "peak_torque", "peak_tension"))
                extra = f" ({100 * r:.3f} %, {t:.0f} N m, {T:.0f} N)"
            lines.append(f"{lab:<34} {ramps[i]:5.2f} {nom[i]:8.3f} {ws[i]:8.3f}  {corner}{extra}")
        lines.append(f"({skipped} more designs miss the targets on the nominal loop: in the file)")
        lines.append("")
        sr = f.attrs["shortest_ramp"]
        if "chosen" in f:
            c = f["chosen"]
            lines.append(
                f"shortest ramp meeting the targets: {sr:g} s; chosen: {c.attrs['label']} "
                f"(worst score {c.attrs['worst_score']:.3f} at {c.attrs['worst_corner']})"
            )
            for name in c:
                if not name.startswith("confirm_"):
                    continue
                for where in ("nominal", "worst"):
                    a = c[f"{name}/{where}"].attrs
                    if a["status"] == "ok":
                        lines.append(
                            f"  {name[8:]:>6} {where:>7}: ripple {100 * a['ripple']:.3f} %, "
                            f"torque {a['peak_torque']:.0f} N m, tension {a['peak_tension']:.0f}"
                            f" N, mean {a['cruise_speed_mean']:.4f} m/s, score {a['score']:.3f}"
                        )
                    else:
                        lines.append(f"  {name[8:]:>6} {where:>7}: {a['status']}")
        else:
            lines.append("no design of the space meets the targets at every corner")
        if "two_dof" in f:
            g = f["two_dof"]
            lines.append("")
            lines.append("Two-degree-of-freedom drive (shaper + PI), vehicle mass -20/0/+20 %")
            lines.append("unknown to the feed-forward: ripple (%), mean speed error (%)")
            labels = [x.decode() if isinstance(x, bytes) else str(x) for x in g["label"][()]]
            for i, lab in enumerate(labels):
                cells = []
                for j in range(g["ripple"].shape[1]):
                    r, v = g["ripple"][i, j], g["cruise_speed_mean"][i, j]
                    cells.append(
                        "failed"
                        if not np.isfinite(r)
                        else f"{100 * r:6.3f} {100 * (v / 2 - 1):+.2f}"
                    )
                ok = "meets" if g["meets"][i] else ""
                lines.append(
                    f"{lab:<34} {g['ramp_time'][i]:5.2f}  " + " | ".join(cells) + f"  {ok}"
                )
            ch = g.attrs["chosen"]
            lines.append(f"recommended: {ch}" if ch else "no two-degree-of-freedom design meets it")
    return "\n".join(lines)


def plot(path: str | Path, fig_dir: str | Path | None = None) -> list[Path]:
    """``robust.png`` beside the file (or in ``fig_dir``): the worst-corner score of every
    design family against the ramp time, and the chosen design's speed over the cruise, at
    its worst corner and nominal, on the continuum models."""
    import h5py

    from studies.figures import _pyplot, save_figure

    plt = _pyplot()
    path = Path(path)
    fig_dir = Path(fig_dir) if fig_dir is not None else path.parent
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    with h5py.File(path, "r") as f:
        g = f["designs"]
        labels = [x.decode() if isinstance(x, bytes) else str(x) for x in g["label"][()]]
        ramps, ws, nom = g["ramp_time"][()], g["worst_score"][()], g["nominal/score"][()]
        for lab in dict.fromkeys(labels):
            sel = np.array([x == lab for x in labels])
            y = np.where(np.isfinite(ws[sel]), ws[sel], nom[sel])
            a1.semilogy(ramps[sel], np.clip(y, 1e-2, 1e3), "o-", ms=3, label=lab)
        a1.axhline(1.0, color="k", lw=0.8, ls="--")
        a1.set_xlabel("ramp time [s]")
        a1.set_ylabel("score at the worst corner (nominal if not run)")
        a1.set_title("designs against the targets (<= 1 meets)")
        a1.legend(fontsize=6, ncol=2)
        if "chosen" in f:
            c = f["chosen"]
            for name in c:
                if not name.startswith("confirm_"):
                    continue
                for where, ls in (("nominal", ":"), ("worst", "-")):
                    k = c[f"{name}/{where}"]
                    if "time" in k:
                        t, v = k["time"][()], k["vehicle_speed"][()]
                        # the cruise: after the ramp up, before the ramp down
                        tr = c.attrs["ramp_time"]
                        sel = (t >= tr) & (t <= t[-1] - tr)
                        V = json.loads(f.attrs["config"])["speed"]
                        a2.plot(t[sel], 100.0 * (v[sel] / V - 1.0), ls, lw=0.9,
                                label=f"{name[8:]} {where}")  # fmt: skip
            a2.set_title(f"chosen: {c.attrs['label']}, {c.attrs['ramp_time']:g} s ramp", fontsize=8)
            if a2.lines:
                a2.legend(fontsize=7)
        a2.set_xlabel("time [s]")
        a2.set_ylabel("vehicle speed in the cruise, v / V - 1 [%]")
    fig.tight_layout()
    return [save_figure(fig, fig_dir / "robust.png")]


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit codes: 0 a design meets the targets, 1 failed (the --out
    file as it was), 2 bad input, 3 no design of the space meets them at every corner, or
    runs failed their energy audit (each counted in a ``warning:`` line)."""
    from studies.cli import (
        EXIT_FAILED,
        USER_ERRORS,
        ArgumentParser,
        error,
        one_line,
        report_on_interrupt,
    )

    p = ArgumentParser(
        prog="python -m studies.robust",
        description="Drive designs against the worst corner of the loop's uncertainty "
        "(docs/control.md, 'Robust design').",
    )
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a smaller space, no confirmation")
    size.add_argument("--full", action="store_true", help="the whole space, every ramp time")
    p.add_argument("--planar", action="store_true", help="confirm on the planar cable too")
    p.add_argument(
        "--ramps", default=None, help="ramp times to search, s, ascending: 3.2,3.6 (default: all)"
    )
    p.add_argument("--no-two-dof", action="store_true", help="skip the two-DOF drive check")
    p.add_workers(default_workers())
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--out", default="data/results/robust.h5", help="HDF5 file; figure beside it")
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    a = p.parse_args(argv)
    kw: dict = dict(
        out=a.out, overwrite=a.overwrite, workers=a.workers, scheduler=a.scheduler,
        progress=not a.quiet,
    )  # fmt: skip
    if a.no_two_dof:
        kw["two_dof"] = False
    try:
        if a.ramps is not None:
            try:
                kw["ramp_times"] = tuple(float(x) for x in a.ramps.split(","))
            except ValueError:
                raise ValueError(
                    f"--ramps {a.ramps!r}: must be ramp times in s, comma-separated (3.2,3.6)"
                ) from None
        rc = RobustConfig.quick(**kw) if a.quick else (
            RobustConfig.full_space(**kw) if a.full else RobustConfig(**kw)
        )  # fmt: skip
        if a.planar:
            rc = dataclasses.replace(
                rc, confirm=tuple(dict.fromkeys((*rc.confirm, "fe", "planar")))
            )
        from studies.cli import check_new_output

        check_new_output(rc.out, rc.overwrite)
    except USER_ERRORS as exc:
        msg = str(exc)
        if msg.startswith("ramp_times ="):  # the option that set it
            msg = "--ramps" + msg[len("ramp_times") :]
        return error(msg)
    report_on_interrupt(rc.out, run_by_run=False)
    from studies.sweep import SchedulerUnreachable

    try:
        res = run(rc)
    except SchedulerUnreachable as exc:
        return error(f"{one_line(exc)} (nothing was written; {rc.out} is as it was)")
    except Exception as exc:
        return error(f"{one_line(exc)} (nothing was written; {rc.out} is as it was)", EXIT_FAILED)
    print(tables(rc.out))
    figs = plot(rc.out)
    print(f"\nwrote {rc.out} and {', '.join(str(f) for f in figs)}")
    if res.warnings:  # mostly the compression of designs that miss the targets
        print(
            f"warning: {len(res.warnings)} run warnings (in the file's attribute 'warnings')",
            file=sys.stderr,
        )
    from studies.run import EXIT_CHECKS_FAILED

    if res.failed_checks:  # as every multi-case study: the metrics are kept, suspect
        print(
            f"warning: {res.failed_checks} runs failed their energy audit (attribute "
            "'failed_checks'; their metrics are suspect)",
            file=sys.stderr,
        )
    if res.chosen is None:
        print("error: no design of the space meets the targets at every corner", file=sys.stderr)
    return EXIT_CHECKS_FAILED if res.chosen is None or res.failed_checks else 0


if __name__ == "__main__":
    raise SystemExit(main())
