"""Static equilibrium of the planar cable and small vibrations about it.

:func:`static_equilibrium` solves ``f_int(q) = f_ext(q)`` at rest (pretension, gravity,
buoyancy, tensioner forces) by Newton's method from the straight cable, with some DOFs
held at given values; :func:`natural_modes` solves the generalised eigenproblem of the
tangent stiffness and the mass matrix about a state.  docs/theory.md, section 5.7.

The loop's rigid rotation (every wheel and all the cable turning together) strains
nothing: the static tangent is singular along it.  The default ``hold`` removes it:
the towing loop's vehicle is held at its start position (the wheels stay free, so
the tension is continuous over each wheel, as it is at rest without torque; the
reaction on the vehicle is reported and is tiny); a custom system holds its pulleys'
angles.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

__all__ = ["SpanStatic", "StaticState", "default_hold", "static_equilibrium", "natural_modes"]


@dataclass(frozen=True, slots=True)
class SpanStatic:
    """A span at static equilibrium."""

    name: str
    sag: float  # m, largest distance from the chord (+ toward gravity)
    tension_start: float  # N
    tension_end: float  # N
    tension: np.ndarray  # (N,) element tensions, N
    angle_start: float  # rad, from the span axis toward its normal
    angle_end: float  # rad
    x: np.ndarray  # (N + 1,) node positions, m (x along the tank, y up)
    y: np.ndarray
    S: np.ndarray  # (N + 1,) reference coordinates, m


@dataclass(frozen=True, slots=True)
class StaticState:
    """Result of :func:`static_equilibrium`."""

    q: np.ndarray  # (ndof,) generalised coordinates
    iterations: int
    residual: float  # max |f_int - f_ext| over the free DOFs / force scale
    reactions: dict[str, float]  # force (N) or torque (N m) the support applies, per held DOF
    spans: dict[str, SpanStatic]


def default_hold(model) -> tuple[str, ...]:
    """DOFs held by default (see the module docstring)."""
    if model.cfg.system.kind == "towing_loop":
        return ("vehicle.x",)
    return tuple(n for n in model.dof_names[: model.n_body] if n.endswith(".theta"))


def _residual(model, q):
    n = model.ndof
    z = np.zeros(n)
    f_int, f_ext, Ma = np.zeros(n), np.zeros(n), np.zeros(n)
    K, C, M = np.zeros(model.nnz), np.zeros(model.nnz), np.zeros(model.nnz)
    # the model's own evaluate kernel: the forces at t = 0 (harmonic body forces included)
    code = model.kernels[0](model.data, 0.0, q, z, z, f_int, f_ext, Ma, K, C, M, True)
    return code, f_int, f_ext, K


def static_equilibrium(
    model,
    hold: Sequence[str] | None = None,
    values: Mapping[str, float] | None = None,
    *,
    q0: np.ndarray | None = None,
    tol: float = 1e-12,
    max_iterations: int = 100,
) -> StaticState:
    """Newton solve of the static state of a :class:`fem.planar_model.PlanarModel`.

    Parameters
    ----------
    model : PlanarModel
    hold : sequence of DOF names, optional
        DOFs kept at ``values`` (default 0); default :func:`default_hold`.
    values : mapping, optional
        Prescribed values of held DOFs (m or rad).
    q0 : ndarray, optional
        Starting point; default the straight cable (q = 0, held DOFs at their values).
    tol : float
        Convergence when max |f_int - f_ext| over the free DOFs <= tol * scale, scale
        the largest force in either vector (the tension).

    Returns
    -------
    StaticState

    Raises
    ------
    ValueError
        If a held name is not a DOF, if an iterate leaves the model's domain and no
        shorter step helps, or if Newton does not converge.
    """
    hold = default_hold(model) if hold is None else tuple(hold)
    values = dict(values or {})
    index = {n: i for i, n in enumerate(model.dof_names)}
    for name in (*hold, *values):
        if name not in index:
            raise ValueError(f"hold = {name!r}: not a DOF; DOFs are {list(model.dof_names)}")
    held = np.array(sorted(index[h] for h in hold), dtype=np.int64)
    free = np.setdiff1d(np.arange(model.ndof), held)
    q = np.zeros(model.ndof) if q0 is None else np.array(q0, dtype=float)
    for name, val in values.items():
        q[index[name]] = val
    newton = _Newton(model, free, tol, max_iterations)
    mesh = model.data.node_s0.copy()  # what the remeshes change
    try:
        q, _, res, r = newton.solve(q.copy())
    except _Failed as direct:
        model.data.node_s0[:] = mesh
        q, _, res, r = _continuation(model, newton, q, direct)
    reactions = {model.dof_names[i]: float(r[i]) for i in held}  # R = f_int - f_ext
    return StaticState(q, newton.iterations, res, reactions, _span_results(model, q))


class _Failed(ValueError):
    """A Newton solve that did not reach the static state (the message says why)."""


class _Newton:
    """Newton's method on the free DOFs, with the spans remeshed between iterates."""

    def __init__(self, model, free: np.ndarray, tol: float, max_iterations: int) -> None:
        self.model, self.free, self.tol, self.max_iterations = model, free, tol, max_iterations
        self.remeshes = 0
        self.iterations = 0  # over every solve (the continuation's stages)

    def norm(self, f_int: np.ndarray, f_ext: np.ndarray) -> tuple[float, np.ndarray]:
        r = f_int - f_ext
        scale = max(np.abs(f_int).max(), np.abs(f_ext).max(), 1.0)
        return float(np.abs(r[self.free]).max()) / scale, r

    def remesh(self, q: np.ndarray) -> bool:
        """Remesh, in place, every span whose wheel-side element left the band: at rest
        material flows over the free wheels as the spans sag (9.7 mm over W2 at 500 N),
        more than a short span's end element holds on a fine mesh (span b, 1 m, has
        7.8 mm elements at 128 per span).  True if a span was remeshed."""
        from fem import planar_kernels as pk

        z = np.zeros(self.model.ndof)
        events = np.zeros((len(self.model.spans), 10))
        n = pk.remesh_spans(self.model.data, q, z, z.copy(), events, 0, 0)
        self.remeshes += n
        return n > 0

    def solve(self, q: np.ndarray):
        """(q, iterations, residual, f_int - f_ext) at the static state from q."""
        model, free, tol = self.model, self.free, self.tol
        code, f_int, f_ext, K = _residual(model, q)
        if code:
            raise _Failed("the starting state is outside the model's domain")
        res, r = self.norm(f_int, f_ext)
        it = 0
        prev = np.inf
        # converged at tol, or at the round-off floor: the residual stops falling (rate
        # worse than 1/2) once it is below sqrt(tol) (it grows with the number of nodes)
        while res > tol and not (res > 0.5 * prev and res < np.sqrt(tol)):
            if it >= self.max_iterations:
                raise _Failed(
                    f"Newton did not converge in {self.max_iterations} iterations "
                    f"(residual {res:.3g} of the force scale)"
                )
            it += 1
            self.iterations += 1
            Kff = model.csc(K)[free][:, free]
            with warnings.catch_warnings():  # a singular tangent is reported below
                warnings.simplefilter("ignore", spla.MatrixRankWarning)
                dq = spla.spsolve(Kff.tocsc(), -r[free])
            if not np.isfinite(dq).all():
                raise _Failed("the static tangent is singular (a span without tension?)")
            # full Newton steps (the residual may grow on the first one: the sag's stretch
            # is second order in the step); shorter ones only to stay in the domain
            step = 1.0
            for _ in range(40):
                trial = q.copy()
                trial[free] += step * dq
                code, fi, fe, Kt = _residual(model, trial)
                if code == 0 and np.isfinite(fi).all():
                    break
                step *= 0.5
            else:
                raise _Failed("every step along the Newton direction leaves the domain")
            prev = res
            if self.remesh(trial):  # a new mesh: its residual, and Newton goes on from it
                code, fi, fe, Kt = _residual(model, trial)
                if code or not np.isfinite(fi).all():
                    raise _Failed("a remeshed span left the domain")
                prev = np.inf
            q, f_int, f_ext, K = trial, fi, fe, Kt
            res, r = self.norm(f_int, f_ext)
        return q, it, res, r


