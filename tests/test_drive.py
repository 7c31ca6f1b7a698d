"""The drive (fem/drive.py): config, shapers, sampling with a zero-order hold, limits, noise,
the energy audit under a held torque, both models, and the linearisation (fem/linearise.py).

The four verification problems of the control (shaping, critical gain, rigid PI loop,
anti-windup) are in tests/test_control.py.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import control_tolerances as tol
import numpy as np
import pytest

from fem import config
from fem import drive as drv
from fem.linearise import linearise, shaping_modes
from fem.paper_model import PaperModel
from studies.exact import control as exact
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"


def paper_cfg(*sets: str) -> config.Config:
    return config.load(PAPER, ['system.model="paper"', "output.every=1", *sets])


PI = ('drive.controller="pi"', "drive.kp=2000.0", "drive.ki=1000.0")


# ---------------------------------------------------------------------------- config


def test_default_drive_is_todays_feedforward():
    cfg = config.load(PAPER)
    assert not cfg.drive.active
    m = PaperModel(paper_cfg())
    assert not any(f.key.startswith("drive/") for f in m.layout.fields)
    for t in (0.0, 0.3, 1.0, 2.5, 4.7, 7.0):
        assert m.applied_torque(t) == m.torque(t)  # the same operations: bit for bit


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (["drive.kp=-1.0"], "drive.kp"),
        (['drive.controller="pi"', "drive.torque_limit=-1.0"], "drive.torque_limit"),
        (['drive.controller="pi"', "drive.torque_rate_limit=inf"], "torque_rate_limit"),
        (['drive.controller="pi"', "drive.sample_period=0.0015"], "drive.sample_period"),
        (['drive.controller="pi"', "drive.kd=1.0"], "drive.kd"),
        (['drive.controller="pid"', "drive.derivative_filter=0.0"], "drive.derivative_filter"),
        # issue 24: a limit applies to the feed-forward too, but needs something to limit
        (["drive.torque_limit=100.0", 'load.torque="none"'], "drive.torque_limit"),
        (['drive.shaper="zv"', "drive.shaper_frequency=[1.0]"], "drive.shaper_damping"),
        (['drive.shaper="zv"', "drive.shaper_frequency=[-1.0]"], "drive.shaper_frequency"),
        (['drive.shaper="zvx"'], "drive.shaper"),
        (["drive.shaper_tolerance=0.7"], "drive.shaper_tolerance"),
        (['drive.controller="pi"', 'load.torque="none"'], "drive.controller"),
        (["drive.gain=1.0"], "drive.gain"),
    ],
)
def test_bad_drive_values_name_the_key(sets, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        config.load(PAPER, sets)


def test_drive_section_round_trips_through_toml():
    import tomllib

    cfg = config.load(
        PAPER,
        [*PI, "drive.torque_rate_limit=5e3", 'drive.shaper="zvd"', "drive.shaper_frequency=[0.6]",
         "drive.shaper_damping=[0.3]", "drive.sample_period=0.002"],
    )  # fmt: skip
    assert config.from_dict(tomllib.loads(config.to_toml(cfg))) == cfg
    assert config.load(PAPER).drive.torque_limit == 0.0  # no limit


def test_drive_errors_of_the_models():
    # a shaper longer than the ramp it must fit in
    with pytest.raises(ValueError, match="load.ramp_time"):
        PaperModel(
            paper_cfg(
                'drive.shaper="zvd"', "drive.shaper_frequency=[0.2]", "drive.shaper_damping=[0.0]"
            )
        )
    # a vehicle measurement in a system without that body
    from fem.cable_model import CableModel

    cfg = config.load(
        ROOT / "data" / "examples" / "drum_vehicle.toml", [*PI, 'drive.vehicle="car"']
    )
    with pytest.raises(ValueError, match="drive.vehicle"):
        CableModel(cfg)


# --------------------------------------------------------------------------- shapers


@pytest.mark.parametrize("z", [0.0, 0.05, 0.39])
def test_shapers_against_independent_closed_forms(z):
    f = 0.8
    for mine, theirs in (
        (drv.zv(f, z), exact.zv_impulses(f, z)),
        (drv.zvd(f, z), exact.zvd_impulses(f, z)),
    ):
        np.testing.assert_allclose(mine.times, theirs[0], rtol=tol.SHAPER_RTOL, atol=1e-300)
        np.testing.assert_allclose(mine.amplitudes, theirs[1], rtol=tol.SHAPER_RTOL)
        assert math.isclose(mine.amplitudes.sum(), 1.0, rel_tol=tol.SHAPER_RTOL)
        assert mine.sensitivity(f, z)[0] < tol.SHAPER_ZERO_ATOL
        ratios = np.linspace(0.5, 1.5, 11) * f
        np.testing.assert_allclose(
            mine.sensitivity(ratios, z), exact.residual_vibration(*theirs, ratios, z), atol=1e-13
        )
    # ZVD: V and dV/dw vanish at the design frequency (ZV's slope does not)
    h = 1e-4 * f
    zvd, zv = drv.zvd(f, z), drv.zv(f, z)
    assert zvd.sensitivity(f + h, z)[0] < 1e-6 < zv.sensitivity(f + h, z)[0]


def test_convolved_shaper_cancels_every_mode():
    s = drv.shaper("zv", [(0.6, 0.3), (2.4, 0.09), (3.5, 0.05)])
    assert len(s.times) == 8 and math.isclose(s.amplitudes.sum(), 1.0)
    assert math.isclose(s.duration, sum(drv.zv(f, z).duration for f, z in s.modes))
    for f, z in s.modes:
        assert s.sensitivity(f, z)[0] < 1e-13
        np.testing.assert_allclose(
            s.sensitivity(f, z), exact.residual_vibration(s.times, s.amplitudes, f, z), atol=1e-15
        )


def test_ei_shaper_conditions_and_published_fit():
    Vt = 0.05
    # undamped: the closed form
    s = drv.ei(1.0, 0.0, Vt)
    np.testing.assert_allclose(s.amplitudes, [(1 + Vt) / 4, (1 - Vt) / 2, (1 + Vt) / 4])
    for z in (0.1, 0.39):
        s = drv.ei(1.0, z, Vt)
        assert abs(s.sensitivity(1.0, z)[0] - Vt) < tol.EI_CONDITION_ATOL
        h = 1e-5
        slope = (s.sensitivity(1.0 + h, z)[0] - s.sensitivity(1.0 - h, z)[0]) / (2 * h)
        assert abs(slope) < 1e-6
        W = np.linspace(0.6, 1.4, 8001)
        sens = s.sensitivity(W, z)
        assert sens.min() < 1e-3 and sens[W < 1].min() < 1e-3 and sens[W > 1].min() < 1e-3
    # Singhose, Seering and Singer's fit of the damped EI (z <= 0.3), z = 0.1, V = 0.05
    z, V = 0.1, Vt
    A1 = 0.24968 + 0.24961 * V + 0.80008 * z + 1.23328 * V * z + 0.49599 * z**2 + 3.17316 * V * z**2
    A3 = 0.25149 + 0.21474 * V - 0.83249 * z + 1.41498 * V * z + 0.85181 * z**2 - 4.90094 * V * z**2
    t2 = (
        0.49990 + 0.46159 * V * z + 4.26169 * V * z**2 + 1.75601 * V * z**3
        + 8.57843 * V**2 * z - 108.644 * V**2 * z**2 + 336.989 * V**2 * z**3
    )  # fmt: skip
    s = drv.ei(1.0, z, V)
    assert abs(s.amplitudes[0] - A1) < tol.EI_FIT_ATOL
    assert abs(s.amplitudes[2] - A3) < tol.EI_FIT_ATOL
    assert abs(s.times[1] - t2) < tol.EI_FIT_ATOL


def test_shaped_reference_ends_its_ramp_in_time_and_travels_as_far():
    cfg = paper_cfg(
        'drive.shaper="zv"', "drive.shaper_frequency=[0.8]", "drive.shaper_damping=[0.2]"
    )
    d = PaperModel(cfg).drive
    ld = cfg.load
    assert d.reference(ld.ramp_time)[1] == pytest.approx(ld.speed, rel=1e-14)
    assert d.reference(0.999 * ld.ramp_time)[1] < ld.speed
    t_end = 2 * ld.ramp_time + ld.hold_time
    x, v, a = d.reference(t_end + 0.1)
    assert v == 0.0 and a == 0.0
    assert x == pytest.approx(ld.speed * (ld.ramp_time + ld.hold_time), rel=1e-13)


def test_default_shaper_modes_from_the_eigen_analysis():
    """The shaper's default modes are the loop's, at the cruise position, ranked by what
    the unshaped ramp leaves in the vehicle's speed: the carriage mode first."""
    modes = shaping_modes(paper_cfg('drive.shaper="zv"'), PaperModel, 3)
    f = [m[0] for m in modes]
    assert f[0] == pytest.approx(0.625, abs=0.01) and modes[0][1] == pytest.approx(0.39, abs=0.01)
    assert (
        sorted(f) == f
        and f[1] == pytest.approx(2.4, abs=0.1)
        and f[2] == pytest.approx(3.5, abs=0.1)
    )


