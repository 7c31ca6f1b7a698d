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
    "version",
    "check_new_output",
    "error",
    "one_line",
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
