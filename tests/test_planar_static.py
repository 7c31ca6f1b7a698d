"""Planar cable at rest and small vibrations about it, against exact solutions.

Issue 10, verifications 1, 2, 3 and 5 (docs/verification.md, section "Planar cable"):
the static sag and end tensions of a span between fixed points (Irvine's elastic
catenary), the force-extension slope of a sagging span (the exact catenary and Ernst's
equivalent modulus), the transverse modes of a taut string, and the symmetric in-plane
modes of a sagged cable (Irvine) across lambda^2; then the numbers that BRIEF section 6
quotes for the paper's rig.
"""

from __future__ import annotations

import math

import numpy as np
import planar_tolerances as tol
import pytest
from planar_systems import AREA, EA, fixed_span, towing_loop

from fem.planar_static import natural_modes, static_equilibrium
from studies.exact import planar as ex

G = 9.81
MU = 970.0 * AREA  # kg/m, exactly the model's rho A
W = MU * G  # N/m


def fitted_order(h, err):
    return float(np.polyfit(np.log(h), np.log(np.abs(err)), 1)[0])


def held_span(L, H, n, *, E=6.0e9, angle=0.0):
    """A span whose static horizontal tension is H: the reference length under T0 = H is
    the exact catenary's for that H, and its far end (a point mass) is held where the
    chord of length L puts it.  Returns (model, static state, exact catenary)."""
    ea = E * AREA
    lx, ly = L * math.cos(angle), L * math.sin(angle)
    cat = ex.elastic_catenary_from_tension(lx, ly, H, W, ea, n_ref=H)
    m = fixed_span(
        cat.length, n, end="mass", angle=angle, cable_kw={"pretension": H, "youngs_modulus": E}
    )
    st = static_equilibrium(m, hold=["B.x"], values={"B.x": L - cat.length})
    return m, st, cat


# ------------------------------------------------------- 1. static sag (elastic catenary)

SAG_MESHES = (16, 32, 64, 128, 256)


@pytest.mark.parametrize(
    "T0, angle", [(3500.0, 0.0), (1500.0, 0.0), (1500.0, 0.5)], ids=["3500N", "1500N", "inclined"]
)
def test_static_sag_against_elastic_catenary(T0, angle):
    """Anchors at the ends of the straight reference span; the exact solution is the
    elastic catenary with ds/dS = 1 + (N - T0)/EA of the same reference length."""
    L = 40.0
    cat = ex.elastic_catenary(L * math.cos(angle), L * math.sin(angle), L, W, EA, n_ref=T0)
    errs = []
    for n in SAG_MESHES:
        st = static_equilibrium(fixed_span(L, n, angle=angle, cable_kw={"pretension": T0}))
        s = st.spans["s"]
        errs.append(
            [
                s.sag / cat.sag() - 1.0,
                s.tension_start / cat.tension_start - 1.0,
                s.tension_end / cat.tension_end - 1.0,
            ]
        )
    errs = np.abs(np.array(errs))
    h = L / np.array(SAG_MESHES)
    for k in range(3):
        assert fitted_order(h, errs[:, k]) == pytest.approx(2.0, abs=tol.STATIC_ORDER_TOL)
    # the error at 256 elements is the lumped chain's quadrature error, derived in
    # docs/verification.md (planar 1): the constant, not only a bound
    # (Irvine's lambda^2 of an inclined span takes its horizontal extent)
    lam2 = ex.irvine_lambda2(W, L * math.cos(angle), cat.H, EA, cat.effective_length())
    derived = lam2 / (24.0 + 2.0 * lam2) * (h[-1] / L) ** 2
    margin = tol.CATENARY_CONSTANT_MARGIN
    assert np.all(derived / margin <= errs[-1]) and np.all(errs[-1] <= margin * derived)
    if T0 == 3500.0:  # the target, on the rig's validation pretension
        assert errs[-1].max() <= tol.CATENARY_RTOL_256


# -------------------------------------------------- 2. force-extension slope (Ernst)

ERNST_TENSIONS = (1000.0, 1500.0, 2000.0, 3000.0, 4000.0, 5000.0)


