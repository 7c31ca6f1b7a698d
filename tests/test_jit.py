"""Loading the cached kernels without Numba's target refresh (jitcache/__init__.py).

The fast load must change how long a process takes to start, never what it computes: a
run's final state is the same bits whichever way its kernels were loaded. And the kernels
must not tie the loop to ``numba.np.arraymath`` (Numba's ``np.interp`` or ``.sum()`` did),
whose import brings SciPy's linear algebra into every process that loads the loop.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jitcache
from fem.kernels import interp_sorted

ROOT = Path(__file__).resolve().parent.parent

# one fresh process: run the case to its end, print the hash of the final state and
# whether the modules that the target refresh imports were imported
_CHILD = """
import hashlib, sys
from numba.core import caching
import jitcache
from fem import config
from solvers.loop import Integrator, Settings
from studies.run import build_model
cfg = config.load("data/paper.toml", sys.argv[1:])
integ = Integrator(build_model(cfg), Settings.from_config(cfg))
for _ in integ.chunks():
    pass
h = hashlib.sha1()
for x in (integ.w.q, integ.w.v, integ.w.a):
    h.update(x.tobytes())
print(h.hexdigest(), caching.Cache.load_overload is jitcache._load_overload,
      "numba.np.arraymath" in sys.modules, "scipy.linalg" in sys.modules)
