"""Applied loads: the target speed profile, its feed-forward torque, and drag.

The profile (docs/theory.md, section 1.3): the reference speed rises as
``V/2 (1 - cos(pi t / t_r))`` over the ramp ``0 <= t <= t_r``, holds ``V`` for
``t_h``, falls symmetrically, and is zero afterwards.  The torque on the towing
wheel is the inverse dynamics of the rigid loop,

    T(t) = r1 (M_eff a_ref(t) + c_d v_ref |v_ref|),
    M_eff = m3 + mu L_loop + J1 / r1^2 + J2 / r2^2,
    c_d   = c_vehicle + c_rope,   c_rope = 1/2 rho_w C_t pi d L_sub   (planar cable only),

so that a rigid cable would follow the profile exactly; the cable's compliance is
what makes the vehicle deviate from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fem.paper_kernels import speed_profile

__all__ = [
    "SpeedProfile",
    "FeedForwardTorque",
    "quadratic_drag",
    "assumed_mass",
    "rope_drag_coefficient",
]


@dataclass(frozen=True, kw_only=True)
class SpeedProfile:
    """Cosine-ramp speed profile: up over ``ramp_time``, hold, down, then rest."""

    speed: float  # m/s
    ramp_time: float  # s
    hold_time: float  # s

    def __call__(self, t: float) -> tuple[float, float, float]:
        """Reference (displacement, speed, acceleration) at time ``t`` (m, m/s, m/s^2)."""
        return speed_profile(float(t), self.speed, self.ramp_time, self.hold_time)

    @property
    def distance(self) -> float:  # m, total reference travel
        return self.speed * (self.ramp_time + self.hold_time)


@dataclass(frozen=True, kw_only=True)
class FeedForwardTorque:
    """Rigid-body inverse-dynamics torque for a :class:`SpeedProfile`."""

    profile: SpeedProfile
    radius: float  # m, radius of the driven wheel
    effective_mass: float  # kg, all inertia reduced to the cable line
    drag_coefficient: float  # N s^2/m^2
    # N, the bearings' Coulomb torques reduced to the cable line, sum tau_b / r (issue 25)
    bearing: float = 0.0

    def __call__(self, t: float) -> float:
        """Torque (N m) at time ``t``."""
        _, v, a = self.profile(t)
        return self.radius * (
            self.effective_mass * a + self.drag_coefficient * v * abs(v) + self.bearing * np.sign(v)
        )

    def peak(self, n: int = 20001) -> float:
        """Largest torque over the profile (N m), sampled on ``n`` points."""
        t = np.linspace(0.0, 2 * self.profile.ramp_time + self.profile.hold_time, n)
        return float(max(abs(self(ti)) for ti in t))


def quadratic_drag(c: float, v: float) -> tuple[float, float]:
    """Drag force ``c v|v|`` (N, opposing motion when subtracted) and its derivative in v."""
    return c * v * abs(v), 2.0 * c * abs(v)


def feedforward_laws(
    cfg,
    bodies,
    spans,
    body_dof,
    mu: float,
    extra_mass: float = 0.0,
    *,
    rope_drag: float = 0.0,
) -> dict[int, FeedForwardTorque]:
    """The feed-forward torque law of each driven pulley of a continuum model, keyed by its
    rotation DOF: the rigid loop's inverse dynamics (every mass, the cable mu sum L, the
    rope stored on the drums, mu sum stored_length, and every wheel's J / r^2; the bodies'
    drag and ``rope_drag``, N s^2/m^2, the cable's: :func:`rope_drag_coefficient` for the
    planar cable, 0 for the axial one, which has no water).  ``extra_mass`` (kg): more
    inertia on the line, the planar cable's tangential added mass (0 adds nothing, to the
    bit).  ``drive.feedforward_mass`` and ``feedforward_drag`` replace the vehicle's mass
    and the whole drag coefficient in the law
    (not in the model): a feed-forward designed for a loop that is not the rig's."""
    driven = [b for b in bodies if b.kind == "pulley" and b.torque == "feedforward"]
    if not driven:
        return {}
    ld = cfg.load
    profile = SpeedProfile(speed=ld.speed, ramp_time=ld.ramp_time, hold_time=ld.hold_time)
    m_eff = (
        sum(assumed_mass(cfg, b) for b in bodies if b.kind == "mass")
        + mu * sum(s.length for s in spans)
        # the rope stored on the drums turns with them: the loop's rope is conserved
        + mu * sum(getattr(b, "stored_length", 0.0) for b in bodies if b.kind == "pulley")
        + sum(b.inertia / b.radius**2 for b in bodies if b.kind == "pulley")
        + extra_mass
    )
    drag = cfg.drive.feedforward_drag
    if drag == "model":
        drag = sum(b.drag_coefficient for b in bodies) + rope_drag
    # the bearings: the rigid loop turning at cable speed v turns wheel i at v / r_i, so its
    # Coulomb torque costs tau_i / r_i of line force (docs/theory.md 6.1)
    fb = cfg.drive.feedforward_bearing
    line = sum(getattr(b, "bearing_friction", 0.0) / b.radius for b in bodies if b.kind == "pulley")
    return {
        body_dof[b.name]["theta"]: FeedForwardTorque(
            profile=profile,
            radius=b.radius,
            effective_mass=m_eff,
            drag_coefficient=drag,
            bearing=line if fb == "model" else fb / b.radius,
        )
        for b in driven
    }


def assumed_mass(cfg, body) -> float:
    """The mass (kg) the feed-forward assumes of a mass ``body``: its own, except the vehicle's
    (the body ``drive.vehicle`` names) when ``drive.feedforward_mass`` is given, which
    replaces the vehicle's dry mass (a towing loop's ``vehicle.added_mass``, the water's, is
    kept: it follows the hull, not the payload)."""
    m = cfg.drive.feedforward_mass
    if m == "vehicle" or body.name != cfg.drive.vehicle:
        return body.mass
    return m + (cfg.vehicle.added_mass if cfg.system.kind == "towing_loop" else 0.0)


def rope_drag_coefficient(cfg, spans, submerged: dict[str, float]) -> float:
    """The rope's tangential drag at the loop's speed, as ``c v|v|`` (N s^2/m^2).

    The planar model's tangential drag is ``1/2 rho_w C_t (pi d) |V_t| V_t`` per unit current
    length on a span's submerged fraction (fem.planar_kernels): a rigid loop moving at v has
    ``V_t = v`` everywhere, so the whole rope's drag is ``c v|v|`` with
    ``c = 1/2 rho_w C_t pi d sum_s f_s L_s`` (docs/theory.md, 6.1). The submerged length
    ``sum f_s L_s`` does not change as the loop moves: the vehicle moves length from span b to
    span a, both under water. The current length is the reference one at rest (the reference
    state is at the pretension) to the sag's O((sag/L)^2) and the strain's O((T - T0)/EA).

    ``spans``: the system's span configs (``length``, ``name``); ``submerged``: span name ->
    its submerged fraction.
    """
    c = cfg.cable
    per_length = 0.5 * cfg.environment.water_density * c.drag_tangential * math.pi * c.diameter
    return per_length * sum(submerged[s.name] * s.length for s in spans)
