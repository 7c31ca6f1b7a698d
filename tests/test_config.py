"""Config loading and validation: data/paper.toml, bad values, overrides, round trip."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import pytest

from fem import config

PAPER_TOML = Path(__file__).resolve().parents[1] / "data" / "paper.toml"


@pytest.fixture(scope="module")
def paper_dict() -> dict:
    with PAPER_TOML.open("rb") as fh:
        return tomllib.load(fh)


def _with(data: dict, section: str, key: str, value) -> dict:
    out = copy.deepcopy(data)
    out.setdefault(section, {})[key] = value
    return out


def test_paper_toml_loads_with_table2_values():
    cfg = config.load(PAPER_TOML)
    assert isinstance(cfg, config.Config)
    # Table 2 of the paper and the BRIEF's defaults, as read from the file
    assert cfg.tank.length == 40.0
    assert cfg.towing_wheel.radius == 0.4 and cfg.towing_wheel.inertia == 39.2
    assert cfg.guide_wheel.radius == 0.35 and cfg.guide_wheel.inertia == 17.368
    assert cfg.towing_wheel.carriage_mass == 590.0 and cfg.guide_wheel.carriage_mass == 383.0
    assert cfg.vehicle.mass == 1200.0
    assert math.isclose(cfg.cable.EA, 6.0e9 * 2.27e-4)
    assert math.isclose(cfg.cable.mu, 970.0 * 2.27e-4)
    assert cfg.cable.pretension == 3500.0


# (section, key, bad value): the loader must reject each, naming key and value
UNKNOWN_KEYS = [
    (None, "towing", {"radius": 0.4}),  # unknown top-level section
    ("tank", "width", 4.0),  # unknown key inside a section
    ("towing_wheel", "radious", 0.4),  # typo inside a pulley section (defaults merged)
    ("solver", "scheme", "rk45"),
]


@pytest.mark.parametrize(("section", "key", "value"), UNKNOWN_KEYS)
def test_unknown_key_is_error_naming_key_and_value(paper_dict, section, key, value):
    data = copy.deepcopy(paper_dict)
    if section is None:
        data[key] = value
        name = key
    else:
        data[section][key] = value
        name = f"{section}.{key}"
    with pytest.raises(ValueError, match="unknown key") as exc:
        config.from_dict(data)
    msg = str(exc.value)
    assert name in msg
    assert repr(value) in msg


WRONG_TYPES = [
    ("tank", "length", "40"),  # string for a float
    ("cable", "youngs_modulus", "6e9"),
    ("solver", "max_iterations", 2.5),  # float for an int
    ("output", "every", 10.0),
    ("cable", "slack", 1),  # int for a bool
    ("output", "energy_audit", 0),
    ("vehicle", "mass", True),  # bool is not a number here
]


@pytest.mark.parametrize(("section", "key", "value"), WRONG_TYPES)
def test_wrong_type_is_error_naming_key_and_value(paper_dict, section, key, value):
    with pytest.raises(ValueError) as exc:
        config.from_dict(_with(paper_dict, section, key, value))
    msg = str(exc.value)
    assert f"{section}.{key}" in msg
    assert repr(value) in msg


BAD_VALUES = [
    ("vehicle", "mass", 0.0),
    ("vehicle", "mass", -1200.0),
    ("towing_wheel", "carriage_mass", 0.0),
    ("guide_wheel", "carriage_mass", -383.0),
    ("tank", "length", 0.0),
    ("tank", "length", -40.0),
    ("towing_wheel", "radius", 0.0),
    ("guide_wheel", "radius", -0.35),
    ("cable", "youngs_modulus", 0.0),
    ("cable", "youngs_modulus", -6.0e9),
    ("solver", "dt", 0.0),
    ("solver", "dt", -1.0e-3),
    ("tank", "vehicle_start", 0.0),
    ("tank", "vehicle_start", -1.0),
    ("tank", "vehicle_start", 40.0),  # == length: the vehicle would sit on W1
    ("tank", "vehicle_start", 55.0),
    ("cable", "pretension", -1.0),
    ("solver", "alpha", -0.34),
    ("solver", "alpha", -0.5),
    ("solver", "alpha", 0.01),
    ("solver", "alpha", math.nan),
]


@pytest.mark.parametrize(("section", "key", "value"), BAD_VALUES)
def test_out_of_range_is_error_naming_key_and_value(paper_dict, section, key, value):
    with pytest.raises(ValueError) as exc:
        config.from_dict(_with(paper_dict, section, key, value))
    msg = str(exc.value)
    assert f"{section}.{key}" in msg
    assert repr(value) in msg


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("solver", "alpha", 0.0),
        ("solver", "alpha", -1.0 / 3.0),
        ("cable", "pretension", 0.0),
        # driven, the vehicle's 8 m must end a wheel radius short of W1: 40 - 0.4 - 8
        # (issue 22, item 7; undriven, 39.99 is accepted: tests/test_faults_travel.py)
        ("tank", "vehicle_start", 31.6),
    ],
)
def test_range_limits_are_accepted(paper_dict, section, key, value):
    cfg = config.from_dict(_with(paper_dict, section, key, value))
    assert getattr(getattr(cfg, section), key) == value


def test_vehicle_start_is_checked_against_the_given_length(paper_dict):
    # a start inside the default tank but outside a shorter one
    data = _with(paper_dict, "tank", "length", 10.0)
    data["tank"]["vehicle_start"] = 12.0
    with pytest.raises(ValueError, match=r"tank\.vehicle_start = 12\.0"):
        config.from_dict(data)


def test_override_single():
    cfg = config.load(PAPER_TOML, ["load.speed=3"])
    assert cfg.load.speed == 3.0
    assert isinstance(cfg.load.speed, float)  # TOML integer promoted to the float field
    # everything else is as in the file
    base = config.load(PAPER_TOML)
    assert cfg.cable == base.cable and cfg.solver == base.solver


def test_override_several():
    cfg = config.load(
        PAPER_TOML,
        [
            "load.speed=3",
            "cable.pretension=1500.0",
            "system.model=paper",
            "cable.slack=true",
            "solver.max_iterations=7",
            "towing_wheel.radius=0.5",
        ],
    )
    assert cfg.load.speed == 3.0
    assert cfg.cable.pretension == 1500.0
    assert cfg.system.model == "paper"  # a bare word is read as a string
    assert cfg.cable.slack is True
    assert cfg.solver.max_iterations == 7
    assert cfg.towing_wheel.radius == 0.5
    assert cfg.towing_wheel.inertia == 39.2  # the rest of the section is untouched


def test_override_is_validated():
    with pytest.raises(ValueError, match=r"solver\.dt = -0\.001"):
        config.load(PAPER_TOML, ["solver.dt=-1e-3"])
    with pytest.raises(ValueError, match=r"load\.sped = 3"):
        config.load(PAPER_TOML, ["load.sped=3"])
    with pytest.raises(ValueError, match="KEY=VALUE"):
        config.load(PAPER_TOML, ["load.speed"])


def test_override_does_not_mutate_input(paper_dict):
    before = copy.deepcopy(paper_dict)
    config.apply_overrides(paper_dict, ["load.speed=4"])
    assert paper_dict == before


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["load.speed=3", "cable.pretension=4500", "system.model=paper"],
        ["mesh.remesh_band=[0.4, 1.6]", "load.torque=none", "solver.alpha=-0.3333333333333333"],
    ],
)
def test_to_toml_round_trips(overrides):
    cfg = config.load(PAPER_TOML, overrides)
    text = config.to_toml(cfg)
    back = config.from_dict(tomllib.loads(text))
    assert back == cfg
    assert config.to_toml(back) == text


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError):
        config.load(tmp_path / "nope.toml")
