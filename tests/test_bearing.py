"""Bearing friction on the wheels (issue 25, docs/theory.md 3.10): a Coulomb torque on a
wheel's rotation, exact stick by elimination.  References: the Coulomb-damped torsional
oscillator's piecewise-harmonic solution (studies.exact.bearing), the energy audit with the
bearing's work, the rigid loop's inverse dynamics (docs/theory.md 6.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem import config
from fem.cable_model import CableModel
from studies.exact import bearing as exact
from studies.run import run

# The oscillator: a pulley on a fixed axle between two 10 m spans to anchors, a light cable
# (density 1 kg/m^3: 2e-3 kg of rope against J = 10 kg m^2), no cable damping, alpha = 0
J, R, L, EA, TAU_B, W0, DT = 10.0, 0.5, 10.0, 1.0e5, 20.0, 2.0, 1.0e-3
LINE_MASS = 1.0 * 1.0e-4
OSCILLATOR = f"""
[system]
kind = "custom"
model = "fe"
[cable]
youngs_modulus = 1.0e9
area = 1.0e-4
density = 1.0
retardation_time = 0.0
pretension = 1000.0
[load]
torque = "none"
[solver]
dt = {DT}
t_end = 2.0
alpha = 0.0
[mesh]
elements_per_span = 8
[output]
every = 1
[[bodies]]
name = "left"
kind = "anchor"
[[bodies]]
name = "wheel"
kind = "pulley"
radius = {R}
inertia = {J}
initial_velocity = {W0}
bearing_friction = {TAU_B}
[[bodies]]
name = "right"
kind = "anchor"
[[spans]]
name = "one"
start = "left"
end = "wheel"
length = {L}
end_wrap = 1
[[spans]]
name = "two"
start = "wheel"
end = "right"
length = {L}
start_wrap = 1
"""
# k = r^2 (EA/L1 + EA/L2); the light cable adds its Rayleigh inertia r^2 mu (L1 + L2)/3
# (each span's material moves linearly from 0 at the anchor to r theta' at the wheel;
# 1.7e-5 of J, kept so that what is left of the cable is its waves)
K = R * R * 2.0 * EA / L
J_EFF = J + R * R * LINE_MASS * 2.0 * L / 3.0
W = math.sqrt(K / J_EFF)
BAND = TAU_B / K


# The scheme's error.  alpha = 0 is the trapezoidal rule, which keeps the quadratic energy
# of a linear system with a constant force exactly: within a half cycle the amplitude about
# its centre is exact, so the turning points are wrong only by what a reversal step costs
# (the step in which the rate changes sign is solved with the new direction throughout,
# its torque wrong by 2 tau_b over a fraction of the step near theta' = 0: at most
# (tau_b / k) (w dt)^2 of angle, 2e-6 rad here) and by the cable's waves, which the
# velocity step at t = 0 leaves ringing (the amplitude's spread within a half cycle,
# measured 2.4e-6 rad).  Bound for turning point n (1-based): (n + 1) (tau_b/k)(w dt)^2;
# measured at most 5.8e-6 rad (the 12th), the bound there 2.6e-5.
def _turn_tol(n):
    return (n + 1) * BAND * (W * DT) ** 2


# The period: the trapezoidal rule's frequency is low by (w dt)^2 / 12 (4.2e-5); the half
# periods are fitted over the first 10 turning times (each from its half cycle's phase);
# the waves move each time by their amplitude over w A.  Measured: the fitted half period
# is 2.6e-5 above pi/w; the bound is 4 times the scheme's (w dt)^2 / 12, 1.7e-4
HALF_PERIOD_RTOL = 4.0 * (W * DT) ** 2 / 12.0


def _half_cycles(t, th, w):
    """(turning angle, turning time) of each half cycle of constant sign of the rate,
    from every state in it: on a harmonic half cycle about c = -s tau_b/k the amplitude
    sqrt((theta - c)^2 + (theta'/w)^2) is constant and the phase gives the turning time."""
    s = np.sign(w)
    out = []
    i = 0
    while i < len(w):
        if s[i] == 0.0:
            i += 1
            continue
        j = i
        while j < len(w) and s[j] == s[i]:
            j += 1
        c = -s[i] * BAND
        x, y = th[i:j] - c, w[i:j] / W
        amp = np.hypot(x, y).mean()
        phase = np.arctan2(-y * s[i], x * s[i])
        out.append((c + s[i] * amp, (t[i:j] - phase / W).mean()))
        i = j
    return np.array(out)


@pytest.fixture(scope="module")
def oscillator():
    return run(config.loads(OSCILLATOR))


def test_coulomb_oscillator_turning_points_are_the_exact_ones(oscillator):
    """The amplitude falls by 2 tau_b/k per half cycle (4 tau_b/k per cycle), the half
    period is pi/w (the undamped one), and the wheel stops for good inside the dead band
    at the exact last turning point."""
    r = oscillator
    t, th, w = r.time, r.data["wheel/angle"], r.data["wheel/rate"]
    ex_th, ex_t = exact.coulomb_turning_points(J_EFF, K, TAU_B, W0)
    got = _half_cycles(t, th, w)
    assert len(got) == len(ex_th) == 12  # 11 reversals, then the stop
    for n, (a, b) in enumerate(zip(got[:, 0], ex_th, strict=True), start=1):
        assert abs(a - b) <= _turn_tol(n), (n, a, b)
    # linear decay: 4 tau_b / k per cycle
    decay = np.abs(got[:-3:2, 0]) - np.abs(got[2:-1:2, 0])
    assert np.allclose(decay, 4.0 * BAND, rtol=0.0, atol=2 * _turn_tol(len(got)))
    # the undamped half period
    half = np.polyfit(np.arange(10), got[:10, 1], 1)[0]
    assert abs(half / (math.pi / W) - 1.0) <= HALF_PERIOD_RTOL, half
    # stopped for good: from the last turning time on the rate is zero to the bit and the
    # angle stays in the dead band, held by a bearing torque within its limit
    stop = np.searchsorted(t, got[-1, 1]) + 1
    assert np.all(w[stop:] == 0.0) and np.all(th[stop:] == th[stop])
    assert abs(th[-1]) <= BAND
    assert np.all(r.data["wheel/bearing/turning"][stop:] == 0.0)
    assert np.all(np.abs(r.data["wheel/bearing/torque"]) <= TAU_B * (1.0 + 1e-12))


def test_bearing_work_is_tau_b_times_the_angle_turned_and_the_audit_closes(oscillator):
    """The bearing's work -tau_b int |theta'| dt, against tau_b times the path between the
    exact turning points (the audit's trapezoidal sum of the power; the path is exact to
    the turning points' error), and the audit closes with it."""
    r = oscillator
    ex_th, _ = exact.coulomb_turning_points(J_EFF, K, TAU_B, W0)
    path = abs(ex_th[0]) + np.abs(np.diff(ex_th)).sum()
    work = r.data["audit/work/bearing"][-1]
    # 12 turning points, each within _turn_tol: the path's error at most twice their sum
    tol = 2.0 * TAU_B * sum(_turn_tol(n) for n in range(1, 13))
    assert abs(work + TAU_B * path) <= tol, (work, -TAU_B * path)
    # nearly all of the start's kinetic energy went into the bearing
    assert abs(work) > 0.99 * 0.5 * J * W0**2
    assert r.summary["audit_passed"]


# --------------------------------------------------------------------------- the loop

LOOP = ["mesh.elements_per_span=4", 'output.fields="spans"', "output.every=10"]


def _loop(*sets):
    return run(config.load("data/paper.toml", [*LOOP, *sets]))


@pytest.fixture(scope="module")
def loop_runs():
    return {
        "ref": _loop(),
        "W1": _loop("towing_wheel.bearing_friction=20.0"),
        "W2": _loop("guide_wheel.bearing_friction=20.0"),
        "W2_unknown": _loop("guide_wheel.bearing_friction=20.0", "drive.feedforward_bearing=0"),
    }


def test_drive_wheel_bearing_known_to_the_feedforward_is_the_frictionless_run(loop_runs):
    """tau_b on W1 and in its feed-forward: from t = 0+ the drive adds tau_b, the wheel
    turns at once, and while it turns the bearing takes exactly what was added: every
    state is the frictionless run's but for round-off (measured 5e-14 m of 8 m)."""
    ref, fr = loop_runs["ref"], loop_runs["W1"]
    assert np.allclose(fr.data["vehicle/position"], ref.data["vehicle/position"], atol=1e-11)
    assert fr.summary["audit_passed"]


def test_guide_wheel_bearing_known_to_the_feedforward(loop_runs):
    """tau_b on W2, its tau_b r1/r2 in the feed-forward: the distance is the frictionless
    run's to 1.1e-3 (9.06 mm of 8.005 m).  That remainder is not the scheme's: it is 9.06,
    9.09 and 9.08 mm at (dt, N) = (1 ms, 4), (0.5 ms, 4), (1 ms, 8).  It is the elastic
    loop's start: W2 is held until the cable's tension difference across it reaches
    tau_b / r2, while the rigid loop (which the feed-forward inverts) would turn at once, so
    the loop gains momentum in the wind-up and then cruises 1.4e-3 m/s faster.  Bound: 1.5
    times the measured, 0.2 % of the distance."""
    ref, fr = loop_runs["ref"], loop_runs["W2"]
    dx = fr.data["vehicle/position"][-1] - ref.data["vehicle/position"][-1]
    assert abs(dx) <= 1.5 * 9.1e-3, dx
    assert fr.summary["audit_passed"]
    work = fr.data["audit/work/bearing"][-1]
    # W2 turns through about the vehicle's distance over r2 (the lower run's travel)
    assert work == pytest.approx(-20.0 * 8.0 / 0.35, rel=0.01)


def test_guide_wheel_bearing_unknown_to_the_feedforward_falls_short_as_the_rigid_loop(
    loop_runs,
):
    """Without the bearing in the feed-forward the loop falls short by what the rigid loop
    m_eff v' = T/r1 - c_d v|v| - (tau_b/r2) sign v gives against the same T without it
    (studies.exact.bearing.rigid_loop_distance): -0.5963 m; the FE loop's -0.5890 m, 1.2 %
    less, converged in dt and N to 2e-5 m (the elastic start of the test above: W2 is held
    in the wind-up, in both runs).  Bound: 2 % of the shortfall."""
    ref, fr = loop_runs["ref"], loop_runs["W2_unknown"]
    model = CableModel(config.load("data/paper.toml", LOOP))
    law = next(iter(model.torque.values()))

    def force(t):
        return law(t) / law.radius

    args = (law.effective_mass, law.drag_coefficient)
    x0 = exact.rigid_loop_distance(*args, 0.0, force, 6.0, dt=1e-3)
    x1 = exact.rigid_loop_distance(*args, 20.0 / 0.35, force, 6.0, dt=1e-3)
    dx = fr.data["vehicle/position"][-1] - ref.data["vehicle/position"][-1]
    assert dx == pytest.approx(x1 - x0, rel=0.02), (dx, x1 - x0)
    assert fr.summary["audit_passed"]


# --------------------------------------------------------------------------- bad input


def _custom(body_extra: str, kind: str = "pulley") -> str:
    return OSCILLATOR.replace(f"bearing_friction = {TAU_B}\n", "").replace(
        '[[bodies]]\nname = "right"\nkind = "anchor"\n',
        f'[[bodies]]\nname = "right"\nkind = "anchor"\n{body_extra}\n',
    )


@pytest.mark.parametrize(
    ("text", "sets", "key"),
    [
        ("paper", ["guide_wheel.bearing_friction=-1.0"],
         "guide_wheel.bearing_friction = -1.0: must be >= 0"),
        ("paper", ["towing_wheel.bearing_friction=1.0", "system.model=paper"],
         "towing_wheel.bearing_friction = 1.0: must be 0 unless system.model = 'fe'"),
        ("paper", ["guide_wheel.bearing_friction=1.0", 'cable.kinematics="planar"'],
         "guide_wheel.bearing_friction = 1.0: must be 0 unless"),
        ("paper", ["drive.feedforward_bearing=-2.0"],
         "drive.feedforward_bearing = -2.0: must be >= 0"),
        ("paper", ["drive.feedforward_bearing=2.0", 'load.torque="none"'],
         'drive.feedforward_bearing = 2.0: must be "model"'),
        ("paper", ["guide_wheel.bearing_friction=1.0", 'drive.shaper="zv"'],
         "guide_wheel.bearing_friction = 1.0: must be 0 with drive.shaper_frequency = []"),
        ("paper", ["drive.feedforward_bearing=2.0", "system.model=paper"],
         'drive.feedforward_bearing = 2.0: must be "model" (its default) with system.model'),
        (_custom("bearing_friction = 1.0"), [], "bodies[2].bearing_friction = 1.0: must be 0"),
        (OSCILLATOR.replace(f"bearing_friction = {TAU_B}", "bearing_friction = -3.0"), [],
         "bodies[1].bearing_friction = -3.0: must be >= 0"),
    ],
)  # fmt: skip
def test_bad_bearing_input(text, sets, key):
    with pytest.raises(ValueError) as exc:
        if text == "paper":
            config.load("data/paper.toml", sets)
        else:
            config.loads(text, sets)
    assert str(exc.value).startswith(key), exc.value


def test_bearing_on_a_point_mass_is_refused():
    text = OSCILLATOR.replace(
        '[[bodies]]\nname = "right"\nkind = "anchor"\n',
        '[[bodies]]\nname = "right"\nkind = "mass"\nmass = 1.0\nbearing_friction = 1.0\n',
    )
    with pytest.raises(
        ValueError, match=r"bodies\[2\]\.bearing_friction = 1.0: must be 0: a point"
    ):
        config.loads(text)


def test_bearing_on_a_wheel_with_a_prescribed_speed_is_refused():
    """The speed law would hold the wheel, not the bearing: refused, naming the key."""
    from studies.simulation import Simulation

    sim = Simulation(config.loads(OSCILLATOR))
    with pytest.raises(ValueError) as exc:
        sim.prescribe("wheel", speed=1.0)
    assert str(exc.value).startswith("bearing_friction of 'wheel' = 20.0: must be 0"), exc.value


def test_bearings_beside_the_drive_wheels_friction_keep_the_audit():
    """Both wheels' bearings and the cable sliding on W1 (mu = 0.15): each term has its own
    column, the audit closes, and the bearings' work is -sum tau_b times the angle each
    wheel turned, sum |d theta| over the steps (W1 turns back while the cable slides in the
    stop).  The audit's trapezoidal sum of the power against the integrator's angles differs
    by O(dt^2) per step and at each reversal by the part of a step turned the other way:
    measured 2.5e-9 of the work; bound 1e-7."""
    r = _loop(
        "output.every=1",
        "drive.friction=0.15",
        "guide_wheel.bearing_friction=20.0",
        "towing_wheel.bearing_friction=5.0",
    )
    assert r.summary["audit_passed"]
    assert r.data["W1/traction/sliding"].any()
    path = sum(
        tau * np.abs(np.diff(r.data[f"{w}/angle"])).sum() for w, tau in (("W1", 5.0), ("W2", 20.0))
    )
    assert r.data["audit/work/bearing"][-1] == pytest.approx(-path, rel=1e-7)
