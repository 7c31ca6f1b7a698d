"""The rope's drag in the drive (issue 24, "Designs that hold on the rig").

The feed-forward torque is the rigid loop's inverse dynamics of the reference speed; in water
the planar model also drags the rope along its submerged length, and a feed-forward without
that drag left the vehicle 3.2 % short of its distance and the shaped cruise drifting down at
23 mm/s^2 (docs/theory.md, 6.1). These tests hold the feed-forward to the drag the model
applies, and the validation case and the shaped drive to the issue's targets.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from planar_systems import PAPER

from fem import config
from fem import drive as fd
from fem.cable_model import CableModel
from fem.loading import rope_drag_coefficient
from fem.planar_model import PlanarModel
from studies.run import run

COARSE = ["mesh.elements_per_span=6"]
PLANAR = ["cable.kinematics=planar", *COARSE]
# the README's three-mode ZV shaper (docs/control.md): smooth enough that the cruise is a
# steady motion at V to 4e-4 (measured at this mesh: 1.99937 .. 1.99973 m/s)
SHAPED = [
    "drive.shaper=zv",
    "drive.shaper_modes=3",
    "load.ramp_time=2.8",
    "solver.t_end=7.6",
]

# The model's tangential drag is on the current chord length l = h (1 + eps) and on the chord's
# component of the velocity: over the cruise the lower run's strain is (T - T0)/EA ~ 1e-5 and
# its slope ~ 1e-3 (so cos ~ 1 - 5e-7); the vehicle's speed varies by 2e-4 over the cruise
# and the rope's speed differs from it by the spans' strain rates (~1e-5). 1e-3 covers these
# with margin and catches a drag off by pi, by 1/2 or by the submerged fraction.
DRAG_RTOL = 1e-3

# Issue 24's targets on the planar validation case in water.
DISPLACEMENT_RTOL = 5e-3  # of the paper's 8.005 m
RIPPLE_MAX = 3e-3  # peak to peak over the cruise, relative to V (docs/control.md)
CRUISE_MEAN_RTOL = 2e-3  # the shaped cruise's mean speed, relative to V
# The unshaped validation case rings at the loop's first mode (0.51 Hz, a period as long as
# the 2 s cruise), which leaves the axial model's own cruise mean 0.197 % above V (the paper's
# 1.2 %): the planar cable's is held to the axial one's instead. Its sag moves the mean by
# +0.02 % (dry planar against axial, 1500 N, default mesh); 5e-4 of V is that twice over, and
# far below the rope drag's -2.2 % without the feed-forward term.
CRUISE_MEAN_VS_AXIAL = 5e-4
PAPER_DISPLACEMENT = 8.005  # m, the paper's validation case (BRIEF section 5)

# at 1500 N span a is compressed while braking, in both models (docs/validation.md, 5)
COMPRESSED = pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")


def _cruise_drag(res, cfg) -> tuple[float, float]:
    """(rope, vehicle) drag coefficient measured in a run, N s^2/m^2: each drag's mean work
    rate over the cruise divided by the mean of v^3 (P = F v = c v^3 for F = c v|v|)."""
    t = res.time
    t0, t1 = fd.cruise_window(cfg)
    cruise = (t >= t0 + 1e-9) & (t <= t1 + 1e-9)
    tc = t[cruise]
    v3 = float(np.trapezoid(res.data["vehicle/velocity"][cruise] ** 3, tc) / (tc[-1] - tc[0]))
    out = []
    for key in ("audit/work/hydrodynamic_drag", "audit/work/drag"):
        w = res.data[key][cruise]
        out.append(-(w[-1] - w[0]) / (tc[-1] - tc[0]) / v3)
    return out[0], out[1]


@COMPRESSED
@pytest.mark.parametrize("pretension", [1500.0, 3500.0])
def test_feedforward_drag_is_the_drag_the_planar_model_applies(pretension):
    """Runs the planar loop in water at a steady cruise and reads both drags' work rates from
    the energy audit: the feed-forward's coefficient is their sum, the rope's part is the
    submerged rope's. Before issue 24 the feed-forward had the vehicle's 15.4 alone, 10.7 short."""
    cfg = config.load(PAPER, [*PLANAR, *SHAPED, f"cable.pretension={pretension}"])
    model = PlanarModel(cfg)
    res = run(cfg, model=model)
    rope, vehicle = _cruise_drag(res, cfg)
    (law,) = model.torque.values()
    c = cfg.cable
    # independently of fem.loading: the lower run (spans a + b, 40 m) is under water, the
    # upper run in air (tank.lower_submerged = 1, upper_submerged = 0)
    expected_rope = 0.5 * 1000.0 * c.drag_tangential * math.pi * c.diameter * 40.0
    assert rope == pytest.approx(expected_rope, rel=DRAG_RTOL)
    assert vehicle == pytest.approx(cfg.vehicle.drag_coefficient, rel=DRAG_RTOL)
    assert law.drag_coefficient == pytest.approx(rope + vehicle, rel=DRAG_RTOL)


def test_rope_drag_scales_with_the_submerged_fraction():
    """Half the lower run under water and the whole upper run: (20 + 40) m of rope."""
    over = [*PLANAR, "tank.lower_submerged=0.5", "tank.upper_submerged=1.0"]
    cfg = config.load(PAPER, over)
    model = PlanarModel(cfg)
    (law,) = model.torque.values()
    c = cfg.cable
    per_m = 0.5 * cfg.environment.water_density * c.drag_tangential * math.pi * c.diameter
    assert law.drag_coefficient - cfg.vehicle.drag_coefficient == pytest.approx(per_m * 60.0)
    # nothing under water (or no water): the vehicle's alone, as the axial model
    dry = PlanarModel(config.load(PAPER, [*PLANAR, "environment.water_density=0"]))
    assert next(iter(dry.torque.values())).drag_coefficient == cfg.vehicle.drag_coefficient


@pytest.mark.parametrize(
    "drive",
    [
        [],
        ["drive.controller=pi", "drive.kp=2500", "drive.ki=1250"],
        ["drive.shaper=zv", "drive.shaper_frequency=[1.5]", "drive.shaper_damping=[0.0]"],
    ],
    ids=["feedforward", "pi", "shaper"],
)
def test_every_drive_mode_takes_the_rope_drag(drive):
    """The kernels' torque row and the drive's own parameters (the feedback's and the
    shaper's feed-forward, fem.drive P_CD) carry the same coefficient, the rope's included."""
    cfg = config.load(PAPER, [*PLANAR, *drive])
    model = PlanarModel(cfg)
    (law,) = model.torque.values()
    submerged = {n: g.submerged for n, g in model.geometry.items()}
    total = cfg.vehicle.drag_coefficient + rope_drag_coefficient(cfg, model.span_cfgs, submerged)
    assert law.drag_coefficient == total
    assert model.data.torque_par[0, 2] == total
    assert model.drive.data.par[fd.P_CD] == total


@COMPRESSED
@pytest.mark.parametrize("pretension", [1500.0, 3500.0])
def test_planar_validation_in_water_travels_the_papers_distance(pretension):
    """Issue 24: 7.75 m against 8.005 m before; within 0.5 % with the rope's drag. The
    cruise mean was 1.960 m/s against the axial model's 2.004."""
    cfg = config.load(PAPER, [*PLANAR, f"cable.pretension={pretension}"])
    s = run(cfg).summary
    d = s["final_displacement"]
    assert abs(d / PAPER_DISPLACEMENT - 1.0) <= DISPLACEMENT_RTOL, d
    axial = run(config.load(PAPER, [*COARSE, f"cable.pretension={pretension}"])).summary
    dv = s["cruise_speed_mean"] - axial["cruise_speed_mean"]
    assert abs(dv) <= CRUISE_MEAN_VS_AXIAL * cfg.load.speed, dv


def test_shaped_drive_ripple_on_the_planar_cable_in_water():
    """Issue 24: the three-mode ZV shaper gave 2.27 % ripple on the planar cable in water
    (the cruise drifting down under the rope's drag), 0.0074 % on the axial model; its cruise
    mean is within 0.2 % of V."""
    cfg = config.load(PAPER, [*PLANAR, *SHAPED])
    s = run(cfg).summary
    ripple = (s["cruise_speed_max"] - s["cruise_speed_min"]) / cfg.load.speed
    assert ripple <= RIPPLE_MAX, ripple
    mean = s["cruise_speed_mean"] / cfg.load.speed - 1.0
    assert abs(mean) <= CRUISE_MEAN_RTOL, mean  # was -2.95 %


def test_axial_model_feedforward_unchanged(monkeypatch):
    """The axial model has no water: its drag coefficient is the bodies' alone, and a short
    run's final state is bit for bit that of a run whose rope drag term is forced to zero."""
    over = ["mesh.elements_per_span=6", "solver.t_end=0.3"]
    cfg = config.load(PAPER, over)
    model = CableModel(cfg)
    (law,) = model.torque.values()
    assert law.drag_coefficient == sum(b.drag_coefficient for b in model.bodies)
    a = run(cfg, model=model)

    import fem.cable_model as cm

    real = cm.feedforward_laws

    def no_rope(*args, **kw):
        kw["rope_drag"] = 0.0
        return real(*args, **kw)

    monkeypatch.setattr(cm, "feedforward_laws", no_rope)
    b = run(cfg, model=CableModel(cfg))
    for k in a.data:
        assert np.array_equal(a.data[k], b.data[k]), k
