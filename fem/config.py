"""Run configuration: frozen, keyword-only dataclasses loaded from TOML.

Every field carries its SI unit in a comment. Values are checked on construction:
a bad value raises ``ValueError`` naming the key, the value and what is allowed,
and the loader rejects unknown keys and wrong types the same way.

The towing loop of the paper is described by the sections ``tank``,
``towing_wheel``, ``guide_wheel``, ``vehicle``, ``cable`` and ``load``.
Other cable systems (a bar with a tip mass, a span between fixed ends, an
elevator) are described by explicit ``[[bodies]]`` and ``[[spans]]`` tables
with ``system.kind = "custom"``; see ``docs/config.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import reprlib
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from fem.drums import drum_hauls_in, min_length, span_elements

__all__ = [
    "Body",
    "Cable",
    "Config",
    "Drive",
    "Environment",
    "Load",
    "Mesh",
    "Output",
    "Pulley",
    "Solver",
    "Span",
    "System",
    "Tank",
    "Vehicle",
    "SHAPER_KEYS",
    "apply_overrides",
    "from_dict",
    "load",
    "loads",
    "planar_only_keys",
    "read",
    "reference_travel",
    "reset_overrides",
    "shaper_frequency_error",
    "shaper_frequency_limit",
    "shared_overrides",
    "unread_keys",
    "to_dict",
    "to_toml",
]


# Largest integer a config takes (counts, seeds): what an int64 holds, with room.
MAX_INT = 2**53
# Most modes an input shaper is designed for (drive.shaper_frequency, drive.shaper_modes).
# One shaper per mode, convolved: n modes give up to 2^n (ZV) or 3^n (ZVD, EI) impulses,
# each a term of the shaped reference at every evaluation of the drive.  Measured at 8
# ZVD modes (3 to 9.3 Hz): 3598 impulses once those within dt / 10 are merged
# (fem.drive.shaper), and the 8-DOF model's 6000 steps took 2.65 s against 0.74 s with one
# mode.  Each mode also lengthens the shaped move by half a period (ZV) or a period (ZVD,
# EI) of its own, and a drive is designed for the few lowest modes that the vehicle's
# speed shows (three in docs/control.md).  Beyond 8 the cost doubles or triples per mode
# (unmerged, 16 ZV modes took 20 s, 24 took 0.9 GB; 200 000 used the machine's memory).
MAX_SHAPER_MODES = 8
# Most [[bodies]] and [[spans]] tables of a custom system.  Every body and span writes a
# group of datasets to the results file (a mass body 3, a span about 9 to 13), and HDF5
# attaches every dataset to the one time scale, whose list of them holds at most 4085
# (measured: a chain of 1000 spans ran, then failed with an input/output error when its
# run was closed; 100 spans, 1213 datasets, closed cleanly).  100 of each stay below
# 2000 datasets; a cable system described table by table has a few dozen at most.
MAX_BODIES = 100
MAX_SPANS = 100
# Most time steps of a run: 1e9 steps of the smallest model take hours and write
# gigabytes; a step count beyond it is a typo in dt or t_end.
MAX_STEPS = 10**9


# Longest quotation of a user's value in an error message: a 2e6-entry array or a 50 MB
# string made one-line errors of 9-50 MB (issue 22, item 14).  80 characters show what the
# value starts with, which is enough to find it in the file.
MAX_QUOTED = 80

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxtuple = _REPR.maxlist = _REPR.maxdict = _REPR.maxset = 8
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = 60


def quoted(value: Any) -> str:
    """``repr(value)`` for an error message, cut to about :data:`MAX_QUOTED` characters with
    the full size: ``'aaaa...aaaa' (50000000 characters)``, ``[1.0, 1.0, ...] (2000000
    entries)``.  Never builds the full repr of a large or deeply nested value."""
    try:
        text = _REPR.repr(value)
    except RecursionError:  # a user type's own __repr__
        text = f"<{type(value).__name__}>"
    size = ""
    if isinstance(value, str | bytes) and len(value) > _REPR.maxstring:
        size = f" ({len(value)} characters)"
    elif isinstance(value, list | tuple | dict | set) and len(value) > _REPR.maxlist:
        size = f" ({len(value)} entries)"
    if len(text) > MAX_QUOTED:
        text = text[: MAX_QUOTED - 3] + "..."
    return text + size


def _cut(text: str) -> str:
    """Plain text (a key, a name) cut like :func:`quoted`."""
    if len(text) <= MAX_QUOTED:
        return text
    return f"{text[: MAX_QUOTED - 3]}... ({len(text)} characters)"


def _check(ok: bool, name: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ValueError(f"{name} = {quoted(value)}: must be {allowed}")


def _positive(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(math.isfinite(v) and v > 0, n, v, "> 0")


def _non_negative(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(math.isfinite(v) and v >= 0, n, v, ">= 0")


def _finite(obj: Any, infinite: tuple[str, ...] = ()) -> None:
    """Every number of a section (arrays of numbers too) must be finite: TOML can spell
    ``nan`` and ``inf``, and a non-finite value only shows up later, as a singular
    iteration matrix or a NaN state, far from the key that caused it.  The fields named in
    ``infinite`` may be +-inf (a limit that means "none", as drive.friction), not nan."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.name in infinite:
            if isinstance(v, float) and math.isnan(v):
                raise ValueError(f"{f.name} = {quoted(v)}: must be a number (not nan)")
            continue
        items = v if isinstance(v, tuple) else (v,)
        for x in items:
            if isinstance(x, float) and not math.isfinite(x):
                raise ValueError(f"{f.name} = {quoted(v)}: must be finite (not nan or inf)")
            # an integer the compiled loop cannot hold (int64) is no count of anything
            if isinstance(x, int) and not isinstance(x, bool) and abs(x) > MAX_INT:
                raise ValueError(f"{f.name} = {quoted(v)}: must be at most {MAX_INT:.3g} in size")


# Names become HDF5 group names (``spans/<name>/...``, ``<body>/position``) and parts of
# file names, so they must be single path components.
_RESERVED_BODY_NAMES = ("spans", "audit", "conservation", "solver", "remesh", "time", "summary")


def _check_name(obj: Any) -> None:
    n = obj.name
    _check(
        isinstance(n, str) and n.strip() == n and n not in ("", ".", "..") and "/" not in n,
        "name",
        n,
        "a non-empty single name without '/', not '.' or '..', and no surrounding spaces",
    )


@dataclass(frozen=True, kw_only=True)
class Cable:
    """Axial properties of the cable (one cable for the whole loop)."""

    youngs_modulus: float = 6.0e9  # Pa
    area: float = 2.27e-4  # m^2, metallic cross-section
    density: float = 970.0  # kg/m^3, mass per length = density * area
    retardation_time: float = 1.0e-3  # s, Kelvin-Voigt eta / E
    pretension: float = 3500.0  # N, tension T0 set by the tensioners
    slack: bool = False  # True: tension-only (a slack element carries zero force)
    # "axial": motion along the cable only; "planar": axial and transverse motion in the
    # vertical plane of the loop, with gravity, buoyancy and drag (docs/theory.md, 5)
    kinematics: Literal["axial", "planar"] = "axial"
    diameter: float = 0.017  # m, hydrodynamic diameter (drag); buoyancy uses the area
    drag_normal: float = 1.2  # normal drag coefficient (Morison, on the diameter)
    drag_tangential: float = 0.01  # tangential drag coefficient (on the perimeter pi d)
    # largest strain T / EA a result is trusted at (the law is linear-elastic): above it
    # the run is marked "complete, strain limit exceeded" (docs/config.md gives the source)
    max_strain: float = 0.03
    # planar cable: Morison added-mass coefficients of the submerged cable, on the water
    # displaced by the diameter, rho_w pi d^2 / 4 per length (docs/theory.md, 5.12)
    added_mass_normal: float = 1.0  # across the span (BRIEF 7: 0.227 kg/m, the rope's own)
    added_mass_tangential: float = 0.0  # along the span (BRIEF 7: about 0)

    def __post_init__(self) -> None:
        _finite(self)
        _positive(self, "youngs_modulus", "area", "density", "diameter", "max_strain")
        _non_negative(self, "retardation_time", "pretension", "drag_normal", "drag_tangential")
        _non_negative(self, "added_mass_normal", "added_mass_tangential")
        _check(
            self.kinematics in ("axial", "planar"),
            "kinematics",
            self.kinematics,
            "'axial' or 'planar'",
        )
        # the rules across this section's fields are validate()'s (_cable_rules)

    @property
    def EA(self) -> float:  # N
        return self.youngs_modulus * self.area

    @property
    def etaA(self) -> float:  # N s, viscous axial coefficient eta * A
        return self.retardation_time * self.EA

    @property
    def mu(self) -> float:  # kg/m, mass per unit (pretensioned) length
        return self.density * self.area


@dataclass(frozen=True, kw_only=True)
class Environment:
    """Gravity and the water (planar cable only; the axial model has no gravity)."""

    gravity: float = 9.81  # m/s^2, acceleration of gravity, acting in -y; 0 turns it off
    water_density: float = 1000.0  # kg/m^3, fresh water (buoyancy and drag)

    def __post_init__(self) -> None:
        _finite(self)
        _non_negative(self, "gravity", "water_density")


@dataclass(frozen=True, kw_only=True)
class Pulley:
    """A wheel of the towing loop on its tensioning carriage."""

    radius: float  # m
    inertia: float  # kg m^2, about the axle
    carriage_mass: float  # kg, equivalent mass of carriage and wheel
    carriage_stiffness: float = 1.0e4  # N/m, tensioner spring about equilibrium
    carriage_damping: float = 2.0e3  # N s/m, tensioner damper
    # N m, the bearing's Coulomb torque on the wheel's rotation (issue 25); 0: frictionless
    bearing_friction: float = 0.0

    def __post_init__(self) -> None:
        _finite(self)
        _positive(self, "radius", "inertia", "carriage_mass")
        _non_negative(self, "carriage_stiffness", "carriage_damping", "bearing_friction")


@dataclass(frozen=True, kw_only=True)
class Vehicle:
    mass: float = 1200.0  # kg
    drag_coefficient: float = 15.4  # N s^2/m^2, drag f = c v|v| (0.5 rho Cd A)
    # planar cable: "guided" (held on its line by the guide ropes) or "free" (a transverse
    # DOF with the vehicle's mass, weight and buoyancy)
    transverse: Literal["guided", "free"] = "guided"
    volume: float = 1.2  # m^3, displaced volume (buoyancy; 1.2 m^3 is neutral in fresh water)
    # kg, the water's added mass along the line of travel: inertia in the dynamics and the
    # feed-forward, no weight (every model; a free vehicle's transverse DOF does not take it)
    added_mass: float = 0.0

    def __post_init__(self) -> None:
        _finite(self)
        _positive(self, "mass")
        _non_negative(self, "drag_coefficient", "volume", "added_mass")
        _check(
            self.transverse in ("guided", "free"),
            "transverse",
            self.transverse,
            "'guided' or 'free'",
        )


@dataclass(frozen=True, kw_only=True)
class Tank:
    length: float = 40.0  # m, distance between the tangent points of the wheels
    vehicle_start: float = 1.0  # m, vehicle position measured from the guide wheel
    # planar cable: fraction of each run under water (buoyancy and drag scale with it)
    lower_submerged: float = 1.0  # the lower run carries the vehicle, in the water
    upper_submerged: float = 0.0  # the upper run returns in air

    def __post_init__(self) -> None:
        _finite(self)
        _positive(self, "length")
        for n in ("lower_submerged", "upper_submerged"):
            v = getattr(self, n)
            _check(math.isfinite(v) and 0.0 <= v <= 1.0, n, v, "a fraction in [0, 1]")
        # vehicle_start against length: validate() (_tank_rules)


