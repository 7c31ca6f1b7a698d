"""Planar-cable kernels with harmonic body forces (a tensioner or anchor force that varies
in time), to the loop protocol.

A body's force along its axis is ``force + force_amplitude cos(2 pi force_frequency t)``
(``[[bodies]]`` keys; docs/theory.md 5.5).  The constant part is the planar kernels'
``f_const``; the harmonic part is added here, so that :mod:`fem.planar_kernels` is unchanged
and a model without one runs the plain kernels.  The model's data is
:class:`ForcedData`: the fields of :class:`fem.planar_kernels.PlanarData` and two more,
``force_dof`` (the body DOFs that carry a harmonic force) and ``force_par`` (amplitude N,
angular frequency rad/s).  The kernels call the planar ones on it (Numba compiles them for
this tuple type) and add, at time t:

* :func:`evaluate`: the force on ``f_ext`` (it depends on t only: no tangent);
* :func:`audit`: its power ``F(t) v`` in the applied-force power;
* :func:`record`: the whole applied force of each such body (constant plus harmonic),
  written after the planar channels (``<body>/applied_force``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import planar_kernels as pk
from fem.planar_kernels import after_step

# compiled without Numba's runtime (_nrt=False) unless a function allocates: no reference
# counting of the arrays handed in (docs/theory.md, 4.2)

__all__ = ["ForcedData", "forced_data", "evaluate", "audit", "after_step", "record"]

ForcedData = NamedTuple(
    "ForcedData",
    [
        *pk.PlanarData.__annotations__.items(),
        ("force_dof", np.ndarray),  # (k,) int64: body DOFs with a harmonic force
        ("force_par", np.ndarray),  # (k, 2): amplitude (N), angular frequency (rad/s)
    ],
)
ForcedData.__doc__ = "PlanarData with harmonic body forces (module docstring)."


def forced_data(data: pk.PlanarData, dofs: np.ndarray, par: np.ndarray) -> ForcedData:
    """``data`` with the harmonic forces on ``dofs`` (amplitude N, angular frequency rad/s
    per row of ``par``)."""
    return ForcedData(
        *data,
        np.ascontiguousarray(dofs, dtype=np.int64),
        np.ascontiguousarray(par, dtype=np.float64).reshape(len(dofs), 2),
    )


@njit(cache=True, inline="always", _nrt=False)
def _harmonic(m, k, t):
    return m.force_par[k, 0] * math.cos(m.force_par[k, 1] * t)


@njit(cache=True, _nrt=False)
def evaluate(m, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices):
    """:func:`fem.planar_kernels.evaluate` plus the harmonic body forces on ``f_ext``."""
    code = pk.evaluate(m, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices)
    for k in range(m.force_dof.shape[0]):
        f_ext[m.force_dof[k]] += _harmonic(m, k, t)
    return code


@njit(cache=True, _nrt=False)
def audit(m, t, q, v, energy, power):
    """:func:`fem.planar_kernels.audit` with the harmonic forces' power in the
    applied-force power (power[1])."""
    code = pk.audit(m, t, q, v, energy, power)
    for k in range(m.force_dof.shape[0]):
        power[1] += _harmonic(m, k, t) * v[m.force_dof[k]]
    return code


@njit(cache=True, _nrt=False)
def record(m, t, q, v, a, row):
    """:func:`fem.planar_kernels.record`, then the applied force (constant plus harmonic,
    N) of each body with a harmonic force in the last entries of the row."""
    code = pk.record(m, t, q, v, a, row)
    n = m.force_dof.shape[0]
    base = row.shape[0] - n
    for k in range(n):
        d = m.force_dof[k]
        row[base + k] = m.f_const[d] + _harmonic(m, k, t)
    return code
