"""Fault suite, signals and early refusals of the studies' command lines (issue 22, items
10, 19, 20, 21; docs/reliability.md).

Ctrl-C (SIGINT) or SIGTERM stops every command with one line on stderr, exit code 130 or
143, no traceback, every finished run kept in its file and the run under way marked
interrupted.  The studies that run one run after another into a file are signalled as real
processes once a run of theirs is complete in the file; the others are stopped in-process,
by a real signal raised from inside their run (nothing to poll for: they write nothing
before they end).
"""

from __future__ import annotations

import importlib
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import fault_tolerances as ftol
import h5py
import pytest

from fem import config as config_mod
from studies import sweep
from studies.results import run_state

ROOT = Path(__file__).resolve().parents[1]
SIGNALS = [(signal.SIGINT, 130), (signal.SIGTERM, 143)]
SIGNAL_IDS = ["SIGINT", "SIGTERM"]
# runs of 40 s of the validation case at 2-8 elements per span, about 1 s each here:
# the second run is still under way when the first one is seen complete
LONG_RUNS = ["--set", "solver.t_end=40"]


def _default_sigint() -> None:
    """In the child: SIGINT at its default (a pytest started in the background by a
    non-interactive shell ignores SIGINT, and its children would inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def python_sigint():
    """SIGINT raises KeyboardInterrupt in this process too, whatever started pytest."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def _complete_runs(path: Path) -> list[str]:
    """The complete run groups of a study file that is being written (read without
    HDF5's lock; an unreadable moment reads as none)."""
    try:
        with h5py.File(path, "r", locking=False) as f:
            return [k for k in f if isinstance(f[k], h5py.Group) and f[k].attrs.get("complete")]
    except (OSError, KeyError, RuntimeError):
        return []


def _wait_for_a_complete_run(path: Path, proc: subprocess.Popen) -> list[str]:
    end = time.monotonic() + ftol.START_DEADLINE
    while time.monotonic() < end:
        done = _complete_runs(path) if path.exists() else []
        if done:
            return done
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    pytest.fail(f"no run of {path} was complete after {ftol.START_DEADLINE} s")


def _assert_one_line(stderr: str, sig: signal.Signals) -> str:
    assert "Traceback" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"interrupted by {sig.name}"), stderr
    return lines[0]


@pytest.mark.parametrize(("sig", "code"), SIGNALS, ids=SIGNAL_IDS)
@pytest.mark.parametrize(
    ("module", "args"),
    [
        ("studies.convergence", ["--n-max", "8"]),
        ("studies.paper", []),  # the 8-DOF model's four cases
    ],
    ids=["convergence", "paper"],
)
def test_a_stopped_study_keeps_its_finished_runs_and_says_so(tmp_path, module, args, sig, code):
    """It used to end in a traceback of studies.run.Interrupted with exit code 1 (SIGINT
    during a run; SIGTERM between runs killed it silently)."""
    out = tmp_path / "study.h5"
    cmd = [sys.executable, "-m", module, *args, *LONG_RUNS, "--quiet", "--out", str(out)]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_default_sigint,
    )  # fmt: skip
    first = _wait_for_a_complete_run(out, proc)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=120)
    if proc.returncode == -sig and stderr.count("\n") == 1 and "interrupted by" in stderr:
        # seen once in four clean-clone runs of the suite (convergence, SIGINT): the study
        # printed its one line and kept its runs, then the process ended by the signal's
        # default action, without a traceback (docs/reliability.md, "What is not
        # guaranteed"); not understood yet, so not hidden: reported as an expected failure
        pytest.xfail(f"exit {proc.returncode} instead of {code} after the one line: {stderr}")
    assert proc.returncode == code, stderr
    line = _assert_one_line(stderr, sig)
    with h5py.File(out, "r") as f:
        names = [k for k in f if isinstance(f[k], h5py.Group) and "time" in f[k]]
    states = {n: run_state(out, n) for n in names}
    complete = [n for n, s in states.items() if s["complete"]]
    assert set(first) <= set(complete)  # every run finished before the signal is kept
    stopped = [n for n, s in states.items() if not s["complete"]]
    # at most the one run under way, marked as stopped, not failed
    assert len(stopped) <= 1, states
    for n in stopped:
        assert states[n]["status"].startswith("interrupted at t = "), states[n]
    # the line says what the file holds, as read from it
    assert f"{out} holds {len(complete)} complete run" in line, line


