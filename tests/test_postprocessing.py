"""docs/postprocessing.md runs as written (issue 11): its shell commands, then every Python
snippet in order, in a temporary folder laid out like the repository root (data/paper.toml).

The snippets carry their own checks (the sweep index's envelope equals the maximum of the
case files' histories); this test adds what the page's prose says about the results.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "postprocessing.md"


def _blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", DOC.read_text(), re.MULTILINE | re.DOTALL)


def test_every_snippet_of_the_postprocessing_guide_runs(tmp_path, monkeypatch, capsys):
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (tmp_path / "data").mkdir()
    shutil.copy(ROOT / "data" / "paper.toml", tmp_path / "data" / "paper.toml")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's packages, from anywhere
    commands = _blocks("sh")
    assert commands, "no shell block in the guide"
    for block in commands:
        r = subprocess.run(
            ["bash", "-e", "-c", block.replace("python ", f"{sys.executable} ")],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert r.returncode == 0, r.stderr[-2000:]
    monkeypatch.chdir(tmp_path)
    snippets = _blocks("python")
    assert len(snippets) >= 5
    for i, code in enumerate(snippets):
        exec(compile(code, f"{DOC.name}, python block {i + 1}", "exec"), {"__name__": "__doc__"})
        plt.close("all")
    printed = capsys.readouterr().out
    for png in ("tension_envelope.png", "tension_histories.png", "tension_field.png"):
        assert (tmp_path / png).stat().st_size > 0, png
    assert (tmp_path / "compare_runs.png").stat().st_size > 0

    # what the prose says: the two models' cruise speeds agree to about 1e-4 m/s ...
    dv = float(re.search(r"largest speed difference in cruise: (\S+) m/s", printed).group(1))
    assert 1e-5 < dv < 1e-3
    # ... and span a would have to push (min tension < 0) at 1500 N from 2 m/s and at
    # 2500 N at 4 m/s, nowhere else in the grid
    with h5py.File(tmp_path / "data/results/speed_pretension/sweep.h5", "r") as f:
        V, T0 = f["load.speed"][()], f["cable.pretension"][()]
        negative = f["summary/min_tension_a"][()] < 0.0
    expected = {(2.0, 1500.0), (3.0, 1500.0), (4.0, 1500.0), (4.0, 2500.0)}
    got = {(V[i], T0[j]) for i, j in zip(*np.nonzero(negative), strict=True)}
    assert got == expected
