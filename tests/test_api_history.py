"""Time-history inputs and prescribed speeds (issue 23): ``load.history``, ``Simulation.
set_history`` and ``Simulation.prescribe`` (fem/inputs.py, fem/history.py).

Each result is checked against a second method: a tabulated force against the same force
given as a constant or set from Python at each step, a prescribed wheel speed against the
drive torque that produces it, and every run's energy audit.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fem import config
from studies.run import run
from studies.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
TIP = ROOT / "data" / "examples" / "tip_mass.toml"
PAPER = ROOT / "data" / "paper.toml"
# the tip-mass bar, 4 elements, 200 steps of 1e-4 s (its first period is 4.6 ms)
T_END = 0.02
SHORT = ["mesh.elements_per_span=4", f"solver.t_end={T_END}"]


def _tip(*extra: str):
    return config.load(TIP, [*SHORT, *extra])


def _csv(path: Path, header: str, rows) -> Path:
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(x)) for x in r) for r in rows))
    return path


def _passed(res) -> None:
    """Complete, and the energy audit closed within output.audit_tolerance."""
    assert res.status == "complete" and res.summary["audit_passed"] == 1, res.status


def _same(a, b, key: str) -> None:
    assert np.array_equal(np.asarray(a.data[key]), np.asarray(b.data[key])), key


# ----------------------------------------------------------------------- loads


def test_a_zero_history_changes_no_bit(tmp_path):
    """A table of zeros goes through the same kernels as a real one and must leave every
    record as a run without a table has it (so does the empty table of every run: the
    base commit's records were compared bit for bit, see the commit message)."""
    plain = run(_tip())
    csv = _csv(tmp_path / "zero.csv", "t,tip.force", [(0.0, 0.0), (T_END, 0.0)])
    zero = run(_tip(f'load.history="{csv}"'))
    assert plain.data.keys() == zero.data.keys()
    for key in plain.data:
        _same(plain, zero, key)


def test_a_constant_history_force_is_the_constant_force(tmp_path):
    """200 N tabulated on the tip against 200 N from set_force and against the config's
    force raised by 200 N: the same f_ext at every evaluation, so the same positions,
    velocities and tensions (measured: the same bits; 3500 + 200 is exact in binary;
    1e-12 would allow a sum taken in another order)."""
    csv = _csv(tmp_path / "c.csv", "t,tip.force", [(0.0, 200.0), (1.0, 200.0)])
    tab = run(_tip(f'load.history="{csv}"'))
    sim = Simulation(_tip())
    sim.set_force("tip", 200.0)
    sim.run_to_end()
    stepped = sim.result()
    raised = config.from_dict(config.to_dict(_tip()))
    data = config.to_dict(raised)
    data["bodies"][1]["force"] = 3700.0
    const = run(config.from_dict(data))
    assert abs(tab.data["tip/position"][-1]) > 1e-5  # it moved: the force acts
    for other in (stepped, const):
        for key in ("tip/position", "tip/velocity", "spans/bar/tension_mean"):
            np.testing.assert_allclose(tab.data[key], other.data[key], rtol=1e-12, atol=1e-15)
    _passed(tab)


def _ramp(t):
    return 800.0 * t / T_END  # N: 0 -> 800 N over the run


def test_a_ramp_force_is_interpolated_linearly_inside_the_step(tmp_path):
    """A ramp tabulated at its two ends against two ways of stepping with set_force.

    HHT (alpha = 0 here) evaluates the load at the step's end, t_{n+1}: set_force(F(t_{n+1}))
    before each step is the linear interpolation at the step times: the same records
    (measured: to the bit). set_force(F(t_n)) is a zero-order hold, one step late: O(dt)
    off (measured 1.02e-2 of the largest displacement at dt = 1e-4 s), half as far with
    half the step (ratio 2.000 measured). The audit closes with the ramp's work, which
    equals the trapezoidal integral of F v over the records (a second method)."""
    csv = _csv(tmp_path / "ramp.csv", "t,tip.force", [(0.0, 0.0), (T_END, _ramp(T_END))])

    def tabulated(dt):
        return run(_tip(f'load.history="{csv}"', f"solver.dt={dt}"))

    def stepped(dt, late):
        sim = Simulation(_tip(f"solver.dt={dt}"))
        sim.step(0)  # the start (its acceleration) with the force at t = 0, F(0) = 0
        while not sim.done:
            sim.set_force("tip", _ramp(sim.t + (0.0 if late else sim.dt)))
            sim.step()
        return sim.result()

    tab = tabulated(1e-4)
    x = tab.data["tip/position"]
    scale = np.abs(x).max()
    lead = stepped(1e-4, late=False)
    # allowed: the round-off of 200 steps, should the interpolated force and F(t_{n+1})
    # differ in their last bits (the same formula here: no bit differs)
    np.testing.assert_allclose(lead.data["tip/position"], x, rtol=0, atol=1e-10 * scale)
    errs = []
    for dt in (1e-4, 5e-5):
        ref = tabulated(dt).data["tip/position"]
        zoh = stepped(dt, late=True).data["tip/position"]
        errs.append(np.abs(zoh - ref).max() / scale)
    assert errs[0] > 1e-3  # the hold is measurably one step late ...
    assert 1.9 < errs[0] / errs[1] < 2.1  # ... by O(dt)
    _passed(tab)
    t, v = tab.time, tab.data["tip/velocity"]
    p = (3500.0 + _ramp(t)) * v  # the config's 3500 N and the ramp
    work = np.sum(0.5 * np.diff(t) * (p[1:] + p[:-1]))
    # the loop integrates the same trapezoid at every step (output.every = 1)
    assert tab.data["audit/work/applied_force"][-1] == pytest.approx(work, rel=1e-9)


def test_a_history_torque_is_set_torque(tmp_path):
    """A tabulated 40 N m on W1 of the paper's loop (beside its feed-forward) and
    set_torque's 40 N m: the same records (measured: the same bits in the state
    channels; the audit's applied work 1e-14 J apart, its power summed in another
    order)."""
    cfg = config.load(PAPER, ["mesh.elements_per_span=4", "solver.t_end=0.3"])
    csv = _csv(tmp_path / "m.csv", "t,W1.torque", [(0.0, 40.0), (0.3, 40.0)])
    tab = run(cfg.with_({"load.history": str(csv)}))
    sim = Simulation(cfg)
    sim.set_torque("W1", 40.0)
    ref = sim.run_to_end().result()
    for key in ("W1/rate", "vehicle/position", "spans/a/tension_mean", "audit/work/applied_force"):
        np.testing.assert_allclose(tab.data[key], ref.data[key], rtol=1e-12, atol=1e-12)
    assert tab.data["W1/rate"][-1] != run(cfg).data["W1/rate"][-1]  # it acts
    _passed(tab)


def test_a_history_force_acts_on_the_planar_cable_as_set_force(tmp_path):
    """The planar kernels take the same tables: a tabulated 150 N pull on the vehicle and
    set_force's 150 N give the same records to round-off, and the audit closes."""
    cfg = config.load(
        PAPER, ["cable.kinematics=planar", "mesh.elements_per_span=4", "solver.t_end=0.1"]
    )
    csv = _csv(tmp_path / "v.csv", "t,vehicle.force", [(0.0, 150.0), (0.1, 150.0)])
    tab = Simulation(cfg.with_({"load.history": str(csv)})).run_to_end().result()
    sim = Simulation(cfg)
    sim.set_force("vehicle", 150.0)
    ref = sim.run_to_end().result()
    for key in ("vehicle/position", "spans/a/tension_mean", "W1/rate"):
        np.testing.assert_allclose(tab.data[key], ref.data[key], rtol=1e-12, atol=1e-12)
    _passed(tab)


@pytest.mark.parametrize("mass", [1.0, 590.0])
def test_the_bodies_a_history_is_checked_against_are_the_models(mass):
    """fem.config checks a table against input_bodies (it cannot import fem.topology):
    they must be the towing loop's own (a carriage, mass > 0, takes a force)."""
    from fem.topology import towing_loop

    cfg = config.load(PAPER, [f"towing_wheel.carriage_mass={mass}"])

    def key(bodies):
        return [(b.name, b.kind, b.mass, b.force_amplitude) for b in bodies]

    assert key(config.input_bodies(cfg)) == key(towing_loop(cfg)[0])


def test_a_history_on_the_8dof_model_is_refused(tmp_path):
    csv = _csv(tmp_path / "v.csv", "t,vehicle.force", [(0.0, 1.0), (9.0, 1.0)])
    with pytest.raises(ValueError, match="must be '' with system.model = 'paper'"):
        config.load(PAPER, ["system.model=paper", f'load.history="{csv}"'])


def test_set_history_replaces_and_covers_the_rest_of_the_run():
    """A table given from Python mid-run acts from then on, and must reach t_end."""
    sim = Simulation(_tip())
    sim.step(50)
    x50 = sim.state["tip/position"]
    with pytest.raises(ValueError, match="covers t = 0.005 ... 0.01 s, but the run needs"):
        sim.set_history("tip", "force", [0.005, 0.01], [1.0, 1.0])
    sim.set_history("tip", "force", [0.0, T_END], [100.0, 100.0])
    sim.set_history("tip", "force", [0.0, T_END], [300.0, 300.0])  # replaces the first
    sim.run_to_end()
    ref = Simulation(_tip())
    ref.step(50)
    assert ref.state["tip/position"] == x50
    ref.set_force("tip", 300.0)
    ref.run_to_end()
    np.testing.assert_allclose(
        sim.result().data["tip/position"], ref.result().data["tip/position"], rtol=1e-12
    )
    assert sim.result().status == "complete"


# -------------------------------------------------------------------- motions


def _loop(*extra: str):
    # the paper's loop, coarse, short (within the speed ramp), every step recorded;
    # alpha = 0: HHT's equation is then the instantaneous balance the reaction is taken
    # from (with alpha = -0.05 the two torques differ by 1.1e-4 of the peak, O(alpha dt))
    return config.load(
        PAPER,
        ["mesh.elements_per_span=4", "solver.t_end=0.5", "solver.alpha=0.0", "output.every=1"]
        + list(extra),
    )


def test_a_prescribed_wheel_speed_is_followed_and_its_reaction_is_the_drive_torque():
    """The drive's feed-forward torque turns W1; its speed, recorded at every step, is
    then prescribed on a loop without drive. The law holds to round-off at every step,
    and the torque that holds it is the drive's torque (a second method): measured 6.3e-8
    of its peak apart, the vehicle 2e-11 m; 1e-6 allows Newton's tolerance (1e-8 of the
    force scale) over the iterations whose tangents differ in the two runs. The energy
    audit closes with the reaction's work."""
    driven = run(_loop())
    t, w = driven.time, driven.data["W1/rate"]
    sim = Simulation(_loop("load.torque=none"))
    sim.prescribe("W1", speed=(t, w))
    sim.run_to_end()
    res = sim.result()
    np.testing.assert_allclose(res.data["W1/rate"], w, rtol=0, atol=1e-12 * np.abs(w).max())
    tau = driven.data["W1/torque"]
    err = np.abs(res.data["W1/reaction_torque"] - tau).max() / np.abs(tau).max()
    assert err < 1e-6, err
    np.testing.assert_allclose(
        res.data["vehicle/position"], driven.data["vehicle/position"], rtol=0, atol=1e-9
    )
    _passed(res)
    assert res.data["audit/work/applied_force"][-1] > 0.1 * driven.data["audit/work/torque"][-1]


def test_a_prescribed_wheel_speed_over_the_validation_run_with_its_remeshes():
    """The whole validation run (6 s, 8 elements per span, 35 remeshes): W1's recorded
    speed prescribed is followed to round-off and the vehicle to 2e-10 m (measured). The
    reaction is the drive torque to 6e-10 of its peak (median, measured) except at the
    records of a remesh: there the reaction is taken at the remeshed state, whose
    wheel-side tension the transfer changed (up to 1.4e-4 of the peak measured), while the
    drive's torque is its law's."""
    base = ["mesh.elements_per_span=8", "solver.t_end=6.0", "solver.alpha=0.0", "output.every=1"]
    driven = run(config.load(PAPER, base))
    t, w = driven.time, driven.data["W1/rate"]
    sim = Simulation(config.load(PAPER, [*base, "load.torque=none"]))
    sim.prescribe("W1", speed=(t, w))
    res = sim.run_to_end().result()
    assert len(res.remesh) == len(driven.remesh) > 10
    np.testing.assert_allclose(res.data["W1/rate"], w, rtol=0, atol=1e-13 * np.abs(w).max())
    np.testing.assert_allclose(
        res.data["vehicle/position"], driven.data["vehicle/position"], rtol=0, atol=1e-8
    )
    tau = driven.data["W1/torque"]
    err = np.abs(res.data["W1/reaction_torque"] - tau) / np.abs(tau).max()
    at_remesh = np.isin(t, [r["time"] for r in res.remesh])
    assert np.median(err) < 1e-8 and err[~at_remesh].max() < 1e-6, err[~at_remesh].max()
    assert err.max() < 1e-3
    _passed(res)


def test_a_prescribed_speed_on_the_planar_cable_is_followed_and_reacts_as_the_drive():
    """The planar loop (its static start, gravity, drag in water) driven by the
    feed-forward, then W1's recorded speed prescribed without a drive: followed to
    round-off, the reaction the drive's torque to 4.5e-8 of its peak and the vehicle to
    3e-12 m (measured; 1e-6 and 1e-9 allow Newton's tolerance as in the axial test). A
    vehicle speed prescribed on it is followed too, and both audits close."""
    base = ["cable.kinematics=planar", "mesh.elements_per_span=4", "solver.t_end=0.3"]
    base += ["solver.alpha=0.0", "output.every=1"]
    driven = run(config.load(PAPER, base))
    t, w = driven.time, driven.data["W1/rate"]
    sim = Simulation(config.load(PAPER, [*base, "load.torque=none"]))
    sim.prescribe("W1", speed=(t, w))
    res = sim.run_to_end().result()
    np.testing.assert_allclose(res.data["W1/rate"], w, rtol=0, atol=1e-12 * np.abs(w).max())
    tau = driven.data["W1/torque"]
    err = np.abs(res.data["W1/reaction_torque"] - tau).max() / np.abs(tau).max()
    assert err < 1e-6, err
    np.testing.assert_allclose(
        res.data["vehicle/position"], driven.data["vehicle/position"], rtol=0, atol=1e-9
    )
    _passed(res)
    sim = Simulation(config.load(PAPER, [*base, "load.torque=none"]))
    sim.prescribe("vehicle", speed=lambda t: 0.5 * t)
    res = sim.run_to_end().result()
    np.testing.assert_allclose(res.data["vehicle/velocity"], 0.5 * res.time, rtol=0, atol=1e-13)
    _passed(res)


def test_a_constant_or_callable_speed_is_followed_exactly(tmp_path):
    """W1 held at 2 rad/s from the start (a number), and on a sine (a callable, sampled
    at the steps), and from a CSV file in the config: the wheel's rate is the law at every
    step to round-off; the audit closes."""
    sim = Simulation(_loop("load.torque=none"))
    sim.prescribe("W1", speed=2.0)
    sim.step(10)
    held = sim.state["W1/reaction_torque"]
    sim.set_history("vehicle", "force", [0.0, 0.5], [0.0, 0.0])  # new tables, same laws
    assert sim.state["W1/reaction_torque"] == held != 0.0
    sim.run_to_end()
    res = sim.result()
    np.testing.assert_allclose(res.data["W1/rate"], 2.0, rtol=1e-13)
    _passed(res)
    law = lambda t: 3.0 * np.sin(4.0 * t)  # noqa: E731
    sim = Simulation(_loop("load.torque=none"))
    sim.prescribe("W1", speed=law)
    sim.run_to_end()
    res = sim.result()
    np.testing.assert_allclose(res.data["W1/rate"], law(res.time), rtol=0, atol=1e-12)
    _passed(res)
    ts = np.linspace(0.0, 0.5, 51)
    csv = _csv(tmp_path / "w1.csv", "t,W1.speed", np.c_[ts, law(ts)])
    res2 = run(_loop("load.torque=none", f'load.history="{csv}"'))
    on_knots = np.isin(np.round(res2.time, 9), np.round(ts, 9))
    np.testing.assert_allclose(res2.data["W1/rate"][on_knots], law(res2.time[on_knots]), atol=1e-12)
    _passed(res2)


def test_a_prescribed_mass_speed_and_its_reaction_reproduce_each_other(tmp_path):
    """The tip mass moved at 0.5 sin(500 t) m/s; the recorded reaction force, tabulated
    at every step and applied to the free tip, gives back the motion (a second method).
    The audit closes in both runs."""
    law = lambda t: 0.5 * np.sin(500.0 * t)  # noqa: E731
    sim = Simulation(_tip())
    sim.prescribe("tip", speed=law)
    held = sim.run_to_end().result()
    t = held.time
    # the elimination's mass term moves the law by 1e-14 s times the acceleration (250
    # m/s^2 here, carried from step to step by alpha = 0's recurrence): measured 4.6e-12
    np.testing.assert_allclose(held.data["tip/velocity"], law(t), rtol=0, atol=1e-11)
    _passed(held)
    reaction = held.data["tip/reaction_force"]
    csv = _csv(tmp_path / "r.csv", "t,tip.force", np.c_[t, reaction])
    free = run(_tip(f'load.history="{csv}"'))
    err = np.abs(free.data["tip/velocity"] - law(t)).max()
    # measured 4.6e-12 m/s: the law's own offset above (the force table is exact at the
    # step ends, where HHT evaluates it with alpha = 0)
    assert err < 1e-11, err
    _passed(free)


def test_prescribe_is_refused_after_the_start_and_on_bodies_that_cannot_move():
    sim = Simulation(_loop("load.torque=none"))
    with pytest.raises(ValueError, match="no body 'W9'"):
        sim.prescribe("W9", speed=1.0)
    with pytest.raises(ValueError, match="must be a number, a callable"):
        sim.prescribe("W1", speed="fast")
    with pytest.raises(ValueError, match="every time and value must be finite"):
        sim.prescribe("W1", speed=([0.0, 0.5], [1.0, np.nan]))
    sim.step()
    with pytest.raises(ValueError, match="before the first step"):
        sim.prescribe("W1", speed=1.0)
    tip = Simulation(_tip())
    with pytest.raises(ValueError, match="'ground' cannot take it \\(an anchor does not move"):
        tip.prescribe("ground", speed=0.0)
    kinds = "'force', 'torque', 'speed', 'carriage_speed' or 'length'"
    with pytest.raises(ValueError, match=f"kind = 'push': must be {kinds}"):
        tip.set_history("tip", "push", [0.0, 1.0], [0.0, 0.0])


def test_a_prescribed_speed_with_a_controller_is_refused(tmp_path):
    csv = _csv(tmp_path / "w.csv", "t,W1.speed", [(0.0, 0.0), (9.0, 0.0)])
    with pytest.raises(ValueError, match="with a drive controller or shaper"):
        config.load(
            PAPER, ["drive.controller=pi", "drive.kp=500", "drive.ki=200", f'load.history="{csv}"']
        )


# ------------------------------------------------------------------ bad input

BAD = [
    ("missing", None, "the file does not exist"),
    ("unsorted", "t,tip.force\n0,0\n0.02,1\n0.01,2\n", "entry 3 has t = 0.01 after t = 0.02"),
    ("repeated", "t,tip.force\n0,0\n0.01,1\n0.01,2\n0.02,0\n", "(repeated)"),
    ("body", "t,nobody.force\n0,0\n1,0\n", "no body 'nobody'; the bodies are ground, tip"),
    ("kind", "t,tip.torque\n0,0\n1,0\n", "body 'tip' cannot take it (a mass takes force"),
    ("anchor", "t,ground.force\n0,0\n1,0\n", "body 'ground' cannot take it (an anchor"),
    ("word", "t,tip.push\n0,0\n1,0\n", "kind one of force, torque, speed"),
    ("nan", "t,tip.force\n0,0\n0.01,nan\n1,0\n", "entry 2 has tip.force = nan"),
    ("short", "t,tip.force\n0,0\n0.01,0\n", "covers t = 0 ... 0.01 s, but the run needs"),
    ("text", "t,tip.force\n0,0\n1,lots\n", "entry 2, column 'tip.force': 'lots' is no number"),
    ("fields", "t,tip.force\n# a comment\n0,0\n1\n", "entry 2 has 1 fields, the header 2"),
    ("header", "time,tip.force\n0,0\n1,0\n", "the header must be t,<body>.<kind>"),
]


@pytest.mark.parametrize(("name", "text", "message"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_history_is_refused_naming_the_key(tmp_path, name, text, message):
    path = tmp_path / f"{name}.csv"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match="load.history") as info:
        _tip(f'load.history="{path}"')
    assert message in str(info.value)


def test_the_command_refuses_a_bad_history_in_one_line_and_writes_nothing(tmp_path):
    """A history file named relative to the config file: the config beside it works from
    any folder; a missing one is one line, exit 2, no file."""
    cfg = tmp_path / "tip.toml"
    cfg.write_text(TIP.read_text().replace('torque = "none"', 'torque = "none"\nhistory = "f.csv"'))
    cmd = [sys.executable, "-m", "studies.run", "--quiet", "--config", str(cfg)]
    cmd += [f"--set={s}" for s in SHORT]
    env = {"PYTHONPATH": str(ROOT), "CABLELOOP_PRECOMPILE": "0", "PATH": "/usr/bin:/bin"}
    out = tmp_path / "out.h5"
    p = subprocess.run([*cmd, "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: load.history = "), p.stderr
    assert str(tmp_path / "f.csv") in lines[0] and "does not exist" in lines[0]
    assert not out.exists()
    for text, why in (
        ("t,tip.force\n0,nan\n1,0\n", "entry 1 has tip.force = nan"),
        ("t,W1.torque\n0,0\n1,0\n", "column 'W1.torque': no body 'W1'"),
    ):
        (tmp_path / "f.csv").write_text(text)
        p = subprocess.run(
            [*cmd, "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True
        )
        assert p.returncode == 2 and not out.exists(), p.stderr
        assert p.stderr.startswith("error: load.history") and p.stderr.count("\n") == 1
        assert why in p.stderr, p.stderr
    _csv(tmp_path / "f.csv", "t,tip.force", [(0.0, 10.0), (1.0, 10.0)])
    p = subprocess.run([*cmd, "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert out.exists()
