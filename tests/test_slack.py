"""Tension-only cable: a span released from its pretension goes slack and pushes nothing.

The bar with a tip mass (data/examples/tip_mass.toml) is released by removing the tip
force that held the pretension (or by pushing the tip toward the anchor). A linear
Kelvin-Voigt bar then overshoots into compression; a tension-only cable goes slack
instead, and where the tip's element is slack the tip moves under its applied force
alone. The towing loop with a very low pretension goes slack in a span on its own.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cable_tolerances as tol
import numpy as np
import pytest

from fem import config
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
TIP_MASS = ROOT / "data" / "examples" / "tip_mass.toml"
PAPER = ROOT / "data" / "paper.toml"


def tip_cfg(force: float, slack: bool, n: int = 16) -> config.Config:
    # lumped mass: the tip's equation of motion is then (m + mu h / 2) a = F - N_last,
    # uncoupled from the interior accelerations, so it can be checked node by node
    cfg = config.load(
        TIP_MASS,
        [
            f"cable.slack={'true' if slack else 'false'}",
            'mesh.mass_matrix="lumped"',
            f"mesh.elements_per_span={n}",
            "solver.t_end=0.1",
            "cable.retardation_time=1e-4",
        ],
    )
    bodies = tuple(
        dataclasses.replace(b, force=force) if b.name == "tip" else b for b in cfg.bodies
    )
    return dataclasses.replace(cfg, bodies=bodies)


@pytest.mark.parametrize("force", [0.0, -1000.0])  # N: released; pushed toward the anchor
def test_released_bar_goes_slack_with_zero_force(force):
    cfg = tip_cfg(force, slack=True)
    res = run(cfg)
    T, S = res.data["spans/bar/tension"], res.data["spans/bar/slack"]
    assert T.shape == S.shape == (len(res.time), cfg.mesh.elements_per_span)
    assert S.any()  # slack occurs
    assert np.all(T[S == 1] == 0.0)  # exactly zero where slack
    assert np.all(T[S == 0] > 0.0)  # and taut elements pull
    assert T.min() >= 0.0  # never a compressive force
    assert res.data["spans/bar/slack_count"].max() == cfg.mesh.elements_per_span
    # where the tip's element is slack, the tip is a free body under its applied force
    h = cfg.spans[0].length / cfg.mesh.elements_per_span
    m_node = cfg.bodies[1].mass + 0.5 * cfg.cable.mu * h
    free = S[:, -1] == 1
    assert free.sum() > 10
    a = res.data["tip/acceleration"][free]
    np.testing.assert_allclose(a, force / m_node, rtol=0, atol=1e-6 * cfg.cable.pretension / m_node)
    # before anything goes slack the cable pulls the tip back: a < F / m
    assert res.data["tip/acceleration"][1] < force / m_node - 0.5 * cfg.cable.pretension / m_node
    # the energy audit closes through the slack transitions too
    E_scale = max(res.data["audit/energy/kinetic"].max(), 1.0)
    assert abs(res.data["audit/residual"][-1]) <= tol.AUDIT_FRACTION * E_scale


@pytest.mark.parametrize("force", [0.0, -1000.0])
def test_linear_bar_goes_into_compression_instead(force):
    cfg = tip_cfg(force, slack=False)
    res = run(cfg)
    T = res.data["spans/bar/tension"]
    # the release overshoots the unstrained state: compression of the order of T0
    assert T.min() < -0.5 * cfg.cable.pretension
    assert not res.data["spans/bar/slack"].any()


def test_slack_and_linear_agree_while_taut():
    """Tension-only changes nothing until the first element reaches zero tension."""
    cfg = tip_cfg(0.0, slack=True)
    slack = run(cfg)
    lin = run(tip_cfg(0.0, slack=False))
    T_lin = lin.data["spans/bar/tension"]
    first = int(np.argmax((T_lin <= 0.0).any(axis=1)))
    assert first > 5
    # identical up to the Newton tolerance (a trial iterate may differ, not the solution)
    static = cfg.cable.pretension * cfg.spans[0].length / cfg.cable.EA
    np.testing.assert_allclose(
        slack.data["tip/position"][:first],
        lin.data["tip/position"][:first],
        rtol=0,
        atol=1e-8 * static,
    )
    # and they part afterwards: the slack bar does not bounce back
    assert np.abs(slack.data["tip/position"] - lin.data["tip/position"]).max() > 0.1 * static


def test_towing_loop_low_pretension_goes_slack():
    """T0 = 100 N at V = 2 m/s: the drive's acceleration pulls out more than the
    tensioners hold, some span goes slack; tensions are never negative."""
    cfg = config.load(
        PAPER,
        [
            "mesh.elements_per_span=8",
            "cable.slack=true",
            "cable.pretension=100.0",
            "solver.t_end=2.0",
        ],
    )
    res = run(cfg)
    d = res.data
    any_slack = False
    for s in ("b", "a", "upper"):
        T, S = d[f"spans/{s}/tension"], d[f"spans/{s}/slack"]
        assert T.min() >= 0.0, s
        assert np.all(T[S == 1] == 0.0), s
        assert np.all(S[T == 0.0] == 1), s
        any_slack |= bool(S.any())
    assert any_slack
    assert abs(d["audit/residual"][-1]) <= tol.AUDIT_FRACTION * d["audit/input_work"][-1]
    # the same run without the tension-only law compresses that cable
    lin = run(dataclasses.replace(cfg, cable=dataclasses.replace(cfg.cable, slack=False)))
    assert min(lin.data[f"spans/{s}/tension"].min() for s in ("b", "a", "upper")) < 0.0


def test_summary_reports_when_and_where_slack_starts():
    # tip-mass bar pushed toward its anchor: it goes slack after the push has started;
    # the summary's first slack time and element agree with the per-element record
    from fem import config as cfg_mod
    from studies.run import run as run_one

    cfg = cfg_mod.load(
        "data/examples/tip_mass.toml",
        ["cable.slack=true", "solver.t_end=0.05", "output.every=1"],
    )
    cfg = dataclasses.replace(
        cfg,
        bodies=tuple(
            dataclasses.replace(b, force=-1000.0) if b.name == "tip" else b for b in cfg.bodies
        ),
    )
    res = run_one(cfg)
    s, slack, t = res.summary, res.data["spans/bar/slack"], res.time
    assert 0.0 < s["first_slack_time_bar"] < 0.05
    k = int(np.searchsorted(t, s["first_slack_time_bar"]))
    assert not slack[:k].any()  # nothing slack before
    assert slack[k, s["first_slack_element_bar"]] == 1
    # a run that never goes slack says so
    calm = run_one(cfg_mod.load("data/examples/tip_mass.toml", ["solver.t_end=0.01"])).summary
    assert "first_slack_time_bar" not in calm
