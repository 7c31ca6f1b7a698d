"""The 8-DOF model of the paper (BRIEF section 2) against independent references.

The paper's Eq. (5) lost its minus signs in extraction. The signs are reconstructed here
by hand from its potential energy, written in the paper's convention (carriages measured
inward, xa3 against the upper run's travel), and the model (our convention) must equal
D K_paper D with D = diag(-1, -1, 1, 1, 1, -1, 1, 1).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tolerances as tol
from scipy.optimize import brentq

from fem import config
from fem.paper_model import PaperModel
from solvers.hht import HHT
from solvers.loop import simulate

PAPER_TOML = Path(__file__).resolve().parents[1] / "data" / "paper.toml"
D = np.diag([-1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0])
X3 = 2


def paper_cfg(*overrides: str) -> config.Config:
    return config.load(PAPER_TOML, ["system.model=paper", *overrides])


# --------------------------------------------------------------------------------------
# Eq. (5), transcribed by hand. Paper coordinates p = (x1, x2, x3, xa1, xa2, xa3, ta, tb).
# The six segment deformations in the paper's convention (its Eq. (3), signs restored):
#   ka1: xa1 - x2 - r2 tb        ka2: x3 - xa1           ka3: xa2 - x3
#   ka4: -x1 - xa2 + r1 ta       ka5: -x1 - xa3 - r1 ta  ka6: -x2 + xa3 + r2 tb
# plus the tensioner springs 1/2 k0 x1^2 and 1/2 k7 x2^2.


def paper_deformations(p: np.ndarray, r1: float, r2: float) -> np.ndarray:
    x1, x2, x3, xa1, xa2, xa3, ta, tb = p
    return np.array(
        [
            xa1 - x2 - r2 * tb,
            x3 - xa1,
            xa2 - x3,
            -x1 - xa2 + r1 * ta,
            -x1 - xa3 - r1 * ta,
            -x2 + xa3 + r2 * tb,
        ]
    )


def paper_energy(p, ka, k0, k7, r1, r2) -> float:
    e = paper_deformations(p, r1, r2)
    return 0.5 * k0 * p[0] ** 2 + 0.5 * k7 * p[1] ** 2 + 0.5 * float(np.sum(ka * e**2))


def paper_matrix(ka, k0: float, k7: float, r1: float, r2: float) -> np.ndarray:
    """Eq. (5) K (or C, with damping coefficients), entry by entry, signs restored."""
    k1, k2, k3, k4, k5, k6 = ka
    K = np.zeros((8, 8))
    K[0, 0] = k0 + k4 + k5
    K[0, 4] = k4
    K[0, 5] = k5
    K[0, 6] = (k5 - k4) * r1
    K[1, 1] = k1 + k6 + k7
    K[1, 3] = -k1
    K[1, 5] = -k6
    K[1, 7] = (k1 - k6) * r2
    K[2, 2] = k2 + k3
    K[2, 3] = -k2
    K[2, 4] = -k3
    K[3, 3] = k1 + k2
    K[3, 7] = -k1 * r2
    K[4, 4] = k3 + k4
    K[4, 6] = -k4 * r1
    K[5, 5] = k5 + k6
    K[5, 6] = k5 * r1
    K[5, 7] = k6 * r2
    K[6, 6] = (k4 + k5) * r1**2
    K[7, 7] = (k1 + k6) * r2**2
    return np.triu(K) + np.triu(K, 1).T


def segment_coefficients(cfg: config.Config, x3: float) -> tuple[np.ndarray, np.ndarray]:
    """ka1..ka6 and ca1..ca6 from the span lengths b = s0 + x3, a = L - s0 - x3, upper L."""
    L, s0 = cfg.tank.length, cfg.tank.vehicle_start
    EA = cfg.cable.youngs_modulus * cfg.cable.area
    etaA = cfg.cable.retardation_time * EA
    half = np.array([s0 + x3, s0 + x3, L - s0 - x3, L - s0 - x3, L, L]) / 2.0
    return EA / half, etaA / half


# --------------------------------------------------------------------------------------


def test_hand_written_eq5_is_the_hessian_of_the_hand_written_energy():
    """Guard the transcription: Eq. (5) K equals the Hessian of the paper's U."""
    rng = np.random.default_rng(1)
    ka = rng.uniform(1e5, 3e6, 6)
    k0, k7, r1, r2 = 1.3e4, 0.7e4, 0.4, 0.35
    K = paper_matrix(ka, k0, k7, r1, r2)
    p0 = rng.normal(size=8)
    h = 1.0  # U is quadratic: central second differences are exact for any h
    H = np.zeros((8, 8))
    eye = np.eye(8)
    for i in range(8):
        for j in range(8):
            H[i, j] = (
                paper_energy(p0 + h * eye[i] + h * eye[j], ka, k0, k7, r1, r2)
                - paper_energy(p0 + h * eye[i] - h * eye[j], ka, k0, k7, r1, r2)
                - paper_energy(p0 - h * eye[i] + h * eye[j], ka, k0, k7, r1, r2)
                + paper_energy(p0 - h * eye[i] - h * eye[j], ka, k0, k7, r1, r2)
            ) / (4 * h * h)
    np.testing.assert_allclose(H, K, rtol=0, atol=tol.FD_HESSIAN_RTOL * np.abs(K).max())


