"""What every study's figures share, and the figures of one run and of a sweep's index.

* :data:`LABELS` and :func:`label`: the one mapping from the code names of the drive
  strategies (``zv3``, ``pi_vehicle``) to what a legend shows ("ZV, 3 modes", "PI on
  vehicle speed");
* :func:`run_figure` / :func:`plot_run`: a run read back from its HDF5 file (vehicle or
  body speeds, span tensions and elongations, the planar spans' shapes);
* :func:`index_figure` / :func:`plot_index`: a sweep's ``sweep.h5``, its summary figures
  against the grid's axes.

Every figure is drawn from a file, never from a run in memory (house style: plots read
the HDF5 file, not the loop).
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from studies.results import RunData

__all__ = [
    "LABELS",
    "label",
    "save_figure",
    "run_figure",
    "run_figure_path",
    "plot_run",
    "INDEX_PANELS",
    "index_figure",
    "plot_index",
]

# code name of a drive strategy (studies.control.STRATEGIES) -> its name in a legend
LABELS = {
    "feedforward": "feed-forward",
    "pi_vehicle": "PI on vehicle speed",
    "pi_wheel": "PI on wheel speed",
    "zv": "ZV, 1 mode",
    "zvd": "ZVD, 1 mode",
    "ei": "EI, 1 mode",
    "zv3": "ZV, 3 modes",
    "zv3_limited": "ZV, 3 modes, torque-limited",
}


def label(name: str) -> str:
    """The legend text of a strategy's code name: ``"zv3"`` -> ``"ZV, 3 modes"``, and
    ``"zv3 @ 2.8 s"`` (the robust design, run at a longer ramp) -> ``"ZV, 3 modes, 2.8 s
    ramp"``; a name not in :data:`LABELS` is returned as it is."""
    base, _, ramp = name.partition(" @ ")
    text = LABELS.get(base, base)
    return f"{text}, {ramp} ramp" if ramp else text


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` as a PNG (110 dpi, the project's figures) and close it; returns the
    path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display is needed (or wanted) on a cluster
    import matplotlib.pyplot as plt

    return plt


# ------------------------------------------------------------------------------ one run

# times at which the planar spans' shapes are drawn
SHAPE_TIMES = 5


def _groups_with(data: dict, *names: str) -> list[str]:
    """Top-level groups (bodies) holding every dataset of ``names``."""
    heads = sorted({k.split("/", 1)[0] for k in data if k.count("/") == 1})
    return [g for g in heads if all(f"{g}/{n}" in data for n in names)]


def _spans(data: dict) -> list[str]:
    """Span names in the order the run recorded them."""
    out: list[str] = []
    for k in data:
        if k.startswith("spans/"):
            s = k.split("/")[1]
            if s not in out:
                out.append(s)
    return out


def _config(run: RunData) -> dict:
    try:
        return tomllib.loads(str(run.attrs.get("config", "")))
    except tomllib.TOMLDecodeError:
        return {}


def run_figure(run: RunData, title: str = "") -> tuple[Figure, list[str]]:
    """The figure of one run, and the notes on what it could not draw.

    Panels, each over time: the vehicle's speed (a towing loop), else every mass body's
    position and velocity (a custom system), else every pulley's rate; each span's tension
    (its mean over the elements, the band between its smallest and largest) and its
    elongation; a drum's free and stored lengths and the energy flux through its tangent
    point (issue 26); every carriage's travel when one is on a prescribed speed (a winch,
    issue 26).  Below them, for the planar cable, the spans' shapes (node heights y
    against x) at :data:`SHAPE_TIMES` times; they need the per-node records
    (``output.fields = "full"``, the default): without them the panel is left out and a
    note says so.

    Parameters
    ----------
    run : studies.results.RunData
        The run as :func:`studies.results.read_run` reads it.
    title : str
        The figure's title (the file and run name, say); the run's status is added when it
        did not complete.
    """
    import numpy as np

    plt = _pyplot()
    d, units, t = run.data, run.units, run.time
    notes: list[str] = []
    masses = _groups_with(d, "position", "velocity")
    pulleys = [g for g in _groups_with(d, "rate") if g not in masses]
    spans = _spans(d)
    cfg = _config(run)
    towing = cfg.get("system", {}).get("kind", "towing_loop") == "towing_loop"

    panels: list[tuple[str, str, list[tuple[str, str]]]] = []  # title, y label, (key, label)
    if masses == ["vehicle"]:
        panels.append(("vehicle speed", "vehicle speed [m/s]", [("vehicle/velocity", "")]))
    elif masses:
        panels.append(("body positions", "position [m]", [(f"{b}/position", b) for b in masses]))
        panels.append(("body velocities", "velocity [m/s]", [(f"{b}/velocity", b) for b in masses]))
    elif pulleys:
        panels.append(("pulley rates", "rate [rad/s]", [(f"{p}/rate", p) for p in pulleys]))
    panels.append(("span tensions", "tension [N]", [(s, f"span {s}") for s in spans]))
    elong = [(f"spans/{s}/elongation", f"span {s}") for s in spans]
    panels.append(("span elongations", "elongation [m]", [e for e in elong if e[0] in d]))
    drums = _groups_with(d, "stored_length", "free_length")  # issue 26
    if drums:
        lengths = [(f"{g}/{k}", f"{g} {k.replace('_', ' ')}") for g in drums for k in
                   ("free_length", "stored_length")]  # fmt: skip
        panels.append(("drum lengths", "length [m]", lengths))
        flux = [(f"{g}/energy_flux", g) for g in drums if f"{g}/energy_flux" in d]
        panels.append(("energy flux through the drum", "power [W]", flux))
        # a span that gains or loses elements at its drum (mesh.drum_elements = "vary")
        counts = [(f"{g}/elements", g) for g in drums if f"{g}/elements" in d]
        if counts:
            panels.append(("elements of the drum's span", "elements", counts))
    # a carriage on a prescribed speed (a winch: <body>.carriage_speed, issue 26): every
    # carriage's travel, the winch's and the tensioners' take-up of the length it moves
    if _groups_with(d, "carriage", "reaction_force"):
        carriages = [(f"{g}/carriage", g) for g in _groups_with(d, "carriage")]
        panels.append(("carriages", "carriage travel [m]", carriages))
    # the drive wheel's traction (drive.friction, issue 25): its slip and its tension ratio
    wheels = [k.split("/")[0] for k in d if k.endswith("/traction/slip_velocity")]
    for w in wheels:
        panels.append(
            (f"slip at {w}", "material - rim speed [m/s]", [(f"{w}/traction/slip_velocity", "")])
        )
        panels.append(
            (f"tension ratio at {w}", "(T1 - m v^2) / (T2 - m v^2)",
             [(f"{w}/traction/tension_ratio", "")])
        )  # fmt: skip
    shaped = [s for s in spans if f"spans/{s}/x" in d and f"spans/{s}/y" in d] if len(t) else []
    if not len(t):
        notes.append("the run holds no records: its panels are empty")
    planar = any(f"spans/{s}/sag" in d for s in spans)
    if planar and not shaped and len(t):
        notes.append(
            "span shapes not drawn: the run recorded no node positions (output.fields = "
            '"spans"); rerun with --set output.fields="full" to draw them'
        )

    n = len(panels)
    fig = plt.figure(figsize=(4.6 * n, 3.9 + (3.6 if shaped else 0.0)), layout="constrained")
    grid = fig.add_gridspec(2 if shaped else 1, n, height_ratios=[1, 1] if shaped else None)
    for i, (ptitle, ylabel, lines) in enumerate(panels):
        ax = fig.add_subplot(grid[0, i])
        for j, (key, lab) in enumerate(lines):
            c = f"C{j}"
            if ptitle == "span tensions":
                lo, hi = (d.get(f"spans/{key}/tension_{m}") for m in ("min", "max"))
                mean = d.get(f"spans/{key}/tension_mean")
                if lo is not None and hi is not None:
                    ax.fill_between(t, lo, hi, color=c, alpha=0.25, lw=0)
                if mean is not None:
                    ax.plot(t, mean, color=c, lw=1.0, label=lab)
                continue
            ax.plot(t, d[key], color=c, lw=1.0, label=lab or None)
        if ptitle == "vehicle speed" and towing and "speed" in cfg.get("load", {}):
            V = float(cfg["load"]["speed"])
            ax.axhline(V, color="0.5", lw=0.8, ls=":", label=f"target V = {V:g} m/s")
        if ptitle.startswith("tension ratio at") and towing:
            mu = float(cfg.get("drive", {}).get("friction", float("inf")))
            ax.axhline(np.exp(mu * np.pi), color="0.5", lw=0.8, ls=":", label="exp(mu theta)")
            ax.legend(fontsize=8)
        if ptitle == "span tensions":
            ptitle += " (band: min to max over the elements)"
        ax.set_title(ptitle, fontsize=10)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        if any(lab for _, lab in lines) or ptitle == "vehicle speed":
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
    if shaped:
        ax = fig.add_subplot(grid[1, :])
        idx = np.unique(np.linspace(0, len(t) - 1, SHAPE_TIMES).round().astype(int))
        cmap = plt.get_cmap("viridis")
        for k, i in enumerate(idx):
            c = cmap(k / max(len(idx) - 1, 1))
            for j, s in enumerate(shaped):
                ax.plot(
                    d[f"spans/{s}/x"][i], d[f"spans/{s}/y"][i], color=c, lw=1.2,
                    label=f"t = {t[i]:.3g} s" if j == 0 else None,
                )  # fmt: skip
        for s in shaped:  # each span named at its middle, on the first shape
            x, y = d[f"spans/{s}/x"][idx[0]], d[f"spans/{s}/y"][idx[0]]
            m = len(x) // 2
            ax.annotate(f"span {s}", (x[m], y[m]), textcoords="offset points", xytext=(0, 6),
                        ha="center", fontsize=8)  # fmt: skip
        ax.set_title(
            f"span shapes at {len(idx)} times (x along the tank, y up; the vertical scale is "
            "stretched to show the sag)",
            fontsize=10,
        )
        ax.set_xlabel(f"x [{units.get(f'spans/{shaped[0]}/x', 'm')}]")
        ax.set_ylabel(f"y [{units.get(f'spans/{shaped[0]}/y', 'm')}]")
        ax.legend(fontsize=8, ncol=len(idx), loc="best")
    head = title or run.name
    if not run.complete:
        head += f" ({run.status or 'incomplete'})"
    if notes:
        head += "\n" + "; ".join(notes)
    fig.suptitle(head, fontsize=11)
    return fig, notes


def run_figure_path(out: str | Path, name: str = "run") -> Path:
    """Where ``studies.run --plot`` saves the figure of run ``name`` in file ``out``:
    beside it, ``<out stem>_<name>.png`` (``run.h5``, run ``run``: ``run_run.png``)."""
    out = Path(out)
    return out.with_name(f"{out.stem}_{name}.png")


def plot_run(path: str | Path, name: str = "run", out: str | Path | None = None):
    """Draw run ``name`` of the HDF5 file ``path`` (:func:`run_figure`) into ``out``
    (default :func:`run_figure_path`); returns (the PNG's path, the notes on what could
    not be drawn)."""
    from studies.results import read_run

    run = read_run(path, name)
    fig, notes = run_figure(run, f"{Path(path).name}: {name}")
    return save_figure(fig, out if out is not None else run_figure_path(path, name)), notes


# ----------------------------------------------------------------------- a sweep's index

# the index figure's panels by default, those present: (summary key, title); "cruise_ripple"
# is cruise_speed_max - cruise_speed_min
INDEX_PANELS = (
    ("max_tension_a", "max tension, span a"),
    ("cruise_ripple", "cruise speed ripple (max - min)"),
    ("final_displacement", "final displacement"),
    ("peak_torque", "peak torque"),
    ("sag_max_upper", "largest sag, upper span"),
)


MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def _index_values(f, key: str):
    """A summary array of the index and its unit; ``cruise_ripple`` is derived."""
    g = f["summary"]
    if key == "cruise_ripple":
        hi, lo = g["cruise_speed_max"], g["cruise_speed_min"]
        return hi[()] - lo[()], str(hi.attrs.get("units", "m/s"))
    ds = g[key]
    unit = ds.attrs.get("units", "1")
    return ds[()], unit.decode() if isinstance(unit, bytes) else str(unit)


def _has(f, key: str) -> bool:
    g = f["summary"]
    if key == "cruise_ripple":
        return "cruise_speed_max" in g and "cruise_speed_min" in g
    return key in g


def _axis_values(f, key: str) -> tuple[Any, list[str], bool]:
    """A grid axis's values (numbers, or positions 0, 1, ... for text and flags), their
    labels (as given on the command line) and whether they are numbers."""
    import numpy as np

    ds = f[key]
    v = ds[()]
    texts = json.loads(ds.attrs["text"]) if "text" in ds.attrs else None
    if v.dtype.kind in "fiu":
        return v.astype(float), texts or [f"{x:g}" for x in v], True
    vals = [x.decode() if isinstance(x, bytes) else str(x) for x in v]
    return np.arange(len(vals), dtype=float), texts or vals, False


def index_figure(path: str | Path, keys: Sequence[str] | None = None) -> Figure:
    """The figure of a sweep's index ``sweep.h5``: one panel per summary key (default: those
    of :data:`INDEX_PANELS` present) against the grid's first axis, one line per value of
    the other axes; a case that failed is a gap (and counted in the title), a case that
    failed a check of its results (the energy audit) an open circle.

    Raises ``ValueError`` naming a key the index does not hold.
    """
    import itertools

    import h5py
    import numpy as np

    plt = _pyplot()
    path = Path(path)
    with h5py.File(path, "r") as f:
        axes = json.loads(f.attrs["axes"])
        if keys is None:
            panels = [(k, t) for k, t in INDEX_PANELS if _has(f, k)]
        else:
            missing = [k for k in keys if not _has(f, k)]
            if missing:
                raise ValueError(
                    f"{path}: no summary {missing} in the index; it has "
                    f"{sorted(f['summary'])} (and cruise_ripple)"
                )
            titles = dict(INDEX_PANELS)
            panels = [(k, titles.get(k, k.replace("_", " "))) for k in keys]
        if not panels:  # a sweep of systems with none of the usual keys: the first few
            panels = [(k, k.replace("_", " ")) for k in sorted(f["summary"])[:4]]
        x, xticks, numeric_x = _axis_values(f, axes[0])
        others = [(k, *_axis_values(f, k)) for k in axes[1:]]
        complete = f["cases/complete"][()].astype(bool)
        checks = f["cases/failed_checks"][()].astype(bool)
        values = [(k, t, *_index_values(f, k)) for k, t in panels]
        x_unit = f[axes[0]].attrs.get("units", "1")
    x_unit = x_unit.decode() if isinstance(x_unit, bytes) else str(x_unit)
    ncol = 2 if len(values) == 4 else min(len(values), 3)
    nrow = math.ceil(len(values) / ncol)
    fig, axs = plt.subplots(
        nrow, ncol, figsize=(4.8 * ncol, 3.6 * nrow + 0.4), layout="constrained", squeeze=False
    )
    combos = list(itertools.product(*(range(len(o[1])) for o in others)))
    for ax, (key, title, arr, unit) in zip(axs.flat, values, strict=False):
        for j, combo in enumerate(combos):
            sel = (slice(None), *combo)
            y = np.where(complete[sel], arr[sel], np.nan)
            lab = ", ".join(f"{o[0]} = {o[2][c]}" for o, c in zip(others, combo, strict=True))
            # open markers of several shapes: lines that coincide stay visible
            ax.plot(x, y, "-", marker=MARKERS[j % len(MARKERS)], mfc="none", ms=6,
                    color=f"C{j % 10}", label=lab or None)  # fmt: skip
            bad = checks[sel] & np.isfinite(y)
            if bad.any():
                ax.plot(x[bad], y[bad], "o", mfc="none", mec="r", ms=10, mew=1.5)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(f"{axes[0]}" + (f" [{x_unit}]" if x_unit != "1" else ""))
        ax.set_ylabel(f"{key} [{unit}]")
        if not numeric_x:
            ax.set_xticks(x, xticks)
    for ax in list(axs.flat)[len(values) :]:
        ax.set_visible(False)
    if combos != [()]:
        axs.flat[0].legend(fontsize=8)
    head = f"{path.parent.name}/{path.name}: {complete.size} cases"
    n_failed = int((~complete).sum())
    if n_failed:
        head += f"; {n_failed} failed or not run (gaps)"
    if checks.any():
        head += f"; red circles: {int(checks.sum())} failed the energy audit (suspect)"
    fig.suptitle(head, fontsize=11)
    return fig


def plot_index(path: str | Path, out: str | Path | None = None, keys=None) -> Path:
    """Draw :func:`index_figure` into ``out`` (default: beside the index, ``sweep.png``)."""
    path = Path(path)
    out = out if out is not None else path.with_suffix(".png")
    return save_figure(index_figure(path, keys), out)
