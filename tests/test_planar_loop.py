"""The planar model in the project's time loop (solvers.loop.Integrator, compiled).

With gravity and drag off and no transverse disturbance the planar model's histories are
the axial model's to round-off (issue 10); with them on, the energy audit closes.
"""

from __future__ import annotations

import numpy as np
import planar_tolerances as tol
import pytest
from planar_systems import PAPER

from fem import config
from fem.cable_model import CableModel
from fem.planar_model import PlanarModel
from solvers.loop import Integrator, Settings


def run(model, cfg):
    integ = Integrator(model, Settings.from_config(cfg))
    rows = []
    for chunk in integ.chunks():
        if chunk.status:
            raise integ.error(chunk)
        rows.append(chunk.records.copy())  # views of the loop's buffers
    cols = model.layout.columns(np.concatenate(rows))
    return {k: ch.value for k, ch in cols.items()}, integ


OVER = ["mesh.elements_per_span=8", "solver.t_end=0.6", "output.every=5"]
FLAT = ["environment.gravity=0", "cable.drag_normal=0", "cable.drag_tangential=0"]


SLACK = ["cable.pretension=0", "cable.slack=true"]


@pytest.mark.parametrize("extra", [[], SLACK], ids=["pretensioned", "slack_from_zero"])
def test_planar_reproduces_the_axial_histories(extra):
    """Also with no pretension and a tension-only cable: its slack elements fold back
    onto themselves along the span (the chord turned back, c_x < 0), where the chord
    rate's c_y^2 / (c_x + l) is 0 / 0; that raised ZeroDivisionError in the planar run."""
    cfg_ax = config.load(PAPER, [*OVER, *extra])
    cfg_pl = config.load(PAPER, [*OVER, "cable.kinematics=planar", *FLAT, *extra])
    ax, i_ax = run(CableModel(cfg_ax), cfg_ax)
    pl, i_pl = run(PlanarModel(cfg_pl), cfg_pl)
    common = [k for k in ax if k in pl]
    assert len(common) >= 45
    for k in common:
        scale = max(np.abs(ax[k]).max(), 1e-30)
        assert np.abs(pl[k] - ax[k]).max() <= tol.HISTORY_RTOL * scale, k
    # the same Newton corrections; with slack elements switching, a residual that
    # differs at round-off met the tolerance one correction later once in 660
    slack_margin = 2 if extra else 0
    assert abs(i_pl.stats["iterations"] - i_ax.stats["iterations"]) <= slack_margin
    for s in ("a", "b", "upper"):
        assert np.abs(pl[f"spans/{s}/transverse_max"]).max() == 0.0


def test_planar_run_with_gravity_and_drag_closes_its_audit():
    cfg = config.load(PAPER, [*OVER, "cable.kinematics=planar"])
    out, integ = run(PlanarModel(cfg), cfg)
    assert out["spans/upper/sag"][0] > 0.1  # started from the sagged static state
    work = np.abs(integ.aud.work).sum()
    assert abs(integ.audit_residual()) <= tol.LOOP_AUDIT_FRACTION * work
    assert integ.aud.work[-2] < 0.0  # the cable's hydrodynamic drag takes energy out


def test_runs_that_touch_are_warned_of():
    """No contact between the runs is modelled.  At 200 N the upper run's lowest node lies
    below the lower run's highest (its static state, the positions themselves), and the
    run says so; at 3500 N (sag 0.12 m, 0.75 m between the runs) it stays quiet."""
    import warnings

    from fem.planar_static import static_equilibrium
    from studies.run import RunsTouchWarning
    from studies.run import run as run_study

    short = ["mesh.elements_per_span=8", "solver.t_end=0.05", "cable.kinematics=planar"]
    for T0, touch in ((200.0, True), (3500.0, False)):
        cfg = config.load(PAPER, [*short, f"cable.pretension={T0}", "cable.slack=true"])
        st = static_equilibrium(PlanarModel(cfg))
        lowest_upper = st.spans["upper"].y.min()
        highest_lower = max(st.spans["a"].y.max(), st.spans["b"].y.max())
        assert (lowest_upper <= highest_lower) == touch
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run_study(cfg)
        warned = [w for w in caught if issubclass(w.category, RunsTouchWarning)]
        assert bool(warned) == touch, [str(w.message) for w in caught]
