"""Performance benchmark: prints a table and writes JSON (docs/performance.md).

    python -m studies.benchmark            # sizes 2 ... 2048 elements per span, all parts
    python -m studies.benchmark --quick    # sizes 2 ... 128, shorter scaling runs

Parts:

1. the validation case (6 s, dt = 1e-3) at each size, each in a fresh process: wall
   time per simulated second; time per step split into assembly, factorisation,
   solve and the rest; Newton iterations and factorisations per step; peak memory;
2. the 8-DOF model: HHT-alpha (dt = 1e-3; compiled run loop, and the Python one) against
   scipy's RK45 (the paper's method)
   in the same process, RK45 tolerance tightened until the final displacements agree
   to 1e-4 m;
3. cost per step against the number of DOFs (short runs, 1e2 ... 1e5 DOFs), fitted
   exponent;
4. HDF5 overhead of writing every step's per-element fields at 512 elements per span;
5. Numba compile time with an empty cache (cold) and with the cache (warm).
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

__all__ = ["measure_case", "rk45_comparison", "scaling", "hdf5_overhead", "compile_times", "main"]

ROOT = Path(__file__).resolve().parent.parent


class _Timers:
    """Wraps a model's assembly and a solver's factorize/solve with wall-clock timers."""

    def __init__(self, model, stepper) -> None:
        self.t = {"assembly": 0.0, "factorization": 0.0, "solve": 0.0}

        def timed(fn, key):
            def wrapper(*a, **k):
                t0 = time.perf_counter()
                out = fn(*a, **k)
                self.t[key] += time.perf_counter() - t0
                return out

            return wrapper

        model.evaluate_data = timed(model.evaluate_data, "assembly")
        model.mass_data = timed(model.mass_data, "assembly")
        stepper.solver.factorize = timed(stepper.solver.factorize, "factorization")
        stepper.solver.solve = timed(stepper.solver.solve, "solve")


def measure_case(
    n_elem: int,
    t_end: float = 6.0,
    model_kind: str = "fe",
    fields: str = "spans",
    every: int = 10,
    out: str | None = None,
    backend: str = "python",
) -> dict:
    """Run the validation case once (after a warm-up) and return timings.

    With ``backend = "compiled"`` the whole loop is one Numba call: only its wall time
    is measured (no split).
    """
    from fem import config
    from studies.run import build_model, make_stepper, run

    sets = [
        f"mesh.elements_per_span={n_elem}",
        f"solver.t_end={t_end}",
        f'system.model="{model_kind}"',
        f'output.fields="{fields}"',
        f"output.every={every}",
        f'solver.backend="{backend}"',
    ]
    cfg = config.load(ROOT / "data/paper.toml", sets)
    warm = config.load(ROOT / "data/paper.toml", sets[:2] + sets[2:] + ["solver.t_end=0.01"])
    run(warm)  # compile / load the Numba cache outside the measurement
    model, stepper = build_model(cfg), make_stepper(cfg)
    timers = _Timers(model, stepper) if backend == "python" else None
    t0 = time.perf_counter()
    res = run(cfg, out, model=model, stepper=stepper, overwrite=True)
    wall = time.perf_counter() - t0
    steps = res.stats["steps"]
    split = {"rest": wall} if timers is None else timers.t | {"rest": wall - sum(timers.t.values())}
    return {
        "backend": backend,
        "elements_per_span": n_elem,
        "ndof": model.ndof,
        "steps": steps,
        "wall": wall,
        "wall_per_simulated_second": wall / t_end,
        "per_step_ms": {k: 1e3 * v / steps for k, v in split.items()},
        "iterations_per_step": res.stats["iterations"] / steps,
        "factorizations_per_step": res.stats["factorizations"] / steps,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "final_displacement": res.summary["final_displacement"],
    }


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
    from solvers.loop import final_state
    from studies.run import make_stepper

    cfg = config.load(ROOT / "data/paper.toml", ['system.model="paper"'])
    model = PaperModel(cfg)
    stepper = make_stepper(cfg)
    final_state(model, make_stepper(cfg), 1e-3, 0.01)  # warm-up
    t0 = time.perf_counter()
    s = final_state(model, stepper, cfg.solver.dt, cfg.solver.t_end)
    t_python = time.perf_counter() - t0
    x_python = float(s.q[2])
    model.run_compiled(cfg.solver.dt, 0.01, cfg.solver.alpha)  # compile / load the cache
    t0 = time.perf_counter()
    Q = model.run_compiled(
        cfg.solver.dt,
        cfg.solver.t_end,
        cfg.solver.alpha,
        cfg.solver.newton_tol,
        cfg.solver.max_iterations,
    )["q"]
    t_hht = time.perf_counter() - t0
    x_hht = float(Q[-1, 2])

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
        "hht_python_wall": t_python,
        "hht_python_final_displacement": x_python,
        "hht_steps": stepper.stats["steps"],
        "hht_final_displacement": x_hht,
        "rk45_wall": t_rk,
        "rk45_rtol": rtol,
        "rk45_evaluations": int(sol.nfev),
        "rk45_final_displacement": x_rk,
        "reference_final_displacement": x_ref,
        "speedup": t_rk / t_hht,
        "displacement_difference": abs(x_rk - x_hht),
    }


def scaling(sizes: Sequence[int], t_end: float = 0.1, backend: str = "python") -> dict:
    """Cost per step against DOFs (short runs); fitted exponent of time ~ ndof^p."""
    rows = [
        _in_subprocess(["--worker", str(n), "--t-end", str(t_end), "--backend", backend])
        for n in sizes
    ]
    nd = np.array([r["ndof"] for r in rows], float)
    ts = np.array([r["wall"] / r["steps"] for r in rows])
    big = nd >= 100
    p = float(np.polyfit(np.log(nd[big]), np.log(ts[big]), 1)[0])
    return {"ndof": nd.tolist(), "seconds_per_step": ts.tolist(), "exponent": p}


def hdf5_overhead(n_elem: int = 512, t_end: float = 6.0) -> dict:
    """Run time with every step's per-element fields written vs no file, and peak
    memory of that run against one half as long (HDF5's caches fill in the first few
    thousand records, then stay: what matters is that it stops growing)."""

    def worker(t: float, fields: str, out: str | None) -> dict:
        args = ["--worker", str(n_elem), "--t-end", str(t), "--every", "1", "--fields", fields]
        return _in_subprocess(args + (["--out", out] if out else []))

    with tempfile.TemporaryDirectory() as d:
        base = worker(t_end, "spans", None)
        full = worker(t_end, "full", str(Path(d) / "b.h5"))
        half = worker(t_end / 2, "full", str(Path(d) / "c.h5"))
    return {
        "no_file_wall": base["wall"],
        "full_fields_wall": full["wall"],
        "overhead": full["wall"] / base["wall"] - 1.0,
        "peak_rss_mb": full["peak_rss_mb"],
        "peak_rss_mb_half_run": half["peak_rss_mb"],
    }


def compile_times() -> dict:
    """Numba: first import + first run with an empty cache, then with the cache."""
    code = (
        "import time; t=time.perf_counter(); from fem import config; from studies.run import "
        "run; run(config.load('data/paper.toml', ['solver.t_end=0.002', "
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


def _table(res: dict) -> str:
    L = [
        "validation case, 6 s at dt = 1e-3, output every 10th step (fresh process per size);"
        " Python loop split per step, and the compiled loop's wall time",
        f"{'N/span':>7} {'DOFs':>6} {'wall/sim s':>10} {'asm ms':>7} {'fact ms':>7} "
        f"{'solve ms':>8} {'rest ms':>7} {'it/step':>7} {'fac/step':>8} {'RSS MB':>7}"
        f" {'compiled 6 s':>12}",
    ]
    compiled = res.get("compiled", [None] * len(res["cases"]))
    for r, c in zip(res["cases"], compiled, strict=True):
        p = r["per_step_ms"]
        cw = f"{c['wall']:>10.3f} s" if c else ""
        L.append(
            f"{r['elements_per_span']:>7} {r['ndof']:>6} {r['wall_per_simulated_second']:>10.3f}"
            f" {p['assembly']:>7.3f} {p['factorization']:>7.3f} {p['solve']:>8.3f}"
            f" {p['rest']:>7.3f} {r['iterations_per_step']:>7.2f}"
            f" {r['factorizations_per_step']:>8.2f} {r['peak_rss_mb']:>7.0f} {cw:>12}"
        )
    if "rk45" in res:
        k = res["rk45"]
        L.append(
            f"\n8-DOF model: compiled HHT {k['hht_wall']:.4f} s (Python HHT "
            f"{k['hht_python_wall']:.2f} s; {k['hht_steps']} steps) vs RK45 "
            f"{k['rk45_wall']:.3f} s ({k['rk45_evaluations']} evaluations, rtol "
            f"{k['rk45_rtol']:g}): speed-up {k['speedup']:.2f} x (target >= 20); final "
            f"displacements differ by {k['displacement_difference']:.2e} m"
        )
    for key, label in (("scaling", "Python loop"), ("scaling_compiled", "compiled loop")):
        if key not in res:
            continue
        s = res[key]
        L.append(
            f"\ncost per step vs DOFs ({label}): "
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
            f"run time (target <= 20 %); peak RSS {h['peak_rss_mb']:.0f} MB vs "
            f"{h['peak_rss_mb_half_run']:.0f} MB for a run half as long"
        )
    if "compile" in res:
        c = res["compile"]
        L.append(
            f"\nstart-up with Numba cache empty {c['cold_start_s']:.1f} s (target < 20), "
            f"cached {c['warm_start_s']:.1f} s (target < 3)"
        )
    return "\n".join(L)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="sizes up to 128, fewer parts")
    p.add_argument("--out", default="data/results/benchmark.json")
    p.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    p.add_argument("--t-end", type=float, default=6.0, help=argparse.SUPPRESS)
    p.add_argument("--every", type=int, default=10, help=argparse.SUPPRESS)
    p.add_argument("--fields", default="spans", help=argparse.SUPPRESS)
    p.add_argument("--model", default="fe", help=argparse.SUPPRESS)
    p.add_argument("--file", dest="file", default=None, help=argparse.SUPPRESS)
    p.add_argument("--backend", default="python", help=argparse.SUPPRESS)
    a, rest = p.parse_known_args(argv)
    if a.worker is not None:
        out = None
        if "--out" in (argv or sys.argv):
            out = a.out
        print(
            json.dumps(measure_case(a.worker, a.t_end, a.model, a.fields, a.every, out, a.backend))
        )
        return 0
    sizes = [2, 8, 32, 128] if a.quick else [2, 8, 32, 128, 512, 2048]
    res: dict = {"cases": []}
    for n in sizes:
        print(f"  running {n} elements per span ...", file=sys.stderr)
        res["cases"].append(_in_subprocess(["--worker", str(n)]))
        res.setdefault("compiled", []).append(
            _in_subprocess(["--worker", str(n), "--backend", "compiled"])
        )
    print("  8-DOF HHT vs RK45 ...", file=sys.stderr)
    res["rk45"] = rk45_comparison()
    print("  scaling ...", file=sys.stderr)
    sizes = [32, 128, 512, 2048] if a.quick else [32, 128, 512, 2048, 8192, 32768]
    res["scaling"] = scaling(sizes)
    res["scaling_compiled"] = scaling(sizes, backend="compiled")
    if not a.quick:
        print("  HDF5 overhead ...", file=sys.stderr)
        res["hdf5"] = hdf5_overhead()
    print("  Numba compile times ...", file=sys.stderr)
    res["compile"] = compile_times()
    print(_table(res))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2))
    print(f"\nwrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
