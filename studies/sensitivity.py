"""Global sensitivity of a drive design to the loop's uncertainty: Sobol' indices (issue 24).

    python -m studies.sensitivity                # 2^5 base samples, 192 runs of the 8-DOF model
    python -m studies.sensitivity --samples 128  # 768 runs
    python -m studies.sensitivity --workers 4 --scheduler tcp://head:8786

The first-order and total Sobol' indices of the cruise ripple, the peak tension and the
peak torque over the uncertain parameters of the robust study's box
(:data:`studies.robust.PARAMETERS`: the tensioners' stiffness and damping +-20 %, the
vehicle's mass +-20 % unknown to the feed-forward, the drag coefficients +-30 %), each
uniform over its range, for one drive design (:class:`studies.robust.Design`; by default
the robust study's recommendation) on the 8-DOF model over the whole travel at 2 m/s.

The estimator is SALib's (an optional extra, ``pip install ".[sensitivity]"``): Saltelli's
scheme on a scrambled Sobol' sequence, N (k + 2) runs for k parameters and N base samples
(first-order: Saltelli 2010; total: Jansen), with bootstrap confidence intervals
(:func:`sample`, :func:`indices`; :func:`sobol` for a function of arrays).  The runs go
through the sweep executor (:func:`studies.sweep.make_executor`: local processes or Dask).
Writes ``data/results/sensitivity.h5`` (layout: docs/control.md, "Sensitivity") and
``sobol.png`` beside it.  Importable; nothing runs on import.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studies.cli import default_workers, interruptible
from studies.robust import PARAMETERS, Design

__all__ = [
    "OUTPUTS",
    "DEFAULT_DESIGN",
    "SensitivityConfig",
    "require_salib",
    "sample",
    "indices",
    "sobol",
    "run",
    "tables",
    "plot",
    "main",
]

# metric of studies.control.case_metrics -> (units, what)
OUTPUTS = {
    "ripple": ("1", "cruise speed ripple over the whole cruise, relative to V"),
    "peak_tension": ("N", "largest tension anywhere in the loop"),
    "peak_torque": ("N m", "largest |torque| on W1"),
}
# the robust study's recommendation (docs/control.md, "Robust design"): ZV of the dominant
# mode at three frequencies over its range in the box, PI on the encoder, 4.8 s ramp
DEFAULT_DESIGN = Design(ramp=4.8, shaper="zv_box", modes=3, controller="pi_wheel",
                        kp=30000.0, ki=15000.0)  # fmt: skip


def require_salib():
    """SALib's sampler and analyser modules; ``ImportError`` naming the extra if missing."""
    try:
        from SALib.analyze import sobol as analyze
        from SALib.sample import sobol as sampler
    except ImportError as exc:
        raise ImportError(
            'SALib is needed for Sobol\' indices: pip install ".[sensitivity]" (or salib)'
        ) from exc
    return sampler, analyze


def _problem(bounds: Sequence[tuple[float, float]], names: Sequence[str] | None = None) -> dict:
    b = [(float(lo), float(hi)) for lo, hi in bounds]
    if not b or any(not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) for lo, hi in b):
        raise ValueError(f"bounds = {bounds!r}: must be (low, high) pairs, finite, low < high")
    names = list(names) if names is not None else [f"x{i + 1}" for i in range(len(b))]
    return {"num_vars": len(b), "names": names, "bounds": [list(x) for x in b]}


def _check_n(n: int) -> None:
    # Sobol' sequences balance only at powers of 2 (SALib warns otherwise)
    if not (isinstance(n, int) and n >= 4 and n & (n - 1) == 0):
        raise ValueError(f"samples = {n!r}: must be a power of 2, at least 4 (base samples N)")


def sample(bounds: Sequence[tuple[float, float]], n: int, seed: int = 0) -> np.ndarray:
    """Saltelli's sample of N = ``n`` base points (a power of 2) over the box ``bounds``
    (k (low, high) pairs): an array (n (k + 2), k), first order and total only."""
    _check_n(n)
    sampler, _ = require_salib()
    return sampler.sample(_problem(bounds), n, calc_second_order=False, seed=seed)


