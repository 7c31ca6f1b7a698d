"""Fault suite, results files, second round (issue 22, items 11-13): a second writer
through a hard link, a full disk in the middle of a flush, damaged attributes of a run.
docs/reliability.md lists the guarantees these tests check."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from fem.model import Channel
from studies import filelock, results
from studies import run as run_mod
from studies.errors import DamagedResultsError
from studies.results import OutputError, RunWriter, list_runs, read_run, run_state

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
# the 8-DOF model over 0.2 s, every step recorded: a run of 201 records in a second
FAST = ['system.model="paper"', "solver.t_end=0.2", "output.every=1"]


def _cli(module: str, *args: str, env: dict | None = None, timeout: float = 120):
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


def _run(out: Path, name: str = "run") -> None:
    from fem import config

    run_mod.run(config.load(PAPER, FAST), out, name=name)


# ------------------------------------------------------------ 12: a full disk in a flush

ROWS = 100  # records per block in the writer tests below (flush_every, BLOCK_BYTES cut)


def _writer_with_one_big_flush(path: Path) -> RunWriter:
    """A writer whose flush of 1000 records goes in blocks of ROWS records."""
    return RunWriter(path, "run", config_text="", flush_every=ROWS, flush_bytes=1 << 40)


def _append(w: RunWriter, n: int) -> np.ndarray:
    t = 1e-3 * np.arange(n)
    w.append_block(
        t,
        {
            "x": Channel(np.sin(t) + 2.0, "m", "a scalar"),
            "f": Channel(np.outer(t, np.arange(1, 5)) + 1.0, "N", "an array", "element"),
        },
    )
    return t


# where the 4th block of a flush fails, and the records kept: 3 blocks of ROWS before it,
# and of the 4th (written, its flush failed, flushed again once the reserve is given back)
# its rows that read back as written
FAILURES = {
    "its write": 3 * ROWS,
    "its flush": 4 * ROWS,
    "its flush, twice": 3 * ROWS,  # the flush after the reserve was given back fails too
    "its flush, a chunk lost": 3 * ROWS + 50,  # rows from 350 of one dataset read as 0
}


@pytest.mark.parametrize("where", FAILURES)
def test_a_failed_block_keeps_every_record_that_reached_the_file(tmp_path, monkeypatch, where):
    # the case: one failed write discarded the whole flush (96 of 3473 rows kept)
    monkeypatch.setattr(results, "BLOCK_BYTES", 1)  # blocks of flush_every records
    out = tmp_path / "r.h5"
    w = _writer_with_one_big_flush(out)
    calls = {"n": 0}
    fail_at = 4
    enospc = OSError(errno.ENOSPC, "No space left on device")
    if where == "its write":
        orig = RunWriter._write_block

        def write_block(self, m):
            calls["n"] += 1
            if calls["n"] == fail_at:
                raise enospc
            return orig(self, m)

        monkeypatch.setattr(RunWriter, "_write_block", write_block)
    else:  # the data's flush after the block was written (what a real full disk gave)
        orig_flush = h5py.File.flush
        # the writer's flushes: 2 per block (the data, then the count), then the retry
        first = 2 * (fail_at - 1) + 1
        failing = {first, first + 1} if where.endswith("twice") else {first}

        def flush(self):
            calls["n"] += 1
            if calls["n"] in failing:
                if where.endswith("lost"):
                    self["run/x"][3 * ROWS + 50 : 4 * ROWS] = 0.0  # a chunk HDF5 dropped
                raise RuntimeError("Can't flush cache (errno = 28, error message = 'No space')")
            return orig_flush(self)

        monkeypatch.setattr(h5py.File, "flush", flush)
    t = 1e-3 * np.arange(1000)
    with pytest.raises(OutputError, match="no space left on device"):
        _append(w, 1000)  # one flush of 10 blocks
    kept = FAILURES[where]
    r = read_run(out)
    assert r.attrs["records"] == kept and len(r.time) == kept
    assert r.status == (
        f"failed: no space left on device (kept {kept} records, to t = {t[kept - 1]:.6g} s)"
    )
    np.testing.assert_array_equal(r.time, t[:kept])
    np.testing.assert_array_equal(r["x"], np.sin(t[:kept]) + 2.0)
    np.testing.assert_array_equal(r["f"], np.outer(t[:kept], np.arange(1, 5)) + 1.0)


def test_remesh_events_are_kept_with_the_records_of_their_block(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "BLOCK_BYTES", 1)
    out = tmp_path / "r.h5"
    w = _writer_with_one_big_flush(out)
    for t_ev in (0.05, 0.15, 0.25, 0.35):  # one in each of the first four blocks (0.1 s each)
        w.remesh_event(t_ev, "a", np.ones(3), np.ones(3), (1.0, 1.0))
    orig, calls = RunWriter._write_block, {"n": 0}

    def write_block(self, m):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return orig(self, m)

    monkeypatch.setattr(RunWriter, "_write_block", write_block)
    with pytest.raises(OutputError):
        _append(w, 1000)
    r = read_run(out)
    assert len(r.time) == 2 * ROWS  # to t = 0.199 s
    assert [ev["time"] for ev in r.remesh] == [0.05, 0.15]  # the events of those records


@pytest.fixture
def small_tmpfs(tmp_path):
    """An 8 MiB tmpfs (root and CAP_SYS_ADMIN; skipped where it cannot be mounted)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def test_a_real_full_disk_keeps_all_but_the_block_being_written(small_tmpfs):
    out = small_tmpfs / "run.h5"
    code, _, err = _cli(
        "studies.run", "--out", str(out), "--quiet", "--set", "output.every=1",
        "--set", 'output.fields="full"',
    )  # fmt: skip
    assert code == 1, err
    err = _one_line_error(err)
    r = read_run(out)
    n = r.attrs["records"]
    assert r.status.startswith(f"failed: no space left on device (kept {n} records")
    # rows HDF5 had given the datasets (their extents) when the disk filled, counted from
    # the file, and the largest block a flush writes (results.BLOCK_BYTES of values)
    with h5py.File(out, "r") as f:
        g = f["run"]
        per_record = []
        g.visititems(
            lambda k, o: (
                per_record.append(o)
                if isinstance(o, h5py.Dataset) and not o.is_scale and not k.startswith("remesh/")
                else None
            )
        )
        extent = min(ds.shape[0] for ds in per_record)
        record_bytes = sum(ds.dtype.itemsize * int(np.prod(ds.shape[1:])) for ds in per_record)
    block = max(200, results.BLOCK_BYTES // record_bytes)
    assert extent - block <= n <= extent  # it kept 96 of 3473 rows before
    np.testing.assert_allclose(r.time, 1e-3 * np.arange(n), rtol=0, atol=1e-9)
    assert np.all(r["spans/a/tension"] > 0)  # data, not a block of zeros
    # the message says what the file says (it said "could not be written" and quoted it)
    assert f"marked '{r.status}'" in err and "could not be written" not in err


def test_the_message_says_what_the_file_holds_when_only_the_close_wrote_the_status(
    tmp_path, monkeypatch
):
    # the flush after the status fails, but closing the file writes it: the message said
    # "its status could not be written" beside the status the file then had
    out = tmp_path / "r.h5"
    w = RunWriter(out, "run", config_text="", flush_every=ROWS)
    _append(w, 3 * ROWS)  # flushed: 300 records kept
    orig_write, orig_flush = RunWriter._write_block, h5py.File.flush
    state = {"failed": False}

    def write_block(self, m):
        state["failed"] = True
        raise OSError(errno.ENOSPC, "No space left on device")

    def flush(self):
        if state["failed"]:
            raise RuntimeError("Can't flush cache (errno = 28)")
        return orig_flush(self)

    monkeypatch.setattr(RunWriter, "_write_block", write_block)
    monkeypatch.setattr(h5py.File, "flush", flush)
    with pytest.raises(OutputError) as info:
        _append(w, ROWS)
    monkeypatch.setattr(h5py.File, "flush", orig_flush)
    state["failed"] = False
    s = run_state(out)
    assert s["status"] == "failed: no space left on device (kept 300 records, to t = 0.299 s)"
    assert str(info.value).endswith(f"run 'run' marked '{s['status']}'")
    del orig_write


# ------------------------------------------------------------ 13: reading damaged files

# the continuum model, 4 elements per span over 0.2 s: 201 records, an element axis of 4
CONTINUUM = ["solver.t_end=0.2", "output.every=1", "mesh.elements_per_span=4"]


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory) -> tuple[Path, results.RunData]:
    """A complete run of the continuum model, and what read_run gives of it."""
    from fem import config

    out = tmp_path_factory.mktemp("complete") / "run.h5"
    run_mod.run(config.load(PAPER, CONTINUUM), out)
    return out, read_run(out)


