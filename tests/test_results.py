"""HDF5 results: layout, units, provenance, refusal to overwrite, failed runs kept."""

import dataclasses

import h5py
import numpy as np
import pytest

from fem import config
from studies import run as run_mod
from studies.results import list_runs, read_run

SHORT = ["solver.t_end=0.3", "mesh.elements_per_span=8", "output.every=5"]


def test_run_written_with_units_config_and_provenance(tmp_path):
    out = tmp_path / "r.h5"
    cfg = config.load("data/paper.toml", SHORT)
    res = run_mod.run(cfg, out)
    with h5py.File(out, "r") as f:
        g = f["run"]
        assert g.attrs["complete"] and g.attrs["status"] == "complete"
        for key in ("code_version", "package_versions", "created", "config"):
            assert g.attrs[key]
        # the stored config is the resolved one: it rebuilds the same Config
        assert config.from_dict(__import__("tomllib").loads(g.attrs["config"])) == cfg
        missing = []
        g.visititems(
            lambda k, o: (
                missing.append(k)
                if isinstance(o, h5py.Dataset) and "units" not in o.attrs
                else None
            )
        )
        assert not missing, f"datasets without units: {missing}"
        # 0.3 s at dt = 1e-3, every 5th step, plus t = 0
        assert g["time"].shape == (61,)
        np.testing.assert_allclose(g["time"][-1], 0.3)
    r = read_run(out)
    assert r.complete and list_runs(out) == ["run"]
    np.testing.assert_array_equal(r["vehicle/velocity"], res.data["vehicle/velocity"])
    assert r.summary["final_displacement"] == pytest.approx(res.summary["final_displacement"])


def test_refuses_to_overwrite(tmp_path):
    out = tmp_path / "r.h5"
    cfg = config.load("data/paper.toml", SHORT)
    run_mod.run(cfg, out)
    with pytest.raises(FileExistsError, match="overwrite"):
        run_mod.run(cfg, out)
    assert run_mod.main(["--set", "solver.t_end=0.01", "--out", str(out), "--quiet"]) == 2
    run_mod.run(cfg, out, overwrite=True)  # allowed when asked


def test_failed_run_keeps_its_records_marked_incomplete(tmp_path):
    # the vehicle starts 0.5 m from W1 at 2 m/s: it reaches the wheel after about 1.4 s
    # and no time step can continue that run.  The config refuses such a run up front
    # (issue 22, item 7): it is put together past that check here, as a run whose failure
    # no check foresaw, to exercise what the loop and the writer do then
    out = tmp_path / "fail.h5"
    cfg = config.load("data/paper.toml", ["output.every=10", 'system.model="paper"'])
    object.__setattr__(cfg, "tank", dataclasses.replace(cfg.tank, vehicle_start=39.5))
    with pytest.raises(Exception, match="did not converge|left the tank"):
        run_mod.run(cfg, out)
    r = read_run(out)
    assert not r.complete
    assert r.attrs["status"].startswith("failed at t = ")
    assert 0.5 < r.time[-1] < 6.0  # what was computed before the failure is there
    x = r["vehicle/position"]
    assert x[-1] > 0.3 and np.all(np.isfinite(x))


def test_cli_help_documents_every_option(capsys):
    with pytest.raises(SystemExit):
        run_mod.main(["--help"])
    text = capsys.readouterr().out
    for opt in ("--config", "--set", "--out", "--name", "--overwrite", "--quiet"):
        assert opt in text


def test_cli_reports_bad_config_key(capsys, tmp_path):
    code = run_mod.main(["--set", "vehicle.mass=-5", "--out", str(tmp_path / "x.h5")])
    assert code == 2
    assert "vehicle.mass = -5" in capsys.readouterr().err


def test_run_file_opens_in_xarray(tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    out = tmp_path / "r.h5"
    cfg = config.load("data/paper.toml", [*SHORT, "mesh.remesh_band=[0.95,1.05]"])
    res = run_mod.run(cfg, out)
    tree = xr.open_datatree(out, engine="h5netcdf")  # every group aligned with its parents
    a = tree["run/spans/a"].ds
    assert a["tension"].dims == ("time", "element") and a["tension"].attrs["units"] == "N"
    np.testing.assert_array_equal(a["tension_max"].values, res.data["spans/a/tension_max"])
    b = tree["run/remesh/b"].ds
    assert b["lengths_before"].dims == ("event", "element") and b.sizes["event"] > 0
    # read_run(...).to_xarray(): the same, from the records the run counts
    x = read_run(out).to_xarray()
    np.testing.assert_array_equal(x["spans/a"].ds["tension"].values, a["tension"].values)
    assert x["spans/a"].ds["tension"].attrs["description"] == "tension of each element"
    assert x.ds["time"].attrs["units"] == "s"
    assert x["remesh/b"].ds.sizes["event"] == b.sizes["event"]


def test_read_run_of_a_group_that_is_no_run_says_so(tmp_path):
    """A study's table (envelope, convergence, a sweep's cases) is no run: read_run said
    KeyError "object 'time' doesn't exist"; now it names the runs there and the readers."""
    path = tmp_path / "r.h5"
    cfg = config.load("data/paper.toml", ["solver.t_end=0.01", "mesh.elements_per_span=4"])
    run_mod.run(cfg, path)
    with h5py.File(path, "a") as f:
        f.create_group("envelope").create_dataset("min_tension", data=np.zeros(3))
    with pytest.raises(KeyError, match=r"'envelope' is not a run .* runs there: \['run'\]"):
        read_run(path, "envelope")
    with pytest.raises(KeyError, match="holds no run 'nope'"):
        read_run(path, "nope")
    assert read_run(path, "run").complete
