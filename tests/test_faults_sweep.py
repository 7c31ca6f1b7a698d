"""Fault suite, processes: dead workers, a killed or interrupted sweep, a cluster that
loses its workers, an envelope with failed cases (issue 9, items 12-17;
docs/reliability.md)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import fault_tolerances as ftol
import h5py
import numpy as np
import pytest

from studies import filelock
from studies.pool import LocalPool, WorkerLost
from studies.results import run_state

ROOT = Path(__file__).resolve().parents[1]
# cases of about 2 s each (the continuum model at dt = 5e-4 over the 6 s profile and 114 s at
# rest after it: 1.5-1.8 s of loop, and the start-up of the process): long enough to be caught
# running, short enough for the default suite.  At 24 s in all a case had become 0.7 s with
# the faster loop and start-up, and a sweep signalled while its first case was seen running
# had once finished first (exit 0); before that, over the 6 s profile alone, likewise.
SLOW_CASE = [
    "--set", "mesh.elements_per_span=16", "--set", "solver.dt=5e-4", "--set", "solver.t_end=120",
]  # fmt: skip
GRID3 = ["--grid", "load.speed=1,2,3"]


def _children(pid: int) -> list[int]:
    kids = []
    for task in os.listdir(f"/proc/{pid}/task"):
        kids += [int(k) for k in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    return kids


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _wait_for(predicate, what: str, deadline: float = ftol.START_DEADLINE):
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    pytest.fail(f"timed out waiting for {what}")


def _running_case(folder: Path) -> Path | None:
    """A case file some worker is writing now: its lock is held and its run group is
    there (the lock is taken before the file is created)."""
    for lock in sorted(folder.glob("*=*.h5.lock")):
        case = lock.with_suffix("")
        try:
            with h5py.File(case, "r", locking=False) as f:
                running = f["run"].attrs["status"] == "running"
        except (OSError, KeyError):
            continue
        if running and filelock.is_locked(case):
            return case
    return None


def _holder(case: Path) -> int:
    return int(filelock.lock_path(case).read_text().split()[0])


def _sweep_command(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "studies.sweep",
        *GRID3,
        *SLOW_CASE,
        "--workers",
        "2",
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


def _default_sigint() -> None:
    """In the child before it runs: SIGINT at its default.  A process started in the
    background by a non-interactive shell (``pytest ... &``) ignores SIGINT, its children
    inherit that, and Python then installs no KeyboardInterrupt: a sweep started from such
    a pytest ignored the test's SIGINT and finished its cases (exit 0)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _sweep(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        _sweep_command(out, *extra),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )


# ------------------------------------------------------------------ the pool itself


def test_a_dead_worker_fails_only_its_task_and_the_pool_goes_on():
    with LocalPool(2) as pool:
        futs = {
            "value": pool.submit(math.sqrt, 16.0),
            "killed": pool.submit(signal.raise_signal, signal.SIGKILL),
            "exited": pool.submit(os._exit, 3),
            "raised": pool.submit(int, "not a number"),
            "after": pool.submit(math.sqrt, 81.0),
        }
        done = list(pool.as_completed(futs.values()))
    assert len(done) == 5
    assert futs["value"].result() == 4.0 and futs["after"].result() == 9.0
    with pytest.raises(WorkerLost, match="killed by SIGKILL while running this case"):
        futs["killed"].result()
    with pytest.raises(WorkerLost, match="exited with code 3"):
        futs["exited"].result()
    with pytest.raises(ValueError, match="not a number"):
        futs["raised"].result()


