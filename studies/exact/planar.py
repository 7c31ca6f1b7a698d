"""Exact solutions for the planar cable: sagging and axially moving strings.

Pure functions of the physical data (SI units); nothing here imports the models or the
solvers.  Conventions: a span from support A (at the origin) to support B at
``(lx, ly)``, y up, weight ``w`` per unit *reference* length acting in -y.  A reference
length element ``dS`` stretches to ``ds = (1 + (N - n_ref)/EA) dS`` under tension N:
``n_ref = 0`` is Irvine's unstretched (Lagrangian) coordinate, ``n_ref = T0`` the
model's reference state under the pretension T0.

Contents
--------
* :func:`elastic_catenary` (given the reference length) and
  :func:`elastic_catenary_from_tension` (given the horizontal tension): Irvine's
  elastic catenary (Irvine, *Cable Structures*, 1981, ch. 1), with its shape, sag and
  end tensions in a :class:`Catenary`;
* :func:`catenary_slope`: the exact force-extension slope dH/dlx of that catenary;
  :func:`ernst_modulus`: Ernst's equivalent modulus, its small-sag approximation;
* :func:`taut_string_frequency`: n c / (2L);
* :func:`moving_string_frequency`, :func:`moving_string_mode`: Wickert & Mote (1990),
  free vibration of an axially moving string between fixed supports;
* :func:`irvine_lambda2`, :func:`irvine_symmetric_root`: Irvine & Caughey's symmetric
  in-plane modes of a shallow sagged cable;
* :func:`mathieu_tongue`, :func:`mathieu_growth_rate`, :func:`mathieu_multiplier`: the
  first instability tongue of a string whose tension is modulated at Omega near 2 omega_1;
* :class:`VaryingLengthTransverse`: the transverse waves of a translating string whose
  length varies by a prescribed law, from a given initial displacement and velocity
  (d'Alembert with the recursive mapping of the moving boundary, W.D. Zhu and N.A. Zheng
  2008; docs/theory.md, 5.13).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Catenary",
    "elastic_catenary",
    "elastic_catenary_from_tension",
    "catenary_slope",
    "ernst_modulus",
    "taut_string_frequency",
    "moving_string_frequency",
    "added_mass_moving_string_frequency",
    "moving_string_mode",
    "irvine_lambda2",
    "irvine_symmetric_root",
    "irvine_symmetric_frequency",
    "mathieu_tongue",
    "mathieu_growth_rate",
    "mathieu_multiplier",
    "VaryingLengthTransverse",
]


# ----------------------------------------------------------------- elastic catenary


@dataclass(frozen=True, slots=True)
class Catenary:
    """An elastic catenary between A = (0, 0) and B = (lx, ly).

    ``H``: horizontal tension (N, constant); ``VA``: upward reaction at A, so the
    vertical tension component at reference coordinate S is ``V(S) = w S - VA``
    (negative where the cable descends).  ``length``: reference length (m).
    """

    lx: float
    ly: float
    length: float
    w: float
    EA: float
    n_ref: float
    H: float
    VA: float

    @property
    def a(self) -> float:  # ds/dS at zero tension
        return 1.0 - self.n_ref / self.EA

    def tension(self, S: np.ndarray | float) -> np.ndarray | float:
        """Tension N(S), N."""
        return np.hypot(self.H, self.w * np.asarray(S) - self.VA)

    def position(self, S: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the material point at reference coordinate S, m."""
        S = np.asarray(S, dtype=float)
        return _xy(S, self.H, self.VA, self.w, self.EA, self.a)

    @property
    def tension_start(self) -> float:  # N, at A
        return float(math.hypot(self.H, self.VA))

    @property
    def tension_end(self) -> float:  # N, at B
        return float(math.hypot(self.H, self.w * self.length - self.VA))

    @property
    def angle_start(self) -> float:  # rad, slope angle of the cable at A (up +)
        return math.atan2(-self.VA, self.H)

    @property
    def angle_end(self) -> float:  # rad, at B
        return math.atan2(self.w * self.length - self.VA, self.H)

    def sag(self) -> float:
        """Largest distance of the cable below its chord, measured normal to the chord, m.

        For a level span this is the mid-span sag.  The distance is maximal where the
        cable is parallel to the chord: V(S)/H = ly/lx.
        """
        S_star = (self.VA + self.H * self.ly / self.lx) / self.w
        S_star = min(max(S_star, 0.0), self.length)
        x, y = self.position(S_star)
        chord = math.hypot(self.lx, self.ly)
        return float((self.ly * x - self.lx * y) / chord)

    def arc_length(self) -> float:
        """Stretched length of the cable, int (a + N/EA) dS, m."""
        return self.length * self.a + _stretch_integral(self) / self.EA

    def effective_length(self) -> float:
        """Irvine's L_e = int (ds/dx)^3 dx over the span, m (chord geometry)."""
        S = np.linspace(0.0, self.length, 4001)
        N = self.tension(S)
        dsdS = self.a + N / self.EA
        # ds/dx = N / H along the cable; dx = (dx/dS) dS = dsdS H / N dS
        integrand = (N / self.H) ** 3 * dsdS * self.H / N
        return float(_simpson(integrand, S))


