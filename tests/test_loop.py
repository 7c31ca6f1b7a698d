"""The run loop (solvers/loop.py): chunks change nothing, failures keep their records,
step halving rescues what a whole step cannot do."""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from fem import config
from solvers.hht import ConvergenceError
from solvers.loop import ChunksAhead, Integrator, Settings
from studies.results import read_run
from studies.run import build_model, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
SHORT = ["mesh.elements_per_span=8", "solver.t_end=1.5", "output.every=7"]


def _records(cfg, chunk: int) -> np.ndarray:
    model = build_model(cfg)
    integ = Integrator(model, Settings.from_config(cfg))
    rows, works = [], []
    while not integ.done:
        ch = integ.advance(chunk)
        assert ch.status == 0
        rows.append(ch.records.copy())  # views of the loop's buffers: copy
        works.append(ch.work.copy())
    return np.concatenate(rows), np.concatenate(works)


@pytest.mark.parametrize("model", ["fe", "paper"])
def test_chunk_size_changes_nothing(model):
    # the loop's state lives in its arrays between chunks: any cut gives the same run,
    # bit for bit (remeshes, audit and records included)
    mesh = [] if model == "paper" else SHORT[:1]  # the 8-DOF model refuses a mesh
    cfg = config.load(PAPER, [*mesh, *SHORT[1:], f'system.model="{model}"'])
    ref_rows, ref_work = _records(cfg, 1500)
    for chunk in (1, 6, 97):
        rows, work = _records(cfg, chunk)
        np.testing.assert_array_equal(rows, ref_rows)
        np.testing.assert_array_equal(work, ref_work)


def test_newton_failure_keeps_every_record_up_to_it(tmp_path):
    # a Newton tolerance below round-off cannot be met once the loop is moving: the run
    # fails at about 0.48 s after halving the step four times
    sets = ["mesh.elements_per_span=8", "solver.newton_tol=1e-14", "output.every=5"]
    out = tmp_path / "fail.h5"
    with pytest.raises(ConvergenceError) as err:
        run(config.load(PAPER, sets), out)
    t_fail = err.value.t
    assert 0.1 < t_fail < 5.9
    with h5py.File(out, "r") as f:
        g = f["run"]
        assert not g.attrs["complete"]
        assert g.attrs["status"].startswith("failed at t = ")
        n = g["time"].shape[0]
        for key in ("vehicle/position", "spans/a/tension", "audit/residual"):
            assert g[key].shape[0] == n
    failed = read_run(out)
    # every record up to the failure: those of a run that stops just before it
    assert failed.time[-1] == pytest.approx(np.floor(t_fail / 5e-3) * 5e-3, abs=1e-9)
    before = run(config.load(PAPER, [*sets, f"solver.t_end={failed.time[-1]:.6f}"]))
    np.testing.assert_array_equal(failed.time, before.time)
    np.testing.assert_array_equal(failed["vehicle/position"], before.data["vehicle/position"])


def test_step_halving_rescues_slack_events():
    # two Newton iterations per attempt are not enough where elements go slack and taut
    # again; halved steps are, and the run matches one with ample iterations
    sets = ["cable.slack=true", "cable.pretension=300", "mesh.elements_per_span=8"]
    tight = run(config.load(PAPER, [*sets, "solver.max_iterations=2"]))
    ample = run(config.load(PAPER, sets))
    assert tight.stats["pieces"] > tight.stats["steps"]  # some steps were halved
    assert ample.summary["slack_steps_a"] > 0
    # the halved steps differ from whole ones by the time-discretisation error over the
    # slack events only: measured 3.8e-5 m/s against a 2.07 m/s peak (1.8e-5); the bound
    # is ten times that and still far below the 3 % cruise ripple the runs resolve
    dv = np.abs(tight.data["vehicle/velocity"] - ample.data["vehicle/velocity"]).max()
    assert dv <= 2e-4 * np.abs(ample.data["vehicle/velocity"]).max()


