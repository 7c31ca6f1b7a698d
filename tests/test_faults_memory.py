"""The memory estimate counts the planar cable, and studies.campbell checks it (issue 22,
item 9).

The estimate (studies.resources.estimate_memory) counted the axial model's DOFs for the
planar cable: one per interior node instead of two, and the axial model's bytes per DOF
where the planar one's pattern (a 6 x 6 element matrix) and its static solve take about
three times as much per element.  At 131072 elements per span the peak was 1180 MiB
against an estimate of 736 MiB.  ``studies.campbell --elements 10000000`` had no check.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from fem import config
from studies.resources import _counts, estimate_memory
from studies.run import build_model

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"


def _custom_planar(transverse: str) -> config.Config:
    return config.from_dict(
        {
            "system": {"kind": "custom", "model": "fe"},
            "cable": {"kinematics": "planar"},
            "load": {"torque": "none"},
            "mesh": {"elements_per_span": 5},
            "bodies": [
                {"name": "A", "kind": "anchor"},
                {"name": "m", "kind": "mass", "mass": 10.0, "transverse": transverse},
                {"name": "B", "kind": "anchor"},
            ],
            "spans": [
                {"name": "s1", "start": "A", "end": "m", "length": 5.0},
                {"name": "s2", "start": "m", "end": "B", "length": 5.0, "elements": 7},
            ],
        }
    )


@pytest.mark.parametrize(
    "cfg",
    [
        pytest.param(lambda: config.load(PAPER, ["mesh.elements_per_span=6"]), id="axial"),
        pytest.param(
            lambda: config.load(PAPER, ["mesh.elements_per_span=6", "cable.kinematics=planar"]),
            id="planar-loop",
        ),
        pytest.param(
            lambda: config.load(
                PAPER,
                ["mesh.elements_per_span=6", "cable.kinematics=planar", "vehicle.transverse=free"],
            ),
            id="planar-loop-free-vehicle",
        ),
        pytest.param(lambda: _custom_planar("guided"), id="planar-custom"),
        pytest.param(lambda: _custom_planar("free"), id="planar-custom-free-mass"),
    ],
)
def test_the_dofs_are_counted_from_the_config_as_the_model_has_them(cfg):
    c = cfg()
    model = build_model(c)
    # the reference is the model itself, built: the count must not need it
    assert _counts(c)[0] == model.ndof
    assert estimate_memory(c).ndof == model.ndof


_GROWTH = """
import sys
from fem import config
from studies.run import run
from studies.resources import estimate_memory

def status(key):
    return next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith(key))

def cfg(n):
    return config.load("data/paper.toml", [f"mesh.elements_per_span={n}", "solver.t_end=0.02",
        "output.every=1", 'output.fields="spans"', 'cable.kinematics="planar"'])

run(cfg(4), sys.argv[1] + "4.h5")  # the interpreter, libraries and kernels are loaded
rest = status("VmRSS")
open("/proc/self/clear_refs", "w").write("5")  # VmHWM from here on
run(cfg(sys.argv[2]), sys.argv[1] + "n.h5")
peak = status("VmHWM")
print(peak - rest, estimate_memory(cfg(sys.argv[2])).total - estimate_memory(cfg(4)).total,
    peak, estimate_memory(cfg(sys.argv[2])).total)
"""


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux's VmHWM reset")
def test_the_planar_estimate_bounds_what_the_mesh_adds_to_the_peak(tmp_path):
    """The part of the peak that grows with the mesh: a planar validation run of 20 steps
    at 8192 elements per span, after one at 4 in the same process (the interpreter, the
    libraries and the kernels are loaded by then; the peak is reset between the two).
    The estimate must not fall below it (it is a refusal threshold) and stays within a
    factor 2 of it (measured 1.23: the static solve's 3.25 KiB per element, here, is taken
    as 4 KiB).  Before, the estimate grew by 0.4 of what the peak did."""
    r = subprocess.run(
        [sys.executable, "-c", _GROWTH, str(tmp_path / "m"), "8192"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    grown, est_grown, peak, estimate = map(int, r.stdout.split())
    assert grown > 40 * 2**20  # the mesh's share is measurable: ~60 MiB
    assert grown <= est_grown <= 2.0 * grown
    assert peak <= estimate  # and the whole estimate bounds the whole peak


def test_campbell_with_a_huge_mesh_is_refused_before_it_allocates(tmp_path, monkeypatch, capsys):
    import fem.planar_model
    from studies import campbell, resources

    def no_model(self, cfg):  # nothing may be built before the check
        raise AssertionError("a model was built before the memory check")

    monkeypatch.setattr(fem.planar_model.PlanarModel, "__init__", no_model)
    monkeypatch.setattr(resources, "available_memory", lambda: 16 * 2**30)
    out = tmp_path / "c.h5"
    t0 = time.perf_counter()
    code = campbell.main(["--elements", "10000000", "--out", str(out), "--quiet"])
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: each state of the diagram needs about ") and err.count("\n") == 1
    assert "16 GiB available: use fewer elements (--elements)" in err
    # 3e7 elements at 4 KiB (114 GiB), 97 vectors of 6e7 DOFs for 24 modes (the Lanczos
    # basis of 49 and the shapes twice: 43 GiB) and the interpreter: from the config alone
    assert "about 158 GiB (6e+07 DOFs" in err
    assert not out.exists()
    assert elapsed < 5.0  # the 40 states' configs are validated, nothing is built


def test_campbell_at_its_default_mesh_passes_the_check():
    from studies import campbell
    from studies.resources import check_memory

    cc = campbell.CampbellConfig(progress=False)
    est = check_memory(cc.config(3500.0, 9.0), modes=cc.eigenpairs, available=2**40)
    # 32 elements per span: a few MiB above the interpreter's 256
    assert est.total < 300 * 2**20 and est.chunk == est.output == 0
