"""Issue 24: the gain-scheduled PI/PID (``[drive.schedule]``) and the torque and rate limits
of the feed-forward without a controller (fem/drive.py, docs/theory.md 6.5).

The references are independent of the code under test: a hand interpolation, the fixed-gain
run, the linearised loop's eigenvalues, a fine-grid rate limiter written here in NumPy.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from fem import config
from fem import drive as drv
from fem.linearise import critical_gain, linearise, rigid_velocity
from fem.paper_model import PaperModel
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
PI = ('drive.controller="pi"',)


def paper_cfg(*sets: str) -> config.Config:
    return config.load(PAPER, ['system.model="paper"', "output.every=1", *sets])


def schedule_sets(position, kp, ki, kd=None) -> list[str]:
    out = [
        f"drive.schedule.position={list(map(float, position))}",
        f"drive.schedule.kp={list(map(float, kp))}",
        f"drive.schedule.ki={list(map(float, ki))}",
    ]
    return out + ([f"drive.schedule.kd={list(map(float, kd))}"] if kd is not None else [])


# ------------------------------------------------------------------- the schedule


def test_a_constant_schedule_gives_the_fixed_gains_bit_for_bit():
    fixed = run(paper_cfg(*PI, "drive.kp=2000.0", "drive.ki=1000.0", "solver.t_end=0.5"))
    sched = run(
        paper_cfg(*PI, *schedule_sets([0.5, 39.0], [2000, 2000], [1000, 1000]), "solver.t_end=0.5")
    )
    assert set(sched.data) - set(fixed.data) == {"drive/kp"}
    for k, v in fixed.data.items():
        np.testing.assert_array_equal(sched.data[k], v, err_msg=k)  # the same operations
    assert np.all(sched.data["drive/kp"] == 2000.0)


def test_the_gains_are_interpolated_linearly_and_held_beyond_the_ends():
    pos, kp, ki = (
        [1.0, 5.0, 21.0, 40.0],
        [4000.0, 3000.0, 1000.0, 2000.0],
        [0.0, 100.0, 900.0, 50.0],
    )
    cfg = paper_cfg(*PI, *schedule_sets(pos, kp, ki), "solver.t_end=0.1")
    d = PaperModel(cfg).drive
    # by hand: 13 m is halfway from 5 to 21 m; 30.5 m is half way from 21 to 40
    for x, want in (
        (0.0, (4000.0, 0.0)),
        (1.0, (4000.0, 0.0)),
        (3.0, (3500.0, 50.0)),
        (13.0, (2000.0, 500.0)),
        (30.5, (1500.0, 475.0)),
        (45.0, (2000.0, 50.0)),
    ):
        g = d.gains(x)
        assert g[:2] == pytest.approx(want, rel=1e-15, abs=1e-12), x  # round-off of one lerp
        assert g[2] == 0.0
    # the linearisation at the built position takes the schedule's gains there
    assert d.gains() == d.gains(cfg.tank.vehicle_start)
    Ac, Bc, Cc, Dc = d.controller_matrices()
    assert Cc[0, 0] == d.gains()[1] and Dc[0, 0] == -d.gains()[0]


def test_a_run_samples_the_gains_at_the_vehicle_position():
    pos, kp, ki = [1.0, 1.5, 3.0], [3000.0, 1000.0, 2000.0], [1500.0, 500.0, 1000.0]
    res = run(paper_cfg(*PI, *schedule_sets(pos, kp, ki), "solver.t_end=2.0"))
    x = 1.0 + res.data["vehicle/position"]  # tank.vehicle_start = 1 m
    assert x[-1] > 2.5  # the run crosses the schedule's points
    # each record's gain is the sample's at that step's position (every step a sample)
    np.testing.assert_allclose(res.data["drive/kp"], np.interp(x, pos, kp), rtol=1e-12)


def _lin(position: float, *sets: str):
    """The 8-DOF loop with PI on the vehicle speed, linearised with the vehicle at
    ``position`` (m from W2) in steady motion at 2 m/s (as studies.control does)."""
    cfg = paper_cfg(*PI, f"tank.vehicle_start={float(position)!r}", "solver.t_end=0.01", *sets)
    m = PaperModel(cfg)
    return linearise(m, None, rigid_velocity(m, 2.0))


def _growth(lin) -> float:
    lam = lin.eigenvalues()
    return float(lam[np.abs(lam) > 1e-6].real.max())  # the rigid rotation's zero left out


def test_a_schedule_is_stable_where_the_first_positions_critical_gain_is_not():
    """Two methods: the linearised loop's eigenvalues at positions along the cruise, and
    the ripple's growth in time simulation over that cruise (measured: the fixed gain's
    largest real part 0 at 3 m, +1.45 1/s at 15 m, its ripple 1.33 % in the second quarter
    and 26.4 % in the fourth; the schedule's -0.51 1/s or less, 0.385 % then 0.028 %)."""
    xs = np.linspace(3.0, 15.0, 5)  # the cruise of a 2 m/s, 6 s hold from 1 m: 3 to 15 m
    kc = [critical_gain(_lin(x, "drive.kp=1000.0", "drive.ki=500.0"), 0.5)[0] for x in xs]
    assert kc[0] == pytest.approx(4012.0, rel=2e-3)  # the table at 3 m
    assert kc[-1] < 0.5 * kc[0]  # the loop weakens along the travel
    fixed = (f"drive.kp={float(kc[0])!r}", f"drive.ki={float(0.5 * kc[0])!r}")
    # half the critical kp at each position, held 0.5 m beyond the ends (the linearisation
    # at 15 m is built a few steps into a run, which the schedule must cover)
    kh = np.divide([kc[0], *kc, kc[-1]], 2.0)
    sched = schedule_sets([2.5, *xs, 15.5], kh, kh / 2.0)
    # method 1: the linearised loop, built at each position (the schedule's gains there)
    g_fixed = [_growth(_lin(x, *fixed)) for x in xs]
    g_sched = [_growth(_lin(x, *sched)) for x in xs]
    assert max(g_fixed) > 0.01  # unstable over the later travel
    assert max(g_sched) < 0.0
    # method 2: the long cruise; ripple per quarter of the cruise's travel
    long = ("load.speed=2.0", "load.ramp_time=2.0", "load.hold_time=6.0", "solver.t_end=8.0")

    def quarters(sets):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the unstable run's compression: expected
            res = run(paper_cfg(*PI, *long, *sets, "output.every=5"))
        t, v = res.time, res.data["vehicle/velocity"]
        x = 1.0 + res.data["vehicle/position"]
        edges = np.linspace(3.0, 15.0, 5)
        cruise = (t >= 2.0) & (t <= 8.0)
        return [np.ptp(v[cruise & (x >= edges[q]) & (x <= edges[q + 1])]) / 2.0 for q in range(4)]

    rf, rs = quarters(fixed), quarters(sched)
    assert rf[3] > 5.0 * rf[1]  # the fixed gain's ripple grows along the travel
    assert rs[3] < rs[1]  # the schedule's decays
    assert rs[3] < 0.01 * rf[3]


