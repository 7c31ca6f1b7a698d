"""Config keys of the planar cable: defaults, validation with the field named, and the
model they select."""

from __future__ import annotations

import pytest
from planar_systems import PAPER

from fem import config
from fem.cable_model import CableModel
from fem.planar_model import PlanarModel


def test_defaults_are_the_brief_values():
    c = config.Config()
    assert c.cable.kinematics == "axial"
    assert (c.cable.diameter, c.cable.drag_normal, c.cable.drag_tangential) == (0.017, 1.2, 0.01)
    assert (c.environment.gravity, c.environment.water_density) == (9.81, 1000.0)
    assert (c.tank.lower_submerged, c.tank.upper_submerged) == (1.0, 0.0)
    assert c.vehicle.transverse == "guided"
    assert c.mesh.transverse_transfer == "cubic" and c.mesh.transverse_momentum is False
    assert config.load(PAPER) == c  # data/paper.toml states the same defaults


@pytest.mark.parametrize(
    "override, field",
    [
        ("cable.kinematics=spatial", "kinematics"),
        ("cable.diameter=0", "diameter"),
        ("cable.drag_normal=-1", "drag_normal"),
        ("environment.gravity=-9.81", "gravity"),
        ("environment.water_density=-1", "water_density"),
        ("tank.lower_submerged=1.5", "lower_submerged"),
        ("tank.upper_submerged=-0.1", "upper_submerged"),
        ("vehicle.transverse=loose", "transverse"),
        ("vehicle.volume=-1", "volume"),
        ("mesh.transverse_transfer=quintic", "transverse_transfer"),
        ("environment.wind=3", "wind"),
    ],
)
def test_bad_values_name_the_field(override, field):
    with pytest.raises(ValueError, match=field):
        config.load(PAPER, [override])


def test_planar_needs_the_continuum_model_and_not_paper_lumping():
    with pytest.raises(ValueError, match="kinematics"):
        config.load(PAPER, ["cable.kinematics=planar", "system.model=paper"])
    with pytest.raises(ValueError, match="mass_matrix"):
        config.load(PAPER, ["cable.kinematics=planar", "mesh.mass_matrix=paper"])


def test_custom_span_and_body_keys():
    with pytest.raises(ValueError, match="submerged"):
        config.Span(name="s", start="a", end="b", length=1.0, submerged=2.0)
    with pytest.raises(ValueError, match="transverse"):
        config.Body(name="p", kind="pulley", radius=0.1, inertia=1.0, transverse="free")


def test_kinematics_selects_the_model():
    cfg = config.load(PAPER, ["cable.kinematics=planar", "mesh.elements_per_span=4"])
    assert PlanarModel(cfg).ndof == 5 + 3 * 2 * 3
    with pytest.raises(ValueError, match="planar"):
        CableModel(cfg)
