"""HHT-alpha time integration (Hilber, Hughes & Taylor 1977) with Newton iterations.

Convention: Hilber's alpha in [-1/3, 0] (OpenSees' ``alpha`` is this alpha + 1).
With ``r(t, q, v) = f_int - f_ext`` the step from t_n to t_{n+1} = t_n + dt solves

    M(q_{n+1}) a_{n+1} + (1 + alpha) r(t_{n+1}, q_{n+1}, v_{n+1}) - alpha r_n = 0,
    q_{n+1} = q_n + dt v_n + dt^2 ((1/2 - beta) a_n + beta a_{n+1}),
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}),

gamma = (1 - 2 alpha)/2, beta = (1 - alpha)^2/4, for the unknown a_{n+1} by Newton's
method with the iteration matrix ``S = M + (1 + alpha)(gamma dt C + beta dt^2 K)``.
alpha = 0 is the trapezoidal rule; the spectral radius at infinite frequency is
(1 + alpha)/(1 - alpha).  See docs/theory.md, section 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from fem.model import Model
from solvers.linear import make_solver

__all__ = ["HHT", "State", "ConvergenceError"]


class ConvergenceError(RuntimeError):
    """Newton's method did not converge within the allowed iterations."""

    def __init__(
        self, t: float, residual: float, iterations: int, tol: float, reason: str = ""
    ) -> None:
        self.t, self.residual, self.iterations = t, residual, iterations
        self.tol, self.reason = tol, reason
        why = f" ({reason})" if reason else ""
        super().__init__(
            f"Newton did not converge at t = {t:.6g} s: relative residual {residual:.3e} "
            f"> tol {tol:.1e} after {iterations} iterations{why} (reduce solver.dt or raise "
            f"solver.max_iterations)"
        )

    def __reduce__(self):  # picklable, so that it crosses process boundaries (sweeps)
        return type(self), (self.t, self.residual, self.iterations, self.tol, self.reason)


