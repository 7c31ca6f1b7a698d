"""Planar cable kernels: tangents against finite differences, the energy audit against the
power identity, the record row, the pattern, and the reduction to the axial model.

The derivation (docs/theory.md, 5.3) keeps the symmetric part of the tangent and names
the terms it leaves to the Newton iterations.  The tests compute those terms here, in
numpy from the nodal fields, and check ``K_fd = K + dropped`` column by column: the
kernel's tangent and the stated omission are both verified.
"""

from __future__ import annotations

import numpy as np
import planar_tolerances as tol
import pytest
from planar_systems import PAPER as PAPER_PATH
from planar_systems import mixed_system, towing_loop

from fem import planar_kernels as pk
from fem.cable_model import CableModel
from fem.config import load

RNG = np.random.default_rng(20240610)


def residual(m, t, q, v):
    f_int, f_ext, *_ = m.evaluate_all(t, q, v)
    return f_int - f_ext


def fd_jacobians(m, t, q, v, step=1e-7):
    n = m.ndof
    Kfd, Cfd = np.zeros((n, n)), np.zeros((n, n))
    for k in range(n):
        d = np.zeros(n)
        d[k] = step
        Kfd[:, k] = (residual(m, t, q + d, v) - residual(m, t, q - d, v)) / (2 * step)
        Cfd[:, k] = (residual(m, t, q, v + d) - residual(m, t, q, v - d)) / (2 * step)
    return Kfd, Cfd


def dropped_terms(m, q, v):
    """(K_dropped, C_dropped): exact Jacobian minus the kernel's symmetric tangent.

    Per element: the viscous rotation term etaA/h g (P c_dot)^T B / l, and the terms of
    the reference length h(theta): the strain's -X dh/h (X = l/h - e_1), the strain
    rate's, the geometric stiffness's and the lumped load's (docs/theory.md, 5.3).
    Drag is left out (the tests that use this have no drag, or v = 0).
    """
    n = m.ndof
    Kd, Cd = np.zeros((n, n)), np.zeros((n, n))
    f = m.nodal(q, v)
    EA, etaA, T0 = m.EA, m.etaA, m.T0
    for e, (i, j) in enumerate(m.elem):
        s = m.elem_span[e]
        h, dh = f["S"][j] - f["S"][i], f["dS"][j] - f["dS"][i]
        dl, ddl = f["u"][j] - f["u"][i], f["du"][j] - f["du"][i]
        om, dom = f["w"][j] - f["w"][i], f["dw"][j] - f["dw"][i]
        cx = h + dl
        l = np.hypot(cx, om)
        eps = l / h - 1.0
        ldot = (cx * (dh + ddl) + om * dom) / l
        deps = (ldot - l / h * dh) / h
        N = T0 + EA * eps + etaA * deps
        if m.slack and N <= 0.0:
            continue
        e_c = np.array([cx, om]) / l
        X = l / h - e_c[0]
        cdot = np.array([dh + ddl, dom])
        Pc = cdot - (e_c @ cdot) * e_c
        P = np.eye(2) - np.outer(e_c, e_c)
        g, r, dhq, Bx = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((2, n))
        load = np.zeros(n)
        wnet = m.data.span_wnet[s]
        ex, ey = m.data.span_geom[s, 2:]
        qload = np.array([-wnet * ey, -wnet * ex])
        for node, sign in ((i, -1.0), (j, 1.0)):
            for k in range(3):
                d = m.node_dof[node, k]
                if d < 0:
                    continue
                di = 0 if k < 2 else 1
                c = m.node_c[node, k]
                g[d] += sign * c * e_c[di]
                r[d] += sign * c * Pc[di] / l
                Bx[di, d] += sign * c
                load[d] += c * qload[di] / 2
                if k < 2:
                    dhq[d] += sign * m.node_s[node, k]
        ddeps = (r + Pc[0] / l * dhq) / h + dh * X * dhq / h**2 - deps * dhq / h
        dN = EA * (-X * dhq / h) + etaA * ddeps
        Kd += np.outer(g, dN)
        Kd += N / l * np.outer(Bx.T @ P[:, 0], dhq)  # true dc/dtheta = 0
        Kd -= np.outer(load, dhq)
        Cd += etaA * np.outer(g, -X * dhq / h)
    return Kd, Cd


def random_state(m, scale_q=1e-2, scale_v=0.5):
    return RNG.normal(size=m.ndof) * scale_q, RNG.normal(size=m.ndof) * scale_v


def close(a, b, rtol):
    return np.abs(a - b).max() <= rtol * np.abs(b).max()


