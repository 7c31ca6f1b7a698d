"""Run one simulation from a config file and record it in HDF5.

    python -m studies.run --config data/paper.toml --set load.speed=3 --out run.h5

Importable: :func:`build_model`, :func:`make_stepper` and :func:`run` are what the
other studies use.
"""

from __future__ import annotations

import argparse
import sys
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem import config as config_mod
from fem.config import Config
from solvers.hht import HHT
from solvers.loop import Audit, simulate
from studies.results import RunWriter
from studies.summary import summarize

__all__ = ["build_model", "make_stepper", "run", "RunResult", "main"]


def build_model(cfg: Config):
    """The model of ``cfg.system.model``: the 8-DOF paper model or the continuum cable."""
    if cfg.system.model == "paper":
        from fem.paper_model import PaperModel

        return PaperModel(cfg)
    from fem.cable_model import CableModel

    return CableModel(cfg)


def make_stepper(cfg: Config, **overrides: Any) -> HHT:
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


class MemoryWriter:
    """Keeps records in memory with the interface of :class:`RunWriter` (for tests)."""

    def __init__(self) -> None:
        self.time: list[float] = []
        self.rows: dict[str, list] = {}
        self.units: dict[str, str] = {}
        self.complete = False
        self.status = "running"

    def append(self, t: float, channels: dict) -> None:
        self.time.append(t)
        for k, ch in channels.items():
            self.rows.setdefault(k, []).append(np.copy(ch.value))
            self.units[k] = ch.unit

    def remesh_event(self, t: float, span: str, before, after, momentum=(np.nan, np.nan)) -> None:
        pass  # run() keeps the events in RunResult.remesh whichever writer it has

    def histories(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Times and every recorded channel as arrays."""
        return np.array(self.time), {k: np.array(v) for k, v in self.rows.items()}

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
        rec |= {"lengths_before": np.copy(ev.before), "lengths_after": np.copy(ev.after)}
    return rec


def _audit_channels(audit: Audit) -> dict:
    from fem.model import Channel

    ch = {
        f"audit/work/{k}": Channel(v, "J", f"cumulative work of {k}") for k, v in audit.work.items()
    }
    ch |= {f"audit/energy/{k}": Channel(v, "J", f"{k} energy") for k, v in audit.energy.items()}
    ch["audit/residual"] = Channel(audit.residual, "J", "(E - E0) - sum of work")
    ch["audit/input_work"] = Channel(audit.input_work, "J", "sum of positive work totals")
    return ch


def run(
    cfg: Config,
    out: str | Path | None = None,
    *,
    name: str = "run",
    overwrite: bool = False,
    progress: bool = False,
    model=None,
    stepper: HHT | None = None,
    keep: bool = True,
) -> RunResult:
    """Simulate ``cfg`` and record every ``cfg.output.every``-th step.

    Parameters
    ----------
    out : path or None
        HDF5 file to write (group ``name``); None keeps the records in memory only.
    keep : bool
        Also return the histories as arrays: all of them when in memory, the per-step
        scalars (not the per-element arrays) when written to a file.

    A run that fails (Newton, a bad state, Ctrl-C) leaves its file readable with
    ``complete = False`` and ``status`` naming the error, and re-raises.
    """
    from fem.model import Channel

    model = model if model is not None else build_model(cfg)
    stepper = stepper if stepper is not None else make_stepper(cfg)
    writer = (
        MemoryWriter()
        if out is None
        else RunWriter(
            out,
            name,
            config_text=config_mod.to_toml(cfg),
            overwrite=overwrite,
            attrs={"model": cfg.system.model, "ndof": model.ndof},
        )
    )
    every = cfg.output.every
    n_steps = int(round(cfg.solver.t_end / cfg.solver.dt))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=n_steps, desc=f"{name}", unit="step", leave=False, mininterval=0.5, disable=None
        )
    audit = None
    wall0 = _time.perf_counter()
    last = None
    if cfg.solver.backend == "compiled":
        return _run_compiled(cfg, model, writer, name, wall0)
    remesh: list[dict] = []  # kept here too: with a file writer there is no memory copy
    in_memory = isinstance(writer, MemoryWriter)
    try:
        for snap in simulate(
            model, stepper, cfg.solver.dt, cfg.solver.t_end, audit=cfg.output.energy_audit
        ):
            s = snap.state
            for ev in snap.remeshed:
                writer.remesh_event(
                    s.t, ev.span, ev.before, ev.after, (ev.momentum_before, ev.momentum_after)
                )
                remesh.append(_event_record(s.t, ev, in_memory))
            if s.step % every == 0 or s.step == n_steps:
                ch = model.channels(s.t, s.q, s.v, s.a)
                ch["solver/iterations"] = Channel(s.iterations, "1", "Newton iterations")
                if snap.audit is not None:
                    ch |= _audit_channels(snap.audit)
                writer.append(s.t, ch)
            audit, last = snap.audit, s
            if bar is not None and s.step:
                bar.update(1)
    except BaseException as exc:
        t_fail = last.t if last is not None else 0.0
        writer.close(
            complete=False, status=f"failed at t = {t_fail:.6g} s: {type(exc).__name__}: {exc}"
        )
        raise
    finally:
        if bar is not None:
            bar.close()
    wall = _time.perf_counter() - wall0
    t, data = writer.histories()
    summary = summarize(t, data, cfg)
    if not keep:
        data = {}
    if audit is not None:
        summary["audit_residual"] = audit.residual
        summary["audit_input_work"] = audit.input_work
    summary["wall_time"] = wall
    stats = dict(stepper.stats) | {"wall_time": wall}
    writer.close(complete=True, summary=summary)
    return RunResult(
        summary=summary,
        time=t,
        data=data,
        audit=audit,
        stats=stats,
        path=None if out is None else Path(out),
        name=name,
        remesh=remesh,
    )


def _run_compiled(cfg: Config, model, writer, name: str, wall0: float) -> RunResult:
    """A model's compiled run loop (``solver.backend = "compiled"``); records the same
    channels as the Python loop, the energy audit where the model's loop keeps one."""
    from fem.model import Channel

    s = cfg.solver
    try:
        out = model.run_compiled(
            s.dt,
            s.t_end,
            s.alpha,
            s.newton_tol,
            s.max_iterations,
            cfg.output.every,
            cfg.output.energy_audit,
        )
        T = out["t"]
        remesh = []
        for t_ev, ev in out["events"]:
            writer.remesh_event(
                t_ev, ev.span, ev.before, ev.after, (ev.momentum_before, ev.momentum_after)
            )
            remesh.append(
                {
                    "time": t_ev,
                    "span": ev.span,
                    "lengths_before": ev.before,
                    "lengths_after": ev.after,
                }
            )
        audit = None
        for i, t in enumerate(T):
            if out["S0"] is not None:
                model.set_reference(out["S0"][i])  # the mesh at that time
            ch = model.channels(t, out["q"][i], out["v"][i], out["a"][i])
            ch["solver/iterations"] = Channel(np.nan, "1", "not recorded by the compiled loop")
            if out["works"] is not None and cfg.output.energy_audit:
                audit = Audit(
                    work=dict(zip(model.work_names, out["works"][i], strict=True)),
                    energy=dict(zip(model.energy_names, out["energies"][i], strict=True)),
                    energy0=float(out["energies"][0].sum()),
                )
                ch |= _audit_channels(audit)
            writer.append(t, ch)
    except BaseException as exc:
        writer.close(complete=False, status=f"failed: {type(exc).__name__}: {exc}")
        raise
    wall = _time.perf_counter() - wall0
    _, data = writer.histories()
    summary = summarize(T, data, cfg)
    if audit is not None:
        summary["audit_residual"] = audit.residual
        summary["audit_input_work"] = audit.input_work
    summary["wall_time"] = wall
    writer.close(complete=True, summary=summary)
    n = int(round(s.t_end / s.dt))
    its = out["iterations"]
    stats = {"steps": n, "iterations": its, "factorizations": n, "wall_time": wall}
    return RunResult(
        summary=summary,
        time=T,
        data=data,
        audit=audit,
        stats=stats,
        path=getattr(writer, "path", None),
        name=name,
        remesh=remesh,
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m studies.run",
        description="Run one simulation of a cable system and record it in HDF5.",
        epilog="Example: python -m studies.run --config data/paper.toml "
        "--set load.speed=3 --set system.model=paper --out run.h5",
    )
    p.add_argument(
        "--config",
        default="data/paper.toml",
        help="TOML config file (default: %(default)s); keys in docs/config.md",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. load.speed=3 or cable.slack=true; "
        "may be given several times",
    )
    p.add_argument("--out", default="run.h5", help="HDF5 output file (default: %(default)s)")
    p.add_argument("--name", default="run", help="group name of the run in the file")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing run of the same name in the file",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        cfg = config_mod.load(args.config, args.overrides)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        res = run(
            cfg,
            args.out,
            name=args.name,
            overwrite=args.overwrite,
            progress=not args.quiet,
            keep=True,
        )
    except FileExistsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # the file is kept, marked incomplete
        print(f"error: {exc}\n(partial results in {args.out}, marked incomplete)", file=sys.stderr)
        return 1
    print(
        f"wrote {args.out}:{args.name}  ({res.stats['steps']} steps, "
        f"{res.stats['wall_time']:.2f} s wall)"
    )
    width = max(len(k) for k in res.summary)
    for k, v in res.summary.items():
        print(f"  {k:<{width}}  {v:.6g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
