"""Fault suite, hostile input: inputs whose size, length or nesting would cost time,
memory or a screenful of error are refused in one line, and output paths through a
symbolic link loop are named as such (issue 22, items 8, 14, 15, 18; docs/reliability.md).
"""

from __future__ import annotations

import errno
import importlib
import math
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fem import config
from fem.drive import MERGE_FRACTION, Shaper, shaper, zv, zvd

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "data" / "paper.toml"
TIP = ROOT / "data" / "examples" / "tip_mass.toml"

# Round-off of a shaped reference: a sum of at most 27 terms of size <= V, each exact to
# a few ulps, merged amplitudes summed in another order (|dv| ~ 27 * 2.2e-16 V).
ROUND_OFF = 1e-13
# A refusal "at once": parsing the 1.6 MB file takes ~0.3 s, the interpreter's start 1-2 s
# on this loaded 2-core machine; today's code ran the 2^20-impulse shaper for minutes.
REFUSAL_SECONDS = 30.0


def _toml(path: Path) -> dict:
    with path.open("rb") as fh:
        return tomllib.load(fh)


def _main(module: str, args: list[str], capsys) -> tuple[int, str]:
    try:
        code = importlib.import_module(module).main(args)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def _one_line(err: str, limit: int = 500) -> str:
    assert err.startswith("error: ") and err.count("\n") == 1, err[:2000]
    assert "Traceback" not in err
    assert len(err) < limit, f"{len(err)} characters: {err[:300]}"
    return err


def _cli(args: list[str], cwd: Path = ROOT, timeout: float = 120.0):
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, capture_output=True, text=True, check=False,
        timeout=timeout,
    )  # fmt: skip


# ---------------------------------------------------------------- item 8: the shaper


def _ramp_speed(t: np.ndarray, V: float, tr: float) -> np.ndarray:
    """The cosine ramp's speed (fem.drive.speed_profile's first half), written anew."""
    s = np.clip(t, 0.0, tr)
    return 0.5 * V * (1.0 - np.cos(np.pi * s / tr))


def _shaped(s: Shaper, t: np.ndarray, V: float = 2.0, tr: float = 1.0) -> np.ndarray:
    """The reference speed: the ramp convolved with the impulses (the kernel's sum)."""
    return (s.amplitudes[:, None] * _ramp_speed(t[None, :] - s.times[:, None], V, tr)).sum(0)


def _unmerged(make, modes) -> Shaper:
    out = make(*modes[0])
    for m in modes[1:]:
        out = out.convolve(make(*m))
    return out


@pytest.mark.parametrize(
    ("kind", "make", "modes"),
    [
        # harmonics under ZVD: 0.5 s = 0.5 + 0 = 0 + 0.5 (and more) coincide
        ("zvd", zvd, [(1.0, 0.0), (2.0, 0.0), (4.0, 0.0)]),
        # a mode listed three times: 8 impulses on 4 distinct times (binomial weights)
        ("zv", zv, [(3.0, 0.0)] * 3),
        # damped, and one harmonic pair: coincident times with unequal amplitudes
        ("zvd", zvd, [(2.0, 0.05), (4.0, 0.05), (5.3, 0.1)]),
    ],
)
def test_a_merged_shaper_gives_the_unmerged_reference_to_round_off(kind, make, modes):
    full = _unmerged(make, modes)
    merged = shaper(kind, modes, merge_width=MERGE_FRACTION * 1e-3)
    assert len(merged) < len(full)  # coincident times were merged ...
    t = np.linspace(-0.1, 4.0, 4101)
    ref = _shaped(full, t)
    # ... and the reference is the same, to round-off
    assert np.max(np.abs(_shaped(merged, t) - ref)) <= ROUND_OFF * 2.0
    assert math.isclose(merged.amplitudes.sum(), 1.0, rel_tol=1e-14)
    assert merged.duration == pytest.approx(full.duration, abs=1e-15)
    # and so is the residual vibration of every design mode (ZV, ZVD: zero)
    for f, z in modes:
        assert merged.sensitivity(f, z)[0] == pytest.approx(full.sensitivity(f, z)[0], abs=1e-12)


