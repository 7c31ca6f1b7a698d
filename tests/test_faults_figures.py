"""The figures a reader stumbles on (issue 23, "Figures"): each defect found on main has a
test here that draws the figure from a small file and looks at what it shows.

* control: legends in words, not code names; the cruise window holds its curves whole;
  the gain map's colour scale is not taken by one outlier; a robustness run that did not
  finish is said, not silently dropped;
* convergence: the error figure's y ticks are decimal powers (1e-4), not 2^-13;
* planar envelope: the cases where the runs would touch are drawn;
* ``studies.run --plot`` and ``studies.sweep --plot`` write their figures.

The study files are synthetic (written by the studies' own writers from made-up metrics)
or come from runs of a few hundred steps, so every test takes about a second.
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from studies import figures  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CODE_NAMES = re.compile(r"\b(feedforward|pi_vehicle|pi_wheel|zv|zvd|ei|zv3)\b")


@pytest.fixture
def capture(monkeypatch):
    """Figures a study saves, by file name (still inspectable after they are closed)."""
    saved: dict[str, object] = {}
    original = figures.save_figure

    def keep(fig, path):
        saved[Path(path).name] = fig
        return original(fig, path)

    def install(module):
        monkeypatch.setattr(module, "save_figure", keep)
        return saved

    return install


def _legend_texts(fig) -> list[str]:
    legends = [a.get_legend() for a in fig.axes] + list(fig.legends)
    return [t.get_text() for lg in legends if lg is not None for t in lg.get_texts()]


# ----------------------------------------------------------------------------- control


def _metrics(ripple: float, speed=None) -> dict:
    m = {
        "status": "ok",
        "ripple": ripple,
        "ripple_abs": 2.0 * ripple,
        "cruise_speed_mean": 2.0,
        "peak_tension": 5000.0,
        "peak_torque": 1000.0,
        "energy": 1.0e4,
        "energy_positive": 1.2e4,
        "run_status": "complete",
    }
    if speed is not None:
        m["time"], m["speed"] = speed
    return m


# the gain map: ripples of 1 to 3 % and one corner far above them (as on main: 9.64 %)
GAIN_KP = (500.0, 1000.0, 1500.0, 2000.0)
GAIN_KI = (0.0, 1000.0, 4000.0)
GAIN_RIPPLE = np.array([[0.030, 0.035, 0.096], [0.025, 0.028, 0.031], [0.020, 0.021, 0.024],
                        [0.015, 0.016, 0.019]])  # fmt: skip
OUTLIER = (0, 2)
# the cruise window of pi_vehicle leaves main's fixed y range (-2 .. 3 %): up to +6 %
CRUISE_PEAK = 6.0  # %


@pytest.fixture(scope="module")
def control_file(tmp_path_factory):
    """A control study file written by studies.control's own writer from made-up metrics:
    three strategies, one robustness run that did not finish (pi_vehicle, 100 kg)."""
    tmp_path = tmp_path_factory.mktemp("control")
    from studies import control as sc

    cc = sc.ControlConfig(
        model="paper",
        speeds=(2.0,),
        strategies=("feedforward", "pi_vehicle", "zv3"),
        tradeoff_strategies=("feedforward", "zv3"),
        ramp_times=(2.0, 2.8),
        robustness=("stiffness -20 %", "vehicle 100 kg"),
        gain_kp=GAIN_KP,
        gain_ki=GAIN_KI,
        out=str(tmp_path / "control.h5"),
        progress=False,
    )
    t = np.linspace(0.0, 6.0, 601)
    ramp = np.clip(t / 2.0, 0.0, 1.0) * np.clip((6.0 - t) / 2.0, 0.0, 1.0)
    cruise = (t >= 2.0) & (t <= 4.0)
    res = sc.ControlResult(config=cc)
    res.modes = {2.0: [(0.62, 0.1, 1e-3), (3.44, 0.02, 1e-4)]}
    wiggle = {"feedforward": 0.01, "pi_vehicle": CRUISE_PEAK / 100.0, "zv3": 0.0005}
    for n, amp in wiggle.items():
        v = 2.0 * ramp + np.where(cruise, 2.0 * amp * np.sin(2 * np.pi * (t - 2.0)), 0.0)
        res.strategies[(n, 2.0)] = _metrics(2.0 * amp, (t, v))
    for n in cc.tradeoff_strategies:
        for r in cc.ramp_times:
            res.tradeoff[(n, r)] = _metrics(0.01 / r)
    res.robust_ramp = 2.8
    for tag in (*cc.strategies, "zv3 @ 2.8 s"):
        for lab in cc.robustness:
            res.robustness[(tag, lab)] = _metrics(0.01)
    res.robustness[("pi_vehicle", "vehicle 100 kg")] = {"status": "failed: NewtonError: ..."}
    for i, kp in enumerate(GAIN_KP):
        for j, ki in enumerate(GAIN_KI):
            res.gain[(kp, ki)] = _metrics(float(GAIN_RIPPLE[i, j]))
    res.gain_growth = np.full((len(GAIN_KP), len(GAIN_KI)), -0.5)
    kpf, kif = np.linspace(500.0, 4000.0, 8), np.linspace(0.0, 4000.0, 5)
    res.growth_fine = (kpf, kif, (kpf[:, None] - 3600.0) / 3600.0 + 0.0 * kif[None, :])
    res.gain_critical = {0.0: 3600.0}
    res.critical_mode = 3.44
    sc._write(Path(cc.out), res)
    return Path(cc.out)


@pytest.fixture(scope="module")
def control_figs(control_file):
    """studies.control.plot of :func:`control_file`: its figures by file name."""
    from studies import control as sc

    saved: dict[str, object] = {}
    original = figures.save_figure

    def keep(fig, path):
        saved[Path(path).name] = fig
        return original(fig, path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sc, "save_figure", keep)
        paths = sc.plot(control_file, control_file.parent / "figs")
    assert all(p.is_file() for p in paths)
    return saved


def test_control_legends_name_the_strategies_in_words(control_figs):
    """Legends say "ZV, 3 modes" and "PI on vehicle speed", not zv3 and pi_vehicle."""
    saved = control_figs
    assert set(saved) == {
        "control_speed.png", "control_tradeoff.png", "control_gain_map.png",
        "control_robustness.png",
    }  # fmt: skip
    texts = [t for fig in saved.values() for t in _legend_texts(fig)]
    assert texts, "the figures have legends"
    assert not [t for t in texts if CODE_NAMES.search(t)]
    for name in ("ZV, 3 modes", "PI on vehicle speed", "feed-forward", "ZV, 3 modes, 2.8 s ramp"):
        assert name in texts


def test_every_strategy_has_a_label_in_the_one_mapping():
    from studies.control import STRATEGIES

    assert set(figures.LABELS) == set(STRATEGIES)
    assert figures.label("zv3 @ 2.8 s") == "ZV, 3 modes, 2.8 s ramp"
    assert not [lab for lab in figures.LABELS.values() if CODE_NAMES.search(lab)]


def test_control_speed_cruise_window_holds_every_curve(control_figs):
    """The right panel's y range holds each curve over the cruise window (main fixed it at
    -2 .. 3 % and cut pi_vehicle's +6 % off)."""
    saved = control_figs
    ax = saved["control_speed.png"].axes[1]
    lo, hi = ax.get_ylim()
    x0, x1 = ax.get_xlim()
    peak = -np.inf
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
        inside = (x >= x0) & (x <= x1)
        assert lo <= y[inside].min() and y[inside].max() <= hi, line.get_label()
        peak = max(peak, y[inside].max())
    # the synthetic pi_vehicle's peak is in view (its sine peaks at 2.25 s and 3.25 s)
    assert peak == pytest.approx(CRUISE_PEAK, rel=1e-3)


