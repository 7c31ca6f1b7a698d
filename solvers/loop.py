"""The run loop: a model's kernels stepped in time, in compiled chunks.

:func:`run_chunk` is the whole time loop, written once and compiled (Numba) for each
model: it advances the state by :func:`solvers.hht.advance` step after step,
integrates the energy audit, lets the model remesh after each step (and restarts the
step history when it did) and records every ``every``-th step through the model's
``record`` kernel, until the run ends or the chunk is full.  :class:`Integrator` is
the Python side: it builds the work arrays once, specialises the loop for the
model's types and runs it chunk by chunk; the caller writes a chunk's records, looks
at signals and at the audit (while the next chunks run: the compiled loop releases the
GIL, and the buffers of three chunks are used in turn).  Memory is that of three
chunks, whatever the run's length.

The energy audit integrates, with the trapezoidal rule over every step, the power of
each source the model reports and compares the change of stored energy with the
cumulative work (both from the model's ``audit`` kernel):

    residual(t) = [E(t) - E(0)] - sum_k W_k(t)

Energy changes at remeshes (the transfer of fields to a new mesh is conservative in
mass and momentum, not exactly in energy) are counted as a work term ``remesh`` of
their own, so that the residual measures the time integration alone.

The loop and the step are templates bound to each model's kernels
(:func:`solvers.hht.instantiate`, docs/theory.md, section 4.2): compiled once per model
and code version, kept in Numba's on-disk cache, with the kernels called directly.
"""

from __future__ import annotations

import time as _time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from solvers import banded
from solvers import hht as _hht
from solvers.hht import (
    DOMAIN,
    OK,
    SINGULAR,
    STATUS,
    ConvergenceError,
    State,
    code_digest,
    instantiate,
    work_arrays,
)

__all__ = [
    "Settings",
    "Integrator",
    "Chunk",
    "Audit",
    "Snapshot",
    "run_chunk",
    "simulate",
    "final_state",
    "histories",
]

# integer parameters and results of run_chunk (ipar); float ones (fpar)
I_STEP, I_NSTEPS, I_NMAX, I_EVERY, I_MAXIT, I_MODIFIED, I_CUTBACKS, I_AUDIT = range(8)
I_STARTED, I_NREC, I_NEV, I_STATUS, I_CORR, I_PIECES, I_RESUME = range(8, 15)
N_IPAR = 15
F_DT, F_T0, F_ALPHA, F_TOL, F_RES, F_TFAIL = range(6)
N_FPAR = 6
# chunk buffer sets used in turn: one being written, one waiting, one being computed
N_BUFFERS = 3


class AuditArrays(NamedTuple):
    energy: np.ndarray  # (n_energy,) J, at the last state
    power: np.ndarray  # (n_power,) W, scratch
    power_prev: np.ndarray  # (n_power,) W, at the last state
    work: np.ndarray  # (n_power + 1,) J, cumulative; the last is the remesh term
    energy0: np.ndarray  # (1,) J, stored energy at t0


class Buffers(NamedTuple):
    """One chunk's records and events."""

    t: np.ndarray  # (cap,) s
    corrections: np.ndarray  # (cap,) Newton corrections of the recorded step
    rec: np.ndarray  # (cap, width) the model's record rows
    work: np.ndarray  # (cap, n_power + 1) J
    energy: np.ndarray  # (cap, n_energy) J
    events: np.ndarray  # (cap_ev, event width)


# the kernels and step functions a template calls, bound per model by instantiate()
EVALUATE = AUDIT = AFTER_STEP = RECORD = start = advance = None


def _record(m, w, aud, out, ipar, t, corrections):
    k = ipar[I_NREC]
    out.t[k] = t
    out.corrections[k] = corrections
    RECORD(m, t, w.q, w.v, w.a, out.rec[k])
    for i in range(aud.work.shape[0]):
        out.work[k, i] = aud.work[i]
    for i in range(aud.energy.shape[0]):
        out.energy[k, i] = aud.energy[i]
    ipar[I_NREC] = k + 1


