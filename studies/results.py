"""HDF5 results: a writer that records a run as it goes, and a reader.

Layout (docs/hdf5.md): one group per run, holding ``time`` (a dimension scale) and
one resizable dataset per output channel, first axis = output step; ``audit/`` with
the cumulative work and stored energies; ``remesh/`` with the remesh events; the
resolved config (TOML text), code and package versions and the run status as
attributes.  Every dataset carries its SI unit in the attribute ``units``.

A run is written with ``complete = False`` and flushed every few records; only a
run that reached its end time is marked ``complete = True``.  A failed run keeps
what it wrote, with ``status`` giving the error.
"""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import h5py
import numpy as np

__all__ = ["RunWriter", "RunData", "read_run", "list_runs", "provenance"]

_PACKAGES = ("numpy", "scipy", "numba", "h5py", "scikit-sparse", "matplotlib")


def _git_version() -> str:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance() -> dict[str, str]:
    """Code version (git), package versions and creation time, as strings."""
    pk = {}
    for p in _PACKAGES:
        try:
            pk[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pk[p] = "not installed"
    return {
        "code_version": _git_version(),
        "package_versions": json.dumps(pk),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


class RunWriter:
    """Record one run into group ``name`` of an HDF5 file.

    Parameters
    ----------
    path : path-like
        File; created if missing, else opened for appending.
    name : str
        Group of this run.  An existing group is an error unless ``overwrite``.
    config_text : str
        The resolved config as TOML.
    attrs : dict
        Further attributes of the run group (model kind, DOF count, ...).
    flush_every, flush_seconds : int, float
        Records are written and the file flushed every ``flush_every`` records or
        ``flush_seconds`` of wall time, whichever comes first: what an interrupted run is
        guaranteed to keep.
    """

    def __init__(
        self,
        path: str | Path,
        name: str,
        *,
        config_text: str,
        attrs: dict[str, Any] | None = None,
        overwrite: bool = False,
        flush_every: int = 200,
        flush_seconds: float = 2.0,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = h5py.File(self.path, "a")
        if name in self.file:
            if not overwrite:
                self.file.close()
                raise FileExistsError(
                    f"{self.path} already holds run {name!r}; pass overwrite (--overwrite) "
                    "to replace it"
                )
            del self.file[name]
        self.group = self.file.create_group(name)
        g = self.group
        g.attrs.update(provenance())
        g.attrs["config"] = config_text
        g.attrs["complete"] = False
        g.attrs["status"] = "running"
        for k, v in (attrs or {}).items():
            g.attrs[k] = v
        self.n = 0
        self.flush_every = flush_every
        self.flush_seconds = flush_seconds
        self._dsets: dict[str, h5py.Dataset] = {}
        self._time = g.create_dataset(
            "time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,)
        )
        self._time.attrs["units"] = "s"
        self._time.make_scale("time")
        self._remesh = g.create_group("remesh")
        self._n_remesh = 0
        self._rbuf: dict[str, list] = {}
        self._last_flush = time.monotonic()
        self._tbuf: list[float] = []
        self._buf: dict[str, list] = {}

    def _dataset(self, key: str, value: np.ndarray, unit: str, description: str) -> h5py.Dataset:
        ds = self._dsets.get(key)
        if ds is None:
            value = np.asarray(value)
            shape = (0, *value.shape)
            # array channels: one chunk per flush block, so a flush writes whole chunks
            # (no read-modify-write of partial chunks through the chunk cache)
            chunk_rows = (
                1024 if value.size <= 64 else max(1, min(self.flush_every, 2**20 // value.size))
            )
            ds = self.group.create_dataset(
                key,
                shape=shape,
                maxshape=(None, *value.shape),
                dtype=value.dtype if value.dtype.kind in "iub" else "f8",
                chunks=(chunk_rows, *value.shape),
            )
            ds.attrs["units"] = unit
            ds.attrs["description"] = description
            ds.dims[0].attach_scale(self._time)
            self._dsets[key] = ds
        return ds

    def append(self, t: float, channels: dict[str, Any]) -> None:
        """Add one output record: ``channels`` maps a key to a :class:`fem.model.Channel`.

        Records are buffered and written in blocks of ``flush_every`` (one resize per
        dataset per block, not per record).
        """
        self._tbuf.append(t)
        for key, ch in channels.items():
            if key not in self._dsets:
                self._dataset(key, ch.value, ch.unit, ch.description)
                self._buf[key] = []
            self._buf[key].append(ch.value)
        if len(self._tbuf) >= self.flush_every or (
            time.monotonic() - self._last_flush > self.flush_seconds
        ):
            self.flush()

    def flush(self) -> None:
        """Write the buffered records and flush the file."""
        m = len(self._tbuf)
        if m == 0:
            return
        n = self.n
        self._time.resize((n + m,))
        self._time[n:] = self._tbuf
        for key, rows in self._buf.items():
            if len(rows) != m:
                raise ValueError(f"channel {key!r} missing from some records")
            ds = self._dsets[key]
            ds.resize((n + m, *ds.shape[1:]))
            ds[n:] = np.asarray(rows)
            rows.clear()
        self._tbuf.clear()
        self.n = n + m
        self._flush_remesh()
        self.file.flush()
        self._last_flush = time.monotonic()

    def histories(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Times and the per-step scalar channels written so far, read back.

        Per-element arrays stay in the file, so memory does not grow with the run.
        """
        self.flush()
        data = {k: ds[()] for k, ds in self._dsets.items() if ds.ndim == 1}
        return self._time[()], data

    def remesh_event(
        self,
        t: float,
        span: str,
        before: np.ndarray,
        after: np.ndarray,
        momentum: tuple[float, float] = (np.nan, np.nan),
    ) -> None:
        """Record one remesh: time, span and element reference lengths before and after (m).

        Events go to ``remesh/<span>/{time, lengths_before, lengths_after, momentum}``, one
        row per event (a span keeps its element count), buffered like the records;
        ``momentum`` is the span's axial momentum before and after the transfer (kg m/s).
        """
        self._rbuf.setdefault(span, []).append(
            (t, np.asarray(before), np.asarray(after), np.asarray(momentum, dtype="f8"))
        )
        self._n_remesh += 1

    def _flush_remesh(self) -> None:
        for span, rows in self._rbuf.items():
            if not rows:
                continue
            g = self._remesh.require_group(span)
            n_el = len(rows[0][1])
            if "time" not in g:
                g.create_dataset(
                    "time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,)
                ).attrs["units"] = "s"
                for k in ("lengths_before", "lengths_after"):
                    g.create_dataset(
                        k, shape=(0, n_el), maxshape=(None, n_el), dtype="f8", chunks=(64, n_el)
                    ).attrs["units"] = "m"
                g.create_dataset(
                    "momentum", shape=(0, 2), maxshape=(None, 2), dtype="f8", chunks=(256, 2)
                ).attrs["units"] = "kg m/s"
            n = g["time"].shape[0]
            m = len(rows)
            cols = (("time", 0), ("lengths_before", 1), ("lengths_after", 2), ("momentum", 3))
            for k, col in cols:
                ds = g[k]
                ds.resize((n + m, *ds.shape[1:]))
                ds[n:] = np.array([r[col] for r in rows])
            rows.clear()

    def close(
        self, *, complete: bool, status: str = "", summary: dict[str, float] | None = None
    ) -> None:
        """Mark the run complete (or not), attach the summary and close the file."""
        if not self.file.id.valid:
            return
        self.flush()
        self._flush_remesh()
        g = self.group
        g.attrs["complete"] = bool(complete)
        g.attrs["status"] = status or ("complete" if complete else "incomplete")
        g.attrs["records"] = self.n
        self._remesh.attrs["count"] = self._n_remesh
        if summary:
            s = g.require_group("summary")
            for k, v in summary.items():
                s.attrs[k] = v
        self.file.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is not None:
            self.close(complete=False, status=f"failed: {type(exc).__name__}: {exc}")
        else:
            self.close(complete=True)


@dataclass
class RunData:
    """One run read back: arrays by key, attributes, summary."""

    name: str
    time: np.ndarray
    data: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict[str, Any]
    summary: dict[str, Any]
    remesh: list[dict[str, Any]]

    @property
    def complete(self) -> bool:
        return bool(self.attrs.get("complete", False))

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]


def list_runs(path: str | Path) -> list[str]:
    """Names of the run groups in a results file."""
    with h5py.File(path, "r") as f:
        return sorted(k for k in f if isinstance(f[k], h5py.Group) and "time" in f[k])


def read_run(path: str | Path, name: str = "run") -> RunData:
    """Read run group ``name`` from ``path`` into memory."""
    with h5py.File(path, "r") as f:
        if name not in f:
            raise KeyError(f"{path} holds no run {name!r}; it has {list_runs(path)}")
        g = f[name]
        data: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}

        def visit(key: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset) and not key.startswith("remesh/") and key != "time":
                data[key] = obj[()]
                units[key] = obj.attrs.get("units", "")

        g.visititems(visit)
        remesh = []
        for span, e in g["remesh"].items() if "remesh" in g else ():
            before, after = e["lengths_before"][()], e["lengths_after"][()]
            P = e["momentum"][()]
            for i, t in enumerate(e["time"][()]):
                remesh.append(
                    {
                        "time": float(t),
                        "span": span,
                        "lengths_before": before[i],
                        "lengths_after": after[i],
                        "momentum_before": P[i, 0],
                        "momentum_after": P[i, 1],
                    }
                )
        remesh.sort(key=lambda ev: ev["time"])  # stable: same-time events keep span order
        summary = dict(g["summary"].attrs) if "summary" in g else {}
        return RunData(
            name=name,
            time=g["time"][()],
            data=data,
            units=units,
            attrs=dict(g.attrs),
            summary=summary,
            remesh=remesh,
        )
