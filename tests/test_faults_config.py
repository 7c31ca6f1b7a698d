"""Fault suite, configs: every bad input is refused before anything runs, naming the key.

Item numbers refer to issue 9 (docs/reliability.md lists what each test guarantees).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
from pathlib import Path

import fault_tolerances as ftol
import pytest

from fem import config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
TIP = ROOT / "data" / "examples" / "tip_mass.toml"
ELEVATOR = ROOT / "data" / "examples" / "elevator.toml"


def _toml(path: Path) -> dict:
    with path.open("rb") as fh:
        return tomllib.load(fh)


def _float_fields(cls: type) -> list[str]:
    hints = {f.name: f.type for f in dataclasses.fields(cls)}
    return [n for n, t in hints.items() if t in ("float", float)]


# ------------------------------------------------------------------ 11: finiteness

SECTIONS = {
    "cable": config.Cable,
    "towing_wheel": config.Pulley,
    "guide_wheel": config.Pulley,
    "vehicle": config.Vehicle,
    "tank": config.Tank,
    "load": config.Load,
    "solver": config.Solver,
    "mesh": config.Mesh,
}
SECTION_FIELDS = [(s, k) for s, cls in SECTIONS.items() for k in _float_fields(cls)]


def test_the_section_list_covers_every_float_field():
    # a float field added to a section later joins the finiteness tests by itself; this
    # guards the introspection against finding nothing
    assert len(SECTION_FIELDS) >= 25
    assert ("load", "ramp_time") in SECTION_FIELDS and ("solver", "dt") in SECTION_FIELDS


@pytest.mark.parametrize(("section", "key"), SECTION_FIELDS)
def test_nan_in_any_section_field_is_refused_naming_it(section, key):
    data = _toml(PAPER)
    data.setdefault(section, {})[key] = math.nan
    with pytest.raises(ValueError) as exc:
        config.from_dict(data)
    assert f"{section}.{key} = nan" in str(exc.value)


@pytest.mark.parametrize("value", [math.inf, -math.inf])
@pytest.mark.parametrize(("section", "key"), [("load", "speed"), ("cable", "pretension")])
def test_infinity_is_refused(section, key, value):
    with pytest.raises(ValueError, match=rf"{section}\.{key} = -?inf"):
        config.load(PAPER, [f"{section}.{key}={'-' if value < 0 else ''}inf"])


def test_a_band_too_wide_is_refused():
    """[1e-6, 1e6] let the wheel element shrink towards zero before a remesh, and Newton
    failed with a message about dt; the key is named now."""
    with pytest.raises(ValueError, match=r"mesh\.remesh_band = \(1e-06, 1000000\.0\): must be"):
        config.load(PAPER, ["mesh.remesh_band=[1e-6, 1e6]"])
    assert config.load(PAPER, ["mesh.remesh_band=[0.01, 100]"]).mesh.remesh_band == (0.01, 100)


def test_a_non_finite_remesh_band_is_refused():
    with pytest.raises(ValueError, match=r"mesh\.remesh_band = \(0\.5, inf\): must be finite"):
        config.load(PAPER, ["mesh.remesh_band=[0.5, inf]"])


BODY_FLOATS = _float_fields(config.Body)


@pytest.mark.parametrize("key", BODY_FLOATS)
def test_nan_in_any_body_field_is_refused_naming_body_and_key(key):
    data = _toml(ELEVATOR)
    data["bodies"][1][key] = math.nan  # the car (a mass)
    with pytest.raises(ValueError) as exc:
        config.from_dict(data)
    assert f"bodies[1].{key} = nan" in str(exc.value)


def test_nan_span_length_is_refused():
    data = _toml(TIP)
    data["spans"][0]["length"] = math.nan
    with pytest.raises(ValueError, match=r"spans\[0\]\.length = nan"):
        config.from_dict(data)


# ------------------------------------------------------------------ 4, 11: topology


def test_duplicate_span_names_are_refused():
    # three spans simulated but two groups written, one span's histories overwritten
    data = _toml(ELEVATOR)
    data["spans"][1]["name"] = data["spans"][0]["name"]
    with pytest.raises(ValueError, match=r"spans\[1\]\.name = 'car_rope': must be unique"):
        config.from_dict(data)


def test_duplicate_body_names_are_refused():
    data = _toml(ELEVATOR)
    data["bodies"][2]["name"] = "car"
    with pytest.raises(ValueError, match=r"bodies\[2\]\.name = 'car': must be unique"):
        config.from_dict(data)


def test_the_towing_loop_generates_distinct_names():
    from fem.topology import towing_loop

    bodies, spans = towing_loop(config.load(PAPER))
    assert len({s.name for s in spans}) == len(spans) == 3
    assert len({b.name for b in bodies}) == len(bodies) == 3


def test_a_span_from_a_body_to_itself_is_refused():
    data = _toml(ELEVATOR)
    data["spans"][0]["end"] = "sheave"
    with pytest.raises(ValueError, match=r"spans\[0\]\.end = 'sheave': must be a body other"):
        config.from_dict(data)


def test_a_body_on_no_span_is_refused():
    data = _toml(TIP)
    data["bodies"].append({"name": "loose", "kind": "mass", "mass": 3.0})
    with pytest.raises(ValueError, match=r"bodies\[2\]\.name = 'loose': .*on no span"):
        config.from_dict(data)


IGNORED = [
    # (body index in tip_mass.toml / elevator.toml, key, value, reason fragment)
    (TIP, 0, "mass", 5.0, "an anchor does not move"),
    (TIP, 0, "force", 10.0, "an anchor does not move"),
    (TIP, 0, "stiffness", 1e3, "an anchor does not move"),
    (TIP, 1, "torque", "feedforward", "only a pulley is driven"),
    (TIP, 1, "radius", 0.2, "a point mass does not rotate"),
    (ELEVATOR, 0, "force", 100.0, "fixed axle"),
    (ELEVATOR, 0, "stiffness", 1e4, "fixed axle"),
]


@pytest.mark.parametrize(("path", "i", "key", "value", "reason"), IGNORED)
def test_a_setting_the_body_kind_ignores_is_refused_with_the_reason(path, i, key, value, reason):
    data = _toml(path)
    data["bodies"][i][key] = value
    with pytest.raises(ValueError) as exc:
        config.from_dict(data)
    msg = str(exc.value)
    assert f"bodies[{i}].{key} = {value!r}" in msg and reason in msg


def test_a_pulley_on_a_carriage_may_have_force_and_stiffness():
    data = _toml(ELEVATOR)
    data["bodies"][0] |= {"mass": 50.0, "force": 100.0, "stiffness": 1e4}
    assert config.from_dict(data).bodies[0].force == 100.0


# ------------------------------------------------------------------ 5: names

BAD_NAMES = ["", ".", "..", "a/b", " car", "car\n"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_span_and_body_names_are_single_path_components(name):
    data = _toml(TIP)
    data["spans"][0]["name"] = name
    with pytest.raises(ValueError, match=r"spans\[0\]\.name"):
        config.from_dict(data)
    data = _toml(TIP)
    data["bodies"][1]["name"] = name
    data["spans"][0]["end"] = name
    with pytest.raises(ValueError, match=r"bodies\[1\]\.name"):
        config.from_dict(data)


@pytest.mark.parametrize("name", ["spans", "time", "audit", "summary"])
def test_a_body_may_not_take_a_group_name_of_the_results_file(name):
    data = _toml(TIP)
    data["bodies"][1]["name"] = name
    data["spans"][0]["end"] = name
    with pytest.raises(ValueError, match=rf"bodies\[1\]\.name = '{name}': must be not one of"):
        config.from_dict(data)


# ------------------------------------------------------------------ 6: the ramp


def test_a_ramp_of_one_step_is_refused_with_the_reason():
    # the case: 0.077 m/s instead of 2 m/s, audit clean, exit 0
    with pytest.raises(ValueError) as exc:
        config.load(PAPER, ["load.ramp_time=0.001"])
    msg = str(exc.value)
    assert msg.startswith("load.ramp_time = 0.001: must be >= 20 time steps = 0.02 s")
    assert "not resolved" in msg


def test_a_ramp_of_exactly_the_minimum_is_accepted():
    cfg = config.load(PAPER, ["load.ramp_time=0.02"])
    assert cfg.load.ramp_time == config.MIN_RAMP_STEPS * cfg.solver.dt


def test_the_ramp_rule_does_not_apply_without_a_driven_wheel():
    cfg = config.load(PAPER, ["load.ramp_time=0.001", 'load.torque="none"'])
    assert cfg.load.ramp_time == 0.001
    config.load(TIP, ["load.ramp_time=0.0001"])  # custom system, no feed-forward pulley


def _displacement(ramp: float, n: int) -> float:
    from studies.run import run

    dt = ramp / n
    cfg = config.load(
        PAPER,
        [
            'system.model="paper"',
            f"solver.dt={dt!r}",
            f"solver.t_end={5 * ramp!r}",
            f"load.ramp_time={ramp!r}",
            "load.hold_time=1.0",
            "output.every=1",
        ],
    )
    return float(run(cfg).data["vehicle/position"][-1])


# a 0.1 s ramp to 2 m/s compresses the upper span of the linear 8-DOF model; that is
# real (and warned about), and it does not touch the comparison of two time steps
@pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")
def test_the_twenty_step_ramp_has_the_error_the_rule_states():
    # why 20 steps: the speed gained over the ramp is integrated like the trapezoidal
    # rule on a half sine, relative error (pi / n)^2 / 12 = 0.21 % at n = 20; measured
    # against a run with 8 times the steps (its own error 1/64 of that)
    ramp = 0.1
    fine = _displacement(ramp, 8 * config.MIN_RAMP_STEPS)
    coarse = _displacement(ramp, config.MIN_RAMP_STEPS)
    measured = (fine - coarse) / fine
    expected = ftol.ramp_error(config.MIN_RAMP_STEPS) - ftol.ramp_error(8 * config.MIN_RAMP_STEPS)
    assert expected / ftol.RAMP_ERROR_FACTOR < measured < expected * ftol.RAMP_ERROR_FACTOR
    assert measured < 2.5e-3  # the bound quoted in fem/config.py and the error message


# ------------------------------------------------------------------ 8: dt and t_end


def test_a_dt_that_does_not_divide_t_end_is_refused_with_the_nearest_that_does():
    with pytest.raises(ValueError) as exc:
        config.load(PAPER, ["solver.dt=0.6", "solver.t_end=1.0", 'load.torque="none"'])
    msg = str(exc.value)
    assert msg.startswith("solver.dt = 0.6: must divide t_end = 1.0")
    assert "a round dt that does is 0.5 (2 steps)" in msg


@pytest.mark.parametrize(
    ("dt", "t_end", "suggested"),
    [(7e-4, 7.6, 5e-4), (0.0007000350017500875, 7.0, 5e-4), (3e-4, 1.0, 2.5e-4), (0.07, 1.0, 0.05)],
)
def test_the_suggested_dt_is_round_and_divides_t_end(dt, t_end, suggested):
    """issue 23: a suggested step printed as 0.0007000350017500875 was of no use to copy;
    the suggestion is the largest round step at most dt that divides t_end, and it loads."""
    with pytest.raises(ValueError) as exc:
        config.load(PAPER, [f"solver.dt={dt!r}", f"solver.t_end={t_end!r}", "load.speed=0"])
    text = re.search(r"a round dt that does is (\S+) \((\d+) steps\)", str(exc.value))
    assert text and float(text[1]) == suggested == float(f"{suggested:.2g}")  # 2 digits
    cfg = config.load(PAPER, [f"solver.dt={text[1]}", f"solver.t_end={t_end!r}", "load.speed=0"])
    assert cfg.solver.steps == int(text[2])


@pytest.mark.parametrize(("dt", "t_end"), [(1e-3, 6.0), (2.5e-5, 0.1), (0.1, 0.3), (1 / 3, 1.0)])
def test_dt_that_divides_t_end_up_to_round_off_is_accepted(dt, t_end):
    # 6.0 / 1e-3 = 5999.999999999999 and 0.3 / 0.1 = 2.9999999999999996 in binary
    cfg = config.load(PAPER, [f"solver.dt={dt!r}", f"solver.t_end={t_end!r}", "load.speed=0"])
    assert cfg.solver.steps == round(t_end / dt)


def test_config_errors_reach_the_command_line_as_one_line_and_exit_2(tmp_path, capsys):
    from studies import run as run_mod

    out = tmp_path / "r.h5"
    for sets in (["bodies.x=1"], ["solver.dt=0.7"], ["vehicle.mass=nan"]):
        assert run_mod.main(["--out", str(out), "--quiet", *[f"--set={s}" for s in sets]]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1
    assert not out.exists()


def test_a_config_passed_as_a_copy_is_still_validated():
    # the dataclasses validate themselves, not only the loader
    cfg = config.load(PAPER)
    with pytest.raises(ValueError, match="ramp_time"):
        dataclasses.replace(cfg, load=dataclasses.replace(cfg.load, ramp_time=1e-3))
    bad = copy.deepcopy(config.to_dict(cfg))
    bad["solver"]["t_end"] = 5.9995
    with pytest.raises(ValueError, match="must divide"):
        config.from_dict(bad)


# ------------------------------------------------- drive keys that would do nothing


@pytest.mark.parametrize(
    "setting",
    ["drive.measure=wheel", "drive.feedforward=false", "drive.anti_windup=none",
     "drive.tracking_time=1", "drive.seed=3", "drive.derivative_filter=0.5"],
)  # fmt: skip
def test_controller_keys_without_a_controller_are_refused(setting):
    """Each of these ran without a controller and changed nothing (the same cruise
    speed and torque as the plain feed-forward run)."""
    key = setting.split("=")[0]
    with pytest.raises(ValueError, match=rf"{key} = .*unless drive.controller is 'pi' or 'pid'"):
        config.load(PAPER, [setting])


def test_drive_vehicle_names_a_custom_systems_body_only():
    """The 8-DOF model measured its vehicle whatever drive.vehicle said."""
    with pytest.raises(ValueError, match="drive.vehicle = 'foo'"):
        config.load(PAPER, ["system.model=paper", "drive.controller=pi", "drive.vehicle=foo"])


def test_a_shaper_leaves_the_ramp_it_convolves_its_twenty_steps():
    """load.ramp_time less the shaper's length is the ramp it convolves: 1e-7 s left ran
    (cruise 0.043 m/s instead of 2), 5 steps failed the audit.  Refused, naming the key;
    exactly 20 steps pass."""
    from studies.run import build_model

    zv = ['drive.shaper="zv"', "drive.shaper_frequency=[1.0]", "drive.shaper_damping=[0.0]"]
    for ramp in (0.5000001, 0.505):  # the ZV shaper at 1 Hz lasts 0.5 s; dt = 1 ms
        with pytest.raises(ValueError, match=rf"load.ramp_time = {ramp!r} must exceed it"):
            build_model(config.load(PAPER, [*zv, f"load.ramp_time={ramp}"]))
    build_model(config.load(PAPER, [*zv, "load.ramp_time=0.52"]))


def test_automatic_shaper_modes_need_the_vehicle():
    """The modes are ranked by their part in the vehicle's speed: with drive.vehicle naming
    no body the elevator's shaper was tuned to an arbitrary 60.8 Hz mode."""
    from studies.run import build_model

    elevator = PAPER.parent / "examples" / "elevator.toml"
    with pytest.raises(ValueError, match="no mass body named 'vehicle'"):
        build_model(config.load(elevator, ['drive.shaper="zv"']))


@pytest.mark.parametrize(
    ("settings", "key"),
    [
        (["drive.shaper_tolerance=0.1"], "shaper_tolerance"),  # no shaper
        (["drive.shaper_modes=2"], "shaper_modes"),
        (['drive.shaper="zv"', "drive.shaper_tolerance=0.1"], "shaper_tolerance"),  # EI's only
        (['drive.shaper="zv"', "drive.shaper_frequency=[1.0]", "drive.shaper_damping=[0.0]",
          "drive.shaper_modes=3"], "shaper_modes"),  # one shaper per frequency listed
        (['drive.controller="pi"', "drive.kp=1", "drive.tracking_time=1"], "tracking_time"),
        (['drive.controller="pi"', "drive.kp=1", "drive.derivative_filter=0.5"],
         "derivative_filter"),
    ],
)  # fmt: skip
def test_drive_keys_that_their_setting_ignores_are_refused(settings, key):
    """Accepted before and without effect (a probe of every drive key found them)."""
    with pytest.raises(ValueError, match=rf"drive\.{key} = .*: must be"):
        config.load(PAPER, settings)
