"""A Python prototype of the time loop for the planar kernels (tests and measurements only).

The project's time loop (solvers/, issue 8) will run these kernels; until it does, this
module steps a :class:`fem.planar_model.PlanarModel` with HHT-alpha (Hilber's convention,
docs/theory.md section 4) and full Newton, calling the protocol kernels exactly as the
loop will: ``evaluate`` for forces and matrices, ``after_step`` after every accepted step.
It is not part of the library.

:func:`transport_damping` is issue 10's verification 7: the artificial damping that the
remesh transfer adds to the first transverse mode of a span through which material
flows (Wickert & Mote's moving string).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from fem import planar_kernels as pk
from studies.exact import planar as ex

__all__ = ["hht_run", "TransportResult", "transport_damping", "modal_amplitude"]


def hht_run(
    model,
    q0: np.ndarray,
    v0: np.ndarray,
    dt: float,
    n_steps: int,
    *,
    alpha: float = 0.0,
    tol: float = 1e-11,
    max_iterations: int = 20,
    callback: Callable[[int, float, np.ndarray, np.ndarray, np.ndarray], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Step the model ``n_steps`` times; returns the final (q, v, a) and the remesh count.

    ``callback(step, t, q, v, a)`` is called at t = 0 and after every step (after the
    remesh).  Raises RuntimeError if Newton fails (no step halving here).
    """
    m = model.data
    n = model.ndof
    beta, gamma = (1 - alpha) ** 2 / 4, 0.5 - alpha
    f_int, f_ext, Ma = np.zeros(n), np.zeros(n), np.zeros(n)
    K, C, M = np.zeros(model.nnz), np.zeros(model.nnz), np.zeros(model.nnz)
    q, v = q0.copy(), v0.copy()
    a = np.zeros(n)
    if pk.evaluate(m, 0.0, q, v, a, f_int, f_ext, Ma, K, C, M, True):
        raise RuntimeError("initial state outside the model's domain")
    a = spla.spsolve(model.csc(M), f_ext - f_int)
    r0 = f_int - f_ext
    events = np.zeros((16, pk.N_EVENT))
    n_ev = 0
    if callback:
        callback(0, 0.0, q, v, a)
    for step in range(1, n_steps + 1):
        t1 = step * dt
        qp = q + dt * v + dt * dt * (0.5 - beta) * a
        vp = v + dt * (1 - gamma) * a
        a1 = a.copy()
        prev = np.inf
        for _ in range(max_iterations):
            q1, v1 = qp + beta * dt * dt * a1, vp + gamma * dt * a1
            if pk.evaluate(m, t1, q1, v1, a1, f_int, f_ext, Ma, K, C, M, True):
                raise RuntimeError(f"left the model's domain at t = {t1}")
            r1 = f_int - f_ext
            R = Ma + (1 + alpha) * r1 - alpha * r0
            # the tension sets the scale of the force round-off even where every nodal
            # force balances (a belt: no DOF carries T0 itself)
            scale = max(np.abs(Ma).max(), np.abs(f_int).max(), np.abs(f_ext).max(), model.T0)
            res = np.abs(R).max() / scale
            # converged, or at the round-off floor (the residual stopped falling)
            if res <= tol or (res < 1e3 * tol and res > 0.5 * prev):
                break
            prev = res
            S = M + (1 + alpha) * (gamma * dt * C + beta * dt * dt * K)
            a1 = a1 - spla.spsolve(model.csc(S), R)
        else:
            raise RuntimeError(f"Newton did not converge at t = {t1}")
        q, v, a, r0 = q1, v1, a1, r1
        k = pk.after_step(m, t1, q, v, a, events, 0, step, np.zeros(1, np.int64))
        if k:
            n_ev += k
            pk.evaluate(m, t1, q, v, a, f_int, f_ext, Ma, K, C, M, False)
            r0 = f_int - f_ext
        if callback:
            callback(step, t1, q, v, a)
    return q, v, a, n_ev


def modal_amplitude(x, w, dw, c: float, V: float, L: float, n_modes: int = 4) -> np.ndarray:
    """Complex amplitudes z_n of the Wickert-Mote modes in a transverse state.

    The Eulerian field is ``w(x, t) = sum_n Re(z_n(t) psi_n(x))`` with ``z_n ~ exp(i
    omega_n t)`` in free vibration, so the material velocity is ``Dw/Dt = w_t + V w_x =
    sum_n Re(z_n (i omega_n psi_n + V psi_n'))``.  Both, at the nodes (positions x,
    displacements w, material velocities dw), are fitted by least squares (velocities
    weighted by 1/omega_1); ``|z_n|`` decays at the mode's damping rate.
    """
    rows_w, rows_v = [], []
    w1 = float(ex.moving_string_frequency(1, c, V, L))
    for k in range(1, n_modes + 1):
        psi = ex.moving_string_mode(x, k, c, V, L)
        kap = k * math.pi * V / (c * L)
        dpsi = (k * math.pi / L) * np.cos(k * math.pi * x / L) * np.exp(
            1j * kap * x
        ) + 1j * kap * psi
        om = float(ex.moving_string_frequency(k, c, V, L))
        g = (1j * om * psi + V * dpsi) / w1
        rows_w += [psi.real, -psi.imag]  # Re(z psi) = Re z Re psi - Im z Im psi
        rows_v += [g.real, -g.imag]
    A = np.concatenate([np.array(rows_w).T, np.array(rows_v).T])
    coef, *_ = np.linalg.lstsq(A, np.concatenate([w, dw / w1]), rcond=None)
    return coef[0::2] + 1j * coef[1::2]


