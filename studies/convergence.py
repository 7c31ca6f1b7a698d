"""Mesh convergence of the continuum model on the validation case, with the 8-DOF model.

    python -m studies.convergence            # N = 2, 4, ..., 512 elements per span
    python -m studies.convergence --quick    # N = 2, ..., 32
    python -m studies.convergence --model planar   # the planar cable: sag, transverse motion

For each N the validation case (V = 2 m/s, T0 = 3500 N) is run with N elements in
every span; the 8-DOF paper model is run alongside.  Printed per quantity: the value
for each N, its difference to the finest mesh, and the observed order of convergence
``p = log2(|Q_N - Q_fine| / |Q_2N - Q_fine|)`` with a least-squares fit over N.
Writes ``data/results/convergence.h5`` (a group per N, ``paper`` for the 8-DOF model,
``convergence`` with the table) and two figures beside it.  With ``--model planar`` the
continuum runs are the planar cable's (``data/results/convergence_planar.h5``) and three
quantities are added (:data:`PLANAR_QUANTITIES`): the upper run's sag at rest, its
transverse amplitude over the run and the upper span's first transverse frequency at
t = 0; its f1 is the lowest mode of the planar loop that is axial (studies.campbell's
classification).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem import config as config_mod
from studies.cli import interruptible

__all__ = [
    "ConvergenceConfig",
    "QUANTITIES",
    "PLANAR_QUANTITIES",
    "run",
    "observed_orders",
    "plot",
    "main",
]

# key in the run summary (or 'f1'), label, unit
QUANTITIES = (
    ("max_tension_a", "max tension, span a", "N"),
    ("max_elongation_a", "max elongation, span a", "m"),
    ("cruise_speed_min", "cruise speed min", "m/s"),
    ("cruise_speed_max", "cruise speed max", "m/s"),
    ("final_displacement", "final displacement", "m"),
    ("f1", "lowest axial frequency at t = 0", "Hz"),
)
# added for the planar cable (``model = "planar"``); the 8-DOF model has none of them
PLANAR_QUANTITIES = (
    ("sag_at_rest_upper", "upper-run sag at rest", "m"),
    ("transverse_amplitude_upper", "upper run: largest change of w at mid-span", "m"),
    ("f1_transverse", "first transverse frequency, upper span, t = 0", "Hz"),
)


@dataclass(frozen=True, kw_only=True)
class ConvergenceConfig:
    base: str = "paper"  # validation-case config
    model: str = "axial"  # continuum model: "axial" or "planar" (cable.kinematics)
    n_max: int = 512  # finest elements per span (a power of 2)
    overrides: tuple[str, ...] = ()  # --set KEY=VALUE applied to every run
    out: str = "data/results/convergence.h5"
    overwrite: bool = False  # replace an existing ``out`` (else it is an error)
    progress: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.n_max, bool) or self.n_max < 8 or self.n_max & (self.n_max - 1):
            raise ValueError(f"n_max = {self.n_max!r}: must be a power of 2, >= 8 (--n-max)")
        if self.model not in ("axial", "planar"):
            raise ValueError(f"model = {self.model!r}: must be 'axial' or 'planar' (--model)")

    @property
    def quantities(self) -> tuple[tuple[str, str, str], ...]:
        return QUANTITIES + (PLANAR_QUANTITIES if self.model == "planar" else ())

    @property
    def meshes(self) -> list[int]:
        return [2**k for k in range(1, int(np.log2(self.n_max)) + 1)]


@dataclass
class ConvergenceResult:
    meshes: list[int]
    values: dict[str, np.ndarray]  # quantity -> value per mesh
    paper: dict[str, float]  # quantity -> value of the 8-DOF model
    wall: list[float] = field(default_factory=list)
    quantities: tuple[tuple[str, str, str], ...] = QUANTITIES
    # run name (N0002 ..., paper) -> its status: "complete" or "complete, audit failed: ..."
    status: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # one line each, naming the run

    @property
    def failed_checks(self) -> list[str]:
        """The runs that ended but whose results failed a check (the energy audit)."""
        from studies.run import judged_failed

        return [n for n, st in self.status.items() if judged_failed(st)]


def _case(cc: ConvergenceConfig, extra: Sequence[str]) -> config_mod.Config:
    # the 8-DOF run beside the continuum's: a --set only the continuum model reads (its
    # mesh, the planar cable's keys) is not given to it (it would refuse it)
    cont = "planar" if cc.model == "planar" else "fe"
    model = "paper" if 'system.model="paper"' in extra else cont
    over = config_mod.shared_overrides(model, [model, cont], cc.overrides)
    base = ["output.every=1", 'output.fields="spans"', *over, *extra]
    return config_mod.load(cc.base, base)


def validate(cc: ConvergenceConfig) -> list[config_mod.Config]:
    """Every run's config (one per mesh, then the 8-DOF model), the output file and the
    memory, checked before anything runs or is touched.

    Raises ``ValueError`` naming the key, ``FileExistsError`` if ``cc.out`` exists and
    ``cc.overwrite`` is not set, :class:`~studies.results.OutputPathError` or
    :class:`~studies.resources.MemoryEstimateError`.
    """
    from studies.cli import check_new_output
    from studies.resources import check_memory

    kind = ['cable.kinematics="planar"'] if cc.model == "planar" else []
    cfgs = [_case(cc, [*kind, f"mesh.elements_per_span={N}"]) for N in cc.meshes]
    cfgs.append(_case(cc, ['system.model="paper"']))
    from studies.summary import check_cruise

    check_cruise(cfgs[0], "studies.convergence")
    check_new_output(cc.out, cc.overwrite)
    for c in cfgs:
        check_memory(c, what=f"the run with {c.mesh.elements_per_span} elements per span")
    return cfgs


def run(cc: ConvergenceConfig) -> ConvergenceResult:
    """Run every mesh and the 8-DOF model; record each in ``cc.out``.

    The whole input is validated first (:func:`validate`); an existing ``cc.out`` is
    replaced (with ``cc.overwrite``) only when the first run starts.  The file is locked
    for the whole study.
    """
    from studies import filelock
    from studies.run import build_model
    from studies.run import run as run_one

    cfgs = validate(cc)
    out = Path(cc.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with filelock.acquire(out):
        if out.exists():
            out.unlink()  # a study file is rewritten whole, never appended to
        return _run(cc, cfgs, out, run_one, build_model)


def _case_name(cfg: config_mod.Config, model: str) -> str:
    """A run in a message: ``axial cable, V=2 m/s, T0=3500 N, N=64``."""
    what = "8-DOF model" if cfg.system.model == "paper" else f"{model} cable"
    mesh = "" if cfg.system.model == "paper" else f", N={cfg.mesh.elements_per_span}"
    return f"{what}, V={cfg.load.speed:g} m/s, T0={cfg.cable.pretension:g} N{mesh}"


def _run(cc: ConvergenceConfig, cfgs, out: Path, run_one, build_model) -> ConvergenceResult:
    from studies.run import case_warnings

    quantities = cc.quantities
    values = {k: np.zeros(len(cc.meshes)) for k, _, _ in quantities}
    wall = []
    status: dict[str, str] = {}
    notes: list[str] = []
    bar = None
    if cc.progress:
        from studies.cli import progress_bar

        bar = progress_bar(total=len(cc.meshes) + 1, desc="convergence", unit="run")
    for i, N in enumerate(cc.meshes):
        cfg = cfgs[i]
        with case_warnings(_case_name(cfg, cc.model), notes):
            res = run_one(cfg, out, name=f"N{N:04d}", progress=cc.progress)
        status[f"N{N:04d}"] = res.status
        if cc.model == "planar":
            freq = _planar_frequencies(build_model(cfg))
        else:
            freq = {"f1": float(build_model(cfg).natural_frequencies(k=1)[0])}
        for k, _, _ in quantities:
            values[k][i] = freq[k] if k in freq else res.summary[k]
        wall.append(res.stats["wall_time"])
        if bar is not None:
            bar.update(1)
    cfg = cfgs[-1]
    with case_warnings(_case_name(cfg, cc.model), notes):
        res = run_one(cfg, out, name="paper", progress=cc.progress)
    status["paper"] = res.status
    paper = {k: res.summary.get(k, float("nan")) for k, _, _ in quantities if k != "f1"}
    paper["f1"] = _paper_frequency(cfg)
    paper["f1_transverse"] = float("nan")
    if bar is not None:
        bar.update(1)
        bar.close()
    result = ConvergenceResult(cc.meshes, values, paper, wall, quantities, status, notes)
    _write_table(out, result)
    return result


def _planar_frequencies(model) -> dict[str, float]:
    """The planar loop's lowest axial mode and the upper span's first transverse mode
    about its static state (Hz), sorted by where their kinetic energy is."""
    from studies.campbell import classify_modes

    f, labels, _ = classify_modes(model, model.initial_state()[0], k=12)
    return {
        "f1": float(next(x for x, lab in zip(f, labels, strict=True) if lab == "axial")),
        "f1_transverse": float(next(x for x, lab in zip(f, labels, strict=True) if lab == "upper")),
    }


def _paper_frequency(cfg: config_mod.Config) -> float:
    """Lowest nonzero natural frequency (Hz) of the 8-DOF model at t = 0."""
    import scipy.linalg as sla

    from fem.paper_model import PaperModel

    m = PaperModel(cfg)
    q = np.zeros(8)
    K = m.evaluate(0.0, q, q).K.toarray()
    lam = sla.eigh(K, np.diag(m.mass_diagonal(q)), eigvals_only=True)
    return float(np.sqrt(lam[lam > 1e-3].min()) / (2 * np.pi))


# Differences to the finest mesh below this (relative) are not discretisation error: for
# quantities of a time history the Newton tolerance (1e-8 of the force scale) and the
# N-dependence of the time-step error put a floor there; for the eigenvalue it is the
# shift-invert solve's round-off, about eps * lambda_max / lambda_min ~ 1e-10 at 512/span.
# The fitted order uses the meshes above the floor.
FLOOR = 2e-8
FLOORS = {"f1": 1e-9}


def floor_of(key: str) -> float:
    return FLOORS.get(key, FLOOR)


def observed_orders(
    meshes: Sequence[int], q: np.ndarray, floor: float = FLOOR
) -> tuple[np.ndarray, float]:
    """Errors to the finest mesh, pairwise orders and the fitted order.

    Returns (pairwise orders log2(e_N / e_2N) for each N but the two finest, the
    least-squares order over the meshes whose difference to the finest exceeds
    ``floor`` relative).  Orders are positive when the error falls.
    """
    err = np.abs(q[:-1] - q[-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        pair = np.log2(err[:-1] / err[1:])
    ok = err > floor * max(abs(q[-1]), 1e-300)
    fit = (
        -np.polyfit(np.log(np.asarray(meshes[:-1])[ok]), np.log(err[ok]), 1)[0]
        if ok.sum() >= 2
        else float("nan")
    )
    return pair, float(fit)


def _write_table(path: Path, res: ConvergenceResult) -> None:
    """Group ``convergence``: one array per quantity along the dimension ``mesh``, whose
    coordinate values are the element counts per span (docs/hdf5.md)."""
    import h5py

    from studies.results import write_array

    with h5py.File(path, "a") as f:
        g = f.require_group("convergence")
        g.attrs["description"] = "quantities of interest per mesh (elements per span)"
        mesh = np.array(res.meshes)
        write_array(g, "mesh", mesh, "1", "elements per span of each run", ("mesh",))
        write_array(g, "elements_per_span", mesh, "1", "elements per span", ("mesh",))
        for k, label, unit in res.quantities:
            ds = write_array(g, k, res.values[k], unit, label, ("mesh",))
            ds.attrs["paper_model"] = res.paper[k]
            _, fit = observed_orders(res.meshes, res.values[k], floor_of(k))
            ds.attrs["observed_order"] = fit
        write_array(g, "wall_time", np.array(res.wall), "s", "wall time of each run", ("mesh",))
        if res.status:  # each run's verdict beside the values it gave
            names = [f"N{N:04d}" for N in res.meshes]
            write_array(
                g, "status", np.array([res.status[n] for n in names], dtype=object), "1",
                "status of each run: complete, or complete, audit failed: ...", ("mesh",),
            )  # fmt: skip
            g.attrs["paper_status"] = res.status["paper"]
            g.attrs["failed_checks"] = len(res.failed_checks)


# Pairwise orders spread wider than this around the fit: the errors are not yet a power
# of h (a peak over time that jumps between samples, a transverse amplitude whose maximum
# moves between cycles), and the fitted order is an average, not an order of convergence.
IRREGULAR_SPREAD = 1.0


def _irregular(pair: np.ndarray, above: np.ndarray) -> str:
    """A warning for the table when the pairwise orders above the floor scatter."""
    p = pair[above[: len(pair)] & above[1 : len(pair) + 1] & np.isfinite(pair)]
    if len(p) < 2 or p.max() - p.min() <= IRREGULAR_SPREAD:
        return ""
    return f"; pairwise orders {p.min():.2f} .. {p.max():.2f}: not in the asymptotic range"


def table(res: ConvergenceResult) -> str:
    """The printed convergence table; a run whose results failed a check (the energy
    audit) has it named at the end of its rows."""
    from studies.run import short_verdict

    lines = []
    for k, label, unit in res.quantities:
        vals = res.values[k]
        pair, fit = observed_orders(res.meshes, vals, floor_of(k))
        above = np.abs(vals[:-1] - vals[-1]) > floor_of(k) * abs(vals[-1])
        n_fit = int(np.sum(above))
        lines.append(
            f"\n{label} [{unit}]   (8-DOF paper model: {res.paper[k]:.7g}; fitted order "
            f"{fit:.2f} over the {n_fit} meshes above the {floor_of(k):g} floor"
            f"{_irregular(pair, above)})"
        )
        lines.append(f"  {'N':>5} {'value':>16} {'|Q_N - Q_fine|':>15} {'order':>7}")
        for i, N in enumerate(res.meshes):
            e = abs(vals[i] - vals[-1])
            p = f"{pair[i]:7.2f}" if i < len(pair) and np.isfinite(pair[i]) else "      -"
            bad = short_verdict(res.status.get(f"N{N:04d}", ""))
            lines.append(f"  {N:>5} {vals[i]:>16.9g} {e:>15.3e} {p}{'  ' + bad if bad else ''}")
    return "\n".join(lines)


def _mesh_axis(ax, N: np.ndarray) -> None:
    """x: elements per span on a log2 scale, ticked at the meshes and labelled 2, 4, ...
    (not 2^1, 2^2, ...)."""
    from matplotlib.ticker import FixedLocator, NullLocator, ScalarFormatter

    ax.set_xscale("log", base=2)
    ax.xaxis.set_major_locator(FixedLocator(N))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_locator(NullLocator())


def plot(res: ConvergenceResult, path: str | Path) -> list[Path]:
    """Each quantity vs N (8-DOF model marked), and the errors with fitted slopes (y on
    a decimal log scale: 1e-3, not 2^-10)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    N = np.array(res.meshes)
    rows = (len(res.quantities) + 2) // 3
    fig, axes = plt.subplots(rows, 3, figsize=(12, 3.25 * rows), constrained_layout=True)
    for ax, (k, label, unit) in zip(axes.flat, res.quantities, strict=False):
        ax.plot(N, res.values[k], "o-", label="continuum, N per span")
        ax.plot([2], [res.paper[k]], "s", ms=9, mfc="none", color="C3", label="8-DOF paper model")
        ax.axhline(res.paper[k], color="C3", lw=0.8, ls="--")
        _mesh_axis(ax, N)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("elements per span N")
        ax.set_ylabel(unit)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    for ax in list(axes.flat)[len(res.quantities) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle("Validation case (V = 2 m/s, T0 = 3500 N): quantities vs mesh")
    p1 = path.with_name(path.stem + "_values.png")
    fig.savefig(p1, dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for k, label, _ in res.quantities:
        vals = res.values[k]
        err = np.abs(vals[:-1] - vals[-1]) / max(abs(vals[-1]), 1e-30)
        ok = err > 0
        _, fit = observed_orders(res.meshes, vals, floor_of(k))
        ax.plot(N[:-1][ok], err[ok], "o-", label=f"{label} (slope -{fit:.2f})")
    ref = N[:-1].astype(float)
    ax.plot(ref, 0.5 * (ref / ref[0]) ** -2.0, "k:", label="slope -2")
    ax.set_yscale("log")  # base 10: errors read as 1e-3, 1e-6, ...
    _mesh_axis(ax, N[:-1])
    ax.set_xlabel("elements per span N")
    ax.set_ylabel("|Q_N - Q_finest| / |Q_finest|")
    ax.set_title("Observed convergence (relative difference to the finest mesh)")
    ax.legend(fontsize=7)
    p2 = path.with_name(path.stem + "_errors.png")
    fig.savefig(p2, dpi=120)
    plt.close(fig)
    return [p1, p2]


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit codes: 0 done, 1 a run failed (the file keeps what was
    written), 2 bad input, 3 every run ended but one or more failed a check of its
    results (the energy audit): each named in a ``warning:`` line, the results written."""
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
    from studies.run import EXIT_CHECKS_FAILED

    p = ArgumentParser(
        prog="python -m studies.convergence",
        description="Mesh convergence study of the continuum model.",
    )
    p.add_argument(
        "--config",
        default="paper",
        help="base config (default %(default)s): a TOML file or a shipped config's name (paper, "
        "examples/tip_mass, ...; docs/config.md)",
    )
    p.add_argument(
        "--model",
        choices=("axial", "planar"),
        default="axial",
        help="the continuum cable: axial, or planar (sag and transverse motion; default "
        "%(default)s)",
    )
    p.add_argument(
        "--n-max",
        type=int,
        default=None,
        help="finest elements per span, a power of 2 (default 512; 32 with --quick)",
    )
    p.add_argument(
        "--quick", action="store_true", help="stop at 32 elements per span (or at --n-max)"
    )
    p.add_overrides("config override for every run (repeatable)")
    p.add_argument(
        "--out",
        default=None,
        help="HDF5 file (default data/results/convergence.h5; convergence_planar.h5 with "
        "--model planar)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_quiet()
    a = p.parse_args(argv)
    try:
        out = a.out or (
            "data/results/convergence_planar.h5"
            if a.model == "planar"
            else "data/results/convergence.h5"
        )
        cc = ConvergenceConfig(
            base=a.config,
            model=a.model,
            n_max=a.n_max if a.n_max is not None else (32 if a.quick else 512),
            overrides=tuple(a.overrides),
            out=out,
            overwrite=a.overwrite,
            progress=not a.quiet,
        )
        validate(cc)
    except USER_ERRORS as exc:
        return error(exc)
    report_on_interrupt(cc.out, run_by_run=True)
    try:
        res = run(cc)
    except REFUSED as exc:  # refused before the study started (a lock held)
        return error(exc)
    except Exception as exc:
        return error(f"{one_line(exc)} {file_note(cc.out)}", EXIT_FAILED)
    print(table(res))
    figs = plot(res, Path(cc.out).with_suffix(".png"))
    print(f"\nwrote {cc.out} and {', '.join(str(f) for f in figs)}")
    print(
        "wall time per run [s]: "
        + ", ".join(f"N={n}: {w:.1f}" for n, w in zip(res.meshes, res.wall, strict=True))
    )
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return EXIT_CHECKS_FAILED if res.failed_checks else 0


if __name__ == "__main__":
    raise SystemExit(main())