# the bar released from 3500 to 1000 N rings against its slack limit at alpha = -0.1: HHT
# dissipates 29 % of the energy in motion (the audit says so; this test is about Newton)
@pytest.mark.filterwarnings("ignore::studies.run.AuditWarning")
def test_newton_test_is_per_subsystem():
    # the tip-mass bar released to 1000 N (it goes slack and taut again: Newton has work
    # to do), beside a second, unrelated bar whose tip is pushed with 1e12 N: the first
    # bar's answer must not change.  Newton's test is applied to each connected
    # subsystem with its own force scale (solvers.hht.step); with one scale for the
    # whole system the bar's tension was off by up to 3483 N here.
    import tomllib

    text = (ROOT / "data" / "examples" / "tip_mass.toml").read_text()
    text = text.replace("force = 3500.0 ", "force = 1000.0 ").replace(
        "slack = false", "slack = true"
    )
    text = text.replace("retardation_time = 0.0 ", "retardation_time = 1.0e-3 ")
    extra = (
        '\n[[bodies]]\nname = "ground2"\nkind = "anchor"\n'
        '\n[[bodies]]\nname = "heavy"\nkind = "mass"\nmass = 1.0e6\nforce = 1.0e12\n'
        '\n[[spans]]\nname = "other"\nstart = "ground2"\nend = "heavy"\nlength = 10.0\n'
    )
    sets = ["solver.t_end=0.2", "solver.alpha=-0.1"]

    def cfg(t):
        return config.from_dict(config.apply_overrides(tomllib.loads(t), sets))

    alone, both = run(cfg(text)), run(cfg(text + extra))
    assert alone.summary["slack_steps_bar"] > 0
    key = "spans/bar/tension_max"
    scale = np.abs(alone.data[key]).max()
    # the bound; measured 2e-15 relative (the bar's steps are the same)
    assert np.abs(both.data[key] - alone.data[key]).max() <= 1e-6 * scale


def test_linear_model_factorises_once_with_the_same_result(monkeypatch):
    # the tip-mass bar: constant K, C, M. The first step's factorisation is reused for
    # every later step (dt does not change), and the histories are those of a run that
    # refactorises every step, bit for bit: the same matrix gives the same factors.
    cfg = config.load(ROOT / "data" / "examples" / "tip_mass.toml", ["solver.t_end=0.05"])
    assert build_model(cfg).linear
    once = run(cfg)
    assert once.stats["factorizations"] == 2  # M at t = 0, then S
    from fem.cable_model import CableModel

    monkeypatch.setattr(CableModel, "linear", False, raising=False)
    original = CableModel.__init__

    def not_linear(self, c):
        original(self, c)
        self.linear = False

    monkeypatch.setattr(CableModel, "__init__", not_linear)
    every = run(cfg)
    assert every.stats["factorizations"] == every.stats["steps"] + 1
    for key in ("tip/position", "spans/bar/tension", "audit/residual"):
        np.testing.assert_array_equal(once.data[key], every.data[key])


def test_loop_with_moving_ends_is_not_linear():
    cfg = config.load(PAPER, SHORT)
    assert not build_model(cfg).linear


def test_event_buffer_grows_with_the_chunk():
    # a first call with no steps, then chunks whose records fit the first buffer but
    # whose remesh events do not: the event buffer must grow on its own
    cfg = config.load(PAPER, [*SHORT, "output.every=1000", "mesh.remesh_band=[0.9,1.1]"])
    integ = Integrator(build_model(cfg), Settings.from_config(cfg))
    integ.advance(0)
    events = 0
    while not integ.done:
        ch = integ.advance(50)
        assert ch.status == 0
        events += len(ch.events)
    assert events > 0


# ----------------------------------------------------- chunks computed ahead (studies.run)


def _ahead(cfg, **chunk_args):
    return ChunksAhead(Integrator(build_model(cfg), Settings.from_config(cfg)), **chunk_args)


def test_chunks_ahead_stay_valid_and_give_the_sequential_run():
    # each chunk is looked at only after the thread has had time to compute the next
    # two (the queue holds one, the third buffer the other): its arrays must still be
    # those it had when it was handed over, and together the run of _records
    cfg = config.load(PAPER, SHORT)
    ref_rows, ref_work = _records(cfg, 1500)
    rows, works = [], []
    with _ahead(cfg, seconds=1e-3, first=16) as chunks:
        for ch in chunks:
            assert ch.status == 0
            copy = ch.records.copy()
            time.sleep(0.05)
            np.testing.assert_array_equal(ch.records, copy)
            rows.append(copy)
            works.append(ch.work.copy())
    assert len(rows) > 3  # several chunks, so that the buffers went round
    np.testing.assert_array_equal(np.concatenate(rows), ref_rows)
    np.testing.assert_array_equal(np.concatenate(works), ref_work)


