"""The planar cable's spans of varying length against the exact translating string
(issue 26; docs/theory.md 5.13, docs/verification.md planar problem 9).

Two spans meet at a guided point mass ``M``: span ``a`` from the tangent point of pulley
``W1`` to ``M``, span ``b`` from ``M`` to the tangent point of ``W2``, both along +x, the
pulleys on fixed axles. ``W1`` and ``W2`` turn at ``V / r`` and ``M`` moves at ``V``, all
three prescribed (``Simulation.prescribe``), and every material point of the cable starts
at ``V`` along the spans: the material translates rigidly, ``a`` grows at ``V``
(extension: material paid out at ``W1``) and ``b`` shrinks at ``V`` (retraction: material
taken in at ``W2``). No gravity, no water, no drag, no Kelvin-Voigt damping, HHT alpha =
0. Both spans start with the transverse displacement ``w0(X) = A sin^4(pi X / L)`` at rest
(X from ``M``), which vanishes with its first three derivatives at both ends, so that the
exact field (:class:`studies.exact.planar.VaryingLengthTransverse`) has no kink. The
nodal displacements are compared with it at ``samples`` instants.

``wobble = eps`` moves the ends at ``V (1 + eps sin(2 pi t / t_end))`` instead: the same
length change, but the material accelerates, and in the code, as in a cable, that takes a
tension gradient ``mu V'`` along the span, which the exact string (uniform tension) has
not: what that costs is measured, not hidden.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fem import config as config_mod
from fem.config import Config
from studies.exact.planar import VaryingLengthTransverse
from studies.verification.common import fitted_order
from studies.verification.planar_common import span_field

__all__ = ["VaryingRun", "varying_config", "varying_spans", "varying_convergence", "main"]

# the paper's rope (docs/theory.md 1), at the validation's pretension
E, AREA, DENSITY, T0 = 6.0e9, 2.27e-4, 970.0, 3500.0
RADIUS = 0.4  # m, both pulleys
SPANS = {"a": "extension", "b": "retraction"}


@dataclass
class VaryingRun:
    """One run of the two spans and what was measured on it."""

    elements: int  # per span
    speed_ratio: float  # V / c
    change: float  # length change over the run, a fraction of the initial length
    mass_matrix: str
    transfer: str  # mesh.transverse_transfer
    wobble: float  # eps of the speed law V (1 + eps sin(2 pi t / t_end))
    c: float  # m/s, transverse wave speed sqrt(T0 / mu)
    V: float  # m/s
    L: float  # m, both spans' initial length
    dt: float  # s
    steps: int
    amplitude: float  # m, largest initial displacement
    errors: dict[str, float]  # per span: max over nodes and samples of |w - w_exact| / A
    fixed_length_errors: dict[str, float]  # the same against the string of fixed length L
    tension_range: dict[str, tuple[float, float]]  # N, per span: min and max of N - T0
    lengths: dict[str, float]  # m, per span at the end
    remeshes: int

    @property
    def h(self) -> float:  # m, initial element length
        return self.L / self.elements


def varying_config(
    elements: int,
    dt: float,
    t_end: float,
    *,
    L: float = 10.0,
    mass_matrix: str = "lumped",
    transfer: str = "cubic",
) -> Config:
    """The two spans of the module's docstring, ``elements`` each, initial length ``L``."""
    return config_mod.from_dict(
        {
            "system": {"kind": "custom", "model": "fe"},
            "cable": {
                "youngs_modulus": E,
                "area": AREA,
                "density": DENSITY,
                "retardation_time": 0.0,
                "pretension": T0,
                "kinematics": "planar",
                "drag_normal": 0.0,
                "drag_tangential": 0.0,
            },
            "environment": {"gravity": 0.0},
            "load": {"torque": "none"},
            "solver": {"dt": dt, "t_end": t_end, "alpha": 0.0, "newton_tol": 1e-10},
            "mesh": {
                "elements_per_span": int(elements),
                "mass_matrix": mass_matrix,
                "transverse_transfer": transfer,
            },
            "output": {"fields": "spans", "every": 1},
            "bodies": [
                {"name": "W1", "kind": "pulley", "radius": RADIUS, "inertia": 10.0},
                {"name": "M", "kind": "mass", "mass": 10.0},
                {"name": "W2", "kind": "pulley", "radius": RADIUS, "inertia": 10.0},
            ],
            "spans": [
                {"name": "a", "start": "W1", "end": "M", "length": L},
                {"name": "b", "start": "M", "end": "W2", "length": L},
            ],
        }
    )


