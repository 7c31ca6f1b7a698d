"""The progress bar of ``python -m studies.run`` (issue 11): simulated time and steps per
second on a terminal, nothing when its output is piped or with ``--quiet``.

The bar goes to stderr and is drawn only when stderr is a terminal (tqdm's
``disable=None``).  The terminal case runs the command on a pseudo-terminal.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# a short continuum run: under a second of solve, a few chunks of the loop
RUN = ["-m", "studies.run", "--set", "solver.t_end=0.5", "--set", "mesh.elements_per_span=16"]


def test_no_progress_bar_when_piped(tmp_path):
    r = subprocess.run(
        [sys.executable, *RUN, "--out", str(tmp_path / "r.h5")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert "wrote " in r.stdout
    assert "step/s" not in r.stderr and "\r" not in r.stderr and "t = " not in r.stderr


def _on_a_terminal(args: list[str]) -> tuple[int, str]:
    """Run ``python args`` with stderr on a pseudo-terminal of 120 columns (a new pty has
    none, and tqdm would draw a bar of zero width); return the exit code and what the
    terminal received."""
    if sys.platform == "win32":
        pytest.skip("no pseudo-terminals on Windows")
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    p = subprocess.Popen([sys.executable, *args], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    seen = b""
    while True:
        try:
            b = os.read(master, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not b:
            break
        seen += b
    os.close(master)
    return p.wait(timeout=120), seen.decode(errors="replace")


def test_progress_bar_on_a_terminal_shows_simulated_time_and_rate(tmp_path):
    code, screen = _on_a_terminal([*RUN, "--out", str(tmp_path / "r.h5")])
    assert code == 0
    assert "step/s" in screen  # tqdm's rate, in steps per second
    assert "t = 0.5 of 0.5 s" in screen  # the last refresh, at the end time
    assert "500/500" in screen


def test_quiet_draws_nothing_even_on_a_terminal(tmp_path):
    code, screen = _on_a_terminal([*RUN, "--out", str(tmp_path / "r.h5"), "--quiet"])
    assert code == 0
    assert "step/s" not in screen and "t = " not in screen
