"""Operating envelope of the towing loop: slack margin, capstan (slip) margin, ripple.

    python -m studies.envelope                 # V = 0.5 ... 4 m/s x T0 = 500 ... 5000 N
    python -m studies.envelope --quick         # a 4 x 4 grid
    python -m studies.envelope --sensitivity   # also the tornado chart of unknown parameters
    python -m studies.envelope --planar        # the planar cable: margins with sag included
    python -m studies.envelope --dynamic       # slip judged from runs with friction at W1

For each (V, T0) the continuum model with a tension-only cable runs the speed
profile and reports

* the minimum tension anywhere in the loop over the run (slack margin; 0 = slack);
* the capstan ratio at the towing wheel, tight side over slack side: span a's tension
  at W1 over the upper span's tension at W1 (and its inverse while braking), against
  the no-slip limit ``exp(mu theta)`` (mu = 0.6 as in the paper's ADAMS contact model,
  theta = pi; both options);
* the cruise speed ripple (max - min over the cruise phase).

A table gives, for each speed, the least pretension of the grid with neither slack
nor slip.  ``--planar`` runs the planar cable (sag, transverse motion, the cable's drag in
water): its end tensions are those at the tangent points, so the margins include the
sag, and the upper run's largest sag over the run is added (``sag_max_upper``).
``--sensitivity`` varies the parameters the paper does not give
(tensioner stiffness and damping, Kelvin-Voigt retardation time, start position)
by a factor each way and charts the change of the main results.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem import config as config_mod
from studies.cli import default_workers, interruptible
from studies.figures import save_figure

__all__ = ["EnvelopeConfig", "case_metrics", "run", "least_pretension", "sensitivity", "main"]


@dataclass(frozen=True, kw_only=True)
class EnvelopeConfig:
    base: str = "paper"
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)  # m/s
    pretensions: tuple[float, ...] = tuple(float(x) for x in range(500, 5001, 500))  # N
    friction: float = 0.6  # wheel-cable friction coefficient
    wrap_angle: float = math.pi  # rad, wrap of the cable on the towing wheel
    elements_per_span: int = 16
    planar: bool = False  # the planar cable (cable.kinematics = "planar")
    # the cases run with friction at W1 (drive.friction = friction, issue 25): the no-slip
    # verdict is that the arc never slid, not the static capstan ratio
    dynamic: bool = False
    overrides: tuple[str, ...] = ()
    workers: int = field(default_factory=default_workers)  # local processes: the CPUs
    scheduler: str | None = None  # Dask scheduler address; None: local processes
    out: str = "data/results/envelope.h5"
    overwrite: bool = False  # replace an existing ``out`` (else it is an error)
    progress: bool = True

    def __post_init__(self) -> None:
        for name in ("speeds", "pretensions"):
            vals = getattr(self, name)
            if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
                raise ValueError(f"{name} = {vals!r}: must be non-empty, finite and > 0")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"friction = {self.friction!r}: must be finite and > 0 (--friction)")
        if not 0 < self.wrap_angle <= 2 * math.pi:
            raise ValueError(
                f"wrap_angle = {self.wrap_angle!r}: must be in (0, 2 pi] rad (--wrap-angle)"
            )
        if self.dynamic and self.planar:
            raise ValueError(
                "dynamic = True: must be False with planar (the friction wheel is the axial "
                "model's; --dynamic with --planar)"
            )
        if self.dynamic and self.wrap_angle != math.pi:
            raise ValueError(
                f"wrap_angle = {self.wrap_angle!r}: must be pi with dynamic (the towing loop's "
                "wrap at W1; --wrap-angle with --dynamic)"
            )
        if isinstance(self.workers, bool) or self.workers < 1:
            raise ValueError(f"workers = {self.workers!r}: must be >= 1 (--workers)")
        if self.elements_per_span < 2:
            raise ValueError(
                f"elements_per_span = {self.elements_per_span!r}: must be >= 2 (--elements)"
            )
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise ValueError(
                "scheduler = '': must be an address such as tcp://host:8786 (--scheduler)"
            )

    @property
    def capstan_limit(self) -> float:
        return math.exp(self.friction * self.wrap_angle)

    @property
    def kind(self) -> tuple[str, ...]:
        if self.planar:
            return ('cable.kinematics="planar"',)
        return (f"drive.friction={self.friction!r}",) if self.dynamic else ()

    @property
    def metrics(self) -> tuple[str, ...]:
        return (
            METRICS
            + (PLANAR_METRICS if self.planar else ())
            + (DYNAMIC_METRICS if self.dynamic else ())
        )


def _case_config(ec: EnvelopeConfig, extra: Sequence[str]) -> config_mod.Config:
    return config_mod.load(
        ec.base,
        [
            'system.model="fe"',
            *ec.kind,
            "cable.slack=true",
            f"mesh.elements_per_span={ec.elements_per_span}",
            "output.every=1",
            'output.fields="spans"',
            *ec.overrides,
            *extra,
        ],
    )


def case_name(cfg: config_mod.Config) -> str:
    """A case in a message: ``V=2 m/s, T0=1500 N, N=16``."""
    return (
        f"V={cfg.load.speed:g} m/s, T0={cfg.cable.pretension:g} N, N={cfg.mesh.elements_per_span}"
    )


def case_metrics(cfg: config_mod.Config, name: str | None = None) -> dict[str, Any]:
    """Run one case and return its envelope metrics (pure function of the config), its
    run's ``status`` (``complete``, or ``complete, audit failed: ...``) and its
    ``warnings``, one line each naming the case (``name``, else :func:`case_name`)."""
    from studies.run import case_warnings
    from studies.run import run as run_one

    notes: list[str] = []
    with case_warnings(name or case_name(cfg), notes):
        res = run_one(cfg)
    d, s = res.data, res.summary
    spans = ("b", "a", "upper")
    t_min = min(float(d[f"spans/{n}/tension_min"].min()) for n in spans)
    tight, slack = d["spans/a/tension_end"], d["spans/upper/tension_start"]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(slack > 0, tight / slack, np.inf)
        inv = np.where(tight > 0, slack / tight, np.inf)
    return {
        "min_tension": t_min,
        "capstan_ratio": float(np.max(np.maximum(ratio, inv))),
        "ripple": s["cruise_speed_max"] - s["cruise_speed_min"],
        "max_tension_a": s["max_tension_a"],
        "final_displacement": s["final_displacement"],
        "slack_steps": float(sum(s[f"slack_steps_{n}"] for n in spans)),
        # the planar cable only (NaN for the axial)
        "sag_max_upper": float(s.get("sag_max_upper", float("nan"))),
        "touch_margin": _touch_margin(s, cfg),
        **_slip_metrics(d, res.time),
        "status": res.status,
        "warnings": tuple(notes),
    }


def _slip_metrics(d: dict, time: np.ndarray) -> dict[str, float]:
    """With friction at W1 (--dynamic): the fraction of the records in which the arc slid
    and the first time it did (NaN: never); NaN both without friction."""
    key = "W1/traction/sliding"
    if key not in d:
        return {"slip_fraction": float("nan"), "first_slip_time": float("nan")}
    sliding = np.asarray(d[key]) > 0.0
    first = float(time[int(np.argmax(sliding))]) if sliding.any() else float("nan")
    return {"slip_fraction": float(sliding.mean()), "first_slip_time": first}


def _touch_margin(summary: dict, cfg: config_mod.Config) -> float:
    """The planar towing loop's clearance between its runs, m: the gap less the upper
    run's largest sag and the lower run's rise (studies.run.runs_gap); <= 0: the runs
    would touch.  NaN for the axial cable."""
    from studies.run import runs_gap

    runs = runs_gap(summary, cfg)
    if runs is None:
        return float("nan")
    sag, rise, gap = runs
    return gap - sag - rise


def _worker(args: tuple[str, tuple[str, ...], str]) -> dict[str, Any]:
    base, sets, name = args
    return case_metrics(config_mod.load(base, list(sets)), name)


def _label(ec: EnvelopeConfig, key) -> str:
    """A job's key in a message: ``V=2 m/s, T0=1500 N, N=16``, or a sensitivity case."""
    N = f"N={ec.elements_per_span}"
    if isinstance(key, tuple) and all(isinstance(x, float) for x in key):
        return f"V={key[0]:g} m/s, T0={key[1]:g} N, {N}"
    if key == "baseline":
        return f"sensitivity baseline, {N}"
    return f"sensitivity {key[0]} {key[1]}, {N}"


