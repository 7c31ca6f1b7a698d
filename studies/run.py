"""Run one simulation from a config file and record it in HDF5.

    python -m studies.run --config data/paper.toml --set load.speed=3 --out run.h5

Importable: :func:`build_model`, :func:`make_stepper` and :func:`run` are what the
other studies use.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time as _time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fem import config as config_mod
from fem.config import Config

if TYPE_CHECKING:  # numpy, Numba and h5py are imported where they are used: fast --help
    import numpy as np

    from solvers.loop import Audit

__all__ = [
    "build_model",
    "make_stepper",
    "run",
    "RunResult",
    "main",
    "judged_failed",
    "verdict",
    "short_verdict",
    "case_warnings",
    "RUN_WARNINGS",
    "EXIT_CHECKS_FAILED",
]

# exit code of a command whose runs all reached their end, one or more of them failing a
# check of its results (the energy audit): docs/reliability.md
EXIT_CHECKS_FAILED = 3


def judged_failed(status: str) -> bool:
    """Did a run reach its end but fail a check of its results?

    A run that completes is judged after its last step (the energy audit, and any other
    check added there); its status is ``"complete"`` when it passed them all and
    ``"complete, <verdict>"`` (``"complete, audit failed: ..."``) when it did not.  Any text
    after ``"complete, "`` counts, so a new check needs no change here.
    """
    return status.startswith("complete, ")


def verdict(status: str) -> str:
    """The failed check of a judged run's status, ``"audit failed: ..."`` (``""`` when
    :func:`judged_failed` is false)."""
    return status.removeprefix("complete, ") if judged_failed(status) else ""


def short_verdict(status: str) -> str:
    """The short verdict for a table cell: ``"audit failed"`` of ``"complete, audit
    failed: |residual| ..."``."""
    return verdict(status).split(":", 1)[0].strip()


def build_model(cfg: Config):
    """The model of ``cfg``: the 8-DOF paper model (``system.model = "paper"``), or the
    continuum cable, axial or planar (``cable.kinematics``)."""
    if cfg.system.model == "paper":
        from fem.paper_model import PaperModel

        return PaperModel(cfg)
    if cfg.cable.kinematics == "planar":
        from fem.planar_model import PlanarModel

        return PlanarModel(cfg)
    from fem.cable_model import CableModel

    return CableModel(cfg)


def make_stepper(cfg: Config, **overrides: Any):
    """An :class:`solvers.hht.HHT` with the config's settings (for models given as Python
    objects; the project's models run in :class:`solvers.loop.Integrator`)."""
    from solvers.hht import HHT

    s = cfg.solver
    kw = (
        dict(
            alpha=s.alpha,
            tol=s.newton_tol,
            max_iterations=s.max_iterations,
            modified=s.newton == "modified",
        )
        | overrides
    )
    return HHT(**kw)


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGINT or SIGTERM) after a chunk; its records up to
    then are written and the run is marked interrupted."""

    def __init__(self, signum: int, t: float) -> None:
        import signal

        self.signum, self.t = signum, t
        when = f"at t = {t:.6g} s" if t == t else "before the run started"
        super().__init__(f"interrupted by {signal.Signals(signum).name} {when}")


class _Signals:
    """While a run is in progress: SIGINT and SIGTERM set a flag that the run looks at
    after each chunk it writes, instead of killing the process inside compiled code."""

    def __init__(self) -> None:
        self.received: int | None = None
        self._old: dict = {}

    def __enter__(self) -> _Signals:
        import signal
        import threading

        from studies.cli import pending_signal

        # a study's signal whose exception was dropped (inside a finalizer) stops this run
        self.received = pending_signal()
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        self.received = signum

    def __exit__(self, *exc) -> None:
        import signal

        for sig, old in self._old.items():
            signal.signal(sig, old)


class MemoryWriter:
    """Keeps records in memory with the interface of :class:`RunWriter` (for tests)."""

    def __init__(self) -> None:
        self.time: list[float] = []
        self.rows: dict[str, list] = {}
        self.units: dict[str, str] = {}
        self.complete = False
        self.status = "running"

    def append(self, t: float, channels: dict) -> None:
        import numpy as np

        self.time.append(np.array([t]))
        for k, ch in channels.items():
            self.rows.setdefault(k, []).append(np.asarray(ch.value)[None].copy())
            self.units[k] = ch.unit

    def append_block(self, t, channels: dict) -> None:
        import numpy as np

        self.time.append(np.array(t, dtype=float))
        for k, ch in channels.items():
            self.rows.setdefault(k, []).append(np.array(ch.value))
            self.units[k] = ch.unit

    def remesh_event(self, t: float, span: str, before, after, momentum=(None, None)) -> None:
        pass  # run() keeps the events in RunResult.remesh whichever writer it has

    def flush(self) -> None:
        pass

    def histories(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Times and every recorded channel as arrays."""
        import numpy as np

        if not self.time:
            return np.zeros(0), {}
        return np.concatenate(self.time), {k: np.concatenate(v) for k, v in self.rows.items()}

    def close(self, *, complete: bool, status: str = "", summary=None) -> None:
        self.complete, self.status = complete, status or ("complete" if complete else "")


