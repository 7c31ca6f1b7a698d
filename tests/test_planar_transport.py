"""Transport of material through a planar span: the remesh transfer and the artificial
damping it adds to a transverse mode (issue 10, verification 7), and the ALE road.

The damping runs use the Python prototype of the time loop (tests/planar_prototype.py,
HHT with alpha = 0, which adds no damping of its own) on a belt over two pulleys.
"""

from __future__ import annotations

import math

import numpy as np
import planar_tolerances as tol
import pytest
from planar_prototype import ale_string_frequencies, transport_damping
from planar_systems import moving_span

from fem import planar_kernels as pk
from studies.exact import planar as ex


def fitted_order(h, err):
    return float(np.polyfit(np.log(h), np.log(np.abs(err)), 1)[0])


def turned_belt(n, transfer="cubic", momentum=False, shift=0.51):
    """A belt whose wheels turned by ``shift`` elements (the span 's' is out of band),
    material moving at V, a smooth transverse field and axial strain on span 's'."""
    m = moving_span(
        40.0,
        n,
        cable_kw={"pretension": 3500.0},
        env={"gravity": 0.0},
        mesh={"transverse_transfer": transfer, "transverse_momentum": momentum},
    )
    L, h, r, V = 40.0, 40.0 / n, 0.4, 12.0
    q, v, a = np.zeros(m.ndof), np.zeros(m.ndof), np.zeros(m.ndof)
    for b in ("in", "out"):
        q[m.dof_names.index(f"{b}.theta")] = shift * h / r
        v[m.dof_names.index(f"{b}.theta")] = V / r
    for s in m.spans:
        S = m.node_s0[s.nodes][1:-1]
        x = S + shift * h
        q[s.dofs[0::2]] = shift * h + 1e-3 * np.sin(2 * np.pi * x / L)  # axial strain
        v[s.dofs[0::2]] = V
        if s.name == "s":
            k, g, dg = np.pi / L, 1 + 0.3 * np.cos(x / 7), -0.3 / 7 * np.sin(x / 7)
            w_x = 0.01 * (k * np.cos(k * x) * g + np.sin(k * x) * dg)
            q[s.dofs[1::2]] = 0.01 * np.sin(k * x) * g
            # the material velocity of a field w(x, t): w_t + V w_x
            v[s.dofs[1::2]] = 0.2 * np.sin(k * x) + V * w_x
            a[s.dofs[1::2]] = -2.0 * np.sin(k * x)
    return m, q, v, a


def test_remesh_conserves_mass_and_axial_momentum_and_keeps_the_ends():
    m, q, v, a = turned_belt(16)
    s = m.spans[0]
    f0 = m.nodal(q, v)
    L0 = sum(np.diff(f0["S"][sp.nodes]).sum() for sp in m.spans)
    P0 = pk._span_momenta(m.data, 0, q, v)
    ends = {k: f0[k][s.nodes[[0, -1]]].copy() for k in ("x", "y", "S")}
    events = np.zeros((4, pk.N_EVENT))
    n_ev = pk.after_step(m.data, 0.0, q, v, a, events, 0, 7, np.zeros(1, np.int64))
    assert n_ev >= 1 and events[0, 0] == 7 and events[0, 1] == 0
    f1 = m.nodal(q, v)
    S1 = f1["S"][s.nodes]
    assert np.allclose(np.diff(S1), (S1[-1] - S1[0]) / 16, rtol=1e-12)
    L1 = sum(np.diff(f1["S"][sp.nodes]).sum() for sp in m.spans)
    assert L1 == pytest.approx(L0, rel=tol.REMESH_MASS_RTOL)
    P1 = pk._span_momenta(m.data, 0, q, v)
    assert P1[0] == pytest.approx(P0[0], rel=tol.REMESH_MOMENTUM_RTOL)
    assert events[0, 6] == pytest.approx(events[0, 7], rel=tol.REMESH_MOMENTUM_RTOL)
    for k, val in ends.items():
        assert np.array_equal(f1[k][s.nodes[[0, -1]]], val)


@pytest.mark.parametrize("momentum", [False, True])
def test_transverse_momentum_across_a_remesh(momentum):
    """Exact with the uniform correction; without it, to O(h^2) relative (the end
    elements' chord slopes), fitted over 16..64 elements."""
    errs = []
    meshes = (16, 32, 64)
    for n in meshes:
        m, q, v, a = turned_belt(n, momentum=momentum)
        Pw0 = pk._span_momenta(m.data, 0, q, v)[1]
        pk.after_step(m.data, 0.0, q, v, a, np.zeros((4, pk.N_EVENT)), 0, 1, np.zeros(1, np.int64))
        errs.append(pk._span_momenta(m.data, 0, q, v)[1] / Pw0 - 1)
    if momentum:
        assert np.abs(errs).max() <= tol.REMESH_MOMENTUM_RTOL
    else:
        assert fitted_order(40.0 / np.array(meshes), errs) >= tol.CUBIC_MOMENTUM_ORDER_MIN