def _damaged_copy(complete_run, tmp_path: Path, **attrs) -> Path:
    """A copy of the complete run with attributes set (None: deleted)."""
    src, _ = complete_run
    out = tmp_path / "damaged.h5"
    out.write_bytes(src.read_bytes())
    with h5py.File(out, "a") as f:
        for k, v in attrs.items():
            if v is None:
                del f["run"].attrs[k]
            else:
                f["run"].attrs[k] = v
    return out


def test_the_fixture_run_has_more_records_than_elements(complete_run):
    _, ref = complete_run
    assert ref.complete and len(ref.time) == 201
    assert ref["spans/a/tension"].shape == (201, 4)  # the element axis the fallback took


@pytest.mark.parametrize(
    ("attrs", "problem"),
    [
        ({"records": None, "status": None}, "no attribute 'status'"),
        ({"records": None}, "no attribute 'records'"),
        ({"records": 1e9}, "attribute 'records' = 1000000000.0 is not a whole number"),
        ({"records": "lots"}, "attribute 'records' = 'lots' is not a whole number"),
        ({"records": 10**9}, "attribute 'records' = 1000000000, but dataset 'time' holds 201"),
        ({"records": -1}, "attribute 'records' = -1, but dataset"),
        ({"records": True}, "attribute 'records' = True is not a whole number"),
        ({"records": np.arange(3)}, "attribute 'records' = array([0, 1, 2]) is not a whole"),
        ({"status": 7}, "attribute 'status' = 7 is not text"),
        ({"complete": None}, "no attribute 'complete'"),
        ({"complete": "yes"}, "attribute 'complete' = 'yes' is not true or false"),
        ({"status": "running"}, "attribute 'complete' is true, but its status is 'running'"),
    ],
    ids=lambda v: v if isinstance(v, str) else "-".join(f"{k}={v[k]!r}" for k in v)[:30],
)
def test_a_damaged_run_is_named_and_never_read_as_complete(complete_run, tmp_path, attrs, problem):
    out = _damaged_copy(complete_run, tmp_path, **attrs)
    with pytest.raises(DamagedResultsError) as info:
        read_run(out)
    assert str(info.value) == f"{out}, run 'run' is damaged: " + str(info.value.problem)
    assert problem in info.value.problem
    s = run_state(out)  # the status of a damaged run, without a traceback
    assert s is not None and not s["complete"] and problem in s["damaged"]
    assert s["status"] == f"damaged: {s['damaged']}"


