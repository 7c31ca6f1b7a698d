"""Numba kernels of the axially moving Kelvin-Voigt element against hand-derived results.

The kernels are called on tiny flat arrays built here by hand (one element, a dense CSC
pattern of two or three DOFs), and the assembled CableModel of a 2-element bar with a tip
mass and of the towing loop is compared with matrices and forces written out by hand.
"""

from __future__ import annotations

from pathlib import Path

import cable_tolerances as tol
import numpy as np
import pytest

from fem import cable_kernels, config, kernels
from fem.cable_model import MASS_WEIGHTS, CableModel

ROOT = Path(__file__).resolve().parents[1]
TIP_MASS = ROOT / "data" / "examples" / "tip_mass.toml"
PAPER = ROOT / "data" / "paper.toml"

EA, ETAA, T0 = 1.362e6, 1.362e3, 3500.0  # N, N s, N
MU = 0.2202  # kg/m


class Element:
    """Flat arrays of one two-node element in a dense n x n CSC pattern.

    ``node_dof``/``node_u``/``node_s`` as in :mod:`fem.kernels`; the scatter map is built
    here from the definition (entry (a, c) of the local 4 x 4 matrix goes to row
    dof(a), column dof(c); dense CSC stores (row, col) at col * n + row).
    """

    def __init__(self, node_dof, node_u, node_s=None, node_s0=(0.0, 2.5)):
        self.node_dof = np.array(node_dof, dtype=np.int64)
        self.node_u = np.array(node_u, dtype=float)
        self.node_s = np.zeros((2, 2)) if node_s is None else np.array(node_s, dtype=float)
        self.node_s0 = np.array(node_s0, dtype=float)
        self.elem = np.array([[0, 1]], dtype=np.int64)
        self.n = int(self.node_dof.max()) + 1
        local = [(i, k) for i in range(2) for k in range(2)]  # local slot -> (node, k)
        scatter = -np.ones((1, 16), dtype=np.int64)
        for a, (ia, ka) in enumerate(local):
            for c, (ic, kc) in enumerate(local):
                ra, rc = self.node_dof[ia, ka], self.node_dof[ic, kc]
                if ra >= 0 and rc >= 0:
                    scatter[0, 4 * a + c] = rc * self.n + ra
        self.scatter = scatter

    def dense(self, data):
        return np.reshape(data, (self.n, self.n), order="F")

    def state(self, q, v):
        u, du, S, dS = kernels.node_fields(
            self.node_dof,
            self.node_u,
            self.node_s,
            self.node_s0,
            np.asarray(q, float),
            np.asarray(v, float),
        )
        return kernels.element_state(self.elem, u, du, S, dS)

    def mesh(self, slack=False, EA=EA, etaA=ETAA, T0=T0, mu=MU, scheme="lumped"):
        """The model's data with this element in it: the kernels the time loop runs
        (fem.cable_kernels) see only these arrays of it."""
        w, o = MASS_WEIGHTS[scheme]
        par = np.array([EA, etaA, T0, mu, float(slack), w, o, 0.0, 0.5, 1.5])
        return _template_mesh()._replace(
            elem=self.elem, node_dof=self.node_dof, node_u=self.node_u, node_s=self.node_s,
            node_s0=self.node_s0, scatter=self.scatter, par=par,
        )  # fmt: skip

    def _run(self, mesh, q, v):
        f, K, C, M = np.zeros(self.n), *(np.zeros(self.n * self.n) for _ in range(3))
        q, v = np.asarray(q, float), np.asarray(v, float)
        cable_kernels._assemble_element(mesh, 0, q, v, f, K, C, M)
        return f, K, C, M

    def assemble(self, q, v, *, slack=False, EA=EA, etaA=ETAA, T0=T0):
        f, K, C, _ = self._run(self.mesh(slack, EA, etaA, T0), q, v)
        h, dh, d, dd = self.state(q, v)
        eps = d[0] / h[0]
        N, _ = kernels.tension(eps, (dd[0] - eps * dh[0]) / h[0], EA, etaA, T0, slack)
        return f, self.dense(K), self.dense(C), N

    def mass(self, scheme, q=None, mu=MU):
        q = np.zeros(self.n) if q is None else q
        _, _, _, M = self._run(self.mesh(mu=mu, scheme=scheme), q, np.zeros(self.n))
        return self.dense(M)


def _template_mesh():
    """A model's data to take the element's arrays in (its other arrays are not read)."""
    return CableModel(config.load(TIP_MASS, ["mesh.elements_per_span=2"])).data


