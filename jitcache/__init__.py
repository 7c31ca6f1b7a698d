"""Numba's disk cache for this code: where it lives, and loading from it quickly.

A package of its own: the models' kernels (fem/) and the time loop (solvers/) both import it
before they define compiled functions, and neither imports the other.

Where: :func:`use_code_cache` puts the cache in a folder named by a digest of the compiled
sources of fem/ and solvers/ (:func:`cache_dir`), because Numba keys a cached function on its
own file only (docs/theory.md, 4.2); inside it, each source folder's entries are filed by the
folder's name, not its absolute path (:class:`CodeCacheLocator`), so that every copy of the
same code, wherever it is installed, loads the same machine code.

Loading: the first time a process loads a function from Numba's cache, Numba "refreshes" its CPU
target: it imports all of its lowering modules (``numba.np.arraymath`` among them, which
imports SciPy's linear algebra to check for a BLAS) and installs their registries of typing
and lowering rules. Loading machine code that is already compiled needs none of this. It
needs only Numba's runtime (NRT, for the kernels that allocate) and the symbols that modules
register with LLVM when they are imported (the hash secret of ``numba.cpython.hashing``).
The refresh cost 0.26 s of a short run's 1.0-1.3 s on the project's machine
(docs/performance.md, start-up).

:func:`install` replaces ``numba.core.caching.Cache.load_overload`` with a version that
initialises the runtime, imports ``numba.cpython.hashing`` and loads. A cache miss then
compiles as before: Numba's compiler refreshes the target itself before it compiles
(``numba.core.compiler.CompilerBase.__init__``). The replacement is made only for the Numba
versions it was checked with (:data:`CHECKED`) and when the method it replaces is Numba's own.
``CABLELOOP_NUMBA_REFRESH=1`` in the environment turns it off. Every module that defines
cached kernels imports this one, so the cache folder and the replacement are in place before
any kernel is compiled or loaded.

A cached library holds its machine code and, beside it, its LLVM bitcode, which Numba needs
only to link the library into a function compiled later. Numba parses that bitcode on every
load, to list the symbols the library defines: 0.06-0.09 s for the time loop (1.1 MB), a
sixth of a short run's overhead. :func:`install` also replaces the library's
``_unserialize`` with one that reads the defined symbols from the machine code's ELF symbol
table (:func:`elf_defined_symbols`) and parses the bitcode on first use
(:class:`_LazyShared`), which a run never makes.
"""

from __future__ import annotations

import hashlib
import os
import re
import struct
import tempfile
import time
from pathlib import Path

import numba
from numba.core import caching, codegen

ROOT = Path(__file__).resolve().parent.parent

#: Numba versions (major, minor) whose cache loading this was checked against
CHECKED = ((0, 68),)

_numba_load_overload = caching.Cache.load_overload


def _load_overload(self, sig, target_context):
    """Numba's ``Cache.load_overload`` without ``target_context.refresh()``."""
    import numba.cpython.hashing  # noqa: F401  (registers the hash secret's symbols)
    from numba.core.runtime import nrt

    nrt.rtsys.initialize(target_context)
    with self._guard_against_spurious_io_errors():
        return self._load_overload(sig, target_context)


def elf_defined_symbols(obj: bytes) -> set[str] | None:
    """Names of the functions and data objects an ELF64 little-endian relocatable object
    defines (its ``.symtab``); None if ``obj`` is not one.  These are the names Numba
    reads from a cached library's bitcode (``JitEngine._load_defined_symbols``), less
    the private ones that have no symbol at all."""
    if len(obj) < 64 or obj[:6] != b"\x7fELF\x02\x01":
        return None
    e_shoff, e_shentsize, e_shnum = (
        struct.unpack_from("<Q", obj, 40)[0],
        *struct.unpack_from("<HH", obj, 58),
    )
    if e_shentsize != 64:
        return None
    sections = [struct.unpack_from("<IIQQQQIIQQ", obj, e_shoff + i * 64) for i in range(e_shnum)]
    names: set[str] = set()
    for sh_type, sh_offset, sh_size, sh_link, sh_entsize in (
        (sec[1], sec[4], sec[5], sec[6], sec[9]) for sec in sections
    ):
        if sh_type != 2 or sh_entsize != 24:  # SHT_SYMTAB, Elf64_Sym
            continue
        str_off = sections[sh_link][4]
        for st_name, st_info, _, st_shndx, _, _ in struct.iter_unpack(
            "<IBBHQQ", obj[sh_offset : sh_offset + sh_size]
        ):
            # defined (not SHN_UNDEF), a function or an object (STT_OBJECT 1, STT_FUNC 2)
            if st_name and st_shndx != 0 and (st_info & 0xF) in (1, 2):
                end = obj.index(b"\0", str_off + st_name)
                names.add(obj[str_off + st_name : end].decode())
    return names


