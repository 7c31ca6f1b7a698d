"""studies.robust (issue 24): the uncertainty box's overrides, the worst-corner search against
brute force, the two-degree-of-freedom drive's check, exit codes and bad input."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from fem import config
from studies import robust
from studies.control import case_metrics
from studies.robust import Design, RobustConfig

# the two-degree-of-freedom design the study recommends (docs/control.md, "Robust design")
HOLD = 1.0  # s of cruise in the unit tests (the study's default is the whole travel)
DT = 0.002  # s: the unit tests' step (the study's is 1 ms)
TWO_DOF = Design(ramp=3.6, shaper="zvd", modes=1, controller="pi_wheel", kp=30000.0, ki=15000.0)


def _tiny(tmp_path, **kw) -> RobustConfig:
    base = dict(
        ramp_times=(4.0,), shapers=(("zvd", 1),), feedback=(("pi_wheel", 30000.0, 15000.0),),
        parameters=("stiffness", "mass"), two_dof=False, confirm=(), prune=False, workers=1,
        out=str(tmp_path / "r.h5"), progress=False, hold_time=HOLD, dt=DT,
    )  # fmt: skip
    return RobustConfig(**(base | kw))


def test_a_corner_moves_the_loop_and_keeps_the_feedforwards_nominal_model():
    sets = robust.corner_sets("paper", tuple(robust.PARAMETERS), (-1, 1, 1, -1), ff_drag=15.4)
    cfg = config.load("paper", sets)
    # by hand: the paper's 1e4 N/m, 2e3 N s/m, 1200 kg and 15.4 N s^2/m^2
    assert cfg.towing_wheel.carriage_stiffness == cfg.guide_wheel.carriage_stiffness == 8000.0
    assert cfg.towing_wheel.carriage_damping == cfg.guide_wheel.carriage_damping == 2400.0
    assert cfg.vehicle.mass == 1440.0 and cfg.drive.feedforward_mass == 1200.0
    assert math.isclose(cfg.vehicle.drag_coefficient, 0.7 * 15.4, rel_tol=1e-15)
    assert cfg.drive.feedforward_drag == 15.4
    planar = robust.corner_sets("paper", ("drag",), (1,), "planar", ff_drag=30.0)
    base = config.load("paper", [])
    assert f"cable.drag_tangential={base.cable.drag_tangential * 1.3!r}" in planar
    assert f"cable.drag_normal={base.cable.drag_normal * 1.3!r}" in planar
    with pytest.raises(ValueError, match="ff_drag"):
        robust.corner_sets("paper", ("drag",), (1,))


def test_the_box_has_every_corner_once_and_the_faces_between():
    c = robust.corners(("a", "b", "c"))
    assert len(c) == len(set(c)) == 8 and all(set(x) <= {-1, 1} for x in c)
    f = robust.screening_points(("a", "b", "c"))
    assert sorted(f) == sorted(
        {(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1)}
    )


def _in_process(cases: dict, desc: str) -> dict:
    """The search's executor, without a pool: each case in this process."""
    return {k: case_metrics(b, s, lab) for k, (b, s, lab) in cases.items()}


def test_the_worst_corner_of_the_search_is_brute_forces(tmp_path):
    rc = _tiny(tmp_path)
    res = robust.RobustResult(config=rc)
    robust.search(rc, _in_process, res)
    (d,) = res.searched
    found, s = robust.worst_corner(res.corner_metrics(d))
    # brute force, overrides written out by hand: stiffness 8000 / 12000 N/m on both
    # carriages, the vehicle 960 / 1440 kg with the feed-forward's 1200 kg
    modes = res.modes[d]
    sets = [
        "system.model='paper'", f"solver.dt={DT!r}", "output.every=1", "output.fields='spans'",
        "load.speed=2.0", "load.ramp_time=4.0",
        f"load.hold_time={HOLD!r}", f"solver.t_end={8.0 + HOLD!r}",
        "drive.controller='pi'", "drive.measure='wheel'", "drive.kp=30000.0",
        "drive.ki=15000.0", "drive.shaper='zvd'",
        f"drive.shaper_frequency=[{modes[0][0]!r}]", f"drive.shaper_damping=[{modes[0][1]!r}]",
        "drive.feedforward_mass=1200.0",
    ]  # fmt: skip
    brute = {}
    for k in (8000.0, 12000.0):
        for m in (960.0, 1440.0):
            extra = [
                f"towing_wheel.carriage_stiffness={k!r}",
                f"guide_wheel.carriage_stiffness={k!r}",
                f"vehicle.mass={m!r}",
            ]
            r = case_metrics("paper", [*sets, *extra])
            brute[(k, m)] = max(
                r["ripple"] / 0.003, r["peak_torque"] / 1231.0, r["peak_tension"] / 5071.0
            )
    worst = max(brute, key=brute.get)
    assert found == (1 if worst[0] > 1e4 else -1, 1 if worst[1] > 1200 else -1)
    # the same runs: the same score, to the bit (the same process and config)
    assert s == brute[worst]
    robust._write(tmp_path / "r.h5", res)
    with h5py.File(tmp_path / "r.h5") as f:
        assert f.attrs["Conventions"] == "CF-1.10"
        assert f["designs/worst_corner"][0] == robust.corners(rc.parameters).index(found)
        assert f["designs/corners/ripple"].attrs["units"] == "1"
        assert f["designs/corners/peak_torque"].attrs["units"] == "N m"
    assert "worst corner" in robust.tables(tmp_path / "r.h5")