def bar_element(h=2.5):
    """Two material nodes, each moved by one DOF with coefficient 1."""
    return Element([[0, -1], [1, -1]], [[1.0, 0.0], [1.0, 0.0]], node_s0=(0.0, h))


def pulley_element(h=2.5, r=0.4):
    """Node 0 a material point (DOF 0); node 1 a tangent point on a fixed-axle pulley of
    radius r: u = q1 + r q2 (carriage, rotation), S = h - r q2 (material flows on)."""
    return Element(
        [[0, -1], [1, 2]], [[1.0, 0.0], [1.0, r]], node_s=[[0.0, 0.0], [0.0, -r]], node_s0=(0.0, h)
    )


def close(a, b, rtol=tol.KERNEL_RTOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.abs(b).max(), 1e-300)
    return np.abs(a - b).max() <= rtol * scale


B2 = np.array([[1.0, -1.0], [-1.0, 1.0]])


# -- stiffness, damping and force ------------------------------------------------------


@pytest.mark.parametrize("h", [0.25, 2.5, 10.0])
def test_element_tangents_at_rest(h):
    el = bar_element(h)
    f, K, C, N = el.assemble(np.zeros(2), np.zeros(2))
    assert close(K, EA / h * B2)
    assert close(C, ETAA / h * B2)
    # at rest only the pretension acts: it pulls node 0 forward and node 1 back
    assert N == pytest.approx(T0, rel=tol.KERNEL_RTOL)
    assert close(f, [-T0, T0])


def test_element_force_is_kelvin_voigt():
    h = 2.5
    el = bar_element(h)
    q, v = np.array([1.3e-3, 4.1e-3]), np.array([-0.7, 1.9])
    f, K, C, N = el.assemble(q, v)
    N_ref = T0 + EA * (q[1] - q[0]) / h + ETAA * (v[1] - v[0]) / h
    assert N == pytest.approx(N_ref, rel=tol.KERNEL_RTOL)
    assert close(f, N_ref * np.array([-1.0, 1.0]))
    # the tangents are the exact Jacobians here (h does not depend on q): check them
    # against f at perturbed states (f is linear in q and v, so differences are exact
    # up to round-off)
    dq = 1e-6
    for k in range(2):
        e = np.zeros(2)
        e[k] = dq
        fq, *_ = el.assemble(q + e, v)
        fv, *_ = el.assemble(q, v + e)
        assert close((fq - f) / dq, K[:, k], rtol=1e-6)
        assert close((fv - f) / dq, C[:, k], rtol=1e-6)


def test_moving_reference_length_strain_rate():
    """With material flowing over the pulley (dS != 0) the strain rate is d/dt (delta/h),
    not d(delta)/dt / h: checked against a central difference of eps(t) along the path."""
    r = 0.4
    el = pulley_element(h=2.5, r=r)
    q = np.array([2.0e-3, -1.0e-3, 0.5])  # theta = 0.5 rad: h = 2.5 - 0.2 = 2.3 m
    v = np.array([0.3, -0.2, 5.0])  # dh/dt = -r * 5 = -2 m/s
    # a large etaA makes the viscous part (and the moving-reference term in it) a sizeable
    # fraction of N, so that dropping the term fails the test
    etaA = 1e5
    f, K, C, N = el.assemble(q, v, etaA=etaA)
    h, dh, d, dd = (x[0] for x in el.state(q, v))
    assert h == pytest.approx(2.5 - r * q[2], rel=tol.KERNEL_RTOL)
    assert dh == pytest.approx(-r * v[2], rel=tol.KERNEL_RTOL)

    def eps(t):
        hh, _, dd_, _ = el.state(q + t * v, v)
        return dd_[0] / hh[0]

    step = 1e-6
    deps_fd = (eps(step) - eps(-step)) / (2 * step)
    N_ref = T0 + EA * eps(0.0) + etaA * deps_fd
    assert N == pytest.approx(N_ref, rel=tol.STRAIN_RATE_FD_RTOL)
    # the kernel's closed form (ddelta - eps dh) / h, and the size of the dh term
    deps = (dd - d / h * dh) / h
    assert deps == pytest.approx(deps_fd, rel=tol.STRAIN_RATE_FD_RTOL)
    assert abs(etaA * d / h * dh / h) > 1e3 * tol.STRAIN_RATE_FD_RTOL * abs(N)
    # generalised force: tension times d(delta)/dq = (-1, 1, r)
    assert close(f, N * np.array([-1.0, 1.0, r]))
    # symmetric tangent k b b^T with b = (-1, 1, r) and k = dN/d(delta) at fixed h, dh:
    # the carriage DOF q1 moves delta alone, so a difference in q1 measures it (N is
    # linear in delta: exact up to round-off)
    b = np.array([-1.0, 1.0, r])
    dq = 1e-7
    k_fd = (el.assemble(q + [0.0, dq, 0.0], v, etaA=etaA)[3] - N) / dq
    # closed form: EA / h plus the growing-element term -etaA dh / h^2 of deps
    assert k_fd == pytest.approx(EA / h - etaA * dh / h**2, rel=1e-6)
    assert close(K, k_fd * np.outer(b, b), rtol=1e-6)
    assert close(K, (EA / h - etaA * dh / h**2) * np.outer(b, b))
    assert close(C, etaA / h * np.outer(b, b))


