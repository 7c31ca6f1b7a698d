"""Multi-case studies carry each run's audit verdict (issue 22, item 1): a case that ran to
its end but failed its energy audit is ``complete, audit failed: ...`` in the study's own
table, status and HDF5 index, the study exits 3 (1 when a case failed outright), and its
warning is one line that names the case and what to change (docs/reliability.md).

Every study here runs a short speed profile on a coarse mesh.  The audit is provoked with
``output.audit_tolerance``: these short ramps close their energy balance to about 1e-4 of
the run's energy scale (the residual of the short ramp; resolved runs reach 3e-8), so a
tolerance of 1e-5 or below fails every such run and 1e-3 (the default) passes it.  The
reference for which runs failed is the status each run wrote in its own group
(studies.run's judgement), read back from the case files.
"""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np

from studies.run import judged_failed

ROOT = Path(__file__).resolve().parents[1]
BASE = str(ROOT / "data" / "paper.toml")
# the 8-DOF model over 0.2 s: ramp 0.05 s, cruise 0.05-0.15 s (tests/test_sweep.py)
FAST = (
    "system.model=paper",
    "solver.t_end=0.2",
    "load.ramp_time=0.05",
    "load.hold_time=0.1",
    "output.every=10",
)
# the residual of FAST is 1.3e-4 of the energy scale: fails 1e-5, passes 1e-3
FAILS, PASSES = "1e-05", "0.001"


def _sets(items) -> list[str]:
    return [a for s in items for a in ("--set", s)]


def _status(path: Path, group: str = "run") -> str:
    with h5py.File(path, "r") as f:
        return str(f[group].attrs["status"])


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if "audit failed" in line]


def _one_line_per_case(err: str) -> None:
    """No raw Python warning (``file.py:116: AuditWarning: ...``) reaches the user."""
    assert "AuditWarning" not in err and ".py:" not in err, err


def test_judged_failed_reads_any_verdict_after_complete():
    assert not judged_failed("complete")
    assert judged_failed("complete, audit failed: |residual| = 7.85 J ...")
    # another check of the results, added after this one, needs no change here
    assert judged_failed("complete, strain limit exceeded: 1.2 % in span a")
    for other in ("running", "failed at t = 0.1 s: ConvergenceError", "interrupted at t = 1 s"):
        assert not judged_failed(other)


# --------------------------------------------------------------------------- sweep


def test_a_sweep_carries_each_case_audit_verdict_and_exits_3(tmp_path, capfd):
    from studies import sweep

    out = tmp_path / "sw"
    argv = ["--config", BASE, "--grid", f"output.audit_tolerance={FAILS},{PASSES}"]
    argv += ["--workers", "2", "--out", str(out), "--quiet", *_sets(FAST)]
    assert sweep.main(argv) == 3
    printed, err = capfd.readouterr()
    bad, good = (
        out / f"output.audit_tolerance={FAILS}.h5",
        out / f"output.audit_tolerance={PASSES}.h5",
    )
    assert _status(bad).startswith("complete, audit failed: ") and _status(good) == "complete"
    rows = {
        line.split()[0]: line
        for line in printed.splitlines()
        if line.startswith(("1e-05", "0.001"))
    }
    assert "complete, AUDIT FAILED" in rows[FAILS] and "AUDIT" not in rows[PASSES]
    assert "1 failed a check of their results" in printed
    # the worker's warning, back in the sweep: one line naming the case and what to do
    (line,) = _warnings(err)
    assert line.startswith(f"warning: case output.audit_tolerance={FAILS}: audit failed: ")
    assert "solver.dt" in line
    _one_line_per_case(err)
    with h5py.File(out / "sweep.h5", "r") as f:
        status = [s.decode() for s in f["cases/status"][()]]
        assert status == [_status(bad), _status(good)]  # the case files' own verdict
        np.testing.assert_array_equal(f["cases/failed_checks"][()], [True, False])
        np.testing.assert_array_equal(f["cases/complete"][()], [True, True])
        assert f.attrs["failed_checks"] == 1 and f.attrs["failed"] == 0
    # a rerun skips both (complete) but still reports the verdict
    assert sweep.main(argv) == 3
    printed, _ = capfd.readouterr()
    assert "skipped, AUDIT FAILED" in printed
    with h5py.File(out / "sweep.h5", "r") as f:
        assert [s.decode() for s in f["cases/status"][()]] == status


