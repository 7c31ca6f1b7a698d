"""Peak memory of a run against its size: the data behind studies.resources' estimate.

    python scripts/measure_memory.py            # a table: size, DOFs, peak RSS, estimate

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
N, fields, backend, steps, out = sys.argv[1:6]
cfg = config.load("data/paper.toml", [f"mesh.elements_per_span={N}",
    f"solver.t_end={int(steps) * 1e-3!r}", "output.every=1", f'output.fields="{fields}"',
    f'solver.backend="{backend}"'])
est = estimate_memory(cfg)
run(cfg, out, overwrite=True)
hwm = next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmHWM"))
print(json.dumps({"N": int(N), "fields": fields, "backend": backend, "ndof": est.ndof,
    "peak": hwm, "estimate": est.total}))
"""


def main() -> int:
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for backend in ("python", "compiled"):
            for fields in ("spans", "full"):
                for N, steps in ((1024, 250), (16384, 250), (131072, 20)):
                    r = subprocess.run(
                        [
                            sys.executable,
                            "-c",
                            CHILD,
                            str(N),
                            fields,
                            backend,
                            str(steps),
                            str(Path(d) / "m.h5"),
                        ],
                        cwd=ROOT,
                        capture_output=True,
                        text=True,
                        check=True,
                    )
                    rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
                    x = rows[-1]
                    print(
                        f"{x['backend']:>8} {x['fields']:>5} N={x['N']:>7} ndof={x['ndof']:>7}"
                        f" peak {x['peak'] / 2**20:8.0f} MiB  estimate "
                        f"{x['estimate'] / 2**20:8.0f} MiB  ratio {x['estimate'] / x['peak']:.2f}",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