def _simpson(f: np.ndarray, x: np.ndarray) -> float:
    h = x[1] - x[0]
    return float(h / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum()))


def _stretch_integral(c: Catenary) -> float:
    """int_0^L N dS (closed form): the elastic part of the stretched length times EA."""
    w, H, VA, L = c.w, c.H, c.VA, c.length

    def F(S: float) -> float:  # antiderivative of sqrt(H^2 + (w S - VA)^2)
        z = w * S - VA
        r = math.hypot(H, z)
        return (z * r + H * H * math.asinh(z / H)) / (2.0 * w)

    return F(L) - F(0.0)


def _xy(S, H, VA, w, EA, a):
    """Closed-form position along the elastic catenary (see the module docstring)."""
    z = w * S - VA
    x = H * S / EA + a * H / w * (np.arcsinh(z / H) + np.arcsinh(VA / H))
    y = (0.5 * w * S * S - VA * S) / EA + a / w * (np.hypot(H, z) - np.hypot(H, VA))
    return x, y


def _end_and_jacobian(L, H, VA, w, EA, a):
    """(x(L), y(L)) and their derivatives with respect to H, VA and L."""
    z = w * L - VA
    NB = math.hypot(H, z)
    NA = math.hypot(H, VA)
    x = H * L / EA + a * H / w * (math.asinh(z / H) + math.asinh(VA / H))
    y = (0.5 * w * L * L - VA * L) / EA + a / w * (NB - NA)
    # d asinh(u/H)/dH = -u / (H sqrt(H^2 + u^2))
    dx_dH = L / EA + a / w * (math.asinh(z / H) + math.asinh(VA / H)) - a / w * (z / NB + VA / NA)
    dx_dVA = a * H / w * (-1.0 / NB + 1.0 / NA)
    dx_dL = H / EA + a * H / NB
    dy_dH = a / w * (H / NB - H / NA)
    dy_dVA = -L / EA + a / w * (-z / NB - VA / NA)
    dy_dL = z / EA + a * z / NB
    return x, y, np.array([[dx_dH, dx_dVA, dx_dL], [dy_dH, dy_dVA, dy_dL]])


def _parabolic_guess(lx: float, ly: float, length: float, w: float, EA: float, a: float):
    """Starting (H, VA) from the shallow-cable relation between sag and excess length."""
    chord = math.hypot(lx, ly)
    stretched = length * a  # ignore the elastic term for the guess
    excess = stretched - chord
    if excess > 1e-9 * chord:
        sag = math.sqrt(3.0 * chord * excess / 8.0)
        H = w * length * lx / (8.0 * sag) * (lx / chord)
    else:  # a taut cable: the tension from the stretch of the chord
        H = max(EA * (chord / length - a), 1e-3 * w * length)
    VA = 0.5 * w * length - H * ly / lx
    return H, VA


