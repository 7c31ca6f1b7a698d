"""The continuum model: N-element axially moving Kelvin-Voigt spans between bodies.

Formulation (docs/theory.md, section 3).  The reference configuration is the cable
under uniform pretension T0; every node carries an axial displacement u from it.
Interior nodes are material points with a fixed reference coordinate S.  A span's
end at a point mass (the vehicle is clamped to the cable) is a material point too.
A span's end at a pulley is the tangent point: it moves in space with the carriage,
while the material there changes as the wheel turns, so its reference coordinate is
``S = S0 - w r theta`` and its displacement ``u = s x_c + w r theta`` (s: carriage sign,
w: wrap sign).  The element at a pulley therefore grows or shrinks; when it leaves
the band ``remesh_band * h`` the span is remeshed into equal elements and the fields
are transferred (linear interpolation plus a uniform velocity correction that keeps
the span's momentum exact).  Matrices stay symmetric; the pattern never changes
(a remesh keeps every node's DOF map), so the symbolic factorisation is done once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

from fem import bearing, cable_kernels, hoist, kernels, traction
from fem import drive as drive_mod
from fem.config import Config, friction_wheel, initial_of
from fem.drums import MIN_LENGTH_SLACK, drum_span, min_length, span_capacity
from fem.inputs import Inputs
from fem.loading import FeedForwardTorque, feedforward_laws
from fem.model import (
    Channel,
    Evaluation,
    Field,
    Layout,
    announce_compile,
    pretension_floor,
    span_fields,
)
from fem.topology import (
    body_arrays,
    check_body_arrays,
    elements_of,
    span_end_axial,
    system_of,
)

__all__ = ["CableModel", "RemeshEvent", "MASS_WEIGHTS"]

# the energy audit's columns (fem.cable_kernels.audit_terms fills them in this order)
ENERGY_NAMES = ("kinetic", "strain", "spring", "gravity")
POWER_NAMES = ("torque", "applied_force", "body_damping", "drag", "cable_damping", "flux")

# with drive.friction: the audit's friction power (fem.traction.power), after the others
FRICTION_POWER = "friction"
# with bearing friction on a wheel: the bearings' power (fem.bearing.power), last
BEARING_POWER = "bearing"
# The distributed arc's stick stiffness k_t per node when drive.stick_stiffness = 0: this
# times the stiffness a node has of its own in one step, EA / l + mu l / (beta dt^2) (an
# arc element of length l and its mass).  Newton's active set (stick or slide, from the
# trial force) cycles between sliding one way and the other when k_t is far above it: the
# slide tangent lacks k_t, and a step from one side of the stick zone lands beyond the
# other (docs/theory.md, 3.9; measured on the lumped element before its stick became
# exact, at 4 elements per span: 1.7 times converged through a slip reversal, 17 failed).
# The lumped element (mesh.elements_on_wheel = 1) has no k_t: its stick is exact.
STICK_STIFFNESS_FACTOR = 1.0

# (diagonal, off-diagonal) weights of the element mass matrix mu h [[w, o], [o, w]]
MASS_WEIGHTS = {
    "lumped": (0.5, 0.0),
    "consistent": (1.0 / 3.0, 1.0 / 6.0),
    "average": (5.0 / 12.0, 1.0 / 12.0),
    "paper": (0.0, 0.0),  # all of a span's mass on its interior nodes, in equal parts
}


@dataclass(frozen=True, slots=True)
class RemeshEvent:
    span: str
    before: np.ndarray  # element reference lengths before, m
    after: np.ndarray  # and after, m
    momentum_correction: float  # uniform velocity added to interior nodes, m/s
    momentum_before: float  # axial momentum of the span before the remesh, kg m/s
    momentum_after: float  # and after the transfer, kg m/s


@dataclass(frozen=True, slots=True)
class _SpanMesh:
    name: str
    nodes: np.ndarray  # global node indices, (N + 1,)
    elems: np.ndarray  # global element indices, (N,)
    dofs: np.ndarray  # interior node DOFs, (N - 1,)
    moving_start: bool  # start node is a tangent point (material flows)
    moving_end: bool


class CableModel:
    """Assembled continuum cable system (implements :class:`fem.model.Model`).

    Parameters
    ----------
    cfg : Config
        A towing loop or a custom topology with ``system.model = "fe"``.
    """

    initial = "unloaded"  # the class default; an instance has initial_of(cfg) (issue 26)

    def __init__(self, cfg: Config) -> None:
        if cfg.cable.kinematics != "axial":
            raise ValueError(
                f"cable.kinematics = {cfg.cable.kinematics!r}: CableModel is the axial cable; "
                "the planar one is fem.planar_model.PlanarModel"
            )
        announce_compile(cfg, "cable_kernels")
        self.cfg = cfg
        self.initial = initial_of(cfg)  # "static" only for a custom system (issue 26)
        self._static: np.ndarray | None = None
        self.holding_torque: dict[str, float] = {}
        c = cfg.cable
        self.EA, self.etaA, self.T0, self.mu = c.EA, c.etaA, c.pretension, c.mu
        self.slack = bool(c.slack)
        self.mass_scheme = cfg.mesh.mass_matrix
        self.band = cfg.mesh.remesh_band
        bodies, spans = system_of(cfg)
        self.bodies, self.span_cfgs = bodies, spans
        names: list[str] = []
        self.body_dof: dict[str, dict[str, int]] = {}
        for b in bodies:
            d: dict[str, int] = {}
            if b.kind == "mass" or (b.kind == "pulley" and b.mass > 0.0):
                d["x"] = len(names)
                names.append(f"{b.name}.x")
            if b.kind == "pulley":
                d["theta"] = len(names)
                names.append(f"{b.name}.theta")
            self.body_dof[b.name] = d
        # drive.friction: the arc's material gets a DOF of its own, its slip g over the
        # rim (m), which the two tangent points follow besides r theta (docs/theory.md 3.9)
        self.friction_wheel = friction_wheel(cfg)
        self.slip_dof = -1
        # mesh.elements_on_wheel > 1: the distributed arc, n elements between n + 1 nodes
        # fixed on the wheel (Eulerian), each with the DOF of the material passing it
        self.n_arc = cfg.mesh.elements_on_wheel if self.friction_wheel is not None else 0
        self.arc_dofs: list[int] = []
        if self.friction_wheel is not None and self.n_arc == 1:
            self.slip_dof = len(names)
            names.append(f"{self.friction_wheel[0]}.slip")
        elif self.friction_wheel is not None:
            self.arc_dofs = list(range(len(names), len(names) + self.n_arc + 1))
            names += [f"{self.friction_wheel[0]}.arc.{j}" for j in range(self.n_arc + 1)]

        self._head_names = tuple(names)  # the DOFs before the spans' interior ones
        self._recounted: dict = {}  # (step, span): element lengths before and after
        self.counts0 = [elements_of(s, cfg) for s in spans]  # elements per span at t = 0
        self._build_mesh(self.counts0)
        self.torque = self._torque_law()
        self.drive = self._drive()
        self.inputs = Inputs.of(cfg, bodies, self.body_dof)
        self._mesh = self.mesh_arrays()
        self.data = self._mesh
        if self.initial == "static":  # now: its holding torques are part of the model's loads
            self._static = self.static_state()
        # K, C, M constant in time: no tangent point (no element changes its length, no
        # remesh), no slack, no drag, no paper lumping (its mass follows the span ends)
        self.linear = (
            not self.traction_on
            and not np.any(self.node_s)
            and not self.slack
            and not np.any(self.drag)
            and self.mass_scheme != "paper"
        )
        self.energy_names = ENERGY_NAMES
        self.power_names = POWER_NAMES + ((FRICTION_POWER,) if self.traction_on else ())
        if self.bearings:
            self.power_names += (BEARING_POWER,)
        self._set_layout()
        if self.drive.on and self.drive.sampled:  # M^-1 b for the torque's jumps
            self.drive.set_mass(self.mass_matrix(self.initial_state()[0]))

    def _build_mesh(self, counts: list[int]) -> None:
        """The nodes, elements and DOFs with ``counts[k]`` elements in span k, the pattern
        and the body arrays: at construction, and again when a drum's span gains or loses
        elements (:meth:`recount`)."""
        spans = self.span_cfgs
        by_name = {b.name: b for b in self.bodies}
        names = list(self._head_names)
        wheel_elems: list[int] = []
        self.wheel_entry = 0  # the distributed arc: which of wheel_elems enters the arc
        n_nodes = sum(n + 1 for n in counts)
        n_nodes += self.n_arc + 1 if self.arc_dofs else 0
        # the nodes' maps name two DOFs, three at the lumped friction wheel's tangent
        # points (carriage, angle, slip)
        width = 3 if self.slip_dof >= 0 else 2
        node_dof = -np.ones((n_nodes, width), dtype=np.int64)
        node_u = np.zeros((n_nodes, width))
        node_s = np.zeros((n_nodes, width))
        node_s0 = np.zeros(n_nodes)
        elem = []
        self.spans: list[_SpanMesh] = []
        nid = 0
        for s, N in zip(spans, counts, strict=True):
            nodes = np.arange(nid, nid + N + 1)
            node_s0[nodes] = np.linspace(0.0, s.length, N + 1)
            dofs = np.arange(len(names), len(names) + N - 1)
            names += [f"{s.name}.{i}" for i in range(1, N)]
            node_dof[nodes[1:-1], 0] = dofs
            node_u[nodes[1:-1], 0] = 1.0
            moving = []
            for node, body_name, sign, wrap in (
                (nodes[0], s.start, s.start_sign, s.start_wrap),
                (nodes[-1], s.end, s.end_sign, s.end_wrap),
            ):
                b, bd = by_name[body_name], self.body_dof[body_name]
                moving.append(span_end_axial(node_dof, node_u, node_s, node, b, bd, sign, wrap))
                if self.friction_wheel is not None and body_name == self.friction_wheel[0]:
                    wheel_elems.append(len(elem) + (0 if node == nodes[0] else N - 1))
                    if not self.arc_dofs:  # u = s x_c + w (r theta + g), S = S0 - w (r theta + g)
                        node_dof[node, 2] = self.slip_dof
                        node_u[node, 2], node_s[node, 2] = float(wrap), -float(wrap)
                        continue
                    # entry: the end that a positive rotation hauls onto the wheel
                    entry = (node == nodes[-1]) == (wrap > 0)
                    dof = self.arc_dofs[0] if entry else self.arc_dofs[-1]
                    if entry:  # which of wheel_elems is the entering span's end element
                        self.wheel_entry = len(wheel_elems) - 1
                    if dof in node_dof[:, 1]:
                        raise ValueError(
                            f"drive.friction: both spans at {body_name!r} come onto the "
                            "wheel (or both leave it) for a positive rotation: check their "
                            "start_wrap/end_wrap"
                        )
                    node_dof[node, 1] = dof
                    node_u[node, 1], node_s[node, 1] = float(wrap), -float(wrap)
            first = len(elem)
            elem += [(nodes[k], nodes[k + 1]) for k in range(N)]
            self.spans.append(
                _SpanMesh(s.name, nodes, np.arange(first, first + N), dofs, moving[0], moving[1])
            )
            nid += N + 1
        self.arc_elems = np.zeros(0, dtype=np.int64)
        if self.arc_dofs:  # the arc: entry -> exit along the travel of a positive rotation
            name, theta_w = self.friction_wheel
            r = next(b.radius for b in self.bodies if b.name == name)
            ell = r * theta_w / self.n_arc
            nodes = np.arange(nid, nid + self.n_arc + 1)
            node_s0[nodes] = ell * np.arange(self.n_arc + 1)
            node_dof[nodes, 1] = self.arc_dofs
            node_u[nodes, 1], node_s[nodes, 1] = 1.0, -1.0
            first = len(elem)
            elem += [(nodes[k], nodes[k + 1]) for k in range(self.n_arc)]
            self.arc_elems = np.arange(first, first + self.n_arc)
            self.arc_element_length = ell
        self.dof_names = tuple(names)
        self.ndof = len(names)
        self.node_dof, self.node_u, self.node_s, self.node_s0 = node_dof, node_u, node_s, node_s0
        self.elem = np.array(elem, dtype=np.int64)
        self.n_elem = len(self.elem)
        if self.friction_wheel is not None and len(wheel_elems) != 2:
            raise ValueError(
                f"drive.friction: the cable meets the friction wheel "
                f"{self.friction_wheel[0]!r} at {len(wheel_elems)} span ends; the wrap arc "
                "needs two (one span onto the wheel, one off it)"
            )
        self.wheel_elems = wheel_elems
        self._build_pattern()
        self._body_arrays()
        # the time loop's protocol (fem/model.py): body DOFs first, then one chain of
        # interior DOFs per span
        self.n_body = min((int(s.dofs[0]) for s in self.spans), default=self.ndof)
        check_body_arrays(
            self.n_body, self.m_diag, self.k_diag, self.c_diag, self.f_const, self.drag
        )
        self.chains = [(int(s.dofs[0]), int(s.dofs[-1]) + 1) for s in self.spans]

    def _set_layout(self) -> None:
        self.layout = self._record_layout()
        self.record_width = self.layout.width
        motion = self.data.motion
        if len(motion.dofs):  # the reactions are the last channels of the row
            motion.row0[0] = self.record_width - len(motion.dofs)

    def refresh_inputs(self) -> None:
        """Hand ``self.inputs`` (changed) to the kernels: new tables, the record's
        reaction channels. The compiled loop is the same (the same types)."""
        old, motion = self.data.motion, self._motions()
        self._check_bearing_motion(motion)
        if np.array_equal(old.dofs, motion.dofs):  # the last evaluation's, until the next
            motion.reaction[:] = old.reaction
        self._mesh = self.data = self.data._replace(history=self.inputs.loads(), motion=motion)
        self._set_layout()

    def _motions(self):
        return self.inputs.motions(self.pattern, self.diag_pos, self.m_diag, self.cfg.solver.dt)

    # -- set-up ----------------------------------------------------------------------
    def _build_pattern(self) -> None:
        """CSC pattern shared by M, K and C, and the element -> data scatter map."""
        n = self.ndof
        d = np.concatenate(
            [self.node_dof[self.elem[:, 0]], self.node_dof[self.elem[:, 1]]], axis=1
        )  # (n_elem, 2 n_c)
        rows = np.repeat(d, d.shape[1], axis=1)
        cols = np.tile(d, (1, d.shape[1]))
        valid = (rows >= 0) & (cols >= 0)
        keys = np.where(valid, cols * n + rows, -1)
        diag = np.arange(n) * (n + 1)
        extra = np.zeros(0, dtype=np.int64)
        if self.traction_on:  # the friction couples the arc's material to the wheel
            th = self.body_dof[self.friction_wheel[0]]["theta"]
            extra = np.array(
                [k for p in self._contact_dofs() for k in (th * n + p, p * n + th)],
                dtype=np.int64,
            )
        ukeys = np.unique(np.concatenate([keys[valid], diag, extra]))
        indices = (ukeys % n).astype(np.int32)
        counts = np.bincount(ukeys // n, minlength=n)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.scatter = np.where(valid, np.searchsorted(ukeys, np.where(valid, keys, 0)), -1)
        self.scatter = np.ascontiguousarray(self.scatter, dtype=np.int64)
        self.diag_pos = np.searchsorted(ukeys, diag)
        self.nnz = len(ukeys)
        self._indices, self._indptr = indices, indptr
        self.pattern = (self._indptr, self._indices)
        # the friction's 2 x 2 block on (material, wheel angle): CSC positions
        contacts = self._contact_dofs()
        self.traction_pos = np.zeros((len(contacts), 4), dtype=np.int64)
        if self.traction_on:
            th = self.body_dof[self.friction_wheel[0]]["theta"]
            for c, p in enumerate(contacts):
                for k, (i, j) in enumerate(((p, p), (th, p), (p, th), (th, th))):
                    self.traction_pos[c, k] = np.searchsorted(ukeys, j * n + i)

    def _contact_dofs(self) -> list[int]:
        """The DOFs of the material in contact with the friction wheel (none without)."""
        if not self.traction_on:
            return []
        return self.arc_dofs or [self.slip_dof]

    @property
    def held_dofs(self) -> list[int]:
        """DOFs eliminated while the model is at rest: the lumped friction wheel's slip,
        held while its arc sticks (fem.traction.settle); their rows and columns of K are
        zero, so a linearisation leaves them out of the loop's rigid motion."""
        return [self.slip_dof] if self.slip_dof >= 0 else []

    @property
    def traction_on(self) -> bool:
        """Whether the drive wheel has friction (drive.friction finite)."""
        return self.friction_wheel is not None

    def traction_data(self) -> traction.TractionData:
        """The friction wheel for the kernels (fem.traction): off without drive.friction."""
        idx = np.zeros(traction.N_IDX, dtype=np.int64)
        par = np.zeros(traction.N_PAR)
        nc = len(self.arc_dofs)
        i64 = np.int64
        arc = (
            np.zeros((nc, traction.C_WIDTH), dtype=i64),
            np.zeros(nc),
            np.zeros(nc),
            np.zeros((nc, traction.A_WIDTH)),
            np.zeros(nc),
            np.zeros(nc),
            np.zeros((self.n_arc + 2 if nc else 0, 2)),
            np.array([self.arc_elems[0], self.arc_elems[-1] + 1] if nc else [0, 0], dtype=i64),
        )
        no_zero = np.zeros(0, dtype=i64)
        if not self.traction_on:
            return traction.TractionData(0, idx, par, np.zeros(traction.N_STATE), no_zero, *arc)
        name, theta_w = self.friction_wheel
        body = next(b for b in self.bodies if b.name == name)
        mu_f = self.cfg.drive.friction
        kt = self.cfg.drive.stick_stiffness
        sv = self.cfg.solver
        beta = 0.25 * (1.0 - sv.alpha) ** 2
        idx[traction.I_SLIP] = self.slip_dof
        idx[traction.I_THETA] = self.body_dof[name]["theta"]
        idx[traction.I_ELEM_A], idx[traction.I_ELEM_B] = self.wheel_elems
        par[traction.P_RADIUS] = body.radius
        par[traction.P_COEF] = 2.0 * np.tanh(0.5 * mu_f * theta_w)
        par[traction.P_STIFFNESS] = kt
        par[traction.P_LINE_MASS] = self.mu
        par[traction.P_FRICTION] = mu_f
        par[traction.P_WRAP] = theta_w
        if not nc:  # the lumped element: g held exactly while it sticks (no k_t)
            g = self.slip_dof
            idx[traction.I_DIAG] = self.diag_pos[g]
            # the stick constraint's scale c, as fem.history's for a prescribed speed: the
            # slip's own mass (the tangent nodes' halves of their elements), per step
            ends = [
                s.length / elements_of(s, self.cfg)
                for s in self.span_cfgs
                if name in (s.start, s.end)
            ]
            m_g = 0.5 * self.mu * sum(ends)
            par[traction.P_HOLD] = max(m_g, 1.0) / sv.dt
            return traction.TractionData(
                1, idx, par, np.zeros(traction.N_STATE), self._slip_zero(), *arc
            )
        idx[traction.I_SLIP] = -1  # no single material DOF: one per arc node
        # the distributed arc: node j's share of the arc and its stick stiffness (given:
        # the whole arc's, shared by length; default: STICK_STIFFNESS_FACTOR times the
        # node's own stiffness in a step, an arc element's EA / l and its mass)
        ell = self.arc_element_length
        share = np.full(nc, ell)
        share[0] = share[-1] = 0.5 * ell
        nodes, node_len, node_kt = arc[0], arc[1], arc[2]
        node_len[:] = share
        if kt > 0.0:
            node_kt[:] = kt * share / share.sum()
        else:
            own = self.EA / ell + self.mu * ell / (beta * sv.dt**2)
            node_kt[:] = STICK_STIFFNESS_FACTOR * own * share / ell
        # the spans' end elements at the wheel: tens rows n and n + 1 (entry, exit), the
        # upstream elements of the end nodes (fem.traction._node_upstream)
        idx[traction.I_ELEM_A] = self.wheel_elems[self.wheel_entry]
        idx[traction.I_ELEM_B] = self.wheel_elems[1 - self.wheel_entry]
        n = self.n_arc
        for j, dof in enumerate(self.arc_dofs):
            nodes[j, traction.C_DOF] = dof
            nodes[j, traction.C_LEFT] = self.arc_elems[j - 1] if j > 0 else -1
            nodes[j, traction.C_RIGHT] = self.arc_elems[j] if j < n else -1
            nodes[j, traction.C_POS : traction.C_POS + 4] = self.traction_pos[j]
            nodes[j, traction.C_UP] = j - 1 if j > 0 else n
            nodes[j, traction.C_UP + 1] = j if j < n else n + 1
        return traction.TractionData(2, idx, par, np.zeros(traction.N_STATE), no_zero, *arc)

    @property
    def bearings(self) -> list:
        """The wheels with bearing friction (``bearing_friction > 0``; issue 25)."""
        return [b for b in self.bodies if b.kind == "pulley" and b.bearing_friction > 0.0]

    def bearing_data(self, empty: bool = False) -> bearing.BearingData:
        """The wheels with bearing friction for the kernels (fem.bearing); ``empty``: none.

        Each held angle's constraint scale is ``c = max(J, 1 kg m^2) / dt`` (J its inertia
        on the diagonal of M), as fem.history's for a prescribed speed."""
        wheels = [] if empty else self.bearings
        dofs = [self.body_dof[b.name]["theta"] for b in wheels]
        self._check_bearing_motion(self._motions() if wheels else None)
        zeros = [self._dof_zero(d) for d in dofs]
        width = max((len(z) for z in zeros), default=0)
        zero = np.full((len(dofs), width), -1, dtype=np.int64)
        for j, z in enumerate(zeros):
            zero[j, : len(z)] = z
        par = np.zeros((len(dofs), bearing.N_PAR))
        for j, (b, d) in enumerate(zip(wheels, dofs, strict=True)):
            par[j, bearing.B_TAU] = b.bearing_friction
            par[j, bearing.B_HOLD] = max(self.m_diag[d], 1.0) / self.cfg.solver.dt
        slot = len(POWER_NAMES) + int(self.traction_on) if dofs else -1
        return bearing.BearingData(
            np.array(dofs, dtype=np.int64),
            np.array([self.diag_pos[d] for d in dofs], dtype=np.int64),
            zero,
            par,
            np.zeros((len(dofs), bearing.N_STATE)),
            slot,
        )

    def _check_bearing_motion(self, motion) -> None:
        """Bearing friction on a wheel whose speed is prescribed is refused: the speed law
        would hold it, not the bearing."""
        if motion is None:
            return
        for b in self.bearings:
            if self.body_dof[b.name]["theta"] in set(int(d) for d in motion.dofs):
                raise ValueError(
                    f"bearing_friction of {b.name!r} = {b.bearing_friction!r}: must be 0 on a "
                    "wheel whose speed is prescribed (the speed law holds it, not the bearing)"
                )

    def _dof_zero(self, g: int) -> np.ndarray:
        """CSC positions of DOF g's row and column but its diagonal."""
        ptr, ind = self._indptr, self._indices
        col = [p for p in range(ptr[g], ptr[g + 1]) if ind[p] != g]
        row = [p for p in range(ptr[-1]) if ind[p] == g and not ptr[g] <= p < ptr[g + 1]]
        return np.array(sorted(col + row), dtype=np.int64)

    def _slip_zero(self) -> np.ndarray:
        """CSC positions of the slip DOF's row and column but its diagonal: what the stick
        constraint zeroes (fem.traction.settle)."""
        g, ptr, ind = self.slip_dof, self._indptr, self._indices
        col = [p for p in range(ptr[g], ptr[g + 1]) if ind[p] != g]
        row = [p for p in range(ptr[-1]) if ind[p] == g and not ptr[g] <= p < ptr[g + 1]]
        return np.array(sorted(col + row), dtype=np.int64)

    def _csc(self, data: np.ndarray) -> sp.csc_matrix:
        import scipy.sparse as sp

        A = sp.csc_matrix((data, self._indices, self._indptr), shape=(self.ndof, self.ndof))
        # share the index arrays so HHT combines M, C, K by their data arrays
        A.indices, A.indptr = self._indices, self._indptr
        return A

    def _body_arrays(self) -> None:
        self.m_diag, self.k_diag, self.c_diag, self.f_const, self.drag = body_arrays(
            self.bodies, self.body_dof, self.ndof
        )
        self.drag_dofs = np.flatnonzero(self.drag)

    def _torque_law(self) -> dict[int, FeedForwardTorque]:
        """Feed-forward torque for each driven pulley (rigid-loop inverse dynamics)."""
        return feedforward_laws(self.cfg, self.bodies, self.span_cfgs, self.body_dof, self.mu)

    def _drive(self) -> drive_mod.Drive:
        """The drive of the driven pulley (fem.drive): today's feed-forward by default."""
        return drive_mod.pulley_drive(
            self.cfg, self.bodies, self.body_dof, self.torque, self.ndof, self._shaping_modes
        )

    def _shaping_modes(self, n: int) -> list[tuple[float, float]]:
        from fem.linearise import shaping_modes

        return shaping_modes(self.cfg, CableModel, n)

    def mesh_arrays(self) -> cable_kernels.Mesh:
        """The model as flat arrays for the compiled kernels (node_s0 is shared, not copied)."""
        w, o = MASS_WEIGHTS[self.mass_scheme]
        dofs = list(self.torque)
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
        ).reshape(len(dofs), 6)
        par = np.array(
            [
                self.EA,
                self.etaA,
                self.T0,
                self.mu,
                float(self.slack),
                w,
                o,
                float(self.mass_scheme == "paper"),
                *self.band,
            ]
        )
        i64 = np.int64
        kind = {"anchor": 0, "mass": 1, "pulley": 2}
        body_x = [self.body_dof[b.name].get("x", -1) for b in self.bodies]
        body_th = [self.body_dof[b.name].get("theta", -1) for b in self.bodies]
        body_tq = [dofs.index(th) if th in self.torque else -1 for th in body_th]
        return cable_kernels.Mesh(
            self.elem,
            self.node_dof,
            self.node_u,
            self.node_s,
            self.node_s0,
            self.scatter,
            self.diag_pos.astype(i64),
            *self._neighbour_positions(),
            self._indptr.astype(i64),
            self._indices.astype(i64),
            self.m_diag,
            self.k_diag,
            self.c_diag,
            self.f_const,
            self.drag,
            np.array(dofs, dtype=i64),
            tpar,
            np.array([s.elems[0] for s in self.spans], dtype=i64),
            np.array([s.nodes[0] for s in self.spans], dtype=i64),
            np.array([s.dofs[0] for s in self.spans], dtype=i64),
            np.array([len(s.elems) for s in self.spans], dtype=i64),
            np.array([[s.moving_start, s.moving_end] for s in self.spans], dtype=i64),
            self.span_target,
            self._span_drum(),
            np.array(self.span_capacity, dtype=i64),
            par,
            self.n_body,
            np.array([kind[b.kind] for b in self.bodies], dtype=i64),
            np.array(body_x, dtype=i64),
            np.array(body_th, dtype=i64),
            np.array(body_tq, dtype=i64),
            int(self.cfg.output.fields == "full"),
            self.drive.data,
            self._hoist_data(),
            self.inputs.loads(),
            self._motions(),
            self.traction_data(),
            self.bearing_data(),
        )

    @property
    def span_target(self) -> np.ndarray:
        """Each span's target element length h_t (m) if it gains or loses elements (a
        drum's span with ``mesh.drum_elements = "vary"``: its initial element length),
        else 0 (docs/theory.md 3.7)."""
        h_t = np.zeros(len(self.span_cfgs))
        if self.cfg.mesh.drum_elements == "vary":
            for _, k, _ in self.drums:
                h_t[k] = self.span_cfgs[k].length / self.counts0[k]
        return h_t

    def _span_drum(self) -> np.ndarray:
        """Where each span's drum is: 0 at its start, 1 at its end, -1 none."""
        out = -np.ones(len(self.span_cfgs), dtype=np.int64)
        for _, k, end in self.drums:
            out[k] = end
        return out

    @property
    def span_capacity(self) -> list[int]:
        """The most elements each span can have in a run: its initial count, or for a
        span that gains elements the count at its drum's whole stored length paid out
        (the width of its remesh events' lengths, NaN past the count of the event)."""
        cap = list(self.counts0)
        for b, k, _ in self.drums:
            cap[k] = span_capacity(self.cfg, self.span_cfgs[k], b.stored_length)
        return cap

    def recount(self, k: int, q: np.ndarray, v: np.ndarray, a: np.ndarray, step: int):
        """Give span ``k`` (a drum's) one element more or one less at its drum
        (docs/theory.md 3.7): its drum-side element, longer than ``SPLIT h_t``, splits into
        one of h_t and the rest; shorter than ``MERGE h_t``, it merges with its neighbour.
        Every other node stays where it is, with its values; the new node's come from the
        element's linear fields; a uniform velocity keeps the momentum exact
        (``cable_kernels.transfer_span``). The nodes, DOFs, pattern and kernel arrays are
        then rebuilt (:meth:`_build_mesh`), every other span's state and reference
        coordinates kept. Called by the time loop (``Integrator._recount``).

        Returns the new (q, v, a) and the event row (``cable_kernels.EVENT_WIDTH``).
        """
        span, old_mesh = self.spans[k], self._mesh
        N = len(span.elems)
        nodes = span.nodes
        args = (self.node_dof[nodes], self.node_u[nodes], self.node_s[nodes], self.node_s0[nodes])
        u, du, S, _ = kernels.node_fields(*args, q, v)
        ua = kernels.node_fields(*args, a, a)[0]
        h = S[1:] - S[:-1]
        h_t = self.span_target[k]
        at_end = self._span_drum()[k] == 1
        # the drum-side element and its inner node, S_new in the span's own order
        h_d = h[-1] if at_end else h[0]
        if h_d > cable_kernels.SPLIT * h_t:  # split: the inner part h_t long
            cut = S[-2] + h_t if at_end else S[1] - h_t
            S_new = np.insert(S, N if at_end else 1, cut)
        else:  # merge with the neighbour: drop the inner node
            S_new = np.delete(S, N - 1 if at_end else 1)
        N_new = len(S_new) - 1
        if N_new > self.span_capacity[k]:
            raise RuntimeError(
                f"span {span.name!r} would have {N_new} elements, more than the "
                f"{self.span_capacity[k]} its records hold: set mesh.drum_elements = 'fixed'"
            )
        mu, paper = self.mu, self.mass_scheme == "paper"
        Si, un, vn, an, P0, P1, dv = cable_kernels.transfer_span(
            S, u, du, ua, h, 0, 0, N, S_new, mu, paper
        )
        row = np.array([step, k, h[0], h[N // 2], h[-1], h_t, P0, P1, dv, N, N_new], dtype=float)
        self._recounted[(int(step), int(k))] = (h.copy(), np.diff(S_new))
        old_spans, old_s0, n_body = self.spans, self.node_s0, self.n_body
        f_body = self.f_const[:n_body].copy()
        counts = [len(s.elems) for s in old_spans]
        counts[k] = N_new
        self._build_mesh(counts)
        # the holding torques of a static start are in the body forces: kept
        self.f_const[:n_body] = f_body
        q1, v1, a1 = np.zeros(self.ndof), np.zeros(self.ndof), np.zeros(self.ndof)
        for x1, x in ((q1, q), (v1, v), (a1, a)):
            x1[:n_body] = x[:n_body]
        for j, (o, n) in enumerate(zip(old_spans, self.spans, strict=True)):
            if j == k:
                self.node_s0[n.nodes[1:-1]] = Si
                q1[n.dofs], v1[n.dofs], a1[n.dofs] = un, vn, an
            else:
                self.node_s0[n.nodes[1:-1]] = old_s0[o.nodes[1:-1]]
                q1[n.dofs], v1[n.dofs], a1[n.dofs] = q[o.dofs], v[o.dofs], a[o.dofs]
        # the kernels' arrays: the new mesh's, with the old state of the drive, the
        # hoist (holding gains), the tables and the bearings; the prescribed speeds on the
        # new pattern, with their last reactions
        motion = self._motions()
        motion.reaction[:] = old_mesh.motion.reaction
        motion.row0[:] = old_mesh.motion.row0
        new = self.mesh_arrays()._replace(
            drive=old_mesh.drive,
            hoist=old_mesh.hoist,
            history=old_mesh.history,
            bearing=old_mesh.bearing,
            motion=motion,
        )
        self._mesh = self.data = new
        if self.drive.on and self.drive.sampled:  # M^-1 b on the new DOFs
            self.drive.data = self.drive.data._replace(accel=np.zeros(self.ndof))
            self._mesh = self.data = new._replace(drive=self.drive.data)
            self.drive.set_mass(self.mass_matrix(q1))
            g = self._mesh.hoist  # M^-1 b is now the one of the rope stored at q1
            for d in range(len(g.drum_jref)):
                g.drum_jref[d] = g.drum_rope[d] * hoist._stored(self._mesh, d, q1)
        return q1, v1, a1, row

    def _hoist_data(self) -> hoist.HoistData:
        """Weight along the spans (issue 26) and the drums, for :mod:`fem.hoist`.

        A span's axis is inclined by its ``angle`` (gravity in -y); ``w_net = (mu - rho_w
        A f) g`` as in the planar model (f: the submerged fraction, smeared along the
        span). Heights come from the bodies' placement through the spans (fem.placement):
        any constant would close the audit, these make the potential that of the rig.
        """
        import math

        from fem.placement import place_bodies

        env, c = self.cfg.environment, self.cfg.cable
        weight = self.cfg.system.kind == "custom" and env.gravity != 0.0
        pos = place_bodies(self.span_cfgs)[0] if weight else {}
        load = np.zeros(len(self.spans))
        wy0 = np.zeros(len(self.spans))
        for k, s in enumerate(self.span_cfgs):
            sa = math.sin(s.angle)
            if not weight or abs(sa) <= 1e-12:  # horizontal: no weight along the axis
                continue
            w_net = (self.mu - env.water_density * c.area * s.submerged) * env.gravity
            load[k] = -w_net * sa
            wy0[k] = w_net * pos[s.start][1]
        self.span_load = load
        i64 = np.int64
        drums = self.drums
        held = self._held()
        return hoist.HoistData(
            load,
            wy0,
            int(np.any(load != 0.0)),
            np.array([d[1] for d in drums], dtype=i64),
            np.array([d[2] for d in drums], dtype=i64),
            np.array([d[0].stored_length for d in drums]),
            np.array([self.span_cfgs[d[1]].length for d in drums]),
            np.array([self._drum_min(b, k) for b, k, _ in drums]),
            np.array([self.body_dof[b.name]["theta"] for b, _, _ in drums], dtype=i64),
            np.array([self.mu * b.radius**2 for b, _, _ in drums]),
            np.array([self._drum_dfree(b, k, end) for b, k, end in drums]),
            np.array(
                [int(self.body_dof[b.name]["theta"] == self.drive.input_dof) for b, _, _ in drums],
                dtype=i64,
            ),
            np.array([self.mu * b.radius**2 * b.stored_length for b, _, _ in drums]),
            np.array(held, dtype=i64),
            np.zeros(len(held)),  # set by static_state
        )

    def _drum_dfree(self, b, k: int, end: int) -> float:
        """d(free length)/d theta of drum ``b`` on span ``k`` (m/rad): its tangent point
        moves the span's end by ``S_T = S_T0 - wrap r theta``."""
        sp = self.span_cfgs[k]
        return -sp.end_wrap * b.radius if end else sp.start_wrap * b.radius

    def _drum_min(self, b, k: int) -> float:
        """Where the run stops winding drum ``b``'s span ``k`` in (fem.hoist.out_of_rope)."""
        sp = self.span_cfgs[k]
        h0 = sp.length / self.counts0[k]
        return min_length(self.cfg, sp, b) - MIN_LENGTH_SLACK * h0

    @property
    def drums(self) -> list[tuple]:
        """(body, span index, 0 at the span's start / 1 at its end) of every drum."""
        out = []
        for b in self.bodies:
            if b.kind == "pulley" and b.stored_length > 0.0:
                k = drum_span(self.span_cfgs, b.name)
                out.append((b, k, int(self.span_cfgs[k].end == b.name)))
        return out

    def _neighbour_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """CSC positions of (d, d + 1) and (d + 1, d) for every DOF d (-1: not stored)."""
        n = self.ndof
        up, low = -np.ones(n, dtype=np.int64), -np.ones(n, dtype=np.int64)
        for j in range(n):
            for p in range(self._indptr[j], self._indptr[j + 1]):
                i = int(self._indices[p])
                if i == j - 1:
                    up[i] = p  # row d = j - 1, column d + 1
                elif i == j + 1:
                    low[j] = p  # row d + 1, column d = j
        return up, low

    def _record_layout(self) -> Layout:
        """The channels :func:`fem.cable_kernels.record` writes, in its order."""
        fields: list[Field] = []
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if b.kind == "mass":
                fields += [
                    Field(f"{b.name}/position", "m", "displacement from start"),
                    Field(f"{b.name}/velocity", "m/s", "velocity"),
                    Field(f"{b.name}/acceleration", "m/s^2", "acceleration"),
                ]
            elif b.kind == "pulley":
                fields += [
                    Field(f"{b.name}/angle", "rad", "wheel rotation"),
                    Field(f"{b.name}/rate", "rad/s", "wheel angular speed"),
                ]
                if bd["theta"] in self.torque:
                    fields.append(Field(f"{b.name}/torque", "N m", "applied torque"))
                if "x" in bd:
                    fields.append(
                        Field(f"{b.name}/carriage", "m", "carriage displacement, outward +")
                    )
        full = self.cfg.output.fields == "full"
        for s, N in zip(self.spans, self.span_capacity, strict=True):
            fields += span_fields(s.name, N, full)
            fields += [
                Field(f"spans/{s.name}/length", "m", "span length in space"),
                Field(f"spans/{s.name}/momentum", "kg m/s", "axial momentum of the span"),
            ]
            if full:
                fields.append(
                    Field(
                        f"spans/{s.name}/element_length", "m", "reference length of each element", N
                    )
                )
        for b, _, _ in self.drums:
            fields += [
                Field(f"{b.name}/stored_length", "m", "rope stored on the drum"),
                Field(f"{b.name}/free_length", "m", "reference length of the drum's span"),
                Field(f"{b.name}/tension", "N", "tension at the drum's tangent point"),
                Field(
                    f"{b.name}/energy_flux",
                    "W",
                    "energy carried through the tangent point by the rope wound on or paid off",
                ),
                Field(f"{b.name}/paid_out", "m", "rope paid out since t = 0"),
                Field(f"{b.name}/elements", "1", "elements of the drum's span", dtype="i8"),
            ]
        fields += [
            Field("conservation/cable_length", "m", "total reference cable length"),
            Field("conservation/cable_mass", "kg", "total cable mass"),
        ]
        if self.traction_on:  # fem.traction.record's channels, in its order
            w = self.friction_wheel[0]
            fields += [
                Field(f"{w}/traction/slip_velocity", "m/s", "material speed minus rim speed"),
                Field(f"{w}/traction/contact_force", "N", "friction force on the arc's cable"),
                Field(f"{w}/traction/friction_power", "W", "F times the slip velocity"),
                Field(f"{w}/traction/sliding", "1", "1 if the last step slid (gross slip)"),
                Field(f"{w}/traction/slip_arc", "rad", "wrap if sliding, else ln(T1'/T2')/mu"),
                Field(f"{w}/traction/tension_ratio", "1", "(T1 - m v^2) / (T2 - m v^2)"),
            ]
            if self.arc_dofs:  # fem.traction.arc_record's per-element and per-node fields
                n = self.n_arc
                fields += [
                    Field(
                        f"{w}/traction/arc_tension", "N", "tension of each arc element", n,
                        dim="element",
                    ),
                    Field(
                        f"{w}/traction/arc_sliding", "1", "1 where an arc node slid", n + 1,
                        dim="node",
                    ),
                ]  # fmt: skip
        for b in self.bearings:  # fem.bearing.record's channels, in its order
            fields += [
                Field(f"{b.name}/bearing/torque", "N m", "resisting torque (+: against +rate)"),
                Field(f"{b.name}/bearing/turning", "1", "1 if the wheel turned in the last step"),
            ]
        return Layout(fields + self.drive.fields() + self.inputs.fields())

    # -- kinematics --------------------------------------------------------------------
    def fields(self, q: np.ndarray, v: np.ndarray):
        """Nodal (u, du, S, dS) and element (h, dh, delta, ddelta) arrays."""
        u, du, S, dS = kernels.node_fields(
            self.node_dof, self.node_u, self.node_s, self.node_s0, q, v
        )
        return (u, du, S, dS), kernels.element_state(self.elem, u, du, S, dS)

    def element_lengths(self, q: np.ndarray) -> np.ndarray:
        """Reference (material) length of every element, m."""
        _, (h, _, _, _) = self.fields(q, np.zeros_like(q))
        return h

    def _check_lengths(self, h: np.ndarray) -> None:
        if h.min() <= 0.0:
            e = int(np.argmin(h))
            span = next((s.name for s in self.spans if e in s.elems), "the wheel's arc")
            raise ValueError(
                f"span {span!r}: element {e} reached reference length "
                f"{h[e]:.3g} m <= 0 (more cable hauled in than the span holds)"
            )

    def domain_error(self, q: np.ndarray) -> str:
        """Why ``q`` is outside the model's domain (the loop's DOMAIN status)."""
        _, (h, _, _, _) = self.fields(q, np.zeros_like(q))
        for b, k, _ in self.drums:
            span = self.spans[k]
            free = float(h[span.elems].sum())
            stored = b.stored_length - (free - self.span_cfgs[k].length)
            if stored < 0.0:
                return (
                    f"drum {b.name!r} paid out more rope than it stores (stored_length = "
                    f"{b.stored_length:g} m at t = 0; span {span.name!r} is {free:.6g} m long)"
                )
            if free < self._drum_min(b, k):
                lmin = min_length(self.cfg, self.span_cfgs[k], b)
                return (
                    f"drum {b.name!r} wound span {span.name!r} in to {free:.6g} m, below its "
                    f"minimum length {lmin:.6g} m (bodies[].min_length; 0: two of its initial "
                    "elements)"
                )
        try:
            self._check_lengths(self.element_lengths(q))
        except ValueError as exc:
            return str(exc)
        return "an element length became zero or negative"

    # -- the Model protocol --------------------------------------------------------------
    @property
    def force_floor(self) -> np.ndarray:
        """Newton's force floor: :func:`fem.model.pretension_floor`."""
        return pretension_floor(self.ndof, self.n_body, self.T0)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The state at t = 0 (``self.initial``): undeformed (uniform pretension) or, for
        "static", the equilibrium under the weights and the bodies' forces
        (:meth:`static_state`); the cable at rest, bodies at their initial velocity.

        A body started with a velocity while the cable is at rest is a velocity step at
        its end of the span (the wave-transit problem of docs/verification.md).  Also
        resets the drive's controller to its state at t = 0.
        """
        q = np.zeros(self.ndof)
        if self.initial == "static":
            if self._static is None:
                self._static = self.static_state()
            q = self._static.copy()
        v = np.zeros(self.ndof)
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if b.initial_velocity:
                v[bd["theta" if b.kind == "pulley" else "x"]] = b.initial_velocity
        self.inputs.initial_velocity(v)  # a prescribed speed starts on its law
        if self.traction_on:  # the arc's material starts with the rim, unslipped (g' = 0)
            name = self.friction_wheel[0]
            r = next(b.radius for b in self.bodies if b.name == name)
            for dof in self.arc_dofs:
                v[dof] = r * v[self.body_dof[name]["theta"]]
            self._mesh.traction.state[:] = 0.0
            self._mesh.traction.node_state[:] = 0.0
        b = self._mesh.bearing  # a wheel started turning turns (held at rest)
        b.state[:] = 0.0
        for j in range(len(b.dof)):
            b.state[j, bearing.S_SET] = b.state[j, bearing.S_SET_C] = np.sign(v[b.dof[j]])
        self.drive.reset(v)  # a run starts here: the controller's state at t = 0
        return q, v

    def static_state(self) -> np.ndarray:
        """The static equilibrium at t = 0 (:meth:`_static_solve`), solved without the
        speed laws: a pulley on a speed or length law is held as a driven pulley is, so
        that its holding torque is the same whether the law came with the config or from
        :meth:`studies.simulation.Simulation.prescribe` (the planar model's statics do the
        same)."""
        with_motions = self.data
        # and without the bearings: a held angle's row of K is zero (fem.bearing)
        self._mesh = self.data = self.data._replace(
            motion=Inputs.empty_motions(), bearing=self.bearing_data(empty=True)
        )
        try:
            return self._static_solve()
        finally:
            self._mesh = self.data = with_motions

    def _static_solve(self) -> np.ndarray:
        """The static equilibrium at t = 0, cable at rest (issue 26), by Newton on K.

        The driven pulleys (``torque = "feedforward"``) are held, as a drive holds its load
        before it starts: the torque that holds each becomes a constant torque on it from
        t = 0 on (added to the body's constant forces, :attr:`holding_torque` in N m), so
        the run starts at rest; the feed-forward of [load] then adds the inverse dynamics
        of the motion. Every other DOF is free. The axial model is linear in q but for the
        lengths of the end elements at a wheel, which the held rotations keep: Newton
        converges in one or two corrections.

        Raises
        ------
        ValueError
            If the free DOFs have no equilibrium (a rigid mode that the loads drive: an
            undriven wheel between unequal weights).
        """
        import scipy.sparse.linalg as spla

        held = self._held()
        # the lumped friction wheel's slip is held too: the arc starts unslipped, sticking
        slip = [self.slip_dof] if self.slip_dof >= 0 else []
        free = np.setdiff1d(np.arange(self.ndof), held + slip)
        q, v = np.zeros(self.ndof), np.zeros(self.ndof)
        scale = max(self.T0, 1.0)
        for _ in range(20):
            f_int, f_ext, _, K, _, _ = self._evaluate(0.0, q, v)
            r = f_int - f_ext
            if np.max(np.abs(r[free]), initial=0.0) <= 1e-11 * max(scale, np.abs(f_ext).max()):
                break
            Kf = self._csc(K)[free][:, free].tocsc()
            try:
                dq = spla.splu(Kf).solve(-r[free])
            except RuntimeError:
                dq = np.full(len(free), np.nan)
            if not np.all(np.isfinite(dq)):
                raise ValueError(
                    "solver.initial = 'static': the system has no static equilibrium at t = 0 "
                    "(a free rigid motion under its weights: drive the wheel, torque = "
                    "'feedforward', to hold it, or start with solver.initial = 'unloaded')"
                )
            q[free] += dq
        else:
            raise ValueError("solver.initial = 'static': Newton did not converge in 20 steps")
        for b in self.bodies:
            th = self.body_dof[b.name].get("theta")
            if th in held:
                self.f_const[th] += r[th]
                self.holding_torque[b.name] = float(r[th])
                # the weight of the rope a wheel winds on leaves its load: the holding
                # torque follows it, -+ r^2 times the axial load per length of each span
                # that starts (ends) at the wheel, whatever the wraps (docs/theory.md, 3.7)
                loads = [
                    self.span_load[k] * (1.0 if s.start == b.name else -1.0)
                    for k, s in enumerate(self.span_cfgs)
                    if b.name in (s.start, s.end)
                ]
                gain = -(b.radius**2) * float(sum(loads))
                self._mesh.hoist.hold_gain[held.index(th)] = gain
        return q

    def _held(self) -> list[int]:
        """The rotation DOFs of the driven pulleys: held in the static start."""
        return [
            self.body_dof[b.name]["theta"]
            for b in self.bodies
            if b.kind == "pulley" and b.torque == "feedforward"
        ]

    def applied_torque(self, t: float) -> np.ndarray:
        """Torque on each DOF at t (N m): nonzero on the driven pulleys."""
        T = np.zeros(self.ndof)
        for k, dof in enumerate(self.torque):
            T[dof] = cable_kernels._torque(self._mesh, k, float(t))
        return T

    def _evaluate(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray | None = None):
        """The loop's ``evaluate`` kernel with matrices: (f_int, f_ext, Ma, K, C, M)."""
        n, nnz = self.ndof, self.nnz
        f_int, f_ext, Ma = np.zeros(n), np.zeros(n), np.zeros(n)
        K, C, M = np.zeros(nnz), np.zeros(nnz), np.zeros(nnz)
        a = np.zeros(n) if a is None else np.ascontiguousarray(a, dtype=float)
        q, v = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float)
        if cable_kernels.evaluate(self._mesh, float(t), q, v, a, f_int, f_ext, Ma, K, C, M, True):
            self._check_lengths(self.element_lengths(q))
        return f_int, f_ext, Ma, K, C, M

    def evaluate_data(self, t: float, q: np.ndarray, v: np.ndarray):
        """(f_int, f_ext, K_data, C_data) on :attr:`pattern`."""
        f_int, f_ext, _, K, C, _ = self._evaluate(t, q, v)
        return f_int, f_ext, K, C

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        f_int, f_ext, K, C = self.evaluate_data(t, q, v)
        return Evaluation(f_int, f_ext, self._csc(K), self._csc(C))

    def mass_data(self, q: np.ndarray) -> np.ndarray:
        """M's data array on :attr:`pattern` at q."""
        return self._evaluate(0.0, q, np.zeros(self.ndof))[5]

    def mass_matrix(self, q: np.ndarray) -> sp.csc_matrix:
        return self._csc(self.mass_data(q))

    # -- remeshing -------------------------------------------------------------------------
    def after_step(self, state):
        """Remesh every span whose wheel-side element left the band (the loop's
        ``after_step`` kernel, on copies of the state's arrays).

        Returns None if no span did, else ``(q, v, a, events)``: displacement, velocity
        and acceleration transferred to the new meshes, and the :class:`RemeshEvent` s.
        The acceleration is transferred too (not recomputed from equilibrium): a fresh
        consistent acceleration would put the interpolation error of the stiff element
        modes, times (omega dt)^2, into the next step.
        """
        q, v, a = (np.array(x, dtype=float) for x in (state.q, state.v, state.a))
        rows = np.zeros((self.events_per_step, self.event_width))
        n_ev = cable_kernels.after_step(
            self._mesh, float(state.t), q, v, a, rows, 0, int(state.step), np.zeros(2, np.int64)
        )
        if n_ev == 0:
            return None
        return q, v, a, [self.remesh_event(r)[1] for r in rows[:n_ev]]

    def remesh_event(self, row: np.ndarray) -> tuple[int, RemeshEvent]:
        """(step, event) of one event row of the ``after_step`` kernel.

        Between remeshes only a span's end elements change length (its interior nodes
        are material points), so the lengths before are the end elements' and, between
        them, the uniform length of the last remesh.  A drum's span that gains or loses
        elements has :attr:`span_capacity` lengths per event, NaN past its count.
        """
        step, si, h0, hm, h1, hn, P0, P1, dv, n_before, n_after = row
        name = self.span_cfgs[int(si)].name  # not self.spans: a recount may be under way
        N, N_new = int(n_before), int(n_after)
        cap = self.span_capacity[int(si)]
        before, after = np.full(cap, np.nan), np.full(cap, np.nan)
        exact = self._recounted.pop((int(step), int(si)), None)
        if exact is not None:  # a recount: its lengths, kept by recount()
            before[:N], after[:N_new] = exact
        else:
            before[:N] = hm
            before[0], before[N - 1] = h0, h1
            after[:N_new] = hn
        return int(step), RemeshEvent(name, before, after, dv, P0, P1)

    # -- energy audit and output ---------------------------------------------------------
    def audit(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[dict, dict]:
        """Stored energies (J) and the power of each source (W, positive into the system).

        ``flux`` is the energy carried by material that moves between spans over a
        pulley: strain energy and the change of the lumped masses (docs/theory.md, 3.6).
        """
        e, p = np.empty(len(self.energy_names)), np.empty(len(self.power_names))
        cable_kernels.audit_terms(self._mesh, t, q, v, e, p)
        return dict(zip(self.energy_names, e.tolist(), strict=True)), dict(
            zip(self.power_names, p.tolist(), strict=True)
        )

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        return self.audit(0.0, q, v)[0]

    def powers(self, t: float, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        return self.audit(t, q, v)[1]

    def channels(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, Channel]:
        """Named outputs at one instant (layout: docs/hdf5.md), from the ``record`` kernel."""
        row = np.zeros(self.record_width)
        cable_kernels.record(
            self._mesh, float(t), *(np.asarray(x, dtype=float) for x in (q, v, a)), row
        )
        return self.layout.channels(row)

    # -- the time loop's protocol -----------------------------------------------------------
    kernels = (
        cable_kernels.evaluate,
        cable_kernels.audit,
        cable_kernels.after_step,
        cable_kernels.record,
    )
    event_width = cable_kernels.EVENT_WIDTH

    @property
    def events_per_step(self) -> int:  # at most one remesh per span and step
        return len(self.spans)

    # -- analysis ------------------------------------------------------------------------------
    def natural_frequencies(self, q: np.ndarray | None = None, k: int = 4) -> np.ndarray:
        """Lowest ``k`` nonzero undamped natural frequencies (Hz) about state q."""
        import scipy.linalg as sla
        import scipy.sparse.linalg as spla

        q = np.zeros(self.ndof) if q is None else q
        ev = self.evaluate(0.0, q, np.zeros(self.ndof))
        M = self.mass_matrix(q)
        if self.ndof <= k + 8:
            lam = sla.eigh(ev.K.toarray(), M.toarray(), eigvals_only=True)
        else:
            # shift-invert near zero: accurate for the low modes whatever the mesh (a dense
            # solver resolves them only to eps * lambda_max / lambda, 1e-7 at 64 el/span)
            lam = spla.eigsh(ev.K, k=k + 3, M=M, sigma=-1.0, which="LM", return_eigenvectors=False)
        lam = np.sort(lam)
        lam = lam[lam > 1e-3]  # drop rigid modes (free loop rotation): omega < 0.03 rad/s
        return np.sqrt(lam[:k]) / (2 * np.pi)
