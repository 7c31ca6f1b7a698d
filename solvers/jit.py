"""Loading compiled kernels from Numba's disk cache without the set-up it does not need.

The first time a process loads a function from Numba's cache, Numba "refreshes" its CPU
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
cached kernels imports this one, so the replacement is in place before any kernel is loaded.
"""

from __future__ import annotations

import os
import re

import numba
from numba.core import caching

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


def checked() -> bool:
    """Whether this Numba is one that the replacement was checked with."""
    m = re.match(r"(\d+)\.(\d+)", numba.__version__)
    return (
        m is not None
        and (int(m[1]), int(m[2])) in CHECKED
        and hasattr(caching.Cache, "_load_overload")
        and hasattr(caching.Cache, "_guard_against_spurious_io_errors")
    )


def enabled() -> bool:
    """Whether :func:`install` replaces Numba's cache loading in this process."""
    return checked() and os.environ.get("CABLELOOP_NUMBA_REFRESH", "") in ("", "0")


def install() -> bool:
    """Load cached kernels without refreshing Numba's CPU target; True if in place."""
    if caching.Cache.load_overload is _load_overload:
        return True
    if caching.Cache.load_overload is not _numba_load_overload or not enabled():
        return False
    caching.Cache.load_overload = _load_overload
    return True


install()
