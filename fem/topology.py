"""Bodies and spans of a cable system, and the towing loop expressed in them.

A system is a list of :class:`fem.config.Body` (anchor, point mass, pulley) and
:class:`fem.config.Span` (a free length of cable between two bodies, on its own
axis).  :func:`towing_loop` builds the paper's loop; a ``custom`` config gives the
lists directly (``data/examples/``).
"""

from __future__ import annotations

from fem.config import Body, Config, Span

__all__ = [
    "towing_loop",
    "system_of",
    "elements_of",
    "body_arrays",
    "place_bodies",
    "check_closure",
]

# A loop closes when its spans, placed end to start, come back to where they began: to
# 1e-6 of the spans' length (angles given to 7 digits pass: 3.141593 misses pi by 3.5e-7
# rad; 3.14159 leaves 1.06e-4 m on a 40 m span, 1.3e-6 of the belt's 80 m, and is refused,
# with the angle that closes it).
CLOSURE_RTOL = 1e-6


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
        ),
        Body(
            name="vehicle",
            kind="mass",
            mass=cfg.vehicle.mass,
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


def place_bodies(spans) -> tuple[dict[str, tuple[float, float]], list[tuple[int, float, tuple]]]:
    """Place the bodies of a planar custom system in its plane, through its spans.

    Each connected group starts at (0, 0) with the start of its first span (in the order
    given); a span then places the body at its other end by its ``length`` along its
    ``angle`` (the wrap arcs have zero length), breadth first.

    Returns
    -------
    positions : dict
        Body name -> (x, y), m.
    misses : list
        For each span that closes a loop (its two bodies placed through other spans):
        (span index, gap, m, (x, y) of the end the other spans put it at relative to the
        start), the gap between where the span ends and that body.
    """
    import math
    from collections import deque

    at: dict[str, list[int]] = {}
    for i, sp in enumerate(spans):
        at.setdefault(sp.start, []).append(i)
        at.setdefault(sp.end, []).append(i)
    pos: dict[str, tuple[float, float]] = {}
    used = [False] * len(spans)
    misses = []
    for first in spans:
        if first.start in pos:
            continue
        pos[first.start] = (0.0, 0.0)
        queue = deque([first.start])
        while queue:
            b = queue.popleft()
            for i in at[b]:
                if used[i]:
                    continue
                used[i] = True
                sp = spans[i]
                ex, ey = math.cos(sp.angle), math.sin(sp.angle)
                sign, other = (1.0, sp.end) if sp.start == b else (-1.0, sp.start)
                x = (pos[b][0] + sign * sp.length * ex, pos[b][1] + sign * sp.length * ey)
                if other not in pos:
                    pos[other] = x
                    queue.append(other)
                    continue
                gap = math.hypot(x[0] - pos[other][0], x[1] - pos[other][1])
                s0, s1 = pos[sp.start], pos[sp.end]
                misses.append((i, gap, (s1[0] - s0[0], s1[1] - s0[1])))
    return pos, misses


def check_closure(spans) -> None:
    """Refuse a planar custom system whose loops do not close (``ValueError`` naming the
    span, its gap and the angle and length that would close it): a return span at
    ``angle = 1.0`` was accepted and run as a loop that ends 70 m from where it starts."""
    import math

    total = sum(sp.length for sp in spans)
    for i, gap, (dx, dy) in place_bodies(spans)[1]:
        if gap > CLOSURE_RTOL * total:
            sp = spans[i]
            raise ValueError(
                f"spans[{i}].angle = {sp.angle!r}: span {sp.name!r} closes a loop that does "
                f"not close: it ends {gap:.4g} m from body {sp.end!r} where the other spans "
                f"put it (at most {CLOSURE_RTOL:g} of the spans' length, "
                f"{CLOSURE_RTOL * total:.3g} m); angle = {math.atan2(dy, dx)!r} rad and "
                f"length = {math.hypot(dx, dy):.6g} m close it"
            )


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
