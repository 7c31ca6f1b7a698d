"""What the configuration and the tabulated inputs both need to know of a drum's span
(issue 26; docs/theory.md 3.7): how many elements it starts with and which way the drum
winds it.  A module of its own, importing nothing of ``fem``, so that :mod:`fem.config` and
:mod:`fem.inputs` share these without importing each other."""

from __future__ import annotations

__all__ = [
    "span_elements",
    "drum_hauls_in",
    "span_capacity",
    "min_length",
    "drum_span",
    "MIN_LENGTH_SLACK",
]

# how far below its min_length a drum's span may be wound before the run stops (a share of
# the span's initial element length): a length law that ends on the minimum is followed to
# O(dt^2) with alpha < 0 (4e-6 m at dt = 2 ms, docs/theory.md 3.7), well inside this
MIN_LENGTH_SLACK = 1e-3


def span_elements(cfg, span) -> int:
    """The elements of ``span`` at t = 0 (``fem.topology.elements_of``, which imports
    :mod:`fem.config`): its own ``elements``, else ``mesh.element_length``'s count (at
    least 2), else ``mesh.elements_per_span``."""
    if span.elements:
        return span.elements
    if cfg.mesh.element_length > 0.0:
        return max(2, int(round(span.length / cfg.mesh.element_length)))
    return cfg.mesh.elements_per_span


def drum_hauls_in(span, drum: str) -> bool:
    """Whether a positive rotation of ``drum`` winds ``span`` on (shortens it): the span's
    end at the drum with ``end_wrap = 1``, or its start with ``start_wrap = -1``."""
    return span.end_wrap == 1 if span.end == drum else span.start_wrap == -1


def span_capacity(cfg, span, stored_length: float) -> int:
    """The most elements a drum's ``span`` can have in a run (docs/theory.md 3.7): with
    ``mesh.drum_elements = "vary"`` every element but the drum-side one is at least the
    initial element length h_t long (splits cut h_t), so at the whole ``stored_length``
    paid out ``(L_0 + stored) / h_t + 3`` is enough; else its count at t = 0."""
    n = span_elements(cfg, span)
    if cfg.mesh.drum_elements != "vary":
        return n
    h_t = span.length / n
    return max(n, int((span.length + stored_length) / h_t) + 3)


def min_length(cfg, span, body) -> float:
    """The shortest free length of the drum ``body``'s ``span`` (m): its ``min_length``, or
    two of the span's initial elements when that is 0."""
    return (
        body.min_length if body.min_length > 0.0 else 2.0 * span.length / span_elements(cfg, span)
    )


def drum_span(spans, drum: str) -> int:
    """The index in ``spans`` of the span at ``drum`` (a drum is on exactly one:
    ``fem.config._check_drums``)."""
    return next(i for i, s in enumerate(spans) if drum in (s.start, s.end))