# Fewest time steps a speed ramp may take.  The feed-forward torque follows the ramp's
# acceleration, a half sine over ``ramp_time`` that is zero at both ends: a ramp of one
# step is sampled only at its zeros and the wheel is never driven (a 2 m/s target gave
# 0.077 m/s).  The velocity gained over the ramp is the integral of that half sine, which
# the time integration resolves like the trapezoidal rule over n steps, with the relative
# error 1 - (pi / 2n) cot(pi / 2n) ~ (pi / n)^2 / 12: 0.8 % at 10 steps, 0.21 % at 20,
# 0.05 % at 40.  At least 20 steps keep the ramp's speed error below a quarter of a percent.
MIN_RAMP_STEPS = 20


@dataclass(frozen=True, kw_only=True)
class Load:
    """Target speed profile; the torque is its rigid-body feed-forward."""

    speed: float = 2.0  # m/s, cruise speed V
    ramp_time: float = 2.0  # s, cosine ramp 0 -> V (and V -> 0 at the end)
    hold_time: float = 2.0  # s, cruise at V
    torque: Literal["feedforward", "none"] = "feedforward"
    # a CSV file of tabulated forces, torques and prescribed speeds (fem.inputs): relative
    # to the config file's folder in a file, else to the working folder; "": none
    history: str = ""

    def __post_init__(self) -> None:
        if self.history:
            # absolute from here on: a worker in another folder reads the same file
            object.__setattr__(self, "history", str(Path(self.history).expanduser().absolute()))
        _finite(self)
        _non_negative(self, "speed", "hold_time")
        _positive(self, "ramp_time")
        _check(
            self.torque in ("feedforward", "none"), "torque", self.torque, "'feedforward' or 'none'"
        )


# t_end / dt may differ from a whole number by round-off only: 6.0 / 1e-3 evaluates to
# 5999.999999999999 (a relative 1.5e-16).  1e-9 of the step count is far above that and
# far below any real mismatch (the last step would be short by 1e-9 of the run or less).
STEP_COUNT_RTOL = 1e-9


@dataclass(frozen=True, kw_only=True)
class Schedule:
    """Gains of the PI/PID against the position of the measured body (``[drive.schedule]``,
    docs/theory.md 6.5): linear between the positions, held at the end values beyond them.
    ``position = []`` (the default): no schedule, the fixed ``drive.kp``, ``ki``, ``kd``.
    """

    position: tuple[float, ...] = ()  # m, the vehicle's position from W2 (custom: from start)
    kp: tuple[float, ...] = ()  # N m per m/s, at each position
    ki: tuple[float, ...] = ()  # N m per m, at each position
    kd: tuple[float, ...] = ()  # N m per m/s^2, at each position ([]: 0, controller 'pi')

    def __post_init__(self) -> None:
        num = lambda x: isinstance(x, int | float) and not isinstance(x, bool)  # noqa: E731
        for n in ("position", "kp", "ki", "kd"):
            v = getattr(self, n)
            _check(
                len(v) <= MAX_SCHEDULE_POINTS,
                n,
                list(v),
                f"an array of at most {MAX_SCHEDULE_POINTS} values "
                "(fem.config.MAX_SCHEDULE_POINTS)",
            )
            what = "positions (m)" if n == "position" else "gains >= 0"
            _check(
                all(num(x) and math.isfinite(x) and (n == "position" or x >= 0.0) for x in v),
                n,
                list(v),
                f"an array of finite {what}",
            )
            object.__setattr__(self, n, tuple(float(x) for x in v))
        x = self.position
        if not x:
            for n in ("kp", "ki", "kd"):
                v = list(getattr(self, n))
                _check(not v, n, v, "[] when position = [] (no schedule)")
            return
        _check(len(x) >= 2, "position", list(x), "at least 2 positions (or [] for no schedule)")
        _check(
            all(b > a for a, b in zip(x[:-1], x[1:], strict=True)),
            "position",
            list(x),
            "strictly increasing (sorted, no position twice)",
        )
        for n in ("kp", "ki"):
            v = list(getattr(self, n))
            _check(len(v) == len(x), n, v, f"{len(x)} gains, one per position")
        _check(
            len(self.kd) in (0, len(x)),
            "kd",
            list(self.kd),
            f"[] or {len(x)} gains, one per position",
        )

    @property
    def active(self) -> bool:
        return bool(self.position)


# Most points of a gain schedule: each is a row of the drive's compiled table, searched at
# every sample; 1000 resolve any travel of this code's tanks to centimetres.
MAX_SCHEDULE_POINTS = 1000


@dataclass(frozen=True, kw_only=True)
class Drive:
    """How the towing wheel is driven (docs/theory.md, section 6; docs/control.md).

    The defaults are the feed-forward torque of ``[load]``, continuous in time, as
    before this section existed.  ``controller = "pi"`` or ``"pid"`` adds a sampled
    speed controller on the ``measure``-d speed (zero-order hold, torque and torque-rate
    limits, anti-windup, sensor noise); ``shaper`` convolves the speed profile with an
    input shaper (the feed-forward follows the shaped profile; the shaped ramp still
    ends at ``load.ramp_time``).  ``schedule`` gives the controller's gains against the
    measured body's position; ``torque_limit`` and ``torque_rate_limit`` apply to the
    feed-forward without a controller too (issue 24; docs/theory.md 6.5).
    """

    controller: Literal["none", "pi", "pid"] = "none"
    measure: Literal["vehicle", "wheel"] = "vehicle"  # vehicle speed or W1's encoder (r1 w1)
    vehicle: str = "vehicle"  # custom systems: the mass body whose speed is measured
    feedforward: bool = True  # controller: add the rigid-loop feed-forward torque
    kp: float = 0.0  # N m per m/s, proportional gain on the speed error
    ki: float = 0.0  # N m per m, integral gain (on the integrated speed error)
    kd: float = 0.0  # N m per m/s^2, derivative gain (on the measured speed)
    derivative_filter: float = 0.01  # s, time constant of the derivative's low-pass
    sample_period: float = 0.0  # s, a multiple of solver.dt; 0: every step
    torque_limit: float = 0.0  # N m, |torque| <= limit; 0: no limit
    torque_rate_limit: float = 0.0  # N m/s, |d torque / dt| <= limit; 0: no limit
    anti_windup: Literal["none", "clamping", "back_calculation"] = "clamping"
    tracking_time: float = 0.0  # s, back-calculation time constant; 0: kp / ki
    noise: float = 0.0  # m/s, standard deviation of the speed sensor's white noise
    seed: int = 0  # of the sensor noise
    shaper: Literal["none", "zv", "zvd", "ei"] = "none"
    shaper_modes: int = 1  # modes shaped (from the eigen-analysis) when shaper_frequency = []
    # Hz, the modes to shape (one shaper each, convolved); []: from the model's eigen-analysis
    shaper_frequency: tuple[float, ...] = ()
    shaper_damping: tuple[float, ...] = ()  # damping ratio of each, in [0, 1)
    shaper_tolerance: float = 0.05  # EI: residual vibration allowed at the design frequency
    # what the feed-forward's rigid-loop inverse dynamics assume (issue 24), where the rig is
    # not known: the vehicle's mass (kg; "vehicle": vehicle.mass, or the mass of the body
    # drive.vehicle names) and the quadratic drag coefficient of every resistance together
    # (N s^2/m^2, the bodies' and the rope's; "model": the model's own)
    feedforward_mass: float | Literal["vehicle"] = "vehicle"
    feedforward_drag: float | Literal["model"] = "model"
    # N m at the driven wheel, the bearings' torque the feed-forward assumes (issue 25;
    # "model": the model's own, tau_b of the driven wheel plus each other's times r / r_i)
    feedforward_bearing: float | Literal["model"] = "model"
    # gains against the measured body's position (issue 24); empty: the fixed kp, ki, kd
    schedule: Schedule = field(default_factory=Schedule)
    # Coulomb friction coefficient between the drive wheel and the cable (issue 25,
    # docs/theory.md 3.9); inf: no slip (the cable's material moves with the wheel's rim)
    friction: float = math.inf
    # N/m, the distributed arc's stick stiffness k_t (mesh.elements_on_wheel > 1; the lumped
    # element sticks exactly); 0: STICK_STIFFNESS_FACTOR times a node's own in a step
    stick_stiffness: float = 0.0

    def __post_init__(self) -> None:
        # first, before anything walks the arrays: their length is the cost of the shaper
        for n in ("shaper_frequency", "shaper_damping"):
            v = getattr(self, n)
            _check(
                len(v) <= MAX_SHAPER_MODES,
                n,
                v,
                f"an array of at most {MAX_SHAPER_MODES} values (one shaper per mode, "
                "convolved; fem.config.MAX_SHAPER_MODES)",
            )
        _finite(self, infinite=("friction",))
        _check(
            isinstance(self.friction, int | float)
            and not isinstance(self.friction, bool)
            and self.friction >= 0.0,
            "friction",
            self.friction,
            ">= 0 (inf, the default: no slip)",
        )
        object.__setattr__(self, "friction", float(self.friction))
        _non_negative(self, "stick_stiffness")
        _check(
            self.stick_stiffness == 0.0 or math.isfinite(self.friction),
            "stick_stiffness",
            self.stick_stiffness,
            "0 unless drive.friction is finite (it is the friction contact's)",
        )
        _check(
            self.controller in ("none", "pi", "pid"),
            "controller",
            self.controller,
            "'none', 'pi' or 'pid'",
        )
        _check(
            self.measure in ("vehicle", "wheel"), "measure", self.measure, "'vehicle' or 'wheel'"
        )
        _non_negative(
            self, "kp", "ki", "kd", "noise", "tracking_time", "sample_period", "torque_limit",
            "torque_rate_limit",
        )  # fmt: skip
        _positive(self, "derivative_filter")
        _check(
            self.anti_windup in ("none", "clamping", "back_calculation"),
            "anti_windup",
            self.anti_windup,
            "'none', 'clamping' or 'back_calculation'",
        )
        _check(self.seed >= 0, "seed", self.seed, ">= 0")
        _check(
            self.shaper in ("none", "zv", "zvd", "ei"),
            "shaper",
            self.shaper,
            "'none', 'zv', 'zvd' or 'ei'",
        )
        _check(
            1 <= self.shaper_modes <= MAX_SHAPER_MODES,
            "shaper_modes",
            self.shaper_modes,
            f"in [1, {MAX_SHAPER_MODES}] (one shaper per mode, convolved; "
            "fem.config.MAX_SHAPER_MODES)",
        )
        f, z = self.shaper_frequency, self.shaper_damping
        num = lambda x: isinstance(x, int | float) and not isinstance(x, bool)  # noqa: E731
        _check(
            all(num(x) and math.isfinite(x) and x > 0.0 for x in f),
            "shaper_frequency",
            f,
            "an array of frequencies > 0 Hz ([] : from the eigen-analysis)",
        )
        _check(
            all(num(x) and math.isfinite(x) and 0.0 <= x < 1.0 for x in z),
            "shaper_damping",
            z,
            _damping_allowed(f),
        )
        object.__setattr__(self, "shaper_frequency", tuple(float(x) for x in f))
        object.__setattr__(self, "shaper_damping", tuple(float(x) for x in z))
        _check(
            math.isfinite(self.shaper_tolerance) and 0.0 < self.shaper_tolerance < 0.5,
            "shaper_tolerance",
            self.shaper_tolerance,
            "in (0, 0.5)",
        )
        m, c = self.feedforward_mass, self.feedforward_drag
        _check(
            m == "vehicle" or m > 0.0,
            "feedforward_mass",
            m,
            '> 0 kg (the vehicle mass the feed-forward assumes), or "vehicle" (its own)',
        )
        _check(
            c == "model" or c >= 0.0,
            "feedforward_drag",
            c,
            '>= 0 N s^2/m^2 (the drag coefficient the feed-forward assumes), or "model"',
        )
        fb = self.feedforward_bearing
        _check(
            fb == "model" or (isinstance(fb, int | float) and math.isfinite(fb) and fb >= 0.0),
            "feedforward_bearing",
            fb,
            ">= 0 N m (the bearing torque at the driven wheel the feed-forward assumes), "
            'or "model"',
        )
        # the rules between these keys (what one key's value makes of another's) are
        # validate()'s (_drive_rules): a derivation is checked once it is whole

    @property
    def limited(self) -> bool:
        """A torque or torque-rate limit."""
        return self.torque_limit > 0.0 or self.torque_rate_limit > 0.0

    @property
    def active(self) -> bool:
        """Anything other than the continuous, unshaped, unlimited feed-forward of [load]."""
        return self.controller != "none" or self.shaper != "none" or self.limited


