"""Reproduce the paper's validation case and case studies 1 and 2.

    python -m studies.paper                  # the 8-DOF model (as in the paper)
    python -m studies.paper --model fe       # the continuum model (64 elements per span)
    python -m studies.paper --model planar   # the planar cable (sag, transverse motion)
    python -m studies.paper --model fe,planar   # axial and planar side by side

Runs V = 1, 2, 3, 4 m/s at T0 = 3500 N (case 1; V = 2 is the validation case) and
T0 = 1500, 2500, 3500, 4500 N at V = 2 m/s (case 2); writes ``data/results/paper.h5``
(one group per run), a figure per case study, and prints every figure of BRIEF
section 5 beside ours with the relative difference.  The planar cable runs case 1 and
case 2 at 1500 and 3500 N (:data:`PLANAR_CASES`) and adds the sag of each span at rest,
the transverse amplitudes over the run and, beside the axial model's runs, the change in
tension and cruise-speed ripple (:func:`planar_table`, :func:`plot_planar`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fem import config as config_mod
from studies.cli import interruptible
from studies.figures import save_figure

__all__ = [
    "PAPER",
    "PLANAR_CASES",
    "PaperStudy",
    "run",
    "table",
    "planar_table",
    "plot",
    "plot_planar",
    "tension_deformation_fit",
    "main",
]

SPEEDS = (1.0, 2.0, 3.0, 4.0)
PRETENSIONS = (1500.0, 2500.0, 3500.0, 4500.0)
MODELS = ("paper", "fe", "planar")
# the planar cable's runs: case 1, and case 2 at the pretensions where sag differs most
PLANAR_CASES = tuple((V, 3500.0) for V in SPEEDS) + ((2.0, 1500.0),)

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
    base: str = "paper"
    model: str = "paper"  # "paper" (8-DOF), "fe" (continuum, axial) or "planar"
    elements_per_span: int = 64  # continuum mesh (converged: docs/validation.md)
    overrides: tuple[str, ...] = ()  # --set KEY=VALUE for every run (before the case's)
    out: str = "data/results/paper.h5"
    overwrite: bool = False  # replace an existing ``out`` (else it is an error)
    progress: bool = True

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model = {self.model!r}: must be 'paper', 'fe' or 'planar'")
        if isinstance(self.elements_per_span, bool) or self.elements_per_span < 2:
            raise ValueError(
                f"elements_per_span = {self.elements_per_span!r}: must be >= 2 (--elements)"
            )


def _name(V: float, T0: float) -> str:
    return f"V{V:g}_T{T0:g}"


def cases(model: str = "paper") -> list[tuple[float, float]]:
    """(V, T0) of every distinct run: case 1, then the rest of case 2 (the planar cable:
    :data:`PLANAR_CASES`)."""
    if model == "planar":
        return list(PLANAR_CASES)
    out = [(V, 3500.0) for V in SPEEDS]
    out += [(2.0, T0) for T0 in PRETENSIONS if T0 != 3500.0]
    return out


def deformation(summary: dict, cfg: config_mod.Config, key: str) -> float:
    """Elongation of span a including the pretension stretch, m.

    ``key`` is ``max_elongation_a`` or ``cruise_mean_elongation_a`` (beyond pretension).
    """
    L_a = cfg.tank.length - cfg.tank.vehicle_start
    return summary[key] + cfg.cable.pretension * L_a / cfg.cable.EA


# What the cases set after --set, and from where.
STUDY_KEYS = {
    "load.speed": "the paper's cases",
    "cable.pretension": "the paper's cases",
    "mesh.elements_per_span": "--elements",
    "system.model": "--model",
    "cable.kinematics": "--model planar",
    "output.every": "every step, for the figures",
    "output.fields": "the span channels",
}


def validate(study: PaperStudy) -> dict[tuple[float, float], config_mod.Config]:
    """Every case's config, the output file and the memory, checked before anything
    runs or is touched; the configs by (V, T0).

    Raises ``ValueError`` naming the key, ``FileExistsError`` if ``study.out`` exists
    and ``study.overwrite`` is not set, :class:`~studies.results.OutputPathError` or
    :class:`~studies.resources.MemoryEstimateError`.
    """
    from studies.cli import check_new_output, refuse_study_keys
    from studies.resources import check_memory

    refuse_study_keys(study.overrides, STUDY_KEYS, "studies.paper")
    cfgs = {}
    kind = (
        ['system.model="fe"', 'cable.kinematics="planar"']
        if study.model == "planar"
        else [f'system.model="{study.model}"']
    )
    for V, T0 in cases(study.model):
        cfgs[(V, T0)] = config_mod.load(
            study.base,
            [
                *kind,
                *study.overrides,
                f"load.speed={V}",
                f"cable.pretension={T0}",
                # the 8-DOF model has no mesh (a mesh key is an error there)
                *([f"mesh.elements_per_span={study.elements_per_span}"] * (study.model != "paper")),
                "output.every=1",
                'output.fields="spans"',
            ],
        )
    check_new_output(study.out, study.overwrite)
    check_memory(next(iter(cfgs.values())))
    return cfgs


def run(study: PaperStudy) -> dict[str, dict]:
    """Run every case; return by run name its summary, histories, config, ``status``
    (``complete``, or ``complete, audit failed: ...``: :func:`studies.run.judged_failed`)
    and ``warnings`` (one line each, naming the case).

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


