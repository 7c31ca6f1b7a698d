"""The planar cable in the studies: the run summary (sag, transverse motion, end angles),
the Campbell diagram, the paper's cases, the convergence study and the envelope."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
from planar_systems import PAPER
from xarray_check import open_tree

from fem import config
from fem.planar_model import PlanarModel
from fem.planar_static import static_equilibrium
from studies import campbell, convergence, envelope, paper
from studies.run import run

W = 970.0 * 2.27e-4 * 9.81  # N/m, the rope in air
MU = 970.0 * 2.27e-4


def _scale(ds) -> str:
    return [d[0].name.rsplit("/", 1)[1] for d in ds.dims]


# ------------------------------------------------------------------------ the summary


def test_summary_reports_sag_transverse_motion_and_end_angles():
    """The summary's planar figures are those of the recorded channels; the sag at rest is
    the static state's (the run starts there), close to w L^2 / (8 T0)."""
    over = ["cable.kinematics=planar", "mesh.elements_per_span=8", "solver.t_end=0.6"]
    cfg = config.load(PAPER, [*over, "output.every=1"])
    res = run(cfg)
    s, d = res.summary, res.data
    st = static_equilibrium(PlanarModel(cfg))
    for span in ("a", "b", "upper"):
        assert s[f"sag_at_rest_{span}"] == pytest.approx(st.spans[span].sag, rel=1e-9, abs=1e-12)
        mid = d[f"spans/{span}/transverse_mid"]
        assert s[f"transverse_amplitude_{span}"] == np.abs(mid - mid[0]).max()
        assert s[f"sag_max_{span}"] == d[f"spans/{span}/sag"].max()
        assert s[f"angle_end_min_{span}"] == d[f"spans/{span}/angle_end"].min()
    assert s["sag_at_rest_upper"] == pytest.approx(W * 40.0**2 / (8 * 3500.0), rel=1e-2)
    assert s["sag_max_upper"] > s["sag_at_rest_upper"]  # the ramp pulls the upper run
    assert s["sag_at_rest_a"] < 0.0  # the submerged lower run floats


def test_axial_summary_has_no_planar_figures():
    res = run(config.load(PAPER, ["mesh.elements_per_span=4", "solver.t_end=0.2"]))
    assert not any(k.startswith(("sag_", "transverse_", "angle_")) for k in res.summary)


# ------------------------------------------------------------------------ Campbell


def test_crossings_between_samples():
    x = np.array([0.0, 1.0, 2.0, 3.0])
    f = np.array([3.0, 2.0, np.nan, 0.0])
    e = np.full(4, 1.5)
    assert campbell.crossings(x, f, e) == []  # the only sign change is across the gap
    f = np.array([3.0, 2.0, 1.0, 0.0])
    ((xc, fc),) = campbell.crossings(x, f, e)
    assert xc == pytest.approx(1.5) and fc == pytest.approx(1.5)


def test_campbell_span_frequencies_are_the_taut_strings():
    """At a vehicle position, each span's first transverse mode (classified by its
    kinetic energy) is the taut string's c / (2 L) of that span at its static tension, to
    the mesh's dispersion and the sag's coupling; the upper run's falls by 1 - V^2/c^2
    with transport speed.  The submerged spans a and b carry the water's added mass
    (issue 24: m_a = rho_w pi d^2 / 4 = 0.227 kg/m), the upper run in air none."""
    cc = campbell.CampbellConfig(pretensions=(3500.0,), elements_per_span=32, eigenpairs=16)
    x = 15.0
    r = campbell.loop_frequencies(cc, 3500.0, x)
    ma = 1000.0 * math.pi * 0.017**2 / 4.0
    for span, L, m in (("b", x, MU + ma), ("a", 40.0 - x, MU + ma), ("upper", 40.0, MU)):
        taut = math.sqrt(r[f"tension_{span}"] / m) / (2 * L)
        # lumped dispersion (pi/32)^2/24 = 4e-4; the upper run's sag lowers it 2.3e-3
        assert r[span][0] == pytest.approx(taut, rel=3e-3)
        assert r[span][1] == pytest.approx(2 * taut, rel=5e-3)
    assert r["axial"][0] == pytest.approx(0.62, abs=0.01)  # the loop's first axial mode


