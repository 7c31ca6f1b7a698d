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
  for the planar cable bytes per element instead (two DOFs per node, a 6 x 6 element
  matrix, and the static solve every run starts from: ``PLANAR_BYTES_PER_ELEMENT``), and
  for a modal analysis (``modes``) the eigen-solver's vectors besides;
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
# The planar cable (fem/planar_model.py) has two DOFs per node (u, w), six per element
# (two nodes x (axial, carriage, transverse) slots), and its arrays grow with the elements.
# Counted from the code and measured (scripts/measure_memory.py --kinematics planar, and
# VmHWM reset per phase at 16384 and 65536 elements per span): building the pattern holds
# six int64 arrays of the 6 x 6 element matrix's 36 entries at once (rows, columns, keys and
# the scatter map's three temporaries: 6 x 36 x 8 = 1728 B; measured 1.83 KiB per element
# with the small ones); the built model keeps 0.9-1.3 KiB per element (the scatter map, 288
# B, the nodes' maps, K, C and M of ~12 nonzeros per element); the static solve
# (fem.planar_static, where every planar run starts) holds two residuals' K, C and M (the
# iterate's and the trial's), the free block sliced twice and SciPy's sparse LU of it:
# 2.05-2.1 KiB per element above the built model.  The static solve is the peak: 2.7-2.8
# KiB per element in a fresh process (4096 to 65536 elements per span), 3.25 KiB after
# another run in the same process (tests/test_faults_memory.py); taken as 4 KiB.  The run
# loop's banded factor and state vectors (~0.4 KiB per element) come after the static
# solve's temporaries are freed.
PLANAR_BYTES_PER_ELEMENT = 4096
# Per planar span, the scalar channels of the record (fem.planar_kernels.SPAN_CHANNELS: 16)
# and, with per-element fields, 4 numbers per element (tension, elongation, slack, length)
# and 4 per node (x, y, w, S): 57 bytes of values per element (slack is 1 byte).
PLANAR_SPAN_SCALARS = 16
PLANAR_FIELDS_PER_ELEMENT = 8
PLANAR_ARRAYS_PER_SPAN = 8
PLANAR_VALUE_BYTES_PER_ELEMENT = 57


# A modal analysis (studies.campbell: scipy.sparse.linalg.eigsh in shift-invert mode)
# keeps a Lanczos basis of max(2k + 1, 20) vectors of the DOFs, its own sparse LU of
# K - sigma M (the static solve's size, after that one is freed) and the k mode shapes
# twice (the shapes and M times them): 8 bytes each.
def lanczos_vectors(k: int) -> int:
    """Vectors of the DOFs a k-mode eigen-solve holds (basis, shapes, M x shapes)."""
    return max(2 * k + 1, 20) + 2 * k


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
        parts = [f"model {_size(self.model)}"]
        if self.chunk or self.output:  # a modal analysis has neither
            parts += [
                f"records of a chunk {_size(self.chunk)}",
                f"output buffer {_size(self.output)}",
            ]
        if self.drive >= MiB:
            parts.append(f"drive {_size(self.drive)}")
        return f"about {_size(self.total)} ({self.ndof:.3g} DOFs: {', '.join(parts)})"


def _size(n: float) -> str:
    return f"{n / GiB:.3g} GiB" if n >= 0.1 * GiB else f"{n / MiB:.3g} MiB"


def _counts(cfg: Config) -> tuple[int, int, int, list[int]]:
    """(DOFs, elements, nodes, elements of each span) of the model of ``cfg``, counted
    from the config alone (nothing is allocated): the planar cable has two DOFs per
    interior node (u, w) and a free mass a transverse one; a drum's span that gains
    elements counts the most it can have (fem.drums.span_capacity)."""
    if cfg.system.model == "paper":
        return 8, 6, 0, []
    from fem.drums import drum_span, span_capacity
    from fem.topology import elements_of, system_of

    bodies, spans = system_of(cfg)
    per_span = [elements_of(s, cfg) for s in spans]
    for b in bodies:  # a drum's span that gains elements: the most it can have
        if b.kind == "pulley" and b.stored_length > 0.0 and cfg.cable.kinematics == "axial":
            k = drum_span(spans, b.name)
            per_span[k] = span_capacity(cfg, spans[k], b.stored_length)
    body_dofs = sum(
        (b.kind == "mass") + (b.kind == "pulley") * (1 + (b.mass > 0.0)) for b in bodies
    )
    per_node = 1
    if cfg.cable.kinematics == "planar":
        per_node = 2
        loop = cfg.system.kind == "towing_loop"
        for b in bodies:  # a free mass moves across its span too (PlanarModel._transverse)
            free = cfg.vehicle.transverse if loop and b.name == "vehicle" else b.transverse
            body_dofs += b.kind == "mass" and free == "free"
    ndof = body_dofs + per_node * sum(n - 1 for n in per_span)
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