def case_name(study: PaperStudy, V: float, T0: float) -> str:
    """A run in a message: ``continuum model, V=2 m/s, T0=1500 N, N=64`` (the 8-DOF
    model has no N)."""
    mesh = "" if study.model == "paper" else f", N={study.elements_per_span}"
    return f"{KINDS[study.model]}, V={V:g} m/s, T0={T0:g} N{mesh}"


KINDS = {"paper": "8-DOF model", "fe": "continuum model", "planar": "planar cable"}


def _run(study: PaperStudy, cfgs: dict, out: Path) -> dict[str, dict]:
    from studies.run import case_warnings
    from studies.run import run as run_one

    results = {}
    bar = None
    if study.progress:
        from studies.cli import progress_bar

        bar = progress_bar(total=len(cases(study.model)), desc=f"paper ({study.model})", unit="run")
    for V, T0 in cases(study.model):
        cfg = cfgs[(V, T0)]
        notes: list[str] = []
        with case_warnings(case_name(study, V, T0), notes):
            res = run_one(cfg, out, name=_name(V, T0), progress=study.progress)
        s = dict(res.summary)
        s["max_deformation"] = deformation(s, cfg, "max_elongation_a")
        s["cruise_mean_deformation"] = deformation(s, cfg, "cruise_mean_elongation_a")
        results[_name(V, T0)] = {
            "summary": s,
            "time": res.time,
            "data": res.data,
            "config": cfg,
            "status": res.status,  # "complete", or "complete, audit failed: ..."
            "warnings": notes,  # one line each, naming the case
        }
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return results


def _rows(results: dict) -> list[tuple[str, str, float, float]]:
    """(case, quantity, paper, ours) for every reported figure whose run is in ``results``."""
    rows = []
    val = results[_name(2.0, 3500.0)]["summary"]
    for k, p in PAPER["validation"].items():
        rows.append(("validation", k, p, val[k]))
    for k, vals in PAPER["case1"].items():
        for V, p in zip(SPEEDS, vals, strict=True):
            if _name(V, 3500.0) in results:
                rows.append((f"case 1, V = {V:g}", k, p, results[_name(V, 3500.0)]["summary"][k]))
    for k, vals in PAPER["case2"].items():
        for T0, p in zip(PRETENSIONS, vals, strict=True):
            if _name(2.0, T0) in results:
                rows.append((f"case 2, T0 = {T0:g}", k, p, results[_name(2.0, T0)]["summary"][k]))
    return rows


_SUSPECT = "\n*: the run ended but failed the energy audit (its status in the file)"


def _suspect(results: dict) -> set[str]:
    """The case labels of :func:`_rows` whose run failed a check of its results."""
    from studies.run import judged_failed

    bad = {n for n, r in results.items() if judged_failed(r.get("status", "complete"))}
    labels = set()
    if _name(2.0, 3500.0) in bad:
        labels.add("validation")
    labels |= {f"case 1, V = {V:g}" for V in SPEEDS if _name(V, 3500.0) in bad}
    labels |= {f"case 2, T0 = {T0:g}" for T0 in PRETENSIONS if _name(2.0, T0) in bad}
    return labels