def _closure_newton(end_and_jacobian, z, cols, scale: np.ndarray, size, name: str) -> np.ndarray:
    """Newton's method on the closure equations x(L) = lx, y(L) = ly of a catenary.

    ``end_and_jacobian(z)`` returns the residual (x(L) - lx, y(L) - ly) in m and its
    Jacobian (2 x 3, columns H, VA, L) at the unknowns ``z``; ``cols`` picks the
    Jacobian's columns of the two unknowns; ``scale`` the size each unknown's step is
    compared with, beyond its own value; ``size(z)`` (m) the span's size (its chord or
    its length, whichever is larger).

    Far from the solution (a slack, steep span started from its chord) a full step can
    throw the iterate away; it is halved until the residual falls.  The iteration ends
    at round-off, whichever test sees it first:

    * the residual is a few ulps of the span's size;
    * a step below 1e-13 of the unknowns (quadratic convergence: the next one would be
      round-off);
    * the residual has stopped halving while below sqrt(eps) of the span's size: the
      floor of its own rounding (cancellation in the closed form on steep or stiff spans).

    Steps alone cannot tell: on a stiff span one ulp of x(L) moves H by more than 1e-13
    of itself (at 1800 N on the rig's 40 m span the iterates alternated between two
    values 1.1e-13 apart, the residual +-7.1e-15 m, and never stopped).  At the floor the
    iterate with the smallest residual is returned.
    """
    eps = np.finfo(float).eps
    r, J = end_and_jacobian(z)
    res = math.hypot(r[0], r[1])
    for _ in range(100):
        near = math.sqrt(eps) * size(z)
        if res <= 8.0 * eps * size(z):
            return z
        d = np.linalg.solve(J[:, cols], -r)
        # keep H, or L, positive (the first unknown of either form)
        while z[0] + d[0] <= 0.0:
            d *= 0.5
        for _ in range(60):  # the full step, unless it does not lower the residual
            z_new = z + d
            r_new, J_new = end_and_jacobian(z_new)
            res_new = math.hypot(r_new[0], r_new[1])
            if res_new < res or res < near:
                break
            d *= 0.5
        if res_new > 0.5 * res and res < near:  # the floor: keep the better of the two
            return z_new if res_new < res else z
        if np.all(np.abs(d) <= 1e-13 * (np.abs(z_new) + scale)):
            return z_new
        z, r, J, res = z_new, r_new, J_new, res_new
    raise RuntimeError(f"{name}: Newton did not converge (residual {res:.3g} m)")


def elastic_catenary(
    lx: float, ly: float, length: float, w: float, EA: float, n_ref: float = 0.0
) -> Catenary:
    """The elastic catenary of reference length ``length`` between (0, 0) and (lx, ly).

    Parameters
    ----------
    lx, ly : float
        Position of support B relative to A, m (lx > 0).
    length : float
        Reference length of the cable, m (under tension ``n_ref``).
    w : float
        Weight per unit reference length, N/m (> 0).
    EA : float
        Axial stiffness, N.
    n_ref : float
        Tension at which ``length`` is measured, N (0: unstretched length, Irvine).

    Returns
    -------
    Catenary
        Solved by Newton's method on the two closure equations x(L) = lx, y(L) = ly
        for (H, VA), to round-off (:func:`_closure_newton`).
    """
    if not (lx > 0 and length > 0 and w > 0 and EA > 0):
        raise ValueError("elastic_catenary: lx, length, w and EA must be > 0")
    a = 1.0 - n_ref / EA

    def closure(z):
        x, y, J = _end_and_jacobian(length, z[0], z[1], w, EA, a)
        return np.array([x - lx, y - ly]), J

    z0 = np.array(_parabolic_guess(lx, ly, length, w, EA, a))
    size = max(lx, abs(ly), length)
    scale = np.array([0.0, w * length])  # VA may pass through 0 (an inclined span)
    H, VA = _closure_newton(closure, z0, [0, 1], scale, lambda z: size, "elastic_catenary")
    return Catenary(lx, ly, length, w, EA, n_ref, float(H), float(VA))


def elastic_catenary_from_tension(
    lx: float, ly: float, H: float, w: float, EA: float, n_ref: float = 0.0
) -> Catenary:
    """The elastic catenary between (0, 0) and (lx, ly) with horizontal tension ``H``.

    The unknowns are VA and the reference length; see :func:`elastic_catenary`.
    """
    if not (lx > 0 and H > 0 and w > 0 and EA > 0):
        raise ValueError("elastic_catenary_from_tension: lx, H, w and EA must be > 0")
    a = 1.0 - n_ref / EA
    chord = math.hypot(lx, ly)
    L0 = chord / a  # a first guess: the straight chord

    def closure(z):  # z = (L, VA): the length first, as it must stay positive
        x, y, J = _end_and_jacobian(z[0], H, z[1], w, EA, a)
        return np.array([x - lx, y - ly]), J

    z0 = np.array([L0, 0.5 * w * L0 - H * ly / lx])
    scale = np.array([0.0, w * L0])

    def size(z):
        return max(lx, abs(ly), z[0])

    L, VA = _closure_newton(closure, z0, [2, 1], scale, size, "elastic_catenary_from_tension")
    return Catenary(lx, ly, float(L), w, EA, n_ref, H, float(VA))


