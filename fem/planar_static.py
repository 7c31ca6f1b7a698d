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

    def norm(f_int, f_ext):
        r = f_int - f_ext
        scale = max(np.abs(f_int).max(), np.abs(f_ext).max(), 1.0)
        return float(np.abs(r[free]).max()) / scale, r

    code, f_int, f_ext, K = _residual(model, q)
    if code:
        raise ValueError("static_equilibrium: the starting state is outside the model's domain")
    res, r = norm(f_int, f_ext)
    it = 0
    prev = np.inf
    # converged at tol, or at the round-off floor: the residual stops falling (rate
    # worse than 1/2) once it is below sqrt(tol) (it grows with the number of nodes)
    while res > tol and not (res > 0.5 * prev and res < np.sqrt(tol)):
        if it >= max_iterations:
            raise ValueError(
                f"static_equilibrium: Newton did not converge in {max_iterations} iterations "
                f"(residual {res:.3g} of the force scale)"
            )
        it += 1
        Kff = model.csc(K)[free][:, free]
        dq = spla.spsolve(Kff.tocsc(), -r[free])
        # full Newton steps (the residual may grow on the first one: the sag's stretch
        # is second order in the step); shorter ones only to stay in the domain
        step = 1.0
        for _ in range(40):
            trial = q.copy()
            trial[free] += step * dq
            code, fi, fe, Kt = _residual(model, trial)
            if code == 0 and np.isfinite(fi).all():
                res_t, r_t = norm(fi, fe)
                break
            step *= 0.5
        else:
            raise ValueError(
                "static_equilibrium: every step along the Newton direction leaves the domain"
            )
        prev = res
        q, f_int, f_ext, K, res, r = trial, fi, fe, Kt, res_t, r_t
    reactions = {model.dof_names[i]: float(r[i]) for i in held}  # R = f_int - f_ext
    return StaticState(q, it, res, reactions, _span_results(model, q))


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
