"""Parameter sweeps: every case of a grid of config values, run in parallel.

    python -m studies.sweep --config data/paper.toml \\
        --grid load.speed=1,2,3,4 --grid cable.pretension=1500,2500,3500,4500
    python -m studies.sweep ... --workers 8                       # local processes
    python -m studies.sweep ... --scheduler tcp://head-node:8786  # a Dask cluster

The grid is the Cartesian product of the ``--grid`` axes; each case is the base
config, then the ``--set`` overrides, then its grid values (values are parsed as
``--set`` values are: TOML, bare words are strings).  Every case's config is
validated before anything runs.  A case writes its own HDF5 file in the output
folder, group ``run`` (layout in docs/hdf5.md), named from its grid values, e.g.
``load.speed=2__cable.pretension=3500.h5``, so no two workers ever share a file.
A rerun skips the cases whose file is complete and reruns the others.  At the end
``sweep.h5`` in the same folder indexes the grid, the status of every case and its
summary as arrays shaped like the grid.  See docs/sweeps.md.

Importable: :class:`SweepConfig`, :func:`cases`, :func:`run`, :func:`table`,
:func:`make_executor` and :func:`main`; nothing runs on import, and Dask is
imported only when a scheduler address is given.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import re
import signal
import sys
import time as _time
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from fem import config as config_mod
from fem import configfile
from fem.config import Config
from studies.cli import interruptible

__all__ = [
    "GROUP",
    "INDEX_NAME",
    "TABLE_KEYS",
    "Case",
    "CaseExecutor",
    "CaseOutcome",
    "NoWorkersError",
    "SweepConfig",
    "SweepInterrupted",
    "SweepResult",
    "cases",
    "main",
    "make_executor",
    "parse_grid",
    "run",
    "run_case",
    "table",
]

GROUP = "run"  # run group in every case file
INDEX_NAME = "sweep.h5"  # index of the sweep, beside the case files
# summary keys shown in the printed table (those present in at least one case)
TABLE_KEYS = ("final_displacement", "cruise_speed_min", "cruise_speed_max", "max_tension_a")

GridValue = str | int | float | bool


# --------------------------------------------------------------------------- the grid


def _split_values(text: str) -> list[str]:
    """Split ``1,2,[0.4,1.6],"a,b"`` at the commas outside brackets and quotes."""
    items, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    items.append("".join(cur).strip())
    return items


def parse_grid(spec: str) -> tuple[str, tuple[str, ...]]:
    """Parse one ``--grid KEY=V1,V2,...`` into ``(key, (text of V1, text of V2, ...))``.

    Commas inside TOML arrays or quoted strings do not separate values, so
    ``mesh.remesh_band=[0.4,1.6],[0.5,1.5]`` is an axis of two arrays.
    """
    if "=" not in spec:
        raise ValueError(f"--grid {spec!r}: expected KEY=V1,V2,..., e.g. load.speed=1,2,3")
    key, text = spec.split("=", 1)
    key = key.strip()
    values = _split_values(text)
    if not key or any(v == "" for v in values):
        raise ValueError(f"--grid {spec!r}: expected KEY=V1,V2,... with no empty value")
    return key, tuple(values)


def _value_text(v: GridValue) -> str:
    """A Python grid value as the TOML text ``--set`` would take."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    raise ValueError(f"grid value {v!r}: must be a str (TOML text), int, float or bool")


def _parse_value(text: str) -> Any:
    # the parsing of --set itself, so that a grid value means what it would mean there
    return config_mod.apply_overrides({}, [f"v={text}"])["v"]


def _label_value(v: Any) -> str:
    """Canonical text of a parsed value for a file name: 2 and 2.0 both give ``2``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ",".join(_label_value(x) for x in v) + "]"
    return str(v)


_UNSAFE = re.compile(r"[^A-Za-z0-9._+\-=,\[\]]")


def _file_label(pairs: Iterable[tuple[str, Any]]) -> str:
    """``load.speed=2__cable.pretension=3500``: the case's file name without ``.h5``."""
    return "__".join(_UNSAFE.sub("_", f"{k}={_label_value(v)}") for k, v in pairs)


@dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """A sweep: base config, overrides for every case, the grid, where and how to run.

    ``grid`` is a sequence of ``(key, values)`` pairs or a mapping ``key -> values``;
    a value is TOML text as on the command line (``"2"``, ``"true"``, ``"[0.4, 1.6]"``)
    or a Python int, float or bool.  It is stored normalised: a tuple of
    ``(key, tuple of value texts)`` in axis order (the first axis varies slowest).
    """

    base: str = "paper"  # base config: a TOML file or a shipped name (fem.configfile)
    grid: tuple[tuple[str, tuple[str, ...]], ...] = ()  # axes: (key, value texts)
    overrides: tuple[str, ...] = ()  # KEY=VALUE applied to every case, before the grid
    out: str = "data/results/sweep"  # folder of the case files and the index
    workers: int | None = None  # local processes; None: os.cpu_count()
    scheduler: str | None = None  # Dask scheduler address (tcp://host:8786); None: local
    # s a Dask cluster may have no worker before cases fail; None: WORKER_TIMEOUT.  Only
    # with a scheduler: the local pool never waits for a worker (a dead one fails its case)
    worker_timeout: float | None = None
    # run every case again, replacing complete files (of this config or another); else a
    # rerun skips the complete cases of this config and refuses another config's
    overwrite: bool = False
    progress: bool = True  # tqdm bar over the cases

    def __post_init__(self) -> None:
        raw = self.grid.items() if isinstance(self.grid, Mapping) else self.grid
        axes: list[tuple[str, tuple[str, ...]]] = []
        for item in raw:
            if isinstance(item, str):  # "key=v1,v2" as on the command line
                item = parse_grid(item)
            key, values = item
            if isinstance(values, str | int | float | bool):
                values = (values,)
            axes.append((str(key).strip(), tuple(_value_text(v) for v in values)))
        object.__setattr__(self, "grid", tuple(axes))
        object.__setattr__(self, "overrides", tuple(self.overrides))
        if not self.grid:
            raise ValueError("grid = (): must have at least one axis (--grid KEY=V1,V2,...)")
        keys = [k for k, _ in self.grid]
        for key, values in self.grid:
            if not key or "=" in key:
                raise ValueError(f"grid key {key!r}: must be a dotted config key, e.g. load.speed")
            if keys.count(key) > 1:
                raise ValueError(f"grid key {key!r}: given as more than one axis")
            if not values:
                raise ValueError(f"grid {key} = (): must have at least one value")
            seen: dict[str, str] = {}
            for text in values:
                canon = _label_value(_parse_value(text))
                if canon in seen:
                    raise ValueError(
                        f"grid {key}: values {seen[canon]!r} and {text!r} are "
                        "the same value; give each value once"
                    )
                seen[canon] = text
        for item in self.overrides:
            if "=" not in item:
                raise ValueError(f"overrides {item!r}: expected KEY=VALUE, e.g. load.speed=3")
            if item.split("=", 1)[0].strip() in keys:
                raise ValueError(
                    f"overrides {item!r}: this key is also a grid axis; give it in one place"
                )
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ValueError(
                f"workers = {self.workers!r}: must be an integer >= 1 (or None for os.cpu_count())"
            )
        if self.scheduler is not None and self.workers is not None:
            raise ValueError(
                f"workers = {self.workers!r}: only for local processes; with "
                f"scheduler = {self.scheduler!r} the cluster's workers run "
                "the cases"
            )
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise ValueError("scheduler = '': must be an address such as tcp://host:8786")
        if self.worker_timeout is not None and (
            isinstance(self.worker_timeout, bool)
            or not isinstance(self.worker_timeout, int | float)
            or not math.isfinite(self.worker_timeout)
            or self.worker_timeout <= 0
        ):
            raise ValueError(
                f"worker_timeout = {self.worker_timeout!r}: must be a number of seconds > 0 "
                "(--worker-timeout)"
            )
        if self.worker_timeout is not None and self.scheduler is None:
            raise ValueError(
                f"worker_timeout = {self.worker_timeout!r} (--worker-timeout): only with a "
                "Dask cluster (--scheduler ADDRESS); local workers are not waited for (a dead "
                "one fails its case at once), so leave it out"
            )
        if not str(self.out).strip():
            raise ValueError("out = '': must be a folder")
        from studies.results import check_no_symlink_loop

        check_no_symlink_loop(self.out)  # Path.resolve (cases) raised RuntimeError

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.grid)


@dataclass(frozen=True, kw_only=True)
class Case:
    """One point of the grid, its validated config and its file."""

    index: tuple[int, ...]  # position in the grid, one index per axis
    values: tuple[tuple[str, Any], ...]  # (key, parsed value) per axis
    label: str  # file name without .h5
    path: Path  # absolute: workers may run in another directory
    config: Config


def cases(cfg: SweepConfig) -> list[Case]:
    """Every case of the grid in row-major order (the last axis varies fastest).

    Raises ``ValueError`` naming the case and the key if any case's config is
    invalid, before anything runs; ``FileNotFoundError`` if the base config is missing.

    Each case's config is what ``config.load(base, overrides + its grid values)`` gives,
    but the base file is read once, each grid value parsed once, each table of the config
    made once for each combination of the grid values that go into it, and each section
    validated once for each such table (``config.from_dict``'s ``sections``): only the
    checks across sections run for every case.  A case with a grid value that cannot be
    set on its own, or grid keys of which one is inside another, is loaded in full.
    """
    out = Path(cfg.out).resolve()
    configfile.resolve(cfg.base)  # a missing or unusable base is no case's fault
    result: list[Case] = []
    keys = cfg.keys
    # per axis: the value parsed (as --set parses it), its part of the file name, and
    # whether setting it alone on the base config is refused (then the case is loaded
    # in full, which raises the error the case would have raised)
    parsed = [[_parse_value(t) for t in texts] for _, texts in cfg.grid]
    labels = [
        [_file_label([(k, v)]) for v in values] for k, values in zip(keys, parsed, strict=True)
    ]
    paths = [k.split(".") for k in keys]
    nested = any(a != b and a[: len(b)] == b for a in paths for b in paths)
    base = _grid_base(cfg)
    refused = [
        [base is None or nested or not _settable(base, f"{k}={t}") for t in texts]
        for k, texts in cfg.grid
    ]
    # the top-level tables the grid sets, in the order it first sets them, and the axes
    # that go into each
    tops = list(dict.fromkeys(p[0] for p in paths))
    into = [[a for a, p in enumerate(paths) if p[0] == top] for top in tops]
    tables: dict[tuple, Any] = {}  # (table, its axes' indices) -> the table
    sections: dict = {}  # the sections built so far (config.from_dict)
    for index in itertools.product(*(range(n) for n in cfg.shape)):
        values = tuple((keys[a], parsed[a][i]) for a, i in enumerate(index))
        label = "__".join(labels[a][i] for a, i in enumerate(index))
        try:
            if any(refused[a][i] for a, i in enumerate(index)):
                texts = (f"{keys[a]}={cfg.grid[a][1][i]}" for a, i in enumerate(index))
                c = config_mod.load(cfg.base, [*cfg.overrides, *texts])
            else:
                data = dict(base)
                for top, axes in zip(tops, into, strict=True):
                    memo = (top, tuple(index[a] for a in axes))
                    if memo not in tables:
                        part = {top: base[top]} if top in base else {}
                        for a in axes:
                            part = _set_path(part, paths[a], parsed[a][index[a]])
                        tables[memo] = part[top]
                    data[top] = tables[memo]
                c = config_mod.from_dict(data, sections=sections)
        except ValueError as exc:
            raise ValueError(f"case {label}: {exc}") from None
        result.append(
            Case(index=index, values=values, label=label, path=out / f"{label}.h5", config=c)
        )
    names = [c.label for c in result]
    if len(set(names)) != len(names):  # only after sanitising unusual characters
        seen: set[str] = set()
        dup = next(lab for lab in names if lab in seen or seen.add(lab))
        raise ValueError(f"two cases share the file name {dup}.h5; use distinct values")
    return result


