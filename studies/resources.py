"""Memory a run needs, estimated from its config before anything is built or written.

``mesh.elements_per_span = 100000000`` asks for 3e8 degrees of freedom; building that
model alone would take some 300 GiB, and the allocation fails (or the machine swaps)
only after files have been opened.  :func:`check_memory` compares the estimate with the
memory this machine has available and refuses a run that cannot fit, with the estimate,
before it starts.

The estimate (:func:`estimate_memory`) is a sum of terms, each with its own count:

* ``base``: the interpreter with NumPy, SciPy, h5py, Numba and the compiled kernels, and
  HDF5's chunk caches (at most 1 MiB per dataset: ``studies.results.CHUNK_CACHE_MAX``;
  HDF5 2.0's own default would be 8 MiB);
* ``model``: bytes per degree of freedom while the continuum model is built and run
  (assembly pattern and scatter maps, the sparse matrices, the Cholesky factor, state
  vectors); measured with ``python scripts/measure_memory.py`` and taken with a margin;
* ``chunk``: the run loop (solvers.loop.Integrator) records a chunk of steps into one
  of ``CHUNK_BUFFERS`` buffers used in turn (one written, one waiting, one computed)
  and the caller copies what it writes: that many chunks' records plus one (the model's
  record rows, 4 numbers per element with per-element fields) and remesh events.  A chunk is
  16 steps at first, then about 0.2 s of wall time and at most 8 MB of records (but 16
  steps at least), so its records are bounded by the fastest step rate measured (below)
  and by that size;
* ``output``: the records the writer buffers before a flush (``flush_every`` of them, or
  ``flush_bytes`` of values, or a chunk's), twice (the list of rows and the block made
  of it when it is written); with per-element fields, HDF5's buffers of whole dataset
  chunks (``HDF5_CHUNK_BUFFERS``);
* ``drive``: what the drive allocates by the length of its lists and of the run
  (:func:`drive_bytes`): the shaper's impulses, the sensor noise of every sample, and for
  a shaper of the model's own modes (``drive.shaper_frequency = []``) the dense
  eigen-analysis of the loop and the second model it is made of.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from fem.config import Config

__all__ = [
    "MemoryEstimate",
    "MemoryEstimateError",
    "available_memory",
    "check_memory",
    "drive_bytes",
]

GiB = 2**30
MiB = 2**20

# Interpreter and libraries after import, the Numba kernels loaded from the cache, and the
# chunk caches of ~60 datasets: measured 200 MiB peak for the smallest runs (1024 elements
# per span); taken as 256 MiB.
BASE_BYTES = 256 * MiB
# Peak bytes per degree of freedom of the continuum model, built and run: measured
# 0.98-1.0 KiB per DOF from 1024 to 131072 elements per span (Python loop; the compiled
# loop is below it).  The building of the assembly pattern dominates (int64 index arrays
# of 16 entries per element, sorted).  Taken as 1.25 KiB: a quarter above the measurement.
BYTES_PER_DOF = 1280
# The run loop's chunks (solvers.loop.Integrator.chunks): the first has 16 steps, later
# ones about 0.2 s of wall time.  The fastest step measured here was 0.175 us per DOF
# (the compiled loop, 128 elements per span); a machine 3.5 times faster is allowed for.
CHUNK_FIRST_STEPS = 16
CHUNK_SECONDS = 0.2
CHUNK_BUFFER_BYTES = 8e6  # a chunk's records at most (and at least 16 steps)
FASTEST_STEP_PER_DOF = 0.05e-6  # s
EVENT_WIDTH = 9  # numbers per remesh event row (fem.cable_kernels.EVENT_WIDTH)
CHUNK_BUFFERS = 3  # solvers.loop.N_BUFFERS (not imported here: it would import Numba)
# Records buffered by the writer before a flush, and the bytes of values it buffers at
# most (studies.results.RunWriter's defaults).
FLUSH_EVERY = 200
FLUSH_BYTES = 64 * MiB
# A block that covers part of a dataset chunk larger than HDF5's chunk cache (1 MiB) is
# written through a buffer of the whole chunk (at most 2**20 values, 8 MiB): the measured
# peak exceeded the other terms by 7 MiB at 4096 elements per span and 23 MiB at 8192 and
# 16384 (full fields every step), about three such buffers; six are counted, a margin
# of 16 MiB over the measured peaks (which vary by a few MiB from run to run).
HDF5_CHUNK_BUFFERS = 6
# Python's own cost of one buffered value (a NumPy scalar or array object in a list).
BYTES_PER_VALUE = 112


# The drive (fem.drive.Drive).  A shaper of n modes is n single-mode shapers of 2 (ZV) or 3
# (ZVD, EI) impulses convolved; before each merge the convolution holds the product of
# the impulses so far and a mode's, with its times, amplitudes, sort order and groups:
# about 96 bytes per impulse, at most 3^8 of them (fem.config.MAX_SHAPER_MODES).
IMPULSE_BYTES = 96
# A shaper of the model's own modes (fem.linearise.shaping_modes) builds a second model
# at the cruise position and analyses the loop densely: K, C and M (n x n), the state
# matrix A (2n x 2n) and its making, LAPACK's copy of it, the complex eigenvectors and
# their inverse with its workspace; the modal residuals hold 2n x 4001 complex numbers
# (the reference at 4001 instants, 128 KiB per DOF).  Measured with
# scripts/measure_shaper_memory.py: the peak rose by 110, 298 and 346 MiB at 302, 602
# and 902 DOFs (the first two fit 460 B n^2 + 230 KiB n); taken as 640 B n^2 + 256 KiB n,
# 1.2, 1.3 and 2.1 times the measured rises.
EIGEN_BYTES_PER_DOF2 = 640
EIGEN_BYTES_PER_DOF = 256 * 1024


class MemoryEstimateError(ValueError):
    """The run would need more memory than this machine has available (a user error:
    make the run smaller)."""


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a run is expected to need at its peak, by term (module docstring)."""

    ndof: int
    elements: int
    base: int
    model: int
    chunk: int
    output: int
    drive: int = 0

    @property
    def total(self) -> int:
        return self.base + self.model + self.chunk + self.output + self.drive

    def describe(self) -> str:
        parts = [
            f"model {_size(self.model)}",
            f"records of a chunk {_size(self.chunk)}",
            f"output buffer {_size(self.output)}",
        ] + ([f"drive {_size(self.drive)}"] if self.drive >= MiB else [])
        return f"about {_size(self.total)} ({self.ndof:.3g} DOFs: {', '.join(parts)})"


