"""What every command line of the studies shares: strict parsing and one-line errors.

Exit codes (docs/reliability.md): 0 done; 1 a fault or a failed run (results kept,
marked); 2 a user error (bad option, bad config, an output that cannot be used, a file
another process is writing, a run too large for this machine), reported in one line that
names what to change, before anything is written; 130 / 143 interrupted by SIGINT /
SIGTERM.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import NoReturn

from studies.errors import OutputPathError  # noqa: F401 - re-exported for the studies
from studies.filelock import FileLockedError
from studies.resources import MemoryEstimateError

__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "REFUSED",
    "USER_ERRORS",
    "ArgumentParser",
    "Terminated",
    "raise_on_sigterm",
    "version",
    "check_new_output",
    "error",
    "interruptible",
    "one_line",
    "progress_bar",
    "report_on_interrupt",
]

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT
EXIT_TERMINATED = 143  # 128 + SIGTERM

# exceptions that mean "change the input": exit 2 with their message
USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,  # a config value, an option value, an output path (OutputPathError)
    FileNotFoundError,  # a config file
    FileExistsError,  # a run or study file that --overwrite would replace
    FileLockedError,  # another process writes the output file
    MemoryEstimateError,  # the run would not fit in this machine's memory
    ImportError,  # an optional extra (dask) that is not installed
)


# raised by a writer or a study before it has touched anything (another process holds the
# file, the output cannot be used): exit 2 even when they come out of a run
REFUSED: tuple[type[BaseException], ...] = (FileLockedError, OutputPathError, FileExistsError)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread by :func:`raise_on_sigterm`'s handler (a
    BaseException, like KeyboardInterrupt: no ``except Exception`` swallows it)."""


# Signals received by the handler that raise_on_sigterm and interruptible install, not yet
# acted on.  Python runs a handler between any two bytecodes, also inside a finalizer or a
# weakref callback, where the exception it raises is printed and dropped ("Exception
# ignored in ..."): the signal is remembered here, the next run stops at its first chunk
# (studies.run) and interruptible reports it when the command ends.
_PENDING: list[int] = []
_ACTIVE: list[int] = [0]  # how many interruptible commands are running (nested in tests)


def pending_signal() -> int | None:
    """The first signal received and not yet acted on (see :func:`interruptible`)."""
    return _PENDING[0] if _PENDING else None


def _raise_on_signal(signum: int, frame: object) -> None:
    import signal

    if _ACTIVE[0]:  # only a command that reports it when it ends remembers it
        _PENDING.append(signum)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated("SIGTERM")


def _drop_signals(hook: Callable[[object], object], unraisable: object) -> None:
    """``sys.unraisablehook`` while :func:`interruptible` runs: a signal's exception that
    Python drops (raised inside a finalizer) is not printed as a traceback; it is in
    ``_PENDING``, and the command reports it."""
    if not isinstance(getattr(unraisable, "exc_value", None), KeyboardInterrupt | Terminated):
        hook(unraisable)


def raise_on_sigterm() -> None:
    """From now on SIGTERM raises :class:`Terminated` in the main thread (for a command
    that cleans up on SIGTERM as on Ctrl-C)."""
    import signal

    signal.signal(signal.SIGTERM, _raise_on_signal)


