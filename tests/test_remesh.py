"""Remeshing of a span whose wheel-side element left the band: conservative transfer.

``CableModel.after_step`` is called on a state built here, with the wheels turned far
enough to push the tangent elements of two spans out of the band, and the transfer is
checked against quantities computed independently from the nodal fields: cable mass,
span momentum (from the nodal masses and velocities), positions of the end nodes, and
the new node positions on the old deformed configuration. A run with a tight band
checks that the events are recorded, in memory and in the HDF5 file.
"""

from __future__ import annotations

from pathlib import Path

import cable_tolerances as tol
import numpy as np
import pytest

from fem import config
from fem.cable_model import CableModel
from solvers.hht import State
from studies.results import read_run
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"


def loop_model(scheme: str, n: int = 4) -> CableModel:
    return CableModel(
        config.load(PAPER, [f"mesh.elements_per_span={n}", f'mesh.mass_matrix="{scheme}"'])
    )


def nodal_fields(m: CableModel, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Reference coordinate S, displacement u and velocity of every node, from the DOF
    maps (not via the kernels): u_n = sum_k node_u[n, k] q[node_dof[n, k]]."""
    u, du, S = np.zeros(len(m.node_s0)), np.zeros(len(m.node_s0)), m.node_s0.copy()
    for n in range(len(m.node_s0)):
        for k in range(2):
            d = m.node_dof[n, k]
            if d >= 0:
                u[n] += m.node_u[n, k] * q[d]
                du[n] += m.node_u[n, k] * v[d]
                S[n] += m.node_s[n, k] * q[d]
    return {"S": S, "u": u, "v": du}


def span_momentum(m: CableModel, span, f: dict[str, np.ndarray]) -> tuple[float, float]:
    """Axial momentum of a span's cable from nodal masses and velocities (kg m/s), and
    the sum of |m_n v_n| as its scale.

    Every consistent/lumped/average element matrix has row sums mu h / 2, so the nodal
    masses are those of the lumped mass; "paper" puts the span's mass on its interior
    nodes in equal parts.
    """
    S, vn = f["S"][span.nodes], f["v"][span.nodes]
    h = np.diff(S)
    if m.mass_scheme == "paper":
        mn = np.zeros(len(S))
        mn[1:-1] = m.mu * h.sum() / (len(S) - 2)
    else:
        mn = m.mu * 0.5 * (np.concatenate([h, [0.0]]) + np.concatenate([[0.0], h]))
    return float(mn @ vn), float(np.abs(mn * vn).sum())


def turned_state(m: CableModel, seed: int = 1) -> State:
    """A state with both wheels turned: W1 hauls 6 m of span a onto the wheel (its last
    element shrinks from 9.75 m to 3.75 m), W2 pays 0.5 m out into span b (its first
    element grows from 0.25 m to 0.75 m); small random displacements, O(1) m/s random
    velocities elsewhere."""
    rng = np.random.default_rng(seed)
    q = 1e-3 * rng.standard_normal(m.ndof)
    v = rng.standard_normal(m.ndof)
    q[m.dof_names.index("W1.theta")] = 6.0 / m.cfg.towing_wheel.radius
    q[m.dof_names.index("W2.theta")] = 0.5 / m.cfg.guide_wheel.radius
    a = rng.standard_normal(m.ndof)
    return State(t=0.0, q=q, v=v, a=a, r=np.zeros(m.ndof))


def test_no_remesh_inside_the_band():
    m = loop_model("lumped")
    z = np.zeros(m.ndof)
    assert m.after_step(State(t=0.0, q=z, v=z, a=z, r=z)) is None


@pytest.mark.parametrize("scheme", ["lumped", "consistent", "paper"])
def test_remesh_is_conservative(scheme):
    m = loop_model(scheme)
    st = turned_state(m)
    spans = {s.name: s for s in m.spans}
    before = nodal_fields(m, st.q, st.v)
    h_before = m.element_lengths(st.q)
    P_before = {s.name: span_momentum(m, s, before) for s in m.spans}
    s0_before = m.node_s0.copy()

    out = m.after_step(st)
    assert out is not None
    q, v, events = out[0], out[1], out[-1]
    after = nodal_fields(m, q, v)
    h_after = m.element_lengths(q)

    # span a (W1 side too short) and span b (W2 side too long) leave the band; the upper
    # span's wheel elements are 1.6 and 0.95 of 10 m, inside it relative to its mean
    assert sorted(e.span for e in events) == ["a", "b"]
    for e in events:
        s = spans[e.span]
        np.testing.assert_array_equal(e.before, h_before[s.elems])
        # equal elements after, same total length (mass) in the span
        assert np.ptp(h_after[s.elems]) <= tol.CABLE_MASS_RTOL * h_after[s.elems].mean()
        np.testing.assert_allclose(e.after, h_after[s.elems], rtol=tol.CABLE_MASS_RTOL)
        assert h_after[s.elems].sum() == pytest.approx(
            h_before[s.elems].sum(), rel=tol.CABLE_MASS_RTOL
        )
    # total cable mass
    assert m.mu * h_after.sum() == pytest.approx(m.mu * h_before.sum(), rel=tol.CABLE_MASS_RTOL)

    for s in m.spans:
        P0, scale = P_before[s.name]
        P1, _ = span_momentum(m, s, after)
        assert abs(P1 - P0) <= tol.MOMENTUM_RTOL * scale, (s.name, P0, P1)
        # the model's own bookkeeping agrees with this one
        P_model = m.channels(0.0, q, v, out[2])[f"spans/{s.name}/momentum"].value
        assert P_model == pytest.approx(P1, rel=1e-12, abs=1e-12)

        ends = s.nodes[[0, -1]]
        X0 = before["S"] + before["u"]
        X1 = after["S"] + after["u"]
        # end nodes: position in space, material coordinate and velocity untouched
        np.testing.assert_array_equal(X1[ends], X0[ends])
        np.testing.assert_array_equal(after["S"][ends], before["S"][ends])
        np.testing.assert_array_equal(after["v"][ends], before["v"][ends])
        inner = s.nodes[1:-1]
        if s.name not in {e.span for e in events}:
            # not remeshed: nothing moved
            np.testing.assert_array_equal(m.node_s0[inner], s0_before[inner])
            np.testing.assert_array_equal(q[s.dofs], st.q[s.dofs])
            np.testing.assert_array_equal(v[s.dofs], st.v[s.dofs])
            continue
        # the new nodes lie on the old deformed configuration X(S), piecewise linear
        Sb, Xb = before["S"][s.nodes], X0[s.nodes]
        np.testing.assert_allclose(
            X1[inner], np.interp(after["S"][inner], Sb, Xb), rtol=0, atol=tol.POSITION_ATOL
        )
        # the velocity is the interpolated field plus one uniform correction
        dv = after["v"][inner] - np.interp(after["S"][inner], Sb, before["v"][s.nodes])
        ev = next(e for e in events if e.span == s.name)
        np.testing.assert_allclose(dv, ev.momentum_correction, rtol=0, atol=1e-12)

    # body DOFs (carriages, wheels, vehicle) are not touched by a remesh
    bodies = [
        i for i, n in enumerate(m.dof_names) if "." in n and n.split(".")[1] in ("x", "theta")
    ]
    np.testing.assert_array_equal(q[bodies], st.q[bodies])
    np.testing.assert_array_equal(v[bodies], st.v[bodies])
    # the new mesh is inside the band: no second remesh of the same state
    assert m.after_step(State(t=0.0, q=q, v=v, a=out[2] if len(out) == 4 else st.a, r=st.r)) is None


def test_remesh_transfer_is_exact_for_a_linear_field():
    """A displacement and velocity linear in S along a span are reproduced exactly on
    the new mesh, with no momentum correction needed (the interpolation is exact)."""
    m = loop_model("lumped")
    st = turned_state(m)
    q, v = st.q.copy(), st.v.copy()
    f = nodal_fields(m, q, v)
    for s in m.spans:
        S = f["S"][s.nodes]
        u0, u1 = f["u"][s.nodes[[0, -1]]]
        v0, v1 = f["v"][s.nodes[[0, -1]]]
        lam = (S[1:-1] - S[0]) / (S[-1] - S[0])
        q[s.dofs] = u0 + lam * (u1 - u0)
        v[s.dofs] = v0 + lam * (v1 - v0)
    out = m.after_step(State(t=0.0, q=q, v=v, a=st.a, r=st.r))
    qn, vn, events = out[0], out[1], out[-1]
    g = nodal_fields(m, qn, vn)
    for e in events:
        s = next(x for x in m.spans if x.name == e.span)
        S = g["S"][s.nodes]
        lam = (S - S[0]) / (S[-1] - S[0])
        u_lin = g["u"][s.nodes[0]] + lam * (g["u"][s.nodes[-1]] - g["u"][s.nodes[0]])
        v_lin = g["v"][s.nodes[0]] + lam * (g["v"][s.nodes[-1]] - g["v"][s.nodes[0]])
        np.testing.assert_allclose(g["u"][s.nodes], u_lin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g["v"][s.nodes], v_lin, rtol=0, atol=1e-12)
        assert abs(e.momentum_correction) <= 1e-12


# -- remeshing in a run ----------------------------------------------------------------------


def tight_band_cfg() -> config.Config:
    return config.load(
        PAPER,
        [
            "mesh.elements_per_span=4",
            "mesh.remesh_band=[0.95, 1.05]",
            "solver.t_end=1.0",
            "output.every=1",
        ],
    )


def test_remesh_events_recorded_in_memory_and_in_hdf5(tmp_path):
    cfg = tight_band_cfg()
    mem = run(cfg)
    path = tmp_path / "r.h5"
    res = run(cfg, out=path)
    disk = read_run(path)
    assert disk.complete
    assert len(mem.remesh) >= 3  # span b (0.25 m elements) remeshes every few cm of travel
    for events in (res.remesh, disk.remesh):
        assert len(events) == len(mem.remesh)
        for a, b in zip(events, mem.remesh, strict=True):
            assert a["span"] == b["span"]
            assert a["time"] == pytest.approx(b["time"], abs=1e-12)
    # the element lengths: in memory for an in-memory run, in the file for a file run
    # (RunResult of a file run does not hold them: memory must not grow with the run)
    assert "lengths_before" not in res.remesh[0]
    for a, b in zip(disk.remesh, mem.remesh, strict=True):
        np.testing.assert_array_equal(a["lengths_before"], b["lengths_before"])
        np.testing.assert_array_equal(a["lengths_after"], b["lengths_after"])
    assert disk.units["conservation/cable_mass"] == "kg"

    d, t = mem.data, mem.time
    mass = d["conservation/cable_mass"]
    assert np.abs(mass - mass[0]).max() <= tol.CABLE_MASS_RTOL * mass[0]
    for e in mem.remesh:
        before, after = e["lengths_before"], e["lengths_after"]
        # the wheel element had left the band, the new one is uniform, same span mass
        lo, hi = cfg.mesh.remesh_band
        assert before.min() < lo * before.mean() or before.max() > hi * before.mean()
        assert np.ptp(after) <= tol.CABLE_MASS_RTOL * after.mean()
        assert after.sum() == pytest.approx(before.sum(), rel=tol.CABLE_MASS_RTOL)
        # recorded every step: the record at the event's time holds the new mesh
        k = int(np.argmin(np.abs(t - e["time"])))
        np.testing.assert_allclose(
            d[f"spans/{e['span']}/element_length"][k], after, rtol=tol.CABLE_MASS_RTOL
        )
    # remeshing often costs no accuracy in the audit
    assert abs(d["audit/residual"][-1]) <= tol.AUDIT_FRACTION * d["audit/input_work"][-1]
