"""The four verifications of the drive's control (issue 12; docs/verification.md, problems
6-9), each against a closed form of studies.exact.control or the linearised loop.  Small
versions of studies/verification/control.py; the study runs the full ones.
"""

from __future__ import annotations

import control_tolerances as tol
import h5py
import numpy as np
import pytest
from xarray_check import open_tree

from studies.verification import control as vc


@pytest.fixture(scope="module")
def shaping():
    return vc.shaping_sensitivity(("zv", "zvd"), (0.85, 1.0, 1.15), dt=2e-3, window=2.5)


@pytest.fixture(scope="module")
def critical():
    return vc.critical_gain_check("paper", ratio=1.0, factors=(0.9, 1.1), t_end=3.0)


@pytest.fixture(scope="module")
def step():
    return vc.rigid_pi_step("paper", zeta=0.5, wn=2.0, t_end=5.0)


@pytest.fixture(scope="module")
def wind():
    return vc.windup("paper", fractions=(0.8, 0.5), options=("none", "clamping"), t_end=8.0)


def test_shaper_residual_vibration_follows_the_closed_form_sensitivity(shaping):
    """Problem 6: a drum hauls a vehicle through one lightly damped mode (1.02 Hz, damping
    0.02, from the model's eigen-analysis); the residual vibration after ZV- and ZVD-shaped
    moves, relative to the unshaped move, against the shapers' sensitivity curves as the
    design frequency is off the mode's by -15 %, 0 and +15 %."""
    results = shaping
    for r in results:
        assert r.frequency == pytest.approx(1.025, abs=0.01) and r.damping < 0.05
        np.testing.assert_allclose(r.measured, r.closed, rtol=0, atol=tol.SHAPING_ATOL)
        # the curve is what is tested: near the design frequency and off it
        assert r.closed[1] < 1e-12 and r.closed[0] > 0.04 and r.closed[2] > 0.04
    zv, zvd = results
    # ZVD is the more robust: less residual at the same frequency error
    assert np.all(zvd.measured[[0, 2]] < zv.measured[[0, 2]] / 3)


def test_critical_gain_of_noncollocated_feedback_and_growth_rates(critical):
    """Problem 7: the linearised sampled loop predicts the gain at which PI feedback on the
    vehicle speed destabilises the loop (the 3.5 Hz mode of the wheels, not the 0.62 Hz
    carriage mode: that one stays damped); at 0.9 and 1.1 times it the simulated loop
    decays and grows at the eigenvalues' real parts."""
    r = critical
    assert r.frequency == pytest.approx(3.45, abs=0.1)
    assert r.kp_critical == pytest.approx(r.kp_critical_continuous, rel=tol.SAMPLED_CONTINUOUS_RTOL)
    assert r.predicted[0] < 0.0 < r.predicted[1]
    assert r.measured[0] < 0.0 < r.measured[1]
    np.testing.assert_allclose(r.measured, r.predicted, rtol=tol.GROWTH_RTOL)
    np.testing.assert_allclose(r.measured_imag, r.predicted_imag, rtol=tol.GROWTH_RTOL)


def test_rigid_loop_pi_step_is_the_second_order_closed_form(step):
    """Problem 8: rigid cable and carriages, no drag: M_eff r v' = kp e + ki int e, whose
    step response has overshoot exp(-z acos(2 z^2 - 1) / sqrt(1 - z^2)) (the zero of the PI
    adds to the plain second order's) and a settling time from the closed form."""
    r = step
    assert r.overshoot == pytest.approx(r.overshoot_exact, rel=tol.STEP_RTOL)
    assert r.peak_time == pytest.approx(r.peak_time_exact, rel=tol.STEP_RTOL)
    assert r.settling_time == pytest.approx(r.settling_time_exact, rel=tol.STEP_RTOL)
    assert np.abs(r.response - r.exact).max() < tol.STEP_RESPONSE_ATOL
    # the closed form is not the plain second order's 16.3 %
    assert r.overshoot_exact == pytest.approx(0.2984, abs=1e-4)


def test_anti_windup_bounds_the_overshoot_after_a_torque_limited_ramp(wind):
    """Problem 9: the rigid loop on the 2 s ramp, torque limited to 80 % and 50 % of the
    feed-forward's peak.  With clamping the overshoot is at most the closed-form overshoot
    of the PI loop times the speed deficit when the limit lets go (the integrator held at
    0 through the saturation); without anti-windup the integrator unwinds the whole
    deficit, int e dt -> 0, and the overshoot exceeds that bound and grows with the
    saturation."""
    r = wind
    clamp = r.overshoot["clamping"]
    bound = r.bound_factor * r.deficit["clamping"]
    assert np.all(r.deficit["clamping"] > 0.05)  # the limit did bite
    assert np.all(clamp <= bound * (1 + tol.WINDUP_BOUND_RTOL))
    assert np.all(clamp >= bound * (1 - tol.WINDUP_BOUND_RTOL))  # and the bound is tight
    none = r.overshoot["none"]
    assert np.all(none > 2 * bound)
    assert none[1] > 3 * none[0]  # more saturation, much more overshoot
    unwound = np.abs(r.error_integral["none"]) / r.deficit_area["none"]
    assert np.all(unwound < tol.WINDUP_UNWIND_RTOL)
    # clamping does not recover the lost distance: that is the price of the bound
    assert np.all(r.error_integral["clamping"] > 0.5 * r.deficit_area["clamping"])