def estimate_memory(cfg: Config, *, modes: int = 0) -> MemoryEstimate:
    """The memory a run of ``cfg`` needs at its peak (bytes, by term); with ``modes > 0``
    that of a modal analysis of its static state instead (``modes`` eigenpairs, no run
    loop and no records: studies.campbell)."""
    ndof, n_el, _, per_span = _counts(cfg)
    every, steps = cfg.output.every, cfg.solver.steps
    full = cfg.output.fields == "full"
    planar = cfg.cable.kinematics == "planar" and cfg.system.model == "fe"
    model = PLANAR_BYTES_PER_ELEMENT * n_el if planar else BYTES_PER_DOF * ndof
    if modes > 0:
        model += 8 * lanczos_vectors(modes) * ndof
        return MemoryEstimate(
            ndof=ndof, elements=n_el, base=BASE_BYTES, model=model, chunk=0, output=0
        )
    # scalar channels: a handful per body and per span, and the audit; generous
    n_scalars = 64 + (PLANAR_SPAN_SCALARS + 4 if planar else 12) * len(per_span)
    n_scalars += 8 * len(cfg.bodies)
    per_element = PLANAR_FIELDS_PER_ELEMENT if planar else 4
    n_arrays = (PLANAR_ARRAYS_PER_SPAN if planar else 4) * len(per_span) if full else 0
    width = n_scalars + (per_element * n_el if full else 0)  # numbers in one record row
    # steps in a chunk: the first 16, then 0.2 s at the fastest step rate, and records of
    # at most CHUNK_BUFFER_BYTES (but 16 steps at least)
    by_time = max(CHUNK_FIRST_STEPS, int(CHUNK_SECONDS / (FASTEST_STEP_PER_DOF * ndof)))
    by_bytes = max(CHUNK_FIRST_STEPS, int(CHUNK_BUFFER_BYTES / (8 * (width + 20))) * every)
    chunk_steps = min(steps, by_time, by_bytes)
    chunk_rows = chunk_steps // every + 2
    events = chunk_steps * len(per_span) * EVENT_WIDTH
    chunk = (CHUNK_BUFFERS + 1) * 8 * (chunk_rows * width + events)
    # 8 B each, slack 1 B
    values = n_scalars * 8 + (
        (PLANAR_VALUE_BYTES_PER_ELEMENT if planar else 25) * n_el if n_arrays else 0
    )
    rows = min(FLUSH_EVERY, chunk_rows, max(1, FLUSH_BYTES // max(values, 1)))
    output = rows * (2 * values + (n_scalars + n_arrays) * BYTES_PER_VALUE)
    if full and per_span:  # HDF5's buffers of whole dataset chunks (RunWriter._dataset)
        from studies.results import dataset_chunk_rows

        n_max = max(per_span) + planar  # a planar span's node arrays: N + 1 values
        output += HDF5_CHUNK_BUFFERS * 8 * dataset_chunk_rows(n_max, FLUSH_EVERY) * n_max
    return MemoryEstimate(
        ndof=ndof,
        elements=n_el,
        base=BASE_BYTES,
        model=model,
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
    cfg: Config,
    *,
    available: int | None = None,
    parallel: int = 1,
    what: str = "the run",
    modes: int = 0,
    fix: str | None = None,
) -> MemoryEstimate:
    """Refuse a run that cannot fit: :class:`MemoryEstimateError` with the estimate if
    ``parallel`` runs of ``cfg`` at once need more than ``available`` bytes (default:
    :func:`available_memory`; no check if it cannot be read).  ``modes``: the modal
    analysis of :func:`estimate_memory` instead of a run; ``fix``: what the message tells
    the user to change (default: the mesh keys).  Returns the estimate."""
    est = estimate_memory(cfg, modes=modes)
    avail = available_memory() if available is None else available
    if avail is not None and parallel * est.total > avail:
        times = f"{parallel} at once x " if parallel > 1 else ""
        fix = fix or (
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
