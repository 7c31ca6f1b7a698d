"""Campbell diagram of the towing loop: the spans' transverse and the loop's axial natural
frequencies against vehicle position and transport speed, with the drive's excitation.

    python -m studies.campbell            # T0 = 1500 and 3500 N, 32 elements per span
    python -m studies.campbell --quick    # fewer positions, 16 elements per span

At each vehicle position (``tank.vehicle_start``) the planar loop's static state is
solved and its small vibrations about it (:func:`fem.planar_static.natural_modes`) are
sorted by where their kinetic energy is: a mode with more than half of it in one span's
transverse motion is that span's transverse mode (n = 1, 2, ... in order of frequency);
the axial frequencies are the axial model's (:meth:`fem.cable_model.CableModel.
natural_frequencies`).  Transport speed V moves the frequencies as docs/theory.md 5.10
derives: the upper run, between two tangent points fixed in space, by the factor
(1 - V^2/c^2) of Wickert and Mote (c^2 = T / (mu + m_a) of the span, m_a its added mass
under water, theory 5.12; verified in
docs/verification.md, planar problem 4); spans a and b, between a tangent point and the
vehicle (a material point), not at all at their current length (a wave's round trip takes
2 l / c with l the mean length over it); the axial modes by O(V^2 / c_axial^2) ~ 3e-6.

Excitation: the drive's (the loop's first axial mode, from the axial model at each
position, and the speed profile's cosine ramp, 1 / (2 ramp_time)) and twice each.  A
crossing is marked where a transverse frequency f_n equals an excitation frequency f_e
(direct resonance) or half of one (f_e = 2 f_n: the principal parametric resonance of
docs/verification.md, planar problem 6).

Writes ``data/results/campbell.h5`` (a group per pretension, named dimensions) and
``campbell.png`` beside it, and prints the crossings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem import config as config_mod
from studies.cli import interruptible
from studies.figures import save_figure

__all__ = [
    "CampbellConfig",
    "CampbellResult",
    "classify_modes",
    "loop_frequencies",
    "crossings",
    "run",
    "write",
    "plot",
    "main",
]

SPANS = ("b", "a", "upper")


@dataclass(frozen=True, kw_only=True)
class CampbellConfig:
    base: str = "paper"
    pretensions: tuple[float, ...] = (1500.0, 3500.0)  # N
    positions: tuple[float, ...] = tuple(np.linspace(1.0, 39.0, 20).tolist())  # m from W2
    speeds: tuple[float, ...] = tuple(np.linspace(0.0, 4.0, 9).tolist())  # m/s
    speed_position: float = (
        9.0  # m: vehicle position of the speed sweep (end of the validation run)
    )
    elements_per_span: int = 32
    modes_per_span: int = 4  # transverse modes kept per span
    eigenpairs: int = 24  # lowest modes of the loop computed at each position
    f_max: float = 6.0  # Hz, the diagram's top
    overrides: tuple[str, ...] = ()  # --set KEY=VALUE for every state
    out: str = "data/results/campbell.h5"
    overwrite: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        def check(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {allowed}")

        check(len(self.pretensions) >= 1 and min(self.pretensions) > 0, "pretensions", "> 0 N")
        check(len(self.positions) >= 2, "positions", "at least two vehicle positions")
        check(all(s >= 0 for s in self.speeds) and len(self.speeds) >= 1, "speeds", ">= 0 m/s")
        check(
            isinstance(self.elements_per_span, int) and self.elements_per_span >= 4,
            "elements_per_span",
            ">= 4 (--elements)",
        )
        check(self.modes_per_span >= 1, "modes_per_span", ">= 1")
        check(self.eigenpairs >= 4, "eigenpairs", ">= 4")
        from studies.cli import refuse_study_keys

        refuse_study_keys(
            self.overrides,
            {
                "cable.pretension": "--pretension",
                "tank.vehicle_start": "the diagram's vehicle positions",
                "mesh.elements_per_span": "--elements",
                "cable.kinematics": "planar for the transverse modes, axial for the axial",
            },
            "studies.campbell",
        )

    @classmethod
    def quick(cls, **kw) -> CampbellConfig:
        q = dict(
            positions=tuple(np.linspace(1.0, 39.0, 9).tolist()),
            speeds=(0.0, 2.0, 4.0),
            elements_per_span=16,
            eigenpairs=20,
        )
        return cls(**(q | kw))

    def config(
        self, T0: float, position: float, planar: bool = True, at_rest: bool = True
    ) -> config_mod.Config:
        """The config of the state at ``position``; ``at_rest``: with the vehicle held there
        (``load.speed = 0``: a diagram's state is static, and the run of the base config
        from, say, 39 m would reach W1, which the config refuses), else the base config's
        own run (its travel and profile)."""
        over = [
            *self.overrides,
            f"cable.pretension={T0!r}",
            f"tank.vehicle_start={position!r}",
            f"mesh.elements_per_span={self.elements_per_span}",
            *(["load.speed=0.0"] if at_rest else []),
        ]
        if planar:
            over.append('cable.kinematics="planar"')
        else:  # the same rig's axial model, which refuses the planar cable's keys
            over += config_mod.reset_overrides(config_mod.planar_only_keys())
        return config_mod.load(self.base, over)


def classify_modes(model, q: np.ndarray, k: int) -> tuple[np.ndarray, list[str], np.ndarray]:
    """The lowest ``k`` modes of a planar model about the static state q (rigid modes
    below 1e-3 Hz dropped): frequencies (Hz), a label per mode (the span whose transverse
    motion holds more than half of its kinetic energy, else ``"axial"``) and that
    fraction."""
    from fem.planar_static import natural_modes

    f, V = natural_modes(model, q, k=k)
    _, _, _, _, _, M = model.evaluate_all(0.0, q, np.zeros(model.ndof))
    labels, frac = [], []
    keep = f > 1e-3
    for j in np.nonzero(keep)[0]:
        e = V[:, j] * (M @ V[:, j])
        tot = e.sum()
        parts = {s.name: e[s.dofs[1::2]].sum() / tot for s in model.spans}
        name, x = max(parts.items(), key=lambda kv: kv[1])
        labels.append(name if x > 0.5 else "axial")
        frac.append(x)
    return f[keep], labels, np.array(frac)


def loop_frequencies(cc: CampbellConfig, T0: float, position: float) -> dict:
    """Per span the transverse frequencies (Hz, ``modes_per_span`` of them, NaN where
    not among the computed modes), the axial model's axial frequencies, and each span's
    static tension (N, the mean of its elements) at one vehicle position."""
    from fem.cable_model import CableModel
    from fem.planar_model import PlanarModel
    from fem.planar_static import static_equilibrium

    model = PlanarModel(cc.config(T0, position))
    st = static_equilibrium(model)
    f, labels, _ = classify_modes(model, st.q, cc.eigenpairs)
    out: dict = {}
    for s in SPANS:
        fs = np.sort(f[[lab == s for lab in labels]])[: cc.modes_per_span]
        out[s] = np.concatenate([fs, np.full(cc.modes_per_span - len(fs), np.nan)])
        out[f"tension_{s}"] = float(st.spans[s].tension.mean())
    axial = CableModel(cc.config(T0, position, planar=False)).natural_frequencies(k=6)
    out["axial"] = np.asarray(axial[:6], float)
    return out


def _transverse_mass(cc: CampbellConfig, T0: float, span: str) -> float:
    """Mass per length of ``span`` across its axis, kg/m: the cable's and, under water, the
    added mass (docs/theory.md, 5.12), which Wickert and Mote's c^2 = T / m takes."""
    from fem.planar_model import PlanarModel

    model = PlanarModel(cc.config(T0, cc.speed_position))
    return model.mu + float(model.added_mass()[model.span_index(span), 1])


