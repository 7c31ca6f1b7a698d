"""Numba pieces of the HHT-alpha step, shared by the compiled run loops.

The same formulas as :class:`solvers.hht.HHT` (docs/theory.md, section 4), for loops
that run entirely in compiled code (``fem/paper_kernels.py``, ``fem/cable_loop.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["newmark_parameters", "weighted_residual"]


@njit(cache=True)
def newmark_parameters(alpha):
    """(beta, gamma) of HHT-alpha in Hilber's convention."""
    return 0.25 * (1.0 - alpha) ** 2, 0.5 - alpha


@njit(cache=True)
def weighted_residual(Ma, f_int, f_ext, r_prev, alpha):
    """The alpha-weighted residual R, the force residual r = f_int - f_ext, and
    |R| relative to the largest force in the balance (the Newton convergence measure)."""
    r = f_int - f_ext
    R = Ma + (1.0 + alpha) * r - alpha * r_prev
    scale = max(
        np.linalg.norm(Ma),
        np.linalg.norm(f_int),
        np.linalg.norm(f_ext),
        abs(alpha) * np.linalg.norm(r_prev),
        1e-30,
    )
    return R, r, np.linalg.norm(R) / scale
