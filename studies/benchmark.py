"""Performance benchmark: prints a table and writes JSON (docs/performance.md).

    python -m studies.benchmark            # sizes 2 ... 2048 elements per span, all parts
    python -m studies.benchmark --quick    # sizes 2 ... 128, shorter scaling runs
    python -m studies.benchmark --against d51917b   # also time that commit's compiled loop

Parts:

1. the validation case (6 s, dt = 1e-3) at each size, each in a fresh process: wall
   time of the whole ``run()`` and of the loop alone, Newton corrections and
   factorisations per step, peak memory;
2. the cost of each kernel call at 512 elements per span (assembly with and without
   matrices, factorisation, solve, audit, record), timed in compiled loops;
3. the 8-DOF model: HHT-alpha (dt = 1e-3) against scipy's RK45 (the paper's method)
   in the same process, RK45 tolerance tightened until the final displacements agree
   to 1e-4 m;
4. cost per step against the number of DOFs (short runs, 1e2 ... 1e5 DOFs), fitted
   exponent;
5. HDF5 overhead of writing every step's per-element fields at 512 elements per span,
   against the same run writing its span channels only and against no file at all, and
   peak memory of that run at three run lengths (it must not grow);
6. Numba compile time with an empty cache (cold) and with the cache (warm);
7. the planar model against the axial one on the validation case at 512 per span, each
   in a fresh process, three times alternating, and both models' kernel costs;
8. with ``--against REV``: the 512-per-span case on the code of git revision REV
   (exported to a temporary folder, its ``solver.backend = "compiled"``) beside ours;
9. start-up as a user meets it: ``python -m studies.run --help``, a 20-step run's whole
   process against its loop, with the cached kernels loaded as this code loads them
   (``jitcache``) and as Numba does (``CABLELOOP_NUMBA_REFRESH=1``), alternating, and
   the 512-per-span validation case as a command with its HDF5 file.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from studies.cli import interruptible

__all__ = [
    "opensees_comparison",
    "measure_case",
    "kernel_costs",
    "rk45_comparison",
    "scaling",
    "hdf5_overhead",
    "compile_times",
    "against_revision",
    "planar_against_axial",
    "start_up",
    "main",
]

ROOT = Path(__file__).resolve().parent.parent


def _peak_rss_mb() -> float:
    """This process's peak resident set (MB): VmHWM, which exec resets.  ``ru_maxrss``
    is not used where VmHWM exists: Linux carries it over fork and exec, so a worker
    reported the benchmark's own peak (404 MB, the same for every run length) whenever
    that was the larger."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_case(
    n_elem: int,
    t_end: float = 6.0,
    model_kind: str = "fe",
    fields: str = "spans",
    every: int = 10,
    out: str | None = None,
    backend: str = "compiled",
    kinematics: str = "axial",
) -> dict:
    """Run the validation case once (after a warm-up) and return timings: the whole
    ``run()`` (records included) and the loop alone (the same run without recording)."""
    from fem import config
    from solvers.loop import Integrator, Settings
    from studies.run import build_model, run

    sets = [
        f"mesh.elements_per_span={n_elem}",
        f"solver.t_end={t_end}",
        f'system.model="{model_kind}"',
        f'output.fields="{fields}"',
        f"output.every={every}",
        f'solver.backend="{backend}"',
        f'cable.kinematics="{kinematics}"',
    ]
    cfg = config.load("paper", sets)
    run(config.load("paper", [*sets, "solver.t_end=0.01"]))  # warm-up
    t0 = time.perf_counter()
    res = run(cfg, out, overwrite=True)
    wall = time.perf_counter() - t0
    rss = _peak_rss_mb()  # the run's peak
    model = build_model(cfg)
    integ = Integrator(model, Settings.from_config(cfg))
    t0 = time.perf_counter()
    for _ in integ.chunks():  # the same chunks as run(), nothing recorded
        pass
    solve = time.perf_counter() - t0
    steps = res.stats["steps"]
    return {
        "backend": backend,
        "kinematics": kinematics,
        "elements_per_span": n_elem,
        "ndof": model.ndof,
        "steps": steps,
        "wall": wall,
        "solve": solve,
        "wall_per_simulated_second": wall / t_end,
        "iterations_per_step": res.stats["iterations"] / steps,
        "factorizations_per_step": res.stats["factorizations"] / steps,
        "peak_rss_mb": rss,
        "final_displacement": res.summary["final_displacement"],
    }


