"""Bodies and spans of a cable system, and the towing loop expressed in them.

A system is a list of :class:`fem.config.Body` (anchor, point mass, pulley) and
:class:`fem.config.Span` (a free length of cable between two bodies, on its own
axis).  :func:`towing_loop` builds the paper's loop; a ``custom`` config gives the
lists directly (``data/examples/``).
"""

from __future__ import annotations

from fem.config import Body, Config, Span
from fem.placement import CLOSURE_RTOL, check_closure, place_bodies  # noqa: F401

__all__ = [
    "towing_loop",
    "system_of",
    "elements_of",
    "body_arrays",
    "place_bodies",
    "check_closure",
]


def towing_loop(cfg: Config) -> tuple[tuple[Body, ...], tuple[Span, ...]]:
    """The cyclic towing loop: W2 -> vehicle -> W1 (lower run), W1 -> W2 (upper run).

    Lower-run spans have their axis toward W1, the upper span along its travel toward
    W2.  Carriages move outward (W1 toward +lower axis, W2 toward -lower axis), and a
    positive wheel rotation hauls the lower run toward W1 (BRIEF section 2).  Each
    carriage is pushed outward by 2 T0, which holds the pretension.
    """
    tw, gw, T0 = cfg.towing_wheel, cfg.guide_wheel, cfg.cable.pretension
    bodies = (
        Body(
            name="W1",
            kind="pulley",
            radius=tw.radius,
            inertia=tw.inertia,
            mass=tw.carriage_mass,
            stiffness=tw.carriage_stiffness,
            damping=tw.carriage_damping,
            force=2.0 * T0,
            torque="none" if cfg.load.torque == "none" else "feedforward",
            bearing_friction=tw.bearing_friction,
        ),
        Body(
            name="W2",
            kind="pulley",
            radius=gw.radius,
            inertia=gw.inertia,
            mass=gw.carriage_mass,
            stiffness=gw.carriage_stiffness,
            damping=gw.carriage_damping,
            force=2.0 * T0,
            bearing_friction=gw.bearing_friction,
        ),
        Body(
            name="vehicle",
            kind="mass",
            # the water's added mass is inertia along the line of travel, not weight: a
            # free vehicle's transverse DOF and its weight take cfg.vehicle.mass alone
            mass=cfg.vehicle.mass + cfg.vehicle.added_mass,
            drag_coefficient=cfg.vehicle.drag_coefficient,
        ),
    )
    L, s0 = cfg.tank.length, cfg.tank.vehicle_start
    spans = (
        Span(name="b", start="W2", end="vehicle", length=s0, start_sign=-1, end_sign=1),
        Span(name="a", start="vehicle", end="W1", length=L - s0, start_sign=1, end_sign=1),
        Span(name="upper", start="W1", end="W2", length=L, start_sign=-1, end_sign=1),
    )
    return bodies, spans


def system_of(cfg: Config) -> tuple[tuple[Body, ...], tuple[Span, ...]]:
    """Bodies and spans of any config."""
    if cfg.system.kind == "towing_loop":
        return towing_loop(cfg)
    return cfg.bodies, cfg.spans


def elements_of(span: Span, cfg: Config) -> int:
    """Number of elements of ``span``: its own count, a target length, or the default."""
    if span.elements:
        return span.elements
    if cfg.mesh.element_length > 0.0:
        return max(2, int(round(span.length / cfg.mesh.element_length)))
    return cfg.mesh.elements_per_span


def body_arrays(bodies, body_dof: dict, ndof: int):
    """(mass, stiffness, damping, constant force, drag coefficient) per DOF of the bodies:
    a body's along-axis DOF ``x`` carries its mass, spring, damper, force and drag, a
    pulley's rotation ``theta`` its inertia."""
    import numpy as np

    m, k, c, f, drag = (np.zeros(ndof) for _ in range(5))
    for b in bodies:
        bd = body_dof[b.name]
        if "x" in bd:
            i = bd["x"]
            m[i], k[i], c[i], f[i], drag[i] = (
                b.mass,
                b.stiffness,
                b.damping,
                b.force,
                b.drag_coefficient,
            )
        if "theta" in bd:
            m[bd["theta"]] = b.inertia
    return m, k, c, f, drag


def check_body_arrays(n_body: int, *arrays) -> None:
    """The kernels loop over the body DOFs only (they come first): assert that the body
    arrays (masses, springs, dampers, forces, drag) are zero beyond them."""
    for arr in arrays:
        assert not arr[n_body:].any(), "body terms on a span-interior DOF"


def span_end_axial(node_dof, node_coef, node_s, node: int, body, bd: dict, sign, wrap) -> bool:
    """Map a span-end node to its body's axial DOFs, in place (both continuum models):
    a carriage or mass moves it by ``sign x``, a pulley's angle by ``wrap r theta``, and
    the material there flows over the wheel (``S = S0 - wrap r theta``).  Returns whether
    the end is a tangent point (on a pulley)."""
    if "x" in bd:
        node_dof[node, 0], node_coef[node, 0] = bd["x"], float(sign)
    if body.kind == "pulley":
        node_dof[node, 1] = bd["theta"]
        node_coef[node, 1] = wrap * body.radius
        node_s[node, 1] = -wrap * body.radius
    return body.kind == "pulley"
