"""The feed-forward's own model of the loop (issue 24): ``drive.feedforward_mass`` and
``drive.feedforward_drag``, what the rigid-loop inverse dynamics assume where the rig's
vehicle mass and drag are not known (the robust study's uncertainty box)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from fem import config
from studies.run import run

# a short, gentle profile: the feed-forward torque is open loop, so its change does not
# depend on how the loop answers it
PROFILE = [
    "load.speed=2.0",
    "load.ramp_time=1.0",
    "load.hold_time=0.2",
    "solver.t_end=2.2",
    "solver.dt=0.002",
    "output.every=1",
]
MODELS = {
    "paper": ["system.model='paper'"],
    "axial": ["system.model='fe'", "mesh.elements_per_span=4"],
    "planar": ["system.model='fe'", "cable.kinematics='planar'", "mesh.elements_per_span=4"],
}
# the two torques are the same law's evaluations with M_eff differing by dM: their
# difference is r dM a_ref up to the round-off of terms of about 1e3 N m
ROUND_OFF = 1e-9  # N m


def _run(model: str, *extra: str):
    cfg = config.load("paper", [*PROFILE, *MODELS[model], *extra])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the compression warnings of a mistuned drive
        return cfg, run(cfg)


@pytest.mark.parametrize("model", list(MODELS))
def test_the_feedforward_mass_changes_the_torque_by_r_dm_a_ref(model):
    cfg, nominal = _run(model)
    _, same = _run(model, f"drive.feedforward_mass={cfg.vehicle.mass!r}")
    _, light = _run(model, "drive.feedforward_mass=960.0")
    # the default is the vehicle's own mass: the same bits, torque and motion
    for key in ("W1/torque", "vehicle/velocity", "vehicle/position"):
        assert np.array_equal(nominal.data[key], same.data[key]), key
    # hand computation: T = r (M_eff a_ref + c v|v|), only M_eff changes, by dM = -240 kg;
    # a_ref = V pi / (2 t_r) sin(pi t / t_r) on the ramp up, 0 in the cruise
    t = nominal.time
    r, V, tr = cfg.towing_wheel.radius, cfg.load.speed, cfg.load.ramp_time
    a_ref = np.where(t <= tr, 0.5 * V * math.pi / tr * np.sin(math.pi * t / tr), 0.0)
    expected = r * (960.0 - cfg.vehicle.mass) * a_ref
    change = light.data["W1/torque"] - nominal.data["W1/torque"]
    up = t <= tr + 0.2  # the ramp up and the cruise (the torque's record is the law's)
    assert np.abs(change[up] - expected[up]).max() < ROUND_OFF
    assert np.abs(change).max() > 100.0  # it changed (240 kg at 3.1 m/s^2: 302 N m)
    # the model's own vehicle is not the feed-forward's: 20 % less torque, the vehicle lags
    assert light.data["vehicle/position"][-1] < nominal.data["vehicle/position"][-1] - 0.01


@pytest.mark.parametrize("model", ["paper", "axial"])
def test_the_feedforward_drag_replaces_the_models_drag_in_the_law_only(model):
    cfg, nominal = _run(model)
    _, nodrag = _run(model, "drive.feedforward_drag=0.0")
    t = nominal.time
    V, tr = cfg.load.speed, cfg.load.ramp_time
    v_ref = np.where(t <= tr, 0.5 * V * (1.0 - np.cos(math.pi * t / tr)), V)
    expected = -cfg.towing_wheel.radius * cfg.vehicle.drag_coefficient * v_ref**2
    up = t <= tr + 0.2
    change = nodrag.data["W1/torque"] - nominal.data["W1/torque"]
    assert np.abs(change[up] - expected[up]).max() < ROUND_OFF
    # the model still has its drag: without it in the law the vehicle falls behind
    assert nodrag.data["vehicle/position"][-1] < nominal.data["vehicle/position"][-1]


def test_the_planar_feedforward_drag_replaces_the_ropes_drag_too():
    cfg, nominal = _run("planar")
    _, given = _run("planar", "drive.feedforward_drag=40.0")
    t = nominal.time
    V, tr = cfg.load.speed, cfg.load.ramp_time
    v_ref = np.where(t <= tr, 0.5 * V * (1.0 - np.cos(math.pi * t / tr)), V)
    up = t <= tr + 0.2
    # the drag term alone: T(c = 40) - T(c_model) = r (40 - c_model) v^2; c_model is the
    # vehicle's 15.4 plus the rope's (fem.loading.rope_drag_coefficient), read off the change
    change = given.data["W1/torque"] - nominal.data["W1/torque"]
    c_model = 40.0 - change[up][-1] / (cfg.towing_wheel.radius * V**2)
    assert c_model > cfg.vehicle.drag_coefficient + 1.0  # the rope's drag was in it
    expected = cfg.towing_wheel.radius * (40.0 - c_model) * v_ref**2
    assert np.abs(change[up] - expected[up]).max() < 1e-6  # c_model read to round-off


@pytest.mark.parametrize(
    "sets, match",
    [
        (["drive.feedforward_mass=0.0"], r"drive\.feedforward_mass = 0\.0: must be > 0 kg"),
        (["drive.feedforward_mass=-960.0"], r"drive\.feedforward_mass = -960\.0: must be > 0"),
        (["drive.feedforward_mass='heavy'"], r"drive\.feedforward_mass = 'heavy': must be float"),
        (["drive.feedforward_mass=nan"], r"feedforward_mass = nan: must be finite"),
        (["drive.feedforward_drag=-1.0"], r"drive\.feedforward_drag = -1\.0: must be >= 0"),
        (
            ["load.torque='none'", "drive.feedforward_mass=960.0"],
            r"drive\.feedforward_mass = 960\.0: must be \"vehicle\" \(its default\) without",
        ),
        (
            [
                "drive.controller='pi'",
                "drive.kp=500.0",
                "drive.feedforward=false",
                "drive.feedforward_drag=10.0",
            ],
            r"drive\.feedforward_drag = 10\.0: must be \"model\" \(its default\) without",
        ),
    ],
)
def test_bad_feedforward_model_keys_are_named(sets, match):
    with pytest.raises(ValueError, match=match):
        config.load("paper", sets)


def test_a_custom_system_needs_a_vehicle_body_for_the_feedforward_mass():
    # a shipped custom system whose drum is driven by the feed-forward, towing "vehicle"
    with pytest.raises(ValueError, match=r"drive\.feedforward_mass = 5\.0: must be \"vehicle\""):
        config.load(
            "examples/drum_vehicle", ["drive.vehicle='nobody'", "drive.feedforward_mass=5.0"]
        )
    cfg = config.load("examples/drum_vehicle", ["drive.feedforward_mass=5.0"])
    assert cfg.drive.feedforward_mass == 5.0


def test_a_bad_feedforward_mass_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys):
    from studies import run as run_mod

    out = tmp_path / "r.h5"
    assert run_mod.main(["--out", str(out), "--quiet", "--set=drive.feedforward_mass=0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: drive.feedforward_mass = 0") and err.count("\n") == 1
    assert "must be > 0 kg" in err  # the allowed values, not an unknown key
    assert not out.exists()
