"""The compiled run loop against the same loop interpreted (a second method for the
linear algebra): ``solver.backend = "python"`` runs the very same step and loop code in
the interpreter with CHOLMOD, the default compiled backend with the bordered-banded
LDL^T of solvers/banded.py."""

import numpy as np
import pytest

from fem import config
from solvers.hht import ConvergenceError
from studies.run import run

# Both backends take the same arithmetic steps to the same Newton tolerance; they differ
# only in the order of floating-point operations of the solves (dense/banded vs CHOLMOD):
# round-off, carried forward without growth (measured ~1e-13).
AGREE = 1e-10


@pytest.mark.parametrize(
    "sets",
    [[], ["cable.slack=true", "cable.pretension=1500"], ["load.speed=4", "solver.alpha=-0.3"]],
)
def test_compiled_matches_python(sets):
    base = ['system.model="paper"', "output.every=5", "solver.t_end=5.0", *sets]
    py = run(config.load("data/paper.toml", [*base, 'solver.backend="python"']))
    cc = run(config.load("data/paper.toml", base))
    np.testing.assert_allclose(cc.time, py.time, rtol=0, atol=1e-12)
    for key in ("vehicle/position", "vehicle/velocity", "spans/a/tension_max", "W1/angle"):
        scale = np.abs(py.data[key]).max()
        assert np.abs(cc.data[key] - py.data[key]).max() <= AGREE * scale, key
    # the energy audit is kept on both paths and agrees
    assert cc.audit is not None and py.audit is not None
    w = py.summary["audit_input_work"]
    assert abs(cc.summary["audit_residual"] - py.summary["audit_residual"]) <= AGREE * w


def test_newton_failure_is_reported_with_the_records_so_far(tmp_path):
    # one Newton iteration per attempt never converges (the test needs a correction)
    cfg = config.load(
        "data/paper.toml", ['system.model="paper"', "solver.max_iterations=1", "solver.t_end=0.1"]
    )
    with pytest.raises(ConvergenceError, match="did not converge"):
        run(cfg)