class _LazyShared:
    """``CPUCodeLibrary._shared_module`` as a property: a library loaded from the cache
    keeps its bitcode unparsed (``_lazy_bitcode``) until something asks for the module."""

    def __get__(self, lib, owner=None):
        if lib is None:
            return self
        d = lib.__dict__
        if d.get("_shared_module_") is None and d.get("_lazy_bitcode") is not None:
            import llvmlite.binding as ll

            d["_shared_module_"] = ll.parse_bitcode(d.pop("_lazy_bitcode"))
        return d.get("_shared_module_")

    def __set__(self, lib, value):
        lib.__dict__.pop("_lazy_bitcode", None)
        lib.__dict__["_shared_module_"] = value


_numba_unserialize = codegen.CPUCodeLibrary._unserialize


def _unserialize(cls, codegen_, state):
    """Numba's ``CPUCodeLibrary._unserialize`` with the bitcode of an object-code library
    left unparsed (:class:`_LazyShared`) and its defined symbols read from the ELF."""
    name, kind, data = state
    names = elf_defined_symbols(data[0]) if kind == "object" else None
    if names is None:
        return _numba_unserialize.__func__(cls, codegen_, state)
    object_code, shared_bitcode = data
    self = codegen_.create_library(name)
    assert isinstance(self, cls)
    self.enable_object_caching()
    self._set_compiled_object(object_code)
    self.__dict__["_lazy_bitcode"] = shared_bitcode
    self._finalize_final_module()
    self._codegen._engine._defined_symbols |= names
    return self


def checked() -> bool:
    """Whether this Numba is one that the replacement was checked with."""
    m = re.match(r"(\d+)\.(\d+)", numba.__version__)
    return (
        m is not None
        and (int(m[1]), int(m[2])) in CHECKED
        and hasattr(caching.Cache, "_load_overload")
        and hasattr(caching.Cache, "_guard_against_spurious_io_errors")
        and isinstance(codegen.CPUCodeLibrary.__dict__.get("_unserialize"), classmethod)
        and hasattr(codegen.JitEngine, "_load_defined_symbols")
    )


def _locator_list() -> list | None:
    """Numba's list of cache locators (``CacheImpl._locator_classes``), if it has one."""
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    found = getattr(impl, "_locator_classes", None)
    return found if isinstance(found, list) else None


def enabled() -> bool:
    """Whether :func:`install` replaces Numba's cache loading in this process."""
    return checked() and os.environ.get("CABLELOOP_NUMBA_REFRESH", "") in ("", "0")


def compiled_sources(root: Path = ROOT) -> list[Path]:
    """The source files of fem/ and solvers/ that define compiled functions (those that
    name ``njit``), in a fixed order: the files whose bytes Numba's machine code depends on.

    A kernel takes globals only from these files (Numba freezes a global at compile time);
    the modules it imports otherwise (fem.config, fem.model) lend it classes and Python
    helpers only, which tests/test_jit.py checks."""
    return [
        path
        for folder in ("fem", "solvers")
        for path in sorted((root / folder).glob("*.py"))
        if "njit" in path.read_text(encoding="utf-8")
    ]


