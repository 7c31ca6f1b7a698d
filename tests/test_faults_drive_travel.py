"""Fault suite: the drive's PI design judged over the whole travel, not at one position
(issue 24, "Drive designs over the whole travel"; docs/control.md, docs/reliability.md).

The study analysed the closed loop with the vehicle 5 m from W2 only; the critical gain
falls along the travel, so gains labelled stable there go unstable further on.
"""

from __future__ import annotations

import numpy as np
import pytest

from fem import config as config_mod
from studies import control as sc
from studies.run import run as run_one

# the issue's table (8-DOF model, ki = kp / 2): vehicle position m -> critical kp
ISSUE_CRITICAL = {3.0: 4012.0, 5.0: 3604.0, 7.0: 3197.0, 11.0: 2408.0, 15.0: 1716.0, 20.0: 1161.0}


@pytest.fixture(scope="module")
def cc():
    return sc.ControlConfig.quick(progress=False, workers=1)


@pytest.fixture(scope="module")
def travel(cc):
    """The 8-DOF model along the travel, the study's default grid (37 positions)."""
    return sc.travel_analysis(cc, "paper", sc.travel_positions(cc))


def test_the_analysed_positions_span_the_cruise_of_the_longest_runs(cc, tmp_path):
    """From where the cruise starts at the slowest checked speed (1 m/s: the 2 s ramp
    covers V t_r / 2 = 1 m from vehicle_start = 1 m) to where it ends (a ramp short of
    W1's rim, 40 - 0.4 m), at least 11 positions."""
    x = sc.travel_positions(cc)
    assert len(x) >= 11
    assert x[0] == pytest.approx(1.0 + 1.0, rel=1e-12)
    assert x[-1] == pytest.approx(40.0 - 0.4 - 1.0, rel=1e-12)
    with pytest.raises(ValueError, match="travel_points"):
        sc.ControlConfig(travel_points=10)
    with pytest.raises(ValueError, match="design_margin"):
        sc.ControlConfig(design_margin=1.0)
    # 38.6 m of room after two 2 s ramps: at most 19.3 m/s, refused before anything runs
    with pytest.raises(ValueError, match="check_speeds: 20 m/s has no cruise"):
        sc.run(sc.ControlConfig.quick(check_speeds=(20.0,), out=str(tmp_path / "c.h5")))
    assert not (tmp_path / "c.h5").exists()


def test_critical_kp_falls_along_the_travel_as_the_issue_measured(cc):
    """The critical kp at the issue's positions: 4012 at 3 m down to 1161 at 20 m (the
    issue's own computation, rounded to 1 N m s/m), with both models (the continuum model
    within 1.5 % of the 8-DOF one, as the issue says of it)."""
    xs = list(ISSUE_CRITICAL)
    ta = sc.travel_analysis(cc, "paper", xs, refine=False)
    # the issue quotes whole N m s/m: 0.5 / 1161 = 4e-4 of rounding
    np.testing.assert_allclose(ta.critical_kp, list(ISSUE_CRITICAL.values()), rtol=1e-3)
    assert np.all(np.diff(ta.critical_kp) < 0.0)
    fe = sc.travel_analysis(
        sc.ControlConfig.quick(elements_per_span=8), "fe", [3.0, 20.0], refine=False
    )
    # N = 8 elements per span against the 8-DOF lumped spans: measured 0.15 % and 1.0 %
    np.testing.assert_allclose(fe.critical_kp, ta.critical_kp[[0, -1]], rtol=0.015)


def test_a_time_simulation_far_down_the_tank_decays_below_and_grows_above_the_critical_kp(
    cc, travel
):
    """Independent of the eigenvalues: the 8-DOF loop run through 20 .. 28 m (18 m start,
    2 s ramp, 4 s cruise at 2 m/s), with kp below the least and above the largest critical
    kp the analysis finds there; the vehicle-speed deviation decays in the first run and
    grows in the second over the last two seconds of the cruise."""
    x, kc = travel.position, travel.critical_kp
    near = (x >= 20.0) & (x <= 28.5)
    peaks = {}
    for name, kp in (("below", 0.75 * kc[near].min()), ("above", 1.1 * kc[near].max())):
        kp = float(kp)
        sets = [
            *sc._base_sets(cc),
            *sc._profile_sets(2.0, 2.0, 4.0),
            'drive.controller="pi"',
            'drive.measure="vehicle"',
            f"drive.kp={kp!r}",
            f"drive.ki={kp / 2!r}",
            "tank.vehicle_start=18.0",
        ]
        r = run_one(config_mod.load(cc.base, sets))
        t, v = r.time, r.data["vehicle/velocity"]
        peaks[name] = [np.abs(v[(t >= a) & (t < a + 1.0)] - 2.0).max() for a in (2, 3, 4, 5)]
    lo, hi = peaks["below"], peaks["above"]
    # measured: 0.035 -> 0.0023 m/s below; 0.030 -> 0.043 -> 0.045 above
    assert lo[3] < lo[0] / 5 and lo[3] < lo[2] < lo[1]
    assert hi[3] > hi[1] and hi[2] > hi[1]


