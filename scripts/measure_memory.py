"""Peak memory of a run against its size: the data behind studies.resources' estimate.

    python scripts/measure_memory.py            # a table: size, DOFs, peak RSS, estimate
    python scripts/measure_memory.py --kinematics planar --sizes 4096:20,16384:20

Each size runs in a fresh process (peak RSS is per process): the validation case with
N elements per span for a few steps (output every step), for the Python and the compiled
loop and both output settings.  Prints the measured peak resident set (VmHWM), the
estimate of studies.resources.estimate_memory and their ratio.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys
from fem import config
from studies.run import run
from studies.resources import estimate_memory
N, fields, backend, steps, out, kinematics = sys.argv[1:7]
ramp = [] if int(steps) >= 20 else [f"load.ramp_time={int(steps) * 1e-3!r}"]
cfg = config.load("data/paper.toml", [f"mesh.elements_per_span={N}",
    f"solver.t_end={int(steps) * 1e-3!r}", "output.every=1", f'output.fields="{fields}"',
    f'solver.backend="{backend}"', f'cable.kinematics="{kinematics}"', *ramp])
est = estimate_memory(cfg)
run(cfg, out, overwrite=True)
hwm = next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmHWM"))
print(json.dumps({"N": int(N), "fields": fields, "backend": backend, "ndof": est.ndof,
    "kinematics": kinematics,
    "peak": hwm, "estimate": est.total}))
"""


def measure(N: int, fields: str, backend: str, steps: int, kinematics: str, out: Path) -> dict:
    """Peak RSS and estimate of one run in a fresh process (the CHILD script)."""
    r = subprocess.run(
        [sys.executable, "-c", CHILD, str(N), fields, backend, str(steps), str(out), kinematics],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kinematics", default="axial", choices=("axial", "planar"))
    p.add_argument(
        "--sizes",
        default="1024:250,16384:250,131072:20",
        help="elements per span and steps, N:steps,... (default: %(default)s)",
    )
    p.add_argument("--backends", default="python,compiled")
    p.add_argument("--fields", default="spans,full")
    args = p.parse_args(argv)
    sizes = [tuple(int(x) for x in item.split(":")) for item in args.sizes.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for backend in args.backends.split(","):
            for fields in args.fields.split(","):
                for N, steps in sizes:
                    rows.append(
                        measure(N, fields, backend, steps, args.kinematics, Path(d) / "m.h5")
                    )
                    x = rows[-1]
                    print(
                        f"{x['kinematics']:>6} {x['backend']:>8} {x['fields']:>5} N={x['N']:>7} "
                        f"ndof={x['ndof']:>7}"
                        f" peak {x['peak'] / 2**20:8.0f} MiB  estimate "
                        f"{x['estimate'] / 2**20:8.0f} MiB  ratio {x['estimate'] / x['peak']:.2f}",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
