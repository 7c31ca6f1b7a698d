"""The exact planar solutions (studies/exact/planar.py) against known limits and against
independent computations (numerical integration, finite differences, Floquet theory)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from studies.exact import planar as ex

W, EA = 2.16, 1.362e6  # N/m, N


def test_catenary_closes_and_matches_its_differential_equation():
    """The closed form satisfies the end conditions, and integrating the equilibrium ODE
    dx/dS = (a + N/EA) H/N, dy/dS = (a + N/EA) V/N gives the same shape."""
    for n_ref, ly in ((0.0, 0.0), (3500.0, 5.0), (800.0, -3.0)):
        c = ex.elastic_catenary(40.0, ly, 40.2, W, EA, n_ref=n_ref)
        x, y = c.position(c.length)
        assert x == pytest.approx(40.0, abs=1e-11) and y == pytest.approx(ly, abs=1e-11)

        def rhs(S, z, c=c):
            V = c.w * S - c.VA
            N = math.hypot(c.H, V)
            f = c.a + N / c.EA
            return [f * c.H / N, f * V / N]

        S = np.linspace(0.0, c.length, 9)
        sol = solve_ivp(rhs, (0, c.length), [0.0, 0.0], t_eval=S, rtol=1e-12, atol=1e-13)
        xs, ys = c.position(S)
        assert np.allclose(sol.y[0], xs, atol=1e-9) and np.allclose(sol.y[1], ys, atol=1e-9)
        # arc length: the integral of ds/dS
        s_num = solve_ivp(
            lambda S, z, c=c: [c.a + float(c.tension(S)) / c.EA], (0, c.length), [0.0], rtol=1e-12
        ).y[0, -1]
        assert c.arc_length() == pytest.approx(s_num, rel=1e-10)


def test_catenary_inextensible_limit():
    """EA -> infinity: the classical catenary, L = (2H/w) sinh(w lx / 2H), sag
    (H/w)(cosh(w lx / 2H) - 1) for a level span."""
    lx, L = 40.0, 40.5
    c = ex.elastic_catenary(lx, 0.0, L, W, 1e15)
    H = brentq(lambda H: 2 * H / W * math.sinh(W * lx / (2 * H)) - L, 1.0, 1e5, xtol=1e-13)
    assert c.H == pytest.approx(H, rel=1e-9)
    assert c.sag() == pytest.approx(H / W * (math.cosh(W * lx / (2 * H)) - 1), rel=1e-9)
    assert c.tension_start == pytest.approx(c.tension_end, rel=1e-12)


def test_catenary_shallow_limit_and_from_tension():
    """Small sag: d -> w L^2 / (8 H) with a relative error O((d/L)^2); and the solution
    given H is the inverse of the solution given the length."""
    for H in (1000.0, 3500.0, 20000.0):
        c = ex.elastic_catenary_from_tension(40.0, 0.0, H, W, EA)
        d = W * 40.0**2 / (8 * H)
        assert abs(c.sag() / d - 1) <= 2 * (d / 40.0) ** 2 + 2 * H / EA
        c2 = ex.elastic_catenary(40.0, 0.0, c.length, W, EA)
        assert c2.H == pytest.approx(H, rel=1e-11)
        assert c.tension_start == pytest.approx(math.hypot(H, W * c.length / 2), rel=1e-12)


@pytest.mark.parametrize("angle", [0.0, 0.5, -0.3])
def test_catenary_converges_at_every_tension(angle):
    """Newton stops at round-off on stiff spans too: at 1800 N on the rig's 40 m span one
    ulp of x(L) moved H by more than the step test's 1e-13, and the iterates alternated
    forever (fixed; the same tensions every 50 N from 200 to 6000 N).  Each solution closes
    to round-off, and the solution given its H gives back its length (the inverse)."""
    lx, ly = 40.0 * math.cos(angle), 40.0 * math.sin(angle)
    for T0 in np.arange(200.0, 6001.0, 50.0):
        c = ex.elastic_catenary(lx, ly, 40.0, W, EA, n_ref=T0)
        x, y = c.position(c.length)
        # round-off of 40 m: position() evaluates the closed form through NumPy, whose
        # rounding differs from the solver's residual by a few ulps (measured <= 1e-13)
        assert abs(x - lx) <= 1e-12 and abs(y - ly) <= 1e-12
        back = ex.elastic_catenary_from_tension(lx, ly, c.H, W, EA, n_ref=T0)
        # dL/dH of the span (its compliance, < 1e-4 m/N here) times H's round-off
        assert back.length == pytest.approx(40.0, abs=1e-11)


@pytest.mark.parametrize("angle", [-1.4, -0.8, 0.3, 1.2])
@pytest.mark.parametrize("length", [41.0, 45.0, 60.0, 100.0])
def test_catenary_converges_on_slack_steep_spans(angle, length):
    """A slack span, steep or not: started from its straight chord, the solution given H
    used to be thrown far away by its first full Newton step (-1.4 rad, 45 m: lengths of
    1e6 m, no convergence in 100 steps); halved steps bring it back.  The round trip
    length -> H -> length closes."""
    lx, ly = 40.0 * math.cos(angle), 40.0 * math.sin(angle)
    c = ex.elastic_catenary(lx, ly, length, W, EA)
    x, y = c.position(c.length)
    assert abs(x - lx) <= 1e-12 and abs(y - ly) <= 1e-12  # as above
    back = ex.elastic_catenary_from_tension(lx, ly, c.H, W, EA)
    # a slack span's length is far less sensitive to H than a taut one's
    assert back.length == pytest.approx(length, rel=1e-12)


def test_catenary_slope_is_the_derivative_of_H():
    c = ex.elastic_catenary(40.0, 2.0, 40.05, W, EA, n_ref=100.0)
    dx = 1e-6
    Hp = ex.elastic_catenary(40.0 + dx, 2.0, c.length, W, EA, n_ref=100.0).H
    Hm = ex.elastic_catenary(40.0 - dx, 2.0, c.length, W, EA, n_ref=100.0).H
    assert ex.catenary_slope(c) == pytest.approx((Hp - Hm) / (2 * dx), rel=1e-6)


def test_ernst_limits():
    """T -> infinity gives E; the exact slope approaches Ernst's as the sag vanishes."""
    assert ex.ernst_modulus(6e9, W, 40.0, EA, 1e9) == pytest.approx(6e9, rel=1e-12)
    errs = []
    for H in (2000.0, 8000.0, 32000.0):
        c = ex.elastic_catenary_from_tension(40.0, 0.0, H, W, EA, n_ref=H)
        k = ex.catenary_slope(c)
        errs.append(abs(ex.ernst_modulus(1.0, W, 40.0, EA, H) * EA / c.length / k - 1))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-6