@dataclass
class RunResult:
    """What :func:`run` returns."""

    summary: dict[str, float]
    time: np.ndarray
    data: dict[str, np.ndarray]
    audit: Audit | None
    stats: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    name: str = "run"
    remesh: list = field(default_factory=list)
    status: str = "complete"  # as written in the run group: "complete" or "complete, ..."
    initial: str = ""  # the initial state: "static", "unloaded" (fem.config.initial_of)


def _event_record(t: float, ev, with_lengths: bool) -> dict:
    """A remesh event for RunResult.remesh: element lengths only for in-memory runs (a
    file run keeps them in the file, so memory does not grow with the run)."""
    rec = {
        "time": t,
        "span": ev.span,
        "momentum_before": ev.momentum_before,
        "momentum_after": ev.momentum_after,
    }
    if with_lengths:
        rec |= {"lengths_before": ev.before.copy(), "lengths_after": ev.after.copy()}
    return rec


def _chunk_channels(model, integ, chunk, audit: bool) -> dict:
    """The channels of a chunk's records, each over the records (first axis): the model's
    (its layout), Newton's and the audit's."""
    import numpy as np

    from fem.model import Channel

    ch = model.layout.columns(chunk.records)
    ch["solver/iterations"] = Channel(
        chunk.corrections.astype(np.int64), "1", "Newton corrections of the step"
    )
    if audit:
        names = (*model.power_names, "remesh")
        work, energy = chunk.work, chunk.energy
        ch |= {
            f"audit/work/{n}": Channel(work[:, i], "J", f"cumulative work of {n}")
            for i, n in enumerate(names)
        }
        ch |= {
            f"audit/energy/{n}": Channel(energy[:, i], "J", f"{n} energy")
            for i, n in enumerate(model.energy_names)
        }
        E0 = float(integ.aud.energy0[0])
        ch["audit/residual"] = Channel(
            energy.sum(axis=1) - E0 - work.sum(axis=1), "J", "(E - E0) - sum of work"
        )
        ch["audit/input_work"] = Channel(
            np.where(work > 0.0, work, 0.0).sum(axis=1), "J", "sum of positive work totals"
        )
    return ch


class AuditWarning(UserWarning):
    """A run ended, but its energy audit does not close within output.audit_tolerance."""


class StrainWarning(AuditWarning):
    """A run ended, but its peak strain T / EA exceeds ``cable.max_strain``: the answer
    lies outside the linear-elastic law it was computed with.  An :class:`AuditWarning`,
    so that whatever reports a failed audit (a study's status, ``studies.run``'s exit
    code 3) reports this too."""


class CompressionWarning(UserWarning):
    """A cable modelled without slack (cable.slack = false) carried compression."""


class RunsTouchWarning(UserWarning):
    """The planar towing loop's upper run sagged onto its lower run (no contact is
    modelled: the runs pass through each other)."""


# the warnings a run raises about its own results (subclasses included): a study that runs
# many cases reports each as one line naming the case (:func:`case_warnings`)
RUN_WARNINGS: tuple[type[Warning], ...] = (AuditWarning, CompressionWarning, RunsTouchWarning)


