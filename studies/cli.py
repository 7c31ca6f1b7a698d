"""What every command line of the studies shares: strict parsing and one-line errors.

Exit codes (docs/reliability.md): 0 done; 1 a fault or a failed run (results kept,
marked); 2 a user error (bad option, bad config, an output that cannot be used, a file
another process is writing, a run too large for this machine), reported in one line that
names what to change, before anything is written; 130 / 143 interrupted by SIGINT /
SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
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
    "check_new_output",
    "error",
    "one_line",
    "progress_bar",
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


def raise_on_sigterm() -> None:
    """From now on SIGTERM raises :class:`Terminated` in the main thread (for a command
    that cleans up on SIGTERM as on Ctrl-C)."""
    import signal

    def handler(signum: int, frame: object) -> None:
        raise Terminated("SIGTERM")

    signal.signal(signal.SIGTERM, handler)


def one_line(text: object) -> str:
    """The first line of a message (HDF5's messages run over several)."""
    lines = [s.strip() for s in str(text).strip().splitlines() if s.strip()]
    return lines[0] if lines else type(text).__name__


def error(message: object, code: int = EXIT_USAGE) -> int:
    """Print ``error: <message>`` as one line on stderr and return ``code``."""
    print(f"error: {one_line(message)}", file=sys.stderr)
    return code


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the project's rules: options are spelled in full (no prefix
    matching, so ``--quik`` and ``--over`` are errors, not guesses) and a usage error is
    one line and exit code 2."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"error: {message} (see {self.prog} --help)\n")

    def add_overrides(self, help: str = "config override for every run (repeatable)") -> None:
        """The ``--set KEY=VALUE`` option (repeatable), collected in ``overrides``."""
        self.add_argument(
            "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help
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
