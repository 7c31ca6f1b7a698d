"""Wrong answers are not marked complete and physics a model cannot carry is reported
(issue: reliability, items 7 and 9): the judged energy audit and compression in a cable
modelled without slack."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from fem import config
from studies.run import AuditWarning, CompressionWarning, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
COARSE = ["mesh.elements_per_span=8"]


def _cli(tmp_path, *sets):
    out = tmp_path / "r.h5"
    cmd = [sys.executable, "-m", "studies.run", "--out", str(out), "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    return p, out


def test_time_step_too_large_fails_the_audit(tmp_path):
    # dt = 0.1 s puts the audit residual at 4.7e-4 of the energy scale: above a tolerance
    # of 1e-4, the run says so (the issue's dt = 1 s is now refused before it runs: its
    # 2 s ramp would be 2 steps, below fem.config.MIN_RAMP_STEPS)
    p, out = _cli(tmp_path, *COARSE, "solver.dt=0.1", "output.audit_tolerance=1e-4")
    assert p.returncode == 3, p.stderr
    assert p.stderr.count("\n") == 1 and "audit failed" in p.stderr
    with h5py.File(out, "r") as f:
        g = f["run"]
        assert g.attrs["status"].startswith("complete, audit failed")
        assert g["summary"].attrs["audit_passed"] == 0
        assert g["summary"].attrs["audit_relative"] > 1e-4


def test_the_issues_one_second_step_is_refused_before_it_runs(tmp_path):
    p, out = _cli(tmp_path, *COARSE, "solver.dt=1.0")
    assert p.returncode == 2 and "load.ramp_time = 2.0: must be >= 20 time steps" in p.stderr
    assert not out.exists()


def test_resolved_run_passes_the_audit():
    # the default step: residual 3e-8 of the energy scale, far inside the 1e-3 default
    res = run(config.load(PAPER, COARSE))
    assert res.summary["audit_passed"] == 1
    assert res.summary["audit_relative"] < 1e-6


def test_audit_tolerance_is_the_config_value():
    # dt = 0.1 s: 4.7e-4 of the scale; passes the default, fails a tolerance of 1e-4
    cfg = config.load(PAPER, [*COARSE, "solver.dt=0.1"])
    assert run(cfg).summary["audit_passed"] == 1
    with pytest.warns(AuditWarning, match="output.audit_tolerance = 0.0001"):
        res = run(config.load(PAPER, [*COARSE, "solver.dt=0.1", "output.audit_tolerance=1e-4"]))
    assert res.summary["audit_passed"] == 0


@pytest.mark.parametrize("bad", [0.0, -1e-3, 1.0, float("nan")])
def test_audit_tolerance_out_of_range(bad):
    with pytest.raises(ValueError, match="audit_tolerance"):
        config.load(PAPER, [f"output.audit_tolerance={bad!r}"])


@pytest.mark.parametrize("sets", [["cable.pretension=0"], ["load.speed=8"]])
def test_compression_without_slack_is_reported(sets):
    # a linear string pushes where a cable would go slack: warned, and counted
    with pytest.warns(CompressionWarning, match="cable.slack = false"):
        res = run(config.load(PAPER, [*COARSE, *sets]))
    assert any(k.startswith("compressive_steps_") and v > 0 for k, v in res.summary.items())


def test_taut_run_has_no_compression():
    res = run(config.load(PAPER, COARSE))
    assert all(v == 0 for k, v in res.summary.items() if k.startswith("compressive_steps_"))
