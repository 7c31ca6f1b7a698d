"""Every file the studies write opens in xarray (issue 11): the convergence study, the
envelope, the paper's study and a planar run, each on a tiny case (sweeps, verification
and axial runs are checked beside their own tests: test_sweep, test_verification,
test_results).

What is checked against what: the labelled view xarray gives must be the file's data as
plain h5py (or the project's reader) reads it, with the grid or mesh values as
coordinates; :func:`xarray_check.open_tree` adds that every axis is a named dimension
with ``units`` and ``description``.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
from xarray_check import open_tree

from fem import config
from studies import convergence, envelope, paper
from studies import run as run_mod
from studies.results import read_run

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "data" / "paper.toml")
# a 0.1 s speed profile (ramp 0.03 s, cruise 0.03-0.07 s): every summary key exists
SHORT = ("solver.t_end=0.1", "load.ramp_time=0.03", "load.hold_time=0.04")


def test_convergence_file_opens_along_mesh(tmp_path):
    out = tmp_path / "c.h5"
    cc = convergence.ConvergenceConfig(n_max=8, overrides=SHORT, out=str(out), progress=False)
    res = convergence.run(cc)
    tree = open_tree(out)
    T = tree["convergence"]["max_tension_a"]
    assert T.dims == ("mesh",) and T.attrs["units"] == "N"
    np.testing.assert_array_equal(T["mesh"], [2, 4, 8])
    for N in res.meshes:  # each value is its run group's summary
        summary = read_run(out, f"N{N:04d}").summary
        assert float(T.sel(mesh=N)) == summary["max_tension_a"]
        assert tree[f"N{N:04d}/spans/a"]["tension_max"].dims == ("time",)
    assert tree["paper/vehicle"]["position"].size == read_run(out, "paper").time.size


def test_envelope_file_opens_on_its_config_keys(tmp_path):
    out = tmp_path / "e.h5"
    ec = envelope.EnvelopeConfig(
        speeds=(1.0, 2.0),
        pretensions=(1500.0, 3500.0),
        elements_per_span=4,
        overrides=SHORT,
        workers=1,
        out=str(out),
        progress=False,
    )
    grid = envelope.run(ec)
    g = open_tree(out)["envelope"]
    m = g["min_tension"]
    # the axes are named as the config keys that a sweep over the same grid names its own
    assert m.dims == ("load.speed", "cable.pretension")
    assert g["load.speed"].attrs["units"] == "m/s" and g["cable.pretension"].attrs["units"] == "N"
    np.testing.assert_array_equal(m.sel({"load.speed": 2.0}).values, grid["min_tension"][1])
    assert g["failed"].dtype == bool and not g["failed"].any()
    assert (g["status"] == "complete").all()


def test_paper_study_file_opens_with_a_group_per_case(tmp_path):
    base = tmp_path / "short.toml"
    text = Path(PAPER).read_text()
    for line in ("t_end = 6.0", "ramp_time = 2.0", "hold_time = 2.0"):
        assert line in text
    base.write_text(
        text.replace("t_end = 6.0", "t_end = 0.1")
        .replace("ramp_time = 2.0", "ramp_time = 0.03")
        .replace("hold_time = 2.0", "hold_time = 0.04")
    )
    out = tmp_path / "p.h5"
    results = paper.run(paper.PaperStudy(base=str(base), out=str(out), progress=False))
    tree = open_tree(out)
    assert sorted(tree.children) == sorted(results)
    for name, r in results.items():
        np.testing.assert_array_equal(
            tree[f"{name}/vehicle"]["position"], r["data"]["vehicle/position"]
        )
    with h5py.File(out, "r") as f:
        assert f["V2_T3500/spans/a/tension_max"].attrs["units"] == "N"


def test_planar_run_file_opens_with_node_axes(tmp_path):
    out = tmp_path / "planar.h5"
    cfg = config.load(
        PAPER,
        [
            "cable.kinematics=planar",
            "mesh.elements_per_span=4",
            "solver.t_end=0.05",
            'output.fields="full"',
            "output.every=5",
        ],
    )
    run_mod.run(cfg, out)
    tree = open_tree(out)
    a = tree["run/spans/a"]
    assert a["y"].dims == ("time", "node") and a["y"].attrs["units"] == "m"
    np.testing.assert_array_equal(a["y"].values, read_run(out)["spans/a/y"])