def condensed_stiffness(m, q, dof):
    """Static stiffness at one DOF with every other free DOF relaxed (N/m)."""
    _, _, _, K, _, _ = m.evaluate_all(0.0, q, np.zeros(m.ndof))
    K = K.toarray()
    e = m.dof_names.index(dof)
    i = [k for k in range(m.ndof) if k != e]
    return K[e, e] - K[e, i] @ np.linalg.solve(K[np.ix_(i, i)], K[i, e])


def test_force_extension_slope_against_exact_catenary_and_ernst():
    L, n = 40.0, 128
    rows = []
    for T in ERNST_TENSIONS:
        m, st, cat = held_span(L, T, n)
        k_model = condensed_stiffness(m, st.q, "B.x")
        # the slope of the model's own static solutions, by a central difference
        x0, dx = st.q[m.dof_names.index("B.x")], 1e-5
        R = [
            static_equilibrium(m, hold=["B.x"], values={"B.x": x0 + s * dx}, q0=st.q).reactions[
                "B.x"
            ]
            for s in (1, -1)
        ]
        k_fd = (R[0] - R[1]) / (2 * dx)
        k_exact = ex.catenary_slope(cat)
        k_ernst = ex.ernst_modulus(1.0, W, L, EA, T) * EA / cat.length
        rows.append((cat.sag() / L, k_model, k_fd, k_exact, k_ernst))
        assert st.reactions["B.x"] == pytest.approx(T, rel=tol.HELD_TENSION_RTOL)
    sag, k_model, k_fd, k_exact, k_ernst = map(np.array, zip(*rows, strict=True))
    assert np.allclose(k_fd, k_model, rtol=tol.SLOPE_FD_RTOL)
    assert np.abs(k_model / k_exact - 1).max() <= tol.SLOPE_RTOL_128
    # Ernst is the small-sag limit: its error is O((d/L)^2) (order 2 over the range) ...
    err_ernst = np.abs(k_ernst / k_exact - 1)
    assert fitted_order(sag, err_ernst) == pytest.approx(2.0, abs=tol.ERNST_ORDER_TOL)
    assert np.all(err_ernst <= tol.ERNST_SAG_COEFFICIENT * sag**2)
    # ... and the model follows Ernst there within the same bound
    assert np.all(np.abs(k_model / k_ernst - 1) <= tol.ERNST_SAG_COEFFICIENT * sag**2)


# ---------------------------------------------------------- 3. taut-string transverse modes


def transverse_fraction(m, shapes, M):
    wi = [k for k, nm in enumerate(m.dof_names) if nm.endswith(".w")]
    out = []
    for k in range(shapes.shape[1]):
        e = shapes[:, k] * (M @ shapes[:, k])
        out.append(e[wi].sum() / e.sum())
    return np.array(out)


@pytest.mark.parametrize("scheme", ["lumped", "consistent"])
def test_taut_string_transverse_modes(scheme):
    L, T0 = 40.0, 3500.0
    exact = ex.taut_string_frequency(np.arange(1, 4), T0, MU, L)
    meshes = (8, 16, 32, 64)
    errs = []
    for n in meshes:
        m = fixed_span(
            L, n, cable_kw={"pretension": T0}, env={"gravity": 0.0}, mesh={"mass_matrix": scheme}
        )
        q = np.zeros(m.ndof)
        f, shapes = natural_modes(m, q, k=3)
        _, _, _, _, _, M = m.evaluate_all(0.0, q, q)
        assert np.all(transverse_fraction(m, shapes, M) > 1 - 1e-12)  # decoupled from u
        errs.append(f / exact - 1)
    errs = np.abs(np.array(errs))
    h = L / np.array(meshes)
    for k in range(3):
        assert fitted_order(h, errs[:, k]) == pytest.approx(2.0, abs=tol.STATIC_ORDER_TOL)
    assert errs[-1, 0] <= tol.TAUT_STRING_RTOL_64


# --------------------------------------------------- 5. Irvine's symmetric in-plane modes


def symmetric(m, shape):
    w = shape[[k for k, nm in enumerate(m.dof_names) if nm.endswith(".w")]]
    return np.linalg.norm(w - w[::-1]) < np.linalg.norm(w + w[::-1])