def run_chunk(m, ls, w, fpar, ipar, aud, out):
    """Advance the run by at most ``ipar[I_NMAX]`` steps (see the module docstring).

    A template (:func:`solvers.hht.instantiate`): EVALUATE, AUDIT, AFTER_STEP and RECORD
    are the model's kernels on its data ``m``, FACTOR and SOLVE the linear solver's on
    ``ls``; ``w`` the state and work arrays; ``aud`` the audit accumulators; ``out`` the
    chunk's buffers.
    The first call starts the run (consistent acceleration, audit at t0, the record at
    t0).  On return ``ipar`` holds the step reached, the records and events written and
    the status; on a failed step ``fpar`` holds its time and last residual, and the
    state is that of the last accepted step.
    """
    dt, t_start, alpha, tol = fpar[F_DT], fpar[F_T0], fpar[F_ALPHA], fpar[F_TOL]
    n_steps, every = ipar[I_NSTEPS], ipar[I_EVERY]
    max_it, modified, cutbacks = ipar[I_MAXIT], ipar[I_MODIFIED] != 0, ipar[I_CUTBACKS]
    do_audit = ipar[I_AUDIT] != 0
    if ipar[I_RESUME] == 0:  # else the same chunk goes on after a recount (Integrator)
        ipar[I_NREC] = 0
        ipar[I_NEV] = 0
    ipar[I_STATUS] = OK
    if ipar[I_STARTED] == 0:
        status = start(m, ls, w, t_start)
        if status != OK:
            ipar[I_STATUS] = status
            fpar[F_TFAIL] = t_start
            return
        if do_audit:
            AUDIT(m, t_start, w.q, w.v, aud.energy, aud.power_prev)
            e_sum = 0.0  # a loop, not .sum(): docs/performance.md, start-up
            for k in range(aud.energy.shape[0]):
                e_sum += aud.energy[k]
            aud.energy0[0] = e_sum
        ipar[I_STARTED] = 1
        _record(m, w, aud, out, ipar, t_start, 0)
    n_ev = ipar[I_NEV]
    for _ in range(ipar[I_NMAX]):
        n = ipar[I_STEP]
        if n >= n_steps:
            break
        t0 = t_start + n * dt
        status, corr, pieces, res, t_fail = advance(
            m, ls, w, t0, dt, alpha, tol, max_it, modified, cutbacks
        )
        ipar[I_CORR] += corr
        ipar[I_PIECES] += pieces
        if status != OK:
            ipar[I_STATUS] = status
            fpar[F_RES] = res
            fpar[F_TFAIL] = t_fail
            break
        n += 1
        ipar[I_STEP] = n
        t1 = t_start + n * dt  # on the grid: long runs do not drift
        if do_audit:
            AUDIT(m, t1, w.q, w.v, aud.energy, aud.power)
            for k in range(aud.power.shape[0]):
                aud.work[k] += 0.5 * dt * (aud.power_prev[k] + aud.power[k])
                aud.power_prev[k] = aud.power[k]
        n_before = n_ev
        w.restart[0] = 0
        n_ev = AFTER_STEP(m, t1, w.q, w.v, w.a, out.events, n_ev, n, w.restart)
        if n_ev > n_before or w.restart[0]:
            # remeshed, or a sampled input changed: restart the step history (r_n) here
            EVALUATE(m, t1, w.q, w.v, w.a, w.f_int, w.f_ext, w.Ma, w.K, w.C, w.M, False)
            for i in range(w.r.shape[0]):
                w.r[i] = w.f_int[i] - w.f_ext[i]
            if do_audit:
                before = 0.0
                for k in range(aud.energy.shape[0]):
                    before += aud.energy[k]
                AUDIT(m, t1, w.q, w.v, aud.energy, aud.power_prev)
                after = 0.0
                for k in range(aud.energy.shape[0]):
                    after += aud.energy[k]
                aud.work[aud.work.shape[0] - 1] += after - before
        if n % every == 0 or n == n_steps:
            _record(m, w, aud, out, ipar, t1, corr)
        if w.restart[1] != 0:
            break  # the model asks for a mesh of another size: Integrator._recount
    ipar[I_NEV] = n_ev


