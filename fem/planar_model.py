"""The planar cable model: axially moving spans that also sag and vibrate transversely.

Formulation in docs/theory.md, section 5.  Each span keeps its own straight axis (the
reference configuration under the pretension T0, as in the axial model) and every node
has an axial displacement u along it and a transverse displacement w normal to it.
Interior nodes are material points; a span's end at a pulley is the tangent point
(material coordinate ``S = S0 - w r theta``, transverse position the wheel's, w = 0); a
point mass (the vehicle) is a material point, guided (w = 0) or free (a transverse
DOF).  The element is a geometrically exact two-node string.  Loads: gravity,
buoyancy of the submerged fraction of a span, Morison drag on the material velocity.
Spans are remeshed as in the axial model; the transverse field is carried over by
cubic (or linear) interpolation.  Runs start from the static equilibrium
(:mod:`fem.planar_static`) or unloaded, as ``solver.initial`` says
(:func:`fem.config.initial_of`).

The class provides what the time loop's protocol asks for (fem/model.py, docs/theory.md
4.2): ``ndof, dof_names, pattern, n_body, chains, data, kernels, energy_names,
power_names, event_width, events_per_step, layout, record_width, linear,
initial_state()``, and ``remesh_event(row)``, ``domain_error(q)`` for the run's writer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fem import planar_kernels as pk
from fem.cable_model import MASS_WEIGHTS, RemeshEvent
from fem.config import Body, Config, Span, initial_of
from fem.inputs import Inputs
from fem.loading import FeedForwardTorque, feedforward_laws, rope_drag_coefficient
from fem.model import Field, Layout, announce_compile, pretension_floor
from fem.topology import (
    body_arrays,
    check_body_arrays,
    elements_of,
    place_bodies,
    span_end_axial,
    system_of,
)

__all__ = [
    "PlanarModel",
    "SpanGeometry",
    "span_geometry",
    "towing_loop_geometry",
    "ENERGY_NAMES",
    "POWER_NAMES",
    "EVENT_COLUMNS",
]

ENERGY_NAMES = ("kinetic", "strain", "spring", "gravity")
POWER_NAMES = (
    "torque",
    "applied_force",
    "body_damping",
    "drag",
    "cable_damping",
    "flux",
    "hydrodynamic_drag",
)
EVENT_COLUMNS = (
    "step",
    "span",
    "h_first",
    "h_mid",
    "h_last",
    "h_new",
    "momentum_before",
    "momentum_after",
    "transverse_momentum_before",
    "transverse_momentum_after",
)


@dataclass(frozen=True, slots=True)
class SpanGeometry:
    """Where a span lies in the vertical plane (x along the tank, y up), m and rad."""

    origin: tuple[float, float]  # reference position of the start node
    angle: float  # direction of the axis start -> end, counterclockwise from +x
    submerged: float  # fraction under water

    @property
    def axis(self) -> tuple[float, float]:
        return math.cos(self.angle), math.sin(self.angle)


def towing_loop_geometry(cfg: Config) -> dict[str, object]:
    """Wheel centres and tangent points of the towing loop in its vertical plane.

    The lower run is horizontal (y = 0) from W2's tangent point (x = 0) to W1's (x = L);
    each wheel's centre is one radius above it, so the runs are one wheel diameter apart
    at each wheel.  The upper run is the wheels' common tangent over the top: its length
    is exactly L, and it slopes by (r1 - r2)/(L/2) toward the smaller wheel.
    """
    L = cfg.tank.length
    r1, r2 = cfg.towing_wheel.radius, cfg.guide_wheel.radius
    C1 = np.array([L, r1])
    C2 = np.array([0.0, r2])
    d = C2 - C1
    D = float(np.hypot(*d))
    gamma = math.acos((r1 - r2) / D)  # angle between d and the tangent line's normal
    beta = math.atan2(d[1], d[0])
    cands = [beta + gamma, beta - gamma]
    n = max(
        (np.array([math.cos(b), math.sin(b)]) for b in cands), key=lambda x: x[1]
    )  # the upper side
    T1 = C1 + r1 * n
    T2 = C2 + r2 * n
    return {"W1_centre": C1, "W2_centre": C2, "upper_start": T1, "upper_end": T2}


def span_geometry(cfg: Config, spans: tuple[Span, ...]) -> dict[str, SpanGeometry]:
    """Geometry of every span: the towing loop's from its wheels, a custom system's
    from each span's ``angle``, with spans chained end to start through their bodies
    (wrap arcs of zero length)."""
    if cfg.system.kind == "towing_loop":
        g = towing_loop_geometry(cfg)
        T1, T2 = g["upper_start"], g["upper_end"]
        lo, up = cfg.tank.lower_submerged, cfg.tank.upper_submerged
        ang_up = math.atan2(T2[1] - T1[1], T2[0] - T1[0])
        return {
            "b": SpanGeometry((0.0, 0.0), 0.0, lo),
            "a": SpanGeometry((cfg.tank.vehicle_start, 0.0), 0.0, lo),
            "upper": SpanGeometry((float(T1[0]), float(T1[1])), ang_up, up),
        }
    # breadth first through the bodies (fem.config has checked that the loops close): in
    # the order given, a span whose two ends were placed by unconnected spans was put at
    # the wrong one
    pos = place_bodies(spans)[0]
    return {s.name: SpanGeometry(pos[s.start], s.angle, s.submerged) for s in spans}


@dataclass(frozen=True, slots=True)
class _SpanMesh:
    name: str
    nodes: np.ndarray  # global node indices (N + 1,)
    elems: np.ndarray  # global element indices (N,)
    dofs: np.ndarray  # interior DOFs (2 (N - 1),): u1, w1, u2, w2, ...
    moving_start: bool
    moving_end: bool


class PlanarModel:
    """Assembled planar cable system (``cable.kinematics = "planar"``).

    Parameters
    ----------
    cfg : Config
        A towing loop or a custom topology with ``system.model = "fe"``.
    """

    energy_names = ENERGY_NAMES
    power_names = POWER_NAMES
    event_columns = EVENT_COLUMNS

    def __init__(self, cfg: Config) -> None:
        announce_compile(cfg, "planar_kernels")
        self.cfg = cfg
        c, env = cfg.cable, cfg.environment
        self.EA, self.etaA, self.T0, self.mu = c.EA, c.etaA, c.pretension, c.mu
        self.g, self.rho_w = env.gravity, env.water_density
        self.slack = bool(c.slack)
        self.mass_scheme = cfg.mesh.mass_matrix
        if self.mass_scheme not in ("lumped", "consistent", "average"):
            raise ValueError(
                f"mesh.mass_matrix = {self.mass_scheme!r}: must be 'lumped', 'consistent' "
                "or 'average' for the planar cable"
            )
        bodies, spans = system_of(cfg)
        self.bodies, self.span_cfgs = bodies, spans
        self.geometry = span_geometry(cfg, spans)
        by_name = {b.name: b for b in bodies}

        # ---- body DOFs first: carriage/point-mass x, wheel theta, free-mass w
        names: list[str] = []
        self.body_dof: dict[str, dict[str, int]] = {}
        self._free_axis: dict[str, tuple[float, float]] = {}
        for b in bodies:
            d: dict[str, int] = {}
            if b.kind == "mass" or (b.kind == "pulley" and b.mass > 0.0):
                d["x"] = len(names)
                names.append(f"{b.name}.x")
            if b.kind == "pulley":
                d["theta"] = len(names)
                names.append(f"{b.name}.theta")
            if b.kind == "mass" and self._transverse(b) == "free":
                d["w"] = len(names)
                names.append(f"{b.name}.w")
                first = next(s for s in spans if b.name in (s.start, s.end))
                ax = self.geometry[first.name].axis
                self._free_axis[b.name] = (-ax[1], ax[0])  # the first span's normal
            self.body_dof[b.name] = d
        self.n_body = len(names)

        # ---- nodes and span-interior DOFs, interleaved (u, w) node by node
        n_nodes = sum(elements_of(s, cfg) + 1 for s in spans)
        node_dof = -np.ones((n_nodes, 3), dtype=np.int64)
        node_c = np.zeros((n_nodes, 3))
        node_s = np.zeros((n_nodes, 2))
        node_s0 = np.zeros(n_nodes)
        elem: list[tuple[int, int]] = []
        elem_span: list[int] = []
        self.spans: list[_SpanMesh] = []
        nid = 0
        for si, s in enumerate(spans):
            N = elements_of(s, cfg)
            nodes = np.arange(nid, nid + N + 1)
            node_s0[nodes] = np.linspace(0.0, s.length, N + 1)
            d0 = len(names)
            dofs = np.arange(d0, d0 + 2 * (N - 1))
            for k in range(1, N):
                names += [f"{s.name}.{k}.u", f"{s.name}.{k}.w"]
                node_dof[nodes[k]] = (d0 + 2 * (k - 1), -1, d0 + 2 * (k - 1) + 1)
                node_c[nodes[k]] = (1.0, 0.0, 1.0)
            moving = []
            normal = self._normal(s.name)
            for node, body_name, sign, wrap in (
                (nodes[0], s.start, s.start_sign, s.start_wrap),
                (nodes[-1], s.end, s.end_sign, s.end_wrap),
            ):
                b, bd = by_name[body_name], self.body_dof[body_name]
                moving.append(span_end_axial(node_dof, node_c, node_s, node, b, bd, sign, wrap))
                if "w" in bd:
                    fa = self._free_axis[body_name]
                    dot = fa[0] * normal[0] + fa[1] * normal[1]
                    if abs(abs(dot) - 1.0) > 1e-9:
                        raise ValueError(
                            f"spans[{s.name!r}]: a free mass ({body_name!r}) needs all its "
                            f"spans on one line (angle differs from its first span's)"
                        )
                    node_dof[node, 2], node_c[node, 2] = bd["w"], float(np.sign(dot))
            first = len(elem)
            elem += [(int(nodes[k]), int(nodes[k + 1])) for k in range(N)]
            elem_span += [si] * N
            self.spans.append(
                _SpanMesh(s.name, nodes, np.arange(first, first + N), dofs, moving[0], moving[1])
            )
            nid += N + 1
        self.dof_names = tuple(names)
        self.ndof = len(names)
        self.node_dof, self.node_c, self.node_s, self.node_s0 = node_dof, node_c, node_s, node_s0
        self.elem = np.array(elem, dtype=np.int64)
        self.elem_span = np.array(elem_span, dtype=np.int64)
        self.n_elem = len(self.elem)
        self.chains = tuple((int(s.dofs[0]), int(s.dofs[-1]) + 1) for s in self.spans)
        self._build_pattern()
        self._body_arrays()
        self.torque = self._torque_law()
        self.drive = self._drive()
        self.inputs = Inputs.of(cfg, bodies, self.body_dof)
        self.data = self._data()
        self.kernels = (pk.evaluate, pk.audit, pk.after_step, pk.record)
        # harmonic body forces (a tensioner or anchor force varying in time): the kernels
        # of fem.planar_forcing, which add them to the planar ones
        self.forced = [b for b in bodies if b.force_amplitude != 0.0]
        if self.forced:
            from fem import planar_forcing as pf

            self.data = pf.forced_data(
                self.data,
                np.array([self.body_dof[b.name]["x"] for b in self.forced]),
                np.array(
                    [[b.force_amplitude, 2 * math.pi * b.force_frequency] for b in self.forced]
                ),
            )
            self.kernels = (pf.evaluate, pf.audit, pf.after_step, pf.record)
        self._set_layout()
        self.linear = False  # geometrically nonlinear: K, M change with the state
        self.initial = initial_of(cfg)  # "static" or "unloaded": what initial_state gives
        self._static = None
        if self.drive.on and self.drive.sampled:  # M^-1 b at the static state
            self.drive.set_mass(self.evaluate_all(0.0, *self.initial_state())[5])

    def refresh_inputs(self) -> None:
        """Hand ``self.inputs`` (changed) to the kernels: new tables, the record's
        reaction channels. The compiled loop is the same (the same types)."""
        old, motion = self.data.motion, self._motions()
        if np.array_equal(old.dofs, motion.dofs):  # the last evaluation's, until the next
            motion.reaction[:] = old.reaction
        self.data = self.data._replace(history=self.inputs.loads(), motion=motion)
        self._set_layout()

    def _motions(self):
        return self.inputs.motions(self.pattern, self.diag_pos, self.m_diag, self.cfg.solver.dt)

    def _set_layout(self) -> None:
        self.layout = self._record_layout()
        self.record_width = self.layout.width
        motion = self.data.motion
        if len(motion.dofs):  # the reactions follow the drive's channels
            first = next(f for f in self.layout.fields if "/reaction_" in f.key)
            motion.row0[0] = first.offset

    # -- set-up --------------------------------------------------------------------------
    def _transverse(self, b: Body) -> str:
        if self.cfg.system.kind == "towing_loop" and b.name == "vehicle":
            return self.cfg.vehicle.transverse
        return b.transverse

    def _volume(self, b: Body) -> float:
        if self.cfg.system.kind == "towing_loop" and b.name == "vehicle":
            return self.cfg.vehicle.volume
        return b.volume

    def _dry_mass(self, b: Body) -> float:
        """The body's own mass: the towing loop's vehicle carries its added mass
        (``vehicle.added_mass``) along its line of travel only, as inertia, not weight."""
        if self.cfg.system.kind == "towing_loop" and b.name == "vehicle":
            return self.cfg.vehicle.mass
        return b.mass

    def added_mass(self) -> np.ndarray:
        """Per span (n_spans, 2) the Morison added mass per reference length, kg/m: along
        the span's axis and across it, ``C_a rho_w pi d^2 / 4`` times the span's submerged
        fraction (docs/theory.md, 5.12)."""
        c = self.cfg.cable
        disp = self.rho_w * math.pi * c.diameter**2 / 4.0  # kg/m, water of the diameter
        out = np.zeros((len(self.spans), 2))
        for k, s in enumerate(self.spans):
            f = self.geometry[s.name].submerged
            out[k] = (c.added_mass_tangential * disp * f, c.added_mass_normal * disp * f)
        return out

    def _normal(self, span: str) -> tuple[float, float]:
        ex, ey = self.geometry[span].axis
        return -ey, ex

    def _build_pattern(self) -> None:
        """CSC pattern shared by K, C and M and the element scatter map (6 slots)."""
        n = self.ndof
        d = np.concatenate([self.node_dof[self.elem[:, 0]], self.node_dof[self.elem[:, 1]]], axis=1)
        rows = np.repeat(d, 6, axis=1)
        cols = np.tile(d, (1, 6))
        valid = (rows >= 0) & (cols >= 0)
        keys = np.where(valid, cols * n + rows, -1)
        diag = np.arange(n) * (n + 1)
        ukeys = np.unique(np.concatenate([keys[valid], diag]))
        indices = (ukeys % n).astype(np.int32)
        counts = np.bincount(ukeys // n, minlength=n)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        scatter = np.where(valid, np.searchsorted(ukeys, np.where(valid, keys, 0)), -1)
        self.scatter = np.ascontiguousarray(scatter, dtype=np.int64)
        self.diag_pos = np.searchsorted(ukeys, diag).astype(np.int64)
        self.nnz = len(ukeys)
        self.pattern = (indptr, indices)

    def _body_arrays(self) -> None:
        self.m_diag, self.k_diag, self.c_diag, self.f_const, self.drag = body_arrays(
            self.bodies, self.body_dof, self.ndof
        )
        self.f_grav = np.zeros(self.ndof)
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if "w" in bd:
                i = bd["w"]
                self.m_diag[i] = self._dry_mass(b)
                up = self._free_axis[b.name][1]  # the DOF's direction . y
                self.f_grav[i] = (self.rho_w * self._volume(b) - self._dry_mass(b)) * self.g * up
        check_body_arrays(
            self.n_body, self.m_diag, self.k_diag, self.c_diag, self.f_const, self.drag, self.f_grav
        )

    def _torque_law(self) -> dict[int, FeedForwardTorque]:
        """Feed-forward torque for each driven pulley (rigid-loop inverse dynamics), with the
        rope's tangential drag in water among the resistances (docs/theory.md, 6.1)."""
        # the rigid loop carries the water's tangential added mass of the submerged spans
        # (zero by default: BRIEF 7); the spans are built before the torque laws
        ma_t = sum(
            ma[0] * s.length for ma, s in zip(self.added_mass(), self.span_cfgs, strict=True)
        )
        submerged = {name: g.submerged for name, g in self.geometry.items()}
        rope = rope_drag_coefficient(self.cfg, self.span_cfgs, submerged)
        return feedforward_laws(
            self.cfg,
            self.bodies,
            self.span_cfgs,
            self.body_dof,
            self.mu,
            extra_mass=ma_t,
            rope_drag=rope,
        )

    def _drive(self):
        """The drive of the driven pulley (fem.drive), as the axial model's."""
        from fem.drive import pulley_drive

        return pulley_drive(
            self.cfg, self.bodies, self.body_dof, self.torque, self.ndof, self._shaping_modes
        )

    def _shaping_modes(self, n: int) -> list[tuple[float, float]]:
        from fem.linearise import shaping_modes

        return shaping_modes(self.cfg, PlanarModel, n)

    def _data(self) -> pk.PlanarData:
        c = self.cfg.cable
        w, o = MASS_WEIGHTS[self.mass_scheme]
        i64 = np.int64
        ns = len(self.spans)
        geom = np.zeros((ns, 4))
        wnet = np.zeros(ns)
        dragf = np.zeros((ns, 2))
        for k, s in enumerate(self.spans):
            G = self.geometry[s.name]
            geom[k] = (*G.origin, *G.axis)
            f = G.submerged
            wnet[k] = (self.mu - self.rho_w * c.area * f) * self.g
            dragf[k] = (
                0.5 * self.rho_w * c.drag_normal * c.diameter * f,
                0.5 * self.rho_w * c.drag_tangential * math.pi * c.diameter * f,
            )
        tpar = np.array(
            [
                [
                    law.radius,
                    law.effective_mass,
                    law.drag_coefficient,
                    law.profile.speed,
                    law.profile.ramp_time,
                    law.profile.hold_time,
                ]
                for law in self.torque.values()
            ]
        ).reshape(len(self.torque), 6)
        par = np.array(
            [
                self.EA,
                self.etaA,
                self.T0,
                self.mu,
                float(self.slack),
                w,
                o,
                *self.cfg.mesh.remesh_band,
                float(self.cfg.mesh.transverse_transfer == "cubic"),
                float(self.cfg.output.fields == "full"),
                float(self.cfg.mesh.transverse_momentum),
            ]
        )
        return pk.PlanarData(
            self.elem,
            self.node_dof,
            self.node_c,
            self.node_s,
            self.node_s0,
            self.scatter,
            self.diag_pos,
            self.elem_span,
            self._elem_flow(),
            self._elem_plain(),
            np.array([s.elems[0] for s in self.spans], dtype=i64),
            np.array([s.nodes[0] for s in self.spans], dtype=i64),
            np.array([s.dofs[0] for s in self.spans], dtype=i64),
            np.array([len(s.elems) for s in self.spans], dtype=i64),
            np.array([[s.moving_start, s.moving_end] for s in self.spans], dtype=i64),
            geom,
            wnet,
            dragf,
            self.added_mass(),
            self.m_diag,
            self.k_diag,
            self.c_diag,
            self.f_const,
            self.f_grav,
            self.drag,
            np.array(list(self.torque), dtype=i64),
            tpar,
            par,
            self.n_body,
            self.drive.data,
            self.inputs.loads(),
            self._motions(),
        )

    def _elem_flow(self) -> np.ndarray:
        """1 / 2 where an element's node i / j is a tangent point (material flows)."""
        moving = np.abs(self.node_s).sum(axis=1) > 0.0
        flow = np.zeros(self.n_elem, dtype=np.int64)
        flow[moving[self.elem[:, 0]]] = 1
        flow[moving[self.elem[:, 1]]] = 2
        return flow

    def _elem_plain(self) -> np.ndarray:
        """1 where both nodes are span-interior: DOFs (d, d + 1), coefficients 1, S fixed."""
        nd, nc = self.node_dof, self.node_c
        interior = (
            (nd[:, 0] >= 0)
            & (nd[:, 1] < 0)
            & (nd[:, 2] == nd[:, 0] + 1)
            & (nc[:, 0] == 1.0)
            & (nc[:, 2] == 1.0)
            & (np.abs(self.node_s).sum(axis=1) == 0.0)
        )
        interior &= np.isin(nd[:, 0], np.concatenate([s.dofs for s in self.spans]))
        return (interior[self.elem[:, 0]] & interior[self.elem[:, 1]]).astype(np.int64)

    def _record_layout(self) -> Layout:
        """The channels :func:`fem.planar_kernels.record` writes, in its order."""
        out: list[Field] = []
        kinds = {
            "x_mass": (("position", "m"), ("velocity", "m/s"), ("acceleration", "m/s^2")),
            "x_pulley": (
                ("carriage", "m"),
                ("carriage_velocity", "m/s"),
                ("carriage_acceleration", "m/s^2"),
            ),
            "theta": (("angle", "rad"), ("rate", "rad/s"), ("angular_acceleration", "rad/s^2")),
            "w": (
                ("transverse_position", "m"),
                ("transverse_velocity", "m/s"),
                ("transverse_acceleration", "m/s^2"),
            ),
        }
        kind_of = {b.name: b.kind for b in self.bodies}
        for i in range(self.n_body):
            body, slot = self.dof_names[i].rsplit(".", 1)
            key = slot if slot != "x" else ("x_mass" if kind_of[body] == "mass" else "x_pulley")
            for what, unit in kinds[key]:
                desc = f"{what.replace('_', ' ')} ({self.dof_names[i]})"
                out.append(Field(f"{body}/{what}", unit, desc))
        for dof in self.torque:
            out.append(
                Field(f"{self.dof_names[dof].rsplit('.', 1)[0]}/torque", "N m", "applied torque")
            )
        for s in self.spans:
            for name, unit, desc in pk.SPAN_CHANNELS:
                out.append(
                    Field(
                        f"spans/{s.name}/{name}",
                        unit,
                        desc,
                        1,
                        "i8" if name == "slack_count" else "f8",
                    )
                )
        out.append(Field("conservation/cable_length", "m", "total reference cable length"))
        out.append(Field("conservation/cable_mass", "kg", "total cable mass"))
        if self.cfg.output.fields == "full":
            for s in self.spans:
                N = len(s.elems)
                p = f"spans/{s.name}/"
                out += [
                    Field(p + "tension", "N", "tension of each element", N),
                    Field(
                        p + "segment_elongation",
                        "m",
                        "stretched minus reference length of each element",
                        N,
                    ),
                    Field(p + "slack", "1", "1 where an element is slack", N, "i1"),
                    Field(p + "element_length", "m", "reference length of each element", N),
                    Field(p + "x", "m", "node positions along the tank", N + 1, dim="node"),
                    Field(p + "y", "m", "node heights (y up)", N + 1, dim="node"),
                    Field(
                        p + "w",
                        "m",
                        "node displacements normal to the span axis",
                        N + 1,
                        dim="node",
                    ),
                    Field(p + "S", "m", "node reference coordinates", N + 1, dim="node"),
                ]
        out += self.drive.fields() + self.inputs.fields()
        for b in self.forced:  # written last, after the drive's (fem.planar_forcing.record)
            out.append(
                Field(
                    f"{b.name}/applied_force",
                    "N",
                    "applied force along the body's axis: force + force_amplitude "
                    "cos(2 pi force_frequency t)",
                )
            )
        return Layout(out)

    # -- the run loop's protocol (fem/model.py) ------------------------------------------
    event_width = pk.N_EVENT

    @property
    def events_per_step(self) -> int:  # at most one remesh per span and step
        return len(self.spans)

    def remesh_event(self, row: np.ndarray) -> tuple[int, RemeshEvent]:
        """(step, event) of one event row of :func:`fem.planar_kernels.after_step` (the
        axial momentum before and after; the transverse ones are columns 8 and 9)."""
        step, si, h0, hm, h1, hn, P0, P1 = row[:8]
        s = self.spans[int(si)]
        N = len(s.elems)
        before = np.full(N, hm)
        before[0], before[-1] = h0, h1
        return int(step), RemeshEvent(s.name, before, np.full(N, hn), np.nan, P0, P1)

    def domain_error(self, q: np.ndarray) -> str:
        """Why q is outside the model's domain (the loop's DOMAIN status)."""
        f = self.nodal(q)
        for s in self.spans:
            h = np.diff(f["S"][s.nodes])
            if h.min() <= 0.0:
                return (
                    f"span {s.name!r}: an element reached reference length {h.min():.3g} m "
                    "<= 0 (more cable hauled in than the span holds)"
                )
        return "an element's chord length reached zero"

    # -- protocol ----------------------------------------------------------------------
    @property
    def force_floor(self) -> np.ndarray:
        """Newton's force floor: :func:`fem.model.pretension_floor`."""
        return pretension_floor(self.ndof, self.n_body, self.T0)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The state at t = 0 (``self.initial``, :func:`fem.config.initial_of`): the static
        equilibrium under pretension, gravity and the bodies' forces at t = 0
        (fem.planar_static), or the unloaded state (straight spans at the uniform
        pretension, q = 0, as the axial model starts); the cable at rest, bodies at their
        configured initial velocities."""
        from fem.planar_static import static_equilibrium

        if self.initial == "unloaded":
            q = np.zeros(self.ndof)
        else:
            if self._static is None:
                # the statics hold the prescribed bodies as they hold the others, not on
                # their speed laws: solved on data without them
                with_motions = self.data
                self.data = self.data._replace(motion=Inputs.empty_motions())
                try:
                    self._static = static_equilibrium(self)
                finally:
                    self.data = with_motions
            q = self._static.q.copy()
        v = np.zeros(self.ndof)
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if b.initial_velocity:
                v[bd["theta" if b.kind == "pulley" else "x"]] = b.initial_velocity
        self.inputs.initial_velocity(v)  # a prescribed speed starts on its law
        self.drive.reset(v, q)  # a run starts here: the controller's state at t = 0
        return q, v

    # -- Python-side helpers (tests, analysis) -------------------------------------------
    def csc(self, data: np.ndarray) -> sp.csc_matrix:
        indptr, indices = self.pattern
        return sp.csc_matrix((data, indices, indptr), shape=(self.ndof, self.ndof))

    def evaluate_all(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray | None = None):
        """(f_int, f_ext, Ma, K, C, M) with the matrices as CSC; raises on a bad state."""
        n = self.ndof
        a = np.zeros(n) if a is None else a
        f_int, f_ext, Ma = np.zeros(n), np.zeros(n), np.zeros(n)
        K, C, M = np.zeros(self.nnz), np.zeros(self.nnz), np.zeros(self.nnz)
        code = self.kernels[0](self.data, t, q, v, a, f_int, f_ext, Ma, K, C, M, True)
        if code:
            raise ValueError(
                "an element reached reference length <= 0"
                if code == 1
                else "an element's chord length reached 0"
            )
        return f_int, f_ext, Ma, self.csc(K), self.csc(C), self.csc(M)

    def audit_dicts(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[dict, dict]:
        e, p = np.zeros(pk.N_ENERGY), np.zeros(pk.N_POWER)
        self.kernels[1](self.data, t, q, v, e, p)
        return dict(zip(ENERGY_NAMES, e.tolist(), strict=True)), dict(
            zip(POWER_NAMES, p.tolist(), strict=True)
        )

    def record_dict(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict:
        """The record row as {channel: value} (scalars or arrays)."""
        row = np.zeros(self.record_width)
        self.kernels[3](self.data, t, q, v, a, row)
        return {k: ch.value for k, ch in self.layout.channels(row).items()}

    def nodal(self, q: np.ndarray, v: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Per node: S, u, w, their rates, and global x, y (Python, from the maps)."""
        v = np.zeros_like(q) if v is None else v
        nn = len(self.node_s0)
        out = {k: np.zeros(nn) for k in ("S", "u", "w", "dS", "du", "dw", "x", "y")}
        out["S"][:] = self.node_s0
        for n in range(nn):
            for k in range(2):
                d = self.node_dof[n, k]
                if d >= 0:
                    out["u"][n] += self.node_c[n, k] * q[d]
                    out["du"][n] += self.node_c[n, k] * v[d]
                    out["S"][n] += self.node_s[n, k] * q[d]
                    out["dS"][n] += self.node_s[n, k] * v[d]
            d = self.node_dof[n, 2]
            if d >= 0:
                out["w"][n] = self.node_c[n, 2] * q[d]
                out["dw"][n] = self.node_c[n, 2] * v[d]
        for s in self.spans:
            G = self.geometry[s.name]
            (ox, oy), (ex, ey) = G.origin, G.axis
            nd = s.nodes
            X = out["S"][nd] + out["u"][nd]
            out["x"][nd] = ox + X * ex - out["w"][nd] * ey
            out["y"][nd] = oy + X * ey + out["w"][nd] * ex
        return out

    def span_index(self, name: str) -> int:
        return next(k for k, s in enumerate(self.spans) if s.name == name)