# ------------------------------------------------------------------ sampled controller


def _short(*sets: str, t_end: float = 0.3):
    return run(paper_cfg(*sets, f"solver.t_end={t_end!r}"))


def test_zero_order_hold_at_the_sample_period():
    res = _short(*PI, "drive.sample_period=0.005")
    T, Tw = res.data["drive/torque_command"], res.data["W1/torque"]
    np.testing.assert_array_equal(T, Tw)  # what the wheel gets is the held command
    steps = np.round(res.time / 1e-3).astype(int)
    changes = steps[1:][np.diff(T) != 0.0]
    assert len(changes) > 10 and np.all(changes % 5 == 0)


def test_torque_and_rate_limits_and_saturation_flag():
    lim, rate = 150.0, 500.0  # the feed-forward alone rises at up to 1580 N m/s
    res = _short(*PI, f"drive.torque_limit={lim}", f"drive.torque_rate_limit={rate}", t_end=1.0)
    T, sat = res.data["drive/torque_command"], res.data["drive/saturation"]
    assert np.abs(T).max() <= lim
    assert np.abs(np.diff(T)).max() <= rate * 1e-3 * (1 + 1e-12)
    dem = res.data["drive/torque_demand"]
    limited = np.abs(dem) > lim
    assert np.all(sat[limited] & drv.SAT_LIMIT)
    assert np.any(sat & drv.SAT_RATE) and np.any(sat == 0)