def table(results: dict, fe: dict | None = None) -> str:
    """Paper vs ours; with ``fe`` (continuum results) three columns: paper, 8-DOF, FE.
    A figure whose run failed its energy audit is marked ``*``."""
    if fe is None:
        bad = _suspect(results)
        lines = [f"{'case':<18} {'quantity':<26} {'paper':>10} {'ours':>11} {'rel. diff':>9}"]
        for case, k, p, ours in _rows(results):
            star = " *" if case in bad else ""
            lines.append(
                f"{case:<18} {k:<26} {p:>10.5g} {ours:>11.6g} {(ours - p) / p:>+9.2%}{star}"
            )
        return "\n".join(lines + ([_SUSPECT] if bad else []))
    bad_a, bad_b = _suspect(results), _suspect(fe)
    lines = [
        f"{'case':<18} {'quantity':<26} {'paper':>9} {'8-DOF':>11} {'continuum':>11} "
        f"{'8-DOF/paper':>11} {'FE/paper':>9} {'8-DOF/FE':>9}"
    ]
    for (case, k, p, a), (_, _, _, b) in zip(_rows(results), _rows(fe), strict=True):
        which = [m for m, bad in (("8-DOF", bad_a), ("FE", bad_b)) if case in bad]
        star = f" * ({', '.join(which)})"
        lines.append(
            f"{case:<18} {k:<26} {p:>9.5g} {a:>11.6g} {b:>11.6g} "
            f"{(a - p) / p:>+11.2%} {(b - p) / p:>+9.2%} {(a - b) / b:>+9.3%}"
            f"{star if case in bad_a | bad_b else ''}"
        )
    return "\n".join(lines + ([_SUSPECT] if bad_a | bad_b else []))


def _time_panels(ax, titles) -> None:
    """Title, time axis and grid on each panel of a figure of histories; the legend on
    the first."""
    for a_, ttl in zip(ax.flat, titles, strict=True):
        a_.set_title(ttl, fontsize=10)
        a_.set_xlabel("t [s]")
        a_.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8)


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
            if name not in results:  # the planar cable runs a subset
                continue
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
        _time_panels(ax, titles)
        what = "Case study 1: target speed" if case == "case1" else "Case study 2: pretension"
        kind = KINDS[model]
        fig.suptitle(f"{what} ({kind})")
        paths.append(save_figure(fig, folder / f"paper_{case}_{model}.png"))
    return paths


def models_of(text: str) -> list[str]:
    """The models named by ``--model``: one of ``paper``, ``fe``, ``planar``, a
    comma-separated list of them (``fe,planar``: axial and planar side by side), or
    ``both`` (``paper,fe``)."""
    names = ["paper", "fe"] if text == "both" else [m.strip() for m in text.split(",")]
    for m in names:
        if m not in MODELS:
            raise ValueError(
                f"--model {text}: {m!r} is not a model; give paper, fe, planar, a "
                "comma-separated list of them, or both (= paper,fe)"
            )
    if len(set(names)) < len(names):
        raise ValueError(f"--model {text}: a model is named twice")
    return names


def outputs(model: str, out: str | None) -> dict[str, str]:
    """The HDF5 file of each model run by ``--model``: ``--out`` for one model; for
    several, ``--out`` for the first and ``<stem>_<model><suffix>`` beside it for the
    others (``both``: the 8-DOF model in ``--out``, the continuum in ``<stem>_fe``); the
    defaults are data/results/paper.h5, paper_fe.h5 and paper_planar.h5."""
    default = {
        "paper": "data/results/paper.h5",
        "fe": "data/results/paper_fe.h5",
        "planar": "data/results/paper_planar.h5",
    }
    names = models_of(model)
    if out is None:
        return {m: default[m] for m in names}
    p = Path(out)
    return {
        m: str(p) if i == 0 else str(p.with_name(f"{p.stem}_{m}{p.suffix or '.h5'}"))
        for i, m in enumerate(names)
    }


# per planar case: (summary key, label, unit); "ripple" is max - min of the cruise speed
PLANAR_QUANTITIES = (
    ("final_displacement", "final displacement", "m"),
    ("cruise_speed_mean", "cruise speed mean", "m/s"),
    ("cruise_speed_ripple", "cruise speed max - min", "m/s"),
    ("cruise_speed_ripple_detrended", "cruise speed max - min about its linear trend", "m/s"),
    ("max_tension_a", "max tension, span a", "N"),
    ("cruise_mean_tension_a", "cruise mean tension, span a", "N"),
    ("min_tension_b", "min tension, span b", "N"),
    ("max_tension_upper", "max tension, upper run", "N"),
    ("min_tension_upper", "min tension, upper run", "N"),
    ("peak_torque", "peak torque", "N m"),
)
PLANAR_ONLY = (
    ("sag_at_rest_upper", "upper-run sag at rest", "m"),
    ("sag_min_upper", "upper-run sag, least over the run", "m"),
    ("sag_max_upper", "upper-run sag, largest over the run", "m"),
    ("transverse_amplitude_upper", "upper run: largest change of w at mid-span", "m"),
    ("sag_at_rest_a", "span a sag at rest (- : bowed up)", "m"),
    ("transverse_amplitude_a", "span a: largest change of w at mid-span", "m"),
    ("transverse_max_b", "span b: largest |w|", "m"),
    ("angle_end_max_upper", "upper run: end angle at W2, largest magnitude", "rad"),
)