@dataclass(frozen=True, slots=True)
class TransportResult:
    damping_ratio: float  # of the first transverse mode, from the decay of |z_1|
    frequency: float  # rad/s, from the phase of z_1
    exact_frequency: float  # Wickert & Mote, rad/s
    remeshes: int
    periods: float


def transport_damping(
    n: int,
    *,
    transfer: str = "cubic",
    speed_ratio: float = 0.1,
    periods: float = 50.0,
    steps_per_period: int = 100,
    amplitude: float = 1e-3,
    L: float = 40.0,
    T0: float = 3500.0,
    band: tuple[float, float] = (0.5, 1.5),
    momentum: bool = False,
) -> TransportResult:
    """Free vibration of the first mode of a moving string; its damping and frequency.

    A span of ``n`` elements between two pulleys on fixed axles, closed into a belt by
    a return span (tensions balance on the wheels, so the transport speed stays
    ``speed_ratio`` c), no gravity, no physical damping, HHT with
    alpha = 0 (no algorithmic damping): all the decay is the remesh transfer's.  Starts
    in the first Wickert-Mote mode: w = Re(A psi_1), material velocity dw/dt =
    Re(i omega_1 A psi_1) + V Re(A psi_1').
    """
    from planar_systems import moving_span  # the tests' system builders

    m = moving_span(
        L,
        n,
        cable_kw={"pretension": T0, "drag_normal": 0.0, "drag_tangential": 0.0},
        env={"gravity": 0.0},
        mesh={
            "transverse_transfer": transfer,
            "remesh_band": list(band),
            "transverse_momentum": momentum,
        },
    )
    mu = m.mu
    c = math.sqrt(T0 / mu)
    V = speed_ratio * c
    w1 = float(ex.moving_string_frequency(1, c, V, L))
    r = m.bodies[0].radius
    q0, v0 = np.zeros(m.ndof), np.zeros(m.ndof)
    for b in ("in", "out"):
        v0[m.dof_names.index(f"{b}.theta")] = V / r
    x = m.node_s0[m.spans[0].nodes]
    psi = ex.moving_string_mode(x, 1, c, V, L)
    dpsi = (math.pi / L) * np.cos(math.pi * x / L) * np.exp(1j * math.pi * V * x / (c * L)) + (
        1j * math.pi * V / (c * L)
    ) * psi
    wq = (amplitude * psi).real
    wv = (1j * w1 * amplitude * psi).real + V * (amplitude * dpsi).real
    d = m.spans[0].dofs
    q0[d[1::2]] = wq[1:-1]
    v0[d[1::2]] = wv[1:-1]
    for s in m.spans:  # the whole belt moves at V
        v0[s.dofs[0::2]] = V
    dt = 2 * math.pi / w1 / steps_per_period
    n_steps = int(round(periods * steps_per_period))
    times, z = [], []
    nodes = m.spans[0].nodes

    def cb(step, t, q, v, a):
        if step % 5:
            return
        f = m.nodal(q, v)
        xs = f["S"][nodes] + f["u"][nodes]
        times.append(t)
        z.append(modal_amplitude(xs, f["w"][nodes], f["dw"][nodes], c, V, L)[0])

    _, _, _, n_ev = hht_run(m, q0, v0, dt, n_steps, callback=cb)
    t, z = np.array(times), np.array(z)
    rate = np.polyfit(t, np.log(np.abs(z)), 1)[0]
    omega = np.polyfit(t, np.unwrap(np.angle(z)), 1)[0]
    return TransportResult(-rate / omega, float(omega), w1, n_ev, periods)


def ale_string_frequencies(N: int, c: float, V: float, L: float, mass: str = "lumped"):
    """The ALE road on paper, measured: a fixed mesh of N linear elements on the span
    and the convective terms of the axially moving string,
    ``M w'' + 2 mu V G w' + (T - mu V^2) K' w = 0`` (G skew: the gyroscopic matrix).

    Returns the eigenvalues' circular frequencies (sorted, rad/s) and the largest
    |real part| (1/s): the semi-discrete ALE system is exactly conservative.
    """
    mu = 1.0
    T = mu * c * c
    h = L / N
    n = N - 1
    D = np.diag(np.ones(n - 1), 1)
    Kp = (2 * np.eye(n) - D - D.T) / h  # int w_x v_x
    if mass == "lumped":
        M = mu * h * np.eye(n)
    else:
        M = mu * h / 6 * (4 * np.eye(n) + D + D.T)
    G = 0.5 * (D - D.T)  # int phi_i phi_j'
    A = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(M, (T - mu * V * V) * Kp), -np.linalg.solve(M, 2 * mu * V * G)],
        ]
    )
    lam = np.linalg.eigvals(A)
    return np.sort(lam.imag[lam.imag > 0]), float(np.abs(lam.real).max())
