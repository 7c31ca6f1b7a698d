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

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

from fem import drive as drive_mod
from fem import paper_kernels
from fem.config import Config
from fem.loading import FeedForwardTorque, SpeedProfile
from fem.model import Channel, Evaluation, Field, Layout, announce_compile, span_fields

__all__ = [
    "PaperModel",
    "DOF_NAMES",
    "SEGMENT_NAMES",
    "effective_mass",
    "feedforward_mass",
    "feedforward_drag",
    "feedforward_torque",
]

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


def effective_mass(cfg: Config, vehicle_mass: float | None = None) -> float:
    """Inertia of the rigid loop reduced to the cable line (kg); ``vehicle_mass`` (kg) in
    place of ``vehicle.mass`` when given."""
    L_loop = 2.0 * cfg.tank.length
    tw, gw = cfg.towing_wheel, cfg.guide_wheel
    return (
        (cfg.vehicle.mass if vehicle_mass is None else vehicle_mass)
        + cfg.vehicle.added_mass
        + cfg.cable.mu * L_loop
        + tw.inertia / tw.radius**2
        + gw.inertia / gw.radius**2
    )


def feedforward_mass(cfg: Config) -> float:
    """The rigid loop's inertia (kg) as the feed-forward assumes it: :func:`effective_mass`
    with ``drive.feedforward_mass`` for the vehicle's dry mass when it is given."""
    m = cfg.drive.feedforward_mass
    if m == "vehicle":
        return effective_mass(cfg)
    return effective_mass(cfg, m)


