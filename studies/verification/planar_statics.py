"""Planar problems 1, 2, 3 and 5 (no time loop) and the rig's numbers of BRIEF section 6.

1. static sag and end tensions of a span between fixed points against Irvine's elastic
   catenary (:func:`catenary_sag`);
2. the force-extension slope of a sagging span against the exact catenary's and Ernst's
   equivalent modulus (:func:`ernst_slopes`);
3. the transverse modes of a taut string, n c / (2L) (:func:`taut_modes`);
5. Irvine's symmetric in-plane modes of a sagged span across lambda^2
   (:func:`irvine_modes`);
and the paper's rig: sag of the upper run, the lower run's float, the static reactions and
the upper span's first transverse mode (:func:`rig_numbers`).

The spans are custom configs built here (a span from an anchor to an anchor, or to a point
mass held where the exact catenary puts the far end); the exact solutions are
:mod:`studies.exact.planar`; docs/verification.md, planar section, derives what is compared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fem import config as config_mod
from fem.config import Config
from studies.exact import planar as ex
from studies.verification.common import PAPER

__all__ = [
    "span_config",
    "CatenaryResult",
    "catenary_sag",
    "ErnstResult",
    "ernst_slopes",
    "TautResult",
    "taut_modes",
    "IrvineResult",
    "irvine_modes",
    "RigResult",
    "rig_numbers",
]

# the paper's rope
E_ROPE, AREA, RHO = 6.0e9, 2.27e-4, 970.0


def span_config(
    length: float,
    elements: int,
    *,
    end: str = "anchor",
    angle: float = 0.0,
    pretension: float = 3500.0,
    youngs_modulus: float = E_ROPE,
    gravity: float = 9.81,
    mass_matrix: str = "lumped",
) -> Config:
    """One planar span in air from anchor A to anchor B (``end = "anchor"``) or to a point
    mass B moving along the span (``end = "mass"``), the paper's rope, no viscosity."""
    bodies = [{"name": "A", "kind": "anchor"}]
    bodies.append(
        {"name": "B", "kind": "anchor"}
        if end == "anchor"
        else {"name": "B", "kind": "mass", "mass": 10.0}
    )
    return config_mod.from_dict(
        {
            "system": {"kind": "custom", "model": "fe"},
            "cable": {
                "youngs_modulus": youngs_modulus,
                "area": AREA,
                "density": RHO,
                "retardation_time": 0.0,
                "pretension": pretension,
                "kinematics": "planar",
            },
            "load": {"torque": "none"},
            "mesh": {"mass_matrix": mass_matrix},
            "environment": {"gravity": gravity},
            "output": {"fields": "spans"},
            "bodies": bodies,
            "spans": [
                {
                    "name": "s",
                    "start": "A",
                    "end": "B",
                    "length": length,
                    "elements": elements,
                    "angle": angle,
                }
            ],
        }
    )


def _w(gravity: float = 9.81) -> float:  # N/m, weight per reference length
    return RHO * AREA * gravity


def _order(h, err) -> float:
    from studies.verification.common import fitted_order

    return fitted_order(h, err)


# ---------------------------------------------------------------- 1. elastic catenary


@dataclass
class CatenaryResult:
    pretension: float  # N
    angle: float  # rad, chord inclination
    meshes: np.ndarray  # (k,) elements
    sag: np.ndarray  # (k,) m
    tension_start: np.ndarray  # (k,) N
    tension_end: np.ndarray  # (k,) N
    sag_exact: float
    tension_start_exact: float
    tension_end_exact: float
    lambda2: float  # Irvine's parameter of the exact catenary

    @property
    def errors(self) -> np.ndarray:  # (k, 3) relative: sag, start and end tension
        return np.stack(
            [
                self.sag / self.sag_exact - 1,
                self.tension_start / self.tension_start_exact - 1,
                self.tension_end / self.tension_end_exact - 1,
            ],
            axis=1,
        )

    @property
    def orders(self) -> np.ndarray:  # (3,)
        h = 40.0 / self.meshes
        return np.array([_order(h, e) for e in self.errors.T])


def catenary_sag(
    pretension: float, angle: float, meshes: Sequence[int], length: float = 40.0
) -> CatenaryResult:
    """A span between anchors at the ends of its straight reference chord (length
    ``length`` under ``pretension``), sagging under its weight, against the elastic
    catenary of the same reference length with ds/dS = 1 + (N - T0)/EA."""
    from fem.planar_model import PlanarModel
    from fem.planar_static import static_equilibrium

    EA, w = E_ROPE * AREA, _w()
    lx, ly = length * math.cos(angle), length * math.sin(angle)
    cat = ex.elastic_catenary(lx, ly, length, w, EA, n_ref=pretension)
    out = []
    for n in meshes:
        cfg = span_config(length, n, angle=angle, pretension=pretension)
        s = static_equilibrium(PlanarModel(cfg)).spans["s"]
        out.append((s.sag, s.tension_start, s.tension_end))
    sag, ta, tb = map(np.array, zip(*out, strict=True))
    return CatenaryResult(
        pretension,
        angle,
        np.asarray(meshes),
        sag,
        ta,
        tb,
        cat.sag(),
        cat.tension_start,
        cat.tension_end,
        ex.irvine_lambda2(w, lx, cat.H, EA, cat.effective_length()),
    )