def test_gain_map_colour_scale_is_not_taken_by_one_outlier(control_figs):
    """The colour scale ends below the one 9.6 % cell and above every other cell; the
    outlier's value is written in its cell and marked (gid "off_scale")."""
    saved = control_figs
    ax = saved["control_gain_map.png"].axes[0]
    mesh = next(c for c in ax.collections if hasattr(c, "norm") and c.get_array() is not None)
    rip = 100 * GAIN_RIPPLE
    others = np.delete(rip.ravel(), np.ravel_multi_index(OUTLIER, rip.shape))
    assert others.max() <= mesh.norm.vmax < rip[OUTLIER]
    marked = [t.get_text() for t in ax.texts if t.get_gid() == "off_scale"]
    assert marked == [f"{rip[OUTLIER]:.2f}"]
    assert "1 outlier(s) above the colour scale's end" in ax.get_title()


def test_robust_limits_keep_a_map_without_outliers_whole():
    """No cell is called an outlier when none is: the scale ends at the largest value."""
    from studies.control import robust_limits

    v = np.linspace(1.0, 3.0, 12)
    assert robust_limits(v) == (1.0, 3.0)
    vmin, vmax = robust_limits(np.append(v, [np.nan, 9.6]))
    assert vmin == 1.0 and 3.0 <= vmax < 9.6


