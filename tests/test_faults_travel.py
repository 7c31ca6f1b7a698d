"""Fault suite: a run whose vehicle would reach the towing wheel, and a planar loop that
does not close, are refused up front with the right advice (issue 22, item 7;
docs/reliability.md).
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fem import config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
BELT = ROOT / "data" / "examples" / "planar_belt.toml"


# ------------------------------------------------------------------- the vehicle's travel


def test_the_reference_travel_is_the_profiles_and_the_8dof_runs():
    """The profile's distance: V (ramp + hold) at the end, V tr / 2 after the ramp; the
    8-DOF model's validation run covers it (8.0049 m against 8 m: README, 0.1 %)."""
    assert config.reference_travel(6.0, 2.0, 2.0, 2.0) == pytest.approx(8.0, rel=1e-15)
    assert config.reference_travel(2.0, 2.0, 2.0, 2.0) == pytest.approx(2.0, rel=1e-15)
    assert config.reference_travel(3.0, 2.0, 2.0, 2.0) == pytest.approx(4.0, rel=1e-15)
    assert config.reference_travel(1.0, 2.0, 2.0, 2.0) == pytest.approx(1.0 - 2 / math.pi)
    from studies.run import run

    res = run(config.load(PAPER, ["system.model=paper", "output.every=100"]))
    x = res.data["vehicle/position"]
    # the feed-forward carries the loop along the profile; the elastic loop lags by the
    # stretch of its spans (mm), a tenth of a percent of the travel at most
    assert x[-1] - x[0] == pytest.approx(8.0, rel=1e-3)


@pytest.mark.parametrize("kinematics", ["axial", "planar"])
def test_a_vehicle_that_starts_at_the_wheel_is_refused(kinematics):
    """tank.vehicle_start = 39.99 ended (planar) in 'Newton did not converge ... reduce
    solver.dt'. W1's rim reaches the cable's line a radius (0.4 m) short of its tangent
    point: the vehicle may start at most 39.6 m, and only 8 m short of that for the
    profile's 8 m."""
    sets = [f"cable.kinematics={kinematics}"]
    with pytest.raises(ValueError, match=r"^tank\.vehicle_start = 39\.99: must be at most 39\.6"):
        config.load(PAPER, [*sets, "tank.vehicle_start=39.99"])
    with pytest.raises(ValueError, match=r"vehicle_start = 31\.7: the vehicle reaches .* W1 at"):
        config.load(PAPER, [*sets, "tank.vehicle_start=31.7"])
    config.load(PAPER, [*sets, "tank.vehicle_start=31.6"])  # 40 - 0.4 - 8: at the rim
    config.load(PAPER, [*sets, "tank.vehicle_start=39.99", "load.torque=none"])  # not driven


def test_a_hold_that_carries_the_vehicle_to_the_wheel_names_when():
    """t_end = 60, hold_time = 56 failed with Newton's advice. At 2 m/s from 1 m the
    profile is at 2 m after the 2 s ramp, then gains 2 m/s: it reaches 39.6 m at
    t = 2 + (38.6 - 2) / 2 = 20.3 s."""
    with pytest.raises(
        ValueError, match=r"reaches the towing wheel W1 at t = 20\.3 s, before"
    ) as e:
        config.load(PAPER, ["solver.t_end=60", "load.hold_time=56"])
    assert "shorten load.hold_time" in str(e.value) and "start it" not in str(e.value)
    # a planar hold that ends 6 cm from W1's tangent point (within its rim), with a PI
    # controller and a shaper: the reference profile is judged
    hold = (39.94 - 1.0) / 2.0 - 2.0
    t_end = round(2 * 2.0 + hold, 6)
    with pytest.raises(ValueError, match=r"reaches the towing wheel W1 at t = "):
        config.load(
            PAPER,
            ["cable.kinematics=planar", f"load.hold_time={hold!r}", f"solver.t_end={t_end!r}",
             'drive.controller="pi"', "drive.kp=2000", 'drive.shaper="zv"'],
        )  # fmt: skip
    # the same hold, the run cut before the vehicle gets there: accepted
    config.load(PAPER, [f"load.hold_time={hold!r}", "solver.t_end=6"])


def test_the_command_line_says_it_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "r.h5"
    r = subprocess.run(
        [sys.executable, "-m", "studies.run", "--set", "tank.vehicle_start=39.99",
         "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: tank.vehicle_start = 39.99")
    assert not out.exists()


def test_derived_configs_at_the_limit_are_not_refused():
    """The cruise config (the vehicle halfway through the cruise, where the shaper's modes
    are computed) of a run that ends at the rim, and the Campbell states up to 39 m."""
    from studies.campbell import CampbellConfig
    from studies.run import build_model

    cfg = config.load(PAPER, ["system.model=paper", "tank.vehicle_start=31.6", 'drive.shaper="zv"'])
    assert len(build_model(cfg).drive.shaper.modes) == 1
    cc = CampbellConfig()
    assert cc.config(3500.0, 39.0).tank.vehicle_start == 39.0
    assert cc.config(3500.0, 1.0, at_rest=False).load.speed == 2.0


# ------------------------------------------------------------------ the loop's geometry


def _belt(angle: float) -> dict:
    with BELT.open("rb") as fh:
        d = tomllib.load(fh)
    d = copy.deepcopy(d)
    d["spans"][1]["angle"] = angle
    return d


def test_a_planar_loop_that_does_not_close_is_refused():
    """A return span at angle = 1.0 ended 70 m from where the belt starts, and ran."""
    with pytest.raises(ValueError, match=r"^spans\[1\]\.angle = 1\.0: span 'back' closes a loop"):
        config.from_dict(_belt(1.0))
    # the gap to the closing angle pi is 2 L sin((pi - 1) / 2) = 70.2 m
    with pytest.raises(ValueError, match=r"ends 70\.21 m from body 'in'.*angle = 3\.14159265"):
        config.from_dict(_belt(1.0))
    with pytest.raises(ValueError, match=r"angle = 3\.14159: "):  # 1.06e-4 m: 1.3e-6 of 80 m
        config.from_dict(_belt(3.14159))
    config.from_dict(_belt(3.141593))  # 7 digits: 1.7e-7 of the belt's length
    axial = _belt(1.0)
    axial["cable"] = {"kinematics": "axial"}
    axial.pop("environment")
    # since issue 26 the axial cable reads the angles (the weight along inclined spans):
    # its loops must close too
    with pytest.raises(ValueError, match=r"spans\[1\]\.angle = 1\.0: .*does not close"):
        config.from_dict(axial)


def test_spans_given_out_of_order_are_placed_through_their_bodies():
    """A chain A - B - C - D given as AB, CD, BC: in the order given the span CD was put
    at the origin (C unplaced), 2 m from where BC ends."""
    from fem.planar_model import span_geometry
    from fem.topology import place_bodies

    spans = tuple(
        config.Span(name=n, start=a, end=b, length=1.0)
        for n, a, b in (("ab", "A", "B"), ("cd", "C", "D"), ("bc", "B", "C"))
    )
    pos, misses = place_bodies(spans)
    assert pos == {"A": (0.0, 0.0), "B": (1.0, 0.0), "C": (2.0, 0.0), "D": (3.0, 0.0)}
    assert misses == []  # a chain closes no loop
    cfg = config.load(BELT)
    geo = span_geometry(cfg, spans)
    assert geo["cd"].origin == (2.0, 0.0) and geo["bc"].origin == (1.0, 0.0)
