"""Issue 24: the Morison added mass of the submerged cable (docs/theory.md, 5.12).

The added mass ``m_a = C_a rho_w pi d^2 / 4`` per length (BRIEF 7: 0.227 kg/m for the
paper's rope, C_a = 1) of a submerged span multiplies the material acceleration normal
to the span (and, with ``cable.added_mass_tangential``, along it).  The references are
the exact strings of mass m + m_a: fixed-fixed (f_n = n / (2L) sqrt(T / (m + m_a))) and
axially moving (Wickert and Mote with c_w^2 = T / (m + m_a)).
"""

from __future__ import annotations

import math

import numpy as np
import planar_tolerances as tol
import pytest
from planar_systems import AREA, PAPER, fixed_span

from fem import config
from fem.planar_model import PlanarModel
from fem.planar_static import natural_modes
from solvers.loop import Integrator, Settings
from studies.exact import planar as ex
from studies.verification.common import fitted_order
from studies.verification.planar_moving import moving_string
from studies.verification.planar_study import lumped_moving_dispersion

D = 0.017  # m, the paper's rope (cable.diameter)
MA = 1000.0 * math.pi * D**2 / 4.0  # kg/m, C_a = 1 in fresh water: 0.227 (BRIEF 7)
MU = 970.0 * AREA  # kg/m, the rope's own mass (density times area, as fem.config)


def test_rig_added_mass_is_the_briefs():
    """BRIEF 7: 0.227 kg/m on the submerged lower run (spans a and b), as much as the rope's
    0.220, for a factor 0.70 on its transverse frequencies; none on the upper run in air,
    and half of it on a lower run half under water."""
    cfg = config.load(PAPER, ["cable.kinematics=planar", "mesh.elements_per_span=4"])
    m = PlanarModel(cfg)
    ma = m.added_mass()
    for s, want in (("a", 0.227), ("b", 0.227), ("upper", 0.0)):
        assert ma[m.span_index(s), 1] == pytest.approx(want, abs=5e-4)
        assert ma[m.span_index(s), 0] == 0.0  # no tangential added mass by default
    assert math.sqrt(m.mu / (m.mu + ma[m.span_index("a"), 1])) == pytest.approx(0.70, abs=5e-3)
    half = PlanarModel(
        config.load(
            PAPER,
            ["cable.kinematics=planar", "mesh.elements_per_span=4", "tank.lower_submerged=0.5"],
        )
    )
    assert half.added_mass()[half.span_index("a"), 1] == pytest.approx(0.5 * MA, rel=1e-14)


@pytest.mark.parametrize("scheme", ["lumped", "consistent"])
def test_fixed_submerged_span_is_the_string_of_mass_m_plus_ma(scheme):
    """A taut span between two anchors, fully under water, no gravity (no buoyancy, so no
    sag): its first three transverse frequencies converge to the exact string of mass
    m + m_a at the scheme's second order, and the finest mesh is within the dry span's
    bound of the taut-string test (tests/test_planar_static.py)."""
    L, T0 = 40.0, 3500.0
    exact = ex.taut_string_frequency(np.arange(1, 4), T0, MU + MA, L)
    meshes = (8, 16, 32, 64)
    errs = []
    for n in meshes:
        m = fixed_span(
            L,
            n,
            submerged=1.0,
            cable_kw={"pretension": T0},
            env={"gravity": 0.0},
            mesh={"mass_matrix": scheme},
        )
        f, _ = natural_modes(m, np.zeros(m.ndof), k=3)
        errs.append(np.abs(f / exact - 1))
    errs = np.array(errs)
    h = L / np.array(meshes)
    for k in range(3):
        assert fitted_order(h, errs[:, k]) == pytest.approx(2.0, abs=tol.STATIC_ORDER_TOL)
    assert errs[-1, 0] <= tol.TAUT_STRING_RTOL_64


def split_modes(m, k):
    """The lowest k modes of a span at rest, split into transverse and axial by where their
    kinetic energy is (all of it in w, or all in u: a straight span couples neither)."""
    q = np.zeros(m.ndof)
    f, V = natural_modes(m, q, k=k)
    _, _, _, _, _, M = m.evaluate_all(0.0, q, q)
    w = np.array([nm.endswith(".w") for nm in m.dof_names])
    e = V * (M @ V)
    frac = e[w].sum(axis=0) / e.sum(axis=0)
    assert np.all((frac > 1 - 1e-9) | (frac < 1e-9))
    return f[frac > 0.5], f[frac < 0.5]


