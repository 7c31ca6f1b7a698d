"""The run loop: step a model in time, yield states, keep the energy audit.

The loop does no I/O: a caller (``studies.run``) records what it yields at its own
cadence.  The energy audit integrates, with the trapezoidal rule over every step,
the power of each source the model reports and compares the change of stored
energy with the cumulative work (both from ``model.audit(t, q, v)``):

    residual(t) = [E(t) - E(0)] - sum_k W_k(t)

Energy changes at remeshes (the transfer of fields to a new mesh is conservative in
mass and momentum, not exactly in energy) are counted as a work term ``remesh``
of their own, so that the residual measures the time integration alone.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from solvers.hht import HHT, State

__all__ = ["Audit", "Snapshot", "simulate"]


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


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What the loop yields each step."""

    state: State
    audit: Audit | None
    remeshed: tuple = ()  # remesh events of this step (model-defined records)


def simulate(
    model, stepper: HHT, dt: float, t_end: float, *, audit: bool = True, t0: float = 0.0
) -> Iterator[Snapshot]:
    """Yield a :class:`Snapshot` at t0 and after every step until ``t_end``.

    Parameters
    ----------
    model : Model
        Must also provide ``audit(t, q, v) -> (energies, powers)`` if ``audit``; may
        provide ``after_step(state) -> (q, v, a, events) | None`` to remesh.
    stepper : HHT
    dt, t_end : float
        Time step and end time, s.  The number of steps is ``round((t_end - t0)/dt)``.
    """
    q0, v0 = model.initial_state()
    state = stepper.start(model, t0, q0, v0)
    tracker = None
    if audit:
        tracker = Audit()
        tracker.energy, p_prev = model.audit(state.t, state.q, state.v)
        tracker.energy0 = tracker.stored
        tracker.work = {k: 0.0 for k in p_prev}
        tracker.work["remesh"] = 0.0
    yield Snapshot(state, tracker)
    n_steps = int(round((t_end - t0) / dt))
    after_step = getattr(model, "after_step", None)
    for n in range(1, n_steps + 1):
        state = stepper.advance(model, state, dt)
        # pin time to the grid so that long runs do not drift
        state = State(
            t=t0 + n * dt,
            q=state.q,
            v=state.v,
            a=state.a,
            r=state.r,
            step=n,
            iterations=state.iterations,
        )
        if tracker is not None:
            tracker.energy, p = model.audit(state.t, state.q, state.v)
            for k, pk in p.items():
                tracker.work[k] += 0.5 * dt * (p_prev[k] + pk)
            p_prev = p
        events: tuple = ()
        if after_step is not None:
            out = after_step(state)
            if out is not None:
                q, v, a, events = out
                state = stepper.restart(
                    model,
                    State(t=state.t, q=q, v=v, a=a, r=state.r, step=n, iterations=state.iterations),
                    keep_acceleration=True,
                )
                if tracker is not None:
                    before = tracker.stored
                    tracker.energy, p_prev = model.audit(state.t, state.q, state.v)
                    tracker.work["remesh"] += tracker.stored - before
        yield Snapshot(state, tracker, tuple(events))


def final_state(model, stepper: HHT, dt: float, t_end: float) -> State:
    """Run to ``t_end`` without audit and return the last state (for tests)."""
    last = None
    for snap in simulate(model, stepper, dt, t_end, audit=False):
        last = snap.state
    return last


def histories(
    model, stepper: HHT, dt: float, t_end: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, q and v of every step, as arrays (for tests and small studies)."""
    ts, qs, vs = [], [], []
    for snap in simulate(model, stepper, dt, t_end, audit=False):
        ts.append(snap.state.t)
        qs.append(snap.state.q)
        vs.append(snap.state.v)
    return np.array(ts), np.array(qs), np.array(vs)
