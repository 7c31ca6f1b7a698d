"""Reproduce the paper's validation case and case studies 1 and 2.

    python -m studies.paper                  # the 8-DOF model (as in the paper)
    python -m studies.paper --model fe       # the continuum model (64 elements per span)

Runs V = 1, 2, 3, 4 m/s at T0 = 3500 N (case 1; V = 2 is the validation case) and
T0 = 1500, 2500, 3500, 4500 N at V = 2 m/s (case 2); writes ``data/results/paper.h5``
(one group per run), a figure per case study, and prints every figure of BRIEF
section 5 beside ours with the relative difference.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fem import config as config_mod

__all__ = ["PAPER", "PaperStudy", "run", "table", "plot", "tension_deformation_fit", "main"]

SPEEDS = (1.0, 2.0, 3.0, 4.0)
PRETENSIONS = (1500.0, 2500.0, 3500.0, 4500.0)

# The paper's reported figures (BRIEF section 5): case 1 per V, case 2 per T0.
PAPER = {
    "validation": {
        "final_displacement": 8.005,
        "cruise_speed_mean": 2.0235,
        "cruise_acceleration_mean": 0.0155,
        "cruise_mean_tension_a": 5001.0,
    },
    "case1": {
        "peak_torque": (504.0, 1026.0, 1538.0, 2078.0),
        "final_displacement": (3.973, 8.005, 11.889, 15.88),
        "cruise_speed_min": (0.991, 1.996, 2.96, 3.952),
        "cruise_speed_max": (1.01, 2.051, 3.06, 4.126),
        "max_tension_a": (6341.0, 7362.0, 8377.0, 9424.0),
        "max_deformation": (0.284, 0.344, 0.404, 0.465),
        "cruise_mean_tension_a": (4698.0, 5001.0, 5304.0, 5596.0),
        "cruise_mean_deformation": (0.188, 0.206, 0.224, 0.241),
    },
    "case2": {
        "final_displacement": (8.01, 8.008, 8.005, 8.003),
        "cruise_speed_min": (1.989, 1.994, 1.996, 1.997),
        "cruise_speed_max": (2.056, 2.057, 2.051, 2.053),
        "max_tension_a": (4722.0, 6040.0, 7362.0, 8686.0),
        "max_deformation": (0.189, 0.267, 0.344, 0.422),
        "cruise_mean_tension_a": (2991.0, 4002.0, 5000.0, 5999.0),
        "cruise_mean_deformation": (0.088, 0.147, 0.206, 0.264),
    },
}


@dataclass(frozen=True, kw_only=True)
class PaperStudy:
    base: str = "data/paper.toml"
    model: str = "paper"  # "paper" (8-DOF) or "fe"
    elements_per_span: int = 64  # continuum mesh (converged: docs/validation.md)
    out: str = "data/results/paper.h5"
    overwrite: bool = False  # replace an existing ``out`` (else it is an error)
    progress: bool = True

    def __post_init__(self) -> None:
        if self.model not in ("paper", "fe"):
            raise ValueError(f"model = {self.model!r}: must be 'paper' or 'fe'")
        if isinstance(self.elements_per_span, bool) or self.elements_per_span < 2:
            raise ValueError(
                f"elements_per_span = {self.elements_per_span!r}: must be >= 2 (--elements)"
            )


def _name(V: float, T0: float) -> str:
    return f"V{V:g}_T{T0:g}"


def cases() -> list[tuple[float, float]]:
    """(V, T0) of every distinct run: case 1, then the rest of case 2."""
    out = [(V, 3500.0) for V in SPEEDS]
    out += [(2.0, T0) for T0 in PRETENSIONS if T0 != 3500.0]
    return out


def deformation(summary: dict, cfg: config_mod.Config, key: str) -> float:
    """Elongation of span a including the pretension stretch, m.

    ``key`` is ``max_elongation_a`` or ``cruise_mean_elongation_a`` (beyond pretension).
    """
    L_a = cfg.tank.length - cfg.tank.vehicle_start
    return summary[key] + cfg.cable.pretension * L_a / cfg.cable.EA


def validate(study: PaperStudy) -> dict[tuple[float, float], config_mod.Config]:
    """Every case's config, the output file and the memory, checked before anything
    runs or is touched; the configs by (V, T0).

    Raises ``ValueError`` naming the key, ``FileExistsError`` if ``study.out`` exists
    and ``study.overwrite`` is not set, :class:`~studies.results.OutputPathError` or
    :class:`~studies.resources.MemoryEstimateError`.
    """
    from studies.cli import check_new_output
    from studies.resources import check_memory

    cfgs = {}
    for V, T0 in cases():
        cfgs[(V, T0)] = config_mod.load(
            study.base,
            [
                f'system.model="{study.model}"',
                f"load.speed={V}",
                f"cable.pretension={T0}",
                f"mesh.elements_per_span={study.elements_per_span}",
                "output.every=1",
                'output.fields="spans"',
            ],
        )
    check_new_output(study.out, study.overwrite)
    check_memory(next(iter(cfgs.values())))
    return cfgs


def run(study: PaperStudy) -> dict[str, dict]:
    """Run every case; return summaries by run name (plus the configs).

    The whole input is validated first (:func:`validate`); an existing ``study.out``
    is replaced (with ``study.overwrite``) only when the first run starts, and the file
    is locked for the whole study.
    """
    from studies import filelock

    cfgs = validate(study)
    out = Path(study.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with filelock.acquire(out):
        if out.exists():
            out.unlink()
        return _run(study, cfgs, out)


def _run(study: PaperStudy, cfgs: dict, out: Path) -> dict[str, dict]:
    from studies.run import run as run_one

    results = {}
    bar = None
    if study.progress:
        from tqdm import tqdm

        bar = tqdm(total=len(cases()), desc=f"paper ({study.model})", unit="run", disable=None)
    for V, T0 in cases():
        cfg = cfgs[(V, T0)]
        res = run_one(cfg, out, name=_name(V, T0), progress=study.progress)
        s = dict(res.summary)
        s["max_deformation"] = deformation(s, cfg, "max_elongation_a")
        s["cruise_mean_deformation"] = deformation(s, cfg, "cruise_mean_elongation_a")
        results[_name(V, T0)] = {"summary": s, "time": res.time, "data": res.data}
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return results


def _rows(results: dict) -> list[tuple[str, str, float, float]]:
    rows = []
    val = results[_name(2.0, 3500.0)]["summary"]
    for k, p in PAPER["validation"].items():
        rows.append(("validation", k, p, val[k]))
    for k, vals in PAPER["case1"].items():
        for V, p in zip(SPEEDS, vals, strict=True):
            rows.append((f"case 1, V = {V:g}", k, p, results[_name(V, 3500.0)]["summary"][k]))
    for k, vals in PAPER["case2"].items():
        for T0, p in zip(PRETENSIONS, vals, strict=True):
            rows.append((f"case 2, T0 = {T0:g}", k, p, results[_name(2.0, T0)]["summary"][k]))
    return rows


def table(results: dict, fe: dict | None = None) -> str:
    """Paper vs ours; with ``fe`` (continuum results) three columns: paper, 8-DOF, FE."""
    if fe is None:
        lines = [f"{'case':<18} {'quantity':<26} {'paper':>10} {'ours':>11} {'rel. diff':>9}"]
        for case, k, p, ours in _rows(results):
            lines.append(f"{case:<18} {k:<26} {p:>10.5g} {ours:>11.6g} {(ours - p) / p:>+9.2%}")
        return "\n".join(lines)
    lines = [
        f"{'case':<18} {'quantity':<26} {'paper':>9} {'8-DOF':>11} {'continuum':>11} "
        f"{'8-DOF/paper':>11} {'FE/paper':>9} {'8-DOF/FE':>9}"
    ]
    for (case, k, p, a), (_, _, _, b) in zip(_rows(results), _rows(fe), strict=True):
        lines.append(
            f"{case:<18} {k:<26} {p:>9.5g} {a:>11.6g} {b:>11.6g} "
            f"{(a - p) / p:>+11.2%} {(b - p) / p:>+9.2%} {(a - b) / b:>+9.3%}"
        )
    return "\n".join(lines)


def tension_deformation_fit() -> tuple[float, float, float]:
    """Least-squares line through the paper's 16 (deformation, tension) pairs.

    Returns (intercept N, slope N/m, largest residual N).  The slope comes out as
    EA / 80 m: the paper's deformation is a tension change spread over the whole loop.
    """
    d, T = [], []
    for case in ("case1", "case2"):
        c = PAPER[case]
        d += list(c["max_deformation"]) + list(c["cruise_mean_deformation"])
        T += list(c["max_tension_a"]) + list(c["cruise_mean_tension_a"])
    d, T = np.array(d), np.array(T)
    slope, intercept = np.polyfit(d, T, 1)
    return float(intercept), float(slope), float(np.abs(T - (intercept + slope * d)).max())


def plot(results: dict, folder: str | Path, model: str) -> list[Path]:
    """Figures in the manner of the paper's Figures 6 and 7: one panel set per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    paths = []
    for case, runs, labels in (
        ("case1", [_name(V, 3500.0) for V in SPEEDS], [f"V = {V:g} m/s" for V in SPEEDS]),
        ("case2", [_name(2.0, T) for T in PRETENSIONS], [f"T0 = {T:g} N" for T in PRETENSIONS]),
    ):
        fig, ax = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
        for name, label in zip(runs, labels, strict=True):
            r = results[name]
            t, d = r["time"], r["data"]
            ax[0, 0].plot(t, d["vehicle/position"], label=label)
            ax[0, 1].plot(t, d["vehicle/velocity"], label=label)
            ax[0, 2].plot(t, d["vehicle/acceleration"], label=label)
            ax[1, 0].plot(t, d["spans/a/tension_max"], label=label)
            ax[1, 1].plot(t, d["spans/a/elongation"] * 1e3, label=label)
            ax[1, 2].plot(t, d["W1/torque"], label=label)
        titles = (
            "vehicle displacement [m]",
            "vehicle speed [m/s]",
            "vehicle acceleration [m/s^2]",
            "tension, span a (vehicle-W1) [N]",
            "elongation of span a beyond pretension [mm]",
            "torque on W1 [N m]",
        )
        for a_, ttl in zip(ax.flat, titles, strict=True):
            a_.set_title(ttl, fontsize=10)
            a_.set_xlabel("t [s]")
            a_.grid(alpha=0.3)
        ax[0, 0].legend(fontsize=8)
        what = "Case study 1: target speed" if case == "case1" else "Case study 2: pretension"
        fig.suptitle(f"{what} ({'8-DOF model' if model == 'paper' else 'continuum model'})")
        p = folder / f"paper_{case}_{model}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def outputs(model: str, out: str | None) -> dict[str, str]:
    """The HDF5 file of each model run by ``--model``: ``--out`` for one model; for
    ``both``, ``--out`` for the 8-DOF model and ``<stem>_fe<suffix>`` beside it for the
    continuum model (the defaults: data/results/paper.h5 and paper_fe.h5)."""
    default = {"paper": "data/results/paper.h5", "fe": "data/results/paper_fe.h5"}
    if model != "both":
        return {model: out or default[model]}
    if out is None:
        return dict(default)
    p = Path(out)
    return {"paper": str(p), "fe": str(p.with_name(f"{p.stem}_fe{p.suffix or '.h5'}"))}


