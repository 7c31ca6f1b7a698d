"""Numba kernels of the axial model's weight along its spans and of its drums (issue 26).

Gravity along a span (docs/theory.md, section 3.7): a span inclined at ``angle`` (its axis
start -> end, counterclockwise from +x; gravity acts in -y) carries the axial load
``-w_net sin(angle)`` per unit reference length, ``w_net = (mu - rho_w A f) g`` (f: the
span's submerged fraction, as in the planar model), as consistent nodal loads: half an
element's on each of its nodes, mapped to the DOFs like the node's displacement. Its
potential is ``sum_e w_net h y_bar`` (``y_bar``: the element's mean height), and the
material that crosses a tangent point carries potential with it: a flux term of the audit.

A drum is a pulley on one span (:class:`fem.config.Body` ``stored_length``): its records
are the rope stored on it, the span's free (reference) length and the energy flux carried
through its tangent point.

These functions take the axial model's :class:`fem.cable_kernels.Mesh` ``m`` and read
``m.hoist``; :mod:`fem.cable_kernels` calls them, and nothing here imports it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

import jitcache  # noqa: F401  (Numba's cache folder and fast load, before any kernel)
from fem import kernels

__all__ = ["HoistData", "add_loads", "audit_terms", "record", "out_of_rope", "DRUM_WIDTH"]

DRUM_WIDTH = 6  # record channels per drum: stored, free length, tension, flux, paid out, elements


class HoistData(NamedTuple):
    """Weight along the spans and the drums of an axial model (fem.cable_model)."""

    span_load: np.ndarray  # (n_spans,) N/m, axial load per reference length, -w_net sin(a)
    span_wy0: np.ndarray  # (n_spans,) N, w_net times the height of the span's S = 0 point
    on: int  # 1: some span carries weight
    drum_span: np.ndarray  # (n_drums,) the drum's span
    drum_end: np.ndarray  # (n_drums,) 0: the drum is at the span's start, 1: at its end
    drum_stored: np.ndarray  # (n_drums,) m, rope stored at t = 0
    drum_length: np.ndarray  # (n_drums,) m, the span's reference length at t = 0
    # (n_drums,) m: the run stops when the span is wound in below this (its min_length
    # less fem.drums.MIN_LENGTH_SLACK of an initial element)
    drum_min: np.ndarray
    # the rope stored on a drum turns with it (docs/theory.md 3.7): J_rope = mu r^2 stored
    drum_theta: np.ndarray  # (n_drums,) the drum's rotation DOF
    drum_rope: np.ndarray  # (n_drums,) kg m, mu r^2
    drum_dfree: np.ndarray  # (n_drums,) m/rad, d(free length)/d theta (-+ r)
    # a sampled drive on a drum: its M^-1 b was taken with J_rope = drum_jref (set by the
    # model with it); drive_gain scales it to the rope stored now
    drum_driven: np.ndarray  # (n_drums,) 1 if the drum is the drive's input
    drum_jref: np.ndarray  # (n_drums,) kg m^2
    # the driven pulleys' holding torque that follows the weight of the rope they wind on
    # or pay off (static start only): torque gain * theta on each, N m
    hold_dof: np.ndarray  # (n_driven,) theta DOFs
    hold_gain: np.ndarray  # (n_driven,) N m/rad, -r^2 sum of the axial loads of its spans


@njit(cache=True, _nrt=False)
def _node(m, n, q, v):
    """(u, S, dS) of node n: displacement, reference coordinate and its rate."""
    u, _, S, dS = kernels.node_kin(m, n, q, v)
    return u, S, dS


@njit(cache=True, _nrt=False)
def _add_nodal(m, n, f, f_ext):
    """Add the axial nodal load f (N) of node n to the DOFs that move it."""
    for k in range(m.node_dof.shape[1]):
        d = m.node_dof[n, k]
        if d >= 0:
            f_ext[d] += m.node_u[n, k] * f


@njit(cache=True, _nrt=False)
def add_loads(m, q, f_ext):
    """Add each span's weight along its axis to ``f_ext``: half of ``load h`` on each node
    of every element, the consistent load of linear elements for a uniform load."""
    g = m.hoist
    if g.on == 0:
        return
    for k in range(g.hold_dof.shape[0]):
        d = g.hold_dof[k]
        f_ext[d] += g.hold_gain[k] * q[d]
    for s in range(m.span_e0.shape[0]):
        w = g.span_load[s]
        if w == 0.0:
            continue
        n0, Ns = m.span_n0[s], m.span_N[s]
        for k in range(Ns):
            _, Si, _ = _node(m, n0 + k, q, q)
            _, Sj, _ = _node(m, n0 + k + 1, q, q)
            half = 0.5 * w * (Sj - Si)
            _add_nodal(m, n0 + k, half, f_ext)
            _add_nodal(m, n0 + k + 1, half, f_ext)


@njit(cache=True, _nrt=False)
def _stored(m, d, q):
    """The rope stored on drum d at q, m."""
    g = m.hoist
    s = g.drum_span[d]
    n0, Ns = m.span_n0[s], m.span_N[s]
    _, Sa, _ = _node(m, n0, q, q)
    _, Sb, _ = _node(m, n0 + Ns, q, q)
    return g.drum_stored[d] - ((Sb - Sa) - g.drum_length[d])


@njit(cache=True, _nrt=False)
def add_drum_inertia(m, q, a, Ma, K, M, matrices):
    """The rope on each drum turns with it: ``J_rope = mu r^2 stored`` on the drum's
    rotation, in ``M a`` and M, and its change with the angle (``dJ/dtheta = -mu r^2
    dfree/dtheta``) times the acceleration in K (docs/theory.md 3.7). The rope arriving at
    the rim moves with it, so the drum's balance is ``(J + J_rope) theta'' = torque``: the
    angular momentum it brings is what ``J_rope``'s growth takes."""
    g = m.hoist
    for d in range(g.drum_span.shape[0]):
        th = g.drum_theta[d]
        J = g.drum_rope[d] * _stored(m, d, q)
        Ma[th] += J * a[th]
        if matrices:
            p = m.diag_pos[th]
            M[p] += J
            K[p] -= g.drum_rope[d] * g.drum_dfree[d] * a[th]