def test_added_mass_coefficient_scales_the_transverse_frequencies_only():
    """C_a = 0.5 on a submerged span: the transverse frequencies are the dry span's times
    sqrt(m / (m + m_a / 2)) to round-off (the same K, and M scaled on the w DOFs); the
    axial ones do not move (no tangential added mass by default)."""
    dry = fixed_span(40.0, 16, cable_kw={"pretension": 3500.0}, env={"gravity": 0.0})
    wet_kw = {"pretension": 3500.0, "added_mass_normal": 0.5}
    wet = fixed_span(40.0, 16, submerged=1.0, cable_kw=wet_kw, env={"gravity": 0.0})
    tr_dry, ax_dry = split_modes(dry, 20)
    tr_wet, ax_wet = split_modes(wet, 20)
    assert len(tr_dry) == len(tr_wet) == 15  # all of them: 15 interior nodes
    # round-off of the eigen-solve (shift-invert Lanczos): 1e-10
    assert np.allclose(tr_wet / tr_dry, math.sqrt(MU / (MU + 0.5 * MA)), rtol=1e-10, atol=0)
    assert np.allclose(ax_wet, ax_dry, rtol=1e-10, atol=0)


def test_tangential_added_mass_slows_the_axial_modes():
    """``cable.added_mass_tangential = 0.5``: the axial frequencies of the submerged span
    fall by sqrt(m / (m + m_t)) to round-off, the transverse ones stay."""
    kw = {"pretension": 3500.0, "added_mass_normal": 0.0}
    dry = fixed_span(40.0, 8, cable_kw=kw, env={"gravity": 0.0})
    wet_kw = kw | {"added_mass_tangential": 0.5}
    wet = fixed_span(40.0, 8, submerged=1.0, cable_kw=wet_kw, env={"gravity": 0.0})
    tr_dry, ax_dry = split_modes(dry, 12)  # of 14 DOFs (the solver takes at most n - 2)
    tr_wet, ax_wet = split_modes(wet, 12)
    assert len(tr_dry) == len(tr_wet) == 7 and len(ax_dry) == len(ax_wet) == 5
    assert np.allclose(tr_wet, tr_dry, rtol=1e-10, atol=0)
    assert np.allclose(ax_wet / ax_dry, math.sqrt(MU / (MU + 0.5 * MA)), rtol=1e-10, atol=0)


@pytest.mark.parametrize("scheme", ["lumped", "consistent"])
@pytest.mark.parametrize("fraction", [0.0, 0.4, 1.0])
def test_partly_submerged_span_carries_m_L_plus_ma_L_submerged(scheme, fraction):
    """The transverse mass of a span is m L + m_a L_sub with L_sub = f L (the submerged
    fraction, smeared over the span as its buoyancy and drag are).  The sum of the mass
    matrix over the w DOFs is (m + m_a f) h (N - 2 + 2 w), the end elements having only
    their interior node's diagonal w (the anchors have no DOF), to round-off; so it is
    m L + m_a f L within the mesh's resolution, two elements' mass."""
    from fem.cable_model import MASS_WEIGHTS

    L, n = 30.0, 12
    m = fixed_span(L, n, submerged=fraction, mesh={"mass_matrix": scheme})
    _, _, _, _, _, M = m.evaluate_all(0.0, np.zeros(m.ndof), np.zeros(m.ndof))
    w = [k for k, nm in enumerate(m.dof_names) if nm.endswith(".w")]
    total = M.toarray()[np.ix_(w, w)].sum()
    h = L / n
    mw = MASS_WEIGHTS[scheme][0]
    assert total == pytest.approx((MU + MA * fraction) * h * (n - 2 + 2 * mw), rel=1e-12)
    assert abs(total - (MU * L + MA * fraction * L)) <= (MU + MA * fraction) * 2 * h


def test_added_mass_is_in_the_audits_kinetic_energy():
    """The paper loop in water: span a's interior nodes moving across at 1 m/s carry the
    kinetic energy 1/2 (m + m_a) (N - 1) h (lumped mass; the lower run is submerged)."""
    cfg = config.load(
        PAPER, ["cable.kinematics=planar", "mesh.elements_per_span=8", 'mesh.mass_matrix="lumped"']
    )
    m = PlanarModel(cfg)
    q = np.zeros(m.ndof)
    v = np.zeros(m.ndof)
    a = m.spans[m.span_index("a")]
    v[a.dofs[1::2]] = 1.0
    e, _ = m.audit_dicts(0.0, q, v)
    h = (cfg.tank.length - cfg.tank.vehicle_start) / 8
    assert e["kinetic"] == pytest.approx(0.5 * (cfg.cable.mu + MA) * 7 * h, rel=1e-12)


