"""Fault suite, the config's validation pass: the rules between keys are checked once, on
the whole config, so that a derivation made in steps is judged on its result (issue 23, a
clearer house; docs/reliability.md).

The reference for every refusal is the loader's own message for the same config written as
``--set`` overrides: a derivation by ``dataclasses.replace`` must be refused with exactly it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from fem import config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
PI = ('drive.controller="pi"', "drive.kp=2500.0", "drive.ki=1250.0")
# every key a controller reads, at its default: what turning the controller off resets
CONTROLLER_DEFAULTS = {
    k: getattr(config.Drive(), k)
    for k in ("kp", "ki", "kd", "noise", "seed", "sample_period", "torque_limit")
}


def _loader_error(sets) -> str:
    with pytest.raises(ValueError) as exc:
        config.load(PAPER, list(sets))
    return str(exc.value)


def test_a_pi_drive_turned_off_in_steps_is_accepted():
    """The issue's example: ``replace(cfg.drive, controller="none")`` of a PI config was
    refused for its gains before they could be reset."""
    cfg = config.load(PAPER, list(PI))
    half = dataclasses.replace(cfg.drive, controller="none")  # refused before
    off = dataclasses.replace(half, **CONTROLLER_DEFAULTS)
    derived = dataclasses.replace(cfg, drive=off)
    assert derived == cfg.with_({"drive.controller": "none", "drive.kp": 0.0, "drive.ki": 0.0})
    assert derived.drive == config.Drive()
    assert derived == config.load(PAPER)  # the config written without the controller


def test_a_half_made_section_in_a_config_is_refused_as_the_loader_refuses_it():
    cfg = config.load(PAPER, list(PI))
    half = dataclasses.replace(cfg.drive, controller="none")
    want = _loader_error([*PI, 'drive.controller="none"'])
    assert want.startswith("drive.kp = 2500.0: must be 0.0 unless drive.controller")
    with pytest.raises(ValueError) as exc:
        dataclasses.replace(cfg, drive=half)
    assert str(exc.value) == want
    with pytest.raises(ValueError) as exc:
        cfg.with_({"drive.controller": "none"})
    assert str(exc.value) == want
    with pytest.raises(ValueError) as exc:
        config.Config(drive=half)
    assert str(exc.value) == want


# (section, the change in steps, the steps' --set form of the half-way config, the --set
# form of the result): the half-way config was refused while its section was built
STEPS = [
    # a time step that does not divide t_end, then the t_end it divides
    ("solver", ({"dt": 7e-4}, {"t_end": 7.0}), ["solver.dt=7e-4"],
     ["solver.dt=7e-4", "solver.t_end=7.0"]),
    # a start beyond the tank, then the longer tank
    ("tank", ({"vehicle_start": 45.0}, {"length": 60.0}), ["tank.vehicle_start=45.0"],
     ["tank.vehicle_start=45.0", "tank.length=60.0"]),
    # a softer rope (EA = 22.7 kN, 681 N at the strain limit), then a pretension it takes
    ("cable", ({"youngs_modulus": 1e8}, {"pretension": 500.0}), ["cable.youngs_modulus=1e8"],
     ["cable.youngs_modulus=1e8", "cable.pretension=500.0"]),
    # a shaper's frequency, then its damping
    ("drive", ({"shaper": "zv", "shaper_frequency": (0.6,)}, {"shaper_damping": (0.1,)}),
     ['drive.shaper="zv"', "drive.shaper_frequency=[0.6]"],
     ['drive.shaper="zv"', "drive.shaper_frequency=[0.6]", "drive.shaper_damping=[0.1]"]),
]  # fmt: skip


@pytest.mark.parametrize(("section", "steps", "half_sets", "sets"), STEPS, ids=lambda v: str(v))
def test_a_section_derived_in_steps_is_judged_on_its_result(section, steps, half_sets, sets):
    cfg = config.load(PAPER)
    sec = getattr(cfg, section)
    for change in steps:
        sec = dataclasses.replace(sec, **change)  # each step was refused at the first
    assert dataclasses.replace(cfg, **{section: sec}) == config.load(PAPER, sets)
    # the half-way section, placed in a config, is refused with the loader's message
    half = dataclasses.replace(getattr(cfg, section), **steps[0])
    want = _loader_error(half_sets)
    assert want.startswith(f"{section}.")
    with pytest.raises(ValueError) as exc:
        dataclasses.replace(cfg, **{section: half})
    assert str(exc.value) == want


def test_switching_kinematics_resets_and_refuses_naming_the_key():
    axial = config.load(PAPER)
    planar = axial.with_({"cable.kinematics": "planar", "environment.gravity": 9.81})
    assert planar.cable.kinematics == "planar"
    wet = planar.with_({"cable.drag_normal": 1.5})
    # back to axial with the planar cable's own key still set: refused, naming it
    want = _loader_error(["cable.drag_normal=1.5"])
    assert want.startswith("cable.drag_normal = 1.5: must be 1.2 (its default)")
    with pytest.raises(ValueError) as exc:
        dataclasses.replace(wet, cable=dataclasses.replace(wet.cable, kinematics="axial"))
    assert str(exc.value) == want
    cable = dataclasses.replace(wet.cable, kinematics="axial")  # half-way: accepted
    back = dataclasses.replace(wet, cable=dataclasses.replace(cable, drag_normal=1.2))
    assert back == axial