def _continuation(model, newton: _Newton, q_start: np.ndarray, direct: _Failed):
    """The static state reached by raising the weights (gravity and buoyancy) from zero
    in steps, each solved from the last: for slack spans whose sag the first Newton step
    from the straight cable overshoots (a 4 m sag at 100 N on the rig throws the end
    element at a wheel to zero length).  The step grows by 1.5 after a success and
    halves after a failure, down to 1/1024 of the weights."""
    weights = [a for a in (model.data.span_wnet, model.data.f_grav) if np.any(a != 0.0)]
    if not weights:
        raise ValueError(f"static_equilibrium: {direct}") from None
    full = [a.copy() for a in weights]
    q, lam, dlam = q_start.copy(), 0.0, 0.25
    sol = None
    try:
        while lam < 1.0:
            target = min(1.0, lam + dlam)
            for a, a1 in zip(weights, full, strict=True):
                a[:] = target * a1
            mesh = model.data.node_s0.copy()
            try:
                sol = newton.solve(q.copy())
            except _Failed:
                model.data.node_s0[:] = mesh  # q is the last state's, on its mesh
                dlam *= 0.5
                if dlam < 1.0 / 1024:
                    raise ValueError(
                        f"static_equilibrium: {direct} from the straight cable, and raising "
                        f"the weights in steps stopped at {lam:.1%} of them: the spans may be "
                        "too slack to carry their weight (a higher cable.pretension, or a "
                        "coarser mesh at the wheels, mesh.element_length)"
                    ) from None
                continue
            q, lam, dlam = sol[0], target, 1.5 * dlam
    finally:
        for a, a1 in zip(weights, full, strict=True):
            a[:] = a1  # the model's own weights again, bit for bit
    return sol


