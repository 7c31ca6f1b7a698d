"""Fault suite, the commands' options: the same ``--out/--overwrite/--quiet/--workers/
--config/--set`` options wherever they apply, each with help text and its default said
(issue 23, Commands; docs/reliability.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json

import pytest

from studies import cli

# every study command (``cableloop COMMAND`` runs the same ``main``)
COMMANDS = [
    "studies.run",
    "studies.sweep",
    "studies.envelope",
    "studies.convergence",
    "studies.paper",
    "studies.control",
    "studies.campbell",
    "studies.verification.study",
    "studies.benchmark",
]


class _Parsed(Exception):
    """Raised instead of parsing: the command's parser, as its ``main`` built it."""


def _parser(module: str, monkeypatch) -> argparse.ArgumentParser:
    def grab(self, args=None, namespace=None):
        raise _Parsed(self)

    monkeypatch.setattr(cli.ArgumentParser, "parse_args", grab)
    with pytest.raises(_Parsed) as exc:
        importlib.import_module(module).main([])
    return exc.value.args[0]


@pytest.mark.parametrize("module", COMMANDS)
def test_every_option_has_help_and_says_its_default(module, monkeypatch):
    p = _parser(module, monkeypatch)
    options = {}
    for act in p._actions:
        if act.help == argparse.SUPPRESS or not act.option_strings:
            continue
        name = act.option_strings[-1]
        options[name] = act
        assert act.help and len(act.help) > 8, f"{module} {name}: no help text"
        has_value = act.nargs != 0 and not isinstance(act, argparse._AppendAction)
        if has_value and act.default not in (None, argparse.SUPPRESS) and name != "--workers":
            assert "default" in act.help, f"{module} {name}: default {act.default!r} not said"
    # one rule for the shared options: the same definition (cli.ArgumentParser's helpers)
    shared = _parser("studies.run", monkeypatch)
    ref = {a.option_strings[-1]: a for a in shared._actions if a.option_strings}
    assert "--quiet" in options, f"{module}: no --quiet"
    assert options["--quiet"].help == ref["--quiet"].help
    if "--workers" in options:
        assert options["--workers"].default in (None, cli.default_workers())
        assert "the number of CPUs" in options["--workers"].help
    if "--scheduler" in options:
        assert options["--scheduler"].metavar == "ADDRESS"
    for name in ("--out", "--overwrite"):
        assert name in options, f"{module}: no {name}"
    if module != "studies.benchmark":
        # a study built on a config takes a base config and overrides (the benchmark times
        # fixed cases)
        assert "--config" in options and "--set" in options, module


# ------------------------------------------------------------ verification --config/--set


