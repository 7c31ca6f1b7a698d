"""The initial state is chosen, recorded, and the planar cable without gravity and drag
starts as the axial one does (issue 22, item 2).

A mass between two spans under a step force is out of equilibrium at t = 0.  The axial
model starts unloaded (q = 0) and rings between 0 and twice the static deflection; the
planar model used to start from its static state, already deflected under the force, and
never moved.  ``solver.initial`` ("auto", "static", "unloaded") chooses; "auto" keeps the
planar towing loop static (the validation case, bitwise) and starts a planar custom
system without gravity unloaded (fem.config.initial_of).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import planar_tolerances as tol
import pytest

from fem import config
from studies.run import main, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"

EA = 6.0e9 * 2.27e-4  # N, the default rope
F, L, MASS = 1000.0, 5.0, 10.0  # N step force on the mass, m each span, kg


def _step(kinematics: str, *sets: str) -> config.Config:
    """Anchor A - span s1 (5 m) - mass m (10 kg, force 1000 N from t = 0) - span s2 -
    anchor B, 4 elements per span, undamped, 0.06 s (two periods of the mass's mode)."""
    planar = kinematics == "planar"
    d = {
        "system": {"kind": "custom", "model": "fe"},
        "cable": {"pretension": 3500.0, "retardation_time": 0.0, "kinematics": kinematics}
        | ({"drag_normal": 0.0, "drag_tangential": 0.0} if planar else {}),
        "load": {"torque": "none"},
        "solver": {"dt": 1e-4, "t_end": 0.06},
        "mesh": {"elements_per_span": 4},
        "output": {"every": 1, "fields": "spans"},
        "bodies": [
            {"name": "A", "kind": "anchor"},
            {"name": "m", "kind": "mass", "mass": MASS, "force": F},
            {"name": "B", "kind": "anchor"},
        ],
        "spans": [
            {"name": "s1", "start": "A", "end": "m", "length": L},
            {"name": "s2", "start": "m", "end": "B", "length": L},
        ],
    }
    if planar:
        d["environment"] = {"gravity": 0.0}
    return config.from_dict(config.apply_overrides(d, list(sets)))


def test_a_planar_step_load_without_gravity_and_drag_gives_the_axial_history():
    ax, pl = run(_step("axial")), run(_step("planar"))
    assert ax.initial == pl.initial == "unloaded"
    x_ax, x_pl = ax.data["m/position"], pl.data["m/position"]
    # the same arithmetic in the same loop (the planar chord with w = 0 is the axial
    # strain): planar_tolerances.HISTORY_RTOL; measured 4e-16 of the peak here
    assert np.abs(x_pl - x_ax).max() <= tol.HISTORY_RTOL * np.abs(x_ax).max()
    # the independent reference: a step force on a spring k = 2 EA / L starts at 0 and
    # swings to twice the static deflection F / k (the 2.2 kg of cable lowers the
    # frequency, not the amplitude: an undamped step response peaks at 2 F / k)
    static = F / (2.0 * EA / L)
    assert x_pl[0] == 0.0
    assert 1.9 * static <= x_pl.max() <= 2.05 * static
    for s in ("s1", "s2"):
        assert np.abs(pl.data[f"spans/{s}/transverse_max"]).max() == 0.0


def test_static_is_still_there_when_asked_for():
    # the old start: at rest in the static state under the force, x = F / k throughout
    pl = run(_step("planar", "solver.initial=static"))
    assert pl.initial == "static"
    x = pl.data["m/position"]
    static = F / (2.0 * EA / L)
    # the static solve's residual is 1e-12 of the force scale and the cable's axial
    # stiffness is linear here: x stays at F / k to 1e-9 of it
    assert np.abs(x - static).max() <= 1e-9 * static


def test_the_towing_loop_still_starts_static_and_gravity_keeps_a_custom_span_static():
    cfg = config.load(PAPER, ["cable.kinematics=planar"])
    assert config.initial_of(cfg) == "static"
    assert config.initial_of(config.load(PAPER)) == "unloaded"  # the axial loop
    assert config.initial_of(config.load(PAPER, ["system.model=paper"])) == "unloaded"
    with_gravity = _step("planar", "environment.gravity=9.81")
    assert config.initial_of(with_gravity) == "static"  # the spans hang at rest
    assert config.initial_of(_step("planar", "solver.initial=unloaded")) == "unloaded"


def test_the_initial_state_is_recorded_and_printed(tmp_path, capsys):
    out = tmp_path / "r.h5"
    cfg = tmp_path / "c.toml"
    cfg.write_text(config.to_toml(_step("planar", "solver.t_end=0.002")))
    assert main(["--config", str(cfg), "--out", str(out), "--quiet"]) == 0
    assert "initial state: unloaded (solver.initial = 'auto')" in capsys.readouterr().out
    assert main(
        ["--config", str(cfg), "--out", str(out), "--name", "s", "--quiet",
         "--set", "solver.initial=static"]
    ) == 0  # fmt: skip
    assert "initial state: static (solver.initial = 'static')" in capsys.readouterr().out
    with h5py.File(out, "r") as f:
        assert f["run"].attrs["initial_state"] == "unloaded"
        assert f["s"].attrs["initial_state"] == "static"


def test_given_in_a_config_file_points_to_the_python_api(tmp_path, capsys):
    """A state to start from is given in Python (Simulation(cfg, initial=(q, v))), not in a
    file: a file's solver.initial = "given" is refused, naming where to give it."""
    with pytest.raises(ValueError, match="solver.initial = 'given': a state is given in Python"):
        config.load(PAPER, ["solver.initial=given"])
    out = tmp_path / "r.h5"
    assert main(["--out", str(out), "--quiet", "--set", "solver.initial=given"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: solver.initial = 'given'") and "Simulation(cfg" in err
    assert err.count("\n") == 1 and not out.exists()


def test_a_given_state_restarts_a_run():
    """Simulation(cfg, initial=sim.dofs()): a run restarted from another's state at t1
    follows the run that went on (the tip mass under a constant step force: no load depends
    on the time; HHT with alpha = 0 takes the restart's acceleration from the equation of
    motion, which the run that went on satisfies at t1 to Newton's tolerance)."""
    import numpy as np

    from studies.simulation import Simulation

    tip = ROOT / "data" / "examples" / "tip_mass.toml"
    cfg = config.load(tip, ["mesh.elements_per_span=6", "solver.t_end=0.04"])
    first = Simulation(cfg)
    first.set_force("tip", 500.0)
    first.advance(0.02)
    restart = Simulation(cfg, initial=first.dofs())
    assert restart.initial == "given" and restart.result().attrs["initial_state"] == "given"
    restart.set_force("tip", 500.0)
    restart.advance(0.02)
    first.advance(0.04)
    x_on = first.result()["tip/position"]
    x_re = restart.result()["tip/position"]
    n = len(x_re)
    scale = np.abs(x_on).max()
    # 1e-6 of the motion: Newton's tolerance on each step's residual, over 200 steps
    assert np.abs(x_re - x_on[-n:]).max() <= 1e-6 * scale
    with pytest.raises(ValueError, match="this model has"):
        Simulation(cfg, initial=(np.zeros(3), np.zeros(3)))


@pytest.mark.parametrize(
    ("sets", "match"),
    [
        (["solver.initial=static"], "unless cable.kinematics = 'planar'"),
        (["system.model=paper", "solver.initial=static"], "unless cable.kinematics"),
        (["solver.initial=rest"], "'auto', 'static' or 'unloaded'"),
    ],
)
def test_an_initial_state_the_model_cannot_give_is_refused(sets, match):
    with pytest.raises(ValueError, match=match):
        config.load(PAPER, sets)