def _stat(path: Path) -> tuple[int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


# The outputs of the command that :func:`interruptible` is running, as registered by
# :func:`report_on_interrupt`: (path, written run by run, the file as it was then).
_OUTPUTS: list[tuple[Path, bool, tuple[int, int, int] | None]] = []


def report_on_interrupt(path: str | Path, *, run_by_run: bool) -> None:
    """Name an output of the running command for the line that :func:`interruptible`
    prints when a signal stops it; call it once the input is validated, before anything
    is written.

    ``run_by_run``: the study writes each run into ``path`` as it finishes
    (``studies.convergence``, ``studies.paper``): the line says what the file holds,
    read from it.  Otherwise the file is written whole at the end (the envelope, the
    control, Campbell and verification studies, a sweep's index): the line says whether
    it is as it was.
    """
    p = Path(path)
    _OUTPUTS.append((p, run_by_run, _stat(p)))


def _output_note(path: Path, run_by_run: bool, before: tuple[int, int, int] | None) -> str:
    """What an interrupted command left in one output, read from the disk."""
    now = _stat(path)
    if now == before:
        return f"{path} is as it was" if before is not None else f"nothing was written to {path}"
    if now is None:  # --overwrite deleted it before the first run
        return f"the earlier {path} was removed (--overwrite) and nothing was written to it"
    if run_by_run:
        return file_note(path)[1:-1]
    return f"{path} was written"


def interrupt_message(exc: BaseException) -> tuple[str, int]:
    """The line and the exit code (128 + the signal number) of a command stopped by
    ``exc``: a :class:`studies.run.Interrupted` (which says when its run stopped), a
    :class:`Terminated` or a ``KeyboardInterrupt``; with what each output registered by
    :func:`report_on_interrupt` holds."""
    import signal

    signum = getattr(exc, "signum", None)
    if signum is None:
        signum = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
    text = str(exc) if str(exc).startswith("interrupted by ") else ""
    text = text or f"interrupted by {signal.Signals(signum).name}"
    notes = [_output_note(*o) for o in _OUTPUTS] or ["nothing was written"]
    return f"{one_line(text)} ({'; '.join(notes)})", 128 + int(signum)


def interruptible(main: Callable[[Sequence[str] | None], int]) -> Callable[..., int]:
    """A command's ``main`` that SIGINT (Ctrl-C) and SIGTERM stop with one line on
    stderr and exit code 130 or 143, with no traceback, wherever they arrive.

    SIGTERM raises :class:`Terminated` in the main thread, as SIGINT raises
    ``KeyboardInterrupt``; a run in progress catches both itself, stops after its chunk
    and is marked interrupted (:func:`studies.run.run`), so that every finished run is
    kept in its file.  A signal whose exception Python dropped (raised inside a
    finalizer) is remembered: the next run stops at its first chunk, and the command
    still ends with the line and the signal's exit code.  The line names the signal and
    what each output registered with :func:`report_on_interrupt` holds.  A second signal
    while the command stops is ignored: the line is printed once.  The handlers are
    restored on return (tests call ``main`` in-process).
    """

    @functools.wraps(main)
    def wrapper(argv: Sequence[str] | None = None) -> int:
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return main(argv)  # signals are delivered to the main thread only
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        _OUTPUTS.clear()
        _PENDING.clear()
        _ACTIVE[0] += 1
        hook = sys.unraisablehook
        sys.unraisablehook = functools.partial(_drop_signals, hook)
        raise_on_sigterm()
        if old[signal.SIGINT] is signal.default_int_handler:  # not where SIGINT is ignored
            signal.signal(signal.SIGINT, _raise_on_signal)
        try:
            code = main(argv)
            if _PENDING and code not in (EXIT_INTERRUPTED, EXIT_TERMINATED):
                # the signal's exception was dropped inside a finalizer: the command went
                # on, and still says that it was stopped
                line, code = interrupt_message(
                    Terminated("SIGTERM") if _PENDING[0] == signal.SIGTERM else KeyboardInterrupt()
                )
                print(line, file=sys.stderr)
            return code
        except (KeyboardInterrupt, Terminated) as exc:
            for s in old:
                signal.signal(s, signal.SIG_IGN)  # a second Ctrl-C: the line is printed once
            line, code = interrupt_message(exc)
            print(line, file=sys.stderr)
            return code
        finally:
            for s, h in old.items():
                signal.signal(s, h if h is not None else signal.SIG_DFL)
            sys.unraisablehook = hook
            _ACTIVE[0] -= 1
            _OUTPUTS.clear()
            _PENDING.clear()

    return wrapper


# Longest error line printed: the longest the project writes itself (an unknown key with
# the allowed keys of [drive], the memory estimate) are under 400 characters.  A longer one
# quotes a value that was not cut where it was raised (a 50 MB string made a 50 MB line).
MAX_ERROR_CHARS = 1000


def default_workers() -> int:
    """Local worker processes when ``--workers`` is not given: the CPUs this process may
    use (every command follows this rule)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def one_line(text: object) -> str:
    """The first line of a message (HDF5's messages run over several), at most
    :data:`MAX_ERROR_CHARS` characters (cut with its full length)."""
    lines = [s.strip() for s in str(text).strip().splitlines() if s.strip()]
    line = lines[0] if lines else type(text).__name__
    if len(line) > MAX_ERROR_CHARS:
        line = f"{line[: MAX_ERROR_CHARS - 40]}... (message cut: {len(line)} characters)"
    return line


def error(message: object, code: int = EXIT_USAGE) -> int:
    """Print ``error: <message>`` as one line on stderr and return ``code``."""
    print(f"error: {one_line(message)}", file=sys.stderr)
    return code


def version() -> str:
    """The code's version: the checkout's ``pyproject.toml`` when these packages run from
    a checkout (the code that runs, whatever an earlier ``pip install -e`` recorded),
    else the installed distribution's, else ``"unknown"``."""
    import tomllib
    from importlib import metadata

    pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
    try:
        project = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project", {})
        if project.get("name") == "cableloop" and isinstance(project.get("version"), str):
            return project["version"]
    except (OSError, ValueError):  # no checkout here (an installed copy)
        pass
    try:
        return metadata.version("cableloop")
    except metadata.PackageNotFoundError:
        return "unknown"


# The name a study's parser shows (usage, errors) when the ``cableloop`` command runs it:
# "cableloop run" rather than "python -m studies.run"; set by studies.console.
_invoked_as: dict[str, str] = {}


class _Version(argparse.Action):
    """``--version``: the version is looked up only when asked (``--help`` stays fast)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs) -> None:
        kwargs.setdefault("help", "print the version of cableloop and exit")
        super().__init__(option_strings, dest=dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        print(f"cableloop {version()}")  # on stdout, as argparse's own "version" action
        parser.exit(0)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the project's rules: options are spelled in full (no prefix
    matching, so ``--quik`` and ``--over`` are errors, not guesses), a usage error is
    one line and exit code 2, and every command has ``--version``."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        prog = kwargs.get("prog")
        if prog in _invoked_as:
            kwargs["prog"] = _invoked_as[prog]
        super().__init__(*args, **kwargs)
        self.add_argument("--version", action=_Version)

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"error: {message} (see {self.prog} --help)\n")

    def add_overrides(self, help: str = "config override for every run (repeatable)") -> None:
        """The ``--set KEY=VALUE`` option (repeatable), collected in ``overrides``."""
        self.add_argument(
            "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help
        )

    def add_quiet(self) -> None:
        """The ``--quiet`` option: no progress output (every command's meaning)."""
        self.add_argument(
            "--quiet",
            action="store_true",
            help="no progress output on stderr (bars, the parts as they start); the "
            "results, the notes on them and errors still print",
        )

    def add_scheduler(self) -> None:
        """The ``--scheduler ADDRESS`` option of the commands that run their cases on
        Dask (``None``: local worker processes, ``--workers``)."""
        self.add_argument(
            "--scheduler",
            default=None,
            metavar="ADDRESS",
            help="run on a Dask cluster, e.g. tcp://head-node:8786 (needs the [dask] extra; "
            "default: local worker processes)",
        )

    def add_workers(self, default: int | None = None) -> None:
        """The ``--workers N`` option: local worker processes, the CPUs when not given
        (``default``: the value parsed then; None where the command resolves it itself)."""
        self.add_argument(
            "--workers",
            type=int,
            default=default,
            metavar="N",
            help="local worker processes (default: the number of CPUs)",
        )


def check_new_output(
    path: str | Path, overwrite: bool, option: str = "--out", *, hdf5: bool = True
) -> Path:
    """A study's output file: usable (see :func:`studies.results.check_output_file`), and
    replaced only with ``--overwrite``.  Touches nothing.

    ``hdf5``: the study writes HDF5 there, so an existing file that is not HDF5 is refused
    even with ``--overwrite`` (a mistyped ``--out notes.txt`` must not turn a text file
    into results; ``studies.run`` refuses it too).  False for other outputs (the
    benchmark's JSON).

    Raises ``FileExistsError`` or :class:`~studies.results.OutputPathError`.
    """
    from studies.results import check_output_file

    p = Path(path)
    check_output_file(p, option=option, hdf5=hdf5)
    if p.exists() and not overwrite:
        raise FileExistsError(
            f"{option} {p} exists (earlier results): pass --overwrite to replace it, or "
            "give another file"
        )
    return p


def refuse_study_keys(overrides: Sequence[str], keys: Mapping[str, str], study: str) -> None:
    """A study sets some config keys itself, case by case, after the user's ``--set``
    overrides: such an override would be silently replaced.  ``ValueError`` naming the
    key and where its value comes from (``keys``: key -> the study's own option)."""
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if key in keys:
            raise ValueError(
                f"--set {item!r}: {study} sets {key} itself, case by case ({keys[key]}); "
                "it cannot be overridden"
            )


def file_note(path: str | Path) -> str:
    """What a results file holds, read from it: for the message of a failed study."""
    import h5py

    from studies.results import run_state

    p = Path(path)
    if not p.is_file():
        return "(nothing was written)"
    try:
        with h5py.File(p, "r") as f:
            names = [k for k in f if isinstance(f[k], h5py.Group) and "time" in f[k]]
    except (OSError, RuntimeError):
        return f"({p} cannot be read)"
    states = {n: run_state(p, n) for n in names}
    done = [n for n, s in states.items() if s and s["complete"]]
    other = [f"{n!r} marked '{s['status']}'" for n, s in states.items() if s and not s["complete"]]
    parts = [f"{len(done)} complete run{'s' if len(done) != 1 else ''}"] + other
    return f"({p} holds {', '.join(parts)})"


def progress_bar(**kwargs):
    """A study's progress bar over its runs: tqdm's (on stderr, drawn on a terminal only,
    ``disable=None``; ``kwargs`` as tqdm's), whose clock restarts after an update during
    which this process announced a compile (:func:`jitcache.notices`), so that its rate and
    ETA are those of the runs and not of a first run's compile."""
    from tqdm import tqdm

    import jitcache

    class _Bar(tqdm):
        def update(self, n=1):
            seen = jitcache.notices()
            if self.disable or seen == self._notices:
                return super().update(n)
            self._notices = seen
            done = self.n + n
            self.reset()  # the clock and tqdm's smoothed rate start again, from ``done``
            self.initial = self.n = self.last_print_n = done
            self.refresh()
            return True

    bar = _Bar(**(dict(disable=None) | kwargs))
    bar._notices = jitcache.notices()
    return bar