def test_gain_map_cell_stable_at_5_m_is_unstable_over_the_travel(cc, travel):
    """kp = 3500, ki = 1750: stable at the cruise position 5 m (the map's old judgement),
    unstable over the travel, worst where the critical kp is least (about 22 m); a cell
    below the least critical kp (kp = 500) is stable everywhere."""
    c2 = sc.ControlConfig.quick(gain_kp=(500.0, 3500.0), gain_ki=(250.0, 1750.0))
    # every other position (19, 2 m apart): the judgement, not the grid, is under test
    lins, x = travel.lins[::2], travel.position[::2]
    G, W, crit, _, (_, _, Gf) = sc.gain_stability_travel(c2, lins, x)
    # judged at the weak points only (the study's way): the same cells, crit and fine grid
    Gw, Ww, critw, _, (_, _, Gfw) = sc.gain_stability_travel(c2, lins, x, travel.critical_kp[::2])
    np.testing.assert_array_equal(Gw, G)
    np.testing.assert_array_equal(Ww, W)
    assert critw == crit
    np.testing.assert_array_equal(Gfw, Gf)
    cruise, x_c = sc._gain_stability(c2)
    assert x_c == pytest.approx(5.0, rel=1e-12)
    assert cruise[1, 1] < 0.0 < G[1, 1]
    assert 15.0 < W[1, 1] < 30.0
    assert G[0, 0] < 0.0
    # the worst position's growth against the loop built there afresh
    lin = sc.linearisation_at(c2, "paper", float(W[1, 1]))
    assert sc.growth_rate(lin, 3500.0, 1750.0) == pytest.approx(G[1, 1], rel=1e-9)
    # the map's critical kp is now the least over the travel, not 5 m's 3604
    assert crit[0.5] == pytest.approx(travel.critical_kp[::2].min(), rel=1e-6)


def test_the_fixed_design_holds_its_margin_and_the_longest_cruise(cc, travel):
    """The recommended fixed PI: the least critical kp over the travel over a gain margin
    of 2; at twice its gains the loop is still stable at 150 positions between the
    analysis's own (a refined minimum, not a grid's); over the longest cruise the tank
    allows at 2 m/s its ripple after the first quarter (where the 2 s ramp's vibration
    dies out) meets the study's 0.3 % target and the tension stays near the pretension,
    while today's kp = 2500 grows quarter by quarter."""
    kp, ki = sc.fixed_design([travel], cc.design_margin)
    assert ki == kp / 2 and 2.0 * kp <= travel.min_kp < 2.0 * (kp + 10.0)
    assert 1000.0 < travel.min_kp < 1143.0  # below the grid's 20.3 m point
    lo, hi = sc.travel_span(cc)
    for s in np.linspace(lo, hi, 150)[1:-1]:
        lin = sc.linearisation_at(cc, "paper", float(s))
        assert sc.growth_rate(lin, 2.0 * kp * 0.999, 2.0 * ki * 0.999) < 0.0, s
    rec = sc.quarter_metrics(cc.base, sc.check_sets(cc, (kp, ki), 2.0))
    today = sc.quarter_metrics(cc.base, sc.check_sets(cc, (2500.0, 1250.0), 2.0))
    assert rec["status"] == today["status"] == "ok"
    # the cruise ends a ramp short of W1's rim, less the 1 mm and the step it is cut to
    assert rec["edges"][0] == pytest.approx(3.0, abs=1e-9)
    assert rec["edges"][-1] == pytest.approx(37.6, abs=3e-3)
    assert np.all(rec["ripple"][1:] < sc.TARGETS["ripple"])
    # pretension 3500 N; the cruise adds the drag's 62 N and the vibration's share
    assert np.all(rec["peak_tension"] < 1.05 * 3500.0)
    assert np.all(np.diff(today["ripple"]) > 0.0) and today["ripple"][-1] > 1.0
    assert today["peak_tension"][-1] > 10 * rec["peak_tension"][-1]
