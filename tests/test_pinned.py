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

# Agreement of the state histories (positions, velocities, angles, lengths, momenta,
# torques, energies, work), relative to each channel's largest magnitude.  The steps are
# the same; the linear solves differ in rounding (~1e-16 relative), which HHT carries
# forward without growth on these stable runs; Newton takes the same number of
# corrections (one per step here).
PINNED_RTOL = 1e-12
# Channels formed by cancellation from the state: an elongation u_j - u_i is down to 3e-5
# of the displacements it is the difference of (segment elongations of span b: 2.6e-4 m
# at displacements of 8 m), so their ~1e-15 relative rounding is up to ~3e-11 of it;
# tensions (T0 + EA delta / h) and accelerations (solved from the stiff force balance)
# inherit it.  Measured at most 1.4e-11.
DERIVED_RTOL = 1e-10
DERIVED = ("elongation", "tension", "acceleration")
# The audit residual and the remesh work are differences of energies of the size of the
# input work (about 3.6e3 J): compared relative to it (measured 1.2e-14).
AUDIT_RTOL = 1e-12
AUDIT_DIFFERENCES = ("audit/residual", "audit/work/remesh")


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
        if key in AUDIT_DIFFERENCES:
            scale, rtol = np.abs(pinned["audit/input_work"]).max(), AUDIT_RTOL
        else:
            derived = any(part in key.rsplit("/", 1)[-1] for part in DERIVED)
            scale, rtol = np.abs(ref).max(), DERIVED_RTOL if derived else PINNED_RTOL
        err = np.abs(ours - ref).max() / max(scale, 1e-300)
        if err > rtol:
            bad.append(f"{key}: {err:.2e} > {rtol:.0e}")
    assert not bad, f"{case}: " + ", ".join(bad)