def main(argv: Sequence[str] | None = None) -> int:
    from studies.cli import (
        EXIT_FAILED,
        REFUSED,
        USER_ERRORS,
        ArgumentParser,
        error,
        file_note,
        one_line,
    )

    p = ArgumentParser(
        prog="python -m studies.paper",
        description="Reproduce the paper's validation and case studies.",
    )
    p.add_argument(
        "--model",
        choices=("paper", "fe", "both"),
        default="paper",
        help="8-DOF paper model, continuum model, or both side by side (default %(default)s)",
    )
    p.add_argument("--config", default="data/paper.toml")
    p.add_argument("--elements", type=int, default=64, help="elements per span (fe)")
    p.add_argument(
        "--out",
        default=None,
        help="HDF5 file (default data/results/paper.h5, paper_fe.h5 for fe; with --model "
        "both: this file for the 8-DOF model and <name>_fe.h5 beside it for the continuum)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace the output file(s) if they exist"
    )
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    outs = outputs(a.model, a.out)
    try:  # every model's input and output before any run
        studies = {
            model: PaperStudy(
                base=a.config,
                model=model,
                elements_per_span=a.elements,
                out=out,
                overwrite=a.overwrite,
                progress=not a.quiet,
            )
            for model, out in outs.items()
        }
        if len(set(map(os.path.realpath, outs.values()))) < len(outs):
            raise ValueError(f"--out {a.out}: the two models need two different files")
        for study in studies.values():
            validate(study)
    except USER_ERRORS as exc:
        return error(exc)
    all_results = {}
    for model, study in studies.items():
        try:
            all_results[model] = run(study)
        except REFUSED as exc:  # refused before the study started (a lock held)
            return error(exc)
        except Exception as exc:
            return error(f"{one_line(exc)} {file_note(study.out)}", EXIT_FAILED)
        figs = plot(all_results[model], Path(study.out).parent, model)
        print(f"wrote {study.out} and {', '.join(str(f) for f in figs)}")
    if a.model == "both":
        print(table(all_results["paper"], all_results["fe"]))
    else:
        print(table(all_results[a.model]))
    c, k, worst = tension_deformation_fit()
    print(
        f"\nThe paper's 16 (deformation, tension) pairs fit T = {c:.0f} N + {k:.0f} N/m * d "
        f"(largest residual {worst:.0f} N); EA / 80 m = {1.362e6 / 80:.0f} N/m."
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
