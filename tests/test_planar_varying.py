"""Issue 26: the planar cable's spans of varying length against the exact translating
string (d'Alembert with the recursive mapping of the moving boundary, Zhu and Zheng 2008;
studies.exact.planar.VaryingLengthTransverse, docs/theory.md 5.13).

Two spans meet at a guided mass that moves with the pulleys' rims at V: the material
translates rigidly, span ``a`` grows (extension) and span ``b`` shrinks (retraction) by
10-20 % of their 10 m. Both start with a transverse bump at rest
(studies/verification/planar_varying.py); the nodal displacements are compared with the
exact field over 16..128 elements at Courant number 1/2. About 1 s a case once compiled.
"""

from __future__ import annotations

import math

import planar_tolerances as tol
import pytest

from studies.verification.planar_varying import AREA, T0, E, varying_convergence, varying_spans

MESHES = (16, 32, 64, 128)


@pytest.mark.parametrize(
    ("speed", "change"), [(0.02, 0.1), (0.05, 0.15), (0.1, 0.2)], ids=["v0.02", "v0.05", "v0.1"]
)
def test_spans_of_varying_length_converge_to_the_exact_string_at_second_order(speed, change):
    """The largest nodal error (over the nodes and 12 instants, relative to the bump's
    amplitude) falls at the fitted order 2 in extension and in retraction (measured 1.95 ..
    2.05), to at most 5.4e-3 at 128 elements; against the string of fixed length the same
    nodes miss by more than half the amplitude. The lengths end at L (1 +- change), the
    remeshes grow with the mesh (the cubic transfer is exercised: 5..97 of them), and the
    tension stays at T0 to the stretch of the transverse motion."""
    runs, orders = varying_convergence(MESHES, speed, change=change)
    for span in ("a", "b"):
        assert orders[span] == pytest.approx(2.0, abs=tol.VARYING_ORDER_TOL), (span, orders)
        assert runs[-1].errors[span] <= tol.VARYING_ERROR_128, (span, runs[-1].errors)
        assert runs[-1].fixed_length_errors[span] >= tol.VARYING_FIXED_LENGTH_MIN
    L = runs[0].L
    # the prescribed speeds, constant, are integrated exactly by the trapezoidal rule
    assert runs[-1].lengths["a"] == pytest.approx(L * (1 + change), rel=1e-9)
    assert runs[-1].lengths["b"] == pytest.approx(L * (1 - change), rel=1e-9)
    remeshes = [r.remeshes for r in runs]
    assert remeshes[0] > 0
    assert all(n > 1.8 * m for m, n in zip(remeshes, remeshes[1:], strict=False)), remeshes
    # EA w_x^2 / 2 at the steepest slope of A sin^4(pi X / L): 4 (pi / L) A (3/4)^1.5 / 2
    slope = 4 * math.pi / L * runs[0].amplitude * 0.75**1.5 * 0.5
    stretch = E * AREA * slope**2 / 2
    for r in runs:
        worst = max(max(abs(lo), abs(hi)) for lo, hi in r.tension_range.values())
        assert worst <= tol.VARYING_TENSION_FACTOR * stretch, (r.elements, worst, stretch)
    assert stretch < 1e-6 * T0  # the tension is uniform to 1e-6: the exact string's


def test_the_linear_transfer_shows_in_the_varying_length_error():
    """The comparison resolves the remesh transfer: with the linear transfer of the
    transverse fields (docs/theory.md 5.8) the error at 128 elements is 2.2 and 2.3 times
    the cubic transfer's (order 1.66 and 1.54 over 16..128 instead of 2.0 and 1.95)."""
    cubic = varying_spans(128, 0.05)
    linear = varying_spans(128, 0.05, transfer="linear")
    assert cubic.remeshes == linear.remeshes > 0
    for span in ("a", "b"):
        assert linear.errors[span] >= tol.VARYING_LINEAR_RATIO_MIN * cubic.errors[span]


def test_varying_spans_refuses_bad_settings():
    with pytest.raises(ValueError, match=r"^speed_ratio = 1\.2: must be in \(0, 1\)"):
        varying_spans(8, 1.2)
    with pytest.raises(ValueError, match=r"^change = 0\.6: must be in \(0, 0\.5\)"):
        varying_spans(8, 0.05, change=0.6)
    with pytest.raises(ValueError, match=r"^wobble = 1\.0: must be in \[0, 1\)"):
        varying_spans(8, 0.05, wobble=1.0)