def crossings(x: np.ndarray, f: np.ndarray, e: np.ndarray) -> list[tuple[float, float]]:
    """Where the curve f(x) crosses the excitation e(x) (both sampled at x; NaN gaps
    skipped): (x, f) by linear interpolation between the samples that bracket it."""
    d = f - e
    out = []
    for i in range(len(x) - 1):
        if not (np.isfinite(d[i]) and np.isfinite(d[i + 1])):
            continue
        if d[i] == 0.0:
            out.append((float(x[i]), float(f[i])))
        elif d[i] * d[i + 1] < 0.0:
            s = d[i] / (d[i] - d[i + 1])
            out.append((float(x[i] + s * (x[i + 1] - x[i])), float(f[i] + s * (f[i + 1] - f[i]))))
    return out


@dataclass
class PretensionResult:
    T0: float
    positions: np.ndarray  # (P,) m
    transverse: dict[str, np.ndarray]  # span -> (P, n) Hz
    axial: np.ndarray  # (P, 6) Hz
    tension: dict[str, np.ndarray]  # span -> (P,) N, static mean tension
    profile: float  # Hz, the speed profile's frequency 1 / (2 ramp_time)
    speeds: np.ndarray  # (S,) m/s
    speed_position: float
    transverse_speed: dict[str, np.ndarray]  # span -> (S, n) Hz at speed_position
    axial_speed: np.ndarray  # (S, 6) Hz
    crossings: list[dict] = field(default_factory=list)

    def excitations(self) -> dict[str, np.ndarray]:
        """The excitation frequencies along the positions, Hz: name -> (P,)."""
        fa = self.axial[:, 0]
        fp = np.full_like(fa, self.profile)
        return {"axial mode": fa, "2 x axial mode": 2 * fa, "profile": fp, "2 x profile": 2 * fp}