def _value(summary: dict, key: str, run: dict | None = None) -> float:
    if key == "cruise_speed_ripple":
        return summary["cruise_speed_max"] - summary["cruise_speed_min"]
    if key == "cruise_speed_ripple_detrended":
        return _detrended_ripple(run)
    if key.startswith("angle_end_max_"):
        span = key.removeprefix("angle_end_max_")
        return max(abs(summary[f"angle_end_min_{span}"]), abs(summary[f"angle_end_max_{span}"]))
    return summary[key]


def _detrended_ripple(run: dict) -> float:
    """Range of the cruise speed about its least-squares line, m/s: the ripple without the
    drift that a drag not in the feed-forward torque adds."""
    ld = run["config"].load
    t, v = run["time"], run["data"]["vehicle/velocity"]
    c = (t >= ld.ramp_time - 1e-9) & (t <= ld.ramp_time + ld.hold_time + 1e-9)
    r = v[c] - np.polyval(np.polyfit(t[c], v[c], 1), t[c])
    return float(r.max() - r.min())


def planar_table(planar: dict, axial: dict | None = None) -> str:
    """The planar runs: the sag and transverse figures, and, beside the axial model's runs
    of the same cases (``axial``), the figures both models have with the change."""
    lines = []
    for V, T0 in PLANAR_CASES:
        name = _name(V, T0)
        if name not in planar:
            continue
        sp = planar[name]["summary"]
        lines.append(f"\nV = {V:g} m/s, T0 = {T0:g} N")
        if axial is not None and name in axial:
            sa = axial[name]["summary"]
            lines.append(f"  {'quantity':<52} {'axial':>11} {'planar':>11} {'planar/axial':>12}")
            for k, label, unit in PLANAR_QUANTITIES:
                a_, b_ = _value(sa, k, axial[name]), _value(sp, k, planar[name])
                rel = f"{(b_ - a_) / abs(a_):+12.2%}" if a_ else f"{'':>12}"
                lines.append(f"  {label + ' [' + unit + ']':<52} {a_:>11.6g} {b_:>11.6g} {rel}")
        else:
            lines.append(f"  {'quantity':<52} {'planar':>11}")
            for k, label, unit in PLANAR_QUANTITIES:
                v_ = _value(sp, k, planar[name])
                lines.append(f"  {label + ' [' + unit + ']':<52} {v_:>11.6g}")
        for k, label, unit in PLANAR_ONLY:
            lines.append(f"  {label + ' [' + unit + ']':<52} {'':>11} {_value(sp, k):>11.6g}")
    return "\n".join(lines)


