"""Exact solutions for axial waves and bars (SI units throughout).

- the tension step that a velocity step at a pulley sends along a span (d'Alembert), and
  the Airy shape of that front once the scheme's dispersion has spread it:
  :func:`tension_step`, :func:`front_dispersion`, :func:`airy_tail`, :func:`airy_front`,
  :func:`front_width`, :func:`airy_half_delay`;
- the lowest frequency of a point mass between two fixed-free spans, with the cable's
  mass and without it: :func:`vehicle_frequency_exact`, :func:`vehicle_frequency_massless`;
- the fixed-free bar with a tip mass, by its modal series: :class:`TipMassBar`;
- the axial waves of a string whose length varies by a prescribed law (a rope wound on or
  paid off a drum), d'Alembert with the recursive mapping of the moving boundary (Zhu and
  Zheng 2008): :class:`VaryingLengthString` (docs/theory.md, 3.8).

Functions of numbers and numpy arrays only; the derivations are in docs/verification.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from studies.exact.hht import phase_coefficient

__all__ = [
    "tension_step",
    "front_dispersion",
    "airy_tail",
    "airy_half_delay",
    "airy_front",
    "front_width",
    "vehicle_frequency_exact",
    "vehicle_frequency_massless",
    "TipMassBar",
    "VaryingLengthString",
]


# ------------------------------------------------------------------ wave front


def tension_step(mu: float, c: float, radius: float, omega: float, wrap: int) -> float:
    """Tension step (N) behind the front when a pulley starts turning at ``omega``.

    The cable end at the wheel moves along the span axis at ``w r omega`` from t = 0
    (``wrap = -1``: hauled in, +1: paid out); d'Alembert: ``u = w r omega (t - x / c)``
    behind the front, strain ``-w r omega / c``, tension ``EA`` times that, and
    ``EA / c = rho A c = mu c``: the step is ``-w mu c r omega``.

    Parameters
    ----------
    mu : float
        Mass per length rho A, kg/m.
    c : float
        Axial wave speed sqrt(E / rho), m/s.
    radius, omega : float
        Pulley radius (m) and angular velocity (rad/s).
    wrap : int
        -1 or +1, the sense in which the span leaves the pulley.
    """
    return -wrap * mu * c * radius * omega


def front_dispersion(mass_matrix: str, courant: float, alpha: float = 0.0) -> float:
    """Coefficient a of the discrete dispersion ``omega_num = c k (1 - a (k h)^2)``.

    Space: linear elements give ``omega = c k (1 -/+ (k h)^2 / 24)`` with a lumped
    (consistent) mass and no ``(k h)^2`` term with their average.  Time: the trapezoidal
    rule lags by ``(omega dt)^2 / 12`` (HHT: the coefficient of its principal root,
    :func:`studies.exact.hht.phase_coefficient`), and ``omega dt = courant k h``.

    Parameters
    ----------
    mass_matrix : {"lumped", "consistent", "average"}
    courant : float
        ``c dt / h``.
    alpha : float
        HHT parameter.
    """
    space = {"lumped": 1.0 / 24.0, "consistent": -1.0 / 24.0, "average": 0.0}
    if mass_matrix not in space:
        raise ValueError(f"mass_matrix = {mass_matrix!r}: must be one of {sorted(space)}")
    return space[mass_matrix] + phase_coefficient(alpha) * courant**2


def airy_tail(z: float | np.ndarray) -> float | np.ndarray:
    """``int_z^inf Ai(s) ds`` for a scalar or an array z (same shape back).

    Gauss-Legendre (10 points) on panels of width 0.05 from s = 20 down (the integral
    beyond 20 is < 1e-27), summed from the right: accurate to ~1e-14 for |z| < 1e3.
    (``scipy.special.itairy`` is not used: in scipy 1.17 it returns wrong values for
    5 < x < 10, e.g. itairy(8)[0] = 0.238 where the integral is 0.3333333.)
    """
    from scipy.special import airy

    shape = np.shape(z)
    zz = np.atleast_1d(np.asarray(z, float)).ravel()
    top, width = 20.0, 0.05
    xg, wg = np.polynomial.legendre.leggauss(10)
    n = int(np.ceil((top - min(zz.min(), 0.0)) / width)) + 1
    edges = top - width * np.arange(n + 1)  # descending
    mid = 0.5 * (edges[:-1] + edges[1:])
    panel = (airy(mid[:, None] + 0.5 * width * xg[None, :])[0] @ wg) * 0.5 * width
    tail = np.concatenate([[0.0], np.cumsum(panel)])  # int from edges[k] to top
    k = np.clip(np.floor((top - zz) / width).astype(int), 0, n)
    hi = edges[k]  # the panel edge at or above z
    half = 0.5 * (hi - zz)
    part = (airy(0.5 * (hi + zz)[:, None] + half[:, None] * xg[None, :])[0] @ wg) * half
    out = np.where(zz >= top, 0.0, tail[k] + part)
    return float(out[0]) if not shape else out.reshape(shape)


def airy_half_delay(x: float, h: float, c: float, a: float) -> float:
    """Delay (s) of the half-height crossing of a dispersed step behind d'Alembert's front.

    With ``omega = c k (1 - a (k h)^2)`` a step arriving at x is, near its front, the Airy
    integral ``int_z^inf Ai``, ``z = (x - c t) / s``, ``s = (3 a x h^2)^(1/3)``; it crosses
    1/2 at ``z* = -0.4096``, so the half-height arrives ``|z*| s / c`` late (a > 0: the
    short waves lag) or early (a < 0).

    Parameters
    ----------
    x : float
        Distance from the source, m.
    h : float
        Element length, m.
    c : float
        Wave speed, m/s.
    a : float
        Dispersion coefficient (:func:`front_dispersion`).
    """
    from scipy.optimize import brentq

    if a == 0.0:
        return 0.0
    z_half = brentq(lambda z: airy_tail(z) - 0.5, -3.0, 0.0, xtol=1e-14)
    s = (3.0 * abs(a) * x * h * h) ** (1.0 / 3.0)
    return math.copysign(-z_half * s / c, a)


def airy_front(x: np.ndarray, h: float, t: float, c: float, a: float) -> np.ndarray:
    """Tension change over the step height near the front, Airy model, element averages.

    ``int_z^inf Ai(s) ds`` with ``z = (x - c t) / s``, ``s = (3 a c t h^2)^(1/3)`` (mirrored,
    ``z -> -z`` and ``1 - ...``, for a < 0), averaged over ``[x - h/2, x + h/2]`` by 8-point
    Gauss-Legendre: what element tensions are to be compared with.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Element centres, m from the source.
    h, t, c, a : float
        Element length (m), time (s), wave speed (m/s), dispersion coefficient.

    Returns
    -------
    ndarray, shape (n,)
        Between 0 (ahead of the front) and ~1 (behind it).
    """
    xg, wg = np.polynomial.legendre.leggauss(8)
    s = (3.0 * abs(a) * c * t * h * h) ** (1.0 / 3.0)
    pts = np.asarray(x, float)[:, None] + 0.5 * h * xg[None, :]
    z = (pts - c * t) / s
    F = airy_tail(z) if a > 0 else 1.0 - airy_tail(-z)
    return (F * wg).sum(axis=1) / 2.0


def front_width(h: float, t: float, c: float, a: float) -> float:
    """Airy length ``(3 |a| c t h^2)^(1/3)`` (m) of the dispersed front at time t."""
    return (3.0 * abs(a) * c * t * h * h) ** (1.0 / 3.0)


# ------------------------------------------------------- vehicle between spans


def vehicle_frequency_exact(EA: float, mu: float, M: float, L1: float, L2: float) -> float:
    """Lowest axial frequency (Hz) of a mass M between two fixed-free spans L1, L2.

    Each span, fixed at its far end, vibrates as ``U sin(k s) / sin(k L_i)`` (s from the
    anchor, k = omega / c) and pulls the mass back with ``EA U k cot(k L_i)``:
    ``M omega^2 = EA k (cot k L1 + cot k L2)``.  ``cot k L1 + cot k L2 - M c^2 k / EA``
    falls monotonically from +inf at k = 0 to -inf at k = pi / max(L1, L2): one root there.

    Parameters
    ----------
    EA : float
        Axial stiffness, N.
    mu : float
        Mass per length, kg/m.
    M : float
        The point mass, kg.
    L1, L2 : float
        Span lengths, m.
    """
    from scipy.optimize import brentq

    c = math.sqrt(EA / mu)

    def g(k: float) -> float:
        return 1.0 / math.tan(k * L1) + 1.0 / math.tan(k * L2) - M * c * c * k / EA

    k_max = math.pi / max(L1, L2)
    k = brentq(g, 1e-9 * k_max, k_max * (1.0 - 1e-13), xtol=1e-300, rtol=1e-15, maxiter=500)
    return k * c / (2.0 * math.pi)


def vehicle_frequency_massless(EA: float, M: float, L1: float, L2: float) -> float:
    """``omega^2 = EA (1/L1 + 1/L2) / M = EA L / (M L1 L2)``, in Hz (massless spans)."""
    return math.sqrt(EA * (L1 + L2) / (M * L1 * L2)) / (2.0 * math.pi)


# ------------------------------------------------------------- tip-mass bar


@dataclass(frozen=True, kw_only=True)
class TipMassBar:
    """Exact solution of a fixed-free bar (E, rho, A, L) with a point mass m at x = L.

    Modes ``phi_n(x) = sin(beta_n x / L)`` with ``beta_n tan(beta_n) = rho A L / m`` (the
    tip condition ``EA u'(L) = m omega^2 u(L)``), ``omega_n = beta_n c / L``.  They are
    orthogonal in ``<f, g> = rho A int_0^L f g dx + m f(L) g(L)`` (the kinetic energy with
    the tip mass), modal mass ``M_n = <phi_n, phi_n>``.  A force F applied at t = 0 to the
    bar at rest and unstrained gives ``u = F x / EA - sum_n a_n phi_n(x) cos(omega_n t)``
    with ``a_n = <F x / EA, phi_n> / M_n = F phi_n(L) / (omega_n^2 M_n)`` (the second form
    from ``omega_n^2 <u, phi_n> = EA int u' phi_n' = F phi_n(L)`` for the static field).
    """

    E: float  # Pa, Young's modulus
    rho: float  # kg/m^3
    A: float  # m^2
    L: float  # m, bar length
    m: float  # kg, tip mass

    def __post_init__(self) -> None:
        for name in ("E", "rho", "A", "L", "m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} = {v!r}: must be a finite number > 0")

    @property
    def c(self) -> float:  # m/s, axial wave speed
        return math.sqrt(self.E / self.rho)

    @property
    def ratio(self) -> float:  # rho A L / m, bar mass over tip mass
        return self.rho * self.A * self.L / self.m

    def betas(self, n: int) -> np.ndarray:
        """The n lowest roots of beta tan(beta) = ratio, one in each (k pi, k pi + pi/2)."""
        from scipy.optimize import brentq

        ratio = self.ratio

        def g(b: float) -> float:
            return b * math.tan(b) - ratio

        def bracket(k: int) -> tuple[float, float]:
            # inside the branch by a few ulps too: beyond k ~ 1e4 the fixed offsets fall
            # below one ulp, and the upper end landed on the pole's far side
            lo, hi = k * math.pi, (k + 0.5) * math.pi
            return lo + max(1e-14, 8.0 * math.ulp(hi)), hi - max(1e-12, 8.0 * math.ulp(hi))

        return np.array([brentq(g, *bracket(k), xtol=1e-15, rtol=1e-15) for k in range(n)])

    def frequencies(self, n: int) -> np.ndarray:
        """The n lowest natural frequencies, rad/s, shape (n,)."""
        return self.betas(n) * self.c / self.L

    def modal_masses(self, b: np.ndarray) -> np.ndarray:
        """Modal masses ``<phi_n, phi_n>`` (kg) of the modes with roots ``b``."""
        return (
            self.rho * self.A * self.L * (0.5 - np.sin(2 * b) / (4 * b)) + self.m * np.sin(b) ** 2
        )

    def tip_step_response(self, t: np.ndarray, force: float, n_modes: int = 400) -> np.ndarray:
        """Tip displacement (m) at times t (s), shape of t, under ``force`` (N) from t = 0.

        The static part is the exact ``F L / EA``; the modal terms fall as n^-4, so 400
        modes leave a truncation error ~1e-9 of it.
        """
        b = self.betas(n_modes)
        w = b * self.c / self.L
        coef = force * np.sin(b) ** 2 / (w**2 * self.modal_masses(b))
        return force * self.L / (self.E * self.A) - np.cos(np.outer(t, w)) @ coef

    def self_check(self, n: int = 12, force: float = -1.0) -> dict[str, float]:
        """Checks of the series by Gauss-Legendre quadrature of the inner product.

        Returns the largest off-diagonal of the normalised Gram matrix of the first n
        modes (orthogonality with the tip mass), the largest relative difference between
        the projection ``<F x / EA, phi_n> / M_n`` and ``F phi_n(L) / (omega_n^2 M_n)``, and
        ``|u_tip(0)|`` relative to ``F L / EA`` (the series must cancel the static part).
        """
        b = self.betas(n)
        xg, wg = np.polynomial.legendre.leggauss(200)
        x = 0.5 * self.L * (xg + 1.0)
        wq = 0.5 * self.L * wg
        phi = np.sin(np.outer(b, x) / self.L)  # (n, q)
        phiL = np.sin(b)
        G = self.rho * self.A * (phi * wq) @ phi.T + self.m * np.outer(phiL, phiL)
        d = np.sqrt(np.diag(G))
        Gn = G / np.outer(d, d)
        us = force * x / (self.E * self.A)
        proj = (
            self.rho * self.A * (phi * wq) @ us + self.m * phiL * force * self.L / (self.E * self.A)
        ) / np.diag(G)
        w = b * self.c / self.L
        closed = force * phiL / (w**2 * self.modal_masses(b))
        u0 = self.tip_step_response(np.array([0.0]), force)[0]
        return {
            "orthogonality": float(np.abs(Gn - np.eye(n)).max()),
            "projection": float(np.abs(proj / closed - 1.0).max()),
            "initial_tip": float(abs(u0) / (abs(force) * self.L / (self.E * self.A))),
        }


# ------------------------------------------------------------ string of varying length


@dataclass(frozen=True, kw_only=True)
class VaryingLengthString:
    """Axial waves of a string of varying length, exactly (docs/theory.md, 3.8).

    Material coordinate X from the fixed end (an anchor, ``u(0, t) = 0``) to the moving end
    ``X = b(t)``, a drum's tangent point, where the displacement is prescribed,
    ``u(b(t), t) = g(t)``; ``u_tt = c^2 u_XX`` in between, at rest and unstrained for
    ``t <= 0``. d'Alembert with the fixed end, ``u = phi(t - X/c) - phi(t + X/c)``; the moving
    end gives the recursive mapping of W.D. Zhu and N.A. Zheng (J. Appl. Mech. 75, 2008):

        phi(t + b(t)/c) = phi(t - b(t)/c) - g(t),

    with ``phi = 0`` on ``[-b(0)/c, b(0)/c]`` (the string at rest). ``t + b(t)/c`` grows with t
    while ``|b'| < c``, so each argument beyond ``b(0)/c`` has one ``t``, found by bisection,
    and the mapping steps back by ``2 b/c`` each time.

    Parameters
    ----------
    c : float
        Wave speed ``sqrt(EA / mu)``, m/s.
    b, g : callable
        The end's material coordinate (m) and its displacement (m) as functions of t (s).
    """

    c: float
    b: Callable[[float], float]
    g: Callable[[float], float]

    def phi(self, s: float) -> float:
        """The wave function at argument s (s), m."""
        from scipy.optimize import brentq

        c = self.c
        b0 = self.b(0.0)
        total = 0.0
        while s > b0 / c:  # phi(s) = phi(t - b/c) - g(t) with t + b(t)/c = s
            t = brentq(lambda t, s=s: t + self.b(t) / c - s, 0.0, s, xtol=1e-15, rtol=1e-15)
            total -= self.g(t)
            s = t - self.b(t) / c
        return total

    def u(self, X: np.ndarray, t: float) -> np.ndarray:
        """Displacement (m) at material coordinates X (m, from the fixed end) and time t."""
        X = np.asarray(X, dtype=float)
        c = self.c
        return np.array([self.phi(t - x / c) - self.phi(t + x / c) for x in X.ravel()]).reshape(
            X.shape
        )
