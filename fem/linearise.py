"""Linearisation of a model with its drive: M, C, K at a state, the controller appended.

About a state (q, v) the model's equations ``M a + f_int - f_ext = 0`` become
``M dv' + C dv + K dq = b u`` (K, C: the model's own tangents; b: unit torque on the
driven wheel), the measured speed is ``y = c^T v`` and the controller of ``[drive]``
(continuous, without limits) is ``xc' = Ac xc + Bc y``, ``u = Cc xc + Dc y``.  The closed
loop in ``x = (dq, dv, xc)`` (docs/theory.md, section 6.4)::

    x' = A x,   A = [[0, I, 0], [-M^-1 K, -M^-1 (C - b Dc c^T), M^-1 b Cc], [0, Bc c^T, Ac]]

:meth:`Linearisation.sampled_eigenvalues` gives the eigenvalues of the loop as it runs:
the plant discretised exactly over a sample period with the torque held (zero-order
hold), the controller's difference equations of :func:`fem.drive.sample`, and
``lambda = log(mu) / Ts``.  A loop without integral action on the wheel keeps the rigid
rotation as a zero eigenvalue.

:func:`cruise_linearisation` linearises at the vehicle's cruise position in steady rigid
motion at the cruise speed (drag linearised there); :func:`shaping_modes` ranks the
loop's modes by the vibration the unshaped ramp leaves in the vehicle's speed, which is
how a shaper's modes are chosen by default.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fem.config import SHAPER_KEYS, Config, Drive, reference_travel, shaper_frequency_error

__all__ = [
    "Linearisation",
    "Mode",
    "linearise",
    "rigid_velocity",
    "cruise_config",
    "cruise_linearisation",
    "shaping_modes",
    "modal_residuals",
    "critical_gain",
]


@dataclass(frozen=True)
class Mode:
    """An oscillatory eigenvalue pair: undamped frequency |lambda| / 2 pi (Hz), damping
    ratio -Re(lambda) / |lambda|, the eigenvalue with Im > 0."""

    frequency: float
    damping: float
    eigenvalue: complex


def _modes(lam: np.ndarray, min_frequency: float = 1e-3) -> list[Mode]:
    out = []
    for lv in lam:
        if lv.imag > 2 * np.pi * min_frequency:
            w = abs(lv)
            out.append(Mode(float(w / (2 * np.pi)), float(-lv.real / w), complex(lv)))
    return sorted(out, key=lambda m: m.frequency)


@dataclass(frozen=True)
class Linearisation:
    """The model and its controller linearised at one state (dense arrays, SI units).

    Attributes
    ----------
    M, C, K : ndarray (n, n)
        Mass, damping and stiffness of the model at (q, v).
    b : ndarray (n,)
        Generalised force of a unit torque on the driven wheel.
    c : ndarray (n,)
        The measured speed ``y = c^T v`` (m/s); ``c_vehicle`` the vehicle's (zeros if none).
    Ac, Bc, Cc, Dc : ndarray
        The controller (:meth:`fem.drive.Drive.controller_matrices`); empty without one.
    gains : (kp, ki, kd, Tf)
        The controller's gains, for :meth:`with_gains` and the sampled loop.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    b: np.ndarray
    c: np.ndarray
    c_vehicle: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    controller: str
    gains: tuple[float, float, float, float]
    dof_names: tuple[str, ...]

    @property
    def n(self) -> int:
        return self.M.shape[0]

    @property
    def state_names(self) -> list[str]:
        nc = self.Ac.shape[0]
        names = [f"q:{d}" for d in self.dof_names] + [f"v:{d}" for d in self.dof_names]
        return names + (["integrator", "filter"][:nc])

    def plant(self) -> tuple[np.ndarray, np.ndarray]:
        """Open loop ``x' = Ap x + Bp u`` in x = (dq, dv): (Ap, Bp)."""
        n = self.n
        Minv_K = np.linalg.solve(self.M, self.K)
        Minv_C = np.linalg.solve(self.M, self.C)
        Ap = np.zeros((2 * n, 2 * n))
        Ap[:n, n:] = np.eye(n)
        Ap[n:, :n] = -Minv_K
        Ap[n:, n:] = -Minv_C
        Bp = np.zeros(2 * n)
        Bp[n:] = np.linalg.solve(self.M, self.b)
        return Ap, Bp

    @property
    def A(self) -> np.ndarray:
        """The closed-loop state matrix (continuous controller, no limits)."""
        n, nc = self.n, self.Ac.shape[0]
        Ap, Bp = self.plant()
        Cy = np.concatenate([np.zeros(n), self.c])  # y = Cy x_p
        A = np.zeros((2 * n + nc, 2 * n + nc))
        A[: 2 * n, : 2 * n] = Ap + float(self.Dc[0, 0]) * np.outer(Bp, Cy)
        if nc:
            A[: 2 * n, 2 * n :] = np.outer(Bp, self.Cc[0])
            A[2 * n :, : 2 * n] = np.outer(self.Bc[:, 0], Cy)
            A[2 * n :, 2 * n :] = self.Ac
        return A

    def reference_inputs(self) -> np.ndarray:
        """Input matrix (2n + nc, 2) of the feed-forward torque and the reference speed."""
        n, nc = self.n, self.Ac.shape[0]
        _, Bp = self.plant()
        B = np.zeros((2 * n + nc, 2))
        B[: 2 * n, 0] = Bp
        if nc:
            kp = self.gains[0]
            B[: 2 * n, 1] = kp * Bp  # u = kp (r - y) + ...
            B[2 * n, 1] = 1.0  # z' = r - y
        return B

    def eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues (1/s), continuous controller."""
        return np.linalg.eigvals(self.A)

    def modes(self) -> list[Mode]:
        """Oscillatory closed-loop modes, by frequency."""
        return _modes(self.eigenvalues())

    def sampled_matrix(self, Ts: float) -> np.ndarray:
        """The loop as it runs over one sample period Ts: ``X_{k+1} = Phi X_k`` with
        ``X = (dq, dv, z, w_prev)`` (PI: no w), the plant exact under the held torque."""
        from scipy.linalg import expm

        n = self.n
        Ap, Bp = self.plant()
        m = 2 * n
        aug = np.zeros((m + 1, m + 1))
        aug[:m, :m] = Ap
        aug[:m, m] = Bp
        E = expm(aug * Ts)
        Phi_p, Gam = E[:m, :m], E[:m, m]
        Cy = np.concatenate([np.zeros(n), self.c])
        kp, ki, kd, Tf = self.gains
        if self.controller == "none":
            return Phi_p
        nc = 1 if self.controller == "pi" else 2
        # u_k = -kp y_k + ki z_k - kd (y_k - w_{k-1}) / (Tf + Ts)
        ku = np.zeros(m + nc)
        ku[:m] = -(kp + (kd / (Tf + Ts) if nc == 2 else 0.0)) * Cy
        ku[m] = ki
        if nc == 2:
            ku[m + 1] = kd / (Tf + Ts)
        P = np.zeros((m + nc, m + nc))
        P[:m, :] = np.outer(Gam, ku)
        P[:m, :m] += Phi_p
        P[m, :m] = -Ts * Cy  # z_{k+1} = z_k + Ts (r - y_k)
        P[m, m] = 1.0
        if nc == 2:  # w_k = (Tf w_{k-1} + Ts y_k) / (Tf + Ts)
            P[m + 1, :m] = Ts / (Tf + Ts) * Cy
            P[m + 1, m + 1] = Tf / (Tf + Ts)
        return P

    def sampled_eigenvalues(self, Ts: float) -> np.ndarray:
        """Eigenvalues ``log(mu) / Ts`` (1/s) of :meth:`sampled_matrix`."""
        mu = np.linalg.eigvals(self.sampled_matrix(Ts)).astype(complex)
        return np.log(mu) / Ts

    def with_gains(self, kp: float, ki: float, kd: float | None = None) -> Linearisation:
        """The same plant with other controller gains (PI unless kd > 0 or already PID)."""
        Tf = self.gains[3]
        kd = 0.0 if kd is None else kd
        ctrl = "pid" if (kd > 0.0 or self.controller == "pid") else "pi"
        Ac, Bc, Cc, Dc = _controller(ctrl, kp, ki, kd, Tf)
        return dataclasses.replace(
            self, Ac=Ac, Bc=Bc, Cc=Cc, Dc=Dc, controller=ctrl, gains=(kp, ki, kd, Tf)
        )


def _controller(kind: str, kp: float, ki: float, kd: float, Tf: float):
    if kind == "none":
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
    if kind == "pi":
        return np.zeros((1, 1)), np.array([[-1.0]]), np.array([[ki]]), np.array([[-kp]])
    return (
        np.array([[0.0, 0.0], [0.0, -1.0 / Tf]]),
        np.array([[-1.0], [1.0 / Tf]]),
        np.array([[ki, kd / Tf]]),
        np.array([[-kp - kd / Tf]]),
    )


def _rest(model) -> np.ndarray:
    """The model's initial displacements (zero for the axial models, the static sag of
    the planar one)."""
    if hasattr(model, "evaluate_all"):
        return model.initial_state()[0]
    return np.zeros(model.ndof)


def _matrices(model, t: float, q: np.ndarray, v: np.ndarray):
    """Dense K, C, M of a model at (t, q, v): ``evaluate`` and ``mass_matrix`` (the axial
    models), or ``evaluate_all`` (the planar one)."""
    if hasattr(model, "evaluate_all"):
        _, _, _, K, C, M = model.evaluate_all(t, q, v)
        return K.toarray(), C.toarray(), M.toarray()
    ev = model.evaluate(t, q, v)
    return ev.K.toarray(), ev.C.toarray(), model.mass_matrix(q).toarray()


def linearise(model, q: np.ndarray | None = None, v: np.ndarray | None = None, t: float = 0.0):
    """:class:`Linearisation` of ``model`` (with its ``drive``) at (t, q, v); rest by default.

    The feed-forward torque depends on t alone and the held torque on nothing in the
    state, so K and C are those of the plant.
    """
    n = model.ndof
    q = _rest(model) if q is None else np.asarray(q, float)
    v = np.zeros(n) if v is None else np.asarray(v, float)
    K, C, M = _matrices(model, t, q, v)
    d = model.drive
    b = np.zeros(n)
    if d.input_dof >= 0:
        b[d.input_dof] = 1.0
    c = np.zeros(n)
    c[d.meas_dof] = d.meas_gain
    cv = np.zeros(n)
    if d.vehicle is not None:
        cv[d.vehicle[0]] = d.vehicle[1]
    spec = d.spec
    Ac, Bc, Cc, Dc = d.controller_matrices()
    return Linearisation(
        M, C, K, b, c, cv, Ac, Bc, Cc, Dc, spec.controller,
        (spec.kp, spec.ki, spec.kd, spec.derivative_filter), tuple(model.dof_names),
    )  # fmt: skip


def rigid_velocity(model, speed: float, q: np.ndarray | None = None) -> np.ndarray:
    """Velocities of the rigid rotation of the loop (the null vector of K) at which the
    vehicle (or, without one, the driven wheel's surface) moves at ``speed``; zeros if
    K has no null vector (a system held in place)."""
    n = model.ndof
    q = _rest(model) if q is None else q
    K = _matrices(model, 0.0, q, np.zeros(n))[0]
    # a DOF the model eliminates at rest (the lumped friction wheel's held slip: its row and
    # column of K are zero) is a null vector of K of its own, not a motion of the loop
    held = list(getattr(model, "held_dofs", ()))
    keep = np.setdiff1d(np.arange(n), held)
    U, s, Vt = np.linalg.svd(K if not held else K[np.ix_(keep, keep)])
    if s[-1] > 1e-10 * s[0]:
        return np.zeros(n)
    phi = Vt[-1]
    if held:
        phi = np.zeros(n)
        phi[keep] = Vt[-1]
    d = model.drive
    ref = d.vehicle if d.vehicle is not None else d.wheel
    g = ref[1] * phi[ref[0]]
    if g == 0.0:
        return np.zeros(n)
    return phi * (speed / g)


def cruise_config(cfg: Config) -> Config:
    """``cfg`` with the vehicle where it is halfway through the cruise (towing loop: its
    start moved by the reference travel to then, and its run cut to the ramp; a custom
    system is unchanged) and the shaper off (what the shaper is tuned on).

    The shaper is turned off with all its keys at their defaults (``SHAPER_KEYS``): with
    ``shaper_modes = 3`` or an EI tolerance kept, the derived config was refused (the
    README's three-mode ZV command failed so on every model).
    """
    off = Drive()
    changes = {f"drive.{k}": getattr(off, k) for k in SHAPER_KEYS}
    if cfg.system.kind == "towing_loop":
        ld = cfg.load
        x_mid = ld.speed * (0.5 * ld.ramp_time + 0.5 * ld.hold_time)
        s0 = cfg.tank.vehicle_start + x_mid
        # the model is linearised there, not run: its run is cut to the ramp the modes are
        # ranked over (modal_residuals), whose travel from s0, V tr / 2, ends short of the
        # whole profile's from the start (fem.config checks that one against W1)
        dt = cfg.solver.dt
        t_end = cfg.solver.t_end
        if ld.speed > 0.0:
            t_end = min(t_end, dt * math.floor(ld.ramp_time / dt + 1e-9))
        end = s0 + reference_travel(t_end, ld.speed, ld.ramp_time, ld.hold_time)
        limit = cfg.tank.length - cfg.towing_wheel.radius
        if ld.torque == "none":  # nothing drives the vehicle: the tank's own bound
            end, limit = s0, cfg.tank.length * (1.0 - 1e-12)
        if not end <= limit:
            raise ValueError(
                f"the cruise position {s0:.4g} m (tank.vehicle_start + {x_mid:.4g} m of "
                f"travel), where the loop is linearised (a shaper's modes, the control "
                f"study), is too close to W1: a "
                f"ramp from there ends at {end:.4g} m, past tank.length - towing_wheel.radius "
                f"= {limit:.4g} m; give drive.shaper_frequency, or lengthen the tank"
            )
        changes["tank.vehicle_start"] = s0
        changes["solver.t_end"] = t_end
        sch = cfg.drive.schedule
        if sch.active:
            # linearised at s0: the schedule's gains there, fixed (a schedule would have to
            # cover the cut run's travel from s0, which may lie past the cruise's end)
            x = (sch.position, s0)
            changes["drive.schedule"] = {"position": [], "kp": [], "ki": [], "kd": []}
            changes["drive.kp"] = float(np.interp(x[1], x[0], sch.kp))
            changes["drive.ki"] = float(np.interp(x[1], x[0], sch.ki))
            if sch.kd:
                changes["drive.kd"] = float(np.interp(x[1], x[0], sch.kd))
    return cfg.with_(changes)


def cruise_linearisation(cfg: Config, build: Callable[[Config], object]):
    """The loop linearised at its cruise position in steady motion at ``load.speed``:
    (model, linearisation, v).  ``build`` makes a model from a config."""
    model = build(cruise_config(cfg))
    v = rigid_velocity(model, cfg.load.speed)
    return model, linearise(model, None, v), v


def modal_residuals(lin: Linearisation, drive, t_end: float, n: int = 4001) -> list[tuple]:
    """Each oscillatory mode's vibration left in the vehicle's speed at ``t_end`` by the
    drive's reference (feed-forward torque and reference speed, ``w(t)``) over [0, t_end],
    for the linear loop: ``[(Mode, amplitude m/s), ...]`` by decreasing amplitude.

    The feed-forward torque is that of the linear plant, ``r (M_eff a_ref + 2 c_d V v_ref)``
    (drag linearised at the cruise speed V, as in the plant), so that it drives the rigid
    rotation exactly as the nonlinear one does the nonlinear loop and excites no
    controller mode by a mismatch of the two drag laws.  Mode j's coordinate obeys
    ``eta' = lambda eta + g w`` (``g = psi_j B``, psi_j the left eigenvector).  Its departure
    from the quasi-static ``-g w / lambda`` is what vibrates once w stops changing,
    ``xi(t_end) = int exp(lambda (t_end - s)) g w'(s) / lambda ds`` from rest (so the
    offset of w from the linearisation state does not count); its oscillation in the
    vehicle speed has amplitude ``2 |c_vehicle phi_j xi|``.
    """
    A = lin.A
    lam, Phi = np.linalg.eig(A)
    Psi = np.linalg.inv(Phi)
    B = lin.reference_inputs()
    ts = np.linspace(0.0, t_end, n)
    w = np.array([drive.linear_feedforward(s) for s in ts])  # (n, 2)
    dw = np.gradient(w, ts, axis=0)
    g = Psi @ B @ dw.T  # (modes, n)
    nn = lin.n
    cvel = np.concatenate([np.zeros(nn), lin.c_vehicle, np.zeros(A.shape[0] - 2 * nn)])
    out = []
    for j, lv in enumerate(lam):
        if not lv.imag > 2 * np.pi * 1e-3:
            continue
        xi = np.trapezoid(np.exp(lv * (t_end - ts)) * g[j], ts) / lv
        amp = 2.0 * abs(cvel @ Phi[:, j] * xi)
        w0 = abs(lv)
        out.append((Mode(float(w0 / (2 * np.pi)), float(-lv.real / w0), complex(lv)), float(amp)))
    return sorted(out, key=lambda x: -x[1])


def shaping_modes(
    cfg: Config, build: Callable[[Config], object], n: int, max_damping: float = 0.7
) -> list[tuple]:
    """The n modes (frequency Hz, damping ratio) a shaper covers by default: those with
    the largest vibration left in the vehicle's speed at the end of the unshaped ramp
    (:func:`modal_residuals` at the cruise linearisation, closed loop if a controller).

    Modes damped beyond ``max_damping`` (1/sqrt 2 has no resonance; at 0.9 a transient
    overshoots by 0.15 %) do not ripple and are not shaped: a shaper for them would be
    long and do nothing.
    """
    model, lin, _ = cruise_linearisation(cfg, build)
    res = [
        r for r in modal_residuals(lin, model.drive, cfg.load.ramp_time)
        if r[0].damping <= max_damping
    ]  # fmt: skip
    if len(res) < n:
        raise ValueError(
            f"drive.shaper_modes = {n}: the loop has only {len(res)} oscillatory modes "
            f"damped less than {max_damping:g}"
        )
    out = [(float(m.frequency), float(m.damping)) for m, _ in res[:n]]
    for i, (f, z) in enumerate(out):
        why = shaper_frequency_error(cfg, f, z)
        if why is not None:  # shaping it would do nothing: say so, as for a listed one
            raise ValueError(
                f"drive.shaper_modes = {n}: mode {i + 1} of the eigen-analysis must be {why}; "
                "shape fewer modes or lower the step"
            )
    return out


def critical_gain(
    lin: Linearisation,
    ratio: float = 0.0,
    *,
    kp_min: float = 1.0,
    kp_max: float = 1e6,
    sampled: float | None = None,
    floor: float = 1e-6,
    rtol: float = 1e-12,
) -> tuple[float, Mode | None]:
    """The smallest kp in [kp_min, kp_max] (ki = ratio kp) at which a closed-loop eigenvalue
    crosses into the right half plane: a scan on a geometric grid, then bisection on the
    largest real part; eigenvalues with |lambda| < ``floor`` (the rigid rotation's zero and
    the integrator's near-zero pair at small gains) are left out.  Returns (kp, the mode
    that crosses), or (inf, None) if the loop is stable over the range.  ``sampled``: the
    sampled loop of that period instead of the continuous one.  ``rtol``: the bisection
    stops when the bracket is narrower than ``rtol`` kp (a scan along the travel needs
    no more than 1e-6: a position's kp is not known to better than the model).
    """

    def growth(kp: float) -> tuple[float, complex]:
        L = lin.with_gains(kp, ratio * kp)
        lam = L.sampled_eigenvalues(sampled) if sampled else L.eigenvalues()
        lam = lam[np.abs(lam) > floor]
        i = int(np.argmax(lam.real))
        return float(lam[i].real), complex(lam[i])

    grid = np.geomspace(kp_min, kp_max, 61)
    lo = hi = None
    prev = grid[0]
    for kp in grid:
        if growth(kp)[0] > 0.0:
            lo, hi = prev, kp
            break
        prev = kp
    if hi is None:
        return float("inf"), None
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if growth(mid)[0] > 0.0:
            hi = mid
        else:
            lo = mid
        if hi - lo < rtol * hi:
            break
    lv = growth(hi)[1]
    w = abs(lv)
    return float(0.5 * (lo + hi)), Mode(float(w / (2 * np.pi)), float(-lv.real / w), lv)
