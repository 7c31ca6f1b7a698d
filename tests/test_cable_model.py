"""The continuum cable model against exact solutions and conservation laws.

- bar with a tip mass (data/examples/tip_mass.toml): lowest frequency from
  beta tan(beta) = rho A L / m, and the release from pretension against the modal series
  of the fixed-free bar with a tip mass under a step load;
- string between fixed ends (data/examples/fixed_fixed.toml): f_n = n c / (2 L);
- the towing loop (data/paper.toml): cable mass exact across remeshes and the energy
  audit closing.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cable_tolerances as tol
import numpy as np
import pytest

from fem import config
from fem.cable_model import CableModel
from studies.exact.axial import TipMassBar
from studies.run import run

ROOT = Path(__file__).resolve().parents[1]
TIP_MASS = ROOT / "data" / "examples" / "tip_mass.toml"
FIXED_FIXED = ROOT / "data" / "examples" / "fixed_fixed.toml"
PAPER = ROOT / "data" / "paper.toml"
MESHES = (4, 8, 16, 32, 64)


def observed_order(n, err) -> float:
    """Slope of log|err| against log N (negative for a converging method)."""
    return float(np.polyfit(np.log(n), np.log(np.abs(err)), 1)[0])


def with_tip_force(cfg: config.Config, force: float) -> config.Config:
    bodies = tuple(
        dataclasses.replace(b, force=force) if b.name == "tip" else b for b in cfg.bodies
    )
    return dataclasses.replace(cfg, bodies=bodies)


# -- exact solutions of the bar with a tip mass ---------------------------------------------


# The exact solution is studies.exact.axial.TipMassBar (its series is checked by quadrature
# in tests/test_verification.py: orthogonality with the tip mass, projections, the static part).


def exact_bar(cfg: config.Config) -> TipMassBar:
    """The modal-series solution for this config's cable, span and tip mass."""
    c = cfg.cable
    tip = next(b for b in cfg.bodies if b.name == "tip")
    return TipMassBar(
        E=c.youngs_modulus, rho=c.density, A=c.area, L=cfg.spans[0].length, m=tip.mass
    )


def _f1(bar: TipMassBar) -> float:  # Hz, the exact lowest frequency
    return bar.frequencies(1)[0] / (2 * math.pi)


def test_modal_series_reproduces_the_static_deflection():
    """Self-check of the reference: sum of modal static terms equals F L / EA."""
    bar = exact_bar(config.load(TIP_MASS))
    u0 = bar.tip_step_response(np.array([0.0]), -1.0, tol.TIP_RELEASE_MODES)
    assert abs(u0[0]) < 1e-9 * bar.L / (bar.E * bar.A)


# -- natural frequencies -----------------------------------------------------------------------


def tip_mass_frequencies(scheme: str) -> np.ndarray:
    return np.array(
        [
            CableModel(
                config.load(
                    TIP_MASS, [f"mesh.elements_per_span={n}", f'mesh.mass_matrix="{scheme}"']
                )
            ).natural_frequencies(k=1)[0]
            for n in MESHES
        ]
    )


@pytest.mark.parametrize("scheme", ["lumped", "consistent"])
def test_tip_mass_bar_lowest_frequency_converges_at_second_order(scheme):
    bar = exact_bar(config.load(TIP_MASS))
    f_exact = _f1(bar)
    f = tip_mass_frequencies(scheme)
    err = (f - f_exact) / f_exact
    slope = observed_order(MESHES, err)
    assert abs(slope + tol.FREQUENCY_ORDER) <= tol.FREQUENCY_ORDER_TOL, (err, slope)
    # Rayleigh quotient with a consistent mass is an upper bound; the lumped mass lowers
    # the kinetic energy of the element modes, so the frequency lies below
    if scheme == "consistent":
        assert np.all(f > f_exact)
    else:
        assert np.all(f < f_exact)
    assert np.all(np.diff(np.abs(err)) < 0)
    # the finest error is what an O(h^2) term of the coarsest one predicts, not more
    assert abs(err[-1]) <= 2.0 * abs(err[0]) * (MESHES[0] / MESHES[-1]) ** 2