def test_moving_string_limits_and_mode_equation():
    c, L = 126.0, 40.0
    f0 = ex.taut_string_frequency(np.arange(1, 4), 3500.0, 3500.0 / c**2, L)
    w0 = ex.moving_string_frequency(np.arange(1, 4), c, 0.0, L)
    assert np.allclose(w0, 2 * np.pi * f0, rtol=1e-14)
    with pytest.raises(ValueError, match="must be < c"):
        ex.moving_string_frequency(1, c, c, L)
    # psi solves -w^2 psi + 2 i v w psi' + (v^2 - c^2) psi'' = 0 with psi(0) = psi(L) = 0
    for n, v in ((1, 0.3 * c), (2, 0.66 * c), (3, -0.5 * c)):
        w = float(ex.moving_string_frequency(n, c, v, L))
        x = np.linspace(0.5, L - 0.5, 7)
        d = 1e-3
        p0 = ex.moving_string_mode(x, n, c, v, L)
        p1 = (
            ex.moving_string_mode(x + d, n, c, v, L) - ex.moving_string_mode(x - d, n, c, v, L)
        ) / (2 * d)
        p2 = (
            ex.moving_string_mode(x + d, n, c, v, L)
            - 2 * p0
            + ex.moving_string_mode(x - d, n, c, v, L)
        ) / d**2
        r = -(w**2) * p0 + 2j * v * w * p1 + (v**2 - c**2) * p2
        assert np.abs(r).max() <= 1e-5 * w**2
        assert abs(ex.moving_string_mode(0.0, n, c, v, L)) == 0.0
        assert abs(ex.moving_string_mode(L, n, c, v, L)) < 1e-14
        # the phase grows along the span by n pi v / c over its length
        ph = np.unwrap(np.angle(ex.moving_string_mode(np.array([0.25, 0.5]) * L / n, n, c, v, L)))
        assert ph[1] - ph[0] == pytest.approx(0.25 * math.pi * v / c, rel=1e-12)