def test_the_two_degree_of_freedom_drive_holds_the_speed_with_the_mass_unknown():
    """Issue 24: shaped feed-forward + PI, vehicle 960 and 1440 kg against the feed-forward's
    1200 kg, at 2 m/s over the whole cruise: ripple <= 0.3 %, mean speed within 0.5 %."""
    modes = robust.design_modes("paper", TWO_DOF, 2.0, 1e-3)
    rc = RobustConfig(parameters=("mass",))
    for s in robust.TWO_DOF_MASSES:
        b, sets, _ = robust._case(rc, TWO_DOF, modes, (s,), params=("mass",))
        m = case_metrics(b, sets)
        assert m["ripple"] <= 0.003, (s, m["ripple"])
        assert abs(m["cruise_speed_mean"] / 2.0 - 1.0) <= 0.005, (s, m["cruise_speed_mean"])
        assert m["peak_torque"] <= 1231.0 and m["peak_tension"] <= 5071.0
    # the same shaper without the PI: the feed-forward's 20 % mass error is the vehicle's
    open_loop = Design(ramp=4.0, shaper="zvd", modes=1)
    ol_modes = robust.design_modes("paper", open_loop, 2.0, 1e-3)
    b, sets, _ = robust._case(rc, open_loop, ol_modes, (1,), params=("mass",))
    m = case_metrics(b, sets)
    assert m["status"] != "ok" or abs(m["cruise_speed_mean"] / 2.0 - 1.0) > 0.05


def test_a_space_where_nothing_meets_chooses_nothing(tmp_path):
    # the feed-forward alone loses the vehicle's speed to a mass the drive does not know
    rc = _tiny(tmp_path, shapers=(("zv", 1),), feedback=(("none", 0.0, 0.0),), prune=True)
    res = robust.run(rc)
    assert res.chosen is None and math.isnan(res.shortest_ramp)
    (d,) = res.searched
    assert robust.score(res.runs[(d, None)]) <= 1.0  # it meets the targets when nominal
    with h5py.File(rc.out) as f:
        assert f.attrs["chosen"] == "" and "chosen" not in f
        assert f["designs/meets"][0] == 0 and f["designs/worst_corner"][0] == -1


@pytest.mark.slow  # the command's pool and 4 runs of the longest cruise: 6 s, 13 s loaded
def test_no_design_that_meets_is_exit_3_with_the_file_written(tmp_path, capsys):
    out = tmp_path / "r.h5"
    # the 2 s ramp: no shaper of the quick space meets the torque and ripple targets there
    code = robust.main(["--quick", "--ramps", "2.0", "--out", str(out), "--quiet",
                        "--workers", "1", "--no-two-dof"])  # fmt: skip
    assert code == 3
    err = capsys.readouterr().err
    assert "error: no design of the space meets the targets at every corner" in err
    with h5py.File(out) as f:
        assert f.attrs["chosen"] == "" and math.isnan(f.attrs["shortest_ramp"])
        assert np.all(f["designs/meets"][()] == 0)
    assert (tmp_path / "robust.png").exists()  # the figure, drawn from the file


@pytest.mark.parametrize(
    "argv, match",
    [
        (
            ["--ramps", "3.6,3.2"],
            "error: --ramps = (3.6, 3.2): must be non-empty, > 0 s, ascending",
        ),
        (["--ramps", "fast"], "error: --ramps 'fast': must be ramp times in s"),
        (["--ramps", "-1"], "error: --ramps = (-1.0,): must be"),
        (["--workers", "0"], "error: "),
        (["--quick", "--full"], "error: "),
        (["--quik"], "error: unrecognized arguments: --quik"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, argv, match):
    out = tmp_path / "r.h5"
    try:
        code = robust.main([*argv, "--out", str(out), "--quiet"])
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(match) and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(ramp=0.0), r"design ramp = 0\.0: must be > 0 s"),
        (dict(ramp=3.0, shaper="zvdd", modes=1), r"design shaper = 'zvdd'"),
        (dict(ramp=3.0, shaper="zv", modes=4), r"design modes = 4: must be 1 to 3"),
        (dict(ramp=3.0, shaper="zv_box", modes=1), r"design modes = 1: must be 2 to 3"),
        (dict(ramp=3.0, controller="pi_wheel", kp=0.0), r"design kp = 0\.0: must be > 0"),
        (dict(ramp=3.0, kp=5.0), r"design kp = 5\.0: must be 0"),
    ],
)
def test_a_bad_design_is_named(kw, match):
    with pytest.raises(ValueError, match=match):
        Design(**kw)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(parameters=("stiffness", "colour")), r"parameters = .*among"),
        (dict(parameters=()), r"parameters = \(\): must be non-empty"),
        (dict(confirm=("opensees",)), r"confirm = .*among 'fe', 'planar'"),
        (dict(ramp_times=(3.0, 3.0)), r"ramp_times = .*each once"),
        (dict(feedback=(("pi_wheel", -1.0, 0.0),)), r"design kp = -1\.0"),
    ],
)
def test_a_bad_study_config_is_named(kw, match):
    with pytest.raises(ValueError, match=match):
        RobustConfig(**kw)
