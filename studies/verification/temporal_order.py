"""Problem 4, temporal order of HHT-alpha (alpha = 0, -0.1).

The released tip-mass bar against the exact-in-time solution of the same semi-discrete
system (:func:`studies.verification.tip_mass.semi_discrete_tip`), and the towing loop
(nonlinear: drag, moving tangent points, remeshing) by Richardson extrapolation in dt.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from studies.verification.common import NEWTON_TOL, PAPER, fitted_order, load_config, rms
from studies.verification.tip_mass import semi_discrete_tip, tip_release_config

__all__ = ["OrderResult", "tip_temporal_order", "loop_temporal_order"]


@dataclass
class OrderResult:
    problem: str  # "tip_mass" or "towing_loop"
    alpha: float
    dts: np.ndarray  # (K,) s
    error: np.ndarray  # (K,) tip: vs exact-in-time; loop: vs Richardson extrapolation
    differences: np.ndarray  # (K - 1,) |Q(dt_k) - Q(dt_k+1)|, for Richardson
    quantity: str
    unit: str

    @property
    def order(self) -> float:
        """Fitted order: of the errors (tip mass) or of successive differences (loop)."""
        if self.problem == "tip_mass":
            return fitted_order(self.dts, self.error)
        return fitted_order(self.dts[:-1], self.differences)


def tip_temporal_order(
    alpha: float,
    dts: Sequence[float],
    *,
    elements: int = 16,
    t_end: float = 0.1,
    tick: Callable[[], None] | None = None,
) -> OrderResult:
    """HHT error of the released tip-mass bar against its exact-in-time FE solution."""
    from studies.run import run as run_one

    err = []
    for dt in dts:
        cfg = tip_release_config(elements, dt, t_end, alpha=alpha)
        res = run_one(cfg)
        exact = semi_discrete_tip(cfg, res.time)
        err.append(rms(res.data["tip/position"] - exact))
        if tick is not None:
            tick()
    return OrderResult(
        "tip_mass",
        alpha,
        np.asarray(dts, float),
        np.array(err),
        np.zeros(0),
        "rms tip displacement error",
        "m",
    )


def loop_temporal_order(
    alpha: float,
    dts: Sequence[float],
    *,
    elements: int = 8,
    t_end: float = 1.5,
    tick: Callable[[], None] | None = None,
) -> OrderResult:
    """Towing loop (data/paper.toml) over [0, t_end]: vehicle speed, Richardson in dt.

    ``dts`` must halve from one to the next; every run records at the coarsest step, so
    histories are compared at the same times.  The reference is the Richardson
    extrapolation of the two finest runs with order 2.
    """
    from studies.run import run as run_one

    dts = np.asarray(dts, float)
    if np.any(np.abs(dts[:-1] / dts[1:] - 2.0) > 1e-9):
        raise ValueError(f"dts = {dts.tolist()!r}: each step must be half the previous one")
    vs = []
    for dt in dts:
        every = int(round(dts[0] / dt))
        cfg = load_config(
            PAPER,
            f"mesh.elements_per_span={elements}",
            f"solver.dt={float(dt)!r}",
            f"solver.t_end={float(t_end)!r}",
            f"solver.alpha={float(alpha)!r}",
            f"solver.newton_tol={float(NEWTON_TOL)!r}",
            "output.energy_audit=false",
            'output.fields="spans"',
            f"output.every={every}",
        )
        vs.append(run_one(cfg).data["vehicle/velocity"])
        if tick is not None:
            tick()
    diffs = np.array([np.abs(vs[k] - vs[k + 1]).max() for k in range(len(vs) - 1)])
    ref = vs[-1] + (vs[-1] - vs[-2]) / 3.0
    err = np.array([np.abs(v - ref).max() for v in vs])
    return OrderResult("towing_loop", alpha, dts, err, diffs, "max vehicle speed error", "m/s")
