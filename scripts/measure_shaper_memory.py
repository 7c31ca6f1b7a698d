"""Peak memory of the automatic shaper modes' eigen-analysis against studies.resources'
``drive`` term (the data behind ``EIGEN_BYTES_PER_DOF2`` and ``EIGEN_BYTES_PER_DOF``).

    python scripts/measure_shaper_memory.py 100 200     # elements per span

Each size runs in a fresh process: the validation case's model is built first (so that
its own memory and the kernels' loading are not counted), then
:func:`fem.linearise.shaping_modes` ranks one mode; the rise of the peak resident set
(ru_maxrss) over it is printed beside the estimate's ``drive`` term.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import resource, sys, time
from fem import config
from fem.linearise import shaping_modes
from studies.resources import _counts, drive_bytes
from studies.run import build_model

n = int(sys.argv[1])
sets = [f"mesh.elements_per_span={n}"]
build_model(config.load("data/paper.toml", sets))
cfg = config.load("data/paper.toml", [*sets, "drive.shaper=zv"])
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
t0 = time.perf_counter()
shaping_modes(cfg, build_model, 1)
rise = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - before
ndof = _counts(cfg)[0]
est = drive_bytes(cfg, ndof)
print(f"{n:8d} {ndof:6d} {time.perf_counter() - t0:7.1f} s {rise / 2**20:9.1f} MiB "
      f"{est / 2**20:9.1f} MiB {est / rise:6.2f}")
"""


def main(argv: list[str]) -> None:
    print("elements   DOFs    time       rise    estimate  ratio")
    for n in argv or ["100", "200"]:
        subprocess.run([sys.executable, "-c", CHILD, n], cwd=ROOT, check=True)


if __name__ == "__main__":
    main(sys.argv[1:])