def _grid_base(cfg: SweepConfig) -> dict[str, Any] | None:
    """The base config's tables with the overrides set, or None if that fails (every
    case is then loaded in full, and the first says why)."""
    try:
        return config_mod.apply_overrides(config_mod.read(cfg.base), cfg.overrides)
    except (ValueError, OSError):
        return None


def _settable(base: dict[str, Any], item: str) -> bool:
    try:
        config_mod.apply_overrides(base, [item])
    except ValueError:
        return False
    return True


def _set_path(data: dict[str, Any], parts: list[str], value: Any) -> dict[str, Any]:
    """``data`` with ``value`` at the dotted key ``parts``, as ``config.apply_overrides``
    sets it, copying only the tables on the way (the others are shared, unchanged)."""
    top = node = dict(data)
    for p in parts[:-1]:
        child = node.get(p, {})
        node[p] = child = dict(child)  # a table: _settable checked it against the base
        node = child
    node[parts[-1]] = value
    return top


# --------------------------------------------------------------------------- executors


class CaseExecutor(Protocol):
    """What the sweep needs of an executor: ``concurrent.futures`` semantics."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any: ...

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]: ...

    def running(self) -> list[Any]: ...

    def shutdown(self, cancel: bool = False) -> None: ...

    def __enter__(self) -> CaseExecutor: ...

    def __exit__(self, *exc: object) -> None: ...


class _Executor:
    def __enter__(self) -> _Executor:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.shutdown(cancel=exc is not None)

    def shutdown(self, cancel: bool = False) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


class _LocalExecutor(_Executor):
    """Worker processes on this machine (:class:`studies.pool.LocalPool`): a killed
    worker fails only its case, and workers die with the sweep."""

    def __init__(self, workers: int) -> None:
        from studies.pool import LocalPool

        self._pool = LocalPool(workers)
        self.workers = workers

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        return self._pool.submit(fn, *args, **kwargs)

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        return self._pool.as_completed(list(futures))

    def running(self) -> list[Any]:
        """Futures of the cases a worker runs now."""
        return self._pool.running()

    def shutdown(self, cancel: bool = False) -> None:
        self._pool.shutdown(cancel=cancel)


class NoWorkersError(RuntimeError):
    """The Dask cluster had no worker (or no scheduler) for longer than the timeout."""


# Seconds to wait for a Dask scheduler to answer before --scheduler is an error.
CONNECT_TIMEOUT = 10.0


class SchedulerUnreachable(OSError):
    """No Dask scheduler answers at the given address: bad input (exit code 2), found
    before anything is written."""


# Seconds a Dask cluster may have no worker before the cases left fail (--worker-timeout).
WORKER_TIMEOUT = 60.0

# Seconds between two looks at the Dask cluster while waiting for cases.
POLL_SECONDS = 0.5


class _DaskExecutor(_Executor):
    """The workers of a running Dask distributed cluster.

    ``worker_timeout``: when the cluster has had no worker (all killed or gone) or the
    scheduler cannot be reached for this many seconds, :meth:`as_completed` raises
    :class:`NoWorkersError` instead of waiting forever.
    """

    def __init__(self, address: str, worker_timeout: float = 60.0) -> None:
        try:
            import distributed
        except ImportError as exc:
            raise ImportError(
                f"--scheduler {address}: needs dask.distributed, which is not installed; "
                "pip install -e '.[dask]' (or pip install 'dask[distributed]'), or run "
                "without --scheduler to use local processes"
            ) from exc
        self._distributed = distributed
        self.worker_timeout = worker_timeout
        try:
            self._client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SchedulerUnreachable(
                f"--scheduler {address}: no Dask scheduler reachable ({one_line_text(exc)}); "
                "start one with `dask scheduler` and its workers with `dask worker "
                "ADDRESS` (docs/sweeps.md)"
            ) from None
        self._futures: list[Any] = []

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        # pure=False: two submissions of one case are two runs, never a cached result
        fut = self._client.submit(fn, *args, pure=False, **kwargs)
        self._futures.append(fut)
        return fut

    def _workers(self) -> int | None:
        """Workers the scheduler knows now; None if the scheduler does not answer."""
        try:
            return len(self._client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a lost scheduler shows up as many kinds
            return None

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        pending = list(futures)
        lonely_since: float | None = None
        while pending:
            done = [f for f in pending if f.done()]
            for f in done:
                pending.remove(f)
                yield f
            if done or not pending:
                lonely_since = None
                continue
            n = self._workers()
            if n:
                lonely_since = None
            else:
                now = _time.monotonic()
                lonely_since = now if lonely_since is None else lonely_since
                if now - lonely_since > self.worker_timeout:
                    what = "no Dask scheduler answering" if n is None else "no Dask worker"
                    raise NoWorkersError(
                        f"{what} for {self.worker_timeout:g} s (--worker-timeout) with "
                        f"{len(pending)} case(s) left: start workers (`dask worker "
                        "ADDRESS`) and rerun the sweep"
                    )
            _time.sleep(POLL_SECONDS)

    def running(self) -> list[Any]:
        """Futures not finished yet (Dask does not tell queued from running here)."""
        return [f for f in self._futures if not f.done()]

    def shutdown(self, cancel: bool = False) -> None:
        try:
            if cancel and self._futures:
                self._client.cancel(self._futures)
            self._client.close(timeout=CONNECT_TIMEOUT)
        except Exception:  # noqa: BLE001 - a cluster already gone cannot be told more
            pass


def one_line_text(exc: BaseException) -> str:
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()]
    return lines[0] if lines else type(exc).__name__


def make_executor(
    workers: int | None = None, scheduler: str | None = None, worker_timeout: float = 60.0
) -> CaseExecutor:
    """An executor for the cases: local processes, or a Dask cluster if ``scheduler``.

    Parameters
    ----------
    workers : int or None
        Processes of the local pool; None: ``os.cpu_count()``.  Ignored with a scheduler.
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:8786``).  Dask is imported
        only here; ``ImportError`` with the install command if it is missing.
    worker_timeout : float
        Dask only: seconds without any worker after which waiting for the cases stops
        with :class:`NoWorkersError`.

    Returns
    -------
    An object with ``submit(fn, *args)`` returning a future (``.result()``),
    ``as_completed(futures)``, ``running()``, ``shutdown(cancel=False)``, usable as a
    context manager.
    """
    if scheduler is not None:
        return _DaskExecutor(scheduler, worker_timeout)
    return _LocalExecutor(workers or os.cpu_count() or 1)


# --------------------------------------------------------------------------- one case


@dataclass(frozen=True, kw_only=True)
class CaseOutcome:
    """What became of one case in this sweep.

    ``state``: ``ran`` (run now, complete), ``skipped`` (already complete from an
    earlier sweep), ``failed`` (``status`` has the error; the file, if the run got
    as far as creating it, is kept and marked incomplete), ``interrupted`` (running when
    the sweep was stopped) or ``not run`` (the sweep was stopped before it started).
    """

    label: str
    state: Literal["ran", "skipped", "failed", "interrupted", "not run"]
    status: str  # the run group's status attribute, or the error
    summary: dict[str, float] = field(default_factory=dict)
    wall_time: float = 0.0  # s, of this sweep's run of the case (0 if skipped)
    warnings: tuple[str, ...] = ()  # the run's warnings, one line each naming the case

    @property
    def complete(self) -> bool:
        return self.state in ("ran", "skipped")

    @property
    def failed_checks(self) -> bool:
        """Complete, but its results failed a check (status ``complete, audit failed:
        ...``; :func:`studies.run.judged_failed`)."""
        from studies.run import judged_failed

        return self.complete and judged_failed(self.status)


def _file_state(path: Path) -> tuple[bool, str, dict[str, Any], str | None]:
    """(complete, status, summary, stored config TOML) of a case file; incomplete if
    the file is missing, unreadable or holds no run group."""
    import h5py

    if not path.is_file():
        return False, "missing", {}, None
    try:
        with h5py.File(path, "r") as f:
            if GROUP not in f:
                return False, f"no group {GROUP!r}", {}, None
            g = f[GROUP]
            complete = bool(g.attrs.get("complete", False))
            status = str(g.attrs.get("status", ""))
            summary = (
                {k: v.item() if hasattr(v, "item") else v for k, v in g["summary"].attrs.items()}
                if "summary" in g
                else {}
            )
            text = g.attrs.get("config")
            return complete, status, summary, None if text is None else str(text)
    except OSError as exc:  # truncated by a killed worker, or not HDF5
        return False, f"unreadable: {exc}", {}, None


def run_case(case: Case) -> CaseOutcome:
    """Run one case into its own file (the function the workers execute).

    Any earlier, incomplete file of the case is replaced.  An exception of the run
    is returned as a ``failed`` outcome, not raised: it need not be picklable, and
    one failed case must not stop the sweep.
    """
    from studies.resources import check_memory
    from studies.run import case_warnings
    from studies.run import run as run_one

    path = Path(case.path)
    t0 = _time.perf_counter()
    # the worker's warnings go back to the sweep, which prints them naming the case (in
    # the worker they were Python's file:line lines on its stderr)
    notes: list[str] = []
    try:
        check_memory(case.config, what=f"case {case.label}")  # on the machine that runs it
        # start afresh: a killed run may have left a file h5py cannot open, and HDF5
        # never reclaims the space of a deleted group
        path.unlink(missing_ok=True)
        with case_warnings(case_name(case), notes):
            res = run_one(
                case.config, path, name=GROUP, overwrite=True, progress=False, keep=True,
                coords=case_coords(case),
            )  # fmt: skip
    except Exception as exc:
        _, status, _, _ = _file_state(path)
        if not status.startswith("failed"):  # the run died before its file existed
            status = f"failed: {type(exc).__name__}: {exc}"
        return CaseOutcome(
            label=case.label,
            state="failed",
            status=status,
            wall_time=_time.perf_counter() - t0,
            warnings=tuple(notes),
        )
    summary = {k: (v.item() if hasattr(v, "item") else v) for k, v in res.summary.items()}
    return CaseOutcome(
        label=case.label,
        state="ran",
        status=res.status,  # "complete", or "complete, audit failed: ..." as in its file
        summary=summary,
        wall_time=_time.perf_counter() - t0,
        warnings=tuple(notes),
    )


def case_coords(case: Case) -> dict[str, tuple[Any, str, str]]:
    """The case's grid values as scalar coordinates of its run (``RunWriter(coords=)``),
    one per grid key, typed as the index's axes (a float, a bool, or the value's text),
    so that ``xr.open_mfdataset`` stacks the case files along the grid (docs/sweeps.md)."""
    return {
        k: (_axis_array([v])[0], key_unit(k), f"grid value of the config key {k}")
        for k, v in case.values
    }


def case_name(case: Case) -> str:
    """The case in a message: its grid values, ``load.speed=2, cable.pretension=3500``."""
    return ", ".join(f"{k}={_label_value(v)}" for k, v in case.values)


# --------------------------------------------------------------------------- the sweep


@dataclass(frozen=True, kw_only=True)
class SweepResult:
    cfg: SweepConfig
    cases: tuple[Case, ...]
    outcomes: tuple[CaseOutcome, ...]  # one per case, in the order of ``cases``
    index: Path  # the sweep.h5 written
    wall_time: float  # s, of the whole sweep

    @property
    def failed(self) -> list[CaseOutcome]:
        return [o for o in self.outcomes if o.state == "failed"]

    @property
    def failed_checks(self) -> list[CaseOutcome]:
        """The complete cases whose results failed a check (the energy audit)."""
        return [o for o in self.outcomes if o.failed_checks]

    def count(self, state: str) -> int:
        return sum(o.state == state for o in self.outcomes)


def _same_config(text: str, cfg: Config) -> bool:
    """Does a stored config (TOML) describe ``cfg``?  Compared as configs, not as text,
    so that a key added to the code later (with its default) does not count."""
    try:
        return config_mod.from_dict(tomllib.loads(text)) == cfg
    except (ValueError, tomllib.TOMLDecodeError):
        return False


class SweepInterrupted(KeyboardInterrupt):
    """The sweep was stopped by SIGINT or SIGTERM; the index of what finished is written.

    ``result`` is the :class:`SweepResult` of the cases as they stood (running ones
    ``interrupted``, the rest ``not run``); ``signal`` is ``"SIGINT"`` or ``"SIGTERM"``.
    """

    def __init__(self, result: SweepResult, signal_name: str) -> None:
        super().__init__(signal_name)
        self.result = result
        self.signal = signal_name


def _lost_status(exc: BaseException) -> str:
    return f"failed: worker lost: {type(exc).__name__}: {one_line_text(exc)}"


def run(cfg: SweepConfig) -> SweepResult:
    """Run every case of the sweep that is not yet complete; write the index.

    Raises ``ValueError`` before anything runs if a case's config is invalid, or if
    a complete case file in ``cfg.out`` holds a different config (another sweep's
    results: use another folder, or delete the file), and
    :class:`~studies.filelock.FileLockedError` if another sweep runs in the folder.
    Failed cases do not raise: they are in the result's ``failed`` list and marked in
    the index; a worker that dies fails only the case it ran.  On SIGINT (or
    :class:`studies.cli.Terminated`) the running cases are stopped, the index of what
    finished is written, and :class:`SweepInterrupted` is raised.
    """
    from studies import filelock
    from studies.cli import Terminated, pending_signal
    from studies.resources import available_memory, check_memory, memory_key
    from studies.results import mark_failed

    wall0 = _time.perf_counter()
    all_cases = cases(cfg)
    out = Path(cfg.out).resolve()
    if out.exists() and not out.is_dir():
        raise ValueError(f"out = {str(out)!r}: is a file; a sweep writes into a folder (--out)")
    done: dict[str, CaseOutcome] = {}
    todo: list[Case] = []
    foreign: list[str] = []
    for c in all_cases:
        complete, status, summary, text = _file_state(c.path)
        if complete and not cfg.overwrite:
            if text is None or not _same_config(text, c.config):
                foreign.append(c.path.name)
            else:
                done[c.label] = CaseOutcome(
                    label=c.label, state="skipped", status=status, summary=summary
                )
        else:
            todo.append(c)
    if foreign:
        raise ValueError(
            f"{out} holds complete runs of a different config for {len(foreign)} case(s) "
            f"(e.g. {foreign[0]}): use another --out, or delete those files to rerun them"
        )
    workers = None if cfg.scheduler else min(cfg.workers or os.cpu_count() or 1, len(todo) or 1)
    if cfg.scheduler is None:  # the cases run here, `workers` at a time
        avail, checked = available_memory(), set()
        for c in todo:  # a case like one checked before needs as much memory
            key = memory_key(c.config)
            if key not in checked:
                check_memory(
                    c.config, available=avail, parallel=workers or 1, what=f"case {c.label}"
                )
                checked.add(key)
    if pending_signal():  # a signal whose exception was dropped inside a finalizer
        raise Terminated("SIGTERM") if pending_signal() == signal.SIGTERM else KeyboardInterrupt
    # a Dask scheduler is reached before anything is written: one that does not answer
    # leaves no folder behind
    timeout = WORKER_TIMEOUT if cfg.worker_timeout is None else cfg.worker_timeout
    ex = make_executor(workers, cfg.scheduler, timeout) if todo else None
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(
                f"out = {str(out)!r}: cannot create the folder ({exc.strerror})"
            ) from None
        # one sweep per folder at a time: two would pick up the same unfinished cases
        try:
            lock = filelock.acquire(out / INDEX_NAME)
        except filelock.FileLockedError:
            raise filelock.FileLockedError(
                11, f"another sweep is running in {out}: wait for it, or use another --out"
            ) from None
        except OSError as exc:
            raise ValueError(f"out = {str(out)!r}: cannot write there ({exc.strerror})") from None
    except BaseException:
        if ex is not None:
            ex.shutdown(cancel=True)
        raise
    interrupted = ""
    with lock:
        if todo:
            interrupted = _run_cases(cfg, todo, done, ex, (KeyboardInterrupt, Terminated))
        for c in todo:
            o = done.get(c.label)
            if o is None or o.state in ("failed", "interrupted"):
                reason = o.status if o is not None else "not run"
                # a worker that was killed could not record why: its parent does
                if o is not None and mark_failed(c.path, GROUP, reason):
                    done[c.label] = CaseOutcome(
                        label=c.label, state=o.state, status=reason, wall_time=o.wall_time
                    )
            if o is None:
                done[c.label] = CaseOutcome(
                    label=c.label,
                    state="not run",
                    status=f"not run: the sweep was stopped by {interrupted}",
                )
        outcomes = tuple(done[c.label] for c in all_cases)
        wall = _time.perf_counter() - wall0
        index = out / INDEX_NAME
        _write_index(index, cfg, all_cases, outcomes, wall, interrupted)
    result = SweepResult(
        cfg=cfg, cases=tuple(all_cases), outcomes=outcomes, index=index, wall_time=wall
    )
    if interrupted:
        raise SweepInterrupted(result, interrupted)
    return result


def _run_cases(
    cfg: SweepConfig,
    todo: list[Case],
    done: dict[str, CaseOutcome],
    ex: CaseExecutor,
    stops: tuple[type[BaseException], ...],
) -> str:
    """Run ``todo`` into ``done`` on ``ex`` (shut down here); return the signal's name if
    the sweep was stopped."""
    bar = None
    if cfg.progress:
        from studies.cli import progress_bar

        bar = progress_bar(total=len(todo), desc="sweep", unit="case")
    interrupted = ""
    futures: dict[Any, Case] = {}
    try:
        futures = {ex.submit(run_case, c): c for c in todo}
        for fut in ex.as_completed(futures):
            c = futures[fut]
            try:
                done[c.label] = fut.result()
            except Exception as exc:  # the worker died (run_case itself never raises)
                done[c.label] = CaseOutcome(label=c.label, state="failed", status=_lost_status(exc))
            if bar is not None:
                bar.update(1)
                bar.set_postfix(
                    failed=sum(o.state == "failed" for o in done.values()), refresh=False
                )
    except NoWorkersError as exc:
        for c in futures.values():
            if c.label not in done:
                done[c.label] = CaseOutcome(label=c.label, state="failed", status=f"failed: {exc}")
        print(f"error: {exc}", file=sys.stderr)
    except stops as exc:
        interrupted = "SIGTERM" if type(exc).__name__ == "Terminated" else "SIGINT"
    finally:
        old = None
        if interrupted and threading_main():
            old = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C: not now
        try:
            running = [futures[f] for f in ex.running() if f in futures]
            ex.shutdown(cancel=bool(interrupted))
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        if bar is not None:
            bar.close()
    if interrupted:
        for c in running:
            if c.label not in done:
                done[c.label] = CaseOutcome(
                    label=c.label,
                    state="interrupted",
                    status=f"interrupted: the sweep was stopped by {interrupted}",
                )
    return interrupted


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


# --------------------------------------------------------------------------- the index


def _summary_unit(key: str) -> str:
    if key.startswith("cruise_speed_"):
        return "m/s"
    if key == "cruise_acceleration_mean":
        return "m/s^2"
    if key == "peak_torque":
        return "N m"
    if "tension_" in key:
        return "N"
    if key == "final_displacement" or "elongation_" in key:
        return "m"
    if key in ("audit_passed", "audit_relative"):
        return "1"  # a flag, and a ratio to the run's energy scale
    if key.startswith("audit_"):
        return "J"
    if key in ("wall_time", "final_time") or key.startswith("first_slack_time_"):
        return "s"
    if key.startswith(("angle_", "vehicle_transverse_angle")):
        return "rad"
    if key.startswith(("sag_", "transverse_", "vehicle_transverse_")):
        return "m"
    return "1"


def _axis_array(values: Sequence[Any]) -> Any:
    import numpy as np

    if all(isinstance(v, bool) for v in values):
        return np.array(values, dtype=bool)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=float)
    return np.array([_label_value(v) for v in values], dtype=object)


_UNIT = re.compile(r"(m|s|N|kg|Pa|rad|J|W|Hz)(\^-?\d+)?")


def key_unit(key: str) -> str:
    """SI unit of a config key (``"load.speed"`` -> ``"m/s"``), from the unit comment of
    its field in :mod:`fem.config`; ``"1"`` for a count, a flag, a name or an unknown key.
    """
    import dataclasses
    import inspect
    import typing

    section, _, name = key.partition(".")
    try:
        cls = typing.get_type_hints(Config).get(section)
        fields = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else ()
        if name not in fields:
            return "1"
        src = inspect.getsource(cls)
    except (OSError, TypeError, NameError):
        return "1"
    m = re.search(rf"^\s+{re.escape(name)}:[^#\n]*#\s*([^,(\n]*)", src, re.MULTILINE)
    text = m.group(1).strip() if m else ""
    pieces = [p for word in text.split() for p in word.split("/")]
    return text if pieces and all(_UNIT.fullmatch(p) for p in pieces) else "1"


def _write_index(
    path: Path,
    cfg: SweepConfig,
    all_cases: Sequence[Case],
    outcomes: Sequence[CaseOutcome],
    wall: float,
    interrupted: str = "",
) -> None:
    """``sweep.h5``: the grid, each case's file, status and summary as grid-shaped arrays
    (docs/sweeps.md).  Each grid axis is a dimension scale at the root named after its
    config key, so the file opens in ``xarray.open_datatree(path, engine="h5netcdf")``
    with the grid values as coordinates of every array.

    Written to a temporary name and renamed, so a reader never sees half an index.
    """
    import h5py
    import numpy as np

    from studies.results import mark_conventions, provenance, write_array

    shape = cfg.shape
    dims = tuple(cfg.keys)
    keys = sorted({k for o in outcomes for k in o.summary})
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs.update(provenance())
        mark_conventions(f)
        f.attrs["description"] = (
            "index of a parameter sweep (studies.sweep): arrays over the grid, axis i = axes[i]"
        )
        f.attrs["axes"] = json.dumps(list(cfg.keys))
        base_file, base_text = configfile.read(cfg.base)  # "paper" names a shipped file
        f.attrs["base_config_file"] = str(base_file)
        f.attrs["base_config"] = base_text
        f.attrs["overrides"] = json.dumps(list(cfg.overrides))
        f.attrs["cases"] = len(all_cases)
        f.attrs["failed"] = sum(o.state == "failed" for o in outcomes)
        # complete, but a check of the results failed (the status says which)
        f.attrs["failed_checks"] = sum(o.failed_checks for o in outcomes)
        f.attrs["complete"] = all(o.complete for o in outcomes)
        f.attrs["interrupted"] = interrupted  # "", or the signal that stopped the sweep
        f.attrs["not_finished"] = sum(o.state in ("interrupted", "not run") for o in outcomes)
        f.attrs["wall_time"] = wall
        for i, (key, texts) in enumerate(cfg.grid):
            arr = _axis_array([_parse_value(t) for t in texts])
            ds = write_array(
                f, key, arr, key_unit(key), f"grid axis {i}: values of the config key {key}",
                dims=(key,),
            )  # fmt: skip
            ds.attrs["axis"] = i
            ds.attrs["text"] = json.dumps(list(texts))
        gc = f.create_group("cases")
        names = np.empty(shape, dtype=object)
        status = np.empty(shape, dtype=object)
        complete = np.zeros(shape, dtype=bool)
        checks = np.zeros(shape, dtype=bool)
        walls = np.zeros(shape)
        for c, o in zip(all_cases, outcomes, strict=True):
            names[c.index], status[c.index] = c.path.name, o.status
            complete[c.index], walls[c.index] = o.complete, o.wall_time
            checks[c.index] = o.failed_checks
        write_array(gc, "file", names, "1", f"case file in this folder (group {GROUP!r})", dims)
        write_array(gc, "status", status, "1", "the case's run status", dims)
        write_array(gc, "complete", complete, "1", "the case's run is complete", dims)
        write_array(
            gc, "failed_checks", checks, "1",
            "complete, but its results failed a check (the energy audit): see status", dims,
        )  # fmt: skip
        write_array(
            gc, "wall_time", walls, "s", "wall time of this sweep's run of the case (0: skipped)",
            dims,
        )  # fmt: skip
        gs = f.create_group("summary")
        for k in keys:
            arr = np.full(shape, np.nan)
            for c, o in zip(all_cases, outcomes, strict=True):
                if k in o.summary:
                    arr[c.index] = float(o.summary[k])
            write_array(
                gs, k, arr, _summary_unit(k), f"run summary {k} (docs/hdf5.md); NaN: case failed",
                dims,
            )  # fmt: skip
    os.replace(tmp, path)


# --------------------------------------------------------------------------- output


def table(res: SweepResult) -> str:
    """The printed table: one row per case with its grid values, status and key results."""
    from studies.run import short_verdict

    show = [k for k in TABLE_KEYS if any(k in o.summary for o in res.outcomes)]
    head = [*res.cfg.keys, "status", *show]
    rows = []
    for c, o in zip(res.cases, res.outcomes, strict=True):
        vals = [_label_value(v) for _, v in c.values]
        st = {
            "ran": "complete",
            "skipped": "skipped",
            "failed": "FAILED",
            "interrupted": "INTERRUPTED",
            "not run": "not run",
        }[o.state]
        if o.failed_checks:  # "complete, AUDIT FAILED": the numbers are suspect
            st += ", " + short_verdict(o.status).upper()
        nums = [
            f"{o.summary[k]:.6g}" if k in o.summary and math.isfinite(o.summary[k]) else "-"
            for k in show
        ]
        rows.append([*vals, st, *nums])
    width = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    n_text = len(res.cfg.keys) + 1  # text columns left-aligned, numbers right-aligned

    def fmt(r: Sequence[str]) -> str:
        return "  ".join(
            s.ljust(w) if i < n_text else s.rjust(w)
            for i, (s, w) in enumerate(zip(r, width, strict=True))
        )

    lines = [fmt(head), fmt(["-" * w for w in width]), *(fmt(r) for r in rows)]
    failed = [(c, o) for c, o in zip(res.cases, res.outcomes, strict=True) if o.state == "failed"]
    if failed:
        lines.append("\nfailed cases (files kept, marked incomplete; a rerun retries them):")
        lines += [f"  {c.path.name}: {o.status}" for c, o in failed]
    judged = [(c, o) for c, o in zip(res.cases, res.outcomes, strict=True) if o.failed_checks]
    if judged:
        lines.append(
            "\ncases that ran to the end but failed a check of their results (kept, marked "
            "in their status; a rerun skips them: change the config, or delete the file):"
        )
        lines += [f"  {c.path.name}: {o.status}" for c, o in judged]
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    from studies.cli import ArgumentParser

    p = ArgumentParser(
        prog="python -m studies.sweep",
        description="Run a grid of configs in parallel, one HDF5 file per case.",
        epilog="Example: python -m studies.sweep --config data/paper.toml "
        "--grid load.speed=1,2,3,4 --grid cable.pretension=1500,2500,3500,4500 "
        "(docs/sweeps.md)",
    )
    p.add_argument(
        "--config",
        default="paper",
        help="base TOML config or a shipped config's name (default: %(default)s); keys and "
        "names in docs/config.md",
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        required=True,
        help="a grid axis: a config key and its values (parsed like --set "
        "values); repeat for more axes, the grid is their product",
    )
    p.add_overrides("override for every case, e.g. system.model=paper (repeatable)")
    p.add_workers()  # None: SweepConfig takes the CPUs, and refuses it with a scheduler
    p.add_scheduler()
    p.add_argument(
        "--worker-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="with --scheduler only: fail the remaining cases when the cluster has had no "
        f"worker for this long (default: {WORKER_TIMEOUT:g} s)",
    )
    p.add_argument(
        "--out",
        default="data/results/sweep",
        help="folder of the case files and sweep.h5 (default: %(default)s)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="run every case again, replacing its file (by default a rerun skips the "
        "complete cases and refuses a folder holding another config's)",
    )
    p.add_quiet()
    p.add_argument(
        "--plot",
        action="store_true",
        help="also draw the index into sweep.png beside sweep.h5: the summary figures (max "
        "tension of span a, cruise ripple, final displacement, peak torque, those present) "
        "against the first --grid axis, one line per value of the others",
    )
    return p


def _plot_index(index: Path) -> bool:
    """``--plot``: the index's figure (:func:`studies.figures.plot_index`), drawn from
    ``sweep.h5``; False (and one ``error:`` line) when it could not be written."""
    from studies.cli import error, one_line
    from studies.figures import plot_index

    try:
        png = plot_index(index)
    except Exception as exc:  # a full disk, a folder made read-only meanwhile
        error(f"--plot: could not draw {index}: {one_line(exc)} (the sweep's files are written)")
        return False
    print(f"wrote {png}")
    return True


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """Command line; returns 0 if every case is complete, 1 if any failed, 2 on bad input,
    3 if every case is complete but one or more failed a check of its results (the energy
    audit; 1 wins over 3), 130 (SIGINT) or 143 (SIGTERM) when stopped (the index of what
    finished is written)."""
    from studies.cli import (
        EXIT_FAILED,
        EXIT_INTERRUPTED,
        EXIT_TERMINATED,
        USER_ERRORS,
        error,
        raise_on_sigterm,
        report_on_interrupt,
    )

    a = _parser().parse_args(argv)
    try:
        cfg = SweepConfig(
            base=a.config,
            grid=tuple(parse_grid(g) for g in a.grid),
            overrides=tuple(a.overrides),
            out=a.out,
            workers=a.workers,
            scheduler=a.scheduler,
            worker_timeout=a.worker_timeout,
            overwrite=a.overwrite,
            progress=not a.quiet,
        )
    except USER_ERRORS as exc:
        return error(exc)
    report_on_interrupt(Path(cfg.out) / INDEX_NAME, run_by_run=False)
    if threading_main():
        raise_on_sigterm()
    try:
        res = run(cfg)
    except SweepInterrupted as stop:
        r = stop.result
        print(
            f"interrupted by {stop.signal}: {r.count('ran')} case(s) run, "
            f"{r.count('interrupted')} stopped, {r.count('not run')} not started; index "
            f"written to {r.index}; rerun the same command to run the rest",
            file=sys.stderr,
        )
        return EXIT_TERMINATED if stop.signal == "SIGTERM" else EXIT_INTERRUPTED
    except (*USER_ERRORS, OSError) as exc:  # OSError: no config file, no scheduler
        return error(exc)
    from studies.run import EXIT_CHECKS_FAILED

    print(table(res))
    n_checks = len(res.failed_checks)
    checks = f", {n_checks} failed a check of their results" if n_checks else ""
    print(
        f"\n{len(res.cases)} cases: {res.count('ran')} run, {res.count('skipped')} "
        f"already complete, {res.count('failed')} failed{checks}  ({res.wall_time:.1f} s wall)"
    )
    print(f"wrote {res.index}")
    plotted = _plot_index(res.index) if a.plot else True
    for o in res.outcomes:
        for w in o.warnings:
            print(f"warning: {w}", file=sys.stderr)
    if res.failed or not plotted:
        return EXIT_FAILED
    return EXIT_CHECKS_FAILED if n_checks else 0


if __name__ == "__main__":
    raise SystemExit(main())
