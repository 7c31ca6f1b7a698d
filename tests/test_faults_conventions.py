"""Results conventions (issue 23): CF's ``units``, ``long_name`` and ``Conventions``,
``time`` a coordinate of every group a user opens alone, a sweep's case files stacked
along the grid by ``xr.open_mfdataset``.

What is checked against what: each labelled view xarray gives is compared with the
file's data as plain h5py reads it (the independent reference), and the strict open of
:func:`xarray_check.open_tree` (every warning an error) is applied to each file.  The
other kinds of file are opened under the same check beside their own tests
(test_xarray: convergence, envelope, paper study, planar run; test_control: control.h5
and the verification's control group; test_verification; test_sweep: the index, the
case files and their ``open_mfdataset`` of docs/sweeps.md; test_planar_studies:
campbell.h5).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from xarray_check import open_tree

from fem import config
from studies import run as run_mod
from studies.results import CONVENTIONS, read_run

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "data" / "paper.toml")
FULL = ["mesh.elements_per_span=4", "solver.t_end=0.05", 'output.fields="full"', "output.every=5"]


def _groups_of_records(f: h5py.File, run: str) -> list[str]:
    """Every group of run ``run`` holding a dataset on the run's time axis (h5py)."""
    out = set()

    def visit(key, obj):
        if isinstance(obj, h5py.Dataset) and not key.startswith("remesh/") and obj.ndim >= 1:
            dim = obj.dims[0]
            if len(dim) and dim[0].name.rsplit("/", 1)[-1] == "time":
                out.add(obj.parent.name)

    f[run].visititems(visit)
    return sorted(out)


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("conventions") / "run.h5"
    run_mod.run(config.load(PAPER, FULL), out)
    return out


def test_every_group_of_a_run_opens_alone_with_time_as_its_coordinate(run_file):
    with h5py.File(run_file, "r") as f:
        t = f["run/time"][()]
        groups = _groups_of_records(f, "run")
        assert f.attrs["Conventions"] == CONVENTIONS
        for name in groups:  # a link to the run's scale, not a copy of its values
            assert f[name]["time"].id == f["run/time"].id, name
        T = f["run/spans/a/tension_max"]
        assert T.attrs["long_name"] == T.attrs["description"]
        tension = f["run/spans/a/tension"][()]
    assert len(groups) > 8  # vehicle, W1, W2, spans/a, b, upper, audit/..., solver
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in groups:
            with xr.open_dataset(run_file, group=name, engine="h5netcdf") as ds:
                assert "time" in ds.coords, name
                np.testing.assert_array_equal(ds["time"].values, t)
        with xr.open_dataset(run_file, group="run/spans/a", engine="h5netcdf") as a:
            np.testing.assert_array_equal(a["tension"].values, tension)
            assert a["tension"].dims == ("time", "element")
            assert a["tension_max"].attrs["long_name"] == "largest element tension"
    open_tree(run_file)


def test_the_in_memory_tree_is_rooted_at_the_run_with_the_files_labels(run_file):
    r = read_run(run_file)
    x = r.to_xarray()
    assert x.attrs["Conventions"] == CONVENTIONS
    assert "spans" in x.children and "run" not in x.children  # rooted at the run
    a = x["spans/a"]
    assert isinstance(a, xr.DataTree)  # a node; its Dataset is a.dataset
    own = a.to_dataset()  # time inherited from the root, as a Dataset carries it
    assert "time" in own.coords
    np.testing.assert_array_equal(own["time"].values, r.time)
    with h5py.File(run_file, "r") as f:
        ds = f["run/spans/a/tension_max"]
        assert own["tension_max"].attrs["long_name"] == ds.attrs["long_name"]
        assert own["tension_max"].attrs["units"] == ds.attrs["units"]
    # the file's tree has the same node one level down, a DataTree too
    tree = open_tree(run_file)
    assert isinstance(tree["run/spans/a"], xr.DataTree)
    np.testing.assert_array_equal(
        tree["run/spans/a"]["tension_max"].values, a["tension_max"].values
    )
