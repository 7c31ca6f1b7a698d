"""Where a planar custom system's bodies are, from its spans: each span places the body at
its other end by its length along its angle, and a loop must close.

A module of its own, importing nothing of the project: :mod:`fem.config` checks the closure
when it validates a config, and :mod:`fem.topology` builds the systems from configs.
"""

from __future__ import annotations

# A loop closes when its spans, placed end to start, come back to where they began: to
# 1e-6 of the spans' length (angles given to 7 digits pass: 3.141593 misses pi by 3.5e-7
# rad; 3.14159 leaves 1.06e-4 m on a 40 m span, 1.3e-6 of the belt's 80 m, and is refused,
# with the angle that closes it).
CLOSURE_RTOL = 1e-6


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
