"""Record the histories the refactored time loop must reproduce (tests/test_pinned.py).

Run once on the commit before the time loop was rewritten (issue 8): it writes
``tests/data/pinned/<case>.npz`` with every recorded channel of each case.  Kept so that
the provenance of the pinned data can be read and, on that commit, reproduced:

    python scripts/pin_histories.py
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# case name -> (config file, overrides); the same lists are in tests/test_pinned.py
CASES = {
    "validation_fe": ("data/paper.toml", ["mesh.elements_per_span=16", "output.every=10"]),
    "validation_paper": ("data/paper.toml", ['system.model="paper"', "output.every=10"]),
    "tip_mass": ("data/examples/tip_mass.toml", ["output.every=2"]),
    "slack_paper": (
        "data/paper.toml",
        ['system.model="paper"', "cable.slack=true", "cable.pretension=1500", "output.every=10"],
    ),
}


def main() -> None:
    import sys

    sys.path.insert(0, str(ROOT))
    from fem import config
    from studies.run import run

    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    out = ROOT / "tests" / "data" / "pinned"
    out.mkdir(parents=True, exist_ok=True)
    for name, (path, sets) in CASES.items():
        res = run(config.load(ROOT / path, sets))
        arrays = {"time": res.time}
        arrays |= {k: v for k, v in res.data.items() if k != "solver/iterations"}
        np.savez_compressed(out / f"{name}.npz", commit=np.array(commit), **arrays)
        print(f"{name}: {len(res.time)} records, {len(arrays) - 1} channels")


if __name__ == "__main__":
    main()
