"""The lumped capstan element's exact stick (issue 25, docs/theory.md 3.9): while the arc
sticks its slip g is held, eliminated as a prescribed speed is, so a friction that never
slides is the no-slip model to round-off, and Coulomb's law holds at every step's end
(stick with |F| <= F_max, or slide with F = F_max sign(dg/dt))."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem import config
from studies.exact import capstan
from studies.run import run

# 4 elements per span: the contact lives at the wheel (as tests/test_traction.py)
SMALL = ["mesh.elements_per_span=4", 'output.fields="spans"']

# The channels that must not see a friction that never slides: the vehicle, the drive,
# every span's tensions
STATE_KEYS = (
    "vehicle/position",
    "vehicle/velocity",
    "W1/angle",
    "W1/rate",
    "W1/torque",
    "W1/carriage",
)
TENSION_KEYS = ("tension_start", "tension_end", "tension_mean", "tension_max", "tension_min")

# While g is held (g = dg/dt = d2g/dt2 = 0) every tangent map adds an exact zero to the
# no-slip model's and g's eliminated row and column add exact zeros to the solve: the
# recorded histories are the no-slip run's to the bit (measured: 0 in every channel, at 4
# and at 16 elements per span), so they are compared for equality.  The audit's residual
# differs: its sum now has a friction column (zero), which reorders the round-off of the
# running sum of the work terms; measured 2.8e-14 J of 167 J of input work at 4 elements
# per span over 0.5 s (1.7e-16 of it) and 9.1e-13 J of 648 J over the 6 s validation run
# (1.4e-15); the bound is 7 times the larger
AUDIT_RESIDUAL_RTOL = 1e-14

# The contact force recorded while sliding against F_max = 2 tanh(mu theta/2) (T_mean -
# m v^2) of the recorded tensions and speeds: the kernel's arithmetic on the same values
# (measured 0 on the validation case, 2.5e-16 on the ramp case), so round-off only
FMAX_RTOL = 1e-14
# Sticking, the reaction stays within F_max (measured: at most 0.984 of it on the ramp
# case); the factor allows only the round-off of the comparison
STICK_LIMIT_RTOL = 1e-12


def _pair(sets, t_end, every, mu):
    base = [*sets, f"solver.t_end={t_end}", f"output.every={every}"]
    ref = run(config.load("data/paper.toml", base))
    fr = run(config.load("data/paper.toml", [*base, f"drive.friction={mu}"]))
    return ref, fr


def _assert_no_slip_run(ref, fr):
    assert not fr.data["W1/traction/sliding"].any()
    for key in STATE_KEYS:
        np.testing.assert_array_equal(fr.data[key], ref.data[key], key)
    for span in ("a", "b", "upper"):
        for key in TENSION_KEYS:
            k = f"spans/{span}/{key}"
            np.testing.assert_array_equal(fr.data[k], ref.data[k], k)
    # the slip is held at zero throughout, and the friction does no work
    assert not fr.data["W1/traction/slip_velocity"].any()
    assert fr.audit.work["friction"] == 0.0
    work = ref.summary["audit_input_work"]
    diff = np.abs(fr.data["audit/residual"] - ref.data["audit/residual"]).max()
    assert diff <= AUDIT_RESIDUAL_RTOL * work, (diff, work)


def test_large_friction_is_the_no_slip_model_to_round_off():
    """mu = 1e3 (limit exp(1e3 pi)): the arc never slides, and the run is the no-slip
    model's (the penalty stick it replaced differed by 7e-4 of the vehicle's speed)."""
    ref, fr = _pair(SMALL, 0.5, 10, 1000.0)
    _assert_no_slip_run(ref, fr)


@pytest.mark.slow
def test_validation_case_at_mu_06_sticks_and_is_the_no_slip_run():
    """The validation case (16 elements per span, 6 s) at the paper's mu = 0.6: the tension
    ratio stays at 2.16 of the limit's 6.59, the arc never slides, and every recorded history
    is the no-slip run's (docs/traction.md)."""
    ref, fr = _pair([], 6.0, 10, 0.6)
    assert fr.data["W1/traction/tension_ratio"].max() < capstan.capstan_limit(0.6, math.pi)
    _assert_no_slip_run(ref, fr)


def _f_max(cfg, d, mu):
    """F_max of the recorded tensions and material speed (studies.exact.capstan's form)."""
    r = cfg.towing_wheel.radius
    v = r * d["W1/rate"] + d["W1/traction/slip_velocity"]
    t_mean = 0.5 * (d["spans/a/tension_end"] + d["spans/upper/tension_start"])
    return 2.0 * math.tanh(0.5 * mu * math.pi) * (t_mean - cfg.cable.mu * v**2)


