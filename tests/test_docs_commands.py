"""Every command and Python snippet that README.md and docs/*.md show is run as written.

A documented command is a promise (the README's three-mode ZV command was once refused by
the config it documents). Each one runs in a scratch folder holding a copy of the shipped
configs (``data/``), as a reader would run it from the repository's root, and must exit 0:

* ``studies.run`` and ``cableloop run`` commands run at 4 elements per span (appended as a
  last ``--set``, so every key the command sets itself still applies): fast;
* every other study runs exactly as written: marked slow (the benchmark's commands, minutes
  each, are marked benchmark: ``python -m pytest -m benchmark``);
* a Dask command naming a scheduler that is not there must be refused in one line (exit 2);
* the set-up commands and the test suite's own commands are left to CI, which runs them.

A command whose comment says ``exits N`` must exit N (a study that marks some of its cases
as failing their checks exits 3, and says so). Python snippets run in the same way, after the
command that makes the file they read (a guide whose snippets have a test of their own is
named in :data:`COVERED`).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: guides whose Python snippets a test of their own runs, with the data they need
COVERED = {
    "docs/api.md": "tests/test_api.py::test_the_api_guide_example_runs",
    "docs/postprocessing.md": "tests/test_postprocessing.py",
    "docs/sweeps.md": "tests/test_sweep.py::test_the_python_snippet_of_sweeps_md_runs_as_a_script",
}

#: what makes the file a snippet reads: the commands that write it, as a reader runs them
PRODUCERS = {
    "data/results/convergence.h5": ["python -m studies.convergence --quick"],
    "data/results/verification.h5": ["python -m studies.verification --quick"],
    "run.h5": ["python -m studies.run --out run.h5 --set mesh.elements_per_span=4"],
}

FAST_MESH = "mesh.elements_per_span=4"


@dataclass(frozen=True)
class Command:
    where: str  # file:line
    text: str  # the command as documented (continuations joined, comment cut)
    expect: int = 0  # the exit code its comment promises ("exits 3: ..."), else 0

    @property
    def words(self) -> list[str]:
        return shlex.split(self.text)


def _commands_of(path: Path) -> list[Command]:
    """The shell commands of a markdown file: lines of indented or fenced code blocks that
    start with ``python -m``, ``cableloop`` or ``bash``, with ``\\`` continuations joined
    and a trailing ``# comment`` cut."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out: list[Command] = []
    fenced, lang, i = False, "", 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("```"):
            fenced, lang = not fenced, line.strip()[3:]
            i += 1
            continue
        in_code = (fenced and lang in ("", "sh", "bash", "console", "shell")) or (
            not fenced and line.startswith("    ")
        )
        text = line.strip()
        if in_code and re.match(r"(python -m |cableloop\b|bash )", text):
            start = i
            while text.endswith("\\") and i + 1 < len(lines):
                i += 1
                text = text[:-1].rstrip() + " " + lines[i].strip()
            words = shlex.split(text, comments=True)
            rel = path.relative_to(ROOT)
            promised = re.search(r"#.*\bexits (\d+)", text)
            text = " ".join(w if w == "&&" else shlex.quote(w) for w in words)
            expect = int(promised[1]) if promised else 0
            out.append(Command(f"{rel}:{start + 1}", text, expect))
        i += 1
    return out


def documented_commands() -> list[Command]:
    return [c for doc in DOCS for c in _commands_of(doc)]


def _snippets() -> list[tuple[str, str]]:
    out = []
    for doc in DOCS:
        rel = str(doc.relative_to(ROOT))
        if rel in COVERED:
            continue
        text = doc.read_text(encoding="utf-8")
        for m in re.finditer(r"```python\n(.*?)```", text, flags=re.S):
            line = text[: m.start()].count("\n") + 1
            out.append((f"{rel}:{line}", m.group(1)))
    return out


