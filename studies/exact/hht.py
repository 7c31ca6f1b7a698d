"""HHT-alpha on the undamped oscillator ``x'' + w^2 x = 0``, in closed form.

Hilber, Hughes & Taylor (1977); Hughes, *The Finite Element Method* (1987), section 9.3.
Hilber's convention: alpha in [-1/3, 0], ``gamma = 1/2 - alpha``,
``beta = (1 - alpha)^2 / 4``; alpha = 0 is the trapezoidal rule.

In the variables ``x = (q, dt v, dt^2 a)`` one step is ``x_{n+1} = A(W) x_n`` with
``W = w dt``.  ``A`` follows from the three defining equations of a step, written in
units where dt = 1,

    a_{n+1} + (1 + alpha) W^2 q_{n+1} - alpha W^2 q_n = 0,
    q_{n+1} = q_n + v_n + (1/2 - beta) a_n + beta a_{n+1},
    v_{n+1} = v_n + (1 - gamma) a_n + gamma a_{n+1},

which give ``a_{n+1} = -W^2 [q_n + (1 + alpha)(v_n + (1/2 - beta) a_n)] / Delta`` with
``Delta = 1 + (1 + alpha) beta W^2``.  Derived here from those equations alone, not from
:mod:`solvers.hht`, so that the integrator can be checked against it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "amplification_matrix",
    "spectral_radius",
    "spectral_radius_infinity",
    "phase_coefficient",
]


def amplification_matrix(alpha: float, W: float) -> np.ndarray:
    """Amplification matrix A (3 x 3) of one HHT step at ``W = w dt``.

    Column k is the step taken from the k-th basis state of ``(q, dt v, dt^2 a)``.

    Parameters
    ----------
    alpha : float
        HHT parameter, in [-1/3, 0] for the scheme's stability (not checked here).
    W : float
        ``w dt``, dimensionless.
    """
    g, b = 0.5 - alpha, 0.25 * (1.0 - alpha) ** 2
    W2 = W * W
    A = np.zeros((3, 3))
    for k in range(3):
        q0, v0, a0 = np.eye(3)[k]
        a1 = (-(1.0 + alpha) * W2 * (q0 + v0 + (0.5 - b) * a0) + alpha * W2 * q0) / (
            1.0 + (1.0 + alpha) * b * W2
        )
        A[:, k] = (q0 + v0 + (0.5 - b) * a0 + b * a1, v0 + (1.0 - g) * a0 + g * a1, a1)
    return A


def spectral_radius(alpha: float, W: float | np.ndarray) -> np.ndarray:
    """Largest |eigenvalue| of :func:`amplification_matrix` at each W.

    Returns an array of shape ``(n,)`` for n values of W (a scalar W gives shape (1,)).
    """
    W = np.atleast_1d(np.asarray(W, float))
    return np.array([np.abs(np.linalg.eigvals(amplification_matrix(alpha, w))).max() for w in W])


def spectral_radius_infinity(alpha: float) -> float:
    """The limit ``(1 + alpha) / (1 - alpha)`` of the spectral radius as ``W -> inf``."""
    return (1.0 + alpha) / (1.0 - alpha)


def phase_coefficient(alpha: float) -> float:
    """b in ``w_num / w = 1 - b (w dt)^2`` of the principal root (1/12 for alpha = 0).

    Read off the principal root's phase at ``W = 1e-2``, where the next term of the
    expansion, ``O(W^2)`` relative to b, is ~1.5e-5 of it (alpha = 0: the phase is
    ``2 atan(W / 2)``, so the estimate is ``1/12 - W^2 / 80``).  Round-off: the phase
    comes out of ``eigvals`` to ~1e-14, which divided by ``W^3`` is ~2e-7 of b.
    """
    W = 1e-2
    lam = np.linalg.eigvals(amplification_matrix(alpha, W))
    principal = lam[np.argmax(np.abs(lam))]  # of the complex pair; the spurious root is ~0
    return (1.0 - abs(float(np.angle(principal))) / W) / W**2
