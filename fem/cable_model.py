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

import numpy as np
import scipy.sparse as sp

from fem import cable_loop, kernels
from fem.config import Config
from fem.loading import FeedForwardTorque, SpeedProfile, quadratic_drag
from fem.model import Channel, Evaluation, span_channels
from fem.topology import elements_of, system_of

__all__ = ["CableModel", "RemeshEvent", "MASS_WEIGHTS"]

# the energy audit's columns (fem.cable_loop.audit_terms fills them in this order)
ENERGY_NAMES = ("kinetic", "strain", "spring")
WORK_NAMES = ("torque", "applied_force", "body_damping", "drag", "cable_damping", "flux", "remesh")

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

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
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
        by_name = {b.name: b for b in bodies}

        n_nodes = sum(elements_of(s, cfg) + 1 for s in spans)
        node_dof = -np.ones((n_nodes, 2), dtype=np.int64)
        node_u = np.zeros((n_nodes, 2))
        node_s = np.zeros((n_nodes, 2))
        node_s0 = np.zeros(n_nodes)
        elem = []
        self.spans: list[_SpanMesh] = []
        nid = 0
        for s in spans:
            N = elements_of(s, cfg)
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
                if "x" in bd:
                    node_dof[node, 0], node_u[node, 0] = bd["x"], float(sign)
                if b.kind == "pulley":
                    node_dof[node, 1] = bd["theta"]
                    node_u[node, 1] = wrap * b.radius
                    node_s[node, 1] = -wrap * b.radius
                moving.append(b.kind == "pulley")
            first = len(elem)
            elem += [(nodes[k], nodes[k + 1]) for k in range(N)]
            self.spans.append(
                _SpanMesh(s.name, nodes, np.arange(first, first + N), dofs, moving[0], moving[1])
            )
            nid += N + 1
        self.dof_names = tuple(names)
        self.ndof = len(names)
        self.node_dof, self.node_u, self.node_s, self.node_s0 = node_dof, node_u, node_s, node_s0
        self.elem = np.array(elem, dtype=np.int64)
        self.n_elem = len(self.elem)
        self._build_pattern()
        self._body_arrays()
        self.torque = self._torque_law()
        self._mesh = self.mesh_arrays()

    # -- set-up ----------------------------------------------------------------------
    def _build_pattern(self) -> None:
        """CSC pattern shared by M, K and C, and the element -> data scatter map."""
        n = self.ndof
        d = np.concatenate(
            [self.node_dof[self.elem[:, 0]], self.node_dof[self.elem[:, 1]]], axis=1
        )  # (n_elem, 4)
        rows = np.repeat(d, 4, axis=1)
        cols = np.tile(d, (1, 4))
        valid = (rows >= 0) & (cols >= 0)
        keys = np.where(valid, cols * n + rows, -1)
        diag = np.arange(n) * (n + 1)
        ukeys = np.unique(np.concatenate([keys[valid], diag]))
        indices = (ukeys % n).astype(np.int32)
        counts = np.bincount(ukeys // n, minlength=n)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.scatter = np.where(valid, np.searchsorted(ukeys, np.where(valid, keys, 0)), -1)
        self.scatter = np.ascontiguousarray(self.scatter, dtype=np.int64)
        self.diag_pos = np.searchsorted(ukeys, diag)
        self.nnz = len(ukeys)
        probe = sp.csc_matrix((np.zeros(self.nnz), indices, indptr), shape=(n, n))
        self._indices, self._indptr = probe.indices, probe.indptr
        self.pattern = (self._indptr, self._indices)
        self._h_cache: tuple = (None, None)

    def _csc(self, data: np.ndarray) -> sp.csc_matrix:
        A = sp.csc_matrix((data, self._indices, self._indptr), shape=(self.ndof, self.ndof))
        # share the index arrays so HHT combines M, C, K by their data arrays
        A.indices, A.indptr = self._indices, self._indptr
        return A

    def _body_arrays(self) -> None:
        n = self.ndof
        self.m_diag = np.zeros(n)
        self.k_diag = np.zeros(n)
        self.c_diag = np.zeros(n)
        self.f_const = np.zeros(n)
        self.drag = np.zeros(n)
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if "x" in bd:
                i = bd["x"]
                self.m_diag[i] = b.mass
                self.k_diag[i] = b.stiffness
                self.c_diag[i] = b.damping
                self.f_const[i] = b.force
                self.drag[i] = b.drag_coefficient
            if "theta" in bd:
                self.m_diag[bd["theta"]] = b.inertia
        self.drag_dofs = np.flatnonzero(self.drag)

    def _torque_law(self) -> dict[int, FeedForwardTorque]:
        """Feed-forward torque for each driven pulley (rigid-loop inverse dynamics)."""
        driven = [b for b in self.bodies if b.kind == "pulley" and b.torque == "feedforward"]
        if not driven:
            return {}
        ld = self.cfg.load
        profile = SpeedProfile(speed=ld.speed, ramp_time=ld.ramp_time, hold_time=ld.hold_time)
        m_eff = (
            sum(b.mass for b in self.bodies if b.kind == "mass")
            + self.mu * sum(s.length for s in self.span_cfgs)
            + sum(b.inertia / b.radius**2 for b in self.bodies if b.kind == "pulley")
        )
        drag = sum(b.drag_coefficient for b in self.bodies)
        return {
            self.body_dof[b.name]["theta"]: FeedForwardTorque(
                profile=profile, radius=b.radius, effective_mass=m_eff, drag_coefficient=drag
            )
            for b in driven
        }

    def mesh_arrays(self) -> cable_loop.Mesh:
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
        first_interior = min((int(s.dofs[0]) for s in self.spans), default=self.ndof)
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
        span_d0 = np.array([s.dofs[0] for s in self.spans], dtype=i64)
        span_N = np.array([len(s.elems) for s in self.spans], dtype=i64)
        try:
            split = cable_loop.bordered_split(self._indptr, self._indices, first_interior)
            self.compiled_ok = True
        except ValueError:  # a pattern the compiled solver does not handle: Python only
            split = (np.zeros(0, i64),) * 8
            self.compiled_ok = False
        chains = cable_loop.chain_map(split[3], split[4], first_interior, span_d0, span_N)
        return cable_loop.Mesh(
            self.elem,
            self.node_dof,
            self.node_u,
            self.node_s,
            self.node_s0,
            self.scatter,
            self.diag_pos.astype(i64),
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
            span_d0,
            span_N,
            np.array([[s.moving_start, s.moving_end] for s in self.spans], dtype=i64),
            par,
            first_interior,
            *split,
            chains,
        )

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
            span = next(s.name for s in self.spans if e in s.elems)
            raise ValueError(
                f"span {span!r}: element {e} reached reference length "
                f"{h[e]:.3g} m <= 0 (more cable hauled in than the span holds)"
            )

    # -- the Model protocol --------------------------------------------------------------
    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Undeformed (uniform pretension), cable at rest, bodies at their initial velocity.

        A body started with a velocity while the cable is at rest is a velocity step at
        its end of the span (the wave-transit problem of docs/verification.md).
        """
        v = np.zeros(self.ndof)
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if b.initial_velocity:
                v[bd["theta" if b.kind == "pulley" else "x"]] = b.initial_velocity
        return np.zeros(self.ndof), v

    def applied_torque(self, t: float) -> np.ndarray:
        T = np.zeros(self.ndof)
        for dof, law in self.torque.items():
            T[dof] = law(t)
        return T

    def evaluate_data(self, t: float, q: np.ndarray, v: np.ndarray):
        """(f_int, f_ext, K_data, C_data) on :attr:`pattern` (the HHT fast path)."""
        _, (h, dh, d, dd) = self.fields(q, v)
        self._check_lengths(h)
        self._h_cache = (q, h)
        f_int = np.zeros(self.ndof)
        K = np.zeros(self.nnz)
        C = np.zeros(self.nnz)
        N = np.empty(self.n_elem)
        kernels.assemble_cable(
            self.elem,
            self.node_dof,
            self.node_u,
            self.scatter,
            h,
            dh,
            d,
            dd,
            self.EA,
            self.etaA,
            self.T0,
            self.slack,
            f_int,
            K,
            C,
            N,
        )
        f_int += self.k_diag * q + self.c_diag * v
        K[self.diag_pos] += self.k_diag
        C[self.diag_pos] += self.c_diag
        f_ext = self.f_const + self.applied_torque(t)
        for i in self.drag_dofs:
            f, df = quadratic_drag(self.drag[i], v[i])
            f_ext[i] -= f
            C[self.diag_pos[i]] += df
        return f_int, f_ext, K, C

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        f_int, f_ext, K, C = self.evaluate_data(t, q, v)
        return Evaluation(f_int, f_ext, self._csc(K), self._csc(C))

    def _mass_data(self, h: np.ndarray) -> np.ndarray:
        w, o = MASS_WEIGHTS[self.mass_scheme]
        M = np.zeros(self.nnz)
        kernels.assemble_mass(
            self.elem, self.node_dof, self.node_u, self.scatter, h, self.mu, w, o, M
        )
        M[self.diag_pos] += self.m_diag
        if self.mass_scheme == "paper":
            for s in self.spans:
                M[self.diag_pos[s.dofs]] += self.mu * h[s.elems].sum() / len(s.dofs)
        return M

    def mass_data(self, q: np.ndarray) -> np.ndarray:
        """M's data array on :attr:`pattern` (reuses h from the last evaluate at this q)."""
        cq, h = self._h_cache
        if cq is not q:
            h = self.element_lengths(q)
        return self._mass_data(h)

    def mass_matrix(self, q: np.ndarray) -> sp.csc_matrix:
        return self._csc(self._mass_data(self.element_lengths(q)))

    # -- remeshing -------------------------------------------------------------------------
    def _span_momentum(
        self, s: _SpanMesh, h: np.ndarray, du: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """Axial momentum of a span (kg m/s) and the momentum weight of its interior nodes."""
        return cable_loop.span_momentum(
            h,
            du,
            int(s.elems[0]),
            int(s.nodes[0]),
            len(s.elems),
            self.mu,
            self.mass_scheme == "paper",
        )

    def _out_of_band(self, s: _SpanMesh, h: np.ndarray) -> bool:
        """Has the element at a moving end of span s left the remesh band?"""
        if not (s.moving_start or s.moving_end):
            return False
        lo, hi = self.band
        e0, e1 = s.elems[0], s.elems[-1]
        h_nom = h[e0 : e1 + 1].mean()  # a span's elements are contiguous
        ends = [h[e0]] * s.moving_start + [h[e1]] * s.moving_end
        return any(x < lo * h_nom or x > hi * h_nom for x in ends)

    def after_step(self, state):
        """Remesh every span whose wheel-side element left the band.

        Returns None if no span did, else ``(q, v, a, events)``: displacement, velocity
        and acceleration transferred to the new meshes, and the :class:`RemeshEvent` s.
        The acceleration is transferred too (not recomputed from equilibrium): a fresh
        consistent acceleration would put the interpolation error of the stiff element
        modes, times (omega dt)^2, into the next step.
        """
        cq, h = self._h_cache
        if cq is not state.q:  # not the state HHT converged on: recompute
            h = self.element_lengths(state.q)
        if not any(self._out_of_band(s, h) for s in self.spans):
            return None  # the common case: only the wheel-side lengths were looked at
        (u, du, S, _), (h, _, _, _) = self.fields(state.q, state.v)
        ua, _, _, _ = kernels.node_fields(
            self.node_dof, self.node_u, self.node_s, self.node_s0, state.a, state.a
        )
        events: list[RemeshEvent] = []
        q, v, a = state.q, state.v, state.a
        for s in self.spans:
            if not self._out_of_band(s, h):
                continue
            if not events:
                q, v, a = q.copy(), v.copy(), a.copy()
            N = len(s.elems)
            Si, un, vn, an, P0, P1, dv = cable_loop.remesh_span(
                S,
                u,
                du,
                ua,
                h,
                int(s.elems[0]),
                int(s.nodes[0]),
                N,
                self.mu,
                self.mass_scheme == "paper",
            )
            h_new = np.diff(np.concatenate([[S[s.nodes[0]]], Si, [S[s.nodes[-1]]]]))
            events.append(RemeshEvent(s.name, h[s.elems].copy(), h_new, dv, P0, P1))
            self.node_s0[s.nodes[1:-1]] = Si
            q[s.dofs], v[s.dofs], a[s.dofs] = un, vn, an
        return (q, v, a, events) if events else None

    # -- energy audit and output ---------------------------------------------------------
    def _tensions(self, h, dh, d, dd):
        eps = d / h
        deps = (dd - eps * dh) / h
        N_el = self.T0 + self.EA * eps
        N = N_el + self.etaA * deps
        if self.slack:
            taut = N > 0.0
            N, N_el = np.where(taut, N, 0.0), np.where(taut, N_el, 0.0)
        return eps, deps, N, N_el

    def audit(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[dict, dict]:
        """Stored energies (J) and the power of each source (W, positive into the system).

        ``flux`` is the energy carried by material that moves between spans over a
        pulley: strain energy and the change of the lumped masses (docs/theory.md, 3.6).
        """
        e, p = np.empty(cable_loop.N_ENERGY), np.empty(6)
        cable_loop.audit_terms(self._mesh, t, q, v, e, p)
        return dict(zip(ENERGY_NAMES, e.tolist(), strict=True)), dict(
            zip(WORK_NAMES[:6], p.tolist(), strict=True)
        )

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        return self.audit(0.0, q, v)[0]

    def powers(self, t: float, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        return self.audit(t, q, v)[1]

    def channels(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, Channel]:
        """Named outputs at one instant (layout: docs/hdf5.md)."""
        (u, du, S, _), (h, dh, d, dd) = self.fields(q, v)
        _, _, N, _ = self._tensions(h, dh, d, dd)
        out: dict[str, Channel] = {}
        T = self.applied_torque(t)
        for b in self.bodies:
            bd = self.body_dof[b.name]
            if b.kind == "mass":
                i = bd["x"]
                out[f"{b.name}/position"] = Channel(q[i], "m", "displacement from start")
                out[f"{b.name}/velocity"] = Channel(v[i], "m/s", "velocity")
                out[f"{b.name}/acceleration"] = Channel(a[i], "m/s^2", "acceleration")
            elif b.kind == "pulley":
                i = bd["theta"]
                out[f"{b.name}/angle"] = Channel(q[i], "rad", "wheel rotation")
                out[f"{b.name}/rate"] = Channel(v[i], "rad/s", "wheel angular speed")
                if i in self.torque:
                    out[f"{b.name}/torque"] = Channel(T[i], "N m", "applied torque")
                if "x" in bd:
                    out[f"{b.name}/carriage"] = Channel(
                        q[bd["x"]], "m", "carriage displacement, outward +"
                    )
        full = self.cfg.output.fields == "full"
        for s in self.spans:
            e, nd = s.elems, s.nodes
            P, _ = self._span_momentum(s, h, du)
            out |= span_channels(
                s.name, N[e], d[e], (N[e] <= 0.0) if self.slack else np.zeros(len(e), bool), full
            )
            out |= {
                f"spans/{s.name}/length": Channel(
                    S[nd[-1]] - S[nd[0]] + u[nd[-1]] - u[nd[0]], "m", "span length in space"
                ),
                f"spans/{s.name}/momentum": Channel(P, "kg m/s", "axial momentum of the span"),
            }
            if full:
                out[f"spans/{s.name}/element_length"] = Channel(
                    h[e], "m", "reference length of each element"
                )
        L = float(h.sum())
        out["conservation/cable_length"] = Channel(L, "m", "total reference cable length")
        out["conservation/cable_mass"] = Channel(self.mu * L, "kg", "total cable mass")
        return out

    # -- compiled run ---------------------------------------------------------------------
    work_names = WORK_NAMES
    energy_names = ENERGY_NAMES

    def set_reference(self, S0: np.ndarray) -> None:
        """Put the mesh in the state of ``S0`` (node reference coordinates, as recorded
        by :meth:`run_compiled` at an output time)."""
        self.node_s0[:] = S0

    def run_compiled(
        self,
        dt: float,
        t_end: float,
        alpha: float,
        tol: float = 1e-8,
        max_iterations: int = 20,
        every: int = 1,
        audit: bool = True,
    ) -> dict:
        """The whole run in compiled code (:func:`fem.cable_loop.run_loop`).

        Returns a dict with the output times ``t``, states ``q, v, a``, the interior
        nodes' reference coordinates ``S0`` at those times (the mesh moves), cumulative
        ``works`` and ``energies`` (columns :data:`WORK_NAMES`, :data:`ENERGY_NAMES`),
        ``events`` (RemeshEvent list) and ``iterations``.  The model's mesh is left as at
        the end of the run.  Raises ConvergenceError or ValueError as the Python loop does.
        """
        from solvers.hht import ConvergenceError

        if not self.compiled_ok:
            raise ValueError(
                "this topology's matrix is not bordered-tridiagonal: use solver.backend = 'python'"
            )
        n_steps = int(round(t_end / dt))
        q0, v0 = self.initial_state()
        max_events = n_steps * len(self.spans) + 1  # at most one remesh per span and step
        status, k, T, Q, V, A, S0, works, energies, its, ev, n_ev = cable_loop.run_loop(
            self._mesh, q0, v0, dt, n_steps, alpha, tol, max_iterations, every, audit, max_events
        )
        if status == 1:
            raise ConvergenceError(
                k * dt, float("nan"), max_iterations, tol, reason="compiled loop, no cutbacks"
            )
        if status == 2:
            raise ValueError(f"an element reached zero reference length at t = {k * dt:.6g} s")
        if status == 3:
            raise ValueError(
                f"iteration matrix not positive definite or not bordered-"
                f"tridiagonal at t = {k * dt:.6g} s"
            )
        events = []
        for row in ev[: min(n_ev, len(ev))]:
            step, si, h0, hm, h1, hn, P0, P1 = row
            s = self.spans[int(si)]
            N = len(s.elems)
            before = np.full(N, hm)
            before[0], before[-1] = h0, h1
            events.append((step * dt, RemeshEvent(s.name, before, np.full(N, hn), np.nan, P0, P1)))
        return {
            "t": T,
            "q": Q,
            "v": V,
            "a": A,
            "S0": S0,
            "works": works,
            "energies": energies,
            "events": events,
            "iterations": int(its),
            "event_overflow": n_ev > len(ev),
        }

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