def test_gross_slip_starts_where_the_no_slip_ratio_reaches_the_limit():
    """The validation case at mu = 0.15 (limit exp(0.15 pi) = 1.602): the arc sticks, exactly
    the no-slip run, until the step where the no-slip model's tension ratio first reaches
    the limit (docs/traction.md: 0.651 s), then slides with F = F_max, against the drive."""
    mu = 0.15
    ref, fr = _pair([], 0.8, 1, mu)
    d = fr.data
    sliding = d["W1/traction/sliding"] > 0.0
    onset = int(np.argmax(sliding))
    assert sliding.any()
    # the no-slip model's ratio, tight (span a at W1) over slack (the upper span)
    cfg = config.load("data/paper.toml")
    v = cfg.towing_wheel.radius * ref.data["W1/rate"]
    m_v2 = cfg.cable.mu * v**2
    ratio = (ref.data["spans/a/tension_end"] - m_v2) / (
        ref.data["spans/upper/tension_start"] - m_v2
    )
    crossing = int(np.argmax(ratio >= capstan.capstan_limit(mu, math.pi)))
    assert onset == crossing, (fr.time[onset], ref.time[crossing])
    # before it, the no-slip run to the bit
    before = slice(0, onset)
    np.testing.assert_array_equal(
        d["vehicle/velocity"][before], ref.data["vehicle/velocity"][before]
    )
    # sliding: the force at its limit, pushing the material forward (F < 0) as it slips back
    # (dg/dt < 0), so that F dg/dt = F_max |dg/dt| is dissipated
    F = d["W1/traction/contact_force"][sliding]
    np.testing.assert_allclose(-F, _f_max(cfg, d, mu)[sliding], rtol=FMAX_RTOL)
    assert (d["W1/traction/slip_velocity"][sliding] < 0.0).all()
    assert (d["W1/traction/friction_power"][sliding] > 0.0).all()


def test_coulombs_law_holds_at_every_step_through_transitions():
    """Ramp up and down at mu = 0.1 (tests/test_traction.py's audit case): at every step's
    end either the slip is held (rate zero) with |F| <= F_max, or it slides with F = F_max
    in the direction of the slip rate; each transition is taken within its step (the
    record of every step shows a consistent set), and the audit closes."""
    mu = 0.1
    cfg = config.load(
        "data/paper.toml",
        [*SMALL, "solver.t_end=1.3", "output.every=1", "load.ramp_time=0.5",
         "load.hold_time=0.2", f"drive.friction={mu}"],
    )  # fmt: skip
    r = run(cfg)
    d = r.data
    sliding = d["W1/traction/sliding"] > 0.0
    assert int(np.count_nonzero(np.diff(sliding.astype(int)))) >= 3
    F, rate = d["W1/traction/contact_force"], d["W1/traction/slip_velocity"]
    fm = _f_max(cfg, d, mu)
    stick = ~sliding
    assert not rate[stick].any()
    assert (np.abs(F[stick]) <= fm[stick] * (1.0 + STICK_LIMIT_RTOL)).all()
    np.testing.assert_allclose(np.abs(F[sliding]), fm[sliding], rtol=FMAX_RTOL)
    assert (F[sliding] * rate[sliding] > 0.0).all()
    assert r.summary["audit_passed"]


# The shaper's modes of the loop linearised at the cruise (fem.linearise) with the slip held
# against those without friction: the held slip is a DOF of its own, decoupled, so only the
# eigen-solver's round-off differs (a state matrix one DOF larger); measured 6.2e-13 relative
# (the penalty stick's spring moved them by 2.3 %)
MODES_RTOL = 1e-11


def test_shaper_modes_of_a_sticking_loop_are_the_no_slip_ones():
    """drive.shaper's automatic modes come from the model's own eigen-analysis at the cruise
    (docs/control.md): with mu = 0.6 the arc sticks there and the modes are the no-slip
    loop's (the held slip is left out of the rigid motion, fem.linearise.rigid_velocity)."""
    from fem.cable_model import CableModel
    from fem.linearise import shaping_modes

    base = [*SMALL, "load.ramp_time=2.8", "solver.t_end=7.6"]
    ref = shaping_modes(config.load("data/paper.toml", base), CableModel, 3)
    fr = shaping_modes(config.load("data/paper.toml", [*base, "drive.friction=0.6"]), CableModel, 3)
    np.testing.assert_allclose(np.array(fr), np.array(ref), rtol=MODES_RTOL)