def test_merging_near_coincident_impulses_changes_the_reference_by_its_second_order_bound():
    # 8 ZV modes 1e-5 Hz apart: 256 impulses on clusters far narrower than the width
    modes = [(5.0 + 1e-5 * i, 0.0) for i in range(8)]
    width = MERGE_FRACTION * 1e-3
    full, merged = _unmerged(zv, modes), shaper("zv", modes, merge_width=width)
    assert len(full) == 256 and len(merged) == 9  # the binomial train of one 5 Hz mode
    V, tr = 2.0, 1.0
    t = np.linspace(-0.1, 3.0, 6201)
    err = np.max(np.abs(_shaped(merged, t, V, tr) - _shaped(full, t, V, tr)))
    # the first moment is kept: the error is at most w^2 / 8 times max |v''|
    # (v'' = V/2 (pi/tr)^2 for the cosine ramp), w the widest merged group
    bound = width**2 / 8 * 0.5 * V * (np.pi / tr) ** 2
    assert 0.0 < err <= bound


def test_the_impulses_are_bounded_by_the_duration_over_the_merge_width():
    # 8 ZVD modes at generic frequencies: 3^8 = 6561 impulses unmerged
    modes = [(4.0 + 0.731 * i, 0.02) for i in range(8)]
    width = 0.01  # coarse, so that the bound binds
    t0 = time.perf_counter()
    s = shaper("zvd", modes, merge_width=width)
    took = time.perf_counter() - t0
    assert len(s) <= s.duration / width + 1
    assert np.all(np.diff(s.times) > 0.0)  # ascending, as the kernel expects
    assert math.isclose(s.amplitudes.sum(), 1.0, rel_tol=1e-12)
    assert took < 2.0  # 10 ms measured; the unmerged product is 6561 impulses


@pytest.mark.parametrize("n", [9, 20, 24])
def test_more_modes_than_meaningful_are_refused_naming_the_key(n):
    data = _toml(PAPER)
    data["drive"] = {
        "shaper": "zv",
        "shaper_frequency": [3.0 + 0.1 * i for i in range(n)],
        "shaper_damping": [0.0] * n,
    }
    with pytest.raises(ValueError, match=r"drive\.shaper_frequency = .*at most 8") as exc:
        config.from_dict(data)
    assert len(str(exc.value)) < 300
    with pytest.raises(ValueError, match=r"drive\.shaper_modes = 20: must be in \[1, 8\]"):
        config.from_dict({**data, "drive": {"shaper": "zv", "shaper_modes": 20}})
    with pytest.raises(ValueError, match="at most 8"):
        shaper("zv", [(3.0 + 0.1 * i, 0.0) for i in range(n)])


def test_the_drive_shapes_with_the_merged_train():
    # a mode listed 8 times: 2^8 = 256 impulses unmerged, the binomial train of 9 merged
    from fem.drive import Drive

    data = _toml(PAPER)
    data["system"] = {"model": "paper"}
    data["drive"] = {"shaper": "zv", "shaper_frequency": [4.0] * 8, "shaper_damping": [0.0] * 8}
    cfg = config.from_dict(data)
    d = Drive(
        cfg, radius=0.4, effective_mass=1000.0, drag=10.0, ndof=8, input_dof=0,
        wheel=(0, 0.4), vehicle=(1, 1.0),
    )  # fmt: skip
    imp = d.data.impulses
    assert imp.shape == (9, 2)
    np.testing.assert_allclose(imp[:, 0], np.arange(9) / 8.0, rtol=0, atol=1e-15)
    binomial = [math.comb(8, k) / 256 for k in range(9)]
    np.testing.assert_allclose(imp[:, 1], binomial, rtol=1e-14)


def test_200000_modes_are_refused_at_once_naming_the_key(tmp_path):
    n = 200_000
    cfg = tmp_path / "modes.toml"
    cfg.write_text(
        '[system]\nmodel = "paper"\n[drive]\nshaper = "zv"\n'
        f"shaper_frequency = [{', '.join(['3.0'] * n)}]\n"
        f"shaper_damping = [{', '.join(['0.0'] * n)}]\n"
    )
    assert cfg.stat().st_size > 1_500_000  # the 1.6 MB config of the issue
    t0 = time.perf_counter()
    r = _cli(["-m", "studies.run", "--config", str(cfg), "--out", str(tmp_path / "r.h5")])
    took = time.perf_counter() - t0
    assert r.returncode == 2 and r.stdout == ""
    err = _one_line(r.stderr)
    assert "drive.shaper_frequency" in err and "at most 8" in err and "(200000 entries)" in err
    assert took < REFUSAL_SECONDS
    assert not (tmp_path / "r.h5").exists()