@contextlib.contextmanager
def case_warnings(case: str, into: list[str]) -> Iterator[None]:
    """Collect the :data:`RUN_WARNINGS` raised inside as one line each that names the case.

    Appends ``"case <case>: <message>"`` to ``into`` (the message says what to change,
    e.g. a smaller ``solver.dt``); the study prints them, ``warning: `` before each, instead
    of Python's ``file.py:116: AuditWarning: ...`` that names neither the case nor what to
    do.  Other warnings are passed on as they were raised.
    """
    import warnings

    pending: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                yield
            finally:
                pending = list(caught)
    finally:  # a failed run's warnings too
        for w in pending:
            if issubclass(w.category, RUN_WARNINGS):
                into.append(f"case {case}: {' '.join(str(w.message).split())}")
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)


def runs_gap(summary: dict, cfg: Config) -> tuple[float, float, float] | None:
    """(sag, rise, gap) of the planar towing loop's runs, m: the upper run's largest sag,
    how far the lower run rises (it floats when submerged) and the height of the upper
    run's chord above the (horizontal) lower run at mid-tank; the runs would touch when
    ``sag + rise >= gap``.  None for other systems and the axial cable.  A check of
    heights, not of positions along the tank: the lowest points of the two runs need not
    face each other."""
    if cfg.cable.kinematics != "planar" or cfg.system.kind != "towing_loop":
        return None
    from fem.planar_model import towing_loop_geometry

    geo = towing_loop_geometry(cfg)
    gap = 0.5 * (geo["upper_start"][1] + geo["upper_end"][1])
    rise = max([0.0] + [-summary[k] for k in ("sag_min_a", "sag_min_b") if k in summary])
    return float(summary["sag_max_upper"]), float(rise), float(gap)


def _warn_runs_touch(summary: dict, cfg: Config) -> None:
    """Warn when the upper run's largest sag reaches the lower run (:func:`runs_gap`)."""
    import warnings

    runs = runs_gap(summary, cfg)
    if runs is None:
        return
    sag, rise, gap = runs
    if sag + rise >= gap:
        warnings.warn(
            f"the upper run sags {sag:.3g} m at most and the lower run rises {rise:.3g} m, "
            f"with {gap:.3g} m between the runs: they would touch, and no contact is "
            "modelled (raise cable.pretension)",
            RunsTouchWarning,
            stacklevel=3,
        )


def _warn_compression(summary: dict, data: dict) -> None:
    import warnings

    import numpy as np

    for key, n in summary.items():
        if key.startswith("compressive_steps_") and n > 0:
            span = key.removeprefix("compressive_steps_")
            t_min = float(np.min(data[f"spans/{span}/tension_min"]))
            warnings.warn(
                f"span {span!r} carried compression in {n} records (down to {t_min:.4g} N) "
                f"with cable.slack = false: a cable cannot push; set cable.slack = true or "
                f"raise cable.pretension",
                CompressionWarning,
                stacklevel=3,
            )


def _judge_audit(audit: Audit, data: dict, cfg: Config, summary: dict) -> str:
    """The run's status from its energy audit; adds the audit's figures to ``summary``.

    The residual is measured against the run's energy scale: the largest of the input
    work, the peak kinetic energy (a release puts no work in but moves energy), the
    largest sum of the sources' cumulative |work| over the run (a periodic force puts
    energy in and takes it out again) and the strain energy the pretension stores in the
    cable, T0^2 L / (2 EA) (what the audit's strain terms are differences of: a run that
    barely moves is not judged on the round-off of those).
    """
    import numpy as np

    from fem.topology import system_of

    ke = data.get("audit/energy/kinetic")
    scale = max(audit.input_work, float(np.max(ke)) if ke is not None and len(ke) else 0.0)
    length = sum(s.length for s in system_of(cfg)[1])
    scale = max(scale, cfg.cable.pretension**2 * length / (2.0 * cfg.cable.EA))
    works = [np.abs(v) for k, v in data.items() if k.startswith("audit/work/")]
    if works:
        scale = max(scale, float(np.max(np.sum(works, axis=0))))
    rel = abs(audit.residual) / scale if scale > 0.0 else 0.0
    tol = cfg.output.audit_tolerance
    summary["audit_residual"] = audit.residual
    summary["audit_input_work"] = audit.input_work
    summary["audit_relative"] = rel
    summary["audit_passed"] = int(rel <= tol)
    if rel <= tol:
        return "complete"
    msg = (
        f"audit failed: |residual| = {abs(audit.residual):.3g} J is {rel:.2g} of the run's "
        f"energy scale {scale:.3g} J > output.audit_tolerance = {tol:g} (a time step too "
        f"large for the dynamics? try a smaller solver.dt)"
    )
    import warnings

    warnings.warn(msg, AuditWarning, stacklevel=3)
    return "complete, " + msg