def test_average_mass_lies_between_lumped_and_consistent():
    bar = exact_bar(config.load(TIP_MASS))
    lo, hi, av = (tip_mass_frequencies(s) for s in ("lumped", "consistent", "average"))
    assert np.all(lo < av) and np.all(av < hi)
    assert abs(observed_order(MESHES, av / _f1(bar) - 1.0) + 2.0) <= 0.2


@pytest.mark.parametrize("scheme", ["lumped", "consistent"])
def test_fixed_fixed_string_frequencies_converge(scheme):
    cfg0 = config.load(FIXED_FIXED)
    c = math.sqrt(cfg0.cable.youngs_modulus / cfg0.cable.density)
    L = cfg0.spans[0].length
    exact = np.arange(1, 4) * c / (2 * L)
    f = np.array(
        [
            CableModel(
                config.load(
                    FIXED_FIXED, [f"mesh.elements_per_span={n}", f'mesh.mass_matrix="{scheme}"']
                )
            ).natural_frequencies(k=3)
            for n in MESHES
        ]
    )
    err = (f - exact) / exact  # (n_meshes, 3)
    for mode in range(3):
        slope = observed_order(MESHES, err[:, mode])
        assert abs(slope + tol.FREQUENCY_ORDER) <= tol.FREQUENCY_ORDER_TOL, (mode, slope)
    assert np.all(err > 0) if scheme == "consistent" else np.all(err < 0)
    # the pretension does not stiffen axial motion: same spectrum at another T0
    cfg = config.load(
        FIXED_FIXED,
        ["mesh.elements_per_span=16", f'mesh.mass_matrix="{scheme}"', "cable.pretension=9000.0"],
    )
    assert CableModel(cfg).natural_frequencies(k=3) == pytest.approx(f[MESHES.index(16)], rel=1e-12)


# -- time domain: release from pretension ---------------------------------------------------


def release_error(scheme: str, n: int) -> float:
    """Max tip-displacement error (relative to the peak) of the released bar."""
    cfg = config.load(
        TIP_MASS,
        [
            f"mesh.elements_per_span={n}",
            f'mesh.mass_matrix="{scheme}"',
            "solver.t_end=0.1",
            "output.every=1",
        ],
    )
    # the tip force held the pretension; removing it leaves the cable pulling the tip
    # with -T0: a step load -T0 on the unstrained bar (the model is linear in the strain)
    cfg = with_tip_force(cfg, 0.0)
    res = run(cfg)
    u = res.data["tip/position"]
    ref = exact_bar(cfg).tip_step_response(res.time, -cfg.cable.pretension, tol.TIP_RELEASE_MODES)
    return float(np.abs(u - ref).max() / np.abs(ref).max())


@pytest.mark.parametrize("scheme", ["lumped", "consistent"])
def test_release_from_pretension_matches_modal_solution(scheme):
    meshes = (4, 8, 16)
    err = np.array([release_error(scheme, n) for n in meshes])
    assert err[-1] <= tol.TIP_RELEASE_FINEST_RTOL[scheme], err
    assert np.all(np.diff(err) < 0), err
    assert -observed_order(meshes, err) >= tol.TIP_RELEASE_ORDER_MIN, err


def test_released_bar_oscillates_about_the_unstrained_state():
    """Undamped, linear: the tip swings between 0 and -2 T0 L / EA (twice the static
    shortening), and the energy audit closes with no work put in."""
    cfg = with_tip_force(config.load(TIP_MASS, ["solver.t_end=0.1"]), 0.0)
    res = run(cfg)
    u = res.data["tip/position"]
    static = cfg.cable.pretension * cfg.spans[0].length / cfg.cable.EA
    # every mode starts at its extreme, all in phase: u <= 0 (Newton leaves ~1e-8 relative)
    assert u.max() <= 1e-7 * static
    # the series solution's own extreme over this window (the modes are incommensurate)
    ref = exact_bar(cfg).tip_step_response(res.time, -cfg.cable.pretension, tol.TIP_RELEASE_MODES)
    assert u.min() == pytest.approx(ref.min(), rel=tol.TIP_RELEASE_FINEST_RTOL["consistent"])
    assert -2.1 * static < u.min() < -1.9 * static
    # energy is measured from the pretensioned state: the strain energy released as the
    # bar shortens turns into kinetic energy and back, the total stays at zero
    E_kin = res.data["audit/energy/kinetic"]
    assert E_kin.max() == pytest.approx(
        cfg.cable.pretension**2 * cfg.spans[0].length / (2 * cfg.cable.EA), rel=0.2
    )
    assert abs(res.data["audit/residual"]).max() <= tol.AUDIT_FRACTION * E_kin.max()