@pytest.mark.parametrize("lambda2", [0.5, 4.0, 4 * math.pi**2, 100.0])
def test_irvine_symmetric_modes(lambda2):
    """Small vibrations about the sagged state of a shallow span (sag/L = 1e-3) between
    fixed points; lambda^2 set by EA, from below 1 to above the crossover 4 pi^2."""
    L, n, sag_ratio = 40.0, 128, 1e-3
    H = W * L / (8 * sag_ratio)
    E = lambda2 * H / (8 * sag_ratio) ** 2 / AREA
    m, st, cat = held_span(L, H, n, E=E)
    nod = m.nodal(st.q)
    dx, dy = np.diff(nod["x"]), np.diff(nod["y"])
    H_model = st.spans["s"].tension[0] * dx[0] / np.hypot(dx[0], dy[0])
    L_e = float(np.sum(np.hypot(dx, dy) ** 3 / dx**2))  # int (ds/dx)^3 dx
    l2 = ex.irvine_lambda2(W, L, H_model, E * AREA, L_e)
    assert l2 == pytest.approx(lambda2, rel=1e-3)
    f, shapes = natural_modes(m, st.q, k=8, hold=["B.x"])
    sym = np.array([symmetric(m, shapes[:, k]) for k in range(shapes.shape[1])])
    fs, fa = f[sym], f[~sym]
    for k in (1, 2):
        exact = ex.irvine_symmetric_frequency(l2, H_model, MU, L, k) / (2 * math.pi)
        assert fs[k - 1] == pytest.approx(exact, rel=tol.IRVINE_RTOL)
    # antisymmetric modes do not stretch the cable: the taut string's even modes
    assert fa[0] == pytest.approx(ex.taut_string_frequency(2, H_model, MU, L), rel=tol.IRVINE_RTOL)
    # below the crossover the first mode is symmetric, above it antisymmetric
    if abs(lambda2 - 4 * math.pi**2) > 1.0:
        assert sym[0] == (lambda2 < 4 * math.pi**2)


# ----------------------------------------------------------------- the paper's rig


@pytest.mark.parametrize(
    "T0, sag, ratio", [(1500.0, 0.29, 0.80), (3500.0, 0.12, 0.98)], ids=["1500N", "3500N"]
)
def test_rig_numbers_of_brief_section_6(T0, sag, ratio):
    """Sag of the upper run in the loop's static state and Ernst's E_eq/E of a 40 m span
    in air, to the digits the BRIEF quotes."""
    m = towing_loop(f"cable.pretension={T0}", "mesh.elements_per_span=64")
    st = static_equilibrium(m)
    assert st.spans["upper"].sag == pytest.approx(sag, abs=0.005)
    assert st.spans["upper"].sag == pytest.approx(W * 40.0**2 / (8 * T0), rel=tol.RIG_SAG_RTOL)
    # the submerged lower run floats: (rho_w A - mu) g = 0.067 N/m upward
    assert st.spans["a"].sag < 0.0
    m1, st1, cat = held_span(40.0, T0, 64)
    k = condensed_stiffness(m1, st1.q, "B.x")
    assert k * cat.length / EA == pytest.approx(ratio, abs=0.005)


def test_rig_first_transverse_mode():
    """BRIEF: c/(2L) = 1.58 Hz for the upper span at 3500 N.  The loop's eigenproblem
    without gravity gives it; with gravity the sag couples the span to the loop's axial
    motion and the wheels relieve the stretch (a span between fixed points would be
    raised by Irvine's lambda^2 = 0.24 to 1.59 Hz), measured 1.572 Hz."""
    out = {}
    for g in (0.0, 9.81):
        m = towing_loop("mesh.elements_per_span=64", f"environment.gravity={g}")
        st = static_equilibrium(m)
        f, shapes = natural_modes(m, st.q, k=6)
        _, _, _, _, _, M = m.evaluate_all(0.0, st.q, np.zeros(m.ndof))
        up = m.spans[m.span_index("upper")].dofs[1::2]
        frac = []
        for k in range(shapes.shape[1]):
            e = shapes[:, k] * (M @ shapes[:, k])
            frac.append(e[up].sum() / e.sum())
        out[g] = f[int(np.argmax(np.array(frac) > 0.5))]  # the lowest mostly in the span
    taut = ex.taut_string_frequency(1, 3500.0, MU, 40.0)
    assert out[0.0] == pytest.approx(1.58, abs=0.005)
    assert out[0.0] == pytest.approx(taut, rel=tol.TAUT_STRING_RTOL_64)
    assert out[9.81] == pytest.approx(taut, rel=tol.RIG_SAGGED_MODE_RTOL)


