"""Summary figures of a run, computed from its recorded histories.

The quantities are those the paper reports: final vehicle displacement; cruise
(constant-speed phase) minimum, maximum and mean speed and mean acceleration;
and per span the cruise mean tension, the maximum and minimum tension and the
maximum elongation beyond pretension; for the planar cable also per span the sag at
rest and its extremes, the largest transverse displacement, the transverse amplitude and
the extremes of the end angles.  Extrema are taken over the recorded steps, so record
every step (``output.every = 1``) when they matter.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fem.config import Config

__all__ = ["summarize", "span_names"]


def span_names(data: Mapping[str, np.ndarray]) -> list[str]:
    """Spans present in a run's data, in the order they were recorded."""
    names = []
    for key in data:
        parts = key.split("/")
        if len(parts) == 3 and parts[0] == "spans" and parts[2] == "tension_max":
            names.append(parts[1])
    return names


def check_cruise(cfg: Config, study: str) -> None:
    """A study that reads the cruise figures (speed range, mean tensions) needs runs that
    reach the cruise phase, which starts at ``load.ramp_time``: ``ValueError`` naming
    the key before anything runs (such a run used to end the study with a bare KeyError
    'cruise_speed_min', after the run was written)."""
    t0, t_end = cfg.load.ramp_time, cfg.solver.t_end
    if t_end < t0:
        raise ValueError(
            f"solver.t_end = {t_end!r}: {study} reads the cruise phase, which starts at "
            f"load.ramp_time = {t0!r} s: the runs must reach it (t_end >= {t0!r})"
        )


def summarize(time: np.ndarray, data: Mapping[str, np.ndarray], cfg: Config) -> dict[str, float]:
    """Scalar summary of a run (SI units; keys documented in docs/hdf5.md)."""
    t0, t1 = cfg.load.ramp_time, cfg.load.ramp_time + cfg.load.hold_time
    cruise = (time >= t0 - 1e-9) & (time <= t1 + 1e-9)
    out: dict[str, float] = {"final_time": float(time[-1])}
    if "vehicle/position" in data:
        x, v = data["vehicle/position"], data["vehicle/velocity"]
        acc = data["vehicle/acceleration"]
        out["final_displacement"] = float(x[-1])
        if cruise.any():
            out |= {
                "cruise_speed_mean": float(v[cruise].mean()),
                "cruise_speed_min": float(v[cruise].min()),
                "cruise_speed_max": float(v[cruise].max()),
                "cruise_acceleration_mean": float(acc[cruise].mean()),
            }
    for key in data:
        if key.endswith("/torque") and not key.startswith("audit/"):
            out["peak_torque"] = max(out.get("peak_torque", 0.0), float(np.abs(data[key]).max()))
    for name in span_names(data):
        p = f"spans/{name}/"
        out[f"max_tension_{name}"] = float(data[p + "tension_max"].max())
        out[f"min_tension_{name}"] = float(data[p + "tension_min"].min())
        out[f"max_elongation_{name}"] = float(data[p + "elongation"].max())
        if cruise.any():
            out[f"cruise_mean_tension_{name}"] = float(data[p + "tension_mean"][cruise].mean())
            out[f"cruise_mean_elongation_{name}"] = float(data[p + "elongation"][cruise].mean())
        if p + "sag" in data:  # the planar cable: sag and transverse motion
            out |= _planar_span(name, {k: data[p + k] for k in _PLANAR_CHANNELS})
        slack = np.asarray(data[p + "slack_count"]) > 0
        out[f"slack_steps_{name}"] = int(np.count_nonzero(slack))
        if not cfg.cable.slack:  # a linear string may carry compression: count it
            out[f"compressive_steps_{name}"] = int(np.count_nonzero(data[p + "tension_min"] < 0))
        # when the span first went slack (absent: never), and where, with per-element data
        if slack.any():
            first = int(np.argmax(slack))
            out[f"first_slack_time_{name}"] = float(time[first])
            if p + "slack" in data:
                out[f"first_slack_element_{name}"] = int(np.argmax(data[p + "slack"][first]))
    if "drive/saturation" in data:  # the drive's limits (issue 24): when they held it
        sat = np.asarray(data["drive/saturation"]) != 0
        dt = np.diff(time, prepend=time[0])
        out["saturated_steps"] = int(np.count_nonzero(sat))
        out["saturated_time"] = float(dt[sat].sum())
        if sat.any():
            out["first_saturation_time"] = float(time[int(np.argmax(sat))])
            out["last_saturation_time"] = float(time[len(sat) - 1 - int(np.argmax(sat[::-1]))])
    if "vehicle/transverse_position" in data:  # a free vehicle (planar cable)
        w = np.asarray(data["vehicle/transverse_position"])
        out["vehicle_transverse_at_rest"] = float(w[0])
        out["vehicle_transverse_amplitude"] = float(np.abs(w - w[0]).max())
    return out


_PLANAR_CHANNELS = ("sag", "transverse_max", "transverse_mid", "angle_start", "angle_end")


def _planar_span(name: str, ch: Mapping[str, np.ndarray]) -> dict[str, float]:
    """A planar span's summary: its sag at rest (the first record: the initial state,
    static or unloaded, solver.initial) and its extremes, the largest transverse
    displacement, the transverse amplitude (largest change of w at mid-span from its value
    at rest) and the extremes of the end angles (m, rad)."""
    sag, mid = np.asarray(ch["sag"]), np.asarray(ch["transverse_mid"])
    out = {
        f"sag_at_rest_{name}": float(sag[0]),
        f"sag_min_{name}": float(sag.min()),
        f"sag_max_{name}": float(sag.max()),
        f"transverse_max_{name}": float(np.max(ch["transverse_max"])),
        f"transverse_amplitude_{name}": float(np.abs(mid - mid[0]).max()),
    }
    for end in ("start", "end"):
        a = np.asarray(ch[f"angle_{end}"])
        out[f"angle_{end}_min_{name}"] = float(a.min())
        out[f"angle_{end}_max_{name}"] = float(a.max())
    return out