def _payload(ec: EnvelopeConfig, jobs: dict) -> dict:
    """Every case's (base, overrides), each config validated (and its memory checked)
    before any case starts."""
    from studies.resources import check_memory

    payload = {}
    for key, extra in jobs.items():
        sets = (
            'system.model="fe"',
            *ec.kind,
            "cable.slack=true",
            f"mesh.elements_per_span={ec.elements_per_span}",
            "output.every=1",
            'output.fields="spans"',
            *ec.overrides,
            *extra,
        )
        cfg = config_mod.load(ec.base, list(sets))
        if ec.scheduler is None:
            check_memory(cfg, parallel=ec.workers, what=f"case {key}")
        payload[key] = (ec.base, sets, _label(ec, key))
    return payload


def _map(ec: EnvelopeConfig, jobs: dict, desc: str, failures: dict | None = None) -> dict:
    """Run ``jobs`` (key -> override list) on local processes or a Dask cluster;
    key -> metrics, or None for a case that failed (its error then in ``failures``)."""
    out = {}
    payload = _payload(ec, jobs)
    bar = None
    if ec.progress:
        from studies.cli import progress_bar

        bar = progress_bar(total=len(jobs), desc=desc, unit="run")
    from studies.sweep import make_executor

    # local processes (spawned) or a Dask cluster: the same submit/as_completed protocol
    try:
        with make_executor(ec.workers, ec.scheduler) as pool:
            futs = {pool.submit(_worker, p): k for k, p in payload.items()}
            for f in pool.as_completed(list(futs)):
                k = futs[f]
                try:
                    out[k] = f.result()
                    for w in out[k]["warnings"]:  # from the worker, naming the case
                        print(f"warning: {w}", file=sys.stderr)
                except Exception as exc:  # a failed case is reported, the others go on
                    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    msg = f"{type(exc).__name__}: {text}"
                    print(f"case {k}: failed: {msg}", file=sys.stderr)
                    out[k] = None
                    if failures is not None:
                        failures[k] = msg
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return out