"""

CASES = {
    # at 6 per span each continuum run remeshes 7 times in 1.5 s (interp_sorted in the loop)
    "axial": ["mesh.elements_per_span=6", "solver.t_end=1.5"],
    "paper": ['system.model="paper"', "solver.t_end=1.5"],
    "planar": ['cable.kinematics="planar"', "mesh.elements_per_span=6", "solver.t_end=1.5"],
}


def _child(overrides: list[str], refresh: bool) -> list[str]:
    env = dict(os.environ, CABLELOOP_NUMBA_REFRESH="1" if refresh else "")
    r = subprocess.run(
        [sys.executable, "-c", _CHILD, *overrides],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,  # a cold Numba cache compiles the model's loop first
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout.split()


@pytest.mark.parametrize("case", sorted(CASES))
def test_fast_load_gives_the_same_bits_and_skips_the_refresh(case):
    _child(CASES[case], refresh=False)  # compiles on a cold cache; then both ways load
    fast = _child(CASES[case], refresh=False)
    numba_own = _child(CASES[case], refresh=True)
    assert fast[0] == numba_own[0], "the final state depends on how the kernels were loaded"
    if not jitcache.checked():  # a Numba it was not checked with: Numba's load both ways
        assert fast[1] == numba_own[1] == "False"
        return
    assert fast[1:3] == ["True", "False"], (
        "fast load not in place, or a cached kernel imports numba.np.arraymath"
    )
    if case != "planar":  # the planar model's static solve uses SciPy's sparse solvers
        assert fast[3] == "False", "SciPy's linear algebra imported by an axial or 8-DOF run"
    # the switch works: Numba's own load refreshes the target, which imports both
    assert numba_own[1:] == ["False", "True", "True"]


def test_interp_sorted_is_np_interp_bit_for_bit():
    """The loop's own linear interpolation against NumPy's (its formula and edge cases)."""
    rng = np.random.default_rng(7)
    xp = np.cumsum(rng.uniform(0.01, 1.0, 40))
    xp[10] = xp[9]  # a repeated abscissa
    fp = rng.normal(size=40)
    fp[20:23] = np.inf  # non-finite values take np.interp's other-side formula
    x = np.concatenate(
        [
            [xp[0] - 1.0, xp[0], xp[-1], xp[-1] + 1.0, np.nan],
            xp[5:15],  # on the nodes
            np.sort(rng.uniform(xp[0], xp[-1], 200)),
            rng.uniform(xp[0], xp[-1], 50),  # unsorted: the search restarts
        ]
    )
    out = np.empty_like(x)
    interp_sorted(x, xp, fp, out)
    expected = np.interp(x, xp, fp)
    assert np.array_equal(out, expected, equal_nan=True)
    one = np.empty(4)
    interp_sorted(np.array([-1.0, 0.0, 2.0, np.nan]), np.array([0.5]), np.array([4.0]), one)
    assert np.array_equal(one, np.interp([-1.0, 0.0, 2.0, np.nan], [0.5], [4.0]))
    # a repeated first abscissa, and a point on it: NumPy takes the last of the repeats
    xp2, fp2, x2 = np.array([0.0, 0.0, 1.0, 2.0]), np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(1)
    out2 = np.empty(1)
    interp_sorted(x2, xp2, fp2, out2)
    assert np.array_equal(out2, np.interp(x2, xp2, fp2))


def test_code_digest_follows_every_compiled_source_file_and_no_other(tmp_path):
    """Numba's cache folder is named by this digest (jitcache.cache_dir): a change in any
    file of fem/ or solvers/ that defines compiled code must change it, since Numba's own
    keys do not follow a change in a function that a cached one calls from another file;
    a change in a file without compiled code (the configuration) must keep it, or every
    edit of a message would cost a full compile."""
    for folder in ("fem", "solvers"):
        (tmp_path / folder).mkdir()
        for f in (ROOT / folder).glob("*.py"):
            shutil.copy(f, tmp_path / folder / f.name)
    seen = {jitcache.code_digest(tmp_path)}
    assert seen == {jitcache.code_digest(ROOT)}
    for name in ("fem/kernels.py", "solvers/banded.py", "fem/drive.py"):
        path = tmp_path / name
        path.write_text(path.read_text() + "\n# changed\n")
        seen.add(jitcache.code_digest(tmp_path))
    assert len(seen) == 4
    config_py = tmp_path / "fem" / "config.py"
    config_py.write_text(config_py.read_text() + "\n# changed\n")
    assert jitcache.code_digest(tmp_path) in seen


def _names_of_compiled_functions(module) -> set[str]:
    """The global names that the compiled functions of ``module`` read (their bytecode's
    ``co_names``, nested code objects included)."""
    from numba.core.registry import CPUDispatcher

    names: set[str] = set()

    def walk(code) -> None:
        names.update(code.co_names)
        for const in code.co_consts:
            if hasattr(const, "co_names"):
                walk(const)

    for value in vars(module).values():
        if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
            walk(value.py_func.__code__)
    return names


def test_compiled_code_takes_no_constant_from_a_file_outside_the_digest():
    """The digest leaves out files without compiled code; that is sound only if no kernel
    reads a number, an array or a module attribute from one of them (Numba freezes such a
    global into the machine code)."""
    import importlib
    import inspect
    import types

    compiled = {f"{p.parent.name}.{p.stem}" for p in jitcache.compiled_sources()}
    assert {"fem.kernels", "fem.planar_kernels", "fem.drive", "solvers.loop"} <= compiled
    assert "fem.config" not in compiled
    for name in sorted(compiled):
        module = importlib.import_module(name)
        imported_from: dict[str, str] = {}
        for line in inspect.getsource(module).splitlines():
            words = line.split()
            if len(words) >= 4 and words[0] == "from" and words[2] == "import":
                for part in line.split(" import ", 1)[1].split("#")[0].split(","):
                    part = part.strip().strip("()")
                    if part:
                        imported_from[part.split(" as ")[-1].strip()] = words[1]
        for used in _names_of_compiled_functions(module):
            value = vars(module).get(used)
            origin = (
                value.__name__
                if isinstance(value, types.ModuleType)
                else imported_from.get(used, name)
            )
            if not origin.startswith(("fem", "solvers")) or origin in compiled:
                continue
            assert not isinstance(value, (types.ModuleType, int, float, complex, np.ndarray)), (
                f"a compiled function of {name} reads {used} from {origin}, which is outside "
                "the compiled digest (jitcache.compiled_sources)"
            )


def test_one_cache_serves_every_copy_of_the_code(tmp_path):
    """The cache's entries are filed by source folder name (jitcache.CodeCacheLocator), so
    a copy of the code at another path (a worktree, site-packages) loads what this one
    compiled instead of compiling again."""
    copy = tmp_path / "elsewhere"
    for folder in ("fem", "solvers", "jitcache"):
        shutil.copytree(ROOT / folder, copy / folder, ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    probe = (
        "import numba, jitcache, sys\n"
        "from fem.kernels import interp_sorted\n"
        "import numpy as np\n"
        "interp_sorted(np.zeros(2), np.arange(3.0), np.arange(3.0), np.empty(2))\n"
        "st = interp_sorted.stats\n"
        "print(st.cache_path, sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n"
    )

    def child(where: Path) -> list[str]:
        env = {k: v for k, v in os.environ.items() if not k.endswith("NUMBA_CACHE_DIR")}
        env.pop("CABLELOOP_NUMBA_CACHE", None)
        env["XDG_CACHE_HOME"] = str(cache)
        r = subprocess.run(
            [sys.executable, "-c", probe],
            cwd=where,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        return r.stdout.split()

    first, second = child(ROOT), child(copy)
    assert (
        first[0] == second[0] == str(cache / "cableloop" / "numba" / jitcache.code_digest() / "fem")
    )
    assert first[1:] == ["0", "1"]  # an empty cache: compiled
    assert second[1:] == ["1", "0"]  # the copy loaded what the checkout compiled


def test_numba_caches_in_a_folder_of_this_code_unless_told_otherwise(tmp_path):
    def cache_dir_of_a_process(**env_changes) -> str:
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env.update(env_changes)
        r = subprocess.run(
            [sys.executable, "-c", "import numba, jitcache; print(numba.config.CACHE_DIR)"],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        return r.stdout.strip()

    xdg = tmp_path / "xdg"
    expected = xdg / "cableloop" / "numba" / jitcache.code_digest()
    assert cache_dir_of_a_process(XDG_CACHE_HOME=str(xdg)) == str(expected)
    assert expected.is_dir()
    mine = str(tmp_path / "mine")  # the user's own choice wins
    assert cache_dir_of_a_process(XDG_CACHE_HOME=str(xdg), NUMBA_CACHE_DIR=mine) == mine
    not_a_folder = tmp_path / "file"  # a cache home that cannot hold folders: Numba's default
    not_a_folder.write_text("")
    assert cache_dir_of_a_process(XDG_CACHE_HOME=str(not_a_folder)) == ""


def test_elf_symbols_are_the_names_numba_reads_from_the_bitcode():
    """A cached library's defined symbols are read from its machine code's ELF symbol table
    instead of its parsed bitcode (jitcache._unserialize): both must give the same names,
    or Numba could not find a loaded function's entry point."""
    import llvmlite.binding as ll
    from numba import njit

    @njit(cache=False)
    def g(x, xp, fp, out):  # a library with another one linked in
        interp_sorted(x, xp, fp, out)
        return out[0] * 2.0

    g(np.zeros(1), np.arange(3.0), np.arange(3.0), np.zeros(1))
    lib = next(iter(g.overloads.values())).library
    _, kind, (obj, bitcode) = lib.serialize_using_object_code()
    mod = ll.parse_bitcode(bitcode)
    from_bitcode = {
        v.name for vs in (mod.functions, mod.global_variables) for v in vs if not v.is_declaration
    }
    assert kind == "object" and len(from_bitcode) > 2
    assert jitcache.elf_defined_symbols(obj) == from_bitcode
    assert jitcache.elf_defined_symbols(b"not an object file") is None