# ------------------------------------------------------- the limited feed-forward


def _fine_limiter(model_drive, t_end, lim, rate, h=1e-5):
    """A discrete rate limiter of the clamped feed-forward on a grid of h (independent of
    fem.drive.limited_segments): y_k+1 = y_k + clip(u(t_k+1) - y_k, +-rate h)."""
    ts = np.arange(int(round(t_end / h)) + 1) * h
    u = np.clip([model_drive.feedforward(t) for t in ts], -lim, lim)
    y = np.empty_like(u)
    y[0] = u[0]
    for k in range(len(ts) - 1):
        y[k + 1] = y[k] + min(max(u[k + 1] - y[k], -rate * h), rate * h)
    return ts, y


def test_a_limited_feedforward_stays_within_its_limits_and_the_audit_closes():
    lim, rate = 600.0, 800.0  # the paper's feed-forward peaks at 1014 N m, rises at 1580 N m/s
    sets = (f"drive.torque_limit={lim}", f"drive.torque_rate_limit={rate}", "solver.t_end=6.0")
    res = run(paper_cfg(*sets))
    T, sat = res.data["W1/torque"], res.data["drive/saturation"]
    np.testing.assert_array_equal(T, res.data["drive/torque_command"])
    assert np.abs(T).max() <= lim  # clamped: exact
    # the rate over a step: a tracking segment is checked on a grid of dt / 8, between
    # whose points the feed-forward's rate may exceed the limit by its curvature times
    # dt / 8 (1e-3 of the rate here)
    assert np.abs(np.diff(T)).max() <= rate * 1e-3 * (1.0 + 1e-3)
    dem = res.data["drive/torque_demand"]
    assert np.all(sat[np.abs(dem) > lim] != 0)  # held by a limit (on a ramp: the rate's)
    np.testing.assert_array_equal(np.abs(T[sat == drv.SAT_LIMIT]), lim)
    np.testing.assert_array_equal(T[sat == 0], dem[sat == 0])  # free: the feed-forward
    assert np.any(sat == drv.SAT_RATE) and np.any(sat == drv.SAT_LIMIT) and np.any(sat == 0)
    # against the fine-grid limiter: a ramp starts up to dt / 8 early (rate dt / 8 N m),
    # the reference's own grid adds rate h
    m = PaperModel(paper_cfg(*sets))
    ts, y = _fine_limiter(m.drive, 6.0, lim, rate)
    np.testing.assert_allclose(T, np.interp(res.time, ts, y), rtol=0, atol=rate * 1.3e-4)
    s = res.summary
    assert s["audit_passed"] == 1 and abs(s["audit_relative"]) < 1e-4
    # the feed-forward starts at 1580 N m/s (the ramp's jerk): rate-limited from t = 0, and
    # again in the ramp down (from 4 s to the end)
    assert s["saturated_steps"] > 0 and s["first_saturation_time"] == 0.0
    assert 4.0 < s["last_saturation_time"] <= 6.0  # the ramp down ends at 1580 N m/s too
    # the drive that was not delivered: the vehicle ends short of the plain run's distance
    plain = run(paper_cfg("solver.t_end=6.0"))
    assert s["final_displacement"] < plain.summary["final_displacement"]