def test_pure_material_flow_thins_the_strain():
    """Constant elongation while material flows in (ddelta = 0, dh > 0): the strain falls
    as eps dh / h, so the viscous force is negative."""
    r = 0.4
    el = pulley_element(h=2.0, r=r)
    w = -1.5  # rad/s, material flows into the element: dh/dt = -r w = 0.6 m/s
    q = np.array([0.0, 4.0e-3, 0.0])
    v = np.array([0.0, -r * w, w])  # du_1 = v1 + r w = 0: elongation constant
    f, K, C, N = el.assemble(q, v)
    h, eps = 2.0, 4.0e-3 / 2.0
    assert N == pytest.approx(T0 + EA * eps - ETAA * eps * (-r * w) / h, rel=tol.KERNEL_RTOL)
    assert N < T0 + EA * eps


# -- tension only ------------------------------------------------------------------------


def test_tension_only_element_is_slack_in_compression():
    h = 2.5
    el = bar_element(h)
    q = np.array([0.0, -2.0 * T0 * h / EA])  # compressed to -T0 beyond the unstrained state
    v = np.zeros(2)
    f, K, C, N = el.assemble(q, v, slack=False)
    assert N == pytest.approx(-T0, rel=1e-9)
    assert close(K, EA / h * B2)
    fs, Ks, Cs, Ns = el.assemble(q, v, slack=True)
    assert Ns == 0.0
    assert np.all(fs == 0.0)
    assert np.all(Ks == 0.0)
    assert np.all(Cs == 0.0)
    # slack by the viscous part alone: taut elastically, but shortening fast
    fs, Ks, Cs, Ns = el.assemble(np.zeros(2), np.array([0.0, -2.0 * T0 * h / ETAA]), slack=True)
    assert Ns == 0.0 and np.all(fs == 0.0) and np.all(Ks == 0.0)
    # in tension the option changes nothing
    q = np.array([0.0, -0.5 * T0 * h / EA])
    a = el.assemble(q, v, slack=False)
    b = el.assemble(q, v, slack=True)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert b[3] == pytest.approx(0.5 * T0, rel=1e-9)


def test_tension_law():
    N, N_el = kernels.tension(1e-3, 2.0, EA, ETAA, T0, False)
    assert N_el == pytest.approx(T0 + EA * 1e-3, rel=tol.KERNEL_RTOL)
    assert N == pytest.approx(T0 + EA * 1e-3 + ETAA * 2.0, rel=tol.KERNEL_RTOL)
    assert kernels.tension(-5e-3, 0.0, EA, ETAA, T0, True) == (0.0, 0.0)
    assert kernels.tension(-5e-3, 0.0, EA, ETAA, T0, False)[0] < 0.0


# -- mass ----------------------------------------------------------------------------------


def consistent_mass_by_quadrature(h, mu):
    """int_0^h mu N^T N dx with linear shape functions, 2-point Gauss (exact)."""
    x, w = np.polynomial.legendre.leggauss(2)
    xi = 0.5 * (x + 1.0)
    Nf = np.stack([1.0 - xi, xi])  # (2, n_gauss)
    return mu * h * 0.5 * (Nf * w) @ Nf.T


@pytest.mark.parametrize("h", [0.25, 2.5])
def test_element_mass_matrices(h):
    el = bar_element(h)
    lumped = el.mass("lumped")
    consistent = el.mass("consistent")
    average = el.mass("average")
    assert close(lumped, MU * h / 2.0 * np.eye(2))
    assert close(consistent, MU * h / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]]))
    assert close(consistent, consistent_mass_by_quadrature(h, MU))
    assert close(average, 0.5 * (lumped + consistent))
    # every scheme carries the element's mass mu h (rigid translation)
    for M in (lumped, consistent, average):
        assert np.ones(2) @ M @ np.ones(2) == pytest.approx(MU * h, rel=tol.KERNEL_RTOL)


