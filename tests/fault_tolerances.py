"""Tolerances and waiting times of the fault suites (tests/test_faults_*.py), each with
its reason."""

import math

# The ramp rule (fem.config.MIN_RAMP_STEPS): the error of the speed ramp over n steps is
# the trapezoidal rule's on a half sine, (pi / n)^2 / 12 to leading order.  The next term
# is O(n^-4) (2e-6 at n = 20) and the reference run (8 times finer) carries 1/64 of the
# error itself, so the measured error sits within a few percent of the formula; a factor
# 1.25 either way leaves room for the vehicle's response to the drive (not the integral
# of the drive itself) without letting a wrong exponent pass (n = 10 would be 4x off).
RAMP_ERROR_FACTOR = 1.25


def ramp_error(n: int) -> float:
    """Leading-order relative error of a half-sine ramp integrated over ``n`` steps."""
    h = math.pi / n
    return 1.0 - (h / 2.0) / math.tan(h / 2.0)


# Seconds a process may take to go after its parent was killed: PR_SET_PDEATHSIG acts at
# once; the margin is for a loaded 2-core machine scheduling the kill.
ORPHAN_DEADLINE = 5.0

# Seconds to wait for a child process to reach a state (a case file locked, a worker
# running) before a test gives up: a spawn start imports NumPy, SciPy, h5py and Numba
# (about 1-2 s here), twice that on a loaded machine.
START_DEADLINE = 60.0

# The memory estimate must bound the measured peak of a run (it is a refusal threshold,
# so an estimate below the truth would let a too-large run start); it may exceed it by
# the margins documented in studies.resources (measured ratios 1.03-2.03, never below
# 1, over both backends, both output settings and 1024-131072 elements per span; 2.03 is a
# 20-step run at 131072 per span, shorter than the estimate's chunk; the sizes tested here
# measure 1.3-1.4).
MEMORY_ESTIMATE_MAX_RATIO = 2.0
# Peak memory of a run 4 times longer (test_peak_memory_does_not_grow_with_run_length):
# the per-step scalars kept in memory and HDF5's chunk indices, about 10 MB, with room for
# the few MB that peaks vary by from run to run; the HDF5 caches it guards against added 117.
MEMORY_GROWTH_MB = 25.0
