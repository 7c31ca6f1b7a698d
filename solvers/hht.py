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

This module is the only place where a state is advanced by a step: :func:`step` (one
HHT-alpha step), :func:`advance` (a step made robust by a full-Newton retry and step
halving) and :func:`start` (the consistent initial acceleration).  They are templates:
:func:`instantiate` binds them to a model's ``evaluate`` kernel and a linear solver's
``factor``/``solve`` and compiles them with Numba (docs/theory.md, section 4.2); the
compiled run loop (:mod:`solvers.loop`) is made the same way.  Interpreted, the very same
code objects serve :class:`HHT` (models given as Python objects, e.g. the small systems
of the tests) and the ``python`` backend (debugging).
"""

from __future__ import annotations

import math
import types as _types
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

# jitcache also sets up Numba's cache (its folder, the fast load) before any kernel
from jitcache import code_digest

__all__ = [
    "HHT",
    "State",
    "Work",
    "ConvergenceError",
    "STATUS",
    "newmark_parameters",
    "step",
    "advance",
    "start",
    "instantiate",
    "code_digest",
    "work_arrays",
]

# status codes of step/advance/start (and of the run loop)
OK, NOT_CONVERGED, DOMAIN, SINGULAR = 0, 1, 2, 3
STATUS = {
    OK: "converged",
    NOT_CONVERGED: "Newton did not converge",
    DOMAIN: "an iterate left the model's domain",
    SINGULAR: "the iteration matrix is singular",
}


class ConvergenceError(RuntimeError):
    """Newton's method did not converge within the allowed iterations."""

    def __init__(
        self, t: float, residual: float, iterations: int, tol: float, reason: str = ""
    ) -> None:
        self.t, self.residual, self.iterations = t, residual, iterations
        self.tol, self.reason = tol, reason
        why = f" ({reason})" if reason else ""
        advice = "(reduce solver.dt or raise solver.max_iterations)"
        if not math.isfinite(residual):  # an overflow: no step size helps
            what = f"the residual is {residual} after {iterations} iterations{why}"
            advice = "(the state overflowed: look for an input of extreme size)"
        elif reason and residual == 0.0:  # stopped before a residual was measured
            what = f"after {iterations} iterations{why}"
        else:
            what = (
                f"relative residual {residual:.3e} > tol {tol:.1e} after {iterations} "
                f"iterations{why}"
            )
        super().__init__(f"Newton did not converge at t = {t:.6g} s: {what} {advice}")

    def __reduce__(self):  # picklable, so that it crosses process boundaries (sweeps)
        return type(self), (self.t, self.residual, self.iterations, self.tol, self.reason)


class Work(NamedTuple):
    """State and scratch arrays of a step (one allocation per run).

    ``q, v, a, r`` are the state at the start of a step (r = f_int - f_ext there, kept
    for the alpha-weighting); a step leaves its result in ``q1, v1, a1, r1`` and
    :func:`advance` copies it into the state when the step is accepted.  ``K, C, M`` are
    the data arrays of the tangents and the mass on the model's pattern.
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    r: np.ndarray
    q1: np.ndarray
    v1: np.ndarray
    a1: np.ndarray
    r1: np.ndarray
    qp: np.ndarray  # predictors
    vp: np.ndarray
    f_int: np.ndarray
    f_ext: np.ndarray
    Ma: np.ndarray
    R: np.ndarray  # the weighted residual
    x: np.ndarray  # a Newton correction
    K: np.ndarray
    C: np.ndarray
    M: np.ndarray
    comp: np.ndarray  # (ndof,) int64: the connected subsystem of each DOF
    norms: np.ndarray  # (n_comp, 6): squared norms per subsystem (5: its force floor)
    # (2,) int64, set by a model's after_step: [0] to restart the history; [1] = s + 1 to
    # give span s another element count (solvers.loop.Integrator._recount)
    restart: np.ndarray
    # the factorisation held by the linear solver: (1 if valid, cc, ck) of S = M + cc C +
    # ck K; ``linear[0] = 1`` (the model's K, C, M are constant) lets a step reuse it
    fact: np.ndarray
    linear: np.ndarray


def work_arrays(
    ndof: int,
    nnz: int,
    comp: np.ndarray | None = None,
    linear: bool = False,
    floor: np.ndarray | None = None,
) -> Work:
    """A :class:`Work` of zeros for ``ndof`` DOFs and ``nnz`` pattern entries; ``comp``
    labels the subsystems that Newton's test treats apart (default: one); ``linear``:
    the model's K, C and M are constant, so a factorisation is reused while dt is;
    ``floor`` (ndof,): a force each DOF's equations carry even when they cancel (a
    cable's pretension, N), whose largest over a subsystem is a floor of its scale in
    Newton's test (``norms[:, 5]``, squared; see :func:`step`)."""
    vec = [np.zeros(ndof) for _ in range(15)]
    comp = np.zeros(ndof, dtype=np.int64) if comp is None else np.asarray(comp, dtype=np.int64)
    n_comp = int(comp.max()) + 1 if ndof else 1
    norms = np.zeros((n_comp, 6))
    if floor is not None and ndof:
        np.maximum.at(norms[:, 5], comp, np.asarray(floor, dtype=float) ** 2)
    return Work(
        *vec, np.zeros(nnz), np.zeros(nnz), np.zeros(nnz), comp, norms,
        np.zeros(2, dtype=np.int64), np.zeros(3), np.full(1, int(linear), dtype=np.int64),
    )  # fmt: skip