def _judge_strain(time: np.ndarray, data: dict, cfg: Config, summary: dict) -> str | None:
    """The strain verdict of a run: None within ``cable.max_strain``, else the status's
    clause (and a :class:`StrainWarning`); adds ``max_strain`` and ``strain_passed`` to
    ``summary``.

    The strain is the largest element tension over EA (the total strain of the rope,
    T = EA eps from its unstretched length), over the recorded steps of every span.
    """
    import warnings

    import numpy as np

    from studies.summary import span_names

    EA, limit = cfg.cable.EA, cfg.cable.max_strain
    peak, span, when = 0.0, None, float("nan")
    for name in span_names(data):
        tension = np.asarray(data[f"spans/{name}/tension_max"])
        if len(tension) and (span is None or tension.max() / EA > peak):
            k = int(np.argmax(tension))
            peak, span, when = float(tension[k]) / EA, name, float(time[k])
    summary["max_strain"] = peak
    summary["strain_passed"] = int(peak <= limit)
    if peak <= limit:
        return None
    msg = (
        f"strain limit exceeded: peak strain {peak:.3g} (tension {peak * EA:.4g} N) at "
        f"t = {when:.6g} s in span {span!r} > cable.max_strain = {limit:g}: the "
        "linear-elastic law does not hold there (lower the loads or cable.pretension, use a "
        "stiffer rope, or raise cable.max_strain if the rope is rated for it)"
    )
    warnings.warn(msg, StrainWarning, stacklevel=3)
    return msg


