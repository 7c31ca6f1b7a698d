"""Coarse limit: 2 elements per span with the paper's mass lumping is the 8-DOF model.

The continuum model's DOFs are named ("W1.x", "b.1", ...); they are permuted into the
paper's order (x1, x2, x3, xa1, xa2, xa3, theta_a, theta_b) and the assembled M, K, C
and forces compared with :class:`fem.paper_model.PaperModel`, which is itself tested
against the hand-written Eq. (5) in test_paper_model.py.
"""

from __future__ import annotations

from pathlib import Path

import cable_tolerances as tol
import numpy as np
import pytest

from fem import config
from fem.cable_model import CableModel
from fem.paper_model import PaperModel
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
COARSE = ["mesh.elements_per_span=2", 'mesh.mass_matrix="paper"']
PAPER_ORDER = ("W1.x", "W2.x", "vehicle.x", "b.1", "a.1", "upper.1", "W1.theta", "W2.theta")
X3 = 2


def fe_model(*overrides: str) -> CableModel:
    return CableModel(config.load(PAPER, [*COARSE, *overrides]))


def paper_model(*overrides: str) -> PaperModel:
    return PaperModel(config.load(PAPER, ['system.model="paper"', *overrides]))


def permutation(m: CableModel) -> list[int]:
    assert sorted(m.dof_names) == sorted(PAPER_ORDER)
    return [m.dof_names.index(n) for n in PAPER_ORDER]


def matrices(model, q: np.ndarray, v: np.ndarray, perm=None):
    ev = model.evaluate(0.0, q, v)
    out = [model.mass_matrix(q).toarray(), ev.K.toarray(), ev.C.toarray()]
    if perm is not None:
        out = [A[np.ix_(perm, perm)] for A in out]
    return out


def assert_matrix_close(A: np.ndarray, B: np.ndarray) -> None:
    assert np.abs(A - B).max() <= tol.COARSE_MATRIX_RTOL * np.abs(B).max()


@pytest.mark.parametrize("x3", [0.0, 0.37, 7.3, 19.0, 31.25, 37.9])
def test_assembled_matrices_equal_the_8dof_model_at_any_vehicle_position(x3):
    """At vehicle position x3 the FE model with a fresh equal mesh (vehicle_start =
    s0 + x3, at rest) and the 8-DOF model evaluated at q[x3] = x3 have the same M, K, C:
    span stiffness EA / (l/2) and span mass mu l both follow the vehicle."""
    s0 = config.load(PAPER).tank.vehicle_start
    # held there (load.speed = 0: the speed profile would drive it into W1 from 31 m on,
    # which the config refuses; it enters none of M, K, C)
    fe = fe_model(f"tank.vehicle_start={s0 + x3}", "load.speed=0.0")
    pm = paper_model()
    z = np.zeros(fe.ndof)
    q = np.zeros(8)
    q[X3] = x3
    for A, B in zip(matrices(fe, z, z, permutation(fe)), matrices(pm, q, np.zeros(8)), strict=True):
        assert_matrix_close(A, B)
    # the spans really did change: b and a stiffnesses differ from those at x3 = 0
    if x3 > 0:
        K0 = matrices(pm, np.zeros(8), np.zeros(8))[1]
        assert abs(K0[3, 3] - matrices(pm, q, np.zeros(8))[1][3, 3]) > 0.01 * K0[3, 3]


def test_internal_forces_equal_the_8dof_model_away_from_rest():
    """With the wheels and the vehicle at rest in position (h fixed in both models, no
    O(strain) difference), carriages and interior nodes displaced and moving: the same
    internal force and the same static residual at rest."""
    fe, pm = fe_model(), paper_model()
    perm = permutation(fe)
    rng = np.random.default_rng(3)
    qp, vp = np.zeros(8), np.zeros(8)
    free = [0, 1, 3, 4, 5]  # x1, x2, xa1, xa2, xa3
    qp[free] = 1e-3 * rng.standard_normal(5)
    vp[free] = 0.1 * rng.standard_normal(5)
    q, v = np.zeros(fe.ndof), np.zeros(fe.ndof)
    q[perm], v[perm] = qp, vp
    ev, evp = fe.evaluate(0.0, q, v), pm.evaluate(0.0, qp, vp)
    f = ev.f_int[perm]
    assert np.abs(f - evp.f_int).max() <= tol.COARSE_MATRIX_RTOL * np.abs(evp.f_int).max()
    z = np.zeros(fe.ndof)
    ev0, evp0 = fe.evaluate(1.0, z, z), pm.evaluate(1.0, np.zeros(8), np.zeros(8))
    for a, b in ((ev0.f_int[perm], evp0.f_int), (ev0.f_ext[perm], evp0.f_ext)):
        assert np.abs(a - b).max() <= tol.COARSE_MATRIX_RTOL * np.abs(b).max()


def test_drag_tangent_is_the_same_when_moving():
    """The drag derivative 2 c |v| enters C on the vehicle DOF in both models."""
    fe, pm = fe_model(), paper_model()
    perm = permutation(fe)
    vp = np.zeros(8)
    vp[X3] = 1.7
    v = np.zeros(fe.ndof)
    v[perm] = vp
    C = fe.evaluate(0.0, np.zeros(fe.ndof), v).C.toarray()[np.ix_(perm, perm)]
    Cp = pm.evaluate(0.0, np.zeros(8), vp).C.toarray()
    assert_matrix_close(C, Cp)
    assert C[X3, X3] > matrices(pm, np.zeros(8), np.zeros(8))[2][X3, X3]


def test_validation_run_matches_the_8dof_model():
    """V = 2 m/s, T0 = 3500 N, 6 s, every step: the vehicle speed of the coarse FE model
    follows the 8-DOF model to O(strain) (the models differ only in how the reference
    lengths follow the wheels), far below the speed ripple the comparison is about."""
    fe = run(config.load(PAPER, [*COARSE, "output.every=1"]))
    pm = run(config.load(PAPER, ['system.model="paper"', "output.every=1"]))
    np.testing.assert_array_equal(fe.time, pm.time)
    v_fe, v_pm = fe.data["vehicle/velocity"], pm.data["vehicle/velocity"]
    diff = np.abs(v_fe - v_pm).max()
    cruise = (pm.time >= 2.0) & (pm.time <= 4.0)
    ripple = np.ptp(v_pm[cruise])
    assert diff <= tol.COARSE_SPEED_ATOL, diff
    assert diff <= tol.COARSE_SPEED_RIPPLE_FRACTION * ripple, (diff, ripple)
    assert ripple > 0.01  # m/s: the ripple is a real signal, not round-off
    # the displacement at the end agrees to the same relative order
    x_fe, x_pm = fe.data["vehicle/position"][-1], pm.data["vehicle/position"][-1]
    assert x_fe == pytest.approx(x_pm, rel=1e-4)
