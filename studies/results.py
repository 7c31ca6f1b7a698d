"""HDF5 results: a writer that records a run as it goes, and a reader.

Layout (docs/hdf5.md): one group per run, holding ``time`` (a dimension scale) and
one resizable dataset per output channel, first axis = output step; ``audit/`` with
the cumulative work and stored energies; ``remesh/`` with the remesh events; the
resolved config (TOML text), code and package versions and the run status as
attributes.  Every dataset carries its SI unit in the attribute ``units``.

A run is written with ``complete = False`` and flushed every few records; only a
run that reached its end time is marked ``complete = True``.  A failed run keeps
what it wrote, with ``status`` giving the error.

What a reader may trust (docs/reliability.md): the attribute ``records`` is advanced only
after the records of a flush have been written and flushed, so the first ``records`` rows of
every dataset are data; rows beyond it (a block cut off by a full disk or a killed
process) are not, and :func:`read_run` never returns them.  A writer first takes the
project's own lock on ``<file>.lock`` (:mod:`studies.filelock`), so a second writer of
the same file stops before it opens it, whatever ``HDF5_USE_FILE_LOCKING`` says.
"""

from __future__ import annotations

import datetime as _dt
import errno
import functools
import json
import os
import re
import subprocess
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from studies import filelock

__all__ = [
    "CONVENTIONS",
    "write_array",
    "DamagedResultsError",
    "OutputError",
    "OutputPathError",
    "RunWriter",
    "set_labels",
    "mark_conventions",
    "RunData",
    "check_no_symlink_loop",
    "check_output_file",
    "check_run_name",
    "read_run",
    "list_runs",
    "mark_failed",
    "provenance",
    "run_state",
]

_PACKAGES = ("numpy", "scipy", "numba", "h5py", "scikit-sparse", "matplotlib")

# The metadata conventions every file follows where they apply (docs/hdf5.md): CF 1.10's
# ``units`` and ``long_name`` on each variable (which xarray's plots use to label axes),
# ``coordinates`` for scalar coordinates, and this value as the root attribute
# ``Conventions``; CF 1.8 is the first with groups.
CONVENTIONS = "CF-1.10"


def set_labels(obj: Any, units: str, description: str) -> None:
    """Give a dataset (or an ``xarray`` variable's attrs dict) its ``units`` and its
    ``description``, also as CF's ``long_name``."""
    attrs = obj if isinstance(obj, dict) else obj.attrs
    attrs["units"] = units
    attrs["long_name"] = description
    attrs["description"] = description


def mark_conventions(f: h5py.File) -> None:
    """The root attribute ``Conventions`` of a file the project writes."""
    f.attrs["Conventions"] = CONVENTIONS


@functools.lru_cache(maxsize=1)
def _git_version() -> str:
    """``git describe --always --dirty --tags`` of the code, once per process.  Run with
    ``-C`` and inherited descriptors so that subprocess can spawn it without forking this
    (large, Numba-laden) process: 0.1 s per call otherwise."""
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--tags"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
            close_fds=False,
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


from studies.errors import DamagedResultsError, OutputError, OutputPathError  # noqa: E402


def check_run_name(name: str) -> None:
    """A run name is one HDF5 group name: a single path component.

    ``run/time`` would address a dataset inside another run (and ``--overwrite`` would
    delete it), ``.`` is the file's root group and ``..`` its parent.
    """
    if (
        not isinstance(name, str)
        or name in ("", ".", "..")
        or "/" in name
        or name != name.strip()
        or not name.isprintable()
    ):
        raise ValueError(
            f"run name {name!r}: must be a single name of printable characters, without "
            "'/' and without spaces at either end, not empty, '.' or '..' (--name)"
        )


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except OSError:  # a component too long, say: it does not exist
        return False


def check_no_symlink_loop(path: str | Path, option: str = "--out") -> None:
    """:class:`OutputPathError` naming ``option`` if ``path`` runs through a symbolic link
    loop (:func:`studies.filelock.symlink_loop`)."""
    loop = filelock.symlink_loop(path)
    if loop is not None:
        what = f"{option} {path}" + ("" if loop == Path(path).absolute() else f": {loop}")
        raise OutputPathError(
            f"{what} is a symbolic link loop (a link that leads back to itself, or too many "
            "links in a row): give another path, or fix the link"
        )


def _existing_ancestor(path: Path) -> Path:
    p = path.absolute().parent
    while not _exists(p) and p != p.parent:
        p = p.parent
    return p


def _check_name_length(p: Path, option: str) -> None:
    """Each path component within the filesystem's limit (255 bytes on most), the file's
    name with room for its lock sidecar's ``.lock``: beyond it a check of the path raised
    ``OSError: File name too long`` as a traceback."""
    folder = _existing_ancestor(p)
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    for part in p.parts[:-1]:
        if len(os.fsencode(part)) > limit:
            raise OutputPathError(
                f"{option} {p}: the folder name {part[:20]}... is longer than {limit} bytes"
            )
    n = len(os.fsencode(p.name))
    if n + len(".lock") > limit:
        raise OutputPathError(
            f"{option}: the file name is {n} bytes long; at most {limit - len('.lock')} "
            f"(the filesystem allows {limit}, and the lock file beside it adds '.lock')"
        )