def test_free_vehicle_sinks_as_a_point_load_on_a_string():
    """A free vehicle 10 kg heavier than the water it displaces, 1 m from W2: a point load F
    on a taut string of spans L1 = 1 m and L2 = 39 m deflects it by F L1 L2 / (T L)."""
    m = towing_loop("vehicle.transverse=free", "vehicle.volume=1.19", "mesh.elements_per_span=32")
    st = static_equilibrium(m)
    F = (1200.0 - 1000.0 * 1.19) * G
    T = st.spans["a"].tension_start
    w = st.q[m.dof_names.index("vehicle.w")]
    # the floating lower run lifts it by its own (small) sag at the vehicle: removed by
    # comparing with the neutral vehicle
    m0 = towing_loop("vehicle.transverse=free", "mesh.elements_per_span=32")
    w0 = static_equilibrium(m0).q[m0.dof_names.index("vehicle.w")]
    assert w - w0 == pytest.approx(-F * 1.0 * 39.0 / (T * 40.0), rel=tol.POINT_LOAD_RTOL)


# ------------------------------------ the static solve: remeshing and a gravity ramp


def _wheel_elements_in_band(m, st):
    """Every moving span's wheel-side elements within the remesh band of its mean."""
    lo, hi = m.cfg.mesh.remesh_band
    for s in m.spans:
        S = st.spans[s.name].S
        h, h_nom = np.diff(S), (S[-1] - S[0]) / (len(S) - 1)
        for moving, k in ((s.moving_start, 0), (s.moving_end, -1)):
            if moving:
                assert lo * h_nom <= h[k] <= hi * h_nom, (s.name, k, h[k] / h_nom)


def test_static_state_on_a_fine_mesh_remeshes_at_the_wheels():
    """At 500 N the sag draws 9.7 mm of cable over W2 at rest, more than span b's (1 m)
    elements hold at 128 per span (7.8 mm): Newton took the end element to zero length
    and stopped ("every step ... leaves the domain").  Remeshed between iterates, the
    fine mesh converges, its wheel elements in the band, and the upper sag continues the
    coarse meshes' second-order sequence (which need no remesh)."""
    sags = {}
    for n in (16, 32, 64, 128):
        m = towing_loop("cable.pretension=500", f"mesh.elements_per_span={n}")
        st = static_equilibrium(m)
        _wheel_elements_in_band(m, st)
        sags[n] = st.spans["upper"].sag
    # successive differences fall by 4 (second order); the fine pair by 4 within 20 %
    # (the remeshed span b's elements are no longer the uniform ones of the coarse meshes,
    # but span b is 1 m of the loop's 82 m)
    r1 = (sags[32] - sags[16]) / (sags[64] - sags[32])
    r2 = (sags[64] - sags[32]) / (sags[128] - sags[64])
    assert r1 == pytest.approx(4.0, rel=0.1) and r2 == pytest.approx(4.0, rel=0.2)


def test_static_state_of_a_slack_loop_by_raising_gravity():
    """At 100 N the first Newton step from the straight cable (a 4.3 m sag) threw the
    element at W2 to zero length, although the state exists (sag 1.53 m: the sag pulls
    the carriages in).  The solve now raises the weights in steps; the same state comes
    out of an independent ramp: models built with gravity 1, 2, ..., 9.81 m/s^2, each
    solved from the last (its q0)."""
    n = "mesh.elements_per_span=16"
    st = static_equilibrium(towing_loop("cable.pretension=100", n))
    q = None
    for g in (1.0, 2.0, 3.5, 5.0, 7.0, 9.81):
        m = towing_loop("cable.pretension=100", n, f"environment.gravity={g}")
        ramp = static_equilibrium(m, q0=q)
        q = ramp.q
    assert st.spans["upper"].sag == pytest.approx(1.532, abs=1e-3)
    # both converged to 1e-12 of the force scale; the states agree to the solve's
    # resolution (the loop's slack carriages make q ill-conditioned: 1e-9 m, not 1e-12)
    assert np.abs(st.q - ramp.q).max() <= 1e-8