def kernel_costs(n_elem: int = 512, calls: int = 2000, kinematics: str = "axial") -> dict:
    """Microseconds per call of each kernel of the continuum model (axial or planar) at
    a state 1 s into the validation case, each called ``calls`` times in a compiled loop
    (the best of three)."""
    from numba import njit

    from fem import cable_kernels, config, planar_kernels
    from solvers import banded
    from solvers.loop import Integrator, Settings
    from studies.run import build_model

    sets = [f"mesh.elements_per_span={n_elem}", f'cable.kinematics="{kinematics}"']
    cfg = config.load("paper", sets)
    model = build_model(cfg)
    integ = Integrator(model, Settings.from_config(cfg))
    integ.advance(1000)
    w, ls, d = integ.w, integ.ls, model.data
    ck = planar_kernels if kinematics == "planar" else cable_kernels

    @njit
    def bench(which, n, d, ls, w, e, p, row, ev):
        s = 0
        for _ in range(n):
            if which == 0:
                s += ck.evaluate(d, 1.0, w.q, w.v, w.a, w.f_int, w.f_ext, w.Ma, w.K, w.C, w.M, True)
            elif which == 1:
                s += ck.evaluate(
                    d, 1.0, w.q, w.v, w.a, w.f_int, w.f_ext, w.Ma, w.K, w.C, w.M, False
                )
            elif which == 2:
                s += banded.factor(ls, w.M, w.C, w.K, 1e-3, 1e-7)
            elif which == 3:
                s += banded.solve(ls, w.R, w.x)
            elif which == 4:
                s += ck.audit(d, 1.0, w.q, w.v, e, p)
            elif which == 5:
                s += ck.record(d, 1.0, w.q, w.v, w.a, row)
        return s

    e, p = np.zeros(len(model.energy_names)), np.zeros(len(model.power_names))
    row, ev = np.zeros(model.record_width), np.zeros((4, model.event_width))
    names = ["assembly_with_matrices", "assembly_forces_only", "factor", "solve", "audit", "record"]
    out = {"kinematics": kinematics, "elements_per_span": n_elem, "ndof": model.ndof}
    for k, name in enumerate(names):
        bench(k, 1, d, ls, w, e, p, row, ev)
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            bench(k, calls, d, ls, w, e, p, row, ev)
            best = min(best, (time.perf_counter() - t0) / calls)
        out[name + "_us"] = 1e6 * best
    return out


def planar_against_axial(n_elem: int = 512, reps: int = 3) -> dict:
    """The validation case at ``n_elem`` per span with the planar model against the axial
    one (issue 10's target: at most twice the time), each in a fresh process, alternating,
    ``reps`` times (the fastest of each: this machine's timings vary by 10-20 %), and both
    models' kernel costs."""
    runs = _alternating(
        {kin: ["--worker", str(n_elem), "--kinematics", kin] for kin in ("axial", "planar")}, reps
    )
    axial = min(runs["axial"], key=lambda r: r["wall"])
    planar = min(runs["planar"], key=lambda r: r["wall"])
    return {
        "axial": axial,
        "planar": planar,
        "wall_ratio": planar["wall"] / axial["wall"],
        "solve_ratio": min(r["solve"] for r in runs["planar"])
        / min(r["solve"] for r in runs["axial"]),
        "walls": {k: [r["wall"] for r in v] for k, v in runs.items()},
        "kernels_axial": kernel_costs(n_elem),
        "kernels_planar": kernel_costs(n_elem, kinematics="planar"),
    }


def _alternating(variants: dict[str, list[str]], reps: int) -> dict[str, list[dict]]:
    """Each variant's worker arguments run ``reps`` times in fresh processes, the variants
    in turn (so that the machine's slow spells fall on all of them)."""
    runs: dict[str, list[dict]] = {k: [] for k in variants}
    for _ in range(reps):
        for k, args in variants.items():
            runs[k].append(_in_subprocess(args))
    return runs


