"""A drum's prescribed speed and its free length law (issue 26 with issue 23's laws):
``Simulation.prescribe``, ``Simulation.prescribe_length`` and the ``<drum>.speed`` and
``<drum>.length`` columns of ``load.history`` (fem/inputs.py, docs/theory.md 3.7, 4.4).

The hoist's rope hangs 50 m from a drum (r = 1 m, J = 500 kg m^2) to a 1 t skip in 4
elements (tests/test_faults_hoist.py's ``hanging``): a second of motion, 500 steps.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fem import config
from studies.simulation import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_faults_hoist import MU, G, hanging  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
L0, R, J, M = 50.0, 1.0, 500.0, 1000.0  # m, m, kg m^2, kg: hanging()'s drum and skip
STORED = 100.0  # m, hanging()'s rope on the drum at t = 0
DT = 2.0e-3  # s, hanging()'s step


def _cfg(alpha=0.0, wrap=-1, dt=DT, sets=None):
    sets = {"solver.t_end": 1.0, "solver.alpha": alpha, "solver.dt": dt, "output.every": 1}
    return config.from_dict(hanging(L0, 4, top="drum", wrap=wrap, sets=sets))


def _omega(t):
    """A cosine ramp to 4 rad/s in 0.5 s, then held (rad/s)."""
    return 2.0 * (1.0 - math.cos(math.pi * min(t, 0.5) / 0.5))


def _omega_integral(t):
    """The exact integral of :func:`_omega` from 0 to t (rad)."""
    t = np.asarray(t)
    tr = np.minimum(t, 0.5)
    return 2.0 * (tr - 0.5 / math.pi * np.sin(math.pi * tr / 0.5)) + 4.0 * (t - tr)


def _cumtrapz(t, f):
    return np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (f[1:] + f[:-1]))])


@pytest.mark.parametrize("wrap", [-1, 1], ids=["hoisting", "lowering"])
def test_a_drum_on_a_prescribed_speed_winds_its_span_by_the_integral_of_r_omega(wrap):
    """The drum's speed prescribed (sampled at every step: the law the run gets is linear
    between the steps): its free length is L0 + w r times that law's exact integral (the
    cumulative trapezoid of the samples) to round-off with alpha = 0, HHT's trapezoidal
    rule; the reaction torque with the drum's holding torque is the rigid hoist's inverse
    dynamics ``(J + mu r^2 s) omega' - w r (M + mu l) (g - w r omega')`` (s the rope stored on
    the drum, which turns with it) up to the skip's bounce; the audit, with the reaction's
    work, closes."""
    sim = Simulation(_cfg(wrap=wrap))
    sim.prescribe("top", speed=_omega)
    sim.run_to_end()
    res = sim.result()
    assert res.status == "complete"
    D, t = res.data, res.time
    steps = np.arange(round(1.0 / DT) + 1) * DT
    samples = np.array([_omega(s) for s in steps])
    theta = np.interp(t, steps, _cumtrapz(steps, samples))  # records lie on the steps
    # 1e-12 of the length: round-off over 500 steps (measured 7e-15 m)
    np.testing.assert_allclose(D["top/free_length"], L0 + wrap * R * theta, rtol=0, atol=1e-12 * L0)
    np.testing.assert_allclose(D["top/rate"], [_omega(s) for s in t], rtol=0, atol=1e-12)
    # the law's own integral: the trapezoid's dt^2 error (0.5 s ramp: 1.3e-5 rad here)
    np.testing.assert_allclose(theta, _omega_integral(t), rtol=0, atol=2e-5)
    s = res.summary
    assert abs(s["audit_residual"]) <= 1e-6 * s["audit_input_work"]  # measured 9.7e-9
    hold = sim.model.holding_torque["top"]
    gain = float(sim.model.data.hoist.hold_gain[0])
    total = D["top/reaction_torque"] + hold + gain * D["top/angle"]
    acc = np.gradient(D["top/rate"], t)
    l = D["top/free_length"]
    stored = STORED - (l - L0)
    rigid = (J + MU * R**2 * stored) * acc - wrap * R * (M + MU * l) * (G - wrap * R * acc)
    # the skip's bounce (7 Hz) excited by the ramp's jerk: measured 8.7 % of the ramp's
    # peak inertia torque (J + r^2 (M + mu L)) max omega' in both directions; over the run
    # it averages out (measured 0.4 % of the mean torque)
    inertia = (J + R**2 * (M + MU * (L0 + STORED))) * np.abs(acc).max()
    assert np.abs(total - rigid)[1:].max() <= 0.15 * inertia
    assert total.mean() == pytest.approx(rigid.mean(), rel=0.01)


def test_a_drums_speed_column_holds_it_as_prescribe_does(tmp_path):
    """``top.speed`` in ``load.history`` and ``Simulation.prescribe`` give the same bits,
    the reaction included: the static start holds the drum with its holding torque
    ``r (M + mu L) g`` whichever way the law came (before issue 26's length law the
    config's law was in the statics, the holding torque 0 and the reaction carried it)."""
    from studies.run import run

    steps = np.arange(round(1.0 / DT) + 1) * DT
    samples = np.array([_omega(s) for s in steps])
    csv = _csv(tmp_path, "top.speed", steps, samples)
    cfg = _cfg().with_({"load.history": str(csv)})
    tab = run(cfg)
    sim = Simulation(_cfg())
    sim.prescribe("top", speed=_omega)
    ref = sim.run_to_end().result()
    assert sim.model.holding_torque["top"] == pytest.approx(R * (M + MU * L0) * G, rel=1e-12)
    for k in ("top/free_length", "top/rate", "top/reaction_torque", "skip/position"):
        np.testing.assert_array_equal(tab.data[k], ref.data[k])


def test_with_hht_damping_the_free_length_follows_r_omega_to_the_schemes_order():
    """alpha = -0.05: HHT's displacement update is not the trapezoidal rule of the
    prescribed velocity (beta != gamma / 2), so the free length differs from the law's
    integral by O(dt^2) where the law's acceleration changes, not by round-off."""
    errs = []
    for dt in (DT, DT / 2):
        sim = Simulation(_cfg(alpha=-0.05, dt=dt))
        sim.prescribe("top", speed=_omega)
        sim.run_to_end()
        res = sim.result()
        ref = L0 - R * _omega_integral(res.time)
        errs.append(np.abs(res.data["top/free_length"] - ref).max())
    order = math.log2(errs[0] / errs[1])
    assert 1.8 <= order <= 2.2, errs  # second order in dt: measured 2.000 (4.2e-6, 1.1e-6 m)


# ------------------------------------------------------------------------- the length law


def _kinked():
    """A table on the steps: 50 m held, wound in at 0.075 m/s, paid out at 0.025 m/s, held
    (m against s). The speed's jumps stay at 0.1 m/s or below: a jump dv changes the
    tension by the wave impedance's dv sqrt(EA mu) (33 kN per m/s), doubled where the wave
    reflects, under the static 14 kN: the rope stays taut."""
    return np.array([0.0, 0.1, 0.3, 0.5, 1.0]), np.array([50.0, 50.0, 49.985, 49.99, 49.99])


def test_a_length_table_is_the_drums_free_length_at_every_step():
    """alpha = 0: the free length is the table at every step but the knots' own steps,
    where the speed (the centred difference there, the mean of the two slopes) misses it by
    dt/4 times the jump of dl/dt (fem.inputs.length_to_speed); the next step is on it
    again. The drum's rate is -(dl/dt) / r (a positive rotation hauls in)."""
    times, lengths = _kinked()
    sim = Simulation(_cfg())
    sim.prescribe_length("top", (times, lengths))
    sim.run_to_end()
    res = sim.result()
    assert res.status == "complete"
    D, t = res.data, res.time
    law = np.interp(t, times, lengths)
    knot = np.isclose(t[:, None], times[1:-1][None, :], atol=1e-9).any(axis=1)
    err = np.abs(D["top/free_length"] - law)
    assert err[~knot].max() <= 1e-12 * L0  # round-off (measured 2.1e-14 m)
    jumps = np.abs(np.diff(np.diff(lengths) / np.diff(times)))  # 0.075, 0.1, 0.025 m/s
    np.testing.assert_allclose(err[knot], DT / 4 * jumps, rtol=1e-9)
    slope = np.diff(lengths) / np.diff(times)
    inside = ~knot & (t > 0) & (t < 1.0)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(slope) - 1)
    np.testing.assert_allclose(D["top/rate"][inside], -slope[i][inside] / R, rtol=0, atol=1e-9)
    assert "top/reaction_torque" in D
    # the speed's kinks are impulses of the reaction (its acceleration jumps by |dl/dt| /
    # (r dt) over one step), which the audit's trapezoidal power misses at first order:
    # measured 3.6e-5 of the work; the run's own audit check (1e-3) passes
    s = res.summary
    assert abs(s["audit_residual"]) <= 1e-3 * s["audit_input_work"]