@pytest.mark.parametrize("x3", [0.0, 3.7, 19.0, -0.5, 37.9])
def test_stiffness_and_damping_equal_paper_eq5(x3):
    cfg = paper_cfg()
    model = PaperModel(cfg)
    tw, gw = cfg.towing_wheel, cfg.guide_wheel
    ka, ca = segment_coefficients(cfg, x3)
    K_paper = paper_matrix(ka, tw.carriage_stiffness, gw.carriage_stiffness, tw.radius, gw.radius)
    C_paper = paper_matrix(ca, tw.carriage_damping, gw.carriage_damping, tw.radius, gw.radius)
    q = np.zeros(8)
    q[X3] = x3
    ev = model.evaluate(0.0, q, np.zeros(8))  # v = 0: the drag derivative 2 c |v| is zero
    K, C = ev.K.toarray(), ev.C.toarray()
    assert np.abs(K - D @ K_paper @ D).max() <= tol.MATRIX_RTOL * np.abs(K_paper).max()
    assert np.abs(C - D @ C_paper @ D).max() <= tol.MATRIX_RTOL * np.abs(C_paper).max()


def test_damping_tangent_adds_only_the_drag_derivative():
    cfg = paper_cfg()
    model = PaperModel(cfg)
    tw, gw = cfg.towing_wheel, cfg.guide_wheel
    x3, v3 = 5.0, 1.7
    _, ca = segment_coefficients(cfg, x3)
    C_paper = paper_matrix(ca, tw.carriage_damping, gw.carriage_damping, tw.radius, gw.radius)
    q, v = np.zeros(8), np.zeros(8)
    q[X3], v[X3] = x3, v3
    C = model.evaluate(0.0, q, v).C.toarray()
    expected = D @ C_paper @ D
    expected[X3, X3] += 2.0 * cfg.vehicle.drag_coefficient * abs(v3)  # d(c v|v|)/dv
    assert np.abs(C - expected).max() <= tol.MATRIX_RTOL * np.abs(C_paper).max()


def rigid_rotation(s: float, r1: float, r2: float, upper_sign: float = 1.0) -> np.ndarray:
    """All cable displacements s along the loop; wheels roll with it; carriages still."""
    return np.array([0.0, 0.0, s, s, s, upper_sign * s, s / r1, s / r2])


@pytest.mark.parametrize("s", [0.3, -0.8, 12.0])
def test_rigid_loop_rotation_strains_nothing(s):
    cfg = paper_cfg()
    model = PaperModel(cfg)
    r1, r2 = cfg.towing_wheel.radius, cfg.guide_wheel.radius
    q = rigid_rotation(s, r1, r2)
    delta, ddelta, N_el, _, _ = model.segment_forces(q, q)  # also as a velocity
    scale = tol.RIGID_ROTATION_RTOL * abs(s)
    assert np.abs(delta).max() <= scale
    assert np.abs(ddelta).max() <= scale
    np.testing.assert_allclose(N_el, cfg.cable.pretension, rtol=tol.RIGID_ROTATION_RTOL)
    # the tangent has the rotation in its null space (model and hand-written Eq. (5))
    ev = model.evaluate(0.0, q, np.zeros(8))
    K, C = ev.K.toarray(), ev.C.toarray()
    assert np.abs(K @ q).max() <= tol.RIGID_ROTATION_RTOL * np.abs(K).max() * np.abs(q).max()
    assert np.abs(C @ q).max() <= tol.RIGID_ROTATION_RTOL * np.abs(C).max() * np.abs(q).max()
    ka, _ = segment_coefficients(cfg, s)
    K_paper = paper_matrix(ka, 1e4, 1e4, r1, r2)
    p = D @ q
    assert (
        np.abs(K_paper @ p).max() <= tol.RIGID_ROTATION_RTOL * np.abs(K_paper).max() * abs(p).max()
    )
    # and the loop is in equilibrium there: the same forces as at rest
    ev0 = model.evaluate(0.0, np.zeros(8), np.zeros(8))
    np.testing.assert_allclose(
        ev.f_int, ev0.f_int, rtol=0, atol=tol.RIGID_ROTATION_RTOL * 2 * cfg.cable.pretension
    )


def test_upper_run_sign_matters():
    """With xa3 = -s (the other sign convention) the upper span is strained: the test
    above discriminates the conventions."""
    cfg = paper_cfg()
    model = PaperModel(cfg)
    q = rigid_rotation(0.3, cfg.towing_wheel.radius, cfg.guide_wheel.radius, upper_sign=-1.0)
    delta = model.segment_forces(q, np.zeros(8))[0]
    np.testing.assert_allclose(delta[:4], 0.0, atol=1e-15)
    np.testing.assert_allclose(delta[4:], [-0.6, 0.6], rtol=1e-12)


