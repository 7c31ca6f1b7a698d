"""What the verification problems share: config paths, Newton tolerances, small helpers.

Internal to :mod:`studies.verification`; the problem modules import from here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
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


# The towing loop of the problems built on paper.toml (4: the loop's temporal order, 7-9:
# the drive's control), as ``--config``/``--set`` give it: (base config, overrides).  Set by
# :func:`towing_loop` for the study's duration; the other problems are exact solutions of
# their own systems (wave.toml, tip_mass.toml, ...), whose references are derived for them.
_TOWING_LOOP: ContextVar[tuple[str | Path, tuple[str, ...]]] = ContextVar(
    "towing_loop", default=(PAPER, ())
)

# What the towing-loop problems set themselves, case by case (after the user's --set): an
# override of one of these would be replaced without a word.
STUDY_KEYS: dict[str, str] = {
    **dict.fromkeys(
        ("system.model", "mesh.elements_per_span", "tank.vehicle_start"),
        "the problem's model, mesh and vehicle position",
    ),
    **dict.fromkeys(
        ("load.speed", "load.ramp_time", "load.hold_time"), "the problem's speed profile"
    ),
    **dict.fromkeys(
        ("cable.youngs_modulus", "towing_wheel.carriage_stiffness",
         "guide_wheel.carriage_stiffness", "vehicle.drag_coefficient"),
        "the rigid loop of problems 8-9",
    ),
    **{f"solver.{f.name}": "the problem's time steps and tolerances"
       for f in dataclasses.fields(config_mod.Solver)},
    **{f"output.{f.name}": "what each problem records"
       for f in dataclasses.fields(config_mod.Output)},
    **{f"drive.{f.name}": "the controller of problems 7-9"
       for f in dataclasses.fields(config_mod.Drive)},
}  # fmt: skip


MODELS = ("paper", "fe")  # problems 7-9 run both


def _for_model(model: str, overrides: Sequence[str]) -> list[str]:
    # a continuum-only key (the mesh, the planar cable's) is for the continuum runs: the
    # 8-DOF runs take it back to its default, which they accept
    return config_mod.shared_overrides(model, MODELS, overrides) if overrides else []


@contextmanager
def towing_loop(base: str | Path = PAPER, overrides: Sequence[str] = ()) -> Iterator[None]:
    """Within it, the problems built on paper.toml start from ``base`` (a TOML file or a
    shipped config's name) with ``overrides`` (``--set`` strings) instead.

    Raises ``ValueError`` naming the key before anything runs if an override sets a key
    the problems set themselves (:data:`STUDY_KEYS`), if a key is bad, or if ``base`` is
    not a towing loop (``system.kind = "towing_loop"``: the problems drive its W1).
    """
    overrides = tuple(overrides)
    check_towing_loop(base, overrides)
    token = _TOWING_LOOP.set((base, overrides))
    try:
        yield
    finally:
        _TOWING_LOOP.reset(token)


def check_towing_loop(base: str | Path, overrides: Sequence[str]) -> None:
    """What :func:`towing_loop` refuses, checked without running anything."""
    from studies.cli import refuse_study_keys

    refuse_study_keys(overrides, STUDY_KEYS, "the verification")
    kind = config_mod.load(base, list(overrides)).system.kind
    if kind != "towing_loop":
        raise ValueError(
            f"--config {base}: system.kind = {kind!r}; the verification's --config is the "
            "towing loop of its problems 4 and 7-9 (system.kind = 'towing_loop'); the "
            "exact problems use their own systems"
        )
    for model in MODELS:
        config_mod.load(base, [*_for_model(model, overrides), f"system.model={model!r}"])


def load_config(path: Path, *overrides: str) -> Config:
    """The config file at ``path`` with ``key=value`` overrides (as ``--set``); for the
    towing loop (``PAPER``), the base and overrides of :func:`towing_loop` first."""
    if path == PAPER:
        base, user = _TOWING_LOOP.get()
        model = "paper" if "system.model='paper'" in overrides else "fe"
        return config_mod.load(base, [*_for_model(model, user), *overrides])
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
