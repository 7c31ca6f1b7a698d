"""Issue 26: the rope's weight along inclined spans of the axial model, drums that wind a
span on or pay it off, and the refusals that go with them (docs/reliability.md, "(issue
26)"; docs/theory.md, 3.7).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fem import config
from fem.cable_model import CableModel
from studies.exact.axial import TipMassBar

ROOT = Path(__file__).resolve().parents[1]
HOIST = ROOT / "data" / "examples" / "hoist.toml"
DOWN = -math.pi / 2  # a span's axis straight down

# the hoist example's rope (data/examples/hoist.toml): EA = 1.16e8 N, 9.4 kg/m
E, A, RHO = 1.0e11, 1.16e-3, 8100.0
MU = RHO * A
G = 9.81


def hanging(
    length=50.0, n=5, mass=1000.0, submerged=0.0, top="anchor", wrap=-1, speed=0.0, sets=None
) -> dict:
    """A rope straight down from ``top`` (an anchor, or a drum on a fixed axle) to a skip
    whose weight is its constant force (its coordinate points down the span); ``sets``:
    dotted keys to change."""
    sets = dict(sets or {})
    if top == "anchor":
        first = {"name": "top", "kind": "anchor"}
    else:
        first = {
            "name": "top",
            "kind": "pulley",
            "radius": 1.0,
            "inertia": 500.0,
            "torque": "feedforward",
            "stored_length": sets.pop("top.stored_length", 100.0),
        }
    d = {
        "system": {"kind": "custom", "model": "fe"},
        "cable": {
            "youngs_modulus": E,
            "area": A,
            "density": RHO,
            "retardation_time": 2.0e-3,
            "pretension": mass * G,
            "slack": False,
        },
        "environment": {"gravity": G},
        "load": {"speed": speed, "ramp_time": 0.5, "hold_time": 0.5},
        "solver": {"dt": 2.0e-3, "t_end": 1.5, "alpha": -0.05},
        "mesh": {"elements_per_span": n},
        "output": {"every": 5},
        "bodies": [first, {"name": "skip", "kind": "mass", "mass": mass, "force": mass * G}],
        "spans": [
            {
                "name": "rope",
                "start": "top",
                "end": "skip",
                "length": length,
                "angle": DOWN,
                "submerged": submerged,
                "start_wrap": wrap,
            }
        ],
    }
    for key, value in sets.items():
        sec, k = key.split(".")
        target = d["bodies"][0] if sec == "top" else d.setdefault(sec, {})
        target[k] = value
    return d


def _run(d: dict):
    from studies.run import run

    return run(config.from_dict(d))


# ------------------------------------------------------------------ weight along a span


@pytest.mark.parametrize("submerged", [0.0, 0.5])
def test_a_hanging_rope_carries_its_weight_linearly_with_depth(submerged):
    """Statics: T(s) = T_end + w s with w = (mu - rho_w A f) g, exactly. Linear elements
    with consistent loads give the exact nodal displacements of a uniform load, so each
    element's (constant) tension is the exact one at its midpoint."""
    L, n, M = 50.0, 5, 1000.0
    model = CableModel(config.from_dict(hanging(L, n, M, submerged)))
    assert model.initial == "static"  # "auto": a custom system with weight starts at rest
    q, v = model.initial_state()
    T = model.channels(0.0, q, v, np.zeros_like(q))["spans/rope/tension"].value
    w = (MU - 1000.0 * A * submerged) * G
    depth = L - (np.arange(n) + 0.5) * L / n  # element midpoints, above the skip
    # round-off of the static solve and of the tension from strains of order 1e-4
    np.testing.assert_allclose(T, M * G + w * depth, rtol=1e-10)
    # and the start is at rest: M a = 0 there (no residual force on any DOF)
    f_int, f_ext, *_ = model._evaluate(0.0, q, v)
    assert np.abs(f_int - f_ext).max() <= 1e-9 * M * G


def test_the_axial_and_planar_models_agree_on_a_vertical_span():
    """The planar cable has had gravity all along: on a straight vertical span its static
    tensions are the axial model's (the rope hangs straight, nothing transverse acts)."""
    d = hanging(40.0, 4, 500.0)
    axial = CableModel(config.from_dict(d))
    q, v = axial.initial_state()
    Ta = axial.channels(0.0, q, v, np.zeros_like(q))["spans/rope/tension"].value
    from fem.planar_model import PlanarModel

    d["cable"]["kinematics"] = "planar"
    planar = PlanarModel(config.from_dict(d))
    qp, vp = planar.initial_state()
    row = np.zeros(planar.record_width)
    planar.kernels[3](planar.data, 0.0, qp, vp, np.zeros_like(qp), row)
    Tp = planar.layout.channels(row)["spans/rope/tension"].value
    # the planar element is geometrically exact: its tension is that of the chord, which
    # on a straight span is the axial strain to round-off of the static Newton solve
    np.testing.assert_allclose(Ta, Tp, rtol=1e-9)


def test_the_static_start_holds_a_hoist_at_rest():
    """A drum with no motion asked of it ([load] speed 0): the static start and the holding
    torque it hands to the drum keep everything at rest (before issue 26 the rope's weight
    did not exist and a span's angle was refused on the axial cable)."""
    res = _run(hanging(200.0, 6, top="drum"))
    d = res.data
    for k in ("skip/velocity", "top/rate"):
        assert np.abs(d[k]).max() <= 1e-9  # round-off of the equilibrium: nothing drives
    # the holding torque: the tension at the drum, skip plus all of the hanging rope
    model = CableModel(config.from_dict(hanging(200.0, 6, top="drum")))
    model.initial_state()
    assert model.holding_torque["top"] == pytest.approx(1.0 * (1000.0 + MU * 200.0) * G, rel=1e-12)


