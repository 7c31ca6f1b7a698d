"""Traction at the drive wheel (issue 25): the lumped capstan element of fem/traction.py
against the capstan law of studies/exact/capstan.py, the no-slip model it extends, and the
energy audit (docs/theory.md, 3.9)."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from fem import config
from studies.exact import capstan
from studies.figures import run_figure
from studies.results import read_run
from studies.run import run

HERE = Path(__file__).resolve().parent

# 4 elements per span: the capstan element lives at the wheel, the spans only carry the
# tensions to it, and each run stays well under a second once compiled
SMALL = ["mesh.elements_per_span=4", 'output.fields="spans"']

# The force the contact transmits while sliding, from Newton's law for the arc's lumped
# material (tight - slack + m a), over the capstan limit: what is left is the central
# difference quotient of the recorded speed for a (O(dt^2) of the slip's jerk) and the
# HHT (alpha = -0.05) weighting of the residual; measured 5e-4 (0.3 N of 578 N)
SLIDING_BALANCE_RTOL = 2e-3
# The tension ratio (T1 - m v^2) / (T2 - m v^2) while sliding against exp(mu theta): the
# tensions also accelerate the arc's lumped material (2.2 kg at 4 elements per span, up
# to 11 N here, of T2 = 3000 N); measured 3.1e-3
SLIDING_RATIO_RTOL = 5e-3

# The distributed arc's steady slip arc against Euler-Eytelwein's, in arc elements: the
# discrete slip zone ends at a node, so it is resolved to about an element (measured -0.63,
# -0.76 and -0.02 elements at 8, 16 and 32, -0.55 at 64: a quantisation, no smooth order)
SLIP_ARC_ELEMENTS = 1.0
# Its tension on the slip arc against T2' exp(mu phi) at the elements' midpoints, at 16 and
# 32 elements (measured 5.5e-4 and 2.1e-4; 2.0e-3 at 8): the exponential's midpoint error
SLIP_TENSION_RTOL = 1e-3
# The slip arc's length read from the tension (the slip zone's fitted exponential extended
# to T1'): its error converges, measured -7.4e-3, -2.0e-3, -6.4e-4 rad at 8, 16, 32
# (fitted order 1.8); the bound on the order leaves room for the approach to the O(eps)
# floor (-2.8e-4 at 64), the bound on the finest error twice its measured value
SLIP_ARC_FIT_ORDER = 1.4
SLIP_ARC_FIT_ERROR = 1.3e-3
# Every stick-arc element's mean tension against T1: the stuck material keeps the strain it
# entered with, and the tight tension rises by 1.2 N/s while it passes (measured -1e-4 to
# -4.5e-4 at 8..64 elements); the central strain the contact used before left an
# alternating pattern of +-2..6 % there (docs/traction.md)
STICK_TENSION_RTOL = 1e-3
# The rim's speed over the tight side's (relative to the wheel's axle, span a's strain rise
# included), minus 1: creep theory's 0 (the whole creep is in the slip arc); measured
# -1.8e-8 at 8..64 elements, where the central strain left 1e-5..1e-4 with the entry node
# sliding; the bound is 1e-3 of the whole creep (T1 - T2)/(EA + T1 - T0) = 1.03e-3
RIM_CREEP = 1e-6

# Audit residual over the input work: the no-slip model's acceptance level
# (tests/cable_tolerances.py AUDIT_FRACTION), which the issue asks the friction to keep
AUDIT_FRACTION = 5e-3


def _run(*sets, t_end=0.5, every=10):
    return run(
        config.load(
            "data/paper.toml", [*SMALL, f"solver.t_end={t_end}", f"output.every={every}", *sets]
        )
    )


def _ratio_limit(mu):
    return capstan.capstan_limit(mu, math.pi)


# ------------------------------------------------------------------- the no-slip limit


def test_no_friction_keeps_todays_bits():
    """drive.friction absent or inf is today's model: the histories of the base commit
    (85f5b4f, tests/data/traction_no_slip_reference.npz, same settings) to the bit."""
    ref = np.load(HERE / "data" / "traction_no_slip_reference.npz")
    for sets in ((), ("drive.friction=inf",)):
        r = _run(*sets)
        np.testing.assert_array_equal(r.time, ref["time"])
        for key in ref.files:
            if key != "time":
                np.testing.assert_array_equal(r.data[key.replace("__", "/")], ref[key], key)
        assert not any("traction" in k for k in r.data)


# --------------------------------------------------------------------- gross slip


def test_gross_slip_starts_at_the_capstan_limit_and_slides_at_it():
    """The ramp raises the drive torque through the limit of mu = 0.05 (ratio 1.17): the arc
    sticks below it, slides from there at the limit, and the wheel's and the material's
    speeds part."""
    mu = 0.05
    cfg = config.load(
        "data/paper.toml",
        [*SMALL, 'output.fields="full"', "solver.t_end=0.4", "output.every=1"],
    )
    r = run(cfg.with_({"drive.friction": mu}))
    d = r.data
    sliding = d["W1/traction/sliding"] > 0.0
    assert sliding.any() and not sliding[0]
    onset = int(np.argmax(sliding))
    tight, slack = d["spans/a/tension_end"], d["spans/upper/tension_start"]
    rim = d["W1/rate"] * cfg.towing_wheel.radius
    v_mat = rim + d["W1/traction/slip_velocity"]
    m_v2 = cfg.cable.mu * v_mat**2
    ratio = (tight - m_v2) / (slack - m_v2)
    limit = capstan.capstan_limit(mu, math.pi)
    # sticking: below the limit, and the material moves with the rim exactly (the slip is
    # held: its rate is zero, not the round-off of a stick spring's)
    assert (ratio[:onset] < limit).all()
    assert not d["W1/traction/slip_velocity"][:onset].any()
    # sliding: the speeds part (the material slips back, against the drive, by more than
    # a millimetre per second by the end)
    assert d["W1/traction/slip_velocity"][-1] < -1e-3
    # ... and the force the contact transmits, by Newton's law for the arc's lumped
    # material (the halves of the two elements at the tangent points) from the recorded
    # tensions and acceleration, is the capstan limit: 2 tanh(mu theta / 2) (T_mean - m v^2)
    # is exp(mu theta) = T1'/T2' for a massless arc (studies.exact.capstan)
    h = d["spans/a/element_length"][:, -1] + d["spans/upper/element_length"][:, 0]
    m_arc = 0.5 * cfg.cable.mu * h
    a_mat = np.gradient(v_mat, r.time)
    inner = sliding.copy()
    inner[onset] = False  # the difference quotient of a is one-sided across the onset
    transmitted = np.abs(tight - slack + m_arc * a_mat)[inner]
    t_mean = 0.5 * (tight + slack)[inner]
    lo = capstan.transmissible_force  # with T2 = T_mean - F/2 the two forms are one law
    limit_force = np.array(
        [lo(tm - 0.5 * f, cfg.cable.mu, v, mu, math.pi) for tm, f, v in
         zip(t_mean, transmitted, v_mat[inner], strict=True)]
    )  # fmt: skip
    np.testing.assert_allclose(transmitted, limit_force, rtol=SLIDING_BALANCE_RTOL)
    # the tension ratio is at the limit but for the arc's inertia (m a, up to 11 N here)
    np.testing.assert_allclose(ratio[sliding], limit, rtol=SLIDING_RATIO_RTOL)
    # the onset is where the exact law puts it, within one step's change of the tension
    t1 = capstan.slip_onset_tight(slack[onset], cfg.cable.mu, v_mat[onset], mu, math.pi)
    assert abs(tight[onset] - t1) <= np.abs(np.diff(tight[onset - 2 : onset + 1])).max()
    # the dissipation is positive while sliding
    assert (d["W1/traction/friction_power"][inner] > 0.0).all()


def test_energy_audit_closes_through_stick_slip_transitions():
    """Ramp up and down in 1.2 s at mu = 0.1: the arc slides in both ramps (driving and
    braking) and sticks in between; the audit, with the friction's work, closes."""
    r = _run(
        "drive.friction=0.1",
        "load.ramp_time=0.5",
        "load.hold_time=0.2",
        t_end=1.3,
        every=1,
    )
    s = r.data["W1/traction/sliding"] > 0.0
    transitions = int(np.count_nonzero(np.diff(s.astype(int))))
    assert transitions >= 3, transitions  # stick -> slide -> stick -> slide
    assert r.summary["audit_passed"]
    assert abs(r.summary["audit_relative"]) < AUDIT_FRACTION
    assert r.audit.work["friction"] < 0.0  # friction only takes energy out