def run(
    cfg: Config,
    out: str | Path | None = None,
    *,
    name: str = "run",
    overwrite: bool = False,
    progress: bool = False,
    model=None,
    keep: bool = True,
    coords: dict[str, tuple[Any, str, str]] | None = None,
) -> RunResult:
    """Simulate ``cfg`` and record every ``cfg.output.every``-th step.

    The model's kernels run in :class:`solvers.loop.Integrator`, chunk by chunk (about
    0.2 s of wall time each), in a second thread (:class:`solvers.loop.ChunksAhead`)
    while this one writes the last chunk's records; SIGINT or SIGTERM stop the run after
    the chunks under way are written (:class:`Interrupted`).

    Parameters
    ----------
    out : path or None
        HDF5 file to write (group ``name``); None keeps the records in memory only.
    keep : bool
        Also return the histories as arrays: all of them when in memory, the per-step
        scalars (not the per-element arrays) when written to a file.
    coords : dict
        Scalar coordinates of the run in its file, ``name -> (value, units,
        description)`` (:class:`studies.results.RunWriter`): a sweep's grid values.

    A run that fails (Newton even after step halving, a bad state, a signal) leaves its
    file readable with ``complete = False``, every record up to the failure, and
    ``status`` naming the cause; the exception is re-raised.
    """
    from solvers.hht import OK
    from solvers.loop import ChunksAhead, Integrator, Settings, audit_of
    from studies.results import RunWriter
    from studies.summary import summarize

    model = model if model is not None else build_model(cfg)
    # the state the run starts from, as the model says (a study may have set its own)
    initial = getattr(model, "initial", config_mod.initial_of(cfg))
    settings = Settings.from_config(cfg)
    integ = Integrator(model, settings)
    # SIGINT and SIGTERM only set a flag from here on (the run stops after its next chunk),
    # so that no signal can stop the writer's set-up and leave its run marked running
    with _Signals() as signals:
        writer = (
            MemoryWriter()
            if out is None
            else RunWriter(
                out,
                name,
                config_text=config_mod.to_toml(cfg),
                overwrite=overwrite,
                attrs={"model": cfg.system.model, "ndof": model.ndof, "initial_state": initial},
                coords=coords,
            )
        )
        bar = None
        t_end = f"{settings.t_end:.4g}"
        # the loop's kernel module: after the first chunk, a compile announced at the model's
        # construction (fem.model.announce_compile) is over and its time is kept
        kernel_module = model.kernels[0].__module__.rsplit(".", 1)[-1]
        first = True
        wall0 = _time.perf_counter()
        remesh: list[dict] = []  # kept here too: with a file writer there is no memory copy
        in_memory = isinstance(writer, MemoryWriter)
        do_audit = settings.audit
        last = None
        t_last = settings.t0  # the end of the last chunk handed to the writer
        try:
            # the next chunks are computed in a second thread while this one is written
            # (solvers.loop.ChunksAhead): results, signals and errors stay in this thread
            with ChunksAhead(integ) as chunks:
                for chunk in chunks:
                    t_last = settings.t0 + chunk.step * settings.dt
                    for row in chunk.events:
                        step, ev = model.remesh_event(row)
                        t_ev = settings.t0 + step * settings.dt
                        writer.remesh_event(
                            t_ev,
                            ev.span,
                            ev.before,
                            ev.after,
                            (ev.momentum_before, ev.momentum_after),
                        )
                        remesh.append(_event_record(t_ev, ev, in_memory))
                    if len(chunk.t):
                        writer.append_block(chunk.t, _chunk_channels(model, integ, chunk, do_audit))
                    if len(chunk.t):  # the audit at the last record (the buffers are reused)
                        last = chunk.work[-1].copy(), chunk.energy[-1].copy()
                    writer.flush()  # what a killed run keeps: every record up to this chunk
                    if first:
                        first = False
                        import jitcache

                        jitcache.compiled(kernel_module)
                        if progress:
                            # made after the first chunk, which holds the loop's compile (or its
                            # load from the cache): the bar's clock, rate and ETA are the run's
                            # alone.  On a terminal only: tqdm's disable=None is off when stderr
                            # is not a TTY
                            from tqdm import tqdm

                            bar = tqdm(
                                total=integ.n_steps, initial=chunk.step, desc=f"{name}",
                                unit="step", leave=False, mininterval=0.5, disable=None,
                            )  # fmt: skip
                    if bar is not None:  # simulated time beside tqdm's steps per second
                        bar.n = chunk.step
                        bar.set_postfix_str(f"t = {t_last:.4g} of {t_end} s", refresh=False)
                        bar.refresh()
                    if chunk.status != OK:
                        raise integ.error(chunk)
                    if signals.received is not None:  # the chunks under way are still written
                        chunks.stop()
                if signals.received is not None:
                    raise Interrupted(signals.received, t_last)
        except Interrupted as exc:
            writer.close(complete=False, status=f"interrupted at t = {exc.t:.6g} s")
            raise
        except BaseException as exc:
            from studies.cli import Terminated

            if isinstance(exc, KeyboardInterrupt | Terminated):
                # a signal before the loop caught signals itself (a study's Ctrl-C while
                # this run was being set up): stopped, not failed
                writer.close(complete=False, status=f"interrupted at t = {t_last:.6g} s")
                raise
            # the failure's own time where it has one (a step that did not converge), else
            # the end of the last chunk handed to the writer
            t_fail = getattr(exc, "t", t_last)
            writer.close(
                complete=False,
                status=f"failed at t = {t_fail:.6g} s: {type(exc).__name__}: {exc}",
            )
            raise
        finally:
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - wall0
        t, data = writer.histories()
        summary = summarize(t, data, cfg)
        _warn_compression(summary, data)
        _warn_runs_touch(summary, cfg)
        strain = _judge_strain(t, data, cfg, summary)
        if not keep:
            data = {}
        audit, status = None, "complete"
        if do_audit and last is not None:
            audit = audit_of(model, last[0], last[1], float(integ.aud.energy0[0]))
            status = _judge_audit(audit, data, cfg, summary)
        if strain is not None:  # both verdicts in one status when both fail
            status = f"{status}; {strain}" if status != "complete" else f"complete, {strain}"
        summary["wall_time"] = wall
        stats = integ.stats | {"wall_time": wall}
        writer.close(complete=True, summary=summary, status=status)
    if signals.received is not None:
        # a signal after the loop's last check: the run is complete and marked so; the
        # caller stops as for a signal during the run
        raise Interrupted(signals.received, t_last)
    return RunResult(
        summary=summary,
        time=t,
        data=data,
        audit=audit,
        stats=stats,
        path=None if out is None else Path(out),
        name=name,
        remesh=remesh,
        status=status,
        initial=initial,
    )