def catenary_slope(c: Catenary) -> float:
    """Exact force-extension slope dH/dlx of the elastic catenary, N/m.

    Support B moves horizontally by d(lx) with the reference length and ly fixed; the
    closure equations give ``J d(H, VA) = (d lx, 0)``, so dH/dlx = (J^-1)[0, 0].
    """
    _, _, J = _end_and_jacobian(c.length, c.H, c.VA, c.w, c.EA, c.a)
    return float(np.linalg.inv(J[:, :2])[0, 0])


def ernst_modulus(E: float, w: float, L: float, EA: float, T: float) -> float:
    """Ernst's equivalent modulus ``E / (1 + (w L)^2 EA / (12 T^3))``, Pa.

    ``w``: weight per length (N/m), ``L``: horizontal span (m), ``T``: tension (N).  A
    small-sag (parabolic) approximation of the tangent stiffness of a sagging span.
    """
    return E / (1.0 + (w * L) ** 2 * EA / (12.0 * T**3))


# --------------------------------------------------------------------- vibrating strings


def taut_string_frequency(n: int | np.ndarray, T: float, mu: float, L: float):
    """Natural frequencies n c / (2L) of a taut string fixed at both ends, Hz."""
    return np.asarray(n) * math.sqrt(T / mu) / (2.0 * L)


def added_mass_moving_string_frequency(
    n: int | np.ndarray, T: float, m: float, m_a: float, v: float, L: float, model: str
):
    """Angular frequencies (rad/s) of a string of mass m and added mass m_a per length,
    tension T, moving at v between supports fixed in space a distance L apart
    (docs/theory.md, 5.12).  ``model = "material"``: the added mass on the material
    acceleration, (m + m_a)(w_tt + 2 v w_xt + v^2 w_xx) = T w_xx, which is Wickert and Mote
    with c_w^2 = T / (m + m_a): ``n pi / L (c_w^2 - v^2) / c_w``.  ``model = "local"``: on
    the acceleration at a point fixed in the still water (slender-body theory),
    (m + m_a) w_tt + 2 m v w_xt + (m v^2 - T) w_xx = 0:
    ``n pi / L (T - m v^2) / sqrt(m^2 v^2 + (m + m_a)(T - m v^2))``.
    """
    M = m + m_a
    n = np.asarray(n)
    if model == "material":
        if not v * v * M < T:
            raise ValueError(f"v = {v}: must be below sqrt(T / (m + m_a)) = {math.sqrt(T / M)}")
        return n * math.pi / L * (T - M * v * v) / math.sqrt(M * T)
    if model == "local":
        P = T - m * v * v
        if not P > 0.0:
            raise ValueError(f"v = {v}: must be below sqrt(T / m) = {math.sqrt(T / m)}")
        return n * math.pi / L * P / math.sqrt(m * m * v * v + M * P)
    raise ValueError(f"model = {model!r}: must be 'material' or 'local'")


def moving_string_frequency(n: int | np.ndarray, c: float, v: float, L: float):
    """Wickert & Mote: omega_n = n pi c / L (1 - v^2/c^2), rad/s.

    A string of wave speed ``c`` moving axially at ``v`` (|v| < c) between supports a
    distance ``L`` apart.
    """
    if not abs(v) < c:
        raise ValueError(f"moving_string_frequency: |v| = {abs(v)} must be < c = {c}")
    return np.asarray(n) * math.pi * c / L * (1.0 - (v / c) ** 2)


def moving_string_mode(x: np.ndarray, n: int, c: float, v: float, L: float) -> np.ndarray:
    """Complex mode shape psi_n(x) = sin(n pi x / L) exp(i n pi v x / (c L)).

    The transverse displacement of the Eulerian field ``w(x, t) = Re(psi_n(x) e^{i
    omega_n t})`` (``omega_n`` from :func:`moving_string_frequency`) solves
    ``w_tt + 2 v w_xt + (v^2 - c^2) w_xx = 0`` with w(0) = w(L) = 0; material moves
    toward +x for v > 0.  The phase grows linearly along the span: the crests travel
    downstream.
    """
    x = np.asarray(x, dtype=float)
    return np.sin(n * math.pi * x / L) * np.exp(1j * n * math.pi * v * x / (c * L))