@dataclass(frozen=True, kw_only=True)
class Solver:
    dt: float = 1.0e-3  # s
    t_end: float = 6.0  # s
    alpha: float = -0.05  # HHT alpha (Hilber's convention), in [-1/3, 0]
    newton_tol: float = 1.0e-8  # relative residual tolerance of the Newton loop
    max_iterations: int = 20
    newton: Literal["full", "modified"] = "modified"  # modified: one factorisation per step
    backend: Literal["compiled", "python"] = "compiled"  # python: the same loop, interpreted
    # the state at t = 0: "static" (the planar cable's equilibrium under pretension,
    # weights and the bodies' forces at t = 0), "unloaded" (straight spans at the uniform
    # pretension, q = 0: the axial models' only start) or "auto" (initial_of below); a
    # str, not a Literal, so that "given" is refused with its own reason (not available yet)
    initial: str = "auto"

    def __post_init__(self) -> None:
        _finite(self)
        _positive(self, "dt", "t_end", "newton_tol")
        if self.initial == "given":  # asked for in issue 22; refused until it exists
            raise ValueError(
                "initial = 'given': a state is given in Python, not in a config file "
                "(studies.simulation.Simulation(cfg, initial=(q, v)), docs/api.md); here use "
                "'static', 'unloaded' or 'auto'"
            )
        _check(
            self.initial in ("auto", "static", "unloaded"),
            "initial",
            self.initial,
            "'auto', 'static' or 'unloaded' (docs/config.md)",
        )
        _check(self.newton in ("full", "modified"), "newton", self.newton, "'full' or 'modified'")
        _check(
            self.backend in ("python", "compiled"),
            "backend",
            self.backend,
            "'python' or 'compiled'",
        )
        _check(
            -1.0 / 3.0 - 1e-12 <= self.alpha <= 0.0,
            "alpha",
            self.alpha,
            "in [-1/3, 0] (HHT, Hilber's convention)",
        )
        _check(self.newton_tol < 1.0, "newton_tol", self.newton_tol, "< 1 (relative to the forces)")
        _check(self.max_iterations >= 1, "max_iterations", self.max_iterations, ">= 1")
        # dt against t_end: validate() (_solver_rules)

    @property
    def steps(self) -> int:
        """Number of time steps, t_end / dt (a whole number by construction)."""
        return round(self.t_end / self.dt)


def _divides(dt: float, t_end: float) -> bool:
    n = t_end / dt
    return abs(n - round(n)) <= STEP_COUNT_RTOL * round(n) and round(n) >= 1


def suggest_dt(dt: float, t_end: float) -> str:
    """What to write instead of a ``dt`` that does not divide ``t_end``: the largest round
    step (1, 2, 2.5, 4 or 5 times a power of ten) at most ``dt`` and above ``dt / 10`` that
    does, else the nearest step that does, printed to 12 digits when those still divide."""
    e = math.floor(math.log10(dt))
    for exponent in range(e, e - 2, -1):
        for m in (5.0, 4.0, 2.5, 2.0, 1.0):
            cand = float(f"{m}e{exponent}")
            if dt / 10.0 < cand <= dt * (1.0 + 1e-12) and _divides(cand, t_end):
                return f"a round dt that does is {cand:g} ({round(t_end / cand)} steps)"
    n = t_end / dt
    lo, hi = max(1, math.floor(n)), math.ceil(n)
    near = min((t_end / lo, t_end / hi), key=lambda d: abs(d - dt))
    short = float(f"{near:.12g}")
    near = short if _divides(short, t_end) else near
    return f"the nearest dt that does is {near!r} ({round(t_end / near)} steps)"


@dataclass(frozen=True, kw_only=True)
class Mesh:
    """Discretisation of the spans (continuum model only)."""

    elements_per_span: int = 16  # elements in every span (used if element_length == 0)
    element_length: float = 0.0  # m, target element length; 0: use elements_per_span
    mass_matrix: Literal["lumped", "consistent", "average", "paper"] = "lumped"
    remesh_band: tuple[float, float] = (0.5, 1.5)  # allowed wheel-element length / h
    # planar cable: interpolation of the transverse field at a remesh ("cubic": 4-point
    # Lagrange in S; "linear": as the axial field). The axial field is always linear.
    transverse_transfer: Literal["cubic", "linear"] = "cubic"
    # planar cable: add a uniform transverse velocity after a remesh so that the span's
    # transverse momentum is exact (off: the cubic transfer keeps it to O(h^4) and the
    # uniform correction adds a damping error that does not converge, docs/verification.md)
    transverse_momentum: bool = False
    # elements on the drive wheel's wrap arc with drive.friction (issue 25); 1: the lumped
    # capstan element, more: the distributed arc (docs/theory.md 3.9)
    elements_on_wheel: int = 1
    # a drum's span (issue 26, docs/theory.md 3.7): "vary", it gains or loses elements as
    # it is paid out or hauled in, about its initial element length; "fixed", it keeps its
    # count and its elements grow and shrink with it
    drum_elements: Literal["vary", "fixed"] = "vary"

    def __post_init__(self) -> None:
        _finite(self)
        _check(
            isinstance(self.elements_on_wheel, int) and self.elements_on_wheel >= 1,
            "elements_on_wheel",
            self.elements_on_wheel,
            ">= 1",
        )
        _check(
            self.transverse_transfer in ("cubic", "linear"),
            "transverse_transfer",
            self.transverse_transfer,
            "'cubic' or 'linear'",
        )
        _check(self.elements_per_span >= 2, "elements_per_span", self.elements_per_span, ">= 2")
        _non_negative(self, "element_length")
        _check(
            self.mass_matrix in ("lumped", "consistent", "average", "paper"),
            "mass_matrix",
            self.mass_matrix,
            "'lumped', 'consistent', 'average' or 'paper'",
        )
        lo, hi = self.remesh_band
        # a wider band lets the wheel element shrink towards zero length (or grow to many
        # elements) before a remesh: at [1e-6, 1e6] Newton failed on a two-pulley loop,
        # with a message about dt; [0.01, 100] runs and closes its audit
        _check(
            0.01 <= lo < 1.0 < hi <= 100.0,
            "remesh_band",
            self.remesh_band,
            "(lo, hi) with 0.01 <= lo < 1 < hi <= 100",
        )


@dataclass(frozen=True, kw_only=True)
class Output:
    every: int = 10  # write every n-th step
    energy_audit: bool = True  # integrate the work of every force each step
    fields: Literal["full", "spans"] = "full"  # per-element arrays, or span extrema only
    # largest |audit residual| accepted, relative to the energy scale of the run (the
    # larger of the input work and the peak kinetic energy); above it the run is marked
    # "complete, audit failed" (docs/reliability.md)
    audit_tolerance: float = 1.0e-3

    def __post_init__(self) -> None:
        _finite(self)
        _check(self.every >= 1, "every", self.every, ">= 1")
        _check(self.fields in ("full", "spans"), "fields", self.fields, "'full' or 'spans'")
        _check(
            math.isfinite(self.audit_tolerance) and 0.0 < self.audit_tolerance < 1.0,
            "audit_tolerance",
            self.audit_tolerance,
            "in (0, 1): a fraction of the run's energy scale",
        )


@dataclass(frozen=True, kw_only=True)
class Body:
    """A body of a custom topology.

    ``kind``: ``anchor`` (fixed point), ``mass`` (point mass moving along one axis,
    optional quadratic drag and constant force) or ``pulley`` (rotation with radius and
    inertia; on a carriage if ``mass > 0``, else on a fixed axle).
    """

    name: str
    kind: Literal["anchor", "mass", "pulley"]
    mass: float = 0.0  # kg, point mass or carriage mass
    drag_coefficient: float = 0.0  # N s^2/m^2
    force: float = 0.0  # N, constant force along the body's axis (carriage: outward)
    # planar cable: a harmonic part of that force, force_amplitude cos(2 pi force_frequency t)
    # (a tensioner or anchor force that varies in time: parametric excitation)
    force_amplitude: float = 0.0  # N
    force_frequency: float = 0.0  # Hz
    stiffness: float = 0.0  # N/m, spring to ground about the start position
    damping: float = 0.0  # N s/m, damper to ground
    radius: float = 0.0  # m, pulley only
    inertia: float = 0.0  # kg m^2, pulley only
    torque: Literal["none", "feedforward"] = "none"  # pulley only
    initial_velocity: float = 0.0  # m/s (mass) or rad/s (pulley) at t = 0
    transverse: Literal["guided", "free"] = "guided"  # mass, planar cable only
    volume: float = 0.0  # m^3, displaced volume of a free mass (buoyancy)
    # a drum (issue 26): a pulley on one span with rope wound on it; 0: an ordinary pulley
    stored_length: float = 0.0  # m, rope on the drum at t = 0
    min_length: float = 0.0  # m, drum: shortest free span (0: two elements of its mesh)
    # rad, pulley only: the arc the cable wraps, for the friction of drive.friction
    wrap_angle: float = 0.0
    # N m, pulley only: the bearing's Coulomb torque on its rotation (issue 25); 0: none
    bearing_friction: float = 0.0

    def __post_init__(self) -> None:
        _finite(self)
        _non_negative(self, "stored_length", "min_length")
        _check(
            self.stored_length == 0.0 or self.kind == "pulley",
            "stored_length",
            self.stored_length,
            f"0 for a {self.kind}: only a pulley is a drum",
        )
        _check(
            self.min_length == 0.0 or self.stored_length > 0.0,
            "min_length",
            self.min_length,
            "0 unless stored_length > 0 (the minimum free length is a drum's)",
        )
        _check(
            self.transverse in ("guided", "free"),
            "transverse",
            self.transverse,
            "'guided' or 'free'",
        )
        _non_negative(self, "volume")
        _check(
            self.transverse == "guided" or self.kind == "mass",
            "transverse",
            self.transverse,
            "'guided' unless kind = 'mass'",
        )
        _check(
            self.volume == 0.0 or self.transverse == "free",
            "volume",
            self.volume,
            "0 unless transverse = 'free' (a guided mass is held on its line, its weight "
            "and buoyancy carried by its guides: the volume is a free mass's)",
        )
        _check(
            self.kind in ("anchor", "mass", "pulley"),
            "kind",
            self.kind,
            "'anchor', 'mass' or 'pulley'",
        )
        _non_negative(
            self,
            "mass",
            "drag_coefficient",
            "stiffness",
            "damping",
            "force_frequency",
            "wrap_angle",
            "bearing_friction",
        )
        _check(
            self.force_frequency == 0.0 or self.force_amplitude != 0.0,
            "force_frequency",
            self.force_frequency,
            "0 unless force_amplitude != 0 (a frequency without an amplitude does nothing)",
        )
        if self.kind == "mass":
            _positive(self, "mass")
        if self.kind == "pulley":
            _positive(self, "radius", "inertia")
        _check(
            self.torque in ("none", "feedforward"), "torque", self.torque, "'none' or 'feedforward'"
        )
        _check(
            math.isfinite(self.initial_velocity)
            and (self.kind != "anchor" or self.initial_velocity == 0.0),
            "initial_velocity",
            self.initial_velocity,
            "finite, and 0 for an anchor",
        )
        _check_name(self)
        # a value the model would silently ignore is an error: it was meant to do something
        ignored = {
            "anchor": (
                (
                    "mass",
                    "drag_coefficient",
                    "force",
                    "force_amplitude",
                    "stiffness",
                    "damping",
                    "radius",
                    "inertia",
                    "wrap_angle",
                    "bearing_friction",
                ),
                "an anchor does not move",
            ),
            "mass": (
                ("radius", "inertia", "wrap_angle", "bearing_friction"),
                "a point mass does not rotate",
            ),
            "pulley": (
                ("drag_coefficient", "force", "force_amplitude", "stiffness", "damping")
                if self.mass == 0.0
                else (),
                "a pulley with mass = 0 sits on a fixed axle (give mass > 0 for a carriage)",
            ),
        }[self.kind]
        for n in ignored[0]:
            _check(getattr(self, n) == 0.0, n, getattr(self, n), f"0: {ignored[1]}")
        _check(
            self.kind == "pulley" or self.torque == "none",
            "torque",
            self.torque,
            f"'none' for a {self.kind}: only a pulley is driven by a torque",
        )
        _check(
            self.name not in _RESERVED_BODY_NAMES,
            "name",
            self.name,
            f"not one of {list(_RESERVED_BODY_NAMES)} (group names of the results file)",
        )