def test_audit_power_identity_with_added_mass_in_both_directions():
    """dE/dt along the motion equals the sum of the powers (tests/test_planar_kernels.py's
    identity) with C_a = 1.5 and C_t = 0.4 on a system with every kind of node, a fully and
    a partly submerged span (s2, 0.4 under water, ends on a pulley's tangent point: the
    water's kinetic energy leaves with the material, in the flux); the kinetic energy is
    1/2 v^T M v, M the dry one scaled per span and direction by (mu + f m_a) / mu."""
    from planar_systems import mixed_system

    rng = np.random.default_rng(24)
    kw = {"added_mass_normal": 1.5, "added_mass_tangential": 0.4}
    m = mixed_system(5, cable_kw=kw, mesh={"mass_matrix": "average"})
    q, v = rng.normal(size=m.ndof) * 1e-2, rng.normal(size=m.ndof) * 0.3
    t = 0.2
    f_int, f_ext, _, _, _, M = m.evaluate_all(t, q, v)
    a = np.linalg.solve(M.toarray(), f_ext - f_int)

    def stored(tau):
        e, _ = m.audit_dicts(t + tau, q + tau * v + 0.5 * tau**2 * a, v + tau * a)
        return sum(e.values())

    def central(dt):
        return (stored(dt) - stored(-dt)) / (2 * dt)

    # Richardson-combined central differences, as tests/test_planar_kernels.py
    dEdt = (4.0 * central(5e-7) - central(1e-6)) / 3.0
    e, p = m.audit_dicts(t, q, v)
    assert p["flux"] != 0.0
    assert dEdt == pytest.approx(sum(p.values()), rel=tol.POWER_IDENTITY_RTOL)
    # the audit's kinetic energy (its own loop) is 1/2 v^T M v of evaluate's mass matrix
    Mw = M.toarray()
    assert e["kinetic"] == pytest.approx(0.5 * v @ Mw @ v, rel=1e-12)  # round-off of the sums
    # and M is the dry one with each span's element masses scaled by (mu + f m) / mu per
    # direction: on the span-interior DOFs (axial at even offsets, transverse at odd), row
    # by row (the bodies' DOFs, where spans meet, are left out)
    _, _, _, _, _, M_dry = mixed_system(
        5, cable_kw={"added_mass_normal": 0.0}, mesh={"mass_matrix": "average"}
    ).evaluate_all(t, q, v)
    Md = M_dry.toarray()
    scale = np.ones(m.ndof)
    ma = m.added_mass()
    for k, sp in enumerate(m.spans):
        scale[sp.dofs[0::2]] += ma[k, 0] / m.mu
        scale[sp.dofs[1::2]] += ma[k, 1] / m.mu
    inner = np.arange(m.n_body, m.ndof)
    got, want = Mw[np.ix_(inner, inner)], (scale[:, None] * Md)[np.ix_(inner, inner)]
    # round-off: the added term is assembled apart from the cable's, a few ulps
    assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max()
    assert np.abs(got - Md[np.ix_(inner, inner)]).max() > 0.1 * np.abs(want).max()


def test_planar_run_in_water_with_added_mass_closes_its_audit():
    """The validation loop in water, 0.6 s at 8 elements: dE/dt = sum of the powers,
    with the water's kinetic energy stored and carried over the wheels (the flux)."""
    cfg = config.load(
        PAPER,
        [
            "mesh.elements_per_span=8",
            "solver.t_end=0.6",
            "output.every=5",
            "cable.kinematics=planar",
            "cable.added_mass_tangential=0.3",  # the axial term and its flux too
        ],
    )
    model = PlanarModel(cfg)
    assert model.added_mass()[model.span_index("a"), 1] == pytest.approx(MA, rel=1e-14)
    integ = Integrator(model, Settings.from_config(cfg))
    for chunk in integ.chunks():
        if chunk.status:
            raise integ.error(chunk)
    work = np.abs(integ.aud.work).sum()
    assert abs(integ.audit_residual()) <= tol.LOOP_AUDIT_FRACTION * work


@pytest.mark.parametrize("speed", [0.3])
def test_moving_submerged_string_is_wickert_mote_with_m_plus_ma(speed):
    """The belt's span s under water (no gravity, no drag: the added mass alone), material
    moving at v = 0.3 c_w: the first three frequencies converge at second order to the
    material-model exact n pi / L (c_w^2 - v^2) / c_w, c_w^2 = T / (m + m_a), with the
    lumped mass's predicted dispersion constant.  The dry string's frequencies are
    sqrt((m + m_a) / m) = 1.43 times higher, far outside the bound."""
    runs = [moving_string(n, speed, periods=3, submerged=1.0) for n in (32, 64)]
    T0 = 3500.0
    for r in runs:
        assert r.c == pytest.approx(math.sqrt(T0 / (MU + MA)), rel=1e-14)
        exact = ex.added_mass_moving_string_frequency(r.modes, T0, MU, MA, r.V, r.L, "material")
        assert np.allclose(r.exact, exact, rtol=1e-12)
    h = [r.h for r in runs]
    for k in range(3):
        err = [r.errors[k] for r in runs]
        assert fitted_order(h, err) == pytest.approx(2.0, abs=tol.MOVING_ORDER_TOL)
    pred = lumped_moving_dispersion(runs[-1].modes, 64, speed)
    assert np.abs(runs[-1].errors / pred - 1).max() <= tol.LUMPED_MOVING_PREDICTION_RTOL