@njit(cache=True, _nrt=False)
def drive_gain(m, q):
    """The factor on a sampled drive's ``M^-1 b`` (its acceleration jump per unit torque,
    fem.drive.after_step) for the rope stored on its drum now: ``M`` changed by ``dJ =
    J_rope - J_ref`` at the input DOF alone, so ``M^-1 e = M_ref^-1 e / (1 + dJ x_in)`` with
    ``x_in`` the reference's own entry (Sherman and Morrison); 1 without a driven drum."""
    g = m.hoist
    dJ = 0.0
    x_in = 0.0
    for d in range(g.drum_span.shape[0]):
        if g.drum_driven[d] != 0:
            dJ += g.drum_rope[d] * _stored(m, d, q) - g.drum_jref[d]
            x_in = m.drive.accel[g.drum_theta[d]]
    return 1.0 / (1.0 + dJ * x_in)


@njit(cache=True, _nrt=False)
def drum_energy(m, q, v):
    """(kinetic energy, its flux) of the rope stored on the drums, J and W: ``1/2 J_rope
    theta'^2`` and ``1/2 (dJ_rope/dt) theta'^2``, the kinetic energy the rope wound on
    brings from the span (whose own flux takes it out) or the rope paid off takes back."""
    g = m.hoist
    kin = 0.0
    flux = 0.0
    for d in range(g.drum_span.shape[0]):
        w = v[g.drum_theta[d]]
        kin += 0.5 * g.drum_rope[d] * _stored(m, d, q) * w * w
        flux -= 0.5 * g.drum_rope[d] * g.drum_dfree[d] * w * w * w
    return kin, flux


@njit(cache=True, _nrt=False)
def _element_terms(m, s, k, q, v):
    """(potential, flux) of element k of span s: ``h (w y0 - load xi_bar)`` and its rate
    less the work of the nodal loads (the material that the element gains or loses at a
    tangent point brings its potential)."""
    g = m.hoist
    n0 = m.span_n0[s]
    ui, Si, dSi = _node(m, n0 + k, q, v)
    uj, Sj, dSj = _node(m, n0 + k + 1, q, v)
    h, dh = Sj - Si, dSj - dSi
    xbar = 0.5 * (Si + ui + Sj + uj)  # the element's mean position on the axis, m
    w0, load = g.span_wy0[s], g.span_load[s]
    pot = h * (w0 - load * xbar)
    flux = dh * (w0 - load * xbar) - load * h * 0.5 * (dSi + dSj)
    return pot, flux