@dataclass
class CampbellResult:
    results: list[PretensionResult]
    elements_per_span: int


def run(cc: CampbellConfig) -> CampbellResult:
    """Every pretension and position; writes ``cc.out`` (rewritten whole)."""
    from studies.cli import check_new_output

    check_new_output(cc.out, cc.overwrite)
    bar = None
    if cc.progress:
        from studies.cli import progress_bar

        n = len(cc.pretensions) * (len(cc.positions) + 1)
        bar = progress_bar(total=n, desc="campbell", unit="state")
    out = []
    for T0 in cc.pretensions:
        rows = []
        for x in cc.positions:
            rows.append(loop_frequencies(cc, T0, x))
            if bar is not None:
                bar.update(1)
        here = loop_frequencies(cc, T0, cc.speed_position)
        if bar is not None:
            bar.update(1)
        V = np.asarray(cc.speeds, float)
        c_up = math.sqrt(here["tension_upper"] / _transverse_mass(cc, T0, "upper"))
        ts = {s: np.tile(here[s], (len(V), 1)) for s in SPANS}
        ts["upper"] = ts["upper"] * (1.0 - (V / c_up) ** 2)[:, None]
        base = cc.config(T0, cc.positions[0], at_rest=False)
        r = PretensionResult(
            T0=T0,
            positions=np.asarray(cc.positions, float),
            transverse={s: np.array([row[s] for row in rows]) for s in SPANS},
            axial=np.array([row["axial"] for row in rows]),
            tension={s: np.array([row[f"tension_{s}"] for row in rows]) for s in SPANS},
            profile=1.0 / (2.0 * base.load.ramp_time),
            speeds=V,
            speed_position=cc.speed_position,
            transverse_speed=ts,
            axial_speed=np.tile(here["axial"], (len(V), 1)),
        )
        for name, e in r.excitations().items():
            for s in SPANS:
                for n in range(cc.modes_per_span):
                    f = r.transverse[s][:, n]
                    for kind, g in (("direct", f), ("parametric", 2.0 * f)):
                        for xc, fc in crossings(r.positions, g, e):
                            r.crossings.append(
                                dict(
                                    span=s,
                                    mode=n + 1,
                                    excitation=name,
                                    kind=kind,
                                    position=xc,
                                    frequency=fc if kind == "direct" else 0.5 * fc,
                                    excitation_frequency=fc,
                                )
                            )
        out.append(r)
    if bar is not None:
        bar.close()
    res = CampbellResult(out, cc.elements_per_span)
    path = Path(cc.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp, cc, res)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return res