@pytest.mark.parametrize("wrap", [-1, 1], ids=["hoisting", "lowering"])
def test_a_smooth_length_law_is_followed_at_second_order_in_dt(wrap):
    """A smooth law l(t) = L0 + w r Theta(t) (Theta the cosine ramp's exact integral),
    sampled at every step and differentiated there (centred): the free length follows it
    to O(dt^2); the drum turns the same way whichever way it is wrapped."""
    errs = []
    for dt in (DT, DT / 2):
        sim = Simulation(_cfg(wrap=wrap, dt=dt))
        sim.prescribe_length("top", lambda t: L0 + wrap * R * float(_omega_integral(t)))
        sim.run_to_end()
        res = sim.result()
        ref = L0 + wrap * R * _omega_integral(res.time)
        errs.append(np.abs(res.data["top/free_length"] - ref).max())
        np.testing.assert_allclose(res.data["top/rate"][-1], 4.0, rtol=1e-9)
        s = res.summary
        # measured 9.7e-9 hoisting, 4.5e-7 lowering (2.4e-9 and 1.1e-7 at dt / 2)
        assert abs(s["audit_residual"]) <= 1e-6 * s["audit_input_work"]
    order = math.log2(errs[0] / errs[1])
    assert 1.8 <= order <= 2.2, errs  # measured 2.000 both ways
    assert errs[-1] <= 1e-6 * L0, errs  # measured 3.1e-6 m at dt = 1 ms (1.26e-5 at 2 ms)