@njit(cache=True, _nrt=False)
def audit_terms(m, q, v):
    """(potential, flux, holding power) of the weight along every span, J, W and W (docs/
    theory.md, 3.7): the last is the power of the holding torques that follow it."""
    g = m.hoist
    pot = 0.0
    flux = 0.0
    hold = 0.0
    if g.on == 0:
        return pot, flux, hold
    for k in range(g.hold_dof.shape[0]):
        d = g.hold_dof[k]
        hold += g.hold_gain[k] * q[d] * v[d]
    for s in range(m.span_e0.shape[0]):
        if g.span_load[s] == 0.0 and g.span_wy0[s] == 0.0:
            continue
        for k in range(m.span_N[s]):
            p, f = _element_terms(m, s, k, q, v)
            pot += p
            flux += f
    return pot, flux, hold


@njit(cache=True, _nrt=False)
def _drum_flux(m, s, k, q, v):
    """Energy flux (W) through the tangent point of element k of span s: strain, kinetic
    and potential energy carried by the material wound on or paid off (3.6, 3.7)."""
    EA, etaA, T0, mu = m.par[0], m.par[1], m.par[2], m.par[3]
    slack, w, o = m.par[4] > 0.0, m.par[5], m.par[6]
    n0 = m.span_n0[s]
    i, j = n0 + k, n0 + k + 1
    ui, Si, dSi = _node(m, i, q, v)
    uj, Sj, dSj = _node(m, j, q, v)
    vi, _, _ = _node(m, i, v, v)
    vj, _, _ = _node(m, j, v, v)
    h, dh = Sj - Si, dSj - dSi
    eps = (uj - ui) / h
    deps = (vj - vi - eps * dh) / h
    N, _ = kernels.tension(eps, deps, EA, etaA, T0, slack)
    if slack and T0 + EA * eps <= 0.0:
        wd = -0.5 * T0 * T0 / EA
    else:
        wd = T0 * eps + 0.5 * EA * eps * eps
    form = 0.5 * mu * (w * (vi * vi + vj * vj) + 2.0 * o * vi * vj)
    flux = (wd - N * eps) * dh + dh * form
    if m.hoist.on != 0:
        flux += _element_terms(m, s, k, q, v)[1]
    return N, flux


@njit(cache=True, _nrt=False)
def record(m, q, v, row, k):
    """Write each drum's channels from ``row[k]`` on; returns the next free index.

    Per drum: the rope stored on it, the span's free reference length, the tension at
    its tangent point, the energy flux through that point, the rope paid out since
    t = 0 and the span's element count (m, m, N, W, m, 1)."""
    g = m.hoist
    for d in range(g.drum_span.shape[0]):
        s = g.drum_span[d]
        n0, Ns = m.span_n0[s], m.span_N[s]
        _, Sa, _ = _node(m, n0, q, v)
        _, Sb, _ = _node(m, n0 + Ns, q, v)
        paid = (Sb - Sa) - g.drum_length[d]
        el = 0 if g.drum_end[d] == 0 else Ns - 1
        N, flux = _drum_flux(m, s, el, q, v)
        w = v[g.drum_theta[d]]  # and the kinetic energy the stored rope takes on
        flux -= 0.5 * g.drum_rope[d] * g.drum_dfree[d] * w * w * w
        row[k] = g.drum_stored[d] - paid
        row[k + 1] = Sb - Sa
        row[k + 2] = N
        row[k + 3] = flux
        row[k + 4] = paid
        row[k + 5] = Ns
        k += DRUM_WIDTH
    return k


@njit(cache=True, _nrt=False)
def out_of_rope(m, q):
    """Whether some drum has paid out more rope than it stored, or wound its span in below
    its minimum length (the run stops there: a drum driven by [load] or on a prescribed
    law is refused before the run instead, fem.config, fem.inputs)."""
    g = m.hoist
    for d in range(g.drum_span.shape[0]):
        s = g.drum_span[d]
        n0, Ns = m.span_n0[s], m.span_N[s]
        _, Sa, _ = _node(m, n0, q, q)
        _, Sb, _ = _node(m, n0 + Ns, q, q)
        free = Sb - Sa
        if g.drum_stored[d] - (free - g.drum_length[d]) < 0.0 or free < g.drum_min[d]:
            return True
    return False