def test_irvine_roots_limits():
    assert ex.irvine_symmetric_root(1e-8) == pytest.approx(math.pi / 2, rel=1e-6)
    assert ex.irvine_symmetric_root(1e-8, 2) == pytest.approx(3 * math.pi / 2, rel=1e-6)
    assert ex.irvine_symmetric_root(4 * math.pi**2) == pytest.approx(math.pi, rel=1e-13)
    x_inf = brentq(lambda x: math.tan(x) - x, 4.0, 4.6)
    assert ex.irvine_symmetric_root(1e12) == pytest.approx(x_inf, rel=1e-9)
    x = ex.irvine_symmetric_root(20.0)
    assert math.tan(x) == pytest.approx(x - 4 / 20.0 * x**3, rel=1e-10)


def test_mathieu_tongue_against_floquet():
    """Inside the first-order tongue the Floquet multiplier exceeds 1 at the predicted
    growth rate; well outside it the motion is bounded; the edges move at O(eps^2)."""
    w1, eps = 2 * math.pi * 1.58, 0.04
    lo, hi = ex.mathieu_tongue(w1, eps)
    period = lambda Om: 2 * math.pi / Om  # noqa: E731
    Om = 2 * w1
    mult = ex.mathieu_multiplier(w1, eps, Om)
    assert math.log(mult) / period(Om) == pytest.approx(
        ex.mathieu_growth_rate(w1, eps, Om), rel=2 * eps
    )
    for Om in (lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo)):
        assert ex.mathieu_multiplier(w1, eps, Om) == pytest.approx(1.0, abs=1e-9)
        assert ex.mathieu_growth_rate(w1, eps, Om) == 0.0
    for Om in (lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)):
        assert ex.mathieu_multiplier(w1, eps, Om) > 1.0 + 1e-4


# ------------------------------------------- translating string of varying length (5.13)


def _bump(L, A=1e-4):
    return lambda X: A * np.sin(np.pi * np.asarray(X) / L) ** 4


def test_varying_length_transverse_is_the_standing_wave_at_fixed_length():
    """V = 0: from a mode's displacement, w = sin(k X) cos(k c t); from its velocity,
    w = sin(k X) sin(k c t) / (k c), over 60 transits (each a dozen mappings)."""
    import planar_tolerances as tol

    c, L = 126.0, 10.0
    k = 3.0 * math.pi / L
    X = np.linspace(0.0, L, 13)
    disp = ex.VaryingLengthTransverse(c=c, b=lambda t: L, w0=lambda x: np.sin(k * x))
    vel = ex.VaryingLengthTransverse(
        c=c, b=lambda t: L, w0=lambda x: 0.0 * x, v0=lambda x: np.sin(k * x)
    )
    for t in (0.0, 0.0131, 0.21, 60 * L / c + 0.003):
        assert np.abs(disp.w(X, t) - np.sin(k * X) * np.cos(k * c * t)).max() < tol.VARYING_ROUNDOFF
        assert np.abs(
            vel.w(X, t) - np.sin(k * X) * np.sin(k * c * t) / (k * c)
        ).max() < tol.VARYING_ROUNDOFF / (k * c)