def test_tangent_at_rest_against_finite_differences():
    m = mixed_system(4)
    q, _ = random_state(m)
    v = np.zeros(m.ndof)
    _, _, _, K, C, _ = m.evaluate_all(0.3, q, v)
    Kfd, _ = fd_jacobians(m, 0.3, q, v)
    Kd, _ = dropped_terms(m, q, v)
    assert close(K.toarray() + Kd, Kfd, tol.FD_JACOBIAN_RTOL)
    # ... and what is dropped matters only on the wheel-angle columns
    theta = [k for k, nm in enumerate(m.dof_names) if nm.endswith(".theta")]
    rest = np.setdiff1d(np.arange(m.ndof), theta)
    assert np.abs(Kd[:, rest]).max() == 0.0
    assert np.abs(Kd[:, theta]).max() > 0.0


def test_tangent_moving_against_finite_differences():
    m = mixed_system(4, cable_kw={"drag_normal": 0.0, "drag_tangential": 0.0})
    q, v = random_state(m)
    _, _, _, K, C, _ = m.evaluate_all(0.3, q, v)
    Kfd, Cfd = fd_jacobians(m, 0.3, q, v)
    Kd, Cd = dropped_terms(m, q, v)
    assert close(K.toarray() + Kd, Kfd, tol.FD_JACOBIAN_RTOL)
    assert close(C.toarray() + Cd, Cfd, tol.FD_JACOBIAN_RTOL)


def test_damping_with_drag_against_finite_differences():
    """The drag's velocity Jacobian is exact (the kernel keeps all of it)."""
    m = mixed_system(4)
    q, v = random_state(m)
    _, _, _, _, C, _ = m.evaluate_all(0.3, q, v)
    _, Cfd = fd_jacobians(m, 0.3, q, v)
    _, Cd = dropped_terms(m, q, v)
    assert close(C.toarray() + Cd, Cfd, tol.FD_JACOBIAN_RTOL)


def test_tension_only_element_carries_nothing():
    m = mixed_system(4, slack=True, cable_kw={"pretension": 10.0})
    q = np.zeros(m.ndof)
    k = m.dof_names.index("s3.2.u")
    q[k] = 0.5  # pushes s3's second element far into compression (the third stretches)
    f_int, f_ext, _, K, C, _ = m.evaluate_all(0.0, q, np.zeros(m.ndof))
    Kfd, _ = fd_jacobians(m, 0.0, q, np.zeros(m.ndof))
    Kd, _ = dropped_terms(m, q, np.zeros(m.ndof))
    assert close(K.toarray() + Kd, Kfd, tol.FD_JACOBIAN_RTOL)
    rec = m.record_dict(0.0, q, np.zeros(m.ndof), np.zeros(m.ndof))
    assert rec["spans/s3/slack_count"] >= 1
    assert rec["spans/s3/tension_min"] == 0.0


def test_matrices_are_symmetric_and_mass_consistent():
    m = mixed_system(5, mesh={"mass_matrix": "consistent"})
    q, v = random_state(m)
    a = RNG.normal(size=m.ndof)
    _, _, Ma, K, C, M = m.evaluate_all(0.1, q, v, a)
    for A in (K, C, M):
        assert abs(A - A.T).max() == 0.0
    assert close(M @ a, Ma, 1e-14)
    # the forces-only path gives the same forces and M a
    n = m.ndof
    f1, e1, Ma1 = np.zeros(n), np.zeros(n), np.zeros(n)
    z = np.zeros(m.nnz)
    assert pk.evaluate(m.data, 0.1, q, v, a, f1, e1, Ma1, z, z, z, False) == 0
    f_int, f_ext, *_ = m.evaluate_all(0.1, q, v, a)
    assert np.array_equal(f1, f_int) and np.array_equal(e1, f_ext) and np.array_equal(Ma1, Ma)


def test_pattern_is_bordered_banded():
    m = towing_loop("mesh.elements_per_span=8")
    indptr, indices = m.pattern
    nb = m.n_body
    assert nb == 5 and m.dof_names[:nb] == ("W1.x", "W1.theta", "W2.x", "W2.theta", "vehicle.x")
    for col in range(m.ndof):
        rows = indices[indptr[col] : indptr[col + 1]]
        assert col in rows  # the diagonal is always present
        if col >= nb:
            inner = rows[rows >= nb]
            assert np.abs(inner - col).max() <= 3  # bandwidth 3 inside the chains
            chain = [c for c in m.chains if c[0] <= col < c[1]]
            assert len(chain) == 1 and all(chain[0][0] <= r < chain[0][1] for r in inner)
    starts = [c[0] for c in m.chains]
    assert starts[0] == nb and all(
        a[1] == b[0] for a, b in zip(m.chains, m.chains[1:], strict=False)
    )
    assert m.chains[-1][1] == m.ndof