def code_digest(root: Path = ROOT) -> str:
    """A digest of the compiled sources (:func:`compiled_sources`: names and bytes).

    A change in the configuration, the studies or the docs keeps the compiled cache; a
    change in any kernel, in any file, makes a new one."""
    h = hashlib.sha1()
    for path in compiled_sources(root):
        h.update(f"{path.parent.name}/{path.name}".encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


class CodeCacheLocator(caching.UserProvidedCacheLocator):
    """Numba's locator for a user-given cache folder, with the subfolder named by the source
    file's place in this code (``fem``, ``solvers``) instead of a hash of its absolute
    path: the cache of one version of the code serves every copy of it (a checkout, a
    worktree, a ``pip install .`` into site-packages, a Dask worker's environment).

    Numba's source stamp is a hash of the file's bytes, and its index keys hold the
    function's bytecode and the machine, so nothing else ties an entry to a path."""

    @classmethod
    def get_suitable_cache_subpath(cls, py_file):
        folder = Path(py_file).resolve().parent
        if folder.name in ("fem", "solvers") and (folder.parent / "jitcache").is_dir():
            return folder.name
        return super().get_suitable_cache_subpath(py_file)

    @classmethod
    def from_function(cls, py_func, py_file):
        # only inside this code's own cache folder (a user's NUMBA_CACHE_DIR keeps Numba's)
        if not numba.config.CACHE_DIR or os.environ.get("CABLELOOP_NUMBA_CACHE") != (
            numba.config.CACHE_DIR
        ):
            return None
        return super().from_function(py_func, py_file)


def cache_dir() -> Path:
    """The folder of Numba's cache for this code: ``$XDG_CACHE_HOME`` (or ``~/.cache``)
    ``/cableloop/numba/<code_digest()>``."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cableloop" / "numba" / code_digest()


def use_code_cache() -> str:
    """Point Numba's cache at :func:`cache_dir` unless ``NUMBA_CACHE_DIR`` is set; the
    folder in use ("" for Numba's default, beside the sources).

    Numba keys a cached function on its own file only: a kernel that calls (or inlines) a
    function of another file kept its old machine code when only that file changed.  A
    folder per version of the code cannot hand out such a mixture.  The environment
    variable is set too, so that Numba, which rereads it before every compilation, and the
    processes started from this one agree.  A folder that cannot be written is not used.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        if os.environ["NUMBA_CACHE_DIR"] == os.environ.get("CABLELOOP_NUMBA_CACHE"):
            _locate_by_code()  # a process started by one that chose this code's folder
        return os.environ["NUMBA_CACHE_DIR"]
    try:
        path = cache_dir()
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except (OSError, RuntimeError, KeyError):  # no home folder, or none that can be written
        return ""
    os.environ["NUMBA_CACHE_DIR"] = os.environ["CABLELOOP_NUMBA_CACHE"] = str(path)
    numba.config.CACHE_DIR = str(path)
    _locate_by_code()
    return str(path)


def _locate_by_code() -> None:
    """Put :class:`CodeCacheLocator` first among Numba's locators."""
    found = _locator_list()
    if found is not None and CodeCacheLocator not in found:
        found.insert(0, CodeCacheLocator)


def install() -> bool:
    """Load cached kernels without refreshing Numba's CPU target; True if in place."""
    if caching.Cache.load_overload is _load_overload:
        return True
    if caching.Cache.load_overload is not _numba_load_overload or not enabled():
        return False
    caching.Cache.load_overload = _load_overload
    codegen.CPUCodeLibrary._shared_module = _LazyShared()
    codegen.CPUCodeLibrary._unserialize = classmethod(_unserialize)
    return True


# ------------------------------------------------------------ the first run's compile notice

#: the models' kernel modules: what the notice calls each, and its cold compile (s, an empty
#: cache: the loop with its kernels and the banded solver) on the project's 2-core machine,
#: quiet, wall time of a short first run (docs/performance.md, "Against the targets")
MODELS = {
    "paper_kernels": ("the 8-DOF paper model", 51.0),
    "cable_kernels": ("the axial cable model", 131.0),
    "planar_kernels": ("the planar cable model", 102.0),
}

_announced: dict[str, float] = {}  # kernel module -> when its notice was printed (perf_counter)
_timed: set[str] = set()
_found: set[str] = set()  # kernel modules whose loop was found in the cache by this process


def loop_index(kernel_module: str):
    """Numba's cache index file (``IndexDataCacheFile``) of the run loop compiled for a
    model's kernel module (``run_chunk__<module>_<digest>``, :func:`solvers.loop.bound_loop`),
    found by Numba's own locators, as a compiled loop would be; None if Numba cannot cache it.
    """
    import types

    from solvers import loop

    fn = types.FunctionType(loop.run_chunk.__code__, {}, "run_chunk")
    fn.__qualname__ = f"run_chunk__{kernel_module}_{code_digest()}"
    fn.__module__ = loop.run_chunk.__module__
    try:
        return caching.FunctionCache(fn)._cache_file
    except (RuntimeError, OSError):  # no locator: no cache folder that can be written
        return None


def loop_in_cache(kernel_module: str) -> bool:
    """Whether Numba's cache holds the run loop of a model (by its kernel module's name,
    e.g. ``"planar_kernels"``) for this version of the code and this Numba: an index file
    that lists at least one compiled version, of the loop's source as it is now.

    A cheap look (one small file read, nothing compiled or loaded), made before a model is
    built: the loop is the largest part of a first run's compile, and the model's kernels
    were compiled by the same first run.  A run whose argument types differ from the ones
    cached (a new kind of model data) still compiles without a notice."""
    index = loop_index(kernel_module)
    return index is not None and bool(index._load_index())


def _times_file() -> Path:
    """Where the compile times measured on this machine are kept (across code versions)."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cableloop" / "compile_times.json"


def measured_compile_time(kernel_module: str) -> float | None:
    """The last cold compile of a model measured on this machine (s), if any."""
    import json

    try:
        value = json.loads(_times_file().read_text(encoding="utf-8")).get(kernel_module)
    except (OSError, ValueError, RuntimeError, KeyError, AttributeError):
        return None
    return float(value) if isinstance(value, (int, float)) and value > 0 else None


def _store_compile_time(kernel_module: str, seconds: float) -> None:
    import json

    path = _times_file()
    try:
        try:
            times = json.loads(path.read_text(encoding="utf-8"))
            times = times if isinstance(times, dict) else {}
        except (OSError, ValueError):
            times = {}
        times[kernel_module] = round(seconds, 1)
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, suffix=".tmp") as f:
            json.dump(times, f)
        os.replace(f.name, path)  # whole, even with another process writing beside this one
    except (OSError, RuntimeError, KeyError):
        pass  # a cache that cannot be written keeps no times: the notice gives the default


def compile_notice(kernel_module: str) -> str:
    """The line :func:`announce` prints for a model's first compile."""
    what, default = MODELS.get(kernel_module, (f"the model of {kernel_module}", 90.0))
    seconds = measured_compile_time(kernel_module)
    when = (
        f"about {seconds:.0f} s as measured on this machine"
        if seconds is not None
        else f"about {default:.0f} s on a 2-core machine"
    )
    where = numba.config.CACHE_DIR or "__pycache__ folders beside the sources"
    return (
        f"compiling {what} once for this version of the code ({when}; later runs load it "
        f"in about a second); Numba's cache: {where}"
    )


def announce(kernel_module: str, stream=None) -> bool:
    """Say on ``stream`` (stderr) that a model is about to be compiled, when its loop is not
    in the cache (:func:`loop_in_cache`); once per process and model.  True if it said so.

    The one place every model passes through before its first compile (the models'
    constructors call it), whatever command builds it; a run's progress bar starts after
    the compile (:func:`studies.run.run`)."""
    import sys

    if kernel_module in _announced or kernel_module in _found:
        return False
    if loop_in_cache(kernel_module):  # 2-20 ms: looked at once (a study builds many models)
        _found.add(kernel_module)
        return False
    stream = sys.stderr if stream is None else stream
    print(compile_notice(kernel_module), file=stream, flush=True)
    _announced[kernel_module] = time.perf_counter()
    return True


def compiled(kernel_module: str) -> float | None:
    """Note that the compile :func:`announce` announced for a model is done (its first chunk
    has run): keep its time, from the notice to now, for the next notice on this machine.
    The seconds, or None if nothing was announced for it (or its time was already kept)."""
    t0 = _announced.get(kernel_module)
    if t0 is None or kernel_module in _timed:
        return None
    _timed.add(kernel_module)
    seconds = time.perf_counter() - t0
    _store_compile_time(kernel_module, seconds)
    return seconds


def notices() -> int:
    """How many compile notices this process has printed (a study's progress bar restarts
    its clock after a run that compiled)."""
    return len(_announced)


use_code_cache()
install()
