"""Fast versions of the verification study (studies/verification/, docs/verification.md).

Each test calls the study's own functions on a small case and checks the continuum model
against an exact solution: the tension step of a velocity step at a pulley (d'Alembert,
and the Airy shape of the dispersed front), the lowest frequency of a vehicle between two
held spans, the release of a tip-mass bar (modal series), the temporal order of HHT-alpha
and its spectral radius.  The exact solutions come from studies.exact.  The whole file runs
in about 6 s on 2 cores (the default selection).
"""

from __future__ import annotations

import dataclasses
import math

import h5py
import numpy as np
import pytest
from xarray_check import open_tree

from studies import verification as ver
from studies.exact import axial, hht

# --------------------------------------------------------------------- tolerances
# Every tolerance of this file, with the reason for its size.

# Step height (plateau mean over 0.1 L .. 0.5 L): the undamped scheme leaves dispersive
# oscillations behind the front whose mean over a finite band is biased by ~1e-3 of the
# step at 128 elements (measured 6.8e-4; 3e-5 at 1024).
STEP_RTOL = 1e-2

# Arrival time at L/2 against d'Alembert's x / c: the discrete front is an Airy integral
# of width s = (3 a x h^2)^(1/3) (a = 1/24 + C^2/12 for a lumped mass and the trapezoidal
# rule), crossing half the step |z*| s / c = 0.41 s / c late; the bound is 1.25 times that
# plus one step (the crossing is interpolated between recorded steps). Tied to h and dt.
ARRIVAL_FRONT_FACTOR = 1.25

# Measured delay against the Airy prediction: the next dispersion term, O((k h)^4), and the
# finite distance from the source leave 1.1 % at 128 elements, 0.8 % at 256 (0.3 % at 1024).
AIRY_DELAY_RTOL = 0.03

# L1 error of the tension profile within +/- 4 front widths against the Airy model's own
# (both as element averages): 0.3 % at 128 elements, 0.02 % at 256.
AIRY_L1_RTOL = 0.01

# Observed order of the arrival delay in h at fixed Courant number: the Airy width scales as
# h^(2/3) (measured 0.66 over 64..256 elements).
FRONT_ORDER = 2.0 / 3.0
FRONT_ORDER_TOL = 0.1

# Lowest frequency of the vehicle between spans at 32 elements per span (lumped mass) against
# the root of M w^2 = EA k (cot k L1 + cot k L2): the O(h^2) lumping error is ~1.5e-4 at 2
# elements per span, so 5.9e-7 at 32 (measured, all positions); the bound leaves 1.7x.
VEHICLE_RTOL = 1e-6

# Observed order of that error over 4..32 elements per span (measured 2.0000 +/- 1e-4).
ORDER_2 = 2.0
ORDER_TOL = 0.2

# (f0 / f - 1) / (mu L / M) -> 1/6 as mu L / M -> 0: the next term is O(mu L / M), 3.4e-5
# relative at mu L / M = 1e-4 (exact root, measured); the FE value adds its h^2 error
# divided by mu L / (6 M) (1.3e-4 at 64 elements per span).
MASS_LIMIT_RTOL = 1e-3

# Modal series of the tip-mass bar: orthogonality of 12 modes with the tip mass by 200-point
# Gauss quadrature (round-off, measured 9e-15); the two forms of the projection (a
# cancellation of two O(1/beta) terms leaves 5e-10 at mode 12); the sum of 400 modal static
# terms against F L / EA (truncation n^-3 summed: 2e-11).
SERIES_ORTHOGONALITY_ATOL = 1e-12
SERIES_PROJECTION_RTOL = 1e-8
SERIES_INITIAL_ATOL = 1e-9

# Tip displacement (rms over 0.05 s, relative to T0 L / EA) of an HHT run at 16 elements,
# dt = 5e-5 s, against the series: O(h^2) with a lumped mass (measured 4.2e-4) plus the
# time-step error (~1e-5 at this dt); the bound leaves 1.5x.
TIP_RMS_16 = 6e-4

# Spectral radius fitted to a modal trajectory against the closed-form amplification matrix
# at the same w dt: the trajectory carries the Newton tolerance 1e-8; measured <= 1.6e-9 for
# 16 elements and alpha in [-1/3, 0] (near alpha = -1/3 the principal roots coalesce and
# amplify the fit error: 2e-6 at 64 elements, w dt = 1e4).
RADIUS_RTOL = 1e-6

# The closed-form radius at w dt = 1e6 against (1 + alpha)/(1 - alpha): approaches as
# (w dt)^-2 for alpha > -1/3 (round-off level here), as (w dt)^(-2/3) = 1e-4 at -1/3.
RHO_INF_RTOL = 1e-8
RHO_INF_RTOL_TRIPLE = 1e-3


# --------------------------------------------------------------------- 1. wave transit


