"""What the planar-cable verification problems share: running a model in the project's
time loop while sampling its state, and the transverse field of a span.

Internal to :mod:`studies.verification`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["sampled_run", "span_field", "field_at", "start_from"]


def start_from(model, q0: np.ndarray, v0: np.ndarray):
    """``model`` with ``initial_state()`` returning (q0, v0) instead of the static state
    at rest (a free vibration starts from a given displacement and velocity)."""
    q0, v0 = np.array(q0, dtype=float), np.array(v0, dtype=float)
    model.initial_state = lambda: (q0.copy(), v0.copy())
    model.initial = "given"  # what a run records as its initial state
    return model


def sampled_run(
    model,
    cfg,
    every: int,
    sample: Callable[[float, np.ndarray, np.ndarray], None],
    **settings,
) -> dict:
    """Run ``model`` in :class:`solvers.loop.Integrator` (the compiled loop the project
    runs) with the config's solver settings (``settings`` overrides them) and call
    ``sample(t, q, v)`` at t = 0 and after every ``every`` steps.

    Returns the integrator's statistics (steps, pieces, iterations, factorizations) and
    the number of remeshes.
    Raises what the loop raises when a step fails even after halving.
    """
    from solvers.loop import Integrator, Settings

    # every = 1: the loop sizes its event buffer with its record buffer, which is
    # reused while it holds a chunk's records (a short chunk at a coarse output.every
    # would keep the one-event buffer of the first call)
    s = Settings.from_config(cfg, **({"audit": False, "every": 1} | settings))
    integ = Integrator(model, s)
    n = 0  # the first call starts the run (consistent acceleration) and takes no step
    remeshes = 0
    while not integ.done:
        chunk = integ.advance(n)
        if chunk.status:
            raise integ.error(chunk)
        remeshes += len(chunk.events)
        sample(integ.t, integ.w.q, integ.w.v)
        n = every
    return integ.stats | {"remeshes": remeshes}


def span_field(model, span: str, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Per node of ``span``: position along its axis ``x = S + u`` (m, from the span's
    origin), transverse displacement ``w`` (m) and material transverse velocity ``dw``
    (m/s; at a tangent point the material's, ``(dh/dt / h) w`` of its neighbour, not the
    node's zero slot: docs/theory.md 5.4)."""
    f = model.nodal(q, v)
    nodes = model.spans[model.span_index(span)].nodes
    S, u, w, dw, dS = (f[k][nodes].copy() for k in ("S", "u", "w", "dw", "dS"))
    s = model.spans[model.span_index(span)]
    if s.moving_start:
        dw[0] = (dS[1] - dS[0]) * (w[1] - w[0]) / (S[1] - S[0])
    if s.moving_end:
        dw[-1] = (dS[-1] - dS[-2]) * (w[-2] - w[-1]) / (S[-1] - S[-2])
    return {"x": S + u, "w": w, "dw": dw, "S": S}


def field_at(x_nodes: np.ndarray, f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A nodal field at fixed positions x by 4-point Lagrange interpolation (O(h^4))."""
    from fem.planar_kernels import transfer

    return transfer(np.ascontiguousarray(x_nodes), np.ascontiguousarray(f), np.asarray(x), True)