def write(path: Path, cc: CampbellConfig, res: CampbellResult) -> None:
    """The study file: a group ``T<T0>`` per pretension (docs/hdf5.md, Campbell study)."""
    import dataclasses
    import json

    import h5py

    from studies.results import mark_conventions, provenance, write_array

    with h5py.File(path, "w") as f:
        f.attrs.update(provenance())
        mark_conventions(f)
        f.attrs["study"] = "studies.campbell"
        f.attrs["config"] = json.dumps(dataclasses.asdict(cc))
        for r in res.results:
            g = f.create_group(f"T{r.T0:g}")
            base = cc.config(r.T0, cc.positions[0], at_rest=False)
            ld = base.load
            x0 = base.tank.vehicle_start
            g.attrs.update(
                pretension=r.T0,
                # the base config's run: where its vehicle travels (the profile's distance)
                travel_start=x0,
                travel_end=x0 + ld.speed * (ld.ramp_time + ld.hold_time),
                profile_frequency=r.profile,
                speed_position=r.speed_position,
                elements_per_span=res.elements_per_span,
            )
            n = r.transverse["a"].shape[1]
            co = {
                "position": (r.positions, "m"),
                "mode": (np.arange(1, n + 1), "1"),
                "axial_mode": (np.arange(1, r.axial.shape[1] + 1), "1"),
                "speed": (r.speeds, "m/s"),
                "crossing": (np.arange(len(r.crossings)), "1"),
            }
            for s in SPANS:
                write_array(
                    g,
                    f"transverse_{s}",
                    r.transverse[s],
                    "Hz",
                    f"transverse frequencies of span {s} at rest (NaN: not among the "
                    "computed modes)",
                    ("position", "mode"),
                    co,
                )
                write_array(
                    g,
                    f"transverse_{s}_speed",
                    r.transverse_speed[s],
                    "Hz",
                    f"transverse frequencies of span {s} against transport speed at the "
                    "speed_position",
                    ("speed", "mode"),
                    co,
                )
                write_array(
                    g,
                    f"tension_{s}",
                    r.tension[s],
                    "N",
                    f"static tension of span {s}",
                    ("position",),
                    co,
                )
            write_array(
                g,
                "axial",
                r.axial,
                "Hz",
                "axial model's natural frequencies",
                ("position", "axial_mode"),
                co,
            )
            write_array(
                g,
                "axial_speed",
                r.axial_speed,
                "Hz",
                "axial frequencies against transport speed (unchanged to 3e-6)",
                ("speed", "axial_mode"),
                co,
            )
            c = r.crossings
            write_array(
                g,
                "crossing_position",
                [x["position"] for x in c],
                "m",
                "vehicle position of each crossing",
                ("crossing",),
                co,
            )
            write_array(
                g,
                "crossing_frequency",
                [x["frequency"] for x in c],
                "Hz",
                "the transverse mode's frequency there",
                ("crossing",),
                co,
            )
            write_array(
                g,
                "crossing_excitation_frequency",
                [x["excitation_frequency"] for x in c],
                "Hz",
                "the excitation's frequency there",
                ("crossing",),
                co,
            )
            write_array(
                g,
                "crossing_span",
                np.array([x["span"] for x in c], dtype=str),
                "1",
                "span",
                ("crossing",),
                co,
            )
            write_array(
                g,
                "crossing_mode",
                np.array([x["mode"] for x in c], dtype=np.int64),
                "1",
                "transverse mode number",
                ("crossing",),
                co,
            )
            write_array(
                g,
                "crossing_excitation",
                np.array([x["excitation"] for x in c], dtype=str),
                "1",
                "which excitation",
                ("crossing",),
                co,
            )
            write_array(
                g,
                "crossing_kind",
                np.array([x["kind"] for x in c], dtype=str),
                "1",
                "direct: f_n = f_e; parametric: 2 f_n = f_e",
                ("crossing",),
                co,
            )


