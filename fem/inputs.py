"""Time-history inputs: read, check and hand to the kernels (:mod:`fem.history`).

An input is a column of values against times, for one body and one kind:

* ``force`` (N) on a body's translation (a mass, a wheel's carriage), along its own
  coordinate, as ``force`` and :meth:`studies.simulation.Simulation.set_force` apply it;
* ``torque`` (N m) on a wheel, in its positive sense;
* ``speed``: the body's velocity prescribed, m/s for a mass, rad/s for a wheel (its
  angular speed; a wheel's carriage stays free);
* ``carriage_speed``: a wheel's carriage's velocity prescribed, m/s along its own
  coordinate (a winch that moves the carriage: issue 26's depth-adjustment pulleys); the
  wheel turns freely, and a wheel takes both laws;
* ``length``: a drum's free span length prescribed, m (issue 26): converted here into the
  drum's speed law (:func:`length_to_speed`), which is then prescribed as ``speed`` is.

In a config, ``load.history`` names a CSV file (relative to the config file, or to the
working folder for a config built in code or a ``--set``): a header row ``t,<body>.<kind>,
...``, then one row per time (entry 1, 2, ... in the messages); a line starting with
``#`` is a comment. The times increase strictly and
cover the run (the first at most 0, the last at least ``solver.t_end``): a table that
ends early is refused, not held. Between the times the values are interpolated linearly
inside the compiled loop (docs/theory.md section 4.4).

This module does no numerics beyond that bookkeeping: the interpolation, the elimination
of a prescribed DOF and their audit terms are the compiled kernels' (:mod:`fem.history`).
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "KINDS",
    "Column",
    "Inputs",
    "read_csv",
    "columns_of",
    "check_config",
    "length_to_speed",
]

KINDS = ("force", "torque", "speed", "carriage_speed", "length")
# the kinds whose column is a prescribed velocity (a DOF eliminated: fem.history.constrain)
MOTION_KINDS = ("speed", "carriage_speed")
KEY = "load.history"
# the constraint's mass term relative to its damping term (fem.history.constrain): it
# moves the law by this time times an acceleration, far below any solver tolerance
EPS_TIME = 1e-14  # s
# the largest table: a sampled record of a long run (1e6 rows) is fine, a wrong file not
MAX_ROWS = 10_000_000


@dataclass(frozen=True)
class Column:
    """One input: ``body``'s ``kind`` against ``times`` (s), strictly increasing."""

    body: str
    kind: str
    times: np.ndarray
    values: np.ndarray

    @property
    def name(self) -> str:
        return f"{self.body}.{self.kind}"


def _bad(key: str, value: object, why: str) -> ValueError:
    return ValueError(f"{key} = {value!r}: {why}")


def check_times(times: np.ndarray, values: np.ndarray, key: str, name: str) -> None:
    """ValueError naming ``key`` and the column unless times increase strictly and every
    number is finite."""
    if times.ndim != 1 or values.shape != times.shape or len(times) < 1:
        raise ValueError(
            f"{key}: {name}: times and values must be 1-D of one length >= 1 "
            f"(got shapes {times.shape} and {values.shape})"
        )
    for what, arr in (("time", times), (name, values)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if len(bad):
            raise ValueError(
                f"{key}: {name}: entry {bad[0] + 1} has {what} = {float(arr[bad[0]])!r}; "
                "every time and value must be finite"
            )
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0])
        how = "repeated" if steps[i] == 0.0 else "decreasing"
        raise ValueError(
            f"{key}: {name}: the times must increase strictly; entry {i + 2} has t = "
            f"{float(times[i + 1])!r} after t = {float(times[i])!r} ({how})"
        )


def check_cover(times: np.ndarray, t0: float, t_end: float, key: str, name: str) -> None:
    """ValueError unless ``times`` cover [t0, t_end] (the table is never extrapolated)."""
    tol = 1e-9 * max(1.0, abs(t_end))  # the round-off of times written in decimal
    if times[0] > t0 + tol or times[-1] < t_end - tol:
        raise ValueError(
            f"{key}: {name}: the table covers t = {times[0]:.6g} ... {times[-1]:.6g} s, but "
            f"the run needs {t0:.6g} ... {t_end:.6g} s (solver.t_end); extend the table "
            "(it is not held beyond its ends)"
        )