@pytest.mark.parametrize("wrap", [-1, 1], ids=["hoisting", "lowering"])
def test_a_drum_winds_its_span_on_and_pays_it_out_and_the_audit_closes(wrap):
    """The free span's length follows the drum (S_T = S_T0 - w r theta: the length changes
    by w r theta, the stored length by as much the other way), the skip follows the speed
    profile to within the rope's stretch (the holding torque follows the rope wound on),
    and the energy audit, with the flux of strain, kinetic and potential energy through
    the drum's tangent point, closes to the examples' bound (tests/test_examples.py)."""
    # peak acceleration V pi / (2 t_r) = 3.1 m/s^2: the rope stays taut
    sets = {"load.ramp_time": 1.0, "load.hold_time": 1.0, "solver.t_end": 3.0}
    d = hanging(60.0, 6, top="drum", wrap=wrap, speed=2.0, sets=sets)
    res = _run(d)
    assert res.status == "complete"
    D = res.data
    r, L0, stored0 = 1.0, 60.0, 100.0
    paid = wrap * r * D["top/angle"]
    np.testing.assert_allclose(D["top/paid_out"], paid, atol=1e-9 * L0)  # round-off
    np.testing.assert_allclose(D["top/free_length"], L0 + paid, atol=1e-9 * L0)
    np.testing.assert_allclose(D["top/stored_length"], stored0 - paid, atol=1e-9 * L0)
    assert abs(D["top/paid_out"][-1]) == pytest.approx(2.0 * 2.0, rel=0.02)  # V (t_r + t_h)
    from fem.loading import SpeedProfile

    prof = SpeedProfile(speed=2.0, ramp_time=1.0, hold_time=1.0)
    ref = np.array([prof(t)[0] for t in res.time])
    # the skip's coordinate points down: hoisting (wrap -1) moves it by -x_ref, lowering by
    # +x_ref;
    # it lags by the change of the rope's stretch (T L / EA: about 4 mm here) and the
    # open-loop feed-forward's misses (the rope's inertia as its length changes)
    x = D["skip/position"] - D["skip/position"][0]
    assert np.abs(x - wrap * ref).max() <= 0.05
    s = res.summary
    # of the run's energy scale (studies.run): lowering puts no work in (the weight's
    # potential drives it, the drum brakes), so not of the input work
    assert s["audit_relative"] <= 1e-6, s["audit_relative"]
    # the drum's flux is the audit's flux (the only tangent point)
    assert np.abs(D["top/energy_flux"]).max() > 0.0


def test_a_span_wound_down_to_two_elements_stays_stable():
    """With ``mesh.drum_elements = "fixed"`` the mesh keeps its N elements as the span
    shrinks (docs/theory.md, 3.7): [load] winds 35.8 m of a 40 m span on (the minimum, two
    of its 20 initial elements, is 4 m); the open-loop feed-forward, which counts the rope on
    the drum, ends on the profile at 4.20 m, elements of 0.21 m. The span remeshes all the way (85 times), nothing slackens
    or blows up, the audit closes."""
    sets = {
        "load.ramp_time": 1.0,
        "load.hold_time": 7.95,
        "solver.t_end": 10.0,
        "mesh.drum_elements": "fixed",
    }
    res = _run(hanging(40.0, 20, top="drum", wrap=-1, speed=4.0, sets=sets))
    D = res.data
    assert res.status == "complete"
    assert 4.0 < D["top/free_length"][-1] < 5.0  # within 1 m of two elements (4 m)
    assert D["spans/rope/slack_count"].max() == 0
    assert np.isfinite(D["spans/rope/tension_max"]).all()
    # the peak tension is the static one plus the ramps' inertia (3.1 m/s^2 on 1.4 t)
    assert D["spans/rope/tension_max"].max() < 2.0 * (1000.0 + MU * 40.0) * G
    assert len(res.remesh) > 20
    assert (np.isfinite(D["spans/rope/element_length"]).sum(axis=1) == 20).all()
    s = res.summary
    assert abs(s["audit_residual"]) <= 1e-6 * s["audit_input_work"]  # measured 2.3e-9


@pytest.mark.parametrize("wrap", [-1, 1], ids=["hoisting", "lowering"])
def test_a_drums_span_loses_elements_as_it_is_wound_on_and_gains_them_as_it_is_paid_out(wrap):
    """``mesh.drum_elements = "vary"`` (the default; docs/theory.md 3.7): the same 35.8 m
    wound on (40 m down to 4.20 m) or paid out (40 m to 75.8 m) from 20 elements of
    h_t = 2 m. The drum-side element splits into h_t and the rest past 1.5 h_t and merges
    with its neighbour below 0.1 h_t, so every other element stays h_t long, to round-off,
    and the span's length in elements stays within (N - 0.9, N + 0.5) of its count, give
    or take one step's travel (measured -0.90..+0.50). Each change is one element, its
    transfer keeps the momentum to round-off (measured 4e-16 relative), the counts end at
    3 and 38 (17 and 18 changes), nothing slackens, and the audit closes (measured 2.3e-10
    and 1.1e-9 of the run's energy scale)."""
    sets = {"load.ramp_time": 1.0, "load.hold_time": 7.95, "solver.t_end": 10.0}
    res = _run(hanging(40.0, 20, top="drum", wrap=wrap, speed=4.0, sets=sets))
    assert res.status == "complete"
    D = res.data
    h = D["spans/rope/element_length"]  # NaN past each record's count
    n = np.isfinite(h).sum(axis=1)
    L = D["top/free_length"]
    h_t, step = 2.0, 4.0 * 2.0e-3  # the initial element length; the most a step moves
    np.testing.assert_allclose(np.nansum(h, axis=1), L, rtol=1e-12)
    x = L / h_t - n
    assert x.min() >= -0.9 - step / h_t and x.max() <= 0.5 + step / h_t, (x.min(), x.max())
    # the span starts at the drum (start_wrap): element 0 is the drum-side one
    inner = np.concatenate([row[1:k] for row, k in zip(h, n, strict=True)])
    np.testing.assert_allclose(inner, h_t, rtol=1e-12)
    assert (n[0], n[-1]) == ((20, 3) if wrap == -1 else (20, 38))
    recounts = [
        e for e in res.remesh
        if np.isfinite(e["lengths_after"]).sum() != np.isfinite(e["lengths_before"]).sum()
    ]  # fmt: skip
    assert len(recounts) == abs(n[-1] - n[0])
    for e in recounts:
        assert (
            abs(np.isfinite(e["lengths_after"]).sum() - np.isfinite(e["lengths_before"]).sum()) == 1
        )
        assert e["momentum_after"] == pytest.approx(e["momentum_before"], rel=1e-12, abs=1e-9)
    assert D["spans/rope/slack_count"].max() == 0
    s = res.summary
    # of the run's energy scale (studies.run): lowering puts no work in (the weight's
    # potential drives it, the drum brakes), so not of the input work
    assert s["audit_relative"] <= 1e-6, s["audit_relative"]