def _in_subprocess(args: list[str], env: dict | None = None) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "studies.benchmark", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"benchmark worker {args} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def rk45_comparison() -> dict:
    """8-DOF validation case: HHT-alpha at dt = 1e-3 against RK45, same process."""
    from scipy.integrate import solve_ivp

    from fem import config
    from fem.paper_model import PaperModel
    from studies.run import run

    cfg = config.load("paper", ['system.model="paper"', "output.every=6000"])
    model = PaperModel(cfg)
    run(config.load("paper", ['system.model="paper"', "solver.t_end=0.01"]))
    t0 = time.perf_counter()
    res = run(cfg)
    t_hht = time.perf_counter() - t0
    x_hht = float(res.data["vehicle/position"][-1])

    def rhs(t, y):
        q, v = y[:8], y[8:]
        f_int, f_ext, _, _ = model._evaluate_dense(t, q, v)
        return np.concatenate([v, (f_ext - f_int) / model.mass_diagonal(q)])

    ref = solve_ivp(rhs, (0.0, 6.0), np.zeros(16), method="DOP853", rtol=1e-11, atol=1e-13)
    x_ref = float(ref.y[2, -1])
    for rtol in (1e-5, 1e-7, 1e-9):
        t0 = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, 6.0), np.zeros(16), method="RK45", rtol=rtol, atol=rtol * 1e-3)
        t_rk = time.perf_counter() - t0
        x_rk = float(sol.y[2, -1])
        if abs(x_rk - x_hht) <= 1e-4 and abs(x_rk - x_ref) <= abs(x_hht - x_ref) + 1e-6:
            break
    return {
        "hht_wall": t_hht,
        "hht_steps": res.stats["steps"],
        "hht_final_displacement": x_hht,
        "rk45_wall": t_rk,
        "rk45_rtol": rtol,
        "rk45_evaluations": int(sol.nfev),
        "rk45_final_displacement": x_rk,
        "reference_final_displacement": x_ref,
        "speedup": t_rk / t_hht,
        "displacement_difference": abs(x_rk - x_hht),
    }


def scaling(sizes: Sequence[int], t_end: float = 0.1, backend: str = "compiled") -> dict:
    """Cost per step against DOFs (short runs); fitted exponent of time ~ ndof^p."""
    rows = [
        _in_subprocess(["--worker", str(n), "--t-end", str(t_end), "--backend", backend])
        for n in sizes
    ]
    nd = np.array([r["ndof"] for r in rows], float)
    ts = np.array([r["solve"] / r["steps"] for r in rows])
    big = nd >= 100
    p = float(np.polyfit(np.log(nd[big]), np.log(ts[big]), 1)[0])
    return {"ndof": nd.tolist(), "seconds_per_step": ts.tolist(), "exponent": p}


def hdf5_overhead(n_elem: int = 512, t_end: float = 6.0, reps: int = 3) -> dict:
    """Run time with every step's per-element fields written, against the same run with
    its span channels written to a file (``overhead``: what the per-element fields add)
    and against no file at all (``overhead_vs_no_file``: the file's whole cost, its remesh
    events and span channels included); ``reps`` fresh processes each, alternating, the
    fastest of each (one pair varies by up to 40 % on this machine).  And peak memory of
    that run against runs half and twice as long (HDF5's caches fill in the first few
    thousand records, then stay: what matters is that it stops growing)."""

    def args(t: float, fields: str, out: str | None) -> list[str]:
        a = ["--worker", str(n_elem), "--t-end", str(t), "--every", "1", "--fields", fields]
        return a + (["--file", out] if out else [])

    with tempfile.TemporaryDirectory() as d:
        runs = _alternating(
            {
                "base": args(t_end, "spans", None),
                "spans": args(t_end, "spans", f"{d}/a.h5"),
                "full": args(t_end, "full", f"{d}/b.h5"),
            },
            reps,
        )
        base, spans, full = runs["base"], runs["spans"], runs["full"]
        half = _in_subprocess(args(t_end / 2, "full", f"{d}/c.h5"))
        double = _in_subprocess(args(2 * t_end, "full", f"{d}/e.h5"))
    b = min(r["wall"] for r in base)
    sp = min(r["wall"] for r in spans)
    f = min(r["wall"] for r in full)
    return {
        "no_file_wall": b,
        "span_fields_wall": sp,
        "full_fields_wall": f,
        "overhead": f / sp - 1.0,
        "overhead_vs_no_file": f / b - 1.0,
        "walls": {
            "no_file": [r["wall"] for r in base],
            "span_fields": [r["wall"] for r in spans],
            "full_fields": [r["wall"] for r in full],
        },
        "peak_rss_mb": max(r["peak_rss_mb"] for r in full),
        "peak_rss_mb_half_run": half["peak_rss_mb"],
        "peak_rss_mb_double_run": double["peak_rss_mb"],
    }


