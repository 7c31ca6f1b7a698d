"""Issue 10, verifications 4 and 7 in the project's time loop: the axially moving string
(Wickert & Mote 1990) and the transport damping.

A belt over two pulleys (``data/examples/planar_belt.toml``) runs free in
:class:`solvers.loop.Integrator`, started in the first exact complex modes; the modes'
amplitudes are measured by projection on the exact modes, their frequencies with the
trapezoidal rule's phase error taken out (studies/verification/planar_moving.py).
"""

from __future__ import annotations

import math

import numpy as np
import planar_tolerances as tol
import pytest

from studies.exact import planar as ex
from studies.verification.common import fitted_order
from studies.verification.planar_moving import modal_amplitudes, moving_string, trapezoidal_inverse
from studies.verification.planar_study import lumped_moving_dispersion


def test_trapezoidal_inverse_undoes_the_rules_phase():
    """The trapezoidal rule turns exp(i w t) into a rotation by 2 atan(w dt / 2) per step."""
    w, dt = 7.0, 0.05
    Omega = 2.0 * math.atan(0.5 * w * dt) / dt
    assert trapezoidal_inverse(Omega, dt) == pytest.approx(w, rel=1e-14)


def test_modal_amplitudes_recover_a_sum_of_modes():
    """The projection on the exact complex modes is exact for a field made of them."""
    c, V, L = 120.0, 40.0, 40.0
    x = np.linspace(0.0, L, 65)
    z = np.array([1e-3 * np.exp(0.4j), -2e-4j, 5e-5])
    w = np.zeros_like(x)
    dw = np.zeros_like(x)
    for n, zn in enumerate(z, start=1):
        psi = ex.moving_string_mode(x, n, c, V, L)
        om = float(ex.moving_string_frequency(n, c, V, L))
        kap, k = n * math.pi * V / (c * L), n * math.pi / L
        dpsi = (k * np.cos(k * x) + 1j * kap * np.sin(k * x)) * np.exp(1j * kap * x)
        w += (zn * psi).real
        dw += (zn * (1j * om * psi + V * dpsi)).real
    got = modal_amplitudes(x, w, dw, c, V, L, 5)
    assert np.allclose(got[:3], z, rtol=0, atol=1e-15)
    assert np.abs(got[3:]).max() < 1e-15


@pytest.mark.parametrize("speed", [0.0, 0.3, 0.66])
def test_wickert_mote_frequencies_within_1e_4_at_128(speed):
    """Issue 10, verification 4: the first three frequencies at v/c = 0, 0.3, 0.66 within
    1e-4 at 128 elements (average mass; the lumped mass's analytical dispersion is above
    the bound for modes 2 and 3, see the next test)."""
    r = moving_string(128, speed, periods=3, mass_matrix="average")
    assert r.remeshes > (100 if speed > 0 else -1)
    assert np.abs(r.errors).max() <= tol.WICKERT_MOTE_RTOL_128


@pytest.mark.parametrize("speed", [0.3, 0.66])
def test_lumped_dispersion_is_second_order_and_predicted(speed):
    """Lumped mass: second order in h, with the constant of the analysis,
    -(kh)^2/24 (1 + 6 v^2 + v^4)/(1 - v^2), for each of the three modes."""
    runs = [moving_string(n, speed, periods=3) for n in (32, 64)]
    h = [r.h for r in runs]
    for k in range(3):
        err = [r.errors[k] for r in runs]
        assert fitted_order(h, err) == pytest.approx(2.0, abs=tol.MOVING_ORDER_TOL)
    pred = lumped_moving_dispersion(runs[-1].modes, 64, speed)
    assert np.abs(runs[-1].errors / pred - 1).max() <= tol.LUMPED_MOVING_PREDICTION_RTOL


@pytest.mark.parametrize("speed", [0.3, 0.66])
def test_complex_mode_shape_phase(speed):
    """The mode shape travels: between stations 0.3 L and 0.7 L the displacement of mode n
    leads by n pi V (0.4 L) / (c L) (plus pi where sin changes sign), with equal moduli."""
    runs = [moving_string(n, speed, periods=3) for n in (32, 64)]
    fine = runs[-1]
    exact = fine.phase_exact
    assert np.allclose(np.angle(fine.ratio_exact), np.angle(np.exp(1j * (exact + [0, np.pi, 0]))))
    for k in (0, 2):
        perr = [abs(r.phase_errors[k]) for r in runs]
        assert perr[-1] <= tol.MODE_PHASE_FRACTION_64 * exact[k]
        assert fitted_order([r.h for r in runs], perr) >= tol.MODE_PHASE_ORDER_MIN
    assert np.abs(np.abs(fine.ratio) - 1).max() <= tol.MODE_MODULUS_TOL_64


def test_approach_to_the_critical_speed():
    """As v -> c the first frequency falls as (1 - v^2/c^2) to zero; the lumped mesh's
    relative error grows like 1/(1 - v^2/c^2) as predicted, the average mass's stays small."""
    speeds = (0.8, 0.9, 0.95)
    avg = [
        moving_string(32, v, modes=(1,), periods=1.5, mass_matrix="average", transport_courant=0.1)
        for v in speeds
    ]
    for r in avg:
        assert abs(r.errors[0]) <= tol.CRITICAL_AVERAGE_RTOL_32
    x = np.array([1 - v * v for v in speeds])
    y = np.array([r.semi_discrete[0] / (math.pi * r.c / r.L) for r in avg])
    slope, intercept = np.polyfit(x, y, 1)
    assert slope == pytest.approx(1.0, abs=tol.CRITICAL_LINE_TOL)
    assert abs(intercept) <= tol.CRITICAL_LINE_TOL
    for v in (0.9, 0.95):
        r = moving_string(32, v, modes=(1,), periods=1.5, transport_courant=0.1)
        pred = lumped_moving_dispersion(1, 32, v)
        assert r.errors[0] / pred - 1 == pytest.approx(0.0, abs=tol.LUMPED_MOVING_PREDICTION_RTOL)


def test_transport_damping_in_the_loop():
    """Issue 10, verification 7 in the compiled loop: v/c = 0.1, alpha = 0, no physical
    damping, 50 periods: the first mode's damping ratio at 64 elements is at most 1e-5
    (the prototype measured 4.2e-7; the linear transfer 1.2e-3)."""
    r = moving_string(64, 0.1, modes=(1,), periods=50, steps_per_period=100, transport_courant=1.0)
    assert r.remeshes > 1000
    assert abs(r.damping[0]) <= tol.TRANSPORT_DAMPING_64


@pytest.mark.slow
def test_wickert_mote_full_grid():
    """The study's grid: v/c = 0, 0.3, 0.66 at 32, 64, 128 elements, both masses: the
    average mass within 1e-4 at 128 for every mode and speed; the lumped mass second order
    and on its predicted constant."""
    for speed in (0.0, 0.3, 0.66):
        lumped = [moving_string(n, speed) for n in (32, 64, 128)]
        h = [r.h for r in lumped]
        for k in range(3):
            assert fitted_order(h, [r.errors[k] for r in lumped]) == pytest.approx(
                2.0, abs=tol.MOVING_ORDER_TOL
            )
        pred = lumped_moving_dispersion(lumped[-1].modes, 128, speed)
        assert np.abs(lumped[-1].errors / pred - 1).max() <= tol.LUMPED_MOVING_PREDICTION_RTOL
        avg = moving_string(128, speed, mass_matrix="average")
        assert np.abs(avg.errors).max() <= tol.WICKERT_MOTE_RTOL_128