METRICS = (
    "min_tension",
    "capstan_ratio",
    "ripple",
    "max_tension_a",
    "final_displacement",
    "slack_steps",
)
PLANAR_METRICS = ("sag_max_upper", "touch_margin")
DYNAMIC_METRICS = ("slip_fraction", "first_slip_time")


# The grid's two axes, named by the config keys they set (as a sweep names its axes): the
# file's dimensions and coordinates, the table's and the figure's labels.
SPEED, PRETENSION = AXES = ("load.speed", "cable.pretension")


def _jobs(ec: EnvelopeConfig) -> dict:
    return {
        (V, T0): (f"{SPEED}={V}", f"{PRETENSION}={T0}") for V in ec.speeds for T0 in ec.pretensions
    }


def validate(ec: EnvelopeConfig) -> None:
    """Every case's config, the memory and the output file, before anything runs.

    Raises ``ValueError`` naming the case and key, ``FileExistsError`` if ``ec.out``
    exists and ``ec.overwrite`` is not set, or
    :class:`~studies.results.OutputPathError`.
    """
    from studies.cli import check_new_output
    from studies.summary import check_cruise

    _payload(ec, _jobs(ec))
    check_cruise(_case_config(ec, []), "studies.envelope")
    check_new_output(ec.out, ec.overwrite)