@dataclass(frozen=True, kw_only=True)
class Span:
    """A free span of cable from body ``start`` to body ``end`` along its own axis.

    ``start_sign``/``end_sign``: +1 if the body's positive displacement (a mass's
    coordinate, a carriage's outward motion) points along the span axis (start -> end),
    -1 if against it; on the axial cable any number in [-1, 1], the cosine of the angle
    between the body's direction of motion and the span axis (a carriage that moves at an
    angle to the span changes its length by that fraction of its travel, to first order:
    docs/theory.md 3.7). ``start_wrap``/``end_wrap`` (pulleys): +1 if a positive wheel
    rotation moves the cable at that end along the span axis, -1 if against.
    """

    name: str
    start: str
    end: str
    length: float  # m, length under pretension
    elements: int = 0  # 0: from the mesh section
    # the cosine of the angle between the body's positive motion and the span axis, in
    # [-1, 1] (+-1: along the axis; the planar cable takes +-1 only)
    start_sign: float = 1.0
    end_sign: float = 1.0
    start_wrap: int = 1
    end_wrap: int = 1
    angle: float = 0.0  # rad, planar cable: direction start -> end, counterclockwise from +x
    submerged: float = 0.0  # planar cable: fraction of the span under water

    def __post_init__(self) -> None:
        _finite(self)
        _positive(self, "length")
        _check(math.isfinite(self.angle), "angle", self.angle, "finite")
        _check(
            math.isfinite(self.submerged) and 0.0 <= self.submerged <= 1.0,
            "submerged",
            self.submerged,
            "a fraction in [0, 1]",
        )
        _check(
            self.elements == 0 or self.elements >= 2,
            "elements",
            self.elements,
            "0 (use mesh settings) or >= 2",
        )
        for n in ("start_sign", "end_sign"):
            _check(
                -1.0 <= getattr(self, n) <= 1.0,
                n,
                getattr(self, n),
                "in [-1, 1]: the cosine of the angle between the body's positive motion and "
                "the span axis (+1 along it, -1 against it)",
            )
        for n in ("start_wrap", "end_wrap"):
            _check(getattr(self, n) in (-1, 1), n, getattr(self, n), "+1 or -1")
        _check_name(self)
        _check(
            self.start != self.end,
            "end",
            self.end,
            f"a body other than start = {quoted(self.start)}: a span joins two bodies",
        )


@dataclass(frozen=True, kw_only=True)
class System:
    kind: Literal["towing_loop", "custom"] = "towing_loop"
    model: Literal["paper", "fe"] = "fe"

    def __post_init__(self) -> None:
        _finite(self)
        _check(
            self.kind in ("towing_loop", "custom"), "kind", self.kind, "'towing_loop' or 'custom'"
        )
        _check(self.model in ("paper", "fe"), "model", self.model, "'paper' or 'fe'")


@dataclass(frozen=True, kw_only=True)
class Config:
    """A whole run. ``data/paper.toml`` gives the paper's values."""

    system: System = field(default_factory=System)
    tank: Tank = field(default_factory=Tank)
    towing_wheel: Pulley = field(
        default_factory=lambda: Pulley(radius=0.4, inertia=39.2, carriage_mass=590.0)
    )
    guide_wheel: Pulley = field(
        default_factory=lambda: Pulley(radius=0.35, inertia=17.368, carriage_mass=383.0)
    )
    vehicle: Vehicle = field(default_factory=Vehicle)
    cable: Cable = field(default_factory=Cable)
    environment: Environment = field(default_factory=Environment)
    load: Load = field(default_factory=Load)
    drive: Drive = field(default_factory=Drive)
    solver: Solver = field(default_factory=Solver)
    mesh: Mesh = field(default_factory=Mesh)
    output: Output = field(default_factory=Output)
    bodies: tuple[Body, ...] = ()
    spans: tuple[Span, ...] = ()

    def __post_init__(self) -> None:
        validate(self)

    def with_(self, changes: typing.Mapping[str, Any]) -> Config:
        """A copy of this config with ``changes`` applied, validated as a whole.

        Parameters
        ----------
        changes : mapping
            Dotted keys, as ``--set`` spells them (``"drive.shaper"``,
            ``"tank.vehicle_start"``), to their new values; a section's name (``"drive"``)
            to a dict of its keys, or to a section object.

        Returns
        -------
        Config
            The new config, built by :func:`from_dict` from this one's keys with the
            changes: every rule between keys is checked once, on the result
            (:func:`validate`), so a change that is valid with the others given together
            is never refused half-way. ``dataclasses.replace`` of a section, then of the
            config, is checked the same way. A bad key or value raises ``ValueError``
            naming it.

        Examples
        --------
        >>> cfg = Config().with_({"load.speed": 3.0, "solver.t_end": 7.0})
        >>> cfg.load.speed, cfg.solver.steps
        (3.0, 7000)
        """
        data = to_dict(self)
        for key, value in changes.items():
            if dataclasses.is_dataclass(value) or isinstance(value, tuple):
                value = to_dict(value)  # as the loader reads it: tables and arrays
            parts = str(key).split(".")
            if any(not p for p in parts):
                raise ValueError(f"{key!r}: a key has no empty part (SECTION.KEY, e.g. load.speed)")
            node = data
            for p in parts[:-1]:
                node = node.setdefault(p, {})
                if not isinstance(node, dict):
                    raise ValueError(f"{key!r}: {p} is not a section")
            if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
                node[parts[-1]] = {**node[parts[-1]], **value}
            else:
                node[parts[-1]] = value
        return from_dict(data)


# --------------------------------------------------------------------------- validation
#
# A section checks its own fields one by one (type, range) when it is built.  The rules
# between fields, within a section or across sections, are checked here, in one pass over
# the whole config, which Config.__post_init__ runs: every way of making a Config (the
# loader, Config.with_, dataclasses.replace of the config) passes through it once the
# config is whole, so that a derivation made in steps (a section replaced key by key) is
# judged on its result, never on a half-made section.  The bodies and spans are records
# built whole (a body's kind decides which of its keys mean anything): their rules stay in
# their own __post_init__.


def _damping_allowed(f: tuple) -> str:
    return f"an array of {len(f)} damping ratios in [0, 1), one per shaper_frequency" + (
        "" if f else " ([] with shaper_frequency = []: both from the eigen-analysis)"
    )


def _cable_rules(c: Cable) -> None:
    # a pretension already beyond the limit cannot give a trusted answer: refused
    # here rather than run and marked
    limit = c.max_strain * c.EA
    _check(
        c.pretension <= limit,
        "pretension",
        c.pretension,
        f"at most cable.max_strain x EA = {c.max_strain:g} x {c.EA:.4g} N = "
        f"{limit:.4g} N: the cable would start at the strain T0 / EA = "
        f"{c.pretension / c.EA:.3g}, beyond its linear-elastic range (lower the "
        "pretension, or raise cable.max_strain if the rope is rated for it)",
    )


def _tank_rules(t: Tank) -> None:
    _check(
        math.isfinite(t.vehicle_start) and 0.0 < t.vehicle_start < t.length,
        "vehicle_start",
        t.vehicle_start,
        f"inside the tank, 0 < vehicle_start < length = {t.length}",
    )


def _solver_rules(s: Solver) -> None:
    _check(s.dt <= s.t_end, "dt", s.dt, f"<= t_end = {s.t_end}")
    n = s.t_end / s.dt
    _check(
        n <= MAX_STEPS,
        "dt",
        s.dt,
        f"at least t_end / {MAX_STEPS:.0e} = {s.t_end / MAX_STEPS:.3g} s (t_end / dt = "
        f"{n:.3g} steps; at most {MAX_STEPS:.0e})",
    )
    k = round(n)
    if abs(n - k) > STEP_COUNT_RTOL * k:
        raise ValueError(
            f"dt = {s.dt!r}: must divide t_end = {s.t_end!r} into a whole number of "
            f"steps (it gives {n:.6g}); {suggest_dt(s.dt, s.t_end)}"
        )


def _drive_rules(d: Drive) -> None:
    f, z = d.shaper_frequency, d.shaper_damping
    _check(len(z) == len(f), "shaper_damping", z, _damping_allowed(f))
    if d.controller == "none":
        _check(
            not d.schedule.active,
            "schedule.position",
            list(d.schedule.position),
            "[] unless drive.controller is 'pi' or 'pid' (a schedule holds a controller's gains)",
        )
        # the gains, sampling and sensor belong to a controller: refuse what would be
        # ignored (measure, feedforward, anti_windup, ... ran without a word); the
        # torque and rate limits apply to the feed-forward too (issue 24)
        for n, default in (
            ("kp", 0.0),
            ("ki", 0.0),
            ("kd", 0.0),
            ("noise", 0.0),
            ("seed", 0),
            ("sample_period", 0.0),
            ("measure", "vehicle"),
            ("feedforward", True),
            ("derivative_filter", 0.01),
            ("anti_windup", "clamping"),
            ("tracking_time", 0.0),
        ):
            shown = _toml_value(default) if isinstance(default, bool | str) else default
            _check(
                getattr(d, n) == default,
                n,
                getattr(d, n),
                f"{shown} unless drive.controller is 'pi' or 'pid'",
            )
    if d.schedule.active:
        for n in ("kp", "ki", "kd"):
            _check(
                getattr(d, n) == 0.0,
                n,
                getattr(d, n),
                "0 with a drive.schedule (the schedule gives the gains)",
            )
        if d.controller == "pi":
            _check(
                not any(d.schedule.kd),
                "schedule.kd",
                list(d.schedule.kd),
                "[] or zeros for controller 'pi' (use 'pid')",
            )
        if d.anti_windup == "back_calculation":
            _check(
                d.tracking_time > 0.0,
                "tracking_time",
                d.tracking_time,
                "> 0 with a drive.schedule and anti_windup = 'back_calculation' (the "
                "default kp / ki is a fixed design's)",
            )
    if d.controller == "pi":
        _check(d.kd == 0.0, "kd", d.kd, "0 for controller 'pi' (use 'pid')")
        _check(
            d.derivative_filter == 0.01,
            "derivative_filter",
            d.derivative_filter,
            "0.01 for controller 'pi' (it filters the 'pid' derivative)",
        )
    if d.anti_windup != "back_calculation":
        _check(
            d.tracking_time == 0.0,
            "tracking_time",
            d.tracking_time,
            "0 unless drive.anti_windup = 'back_calculation'",
        )
    # the shaper's keys, where they would be ignored
    if d.shaper == "none":
        for n, default in (
            ("shaper_frequency", ()),
            ("shaper_damping", ()),
            ("shaper_modes", 1),
            ("shaper_tolerance", 0.05),
        ):
            _check(
                getattr(d, n) == default,
                n,
                list(getattr(d, n)) if isinstance(default, tuple) else getattr(d, n),
                f"{list(default) if isinstance(default, tuple) else default} unless "
                "drive.shaper is 'zv', 'zvd' or 'ei'",
            )
    elif d.shaper != "ei":
        _check(
            d.shaper_tolerance == 0.05,
            "shaper_tolerance",
            d.shaper_tolerance,
            "0.05 unless drive.shaper = 'ei' (ZV and ZVD have no tolerance)",
        )
    if d.shaper_frequency:
        _check(
            d.shaper_modes == 1,
            "shaper_modes",
            d.shaper_modes,
            "1 with drive.shaper_frequency given (one shaper per frequency listed)",
        )
    if d.anti_windup == "back_calculation" and d.tracking_time == 0.0 and not d.schedule.active:
        _check(
            d.ki > 0.0,
            "tracking_time",
            d.tracking_time,
            "> 0 when ki = 0 (its default is kp / ki)",
        )