def feedforward_drag(cfg: Config) -> float:
    """The drag coefficient (N s^2/m^2) the feed-forward assumes: the vehicle's, or
    ``drive.feedforward_drag`` when it is given."""
    c = cfg.drive.feedforward_drag
    return cfg.vehicle.drag_coefficient if c == "model" else c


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
        effective_mass=feedforward_mass(cfg),
        drag_coefficient=feedforward_drag(cfg),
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
    initial = "unloaded"  # the state initial_state gives (solver.initial; no static solve)

    def __init__(self, cfg: Config) -> None:
        if cfg.system.kind != "towing_loop":
            raise ValueError(
                f"system.kind = {cfg.system.kind!r}: the 8-DOF model needs 'towing_loop'"
            )
        announce_compile(cfg, "paper_kernels")
        self.cfg = cfg
        c, tw, gw = cfg.cable, cfg.towing_wheel, cfg.guide_wheel
        self.T0 = c.pretension
        self.EA, self.etaA, self.mu = c.EA, c.etaA, c.mu
        self.L, self.s0 = cfg.tank.length, cfg.tank.vehicle_start
        self.B = segment_matrix(tw.radius, gw.radius)
        self.Bt = self.B.T.copy()
        self.k_tension = np.array([tw.carriage_stiffness, gw.carriage_stiffness])
        self.c_tension = np.array([tw.carriage_damping, gw.carriage_damping])
        self.m_body = np.array(
            [tw.carriage_mass, gw.carriage_mass, cfg.vehicle.mass + cfg.vehicle.added_mass]
        )
        self.J = np.array([tw.inertia, gw.inertia])
        self.drag = cfg.vehicle.drag_coefficient
        self.torque = feedforward_torque(cfg)
        self.slack = c.slack
        self._p = self.parameters()
        self.drive = drive_mod.Drive(
            cfg,
            radius=tw.radius,
            effective_mass=feedforward_mass(cfg),
            drag=feedforward_drag(cfg),
            ndof=8,
            input_dof=TA,
            wheel=(TA, tw.radius),
            vehicle=(X3, 1.0),
            modes=self._shaping_modes,
        )
        self.data = paper_kernels.PaperData(
            self._p,
            self.B,
            np.zeros((8, 8)),
            np.zeros((8, 8)),
            np.zeros(8),
            int(cfg.output.fields == "full"),
            self.drive.data,
        )
        if self.drive.on and self.drive.sampled:  # M^-1 b for the torque's jumps
            self.drive.set_mass(self.mass_matrix(np.zeros(8)))
        self.layout = self._record_layout()
        self.record_width = self.layout.width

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
        import scipy.sparse as sp

        return sp.diags(self.mass_diagonal(q), format="csc")

    def domain_error(self, q: np.ndarray) -> str:
        """Why ``q`` is outside the model's domain (the loop's DOMAIN status)."""
        try:
            self.span_lengths(q)
        except ValueError as exc:
            return str(exc)
        return "the model's domain was left"

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """At rest in static equilibrium under the pretension: q = v = 0.  Also resets
        the drive's controller to its state at t = 0 (a run starts from here)."""
        q, v = np.zeros(8), np.zeros(8)
        self.drive.reset(v, q)
        return q, v

    def applied_torque(self, t: float) -> float:
        """Torque on W1 at t (N m): the feed-forward, or the drive's held output."""
        return drive_mod.torque(self.data.drive, float(t))

    def _shaping_modes(self, n: int) -> list[tuple[float, float]]:
        from fem.linearise import shaping_modes

        return shaping_modes(self.cfg, PaperModel, n)

    # dense 8 x 8 pattern: the HHT fast path needs no sparse objects per step
    pattern = (np.arange(0, 65, 8, dtype=np.int32), np.tile(np.arange(8, dtype=np.int32), 8))

    def mass_data(self, q: np.ndarray) -> np.ndarray:
        return np.diag(self.mass_diagonal(q)).ravel(order="F")

    def evaluate_data(self, t: float, q: np.ndarray, v: np.ndarray):
        ev = self._evaluate_dense(t, q, v)
        return ev[0], ev[1], ev[2].ravel(order="F"), ev[3].ravel(order="F")

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        f_int, f_ext, K, C = self._evaluate_dense(t, q, v)
        import scipy.sparse as sp

        return Evaluation(f_int, f_ext, sp.csc_matrix(K), sp.csc_matrix(C))

    def parameters(self) -> np.ndarray:
        """The parameter vector of :mod:`fem.paper_kernels` (layout in its docstring)."""
        cfg, tw, gw = self.cfg, self.cfg.towing_wheel, self.cfg.guide_wheel
        ld = cfg.load
        p = np.array(
            [
                tw.carriage_mass,
                gw.carriage_mass,
                cfg.vehicle.mass + cfg.vehicle.added_mass,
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
                feedforward_mass(cfg),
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
        T = drive_mod.torque(self.data.drive, float(t))
        paper_kernels.paper_forces(t, q, v, self._p, self.B, f_int, f_ext, K, C, m, T)
        return f_int, f_ext, K, C

    # -- energy audit and output -------------------------------------------------------
    def audit(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[dict, dict]:
        """Stored energies (J) and powers (W) of the ``audit`` kernel, by name."""
        e, p = np.empty(3), np.empty(6)
        paper_kernels.audit(
            self.data, float(t), *(np.asarray(x, dtype=float) for x in (q, v)), e, p
        )
        return dict(zip(self.energy_names, e.tolist(), strict=True)), dict(
            zip(self.power_names, p.tolist(), strict=True)
        )

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Kinetic, cable strain and tensioner spring energy (J)."""
        return self.audit(0.0, q, v)[0]

    def powers(self, t: float, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Power (W) of each source, positive into the system (see the ``audit`` kernel)."""
        return self.audit(t, q, v)[1]

    def _record_layout(self) -> Layout:
        """The channels :func:`fem.paper_kernels.record` writes, in its order."""
        fields = [
            Field("vehicle/position", "m", "vehicle displacement from its start"),
            Field("vehicle/velocity", "m/s", "vehicle speed"),
            Field("vehicle/acceleration", "m/s^2", "vehicle acceleration"),
            Field("W1/angle", "rad", "wheel rotation"),
            Field("W1/rate", "rad/s", "wheel angular speed"),
            Field("W1/torque", "N m", "applied torque"),
            Field("W1/carriage", "m", "carriage displacement, outward +"),
            Field("W2/angle", "rad", "wheel rotation"),
            Field("W2/rate", "rad/s", "wheel angular speed"),
            Field("W2/carriage", "m", "carriage displacement, outward +"),
        ]
        for name in SPAN_NAMES:
            fields += span_fields(name, 2, self.cfg.output.fields == "full")
            fields.append(Field(f"spans/{name}/length", "m", "span length"))
        return Layout(fields + self.drive.fields())

    def channels(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, Channel]:
        """Named outputs at one instant (layout: docs/hdf5.md), from the ``record`` kernel."""
        row = np.zeros(self.record_width)
        paper_kernels.record(
            self.data, float(t), *(np.asarray(x, dtype=float) for x in (q, v, a)), row
        )
        return self.layout.channels(row)

    # -- the time loop's protocol -----------------------------------------------------------
    kernels = (
        paper_kernels.evaluate,
        paper_kernels.audit,
        paper_kernels.after_step,
        paper_kernels.record,
    )
    energy_names = ("kinetic", "strain", "spring")
    power_names = (
        "torque",
        "tensioner_force",
        "tensioner_damping",
        "drag",
        "cable_damping",
        "parametric",
    )
    n_body = 8  # all DOFs in the dense block: no chains
    chains: list = []
    event_width = 1
    events_per_step = 0