def _residuals(ref, V, dV, c, t, d):
    """|w_tt + 2 V w_xt + V^2 w_xx + V' w_x - c^2 w_xx| with and without the V' w_x term,
    and the scale |c^2 w_xx|, at interior points, by central differences (steps d, d/c)."""
    x = np.linspace(0.5, ref.b(t) - 0.5, 11)
    ht = d / c
    f = ref.w_fixed
    wtt = (f(x, t + ht) - 2 * f(x, t) + f(x, t - ht)) / ht**2
    wxx = (f(x + d, t) - 2 * f(x, t) + f(x - d, t)) / d**2
    wx = (f(x + d, t) - f(x - d, t)) / (2 * d)
    wxt = (f(x + d, t + ht) - f(x + d, t - ht) - f(x - d, t + ht) + f(x - d, t - ht)) / (4 * d * ht)
    base = wtt + 2 * V * wxt + V * V * wxx - c * c * wxx
    scale = np.abs(c * c * wxx).max()
    return np.abs(base + dV * wx).max() / scale, np.abs(base).max() / scale


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["extension", "retraction"])
def test_varying_length_transverse_solves_the_translating_string(sign):
    """In the frame of the tangent point (x from it, the material moving at V = b'(t)),
    w_tt + 2 V w_xt + V^2 w_xx + V' w_x = c^2 w_xx, by finite differences of the reference,
    on a length law whose speed changes (0.08 c to -0.016 c); without the V' w_x term the
    residual is three orders larger. With the boundary values (zero at both ends) and the
    initial ones (the bump, at rest) this is the whole initial-boundary value problem,
    whose solution is unique."""
    import planar_tolerances as tol

    c, L, V0, T = 126.0, 10.0, 0.08 * 126.0, 0.3
    acc = -1.2 * V0 / T

    def b(t):
        return L + sign * (V0 * t + 0.5 * acc * t * t)

    ref = ex.VaryingLengthTransverse(c=c, b=b, w0=_bump(L))
    for t in (0.05, 0.17, 0.29):  # 0.6 .. 3.7 transits
        with_term, without = _residuals(ref, sign * (V0 + acc * t), sign * acc, c, t, 1e-3)
        assert with_term < tol.VARYING_RESIDUAL_RTOL, (t, with_term)
        assert without > 100 * tol.VARYING_RESIDUAL_RTOL, (t, without)
        ends = ref.w_fixed(np.array([0.0, b(t)]), t)
        assert np.abs(ends).max() < tol.VARYING_ROUNDOFF * 1e-4
    X = np.linspace(0.0, L, 21)
    assert np.abs(ref.w(X, 0.0) - _bump(L)(X)).max() < tol.VARYING_ROUNDOFF * 1e-4
    # the material velocity at t = 0 (X fixed): zero; one-sided, second order: O(dt^2
    # w_ttt) ~ 4e-10 m/s against the bump's velocity scale c (4 pi / L) A = 0.016 m/s
    dt = 1e-6
    rate = (-3 * ref.w(X, 0.0) + 4 * ref.w(X, dt) - ref.w(X, 2 * dt)) / (2 * dt)
    assert np.abs(rate).max() < 1e-6 * c * 4 * math.pi / L * 1e-4


def test_varying_length_transverse_refuses_bad_data():
    with pytest.raises(ValueError, match=r"^c = -1\.0: must be a finite wave speed > 0"):
        ex.VaryingLengthTransverse(c=-1.0, b=lambda t: 1.0, w0=_bump(1.0))
    with pytest.raises(ValueError, match=r"^b\(0\) = 0\.0: the span's length at t = 0"):
        ex.VaryingLengthTransverse(c=1.0, b=lambda t: 0.0 * t, w0=_bump(1.0))