# The rules of one section, by section, in the order of Config's fields: their messages
# name the key within the section and get the section's name in front, as a section's own
# checks do when the loader builds it.
_SECTION_RULES = (
    ("tank", _tank_rules),
    ("cable", _cable_rules),
    ("drive", _drive_rules),
    ("solver", _solver_rules),
)


def _across_rules(cfg: Config) -> None:
    """The rules across sections."""
    if cfg.cable.kinematics == "planar":
        _check(
            cfg.system.model == "fe",
            "cable.kinematics",
            "planar",
            "used with system.model = 'fe' (the 8-DOF model is axial)",
        )
        _check(
            cfg.mesh.mass_matrix != "paper",
            "mesh.mass_matrix",
            "paper",
            "'lumped', 'consistent' or 'average' with cable.kinematics = 'planar'",
        )
    _check_drive(cfg)
    _check_traction(cfg)
    _check_bearings(cfg)
    if cfg.system.kind == "custom":
        _check(
            len(cfg.bodies) >= 1 and len(cfg.spans) >= 1,
            "system.kind",
            "custom",
            "given with at least one [[bodies]] and one [[spans]] table",
        )
        _check(
            cfg.system.model == "fe",
            "system.model",
            cfg.system.model,
            "'fe' for a custom topology (the 8-DOF model is the towing loop only)",
        )
        names = [b.name for b in cfg.bodies]
        for i, n in enumerate(names):
            _check(n not in names[:i], f"bodies[{i}].name", n, "unique (given twice)")
        span_names = [s.name for s in cfg.spans]
        for i, n in enumerate(span_names):
            _check(n not in span_names[:i], f"spans[{i}].name", n, "unique (given twice)")
        for i, s in enumerate(cfg.spans):
            for end in ("start", "end"):
                _check(
                    getattr(s, end) in names,
                    f"spans[{i}].{end}",
                    getattr(s, end),
                    f"one of the body names {quoted(names)}",
                )
        if cfg.cable.kinematics == "planar":
            for i, s in enumerate(cfg.spans):
                for n in ("start_sign", "end_sign"):
                    _check(
                        getattr(s, n) in (-1.0, 1.0),
                        f"spans[{i}].{n}",
                        getattr(s, n),
                        "+1 or -1 with cable.kinematics = 'planar' (its bodies move along "
                        "their spans; a coefficient between is the axial cable's: the planar "
                        "span end would also move across the span)",
                    )
        for i, b in enumerate(cfg.bodies):
            _check(
                b.force_amplitude == 0.0 or cfg.cable.kinematics == "planar",
                f"bodies[{i}].force_amplitude",
                b.force_amplitude,
                "0 with cable.kinematics = 'axial' (a time-varying body force is a "
                "planar-cable option)",
            )
        # the spans' angles place the bodies; an axial system whose spans are all at
        # angle 0 is not placed (its loops were given before spans had an inclination)
        if cfg.cable.kinematics == "planar" or any(s.angle != 0.0 for s in cfg.spans):
            from fem.placement import check_closure

            check_closure(cfg.spans)
        _check_drums(cfg)
        used = {s.start for s in cfg.spans} | {s.end for s in cfg.spans}
        for i, b in enumerate(cfg.bodies):
            _check(
                b.name in used,
                f"bodies[{i}].name",
                b.name,
                "the start or end of a span (this body is on no span: connect it or remove it)",
            )
    else:
        _check(
            not cfg.bodies and not cfg.spans,
            "bodies/spans",
            "given",
            "absent unless system.kind = 'custom'",
        )
    driven = (
        any(b.torque == "feedforward" for b in cfg.bodies)
        if cfg.system.kind == "custom"
        else cfg.load.torque == "feedforward"
    )
    if driven and cfg.load.speed > 0.0:
        _check(
            cfg.load.ramp_time >= MIN_RAMP_STEPS * cfg.solver.dt * (1.0 - 1e-9),
            "load.ramp_time",
            cfg.load.ramp_time,
            f">= {MIN_RAMP_STEPS} time steps = {MIN_RAMP_STEPS * cfg.solver.dt:g} s "
            f"(solver.dt = {cfg.solver.dt:g} s): the feed-forward torque follows the "
            "ramp, and a ramp of fewer steps is not resolved (raise ramp_time or lower "
            "solver.dt)",
        )
    _check(
        cfg.solver.initial != "static"
        or cfg.cable.kinematics == "planar"
        or (cfg.system.kind == "custom" and cfg.system.model == "fe"),
        "solver.initial",
        "static",
        "'unloaded' or 'auto' unless cable.kinematics = 'planar' or system.kind = "
        "'custom' (the axial towing loop and the 8-DOF model have no static solve: they "
        "start straight at the pretension)",
    )
    _check_used(cfg)
    _check_travel(cfg)
    if cfg.load.history:
        _check(
            cfg.system.model == "fe",
            "load.history",
            cfg.load.history,
            "'' with system.model = 'paper' (tabulated inputs need the continuum model)",
        )
        from fem.inputs import check_config

        check_config(cfg, input_bodies(cfg))


def validate(cfg: Config) -> None:
    """Check the rules between a config's fields, within a section and across sections.

    Run by ``Config.__post_init__``, so by :func:`from_dict`, :func:`load`,
    :meth:`Config.with_` and ``dataclasses.replace(cfg, ...)``: a section is built
    checking its own fields only (types, ranges), and what one key's value makes of
    another's is judged here, on the whole config.  A section may therefore be derived in
    steps (``replace(cfg.drive, controller="none")``, then its gains set to 0) and is
    judged once it is placed in a config.

    Parameters
    ----------
    cfg : Config
        The config to check (already built: its sections checked their own fields).

    Raises
    ------
    ValueError
        Naming the first key that breaks a rule (``section.key = value: must be ...``),
        its value and what is allowed.
    """
    for n, most in (("bodies", MAX_BODIES), ("spans", MAX_SPANS)):
        _check_count(n, len(getattr(cfg, n)), most)
    _finite(cfg)
    for name, rules in _SECTION_RULES:
        try:
            rules(getattr(cfg, name))
        except ValueError as exc:
            raise ValueError(f"{name}.{exc}") from None
    _across_rules(cfg)


def input_bodies(cfg: Config) -> tuple[Body, ...]:
    """The bodies that tabulated inputs may name, with the fields :mod:`fem.inputs` reads
    (name, kind, mass, force_amplitude): a custom system's own; the towing loop's as
    :func:`fem.topology.towing_loop` builds them (which imports this module, so it cannot
    be called here)."""
    if cfg.system.kind == "custom":
        return cfg.bodies
    return tuple(
        Body(name=n, kind="pulley", radius=w.radius, inertia=w.inertia, mass=w.carriage_mass)
        for n, w in (("W1", cfg.towing_wheel), ("W2", cfg.guide_wheel))
    ) + (Body(name="vehicle", kind="mass", mass=cfg.vehicle.mass + cfg.vehicle.added_mass),)


def initial_of(cfg: Config) -> str:
    """The initial state a run of ``cfg`` starts from, "static" or "unloaded":
    ``solver.initial`` unless it is "auto", which is

    * "unloaded" for the 8-DOF model and the axial towing loop (their only start), and
      for an axial custom system without weight along its spans; "static" for one with
      (an inclined span and gravity: :func:`axial_weight`);
    * "static" for the planar towing loop (its spans hang at rest, as the validation case
      starts);
    * for a planar custom system, "static" with gravity (the spans' weight is carried at
      rest) and "unloaded" without: the static state then differs from the unloaded one
      only by loads out of balance at t = 0, which act suddenly, as in the axial model
      (with gravity and the rope's drag off the two models give the same histories).
    """
    if cfg.solver.initial != "auto":
        return cfg.solver.initial
    if cfg.system.model != "fe":
        return "unloaded"
    if cfg.cable.kinematics != "planar":
        # an axial custom system with weight along a span starts where it hangs at rest
        # (issue 26): unloaded, its weight would act suddenly at t = 0
        return "static" if axial_weight(cfg) else "unloaded"
    if cfg.system.kind == "towing_loop" or cfg.environment.gravity != 0.0:
        return "static"
    return "unloaded"


def axial_weight(cfg: Config) -> bool:
    """Whether an axial custom system carries weight along a span: gravity on and a span
    inclined (``angle`` not a multiple of pi), the issue-26 road."""
    if cfg.system.kind != "custom" or cfg.environment.gravity == 0.0:
        return False
    return any(abs(math.sin(s.angle)) > 1e-12 for s in cfg.spans)


def _check_drums(cfg: Config) -> None:
    """A drum (a pulley with ``stored_length``) is on one span, its minimum free length is at
    least two of the span's initial elements and below the span's length, and a drum
    driven along [load]'s profile neither winds the span below that minimum nor pays out
    more than it stores within the run: refused with the time it would happen, found as
    :func:`_check_travel` finds it (the profile's travel grows with t: bisection)."""
    for i, b in enumerate(cfg.bodies):
        if b.stored_length == 0.0:
            continue
        _check(
            cfg.cable.kinematics == "axial",
            f"bodies[{i}].stored_length",
            b.stored_length,
            "0 with cable.kinematics = 'planar' (drums are the axial cable's: the planar "
            "cable's spans of varying length are not done yet)",
        )
        spans = [s for s in cfg.spans if b.name in (s.start, s.end)]
        _check(
            len(spans) == 1,
            f"bodies[{i}].stored_length",
            b.stored_length,
            f"0 unless the pulley is on exactly one span (a drum): {b.name!r} is on {len(spans)}",
        )
        sp = spans[0]
        n = span_elements(cfg, sp)
        two = 2.0 * sp.length / n
        lmin = min_length(cfg, sp, b)
        _check(
            b.min_length == 0.0 or two * (1.0 - 1e-9) <= b.min_length < sp.length,
            f"bodies[{i}].min_length",
            b.min_length,
            f"0 or in [{two:.6g}, {sp.length:.6g}) m: at least two elements of span "
            f"{sp.name!r} ({n} elements of {sp.length / n:.6g} m at t = 0) and below its "
            "length",
        )
        _check(
            cfg.mesh.drum_elements == "fixed" or math.isinf(cfg.drive.friction),
            "drive.friction",
            cfg.drive.friction,
            "inf (no slip) with a drum whose span gains or loses elements "
            "(mesh.drum_elements = 'vary'), or set mesh.drum_elements = 'fixed'",
        )
        ld = cfg.load
        if b.torque != "feedforward" or ld.speed <= 0.0:
            continue
        haul = drum_hauls_in(sp, b.name)
        room = sp.length - lmin if haul else b.stored_length
        t_end = cfg.solver.t_end
        travel = reference_travel(t_end, ld.speed, ld.ramp_time, ld.hold_time)
        if travel <= room * (1.0 + 1e-9):
            continue
        lo, hi = 0.0, t_end
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if reference_travel(mid, ld.speed, ld.ramp_time, ld.hold_time) < room:
                lo = mid
            else:
                hi = mid
        what = (
            f"winds span {sp.name!r} in to its minimum length {lmin:.6g} m"
            if haul
            else f"pays out all of its stored {b.stored_length:.6g} m"
        )
        key = f"bodies[{i}].min_length" if haul else f"bodies[{i}].stored_length"
        value = b.min_length if haul else b.stored_length
        raise ValueError(
            f"{key} = {value!r}: drum {b.name!r} {what} at t = {hi:.6g} s, before "
            f"solver.t_end = {t_end:g} s ([load]'s speed profile moves {travel:.6g} m of rope "
            f"by t_end, {room:.6g} m is available): shorten load.hold_time, load.speed or "
            "solver.t_end" + ("" if haul else ", or store more rope")
        )