def test_sensor_noise_is_seeded_and_has_its_standard_deviation():
    sigma = 0.01
    a = _short(*PI, f"drive.noise={sigma}", "drive.seed=7")
    b = _short(*PI, f"drive.noise={sigma}", "drive.seed=7")
    c = _short(*PI, f"drive.noise={sigma}", "drive.seed=8")
    np.testing.assert_array_equal(a.data["vehicle/velocity"], b.data["vehicle/velocity"])
    assert not np.array_equal(a.data["vehicle/velocity"], c.data["vehicle/velocity"])
    noise = a.data["drive/measured_speed"][1:] - a.data["vehicle/velocity"][1:]
    n = len(noise)
    assert abs(noise.std() - sigma) < tol.NOISE_SIGMAS * sigma / math.sqrt(2 * n)


def test_energy_audit_closes_at_second_order_under_a_held_torque():
    """The held torque enters each step whole (the acceleration jumps with it): the audit's
    residual is O(dt^2) as for a continuous torque, not O(dt)."""
    res = []
    for dt in (2e-3, 1e-3):
        r = run(paper_cfg(*PI, f"solver.dt={dt!r}", "solver.t_end=2.0", "output.every=100"))
        assert r.summary["audit_relative"] < tol.AUDIT_CONTROL_RTOL
        res.append(abs(r.audit.residual))
    assert res[0] / res[1] > tol.AUDIT_ORDER_MIN


def test_continuum_coarse_limit_matches_the_8dof_model_under_pi():
    sets = [*PI, "solver.t_end=3.0", "output.every=10"]
    a = run(paper_cfg(*sets))
    b = run(config.load(PAPER, ["mesh.elements_per_span=2", 'mesh.mass_matrix="paper"', *sets]))
    dv = np.abs(a.data["vehicle/velocity"] - b.data["vehicle/velocity"]).max()
    assert dv < tol.COARSE_CONTROL_ATOL
    np.testing.assert_allclose(
        a.data["drive/torque_command"], b.data["drive/torque_command"], rtol=0, atol=1.0
    )


# --------------------------------------------------------------------- linearisation