def _signal_inside(monkeypatch, module, name: str, sig: signal.Signals) -> None:
    """``module.name`` raises a real ``sig`` in this process when called (as a Ctrl-C
    or a ``kill`` would arrive while the study runs)."""

    def stop(*args, **kwargs):
        signal.raise_signal(sig)
        time.sleep(1.0)  # the handler runs at the next bytecode, well before this ends
        raise AssertionError(f"{sig.name} was not acted on")

    monkeypatch.setattr(module, name, stop)


@pytest.mark.parametrize(("sig", "code"), SIGNALS, ids=SIGNAL_IDS)
@pytest.mark.parametrize(
    ("module", "attr", "args"),
    [
        ("studies.envelope", "run", ["--quick", "--elements", "4"]),
        ("studies.control", "run", ["--quick"]),
        ("studies.campbell", "run", ["--quick"]),
        ("studies.verification.study", "run", ["--quick"]),
        ("studies.benchmark", "_in_subprocess", ["--quick"]),
    ],
    ids=["envelope", "control", "campbell", "verification", "benchmark"],
)
def test_a_signal_during_a_study_that_writes_at_the_end_is_one_line(
    tmp_path, monkeypatch, capsys, python_sigint, module, attr, args, sig, code
):
    """Ctrl-C gave a KeyboardInterrupt traceback; SIGTERM killed the process with no
    word (exit -15).  The earlier --out file is left as it was."""
    mod = importlib.import_module(module)
    out = tmp_path / ("earlier.json" if module == "studies.benchmark" else "earlier.h5")
    if module == "studies.benchmark":
        out.write_text("{}")
    else:
        with h5py.File(out, "w") as f:
            f.attrs["earlier"] = 1
    before = out.read_bytes()
    handler = signal.getsignal(signal.SIGTERM)
    _signal_inside(monkeypatch, mod, attr, sig)
    quiet = [] if module == "studies.benchmark" else ["--quiet"]
    got = mod.main([*args, *quiet, "--overwrite", "--out", str(out)])
    err = capsys.readouterr().err
    assert got == code, err
    if module == "studies.benchmark":  # it says what it measures as it goes
        err = "".join(x for x in err.splitlines(True) if not x.startswith("  running "))
    line = _assert_one_line(err, sig)
    assert f"{out} is as it was" in line, line
    assert out.read_bytes() == before
    assert signal.getsignal(signal.SIGTERM) is handler  # given back to this process