def test_robustness_says_which_run_did_not_finish(control_file, control_figs):
    """A run that did not reach its end has no bar: a note stands where the bar would be
    (at pi_vehicle's slot of the 100 kg group) and the title counts it."""
    saved = control_figs
    ax = saved["control_robustness.png"].axes[0]
    notes = [t for t in ax.texts if t.get_gid() == "failed_run"]
    assert [t.get_text() for t in notes] == ["did not finish"]
    with h5py.File(control_file, "r") as f:
        names = [n.decode() for n in f["robustness/strategy"][()]]
        variants = [v.decode() for v in f["robustness/variant"][()]]
    i, j = names.index("pi_vehicle"), variants.index("vehicle 100 kg")
    w = 0.8 / len(names)
    assert notes[0].get_position()[0] == pytest.approx(j + i * w)
    assert "1 run(s) did not finish" in ax.get_title()


# ------------------------------------------------------------------------- convergence


def test_convergence_errors_are_ticked_in_powers_of_ten(tmp_path, monkeypatch):
    """The error figure's y ticks are 10^k (main's were 2^-32 ... 2^0)."""
    from studies import convergence as conv

    closed = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (closed.append(fig), close(fig)))
    meshes = [2, 4, 8, 16, 32]
    h = np.array(meshes, dtype=float)
    q = {k: 1.0 + 1e-2 * h**-2.0 for k, *_ in conv.QUANTITIES}
    q["f1"] = 1.0 + 1e-9 * h**-2.0  # down to ~1e-12: many decades
    res = conv.ConvergenceResult(
        meshes=meshes, values=q, paper={k: 1.0 for k in q}, wall=[0.1] * len(meshes)
    )
    p1, p2 = conv.plot(res, tmp_path / "convergence.png")
    assert p1.is_file() and p2.is_file()
    fig = closed[-1]
    fig.canvas.draw()
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels() if t.get_text()]
    assert len(labels) >= 3
    assert all(re.search(r"10\^\{-?\d+\}", t) for t in labels), labels
    assert not [t for t in labels if "2^" in t]


# ---------------------------------------------------------------------------- envelope


