"""Fault suite, command lines: every command refuses what it does not know, in one line
with exit code 2 and no traceback (issue 9, item 17; docs/reliability.md)."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

COMMANDS = [
    "studies.run",
    "studies.sweep",
    "studies.envelope",
    "studies.convergence",
    "studies.paper",
    "studies.verification",
    "studies.benchmark",
]


def _main(module: str, args: list[str], capsys) -> tuple[int, str]:
    """A command's main() in this process: its exit code (argparse's SystemExit too)."""
    try:
        code = importlib.import_module(module).main(args)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def _one_line(err: str) -> None:
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err


@pytest.mark.parametrize("module", COMMANDS)
def test_an_unknown_option_is_an_error_on_every_command(module, capsys):
    # studies.benchmark --quik used to run the full benchmark (parse_known_args)
    required = ["--grid", "load.speed=1"] if module == "studies.sweep" else []
    code, err = _main(module, [*required, "--quik"], capsys)
    assert code == 2
    _one_line(err)
    assert "unrecognized arguments: --quik" in err and f"python -m {module} --help" in err


@pytest.mark.parametrize(
    ("module", "args"),
    [
        ("studies.run", ["--over"]),  # would have meant --overwrite
        ("studies.sweep", ["--grid", "load.speed=1", "--work", "1"]),  # --workers
        ("studies.envelope", ["--sens"]),  # --sensitivity
        ("studies.convergence", ["--qui"]),  # --quick or --quiet?
        ("studies.paper", ["--elem", "8"]),  # --elements
        ("studies.verification", ["--qu"]),
        ("studies.benchmark", ["--qui"]),
    ],
)
def test_an_abbreviated_option_is_an_error_not_a_guess(module, args, capsys):
    code, err = _main(module, args, capsys)
    assert code == 2
    _one_line(err)
    assert "unrecognized arguments" in err and args[-1 if len(args) % 2 else -2] in err


@pytest.mark.parametrize("module", ["studies.run", "studies.sweep", "studies.benchmark"])
def test_the_command_line_error_is_one_line_with_no_traceback(module):
    r = subprocess.run(
        [sys.executable, "-m", module, "--quik"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2 and r.stdout == ""
    _one_line(r.stderr)


BAD_VALUES = [
    ("studies.sweep", ["--grid", "load.speed=1,2", "--workers", "0"], "workers = 0"),
    (
        "studies.sweep",
        ["--grid", "load.speed=1", "--scheduler", "", "--out", "x"],
        "scheduler = ''",
    ),
    (
        "studies.sweep",
        ["--grid", "load.speed=1", "--scheduler", "tcp://h:1", "--worker-timeout", "0"],
        "worker_timeout = 0",
    ),
    ("studies.sweep", ["--grid", "load.speed=1", "--worker-timeout", "nan"], "worker_timeout"),
    ("studies.sweep", ["--grid", "load.speed"], "expected KEY=V1,V2"),
    ("studies.envelope", ["--workers", "0"], "workers = 0"),
    ("studies.envelope", ["--friction", "nan"], "friction = nan"),
    ("studies.envelope", ["--wrap-angle", "7"], "wrap_angle = 7.0"),
    ("studies.envelope", ["--elements", "1"], "elements_per_span = 1"),
    ("studies.envelope", ["--scheduler", ""], "scheduler = ''"),
    ("studies.envelope", ["--scheduler"], "expected one argument"),
    ("studies.convergence", ["--n-max", "48"], "n_max = 48"),
    ("studies.run", ["--name", ""], "run name ''"),
    ("studies.run", ["--set", "solver.dt"], "expected KEY=VALUE"),
    ("studies.run", ["--config", "nowhere.toml"], "config file not found"),
    # a step count no run can take (it overflowed in round(), a traceback) and integers
    # the compiled loop cannot hold (an exit code 1 with "Python int too large")
    ("studies.run", ["--set", "solver.t_end=1e308"], "steps; at most 1e+09"),
    ("studies.run", ["--set", "solver.dt=5e-324"], "solver.dt = 5e-324"),
    ("studies.run", ["--set", "output.every=99999999999999999999"], "output.every = 9999"),
    ("studies.run", ["--set", "solver.newton_tol=2"], "solver.newton_tol = 2.0"),
    ("studies.run", ["--set", "vehicle..mass=1"], "'vehicle..mass' has an empty part"),
    ("studies.run", ["--set", "=1"], "the key '' has an empty part"),
    ("studies.run", ["--config", "."], "is a directory"),
    # a name the filesystem refuses (a traceback: OSError File name too long), or whose
    # lock sidecar it would refuse
    ("studies.run", ["--out", "y" * 260 + ".h5"], "the file name is 263 bytes long"),
    ("studies.run", ["--out", "y" * 252 + ".h5"], "the lock file beside it adds"),
    # runs that end before the cruise phase the study reads (a KeyError after the runs)
    ("studies.convergence", ["--quick", "--set", "solver.t_end=0.2"], "reads the cruise phase"),
    ("studies.envelope", ["--quick", "--set", "solver.t_end=0.2"], "reads the cruise phase"),
    # keys a study sets itself, case by case: an override would be silently replaced
    ("studies.paper", ["--set", "mesh.elements_per_span=1"], "sets mesh.elements_per_span"),
    ("studies.campbell", ["--set", "cable.kinematics=axial"], "sets cable.kinematics itself"),
]


@pytest.mark.parametrize(("module", "args", "named"), BAD_VALUES)
def test_a_bad_option_value_names_what_to_change(module, args, named, capsys, tmp_path):
    old = Path.cwd()
    os.chdir(tmp_path)  # whatever a command might write lands here, not in the repository
    try:
        code, err = _main(
            module,
            [*args, "--quiet", "--config", str(ROOT / "data/paper.toml")]
            if "--config" not in args and module != "studies.sweep"
            else [*args, "--quiet"],
            capsys,
        )
    finally:
        os.chdir(old)
    assert code == 2
    _one_line(err)
    assert named in err


@pytest.mark.parametrize("module", ["studies.sweep", "studies.envelope", "studies.control"])
def test_a_scheduler_that_does_not_answer_is_a_clean_exit_2(module, capsys, tmp_path):
    """Exit code 2 and nothing written: the sweep created its --out folder before it
    tried the scheduler, and studies.control ended with exit code 1."""
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    from studies import sweep

    out = tmp_path / "new" / "o"
    sweep.CONNECT_TIMEOUT, old = 2.0, sweep.CONNECT_TIMEOUT  # nothing listens on port 9
    try:
        args = ["--scheduler", "tcp://127.0.0.1:9", "--quiet", "--out", str(out)]
        if module == "studies.sweep":
            args += ["--grid", "load.speed=1,2", "--set", "system.model=paper"]
        elif module == "studies.envelope":
            args += ["--quick", "--elements", "4"]
        else:
            args += ["--quick"]
        code, err = _main(module, args, capsys)
    finally:
        sweep.CONNECT_TIMEOUT = old
    assert code == 2
    _one_line(err)
    assert "no Dask scheduler reachable" in err
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize(
    "module",
    ["studies.paper", "studies.convergence", "studies.envelope", "studies.campbell",
     "studies.control", "studies.verification"],
)  # fmt: skip
def test_overwrite_does_not_turn_a_text_file_into_results(module, capsys, tmp_path):
    """--out notes.txt --overwrite: studies.paper replaced the text file with its HDF5
    results.  Every study that writes HDF5 now refuses a file that is not HDF5, as
    studies.run does, and leaves it as it is."""
    notes = tmp_path / "notes.txt"
    notes.write_text("precious\n")
    quick = [] if module == "studies.paper" else ["--quick"]  # paper has no --quick
    code, err = _main(module, [*quick, "--quiet", "--overwrite", "--out", str(notes)], capsys)
    assert code == 2
    _one_line(err)
    assert "not an HDF5 file" in err
    assert notes.read_text() == "precious\n"


def test_a_config_that_is_not_utf8_names_its_file(capsys, tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("[vehicle]\nmass = 1200 # \xb0C\n".encode("latin-1"))
    code, err = _main("studies.run", ["--config", str(bad), "--quiet"], capsys)
    assert code == 2
    _one_line(err)
    assert str(bad) in err and "not UTF-8" in err
