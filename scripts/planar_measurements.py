"""Measure the planar cable's verification numbers (docs/verification.md, "Planar cable").

    python scripts/planar_measurements.py            # about 2 min on 2 cores
    python scripts/planar_measurements.py --quick    # skips the 50-period transport runs

The verification study (python -m studies.verification) now measures these problems
in the project's time loop and tabulates them; this script keeps the design comparisons
of docs/theory.md 5.8 (linear or cubic transfer, the momentum correction, the ALE
eigenproblem), whose transport runs use the Python HHT prototype of the tests
(tests/planar_prototype.py).  Prints markdown tables; writes nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from planar_prototype import ale_string_frequencies, transport_damping  # noqa: E402
from planar_systems import AREA, EA, fixed_span, towing_loop  # noqa: E402
from test_planar_static import condensed_stiffness, held_span  # noqa: E402

from fem.planar_static import natural_modes, static_equilibrium  # noqa: E402
from studies.exact import planar as ex  # noqa: E402

MU = 970.0 * AREA
W = MU * 9.81


def order(h, err):
    return float(np.polyfit(np.log(h), np.log(np.abs(err)), 1)[0])


def catenary() -> None:
    print("\n### 1. Static sag against the elastic catenary (L = 40 m)\n")
    print("| case | sag exact [m] | sag err N=256 | T_start err N=256 | order sag, T |")
    print("|---|---:|---:|---:|---:|")
    meshes = (16, 32, 64, 128, 256)
    for T0, ang in ((3500.0, 0.0), (1500.0, 0.0), (1500.0, 0.5), (200.0, 0.5)):
        c = ex.elastic_catenary(40 * math.cos(ang), 40 * math.sin(ang), 40.0, W, EA, n_ref=T0)
        e = []
        for n in meshes:
            s = static_equilibrium(fixed_span(40.0, n, angle=ang, cable_kw={"pretension": T0}))
            s = s.spans["s"]
            e.append((s.sag / c.sag() - 1, s.tension_start / c.tension_start - 1))
        e = np.array(e)
        h = 40.0 / np.array(meshes)
        print(
            f"| T0 = {T0:.0f} N, angle {ang} | {c.sag():.6f} | {e[-1, 0]:+.2e} | {e[-1, 1]:+.2e} "
            f"| {order(h, e[:, 0]):.3f}, {order(h, e[:, 1]):.3f} |"
        )


def ernst() -> None:
    print("\n### 2. Force-extension slope of a sagging 40 m span (128 elements)\n")
    print("| H [N] | sag/L | model / exact - 1 | Ernst / exact - 1 | E_eq/E (exact) |")
    print("|---:|---:|---:|---:|---:|")
    for T in (1000.0, 1500.0, 2000.0, 3000.0, 3500.0, 4000.0, 5000.0):
        m, st, cat = held_span(40.0, T, 128)
        k = condensed_stiffness(m, st.q, "B.x")
        kx = ex.catenary_slope(cat)
        ke = ex.ernst_modulus(1.0, W, 40.0, EA, T) * EA / cat.length
        print(
            f"| {T:.0f} | {cat.sag() / 40:.5f} | {k / kx - 1:+.2e} | {ke / kx - 1:+.2e} "
            f"| {kx * cat.length / EA:.4f} |"
        )


def modes() -> None:
    print("\n### 3. Taut string (T = 3500 N, L = 40 m, no gravity), lumped mass\n")
    print("| N | f1 err | f2 err | f3 err |")
    print("|---:|---:|---:|---:|")
    exact = ex.taut_string_frequency(np.arange(1, 4), 3500.0, MU, 40.0)
    for n in (8, 16, 32, 64):
        m = fixed_span(40.0, n, env={"gravity": 0.0})
        f, _ = natural_modes(m, np.zeros(m.ndof), k=3)
        e = f / exact - 1
        print(f"| {n} | {e[0]:+.2e} | {e[1]:+.2e} | {e[2]:+.2e} |")
    print("\n### 5. Irvine's symmetric in-plane modes (sag/L = 1e-3, 128 elements)\n")
    print("| lambda^2 | x1 | f_s1 err | f_s2 err | f_a1 err | first mode |")
    print("|---:|---:|---:|---:|---:|---|")
    H = W * 40.0 / (8e-3)
    for lam2 in (0.5, 4.0, 20.0, 4 * math.pi**2, 100.0, 400.0):
        E = lam2 * H / (8e-3) ** 2 / AREA
        m, st, _ = held_span(40.0, H, 128, E=E)
        nod = m.nodal(st.q)
        dx, dy = np.diff(nod["x"]), np.diff(nod["y"])
        Hm = st.spans["s"].tension[0] * dx[0] / np.hypot(dx[0], dy[0])
        l2 = ex.irvine_lambda2(W, 40.0, Hm, E * AREA, float(np.sum(np.hypot(dx, dy) ** 3 / dx**2)))
        f, V = natural_modes(m, st.q, k=8, hold=["B.x"])
        wi = [k for k, nm in enumerate(m.dof_names) if nm.endswith(".w")]
        sym = np.array(
            [
                np.linalg.norm(V[wi, k] - V[wi, k][::-1])
                < np.linalg.norm(V[wi, k] + V[wi, k][::-1])
                for k in range(8)
            ]
        )
        fs, fa = f[sym], f[~sym]
        e1 = fs[0] / (ex.irvine_symmetric_frequency(l2, Hm, MU, 40.0, 1) / 2 / math.pi) - 1
        e2 = fs[1] / (ex.irvine_symmetric_frequency(l2, Hm, MU, 40.0, 2) / 2 / math.pi) - 1
        ea = fa[0] / ex.taut_string_frequency(2, Hm, MU, 40.0) - 1
        print(
            f"| {l2:.3f} | {ex.irvine_symmetric_root(l2):.5f} | {e1:+.2e} | {e2:+.2e} | {ea:+.2e} "
            f"| {'symmetric' if sym[0] else 'antisymmetric'} |"
        )


def rig() -> None:
    print("\n### The paper's rig (64 elements per span)\n")
    print(
        "| T0 [N] | upper sag [m] | w L^2/(8 T0) | lower span a sag [m] | vehicle reaction [N] "
        "| wheel reactions if the wheels are held [N m] | upper f1, g = 0 / g [Hz] |"
    )
    print("|---:|---:|---:|---:|---:|---|---|")
    for T0 in (1500.0, 3500.0):
        out = {}
        for g in (0.0, 9.81):
            m = towing_loop(
                f"cable.pretension={T0}", "mesh.elements_per_span=64", f"environment.gravity={g}"
            )
            st = static_equilibrium(m)
            f, V = natural_modes(m, st.q, k=6)
            _, _, _, _, _, M = m.evaluate_all(0.0, st.q, np.zeros(m.ndof))
            up = m.spans[m.span_index("upper")].dofs[1::2]
            frac = [
                (V[:, k] * (M @ V[:, k]))[up].sum() / (V[:, k] * (M @ V[:, k])).sum()
                for k in range(6)
            ]
            out[g] = (m, st, f[int(np.argmax(np.array(frac) > 0.5))])
        m, st, f1 = out[9.81]
        hw = static_equilibrium(m, hold=["W1.theta", "W2.theta"])
        print(
            f"| {T0:.0f} | {st.spans['upper'].sag:.4f} | {W * 1600 / (8 * T0):.4f} "
            f"| {st.spans['a'].sag:+.5f} | {st.reactions['vehicle.x']:+.4f} "
            f"| {hw.reactions['W1.theta']:+.1f}, {hw.reactions['W2.theta']:+.1f} "
            f"| {out[0.0][2]:.4f} / {f1:.4f} |"
        )


def transport(quick: bool) -> None:
    print("\n### 7. Transport: first transverse mode of a moving span (v/c = 0.1, alpha = 0)\n")
    periods = 10 if quick else 50
    print(f"{periods} periods, 100 steps per period.\n")
    print("| N | transfer | momentum correction | damping ratio | frequency err |")
    print("|---:|---|---|---:|---:|")
    for n, tr, mom in (
        (32, "cubic", False),
        (64, "cubic", False),
        (128, "cubic", False),
        (64, "cubic", True),
        (32, "linear", False),
        (64, "linear", False),
        (128, "linear", False),
        (64, "linear", True),
    ):
        r = transport_damping(n, transfer=tr, momentum=mom, periods=periods)
        print(
            f"| {n} | {tr} | {'on' if mom else 'off'} | {r.damping_ratio:+.2e} "
            f"| {r.frequency / r.exact_frequency - 1:+.2e} |"
        )
    print("\nDispersion at 400 steps per period (10 periods) against the ALE eigenproblem:\n")
    print("| N | material nodes, remeshed | ALE (fixed mesh, convective terms) |")
    print("|---:|---:|---:|")
    c, L = math.sqrt(3500.0 / MU), 40.0
    w1 = float(ex.moving_string_frequency(1, c, 0.1 * c, L))
    for n in (32, 64, 128):
        r = transport_damping(n, periods=10, steps_per_period=400)
        om, _ = ale_string_frequencies(n, c, 0.1 * c, L)
        print(f"| {n} | {r.frequency / r.exact_frequency - 1:+.2e} | {om[0] / w1 - 1:+.2e} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="10-period transport runs")
    args = p.parse_args(argv)
    t = time.time()
    catenary()
    ernst()
    modes()
    rig()
    transport(args.quick)
    print(f"\n({time.time() - t:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
