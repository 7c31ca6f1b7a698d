"""The planar cable's part of the verification study (issue 10, verifications 1-7).

:class:`PlanarVerification` says what runs (a field of
:class:`~studies.verification.study.VerificationConfig`), :func:`run_planar` runs it,
:func:`planar_rows` makes its lines of the study's table, :func:`write_planar` writes the
group ``planar`` of the study file and :func:`plot_planar` draws its figures from the
file.  The problems:

* P1 static sag, P2 Ernst, P3 taut string, P5 Irvine, and the rig's numbers
  (:mod:`~studies.verification.planar_statics`: static solves and eigenproblems);
* P4 the moving string (Wickert & Mote) and its approach to the critical speed, P7 the
  transport damping (:mod:`~studies.verification.planar_moving`: free vibrations in the
  compiled time loop);
* P6 parametric resonance (:mod:`~studies.verification.planar_parametric`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studies.exact.planar import ernst_modulus
from studies.figures import save_figure
from studies.verification.common import Row, fitted_order
from studies.verification.planar_moving import MovingRun, moving_string
from studies.verification.planar_parametric import ParametricRun, parametric_run
from studies.verification.planar_statics import (
    CatenaryResult,
    ErnstResult,
    IrvineResult,
    RigResult,
    TautResult,
    catenary_sag,
    ernst_slopes,
    irvine_modes,
    rig_numbers,
    taut_modes,
)

__all__ = [
    "PlanarVerification",
    "PlanarResults",
    "run_planar",
    "planar_rows",
    "write_planar",
    "plot_planar",
    "lumped_moving_dispersion",
]


def lumped_moving_dispersion(n: int | np.ndarray, elements: int, speed_ratio: float):
    """Leading relative frequency error of the moving string's mode n on N material-node
    elements with lumped mass: ``-(k h)^2 / 24 (1 + 6 v^2 + v^4) / (1 - v^2)``, k = n pi / L,
    v = V / c (docs/verification.md, planar problem 4)."""
    v2 = speed_ratio**2
    return -((np.asarray(n) * math.pi / elements) ** 2) / 24.0 * (1 + 6 * v2 + v2 * v2) / (1 - v2)


@dataclass(frozen=True, kw_only=True)
class PlanarVerification:
    """What the planar part runs; :meth:`quick` gives the short version."""

    catenary_cases: tuple[tuple[float, float], ...] = ((3500.0, 0.0), (1500.0, 0.0), (1500.0, 0.5))
    catenary_meshes: tuple[int, ...] = (16, 32, 64, 128, 256)
    ernst_tensions: tuple[float, ...] = (1000.0, 1500.0, 2000.0, 3000.0, 3500.0, 4000.0, 5000.0)
    ernst_mesh: int = 128
    taut_meshes: tuple[int, ...] = (8, 16, 32, 64)
    irvine_lambda2: tuple[float, ...] = (0.5, 4.0, 20.0, 4 * math.pi**2, 100.0, 400.0)
    irvine_mesh: int = 128
    moving_speeds: tuple[float, ...] = (0.0, 0.3, 0.66)  # V / c
    moving_meshes: tuple[int, ...] = (32, 64, 128)
    moving_mass_matrices: tuple[str, ...] = ("lumped", "average")
    moving_periods: float = 4.0  # of the first mode
    moving_steps: int = 400  # per period of the third mode
    moving_courant: float = 0.05  # V dt / h
    critical_speeds: tuple[float, ...] = (0.8, 0.9, 0.95)
    critical_meshes: tuple[int, ...] = (32, 64)
    critical_periods: float = 2.0
    parametric_eps: float = 0.1
    # Omega / (2 omega_1) - 1 in units of eps: inside the tongue for |x| < 1/4
    parametric_detunings: tuple[float, ...] = (
        -0.5,
        -0.375,
        -0.2,
        -0.125,
        0.0,
        0.125,
        0.2,
        0.375,
        0.5,
    )
    parametric_mesh: int = 64
    parametric_periods: int = 40
    transport_meshes: tuple[int, ...] = (32, 64, 128)
    transport_speed: float = 0.1
    transport_periods: float = 50.0
    transport_steps: int = 100
    rig_pretensions: tuple[float, ...] = (1500.0, 3500.0)
    rig_mesh: int = 64

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"planar.{name} = {getattr(self, name)!r}: must be {allowed}")

        for name in ("catenary_meshes", "taut_meshes", "moving_meshes", "transport_meshes"):
            m = getattr(self, name)
            check(len(m) >= 2 and min(m) >= 4, name, "at least two meshes of >= 4 elements")
        check(
            all(0.0 <= v < 1.0 for v in self.moving_speeds + self.critical_speeds),
            "moving_speeds",
            "V / c in [0, 1)",
        )
        check(
            set(self.moving_mass_matrices) <= {"lumped", "consistent", "average"},
            "moving_mass_matrices",
            "'lumped', 'consistent' or 'average'",
        )
        check(0.0 < self.parametric_eps < 1.0, "parametric_eps", "in (0, 1)")
        check(0.0 < self.moving_courant <= 0.5, "moving_courant", "in (0, 0.5]")

    @classmethod
    def quick(cls, **kw) -> PlanarVerification:
        q = dict(
            catenary_cases=((3500.0, 0.0), (1500.0, 0.5)),
            catenary_meshes=(16, 32, 64),
            ernst_tensions=(1000.0, 1500.0, 3500.0, 5000.0),
            ernst_mesh=64,
            taut_meshes=(8, 16, 32),
            irvine_lambda2=(0.5, 4 * math.pi**2, 100.0),
            irvine_mesh=64,
            moving_meshes=(32, 64),
            moving_periods=3.0,
            moving_courant=0.1,
            critical_speeds=(0.9,),
            critical_meshes=(32, 64),
            parametric_detunings=(-0.375, -0.125, 0.0, 0.125, 0.375),
            parametric_mesh=32,
            parametric_periods=30,
            transport_meshes=(32, 64),
            transport_periods=20.0,
            rig_pretensions=(3500.0,),
            rig_mesh=32,
        )
        return cls(**(q | kw))

    def n_tasks(self) -> int:
        return (
            len(self.catenary_cases)
            + 1  # Ernst
            + 1  # taut
            + 1  # Irvine
            + len(self.moving_speeds) * len(self.moving_meshes) * len(self.moving_mass_matrices)
            + 1  # the time-step check
            + len(self.critical_speeds) * len(self.critical_meshes) * 2
            + len(self.parametric_detunings)
            + len(self.transport_meshes)
            + 1  # linear transfer
            + 1  # rig
        )


@dataclass
class PlanarResults:
    catenary: list[CatenaryResult] = field(default_factory=list)
    ernst: ErnstResult | None = None
    taut: TautResult | None = None
    irvine: IrvineResult | None = None
    moving: list[MovingRun] = field(default_factory=list)
    dt_check: list[MovingRun] = field(default_factory=list)  # (dt, dt / 2)
    critical: list[MovingRun] = field(default_factory=list)
    parametric: list[ParametricRun] = field(default_factory=list)
    transport: list[MovingRun] = field(default_factory=list)
    transport_linear: MovingRun | None = None
    rig: RigResult | None = None
    wall: dict[str, float] = field(default_factory=dict)


def run_planar(
    pv: PlanarVerification,
    tick: Callable[[], None] = lambda: None,
    stage: Callable[[str], None] = lambda s: None,
) -> PlanarResults:
    """Run the planar problems (``tick`` after each run, ``stage`` names each problem)."""
    import time

    res = PlanarResults()
    t0 = time.perf_counter()
    stage("planar statics")
    for T0, ang in pv.catenary_cases:
        res.catenary.append(catenary_sag(T0, ang, pv.catenary_meshes))
        tick()
    res.ernst = ernst_slopes(pv.ernst_tensions, pv.ernst_mesh)
    tick()
    res.taut = taut_modes(pv.taut_meshes)
    tick()
    res.irvine = irvine_modes(pv.irvine_lambda2, pv.irvine_mesh)
    tick()
    res.rig = rig_numbers(pv.rig_pretensions, pv.rig_mesh)
    tick()
    res.wall["planar_statics"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    stage("moving string")
    kw = dict(
        periods=pv.moving_periods,
        steps_per_period=pv.moving_steps,
        transport_courant=pv.moving_courant,
    )
    for mm in pv.moving_mass_matrices:
        for v in pv.moving_speeds:
            for n in pv.moving_meshes:
                res.moving.append(moving_string(n, v, mass_matrix=mm, tick=tick, **kw))
    n_mid = pv.moving_meshes[len(pv.moving_meshes) // 2]
    v_mid = pv.moving_speeds[len(pv.moving_speeds) // 2]
    for steps in (pv.moving_steps, 2 * pv.moving_steps):
        res.dt_check.append(
            moving_string(
                n_mid,
                v_mid,
                periods=pv.moving_periods,
                steps_per_period=steps,
                transport_courant=1.0,  # the step set by the modes alone, halved
            )
        )
    tick()
    for mm in ("lumped", "average"):
        for v in pv.critical_speeds:
            for n in pv.critical_meshes:
                res.critical.append(
                    moving_string(
                        n,
                        v,
                        modes=(1,),
                        periods=pv.critical_periods,
                        mass_matrix=mm,
                        transport_courant=2 * pv.moving_courant,
                        tick=tick,
                    )
                )
    res.wall["planar_moving"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    stage("parametric resonance")
    for d in pv.parametric_detunings:
        res.parametric.append(
            parametric_run(
                pv.parametric_mesh,
                d * pv.parametric_eps,
                eps=pv.parametric_eps,
                periods=pv.parametric_periods,
                tick=tick,
            )
        )
    res.wall["planar_parametric"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    stage("transport damping")
    tkw = dict(
        modes=(1,),
        periods=pv.transport_periods,
        steps_per_period=pv.transport_steps,
        transport_courant=1.0,
    )
    for n in pv.transport_meshes:
        res.transport.append(moving_string(n, pv.transport_speed, tick=tick, **tkw))
    res.transport_linear = moving_string(
        pv.transport_meshes[len(pv.transport_meshes) // 2],
        pv.transport_speed,
        overrides=('mesh.transverse_transfer="linear"',),
        tick=tick,
        **tkw,
    )
    res.wall["planar_transport"] = time.perf_counter() - t1
    return res


# ------------------------------------------------------------------------------ table


def _row(
    problem, quantity, exact, ours, error, relative=True, order=math.nan, expected=math.nan, unit=""
):
    return Row(
        problem,
        quantity,
        float(exact),
        float(ours),
        float(error),
        relative,
        float(order),
        float(expected),
        unit,
    )


def planar_rows(res: PlanarResults) -> list:
    """The planar lines of the study's table (:class:`~studies.verification.common.Row`)."""
    rows = []
    for c in res.catenary:
        e, o, N = c.errors, c.orders, int(c.meshes[-1])
        case = f"T0={c.pretension:g} N, chord angle {c.angle:g}, N={N}"
        rows.append(
            _row(
                "P1 catenary",
                f"sag [m], {case}",
                c.sag_exact,
                c.sag[-1],
                e[-1, 0],
                order=o[0],
                expected=2,
                unit="m",
            )
        )
        rows.append(
            _row(
                "P1 catenary",
                f"end tension at A [N], {case}",
                c.tension_start_exact,
                c.tension_start[-1],
                e[-1, 1],
                order=o[1],
                expected=2,
                unit="N",
            )
        )
    er = res.ernst
    for k, T in enumerate(er.tensions):
        rows.append(
            _row(
                "P2 Ernst",
                f"static slope [N/m], H={T:g} N (sag/L={er.sag_ratio[k]:.4f}), N={er.elements}",
                er.exact[k],
                er.model[k],
                er.model[k] / er.exact[k] - 1,
                unit="N/m",
            )
        )
    c_max = float(np.max(np.abs(er.ernst / er.exact - 1) / er.sag_ratio**2))
    rows.append(
        _row(
            "P2 Ernst",
            "Ernst vs exact slope: max |err| / (sag/L)^2 over the tensions",
            0.0,
            c_max,
            c_max,
            relative=False,
            order=fitted_order(er.sag_ratio, er.ernst / er.exact - 1),
            expected=2,
        )
    )
    ta = res.taut
    for k, n in enumerate(ta.modes):
        rows.append(
            _row(
                "P3 taut string",
                f"f{n} [Hz], T=3500 N, lumped, N={ta.meshes[-1]}",
                ta.exact[k],
                ta.ours[-1, k],
                ta.errors[-1, k],
                order=ta.orders[k],
                expected=2,
                unit="Hz",
            )
        )
    # P4: the moving string
    for mm in sorted(
        {r.mass_matrix for r in res.moving}, key=["lumped", "average", "consistent"].index
    ):
        for v in sorted({r.speed_ratio for r in res.moving}):
            runs = sorted(
                (r for r in res.moving if r.mass_matrix == mm and r.speed_ratio == v),
                key=lambda r: r.elements,
            )
            h = np.array([r.h for r in runs])
            fine = runs[-1]
            # lumped (and consistent) mass: O(h^2); the average mass cancels the h^2 term
            # of the string's dispersion (O(h^4) at rest), no prediction when moving
            expected = 2.0 if mm != "average" else (4.0 if v == 0 else math.nan)
            for k, n in enumerate(fine.modes):
                err = np.array([r.errors[k] for r in runs])
                rows.append(
                    _row(
                        "P4 moving string",
                        f"f{n} [Hz], v/c={v:g}, {mm}, N={fine.elements}",
                        fine.exact[k] / (2 * math.pi),
                        fine.semi_discrete[k] / (2 * math.pi),
                        fine.errors[k],
                        order=fitted_order(h, err),
                        expected=expected,
                        unit="Hz",
                    )
                )
            if mm == "lumped":
                pred = lumped_moving_dispersion(fine.modes, fine.elements, v)
                for k, n in enumerate(fine.modes):
                    rows.append(
                        _row(
                            "P4 moving string",
                            f"  f{n} error vs -(kh)^2/24 (1+6v^2+v^4)/(1-v^2), v/c={v:g}, "
                            f"N={fine.elements}",
                            pred[k],
                            fine.errors[k],
                            fine.errors[k] / pred[k] - 1,
                        )
                    )
            if v > 0:
                for k, n in enumerate(fine.modes):
                    perr = np.array([r.phase_errors[k] for r in runs])
                    rows.append(
                        _row(
                            "P4 moving string",
                            f"  phase of psi{n}(0.7L)/psi{n}(0.3L) [rad], v/c={v:g}, {mm}, "
                            f"N={fine.elements}",
                            np.angle(fine.ratio_exact[k]),
                            np.angle(fine.ratio[k]),
                            perr[-1],
                            relative=False,
                            order=fitted_order(h, perr),
                            expected=2,
                            unit="rad",
                        )
                    )
    a, b = res.dt_check
    d = float(a.semi_discrete[0] / b.semi_discrete[0] - 1)
    rows.append(
        _row(
            "P4 moving string",
            f"f1 left by the atan map: steps x2, v/c={a.speed_ratio:g}, N={a.elements} "
            f"(raw {a.measured[0] / b.measured[0] - 1:+.1e})",
            0.0,
            d,
            d,
            relative=False,
        )
    )
    for mm in ("lumped", "average"):
        for v in sorted({r.speed_ratio for r in res.critical}):
            runs = sorted(
                (r for r in res.critical if r.mass_matrix == mm and r.speed_ratio == v),
                key=lambda r: r.elements,
            )
            fine = runs[-1]
            rows.append(
                _row(
                    "P4 critical speed",
                    f"f1 [Hz], v/c={v:g} (1 - v^2/c^2 = {1 - v * v:.4f}), {mm}, N={fine.elements}",
                    fine.exact[0] / (2 * math.pi),
                    fine.semi_discrete[0] / (2 * math.pi),
                    fine.errors[0],
                    order=fitted_order([r.h for r in runs], [r.errors[0] for r in runs]),
                    expected=2,
                    unit="Hz",
                )
            )
    ir = res.irvine
    for k, l2 in enumerate(ir.lambda2):
        for j in (0, 1):
            rows.append(
                _row(
                    "P5 Irvine",
                    f"symmetric f{j + 1} [Hz], lambda^2={l2:.3g}, N={ir.elements}"
                    + (
                        " (first mode antisymmetric)"
                        if j == 0 and not ir.first_symmetric[k]
                        else ""
                    ),
                    ir.symmetric_exact[k, j],
                    ir.symmetric[k, j],
                    ir.symmetric[k, j] / ir.symmetric_exact[k, j] - 1,
                    unit="Hz",
                )
            )
    for p in res.parametric:
        x = p.detuning / p.eps
        where = "inside" if p.inside else "outside"
        q = (
            f"growth rate [1/s], Omega/(2 w1) - 1 = {x:+.3g} eps ({where}), eps={p.eps:g}, "
            f"N={p.elements}"
        )
        if p.growth_floquet > 1e-9 * p.omega1:  # inside the exact tongue
            rows.append(
                _row(
                    "P6 parametric",
                    q,
                    p.growth_floquet,
                    p.growth,
                    p.growth / p.growth_floquet - 1,
                    unit="1/s",
                )
            )
        else:
            rows.append(
                _row("P6 parametric", q, 0.0, p.growth, p.growth, relative=False, unit="1/s")
            )
    inside = [p for p in res.parametric if p.growth_floquet_mesh > 1e-9 * p.omega1]
    if inside:
        dev = max(abs(p.growth / p.growth_floquet_mesh - 1) for p in inside)
        rows.append(
            _row(
                "P6 parametric",
                "growth rate vs Floquet with the mesh's own w1, worst inside the tongue",
                0.0,
                dev,
                dev,
                relative=False,
            )
        )
    worst = max(p.history_error for p in res.parametric)
    rows.append(
        _row(
            "P6 parametric",
            "q1(t) vs Mathieu with the mesh's w1, max |diff| / max |q1|, all runs",
            0.0,
            worst,
            worst,
            relative=False,
        )
    )
    mod = max(abs(p.modulation / p.eps - 1) for p in res.parametric)
    rows.append(
        _row(
            "P6 parametric",
            "tension modulation at the anchor / (eps T0), worst",
            1.0,
            1.0 + mod,
            mod,
        )
    )
    h = np.array([r.h for r in res.transport])
    z = np.array([r.damping[0] for r in res.transport])
    mid = res.transport[len(res.transport) // 2]
    rows.append(
        _row(
            "P7 transport",
            f"damping ratio, v/c={mid.speed_ratio:g}, cubic, N={mid.elements}, "
            f"{mid.time[-1] * mid.measured[0] / (2 * math.pi):.0f} periods",
            0.0,
            mid.damping[0],
            mid.damping[0],
            relative=False,
            order=fitted_order(h, z),
        )
    )
    lin = res.transport_linear
    rows.append(
        _row(
            "P7 transport",
            f"damping ratio, v/c={lin.speed_ratio:g}, linear transfer, N={lin.elements}",
            0.0,
            lin.damping[0],
            lin.damping[0],
            relative=False,
        )
    )
    rig = res.rig
    ernst = [
        ernst_modulus(1.0, 970.0 * 2.27e-4 * 9.81, 40.0, 6e9 * 2.27e-4, T0)
        for T0 in rig.pretensions
    ]
    for k, T0 in enumerate(rig.pretensions):
        rows.append(
            _row(
                "rig",
                f"upper-run sag [m] vs w L^2/(8 T0), T0={T0:g} N, N={rig.elements}",
                rig.parabola[k],
                rig.upper_sag[k],
                rig.upper_sag[k] / rig.parabola[k] - 1,
                unit="m",
            )
        )
        rows.append(
            _row(
                "rig",
                f"E_eq/E of a 40 m span in air vs Ernst's formula, T0={T0:g} N",
                ernst[k],
                rig.ernst_ratio[k],
                rig.ernst_ratio[k] / ernst[k] - 1,
            )
        )
        rows.append(
            _row(
                "rig",
                f"upper span f1 [Hz] in the loop, sagged vs without gravity, T0={T0:g} N",
                rig.upper_f1_taut[k],
                rig.upper_f1[k],
                rig.upper_f1[k] / rig.upper_f1_taut[k] - 1,
                unit="Hz",
            )
        )
    return rows


# ------------------------------------------------------------------------------ HDF5


def _moving_group(g, r: MovingRun) -> None:
    from studies.results import write_array

    g.attrs.update(
        elements=r.elements,
        speed_ratio=r.speed_ratio,
        mass_matrix=r.mass_matrix,
        c=r.c,
        V=r.V,
        L=r.L,
        dt=r.dt,
        remeshes=r.remeshes,
    )
    co = {"time": (r.time, "s"), "mode": (r.modes, "1"), "station": (r.stations, "m")}
    write_array(g, "amplitude", np.abs(r.z), "m", "|z_n|: modal amplitude", ("time", "mode"), co)
    write_array(
        g,
        "phase",
        np.unwrap(np.angle(r.z), axis=0),
        "rad",
        "arg z_n (unwrapped)",
        ("time", "mode"),
        co,
    )
    write_array(
        g,
        "station_w",
        r.station_w,
        "m",
        "transverse displacement at the stations",
        ("time", "station"),
        co,
    )
    write_array(
        g, "exact", r.exact, "rad/s", "Wickert & Mote n pi c/L (1 - v^2/c^2)", ("mode",), co
    )
    write_array(
        g, "measured", r.measured, "rad/s", "phase slope of z_n (fully discrete)", ("mode",), co
    )
    write_array(
        g, "semi_discrete", r.semi_discrete, "rad/s", "(2/dt) tan(measured dt/2)", ("mode",), co
    )
    write_array(
        g, "damping", r.damping, "1", "damping ratio from the decay of |z_n|", ("mode",), co
    )
    write_array(
        g,
        "ratio_phase",
        np.angle(r.ratio),
        "rad",
        "arg of the fitted amplitude ratio station 2 / 1",
        ("mode",),
        co,
    )
    write_array(
        g,
        "ratio_phase_exact",
        np.angle(r.ratio_exact),
        "rad",
        "arg psi_n(x2)/psi_n(x1)",
        ("mode",),
        co,
    )
    write_array(g, "ratio_modulus", np.abs(r.ratio), "1", "|ratio| station 2 / 1", ("mode",), co)
    write_array(
        g, "ratio_modulus_exact", np.abs(r.ratio_exact), "1", "|psi_n(x2)/psi_n(x1)|", ("mode",), co
    )


def write_planar(f, res: PlanarResults) -> None:
    """Group ``planar`` of the study file (layout: docs/verification.md, Output file)."""
    from studies.results import write_array

    P = f.create_group("planar")
    P.attrs["description"] = "planar cable (issue 10): verifications 1-7 and the rig"
    P.attrs["wall_time"] = str(res.wall)
    for c in res.catenary:
        g = P.create_group(f"catenary/T{c.pretension:g}_angle{c.angle:g}")
        g.attrs.update(
            pretension=c.pretension,
            angle=c.angle,
            sag_exact=c.sag_exact,
            tension_start_exact=c.tension_start_exact,
            tension_end_exact=c.tension_end_exact,
            lambda2=c.lambda2,
        )
        co = {"elements": (c.meshes, "1")}
        write_array(g, "sag", c.sag, "m", "largest distance below the chord", ("elements",), co)
        write_array(g, "tension_start", c.tension_start, "N", "end tension at A", ("elements",), co)
        write_array(g, "tension_end", c.tension_end, "N", "end tension at B", ("elements",), co)
    er = res.ernst
    g = P.create_group("ernst")
    g.attrs.update(elements=er.elements, length=er.length)
    co = {"tension": (er.tensions, "N")}
    write_array(
        g, "sag_ratio", er.sag_ratio, "1", "sag / L of the exact catenary", ("tension",), co
    )
    write_array(
        g, "model", er.model, "N/m", "condensed static stiffness of the model", ("tension",), co
    )
    write_array(g, "exact", er.exact, "N/m", "exact catenary slope dH/dlx", ("tension",), co)
    write_array(g, "ernst", er.ernst, "N/m", "Ernst: E_eq A / L", ("tension",), co)
    ta = res.taut
    g = P.create_group("taut")
    g.attrs["mass_matrix"] = ta.mass_matrix
    co = {"elements": (ta.meshes, "1"), "mode": (ta.modes, "1")}
    write_array(g, "frequency", ta.ours, "Hz", "transverse frequencies", ("elements", "mode"), co)
    write_array(g, "exact", ta.exact, "Hz", "n c / (2L)", ("mode",), co)
    ir = res.irvine
    g = P.create_group("irvine")
    g.attrs.update(elements=ir.elements, sag_ratio=ir.sag_ratio)
    co = {"case": (ir.target, "1"), "k": (np.array([1, 2]), "1")}
    write_array(
        g,
        "lambda2",
        ir.lambda2,
        "1",
        "Irvine's lambda^2 of the model's static state",
        ("case",),
        co,
    )
    write_array(g, "symmetric", ir.symmetric, "Hz", "first two symmetric modes", ("case", "k"), co)
    write_array(
        g,
        "symmetric_exact",
        ir.symmetric_exact,
        "Hz",
        "Irvine: tan x = x - 4 x^3 / lambda^2",
        ("case", "k"),
        co,
    )
    write_array(
        g, "antisymmetric", ir.antisymmetric, "Hz", "first antisymmetric mode", ("case",), co
    )
    write_array(
        g,
        "antisymmetric_exact",
        ir.antisymmetric_exact,
        "Hz",
        "taut string's second mode",
        ("case",),
        co,
    )
    write_array(
        g,
        "first_symmetric",
        ir.first_symmetric.astype(np.int8),
        "1",
        "1 if the lowest mode is symmetric",
        ("case",),
        co,
    )
    for label, runs in (
        ("moving", res.moving),
        ("dt_check", res.dt_check),
        ("critical", res.critical),
        ("transport", res.transport),
    ):
        for k, r in enumerate(runs):
            name = f"{label}/{r.mass_matrix}_v{r.speed_ratio:g}_N{r.elements:04d}"
            if label == "dt_check":
                name += f"_{k}"
            _moving_group(P.create_group(name), r)
    if res.transport_linear is not None:
        _moving_group(P.create_group("transport_linear"), res.transport_linear)
    g = P.create_group("parametric")
    for p in res.parametric:
        s = g.create_group(f"detuning{p.detuning / p.eps:+.4g}eps")
        s.attrs.update(
            elements=p.elements,
            eps=p.eps,
            detuning=p.detuning,
            omega1=p.omega1,
            omega1_mesh=p.omega1_mesh,
            Omega=p.Omega,
            dt=p.dt,
            growth=p.growth,
            multiplier=p.multiplier,
            growth_floquet=p.growth_floquet,
            growth_floquet_mesh=p.growth_floquet_mesh,
            growth_first_order=p.growth_first_order,
            modulation=p.modulation,
            modulation_end=p.modulation_end,
        )
        co = {"time": (p.time, "s")}
        write_array(
            s, "q1", p.q1, "m", "first-mode coordinate (2/L) int w sin(pi x/L) dx", ("time",), co
        )
        write_array(s, "dq1", p.dq1, "m/s", "its rate", ("time",), co)
        write_array(
            s,
            "q1_mathieu",
            p.q1_mathieu,
            "m",
            "Mathieu's equation with the mesh's omega_1",
            ("time",),
            co,
        )
        write_array(
            s, "tension_start", p.tension_start, "N", "tension at the anchor", ("time",), co
        )
        write_array(
            s, "tension_end", p.tension_end, "N", "tension at the moving end", ("time",), co
        )
    rig = res.rig
    g = P.create_group("rig")
    g.attrs["elements"] = rig.elements
    co = {"pretension": (rig.pretensions, "N")}
    for name, unit, desc in (
        ("upper_sag", "m", "sag of the upper run at rest"),
        ("parabola", "m", "w L^2 / (8 T0)"),
        ("lower_sag", "m", "sag of span a (negative: bowed up, it floats)"),
        ("vehicle_reaction", "N", "reaction on the held vehicle"),
        ("upper_f1", "Hz", "upper span's first transverse mode, sagged loop"),
        ("upper_f1_taut", "Hz", "the same without gravity"),
        ("ernst_ratio", "1", "E_eq / E of a 40 m span in air"),
    ):
        write_array(g, name, getattr(rig, name), unit, desc, ("pretension",), co)


# ----------------------------------------------------------------------------- plots


def plot_planar(f, fig_dir: Path) -> list[Path]:
    """Figures of the group ``planar`` of the open study file ``f``."""
    import matplotlib.pyplot as plt

    from studies.exact.planar import (
        irvine_symmetric_root,
        mathieu_growth_rate,
        mathieu_multiplier,
    )

    figs = []
    P = f["planar"]
    # statics and modes
    fig, ax = plt.subplots(1, 4, figsize=(18, 4.3), constrained_layout=True)
    for k in P["catenary"]:
        g = P["catenary"][k]
        N = g["elements"][()]
        ax[0].loglog(
            40 / N,
            np.abs(g["sag"][()] / g.attrs["sag_exact"] - 1),
            "o-",
            label=f"sag, T0={g.attrs['pretension']:g}, angle {g.attrs['angle']:g}",
        )
        ax[0].loglog(
            40 / N,
            np.abs(g["tension_start"][()] / g.attrs["tension_start_exact"] - 1),
            "x:",
            color=ax[0].lines[-1].get_color(),
        )
    ax[0].set_xlabel("h [m]")
    ax[0].set_ylabel("relative error (o sag, x end tension)")
    ax[0].set_title("P1 static sag vs elastic catenary", fontsize=10)
    ax[0].legend(fontsize=7)
    g = P["ernst"]
    s = g["sag_ratio"][()]
    ax[1].loglog(
        s,
        np.abs(g["model"][()] / g["exact"][()] - 1),
        "o-",
        label=f"model (N = {g.attrs['elements']}) / exact - 1",
    )
    ax[1].loglog(s, np.abs(g["ernst"][()] / g["exact"][()] - 1), "s--", label="Ernst / exact - 1")
    ax[1].set_xlabel("sag / L")
    ax[1].set_title("P2 force-extension slope, 1000..5000 N", fontsize=10)
    ax[1].legend(fontsize=8)
    g = P["taut"]
    N = g["elements"][()]
    fr, exf = g["frequency"][()], g["exact"][()]
    for j in range(fr.shape[1]):
        ax[2].loglog(40 / N, np.abs(fr[:, j] / exf[j] - 1), "o-", label=f"f{j + 1}")
    ax[2].loglog(40 / N, (np.pi / N) ** 2 / 24, "k:", label="(pi/N)^2/24")
    ax[2].set_xlabel("h [m]")
    ax[2].set_title("P3 taut string, lumped mass", fontsize=10)
    ax[2].legend(fontsize=8)
    g = P["irvine"]
    l2 = g["lambda2"][()]
    ax[3].semilogx(
        l2,
        g["symmetric"][:, 0] / g["antisymmetric_exact"][()] * 2,
        "o",
        label="ours, first symmetric / taut f1",
    )
    lc = np.logspace(np.log10(min(l2.min(), 0.3)), np.log10(max(l2.max(), 500.0)), 200)
    ax[3].semilogx(
        lc,
        [2 * irvine_symmetric_root(x) / np.pi for x in lc],
        "k-",
        lw=0.9,
        label="Irvine: 2 x1 / pi",
    )
    ax[3].axvline(4 * np.pi**2, color="k", ls=":", lw=0.8)
    ax[3].axhline(2.0, color="k", ls=":", lw=0.8)
    ax[3].set_xlabel("lambda^2")
    ax[3].set_title("P5 sagged cable, symmetric in-plane mode", fontsize=10)
    ax[3].legend(fontsize=8)
    figs.append(save_figure(fig, fig_dir / "verification_planar_static.png"))

    # moving string
    fig, ax = plt.subplots(1, 4, figsize=(18, 4.3), constrained_layout=True)
    runs = {}
    for k in P["moving"]:
        g = P["moving"][k]
        runs.setdefault((g.attrs["mass_matrix"], g.attrs["speed_ratio"]), []).append(g)
    for (mm, v), gs in sorted(runs.items()):
        gs.sort(key=lambda g: g.attrs["elements"])
        h = np.array([g.attrs["L"] / g.attrs["elements"] for g in gs])
        err = np.array([g["semi_discrete"][0] / g["exact"][0] - 1 for g in gs])
        col = f"C{sorted({v for _, v in runs}).index(v)}"
        ax[0].loglog(
            h,
            np.abs(err),
            "o-" if mm == "lumped" else "s--",
            color=col,
            label=f"f1, v/c={v:g}, {mm}",
        )
        if mm == "lumped":
            N = np.array([g.attrs["elements"] for g in gs])
            ax[0].loglog(h, np.abs(lumped_moving_dispersion(1, N, v)), ":", color=col, lw=0.8)
            perr = np.array(
                [
                    np.angle(np.exp(1j * (g["ratio_phase"][0] - g["ratio_phase_exact"][0])))
                    for g in gs
                ]
            )
            if v > 0:
                ax[2].loglog(h, np.abs(perr), "o-", color=col, label=f"mode 1, v/c={v:g}")
                perr3 = np.array(
                    [
                        np.angle(np.exp(1j * (g["ratio_phase"][-1] - g["ratio_phase_exact"][-1])))
                        for g in gs
                    ]
                )
                ax[2].loglog(
                    h,
                    np.abs(perr3),
                    "x--",
                    color=col,
                    label=f"mode {len(gs[0]['mode'])}, v/c={v:g}",
                )
    ax[0].set_xlabel("h [m]")
    ax[0].set_ylabel("|f1 / exact - 1|")
    ax[0].set_title("P4 moving string: first mode (dotted: lumped prediction)", fontsize=9)
    ax[0].legend(fontsize=7)
    vv = np.linspace(0, 1, 200)
    ax[1].plot(vv, 1 - vv**2, "k-", label="exact 1 - v^2/c^2")
    for grp in ("moving", "critical"):
        for k in P[grp]:
            g = P[grp][k]
            w0 = np.pi * g.attrs["c"] / g.attrs["L"]
            ax[1].plot(
                g.attrs["speed_ratio"],
                g["semi_discrete"][0] / w0,
                "o" if g.attrs["mass_matrix"] == "lumped" else "s",
                mfc="none",
                color="C0" if g.attrs["mass_matrix"] == "lumped" else "C3",
                ms=5,
            )
    ax[1].plot([], [], "o", mfc="none", color="C0", label="ours, lumped")
    ax[1].plot([], [], "s", mfc="none", color="C3", label="ours, average")
    ax[1].set_xlabel("v / c")
    ax[1].set_ylabel("omega_1 / (pi c / L)")
    ax[1].set_title("P4 first mode up to the critical speed", fontsize=10)
    ax[1].legend(fontsize=8)
    ax[2].set_xlabel("h [m]")
    ax[2].set_ylabel("|phase error| [rad]")
    ax[2].set_title("P4 complex mode shape: arg psi(0.7L)/psi(0.3L), lumped", fontsize=9)
    ax[2].legend(fontsize=7)
    T = P["transport"]
    gs = sorted((T[k] for k in T), key=lambda g: g.attrs["elements"])
    h = np.array([g.attrs["L"] / g.attrs["elements"] for g in gs])
    ax[3].loglog(h, [abs(g["damping"][0]) for g in gs], "o-", label="cubic transfer")
    if "transport_linear" in P:
        g = P["transport_linear"]
        ax[3].loglog(
            g.attrs["L"] / g.attrs["elements"], abs(g["damping"][0]), "rs", label="linear transfer"
        )
    ax[3].axhline(1e-5, color="k", ls=":", lw=0.8, label="issue 10 bound at N = 64")
    ax[3].set_xlabel("h [m]")
    ax[3].set_ylabel("|damping ratio|")
    ax[3].set_title(f"P7 transport damping, v/c = {gs[0].attrs['speed_ratio']:g}", fontsize=10)
    ax[3].legend(fontsize=8)
    figs.append(save_figure(fig, fig_dir / "verification_planar_moving.png"))

    # parametric resonance
    G = P["parametric"]
    gs = sorted((G[k] for k in G), key=lambda g: g.attrs["detuning"])
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.5), constrained_layout=True)
    w1, eps = gs[0].attrs["omega1"], gs[0].attrs["eps"]
    x = np.linspace(-0.6 * eps, 0.6 * eps, 241)
    Om = 2 * w1 * (1 + x)
    fl = [np.log(mathieu_multiplier(w1, eps, o)) * o / (2 * np.pi) for o in Om]
    ax[0].plot(x / eps, fl, "k-", label="Floquet (exact)")
    ax[0].plot(x / eps, [mathieu_growth_rate(w1, eps, o) for o in Om], "k:", label="first order")
    ax[0].plot(
        [g.attrs["detuning"] / eps for g in gs],
        [g.attrs["growth"] for g in gs],
        "o",
        color="C3",
        label=f"ours, N = {gs[0].attrs['elements']}",
    )
    for e in (-0.25, 0.25):
        ax[0].axvline(e, color="k", ls="--", lw=0.7)
    ax[0].set_xlabel("(Omega / (2 omega_1) - 1) / eps")
    ax[0].set_ylabel("growth rate [1/s]")
    ax[0].set_title(
        f"P6 principal tongue, eps = {eps:g} (dashed: 2 omega_1 (1 -+ eps/4))", fontsize=10
    )
    ax[0].legend(fontsize=8)
    for g in (gs[len(gs) // 2], gs[-1]):
        t = g["time"][()]
        ax[1].plot(
            t, g["q1"][()] * 1e3, lw=0.8, label=f"ours, {g.attrs['detuning'] / eps:+.3g} eps"
        )
        ax[1].plot(t, g["q1_mathieu"][()] * 1e3, "k:", lw=0.8)
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("first-mode coordinate q1 [mm]")
    ax[1].set_title(
        "inside and outside the tongue (dotted: Mathieu with the mesh's omega_1)", fontsize=9
    )
    ax[1].legend(fontsize=8)
    figs.append(save_figure(fig, fig_dir / "verification_planar_parametric.png"))
    return figs
