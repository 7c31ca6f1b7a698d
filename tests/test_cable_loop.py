"""The compiled run loop of the continuum model against the same loop interpreted.

Both take the same HHT-alpha steps on the same element law to the same Newton
tolerance; the compiled loop solves with the bordered-banded LDL^T of solvers/banded.py,
the interpreted one (``solver.backend = "python"``) with CHOLMOD.  Converged steps
therefore agree to round-off, far below any physical difference.
"""

import numpy as np
import pytest

from fem import config
from studies.run import run

# relative agreement of recorded histories: Newton tolerance 1e-8 on the residual; the
# measured differences are about 1e-13 (max over the run, relative to the signal)
AGREE = 1e-9


def _pair(path, sets):
    py = run(config.load(path, [*sets, 'solver.backend="python"']))
    cc = run(config.load(path, sets))
    return py, cc


def _assert_same(py, cc, keys):
    np.testing.assert_allclose(cc.time, py.time, rtol=0, atol=1e-12)
    for key in keys:
        scale = max(np.abs(py.data[key]).max(), 1e-30)
        err = np.abs(cc.data[key] - py.data[key]).max()
        assert err <= AGREE * scale, f"{key}: {err:.3e} vs scale {scale:.3e}"


@pytest.mark.parametrize("mass", ["lumped", "consistent", "paper"])
def test_towing_loop_matches_python(mass):
    sets = [
        "mesh.elements_per_span=8",
        f'mesh.mass_matrix="{mass}"',
        "solver.t_end=2.0",
        "output.every=5",
        'output.fields="spans"',
    ]
    py, cc = _pair("data/paper.toml", sets)
    _assert_same(
        py,
        cc,
        [
            "vehicle/velocity",
            "vehicle/position",
            "spans/a/tension_max",
            "spans/upper/tension_min",
            "W1/angle",
            "W2/carriage",
            "audit/energy/kinetic",
            "audit/work/torque",
            "audit/work/flux",
        ],
    )
    # the same remeshes at the same times
    assert [(e["time"], e["span"]) for e in cc.remesh] == [
        (e["time"], e["span"]) for e in py.remesh
    ]
    assert len(cc.remesh) > 0
    # its own energy audit closes as the Python one does
    assert abs(cc.summary["audit_residual"]) <= 1e-6 * cc.summary["audit_input_work"]


def test_slack_run_matches_python():
    sets = [
        "mesh.elements_per_span=8",
        "cable.slack=true",
        "cable.pretension=1500",
        "output.every=10",
        'output.fields="spans"',
    ]
    py, cc = _pair("data/paper.toml", sets)
    assert py.summary["slack_steps_a"] > 0  # the case does go slack while braking
    assert cc.summary["slack_steps_a"] == py.summary["slack_steps_a"]
    _assert_same(py, cc, ["vehicle/velocity", "spans/a/tension_min"])


@pytest.mark.parametrize("example", ["elevator", "tip_mass"])
def test_custom_topologies_match_python(example):
    py, cc = _pair(f"data/examples/{example}.toml", ["solver.t_end=0.5", "output.every=5"])
    keys = [k for k in py.data if k.endswith(("/position", "/angle", "/tension_max"))]
    assert keys
    _assert_same(py, cc, keys)