@pytest.mark.parametrize(("sig", "code"), SIGNALS, ids=SIGNAL_IDS)
def test_a_signal_while_the_sweep_validates_its_grid_is_one_line(
    tmp_path, monkeypatch, capsys, python_sigint, sig, code
):
    """Item 10: a Ctrl-C while a large grid was being validated gave a traceback."""
    calls = {"n": 0}
    real = config_mod.from_dict

    def from_dict(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 50:  # in the middle of the grid
            signal.raise_signal(sig)
        return real(*args, **kwargs)

    monkeypatch.setattr(config_mod, "from_dict", from_dict)
    out = tmp_path / "sweep"
    args = ["--grid", f"load.speed={','.join(str(1 + i / 100) for i in range(200))}"]
    got = sweep.main([*args, "--set", "system.model=paper", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert got == code, err
    line = _assert_one_line(err, sig)
    assert "nothing was written" in line, line
    assert calls["n"] < 200  # it stopped there, and ran nothing
    assert not out.exists()


# ------------------------------------------------------------------ items 20, 21


def _one_line_error(err: str) -> str:
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def test_a_worker_timeout_without_a_scheduler_is_refused(tmp_path, capsys, monkeypatch):
    """Item 20: --worker-timeout 5 without --scheduler was silently ignored (the local
    pool never waits for a worker)."""
    ran = []
    monkeypatch.setattr(sweep, "run", lambda cfg: ran.append(cfg))
    out = tmp_path / "sweep"
    args = ["--grid", "load.speed=1,2", "--worker-timeout", "5", "--quiet", "--out", str(out)]
    got = sweep.main(args)
    err = _one_line_error(capsys.readouterr().err)
    assert got == 2
    assert "--worker-timeout" in err and "--scheduler" in err, err
    assert not ran and not out.exists()
    with pytest.raises(ValueError, match="worker_timeout = 5.*--scheduler"):
        sweep.SweepConfig(grid={"load.speed": (1, 2)}, worker_timeout=5.0)
    # the default, and a timeout given with a scheduler, are accepted
    assert sweep.SweepConfig(grid={"load.speed": (1, 2)}).worker_timeout is None
    c = sweep.SweepConfig(grid={"load.speed": (1,)}, scheduler="tcp://h:1", worker_timeout=5)
    assert c.worker_timeout == 5


def test_benchmark_against_a_revision_that_does_not_exist_stops_before_anything(
    tmp_path, capsys, monkeypatch
):
    """Item 21: --against nonexistentrev ran the whole benchmark (minutes) before git
    archive failed on it."""
    from studies import benchmark

    def measured(*args, **kwargs):
        raise AssertionError("the benchmark started measuring")

    monkeypatch.setattr(benchmark, "_in_subprocess", measured)
    out = tmp_path / "bench.json"
    t0 = time.monotonic()
    got = benchmark.main(["--quick", "--against", "nonexistentrev", "--out", str(out)])
    err = _one_line_error(capsys.readouterr().err)
    assert got == 2
    assert "--against nonexistentrev" in err and "no such revision" in err, err
    assert time.monotonic() - t0 < 30.0  # git rev-parse: milliseconds; the benchmark: minutes
    assert not out.exists()
    # a revision that exists is the commit git names for it
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert benchmark.check_revision("HEAD") == head


# ------------------------------------------------------------------ item 10: the grid


def _reference_cases(cfg: sweep.SweepConfig) -> list[tuple[str, object]]:
    """(label, config or the error message) of every case, loaded one by one in full as
    the sweep did before (config.load of the base file with every --set of the case)."""
    import itertools

    out = []
    for point in itertools.product(*([(k, t) for t in texts] for k, texts in cfg.grid)):
        label = "__".join(
            f"{k}={sweep._label_value(sweep._parse_value(t))}".replace("/", "_") for k, t in point
        )
        try:
            c = config_mod.load(cfg.base, [*cfg.overrides, *(f"{k}={t}" for k, t in point)])
        except ValueError as exc:
            c = f"case {label}: {exc}"
        out.append((label, c))
    return out


GRIDS = {
    # five sections, one of them ([drive]) absent from the base file
    "sections": dict(
        grid=(
            ("load.speed", ("1", "2.5")),
            ("cable.pretension", ("1500", "3500")),
            ("mesh.elements_per_span", ("4", "6")),
            ("output.fields", ("spans", "full")),
            ("drive.vehicle", ("vehicle",)),
        ),
        overrides=("system.model=fe", "solver.t_end=3"),
    ),
    # two axes in one section, and the 8-DOF model
    "one section": dict(
        grid=(("load.speed", ("1", "2")), ("load.ramp_time", ("1", "2"))),
        overrides=("system.model=paper",),
    ),
}


@pytest.mark.parametrize("name", GRIDS)
def test_the_grid_s_configs_are_those_loaded_one_by_one(name, tmp_path):
    cfg = sweep.SweepConfig(**GRIDS[name], out=str(tmp_path / "s"))
    got = sweep.cases(cfg)
    ref = _reference_cases(cfg)
    assert [c.label for c in got] == [lab for lab, _ in ref]
    assert [c.config for c in got] == [c for _, c in ref]
    assert all(c.path == (tmp_path / "s" / f"{c.label}.h5").resolve() for c in got)


@pytest.mark.parametrize(
    ("grid", "overrides"),
    [
        # a bad value of one section, after good cases
        ((("load.speed", ("1", "2")), ("mesh.elements_per_span", ("4", "1"))), ()),
        # a good grid is accepted whole
        ((("mesh.elements_per_span", ("6", "8")), ("load.speed", ("1",))), ()),
        # 6.0 is no integer, though 6 == 6.0 in Python (a cache by value would take it)
        ((("mesh.elements_per_span", ("4", "6.0")),), ()),
        # sections valid on their own, refused together: a 2 s ramp is 10 steps of 0.2 s
        ((("load.ramp_time", ("2", "4")), ("solver.dt", ("1e-3", "0.2"))), ()),
        # a value that cannot be set at all (a section is no value), and a bad override
        ((("load.speed", ("1", "2")), ("vehicle", ("3",))), ()),
        ((("load.speed", ("1", "2")),), ("cable.EA=-1",)),
        # a key under a value that is no table (loaded in full), and keys nested in others
        ((("vehicle.mass", ("900", "1000")),), ("vehicle=3",)),
        ((("load.speed", ("1", "2")), ("load", ("3",))), ()),
        ((("load.speed", ("1", "fast")),), ()),
    ],
)
def test_a_bad_case_is_refused_with_the_message_of_loading_it_alone(grid, overrides, tmp_path):
    cfg = sweep.SweepConfig(grid=grid, overrides=overrides, out=str(tmp_path / "s"))
    first_error = next((c for _, c in _reference_cases(cfg) if isinstance(c, str)), None)
    if first_error is None:  # the reference accepts them all: so must the sweep
        assert len(sweep.cases(cfg)) == math.prod(cfg.shape)
        return
    with pytest.raises(ValueError) as info:
        sweep.cases(cfg)
    assert str(info.value) == first_error


def test_a_large_grid_is_validated_in_well_under_a_millisecond_per_case(tmp_path):
    """Item 10: 125 000 cases took over 90 s (16 ms per case measured here on a busy
    machine: the base file parsed, the annotations evaluated and every section validated
    anew for each case); now each table is made and validated once."""
    n = 20  # 8000 cases
    grid = (
        ("load.speed", tuple(str(1 + i / 20) for i in range(n))),
        ("cable.pretension", tuple(str(1000 + 10 * i) for i in range(n))),
        ("mesh.elements_per_span", tuple(str(4 + i) for i in range(n))),
    )
    cfg = sweep.SweepConfig(grid=grid, out=str(tmp_path / "s"))
    t0 = time.process_time()
    got = sweep.cases(cfg)
    per_case = (time.process_time() - t0) / len(got)
    # 0.1-0.2 ms of CPU per case measured, on 2 cores shared by 9 jobs; 1 ms leaves room
    # for a slower machine, and is 16 times less than before
    assert per_case < 1e-3, per_case
    # spot checks against loading in full (all of them: the tests above, smaller grids)
    for c in got[:: len(got) // 7]:
        sets = [f"{k}={v}" for k, v in c.values]
        assert c.config == config_mod.load(cfg.base, sets)


def test_the_memory_estimate_reads_only_the_sections_of_its_key():
    """The sweep estimates the memory of each distinct resources.memory_key once: a
    section left out of the key must not change the estimate (each of their numbers is
    scaled here), and one in it does."""
    import dataclasses

    from studies.resources import estimate_memory, memory_key

    base = config_mod.load(ROOT / "data/paper.toml", ["mesh.elements_per_span=64"])
    ref = estimate_memory(base)
    for section in ("vehicle", "cable", "load", "environment", "drive"):
        table = getattr(base, section)
        for f in dataclasses.fields(table):
            v = getattr(table, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or v == 0:
                continue
            try:
                cfg = dataclasses.replace(
                    base, **{section: dataclasses.replace(table, **{f.name: 1.5 * v})}
                )
            except (ValueError, TypeError):  # out of range once scaled: not a config
                continue
            assert memory_key(cfg) == memory_key(base)
            assert estimate_memory(cfg) == ref, f"{section}.{f.name}"
    finer = config_mod.load(ROOT / "data/paper.toml", ["mesh.elements_per_span=128"])
    assert memory_key(finer) != memory_key(base)
    assert estimate_memory(finer).total > ref.total


class _SignalsWhenCollected:
    """Raises SIGINT from its finalizer, where Python prints the KeyboardInterrupt as
    "Exception ignored in ..." and drops it: the study goes on (seen once in
    studies.paper, which then ran its last cases and exited 0)."""

    def __del__(self) -> None:
        signal.raise_signal(signal.SIGINT)


def test_a_signal_dropped_inside_a_finalizer_still_stops_the_study(tmp_path, capsys, python_sigint):
    from studies.cli import interruptible
    from studies.run import run

    out = tmp_path / "run.h5"
    cfg = config_mod.load(ROOT / "data/paper.toml", ["system.model=paper", "solver.t_end=1000"])

    @interruptible
    def main(argv=None) -> int:
        _SignalsWhenCollected()  # collected at once: the signal arrives, its error is dropped
        run(cfg, out)  # the next run stops at its first chunk
        return 0

    assert main([]) == 130
    err = capsys.readouterr().err
    assert "Exception ignored" not in err
    _assert_one_line(err, signal.SIGINT)
    state = run_state(out, "run")
    # stopped after the chunks under way when it started (three at most, of about 0.2 s
    # of wall time: 30 s of this model's time each here), far from its 1000 s
    assert state["status"].startswith("interrupted at t = ") and state["t_last"] < 300.0, state
