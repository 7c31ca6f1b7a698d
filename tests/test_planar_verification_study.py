"""The planar part of the verification study: it runs, tabulates, writes its group of the
study file with named dimensions and draws its figures from the file (tiny settings; the
physics is asserted in tests/test_planar_moving.py, test_planar_parametric.py and
test_planar_static.py)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from studies import verification as ver
from studies.verification.planar_study import (
    PlanarVerification,
    planar_rows,
    plot_planar,
    run_planar,
    write_planar,
)

TINY = dict(
    catenary_cases=((3500.0, 0.0),),
    catenary_meshes=(8, 16),
    ernst_tensions=(1500.0, 3500.0),
    ernst_mesh=16,
    taut_meshes=(8, 16),
    irvine_lambda2=(0.5, 100.0),
    irvine_mesh=32,
    moving_speeds=(0.0, 0.3),
    moving_meshes=(8, 16),
    moving_mass_matrices=("lumped",),
    moving_periods=1.0,
    moving_courant=0.2,
    critical_speeds=(0.9,),
    critical_meshes=(8, 16),
    critical_periods=0.5,
    parametric_detunings=(0.0, 0.375),
    parametric_mesh=8,
    parametric_periods=6,
    transport_meshes=(8, 16),
    transport_periods=2.0,
    rig_pretensions=(3500.0,),
    rig_mesh=8,
)


def test_planar_part_writes_a_readable_group_and_figures(tmp_path):
    pv = PlanarVerification(**TINY)
    ticks = []
    res = run_planar(pv, tick=lambda: ticks.append(1))
    assert len(ticks) == pv.n_tasks()
    rows = planar_rows(res)
    problems = {r.problem for r in rows}
    for p in ("P1 catenary", "P2 Ernst", "P3 taut string", "P4 moving string", "P5 Irvine"):
        assert p in problems
    assert {"P4 critical speed", "P6 parametric", "P7 transport", "rig"} <= problems
    assert all(np.isfinite(r.ours) for r in rows)
    path = tmp_path / "v.h5"
    with h5py.File(path, "w") as f:
        write_planar(f, res)
    with h5py.File(path, "r") as f:
        g = f["planar/moving/lumped_v0.3_N0016"]
        assert g["amplitude"].attrs["units"] == "m"
        assert [d[0].name.rsplit("/", 1)[1] for d in g["amplitude"].dims] == ["time", "mode"]
        assert g["time"].attrs["units"] == "s"
        assert f["planar/parametric/detuning+0eps/q1"].dims[0][0].name.endswith("/time")
        assert f["planar/rig/upper_sag"].attrs["units"] == "m"
        figs = plot_planar(f, tmp_path)
    assert len(figs) == 3 and all(p.stat().st_size > 0 for p in figs)
    assert "P6 parametric" in ver.markdown_table(rows)


def test_planar_settings_are_checked():
    with pytest.raises(ValueError, match="planar.moving_speeds"):
        PlanarVerification(moving_speeds=(0.3, 1.0))
    with pytest.raises(ValueError, match="planar.moving_meshes"):
        PlanarVerification(moving_meshes=(32,))