# ----------------------------------------------------------------------- 2. Ernst


def _held_span(L: float, H: float, n: int, E: float = E_ROPE):
    """A span whose static horizontal tension is H: reference length the exact catenary's
    for that H (under T0 = H), far end (a point mass) held where the chord L puts it."""
    from fem.planar_model import PlanarModel
    from fem.planar_static import static_equilibrium

    cat = ex.elastic_catenary_from_tension(L, 0.0, H, _w(), E * AREA, n_ref=H)
    m = PlanarModel(span_config(cat.length, n, end="mass", pretension=H, youngs_modulus=E))
    st = static_equilibrium(m, hold=["B.x"], values={"B.x": L - cat.length})
    return m, st, cat


def _condensed_stiffness(m, q, dof: str) -> float:
    """Static stiffness at one DOF with every other free DOF relaxed, N/m."""
    _, _, _, K, _, _ = m.evaluate_all(0.0, q, np.zeros(m.ndof))
    K = K.toarray()
    e = m.dof_names.index(dof)
    i = [k for k in range(m.ndof) if k != e]
    return float(K[e, e] - K[e, i] @ np.linalg.solve(K[np.ix_(i, i)], K[i, e]))


@dataclass
class ErnstResult:
    tensions: np.ndarray  # (k,) N, horizontal tension
    sag_ratio: np.ndarray  # (k,) sag / L of the exact catenary
    model: np.ndarray  # (k,) N/m, condensed static stiffness of the model
    exact: np.ndarray  # (k,) N/m, exact catenary slope dH/dlx
    ernst: np.ndarray  # (k,) N/m, E_eq A / L
    elements: int
    length: float  # m

    @property
    def modulus_ratio(self) -> np.ndarray:  # exact E_eq / E
        return self.exact * self.length / (E_ROPE * AREA)


def ernst_slopes(tensions: Sequence[float], elements: int = 128, L: float = 40.0) -> ErnstResult:
    """The force-extension slope of a sagging span (its far end moved along the chord,
    everything else relaxed) against the exact catenary's and Ernst's."""
    EA, w = E_ROPE * AREA, _w()
    rows = []
    for T in tensions:
        m, st, cat = _held_span(L, T, elements)
        k = _condensed_stiffness(m, st.q, "B.x")
        rows.append(
            (
                cat.sag() / L,
                k,
                ex.catenary_slope(cat),
                ex.ernst_modulus(1.0, w, L, EA, T) * EA / cat.length,
            )
        )
    s, k, kx, ke = map(np.array, zip(*rows, strict=True))
    return ErnstResult(np.asarray(tensions, float), s, k, kx, ke, elements, L)


# ------------------------------------------------------------------ 3. taut string


@dataclass
class TautResult:
    meshes: np.ndarray  # (k,)
    modes: np.ndarray  # (n,)
    ours: np.ndarray  # (k, n) Hz
    exact: np.ndarray  # (n,) Hz
    mass_matrix: str

    @property
    def errors(self) -> np.ndarray:
        return self.ours / self.exact - 1

    @property
    def orders(self) -> np.ndarray:
        return np.array([_order(40.0 / self.meshes, e) for e in self.errors.T])


def taut_modes(
    meshes: Sequence[int], *, n_modes: int = 3, T0: float = 3500.0, mass_matrix: str = "lumped"
) -> TautResult:
    """Transverse modes of a 40 m span between anchors without gravity."""
    from fem.planar_model import PlanarModel
    from fem.planar_static import natural_modes

    exact = ex.taut_string_frequency(np.arange(1, n_modes + 1), T0, RHO * AREA, 40.0)
    ours = []
    for n in meshes:
        m = PlanarModel(span_config(40.0, n, pretension=T0, gravity=0.0, mass_matrix=mass_matrix))
        f, _ = natural_modes(m, np.zeros(m.ndof), k=n_modes)
        ours.append(f)
    return TautResult(
        np.asarray(meshes), np.arange(1, n_modes + 1), np.array(ours), exact, mass_matrix
    )


# ------------------------------------------------------------------------ 5. Irvine


@dataclass
class IrvineResult:
    lambda2: np.ndarray  # (k,) measured on the model's static state
    target: np.ndarray  # (k,) the lambda^2 the span was built for
    symmetric: np.ndarray  # (k, 2) Hz, first two symmetric modes (ours)
    symmetric_exact: np.ndarray  # (k, 2) Hz
    antisymmetric: np.ndarray  # (k,) Hz, first antisymmetric mode (ours)
    antisymmetric_exact: np.ndarray  # (k,) Hz, the taut string's second
    first_symmetric: np.ndarray  # (k,) bool: the lowest mode is symmetric
    elements: int
    sag_ratio: float