def test_an_abandoned_old_run_without_records_reads_every_record(complete_run, tmp_path):
    # a writer of before the count was kept at every flush, killed: status 'running', no
    # 'records'; the reader took the shortest dataset, the element axis (16 of 601)
    _, ref = complete_run
    out = _damaged_copy(complete_run, tmp_path, records=None, status="running", complete=False)
    r = read_run(out)
    assert not r.complete and len(r.time) == len(ref.time)
    np.testing.assert_array_equal(r["spans/a/tension"], ref["spans/a/tension"])
    assert run_state(out)["records"] == len(ref.time)


def test_a_structurally_damaged_file_is_named(complete_run, tmp_path):
    # what two writers left (h5py: "wrong B-tree signature"): the group B-tree's signature
    src, _ = complete_run
    data = bytearray(src.read_bytes())
    at = data.find(b"TREE")
    data[at : at + 4] = b"XXXX"
    out = tmp_path / "broken.h5"
    out.write_bytes(bytes(data))
    with pytest.raises(DamagedResultsError, match=f"^{out} is damaged: .*B-tree"):
        list_runs(out)
    with pytest.raises(DamagedResultsError, match=f"^{out}, run 'run' is damaged: "):
        read_run(out)
    s = run_state(out)
    assert not s["complete"] and "B-tree" in s["damaged"]


def test_the_command_refuses_a_damaged_run_and_overwrite_replaces_it(complete_run, tmp_path):
    out = _damaged_copy(complete_run, tmp_path, records=1e9)  # a traceback before
    args = ("studies.run", "--out", str(out), "--quiet", *[f"--set={s}" for s in FAST])
    code, _, err = _cli(*args)
    assert code == 2
    err = _one_line_error(err)
    assert f"{out}: run 'run' cannot be read, the file is damaged" in err
    assert "'records' = 1000000000.0" in err and "--overwrite" in err
    code, _, err = _cli(*args, "--overwrite")  # how a user recovers: replace the run
    assert code == 0, err
    r = read_run(out)
    assert r.complete and r.attrs["records"] == len(r.time) == 201


_WRITER = """
import sys, time
import numpy as np
from fem.model import Channel
from studies.results import RunWriter
w = RunWriter(sys.argv[1], "run", config_text="", flush_every=10)
w.append_block(np.arange(30.0), {"x": Channel(np.ones(30), "m", "x")})
w.flush()
print("written", flush=True)
time.sleep(60)
"""


def _writer_elsewhere(out: Path) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(out)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "written"
    return p