def test_touch_margin_is_the_gap_less_sag_and_rise():
    """The clearance between the planar runs: the gap at mid-tank (the runs are one wheel
    diameter apart at each wheel, r1 + r2 on average) less the upper run's largest sag
    and the lower run's rise (the larger of -sag_min of spans a and b)."""
    from fem import config as config_mod
    from studies.envelope import _touch_margin

    cfg = config_mod.load("paper", ['cable.kinematics="planar"'])
    s = {"sag_max_upper": 0.5, "sag_min_a": -0.02, "sag_min_b": -0.01}
    r1, r2, L = cfg.towing_wheel.radius, cfg.guide_wheel.radius, cfg.tank.length
    # the wheels' radii at their tangent points lean by psi = 2 (r1 - r2) / L from the
    # vertical (the centres' slope plus the tangent's), so the tangent points sit r psi^2 / 2
    # below 2 r: 1.2e-6 m on average; the next terms are ~1e-11 m
    psi = 2.0 * (r1 - r2) / L
    gap = (r1 + r2) * (1.0 - psi**2 / 4.0)
    assert _touch_margin(s, cfg) == pytest.approx(gap - 0.5 - 0.02, abs=1e-9)
    assert np.isnan(_touch_margin(s, config_mod.load("paper", [])))  # the axial cable


def _planar_grid(ec):
    from studies import envelope as ev

    shape = (len(ec.speeds), len(ec.pretensions))
    T = np.array(ec.pretensions)[None, :] * np.ones(shape)
    V = np.array(ec.speeds)[:, None] * np.ones(shape)
    grid = {m: T / 1000.0 + V for m in ev.PLANAR_METRICS + ev.METRICS}
    grid["capstan_ratio"] = 1.0 + V * 1000.0 / T
    grid["touch_margin"] = (T - 1000.0) / 1000.0 - 0.1 * V  # < 0 at low pretension
    grid["failed"] = np.zeros(shape, dtype=bool)
    grid["failed_checks"] = np.zeros(shape, dtype=bool)
    grid["status"] = np.full(shape, "complete", dtype=object)
    return grid


def test_planar_envelope_marks_where_the_runs_would_touch(tmp_path, capture):
    """Every panel of the planar envelope hatches the cases with no clearance (gid
    runs_touch); a panel shows the clearance itself; the title counts the cases."""
    from studies import envelope as ev

    ec = ev.EnvelopeConfig(
        speeds=(1.0, 2.0, 3.0), pretensions=(500.0, 1000.0, 2000.0, 3500.0), planar=True,
        out=str(tmp_path / "envelope_planar.h5"),
    )  # fmt: skip
    grid = _planar_grid(ec)
    saved = capture(ev)
    ev.plot(ec, grid, tmp_path / "envelope_planar.png")
    fig = saved["envelope_planar.png"]
    assert len(fig.axes) >= 4
    panels = [a for a in fig.axes if a.get_xlabel() == "pretension T0, cable.pretension [N]"]
    assert [a for a in panels if a.get_title().startswith("clearance between the runs")]
    for a in panels:
        marks = [x for x in (*a.collections, *a.lines) if x.get_gid() == ev.TOUCH_GID]
        assert marks, a.get_title()
        assert "runs would touch" in _legend_texts_of(a)
    n = int((grid["touch_margin"] <= 0).sum())
    assert f"{n} case(s) where the runs would touch" in fig._suptitle.get_text()


def _legend_texts_of(ax) -> list[str]:
    lg = ax.get_legend()
    return [t.get_text() for t in lg.get_texts()] if lg is not None else []


def test_axial_envelope_draws_no_touch_region(tmp_path, capture):
    from studies import envelope as ev

    ec = ev.EnvelopeConfig(speeds=(1.0, 2.0), pretensions=(500.0, 3500.0))
    grid = _planar_grid(ec)
    saved = capture(ev)
    ev.plot(ec, grid, tmp_path / "envelope.png")
    fig = saved["envelope.png"]
    assert len(fig.axes) == 6  # three panels and their colour bars
    assert not [x for a in fig.axes for x in (*a.collections, *a.lines)
                if x.get_gid() == ev.TOUCH_GID]  # fmt: skip


def test_planar_envelope_file_holds_the_clearance(tmp_path):
    from studies import envelope as ev

    ec = ev.EnvelopeConfig(
        speeds=(1.0, 2.0), pretensions=(500.0, 3500.0), planar=True,
        out=str(tmp_path / "envelope_planar.h5"),
    )  # fmt: skip
    grid = _planar_grid(ec)
    ev._write(ec, grid)
    with h5py.File(ec.out, "r") as f:
        ds = f["envelope/touch_margin"]
        np.testing.assert_array_equal(ds[()], grid["touch_margin"])
        assert ds.attrs["units"] in ("m", b"m")


