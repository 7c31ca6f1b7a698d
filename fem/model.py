"""The interface between a mechanical model and the time integrator.

A model describes ``M(q) a + f_int(q, v, t) = f_ext(q, v, t)``.  The integrator asks
for the mass matrix, the two force vectors and the tangents of the residual
``r = f_int - f_ext``: ``K = dr/dq`` and ``C = dr/dv``.  Both tangents are returned
in a sparsity pattern fixed by the model's topology, so that the linear solver can
reuse its symbolic factorisation (it notices a changed pattern by itself).

The model also reports, outside the time-step loop, energies and powers for the
energy audit and named output channels for the recorder.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.sparse as sp

__all__ = ["Evaluation", "Model", "PatternModel", "Channel", "span_channels"]


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Forces and tangents at one (t, q, v).

    Attributes
    ----------
    f_int, f_ext : ndarray, shape (ndof,)
        Internal (cable, tensioner springs and dampers) and applied (torque, constant
        tensioner force, drag) generalised forces, N or N m.
    K, C : scipy.sparse.csc_matrix, shape (ndof, ndof)
        Symmetric tangents of ``f_int - f_ext`` with respect to q and v.
    """

    f_int: np.ndarray
    f_ext: np.ndarray
    K: sp.csc_matrix
    C: sp.csc_matrix


@dataclass(frozen=True, slots=True)
class Channel:
    """A named output quantity: values at one instant, SI unit, and a description."""

    value: np.ndarray | float
    unit: str
    description: str


class Model(Protocol):
    """What :mod:`solvers` needs of a mechanical model."""

    ndof: int

    def mass_matrix(self, q: np.ndarray) -> sp.csc_matrix: ...

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation: ...

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]: ...


class PatternModel(Model, Protocol):
    """A model whose M, K, C share one fixed CSC pattern (the fast path of HHT).

    ``pattern = (indptr, indices)``; the ``*_data`` methods return the CSC data arrays
    on it, so the time-step loop builds no sparse-matrix objects.
    """

    pattern: tuple[np.ndarray, np.ndarray]

    def mass_data(self, q: np.ndarray) -> np.ndarray: ...

    def evaluate_data(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...


def span_channels(
    name: str, tension: np.ndarray, elongation: np.ndarray, slack: np.ndarray, full: bool
) -> dict[str, Channel]:
    """Output channels of one span from its element tensions (N) and elongations (m).

    Always the span's extrema and its total elongation; per-element arrays if ``full``.
    """
    out = {
        f"spans/{name}/tension_max": Channel(tension.max(), "N", "largest element tension"),
        f"spans/{name}/tension_min": Channel(tension.min(), "N", "smallest element tension"),
        f"spans/{name}/tension_mean": Channel(tension.mean(), "N", "mean element tension"),
        f"spans/{name}/tension_start": Channel(tension[0], "N", "tension at the span's start"),
        f"spans/{name}/tension_end": Channel(tension[-1], "N", "tension at the span's end"),
        f"spans/{name}/elongation": Channel(
            elongation.sum(), "m", "elongation of the span beyond pretension"
        ),
        f"spans/{name}/slack_count": Channel(
            int(np.count_nonzero(slack)), "1", "number of slack elements"
        ),
    }
    if full:
        out |= {
            f"spans/{name}/tension": Channel(tension, "N", "tension of each element"),
            f"spans/{name}/segment_elongation": Channel(
                elongation, "m", "elongation beyond pretension of each element"
            ),
            f"spans/{name}/slack": Channel(
                slack.astype(np.int8), "1", "1 where an element is slack"
            ),
        }
    return out