def test_a_varying_count_is_refused_with_friction_at_the_drive_wheel():
    """A driven sheave with friction, wrapped by the car's rope and a tail to a drum: the
    drum's span may not change its count (the wrap arc's element indices are fixed)."""
    d = hanging(top="drum")
    down = -math.pi / 2
    d["bodies"] = [
        {"name": "car", "kind": "mass", "mass": 1000.0, "force": 1000.0 * G},
        {
            "name": "sheave", "kind": "pulley", "radius": 1.0, "inertia": 50.0,
            "torque": "feedforward", "wrap_angle": math.pi,
        },
        {
            "name": "top", "kind": "pulley", "radius": 1.0, "inertia": 50.0, "torque": "none",
            "stored_length": 50.0,
        },
    ]  # fmt: skip
    d["spans"] = [
        {"name": "lift", "start": "sheave", "end": "car", "length": 20.0, "angle": down,
         "start_wrap": -1},
        {"name": "tail", "start": "sheave", "end": "top", "length": 10.0, "start_wrap": 1},
    ]  # fmt: skip
    d["drive"] = {"friction": 0.3}
    with pytest.raises(ValueError, match=r"drive\.friction = 0\.3: must be inf .*drum_elements"):
        config.from_dict(d)
    d["mesh"]["drum_elements"] = "sometimes"
    with pytest.raises(
        ValueError, match=r"mesh\.drum_elements = 'sometimes': must be one of 'vary', 'fixed'"
    ):
        config.from_dict(d)


# ------------------------------------------------------------------------- the skip's bounce


def test_the_skips_bounce_is_the_tip_mass_bars_at_each_length():
    """The hoist's fundamental axial frequency with the drum held (an anchor at the top):
    the tip-mass bar's beta tan beta = rho A L / M (studies/exact/axial.py), at three
    lengths of the hoist's wind; the error falls at the scheme's second order in h."""
    M = 1.0e4
    for L in (100.0, 300.0, 520.0):
        exact = TipMassBar(E=E, rho=RHO, A=A, L=L, m=M).frequencies(1)[0] / (2 * math.pi)
        errs, hs = [], []
        for n in (4, 8, 16):
            model = CableModel(config.from_dict(hanging(L, n, M)))
            q, _ = model.initial_state()
            f = model.natural_frequencies(q, k=1)[0]
            errs.append(abs(f - exact) / exact)
            hs.append(L / n)
        order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
        # lumped mass: O(h^2) (measured 1.9987..1.9997); 1.9..2.1 leaves room for the next
        # term on these coarse meshes, not for another order
        assert 1.9 <= order <= 2.1, (L, order, errs)
        assert errs[-1] <= 2e-4, (L, errs)  # 16 elements: measured 2.9e-5 .. 1.26e-4


# ------------------------------------------------------------ the string of varying length


def _wound_law(wrap: int, hold: float = 0.06):
    """The free length law of the wound string (m against s): [load]'s profile's travel
    (20 m/s, ramps of 0.02 s, ``hold`` s held: 1.6 m in all for 0.06 s) wound on (wrap -1)
    or paid off."""
    from fem.config import reference_travel

    return lambda t: 10.0 + wrap * reference_travel(max(t, 0.0), 20.0, 0.02, hold)


def _wound_string(n: int, wrap: int, hold: float = 0.06, t_end: float = 0.1):
    """A 10 m string from a drum to an anchor, no weight, no damping, EA = 1e6 N, 1 kg/m
    (c = 1000 m/s: 10 transits in the run), wound on (wrap -1) or paid off (+1) at up to
    20 m/s (V / c = 0.02) along the length law :func:`_wound_law`, prescribed exactly
    (Simulation.prescribe_length); Courant number 1/2."""
    from studies.simulation import Simulation

    L, c = 10.0, 1000.0
    dt = 0.5 * (L / n) / c
    steps = round(t_end / dt)
    d = {
        "system": {"kind": "custom", "model": "fe"},
        "cable": {
            "youngs_modulus": 1.0e10,
            "area": 1.0e-4,
            "density": 1.0e4,
            "retardation_time": 0.0,
            "pretension": 2.0e4,
            "slack": False,
            "max_strain": 0.2,  # the test's waves reach 4 %: a linear string, on purpose
        },
        "load": {"speed": 0.0, "torque": "none"},
        "solver": {"dt": t_end / steps, "t_end": t_end, "alpha": -0.05, "newton_tol": 1e-12},
        "mesh": {"elements_per_span": n},
        "output": {"every": 1, "fields": "full"},
        "bodies": [
            {
                "name": "drum",
                "kind": "pulley",
                "radius": 0.5,
                "inertia": 1.0,
                "torque": "none",
                "stored_length": 50.0,
            },
            {"name": "end", "kind": "anchor"},
        ],
        "spans": [{"name": "rope", "start": "drum", "end": "end", "length": L, "start_wrap": wrap}],
    }
    sim = Simulation(config.from_dict(d))
    sim.prescribe_length("drum", _wound_law(wrap, hold))
    return sim.run_to_end().result(), L, c