def check_output_file(path: str | Path, *, option: str = "--out", hdf5: bool = True) -> Path:
    """Check, without touching anything, that ``path`` can be an HDF5 results file (or,
    with ``hdf5 = False``, any output file).

    Raises :class:`OutputPathError` naming ``option`` if it is a directory, an existing
    file that is not HDF5, or in a folder that cannot be written (a read-only
    filesystem, no permission, a file where a folder should be), or if the path runs
    through a symbolic link loop.
    """
    import h5py

    p = Path(path)
    check_no_symlink_loop(p, option)
    _check_name_length(p, option)
    if p.is_dir():
        raise OutputPathError(f"{option} {p} is a directory: give a file name, e.g. {p}/run.h5")
    if p.exists():
        if not p.is_file():
            raise OutputPathError(f"{option} {p} is not a regular file: give another file name")
        if hdf5 and not h5py.is_hdf5(p):
            raise OutputPathError(
                f"{option} {p} exists and is not an HDF5 file: give another file name "
                "(it is left as it is)"
            )
    folder = _existing_ancestor(p)
    if not folder.is_dir():
        raise OutputPathError(f"{option} {p}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        reason = "read-only file system" if _read_only(folder) else "permission denied"
        raise OutputPathError(f"{option} {p}: cannot write in {folder} ({reason})")
    return p


def _read_only(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


# Free disk space kept in the lock sidecar for the metadata HDF5 writes when a run is
# closed: measured, a run with full fields at 16 elements per span closed cleanly on a
# full disk with 1 MiB freed (and crashed with 0).  The reserve also holds one flush
# block of records, the most raw data a failed flush can leave pending in HDF5's caches.
RESERVE_METADATA = 1 << 20  # bytes
# Most bytes of record values buffered before a flush: with per-element fields of a fine
# mesh, 200 records would otherwise hold 200 x 25 B per element (5 GB at 1e6 elements).
FLUSH_BYTES = 64 << 20
# Largest chunk cache of a dataset (_one_chunk_cache); HDF5 1.x's default
CHUNK_CACHE_MAX = 1 << 20
# Bytes of record values a flush writes in one block (one resize and one write per dataset),
# if that is more than ``flush_every`` records.  With small records (a coarse mesh, every
# step) each block's hundred-odd resizes and writes take about 6 ms: 60 000 records of the
# 16-per-span case took 2.3 s in blocks of 200 records against 0.4 s of loop, 0.95 s in
# blocks of 1 MiB, 0.63 s of 2 MiB, 0.52 s of 4 MiB.  The reserve holds a block's chunks,
# so larger blocks leave less of a full disk to records (4 MiB: 60 records on the 8 MiB
# tmpfs of the full-disk test, which asks for more than 100; 2 MiB: 3030, as before).
BLOCK_BYTES = 2 << 20

_ERRNO_TEXT = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large",
    errno.EIO: "input/output error",
    errno.EROFS: "read-only file system",
}


def _errno_of(exc: BaseException) -> int | None:
    """errno of an OSError, or the ``errno = N`` that HDF5 puts in its messages (h5py
    reports a failed write as RuntimeError or OSError with the errno only in the text)."""
    m = re.search(r"errno = (\d+)", str(exc))
    if m:
        return int(m.group(1))
    return exc.errno if isinstance(exc, OSError) and exc.errno else None


def _write_reason(exc: BaseException) -> tuple[int, str]:
    code = _errno_of(exc) or errno.EIO
    text = _ERRNO_TEXT.get(code) or os.strerror(code).lower()
    return code, text


def write_array(
    group: h5py.Group,
    name: str,
    data: Any,
    units: str,
    description: str,
    dims: tuple[str, ...] = (),
    coords: dict[str, Any] | None = None,
) -> h5py.Dataset:
    """Write ``data`` as dataset ``name`` of ``group`` with SI ``units``, a
    ``description`` and named axes, so that the file opens with plain h5py and in
    ``xarray.open_datatree(path, engine="h5netcdf")``.

    Each axis k is the dimension ``dims[k]``: a dimension-scale dataset of that name in
    ``group`` or, as netCDF scopes dimensions, in one of its parent groups (the nearest).
    A dimension not found is made in ``group`` from ``coords[dims[k]]`` (``values``,
    ``(values, units)`` or ``(values, units, description)``) or, without one, the index
    0..n-1; a parent's scale is hard-linked into ``group`` under its name (no copy), so
    that the group's coordinates are its own.  A 1-D dataset named like its dimension
    (``name == dims[0]``) is that dimension's scale itself: a coordinate with its own
    units and description.  A
    dimension already defined must have the same length (netCDF forbids a child group
    redefining a parent's dimension with another length): ``ValueError`` otherwise.
    A scalar takes no dims.
    """
    data = _text_as_hdf5(np.asarray(data))
    if len(dims) != data.ndim:
        raise ValueError(f"{group.name}/{name}: {data.ndim} axes but dims {dims}")
    if data.ndim == 1 and dims[0] == name:  # a coordinate: the dimension scale itself
        _check_dim(group, name, data.shape[0], name, own=False)
        ds = group.create_dataset(name, data=data)
        set_labels(ds, units, description)
        ds.make_scale(name)
        return ds
    scales = []
    for k, dim in enumerate(dims):
        n = data.shape[k]
        sc = _check_dim(group, dim, n, name)
        if sc is not None and dim not in group:
            # a parent's scale, also linked here: a group opened alone
            # (``xr.open_dataset(path, group=...)``) then has it as a coordinate
            group[dim] = sc
        if sc is None:
            value = (coords or {}).get(dim)
            unit, text = "1", f"the {dim} axis"
            if isinstance(value, tuple):
                value, unit, *rest = value
                text = rest[0] if rest else text
            values = np.arange(n) if value is None else _text_as_hdf5(np.asarray(value))
            if values.shape != (n,):
                raise ValueError(
                    f"{group.name}/{name}: coordinate {dim!r} has shape {values.shape}, "
                    f"the axis {n} entries"
                )
            sc = group.create_dataset(dim, data=values)
            set_labels(sc, unit, text)
            sc.make_scale(dim)
        scales.append(sc)
    ds = group.create_dataset(name, data=data)
    set_labels(ds, units, description)
    for k, sc in enumerate(scales):
        ds.dims[k].attach_scale(sc)
    return ds


def _text_as_hdf5(a: np.ndarray) -> np.ndarray:
    """Strings (NumPy ``U`` or Python ``str`` objects) as HDF5 variable-length UTF-8."""
    if a.dtype.kind == "U" or (a.dtype.kind == "O" and all(isinstance(x, str) for x in a.flat)):
        return a.astype(h5py.string_dtype())
    return a


def _check_dim(
    group: h5py.Group, dim: str, n: int, name: str, *, own: bool = True
) -> h5py.Dataset | None:
    """The dimension scale ``dim`` seen from ``group`` (its own, else the nearest parent's;
    ``own = False``: parents only), checked to have ``n`` entries; None if there is none."""
    g = group if own else (group.parent if group.name != "/" else None)
    while g is not None:
        sc = g.get(dim)
        if isinstance(sc, h5py.Dataset) and sc.is_scale:
            if sc.shape != (n,):
                raise ValueError(
                    f"{group.name}/{name}: axis {dim!r} has {n} entries, the dimension "
                    f"{sc.name} has {sc.shape[0]}"
                )
            return sc
        g = g.parent if g.name != "/" else None
    return None


def dataset_chunk_rows(size: int, flush_every: int) -> int:
    """Records per HDF5 chunk of a channel of ``size`` values per record: 1024 for
    scalars and short arrays; for arrays one chunk per flush block (a flush then writes
    whole chunks, no read-modify-write of partial chunks through the chunk cache) of at
    most 2**20 values (8 MiB)."""
    return 1024 if size <= 64 else max(1, min(flush_every, 2**20 // size))


class _Rows:
    """Records buffered for one dataset until a flush: the first ``n`` rows of ``rows``, an
    array kept from flush to flush (grown by doubling), so that buffering a block is one copy
    into memory already in use rather than a new array each time."""

    __slots__ = ("rows", "n")

    def __init__(self, tail: tuple[int, ...], dtype: np.dtype) -> None:
        self.rows = np.empty((0, *tail), dtype)
        self.n = 0

    def add(self, value: np.ndarray) -> None:
        m = value.shape[0]
        if self.n + m > self.rows.shape[0]:
            shape = (max(2 * self.rows.shape[0], self.n + m), *self.rows.shape[1:])
            grown = np.empty(shape, self.rows.dtype)
            grown[: self.n] = self.rows[: self.n]
            self.rows = grown
        self.rows[self.n : self.n + m] = value
        self.n += m


def _append_rows(ds: h5py.Dataset, tail: tuple[int, ...], n: int, rows: np.ndarray) -> None:
    """Grow ``ds`` from n records (each of shape ``tail``) by ``rows`` and write them:
    h5py's resize and slice assignment, without their queries of the dataset's shape."""
    m = rows.shape[0]
    ds.id.set_extent((n + m, *tail))
    rows = np.ascontiguousarray(rows, dtype=ds.dtype)
    file_space = ds.id.get_space()
    file_space.select_hyperslab((n, *(0 for _ in tail)), (m, *tail))
    ds.id.write(h5py.h5s.create_simple(rows.shape), file_space, rows)


def _one_chunk_cache(chunks: tuple[int, ...], itemsize: int = 8) -> dict:
    """create_dataset arguments that give a growing dataset a chunk cache of one chunk
    (of at most ``CHUNK_CACHE_MAX`` bytes): the chunk being filled stays in memory until
    it is whole, and nothing else is kept.  A larger chunk bypasses the cache (as every
    chunk did under HDF5 1.x's 1 MiB default once it was larger than that).

    HDF5 2.0's default cache is 8 MiB per dataset, which kept up to 8 MiB of written
    chunks of every dataset of a run: with per-element fields, the peak memory rose over
    the first second of a run by 75 MB (axial rig, 512 per span) to 180 MB (planar, 128
    per span), and only then levelled off (measured)."""
    nbytes = int(np.prod(chunks)) * itemsize + 4096
    return {
        "rdcc_nbytes": nbytes if nbytes <= CHUNK_CACHE_MAX else 0,
        "rdcc_nslots": 11,
        "rdcc_w0": 1.0,
    }


def _hold_metadata(f: h5py.File) -> None:
    """Keep ``f``'s changed metadata in memory until the next flush.

    HDF5 otherwise writes a dataset's new extent whenever its metadata cache evicts it,
    so that a process killed in the middle of a block (SIGKILL) left some datasets a
    block longer than others (measured: 1 in 40 kills at random moments).  With
    evictions off (which needs the cache's automatic resizing off) the file on disk
    changes its extents only in ``H5Fflush``, a millisecond per block.  The cache then
    holds every metadata entry of the file: the object headers and chunk indices, a few
    kB per MB of records.
    """
    mdc = f.id.get_mdc_config()
    mdc.evictions_enabled = False
    mdc.incr_mode = 0  # H5C_incr__off
    mdc.flash_incr_mode = 0  # H5C_flash_incr__off
    mdc.decr_mode = 0  # H5C_decr__off
    f.id.set_mdc_config(mdc)


def _same_rows(got: np.ndarray, want: np.ndarray) -> int:
    """How many leading rows of ``got`` (read back) equal ``want`` (NaN equal to NaN)."""
    g = min(len(got), len(want))
    if g == 0:
        return 0
    a, b = got[:g].reshape(g, -1), want[:g].reshape(g, -1)
    same = ((a == b) | ((a != a) & (b != b))).all(axis=1)
    return g if same.all() else int(np.argmin(same))


def _stored_status(path: Path, name: str) -> tuple[str, int] | None:
    """``(status, records)`` of run ``name`` as the closed file holds them; None if they
    cannot be read."""
    try:
        with h5py.File(path, "r") as f:
            g = f[name]
            return _text(g.attrs["status"]), int(g.attrs["records"])
    except (OSError, RuntimeError, KeyError, ValueError, TypeError):
        return None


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
    flush_every, flush_seconds, flush_bytes : int, float, int
        Records are written and the file flushed every ``flush_every`` records,
        ``flush_seconds`` of wall time or ``flush_bytes`` of buffered values, whichever
        comes first: what an interrupted run is guaranteed to keep, and a bound on the
        memory the buffer takes (studies.resources counts on it).
    coords : dict
        Scalar coordinates of the run, ``name -> (value, units, description)``: a sweep's
        grid values.  Each is a 0-d dataset of the run group, hard-linked into every group
        of records and named in each record dataset's CF ``coordinates`` attribute, so
        that xarray gives it to every variable (and ``xr.open_mfdataset`` can stack runs
        along it).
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
        flush_bytes: int = FLUSH_BYTES,
        coords: dict[str, tuple[Any, str, str]] | None = None,
    ) -> None:
        check_run_name(name)
        self._coords = dict(coords or {})
        self.path = check_output_file(path)
        self.name = name
        self._closed = False
        self._failure: OutputError | None = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._lock = filelock.acquire(self.path)
        except filelock.FileLockedError:
            raise
        except OSError as exc:
            where = _existing_ancestor(self.path)
            raise OutputPathError(
                f"--out {self.path}: cannot write in {where} ({exc.strerror or exc})"
            ) from None
        try:
            self._open(name, config_text, attrs, overwrite)
        except BaseException:
            f = getattr(self, "file", None)
            if f is not None and f.id.valid:
                f.close()
            self._lock.release()
            raise
        self.flush_every = flush_every
        self.flush_seconds = flush_seconds
        self.flush_bytes = flush_bytes
        self._record_bytes = 0
        # the block written but not yet flushed (records), and its remesh events per span
        # (first row, times): what a failed flush may still keep (_recover_block)
        self._base = self._pos = self._pending = 0
        self._block_events: dict[str, tuple[int, list[float]]] = {}
        self._last_flush = time.monotonic()
        self._tbuf = _Rows((), np.dtype("f8"))
        self._buf: dict[str, _Rows] = {}

    def _open(
        self, name: str, config_text: str, attrs: dict[str, Any] | None, overwrite: bool
    ) -> None:
        try:
            self._lock.reserve(RESERVE_METADATA)
        except OSError as exc:
            code, reason = _write_reason(exc)
            raise OutputError(
                code, f"{reason}: cannot start writing {self.path}; nothing was written"
            ) from None
        try:
            self.file = h5py.File(self.path, "a")
        except OSError as exc:  # checked above, so: the file changed, or the disk is full
            raise OutputPathError(
                f"--out {self.path}: cannot open it as HDF5 ({str(exc).splitlines()[0]})"
            ) from None
        self._lock.cover()  # the file's identity: a new file has one only now (filelock)
        _hold_metadata(self.file)
        if name in self.file:
            if not overwrite:
                raise FileExistsError(
                    f"{self.path} already holds run {name!r}; pass overwrite (--overwrite) "
                    "to replace it"
                )
            del self.file[name]
        self.group = self.file.create_group(name)
        mark_conventions(self.file)
        g = self.group
        g.attrs.update(provenance())
        g.attrs["config"] = config_text
        g.attrs["complete"] = False
        g.attrs["status"] = "running"
        g.attrs["records"] = 0
        for k, v in (attrs or {}).items():
            g.attrs[k] = v
        self.n = 0
        self._dsets: dict[str, h5py.Dataset] = {}
        self._time = g.create_dataset(
            "time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,),
            **_one_chunk_cache((1024,)),
        )  # fmt: skip
        set_labels(self._time, "s", "output times")
        self._time.attrs["long_name"] = "time"
        self._time.make_scale("time")
        # groups of records other than the run's, each with a hard link ``time`` to the
        # run's scale: the coordinate of every group that xarray opens alone (netCDF
        # scoping shows a parent's dimension in a group, not its coordinate variable)
        self._time_groups: list[h5py.Group] = []
        self._coord_dsets = [
            write_array(g, k, value, units, text)
            for k, (value, units, text) in self._coords.items()
        ]
        self._coord_names = " ".join(self._coords)
        # per dataset, fixed at its creation (h5py asks HDF5 each time it is read):
        # the shape of a record and (rows, bytes) of a chunk, the time's first
        self._tails: dict[str, tuple[int, ...]] = {}
        self._chunking: list[tuple[int, int]] = [(1024, 1024 * 8)]
        self._remesh = g.create_group("remesh")
        self._remesh.attrs["count"] = 0
        self._n_remesh = 0
        self._remesh_rows: dict[str, int] = {}
        self._rbuf: dict[str, list] = {}
        self._remesh_dsets: dict[tuple[str, str], h5py.Dataset] = {}
        self._remesh_groups: dict[str, h5py.Group] = {}
        # each span's width of the events' lengths: its element count, or for a drum's span
        # that gains or loses elements the most it can have (NaN past each event's count)
        self._remesh_elements: dict[str, int] = {}
        self.file.flush()

    def _scale(self, group: h5py.Group, dim: str, n: int) -> h5py.Dataset:
        """The dimension scale ``dim`` (length n, the index 0..n-1) of ``group``."""
        if dim in group:
            sc = group[dim]
            if sc.shape != (n,):
                raise ValueError(
                    f"{group.name}/{dim}: a second array axis named {dim!r} with {n} entries "
                    f"instead of {sc.shape[0]}"
                )
            return sc
        sc = group.create_dataset(dim, data=np.arange(n, dtype=np.int64))
        set_labels(sc, "1", f"{dim} index, from the span's start")
        sc.make_scale(dim)
        return sc

    def _dataset(
        self, key: str, value: np.ndarray, unit: str, description: str, dim: str = ""
    ) -> h5py.Dataset:
        ds = self._dsets.get(key)
        if ds is None:
            value = np.asarray(value)
            shape = (0, *value.shape)
            chunk_rows = dataset_chunk_rows(value.size, self.flush_every)
            dtype = value.dtype if value.dtype.kind in "iub" else np.dtype("f8")
            ds = self.group.create_dataset(
                key,
                shape=shape,
                maxshape=(None, *value.shape),
                dtype=dtype,
                chunks=(chunk_rows, *value.shape),
                **_one_chunk_cache((chunk_rows, *value.shape), dtype.itemsize),
            )
            set_labels(ds, unit, description)
            ds.dims[0].attach_scale(self._time)
            parent = ds.parent
            if "time" not in parent:
                parent["time"] = self._time
                self._time_groups.append(parent)
                for c in self._coord_dsets:
                    parent[c.name.rsplit("/", 1)[-1]] = c
            if self._coord_names:
                ds.attrs["coordinates"] = self._coord_names
            if value.ndim == 1:  # an array per record: its axis is a named dimension
                ds.dims[1].attach_scale(self._scale(ds.parent, dim or "element", value.shape[0]))
            elif value.ndim > 1:
                raise ValueError(f"channel {key!r}: at most one array axis per record")
            self._dsets[key] = ds
            self._tails[key] = value.shape
            self._chunking.append((chunk_rows, chunk_rows * value.size * dtype.itemsize))
        return ds

    def append(self, t: float, channels: dict[str, Any]) -> None:
        """Add one output record: ``channels`` maps a key to a :class:`fem.model.Channel`.

        Records are buffered and written in blocks (one resize per dataset per block, not
        per record; :meth:`flush`).
        """
        self.append_block(
            np.array([t], dtype="f8"),
            {
                k: type(ch)(np.asarray(ch.value)[None], ch.unit, ch.description, ch.dim)
                for k, ch in channels.items()
            },
        )

    def append_block(self, t: np.ndarray, channels: dict[str, Any]) -> None:
        """Add a block of records: times ``t`` (m,) and channels whose values have the m
        records along their first axis (``fem.model.Layout.columns``).  The arrays are
        copied (into the writer's buffers, which a flush empties and later blocks reuse);
        blocks are buffered and written together at a flush."""
        if self._failure is not None:
            raise self._failure
        m_new = len(t)
        if m_new == 0:
            return
        self._tbuf.add(np.asarray(t))
        for key, ch in channels.items():
            value = np.asarray(ch.value)
            if value.shape[0] != m_new:
                raise ValueError(f"channel {key!r}: {value.shape[0]} records, times {m_new}")
            if key not in self._dsets:
                ds = self._dataset(key, value[0], ch.unit, ch.description, getattr(ch, "dim", ""))
                self._buf[key] = _Rows(value.shape[1:], ds.dtype)
                self._record_bytes += value[0].nbytes
            elif value.shape[1:] != self._tails[key]:
                raise ValueError(
                    f"channel {key!r}: records of shape {value.shape[1:]}, not {self._tails[key]}"
                )
            self._buf[key].add(value)
        m = self._tbuf.n
        if (
            m >= self.flush_every
            or m * self._record_bytes >= self.flush_bytes
            or time.monotonic() - self._last_flush > self.flush_seconds
        ):
            self.flush()

    def flush(self) -> None:
        """Write the buffered records, in blocks of ``flush_every`` records or
        ``BLOCK_BYTES`` of values, whichever is more, and flush the file.

        Each block is committed on its own: its data (and the remesh events up to its last
        record) are written and flushed first, then the attribute ``records`` that counts
        them, so ``records`` is advanced only after the records are in the file, and a
        write that fails loses no block before it (one failed write used to discard the
        whole flush: 73 of 3473 rows kept on a full disk).  Two HDF5 flushes per block: a
        process killed inside a flush can leave HDF5's metadata inconsistent, so there are
        no more of them than that order needs.
        If a write fails (a full disk), the run is closed with status ``failed:
        <reason>`` where that can still be written, and :class:`OutputError` is raised:
        the records of the blocks before are kept, and those of a block whose flush
        failed as far as they read back (:meth:`_recover_block`).
        """
        if self._failure is not None:
            raise self._failure
        m = self._tbuf.n
        if m == 0:
            return
        for key, rows in self._buf.items():
            if rows.n != m:
                raise ValueError(f"channel {key!r} missing from some records")
        # one array per channel, written block by block from the cursor self._pos; the
        # cursor's row in the file is self._base + self._pos
        self._base, self._pos = self.n, 0
        try:
            while self._pos < m:
                k = min(self._block_rows(), m - self._pos)
                # room for this block in the reserve, so a failed write can still be closed
                self._lock.reserve(RESERVE_METADATA + self._block_bytes(k))
                self._block_events = {}
                self._write_block(k)
                last = self._pos + k == m
                self._flush_remesh(None if last else float(self._tbuf.rows[self._pos + k - 1]))
                self._pending = k
                self.file.flush()  # the data first, then the attribute that counts it
                self._pending = 0
                self._pos += k
                self.n = self._base + self._pos
                self.group.attrs["records"] = self.n
                self._remesh.attrs["count"] = sum(self._remesh_rows.values())
                for span, rows in self._remesh_rows.items():
                    self._remesh[span].attrs["rows"] = rows
                self.file.flush()
        except (OSError, RuntimeError) as exc:  # h5py reports failed writes as either
            self._write_failed(exc)
        finally:
            self._tbuf.n = 0
            for rows in self._buf.values():
                rows.n = 0
        self._last_flush = time.monotonic()

    def _block_rows(self) -> int:
        """Records per block: ``flush_every``, or more if they fit in ``BLOCK_BYTES``."""
        return max(self.flush_every, BLOCK_BYTES // max(self._record_bytes, 1))

    def _block_bytes(self, m: int) -> int:
        """Disk space the next block of ``m`` records (from the cursor) takes: the chunks
        it starts, whole (HDF5 allocates chunks, not rows; a chunk the last block started
        is already allocated)."""
        n, total = self._base + self._pos, 0
        for rows, chunk_bytes in self._chunking:
            total += (-(-(n + m) // rows) - -(-n // rows)) * chunk_bytes
        return total

    def _write_block(self, m: int) -> None:
        """Resize every dataset by the next ``m`` buffered records (from the cursor) and
        write them (not flushed: :meth:`flush` does that, block by block)."""
        lo = self._pos
        n = self._base + lo
        _append_rows(self._time, (), n, self._tbuf.rows[lo : lo + m])
        for key, rows in self._buf.items():
            _append_rows(self._dsets[key], self._tails[key], n, rows.rows[lo : lo + m])

    def _write_failed(self, exc: BaseException) -> None:
        """Close the file after a failed write, with a status that says so; raise.

        What the message says of the status is read back from the closed file: HDF5 may
        write the status when it closes the file even where the flush after it failed (the
        message used to say "its status could not be written" and the file had it)."""
        code, reason = _write_reason(exc)
        self._lock.free_reserve()  # the room HDF5 needs to write the metadata and close
        remesh_rows = self._recover_block()
        t_last = float(self._time[self.n - 1]) if self.n else float("nan")
        kept = f"kept {self.n} records, to t = {t_last:.6g} s" if self.n else "no records kept"
        status = f"failed: {reason} ({kept})"
        try:
            for span, rows in remesh_rows.items():
                self._remesh[span].attrs["rows"] = rows
            if remesh_rows:
                self._remesh.attrs["count"] = sum(
                    int(g.attrs.get("rows", 0)) for g in self._remesh.values()
                )
            self.group.attrs["complete"] = False
            self.group.attrs["status"] = status
            self.group.attrs["records"] = self.n
            self.file.flush()
        except (OSError, RuntimeError):
            pass  # the close may still write it; read back below
        self._close_file(release=False)
        try:
            found = _stored_status(self.path, self.name)
        finally:
            self._lock.release()
        self._closed = True
        if found == (status, self.n):
            note = f"marked '{status}'"
        elif found is None:
            note = f"its status could not be written, and the file cannot be read back ({kept})"
        else:
            note = (
                f"its status could not be written ({kept}): the file says '{found[0]}', "
                f"{found[1]} records"
            )
        self._failure = OutputError(code, f"{reason} writing {self.path}: run {self.name!r} {note}")
        raise self._failure from None

    def _recover_block(self) -> dict[str, int]:
        """After a failed flush of a written block (the reserve given back): flush again,
        and keep the block's leading records that read back as written (every dataset,
        row by row) in ``self.n``.  Returns the remesh ``rows`` of each span that gained
        events with them.

        On a full disk HDF5's flush fails in the middle of a block it has written (its
        chunks and extents; measured, 1297 rows of 2 MiB on an 8 MiB tmpfs), and the
        reserve then makes room for them.  Records are kept only as read back: a chunk
        that HDF5 dropped after the failed write reads as its fill value, not as data."""
        k, self._pending = self._pending, 0
        if not k:
            return {}
        lo, n0 = self._pos, self._base + self._pos
        try:
            self.file.flush()
            good = k
            pairs = [(self._time, self._tbuf)]
            pairs += [(self._dsets[key], rows) for key, rows in self._buf.items()]
            for ds, rows in pairs:
                good = min(good, _same_rows(ds[n0 : n0 + good], rows.rows[lo : lo + good]))
                if not good:
                    return {}
            t_kept = float(self._tbuf.rows[lo + good - 1])
            remesh_rows = {}
            for span, (first, times) in self._block_events.items():
                got = self._remesh[span]["event_time"][first : first + len(times)]
                same = [a == b and b <= t_kept for a, b in zip(got, times, strict=False)]
                remesh_rows[span] = first + (same.index(False) if False in same else len(same))
        except (OSError, RuntimeError):
            return {}
        self.n = n0 + good
        return remesh_rows

    def _close_file(self, release: bool = True) -> None:
        self._dsets, self._buf, self._rbuf, self._remesh_dsets = {}, {}, {}, {}
        self._remesh_groups, self._remesh_elements = {}, {}
        self._time_groups = []
        self._time = self.group = self._remesh = None  # type: ignore[assignment]
        try:
            if self.file.id.valid:
                self.file.close()
        except (OSError, RuntimeError):
            pass
        if release:
            self._lock.release()

    @property
    def failed(self) -> bool:
        """True once a write has failed (the file is then closed)."""
        return self._failure is not None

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

        Events go to ``remesh/<span>/{event_time, lengths_before, lengths_after,
        momentum_before, momentum_after}``, one row per event along the dimension
        ``event`` (and ``element``: the span's element count, or the most that a drum's span
        that gains or loses elements can have, NaN past each event's count), buffered
        like the records; the momenta are the span's axial momentum before and after the
        transfer (kg m/s).
        """
        self._rbuf.setdefault(span, []).append(
            (t, np.asarray(before), np.asarray(after), np.asarray(momentum, dtype="f8"))
        )
        self._n_remesh += 1

    def _flush_remesh(self, upto: float | None = None) -> None:
        """Write the buffered remesh events, those at or before ``upto`` (s) if given: the
        events of the records a block commits go with that block."""
        for span, pending in self._rbuf.items():
            if not pending:
                continue
            j = len(pending) if upto is None else sum(1 for r in pending if r[0] <= upto)
            if j == 0:
                continue
            rows = pending[:j]
            n_el = len(rows[0][1])
            n = self._remesh_rows.get(span, 0)
            g = self._remesh_groups.get(span)
            if g is None:  # the span's group and datasets, made at its first event
                g = self._remesh_groups[span] = self._remesh.require_group(span)
                self._remesh_elements[span] = n_el
                if "event" not in g:
                    ev = g.create_dataset(
                        "event", shape=(0,), maxshape=(None,), dtype="i8", chunks=(256,),
                        **_one_chunk_cache((256,)),
                    )  # fmt: skip
                    set_labels(ev, "1", "remesh event index")
                    ev.make_scale("event")
                    el = self._scale(g, "element", n_el)
                    meta = (
                        ("event_time", (), "s", "time of the remesh"),
                        ("lengths_before", (n_el,), "m", "element reference lengths before"),
                        ("lengths_after", (n_el,), "m", "element reference lengths after"),
                        ("momentum_before", (), "kg m/s", "axial momentum of the span before"),
                        ("momentum_after", (), "kg m/s", "axial momentum of the span after"),
                    )
                    for k, shape, unit, description in meta:
                        chunks = (256 if not shape else 64, *shape)
                        ds = g.create_dataset(
                            k, shape=(0, *shape), maxshape=(None, *shape), dtype="f8",
                            chunks=chunks, **_one_chunk_cache(chunks),
                        )  # fmt: skip
                        set_labels(ds, unit, description)
                        ds.dims[0].attach_scale(ev)
                        if shape:
                            ds.dims[1].attach_scale(el)
            m = len(rows)
            cols = (
                ("event", np.arange(n, n + m)),
                ("event_time", [r[0] for r in rows]),
                ("lengths_before", [r[1] for r in rows]),
                ("lengths_after", [r[2] for r in rows]),
                ("momentum_before", [r[3][0] for r in rows]),
                ("momentum_after", [r[3][1] for r in rows]),
            )
            for k, values in cols:
                ds = self._remesh_dsets.get((span, k))
                if ds is None:  # a handle per dataset: a group lookup costs more than a row
                    ds = self._remesh_dsets[(span, k)] = g[k]
                values = np.asarray(values)
                tail = (self._remesh_elements[span],) if k.startswith("lengths") else ()
                if values.shape[1:] != tail:
                    raise ValueError(
                        f"remesh/{span}/{k}: rows of shape {values.shape[1:]}, not {tail}"
                    )
                _append_rows(ds, tail, n, values)
            self._remesh_rows[span] = n + m
            self._block_events[span] = (n, [float(r[0]) for r in rows])
            del pending[:j]

    def close(
        self, *, complete: bool, status: str = "", summary: dict[str, float] | None = None
    ) -> None:
        """Mark the run complete (or not), attach the summary and close the file.

        After a failed write the file is already closed with the failure as its status
        (the first cause); closing again does nothing.
        """
        if self._closed:
            return
        self.flush()
        g = self.group
        try:
            self._seal_time()
            g.attrs["complete"] = bool(complete)
            g.attrs["status"] = status or ("complete" if complete else "incomplete")
            g.attrs["records"] = self.n
            self._remesh.attrs["count"] = self._n_remesh
            if summary:
                s = g.require_group("summary")
                for k, v in summary.items():
                    s.attrs[k] = v
            self.file.flush()
        except (OSError, RuntimeError) as exc:
            self._write_failed(exc)
        self._close_file()
        self._closed = True

    def _seal_time(self) -> None:
        """Replace the growing ``time`` scale by a fixed-size copy of its ``n`` records,
        attached to every dataset in its place.

        A resizable scale is an unlimited netCDF dimension, whose length h5netcdf works out
        from every dataset attached to it, for every variable it opens: measured, 15 s to
        open a planar run of 112 datasets in xarray, 1 s once sealed.  ``time`` is never
        missing: the new scale is attached first and renamed in one link move after the
        old one has been moved aside; the other groups' links then point to it.
        """
        g, old = self.group, self._time
        new = g.create_dataset("time.sealed", data=old[: self.n])
        for k in ("units", "long_name", "description"):
            new.attrs[k] = old.attrs[k]
        new.make_scale("time")
        for ds in self._dsets.values():
            ds.dims[0].detach_scale(old)
            ds.dims[0].attach_scale(new)
        g.move("time", "time.growing")
        g.move("time.sealed", "time")
        for sub in self._time_groups:
            del sub["time"]
            sub["time"] = new
        del g["time.growing"]
        self._time = new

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
    descriptions: dict[str, str] = field(default_factory=dict)
    dims: dict[str, str] = field(default_factory=dict)  # array axis of each 2-D channel

    def to_xarray(self):
        """The run as an ``xarray.DataTree`` (xarray is an optional extra), rooted at the
        run: one node per group of the run (``tree["spans/a"]``), ``time`` a coordinate of
        the root that every node inherits (``tree["spans/a"].to_dataset()`` has it), array
        axes named (``element``, ``node``), ``units``, ``long_name`` and ``description``
        as attributes, and the root attribute ``Conventions`` (as in the file); the
        remesh events in ``remesh/<span>`` along ``event``; the summary as attributes."""
        import xarray as xr

        def labels(units: str, description: str) -> dict[str, str]:
            attrs: dict[str, str] = {}
            set_labels(attrs, units, description)
            return attrs

        time = xr.Variable("time", self.time, labels("s", "output times") | {"long_name": "time"})
        groups: dict[str, dict] = {}
        for key, arr in self.data.items():
            group, _, var = key.rpartition("/")
            dims = ("time",) if arr.ndim == 1 else ("time", self.dims.get(key, "element"))
            attrs = labels(self.units.get(key, ""), self.descriptions.get(key, ""))
            groups.setdefault(group, {})[var] = xr.Variable(dims, arr, attrs=attrs)
        scalar = (str, int, float, np.integer, np.floating)
        root_attrs = {
            k: (v.item() if isinstance(v, np.generic) else v) for k, v in self.attrs.items()
        }
        root_attrs = {k: (int(v) if isinstance(v, bool) else v) for k, v in root_attrs.items()}
        root = xr.Dataset(
            groups.pop("", {}),
            coords={"time": time},
            attrs={k: v for k, v in root_attrs.items() if isinstance(v, scalar)}
            | {"Conventions": CONVENTIONS},
        )
        tree = xr.DataTree(root)
        for group, variables in sorted(groups.items()):
            tree[group] = xr.DataTree(xr.Dataset(variables))
        by_span: dict[str, list] = {}
        for ev in self.remesh:
            by_span.setdefault(ev["span"], []).append(ev)
        for span, evs in by_span.items():
            tree[f"remesh/{span}"] = xr.DataTree(
                xr.Dataset(
                    {
                        "event_time": (
                            "event", [e["time"] for e in evs], labels("s", "time of the remesh"),
                        ),
                        "lengths_before": (
                            ("event", "element"), np.array([e["lengths_before"] for e in evs]),
                            labels("m", "element reference lengths before"),
                        ),
                        "lengths_after": (
                            ("event", "element"), np.array([e["lengths_after"] for e in evs]),
                            labels("m", "element reference lengths after"),
                        ),
                        "momentum_before": (
                            "event", [e["momentum_before"] for e in evs],
                            labels("kg m/s", "axial momentum of the span before"),
                        ),
                        "momentum_after": (
                            "event", [e["momentum_after"] for e in evs],
                            labels("kg m/s", "axial momentum of the span after"),
                        ),
                    }
                )
            )  # fmt: skip
        if self.summary:
            tree["summary"] = xr.DataTree(
                xr.Dataset(
                    attrs={
                        k: (v.item() if isinstance(v, np.generic) else v)
                        for k, v in self.summary.items()
                    }
                )
            )
        return tree

    @property
    def complete(self) -> bool:
        return bool(self.attrs.get("complete", False))

    @property
    def status(self) -> str:
        return str(self.attrs.get("status", ""))

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]


def _first_line(exc: BaseException) -> str:
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()]
    return lines[0] if lines else type(exc).__name__


def _being_written(p: Path) -> filelock.FileLockedError:
    return filelock.FileLockedError(
        errno.EWOULDBLOCK,
        f"{p} is being written by another process, whose HDF5 lock keeps readers out: read "
        "it when the run is done (studies.results.run_state tells how far it is)",
        str(p),
    )


def _open_for_reading(p: Path, run: str | None) -> h5py.File:
    """``p`` opened read-only.  ``FileNotFoundError`` if there is no such file,
    :class:`studies.filelock.FileLockedError` if a writer of another process holds it (and
    with it HDF5's lock), :class:`DamagedResultsError` if HDF5 cannot open it."""
    if not p.is_file():
        raise FileNotFoundError(errno.ENOENT, f"{p}: no such results file", str(p))
    try:
        return h5py.File(p, "r")
    except OSError as exc:
        if filelock.is_locked(p):
            raise _being_written(p) from None
        problem = "not an HDF5 file" if not h5py.is_hdf5(p) else "HDF5 cannot open it"
        raise DamagedResultsError(p, run, f"{problem} ({_first_line(exc)})") from None


def list_runs(path: str | Path) -> list[str]:
    """Names of the run groups in a results file.

    Raises :class:`DamagedResultsError` naming the file if HDF5 cannot read its groups
    (a file that two writers wrote at once gave h5py's "wrong B-tree signature")."""
    p = Path(path)
    with _open_for_reading(p, None) as f:
        try:
            return sorted(k for k in f if isinstance(f[k], h5py.Group) and "time" in f[k])
        except (OSError, RuntimeError, KeyError) as exc:
            raise DamagedResultsError(
                p, None, f"its list of runs cannot be read ({_first_line(exc)})"
            ) from None


def _per_record(g: h5py.Group) -> dict[str, h5py.Dataset]:
    """The datasets of run group ``g`` that hold one row per record: ``time`` and every
    dataset outside ``remesh/`` and ``summary`` that is not a dimension scale (what
    :func:`read_run` returns, cut to ``records``)."""
    found = {"time": g["time"]}

    def visit(key: str, obj: Any) -> None:
        if (
            isinstance(obj, h5py.Dataset)
            and not key.startswith(("remesh/", "summary"))
            and key != "time"
            and obj.ndim > 0  # not a scalar coordinate (a sweep's grid value)
            and obj.attrs.get("CLASS", b"") != b"DIMENSION_SCALE"
        ):
            found[key] = obj

    g.visititems(visit)
    return found


def _shown(v: Any) -> str:
    """An attribute's value for a message: short, without NumPy's type names."""
    if isinstance(v, np.generic):
        v = v.item()
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _records(path: Path, name: str, g: h5py.Group) -> int:
    """How many records of run group ``g`` are data: its ``records`` attribute, checked
    against the run's other attributes and its datasets.

    Raises :class:`DamagedResultsError` naming the file, the run and the attribute if the
    run is not as a writer leaves it: ``status`` or ``complete`` missing or of the wrong
    kind, ``complete`` true beside a status that is not, ``records`` missing, not a whole
    number, negative or beyond the rows a dataset holds.  Files written before the
    attribute was kept at every flush lack it only while ``running`` (their writer was
    killed); for those the shortest dataset of records is the best bound there is.
    """

    def damaged(problem: str) -> DamagedResultsError:
        return DamagedResultsError(path, name, problem)

    attrs = g.attrs
    try:
        lengths = {k: ds.shape[0] for k, ds in _per_record(g).items() if ds.ndim >= 1}
    except (OSError, RuntimeError, KeyError) as exc:
        raise damaged(f"its datasets cannot be read ({_first_line(exc)})") from None
    if "status" not in attrs:
        raise damaged("it has no attribute 'status' (every run has one, docs/hdf5.md)")
    status = attrs["status"]
    if not isinstance(status, (str, bytes)):
        raise damaged(f"attribute 'status' = {_shown(status)} is not text")
    status = _text(status)
    if "complete" not in attrs:
        raise damaged("it has no attribute 'complete' (every run has one, docs/hdf5.md)")
    complete = attrs["complete"]
    if not (
        isinstance(complete, (bool, np.bool_))
        or (isinstance(complete, (int, np.integer)) and complete in (0, 1))
    ):
        raise damaged(f"attribute 'complete' = {_shown(complete)} is not true or false")
    if bool(complete) and not status.startswith("complete"):
        raise damaged(f"attribute 'complete' is true, but its status is {status!r}")
    if "records" not in attrs:
        if status != "running" or bool(complete):
            raise damaged(
                "it has no attribute 'records' (the count of its records, which every "
                f"run that was closed has; status {status!r})"
            )
        return min(lengths.values())
    v = attrs["records"]
    if not isinstance(v, (int, np.integer)) or isinstance(v, (bool, np.bool_)):
        raise damaged(f"attribute 'records' = {_shown(v)} is not a whole number of records")
    n = int(v)
    shortest = min(lengths, key=lengths.get)
    if not 0 <= n <= lengths[shortest]:
        raise damaged(
            f"attribute 'records' = {n}, but dataset {shortest!r} holds {lengths[shortest]} rows"
        )
    return n


# run_state's status of a file whose writer is in the middle of a flush (read around its lock)
_MID_FLUSH = "being written, in the middle of a flush: ask again"


def run_state(path: str | Path, name: str = "run") -> dict[str, Any] | None:
    """Status of run ``name`` in ``path`` without reading its data, or None if the file
    or the run is not there.

    Returns a dict with ``complete``, ``status``, ``records``, ``t_last`` (s, NaN if no
    record), ``created``, ``writing`` (a process holds the file's lock now: the run may be
    being written), ``abandoned`` (status ``running`` but no process is writing it: the
    writer was killed before it could record why) and ``damaged`` (what is wrong with the
    run or the file, "" if nothing; :func:`read_run` refuses such a run).  A file that a
    writer of another process holds, with HDF5's locking on, is read without HDF5's lock:
    the writer keeps its changes in memory between flushes, so the file shows its last
    flush.  If even that cannot be read (in the middle of a flush), ``status`` says that
    the file is being written and ``records`` is 0.  A damaged run or file is never
    ``complete``: its ``status`` is ``damaged: <what is wrong>``.
    """
    p = Path(path)
    if not p.is_file():
        return None
    writing = filelock.is_locked(p)

    def state(status: str, damaged: str = "", **values: Any) -> dict[str, Any]:
        base = {"complete": False, "status": status, "records": 0, "t_last": float("nan")}
        base |= {"created": "", "writing": writing, "abandoned": False, "damaged": damaged}
        return base | values

    try:
        try:
            f = h5py.File(p, "r")
        except OSError:
            if not writing:
                raise
            f = h5py.File(p, "r", locking=False)  # HDF5's lock of the writer: read around it
        with f:
            if name not in f or not isinstance(f[name], h5py.Group):
                return None
            g = f[name]
            n = _records(p, name, g) if "time" in g else 0
            t = g["time"][n - 1] if n else np.nan
            status = _text(g.attrs.get("status", ""))
            return state(
                status,
                complete=bool(g.attrs.get("complete", False)),
                records=n,
                t_last=float(t),
                created=_text(g.attrs.get("created", "")),
                # 'running' with nobody holding the file: its process was killed
                abandoned=status == "running" and not writing,
            )
    except DamagedResultsError as exc:
        if writing:  # a flush under way, seen half done
            return state(_MID_FLUSH)
        return state(f"damaged: {exc.problem}", exc.problem)
    except (OSError, RuntimeError, KeyError) as exc:
        if writing:
            return state(_MID_FLUSH)
        problem = "not an HDF5 file" if not h5py.is_hdf5(p) else "HDF5 cannot read it"
        problem = f"{problem} ({_first_line(exc)})"
        return state(f"damaged: {problem}", problem)


def mark_failed(path: str | Path, name: str, status: str) -> bool:
    """Give an abandoned run (status ``running``, no process writing it) the status
    ``status``: what a parent process does for a worker that was killed.  Returns True
    if the run was marked; False if the file is missing, unreadable, being written, or
    the run already has a final status."""
    p = Path(path)
    if not p.is_file() or filelock.is_locked(p, probe=True):
        return False
    try:
        with filelock.acquire(p), h5py.File(p, "a") as f:
            if name not in f or str(f[name].attrs.get("status", "")) != "running":
                return False
            f[name].attrs["complete"] = False
            f[name].attrs["status"] = status
            return True
    except (OSError, RuntimeError):  # a file cut short by the kill: nothing to mark
        return False


def read_run(path: str | Path, name: str = "run") -> RunData:
    """Read run group ``name`` from ``path`` into memory.

    Every per-record dataset is cut to the run's ``records`` attribute: rows beyond it
    are not data (a block whose write was cut off), whatever the dataset's length.

    Raises ``KeyError`` if the file holds no run ``name``, ``FileNotFoundError``,
    :class:`studies.filelock.FileLockedError` while another process writes the file (with
    HDF5's locking on), and :class:`DamagedResultsError` naming the file, the run and what
    is wrong if HDF5 cannot read it or its attributes are not as a writer leaves them
    (``records`` missing, not a whole number or beyond the data, ``status`` missing,
    ``complete`` beside another status): a damaged run is never read as complete.
    """
    p = Path(path)
    with _open_for_reading(p, name) as f:
        try:
            return _read_group(p, f, name)
        except (OSError, RuntimeError) as exc:
            problem = f"HDF5 cannot read it ({_first_line(exc)})"
            raise DamagedResultsError(p, name, problem) from None


def _read_group(path: Path, f: h5py.File, name: str) -> RunData:
    """Run ``name`` of the open file ``f`` (:func:`read_run`)."""
    if name not in f:
        raise KeyError(f"{path} holds no run {name!r}; it has {list_runs(path)}")
    g = f[name]
    if not isinstance(g, h5py.Group) or "time" not in g:  # as list_runs tells runs
        raise KeyError(
            f"{path}: {name!r} is not a run (a study's table or a dataset); runs there: "
            f"{list_runs(path)}; read the rest with h5py or xarray (docs/hdf5.md)"
        )
    n = _records(path, name, g)
    data: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    descriptions: dict[str, str] = {}
    dims: dict[str, str] = {}

    for key, obj in _per_record(g).items():
        if key == "time":
            continue
        data[key] = obj[:n]
        units[key] = _text(obj.attrs.get("units", ""))
        descriptions[key] = _text(obj.attrs.get("description", ""))
        if obj.ndim == 2 and len(obj.dims[1]):
            dims[key] = obj.dims[1][0].name.rsplit("/", 1)[-1]
    remesh = []
    for span, e in g["remesh"].items() if "remesh" in g else ():
        if "event_time" not in e:
            continue
        k = int(e.attrs.get("rows", e["event_time"].shape[0]))
        before, after = e["lengths_before"][:k], e["lengths_after"][:k]
        P0, P1 = e["momentum_before"][:k], e["momentum_after"][:k]
        for i, t in enumerate(e["event_time"][:k]):
            remesh.append(
                {
                    "time": float(t),
                    "span": span,
                    "lengths_before": before[i],
                    "lengths_after": after[i],
                    "momentum_before": P0[i],
                    "momentum_after": P1[i],
                }
            )
    remesh.sort(key=lambda ev: ev["time"])  # stable: same-time events keep span order
    summary = dict(g["summary"].attrs) if "summary" in g else {}
    return RunData(
        name=name,
        time=g["time"][:n],
        data=data,
        units=units,
        attrs=dict(g.attrs),
        summary=summary,
        remesh=remesh,
        descriptions=descriptions,
        dims=dims,
    )


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)