def parse_name(name: str, key: str) -> tuple[str, str]:
    """(body, kind) of a column name ``<body>.<kind>``."""
    body, dot, kind = name.strip().rpartition(".")
    if not dot or not body or kind not in KINDS:
        raise ValueError(
            f"{key}: column {name!r}: must be named <body>.<kind> with kind one of "
            f"{', '.join(KINDS)} (e.g. vehicle.force, W1.torque, W1.speed, drum.length)"
        )
    return body, kind


def read_csv(path: str | Path, key: str = KEY) -> list[Column]:
    """The columns of a CSV history file (module docstring); ValueError naming ``key``.

    A file read before and unchanged since (the same size and modification time) is not
    read again: every case of a sweep validates its config, and a table is the same for
    all of them."""
    p = Path(path)
    if not p.is_file():
        why = "is not a file" if p.exists() else "the file does not exist"
        raise _bad(key, str(path), f"{why} (a CSV file: a header t,<body>.<kind>,...)")
    st = p.stat()
    return list(_read_csv(str(p.absolute()), st.st_size, st.st_mtime_ns, key))


@functools.lru_cache(maxsize=16)
def _read_csv(path: str, size: int, mtime_ns: int, key: str) -> tuple[Column, ...]:
    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError) as exc:
        raise _bad(key, str(path), f"cannot be read: {exc}") from None
    if not rows:
        raise _bad(key, str(path), "the file is empty (a header t,<body>.<kind>,... first)")
    head = [h.strip() for h in rows[0]]
    if head[0] != "t" or len(head) < 2:
        raise _bad(
            key, str(path), f"the header must be t,<body>.<kind>,... (got {','.join(head)!r})"
        )
    if len(rows) - 1 > MAX_ROWS:
        raise _bad(key, str(path), f"more than {MAX_ROWS} rows")
    for i, name in enumerate(head[1:]):
        parse_name(name, key)
        if name in head[1 : i + 1]:
            raise _bad(key, str(path), f"column {name!r} is given twice")
    data = np.empty((len(rows) - 1, len(head)))
    for r, row in enumerate(rows[1:]):
        if len(row) != len(head):
            why = f"entry {r + 1} has {len(row)} fields, the header {len(head)}"
            raise _bad(key, str(path), why)
        for c, text in enumerate(row):
            try:
                data[r, c] = float(text)
            except ValueError:
                where = f"entry {r + 1}, column {head[c]!r}"
                raise _bad(key, str(path), f"{where}: {text.strip()!r} is no number") from None
    if len(data) == 0:
        raise _bad(key, str(path), "the table has no rows below its header")
    out = []
    for c, name in enumerate(head[1:], start=1):
        body, kind = parse_name(name, key)
        check_times(data[:, 0], data[:, c], f"{key} = {str(path)!r}", name)
        times, values = data[:, 0].copy(), data[:, c].copy()
        times.flags.writeable = values.flags.writeable = False  # shared by the cache
        out.append(Column(body, kind, times, values))
    return tuple(out)


def body_dofs(bodies) -> dict[str, dict[str, str]]:
    """For each body, the kinds of input it takes and the DOF each acts on (``x``,
    ``theta``), as the continuum models number them (fem.cable_model)."""
    out: dict[str, dict[str, str]] = {}
    for b in bodies:
        d: dict[str, str] = {}
        if b.kind == "mass" or (b.kind == "pulley" and b.mass > 0.0):
            d["force"] = "x"
        if b.kind == "pulley" and b.mass > 0.0:
            d["carriage_speed"] = "x"
        if b.kind == "pulley":
            d["torque"] = "theta"
            d["speed"] = "theta"
            if getattr(b, "stored_length", 0.0) > 0.0:
                d["length"] = "theta"
        elif b.kind == "mass":
            d["speed"] = "x"
        out[b.name] = d
    return out