def _parser() -> argparse.ArgumentParser:
    from studies.cli import ArgumentParser

    p = ArgumentParser(
        prog="python -m studies.run",
        description="Run one simulation of a cable system and record it in HDF5.",
        epilog="Example: python -m studies.run --config data/paper.toml "
        "--set load.speed=3 --set system.model=paper --out run.h5. Exit codes: 0 complete, "
        "1 the run failed (what it wrote is kept, marked), 2 bad input (nothing written), "
        "3 complete but the energy audit failed or the strain exceeded cable.max_strain, "
        "130/143 stopped by SIGINT/SIGTERM; "
        "docs/reliability.md",
    )
    p.add_argument(
        "--config",
        default="paper",
        help="TOML config file, a shipped config's name (paper, examples/tip_mass, ...) or - "
        "for standard input (default: %(default)s); keys and names in docs/config.md",
    )
    p.add_overrides(
        "override a config value, e.g. load.speed=3 or cable.slack=true; may be given several times"
    )
    p.add_argument("--out", default="run.h5", help="HDF5 output file (default: %(default)s)")
    p.add_argument(
        "--name",
        default="run",
        help="group name of the run in the file (one name, no '/'; default %(default)s)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing run of the same name in the file",
    )
    p.add_quiet()
    p.add_argument(
        "--plot",
        action="store_true",
        help="also draw the run, read back from --out, into <out stem>_<name>.png beside it "
        "(run.h5: run_run.png): vehicle speed (a custom system: its bodies' positions and "
        "velocities), span tensions and elongations, and the planar spans' shapes at a few "
        'times (these need output.fields = "full", the default)',
    )
    return p