def test_the_state_of_a_run_being_written_says_so(tmp_path):
    out = tmp_path / "live.h5"
    p = _writer_elsewhere(out)  # HDF5's own locking on: it kept readers out
    try:
        s = run_state(out)
        assert s is not None, "a run being written read as no run at all"
        assert s["writing"] and not s["abandoned"] and not s["complete"]
        assert s["status"] == "running" and s["records"] == 30 and s["t_last"] == 29.0
        with pytest.raises(filelock.FileLockedError, match="is being written by another"):
            read_run(out)
    finally:
        p.kill()
        p.wait()
    s = run_state(out)
    assert s["status"] == "running" and s["abandoned"] and not s["writing"]


# ------------------------------------------------------------ 11: a hard link, two writers

NO_HDF5_LOCKS = {"HDF5_USE_FILE_LOCKING": "FALSE"}  # HDF5's own locking off, as on NFS


def _run_through(out: Path, name: str) -> tuple[int, str]:
    code, _, err = _cli(
        "studies.run", "--out", str(out), "--name", name, "--quiet",
        *[f"--set={s}" for s in FAST], env=NO_HDF5_LOCKS,
    )  # fmt: skip
    return code, err


def _first_run_and_a_link(tmp_path: Path) -> tuple[Path, Path, results.RunData]:
    x, y = tmp_path / "x.h5", tmp_path / "y.h5"
    _run(x, "first")
    os.link(x, y)
    return x, y, read_run(x, "first")


@pytest.mark.parametrize("first_name", ["x", "y"])
def test_a_second_writer_through_a_hard_link_is_refused(tmp_path, monkeypatch, first_name):
    # the case: both exited 0, then "wrong B-tree signature" and every run lost
    monkeypatch.setenv("HDF5_USE_FILE_LOCKING", "FALSE")
    x, y, first = _first_run_and_a_link(tmp_path)
    held, other = (x, y) if first_name == "x" else (y, x)
    w = RunWriter(held, "second", config_text="")
    try:
        w.append_block(np.arange(3.0), {"x": Channel(np.ones(3), "m", "x")})
        w.flush()
        assert filelock.is_locked(other)  # the run is not abandoned, whatever name is read
        s = run_state(other, "second")
        assert s["writing"] and not s["abandoned"] and s["records"] == 3
        code, err = _run_through(other, "third")
    finally:
        w.close(complete=True)
    assert code == 2
    err = _one_line_error(err)
    assert f"{other} is being written by another process (held by process {os.getpid()}" in err
    assert f"through {held}" in err and "hard link" in err
    assert list_runs(x) == ["first", "second"]  # the file is whole, with every run
    again = read_run(y, "first")
    assert again.complete and again.attrs["records"] == len(first.time) == 201
    np.testing.assert_array_equal(again["vehicle/position"], first["vehicle/position"])
    assert read_run(x, "second").complete


_HOLDER = """
import sys, time
from studies.results import RunWriter
w = RunWriter(sys.argv[1], "live", config_text="")
print("open", flush=True)
time.sleep(60)
"""


def _holder(path: Path) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
        env=os.environ | NO_HDF5_LOCKS,
    )
    assert p.stdout.readline().strip() == "open"
    return p


def test_a_new_file_is_locked_by_identity_once_created(tmp_path, monkeypatch):
    # a file that did not exist has no inode to lock before its writer creates it
    monkeypatch.setenv("HDF5_USE_FILE_LOCKING", "FALSE")
    x, y = tmp_path / "x.h5", tmp_path / "y.h5"
    p = _holder(x)  # creates x.h5
    try:
        os.link(x, y)
        with pytest.raises(filelock.FileLockedError, match=f"through {x}.*hard link"):
            RunWriter(y, "second", config_text="")
    finally:
        p.kill()
        p.wait()
    # the killed holder left its sidecars; the kernel dropped its locks: nothing blocks
    sidecar = filelock._identity_path(os.stat(x))
    assert sidecar is not None and sidecar.exists()
    RunWriter(y, "after", config_text="").close(complete=True)
    assert not sidecar.exists() and not filelock.lock_path(y).exists()  # none left behind
    assert run_state(x, "live")["abandoned"]


def test_the_identity_lock_folder_is_private(tmp_path, monkeypatch):
    # a folder others can write could hold a planted name: it is not used, the path's
    # lock still is
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("CABLELOOP_LOCK_DIR", str(shared))
    assert filelock.identity_dir() is None
    own = tmp_path / "own"
    monkeypatch.setenv("CABLELOOP_LOCK_DIR", str(own))
    assert filelock.identity_dir() == own and (own.stat().st_mode & 0o777) == 0o700
