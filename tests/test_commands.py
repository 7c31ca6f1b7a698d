"""The commands share their conventions (issue 23): the same options where they apply, one
rule for defaults, help text for every option."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

from studies import console
from studies.cli import default_workers

# every command, by its cableloop name
COMMANDS = sorted(console.COMMANDS)


def _help(command: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        console.main([command, "--help"])
    assert "usage:" in out.getvalue()
    return out.getvalue()


def test_the_commands_are_listed():
    assert {"run", "sweep", "envelope", "control", "convergence", "paper"} <= set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_text(command):
    """An option line of argparse's help with nothing after its name has no help text."""
    text = _help(command)
    options = text.split("options:", 1)[1]
    bare = [
        line.strip()
        for line in options.splitlines()
        if re.match(r"^  -", line) and len(re.split(r"\s{2,}", line.strip())) == 1
        # a long option name wraps its help onto the next line: look there
    ]
    lines = options.splitlines()
    missing = []
    for name in bare:
        i = next(k for k, line in enumerate(lines) if line.strip() == name)
        following = lines[i + 1] if i + 1 < len(lines) else ""
        if not re.match(r"^\s{8,}\S", following):
            missing.append(name)
    assert not missing, f"cableloop {command}: no help text for {missing}"


@pytest.mark.parametrize("command", ["sweep", "envelope", "control"])
def test_workers_default_to_the_cpus(command):
    assert "default: the number of CPUs" in " ".join(_help(command).split())


def test_the_study_configs_default_to_the_cpus():
    from studies.control import ControlConfig
    from studies.envelope import EnvelopeConfig

    assert ControlConfig().workers == EnvelopeConfig().workers == default_workers()
