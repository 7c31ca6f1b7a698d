"""The time loop reproduces the histories recorded before it was rewritten (issue 8).

``tests/data/pinned/*.npz`` were written by ``scripts/pin_histories.py`` on the commit
named inside each file, with the Python HHT loop of that time.  The rewritten loop takes
the same HHT-alpha steps with the same Newton decisions; only the order of floating-point
operations differs (a bordered-banded LDL^T instead of CHOLMOD, fused assembly).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from fem import config
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from pin_histories import CASES  # noqa: E402

# Agreement relative to each channel's largest magnitude.  The steps are the same; the
# linear solves differ in rounding (~1e-16 relative), which HHT carries forward without
# growth on these stable runs (measured below 1e-13); Newton stops at the same
# iteration unless a residual sits within rounding of the tolerance.
PINNED_RTOL = 1e-12


@pytest.mark.parametrize("case", sorted(CASES))
def test_histories_match_pinned(case):
    path, sets = CASES[case]
    pinned = np.load(ROOT / "tests" / "data" / "pinned" / f"{case}.npz")
    res = run(config.load(ROOT / path, sets))
    np.testing.assert_allclose(res.time, pinned["time"], rtol=0, atol=1e-12)
    bad = []
    for key in pinned.files:
        if key in ("time", "commit"):
            continue
        assert key in res.data, f"{case}: channel {key} no longer recorded"
        ref, ours = pinned[key], res.data[key]
        scale = max(np.abs(ref).max(), 1e-300)
        err = np.abs(ours - ref).max() / scale
        if err > PINNED_RTOL:
            bad.append(f"{key}: {err:.2e}")
    assert not bad, f"{case}: " + ", ".join(bad)