def test_verification_study_writes_and_plots_problems_6_to_9(
    tmp_path, shaping, critical, step, wind
):
    """The study's share of problems 6-9: table rows, HDF5 group, figure (drawn from the file)."""
    from studies import verification as ver

    res = vc.ControlResults(shaping, [critical], step, wind)
    rows = vc.control_rows(res, ver.Row)
    problems = {r.problem for r in rows}
    assert problems == {"6 shaping", "7 critical gain", "8 rigid PI", "9 anti-windup"}
    assert all(np.isfinite(r.ours) and np.isfinite(r.error) for r in rows)
    assert "7 critical gain" in ver.markdown_table(rows)
    out = tmp_path / "v.h5"
    with h5py.File(out, "w") as f:
        vc.write_control(f, res)
    with h5py.File(out, "r") as f:
        assert f["control/critical/paper/predicted"].attrs["units"] == "1/s"
        assert f["control/shaping/zv/measured"].shape == (3,)
        figs = vc.plot_control(f, tmp_path)
    assert all(p.is_file() and p.stat().st_size > 0 for p in figs)
    # the group opens in xarray on named axes (modal_amplitude and the windup speeds had
    # their time axis named and their run axis not: h5netcdf refused the whole file)
    tree = open_tree(out, root=False)  # the group only: the study's file has the root
    amp = tree["control/critical/paper"]["modal_amplitude"]
    assert amp.dims == ("factors", "time")
    np.testing.assert_array_equal(amp["factors"].values, critical.factors)
    for opt in wind.speeds:
        assert tree[f"control/windup/{opt}"]["speed"].dims == ("fractions", "time")


def test_control_study_writes_tables_and_figures(tmp_path):
    """python -m studies.control on a small config (the 8-DOF model, one speed): every
    part runs through the sweep executor, lands in the file and is plotted from it."""
    from studies import control as sc

    out = tmp_path / "control.h5"
    cc = sc.ControlConfig.quick(
        out=str(out),
        progress=False,
        workers=1,
        speeds=(2.0,),
        strategies=("feedforward", "pi_vehicle", "zv3", "zv3_limited"),
        tradeoff_strategies=("feedforward", "zv3"),
        ramp_times=(2.0, 2.8),
        robustness=("stiffness -20 %",),
        gain_kp=(2000.0, 4000.0),
        gain_ki=(1000.0,),
        travel_points_fe=2,
        check_speeds=(2.0,),
    )
    res = sc.run(cc)
    ff = res.strategies[("feedforward", 2.0)]
    assert ff["status"] == "ok"
    # today's ripple (docs/validation.md: 1.987 .. 2.050 m/s)
    assert ff["ripple_abs"] == pytest.approx(0.0629, abs=5e-4)
    # the ZV shaper of three modes at 2.8 s meets the nominal targets; at 2 s it does not
    assert sc._meets(res, res.tradeoff[("zv3", 2.8)])
    assert not sc._meets(res, res.tradeoff[("zv3", 2.0)])
    assert res.robust_ramp == 2.8 and ("zv3 @ 2.8 s", "stiffness -20 %") in res.robustness
    # issue 24: the shaper's 1798 N m capped at the torque target, and the time it was held
    lim = res.strategies[("zv3_limited", 2.0)]
    assert lim["peak_torque"] <= sc.TORQUE_LIMIT < res.strategies[("zv3", 2.0)]["peak_torque"]
    assert lim["saturated_time"] > 0.0 == res.strategies[("zv3", 2.0)]["saturated_time"]
    # the gain map: at the cruise position the linearised loop is unstable at kp = 4000
    # only (critical ~3600); over the travel (issue 24: least critical kp 1080) at both
    assert res.growth_cruise[0, 0] < 0.0 < res.growth_cruise[1, 0]
    assert np.all(res.gain_growth > 0.0)
    with h5py.File(out, "r") as f:
        assert f["strategies/ripple"].shape == (4, 1)
        assert f["tradeoff/peak_torque"].attrs["units"] == "N m"
        assert f["gain_map/growth_fine"].ndim == 2
        assert "zv3 @ 2.8 s" in [n.decode() for n in f["targets/strategy"][()]]
    # issue 23: it opens in xarray without a warning, every axis named (it had 15
    # phony_dim_*), the strategies a coordinate of their tables
    tree = open_tree(out)
    ripple = tree["strategies"]["ripple"]
    assert ripple.dims == ("strategy", "speed")
    assert float(ripple.sel(strategy="feedforward", speed=2.0)) == ff["ripple"]
    assert tree["tradeoff"]["peak_torque"].dims == ("strategy", "ramp_time")
    assert tree["gain_map"]["growth_fine"].dims == ("kp_fine", "ki_fine")
    assert tree["strategies/histories/zv3"]["vehicle_speed"].dims == ("time",)
    # issue 24: the loop along the travel (both models) and the fixed design's checks
    assert tree["travel/paper"]["critical_kp"].dims == ("position",)
    assert tree["travel/fe"]["position"].size == 2
    assert tree["design"]["ripple"].dims == ("design", "speed", "quarter")
    assert tree["gain_map"]["worst_position"].dims == ("kp", "ki")
    text = sc.tables(out)
    assert "Targets at 2 m/s" in text and "Gain map" in text
    assert "along the travel, 8-DOF model" in text and "Fixed PI: kp = " in text
    # issue 24: the schedule beside the fixed design, one of them recommended
    assert "Scheduled PI: kp from" in text and "**Recommended: the " in text
    assert res.recommendation in ("fixed", "schedule")
    assert res.schedule.margin >= cc.design_margin
    assert np.all(res.schedule.kp >= res.design[0])  # nowhere weaker than the fixed design
    assert tree["design"]["schedule_kp"].dims == ("schedule_point",)
    assert list(tree["design"]["design"].values) == ["fixed", "schedule", "today"]
    figs = sc.plot(out)
    assert len(figs) == 5 and all(p.stat().st_size > 0 for p in figs)