def test_verification_set_changes_the_towing_loop_it_runs(monkeypatch):
    from studies.verification import control, temporal_order, wave
    from studies.verification.common import towing_loop

    ran = []

    class _Stop(Exception):
        pass

    def record(cfg):
        ran.append(cfg)
        raise _Stop

    import studies.run

    monkeypatch.setattr(studies.run, "run", record)
    with towing_loop("paper", ["cable.pretension=2500", "vehicle.mass=1000"]):
        assert control.critical_config("fe").cable.pretension == 2500.0
        assert control.critical_config("paper").vehicle.mass == 1000.0
        assert control.rigid_config("paper", kp=100.0, ki=50.0).cable.pretension == 2500.0
        with pytest.raises(_Stop):
            temporal_order.loop_temporal_order(0.0, (4e-3, 2e-3, 1e-3), elements=4, t_end=0.1)
        wave_inside = wave.wave_config(16, 0.5)  # an exact problem keeps its own system
    assert ran[0].cable.pretension == 2500.0 and ran[0].vehicle.mass == 1000.0
    assert ran[0].solver.dt == 4e-3  # the problem's own keys on top
    # outside the study, the towing loop is paper.toml again
    assert control.critical_config("fe").cable.pretension == 3500.0
    assert wave.wave_config(16, 0.5) == wave_inside


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--set", "solver.dt=1e-3"], "solver.dt"),
        (["--set", "drive.kp=100"], "drive.kp"),
        (["--set", "load.speed=3"], "load.speed"),
        (["--set", "nonsense.key=1"], "nonsense"),
        (["--set", "cable.kinematics=planar"], "cable.kinematics"),
        (["--config", "examples/tip_mass"], "--config examples/tip_mass"),
        (["--config", "no/such/file.toml"], "no/such/file.toml"),
    ],
)
def test_verification_refuses_what_it_cannot_take(argv, named, tmp_path, capsys):
    from studies.verification.study import main

    out = tmp_path / "v.h5"
    assert main([*argv, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and named in err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_verification_records_its_towing_loop():
    import dataclasses

    from studies.verification.study import VerificationConfig

    vc = VerificationConfig(config="paper", overrides=("cable.pretension=2500",))
    # the study writes this dict as the file's "config" attribute
    assert json.loads(json.dumps(dataclasses.asdict(vc)))["overrides"] == ["cable.pretension=2500"]


# --------------------------------------------------------------------- benchmark --quiet

PARTS = (
    "_in_subprocess", "kernel_costs", "planar_against_axial", "rk45_comparison", "scaling",
    "hdf5_overhead", "opensees_comparison", "start_up", "compile_times",
)  # fmt: skip


@pytest.mark.parametrize("quiet", [True, False])
def test_benchmark_quiet_prints_no_progress(quiet, tmp_path, monkeypatch, capsys):
    """Its parts are replaced by stubs: what is checked is what the command prints."""
    from studies import benchmark

    for name in PARTS:
        monkeypatch.setattr(benchmark, name, lambda *a, **k: {})
    monkeypatch.setattr(benchmark, "_table", lambda res: "THE TABLE")
    out = tmp_path / "b.json"
    argv = ["--quick", "--out", str(out)] + (["--quiet"] if quiet else [])
    assert benchmark.main(argv) == 0
    cap = capsys.readouterr()
    assert cap.out == f"THE TABLE\n\nwrote {out}\n"  # the results, as without --quiet
    assert (cap.err == "") == quiet
    if not quiet:
        assert "  running 2 elements per span ..." in cap.err.splitlines()
    assert json.loads(out.read_text())["cases"] == [{}, {}, {}, {}]


# ----------------------------------------------------------------- control --config/--set


def test_control_set_changes_the_loop_of_every_case():
    from fem import config
    from studies import control

    cc = control.ControlConfig(overrides=("vehicle.mass=1000.0", "tank.length=50.0"))
    cfg = config.load(cc.base, [*control._base_sets(cc), *control._profile_sets(2.0, 2.0)])
    assert cfg.vehicle.mass == 1000.0 and cfg.tank.length == 50.0
    assert cfg.system.model == "fe" and cfg.mesh.elements_per_span == cc.elements_per_span
    # the travel the linearisation scans ends a wheel radius short of the longer tank's W1:
    # 10 m further than paper.toml's 40 m tank
    end, end0 = control.travel_span(cc)[1], control.travel_span(control.ControlConfig())[1]
    assert abs(end - end0 - 10.0) < 1e-12  # the same formula, 10 m apart (round-off only)
    # a continuum-only key set for the continuum runs: the 8-DOF ones take its default
    cc = control.ControlConfig(overrides=('mesh.mass_matrix="consistent"',))
    control.check_config(cc)
    paper = dataclasses.replace(cc, model="paper")
    assert config.load(cc.base, control._base_sets(paper)).mesh.mass_matrix == "lumped"
    assert config.load(cc.base, control._base_sets(cc)).mesh.mass_matrix == "consistent"


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--set", "drive.kp=100"], "drive.kp"),
        (["--set", "solver.dt=1e-3"], "solver.dt"),
        (["--set", "towing_wheel.carriage_stiffness=2e4"], "towing_wheel.carriage_stiffness"),
        (["--set", "nonsense.key=1"], "nonsense"),
        (["--config", "examples/tip_mass"], "--config examples/tip_mass"),
    ],
)
def test_control_refuses_what_it_cannot_take(argv, named, tmp_path, capsys):
    from studies.control import main

    out = tmp_path / "c.h5"
    assert main([*argv, "--quick", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and named in err
    assert not list(tmp_path.iterdir())