@pytest.mark.parametrize("T0", [0.0, 1500.0, 3500.0, 4500.0, 1.0e5])
@pytest.mark.parametrize("s0", [1.0, 20.0])
def test_initial_state_is_static_equilibrium(T0, s0):
    # 1e5 N is 7.3 % strain, past the default strain limit: raised, the statics is the test
    cfg = paper_cfg(
        f"cable.pretension={T0!r}", f"tank.vehicle_start={s0!r}", "load.torque=none",
        "cable.max_strain=0.1",
    )  # fmt: skip
    model = PaperModel(cfg)
    q0, v0 = model.initial_state()
    ev = model.evaluate(0.0, q0, v0)
    scale = 2.0 * max(T0, 1.0)  # the carriage force 2 T0 (1 N when T0 = 0)
    assert np.abs(ev.f_int - ev.f_ext).max() <= tol.EQUILIBRIUM_RTOL * scale
    state = HHT(alpha=cfg.solver.alpha).start(model, 0.0, q0, v0)
    m = model.mass_diagonal(q0)
    # acceleration relative to what the carriage force alone would give each body
    assert np.abs(state.a).max() <= tol.EQUILIBRIUM_RTOL * scale / m.min()


def test_feedforward_torque_vanishes_at_start():
    """With the feed-forward torque on, t = 0 is still equilibrium (a_ref(0) = v_ref(0) = 0)."""
    cfg = paper_cfg()
    model = PaperModel(cfg)
    assert model.applied_torque(0.0) == 0.0
    state = HHT().start(model, 0.0, *model.initial_state())
    assert np.abs(state.a).max() <= tol.EQUILIBRIUM_RTOL * 2 * cfg.cable.pretension


def effective_mass_by_hand(cfg: config.Config) -> float:
    mu = cfg.cable.density * cfg.cable.area
    return (
        cfg.vehicle.mass
        + mu * 2 * cfg.tank.length
        + cfg.towing_wheel.inertia / cfg.towing_wheel.radius**2
        + cfg.guide_wheel.inertia / cfg.guide_wheel.radius**2
    )


def exact_peak_torque(r1: float, M: float, c: float, V: float, t_r: float) -> float:
    """max over the ramp of r1 (M a + c v^2), v = V/2 (1 - cos w t), a = V w/2 sin w t.

    The maximum sits slightly after the acceleration peak (w t = pi/2) because the drag
    still grows there; find the root of d/dt in (pi/2, pi).
    """
    w = math.pi / t_r
    A, B = M * V * w / 2, c * V**2 / 4

    def g(phi):
        return A * math.sin(phi) + B * (1 - math.cos(phi)) ** 2

    def dg(phi):
        return A * math.cos(phi) + 2 * B * (1 - math.cos(phi)) * math.sin(phi)

    phi = brentq(dg, math.pi / 2, math.pi, xtol=1e-15)
    return r1 * g(phi)


BRIEF_PEAKS = {1.0: 505.6, 2.0: 1014.0, 3.0: 1526.0, 4.0: 2041.0}  # N m


@pytest.mark.parametrize("V", sorted(BRIEF_PEAKS))
def test_feedforward_peak_torque(V):
    cfg = paper_cfg(f"load.speed={V!r}")
    model = PaperModel(cfg)
    M = effective_mass_by_hand(cfg)
    assert abs(M - 1604.4) < 0.05  # BRIEF section 2
    r1, c, t_r = cfg.towing_wheel.radius, cfg.vehicle.drag_coefficient, cfg.load.ramp_time
    a_max = V * math.pi / (2 * t_r)  # = V pi / 4 for the 2 s ramp
    # at the acceleration peak (t = t_r/2) the speed is V/2: closed form
    at_amax = r1 * (M * a_max + c * (V / 2) ** 2)
    assert math.isclose(model.applied_torque(t_r / 2), at_amax, rel_tol=tol.MATRIX_RTOL)
    peak = model.torque.peak()
    assert math.isclose(peak, exact_peak_torque(r1, M, c, V, t_r), rel_tol=tol.PEAK_TORQUE_RTOL)
    assert abs(peak - BRIEF_PEAKS[V]) <= tol.BRIEF_TORQUE_ATOL


def test_energy_audit_closes():
    cfg = paper_cfg()
    model = PaperModel(cfg)
    stepper = HHT(alpha=cfg.solver.alpha, tol=cfg.solver.newton_tol)
    last = None
    for snap in simulate(model, stepper, 1.0e-3, 1.0):
        last = snap
    audit = last.audit
    assert last.state.t == pytest.approx(1.0)
    assert audit.input_work > 100.0  # the torque did real work (about 1 kJ)
    assert abs(audit.residual) <= tol.AUDIT_RTOL * audit.input_work
    # the dissipative terms only take energy out
    for k in ("drag", "cable_damping", "tensioner_damping"):
        assert audit.work[k] <= 0.0