def check_column(col: Column, bodies, key: str) -> str:
    """The DOF name (``x``, ``theta``) ``col`` acts on; ValueError naming ``key`` if its
    body does not exist or cannot take its kind."""
    kinds = body_dofs(bodies)
    if col.body not in kinds:
        raise ValueError(
            f"{key}: column {col.name!r}: no body {col.body!r}; the bodies are {', '.join(kinds)}"
        )
    if col.kind not in kinds[col.body]:
        kind = next(b.kind for b in bodies if b.name == col.body)
        if col.kind == "length":
            raise ValueError(
                f"{key}: column {col.name!r}: body {col.body!r} is no drum (a length law is "
                "a drum's: a pulley with stored_length > 0 on one span)"
            )
        if col.kind == "carriage_speed":
            why = {
                "anchor": "an anchor does not move",
                "mass": "a mass has no carriage: its own speed is the kind 'speed'",
                "pulley": "a wheel on a fixed axle (mass = 0) has no carriage: give the "
                "pulley a carriage mass > 0",
            }[kind]
            raise ValueError(
                f"{key}: column {col.name!r}: body {col.body!r} cannot take a carriage "
                f"speed ({why})"
            )
        why = {
            "anchor": "an anchor does not move",
            "mass": "a mass takes force and speed, not a torque",
            "pulley": "a wheel on a fixed axle (mass = 0) takes torque and speed, not a force",
        }[kind]
        raise ValueError(f"{key}: column {col.name!r}: body {col.body!r} cannot take it ({why})")
    return kinds[col.body][col.kind]


def columns_of(cfg, bodies) -> list[Column]:
    """The columns of ``cfg.load.history`` (none if it is empty), checked (:func:`check_config`)."""
    if not cfg.load.history:
        return []
    return check_config(cfg, bodies)


def check_config(cfg, bodies) -> list[Column]:
    """Read and check ``cfg.load.history`` against ``bodies`` (the system's, each with
    ``name``, ``kind``, ``mass``, ``force_amplitude``: :class:`fem.config.Body` or
    :func:`fem.config.input_bodies`) and the run time; returns its columns. ValueError
    naming ``load.history``."""
    cols = read_csv(cfg.load.history)
    names = {c.name for c in cols}
    for col in cols:  # a body takes one speed: its columns are unique by name
        check_column(col, bodies, KEY)
        check_cover(col.times, 0.0, cfg.solver.t_end, f"{KEY} = {cfg.load.history!r}", col.name)
        if col.kind == "length" and f"{col.body}.speed" in names:
            raise ValueError(
                f"{KEY}: columns {col.name!r} and '{col.body}.speed': a drum takes a speed "
                "law or a length law, not both"
            )
        if col.kind in ("speed", "carriage_speed", "length"):
            if cfg.drive.active:
                raise ValueError(
                    f"{KEY}: column {col.name!r}: a prescribed speed with a drive controller "
                    "or shaper (drive.controller, drive.shaper) is not supported: the drive's "
                    "linearisation and sampling would see the eliminated DOF"
                )
            b = next(b for b in bodies if b.name == col.body)
            if b.force_amplitude != 0.0:
                raise ValueError(
                    f"{KEY}: column {col.name!r}: body {col.body!r} has a harmonic force "
                    "(force_amplitude): a prescribed speed would override it"
                )
    dt, t_end = cfg.solver.dt, cfg.solver.t_end
    for col in cols:
        if col.kind == "speed":
            check_drum_speed(cfg, col, f"{KEY} = {cfg.load.history!r}", 0.0, t_end)
    return [
        length_to_speed(cfg, c, f"{KEY} = {cfg.load.history!r}", 0.0, t_end, dt)
        if c.kind == "length"
        else c
        for c in cols
    ]


