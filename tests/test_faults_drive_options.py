"""Fault suite, the drive: settings that do nothing are refused, and every drive option a
user can reach builds its model (issue 22, items 5 and 6; docs/reliability.md).
"""

from __future__ import annotations

import itertools
import math
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fem import config
from fem.linearise import cruise_config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
PI = ('drive.controller="pi"', "drive.kp=2000.0", "drive.ki=1000.0")


def _paper(*sets: str) -> config.Config:
    return config.load(PAPER, ['system.model="paper"', *sets])


# ------------------------------------------------------------------------------ item 5


@pytest.mark.parametrize(
    "sets",
    [
        ['drive.controller="pi"'],
        ['drive.controller="pi"', "drive.feedforward=false"],
        ['drive.controller="pid"', "drive.derivative_filter=0.02"],
    ],
)
def test_a_controller_with_every_gain_zero_is_refused(sets):
    """kp = ki = 0 ran as the sampled feed-forward (without it the torque stayed 0)."""
    with pytest.raises(ValueError, match=r"drive\.kp = 0\.0: must be > 0, or ki"):
        config.load(PAPER, sets)
    config.load(PAPER, [*sets, "drive.ki=1.0"])  # one gain is enough


def test_a_sample_period_as_long_as_the_run_is_refused():
    """sample_period = 10 with t_end = 6 held the torque at its t = 0 value, 0: the
    vehicle never moved and the run said complete."""
    with pytest.raises(ValueError, match=r"drive\.sample_period = 10\.0: must be < solver\.t_end"):
        config.load(PAPER, [*PI, "drive.sample_period=10", "load.speed=0"])


def test_a_sample_period_must_resolve_the_ramp_in_twenty_samples():
    """The held torque samples the ramp's half-sine feed-forward: 20 samples, as 20 steps
    for the continuous drive (fem.config.MIN_RAMP_STEPS)."""
    assert config.MIN_RAMP_SAMPLES == 20
    with pytest.raises(ValueError, match=r"drive\.sample_period = 0\.2: must be <= load\.ramp"):
        config.load(PAPER, [*PI, "drive.sample_period=0.2"])  # 10 samples over 2 s
    config.load(PAPER, [*PI, "drive.sample_period=0.1"])  # exactly 20


def test_the_tracking_time_is_bounded_by_the_sample_period():
    """tracking_time = 1e-9 ended in 'iteration matrix is singular ... reduce solver.dt'.
    While the output is limited the back-calculation gives z+ = (1 - Ts/Tt) z + ..., which
    diverges for Ts/Tt > 2: the bound Tt >= Ts, and its default kp / ki is held to it."""
    aw = [*PI, 'drive.anti_windup="back_calculation"', "drive.torque_limit=300"]
    for Tt in (1e-9, 4e-4):
        with pytest.raises(ValueError, match=rf"drive\.tracking_time = {Tt!r}: must be >= the"):
            config.load(PAPER, [*aw, f"drive.tracking_time={Tt!r}"])
    with pytest.raises(ValueError, match=r"tracking_time = 0\.0: .*0 means kp / ki = 0\.0002 s"):
        config.load(PAPER, [*aw, "drive.ki=1e7"])


def test_the_smallest_tracking_time_runs_through_a_saturated_ramp():
    """At the bound (tracking_time = dt) the limited run completes with a bounded
    integrator, where 1e-9 s failed."""
    from studies.run import run

    cfg = _paper(
        *PI, 'drive.anti_windup="back_calculation"', "drive.torque_limit=300",
        "drive.tracking_time=0.001", "load.ramp_time=0.1", "load.hold_time=0.1",
        "solver.t_end=0.3", "output.every=1",
    )  # fmt: skip
    res = run(cfg)
    assert res.time[-1] == pytest.approx(0.3)  # to the end: a failed run raises
    assert np.any(res.data["drive/saturation"] != 0)  # the ramp asks for more than 300 N m
    assert np.all(np.abs(res.data["drive/torque_command"]) <= 300.0)
    assert np.all(np.isfinite(res.data["drive/integrator"]))


