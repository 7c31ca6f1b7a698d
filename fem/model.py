"""The interface between a mechanical model and the time integrator.

A model describes ``M(q) a + f_int(q, v, t) = f_ext(q, v, t)``.  The integrator needs
the two force vectors, ``M a`` and the tangents of the residual ``r = f_int - f_ext``,
``K = dr/dq`` and ``C = dr/dv``, with M, on a sparsity pattern fixed by the model's
topology; the energy audit needs energies and powers; the recorder needs the output
channels.

The project's models hand these to the compiled run loop (:mod:`solvers.loop`) as data
(a named tuple of flat arrays) and four Numba kernels with fixed signatures (docs/
theory.md, section 4.2)::

    evaluate(m, t, q, v, a, f_int, f_ext, Ma, K, C, M, matrices) -> status
    audit(m, t, q, v, energy, power) -> 0
    after_step(m, t, q, v, a, events, n_ev, step, restart) -> new event count
    record(m, t, q, v, a, row) -> 0

together with, in Python: ``ndof``, ``pattern`` (CSC indptr, indices), ``n_body`` (body
DOFs first), ``chains`` (each span's interior DOF range), ``data``, ``kernels``,
``energy_names``, ``power_names``, ``event_width``, ``events_per_step``, ``layout`` (a
:class:`Layout` of the record row), ``record_width`` and ``initial_state()``.

:class:`Model` is the smaller protocol of a model given as a Python object (sparse
tangents from ``evaluate``), which :class:`solvers.hht.HHT` steps with the same step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = [
    "Evaluation",
    "Model",
    "PatternModel",
    "Channel",
    "Field",
    "Layout",
    "span_fields",
    "announce_compile",
]


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Forces and tangents at one (t, q, v).

    Attributes
    ----------
    f_int, f_ext : ndarray, shape (ndof,)
        Internal (cable, tensioner springs and dampers) and applied (torque, constant
        tensioner force, drag) generalised forces, N or N m.
    K, C : scipy.sparse.csc_matrix, shape (ndof, ndof)
        Symmetric tangents of ``f_int - f_ext`` with respect to q and v.
    """

    f_int: np.ndarray
    f_ext: np.ndarray
    K: sp.csc_matrix
    C: sp.csc_matrix


@dataclass(frozen=True, slots=True)
class Channel:
    """A named output quantity: values at one instant (or, for a block of records, at
    each of them along the first axis), SI unit, a description, and the name of its
    array axis (``element``, ``node``; empty for a scalar)."""

    value: np.ndarray | float
    unit: str
    description: str
    dim: str = ""


class Model(Protocol):
    """What :mod:`solvers` needs of a mechanical model."""

    ndof: int

    def mass_matrix(self, q: np.ndarray) -> sp.csc_matrix: ...

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation: ...

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]: ...


class PatternModel(Model, Protocol):
    """A model whose M, K, C share one fixed CSC pattern (the fast path of HHT).

    ``pattern = (indptr, indices)``; the ``*_data`` methods return the CSC data arrays
    on it, so the time-step loop builds no sparse-matrix objects.
    """

    pattern: tuple[np.ndarray, np.ndarray]

    def mass_data(self, q: np.ndarray) -> np.ndarray: ...

    def evaluate_data(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True, slots=True)
class Field:
    """One output channel in a model's record row: ``size`` values from ``offset``."""

    key: str
    unit: str
    description: str
    size: int = 1  # 1: a scalar per record; > 1: an array (per element, per node)
    dtype: str = "f8"  # how it is stored: "f8", "i8" (counts) or "i1" (flags)
    offset: int = 0
    dim: str = "element"  # the array axis' name (its length is size), for size > 1


class Layout:
    """The record row of a model: where each channel's values sit.

    The model's ``record`` kernel fills the row in this order; :meth:`channels` turns a
    row back into named :class:`Channel` s.
    """

    def __init__(self, fields: list[Field]) -> None:
        out, k = [], 0
        for f in fields:
            out.append(Field(f.key, f.unit, f.description, f.size, f.dtype, k, f.dim))
            k += f.size
        self.fields = tuple(out)
        self.width = k

    def channels(self, row: np.ndarray) -> dict[str, Channel]:
        """Channels of one record row."""
        out = {}
        for f in self.fields:
            if f.size == 1 and f.dtype == "f8":
                val = float(row[f.offset])
            elif f.size == 1:
                val = int(row[f.offset])
            else:
                val = row[f.offset : f.offset + f.size].astype(f.dtype)
            out[f.key] = Channel(val, f.unit, f.description, f.dim if f.size > 1 else "")
        return out

    def columns(self, rows: np.ndarray) -> dict[str, Channel]:
        """Every channel over a block of record rows (records first), in its storage
        type: what :meth:`studies.results.RunWriter.append_block` takes.  Views into
        ``rows`` where the type is the rows' own (the writers copy what they keep)."""
        out = {}
        for f in self.fields:
            block = rows[:, f.offset : f.offset + f.size]
            val = (block[:, 0] if f.size == 1 else block).astype(f.dtype, copy=False)
            out[f.key] = Channel(val, f.unit, f.description, f.dim if f.size > 1 else "")
        return out


def pretension_floor(ndof: int, n_body: int, T0: float) -> np.ndarray:
    """(ndof,) N: the pretension every cable DOF's equations carry even where it cancels
    node by node, a floor of the force scale in Newton's test (solvers.hht.step); 0 on
    the body DOFs, which come first in the continuum models."""
    floor = np.zeros(ndof)
    floor[n_body:] = abs(T0)
    return floor


def span_fields(name: str, n: int, full: bool) -> list[Field]:
    """Output channels of one span from its ``n`` element tensions (N) and elongations (m):
    always the span's extrema and its total elongation; per-element arrays if ``full``.
    The order is the one the models' record kernels write."""
    p = f"spans/{name}/"
    out = [
        Field(p + "tension_max", "N", "largest element tension"),
        Field(p + "tension_min", "N", "smallest element tension"),
        Field(p + "tension_mean", "N", "mean element tension"),
        Field(p + "tension_start", "N", "tension at the span's start"),
        Field(p + "tension_end", "N", "tension at the span's end"),
        Field(p + "elongation", "m", "elongation of the span beyond pretension"),
        Field(p + "slack_count", "1", "number of slack elements", dtype="i8"),
    ]
    if full:
        out += [
            Field(p + "tension", "N", "tension of each element", n),
            Field(p + "segment_elongation", "m", "elongation beyond pretension of each element", n),
            Field(p + "slack", "1", "1 where an element is slack", n, "i1"),
        ]
    return out


def announce_compile(cfg, kernel_module: str) -> bool:
    """Before a model of ``kernel_module`` (e.g. ``"cable_kernels"``) is built: say on stderr
    that its kernels and run loop are about to be compiled, with the expected time, if they
    are not in Numba's cache yet (:func:`jitcache.announce`: once per process and model).
    The interpreted backend compiles no loop and is not announced.  True if it said so."""
    if cfg.solver.backend != "compiled":
        return False
    import jitcache

    return jitcache.announce(kernel_module)