def test_element_mass_follows_the_moving_reference_length():
    r = 0.4
    el = pulley_element(h=2.5, r=r)
    q = np.array([0.0, 0.0, 1.0])  # h = 2.1 m
    M = el.mass("consistent", q)
    g = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, r]])  # nodal velocities from (q0, q1, q2)
    ref = g.T @ (MU * 2.1 / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])) @ g
    assert close(M, ref)
    # rigid translation at unit speed, by the carriage or by the wheel alone
    for b in (np.array([1.0, 1.0, 0.0]), np.array([1.0, 0.0, 1.0 / r])):
        assert b @ M @ b == pytest.approx(MU * 2.1, rel=tol.KERNEL_RTOL)


# -- rigid motion ----------------------------------------------------------------------------


def test_rigid_motion_of_an_element_leaves_only_the_pretension():
    el = bar_element(2.5)
    f0, *_ = el.assemble(np.zeros(2), np.zeros(2))
    f, *_ = el.assemble(np.full(2, 0.37), np.full(2, -2.1))
    assert close(f, f0)
    assert close(f0, [-T0, T0])


def test_rigid_loop_rotation_strains_nothing():
    """All cable displacements s (wheels turned by s/r), moving at w: the continuum loop's
    internal forces are those at rest, though every wheel element changed its length."""
    cfg = config.load(PAPER, ["mesh.elements_per_span=4"])
    m = CableModel(cfg)
    r1, r2 = cfg.towing_wheel.radius, cfg.guide_wheel.radius

    def rigid(s):
        x = np.full(m.ndof, s)
        x[m.dof_names.index("W1.x")] = 0.0
        x[m.dof_names.index("W2.x")] = 0.0
        x[m.dof_names.index("W1.theta")] = s / r1
        x[m.dof_names.index("W2.theta")] = s / r2
        return x

    s, w = 0.3, 1.7
    q, v = rigid(s), rigid(w)
    h0, h = m.element_lengths(np.zeros(m.ndof)), m.element_lengths(q)
    assert np.abs(h - h0).max() == pytest.approx(s, rel=1e-9)  # the wheel elements moved
    ev0 = m.evaluate(0.0, np.zeros(m.ndof), np.zeros(m.ndof))
    ev = m.evaluate(0.0, q, v)
    assert np.abs(ev.f_int - ev0.f_int).max() <= tol.KERNEL_RTOL * T0
    # and those are pretension only: T0 on each carriage (twice: two spans per wheel)
    assert ev0.f_int[m.dof_names.index("W1.x")] == pytest.approx(2 * T0, rel=1e-12)
    ch = m.channels(0.0, q, v, np.zeros(m.ndof))
    N = np.concatenate([ch[f"spans/{s.name}/tension"].value for s in m.spans])
    assert np.abs(N - T0).max() <= tol.KERNEL_RTOL * T0


# -- the assembled model against hand-written global matrices ----------------------------------


@pytest.mark.parametrize("scheme", ["lumped", "consistent", "average"])
def test_two_element_tip_mass_bar_assembly(scheme):
    cfg = config.load(
        TIP_MASS,
        ["mesh.elements_per_span=2", f'mesh.mass_matrix="{scheme}"', "cable.retardation_time=1e-3"],
    )
    m = CableModel(cfg)
    assert m.dof_names == ("tip.x", "bar.1")
    c = cfg.cable
    L, m_tip, T = cfg.spans[0].length, cfg.bodies[1].mass, c.pretension
    h = L / 2
    k, cd = c.EA / h, c.etaA / h
    z = np.zeros(2)
    ev = m.evaluate(0.0, z, z)
    # order (tip, interior): the interior node sits between the anchor and the tip
    K_ref = k * np.array([[1.0, -1.0], [-1.0, 2.0]])
    assert close(ev.K.toarray(), K_ref)
    assert close(ev.C.toarray(), cd / k * K_ref)
    w, o = MASS_WEIGHTS[scheme]
    M_ref = c.mu * h * np.array([[w, o], [o, 2 * w]]) + np.diag([m_tip, 0.0])
    assert close(m.mass_matrix(z).toarray(), M_ref)
    # static equilibrium: the tip force holds the pretension
    assert close(ev.f_int, [T, 0.0])
    assert close(ev.f_ext, [T, 0.0])
    # a displaced, moving state: tension in each element, force = B^T N
    q, v = np.array([3e-3, 1e-3]), np.array([0.4, -0.2])
    ev = m.evaluate(0.0, q, v)
    N1 = T + c.EA * q[1] / h + c.etaA * v[1] / h
    N2 = T + c.EA * (q[0] - q[1]) / h + c.etaA * (v[0] - v[1]) / h
    assert close(ev.f_int, [N2, N1 - N2])