def irvine_lambda2(w: float, L: float, H: float, EA: float, L_e: float) -> float:
    """Irvine's parameter lambda^2 = (w L / H)^2 L / (H L_e / EA) (dimensionless)."""
    return (w * L / H) ** 2 * L * EA / (H * L_e)


def irvine_symmetric_root(lambda2: float, k: int = 1) -> float:
    """k-th root x of tan x = x - (4 / lambda^2) x^3 (symmetric in-plane modes).

    There is one root in each branch ((2k - 1) pi/2, (2k + 1) pi/2) of tan, since the
    difference of the two sides has derivative tan^2 x + 12 x^2 / lambda^2 > 0.
    lambda^2 -> 0 gives the taut string's odd modes (2k - 1) pi / 2, lambda^2 = 4 pi^2
    puts the first at pi (the crossover with the first antisymmetric mode), and
    lambda^2 -> infinity the inextensible cable's tan x = x.
    """
    from scipy.optimize import brentq

    if not (lambda2 > 0.0 and k >= 1):
        raise ValueError("irvine_symmetric_root: lambda2 > 0 and k >= 1 required")

    def f(x: float) -> float:
        return math.tan(x) - x + 4.0 * x**3 / lambda2

    lo, hi = (2 * k - 1) * math.pi / 2, (2 * k + 1) * math.pi / 2
    # f -> -inf at lo+ and +inf at hi-; step in from the poles until the signs show
    d = 1e-3
    while f(lo + d) > 0.0:
        d *= 1e-3
    e = 1e-3
    while f(hi - e) < 0.0:
        e *= 1e-3
    return brentq(f, lo + d, hi - e, xtol=1e-15, rtol=1e-15, maxiter=200)


def irvine_symmetric_frequency(lambda2: float, H: float, mu: float, L: float, k: int = 1):
    """Circular frequency of the k-th symmetric in-plane mode, omega = 2 x sqrt(H/mu) / L."""
    return 2.0 * irvine_symmetric_root(lambda2, k) * math.sqrt(H / mu) / L


# ------------------------------------------------------------------ parametric resonance


def mathieu_tongue(omega1: float, eps: float) -> tuple[float, float]:
    """First-order boundaries of the principal tongue, Omega = 2 omega1 (1 -+ eps/4).

    For ``q'' + omega1^2 (1 + eps cos(Omega t)) q = 0``, the modal equation of a string
    whose tension is ``T0 (1 + eps cos(Omega t))``; exact to O(eps^2).
    """
    return 2.0 * omega1 * (1.0 - eps / 4.0), 2.0 * omega1 * (1.0 + eps / 4.0)


def mathieu_growth_rate(omega1: float, eps: float, Omega: float) -> float:
    """First-order growth rate (1/s) of the amplitude inside the principal tongue.

    ``s = 1/2 sqrt((eps omega1 / 2)^2 - (Omega - 2 omega1)^2)``, zero outside the tongue
    (Landau & Lifshitz, Mechanics, section 27).
    """
    d = (eps * omega1 / 2.0) ** 2 - (Omega - 2.0 * omega1) ** 2
    return 0.5 * math.sqrt(d) if d > 0.0 else 0.0


def mathieu_multiplier(omega1: float, eps: float, Omega: float) -> float:
    """Largest |Floquet multiplier| of the Mathieu equation over one period 2 pi / Omega.

    Computed from the monodromy matrix, integrated with an 8th-order Runge-Kutta method
    to 1e-12: > 1 inside an instability tongue, = 1 outside (the system is Hamiltonian,
    det = 1).
    """
    from scipy.integrate import solve_ivp

    period = 2.0 * math.pi / Omega

    def rhs(t, y):
        k = omega1**2 * (1.0 + eps * math.cos(Omega * t))
        return [y[1], -k * y[0], y[3], -k * y[2]]

    sol = solve_ivp(
        rhs, (0.0, period), [1.0, 0.0, 0.0, 1.0], method="DOP853", rtol=1e-12, atol=1e-14
    )
    Mono = sol.y[:, -1].reshape(2, 2).T
    return float(np.max(np.abs(np.linalg.eigvals(Mono))))


# ------------------------------------------------------ translating string of varying length