def irvine_modes(
    lambda2s: Sequence[float], elements: int = 128, sag_ratio: float = 1e-3
) -> IrvineResult:
    """Small vibrations about the sagged state of a shallow span (sag/L = ``sag_ratio``)
    between fixed points, lambda^2 set through EA."""
    from fem.planar_static import natural_modes

    L, w = 40.0, _w()
    H = w * L / (8 * sag_ratio)
    mu = RHO * AREA
    out = []
    for lam2 in lambda2s:
        E = lam2 * H / (8 * sag_ratio) ** 2 / AREA
        m, st, _ = _held_span(L, H, elements, E=E)
        nod = m.nodal(st.q)
        dx, dy = np.diff(nod["x"]), np.diff(nod["y"])
        Hm = st.spans["s"].tension[0] * dx[0] / math.hypot(dx[0], dy[0])
        l2 = ex.irvine_lambda2(w, L, Hm, E * AREA, float(np.sum(np.hypot(dx, dy) ** 3 / dx**2)))
        f, V = natural_modes(m, st.q, k=8, hold=["B.x"])
        wi = [k for k, nm in enumerate(m.dof_names) if nm.endswith(".w")]
        sym = np.array(
            [
                np.linalg.norm(V[wi, k] - V[wi, k][::-1])
                < np.linalg.norm(V[wi, k] + V[wi, k][::-1])
                for k in range(V.shape[1])
            ]
        )
        fs, fa = f[sym], f[~sym]
        se = [ex.irvine_symmetric_frequency(l2, Hm, mu, L, k) / (2 * math.pi) for k in (1, 2)]
        out.append((l2, fs[:2], se, fa[0], ex.taut_string_frequency(2, Hm, mu, L), sym[0]))
    l2, fs, se, fa, fae, first = zip(*out, strict=True)
    return IrvineResult(
        np.array(l2),
        np.asarray(lambda2s, float),
        np.array(fs),
        np.array(se),
        np.array(fa),
        np.array(fae, dtype=float),
        np.array(first),
        elements,
        sag_ratio,
    )


# ---------------------------------------------------------------------- the rig


@dataclass
class RigResult:
    pretensions: np.ndarray  # (k,) N
    upper_sag: np.ndarray  # (k,) m
    parabola: np.ndarray  # (k,) m, w L^2 / (8 T0)
    lower_sag: np.ndarray  # (k,) m, span a (negative: it floats)
    vehicle_reaction: np.ndarray  # (k,) N, the static state holds the vehicle
    upper_f1: np.ndarray  # (k,) Hz, in the sagged loop
    upper_f1_taut: np.ndarray  # (k,) Hz, without gravity
    ernst_ratio: np.ndarray  # (k,) E_eq / E of a 40 m span in air (model, condensed)
    elements: int


def _upper_mode(m, q) -> float:
    """The lowest mode whose kinetic energy is mostly in the upper span's w, Hz."""
    from fem.planar_static import natural_modes

    f, V = natural_modes(m, q, k=6)
    _, _, _, _, _, M = m.evaluate_all(0.0, q, np.zeros(m.ndof))
    up = m.spans[m.span_index("upper")].dofs[1::2]
    frac = [
        (V[:, k] * (M @ V[:, k]))[up].sum() / (V[:, k] * (M @ V[:, k])).sum()
        for k in range(V.shape[1])
    ]
    return float(f[int(np.argmax(np.array(frac) > 0.5))])


def rig_numbers(pretensions: Sequence[float] = (1500.0, 3500.0), elements: int = 64) -> RigResult:
    """The paper's towing loop, planar, at rest: BRIEF section 6's numbers."""
    from fem.planar_model import PlanarModel
    from fem.planar_static import static_equilibrium

    rows = []
    for T0 in pretensions:
        over = [
            "cable.kinematics=planar",
            f"cable.pretension={T0}",
            f"mesh.elements_per_span={elements}",
        ]
        m = PlanarModel(config_mod.load(PAPER, over))
        st = static_equilibrium(m)
        m0 = PlanarModel(config_mod.load(PAPER, [*over, "environment.gravity=0"]))
        st0 = static_equilibrium(m0)
        m1, st1, cat = _held_span(40.0, T0, elements)
        rows.append(
            (
                st.spans["upper"].sag,
                _w() * 40.0**2 / (8 * T0),
                st.spans["a"].sag,
                st.reactions["vehicle.x"],
                _upper_mode(m, st.q),
                _upper_mode(m0, st0.q),
                _condensed_stiffness(m1, st1.q, "B.x") * cat.length / (E_ROPE * AREA),
            )
        )
    cols = list(map(np.array, zip(*rows, strict=True)))
    return RigResult(np.asarray(pretensions, float), *cols, elements)
