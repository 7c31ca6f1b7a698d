"""Results far outside the linear-elastic law are not marked complete (issue 22, item 3).

The model's constitutive law is T = EA eps at every strain; a real rope yields and
breaks at a few percent.  ``cable.max_strain`` (default 0.03) bounds the strain T / EA a
result is trusted at: a pretension already beyond it is refused when the config is
loaded, and a run whose peak strain exceeds it is marked ``complete, strain limit
exceeded: ...`` with ``summary/strain_passed = 0``, a :class:`StrainWarning` (an
:class:`AuditWarning`) and exit code 3 from ``studies.run``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import h5py
import pytest

from fem import config
from studies.run import AuditWarning, StrainWarning, main, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
TIP = ROOT / "data" / "examples" / "tip_mass.toml"
EA = 6.0e9 * 2.27e-4  # N, the paper's rope (and the tip-mass bar's)


def _tip(force: float, *sets: str) -> config.Config:
    """The tip-mass bar (data/examples/tip_mass.toml, 10 m, EA of the paper's rope) with
    a constant force on its tip, on 4 elements for 100 steps."""
    d = tomllib.loads(TIP.read_text())
    d["bodies"][1]["force"] = force
    return config.from_dict(
        config.apply_overrides(d, ["mesh.elements_per_span=4", "solver.t_end=0.01", *sets])
    )


def test_strain_warning_is_an_audit_warning():
    # the studies that carry an audit verdict into their statuses and exit codes look
    # for AuditWarning: a strain verdict reaches them the same way
    assert issubclass(StrainWarning, AuditWarning)


# the bar is modelled without slack, and a tip force this large makes it ring into
# compression too: that is CompressionWarning's business, not this test's
@pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")
@pytest.mark.parametrize("force", [1e6, 1e9])
def test_a_mass_force_far_beyond_the_rope_is_marked(force):
    with pytest.warns(StrainWarning, match="strain limit exceeded"):
        res = run(_tip(force))
    # the independent reference: the bar (4 elements, undamped) carries at least the
    # static tension F at some step (it rings about F), so the peak strain >= F / EA
    assert res.summary["max_strain"] >= force / EA
    assert res.summary["strain_passed"] == 0


def test_a_normal_run_passes_the_strain_check(recwarn):
    res = run(_tip(3500.0))  # the example as it is: at rest at T0 = 3500 N
    # the bar holds T0 exactly (it is in equilibrium): strain T0 / EA = 2.57e-3
    assert res.summary["max_strain"] == pytest.approx(3500.0 / EA, rel=1e-9)
    assert res.summary["strain_passed"] == 1
    assert not [w for w in recwarn if issubclass(w.category, AuditWarning)]


def test_the_validation_case_passes_the_strain_check():
    # the paper's largest tension at 2 m/s is 7362 N (0.54 % of EA): inside 3 %
    res = run(config.load(PAPER, ["mesh.elements_per_span=4", "solver.t_end=0.5"]))
    assert 0.0026 < res.summary["max_strain"] < 0.006
    assert res.summary["strain_passed"] == 1


def test_the_issues_buoyant_vehicle_is_marked_with_status_and_exit_3(tmp_path, capsys):
    """A vehicle volume of 100 m^3 (free vertically) pulls span b up at about 1 MN: the
    run is marked in the file, warns once with the strain, and exits 3.  Its 20 steps
    also fail the energy audit (measured 9 % of the energy scale): the status names
    both."""
    out = tmp_path / "r.h5"
    sets = [
        "cable.kinematics=planar",
        "vehicle.transverse=free",
        "vehicle.volume=100",
        "mesh.elements_per_span=4",
        "solver.t_end=0.02",
        "load.ramp_time=0.02",
    ]
    argv = ["--out", str(out), "--quiet"] + [a for s in sets for a in ("--set", s)]
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert err.count("strain limit exceeded") == 1 and err.count("audit failed") == 1
    with h5py.File(out, "r") as f:
        g = f["run"]
        status = g.attrs["status"]
        assert g.attrs["complete"]
        assert status.startswith("complete, audit failed: ")
        assert "; strain limit exceeded: peak strain " in status
        assert "in span 'b'" in status and "cable.max_strain = 0.03" in status
        # the buoyancy (rho V g = 0.98 MN) less the vehicle's weight is carried by the
        # rope at the vehicle: the strain is at least (0.98 - 0.012) MN / EA / 2 (two spans)
        assert g["summary"].attrs["max_strain"] > 0.9e6 / EA / 2
        assert g["summary"].attrs["strain_passed"] == 0


def test_the_issues_pretension_is_refused_before_it_runs(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"cable.pretension = 10000000.0: must be at most "):
        config.load(PAPER, ["cable.pretension=1e7"])
    out = tmp_path / "r.h5"
    assert main(["--out", str(out), "--quiet", "--set", "cable.pretension=1e7"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cable.pretension") and err.count("\n") == 1
    assert "cable.max_strain" in err and not out.exists()


def test_the_limit_is_the_config_value():
    # T0 = 3500 N is a strain of 2.57e-3: refused below it, run above it
    with pytest.raises(ValueError, match="cable.pretension"):
        config.load(PAPER, ["cable.max_strain=2.5e-3"])
    assert config.load(PAPER, ["cable.max_strain=2.6e-3"]).cable.max_strain == 2.6e-3
    with pytest.warns(StrainWarning, match="cable.max_strain = 0.003"):
        res = run(_tip(5000.0, "cable.max_strain=3e-3"))  # 5000 N / EA = 3.7e-3
    assert res.summary["strain_passed"] == 0


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_max_strain_out_of_range(bad):
    with pytest.raises(ValueError, match="cable.max_strain"):
        config.load(PAPER, [f"cable.max_strain={bad!r}"])