def _check_count(key: str, n: int, most: int) -> None:
    if n > most:
        raise ValueError(
            f"{key}: {n} [[{key}]] tables; at most {most} (fem.config.MAX_{key.upper()}: "
            "every one writes datasets to the results file, which HDF5 holds to about 4000)"
        )


def reference_travel(t: float, speed: float, ramp_time: float, hold_time: float) -> float:
    """Distance (m) the speed profile of ``[load]`` has covered at time t (s): a cosine ramp
    to ``speed``, the hold, the ramp down (the displacement of fem.drive.speed_profile)."""
    V, tr, th = speed, ramp_time, hold_time
    w = math.pi / tr
    if t <= 0.0:
        return 0.0
    if t <= tr:
        return 0.5 * V * (t - math.sin(w * t) / w)
    if t <= tr + th:
        return 0.5 * V * tr + V * (t - tr)
    if t <= 2.0 * tr + th:
        u = t - tr - th
        return 0.5 * V * tr + V * th + 0.5 * V * (u + math.sin(w * u) / w)
    return V * (tr + th)


def _check_travel(cfg: Config) -> None:
    """The towing loop's vehicle must not reach W1 within the run.

    The vehicle travels toward W1 by the reference profile of ``[load]`` (the feed-forward
    drives it there; a controller tracks it; a shaper delays it but ends at the same
    place). Its clamp must stay a wheel radius short of W1's tangent point: W1's centre is
    a radius above that point, so its rim reaches down to the cable's line within a radius
    of it, and a vehicle there runs into the wheel. Past it the run failed with "Newton did
    not converge ... reduce solver.dt" (the axial model at t_end = 60, hold_time = 56; the
    planar one from vehicle_start = 39.99): the wrong advice.
    """
    ld, tk = cfg.load, cfg.tank
    if cfg.system.kind != "towing_loop" or ld.torque == "none" or ld.speed <= 0.0:
        return
    r1 = cfg.towing_wheel.radius
    limit = tk.length - r1  # m, the farthest the vehicle may go
    room = limit - tk.vehicle_start
    where = (
        f"towing_wheel.radius = {r1:g} m short of W1's tangent point at tank.length = "
        f"{tk.length:g} m (W1's rim is there)"
    )
    _check(
        room > 0.0,
        "tank.vehicle_start",
        tk.vehicle_start,
        f"at most {limit:g} m when [load] drives the vehicle toward W1: {where}",
    )
    t_end = cfg.solver.t_end
    travel = reference_travel(t_end, ld.speed, ld.ramp_time, ld.hold_time)
    if travel <= room + 1e-9 * tk.length:  # round-off of the lengths only
        return
    lo, hi = 0.0, t_end  # the profile's travel grows with t: bisect for when it is `room`
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if reference_travel(mid, ld.speed, ld.ramp_time, ld.hold_time) < room:
            lo = mid
        else:
            hi = mid
    start = limit - travel
    fix = f"start it at most {start:.4g} m, or " if start > 0.0 else ""
    raise ValueError(
        f"tank.vehicle_start = {tk.vehicle_start!r}: the vehicle reaches the towing wheel W1 "
        f"at t = {hi:.4g} s, before solver.t_end = {t_end:g} s ([load]'s speed profile carries "
        f"it {travel:.4g} m by t_end, and {room:.4g} m takes it there); it must stay {where}: "
        f"{fix}shorten load.hold_time, load.speed or solver.t_end"
    )


# Keys only the planar cable reads (cable.kinematics = "planar"), by section; custom
# systems: the spans' angle and submerged fraction, the mass bodies' transverse and volume.
PLANAR_KEYS: dict[str, tuple[str, ...]] = {
    "environment": ("gravity", "water_density"),
    "cable": (
        "diameter",
        "drag_normal",
        "drag_tangential",
        "added_mass_normal",
        "added_mass_tangential",
    ),
    "tank": ("lower_submerged", "upper_submerged"),
    "vehicle": ("transverse", "volume"),
    "mesh": ("transverse_transfer", "transverse_momentum"),
}
PLANAR_SPAN_KEYS = ("angle", "submerged")
PLANAR_BODY_KEYS = ("transverse", "volume")
# the sections a custom system does not read: the towing loop's (its bodies and spans are
# given instead)
TOWING_LOOP_SECTIONS = ("tank", "towing_wheel", "guide_wheel", "vehicle")


def _check_used(cfg: Config) -> None:
    """A key its model ignores is an error, naming the key and the model that reads it.

    As for the drive's keys, "set" means "not at its default": a file that spells out
    every default (data/paper.toml) runs on every model, a changed value only on a model
    that reads it (``environment.gravity``, ``cable.drag_normal``,
    ``tank.lower_submerged``, ``vehicle.transverse`` and ``mesh.transverse_transfer``
    changed nothing on the axial model).
    """
    base = types.SimpleNamespace(
        **{
            f.name: f.default_factory()
            for f in dataclasses.fields(Config)
            if f.default_factory is not dataclasses.MISSING
        }
    )  # the default sections (not a Config: that would check itself)

    def refuse(obj: Any, ref: Any, where: str, keys: typing.Iterable[str], why: str) -> None:
        """``ref``: the default section, or None for a body's or span's field defaults."""
        fields = {f.name: f for f in dataclasses.fields(obj)}
        for k in keys:
            v = getattr(obj, k)
            d = getattr(ref, k) if ref is not None else fields[k].default
            if v != d:
                shown = _toml_value(list(d) if isinstance(d, tuple) else d)
                value = list(v) if isinstance(v, tuple) else v
                raise ValueError(f"{where}{k} = {value!r}: must be {shown} (its default): {why}")

    paper = cfg.system.model == "paper"
    if paper:
        model = "the 8-DOF model (system.model = 'paper')"
    else:
        model = "the axial cable (cable.kinematics = 'axial')"
    if paper or cfg.cable.kinematics == "axial":
        why = f"{model} ignores it; the planar cable reads it (cable.kinematics = 'planar')"
        # an axial custom system reads gravity along its spans, inclined by their angle
        # (issue 26); the towing loop's runs are horizontal, so gravity does nothing there
        axial_custom = not paper and cfg.system.kind == "custom"
        for sec, keys in PLANAR_KEYS.items():
            if axial_custom and sec == "environment":
                continue
            refuse(getattr(cfg, sec), getattr(base, sec), f"{sec}.", keys, why)
        for i, sp in enumerate(cfg.spans):
            keys = () if axial_custom else PLANAR_SPAN_KEYS
            refuse(sp, None, f"spans[{i}].", keys, why)
        for i, b in enumerate(cfg.bodies):
            refuse(b, None, f"bodies[{i}].", PLANAR_BODY_KEYS, why)
    elif cfg.system.kind == "towing_loop" and cfg.vehicle.transverse == "guided":
        why = (
            "a guided vehicle (vehicle.transverse = 'guided') is held on its line by its "
            "guide ropes, which carry its weight and buoyancy: the volume is a free one's"
        )
        refuse(cfg.vehicle, base.vehicle, "vehicle.", ("volume",), why)
    if paper:
        why = "the 8-DOF model has no mesh; the continuum model reads it (system.model = 'fe')"
        keys = [f.name for f in dataclasses.fields(Mesh)]
        refuse(cfg.mesh, base.mesh, "mesh.", keys, why)
    if cfg.system.kind == "custom":
        why = (
            "a custom system ignores the towing loop's sections (its [[bodies]] and "
            "[[spans]] describe it)"
        )
        for sec in TOWING_LOOP_SECTIONS:
            keys = [f.name for f in dataclasses.fields(getattr(cfg, sec))]
            refuse(getattr(cfg, sec), getattr(base, sec), f"{sec}.", keys, why)


def planar_only_keys() -> list[str]:
    """The dotted keys of the sections that only the planar cable reads (:data:`PLANAR_KEYS`)."""
    return [f"{sec}.{k}" for sec, keys in PLANAR_KEYS.items() for k in keys]


def reset_overrides(keys: typing.Iterable[str]) -> list[str]:
    """``--set`` strings (``"section.key=value"``) that put each dotted section key back to
    its default: for a study that derives another model's config from the same overrides
    (the axial frequencies of a planar study)."""
    base = to_dict(Config())
    out = []
    for key in keys:
        sec, k = key.split(".")
        out.append(f"{key}={_toml_value(base[sec][k])}")
    return out


def unread_keys(model: str) -> set[str]:
    """The dotted section keys that ``model`` ("paper", "fe" axial, "planar") ignores and
    refuses when set: the planar cable's, and for "paper" the mesh too."""
    if model == "planar":
        return set()
    mesh = {f"mesh.{f.name}" for f in dataclasses.fields(Mesh)} if model == "paper" else set()
    return set(planar_only_keys()) | mesh


def shared_overrides(model: str, models: typing.Sequence[str], overrides) -> list[str]:
    """The ``--set`` of ``model`` in a study that runs ``models`` side by side (studies.paper
    --model fe,planar, the convergence study's 8-DOF run): a key that only the others read
    is put back to its default for this one, which would refuse it; a key that none of
    them reads stays, and is refused."""
    given = dict.fromkeys(o.split("=", 1)[0].strip() for o in overrides if "=" in o)
    mine = unread_keys(model)
    drop = [k for k in given if k in mine and any(k not in unread_keys(m) for m in models)]
    return [*overrides, *reset_overrides(drop)]


# The shaper's keys: what turning it off resets (fem.linearise.cruise_config).
SHAPER_KEYS = ("shaper", "shaper_modes", "shaper_frequency", "shaper_damping", "shaper_tolerance")


def friction_wheel(cfg: Config) -> tuple[str, float] | None:
    """(name, wrap angle in rad) of the wheel that drive.friction acts on, or None with
    no slip (friction = inf): the towing loop's W1 (wrapped by half a turn), or a custom
    system's driven pulley (its ``wrap_angle``).  Raises ValueError naming the key when
    the config cannot have friction there."""
    if math.isinf(cfg.drive.friction):
        return None
    if cfg.system.kind == "towing_loop":
        return "W1", math.pi
    driven = [i for i, b in enumerate(cfg.bodies) if b.torque == "feedforward"]
    _check(
        bool(driven),
        "drive.friction",
        cfg.drive.friction,
        "inf (no slip) unless a pulley is driven (torque = 'feedforward'): the friction "
        "acts at the drive wheel",
    )
    i = driven[0]
    b = cfg.bodies[i]
    ends = sum((s.start == b.name) + (s.end == b.name) for s in cfg.spans)
    _check(
        ends == 2,
        "drive.friction",
        cfg.drive.friction,
        f"inf (no slip) unless the cable wraps the driven pulley {b.name!r} (one span onto "
        f"it, one off it: the wrap arc's two tangent points); {ends} span ends meet it",
    )
    _check(
        b.wrap_angle > 0.0,
        f"bodies[{i}].wrap_angle",
        b.wrap_angle,
        "> 0 rad with drive.friction (the arc the cable wraps on the friction wheel)",
    )
    return b.name, b.wrap_angle


