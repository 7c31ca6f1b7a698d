"""The first run's compile is announced (issue 23, item 1): one line on stderr before a model
is compiled, naming the model, the expected time and the cache, once per process and model,
never when the model's loop is already in Numba's cache; progress bars start after it.

The cache check reads Numba's index file of the model's run loop.  The fast tests write such
a file by hand, in the format Numba documents in ``numba.core.caching`` (a pickled Numba
version, then the pickled pair (source stamp, overloads), the stamp being the SHA-256 of the
source file's bytes), into a private cache folder; the slow test compiles the paper model
(the cheapest, 20-110 s) into an empty private cache and runs it again from that cache.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

import numba
import pytest

import jitcache
from fem import config as config_mod
from solvers import loop

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    """Numba's cache folder for this code moved to an empty ``tmp_path / "numba"``."""
    folder = tmp_path / "numba"
    folder.mkdir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(folder))
    monkeypatch.setenv("CABLELOOP_NUMBA_CACHE", str(folder))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(folder))
    monkeypatch.setattr(jitcache, "_announced", {})
    monkeypatch.setattr(jitcache, "_timed", set())
    monkeypatch.setattr(jitcache, "_found", set())
    return folder


def _write_index(folder: Path, module: str, overloads: dict, *, source: bytes | None = None,
                 version: str | None = None) -> Path:  # fmt: skip
    """A Numba index file for the run loop of ``module``, where Numba files it: the source's
    folder, then ``<file>.<qualname>-<first line>.py<major><minor>.nbi``."""
    py = Path(loop.__file__)
    name = (
        f"{py.stem}.run_chunk__{module}_{jitcache.code_digest()}"
        f"-{loop.run_chunk.__code__.co_firstlineno}.py{sys.version_info[0]}{sys.version_info[1]}"
    )
    path = folder / "solvers" / f"{name}.nbi"
    path.parent.mkdir(parents=True, exist_ok=True)
    stamp = hashlib.sha256(py.read_bytes() if source is None else source).digest()
    with open(path, "wb") as f:
        pickle.dump(numba.__version__ if version is None else version, f)
        f.write(pickle.dumps((stamp, overloads)))
    return path


ONE = {("a signature",): "loop.run_chunk.1.nbc"}  # what the index lists: one compiled version


def test_an_empty_cache_holds_no_loop(private_cache):
    assert not jitcache.loop_in_cache("paper_kernels")
    assert not jitcache.loop_in_cache("cable_kernels")


def test_the_loop_is_found_by_its_model_in_numbas_index(private_cache):
    _write_index(private_cache, "paper_kernels", ONE)
    assert jitcache.loop_in_cache("paper_kernels")
    assert not jitcache.loop_in_cache("planar_kernels")  # another model's loop is not there


@pytest.mark.parametrize(
    "why",
    ["no compiled version", "the loop's source changed", "another Numba wrote it"],
)
def test_an_index_that_numba_would_not_use_is_no_cache(private_cache, why):
    if why == "no compiled version":
        _write_index(private_cache, "paper_kernels", {})
    elif why == "the loop's source changed":
        _write_index(private_cache, "paper_kernels", ONE, source=b"def run_chunk(): pass\n")
    else:
        _write_index(private_cache, "paper_kernels", ONE, version="0.1.0")
    assert not jitcache.loop_in_cache("paper_kernels")


def test_the_notice_names_the_model_its_time_and_the_cache_once_per_process(private_cache):
    err = io.StringIO()
    assert jitcache.announce("planar_kernels", err)
    assert not jitcache.announce("planar_kernels", err)  # once per process and model
    assert jitcache.announce("paper_kernels", err)
    lines = err.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("compiling the planar cable model once")
    # the quiet machine's cold compile (jitcache.MODELS), with nothing measured here
    assert f"about {jitcache.MODELS['planar_kernels'][1]:.0f} s" in lines[0]
    assert str(private_cache) in lines[0]
    assert lines[1].startswith("compiling the 8-DOF paper model once")


def test_no_notice_when_the_loop_is_cached(private_cache):
    _write_index(private_cache, "cable_kernels", ONE)
    err = io.StringIO()
    assert not jitcache.announce("cable_kernels", err)
    assert err.getvalue() == ""