def table(res: CampbellResult) -> str:
    lines = []
    for r in res.results:
        lines.append(
            f"\nT0 = {r.T0:g} N: first axial mode {r.axial[:, 0].min():.3f}.."
            f"{r.axial[:, 0].max():.3f} Hz, profile {r.profile:g} Hz"
        )
        for s in SPANS:
            f1 = r.transverse[s][:, 0]
            lines.append(
                f"  span {s:<6} f1 {np.nanmin(f1):.3f}..{np.nanmax(f1):.3f} Hz over the positions"
            )
        if not r.crossings:
            lines.append("  no crossings")
        for x in sorted(r.crossings, key=lambda x: x["position"]):
            lines.append(
                f"  crossing: span {x['span']} mode {x['mode']} ({x['frequency']:.3f} Hz) with "
                f"{x['excitation']} ({x['excitation_frequency']:.3f} Hz), {x['kind']}, vehicle at "
                f"{x['position']:.2f} m"
            )
    return "\n".join(lines)


def plot(path: str | Path, fig: str | Path | None = None) -> Path:
    """The Campbell diagram from the study file: a row per pretension, frequency against
    vehicle position (left) and transport speed (right)."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig_path = Path(fig) if fig is not None else path.with_suffix(".png")
    with h5py.File(path, "r") as f:
        groups = sorted(f, key=lambda k: f[k].attrs["pretension"])
        figure, axes = plt.subplots(
            len(groups), 2, figsize=(14, 4.6 * len(groups)), squeeze=False, constrained_layout=True
        )
        fmax = 6.0
        for row, name in zip(axes, groups, strict=True):
            g = f[name]
            x = g["position"][()]
            colors = {"b": "C0", "a": "C1", "upper": "C2"}
            for s in SPANS:
                F = g[f"transverse_{s}"][()]
                for n in range(F.shape[1]):
                    row[0].plot(
                        x,
                        F[:, n],
                        "-",
                        color=colors[s],
                        lw=1.2,
                        label=f"span {s} transverse" if n == 0 else None,
                    )
            A = g["axial"][()]
            for n in range(A.shape[1]):
                row[0].plot(x, A[:, n], "k-", lw=0.8, label="axial (loop)" if n == 0 else None)
            fa = A[:, 0]
            fp = g.attrs["profile_frequency"]
            row[0].plot(x, 2 * fa, "k--", lw=0.8, label="2 x first axial")
            row[0].axhline(fp, color="0.5", ls=":", lw=0.9, label=f"profile {fp:g} Hz, and 2 x")
            row[0].axhline(2 * fp, color="0.5", ls=":", lw=0.9)
            kinds = g["crossing_kind"].asstr()[()] if len(g["crossing_kind"]) else []
            xs, fs = g["crossing_position"][()], g["crossing_frequency"][()]
            for kind, mk in (("direct", "o"), ("parametric", "^")):
                sel = np.array([k == kind for k in kinds], dtype=bool)
                if sel.any():
                    row[0].plot(
                        xs[sel],
                        fs[sel],
                        mk,
                        ms=8,
                        mfc="none",
                        color="r",
                        mew=1.5,
                        label=f"crossing, {'f_n = f_e' if kind == 'direct' else '2 f_n = f_e'}",
                    )
            row[0].axvspan(g.attrs["travel_start"], g.attrs["travel_end"], color="0.9", zorder=0)
            row[0].text(
                0.5 * (g.attrs["travel_start"] + g.attrs["travel_end"]),
                0.05,
                "base run's\ntravel",
                ha="center",
                fontsize=7,
                color="0.4",
            )
            row[0].set_ylim(0, fmax)
            row[0].set_xlabel("vehicle position from W2's tangent point [m]")
            row[0].set_ylabel("frequency [Hz]")
            row[0].set_title(
                f"T0 = {g.attrs['pretension']:g} N: at rest, against vehicle position", fontsize=10
            )
            row[0].legend(fontsize=7, loc="upper right", ncol=2, framealpha=0.95)
            V = g["speed"][()]
            for s in SPANS:
                F = g[f"transverse_{s}_speed"][()]
                for n in range(F.shape[1]):
                    row[1].plot(
                        V,
                        F[:, n],
                        "o-",
                        ms=3,
                        color=colors[s],
                        lw=1.0,
                        label=f"span {s}" if n == 0 else None,
                    )
            for n in range(g["axial_speed"].shape[1]):
                row[1].plot(V, g["axial_speed"][:, n], "k-", lw=0.8)
            i = int(np.argmin(np.abs(x - g.attrs["speed_position"])))
            row[1].axhline(2 * fa[i], color="k", ls="--", lw=0.8)
            row[1].axhline(fp, color="0.5", ls=":", lw=0.9)
            row[1].axhline(2 * fp, color="0.5", ls=":", lw=0.9)
            row[1].set_ylim(0, fmax)
            row[1].set_xlabel("transport speed V [m/s]")
            row[1].set_title(
                f"against transport speed, vehicle at {g.attrs['speed_position']:g} m "
                "(upper run: 1 - V^2/c^2)",
                fontsize=10,
            )
            row[1].legend(fontsize=7)
        save_figure(figure, fig_path)
    return fig_path


@interruptible
def main(argv: Sequence[str] | None = None) -> int:
    from studies.cli import (
        EXIT_FAILED,
        USER_ERRORS,
        ArgumentParser,
        error,
        one_line,
        report_on_interrupt,
    )

    p = ArgumentParser(
        prog="python -m studies.campbell",
        description="Campbell diagram of the planar towing loop: transverse and axial "
        "frequencies against vehicle position and transport speed.",
    )
    p.add_argument(
        "--config",
        default="paper",
        help="base config (default %(default)s): a TOML file or a shipped config's name (paper, "
        "examples/tip_mass, ...; docs/config.md)",
    )
    p.add_argument(
        "--quick", action="store_true", help="9 positions, 3 speeds, 16 elements per span"
    )
    p.add_argument(
        "--pretension",
        type=float,
        action="append",
        default=None,
        metavar="N",
        help="T0 [N], repeatable (default 1500 and 3500)",
    )
    p.add_argument(
        "--elements", type=int, default=None, help="elements per span (default 32; 16 with --quick)"
    )
    p.add_overrides("config override for every state (repeatable)")
    p.add_argument(
        "--out",
        default="data/results/campbell.h5",
        help="HDF5 file (default %(default)s); the figure beside it",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the --out file if it exists")
    p.add_quiet()
    a = p.parse_args(argv)
    try:
        kw = dict(
            base=a.config,
            overrides=tuple(a.overrides),
            out=a.out,
            overwrite=a.overwrite,
            progress=not a.quiet,
        )
        if a.pretension:
            kw["pretensions"] = tuple(a.pretension)
        if a.elements is not None:
            kw["elements_per_span"] = a.elements
        cc = CampbellConfig.quick(**kw) if a.quick else CampbellConfig(**kw)
        for T0 in cc.pretensions:  # every state's config before anything runs
            for x in (*cc.positions, cc.speed_position):
                cc.config(T0, x)
            cc.config(T0, cc.positions[0], at_rest=False)  # the base run: travel and profile
        from studies.resources import check_memory

        # every state has the same mesh: one estimate (the model, its static state and the
        # eigen-solver's vectors), before any model is built
        check_memory(
            cc.config(cc.pretensions[0], cc.positions[0]),
            modes=cc.eigenpairs,
            what="each state of the diagram",
            fix="use fewer elements (--elements)",
        )
        from studies.cli import check_new_output

        check_new_output(cc.out, cc.overwrite)
    except USER_ERRORS as exc:
        return error(exc)
    report_on_interrupt(cc.out, run_by_run=False)
    try:
        res = run(cc)
    except Exception as exc:
        return error(f"{one_line(exc)} (nothing was written; {cc.out} is as it was)", EXIT_FAILED)
    print(table(res))
    fig = plot(cc.out)
    print(f"\nwrote {cc.out} and {fig}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
