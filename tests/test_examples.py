"""Every shipped example config loads and runs; the elevator moves as a rigid loop would."""

from pathlib import Path

import numpy as np
import pytest

from fem import config
from fem.loading import SpeedProfile
from studies.run import run

EXAMPLES = sorted(Path("data/examples").glob("*.toml"))


# 20 steps of an example judge its audit on the start alone: the drum example (0.01 m/s,
# no pretension) has 4e-7 J of energy then, and HHT's dissipation of the start transient is
# 2.5e-3 of it (2e-6 over its full run); its own bound below is absolute. The scale also
# holds the strain energy the pretension stores, T0^2 L / (2 EA), as the run's own audit
# judges it (studies.run._judge_audit): the audit's strain terms are differences of it. The
# tank's loop (tank_depth, the paper's rope at 3500 N over 81 m) stores 366 J, and its first
# 20 steps leave 3.1e-6 J (8.5e-9 of it; the paper's own towing loop leaves 3.1e-6 J too)
@pytest.mark.filterwarnings("ignore::studies.run.AuditWarning")
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(path):
    cfg = config.load(path, ["solver.t_end=0.02"])
    res = run(cfg)
    assert res.time[-1] == pytest.approx(0.02)
    # the energy audit closes on every example that keeps one (quadrature error only)
    if cfg.output.energy_audit:
        s = res.summary
        length = sum(sp.length for sp in cfg.spans)
        stored = cfg.cable.pretension**2 * length / (2.0 * cfg.cable.EA)
        assert abs(s["audit_residual"]) <= 1e-6 * max(1.0, s["audit_input_work"], stored)


def test_elevator_follows_the_profile():
    cfg = config.load("data/examples/elevator.toml", ["solver.t_end=8.0"])
    res = run(cfg)
    d = res.data
    ld = cfg.load
    profile = SpeedProfile(speed=ld.speed, ramp_time=ld.ramp_time, hold_time=ld.hold_time)
    ref = np.array([profile(t)[0] for t in res.time])
    # rigid-loop feed-forward: the car tracks the reference to within the ropes' stretch
    stretch = max(
        np.abs(d["spans/car_rope/elongation"]).max(),
        np.abs(d["spans/counterweight_rope/elongation"]).max(),
    )
    assert np.abs(d["car/position"] - ref).max() <= 2.0 * stretch + 1e-6
    # the counterweight mirrors the car (the sheave does not stretch)
    assert np.abs(d["car/position"] - d["counterweight/position"]).max() <= 2.0 * stretch
    # static equilibrium at the start: nothing moves before the torque does
    assert abs(d["car/acceleration"][0]) < 1e-9
