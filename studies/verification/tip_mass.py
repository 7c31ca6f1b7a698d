"""Problem 3, tip-mass bar released from pretension: the modal series against the code.

The tip displacement history of ``data/examples/tip_mass.toml`` after the tip force is
removed, against the modal series of the fixed-free bar with a tip mass
(:class:`studies.exact.axial.TipMassBar`), for each mesh; and the same FE system integrated
exactly in time (:func:`semi_discrete_tip`), which separates the spatial error from the
temporal one (problem 4 uses it too).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fem.config import Config
from studies.exact.axial import TipMassBar
from studies.verification.common import (
    NEWTON_TOL,
    TIP_MASS,
    fitted_order,
    load_config,
    replace_body,
    rms,
)

__all__ = [
    "tip_mass_bar",
    "tip_release_config",
    "semi_discrete_tip",
    "TipResult",
    "tip_release",
]


def tip_mass_bar(cfg: Config) -> TipMassBar:
    """The exact solution for a tip-mass config: its cable, its first span, its mass body."""
    c = cfg.cable
    return TipMassBar(
        E=c.youngs_modulus,
        rho=c.density,
        A=c.area,
        L=cfg.spans[0].length,
        m=next(b.mass for b in cfg.bodies if b.kind == "mass"),
    )


def tip_release_config(
    elements: int, dt: float, t_end: float, *, alpha: float = 0.0, mass_matrix: str | None = None
) -> Config:
    """``data/examples/tip_mass.toml`` released: the tip force holding T0 is set to 0."""
    extra = [] if mass_matrix is None else [f'mesh.mass_matrix="{mass_matrix}"']
    cfg = load_config(
        TIP_MASS,
        f"mesh.elements_per_span={elements}",
        f"solver.dt={float(dt)!r}",
        f"solver.t_end={float(t_end)!r}",
        f"solver.alpha={float(alpha)!r}",
        f"solver.newton_tol={float(NEWTON_TOL)!r}",
        "output.every=1",
        'output.fields="spans"',
        "output.energy_audit=false",
        *extra,
    )
    tip = next(b for b in cfg.bodies if b.kind == "mass")
    return replace_body(cfg, tip.name, force=0.0)


def semi_discrete_tip(cfg: Config, t: np.ndarray) -> np.ndarray:
    """Tip displacement (m) of the FE system integrated exactly in time.

    The system is linear (fixed ends, no viscosity): ``M q'' + K q = f``; with the
    M-orthonormal modes of (K, M), ``q(t) = q_s + sum_j phi_j (phi_j^T M (q0 - q_s))
    cos(w_j t)``.  Against the modal series this is the spatial error alone; against
    an HHT run, the temporal error alone.
    """
    import scipy.linalg as sla

    from fem.cable_model import CableModel

    model = CableModel(cfg)
    q0 = np.zeros(model.ndof)
    ev = model.evaluate(0.0, q0, q0)
    K, M = ev.K.toarray(), model.mass_matrix(q0).toarray()
    qs = np.linalg.solve(K, ev.f_ext - ev.f_int)
    lam, Phi = sla.eigh(K, M)
    amp = Phi.T @ (M @ (q0 - qs))
    tip = next(b for b in cfg.bodies if b.kind == "mass").name
    i = model.body_dof[tip]["x"]
    return qs[i] + np.cos(np.outer(t, np.sqrt(lam))) @ (Phi[i] * amp)


@dataclass
class TipResult:
    meshes: np.ndarray  # (K,) elements, HHT runs
    modal_meshes: np.ndarray  # (J,) elements, semi-discrete solutions
    dt: float  # s
    static: float  # m, |T0 L / EA|, the error scale
    time: np.ndarray  # (n,) s
    exact: np.ndarray  # (n,) m, modal series
    ours: np.ndarray  # (K, n) m, HHT runs
    error: np.ndarray  # (K,) rms_t |u - u_series| / static
    error_max: np.ndarray  # (K,) max_t |u - u_series| / static
    error_semi: np.ndarray  # (J,) rms error of the semi-discrete solutions (space only)
    checks: dict[str, float]
    mass_matrix: str

    @property
    def order(self) -> float:
        return fitted_order(1.0 / self.meshes, self.error)

    @property
    def order_semi(self) -> float:
        return fitted_order(1.0 / self.modal_meshes, self.error_semi)


def tip_release(
    meshes: Sequence[int],
    modal_meshes: Sequence[int],
    *,
    dt: float = 2.5e-5,
    t_end: float = 0.1,
    mass_matrix: str = "lumped",
    tick: Callable[[], None] | None = None,
) -> TipResult:
    """Tip displacement after release against the modal series, for each mesh.

    The error measure is the rms over the time window, relative to ``T0 L / EA``.  The
    maximum over time is recorded too but converges as ``h^2 log N`` (mode n's phase
    error ~ n^3 h^2 times its amplitude ~ n^-4: the coherent sum over n grows like
    log N), which blurs the observed order; the rms sums squares and has no log.
    """
    from studies.run import run as run_one

    cfg0 = tip_release_config(meshes[0], dt, t_end, mass_matrix=mass_matrix)
    bar = tip_mass_bar(cfg0)
    T0 = cfg0.cable.pretension
    static = T0 * bar.L / (bar.E * bar.A)
    ours, time = [], None
    for n in meshes:
        res = run_one(tip_release_config(n, dt, t_end, mass_matrix=mass_matrix))
        time = res.time
        ours.append(res.data["tip/position"])
        if tick is not None:
            tick()
    exact = bar.tip_step_response(time, -T0)
    err = [rms(u - exact) / static for u in ours]
    err_max = [np.abs(u - exact).max() / static for u in ours]
    err_semi = []
    for n in modal_meshes:
        u = semi_discrete_tip(tip_release_config(n, dt, t_end, mass_matrix=mass_matrix), time)
        err_semi.append(rms(u - exact) / static)
    return TipResult(
        np.asarray(meshes),
        np.asarray(modal_meshes),
        dt,
        static,
        time,
        exact,
        np.array(ours),
        np.array(err),
        np.array(err_max),
        np.array(err_semi),
        bar.self_check(),
        mass_matrix,
    )