def _size(n: float) -> str:
    return f"{n / GiB:.3g} GiB" if n >= 0.1 * GiB else f"{n / MiB:.3g} MiB"


def _counts(cfg: Config) -> tuple[int, int, int, list[int]]:
    """(DOFs, elements, nodes, elements of each span) of the model of ``cfg``, counted
    from the config alone (nothing is allocated)."""
    if cfg.system.model == "paper":
        return 8, 6, 0, []
    from fem.topology import elements_of, system_of

    bodies, spans = system_of(cfg)
    per_span = [elements_of(s, cfg) for s in spans]
    body_dofs = sum(
        (b.kind == "mass") + (b.kind == "pulley") * (1 + (b.mass > 0.0)) for b in bodies
    )
    ndof = body_dofs + sum(n - 1 for n in per_span)
    return ndof, sum(per_span), sum(n + 1 for n in per_span), per_span


def drive_bytes(cfg: Config, ndof: int) -> int:
    """Bytes the drive of ``cfg`` allocates by its input (module docstring, ``drive``)."""
    d = cfg.drive
    total = 0
    if d.shaper != "none":
        n_modes = len(d.shaper_frequency) or d.shaper_modes
        total += IMPULSE_BYTES * (2 if d.shaper == "zv" else 3) ** n_modes
        if not d.shaper_frequency:
            n = ndof + 2  # and the controller's states
            total += EIGEN_BYTES_PER_DOF2 * n * n + EIGEN_BYTES_PER_DOF * n
            total += BYTES_PER_DOF * ndof
    if d.controller != "none" and d.noise > 0.0:  # one number per sample (fem.drive.Drive)
        period = d.sample_period or cfg.solver.dt
        total += 8 * (int(cfg.solver.t_end / period) + 3)
    return total


