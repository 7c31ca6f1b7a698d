"""Problem 5, algorithmic damping of the fixed-fixed string.

The spectral radius of every mode, fitted from the simulated modal trajectories, against
the closed-form HHT amplification matrix (:mod:`studies.exact.hht`) and its limit
``(1 + alpha) / (1 - alpha)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from studies.exact.hht import spectral_radius, spectral_radius_infinity
from studies.verification.common import FIXED_FIXED, NEWTON_TOL_STIFF, load_config

__all__ = ["DampingResult", "string_damping"]


@dataclass
class DampingResult:
    alpha: float
    omega_dt: np.ndarray  # (n,) w_j dt of every mode and every dt
    measured: np.ndarray  # (n,) spectral radius fitted to the simulated modal trajectory
    closed: np.ndarray  # (n,) closed form at w_j dt
    dts: np.ndarray
    elements: int

    @property
    def rho_inf(self) -> float:
        return spectral_radius_infinity(self.alpha)

    @property
    def top(self) -> tuple[float, float]:
        """(w dt, measured radius) of the highest mode at the largest dt."""
        i = int(np.argmax(self.omega_dt))
        return float(self.omega_dt[i]), float(self.measured[i])


def _fit_radius(X: np.ndarray) -> float:
    """Spectral radius of the 3 x 3 matrix A with X[:, n + 1] = A X[:, n] (least squares)."""
    s = np.abs(X).max(axis=1, keepdims=True)
    s[s == 0] = 1.0
    Y = X / s  # row scaling (a similarity), for the conditioning of the fit
    A = np.linalg.lstsq(Y[:, :-1].T, Y[:, 1:].T, rcond=None)[0].T
    return float(np.abs(np.linalg.eigvals(A)).max())


def string_damping(
    alpha: float, dts: Sequence[float], *, elements: int = 64, steps: int = 16, seed: int = 1
) -> DampingResult:
    """Spectral radius of every mode of the fixed-fixed string under HHT-alpha.

    The string (``data/examples/fixed_fixed.toml``) starts from a random displacement, at
    rest, so that every mode is excited; each modal trajectory ``(y, dt y', dt^2 y'')``,
    ``y = phi^T M q`` with M-orthonormal modes, is fitted by a 3 x 3 amplification matrix.
    The system is linear with constant M and K, so the scheme acts on each mode alone.
    """
    import scipy.linalg as sla

    from fem.cable_model import CableModel
    from studies.run import make_stepper

    cfg = load_config(
        FIXED_FIXED,
        f"mesh.elements_per_span={elements}",
        f"solver.alpha={float(alpha)!r}",
        f"solver.newton_tol={float(NEWTON_TOL_STIFF)!r}",
    )
    model = CableModel(cfg)
    z = np.zeros(model.ndof)
    K = model.evaluate(0.0, z, z).K.toarray()
    M = model.mass_matrix(z).toarray()
    lam, Phi = sla.eigh(K, M)
    w = np.sqrt(lam)
    P = Phi.T @ M  # modal projection
    q0 = np.random.default_rng(seed).standard_normal(model.ndof) * 1e-3
    W, meas = [], []
    for dt in dts:
        stepper = make_stepper(cfg)
        s = stepper.start(model, 0.0, q0, z)
        traj = [np.stack([P @ s.q, dt * (P @ s.v), dt * dt * (P @ s.a)])]
        for _ in range(steps):
            s = stepper.step(model, s, dt)
            traj.append(np.stack([P @ s.q, dt * (P @ s.v), dt * dt * (P @ s.a)]))
        X = np.stack(traj, axis=-1)  # (3, modes, steps + 1)
        W.append(w * dt)
        meas.append([_fit_radius(X[:, j, :]) for j in range(len(w))])
    W, meas = np.concatenate(W), np.concatenate(meas)
    return DampingResult(
        alpha, W, meas, spectral_radius(alpha, W), np.asarray(dts, float), elements
    )
