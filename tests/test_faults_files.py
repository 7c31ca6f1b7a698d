"""Fault suite, files: a full disk, two writers, bad output paths, run names, memory,
what a failed command says it left, studies that must not destroy earlier results, and
bitwise-identical reruns.  Item numbers refer to issue 9 (docs/reliability.md).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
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

from fem import config
from studies import filelock
from studies import run as run_mod
from studies.results import OutputError, RunWriter, read_run, run_state

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
# the 8-DOF model over 1 s, every step recorded: 1001 records, several flush blocks
FAST = ['system.model="paper"', "solver.t_end=1.0", "output.every=1"]


def _cfg(*extra: str) -> config.Config:
    return config.load(PAPER, [*FAST, *extra])


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _cli(module: str, *args: str, env: dict | None = None, timeout: float = 300):
    """Run ``python -m module args`` from the repository root; (code, stdout, stderr)."""
    r = subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=None if env is None else os.environ | env,
        timeout=timeout,
        check=False,
    )
    return r.returncode, r.stdout, r.stderr


def _one_line_error(err: str) -> str:
    assert err.startswith("error: "), err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# ------------------------------------------------------------------ 2: a full disk


def _fail_at(monkeypatch, nth: int, exc: BaseException) -> dict:
    """Make the writer's ``nth`` block write raise ``exc``; returns what it saw."""
    seen = {"calls": 0, "rows_before": None}
    orig = RunWriter._write_block
    # chunks of 16 steps: a block written per chunk, so that there is an nth block
    from solvers.loop import Integrator

    chunks = Integrator.chunks
    monkeypatch.setattr(Integrator, "chunks", lambda self: chunks(self, seconds=0.0))

    def write_block(self, m):
        seen["calls"] += 1
        if seen["calls"] == nth:
            seen["rows_before"] = self.n
            raise exc
        return orig(self, m)

    monkeypatch.setattr(RunWriter, "_write_block", write_block)
    return seen


DISK_ERRORS = [
    OSError(errno.ENOSPC, "No space left on device"),
    # what h5py raises: a RuntimeError whose text carries HDF5's errno
    RuntimeError(
        "Unable to synchronously flush file (file write failed: errno = 28, "
        "error message = 'No space left on device')"
    ),
]


@pytest.mark.parametrize("exc", DISK_ERRORS, ids=["OSError", "h5py RuntimeError"])
@pytest.mark.parametrize("nth", [1, 2, 4])
def test_a_failed_flush_ends_the_run_failed_no_space_left(tmp_path, monkeypatch, nth, exc):
    out = tmp_path / "r.h5"
    seen = _fail_at(monkeypatch, nth, exc)
    with pytest.raises(OutputError, match="no space left on device"):
        run_mod.run(_cfg(), out)
    kept = seen["rows_before"]
    r = read_run(out)
    assert not r.complete
    assert r.status.startswith("failed: no space left on device")
    assert r.attrs["records"] == kept and len(r.time) == kept
    # what the reader returns is data: the run's own output times, none of them zero rows
    np.testing.assert_allclose(r.time, 1e-3 * np.arange(kept), rtol=0, atol=1e-12)
    for key, values in r.data.items():
        assert len(values) == kept, key
    if kept:
        assert np.all(r["spans/a/tension_max"] > 0)  # no block of zeros (would read as slack)
    assert not filelock.lock_path(out).exists()  # the lock (and its reserve) is gone