# the kernels a template calls, bound per model by instantiate()
EVALUATE = FACTOR = SOLVE = None


@njit(cache=True)
def newmark_parameters(alpha):
    """(beta, gamma) of HHT-alpha in Hilber's convention."""
    return 0.25 * (1.0 - alpha) ** 2, 0.5 - alpha


def step(m, ls, w, t0, dt, alpha, tol, max_it, modified):
    """One HHT-alpha step of size ``dt`` from the state in ``w`` at ``t0``.

    A template (see :func:`instantiate`): ``EVALUATE`` is the model's kernel on its data
    ``m``, ``FACTOR``/``SOLVE`` the linear solver's on ``ls``.  Newton on a_{n+1} from the
    constant-acceleration
    predictor; converged when, in every subsystem (``w.comp``: the connected components
    of the pattern), ``|R| <= tol * scale`` after at least one correction, scale the
    largest of |M a|, |f_int|, |f_ext|, |alpha r_n| of that subsystem (2-norms: the
    alpha-term dominates the stiff modes when omega dt >> 1) and of its force floor
    (``norms[c, 5]``: the pretension its cable carries, which cancels node by node; a
    damped span held by anchors came to rest with every other term decaying to zero
    while the residual kept the round-off of its element forces, ~eps T0, and Newton
    failed).  A subsystem's answer thus does not depend on the forces of another one it
    is not coupled to.  ``modified``:
    factorise once, on the first iteration.  Returns (status, corrections, relative
    residual: the largest over the subsystems); on status OK the result is in
    ``w.q1, w.v1, w.a1, w.r1``.
    """
    beta, gamma = newmark_parameters(alpha)
    t1 = t0 + dt
    n = w.q.shape[0]
    bdt2, gdt = beta * dt * dt, gamma * dt
    nrm = w.norms
    # One subsystem (the usual case): the squared norms are summed in registers, in the
    # same order as through nrm[comp[i]], whose store-to-load round trips made these
    # loops latency-bound (the same bits; docs/performance.md).
    single = nrm.shape[0] == 1
    nrm[:, 4] = 0.0
    # the predictor (constant acceleration) and the first iterate, in one pass; each
    # correction below updates a1 and the next iterate in one pass too (the same
    # operations in the same order as in separate passes: the same bits)
    s4 = 0.0
    for i in range(n):
        qp = w.q[i] + dt * w.v[i] + dt * dt * (0.5 - beta) * w.a[i]
        vp = w.v[i] + dt * (1.0 - gamma) * w.a[i]
        a1 = w.a[i]
        w.qp[i], w.vp[i], w.a1[i] = qp, vp, a1
        w.q1[i] = qp + bdt2 * a1
        w.v1[i] = vp + gdt * a1
        s4 += w.r[i] * w.r[i]
    if single:
        nrm[0, 4] = s4
    else:
        for i in range(n):
            nrm[w.comp[i], 4] += w.r[i] * w.r[i]
    cc = (1.0 + alpha) * gdt
    ck = (1.0 + alpha) * bdt2
    # a linear model's factorisation of this very S is still held: no assembly, no factor
    reuse = w.linear[0] != 0 and w.fact[0] == 1.0 and w.fact[1] == cc and w.fact[2] == ck
    res = np.inf
    for it in range(1, max_it + 1):
        matrices = (it == 1 or not modified) and not reuse
        if EVALUATE(m, t1, w.q1, w.v1, w.a1, w.f_int, w.f_ext, w.Ma, w.K, w.C, w.M, matrices):
            return DOMAIN, it - 1, res
        nrm[:, :4] = 0.0
        if single:
            s0 = s1 = s2 = s3 = 0.0
            for i in range(n):
                r1 = w.f_int[i] - w.f_ext[i]
                w.r1[i] = r1
                R = w.Ma[i] + (1.0 + alpha) * r1 - alpha * w.r[i]
                w.R[i] = R
                s0 += w.Ma[i] * w.Ma[i]
                s1 += w.f_int[i] * w.f_int[i]
                s2 += w.f_ext[i] * w.f_ext[i]
                s3 += R * R
            nrm[0, 0], nrm[0, 1], nrm[0, 2], nrm[0, 3] = s0, s1, s2, s3
        else:
            for i in range(n):
                r1 = w.f_int[i] - w.f_ext[i]
                w.r1[i] = r1
                R = w.Ma[i] + (1.0 + alpha) * r1 - alpha * w.r[i]
                w.R[i] = R
                c = w.comp[i]
                nrm[c, 0] += w.Ma[i] * w.Ma[i]
                nrm[c, 1] += w.f_int[i] * w.f_int[i]
                nrm[c, 2] += w.f_ext[i] * w.f_ext[i]
                nrm[c, 3] += R * R
        res = 0.0
        for c in range(nrm.shape[0]):
            scale = max(
                np.sqrt(nrm[c, 0]),
                np.sqrt(nrm[c, 1]),
                np.sqrt(nrm[c, 2]),
                abs(alpha) * np.sqrt(nrm[c, 4]),
                np.sqrt(nrm[c, 5]),
            )
            res = max(res, np.sqrt(nrm[c, 3]) / max(scale, 1e-30))
        if res <= tol and it > 1:
            return OK, it - 1, res
        if matrices:
            w.fact[0] = 0.0
            if FACTOR(ls, w.M, w.C, w.K, cc, ck):
                return SINGULAR, it - 1, res
            w.fact[0], w.fact[1], w.fact[2] = 1.0, cc, ck
        SOLVE(ls, w.R, w.x)
        for i in range(n):
            a1 = w.a1[i] - w.x[i]
            w.a1[i] = a1
            w.q1[i] = w.qp[i] + bdt2 * a1
            w.v1[i] = w.vp[i] + gdt * a1
    return NOT_CONVERGED, max_it, res