def run(ec: EnvelopeConfig) -> dict[str, np.ndarray]:
    """The grid: arrays (n_speeds, n_pretensions) per metric, NaN where a case failed;
    ``failed`` (bool) marks those cases and ``status`` (str) gives each case's error, or
    the run's status (``complete``, or ``complete, audit failed: ...``);
    ``failed_checks`` (bool) marks the cases that ran to the end but whose results failed a
    check (:func:`studies.run.judged_failed`): their metrics are kept, but suspect.

    ``ec.out`` is written when every case has run (under a temporary name, then
    renamed: an envelope that fails part-way leaves the earlier file as it was).
    """
    from studies.run import judged_failed

    validate(ec)
    failures: dict = {}
    res = _map(ec, _jobs(ec), "envelope", failures)
    shape = (len(ec.speeds), len(ec.pretensions))
    grid = {m: np.full(shape, np.nan) for m in ec.metrics}
    grid["failed"] = np.zeros(shape, dtype=bool)
    grid["failed_checks"] = np.zeros(shape, dtype=bool)
    grid["status"] = np.full(shape, "complete", dtype=object)
    for i, V in enumerate(ec.speeds):
        for j, T0 in enumerate(ec.pretensions):
            r = res[(V, T0)]
            if r is not None:
                for m in ec.metrics:
                    grid[m][i, j] = r[m]
                grid["status"][i, j] = r["status"]
                grid["failed_checks"][i, j] = judged_failed(r["status"])
            else:
                grid["failed"][i, j] = True
                grid["status"][i, j] = f"failed: {failures.get((V, T0), 'unknown error')}"
    _write(ec, grid)
    return grid