# ------------------------------------------------------------------------ Python side


@dataclass(frozen=True, kw_only=True)
class Settings:
    """Time-integration settings of a run (from ``cfg.solver`` and ``cfg.output``)."""

    dt: float  # s
    t_end: float  # s
    alpha: float = -0.05
    tol: float = 1e-8
    max_iterations: int = 20
    modified: bool = True
    cutbacks: int = 4  # at most dt / 2**cutbacks
    audit: bool = True
    every: int = 1
    backend: str = "compiled"  # or "python": the same loop, interpreted (debugging)
    t0: float = 0.0

    @property
    def n_steps(self) -> int:
        return int(round((self.t_end - self.t0) / self.dt))

    @classmethod
    def from_config(cls, cfg, **overrides) -> Settings:
        s = cfg.solver
        kw = dict(
            dt=s.dt,
            t_end=s.t_end,
            alpha=s.alpha,
            tol=s.newton_tol,
            max_iterations=s.max_iterations,
            modified=s.newton == "modified",
            audit=cfg.output.energy_audit,
            every=cfg.output.every,
            backend=s.backend,
        )
        return cls(**(kw | overrides))


@dataclass
class Chunk:
    """What one call of the loop produced.  The arrays are views of the loop's buffers:
    valid until the next call (copy what must outlive it)."""

    t: np.ndarray  # (k,) s, record times
    corrections: np.ndarray  # (k,) Newton corrections of each recorded step
    records: np.ndarray  # (k, width) the model's record rows
    work: np.ndarray  # (k, n_power + 1) J
    energy: np.ndarray  # (k, n_energy) J
    events: np.ndarray  # (n_events, event width)
    step: int  # steps done so far in the run
    status: int  # OK or the failure (solvers.hht.STATUS)
    t_fail: float = float("nan")
    residual: float = float("nan")


class _PatternCholmod:
    """CHOLMOD (or SuperLU) on the data arrays of a fixed pattern: the linear solver of
    the ``python`` backend, a second method beside the compiled bordered-banded one."""

    def __init__(self, pattern) -> None:
        import scipy.sparse as sp

        from solvers.linear import make_solver

        indptr, indices = pattern
        n = len(indptr) - 1
        self.A = sp.csc_matrix((np.zeros(len(indices)), indices, indptr), shape=(n, n))
        self.A.indptr, self.A.indices = indptr, indices  # keep identity: no re-hashing
        self.solver = make_solver("auto")
        self.factorizations = 0


def _cholmod_factor(ls, M, C, K, cc, ck):
    from solvers.linear import LinearSolverError

    ls.A.data[:] = M + cc * C + ck * K
    ls.factorizations += 1
    try:
        ls.solver.factorize(ls.A)
    except LinearSolverError:
        return SINGULAR
    return 0


def _cholmod_solve(ls, r, x):
    x[:] = ls.solver.solve(r)
    return 0


def subsystems(pattern) -> np.ndarray:
    """Label of the connected subsystem of each DOF (components of the pattern's graph):
    Newton's convergence test is applied to each on its own (solvers.hht.step)."""
    indptr, indices = pattern
    roots = _components(np.asarray(indptr, np.int64), np.asarray(indices, np.int64))
    return np.unique(roots, return_inverse=True)[1].astype(np.int64)


@njit(cache=True)
def _components(indptr, indices):
    """Union-find over the stored entries: the smallest DOF of each one's component."""
    n = indptr.shape[0] - 1
    parent = np.arange(n)
    for j in range(n):
        for p in range(indptr[j], indptr[j + 1]):
            a, b = indices[p], j
            while parent[a] != a:
                a = parent[a]
            while parent[b] != b:
                b = parent[b]
            if a != b:
                parent[max(a, b)] = min(a, b)
    for i in range(n):
        r = i
        while parent[r] != r:
            r = parent[r]
        parent[i] = r
    return parent


_BOUND: dict = {}