def test_limits_that_never_bind_leave_the_feedforward_bit_for_bit():
    plain = run(paper_cfg("solver.t_end=3.0"))
    res = run(
        paper_cfg("drive.torque_limit=5000.0", "drive.torque_rate_limit=1e5", "solver.t_end=3.0")
    )
    for k, v in plain.data.items():
        np.testing.assert_array_equal(res.data[k], v, err_msg=k)
    assert res.summary["saturated_steps"] == 0


def test_a_shaped_feedforward_is_limited_too():
    res = run(
        paper_cfg(
            'drive.shaper="zv"', "drive.shaper_frequency=[0.625]", "drive.shaper_damping=[0.39]",
            "drive.torque_limit=1000.0", "solver.t_end=3.0",
        )
    )  # fmt: skip
    T = res.data["W1/torque"]
    assert np.abs(T).max() <= 1000.0
    assert np.abs(res.data["drive/torque_demand"]).max() > 1200.0  # ZV's 1413 N m, capped
    assert res.summary["saturated_time"] > 0.0 and res.summary["audit_passed"] == 1


# ---------------------------------------------------------------- bad input


def _err(*sets: str) -> str:
    with pytest.raises(ValueError) as e:
        paper_cfg(*sets)
    return str(e.value)


@pytest.mark.parametrize(
    ("sets", "words"),
    [
        (schedule_sets([1, 30, 20, 40], [1, 1, 1, 1], [1, 1, 1, 1]), "strictly increasing"),
        (schedule_sets([1, 20, 20, 40], [1, 1, 1, 1], [1, 1, 1, 1]), "no position twice"),
        (schedule_sets([1], [1], [1]), "at least 2"),
        (schedule_sets([5, 40], [1, 1], [1, 1]), "covers the vehicle's cruise, 3 to 7 m"),
        (schedule_sets([0.5, 6], [1, 1], [1, 1]), "covers the vehicle's cruise, 3 to 7 m"),
    ],
)
def test_bad_schedule_positions_are_refused_naming_the_key(sets, words):
    msg = _err(*PI, *sets)
    assert msg.startswith("drive.schedule.position = ") and words in msg