def estimate_memory(cfg: Config) -> MemoryEstimate:
    """The memory a run of ``cfg`` needs at its peak (bytes, by term)."""
    ndof, n_el, _, per_span = _counts(cfg)
    every, steps = cfg.output.every, cfg.solver.steps
    full = cfg.output.fields == "full"
    # scalar channels: a handful per body and per span, and the audit; generous
    n_scalars = 64 + 12 * len(per_span) + 8 * len(cfg.bodies)
    n_arrays = 4 * len(per_span) if full else 0
    width = n_scalars + (4 * n_el if full else 0)  # numbers in one record row
    # steps in a chunk: the first 16, then 0.2 s at the fastest step rate, and records of
    # at most CHUNK_BUFFER_BYTES (but 16 steps at least)
    by_time = max(CHUNK_FIRST_STEPS, int(CHUNK_SECONDS / (FASTEST_STEP_PER_DOF * ndof)))
    by_bytes = max(CHUNK_FIRST_STEPS, int(CHUNK_BUFFER_BYTES / (8 * (width + 20))) * every)
    chunk_steps = min(steps, by_time, by_bytes)
    chunk_rows = chunk_steps // every + 2
    events = chunk_steps * len(per_span) * EVENT_WIDTH
    chunk = (CHUNK_BUFFERS + 1) * 8 * (chunk_rows * width + events)
    values = n_scalars * 8 + (25 * n_el if n_arrays else 0)  # 8 B each, slack 1 B
    rows = min(FLUSH_EVERY, chunk_rows, max(1, FLUSH_BYTES // max(values, 1)))
    output = rows * (2 * values + (n_scalars + n_arrays) * BYTES_PER_VALUE)
    if full and per_span:  # HDF5's buffers of whole dataset chunks (RunWriter._dataset)
        from studies.results import dataset_chunk_rows

        n_max = max(per_span)
        output += HDF5_CHUNK_BUFFERS * 8 * dataset_chunk_rows(n_max, FLUSH_EVERY) * n_max
    return MemoryEstimate(
        ndof=ndof,
        elements=n_el,
        base=BASE_BYTES,
        model=BYTES_PER_DOF * ndof,
        chunk=chunk,
        output=output,
        drive=drive_bytes(cfg, ndof),
    )


def memory_key(cfg: Config) -> tuple:
    """The sections of ``cfg`` that :func:`estimate_memory` reads: two configs with equal
    keys have equal estimates (a sweep checks each distinct key once, not each of its
    125 000 cases).  Left out: ``vehicle``, ``cable``, ``load``, ``environment`` and
    ``drive`` (the towing loop's bodies are counted by kind and by whether a carriage has
    mass, never by the vehicle's mass, the pretension or the drive)."""
    return (
        cfg.system, cfg.tank, cfg.towing_wheel, cfg.guide_wheel, cfg.mesh, cfg.output,
        cfg.solver, cfg.bodies, cfg.spans,
    )  # fmt: skip


def _meminfo_available(path: str = "/proc/meminfo") -> int | None:
    try:
        with open(path) as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_room() -> int | None:
    """Room left under this process's cgroup memory limit (v2, then v1), if any."""
    for limit_file, usage_file in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        (
            "/sys/fs/cgroup/memory/memory.limit_in_bytes",
            "/sys/fs/cgroup/memory/memory.usage_in_bytes",
        ),
    ):
        try:
            limit = Path(limit_file).read_text().strip()
            usage = int(Path(usage_file).read_text().strip())
        except (OSError, ValueError):
            continue
        if limit == "max" or not limit.isdigit() or int(limit) >= 2**60:
            return None
        return max(0, int(limit) - usage)
    return None


def available_memory() -> int | None:
    """Bytes this process can still allocate without swapping: MemAvailable of
    /proc/meminfo (else the free pages of ``os.sysconf``), capped by the cgroup's limit
    when there is one.  None if none of these can be read."""
    avail = _meminfo_available()
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = None
    room = _cgroup_room()
    if room is not None:
        avail = room if avail is None else min(avail, room)
    return avail


def check_memory(
    cfg: Config, *, available: int | None = None, parallel: int = 1, what: str = "the run"
) -> MemoryEstimate:
    """Refuse a run that cannot fit: :class:`MemoryEstimateError` with the estimate if
    ``parallel`` runs of ``cfg`` at once need more than ``available`` bytes (default:
    :func:`available_memory`; no check if it cannot be read).  Returns the estimate."""
    est = estimate_memory(cfg)
    avail = available_memory() if available is None else available
    if avail is not None and parallel * est.total > avail:
        times = f"{parallel} at once x " if parallel > 1 else ""
        fix = (
            "use fewer elements (mesh.elements_per_span or mesh.element_length)"
            if cfg.system.model == "fe"
            else "make the run smaller"
        )
        if cfg.output.fields == "full" and est.output + est.chunk > est.model:
            fix = 'set output.fields = "spans" (per-element fields take most of it), or ' + fix
        d = cfg.drive
        if d.shaper != "none" and not d.shaper_frequency and est.drive > est.model:
            fix = (
                "give drive.shaper_frequency (the modes' eigen-analysis is dense, "
                "n^2 in the DOFs), or " + fix
            )
        if parallel > 1:
            fix += ", or fewer --workers"
        raise MemoryEstimateError(
            f"{what} needs {times}{est.describe()}, but this machine has "
            f"{_size(avail)} available: {fix}"
        )
    return est