def test_free_vehicle_has_a_transverse_dof_with_its_weight_and_buoyancy():
    m = towing_loop("vehicle.transverse=free", "vehicle.volume=1.0")
    k = m.dof_names.index("vehicle.w")
    assert k < m.n_body
    assert m.m_diag[k] == 1200.0
    assert m.f_grav[k] == pytest.approx((1000.0 * 1.0 - 1200.0) * 9.81, rel=1e-15)


def test_audit_power_identity():
    """dE/dt along the motion (central difference of the stored energies) equals the sum of
    the powers: the energy flux of material moving over the wheels (strain, kinetic,
    potential) and the drag and damping work are all accounted for."""
    m = mixed_system(5, mesh={"mass_matrix": "average"})
    q, v = random_state(m, 1e-2, 0.3)
    t = 0.2
    f_int, f_ext, _, _, _, M = m.evaluate_all(t, q, v)
    a = np.linalg.solve(M.toarray(), f_ext - f_int)

    def stored(tau):
        e, _ = m.audit_dicts(t + tau, q + tau * v + 0.5 * tau**2 * a, v + tau * a)
        return sum(e.values())

    def central(dt):
        return (stored(dt) - stored(-dt)) / (2 * dt)

    # Richardson: the stiff axial element modes make the O(dt^2) error of one central
    # difference ~1e-5 relative at dt = 1e-6 s; the combination is O(dt^4)
    dEdt = (4.0 * central(5e-7) - central(1e-6)) / 3.0
    _, p = m.audit_dicts(t, q, v)
    assert all(p[k] != 0.0 for k in ("flux", "hydrodynamic_drag", "cable_damping"))
    assert dEdt == pytest.approx(sum(p.values()), rel=tol.POWER_IDENTITY_RTOL)


def test_record_row():
    """Channels against values computed here from the nodal fields."""
    m = mixed_system(6)
    q, v = random_state(m, 1e-3, 0.1)
    a = RNG.normal(size=m.ndof)
    rec = m.record_dict(0.0, q, v, a)
    f = m.nodal(q, v)
    assert m.record_width == sum(f.size for f in m.layout.fields)
    assert rec["M/position"] == q[0] and rec["M/transverse_velocity"] == v[1]
    assert rec["P/angular_acceleration"] == a[3]
    for s in m.spans:
        nd = s.nodes
        x, y = f["x"][nd], f["y"][nd]
        assert np.allclose(rec[f"spans/{s.name}/x"], x, rtol=0, atol=1e-13)
        assert np.allclose(rec[f"spans/{s.name}/y"], y, rtol=0, atol=1e-13)
        l = np.hypot(np.diff(x), np.diff(y))
        h = np.diff(f["S"][nd])
        assert np.allclose(rec[f"spans/{s.name}/segment_elongation"], l - h, rtol=0, atol=1e-13)
        assert rec[f"spans/{s.name}/arc_length"] == pytest.approx(l.sum(), rel=1e-14)
        d = np.array([x[-1] - x[0], y[-1] - y[0]])
        nrm = np.array([d[1], -d[0]]) / np.hypot(*d)
        nrm = -nrm if nrm[1] > 0 else nrm
        dist = (x - x[0]) * nrm[0] + (y - y[0]) * nrm[1]
        k = int(np.argmax(np.abs(dist)))
        sag = dist[k]
        if 0 < k < len(x) - 1:  # the extremum of the parabola through three nodes
            c = np.polyfit(f["S"][nd][k - 1 : k + 2], dist[k - 1 : k + 2], 2)
            sag = np.polyval(c, -c[1] / (2 * c[0]))
        assert rec[f"spans/{s.name}/sag"] == pytest.approx(sag, abs=1e-12)
        w = f["w"][nd]
        assert rec[f"spans/{s.name}/transverse_max"] == np.abs(w).max()
        ang0 = np.arctan2(w[1] - w[0], h[0] + f["u"][nd][1] - f["u"][nd][0])
        assert rec[f"spans/{s.name}/angle_start"] == pytest.approx(ang0, abs=1e-15)
        P = 0.5 * m.mu * (h * (f["du"][nd][1:] + f["du"][nd][:-1])).sum()
        assert rec[f"spans/{s.name}/momentum"] == pytest.approx(P, rel=1e-13)
    L = sum(np.diff(f["S"][s.nodes]).sum() for s in m.spans)
    assert rec["conservation/cable_mass"] == pytest.approx(m.mu * L, rel=1e-14)