def _check_traction(cfg: Config) -> None:
    """What drive.friction needs of the other sections (issue 25)."""
    d = cfg.drive
    if math.isinf(d.friction):
        _check(
            cfg.mesh.elements_on_wheel == 1,
            "mesh.elements_on_wheel",
            cfg.mesh.elements_on_wheel,
            "1 unless drive.friction is finite (the arc's mesh is the friction's)",
        )
        for i, b in enumerate(cfg.bodies):
            _check(
                b.wrap_angle == 0.0,
                f"bodies[{i}].wrap_angle",
                b.wrap_angle,
                "0 unless drive.friction is finite (the wrap angle is the friction's)",
            )
        return
    _check(
        cfg.system.model == "fe" and cfg.cable.kinematics == "axial",
        "drive.friction",
        d.friction,
        "inf (no slip) unless system.model = 'fe' and cable.kinematics = 'axial' (the "
        "friction wheel is the axial continuum model's)",
    )
    _check(
        cfg.mesh.mass_matrix != "paper",
        "mesh.mass_matrix",
        "paper",
        "'lumped', 'consistent' or 'average' with drive.friction (the paper's lumping puts "
        "no mass at the span ends: the arc's material would have none, and sliding, the "
        "mass matrix would be singular)",
    )
    _check(
        d.stick_stiffness == 0.0 or cfg.mesh.elements_on_wheel > 1,
        "drive.stick_stiffness",
        d.stick_stiffness,
        "0 with mesh.elements_on_wheel = 1 (the lumped capstan element sticks exactly, "
        "without a stick spring; k_t is the distributed arc's)",
    )
    name, _ = friction_wheel(cfg)
    for i, b in enumerate(cfg.bodies):
        _check(
            b.wrap_angle == 0.0 or b.name == name,
            f"bodies[{i}].wrap_angle",
            b.wrap_angle,
            f"0 unless the body is the friction wheel ({name!r}, the driven pulley)",
        )


def bearing_keys(cfg: Config) -> list[tuple[str, float]]:
    """(config key, value) of every wheel with bearing friction (tau_b > 0; issue 25)."""
    if cfg.system.kind == "custom":
        return [
            (f"bodies[{i}].bearing_friction", b.bearing_friction)
            for i, b in enumerate(cfg.bodies)
            if b.bearing_friction > 0.0
        ]
    return [
        (f"{n}.bearing_friction", w.bearing_friction)
        for n, w in (("towing_wheel", cfg.towing_wheel), ("guide_wheel", cfg.guide_wheel))
        if w.bearing_friction > 0.0
    ]


def _check_bearings(cfg: Config) -> None:
    """What bearing friction needs of the other sections (issue 25): the axial continuum
    model (the 8-DOF model and the planar cable have no held wheel)."""
    keys = bearing_keys(cfg)
    _check(
        cfg.drive.feedforward_bearing == "model" or cfg.system.model == "fe",
        "drive.feedforward_bearing",
        cfg.drive.feedforward_bearing,
        '"model" (its default) with system.model = "paper" (the 8-DOF model\'s feed-forward '
        "has no bearing term)",
    )
    for key, value in keys:
        _check(
            cfg.system.model == "fe" and cfg.cable.kinematics == "axial",
            key,
            value,
            "0 unless system.model = 'fe' and cable.kinematics = 'axial' (the bearing's "
            "exact stick is the axial continuum model's)",
        )
        _check(
            cfg.drive.shaper == "none" or bool(cfg.drive.shaper_frequency),
            key,
            value,
            "0 with drive.shaper_frequency = [] (the shaper's modes come from a linearisation, "
            "which would see a held wheel locked): give drive.shaper_frequency",
        )


def _check_drive(cfg: Config) -> None:
    """What [drive] needs of the other sections."""
    d = cfg.drive
    # the 8-DOF model and the towing loop have their own vehicle: the key names a custom
    # system's body (the 8-DOF model measured its vehicle whatever it said)
    _check(
        d.vehicle == "vehicle" or cfg.system.kind == "custom",
        "drive.vehicle",
        d.vehicle,
        "'vehicle' (the towing loop's own; another name only for a custom system's body)",
    )
    _check_feedforward_model(cfg)
    if not d.active:
        return
    key, value = drive_key(d)
    _check(
        cfg.load.torque == "feedforward",
        key,
        value,
        ("0" if key.endswith("limit") else "'none'")
        + " when load.torque = 'none' (nothing drives the wheel)",
    )
    if d.sample_period > 0.0:
        ratio = d.sample_period / cfg.solver.dt
        _check(
            ratio >= 1.0 - 1e-9 and abs(ratio - round(ratio)) <= 1e-9 * ratio,
            "drive.sample_period",
            d.sample_period,
            f"0 or a whole multiple of solver.dt = {cfg.solver.dt!r} (samples are taken at "
            "the ends of accepted steps)",
        )
    _check_sampling(cfg)
    _check_shaper_frequencies(cfg)
    if d.controller != "none":
        # with every gain 0 the feedback is 0: the run is the feed-forward held at the
        # samples (with feedforward = false the torque stays 0 and nothing moves)
        gains = ("kp", "ki") if d.controller == "pi" else ("kp", "ki", "kd")
        if d.schedule.active:
            _check(
                any(any(getattr(d.schedule, g)) for g in gains),
                "drive.schedule.kp",
                list(d.schedule.kp),
                "> 0 somewhere, or ki or kd > 0 (with every gain 0 the controller does nothing)",
            )
            _check_schedule_travel(cfg)
            return
        _check(
            any(getattr(d, g) > 0.0 for g in gains),
            "drive." + gains[0],
            d.kp,
            f"> 0, or {' or '.join(gains[1:])} > 0, with controller "
            f"{d.controller!r} (with every gain 0 the controller does nothing: "
            "controller = 'none' is the feed-forward alone)",
        )


def _check_feedforward_model(cfg: Config) -> None:
    """drive.feedforward_mass and feedforward_drag need a feed-forward to change, and the
    mass a vehicle to be."""
    d = cfg.drive
    for key, default in (
        ("feedforward_mass", "vehicle"),
        ("feedforward_drag", "model"),
        ("feedforward_bearing", "model"),
    ):
        value = getattr(d, key)
        if value == default:
            continue
        _check(
            cfg.load.torque == "feedforward" and d.feedforward,
            f"drive.{key}",
            value,
            f'"{default}" (its default) without a feed-forward torque (load.torque = '
            "'feedforward' and drive.feedforward = true): nothing would use it",
        )
        if key == "feedforward_mass" and cfg.system.kind == "custom":
            _check(
                any(b.name == d.vehicle and b.kind == "mass" for b in cfg.bodies),
                f"drive.{key}",
                value,
                f'"vehicle" unless drive.vehicle = {d.vehicle!r} names a mass body (the '
                "vehicle whose mass it replaces)",
            )


def drive_key(d: Drive) -> tuple[str, Any]:
    """The [drive] key that makes the drive active, and its value (for messages)."""
    if d.controller != "none":
        return "drive.controller", d.controller
    if d.shaper != "none":
        return "drive.shaper", d.shaper
    if d.torque_limit > 0.0:
        return "drive.torque_limit", d.torque_limit
    return "drive.torque_rate_limit", d.torque_rate_limit


def cruise_travel(cfg: Config) -> tuple[float, float]:
    """(first, last) position of the towing loop's vehicle (m from W2) over the cruise, by
    the reference profile of ``[load]`` (as :func:`_check_travel` places it): from
    ``load.ramp_time`` to the end of the hold, both cut at ``solver.t_end``."""
    ld = cfg.load
    t0 = min(ld.ramp_time, cfg.solver.t_end)
    t1 = min(ld.ramp_time + ld.hold_time, cfg.solver.t_end)
    x0 = cfg.tank.vehicle_start
    return (
        x0 + reference_travel(t0, ld.speed, ld.ramp_time, ld.hold_time),
        x0 + reference_travel(t1, ld.speed, ld.ramp_time, ld.hold_time),
    )


def _check_schedule_travel(cfg: Config) -> None:
    """A gain schedule must cover the vehicle's positions over the cruise (the towing
    loop's; a custom system's measured body may move any way, and is not checked): held
    at its end values beyond them, a schedule that stops short runs the rest of the
    travel on gains that were never designed for it."""
    if cfg.system.kind != "towing_loop":
        return
    x = cfg.drive.schedule.position
    lo, hi = cruise_travel(cfg)
    tol = 1e-9 * cfg.tank.length  # round-off of the lengths only
    _check(
        x[0] <= lo + tol and x[-1] >= hi - tol,
        "drive.schedule.position",
        list(x),
        f"a range that covers the vehicle's cruise, {lo:.6g} to {hi:.6g} m from W2 "
        f"(tank.vehicle_start = {cfg.tank.vehicle_start:g} m plus the [load] profile's travel "
        "from load.ramp_time to the end of load.hold_time, cut at solver.t_end)",
    )


# Fewest controller samples over a speed ramp.  The held torque samples the ramp's
# feed-forward, a half sine that is zero at both ends; held over n samples it integrates
# like the rectangle rule, which on that half sine equals the trapezoidal rule of
# MIN_RAMP_STEPS: 0.21 % of the speed at 20 samples.
MIN_RAMP_SAMPLES = MIN_RAMP_STEPS


def _check_sampling(cfg: Config) -> None:
    """The controller's sample period against the run and the ramp, and the
    back-calculation's tracking time against the sample period."""
    d, s, ld = cfg.drive, cfg.solver, cfg.load
    if d.controller == "none":
        return
    Ts = d.sample_period if d.sample_period > 0.0 else s.dt
    # the first sample is at t = 0, where the reference's torque is 0: a period of t_end
    # or more holds the torque at 0 for the whole run (10 s of 6 moved nothing)
    _check(
        Ts < s.t_end * (1.0 - 1e-9),
        "drive.sample_period",
        d.sample_period,
        f"< solver.t_end = {s.t_end!r} s (the torque is held from one sample to the next; "
        "the first, at t = 0, holds 0)",
    )
    if ld.speed > 0.0:
        _check(
            ld.ramp_time >= MIN_RAMP_SAMPLES * Ts * (1.0 - 1e-9),
            "drive.sample_period",
            d.sample_period,
            f"<= load.ramp_time / {MIN_RAMP_SAMPLES} = {ld.ramp_time / MIN_RAMP_SAMPLES:g} s "
            f"(the held torque follows the ramp, which needs {MIN_RAMP_SAMPLES} samples: "
            "lower the sample period or lengthen the ramp)",
        )
    if d.anti_windup == "back_calculation" and d.ki > 0.0:
        # While the output is limited the integrator obeys z+ = z (1 - Ts / Tt) + ...:
        # Ts / Tt <= 1 winds it back without overshoot; above 1 each correction overshoots
        # and alternates in sign (measured at Ts / Tt = 2.5), above 2 it grows until the
        # limit lets go, and Tt = 1e-9 s ended in a singular iteration matrix.
        Tt = d.tracking_time if d.tracking_time > 0.0 else d.kp / d.ki
        default = "" if d.tracking_time else f" (0 means kp / ki = {Tt:g} s)"
        _check(
            Tt >= Ts * (1.0 - 1e-9),
            "drive.tracking_time",
            d.tracking_time,
            f">= the sample period {Ts:g} s{default}: the back-calculation corrects the "
            "integrator by Ts / tracking_time of the excess each sample, and above 1 it "
            "overshoots (1e-9 s failed the run)",
        )