@dataclass(frozen=True, kw_only=True)
class VaryingLengthTransverse:
    """Transverse waves of a translating string of varying length, exactly (docs/theory.md,
    5.13).

    The span runs from a body, a material point of the cable (``X = 0``), to a tangent
    point fixed in space (``X = b(t)``, the span's length), where material enters or
    leaves; X is the material coordinate measured from the body, w the transverse
    displacement of the material, zero at both ends. In the material frame the string is
    ``w_tt = c^2 w_XX`` (constant tension); in the frame of the tangent point, with x from
    it and the material moving at ``V = b'(t)`` away from it, ``X = b(t) - x`` gives
    ``w_tt + 2 V w_xt + V^2 w_xx + V' w_x = c^2 w_xx`` (:meth:`w_fixed`). d'Alembert with
    the body's end, ``w = phi(t - X/c) - phi(t + X/c)``; the initial displacement ``w0``
    and material velocity ``v0`` give phi on ``[-b(0)/c, b(0)/c]``,

        phi(+s) = -(w0(c s) + I(c s) / c) / 2,   phi(-s) = (w0(c s) - I(c s) / c) / 2,

    ``I(X) = int_0^X v0``, ``0 <= s <= b(0)/c``; the moving end gives the recursive mapping
    of W.D. Zhu and N.A. Zheng (J. Appl. Mech. 75, 2008),

        phi(t + b(t)/c) = phi(t - b(t)/c),

    each argument beyond ``b(0)/c`` stepping back by ``2 b / c`` (bisection for the one
    ``t`` with ``t + b(t)/c = s``: ``|b'| < c``) until it falls in the initial interval.
    The initial data should vanish at both ends with their first derivatives (and
    ``v0 + b'(0) w0' = 0`` at ``X = b(0)``), or phi has a kink that travels.

    Parameters
    ----------
    c : float
        Transverse wave speed ``sqrt(T / mu)``, m/s.
    b : callable
        The span's length (m) as a function of t (s), ``b(0) > 0``, ``|b'| < c``.
    w0, v0 : callable
        Initial displacement (m) and material velocity (m/s) of X (m) on ``[0, b(0)]``,
        vectorised over numpy arrays; ``v0 = None`` starts the string at rest.
    """

    c: float
    b: Callable[[float], float]
    w0: Callable[[np.ndarray], np.ndarray]
    v0: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.c) and self.c > 0.0):
            raise ValueError(f"c = {self.c!r}: must be a finite wave speed > 0 (m/s)")
        if not self.b(0.0) > 0.0:
            raise ValueError(f"b(0) = {self.b(0.0)!r}: the span's length at t = 0 must be > 0")

    def _initial(self, s: float) -> float:
        """phi on the initial interval ``|s| <= b(0)/c``, m."""
        X = abs(s) * self.c
        w = float(self.w0(np.array([X]))[0])
        moved = 0.0
        if self.v0 is not None and X > 0.0:
            # composite 16-point Gauss-Legendre on panels of at most b(0)/32: round-off for
            # initial data that vary on the scale of the span (quad's error estimate
            # fails on integrals that cancel, as over a whole wavelength)
            panels = max(1, math.ceil(32.0 * X / self.b(0.0)))
            y, wq = np.polynomial.legendre.leggauss(16)
            edges = np.linspace(0.0, X, panels + 1)
            half = 0.5 * np.diff(edges)
            nodes = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half[:, None] * y
            moved = float((half[:, None] * wq * self.v0(nodes)).sum()) / self.c
        return -0.5 * (w + moved) if s >= 0.0 else 0.5 * (w - moved)

    def phi(self, s: float) -> float:
        """The wave function at argument s (s), m."""
        from scipy.optimize import brentq

        c, b0 = self.c, self.b(0.0)
        while s > b0 / c:  # phi(s) = phi(t - b/c) with t + b(t)/c = s
            t = brentq(lambda t, s=s: t + self.b(t) / c - s, 0.0, s, xtol=1e-15, rtol=1e-15)
            s = t - self.b(t) / c
        return self._initial(s)

    def w(self, X: np.ndarray, t: float) -> np.ndarray:
        """Transverse displacement (m) at material coordinates X (m, from the body) and
        time t (s), ``0 <= X <= b(t)``."""
        X = np.asarray(X, dtype=float)
        c = self.c
        out = [self.phi(t - x / c) - self.phi(t + x / c) for x in X.ravel()]
        return np.array(out).reshape(X.shape)

    def w_fixed(self, x: np.ndarray, t: float) -> np.ndarray:
        """The same field (m) at x (m) from the tangent point, fixed in space: ``X = b(t) -
        x``."""
        return self.w(self.b(t) - np.asarray(x, dtype=float), t)