def _write(ec: EnvelopeConfig, grid: dict[str, np.ndarray]) -> None:
    path = Path(ec.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    units = {
        "min_tension": "N",
        "capstan_ratio": "1",
        "ripple": "m/s",
        "max_tension_a": "N",
        "final_displacement": "m",
        "slack_steps": "1",
        "sag_max_upper": "m",
        "touch_margin": "m",
        "slip_fraction": "1",
        "first_slip_time": "s",
    }
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_file(tmp, ec, grid, units)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _write_file(path: Path, ec: EnvelopeConfig, grid: dict, units: dict) -> None:
    """Group ``envelope``: arrays over (``load.speed``, ``cable.pretension``), two dimension
    scales with the grid's values, named by the config keys (docs/hdf5.md)."""
    import h5py

    from studies.results import mark_conventions, provenance, write_array

    dims = AXES
    axes = ", ".join(AXES)
    with h5py.File(path, "w") as f:
        g = f.create_group("envelope")
        g.attrs.update(provenance())
        mark_conventions(f)
        g.attrs["capstan_limit"] = ec.capstan_limit
        g.attrs["friction"], g.attrs["wrap_angle"] = ec.friction, ec.wrap_angle
        g.attrs["config"] = config_mod.to_toml(_case_config(ec, []))
        write_array(
            g, SPEED, np.array(ec.speeds), "m/s", f"target speed V (config key {SPEED})",
            (SPEED,),
        )  # fmt: skip
        write_array(
            g, PRETENSION, np.array(ec.pretensions), "N",
            f"pretension T0 (config key {PRETENSION})", (PRETENSION,),
        )  # fmt: skip
        g.attrs["failed"] = int(grid["failed"].sum())
        g.attrs["failed_checks"] = int(grid["failed_checks"].sum())
        g.attrs["complete"] = not grid["failed"].any()
        g.attrs["kinematics"] = "planar" if ec.planar else "axial"
        g.attrs["dynamic"] = int(ec.dynamic)  # the slip margin from runs with friction
        for m in ec.metrics:
            ds = write_array(
                g, m, grid[m], units[m], f"{m} per case; NaN where the case failed (see 'failed')",
                dims,
            )  # fmt: skip
            ds.attrs["axes"] = axes
        ds = write_array(
            g, "failed", grid["failed"], "1", "True where the case failed (its metrics are NaN)",
            dims,
        )  # fmt: skip
        ds.attrs["axes"] = axes
        ds = write_array(
            g, "failed_checks", grid["failed_checks"], "1",
            "True where the case ran to its end but its results failed a check (the energy "
            "audit): metrics kept, but suspect; see 'status'", dims,
        )  # fmt: skip
        ds.attrs["axes"] = axes
        ds = write_array(g, "status", grid["status"], "1", "the case's status", dims)
        ds.attrs["axes"] = axes


def least_pretension(ec: EnvelopeConfig, grid: dict[str, np.ndarray]) -> list[tuple]:
    """Per speed: least grid pretension with no slack, with no slip, and with neither."""
    rows = []
    T = np.array(ec.pretensions)
    for i, V in enumerate(ec.speeds):
        no_slack = grid["min_tension"][i] > 0.0
        if ec.dynamic:  # the runs with friction: the arc never slid
            no_slip = grid["slip_fraction"][i] == 0.0
        else:
            no_slip = grid["capstan_ratio"][i] <= ec.capstan_limit
        both = no_slack & no_slip
        first = [float(T[m][0]) if m.any() else float("nan") for m in (no_slack, no_slip, both)]
        rows.append((V, *first))
    return rows


TOUCH_GID = "runs_touch"  # the artists marking where the planar runs would touch


def _mark_touch(a_, T: np.ndarray, V: np.ndarray, margin: np.ndarray) -> None:
    """Wash out and hatch the cases where the planar runs would touch (clearance <= 0):
    the region when the grid can be contoured, else the cases as points."""
    touch = np.isfinite(margin) & (margin <= 0.0)
    if not touch.any():
        return
    if min(margin.shape) >= 2 and np.isfinite(margin).sum() >= 4:
        cs = a_.contourf(
            T, V, margin, levels=[-np.inf, 0.0], colors=[(1.0, 1.0, 1.0, 0.45)],
            hatches=["xx"],
        )  # fmt: skip
        cs.set_edgecolor("0.15")
        cs.set_gid(TOUCH_GID)
        a_.contour(T, V, margin, levels=[0.0], colors="k", linewidths=1.2, linestyles="--")
    else:
        a_.plot(T[touch], V[touch], "s", mfc="none", mec="k", ms=10, mew=1.5, gid=TOUCH_GID)


def plot(ec: EnvelopeConfig, grid: dict[str, np.ndarray], path: str | Path) -> Path:
    """The envelope's panels over (pretension, speed): minimum tension, capstan ratio,
    cruise ripple; with the planar cable also the clearance between the runs, and on every
    panel the cases where the runs would touch hatched (white, ``gid`` :data:`TOUCH_GID`):
    no contact is modelled, so those cases' figures are not the rig's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    T, V = np.meshgrid(np.array(ec.pretensions), np.array(ec.speeds))
    margin = grid.get("touch_margin") if ec.planar else None
    panels = [
        ("min_tension", "minimum tension over the run [N] (red: 1 N)", [1.0]),
        (
            "capstan_ratio",
            f"capstan ratio at W1 (no slip <= {ec.capstan_limit:.2f})",
            [ec.capstan_limit],
        ),
        ("ripple", "cruise speed ripple [m/s]", None),
    ]
    if margin is not None:
        panels.append(("touch_margin", "clearance between the runs [m] (red: 0, touch)", [0.0]))
    if len(panels) == 4:
        fig, ax = plt.subplots(2, 2, figsize=(11, 8.6), constrained_layout=True)
        ax = ax.ravel()
    else:
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    touching = margin is not None and bool((np.isfinite(margin) & (margin <= 0.0)).any())
    for a_, (m, title, lines) in zip(ax, panels, strict=True):
        z = np.log10(grid[m]) if m == "capstan_ratio" else grid[m]
        if m == "capstan_ratio":
            z = np.where(np.isfinite(z), z, np.nan)
            title += " (log10)"
        finite = np.isfinite(z)
        if finite.sum() >= 4 and np.nanmax(z) > np.nanmin(z):
            cs = a_.contourf(T, V, z, levels=14, cmap="viridis")
            fig.colorbar(cs, ax=a_)
            if lines:
                lv = [np.log10(x) for x in lines] if m == "capstan_ratio" else lines
                a_.contour(T, V, z, levels=lv, colors="r", linewidths=2)
        else:  # too few cases to contour: the values as points
            a_.scatter(T[finite], V[finite], c=z[finite], cmap="viridis")
        handles = []
        if touching:
            _mark_touch(a_, T, V, margin)
            handles.append(
                Patch(facecolor="0.9", edgecolor="0.15", hatch="xx", label="runs would touch")
            )
        failed = grid.get("failed")
        if failed is not None and failed.any():
            (h,) = a_.plot(T[failed], V[failed], "x", color="r", ms=11, mew=2.5)
            h.set_label("case failed")
            handles.append(h)
        checks = grid.get("failed_checks")
        if checks is not None and checks.any():
            (h,) = a_.plot(
                T[checks], V[checks], "o", mfc="none", mec="orange", ms=13, mew=2.5,
                label="audit failed (suspect)",
            )  # fmt: skip
            handles.append(h)
        if handles:
            a_.legend(handles=handles, fontsize=8, loc="best")
            a_.margins(0.06)
        a_.set_title(title, fontsize=10)
        a_.set_xlabel(f"pretension T0, {PRETENSION} [N]")
        a_.set_ylabel(f"target speed V, {SPEED} [m/s]")
    what = (
        f"Operating envelope ({'planar cable' if ec.planar else 'continuum model'}, "
        "tension-only cable); red: the limit"
    )
    if touching:
        n = int((np.isfinite(margin) & (margin <= 0.0)).sum())
        what += f"\nhatched: {n} case(s) where the runs would touch (no contact is modelled)"
    if failed is not None and failed.any():
        what += f"; x: {int(failed.sum())} failed case(s), no data"
    if checks is not None and checks.any():
        what += f"; o: {int(checks.sum())} case(s) failed the energy audit"
    fig.suptitle(what)
    return save_figure(fig, path)


SENSITIVITY = (
    (
        "towing_wheel.carriage_stiffness,guide_wheel.carriage_stiffness",
        1.0e4,
        "tensioner stiffness [N/m]",
    ),
    (
        "towing_wheel.carriage_damping,guide_wheel.carriage_damping",
        2.0e3,
        "tensioner damping [N s/m]",
    ),
    ("cable.retardation_time", 1.0e-3, "Kelvin-Voigt retardation time [s]"),
    ("tank.vehicle_start", 1.0, "start position s0 [m]"),
)


def sensitivity(ec: EnvelopeConfig, factor: float = 2.0) -> dict:
    """Change of the main results when each unknown parameter is divided/multiplied."""
    jobs = {"baseline": ()}
    for keys, base, _ in SENSITIVITY:
        for tag, f in (("low", 1.0 / factor), ("high", factor)):
            jobs[(keys, tag)] = tuple(f"{k}={base * f}" for k in keys.split(","))
    res = _map(ec, jobs, "sensitivity")
    return {"factor": factor, "results": res}


def plot_tornado(sens: dict, path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res, f = sens["results"], sens["factor"]
    base = res["baseline"]
    outs = (
        ("ripple", "cruise speed ripple"),
        ("max_tension_a", "max tension, span a"),
        ("min_tension", "min tension"),
    )
    fig, ax = plt.subplots(1, 3, figsize=(15, 3.8), constrained_layout=True)
    for a_, (m, title) in zip(ax, outs, strict=True):
        labels = []
        for i, (keys, _, label) in enumerate(SENSITIVITY):
            lo, hi = res[(keys, "low")], res[(keys, "high")]
            dl = 100 * (lo[m] / base[m] - 1) if lo else np.nan
            dh = 100 * (hi[m] / base[m] - 1) if hi else np.nan
            a_.barh(i, dl, color="C0", label=f"/ {f:g}" if i == 0 else None)
            a_.barh(i, dh, color="C3", label=f"x {f:g}" if i == 0 else None)
            labels.append(label)
        a_.set_yticks(range(len(labels)), labels, fontsize=8)
        a_.axvline(0, color="k", lw=0.8)
        a_.set_xlabel("change from baseline [%]")
        a_.set_title(title, fontsize=10)
    ax[0].legend(fontsize=8)
    fig.suptitle("Sensitivity to the parameters the paper does not give (V = 2 m/s, T0 = 3500 N)")
    return save_figure(fig, path)


def _cell(x: float, fmt: str, failed: bool, checks: bool = False) -> str:
    """A table cell: FAILED (no data), the value, or the value with ``*`` (its case
    failed a check of its results)."""
    width = len(fmt.format(0.0))
    if failed:
        return f"{'FAILED':>{width}}"
    if checks:
        return f"{fmt.format(x).strip()}*".rjust(width)
    return fmt.format(x)


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """Command line; 0 if every case ran, 1 if any failed (marked in the table, the
    figure and the file), 2 on bad input, 3 if every case ran but one or more failed a
    check of its results (the energy audit: ``*`` in the table, ``o`` in the figure,
    ``failed_checks`` in the file; 1 wins over 3)."""
    from studies.cli import (
        EXIT_FAILED,
        USER_ERRORS,
        ArgumentParser,
        error,
        report_on_interrupt,
    )
    from studies.run import EXIT_CHECKS_FAILED, judged_failed

    p = ArgumentParser(
        prog="python -m studies.envelope",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config",
        default="paper",
        help="base config (default %(default)s): a TOML file or a shipped config's name (paper, "
        "examples/tip_mass, ...; docs/config.md)",
    )
    p.add_argument("--quick", action="store_true", help="a 4 x 4 grid")
    p.add_argument("--sensitivity", action="store_true", help="also the tornado chart")
    p.add_argument(
        "--friction",
        type=float,
        default=0.6,
        metavar="MU",
        help="cable-wheel friction coefficient of the capstan margin (default 0.6; a wet "
        "rope 0.1-0.2)",
    )
    p.add_argument(
        "--wrap-angle",
        type=float,
        default=math.pi,
        metavar="RAD",
        help="the cable's wrap angle on the towing wheel, rad, in the capstan limit "
        "exp(mu theta) (default pi: half a turn)",
    )
    p.add_argument(
        "--dynamic",
        action="store_true",
        help="run the cases with friction at W1 (drive.friction = --friction): the slip margin "
        "from the dynamics, not the static capstan ratio (issue 25)",
    )
    p.add_argument(
        "--elements", type=int, default=16, help="elements per span (default %(default)s)"
    )
    p.add_argument(
        "--planar",
        action="store_true",
        help="the planar cable: slack and slip margins with sag included",
    )
    p.add_workers(default_workers())
    p.add_scheduler()
    p.add_overrides("config override for every case (repeatable)")
    p.add_argument(
        "--out",
        default=None,
        help="HDF5 file (default data/results/envelope.h5; envelope_planar.h5 with --planar)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_quiet()
    a = p.parse_args(argv)
    kw = {}
    if a.quick:
        kw = {"speeds": (1.0, 2.0, 3.0, 4.0), "pretensions": (500.0, 1500.0, 3000.0, 5000.0)}
    try:
        ec = EnvelopeConfig(
            base=a.config,
            friction=a.friction,
            wrap_angle=a.wrap_angle,
            elements_per_span=a.elements,
            planar=a.planar,
            dynamic=a.dynamic,
            workers=a.workers,
            scheduler=a.scheduler,
            overrides=tuple(a.overrides),
            out=a.out or f"data/results/envelope{'_planar' if a.planar else ''}.h5",
            overwrite=a.overwrite,
            progress=not a.quiet,
            **kw,
        )
        validate(ec)
        report_on_interrupt(ec.out, run_by_run=False)
        grid = run(ec)
    except (*USER_ERRORS, OSError) as exc:  # OSError: no scheduler at the address
        return error(exc)
    failed, checks = grid["failed"], grid["failed_checks"]
    print(
        f"{SPEED + ' [m/s]':>17} " + " ".join(f"{T:>8.0f}" for T in ec.pretensions)
        + f"   ({PRETENSION} [N])"
    )  # fmt: skip
    for m, fmt in (
        ("min_tension", "{:>8.0f}"),
        ("capstan_ratio", "{:>8.2f}"),
        ("ripple", "{:>8.4f}"),
        *((("sag_max_upper", "{:>8.3f}"),) if ec.planar else ()),
    ):
        print(f"\n{m}:")
        for i, V in enumerate(ec.speeds):
            cells = (
                _cell(x, fmt, f, c)
                for x, f, c in zip(grid[m][i], failed[i], checks[i], strict=True)
            )
            print(f"{V:>17.2f} " + " ".join(cells))
    if checks.any():
        print("\n*: the case ran to its end but failed the energy audit (status in the file)")
    print(
        f"\nleast pretension of the grid (capstan limit exp({ec.friction:g} * "
        f"{ec.wrap_angle:.3g}) = {ec.capstan_limit:.2f}):"
    )
    print(f"{SPEED + ' [m/s]':>17} {'no slack':>9} {'no slip':>9} {'neither':>9}")
    for i, (V, a1, a2, a3) in enumerate(least_pretension(ec, grid)):
        note = "   (a case of this speed failed)" if failed[i].any() else ""
        if checks[i].any():
            note += "   (a case of this speed failed the audit)"
        print(f"{V:>17.2f} {a1:>9.0f} {a2:>9.0f} {a3:>9.0f}{note}")
    figs = [plot(ec, grid, Path(ec.out).with_suffix(".png"))]
    n_failed, n_checks = int(failed.sum()), int(checks.sum())
    if a.sensitivity:
        sens = sensitivity(ec)
        res = sens["results"]
        base = res["baseline"]
        print(
            f"\nsensitivity (each parameter / and x {sens['factor']:g}; baseline V = 2 m/s, "
            "T0 = 3500 N):"
        )
        print(f"{'parameter':<36} {'ripple -/+ [%]':>16} {'max T_a -/+ [%]':>17}")

        def change(r: dict | None, m: str) -> str:
            if r is None or base is None:
                return "  FAILED"
            return f"{100 * (r[m] / base[m] - 1):>+8.2f}"

        for keys, _, label in SENSITIVITY:
            lo, hi = res[(keys, "low")], res[(keys, "high")]
            print(
                f"{label:<36} {change(lo, 'ripple')} {change(hi, 'ripple')}"
                f" {change(lo, 'max_tension_a')} {change(hi, 'max_tension_a')}"
            )
        n_failed += sum(r is None for r in res.values())
        n_checks += sum(r is not None and judged_failed(r["status"]) for r in res.values())
        if base is not None:
            figs.append(plot_tornado(sens, Path(ec.out).with_name("sensitivity.png")))
    print(f"\nwrote {ec.out} and {', '.join(str(f) for f in figs)}")
    if n_failed:
        also = f"; {n_checks} more failed the energy audit (*, o)" if n_checks else ""
        return error(
            f"{n_failed} case(s) failed (FAILED in the table, x in the figure, 'failed' in "
            f"{ec.out}; their errors above){also}",
            EXIT_FAILED,
        )
    if n_checks:
        print(
            f"warning: {n_checks} case(s) ran to the end but failed the energy audit (* in "
            f"the table, o in the figure, 'failed_checks' and 'status' in {ec.out}; each "
            "named above)",
            file=sys.stderr,
        )
        return EXIT_CHECKS_FAILED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
