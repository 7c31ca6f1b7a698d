"""Small planar-cable systems for the tests, built as configs (no files)."""

from __future__ import annotations

import math
from pathlib import Path

from fem import config
from fem.config import Config
from fem.planar_model import PlanarModel

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"

EA = 1.362e6  # N, the paper's cable
MU = 0.2202  # kg/m
AREA = 2.27e-4  # m^2
E = 6.0e9  # Pa


def cable(**kw) -> dict:
    c = {
        "youngs_modulus": E,
        "area": AREA,
        "density": 970.0,
        "retardation_time": 0.0,
        "pretension": 3500.0,
        "kinematics": "planar",
    }
    return c | kw


def custom(bodies, spans, *, cable_kw=None, env=None, mesh=None, output=None) -> Config:
    d = {
        "system": {"kind": "custom", "model": "fe"},
        "cable": cable(**(cable_kw or {})),
        "load": {"torque": "none"},
        "mesh": {"mass_matrix": "lumped"} | (mesh or {}),
        "environment": {"gravity": 9.81, "water_density": 1000.0} | (env or {}),
        "output": {"fields": "full"} | (output or {}),
        "bodies": bodies,
        "spans": spans,
    }
    return config.from_dict(d)


def fixed_span(
    length=40.0, n=32, *, end="anchor", angle=0.0, submerged=0.0, cable_kw=None, env=None, mesh=None
) -> PlanarModel:
    """One span from an anchor to an anchor (or to a point mass moving along the span)."""
    bodies = [{"name": "A", "kind": "anchor"}]
    if end == "anchor":
        bodies.append({"name": "B", "kind": "anchor"})
    else:
        bodies.append({"name": "B", "kind": "mass", "mass": 10.0})
    spans = [
        {
            "name": "s",
            "start": "A",
            "end": "B",
            "length": length,
            "elements": n,
            "angle": angle,
            "submerged": submerged,
        }
    ]
    return PlanarModel(custom(bodies, spans, cable_kw=cable_kw, env=env, mesh=mesh))


def moving_span(length=40.0, n=32, *, radius=0.4, inertia=10.0, cable_kw=None, env=None, mesh=None):
    """A belt over two pulleys on fixed axles: span 's' from 'in' to 'out' and the return
    span 'back'.  Material flows into 's' at 'in' and out at 'out' as the wheels turn;
    the two spans' tensions balance on each wheel, so the belt runs at constant speed."""
    bodies = [
        {"name": "in", "kind": "pulley", "radius": radius, "inertia": inertia},
        {"name": "out", "kind": "pulley", "radius": radius, "inertia": inertia},
    ]
    spans = [
        {"name": "s", "start": "in", "end": "out", "length": length, "elements": n},
        {
            "name": "back",
            "start": "out",
            "end": "in",
            "length": length,
            "elements": n,
            "angle": math.pi,
        },
    ]
    return PlanarModel(custom(bodies, spans, cable_kw=cable_kw, env=env, mesh=mesh))


def mixed_system(n=4, *, slack=False, cable_kw=None, mesh=None) -> PlanarModel:
    """Every kind of node: anchor, free point mass, pulley on a carriage, fixed-axle
    pulley; inclined, submerged and dry spans."""
    bodies = [
        {"name": "A", "kind": "anchor"},
        {"name": "M", "kind": "mass", "mass": 50.0, "transverse": "free", "volume": 0.02},
        {
            "name": "P",
            "kind": "pulley",
            "radius": 0.4,
            "inertia": 3.0,
            "mass": 80.0,
            "stiffness": 1e4,
            "damping": 1e3,
            "force": 7000.0,
            "drag_coefficient": 2.0,
        },
        {"name": "Q", "kind": "pulley", "radius": 0.3, "inertia": 2.0},
    ]
    spans = [
        {"name": "s1", "start": "A", "end": "M", "length": 6.0, "angle": 0.3, "submerged": 1.0},
        {"name": "s2", "start": "M", "end": "P", "length": 5.0, "angle": 0.3, "submerged": 0.4},
        {
            "name": "s3",
            "start": "P",
            "end": "Q",
            "length": 7.0,
            "angle": 2.9,
            "start_sign": -1,
            "end_wrap": -1,
        },
    ]
    ck = {"retardation_time": 1e-3, "slack": slack} | (cable_kw or {})
    return PlanarModel(
        custom(bodies, spans, cable_kw=ck, mesh={"elements_per_span": n} | (mesh or {}))
    )


def towing_loop(*overrides: str) -> PlanarModel:
    return PlanarModel(config.load(PAPER, ["cable.kinematics=planar", *overrides]))
