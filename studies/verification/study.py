"""The verification study: runs the nine problems, tabulates, writes HDF5, plots.

:class:`VerificationConfig` says what runs, :func:`run` runs it and writes the study file,
:func:`table` / :func:`markdown_table` / :func:`read_table` give the table, :func:`plot`
draws the figures from the file and :func:`main` is the command line
(``python -m studies.verification``).  The problems themselves are the sibling modules.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studies.cli import interruptible
from studies.exact.axial import airy_front
from studies.exact.hht import spectral_radius
from studies.figures import save_figure
from studies.verification.common import Row, check_towing_loop, fitted_order, towing_loop
from studies.verification.control import (
    ControlResults,
    control_rows,
    plot_control,
    run_control,
    write_control,
)
from studies.verification.damping import DampingResult, string_damping
from studies.verification.planar_study import (
    PlanarResults,
    PlanarVerification,
    planar_rows,
    plot_planar,
    run_planar,
    write_planar,
)
from studies.verification.temporal_order import (
    OrderResult,
    loop_temporal_order,
    tip_temporal_order,
)
from studies.verification.tip_mass import TipResult, tip_release
from studies.verification.vehicle import (
    MassLimit,
    VehicleResult,
    vehicle_frequencies,
    vehicle_mass_limit,
)
from studies.verification.wave import WaveRun, wave_transit

__all__ = [
    "VerificationConfig",
    "Row",
    "VerificationResult",
    "run",
    "table",
    "read_table",
    "markdown_table",
    "plot",
    "main",
]


@dataclass(frozen=True, kw_only=True)
class VerificationConfig:
    """What the study runs (SI units); :meth:`quick` gives the short version."""

    out: str = "data/results/verification.h5"
    overwrite: bool = False  # replace an existing ``out`` (else it is an error)
    progress: bool = True
    # the towing loop of problems 4 and 7-9 (--config, --set): a TOML file or a shipped
    # config's name, and overrides; the exact problems keep their own systems
    config: str = "paper"
    overrides: tuple[str, ...] = ()
    # 1. wave transit
    wave_meshes: tuple[int, ...] = (128, 256, 512, 1024)  # elements, at wave_courant
    wave_courant: float = 0.5  # c dt / h of the mesh sweep
    wave_courants: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0)  # at wave_courant_mesh
    wave_courant_mesh: int = 512
    wave_alphas: tuple[float, ...] = (-0.05,)  # HHT runs at wave_courant_mesh, wave_courant
    wave_speed_step: float = 0.1  # m/s, surface speed of the pulley
    # 2. vehicle between two spans
    vehicle_positions: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
    vehicle_meshes: tuple[int, ...] = (2, 4, 8, 16, 32, 64)  # elements per span
    vehicle_mass_ratios: tuple[float, ...] = (1e-4, 1e-3, 7.3e-3, 0.03, 0.1, 0.3)  # mu L / M
    # 3. tip-mass release
    tip_meshes: tuple[int, ...] = (4, 8, 16, 32)  # HHT runs at tip_dt
    tip_modal_meshes: tuple[int, ...] = (4, 8, 16, 32, 64, 128)  # exact in time
    tip_dt: float = 2.5e-5  # s
    tip_t_end: float = 0.1  # s, 2.4 periods of the lowest mode
    tip_mass_matrices: tuple[str, ...] = ("lumped", "consistent")
    # 4. temporal order
    order_alphas: tuple[float, ...] = (0.0, -0.1)
    tip_order_dts: tuple[float, ...] = (4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5)  # s
    tip_order_mesh: int = 16
    loop_dts: tuple[float, ...] = (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)  # s, halving
    loop_t_end: float = 1.5  # s: the ramp, with ten remeshes of span b
    loop_mesh: int = 8
    # 5. algorithmic damping
    damping_alphas: tuple[float, ...] = (0.0, -0.05, -0.1, -0.2, -0.3, -1.0 / 3.0)
    damping_dts: tuple[float, ...] = (1e-4, 1e-2, 0.5)  # s: w dt from 0.04 to 1e4
    damping_mesh: int = 64
    damping_steps: int = 16
    # 6-9. drive control (studies/verification/control.py)
    control: bool = True
    shaping_ratios: tuple[float, ...] = (0.7, 0.85, 1.0, 1.15, 1.3)  # mode / design frequency
    critical_models: tuple[str, ...] = ("paper", "fe")
    windup_fractions: tuple[float, ...] = (0.8, 0.6, 0.4)  # torque limit / feed-forward peak
    # the planar cable (issue 10): None leaves it out
    planar: PlanarVerification | None = field(default_factory=PlanarVerification)

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {allowed}")

        check(
            len(self.wave_meshes) >= 2 and min(self.wave_meshes) >= 16,
            "wave_meshes",
            "at least two meshes of >= 16 elements",
        )
        check(0.0 < self.wave_courant <= 4.0, "wave_courant", "in (0, 4]")
        check(all(0.0 < c <= 4.0 for c in self.wave_courants), "wave_courants", "in (0, 4]")
        check(self.wave_speed_step > 0.0, "wave_speed_step", "> 0 m/s")
        check(
            all(0.0 < p < 1.0 for p in self.vehicle_positions),
            "vehicle_positions",
            "fractions of the tank length in (0, 1)",
        )
        check(
            len(self.vehicle_meshes) >= 2 and min(self.vehicle_meshes) >= 2,
            "vehicle_meshes",
            "at least two meshes of >= 2 elements",
        )
        check(all(r > 0.0 for r in self.vehicle_mass_ratios), "vehicle_mass_ratios", "> 0")
        check(
            len(self.tip_meshes) >= 2 and min(self.tip_meshes) >= 2,
            "tip_meshes",
            "at least two meshes of >= 2 elements",
        )
        check(
            len(self.tip_modal_meshes) >= 2 and min(self.tip_modal_meshes) >= 2,
            "tip_modal_meshes",
            "at least two meshes of >= 2 elements",
        )
        check(0.0 < self.tip_dt < self.tip_t_end, "tip_dt", "in (0, tip_t_end)")
        for name in ("wave_alphas", "order_alphas", "damping_alphas"):
            check(
                all(-1.0 / 3.0 - 1e-12 <= a <= 0.0 for a in getattr(self, name)),
                name,
                "HHT alphas in [-1/3, 0]",
            )
        check(len(self.tip_order_dts) >= 2, "tip_order_dts", "at least two steps")
        check(len(self.loop_dts) >= 3, "loop_dts", "at least three halving steps")
        check(self.damping_steps >= 6, "damping_steps", ">= 6 (a 3 x 3 fit needs them)")

    @classmethod
    def quick(cls, **kw) -> VerificationConfig:
        """Smaller meshes, fewer runs: the same checks in about a fifth of the time."""
        q = dict(
            wave_meshes=(64, 128, 256),
            wave_courants=(0.25, 0.5, 1.0),
            wave_courant_mesh=256,
            vehicle_positions=(0.1, 0.3, 0.5, 0.7, 0.9),
            vehicle_meshes=(2, 4, 8, 16, 32),
            vehicle_mass_ratios=(1e-3, 7.3e-3, 0.1),
            tip_meshes=(4, 8, 16),
            tip_modal_meshes=(4, 8, 16, 32, 64),
            tip_dt=5e-5,
            tip_t_end=0.05,
            tip_mass_matrices=("lumped",),
            tip_order_dts=(4e-4, 2e-4, 1e-4, 5e-5),
            loop_dts=(4e-3, 2e-3, 1e-3, 5e-4),
            loop_t_end=0.5,
            damping_alphas=(0.0, -0.1, -0.3, -1.0 / 3.0),
            damping_mesh=32,
            shaping_ratios=(0.85, 1.0, 1.15),
            critical_models=("paper",),
            windup_fractions=(0.8, 0.5),
            planar=PlanarVerification.quick(),
        )
        return cls(**(q | kw))

    def n_tasks(self) -> int:
        return (
            len(self.wave_meshes)
            + len(self.wave_courants)
            + len(self.wave_alphas)
            + 1
            + len(self.vehicle_positions)
            + 1
            + len(self.tip_meshes) * len(self.tip_mass_matrices)
            + len(self.order_alphas) * (len(self.tip_order_dts) + len(self.loop_dts))
            + len(self.damping_alphas)
            + (3 + len(self.critical_models) if self.control else 0)
            + (self.planar.n_tasks() if self.planar is not None else 0)
        )


@dataclass
class VerificationResult:
    rows: list[Row]
    wave: list[WaveRun] = field(default_factory=list)
    wave_courant_runs: list[WaveRun] = field(default_factory=list)
    wave_alpha_runs: list[WaveRun] = field(default_factory=list)
    wave_payout: WaveRun | None = None
    vehicle: VehicleResult | None = None
    mass_limit: MassLimit | None = None
    tips: list[TipResult] = field(default_factory=list)
    orders: list[OrderResult] = field(default_factory=list)
    damping: list[DampingResult] = field(default_factory=list)
    control: ControlResults | None = None
    planar: PlanarResults | None = None
    wall: dict[str, float] = field(default_factory=dict)


def _rel(ours: float, exact: float) -> float:
    return ours / exact - 1.0


def _wave_rows(runs: list[WaveRun], cruns: list[WaveRun], payout: WaveRun) -> list[Row]:
    fine = runs[-1]
    h = np.array([r.h for r in runs])
    rows = [
        Row(
            "1 wave",
            f"step height [N], N={fine.elements} (plateau mean)",
            fine.step_exact,
            fine.plateau,
            _rel(fine.plateau, fine.step_exact),
            unit="N",
        ),
        Row(
            "1 wave",
            f"step height [N], pay-out (wrap +1), N={payout.elements}",
            payout.step_exact,
            payout.plateau,
            _rel(payout.plateau, payout.step_exact),
            unit="N",
        ),
        Row(
            "1 wave",
            f"arrival at L/2 [s], N={fine.elements}, C={fine.courant:g}",
            0.5 * fine.length / fine.c,
            fine.arrival_mid,
            fine.delay,
            relative=False,
            order=fitted_order(h, [r.delay for r in runs]),
            expected=2.0 / 3.0,
            unit="s",
        ),
    ]
    for r in runs:
        rows.append(
            Row(
                "1 wave",
                f"arrival delay vs Airy front [s], N={r.elements}, C={r.courant:g}",
                r.delay_predicted,
                r.delay,
                _rel(r.delay, r.delay_predicted),
                unit="s",
            )
        )
    seen = {(r.elements, r.courant, r.alpha) for r in runs}
    for r in cruns:
        if (r.elements, r.courant, r.alpha) in seen:
            continue
        tag = f", alpha={r.alpha:g}" if r.alpha else ""
        rows.append(
            Row(
                "1 wave",
                f"arrival delay vs Airy front [s], N={r.elements}, C={r.courant:g}{tag}",
                r.delay_predicted,
                r.delay,
                _rel(r.delay, r.delay_predicted),
                unit="s",
            )
        )
    rows.append(
        Row(
            "1 wave",
            f"L1 profile error / step [m], N={fine.elements}",
            0.0,
            fine.l1,
            fine.l1,
            relative=False,
            order=fitted_order(h, [r.l1 for r in runs]),
            expected=0.5,
            unit="m",
        )
    )
    rows.append(
        Row(
            "1 wave",
            f"L1 error / step near the front vs Airy model [m], N={fine.elements}",
            fine.l1_front_airy,
            fine.l1_front,
            _rel(fine.l1_front, fine.l1_front_airy),
            order=fitted_order(h, [r.l1_front for r in runs]),
            expected=2.0 / 3.0,
            unit="m",
        )
    )
    return rows


def _vehicle_rows(v: VehicleResult, ml: MassLimit) -> list[Row]:
    rows = []
    for i, p in enumerate(v.positions):
        rows.append(
            Row(
                "2 vehicle",
                f"f1 [Hz], L1/L={p:.1f}, N={v.meshes[-1]}/span",
                v.exact[i],
                v.ours[i, -1],
                v.errors[i, -1],
                order=v.orders[i],
                expected=2.0,
                unit="Hz",
            )
        )
    i = int(np.argmin(np.abs(v.positions - 0.5)))
    rows.append(
        Row(
            "2 vehicle",
            f"massless f0 [Hz] vs exact, L1/L={v.positions[i]:.1f}",
            v.exact[i],
            v.massless[i],
            _rel(v.massless[i], v.exact[i]),
            unit="Hz",
        )
    )
    k = int(np.argmin(ml.ratios))
    rows.append(
        Row(
            "2 vehicle",
            f"(f0/f - 1) M/(mu L), mu L/M={ml.ratios[k]:.0e}, exact",
            1.0 / 6.0,
            ml.coefficient[k],
            _rel(ml.coefficient[k], 1.0 / 6.0),
            order=fitted_order(ml.ratios, ml.coefficient - 1.0 / 6.0),
            expected=1.0,
        )
    )
    rows.append(
        Row(
            "2 vehicle",
            f"(f0/f - 1) M/(mu L), mu L/M={ml.ratios[k]:.0e}, N={ml.elements}",
            1.0 / 6.0,
            ml.coefficient_ours[k],
            _rel(ml.coefficient_ours[k], 1.0 / 6.0),
        )
    )
    return rows


def _tip_rows(tips: list[TipResult]) -> list[Row]:
    rows = []
    for t in tips:
        rows += [
            Row(
                "3 tip mass",
                f"rms |u_tip - series| / (T0 L/EA), {t.mass_matrix}, N={t.meshes[-1]}, dt={t.dt:g}",
                0.0,
                t.error[-1],
                t.error[-1],
                relative=False,
                order=t.order,
                expected=2.0,
            ),
            Row(
                "3 tip mass",
                f"  max over t, same runs, N={t.meshes[-1]}",
                0.0,
                t.error_max[-1],
                t.error_max[-1],
                relative=False,
                order=fitted_order(1.0 / t.meshes, t.error_max),
                expected=2.0,
            ),
            Row(
                "3 tip mass",
                f"  rms, exact in time (space error only), N={t.modal_meshes[-1]}",
                0.0,
                t.error_semi[-1],
                t.error_semi[-1],
                relative=False,
                order=t.order_semi,
                expected=2.0,
            ),
        ]
    t = tips[0]
    rows += [
        Row(
            "3 tip mass",
            "series: u_tip(0) / (T0 L/EA), 400 modes",
            0.0,
            t.checks["initial_tip"],
            t.checks["initial_tip"],
            relative=False,
        ),
        Row(
            "3 tip mass",
            "series: mode orthogonality with tip mass (12 modes)",
            0.0,
            t.checks["orthogonality"],
            t.checks["orthogonality"],
            relative=False,
        ),
        Row(
            "3 tip mass",
            "series: projection of F x/EA on phi_n vs F phi_n(L)/(w_n^2 M_n), 12 modes",
            0.0,
            t.checks["projection"],
            t.checks["projection"],
            relative=False,
        ),
    ]
    return rows


def _order_rows(results: list[OrderResult]) -> list[Row]:
    rows = []
    for o in results:
        what = (
            "tip mass, vs exact-in-time FE"
            if o.problem == "tip_mass"
            else "towing loop, Richardson"
        )
        rows.append(
            Row(
                "4 time order",
                f"{what}, alpha={o.alpha:g}, dt={o.dts[-1]:g} [{o.unit}]",
                0.0,
                o.error[-1],
                o.error[-1],
                relative=False,
                order=o.order,
                expected=2.0,
                unit=o.unit,
            )
        )
    return rows


def _damping_rows(results: list[DampingResult]) -> list[Row]:
    rows = []
    for d in results:
        W, rho = d.top
        rows.append(
            Row(
                "5 damping",
                f"rho, highest mode, w dt={W:.3g}, alpha={d.alpha:.3g}",
                d.rho_inf,
                rho,
                _rel(rho, d.rho_inf),
            )
        )
    worst = max(float(np.abs(d.measured / d.closed - 1.0).max()) for d in results)
    rows.append(
        Row(
            "5 damping",
            "max |rho_fit / rho_closed(w dt) - 1|, all modes, dt, alpha",
            0.0,
            worst,
            worst,
            relative=False,
        )
    )
    return rows


def run(vc: VerificationConfig) -> VerificationResult:
    """Run the nine problems, write ``vc.out`` (rewritten whole) and return the results.

    An existing ``vc.out`` is an error (``FileExistsError``, before anything runs)
    unless ``vc.overwrite``; it is then replaced only when the study has finished (the
    new file is written under a temporary name and renamed), so a study that fails or
    is interrupted leaves the earlier file as it was.
    """
    from studies.cli import check_new_output

    out = check_new_output(vc.out, vc.overwrite)
    check_towing_loop(vc.config, vc.overrides)
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = None
    if vc.progress:
        from studies.cli import progress_bar

        bar = progress_bar(total=vc.n_tasks(), desc="verification", unit="run")

    def tick() -> None:
        if bar is not None:
            bar.update(1)

    def stage(name: str) -> None:
        if bar is not None:
            bar.set_postfix_str(name)

    res = VerificationResult(rows=[])
    t0 = _time.perf_counter()
    loop = contextlib.ExitStack()
    try:
        loop.enter_context(towing_loop(vc.config, vc.overrides))
        stage("wave transit")
        for n in vc.wave_meshes:
            res.wave.append(wave_transit(n, vc.wave_courant, speed_step=vc.wave_speed_step))
            tick()
        for cr in vc.wave_courants:
            if cr == vc.wave_courant and vc.wave_courant_mesh in vc.wave_meshes:
                res.wave_courant_runs.append(res.wave[vc.wave_meshes.index(vc.wave_courant_mesh)])
            else:
                res.wave_courant_runs.append(
                    wave_transit(vc.wave_courant_mesh, cr, speed_step=vc.wave_speed_step)
                )
            tick()
        for a in vc.wave_alphas:
            res.wave_alpha_runs.append(
                wave_transit(
                    vc.wave_courant_mesh, vc.wave_courant, alpha=a, speed_step=vc.wave_speed_step
                )
            )
            tick()
        res.wave_payout = wave_transit(
            vc.wave_meshes[0], vc.wave_courant, wrap=+1, speed_step=vc.wave_speed_step
        )
        tick()
        res.rows += _wave_rows(
            res.wave, res.wave_courant_runs + res.wave_alpha_runs, res.wave_payout
        )
        res.wall["wave"] = _time.perf_counter() - t0

        t1 = _time.perf_counter()
        stage("vehicle frequencies")
        res.vehicle = vehicle_frequencies(vc.vehicle_positions, vc.vehicle_meshes, tick=tick)
        res.mass_limit = vehicle_mass_limit(vc.vehicle_mass_ratios, elements=vc.vehicle_meshes[-1])
        tick()
        res.rows += _vehicle_rows(res.vehicle, res.mass_limit)
        res.wall["vehicle"] = _time.perf_counter() - t1

        t1 = _time.perf_counter()
        stage("tip-mass release")
        for mm in vc.tip_mass_matrices:
            res.tips.append(
                tip_release(
                    vc.tip_meshes,
                    vc.tip_modal_meshes,
                    dt=vc.tip_dt,
                    t_end=vc.tip_t_end,
                    mass_matrix=mm,
                    tick=tick,
                )
            )
        res.rows += _tip_rows(res.tips)
        res.wall["tip"] = _time.perf_counter() - t1

        t1 = _time.perf_counter()
        stage("temporal order")
        for a in vc.order_alphas:
            res.orders.append(
                tip_temporal_order(
                    a, vc.tip_order_dts, elements=vc.tip_order_mesh, t_end=vc.tip_t_end, tick=tick
                )
            )
        for a in vc.order_alphas:
            res.orders.append(
                loop_temporal_order(
                    a, vc.loop_dts, elements=vc.loop_mesh, t_end=vc.loop_t_end, tick=tick
                )
            )
        res.rows += _order_rows(res.orders)
        res.wall["order"] = _time.perf_counter() - t1

        t1 = _time.perf_counter()
        stage("algorithmic damping")
        for a in vc.damping_alphas:
            res.damping.append(
                string_damping(a, vc.damping_dts, elements=vc.damping_mesh, steps=vc.damping_steps)
            )
            tick()
        res.rows += _damping_rows(res.damping)
        res.wall["damping"] = _time.perf_counter() - t1

        if vc.control:
            t1 = _time.perf_counter()
            stage("drive control")
            res.control = run_control(
                shaping_ratios=vc.shaping_ratios,
                critical_models=vc.critical_models,
                windup_fractions=vc.windup_fractions,
                tick=tick,
            )
            res.rows += control_rows(res.control, Row)
            res.wall["control"] = _time.perf_counter() - t1
        if vc.planar is not None:
            res.planar = run_planar(vc.planar, tick, stage)
            res.rows += planar_rows(res.planar)
            res.wall.update(res.planar.wall)
        res.wall["total"] = _time.perf_counter() - t0
    finally:
        loop.close()
        if bar is not None:
            bar.close()
    tmp = out.with_name(out.name + ".tmp")
    try:
        _write(tmp, vc, res)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return res


# ------------------------------------------------------------------------------ HDF5


def _ds(g, name: str, data, units: str, description: str, dims: tuple[str, ...] = ()):
    """A dataset with units, a description and named axes (``dims``; a 1-D dataset
    named like its axis is that axis' coordinate): :func:`studies.results.write_array`."""
    from studies.results import write_array

    return write_array(g, name, data, units, description, dims)


def _write(path: Path, vc: VerificationConfig, res: VerificationResult) -> None:
    """Layout: docs/verification.md (section 'Output')."""
    import h5py

    from studies.results import mark_conventions, provenance

    with h5py.File(path, "w") as f:
        f.attrs.update(provenance())
        mark_conventions(f)
        f.attrs["study"] = "studies.verification"
        f.attrs["config"] = json.dumps(dataclasses.asdict(vc))
        f.attrs["wall_time"] = json.dumps(res.wall)

        g = f.create_group("wave")
        g.attrs["description"] = (
            "velocity step at a pulley (wave.toml): tension change "
            "T - T0 against the d'Alembert step"
        )
        for label, runs in (
            ("mesh", res.wave),
            ("courant", res.wave_courant_runs),
            ("alpha", res.wave_alpha_runs),
            ("payout", [res.wave_payout]),
        ):
            for r in runs:
                name = f"{label}/N{r.elements:04d}_C{r.courant:g}"
                if label == "alpha":
                    name += f"_alpha{r.alpha:g}"
                s = g.create_group(name)
                s.attrs.update(
                    config=r.config_text,
                    elements=r.elements,
                    courant=r.courant,
                    alpha=r.alpha,
                    dt=r.dt,
                    h=r.h,
                    c=r.c,
                    step_exact=r.step_exact,
                    plateau=r.plateau,
                    arrival_mid=r.arrival_mid,
                    delay=r.delay,
                    delay_predicted=r.delay_predicted,
                    l1=r.l1,
                    l1_front=r.l1_front,
                    l1_front_airy=r.l1_front_airy,
                    dispersion=r.dispersion,
                    t_end=r.t_end,
                    wall_time=r.wall,
                )
                _ds(s, "time", r.time, "s", "output times", ("time",))
                _ds(
                    s, "x", r.x, "m", "element centres (reference coordinate from the pulley)",
                    ("x",),
                )  # fmt: skip
                _ds(s, "arrival", r.arrival, "s", "half-step crossing time per element", ("x",))
                _ds(s, "profile", r.profile, "N", "tension change per element at t_end", ("x",))
                _ds(
                    s, "stations", r.stations, "m", "element centres near 0.25 L, 0.5 L, 0.7 L",
                    ("stations",),
                )  # fmt: skip
                _ds(
                    s, "history", r.history, "N", "tension change at the stations",
                    ("time", "stations"),
                )  # fmt: skip

        v, ml = res.vehicle, res.mass_limit
        g = f.create_group("vehicle")
        g.attrs.update(
            description="lowest frequency of a mass between two held spans",
            mass_matrix=v.mass_matrix,
            mu_L=v.mu_L,
            M=v.M,
        )
        P, K = ("positions",), ("elements_per_span",)
        _ds(g, "positions", v.positions, "1", "L1 / L", P)
        _ds(g, "elements_per_span", v.meshes, "1", "FE meshes", K)
        _ds(g, "exact", v.exact, "Hz", "root of M w^2 = EA k (cot k L1 + cot k L2)", P)
        _ds(g, "massless", v.massless, "Hz", "sqrt(EA L / (M L1 L2)) / 2 pi", P)
        _ds(
            g, "ours", v.ours, "Hz", "CableModel.natural_frequencies(k=1), (position, mesh)",
            P + K,
        )  # fmt: skip
        _ds(g, "observed_order", v.orders, "1", "fitted order in h per position", P)
        m = g.create_group("mass_limit")
        m.attrs.update(position=ml.position, elements=ml.elements)
        R = ("mu_L_over_M",)
        _ds(m, "mu_L_over_M", ml.ratios, "1", "cable mass over vehicle mass", R)
        _ds(m, "exact", ml.exact, "1", "f0 / f_exact - 1", R)
        _ds(m, "ours", ml.ours, "1", "f0 / f_FE - 1", R)

        g = f.create_group("tip_release")
        g.attrs["description"] = "tip-mass bar released from pretension vs modal series"
        for t in res.tips:
            s = g.create_group(t.mass_matrix)
            s.attrs.update(
                dt=t.dt,
                static=t.static,
                mass_matrix=t.mass_matrix,
                **{f"check_{k}": val for k, val in t.checks.items()},
            )
            E, J = ("elements",), ("modal_elements",)
            _ds(s, "time", t.time, "s", "output times", ("time",))
            _ds(s, "elements", t.meshes, "1", "meshes of the HHT runs", E)
            _ds(s, "exact", t.exact, "m", "tip displacement, modal series", ("time",))
            _ds(s, "ours", t.ours, "m", "tip displacement per mesh (mesh, time)", E + ("time",))
            _ds(s, "error", t.error, "1", "rms_t |u - series| / (T0 L / EA)", E)
            _ds(s, "error_max", t.error_max, "1", "max_t |u - series| / (T0 L / EA)", E)
            _ds(
                s, "modal_elements", t.modal_meshes, "1", "meshes of the exact-in-time solutions",
                J,
            )  # fmt: skip
            _ds(
                s, "error_semi_discrete", t.error_semi, "1", "rms_t |u - series| / (T0 L / EA)",
                J,
            )  # fmt: skip

        g = f.create_group("temporal_order")
        for o in res.orders:
            s = g.create_group(f"{o.problem}_alpha{o.alpha:g}")
            s.attrs.update(alpha=o.alpha, quantity=o.quantity, observed_order=o.order)
            _ds(s, "dt", o.dts, "s", "time steps", ("dt",))
            _ds(s, "error", o.error, o.unit, o.quantity, ("dt",))
            _ds(
                s, "dt_pair", o.dts[: len(o.differences)], "s",
                "the larger step dt_k of each pair (dt_k, dt_k+1) (none: no differences)",
                ("dt_pair",),
            )  # fmt: skip
            _ds(s, "differences", o.differences, o.unit, "|Q(dt_k) - Q(dt_k+1)|", ("dt_pair",))

        g = f.create_group("damping")
        for d in res.damping:
            s = g.create_group(f"alpha{d.alpha:.4f}")
            s.attrs.update(alpha=d.alpha, rho_inf=d.rho_inf, elements=d.elements)
            S = ("sample",)
            _ds(s, "dt", d.dts, "s", "time steps", ("dt",))
            _ds(s, "omega_dt", d.omega_dt, "1", "w_j dt of every mode and dt", S)
            _ds(s, "measured", d.measured, "1", "spectral radius fitted to the trajectory", S)
            _ds(s, "closed_form", d.closed, "1", "spectral radius of the amplification matrix", S)
            s["sample"].attrs["description"] = "one (mode, dt) pair"

        if res.control is not None:
            write_control(f, res.control)

        if res.planar is not None:
            write_planar(f, res.planar)

        g = f.create_group("table")
        rows = res.rows
        R = ("row",)
        _ds(g, "problem", np.array([r.problem for r in rows], dtype=object), "1", "problem", R)
        _ds(g, "quantity", np.array([r.quantity for r in rows], dtype=object), "1", "quantity", R)
        what = {
            "exact": "exact value",
            "ours": "our value",
            "error": "error: relative where 'relative', else absolute in 'unit'",
            "order": "observed order (NaN: none)",
            "expected": "expected order (NaN: none)",
        }
        for k, text in what.items():
            _ds(g, k, np.array([getattr(r, k) for r in rows], float), "1", text, R)
        _ds(g, "relative", np.array([r.relative for r in rows]), "1", "the error is relative", R)
        _ds(g, "unit", np.array([r.unit for r in rows], dtype=object), "1", "unit of the row", R)
        g["row"].attrs["description"] = "row of the printed table"
        g.attrs["description"] = (
            "error: relative where 'relative', else absolute in the "
            "quantity's unit; order: observed, expected beside it"
        )


# ----------------------------------------------------------------------------- table


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "-"
    return f"{x:.6g}" if 1e-3 <= abs(x) < 1e6 or x == 0 else f"{x:.4e}"


def table(rows: Sequence[Row]) -> str:
    """The printed table: problem, quantity, exact, ours, error, observed order."""
    head = ("problem", "quantity", "exact", "ours", "error", "order (expected)")
    body = []
    for r in rows:
        err = f"{r.error:+.2e}" + (" rel" if r.relative else "")
        order = (
            "-"
            if not np.isfinite(r.order)
            else (
                f"{r.order:.2f} ({r.expected:.3g})" if np.isfinite(r.expected) else f"{r.order:.2f}"
            )
        )
        body.append((r.problem, r.quantity, _fmt(r.exact), _fmt(r.ours), err, order))
    w = [max(len(x[i]) for x in [head, *body]) for i in range(6)]
    fmt = f"{{:<{w[0]}}}  {{:<{w[1]}}}  {{:>{w[2]}}}  {{:>{w[3]}}}  {{:>{w[4]}}}  {{:>{w[5]}}}"
    out = [fmt.format(*head), "  ".join("-" * x for x in w)]
    out += [fmt.format(*b) for b in body]
    return "\n".join(out)


def read_table(path: str | Path) -> list[Row]:
    """The table rows back from a study file (group ``table``)."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["table"]
        cols = {k: g[k][()] for k in g}
    return [
        Row(
            problem=cols["problem"][i].decode(),
            quantity=cols["quantity"][i].decode(),
            exact=float(cols["exact"][i]),
            ours=float(cols["ours"][i]),
            error=float(cols["error"][i]),
            relative=bool(cols["relative"][i]),
            order=float(cols["order"][i]),
            expected=float(cols["expected"][i]),
            unit=cols["unit"][i].decode(),
        )
        for i in range(len(cols["problem"]))
    ]


def markdown_table(rows: Sequence[Row]) -> str:
    """The table as Markdown (docs/verification.md)."""
    out = [
        "| problem | quantity | exact | ours | error | order (expected) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        err = f"{r.error:+.2e}" + (" rel" if r.relative else "")
        order = (
            ""
            if not np.isfinite(r.order)
            else (
                f"{r.order:.2f} ({r.expected:.3g})" if np.isfinite(r.expected) else f"{r.order:.2f}"
            )
        )
        q = r.quantity.replace("|", "\\|").strip()  # a bare | would split the cell
        out.append(f"| {r.problem} | {q} | {_fmt(r.exact)} | {_fmt(r.ours)} | {err} | {order} |")
    return "\n".join(out)


# ----------------------------------------------------------------------------- plots


def plot(path: str | Path, fig_dir: str | Path | None = None) -> list[Path]:
    """Figures from the study file ``path`` (not from memory): one PNG per problem."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig_dir = Path(fig_dir) if fig_dir is not None else path.parent
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs: list[Path] = []
    with h5py.File(path, "r") as f:
        # 1. wave transit
        g = f["wave"]
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
        mesh = sorted(g["mesh"], key=lambda k: g["mesh"][k].attrs["elements"])
        for k in mesh:
            s = g["mesh"][k]
            ax[0].plot(s["x"][()], s["profile"][()], lw=0.9, label=f"N = {s.attrs['elements']}")
        s = g["mesh"][mesh[-1]]
        c, dT, te = s.attrs["c"], s.attrs["step_exact"], s.attrs["t_end"]
        L = s.attrs["elements"] * s.attrs["h"]
        xe = np.linspace(0, L, 2001)
        ax[0].plot(xe, np.where(xe < c * te, dT, 0.0), "k--", lw=1.2, label="d'Alembert")
        xa = np.linspace(c * te - 6.0, c * te + 2.0, 400)
        ax[0].plot(
            xa,
            dT * airy_front(xa, s.attrs["h"], te, c, s.attrs["dispersion"]),
            "k:",
            lw=1.5,
            label=f"Airy model, N = {s.attrs['elements']}",
        )
        ax[0].set_xlim(c * te - 6.0, c * te + 2.0)
        ax[0].set_xlabel("distance from the pulley x [m]")
        ax[0].set_ylabel("T - T0 [N]")
        ax[0].set_title(
            f"tension front at t = {te * 1e3:.2f} ms (C = {s.attrs['courant']:g})", fontsize=10
        )
        ax[0].legend(fontsize=8)
        t = s["time"][()]
        for i, xs in enumerate(s["stations"][()]):
            ax[1].plot(t * 1e3, s["history"][:, i], lw=0.9, label=f"x = {xs:.1f} m")
            ax[1].axvline(xs / c * 1e3, color="k", ls=":", lw=0.8)
        ax[1].set_xlabel("t [ms]")
        ax[1].set_ylabel("T - T0 [N]")
        ax[1].set_title(
            f"tension at three stations, N = {s.attrs['elements']} (dotted: x / c)", fontsize=10
        )
        ax[1].legend(fontsize=8)
        h = np.array([g["mesh"][k].attrs["h"] for k in mesh])
        dl = np.array([g["mesh"][k].attrs["delay"] for k in mesh])
        pr = np.array([g["mesh"][k].attrs["delay_predicted"] for k in mesh])
        l1 = np.array([g["mesh"][k].attrs["l1"] for k in mesh])
        lf = np.array([g["mesh"][k].attrs["l1_front"] for k in mesh])
        lfa = np.array([g["mesh"][k].attrs["l1_front_airy"] for k in mesh])
        ax[2].loglog(
            h,
            np.abs(dl) * c,
            "o-",
            label=f"arrival delay at L/2, x c (slope {fitted_order(h, dl):.2f})",
        )
        ax[2].loglog(h, np.abs(pr) * c, "k--", lw=0.9, label="  Airy-front prediction")
        cr = g["courant"]
        for k in cr:
            ss = cr[k]
            ax[2].plot(ss.attrs["h"], abs(ss.attrs["delay"]) * c, "^", color="C3", ms=5)
            ax[2].plot(ss.attrs["h"], abs(ss.attrs["delay_predicted"]) * c, "_", color="k", ms=9)
        ax[2].plot(
            [],
            [],
            "^",
            color="C3",
            label="  the same at C = " + ", ".join(f"{cr[k].attrs['courant']:g}" for k in cr),
        )
        ax[2].loglog(
            h, l1, "s-", label=f"L1 error / step, whole span (slope {fitted_order(h, l1):.2f})"
        )
        ax[2].loglog(
            h,
            lf,
            "d-",
            label=f"L1 error / step, front +/- 4 widths (slope {fitted_order(h, lf):.2f})",
        )
        ax[2].loglog(h, lfa, "k:", lw=0.9, label="  Airy model")
        ax[2].set_xlabel("element length h [m]")
        ax[2].set_ylabel("m")
        ax[2].set_title(f"front errors vs h at C = {s.attrs['courant']:g}", fontsize=10)
        ax[2].set_ylim(top=ax[2].get_ylim()[1] * 40)  # room for the legend above the data
        ax[2].legend(fontsize=7, loc="upper left", ncol=1)
        figs.append(save_figure(fig, fig_dir / "verification_wave.png"))

        # 2. vehicle
        g = f["vehicle"]
        pos, ex, m0, ours = (g[k][()] for k in ("positions", "exact", "massless", "ours"))
        N = g["elements_per_span"][()]
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
        ax[0].plot(pos, ex, "ko", mfc="none", ms=8, label="exact (cable mass)")
        ax[0].plot(pos, m0, "k+", ms=8, label="massless cable")
        ax[0].plot(pos, ours[:, 0], "x", color="C3", label=f"ours, N = {N[0]} per span")
        ax[0].plot(pos, ours[:, -1], ".", color="C0", label=f"ours, N = {N[-1]} per span")
        mu_l, M = g.attrs["mu_L"], g.attrs["M"]
        ax[0].set_xlabel("vehicle position L1 / L")
        ax[0].set_ylabel("lowest frequency [Hz]")
        ax[0].set_title(f"M = {M:g} kg, cable {mu_l:.2f} kg", fontsize=10)
        ax[0].legend(fontsize=8)
        err = np.abs(ours / ex[:, None] - 1.0)
        for i in range(len(pos)):
            ax[1].loglog(N, err[i], "o-", lw=0.8, ms=3, label=f"L1/L = {pos[i]:.1f}")
        ax[1].loglog(N, err[:, 0].max() * (N / N[0]) ** -2.0, "k:", label="slope -2")
        ax[1].set_xlabel("elements per span N")
        ax[1].set_ylabel("|f_N / f_exact - 1|")
        ax[1].set_title(f"convergence ({g.attrs['mass_matrix']} mass)", fontsize=10)
        ax[1].legend(fontsize=7, ncol=2)
        m = g["mass_limit"]
        r = m["mu_L_over_M"][()]
        ax[2].loglog(r, m["exact"][()], "ko-", mfc="none", label="exact: f0 / f - 1")
        ax[2].loglog(
            r,
            m["ours"][()],
            "x",
            color="C3",
            ms=8,
            label=f"ours (N = {m.attrs['elements']}): f0 / f - 1",
        )
        ax[2].loglog(r, r / 6.0, "k:", label="mu L / (6 M)")
        ax[2].set_xlabel("cable mass / vehicle mass, mu L / M")
        ax[2].set_ylabel("relative error of the massless formula")
        ax[2].set_title(f"massless limit (L1/L = {m.attrs['position']:g})", fontsize=10)
        ax[2].legend(fontsize=8)
        figs.append(save_figure(fig, fig_dir / "verification_vehicle.png"))

        # 3. tip mass
        g = f["tip_release"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
        first = True
        for i, mm in enumerate(g):
            s = g[mm]
            t, ex, ours = s["time"][()], s["exact"][()], s["ours"][()]
            N, err = s["elements"][()], s["error"][()]
            if first:
                ax[0].plot(t * 1e3, ex * 1e3, "k-", lw=2.5, label="modal series (400 modes)")
                for j in (0, len(N) - 1):
                    ax[0].plot(
                        t * 1e3, ours[j] * 1e3, "--", lw=1.0, label=f"ours ({mm}), N = {N[j]}"
                    )
                first = False
            Ns, es = s["modal_elements"][()], s["error_semi_discrete"][()]
            col = f"C{i}"
            ax[1].loglog(
                N,
                err,
                "o-",
                color=col,
                label=f"{mm}, HHT dt = {s.attrs['dt']:g} s "
                f"(slope {-fitted_order(1.0 / N, err):.2f})",
            )
            ax[1].loglog(
                Ns,
                es,
                "s--",
                color=col,
                mfc="none",
                label=f"{mm}, exact in time (slope {-fitted_order(1.0 / Ns, es):.2f})",
            )
            ax[1].loglog(N, s["error_max"][()], "x:", color=col, label=f"{mm}, HHT, max over t")
        ax[1].loglog(Ns, es[0] * (Ns / Ns[0]) ** -2.0, "k:", label="slope -2")
        ax[0].set_xlabel("t [ms]")
        ax[0].set_ylabel("tip displacement [mm]")
        ax[0].set_title("tip-mass bar released from pretension", fontsize=10)
        ax[0].legend(fontsize=8)
        ax[1].set_xlabel("elements N")
        ax[1].set_ylabel("rms |u - series| / (T0 L / EA)")
        ax[1].set_title("error vs mesh", fontsize=10)
        ax[1].legend(fontsize=7)
        figs.append(save_figure(fig, fig_dir / "verification_tip_mass.png"))

        # 4. temporal order
        g = f["temporal_order"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
        for k in sorted(g):
            s = g[k]
            dt, e = s["dt"][()], s["error"][()]
            a = ax[0] if k.startswith("tip") else ax[1]
            a.loglog(
                dt,
                e,
                "o-",
                label=f"alpha = {s.attrs['alpha']:g} (order {s.attrs['observed_order']:.2f})",
            )
            if not k.startswith("tip"):
                a.loglog(
                    dt[:-1],
                    s["differences"][()],
                    "x:",
                    color=a.lines[-1].get_color(),
                    label="  successive differences",
                )
        for a, title in (
            (ax[0], "tip-mass bar, vs exact-in-time FE solution"),
            (ax[1], "towing loop (paper.toml), vs Richardson extrapolation"),
        ):
            ys = a.lines[0].get_ydata()
            x0 = a.lines[0].get_xdata()
            a.loglog(x0, ys[0] * (x0 / x0[0]) ** 2, "k:", label="slope 2")
            a.set_xlabel("dt [s]")
            a.set_title(title, fontsize=10)
            a.legend(fontsize=8)
        ax[0].set_ylabel("rms tip displacement error [m]")
        ax[1].set_ylabel("max vehicle speed error [m/s]")
        figs.append(save_figure(fig, fig_dir / "verification_time_order.png"))

        # 5. damping
        g = f["damping"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
        Wc = np.logspace(-2, 4.5, 400)
        for i, k in enumerate(sorted(g, key=lambda k: -g[k].attrs["alpha"])):
            s = g[k]
            al = s.attrs["alpha"]
            col = f"C{i}"
            ax[0].semilogx(Wc, spectral_radius(al, Wc), "-", color=col, lw=0.9)
            ax[0].semilogx(
                s["omega_dt"][()],
                s["measured"][()],
                ".",
                color=col,
                ms=4,
                label=f"alpha = {al:.3g}",
            )
            ax[0].axhline(s.attrs["rho_inf"], color=col, ls=":", lw=0.7)
            dev = np.abs(s["measured"][()] / s["closed_form"][()] - 1.0)
            ax[1].loglog(
                s["omega_dt"][()],
                np.maximum(dev, 1e-16),
                ".",
                color=col,
                ms=4,
                label=f"alpha = {al:.3g}",
            )
        ax[0].set_xlabel("omega dt")
        ax[0].set_ylabel("spectral radius")
        ax[0].set_title(
            "every mode of the string: fitted (dots), closed form (lines), limit (dotted)",
            fontsize=9,
        )
        ax[0].legend(fontsize=8)
        ax[1].set_xlabel("omega dt")
        ax[1].set_ylabel("|rho_fitted / rho_closed form - 1|")
        ax[1].set_title("fitted against closed form, every mode (floor 1e-16)", fontsize=10)
        ax[1].legend(fontsize=8)
        figs.append(save_figure(fig, fig_dir / "verification_damping.png"))

        # 6-9. drive control
        if "control" in f:
            figs += plot_control(f, fig_dir)
        if "planar" in f:
            figs += plot_planar(f, fig_dir)
    return figs


# ----------------------------------------------------------------------------- CLI


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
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
        prog="python -m studies.verification",
        description="Verification of the continuum model against exact solutions "
        "(docs/verification.md).",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="smaller meshes and fewer runs (about 20 s instead of 35 s, warm cache)",
    )
    p.add_argument(
        "--config",
        default="paper",
        help="the towing loop of problems 4 (the loop's temporal order) and 7-9 (the "
        "drive's control): a TOML file or a shipped config's name (default: %(default)s; "
        "docs/config.md); the other problems are exact solutions of their own systems",
    )
    p.add_overrides(
        "config override of that towing loop, e.g. cable.pretension=2500 (repeatable; the "
        "problems set the solver, output, drive, speed profile, model and mesh size keys "
        "themselves, which are refused)"
    )
    p.add_argument(
        "--out",
        default="data/results/verification.h5",
        help="HDF5 file, rewritten whole (default %(default)s); figures beside it",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_quiet()
    p.add_argument(
        "--no-planar",
        action="store_true",
        help="leave out the planar cable's problems",
    )
    a = p.parse_args(argv)
    try:
        kw = dict(out=a.out, overwrite=a.overwrite, progress=not a.quiet, config=a.config)
        kw["overrides"] = tuple(a.overrides)
        if a.no_planar:
            kw["planar"] = None
        vc = VerificationConfig.quick(**kw) if a.quick else VerificationConfig(**kw)
        check_new_output(vc.out, vc.overwrite)
        check_towing_loop(vc.config, vc.overrides)
    except USER_ERRORS as exc:
        return error(exc)
    report_on_interrupt(vc.out, run_by_run=False)
    try:
        res = run(vc)
    except Exception as exc:
        return error(f"{one_line(exc)} (nothing was written; {vc.out} is as it was)", EXIT_FAILED)
    print(table(res.rows))
    figs = plot(vc.out)
    print(f"\nwrote {vc.out} and {', '.join(str(f) for f in figs)}")
    print("wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in res.wall.items()))
    return 0