def _accept(w):
    for i in range(w.q.shape[0]):
        w.q[i] = w.q1[i]
        w.v[i] = w.v1[i]
        w.a[i] = w.a1[i]
        w.r[i] = w.r1[i]


def advance(m, ls, w, t0, dt, alpha, tol, max_it, modified, cutbacks):
    """Advance the state in ``w`` from ``t0`` by ``dt``, robustly.

    A step that fails is retried with full Newton (if it was modified), then split in
    two halves, recursively, at most ``cutbacks`` times (non-smooth events such as an
    element going slack are what usually needs it).  Written as a loop over positions
    in units of ``dt / 2**cutbacks``: after an accepted piece the next one is as large as
    the position allows (the second half of a halved step is tried whole).

    Returns (status, corrections, pieces, residual, t_fail): corrections counts every
    Newton correction made, failed attempts included; on failure the state in ``w`` is
    that of the last accepted piece, at ``t_fail`` minus the failed piece.
    """
    total = 1 << cutbacks
    pos = 0
    level = 0
    corrections = 0
    pieces = 0
    res = 0.0
    while pos < total:
        size = total >> level
        t = t0 + dt * pos / total
        h = dt * size / total
        status, k, res = step(m, ls, w, t, h, alpha, tol, max_it, modified)
        corrections += k
        if status != OK and modified:
            status, k, res = step(m, ls, w, t, h, alpha, tol, max_it, False)
            corrections += k
        if status == OK:
            _accept(w)
            pos += size
            pieces += 1
            level = 0
            while pos < total and pos % (total >> level) != 0:
                level += 1
        elif level == cutbacks:
            return status, corrections, pieces, res, t + h
        else:
            level += 1
    return OK, corrections, pieces, res, t0 + dt