def test_campbell_study_file_and_figure(tmp_path):
    out = tmp_path / "c.h5"
    cc = campbell.CampbellConfig(
        pretensions=(1500.0,),
        positions=(14.0, 17.0, 20.0),
        speeds=(0.0, 4.0),
        elements_per_span=8,
        # the submerged spans' modes, lowered by the added mass, fill 12 eigenpairs before
        # the upper run's fourth
        eigenpairs=16,
        out=str(out),
        progress=False,
    )
    res = campbell.run(cc)
    (r,) = res.results
    # at 1500 N span a's first mode crosses twice the loop's first axial mode (docs: with
    # the water's added mass at 16.7 m, at 6.8 m without it)
    hits = [c for c in r.crossings if c["span"] == "a" and c["excitation"] == "2 x axial mode"]
    assert hits and 14.0 < hits[0]["position"] < 20.0
    c_up = math.sqrt(r.tension["upper"][0] / MU)
    ratio = r.transverse_speed["upper"][-1] / r.transverse_speed["upper"][0]
    assert np.allclose(ratio, 1 - (4.0 / c_up) ** 2, rtol=1e-3)
    with h5py.File(out, "r") as f:
        g = f["T1500"]
        assert _scale(g["transverse_a"]) == ["position", "mode"]
        assert g["transverse_a"].attrs["units"] == "Hz"
        assert g["crossing_span"].asstr()[()].tolist().count("a") >= 1
    # issue 23: opens in xarray under the strict check (CF labels, no warning)
    tree = open_tree(out)
    np.testing.assert_array_equal(tree["T1500"]["transverse_a"].values, r.transverse["a"])
    assert campbell.plot(out).stat().st_size > 0
    assert "crossing: span a" in campbell.table(res)


def test_campbell_command_refuses_bad_input(tmp_path, capsys):
    assert campbell.main(["--elements", "2", "--out", str(tmp_path / "c.h5")]) == 2
    assert "elements_per_span" in capsys.readouterr().err


# ------------------------------------------------------------------- the paper's cases


def test_paper_models_and_outputs():
    assert paper.models_of("both") == ["paper", "fe"]
    assert paper.models_of("fe,planar") == ["fe", "planar"]
    with pytest.raises(ValueError, match="'axial' is not a model"):
        paper.models_of("axial")
    assert paper.outputs("fe,planar", "x/p.h5") == {"fe": "x/p.h5", "planar": "x/p_planar.h5"}
    assert paper.outputs("planar", None) == {"planar": "data/results/paper_planar.h5"}


@pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")  # paper.toml: no slack
def test_paper_axial_and_planar_side_by_side(tmp_path, capsys):
    """The planar cases beside the axial ones: with the cable's drag in water off, the
    kinematics are the axial model's to 0.1 % (what moves them is the drag, not the sag)."""
    out = tmp_path / "p.h5"
    args = ["--model", "fe,planar", "--elements", "4", "--quiet", "--out", str(out)]
    args += ["--set", "cable.drag_normal=0", "--set", "cable.drag_tangential=0"]
    assert paper.main(args) == 0
    text = capsys.readouterr().out
    assert "upper-run sag at rest" in text and "planar/axial" in text
    with h5py.File(tmp_path / "p_planar.h5", "r") as f:
        assert sorted(f) == sorted(paper._name(V, T) for V, T in paper.PLANAR_CASES)
        s = f["V2_T3500"]["summary"].attrs
        with h5py.File(out, "r") as g:
            a = g["V2_T3500"]["summary"].attrs
            assert s["final_displacement"] == pytest.approx(a["final_displacement"], rel=1e-3)
        assert s["sag_at_rest_upper"] == pytest.approx(W * 1600 / (8 * 3500.0), rel=2e-2)
    assert (tmp_path / "paper_planar.png").stat().st_size > 0


# ----------------------------------------------------------------- convergence, envelope


def test_convergence_planar_quantities(tmp_path):
    out = tmp_path / "c.h5"
    cc = convergence.ConvergenceConfig(model="planar", n_max=8, out=str(out), progress=False)
    res = convergence.run(cc)
    keys = [k for k, _, _ in res.quantities]
    assert {"sag_at_rest_upper", "transverse_amplitude_upper", "f1_transverse"} <= set(keys)
    f1t = res.values["f1_transverse"]
    assert np.all(np.diff(f1t) > 0)  # lumped mass: from below
    assert f1t[-1] == pytest.approx(math.sqrt(3500 / MU) / 80, rel=2e-2)
    with h5py.File(out, "r") as f:
        assert f["convergence/f1_transverse"].attrs["units"] == "Hz"
    assert "upper-run sag at rest" in convergence.table(res)


def test_envelope_planar_margins_include_the_sag(tmp_path):
    out = tmp_path / "e.h5"
    ec = envelope.EnvelopeConfig(
        planar=True,
        speeds=(2.0,),
        pretensions=(1500.0, 3500.0),
        elements_per_span=4,
        workers=1,
        out=str(out),
        progress=False,
    )
    grid = envelope.run(ec)
    sag = grid["sag_max_upper"][0]
    # the upper run's largest sag over the run exceeds its sag at rest, w L^2 / (8 T0)
    assert np.all(sag > W * 1600 / (8 * np.array(ec.pretensions)))
    # at 2 m/s the loop goes slack at 1500 N and not at 3500 N, as in the axial model
    assert grid["min_tension"][0, 0] == 0.0 and grid["slack_steps"][0, 0] > 0
    assert grid["min_tension"][0, 1] > 1000.0
    with h5py.File(out, "r") as f:
        assert f["envelope"].attrs["kinematics"] == "planar"
        assert f["envelope/sag_max_upper"].attrs["units"] == "m"
