"""HHT-alpha integrator: spectral properties, energy, temporal order, Newton failure.

Reference: Hilber, Hughes & Taylor (1977); Hughes, The Finite Element Method (1987),
section 9.3. In the variables x = (q, dt v, dt^2 a) of the undamped oscillator
a + w^2 q = 0 one HHT step is x_{n+1} = A(W) x_n with W = w dt; the closed form of A is
studies.exact.hht.amplification_matrix, derived there from the three defining equations of a
step, independently of solvers.hht.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import tolerances as tol
from scipy.integrate import solve_ivp

from fem import config
from fem.model import Evaluation
from fem.paper_model import PaperModel
from solvers.hht import HHT, ConvergenceError, State
from solvers.loop import final_state
from studies.exact import hht as exact_hht

PAPER_TOML = Path(__file__).resolve().parents[1] / "data" / "paper.toml"
ALPHAS = [0.0, -0.1, -0.2, -1.0 / 3.0]


class LinearModel:
    """M a + C v + K q = f(t): the smallest implementation of the fem.model.Model protocol."""

    topology = 0

    def __init__(self, M, C, K, q0, v0, force=None):
        self.M = sp.csc_matrix(np.atleast_2d(M))
        self.C = sp.csc_matrix(np.atleast_2d(C))
        self.K = sp.csc_matrix(np.atleast_2d(K))
        self.ndof = self.M.shape[0]
        self.q0, self.v0 = np.atleast_1d(q0).astype(float), np.atleast_1d(v0).astype(float)
        self.force = force

    def mass_matrix(self, q):
        return self.M

    def evaluate(self, t, q, v):
        f_ext = np.zeros(self.ndof) if self.force is None else self.force(t)
        return Evaluation(self.K @ q + self.C @ v, f_ext, self.K, self.C)

    def initial_state(self):
        return self.q0.copy(), self.v0.copy()


class AtanSpring:
    """m a + k atan(q) = 0: a softening spring on which Newton diverges for a huge dt."""

    ndof = 1
    topology = 0

    def __init__(self, k: float, v0: float):
        self.k, self.v0 = k, v0

    def mass_matrix(self, q):
        return sp.csc_matrix([[1.0]])

    def evaluate(self, t, q, v):
        K = sp.csc_matrix([[self.k / (1.0 + q[0] ** 2)]])
        return Evaluation(
            np.array([self.k * math.atan(q[0])]), np.zeros(1), K, sp.csc_matrix((1, 1))
        )

    def initial_state(self):
        return np.zeros(1), np.array([self.v0])


# ----------------------------------------------------------------------- amplification


def measured_amplification(alpha: float, W: float, dt: float = 0.1) -> np.ndarray:
    """A assembled column by column, one HHT.step from each basis state (q, dt v, dt^2 a).

    The HHT state also holds r_n = f_int - f_ext at (q_n, v_n); it is set consistently.
    The oscillator is linear, so one Newton correction is exact and A is exact to round-off.
    """
    w = W / dt
    model = LinearModel(1.0, 0.0, w * w, 0.0, 0.0)
    stepper = HHT(alpha=alpha)
    scale = np.array([1.0, dt, dt * dt])
    A = np.zeros((3, 3))
    for j in range(3):
        x = np.zeros(3)
        x[j] = 1.0
        q, v, a = (x / scale)[:, None]
        state = State(t=0.0, q=q, v=v, a=a, r=model.evaluate(0.0, q, v).f_int)
        new = stepper.step(model, state, dt)
        A[:, j] = np.array([new.q[0], new.v[0], new.a[0]]) * scale
    return A


def principal_pair(A: np.ndarray) -> complex:
    """The eigenvalue with the largest positive imaginary part (the oscillatory root)."""
    lam = np.linalg.eigvals(A)
    k = int(np.argmax(lam.imag))
    assert lam[k].imag > 0.0, f"no complex principal root: {lam}"
    return complex(lam[k])


def damping_and_period(lam: complex, W: float) -> tuple[float, float]:
    """lambda = exp(wbar dt (-xi +/- i)): return xi and the period ratio Tbar/T = W/(wbar dt)."""
    wdt = math.atan2(lam.imag, lam.real)
    return -math.log(abs(lam)) / wdt, W / wdt


@pytest.mark.parametrize("alpha", ALPHAS)
def test_spectral_radius_at_infinity(alpha):
    W = 1.0e4
    rho = float(np.abs(np.linalg.eigvals(measured_amplification(alpha, W))).max())
    rho_closed = float(np.abs(np.linalg.eigvals(exact_hht.amplification_matrix(alpha, W))).max())
    assert math.isclose(rho, rho_closed, rel_tol=tol.AMPLIFICATION_RTOL)
    rho_inf = exact_hht.spectral_radius_infinity(alpha)
    rtol = tol.RHO_INF_RTOL_TRIPLE_ROOT if alpha == -1.0 / 3.0 else tol.RHO_INF_RTOL
    assert math.isclose(rho, rho_inf, rel_tol=rtol)
    assert math.isclose(HHT(alpha=alpha).spectral_radius_infinity, rho_inf)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("W", [1.0, 1.0e4])
def test_free_vibration_follows_amplification_matrix(alpha, W):
    """A whole simulated free vibration (from HHT.start) is x_n = A^n x_0, and the radius
    fitted from that trajectory alone (least-squares A from successive states) is rho."""
    dt, n = 0.1, 40
    w = W / dt
    model = LinearModel(1.0, 0.0, w * w, 1.0, 0.5 * w)
    stepper = HHT(alpha=alpha)
    state = stepper.start(model, 0.0, *model.initial_state())
    scale = np.array([1.0, dt, dt * dt])
    X = [np.r_[state.q, state.v, state.a] * scale]
    for _ in range(n):
        state = stepper.step(model, state, dt)
        X.append(np.r_[state.q, state.v, state.a] * scale)
    X = np.array(X).T  # (3, n + 1)
    A = exact_hht.amplification_matrix(alpha, W)
    predicted = np.array([np.linalg.matrix_power(A, k) @ X[:, 0] for k in range(n + 1)]).T
    size = np.abs(X).max(axis=0)
    assert np.all(np.abs(X - predicted).max(axis=0) <= tol.AMPLIFICATION_RTOL * size)
    A_fit = X[:, 1:] @ np.linalg.pinv(X[:, :-1])
    rho_fit = float(np.abs(np.linalg.eigvals(A_fit)).max())
    rho_closed = float(np.abs(np.linalg.eigvals(A)).max())
    assert math.isclose(rho_fit, rho_closed, rel_tol=tol.RADIUS_FIT_RTOL)
    if W > 1e3:
        rtol = tol.RHO_INF_RTOL_TRIPLE_ROOT if alpha == -1.0 / 3.0 else tol.RHO_INF_RTOL
        assert math.isclose(rho_fit, exact_hht.spectral_radius_infinity(alpha), rel_tol=rtol)


@pytest.mark.parametrize("alpha", [0.0, -0.1, -1.0 / 3.0])
@pytest.mark.parametrize("W", [0.1, 1.0, 3.0])
def test_damping_ratio_and_period_elongation(alpha, W):
    xi_c, T_c = damping_and_period(principal_pair(exact_hht.amplification_matrix(alpha, W)), W)
    xi_m, T_m = damping_and_period(principal_pair(measured_amplification(alpha, W)), W)
    assert math.isclose(T_m, T_c, rel_tol=tol.AMPLIFICATION_RTOL)
    if alpha == 0.0:
        # trapezoidal rule: no algorithmic damping, wbar dt = 2 atan(W/2) exactly
        assert abs(xi_m) <= tol.ZERO_DAMPING_ATOL
        assert abs(xi_c) <= tol.ZERO_DAMPING_ATOL
        assert math.isclose(T_m, W / (2.0 * math.atan(W / 2.0)), rel_tol=tol.AMPLIFICATION_RTOL)
    else:
        assert xi_c > 0.0  # HHT with alpha < 0 dissipates
        assert math.isclose(xi_m, xi_c, rel_tol=tol.AMPLIFICATION_RTOL)
    assert T_m > 1.0  # all these schemes lengthen the period


def test_damping_grows_with_alpha_and_frequency():
    """Hilber et al.: dissipation is controlled by alpha and concentrated at high W."""
    xi = {
        (a, W): damping_and_period(principal_pair(measured_amplification(a, W)), W)[0]
        for a in (-0.1, -1.0 / 3.0)
        for W in (0.1, 1.0, 3.0)
    }
    for a in (-0.1, -1.0 / 3.0):
        assert xi[a, 0.1] < xi[a, 1.0] < xi[a, 3.0]
        assert xi[a, 0.1] < 1e-3  # low modes hardly touched: second-order accuracy
    for W in (0.1, 1.0, 3.0):
        assert xi[-0.1, W] < xi[-1.0 / 3.0, W]


# ------------------------------------------------------------------------------ energy


def test_trapezoidal_rule_conserves_energy_of_linear_system():
    m = np.array([1.0, 2.0, 0.5])
    k = np.array([100.0, 50.0, 200.0])  # ground - 1 - 2 - 3 chain, springs k1, k2, k3
    K = np.array([[k[0] + k[1], -k[1], 0.0], [-k[1], k[1] + k[2], -k[2]], [0.0, -k[2], k[2]]])
    M = np.diag(m)
    model = LinearModel(M, np.zeros((3, 3)), K, [0.1, -0.2, 0.3], [1.0, 0.0, -0.5])
    stepper = HHT(alpha=0.0)
    dt = 0.05  # w_max dt ~ 1.6: large steps, the conservation is structural, not accuracy

    def energy(s):
        return 0.5 * s.v @ M @ s.v + 0.5 * s.q @ K @ s.q

    state = stepper.start(model, 0.0, *model.initial_state())
    E0 = energy(state)
    worst = 0.0
    for _ in range(1000):
        state = stepper.step(model, state, dt)
        worst = max(worst, abs(energy(state) - E0))
    assert worst <= tol.ENERGY_CONSERVATION_RTOL * E0
    # and the test can fail: alpha < 0 dissipates visibly on the same run
    stepper = HHT(alpha=-0.1)
    state = stepper.start(model, 0.0, *model.initial_state())
    for _ in range(1000):
        state = stepper.step(model, state, dt)
    assert energy(state) < 0.9 * E0


def test_newmark_updates_hold_with_damping_and_forcing():
    """Each step satisfies the three defining equations (damped, forced SDOF)."""
    alpha = -0.2
    beta, gamma = (1 - alpha) ** 2 / 4, 0.5 - alpha
    m, c, k = 2.0, 0.3, 50.0
    model = LinearModel(m, c, k, 0.1, -0.4, force=lambda t: np.array([3.0 * math.sin(2.0 * t)]))
    stepper = HHT(alpha=alpha, tol=1e-13)
    s0 = stepper.start(model, 0.0, *model.initial_state())
    assert s0.a[0] == pytest.approx((0.0 - c * -0.4 - k * 0.1) / m, rel=1e-14)
    dt = 0.07
    for _ in range(5):
        s1 = stepper.step(model, s0, dt)
        assert s1.t == pytest.approx(s0.t + dt, rel=1e-15)
        q_pred = s0.q + dt * s0.v + dt**2 * ((0.5 - beta) * s0.a + beta * s1.a)
        v_pred = s0.v + dt * ((1 - gamma) * s0.a + gamma * s1.a)
        np.testing.assert_allclose(s1.q, q_pred, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(s1.v, v_pred, rtol=1e-14, atol=1e-15)
        f0, f1 = model.force(s0.t), model.force(s1.t)
        r0 = c * s0.v + k * s0.q - f0
        r1 = c * s1.v + k * s1.q - f1
        R = m * s1.a + (1 + alpha) * r1 - alpha * r0
        assert abs(R[0]) <= 1e-12 * (abs(m * s1.a[0]) + abs(k * s1.q[0]) + 3.0)
        s0 = s1


# ------------------------------------------------------------------------------- order


def paper_model() -> PaperModel:
    return PaperModel(config.load(PAPER_TOML, ["system.model=paper"]))


def reference_solution(model: PaperModel, t_end: float, method: str = "Radau") -> np.ndarray:
    """(q, v) at t_end from solve_ivp on M(q) a = f_ext - f_int (first-order form)."""
    n = model.ndof

    def rhs(t, y):
        q, v = y[:n], y[n:]
        ev = model.evaluate(t, q, v)
        return np.concatenate([v, (ev.f_ext - ev.f_int) / model.mass_diagonal(q)])

    def jac(t, y):  # the model's tangents: all Radau's Newton iterations need
        q, v = y[:n], y[n:]
        ev = model.evaluate(t, q, v)
        Minv = 1.0 / model.mass_diagonal(q)
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        J[n:, :n] = -Minv[:, None] * ev.K.toarray()
        J[n:, n:] = -Minv[:, None] * ev.C.toarray()
        return J

    kw = {"jac": jac} if method == "Radau" else {}
    sol = solve_ivp(
        rhs,
        (0.0, t_end),
        np.zeros(2 * n),
        method=method,
        rtol=tol.REF_RTOL,
        atol=tol.REF_ATOL,
        **kw,
    )
    assert sol.status == 0, sol.message
    return sol.y[:, -1]


def observed_orders(model, ref, t_end, alpha, dts):
    n = model.ndof
    errs = []
    for dt in dts:
        s = final_state(model, HHT(alpha=alpha, tol=tol.NEWTON_TOL_ORDER), dt, t_end)
        errs.append([abs(s.q[2] - ref[2]), abs(s.v[2] - ref[n + 2]), np.abs(s.q - ref[:n]).max()])
    errs = np.array(errs)
    slopes = [np.polyfit(np.log(dts), np.log(errs[:, j]), 1)[0] for j in range(3)]
    return np.array(slopes), errs


@pytest.fixture(scope="module")
def order_case():
    model = paper_model()
    t_end = 0.5  # the torque ramps up; the axial modes (up to ~5e3 rad/s) are excited
    return model, t_end, reference_solution(model, t_end)


@pytest.mark.parametrize("alpha", [0.0, -0.05])
def test_temporal_order_two_on_paper_model(order_case, alpha):
    model, t_end, ref = order_case
    dts = np.array([4e-3, 2e-3, 1e-3, 5e-4])
    slopes, errs = observed_orders(model, ref, t_end, alpha, dts)
    # vehicle position, vehicle velocity, whole q
    np.testing.assert_allclose(slopes, 2.0, atol=tol.ORDER_TOL)
    assert errs[-1, 0] < 1e-7  # finest error in metres: the asymptote is reached


@pytest.fixture(scope="module")
def ramp_case():
    model = paper_model()
    t_end = 2.0  # the whole acceleration ramp
    ref = reference_solution(model, t_end)
    # the reference itself, by a second (explicit) method
    assert np.abs(ref - reference_solution(model, t_end, method="DOP853")).max() < 1e-9
    return model, t_end, ref


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.0, -0.05, -0.3])
def test_temporal_order_two_over_the_ramp_slow(ramp_case, alpha):
    model, t_end, ref = ramp_case
    dts = np.array([4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4])
    slopes, _ = observed_orders(model, ref, t_end, alpha, dts)
    np.testing.assert_allclose(slopes, 2.0, atol=tol.ORDER_TOL)


# ------------------------------------------------------------------------------ newton


def test_single_iteration_budget_raises_convergence_error():
    model = LinearModel(1.0, 0.0, 100.0, 1.0, 0.0)
    stepper = HHT(alpha=-0.1, max_iterations=1)  # one correction, never checked
    state = stepper.start(model, 0.25, *model.initial_state())
    with pytest.raises(ConvergenceError) as exc:
        stepper.step(model, state, 0.01)
    err = exc.value
    assert err.t == pytest.approx(0.26) and err.iterations == 1 and err.residual > 0.0
    msg = str(err)
    assert "t = 0.26 s" in msg
    assert f"{err.residual:.3e}" in msg
    assert "after 1 iterations" in msg


def test_newton_divergence_on_softening_spring_raises():
    model = AtanSpring(k=1.0e4, v0=1.0e3)
    stepper = HHT(alpha=0.0)
    state = stepper.start(model, 0.0, *model.initial_state())
    # a modest step converges: the failure below is the step size, not the model
    ok = stepper.step(model, state, 1.0e-3)
    assert ok.iterations <= 5
    with pytest.raises(ConvergenceError) as exc:
        stepper.step(model, state, 1.0)
    err = exc.value
    assert isinstance(err, RuntimeError)
    assert err.iterations == stepper.max_iterations and err.residual > stepper.tol
    msg = str(err)
    assert "t = 1 s" in msg and f"{err.residual:.3e}" in msg
    assert f"after {stepper.max_iterations} iterations" in msg


def test_convergence_error_says_what_it_measured():
    """A singular iteration matrix stops Newton before a residual is measured: the message
    said "relative residual 0.000e+00 > tol"; a NaN residual is an overflow, for which a
    smaller step is no advice."""
    singular = str(ConvergenceError(0.5, 0.0, 3, 1e-8, reason="the iteration matrix is singular"))
    assert "0.000e+00" not in singular and "singular" in singular and "after 3 iter" in singular
    nan = str(ConvergenceError(0.5, float("nan"), 2, 1e-8))
    assert "the residual is nan" in nan and "overflowed" in nan and "solver.dt" not in nan
    plain = str(ConvergenceError(0.5, 2e-6, 20, 1e-8))
    assert "relative residual 2.000e-06 > tol 1.0e-08" in plain and "solver.dt" in plain


def test_alpha_outside_range_is_rejected():
    for alpha in (0.05, -0.34):
        with pytest.raises(ValueError, match="alpha"):
            HHT(alpha=alpha)