def bound_loop(kernels, lin, compiled: bool) -> dict:
    """The loop (``run_chunk``) and the step functions bound to a model's kernels and a
    linear solver, compiled or interpreted; made once per process and kernel set."""
    key = (tuple(kernels), tuple(lin), compiled)
    if key not in _BOUND:
        evaluate, audit, after_step, record = kernels
        factor, solve = lin
        tag = f"{evaluate.__module__.rsplit('.', 1)[-1]}_{code_digest()}" if compiled else "py"
        _BOUND[key] = instantiate(
            (*_hht.TEMPLATES, _record, run_chunk),
            {
                "EVALUATE": evaluate,
                "AUDIT": audit,
                "AFTER_STEP": after_step,
                "RECORD": record,
                "FACTOR": factor,
                "SOLVE": solve,
            },
            tag,
            compiled,
        )
    return _BOUND[key]


class Integrator:
    """Run a model (with kernels: see :mod:`fem.model`) chunk by chunk.

    Parameters
    ----------
    model
        Provides ``ndof``, ``pattern``, ``n_body``, ``chains``, ``data``, ``kernels``,
        ``energy_names``, ``power_names``, ``event_width``, ``events_per_step``,
        ``record_width`` and ``initial_state()``.
    settings : Settings
    """

    def __init__(self, model, settings: Settings) -> None:
        self.model, self.settings = model, settings
        s = settings
        if s.backend not in ("compiled", "python"):
            raise ValueError(f"backend = {s.backend!r}: must be 'compiled' or 'python'")
        indptr, indices = model.pattern
        self.w = work_arrays(
            model.ndof,
            len(indices),
            subsystems(model.pattern),
            getattr(model, "linear", False),
            getattr(model, "force_floor", None),
        )
        q0, v0 = model.initial_state()
        self.w.q[:], self.w.v[:] = q0, v0
        ne, npw = len(model.energy_names), len(model.power_names)
        self.aud = AuditArrays(
            np.zeros(ne), np.zeros(npw), np.zeros(npw), np.zeros(npw + 1), np.zeros(1)
        )
        self.fpar = np.zeros(N_FPAR)
        self.fpar[[F_DT, F_T0, F_ALPHA, F_TOL]] = s.dt, s.t0, s.alpha, s.tol
        self.ipar = np.zeros(N_IPAR, dtype=np.int64)
        self.ipar[[I_NSTEPS, I_EVERY, I_MAXIT, I_MODIFIED, I_CUTBACKS, I_AUDIT]] = (
            s.n_steps, s.every, s.max_iterations, int(s.modified), s.cutbacks, int(s.audit),
        )  # fmt: skip
        # N_BUFFERS sets of chunk buffers, used in turn: a chunk's arrays stay valid while
        # the next two are computed (studies.run writes one while the next ones run)
        self._outs: list[Buffers | None] = [None] * N_BUFFERS
        self._turn = 0
        self.ls, self.lin = self._linear_solver()

    def _linear_solver(self):
        """The linear solver on the model's pattern and its two kernels (factor, solve)."""
        model = self.model
        indptr, indices = model.pattern
        if self.settings.backend == "compiled":
            ls = banded.structure(
                np.asarray(indptr, np.int64),
                np.asarray(indices, np.int64),
                model.n_body,
                model.chains,
            )
            return ls, (banded.factor, banded.solve)
        return _PatternCholmod(model.pattern), (_cholmod_factor, _cholmod_solve)

    # -- state ---------------------------------------------------------------------------
    @property
    def step(self) -> int:
        return int(self.ipar[I_STEP])

    @property
    def n_steps(self) -> int:
        return self.settings.n_steps

    @property
    def done(self) -> bool:
        return self.ipar[I_STARTED] == 1 and self.step >= self.n_steps

    @property
    def t(self) -> float:
        return self.settings.t0 + self.step * self.settings.dt

    def state(self) -> State:
        w = self.w
        return State(
            t=self.t, q=w.q.copy(), v=w.v.copy(), a=w.a.copy(), r=w.r.copy(), step=self.step
        )

    @property
    def stats(self) -> dict:
        fact = self.ls.info[1] if isinstance(self.ls, banded.Banded) else self.ls.factorizations
        return {
            "steps": self.step,
            "pieces": int(self.ipar[I_PIECES]),
            "iterations": int(self.ipar[I_CORR]),
            "factorizations": int(fact),
        }

    def audit_residual(self) -> float:
        """(E - E0) - sum of work at the last state, J."""
        a = self.aud
        return float(a.energy.sum() - a.energy0[0] - a.work.sum())

    # -- running ----------------------------------------------------------------------------
    def _buffers(self, n_max: int) -> Buffers:
        """The next chunk's buffers (the next of the N_BUFFERS sets in turn), grown when
        a chunk of ``n_max`` steps needs more room for records or for events (at most
        events_per_step per step)."""
        m = self.model
        cap = n_max // self.settings.every + 2
        ev_cap = n_max * m.events_per_step + 1
        self._turn = (self._turn + 1) % N_BUFFERS
        o = self._outs[self._turn]
        if o is None or o.t.shape[0] < cap or o.events.shape[0] < ev_cap:
            cap = max(cap, 0 if o is None else o.t.shape[0])
            ev_cap = max(ev_cap, 0 if o is None else o.events.shape[0])
            o = Buffers(
                np.zeros(cap),
                np.zeros(cap),
                np.zeros((cap, m.record_width)),
                np.zeros((cap, len(m.power_names) + 1)),
                np.zeros((cap, len(m.energy_names))),
                np.zeros((ev_cap, m.event_width)),
            )
            self._outs[self._turn] = o
        return o

    def advance(self, n_max: int) -> Chunk:
        """Run at most ``n_max`` steps (the first call also records t0).

        When the model asks for a mesh of another size (a drum's span gains or loses
        elements: ``w.restart[1]``), the loop stops after that step, :meth:`_recount`
        builds the new mesh and the same chunk goes on with it."""
        n_max = max(0, int(n_max))
        out = self._buffers(n_max)
        fns = bound_loop(self.model.kernels, self.lin, self.settings.backend == "compiled")
        step0 = self.step
        self.ipar[I_RESUME] = 0
        while True:
            self.ipar[I_NMAX] = n_max - (self.step - step0)
            fns["run_chunk"](self.model.data, self.ls, self.w, self.fpar, self.ipar, self.aud, out)
            if self.w.restart[1] == 0 or self.ipar[I_STATUS] != OK:
                break
            self._recount(out)
            self.ipar[I_RESUME] = 1
            if self.step - step0 >= n_max or self.step >= self.n_steps:
                break
        self.ipar[I_RESUME] = 0
        k, ne = int(self.ipar[I_NREC]), int(self.ipar[I_NEV])
        if ne > out.events.shape[0]:
            raise RuntimeError(f"{ne} events in one chunk overflowed the buffer")
        return Chunk(
            t=out.t[:k],
            corrections=out.corrections[:k],
            records=out.rec[:k],
            work=out.work[:k],
            energy=out.energy[:k],
            events=out.events[:ne],
            step=self.step,
            status=int(self.ipar[I_STATUS]),
            t_fail=float(self.fpar[F_TFAIL]),
            residual=float(self.fpar[F_RES]),
        )

    def _recount(self, out: Buffers) -> None:
        """Give the span that ``w.restart[1]`` names its new element count (the model's
        ``recount``: the momentum-exact transfer to the new mesh), then the work arrays and
        the linear solver of the new pattern, the step history restarted there (as after
        a remesh) and the transfer's change of stored energy in the audit's remesh term.
        The event row goes to the chunk's events."""
        m, old = self.model, self.w
        span = int(old.restart[1]) - 1
        old.restart[1] = 0
        t = self.t
        q, v, a, row = m.recount(span, old.q, old.v, old.a, self.step)
        _, indices = m.pattern
        self.w = w = work_arrays(
            m.ndof, len(indices), subsystems(m.pattern), getattr(m, "linear", False),
            getattr(m, "force_floor", None),
        )  # fmt: skip
        w.q[:], w.v[:], w.a[:] = q, v, a
        self.ls, self.lin = self._linear_solver()
        f_int, f_ext, *_ = m._evaluate(t, q, v, a)
        w.r[:] = f_int - f_ext
        if self.settings.audit:
            aud = self.aud
            before = float(aud.energy.sum())
            energy, power = m.audit(t, q, v)
            aud.energy[:] = list(energy.values())
            aud.power_prev[:] = list(power.values())
            aud.work[-1] += float(aud.energy.sum()) - before
        k = int(self.ipar[I_NEV])
        if k < out.events.shape[0]:
            out.events[k] = row
        self.ipar[I_NEV] = k + 1

    def chunks(
        self, seconds: float = 0.2, first: int = 16, buffer_bytes: float = 8e6
    ) -> Iterator[Chunk]:
        """Chunks of about ``seconds`` of wall time each until the run ends or fails.

        The first chunk is short (it may include the loop's compilation or its load from
        the cache); later ones are sized from the measured time per step, and so that a
        chunk's records take at most ``buffer_bytes``: memory stays flat in run length.
        Towards the end a chunk takes at most half the steps left (down to 16), so that
        the last chunk, whose records are written while nothing else runs, is short.
        """
        row_bytes = 8.0 * (self.model.record_width + len(self.model.power_names) + 20)
        n_mem = max(16, int(buffer_bytes / row_bytes) * self.settings.every)
        n = min(first, n_mem)
        while not self.done:
            n = min(n, max(16, (self.n_steps - self.step) // 2))
            step0, t0 = self.step, _time.perf_counter()
            chunk = self.advance(n)
            wall = _time.perf_counter() - t0
            yield chunk
            if chunk.status != OK:
                return
            per_step = wall / max(1, self.step - step0)
            n = int(min(max(seconds / max(per_step, 1e-9), 16), 200_000, n_mem))

    def error(self, chunk: Chunk) -> Exception:
        """The exception that a failed chunk stands for."""
        s = self.settings
        if chunk.status == DOMAIN:
            why = getattr(self.model, "domain_error", lambda q: STATUS[DOMAIN])(self.w.q1)
            return ValueError(
                f"at t = {chunk.t_fail:.6g} s, even with dt / {2**s.cutbacks:d}: {why}"
            )
        reason = "" if chunk.status == 1 else STATUS[chunk.status]
        return ConvergenceError(
            chunk.t_fail, chunk.residual, s.max_iterations, s.tol, reason=reason
        )


class ChunksAhead:
    """``integ.chunks()`` computed in a second thread, up to two chunks ahead of the
    caller, who writes one while the next ones run (the compiled loop releases the GIL).

    A chunk's arrays stay valid until the caller asks for the next chunk after it (the
    buffers of N_BUFFERS chunks are used in turn).  :meth:`stop` asks for no more chunks
    than those under way, which the iteration still yields; an exception in the thread
    is raised in the caller's; leaving the ``with`` block stops the thread and waits for
    it (chunks not taken are dropped).  Only the caller looks at signals: the thread
    only runs chunks.
    """

    _END = object()

    def __init__(self, integ: Integrator, **chunk_args) -> None:
        import queue
        import threading

        self._queue: queue.Queue = queue.Queue(maxsize=N_BUFFERS - 2)
        self._stop = threading.Event()
        self._done = False
        self._thread = threading.Thread(
            target=self._produce, args=(integ, chunk_args), name="solver", daemon=True
        )
        self._thread.start()

    def _produce(self, integ: Integrator, chunk_args: dict) -> None:
        try:
            for chunk in integ.chunks(**chunk_args):
                self._queue.put(chunk)
                if self._stop.is_set():
                    break
        except BaseException as exc:  # handed to the caller's thread
            self._queue.put(exc)
            return
        self._queue.put(self._END)

    def __iter__(self) -> ChunksAhead:
        return self

    def __next__(self) -> Chunk:
        if self._done:
            raise StopIteration
        item = self._queue.get()
        if isinstance(item, Chunk):
            return item
        self._done = True
        if item is self._END:
            raise StopIteration
        raise item

    def stop(self) -> None:
        """No new chunk after the ones under way (they are still yielded)."""
        self._stop.set()

    def __enter__(self) -> ChunksAhead:
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        while not self._done:  # take what the thread still puts, so that it can end
            item = self._queue.get()
            self._done = not isinstance(item, Chunk)
        self._thread.join()


# ---------------------------------------------------------------- step-by-step API (tests)


@dataclass
class Audit:
    """Cumulative work of each source (J) and the stored energies at the last state."""

    work: dict[str, float] = field(default_factory=dict)
    energy: dict[str, float] = field(default_factory=dict)
    energy0: float = 0.0

    @property
    def stored(self) -> float:
        return float(sum(self.energy.values()))

    @property
    def residual(self) -> float:
        """(E - E0) - sum of work, J."""
        return self.stored - self.energy0 - float(sum(self.work.values()))

    @property
    def input_work(self) -> float:
        """Cumulative work of the sources that put energy in (sum of positive totals), J."""
        return float(sum(w for w in self.work.values() if w > 0.0))


def audit_of(model, work_row: np.ndarray, energy_row: np.ndarray, energy0: float) -> Audit:
    """An :class:`Audit` from one record's work and energy columns."""
    names = (*model.power_names, "remesh")
    return Audit(
        work=dict(zip(names, work_row.tolist(), strict=True)),
        energy=dict(zip(model.energy_names, energy_row.tolist(), strict=True)),
        energy0=energy0,
    )


@dataclass(frozen=True, slots=True)
class Snapshot:
    """One recorded step: the state, the audit, and the record row."""

    state: State
    audit: Audit | None
    record: np.ndarray


def simulate(
    model, stepper, dt: float, t_end: float, *, audit: bool = True, t0: float = 0.0
) -> Iterator[Snapshot]:
    """Yield a :class:`Snapshot` at t0 and after every step until ``t_end``.

    ``stepper`` supplies alpha, tol, max_iterations and modified (an :class:`HHT`).
    One chunk per step: for tests and small studies, not for speed.
    """
    s = Settings(
        dt=dt, t_end=t_end, t0=t0, alpha=stepper.alpha, tol=stepper.tol,
        max_iterations=stepper.max_iterations, modified=stepper.modified, audit=audit, every=1,
    )  # fmt: skip
    it = Integrator(model, s)
    first = True
    while first or not it.done:
        ch = it.advance(0 if first else 1)  # the first call: the record at t0 alone
        first = False
        if ch.status != OK:
            raise it.error(ch)
        for k in range(len(ch.t)):
            st = State(
                t=float(ch.t[k]),
                q=it.w.q.copy(),
                v=it.w.v.copy(),
                a=it.w.a.copy(),
                r=it.w.r.copy(),
                step=it.step,
                iterations=int(ch.corrections[k]),
            )
            aud = (
                audit_of(model, ch.work[k], ch.energy[k], float(it.aud.energy0[0]))
                if audit
                else None
            )
            yield Snapshot(st, aud, ch.records[k].copy())
    stepper.stats["steps"] = stepper.stats.get("steps", 0) + it.step
    stepper.stats["iterations"] = stepper.stats.get("iterations", 0) + it.stats["iterations"]


def final_state(model, stepper, dt: float, t_end: float) -> State:
    """Run to ``t_end`` without audit and return the last state (for tests)."""
    s = Settings(
        dt=dt, t_end=t_end, alpha=stepper.alpha, tol=stepper.tol,
        max_iterations=stepper.max_iterations, modified=stepper.modified, audit=False,
        every=max(1, int(round(t_end / dt))),
    )  # fmt: skip
    it = Integrator(model, s)
    for ch in it.chunks():
        if ch.status != OK:
            raise it.error(ch)
    stepper.stats["steps"] = stepper.stats.get("steps", 0) + it.step
    stepper.stats["iterations"] = stepper.stats.get("iterations", 0) + it.stats["iterations"]
    return it.state()


def histories(model, stepper, dt: float, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, q and v of every step, as arrays (for tests and small studies)."""
    ts, qs, vs = [], [], []
    for snap in simulate(model, stepper, dt, t_end, audit=False):
        ts.append(snap.state.t)
        qs.append(snap.state.q)
        vs.append(snap.state.v)
    return np.array(ts), np.array(qs), np.array(vs)