# ---------------------------------------------------------------------------- output


def test_traction_channels_in_the_results_file(tmp_path):
    out = tmp_path / "t.h5"
    cfg = config.load(
        "data/paper.toml",
        [*SMALL, "solver.t_end=0.1", "output.every=10", "drive.friction=0.6"],
    )
    run(cfg, out)
    with h5py.File(out) as f:
        g = next(iter(f.values()))
        for name, unit in (
            ("slip_velocity", "m/s"),
            ("contact_force", "N"),
            ("friction_power", "W"),
            ("sliding", "1"),
            ("slip_arc", "rad"),
            ("tension_ratio", "1"),
        ):
            ds = g[f"W1/traction/{name}"]
            assert ds.attrs["units"] == unit
            assert np.isfinite(ds[()]).all()
        run_name = next(iter(f))
    # the run's figure (studies.run --plot) shows the slip and the tension ratio
    fig, _ = run_figure(read_run(out, run_name))
    titles = [ax.get_title() for ax in fig.axes]
    assert "slip at W1" in titles and "tension ratio at W1" in titles, titles


# ----------------------------------------------------------------------------- input


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (["drive.friction=-0.1"], "drive.friction = -0.1: must be >= 0"),
        (["mesh.elements_on_wheel=0"], "mesh.elements_on_wheel = 0: must be >= 1"),
        (
            ["mesh.elements_on_wheel=3"],
            "mesh.elements_on_wheel = 3: must be 1 unless",
        ),
        (["drive.friction=0.3", 'system.model="paper"'], "drive.friction = 0.3: must be inf"),
        (["drive.friction=0.3", 'cable.kinematics="planar"'], "drive.friction = 0.3: must be inf"),
        (["drive.stick_stiffness=1e9"], "must be 0 unless drive.friction is finite"),
        (
            ["drive.friction=0.3", "drive.stick_stiffness=1e9"],
            "drive.stick_stiffness = 1000000000.0: must be 0 with mesh.elements_on_wheel = 1",
        ),
        (["drive.friction=nan"], "drive.friction = nan: must be a number"),
        (["drive.friction=0.3", 'mesh.mass_matrix="paper"'], "mesh.mass_matrix = 'paper': must"),
    ],
)
def test_bad_friction_input_is_one_error_line(sets, key, capsys, tmp_path):
    from studies import run as run_mod

    out = tmp_path / "r.h5"
    args = ["--config", "data/paper.toml", "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    code = run_mod.main(args)
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert key in err
    assert not out.exists()


ELEVATOR = (HERE.parent / "data" / "examples" / "elevator.toml").read_text()
SHEAVE = "inertia = 20.0              # kg m^2"


def _sheave(extra: str) -> str:
    assert SHEAVE in ELEVATOR
    return ELEVATOR.replace(SHEAVE, f"inertia = 20.0\n{extra}")


@pytest.mark.parametrize(
    ("text", "sets", "key"),
    [
        # the drum is driven but not wrapped: one span ends on it
        ((HERE.parent / "data" / "examples" / "drum_vehicle.toml").read_text(),
         ["drive.friction=0.3"], "drive.friction = 0.3: must be inf (no slip) unless the cable"),
        # the elevator's sheave is driven and wrapped, but no wrap angle is given
        (ELEVATOR, ["drive.friction=0.3"], "bodies[0].wrap_angle = 0.0: must be > 0"),
        (_sheave("wrap_angle = -1.0"), ["drive.friction=0.3"],
         "bodies[0].wrap_angle = -1.0: must be >= 0"),
        # a wrap angle without friction would be ignored
        (_sheave("wrap_angle = 3.0"), [], "bodies[0].wrap_angle = 3.0: must be 0 unless"),
    ],
)  # fmt: skip
def test_bad_friction_input_on_a_custom_system(text, sets, key):
    with pytest.raises(ValueError) as exc:
        config.loads(text, sets)
    assert str(exc.value).startswith(key), exc.value


def test_friction_on_a_custom_wrapped_sheave_runs():
    """The elevator's sheave with friction: the car is lifted, the arc sticks (its rope
    tensions differ by far less than the capstan limit of mu = 0.3 over half a turn)."""
    cfg = config.loads(
        _sheave(f"wrap_angle = {math.pi}"),
        ["drive.friction=0.3", "solver.t_end=0.2", "mesh.elements_per_span=4"],
    )
    r = run(cfg)
    assert r.summary["audit_passed"]
    assert not r.data["sheave/traction/sliding"].any()


# --------------------------------------------------------------------------- envelope


def test_envelope_dynamic_option_judges_slip_from_runs_with_friction(tmp_path):
    """studies.envelope --dynamic: the cases run with drive.friction, and the no-slip
    verdict is that the arc never slid.  At 2 m/s and mu = 0.3 (limit 2.57) the paper's
    3500 N sticks (static ratio 2.16) and 1500 N slides in the ramp."""
    from studies import envelope

    out = tmp_path / "env.h5"
    ec = envelope.EnvelopeConfig(
        speeds=(2.0,),
        pretensions=(1500.0, 3500.0),
        friction=0.3,
        elements_per_span=4,
        workers=1,
        out=str(out),
        progress=False,
        dynamic=True,
    )
    g = envelope.run(ec)
    assert g["slip_fraction"][0, 0] > 0.0 and 0.0 < g["first_slip_time"][0, 0] < 2.0
    assert g["slip_fraction"][0, 1] == 0.0 and np.isnan(g["first_slip_time"][0, 1])
    assert g["capstan_ratio"][0, 1] < capstan.capstan_limit(0.3, math.pi)
    assert envelope.least_pretension(ec, g)[0][2] == 3500.0  # least with no slip
    with h5py.File(out) as f:
        assert f["envelope"].attrs["dynamic"] == 1
        assert f["envelope/slip_fraction"].attrs["units"] == "1"


def test_envelope_dynamic_option_is_refused_with_the_planar_cable():
    from studies import envelope

    with pytest.raises(ValueError, match="--dynamic with --planar"):
        envelope.EnvelopeConfig(dynamic=True, planar=True)


def test_compiled_friction_matches_the_interpreted_loop():
    """The same steps through a slip onset, compiled (bordered-banded solver) and
    interpreted (CHOLMOD): Newton's tolerance 1e-8 apart at most, as tests/test_cable_loop.py
    (6 s here)."""
    sets = ["drive.friction=0.05"]
    cc = _run(*sets, t_end=0.25, every=5)
    py = _run(*sets, 'solver.backend="python"', t_end=0.25, every=5)
    assert cc.data["W1/traction/sliding"].any()
    for key in ("vehicle/velocity", "W1/rate", "W1/traction/slip_velocity", "spans/a/tension_end"):
        scale = np.abs(py.data[key]).max()
        assert np.abs(cc.data[key] - py.data[key]).max() <= 1e-9 * scale, key


# ------------------------------------------------------------------- the distributed arc

# The steady drive of Euler-Eytelwein's creep theory: the towing loop at 1 m/s held for
# 11 s, the vehicle's drag raised to 1400 N s^2/m^2 for a steady load T1 - T2 = 1400 N,
# mu = 0.3 (limit 2.57, never reached in the ramp); averages over the last 2 s
CREEP = [
    "mesh.elements_per_span=4",
    'output.fields="spans"',
    "output.every=10",
    "load.speed=1.0",
    "load.ramp_time=2.0",
    "load.hold_time=12.0",
    "solver.t_end=13.0",
    "vehicle.drag_coefficient=1400.0",
    "drive.friction=0.3",
]


def _slope(t, y):
    return np.polyfit(t, y, 1)[0]


def test_distributed_arc_finds_euler_eytelweins_slip_arc_and_creep():
    """Below the limit the arc sticks from the entry with the rim and slides at the exit,
    over theta_s = ln(T1'/T2')/mu, with T' = T2' exp(mu phi) on the slip arc and the tight
    tension on the stick arc, and the tight side moves at the rim's speed: the whole creep
    is in the slip arc (studies.exact.capstan; arcs of 8, 16, 32 elements)."""
    mu = 0.3
    ns = (8, 16, 32)
    fit_error = []
    for n in ns:
        cfg = config.load("data/paper.toml", [*CREEP, f"mesh.elements_on_wheel={n}"])
        r = run(cfg)
        d, t = r.data, r.time
        late = t > 11.0
        tl = t[late]
        T1 = d["spans/a/tension_end"][late].mean()
        T2 = d["spans/upper/tension_start"][late].mean()
        v1 = d["vehicle/velocity"][late].mean()
        m, EA = cfg.cable.mu, cfg.cable.EA
        theta_s = capstan.slip_arc(T1, T2, m, v1, mu)
        el = math.pi / n  # one arc element's angle: the slip arc's resolution
        assert abs(d["W1/traction/slip_arc"][late].mean() - theta_s) <= SLIP_ARC_ELEMENTS * el
        # the tension along the arc, at element midpoints, angle phi from the exit
        phi = math.pi - (np.arange(n) + 0.5) * el
        tension = d["W1/traction/arc_tension"][late]
        slip = phi < theta_s - el  # whole elements inside the exact slip arc
        if n > 8:
            exact = capstan.slip_arc_tension(phi[slip], T2, m, v1, mu)
            np.testing.assert_allclose(tension[:, slip].mean(axis=0), exact, rtol=SLIP_TENSION_RTOL)
        stick = phi > theta_s + el
        np.testing.assert_allclose(tension[:, stick].mean(axis=0), T1, rtol=STICK_TENSION_RTOL)
        # the slip zone's exponential, fitted, reaches T1' at the slip arc's end
        c = m * v1**2
        sliding = d["W1/traction/arc_sliding"][late].min(axis=0) == 1.0
        both = sliding[:-1] & sliding[1:]  # elements between two nodes that always slid
        k, b = np.polyfit(phi[both], np.log(tension[:, both].mean(axis=0) - c), 1)
        fit_error.append(abs((math.log(T1 - c) - b) / k - theta_s))
        # the entry node sticks: no step between the span's tension and the arc's
        assert not d["W1/traction/arc_sliding"][late][:, 0].any()
        # the tight side's material speed relative to the wheel's axle, at the tangent
        # point: the vehicle's, less the carriage's (it moves in, 2.4e-4 m/s: the tight span
        # shortens, the slack one grows), plus span a's stretching as its tension rises
        rim = _slope(tl, 0.4 * d["W1/angle"][late])  # r1 = 0.4 m
        tight = (
            _slope(tl, d["vehicle/position"][late])
            - _slope(tl, d["W1/carriage"][late])
            + d["spans/a/length"][late].mean() * _slope(tl, d["spans/a/tension_mean"][late]) / EA
        )
        assert abs(rim / tight - 1.0) < RIM_CREEP
        assert abs(r.summary["audit_relative"]) < AUDIT_FRACTION
    order = -np.polyfit(np.log(ns), np.log(fit_error), 1)[0]
    assert order > SLIP_ARC_FIT_ORDER
    assert fit_error[-1] < SLIP_ARC_FIT_ERROR


def test_distributed_arc_audit_closes_through_gross_slip():
    """The ramp of test_energy_audit_closes_through_stick_slip_transitions on an arc of 8
    elements: every node slides in both ramps and the audit closes."""
    r = _run(
        "drive.friction=0.1",
        "mesh.elements_on_wheel=8",
        "load.ramp_time=0.5",
        "load.hold_time=0.2",
        t_end=1.3,
        every=1,
    )
    assert (r.data["W1/traction/sliding"] == 1.0).any()
    assert r.summary["audit_passed"]
    assert abs(r.summary["audit_relative"]) < AUDIT_FRACTION
    assert r.audit.work["friction"] < 0.0


def test_distributed_arc_channels_open_in_xarray_with_their_own_dimensions(tmp_path):
    """arc_tension (per arc element) and arc_sliding (per arc node) have lengths n and
    n + 1 in one group: each its own dimension (element, node), readable without warning."""
    xr = pytest.importorskip("xarray")
    out = tmp_path / "arc.h5"
    cfg = config.load(
        "data/paper.toml",
        [*SMALL, "solver.t_end=0.05", "drive.friction=0.3", "mesh.elements_on_wheel=4"],
    )
    run(cfg, out)
    r = read_run(out, "run")
    assert r.data["W1/traction/arc_tension"].shape[1] == 4
    assert r.data["W1/traction/arc_sliding"].shape[1] == 5
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.open_dataset(out, group="run/W1/traction", engine="h5netcdf")
        assert ds["arc_tension"].dims == ("time", "element")
        assert ds["arc_sliding"].dims == ("time", "node")
        ds.close()


def test_distributed_arc_keeps_the_cable_mass():
    """The material flows between the spans and the arc: their total reference length (and
    mass) is constant, through gross slip, to round-off of ~100 additions of O(10 m)."""
    r = _run("drive.friction=0.1", "mesh.elements_on_wheel=8", t_end=0.6, every=5)
    assert (r.data["W1/traction/sliding"] > 0.0).any()
    mass = r.data["conservation/cable_mass"]
    np.testing.assert_allclose(mass, mass[0], rtol=1e-12)
    L = config.load("data/paper.toml").tank.length
    # the loop's 2 L plus the arc's pi r of cable
    assert mass[0] == pytest.approx(0.22019 * (2 * L + math.pi * 0.4), rel=1e-12)