def _span_results(model, q) -> dict[str, SpanStatic]:
    z = np.zeros(model.ndof)
    rec = model.record_dict(0.0, q, z, z)
    nod = model.nodal(q)
    out = {}
    for s in model.spans:
        from fem import planar_kernels as pk

        N = len(s.elems)
        tens = np.empty(N)
        for k, e in enumerate(s.elems):
            i, j = model.elem[e]
            h = nod["S"][j] - nod["S"][i]
            _, l, eps, _ = pk.chord(
                h, 0.0, nod["u"][j] - nod["u"][i], 0.0, nod["w"][j] - nod["w"][i], 0.0
            )
            tens[k], _ = pk.tension(eps, 0.0, model.EA, model.etaA, model.T0, model.slack)
        p = f"spans/{s.name}/"
        out[s.name] = SpanStatic(
            s.name,
            rec[p + "sag"],
            rec[p + "tension_start"],
            rec[p + "tension_end"],
            tens,
            rec[p + "angle_start"],
            rec[p + "angle_end"],
            nod["x"][s.nodes].copy(),
            nod["y"][s.nodes].copy(),
            nod["S"][s.nodes].copy(),
        )
    return out


def natural_modes(
    model,
    q: np.ndarray,
    k: int = 6,
    hold: Sequence[str] = (),
    sigma: float = -1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``k`` undamped modes about the state q (at rest): K phi = omega^2 M phi.

    K is the tangent stiffness (material + geometric) at q, M the mass matrix; DOFs in
    ``hold`` are fixed.  Shift-invert Lanczos about ``sigma`` (rad^2/s^2; below zero so
    that a rigid mode does not make the shifted matrix singular) resolves the low modes
    to round-off whatever the ratio of axial to transverse stiffness.

    Returns
    -------
    freq : ndarray (k,)
        Frequencies, Hz (sorted; a rigid mode shows as ~0).
    shapes : ndarray (ndof, k)
        Mass-normalised mode shapes, zero on held DOFs.
    """
    index = {n: i for i, n in enumerate(model.dof_names)}
    held = [index[h] for h in hold]
    free = np.setdiff1d(np.arange(model.ndof), held)
    _, _, _, K, _, M = model.evaluate_all(0.0, q, np.zeros(model.ndof))
    Kf = K[free][:, free].tocsc()
    Mf = M[free][:, free].tocsc()
    kk = min(k, len(free) - 2)
    lam, vec = spla.eigsh(Kf, k=kk, M=Mf, sigma=sigma, which="LM")
    order = np.argsort(lam)
    lam, vec = lam[order], vec[:, order]
    shapes = np.zeros((model.ndof, kk))
    shapes[free] = vec
    return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi), shapes
