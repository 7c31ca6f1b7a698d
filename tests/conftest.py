"""Make the repository's packages importable when pytest is run as ``pytest`` (not only as
``python -m pytest`` from the repository root, which puts the root on sys.path itself), and
compile the models once before the tests start.

On a new version of the compiled code (a fresh clone, CI) each model's loop is compiled on
its first run: minutes, and a first run prints a line that it compiles (jitcache.announce).
The suite compiles them here, one model after another, before its workers start, so that no
test meets a compile: none waits minutes inside a timeout, and none sees the notice among
the lines it reads.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# (the kernel module whose loop a run compiles, the run that compiles it)
_SHORT = ["--set", "solver.t_end=0.05", "--set", "mesh.elements_per_span=4"]
MODELS = (
    ("cable_kernels", ["--config", "paper", *_SHORT]),
    ("paper_kernels", ["--config", "paper", "--set", "system.model=paper",
                       "--set", "solver.t_end=0.05"]),
    ("planar_kernels", ["--config", "paper", "--set", "cable.kinematics=planar", *_SHORT]),
    ("planar_forcing", ["--config", "examples/planar_parametric", "--set", "solver.t_end=0.05",
                        "--set", "mesh.elements_per_span=4"]),
)  # fmt: skip


def compile_models() -> list[str]:
    """Run a short case of each model whose loop is not in the cache; the models run."""
    import jitcache

    todo = [(m, args) for m, args in MODELS if not jitcache.loop_in_cache(m)]
    if not todo:
        return []
    print(
        f"\ntests: compiling {len(todo)} model(s) once for this version of the code "
        f"({', '.join(m for m, _ in todo)}; a few minutes on 2 cores)",
        file=sys.stderr,
        flush=True,
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        for i, (_, args) in enumerate(todo):
            cmd = [sys.executable, "-m", "studies.run", "--quiet", "--out", f"{tmp}/{i}.h5"]
            subprocess.run([*cmd, *args], cwd=ROOT, env=env, capture_output=True, check=False)
    return [m for m, _ in todo]


def pytest_sessionstart(session):
    # once, in the process that starts the workers (pytest-xdist runs this hook in its
    # controller before it starts them; a worker has ``workerinput``)
    # CABLELOOP_PRECOMPILE=0 skips it (a test then compiles what it runs, and only that)
    if not hasattr(session.config, "workerinput") and os.environ.get("CABLELOOP_PRECOMPILE") != "0":
        compile_models()
