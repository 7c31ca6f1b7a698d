"""Parameter sweeps (studies.sweep): grid, parallel runs, reruns, failures, Dask.

Every sweep here is a 2 x 2 grid of the 8-DOF paper model over 0.2 s with a short speed
profile (ramp 0.05 s, cruise 0.05-0.15 s), so a case takes well under a second and the
cruise summaries exist.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from xarray_check import open_tree

from fem import config as config_mod
from studies import sweep
from studies.results import read_run
from studies.sweep import SweepConfig

ROOT = Path(__file__).resolve().parents[1]
BASE = str(ROOT / "data" / "paper.toml")
FAST = (
    "system.model=paper",
    "solver.t_end=0.2",
    "load.ramp_time=0.05",
    "load.hold_time=0.1",
    "output.every=10",
)
SPEEDS = (1.0, 2.0)  # m/s
PRETENSIONS = (1500.0, 3500.0)  # N
GRID = (("load.speed", ("1", "2")), ("cable.pretension", ("1500", "3500")))

# The same case run twice on one machine (pool worker vs Dask worker, or a rerun) executes
# the same code on the same inputs; only a different summation order in a threaded BLAS
# could separate the results, by round-off of the sums involved.
SAME_RUN_RTOL = 1e-12

# The 8-DOF model is linear and, with slack off, the pretension enters only as a static
# offset of every span tension: raising T0 by dT0 raises max_tension_a by dT0, up to the
# Newton tolerance (1e-8 relative residual of forces ~3e4 N, i.e. ~3e-4 N).
PRETENSION_OFFSET_ATOL = 1e-2  # N


def _cfg(out: Path, **kw) -> SweepConfig:
    base = dict(base=BASE, grid=GRID, overrides=FAST, out=str(out), workers=2, progress=False)
    return SweepConfig(**(base | kw))


def _stamps(folder: Path) -> dict[str, tuple[int, str]]:
    """mtime (ns) and the run's 'created' attribute of every case file."""
    out = {}
    for p in sorted(folder.glob("*=*.h5")):
        with h5py.File(p, "r") as f:
            out[p.name] = (p.stat().st_mtime_ns, str(f["run"].attrs["created"]))
    return out


def _no_wall(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "wall_time"}


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory):
    """The 2 x 2 grid through two local processes (run once for the module)."""
    out = tmp_path_factory.mktemp("pool")
    return sweep.run(_cfg(out))


# --------------------------------------------------------------------------- the grid


def test_parse_grid_keeps_arrays_and_quoted_commas():
    assert sweep.parse_grid("load.speed=1, 2,3") == ("load.speed", ("1", "2", "3"))
    assert sweep.parse_grid("mesh.remesh_band=[0.4,1.6],[0.5, 1.5]") == (
        "mesh.remesh_band",
        ("[0.4,1.6]", "[0.5, 1.5]"),
    )
    assert sweep.parse_grid('a.b="x,y",z') == ("a.b", ('"x,y"', "z"))
    for bad in ("load.speed", "load.speed=1,,2", "=1,2"):
        with pytest.raises(ValueError, match="KEY=V1,V2"):
            sweep.parse_grid(bad)


