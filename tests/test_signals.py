"""Signals during a run, sent to a real ``python -m studies.run`` process.

The loop runs in compiled chunks of about 0.2 s; between chunks the records are written
and flushed, and SIGINT/SIGTERM stop the run there.  After every signal the file must
open with plain h5py, hold every record up to the last chunk with all datasets of one
length, and (for SIGINT and SIGTERM) say that the run was interrupted, with exit code
128 + the signal number and a one-line message.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DT, EVERY = 1e-3, 10
# 2000 s of the 16-per-span validation loop (the drive stops after 6 s): about 45 s of
# wall time, far longer than the moments the signals are sent at
LONG = ["solver.t_end=2000.0", "mesh.elements_per_span=16", f"output.every={EVERY}"]


def _start(out: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "studies.run", "--out", str(out), "--quiet"]
    for s in LONG:
        cmd += ["--set", s]
    return subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


@pytest.fixture(scope="module", autouse=True)
def _compiled_loop(tmp_path_factory):
    """A short run of the same case first, so that the loop is in Numba's cache: on a
    cold cache the long run would spend a minute compiling, and a signal sent then would
    find no records (the tests' subject is a run under way)."""
    out = tmp_path_factory.mktemp("warm") / "short.h5"
    cmd = [sys.executable, "-m", "studies.run", "--out", str(out), "--quiet"]
    for s in [*LONG[1:], "solver.t_end=0.05"]:
        cmd += ["--set", s]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=600)


def _wait_for_records(out: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the run is under way: its file exists (the writer holds HDF5's lock on it, so
    it cannot be read before the run ends) and has grown twice, two chunks flushed (a
    fixed wait found no records on a loaded machine, where a chunk can take seconds)."""
    t0 = time.monotonic()
    while not out.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the run did not start"
        time.sleep(0.05)
    sizes = {out.stat().st_size}
    while len(sizes) < 3:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the run wrote no chunks"
        time.sleep(0.05)
        sizes.add(out.stat().st_size)
    time.sleep(0.3)
    assert proc.poll() is None, proc.communicate()


def _check_file(out: Path) -> h5py.AttributeManager:
    """The file opens with plain h5py; every dataset of the run has as many rows as
    ``time``; the times are the recording grid from t = 0 without gaps."""
    with h5py.File(out, "r") as f:
        g = f["run"]
        n = g["time"].shape[0]
        assert n >= 2
        lengths = {}
        g.visititems(  # every per-record dataset (not the element axes' scales)
            lambda k, o: (
                lengths.__setitem__(k, o.shape[0])
                if isinstance(o, h5py.Dataset)
                and not k.startswith(("remesh/", "summary"))
                and (k == "time" or o.attrs.get("CLASS", b"") != b"DIMENSION_SCALE")
                else None
            )
        )
        assert set(lengths.values()) == {n}, lengths
        t = g["time"][()]
        np.testing.assert_allclose(t, np.arange(n) * EVERY * DT, rtol=0, atol=1e-9)
        assert np.isfinite(g["vehicle/position"][()]).all()
        return dict(g.attrs)


@pytest.mark.parametrize(
    "sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"]
)
def test_interrupt_leaves_a_readable_file_marked_interrupted(tmp_path, sig, code):
    out = tmp_path / "long.h5"
    proc = _start(out)
    _wait_for_records(out, proc)
    time.sleep(random.uniform(0.0, 1.0))  # at a random moment of the run
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert f"interrupted by {signal.Signals(sig).name}" in lines[0]
    attrs = _check_file(out)
    assert attrs["complete"] == False  # noqa: E712 (numpy bool)
    assert attrs["status"].startswith("interrupted at t = "), attrs["status"]
    t_stop = float(attrs["status"].split("=")[1].split()[0])
    with h5py.File(out, "r") as f:  # the records reach the moment it stopped
        assert abs(f["run/time"][-1] - t_stop) <= EVERY * DT


def test_sigkill_leaves_every_flushed_chunk_readable(tmp_path):
    out = tmp_path / "long.h5"
    proc = _start(out)
    _wait_for_records(out, proc)
    time.sleep(random.uniform(0.0, 1.0))
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    attrs = _check_file(out)
    # nothing could write after the kill: the run is not marked complete
    assert attrs["complete"] == False  # noqa: E712


@pytest.mark.slow
@pytest.mark.parametrize("rep", range(5))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_signals_at_random_times_slow(tmp_path, sig, rep):
    out = tmp_path / "long.h5"
    proc = _start(out)
    _wait_for_records(out, proc)
    time.sleep(random.uniform(0.0, 3.0))
    os.kill(proc.pid, sig)
    proc.communicate(timeout=60)
    attrs = _check_file(out)
    if sig != signal.SIGKILL:
        assert proc.returncode == 128 + sig
        assert attrs["status"].startswith("interrupted")