@pytest.mark.parametrize("transfer, order", [("linear", 2.0), ("cubic", 4.0)])
def test_transverse_transfer_order(transfer, order):
    """Interpolation error of the transverse displacement at the new nodes against the
    smooth field it samples: O(h^2) linear, O(h^4) cubic (measured 2.0 and 4.5)."""
    L = 40.0
    errs = []
    meshes = (16, 32, 64, 128)
    for n in meshes:
        m, q, v, a = turned_belt(n, transfer=transfer)
        s = m.spans[0]
        shift = 0.51 * L / n
        pk.after_step(m.data, 0.0, q, v, a, np.zeros((4, pk.N_EVENT)), 0, 1, np.zeros(1, np.int64))
        f = m.nodal(q, v)
        x = m.node_s0[s.nodes][1:-1] + shift  # the new nodes' material, in space at rest
        exact = 0.01 * np.sin(np.pi * x / L) * (1 + 0.3 * np.cos(x / 7))
        errs.append(np.abs(f["w"][s.nodes][1:-1] - exact).max())
    assert fitted_order(L / np.array(meshes), errs) >= order - 0.3


def test_cubic_transfer_is_exact_for_cubics_on_an_uneven_grid():
    """4-point Lagrange reproduces any cubic (the end stencils too), on an uneven grid, for
    every field at once; a quartic is not reproduced (the test could fail).  Round-off:
    weights of size ~1 times values of size ~1e3 (x up to 10), so 1e-10 absolute."""
    rng = np.random.default_rng(3)
    S = np.sort(np.concatenate([[0.0, 10.0], rng.uniform(0.0, 10.0, 19)]))
    S_new = np.sort(rng.uniform(0.0, 10.0, 40))
    cubics = [np.polynomial.Polynomial(rng.normal(size=4)) for _ in range(3)]
    F = np.array([c(S) for c in cubics])
    out = pk.transfer_fields(S, F, S_new, True)
    for k, c in enumerate(cubics):
        assert np.abs(out[k] - c(S_new)).max() < 1e-10
        assert np.array_equal(out[k], pk.transfer(S, F[k], S_new, True))  # one field alone
    quartic = np.polynomial.Polynomial([0, 0, 0, 0, 1.0])
    one = pk.transfer(S, quartic(S), S_new, True)
    assert np.abs(one - quartic(S_new)).max() > 1e-6


def test_remesh_uses_the_material_velocity_at_tangent_points():
    """At a tangent point the node has no transverse DOF (w = 0) but the material there
    slides along the sloped end element at (dh/dt / h) w of its neighbour; the transfer
    interpolates that (a second implementation of the documented algorithm)."""
    m, q, v, a = turned_belt(16)
    s = m.spans[0]
    f = m.nodal(q, v)
    S, w, dw = f["S"][s.nodes], f["w"][s.nodes], f["dw"][s.nodes].copy()
    dh0, dh1 = (
        f["dS"][s.nodes][1] - f["dS"][s.nodes][0],
        f["dS"][s.nodes][-1] - f["dS"][s.nodes][-2],
    )
    dw[0] = dh0 * w[1] / (S[1] - S[0])
    dw[-1] = dh1 * w[-2] / (S[-1] - S[-2])
    S_new = np.linspace(S[0], S[-1], 17)[1:-1]
    expect = pk.transfer(S, dw, S_new, True)
    pk.after_step(m.data, 0.0, q, v, a, np.zeros((4, pk.N_EVENT)), 0, 1, np.zeros(1, np.int64))
    assert np.allclose(v[s.dofs[1::2]], expect, rtol=0, atol=1e-14)
    assert abs(dw[0]) > 1e-3  # the material at the wheel does move transversely


# ------------------------------------------------------- artificial damping (verification 7)


def test_transport_damping_cubic_64_elements():
    """Issue 10, verification 7: v/c = 0.1, alpha = 0, no physical damping, 50 periods:
    the first mode's damping ratio at 64 elements is at most 1e-5 (measured 4.2e-7)."""
    r = transport_damping(64, transfer="cubic", periods=50, steps_per_period=100)
    assert r.remeshes > 1000
    assert abs(r.damping_ratio) <= tol.TRANSPORT_DAMPING_64
    # the frequency: Wickert & Mote's, less the trapezoidal rule's (omega dt)^2 / 12 and
    # the mesh's O(h^2) dispersion
    assert r.frequency == pytest.approx(r.exact_frequency, rel=tol.TRANSPORT_FREQUENCY_RTOL)


@pytest.mark.slow
def test_transport_damping_orders():
    """Linear transfer: O(h) damping (measured 1.2e-3 at 64: fails the target); cubic:
    O(h^3..4)."""
    meshes = (32, 64, 128)
    for transfer, lo, hi in (("linear", 0.8, 1.2), ("cubic", 2.5, 5.0)):
        z = [transport_damping(n, transfer=transfer, periods=50).damping_ratio for n in meshes]
        assert all(x > 0 for x in z)
        order = fitted_order(40.0 / np.array(meshes), z)
        assert lo <= order <= hi
    assert z[1] <= tol.TRANSPORT_DAMPING_64


# ------------------------------------------------------------------------ the ALE road


@pytest.mark.parametrize("ratio", [0.1, 0.3, 0.66])
def test_ale_gyroscopic_eigenproblem(ratio):
    """Fixed mesh with convective terms: conservative (purely imaginary eigenvalues) and
    second order against Wickert & Mote, but the matrices are not symmetric."""
    c, L = 126.07, 40.0
    V = ratio * c
    exact = ex.moving_string_frequency(np.arange(1, 4), c, V, L)
    errs = []
    meshes = (32, 64, 128)
    for N in meshes:
        om, re = ale_string_frequencies(N, c, V, L)
        assert re <= 1e-9 * om[0]
        errs.append(om[:3] / exact - 1)
    errs = np.abs(np.array(errs))
    assert fitted_order(L / np.array(meshes), errs[:, 0]) == pytest.approx(2.0, abs=0.05)
    assert errs[-1, 0] <= 1e-4
    assert math.isfinite(errs[-1, 2])