def _chain(n: int) -> dict:
    """A custom system of n spans: anchor - m1 - ... - m(n-1) - anchor (n + 1 bodies)."""
    data = _toml(TIP)
    names = ["a0"] + [f"m{i}" for i in range(1, n)] + ["a1"]
    data["bodies"] = [{"name": "a0", "kind": "anchor"}, {"name": "a1", "kind": "anchor"}] + [
        {"name": b, "kind": "mass", "mass": 1.0} for b in names[1:-1]
    ]
    data["spans"] = [
        {"name": f"s{i}", "start": names[i], "end": names[i + 1], "length": 1.0} for i in range(n)
    ]
    return data


def test_more_bodies_or_spans_than_the_file_can_hold_are_refused_before_they_are_built():
    with pytest.raises(ValueError, match=r"^bodies: 101 \[\[bodies\]\] tables; at most 100"):
        config.from_dict(_chain(100))
    data = _chain(99)
    assert len(config.from_dict(data).bodies) == 100  # the limit itself is a system
    data["spans"] *= 2021  # 200 079 tables: refused before one is built
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"^spans: 200079 \[\[spans\]\] tables; at most 100"):
        config.from_dict(data)
    # measured 1 s (the nesting check walks every table once); today's code built the
    # 200 079 tables, then checked the names' uniqueness pairwise (2e10 comparisons)
    assert time.perf_counter() - t0 < 10.0
    with pytest.raises(ValueError, match="at most 100"):  # the library's own check
        config.Config(spans=tuple(config.from_dict(_chain(99)).spans) * 2)


def test_the_memory_estimate_counts_what_the_drive_allocates():
    from studies.resources import estimate_memory

    data = _toml(PAPER)
    data["solver"] = {**data.get("solver", {}), "dt": 1e-4, "t_end": 1000.0}
    plain = estimate_memory(config.from_dict(data))
    # sensor noise: one float64 per sample, drawn before the run (1e7 samples, 80 MB)
    data["drive"] = {"controller": "pi", "kp": 1000.0, "ki": 100.0, "noise": 0.01}
    noisy = estimate_memory(config.from_dict(data))
    samples = round(1000.0 / 1e-4)
    assert noisy.total - plain.total >= 8 * samples
    # automatic shaper modes: the dense state matrix A (2n x 2n) and its complex
    # eigenvectors (2n x 2n) exist together, n the model's DOFs
    data["drive"] = {"shaper": "zv", "shaper_frequency": [], "shaper_damping": []}
    data["mesh"] = {**data.get("mesh", {}), "elements_per_span": 2000}
    data["solver"] = {"dt": 1e-3, "t_end": 6.0}
    auto = config.from_dict(data)
    data["drive"] = {"shaper": "zv", "shaper_frequency": [3.0], "shaper_damping": [0.0]}
    given = config.from_dict(data)
    est_auto, est_given = estimate_memory(auto), estimate_memory(given)
    m = 2 * est_auto.ndof
    assert est_auto.total - est_given.total >= (8 + 16) * m * m
    assert "drive" in est_auto.describe()


# ------------------------------------------------------ item 14: quoted values are cut


@pytest.mark.parametrize(
    ("section", "key", "value", "size"),
    [
        ("system", "kind", "a" * 50_000_000, "(50000000 characters)"),
        ("load", "speed", [1.0] * 2_000_000, "(2000000 entries)"),
        ("mesh", "remesh_band", [0.5] * 2_000_000, "(2000000 entries)"),
        ("load", "no_such_key", "b" * 1_000_000, "(1000000 characters)"),
        ("cable", "slack", {"k": "c" * 1_000_000}, ""),
    ],
)
def test_a_huge_value_is_quoted_cut_with_its_size(section, key, value, size):
    data = _toml(PAPER)
    data.setdefault(section, {})[key] = value
    with pytest.raises(ValueError) as exc:
        config.from_dict(data)
    msg = str(exc.value)
    assert len(msg) < 400, msg[:400]
    assert msg.startswith(f"{section}.{key} = ") and size in msg


def test_a_huge_message_is_cut_on_the_command_line(capsys):
    from studies.cli import MAX_ERROR_CHARS, error

    assert error(ValueError("x = " + "z" * 50_000_000)) == 2
    err = capsys.readouterr().err
    assert len(err) <= MAX_ERROR_CHARS + 20 and "(message cut: 50000004 characters)" in err
    _one_line(err, MAX_ERROR_CHARS + 20)