@pytest.fixture(scope="module")
def wave128() -> ver.WaveRun:
    return ver.wave_transit(128, 0.5)


def test_airy_reference_values():
    """z* solves int_z^inf Ai = 1/2; at the exact front (z = 0) the Airy integral is 1/3."""
    assert axial.airy_tail(0.0) == pytest.approx(1.0 / 3.0, rel=1e-14)
    # behind the front it oscillates about 1 with amplitude |z|^(-3/4) / sqrt(pi)
    for z in (-10.0, -40.0):
        assert abs(axial.airy_tail(z) - 1.0) <= 1.05 * abs(z) ** -0.75 / math.sqrt(math.pi)
    # against adaptive quadrature of Ai itself (an independent route), both sides of the front
    from scipy.integrate import quad
    from scipy.special import airy

    for z in (-7.3, -0.5, 2.0, 8.0):
        ref = quad(lambda x: airy(x)[0], z, 25.0, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
        assert axial.airy_tail(z) == pytest.approx(ref, rel=1e-11, abs=1e-15)
    # the half height, and the arrays the front model passes
    assert axial.airy_tail(-0.40960295693) == pytest.approx(0.5, abs=1e-10)
    zs = np.array([[-1.0, 0.0], [1.0, 8.0]])
    assert axial.airy_tail(zs) == pytest.approx(np.vectorize(axial.airy_tail)(zs), rel=1e-14)
    # trapezoidal rule: omega_num / omega = 1 - (omega dt)^2 / 12; HHT lags more
    assert hht.phase_coefficient(0.0) == pytest.approx(1.0 / 12.0, rel=1e-4)
    assert 1.0 / 12.0 < hht.phase_coefficient(-0.05) < hht.phase_coefficient(-0.3) < 0.2


def test_wave_step_height_and_sign(wave128):
    """Hauling in (wrap -1) raises the tension by rho A c dV; paying out lowers it."""
    cfg = ver.wave_config(128, 0.5)
    c = math.sqrt(cfg.cable.youngs_modulus / cfg.cable.density)
    assert ver.wave_step_height(cfg) == pytest.approx(cfg.cable.mu * c * 0.1, rel=1e-14)
    assert wave128.plateau == pytest.approx(wave128.step_exact, rel=STEP_RTOL)
    out = ver.wave_transit(128, 0.5, wrap=+1)
    assert out.step_exact == pytest.approx(-wave128.step_exact, rel=1e-14)
    assert out.plateau == pytest.approx(out.step_exact, rel=STEP_RTOL)


def test_wave_arrival_time(wave128):
    r = wave128
    x = 0.5 * r.length
    a = axial.front_dispersion("lumped", r.courant)
    width = axial.front_width(r.h, x / r.c, r.c, a)  # at the time the front reaches x
    tol = ARRIVAL_FRONT_FACTOR * 0.41 * width / r.c + r.dt
    assert abs(r.arrival_mid - x / r.c) <= tol
    assert r.delay > 0.0  # lumped mass and trapezoidal rule: short waves lag
    assert r.delay == pytest.approx(r.delay_predicted, rel=AIRY_DELAY_RTOL)
    assert r.l1_front == pytest.approx(r.l1_front_airy, rel=AIRY_L1_RTOL)
    # nothing ahead of the front: the tension there is T0 to a few ulps of the step's front
    ahead = r.x > r.c * r.t_end + 12.0 * width
    assert np.all(np.abs(r.profile[ahead]) < 1e-3 * abs(r.step_exact))


def test_wave_front_converges_as_h_to_two_thirds(wave128):
    runs = [ver.wave_transit(64, 0.5), wave128, ver.wave_transit(256, 0.5)]
    h = [r.h for r in runs]
    p = ver.fitted_order(h, [r.delay for r in runs])
    assert abs(p - FRONT_ORDER) <= FRONT_ORDER_TOL, p
    assert abs(ver.fitted_order(h, [r.l1_front for r in runs]) - FRONT_ORDER) <= FRONT_ORDER_TOL
    for r in runs:
        assert r.delay == pytest.approx(r.delay_predicted, rel=AIRY_DELAY_RTOL)


def test_hht_front_follows_its_own_dispersion():
    """With alpha = -0.05 the phase lag of HHT's principal root sets the Airy width (its
    dissipation smooths the front symmetrically and barely moves the half-height point)."""
    r = ver.wave_transit(128, 0.5, alpha=-0.05)
    assert r.delay == pytest.approx(r.delay_predicted, rel=AIRY_DELAY_RTOL)
    assert r.plateau == pytest.approx(r.step_exact, rel=STEP_RTOL)


def test_consistent_mass_front_leads():
    """A consistent mass disperses the other way (omega = c k (1 + (k h)^2/24)): at C = 0.5
    the net coefficient is -1/48 and the half-height arrives early."""
    assert axial.front_dispersion("consistent", 0.5) == pytest.approx(-1.0 / 48.0, rel=1e-4)
    r = ver.wave_transit(128, 0.5, mass_matrix="consistent")
    assert r.delay < 0.0 and r.delay_predicted < 0.0


# ------------------------------------------------------------ 2. vehicle between spans


def test_vehicle_frequency_converges_to_the_cable_mass_exact():
    v = ver.vehicle_frequencies((0.1, 0.5, 0.8), (4, 8, 16, 32))
    assert np.all(np.abs(v.errors[:, -1]) <= VEHICLE_RTOL), v.errors
    assert np.all(np.abs(v.orders - ORDER_2) <= ORDER_TOL), v.orders
    assert np.all(v.errors < 0.0)  # lumped mass: below the exact frequency


def test_vehicle_exact_is_bracketed_by_lumped_and_consistent_meshes():
    """An independent check of the transcendental root: the consistent mass (Rayleigh quotient,
    an upper bound) and the lumped mass converge to it from opposite sides."""
    from fem.cable_model import CableModel

    EA, mu, M, L = ver._props(ver.vehicle_config(0.5, 2))
    f = axial.vehicle_frequency_exact(EA, mu, M, 0.3 * L, 0.7 * L)
    lo = CableModel(ver.vehicle_config(0.3, 64, mass_matrix="lumped")).natural_frequencies(k=1)[0]
    hi = CableModel(ver.vehicle_config(0.3, 64, mass_matrix="consistent")).natural_frequencies(k=1)[
        0
    ]
    assert lo < f < hi
    # the symmetric case reduces to M w^2 = 2 EA k cot(k L / 2)
    fs = axial.vehicle_frequency_exact(EA, mu, M, 0.5 * L, 0.5 * L)
    k = 2 * math.pi * fs / math.sqrt(EA / mu)
    assert M * (2 * math.pi * fs) ** 2 == pytest.approx(2 * EA * k / math.tan(k * L / 2), rel=1e-12)


def test_massless_formula_is_the_limit():
    ml = ver.vehicle_mass_limit((1e-4, 1e-3, 1e-2), elements=64)
    assert ml.coefficient[0] == pytest.approx(1.0 / 6.0, rel=MASS_LIMIT_RTOL)
    assert ml.coefficient_ours[0] == pytest.approx(1.0 / 6.0, rel=MASS_LIMIT_RTOL)
    # the correction to 1/6 is itself O(mu L / M)
    assert abs(ver.fitted_order(ml.ratios, ml.coefficient - 1.0 / 6.0) - 1.0) <= ORDER_TOL


# ------------------------------------------------------------------ 3. tip-mass bar


def test_tip_mass_series_self_check():
    checks = ver.tip_mass_bar(ver.tip_release_config(8, 1e-4, 0.01)).self_check()
    assert checks["orthogonality"] <= SERIES_ORTHOGONALITY_ATOL
    assert checks["projection"] <= SERIES_PROJECTION_RTOL
    assert checks["initial_tip"] <= SERIES_INITIAL_ATOL


def test_tip_release_against_modal_series():
    t = ver.tip_release((8, 16), (4, 8, 16, 32), dt=5e-5, t_end=0.05)
    assert t.error[-1] <= TIP_RMS_16, t.error
    assert np.all(np.diff(t.error) < 0.0)
    assert abs(t.order_semi - ORDER_2) <= ORDER_TOL, t.error_semi
    # the HHT run and the exact-in-time solution of the same mesh differ by the dt error only
    assert t.error[-1] == pytest.approx(t.error_semi[2], rel=0.1)


# ------------------------------------------------------------------ 4. temporal order


@pytest.mark.parametrize("alpha", [0.0, -0.1])
def test_temporal_order_tip_mass(alpha):
    o = ver.tip_temporal_order(alpha, (2e-4, 1e-4, 5e-5), elements=16, t_end=0.05)
    assert abs(o.order - ORDER_2) <= ORDER_TOL, o.error


def test_temporal_order_towing_loop_richardson():
    o = ver.loop_temporal_order(-0.1, (4e-3, 2e-3, 1e-3, 5e-4), elements=8, t_end=0.5)
    assert abs(o.order - ORDER_2) <= ORDER_TOL, o.differences


def test_loop_order_needs_halving_steps():
    with pytest.raises(ValueError, match="dts"):
        ver.loop_temporal_order(0.0, (4e-3, 1e-3, 5e-4))


# ------------------------------------------------------------- 5. algorithmic damping


def test_closed_form_radius_limits():
    for alpha in (0.0, -0.05, -0.1, -0.2, -0.3):
        rho = hht.spectral_radius(alpha, 1e6)[0]
        assert rho == pytest.approx(hht.spectral_radius_infinity(alpha), rel=RHO_INF_RTOL)
    assert hht.spectral_radius(-1 / 3, 1e6)[0] == pytest.approx(0.5, rel=RHO_INF_RTOL_TRIPLE)
    # trapezoidal rule: no damping at any w dt
    assert np.allclose(hht.spectral_radius(0.0, np.logspace(-2, 4, 13)), 1.0, rtol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, -0.1, -0.3, -1.0 / 3.0])
