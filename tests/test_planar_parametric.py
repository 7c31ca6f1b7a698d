"""Issue 10, verification 6: parametric resonance under an end tension T0 (1 + eps cos
Omega t), and the harmonic body force that produces it (``force_amplitude``,
``force_frequency``; fem/planar_forcing.py).
"""

from __future__ import annotations

import math

import numpy as np
import planar_tolerances as tol
import pytest

from fem import config
from studies.exact import planar as ex
from studies.run import run
from studies.verification.planar_parametric import (
    PLANAR_PARAMETRIC,
    mathieu_history,
    monodromy_multiplier,
    parametric_config,
    parametric_run,
)

EPS = 0.1


# ---------------------------------------------------------------- the body force itself


def test_config_refuses_what_a_harmonic_force_cannot_do():
    base = config.load(PLANAR_PARAMETRIC)
    d = config.to_dict(base)
    cases = [
        ({"force_amplitude": 0.0, "force_frequency": 2.0}, "force_frequency"),
        ({"force_frequency": -1.0}, "force_frequency"),
    ]
    for change, key in cases:
        bad = {**d, "bodies": [d["bodies"][0], {**d["bodies"][1], **change}]}
        with pytest.raises(ValueError, match=key):
            config.from_dict(bad)
    bad = {**d, "bodies": [{**d["bodies"][0], "force_amplitude": 5.0}, d["bodies"][1]]}
    with pytest.raises(ValueError, match="force_amplitude.*anchor does not move"):
        config.from_dict(bad)
    axial = {**d, "cable": {**d["cable"], "kinematics": "axial"}}
    with pytest.raises(ValueError, match=r"bodies\[1\].force_amplitude.*planar"):
        config.from_dict(axial)


def test_harmonic_force_run_records_it_starts_in_equilibrium_and_closes_its_audit():
    """The run starts from the static state under the force at t = 0 (the straight span
    stretched by eps T0 L / EA), records force + amplitude cos(2 pi f t), and its energy
    audit (with the force's power) closes."""
    w1 = math.pi * math.sqrt(3500.0 / (970.0 * 2.27e-4)) / 40.0
    Om = 2 * w1
    T = 2 * math.pi / Om
    audit = "output.energy_audit=true"  # off in the example (see its comment)
    cfg = parametric_config(16, EPS, Om, T / 200, 20 * T, "output.every=1", audit)
    from fem.planar_model import PlanarModel

    model = PlanarModel(cfg)
    q0, _ = model.initial_state()
    assert q0[model.dof_names.index("B.x")] == pytest.approx(
        EPS * 3500.0 * 40.0 / cfg.cable.EA, rel=1e-12
    )
    res = run(cfg, model=model)
    t = res.time
    F = res.data["B/applied_force"]
    assert np.abs(F - 3500.0 * (1 + EPS * np.cos(Om * t))).max() <= 1e-9
    # the force's work goes in and out each period (its net is small): the scale is the
    # largest cumulative work it did
    work = np.abs(res.data["audit/work/applied_force"]).max()
    assert work > 0.1  # J: eps T0 times the end's quasi-static travel, ~0.35 J
    assert np.abs(res.data["audit/residual"]).max() <= tol.FORCED_AUDIT_FRACTION * work


# ------------------------------------------------------------------ the measurement


def test_monodromy_fit_recovers_floquet_multipliers():
    """The one-period map fitted to a Mathieu trajectory's strobes has the exact
    multipliers, inside the tongue (growth) and outside (|mu| = 1)."""
    w1 = 10.0
    for Om, growing in ((2 * w1, True), (2 * w1 * (1 + 0.4 * EPS), False)):
        T = 2 * math.pi / Om
        t = np.arange(0, 25) * T
        q = mathieu_history(w1, EPS, Om, 1e-3, 2e-3, t)
        # the rate from a second run at the strobes and half a step later
        dt = 1e-6
        qp = mathieu_history(w1, EPS, Om, 1e-3, 2e-3, np.sort(np.concatenate([t, t + dt])))
        dq = (qp[1::2] - qp[0::2]) / dt
        mu = monodromy_multiplier(q, dq / w1)
        exact = ex.mathieu_multiplier(w1, EPS, Om)
        assert mu == pytest.approx(exact, rel=1e-4)
        assert (mu > 1 + 1e-3) == growing


# ---------------------------------------------------------------- verification 6


@pytest.mark.parametrize("x", [-0.125, 0.0, 0.125])
def test_growth_inside_the_first_tongue(x):
    """Omega = 2 omega_1 (1 + x eps), |x| < 1/4: the first mode grows at the Floquet rate
    of Mathieu's equation (with the mesh's omega_1), and the tension at both ends is
    T0 (1 + eps cos(Omega t))."""
    r = parametric_run(32, x * EPS, eps=EPS, periods=30)
    assert r.inside
    assert r.growth_floquet_mesh > 0.0
    assert r.growth == pytest.approx(r.growth_floquet_mesh, rel=tol.PARAMETRIC_GROWTH_RTOL)
    assert r.growth_factor > math.exp(0.5 * r.growth_floquet * r.time[-1])
    assert r.modulation == pytest.approx(EPS, rel=tol.PARAMETRIC_MODULATION_RTOL)
    assert r.modulation_end == pytest.approx(EPS, rel=tol.PARAMETRIC_MODULATION_RTOL)
    assert r.history_error <= tol.PARAMETRIC_HISTORY_TOL


@pytest.mark.parametrize("x", [-0.375, 0.375])
def test_bounded_outside_the_first_tongue(x):
    """Omega = 2 omega_1 (1 + x eps), |x| > 1/4: |mu| = 1, the amplitude stays bounded and
    follows Mathieu's equation."""
    r = parametric_run(32, x * EPS, eps=EPS, periods=30)
    assert not r.inside
    assert abs(r.multiplier - 1.0) <= tol.PARAMETRIC_BOUNDED_MU
    assert r.history_error <= tol.PARAMETRIC_HISTORY_TOL
    # bounded by the Mathieu solution's own modulation from the same start
    A_ref = np.hypot(r.q1_mathieu, np.gradient(r.q1_mathieu, r.time) / r.omega1)
    assert r.growth_factor <= 1.05 * A_ref.max() / A_ref[0]
