"""Exact results of belt friction on a wheel: the capstan (Euler-Eytelwein) law and the
creep of a belt with the code's strain law (SI units; derivations in docs/theory.md, 3.9).

- the capstan limit ``exp(mu theta)`` and the transmissible force of a wrap arc, with the
  centrifugal term: :func:`capstan_limit`, :func:`transmissible_force`,
  :func:`slip_onset_tight`;
- Euler-Eytelwein creep theory for a steady drive below the limit: the slip arc, the
  tension along it and the creep of the code's strain law: :func:`slip_arc`,
  :func:`slip_arc_tension`, :func:`creep`.

Functions of numbers and numpy arrays only: nothing here imports the models.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "capstan_limit",
    "transmissible_force",
    "slip_onset_tight",
    "slip_arc",
    "slip_arc_tension",
    "creep",
]


def capstan_limit(mu: float, theta: float) -> float:
    """The largest ratio ``(T1 - m v^2) / (T2 - m v^2)`` an arc of ``theta`` rad with
    friction coefficient ``mu`` transmits without gross slip: ``exp(mu theta)``."""
    return math.exp(mu * theta)


def transmissible_force(
    t_slack: float, line_mass: float, speed: float, mu: float, theta: float
) -> float:
    """The largest tension difference ``T1 - T2`` (N) over the arc with the slack side at
    ``t_slack`` (N): ``(T2 - m v^2)(exp(mu theta) - 1)``, m in kg/m, v in m/s; zero once
    the tension no longer exceeds the centrifugal term (no contact pressure)."""
    return max(t_slack - line_mass * speed**2, 0.0) * (capstan_limit(mu, theta) - 1.0)


def slip_onset_tight(
    t_slack: float, line_mass: float, speed: float, mu: float, theta: float
) -> float:
    """The tight-side tension (N) at which gross slip starts, with the slack side at
    ``t_slack``: ``T1 = m v^2 + (T2 - m v^2) exp(mu theta)``."""
    c = line_mass * speed**2
    return c + (t_slack - c) * capstan_limit(mu, theta)


def slip_arc(t_tight: float, t_slack: float, line_mass: float, speed: float, mu: float) -> float:
    """Euler-Eytelwein's slip arc (rad) of a steady drive below the limit, at the exit
    side: ``ln((T1 - m v^2) / (T2 - m v^2)) / mu``."""
    c = line_mass * speed**2
    return math.log((t_tight - c) / (t_slack - c)) / mu


def slip_arc_tension(
    phi: np.ndarray | float, t_slack: float, line_mass: float, speed: float, mu: float
) -> np.ndarray | float:
    """Tension (N) on the slip arc at angle ``phi`` (rad) from its slack-side end:
    ``m v^2 + (T2 - m v^2) exp(mu phi)``; the stick arc carries the tight tension."""
    c = line_mass * speed**2
    return c + (t_slack - c) * np.exp(mu * np.asarray(phi, dtype=float))


def creep(t_tight: float, t_slack: float, EA: float, pretension: float) -> float:
    """Creep ``1 - v2 / v1`` of the slack side's material speed against the tight side's,
    for the code's strain law ``N = T0 + EA eps`` (eps from the pretensioned reference).

    In a steady state the reference length flows through every cross-section at one
    rate ``s`` (mass is conserved), and a material element of reference length ``dS`` is
    ``(1 + eps) dS`` long in space, so ``v = s (1 + eps)`` on each side and

        1 - v2 / v1 = (eps1 - eps2) / (1 + eps1) = (T1 - T2) / (EA + T1 - T0).

    With a strain from the unstretched length (``T = EA eps``, ``T0 = 0``) this is the
    textbook ``(T1 - T2) / (EA + T1)``.
    """
    return (t_tight - t_slack) / (EA + t_tight - pretension)