def compile_times() -> dict:
    """Numba: first import + first run with an empty cache, then with the cache."""
    code = (
        "import time; t=time.perf_counter(); from fem import config; from studies.run import "
        "run; run(config.load('paper', ['solver.t_end=0.002', "
        "'mesh.elements_per_span=4'])); print(time.perf_counter()-t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            r = subprocess.run(
                [sys.executable, "-c", code],
                cwd=ROOT,
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            out.append(float(r.stdout.strip().splitlines()[-1]))
    return {"cold_start_s": out[0], "warm_start_s": out[1]}


def _user_env(**changes: str) -> dict:
    """The environment of a user's shell for a timed process: this one's, with ``changes``,
    and with Python's bytecode cache on (its default).  The project's machine sets
    PYTHONDONTWRITEBYTECODE=1, under which every process compiles this project's sources
    again (0.04-0.05 s; the installed packages have their bytecode from pip)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return env | changes


def _timed(args: list[str], env: dict | None = None) -> tuple[float, str]:
    """Wall time of one fresh process (s) and its standard output (environment: ``env``,
    by default :func:`_user_env`)."""
    env = _user_env() if env is None else env
    t = time.perf_counter()
    r = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - t, r.stdout


def start_up(reps: int = 5) -> dict:
    """Fresh-process start-up: ``--help``, a 20-step run's process against its loop, and
    the 512-per-span validation case as a command.

    The overhead of a run is its process's wall time less the loop's (``wall_time`` of
    the run's summary, which includes loading the loop from Numba's cache). Fastest of
    ``reps``, the two ways of loading in turn; Numba's cache and Python's bytecode cache
    are warmed by one run first (:func:`_user_env`).
    """
    run = [sys.executable, "-m", "studies.run"]
    base = _user_env(CABLELOOP_NUMBA_REFRESH="")
    ways = {"jit": base, "numba_refresh": dict(base, CABLELOOP_NUMBA_REFRESH="1")}
    res: dict = {"help_s": min(_timed([*run, "--help"], base)[0] for _ in range(reps))}
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [*run, "--set", "solver.t_end=0.02", "--out", f"{tmp}/s.h5", "--overwrite"]
        cmd.append("--quiet")
        _timed(cmd, base)
        rows: dict = {w: [] for w in ways}
        for _ in range(reps):
            for way, env in ways.items():
                wall, out = _timed(cmd, env)
                loop = next(
                    float(line.split()[1]) for line in out.splitlines()
                    if line.split()[:1] == ["wall_time"]
                )  # fmt: skip
                rows[way].append((wall, loop))
        # the 512-per-span validation case as a user runs it: the command, with its file
        cmd = [*run, "--set", "mesh.elements_per_span=512", "--out", f"{tmp}/v.h5", "--quiet"]
        cmd.append("--overwrite")
        res["validation_512_command_s"] = min(_timed(cmd, base)[0] for _ in range(reps))
    for way, r in rows.items():
        wall, loop = min(r)
        res[way] = {"process_s": wall, "loop_s": loop, "overhead_s": wall - loop}
    return res


_OPENSEES = """
import sys, time
t0 = time.perf_counter()
import numpy as np
import openseespy.opensees as ops
N, out = int(sys.argv[1]), sys.argv[2]
E, A, rho, L, m, F, dt, T = {E!r}, {A!r}, {rho!r}, {L!r}, {m!r}, {F!r}, {dt!r}, {T!r}
ops.wipe()
ops.model("basic", "-ndm", 1, "-ndf", 1)
for i in range(N + 1):
    ops.node(i, L * i / N)
ops.fix(0, 1)
ops.uniaxialMaterial("Elastic", 1, E)
for e in range(N):
    ops.element("Truss", e + 1, e, e + 1, A, 1, "-rho", rho * A)  # lumped mass
ops.mass(N, m)
ops.timeSeries("Constant", 1)
ops.pattern("Plain", 1, 1)
ops.load(N, F)
ops.recorder("Node", "-file", out, "-time", "-node", N, "-dof", 1, "-precision", 15, "disp")
ops.constraints("Plain")
ops.numberer("RCM")
ops.system("BandSPD")
ops.test("NormDispIncr", 1e-12, 10)
ops.algorithm("Linear", "-factorOnce")
ops.integrator("HHT", 1.0)  # OpenSees' alpha = Hilber's + 1: the trapezoidal rule
ops.analysis("Transient")
t1 = time.perf_counter()
ops.analyze(int(round(T / dt)), dt)
t2 = time.perf_counter()
ops.wipe()
print(t2 - t1)
"""

# the bar of the OpenSees comparison: the tip-mass example's cable, 20 m, a 1200 kg tip
# mass, a 1000 N step on the tip at t = 0, 2 s at dt = 1e-3 (issue: speed, OpenSees)
BAR = {"E": 6.0e9, "A": 2.27e-4, "rho": 970.0, "L": 20.0, "m": 1200.0, "F": 1000.0}
BAR_DT, BAR_T = 1.0e-3, 2.0


def _bar_config(n: int) -> str:
    """The comparison bar as a config file (the pretension is held by the tip's force;
    the step is the force beyond it)."""
    T0 = 3500.0
    return f"""
[system]
kind = "custom"
[cable]
youngs_modulus = {BAR["E"]!r}
area = {BAR["A"]!r}
density = {BAR["rho"]!r}
retardation_time = 0.0
pretension = {T0!r}
[load]
torque = "none"
[solver]
dt = {BAR_DT!r}
t_end = {BAR_T!r}
alpha = 0.0
[mesh]
elements_per_span = {n}
mass_matrix = "lumped"
[output]
every = 1
fields = "spans"
[[bodies]]
name = "ground"
kind = "anchor"
[[bodies]]
name = "tip"
kind = "mass"
mass = {BAR["m"]!r}
force = {T0 + BAR["F"]!r}
[[spans]]
name = "bar"
start = "ground"
end = "tip"
length = {BAR["L"]!r}
"""


def opensees_comparison(sizes: Sequence[int] = (10, 40, 160, 640, 2560), reps: int = 3) -> dict:
    """The tip-mass bar in this code and in OpenSeesPy, side by side: solve time, whole
    process time and the error of each against the exact modal series.  Each time is the
    fastest of ``reps`` (ours in this process and in fresh processes, OpenSees' in fresh
    processes, in turn): single runs vary by 10-40 % on this machine.  Skipped, with the
    reason, when OpenSeesPy is not installed."""
    import importlib.util

    if importlib.util.find_spec("openseespy") is None:
        return {"skipped": "openseespy is not installed (pip install openseespy)"}
    from fem import config
    from solvers.loop import Integrator, Settings
    from studies.exact.axial import TipMassBar
    from studies.run import build_model, run

    exact = TipMassBar(E=BAR["E"], rho=BAR["rho"], A=BAR["A"], L=BAR["L"], m=BAR["m"])
    t = np.arange(int(round(BAR_T / BAR_DT)) + 1) * BAR_DT
    u_exact = exact.tip_step_response(t, BAR["F"])
    rows = []
    with tempfile.TemporaryDirectory() as d:
        code = _OPENSEES.format(**BAR, dt=BAR_DT, T=BAR_T)
        for n in sizes:
            toml = Path(d) / f"bar{n}.toml"
            toml.write_text(_bar_config(n))
            cfg = config.load(toml)
            run(config.load(toml, ["solver.t_end=0.01"]))  # warm the cache
            res = run(cfg)
            ours_err = float(np.abs(res.data["tip/position"] - u_exact).max())
            rec = Path(d) / f"os{n}.out"
            ours_solve = ours_process = os_solve = os_process = np.inf
            for _ in range(reps):
                integ = Integrator(build_model(cfg), Settings.from_config(cfg))
                t0 = time.perf_counter()
                for _ in integ.chunks():
                    pass
                ours_solve = min(ours_solve, time.perf_counter() - t0)
                wall, _ = _timed(
                    [sys.executable, "-m", "studies.run", "--config", str(toml), "--out",
                     str(Path(d) / f"bar{n}.h5"), "--quiet", "--overwrite"],
                )  # fmt: skip
                ours_process = min(ours_process, wall)
                wall, out = _timed([sys.executable, "-c", code, str(n), str(rec)])
                os_process = min(os_process, wall)
                os_solve = min(os_solve, float(out.strip().splitlines()[-1]))
            data = np.loadtxt(rec)
            u_os = np.concatenate([[0.0], data[:, 1]])  # the recorder starts after step 1
            os_err = float(np.abs(u_os[: len(u_exact)] - u_exact).max())
            rows.append(
                {
                    "elements": n,
                    "ours_solve": ours_solve,
                    "opensees_solve": os_solve,
                    "solve_speedup": os_solve / ours_solve,
                    "ours_process": ours_process,
                    "opensees_process": os_process,
                    "process_ratio": ours_process / os_process,
                    "ours_error": ours_err,
                    "opensees_error": os_err,
                    "static_displacement": BAR["F"] * BAR["L"] / (BAR["E"] * BAR["A"]),
                }
            )
    return {"rows": rows, "reps": reps}


_AGAINST = """
import json, sys, time
from fem import config
from studies.run import run
sets = [f"mesh.elements_per_span={n}", 'output.fields="spans"', "output.every=10"] + extra
run(config.load("data/paper.toml", sets + ["solver.t_end=0.01"]))
ts = []
for _ in range(reps):
    t = time.perf_counter()
    r = run(config.load("data/paper.toml", sets))
    ts.append(time.perf_counter() - t)
print(json.dumps({"walls": ts, "final_displacement": r.summary["final_displacement"]}))
"""


def check_revision(rev: str) -> str:
    """The commit that ``rev`` names in the git repository at ``ROOT``, found in a few
    milliseconds before the benchmark starts (it used to fail at ``git archive``, minutes
    in, after every other part had run).

    Raises ``ValueError`` naming ``--against`` when git is missing, ``ROOT`` is not a git
    repository, or ``rev`` names no commit there.
    """
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--verify", "--quiet", "--end-of-options", f"{rev}^{{commit}}"],
            cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip
    except FileNotFoundError:
        raise ValueError(f"--against {rev}: needs git, which is not installed") from None
    if out.returncode == 0:
        return out.stdout.strip()
    if out.stderr.strip():  # not a repository, say (a bad revision is --quiet)
        raise ValueError(f"--against {rev}: {ROOT}: {out.stderr.strip().splitlines()[0]}")
    raise ValueError(
        f"--against {rev}: no such revision in the git repository at {ROOT}; give a "
        "commit, branch or tag (git log --oneline lists them)"
    )


def against_revision(rev: str, n_elem: int = 512, reps: int = 3) -> dict:
    """The validation case at ``n_elem`` per span on git revision ``rev`` (its compiled
    backend) and on this tree, alternately in fresh processes; best of ``reps`` each."""

    def timed(root: Path, extra: list[str]) -> dict:
        code = f"n = {n_elem}; reps = {reps}; extra = {extra!r}\n" + _AGAINST
        env = dict(os.environ, PYTHONPATH=str(root))
        out = subprocess.run(
            [sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True
        )
        if out.returncode != 0:
            raise RuntimeError(f"revision run in {root} failed:\n{out.stderr[-2000:]}")
        return json.loads(out.stdout.strip().splitlines()[-1])

    commit = check_revision(rev)
    with tempfile.TemporaryDirectory() as d:
        archive = subprocess.run(
            ["git", "archive", commit], cwd=ROOT, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", d], input=archive, check=True)
        old, new = [], []
        for _ in range(2):  # alternate, so that a busy machine affects both alike
            old.append(timed(Path(d), ['solver.backend="compiled"']))
            new.append(timed(ROOT, []))
    best_old = min(min(r["walls"]) for r in old)
    best_new = min(min(r["walls"]) for r in new)
    return {
        "revision": rev,
        "elements_per_span": n_elem,
        "old_wall": best_old,
        "new_wall": best_new,
        "ratio": best_new / best_old,
        "old_final_displacement": old[0]["final_displacement"],
        "new_final_displacement": new[0]["final_displacement"],
    }


def _table(res: dict) -> str:
    L = [
        "validation case, 6 s at dt = 1e-3, output every 10th step (fresh process per size)",
        f"{'N/span':>7} {'DOFs':>6} {'run s':>8} {'loop s':>8} {'it/step':>7} "
        f"{'fac/step':>8} {'RSS MB':>7}",
    ]
    for r in res["cases"]:
        L.append(
            f"{r['elements_per_span']:>7} {r['ndof']:>6} {r['wall']:>8.3f} {r['solve']:>8.3f}"
            f" {r['iterations_per_step']:>7.2f} {r['factorizations_per_step']:>8.2f}"
            f" {r['peak_rss_mb']:>7.0f}"
        )
    if "kernels" in res:
        k = res["kernels"]
        L.append(
            f"\nkernel calls at {k['elements_per_span']} per span ({k['ndof']} DOFs), us: "
            + ", ".join(f"{n[:-3]} {v:.1f}" for n, v in k.items() if n.endswith("_us"))
        )
    if "planar" in res:
        pl = res["planar"]
        ax, pn = pl["axial"], pl["planar"]
        L.append(
            f"\nplanar against axial, validation case at {pn['elements_per_span']} per span "
            f"({pn['ndof']} / {ax['ndof']} DOFs), fastest of {len(pl['walls']['axial'])}: run "
            f"{pn['wall']:.3f} s vs {ax['wall']:.3f} s (ratio {pl['wall_ratio']:.2f}, target "
            f"<= 2), loop ratio {pl['solve_ratio']:.2f}"
        )
        for key in ("kernels_planar", "kernels_axial"):
            k = pl[key]
            L.append(
                f"  {k['kinematics']} kernels, us: "
                + ", ".join(f"{n[:-3]} {v:.1f}" for n, v in k.items() if n.endswith("_us"))
            )
    if "rk45" in res:
        k = res["rk45"]
        L.append(
            f"\n8-DOF model: HHT {k['hht_wall']:.4f} s ({k['hht_steps']} steps, whole run) vs"
            f" RK45 {k['rk45_wall']:.3f} s ({k['rk45_evaluations']} evaluations, rtol "
            f"{k['rk45_rtol']:g}): speed-up {k['speedup']:.2f} x (target >= 20); final "
            f"displacements differ by {k['displacement_difference']:.2e} m"
        )
    if "scaling" in res:
        s = res["scaling"]
        L.append(
            "\ncost per step vs DOFs: "
            + ", ".join(
                f"{int(n)}: {1e3 * t:.3f} ms"
                for n, t in zip(s["ndof"], s["seconds_per_step"], strict=True)
            )
            + f"; fitted exponent {s['exponent']:.2f} (target <= 1.1)"
        )
    if "hdf5" in res:
        h = res["hdf5"]
        L.append(
            f"\nHDF5, every step, per-element fields at 512/span: +{100 * h['overhead']:.0f} % "
            f"run time against the same file with span channels only (target <= 10), "
            f"+{100 * h['overhead_vs_no_file']:.0f} % against no file; peak RSS "
            f"{h['peak_rss_mb_half_run']:.0f} / {h['peak_rss_mb']:.0f} / "
            f"{h['peak_rss_mb_double_run']:.0f} MB for runs of 3 / 6 / 12 s"
        )
    if "compile" in res:
        c = res["compile"]
        L.append(
            f"\nstart-up with Numba cache empty {c['cold_start_s']:.1f} s (target < 20), "
            f"cached {c['warm_start_s']:.1f} s (target < 3)"
        )
    if "start_up" in res:
        u = res["start_up"]
        j, n = u["jit"], u["numba_refresh"]
        L.append(
            f"\nstart-up: --help {u['help_s']:.2f} s (target <= 0.3); a 20-step run "
            f"{j['process_s']:.2f} s, its loop {j['loop_s']:.2f} s, overhead "
            f"{j['overhead_s']:.2f} s (target <= 0.5); with Numba's target refresh "
            f"{n['process_s']:.2f} s, overhead {n['overhead_s']:.2f} s; the validation case at "
            f"512 per span as a command (HDF5 file) {u['validation_512_command_s']:.2f} s "
            "(target <= 1.0)"
        )
    if "opensees" in res:
        o = res["opensees"]
        if "skipped" in o:
            L.append(f"\nOpenSees comparison skipped: {o['skipped']}")
        else:
            L.append(
                "\ntip-mass bar, 2 s at dt = 1e-3, against OpenSeesPy (truss, HHT, factor once):"
                f"\n{'elements':>8} {'ours s':>8} {'OS s':>8} {'speed-up':>8} {'ours proc':>9}"
                f" {'OS proc':>8} {'ratio':>6} {'ours err m':>11} {'OS err m':>10}"
            )
            for r in o["rows"]:
                L.append(
                    f"{r['elements']:>8} {r['ours_solve']:>8.4f} {r['opensees_solve']:>8.4f}"
                    f" {r['solve_speedup']:>8.1f} {r['ours_process']:>9.3f}"
                    f" {r['opensees_process']:>8.3f} {r['process_ratio']:>6.2f}"
                    f" {r['ours_error']:>11.3e} {r['opensees_error']:>10.3e}"
                )
    if "against" in res:
        a = res["against"]
        L.append(
            f"\n{a['elements_per_span']} per span against revision {a['revision']}: "
            f"{a['new_wall']:.3f} s vs {a['old_wall']:.3f} s (ratio {a['ratio']:.3f}); final "
            f"displacements {a['new_final_displacement']:.9f} vs "
            f"{a['old_final_displacement']:.9f} m"
        )
    return "\n".join(L)


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    from studies.cli import ArgumentParser, check_new_output, error, report_on_interrupt

    p = ArgumentParser(
        prog="python -m studies.benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    p.add_argument("--quick", action="store_true", help="sizes up to 128, fewer parts")
    p.add_argument(
        "--out",
        default="data/results/benchmark.json",
        help="JSON results file (default %(default)s)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_quiet()
    p.add_argument("--against", metavar="REV", help="also time git revision REV at 512 per span")
    p.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    p.add_argument("--t-end", type=float, default=6.0, help=argparse.SUPPRESS)
    p.add_argument("--every", type=int, default=10, help=argparse.SUPPRESS)
    p.add_argument("--fields", default="spans", help=argparse.SUPPRESS)
    p.add_argument("--model", default="fe", help=argparse.SUPPRESS)
    p.add_argument("--backend", default="compiled", help=argparse.SUPPRESS)
    p.add_argument("--file", default=None, help=argparse.SUPPRESS)
    p.add_argument("--kinematics", default="axial", help=argparse.SUPPRESS)
    # parse_args, not parse_known_args: an unknown option (--quik) is an error, never
    # silently dropped (it used to run the full benchmark)
    a = p.parse_args(argv)
    if a.worker is not None:
        print(
            json.dumps(
                measure_case(
                    a.worker, a.t_end, a.model, a.fields, a.every, a.file, a.backend, a.kinematics
                )
            )
        )
        return 0
    try:
        out = check_new_output(a.out, a.overwrite, hdf5=False)
        if a.against is not None:
            check_revision(a.against)
    except (FileExistsError, ValueError) as exc:
        return error(exc)
    report_on_interrupt(out, run_by_run=False)

    def say(line: str) -> None:  # the part that starts, on stderr
        if not a.quiet:
            print(line, file=sys.stderr)

    sizes = [2, 8, 32, 128] if a.quick else [2, 8, 32, 128, 512, 2048]
    res: dict = {"cases": []}
    for n in sizes:
        say(f"  running {n} elements per span ...")
        res["cases"].append(_in_subprocess(["--worker", str(n)]))
    say("  kernel costs ...")
    res["kernels"] = kernel_costs(128 if a.quick else 512)
    say("  planar against axial ...")
    res["planar"] = planar_against_axial(128 if a.quick else 512)
    say("  8-DOF HHT vs RK45 ...")
    res["rk45"] = rk45_comparison()
    say("  scaling ...")
    sizes = [32, 128, 512, 2048] if a.quick else [32, 128, 512, 2048, 8192, 32768]
    res["scaling"] = scaling(sizes)
    if not a.quick:
        say("  HDF5 overhead and memory ...")
        res["hdf5"] = hdf5_overhead()
    say("  OpenSees side by side ...")
    res["opensees"] = opensees_comparison((10, 40, 160) if a.quick else (10, 40, 160, 640, 2560))
    say("  start-up ...")
    res["start_up"] = start_up()
    say("  Numba compile times ...")
    res["compile"] = compile_times()
    if a.against:
        say(f"  against {a.against} ...")
        res["against"] = against_revision(a.against)
    print(_table(res))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(res, indent=2))
    os.replace(tmp, out)  # the earlier file stays whole until the new one is
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