def kind(cmd: Command) -> str:
    """How a documented command is tested: 'ci', 'refused', 'fast' or 'slow'."""
    w = cmd.words
    if w[0] == "bash" or "pytest" in w:
        return "ci"  # the set-up and the suite: .ci/run runs them
    if "--scheduler" in w:
        return "refused"
    if w[:3] == ["python", "-m", "studies.run"] or w[:2] == ["cableloop", "run"]:
        return "fast"
    if w[0] == "cableloop" and (len(w) == 1 or w[1].startswith("-")):
        return "fast"  # --help, --version
    return "slow"


def _fast_words(cmd: Command) -> list[str]:
    """A run command at a coarse mesh (the 8-DOF model has no mesh to coarsen)."""
    w = cmd.words
    if "system.model=paper" in w or 'system.model="paper"' in w or "--help" in w:
        return w
    if w[:2] == ["cableloop", "run"] or w[:3] == ["python", "-m", "studies.run"]:
        return [*w, "--set", FAST_MESH]
    return w


@pytest.fixture
def scratch(tmp_path) -> Path:
    """A folder laid out as the repository's root for a reader: the shipped configs."""
    shutil.copytree(ROOT / "data", tmp_path / "data", symlinks=False,
                    ignore=shutil.ignore_patterns("results"))  # fmt: skip
    return tmp_path


def _run(words: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    if words[0] == "python":
        words = [sys.executable, *words[1:]]
    elif words[0] == "cableloop":  # the console script, whether installed or not
        words = [sys.executable, "-m", "studies.console", *words[1:]]
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.run(words, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _params(which: str):
    def marks(c: Command) -> list:
        if which != "slow":
            return []
        # the benchmark measures for minutes: run with -m benchmark (docs/performance.md)
        return [pytest.mark.benchmark] if "studies.benchmark" in c.words else [pytest.mark.slow]

    return [
        pytest.param(c, id=f"{c.where}", marks=marks(c))
        for c in documented_commands()
        if kind(c) == which
    ]


def test_the_commands_are_found():
    """The extraction finds the README's commands, the continuation lines included."""
    found = {c.text for c in documented_commands()}
    assert "python -m studies.convergence --quick" in found
    assert any(t.startswith("bash scripts/setup.sh &&") for t in found)
    multi = [c for c in documented_commands() if c.where.startswith("docs/sweeps.md")]
    assert multi and all("\\" not in c.text for c in multi)
    assert len(found) >= 30


@pytest.mark.parametrize("cmd", _params("fast"))
def test_a_documented_run_command_runs(cmd, scratch):
    r = _run(_fast_words(cmd), scratch, timeout=600)
    assert r.returncode == cmd.expect, f"{cmd.where}: {cmd.text}\n{r.stderr[-2000:]}"
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("cmd", _params("slow"))
def test_a_documented_study_command_runs(cmd, scratch):
    r = _run(cmd.words, scratch, timeout=3000)
    assert r.returncode == cmd.expect, f"{cmd.where}: {cmd.text}\n{r.stderr[-2000:]}"
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("cmd", _params("refused"))
def test_a_documented_dask_command_without_its_scheduler_is_one_line(cmd, scratch):
    r = _run(cmd.words, scratch, timeout=600)
    assert r.returncode == 2, f"{cmd.where}: {cmd.text}\n{r.stderr[-2000:]}"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "scheduler" in lines[0], r.stderr


def _snippet_params():
    out = []
    for where, code in _snippets():
        needs = [f for f in PRODUCERS if f in code]
        slow = any(f.startswith("data/results/") for f in needs) or "elements_per_span=32" in code
        out.append(pytest.param(where, code, needs, id=where,
                                marks=[pytest.mark.slow] if slow else []))  # fmt: skip
    return out


@pytest.mark.parametrize("where, code, needs", _snippet_params())
def test_a_documented_python_snippet_runs(where, code, needs, scratch):
    for f in needs:
        for producer in PRODUCERS[f]:
            r = _run(shlex.split(producer), scratch, timeout=3000)
            assert r.returncode == 0, f"{producer} (for {where}): {r.stderr[-2000:]}"
    script = scratch / "snippet.py"
    script.write_text(code, encoding="utf-8")
    r = _run(["python", str(script)], scratch, timeout=1200)
    assert r.returncode == 0, f"{where}:\n{code}\n{r.stderr[-2000:]}"
