"""The exact solutions of studies.exact: what they rest on, and that they stand apart.

The series and fronts are checked against the code in tests/test_verification.py,
tests/test_cable_model.py and tests/test_hht.py; here they are checked against the
equations that define them, and the packages are checked to import nothing they must not.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from studies.exact import axial, hht

ROOT = Path(__file__).resolve().parents[1]

# The defining equations of an HHT step hold for the closed-form matrix to round-off: at
# W = 1e2 the residual cancels terms of size W^2 (measured <= 2.3e-13 of the largest term).
STEP_EQUATIONS_RTOL = 1e-11

# phase_coefficient reads b = (1 - phase / W) / W^2 at W = 1e-2: eigvals gives the phase to
# ~1e-14, divided by W^3 that is ~2e-7 of b (measured 1.8e-7 at alpha = 0).
PHASE_COEFFICIENT_RTOL = 1e-6


@pytest.mark.parametrize("alpha", [0.0, -0.1, -1.0 / 3.0])
@pytest.mark.parametrize("W", [0.1, 1.0, 100.0])
def test_amplification_matrix_satisfies_the_step_equations(alpha, W):
    """Each column of A is one step from a basis state, in units with dt = 1."""
    beta, gamma = (1.0 - alpha) ** 2 / 4.0, 0.5 - alpha
    A = hht.amplification_matrix(alpha, W)
    for k in range(3):
        q0, v0, a0 = np.eye(3)[k]
        q1, v1, a1 = A[:, k]
        scale = max(1.0, abs(a1), W * W * abs(q1), W * W * abs(q0))
        assert abs(a1 + (1 + alpha) * W * W * q1 - alpha * W * W * q0) <= (
            STEP_EQUATIONS_RTOL * scale
        )
        assert q1 == pytest.approx(q0 + v0 + (0.5 - beta) * a0 + beta * a1, abs=1e-14)
        assert v1 == pytest.approx(v0 + (1 - gamma) * a0 + gamma * a1, abs=1e-14)


def test_trapezoidal_rule_phase_is_two_atan_half_w_dt():
    """alpha = 0: |lambda| = 1 and arg(lambda) = 2 atan(W / 2), so b = 1/12 - W^2/80 at
    the W = 1e-2 that phase_coefficient reads it at."""
    for W in (0.1, 1.0, 3.0):
        lam = np.linalg.eigvals(hht.amplification_matrix(0.0, W))
        k = int(np.argmax(lam.imag))
        assert abs(lam[k]) == pytest.approx(1.0, abs=1e-13)
        assert np.angle(lam[k]) == pytest.approx(2 * math.atan(W / 2), rel=1e-12)
    assert hht.phase_coefficient(0.0) == pytest.approx(
        1 / 12 - 1e-4 / 80, rel=PHASE_COEFFICIENT_RTOL
    )
    assert hht.spectral_radius_infinity(-0.1) == pytest.approx(0.9 / 1.1, rel=1e-15)


def test_tip_mass_roots_solve_the_frequency_equation():
    bar = axial.TipMassBar(E=6e9, rho=970.0, A=2.27e-4, L=10.0, m=50.0)
    b = bar.betas(20)
    assert np.all(np.abs(b * np.tan(b) - bar.ratio) <= 1e-9 * bar.ratio)
    assert np.all((b > np.arange(20) * math.pi) & (b < (np.arange(20) + 0.5) * math.pi))
    assert bar.frequencies(3) == pytest.approx(b[:3] * bar.c / bar.L, rel=1e-15)


def test_tip_mass_roots_far_up_the_spectrum():
    """Each root in its own branch (k pi, k pi + pi/2) up to 3e4 modes (the fixed offsets
    of the bracket fell below one ulp beyond about 1e4 modes and brentq refused it).  The
    residual of b tan b = ratio is no test there (tan's condition number grows as b^2):
    the asymptote b_k -> k pi + ratio / (k pi) is."""
    bar = axial.TipMassBar(E=6e9, rho=970.0, A=2.27e-4, L=10.0, m=50.0)
    n = 30000
    b, k = bar.betas(n), np.arange(n)
    assert np.all((b > k * math.pi) & (b < (k + 0.5) * math.pi))
    tail = slice(n - 100, n)
    # b_k = k pi + e with e tan(e) ~ e^2 small: e = ratio / (k pi) (1 + O(1/k^2)), the
    # O(1/k^2) below 1e-12 here; brentq stops within rtol |b| = 1e-15 |b|, about 7 ulps
    e = b[tail] - k[tail] * math.pi
    assert np.all(np.abs(e - bar.ratio / (k[tail] * math.pi)) <= 8 * np.spacing(b[tail]))


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="m = 0.0"):
        axial.TipMassBar(E=6e9, rho=970.0, A=2.27e-4, L=10.0, m=0.0)
    with pytest.raises(ValueError, match="L = nan"):
        axial.TipMassBar(E=6e9, rho=970.0, A=2.27e-4, L=float("nan"), m=1.0)
    with pytest.raises(ValueError, match="mass_matrix"):
        axial.front_dispersion("diagonal", 0.5)


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return set(out.stdout.split())


def _under(mods: set[str], *packages: str) -> list[str]:
    return sorted(m for m in mods if any(m == p or m.startswith(p + ".") for p in packages))


def test_exact_solutions_share_no_code_with_what_they_check():
    mods = _modules_after("import studies.exact.axial, studies.exact.hht, studies.exact.control")
    assert _under(mods, "fem", "solvers", "studies.run", "studies.verification") == []


def test_importing_the_verification_package_runs_and_loads_nothing_heavy():
    mods = _modules_after("import studies.verification")
    assert _under(mods, "matplotlib", "h5py", "solvers", "studies.run", "numba") == []
