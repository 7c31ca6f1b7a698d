"""The paper's 3-segment, 8-DOF model of the towing loop (the coarse limit).

Generalised coordinates (docs/theory.md, section 2; BRIEF section 2)::

    q = (x1, x2, x3, xa1, xa2, xa3, theta_a, theta_b)

x1, x2: carriages of W1 and W2, positive outward (away from each other); x3: the
vehicle, positive toward W1; xa1, xa2, xa3: the interior cable node of span b
(W2 -> vehicle), span a (vehicle -> W1) and the upper span (W1 -> W2), the first two
positive toward W1 and the last along the upper run's travel; theta_a, theta_b: wheel
rotations, positive when they haul the lower run toward W1.

Each span is two equal Kelvin-Voigt segments whose elongation beyond the
pretension is ``delta = B q`` (rows of :data:`SEGMENT_B`); the segment force is
``N = T0 + k delta + c d(delta)/dt`` with ``k = EA / (l/2)`` and ``c = eta A / (l/2)``
for the current span length ``l`` (b: s0 + x3, a: L - s0 - x3, upper: L).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fem import paper_kernels
from fem.config import Config
from fem.loading import FeedForwardTorque, SpeedProfile
from fem.model import Channel, Evaluation, span_channels

__all__ = ["PaperModel", "DOF_NAMES", "SEGMENT_NAMES", "effective_mass", "feedforward_torque"]

DOF_NAMES = ("x1", "x2", "x3", "xa1", "xa2", "xa3", "theta_a", "theta_b")
SEGMENT_NAMES = ("b1", "b2", "a1", "a2", "u1", "u2")
SPAN_OF_SEGMENT = (0, 0, 1, 1, 2, 2)  # span index (b, a, upper) of each segment
SPAN_NAMES = ("b", "a", "upper")
X1, X2, X3, XA1, XA2, XA3, TA, TB = range(8)


def segment_matrix(r1: float, r2: float) -> np.ndarray:
    """B (6 x 8): segment elongations beyond pretension, ``delta = B q`` (m)."""
    B = np.zeros((6, 8))
    B[0, [XA1, X2, TB]] = 1.0, 1.0, -r2  # b1: W2 -> xa1
    B[1, [X3, XA1]] = 1.0, -1.0  # b2: xa1 -> vehicle
    B[2, [XA2, X3]] = 1.0, -1.0  # a1: vehicle -> xa2
    B[3, [X1, TA, XA2]] = 1.0, r1, -1.0  # a2: xa2 -> W1
    B[4, [XA3, X1, TA]] = 1.0, 1.0, -r1  # u1: W1 -> xa3
    B[5, [X2, XA3, TB]] = 1.0, -1.0, r2  # u2: xa3 -> W2
    return B


def effective_mass(cfg: Config) -> float:
    """Inertia of the rigid loop reduced to the cable line (kg)."""
    L_loop = 2.0 * cfg.tank.length
    tw, gw = cfg.towing_wheel, cfg.guide_wheel
    return (
        cfg.vehicle.mass
        + cfg.cable.mu * L_loop
        + tw.inertia / tw.radius**2
        + gw.inertia / gw.radius**2
    )


def feedforward_torque(cfg: Config) -> FeedForwardTorque | None:
    """The torque law of ``cfg.load`` on the towing wheel (None when switched off)."""
    if cfg.load.torque == "none":
        return None
    profile = SpeedProfile(
        speed=cfg.load.speed, ramp_time=cfg.load.ramp_time, hold_time=cfg.load.hold_time
    )
    return FeedForwardTorque(
        profile=profile,
        radius=cfg.towing_wheel.radius,
        effective_mass=effective_mass(cfg),
        drag_coefficient=cfg.vehicle.drag_coefficient,
    )


class PaperModel:
    """The 8-DOF lumped model, in the sign convention of BRIEF section 2.

    Parameters
    ----------
    cfg : Config
        A towing-loop configuration (``system.kind = "towing_loop"``).
    """

    ndof = 8
    dof_names = DOF_NAMES

    def __init__(self, cfg: Config) -> None:
        if cfg.system.kind != "towing_loop":
            raise ValueError(
                f"system.kind = {cfg.system.kind!r}: the 8-DOF model needs 'towing_loop'"
            )
        self.cfg = cfg
        c, tw, gw = cfg.cable, cfg.towing_wheel, cfg.guide_wheel
        self.T0 = c.pretension
        self.EA, self.etaA, self.mu = c.EA, c.etaA, c.mu
        self.L, self.s0 = cfg.tank.length, cfg.tank.vehicle_start
        self.B = segment_matrix(tw.radius, gw.radius)
        self.Bt = self.B.T.copy()
        self.k_tension = np.array([tw.carriage_stiffness, gw.carriage_stiffness])
        self.c_tension = np.array([tw.carriage_damping, gw.carriage_damping])
        self.m_body = np.array([tw.carriage_mass, gw.carriage_mass, cfg.vehicle.mass])
        self.J = np.array([tw.inertia, gw.inertia])
        self.drag = cfg.vehicle.drag_coefficient
        self.torque = feedforward_torque(cfg)
        self.slack = c.slack
        self._p = self.parameters()

    # -- geometry ------------------------------------------------------------------
    def span_lengths(self, q: np.ndarray) -> np.ndarray:
        """Current lengths of spans b, a, upper (m); they move with the vehicle."""
        x3 = q[X3]
        lb, la = self.s0 + x3, self.L - self.s0 - x3
        if lb <= 0.0 or la <= 0.0:
            raise ValueError(
                f"vehicle position x3 = {x3:.4g} m left the tank "
                f"(span lengths b = {lb:.4g} m, a = {la:.4g} m)"
            )
        return np.array([lb, la, self.L])

    def segment_coefficients(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment stiffness k (N/m) and damping c (N s/m), shape (6,)."""
        half = np.repeat(self.span_lengths(q), 2) / 2.0
        return self.EA / half, self.etaA / half

    def segment_forces(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """Elongation (m), its rate (m/s), elastic and total tension (N), taut mask."""
        k, c = self.segment_coefficients(q)
        delta, ddelta = self.B @ q, self.B @ v
        N_el = self.T0 + k * delta
        N = N_el + c * ddelta
        taut = N > 0.0 if self.slack else np.ones(6, dtype=bool)
        return delta, ddelta, N_el, np.where(taut, N, 0.0), taut

    # -- the Model protocol ----------------------------------------------------------
    def mass_diagonal(self, q: np.ndarray) -> np.ndarray:
        spans = self.span_lengths(q)
        return np.concatenate([self.m_body, self.mu * spans, self.J])

    def mass_matrix(self, q: np.ndarray) -> sp.csc_matrix:
        return sp.diags(self.mass_diagonal(q), format="csc")

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """At rest in static equilibrium under the pretension: q = v = 0."""
        return np.zeros(8), np.zeros(8)

    def applied_torque(self, t: float) -> float:
        return 0.0 if self.torque is None else self.torque(t)

    # dense 8 x 8 pattern: the HHT fast path needs no sparse objects per step
    pattern = (np.arange(0, 65, 8, dtype=np.int32), np.tile(np.arange(8, dtype=np.int32), 8))

    def mass_data(self, q: np.ndarray) -> np.ndarray:
        return np.diag(self.mass_diagonal(q)).ravel(order="F")

    def evaluate_data(self, t: float, q: np.ndarray, v: np.ndarray):
        ev = self._evaluate_dense(t, q, v)
        return ev[0], ev[1], ev[2].ravel(order="F"), ev[3].ravel(order="F")

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        f_int, f_ext, K, C = self._evaluate_dense(t, q, v)
        return Evaluation(f_int, f_ext, sp.csc_matrix(K), sp.csc_matrix(C))

    def parameters(self) -> np.ndarray:
        """The parameter vector of :mod:`fem.paper_kernels` (layout in its docstring)."""
        cfg, tw, gw = self.cfg, self.cfg.towing_wheel, self.cfg.guide_wheel
        ld = cfg.load
        p = np.array(
            [
                tw.carriage_mass,
                gw.carriage_mass,
                cfg.vehicle.mass,
                tw.inertia,
                gw.inertia,
                tw.radius,
                gw.radius,
                self.EA,
                self.etaA,
                self.mu,
                self.T0,
                self.L,
                self.s0,
                self.k_tension[0],
                self.k_tension[1],
                self.c_tension[0],
                self.c_tension[1],
                self.drag,
                ld.speed,
                ld.ramp_time,
                ld.hold_time,
                effective_mass(cfg),
                float(self.torque is not None),
                float(self.slack),
            ]
        )
        if p.size != paper_kernels.N_PARAMS:  # layout and kernel must agree
            raise RuntimeError(
                f"parameter vector has {p.size} entries, kernel expects {paper_kernels.N_PARAMS}"
            )
        return p

    def _evaluate_dense(self, t: float, q: np.ndarray, v: np.ndarray):
        self.span_lengths(q)  # raises a clear error if the vehicle left the tank
        f_int, f_ext, m = np.empty(8), np.empty(8), np.empty(8)
        K, C = np.empty((8, 8)), np.empty((8, 8))
        paper_kernels.paper_forces(t, q, v, self._p, self.B, f_int, f_ext, K, C, m)
        return f_int, f_ext, K, C

    def run_compiled(
        self,
        dt: float,
        t_end: float,
        alpha: float,
        tol: float = 1e-8,
        max_iterations: int = 20,
        every: int = 1,
        audit: bool = False,
    ) -> dict:
        """The whole run in compiled code (no energy audit: ``audit`` is ignored).

        Returns a dict with the output times ``t``, states ``q, v, a`` and ``iterations``
        (the layout of :meth:`fem.cable_model.CableModel.run_compiled`); raises
        :class:`solvers.hht.ConvergenceError` or ``ValueError`` as the Python path does.
        """
        from solvers.hht import ConvergenceError

        n_steps = int(round(t_end / dt))
        q0, v0 = self.initial_state()
        T, Q, V, A, its, status, k = paper_kernels.paper_hht_run(
            self._p, self.B, q0, v0, dt, n_steps, alpha, tol, max_iterations, every
        )
        if status == 1:
            raise ConvergenceError(k * dt, float("nan"), max_iterations, tol)
        if status == 2:
            raise ValueError(f"vehicle left the tank at t = {k * dt:.6g} s")
        return {
            "t": T,
            "q": Q,
            "v": V,
            "a": A,
            "iterations": int(its),
            "S0": None,
            "works": None,
            "energies": None,
            "events": [],
        }

    # -- energy audit and output -------------------------------------------------------
    def audit(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[dict, dict]:
        """Stored energies (J) and powers (W) for the energy audit of the run loop."""
        return self.energies(q, v), self.powers(t, q, v)

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Kinetic, cable strain and tensioner spring energy (J)."""
        k, _ = self.segment_coefficients(q)
        delta = self.B @ q
        U = self.T0 * delta + 0.5 * k * delta**2
        if self.slack:  # tension-only: no energy below the slack elongation -T0/k
            U = np.where(self.T0 + k * delta > 0.0, U, -0.5 * self.T0**2 / k)
        return {
            "kinetic": 0.5 * float(v @ (self.mass_diagonal(q) * v)),
            "strain": float(U.sum()),
            "spring": 0.5 * float(self.k_tension @ q[[X1, X2]] ** 2),
        }

    def powers(self, t: float, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Power (W) of each source, positive into the system.

        ``parametric`` is the power of the variable coefficients: the span masses and
        stiffnesses change with x3 while the equations keep the form M a = f.
        """
        k, c = self.segment_coefficients(q)
        delta, ddelta, N_el, N, taut = self.segment_forces(q, v)
        lb, la, _ = self.span_lengths(q)
        vx3 = v[X3]
        # d k / dt for the segments of spans b and a (upper span has fixed length)
        dk = np.array([-1, -1, 1, 1, 0, 0]) * k * vx3 / np.repeat([lb, la, 1.0], 2)
        dM = np.zeros(8)
        dM[XA1], dM[XA2] = self.mu * vx3, -self.mu * vx3
        param = 0.5 * float(v @ (dM * v)) + 0.5 * float(np.sum(np.where(taut, dk, 0.0) * delta**2))
        return {
            "torque": self.applied_torque(t) * v[TA],
            "tensioner_force": 2.0 * self.T0 * (v[X1] + v[X2]),
            "tensioner_damping": -float(self.c_tension @ v[[X1, X2]] ** 2),
            "drag": -self.drag * abs(vx3) ** 3,
            "cable_damping": -float(np.sum(np.where(taut, c * ddelta, 0.0) * ddelta)),
            "parametric": param,
        }

    def channels(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, Channel]:
        """Named outputs at one instant for the recorder (layout: docs/hdf5.md)."""
        delta, _, _, N, taut = self.segment_forces(q, v)
        lengths = self.span_lengths(q)
        out = {
            "vehicle/position": Channel(q[X3], "m", "vehicle displacement from its start"),
            "vehicle/velocity": Channel(v[X3], "m/s", "vehicle speed"),
            "vehicle/acceleration": Channel(a[X3], "m/s^2", "vehicle acceleration"),
            "W1/angle": Channel(q[TA], "rad", "wheel rotation"),
            "W1/rate": Channel(v[TA], "rad/s", "wheel angular speed"),
            "W1/torque": Channel(self.applied_torque(t), "N m", "applied torque"),
            "W1/carriage": Channel(q[X1], "m", "carriage displacement, outward +"),
            "W2/angle": Channel(q[TB], "rad", "wheel rotation"),
            "W2/rate": Channel(v[TB], "rad/s", "wheel angular speed"),
            "W2/carriage": Channel(q[X2], "m", "carriage displacement, outward +"),
        }
        for i, name in enumerate(SPAN_NAMES):
            seg = slice(2 * i, 2 * i + 2)
            out |= span_channels(
                name, N[seg], delta[seg], ~taut[seg], self.cfg.output.fields == "full"
            )
            out[f"spans/{name}/length"] = Channel(lengths[i], "m", "span length")
        return out