def test_the_command_says_what_a_full_disk_left(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r.h5"
    seen = _fail_at(monkeypatch, 3, DISK_ERRORS[0])
    code = run_mod.main(["--out", str(out), "--quiet", *[f"--set={s}" for s in FAST]])
    assert code == 1
    err = _one_line_error(capsys.readouterr().err)
    assert "no space left on device" in err
    assert f"partial results in {out}:run, {seen['rows_before']} records" in err


def _mount_tmpfs(mnt: Path, options: str) -> Path:
    """A tmpfs at ``mnt`` (needs root and CAP_SYS_ADMIN); the test is skipped where it
    cannot be mounted."""
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs ({options}) here: {r.stderr.strip() or r.returncode}")
    return mnt


@pytest.fixture
def small_tmpfs(tmp_path):
    """An 8 MiB tmpfs."""
    mnt = _mount_tmpfs(tmp_path / "small", "size=8m")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def test_a_real_full_disk_fails_the_run_cleanly(small_tmpfs):
    # the case: exit 139 (segfault), status 'running', zeros in the last block;
    # here the disk fills after a few thousand records with per-element fields
    out = small_tmpfs / "run.h5"
    code, _, err = _cli(
        "studies.run",
        "--out",
        str(out),
        "--quiet",
        "--set",
        "output.every=1",
        "--set",
        'output.fields="full"',
    )
    assert code == 1, err
    _one_line_error(err)
    assert "no space left on device" in err and "partial results in" in err
    r = read_run(out)
    assert r.status.startswith("failed: no space left on device")
    n = r.attrs["records"]
    assert n > 100 and len(r.time) == n
    np.testing.assert_allclose(r.time, 1e-3 * np.arange(n), rtol=0, atol=1e-9)
    assert np.all(r["spans/a/tension_max"] > 0) and np.all(r["spans/a/tension"] > 0)
    assert r["spans/a/tension"].shape == (n, 16)
    assert not filelock.lock_path(out).exists()


# ------------------------------------------------------------------ 2: the reader


def test_the_reader_trusts_records_not_the_dataset_length(tmp_path):
    out = tmp_path / "r.h5"
    run_mod.run(_cfg(), out)
    n = read_run(out).attrs["records"]
    with h5py.File(out, "a") as f:  # as a block cut off by a full disk leaves it
        g = f["run"]
        g.attrs["status"] = "running"
        g.attrs["complete"] = False  # (a run that says both is damaged: item 13 of issue 22)
        # (a closed run's time is a fixed-size scale, docs/hdf5.md; the data stay resizable)
        for ds in [g["spans/a/tension_max"], g["vehicle/position"]]:
            ds.resize((n + 200, *ds.shape[1:]))  # 200 rows of zeros beyond the data
    r = read_run(out)
    assert len(r.time) == n and len(r["spans/a/tension_max"]) == n
    assert len(r["vehicle/position"]) == n
    assert np.all(r["spans/a/tension_max"] > 0)


def test_a_killed_run_leaves_a_readable_file_whose_status_shows_it(tmp_path):
    out = tmp_path / "r.h5"
    code = (
        "import sys; from fem import config; from studies.run import run; "
        "run(config.load('data/paper.toml', ['solver.t_end=60', 'load.hold_time=56', "
        "'load.speed=0.5', 'output.every=1', 'mesh.elements_per_span=8']), sys.argv[1])"
    )
    p = subprocess.Popen([sys.executable, "-c", code, str(out)], cwd=ROOT)
    try:
        deadline = time.monotonic() + ftol.START_DEADLINE
        while time.monotonic() < deadline:
            try:  # HDF5's own lock keeps readers out while the file is written
                with h5py.File(out, "r", locking=False) as f:
                    if f["run"].attrs["records"] >= 400:
                        break
            except (OSError, KeyError):
                pass
            time.sleep(0.2)
        else:
            pytest.fail("the run did not write 400 records in time")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    s = run_state(out, "run")
    assert s["status"] == "running" and s["abandoned"]  # nobody holds its lock any more
    r = read_run(out)
    assert len(r.time) == r.attrs["records"] >= 400
    assert np.all(np.diff(r.time) > 0)
    # the next writer is not blocked by the lock file the killed one left
    run_mod.run(_cfg(), out, name="after")


# ------------------------------------------------------------------ 3: two writers


def test_a_second_writer_stops_before_it_opens_the_file(tmp_path):
    out = tmp_path / "shared.h5"
    w = RunWriter(out, "first", config_text="")
    try:
        code, _, err = _cli(
            "studies.run",
            "--out",
            str(out),
            "--name",
            "second",
            "--quiet",
            "--set",
            "solver.t_end=0.01",
            env={"HDF5_USE_FILE_LOCKING": "FALSE"},  # HDF5's own locking off, as on NFS
        )
    finally:
        w.close(complete=True)
    assert code == 2
    err = _one_line_error(err)
    assert f"{out} is being written by another process (held by process {os.getpid()}" in err
    with h5py.File(out, "r") as f:
        assert list(f) == ["first"] and f["first"].attrs["complete"]


@contextlib.contextmanager
def _held_elsewhere(target: Path):
    """Another process holding ``target``'s lock while the block runs; yields it."""
    code = (
        "import sys, time; from studies import filelock; filelock.acquire(sys.argv[1]); "
        "print('locked', flush=True); time.sleep(60)"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(target)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline().strip() == "locked"
        yield p
    finally:
        p.kill()
        p.wait()


def test_a_lock_is_freed_when_its_holder_is_killed(tmp_path):
    target = tmp_path / "x.h5"
    with _held_elsewhere(target) as p:
        with pytest.raises(filelock.FileLockedError, match=f"held by process {p.pid}"):
            filelock.acquire(target)
        assert filelock.is_locked(target)
    assert not filelock.is_locked(target)
    with filelock.acquire(target):
        assert filelock.is_locked(target)
    assert not filelock.lock_path(target).exists()


def test_a_symlink_takes_its_targets_lock(tmp_path):
    """link.h5 -> target.h5: one file, one lock.  The sidecar was named after the path as
    given, so a second writer came in through the link beside a live run (with HDF5's
    own locking off the file was left unreadable)."""
    target = tmp_path / "target.h5"
    (tmp_path / "sub").mkdir()
    link = tmp_path / "sub" / "link.h5"
    link.symlink_to(target)  # the target need not exist yet
    assert filelock.lock_path(link) == filelock.lock_path(target)
    with _held_elsewhere(target) as p:
        with pytest.raises(filelock.FileLockedError, match=f"held by process {p.pid}"):
            filelock.acquire(link)


def test_the_lock_is_reentrant_within_a_process(tmp_path):
    target = tmp_path / "x.h5"
    with filelock.acquire(target), filelock.acquire(target):
        assert filelock.lock_path(target).exists()
    assert not filelock.lock_path(target).exists()


def test_without_flock_an_exclusive_sidecar_is_used(tmp_path, monkeypatch):
    def no_flock(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(filelock.fcntl, "flock", no_flock)
    target = tmp_path / "x.h5"
    sidecar = filelock.lock_path(target)
    with filelock.acquire(target) as lock:
        assert lock.mode == "excl" and sidecar.read_text().startswith(f"{os.getpid()} on ")
    assert not sidecar.exists()
    host = __import__("socket").gethostname()
    sidecar.write_text(f"1 on {host}\n")  # a live process (init) holds it
    with pytest.raises(filelock.FileLockedError, match="if no process is writing it, delete"):
        filelock.acquire(target)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    sidecar.write_text(f"{dead} on {host}\n")  # its holder is gone: taken over
    with filelock.acquire(target) as lock:
        assert lock.mode == "excl"


def test_the_docs_no_longer_say_disabled_locking_is_safe():
    text = (ROOT / "docs" / "sweeps.md").read_text()
    assert "HDF5_USE_FILE_LOCKING=FALSE" in text
    assert "This is safe here because no" not in text
    assert ".lock" in text


# ------------------------------------------------------------------ 5: run names


@pytest.mark.parametrize("name", ["run/time", "", ".", "..", "a/", " run"])
def test_the_writer_refuses_a_run_name_that_is_not_one_component(tmp_path, name):
    with pytest.raises(ValueError, match="must be a single name"):
        RunWriter(tmp_path / "r.h5", name, config_text="")
    assert not (tmp_path / "r.h5").exists()


def test_name_with_a_slash_and_overwrite_deletes_nothing(tmp_path, capsys):
    out = tmp_path / "r.h5"
    run_mod.run(_cfg("solver.t_end=0.1"), out)
    before = _digest(out)
    code = run_mod.main(
        [
            "--out",
            str(out),
            "--name",
            "run/time",
            "--overwrite",
            "--quiet",
            "--set",
            "solver.t_end=0.01",
        ]
    )
    assert code == 2 and "run name 'run/time'" in _one_line_error(capsys.readouterr().err)
    assert _digest(out) == before and read_run(out).complete


# ------------------------------------------------------------------ 18: output paths


def _bad_outputs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    folder = tmp_path / "folder"
    folder.mkdir()
    text = tmp_path / "notes.h5"
    text.write_text("my notes, not HDF5\n")
    parent_file = tmp_path / "plain"
    parent_file.write_text("x")
    return {
        "a directory": (folder, "is a directory"),
        "a non-HDF5 file": (text, "is not an HDF5 file"),
        "a file as its folder": (parent_file / "r.h5", "is a file, not a folder"),
    }


@pytest.mark.parametrize("kind", ["a directory", "a non-HDF5 file", "a file as its folder"])
def test_an_unusable_output_is_refused_before_anything_and_nothing_is_claimed(
    tmp_path, capsys, kind
):
    path, why = _bad_outputs(tmp_path)[kind]
    before = _digest(path) if path.is_file() else None
    code = run_mod.main(["--out", str(path), "--quiet", "--set", "solver.t_end=0.01"])
    assert code == 2
    err = _one_line_error(capsys.readouterr().err)
    assert why in err and "partial results" not in err
    if before is not None:
        assert _digest(path) == before  # left as it was


def test_a_read_only_filesystem_is_refused_before_anything(tmp_path):
    mnt = _mount_tmpfs(tmp_path / "ro", "size=1m,ro")
    try:
        code, _, err = _cli(
            "studies.run", "--out", str(mnt / "r.h5"), "--quiet", "--set", "solver.t_end=0.01"
        )
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
    assert code == 2
    err = _one_line_error(err)
    assert "read-only file system" in err and "partial results" not in err


def test_a_refused_lock_says_so_not_partial_results(tmp_path, capsys):
    out = tmp_path / "r.h5"
    code = (
        "import sys, time; from studies import filelock; filelock.acquire(sys.argv[1]); "
        "print('locked', flush=True); time.sleep(60)"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(out)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline().strip() == "locked"
        rc = run_mod.main(["--out", str(out), "--quiet", "--set", "solver.t_end=0.01"])
    finally:
        p.kill()
        p.wait()
    assert rc == 2
    err = _one_line_error(capsys.readouterr().err)
    assert "being written by another process" in err and "partial results" not in err
    assert not out.exists()


def test_a_memory_error_says_nothing_was_written(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r.h5"

    def no_memory(cfg):
        raise MemoryError

    monkeypatch.setattr(run_mod, "build_model", no_memory)
    assert run_mod.main(["--out", str(out), "--quiet", "--set", "solver.t_end=0.01"]) == 1
    err = _one_line_error(capsys.readouterr().err)
    assert "out of memory (nothing was written)" in err and not out.exists()


def test_a_failure_before_an_overwrite_leaves_the_earlier_run_and_says_so(
    tmp_path, monkeypatch, capsys
):
    out = tmp_path / "r.h5"
    run_mod.run(_cfg("solver.t_end=0.1"), out)
    before = _digest(out)

    def no_memory(cfg):
        raise MemoryError

    monkeypatch.setattr(run_mod, "build_model", no_memory)
    args = ["--out", str(out), "--overwrite", "--quiet", "--set", "solver.t_end=0.01"]
    assert run_mod.main(args) == 1
    err = _one_line_error(capsys.readouterr().err)
    assert f"the earlier run 'run' in {out} is unchanged" in err
    assert _digest(out) == before


# ------------------------------------------------------------------ 19: memory


def test_a_run_too_large_for_the_machine_is_refused_with_the_estimate(tmp_path, capsys):
    out = tmp_path / "r.h5"
    code = run_mod.main(["--out", str(out), "--quiet", "--set", "mesh.elements_per_span=100000000"])
    assert code == 2
    err = _one_line_error(capsys.readouterr().err)
    assert "the run needs about" in err and "GiB" in err and "available" in err
    assert "3e+08 DOFs" in err and "mesh.elements_per_span" in err
    assert not out.exists()


def test_check_memory_compares_with_the_given_memory():
    from studies.resources import MemoryEstimateError, check_memory, estimate_memory

    cfg = config.load(PAPER, ["mesh.elements_per_span=1000"])
    est = estimate_memory(cfg)
    assert est.ndof == run_mod.build_model(cfg).ndof  # counted without building it
    assert check_memory(cfg, available=est.total) == est
    with pytest.raises(MemoryEstimateError, match="2 at once"):
        check_memory(cfg, available=est.total, parallel=2)


def test_memory_estimate_counts_the_loop_s_chunk_buffers():
    import inspect

    from solvers.loop import N_BUFFERS, Integrator
    from studies.resources import CHUNK_BUFFER_BYTES, CHUNK_BUFFERS, CHUNK_SECONDS

    assert CHUNK_BUFFERS == N_BUFFERS
    defaults = inspect.signature(Integrator.chunks).parameters
    assert defaults["buffer_bytes"].default == CHUNK_BUFFER_BYTES
    assert defaults["seconds"].default == CHUNK_SECONDS


def test_available_memory_reads_meminfo(tmp_path, monkeypatch):
    from studies import resources
    from studies.resources import _meminfo_available, available_memory

    fake = tmp_path / "meminfo"
    fake.write_text("MemTotal:  100 kB\nMemFree:  50 kB\nMemAvailable:   1234 kB\n")
    assert _meminfo_available(str(fake)) == 1234 * 1024
    assert _meminfo_available(str(tmp_path / "missing")) is None
    real = available_memory()
    assert real is None or real > 0
    # capped by MemAvailable: checked on a fixed value, since two reads of the real one
    # differ while other processes run (a CI run saw 36 kB less on the second read)
    monkeypatch.setattr(resources, "_meminfo_available", lambda path="/proc/meminfo": 2**30)
    capped = available_memory()
    assert 0 < capped <= 2**30


@pytest.mark.parametrize(
    ("n", "t_end"),
    [(1024, 0.05), pytest.param(8192, 0.25, marks=pytest.mark.slow)],
)
def test_the_estimate_bounds_the_measured_peak(tmp_path, n, t_end):
    # the estimate is a refusal threshold: it must not fall below what a run really takes
    code = (
        "import sys; from fem import config; from studies.run import run; "
        "from studies.resources import estimate_memory; "
        "cfg = config.load('data/paper.toml', [f'mesh.elements_per_span={sys.argv[2]}', "
        "f'solver.t_end={sys.argv[3]}', 'output.every=1', 'output.fields=\"full\"']); "
        "run(cfg, sys.argv[1]); "
        "hwm = next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') "
        "if l.startswith('VmHWM')); print(hwm, estimate_memory(cfg).total)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "m.h5"), str(n), str(t_end)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    peak, estimate = map(int, r.stdout.split())
    assert peak <= estimate <= ftol.MEMORY_ESTIMATE_MAX_RATIO * peak


# ------------------------------------------------------------------ 1: studies keep files


def _existing_results(path: Path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.create_group("earlier").attrs["note"] = "results worth keeping"
    return _digest(path)


STUDY_CASES = [
    # (module, extra arguments, what the message names)
    ("studies.convergence", ["--set", "load.speeed=2"], "unknown key"),
    ("studies.convergence", ["--set", "vehicle.mass=-1"], "vehicle.mass = -1"),
    ("studies.convergence", [], "pass --overwrite"),
    ("studies.paper", ["--config", "missing.toml"], "config file not found"),
    ("studies.paper", ["--elements", "1"], "elements_per_span = 1"),
    ("studies.paper", [], "pass --overwrite"),
    ("studies.verification", [], "pass --overwrite"),
    ("studies.envelope", ["--set", "cable.area=0"], "cable.area = 0"),
    ("studies.envelope", [], "pass --overwrite"),
]


@pytest.mark.parametrize(("module", "args", "named"), STUDY_CASES)
def test_a_study_touches_no_existing_file_before_its_input_is_valid(
    tmp_path, capsys, module, args, named
):
    import importlib

    out = tmp_path / "results.h5"
    before = _existing_results(out)
    code = importlib.import_module(module).main(["--out", str(out), "--quiet", *args])
    assert code == 2
    err = _one_line_error(capsys.readouterr().err)
    assert named in err
    assert _digest(out) == before


def test_benchmark_refuses_to_replace_its_json_without_overwrite(tmp_path, capsys):
    from studies import benchmark

    out = tmp_path / "b.json"
    out.write_text('{"earlier": 1}')
    assert benchmark.main(["--quick", "--out", str(out)]) == 2
    assert "pass --overwrite" in _one_line_error(capsys.readouterr().err)
    assert out.read_text() == '{"earlier": 1}'


def test_paper_both_writes_beside_out_and_nowhere_else(tmp_path, monkeypatch, capsys):
    from studies import paper

    assert paper.outputs("both", "x/p.h5") == {"paper": "x/p.h5", "fe": "x/p_fe.h5"}
    assert paper.outputs("fe", None) == {"fe": "data/results/paper_fe.h5"}
    monkeypatch.chdir(tmp_path)  # the default data/results/ would be here
    mine = tmp_path / "mine" / "p.h5"
    before = _existing_results(mine.with_name("p_fe.h5"))
    code = paper.main(["--model", "both", "--out", str(mine), "--quiet", "--config", str(PAPER)])
    assert code == 2
    assert "p_fe.h5 exists" in _one_line_error(capsys.readouterr().err)
    assert _digest(mine.with_name("p_fe.h5")) == before and not mine.exists()
    assert not (tmp_path / "data").exists()


def test_a_sweep_out_that_is_a_file_is_refused(tmp_path, capsys):
    from studies import sweep

    out = tmp_path / "notes.txt"
    out.write_text("keep me")
    code = sweep.main(
        ["--grid", "load.speed=1,2", "--set", "system.model=paper", "--out", str(out), "--quiet"]
    )
    assert code == 2 and "is a file" in _one_line_error(capsys.readouterr().err)
    assert out.read_text() == "keep me"


# ------------------------------------------------------------------ reruns are identical

VOLATILE = {"created", "wall_time"}  # timestamps and wall times (the brief's exception)


def _attr(f: h5py.File, v) -> object:
    """An attribute as comparable data; object references (the dimension scales) by the
    name of what they point to, since their addresses mean nothing outside the file."""
    if isinstance(v, h5py.Reference):
        return f[v].name
    if isinstance(v, np.void) and v.dtype.names:
        return tuple(_attr(f, v[n]) for n in v.dtype.names)
    if isinstance(v, np.ndarray) and (v.dtype.kind == "O" or v.dtype.names):
        return [_attr(f, x) for x in v.ravel()]
    return np.asarray(v).tobytes()


def _contents(path: Path) -> dict:
    items: dict = {}

    def visit(name, obj):
        attrs = {k: _attr(obj.file, v) for k, v in obj.attrs.items() if k not in VOLATILE}
        data = obj[()].tobytes() if isinstance(obj, h5py.Dataset) else None
        items[name] = (attrs, data, getattr(obj, "dtype", None))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return items


@pytest.mark.parametrize(
    "sets",
    [FAST, ["solver.t_end=0.5", "mesh.elements_per_span=8", 'output.fields="full"']],
    ids=["8-DOF model", "continuum with remeshes"],
)
def test_a_rerun_is_bitwise_identical(tmp_path, sets):
    cfg = config.load(PAPER, sets)
    run_mod.run(cfg, tmp_path / "a.h5")
    run_mod.run(cfg, tmp_path / "b.h5")
    a, b = _contents(tmp_path / "a.h5"), _contents(tmp_path / "b.h5")
    assert a.keys() == b.keys() and len(a) > 20
    different = [k for k in a if a[k] != b[k]]
    assert not different, different


def test_peak_memory_does_not_grow_with_run_length(tmp_path):
    # Every field of the planar model recorded every step, for 3 s and 12 s of the
    # validation case, each in a fresh process.  What may grow: the per-step scalars a
    # file run keeps in memory for its summary (about 80 channels: 0.65 kB per record, 6 MB
    # for the 9000 more records) and HDF5's chunk indices (a few MB).  HDF5 2.0's own chunk
    # caches (8 MiB per dataset) had made the longer run's peak 117 MB higher (433 against
    # 316 MB); with one chunk per dataset it is 4 MB higher.
    code = (
        "import sys; from fem import config; from studies.run import run; "
        "cfg = config.load('data/paper.toml', ['mesh.elements_per_span=128', "
        "'cable.kinematics=\"planar\"', f'solver.t_end={sys.argv[2]}', 'output.every=1', "
        "'output.fields=\"full\"']); run(cfg, sys.argv[1], keep=False); "
        "from studies.benchmark import _peak_rss_mb; print(_peak_rss_mb())"
    )
    peaks = []
    for t_end in (3.0, 12.0):
        r = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path / f"m{t_end}.h5"), str(t_end)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        )
        peaks.append(float(r.stdout.split()[-1]))  # MiB (VmHWM)
    assert peaks[1] - peaks[0] <= ftol.MEMORY_GROWTH_MB, peaks