_LINK_CHILD = """
import numpy as np
from numba import njit
from numba.core import codegen
import jitcache
from fem.kernels import interp_sorted
x, xp, fp = np.linspace(-1, 4, 11), np.arange(4.0), np.array([0.0, 1.0, 4.0, 9.0])
out = np.empty_like(x)
interp_sorted(x, xp, fp, out)  # loaded from the cache (compiled there by the parent)
lib = next(iter(interp_sorted.overloads.values())).library
lazy = "_lazy_bitcode" in lib.__dict__

@njit(cache=False)
def twice(x, xp, fp, out):  # compiled now: links the cached library's bitcode in
    interp_sorted(x, xp, fp, out)
    return 2.0 * out

right = np.array_equal(twice(x, xp, fp, out), 2.0 * np.interp(x, xp, fp))
print(jitcache.enabled(), lazy, "_lazy_bitcode" in lib.__dict__, right)
"""


def test_a_cached_library_links_into_a_later_compilation():
    """The fast load leaves a cached library's bitcode unparsed; a function compiled later
    that calls the cached one still links it in (the bitcode parsed on that first use)."""
    for refresh in ("", "1"):
        r = subprocess.run(
            [sys.executable, "-c", _LINK_CHILD],
            cwd=ROOT,
            env=dict(os.environ, CABLELOOP_NUMBA_REFRESH=refresh),
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert r.returncode == 0, r.stderr[-3000:]
        enabled, lazy, still_lazy, right = r.stdout.split()
        assert right == "True"
        assert still_lazy == "False"
        if jitcache.checked():
            assert (enabled, lazy) == (("True", "True") if refresh == "" else ("False", "False"))


def test_the_suite_compiles_every_models_loop_before_the_tests():
    """tests/conftest.py compiles each model's loop before the workers start (a test that
    met a compile waited minutes and saw the compile notice): it must know every kernel
    module that a model's loop runs (those that define both ``evaluate`` and ``record``)."""
    import importlib

    from conftest import MODELS

    loops = set()
    for path in jitcache.compiled_sources():
        module = importlib.import_module(f"{path.parent.name}.{path.stem}")
        if hasattr(module, "evaluate") and hasattr(module, "record"):
            loops.add(path.stem)
    assert loops == {m for m, _ in MODELS}