@pytest.mark.parametrize(
    ("sets", "key", "words"),
    [
        (schedule_sets([1, 40], [-1, 1], [1, 1]), "drive.schedule.kp", "gains >= 0"),
        (schedule_sets([1, 40], [1, 1], [1, math.nan]), "drive.schedule.ki", "finite"),
        (schedule_sets([1, 40], [1, 1, 1], [1, 1]), "drive.schedule.kp", "2 gains"),
        (schedule_sets([1, 40], [1, 1], [1]), "drive.schedule.ki", "2 gains"),
        (schedule_sets([1, 40], [1, 1], [1, 1], [1, 1]), "drive.schedule.kd", "'pi'"),
        ([*schedule_sets([1, 40], [1, 1], [1, 1]), "drive.kp=5.0"], "drive.kp", "schedule"),
        (schedule_sets([1, 40], [0, 0], [0, 0]), "drive.schedule.kp", "> 0"),
    ],
)
def test_bad_schedule_gains_are_refused_naming_the_key(sets, key, words):
    msg = _err(*PI, *sets)
    assert msg.startswith(key + " = ") and words in msg


def test_a_schedule_without_a_controller_is_refused():
    msg = _err(*schedule_sets([1, 40], [1, 1], [1, 1]))
    assert msg.startswith("drive.schedule.position = ") and "drive.controller" in msg


def test_a_torque_limit_below_the_cruise_drag_torque_is_refused():
    # no static friction in the model: the least torque that holds the cruise is the
    # drag's, r c V^2 = 0.4 m x 15.4 N s^2/m^2 x (2 m/s)^2 = 24.64 N m
    with pytest.raises(ValueError, match=r"drive.torque_limit = 20.0: must be at least 24.64 N m"):
        PaperModel(paper_cfg("drive.torque_limit=20.0"))
    PaperModel(paper_cfg("drive.torque_limit=24.7"))  # above it: accepted


