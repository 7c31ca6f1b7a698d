"""The convergence study's orders (studies.convergence.observed_orders and its table)
on sequences of known order, without running the model."""

from __future__ import annotations

import numpy as np
import pytest

from studies.convergence import ConvergenceResult, observed_orders, table

MESHES = [2, 4, 8, 16, 32, 64, 128, 256, 512]


def _result(values: dict[str, np.ndarray]) -> ConvergenceResult:
    return ConvergenceResult(
        MESHES,
        values,
        {k: float("nan") for k in values},
        quantities=tuple((k, k, "1") for k in values),
    )


def test_a_power_law_gives_its_order_and_no_warning():
    """Q_N = 1 + 3 / N^2: the errors to the finest mesh, c (1/N^2 - 1/512^2), have
    pairwise orders 2.00 up to 2.32 for the last pair (the finest mesh's own error), the
    fitted slope within 0.05 of 2."""
    q = 1.0 + 3.0 / np.asarray(MESHES, float) ** 2
    pair, fit = observed_orders(MESHES, q)
    assert fit == pytest.approx(2.0, abs=0.05)
    assert pair[0] == pytest.approx(2.0, abs=1e-3)
    assert pair[-1] == pytest.approx(np.log2(5.0), abs=1e-12)
    assert "asymptotic" not in table(_result({"smooth": q}))


def test_erratic_errors_are_flagged():
    """Errors that halve, then fall tenfold, then barely move (a maximum over time that
    jumps between cycles): the least-squares slope is still a number, and the table says
    that it is no order."""
    err = 1e-3 * np.array([1.0, 0.1, 0.08, 0.01, 0.009, 0.001, 0.0009, 1e-4])
    q = np.append(1.0 + err, 1.0)
    text = table(_result({"erratic": q}))
    assert "not in the asymptotic range" in text
    _, fit = observed_orders(MESHES, q)
    assert np.isfinite(fit)