# ----------------------------------------------------------------------- studies.run --plot

SHORT = ("--set", "solver.t_end=0.2", "--set", "mesh.elements_per_span=4", "--quiet")


def _titles(fig) -> list[str]:
    return [a.get_title() for a in fig.axes]


def test_run_plot_writes_the_planar_runs_figure(tmp_path, capsys):
    """--plot reads back the run it wrote and saves <stem>_<name>.png beside it: vehicle
    speed, span tensions, elongations and the planar spans' shapes."""
    from studies import run as sr
    from studies.results import read_run

    out = tmp_path / "planar.h5"
    code = sr.main([*SHORT, "--set", 'cable.kinematics="planar"', "--out", str(out), "--plot"])
    assert code == 0
    png = tmp_path / "planar_run.png"
    assert png.is_file() and png.stat().st_size > 10_000
    assert f"wrote {png}" in capsys.readouterr().out
    fig, notes = figures.run_figure(read_run(out))
    titles = _titles(fig)
    assert titles[0] == "vehicle speed"
    assert titles[1].startswith("span tensions") and titles[2] == "span elongations"
    assert titles[3].startswith("span shapes at 5 times")
    assert notes == []
    shapes = fig.axes[3]
    assert len(shapes.get_lines()) == 5 * 3  # five times, three spans
    assert fig.axes[0].get_ylabel() == "vehicle speed [m/s]"
    assert {t.get_text() for t in fig.axes[1].get_legend().get_texts()} == {
        "span a", "span b", "span upper",
    }  # fmt: skip
    plt.close(fig)


def test_run_plot_of_a_custom_system_draws_its_bodies(tmp_path):
    from studies import run as sr
    from studies.results import read_run

    out = tmp_path / "elevator.h5"
    args = ["--config", "examples/elevator", *SHORT, "--out", str(out), "--name", "lift"]
    assert sr.main([*args, "--plot"]) == 0
    assert (tmp_path / "elevator_lift.png").is_file()
    fig, _ = figures.run_figure(read_run(out, "lift"))
    titles = _titles(fig)
    assert titles[:2] == ["body positions", "body velocities"]
    assert {t.get_text() for t in fig.axes[0].get_legend().get_texts()} == {"car", "counterweight"}
    assert not [t for t in titles if t.startswith("span shapes")]  # the axial cable
    plt.close(fig)


def test_run_plot_says_when_the_shapes_were_not_recorded(tmp_path, capsys):
    """A planar run with output.fields = "spans" has no node positions: no shapes panel,
    and a note on stderr saying how to get them."""
    from studies import run as sr
    from studies.results import read_run

    out = tmp_path / "p.h5"
    code = sr.main([
        *SHORT, "--set", 'cable.kinematics="planar"', "--set", 'output.fields="spans"',
        "--out", str(out), "--plot",
    ])  # fmt: skip
    assert code == 0
    assert (tmp_path / "p_run.png").is_file()
    err = capsys.readouterr().err
    assert "note: span shapes not drawn" in err and 'output.fields="full"' in err
    fig, notes = figures.run_figure(read_run(out))
    assert not [t for t in _titles(fig) if t.startswith("span shapes")]
    assert notes
    plt.close(fig)


def test_run_without_plot_writes_no_figure(tmp_path):
    from studies import run as sr

    out = tmp_path / "r.h5"
    assert sr.main([*SHORT, "--out", str(out)]) == 0
    assert not list(tmp_path.glob("*.png"))


# --------------------------------------------------------------------- studies.sweep --plot

FAST = (
    "system.model=paper",
    "solver.t_end=0.2",
    "load.ramp_time=0.05",
    "load.hold_time=0.1",
    "output.every=10",
)