@pytest.mark.parametrize(
    ("sets", "words"),
    [
        (["drive.torque_limit=20.0"], "holds the cruise's drag"),
        ([*PI, *schedule_sets([5, 40], [1, 1], [1, 1])], "covers the vehicle's cruise"),
        (schedule_sets([1, 40], [1, 1], [1, 1]), "unless drive.controller is"),
    ],
)
def test_bad_drive_input_is_one_line_exit_2_and_nothing_written(sets, words, tmp_path, capsys):
    from studies import run as run_mod

    out = tmp_path / "r.h5"
    argv = ["--out", str(out), "--quiet", '--set=system.model="paper"']
    assert run_mod.main([*argv, *[f"--set={s}" for s in sets]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: drive.") and err.count("\n") == 1 and words in err
    assert "Traceback" not in err and not out.exists()


def test_the_schedule_round_trips_through_toml():
    cfg = paper_cfg(*PI, *schedule_sets([1, 40], [3000, 1000], [1500, 500]))
    back = config.loads(config.to_toml(cfg))
    assert back == cfg and back.drive.schedule.kp == (3000.0, 1000.0)


# ------------------------------------------------------- the study's scheduled design


@pytest.mark.slow  # 37 critical gains and 150 eigenvalue problems: 18 s on the shared machine
def test_the_studys_schedule_keeps_its_margin_between_the_analysed_positions():
    """studies.control's schedule (the 8-DOF model's 37 positions): at twice its gains the
    linearised loop is still stable at 150 positions between the analysis's own, where the
    gain is interpolated; it is nowhere below the fixed design and four times it near W2.
    Before the neighbours' least was taken, the margin fell to 1.88 at 38.1 m."""
    from studies import control as sc

    cc = sc.ControlConfig.quick(progress=False, workers=1)
    ta = sc.travel_analysis(cc, "paper", sc.travel_positions(cc))
    sch = sc.schedule_design([ta], cc.design_margin)
    kp_fixed, _ = sc.fixed_design([ta], cc.design_margin)
    assert sch.margin >= cc.design_margin
    assert np.all(sch.kp >= kp_fixed) and sch.kp[0] > 3.5 * kp_fixed
    np.testing.assert_array_equal(sch.ki, sch.kp / 2.0)
    lo, hi = sc.travel_span(cc)
    for s in np.linspace(lo, hi, 150):
        lin = sc.linearisation_at(cc, "paper", float(s))
        kp, ki = sch.at(s)
        # 0.999: the margin is 2 to the rounding of the gains down to 10 N m s/m
        assert sc.growth_rate(lin, 2.0 * 0.999 * kp, 2.0 * 0.999 * ki) < 0.0, s


def test_the_recommendation_is_the_design_with_the_lower_worst_ripple():
    from studies import control as sc

    cc = sc.ControlConfig.quick(check_speeds=(1.0, 2.0), progress=False, workers=1)
    res = sc.ControlResult(config=cc)

    def m(*rip):
        return {"status": "ok", "ripple": np.array(rip)}

    res.checks = {
        ("fixed", 1.0): m(0.03, 1e-4, 1e-5, 1e-6),
        ("fixed", 2.0): m(0.02, 1e-4, 1e-5, 1e-6),
        ("schedule", 1.0): m(0.01, 1e-3, 1e-3, 1e-3),
        ("schedule", 2.0): m(0.02, 1e-3, 1e-3, 1e-3),
    }
    assert sc.recommend(res) == "schedule"  # worst 0.02 against 0.03
    res.checks[("schedule", 2.0)] = m(0.03, 0.0, 0.0, 0.0)
    assert sc.recommend(res) == "fixed"  # a tie: the fixed design
    res.checks[("schedule", 2.0)] = {"status": "failed: NewtonError"}
    res.checks[("fixed", 1.0)] = m(0.5, 0.5, 0.5, 0.5)
    assert sc.recommend(res) == "fixed"  # a schedule whose run failed is not recommended


def test_a_custom_systems_schedule_follows_its_measured_body_from_its_start():
    """The elevator example (a car on a drive sheave): the gains follow the car's
    displacement from its start (drive.vehicle = "car"), as its position channel records."""
    pos, kp = [0.0, 0.5, 2.0], [3000.0, 1000.0, 2000.0]
    cfg = config.load(
        ROOT / "data" / "examples" / "elevator.toml",
        [*PI, 'drive.vehicle="car"', *schedule_sets(pos, kp, np.divide(kp, 2.0)),
         "mesh.elements_per_span=4", "solver.t_end=2.5", "output.every=1"],
    )  # fmt: skip
    res = run(cfg)
    x = res.data["car/position"]
    assert x[-1] > 1.0  # it crosses the schedule's middle point
    np.testing.assert_allclose(res.data["drive/kp"], np.interp(x, pos, kp), rtol=1e-12)


def test_a_schedule_with_a_shaper_from_the_eigen_analysis_linearises_at_the_cruise_point():
    """The shaper's modes come from the loop linearised halfway through the cruise
    (fem.linearise.cruise_config), a run cut to one ramp from there: with a ramp longer than
    the hold, that run's end lies past the cruise the schedule covers.  The derived config
    takes the schedule's gains at that point, fixed, instead of refusing the schedule."""
    from fem.linearise import cruise_config

    sets = [*PI, *schedule_sets([3.0, 5.0], [2000.0, 1000.0], [1000.0, 500.0]),
            "load.hold_time=1.0", "solver.t_end=5.0", 'drive.shaper="zv"']  # fmt: skip
    cfg = paper_cfg(*sets)
    c2 = cruise_config(cfg)
    # halfway: 1 m + 2 m/s x (1 s + 0.5 s) = 4 m, halfway between the schedule's points
    assert c2.tank.vehicle_start == pytest.approx(4.0)
    assert not c2.drive.schedule.active
    assert (c2.drive.kp, c2.drive.ki) == pytest.approx((1500.0, 750.0), rel=1e-12)
    assert PaperModel(cfg).drive.shaper is not None  # built: its modes found
