"""A run that Python steps: build it, advance it, push on its bodies, read its state.

:func:`studies.run.run` runs a configuration from start to end in one call. A
:class:`Simulation` runs the same compiled loop (:class:`solvers.loop.Integrator`) in pieces
that the caller chooses, so that a run can be coupled to something outside it: a force
computed from the state (a controller, a wave, another code), read between steps::

    sim = Simulation(cfg)
    while sim.t < 2.0:
        sim.set_force("vehicle", -30.0 * sim.state["vehicle/velocity"])
        sim.step()
    res = sim.result()        # the records, with units: res.to_xarray()

One :meth:`Simulation.advance` is one call of the compiled loop, however many steps it
takes; :meth:`Simulation.step` is that call for one step. The records are those of
:func:`studies.run.run` (every ``output.every``-th step, the same names and units), and the
energy audit counts the work of the forces set here like that of any other load.

An applied force enters the model's vector of constant body forces (``f_const``, where the
tensioners' forces live) as an addition to the configuration's own, and holds until it is
set again: between two calls the load is constant, so a force that follows the state is
sampled once per call (a zero-order hold, as a sampled controller would apply it).
A tabulated input (:meth:`Simulation.set_history`) is interpolated linearly inside the
compiled loop instead, and :meth:`Simulation.prescribe` moves a body on a speed law, its DOF
eliminated from the Newton system (:mod:`fem.history`, docs/theory.md section 4.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fem.config import Config

__all__ = ["Simulation", "Snapshot"]


@dataclass(frozen=True)
class Snapshot:
    """The named outputs of a run at one instant (the record layout: docs/hdf5.md).

    ``snapshot["vehicle/velocity"]`` is a float (or an array for per-element channels) in
    the unit ``snapshot.units["vehicle/velocity"]`` (SI).
    """

    t: float  # s
    values: dict[str, Any]
    units: dict[str, str]

    def __getitem__(self, key: str):
        try:
            return self.values[key]
        except KeyError:
            raise KeyError(
                f"no output {key!r}; the outputs are: {', '.join(sorted(self.values))}"
            ) from None

    def __contains__(self, key: str) -> bool:
        return key in self.values

    def keys(self):
        return self.values.keys()


class Simulation:
    """A run of ``cfg`` that advances when asked (see the module's docstring).

    Parameters
    ----------
    cfg : Config
        Any configuration :func:`studies.run.run` takes; ``solver.t_end`` is the latest
        time the run may reach.
    initial : (q, v), optional
        The state to start from (``solver.initial = "given"``): DOF vectors in the order
        of :attr:`dof_names`, as :meth:`dofs` gives them; else ``solver.initial``'s.
    """

    #: steps per call of the compiled loop within :meth:`advance` (a bound on the records
    #: a call buffers; the loop itself does not care)
    CHUNK_STEPS = 20000

    def __init__(
        self, cfg: Config, *, initial: tuple[np.ndarray, np.ndarray] | None = None
    ) -> None:
        from fem.config import initial_of
        from solvers.loop import Integrator, Settings
        from studies.run import MemoryWriter, build_model

        self.cfg = cfg
        self.model = build_model(cfg)
        #: the state at t = 0: "static", "unloaded" (solver.initial) or "given" (``initial``)
        self.initial = initial_of(cfg)
        if initial is not None:
            q0, v0 = (np.array(x, dtype=float) for x in initial)
            n = self.model.ndof
            if q0.shape != (n,) or v0.shape != (n,):
                raise ValueError(
                    f"initial = (q, v) of shapes {q0.shape} and {v0.shape}: this model has "
                    f"{n} DOFs (sim.dof_names; a state of the same config: sim.dofs())"
                )
            if not (np.isfinite(q0).all() and np.isfinite(v0).all()):
                raise ValueError("initial = (q, v): every value must be finite")
            self.model.initial_state = lambda: (q0.copy(), v0.copy())
            self.initial = "given"
        self.settings = Settings.from_config(cfg)
        self._integ = Integrator(self.model, self.settings)
        self._writer = MemoryWriter()
        self._remesh: list[dict] = []
        self._last_audit = None
        self._forces: dict[int, float] = {}
        f_const = getattr(self.model.data, "f_const", None)
        # the configuration's own constant forces, which applied ones add to
        self._f_base = None if f_const is None else np.array(f_const, copy=True)
        self._failed: str | None = None
        self._descriptions: dict[str, str] = {}
        self._dims: dict[str, str] = {}

    # -- time ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """The simulated time reached, s."""
        return self._integ.t

    @property
    def dt(self) -> float:
        """The time step, s (``solver.dt``)."""
        return self.settings.dt

    @property
    def t_end(self) -> float:
        """The latest time the run may reach, s (``solver.t_end``)."""
        return self.settings.t_end

    @property
    def done(self) -> bool:
        """Whether the run has reached ``solver.t_end``."""
        return self._integ.done

    def step(self, n: int = 1) -> Simulation:
        """Advance ``n`` time steps (one call of the compiled loop)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n = {n!r}: the number of steps must be a whole number >= 0")
        left = self._integ.n_steps - self._integ.step
        if n > left:
            raise ValueError(
                f"{n} steps from t = {self.t:.6g} s would pass solver.t_end = "
                f"{self.t_end:.6g} s ({left} steps are left); raise solver.t_end"
            )
        self._run(int(n))
        return self

    def advance(self, t: float) -> Simulation:
        """Advance to the time ``t`` (s), rounded to a whole number of steps.

        A time already reached does nothing; a time past ``solver.t_end`` is refused."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t = {t!r}: the time to advance to must be finite")
        n = round((t - self.settings.t0) / self.dt) - self._integ.step
        if t > self.t_end * (1.0 + 1e-12) + 1e-12:
            raise ValueError(
                f"t = {t:.6g} s is past solver.t_end = {self.t_end:.6g} s; raise solver.t_end"
            )
        if n > 0:
            self._run(n)
        return self

    def run_to_end(self) -> Simulation:
        """Advance to ``solver.t_end``."""
        return self.step(self._integ.n_steps - self._integ.step)

    # -- loads --------------------------------------------------------------------------
    def _body_dof(self, body: str, which: str) -> int:
        dofs = getattr(self.model, "body_dof", None)
        if dofs is None or self._f_base is None:
            raise ValueError(
                f"applied forces need a continuum model (system.model = 'fe'); this run's "
                f"model is {self.cfg.system.model!r}"
            )
        if body not in dofs:
            raise ValueError(f"no body {body!r}; the bodies are: {', '.join(dofs)}")
        if which not in dofs[body]:
            what = {
                "x": "a force (it has no translation DOF)",
                "theta": "a torque (it is no wheel)",
            }
            raise ValueError(f"body {body!r} cannot take {what[which]}")
        return int(dofs[body][which])

    def _apply(self, dof: int, value: float, name: str) -> None:
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value!r}: must be finite")
        self._forces[dof] = value
        f = self.model.data.f_const
        f[dof] = self._f_base[dof] + value

    def set_force(self, body: str, force: float) -> None:
        """Apply ``force`` (N, along the body's own coordinate: the vehicle's travel, a
        carriage's outward motion) on ``body`` from now on, in addition to the
        configuration's loads; 0 removes it."""
        self._apply(self._body_dof(body, "x"), force, f"force on {body!r}")

    def set_torque(self, wheel: str, torque: float) -> None:
        """Apply ``torque`` (N m, in the wheel's positive sense) on ``wheel`` from now on,
        in addition to the configuration's drive; 0 removes it."""
        self._apply(self._body_dof(wheel, "theta"), torque, f"torque on {wheel!r}")

    def set_history(self, body: str, kind: str, times, values) -> None:
        """Apply a tabulated input on ``body`` from now on: ``kind`` ``"force"`` (N) or
        ``"torque"`` (N m), added to the configuration's loads and to :meth:`set_force`'s,
        or ``"speed"`` (the body's speed prescribed, as :meth:`prescribe`), or
        ``"carriage_speed"`` (a wheel's carriage's speed, as ``prescribe(body,
        carriage_speed=...)``), or ``"length"`` (a drum's free length, as
        :meth:`prescribe_length`).

        ``times`` (s, strictly increasing) and ``values`` (1-D, one per time) are
        interpolated linearly inside the compiled loop, and must cover the rest of the
        run, from :attr:`t` to :attr:`t_end` (a table is not held beyond its ends). A
        second table for the same body and kind replaces the first.
        """
        from fem.inputs import Column, check_cover, check_times

        if kind == "speed":
            self.prescribe(body, speed=(times, values))
            return
        if kind == "carriage_speed":
            self.prescribe(body, carriage_speed=(times, values))
            return
        if kind == "length":
            self.prescribe_length(body, (times, values))
            return
        key = f"set_history({body!r}, {kind!r})"
        self._inputs_of(key)
        if kind not in ("force", "torque"):
            raise ValueError(
                f"{key}: kind = {kind!r}: must be 'force', 'torque', 'speed', "
                "'carriage_speed' or 'length'"
            )
        t = np.array(times, dtype=float)
        v = np.array(values, dtype=float)
        name = f"{body}.{kind}"
        check_times(t, v, key, name)
        check_cover(t, self.t, self.t_end, key, name)
        self.model.inputs.put(Column(body, kind, t, v), key)
        self.model.refresh_inputs()

    def prescribe(self, body: str, *, speed=None, carriage_speed=None) -> None:
        """Move ``body`` on a given speed law: a mass's velocity (m/s) or a wheel's angular
        speed (rad/s) with ``speed``, a wheel's carriage's velocity along its coordinate
        (m/s; a winch on the carriage, issue 26) with ``carriage_speed``, from the start of
        the run. One of the two per call; a wheel may take both, in two calls.

        The law is a number (held), a callable of t (s) sampled at every step (linear in
        between), or a pair (times, values) covering the run. The body's DOF is
        eliminated from the Newton system, so the law holds to round-off at every step
        (docs/theory.md, section 4.4); a drum's speed law must keep its span within
        [min_length, length + stored_length] (ValueError naming the time it would leave);
        the force or torque that holds it is the record
        channel ``<body>/reaction_force`` (a mass, a carriage) or
        ``<body>/reaction_torque`` (a wheel's rotation) and its work is in the energy
        audit's applied-force term. Only before the first step: the run starts on the law.
        """
        from fem.inputs import check_drum_speed, law_column

        if (speed is None) == (carriage_speed is None):
            raise ValueError(
                f"prescribe({body!r}, ...): give one of speed=... (the body's own speed) "
                "and carriage_speed=... (a wheel's carriage's)"
            )
        kind, law = ("speed", speed) if speed is not None else ("carriage_speed", carriage_speed)
        key = f"prescribe({body!r}, {kind}=...)"
        self._before_start(key)
        col = law_column(body, kind, law, self.settings.t0, self.t_end, self.dt, key)
        if kind == "speed":  # a drum's: its span stays within its limits
            check_drum_speed(self.cfg, col, key, self.settings.t0, self.t_end)
        self._prescribe(col, key)

    def prescribe_length(self, drum: str, length) -> None:
        """Wind ``drum``'s span on or off along a free length law l(t) (m; issue 26).

        ``length`` is a callable of t (s) sampled at every step, or a pair (times,
        lengths) covering the run, linear between its times. It must start at the span's
        length and stay within [min_length, length + stored_length] (ValueError naming
        the time it would leave). The law becomes the drum's speed law
        ``omega = -(dl/dt) / (s r)`` (``s = +1`` when a positive rotation winds the span
        on), prescribed as :meth:`prescribe` does (:func:`fem.inputs.length_to_speed`:
        exact at the steps with alpha = 0, but at a table's knots); the record gains
        ``<drum>/reaction_torque``. Only before the first step.
        """
        from fem.inputs import check_column, law_column, length_to_speed

        key = f"prescribe_length({drum!r}, ...)"
        self._before_start(key)
        t0, t_end = self.settings.t0, self.t_end
        col = law_column(drum, "length", length, t0, t_end, self.dt, key)
        check_column(col, self.model.inputs.bodies, key)
        self._prescribe(length_to_speed(self.cfg, col, key, t0, t_end, self.dt), key)

    def _before_start(self, key: str) -> None:
        from solvers.loop import I_STARTED

        self._inputs_of(key)
        if self._integ.ipar[I_STARTED] != 0:
            raise ValueError(
                f"{key}: a speed is prescribed before the first step (the run starts on its "
                f"law); this run is at t = {self.t:.6g} s: build a new Simulation"
            )
        if self.cfg.drive.active:
            raise ValueError(
                f"{key}: a prescribed speed with a drive controller or shaper "
                "(drive.controller, drive.shaper) is not supported"
            )

    def _prescribe(self, col, key: str) -> None:
        inputs = self.model.inputs
        inputs.put(col, key)
        self.model.refresh_inputs()
        inputs.initial_velocity(self._integ.w.v, self.settings.t0)

    def _inputs_of(self, key: str):
        inputs = getattr(self.model, "inputs", None)
        if inputs is None:
            raise ValueError(
                f"{key}: tabulated inputs and prescribed speeds need a continuum model "
                f"(system.model = 'fe'); this run's model is {self.cfg.system.model!r}"
            )
        return inputs

    # -- reading ------------------------------------------------------------------------
    @property
    def state(self) -> Snapshot:
        """The named outputs now (also between records)."""
        w, m = self._integ.w, self.model
        row = np.zeros(m.record_width)
        m.kernels[3](m.data, float(self.t), w.q, w.v, w.a, row)
        ch = m.layout.channels(row)
        return Snapshot(
            t=self.t,
            values={k: c.value for k, c in ch.items()},
            units={k: c.unit for k, c in ch.items()},
        )

    def dofs(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the DOF vectors (q, v) now, in the order of :attr:`dof_names`: what
        ``Simulation(cfg, initial=(q, v))`` starts another run from (a restart, at t = 0
        of its own clock: the loads of ``cfg`` start again from their t = 0)."""
        w = self._integ.w
        return w.q.copy(), w.v.copy()

    @property
    def dof_names(self) -> tuple[str, ...]:
        """The names of the model's degrees of freedom (``vehicle.x``, ``W1.theta``, ...)."""
        return tuple(getattr(self.model, "dof_names", ()))

    def result(self):
        """The records so far as a :class:`studies.results.RunData` (units, descriptions,
        ``to_xarray()``), with the summary of :func:`studies.run.run` and, at the end of
        the run, its energy audit's verdict in ``attrs["status"]``."""
        from studies.results import RunData
        from studies.summary import summarize

        t, data = self._writer.histories()
        summary: dict = {}
        if len(t):
            try:
                summary = summarize(t, data, self.cfg)
            except (KeyError, IndexError, ValueError):  # a run cut before what it reads
                summary = {}
        if self._failed is not None:
            complete, status = False, self._failed
        elif not self.done:
            complete, status = False, f"stepping: at t = {self.t:.6g} s of {self.t_end:.6g} s"
        else:
            complete, status = True, self._judge(data, summary)
        units = dict(self._writer.units)
        descriptions = dict(self._descriptions)
        return RunData(
            name="simulation",
            time=t,
            data=data,
            units=units,
            attrs={
                "complete": complete,
                "status": status,
                "model": self.cfg.system.model,
                "initial_state": self.initial,
            },
            summary=summary,
            remesh=list(self._remesh),
            descriptions=descriptions,
            dims=dict(self._dims),
        )

    # -- internals ----------------------------------------------------------------------
    def _judge(self, data: dict, summary: dict) -> str:
        import warnings

        from solvers.loop import audit_of
        from studies.run import AuditWarning, _judge_audit

        if self._last_audit is None or not self.settings.audit:
            return "complete"
        work, energy = self._last_audit
        audit = audit_of(self.model, work, energy, float(self._integ.aud.energy0[0]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AuditWarning)  # the status says it
            return _judge_audit(audit, data, self.cfg, summary)

    def _run(self, n: int) -> None:
        from solvers.hht import OK
        from solvers.loop import I_STARTED
        from studies.run import _chunk_channels, _event_record

        if self._failed is not None:
            raise RuntimeError(f"the run stopped earlier: {self._failed}")
        integ, model = self._integ, self.model
        first = integ.ipar[I_STARTED] == 0
        while n > 0 or first:
            take = min(n, self.CHUNK_STEPS)
            chunk = integ.advance(take)
            first = False
            n -= take
            for row in chunk.events:
                step, ev = model.remesh_event(row)
                self._remesh.append(
                    _event_record(self.settings.t0 + step * self.dt, ev, with_lengths=True)
                )
            if len(chunk.t):
                channels = _chunk_channels(model, integ, chunk, self.settings.audit)
                self._writer.append_block(chunk.t, channels)
                for k, c in channels.items():
                    self._descriptions.setdefault(k, c.description)
                    if getattr(c, "dim", ""):
                        self._dims.setdefault(k, c.dim)
                self._last_audit = chunk.work[-1].copy(), chunk.energy[-1].copy()
            if chunk.status != OK:
                exc = integ.error(chunk)
                t_fail = getattr(exc, "t", self.t)
                self._failed = f"failed at t = {t_fail:.6g} s: {type(exc).__name__}: {exc}"
                raise exc