def length_to_speed(cfg, col: Column, key: str, t0: float, t_end: float, dt: float) -> Column:
    """The drum speed law (rad/s) that winds ``col``'s free length law l(t) (m) of the
    drum ``col.body`` (docs/theory.md 3.7; issue 26).

    The law is sampled at the run's steps ``t_n = t0 + n dt`` (a table linear between its
    times) and differentiated there, centred (one-sided at the two ends):
    ``omega_n = -(dl/dt)_n / (s r)``, ``s = +1`` when a positive rotation winds the span on
    (:func:`fem.drums.drum_hauls_in`), else -1. The speed column is linear between the
    steps, so with alpha = 0 (HHT's trapezoidal rule) the free length is the law at every
    step of a table whose times lie on the steps, except at a knot's own step (off by dt/4
    times the jump of dl/dt there), and within O(dt^2) of a smooth law.

    ValueError naming ``key`` unless the law starts at the span's length at t = 0 and
    stays in ``[min_length, length + stored_length]`` up to ``t_end``; the message names
    the time it would leave.
    """
    from fem.drums import drum_hauls_in, drum_span, min_length

    b = next(b for b in cfg.bodies if b.name == col.body)
    sp = cfg.spans[drum_span(cfg.spans, b.name)]
    L, stored = sp.length, b.stored_length
    lmin = min_length(cfg, sp, b)
    tol = 1e-9 * L  # the round-off of lengths written in decimal
    l0 = float(np.interp(0.0, col.times, col.values))
    if abs(l0 - L) > tol:
        raise ValueError(
            f"{key}: {col.name}: the length law starts at {l0:.9g} m at t = 0; it must start "
            f"at the length of span {sp.name!r}, {L:.9g} m"
        )
    # the law's extremes lie on its knots (linear between them) or at the run's ends
    inside = (col.times > t0) & (col.times < t_end)
    ts = np.concatenate([[t0], col.times[inside], [t_end]])
    ls = np.interp(ts, col.times, col.values)
    for lo, hi, bound, what in (
        (lmin, np.inf, lmin, f"winds span {sp.name!r} below its minimum length {lmin:.6g} m"),
        (-np.inf, L + stored, L + stored, f"pays out more than its stored {stored:.6g} m"),
    ):
        out = np.flatnonzero((ls < lo - tol) | (ls > hi + tol))
        if len(out):
            i = int(out[0])
            # the crossing, between the last sample inside and the first outside
            pair = slice(max(i - 1, 0), i + 1)
            tc = ts[0] if i == 0 else float(np.interp(bound, *_rising(ls[pair], ts[pair])))
            raise ValueError(
                f"{key}: {col.name}: drum {b.name!r} {what} at t = {tc:.6g} s (the law "
                f"reaches {ls[i]:.6g} m at t = {ts[i]:.6g} s); the law must stay in "
                f"[{lmin:.6g}, {L + stored:.6g}] m (the drum's min_length, the span's length "
                "plus its stored_length)"
            )
    n = int(round((t_end - t0) / dt))
    times = t0 + dt * np.arange(n + 1)
    lengths = np.interp(times, col.times, col.values)
    rate = np.gradient(lengths, dt) if n > 0 else np.zeros(1)
    s = 1.0 if drum_hauls_in(sp, b.name) else -1.0
    return Column(b.name, "speed", times, -rate / (s * b.radius))


