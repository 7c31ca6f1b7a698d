"""Fault suite, axis names: the envelope names its axes by the config keys it sets,
``load.speed`` and ``cable.pretension``, as a sweep over the same keys names its own, in its
HDF5 file, its table and its figure (issue 23, Commands; docs/hdf5.md).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from fem import config
from studies import envelope

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
# a run of 100 steps: what is checked is the naming, not the physics
SHORT = ("solver.t_end=0.1", "load.ramp_time=0.03", "load.hold_time=0.04")
KEYS = ("load.speed", "cable.pretension")


def test_the_axes_are_config_keys():
    assert envelope.AXES == KEYS
    # the reference: the loader takes them as keys and sets what the grid varies
    cfg = config.load(PAPER, [f"{KEYS[0]}=3.0", f"{KEYS[1]}=2500.0"])
    assert (cfg.load.speed, cfg.cable.pretension) == (3.0, 2500.0)
    from studies.sweep import SweepConfig

    sweep = SweepConfig(grid={KEYS[0]: ["1", "2"], KEYS[1]: ["1500", "3500"]})
    assert tuple(sweep.keys) == envelope.AXES  # the sweep's axes over the same grid


@pytest.fixture(scope="module")
def small_envelope(tmp_path_factory):
    out = tmp_path_factory.mktemp("axes") / "e.h5"
    ec = envelope.EnvelopeConfig(
        speeds=(1.0, 2.0), pretensions=(1500.0, 3500.0), elements_per_span=4,
        overrides=SHORT, workers=1, out=str(out), progress=False,
    )  # fmt: skip
    return ec, envelope.run(ec), out


def test_the_file_names_its_axes_by_the_keys(small_envelope):
    ec, grid, out = small_envelope
    with h5py.File(out, "r") as f:
        g = f["envelope"]
        assert "speed" not in g and "pretension" not in g
        np.testing.assert_array_equal(g["load.speed"][()], ec.speeds)
        np.testing.assert_array_equal(g["cable.pretension"][()], ec.pretensions)
        for m in (*ec.metrics, "failed", "failed_checks", "status"):
            ds = g[m]
            scales = [ds.dims[i][0].name for i in range(2)]
            assert scales == ["/envelope/load.speed", "/envelope/cable.pretension"], m
            assert ds.attrs["axes"] == "load.speed, cable.pretension"
        np.testing.assert_array_equal(g["min_tension"][()], grid["min_tension"])


def test_the_figure_labels_its_axes_by_the_keys(small_envelope, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ec, grid, _ = small_envelope
    seen = {}
    save = plt.Figure.savefig

    def keep(fig, path, *a, **k):
        seen["fig"] = fig
        return save(fig, path, *a, **k)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plt.Figure, "savefig", keep)
        envelope.plot(ec, grid, tmp_path / "e.png")
    panels = [a for a in seen["fig"].axes if a.get_title()]
    assert panels
    for a in panels:
        assert "cable.pretension" in a.get_xlabel() and "load.speed" in a.get_ylabel()


def test_the_table_names_its_axes_by_the_keys(tmp_path, capsys):
    out = tmp_path / "e.h5"
    sets = [x for s in SHORT for x in ("--set", s)]
    argv = ["--quick", "--elements", "4", "--workers", "1", "--quiet", "--out", str(out)]
    assert envelope.main([*argv, *sets]) in (0, 3)  # 3: a slack case may fail its audit
    lines = capsys.readouterr().out.splitlines()
    header = lines[0].split()
    assert header[0] == "load.speed" and header[-2:] == ["(cable.pretension", "[N])"]
    least = next(i for i, s in enumerate(lines) if s.startswith("least pretension"))
    assert lines[least + 1].split()[:2] == ["load.speed", "[m/s]"]
