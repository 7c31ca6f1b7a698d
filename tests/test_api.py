"""The stepping API (studies/simulation.py) and the docs/api.md example.

A Simulation runs the compiled loop of studies.run.run in pieces: the pieces must not change
what it computes (the same bits as one run), a force applied from Python must act exactly as
the same force given in the configuration, and the energy audit must close with a force
that follows the state (the work of the applied force is counted).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from fem import config
from studies.run import run
from studies.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
TIP = ROOT / "data" / "examples" / "tip_mass.toml"
PAPER = ROOT / "data" / "paper.toml"
SHORT = ["mesh.elements_per_span=6", "solver.t_end=0.02"]


def _tip(*extra: str):
    return config.load(TIP, [*SHORT, *extra])


def test_stepping_in_pieces_gives_the_bits_of_one_run():
    """Pieces of 1, 7 and the rest against run(): the loop's state lives in its work
    arrays, so where the calls end cannot change a step."""
    cfg = config.load(PAPER, ["mesh.elements_per_span=6", "solver.t_end=0.5"])
    whole = run(cfg)
    sim = Simulation(cfg)
    sim.step()
    sim.step(7)
    sim.advance(0.25)
    sim.run_to_end()
    res = sim.result()
    assert res.complete and res.status == "complete"
    assert np.array_equal(res.time, whole.time)
    for key in ("vehicle/position", "spans/a/tension", "W1/torque", "audit/residual"):
        assert np.array_equal(res[key], whole.data[key]), key
    assert res.summary["final_displacement"] == whole.summary["final_displacement"]


def test_an_applied_force_acts_as_the_same_force_in_the_configuration():
    """The tip mass held by 3500 N (its pretension): 500 N more from Python from t = 0
    against a configuration whose tip force is 4000 N. Same bits: the applied force is
    added to the configuration's constant body forces (3500 + 500 is exact)."""
    sim = Simulation(_tip())
    sim.set_force("tip", 500.0)
    sim.run_to_end()
    data = config.to_dict(_tip())
    data["bodies"][1]["force"] = 4000.0
    ref = run(config.from_dict(data))
    assert np.array_equal(sim.result()["tip/position"], ref.data["tip/position"])
    # and the step load moves the tip (it is not the equilibrium any more)
    assert sim.result()["tip/position"][-1] > 0.0


def test_a_force_that_follows_the_state_keeps_the_energy_audit_closed():
    """A damper applied from Python, -c v sampled once per step, on the tip mass after a
    500 N step: the audit closes within its tolerance, and the damper's work (the applied
    work less that of the constant 4000 N, which is 4000 N times the displacement) equals
    the work of the held force, sum of F_n (x_{n+1} - x_n), an independent sum over the
    records."""
    sim = Simulation(_tip("solver.t_end=0.05"))
    c = 2.0e3  # N s/m, about a tenth of critical for the tip mass on the bar's stiffness
    while not sim.done:
        v = sim.state["tip/velocity"]
        sim.set_force("tip", 500.0 - c * v)
        sim.step()
    res = sim.result()
    assert res.complete and res.summary["audit_passed"] == 1, res.status
    x, v = res["tip/position"], res["tip/velocity"]
    damper = res["audit/work/applied_force"][-1] - 4000.0 * x[-1]
    held = -c * float(np.sum(v[:-1] * np.diff(x)))
    assert damper < 0.0
    # 1e-3: the loop takes a step's starting power from the end of the step before, at
    # the force held then, so a force changed between calls is counted at its old value
    # for half a step: an error of order dt (measured 7e-5 of the damper's work)
    assert damper == pytest.approx(held, rel=1e-3)


def test_state_is_named_with_units_between_records():
    cfg = _tip("output.every=5")
    sim = Simulation(cfg)
    sim.step(3)  # not a record step
    snap = sim.state
    assert snap.t == pytest.approx(3 * cfg.solver.dt)
    assert snap.units["tip/position"] == "m" and snap.units["spans/bar/tension"] == "N"
    assert np.shape(snap["spans/bar/tension"]) == (6,)
    with pytest.raises(KeyError, match="no output 'tip/speed'; the outputs are"):
        snap["tip/speed"]


def test_with_derives_a_config_validated_as_a_whole():
    """docs/api.md: cfg.with_ applies its changes together (a PI drive turned off with its
    gains); a drive section turned off alone is judged once it is in a config (issue 23)."""
    import dataclasses

    cfg = config.load(PAPER, ["drive.controller=pi", "drive.kp=2500", "drive.ki=1250"])
    off = cfg.with_({"drive.controller": "none", "drive.kp": 0.0, "drive.ki": 0.0})
    assert off.drive.controller == "none" and off.load == cfg.load
    half = dataclasses.replace(cfg.drive, controller="none")  # its gains do nothing alone
    with pytest.raises(ValueError, match=r"^drive\.kp = 2500\.0: must be 0\.0 unless"):
        dataclasses.replace(cfg, drive=half)


def test_bad_use_is_refused_naming_what_to_change():
    sim = Simulation(_tip())
    with pytest.raises(ValueError, match="no body 'car'; the bodies are: ground, tip"):
        sim.set_force("car", 1.0)
    with pytest.raises(ValueError, match="cannot take a torque"):
        sim.set_torque("tip", 1.0)
    with pytest.raises(ValueError, match="must be finite"):
        sim.set_force("tip", float("nan"))
    with pytest.raises(ValueError, match=re.escape("past solver.t_end = 0.02 s")):
        sim.advance(1.0)
    with pytest.raises(ValueError, match="would pass solver.t_end"):
        sim.step(10**6)
    with pytest.raises(ValueError, match="whole number"):
        sim.step(1.5)
    paper = Simulation(config.load(PAPER, ['system.model="paper"', "solver.t_end=0.1"]))
    with pytest.raises(ValueError, match="need a continuum model"):
        paper.set_force("vehicle", 1.0)
    paper.advance(0.05)  # the 8-DOF model still steps
    assert not paper.result().complete and "stepping" in paper.result().status


def test_the_api_guide_example_runs(tmp_path, monkeypatch):
    """docs/api.md's example is a promise: run it as written (its figure goes to the
    working folder)."""
    import matplotlib

    matplotlib.use("Agg")
    text = (ROOT / "docs" / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "docs/api.md has no python example"
    (tmp_path / "data").symlink_to(ROOT / "data")  # the guide runs from the checkout's root
    monkeypatch.chdir(tmp_path)
    spaces = []
    for code in blocks:
        spaces.append({"__name__": "__main__"})
        exec(compile(code, "docs/api.md", "exec"), spaces[-1])
    assert (tmp_path / "tension.png").is_file()
    # the coupled example settles to the exact statics: 200 N on the mass between two
    # springs EA/4 and EA/6 adds 200 (1/4) / (1/4 + 1/6) = 120 N to span a's tension;
    # 1 %: the damper leaves an oscillation of about 10 N at t = 0.5 s
    tension = spaces[0]["tree"]["spans/a"]["tension_mean"]
    assert tension.attrs["units"] == "N"
    assert float(tension[-1]) == pytest.approx(3500.0 + 120.0, rel=1e-2)