def test_a_5_mb_string_in_a_config_gives_a_short_error(tmp_path):
    cfg = tmp_path / "long.toml"
    cfg.write_text(f'[system]\nkind = "{"a" * 5_000_000}"\n')
    r = _cli(["-m", "studies.run", "--config", str(cfg), "--out", str(tmp_path / "r.h5")])
    assert r.returncode == 2
    err = _one_line(r.stderr, 300)
    assert "system.kind = 'aaa" in err and "(5000000 characters)" in err


# ------------------------------------------------------------- item 15: deep nesting


@pytest.mark.parametrize(
    "value",
    ["[" * 4000 + "]" * 4000, "{a = " * 3000 + "1" + "}" * 3000, "[" * 40 + "]" * 40],
)
def test_deeply_nested_toml_is_one_line_naming_the_file(tmp_path, capsys, value):
    cfg = tmp_path / "deep.toml"
    cfg.write_text(f"[solver]\ndt = {value}\n")
    code, err = _main(
        "studies.run", ["--config", str(cfg), "--out", str(tmp_path / "r.h5")], capsys
    )
    assert code == 2
    _one_line(err)
    assert str(cfg) in err and "nested too deeply" in err and "at most 16 levels" in err
    assert not (tmp_path / "r.h5").exists()


def test_deep_nesting_in_a_set_value_or_a_dict_is_refused_naming_it(tmp_path, capsys):
    deep = "[" * 3000 + "]" * 3000
    code, err = _main(
        "studies.run", ["--set", f"load.speed={deep}", "--out", str(tmp_path / "r.h5")], capsys
    )
    assert code == 2 and "nested too deeply" in _one_line(err)
    node: list = []
    for _ in range(5000):
        node = [node]
    with pytest.raises(ValueError, match=r"^config: arrays or tables nested too deeply.*load"):
        config.from_dict({"load": {"speed": node}})
    # the config's own nesting passes: [[bodies]], a table, a value (and an array)
    assert config.from_dict(_toml(TIP)).bodies


def test_deep_nesting_through_the_command_line_has_no_traceback(tmp_path):
    cfg = tmp_path / "deep.toml"
    cfg.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    r = _cli(["-m", "studies.run", "--config", str(cfg), "--out", str(tmp_path / "r.h5")])
    assert r.returncode == 2 and str(cfg) in _one_line(r.stderr)


# ---------------------------------------------------------- item 18: symlink loops


@pytest.fixture
def loops(tmp_path):
    """A link to itself, two links to each other, and a file name that is a self-link."""
    (tmp_path / "loop").symlink_to("loop")
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    (tmp_path / "self.h5").symlink_to("self.h5")
    return tmp_path


@pytest.mark.parametrize(
    ("out", "culprit"),
    [("loop/x.h5", "loop"), ("a/deeper/x.h5", "a"), ("self.h5", "self.h5"), ("loop", "loop")],
)
def test_an_out_through_a_symlink_loop_is_named_as_one(loops, capsys, out, culprit):
    path = loops / out
    code, err = _main("studies.run", ["--set", "system.model=paper", "--out", str(path)], capsys)
    assert code == 2
    _one_line(err)
    assert f"{loops / culprit} is a symbolic link loop" in err
    assert "File exists" not in err


def test_every_output_check_names_the_loop(loops):
    from studies import filelock
    from studies.cli import check_new_output
    from studies.errors import OutputPathError
    from studies.sweep import SweepConfig

    with pytest.raises(OutputPathError, match="loop is a symbolic link loop"):
        check_new_output(loops / "loop" / "c.h5", overwrite=True)
    # a sweep's folder: Path.resolve raised RuntimeError("Symlink loop from ...")
    with pytest.raises(OutputPathError, match="loop is a symbolic link loop"):
        SweepConfig(grid={"load.speed": [1, 2]}, out=str(loops / "loop" / "sweep"))
    # the lock: no sidecar beside a name that cannot be opened (it took self.h5.lock)
    for target in (loops / "self.h5", loops / "a" / "x.h5"):
        with pytest.raises(OSError) as exc:
            filelock.acquire(target)
        assert exc.value.errno == errno.ELOOP and "symbolic link loop" in str(exc.value)
    assert sorted(os.listdir(loops)) == ["a", "b", "loop", "self.h5"]


def test_a_sweep_into_a_symlink_loop_is_one_line(loops):
    r = _cli(
        ["-m", "studies.sweep", "--set", "system.model=paper", "--grid", "load.speed=1,2",
         "--out", str(loops / "loop" / "s")],
    )  # fmt: skip
    assert r.returncode == 2 and "symbolic link loop" in _one_line(r.stderr)