def test_string_modes_follow_hht_spectral_radius(alpha):
    d = ver.string_damping(alpha, (1e-2, 0.5), elements=16)
    assert np.all(np.abs(d.measured / d.closed - 1.0) <= RADIUS_RTOL)
    W, rho = d.top
    assert W > 1e3  # the highest mode is far in the stiff limit
    # damping grows with alpha: the highest mode keeps (1+alpha)/(1-alpha) per step, to
    # the closed form's approach to its limit at this w dt
    assert rho == pytest.approx(d.rho_inf, rel=1e-2)
    low = d.measured[np.argmin(d.omega_dt)]  # lowest mode, w dt ~ 4
    assert low >= rho - 1e-9  # (fit noise: the radii are fitted to 1e-9 here)


# ------------------------------------------------------------------ the study itself


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The study on small cases, run once: (file, results)."""
    out = tmp_path_factory.mktemp("verification") / "v.h5"
    vc = ver.VerificationConfig.quick(
        out=str(out),
        progress=False,
        wave_meshes=(32, 64),
        wave_courants=(0.5,),
        wave_courant_mesh=64,
        vehicle_positions=(0.5,),
        vehicle_meshes=(2, 4),
        vehicle_mass_ratios=(1e-3, 1e-2),
        tip_meshes=(4, 8),
        tip_modal_meshes=(4, 8),
        tip_dt=2e-4,
        tip_t_end=0.01,
        order_alphas=(0.0,),
        tip_order_dts=(2e-4, 1e-4),
        loop_dts=(4e-3, 2e-3, 1e-3),
        loop_t_end=0.1,
        damping_alphas=(-0.1,),
        damping_mesh=8,
        control=False,  # problems 6-9: tests/test_control.py writes and plots their share
        planar=None,  # tests/test_planar_verification_study.py
    )
    return out, ver.run(vc)


def test_study_writes_a_readable_file_and_figures(study):
    out, res = study
    assert res.rows and all(np.isfinite(r.ours) for r in res.rows)
    with h5py.File(out, "r") as f:
        for g in ("wave", "vehicle", "tip_release", "temporal_order", "damping", "table"):
            assert g in f
        assert f["vehicle/exact"].attrs["units"] == "Hz"
        assert "config" in f["wave/mesh/N0064_C0.5"].attrs
        assert len(f["table/quantity"]) == len(res.rows)
    figs = ver.plot(out)
    assert all(p.is_file() and p.stat().st_size > 0 for p in figs)
    assert "order (expected)" in ver.table(res.rows)

    # the table survives the file, exactly (repr: a NaN order compares equal to NaN)
    def cells(rows):
        return [
            [x if isinstance(x, str | bool) else repr(float(x)) for x in dataclasses.astuple(r)]
            for r in rows
        ]

    assert cells(ver.read_table(out)) == cells(res.rows)


def test_study_file_opens_in_xarray_on_named_axes(study):
    out, res = study
    tree = open_tree(out)
    ours = tree["vehicle"]["ours"]  # (position, mesh), labelled by their values
    assert ours.dims == ("positions", "elements_per_span") and ours.attrs["units"] == "Hz"
    np.testing.assert_array_equal(ours["elements_per_span"], res.vehicle.meshes)
    np.testing.assert_array_equal(ours.sel(positions=0.5).values, res.vehicle.ours[0])
    wave = tree["wave/mesh/N0064_C0.5"]
    assert wave["history"].dims == ("time", "stations") and wave["profile"].dims == ("x",)
    tip = tree["tip_release/lumped"]
    np.testing.assert_array_equal(tip["ours"].sel(elements=8).values, res.tips[0].ours[-1])
    loop = tree[f"temporal_order/towing_loop_alpha{res.orders[-1].alpha:g}"]
    np.testing.assert_array_equal(loop["differences"].values, res.orders[-1].differences)
    assert tree["table"]["quantity"].sizes["row"] == len(res.rows)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="wave_courant"):
        ver.VerificationConfig(wave_courant=0.0)
    with pytest.raises(ValueError, match="vehicle_positions"):
        ver.VerificationConfig(vehicle_positions=(0.0, 0.5))


@pytest.mark.slow
def test_quick_command_line(tmp_path, capsys):
    out = tmp_path / "verification.h5"
    assert ver.main(["--quick", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 wave" in text and "5 damping" in text
    assert out.is_file()