def test_a_failed_case_wins_over_a_failed_audit(tmp_path, capfd):
    from studies import sweep

    out = tmp_path / "sw"
    # max_iterations = 1 cannot converge (tests/test_sweep.py); 20 runs, and fails the audit
    argv = ["--config", BASE, "--grid", "solver.max_iterations=1,20", "--workers", "2"]
    argv += ["--out", str(out), "--quiet", *_sets((*FAST, f"output.audit_tolerance={FAILS}"))]
    assert sweep.main(argv) == 1
    printed, _ = capfd.readouterr()
    assert "FAILED" in printed and "complete, AUDIT FAILED" in printed
    with h5py.File(out / "sweep.h5", "r") as f:
        assert f.attrs["failed"] == 1 and f.attrs["failed_checks"] == 1
        np.testing.assert_array_equal(f["cases/failed_checks"][()], [False, True])


# --------------------------------------------------------------------------- envelope


# the 0.1 s ramps to 3-4 m/s stretch span a by 3.3-4.5 %, past the default strain limit
# (cable.max_strain, another verdict): raised here, where the audit's verdict is the subject
ENVELOPE_SETS = (
    "load.ramp_time=0.1", "load.hold_time=0.1", "solver.t_end=0.3", "cable.max_strain=0.1",
)  # fmt: skip
# with 4 elements per span the 16 quick cases close their audit to 2.6e-6 .. 2.1e-3 of their
# energy scale (measured); this tolerance fails two or more and passes most
ENVELOPE_TOLERANCE = 5e-4