def test_workers_die_with_their_parent_even_on_sigkill():
    code = (
        "import time; from studies.pool import LocalPool; p = LocalPool(2); "
        "fs = [p.submit(time.sleep, 60) for _ in range(2)]; p._fill(); "
        "print(*[s.proc.pid for s in p._slots], flush=True); time.sleep(60)"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    workers = [int(x) for x in parent.stdout.readline().split()]
    assert len(workers) == 2 and all(_alive(w) for w in workers)
    parent.kill()
    parent.wait()
    _wait_for(
        lambda: not any(_alive(w) for w in workers),
        "the orphaned workers to die",
        ftol.ORPHAN_DEADLINE,
    )


# ------------------------------------------------------------------ 12-15: a real sweep


def test_killing_one_worker_fails_only_the_case_it_ran(tmp_path):
    out = tmp_path / "sweep"
    p = _sweep(out)
    case = _wait_for(lambda: _running_case(out), "a case to start")
    victim = _holder(case)
    os.kill(victim, signal.SIGKILL)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 1, stderr
    assert "3 cases: 2 run, 0 already complete, 1 failed" in stdout, stdout
    with h5py.File(out / "sweep.h5", "r") as f:
        status = [s.decode() for s in f["cases/status"][()]]
        assert f.attrs["failed"] == 1
    lost = [s for s in status if s != "complete"]
    assert len(lost) == 1 and f"worker process {victim} killed by SIGKILL" in lost[0]
    assert run_state(case, "run")["status"] == lost[0]  # the file says so too
    # a rerun runs only that case
    again = subprocess.run(
        _sweep_command(out),
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert again.returncode == 0 and "1 run, 2 already complete, 0 failed" in again.stdout


def test_a_sigkilled_sweep_leaves_no_orphans(tmp_path):
    out = tmp_path / "sweep"
    p = _sweep(out)
    _wait_for(lambda: _running_case(out), "a case to start")
    kids = _children(p.pid)
    assert len(kids) >= 2
    p.kill()
    p.communicate()
    _wait_for(lambda: not any(_alive(k) for k in kids), "the workers to die", ftol.ORPHAN_DEADLINE)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stopped_sweep_writes_its_index_and_exits_with_the_signal_code(tmp_path, sig, code):
    out = tmp_path / "sweep"
    p = _sweep(out)
    case = _wait_for(lambda: _running_case(out), "a case to start")
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == code, (case, stdout[-2000:], stderr[-2000:])
    assert stderr.count("\n") == 1 and "Traceback" not in stderr, stderr
    assert stderr.startswith(f"interrupted by {signal.Signals(sig).name}: ")
    assert "rerun the same command" in stderr
    with h5py.File(out / "sweep.h5", "r") as f:
        assert f.attrs["interrupted"] == signal.Signals(sig).name
        assert not f.attrs["complete"] and f.attrs["not_finished"] >= 1
        status = [s.decode() for s in f["cases/status"][()]]
        complete = f["cases/complete"][()]
    assert not complete.all() and len(status) == 3
    assert any(s.startswith("interrupted") for s in status)
    assert run_state(case, "run")["status"].startswith("interrupted")
    for k in _children(p.pid) if _alive(p.pid) else []:
        assert not _alive(k)


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path, capsys):
    from studies import sweep

    out = tmp_path / "sweep"
    out.mkdir()
    hold = (
        "import sys, time; from studies import filelock; filelock.acquire(sys.argv[1]); "
        "print('locked', flush=True); time.sleep(60)"
    )
    first = subprocess.Popen(
        [sys.executable, "-c", hold, str(out / sweep.INDEX_NAME)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:  # another process holds the folder, as a running sweep does
        assert first.stdout.readline().strip() == "locked"
        code = sweep.main(
            [
                "--grid",
                "load.speed=1,2",
                "--set",
                "system.model=paper",
                "--out",
                str(out),
                "--quiet",
            ]
        )
    finally:
        first.kill()
        first.wait()
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "another sweep is running in" in err
    assert not list(out.glob("*=*.h5"))  # no case ran


def test_cases_too_large_for_the_machine_are_refused_before_any_runs(tmp_path, capsys):
    from studies import sweep

    out = tmp_path / "sweep"
    code = sweep.main(
        ["--grid", "mesh.elements_per_span=8,100000000", "--out", str(out), "--quiet"]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "case mesh.elements_per_span=100000000 needs" in err and "GiB" in err
    assert not out.exists()


# ------------------------------------------------------------------ 14: Dask


def test_a_cluster_that_loses_every_worker_is_reported_after_the_timeout(tmp_path):
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    port = 8786 + os.getpid() % 1000
    address = f"tcp://127.0.0.1:{port}"
    sched = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--port",
            str(port),
            "--dashboard-address",
            ":0",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            address,
            "--no-nanny",
            "--nthreads",
            "1",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    out = tmp_path / "sweep"
    try:
        # the worker is registered before the sweep starts: the sweep samples the cluster
        # every POLL_SECONDS, and a worker that came and went between two of its first
        # samples (a fast case start) would leave its clock running from before the kill
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        p = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "studies.sweep",
                *GRID3,
                *SLOW_CASE,
                "--scheduler",
                address,
                "--worker-timeout",
                "3",
                "--out",
                str(out),
                "--quiet",
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        _wait_for(lambda: _running_case(out), "a case to start on the worker")
        worker.kill()
        t0 = time.monotonic()
        stdout, stderr = p.communicate(timeout=120)
        waited = time.monotonic() - t0
    finally:
        for proc in (worker, sched):
            proc.kill()
            proc.wait()
    assert p.returncode == 1, stderr
    assert "no Dask worker for 3 s (--worker-timeout)" in stderr
    assert 3.0 <= waited < 60.0
    with h5py.File(out / "sweep.h5", "r") as f:
        status = [s.decode() for s in f["cases/status"][()]]
    assert all(s.startswith("failed: no Dask worker") for s in status), status


# ------------------------------------------------------------------ 16: the envelope


def test_an_envelope_with_failed_cases_exits_1_and_marks_them(tmp_path):
    out = tmp_path / "env.h5"
    # The vehicle starts 0.3 m short of W1's rim: only the slowest speed ends before it.
    # The config refuses such runs up front (issue 22, item 7); here the sweep's own check
    # is skipped, so that its workers, which check each case again, fail the fast cases:
    # case failures the study did not foresee, as a Newton failure would be.
    skip = (
        "import sys; import fem.config as c; c._check_travel = lambda cfg: None; "
        "from studies.envelope import main; raise SystemExit(main(sys.argv[1:]))"
    )
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            skip,
            "--quick",
            "--quiet",
            "--elements",
            "4",
            "--set",
            "load.ramp_time=0.1",
            "--set",
            "load.hold_time=0.1",
            "--set",
            "solver.t_end=0.3",
            "--set",
            "tank.vehicle_start=39.3",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "case(s) failed" in last
    n_failed = int(last.split()[1])
    with h5py.File(out, "r") as f:
        g = f["envelope"]
        failed = g["failed"][()]
        assert failed.sum() == n_failed == g.attrs["failed"] and not g.attrs["complete"]
        assert np.all(np.isnan(g["min_tension"][()][failed]))
        assert np.all(np.isfinite(g["min_tension"][()][~failed]))
        assert all(s.decode().startswith("failed: ") for s in g["status"][()][failed])
    assert 0 < n_failed < 16
    assert r.stdout.count("FAILED") == 3 * n_failed  # in each of the three tables
    assert out.with_suffix(".png").stat().st_size > 0
