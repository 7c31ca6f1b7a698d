"""The towing tank's depth-adjustment winch (issue 26): ``data/examples/tank_depth.toml``.

Two idler pulleys D2, D1 on carriages that a winch moves down rails along the rope's dives
(45 degrees) during a run; the span ends' coefficients ``start_sign``/``end_sign`` are the
cosines of the angles between the bodies' motions and the spans (docs/theory.md 3.7), and
the winch is a prescribed carriage speed (``<body>.carriage_speed`` in ``load.history``,
``Simulation.prescribe(body, carriage_speed=...)``). Checked against references that do not
come from the model: the coefficients from the rig's geometry, the exact chords of the moved
geometry, the static balance of the tensioners, the conservation of the cable and of energy.
At 4 elements per span the example's 20 s take about a second once compiled.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fem import config
from studies.run import run
from studies.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "data" / "examples" / "tank_depth.toml"
COARSE = ["mesh.elements_per_span=4"]
SPANS = ("dive", "b", "a", "rise", "upper")
C45 = math.cos(math.pi / 4)
TRAVEL = 0.5 * math.sqrt(2.0)  # m, the winch's travel down each rail: the run 0.5 m deeper

# The rig's tangent points (m; W2 at the origin, y up) and each body's direction of positive
# motion, from the example's header: the wheels' carriages outward along the tank, the depth
# carriages down their rails along the dives, the vehicle toward W1.
POINTS = {"W2": (0.0, 0.0), "D2": (1.6, -1.6), "D1": (38.4, -1.6), "W1": (40.0, 0.0)}
MOTION = {
    "W2": (-1.0, 0.0),
    "W1": (1.0, 0.0),
    "D2": (C45, -C45),
    "D1": (-C45, -C45),
    "vehicle": (1.0, 0.0),
}

# Round-off: the coefficients are cosines typed to 16 digits; lengths and travels are sums
# of a few O(1..80 m) numbers over 20000 steps (a few thousand ulps of 80 m is 1e-12 m).
COEF_ATOL = 1e-15
LENGTH_ATOL = 1e-11  # m
# The exact chord |L e + d| = L + e.d + d_n^2 / (2 L) - (e.d) d_n^2 / (2 L^2) + ...: the
# model keeps the first two terms; the third-order term bounds what the second-order
# estimate misses, with a factor 2 for the fourth order (e.d / L <= 0.3 here).
THIRD_ORDER_FACTOR = 2.0
# Quasi-statics: a static state has one tension along the whole loop, so the spread of the
# element tensions at the end is the run's dynamic residual. Measured: the error of the
# static prediction is 1.0 to 1.7 times that spread, over laws of 2-10 s left to settle for
# 0.5-7 s (errors 8e-6 to 0.45 N); 3 times it, plus 1e-6 N for the round-off of T0 + EA eps
# (EA 1.4e6 N times a strain's round-off of 1e-14), is the bound.
SPREAD_FACTOR = 3.0
TENSION_ROUNDOFF = 1e-6  # N
# "Slowly": the dynamic residual (the spread) must be small against the change it judges,
# or the comparison says nothing. Measured 7.7e-9 of the change for a 10 s law and 7 s at rest.
QUASI_STATIC = 1e-6
# The energy audit closes to quadrature error (trapezoidal rule, HHT's dissipation): the
# example at 4 elements measured 9.5e-8 (alpha = -0.05) and 1.2e-7 (alpha = 0) of its
# input work; 1e-6 is the examples' bound (tests/test_examples.py).
AUDIT_RTOL = 1e-6
# The winch's work against the audit's applied-force term, both trapezoidal sums of the
# reactions' power over the same steps (output.every = 1, alpha = 0). At a step that
# remeshes a span at a depth pulley the record holds the reaction of the remeshed state,
# evaluated again after the transfer, and the audit the step's own (docs/theory.md 4.4):
# with 141 such remeshes while the winch moves, the sums part by 5.1e-7 of the winch's work
# (measured; a step's increments otherwise agree to 8e-8 J). 1e-5 bounds that and is far
# below the work itself, so a reaction's power missing from the audit cannot pass.
WORK_RTOL = 1e-5


def _cfg(*sets: str) -> config.Config:
    return config.load(EXAMPLE, [*COARSE, *sets])


def _cumtrapz(t, f):
    return np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (f[1:] + f[:-1]))])


def _integral(times, values, t):
    """The exact integral from times[0] to t of the table (times, values), linear between
    its times (as the compiled loop interpolates it): quadratic between the knots."""
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    slope = np.diff(values) / np.diff(times)
    tau = t - times[i]
    return _cumtrapz(times, values)[i] + values[i] * tau + 0.5 * slope[i] * tau**2


def _law(t0: float, duration: float, travel: float):
    """The winch's speed law (m/s): ``travel / duration (1 - cos(2 pi (t - t0) / duration))``
    on [t0, t0 + duration], at rest outside it; its integral is ``travel``."""

    def v(t: float) -> float:
        if not t0 <= t <= t0 + duration:
            return 0.0
        return travel / duration * (1.0 - math.cos(2.0 * math.pi * (t - t0) / duration))

    return v


def _static_change(cfg: config.Config, dx: float) -> tuple[float, dict[str, float]]:
    """The tension change (N) and the wheels' carriage travels (m) at rest after both depth
    carriages travel ``dx`` down their rails, from compatibility and the tensioners' balance.

    The loop's path grows by ``P = sum_D (sum of D's coefficients, end - start) dx``; with
    no drag and free pulleys at rest the tension T is one along the loop, so its stretch
    ``dT L / EA`` is P plus the wheels' carriages' own contribution ``sum_W S_W x_W``
    (S_W = 1 + cos 45, their span ends' coefficients); each carriage balances
    ``k_W x_W = -S_W dT`` (the cable pulls it in by T on each end, projected on its rail).
    """
    by_body: dict[str, float] = {}
    for s in cfg.spans:
        by_body[s.end] = by_body.get(s.end, 0.0) + s.end_sign
        by_body[s.start] = by_body.get(s.start, 0.0) - s.start_sign
    path = (by_body["D1"] + by_body["D2"]) * dx
    wheels = {b.name: b for b in cfg.bodies if b.name in ("W1", "W2")}
    L = sum(s.length for s in cfg.spans)
    compliance = L / cfg.cable.EA + sum(by_body[w] ** 2 / b.stiffness for w, b in wheels.items())
    dT = path / compliance
    return dT, {w: -by_body[w] * dT / b.stiffness for w, b in wheels.items()}


def _end_tensions(d) -> np.ndarray:
    return np.concatenate([d[f"spans/{s}/tension"][-1] for s in SPANS])


def test_the_coefficients_are_the_cosines_of_the_rig():
    """Each span end's coefficient is e_body . e_span, from the spans' angles and the bodies'
    directions of motion; the spans' lengths and angles place the tangent points where the
    rig has them."""
    cfg = config.load(EXAMPLE)
    for s in cfg.spans:
        e = (math.cos(s.angle), math.sin(s.angle))
        for body, coef in ((s.start, s.start_sign), (s.end, s.end_sign)):
            m = MOTION[body]
            assert coef == pytest.approx(m[0] * e[0] + m[1] * e[1], abs=COEF_ATOL), (s.name, body)
    for s in ("dive", "rise"):
        sp = next(x for x in cfg.spans if x.name == s)
        p0, p1 = POINTS[sp.start], POINTS[sp.end]
        assert sp.length * math.cos(sp.angle) == pytest.approx(p1[0] - p0[0], abs=LENGTH_ATOL)
        assert sp.length * math.sin(sp.angle) == pytest.approx(p1[1] - p0[1], abs=LENGTH_ATOL)


@pytest.fixture(scope="module")
def lowered():
    """The example at 4 elements per span with alpha = 0 (HHT's trapezoidal rule: a
    carriage's travel is then the law's trapezoidal integral), every step recorded."""
    res = run(_cfg("solver.alpha=0.0", "output.every=1"))
    assert res.status == "complete"
    return res


def test_the_cable_is_conserved_and_the_path_follows_the_winch(lowered):
    """The cable's reference length is constant; each depth carriage travels the integral
    of its law; the loop's path length in space changes by the depth carriages' travel
    times their coefficients (exact, from the spans' angles) plus the wheels' carriages'
    take-up, to round-off."""
    d, t = lowered.data, lowered.time
    length = d["conservation/cable_length"]
    assert np.abs(length - length[0]).max() <= LENGTH_ATOL
    table = np.loadtxt(
        ROOT / "data" / "examples" / "tank_depth_winch.csv", delimiter=",", comments="#",
        skiprows=8,
    )  # fmt: skip
    travel = _integral(table[:, 0], table[:, 1], t)
    for D in ("D1", "D2"):
        assert np.abs(d[f"{D}/carriage"] - travel).max() <= LENGTH_ATOL
    assert travel[-1] == pytest.approx(TRAVEL, abs=LENGTH_ATOL)
    path = sum(d[f"spans/{s}/length"] for s in SPANS)
    from_winch = 2.0 * (1.0 - C45) * travel  # each D: +1 on its dive, -cos 45 on the run
    take_up = (1.0 + C45) * (d["W1/carriage"] + d["W2/carriage"])
    assert np.abs(path - path[0] - from_winch - take_up).max() <= LENGTH_ATOL
    # the level run moves down whole: it shortens by exactly 2 cos 45 times the travel
    run_length = d["spans/b/length"] + d["spans/a/length"]
    assert np.abs(run_length - 36.8 + 2.0 * C45 * travel).max() <= LENGTH_ATOL


def test_the_first_order_lengths_miss_the_exact_chords_by_the_second_order(lowered):
    """The dives' exact chords, from the moved tangent points, differ from the model's
    lengths (first order in the travels) by ``d_n^2 / (2 L)``, d_n the ends' relative
    displacement across the span: the coefficients are right to first order, and the
    remaining error is the tensioners' travel across the dives (a few mm here)."""
    d = lowered.data
    cfg = config.load(EXAMPLE)
    worst = 0.0
    for name in ("dive", "rise"):
        sp = next(s for s in cfg.spans if s.name == name)
        e = np.array([math.cos(sp.angle), math.sin(sp.angle)])
        n = np.array([-e[1], e[0]])
        ends = []
        for body in (sp.start, sp.end):
            x = d[f"{body}/carriage"]
            ends.append(np.array(POINTS[body])[:, None] + np.array(MOTION[body])[:, None] * x)
        rel = ends[1] - ends[0] - (sp.length * e)[:, None]
        exact = np.hypot(*(ends[1] - ends[0]))
        model = d[f"spans/{name}/length"]
        along, across = e @ rel, n @ rel
        second = across**2 / (2.0 * sp.length)
        third = np.abs(along) * across**2 / (2.0 * sp.length**2)
        assert np.all(np.abs(exact - model - second) <= THIRD_ORDER_FACTOR * third + LENGTH_ATOL)
        worst = max(worst, float(np.abs(exact - model).max()))
    assert worst > 0.0


@pytest.mark.parametrize("direction", [1.0, -1.0], ids=["lowered", "raised"])
def test_a_slow_winch_changes_the_tension_as_the_tensioners_static_balance(direction):
    """The vehicle at rest, no drive; both depth carriages moved 0.707 m down (or up) their
    rails over 10 s (``Simulation.prescribe(..., carriage_speed=...)``), then 7 s at rest:
    the tension along the loop and the wheels' carriages are the static balance's
    (:func:`_static_change`), to the dynamic residual measured at the end."""
    cfg = _cfg("load.speed=0.0", 'load.history=""', "solver.t_end=18.0", "solver.alpha=0.0")
    sim = Simulation(cfg)
    law = _law(1.0, 10.0, direction * TRAVEL)
    for D in ("D1", "D2"):
        sim.prescribe(D, carriage_speed=law)
    sim.run_to_end()
    res = sim.result()
    assert res.status == "complete"
    d = res.data
    dT, x = _static_change(cfg, direction * TRAVEL)
    T = _end_tensions(d)
    spread = float(T.max() - T.min())
    assert spread <= QUASI_STATIC * abs(dT)
    bound = SPREAD_FACTOR * spread + TENSION_ROUNDOFF
    assert abs(T.mean() - (cfg.cable.pretension + dT)) <= bound
    for w, xw in x.items():
        k = next(b.stiffness for b in cfg.bodies if b.name == w)
        assert abs(d[f"{w}/carriage"][-1] - xw) <= (1.0 + C45) * bound / k
    assert "D1/reaction_force" in d and "D2/reaction_force" in d


@pytest.mark.parametrize("alpha", [-0.05, 0.0])
def test_the_audit_closes(alpha, lowered):
    """The example at 4 elements, at its own alpha = -0.05 and at 0: the audit closes."""
    res = run(_cfg(f"solver.alpha={alpha}")) if alpha != 0.0 else lowered
    s = res.summary
    assert res.status == "complete"
    assert abs(s["audit_residual"]) <= AUDIT_RTOL * s["audit_input_work"]


def test_the_applied_force_work_is_the_winchs(lowered):
    """The audit's applied-force work is the winch's, the reactions' power integrated over
    the run, and the tensioners' constant forces' (they move in): the winch's is far larger
    than the audit's residual, which without it would not close. With alpha = 0 a force's
    trapezoidal work is exactly F times the travel."""
    d, t, s = lowered.data, lowered.time, lowered.summary
    cfg = _cfg()
    table = np.loadtxt(ROOT / "data" / "examples" / cfg.load.history, delimiter=",", skiprows=8)
    v = np.interp(t, table[:, 0], table[:, 1])  # both laws are the same column
    power = (d["D1/reaction_force"] + d["D2/reaction_force"]) * v
    winch = _cumtrapz(t, power)
    # the term also holds the tensioners' constant forces' work, F x_W (they move in)
    forces = sum(b.force * d[f"{b.name}/carriage"] for b in cfg.bodies if b.name in ("W1", "W2"))
    applied = d["audit/work/applied_force"]
    assert np.abs(applied - winch - forces).max() <= WORK_RTOL * abs(winch[-1])
    assert abs(winch[-1]) >= abs(s["audit_residual"]) / AUDIT_RTOL


def _winch_csv(tmp_path: Path, column: str) -> str:
    p = tmp_path / "winch.csv"
    p.write_text(f"t,{column}\n0.0,0.0\n20.0,0.0\n")
    return str(p)


@pytest.mark.parametrize(
    ("body", "why"),
    [
        ("vehicle", "a mass has no carriage"),
        ("fixed", "a wheel on a fixed axle"),
        ("end", "an anchor does not move"),
    ],
)
def test_a_carriage_speed_needs_a_carriage(tmp_path, body, why):
    """``<body>.carriage_speed`` on a body without a carriage is refused, naming the key and
    the column; ``Simulation.prescribe(..., carriage_speed=...)`` says the same."""
    data = {
        "system": {"kind": "custom"},
        "load": {"torque": "none"},
        "solver": {"t_end": 0.01},
        "bodies": [
            {"name": "fixed", "kind": "pulley", "radius": 0.3, "inertia": 1.0},
            {"name": "vehicle", "kind": "mass", "mass": 100.0},
            {"name": "end", "kind": "anchor"},
        ],
        "spans": [
            {"name": "s1", "start": "fixed", "end": "vehicle", "length": 5.0},
            {"name": "s2", "start": "vehicle", "end": "end", "length": 5.0},
        ],
    }
    bad = {
        **data,
        "load": {"torque": "none", "history": _winch_csv(tmp_path, f"{body}.carriage_speed")},
    }
    with pytest.raises(ValueError, match=rf"load\.history.*{body}\.carriage_speed.*{why}"):
        config.from_dict(bad)
    sim = Simulation(config.from_dict(data))
    with pytest.raises(ValueError, match=rf"carriage_speed.*{why}"):
        sim.prescribe(body, carriage_speed=0.0)


def test_prescribe_takes_one_law():
    sim = Simulation(_cfg("solver.t_end=0.01", 'load.history=""'))
    for kwargs in ({}, {"speed": 0.0, "carriage_speed": 0.0}):
        with pytest.raises(ValueError, match="give one of speed=... .* carriage_speed="):
            sim.prescribe("D1", **kwargs)


@pytest.mark.parametrize("value", [1.5, -1.0000001])
def test_a_coefficient_outside_minus_one_one_is_refused(value):
    data = config.read(EXAMPLE)
    data["spans"][1]["start_sign"] = value
    with pytest.raises(ValueError, match=r"spans\[1\]\.start_sign = .*in \[-1, 1\]"):
        config.from_dict(data)


def test_the_planar_cable_takes_plus_or_minus_one_only():
    """A coefficient between -1 and 1 is the axial cable's: a planar span end would also
    move across its span. Refused naming the span's key."""
    data = {
        "system": {"kind": "custom"},
        "cable": {"kinematics": "planar"},
        "environment": {"gravity": 0.0},
        "load": {"torque": "none"},
        "bodies": [
            {"name": "left", "kind": "anchor"},
            {"name": "m", "kind": "mass", "mass": 10.0},
        ],
        "spans": [{"name": "s", "start": "left", "end": "m", "length": 5.0, "end_sign": 0.5}],
    }
    with pytest.raises(ValueError, match=r"spans\[0\]\.end_sign = 0\.5.*\+1 or -1 with cable"):
        config.from_dict(data)