def test_chunks_ahead_stop_and_leaving_early_end_the_thread():
    cfg = config.load(PAPER, SHORT)
    with _ahead(cfg, seconds=1e-3, first=16) as chunks:
        first = next(chunks)
        chunks.stop()
        rest = list(chunks)  # only those already under way: at most two more
        assert len(rest) <= 2
        step = (rest[-1] if rest else first).step
        assert step < Settings.from_config(cfg).n_steps
    assert not chunks._thread.is_alive()
    with _ahead(cfg, seconds=1e-3, first=16) as chunks:  # left after one chunk
        next(chunks)
    assert not chunks._thread.is_alive()


def test_chunks_ahead_raise_the_thread_s_error_in_the_caller(monkeypatch):
    cfg = config.load(PAPER, SHORT)
    integ = Integrator(build_model(cfg), Settings.from_config(cfg))
    advance = integ.advance
    calls = []

    def failing(n):
        calls.append(n)
        if len(calls) == 3:
            raise RuntimeError("broken chunk")
        return advance(n)

    monkeypatch.setattr(integ, "advance", failing)
    got = []
    with pytest.raises(RuntimeError, match="broken chunk"), ChunksAhead(integ) as chunks:
        for ch in chunks:
            got.append(ch.step)
    assert len(got) == 2
    assert not chunks._thread.is_alive()


SETTLE = """
[system]
kind = "custom"
model = "fe"
[cable]
youngs_modulus = 6.0e9
area = 2.27e-4
density = 970.0
retardation_time = {tr}
pretension = 3500.0
[solver]
dt = 1.0e-4
t_end = 0.5
alpha = 0.0
newton_tol = {tol}
[mesh]
elements_per_span = 16
[output]
every = 10
[load]
torque = "none"
[[bodies]]
name = "A"
kind = "anchor"
[[bodies]]
name = "m"
kind = "mass"
mass = 5.0
initial_velocity = 0.1
[[bodies]]
name = "B"
kind = "anchor"
[[spans]]
name = "a"
start = "A"
end = "m"
length = 4.0
[[spans]]
name = "b"
start = "m"
end = "B"
length = 6.0
"""


# (a retardation time of 1e-2 s fails the audit at this dt: the viscous force's start is
# impulsive and the trapezoidal work has an O(dt^2) error, 2e-2 J; docs/theory.md)
@pytest.mark.parametrize(("tr", "tol"), [(1e-3, 1e-8), (1e-3, 1e-10), (1e-3, 1e-11)])
def test_a_damped_span_held_by_anchors_comes_to_rest(tmp_path, tr, tol):
    """A mass between two anchored spans under 3500 N, set moving and left to the cable's
    damping.  Newton's scale was |M a|, |f_int|, |f_ext| of the subsystem, all of which
    decay to zero at rest (the pretension cancels node by node), while the residual keeps
    the round-off of the element forces, ~eps T0: the run failed at t = 0.04-0.18 s
    ("relative residual 1.5e-08 > tol").  The pretension is now a floor of the scale.
    The motion decays as the Kelvin-Voigt damping of the first mode says: each period
    takes exp(-2 pi zeta) of it, zeta = omega tr / 2."""
    path = tmp_path / "settle.toml"
    path.write_text(SETTLE.format(tr=tr, tol=tol))
    res = run(config.load(path))  # raised ConvergenceError
    x = np.asarray(res.data["m/position"])
    assert np.all(np.isfinite(x)) and res.summary["audit_passed"] == 1
    # the mass's amplitude falls (zeta = omega tr / 2 of its mode: 0.3-3 of critical)
    early, late = np.abs(x[: len(x) // 10]).max(), np.abs(x[-len(x) // 10 :]).max()
    assert late < 1e-3 * early