def test_cases_are_the_product_in_row_major_order(tmp_path):
    cs = sweep.cases(_cfg(tmp_path))
    assert [c.index for c in cs] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert cs[3].label == "load.speed=2__cable.pretension=3500"
    assert cs[3].path == tmp_path.resolve() / "load.speed=2__cable.pretension=3500.h5"
    assert cs[2].config.load.speed == 2.0 and cs[2].config.cable.pretension == 1500.0
    # --set overrides reach every case
    assert all(c.config.system.model == "paper" and c.config.solver.t_end == 0.2 for c in cs)
    # Python values give the same cases as command-line text
    cfg2 = _cfg(tmp_path, grid={"load.speed": (1, 2.0), "cable.pretension": (1500, 3500)})
    assert [c.config for c in sweep.cases(cfg2)] == [c.config for c in cs]
    assert not tmp_path.joinpath("sweep.h5").exists()  # cases() runs nothing


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(grid=()), "at least one axis"),
        (dict(grid=(("load.speed", ("1", "2")), ("load.speed", ("3",)))), "more than one axis"),
        (dict(grid=(("load.speed", ("2", "2.0")),)), "same value"),
        (dict(overrides=("load.speed=3",)), "also a grid axis"),
        (dict(workers=0), "workers = 0"),
        (dict(scheduler="tcp://localhost:8786"), "only for local processes"),
    ],
)
def test_sweep_config_is_validated(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        _cfg(tmp_path, **kw)


def test_a_bad_value_is_an_error_naming_the_key_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "bad"
    grid = (("load.speed", ("1", "2")), ("cable.pretension", ("1500", "-1")))
    with pytest.raises(ValueError, match=r"cable\.pretension = -1.0: must be >= 0"):
        sweep.run(_cfg(out, grid=grid))
    with pytest.raises(ValueError, match=r"cable\.pretensio = 1: unknown key"):
        sweep.run(_cfg(out, grid=(("cable.pretensio", ("1",)),)))
    argv = [
        "--config",
        BASE,
        "--grid",
        "load.speed=1,2",
        "--grid",
        "cable.pretension=1500,-1",
        "--out",
        str(out),
        "--quiet",
        *(a for s in FAST for a in ("--set", s)),
    ]
    assert sweep.main(argv) == 2
    assert "cable.pretension" in capsys.readouterr().err
    assert not out.exists()  # nothing ran, nothing was written


# --------------------------------------------------------------------------- local pool


def test_pool_sweep_completes_every_case_in_its_own_file(pool_sweep):
    res = pool_sweep
    assert [o.state for o in res.outcomes] == ["ran"] * 4
    for c, o in zip(res.cases, res.outcomes, strict=True):
        with h5py.File(c.path, "r") as f:
            g = f["run"]
            assert g.attrs["complete"] and g.attrs["status"] == "complete"
            stored = config_mod.from_dict(tomllib.loads(g.attrs["config"]))
            assert stored == c.config  # the file holds its own case, not a neighbour's
            assert g["summary"].attrs["final_displacement"] == o.summary["final_displacement"]
    with h5py.File(res.index, "r") as f:
        assert bool(f.attrs["complete"]) and f.attrs["failed"] == 0
        np.testing.assert_array_equal(f["load.speed"][()], SPEEDS)
        np.testing.assert_array_equal(f["cable.pretension"][()], PRETENSIONS)
        assert f["cases/complete"][()].all()
        assert f["summary/final_displacement"].shape == (2, 2)
        assert f["summary/final_displacement"].attrs["units"] == "m"
        assert f["cases/file"][1, 0].decode() == "load.speed=2__cable.pretension=1500.h5"


def test_summaries_follow_the_physics_along_both_axes(pool_sweep):
    with h5py.File(pool_sweep.index, "r") as f:
        x = f["summary/final_displacement"][()]  # (speed, pretension)
        v_mean = f["summary/cruise_speed_mean"][()]
        t_max = f["summary/max_tension_a"][()]
    # a faster profile carries the vehicle further and faster, at every pretension
    assert (x[1] > x[0]).all() and (x > 0).all()
    assert (v_mean[1] > v_mean[0]).all()
    # the towing-side span carries pretension plus the dynamic load (linear model)
    dT0 = PRETENSIONS[1] - PRETENSIONS[0]
    np.testing.assert_allclose(t_max[:, 1] - t_max[:, 0], dT0, atol=PRETENSION_OFFSET_ATOL)
    assert (t_max[:, 0] > PRETENSIONS[0]).all()


def test_index_and_case_files_open_in_xarray_on_the_grid(pool_sweep):
    tree = open_tree(pool_sweep.index)
    T = tree["summary"]["max_tension_a"]  # the grid axes are its coordinates, by config key
    assert T.dims == ("load.speed", "cable.pretension") and T.attrs["units"] == "N"
    assert tree["load.speed"].attrs["units"] == "m/s"
    assert tree["cable.pretension"].attrs["units"] == "N"
    np.testing.assert_array_equal(T["load.speed"], SPEEDS)
    np.testing.assert_array_equal(T["cable.pretension"], PRETENSIONS)
    for c in pool_sweep.cases:  # each cell is its case file's summary, read with h5py
        v = dict(c.values)
        with h5py.File(c.path, "r") as f:
            stored = f["run/summary"].attrs["max_tension_a"]
        cell = T.sel({"load.speed": v["load.speed"], "cable.pretension": v["cable.pretension"]})
        assert float(cell) == stored
        assert str(tree["cases"]["file"].sel(v).item()) == c.path.name
    run = open_tree(pool_sweep.cases[0].path)["run"]
    assert run["vehicle"]["position"].dims == ("time",)


def _sweeps_md_block() -> str:
    """The ``open_mfdataset`` example of docs/sweeps.md, as it is printed there."""
    text = (ROOT / "docs" / "sweeps.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "mfdataset" in b]
    return block


def test_case_files_stack_along_the_grid_as_sweeps_md_shows(pool_sweep):
    """Issue 23: the case files' runs carry their grid values as scalar coordinates, and
    docs/sweeps.md's ``xr.open_mfdataset`` call (run here as printed, every warning an
    error) stacks them into arrays over the grid whose cells are the files' records."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("dask")
    block = _sweeps_md_block()
    line = 'folder = Path("data/results/sweep")  # the sweep\'s --out\n'
    assert line in block
    env: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        folder = pool_sweep.index.parent
        exec(block.replace(line, f"folder = Path({str(folder)!r})\n"), env)
        a = env["a"].load()
        env["a"].close()
    assert a["tension_max"].dims == ("load.speed", "cable.pretension", "time")
    np.testing.assert_array_equal(a["load.speed"], SPEEDS)
    np.testing.assert_array_equal(a["cable.pretension"], PRETENSIONS)
    assert env["peak"].dims == ("load.speed", "cable.pretension")
    for c in pool_sweep.cases:  # each cell is its case file's record, read with h5py
        v = dict(c.values)
        with h5py.File(c.path, "r") as f:
            stored = f["run/spans/a/tension_max"][()]
            assert f["run/load.speed"][()] == v["load.speed"]
            coords = f["run/spans/a/tension_max"].attrs["coordinates"]
            assert coords == "load.speed cable.pretension"
        np.testing.assert_array_equal(a["tension_max"].sel(v).values, stored)
        # the project's reader takes the scalar coordinates for what they are, not records
        r = read_run(c.path, sweep.GROUP)
        np.testing.assert_array_equal(r["spans/a/tension_max"], stored)
        assert not any(k.endswith("load.speed") for k in r.data)
        with xr.open_dataset(c.path, group="run/vehicle", engine="h5netcdf") as ds:
            assert float(ds["load.speed"]) == v["load.speed"]
            assert float(ds["cable.pretension"]) == v["cable.pretension"]
            assert {"load.speed", "cable.pretension", "time"} <= set(ds.coords)


def test_table_lists_every_case_with_its_status_and_results(pool_sweep):
    text = sweep.table(pool_sweep)
    lines = text.splitlines()
    assert lines[0].split() == ["load.speed", "cable.pretension", "status", *sweep.TABLE_KEYS]
    assert len(lines) == 2 + 4 and all(" complete " in ln for ln in lines[2:])


def test_rerun_skips_complete_cases_without_touching_their_files(pool_sweep):
    folder = pool_sweep.index.parent
    before = _stamps(folder)
    assert len(before) == 4
    res = sweep.run(pool_sweep.cfg)
    assert [o.state for o in res.outcomes] == ["skipped"] * 4
    assert _stamps(folder) == before
    for o1, o2 in zip(pool_sweep.outcomes, res.outcomes, strict=True):
        assert o2.summary == pytest.approx(o1.summary, rel=SAME_RUN_RTOL)


def test_rerun_replaces_incomplete_and_unreadable_files(pool_sweep, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(pool_sweep.index.parent, folder)
    cs = sweep.cases(_cfg(folder))
    interrupted, broken = cs[0].path, cs[3].path
    with h5py.File(interrupted, "a") as f:  # as a run killed part-way leaves it
        f["run"].attrs["complete"] = False
        f["run"].attrs["status"] = "running"
    broken.write_bytes(b"not HDF5: a worker died while creating the file")
    kept = {p: p.stat().st_mtime_ns for p in (cs[1].path, cs[2].path)}
    res = sweep.run(_cfg(folder))
    assert [o.state for o in res.outcomes] == ["ran", "skipped", "skipped", "ran"]
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    for c, o, o0 in zip(cs, res.outcomes, pool_sweep.outcomes, strict=True):
        with h5py.File(c.path, "r") as f:
            assert f["run"].attrs["complete"]
        assert _no_wall(o.summary) == pytest.approx(_no_wall(o0.summary), rel=SAME_RUN_RTOL)


def test_a_folder_holding_another_config_is_refused(pool_sweep):
    folder = pool_sweep.index.parent
    before = _stamps(folder)
    with pytest.raises(ValueError, match="different config"):
        sweep.run(_cfg(folder, overrides=(*FAST, "solver.dt=5e-4")))
    assert _stamps(folder) == before


def test_overwrite_runs_every_case_again_even_of_another_config(pool_sweep, tmp_path):
    """issue 23: the sweep had no --overwrite; with it every case runs again and replaces
    its file, a complete one and another config's alike (the config each file holds is
    the new one)."""
    folder = tmp_path / "copy"
    shutil.copytree(pool_sweep.index.parent, folder)
    other = (*FAST, "solver.dt=5e-4")
    res = sweep.run(_cfg(folder, overrides=other, overwrite=True))
    assert [o.state for o in res.outcomes] == ["ran"] * len(res.outcomes)
    for c in sweep.cases(_cfg(folder, overrides=other)):
        with h5py.File(c.path, "r") as f:
            assert f["run"].attrs["complete"] and "dt = 0.0005" in f["run"].attrs["config"]
    again = sweep.run(_cfg(folder, overrides=other))  # and a plain rerun then skips them
    assert [o.state for o in again.outcomes] == ["skipped"] * len(res.outcomes)


def test_a_failing_case_is_reported_and_the_others_complete(tmp_path, capsys):
    out = tmp_path / "fail"
    # max_iterations = 1 cannot converge (a Newton step needs a correction and a check)
    argv = [
        "--config",
        BASE,
        "--grid",
        "load.speed=1,2",
        "--grid",
        "solver.max_iterations=1,20",
        "--workers",
        "2",
        "--out",
        str(out),
        "--quiet",
        *(a for s in FAST for a in ("--set", s)),
    ]
    assert sweep.main(argv) == 1
    printed = capsys.readouterr().out
    assert printed.count("FAILED") == 2 and printed.count(" complete ") == 2
    assert "load.speed=1__solver.max_iterations=1.h5" in printed
    for v in ("1", "2"):
        with h5py.File(out / f"load.speed={v}__solver.max_iterations=1.h5", "r") as f:
            assert not f["run"].attrs["complete"]  # kept, marked incomplete
            assert "ConvergenceError" in f["run"].attrs["status"]
        with h5py.File(out / f"load.speed={v}__solver.max_iterations=20.h5", "r") as f:
            assert f["run"].attrs["complete"]
    with h5py.File(out / "sweep.h5", "r") as f:
        np.testing.assert_array_equal(f["cases/complete"][()], [[False, True], [False, True]])
        x = f["summary/final_displacement"][()]
        assert np.isnan(x[:, 0]).all() and (x[:, 1] > 0).all()
        assert f.attrs["failed"] == 2
    # a rerun retries the failed cases and leaves the complete ones alone
    grid = (("load.speed", ("1", "2")), ("solver.max_iterations", ("1", "20")))
    res = sweep.run(_cfg(out, grid=grid))
    assert [o.state for o in res.outcomes] == ["failed", "skipped", "failed", "skipped"]


# --------------------------------------------------------------------------- Dask


def test_studies_sweep_does_not_import_dask():
    code = (
        "import sys, studies.sweep; print(any(m in sys.modules for m in ('dask', 'distributed')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        env=os.environ | {"PYTHONPATH": str(ROOT)},
    )
    assert out.stdout.strip() == "False"


def test_scheduler_without_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ImportError, match=r"pip install"):
        sweep.make_executor(scheduler="tcp://127.0.0.1:8786")


def test_dask_cluster_gives_the_same_summaries_as_the_pool(pool_sweep, tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed not installed (pip install -e '.[dask]')"
    )
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        res = sweep.run(_cfg(tmp_path / "dask", workers=None, scheduler=cluster.scheduler_address))
    assert [o.state for o in res.outcomes] == ["ran"] * 4
    for c, o, o0 in zip(res.cases, res.outcomes, pool_sweep.outcomes, strict=True):
        assert c.label == o.label == o0.label
        assert _no_wall(o.summary) == pytest.approx(_no_wall(o0.summary), rel=SAME_RUN_RTOL)
        with h5py.File(c.path, "r") as f:
            assert f["run"].attrs["complete"]


def test_the_python_snippet_of_sweeps_md_runs_as_a_script(tmp_path):
    """docs/sweeps.md's "From Python" block, saved as a file and run with python (its
    folder and workers made small): without its __main__ guard every spawned worker ran
    the sweep again and all cases came back 'worker lost'."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "sweeps.md").read_text()
    block = text.split("From Python the same thing is", 1)[1].split("```python\n", 1)[1]
    code = block.split("```", 1)[0]
    assert 'if __name__ == "__main__":' in code
    out = tmp_path / "sweep"
    code = code.replace('out="data/results/sweep_python"', f"out={str(out)!r}")
    code = code.replace("workers=4", "workers=2")
    script = tmp_path / "my_sweep.py"
    script.write_text(code)
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    r = subprocess.run(
        [sys.executable, str(script)], cwd=root, env=env, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "FAILED" not in r.stdout and "failed" not in r.stdout.lower(), r.stdout
    assert len([p for p in out.glob("*.h5") if p.name != sweep.INDEX_NAME]) == 8


def test_the_index_units_of_summary_figures():
    """The sweep index's summary/ datasets carry units: the audit's flag and ratio are
    dimensionless (they were J), times in s, the planar sag and transverse figures in m
    and their angles in rad (they were 1)."""
    expect = {
        "audit_passed": "1", "audit_relative": "1", "audit_residual": "J",
        "first_slack_time_a": "s", "final_time": "s", "slack_steps_a": "1",
        "sag_max_upper": "m", "transverse_amplitude_a": "m", "vehicle_transverse_at_rest": "m",
        "angle_start_max_upper": "rad", "max_tension_a": "N", "cruise_speed_min": "m/s",
    }  # fmt: skip
    assert {k: sweep._summary_unit(k) for k in expect} == expect
