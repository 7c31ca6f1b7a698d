"""The exact Coulomb stick shared by the lumped capstan element (:mod:`fem.traction`) and
the bearings (:mod:`fem.bearing`): one DOF that is either held or moving one way under a
limited force (docs/theory.md 3.9 and 3.10).

Each user keeps a state row of ``N_STATE`` columns per DOF: the committed set (0 held,
+-1 moving that way) and force of the last accepted step, the working set and force of
the last evaluation, the time of the step being solved and how often its set changed
there.  At every evaluation :func:`decide` updates the working set from the DOF's
reaction (the force that would hold it) and its rate; a held DOF is then eliminated as a
prescribed speed is (:func:`hold`, :func:`hold_matrices`; :func:`fem.history.constrain`),
and after an accepted step :func:`commit_set` makes the working set the step's.
"""

from __future__ import annotations

from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)

__all__ = [
    "S_SET_C",
    "S_FORCE_C",
    "S_SET",
    "S_FORCE",
    "S_TIME",
    "S_FLIPS",
    "N_STATE",
    "HOLD_EPS",
    "MAX_FLIPS",
    "decide",
    "hold",
    "hold_matrices",
    "commit_set",
]

S_SET_C, S_FORCE_C, S_SET, S_FORCE, S_TIME, S_FLIPS = range(6)
N_STATE = 6
# The hold constraint's mass diagonal, as a time times c (fem.history's eps): it keeps M
# regular at the start, where the bordered solver's Gauss-Jordan on the body block calls a
# pivot below 1e-14 of the block's largest entry zero (1e-14 s c, fem.history's, was below
# that beside the 1200 kg vehicle at 16 elements per span: m_g = 0.55 kg, c = 1e3 N s/m);
# while the DOF is held its acceleration is zero and this changes nothing, at a move ->
# hold step it leaves a held rate of 1e-8 s times the acceleration there (then reset)
HOLD_EPS = 1e-8
# The active set may change this often while one step (one time t) is solved; beyond, it
# is kept, so that a set that flips between iterates cannot cycle (never reached in the
# tests: a transition takes one or two changes)
MAX_FLIPS = 8


@njit(cache=True, _nrt=False)
def decide(st, t, reaction, limit, rate):
    """The working set after this iterate, written to ``st[S_SET]``; True if it changed.

    Held -> moving when ``|reaction| > limit`` (the way the reaction pushes); moving ->
    held when the rate has turned against the set (the DOF stopped within the step: whether
    it then moves on the other way is decided at the next, held, iterate, since the
    reaction at a moving iterate is the limit force itself)."""
    if t != st[S_TIME]:  # a new step (or piece of one): count its changes afresh
        st[S_TIME] = t
        st[S_FLIPS] = 0.0
    s = st[S_SET]
    new = s
    if s == 0.0:
        if abs(reaction) > limit:
            new = 1.0 if reaction > 0.0 else -1.0
    elif s * rate < 0.0:
        new = 0.0
    changed = new != s and st[S_FLIPS] < MAX_FLIPS
    if changed:
        st[S_SET] = new
        st[S_FLIPS] += 1.0
    return changed


@njit(cache=True, _nrt=False)
def hold(i, c, v, a, f_int, f_ext, Ma):
    """DOF ``i``'s residual becomes the hold constraint's ``HOLD_EPS c a + c v``."""
    Ma[i] = HOLD_EPS * c * a[i]
    f_int[i] = c * v[i]
    f_ext[i] = 0.0


@njit(cache=True, _nrt=False)
def hold_matrices(diag, zero, c, K, C, M):
    """The held DOF's diagonal (CSC position ``diag``) becomes the constraint's; its other
    positions in its row and column (``zero``, entries < 0 skipped) are cleared."""
    K[diag] = 0.0
    C[diag] = c
    M[diag] = HOLD_EPS * c
    for k in range(zero.shape[0]):
        z = zero[k]
        if z >= 0:
            K[z] = 0.0
            C[z] = 0.0
            M[z] = 0.0


@njit(cache=True, _nrt=False)
def commit_set(st, i, v, a, restart):
    """After an accepted step: the working set and force become the committed ones.  A DOF
    that has just been held gets its rate and acceleration set to zero (the transition step
    leaves them at ``alpha r_n / c`` and its Newmark value) and the loop is asked to restart
    the step history, so that it then stays put to the bit."""
    if st[S_SET] == 0.0 and (st[S_SET_C] != 0.0 or a[i] != 0.0 or v[i] != 0.0):
        v[i] = 0.0
        a[i] = 0.0
        restart[0] = 1
    st[S_SET_C] = st[S_SET]
    st[S_FORCE_C] = st[S_FORCE]
