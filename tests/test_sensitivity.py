"""The Sobol' estimator of studies.sensitivity (SALib behind a wrapper) against the exact
indices of the Ishigami function, and the study's input checks (issue 24)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studies import sensitivity as sens

# Ishigami & Homma (1990), a = 7, b = 0.1, x uniform on [-pi, pi]^3: V = a^2/8 + b pi^4/5
# + b^2 pi^8/18 + 1/2, V1 = (1 + b pi^4/5)^2 / 2, V2 = a^2/8, V13 = b^2 pi^8 (1/18 - 1/50)
A, B = 7.0, 0.1
S1_EXACT = np.array([0.3139, 0.4424, 0.0])
ST_EXACT = np.array([0.5576, 0.4424, 0.2437])
# N = 4096 base samples (20 480 evaluations). Measured errors over seeds 0, 1, 2: at most
# 0.0022 (S1) and 0.0014 (ST); at N = 1024 up to 0.022: the scrambled Sobol' sequence
# converges faster than the 1/sqrt(N) of random sampling, whose scale SALib's bootstrap
# half-widths give (0.012-0.048 here). 0.01 is 4.5 times the largest error measured and
# below every half-width; the 4-decimal exact values are rounded by 5e-5.
N = 4096
TOL = 0.01


def ishigami(x: np.ndarray) -> np.ndarray:
    return np.sin(x[:, 0]) + A * np.sin(x[:, 1]) ** 2 + B * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_the_exact_ishigami_indices_are_the_ones_quoted():
    # the reference itself, from the variance decomposition (not from the estimator)
    pi = math.pi
    V1 = 0.5 * (1.0 + B * pi**4 / 5.0) ** 2
    V2 = A**2 / 8.0
    V13 = B**2 * pi**8 * (1.0 / 18.0 - 1.0 / 50.0)
    V = V1 + V2 + V13
    assert np.allclose([V1 / V, V2 / V, 0.0], S1_EXACT, atol=5e-5)
    assert np.allclose([(V1 + V13) / V, V2 / V, V13 / V], ST_EXACT, atol=5e-5)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_estimator_gives_the_ishigami_indices(seed):
    pytest.importorskip("SALib")
    r = sens.sobol(ishigami, [(-math.pi, math.pi)] * 3, N, seed=seed)
    assert np.abs(r["S1"] - S1_EXACT).max() < TOL, r["S1"]
    assert np.abs(r["ST"] - ST_EXACT).max() < TOL, r["ST"]
    # the bootstrap half-widths are reported and shrink as 1/sqrt(N): under 0.06 here
    assert np.all((r["S1_conf"] > 0) & (r["S1_conf"] < 0.06))
    assert np.all((r["ST_conf"] > 0) & (r["ST_conf"] < 0.06))


def test_the_sample_is_saltellis_over_the_box():
    pytest.importorskip("SALib")
    x = sens.sample([(0.0, 1.0), (-2.0, 2.0)], 8, seed=3)
    assert x.shape == (8 * (2 + 2), 2)  # N (k + 2) points, first order and total only
    assert x[:, 0].min() >= 0.0 and x[:, 0].max() <= 1.0
    assert x[:, 1].min() >= -2.0 and x[:, 1].max() <= 2.0


@pytest.mark.parametrize("n", [0, 3, 6, 100, 2.0])
def test_a_sample_size_that_is_not_a_power_of_two_is_named(n):
    with pytest.raises(ValueError, match=r"samples = .*: must be a power of 2"):
        sens.sample([(0.0, 1.0)] * 2, n)
    with pytest.raises(ValueError, match=r"samples = .*: must be a power of 2"):
        sens.SensitivityConfig(samples=n)


def test_bad_bounds_and_outputs_are_named():
    pytest.importorskip("SALib")
    with pytest.raises(ValueError, match=r"bounds = .*low < high"):
        sens.sample([(1.0, 1.0)], 8)
    with pytest.raises(ValueError, match=r"y: must be 4 x N finite values"):
        sens.indices([(0.0, 1.0)] * 2, np.full(32, np.nan))


def test_the_command_refuses_bad_options_with_one_line(tmp_path, capsys):
    out = tmp_path / "s.h5"
    for argv in (["--samples", "6"], ["--samples", "0"], ["--workers", "0"]):
        assert sens.main([*argv, "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.slow  # 16 runs of the longest cruise through a process pool: 7 s, 20 s loaded
def test_the_study_writes_indices_of_a_tiny_sample(tmp_path):
    pytest.importorskip("SALib")
    import h5py

    from studies.robust import Design

    out = tmp_path / "s.h5"
    # two parameters, N = 4: 16 short 8-DOF runs (no shaper: no eigen-analysis)
    sc = sens.SensitivityConfig(
        design=Design(ramp=2.0, controller="pi_wheel", kp=8000.0, ki=4000.0),
        parameters=("stiffness", "mass"), samples=4, workers=1, out=str(out), progress=False,
    )  # fmt: skip
    res = sens.run(sc)
    assert res.failed == 0
    with h5py.File(out) as f:
        assert f.attrs["Conventions"] == "CF-1.10"
        assert f["indices/S1"].shape == (3, 2) and f["samples/point"].shape == (16, 2)
        assert f["indices/ST"].attrs["units"] == "1"
        assert np.all(np.isfinite(f["indices/ST"][()]))
        assert np.all(np.abs(f["samples/point"][()]) <= 1.0)
    assert sens.plot(out)[0].exists()


def test_without_salib_the_command_names_the_extra(tmp_path, capsys, monkeypatch):
    import sys

    for name in ("SALib", "SALib.sample", "SALib.analyze"):
        monkeypatch.setitem(sys.modules, name, None)  # import fails as if not installed
    out = tmp_path / "s.h5"
    assert sens.main(["--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: SALib is needed") and "[sensitivity]" in err
    assert err.count("\n") == 1 and not out.exists()