# -- the towing loop: conservation -------------------------------------------------------------


def loop_run(n: int, t_end: float):
    cfg = config.load(PAPER, [f"mesh.elements_per_span={n}", f"solver.t_end={t_end}"])
    return cfg, run(cfg)


def check_loop_conservation(cfg, res) -> None:
    d = res.data
    mass = d["conservation/cable_mass"]
    mass0 = cfg.cable.mu * 2 * cfg.tank.length  # two runs of the loop, 40 m each
    assert len(res.remesh) > 0  # the test is about remeshing: it must happen
    assert np.abs(mass - mass0).max() <= tol.CABLE_MASS_RTOL * mass0
    # the energy audit closes: residual small against what the sources put in
    W_in = d["audit/input_work"][-1]
    assert W_in > 100.0  # J; the torque did real work in this window
    assert abs(d["audit/residual"][-1]) <= tol.AUDIT_FRACTION * W_in
    assert np.abs(d["audit/residual"]).max() <= tol.AUDIT_FRACTION * d["audit/input_work"].max()
    # the audit's terms are what they should be: torque in, drag and damping out
    assert d["audit/work/torque"][-1] > 0.0
    assert d["audit/work/drag"][-1] < 0.0
    assert d["audit/work/cable_damping"][-1] <= 0.0
    assert d["audit/work/body_damping"][-1] <= 0.0


def test_towing_loop_conserves_mass_and_closes_energy_audit():
    cfg, res = loop_run(8, 1.0)
    check_loop_conservation(cfg, res)


def test_towing_loop_fine_mesh_conservation():
    cfg, res = loop_run(64, 1.5)
    check_loop_conservation(cfg, res)


@pytest.mark.slow
def test_towing_loop_fine_mesh_conservation_full_run():
    cfg, res = loop_run(64, 6.0)
    check_loop_conservation(cfg, res)


@pytest.mark.parametrize("scheme", ["lumped", "consistent", "average", "paper"])
def test_mass_times_acceleration_is_the_assembled_mass_matrix_times_it(scheme):
    # Both paths of the evaluate kernel sum M a element by element; it must equal the
    # product with the M they assemble (at a state with every kind of node: carriages,
    # wheels with tangent points, the vehicle), to the rounding of a sum of a few terms
    # per row (each term ~ |M| |a|, so 1e-14 of that scale).
    from fem import cable_kernels

    model = CableModel(
        config.load(PAPER, ["mesh.elements_per_span=6", f'mesh.mass_matrix="{scheme}"'])
    )
    rng = np.random.default_rng(4)
    q0, _ = model.initial_state()
    q = q0 + 1e-3 * rng.standard_normal(model.ndof)
    v, a = rng.standard_normal(model.ndof), rng.standard_normal(model.ndof)
    n, nnz = model.ndof, model.nnz
    out = {}
    for matrices in (True, False):
        f_int, f_ext, Ma = np.zeros(n), np.zeros(n), np.zeros(n)
        K, C, M = np.zeros(nnz), np.zeros(nnz), np.zeros(nnz)
        status = cable_kernels.evaluate(
            model.data, 0.5, q, v, a, f_int, f_ext, Ma, K, C, M, matrices
        )
        assert status == 0
        out[matrices] = Ma
    ref = model.mass_matrix(q) @ a
    scale = np.abs(model.mass_matrix(q)).max() * np.abs(a).max()
    assert np.abs(out[True] - ref).max() <= 1e-14 * scale
    np.testing.assert_array_equal(out[True], out[False])