def _what_was_written(out: str, name: str, before: dict | None) -> str:
    """What a failed run left in its file, said truthfully (the file is read, not
    assumed): partial results only if this run's group is there."""
    from studies.results import run_state

    after = run_state(out, name)
    if after is None or after == before:
        if before is not None:
            return f"(nothing was written; the earlier run {name!r} in {out} is unchanged)"
        return "(nothing was written)"
    if after["records"]:
        return (
            f"(partial results in {out}:{name}, {after['records']} records to "
            f"t = {after['t_last']:.6g} s, status '{after['status']}')"
        )
    return f"({out}:{name} holds no records, status '{after['status']}')"


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit codes: 0 done, 1 failed (results so far kept), 2 bad input
    (nothing written), 3 done but the energy audit failed, 128 + signal number when SIGINT
    (130) or SIGTERM (143) stopped it (docs/reliability.md)."""
    import signal
    import threading

    def _terminate(signum, frame):
        raise Interrupted(signum, float("nan"))

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
        # `python -m studies.run ... | head`: a closed pipe ends the output quietly
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    try:
        return _main(argv)
    except Interrupted as exc:  # before or after the run (inside it, run() reports)
        print(f"{exc}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("interrupted by SIGINT", file=sys.stderr)
        return 130


def _load_config(name: str, overrides: Sequence[str]) -> Config:
    """``--config``: a file or a shipped name (:func:`fem.config.load`), or ``-``: the text
    on standard input, read once (a single run: no other process reads it again)."""
    if name != "-":
        return config_mod.load(name, overrides)
    from fem.configfile import read_stream

    if sys.stdin is None:
        raise ValueError("--config -: there is no standard input to read")
    return config_mod.loads(read_stream(sys.stdin.buffer), overrides, source="standard input")


def _plot(out: str, name: str) -> bool:
    """``--plot``: the figure of the run just written, drawn from its file
    (:func:`studies.figures.plot_run`); what it could not draw is said on stderr.  False
    (and one ``error:`` line) when no figure could be written: the run stays as written."""
    from studies.cli import error, one_line
    from studies.figures import plot_run, run_figure_path

    try:
        png, notes = plot_run(out, name)
    except Exception as exc:  # a full disk, a folder made read-only meanwhile
        error(
            f"--plot: could not write {run_figure_path(out, name)}: {one_line(exc)} (the run "
            f"{out}:{name} is written and complete)"
        )
        return False
    print(f"wrote {png}")
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    return True


def _main(argv: Sequence[str] | None) -> int:
    import warnings

    from studies.cli import EXIT_FAILED, REFUSED, USER_ERRORS, error, one_line

    args = _parser().parse_args(argv)  # before the heavy imports: a fast --help
    from studies.resources import check_memory
    from studies.results import check_output_file, check_run_name, run_state

    # the whole input first: nothing is built or written before it has passed
    try:
        check_run_name(args.name)
        cfg = _load_config(args.config, args.overrides)
        check_output_file(args.out)
        before = run_state(args.out, args.name)
        if before is not None and before["damaged"] and not args.overwrite:
            raise ValueError(
                f"{args.out}: run {args.name!r} cannot be read, the file is damaged "
                f"({before['damaged']}): pass --overwrite to replace the run, or give "
                "another --out"
            )
        # (a file another process writes: its writer's lock refuses this run, below)
        if before is not None and not args.overwrite and not before["writing"]:
            raise FileExistsError(
                f"{args.out} already holds run {args.name!r}; pass --overwrite to replace "
                "it, or give another --name"
            )
        check_memory(cfg)
    except USER_ERRORS as exc:
        return error(exc)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", AuditWarning)
            warnings.simplefilter("always", CompressionWarning)
            warnings.simplefilter("always", RunsTouchWarning)
            res = run(
                cfg,
                args.out,
                name=args.name,
                overwrite=args.overwrite,
                progress=not args.quiet,
                keep=True,
            )
    except Interrupted as exc:
        if exc.t == exc.t:  # the run had started: say what its file holds
            print(f"{exc} {_what_was_written(args.out, args.name, before)}", file=sys.stderr)
        else:
            print(f"{exc}", file=sys.stderr)
        return 128 + exc.signum
    except Exception as exc:
        after = run_state(args.out, args.name)
        started = after is not None and after != before
        # refused before the run began (a lock held, say); another process's writer
        # changes the file meanwhile, but a refused lock is always before this run began
        if isinstance(exc, USER_ERRORS) and (not started or isinstance(exc, REFUSED)):
            return error(exc)
        what = "out of memory" if isinstance(exc, MemoryError) else one_line(exc)
        return error(f"{what} {_what_was_written(args.out, args.name, before)}", EXIT_FAILED)
    print(
        f"wrote {args.out}:{args.name}  ({res.stats['steps']} steps, "
        f"{res.stats['wall_time']:.2f} s wall)"
    )
    print(f"  initial state: {res.initial} (solver.initial = {cfg.solver.initial!r})")
    width = max(len(k) for k in res.summary)
    for k, v in res.summary.items():
        print(f"  {k:<{width}}  {v:.6g}")
    plotted = _plot(args.out, args.name) if args.plot else True
    for w in caught:
        if issubclass(w.category, (AuditWarning, CompressionWarning, RunsTouchWarning)):
            print(f"warning: {w.message}", file=sys.stderr)
    audit_failed = [w for w in caught if issubclass(w.category, AuditWarning)]
    if not plotted:
        return EXIT_FAILED
    return 3 if audit_failed else 0


if __name__ == "__main__":
    code = main()
    # The process ends here: the interpreter's last collections need not traverse its
    # tens of thousands of objects (most of them Numba's), which all live to the end;
    # 0.06-0.09 s of a short run's 0.6 s (docs/performance.md, start-up).
    import gc

    gc.freeze()
    raise SystemExit(code)
