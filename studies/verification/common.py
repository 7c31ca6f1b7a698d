"""What the verification problems share: config paths, Newton tolerances, small helpers.

Internal to :mod:`studies.verification`; the problem modules import from here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fem import config as config_mod
from fem.config import Config
from fem.configfile import SHIPPED

# the shipped configs (fem/data: in the repository, links to data/): found from any folder
EXAMPLES = SHIPPED / "examples"
WAVE = EXAMPLES / "wave.toml"
VEHICLE = EXAMPLES / "vehicle_between_spans.toml"
TIP_MASS = EXAMPLES / "tip_mass.toml"
FIXED_FIXED = EXAMPLES / "fixed_fixed.toml"
PAPER = SHIPPED / "paper.toml"

# Newton tolerance of every time-domain run here: the default 1e-8 relative residual
# leaves an error comparable to the smallest time-step errors measured (1e-7 relative).
NEWTON_TOL = 1e-12
# ... except for the string at w dt up to 1e4 (problem 5): there the HHT residual's terms
# (alpha K q_n among them, not part of the solver's residual scale) cancel and round-off
# leaves 1e-9 .. 3e-9 of the scale; the project default 1e-8 still gives radii to 1e-8.
NEWTON_TOL_STIFF = 1e-8


def fitted_order(x: Sequence[float], err: Sequence[float]) -> float:
    """Least-squares slope of log|err| against log x (x = h or dt): err ~ x^p gives p.

    NaN if fewer than two errors are nonzero.
    """
    x, err = np.asarray(x, float), np.abs(np.asarray(err, float))
    ok = err > 0
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(err[ok]), 1)[0])


def load_config(path: Path, *overrides: str) -> Config:
    """The config file at ``path`` with ``key=value`` overrides (as ``--set``)."""
    return config_mod.load(path, list(overrides))


def replace_body(cfg: Config, name: str, **changes) -> Config:
    """``cfg`` with the fields ``changes`` of the body ``name`` replaced."""
    bodies = tuple(dataclasses.replace(b, **changes) if b.name == name else b for b in cfg.bodies)
    return dataclasses.replace(cfg, bodies=bodies)


def wave_speed(cfg: Config) -> float:  # m/s, c = sqrt(E / rho)
    return math.sqrt(cfg.cable.youngs_modulus / cfg.cable.density)


def rms(e: np.ndarray) -> float:
    """Root mean square of ``e``."""
    return float(np.sqrt(np.mean(np.square(e))))


@dataclass
class Row:
    """One line of the table: a quantity, its exact value, ours, the error and its order."""

    problem: str
    quantity: str
    exact: float
    ours: float
    error: float  # relative if `relative`, else absolute in `unit`
    relative: bool = True
    order: float = float("nan")  # observed
    expected: float = float("nan")  # expected order
    unit: str = ""
