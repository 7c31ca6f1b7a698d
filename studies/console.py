"""The ``cableloop`` command: the studies under one name, for an installed package.

    cableloop run --out run.h5            # = python -m studies.run --out run.h5
    cableloop convergence --quick         # = python -m studies.convergence --quick
    cableloop --version

``cableloop COMMAND ARGS`` runs ``python -m studies.COMMAND ARGS`` in this process: the
same options, messages and exit codes (docs/reliability.md); ``python -m studies.X``
stays the documented interface.  Each study is imported only when it runs, so that
``cableloop --help`` is fast.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from importlib import import_module

from studies import cli

__all__ = ["COMMANDS", "main"]

# command -> (module with main(argv), the module `python -m` runs, what it does)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "run": ("studies.run", "studies.run", "one simulation from a config, recorded in HDF5"),
    "paper": ("studies.paper", "studies.paper", "the paper's validation and case studies"),
    "convergence": (
        "studies.convergence",
        "studies.convergence",
        "mesh convergence of the continuum model",
    ),
    "verification": (
        "studies.verification.study",
        "studies.verification",
        "the continuum model against exact solutions",
    ),
    "campbell": (
        "studies.campbell",
        "studies.campbell",
        "transverse and axial frequencies against position and speed",
    ),
    "envelope": (
        "studies.envelope",
        "studies.envelope",
        "slack and slip envelope over speed and pretension",
    ),
    "control": (
        "studies.control",
        "studies.control",
        "drive strategies: ripple, torque, tension, gain map",
    ),
    "robust": (
        "studies.robust",
        "studies.robust",
        "drive designs against the worst corner of the uncertainty",
    ),
    "sensitivity": (
        "studies.sensitivity",
        "studies.sensitivity",
        "Sobol' indices of ripple, tension and torque over the uncertainty",
    ),
    "sweep": (
        "studies.sweep",
        "studies.sweep",
        "a grid of configs in parallel, one HDF5 file per case",
    ),
    "benchmark": ("studies.benchmark", "studies.benchmark", "timings against the targets"),
}


def _help() -> str:
    width = max(map(len, COMMANDS))
    rows = [f"  {name:<{width}}  {what}" for name, (_, _, what) in COMMANDS.items()]
    return "\n".join(
        [
            "usage: cableloop [-h] [--version] COMMAND [ARGS ...]",
            "",
            "Finite-element dynamics of cyclic cable systems. COMMAND runs the study",
            "`python -m studies.COMMAND`; `cableloop COMMAND --help` gives its options.",
            "",
            "commands:",
            *rows,
            "",
            "options:",
            "  -h, --help  show this help message and exit",
            "  --version   print the version of cableloop and exit",
            "",
            "Configs: a TOML file, or a shipped config's name (paper, examples/tip_mass, ...;",
            "docs/config.md). Exit codes: 0 done, 1 a run failed, 2 bad input, 3 an energy",
            "audit failed, 130/143 interrupted (docs/reliability.md).",
        ]
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``cableloop [--help | --version | COMMAND ARGS...]``; returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        return cli.error("give a command: " + ", ".join(COMMANDS) + " (see cableloop --help)")
    first, rest = args[0], args[1:]
    if first in ("-h", "--help"):
        print(_help())
        return 0
    if first == "--version":
        print(f"cableloop {cli.version()}")
        return 0
    if first not in COMMANDS:
        what = "option" if first.startswith("-") else "command"
        return cli.error(
            f"unknown {what} {first!r}: the commands are {', '.join(COMMANDS)} "
            "(see cableloop --help)"
        )
    module, runs_as, _ = COMMANDS[first]
    cli._invoked_as[f"python -m {runs_as}"] = f"cableloop {first}"
    try:
        return import_module(module).main(rest)
    except SystemExit as exc:  # argparse's --help, --version and usage errors: a code
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        print(exc.code, file=sys.stderr)  # as the interpreter does with a message
        return cli.EXIT_FAILED
    finally:
        cli._invoked_as.clear()


def entry() -> None:
    """The console script: :func:`main`, then the process ends (as ``studies.run``'s
    ``__main__``: its last collections need not traverse Numba's objects)."""
    code = main()
    import gc

    gc.freeze()
    raise SystemExit(code)


if __name__ == "__main__":
    entry()