def test_sweep_plot_draws_the_index(tmp_path, capsys):
    """--plot writes sweep.png beside sweep.h5: a panel per summary figure against the
    first axis, one line per value of the second, the index's values as points."""
    from studies import sweep

    out = tmp_path / "sw"
    argv = ["--config", "paper", "--grid", "load.speed=1,2", "--grid", "cable.pretension=1500,3500",
            "--workers", "1", "--quiet", "--out", str(out), "--plot"]  # fmt: skip
    for s in FAST:
        argv += ["--set", s]
    assert sweep.main(argv) == 0
    png = out / "sweep.png"
    assert png.is_file() and f"wrote {png}" in capsys.readouterr().out
    fig = figures.index_figure(out / "sweep.h5")
    titles = _titles(fig)
    assert titles[:4] == [
        "max tension, span a", "cruise speed ripple (max - min)", "final displacement",
        "peak torque",
    ]  # fmt: skip
    ax = fig.axes[0]
    assert ax.get_xlabel() == "load.speed [m/s]"
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("cable.pretension")]
    labels = [ln.get_label() for ln in lines]
    assert labels == ["cable.pretension = 1500", "cable.pretension = 3500"]
    with h5py.File(out / "sweep.h5", "r") as f:
        T = f["summary/max_tension_a"][()]
    for k, ln in enumerate(lines):
        np.testing.assert_array_equal(ln.get_xdata(), [1.0, 2.0])
        np.testing.assert_array_equal(ln.get_ydata(), T[:, k])
    plt.close(fig)


def test_index_figure_leaves_failed_cases_as_gaps(tmp_path):
    """A failed case has no point (NaN) and is counted in the title; a case that failed its
    energy audit is circled."""
    from studies import sweep

    cfg = sweep.SweepConfig(
        base="paper", grid=(("load.speed", ("1", "2", "3")),), overrides=FAST,
        out=str(tmp_path), progress=False,
    )  # fmt: skip
    cs = sweep.cases(cfg)
    outs = [
        sweep.CaseOutcome(
            label=cs[0].label, state="ran", status="complete", summary={"max_tension_a": 4e3}
        ),
        sweep.CaseOutcome(
            label=cs[1].label, state="failed", status="failed at t = 0.1 s: NewtonError"
        ),
        sweep.CaseOutcome(
            label=cs[2].label,
            state="ran",
            status="complete, audit failed: ...",
            summary={"max_tension_a": 6e3},
        ),
    ]
    sweep._write_index(tmp_path / "sweep.h5", cfg, cs, outs, 1.0)
    fig = figures.index_figure(tmp_path / "sweep.h5")
    ax = fig.axes[0]
    y = ax.get_lines()[0].get_ydata()
    assert y[0] == 4e3 and np.isnan(y[1]) and y[2] == 6e3
    circled = [ln for ln in ax.get_lines()[1:] if ln.get_mec() == "r"]
    np.testing.assert_array_equal(circled[0].get_xdata(), [3.0])
    head = fig._suptitle.get_text()
    assert "1 failed or not run" in head and "1 failed the energy audit" in head
    plt.close(fig)
    with pytest.raises(ValueError, match="no summary"):
        figures.index_figure(tmp_path / "sweep.h5", keys=["no_such_key"])


def test_run_figure_of_a_run_without_records_says_so(tmp_path):
    """A run cut off before its first record (read back with zero rows) is drawn empty,
    with a note, not an IndexError from picking the shapes' times."""
    from studies import run as sr
    from studies.results import read_run

    out = tmp_path / "p.h5"
    assert sr.main([*SHORT, "--set", 'cable.kinematics="planar"', "--out", str(out)]) == 0
    run = read_run(out)
    run.time = run.time[:0]
    run.data = {k: v[:0] for k, v in run.data.items()}
    fig, notes = figures.run_figure(run)
    assert notes == ["the run holds no records: its panels are empty"]
    assert not [t for t in _titles(fig) if t.startswith("span shapes")]
    plt.close(fig)