def varying_spans(
    elements: int,
    speed_ratio: float,
    *,
    change: float = 0.15,
    courant: float = 0.5,
    amplitude: float = 1e-4,
    samples: int = 12,
    mass_matrix: str = "lumped",
    L: float = 10.0,
    wobble: float = 0.0,
    transfer: str = "cubic",
) -> VaryingRun:
    """Run the two spans for the time in which they change length by ``change`` L at
    ``V = speed_ratio c``, with the step ``courant h / c`` (h = L / elements, the initial
    element length), and compare them with the exact field at ``samples`` instants.
    ``transfer`` is ``mesh.transverse_transfer`` (docs/theory.md 5.8)."""
    from studies.simulation import Simulation

    if not 0.0 < speed_ratio < 1.0:
        raise ValueError(f"speed_ratio = {speed_ratio!r}: must be in (0, 1) (0 < V < c)")
    if not 0.0 < change < 0.5:
        raise ValueError(f"change = {change!r}: must be in (0, 0.5) (span b keeps length)")
    if not 0.0 <= wobble < 1.0:
        raise ValueError(f"wobble = {wobble!r}: must be in [0, 1) (the speed stays > 0)")
    mu = DENSITY * AREA
    c = math.sqrt(T0 / mu)
    V = speed_ratio * c
    t_end = change * L / V
    steps = int(math.ceil(t_end * c / (courant * L / elements)))
    dt = t_end / steps
    Om = 2.0 * math.pi / t_end

    def speed(t: float) -> float:  # m/s, of M and of the pulleys' rims
        return V * (1.0 + wobble * math.sin(Om * t))

    def travel(t: float) -> float:  # m, its integral
        return V * t + V * wobble / Om * (1.0 - math.cos(Om * t))

    def w0(X: np.ndarray) -> np.ndarray:
        return amplitude * np.sin(np.pi * np.asarray(X) / L) ** 4

    cfg = varying_config(elements, dt, t_end, L=L, mass_matrix=mass_matrix, transfer=transfer)
    sim = Simulation(cfg)
    m = sim.model
    q0, v0 = np.zeros(m.ndof), np.zeros(m.ndof)
    for s in m.spans:  # the material at the rims' speed; w0 is symmetric about mid-span
        v0[s.dofs[0::2]] = speed(0.0)
        q0[s.dofs[1::2]] = w0(m.node_s0[s.nodes][1:-1] - m.node_s0[s.nodes][0])
    sim = Simulation(cfg, initial=(q0, v0))
    sim.prescribe("W1", speed=lambda t: speed(t) / RADIUS)  # rad/s: pays out into a
    sim.prescribe("W2", speed=lambda t: speed(t) / RADIUS)  # takes in from b
    sim.prescribe("M", speed=speed)
    length: dict[str, Callable[[float], float]] = {
        "a": lambda t: L + travel(t),
        "b": lambda t: L - travel(t),
    }
    exact = {s: VaryingLengthTransverse(c=c, b=length[s], w0=w0) for s in SPANS}
    fixed = {s: VaryingLengthTransverse(c=c, b=lambda t: L, w0=w0) for s in SPANS}
    errors = dict.fromkeys(SPANS, 0.0)
    fixed_errors = dict.fromkeys(SPANS, 0.0)
    every, done = max(1, steps // samples), 0
    while done < steps:
        sim.step(min(every, steps - done))
        done += min(every, steps - done)
        q, v = sim.dofs()
        body = L + travel(sim.t)  # M's position along x
        for s in SPANS:
            f = span_field(sim.model, s, q, v)  # x from the span's start (W1's tangent / M0)
            X = body - f["x"] if s == "a" else f["x"] - travel(sim.t)
            err = np.abs(f["w"] - exact[s].w(X, sim.t)).max() / amplitude
            errors[s] = max(errors[s], float(err))
            # the string of fixed length L, on [0, L] (span a's nodes beyond L held at L)
            off = np.abs(f["w"] - fixed[s].w(np.minimum(X, L), sim.t)).max() / amplitude
            fixed_errors[s] = max(fixed_errors[s], float(off))
    res = sim.result()
    D = res.data
    return VaryingRun(
        elements=int(elements),
        speed_ratio=float(speed_ratio),
        change=float(change),
        mass_matrix=mass_matrix,
        transfer=transfer,
        wobble=float(wobble),
        c=c,
        V=V,
        L=L,
        dt=dt,
        steps=steps,
        amplitude=amplitude,
        errors=errors,
        fixed_length_errors=fixed_errors,
        tension_range={
            s: (
                float(D[f"spans/{s}/tension_min"].min() - T0),
                float(D[f"spans/{s}/tension_max"].max() - T0),
            )
            for s in SPANS
        },
        lengths={s: float(D[f"spans/{s}/length"][-1]) for s in SPANS},
        remeshes=len(res.remesh),
    )


def varying_convergence(
    meshes: Sequence[int] = (16, 32, 64, 128), speed_ratio: float = 0.05, **kw
) -> tuple[list[VaryingRun], dict[str, float]]:
    """The runs over ``meshes`` and the fitted order of each span's error in h."""
    runs = [varying_spans(n, speed_ratio, **kw) for n in meshes]
    orders = {s: fitted_order([r.h for r in runs], [r.errors[s] for r in runs]) for s in SPANS}
    return runs, orders


def main(argv: Sequence[str] | None = None) -> int:
    """Print the convergence table of docs/verification.md, planar problem 9."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m studies.verification.planar_varying", description=__doc__.split("\n")[0]
    )
    p.add_argument("--speed", type=float, nargs="+", default=[0.02, 0.05, 0.1], help="V / c")
    p.add_argument("--change", type=float, nargs="+", default=[0.1, 0.15, 0.2],
                   help="length change per speed (fraction of L)")  # fmt: skip
    p.add_argument("--meshes", type=int, nargs="+", default=[16, 32, 64, 128])
    p.add_argument("--mass-matrix", default="lumped")
    p.add_argument("--wobble", type=float, default=0.0, help="eps of V (1 + eps sin)")
    p.add_argument("--transfer", default="cubic", help="mesh.transverse_transfer")
    a = p.parse_args(argv)
    if len(a.change) != len(a.speed):
        p.error("--change needs one value per --speed")
    for v, ch in zip(a.speed, a.change, strict=True):
        runs, orders = varying_convergence(
            a.meshes, v, change=ch, mass_matrix=a.mass_matrix, wobble=a.wobble, transfer=a.transfer
        )
        print(
            f"V/c = {v:g}, length change {ch:g} L, {a.mass_matrix} mass, {a.transfer} transfer,"
            f" wobble {a.wobble:g}"
        )
        for r in runs:
            dn = {s: f"[{lo:+.2e}, {hi:+.2e}]" for s, (lo, hi) in r.tension_range.items()}
            print(
                f"  N = {r.elements:4d}  steps {r.steps:5d}  extension (a) {r.errors['a']:.3e}"
                f"  retraction (b) {r.errors['b']:.3e}  N - T0 (N): a {dn['a']} b {dn['b']}"
                f"  remeshes {r.remeshes}"
            )
        fix = runs[-1].fixed_length_errors
        print(
            f"  order: extension {orders['a']:.3f}, retraction {orders['b']:.3f}; against the"
            f" fixed length at N = {runs[-1].elements}: {fix['a']:.3f}, {fix['b']:.3f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