@dataclass(frozen=True, slots=True)
class State:
    """The complete state at one instant: the only place simulation time lives.

    ``r`` is the force residual f_int - f_ext at (t, q, v), kept for the
    alpha-weighting of the next step.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    r: np.ndarray
    step: int = 0
    iterations: int = 0


def _iteration_matrix(
    M: sp.csc_matrix, C: sp.csc_matrix, K: sp.csc_matrix, cc: float, ck: float
) -> sp.csc_matrix:
    """M + cc C + ck K; when the three share one pattern, combine the data arrays."""
    if (M.indptr is C.indptr is K.indptr) and (M.indices is C.indices is K.indices):
        return sp.csc_matrix(
            (M.data + cc * C.data + ck * K.data, M.indices, M.indptr), shape=M.shape
        )
    S = (M + cc * C + ck * K).tocsc()
    S.sort_indices()
    return S


@dataclass
class HHT:
    """HHT-alpha stepper.

    Parameters
    ----------
    alpha : float
        Hilber's alpha in [-1/3, 0].
    tol : float
        Newton converges when ``|R| <= tol * scale``, R the alpha-weighted residual and
        scale the largest of |M a|, |f_int|, |f_ext|, |alpha r_n| (2-norms).
    max_iterations : int
    linear_solver : str
        ``"auto"`` (CHOLMOD if available), ``"cholmod"`` or ``"superlu"``.
    modified : bool
        Modified Newton: factorise the iteration matrix once per step, not per iteration.
    """

    alpha: float = -0.05
    tol: float = 1e-8
    max_iterations: int = 20
    linear_solver: str = "auto"
    modified: bool = False
    stats: dict = field(default_factory=lambda: {"steps": 0, "iterations": 0, "factorizations": 0})

    def __post_init__(self) -> None:
        if not -1.0 / 3.0 - 1e-12 <= self.alpha <= 0.0:
            raise ValueError(f"alpha = {self.alpha!r}: must be in [-1/3, 0]")
        self.solver = make_solver(self.linear_solver)
        self._work: dict[str, sp.csc_matrix] = {}

    @property
    def gamma(self) -> float:
        return 0.5 - self.alpha

    @property
    def beta(self) -> float:
        return 0.25 * (1.0 - self.alpha) ** 2

    @property
    def spectral_radius_infinity(self) -> float:
        return (1.0 + self.alpha) / (1.0 - self.alpha)

    def start(self, model: Model, t: float, q: np.ndarray, v: np.ndarray) -> State:
        """Initial state with the consistent acceleration ``a0 = -M^{-1} r(t0, q0, v0)``."""
        return self.restart(
            model, State(t=t, q=q.copy(), v=v.copy(), a=np.zeros_like(q), r=np.zeros_like(q))
        )

    def restart(self, model: Model, state: State, keep_acceleration: bool = False) -> State:
        """Recompute r at ``state`` (after a remesh, say) and, unless
        ``keep_acceleration``, the consistent acceleration ``-M^{-1} r``."""
        if getattr(model, "pattern", None) is not None:
            f_int, f_ext, _, _ = model.evaluate_data(state.t, state.q, state.v)
        else:
            ev = model.evaluate(state.t, state.q, state.v)
            f_int, f_ext = ev.f_int, ev.f_ext
        r = f_int - f_ext
        if keep_acceleration:
            return replace(state, r=r)
        M = model.mass_matrix(state.q)
        self.solver.factorize(M)
        a = self.solver.solve(-r)
        return replace(state, a=a, r=r)

    def _matrix(self, slot: str, pattern: tuple, data: np.ndarray) -> sp.csc_matrix:
        """A CSC matrix on ``pattern`` kept between steps, its data overwritten in place
        (no sparse-object construction in the loop; CHOLMOD sees the same pattern)."""
        A = self._work.get(slot)
        if A is None or A.indptr is not pattern[0] or A.indices is not pattern[1]:
            n = len(pattern[0]) - 1
            A = sp.csc_matrix((data.copy(), pattern[1], pattern[0]), shape=(n, n))
            A.indptr, A.indices = pattern  # keep the very same index arrays
            self._work[slot] = A
        else:
            A.data[:] = data
        return A

    def advance(self, model: Model, state: State, dt: float, cutbacks: int = 4) -> State:
        """Advance by ``dt``, robustly: if Newton fails, retry with full Newton, then
        in two half steps (recursively, at most ``cutbacks`` halvings).

        Non-smooth events (an element going slack) are what usually needs this.  Raises
        :class:`ConvergenceError` when even ``dt / 2**cutbacks`` fails.
        """
        try:
            return self.step(model, state, dt)
        except ConvergenceError as first:
            if self.modified:
                self.modified = False
                try:
                    return self.step(model, state, dt)
                except ConvergenceError:
                    pass
                finally:
                    self.modified = True
            if cutbacks == 0:
                raise first from None
            self.stats["cutbacks"] = self.stats.get("cutbacks", 0) + 1
            half = self.advance(model, state, 0.5 * dt, cutbacks - 1)
            out = self.advance(model, half, 0.5 * dt, cutbacks - 1)
            return replace(out, step=state.step + 1)

    def step(self, model: Model, state: State, dt: float) -> State:
        """Advance ``state`` by ``dt``; raise :class:`ConvergenceError` if Newton fails."""
        al, be, ga = self.alpha, self.beta, self.gamma
        t1 = state.t + dt
        q_pred = state.q + dt * state.v + dt * dt * (0.5 - be) * state.a
        v_pred = state.v + dt * (1.0 - ga) * state.a
        a = state.a.copy()  # predictor: constant acceleration
        cc, ck = (1.0 + al) * ga * dt, (1.0 + al) * be * dt * dt
        pattern = getattr(model, "pattern", None)
        res = np.inf
        for it in range(1, self.max_iterations + 1):
            q = q_pred + be * dt * dt * a
            v = v_pred + ga * dt * a
            try:
                if pattern is not None:
                    f_int, f_ext, Kd, Cd = model.evaluate_data(t1, q, v)
                    Md = model.mass_data(q)
                    Ma = self._matrix("M", pattern, Md) @ a
                else:
                    ev = model.evaluate(t1, q, v)
                    f_int, f_ext = ev.f_int, ev.f_ext
                    M = model.mass_matrix(q)
                    Ma = M @ a
            except ValueError as exc:  # an iterate left the model's domain
                raise ConvergenceError(t1, res, it, self.tol, reason=str(exc)) from None
            r = f_int - f_ext
            R = Ma + (1.0 + al) * r - al * state.r
            # scale: the largest force in the weighted balance, the alpha-term included
            # (it dominates the stiff modes when omega dt >> 1)
            scale = max(
                np.linalg.norm(Ma),
                np.linalg.norm(f_int),
                np.linalg.norm(f_ext),
                abs(al) * np.linalg.norm(state.r),
                1e-30,
            )
            res = np.linalg.norm(R) / scale
            if res <= self.tol and it > 1:
                self.stats["steps"] += 1
                self.stats["iterations"] += it - 1
                return State(t=t1, q=q, v=v, a=a, r=r, step=state.step + 1, iterations=it - 1)
            if it == 1 or not self.modified:
                if pattern is not None:
                    S = self._matrix("S", pattern, Md + cc * Cd + ck * Kd)
                else:
                    S = _iteration_matrix(M, ev.C, ev.K, cc, ck)
                self.solver.factorize(S)
                self.stats["factorizations"] += 1
            a = a - self.solver.solve(R)
        raise ConvergenceError(t1, res, self.max_iterations, self.tol)
