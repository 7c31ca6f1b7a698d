"""The compiled 8-DOF run loop against the Python HHT-alpha integrator (a second method)."""

import numpy as np
import pytest

from fem import config
from fem.paper_model import PaperModel
from solvers.hht import ConvergenceError
from studies.run import run

# Both loops take the same arithmetic steps to the same Newton tolerance; they differ
# only in the order of floating-point operations (dense solve vs CHOLMOD): round-off.
AGREE = 1e-10


@pytest.mark.parametrize(
    "sets",
    [[], ["cable.slack=true", "cable.pretension=1500"], ["load.speed=4", "solver.alpha=-0.3"]],
)
def test_compiled_matches_python(sets):
    base = ['system.model="paper"', "output.every=5", "solver.t_end=5.0", *sets]
    py = run(config.load("data/paper.toml", base))
    cc = run(config.load("data/paper.toml", [*base, 'solver.backend="compiled"']))
    np.testing.assert_allclose(cc.time, py.time, rtol=0, atol=1e-12)
    for key in ("vehicle/position", "vehicle/velocity", "spans/a/tension_max", "W1/angle"):
        scale = np.abs(py.data[key]).max()
        assert np.abs(cc.data[key] - py.data[key]).max() <= AGREE * scale, key
    assert cc.audit is None


def test_compiled_reports_newton_failure():
    cfg = config.load(
        "data/paper.toml",
        [
            'system.model="paper"',
            "solver.max_iterations=1",
            'solver.backend="compiled"',
            "solver.t_end=0.1",
        ],
    )
    with pytest.raises(ConvergenceError, match="did not converge"):
        PaperModel(cfg).run_compiled(cfg.solver.dt, 0.1, -0.05, 1e-8, 1)