def indices(
    bounds: Sequence[tuple[float, float]], y: np.ndarray, seed: int = 0, resamples: int = 200
) -> dict[str, np.ndarray]:
    """First-order and total Sobol' indices of the outputs ``y`` (n (k + 2),) of
    :func:`sample`'s points, with their 95 % bootstrap half-widths: ``S1``, ``ST``,
    ``S1_conf``, ``ST_conf``, each (k,)."""
    _, analyze = require_salib()
    problem = _problem(bounds)
    y = np.asarray(y, dtype=float)
    k = problem["num_vars"]
    if y.ndim != 1 or y.size % (k + 2) or not np.all(np.isfinite(y)):
        raise ValueError(f"y: must be {k + 2} x N finite values (one per sample), got {y.shape}")
    r = analyze.analyze(
        problem, y, calc_second_order=False, num_resamples=resamples, conf_level=0.95,
        print_to_console=False, seed=seed,
    )  # fmt: skip
    return {key: np.asarray(r[key], dtype=float) for key in ("S1", "ST", "S1_conf", "ST_conf")}


def sobol(
    f: Callable[[np.ndarray], np.ndarray],
    bounds: Sequence[tuple[float, float]],
    n: int,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """The indices of ``f`` (points (m, k) -> values (m,)) over the box: :func:`sample`,
    ``f``, :func:`indices`."""
    x = sample(bounds, n, seed)
    return indices(bounds, np.asarray(f(x), dtype=float), seed)


# ------------------------------------------------------------------------- the study


@dataclass(frozen=True, kw_only=True)
class SensitivityConfig:
    """What the study runs (SI units)."""

    base: str = "paper"
    speed: float = 2.0  # m/s
    dt: float = 1e-3  # s
    design: Design = DEFAULT_DESIGN
    parameters: tuple[str, ...] = tuple(PARAMETERS)
    samples: int = 32  # base samples N, a power of 2: N (k + 2) runs
    seed: int = 0
    workers: int = field(default_factory=default_workers)
    scheduler: str | None = None
    out: str = "data/results/sensitivity.h5"
    overwrite: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {allowed}")

        check(math.isfinite(self.speed) and self.speed > 0.0, "speed", "> 0 m/s")
        check(math.isfinite(self.dt) and self.dt > 0.0, "dt", "> 0 s")
        check(
            len(self.parameters) >= 2 and all(p in PARAMETERS for p in self.parameters)
            and len(set(self.parameters)) == len(self.parameters),
            "parameters",
            f"at least 2, each once, among {list(PARAMETERS)}",
        )  # fmt: skip
        _check_n(self.samples)
        check(self.seed >= 0, "seed", ">= 0")
        check(self.workers >= 1, "workers", ">= 1")


@dataclass
class SensitivityResult:
    config: SensitivityConfig
    points: np.ndarray  # (m, k) in box units: -1 ... 1 of each parameter's half-width
    modes: list[tuple[float, float]]
    metrics: list[dict] = field(default_factory=list)
    indices: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    failed: int = 0
    wall: float = 0.0


def run(sc: SensitivityConfig) -> SensitivityResult:
    """Run the study, write ``sc.out`` and return the results; an existing ``sc.out`` is an
    error unless ``sc.overwrite`` (replaced when the study has finished)."""
    import os

    from studies import robust
    from studies.cli import check_new_output
    from studies.control import execute_cases
    from studies.sweep import make_executor

    require_salib()
    out_path = check_new_output(sc.out, sc.overwrite)
    t0 = _time.perf_counter()
    k = len(sc.parameters)
    points = sample([(-1.0, 1.0)] * k, sc.samples, sc.seed)
    rc = robust.RobustConfig(base=sc.base, speed=sc.speed, dt=sc.dt, confirm=(), two_dof=False,
                             parameters=sc.parameters, workers=1)  # fmt: skip
    modes = robust.design_modes(sc.base, sc.design, sc.speed, sc.dt, sc.parameters, {})
    ff = robust.nominal_drag(sc.base, "paper")
    cases = [robust._case(rc, sc.design, modes, tuple(p), ff_drag=ff) for p in points]
    res = SensitivityResult(config=sc, points=points, modes=modes)
    with make_executor(sc.workers, sc.scheduler) as pool:
        done = execute_cases(
            pool, dict(enumerate(cases)), desc="Sobol' sample", progress=sc.progress,
            drop=("time", "speed"),  # histories: not needed, 192 of them add up
        )  # fmt: skip
    res.metrics = [done[i] for i in range(len(cases))]
    res.failed = sum(1 for m in res.metrics if m.get("status") != "ok")
    if not res.failed:
        for name in OUTPUTS:
            y = np.array([m[name] for m in res.metrics])
            res.indices[name] = indices([(-1.0, 1.0)] * k, y, sc.seed)
    res.wall = _time.perf_counter() - t0
    tmp = out_path.with_name(out_path.name + ".tmp")
    try:
        _write(tmp, res)
        os.replace(tmp, out_path)
    finally:
        tmp.unlink(missing_ok=True)
    return res


def _ds(g, name, data, units, description, dims=()):
    from studies.results import write_array

    return write_array(g, name, data, units, description, dims)


def _write(path: Path, res: SensitivityResult) -> None:
    """Layout: docs/control.md ("Sensitivity")."""
    import h5py

    from studies.results import mark_conventions, provenance

    sc = res.config
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs.update(provenance())
        mark_conventions(f)
        f.attrs["study"] = "studies.sensitivity"
        cfg = dataclasses.asdict(sc)
        f.attrs["config"] = json.dumps(cfg)
        f.attrs["design"] = sc.design.label
        f.attrs["ramp_time"] = sc.design.ramp
        f.attrs["failed_runs"] = res.failed
        f.attrs["wall_time"] = res.wall
        f.attrs["estimator"] = "SALib sobol: Saltelli 2010 (S1), Jansen (ST), 95 % bootstrap"
        p = ("parameter",)
        _ds(f, "parameter", list(sc.parameters), "1", "uncertain parameter", p)
        hw = [PARAMETERS[n][0] for n in sc.parameters]
        _ds(f, "half_width", hw, "1", "relative half-width of the parameter's range", p)
        g = f.create_group("samples")
        dims = ("sample", "parameter")
        _ds(g, "sample", np.arange(len(res.points)), "1", "index of the run", ("sample",))
        what = "each parameter's offset in half-widths (-1 ... 1, uniform)"
        _ds(g, "point", res.points, "1", what, dims)
        ok = np.array([int(m.get("status") == "ok") for m in res.metrics], dtype=np.int8)
        _ds(g, "ok", ok, "1", "1: the run completed", ("sample",))
        for name, (units, what) in OUTPUTS.items():
            y = [m.get(name, np.nan) if m.get("status") == "ok" else np.nan for m in res.metrics]
            _ds(g, name, np.array(y, dtype=float), units, what, ("sample",))
        g = f.create_group("indices")
        _ds(g, "output", list(OUTPUTS), "1", "the output of the indices", ("output",))
        shape = (len(OUTPUTS), len(sc.parameters))
        for key, what in (
            ("S1", "first-order Sobol' index"),
            ("ST", "total Sobol' index"),
            ("S1_conf", "95 % bootstrap half-width of S1"),
            ("ST_conf", "95 % bootstrap half-width of ST"),
        ):
            A = np.full(shape, np.nan)
            for i, name in enumerate(OUTPUTS):
                if name in res.indices:
                    A[i] = res.indices[name][key]
            _ds(g, key, A, "1", what, ("output", "parameter"))


def tables(path: str | Path) -> str:
    import h5py

    with h5py.File(path, "r") as f:
        par = [x.decode() if isinstance(x, bytes) else str(x) for x in f["parameter"][()]]
        g = f["indices"]
        n = len(f["samples/sample"])
        lines = [
            f"Sobol' indices over the box, {f.attrs['design']}, ramp {f.attrs['ramp_time']:g} s,"
            f" {n} runs (+- 95 % bootstrap half-width)",
            "",
            f"{'output':<14} {'index':<5} " + " ".join(f"{p:>16}" for p in par),
        ]
        for i, out in enumerate(OUTPUTS):
            for key in ("S1", "ST"):
                cells = [
                    f"{g[key][i, j]:7.3f} +- {g[key + '_conf'][i, j]:5.3f}" for j in range(len(par))
                ]
                lines.append(f"{out:<14} {key:<5} " + " ".join(f"{c:>16}" for c in cells))
        if f.attrs["failed_runs"]:
            lines.append(f"{f.attrs['failed_runs']} runs failed: no indices")
    return "\n".join(lines)


def plot(path: str | Path, fig_dir: str | Path | None = None) -> list[Path]:
    """``sobol.png`` beside the file: S1 and ST of each output against the parameters."""
    import h5py

    from studies.figures import _pyplot, save_figure

    plt = _pyplot()
    path = Path(path)
    fig_dir = Path(fig_dir) if fig_dir is not None else path.parent
    with h5py.File(path, "r") as f:
        par = [x.decode() if isinstance(x, bytes) else str(x) for x in f["parameter"][()]]
        g = f["indices"]
        fig, axes = plt.subplots(1, len(OUTPUTS), figsize=(11, 3.6), sharey=True)
        x = np.arange(len(par))
        for i, (ax, out) in enumerate(zip(axes, OUTPUTS, strict=True)):
            for dx, key in ((-0.18, "S1"), (0.18, "ST")):
                ax.bar(x + dx, g[key][i], 0.34, yerr=g[key + "_conf"][i], capsize=2, label=key)
            ax.set_xticks(x, par, rotation=20)
            ax.set_title(out)
            ax.axhline(0.0, color="k", lw=0.6)
        axes[0].set_ylabel("Sobol' index")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{f.attrs['design']}, ramp {f.attrs['ramp_time']:g} s", fontsize=9)
    fig.tight_layout()
    return [save_figure(fig, fig_dir / "sobol.png")]


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit codes: 0 done, 1 a run or the study failed, 2 bad input (SALib
    missing too)."""
    from studies.cli import (
        EXIT_FAILED,
        USER_ERRORS,
        ArgumentParser,
        check_new_output,
        error,
        one_line,
        report_on_interrupt,
    )

    p = ArgumentParser(
        prog="python -m studies.sensitivity",
        description="Sobol' indices of ripple, tension and torque over the loop's uncertainty "
        "(docs/control.md, 'Sensitivity').",
    )
    p.add_argument("--samples", type=int, default=32, help="base samples N, a power of 2")
    p.add_argument("--seed", type=int, default=0, help="of the scrambled Sobol' sequence")
    p.add_workers(default_workers())
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--out", default="data/results/sensitivity.h5", help="HDF5 file")
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    try:
        sc = SensitivityConfig(
            samples=a.samples, seed=a.seed, workers=a.workers, scheduler=a.scheduler,
            out=a.out, overwrite=a.overwrite, progress=not a.quiet,
        )  # fmt: skip
        require_salib()
        check_new_output(sc.out, sc.overwrite)
    except (*USER_ERRORS, ImportError) as exc:
        msg = str(exc)
        if msg.startswith("samples = "):
            msg = "--" + msg
        return error(msg)
    report_on_interrupt(sc.out, run_by_run=False)
    from studies.sweep import SchedulerUnreachable

    try:
        res = run(sc)
    except SchedulerUnreachable as exc:
        return error(f"{one_line(exc)} (nothing was written; {sc.out} is as it was)")
    except Exception as exc:
        return error(f"{one_line(exc)} (nothing was written; {sc.out} is as it was)", EXIT_FAILED)
    print(tables(sc.out))
    figs = plot(sc.out)
    print(f"\nwrote {sc.out} and {', '.join(str(f) for f in figs)}")
    if res.failed:
        print(f"error: {res.failed} runs failed: no indices (see samples/ok)", file=sys.stderr)
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