def check_drum_speed(cfg, col: Column, key: str, t0: float, t_end: float) -> None:
    """A drum's speed law (rad/s, ``<drum>.speed``) must keep its span in ``[min_length,
    length + stored_length]`` up to ``t_end`` (issue 26), as a length law must
    (:func:`length_to_speed`): the free length ``l(t) = L - s r theta(t)``, ``theta`` the
    law's exact integral from ``t0`` (the law is linear between its times, so ``theta`` is
    quadratic there and ``l`` has its extremes at the knots, where the law changes sign, or
    at the run's ends). ValueError naming ``key`` and the time the span would leave; nothing
    for another body's speed."""
    from fem.drums import drum_hauls_in, drum_span, min_length

    b = next((b for b in cfg.bodies if b.name == col.body), None)
    if b is None or b.kind != "pulley" or b.stored_length <= 0.0:
        return
    sp = cfg.spans[drum_span(cfg.spans, b.name)]
    L, stored, lmin = sp.length, b.stored_length, min_length(cfg, sp, b)
    sr = (1.0 if drum_hauls_in(sp, b.name) else -1.0) * b.radius
    inside = (col.times > t0) & (col.times < t_end)
    ts = np.concatenate([[t0], col.times[inside], [t_end]])
    ws = np.interp(ts, col.times, col.values)
    dt = np.diff(ts)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * dt * (ws[:-1] + ws[1:]))])

    def length(t: float) -> float:  # the exact l(t): theta quadratic between the knots
        i = min(max(int(np.searchsorted(ts, t, side="right")) - 1, 0), len(dt) - 1)
        tau = t - ts[i]
        slope = (ws[i + 1] - ws[i]) / dt[i] if dt[i] > 0.0 else 0.0
        return L - sr * (theta[i] + ws[i] * tau + 0.5 * slope * tau * tau)

    # the candidates for an extreme: the knots and the sign changes of the speed
    cand = list(ts)
    for i in range(len(dt)):
        if ws[i] * ws[i + 1] < 0.0:
            cand.append(ts[i] + ws[i] / (ws[i] - ws[i + 1]) * dt[i])
    cand = np.sort(np.array(cand))
    tol = 1e-9 * L  # the round-off of lengths written in decimal
    for k, t in enumerate(cand):
        lt = length(float(t))
        if lmin - tol <= lt <= L + stored + tol:
            continue
        bound = lmin if lt < lmin else L + stored
        lo, hi = float(cand[max(k - 1, 0)]), float(t)
        for _ in range(60):  # l is monotone between two candidates: bisection
            mid = 0.5 * (lo + hi)
            if (length(mid) - bound) * (lt - bound) > 0.0:
                hi = mid
            else:
                lo = mid
        what = (
            f"winds span {sp.name!r} below its minimum length {lmin:.6g} m"
            if lt < lmin
            else f"pays out more than its stored {stored:.6g} m"
        )
        raise ValueError(
            f"{key}: {col.name}: drum {b.name!r} {what} at t = {hi:.6g} s (the speed law "
            f"takes the span to {lt:.6g} m at t = {t:.6g} s); it must stay in "
            f"[{lmin:.6g}, {L + stored:.6g}] m (the drum's min_length, the span's length plus "
            "its stored_length)"
        )