# -------------------------------------------------------------- reduction to axial


def axial_map(ax, pl):
    """Index of each axial DOF among the planar DOFs (the axial u slots)."""
    names = list(pl.dof_names)
    out = []
    for nm in ax.dof_names:
        if nm in names:
            out.append(names.index(nm))
        else:  # interior node 'span.k' -> 'span.k.u'
            out.append(names.index(nm + ".u"))
    return np.array(out)


@pytest.mark.parametrize("scheme", ["lumped", "consistent", "average"])
def test_planar_reduces_to_axial_without_gravity(scheme):
    """With g = 0, no drag and w = 0 the planar forces, tangents, masses, energies and
    powers are the axial model's to round-off, and the transverse equations decouple."""
    over = ["mesh.elements_per_span=6", f"mesh.mass_matrix={scheme}", "cable.retardation_time=2e-3"]
    flat = ["environment.gravity=0", "cable.drag_normal=0", "cable.drag_tangential=0"]
    ax = CableModel(load(PAPER_PATH, over))  # the axial model refuses the planar keys
    pl = towing_loop(*over, *flat)
    idx = axial_map(ax, pl)
    tr = np.setdiff1d(np.arange(pl.ndof), idx)
    qa, va = RNG.normal(size=ax.ndof) * 1e-2, RNG.normal(size=ax.ndof)
    aa = RNG.normal(size=ax.ndof)
    qp, vp, ap = np.zeros(pl.ndof), np.zeros(pl.ndof), np.zeros(pl.ndof)
    qp[idx], vp[idx], ap[idx] = qa, va, aa
    t = 1.3
    ev = ax.evaluate(t, qa, va)
    Ma_ax = ax.mass_matrix(qa) @ aa
    f_int, f_ext, Ma, K, C, M = pl.evaluate_all(t, qp, vp, ap)
    rt = tol.AXIAL_EQUIVALENCE_RTOL
    assert close(f_int[idx], ev.f_int, rt) and close(f_ext[idx], ev.f_ext, rt)
    assert close(Ma[idx], Ma_ax, rt)
    assert np.all(f_int[tr] == 0.0) and np.all(f_ext[tr] == 0.0) and np.all(Ma[tr] == 0.0)
    for A, B in ((K, ev.K), (C, ev.C), (M, ax.mass_matrix(qa))):
        Ad = A.toarray()
        assert close(Ad[np.ix_(idx, idx)], B.toarray(), rt)
        assert np.all(Ad[np.ix_(idx, tr)] == 0.0)
    e_ax, p_ax = ax.audit(t, qa, va)
    e_pl, p_pl = pl.audit_dicts(t, qp, vp)
    for k in e_ax:
        assert e_pl[k] == pytest.approx(e_ax[k], rel=rt, abs=1e-9)
    assert e_pl["gravity"] == 0.0
    for k in p_ax:
        assert p_pl[k] == pytest.approx(p_ax[k], rel=1e-12, abs=1e-9)
    assert p_pl["hydrodynamic_drag"] == 0.0


def test_planar_record_reduces_to_axial_channels():
    over = ["mesh.elements_per_span=6"]
    flat = ["environment.gravity=0", "cable.drag_normal=0", "cable.drag_tangential=0"]
    ax = CableModel(load(PAPER_PATH, over))  # the axial model refuses the planar keys
    pl = towing_loop(*over, *flat)
    idx = axial_map(ax, pl)
    qa, va, aa = (RNG.normal(size=ax.ndof) * s for s in (1e-2, 1.0, 1.0))
    qp, vp, ap = np.zeros(pl.ndof), np.zeros(pl.ndof), np.zeros(pl.ndof)
    qp[idx], vp[idx], ap[idx] = qa, va, aa
    ch = ax.channels(0.7, qa, va, aa)
    rec = pl.record_dict(0.7, qp, vp, ap)
    common = [k for k in ch if k in rec]
    assert len(common) >= 40
    for k in common:
        a, b = np.asarray(ch[k].value, float), np.asarray(rec[k], float)
        assert np.allclose(b, a, rtol=tol.AXIAL_EQUIVALENCE_RTOL, atol=1e-12), k
    for s in pl.spans:
        assert rec[f"spans/{s.name}/transverse_max"] == 0.0
        assert abs(rec[f"spans/{s.name}/sag"]) < 1e-12  # round-off of the tilted chord