def start(m, ls, w, t0):
    """Fill ``w.r`` and the consistent acceleration ``w.a = -M^{-1} r`` at (t0, w.q, w.v).

    Returns a status (OK, DOMAIN or SINGULAR).
    """
    w.a[:] = 0.0
    if EVALUATE(m, t0, w.q, w.v, w.a, w.f_int, w.f_ext, w.Ma, w.K, w.C, w.M, True):
        return DOMAIN
    for i in range(w.r.shape[0]):
        w.r[i] = w.f_int[i] - w.f_ext[i]
        w.R[i] = -w.r[i]
    w.fact[0] = 0.0
    if FACTOR(ls, w.M, w.C, w.K, 0.0, 0.0):
        return SINGULAR
    w.fact[0], w.fact[1], w.fact[2] = 1.0, 0.0, 0.0
    SOLVE(ls, w.R, w.a)
    return OK


TEMPLATES = (_accept, step, advance, start)
# templates compiled into their callers (inline="always") instead of called: a compiled
# call costs about 6 ns per array it is handed (named tuples' fields included), and
# run_chunk -> advance -> step pass the model's, the solver's and the work arrays (some
# 85).  Measured (the fastest of several runs; single runs vary by 30 % here): 14.8 -> 14.2
# us per step for the 160-element tip-mass bar, 7.2 -> 6.5 for 10 elements; the cold
# compilation of a run is no slower (75 against 88 s).
INLINED = ("_accept", "step", "advance", "_record")


def instantiate(templates, bindings: dict, tag: str, compiled: bool) -> dict:
    """Functions made from ``templates`` whose globals also hold ``bindings`` (the kernels:
    EVALUATE, AUDIT, AFTER_STEP, RECORD, FACTOR, SOLVE) and each other.

    Compiled, each is a Numba function named ``<name>__<tag>`` (its own entry in the
    on-disk cache) that calls the kernels directly, so that they are compiled and
    optimised together; interpreted, the same code objects run in Python (the ``python``
    backend, and :class:`HHT` for models given as Python objects).
    """
    g: dict = {}
    for f in templates:
        g.update(f.__globals__)
    g.update(bindings)
    out = {}
    for f in templates:
        fn = _types.FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__)
        fn.__qualname__ = f"{f.__name__}__{tag}"
        fn.__module__, fn.__doc__ = f.__module__, f.__doc__
        # nogil: a run's chunk is computed while the previous one is written (studies.run);
        # _nrt=False: the templates allocate nothing (their copies are loops), so none of
        # the arrays they hand on is reference-counted (docs/theory.md, 4.2)
        opts = {"inline": "always"} if f.__name__ in INLINED else {}
        out[f.__name__] = njit(cache=True, nogil=True, _nrt=False, **opts)(fn) if compiled else fn
    g.update(out)  # the templates call one another by these names
    return out


# ---------------------------------------------------------------- Python models (tests)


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


class _Box:
    """A slot for a sparse matrix in an interpreted step's workspace."""

    __slots__ = ("value",)

    def __init__(self) -> None:
        self.value = None


