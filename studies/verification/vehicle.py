"""Problem 2, vehicle between spans: the lowest frequency of a mass between two held spans.

``M w^2 = EA k (cot k L1 + cot k L2)`` at positions along the tank, second-order
convergence in the elements per span, and the massless formula as the limit of a light
cable.  The exact solutions are in :mod:`studies.exact.axial`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fem.config import Config
from studies.exact.axial import vehicle_frequency_exact, vehicle_frequency_massless
from studies.verification.common import VEHICLE, fitted_order, load_config, replace_body

__all__ = [
    "vehicle_config",
    "VehicleResult",
    "vehicle_frequencies",
    "MassLimit",
    "vehicle_mass_limit",
]


def vehicle_config(
    position: float, elements: int, *, mass: float | None = None, mass_matrix: str | None = None
) -> Config:
    """``data/examples/vehicle_between_spans.toml`` with the vehicle at ``position * L``
    from the left anchor, ``elements`` elements in each span, optionally another mass."""
    if not 0.0 < position < 1.0:
        raise ValueError(f"position = {position!r}: must be in (0, 1) (fraction of L)")
    cfg = load_config(VEHICLE)
    L = sum(s.length for s in cfg.spans)
    b, a = cfg.spans
    spans = (
        dataclasses.replace(b, length=position * L, elements=elements),
        dataclasses.replace(a, length=(1.0 - position) * L, elements=elements),
    )
    cfg = dataclasses.replace(cfg, spans=spans)
    if mass is not None:
        cfg = replace_body(cfg, "vehicle", mass=mass)
    if mass_matrix is not None:
        cfg = dataclasses.replace(cfg, mesh=dataclasses.replace(cfg.mesh, mass_matrix=mass_matrix))
    return cfg


@dataclass
class VehicleResult:
    positions: np.ndarray  # (P,) L1 / L
    meshes: np.ndarray  # (K,) elements per span
    exact: np.ndarray  # (P,) Hz, cable mass included
    massless: np.ndarray  # (P,) Hz
    ours: np.ndarray  # (P, K) Hz, CableModel.natural_frequencies(k=1)
    mass_matrix: str
    mu_L: float  # kg, cable mass of the two spans
    M: float  # kg

    @property
    def errors(self) -> np.ndarray:  # (P, K) relative to the exact (cable-mass) frequency
        return self.ours / self.exact[:, None] - 1.0

    @property
    def orders(self) -> np.ndarray:  # (P,) fitted order in h = L_i / N
        return np.array([fitted_order(1.0 / self.meshes, e) for e in self.errors])


def _props(cfg: Config) -> tuple[float, float, float, float]:
    """(EA [N], mu [kg/m], vehicle mass M [kg], tank length L [m]) of a vehicle config."""
    M = next(b.mass for b in cfg.bodies if b.kind == "mass")
    return cfg.cable.EA, cfg.cable.mu, M, sum(s.length for s in cfg.spans)


def vehicle_frequencies(
    positions: Sequence[float],
    meshes: Sequence[int],
    *,
    mass_matrix: str = "lumped",
    tick: Callable[[], None] | None = None,
) -> VehicleResult:
    """Exact, massless and FE lowest frequency at each position, FE for each mesh."""
    from fem.cable_model import CableModel

    EA, mu, M, L = _props(vehicle_config(0.5, 2))
    P, K = len(positions), len(meshes)
    exact, massless, ours = np.zeros(P), np.zeros(P), np.zeros((P, K))
    for i, p in enumerate(positions):
        L1, L2 = p * L, (1.0 - p) * L
        exact[i] = vehicle_frequency_exact(EA, mu, M, L1, L2)
        massless[i] = vehicle_frequency_massless(EA, M, L1, L2)
        for j, n in enumerate(meshes):
            model = CableModel(vehicle_config(p, n, mass_matrix=mass_matrix))
            ours[i, j] = model.natural_frequencies(k=1)[0]
        if tick is not None:
            tick()
    return VehicleResult(
        np.asarray(positions, float),
        np.asarray(meshes),
        exact,
        massless,
        ours,
        mass_matrix,
        mu * L,
        M,
    )


@dataclass
class MassLimit:
    """The massless formula as the limit: (f0 / f - 1) against mu L / M."""

    position: float
    ratios: np.ndarray  # (R,) mu L / M
    exact: np.ndarray  # (R,) f0 / f_exact - 1
    ours: np.ndarray  # (R,) f0 / f_FE - 1 at the finest mesh
    elements: int

    @property
    def coefficient(self) -> np.ndarray:  # (f0 / f - 1) / (mu L / M), -> 1/6
        return self.exact / self.ratios

    @property
    def coefficient_ours(self) -> np.ndarray:
        return self.ours / self.ratios


def vehicle_mass_limit(
    ratios: Sequence[float], *, position: float = 0.3, elements: int = 64
) -> MassLimit:
    """Vary the vehicle mass so that mu L / M takes each value of ``ratios``.

    For k L small, ``cot x = 1/x - x/3``: ``omega^2 (M + mu (L1 + L2) / 3) = EA L/(L1 L2)``,
    so ``f0 / f - 1 = mu L / (6 M) + O((mu L / M)^2)``: each span adds a third of its mass.
    """
    from fem.cable_model import CableModel

    EA, mu, _, L = _props(vehicle_config(0.5, 2))
    L1, L2 = position * L, (1.0 - position) * L
    r = np.asarray(ratios, float)
    ex, fe = np.zeros(len(r)), np.zeros(len(r))
    for i, ratio in enumerate(r):
        M = mu * L / ratio
        f0 = vehicle_frequency_massless(EA, M, L1, L2)
        ex[i] = f0 / vehicle_frequency_exact(EA, mu, M, L1, L2) - 1.0
        f = CableModel(vehicle_config(position, elements, mass=M)).natural_frequencies(k=1)[0]
        fe[i] = f0 / f - 1.0
    return MassLimit(position, r, ex, fe, elements)