def _csv(tmp_path, name, times, values):
    p = tmp_path / "law.csv"
    rows = "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(times, values, strict=True))
    p.write_text(f"t,{name}\n" + rows)
    return p


def test_a_length_column_of_load_history_is_prescribe_length(tmp_path):
    """``top.length`` in ``load.history`` and ``set_history("top", "length", ...)`` give
    the same bits as ``prescribe_length``."""
    from studies.run import run

    times, lengths = _kinked()
    csv = _csv(tmp_path, "top.length", times, lengths)
    tab = run(_cfg().with_({"load.history": str(csv)}))
    sim = Simulation(_cfg())
    sim.prescribe_length("top", (times, lengths))
    ref = sim.run_to_end().result()
    hist = Simulation(_cfg())
    hist.set_history("top", "length", times, lengths)
    via = hist.run_to_end().result()
    for k in ("top/free_length", "top/rate", "top/reaction_torque", "skip/position"):
        np.testing.assert_array_equal(tab.data[k], ref.data[k])
        np.testing.assert_array_equal(via.data[k], ref.data[k])


# --------------------------------------------------------------------------------- refusals

# 50 m in 4 elements: the minimum is two of them, 25 m; 100 m stored: at most 150 m
LOW = ([0.0, 1.0], [50.0, 20.0])  # 25 m at t = 5/6 s
HIGH = ([0.0, 1.0], [50.0, 160.0])  # 150 m at t = 10/11 s


def test_a_length_law_that_leaves_the_drum_is_refused_with_the_time(tmp_path):
    low = _csv(tmp_path, "top.length", *LOW)
    with pytest.raises(ValueError, match=r"^load\.history = '.*law\.csv': top\.length: drum "
                       r"'top' winds span 'rope' below its minimum length 25 m at "
                       r"t = 0\.833333 s"):  # fmt: skip
        _cfg().with_({"load.history": str(low)})
    sim = Simulation(_cfg())
    msg = (
        r"^prescribe_length\('top', \.\.\.\): top\.length: drum 'top' pays out more than its "
        r"stored 100 m at t = 0\.909091 s"
    )
    with pytest.raises(ValueError, match=msg):
        sim.prescribe_length("top", HIGH)
    with pytest.raises(ValueError, match=r"starts at 49 m at t = 0; it must start at "
                       r"the length of span 'rope', 50 m"):  # fmt: skip
        sim.prescribe_length("top", ([0.0, 1.0], [49.0, 49.0]))
    with pytest.raises(ValueError, match=r"body 'skip' is no drum"):
        sim.prescribe_length("skip", ([0.0, 1.0], [50.0, 50.0]))


def test_a_speed_and_a_length_law_on_one_drum_are_refused(tmp_path):
    p = tmp_path / "both.csv"
    p.write_text("t,top.speed,top.length\n0,0,50\n1,0,50\n")
    with pytest.raises(ValueError, match=r"a drum takes a speed law or a length law, not both"):
        _cfg().with_({"load.history": str(p)})
    p.write_text("t,skip.length\n0,50\n1,50\n")
    with pytest.raises(ValueError, match=r"column 'skip\.length': body 'skip' is no drum"):
        _cfg().with_({"load.history": str(p)})


def test_the_command_line_refuses_a_length_law_off_the_drum_in_one_line(tmp_path):
    _csv(tmp_path, "top.length", *LOW)
    cfg_file = tmp_path / "drum.toml"
    text = config.to_toml(_cfg())
    cfg_file.write_text(text.replace('history = ""', 'history = "law.csv"'))
    assert 'history = "law.csv"' in cfg_file.read_text()
    out = tmp_path / "r.h5"
    r = subprocess.run(
        [sys.executable, "-m", "studies.run", "--config", str(cfg_file), "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: load.history = "), lines
    assert "winds span 'rope' below its minimum length 25 m at t = 0.833333 s" in lines[0]
    assert not out.exists()