def test_exact_moving_string_models_agree_at_rest_and_with_no_added_mass():
    """The two exact frequencies of studies.exact.planar: equal at v = 0 (the string of
    m + m_a) and equal to Wickert and Mote when m_a = 0; at the rig's 4 m/s and 1500 N
    they differ by m_a v^2 / T (1 + m / (2 (m + m_a))) ~ 3e-3."""
    T, L = 1500.0, 30.0
    n = np.arange(1, 4)
    a = ex.added_mass_moving_string_frequency(n, T, MU, MA, 0.0, L, "material")
    b = ex.added_mass_moving_string_frequency(n, T, MU, MA, 0.0, L, "local")
    assert np.allclose(a, b, rtol=1e-15)
    assert np.allclose(a, 2 * math.pi * ex.taut_string_frequency(n, T, MU + MA, L), rtol=1e-14)
    c = math.sqrt(T / MU)
    for model in ("material", "local"):
        got = ex.added_mass_moving_string_frequency(n, T, MU, 0.0, 20.0, L, model)
        assert np.allclose(got, ex.moving_string_frequency(n, c, 20.0, L), rtol=1e-14)
    v = 4.0
    mat = ex.added_mass_moving_string_frequency(1, T, MU, MA, v, L, "material")
    loc = ex.added_mass_moving_string_frequency(1, T, MU, MA, v, L, "local")
    lead = MA * v * v / T * (1 + MU / (2 * (MU + MA)))
    assert loc / mat - 1 == pytest.approx(lead, rel=0.02)  # second order in v^2 / c^2 left


def test_vehicle_added_mass_enters_the_dynamics_and_the_feedforward():
    """vehicle.added_mass = 300 kg: the vehicle's axial mass and the feed-forward's M_eff
    both grow by 300 kg, in the axial and the planar model (and the 8-DOF model's M_eff);
    a free vehicle's transverse mass and its weight do not take it."""
    from fem.cable_model import CableModel
    from fem.paper_model import effective_mass

    base = config.load(PAPER, ["mesh.elements_per_span=4"])
    more = config.load(PAPER, ["mesh.elements_per_span=4", "vehicle.added_mass=300.0"])
    assert effective_mass(more) - effective_mass(base) == pytest.approx(300.0, rel=1e-12)
    for extra in ([], ["cable.kinematics=planar", 'vehicle.transverse="free"']):
        m0 = (PlanarModel if extra else CableModel)(config.load(PAPER, [*base_over(), *extra]))
        m1 = (PlanarModel if extra else CableModel)(
            config.load(PAPER, [*base_over(), *extra, "vehicle.added_mass=300.0"])
        )
        x = m0.dof_names.index("vehicle.x")
        assert m1.m_diag[x] - m0.m_diag[x] == pytest.approx(300.0, rel=1e-12)
        (l0,), (l1,) = m0.torque.values(), m1.torque.values()
        assert l1.effective_mass - l0.effective_mass == pytest.approx(300.0, rel=1e-12)
        if extra:
            w = m0.dof_names.index("vehicle.w")
            assert m1.m_diag[w] == m0.m_diag[w] == 1200.0
            assert m1.f_grav[w] == m0.f_grav[w]


def base_over():
    return ["mesh.elements_per_span=4"]


@pytest.mark.parametrize(
    "key", ["cable.added_mass_normal", "cable.added_mass_tangential", "vehicle.added_mass"]
)
def test_negative_added_mass_is_refused_naming_the_key(key, tmp_path):
    """Library: ValueError naming the key; command line: one ``error:`` line, exit 2, no
    file written."""
    import subprocess
    import sys

    with pytest.raises(ValueError, match=rf"{key.replace('.', '[.]')} = -0.5: must be >= 0"):
        config.load(PAPER, [f"{key}=-0.5"])
    out = tmp_path / "run.h5"
    p = subprocess.run(
        [sys.executable, "-m", "studies.run", "--set", f"{key}=-0.5", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and key in lines[0]
    assert not out.exists()