def test_the_next_notice_gives_the_time_measured_on_this_machine(private_cache):
    jitcache.announce("paper_kernels", io.StringIO())
    seconds = jitcache.compiled("paper_kernels")
    assert seconds is not None and seconds >= 0.0
    assert jitcache.compiled("paper_kernels") is None  # kept once
    jitcache._times_file().write_text('{"paper_kernels": 47.3}')
    assert "about 47 s as measured on this machine" in jitcache.compile_notice("paper_kernels")


def test_models_are_announced_before_they_compile_but_not_on_the_python_backend(
    private_cache, capsys
):
    from fem.paper_model import PaperModel

    cfg = config_mod.load(ROOT / "data/paper.toml", ["system.model=paper", "solver.backend=python"])
    PaperModel(cfg)
    assert "compiling" not in capsys.readouterr().err
    PaperModel(config_mod.load(ROOT / "data/paper.toml", ["system.model=paper"]))
    assert "compiling the 8-DOF paper model once" in capsys.readouterr().err


def test_a_study_bar_restarts_its_clock_after_a_run_that_compiled(private_cache):
    from studies.cli import progress_bar

    bar = progress_bar(total=10, file=io.StringIO(), disable=False, mininterval=0)
    bar.start_t -= 60.0  # the first run took a minute: its compile
    jitcache.announce("paper_kernels", io.StringIO())
    bar.update(1)
    d = bar.format_dict
    assert d["n"] == 1 and d["elapsed"] < 5.0  # 5 s: far below the minute, for a slow machine
    bar.start_t -= 2.0  # the next run: 2 s
    bar.update(1)
    d = bar.format_dict
    rate = (d["n"] - d["initial"]) / d["elapsed"]
    assert rate == pytest.approx(0.5, rel=0.2)  # one run in 2 s, not 2 in 62 s
    bar.close()


def _env(cache: Path) -> dict:
    """This process's environment with Numba's cache for this code under ``cache``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "CABLELOOP_"))}
    return env | {"XDG_CACHE_HOME": str(cache)}


@pytest.mark.slow  # compiles the 8-DOF model into an empty cache: 20 s quiet, 110 s shared
def test_a_first_run_says_at_once_that_it_compiles_and_a_second_one_does_not(tmp_path):
    cache = tmp_path / "cache"
    out = str(tmp_path / "r.h5")
    args = [sys.executable, "-m", "studies.run", "--set", "system.model=paper", "--quiet",
            "--set", "solver.t_end=0.01", "--out", out, "--overwrite"]  # fmt: skip
    t0 = time.perf_counter()
    p = subprocess.Popen(args, cwd=ROOT, env=_env(cache), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    first = p.stderr.readline()
    said = time.perf_counter() - t0
    still_compiling = p.poll() is None
    rest = p.stderr.read()
    assert p.wait(timeout=900) == 0, rest
    wall = time.perf_counter() - t0
    assert first.startswith("compiling the 8-DOF paper model once"), first
    assert str(cache) in first
    assert "compiling" not in rest
    # said before the compile, not after it: the process was still at work, and had spent
    # under a third of its time (the imports and the config; the compile is the rest)
    assert still_compiling and said < wall / 3, (said, wall)
    # the time is kept for the next version of the code on this machine
    assert jitcache.MODELS["paper_kernels"][0] in first
    times = (cache / "cableloop" / "compile_times.json").read_text()
    assert "paper_kernels" in times
    again = subprocess.run(args, cwd=ROOT, env=_env(cache), capture_output=True, text=True,
                           timeout=300, check=False)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "compiling" not in again.stderr


def test_a_runs_bar_starts_after_the_loop_is_compiled_or_loaded(tmp_path):
    from test_progress import RUN, _on_a_terminal

    code, screen = _on_a_terminal([*RUN, "--out", str(tmp_path / "r.h5")])
    assert code == 0
    # the first chunk (16 steps) holds the compile or the load: the bar is first drawn after
    # it, never at 0 steps with the compile's time on its clock
    assert "/500" in screen and " 0/500" not in screen
    assert "16/500" in screen