def test_an_envelope_carries_each_case_audit_verdict_and_exits_3(tmp_path):
    from studies import envelope
    from studies.run import run

    sets = (*ENVELOPE_SETS, f"output.audit_tolerance={ENVELOPE_TOLERANCE}")
    ec = envelope.EnvelopeConfig(
        elements_per_span=4, overrides=sets, speeds=(1.0, 2.0, 3.0, 4.0),
        pretensions=(500.0, 1500.0, 3000.0, 5000.0),
    )  # fmt: skip
    # the reference: each case run here, judged by studies.run itself
    expected = np.zeros((4, 4), dtype=bool)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the envelope's own warnings are what is tested
        for i, V in enumerate(ec.speeds):
            for j, T0 in enumerate(ec.pretensions):
                cfg = envelope._case_config(ec, [f"load.speed={V}", f"cable.pretension={T0}"])
                expected[i, j] = run(cfg).summary["audit_passed"] == 0
    assert 0 < expected.sum() < 16  # a mixed grid, or the test shows nothing
    out = tmp_path / "env.h5"
    cmd = [sys.executable, "-m", "studies.envelope", "--quick", "--quiet", "--elements", "4"]
    r = subprocess.run(
        [*cmd, *_sets(sets), "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, check=False, timeout=300,
    )  # fmt: skip
    assert r.returncode == 3, r.stderr
    with h5py.File(out, "r") as f:
        g = f["envelope"]
        checks = g["failed_checks"][()]
        np.testing.assert_array_equal(checks, expected)
        assert g.attrs["failed_checks"] == expected.sum() and not g["failed"][()].any()
        status = np.array([s.decode() for s in g["status"][()].ravel()]).reshape(4, 4)
        assert all(s.startswith("complete, audit failed: ") for s in status[checks])
        assert all(s == "complete" for s in status[~checks])
        assert np.all(np.isfinite(g["ripple"][()]))  # their metrics are kept
    # a * beside each such value, in each of the three tables
    assert len(re.findall(r"[0-9f]\*", r.stdout)) == 3 * expected.sum()  # (in)f*, 0.12*
    lines = _warnings(r.stderr)
    assert len(lines) == expected.sum()
    for i, j in zip(*np.nonzero(expected), strict=True):
        name = f"V={ec.speeds[i]:g} m/s, T0={ec.pretensions[j]:g} N, N=4"
        assert sum(line.startswith(f"warning: case {name}: audit failed") for line in lines) == 1
    assert r.stderr.strip().splitlines()[-1].startswith(f"warning: {expected.sum()} case(s)")
    _one_line_per_case(r.stderr)
    assert out.with_suffix(".png").stat().st_size > 0


# --------------------------------------------------------------- convergence, paper


def test_convergence_names_each_run_that_failed_its_audit_and_exits_3(tmp_path, capsys):
    from studies import convergence

    out = tmp_path / "conv.h5"
    profile = ("solver.t_end=0.2", "load.ramp_time=0.05", "load.hold_time=0.1")
    argv = ["--n-max", "8", "--quiet", "--out", str(out), "--config", BASE]
    argv += _sets((*profile, f"output.audit_tolerance={FAILS}"))
    assert convergence.main(argv) == 3
    printed, err = capsys.readouterr()
    runs = ["N0002", "N0004", "N0008", "paper"]
    status = {n: _status(out, n) for n in runs}
    assert all(judged_failed(s) for s in status.values())  # each run's own verdict
    lines = _warnings(err)
    names = ["axial cable, V=2 m/s, T0=3500 N, N=2", "axial cable, V=2 m/s, T0=3500 N, N=4",
             "axial cable, V=2 m/s, T0=3500 N, N=8", "8-DOF model, V=2 m/s, T0=3500 N"]  # fmt: skip
    assert [line.split(": audit failed")[0] for line in lines] == [
        f"warning: case {n}" for n in names
    ]
    assert all("try a smaller solver.dt" in line for line in lines)
    _one_line_per_case(err)
    assert printed.count("audit failed") == 3 * len(convergence.QUANTITIES)  # N rows
    with h5py.File(out, "r") as f:
        g = f["convergence"]
        assert [s.decode() for s in g["status"][()]] == [status[n] for n in runs[:3]]
        assert g.attrs["paper_status"] == status["paper"] and g.attrs["failed_checks"] == 4


def test_paper_names_each_case_that_failed_its_audit_and_exits_3(tmp_path, capsys):
    from studies import paper

    out = tmp_path / "p.h5"
    profile = ("solver.t_end=0.1", "load.ramp_time=0.03", "load.hold_time=0.04")
    argv = ["--quiet", "--out", str(out), "--config", BASE]
    argv += _sets((*profile, "output.audit_tolerance=1e-15"))
    assert paper.main(argv) == 3
    printed, err = capsys.readouterr()
    lines = _warnings(err)
    with h5py.File(out, "r") as f:
        failed = sorted(n for n in f if judged_failed(str(f[n].attrs["status"])))
    assert len(failed) == len(paper.cases()) == len(lines)  # every run, each warned once
    for V, T0 in paper.cases():
        case = f"warning: case 8-DOF model, V={V:g} m/s, T0={T0:g} N: audit failed"
        assert sum(line.startswith(case) for line in lines) == 1
    _one_line_per_case(err)
    assert "*: the run ended but failed the energy audit" in printed
    table_rows = [
        line for line in printed.splitlines() if line.startswith(("validation", "case 1", "case 2"))
    ]
    assert table_rows and all(line.endswith(" *") for line in table_rows)


def test_control_marks_each_run_that_failed_its_audit_and_exits_3(tmp_path, capsys, monkeypatch):
    """studies.control has no --set: its runs are made to fail the audit by adding the
    tolerance to the settings it gives every run, on the smallest study it accepts."""
    from studies import control as sc

    small = dict(
        model="paper", speeds=(2.0,), strategies=("feedforward",),
        tradeoff_strategies=("feedforward",), ramp_times=(2.0,), robustness=(),
        gain_kp=(2000.0,), gain_ki=(1000.0,), travel_points_fe=2, check_speeds=(2.0,),
    )  # fmt: skip
    monkeypatch.setattr(
        sc.ControlConfig, "quick", classmethod(lambda cls, **kw: cls(**small, **kw))
    )
    base_sets = sc._base_sets
    monkeypatch.setattr(
        sc, "_base_sets", lambda cc: [*base_sets(cc), "output.audit_tolerance=1e-15"]
    )
    out = tmp_path / "control.h5"
    assert sc.main(["--quick", "--workers", "1", "--quiet", "--out", str(out)]) == 3
    printed, err = capsys.readouterr()
    lines = _warnings(err)
    # two distinct runs: feed-forward at the 2 s ramp (strategy and trade-off), and the gain
    assert len(lines) == 2
    assert any(ln.startswith("warning: case strategy feedforward, V=2 m/s") for ln in lines)
    assert any(ln.startswith("warning: case pi_vehicle kp=2000, ki=1000") for ln in lines)
    _one_line_per_case(err)
    assert "ended but failed their energy audit" in printed
    with h5py.File(out, "r") as f:
        assert f.attrs["failed_checks"] == 3  # the shared run counts in both of its tables
        for group in ("strategies", "tradeoff", "gain_map"):
            assert (f[f"{group}/failed_checks"][()] == 1).all()
            assert (f[f"{group}/ok"][()] == 1).all()  # the runs ended; metrics kept
            assert np.isfinite(f[f"{group}/ripple"][()]).all()