@pytest.mark.parametrize(
    ("sets", "f_max"),
    [
        ([], 250.0),  # dt = 1 ms: impulses two steps apart, a quarter of 1 / dt
        ([*PI, "drive.sample_period=0.005"], 50.0),  # a controller holds it each sample
    ],
)
def test_a_shaper_above_the_steps_resolution_is_refused(sets, f_max):
    """shaper_frequency = [1e6] (above the step's Nyquist frequency, 500 Hz) applied no
    shaping at all, without a word."""
    zv = [*sets, 'drive.shaper="zv"', "drive.shaper_damping=[0.0]"]
    for f in (1e6, f_max * 1.01):
        with pytest.raises(ValueError, match=rf"drive\.shaper_frequency = .*at most {f_max:g} Hz"):
            config.load(PAPER, [*zv, f"drive.shaper_frequency=[{f!r}]"])
    cfg = config.load(PAPER, [*zv, f"drive.shaper_frequency=[{f_max!r}]"])
    # damped, the damped frequency counts: 300 Hz at z = 0.8 is 180 Hz
    config.load(PAPER, ['drive.shaper="zv"', "drive.shaper_frequency=[300.0]",
                        "drive.shaper_damping=[0.8]"])  # fmt: skip
    from fem.drive import zv as zv_shaper

    spacing = np.diff(zv_shaper(f_max, 0.0).times)[0]
    Ts = cfg.drive.sample_period or cfg.solver.dt
    assert math.isclose(spacing, 2 * Ts, rel_tol=1e-12)  # two steps (samples) apart


def test_automatic_shaper_modes_above_the_steps_resolution_are_refused():
    """The same bound for the modes the eigen-analysis picks: at dt = 0.1 s (2.5 Hz) the
    8-DOF loop's first two modes (0.63, 2.39 Hz) are shaped, its third (3.54 Hz) is not."""
    from studies.run import build_model

    sets = ["solver.dt=0.1", "load.ramp_time=4.0", "solver.t_end=10.0", 'drive.shaper="zv"']
    model = build_model(_paper(*sets, "drive.shaper_modes=2"))
    assert max(f for f, _ in model.drive.shaper.modes) < 2.5
    with pytest.raises(ValueError, match=r"shaper_modes = 3: mode 3 .* at most 2\.5 Hz"):
        build_model(_paper(*sets, "drive.shaper_modes=3"))


# ------------------------------------------------------------------------------ item 6


def _readme_command(marker: str) -> list[str]:
    for line in (ROOT / "README.md").read_text().splitlines():
        if marker in line and line.strip().startswith("python -m studies.run"):
            return shlex.split(line.strip())
    raise AssertionError(f"the README has no studies.run line with {marker!r}")


def test_the_readmes_three_mode_zv_command_runs(tmp_path):
    """It was refused: 'shaper_modes = 3: must be 1 unless drive.shaper is ...', raised by
    the cruise config the modes are computed on.  The README's line as written, cut to
    50 steps and written to a temporary file."""
    cmd = _readme_command("drive.shaper_modes=3")
    assert "--out" in cmd
    i = cmd.index("--out")
    cmd[i + 1] = str(tmp_path / "zv.h5")
    cmd = [sys.executable, *cmd[1:], "--set", "solver.t_end=0.05", "--quiet"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "zv.h5").stat().st_size > 0