def plot_planar(planar: dict, folder: str | Path, axial: dict | None = None) -> Path:
    """The planar runs' sag and transverse motion, and (with ``axial``) the vehicle speed,
    span a's tension and the displacement against the axial model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(14, 7.5), constrained_layout=True)
    for V, T0 in PLANAR_CASES:
        name = _name(V, T0)
        if name not in planar:
            continue
        t, d = planar[name]["time"], planar[name]["data"]
        label = f"V = {V:g}, T0 = {T0:g}"
        ax[0, 0].plot(t, d["spans/upper/sag"], label=label)
        mid = d["spans/a/transverse_mid"]
        ax[0, 1].plot(t, (mid - mid[0]) * 1e3, label=label)
        mid = d["spans/upper/transverse_mid"]
        ax[0, 2].plot(t, (mid - mid[0]) * 1e3, label=label)
        if axial is not None and name in axial:
            ta, da = axial[name]["time"], axial[name]["data"]
            (ln,) = ax[1, 0].plot(t, d["vehicle/velocity"], lw=1.0, label=f"planar, {label}")
            ax[1, 0].plot(ta, da["vehicle/velocity"], ":", color=ln.get_color(), lw=1.0)
            ax[1, 1].plot(t, d["spans/a/tension_max"], lw=1.0, color=ln.get_color())
            ax[1, 1].plot(ta, da["spans/a/tension_max"], ":", lw=1.0, color=ln.get_color())
            ax[1, 2].plot(
                t, d["vehicle/position"] - np.interp(t, ta, da["vehicle/position"]), label=label
            )
    titles = (
        "upper-run sag [m]",
        "span a (vehicle-W1): w at mid-span - at rest [mm]",
        "upper run: w at mid-span - at rest [mm]",
        "vehicle speed [m/s] (dotted: axial model)",
        "max tension, span a [N] (dotted: axial model)",
        "vehicle displacement, planar - axial [m]",
    )
    _time_panels(ax, titles)
    if axial is not None:
        ax[1, 0].legend(fontsize=7)
    fig.suptitle("Planar cable: the paper's cases with sag, transverse motion and cable drag")
    return save_figure(fig, Path(folder) / "paper_planar.png")


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit codes: 0 done, 1 a run failed (the file keeps what was
    written), 2 bad input, 3 every run ended but one or more failed a check of its
    results (the energy audit): each named in a ``warning:`` line, the results written
    and marked ``*`` in the table."""
    import sys

    from studies.cli import (
        EXIT_FAILED,
        REFUSED,
        USER_ERRORS,
        ArgumentParser,
        error,
        file_note,
        one_line,
        report_on_interrupt,
    )
    from studies.run import EXIT_CHECKS_FAILED, judged_failed

    p = ArgumentParser(
        prog="python -m studies.paper",
        description="Reproduce the paper's validation and case studies.",
    )
    p.add_argument(
        "--model",
        default="paper",
        help="paper (8-DOF), fe (continuum, axial), planar (continuum, planar cable), a "
        "comma-separated list of them run side by side (fe,planar: axial and planar), or "
        "both (= paper,fe) (default %(default)s)",
    )
    p.add_argument(
        "--config",
        default="paper",
        help="base config (default %(default)s): a TOML file or a shipped config's name (paper, "
        "examples/tip_mass, ...; docs/config.md)",
    )
    p.add_argument(
        "--elements",
        type=int,
        default=64,
        help="elements per span (fe, planar; default %(default)s)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="HDF5 file (default data/results/paper.h5, paper_fe.h5 for fe, "
        "paper_planar.h5 for planar; with several models: this file for the first and "
        "<name>_<model>.h5 beside it for the others)",
    )
    p.add_overrides(
        "config override for every run (repeatable; the cases set speed, pretension "
        "and mesh after it)"
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace the output file(s) if they exist"
    )
    p.add_quiet()
    a = p.parse_args(argv)
    try:  # every model's input and output before any run
        outs = outputs(a.model, a.out)
        studies = {
            model: PaperStudy(
                base=a.config,
                model=model,
                elements_per_span=a.elements,
                overrides=tuple(config_mod.shared_overrides(model, list(outs), a.overrides)),
                out=out,
                overwrite=a.overwrite,
                progress=not a.quiet,
            )
            for model, out in outs.items()
        }
        if len(set(map(os.path.realpath, outs.values()))) < len(outs):
            raise ValueError(f"--out {a.out}: the models need different files")
        for study in studies.values():
            validate(study)
    except USER_ERRORS as exc:
        return error(exc)
    for study in studies.values():
        report_on_interrupt(study.out, run_by_run=True)
    all_results = {}
    # the planar comparison plots the axial runs: run the models in MODELS order
    for model, study in sorted(studies.items(), key=lambda kv: MODELS.index(kv[0])):
        try:
            all_results[model] = run(study)
        except REFUSED as exc:  # refused before the study started (a lock held)
            return error(exc)
        except Exception as exc:
            return error(f"{one_line(exc)} {file_note(study.out)}", EXIT_FAILED)
        figs = plot(all_results[model], Path(study.out).parent, model)
        if model == "planar":
            figs.append(
                plot_planar(all_results[model], Path(study.out).parent, all_results.get("fe"))
            )
        print(f"wrote {study.out} and {', '.join(str(f) for f in figs)}")
    if "paper" in all_results and "fe" in all_results:
        print(table(all_results["paper"], all_results["fe"]))
    else:
        for model in all_results:
            if model != "planar":
                print(table(all_results[model]))
    if "planar" in all_results:
        print(table(all_results["planar"]))
        print(planar_table(all_results["planar"], all_results.get("fe")))
    c, k, worst = tension_deformation_fit()
    print(
        f"\nThe paper's 16 (deformation, tension) pairs fit T = {c:.0f} N + {k:.0f} N/m * d "
        f"(largest residual {worst:.0f} N); EA / 80 m = {1.362e6 / 80:.0f} N/m."
    )
    runs = [r for results in all_results.values() for r in results.values()]
    for r in runs:
        for w in r["warnings"]:
            print(f"warning: {w}", file=sys.stderr)
    return EXIT_CHECKS_FAILED if any(judged_failed(r["status"]) for r in runs) else 0


if __name__ == "__main__":
    raise SystemExit(main())