def _python_evaluate(model, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """The ``evaluate`` kernel of a model given as a :class:`fem.model.Model` object."""
    try:
        ev = model.evaluate(t, q, v)
        Mq = model.mass_matrix(q)
    except ValueError:  # an iterate left the model's domain
        return DOMAIN
    f_int[:] = ev.f_int
    f_ext[:] = ev.f_ext
    Ma[:] = Mq @ a
    K.value, C.value, M.value = ev.K, ev.C, Mq
    return 0


def _sparse_factor(solver, M, C, K, cc, ck):
    """The ``factor`` kernel on sparse matrices (CHOLMOD, or SuperLU)."""
    import scipy.sparse as sp

    from solvers.linear import LinearSolverError

    M, C, K = M.value, C.value, K.value
    if cc == 0.0 and ck == 0.0:
        S = M
    else:
        S = (M + cc * C + ck * K).tocsc()
        S.sort_indices()
    try:
        solver.factorize(sp.csc_matrix(S))
    except LinearSolverError:
        return SINGULAR
    return 0


def _sparse_solve(solver, r, x):
    x[:] = solver.solve(r)
    return 0


@dataclass
class HHT:
    """HHT-alpha for a model given as a Python object (:class:`fem.model.Model`).

    The steps are :func:`step` and :func:`advance` run by the interpreter, with the
    model's ``evaluate``/``mass_matrix`` and CHOLMOD (or SuperLU) as the kernels.  The
    run loop of the project's models is :mod:`solvers.loop`; this class serves models
    without kernels, such as the small analytical systems of the tests.

    Parameters
    ----------
    alpha : float
        Hilber's alpha in [-1/3, 0].
    tol : float
        Newton converges when ``|R| <= tol * scale`` (see :func:`step`).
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
        from solvers.linear import make_solver

        self.solver = make_solver(self.linear_solver)

    @property
    def gamma(self) -> float:
        return 0.5 - self.alpha

    @property
    def beta(self) -> float:
        return 0.25 * (1.0 - self.alpha) ** 2

    @property
    def spectral_radius_infinity(self) -> float:
        return (1.0 + self.alpha) / (1.0 - self.alpha)

    def _work(self, model, state: State) -> Work:
        n = model.ndof
        vec = [np.zeros(n) for _ in range(15)]
        w = Work(
            *vec, _Box(), _Box(), _Box(), np.zeros(n, dtype=np.int64), np.zeros((1, 6)),
            np.zeros(1, dtype=np.int64), np.zeros(3), np.zeros(1, dtype=np.int64),
        )  # fmt: skip
        w.q[:], w.v[:], w.a[:], w.r[:] = state.q, state.v, state.a, state.r
        return w

    def _functions(self, model) -> dict:
        """The step functions bound to ``model`` (interpreted, with Python kernels)."""
        if getattr(self, "_bound", (None,))[0] is not model:

            def evaluate(m, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices):
                return _python_evaluate(model, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices)

            def factor(ls, M, C, K, cc, ck):
                self.stats["factorizations"] += 1
                return _sparse_factor(ls, M, C, K, cc, ck)

            fns = instantiate(
                TEMPLATES,
                {"EVALUATE": evaluate, "FACTOR": factor, "SOLVE": _sparse_solve},
                "python",
                compiled=False,
            )
            self._bound = (model, fns)
        return self._bound[1]

    def start(self, model, t: float, q: np.ndarray, v: np.ndarray) -> State:
        """Initial state with the consistent acceleration ``a0 = -M^{-1} r(t0, q0, v0)``."""
        z = np.zeros_like(q, dtype=float)
        w = self._work(model, State(t=t, q=q, v=v, a=z, r=z))
        status = self._functions(model)["start"](None, self.solver, w, t)
        if status != OK:
            raise ConvergenceError(t, np.nan, 0, self.tol, reason=STATUS[status])
        return State(t=t, q=w.q.copy(), v=w.v.copy(), a=w.a.copy(), r=w.r.copy())

    def _result(self, state: State, w: Work, t: float, iterations: int) -> State:
        return State(
            t=t,
            q=w.q.copy(),
            v=w.v.copy(),
            a=w.a.copy(),
            r=w.r.copy(),
            step=state.step + 1,
            iterations=iterations,
        )

    def step(self, model, state: State, dt: float) -> State:
        """Advance ``state`` by ``dt``; raise :class:`ConvergenceError` if Newton fails."""
        w = self._work(model, state)
        fns = self._functions(model)
        status, k, res = fns["step"](
            None, self.solver, w, state.t, dt, self.alpha, self.tol, self.max_iterations,
            self.modified,
        )  # fmt: skip
        if status != OK:
            reason = "" if status == NOT_CONVERGED else STATUS[status]
            raise ConvergenceError(state.t + dt, res, k, self.tol, reason=reason)
        fns["_accept"](w)
        self.stats["steps"] += 1
        self.stats["iterations"] += k
        return self._result(state, w, state.t + dt, k)

    def advance(self, model, state: State, dt: float, cutbacks: int = 4) -> State:
        """Advance by ``dt`` with the retries of :func:`advance`; raise
        :class:`ConvergenceError` when even ``dt / 2**cutbacks`` fails."""
        w = self._work(model, state)
        status, k, pieces, res, t_fail = self._functions(model)["advance"](
            None, self.solver, w, state.t, dt, self.alpha, self.tol, self.max_iterations,
            self.modified, cutbacks,
        )  # fmt: skip
        if status != OK:
            reason = "" if status == NOT_CONVERGED else STATUS[status]
            raise ConvergenceError(t_fail, res, k, self.tol, reason=reason)
        self.stats["steps"] += pieces
        self.stats["iterations"] += k
        if pieces > 1:
            self.stats["cutbacks"] = self.stats.get("cutbacks", 0) + pieces - 1
        return self._result(state, w, state.t + dt, k)