def _drive_options():
    gains = {
        "none": [],
        "pi": list(PI),
        "pid": ['drive.controller="pid"', *PI[1:], "drive.kd=10.0"],
    }
    shapers = {"none": [[]]}
    for kind in ("zv", "zvd", "ei"):
        shapers[kind] = [[f"drive.shaper_modes={n}"] for n in (1, 2, 3)]
        shapers[kind].append(["drive.shaper_frequency=[1.1, 2.4]", "drive.shaper_damping=[0, 0.1]"])
    shapers["ei"].append(["drive.shaper_tolerance=0.1", "drive.shaper_modes=2"])
    for (ctrl, g), kind in itertools.product(gains.items(), shapers):
        for extra in shapers[kind]:
            sets = [*g, *([f'drive.shaper="{kind}"'] if kind != "none" else []), *extra]
            yield pytest.param(sets, id=f"{ctrl}-{kind}-{'-'.join(extra) or 'default'}")


@pytest.mark.parametrize("sets", list(_drive_options()))
def test_every_drive_option_builds_its_config_and_model(sets):
    """Controller x shaper x modes, through the config as a user reaches it (TOML keys):
    the config, the cruise config its modes are tuned on (the shaper off, its keys reset)
    and the 8-DOF model with its shaper.  EI with tolerance 0.1 and two automatic modes
    failed the same way as the README's three-mode ZV."""
    from studies.run import build_model

    cfg = _paper(*sets, "load.ramp_time=2.8", "solver.t_end=7.6")
    cc = cruise_config(cfg)
    assert cc.drive.shaper == "none" and cc.drive.shaper_modes == 1
    assert cc.drive.controller == cfg.drive.controller and cc.drive.kp == cfg.drive.kp
    assert math.isclose(cc.tank.vehicle_start, 1.0 + 2.0 * (1.4 + 1.0))  # halfway: 1 + V t
    model = build_model(cfg)
    sh = model.drive.shaper
    if cfg.drive.shaper == "none":
        assert sh is None
    else:
        n = len(cfg.drive.shaper_frequency) or cfg.drive.shaper_modes
        assert len(sh.modes) == n and abs(sh.amplitudes.sum() - 1.0) < 1e-12


@pytest.mark.parametrize("kinematics", ["axial", "planar"])
@pytest.mark.parametrize(
    "sets",
    [['drive.shaper="zv"', "drive.shaper_modes=3"],
     ['drive.shaper="ei"', "drive.shaper_tolerance=0.1", "drive.shaper_modes=2"]],
)  # fmt: skip
def test_the_continuum_models_build_automatic_shapers(kinematics, sets):
    """The refusal was on every model: the continuum ones, axial and planar, build their
    shapers too, on modes that are the 8-DOF model's (its coarse limit: 4 elements per
    span measured within 0.8 % of it on the first three modes; 2 % leaves room for the
    planar sag, and a wrong mode is 50 % off or more)."""
    from studies.run import build_model

    common = ["load.ramp_time=2.8", "solver.t_end=7.6", *sets]
    ref = [f for f, _ in build_model(_paper(*common)).drive.shaper.modes]
    cfg = config.load(
        PAPER, [f"cable.kinematics={kinematics}", "mesh.elements_per_span=4", *common]
    )
    modes = [f for f, _ in build_model(cfg).drive.shaper.modes]
    assert len(modes) == len(ref) == cfg.drive.shaper_modes
    np.testing.assert_allclose(modes, ref, rtol=0.02)


def test_with_revalidates_the_whole_config_once():
    """A derivation valid as a whole is accepted, however the sections depend on each
    other; an invalid one is refused naming the key, as the loader does."""
    cfg = _paper('drive.shaper="zv"', "drive.shaper_modes=3")
    off = cfg.with_({f"drive.{k}": getattr(config.Drive(), k) for k in config.SHAPER_KEYS})
    assert off.drive == config.Drive()
    assert off.with_({"drive": {"shaper": "zv", "shaper_modes": 3}}) == cfg
    assert cfg.with_({"load.speed": 3}).load.speed == 3.0  # converted as from TOML
    with pytest.raises(ValueError, match=r"shaper_modes = 3: must be 1 unless drive.shaper"):
        cfg.with_({"drive.shaper": "none"})
    with pytest.raises(ValueError, match=r"load\.sped = 3: unknown key"):
        cfg.with_({"load.sped": 3})