def test_linearisation_rigid_mode_and_sampled_limit():
    m = PaperModel(paper_cfg(*PI))
    lin = linearise(m)
    assert lin.A.shape == (17, 17) and lin.state_names[-1] == "integrator"
    # open loop: the rigid rotation is a double zero (position, and speed without drag at
    # rest); the integrator on the vehicle speed leaves one zero (the rotation's position)
    open_loop = np.linalg.eigvals(lin.plant()[0])
    assert np.sum(np.abs(open_loop) < tol.DOUBLE_ZERO_ATOL) == 2
    closed = lin.eigenvalues()
    assert np.sum(np.abs(closed) < tol.SIMPLE_ZERO_ATOL) == 1
    # sampled-data eigenvalues approach the continuous ones at first order in Ts
    j = np.argmin(np.abs(closed - lin.modes()[2].eigenvalue))
    errs = []
    for Ts in (4e-3, 2e-3, 1e-3):
        s = lin.sampled_eigenvalues(Ts)
        errs.append(np.abs(s - closed[j]).min())
    lo, hi = tol.SAMPLED_ORDER
    assert lo < errs[0] / errs[1] < hi and lo < errs[1] / errs[2] < hi


def test_controller_matrices_match_the_sampled_law():
    """The continuous controller of the linearisation is the limit of drive.sample: a PID
    fed a measured speed y(t) = sin(t) from rest, at Ts = 1e-4, gives the torque of
    xc' = Ac xc + Bc y, u = Cc xc + Dc y to O(Ts)."""
    cfg = paper_cfg('drive.controller="pid"', "drive.kp=3.0", "drive.ki=2.0", "drive.kd=0.5",
                    "drive.feedforward=false", 'load.torque="feedforward"', "load.speed=0.0",
                    "drive.derivative_filter=0.05", "solver.dt=1e-4")  # fmt: skip
    m = PaperModel(cfg)
    d = m.drive
    Ac, Bc, Cc, Dc = d.controller_matrices()
    from scipy.integrate import solve_ivp

    Ts, t_end = 1e-4, 2.0
    ts = np.arange(0.0, t_end + Ts / 2, Ts)
    v = np.zeros(8)
    d.data.state[:] = 0.0
    u_s = []
    for t in ts:
        v[2] = math.sin(t)
        drv.sample(d.data, t, np.zeros(8), v)  # q: no schedule reads it
        u_s.append(d.data.state[drv.S_HELD])
    # the continuous filter starts at w = y(0) = 0, the integrator at 0
    sol = solve_ivp(lambda t, x: Ac @ x + Bc[:, 0] * math.sin(t), (0, t_end), np.zeros(2),
                    t_eval=ts, rtol=1e-10, atol=1e-12)  # fmt: skip
    u_c = Cc[0] @ sol.y + Dc[0, 0] * np.sin(ts)
    assert np.abs(np.array(u_s) - u_c).max() < 50 * Ts * np.abs(u_c).max()


def test_the_drive_is_part_of_the_models_data():
    """What a third model needs: a DriveData field and the three kernels' calls."""
    m = PaperModel(paper_cfg(*PI))
    assert isinstance(m.data.drive, drv.DriveData)
    assert m.data.drive.accel[6] == pytest.approx(1.0 / m.cfg.towing_wheel.inertia)
    d2 = dataclasses.replace(m.cfg.drive, measure="wheel")
    w = PaperModel(dataclasses.replace(m.cfg, drive=d2)).drive
    assert w.meas_dof[0] == 6 and w.meas_gain[0] == m.cfg.towing_wheel.radius


def test_planar_model_takes_the_drive():
    """The planar cable (cable.kinematics = "planar") runs the same drive: with gravity and
    drag off its histories under PI feedback are the axial model's to round-off."""
    from fem.cable_model import CableModel
    from fem.planar_model import PlanarModel

    over = ["mesh.elements_per_span=8", "solver.t_end=0.6", "output.every=5", *PI]
    flat = ["environment.gravity=0", "cable.drag_normal=0", "cable.drag_tangential=0"]
    ax = run(config.load(PAPER, over), model=None)
    cfg_pl = config.load(PAPER, [*over, "cable.kinematics=planar", *flat])
    pl = run(cfg_pl, model=PlanarModel(cfg_pl))
    assert isinstance(PlanarModel(cfg_pl).data.drive, drv.DriveData)
    for k in ("vehicle/velocity", "drive/torque_command", "drive/integrator"):
        scale = np.abs(ax.data[k]).max()
        assert np.abs(pl.data[k] - ax.data[k]).max() <= tol.PLANAR_RTOL * scale, k
    assert isinstance(CableModel(config.load(PAPER, over)).drive, drv.Drive)