def _rising(ls: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ls, ts) ordered so that ls increases (np.interp's abscissa)."""
    return (ls, ts) if ls[0] <= ls[1] else (ls[::-1], ts[::-1])


def merged(cols: list[Column]) -> tuple[np.ndarray, np.ndarray]:
    """One time column for all of ``cols`` (the union of their times) and their values
    there, (n,) and (n, k): each column is piecewise linear, so its values at the union
    of the knots interpolate to the same function."""
    if not cols:
        return np.zeros(1), np.zeros((1, 0))
    times = np.unique(np.concatenate([c.times for c in cols]))
    values = np.empty((len(times), len(cols)))
    for j, c in enumerate(cols):
        values[:, j] = np.interp(times, c.times, c.values)
    return times, np.ascontiguousarray(values)


@dataclass
class Inputs:
    """A model's inputs: its tabulated loads and prescribed speeds, by DOF.

    The model builds the kernels' tuples from it (:meth:`loads`, :meth:`motions`) and
    the record's reaction channels (:meth:`fields`); :class:`studies.simulation.Simulation`
    changes it with :meth:`put`.
    """

    body_dof: dict[str, dict[str, int]]
    bodies: tuple
    columns: dict[str, Column] = field(default_factory=dict)
    dofs: dict[str, int] = field(default_factory=dict)

    @classmethod
    def of(cls, cfg, bodies, body_dof) -> Inputs:
        inp = cls(body_dof, tuple(bodies))
        for col in columns_of(cfg, bodies):
            inp.put(col)
        return inp

    def put(self, col: Column, key: str = KEY) -> None:
        """Add ``col`` or replace the column of the same name."""
        dof = check_column(col, self.bodies, key)
        self.columns[col.name] = col
        self.dofs[col.name] = int(self.body_dof[col.body][dof])

    def _split(self, motion: bool) -> list[Column]:
        return [c for c in self.columns.values() if (c.kind in MOTION_KINDS) == motion]

    @property
    def motion_columns(self) -> list[Column]:
        return self._split(True)

    def loads(self):
        """The :class:`fem.history.Loads` of the forces and torques."""
        from fem.history import Loads

        cols = self._split(False)
        times, values = merged(cols)
        return Loads(times, values, np.array([self.dofs[c.name] for c in cols], dtype=np.int64))

    def motions(self, pattern, diag_pos, m_diag, dt: float):
        """The :class:`fem.history.Motions` of the prescribed speeds on a model's CSC
        ``pattern`` (indptr, indices), diagonal positions and body masses."""
        from fem.history import Motions

        cols = self.motion_columns
        times, values = merged(cols)
        dofs = np.array([self.dofs[c.name] for c in cols], dtype=np.int64)
        # the constraint's diagonal in S is (1 + alpha) gamma dt c, about the DOF's own
        # mass: the iteration matrix keeps its scale (and its conditioning)
        c = np.array([max(float(m_diag[d]), 1.0) / dt for d in dofs])
        indptr, indices = (np.asarray(x, dtype=np.int64) for x in pattern)
        col_of = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
        hit = np.isin(indices, dofs) | np.isin(col_of, dofs)
        zero = np.flatnonzero(hit & (indices != col_of)).astype(np.int64)
        return Motions(
            times,
            values,
            dofs,
            c,
            c * EPS_TIME,
            np.asarray(diag_pos, dtype=np.int64)[dofs].copy(),
            zero,
            np.zeros(len(dofs)),
            np.zeros(1, dtype=np.int64),
        )

    @staticmethod
    def empty_motions():
        """A :class:`fem.history.Motions` without laws (the types of any other)."""
        from fem.history import Motions

        i64 = np.int64
        e = np.zeros(0)
        return Motions(
            np.zeros(1), np.zeros((1, 0)), np.zeros(0, i64), e, e.copy(), np.zeros(0, i64),
            np.zeros(0, i64), e.copy(), np.zeros(1, i64),
        )  # fmt: skip

    def fields(self):
        """The record's reaction channels (fem.model.Field), one per prescribed speed."""
        from fem.model import Field

        out = []
        for c in self.motion_columns:
            wheel = body_dofs(self.bodies)[c.body][c.kind] == "theta"
            what, unit = ("torque", "N m") if wheel else ("force", "N")
            out.append(
                Field(f"{c.body}/reaction_{what}", unit, f"{what} that holds the prescribed speed")
            )
        return out

    def initial_velocity(self, v: np.ndarray, t0: float = 0.0) -> None:
        """Set the prescribed DOFs of ``v`` to their laws at ``t0`` (a consistent start)."""
        from fem.history import at

        cols = self.motion_columns
        times, values = merged(cols)
        for j, c in enumerate(cols):
            v[self.dofs[c.name]] = at(times, values, j, float(t0))[0]


def law_column(body: str, kind: str, law, t0: float, t_end: float, dt: float, key: str) -> Column:
    """A :class:`Column` from a constant, a callable of t (sampled at every step from t0
    to t_end: linear between steps) or a pair (times, values)."""
    if callable(law):
        n = int(round((t_end - t0) / dt))
        times = t0 + dt * np.arange(n + 1)
        try:
            values = np.array([float(law(float(t))) for t in times])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{key}: the callable must give a number for each t: {exc}") from None
    elif isinstance(law, tuple | list) and len(law) == 2 and not isinstance(law[0], int | float):
        times, values = (np.array(x, dtype=float) for x in law)
    else:
        try:
            value = float(law)
        except (TypeError, ValueError):
            raise ValueError(
                f"{key} = {law!r}: must be a number, a callable of t or a pair (times, values)"
            ) from None
        if not math.isfinite(value):
            raise ValueError(f"{key} = {value!r}: must be finite")
        times, values = np.array([t0, max(t_end, t0)]), np.array([value, value])
        if times[1] == times[0]:
            times, values = times[:1], values[:1]
    name = f"{body}.{kind}"
    check_times(times, values, key, name)
    check_cover(times, t0, t_end, key, name)
    return Column(body, kind, times, values)