# Fewest time steps (or samples) between a shaper's impulses.  ZV, ZVD and EI put them half
# a damped period apart; the run evaluates the shaped torque once a step (a controller once
# a sample): impulses closer than a step lie above the step's Nyquist frequency 1 / (2 dt),
# and the shaping is lost.  Two steps apart keeps four steps in the mode's period.
MIN_SHAPER_SPACING_STEPS = 2


def shaper_frequency_limit(cfg: Config) -> tuple[float, str]:
    """The highest damped frequency (Hz) a shaper of ``cfg`` may be designed for, and the
    key that sets it: its impulses, half a damped period apart, must be
    ``MIN_SHAPER_SPACING_STEPS`` time steps (with a controller, samples) apart."""
    d = cfg.drive
    Ts = d.sample_period if d.controller != "none" and d.sample_period > 0.0 else cfg.solver.dt
    what = "drive.sample_period" if Ts != cfg.solver.dt else "solver.dt"
    return 1.0 / (2.0 * MIN_SHAPER_SPACING_STEPS * Ts), what


def shaper_frequency_error(cfg: Config, frequency: float, damping: float) -> str | None:
    """Why a shaper for the mode (``frequency`` Hz, ``damping``) shapes nothing the run
    resolves, or None if it does (:func:`shaper_frequency_limit`)."""
    f_max, what = shaper_frequency_limit(cfg)
    if frequency * math.sqrt(1.0 - damping * damping) <= f_max * (1.0 + 1e-9):
        return None
    Ts = 1.0 / (2.0 * MIN_SHAPER_SPACING_STEPS * f_max)
    return (
        f"at most {f_max:g} Hz = 1 / ({2 * MIN_SHAPER_SPACING_STEPS} {what}) (the damped "
        f"frequency f sqrt(1 - z^2); {frequency:g} Hz at damping {damping:g} is not): a "
        f"shaper's impulses are half a period apart, which must be "
        f"{MIN_SHAPER_SPACING_STEPS} steps or more (closer than one, above the Nyquist "
        f"frequency {0.5 / Ts:g} Hz, it shapes nothing)"
    )


def _check_shaper_frequencies(cfg: Config) -> None:
    d = cfg.drive
    if d.shaper == "none" or not d.shaper_frequency:
        return
    for f, z in zip(d.shaper_frequency, d.shaper_damping, strict=True):
        why = shaper_frequency_error(cfg, f, z)
        _check(why is None, "drive.shaper_frequency", list(d.shaper_frequency), f"each {why}")


# --------------------------------------------------------------------------- loading


def _type_ok(value: Any, tp: Any) -> tuple[bool, Any]:
    """Check ``value`` against annotation ``tp``; return (ok, converted value)."""
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False, value
        return True, float(value)
    if tp is int:
        return (isinstance(value, int) and not isinstance(value, bool)), value
    if tp is bool:
        return isinstance(value, bool), value
    if tp is str:
        return isinstance(value, str), value
    if origin is Literal:
        return value in typing.get_args(tp), value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            return False, value
        if len(args) == 2 and args[1] is Ellipsis:
            return True, tuple(value)
        if len(value) != len(args):
            return False, value
        out = []
        for v, a in zip(value, args, strict=True):
            ok, cv = _type_ok(v, a)
            if not ok:
                return False, value
            out.append(cv)
        return True, tuple(out)
    if origin in (types.UnionType, typing.Union):
        for a in typing.get_args(tp):
            ok, cv = _type_ok(value, a)
            if ok:
                return True, cv
        return False, value
    return True, value


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) in (types.UnionType, typing.Union):  # said "Union"
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if typing.get_origin(tp) is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if typing.get_origin(tp) is tuple:
        return "an array " + str(tp).replace("typing.", "")
    return getattr(tp, "__name__", str(tp))


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    # typing.get_type_hints evaluates every annotation string anew: 40 % of the time
    # of a config's loading, once per section (a 125 000-case sweep loads 125 000 configs)
    return typing.get_type_hints(cls)


@functools.cache
def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


@functools.cache
def _default_table(name: str) -> dict[str, Any]:
    # read-only: _build merges it into a new dict
    return dataclasses.asdict(_DEFAULT_SECTIONS[name]) if name in _DEFAULT_SECTIONS else {}


def _build(cls: type, data: dict[str, Any], path: str, sections: dict | None = None) -> Any:
    if not isinstance(data, dict):
        raise ValueError(f"{path} = {quoted(data)}: must be a table")
    hints = _hints(cls)
    names = _field_names(cls)
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(
            f"{path + '.' if path else ''}{_cut(unknown[0])} = {quoted(data[unknown[0]])}: "
            "unknown key;"
            f" allowed keys"
            f"{' of ' + path if path else ''} are {sorted(names)}"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        tp = hints[name]
        key = f"{path}.{name}" if path else name
        if dataclasses.is_dataclass(tp):
            table = {**_default_table(name), **value} if isinstance(value, dict) else value
            if sections is None or not isinstance(value, dict):
                kwargs[name] = _build(tp, table, key)
                continue
            # a section's checks read that section only: the table given before is the
            # same section (the rules between keys are validate()'s and run every time).
            # Keyed by identity, the table held with it so that its id stays its own
            memo = (key, id(value))
            if memo not in sections:
                sections[memo] = (value, _build(tp, table, key))
            kwargs[name] = sections[memo][1]
        elif typing.get_origin(tp) is tuple and typing.get_args(tp)[0] in (Body, Span):
            item = typing.get_args(tp)[0]
            if not isinstance(value, list):
                raise ValueError(f"{key} = {quoted(value)}: must be an array of tables")
            # before the tables are built: 200 000 of them took seconds to refuse
            _check_count(key, len(value), MAX_BODIES if item is Body else MAX_SPANS)
            kwargs[name] = tuple(_build(item, v, f"{key}[{i}]") for i, v in enumerate(value))
        else:
            ok, cv = _type_ok(value, tp)
            if not ok:
                raise ValueError(f"{key} = {quoted(value)}: must be {_type_name(tp)}")
            kwargs[name] = cv
    if sections is not None:  # a section not given is its default, built once too
        for name in names - kwargs.keys():
            if dataclasses.is_dataclass(hints[name]):
                memo = (name, None)
                if memo not in sections:
                    sections[memo] = (None, _build(hints[name], _default_table(name), name))
                kwargs[name] = sections[memo][1]
    try:
        return cls(**kwargs)
    except ValueError as exc:
        msg = str(exc)
        raise ValueError(f"{path}.{msg}" if path and not msg.startswith(path) else msg) from None
    except TypeError as exc:  # a required field is missing
        raise ValueError(f"{path or 'config'}: {exc}") from None


_DEFAULT_SECTIONS: dict[str, Any] = {}


# Deepest nesting of arrays and tables a config may have: its own deepest value is three
# levels down ([[bodies]], a table, a value), an array of arrays a fourth.  Deeper input is
# no config, and at 3000-5000 levels the parser and the checks (which recurse once per
# level) ended in a RecursionError traceback.
MAX_DEPTH = 16
_TOO_DEEP = (
    f"arrays or tables nested too deeply (a config nests at most {MAX_DEPTH} levels; "
    "fem.config.MAX_DEPTH)"
)


def _check_depth(data: Any, where: str) -> None:
    """ValueError naming ``where`` and the key if ``data`` nests deeper than MAX_DEPTH
    (walked without recursion, so that any depth is refused in one line)."""
    nested = (dict, list, tuple)
    stack = [(data, "", 1)]
    while stack:
        node, key, depth = stack.pop()
        if depth > MAX_DEPTH:
            at = f" (at {_cut(key)})" if key else ""
            raise ValueError(f"{where}: {_TOO_DEEP}{at}")
        if isinstance(node, dict):
            for k, v in node.items():
                if isinstance(v, nested):
                    stack.append((v, f"{key}.{k}" if key else str(k), depth + 1))
        else:
            stack.extend((v, key, depth + 1) for v in node if isinstance(v, nested))


def from_dict(data: dict[str, Any], *, sections: dict | None = None) -> Config:
    """Build a validated :class:`Config` from a nested dict (as read from TOML).

    Sections that are given only in part keep the defaults for the keys they omit.

    ``sections``: a dict shared by calls that build many configs from the same tables
    (the cases of a sweep, which share every table their grid values leave alone), in
    which the sections built are kept: a section whose table (the same dict object) was
    built before is taken from it, not checked again.  The rules between keys
    (:func:`validate`) run every time, and the result equals the one without it.
    The tables must not be changed while the dict is in use.
    """
    _check_depth(data, "config")
    return _build(Config, data, "", sections)


def load(path: str | Path, overrides: typing.Sequence[str] = ()) -> Config:
    """Read a TOML config and apply ``key.sub=value`` overrides.

    ``path``: a file, or the name of a config shipped with the package (``"paper"``,
    ``"examples/tip_mass"``) when no file has that name; :mod:`fem.configfile` says what
    is refused (a directory, a FIFO, a device, a file over 10 MB) and how.
    """
    return from_dict(apply_overrides(read(path), overrides))


def loads(text: str, overrides: typing.Sequence[str] = (), *, source: str = "config") -> Config:
    """A config from its TOML text (``source`` names it in the messages), with overrides."""
    return from_dict(apply_overrides(_parse_toml(text, source), overrides))


def read(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML config (a file or a shipped name, as :func:`load` takes it),
    not yet validated (:func:`from_dict` does)."""
    from fem import configfile

    file, text = configfile.read(path)
    data = _parse_toml(text, str(file))
    _check_depth(data, str(file))
    load = data.get("load")
    if isinstance(load, dict) and isinstance(load.get("history"), str) and load["history"]:
        # a file the config names lives beside it, wherever the command runs
        load["history"] = str(Path(file).parent / Path(load["history"]).expanduser())
    return data


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per level of nesting
        raise ValueError(f"{source}: {_TOO_DEEP}") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string
    except RecursionError:
        raise ValueError(f"value {quoted(text)}: {_TOO_DEEP}") from None


def apply_overrides(data: dict[str, Any], overrides: typing.Sequence[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``"a.b=value"`` set (value parsed as TOML)."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"--set {quoted(item)}: expected KEY=VALUE, e.g. load.speed=3")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if any(not p.strip() for p in parts):
            raise ValueError(
                f"--set {quoted(item)}: the key {quoted(key.strip())} has an empty part; expected "
                "SECTION.KEY=VALUE, e.g. load.speed=3"
            )
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {quoted(item)}: {_cut(p)} is not a section")
        node[parts[-1]] = _parse_value(text.strip())
    return out


def to_dict(cfg: Any) -> Any:
    """The resolved config as a nested dict (tuples as lists), for TOML or HDF5 attributes
    (a section, a body or a tuple of them the same way)."""

    def conv(x: Any) -> Any:
        if dataclasses.is_dataclass(x):
            return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x)}
        if isinstance(x, tuple):
            return [conv(v) for v in x]
        return x

    return conv(cfg)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def to_toml(cfg: Config) -> str:
    """Serialise the resolved config to TOML text (round-trips through :func:`from_dict`)."""
    d = to_dict(cfg)
    lines: list[str] = []
    for section, body in d.items():
        if isinstance(body, list):
            for item in body:
                lines.append(f"[[{section}]]")
                lines += [f"{k} = {_toml_value(v)}" for k, v in item.items()]
                lines.append("")
            continue
        lines.append(f"[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items() if not isinstance(v, dict)]
        lines.append("")
        for k, v in body.items():  # a section's own tables ([drive.schedule])
            if isinstance(v, dict):
                lines.append(f"[{section}.{k}]")
                lines += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
                lines.append("")
    return "\n".join(lines)


_DEFAULT_SECTIONS.update(
    towing_wheel=Config().towing_wheel,
    guide_wheel=Config().guide_wheel,
)
