"""Fault suite: a key that its model ignores is refused, naming the key and the model
that reads it (issue 22, item 4; docs/reliability.md).

"Set" means "not at its default", as for the drive's keys: data/paper.toml spells out
every default and runs on every model.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fem import config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
ELEVATOR = ROOT / "data" / "examples" / "elevator.toml"
BELT = ROOT / "data" / "examples" / "planar_belt.toml"

# the probe's five keys, each changed nothing on the axial model
ISSUE_KEYS = [
    "environment.gravity=0",
    "cable.drag_normal=0.5",
    "tank.lower_submerged=0.5",
    'vehicle.transverse="free"',
    'mesh.transverse_transfer="linear"',
]


@pytest.mark.parametrize("setting", ISSUE_KEYS)
def test_a_planar_key_on_the_axial_model_is_refused(setting):
    key = setting.split("=")[0]
    with pytest.raises(ValueError, match=rf"^{key} = .*: must be .* \(its default\): the axial"):
        config.load(PAPER, [setting])
    with pytest.raises(ValueError, match=rf"^{key} = .*the 8-DOF model .*ignores it"):
        config.load(PAPER, ["system.model=paper", setting])
    planar = config.load(PAPER, ["cable.kinematics=planar", setting])  # read there
    assert config.to_dict(planar) != config.to_dict(config.load(PAPER, ["cable.kinematics=planar"]))


# a value other than the default for each of them
OTHER = {
    "environment.gravity": "1.0",
    "environment.water_density": "1025.0",
    "cable.diameter": "0.02",
    "cable.drag_normal": "0.5",
    "cable.drag_tangential": "0.02",
    "tank.lower_submerged": "0.5",
    "tank.upper_submerged": "0.5",
    "vehicle.transverse": '"free"',
    "vehicle.volume": "1.0",
    "mesh.transverse_transfer": '"linear"',
    "mesh.transverse_momentum": "true",
    "cable.added_mass_normal": "0.5",
    "cable.added_mass_tangential": "0.5",
}


@pytest.mark.parametrize("key", config.planar_only_keys())
def test_every_planar_only_key_is_refused_on_the_axial_model(key):
    """Each of PLANAR_KEYS, set to something else than its default: the planar model reads
    them all (fem/planar_model.py) and the axial one none."""
    with pytest.raises(ValueError, match=rf"^{key} = .*: must be .*: the axial cable"):
        config.load(PAPER, [f"{key}={OTHER[key]}"])
    free = ['vehicle.transverse="free"'] if key == "vehicle.volume" else []  # a free one's
    config.load(PAPER, ["cable.kinematics=planar", *free, f"{key}={OTHER[key]}"])
    config.load(PAPER, config.reset_overrides([key]))  # at its default: accepted
    assert sorted(OTHER) == sorted(config.planar_only_keys())


def test_a_guided_vehicles_volume_is_refused_on_the_planar_cable():
    """The planar model reads a vehicle's (or mass body's) volume for a free one only: a
    guided one's weight and buoyancy are its guides'."""
    planar = ["cable.kinematics=planar"]
    with pytest.raises(ValueError, match=r"^vehicle\.volume = 3\.0: .*a guided vehicle"):
        config.load(PAPER, [*planar, "vehicle.volume=3"])
    config.load(PAPER, [*planar, "vehicle.volume=3", 'vehicle.transverse="free"'])
    with pytest.raises(ValueError, match=r"volume = 0\.02: must be 0 unless transverse = 'free'"):
        config.Body(name="M", kind="mass", mass=50.0, volume=0.02)
    config.Body(name="M", kind="mass", mass=50.0, volume=0.02, transverse="free")


def test_the_8dof_model_refuses_a_mesh():
    with pytest.raises(ValueError, match=r"^mesh\.elements_per_span = 64: .*8-DOF model has no"):
        config.load(PAPER, ["system.model=paper", "mesh.elements_per_span=64"])
    with pytest.raises(ValueError, match=r"^mesh\.mass_matrix = 'consistent'"):
        config.load(PAPER, ["system.model=paper", "mesh.mass_matrix=consistent"])
    config.load(PAPER, ["system.model=paper"])  # paper.toml's mesh is the default one


def test_a_custom_system_refuses_the_towing_loops_sections():
    with pytest.raises(ValueError, match=r"^vehicle\.mass = 3\.0: .*a custom system ignores"):
        config.load(ELEVATOR, ["vehicle.mass=3"])
    with pytest.raises(ValueError, match=r"^tank\.length = 10\.0: .*a custom system ignores"):
        config.load(ELEVATOR, ["tank.length=10"])


def test_a_custom_systems_planar_keys_are_refused_on_the_axial_cable():
    flat = ["cable.drag_normal=1.2", "cable.drag_tangential=0.01", "environment.gravity=9.81"]
    # since issue 26 the axial cable reads a custom system's span angles (the weight along
    # inclined spans) and gravity; the water's drag stays the planar cable's
    cfg = config.load(BELT, ["cable.kinematics=axial", *flat])
    assert cfg.spans[1].angle == pytest.approx(3.14159, abs=1e-5)
    with pytest.raises(ValueError, match=r"^cable\.drag_normal = 2\.0: .*axial cable"):
        config.load(BELT, ["cable.kinematics=axial", *flat, "cable.drag_normal=2"])


def test_studies_that_set_such_keys_deliberately_still_build(tmp_path):
    """studies.paper sets the mesh for the continuum models only, and a --set that only
    the planar model of `--model fe,planar` reads is kept from the axial one; so does the
    convergence study for its 8-DOF run, and the Campbell study's axial model drops the
    planar keys of its overrides."""
    from studies import paper
    from studies.campbell import CampbellConfig

    for models, sets in (
        (["paper", "fe"], ["load.hold_time=1.5"]),
        (["fe", "planar"], ["cable.drag_normal=0", "cable.drag_tangential=0"]),
        (["paper", "fe", "planar"], ["environment.gravity=5", "mesh.mass_matrix=consistent"]),
    ):
        for m in models:
            over = config.shared_overrides(m, models, sets)
            study = paper.PaperStudy(model=m, overrides=tuple(over), out=str(tmp_path / f"{m}.h5"))
            cfgs = paper.validate(study)
            cfg = next(iter(cfgs.values()))
            assert cfg.mesh.elements_per_span == (16 if m == "paper" else 64)
            if "cable.drag_normal=0" in sets:  # read by the planar model only
                assert cfg.cable.drag_normal == (0.0 if m == "planar" else 1.2)
    # a key none of the models reads is still refused
    with pytest.raises(ValueError, match=r"environment\.gravity = 5\.0"):
        over = config.shared_overrides("fe", ["paper", "fe"], ["environment.gravity=5"])
        paper.validate(
            paper.PaperStudy(model="fe", overrides=tuple(over), out=str(tmp_path / "x.h5"))
        )
    # the convergence study's 8-DOF run beside the planar meshes
    from studies import convergence

    conv = convergence.ConvergenceConfig(
        model="planar", overrides=("environment.gravity=5", "mesh.mass_matrix=consistent"),
        out=str(tmp_path / "conv.h5"), progress=False,
    )  # fmt: skip
    *meshes, eight = convergence.validate(conv)
    assert all(c.environment.gravity == 5.0 and c.mesh.mass_matrix == "consistent" for c in meshes)
    assert eight.system.model == "paper" and eight.environment.gravity == 9.81
    cc = CampbellConfig(overrides=("environment.gravity=5",), out=str(tmp_path / "c.h5"))
    assert cc.config(3500.0, 5.0).environment.gravity == 5.0
    assert cc.config(3500.0, 5.0, planar=False).environment.gravity == 9.81