def _string_error(res, law, L, c, instants):
    """The largest nodal error against the exact string over ``instants`` records, relative
    to the largest displacement, and the element counts of the records."""
    from studies.exact.axial import VaryingLengthString

    D, t = res.data, res.time
    exact = VaryingLengthString(c=c, b=law, g=lambda s: law(s) - L)
    el, h = D["spans/rope/segment_elongation"], D["spans/rope/element_length"]
    err = umax = 0.0
    for k in range(0, len(t), len(t) // instants):
        # nodes from the anchor (u = 0) back to the drum; NaN past the span's count
        ek, hk = el[k][np.isfinite(el[k])], h[k][np.isfinite(h[k])]
        u = np.concatenate([[0.0], -np.cumsum(ek[::-1])])
        X = np.concatenate([[0.0], np.cumsum(hk[::-1])])
        ue = exact.u(X, t[k])
        err, umax = max(err, np.abs(u - ue).max()), max(umax, np.abs(ue).max())
    return err / umax, np.isfinite(h).sum(axis=1)


# 8 elements of an undamped string with sharp fronts: the audit's trapezoidal rule misses
# 2.6e-3 of the work there (1e-4 at 32; it falls as dt^2 = h^2), over the 1e-3 tolerance
@pytest.mark.filterwarnings("ignore::studies.run.AuditWarning")
@pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")
@pytest.mark.parametrize("wrap", [-1, 1], ids=["retraction", "extension"])
def test_axial_waves_of_a_wound_rope_converge_to_the_exact_varying_length_string(wrap):
    """The code's displacement field against d'Alembert with the recursive mapping of the
    moving boundary (studies.exact.axial.VaryingLengthString, docs/theory.md 3.8), on the
    exactly prescribed length law l(t) (issue 26): the end at the drum is the material
    coordinate X = b(t) = l(t) from the anchor, its displacement g = l(t) - L. The error
    (largest over the nodes and 10 instants, relative to the largest displacement) falls
    at the fitted order 1.95 in retraction and 1.74 in extension over 8..32 elements (1.88
    and 1.55 over 8..64): near the element's second order; the drum's free length is on
    the law to O(dt^2) (9.6e-6 m at 32 elements). On the drum's recorded motion under
    [load]'s feed-forward (before the length law) the orders were 1.23 and 1.61, the error
    at 32 elements 8 to 12 times larger (2.1e-3, 1.8e-3)."""
    from studies.exact.axial import VaryingLengthString

    law = _wound_law(wrap)
    errs, hs = [], []
    for n in (8, 16, 32):
        res, L, c = _wound_string(n, wrap)
        D, t = res.data, res.time

        def end(s, L=L):
            return law(s) - L

        # the drum follows the law to the scheme's O(dt^2): measured 9.6e-6 m at 32
        free = np.array([law(s) for s in t])
        assert np.abs(D["drum/free_length"] - free).max() <= 2e-4 * (32 / n) ** 2
        exact = VaryingLengthString(c=c, b=law, g=end)
        el, h = D["spans/rope/segment_elongation"], D["spans/rope/element_length"]
        err = umax = 0.0
        for k in range(0, len(t), len(t) // 10):
            # nodes from the anchor (u = 0) back to the drum; NaN past the span's count
            ek, hk = el[k][np.isfinite(el[k])], h[k][np.isfinite(h[k])]
            u = np.concatenate([[0.0], -np.cumsum(ek[::-1])])
            X = np.concatenate([[0.0], np.cumsum(hk[::-1])])
            ue = exact.u(X, t[k])
            err, umax = max(err, np.abs(u - ue).max()), max(umax, np.abs(ue).max())
        errs.append(err / umax)
        hs.append(L / n)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    # at least 1.5 (the remesh transfer's first order no longer shows), at most the
    # element's second
    assert 1.5 <= order <= 2.1, (order, errs)
    assert errs[-1] <= 4e-4, errs  # 32 elements: measured 1.7e-4 and 2.2e-4


@pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")
@pytest.mark.parametrize("wrap", [-1, 1], ids=["retraction", "extension"])
def test_a_span_that_gains_or_loses_elements_converges_to_the_exact_string(wrap):
    """The same exact reference over a change of length that the count must follow
    (issue 26): 6 m wound on (10 m to 4 m) or paid off (10 m to 16 m) at up to 20 m/s, with
    ``mesh.drum_elements = "vary"``: 8, 16 or 32 elements at the start end with 4, 7, 13
    (retraction) or 13, 26, 51 (extension). The error over 30 instants falls at the fitted
    order 1.59 and 1.58 (8..32), as with the count held (1.59 and 1.56), and at 32 elements
    it is 4.1e-4 and 1.4e-4 of the largest displacement: no larger than with the count held
    (4.2e-4 and 2.3e-4), with 13 elements in place of 32 at the end of the retraction. A
    merge below 0.4 h_t (instead of 0.1) measured order 0.99: the kink it drops is larger."""
    errs, hs = [], []
    for n in (8, 16, 32):
        res, L, c = _wound_string(n, wrap, hold=0.28, t_end=0.35)
        err, counts = _string_error(res, _wound_law(wrap, 0.28), L, c, 30)
        assert counts[0] == n
        assert counts[-1] == pytest.approx(n * (0.4 if wrap == -1 else 1.6), abs=1.0)
        errs.append(err)
        hs.append(L / n)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 1.45 <= order <= 2.1, (order, errs)  # the held count's 1.56..1.59, less 0.1
    assert errs[-1] <= 6e-4, errs  # measured 4.1e-4 and 1.4e-4


# ------------------------------------------------------------------------------ refusals


def test_a_negative_drum_radius_is_refused():
    with pytest.raises(ValueError, match=r"^bodies\[0\]\.radius = -1\.0: must be > 0"):
        config.from_dict(hanging(top="drum", sets={"top.radius": -1.0}))


def test_stored_length_is_a_drums_only():
    d = hanging()
    d["bodies"][1]["stored_length"] = 5.0
    with pytest.raises(ValueError, match=r"stored_length = 5\.0: must be 0 for a mass"):
        config.from_dict(d)
    d = hanging(top="drum")
    d["bodies"].append({"name": "skip2", "kind": "mass", "mass": 10.0})
    d["spans"].append({"name": "rope2", "start": "top", "end": "skip2", "length": 5.0})
    with pytest.raises(ValueError, match=r"^bodies\[0\]\.stored_length = 100\.0: .*exactly one"):
        config.from_dict(d)


def test_a_minimum_length_below_two_elements_is_refused():
    # 50 m in 5 elements: two are 20 m
    with pytest.raises(ValueError, match=r"^bodies\[0\]\.min_length = 10\.0: must be 0 or in "
                       r"\[20, 50\) m: at least two elements"):  # fmt: skip
        config.from_dict(hanging(top="drum", sets={"top.min_length": 10.0}))
    config.from_dict(hanging(top="drum", sets={"top.min_length": 20.0}))


def test_a_length_law_that_leaves_the_stored_length_is_refused_with_the_time():
    """Lowering at 4 m/s (ramp 0.5 s, hold 0.5 s: 4 m in all) from a drum that stores 2.5 m:
    the profile's travel V t_r / 2 + V (t - t_r) reaches 2.5 m at t = 0.875 s."""
    d = hanging(top="drum", wrap=1, speed=4.0, sets={"top.stored_length": 2.5})
    msg = (
        r"^bodies\[0\]\.stored_length = 2\.5: drum 'top' pays out all of its stored 2\.5 m "
        r"at t = 0\.875 s, before solver\.t_end"
    )
    with pytest.raises(ValueError, match=msg):
        config.from_dict(d)
    # hoisting 4 m of a 22 m span with a minimum of 20 m: 2 m wound on at t = 0.75 s
    d = hanging(22.0, top="drum", wrap=-1, speed=4.0, sets={"top.min_length": 20.0})
    msg = (
        r"^bodies\[0\]\.min_length = 20\.0: drum 'top' winds span 'rope' in to its minimum "
        r"length 20 m at t = 0\.75 s"
    )
    with pytest.raises(ValueError, match=msg):
        config.from_dict(d)


def test_an_inclination_that_the_loop_fixes_is_refused():
    """A closed loop places its bodies: the last span's angle is fixed by the others, and
    an axial loop whose angles do not close is refused naming that span's angle (a loop
    left at angle 0 everywhere is not placed, as before issue 26)."""
    d = hanging(top="drum")
    d["bodies"] = [
        {"name": "a", "kind": "anchor"},
        {"name": "p", "kind": "pulley", "radius": 0.5, "inertia": 1.0},
        {"name": "b", "kind": "anchor"},
    ]
    d["spans"] = [
        {"name": "s1", "start": "a", "end": "p", "length": 10.0, "angle": DOWN},
        {"name": "s2", "start": "p", "end": "b", "length": 10.0, "angle": 0.0},
        {"name": "s3", "start": "b", "end": "a", "length": 10.0, "angle": math.pi / 2},
    ]
    with pytest.raises(
        ValueError, match=r"^spans\[1\]\.angle = 0\.0: span 's2' closes a loop that does not close"
    ):
        config.from_dict(d)
    for s in d["spans"]:
        s["angle"] = 0.0
    config.from_dict(d)


def test_the_command_line_refuses_a_bad_drum_in_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "hoist.toml"
    text = HOIST.read_text()
    assert "length = 520.0" in text
    bad.write_text(text.replace("length = 520.0", "length = 510.0"))  # 500 m wound on
    out = tmp_path / "r.h5"
    r = subprocess.run(
        [sys.executable, "-m", "studies.run", "--config", str(bad), "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    # 500 m wound on leave 10 m, below two of the 52 elements of 510 m / 52
    assert lines[0].startswith("error: bodies[0].min_length = 0.0: drum 'drum' winds"), lines
    assert not out.exists()


def test_a_drum_runs_figure_shows_its_lengths_and_flux(tmp_path):
    """studies.run --plot of a drum run: the free and stored lengths and the energy flux
    through the drum have panels of their own, read back from the HDF5 file."""
    from studies.figures import run_figure
    from studies.results import read_run
    from studies.run import run

    path = tmp_path / "d.h5"
    run(config.from_dict(hanging(60.0, 4, top="drum", speed=2.0)), str(path))
    fig, _ = run_figure(read_run(path, "run"))
    titles = [ax.get_title() for ax in fig.axes]
    assert "drum lengths" in titles and "energy flux through the drum" in titles
    ax = fig.axes[titles.index("drum lengths")]
    assert [ln.get_label() for ln in ax.get_lines()] == ["top free length", "top stored length"]


def test_a_span_that_gains_elements_is_written_and_drawn_with_its_count(tmp_path):
    """A drum pays out 14 m of a 20 m span of 4 elements (h_t = 5 m) through studies.run to
    HDF5: the per-element datasets are as wide as the most elements the span can have
    (``span_capacity``: 120 m of rope at most, 27), NaN past each record's count, which
    ``<drum>/elements`` records; the remesh events keep the exact lengths before and after
    each change (one more element, NaN past the count); the figure has the count's panel."""
    from studies.figures import run_figure
    from studies.results import read_run
    from studies.run import run

    path = tmp_path / "d.h5"
    sets = {"load.hold_time": 3.0, "solver.t_end": 4.5}
    d = hanging(20.0, 4, top="drum", wrap=1, speed=4.0, sets=sets)
    run(config.from_dict(d), str(path))
    r = read_run(path, "run")
    D = r.data
    h, n = D["spans/rope/element_length"], D["top/elements"]
    assert h.shape[1] == int((20.0 + 100.0) / 5.0) + 3
    np.testing.assert_array_equal(np.isfinite(h).sum(axis=1), n)
    np.testing.assert_allclose(np.nansum(h, axis=1), D["top/free_length"], rtol=1e-12)
    assert np.isnan(D["spans/rope/tension"][:, n.max() :]).all()
    assert (n[0], n[-1]) == (4, 7)  # 34.0 m: six of 5 m and the drum's 4.0 m
    counts = [
        (np.isfinite(e["lengths_before"]).sum(), np.isfinite(e["lengths_after"]).sum())
        for e in r.remesh
    ]
    assert counts == [(4, 5), (5, 6), (6, 7)]
    for e in r.remesh:  # a split: the drum's element (the span's first) into the rest and h_t
        b, a = e["lengths_before"], e["lengths_after"]
        k = np.isfinite(b).sum()
        assert a[0] + a[1] == pytest.approx(b[0], rel=1e-12) and a[1] == pytest.approx(5.0)
        np.testing.assert_allclose(a[2 : k + 1], b[1:k], rtol=1e-12)
    fig, _ = run_figure(r)
    titles = [ax.get_title() for ax in fig.axes]
    assert "elements of the drum's span" in titles


def test_a_drum_on_the_planar_cable_is_refused():
    d = hanging(top="drum")
    d["cable"]["kinematics"] = "planar"
    with pytest.raises(ValueError, match=r"^bodies\[0\]\.stored_length = 100\.0: must be 0 with "):
        config.from_dict(d)


def test_a_torque_set_from_python_keeps_the_holding_torque():
    """studies.simulation adds a torque to the configuration's constant loads: the holding
    torque of the static start is one of them, so a zero torque set from Python keeps the
    hoist at rest."""
    from studies.simulation import Simulation

    sim = Simulation(config.from_dict(hanging(100.0, 4, top="drum")))
    sim.set_torque("top", 0.0)
    sim.step(50)
    assert abs(sim.state["skip/velocity"]) <= 1e-9


def test_an_undriven_drum_that_runs_out_of_rope_stops_the_run_saying_so():
    """A drum with no drive is not checked before the run (its motion is not known): the
    skip falls, the drum spins up and pays out; past its 0.5 m of stored rope the run stops
    with a status that names the drum, not a Newton failure."""
    d = hanging(20.0, 4, top="drum", wrap=1, sets={"top.stored_length": 0.5})
    d["bodies"][0]["torque"] = "none"
    d["solver"]["initial"] = "unloaded"  # an undriven drum has no static state
    with pytest.raises(ValueError, match=r"drum 'top' paid out more rope than it stores") as e:
        _run(d)  # in memory, a failed run raises with its status
    # free fall pays out 0.5 m in sqrt(2 * 0.5 / g) = 0.32 s (the drum's inertia slows it)
    t_fail = float(str(e.value).split("t = ")[1].split()[0])
    assert 0.3 < t_fail < 1.0


def test_the_hoist_example_winds_500_m_up_to_its_minimum():
    """data/examples/hoist.toml, whole (30000 steps, about a second): the skip rises 500 m
    along the profile (the drum's PI on its encoder), the span ends within 0.5 m of its
    20 m minimum, the peak tension stays below twice the static one at the start, and the
    audit closes (measured 3.4e-8)."""
    from studies.run import run

    res = run(config.load(HOIST))
    D, s = res.data, res.summary
    assert res.status == "complete"
    assert D["drum/free_length"][-1] == pytest.approx(20.0, abs=0.5)  # measured 20.0003 m
    assert D["skip/position"][-1] - D["skip/position"][0] == pytest.approx(-500.0, abs=0.5)
    static_top = 1.0e4 * G + MU * 520.0 * G
    assert D["drum/tension"].max() < 1.2 * static_top  # measured 1.10: the ramps' inertia
    assert abs(s["audit_residual"]) <= 1e-6 * s["audit_input_work"]


def test_a_sampled_drive_on_a_drum_follows_the_rope_wound_on_its_inertia():
    """The hoist's PI samples every step, and each torque change jumps the acceleration by
    M^-1 b, taken once at the start. The rope wound on raises the drum's inertia from 5.4e4
    to 7.3e4 kg m^2 (J + mu r^2 stored: 100 m to 600 m), so that jump is corrected by
    Sherman and Morrison's factor for the change at the drum (fem.hoist.drive_gain). With
    the count held (no rebuild refreshes M^-1 b) the audit closes to 3.1e-8 of the run's
    energy scale; with M^-1 b held as taken it was 3.1e-6."""
    from studies.run import run

    res = run(config.load(HOIST, ['mesh.drum_elements="fixed"']))
    assert res.status == "complete"
    assert res.summary["audit_relative"] <= 3e-7  # measured 3.1e-8


@pytest.mark.filterwarnings("ignore::studies.run.CompressionWarning")
def test_the_bounce_keeps_its_adiabatic_invariant_while_the_rope_is_wound_on():
    """A slow change of length keeps a mode's energy over its frequency, E / omega (to
    first order in the rate). The hoist, undamped (alpha = 0, no Kelvin-Voigt), its drum
    heavy enough to be a fixed end (J / r^2 = 2.5e7 kg), the skip started bouncing at
    0.3 m/s, winds 270 m on at 5 m/s: the bounce rises from 0.71 to 1.01 Hz over 40 cycles
    of the constant-speed part. Per cycle, the bounce's amplitude is fitted to the skip's
    velocity relative to the drum's rim (a sinusoid at the tip-mass bar's frequency at that
    length plus a line), its energy is the mode's, ``1/2 M_n / sin^2(beta) (omega A)^2``
    (studies.exact.axial.TipMassBar), and ``log E`` against ``log omega`` has slope 1
    (measured 1.003; E grows 46 %): E constant (slope 0) or E omega (slope 2) would not pass."""
    import tomllib

    from studies.run import run

    d = tomllib.loads(HOIST.read_text())
    d.pop("drive")
    d["cable"]["retardation_time"] = 0.0
    d["bodies"][0]["inertia"] = 1.0e8
    d["bodies"][1]["initial_velocity"] = 0.3
    V, tr = 5.0, 5.0
    th = 270.0 / V - tr
    d["load"].update(speed=V, ramp_time=tr, hold_time=th)
    d["solver"].update(alpha=0.0, t_end=2 * tr + th)
    d["output"]["every"] = 5
    res = run(config.from_dict(d))
    D, t = res.data, res.time
    vrel = D["skip/velocity"] + 2.0 * D["drum/rate"]  # r = 2 m; the skip's axis points down
    rows = []
    tt = tr + 1.0  # the constant-speed part: nothing drives the bounce there
    while True:
        bar = TipMassBar(E=E, rho=RHO, A=A, L=float(np.interp(tt, t, D["drum/free_length"])), m=1e4)
        w = bar.frequencies(1)[0]
        if tt + 2 * math.pi / w > tr + th:
            break
        sel = (t >= tt) & (t < tt + 2 * math.pi / w)
        ts = t[sel] - tt
        basis = np.column_stack([np.cos(w * ts), np.sin(w * ts), np.ones_like(ts), ts])
        co = np.linalg.lstsq(basis, vrel[sel], rcond=None)[0]
        b = bar.betas(1)
        energy = 0.5 * bar.modal_masses(b)[0] / math.sin(b[0]) ** 2 * (co[0] ** 2 + co[1] ** 2)
        rows.append((w, energy))
        tt += 2 * math.pi / w
    w, energy = np.array(rows).T
    assert len(rows) >= 30 and energy.max() / energy.min() > 1.3
    slope = np.polyfit(np.log(w), np.log(energy), 1)[0]
    # the cycle-to-cycle scatter of the fitted energies is 2 % (the other modes, the
    # remeshes); over 40 cycles the slope's standard error is about 0.02
    assert slope == pytest.approx(1.0, abs=0.06)


def test_a_run_stepped_in_pieces_across_the_count_changes_is_the_run_in_one():
    """The loop stops after a step that changes a drum span's count and the same chunk goes
    on (solvers.loop.Integrator._recount): a run stepped from Python a few steps at a time,
    so that changes fall inside pieces, at their ends and between them, records the same
    histories as the run in one, to the bit; the DOF vector grows with the count."""
    from studies.simulation import Simulation

    sets = {"load.hold_time": 3.0, "solver.t_end": 4.5}
    d = hanging(20.0, 4, top="drum", wrap=1, speed=4.0, sets=sets)
    d["output"]["every"] = 1
    whole = Simulation(config.from_dict(d)).run_to_end().result()
    sim = Simulation(config.from_dict(d))
    n0 = len(sim.dof_names)
    sizes = []
    steps = round(4.5 / 2.0e-3)
    for k in range(0, steps, 7):
        sim.step(min(7, steps - k))
        sizes.append(len(sim.dofs()[0]))
    pieces = sim.result()
    assert sizes[-1] == n0 + 3 and len(sim.dof_names) == sizes[-1]  # 4 -> 7 elements
    for key in ("skip/position", "top/tension", "top/elements", "audit/residual"):
        np.testing.assert_array_equal(pieces.data[key], whole.data[key], err_msg=key)
    assert [e["time"] for e in pieces.remesh] == [e["time"] for e in whole.remesh]


@pytest.mark.parametrize("wrap", [1, -1], ids=["lowering", "hoisting"])
def test_a_drum_at_the_spans_end_changes_its_count_as_one_at_its_start(wrap):
    """The same hanging rope with its span turned round (from the skip up to the drum,
    ``end_wrap``, the skip's force and coordinate turned with it): the drum-side element
    is then the span's last, and the splits and merges at it give the same run to
    round-off (measured 4e-14 m, 6e-8 N of 3e4), the counts 8 -> 11 paid out, 8 -> 7
    wound on."""
    sets = {"load.hold_time": 3.0, "solver.t_end": 4.5}
    if wrap == -1:
        sets = {"load.hold_time": 1.5, "solver.t_end": 3.0}
    a = _run(hanging(40.0, 8, top="drum", wrap=wrap, speed=4.0, sets=sets))
    d = hanging(40.0, 8, top="drum", wrap=wrap, speed=4.0, sets=sets)
    d["spans"][0] = {
        "name": "rope", "start": "skip", "end": "top", "length": 40.0, "angle": math.pi / 2,
        "end_wrap": -wrap,
    }  # fmt: skip
    d["bodies"][1]["force"] *= -1.0
    b = _run(d)
    assert a.status == b.status == "complete"
    A, B = a.data, b.data
    assert (A["top/elements"][0], A["top/elements"][-1]) == ((8, 11) if wrap == 1 else (8, 7))
    np.testing.assert_array_equal(A["top/elements"], B["top/elements"])
    np.testing.assert_allclose(B["top/free_length"], A["top/free_length"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(-B["skip/position"], A["skip/position"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(B["top/tension"], A["top/tension"], rtol=1e-9)
    h = B["spans/rope/element_length"]  # the drum's element is the last of each record
    n = B["top/elements"]
    inner = np.concatenate([row[: k - 1] for row, k in zip(h, n, strict=True)])
    np.testing.assert_allclose(inner, 5.0, rtol=1e-12)


def _free_drum(sets: dict) -> dict:
    """The hanging rope of 40 m in 8 elements (its minimum, two of them, is 10 m) from a
    drum with no torque of its own (a positive rotation winds the rope on)."""
    d = hanging(40.0, 8, top="drum", wrap=-1, sets=sets)
    d["bodies"][0]["torque"] = "none"
    return d


def test_a_speed_law_that_winds_a_drum_past_its_limits_is_refused_with_the_time(tmp_path):
    """A drum's speed law is checked before the run as a length law is (issue 26): 2 rad/s
    on a 1 m drum winds 30 m in by t = 15 s, the minimum; paying out at 2 rad/s empties
    its 100 m at t = 50 s. Refused by Simulation.prescribe and in load.history, naming the
    time (exact: the law's integral is exact between its knots)."""
    from studies.simulation import Simulation

    sim = Simulation(
        config.from_dict(_free_drum({"solver.t_end": 20.0, "solver.initial": "unloaded"}))
    )
    with pytest.raises(
        ValueError,
        match=r"^prescribe\('top', speed=\.\.\.\): top\.speed: drum 'top' winds span 'rope' "
        r"below its minimum length 10 m at t = 15 s",
    ):
        sim.prescribe("top", speed=2.0)
    # a law that turns back in time is not refused: 2 rad/s for 10 s, then back
    sim.prescribe("top", speed=([0.0, 10.0, 20.0], [2.0, 2.0, -2.0]))
    csv = tmp_path / "law.csv"
    csv.write_text("t,top.speed\n0,-2\n60,-2\n")
    d = _free_drum({"solver.t_end": 60.0, "solver.initial": "unloaded"})
    d["load"]["history"] = str(csv)
    with pytest.raises(
        ValueError, match=r"top\.speed: drum 'top' pays out more than its stored 100 m at t = 50 s"
    ):
        config.from_dict(d)


def test_a_free_drum_that_winds_its_span_below_its_minimum_stops_the_run_saying_so():
    """A drum on no law (its own inertia, 2 rad/s at t = 0, nearly a flywheel) winds the
    rope in at 2 m/s: the run stops when the span passes its 10 m minimum, at about t = 15 s
    (measured 15.08: the skip's weight slows the flywheel by 1e-3 rad/s^2), with a status
    that names the drum and the span, not a Newton failure."""
    d = _free_drum({"solver.t_end": 20.0, "solver.initial": "unloaded"})
    d["bodies"][0].update(inertia=1.0e7, initial_velocity=2.0)
    d["output"]["every"] = 50
    with pytest.raises(
        ValueError,
        match=r"drum 'top' wound span 'rope' in to 9\.99\d* m, below its minimum length 10 m",
    ) as e:
        _run(d)  # in memory, a failed run raises with its status
    t_fail = float(str(e.value).split("t = ")[1].split()[0])
    assert t_fail == pytest.approx(15.0, abs=0.2)


def test_the_rope_stored_on_a_drum_turns_with_it():
    """A free drum (J = 500 kg m^2, r = 1 m, 100 m of rope on it) lets a 1 t skip fall on
    40 m of rope. The rope on the drum turns with it and the rope arriving at the rim moves
    with it, so the rigid system's inertia on the line is constant, ``m = J / r^2 + M +
    mu (L_0 + s_0)``, while the hanging weight grows with the rope paid out: ``m x'' = g (M
    + mu (L_0 + x))``, ``x = (M / mu + L_0) (cosh(k t) - 1)`` with ``k^2 = mu g / m``
    (Cayley's variable-mass problem; docs/theory.md 3.7). The drum's paid-out length
    follows it to 1.1e-3 m over 3 s (22.1 m; the elastic rope's bounce about the rigid
    motion): without the stored rope's inertia the rigid motion reaches 32.7 m. The audit,
    with the stored rope's kinetic energy and its flux, closes to 9e-8."""
    d = hanging(
        40.0, 20, top="drum", wrap=1,
        sets={"solver.t_end": 3.0, "solver.initial": "unloaded", "output.every": 5},
    )  # fmt: skip
    d["bodies"][0]["torque"] = "none"
    d["cable"]["retardation_time"] = 2e-2  # damps the release's bounce
    res = _run(d)
    assert res.status == "complete"
    t, paid = res.time, res.data["top/paid_out"]
    M, J, r, L0, s0 = 1000.0, 500.0, 1.0, 40.0, 100.0
    k = math.sqrt(MU * G / (J / r**2 + M + MU * (L0 + s0)))
    exact = (M / MU + L0) * (np.cosh(k * t) - 1.0)
    assert exact[-1] > 20.0
    assert np.abs(paid - exact).max() <= 2e-3  # measured 1.1e-3
    s = res.summary
    assert abs(s["audit_residual"]) <= 1e-6 * s["audit_input_work"]  # measured 9e-8
